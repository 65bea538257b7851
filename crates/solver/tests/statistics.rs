//! Seeded simulations: the least-squares covariance against the spread it predicts, and the
//! mounting-aware estimator against the seed's closed form on the seed's bench.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_solver::budget::{monte_carlo, BudgetSpec};
use trical_solver::simulate::{typical_block, SimulatedTest};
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
        let solution = solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap();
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
