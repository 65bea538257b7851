//! The GUM uncertainty of a solved calibration: type A from the readings' own scatter and type
//! B from the bench's stated tolerances, each propagated through the very estimator that made
//! the solution, with a budget per coefficient (JCGM 100:2008, the GUM).
//!
//! # How it is computed
//! Every estimator is, near its solution, a linear map from the readings' voltages to the 12
//! coefficients: its *influence matrix* `G` (12 x 3N, column `3k + c` for row `k`, channel
//! `c`). The linear estimators' `G` is exact; the mounting-aware one gives it analytically at
//! its converged state.
//!
//! Each elementary error of the bench (the shaft's tilt, the zero of the angle, each bracket
//! axis of each mounting, each stop's angle error, each voltmeter's gain and offset) changes the
//! true voltages by `dU/de`, computed from the solved coefficients with the stand's geometry
//! ([`BenchErrors::specific_force`]); its effect on the coefficients is `G dU/de`, and its
//! variance that times the error's own (GUM 5.1.2, the law of propagation). An angle error is
//! the difference between the angle the shaft truly had and the angle the estimator was given:
//! for an estimator that uses the encoder's reading it is the encoder's noise and resolution,
//! else the dividing head's setting error (alpha4). The mounting-aware estimator also corrects
//! each angle from the voltages (errors in variables); its influence matrix already carries that
//! correction, so the same propagation gives its smaller angle contribution.
//!
//! Type A: each row's standard error of the mean (its sample std over `sqrt(n)`, `n - 1`
//! degrees of freedom), or, when the rows carry no stds, each channel's residual scatter with
//! the fit's residual degrees of freedom. Type B errors are bounds: of rectangular distributions
//! by default (GUM 4.3.7: alpha1, alpha2, alpha3, the voltmeters' specifications, the
//! encoder's quantisation), or of normal ones where the lab states so (a [`BoundDistribution`]
//! of `k` sigma, GUM 4.3.3; alpha4 is always a three-sigma bound, the encoder's noise one
//! sigma), with infinite degrees of freedom (GUM G.4.2).
//!
//! The effective degrees of freedom follow Welch-Satterthwaite (GUM G.4.1). The coverage
//! factor is for a coverage probability of 95.45 %: Student's t at `nu_eff` (so `k = 2` only
//! when `nu_eff` is large, GUM G.3 and table G.2) when the combined error is near normal; when
//! rectangular contributions shape it (a dominant one gives `k` near 1.65), the quantile of
//! the budget's own distributions convolved (module [`crate::coverage`], GUM G.6.5 and
//! JCGM 101). `U = k u`.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::coverage::{coverage_factor, ErrorComposition};
use crate::estimate::{Covariance12, Estimator, Fit, SolveError};
use crate::geometry::{BenchErrors, Mounting};
use crate::model::Coefficients;
use crate::reading::Reading;

pub use crate::tolerances::{
    BenchTolerances, BoundDistribution, TolerancesConfig, VoltmeterAccuracy,
};

/// The coverage probability of every expanded uncertainty: 95.45 %, the probability of
/// `|z| <= 2` for a normal distribution (GUM table G.1).
pub const COVERAGE_PROBABILITY: f64 = 0.9545;

/// Whether a contribution is evaluated by statistics of the readings (A) or otherwise (B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EvaluationType {
    /// Type A (GUM 4.2).
    A,
    /// Type B (GUM 4.3).
    B,
}

/// One source of uncertainty in the budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UncertaintySource {
    /// The readings' scatter (type A).
    Repeatability,
    /// alpha1, the shaft's tilt.
    ShaftTilt,
    /// alpha2, the zero of the angle.
    AngleZero,
    /// alpha3, the bracket's rotation in each mounting.
    Bracket,
    /// The error of each stop's angle (alpha4 or the encoder's noise and resolution).
    AngleReading,
    /// The voltmeter of channel `Ux` (or the shared one).
    VoltmeterX,
    /// The voltmeter of channel `Uy`.
    VoltmeterY,
    /// The voltmeter of channel `Uz`.
    VoltmeterZ,
}

