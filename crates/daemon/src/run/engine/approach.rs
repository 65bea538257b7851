//! One stop's approach as the console draws it: the blocks of readings the settling detector
//! judges, merged into points spaced in proportion to the time since the move (dense where the
//! transient is fast, a few hundred a stop however long it lasts), with the detector's latest
//! judgement, published to the run's live channel ([`crate::run::approach`]) at most every
//! [`PUBLISH_EVERY`] and at each change of phase. Nothing here changes what is measured.

use std::time::{Duration, Instant};

use trical_proto::v1 as pb;
use trical_solver::settling::{Assessment, Verdict};

use crate::run::approach::LiveApproach;

/// The shortest wall time between two messages of one stop (phase changes go at once).
pub(super) const PUBLISH_EVERY: Duration = Duration::from_millis(100);

/// A point closes once its blocks span this fraction of the time since the move: at most
/// `SOLO_POINTS + ln(t_end / t_first) / POINT_SPAN_FRACTION` points a stop (about 280 for a
/// stop 150 times its minimum settle), fewer when blocks come slower than that spacing.
pub(super) const POINT_SPAN_FRACTION: f64 = 0.02;

/// A stop's first blocks are each a point of their own, however late the first came: the
/// spacing in proportion to the time since the move counts from the first block, so a first
/// block delayed (a machine stalled at the turn, a slow first reading) would leave a short
/// stop only `ln(t_end / t_first) / POINT_SPAN_FRACTION` points to draw its approach with.
pub(super) const SOLO_POINTS: usize = 30;

/// The points of one attempt at a stop, waiting to be published.
pub(super) struct ApproachFeed {
    stop: pb::StopRef,
    /// The open point: sum of times, sums of volts, blocks, first block's time.
    open: Option<(f64, [f64; 3], u32, f64)>,
    unsent: Vec<pb::ApproachPoint>,
    /// Points closed so far in this attempt (published or not).
    closed: usize,
    judgements: Vec<pb::ApproachJudgement>,
    phase: &'static str,
    settle_s: f64,
    settled: bool,
    first: bool,
    last_sent: Option<Instant>,
}

impl ApproachFeed {
    /// A new attempt at `stop`.
    pub(super) fn new(stop: pb::StopRef) -> Self {
        ApproachFeed {
            stop,
            open: None,
            unsent: Vec::new(),
            closed: 0,
            judgements: Vec::new(),
            phase: "settling",
            settle_s: 0.0,
            settled: false,
            first: true,
            last_sent: None,
        }
    }

    /// One block of the three channels at `t_s` (seconds since the move), each channel's mean.
    pub(super) fn block(&mut self, t_s: f64, means_v: [f64; 3]) {
        let (sum_t, sum_v, n, t_first) = self.open.get_or_insert((0.0, [0.0; 3], 0, t_s));
        *sum_t += t_s;
        for (s, v) in sum_v.iter_mut().zip(means_v) {
            *s += v;
        }
        *n += 1;
        // The stop's first points are its first blocks alone (the plot starts there).
        if t_s - *t_first >= POINT_SPAN_FRACTION * t_s || self.closed < SOLO_POINTS {
            self.close_point();
        }
    }

    fn close_point(&mut self) {
        if let Some((sum_t, sum_v, n, _)) = self.open.take() {
            let n = f64::from(n);
            self.closed += 1;
            self.unsent.push(pb::ApproachPoint {
                t_s: sum_t / n,
                u_v: sum_v.iter().map(|s| s / n).collect(),
            });
        }
    }

    /// The detector's judgement of each channel at `at_s`.
    pub(super) fn judged(&mut self, assessments: &[Assessment; 3], at_s: f64) {
        self.judgements = assessments
            .iter()
            .map(|a| {
                let fit = a.fit;
                pb::ApproachJudgement {
                    settled_v: fit.map_or(f64::NAN, |f| f.settled_v),
                    amplitude_v: fit.map_or(0.0, |f| f.amplitude_v),
                    tau_s: fit.map_or(0.0, |f| f.tau_s),
                    remaining_bound_v: fit.map_or(f64::NAN, |f| f.remaining_bound_v),
                    allowed_v: a.allowed_v.unwrap_or(f64::NAN),
                    settled: matches!(a.verdict, Verdict::Settled { .. }),
                    judged_at_s: at_s,
                }
            })
            .collect();
    }

    /// The verdict: averaging begins.
    pub(super) fn averaging(&mut self, settle_s: f64, settled: bool) {
        self.phase = "averaging";
        self.settle_s = settle_s;
        self.settled = settled;
        self.last_sent = None;
    }

