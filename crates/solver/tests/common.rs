//! Helpers shared by the solver's integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use trical_solver::gravity::{sphere_directions, worst_gravity_error_g};
use trical_solver::{Coefficients, Reading};

/// The repository's copy of `shared/vectors`.
pub fn vectors_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/vectors")
}

/// Readings of a test vector.
pub fn vector_readings(name: &str) -> Vec<Reading> {
    let file = std::fs::File::open(vectors_dir().join(format!("{name}.csv"))).unwrap();
    trical_readings::parse(file).unwrap().readings
}

/// The true coefficients of a test vector.
pub fn vector_truth(name: &str) -> Coefficients {
    let text = std::fs::read_to_string(vectors_dir().join(format!("{name}.truth.json"))).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let u0: Vec<f64> = serde_json::from_value(json["u0_v"].clone()).unwrap();
    let k: Vec<Vec<f64>> = serde_json::from_value(json["k_v_per_g"].clone()).unwrap();
    Coefficients::new(
        [u0[0], u0[1], u0[2]],
        [
            [k[0][0], k[0][1], k[0][2]],
            [k[1][0], k[1][1], k[1][2]],
            [k[2][0], k[2][1], k[2][2]],
        ],
    )
}

/// The vectors' "worst |g_p - g|" over many attitudes.
pub fn worst_g(truth: &Coefficients, estimate: &Coefficients) -> f64 {
    worst_gravity_error_g(truth, estimate, &sphere_directions(2000)).unwrap()
}
