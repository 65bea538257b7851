//! Temperature models of the 12 coefficients (and of the 18 second-order terms when every
//! temperature's solution has them): each coefficient as a polynomial in
//! `dT = T - T_ref` of degree 1 to 3, fitted to the coefficients solved at each temperature of a
//! temperature sweep, with the degree chosen by the data.
//!
//! How the degree is chosen:
//! - With standard uncertainties at every temperature (every estimator's GUM budget), the fit is
//!   weighted by each point's own uncertainty (the part that differs between points; the common
//!   part goes into `c0` only) and the lowest degree whose chi-square is consistent with those
//!   uncertainties (p >= `significance`) and that misses no point by more than 3 u is taken.
//!   An exactly determined fit (as many temperatures as terms) cannot be checked and says so,
//!   with the number of set points its degree needs.
//! - Without uncertainties (closed form), the fit is unweighted and a higher degree is taken only
//!   while an F-test says the extra term explains significantly more (p < `significance`); the
//!   standard deviations then come from the scatter about the fit.
//! - When no allowed degree explains the data, the highest is kept with a warning.
//!
//! The model is valid only over the calibrated range: [`ThermalModel::evaluate`] refuses a
//! temperature outside it rather than extrapolating silently.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor};

use crate::model::{COEFFICIENT_COUNT, COEFFICIENT_NAMES};
use crate::reading::Reading;
use crate::second_order::TERM_COUNT;
use crate::uncertainty::CommonEffect;

/// The coefficients solved at one temperature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemperaturePoint {
    /// The block's temperature, degrees Celsius (mean over the stops solved).
    pub temperature_c: f64,
    /// Its standard uncertainty, degrees Celsius ([`point_temperature`]): the error in the
    /// abscissa, which enters each coefficient as `slope * u(T)` (the effective-variance
    /// method of errors in variables). `None`: taken as exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_std_c: Option<f64>,
    /// `U0x..U0z, Kxx..Kzz` (V, V/g).
    pub coefficients: [f64; COEFFICIENT_COUNT],
    /// Their standard uncertainties *of this point alone*, when the estimator gives them: the
    /// part that differs between the points (type A, the angle readings, and what a remount
    /// changes), against which the temperature dependence is judged.
    pub std: Option<[f64; COEFFICIENT_COUNT]>,
    /// The part of the uncertainty common to every point (the levelling, the voltmeters, in a
    /// mounting-major run the brackets): it cancels in the temperature dependence and goes
    /// into the value at `T_ref` (`c0`) only. `None`: nothing common.
    #[serde(default)]
    pub common_std: Option<[f64; COEFFICIENT_COUNT]>,
    /// The common part error by error, signed ([`CommonEffect`], `effect` of the 12
    /// coefficients at this point): a shared error whose effect differs between the points
    /// (through the coefficients it multiplies) then moves the slopes too, by the fit's own
    /// propagation. Empty: only `common_std`, into `c0`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub common_effects: Vec<CommonEffect>,
    /// The second-order terms at this temperature, when its solution has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_order: Option<SecondOrderPoint>,
}

/// The second-order terms solved at one temperature (V/g^2, in the order of
/// [`crate::second_order::term_names`]) with their own and common standard uncertainties, as
/// [`TemperaturePoint`] has them for the linear coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SecondOrderPoint {
    /// `Qx.xx .. Qz.yz`, V/g^2.
    pub terms_v_per_g2: [f64; TERM_COUNT],
    /// Their uncertainties of this point alone.
    pub std: Option<[f64; TERM_COUNT]>,
    /// Their uncertainties common to every point.
    #[serde(default)]
    pub common_std: Option<[f64; TERM_COUNT]>,
    /// The common part error by error, signed (`effect` of the terms at this point).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub common_effects: Vec<CommonEffect>,
}

/// How temperature models are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThermalOptions {
    /// `T_ref`, degrees Celsius.
    pub reference_c: f64,
    /// Highest polynomial degree allowed, 1 to 3.
    pub max_degree: usize,
    /// Significance level of the degree tests.
    pub significance: f64,
    /// How far outside the calibrated range [`ThermalModel::evaluate`] still accepts a
    /// temperature (sensor noise at the end points), degrees Celsius.
    pub range_margin_c: f64,
    /// Whether the block stays in each mounting through every set point (mounting-major): the
    /// brackets' errors are then common to the points; otherwise every set point remounts it.
    #[serde(default = "yes")]
    pub bracket_common: bool,
    /// The resolution of the block's temperature readings, degrees Celsius (0.1: a
    /// controller that reads to a tenth of a degree); see [`point_temperature`].
    #[serde(default = "tenth_c")]
    pub temperature_resolution_c: f64,
    /// How a sweep's stops enter the models: each at its own temperature (the default), or
    /// each set point's stops at their mean (the diagnostic, and the method before it).
    #[serde(default)]
    pub fit: SweepFit,
    /// How long the block's sensing elements lag behind its temperature sensor, seconds of
    /// the readings' own time stamps (`[thermal] sensor_lag_s`): while the block moves at
    /// `dT/dt`, the elements' temperature is bounded by `dT/dt * lag` from what the sensor
    /// reads, a component of each stop's temperature (see
    /// [`crate::thermal_referral::StopTemperatureBudget::lag_c`]). Default 0: the sensor
    /// reads the elements' own temperature.
    #[serde(default)]
    pub sensor_lag_s: f64,
}

