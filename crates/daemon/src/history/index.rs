//! The daemon's side of the run index (`trical-store`): what a run's row holds (made from its
//! journal files or its live view), keeping the rows current as runs change, and reconciling
//! the index with the journal at start-up (every run's files are the truth; the index only
//! lists them).
//!
//! Invariants:
//! - A row is written right after the journal write it reflects (`run.json` rewritten, a
//!   result stored), in the same call; a failed index write is logged and never fails a run.
//! - At start the index is reconciled: runs on disk and not in the index are indexed, rows
//!   without a directory are removed, every run not in a terminal state is re-read, and after
//!   an unclean stop (crash, kill, power cut) every run whose files' stamp changed is re-read.
//! - Only runs that are being worked on, watched or asked about are held in memory (as
//!   [`RunHandle`]s); everything else comes from here.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use trical_journal::{Journal, RunJournal, RunMeta};
use trical_proto::v1 as pb;
use trical_store::{Index, OpenState, ResultRecord, RunRecord};

use crate::run::view::RunView;

/// The index of one daemon's runs, tagged with its bench.
#[derive(Debug)]
pub struct RunIndex {
    index: Index,
    /// The index file (named in errors).
    path: PathBuf,
    bench_id: String,
    /// Raised on every change (wakes the replay to the lab's shared database).
    changes: Arc<crate::history::signal::Signal>,
}

/// What [`RunIndex::reconcile`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reconciled {
    /// Runs on disk.
    pub runs: usize,
    /// Rows (re)made from a run's files.
    pub reindexed: usize,
    /// Rows removed (no directory any more).
    pub removed: usize,
    /// Runs whose files could not be read (left out of the index, logged).
    pub unreadable: usize,
    /// The runs found in a non-terminal state (to be marked interrupted).
    pub unfinished: Vec<String>,
}

impl RunIndex {
    /// Opens the index of the journal's data directory (`<data_dir>/index.sqlite3`).
    pub fn open(journal: &Journal, bench_id: &str) -> Result<(RunIndex, OpenState), String> {
        let data_dir = journal.runs_dir().parent().unwrap_or(Path::new("."));
        let path = data_dir.join(trical_store::INDEX_FILE);
        let (index, state) = Index::open(&path).map_err(|e| e.to_string())?;
        Ok((
            RunIndex {
                index,
                path,
                bench_id: bench_id.to_string(),
                changes: Arc::default(),
            },
            state,
        ))
    }

    /// The store underneath.
    pub fn store(&self) -> &Index {
        &self.index
    }

    /// This daemon's bench id.
    pub fn bench_id(&self) -> &str {
        &self.bench_id
    }

    /// The signal raised on every change.
    pub fn changes(&self) -> Arc<crate::history::signal::Signal> {
        Arc::clone(&self.changes)
    }

    /// Writes a run's row from its view (after its `run.json` was rewritten).
    /// A failed write is returned, naming the index file (a full or read-only data disk
    /// suspends the run until it takes the row).
    pub fn run_changed(&self, view: &RunView, dir: &Path) -> Result<(), String> {
        let record = self.record_of(view, &stamp_of(dir));
        let written = trical_journal::faults::check(&self.path, trical_journal::faults::Op::Write)
            .map_err(|e| e.to_string())
            .and_then(|()| self.index.upsert_run(&record).map_err(|e| e.to_string()));
        if let Err(e) = written {
            tracing::error!(run = %view.meta.id, error = %e, "cannot update the run index");
            return Err(self.fault_reason(&e));
        }
        self.changes.raise();
        Ok(())
    }

    /// `e` (a failed write of the index) in the words of a data disk's fault.
    fn fault_reason(&self, e: &str) -> String {
        let lower = e.to_ascii_lowercase();
        let what = if lower.contains("full") || lower.contains("no space") {
            "data disk full"
        } else if lower.contains("read-only") || lower.contains("readonly") {
            "data disk read-only"
        } else {
            "cannot write the data disk"
        };
        let path = self.path.display().to_string();
        if e.contains(&path) {
            format!("{what}: {e}")
        } else {
            format!("{what}: {path}: {e}")
        }
    }