impl UncertaintySource {
    /// What the source is, for a budget table.
    pub fn description(self) -> &'static str {
        match self {
            UncertaintySource::Repeatability => "repeatability of the readings",
            UncertaintySource::ShaftTilt => "shaft tilt (alpha1)",
            UncertaintySource::AngleZero => "zero of the angle (alpha2)",
            UncertaintySource::Bracket => "bracket, per mounting (alpha3)",
            UncertaintySource::AngleReading => "angle of each stop (alpha4 or encoder)",
            UncertaintySource::VoltmeterX => "voltmeter Ux (gain and offset)",
            UncertaintySource::VoltmeterY => "voltmeter Uy (gain and offset)",
            UncertaintySource::VoltmeterZ => "voltmeter Uz (gain and offset)",
        }
    }

    /// The evaluation type.
    pub fn evaluation(self) -> EvaluationType {
        match self {
            UncertaintySource::Repeatability => EvaluationType::A,
            _ => EvaluationType::B,
        }
    }

    fn voltmeter(channel: usize) -> Self {
        [
            UncertaintySource::VoltmeterX,
            UncertaintySource::VoltmeterY,
            UncertaintySource::VoltmeterZ,
        ][channel]
    }
}

/// One line of a coefficient's budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contribution {
    /// The source.
    pub source: UncertaintySource,
    /// A or B.
    pub evaluation: EvaluationType,
    /// The distribution assumed for the source's elementary errors.
    pub distribution: String,
    /// The contribution to the coefficient's standard uncertainty, in the coefficient's unit
    /// (V or V/g).
    pub standard_uncertainty: f64,
    /// Its degrees of freedom; `None` for infinite.
    pub degrees_of_freedom: Option<f64>,
}

/// How a coverage factor was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoverageMethod {
    /// Student's t at Welch-Satterthwaite's `nu_eff` (GUM G.4): the combined error is normal
    /// enough.
    #[default]
    StudentT,
    /// The budget's distributions convolved (rectangulars and the normal or t part: GUM G.6.5,
    /// JCGM 101): a rectangular contribution is large enough to shape the combined error.
    Convolution,
}

impl CoverageMethod {
    /// The method in words, for a budget table or a certificate.
    pub fn description(self) -> &'static str {
        match self {
            CoverageMethod::StudentT => "Student's t at nu_eff",
            CoverageMethod::Convolution => "convolution of the budget's distributions",
        }
    }
}

/// One coefficient's budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoefficientBudget {
    /// `U0x` ... `Kzz`.
    pub name: String,
    /// `V` or `V/g`.
    pub unit: String,
    /// The contributions, largest first; sources that contribute nothing are left out.
    pub contributions: Vec<Contribution>,
    /// The combined standard uncertainty `u_c`.
    pub standard_uncertainty: f64,
    /// Welch-Satterthwaite's effective degrees of freedom; `None` for infinite.
    pub effective_degrees_of_freedom: Option<f64>,
    /// The coverage factor `k` for [`COVERAGE_PROBABILITY`]: see `coverage_method`.
    pub coverage_factor: f64,
    /// How `k` was found.
    #[serde(default)]
    pub coverage_method: CoverageMethod,
    /// The expanded uncertainty `U = k u_c`.
    pub expanded_uncertainty: f64,
}

/// The uncertainty of the 12 coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// The tolerances the type B part was computed from.
    pub tolerances: BenchTolerances,
    /// The coverage probability of every expanded uncertainty.
    pub coverage_probability: f64,
    /// Per coefficient, in the order of [`COEFFICIENT_NAMES`], then (second-order model) the
    /// 18 terms of [`crate::second_order::term_names`] (a term the convention fixes has u = 0).
    pub budget: Vec<CoefficientBudget>,
    /// The combined covariance (type A plus type B), 12 x 12 or 30 x 30 in the budget's order.
    pub covariance: Vec<Vec<f64>>,
    /// The type A part of the covariance.
    pub covariance_type_a: Vec<Vec<f64>>,
    /// The correlation matrix of the combined covariance.
    pub correlation: Vec<Vec<f64>>,
    /// Each elementary error the bench shares between solutions (every type B error but the
    /// per-stop angles) with its signed effect on every parameter: what a fit across several
    /// solutions needs to carry a shared error whose effect differs between them (a bracket's
    /// rotation enters `Kzy` as `Kzz(T) theta`, so into `Kzy`'s temperature slope as
    /// `Kzz' theta`). Empty in results written before it was kept.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub common_effects: Vec<CommonEffect>,
}

