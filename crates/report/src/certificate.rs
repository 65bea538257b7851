//! The [`Certificate`]: everything the certificate, the passport and the DCC show, independent
//! of gRPC and of the journal; its verdict, dates and traceability, and a temperature
//! calibration's [`ThermalSection`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use trical_solver::report::SolutionReport;
use trical_solver::thermal::{
    SecondOrderPoint, TemperaturePoint, ThermalError, ThermalModel, ThermalOptions,
};
use trical_solver::thermal_referral::{StopTemperatureBudget, TemperatureComponent};
use trical_solver::Reading;

use crate::admin::{Administration, InstrumentTrace};
use crate::format;

/// Everything the certificate and the passport show, independent of gRPC and of the journal.
///
/// `report` serialises as the solver's own JSON (`result.json`), so a certificate round-trips
/// through JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// The run id (the journal's directory name).
    pub run_id: String,
    /// Serial number of the block under test.
    pub unit_serial: String,
    /// Who ran the test.
    pub operator: String,
    /// When the run was created, RFC 3339 UTC text as recorded.
    pub created_utc: String,
    /// The plan's name (`standard`, `extended`, `check`, ...).
    pub plan_name: String,
    /// The solver asked for (`closed-form`, `least-squares`, `mounting-aware`).
    pub solver: String,
    /// How local g was obtained, for people: e.g. `g = 9.80665 m/s^2 (configured)`.
    pub site: String,
    /// Local g used, m/s^2.
    pub g_mps2: f64,
    /// Instrument identities by role (`dmm_x` -> its `*IDN?` reply, ...).
    #[serde(default)]
    pub instruments: BTreeMap<String, String>,
    /// The bench that measured it (`[bench] id`): what names the stand's own error sources
    /// when two results are compared (see [`crate::compared`]).
    #[serde(default)]
    pub bench_id: String,
    /// Version of the daemon (or tool) that made the run.
    #[serde(default)]
    pub daemon_version: String,
    /// The operator's free-text notes.
    #[serde(default)]
    pub notes: String,
    /// The run's state as recorded (`completed`, `aborted`, ...).
    pub state: String,
    /// For a check run: the run whose coefficients are checked.
    #[serde(default)]
    pub coefficients_from_run: Option<String>,
    /// The solution: coefficients, uncertainties, residuals, drift, gravity check.
    pub report: SolutionReport,
    /// The readings the solution came from, in the solver's row order, to label stops by
    /// mounting, pass and position; empty when not at hand (stops are then labelled by row).
    #[serde(default)]
    pub readings: Vec<Reading>,
    /// Another solution of the same block to set beside this one (e.g. the standard test's),
    /// with its label.
    #[serde(default)]
    pub comparison: Option<(String, SolutionReport)>,
    /// A temperature calibration: the solution at each set point and the temperature models
    /// of the coefficients. `report` is then the solution at the temperature nearest `T_ref`.
    /// Absent (`None`, and absent from older JSON) for a test at one temperature.
    #[serde(default)]
    pub thermal: Option<ThermalSection>,
    /// The clause 7.8 contents: laboratory, customer, item, dates, approval, traceability,
    /// deviations (all defaulted in JSON made before they existed).
    #[serde(default)]
    pub admin: Administration,
}

/// The readings, when they match the report row for row (the gravity check has one attitude
/// per reading, in order); otherwise none, and stops are labelled by row number.
pub(crate) fn matched_readings(cert: &Certificate) -> Option<&[Reading]> {
    let n = cert.report.gravity_check.attitudes.len();
    (!cert.readings.is_empty() && cert.readings.len() == n).then_some(cert.readings.as_slice())
}

/// Whether a budget source's errors are the same at every set point of a sweep: the bench's
/// levelling and zero, the voltmeters, and the brackets when the block stays mounted.
fn is_common(source: trical_solver::uncertainty::UncertaintySource, bracket_common: bool) -> bool {
    use trical_solver::uncertainty::UncertaintySource as S;
    match source {
        S::Repeatability | S::AngleReading => false,
        S::Bracket => bracket_common,
        S::ShaftTilt | S::AngleZero | S::VoltmeterX | S::VoltmeterY | S::VoltmeterZ => true,
    }
}

