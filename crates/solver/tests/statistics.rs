//! Seeded simulations: the least-squares covariance against the spread it predicts, and the
//! mounting-aware estimator against the seed's closed form on the seed's bench.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_solver::budget::{monte_carlo, BudgetSpec};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::simulate::{sample_from_tolerances, typical_block, SimulatedTest};
use trical_solver::uncertainty::BenchTolerances;
use trical_solver::{solve, LeastSquares, SolveOptions, SolverKind, TestPlan};

#[test]
fn least_squares_covariance_matches_the_monte_carlo_spread() {
    let plan = TestPlan::extended();
    let truth = typical_block().to_array();
    let mut test = SimulatedTest::perfect(typical_block());
    test.noise_v = 3e-6;
    let trials = 1500;
    let mut sum_sq = [0.0; 12];
    let mut predicted_var = [0.0; 12];
    for seed in 0..trials {
        let readings = test.readings(&plan, &mut ChaCha8Rng::seed_from_u64(seed));
        let options = SolveOptions {
            tolerances: BenchTolerances::none(),
            ..SolveOptions::default()
        };
        let solution = solve(&LeastSquares, &readings, &options).unwrap();
        let got = solution.coefficients.to_array();
        let cov = solution.covariance.unwrap();
        for i in 0..12 {
            sum_sq[i] += (got[i] - truth[i]).powi(2);
            predicted_var[i] += cov[(i, i)];
        }
    }
    for i in 0..12 {
        let spread = (sum_sq[i] / trials as f64).sqrt();
        let predicted = (predicted_var[i] / trials as f64).sqrt();
        let ratio = predicted / spread;
        assert!(
            (0.85..1.15).contains(&ratio),
            "coefficient {i}: predicted {predicted:e}, spread {spread:e}"
        );
    }
}

#[test]
fn mounting_aware_on_extended_beats_the_closed_form_on_standard_by_30_times() {
    let trials = 24;
    let closed = monte_carlo(
        &BudgetSpec::new(TestPlan::standard(), SolverKind::ClosedForm),
        trials,
        2026,
    )
    .unwrap();
    let aware = monte_carlo(
        &BudgetSpec::new(TestPlan::extended(), SolverKind::MountingAware),
        trials,
        2026,
    )
    .unwrap();
    let (c, a) = (
        closed.worst_gravity_error_g.median,
        aware.worst_gravity_error_g.median,
    );
    eprintln!(
        "median worst |g_p - g|: closed form {c:e}, mounting-aware {a:e}, ratio {}",
        c / a
    );
    // method.md section 6: about 2e-4 for the seed's test, about 2e-6 for the extended one.
    assert!((1e-4..5e-4).contains(&c), "closed form {c:e}");
    assert!(a < 5e-6, "mounting-aware {a:e}");
    assert!(c / a >= 30.0, "ratio {}", c / a);
}

/// Per bench and coefficient: z = (estimate - truth) / u and the coverage factor k of its
/// expanded uncertainty, over `benches` stands drawn from `tolerances`, solved by `solver`
/// with those tolerances.
fn honesty_z(
    plan: &TestPlan,
    solver: SolverKind,
    tolerances: &BenchTolerances,
    benches: u64,
    seed: u64,
) -> Vec<[(f64, f64); 12]> {
    honesty_z_stated(plan, solver, tolerances, tolerances, benches, seed)
}

/// As [`honesty_z`], with the benches drawn from `drawn` and solved with the lab's `stated`
/// tolerances (a lab that states its bench wrongly).
fn honesty_z_stated(
    plan: &TestPlan,
    solver: SolverKind,
    drawn: &BenchTolerances,
    stated: &BenchTolerances,
    benches: u64,
    seed: u64,
) -> Vec<[(f64, f64); 12]> {
    let truth = typical_block();
    let tolerances = drawn;
    let options = SolveOptions {
        tolerances: *stated,
        ..SolveOptions::default()
    };
    let estimator = solver.estimator_for(stated);
    (0..benches)
        .map(|bench| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(bench);
            let test = sample_from_tolerances(truth, &plan.mountings(), tolerances, 2e-6, &mut rng);
            let readings = test.readings(plan, &mut rng);
            let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
            let u = solution.uncertainty.as_ref().unwrap();
            let est = solution.coefficients.to_array();
            let t = truth.to_array();
            std::array::from_fn(|i| ((est[i] - t[i]) / u.standard(i), u.budget[i].coverage_factor))
        })
        .collect()
}

