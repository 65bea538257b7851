//! One run as the daemon holds it: its journal, its event log, what clients see of it (state,
//! progress, the open prompt), and the command channel of the engine thread working on it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Mutex;
use std::thread::JoinHandle;

use trical_journal::{JournalError, RunJournal, RunMeta, RunState};
use trical_proto::v1 as pb;

use crate::run::events::EventLog;
use crate::run::view::RunView;

/// States a restart treats alike (an engine was working: the run is resumed as interrupted)
/// share a class; run.json is rewritten only when the class changes.
fn durable_class(state: RunState) -> u8 {
    match state {
        RunState::Running | RunState::AwaitingOperator | RunState::Suspended => 0,
        RunState::Paused => 1,
        RunState::Completed => 2,
        RunState::Aborted => 3,
        RunState::Failed => 4,
    }
}

/// What a client may ask of a running engine.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Answer to the open prompt.
    Respond {
        /// Which prompt.
        prompt_id: String,
        /// Accept (done as asked) or cancel (abort the run).
        accept: bool,
        /// The operator's note.
        note: String,
    },
    /// Pause at the end of the stop, or at once.
    Pause {
        /// At once, abandoning the stop in progress.
        immediate: bool,
    },
    /// Abort the run.
    Abort {
        /// Why.
        reason: String,
    },
    /// The daemon is stopping: leave the run paused (interrupted).
    Shutdown,
    /// Retry the journal now (a run suspended for its data disk; `Resume` asks for it).
    Retry,
}

/// What keeps the run index current (the history's `RunIndex`): told of each change of a run's
/// files. The run knows nothing of the index beyond this.
pub trait IndexUpdates: Send + Sync {
    /// The run's `run.json` (in `dir`) now says what `view` holds; an error names the index
    /// file and the cause.
    fn run_changed(&self, view: &RunView, dir: &std::path::Path) -> Result<(), String>;
    /// The run's `result.json` is now `result` (`meta`: its `run.json`).
    fn result_stored(
        &self,
        meta: &trical_journal::RunMeta,
        result: &serde_json::Value,
    ) -> Result<(), String>;
}

/// A failed write of the data disk in words: what the disk is (full, read-only, failing), the
/// file and the OS error (`data disk full: .../readings.csv: No space left on device (os error
/// 28)`).
pub fn host_fault_reason(error: &JournalError) -> String {
    match error {
        JournalError::Io { path, source } => {
            let what = match source.raw_os_error() {
                Some(28) => "data disk full",
                Some(122) => "data disk quota exceeded",
                Some(30) => "data disk read-only",
                Some(5) => "data disk I/O error",
                _ => "cannot write the data disk",
            };
            format!("{what}: {}: {source}", path.display())
        }
        other => format!("cannot write the journal: {other}"),
    }
}

/// A run: journal, events, view and engine.
pub struct RunHandle {
    /// Its id.
    pub id: String,
    /// Its events.
    pub events: EventLog,
    /// Each stop's approach as it settles, live only.
    pub approach: crate::run::approach::LiveApproach,
    journal: Mutex<RunJournal>,
    view: Mutex<RunView>,
    commands: Mutex<Option<mpsc::Sender<Command>>>,
    thread: Mutex<Option<JoinHandle<()>>>,
    /// The `[notify]` hook and the run's unit, once the daemon sets them.
    notifier: std::sync::OnceLock<(crate::ops::notify::Notifier, String)>,
    /// The run index, kept current as the run's files change, once the daemon sets it.
    index: std::sync::OnceLock<std::sync::Arc<dyn IndexUpdates>>,
    /// The daemon's metrics, fed by this run's events, once the daemon sets them.
    metrics: std::sync::OnceLock<std::sync::Arc<crate::ops::metrics::Metrics>>,
    /// `run.json` could not be rewritten: the retry writes it from the view.
    meta_dirty: AtomicBool,
    /// The index row could not be written: the retry writes it.
    index_dirty: AtomicBool,
}

impl RunHandle {
    /// A handle on an existing journal (a new run, or one found at start-up); `events` are
    /// the journalled ones. The journal's files are fsynced first: a killed daemon may have
    /// written lines it had not synced, and they are shown (history, stops done) from here on.
    /// Fails when they cannot be, or the events file cannot be opened for syncing.
    pub fn new(
        journal: RunJournal,
        meta: RunMeta,
        events: Vec<pb::RunEvent>,
        stops_done: usize,
    ) -> Result<Self, JournalError> {
        journal.sync_files()?;
        let sync = journal.events_sync()?;
        Ok(RunHandle {
            id: meta.id.clone(),
            events: EventLog::new(
                &meta.id,
                events,
                Box::new(move || sync.sync().map_err(|e| host_fault_reason(&e))),
            ),
            approach: crate::run::approach::LiveApproach::new(&meta.id),
            journal: Mutex::new(journal),
            view: Mutex::new(RunView {
                meta,
                stops_done,
                current: None,
                prompt: None,
                session: None,
                pace: crate::run::eta::Pace::default(),
            }),
            commands: Mutex::new(None),
            thread: Mutex::new(None),
            notifier: std::sync::OnceLock::new(),
            index: std::sync::OnceLock::new(),
            metrics: std::sync::OnceLock::new(),
            meta_dirty: AtomicBool::new(false),
            index_dirty: AtomicBool::new(false),
        })
    }

