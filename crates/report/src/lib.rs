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
//! - [`compared_from_dcc`]: a trical DCC's coefficients read back for a comparison
//!   ([`ComparedCoefficient`]: value, U, k and the budget's shareable sources);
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
mod certificate;
mod chart;
mod compared;
mod dcc;
mod dcc_read;
mod error;
mod format;
mod html;
mod markup;
mod passport;
mod plot;
mod result_json;
mod thermal;
mod write;

pub use admin::{
    parse_date, Administration, Approval, Customer, InstrumentCalibration, InstrumentTrace, Item,
    Laboratory, DECISION_RULE, DEFAULT_CERTIFICATE_PREFIX, ITEM_ONLY_STATEMENT,
    MAX_CERTIFICATE_TEXT_CHARS, TRACEABILITY_STATEMENT,
};
pub use certificate::{
    Certificate, JointFit, TemperatureResult, ThermalSection, MAX_REFERRAL_ROUNDS,
};
pub use chart::{control_charts_svg, ChartInput};
pub use compared::{
    compare_coefficients, compared_coefficients, CoefficientComparison, ComparedCoefficient,
    SourceContext,
};
pub use dcc::{dcc_xml, DccError, DCC_FILE, DCC_SCHEMA_VERSION};
pub use dcc_read::{compared_from_dcc, DccComparison};
pub use error::ReportError;
pub use html::certificate_html;
pub use markup::escape_html;
pub use passport::{passport_text, PASSPORT_WIDTH};
pub use result_json::solution_report_from_result_json;
pub use write::{write_certificate, CERTIFICATE_FILE, PASSPORT_FILE};
