//! Each estimator on generated data with known truth: exact recovery, agreement between
//! estimators, outliers, drift and the errors of unsolvable input.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_solver::simulate::{typical_block, SimulatedTest};
use trical_solver::{
    solve, ClosedForm, Estimator, LeastSquares, Mounting, MountingAware, Reading, SolveError,
    SolveOptions, SolverKind, TestPlan,
};

fn perfect(plan: &TestPlan) -> Vec<Reading> {
    SimulatedTest::perfect(typical_block()).readings(plan, &mut ChaCha8Rng::seed_from_u64(7))
}

/// Relative error, with cross terms near zero measured against 1 % of a scale factor.
fn assert_relative(got: &[f64; 12], want: &[f64; 12], tolerance: f64, what: &str) {
    for i in 0..12 {
        let scale = want[i].abs().max(1e-2);
        assert!(
            (got[i] - want[i]).abs() / scale < tolerance,
            "{what}: coefficient {i}: {} vs {}",
            got[i],
            want[i]
        );
    }
}

#[test]
fn noise_free_data_every_estimator_recovers_the_truth() {
    let truth = typical_block().to_array();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        let readings = perfect(&plan);
        let estimators: Vec<Box<dyn Estimator>> = vec![
            Box::new(ClosedForm),
            Box::new(LeastSquares),
            Box::new(MountingAware::default()),
        ];
        for estimator in estimators {
            let solution = solve(estimator.as_ref(), &readings, &SolveOptions::default()).unwrap();
            assert_relative(
                &solution.coefficients.to_array(),
                &truth,
                1e-12,
                &format!("{} on {}", estimator.kind(), plan.name),
            );
            assert!(solution.residual_rms_v < 1e-12);
        }
    }
}

#[test]
fn closed_form_equals_least_squares_on_the_standard_plan() {
    let readings = perfect(&TestPlan::standard());
    let cf = solve(&ClosedForm, &readings, &SolveOptions::default()).unwrap();
    let ls = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap();
    let (a, b) = (cf.coefficients.to_array(), ls.coefficients.to_array());
    for i in 0..12 {
        assert!(
            (a[i] - b[i]).abs() < 1e-14,
            "coefficient {i}: {} vs {}",
            a[i],
            b[i]
        );
    }
    // With noise they differ (the closed form weighs positions unequally), but only by noise.
    let mut test = SimulatedTest::perfect(typical_block());
    test.noise_v = 5e-6;
    let noisy = test.readings(&TestPlan::standard(), &mut ChaCha8Rng::seed_from_u64(11));
    let cf = solve(&ClosedForm, &noisy, &SolveOptions::default()).unwrap();
    let ls = solve(&LeastSquares, &noisy, &SolveOptions::default()).unwrap();
    let (a, b) = (cf.coefficients.to_array(), ls.coefficients.to_array());
    assert!(
        (0..12).all(|i| (a[i] - b[i]).abs() < 2e-5),
        "{a:?} vs {b:?}"
    );
    assert!((0..12).any(|i| (a[i] - b[i]).abs() > 1e-8));
}

#[test]
fn an_outlier_is_flagged_and_can_be_excluded() {
    let mut test = SimulatedTest::perfect(typical_block());
    test.noise_v = 2e-6;
    let mut readings = test.readings(&TestPlan::standard(), &mut ChaCha8Rng::seed_from_u64(3));
    readings[20].u_v[1] += 2e-4; // M1 pass 3 position 3, channel y: 100 sigma off
    let flagged = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap();
    assert_eq!(flagged.outliers, vec![20]);
    assert!(flagged.excluded.is_empty());
    let options = SolveOptions {
        exclude_outliers: true,
        ..SolveOptions::default()
    };
    let cleaned = solve(&LeastSquares, &readings, &options).unwrap();
    assert_eq!(cleaned.excluded, vec![20]);
    assert!(cleaned.residuals.iter().all(|r| r.row != 20));
    let truth = typical_block();
    let error = |s: &trical_solver::Solution| (s.coefficients.u0_v[1] - truth.u0_v[1]).abs();
    assert!(
        error(&cleaned) < error(&flagged) / 5.0,
        "{} vs {}",
        error(&cleaned),
        error(&flagged)
    );
}

