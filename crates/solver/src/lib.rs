//! # trical-solver
//!
//! The mathematics of calibrating a triaxial block of navigation accelerometers on a one-axis
//! rotary stand, following `shared/method.md`: the 12-coefficient model, the mountings and test
//! plans, three estimators (the seed's closed form, linear least squares, and a mounting-aware
//! least squares that also estimates the bench's own errors), the gravity check, and an error
//! budget. Pure computation: no I/O, no async.
//!
//! Units are in the names: volts (`_v`), V/g (`_v_per_g`), units of local g (`_g`), degrees
//! (`_deg`), arc-seconds (`_arcsec`), radians (`_rad`).
//!
//! Modules, in dependency order: [`units`], [`model`], [`geometry`], [`plan`],
//! [`second_order`] (the model's quadratic terms), [`observability`], [`reading`], [`estimate`], [`gravity`], [`report`], [`simulate`],
//! [`budget`], [`sweep`] (a plan at several chamber set points), [`thermal`] (temperature
//! models across a sweep), [`uncertainty`] (the GUM budget of a solution, type A and B, for
//! every estimator).

pub mod budget;
pub mod comparison;
pub mod coverage;
pub mod estimate;
pub mod geometry;
pub mod gravity;
mod linalg;
pub mod model;
pub mod observability;
pub mod pass_check;
pub mod plan;
pub mod reading;
pub mod report;
pub mod second_order;
pub mod settling;
pub mod simulate;
pub mod solve;
pub mod sweep;
pub mod thermal;
pub mod thermal_referral;
pub mod tolerances;
pub mod uncertainty;
pub mod units;

pub use estimate::{
    AngleCorrection, AnglePriors, BenchEstimate, ClosedForm, Estimator, LeastSquares,
    MountingAware, SolveError, SolverKind,
};
pub use geometry::{BenchErrors, Mounting};
pub use linalg::Singular;
pub use model::{Axis, Coefficients, NonOrthogonality};
pub use plan::{Stop, TestPlan};
pub use reading::{Reading, StopSettling};
pub use second_order::{ModelKind, SecondOrder};
pub use solve::{solve, ModelSelection, Solution, SolveOptions};