/// A solution's common errors one by one, signed, for the parameters `offset..offset + count`
/// of its budget.
fn common_effects(
    report: &SolutionReport,
    bracket_common: bool,
    offset: usize,
    count: usize,
) -> Vec<trical_solver::uncertainty::CommonEffect> {
    let Some(u) = report.uncertainty.as_ref() else {
        return Vec::new();
    };
    u.common_effects
        .iter()
        .filter(|e| is_common(e.source, bracket_common))
        .filter_map(|e| {
            Some(trical_solver::uncertainty::CommonEffect {
                effect: e.effect.get(offset..offset + count)?.to_vec(),
                ..e.clone()
            })
        })
        .collect()
}

/// Each parameter's uncertainty (the 12 coefficients, then any second-order terms) split into
/// the part of its own set point (type A, the angle readings, and the brackets when every set
/// point remounts the block) and the part common to every set point of the run (the
/// levelling, the voltmeters, the brackets of a mounting-major run), from the solution's GUM
/// budget; `None` without a budget.
fn split_uncertainty(
    report: &SolutionReport,
    bracket_common: bool,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let u = report.uncertainty.as_ref()?;
    let mut own = Vec::with_capacity(u.budget.len());
    let mut common = Vec::with_capacity(u.budget.len());
    for b in &u.budget {
        let (mut o, mut c) = (0.0, 0.0);
        for part in &b.contributions {
            let v = part.standard_uncertainty.powi(2);
            if is_common(part.source, bracket_common) {
                c += v;
            } else {
                o += v;
            }
        }
        // A point's own uncertainty is never zero (a noiseless simulation): floor it at a
        // millionth of the total so that the weights stay finite.
        own.push(o.sqrt().max(1e-6 * b.standard_uncertainty).max(1e-15));
        common.push(c.sqrt());
    }
    Some((own, common))
}

/// The first `N` values from `offset`, when `values` has them.
fn block<const N: usize>(values: &[f64], offset: usize) -> Option<[f64; N]> {
    values.get(offset..offset + N)?.try_into().ok()
}

/// A temperature's solution as a point of the temperature models.
fn temperature_point(t: &TemperatureResult, bracket_common: bool) -> TemperaturePoint {
    let split = split_uncertainty(&t.report, bracket_common);
    let own = split.as_ref().map(|(own, _)| own.as_slice());
    let common = split.as_ref().map(|(_, common)| common.as_slice());
    let second_order = t.report.coefficients.coefficients().second_order.map(|q| {
        let terms = q.to_array();
        SecondOrderPoint {
            terms_v_per_g2: terms,
            std: own.and_then(|s| block(s, 12)),
            common_std: common.and_then(|s| block(s, 12)),
            common_effects: common_effects(
                &t.report,
                bracket_common,
                12,
                trical_solver::second_order::TERM_COUNT,
            ),
        }
    });
    TemperaturePoint {
        temperature_c: t.temperature_c,
        temperature_std_c: t.temperature_std_c,
        coefficients: format::coefficient_values(&t.report.coefficients),
        std: own
            .and_then(|s| block(s, 0))
            .or_else(|| t.report.std.as_ref().map(format::coefficient_values)),
        common_std: common.and_then(|s| block(s, 0)),
        common_effects: common_effects(&t.report, bracket_common, 0, 12),
        second_order,
    }
}

impl Certificate {
    /// The verdict: true when the gravity check passed at every attitude and at least one
    /// attitude was checked (an empty check proves nothing, so it is not a pass).
    ///
    /// With a [`ThermalSection`], the gravity check must also have passed (and not been empty)
    /// at every temperature of the section, and the section must hold at least one
    /// temperature: one temperature outside the band fails the whole certificate. The
    /// temperature models' warnings are shown but do not decide the verdict.
    pub fn passed(&self) -> bool {
        verdict(&self.report) && self.thermal.as_ref().is_none_or(ThermalSection::passed)
    }
}

