//! From a [`SolverKind`] to its estimator, with its priors from the bench's tolerances.

use crate::estimate::closed_form::ClosedForm;
use crate::estimate::fit::{Estimator, SolverKind};
use crate::estimate::least_squares::LeastSquares;
use crate::estimate::mounting_aware::MountingAware;
use crate::tolerances::BenchTolerances;

impl SolverKind {
    /// The estimator with its default settings.
    pub fn estimator(self) -> Box<dyn Estimator + Send + Sync> {
        match self {
            SolverKind::ClosedForm => Box::new(ClosedForm),
            SolverKind::LeastSquares => Box::new(LeastSquares),
            SolverKind::MountingAware => Box::new(MountingAware::default()),
        }
    }

    /// The estimator with its priors taken from the bench's stated tolerances (the
    /// mounting-aware estimator's angle priors: the encoder's noise and resolution, the head's
    /// setting error); the linear estimators have no priors.
    pub fn estimator_for(self, tolerances: &BenchTolerances) -> Box<dyn Estimator + Send + Sync> {
        match self {
            SolverKind::MountingAware => Box::new(MountingAware::for_tolerances(tolerances)),
            other => other.estimator(),
        }
    }
}
