//! Solving a test: [`solve`] runs an estimator ([`crate::estimate`]) and the post-processing
//! every estimator shares ([`pipeline`]): residuals ([`residuals`]), outliers, chi-square, drift
//! per pass, the GUM uncertainty ([`crate::uncertainty::evaluate`]) and the fit's
//! [`diagnosis`].

pub mod diagnosis;
mod pipeline;
mod residuals;

pub use pipeline::{missing_stops, pass_drift, solve, ModelSelection, Solution, SolveOptions};
pub use residuals::{PassDrift, RowResidual};