/// The solution at one set point of a temperature calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemperatureResult {
    /// The chamber's set point, degrees Celsius.
    pub set_point_c: f64,
    /// The block's mean temperature over the stops solved, degrees Celsius (the temperature
    /// the models are fitted against).
    pub temperature_c: f64,
    /// Its standard uncertainty, degrees Celsius (`trical_solver::thermal::point_temperature`:
    /// the readings' scatter and resolution); `None`: taken as exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_std_c: Option<f64>,
    /// The solution at this temperature, with its own gravity check.
    pub report: SolutionReport,
}

/// A temperature calibration: the solution at each set point and the fitted models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThermalSection {
    /// Per set point: the set point, the mean block temperature, and that temperature's
    /// solution.
    pub temperatures: Vec<TemperatureResult>,
    /// The fitted models.
    pub model: ThermalModel,
    /// How the temperatures were taken into the fit (absent in results made before the joint
    /// fit: one temperature per set point).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointFit>,
}

/// How a sweep's fit treated each stop's own temperature ([`ThermalSection::fit_sweep`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointFit {
    /// Referral rounds until the slopes moved by less than a hundredth of their uncertainty
    /// (or the most allowed).
    pub iterations: usize,
    /// The diagnostic: the models fitted with one temperature per set point (each set point's
    /// stops taken as if at its mean temperature), as before the joint fit.
    pub per_set_point: ThermalModel,
    /// Per set point (in the order of `temperatures`): the block's lowest and highest reading
    /// over its stops, C.
    pub stop_range_c: Vec<[f64; 2]>,
    /// The largest standard uncertainty of one stop's temperature, by component, C.
    pub worst_stop: trical_solver::thermal_referral::StopTemperatureBudget,
    /// Each coefficient's temperature slope (first-order term) and its standard uncertainty
    /// by component: what the readings alone give, and what each temperature component adds.
    #[serde(default)]
    pub slope_budget: Vec<SlopeBudget>,
}

/// One coefficient's temperature slope and its standard uncertainty by component, in the
/// coefficient's unit per C.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlopeBudget {
    /// `U0x`, `Kxy`, ...
    pub coefficient: String,
    /// The slope.
    pub slope: f64,
    /// Its standard uncertainty with every component (the model's own).
    pub combined: f64,
    /// Its standard uncertainty from the readings' own scatter and what is each set point's
    /// own of the bench (the angles; the brackets when every set point remounts the block),
    /// with no temperature uncertainty at all.
    pub readings: f64,
    /// What the bench's errors shared by every set point add (the levelling, the zero, the
    /// voltmeters, the brackets of a block that stays mounted): each propagated signed through
    /// the fit, so that one whose effect changes with temperature (a bracket's rotation in
    /// `Kzy` through `Kzz(T)`) moves the slope. 0 in results written before it was kept.
    #[serde(default)]
    pub bench: f64,
    /// What each temperature component adds alone, in quadrature: `sqrt(u_with^2 -
    /// u_readings^2)`, in [`TemperatureComponent::ALL`]'s order.
    pub components: Vec<(TemperatureComponent, f64)>,
}

/// How a refit maps each stop's temperature budget.
type BudgetMap = dyn Fn(&StopTemperatureBudget) -> StopTemperatureBudget;