#[test]
fn drift_is_position_9_minus_position_1_per_pass() {
    let mut readings = perfect(&TestPlan::standard());
    // Pass 2 of M2: position 9 reads 3 uV higher on z than position 1.
    let index = readings
        .iter()
        .position(|r| r.mounting == Mounting::M2 && r.pass == 2 && r.position == 9)
        .unwrap();
    readings[index].u_v[2] += 3e-6;
    let solution = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap();
    assert_eq!(solution.drift.len(), 6);
    let d = solution
        .drift
        .iter()
        .find(|d| d.mounting == Mounting::M2 && d.pass == 2)
        .unwrap();
    assert!((d.delta_v[2] - 3e-6).abs() < 1e-12 && d.delta_v[0].abs() < 1e-12);
}

#[test]
fn closed_form_lists_missing_positions() {
    let readings: Vec<Reading> = perfect(&TestPlan::standard())
        .into_iter()
        .filter(|r| !(r.mounting == Mounting::M2 && r.position == 4))
        .collect();
    match solve(&ClosedForm, &readings, &SolveOptions::default()) {
        Err(SolveError::IncompleteTest {
            missing,
            solvable_by,
        }) => {
            assert_eq!(
                missing,
                vec![
                    "M2 pass 1 position 4",
                    "M2 pass 2 position 4",
                    "M2 pass 3 position 4"
                ]
            );
            assert_eq!(solvable_by, vec!["least-squares", "mounting-aware"]);
        }
        other => panic!("{other:?}"),
    }
    // Least squares does not need the position, and says it is missing.
    let solution = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap();
    assert!(
        solution.notes.iter().any(|n| n.contains(
            "stops missing from the readings: M2 pass 1 position 4, M2 pass 2 position 4"
        )),
        "{:?}",
        solution.notes
    );
}

#[test]
fn closed_form_refuses_a_test_cut_short_and_names_what_is_missing() {
    // The standard test's file cut after 39 of its 54 rows: M1 complete, M2 pass 1 complete,
    // M2 pass 2 at positions 1-3 only, M2 pass 3 absent.
    let mut readings = perfect(&TestPlan::standard());
    readings.truncate(39);
    let error = solve(&ClosedForm, &readings, &SolveOptions::default()).unwrap_err();
    let text = error.to_string();
    assert!(
        text.contains("missing: M2 pass 2 positions 4-9, M2 pass 3 (all 9 positions)"),
        "{text}"
    );
    assert!(
        text.contains("can be solved by least-squares or mounting-aware"),
        "{text}"
    );
    // Every estimator that does solve it lists the same stops in its notes.
    for kind in [SolverKind::LeastSquares, SolverKind::MountingAware] {
        let solution = solve(
            kind.estimator().as_ref(),
            &readings,
            &SolveOptions::default(),
        )
        .unwrap();
        assert!(
            solution.notes.iter().any(|n| n
                == "the plan's stops missing from the readings: M2 pass 2 positions 4-9, M2 pass 3 (all 9 positions)"),
            "{kind}: {:?}",
            solution.notes
        );
    }
    // The complete file has no such note.
    let full = perfect(&TestPlan::standard());
    let solution = solve(&ClosedForm, &full, &SolveOptions::default()).unwrap();
    assert!(!solution.notes.iter().any(|n| n.contains("missing")));
}

#[test]
fn one_mounting_is_unobservable_and_says_which() {
    let readings = perfect(&TestPlan::eight_point("m1", &[Mounting::M1], 3));
    for estimator in [&LeastSquares as &dyn Estimator, &MountingAware::default()] {
        let error = solve(estimator, &readings, &SolveOptions::default()).unwrap_err();
        let text = error.to_string();
        assert!(matches!(error, SolveError::Unobservable(_)));
        assert!(text.contains("Kxy, Kyy, Kzy"), "{text}");
    }
}

#[test]
fn non_finite_values_are_refused_with_their_row() {
    let mut readings = perfect(&TestPlan::standard());
    readings[5].u_v[2] = f64::INFINITY;
    let error = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap_err();
    assert_eq!(error.to_string(), "row 6 has a non-finite uz_v (inf)");
    assert!(matches!(
        solve(&ClosedForm, &[], &SolveOptions::default()),
        Err(SolveError::Empty)
    ));
}

