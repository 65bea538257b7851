//! [`solve`]: one estimator's fit of a test's readings, then what every estimator shares:
//! the model asked for (`auto`: both, and a nested-model F-test), residuals normalised by a
//! robust per-channel scale, chi-square, drift per pass, outliers set aside one at a time,
//! the GUM uncertainty and the fit's diagnosis.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use statrs::distribution::{ContinuousCDF, FisherSnedecor};

use serde::{Deserialize, Serialize};

use crate::estimate::{BenchEstimate, Covariance12, Estimator, SolveError, SolverKind};
use crate::geometry::Mounting;
use crate::model::{Coefficients, COEFFICIENT_COUNT};
use crate::reading::Reading;
use crate::second_order::{ModelKind, AUTO_SIGNIFICANCE};
use crate::solve::diagnosis;
use crate::solve::residuals::{PassDrift, RowResidual};
use crate::tolerances::BenchTolerances;
use crate::uncertainty::Uncertainty;

/// Options shared by every estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// A row whose normalised residual exceeds this (in sigma) is flagged.
    pub outlier_threshold_sigma: f64,
    /// Leave flagged rows out and solve again.
    pub exclude_outliers: bool,
    /// The bench's tolerances, for the type B uncertainty of every estimator. Default: a lab's
    /// bench ([`BenchTolerances::default`]).
    pub tolerances: BenchTolerances,
    /// The model: linear (default), second-order or auto.
    pub model: ModelKind,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            outlier_threshold_sigma: 5.0,
            exclude_outliers: false,
            tolerances: BenchTolerances::default(),
            model: ModelKind::Linear,
        }
    }
}

/// A solved calibration with its diagnostics.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The estimator used.
    pub solver: SolverKind,
    /// The coefficients.
    pub coefficients: Coefficients,
    /// Their combined covariance (type A plus type B, [`Solution::uncertainty`]).
    pub covariance: Option<Covariance12>,
    /// The GUM uncertainty: budget per coefficient, covariance and correlation.
    pub uncertainty: Option<Uncertainty>,
    /// The fit's own covariance, when the estimator gives one (for the linear estimators the
    /// readings' noise only, for the mounting-aware one its posterior under its priors).
    pub fit_covariance: Option<Covariance12>,
    /// Residuals of the rows used.
    pub residuals: Vec<RowResidual>,
    /// RMS of every residual of the rows used, volts.
    pub residual_rms_v: f64,
    /// Sum of squared residuals over the rows' std of the mean, when every row has stds.
    pub chi_square: Option<f64>,
    /// Residual degrees of freedom.
    pub degrees_of_freedom: usize,
    /// Rows (0-based) flagged as outliers (see [`solve`]).
    pub outliers: Vec<usize>,
    /// Rows (0-based) left out of this solution because they were flagged.
    pub excluded: Vec<usize>,
    /// The bench's errors, for the mounting-aware estimator.
    pub bench: Option<BenchEstimate>,
    /// Full-turn differences of each pass.
    pub drift: Vec<PassDrift>,
    /// What the residuals look like, when there is a chi-square ([`diagnosis`]).
    pub fit_diagnosis: Option<diagnosis::FitDiagnosis>,
    /// The `auto` model's test, when the model was `auto`.
    pub model_selection: Option<ModelSelection>,
    /// Remarks.
    pub notes: Vec<String>,
}

impl Solution {
    /// Standard deviations of the 12 coefficients, when there is a covariance.
    pub fn std(&self) -> Option<Coefficients> {
        self.covariance.map(|cov| {
            let mut values = [0.0; COEFFICIENT_COUNT];
            for (i, v) in values.iter_mut().enumerate() {
                *v = cov[(i, i)].max(0.0).sqrt();
            }
            Coefficients::from_array(&values)
        })
    }
}

