//! A run's live approach: the readings its engine takes while a stop settles, as
//! `stop_approach` events for the watchers that ask for them (`WatchRunRequest.approach`),
//! and the latest voltages for the Bench view while the run holds the meters.
//!
//! Live only: nothing here is journaled or numbered (the events carry seq 0), a watcher that
//! falls behind loses points rather than slowing the run, and the engine never waits for a
//! watcher. The journal's events ([`crate::run::events`]) are untouched by it.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;
use trical_proto::v1 as pb;

/// Approach messages a watcher may fall behind before it misses some.
pub const APPROACH_CAPACITY: usize = 256;

/// Latest voltages older than this are not shown as the bench's own (the run is between
/// stops, soaking, or waiting for the operator).
pub const FRESH_FOR: Duration = Duration::from_secs(5);

/// One run's live approach channel.
pub struct LiveApproach {
    run_id: String,
    sender: broadcast::Sender<Arc<pb::RunEvent>>,
    latest: Mutex<Option<(Instant, [f64; 3])>>,
}

impl std::fmt::Debug for LiveApproach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveApproach")
            .field("run_id", &self.run_id)
            .finish_non_exhaustive()
    }
}

impl LiveApproach {
    /// A channel for the run `run_id`.
    pub fn new(run_id: &str) -> Self {
        let (sender, _) = broadcast::channel(APPROACH_CAPACITY);
        LiveApproach {
            run_id: run_id.to_string(),
            sender,
            latest: Mutex::new(None),
        }
    }

    /// Sends `approach` to the watchers listening now (none is fine), as a seq-0 event.
    pub fn publish(&self, approach: pb::StopApproach) {
        if let Some(point) = approach.points.last() {
            if let Ok(u_v) = <[f64; 3]>::try_from(point.u_v.as_slice()) {
                *crate::common::lock(&self.latest) = Some((Instant::now(), u_v));
            }
        }
        if self.sender.receiver_count() == 0 {
            return;
        }
        let event = pb::RunEvent {
            run_id: self.run_id.clone(),
            seq: 0,
            time_utc: crate::common::clock::now_utc(),
            kind: Some(pb::run_event::Kind::StopApproach(approach)),
        };
        let _ = self.sender.send(Arc::new(event));
    }

    /// A subscription to the approach events from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<pb::RunEvent>> {
        self.sender.subscribe()
    }

    /// The voltages (x, y, z) of the latest point, when it is at most [`FRESH_FOR`] old.
    pub fn latest_v(&self) -> Option<[f64; 3]> {
        crate::common::lock(&self.latest)
            .filter(|(at, _)| at.elapsed() <= FRESH_FOR)
            .map(|(_, v)| v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(t_s: f64, v: f64) -> pb::ApproachPoint {
        pb::ApproachPoint {
            t_s,
            u_v: vec![v, v + 1.0, v + 2.0],
        }
    }

    #[test]
    fn a_watcher_gets_seq_zero_events_and_the_bench_the_latest_voltages() {
        let live = LiveApproach::new("r1");
        assert_eq!(live.latest_v(), None);
        let mut rx = live.subscribe();
        live.publish(pb::StopApproach {
            points: vec![point(0.1, 1.0), point(0.2, 2.0)],
            phase: "settling".into(),
            ..Default::default()
        });
        let event = rx.try_recv().unwrap();
        assert_eq!(event.seq, 0);
        assert_eq!(event.run_id, "r1");
        match &event.kind {
            Some(pb::run_event::Kind::StopApproach(a)) => assert_eq!(a.points.len(), 2),
            other => panic!("not an approach: {other:?}"),
        }
        assert_eq!(live.latest_v(), Some([2.0, 3.0, 4.0]));
    }

    #[test]
    fn nobody_listening_is_no_error_and_a_slow_watcher_only_lags() {
        let live = LiveApproach::new("r1");
        live.publish(pb::StopApproach::default());
        let mut rx = live.subscribe();
        for i in 0..APPROACH_CAPACITY + 10 {
            live.publish(pb::StopApproach {
                points: vec![point(i as f64, 0.0)],
                ..Default::default()
            });
        }
        assert!(matches!(
            rx.try_recv(),
            Err(broadcast::error::TryRecvError::Lagged(10))
        ));
        assert!(rx.try_recv().is_ok());
    }
}
