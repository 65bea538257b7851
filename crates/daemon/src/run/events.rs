//! The per-run event log: every event gets the run's next sequence number, is written to the
//! journal by the caller at once (without waiting for the disk), and is then *committed*: a
//! committer thread fsyncs the journal once for every event written so far (group commit) and
//! only then puts them in the history and broadcasts them to live watchers. So a watcher never
//! sees an event that a crash could take back, and the run's thread never waits for the disk
//! for its events.
//!
//! The commit starts when the writer asks for it ([`EventLog::commit`]: the engine does before
//! it waits for anything, so the events of one burst, such as a recorded stop, the next stop
//! and its prompt, share one fsync), or at the latest [`COMMIT_HOLD`] after the first pending
//! event.
//!
//! A watcher asks for the events after the last number it saw, gets the history first and then
//! live ones, without a gap or a duplicate. Broadcasting never blocks the run: a watcher that
//! falls behind the channel's capacity is told it lagged and reconnects with its last number.
//! Events are shared (`Arc`), never copied per watcher inside the log.

use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;
use trical_proto::v1::{run_event, RunEvent};

/// Events a slow watcher may fall behind before it is dropped with a lag error.
pub const WATCH_CAPACITY: usize = 4096;

/// The longest an event waits for its commit to start when nobody asks for it.
pub const COMMIT_HOLD: Duration = Duration::from_millis(2);

/// How long an idle committer thread waits for more events before it ends (the next event
/// starts another), so a daemon holding many finished runs keeps no thread for them.
const COMMITTER_IDLE: Duration = Duration::from_secs(2);

/// Makes every event written so far durable (the journal's fsync); called by the committer
/// with no lock held. An error is logged, and the events are published all the same (as a
/// failed journal write always was): the run's next recorded stop fails on such a disk.
pub type SyncFn = Box<dyn Fn() -> Result<(), String> + Send + Sync>;

/// One run's events.
pub struct EventLog {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for EventLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventLog")
            .field("run_id", &self.shared.run_id)
            .field("last_seq", &self.last_seq())
            .finish_non_exhaustive()
    }
}

struct Shared {
    run_id: String,
    state: Mutex<State>,
    /// Events are pending: wakes the committer.
    work: Condvar,
    /// A batch was published: wakes [`EventLog::flush`].
    published: Condvar,
    live: broadcast::Sender<Arc<RunEvent>>,
    sync: SyncFn,
}

struct State {
    /// The committed events, in order: what watchers may see.
    history: Vec<Arc<RunEvent>>,
    /// The last number given to an event (committed or not).
    last_assigned: u64,
    /// Written, waiting for the fsync that covers them.
    pending: Vec<Arc<RunEvent>>,
    /// When the oldest pending event was pushed.
    pending_since: Instant,
    /// The writer asked for the pending events' commit.
    requested: bool,
    /// Events the committer has taken and is syncing.
    in_flight: usize,
    /// Whether a committer thread is alive (it ends after [`COMMITTER_IDLE`] without work).
    committer: bool,
}

fn lock(mutex: &Mutex<State>) -> MutexGuard<'_, State> {
    crate::common::lock(mutex)
}

impl EventLog {
    /// A log continuing after `history` (events reloaded from the journal, so durable; may be
    /// empty), committing with `sync`.
    pub fn new(run_id: &str, history: Vec<RunEvent>, sync: SyncFn) -> Self {
        let (live, _) = broadcast::channel(WATCH_CAPACITY);
        let last_assigned = history.last().map(|e| e.seq).unwrap_or(0);
        EventLog {
            shared: Arc::new(Shared {
                run_id: run_id.to_string(),
                state: Mutex::new(State {
                    history: history.into_iter().map(Arc::new).collect(),
                    last_assigned,
                    pending: Vec::new(),
                    pending_since: Instant::now(),
                    requested: false,
                    in_flight: 0,
                    committer: false,
                }),
                work: Condvar::new(),
                published: Condvar::new(),
                live,
                sync,
            }),
        }
    }

    /// A log with nothing to sync (no journal), for tests.
    pub fn in_memory(run_id: &str) -> Self {
        Self::new(run_id, Vec::new(), Box::new(|| Ok(())))
    }