/// Checks the readings and solves them with `estimator`, then computes residuals, outliers and
/// drift.
///
/// Outliers are found one at a time, as a blunder in least squares smears into its neighbours'
/// residuals: the row with the largest normalised residual above the threshold is set aside and
/// the rest solved again, until no row exceeds it (at most a tenth of the rows are set aside).
/// The rows set aside are the flagged ones; with `exclude_outliers` the solution returned is the
/// one without them, otherwise the solution of every row.
pub fn solve(
    estimator: &dyn Estimator,
    readings: &[Reading],
    options: &SolveOptions,
) -> Result<Solution, SolveError> {
    match options.model {
        ModelKind::Linear => solve_model(estimator, readings, options, false),
        ModelKind::SecondOrder => solve_model(estimator, readings, options, true),
        ModelKind::Auto => solve_auto(estimator, readings, options),
    }
}

/// The `auto` model: the linear and the second-order solutions, and the nested-model F-test
/// between them at [`AUTO_SIGNIFICANCE`]; the second-order one is chosen only when its terms
/// are significant.
fn solve_auto(
    estimator: &dyn Estimator,
    readings: &[Reading],
    options: &SolveOptions,
) -> Result<Solution, SolveError> {
    let mut linear = solve_model(estimator, readings, options, false)?;
    let second = match solve_model(estimator, readings, options, true) {
        Ok(second) => second,
        Err(e) => {
            linear.notes.push(format!(
                "model auto: linear (the second-order model cannot be solved: {e})"
            ));
            return Ok(linear);
        }
    };
    let misfit = |s: &Solution| -> f64 {
        s.chi_square
            .unwrap_or_else(|| s.residual_rms_v.powi(2) * (3 * s.residuals.len()) as f64)
    };
    let df1 = linear
        .degrees_of_freedom
        .saturating_sub(second.degrees_of_freedom);
    let df2 = second.degrees_of_freedom;
    let (s_lin, s_sec) = (misfit(&linear), misfit(&second));
    let (f, p) = if df1 == 0 || df2 == 0 || s_sec <= 0.0 {
        (0.0, 1.0)
    } else {
        let f = ((s_lin - s_sec).max(0.0) / df1 as f64) / (s_sec / df2 as f64);
        let p = FisherSnedecor::new(df1 as f64, df2 as f64)
            .map(|d| 1.0 - d.cdf(f))
            .unwrap_or(1.0);
        (f, p)
    };
    let chosen = if p < AUTO_SIGNIFICANCE {
        ModelKind::SecondOrder
    } else {
        ModelKind::Linear
    };
    let selection = ModelSelection {
        chosen,
        f_statistic: f,
        p_value: p,
        df1,
        df2,
        significance: AUTO_SIGNIFICANCE,
    };
    let mut out = if chosen == ModelKind::SecondOrder {
        second
    } else {
        linear
    };
    out.notes.push(selection.describe());
    out.model_selection = Some(selection);
    Ok(out)
}

/// The outcome of the `auto` model's nested-model test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelSelection {
    /// The model chosen.
    pub chosen: ModelKind,
    /// `F = ((S_linear - S_second) / df1) / (S_second / df2)`, S the chi-square (or the
    /// residual sum of squares without stds).
    pub f_statistic: f64,
    /// `P(F' > F)` under the linear model.
    pub p_value: f64,
    /// The second-order terms the test estimated (degrees of freedom of the numerator).
    pub df1: usize,
    /// The second-order fit's residual degrees of freedom.
    pub df2: usize,
    /// The significance level.
    pub significance: f64,
}

impl ModelSelection {
    /// The test in one sentence.
    pub fn describe(&self) -> String {
        format!(
            "model auto: {} (nested-model F-test of the second-order terms: F = {:.2} on {} and \
             {} degrees of freedom, p = {:.2e}, {} the significance level {})",
            self.chosen,
            self.f_statistic,
            self.df1,
            self.df2,
            self.p_value,
            if self.p_value < self.significance {
                "below"
            } else {
                "not below"
            },
            self.significance
        )
    }
}

