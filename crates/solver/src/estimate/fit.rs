//! What every estimator speaks: [`SolverKind`], the [`Estimator`] trait, the [`Fit`] it
//! returns (with its [`BenchEstimate`]), [`SolveError`] and the 12x12 [`Covariance12`].

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use nalgebra::{SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::estimate::angles::AngleCorrection;
use crate::geometry::Mounting;
use crate::model::{Coefficients, ModelError, COEFFICIENT_COUNT};
use crate::observability::Unobservable;
use crate::reading::Reading;

/// A 12x12 covariance in the order of [`crate::model::COEFFICIENT_NAMES`].
pub type Covariance12 = SMatrix<f64, COEFFICIENT_COUNT, COEFFICIENT_COUNT>;

/// Which estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// The seed's closed-form formulas (method.md section 3).
    ClosedForm,
    /// Linear least squares on every reading.
    LeastSquares,
    /// Least squares with the bench's errors as nuisance parameters.
    MountingAware,
}

impl SolverKind {
    /// All kinds.
    pub const ALL: [SolverKind; 3] = [
        SolverKind::ClosedForm,
        SolverKind::LeastSquares,
        SolverKind::MountingAware,
    ];

    /// `closed-form`, `least-squares` or `mounting-aware`.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::ClosedForm => "closed-form",
            SolverKind::LeastSquares => "least-squares",
            SolverKind::MountingAware => "mounting-aware",
        }
    }
}

impl fmt::Display for SolverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SolverKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown solver {s:?}: expected closed-form, least-squares or mounting-aware"
                )
            })
    }
}

/// Why readings could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// No readings at all.
    #[error("there are no readings to solve")]
    Empty,
    /// A value is NaN or infinite.
    #[error("row {} has a non-finite {field} ({value})", row + 1)]
    NonFinite {
        /// 0-based row index.
        row: usize,
        /// The column.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The readings cannot determine every coefficient.
    #[error("{0}")]
    Unobservable(Unobservable),
    /// The closed form needs stops that are not there.
    #[error("the closed form needs every position 1..9 of M1 and of M2; missing: {}", missing.join(", "))]
    MissingPositions {
        /// Such as `M1 position 4`.
        missing: Vec<String>,
    },
    /// The closed form's formulas assume position `l` at `(l - 1) * 45` degrees.
    #[error("row {} is {mounting} position {position} at {phi_set_deg} deg, but the closed form needs position {position} at {expected_deg} deg", row + 1)]
    AngleMismatch {
        /// 0-based row index.
        row: usize,
        /// Mounting of the row.
        mounting: Mounting,
        /// Position of the row.
        position: u32,
        /// Its set angle.
        phi_set_deg: f64,
        /// The angle the position needs.
        expected_deg: f64,
    },
    /// The closed form needs the plan's every stop of M1 and M2, and some are missing.
    #[error("the closed form needs every stop of M1 and M2 in each pass; missing: {}; {}", missing.join(", "), if solvable_by.is_empty() { "no estimator can solve these readings".to_string() } else { format!("these readings can be solved by {}", solvable_by.join(" or ")) })]
    IncompleteTest {
        /// Such as `M2 pass 2 positions 4-9`.
        missing: Vec<String>,
        /// The estimators that can solve the readings as they are.
        solvable_by: Vec<String>,
    },
    /// The second-order model was asked of an estimator that has the linear model only.
    #[error("the {solver} estimator has the linear model only: use least-squares or mounting-aware for the second-order model")]
    LinearOnly {
        /// Which estimator.
        solver: SolverKind,
    },
    /// The numerical system is singular.
    #[error(transparent)]
    Singular(#[from] crate::linalg::Singular),
    /// The solved model cannot be inverted.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An iterative solve did not converge.
    #[error(
        "the {solver} solve did not converge in {iterations} iterations (last step {last_step:e})"
    )]
    NotConverged {
        /// Which solver.
        solver: SolverKind,
        /// Iterations made.
        iterations: usize,
        /// Size of the last scaled step.
        last_step: f64,
    },
}

/// What an estimator's fit hands to the shared post-processing.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The estimated coefficients.
    pub coefficients: Coefficients,
    /// Their covariance, when the estimator gives one.
    pub covariance: Option<Covariance12>,
    /// The model's voltages per input row; `None` for rows the estimator left out.
    pub predicted_v: Vec<Option<Vector3<f64>>>,
    /// Number of fitted parameters (for the degrees of freedom).
    pub parameters: usize,
    /// The bench's errors, for estimators that estimate them.
    pub bench: Option<BenchEstimate>,
    /// Remarks for the person reading the result.
    pub notes: Vec<String>,
    /// The estimator's influence matrix at this fit (12 x 3N, column `3k + c` for row `k`,
    /// channel `c`): the change of each coefficient per volt of each reading. `None` when the
    /// estimator does not give it; [`crate::uncertainty`] then finds it by refitting.
    pub influence: Option<nalgebra::DMatrix<f64>>,
    /// Each row's and channel's residual spread relative to the reading's noise,
    /// `sqrt(1 - leverage)`, when the estimator gives it: the mounting-aware estimator's
    /// angle corrections take most of a stop's tangential misfit, so its residuals differ in
    /// spread from row to row and channel to channel, and outliers are judged on residuals
    /// divided by it. `None`: every residual has the same spread.
    pub residual_spread: Option<Vec<[f64; 3]>>,
}

/// An estimator of the 12 coefficients.
pub trait Estimator {
    /// Which estimator this is.
    fn kind(&self) -> SolverKind;
    /// Fits the readings (already checked to be non-empty and finite).
    fn fit(&self, readings: &[Reading]) -> Result<Fit, SolveError>;
    /// Whether the estimator uses the encoder's angle where a row has one (else the set
    /// angle): it decides which angle error the uncertainty propagates.
    fn uses_encoder_angles(&self) -> bool {
        true
    }
    /// Fits the second-order model ([`crate::second_order`]): the 12 coefficients and the
    /// quadratic terms the readings determine. The default refuses: the estimator is linear.
    fn fit_second_order(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        let _ = readings;
        Err(SolveError::LinearOnly {
            solver: self.kind(),
        })
    }
}

/// The bench's own errors as the mounting-aware estimator sees them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchEstimate {
    /// Rotation of the block away from each nominal mounting (rotation vector in block axes),
    /// arc-seconds.
    pub mounting_rotation_arcsec: BTreeMap<Mounting, [f64; 3]>,
    /// Standard deviation of each rotation component, arc-seconds.
    pub mounting_rotation_std_arcsec: BTreeMap<Mounting, [f64; 3]>,
    /// Tilt of the shaft out of the horizontal, arc-seconds.
    pub shaft_tilt_arcsec: f64,
    /// Its standard deviation, arc-seconds.
    pub shaft_tilt_std_arcsec: f64,
    /// Parameter directions the data do not determine (held by the priors alone), each
    /// described by the parameters it moves most.
    pub undetermined: Vec<String>,
    /// Each stop's estimated angle correction, when the angles are estimated (errors in
    /// variables); `row` indexes the input readings.
    #[serde(default)]
    pub angle_corrections: Vec<AngleCorrection>,
}

/// Converts a dynamic 12x12 block of a larger covariance into a [`Covariance12`].
pub(crate) fn covariance12(cov: &nalgebra::DMatrix<f64>) -> Covariance12 {
    Covariance12::from_fn(|i, j| cov[(i, j)])
}