/// Per coefficient: RMS of z, and the share of benches whose error is within the expanded
/// uncertainty (|z| <= k).
fn z_summary(z: &[[(f64, f64); 12]]) -> ([f64; 12], [f64; 12]) {
    let n = z.len() as f64;
    let rms = std::array::from_fn(|i| (z.iter().map(|z| z[i].0 * z[i].0).sum::<f64>() / n).sqrt());
    let covered =
        std::array::from_fn(|i| z.iter().filter(|z| z[i].0.abs() <= z[i].1).count() as f64 / n);
    (rms, covered)
}

/// The coefficients of `z_summary`'s figures outside the honesty bands (RMS z within
/// [0.8, 1.25], U covering 93-97 %), each named with `what`.
fn honesty_failures(what: &str, rms: &[f64; 12], covered: &[f64; 12]) -> Vec<String> {
    (0..12)
        .filter(|&i| !(0.8..=1.25).contains(&rms[i]) || !(0.93..=0.97).contains(&covered[i]))
        .map(|i| {
            format!(
                "{what} {}: rms z {:.2}, share within U {:.3}",
                COEFFICIENT_NAMES[i], rms[i], covered[i]
            )
        })
        .collect()
}

/// The seed's bench as a lab states it, with a 1" encoder quantised to 0.36".
fn seed_bench_tolerances() -> BenchTolerances {
    BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        ..BenchTolerances::seed()
    }
}

/// The honesty band can catch a lie: benches whose bracket is three times worse (90") than the
/// lab states (30"), solved by the closed form (whose cross terms the bracket dominates), leave
/// the RMS band [0.8, 1.25]; stated truthfully, the same benches stay in it.
#[test]
fn a_bracket_stated_three_times_better_than_it_is_fails_the_honesty_band() {
    let drawn = seed_bench_tolerances();
    let stated = BenchTolerances {
        bracket_arcsec: drawn.bracket_arcsec / 3.0,
        ..drawn
    };
    let plan = TestPlan::standard();
    let lied = honesty_z_stated(&plan, SolverKind::ClosedForm, &drawn, &stated, 400, 23);
    let (lied_rms, _) = z_summary(&lied);
    let truthful = honesty_z_stated(&plan, SolverKind::ClosedForm, &drawn, &drawn, 400, 23);
    let (true_rms, _) = z_summary(&truthful);
    eprintln!("bracket stated 30\", drawn 90\": rms z {lied_rms:.2?}");
    eprintln!("bracket stated 90\", drawn 90\": rms z {true_rms:.2?}");
    assert!(
        lied_rms.iter().any(|r| *r > 1.25),
        "a 3x understated bracket passes the RMS band: rms z {lied_rms:.2?}"
    );
    assert!(
        true_rms.iter().all(|r| (0.8..=1.25).contains(r)),
        "stated truthfully, the same benches are in the band: rms z {true_rms:.2?}"
    );
}