/// Each slope's budget (see [`SlopeBudget`]) of the joint fit's `model`: `refit` fits the
/// sweep again by the same model with each stop's temperature budget mapped (all components
/// removed, then one at a time).
fn slope_budget(
    model: &ThermalModel,
    refit: &dyn Fn(&BudgetMap) -> Result<ThermalModel, String>,
) -> Result<Vec<SlopeBudget>, String> {
    let slope_std = |m: &trical_solver::thermal::CoefficientModel| {
        m.terms_std
            .as_ref()
            .and_then(|s| s.get(1).copied())
            .unwrap_or(f64::NAN)
    };
    // Each refit's own part (its shared part taken out: the weights move it), so that the
    // components add in quadrature with the model's shared part to its u.
    let own_slope_std = |m: &trical_solver::thermal::CoefficientModel| {
        let shared = m
            .terms_common_std
            .as_ref()
            .and_then(|s| s.get(1).copied())
            .unwrap_or(0.0);
        let u = slope_std(m);
        (u * u - shared * shared).max(0.0).sqrt()
    };
    let bare = refit(&|_| StopTemperatureBudget::default())?;
    let alone: Vec<(TemperatureComponent, ThermalModel)> = TemperatureComponent::ALL
        .iter()
        .map(|&c| Ok((c, refit(&move |b: &StopTemperatureBudget| b.only(c))?)))
        .collect::<Result<_, String>>()?;
    Ok(model
        .models
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let readings = own_slope_std(&bare.models[i]);
            SlopeBudget {
                coefficient: m.name.clone(),
                slope: m.terms.get(1).copied().unwrap_or(0.0),
                combined: slope_std(m),
                readings,
                bench: m
                    .terms_common_std
                    .as_ref()
                    .and_then(|s| s.get(1).copied())
                    .unwrap_or(0.0),
                components: alone
                    .iter()
                    .map(|(c, with)| {
                        let u = own_slope_std(&with.models[i]);
                        (*c, (u * u - readings * readings).max(0.0).sqrt())
                    })
                    .collect(),
            }
        })
        .collect())
}

/// The most referral rounds of [`ThermalSection::fit_sweep`].
pub const MAX_REFERRAL_ROUNDS: usize = 6;

/// One set point's readings and what its temperature is: the mean of its stops' block
/// readings and its standard uncertainty, the readings' resolution only (a block that moves
/// during the set point is not an error: each stop is referred to this mean).
fn referred_temperature(
    readings: &[Reading],
    set_point_c: f64,
    resolution_c: f64,
) -> (f64, Option<f64>) {
    let measured: Vec<f64> = readings.iter().filter_map(|r| r.temperature_c).collect();
    match trical_solver::thermal::point_temperature(&measured, resolution_c) {
        Some((mean, _)) => (mean, Some(resolution_c / 12f64.sqrt())),
        None => (set_point_c, None),
    }
}

impl ThermalSection {
    /// Fits the temperature models to `temperatures` (each report's coefficients and, when
    /// every report has them, their standard uncertainties) and keeps both, the temperatures
    /// sorted by block temperature.
    pub fn fit(
        mut temperatures: Vec<TemperatureResult>,
        options: &ThermalOptions,
    ) -> Result<Self, ThermalError> {
        temperatures.sort_by(|a, b| a.temperature_c.total_cmp(&b.temperature_c));
        let points: Vec<TemperaturePoint> = temperatures
            .iter()
            .map(|t| temperature_point(t, options.bracket_common))
            .collect();
        let model = ThermalModel::fit(&points, options)?;
        Ok(ThermalSection {
            temperatures,
            model,
            joint: None,
        })
    }