    /// Appends an event of `kind` with the next sequence number and returns it; it is
    /// committed on the next [`EventLog::commit`] or [`EventLog::flush`], or [`COMMIT_HOLD`]
    /// after the oldest pending event. The number is assigned under the lock, so numbers have
    /// no gaps.
    pub fn push(&self, kind: run_event::Kind) -> Arc<RunEvent> {
        self.push_with(kind, |_| {})
    }

    /// As [`EventLog::push`], calling `write` with the numbered event before it is queued for
    /// the commit (the run writes it to the journal there: every event the committer's fsync
    /// covers was written before that fsync began).
    pub fn push_with(&self, kind: run_event::Kind, write: impl FnOnce(&RunEvent)) -> Arc<RunEvent> {
        let shared = &self.shared;
        let mut state = lock(&shared.state);
        state.last_assigned += 1;
        let event = Arc::new(RunEvent {
            run_id: shared.run_id.clone(),
            seq: state.last_assigned,
            time_utc: crate::common::clock::now_utc(),
            kind: Some(kind),
        });
        write(&event);
        let first = state.pending.is_empty();
        if first {
            state.pending_since = Instant::now();
        }
        state.pending.push(Arc::clone(&event));
        if state.committer {
            if first {
                // Starts the committer's hold timer.
                shared.work.notify_one();
            }
            return event;
        }
        state.committer = true;
        let for_thread = Arc::clone(shared);
        let spawned = std::thread::Builder::new()
            .name(format!("events-{}", shared.run_id))
            .spawn(move || for_thread.committer());
        if let Err(e) = spawned {
            // No thread to be had: commit here, in the caller.
            tracing::warn!(run = %shared.run_id, error = %e, "no committer thread; committing inline");
            state.committer = false;
            let batch = shared.take(&mut state);
            drop(state);
            shared.commit(batch);
        }
        event
    }

    /// Starts the commit of the pending events now, without waiting for it.
    pub fn commit(&self) {
        let mut state = lock(&self.shared.state);
        if !state.pending.is_empty() && !state.requested {
            state.requested = true;
            self.shared.work.notify_one();
        }
    }

