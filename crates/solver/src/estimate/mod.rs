//! Estimators of the 12 coefficients from a test's readings, behind one trait ([`Estimator`],
//! [`fit`]): the seed's closed form, least squares, and the mounting-aware estimator with the
//! stops' angles as measurements ([`angles`]). What they share after the fit (residuals,
//! outliers, uncertainty, diagnosis) is [`crate::solve`]'s; nothing here knows of it.

pub mod angles;
mod closed_form;
mod fit;
mod least_squares;
mod mounting_aware;
mod select;

pub use angles::{AngleCorrection, AnglePriors};
pub use closed_form::ClosedForm;
pub use fit::{BenchEstimate, Covariance12, Estimator, Fit, SolveError, SolverKind};
pub use least_squares::LeastSquares;
pub use mounting_aware::{
    MountingAware, ANGLE_SUSPECT_SIGMA, DEFAULT_BRACKET_PRIOR_ARCSEC, DEFAULT_TILT_PRIOR_ARCSEC,
};