/// One elementary error of the bench and its signed effect on the parameters: one standard
/// deviation of the error, propagated through the estimator (`G dU/de sigma_e`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommonEffect {
    /// The budget line it belongs to.
    pub source: UncertaintySource,
    /// Which error it is, the same in every solution of the same bench ("shaft tilt",
    /// "bracket M1 axis 2", "VoltmeterX gain").
    pub key: String,
    /// Its effect on each parameter, in the budget's order and units.
    pub effect: Vec<f64>,
}

impl Uncertainty {
    /// The combined covariance of the 12 coefficients (its top-left block).
    pub fn covariance12(&self) -> Covariance12 {
        Covariance12::from_fn(|i, j| self.covariance[i][j])
    }

    /// The combined standard uncertainty of coefficient `i`.
    pub fn standard(&self, i: usize) -> f64 {
        self.budget[i].standard_uncertainty
    }
}

/// Step of the finite differences of an estimator's output in the voltages, volts: far above
/// rounding, and small enough (a few times a reading's noise) that the mounting-aware
/// estimator's angles stay within the Gaussian part of their priors.
const INFLUENCE_STEP_V: f64 = 1e-5;

/// Step of the forward model's finite differences in an angle, arc-seconds.
const ANGLE_STEP_ARCSEC: f64 = 1.0;

/// The influence matrix of `estimator` at `readings`: `fit.influence` when the estimator gave
/// one, else by refitting with each voltage moved by a step.
fn influence(
    estimator: &dyn Estimator,
    readings: &[Reading],
    fit: &Fit,
) -> Result<DMatrix<f64>, SolveError> {
    if let Some(g) = &fit.influence {
        return Ok(g.clone());
    }
    let base = fit.coefficients.parameters();
    let mut g = DMatrix::zeros(base.len(), 3 * readings.len());
    let mut moved = readings.to_vec();
    let refit = |moved: &[Reading]| -> Result<Vec<f64>, SolveError> {
        let fit = if fit.coefficients.second_order.is_some() {
            estimator.fit_second_order(moved)?
        } else {
            estimator.fit(moved)?
        };
        Ok(fit.coefficients.parameters())
    };
    for k in 0..readings.len() {
        for c in 0..3 {
            moved[k].u_v[c] += INFLUENCE_STEP_V;
            let out = refit(&moved)?;
            moved[k].u_v[c] = readings[k].u_v[c];
            for i in 0..base.len() {
                g[(i, 3 * k + c)] = (out[i] - base[i]) / INFLUENCE_STEP_V;
            }
        }
    }
    Ok(g)
}

/// One elementary error: its source, its standard deviation, and the change it makes to the
/// true voltages per unit of error (3N, row-major by row then channel).
struct Elementary {
    source: UncertaintySource,
    /// Which error it is (see [`CommonEffect::key`]).
    key: String,
    sigma: f64,
    /// Whether the error is rectangular (else normal).
    rectangular: bool,
    /// Its distribution as the budget table names it.
    distribution: &'static str,
    dy: DVector<f64>,
}

impl Elementary {
    /// An error the lab states by its `bound` and how that bound is distributed.
    fn stated(
        source: UncertaintySource,
        key: String,
        bound: f64,
        distribution: BoundDistribution,
        dy: DVector<f64>,
    ) -> Self {
        Elementary {
            source,
            key,
            sigma: distribution.standard_uncertainty(bound),
            rectangular: distribution.is_rectangular(),
            distribution: distribution.name(),
            dy,
        }
    }
}

/// The true voltages of every row for the given bench errors and per-row angle offsets
/// (arc-seconds), from `coefficients`.
fn forward(
    coefficients: &Coefficients,
    readings: &[Reading],
    angles_deg: &[f64],
    errors: &BenchErrors,
    angle_offsets_arcsec: &dyn Fn(usize) -> f64,
) -> DVector<f64> {
    let mut y = DVector::zeros(3 * readings.len());
    for (k, r) in readings.iter().enumerate() {
        let shaft = angles_deg[k] + angle_offsets_arcsec(k) / 3600.0;
        let v: Vector3<f64> = coefficients.voltages(&errors.specific_force(r.mounting, shaft));
        for c in 0..3 {
            y[3 * k + c] = v[c];
        }
    }
    y
}

/// Sets one error to a size in `BenchErrors` and returns each row's angle offset
/// (arc-seconds) for that size.
type ApplyError<'a> = dyn Fn(&mut BenchErrors, f64) -> Box<dyn Fn(usize) -> f64> + 'a;