    /// Waits until every event pushed so far is committed (durable and visible to watchers).
    pub fn flush(&self) {
        let shared = &self.shared;
        let mut state = lock(&shared.state);
        if !state.pending.is_empty() {
            state.requested = true;
            shared.work.notify_one();
        }
        loop {
            if state.pending.is_empty() && state.in_flight == 0 {
                return;
            }
            if !state.committer && state.in_flight == 0 {
                // No thread will come for them (it ended on a panic): commit here.
                let batch = shared.take(&mut state);
                drop(state);
                shared.commit(batch);
                state = lock(&shared.state);
                continue;
            }
            state = shared
                .published
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// The last sequence number given to an event (committed or not), 0 when there are none.
    pub fn last_seq(&self) -> u64 {
        lock(&self.shared.state).last_assigned
    }

    /// A subscription to live events and the committed history after `after_seq`, taken
    /// atomically: every event is either in the returned history or will arrive on the
    /// receiver.
    pub fn watch(
        &self,
        after_seq: u64,
    ) -> (Vec<Arc<RunEvent>>, broadcast::Receiver<Arc<RunEvent>>) {
        let state = lock(&self.shared.state);
        let receiver = self.shared.live.subscribe();
        let start = state.history.partition_point(|e| e.seq <= after_seq);
        (state.history[start..].to_vec(), receiver)
    }
}

impl Shared {
    /// Takes the pending events for a commit.
    fn take(&self, state: &mut State) -> Vec<Arc<RunEvent>> {
        state.requested = false;
        let batch = std::mem::take(&mut state.pending);
        state.in_flight = batch.len();
        batch
    }

    /// Syncs, then publishes `batch` (history and broadcast under the lock, so a new watcher
    /// sees each event exactly once).
    fn commit(&self, batch: Vec<Arc<RunEvent>>) {
        if let Err(e) = (self.sync)() {
            tracing::error!(run = %self.run_id, error = %e, events = batch.len(),
                "cannot sync the journalled events");
        }
        let mut state = lock(&self.state);
        for event in batch {
            // No receivers is fine: nobody is watching.
            let _ = self.live.send(Arc::clone(&event));
            state.history.push(event);
        }
        state.in_flight = 0;
        self.published.notify_all();
    }

    /// The committer thread: commits what is pending when asked (or held too long), in
    /// batches, until idle.
    fn committer(self: Arc<Self>) {
        // Should a commit panic, the next push or flush starts over rather than waiting.
        struct OnPanic<'a>(&'a Shared);
        impl Drop for OnPanic<'_> {
            fn drop(&mut self) {
                if std::thread::panicking() {
                    let mut state = lock(&self.0.state);
                    state.committer = false;
                    state.in_flight = 0;
                    self.0.published.notify_all();
                }
            }
        }
        let _on_panic = OnPanic(&self);
        loop {
            let batch = {
                let mut state = lock(&self.state);
                loop {
                    if state.pending.is_empty() {
                        let (guard, waited) = self
                            .work
                            .wait_timeout(state, COMMITTER_IDLE)
                            .unwrap_or_else(PoisonError::into_inner);
                        state = guard;
                        if waited.timed_out() && state.pending.is_empty() {
                            // Under the lock: a later push sees no committer and starts one.
                            state.committer = false;
                            return;
                        }
                        continue;
                    }
                    let due = state.pending_since + COMMIT_HOLD;
                    let now = Instant::now();
                    if state.requested || now >= due {
                        break;
                    }
                    state = self
                        .work
                        .wait_timeout(state, due - now)
                        .unwrap_or_else(PoisonError::into_inner)
                        .0;
                }
                self.take(&mut state)
            };
            self.commit(batch);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[tokio::test]
    async fn watch_gets_history_then_live_without_gap() {
        let log = EventLog::in_memory("r1");
        for i in 0..5 {
            log.push(run_event::Kind::Fault(format!("f{i}")));
        }
        log.flush();
        let (past, mut live) = log.watch(2);
        assert_eq!(
            past.iter().map(|e| e.seq).collect::<Vec<_>>(),
            vec![3, 4, 5]
        );
        log.push(run_event::Kind::Recovered("r".into()));
        assert_eq!(live.recv().await.unwrap().seq, 6);
        assert_eq!(log.last_seq(), 6);
    }

    #[test]
    fn events_are_published_only_after_a_sync_that_covers_them() {
        // `written` counts events written; each sync records how many were written when it
        // began, and finishes 2 ms later. A watcher on its own thread, blocked on the channel,
        // records the synced count at the moment each event reaches it: a committer that
        // broadcast a batch before (or during) its fsync would hand it over while `synced`
        // is still below it.
        let written = Arc::new(AtomicUsize::new(0));
        let synced = Arc::new(AtomicUsize::new(0));
        let (w, s) = (Arc::clone(&written), Arc::clone(&synced));
        let log = EventLog::new(
            "r1",
            Vec::new(),
            Box::new(move || {
                let covered = w.load(Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(2));
                s.store(covered, Ordering::SeqCst);
                Ok(())
            }),
        );
        let (_, mut live) = log.watch(0);
        let seen_synced = Arc::clone(&synced);
        let watcher = std::thread::spawn(move || {
            let mut seen = Vec::new();
            while seen.len() < 50 {
                let event = live.blocking_recv().expect("every event, no lag");
                seen.push((event.seq, seen_synced.load(Ordering::SeqCst)));
            }
            seen
        });
        for i in 0..50 {
            log.push_with(run_event::Kind::Fault(format!("f{i}")), |_| {
                written.fetch_add(1, Ordering::SeqCst);
            });
            if i % 5 == 0 {
                // Let batches of different sizes form.
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        log.flush();
        // A panic on the watcher's thread fails the test here.
        let seen = watcher.join().expect("the watcher");
        assert_eq!(
            seen.iter().map(|(seq, _)| *seq).collect::<Vec<_>>(),
            (1..=50).collect::<Vec<u64>>()
        );
        for (seq, synced_then) in &seen {
            assert!(
                *seq as usize <= *synced_then,
                "event {seq} reached a watcher when only {synced_then} were synced"
            );
        }
        let (all, _) = log.watch(0);
        assert_eq!(all.len(), 50);
        assert_eq!(synced.load(Ordering::SeqCst), 50);
    }
}