/// The band catches a mis-stated encoder: on a precise bench (bracket 1", tilt and zero 0.5",
/// ideal voltmeters), whose encoder reads the shaft with 3" of noise but is stated as 1", the
/// encoder is what the coefficients' errors come from, and the lie leaves the RMS band for
/// least squares and the mounting-aware estimator (both solve on the encoder's angles); stated
/// truthfully, the same benches stay in it. On the seed's bench the same lie is invisible: its
/// 90" bracket and the voltmeters' 35 ppm make the encoder's share of every budget about 1 %,
/// and z moves by less than 2 % (checked below too).
#[test]
fn an_encoder_stated_three_times_better_than_it_is_fails_the_honesty_band() {
    let precise = BenchTolerances {
        shaft_tilt_arcsec: 0.5,
        phi_zero_arcsec: 0.5,
        bracket_arcsec: 1.0,
        encoder_noise_arcsec: 1.0,
        voltmeters: [trical_solver::uncertainty::VoltmeterAccuracy::ideal(); 3],
        ..seed_bench_tolerances()
    };
    let plan = TestPlan::standard();
    for (bench, stated) in [("precise", precise), ("seed", seed_bench_tolerances())] {
        let drawn = BenchTolerances {
            encoder_noise_arcsec: 3.0,
            ..stated
        };
        for solver in [SolverKind::LeastSquares, SolverKind::MountingAware] {
            let lied = honesty_z_stated(&plan, solver, &drawn, &stated, 400, 29);
            let (lied_rms, _) = z_summary(&lied);
            let truthful = honesty_z_stated(&plan, solver, &drawn, &drawn, 400, 29);
            let (true_rms, _) = z_summary(&truthful);
            eprintln!("{bench} {solver}: encoder stated 1\", drawn 3\": rms z {lied_rms:.2?}");
            eprintln!("{bench} {solver}: encoder stated 3\", drawn 3\": rms z {true_rms:.2?}");
            assert!(
                true_rms.iter().all(|r| (0.8..=1.25).contains(r)),
                "{bench} {solver}: stated truthfully, the benches are in the band: rms z {true_rms:.2?}"
            );
            if bench == "precise" {
                assert!(
                    lied_rms.iter().any(|r| *r > 1.25),
                    "{bench} {solver}: a 3x understated encoder passes the RMS band: rms z {lied_rms:.2?}"
                );
            } else {
                for (l, t) in lied_rms.iter().zip(&true_rms) {
                    assert!(
                        (l / t - 1.0).abs() < 0.02,
                        "{bench} {solver}: {l:.3} vs {t:.3}"
                    );
                }
            }
        }
    }
}

/// Benches of the honesty test: enough that the binomial spread of a 95.45 % share (0.5 %)
/// leaves the 93-97 % band three spreads wide on each side.
const HONESTY_BENCHES: u64 = 1000;