#[test]
fn mounting_aware_on_a_tilted_shaft_recovers_the_tilt() {
    let mut test = SimulatedTest::perfect(typical_block());
    test.errors.shaft_tilt_arcsec = 4.0;
    test.errors
        .bracket_arcsec
        .insert(Mounting::M2, [30.0, -50.0, 10.0]);
    test.encoder = true;
    let readings = test.readings(&TestPlan::extended(), &mut ChaCha8Rng::seed_from_u64(5));
    let solution = solve(
        &MountingAware::default(),
        &readings,
        &SolveOptions::default(),
    )
    .unwrap();
    let bench = solution.bench.unwrap();
    assert!(
        (bench.shaft_tilt_arcsec - 4.0).abs() < 1e-6,
        "{}",
        bench.shaft_tilt_arcsec
    );
    // Relative to M1 (no bracket error), M2's rotation is recovered.
    let m1 = bench.mounting_rotation_arcsec[&Mounting::M1];
    let m2 = bench.mounting_rotation_arcsec[&Mounting::M2];
    for (j, want) in [30.0, -50.0, 10.0].iter().enumerate() {
        assert!(
            (m2[j] - m1[j] - want).abs() < 1e-3,
            "axis {j}: {}",
            m2[j] - m1[j]
        );
    }
}

/// Noisy readings of the standard plan on a perfect bench, with `spoil` added to each row's
/// voltages (given the row's index and set angle in radians).
fn noisy_with(spoil: &dyn Fn(usize, f64) -> [f64; 3]) -> Vec<Reading> {
    let mut test = SimulatedTest::perfect(typical_block());
    test.noise_v = 2e-6;
    test.record_std = true;
    let mut readings = test.readings(&TestPlan::standard(), &mut ChaCha8Rng::seed_from_u64(21));
    for (i, r) in readings.iter_mut().enumerate() {
        let extra = spoil(i, r.phi_set_deg.to_radians());
        for (u, e) in r.u_v.iter_mut().zip(extra) {
            *u += e;
        }
    }
    readings
}

#[test]
fn a_poor_fit_warns_and_names_what_the_residuals_look_like() {
    let options = SolveOptions::default();
    // Noise only: chi-square within its quantile, no warning.
    let clean = solve(&LeastSquares, &noisy_with(&|_, _| [0.0; 3]), &options).unwrap();
    let d = clean.fit_diagnosis.as_ref().unwrap();
    assert!(!d.exceeded, "{}", d.verdict);
    assert!(!clean.notes.iter().any(|n| n.contains("goodness of fit")));
    // A second-order pattern of 20 uV on channel z.
    let curved = solve(
        &LeastSquares,
        &noisy_with(&|_, phi| [0.0, 0.0, 2e-5 * (2.0 * phi).cos()]),
        &options,
    )
    .unwrap();
    let d = curved.fit_diagnosis.as_ref().unwrap();
    assert!(d.exceeded && d.chi_square > d.quantile_999);
    assert!(d.second_harmonic_share > 0.8, "{d:?}");
    let note = curved
        .notes
        .iter()
        .find(|n| n.starts_with("goodness of fit"))
        .unwrap();
    assert!(note.contains("cos 2phi pattern per mounting"), "{note}");
    // Drift: 1 uV per stop on channel x.
    let drifting = solve(
        &LeastSquares,
        &noisy_with(&|i, _| [1e-6 * i as f64, 0.0, 0.0]),
        &options,
    )
    .unwrap();
    let d = drifting.fit_diagnosis.as_ref().unwrap();
    assert!(d.exceeded && d.verdict.contains("drift"), "{d:?}");
    // One stop 1 mV off (row 12) with outlier exclusion off.
    let blunder = solve(
        &LeastSquares,
        &noisy_with(&|i, _| if i == 11 { [1e-3, 0.0, 0.0] } else { [0.0; 3] }),
        &options,
    )
    .unwrap();
    let d = blunder.fit_diagnosis.as_ref().unwrap();
    assert_eq!(d.largest_stop_row, Some(11));
    assert!(d.verdict.contains("row 12): an outlier"), "{d:?}");
    // The bench's own errors, ignored by least squares: a first harmonic.
    let (_, seed_bench) = trical_solver::simulate::example_test(&TestPlan::standard(), 3);
    let ignored = solve(&LeastSquares, &seed_bench, &options).unwrap();
    let d = ignored.fit_diagnosis.as_ref().unwrap();
    assert!(d.verdict.contains("first harmonic"), "{d:?}");
}