/// [`solve`] with one model.
fn solve_model(
    estimator: &dyn Estimator,
    readings: &[Reading],
    options: &SolveOptions,
    second_order: bool,
) -> Result<Solution, SolveError> {
    check_finite(readings)?;
    if second_order && estimator.kind() == SolverKind::ClosedForm {
        return Err(SolveError::LinearOnly {
            solver: SolverKind::ClosedForm,
        });
    }
    let missing = missing_stops(readings);
    if !missing.is_empty() && estimator.kind() == SolverKind::ClosedForm {
        {
            let closed_missing = missing_stops_of(readings, &[Mounting::M1, Mounting::M2]);
            if !closed_missing.is_empty() {
                let solvable_by = [SolverKind::LeastSquares, SolverKind::MountingAware]
                    .into_iter()
                    .filter(|k| k.estimator().fit(readings).is_ok())
                    .map(|k| k.name().to_string())
                    .collect();
                return Err(SolveError::IncompleteTest {
                    missing: closed_missing,
                    solvable_by,
                });
            }
        }
    }
    let mut full = solve_subset(estimator, readings, &[], &options.tolerances, second_order)?;
    let limit = readings.len() / 10;
    let mut flagged: Vec<usize> = Vec::new();
    let mut current = full.clone();
    while flagged.len() < limit {
        let Some(worst) = worst_row(&current, options.outlier_threshold_sigma) else {
            break;
        };
        flagged.push(worst);
        match solve_subset(
            estimator,
            readings,
            &flagged,
            &options.tolerances,
            second_order,
        ) {
            Ok(next) => current = next,
            // Setting the row aside made the rest unsolvable (e.g. a position the closed form
            // needs): keep it flagged, and stop looking.
            Err(_) => {
                break;
            }
        }
    }
    flagged.sort_unstable();
    if !missing.is_empty() {
        let note = format!(
            "the plan's stops missing from the readings: {}",
            missing.join(", ")
        );
        full.notes.push(note);
    }
    if options.exclude_outliers && !flagged.is_empty() {
        if let Ok(mut cleaned) = solve_subset(
            estimator,
            readings,
            &flagged,
            &options.tolerances,
            second_order,
        ) {
            cleaned.outliers = flagged.clone();
            cleaned.excluded = flagged;
            cleaned.notes.push(format!(
                "{} flagged row(s) excluded and the readings solved again",
                cleaned.excluded.len()
            ));
            if !missing.is_empty() {
                cleaned.notes.push(format!(
                    "the plan's stops missing from the readings: {}",
                    missing.join(", ")
                ));
            }
            attach_diagnosis(&mut cleaned, readings);
            return Ok(cleaned);
        }
        full.notes
            .push("flagged rows could not be excluded: the rest cannot be solved".to_string());
    }
    full.outliers = flagged;
    attach_diagnosis(&mut full, readings);
    Ok(full)
}

/// Diagnoses the fit and, when its chi-square is too large, says so in the notes.
fn attach_diagnosis(solution: &mut Solution, readings: &[Reading]) {
    solution.fit_diagnosis = diagnosis::diagnose(
        diagnosis::FitSummary {
            solver: solution.solver,
            chi_square: solution.chi_square,
            degrees_of_freedom: solution.degrees_of_freedom,
            residuals: &solution.residuals,
        },
        readings,
    );
    if let Some(d) = &solution.fit_diagnosis {
        if d.exceeded {
            solution.notes.push(d.verdict.clone());
        }
    }
}

/// The stops of the eight-point plan the readings imply that are not among them: for every
/// mounting present, passes 1 to the largest pass of any row, positions 1 to 9 (or to the
/// largest position of that mounting in a longer plan). Each entry names a mounting, a pass and
/// the missing positions (`M2 pass 2 positions 4-9`).
pub fn missing_stops(readings: &[Reading]) -> Vec<String> {
    let mut mountings: Vec<Mounting> = readings.iter().map(|r| r.mounting).collect();
    mountings.sort();
    mountings.dedup();
    missing_stops_of(readings, &mountings)
}

