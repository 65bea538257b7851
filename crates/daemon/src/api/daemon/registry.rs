//! The [`Daemon`]: the runs it knows (loaded from the journal at start-up, adopted, live), the
//! bench it drives, its index, the lab database, its metrics, and its shutdown.

use crate::bench::hardware::Hardware;
use crate::bench::operator::PromptHook;
use crate::common::error::invalid;
use crate::common::ApiError;
use crate::history::index::{RunIndex, SharedIndex};
use crate::run::handle::{Command, RunHandle};
use crate::run::settings::EngineSettings;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, Weak};
use trical_journal::{Journal, RunState};
use trical_proto::v1 as pb;

/// The daemon's state.
pub struct Daemon {
    pub(super) journal: Journal,
    pub(super) hardware: Arc<Hardware>,
    pub(super) settings: EngineSettings,
    pub(super) defaults: PlanDefaults,
    pub(super) config_snapshot: serde_json::Value,
    pub(super) hook: Option<Arc<dyn PromptHook>>,
    /// Every run's row: listing, paging, history and the latest calibration come from here.
    pub(super) index: SharedIndex,
    /// The runs held in memory: the ones an engine works on (it holds them) and the ones a
    /// client is watching or asking about. A run nobody holds is dropped and read again from
    /// its journal when next asked for, so memory and open files do not grow with the journal.
    pub(super) live: Mutex<HashMap<String, Weak<RunHandle>>>,
    pub(super) notifier: std::sync::OnceLock<crate::ops::notify::Notifier>,
    /// The lab's shared database, when `[store] url` gives one.
    pub(super) fleet: std::sync::OnceLock<Arc<crate::history::fleet::Fleet>>,
    /// What `/metrics` shows; every run's events feed it.
    pub(super) metrics: Arc<crate::ops::metrics::Metrics>,
    /// Wall seconds per second of the bench's own time (a simulated bench's `time_scale`);
    /// unset: 1.
    pub(super) time_scale: std::sync::OnceLock<f64>,
    /// Where this bench's console is reached, once the server knows it.
    pub(super) console_url: std::sync::OnceLock<String>,
}

/// Live-map entries above which dead ones are swept out on the next insert.
pub(super) const LIVE_SWEEP_AT: usize = 64;

impl Daemon {
    /// The daemon over `journal`, tagged `bench_id` in the index: the index
    /// (`<data_dir>/index.sqlite3`) is opened and reconciled with the journal (see
    /// [`crate::history::index`]), and a run left active by a crash is marked PAUSED (interrupted), to
    /// be resumed with `resume`. No run is kept in memory. `hook` is told of every prompt (the
    /// simulated operator).
    pub fn open(
        journal: Journal,
        bench_id: &str,
        hardware: Arc<Hardware>,
        settings: EngineSettings,
        defaults: PlanDefaults,
        config_snapshot: serde_json::Value,
        hook: Option<Arc<dyn PromptHook>>,
    ) -> Result<Self, ApiError> {
        let (index, state) = RunIndex::open(&journal, bench_id).map_err(ApiError::Internal)?;
        let reconciled = index
            .reconcile(&journal, state, false)
            .map_err(ApiError::Internal)?;
        let daemon = Daemon {
            journal,
            hardware,
            settings,
            defaults,
            config_snapshot,
            hook,
            index: Arc::new(index),
            live: Mutex::new(HashMap::new()),
            notifier: std::sync::OnceLock::new(),
            fleet: std::sync::OnceLock::new(),
            metrics: Arc::new(crate::ops::metrics::Metrics::new(bench_id)),
            time_scale: std::sync::OnceLock::new(),
            console_url: std::sync::OnceLock::new(),
        };
        // Loading a run left active marks it paused (interrupted) and re-indexes it.
        for id in reconciled.unfinished {
            if let Err(e) = daemon.run(&id) {
                tracing::error!(run = %id, error = %e, "cannot load the unfinished run; left alone");
            }
        }
        Ok(daemon)
    }

    /// Rebuilds the index of the journal under `data_dir` from every run's files
    /// (`tricald reindex`); returns what it did.
    pub fn reindex(
        journal: &Journal,
        bench_id: &str,
    ) -> Result<crate::history::index::Reconciled, String> {
        let (index, state) = RunIndex::open(journal, bench_id)?;
        let report = index.reconcile(journal, state, true)?;
        index.store().close_cleanly().map_err(|e| e.to_string())?;
        Ok(report)
    }

    /// The run index.
    pub fn index(&self) -> &SharedIndex {
        &self.index
    }

    /// Shares this bench's runs with the lab's database at `url` from now on (what is queued
    /// in the outbox goes first), and reads the lab's history from it.
    pub fn share_with(
        &self,
        url: &str,
        password: Option<String>,
        ca_cert: Option<std::path::PathBuf>,
        timeout: std::time::Duration,
    ) {
        let fleet = crate::history::fleet::Fleet::start(
            url,
            password,
            ca_cert,
            timeout,
            Arc::clone(&self.index),
        );
        let _ = self.fleet.set(fleet);
    }