    /// A sweep fitted with one temperature per set point: each set point's readings solved
    /// by `solve` and taken as if at their mean block temperature, the spread of their
    /// readings in that temperature's uncertainty ([`trical_solver::thermal::point_temperature`]).
    pub fn fit_per_set_point(
        groups: &[(f64, Vec<Reading>)],
        solve: impl Fn(&[Reading]) -> Result<SolutionReport, String>,
        options: &ThermalOptions,
    ) -> Result<Self, String> {
        let temperatures = groups
            .iter()
            .map(|(set_point_c, rows)| {
                let report =
                    solve(rows).map_err(|e| format!("at the set point {set_point_c} C: {e}"))?;
                let measured: Vec<f64> = rows.iter().filter_map(|r| r.temperature_c).collect();
                let (temperature_c, temperature_std_c) =
                    match trical_solver::thermal::point_temperature(
                        &measured,
                        options.temperature_resolution_c,
                    ) {
                        Some((mean, u)) => (mean, Some(u)),
                        None => (*set_point_c, None),
                    };
                Ok(TemperatureResult {
                    set_point_c: *set_point_c,
                    temperature_c,
                    temperature_std_c,
                    report,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        ThermalSection::fit(temperatures, options)
            .map_err(|e| format!("the temperature models: {e}"))
    }

    /// The joint fit of a sweep (`trical_solver::thermal_referral`): `groups` are the set
    /// points with their readings in the order taken; `solve` solves one set point's readings.
    /// First each set point as if its stops were all at its mean temperature (kept as
    /// [`JointFit::per_set_point`]); then, until the slopes settle, every stop referred from
    /// its own temperature to its set point's by the current models, with its temperature's
    /// uncertainty, and solved again.
    pub fn fit_sweep(
        groups: &[(f64, Vec<Reading>)],
        solve: impl Fn(&[Reading]) -> Result<SolutionReport, String>,
        options: &ThermalOptions,
    ) -> Result<Self, String> {
        use trical_solver::thermal_referral::{refer_readings, stop_temperature_budgets};
        let resolution = options.temperature_resolution_c;
        let solve_all = |readings: &[Vec<Reading>]| -> Result<Vec<TemperatureResult>, String> {
            groups
                .iter()
                .zip(readings)
                .map(|((set_point_c, raw), rows)| {
                    let report = solve(rows)
                        .map_err(|e| format!("at the set point {set_point_c} C: {e}"))?;
                    let (temperature_c, temperature_std_c) =
                        referred_temperature(raw, *set_point_c, resolution);
                    Ok(TemperatureResult {
                        set_point_c: *set_point_c,
                        temperature_c,
                        temperature_std_c,
                        report,
                    })
                })
                .collect()
        };
        let fit = |t: Vec<TemperatureResult>| {
            ThermalSection::fit(t, options).map_err(|e| format!("the temperature models: {e}"))
        };
        // The diagnostic and the first round's model: one temperature per set point.
        let per_set_point = Self::fit_per_set_point(groups, &solve, options)?.model;
        let budgets: Vec<Option<Vec<_>>> = groups
            .iter()
            .map(|(_, rows)| stop_temperature_budgets(rows, resolution, options.sensor_lag_s))
            .collect();
        // One round: every set point's readings referred by `model` with the budgets
        // `budget_of` makes of each stop's, solved and fitted.
        let round = |model: &ThermalModel,
                     budget_of: &dyn Fn(&StopTemperatureBudget) -> StopTemperatureBudget|
         -> Result<ThermalSection, String> {
            let referred: Vec<Vec<Reading>> = groups
                .iter()
                .zip(&budgets)
                .map(|((set_point_c, rows), budget)| {
                    let (to_c, _) = referred_temperature(rows, *set_point_c, resolution);
                    let budget: Option<Vec<StopTemperatureBudget>> =
                        budget.as_ref().map(|b| b.iter().map(budget_of).collect());
                    refer_readings(rows, model, to_c, budget.as_deref())
                })
                .collect();
            fit(solve_all(&referred)?)
        };
        let mut model = per_set_point.clone();
        let mut section = None;
        let mut iterations = 0;
        while iterations < MAX_REFERRAL_ROUNDS {
            iterations += 1;
            let next = round(&model, &|b| *b)?;
            let moved = next
                .model
                .models
                .iter()
                .zip(&model.models)
                .map(|(a, b)| {
                    let slope = |m: &trical_solver::thermal::CoefficientModel| {
                        m.terms.get(1).copied().unwrap_or(0.0)
                    };
                    let u = a
                        .terms_std
                        .as_ref()
                        .and_then(|s| s.get(1).copied())
                        .unwrap_or(f64::INFINITY);
                    (slope(a) - slope(b)).abs() / u
                })
                .fold(0.0, f64::max);
            model = next.model.clone();
            section = Some(next);
            if moved < 0.01 {
                break;
            }
        }
        let mut section = section.ok_or("no referral round")?;
        let slope_budget = slope_budget(&section.model, &|budget_of| {
            round(&model, budget_of).map(|s| s.model)
        })?;
        let stop_range_c = section
            .temperatures
            .iter()
            .map(|t| {
                let rows = groups
                    .iter()
                    .find(|(sp, _)| *sp == t.set_point_c)
                    .map(|(_, r)| r.as_slice())
                    .unwrap_or(&[]);
                let temps = rows.iter().filter_map(|r| r.temperature_c);
                [
                    temps.clone().fold(f64::INFINITY, f64::min),
                    temps.fold(f64::NEG_INFINITY, f64::max),
                ]
            })
            .collect();
        let worst_stop = budgets
            .iter()
            .flatten()
            .flatten()
            .copied()
            .max_by(|a, b| a.combined_c().total_cmp(&b.combined_c()))
            .unwrap_or_default();
        section.joint = Some(JointFit {
            iterations,
            per_set_point,
            stop_range_c,
            worst_stop,
            slope_budget,
        });
        Ok(section)
    }

    /// True when there is at least one temperature and the gravity check passed (and was not
    /// empty) at every one.
    pub fn passed(&self) -> bool {
        !self.temperatures.is_empty() && self.temperatures.iter().all(|t| verdict(&t.report))
    }
}

/// The verdict of a report: its gravity check passed and was not empty.
pub(crate) fn verdict(report: &SolutionReport) -> bool {
    report.gravity_check.pass && !report.gravity_check.attitudes.is_empty()
}

impl Certificate {
    /// The result's coefficients as comparisons need them (see [`crate::compared`]).
    pub fn compared_coefficients(&self) -> Vec<crate::ComparedCoefficient> {
        let certificates: BTreeMap<String, String> = self
            .admin
            .traceability
            .iter()
            .map(|t| (t.role.clone(), t.certificate_id.clone()))
            .collect();
        crate::compared::compared_coefficients(
            &self.report,
            &crate::SourceContext {
                bench_id: &self.bench_id,
                instruments: &self.instruments,
                certificates: &certificates,
            },
        )
    }

    /// The certificate's id: the configured one, else `TRICAL-<run id>`.
    pub fn certificate_id(&self) -> String {
        if self.admin.certificate_id.is_empty() {
            format!("TRICAL-{}", self.run_id)
        } else {
            self.admin.certificate_id.clone()
        }
    }

    /// The date of issue, `YYYY-MM-DD`: the approval's day; `None` for a draft.
    pub fn issue_date(&self) -> Option<String> {
        let approval = self.admin.approval.as_ref()?;
        approval.at_utc.get(..10).map(str::to_string)
    }

    /// True until the certificate is approved.
    pub fn is_draft(&self) -> bool {
        self.admin.approval.is_none()
    }

    /// The instruments whose calibration was past due on the day the run started.
    pub fn overdue_instruments(&self) -> Vec<&InstrumentTrace> {
        let start = self.performance_dates().0;
        self.admin
            .traceability
            .iter()
            .filter(|t| t.overdue_on(&start))
            .collect()
    }

    /// The first and last day of the measurements, `YYYY-MM-DD`: from the readings' time
    /// stamps, else the run's creation time for both.
    pub fn performance_dates(&self) -> (String, String) {
        let mut times: Vec<&str> = self
            .readings
            .iter()
            .filter_map(|r| r.time_utc.as_deref())
            .filter(|t| t.len() >= 10)
            .collect();
        times.sort_unstable();
        let day = |t: &str| t.get(..10).unwrap_or("").to_string();
        match (times.first(), times.last()) {
            (Some(first), Some(last)) => (day(first), day(last)),
            _ => (day(&self.created_utc), day(&self.created_utc)),
        }
    }

    /// The block's temperature over the stops, degrees Celsius: `(min, mean, max)`, when the
    /// readings carry it.
    pub fn block_temperature_c(&self) -> Option<(f64, f64, f64)> {
        let t: Vec<f64> = self
            .readings
            .iter()
            .filter_map(|r| r.temperature_c)
            .filter(|t| t.is_finite())
            .collect();
        if t.is_empty() {
            return None;
        }
        let min = t.iter().copied().fold(f64::INFINITY, f64::min);
        let max = t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some((min, t.iter().sum::<f64>() / t.len() as f64, max))
    }
}
