//! # trical-report
//!
//! The two documents of a calibration: the **certificate**, one self-contained HTML5 page
//! (inline CSS, inline SVG plots drawn with `plotters`' SVG backend, no script, no external
//! asset, print-friendly), and the **passport**, plain text for a terminal (at most
//! [`PASSPORT_WIDTH`] columns).
//!
//! Both render a [`Certificate`]: the run's identity (unit, operator, plan, site, instruments)
//! and its [`SolutionReport`] (the JSON of `result.json`), optionally with the readings (to
//! label stops by mounting, pass and position) and a second solution of the same block to
//! compare. The verdict is the gravity check of method.md section 5: PASS when `|g_p - g|` is
//! within the admissible band at every attitude of the test.
//!
//! A temperature calibration adds a [`ThermalSection`]: the solution at each chamber set point
//! and every coefficient's polynomial model in `T - T_ref`. Its certificate passes only when the
//! gravity check passed at every temperature (see [`Certificate::passed`]); the models'
//! warnings are listed but do not change the verdict, and the models are stated valid over the
//! calibrated range only.
//!
//! - [`passport_text`]: the passport;
//! - [`certificate_html`]: the certificate;
//! - [`dcc_xml`]: the Digital Calibration Certificate (DCC 3.3.0 XML of the PTB, quantities
//!   in D-SI), for other labs' software;
//! - [`write_certificate`]: all three, written atomically as `report.html`, `passport.txt`
//!   and `dcc.xml`.
//!
//! What ISO/IEC 17025 clause 7.8 asks of a certificate beyond the measurement (the
//! laboratory, the customer, the item, the dates, the approval, traceability) is the
//! certificate's [`Administration`]; a certificate without an approval is a DRAFT.
//!
//! Nothing here is async or touches gRPC: the caller (the daemon, the CLI) fills the
//! [`Certificate`] from its own records.

#![warn(missing_docs)]

mod admin;
mod admin_html;
mod dcc;
mod format;
mod html;
mod passport;
mod plot;
mod result_json;
mod thermal;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use trical_solver::report::SolutionReport;
use trical_solver::thermal::{
    SecondOrderPoint, TemperaturePoint, ThermalError, ThermalModel, ThermalOptions,
};
use trical_solver::Reading;

pub use admin::{
    Administration, Approval, Customer, InstrumentTrace, Item, Laboratory, DECISION_RULE,
    ITEM_ONLY_STATEMENT, TRACEABILITY_STATEMENT,
};
pub use dcc::{dcc_xml, DccError, DCC_FILE, DCC_SCHEMA_VERSION};
pub use html::{certificate_html, escape_html};
pub use passport::{passport_text, PASSPORT_WIDTH};
pub use result_json::solution_report_from_result_json;

/// File name of the certificate written by [`write_certificate`].
pub const CERTIFICATE_FILE: &str = "report.html";
/// File name of the passport written by [`write_certificate`].
pub const PASSPORT_FILE: &str = "passport.txt";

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

/// Each parameter's uncertainty (the 12 coefficients, then any second-order terms) split into
/// the part of its own set point (type A, the angle readings, and the brackets when every set
/// point remounts the block) and the part common to every set point of the run (the
/// levelling, the voltmeters, the brackets of a mounting-major run), from the solution's GUM
/// budget; `None` without a budget.
fn split_uncertainty(
    report: &SolutionReport,
    bracket_common: bool,
) -> Option<(Vec<f64>, Vec<f64>)> {
    use trical_solver::uncertainty::UncertaintySource as S;
    let u = report.uncertainty.as_ref()?;
    let mut own = Vec::with_capacity(u.budget.len());
    let mut common = Vec::with_capacity(u.budget.len());
    for b in &u.budget {
        let (mut o, mut c) = (0.0, 0.0);
        for part in &b.contributions {
            let v = part.standard_uncertainty.powi(2);
            let is_common = match part.source {
                S::Repeatability | S::AngleReading => false,
                S::Bracket => bracket_common,
                S::ShaftTilt | S::AngleZero | S::VoltmeterX | S::VoltmeterY | S::VoltmeterZ => true,
            };
            if is_common {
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
        })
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

/// Why a certificate could not be rendered or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A plot could not be drawn.
    #[error("cannot draw the {plot} plot: {message}")]
    Plot {
        /// Which plot.
        plot: &'static str,
        /// The drawing library's message.
        message: String,
    },
    /// The DCC could not be written.
    #[error(transparent)]
    Dcc(#[from] DccError),
    /// A file or directory could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

/// Writes the certificate (`report.html`), the passport (`passport.txt`) and the DCC
/// (`dcc.xml`, see [`dcc_xml`]) into `dir`, creating it. Each file is replaced atomically (a temporary file in `dir`, fsynced, renamed
/// over the target, then the directory fsynced), so a reader sees the old file or the new one,
/// never a part. Returns the paths of the certificate and the passport (the DCC is
/// `dir/`[`DCC_FILE`]).
pub fn write_certificate(
    dir: &Path,
    cert: &Certificate,
) -> Result<(PathBuf, PathBuf), ReportError> {
    let html = certificate_html(cert)?;
    let text = passport_text(cert);
    let dcc = dcc_xml(cert)?;
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let html_path = dir.join(CERTIFICATE_FILE);
    let text_path = dir.join(PASSPORT_FILE);
    atomic_write(&html_path, html.as_bytes())?;
    atomic_write(&text_path, text.as_bytes())?;
    atomic_write(&dir.join(DCC_FILE), dcc.as_bytes())?;
    sync_dir(dir)?;
    Ok((html_path, text_path))
}

fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp_name);
    let result = (|| {
        let mut file = File::create(&tmp).map_err(io(&tmp))?;
        file.write_all(bytes).map_err(io(&tmp))?;
        file.sync_all().map_err(io(&tmp))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(io(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn sync_dir(dir: &Path) -> Result<(), ReportError> {
    #[cfg(unix)]
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|source| ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}