    /// Writes a run's result row (after its `result.json` was written).
    pub fn result_stored(&self, meta: &RunMeta, result: &serde_json::Value) -> Result<(), String> {
        let run_id = &meta.id;
        if let Some(record) = result_record_of(&self.bench_id, meta, result) {
            let written =
                trical_journal::faults::check(&self.path, trical_journal::faults::Op::Write)
                    .map_err(|e| e.to_string())
                    .and_then(|()| self.index.upsert_result(&record).map_err(|e| e.to_string()));
            if let Err(e) = written {
                tracing::error!(run = %run_id, error = %e, "cannot index the run's result");
                return Err(self.fault_reason(&e));
            }
        }
        self.changes.raise();
        Ok(())
    }

    /// The row of a run at rest.
    fn record_of(&self, view: &RunView, stamp: &str) -> RunRecord {
        let meta = &view.meta;
        let mut summary = crate::run::convert::run_to_pb(view);
        // A row is what the run is at rest: no live stop, prompt or ETA.
        summary.current = None;
        summary.prompt = None;
        summary.eta_s = 0.0;
        summary.bench_id = self.bench_id.clone();
        RunRecord {
            id: meta.id.clone(),
            bench_id: self.bench_id.clone(),
            unit_serial: meta.unit_serial.clone(),
            state: meta.state.as_str().to_string(),
            plan_name: meta.plan_name.clone(),
            solver: meta.solver.clone(),
            is_check: meta.coefficients_from_run.is_some(),
            created_utc: meta.created_utc.clone(),
            stops_done: summary.stops_done,
            stops_total: summary.stops_total,
            instruments: meta
                .instruments
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            summary: serde_json::to_value(&summary).unwrap_or(serde_json::Value::Null),
            stamp: stamp.to_string(),
        }
    }

    /// A run's row and result from its files.
    fn read_run(
        &self,
        run: &RunJournal,
    ) -> Result<(RunRecord, Option<ResultRecord>), trical_journal::JournalError> {
        let meta: RunMeta = run.meta()?;
        let stops_done = run.readings()?.items.len();
        let result = run.result()?;
        let view = RunView {
            meta,
            stops_done,
            current: None,
            prompt: None,
            session: None,
            pace: Default::default(),
        };
        let record = self.record_of(&view, &stamp_of(run.dir()));
        let result = result.and_then(|json| result_record_of(&self.bench_id, &view.meta, &json));
        Ok((record, result))
    }

    /// Brings the index in line with the journal (see the module's invariants); with
    /// `rebuild`, every row is made again from the files.
    pub fn reconcile(
        &self,
        journal: &Journal,
        state: OpenState,
        rebuild: bool,
    ) -> Result<Reconciled, String> {
        let started = Instant::now();
        let on_disk = journal.run_ids().map_err(|e| e.to_string())?;
        let mut indexed = self.index.stamps().map_err(|e| e.to_string())?;
        // Rows of another bench id (the config's [bench] id changed): rebuilt as this bench's.
        let renamed = indexed.iter().any(|row| row.bench_id != self.bench_id);
        if rebuild || renamed {
            self.index.clear().map_err(|e| e.to_string())?;
            indexed.clear();
        }
        let known: std::collections::HashMap<&str, &trical_store::StampedRun> =
            indexed.iter().map(|s| (s.id.as_str(), s)).collect();
        let check_stamps = state != OpenState::Clean;
        let mut report = Reconciled {
            runs: on_disk.len(),
            ..Reconciled::default()
        };
        let disk: std::collections::HashSet<&str> = on_disk.iter().map(String::as_str).collect();
        for row in &indexed {
            if !disk.contains(row.id.as_str()) {
                self.index
                    .remove_run(&row.bench_id, &row.id)
                    .map_err(|e| e.to_string())?;
                report.removed += 1;
            }
        }
        let mut batch = Vec::new();
        for id in &on_disk {
            let stale = match known.get(id.as_str()) {
                None => true,
                Some(row) => {
                    !is_terminal(&row.state)
                        || (check_stamps && row.stamp != stamp_of(&journal.runs_dir().join(id)))
                }
            };
            if !stale {
                continue;
            }
            let read = journal.open_run(id).and_then(|run| self.read_run(&run));
            match read {
                Ok((record, result)) => {
                    if !is_terminal(&record.state) {
                        report.unfinished.push(id.clone());
                    }
                    batch.push((record, result));
                }
                Err(e) => {
                    tracing::error!(run = %id, error = %e, "cannot read the run; left out of the index");
                    report.unreadable += 1;
                }
            }
            if batch.len() >= 500 {
                report.reindexed += batch.len();
                self.index.upsert_many(&batch).map_err(|e| e.to_string())?;
                batch.clear();
            }
        }
        report.reindexed += batch.len();
        self.index.upsert_many(&batch).map_err(|e| e.to_string())?;
        tracing::info!(
            runs = report.runs,
            reindexed = report.reindexed,
            removed = report.removed,
            unreadable = report.unreadable,
            index = ?state,
            ms = started.elapsed().as_millis() as u64,
            "run index reconciled with the journal"
        );
        Ok(report)
    }
}

