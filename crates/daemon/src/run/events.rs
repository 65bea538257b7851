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
//! A failed write or fsync of the journal (a full or read-only disk) puts the log *at fault*:
//! from then on nothing is published, the events not known to be on disk are held in order,
//! and new events join them without a write being tried. [`EventLog::retry`] (the engine's
//! suspension, once the disk may take writes again) writes what the journal lacks, fsyncs, and
//! only then publishes the held events, under the numbers they had: a watcher never sees an
//! event the journal does not hold, and the journal never gives a number to another event.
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
/// with no lock held. An error puts the log at fault: the events it covered are held, not
/// published, until [`EventLog::retry`] succeeds.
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
    /// Why the journal cannot be trusted to hold new events (a failed write or fsync), until a
    /// retry succeeds.
    fault: Option<String>,
    /// Events numbered but not published because the log is at fault, in order.
    held: Vec<Arc<RunEvent>>,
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
                    fault: None,
                    held: Vec::new(),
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
        self.push_with(kind, |_| Ok(()))
    }

    /// As [`EventLog::push`], calling `write` with the numbered event before it is queued for
    /// the commit (the run writes it to the journal there: every event the committer's fsync
    /// covers was written before that fsync began). When `write` fails, or the log is already
    /// at fault (then `write` is not called), the event is held, not published, until a
    /// [`EventLog::retry`] succeeds.
    pub fn push_with(
        &self,
        kind: run_event::Kind,
        write: impl FnOnce(&RunEvent) -> Result<(), String>,
    ) -> Arc<RunEvent> {
        let shared = &self.shared;
        let mut state = lock(&shared.state);
        state.last_assigned += 1;
        let event = Arc::new(RunEvent {
            run_id: shared.run_id.clone(),
            seq: state.last_assigned,
            time_utc: crate::common::clock::now_utc(),
            kind: Some(kind),
        });
        if state.fault.is_some() {
            state.held.push(Arc::clone(&event));
            return event;
        }
        if let Err(e) = write(&event) {
            tracing::error!(run = %shared.run_id, seq = event.seq, error = %e,
                "cannot journal an event; holding it and every later one until the disk takes writes");
            state.fault = Some(e);
            state.held.push(Arc::clone(&event));
            return event;
        }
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

    /// Why the log is at fault (nothing is published until a retry succeeds), if it is.
    pub fn fault(&self) -> Option<String> {
        lock(&self.shared.state).fault.clone()
    }

    /// Puts the log at fault for `reason` (another of the run's files could not be written):
    /// events from now on are held until a retry succeeds. A fault already set is kept.
    pub fn set_fault(&self, reason: String) {
        let mut state = lock(&self.shared.state);
        if state.fault.is_none() {
            state.fault = Some(reason);
        }
    }

    /// How many events are held, not published.
    pub fn held(&self) -> usize {
        lock(&self.shared.state).held.len()
    }

    /// Brings the journal up to date and, when it is, clears the fault and publishes the held
    /// events in order: every held event whose number `present` does not report (read back
    /// from the journal) is written with `write`, then `sync` makes them durable. Waits for a
    /// commit in flight first. On an error the log stays at fault, every event still held.
    pub fn retry(
        &self,
        present: &dyn Fn(u64) -> bool,
        write: &mut dyn FnMut(&RunEvent) -> Result<(), String>,
        sync: &dyn Fn() -> Result<(), String>,
    ) -> Result<(), String> {
        let shared = &self.shared;
        let mut state = lock(&shared.state);
        while state.in_flight > 0 {
            state = shared
                .published
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
        }
        // Written but not yet synced events are older than the held ones.
        let mut queue = std::mem::take(&mut state.pending);
        queue.append(&mut state.held);
        state.held = queue;
        state.requested = false;
        let written = state
            .held
            .iter()
            .filter(|e| !present(e.seq))
            .try_for_each(|e| write(e))
            .and_then(|()| sync());
        if let Err(e) = written {
            state.fault = Some(e.clone());
            return Err(e);
        }
        let held = std::mem::take(&mut state.held);
        for event in held {
            let _ = shared.live.send(Arc::clone(&event));
            state.history.push(event);
        }
        state.fault = None;
        shared.published.notify_all();
        Ok(())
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
        let synced = (self.sync)();
        let mut state = lock(&self.state);
        if let Err(e) = synced {
            tracing::error!(run = %self.run_id, error = %e, events = batch.len(),
                "cannot sync the journalled events; holding them until the disk takes writes");
            if state.fault.is_none() {
                state.fault = Some(e);
            }
        }
        if state.fault.is_some() {
            // Nothing is published while the journal is at fault: the batch, the events written
            // after it and those held since wait for the retry, in order (a fsync that failed
            // is never just tried again: the retry reads the file back first).
            let mut held = batch;
            held.append(&mut state.pending);
            held.append(&mut state.held);
            state.held = held;
            state.requested = false;
            state.in_flight = 0;
            self.published.notify_all();
            return;
        }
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

    /// A failed write holds the event and every later one: none is published, none loses its
    /// number; the retry writes what the journal lacks, in order, and then publishes them all.
    #[test]
    fn a_failed_write_holds_events_until_a_retry_publishes_them_in_order() {
        let log = EventLog::in_memory("r");
        let (_, mut live) = log.watch(0);
        log.push(run_event::Kind::Fault("one".into()));
        log.flush();
        assert_eq!(live.try_recv().unwrap().seq, 1);
        log.push_with(run_event::Kind::Fault("two".into()), |_| {
            Err("data disk full: events.jsonl: No space left on device".into())
        });
        let mut tried = false;
        log.push_with(run_event::Kind::Fault("three".into()), |_| {
            tried = true;
            Ok(())
        });
        assert!(!tried, "no write is tried while the log is at fault");
        log.flush();
        assert!(
            live.try_recv().is_err(),
            "nothing is published while at fault"
        );
        assert_eq!(log.held(), 2);
        assert!(log.fault().unwrap().contains("No space left"));
        // Still failing: everything stays held.
        let mut written = Vec::new();
        let failed = log.retry(&|_| false, &mut |_| Err("still full".into()), &|| Ok(()));
        assert_eq!(failed, Err("still full".to_string()));
        assert_eq!(log.held(), 2);
        // Seq 2 turns out to be on disk already (read back): only 3 is written.
        log.retry(
            &|seq| seq == 2,
            &mut |e| {
                written.push(e.seq);
                Ok(())
            },
            &|| Ok(()),
        )
        .unwrap();
        assert_eq!(written, [3]);
        assert_eq!(live.try_recv().unwrap().seq, 2);
        assert_eq!(live.try_recv().unwrap().seq, 3);
        assert!(log.fault().is_none());
        let next = log.push(run_event::Kind::Fault("four".into()));
        assert_eq!(next.seq, 4);
        log.flush();
        assert_eq!(live.try_recv().unwrap().seq, 4);
        let (history, _) = log.watch(0);
        let seqs: Vec<u64> = history.iter().map(|e| e.seq).collect();
        assert_eq!(seqs, [1, 2, 3, 4]);
    }

    /// A failed fsync publishes nothing of its batch until a retry syncs it.
    #[test]
    fn a_failed_sync_holds_its_batch() {
        let fail = Arc::new(std::sync::atomic::AtomicBool::new(true));
        let flag = Arc::clone(&fail);
        let log = EventLog::new(
            "r",
            Vec::new(),
            Box::new(move || {
                if flag.load(std::sync::atomic::Ordering::SeqCst) {
                    Err("data disk I/O error".into())
                } else {
                    Ok(())
                }
            }),
        );
        let (_, mut live) = log.watch(0);
        log.push(run_event::Kind::Fault("one".into()));
        log.flush();
        assert!(live.try_recv().is_err());
        assert_eq!(log.fault().as_deref(), Some("data disk I/O error"));
        fail.store(false, std::sync::atomic::Ordering::SeqCst);
        log.retry(&|_| true, &mut |_| Ok(()), &|| Ok(())).unwrap();
        assert_eq!(live.try_recv().unwrap().seq, 1);
    }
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
                Ok(())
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
