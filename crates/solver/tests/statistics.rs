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

/// z = (estimate - truth) / u of every coefficient over `benches` stands drawn from
/// `tolerances`, solved by `solver` with those tolerances.
fn honesty_z(
    plan: &TestPlan,
    solver: SolverKind,
    tolerances: &BenchTolerances,
    benches: u64,
    seed: u64,
) -> Vec<[f64; 12]> {
    let truth = typical_block();
    let options = SolveOptions {
        tolerances: *tolerances,
        ..SolveOptions::default()
    };
    let estimator = solver.estimator();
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
            std::array::from_fn(|i| (est[i] - t[i]) / u.standard(i))
        })
        .collect()
}

/// Per coefficient: RMS of z, and the share of |z| <= 2.
fn z_summary(z: &[[f64; 12]]) -> ([f64; 12], [f64; 12]) {
    let n = z.len() as f64;
    let rms = std::array::from_fn(|i| (z.iter().map(|z| z[i] * z[i]).sum::<f64>() / n).sqrt());
    let within = std::array::from_fn(|i| z.iter().filter(|z| z[i].abs() <= 2.0).count() as f64 / n);
    (rms, within)
}

/// The seed's bench as a lab states it, with a 1" encoder quantised to 0.36".
fn seed_bench_tolerances() -> BenchTolerances {
    BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        ..BenchTolerances::seed()
    }
}

/// The honesty test of the GUM budget: over 200 stands drawn from the seed's tolerances (and a
/// 34401A per channel), every coefficient's z = (estimate - truth) / u has an RMS within
/// [0.8, 1.25], for every estimator on the standard and the extended plan, and the expanded
/// uncertainty (k = 2 here) covers at least 93 % of the benches for every coefficient.
///
/// Coefficients whose error is dominated by one rectangular source (a voltmeter's gain on a
/// scale factor, one bracket axis on a cross term of the closed form) are near-rectangular
/// themselves, so their |z| never exceeds about 1.8: the coverage is then above 95 %, which the
/// GUM's k = 2 states conservatively. The near-normal case is checked by the next test.
#[test]
fn uncertainties_are_honest_for_every_estimator_and_plan() {
    let tolerances = seed_bench_tolerances();
    let mut failures = Vec::new();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        for solver in SolverKind::ALL {
            let z = honesty_z(&plan, solver, &tolerances, 200, 11);
            let (rms, within) = z_summary(&z);
            eprintln!(
                "{} {solver}: rms z {:?}\n   share |z| <= 2: {:?}",
                plan.name,
                rms.map(|v| (v * 100.0).round() / 100.0),
                within.map(|v| (v * 100.0).round() / 100.0)
            );
            for i in 0..12 {
                if !(0.8..=1.25).contains(&rms[i]) || within[i] < 0.93 {
                    failures.push(format!(
                        "{} {solver} {}: rms z {:.2}, share within 2 {:.3}",
                        plan.name, COEFFICIENT_NAMES[i], rms[i], within[i]
                    ));
                }
            }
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
            let all: Vec<f64> = z.iter().flatten().copied().collect();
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