/// Central difference of the forward model in one error, per unit of it.
fn derivative(
    coefficients: &Coefficients,
    readings: &[Reading],
    angles_deg: &[f64],
    apply: &ApplyError<'_>,
) -> DVector<f64> {
    let at = |h: f64| {
        let mut errors = BenchErrors::default();
        let offsets = apply(&mut errors, h);
        forward(
            coefficients,
            readings,
            angles_deg,
            &errors,
            offsets.as_ref(),
        )
    };
    (at(ANGLE_STEP_ARCSEC) - at(-ANGLE_STEP_ARCSEC)) / (2.0 * ANGLE_STEP_ARCSEC)
}

/// The bench's elementary errors for these readings.
fn elementary_errors(
    coefficients: &Coefficients,
    readings: &[Reading],
    encoder_used: bool,
    tolerances: &BenchTolerances,
) -> Vec<Elementary> {
    let n = readings.len();
    let angles_deg: Vec<f64> = readings
        .iter()
        .map(|r| {
            if encoder_used {
                r.phi_used_deg()
            } else {
                r.phi_set_deg
            }
        })
        .collect();
    let none = || -> Box<dyn Fn(usize) -> f64> { Box::new(|_| 0.0) };
    let mut out = Vec::new();
    if tolerances.shaft_tilt_arcsec > 0.0 {
        out.push(Elementary::stated(
            UncertaintySource::ShaftTilt,
            "shaft tilt".into(),
            tolerances.shaft_tilt_arcsec,
            tolerances.shaft_tilt_distribution,
            derivative(coefficients, readings, &angles_deg, &|e, h| {
                e.shaft_tilt_arcsec = h;
                none()
            }),
        ));
    }
    if tolerances.phi_zero_arcsec > 0.0 {
        out.push(Elementary::stated(
            UncertaintySource::AngleZero,
            "angle zero".into(),
            tolerances.phi_zero_arcsec,
            tolerances.phi_zero_distribution,
            derivative(coefficients, readings, &angles_deg, &|e, h| {
                e.phi_zero_arcsec = h;
                none()
            }),
        ));
    }
    if tolerances.bracket_arcsec > 0.0 {
        let mut mountings: Vec<Mounting> = readings.iter().map(|r| r.mounting).collect();
        mountings.sort();
        mountings.dedup();
        for m in mountings {
            for axis in 0..3 {
                out.push(Elementary::stated(
                    UncertaintySource::Bracket,
                    format!("bracket {m} axis {axis}"),
                    tolerances.bracket_arcsec,
                    tolerances.bracket_distribution,
                    derivative(coefficients, readings, &angles_deg, &|e, h| {
                        let mut rotation = [0.0; 3];
                        rotation[axis] = h;
                        e.bracket_arcsec.insert(m, rotation);
                        none()
                    }),
                ));
            }
        }
    }
    for k in 0..n {
        let uses_encoder = encoder_used && readings[k].phi_read_deg.is_some();
        let sigma = angle_sigma_arcsec(tolerances, uses_encoder);
        if sigma > 0.0 {
            // Only row k moves: differentiate that row alone.
            let one = &readings[k..=k];
            let local = derivative(coefficients, one, &angles_deg[k..=k], &|_, h| {
                Box::new(move |_| h)
            });
            let mut dy = DVector::zeros(3 * n);
            dy.rows_mut(3 * k, 3).copy_from(&local);
            out.push(Elementary {
                source: UncertaintySource::AngleReading,
                key: format!("angle of row {k}"),
                sigma,
                // Noise, or noise and quantisation: normal enough per stop, and one of many.
                rectangular: false,
                distribution: if !encoder_used || tolerances.encoder_resolution_arcsec == 0.0 {
                    "normal"
                } else {
                    "normal and rectangular"
                },
                dy,
            });
        }
    }
    let channels: Vec<Vec<usize>> = if tolerances.shared_voltmeter {
        vec![vec![0, 1, 2]]
    } else {
        vec![vec![0], vec![1], vec![2]]
    };
    for group in channels {
        let meter = tolerances.voltmeters[group[0]];
        let source = UncertaintySource::voltmeter(group[0]);
        if meter.gain_bound() > 0.0 {
            let mut dy = DVector::zeros(3 * n);
            for (k, r) in readings.iter().enumerate() {
                for &c in &group {
                    dy[3 * k + c] = r.u_v[c];
                }
            }
            out.push(Elementary::stated(
                source,
                format!("{source:?} gain"),
                meter.gain_bound(),
                meter.distribution,
                dy,
            ));
        }
        if meter.offset_bound_v() > 0.0 {
            let mut dy = DVector::zeros(3 * n);
            for k in 0..n {
                for &c in &group {
                    dy[3 * k + c] = 1.0;
                }
            }
            out.push(Elementary::stated(
                source,
                format!("{source:?} offset"),
                meter.offset_bound_v(),
                meter.distribution,
                dy,
            ));
        }
    }
    out
}