    /// Feeds this run's events to `metrics` from now on (once).
    pub fn metrics_with(&self, metrics: std::sync::Arc<crate::ops::metrics::Metrics>) {
        let _ = self.metrics.set(metrics);
    }

    /// Records a stop recorded after taking `duration` in the metrics.
    pub fn observe_stop(&self, duration: std::time::Duration) {
        if let Some(metrics) = self.metrics.get() {
            metrics.observe_stop(duration);
        }
    }

    /// Records a soak that settled after `duration` in the metrics.
    pub fn observe_soak(&self, duration: std::time::Duration) {
        if let Some(metrics) = self.metrics.get() {
            metrics.observe_soak(duration);
        }
    }

    /// Keeps `index` current with this run from now on (once).
    pub fn index_with(&self, index: std::sync::Arc<dyn IndexUpdates>) {
        let _ = self.index.set(index);
    }

    /// Writes this run's index row from its view (after its run.json was rewritten).
    pub fn reindex(&self) {
        self.reindex_view(&self.view());
    }

    fn reindex_view(&self, view: &RunView) {
        if let Some(index) = self.index.get() {
            let dir = self.with_journal(|j| j.dir().to_path_buf());
            if let Err(e) = index.run_changed(view, &dir) {
                self.index_dirty.store(true, Ordering::SeqCst);
                self.events.set_fault(e);
            }
        }
    }

    /// Writes `result.json` (atomically) and then the index's result row. A failed write puts
    /// the run's journal at fault (see [`RunHandle::journal_fault`]) and is returned.
    pub fn store_result(&self, result: &serde_json::Value) -> Result<(), String> {
        if let Err(e) = self.with_journal(|j| j.write_result(result)) {
            let reason = host_fault_reason(&e);
            self.events.set_fault(reason.clone());
            return Err(reason);
        }
        if let Some(index) = self.index.get() {
            if let Err(e) = index.result_stored(&self.view().meta, result) {
                self.events.set_fault(e.clone());
                return Err(e);
            }
        }
        Ok(())
    }

    /// Why the run's journal (or its index row) could not be written, while it cannot: no
    /// event is published then (they are held), and the engine suspends the run.
    pub fn journal_fault(&self) -> Option<String> {
        self.events.fault()
    }

    /// Puts the run's journal at fault for `reason` (a failed write of one of its files).
    pub fn set_journal_fault(&self, reason: String) {
        self.events.set_fault(reason);
    }

    /// Tries to bring the run's files up to date after a journal fault: `run.json` from the
    /// view, the index row, then the held events (the journal's events read back first, so a
    /// line already there is not written twice; then one fsync); only then are the held events
    /// published. `Ok` when nothing is at fault any more.
    pub fn retry_journal(&self) -> Result<(), String> {
        if self.meta_dirty.load(Ordering::SeqCst) {
            let meta = self.view().meta;
            self.with_journal(|j| j.write_meta(&meta))
                .map_err(|e| host_fault_reason(&e))?;
            self.meta_dirty.store(false, Ordering::SeqCst);
            self.index_dirty.store(true, Ordering::SeqCst);
        }
        if self.index_dirty.load(Ordering::SeqCst) {
            if let Some(index) = self.index.get() {
                let dir = self.with_journal(|j| j.dir().to_path_buf());
                index.run_changed(&self.view(), &dir)?;
            }
            self.index_dirty.store(false, Ordering::SeqCst);
        }
        let mut journal = crate::common::lock(&self.journal);
        // Descriptors that saw a failed write or fsync are not trusted: the next append opens
        // the file again and cuts a torn tail.
        journal.close_files();
        let present: std::collections::HashSet<u64> = journal
            .events()
            .map_err(|e| host_fault_reason(&e))?
            .items
            .iter()
            .filter_map(|event| event.get("seq").and_then(serde_json::Value::as_u64))
            .collect();
        let sync = journal.events_sync().map_err(|e| host_fault_reason(&e))?;
        self.events.retry(
            &|seq| present.contains(&seq),
            &mut |event| {
                let json = serde_json::to_value(event)
                    .map_err(|e| format!("cannot encode an event: {e}"))?;
                journal
                    .write_event(&json)
                    .map_err(|e| host_fault_reason(&e))
            },
            &|| sync.sync().map_err(|e| host_fault_reason(&e)),
        )
    }

    /// Runs `f` on the journal.
    pub fn with_journal<R>(&self, f: impl FnOnce(&mut RunJournal) -> R) -> R {
        f(&mut crate::common::lock(&self.journal))
    }

    /// A copy of the view.
    pub fn view(&self) -> RunView {
        crate::common::lock(&self.view).clone()
    }

