//! `run.json`: what a run is ([`RunMeta`]) and where it stands ([`RunState`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use trical_solver::TestPlan;

/// The state of a run as recorded in `run.json` (serialised in `snake_case`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    /// Stops are being measured.
    Running,
    /// Waiting for the operator to act (re-mount the block, turn a manual head, confirm).
    AwaitingOperator,
    /// Paused on request.
    Paused,
    /// Waiting out a fault, with a time limit.
    Suspended,
    /// Every stop recorded and the result written.
    Completed,
    /// Stopped on request before completion.
    Aborted,
    /// Stopped by a fault it could not recover from.
    Failed,
}

impl RunMeta {
    /// The stops in the order the run takes them, each with its set point index: the plan
    /// at every set point of the sweep, or the plan itself (set point 0) without one.
    pub fn sequence(&self) -> Vec<trical_solver::sweep::SweepStop> {
        match &self.sweep {
            Some(sweep) => sweep.sequence(&self.plan),
            None => self
                .plan
                .stops
                .iter()
                .map(|&stop| trical_solver::sweep::SweepStop { stop, set_point: 0 })
                .collect(),
        }
    }

    /// How many stops the run takes: the plan's, at every set point.
    pub fn stop_count(&self) -> usize {
        let set_points = self.sweep.as_ref().map_or(1, |s| s.set_points_c.len());
        self.plan.stops.len() * set_points
    }

    /// The set point of stop `index` of [`RunMeta::sequence`], C, in a temperature run.
    pub fn set_point_c(&self, set_point: usize) -> Option<f64> {
        self.sweep
            .as_ref()
            .and_then(|s| s.set_points_c.get(set_point).copied())
    }
}

impl RunState {
    /// `Completed`, `Aborted` or `Failed`: the run will not change any more.
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Completed | Self::Aborted | Self::Failed)
    }

    /// Any non-terminal state: a run in progress, which blocks a new `StartRun`.
    pub fn is_active(self) -> bool {
        !self.is_terminal()
    }

    /// The `snake_case` name used in `run.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::AwaitingOperator => "awaiting_operator",
            Self::Paused => "paused",
            Self::Suspended => "suspended",
            Self::Completed => "completed",
            Self::Aborted => "aborted",
            Self::Failed => "failed",
        }
    }
}

impl std::fmt::Display for RunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The contents of `run.json`. Fields after `state` default when absent, so older files load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMeta {
    /// The run id, also the directory name.
    pub id: String,
    /// Serial number of the block under test.
    pub unit_serial: String,
    /// Who runs the test.
    pub operator: String,
    /// The stops of the test.
    pub plan: TestPlan,
    /// The plan's name as the client gave it.
    pub plan_name: String,
    /// The solver asked for.
    pub solver: String,
    /// The model asked for (`linear`, `second-order`, `auto`); empty in runs made before it
    /// existed, which were linear.
    #[serde(default)]
    pub model: String,
    /// Free-text notes.
    #[serde(default)]
    pub notes: String,
    /// Creation time, RFC 3339 UTC.
    pub created_utc: String,
    /// Where the run stands.
    pub state: RunState,
    /// Version of the daemon that created the run.
    #[serde(default)]
    pub daemon_version: String,
    /// Instrument identities by role (`voltmeter_x` -> `*IDN?` reply, ...).
    #[serde(default)]
    pub instruments: BTreeMap<String, String>,
    /// A snapshot of the daemon's configuration, secrets removed by the caller.
    #[serde(default)]
    pub config: serde_json::Value,
    /// The lab's check standards found out of control on this bench when the run started,
    /// in words (a deviation of its certificate, ISO/IEC 17025 7.7).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub check_standard_deviations: Vec<String>,
    /// The last fault seen, if any.
    #[serde(default)]
    pub last_fault: Option<String>,
    /// For a check run: the run whose coefficients are being checked.
    #[serde(default)]
    pub coefficients_from_run: Option<String>,
    /// For a check run: the bench that ran the checked calibration (this one, or another of
    /// the lab's when they share a database).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coefficients_from_bench: Option<String>,
    /// For a check run: the checked coefficients as they were when the run started
    /// (U0x..U0z in V, Kxx..Kzz in V/g), so the check needs nothing but its own files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checked_coefficients: Option<Vec<f64>>,
    /// The daemon stopped (crash, restart) while the run was active.
    #[serde(default)]
    pub interrupted: bool,
    /// A temperature run's set points and order; `None` without temperature control. The
    /// stops are then `sweep.sequence(&plan)`.
    #[serde(default)]
    pub sweep: Option<trical_solver::sweep::TemperatureSweep>,
    /// The plan's estimated duration at the start (stops and soaks), seconds.
    #[serde(default)]
    pub estimated_duration_s: f64,
    /// For the certificate: the customer, the item beyond its serial, the date of receipt.
    #[serde(default, skip_serializing_if = "CertificateFacts::is_empty")]
    pub certificate: CertificateFacts,
    /// Every approval of the run's certificates, oldest first: a certificate is approved when
    /// an approval names its id.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub approvals: Vec<ApprovalRecord>,
    /// How many times an approved result was solved again: each time starts a new
    /// certificate (`<id>-R<n>`) that replaces the one before.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub certificate_revision: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// What StartRun says about the customer and the item, for the certificate (ISO/IEC 17025
/// clause 7.8.2.1 e, g, h). Every field may be empty.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct CertificateFacts {
    /// The customer; empty: an in-house calibration.
    pub customer: String,
    /// The customer's address.
    pub customer_address: String,
    /// The customer's order reference.
    pub order_reference: String,
    /// The item's manufacturer.
    pub manufacturer: String,
    /// The item's model designation.
    pub item_model: String,
    /// The item's condition on receipt.
    pub condition: String,
    /// The date of receipt, `YYYY-MM-DD`.
    pub receipt_date: String,
}

impl CertificateFacts {
    /// True when nothing was said.
    pub fn is_empty(&self) -> bool {
        *self == CertificateFacts::default()
    }
}

/// One approval of a certificate.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ApprovalRecord {
    /// The certificate approved.
    pub certificate_id: String,
    /// Who approved it.
    pub by: String,
    /// When, RFC 3339 UTC.
    pub at_utc: String,
}
