//! The shared test vectors (an independent simulation of the stand) pin this crate's
//! conventions to method.md's.

mod common;

use common::{vector_readings, vector_truth, worst_g};
use trical_solver::{solve, ClosedForm, LeastSquares, MountingAware, SolveOptions};

#[test]
fn standard_perfect_closed_form_and_least_squares_recover_the_truth() {
    let readings = vector_readings("standard-perfect");
    let truth = vector_truth("standard-perfect").to_array();
    for solution in [
        solve(&ClosedForm, &readings, &SolveOptions::default()).unwrap(),
        solve(&LeastSquares, &readings, &SolveOptions::default()).unwrap(),
    ] {
        for (i, (got, want)) in solution
            .coefficients
            .to_array()
            .iter()
            .zip(truth)
            .enumerate()
        {
            assert!(
                (got - want).abs() < 1e-9,
                "{} coefficient {i}: {got} vs {want}",
                solution.solver
            );
        }
        assert!(solution.outliers.is_empty(), "{:?}", solution.outliers);
    }
}

#[test]
fn extended_bench_errors_mounting_aware_passes_the_gravity_criterion_to_1e_8() {
    let readings = vector_readings("extended-bench-errors");
    let truth = vector_truth("extended-bench-errors");
    let solution = solve(
        &MountingAware::default(),
        &readings,
        &SolveOptions::default(),
    )
    .unwrap();
    let worst = worst_g(&truth, &solution.coefficients);
    assert!(worst < 1e-8, "worst |g_p - g| = {worst:e}");
    let bench = solution.bench.unwrap();
    // The vector's levelling error alpha1 is 2.79"; the tilt is observable with three mountings.
    assert!(
        (bench.shaft_tilt_arcsec - 2.7921).abs() < 0.01,
        "tilt {}",
        bench.shaft_tilt_arcsec
    );
    // alpha3 is recovered up to one rotation common to all mountings (the truth's order is
    // M1, M2, M3, as is the estimate's map).
    let truth_rotations = [
        [76.36598110712043, 88.98580650938095, 76.0040240038002],
        [-60.78427701605165, 16.212800419768286, 40.61575351151791],
        [75.4139364997917, -63.646124359116385, 20.27074431047609],
    ];
    let estimated: Vec<[f64; 3]> = bench.mounting_rotation_arcsec.values().copied().collect();
    let common: Vec<f64> = (0..3)
        .map(|j| estimated[0][j] - truth_rotations[0][j])
        .collect();
    for (m, truth_m) in truth_rotations.iter().enumerate() {
        for j in 0..3 {
            let offset = estimated[m][j] - truth_m[j];
            // alpha2 (0.40") is a rotation about the shaft, absorbed by each mounting's rotation
            // about its own shaft axis, so the offsets agree to within alpha2.
            assert!(
                (offset - common[j]).abs() < 0.45,
                "mounting {m} axis {j}: {offset} vs {}",
                common[j]
            );
        }
    }
    // The common rotation is carried by the priors only, and is reported so.
    assert!(!bench.undetermined.is_empty());
    // The closed form on the same readings is two orders of magnitude worse.
    let closed = solve(&ClosedForm, &readings, &SolveOptions::default()).unwrap();
    assert!(worst_g(&truth, &closed.coefficients) > 100.0 * worst.max(1e-10));
    assert!(closed.notes.iter().any(|n| n.contains("M3")));
}

#[test]
fn standard_seed_bench_closed_form_matches_the_seed() {
    let readings = vector_readings("standard-seed-bench");
    let truth = vector_truth("standard-seed-bench");
    let solution = solve(&ClosedForm, &readings, &SolveOptions::default()).unwrap();
    let worst = worst_g(&truth, &solution.coefficients);
    assert!(
        (1e-4..=4e-4).contains(&worst),
        "worst |g_p - g| = {worst:e}"
    );
}