/// How a temperature sweep is fitted (`[thermal] fit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepFit {
    /// Every stop at its own block temperature ([`crate::thermal_referral`]): a block that
    /// moves while a set point is measured is modelled, not an error.
    #[default]
    Joint,
    /// Every set point's stops taken as if at their mean temperature, the spread of their
    /// readings in that temperature's uncertainty.
    PerSetPoint,
}

impl std::fmt::Display for SweepFit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SweepFit::Joint => "joint",
            SweepFit::PerSetPoint => "per-set-point",
        })
    }
}

fn tenth_c() -> f64 {
    0.1
}

/// The mean of a point's temperature readings and its standard uncertainty, degrees Celsius:
/// the readings' scatter about their mean (`s / sqrt(n)`, type A) combined with the readings'
/// resolution (`r / sqrt(12)`, type B: a block held at 20.04 C reads 20.0 at every stop, so
/// averaging does not remove it). None without a reading.
pub fn point_temperature(temperatures_c: &[f64], resolution_c: f64) -> Option<(f64, f64)> {
    let n = temperatures_c.len();
    if n == 0 {
        return None;
    }
    let mean = temperatures_c.iter().sum::<f64>() / n as f64;
    let scatter = if n > 1 {
        temperatures_c
            .iter()
            .map(|t| (t - mean).powi(2))
            .sum::<f64>()
            / ((n - 1) * n) as f64
    } else {
        0.0
    };
    Some((mean, (scatter + resolution_c.powi(2) / 12.0).sqrt()))
}

fn yes() -> bool {
    true
}

/// A model may miss no point by more than this many of its standard uncertainties.
pub const MAX_POINT_MISS_SIGMA: f64 = 3.0;

impl Default for ThermalOptions {
    fn default() -> Self {
        ThermalOptions {
            reference_c: 20.0,
            max_degree: 3,
            significance: 0.05,
            range_margin_c: 0.5,
            bracket_common: true,
            temperature_resolution_c: tenth_c(),
            fit: SweepFit::Joint,
            sensor_lag_s: 0.0,
        }
    }
}

/// Why a temperature model cannot be fitted or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ThermalError {
    /// A model needs at least two distinct temperatures.
    #[error("a temperature model needs at least 2 distinct temperatures, got {0}")]
    TooFewTemperatures(usize),
    /// A temperature, coefficient or uncertainty is not a finite number (or an uncertainty is
    /// not positive).
    #[error("temperature point {index} ({temperature_c} C): {what}")]
    BadPoint {
        /// 0-based index of the point.
        index: usize,
        /// Its temperature.
        temperature_c: f64,
        /// What is wrong.
        what: String,
    },
    /// Options out of range.
    #[error("thermal options: {0}")]
    BadOptions(String),
    /// The temperature is outside the calibrated range.
    #[error("{temperature_c} C is outside the calibrated range {min_c}..{max_c} C: the model is not extrapolated")]
    OutOfRange {
        /// The temperature asked for.
        temperature_c: f64,
        /// The lowest calibrated temperature.
        min_c: f64,
        /// The highest.
        max_c: f64,
    },
}

/// One coefficient's temperature model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoefficientModel {
    /// `U0x`, `Kxy`, ...
    pub name: String,
    /// The chosen degree.
    pub degree: usize,
    /// `c0, c1, ..`: value at `T_ref`, then per degree C, per degree C squared, ...
    pub terms: Vec<f64>,
    /// Their standard deviations (`None` when the fit is exactly determined and has no
    /// uncertainties to start from).
    pub terms_std: Option<Vec<f64>>,
    /// The part of `terms_std` from the errors every point shares (the bench's levelling,
    /// zero, voltmeters and, when the block stays mounted, brackets), propagated error by error
    /// through the fit: what a fit with other weights cannot tell apart from the readings'.
    /// `None` with `terms_std`, and in models written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terms_common_std: Option<Vec<f64>>,
    /// Value minus model at each temperature point, in the points' order.
    pub residuals: Vec<f64>,
    /// The fit's chi-square (weighted fits) or residual sum of squares (unweighted).
    pub misfit: f64,
    /// Residual degrees of freedom.
    pub degrees_of_freedom: usize,
    /// Why this degree, in words.
    pub choice: String,
    /// Where the model does not explain the data.
    pub warnings: Vec<String>,
}

impl CoefficientModel {
    /// The model's value at `temperature_c`, with `reference_c` its `T_ref`.
    pub(crate) fn value(&self, temperature_c: f64, reference_c: f64) -> f64 {
        let dt = temperature_c - reference_c;
        self.terms.iter().rev().fold(0.0, |acc, c| acc * dt + c)
    }
}

/// The temperature models of all 12 coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThermalModel {
    /// `T_ref`, degrees Celsius.
    pub reference_c: f64,
    /// The calibrated range, degrees Celsius: the lowest and highest temperature fitted.
    pub range_c: [f64; 2],
    /// How far outside the range evaluation is still accepted.
    pub range_margin_c: f64,
    /// The points fitted, by temperature.
    pub points: Vec<TemperaturePoint>,
    /// One model per coefficient, in the order of [`COEFFICIENT_NAMES`], then (when every
    /// point has them) one per second-order term, in the order of
    /// [`crate::second_order::term_names`].
    pub models: Vec<CoefficientModel>,
    /// What the models leave out and why (second-order terms solved at only some
    /// temperatures).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

