//! The simulator's geometry is its own (issue 37): `trical_sim::physics::specific_force` is
//! built from method.md's stand with quaternions, not from the solver's matrices. Held against
//! a truth neither wrote (the shared test vectors, made by an independent simulation of the
//! stand: their voltages are the truth's model 1 at the specific force the vectors' bench
//! errors give), and against the solver's `BenchErrors::specific_force` on random attitudes, so
//! a sign or frame error in either shows. Found so: the vectors turn a bracket by three
//! sequential angles (Z, Y, X), the solver by a rotation vector; the two differ by the squares
//! of the angles (1.2e-7 V on the extended vector), which the simulator now follows the
//! vectors in and the solver's estimators absorb in their nuisance angles.

use std::path::Path;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use trical_sim::physics::{specific_force, Attitude};
use trical_solver::geometry::{check_platform_to_block, platform_specific_force};
use trical_solver::units::arcsec_to_rad;
use trical_solver::{BenchErrors, Mounting};

#[test]
fn the_simulators_force_agrees_with_the_solvers_on_random_attitudes() {
    let mut rng = ChaCha8Rng::seed_from_u64(37);
    for _ in 0..2000 {
        // Errors far beyond a real bench's (up to a degree), so that a wrong sign cannot hide
        // below the tolerance.
        let mut errors = BenchErrors {
            shaft_tilt_arcsec: rng.random_range(-3600.0..3600.0),
            phi_zero_arcsec: rng.random_range(-3600.0..3600.0),
            ..BenchErrors::default()
        };
        for m in Mounting::ALL {
            errors
                .bracket_arcsec
                .insert(m, [(); 3].map(|_| rng.random_range(-3600.0..3600.0)));
        }
        let phi: f64 = rng.random_range(-360.0..720.0);
        for m in Mounting::ALL {
            let sim = specific_force(&errors, Attitude::Mounted(m), phi);
            let solver = errors.specific_force(m, phi);
            // The bracket's parameterisations differ by the square of its angles (three
            // sequential turns here, a rotation vector in the solver); a wrong sign or axis
            // differs by the angles themselves.
            let angle = errors.bracket_arcsec[&m].map(arcsec_to_rad);
            let second_order = angle.iter().map(|a| a * a).sum::<f64>();
            assert!(
                (sim - solver).norm() <= second_order + 1e-12,
                "{m} at {phi} deg, {errors:?}: simulator {sim} solver {solver}"
            );
            let unbracketed = BenchErrors {
                bracket_arcsec: Default::default(),
                ..errors.clone()
            };
            let (sim, solver) = (
                specific_force(&unbracketed, Attitude::Mounted(m), phi),
                unbracketed.specific_force(m, phi),
            );
            assert!(
                (sim - solver).norm() < 1e-12,
                "{m} at {phi} deg without a bracket error: simulator {sim} solver {solver}"
            );
            assert!((sim.norm() - 1.0).abs() < 1e-12);
        }
        let beta: f64 = rng.random_range(-90.0..90.0);
        let sim = specific_force(&errors, Attitude::Check { beta_deg: beta }, phi);
        let solver = check_platform_to_block(beta)
            * platform_specific_force(
                phi.to_radians() + arcsec_to_rad(errors.phi_zero_arcsec),
                arcsec_to_rad(errors.shaft_tilt_arcsec),
            );
        assert!(
            (sim - solver).norm() < 1e-12,
            "check at beta {beta}: {sim} vs {solver}"
        );
    }
}

/// The simulator's force reproduces a vector's voltages: `U = u0 + K f` with the vector's
/// truth and bench errors at each row's encoder angle, within the file's nine decimals.
fn reproduces(vector: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/vectors");
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join(format!("{vector}.truth.json"))).unwrap(),
    )
    .unwrap();
    let file = std::fs::File::open(dir.join(format!("{vector}.csv"))).unwrap();
    let readings = trical_readings::parse(file).unwrap().readings;
    let u0 = Vector3::from_fn(|i, _| truth["u0_v"][i].as_f64().unwrap());
    let k = nalgebra::Matrix3::from_fn(|i, j| truth["k_v_per_g"][i][j].as_f64().unwrap());
    let bench = &truth["bench_arcsec"];
    let mut errors = BenchErrors {
        shaft_tilt_arcsec: bench["alpha1"].as_f64().unwrap_or(0.0),
        phi_zero_arcsec: bench["alpha2"].as_f64().unwrap_or(0.0),
        ..BenchErrors::default()
    };
    for m in Mounting::ALL {
        if let Some(a) = bench["alpha3"][m.name()].as_array() {
            errors
                .bracket_arcsec
                .insert(m, [0, 1, 2].map(|i| a[i].as_f64().unwrap()));
        }
    }
    assert!(!readings.is_empty());
    let mut worst: f64 = 0.0;
    for r in &readings {
        let f = specific_force(&errors, Attitude::Mounted(r.mounting), r.phi_used_deg());
        let u = u0 + k * f;
        for c in 0..3 {
            worst = worst.max((u[c] - r.u_v[c]).abs());
        }
    }
    eprintln!("{vector}: worst |U_sim - U_vector| {worst:.2e} V");
    assert!(
        worst < 1e-9,
        "{vector}: the simulator's force is off by {worst:e} V"
    );
}

#[test]
fn the_simulators_force_reproduces_the_independent_vectors_with_bench_errors() {
    reproduces("extended-bench-errors");
}

#[test]
fn the_simulators_force_reproduces_the_independent_perfect_vector() {
    reproduces("standard-perfect");
}