/// The type A standard uncertainty of each row's voltages and its degrees of freedom.
fn repeatability(readings: &[Reading], fit: &Fit) -> Vec<([f64; 3], f64)> {
    if readings.iter().all(|r| r.std_v.is_some()) {
        return readings
            .iter()
            .map(|r| {
                let s = r.std_of_mean_v().expect("checked");
                (s, (r.n_samples.max(2) - 1) as f64)
            })
            .collect();
    }
    // No stds: each channel's scatter about the fit, with the fit's residual degrees of
    // freedom (shared evenly between the channels).
    let used: Vec<usize> = (0..readings.len())
        .filter(|&k| fit.predicted_v[k].is_some())
        .collect();
    let per_channel_parameters = fit.parameters.div_ceil(3);
    let dof = used.len().saturating_sub(per_channel_parameters).max(1) as f64;
    let mut sigma = [0.0; 3];
    for (c, s) in sigma.iter_mut().enumerate() {
        let rss: f64 = used
            .iter()
            .map(|&k| (readings[k].u_v[c] - fit.predicted_v[k].expect("used")[c]).powi(2))
            .sum();
        *s = (rss / dof).sqrt();
    }
    readings.iter().map(|_| (sigma, dof)).collect()
}

/// Degrees of freedom as a budget table prints them: `inf` for infinite (or above a million),
/// else the whole number.
pub fn degrees_of_freedom_text(nu: Option<f64>) -> String {
    match nu {
        Some(nu) if nu < 1e6 => format!("{nu:.0}"),
        _ => "inf".to_string(),
    }
}

/// The standard uncertainty of an angle the estimator uses, arc-seconds: the encoder's
/// noise and quantisation when it uses an encoder reading, else the setting error.
fn angle_sigma_arcsec(tolerances: &BenchTolerances, encoder_used: bool) -> f64 {
    crate::estimate::AnglePriors::from_tolerances(tolerances).sigma_arcsec(encoder_used)
}

/// Rounds a coverage factor's quantile the way the GUM's table G.2 quotes it (2.00 at
/// infinity for 95.45 %) without hiding a larger one.
fn round_k(k: f64) -> f64 {
    (k * 1000.0).round() / 1000.0
}