impl ThermalModel {
    /// Fits every coefficient's model to `points` (any order; sorted by temperature).
    pub fn fit(
        points: &[TemperaturePoint],
        options: &ThermalOptions,
    ) -> Result<Self, ThermalError> {
        if !(1..=3).contains(&options.max_degree) {
            return Err(ThermalError::BadOptions(format!(
                "max_degree must be 1 to 3, got {}",
                options.max_degree
            )));
        }
        if !(options.significance > 0.0 && options.significance < 1.0) {
            return Err(ThermalError::BadOptions(format!(
                "significance must be within (0, 1), got {}",
                options.significance
            )));
        }
        validate(points)?;
        let mut points = points.to_vec();
        points.sort_by(|a, b| a.temperature_c.total_cmp(&b.temperature_c));
        let distinct = distinct_temperatures(&points);
        if distinct < 2 {
            return Err(ThermalError::TooFewTemperatures(distinct));
        }
        let max_degree = options.max_degree.min(distinct - 1);
        let mut notes = Vec::new();
        let mut series = linear_series(&points);
        let with_second_order = points.iter().filter(|p| p.second_order.is_some()).count();
        if with_second_order == points.len() {
            series.extend(second_order_series(&points));
        } else if with_second_order > 0 {
            notes.push(format!(
                "second-order terms were solved at {with_second_order} of {} temperatures, so \
                 they have no temperature model (solve every set point with the same model)",
                points.len()
            ));
        }
        let models = series
            .iter()
            .map(|s| fit_one(&points, s, max_degree, options))
            .collect();
        Ok(ThermalModel {
            reference_c: options.reference_c,
            range_c: [
                points[0].temperature_c,
                points[points.len() - 1].temperature_c,
            ],
            range_margin_c: options.range_margin_c,
            points,
            models,
            notes,
        })
    }

    /// The 12 coefficients at `temperature_c`; an error outside the calibrated range (plus
    /// the margin).
    pub fn evaluate(&self, temperature_c: f64) -> Result<[f64; COEFFICIENT_COUNT], ThermalError> {
        let [min_c, max_c] = self.range_c;
        let margin = self.range_margin_c;
        if !(temperature_c >= min_c - margin && temperature_c <= max_c + margin) {
            return Err(ThermalError::OutOfRange {
                temperature_c,
                min_c,
                max_c,
            });
        }
        let mut out = [0.0; COEFFICIENT_COUNT];
        for (value, model) in out.iter_mut().zip(&self.models) {
            *value = model.value(temperature_c, self.reference_c);
        }
        Ok(out)
    }

    /// Every parameter modelled (the 12 coefficients, then the second-order terms if they
    /// are modelled) at `temperature_c`, in the order of [`ThermalModel::models`].
    pub fn evaluate_parameters(&self, temperature_c: f64) -> Result<Vec<f64>, ThermalError> {
        self.evaluate(temperature_c)?;
        Ok(self
            .models
            .iter()
            .map(|m| m.value(temperature_c, self.reference_c))
            .collect())
    }

    /// Every model's warnings, prefixed with the coefficient's name, then the notes.
    pub fn warnings(&self) -> Vec<String> {
        self.models
            .iter()
            .flat_map(|m| m.warnings.iter().map(move |w| format!("{}: {w}", m.name)))
            .chain(self.notes.iter().cloned())
            .collect()
    }
}

fn validate(points: &[TemperaturePoint]) -> Result<(), ThermalError> {
    for (index, p) in points.iter().enumerate() {
        let bad = |what: &str| ThermalError::BadPoint {
            index,
            temperature_c: p.temperature_c,
            what: what.to_string(),
        };
        if !p.temperature_c.is_finite() {
            return Err(bad("the temperature is not finite"));
        }
        if p.coefficients.iter().any(|c| !c.is_finite()) {
            return Err(bad("a coefficient is not finite"));
        }
        if let Some(std) = &p.std {
            if std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(bad("an uncertainty is not a positive finite number"));
            }
        }
        if let Some(q) = &p.second_order {
            if q.terms_v_per_g2.iter().any(|c| !c.is_finite()) {
                return Err(bad("a second-order term is not finite"));
            }
            if let Some(std) = &q.std {
                if std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                    return Err(bad(
                        "a second-order term's uncertainty is not a positive finite number",
                    ));
                }
            }
        }
    }
    Ok(())
}

/// One parameter's values over the points: what a temperature model is fitted to.
struct Series {
    name: String,
    values: Vec<f64>,
    /// Each point's own standard uncertainty, when every point has one.
    own_std: Option<Vec<f64>>,
    /// The mean over the points of the uncertainty common to every point.
    common_std: f64,
    /// Each shared error's signed effect at each point (empty unless every point has them).
    common_effects: Vec<Vec<f64>>,
}

/// Each shared error's effect on parameter `i` at each point: one row per error any point
/// names (0 where a point lacks it), empty unless every point names some.
fn effects_over_points(effects: &[&[CommonEffect]], i: usize) -> Vec<Vec<f64>> {
    if effects.iter().any(|e| e.is_empty()) {
        return Vec::new();
    }
    let keys: std::collections::BTreeSet<&str> = effects
        .iter()
        .flat_map(|e| e.iter().map(|c| c.key.as_str()))
        .collect();
    keys.into_iter()
        .map(|key| {
            effects
                .iter()
                .map(|e| {
                    e.iter()
                        .find(|c| c.key == key)
                        .and_then(|c| c.effect.get(i).copied())
                        .unwrap_or(0.0)
                })
                .collect()
        })
        .collect()
}