    /// The mean is averaged: the stop's last message.
    pub(super) fn done(&mut self, live: &LiveApproach) {
        self.phase = "done";
        self.close_point();
        self.last_sent = None;
        self.publish_if_due(live);
    }

    /// Publishes what is unsent when [`PUBLISH_EVERY`] has passed since the last message (or
    /// the phase changed).
    pub(super) fn publish_if_due(&mut self, live: &LiveApproach) {
        if self
            .last_sent
            .is_some_and(|at| at.elapsed() < PUBLISH_EVERY)
        {
            return;
        }
        self.last_sent = Some(Instant::now());
        live.publish(pb::StopApproach {
            stop: Some(self.stop.clone()),
            points: std::mem::take(&mut self.unsent),
            judgements: self.judgements.clone(),
            phase: self.phase.to_string(),
            settle_s: self.settle_s,
            settled: self.settled,
            first: std::mem::take(&mut self.first),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(
        rx: &mut tokio::sync::broadcast::Receiver<std::sync::Arc<pb::RunEvent>>,
    ) -> Vec<pb::StopApproach> {
        let mut out = Vec::new();
        while let Ok(event) = rx.try_recv() {
            if let Some(pb::run_event::Kind::StopApproach(a)) = &event.kind {
                out.push(a.clone());
            }
        }
        out
    }

    #[test]
    fn a_long_stop_is_a_few_hundred_points_dense_at_its_start() {
        let live = LiveApproach::new("r");
        let mut rx = live.subscribe();
        let mut feed = ApproachFeed::new(pb::StopRef::default());
        // 20,000 blocks 1 ms apart from 3 ms on: a stop 6,700 times its first block's time.
        for i in 0..20_000 {
            let t = 0.003 + 0.001 * f64::from(i);
            feed.block(t, [t, 2.0 * t, 3.0 * t]);
        }
        feed.done(&live);
        let messages = collect(&mut rx);
        let points: Vec<&pb::ApproachPoint> = messages.iter().flat_map(|m| &m.points).collect();
        assert!(messages[0].first && messages.iter().skip(1).all(|m| !m.first));
        assert_eq!(messages.last().unwrap().phase, "done");
        // A point spans at least 2 % of its time and at least one block's step (1 ms):
        // (1 / 0.02) ln((0.02 * 20 + 0.001) / (0.02 * 0.003 + 0.001)) = 297 points, never more
        // than ln(20.003 / 0.003) / 0.02 = 441.
        assert!(
            (260..=320).contains(&points.len()),
            "{} points",
            points.len()
        );
        assert!((points[0].t_s - 0.003).abs() < 1e-12);
        assert!(points.windows(2).all(|w| w[1].t_s > w[0].t_s));
        // Each point is the mean of its blocks: y = 2 t, z = 3 t hold for the means too.
        for p in &points {
            assert!((p.u_v[0] - p.t_s).abs() < 1e-9 && (p.u_v[2] - 3.0 * p.t_s).abs() < 1e-9);
        }
    }

    #[test]
    fn a_stop_whose_first_block_came_late_still_draws_its_first_blocks_each() {
        let live = LiveApproach::new("r");
        let mut rx = live.subscribe();
        let mut feed = ApproachFeed::new(pb::StopRef::default());
        // 100 blocks 10 ms apart from 5 s on (the machine stalled at the turn): spaced at 2 %
        // of the time since the move alone they would be ln(6 / 5) / 0.02 = 9 points.
        for i in 0..100 {
            let t = 5.0 + 0.01 * f64::from(i);
            feed.block(t, [t; 3]);
        }
        feed.done(&live);
        let points: usize = collect(&mut rx).iter().map(|m| m.points.len()).sum();
        // The first 30 alone, then the rest (0.7 s at 2 % of 5.3-6 s) about ten more.
        assert!((30..=42).contains(&points), "{points} points");
    }

    #[test]
    fn messages_wait_for_the_interval_but_not_a_change_of_phase() {
        let live = LiveApproach::new("r");
        let mut rx = live.subscribe();
        let mut feed = ApproachFeed::new(pb::StopRef::default());
        feed.block(0.01, [0.0; 3]);
        feed.publish_if_due(&live);
        feed.block(0.02, [0.0; 3]);
        feed.publish_if_due(&live);
        assert_eq!(collect(&mut rx).len(), 1, "the second within 100 ms waits");
        feed.averaging(0.5, true);
        feed.publish_if_due(&live);
        let sent = collect(&mut rx);
        assert_eq!(sent.len(), 1);
        assert_eq!(
            (sent[0].phase.as_str(), sent[0].settle_s, sent[0].settled),
            ("averaging", 0.5, true)
        );
    }
}
