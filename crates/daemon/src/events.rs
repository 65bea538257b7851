//! The per-run event log: every event gets the run's next sequence number, is kept in memory
//! (and journalled by the engine), and is broadcast to live watchers. A watcher asks for the
//! events after the last number it saw, gets the history first and then live ones, without a gap
//! or a duplicate. Broadcasting never blocks the run: a watcher that falls behind the channel's
//! capacity is told it lagged and reconnects with its last number.

use std::sync::Mutex;

use tokio::sync::broadcast;
use trical_proto::v1::{run_event, RunEvent};

/// Events a slow watcher may fall behind before it is dropped with a lag error.
pub const WATCH_CAPACITY: usize = 4096;

/// One run's events.
#[derive(Debug)]
pub struct EventLog {
    run_id: String,
    history: Mutex<Vec<RunEvent>>,
    live: broadcast::Sender<RunEvent>,
}

impl EventLog {
    /// A log continuing after `history` (events reloaded from the journal; may be empty).
    pub fn new(run_id: &str, history: Vec<RunEvent>) -> Self {
        let (live, _) = broadcast::channel(WATCH_CAPACITY);
        EventLog {
            run_id: run_id.to_string(),
            history: Mutex::new(history),
            live,
        }
    }

    /// Appends an event of `kind` with the next sequence number and returns it (for the
    /// journal). The number is assigned under the lock, so numbers have no gaps.
    pub fn push(&self, kind: run_event::Kind) -> RunEvent {
        self.push_with(kind, |_| {})
    }

    /// As [`EventLog::push`], calling `before` with the numbered event before it is in the
    /// history or sent to any watcher (the run journals it there).
    pub fn push_with(&self, kind: run_event::Kind, before: impl FnOnce(&RunEvent)) -> RunEvent {
        let mut history = crate::lock(&self.history);
        let event = RunEvent {
            run_id: self.run_id.clone(),
            seq: history.last().map(|e| e.seq).unwrap_or(0) + 1,
            time_utc: crate::clock::now_utc(),
            kind: Some(kind),
        };
        before(&event);
        history.push(event.clone());
        // No receivers is fine: nobody is watching.
        let _ = self.live.send(event.clone());
        event
    }

    /// The last sequence number, 0 when there are no events.
    pub fn last_seq(&self) -> u64 {
        crate::lock(&self.history)
            .last()
            .map(|e| e.seq)
            .unwrap_or(0)
    }

    /// A subscription to live events and the history after `after_seq`, taken atomically:
    /// every event is either in the returned history or will arrive on the receiver.
    pub fn watch(&self, after_seq: u64) -> (Vec<RunEvent>, broadcast::Receiver<RunEvent>) {
        let history = crate::lock(&self.history);
        let receiver = self.live.subscribe();
        let past = history
            .iter()
            .filter(|e| e.seq > after_seq)
            .cloned()
            .collect();
        (past, receiver)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn watch_gets_history_then_live_without_gap() {
        let log = EventLog::new("r1", Vec::new());
        for i in 0..5 {
            log.push(run_event::Kind::Fault(format!("f{i}")));
        }
        let (past, mut live) = log.watch(2);
        assert_eq!(
            past.iter().map(|e| e.seq).collect::<Vec<_>>(),
            vec![3, 4, 5]
        );
        log.push(run_event::Kind::Recovered("r".into()));
        assert_eq!(live.recv().await.unwrap().seq, 6);
        assert_eq!(log.last_seq(), 6);
    }
}