    /// Changes the view with `f`.
    pub fn update(&self, f: impl FnOnce(&mut RunView)) {
        f(&mut crate::common::lock(&self.view));
    }

    /// Numbers an event and writes it to the journal (the journal lock orders both, so the
    /// file is in sequence order), without waiting for the disk: the event log's committer
    /// fsyncs the file once for all the events written so far and only then shows them to
    /// watchers (group commit, started by [`RunHandle::commit_events`] or after
    /// [`crate::run::events::COMMIT_HOLD`]). So a crash never takes back an event a client has seen (nor
    /// gives its number to another event after the restart), and the engine's thread never
    /// waits for an event's fsync. What an event reports (a recorded stop, a state in
    /// run.json, a result) is made durable before the event is emitted.
    pub fn emit(&self, kind: pb::run_event::Kind) {
        if let Some(metrics) = self.metrics.get() {
            metrics.observe_event(&kind);
        }
        let mut journal = crate::common::lock(&self.journal);
        let event = self
            .events
            .push_with(kind, |event| match serde_json::to_value(event) {
                Ok(json) => journal
                    .write_event(&json)
                    .map_err(|e| host_fault_reason(&e)),
                Err(e) => {
                    tracing::error!(run = %self.id, error = %e, "cannot encode an event");
                    Ok(())
                }
            });
        // A person hears of it even while the disk holds it back (a full disk is one).
        if let Some((notifier, unit)) = self.notifier.get() {
            notifier.event(&self.id, unit, &event);
        }
    }

    /// Sends this run's events that need a person to `notifier` from now on (once).
    pub fn notify_with(&self, notifier: crate::ops::notify::Notifier, unit_serial: String) {
        let _ = self.notifier.set((notifier, unit_serial));
    }

    /// Sets the run's state (and its last fault, when given), journals the metadata and emits
    /// the change.
    pub fn set_state(&self, state: RunState, fault: Option<String>) {
        let apply = |view: &mut RunView| {
            view.meta.state = state;
            if let Some(f) = &fault {
                view.meta.last_fault = Some(f.clone());
            }
            if state != RunState::AwaitingOperator {
                view.prompt = None;
            }
        };
        let (next, previous) = {
            let mut view = crate::common::lock(&self.view);
            let previous = view.meta.state;
            if previous == state && fault.is_none() {
                apply(&mut view);
                return;
            }
            let mut next = view.clone();
            apply(&mut next);
            (next, previous)
        };
        // run.json is rewritten (two fsyncs) only when what a restart needs changes: the
        // RUNNING <-> AWAITING_OPERATOR swings of every manual stop are in the events (and the
        // index) alone. Journal and index first, then the view: what a client sees of the
        // run's state is already on disk and in the index's listing.
        let durable_change = durable_class(previous) != durable_class(state) || fault.is_some();
        let journalled = !durable_change || {
            let written = self.with_journal(|j| j.write_meta(&next.meta));
            if let Err(e) = &written {
                tracing::error!(run = %self.id, error = %e, "cannot journal the run's state");
                self.meta_dirty.store(true, Ordering::SeqCst);
                self.events.set_fault(host_fault_reason(e));
            }
            written.is_ok()
        };
        if journalled {
            self.reindex_view(&next);
        }
        apply(&mut crate::common::lock(&self.view));
        self.emit(pb::run_event::Kind::StateChanged(
            crate::run::convert::state_to_pb(state) as i32,
        ));
    }

    /// Starts the commit of the events emitted so far (the engine does before it waits for
    /// anything), without waiting for it.
    pub fn commit_events(&self) {
        self.events.commit();
    }

    /// Waits until every event emitted so far is durable and visible to watchers (before a
    /// session ends, or after an event emitted outside one).
    pub fn flush_events(&self) {
        self.events.flush();
    }

    /// Stops recorded.
    pub fn stops_done(&self) -> usize {
        crate::common::lock(&self.view).stops_done
    }

    /// The run's state.
    pub fn state(&self) -> RunState {
        crate::common::lock(&self.view).meta.state
    }

    /// Sends a command to the engine working on the run; false when none is.
    pub fn send(&self, command: Command) -> bool {
        crate::common::lock(&self.commands)
            .as_ref()
            .map(|tx| tx.send(command).is_ok())
            .unwrap_or(false)
    }

    /// Records the engine thread now working on the run.
    pub fn attach(&self, commands: mpsc::Sender<Command>, thread: JoinHandle<()>) {
        *crate::common::lock(&self.commands) = Some(commands);
        *crate::common::lock(&self.thread) = Some(thread);
    }

    /// Whether an engine thread is working on the run.
    pub fn has_engine(&self) -> bool {
        crate::common::lock(&self.thread)
            .as_ref()
            .map(|t| !t.is_finished())
            .unwrap_or(false)
    }

    /// Called by the engine thread as it ends.
    pub fn detach(&self) {
        crate::common::lock(&self.commands).take();
    }

    /// Waits for the engine thread to end.
    pub fn join(&self) {
        let thread = crate::common::lock(&self.thread).take();
        if let Some(t) = thread {
            let _ = t.join();
        }
    }
}