/// The honesty test of the GUM budget: over 1000 stands drawn from the seed's tolerances (and
/// a 34401A per channel), for every estimator on the standard and the extended plan, every
/// coefficient's z = (estimate - truth) / u has an RMS within [0.8, 1.25], and its expanded
/// uncertainty U = k u covers 93-97 % of the benches.
///
/// The coverage is that of U, not of 2 u: a coefficient whose error is dominated by one
/// rectangular source (a voltmeter's gain on a scale factor, one bracket axis on a cross term
/// of the closed form) is near-rectangular itself, so |z| <= 2 holds on every bench; its k
/// comes from the budget's distributions convolved (about 1.65), and U covers 95.45 %.
#[test]
fn uncertainties_are_honest_for_every_estimator_and_plan() {
    let tolerances = seed_bench_tolerances();
    let mut failures = Vec::new();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        for solver in SolverKind::ALL {
            let z = honesty_z(&plan, solver, &tolerances, HONESTY_BENCHES, 11);
            let (rms, covered) = z_summary(&z);
            let k: [f64; 12] = std::array::from_fn(|i| z[0][i].1);
            eprintln!(
                "{} {solver}: rms z {:?}\n   share within U: {:?}\n   k (bench 0): {:?}",
                plan.name,
                rms.map(|v| (v * 100.0).round() / 100.0),
                covered.map(|v| (v * 1000.0).round() / 1000.0),
                k.map(|v| (v * 100.0).round() / 100.0),
            );
            failures.extend(honesty_failures(
                &format!("{} {solver}", plan.name),
                &rms,
                &covered,
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// With every error of the bench normal (the angles' setting error and the encoder's noise,
/// the readings' noise; no rectangular source), z is normal: 93-97 % of |z| <= 2 over every
/// coefficient of 300 benches, for every estimator and plan, and RMS z within [0.8, 1.25].
#[test]
fn expanded_uncertainties_cover_95_percent_when_the_errors_are_normal() {
    let tolerances = BenchTolerances {
        encoder_noise_arcsec: 3.0,
        angle_setting_arcsec: 30.0,
        ..BenchTolerances::none()
    };
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        for solver in SolverKind::ALL {
            let z = honesty_z(&plan, solver, &tolerances, 300, 12);
            let (rms, _) = z_summary(&z);
            let all: Vec<f64> = z.iter().flatten().map(|(z, _)| *z).collect();
            let share = all.iter().filter(|z| z.abs() <= 2.0).count() as f64 / all.len() as f64;
            eprintln!(
                "{} {solver}: share |z| <= 2 {share:.4}, rms {rms:.2?}",
                plan.name
            );
            assert!(
                (0.93..=0.97).contains(&share),
                "{} {solver}: {share}",
                plan.name
            );
            for i in 0..12 {
                assert!(
                    (0.8..=1.25).contains(&rms[i]),
                    "{} {solver} {}: rms z {}",
                    plan.name,
                    COEFFICIENT_NAMES[i],
                    rms[i]
                );
            }
        }
    }
}

/// A navigation-grade block with second-order terms: K2 = 20 ug/g^2 on each channel's own
/// axis (times its scale factor), cross-axis squares and products of a few ug/g^2.
fn nonlinear_block() -> trical_solver::Coefficients {
    let mut block = typical_block();
    let k = block.k_v_per_g;
    let mut q = [[0.0; 6]; 3];
    let others = [
        [3e-6, -2e-6, 4e-6, -3e-6, 2e-6],
        [2e-6, 3e-6, -4e-6, 2e-6, -3e-6],
        [-3e-6, 2e-6, 3e-6, 4e-6, -2e-6],
    ];
    for i in 0..3 {
        let mut rest = others[i].iter();
        for (t, slot) in q[i].iter_mut().enumerate() {
            *slot = if t == i {
                20e-6 * k[(i, i)]
            } else {
                *rest.next().unwrap() * k[(i, i)]
            };
        }
    }
    block.second_order = Some(trical_solver::SecondOrder { q_v_per_g2: q });
    block
}

/// `--model auto` with the mounting-aware estimator on the extended plan, over seeded benches
/// with the seed's tolerances: returns the median worst |g_p - g| over all attitudes in 1 g
/// against the true block and the share of benches on which the second-order model was chosen.
fn auto_on_extended(truth: trical_solver::Coefficients, benches: u64) -> (f64, f64) {
    // The seed's error magnitudes (method.md section 4: its stand, its noise, an encoder read
    // to 0.36"); ideal voltmeters, as the voltmeters' own calibration errors (tens of ppm) are
    // the same whatever the model and would hide its effect. (With a 1" noisy encoder and the
    // angles taken as exact the medians were 2.0e-6 g linear and 3.2e-6 g second-order; the
    // angles as measurements are measured in `angles_as_measurements_beat_...` below.)
    let tolerances = BenchTolerances {
        encoder_resolution_arcsec: 0.36,
        voltmeters: [trical_solver::uncertainty::VoltmeterAccuracy::ideal(); 3],
        ..BenchTolerances::seed()
    };
    let plan = TestPlan::extended();
    let options = SolveOptions {
        tolerances,
        model: trical_solver::ModelKind::Auto,
        ..SolveOptions::default()
    };
    let directions = trical_solver::gravity::sphere_directions(400);
    let mut worst = Vec::new();
    let mut second = 0;
    for bench in 0..benches {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        rng.set_stream(bench);
        let test = sample_from_tolerances(truth, &plan.mountings(), &tolerances, 2e-6, &mut rng);
        let readings = test.readings(&plan, &mut rng);
        let solution = solve(
            SolverKind::MountingAware.estimator().as_ref(),
            &readings,
            &options,
        )
        .unwrap();
        if solution.coefficients.second_order.is_some() {
            second += 1;
        }
        worst.push(
            trical_solver::gravity::worst_gravity_error_g(
                &truth,
                &solution.coefficients,
                &directions,
            )
            .unwrap(),
        );
    }
    worst.sort_by(|a, b| a.total_cmp(b));
    (worst[worst.len() / 2], second as f64 / benches as f64)
}

/// Issue 11's measure of the second-order model: with K2 = 20 ug/g^2 and cross terms of a few
/// ug/g^2, `auto` chooses second-order on at least 90 % of 60 benches and reaches a median
/// worst |g_p - g| of at most 3e-6 g; on a linear block it chooses linear on at least 90 %.
#[test]
fn auto_model_finds_second_order_terms_and_only_when_they_are_there() {
    let (worst, chosen) = auto_on_extended(nonlinear_block(), 60);
    eprintln!(
        "with K2: median worst |g_p - g| {worst:.3e} g, second-order chosen on {:.0} %",
        chosen * 100.0
    );
    assert!(worst <= 3e-6, "{worst:e}");
    assert!(chosen >= 0.9, "{chosen}");
    let (worst, chosen) = auto_on_extended(typical_block(), 60);
    eprintln!(
        "linear block: median worst {worst:.3e} g, second-order chosen on {:.0} %",
        chosen * 100.0
    );
    assert!(chosen <= 0.1, "{chosen}");
}

/// The peer a user would pick instead of a dividing head (imu_tk; ArduPilot's and PX4's
/// accelerometer calibration): bias, three scale factors and three non-orthogonality terms
/// fitted so that `|a| = 1 g` at every static attitude, with no angle at all. The model is
/// `a = L (U - U0)` with `L` upper triangular (a rotation of `K` is what the magnitudes cannot
/// see, so nine parameters); Gauss-Newton on `|a_k| - 1`, started from the least-squares
/// solution (the minimum does not depend on the start: the start only saves iterations).
fn magnitude_only_fit(readings: &[trical_solver::Reading]) -> trical_solver::Coefficients {
    use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
    use trical_solver::Estimator;
    let start = LeastSquares.fit(readings).unwrap().coefficients;
    let r0 = start.k_inverse().unwrap().qr().r();
    // Positive diagonal: flip the rows whose diagonal is negative (a reflection the norm ignores).
    let mut l = Matrix3::zeros();
    for i in 0..3 {
        let sign = r0[(i, i)].signum();
        for j in i..3 {
            l[(i, j)] = r0[(i, j)] * sign;
        }
    }
    let mut u0 = start.u0_v;
    let slots = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    for _ in 0..50 {
        let mut jac = DMatrix::zeros(readings.len(), 9);
        let mut res = DVector::zeros(readings.len());
        for (k, r) in readings.iter().enumerate() {
            let v = Vector3::from(r.u_v) - u0;
            let a = l * v;
            let n = a.norm();
            res[k] = 1.0 - n;
            for (p, &(i, j)) in slots.iter().enumerate() {
                jac[(k, p)] = a[i] / n * v[j];
            }
            let d_u0 = -(a.transpose() * l) / n;
            for j in 0..3 {
                jac[(k, 6 + j)] = d_u0[j];
            }
        }
        let step = jac.svd(true, true).solve(&res, 1e-14).unwrap();
        assert!(
            step.iter().all(|s| s.is_finite()),
            "the peer's fit diverged"
        );
        for (p, &(i, j)) in slots.iter().enumerate() {
            l[(i, j)] += step[p];
        }
        for j in 0..3 {
            u0[j] += step[6 + j];
        }
        if step.amax() < 1e-13 {
            break;
        }
    }
    let k = l.try_inverse().unwrap();
    trical_solver::Coefficients::new(
        [u0[0], u0[1], u0[2]],
        [
            [k[(0, 0)], k[(0, 1)], k[(0, 2)]],
            [k[(1, 0)], k[(1, 1)], k[(1, 2)]],
            [k[(2, 0)], k[(2, 1)], k[(2, 2)]],
        ],
    )
}

/// Issue 17's bench: the seed's error magnitudes, an encoder of 1" noise read to 0.36",
/// readings' noise 2e-6 V, ideal voltmeters (their calibration errors are the same whatever the
/// estimator and would hide the angles' effect).
fn issue_17_tolerances() -> BenchTolerances {
    BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        voltmeters: [trical_solver::uncertainty::VoltmeterAccuracy::ideal(); 3],
        ..BenchTolerances::seed()
    }
}

/// Medians of the worst |g_p - g| over 2000 attitudes against the true block.
#[derive(Debug)]
struct WorstG {
    /// The mounting-aware estimator with the angles as measurements (the default).
    angles_estimated: f64,
    /// The same estimator taking the recorded angles as exact (before issue 17).
    angles_exact: f64,
    /// The magnitude-only peer (NaN on a plan it cannot solve).
    peer: f64,
}

/// [`WorstG`] over `benches` seeded benches drawn from `tolerances` (noise 2e-6 V), the
/// estimator's priors from `stated`.
fn worst_g_medians(
    plan: &TestPlan,
    tolerances: &BenchTolerances,
    stated: &BenchTolerances,
    benches: u64,
) -> WorstG {
    let truth = typical_block();
    let directions = trical_solver::gravity::sphere_directions(2000);
    let options = SolveOptions {
        tolerances: *tolerances,
        ..SolveOptions::default()
    };
    let estimator = SolverKind::MountingAware.estimator_for(stated);
    let exact = trical_solver::MountingAware {
        angles: None,
        ..trical_solver::MountingAware::default()
    };
    let mut ours = Vec::new();
    let mut exact_angles = Vec::new();
    let mut peer = Vec::new();
    for bench in 0..benches {
        let mut rng = ChaCha8Rng::seed_from_u64(1717);
        rng.set_stream(bench);
        let test = sample_from_tolerances(truth, &plan.mountings(), tolerances, 2e-6, &mut rng);
        let readings = test.readings(plan, &mut rng);
        let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
        let worst = |c: &trical_solver::Coefficients| {
            trical_solver::gravity::worst_gravity_error_g(&truth, c, &directions).unwrap()
        };
        ours.push(worst(&solution.coefficients));
        exact_angles.push(worst(
            &solve(&exact, &readings, &options).unwrap().coefficients,
        ));
        if plan.mountings().len() > 2 {
            peer.push(worst(&magnitude_only_fit(&readings)));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    WorstG {
        angles_estimated: median(ours),
        angles_exact: median(exact_angles),
        peer: if peer.is_empty() {
            f64::NAN
        } else {
            median(peer)
        },
    }
}

/// Issue 17: on the seed's bench with a 1" encoder (40 benches), the angles estimated as
/// measurements bring the extended plan's median worst |g_p - g| below both the same estimator
/// with the angles taken as exact and the magnitude-only peer, and the standard plan is no worse
/// than the 1.42e-4 g it had. (Measured: 1.55e-6 against 2.40e-6 exact and 1.75e-6 peer; the
/// issue's 1.0e-6 is the noise floor with an exact encoder, out of reach of 81 readings at
/// 2e-6 V with 1" angles: see the README.)
#[test]
fn angles_as_measurements_beat_exact_angles_and_the_magnitude_only_peer() {
    let tolerances = issue_17_tolerances();
    let extended = worst_g_medians(&TestPlan::extended(), &tolerances, &tolerances, 40);
    let standard = worst_g_medians(&TestPlan::standard(), &tolerances, &tolerances, 40);
    eprintln!("extended: {extended:?}\nstandard: {standard:?}");
    assert!(
        extended.angles_estimated <= 0.75 * extended.angles_exact,
        "{extended:?}"
    );
    assert!(extended.angles_estimated < extended.peer, "{extended:?}");
    assert!(extended.angles_estimated <= 2.0e-6, "{extended:?}");
    assert!(standard.angles_estimated <= 1.42e-4, "{standard:?}");
    assert!(
        standard.angles_estimated <= standard.angles_exact * 1.02,
        "{standard:?}"
    );
}

/// With an exact encoder the estimator told so (priors of zero) is the exact-angle estimator,
/// and told 1" it loses only what a 1" prior must: the angles' priors are the stand's setting,
/// not a constant.
#[test]
fn the_angle_priors_follow_the_stated_encoder() {
    let exact = BenchTolerances {
        encoder_noise_arcsec: 0.0,
        encoder_resolution_arcsec: 0.0,
        ..issue_17_tolerances()
    };
    let told_exact = worst_g_medians(&TestPlan::extended(), &exact, &exact, 20);
    let told_one = worst_g_medians(&TestPlan::extended(), &exact, &issue_17_tolerances(), 20);
    eprintln!("exact encoder: told exact {told_exact:?}, told 1\" {told_one:?}");
    assert_eq!(told_exact.angles_estimated, told_exact.angles_exact);
    assert!(told_exact.angles_exact <= 1.3e-6, "{told_exact:?}");
    assert!(told_one.angles_estimated > told_exact.angles_estimated);
    assert!(told_one.angles_estimated < 2.0 * told_exact.angles_estimated);
}

/// The GUM budget stays honest with the angles as nuisance parameters where they matter most:
/// ideal voltmeters (so the angles' errors are a large part of every budget), a 1" encoder read
/// to 0.36", 1000 benches per plan: RMS z within [0.8, 1.25] and U covering 93-97 %.
#[test]
fn uncertainties_stay_honest_when_the_angles_are_estimated() {
    let tolerances = issue_17_tolerances();
    let mut failures = Vec::new();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        let z = honesty_z(&plan, SolverKind::MountingAware, &tolerances, 1000, 17);
        let (rms, covered) = z_summary(&z);
        eprintln!(
            "{}: rms z {:.2?}\n   share within U {:.3?}",
            plan.name, rms, covered
        );
        failures.extend(honesty_failures(&plan.name, &rms, &covered));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A stop whose encoder reading is off (a slipped head, a misread: 30" and 5 degrees) is the
/// one suspect stop, its correction takes up the slip within 5" (Huber's prior: the pull back
/// to the reading is bounded), and the calibration stays as good as the clean one; on 40 clean
/// benches no stop is suspect.
#[test]
fn a_slipped_angle_is_flagged_and_corrected() {
    let tolerances = issue_17_tolerances();
    let plan = TestPlan::extended();
    let truth = typical_block();
    let options = SolveOptions {
        tolerances,
        ..SolveOptions::default()
    };
    let estimator = SolverKind::MountingAware.estimator_for(&tolerances);
    let mut false_alarms = 0;
    for bench in 0..40 {
        let mut rng = ChaCha8Rng::seed_from_u64(3030);
        rng.set_stream(bench);
        let test = sample_from_tolerances(truth, &plan.mountings(), &tolerances, 2e-6, &mut rng);
        let readings = test.readings(&plan, &mut rng);
        let clean = solve(estimator.as_ref(), &readings, &options).unwrap();
        let corrections = &clean.bench.as_ref().unwrap().angle_corrections;
        assert_eq!(corrections.len(), readings.len());
        false_alarms += corrections.iter().filter(|c| c.suspect).count();
        let directions = trical_solver::gravity::sphere_directions(2000);
        let clean_worst =
            trical_solver::gravity::worst_gravity_error_g(&truth, &clean.coefficients, &directions)
                .unwrap();
        // The first bench again, with one stop's reading slipped by 30" and by 5 degrees.
        let slips: &[f64] = if bench == 0 {
            &[30.0, 5.0 * 3600.0]
        } else {
            &[]
        };
        for &slip_arcsec in slips {
            let slipped = 40;
            let mut readings = readings.clone();
            *readings[slipped].phi_read_deg.as_mut().unwrap() += slip_arcsec / 3600.0;
            let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
            let corrections = &solution.bench.as_ref().unwrap().angle_corrections;
            let suspect: Vec<usize> = corrections
                .iter()
                .filter(|c| c.suspect)
                .map(|c| c.row)
                .collect();
            assert_eq!(suspect, vec![slipped], "{corrections:#?}");
            let c = corrections[slipped];
            let before = clean.bench.as_ref().unwrap().angle_corrections[slipped];
            // The correction undoes the slip on top of what the clean stop needed.
            let found = c.correction_arcsec - before.correction_arcsec;
            let worst = trical_solver::gravity::worst_gravity_error_g(
                &truth,
                &solution.coefficients,
                &directions,
            )
            .unwrap();
            eprintln!(
                "slip of {slip_arcsec}\": correction {c:?}, found {found:.2}\"; worst |g_p - g| \
                 {worst:.3e} g (clean {clean_worst:.3e} g)"
            );
            assert!((found + slip_arcsec).abs() < 5.0, "{c:?}");
            assert!(c.normalized.abs() > 20.0, "{c:?}");
            assert!(
                worst < 1.5 * clean_worst.max(1e-6),
                "{worst:e} vs {clean_worst:e}"
            );
            let report =
                trical_solver::report::SolutionReport::new(&solution, &readings, 9.81).unwrap();
            assert_eq!(report.suspect_angles, vec![slipped + 1]);
            assert!(
                solution
                    .notes
                    .iter()
                    .any(|n| n.contains("suspect angles")
                        && n.contains(&format!("row {}", slipped + 1))),
                "{:#?}",
                solution.notes
            );
        }
    }
    assert!(
        false_alarms <= 1,
        "{false_alarms} false alarms on 40 clean benches"
    );
}

/// The residual spreads the mounting-aware estimator reports are the residuals' own: over 300
/// benches, the sum of squared residuals over the rows' noise equals the sum of the spreads
/// squared (`sum (1 - h)`, the degrees of freedom the angles and the other parameters leave)
/// within 2 % (its chi-square spread is 0.65 %), and within 8 % on the rows the angles take
/// most from (spread squared below 0.5).
#[test]
fn residual_spreads_match_the_residuals() {
    let tolerances = issue_17_tolerances();
    let plan = TestPlan::extended();
    let estimator = SolverKind::MountingAware.estimator_for(&tolerances);
    let (mut chi2, mut expected) = (0.0, 0.0);
    let (mut chi2_low, mut expected_low) = (0.0, 0.0);
    for bench in 0..300 {
        let mut rng = ChaCha8Rng::seed_from_u64(6060);
        rng.set_stream(bench);
        let test = sample_from_tolerances(
            typical_block(),
            &plan.mountings(),
            &tolerances,
            2e-6,
            &mut rng,
        );
        let readings = test.readings(&plan, &mut rng);
        let fit = trical_solver::Estimator::fit(estimator.as_ref(), &readings).unwrap();
        let spread = fit.residual_spread.as_ref().unwrap();
        for (k, r) in readings.iter().enumerate() {
            let predicted = fit.predicted_v[k].unwrap();
            let sigma = r.std_of_mean_v().unwrap();
            for c in 0..3 {
                let z2 = ((r.u_v[c] - predicted[c]) / sigma[c]).powi(2);
                let s2 = spread[k][c].powi(2);
                chi2 += z2;
                expected += s2;
                if s2 < 0.5 {
                    chi2_low += z2;
                    expected_low += s2;
                }
            }
        }
    }
    eprintln!(
        "chi2 {chi2:.0} against {expected:.0}; rows the angles take most from: {chi2_low:.0} \
         against {expected_low:.0}"
    );
    assert!((chi2 / expected - 1.0).abs() < 0.02, "{chi2} {expected}");
    assert!(expected_low > 1000.0);
    assert!(
        (chi2_low / expected_low - 1.0).abs() < 0.08,
        "{chi2_low} {expected_low}"
    );
}

/// Without an encoder each stop's angle is the commanded one, known to alpha4 (10", three
/// sigma): the estimator corrects those angles from the voltages too, which brings the extended
/// plan's median worst |g_p - g| far below the same estimator taking them as exact, and the
/// budget stays honest (300 benches: RMS z within [0.8, 1.25], U covering 93-97 %).
#[test]
fn without_an_encoder_the_commanded_angles_are_corrected_and_the_budget_stays_honest() {
    let tolerances = BenchTolerances {
        encoder_noise_arcsec: 0.0,
        encoder_resolution_arcsec: 0.0,
        ..issue_17_tolerances()
    };
    let plan = TestPlan::extended();
    let truth = typical_block();
    let options = SolveOptions {
        tolerances,
        ..SolveOptions::default()
    };
    let estimator = SolverKind::MountingAware.estimator_for(&tolerances);
    let exact = trical_solver::MountingAware {
        angles: None,
        ..trical_solver::MountingAware::default()
    };
    let directions = trical_solver::gravity::sphere_directions(2000);
    let (mut corrected, mut taken_exact) = (Vec::new(), Vec::new());
    let mut z: Vec<[(f64, f64); 12]> = Vec::new();
    for bench in 0..300 {
        let mut rng = ChaCha8Rng::seed_from_u64(4040);
        rng.set_stream(bench);
        let mut test =
            sample_from_tolerances(truth, &plan.mountings(), &tolerances, 2e-6, &mut rng);
        test.encoder = false;
        let readings = test.readings(&plan, &mut rng);
        assert!(readings.iter().all(|r| r.phi_read_deg.is_none()));
        let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
        let u = solution.uncertainty.as_ref().unwrap();
        let (est, t) = (solution.coefficients.to_array(), truth.to_array());
        z.push(std::array::from_fn(|i| {
            ((est[i] - t[i]) / u.standard(i), u.budget[i].coverage_factor)
        }));
        if bench < 40 {
            let worst = |c: &trical_solver::Coefficients| {
                trical_solver::gravity::worst_gravity_error_g(&truth, c, &directions).unwrap()
            };
            corrected.push(worst(&solution.coefficients));
            taken_exact.push(worst(
                &solve(&exact, &readings, &options).unwrap().coefficients,
            ));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let (corrected, taken_exact) = (median(corrected), median(taken_exact));
    let (rms, covered) = z_summary(&z);
    eprintln!(
        "no encoder: median worst {corrected:.3e} g corrected, {taken_exact:.3e} g taken as \
         exact\n   rms z {rms:.2?}\n   share within U {covered:.3?}"
    );
    assert!(
        corrected < 0.5 * taken_exact,
        "{corrected:e} vs {taken_exact:e}"
    );
    let failures = honesty_failures("no encoder", &rms, &covered);
    assert!(failures.is_empty(), "{failures:#?}");
}