/// [`missing_stops`] for the given mountings (present or not).
fn missing_stops_of(readings: &[Reading], mountings: &[Mounting]) -> Vec<String> {
    let passes = readings.iter().map(|r| r.pass).max().unwrap_or(0).max(1);
    let mut out = Vec::new();
    for &m in mountings {
        let positions = readings
            .iter()
            .filter(|r| r.mounting == m)
            .map(|r| r.position)
            .max()
            .unwrap_or(0)
            .max(crate::plan::POSITIONS_PER_PASS);
        for pass in 1..=passes {
            let absent: Vec<u32> = (1..=positions)
                .filter(|&l| {
                    !readings
                        .iter()
                        .any(|r| r.mounting == m && r.pass == pass && r.position == l)
                })
                .collect();
            if absent.is_empty() {
                continue;
            }
            if absent.len() as u32 == positions {
                out.push(format!("{m} pass {pass} (all {positions} positions)"));
            } else if absent.len() == 1 {
                out.push(format!("{m} pass {pass} position {}", absent[0]));
            } else {
                out.push(format!("{m} pass {pass} positions {}", ranges(&absent)));
            }
        }
    }
    out
}

/// `1, 2, 3, 5, 7, 8` as `1-3, 5, 7-8`.
fn ranges(values: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < values.len() {
        let start = values[i];
        let mut end = start;
        while i + 1 < values.len() && values[i + 1] == end + 1 {
            i += 1;
            end = values[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(", ")
}

/// The row with the largest normalised residual, when it exceeds `threshold`.
fn worst_row(solution: &Solution, threshold: f64) -> Option<usize> {
    solution
        .residuals
        .iter()
        .map(|r| {
            (
                r.row,
                r.normalized.iter().fold(0.0f64, |m, n| m.max(n.abs())),
            )
        })
        .filter(|(_, n)| *n > threshold)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(row, _)| row)
}

/// Solves the readings without the `excluded` rows (0-based indices), with residuals and drift.
fn solve_subset(
    estimator: &dyn Estimator,
    readings: &[Reading],
    excluded: &[usize],
    tolerances: &BenchTolerances,
    second_order: bool,
) -> Result<Solution, SolveError> {
    let kept: Vec<usize> = (0..readings.len())
        .filter(|i| !excluded.contains(i))
        .collect();
    let subset: Vec<Reading> = kept.iter().map(|&i| readings[i].clone()).collect();
    if subset.is_empty() {
        return Err(SolveError::Empty);
    }
    let fit = if second_order {
        estimator.fit_second_order(&subset)?
    } else {
        estimator.fit(&subset)?
    };
    let uncertainty = crate::uncertainty::evaluate(estimator, &subset, &fit, tolerances)?;
    let mut fit = fit;
    if let Some(bench) = &mut fit.bench {
        // The fit numbered the subset's rows; the solution numbers the input's.
        for c in &mut bench.angle_corrections {
            c.row = kept[c.row];
        }
    }
    let mut raw: Vec<RawResidual> = Vec::new();
    // Each residual over its spread relative to the noise: what outliers are judged on.
    let mut standardised: Vec<RawResidual> = Vec::new();
    for (k, predicted) in fit.predicted_v.iter().enumerate() {
        if let Some(p) = predicted {
            let r = subset[k].voltages() - p;
            let spread = fit
                .residual_spread
                .as_ref()
                .map(|s| s[k])
                .unwrap_or([1.0; 3]);
            let standard = Vector3::from_fn(|c, _| r[c] / spread[c].max(RESIDUAL_SPREAD_FLOOR));
            raw.push((kept[k], r, subset[k].std_of_mean_v()));
            standardised.push((kept[k], standard, None));
        }
    }
    let scale = robust_scale(&standardised);
    let residuals: Vec<RowResidual> = raw
        .iter()
        .zip(&standardised)
        .map(|((row, r, _), (_, standard, _))| RowResidual {
            row: *row,
            residual_v: [r[0], r[1], r[2]],
            normalized: [0, 1, 2].map(|c| standard[c] / scale[c]),
        })
        .collect();
    let count = (raw.len() * 3).max(1) as f64;
    let residual_rms_v = (raw.iter().map(|(_, r, _)| r.norm_squared()).sum::<f64>() / count).sqrt();
    let chi_square = raw
        .iter()
        .map(|(_, r, s)| {
            s.map(|s| {
                (0..3)
                    .map(|c| (r[c] / s[c].max(1e-15)).powi(2))
                    .sum::<f64>()
            })
        })
        .sum::<Option<f64>>();
    Ok(Solution {
        solver: estimator.kind(),
        coefficients: fit.coefficients,
        covariance: Some(uncertainty.covariance12()),
        uncertainty: Some(uncertainty),
        fit_covariance: fit.covariance,
        residuals,
        residual_rms_v,
        chi_square,
        degrees_of_freedom: (raw.len() * 3).saturating_sub(fit.parameters),
        outliers: Vec::new(),
        excluded: Vec::new(),
        bench: fit.bench,
        drift: pass_drift(readings),
        fit_diagnosis: None,
        model_selection: None,
        notes: fit.notes,
    })
}

/// A row's index, its residual (volts) and its std of the mean, when it has stds.
type RawResidual = (usize, Vector3<f64>, Option<[f64; 3]>);

/// Smallest residual scale, volts: below any voltmeter's resolution, it keeps rounding noise
/// of perfect data from counting as outliers.
const RESIDUAL_SCALE_FLOOR_V: f64 = 1e-9;

/// Smallest residual spread used to standardise a residual: a residual the fit can almost
/// reproduce exactly is not made an outlier by dividing by nearly zero.
const RESIDUAL_SPREAD_FLOOR: f64 = 0.1;

/// Per channel, 1.4826 times the median absolute residual: a scale that outliers do not inflate.
fn robust_scale(raw: &[RawResidual]) -> [f64; 3] {
    let mut out = [RESIDUAL_SCALE_FLOOR_V; 3];
    for (c, slot) in out.iter_mut().enumerate() {
        let mut abs: Vec<f64> = raw.iter().map(|(_, r, _)| r[c].abs()).collect();
        if abs.is_empty() {
            continue;
        }
        abs.sort_by(|a, b| a.total_cmp(b));
        let median = abs[abs.len() / 2];
        *slot = (1.4826 * median).max(RESIDUAL_SCALE_FLOOR_V);
    }
    out
}

/// The full-turn difference (position 9 minus position 1) of every pass that has both.
pub fn pass_drift(readings: &[Reading]) -> Vec<PassDrift> {
    let mut firsts: BTreeMap<(Mounting, u32), [f64; 3]> = BTreeMap::new();
    let mut lasts: BTreeMap<(Mounting, u32), [f64; 3]> = BTreeMap::new();
    for r in readings {
        match r.position {
            1 => {
                firsts.insert((r.mounting, r.pass), r.u_v);
            }
            9 => {
                lasts.insert((r.mounting, r.pass), r.u_v);
            }
            _ => {}
        }
    }
    firsts
        .iter()
        .filter_map(|(key, first)| {
            lasts.get(key).map(|last| PassDrift {
                mounting: key.0,
                pass: key.1,
                delta_v: [last[0] - first[0], last[1] - first[1], last[2] - first[2]],
            })
        })
        .collect()
}

fn check_finite(readings: &[Reading]) -> Result<(), SolveError> {
    if readings.is_empty() {
        return Err(SolveError::Empty);
    }
    for (row, r) in readings.iter().enumerate() {
        let mut fields: Vec<(&'static str, f64)> = vec![
            ("phi_set_deg", r.phi_set_deg),
            ("ux_v", r.u_v[0]),
            ("uy_v", r.u_v[1]),
            ("uz_v", r.u_v[2]),
        ];
        if let Some(p) = r.phi_read_deg {
            fields.push(("phi_read_deg", p));
        }
        if let Some(s) = r.std_v {
            fields.extend([("ux_std_v", s[0]), ("uy_std_v", s[1]), ("uz_std_v", s[2])]);
        }
        if let Some((field, value)) = fields.into_iter().find(|(_, v)| !v.is_finite()) {
            return Err(SolveError::NonFinite { row, field, value });
        }
    }
    Ok(())
}