/// The mean of the common uncertainties the points have (0 without any).
fn mean_common(values: Vec<f64>) -> f64 {
    if values.is_empty() {
        0.0
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// The 12 coefficients' series.
fn linear_series(points: &[TemperaturePoint]) -> Vec<Series> {
    let weighted = points.iter().all(|p| p.std.is_some());
    (0..COEFFICIENT_COUNT)
        .map(|i| Series {
            name: COEFFICIENT_NAMES[i].to_string(),
            values: points.iter().map(|p| p.coefficients[i]).collect(),
            own_std: weighted.then(|| points.iter().map(|p| p.std.expect("weighted")[i]).collect()),
            common_std: mean_common(
                points
                    .iter()
                    .filter_map(|p| p.common_std.map(|c| c[i]))
                    .collect(),
            ),
            common_effects: effects_over_points(
                &points
                    .iter()
                    .map(|p| p.common_effects.as_slice())
                    .collect::<Vec<_>>(),
                i,
            ),
        })
        .collect()
}

/// The second-order terms' series (every point has them).
fn second_order_series(points: &[TemperaturePoint]) -> Vec<Series> {
    let q: Vec<&SecondOrderPoint> = points
        .iter()
        .map(|p| p.second_order.as_ref().expect("every point"))
        .collect();
    let weighted = q.iter().all(|q| q.std.is_some());
    crate::second_order::term_names()
        .into_iter()
        .enumerate()
        .map(|(i, name)| Series {
            name,
            values: q.iter().map(|q| q.terms_v_per_g2[i]).collect(),
            own_std: weighted.then(|| q.iter().map(|q| q.std.expect("weighted")[i]).collect()),
            common_std: mean_common(
                q.iter()
                    .filter_map(|q| q.common_std.map(|c| c[i]))
                    .collect(),
            ),
            common_effects: effects_over_points(
                &q.iter()
                    .map(|q| q.common_effects.as_slice())
                    .collect::<Vec<_>>(),
                i,
            ),
        })
        .collect()
}

/// Temperatures more than 0.01 C apart count as distinct.
fn distinct_temperatures(sorted: &[TemperaturePoint]) -> usize {
    let mut count = 0;
    let mut last = f64::NEG_INFINITY;
    for p in sorted {
        if p.temperature_c - last > 0.01 {
            count += 1;
            last = p.temperature_c;
        }
    }
    count
}

/// A polynomial fit of one degree.
struct Fit {
    terms: Vec<f64>,
    covariance: DMatrix<f64>,
    /// The terms' linear map from the points' values (terms = gain * y).
    gain: DMatrix<f64>,
    residuals: Vec<f64>,
    misfit: f64,
    dof: usize,
}

fn polyfit(dt: &[f64], y: &[f64], sigma: Option<&[f64]>, degree: usize) -> Option<Fit> {
    let n = dt.len();
    let weight = |k: usize| sigma.map_or(1.0, |s| 1.0 / s[k]);
    let a = DMatrix::from_fn(n, degree + 1, |r, c| dt[r].powi(c as i32) * weight(r));
    let b = DVector::from_fn(n, |r, _| y[r] * weight(r));
    let normal = a.transpose() * &a;
    let covariance = normal.clone().try_inverse()?;
    let terms = &covariance * (a.transpose() * &b);
    let gain = &covariance
        * a.transpose()
        * DMatrix::from_fn(n, n, |r, c| if r == c { weight(r) } else { 0.0 });
    let residuals: Vec<f64> = (0..n)
        .map(|r| {
            let model: f64 = (0..=degree).map(|c| terms[c] * dt[r].powi(c as i32)).sum();
            y[r] - model
        })
        .collect();
    let misfit = residuals
        .iter()
        .enumerate()
        .map(|(k, e)| (e * weight(k)).powi(2))
        .sum();
    Some(Fit {
        terms: terms.iter().copied().collect(),
        covariance,
        gain,
        residuals,
        misfit,
        dof: n - (degree + 1),
    })
}

/// Each point's own uncertainty with its temperature's (`temperature_std_c`) added as
/// `slope * u(T)`, the effective-variance method for errors in the abscissa: the slope is the
/// weighted straight line's (the mean slope over the range, enough to first order), refitted
/// with the effective uncertainties until it settles. Unchanged when no point has one.
fn effective_std(points: &[TemperaturePoint], dt: &[f64], y: &[f64], own: &[f64]) -> Vec<f64> {
    let u_t: Vec<f64> = points
        .iter()
        .map(|p| p.temperature_std_c.unwrap_or(0.0))
        .collect();
    let mut sigma = own.to_vec();
    if u_t.iter().all(|&u| u == 0.0) {
        return sigma;
    }
    for _ in 0..4 {
        let Some(line) = polyfit(dt, y, Some(&sigma), 1) else {
            break;
        };
        let slope = line.terms[1];
        sigma = own
            .iter()
            .zip(&u_t)
            .map(|(s, u)| s.hypot(slope * u))
            .collect();
    }
    sigma
}

fn fit_one(
    points: &[TemperaturePoint],
    series: &Series,
    max_degree: usize,
    options: &ThermalOptions,
) -> CoefficientModel {
    let dt: Vec<f64> = points
        .iter()
        .map(|p| p.temperature_c - options.reference_c)
        .collect();
    let y = &series.values;
    let sigma = series
        .own_std
        .as_ref()
        .map(|own| effective_std(points, &dt, y, own));
    let sigma = sigma.as_ref();
    let weighted = sigma.is_some();
    let fits: Vec<Fit> = (1..=max_degree)
        .map_while(|d| polyfit(&dt, y, sigma.map(|s| s.as_slice()), d))
        .collect();
    let name = series.name.clone();
    let Some(last) = fits.len().checked_sub(1) else {
        // Unreachable with two distinct temperatures: a line through them is determined.
        return CoefficientModel {
            name,
            degree: 0,
            terms: vec![y.iter().sum::<f64>() / y.len() as f64],
            terms_std: None,
            terms_common_std: None,
            residuals: vec![0.0; y.len()],
            misfit: 0.0,
            degrees_of_freedom: 0,
            choice: "no polynomial could be fitted".into(),
            warnings: vec!["the temperatures do not determine a line".into()],
        };
    };
    let alpha = options.significance;
    let mut warnings = Vec::new();
    let (chosen, choice) = if weighted {
        let sigma = sigma.expect("weighted");
        // A degree is accepted when its chi-square is consistent with the points' own
        // uncertainties and it misses no point by more than 3 u.
        let worst_miss = |f: &Fit| -> f64 {
            f.residuals
                .iter()
                .zip(sigma)
                .map(|(e, s)| (e / s).abs())
                .fold(0.0, f64::max)
        };
        let accepted = fits.iter().position(|f| {
            f.dof == 0
                || (ChiSquared::new(f.dof as f64).is_ok_and(|d| 1.0 - d.cdf(f.misfit) >= alpha)
                    && worst_miss(f) <= MAX_POINT_MISS_SIGMA)
        });
        match accepted {
            Some(k) if fits[k].dof == 0 => {
                let below: Vec<String> = fits[..k]
                    .iter()
                    .enumerate()
                    .map(|(d, f)| {
                        format!(
                            "degree {} misses a set point by {:.1} u",
                            d + 1,
                            worst_miss(f)
                        )
                    })
                    .collect();
                warnings.push(format!(
                    "unchecked: degree {} uses every set point, so nothing is left to check it \
                     ({}); add a set point (degree {} needs {} set points)",
                    k + 1,
                    if below.is_empty() {
                        "the lowest degree allowed".to_string()
                    } else {
                        below.join(", ")
                    },
                    k + 1,
                    k + 3
                ));
                (
                    k,
                    format!(
                        "degree {}: lower degrees do not fit the uncertainties",
                        k + 1
                    ),
                )
            }
            Some(k) => (
                k,
                format!(
                    "degree {}: chi-square {:.2} for {} dof is consistent with the uncertainties",
                    k + 1,
                    fits[k].misfit,
                    fits[k].dof
                ),
            ),
            None => {
                let misses: Vec<String> = fits[last]
                    .residuals
                    .iter()
                    .zip(sigma)
                    .zip(points)
                    .filter(|((e, s), _)| (*e / *s).abs() > MAX_POINT_MISS_SIGMA)
                    .map(|((e, s), p)| format!("{} C by {:.1} u", p.temperature_c, (e / s).abs()))
                    .collect();
                warnings.push(format!(
                    "not explained by a polynomial of degree <= {}: chi-square {:.2} for {} dof{}",
                    last + 1,
                    fits[last].misfit,
                    fits[last].dof,
                    if misses.is_empty() {
                        String::new()
                    } else {
                        format!("; it misses {}", misses.join(", "))
                    }
                ));
                (last, format!("degree {} (the highest allowed)", last + 1))
            }
        }
    } else {
        let mut k = 0;
        while k < last {
            let (small, large) = (&fits[k], &fits[k + 1]);
            if large.dof == 0 {
                break;
            }
            let f = (small.misfit - large.misfit) / (large.misfit / large.dof as f64);
            let significant = FisherSnedecor::new(1.0, large.dof as f64)
                .is_ok_and(|d| f.is_finite() && 1.0 - d.cdf(f) < alpha);
            if !significant {
                break;
            }
            k += 1;
        }
        if fits[k].dof == 0 {
            warnings.push("the fit uses every temperature: it cannot be checked".into());
        }
        (
            k,
            format!(
                "degree {}: no uncertainties, so higher degrees were kept only where an F-test \
                 found them significant",
                k + 1
            ),
        )
    };
    let fit = &fits[chosen];
    let scale = if weighted {
        Some(1.0)
    } else if fit.dof > 0 {
        Some(fit.misfit / fit.dof as f64)
    } else {
        None
    };
    // The uncertainty common to every point: each shared error's signed effects through the
    // fit, so that an effect that changes with temperature reaches the slopes; without them,
    // the mean common part moves every point together and adds to c0 only.
    let common_variance = |c: usize| -> f64 {
        if series.common_effects.is_empty() {
            return if c == 0 {
                series.common_std.powi(2)
            } else {
                0.0
            };
        }
        series
            .common_effects
            .iter()
            .map(|effect| {
                (0..effect.len())
                    .map(|k| fit.gain[(c, k)] * effect[k])
                    .sum::<f64>()
                    .powi(2)
            })
            .sum()
    };
    CoefficientModel {
        name,
        degree: chosen + 1,
        terms: fit.terms.clone(),
        terms_std: scale.map(|s| {
            (0..fit.terms.len())
                .map(|c| (fit.covariance[(c, c)] * s + common_variance(c)).sqrt())
                .collect()
        }),
        terms_common_std: scale.map(|_| {
            (0..fit.terms.len())
                .map(|c| common_variance(c).sqrt())
                .collect()
        }),
        residuals: fit.residuals.clone(),
        misfit: fit.misfit,
        degrees_of_freedom: fit.dof,
        choice,
        warnings,
    }
}

/// Readings split into temperature groups: sorted by temperature, a new group starts where
/// the gap to the previous reading exceeds `gap_c`. Readings without a temperature are not
/// grouped; the error names the first (0-based index).
pub fn group_by_temperature(
    readings: &[Reading],
    gap_c: f64,
) -> Result<Vec<(f64, Vec<Reading>)>, usize> {
    if let Some(i) = readings.iter().position(|r| r.temperature_c.is_none()) {
        return Err(i);
    }
    let temperature = |i: usize| readings[i].temperature_c.unwrap_or(0.0);
    let mut order: Vec<usize> = (0..readings.len()).collect();
    order.sort_by(|&a, &b| temperature(a).total_cmp(&temperature(b)));
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for i in order {
        if groups.is_empty() || temperature(i) - last > gap_c {
            groups.push(Vec::new());
        }
        last = temperature(i);
        if let Some(group) = groups.last_mut() {
            group.push(i);
        }
    }
    Ok(groups
        .into_iter()
        .map(|mut group| {
            // Each group's readings in their original order (the solvers' row order).
            group.sort_unstable();
            let mean = group.iter().map(|&i| temperature(i)).sum::<f64>() / group.len() as f64;
            (
                mean,
                group.into_iter().map(|i| readings[i].clone()).collect(),
            )
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points from known polynomials: coefficient i = base_i + a_i dT + b_i dT^2, plus `noise`
    /// (deterministic, alternating) at each temperature.
    fn points(
        temps: &[f64],
        quadratic: f64,
        noise: f64,
        std: Option<f64>,
    ) -> Vec<TemperaturePoint> {
        temps
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                let dt = t - 20.0;
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                let mut c = [0.0; COEFFICIENT_COUNT];
                for (i, v) in c.iter_mut().enumerate() {
                    *v = 0.1 * i as f64
                        + 1e-5 * (i as f64 + 1.0) * dt
                        + quadratic * dt * dt
                        + sign * noise;
                }
                TemperaturePoint {
                    temperature_c: t,
                    temperature_std_c: None,
                    coefficients: c,
                    std: std.map(|s| [s; COEFFICIENT_COUNT]),
                    common_std: None,
                    common_effects: Vec::new(),
                    second_order: None,
                }
            })
            .collect()
    }

    #[test]
    fn a_linear_dependence_is_fitted_with_degree_one_and_its_slope() {
        let model = ThermalModel::fit(
            &points(&[-20.0, 20.0, 60.0], 0.0, 1e-7, Some(1e-6)),
            &ThermalOptions::default(),
        )
        .unwrap();
        for (i, m) in model.models.iter().enumerate() {
            assert_eq!(m.degree, 1, "{}: {}", m.name, m.choice);
            let slope = 1e-5 * (i as f64 + 1.0);
            let std = m.terms_std.as_ref().unwrap()[1];
            assert!((m.terms[1] - slope).abs() < 3.0 * std, "{m:?}");
            assert!(m.warnings.is_empty(), "{m:?}");
        }
        let at_40 = model.evaluate(40.0).unwrap();
        assert!((at_40[0] - 20.0 * 1e-5).abs() < 1e-6);
    }

    #[test]
    fn the_temperatures_uncertainty_makes_the_slopes_honest() {
        // Three set points whose block temperatures are off by up to half a count of a
        // 0.1 C sensor (uniform), coefficients with a steep slope (1e-4 per C) and little noise
        // of their own (1e-7): the temperature error dominates. Over 2000 seeded sets the
        // slope's error over its stated uncertainty has an RMS near 1 only when the points
        // carry their temperature's uncertainty.
        use rand::{Rng, SeedableRng};
        let resolution = 0.1;
        let (slope, own) = (1e-4, 1e-7);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let mut z2 = [0.0, 0.0];
        let trials = 2000;
        for _ in 0..trials {
            let set: Vec<(f64, f64)> = [0.0, 20.0, 45.0]
                .iter()
                .map(|&t| {
                    let truth: f64 = t + rng.random_range(-0.5..0.5) * resolution;
                    let noise: f64 = own * rng.sample::<f64, _>(rand_distr::StandardNormal);
                    (t, 1.0 + slope * (truth - 20.0) + noise)
                })
                .collect();
            for (k, with_u) in [false, true].into_iter().enumerate() {
                let points: Vec<TemperaturePoint> = set
                    .iter()
                    .map(|&(t, y)| TemperaturePoint {
                        temperature_c: t,
                        temperature_std_c: with_u
                            .then(|| point_temperature(&[t; 27], resolution).unwrap().1),
                        coefficients: [y; COEFFICIENT_COUNT],
                        std: Some([own; COEFFICIENT_COUNT]),
                        common_std: None,
                        common_effects: Vec::new(),
                        second_order: None,
                    })
                    .collect();
                let options = ThermalOptions {
                    max_degree: 1,
                    ..ThermalOptions::default()
                };
                let model = ThermalModel::fit(&points, &options).unwrap();
                let m = &model.models[0];
                let std = m.terms_std.as_ref().unwrap()[1];
                z2[k] += ((m.terms[1] - slope) / std).powi(2);
            }
        }
        let rms = z2.map(|s| (s / trials as f64).sqrt());
        eprintln!(
            "RMS z: exact temperatures {:.2}, with u(T) {:.3}",
            rms[0], rms[1]
        );
        assert!(
            rms[0] > 10.0,
            "exact temperatures claimed: RMS z {}",
            rms[0]
        );
        assert!((0.9..1.1).contains(&rms[1]), "with u(T): RMS z {}", rms[1]);
    }

    #[test]
    fn a_shared_error_whose_effect_changes_with_temperature_reaches_the_slope() {
        // One error shared by the three points (a bracket's rotation theta ~ N(0, 1)) whose
        // effect grows with temperature, as Kzz(T) theta does in Kzy: s (1 + kappa dT), against
        // a small noise of each point's own. Over 2000 seeded sets the slope's error over its
        // stated u has an RMS near 1 when the points carry the error signed, and far above 1
        // when only its size is known (then it moves c0 alone), while c0 is honest either way.
        use rand::{Rng, SeedableRng};
        let (slope, own, shared, kappa) = (1e-6, 1e-9, 1e-6, 4e-3);
        let temperatures = [0.0, 20.0, 40.0];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(35);
        let (mut slope_z2, mut c0_z2) = ([0.0; 2], [0.0; 2]);
        let trials = 2000;
        for _ in 0..trials {
            let theta: f64 = rng.sample(rand_distr::StandardNormal);
            let effect = |t: f64| shared * (1.0 + kappa * (t - 20.0));
            let values: Vec<f64> = temperatures
                .iter()
                .map(|&t| {
                    let noise: f64 = own * rng.sample::<f64, _>(rand_distr::StandardNormal);
                    slope * (t - 20.0) + theta * effect(t) + noise
                })
                .collect();
            for (k, signed) in [false, true].into_iter().enumerate() {
                let points: Vec<TemperaturePoint> = temperatures
                    .iter()
                    .zip(&values)
                    .map(|(&t, &y)| TemperaturePoint {
                        temperature_c: t,
                        temperature_std_c: None,
                        coefficients: [y; COEFFICIENT_COUNT],
                        std: Some([own; COEFFICIENT_COUNT]),
                        common_std: Some([effect(t); COEFFICIENT_COUNT]),
                        common_effects: if signed {
                            vec![CommonEffect {
                                source: crate::uncertainty::UncertaintySource::Bracket,
                                key: "bracket M1 axis 0".into(),
                                effect: vec![effect(t); COEFFICIENT_COUNT],
                            }]
                        } else {
                            Vec::new()
                        },
                        second_order: None,
                    })
                    .collect();
                let options = ThermalOptions {
                    max_degree: 1,
                    ..ThermalOptions::default()
                };
                let m = &ThermalModel::fit(&points, &options).unwrap().models[0];
                let std = m.terms_std.as_ref().unwrap();
                slope_z2[k] += ((m.terms[1] - slope) / std[1]).powi(2);
                c0_z2[k] += (m.terms[0] / std[0]).powi(2);
            }
        }
        let rms = |s: [f64; 2]| s.map(|s| (s / trials as f64).sqrt());
        let (slope_rms, c0_rms) = (rms(slope_z2), rms(c0_z2));
        eprintln!("slope RMS z: sizes only {slope_rms:?}; c0 RMS z {c0_rms:?}");
        assert!(slope_rms[0] > 3.0, "sizes only: slope RMS z {slope_rms:?}");
        assert!(
            (0.9..1.1).contains(&slope_rms[1]),
            "signed: slope RMS z {slope_rms:?}"
        );
        for rms in c0_rms {
            assert!((0.9..1.1).contains(&rms), "c0 RMS z {c0_rms:?}");
        }
    }

    #[test]
    fn a_point_temperature_combines_scatter_and_resolution() {
        // 27 equal readings: the resolution alone, 0.1 / sqrt(12).
        let (mean, std) = point_temperature(&[20.1; 27], 0.1).unwrap();
        assert!((mean - 20.1).abs() < 1e-12 && (std - 0.1 / 12f64.sqrt()).abs() < 1e-12);
        // Readings that drift: their scatter about the mean adds.
        let drifting: Vec<f64> = (0..20).map(|i| if i < 10 { 20.1 } else { 20.0 }).collect();
        let (mean, std) = point_temperature(&drifting, 0.1).unwrap();
        let scatter = (20.0 * 0.05f64.powi(2) / 19.0 / 20.0).sqrt();
        assert!((mean - 20.05).abs() < 1e-12);
        assert!(
            (std - scatter.hypot(0.1 / 12f64.sqrt())).abs() < 1e-12,
            "{std}"
        );
        assert!(point_temperature(&[], 0.1).is_none());
    }

    #[test]
    fn a_quadratic_dependence_needs_degree_two() {
        let model = ThermalModel::fit(
            &points(&[-20.0, 0.0, 20.0, 40.0, 60.0], 2e-7, 1e-7, Some(1e-6)),
            &ThermalOptions::default(),
        )
        .unwrap();
        for m in &model.models {
            assert_eq!(m.degree, 2, "{}: {}", m.name, m.choice);
            assert!((m.terms[2] - 2e-7).abs() < 3.0 * m.terms_std.as_ref().unwrap()[2]);
        }
        // Unweighted (closed form): the F-test finds the quadratic term too.
        let model = ThermalModel::fit(
            &points(&[-20.0, 0.0, 20.0, 40.0, 60.0], 2e-7, 1e-7, None),
            &ThermalOptions::default(),
        )
        .unwrap();
        assert!(model.models.iter().all(|m| m.degree == 2));
        // ... but not where there is none.
        let model = ThermalModel::fit(
            &points(&[-20.0, 0.0, 20.0, 40.0, 60.0], 0.0, 1e-7, None),
            &ThermalOptions::default(),
        )
        .unwrap();
        assert!(model.models.iter().all(|m| m.degree == 1));
    }

    #[test]
    fn a_dependence_no_polynomial_explains_is_flagged() {
        // Noise far above the stated uncertainty on five points: nothing up to cubic fits.
        let model = ThermalModel::fit(
            &points(&[-20.0, 0.0, 20.0, 40.0, 60.0], 0.0, 1e-4, Some(1e-6)),
            &ThermalOptions::default(),
        )
        .unwrap();
        assert!(model.models.iter().all(|m| m.degree == 3));
        assert_eq!(model.warnings().len(), 12);
        assert!(
            model.warnings()[0].contains("not explained"),
            "{:?}",
            model.warnings()
        );
    }

    #[test]
    fn second_order_terms_are_modelled_only_when_every_point_has_them() {
        let mut pts = points(&[0.0, 20.0, 40.0, 60.0], 0.0, 1e-7, Some(1e-7));
        let q = |t: f64| SecondOrderPoint {
            terms_v_per_g2: std::array::from_fn(|i| 1e-5 * i as f64 + 2e-8 * (t - 20.0)),
            std: Some([1e-8; TERM_COUNT]),
            common_std: None,
            common_effects: Vec::new(),
        };
        for p in pts.iter_mut() {
            p.second_order = Some(q(p.temperature_c));
        }
        let model = ThermalModel::fit(&pts, &ThermalOptions::default()).unwrap();
        assert_eq!(model.models.len(), COEFFICIENT_COUNT + TERM_COUNT);
        assert_eq!(model.models[13].name, "Qx.yy");
        assert_eq!(model.models[13].degree, 1, "{}", model.models[13].choice);
        assert!((model.models[13].terms[1] - 2e-8).abs() < 1e-10);
        let at_30 = model.evaluate_parameters(30.0).unwrap();
        assert!((at_30[13] - (1e-5 + 2e-7)).abs() < 1e-9, "{}", at_30[13]);
        // One point solved linear: no second-order models, and a note says why.
        pts[2].second_order = None;
        let model = ThermalModel::fit(&pts, &ThermalOptions::default()).unwrap();
        assert_eq!(model.models.len(), COEFFICIENT_COUNT);
        assert!(
            model
                .warnings()
                .iter()
                .any(|w| w.contains("3 of 4 temperatures")),
            "{:?}",
            model.warnings()
        );
    }

    #[test]
    fn the_model_is_not_extrapolated() {
        let model = ThermalModel::fit(
            &points(&[0.0, 20.0, 40.0], 0.0, 0.0, Some(1e-6)),
            &ThermalOptions::default(),
        )
        .unwrap();
        assert!(model.evaluate(40.4).is_ok());
        assert!(matches!(
            model.evaluate(45.0),
            Err(ThermalError::OutOfRange { min_c, max_c, .. }) if min_c == 0.0 && max_c == 40.0
        ));
        assert!(model.evaluate(f64::NAN).is_err());
    }

    #[test]
    fn bad_points_and_too_few_temperatures_are_refused() {
        let mut p = points(&[0.0, 20.0], 0.0, 0.0, Some(1e-6));
        assert!(ThermalModel::fit(&p[..1], &ThermalOptions::default()).is_err());
        p[1].std.as_mut().unwrap()[3] = 0.0;
        assert!(matches!(
            ThermalModel::fit(&p, &ThermalOptions::default()),
            Err(ThermalError::BadPoint { index: 1, .. })
        ));
        let same = points(&[20.0, 20.0], 0.0, 0.0, None);
        assert_eq!(
            ThermalModel::fit(&same, &ThermalOptions::default()),
            Err(ThermalError::TooFewTemperatures(1))
        );
    }

    #[test]
    fn readings_are_grouped_where_the_temperature_jumps() {
        let plan = crate::TestPlan::standard();
        let reading = |k: usize, t: f64| {
            let stop = &plan.stops[k % plan.stops.len()];
            Reading {
                mounting: stop.mounting,
                pass: stop.pass,
                position: stop.position,
                phi_set_deg: stop.phi_deg,
                phi_read_deg: None,
                u_v: [0.0; 3],
                std_v: None,
                n_samples: 1,
                temperature_c: Some(t),
                time_utc: None,
                settling: None,
            }
        };
        let readings = vec![
            reading(0, 20.1),
            reading(1, 40.0),
            reading(2, 19.9),
            reading(3, 40.2),
        ];
        let groups = group_by_temperature(&readings, 1.0).unwrap();
        assert_eq!(groups.len(), 2);
        assert!((groups[0].0 - 20.0).abs() < 1e-12);
        assert_eq!(groups[0].1, vec![readings[0].clone(), readings[2].clone()]);
        assert_eq!(groups[1].1, vec![readings[1].clone(), readings[3].clone()]);
        let mut missing = readings.clone();
        missing[3].temperature_c = None;
        assert_eq!(group_by_temperature(&missing, 1.0), Err(3));
    }
}