    /// The lab's shared database, when configured.
    pub fn fleet(&self) -> Option<&Arc<crate::history::fleet::Fleet>> {
        self.fleet.get()
    }

    /// The runs held in memory now.
    pub(super) fn live_runs(&self) -> Vec<Arc<RunHandle>> {
        crate::common::lock(&self.live)
            .values()
            .filter_map(Weak::upgrade)
            .collect()
    }

    /// How many runs are held in memory now (the active one and those being watched).
    pub fn live_run_count(&self) -> usize {
        self.live_runs().len()
    }

    /// A handle on a run read from its opened journal (a run left active by a crash is marked
    /// paused, interrupted).
    pub(super) fn load_run(
        &self,
        journal: trical_journal::RunJournal,
    ) -> Result<Arc<RunHandle>, String> {
        let id = journal.id().to_string();
        let id = id.as_str();
        let meta = journal.meta().map_err(|e| e.to_string())?;
        let readings = journal.readings().map_err(|e| e.to_string())?;
        let events = journal.events().map_err(|e| e.to_string())?;
        let events: Vec<pb::RunEvent> = events
            .items
            .into_iter()
            .filter_map(|v| match decode_event(v) {
                Ok(event) => Some(event),
                Err(e) => {
                    tracing::warn!(run = %id, error = %e, "cannot read back a journalled event; skipped");
                    None
                }
            })
            .collect();
        let interrupted = matches!(
            meta.state,
            RunState::Running | RunState::AwaitingOperator | RunState::Suspended
        );
        let run = Arc::new(
            RunHandle::new(journal, meta, events, readings.items.len())
                .map_err(|e| e.to_string())?,
        );
        self.adopt(&run);
        if interrupted {
            tracing::warn!(run = %id, stops = readings.items.len(), "found an interrupted run: marked paused");
            run.update(|v| v.meta.interrupted = true);
            run.set_state(
                RunState::Paused,
                Some("interrupted: the daemon stopped while the run was active; resume it to continue".to_string()),
            );
            run.flush_events();
        }
        Ok(run)
    }

    /// The bench's description.
    pub fn bench_info(&self) -> pb::BenchInfo {
        let disk = crate::ops::disk::space(self.data_dir()).ok();
        pb::BenchInfo {
            daemon_version: env!("CARGO_PKG_VERSION").to_string(),
            stand_kind: self.settings.stand.name().to_string(),
            instruments: self
                .hardware
                .entries()
                .into_iter()
                .map(|e| pb::InstrumentInfo {
                    identity: e.identity_text(),
                    role: e.role,
                    kind: e.kind,
                    port: e.port,
                    connected: e.status.connected,
                    last_error: e.status.last_error.unwrap_or_default(),
                })
                .collect(),
            g_mps2: self.settings.g_mps2,
            active_run_id: self.active_run().map(|r| r.id.clone()).unwrap_or_default(),
            data_dir: self.data_dir().display().to_string(),
            data_disk_free_bytes: disk.map_or(0, |d| d.free_bytes),
            data_disk_total_bytes: disk.map_or(0, |d| d.total_bytes),
            // Filled in by the service, which knows the caller's token.
            caller_role: String::new(),
            tokens_required: false,
            time_scale: self.time_scale.get().copied().unwrap_or(1.0),
        }
    }

    /// Says that the bench runs on a simulated clock, `time_scale` wall seconds per bench
    /// second (once; later calls are ignored).
    pub fn set_time_scale(&self, time_scale: f64) {
        if time_scale.is_finite() && time_scale > 0.0 {
            let _ = self.time_scale.set(time_scale);
        }
    }

    /// The data directory (the journal's `runs/` is under it).
    pub fn data_dir(&self) -> &std::path::Path {
        let runs = self.journal.runs_dir();
        runs.parent().unwrap_or(runs)
    }

    /// The daemon's metrics (served by `[metrics]`).
    pub fn metrics(&self) -> &Arc<crate::ops::metrics::Metrics> {
        &self.metrics
    }

    /// The metrics in the Prometheus text format, with the active run and the bench as they
    /// are now.
    pub fn render_metrics(&self) -> String {
        self.metrics.render(
            self.active_run_pb(),
            &self.hardware,
            crate::ops::disk::space(self.data_dir()).ok(),
        )
    }

    /// The hardware, for live bench samples.
    pub fn hardware(&self) -> &Arc<Hardware> {
        &self.hardware
    }

    /// The run an engine is working on (not one whose engine is just ending).
    pub(super) fn active_run(&self) -> Option<Arc<RunHandle>> {
        self.live_runs()
            .into_iter()
            .find(|r| r.has_engine() && !r.state().is_terminal() && r.state() != RunState::Paused)
    }

