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
//! sensor's resolution, the change of temperature within the stop (bounded by the change
//! between its neighbours) and the sensing elements' lag behind the sensor while the block
//! moves (the block's rate between the neighbours times the configured lag). Through the model's derivative at the stop's attitude they become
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
    /// The sensing elements' lag behind the sensor: the block's rate between the neighbours
    /// (their temperatures over their time stamps' difference) times
    /// [`crate::thermal::ThermalOptions::sensor_lag_s`], as a rectangular bound, `|dT/dt|
    /// lag / sqrt(3)`; 0 without a lag or without time stamps that tell the rate.
    #[serde(default)]
    pub lag_c: f64,
}

impl StopTemperatureBudget {
    /// The combined standard uncertainty, C.
    pub fn combined_c(&self) -> f64 {
        self.resolution_c
            .hypot(self.within_stop_c)
            .hypot(self.lag_c)
    }

    /// The budget with only the components `keep` names (the others 0): how much one
    /// component alone costs a slope.
    pub fn only(&self, keep: TemperatureComponent) -> StopTemperatureBudget {
        StopTemperatureBudget {
            resolution_c: if keep == TemperatureComponent::Resolution {
                self.resolution_c
            } else {
                0.0
            },
            within_stop_c: if keep == TemperatureComponent::WithinStop {
                self.within_stop_c
            } else {
                0.0
            },
            lag_c: if keep == TemperatureComponent::Lag {
                self.lag_c
            } else {
                0.0
            },
        }
    }
}

/// The named components of a stop's temperature uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TemperatureComponent {
    /// The sensor's resolution ([`StopTemperatureBudget::resolution_c`]).
    Resolution,
    /// The block's change within the stop ([`StopTemperatureBudget::within_stop_c`]).
    WithinStop,
    /// The elements' lag behind the sensor ([`StopTemperatureBudget::lag_c`]).
    Lag,
}

impl TemperatureComponent {
    /// Every component, in the order the certificate lists them.
    pub const ALL: [TemperatureComponent; 3] = [
        TemperatureComponent::Resolution,
        TemperatureComponent::WithinStop,
        TemperatureComponent::Lag,
    ];

    /// How the certificate names it.
    pub fn label(self) -> &'static str {
        match self {
            TemperatureComponent::Resolution => "sensor resolution",
            TemperatureComponent::WithinStop => "change within the stop",
            TemperatureComponent::Lag => "elements' lag behind the sensor",
        }
    }

    /// One word for it (a table's narrow column).
    pub fn short_label(self) -> &'static str {
        match self {
            TemperatureComponent::Resolution => "resolution",
            TemperatureComponent::WithinStop => "in-stop",
            TemperatureComponent::Lag => "lag",
        }
    }
}

/// Seconds since the epoch of a reading's `time_utc` (RFC 3339), None without one.
fn reading_time_s(reading: &Reading) -> Option<f64> {
    let text = reading.time_utc.as_deref()?;
    let t =
        time::OffsetDateTime::parse(text, &time::format_description::well_known::Rfc3339).ok()?;
    Some(t.unix_timestamp_nanos() as f64 * 1e-9)
}

/// Each stop's temperature budget for one set point's readings in the order they were taken
/// (a stop's neighbours are those of its own mounting: the block was remounted between two
/// visits of a set point), with the sensing elements `sensor_lag_s` behind the sensor:
/// `None` when a reading has no temperature.
pub fn stop_temperature_budgets(
    readings: &[Reading],
    resolution_c: f64,
    sensor_lag_s: f64,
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
                let (from, to) = match (before, after) {
                    (Some(p), Some(q)) => (p, q),
                    (Some(p), None) => (p, i),
                    (None, Some(q)) => (i, q),
                    (None, None) => (i, i),
                };
                let steps = (to - from).max(1) as f64;
                let change = (t[to] - t[from]).abs() / steps;
                let rate_c_per_s = match (
                    reading_time_s(&readings[from]),
                    reading_time_s(&readings[to]),
                ) {
                    (Some(a), Some(b)) if b > a => (t[to] - t[from]).abs() / (b - a),
                    _ => 0.0,
                };
                StopTemperatureBudget {
                    resolution_c: resolution_c / 12f64.sqrt(),
                    within_stop_c: change / 12f64.sqrt(),
                    lag_c: rate_c_per_s * sensor_lag_s.max(0.0) / 3f64.sqrt(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mounting;

    fn reading(mounting: Mounting, temperature_c: f64, time_utc: &str) -> Reading {
        Reading {
            mounting,
            pass: 1,
            position: 1,
            phi_set_deg: 0.0,
            phi_read_deg: None,
            u_v: [0.0; 3],
            std_v: Some([1e-6; 3]),
            n_samples: 10,
            temperature_c: Some(temperature_c),
            time_utc: Some(time_utc.to_string()),
            settling: None,
        }
    }

    #[test]
    fn each_stop_carries_its_resolution_its_change_and_the_elements_lag() {
        // A block warming 0.2 C per 100 s stop, then remounted (its neighbours end there).
        let rows = [
            reading(Mounting::M1, 20.0, "2026-12-24T01:00:00Z"),
            reading(Mounting::M1, 20.2, "2026-12-24T01:01:40Z"),
            reading(Mounting::M1, 20.4, "2026-12-24T01:03:20Z"),
            reading(Mounting::M2, 25.0, "2026-12-24T02:00:00Z"),
        ];
        let budgets = stop_temperature_budgets(&rows, 0.1, 60.0).expect("temperatures");
        let r = 0.1 / 12f64.sqrt();
        let within = 0.2 / 12f64.sqrt();
        // 0.002 C/s for 60 s: a bound of 0.12 C, rectangular.
        let lag = 0.002 * 60.0 / 3f64.sqrt();
        for b in &budgets[..3] {
            assert!((b.resolution_c - r).abs() < 1e-12);
            assert!((b.within_stop_c - within).abs() < 1e-12, "{b:?}");
            assert!((b.lag_c - lag).abs() < 1e-9, "{b:?}");
        }
        // The remounted stop has no neighbour of its own mounting: it did not move.
        assert_eq!(budgets[3].within_stop_c, 0.0);
        assert_eq!(budgets[3].lag_c, 0.0);
        let combined = budgets[1].combined_c();
        assert!((combined - (r * r + within * within + lag * lag).sqrt()).abs() < 1e-12);
        // One component alone.
        let only = budgets[1].only(TemperatureComponent::Lag);
        assert_eq!((only.resolution_c, only.within_stop_c), (0.0, 0.0));
        assert!((only.combined_c() - lag).abs() < 1e-12);
        // Without a lag, or without time stamps that tell the rate: no lag component.
        assert!(stop_temperature_budgets(&rows, 0.1, 0.0).unwrap()[1].lag_c == 0.0);
        let mut same_second = rows.clone();
        for r in &mut same_second {
            r.time_utc = Some("2026-12-24T01:00:00Z".into());
        }
        assert_eq!(
            stop_temperature_budgets(&same_second, 0.1, 60.0).unwrap()[1].lag_c,
            0.0
        );
    }
}