/// The uncertainty of `fit` (made by `estimator` from `readings`) under `tolerances`.
pub fn evaluate(
    estimator: &dyn Estimator,
    readings: &[Reading],
    fit: &Fit,
    tolerances: &BenchTolerances,
) -> Result<Uncertainty, SolveError> {
    let g = influence(estimator, readings, fit)?;
    let n = readings.len();
    let names = fit.coefficients.parameter_names();
    let count = names.len();
    // Type A: each row and channel independent.
    let rows = repeatability(readings, fit);
    let mut cov_a = DMatrix::zeros(count, count);
    let mut type_a_dof_denominator = vec![0.0; count];
    for (k, (sigma, dof)) in rows.iter().enumerate() {
        for (c, sigma_c) in sigma.iter().enumerate() {
            let col = g.column(3 * k + c) * *sigma_c;
            cov_a += &col * col.transpose();
            for i in 0..count {
                type_a_dof_denominator[i] += col[i].powi(4) / dof;
            }
        }
    }
    // Type B: each elementary error of the bench.
    let encoder_used = estimator.uses_encoder_angles();
    let mut cov_b = DMatrix::zeros(count, count);
    let mut per_source: std::collections::BTreeMap<UncertaintySource, Vec<f64>> =
        Default::default();
    let mut distribution_of: std::collections::BTreeMap<UncertaintySource, &'static str> =
        Default::default();
    // Per coefficient: the rectangular errors' half-widths and the normal ones' variance.
    let mut rectangular_half_widths: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut normal_b_variance = vec![0.0; count];
    let mut common_effects = Vec::new();
    for e in elementary_errors(&fit.coefficients, readings, encoder_used, tolerances) {
        debug_assert_eq!(e.dy.len(), 3 * n);
        let effect = &g * &e.dy * e.sigma;
        cov_b += &effect * effect.transpose();
        for i in 0..count {
            if e.rectangular {
                rectangular_half_widths[i].push(effect[i].abs() * 3f64.sqrt());
            } else {
                normal_b_variance[i] += effect[i].powi(2);
            }
        }
        if e.source != UncertaintySource::AngleReading {
            common_effects.push(CommonEffect {
                source: e.source,
                key: e.key.clone(),
                effect: effect.iter().copied().collect(),
            });
        }
        distribution_of.insert(e.source, e.distribution);
        let slot = per_source
            .entry(e.source)
            .or_insert_with(|| vec![0.0; count]);
        for i in 0..count {
            slot[i] += effect[i].powi(2);
        }
    }
    let cov = &cov_a + &cov_b;
    let units = |i: usize| match i {
        0..3 => "V",
        3..12 => "V/g",
        _ => "V/g^2",
    };
    let mut budget = Vec::with_capacity(count);
    for i in 0..count {
        let var_a = cov_a[(i, i)].max(0.0);
        let mut contributions = Vec::new();
        let nu_a = (var_a > 0.0 && type_a_dof_denominator[i] > 0.0)
            .then(|| var_a.powi(2) / type_a_dof_denominator[i]);
        if var_a > 0.0 {
            contributions.push(Contribution {
                source: UncertaintySource::Repeatability,
                evaluation: EvaluationType::A,
                distribution: "normal (t)".to_string(),
                standard_uncertainty: var_a.sqrt(),
                degrees_of_freedom: nu_a,
            });
        }
        for (source, var) in &per_source {
            if var[i] > 0.0 {
                contributions.push(Contribution {
                    source: *source,
                    evaluation: EvaluationType::B,
                    distribution: distribution_of[source].to_string(),
                    standard_uncertainty: var[i].sqrt(),
                    degrees_of_freedom: None,
                });
            }
        }
        contributions.sort_by(|a, b| b.standard_uncertainty.total_cmp(&a.standard_uncertainty));
        let var = cov[(i, i)].max(0.0);
        let u = var.sqrt();
        // Welch-Satterthwaite: only the type A part has finite degrees of freedom.
        let nu_eff = nu_a.map(|nu_a| var.powi(2) / (var_a.powi(2) / nu_a));
        // The coverage interval of the budget's own distributions (module `coverage`).
        let normal_variance = var_a + normal_b_variance[i];
        let composition = ErrorComposition {
            rectangular_half_widths: std::mem::take(&mut rectangular_half_widths[i]),
            normal_sigma: normal_variance.sqrt(),
            normal_dof: nu_a.map(|nu_a| normal_variance.powi(2) / (var_a.powi(2) / nu_a)),
        };
        let coverage = composition.coverage(COVERAGE_PROBABILITY);
        let (k, coverage_method) = if coverage.convolved {
            (
                round_k(coverage.coverage_factor),
                CoverageMethod::Convolution,
            )
        } else {
            (
                round_k(coverage_factor(nu_eff, COVERAGE_PROBABILITY)),
                CoverageMethod::StudentT,
            )
        };
        budget.push(CoefficientBudget {
            name: names[i].clone(),
            unit: units(i).to_string(),
            contributions,
            standard_uncertainty: u,
            effective_degrees_of_freedom: nu_eff,
            coverage_factor: k,
            coverage_method,
            expanded_uncertainty: k * u,
        });
    }
    let rows_of = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..count)
            .map(|i| (0..count).map(|j| m[(i, j)]).collect())
            .collect()
    };
    let correlation = DMatrix::from_fn(count, count, |i, j| {
        let d = (cov[(i, i)] * cov[(j, j)]).sqrt();
        if i == j {
            1.0
        } else if d > 0.0 {
            cov[(i, j)] / d
        } else {
            0.0
        }
    });
    Ok(Uncertainty {
        tolerances: *tolerances,
        coverage_probability: COVERAGE_PROBABILITY,
        budget,
        covariance: rows_of(&cov),
        covariance_type_a: rows_of(&cov_a),
        correlation: rows_of(&correlation),
        common_effects,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_factors_follow_the_gum_table() {
        // GUM table G.2, p = 95.45 %: nu = 1: 13.97, 2: 4.53, 10: 2.28, 50: 2.05, inf: 2.00.
        let k = |nu| round_k(coverage_factor(nu, COVERAGE_PROBABILITY));
        assert!((k(Some(1.0)) - 13.97).abs() < 0.01, "{}", k(Some(1.0)));
        assert!((k(Some(2.0)) - 4.53).abs() < 0.01);
        assert!((k(Some(10.0)) - 2.28).abs() < 0.01);
        assert!((k(Some(50.0)) - 2.05).abs() < 0.01);
        assert!((k(None) - 2.00).abs() < 0.001);
    }

    /// The analytic influence matrices agree with refitting.
    #[test]
    fn analytic_influence_matches_refits() {
        use crate::estimate::{Estimator, LeastSquares, MountingAware};
        use crate::plan::TestPlan;
        let (_, readings) = crate::simulate::example_test(&TestPlan::extended(), 5);
        for estimator in [&LeastSquares as &dyn Estimator, &MountingAware::default()] {
            let fit = estimator.fit(&readings).unwrap();
            let analytic = fit.influence.clone().unwrap();
            let mut bare = fit.clone();
            bare.influence = None;
            // Refits with a small step (the mounting-aware estimator is only nearly linear).
            let numeric = influence(estimator, &readings, &bare).unwrap();
            let scale = analytic.abs().max();
            let worst = (&analytic - &numeric).abs().max();
            assert!(
                worst < 1e-3 * scale,
                "{:?}: worst {worst:e} of {scale:e}",
                estimator.kind()
            );
        }
    }

    #[test]
    fn degrees_of_freedom_print_as_a_budget_table_gives_them() {
        assert_eq!(degrees_of_freedom_text(None), "inf");
        assert_eq!(degrees_of_freedom_text(Some(2e6)), "inf");
        assert_eq!(degrees_of_freedom_text(Some(19.4)), "19");
    }

    /// A bound stated as `k` sigma of a normal gives `u = bound / k`, is named normal in the
    /// budget, and leaves the coverage factor to Student's t; stated rectangular, the same
    /// bound gives `bound / sqrt 3` and (dominant on Kxx) a convolved `k` near 1.65.
    #[test]
    fn a_bound_stated_normal_gives_its_sigma_and_a_normal_coverage_factor() {
        use crate::plan::TestPlan;
        use crate::{solve, SolveOptions, SolverKind};
        let (_, readings) = crate::simulate::example_test(&TestPlan::standard(), 5);
        let budget_of = |distribution: BoundDistribution| {
            let meter = VoltmeterAccuracy {
                distribution,
                ..VoltmeterAccuracy::hp34401a_one_year_10v()
            };
            let tolerances = BenchTolerances {
                voltmeters: [meter; 3],
                ..BenchTolerances::none()
            };
            let options = SolveOptions {
                tolerances,
                ..SolveOptions::default()
            };
            let estimator = SolverKind::ClosedForm.estimator_for(&tolerances);
            let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
            let u = solution.uncertainty.unwrap();
            u.budget[3].clone() // Kxx
        };
        let rectangular = budget_of(BoundDistribution::Rectangular);
        let normal = budget_of(BoundDistribution::NormalK(2.0));
        let meter = |b: &CoefficientBudget| {
            b.contributions
                .iter()
                .find(|c| c.source == UncertaintySource::VoltmeterX)
                .cloned()
                .unwrap()
        };
        let ratio = meter(&normal).standard_uncertainty / meter(&rectangular).standard_uncertainty;
        assert!((ratio - 3f64.sqrt() / 2.0).abs() < 1e-9, "{ratio}");
        assert_eq!(meter(&rectangular).distribution, "rectangular");
        assert_eq!(meter(&normal).distribution, "normal");
        assert_eq!(rectangular.coverage_method, CoverageMethod::Convolution);
        assert!(rectangular.coverage_factor < 1.8, "{rectangular:?}");
        assert_eq!(normal.coverage_method, CoverageMethod::StudentT);
        assert!(normal.coverage_factor >= 2.0, "{normal:?}");
    }

    #[test]
    fn the_34401a_specification_reads_as_the_manual_states_it() {
        let m = VoltmeterAccuracy::hp34401a_one_year_10v();
        // 10 V on the 10 V range: 350 uV + 50 uV = 400 uV (the 1-year test limit).
        assert!((10.0 * m.gain_bound() + m.offset_bound_v() - 400e-6).abs() < 1e-12);
    }
}