fn is_terminal(state: &str) -> bool {
    matches!(state, "completed" | "aborted" | "failed")
}

/// The stamp of a run's files: size and modification time of `run.json` and `result.json`
/// (both are replaced atomically whenever they change, so a new write changes the stamp).
pub fn stamp_of(dir: &Path) -> String {
    let one = |name: &str| match std::fs::metadata(dir.join(name)) {
        Ok(m) => {
            let modified = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            format!("{}@{modified}", m.len())
        }
        Err(_) => "-".to_string(),
    };
    format!(
        "run.json {}; result.json {}",
        one("run.json"),
        one("result.json")
    )
}

/// The index's part of a stored `result.json` of the run `meta` of bench `bench_id`.
pub fn result_record_of(
    bench_id: &str,
    meta: &RunMeta,
    json: &serde_json::Value,
) -> Option<ResultRecord> {
    let run_id = &meta.id;
    let result = crate::run::results::result_to_pb(json);
    let flat = |c: &Option<pb::Coefficients>| -> Vec<f64> {
        c.as_ref()
            .map(|c| c.u0_v.iter().chain(&c.k_v_per_g).copied().collect())
            .filter(|v: &Vec<f64>| v.len() == 12)
            .unwrap_or_default()
    };
    let coefficients = flat(&result.coefficients);
    if coefficients.is_empty() {
        return None;
    }
    Some(ResultRecord {
        bench_id: bench_id.to_string(),
        run_id: run_id.to_string(),
        solver: result.solver.clone(),
        model: json["model"].as_str().unwrap_or("linear").to_string(),
        coefficients,
        std: flat(&result.std),
        gravity_pass: result.gravity_check.map(|g| g.pass),
        comparison_json: serde_json::to_string(&crate::history::compare::stored_coefficients(
            bench_id, meta, json,
        ))
        .unwrap_or_default(),
    })
}

/// A run's API message from its index row (a run at rest).
pub fn run_from_record(record: &RunRecord) -> pb::Run {
    let mut run: pb::Run = serde_json::from_value(record.summary.clone()).unwrap_or_default();
    // The columns are the truth where the summary could be older or unreadable.
    run.id = record.id.clone();
    run.unit_serial = record.unit_serial.clone();
    run.stops_done = record.stops_done;
    run.stops_total = record.stops_total;
    run.created_utc = record.created_utc.clone();
    run.plan = record.plan_name.clone();
    run.solver = record.solver.clone();
    run.bench_id = record.bench_id.clone();
    if let Ok(state) = serde_json::from_value::<trical_journal::RunState>(
        serde_json::Value::String(record.state.clone()),
    ) {
        run.state = crate::run::convert::state_to_pb(state) as i32;
    }
    crate::common::limits::trim_run(&mut run);
    run
}

/// Shared handle.
pub type SharedIndex = Arc<RunIndex>;

impl crate::run::handle::IndexUpdates for RunIndex {
    fn run_changed(&self, view: &RunView, dir: &Path) -> Result<(), String> {
        RunIndex::run_changed(self, view, dir)
    }

    fn result_stored(&self, meta: &RunMeta, result: &serde_json::Value) -> Result<(), String> {
        RunIndex::result_stored(self, meta, result)
    }
}
