//! Every stop at its own temperature: a sweep's readings referred, stop by stop, from the
//! block temperature each was taken at to its set point's mean temperature, by the temperature
//! model itself, so that a block still moving toward the chamber while a set point is measured
//! does not leave a drift inside each pass (which projects onto the harmonics that carry the
//! cross terms, and which no per-set-point budget knows of).
//!
//! The joint fit is the fixed point of two steps (see [`refer_readings`] and the caller's
//! loop, `trical_report::ThermalSection::fit_sweep`): each set point solved from its readings
//! referred to its temperature `T_p` by the current model, `U_s' = U_s - (c(T_s) - c(T_p)) .
//! (1, a_s)`, then the temperature model fitted to those solutions. The referral is linear in
//! the model, so the fixed point is the least-squares solution of one problem in which each
//! coefficient is a polynomial in `T - T_ref` evaluated at each stop's own temperature, to the
//! first order in the spread of temperatures within a set point (the only approximation: the
//! attitude `a_s` is the nominal one, the bench's arc-seconds leaving a relative 1e-4 of a
//! correction that is itself small).
//!
//! Each stop's temperature carries its own uncertainty ([`StopTemperatureBudget`]): the
//! sensor's resolution and the change of temperature within the stop (bounded by the change
//! between its neighbours). Through the model's derivative at the stop's attitude they become
//! a voltage uncertainty, added to the stop's standard error, so the fit weighs a stop taken
//! while the block moves fast as it deserves and the budget says how much the temperatures
//! cost.
//!
//! Invariant: a referred reading differs from the original only in `u_v` and `std_v`; the
//! plan's row order and every other field are kept, so residuals, outliers and the journal
//! still name the stop.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::geometry::BenchErrors;
use crate::model::COEFFICIENT_COUNT;
use crate::reading::Reading;
use crate::thermal::ThermalModel;

/// The standard uncertainty of one stop's block temperature, degrees Celsius, by component.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StopTemperatureBudget {
    /// The sensor's resolution, `r / sqrt(12)`.
    pub resolution_c: f64,
    /// The block's change within the stop: the neighbours' half difference as a rectangular
    /// bound over the stop, `|T_next - T_prev| / 2 / sqrt(12)` (the end stops: their one
    /// neighbour's difference).
    pub within_stop_c: f64,
}

impl StopTemperatureBudget {
    /// The combined standard uncertainty, C.
    pub fn combined_c(&self) -> f64 {
        self.resolution_c.hypot(self.within_stop_c)
    }
}

/// Each stop's temperature budget for one set point's readings in the order they were taken
/// (a stop's neighbours are those of its own mounting: the block was remounted between two
/// visits of a set point): `None` when a reading has no temperature.
pub fn stop_temperature_budgets(
    readings: &[Reading],
    resolution_c: f64,
) -> Option<Vec<StopTemperatureBudget>> {
    let t: Vec<f64> = readings
        .iter()
        .map(|r| r.temperature_c)
        .collect::<Option<_>>()?;
    let n = t.len();
    Some(
        (0..n)
            .map(|i| {
                let same = |j: usize| readings[j].mounting == readings[i].mounting;
                let before = i.checked_sub(1).filter(|&j| same(j));
                let after = (i + 1 < n).then_some(i + 1).filter(|&j| same(j));
                let change = match (before, after) {
                    (Some(p), Some(q)) => (t[q] - t[p]).abs() / 2.0,
                    (Some(p), None) => (t[i] - t[p]).abs(),
                    (None, Some(q)) => (t[q] - t[i]).abs(),
                    (None, None) => 0.0,
                };
                StopTemperatureBudget {
                    resolution_c: resolution_c / 12f64.sqrt(),
                    within_stop_c: change / 12f64.sqrt(),
                }
            })
            .collect(),
    )
}

/// The 12 coefficients' polynomials at `temperature_c`, without the range check of
/// [`ThermalModel::evaluate`] (a stop may lie a little outside the set points' means).
fn coefficients_at(model: &ThermalModel, temperature_c: f64) -> [f64; COEFFICIENT_COUNT] {
    let mut out = [0.0; COEFFICIENT_COUNT];
    for (value, m) in out.iter_mut().zip(&model.models) {
        *value = m.value(temperature_c, model.reference_c);
    }
    out
}

/// The 12 coefficients' derivatives in temperature at `temperature_c`, per C.
fn derivatives_at(model: &ThermalModel, temperature_c: f64) -> [f64; COEFFICIENT_COUNT] {
    let dt = temperature_c - model.reference_c;
    let mut out = [0.0; COEFFICIENT_COUNT];
    for (value, m) in out.iter_mut().zip(&model.models) {
        *value = m
            .terms
            .iter()
            .enumerate()
            .skip(1)
            .map(|(k, c)| k as f64 * c * dt.powi(k as i32 - 1))
            .sum();
    }
    out
}

/// `c` (U0x..U0z, Kxx..Kzz) applied to the specific force `a_g`: `U0 + K a`.
fn apply(c: &[f64; COEFFICIENT_COUNT], a_g: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| c[i] + (0..3).map(|j| c[3 + 3 * i + j] * a_g[j]).sum::<f64>())
}

/// One set point's readings referred to `to_c` by `model` (module doc): each reading's
/// voltages moved by `-(c(T_s) - c(to_c)) . (1, a_s)`, and, when `budgets` are given (one per
/// reading), its standard deviation widened so that its standard error includes the
/// temperature's, `|dc/dT(T_s) . (1, a_s)| u(T_s)`. A reading without a temperature is kept
/// as it is.
pub fn refer_readings(
    readings: &[Reading],
    model: &ThermalModel,
    to_c: f64,
    budgets: Option<&[StopTemperatureBudget]>,
) -> Vec<Reading> {
    let nominal = BenchErrors::default();
    let at_target = coefficients_at(model, to_c);
    readings
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let Some(t) = r.temperature_c else {
                return r.clone();
            };
            let a = nominal.specific_force(r.mounting, r.phi_used_deg());
            let shift = apply(&coefficients_at(model, t), &a) - apply(&at_target, &a);
            let mut referred = r.clone();
            for c in 0..3 {
                referred.u_v[c] -= shift[c];
            }
            if let (Some(std), Some(budget)) = (r.std_v, budgets.and_then(|b| b.get(i))) {
                let rate = apply(&derivatives_at(model, t), &a);
                let n = f64::from(r.n_samples.max(1));
                let u_t = budget.combined_c();
                referred.std_v = Some(std::array::from_fn(|c| {
                    (std[c].powi(2) + n * (rate[c] * u_t).powi(2)).sqrt()
                }));
            }
            referred
        })
        .collect()
}