    /// The run an engine is working on, as the API shows it (none when idle).
    pub fn active_run_pb(&self) -> Option<pb::Run> {
        self.active_run().map(|run| self.run_pb(&run))
    }

    /// A run's API message from its live view, with this daemon's bench.
    pub(super) fn run_pb(&self, run: &RunHandle) -> pb::Run {
        let mut message = crate::run::convert::run_to_pb(&run.view());
        message.bench_id = self.index.bench_id().to_string();
        message
    }

    /// Hooks a handle to the index and the notifier.
    pub(super) fn adopt(&self, run: &RunHandle) {
        run.index_with(self.index.clone());
        run.metrics_with(Arc::clone(&self.metrics));
        if let Some(notifier) = self.notifier.get() {
            run.notify_with(notifier.clone(), run.view().meta.unit_serial);
        }
    }

    /// A run in memory, when it is.
    pub(super) fn live_run(&self, id: &str) -> Option<Arc<RunHandle>> {
        crate::common::lock(&self.live)
            .get(id)
            .and_then(Weak::upgrade)
    }

    /// A run by id: the one in memory, or read from its journal (and held while the caller
    /// holds it).
    pub fn run(&self, id: &str) -> Result<Arc<RunHandle>, ApiError> {
        if id.is_empty() {
            return Err(invalid("run_id", "is empty"));
        }
        crate::common::limits::check_text(
            "run_id",
            id,
            crate::common::limits::MAX_NAME_CHARS,
            false,
        )?;
        // Loading under the lock: two callers never make two handles (two event logs) of one
        // run.
        let mut live = crate::common::lock(&self.live);
        if let Some(run) = live.get(id).and_then(Weak::upgrade) {
            return Ok(run);
        }
        let journal = match self.journal.open_run(id) {
            Err(
                trical_journal::JournalError::NotFound { .. }
                | trical_journal::JournalError::BadId { .. },
            ) => return Err(ApiError::NotFound(format!("no run {id:?}"))),
            Err(e) => return Err(ApiError::Internal(e.to_string())),
            Ok(journal) => journal,
        };
        let run = self.load_run(journal).map_err(ApiError::Internal)?;
        if live.len() >= LIVE_SWEEP_AT {
            live.retain(|_, weak| weak.strong_count() > 0);
        }
        live.insert(id.to_string(), Arc::downgrade(&run));
        Ok(run)
    }

    /// Sends every run's events that need a person to the `[notify]` hook from now on.
    pub fn set_notifier(&self, notifier: crate::ops::notify::Notifier) {
        for run in self.live_runs() {
            run.notify_with(notifier.clone(), run.view().meta.unit_serial);
        }
        let _ = self.notifier.set(notifier);
    }

    /// Stops every engine at a consistent point (runs left PAUSED, interrupted), waits, and
    /// marks the index as matching the journal.
    pub fn shutdown(&self) {
        let runs = self.live_runs();
        for run in &runs {
            run.send(Command::Shutdown);
        }
        for run in &runs {
            run.join();
        }
        if let Err(e) = self.index.store().close_cleanly() {
            tracing::error!(error = %e, "cannot mark the run index clean");
        }
        if let Some(fleet) = self.fleet.get() {
            fleet.stop();
        }
    }
}

/// Defaults of new runs' plans.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanDefaults {
    /// Passes per mounting.
    pub passes: u32,
    /// The gravity check's platform angles, degrees.
    pub check_angles_deg: Vec<f64>,
    /// The model of a run whose StartRun names none (`[plan] model`).
    pub model: trical_solver::ModelKind,
}

/// A journalled event (a line of `events.jsonl`) back as the API's message. A stop's
/// `temperature_c` (no sensor) and `phi_read_deg` (no encoder) are NaN, which serde_json writes
/// as `null` and will not read back as a number: they come back as NaN.
pub(super) fn decode_event(
    mut value: serde_json::Value,
) -> Result<pb::RunEvent, serde_json::Error> {
    const NAN_FIELDS: [&str; 2] = ["phi_read_deg", "temperature_c"];
    let mut nan = [false; 2];
    if let Some(recorded) = value
        .pointer_mut("/kind/StopRecorded")
        .and_then(serde_json::Value::as_object_mut)
    {
        for (field, is_nan) in NAN_FIELDS.iter().zip(&mut nan) {
            if recorded.get(*field).is_some_and(serde_json::Value::is_null) {
                recorded.insert(field.to_string(), serde_json::json!(0.0));
                *is_nan = true;
            }
        }
    }
    let mut event: pb::RunEvent = serde_json::from_value(value)?;
    if let Some(pb::run_event::Kind::StopRecorded(r)) = &mut event.kind {
        if nan[0] {
            r.phi_read_deg = f64::NAN;
        }
        if nan[1] {
            r.temperature_c = f64::NAN;
        }
    }
    Ok(event)
}
