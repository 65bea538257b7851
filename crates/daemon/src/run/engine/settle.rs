//! Adaptive settling of one stop (`[plan] settling = "adaptive"`): after the minimum settle
//! time, blocks of readings are taken from the end of the move until every channel's approach
//! is judged settled ([`trical_solver::settling`]), then the mean is averaged from fresh
//! readings until its standard error reaches the target.
//!
//! Each reading is timed at the middle of its block, between the request and the reply: the
//! block's readings lie within it, and a constant offset (the link's latency) is absorbed by
//! the fitted amplitude; only differences of time shape the fit.

use std::time::Instant;

use super::approach::ApproachFeed;
use super::halt::StopError;
use super::session::Engine;
use crate::run::settings::AdaptiveSettling;
use crate::run::stop_pace::SettleTiming;
use trical_solver::settling::{Approach, Verdict};
use trical_solver::StopSettling;

/// What a settled (or given-up) stop measured.
pub(super) struct Settled {
    /// Each channel's readings averaged into the stop's mean.
    pub samples: [Vec<f64>; 3],
    /// How it settled.
    pub settling: StopSettling,
    /// What shaped its time (for the ETA's pace).
    pub timing: SettleTiming,
}

impl Engine {
    /// Settles and averages one stop whose move ended at `rested`. Past the limit the stop is
    /// [`StopError::Unsettled`], unless `accept_unsettled`: then it is averaged and marked not
    /// settled.
    ///
    /// With a `floor` (a temperature run, [`super::floor`]) the target standard error is set
    /// from the first block of readings: no finer than the stop's temperature noise.
    pub(super) fn settle_and_average(
        &mut self,
        adaptive: &AdaptiveSettling,
        floor: Option<super::floor::FloorReference>,
        rested: Instant,
        accept_unsettled: bool,
    ) -> Result<Settled, StopError> {
        let block = self.settings.samples_per_stop.max(1);
        self.sleep(self.settings.settle)?;
        let mut adaptive = *adaptive;
        let mut floor = floor;
        let mut approach = [Approach::new(), Approach::new(), Approach::new()];
        let mut feed = ApproachFeed::new(self.current_stop.clone());
        let mut next_check_s = 0.0;
        let limit_s = adaptive.limit.as_secs_f64();
        // The time constant bounding the channel nearest its limit at the last judgement.
        let mut deciding_tau_s;
        let (residual_v, settled) = loop {
            self.next_command(Some(std::time::Duration::ZERO))?;
            let samples = self.timed_block(block, rested)?;
            let means_v = block_means_v(&samples);
            if let Some(reference) = floor.take() {
                adaptive.criteria.target_std_v =
                    reference.target_std_v(means_v, adaptive.criteria.target_std_v);
            }
            feed.block(block_time_s(&samples), means_v);
            for (channel, readings) in approach.iter_mut().zip(samples) {
                for (t_s, v) in readings {
                    channel.push(t_s, v);
                }
            }
            let now_s = rested.elapsed().as_secs_f64();
            if now_s >= next_check_s {
                let assessments = approach.each_ref().map(|a| a.assess(&adaptive.criteria));
                deciding_tau_s = deciding_tau(&assessments);
                feed.judged(&assessments, now_s);
                let verdicts = assessments.map(|a| a.verdict);
                let residual = verdicts.map(|v| match v {
                    Verdict::Settled { remaining_v } | Verdict::NotYet { remaining_v, .. } => {
                        remaining_v
                    }
                });
                let waiting: Vec<f64> = verdicts
                    .iter()
                    .filter_map(|v| match v {
                        Verdict::NotYet { next_check_s, .. } => Some(*next_check_s),
                        Verdict::Settled { .. } => None,
                    })
                    .collect();
                if waiting.is_empty() {
                    break (residual, true);
                }
                if now_s >= limit_s {
                    let unsettled: Vec<&str> = verdicts
                        .iter()
                        .zip(["x", "y", "z"])
                        .filter(|(v, _)| matches!(v, Verdict::NotYet { .. }))
                        .map(|(_, name)| name)
                        .collect();
                    let why = format!(
                        "channel {} did not settle within {:.0} s (transient left {})",
                        unsettled.join(", "),
                        self.settings.bench_s(limit_s),
                        residual
                            .iter()
                            .map(|r| format!("{:.2e} V", r))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    if !accept_unsettled {
                        return Err(StopError::Unsettled(why));
                    }
                    self.run
                        .emit(trical_proto::v1::run_event::Kind::Fault(format!(
                            "{why}: recorded as not settled"
                        )));
                    break (residual, false);
                }
                next_check_s = waiting.iter().copied().fold(0.0, f64::max);
            }
            feed.publish_if_due(&self.run.approach);
        };
        let settle_s = rested.elapsed().as_secs_f64();
        feed.averaging(settle_s, settled);
        feed.publish_if_due(&self.run.approach);
        let criteria = &adaptive.criteria;
        // As many readings as the target needs at the noise the approach showed (from its
        // successive differences, over hundreds of readings): a count fixed before averaging,
        // so the mean's standard error is not biased low by stopping when the scatter happens
        // to be small, and a stop that did not settle (a drift) is not averaged forever.
        let noise_v = approach.iter().map(Approach::noise_v).fold(0.0, f64::max);
        let needed = ((noise_v / criteria.target_std_v).powi(2).ceil() as usize)
            .clamp(criteria.min_samples.max(2), criteria.max_samples.max(2));
        let mut samples: [Vec<f64>; 3] = Default::default();
        let averaging = Instant::now();
        loop {
            self.next_command(Some(std::time::Duration::ZERO))?;
            let readings = self.timed_block(block, rested)?;
            feed.block(block_time_s(&readings), block_means_v(&readings));
            for (all, readings) in samples.iter_mut().zip(readings) {
                all.extend(readings.into_iter().map(|(_, v)| v));
            }
            if samples.iter().map(Vec::len).min().unwrap_or(0) >= needed {
                break;
            }
            feed.publish_if_due(&self.run.approach);
        }
        feed.done(&self.run.approach);
        let timing = SettleTiming {
            settle_s,
            averaging_s: averaging.elapsed().as_secs_f64(),
            samples: samples.iter().map(Vec::len).min().unwrap_or(0),
            target_std_v: criteria.target_std_v,
            tau_s: deciding_tau_s,
        };
        Ok(Settled {
            timing,
            samples,
            settling: StopSettling {
                settle_s,
                residual_v,
                settled,
            },
        })
    }

    /// One block of readings of the three channels, each with its time since `rested`.
    fn timed_block(
        &mut self,
        block: usize,
        rested: Instant,
    ) -> Result<[Vec<(f64, f64)>; 3], StopError> {
        let asked_s = rested.elapsed().as_secs_f64();
        let samples = self.hardware.measure(block)?;
        let answered_s = rested.elapsed().as_secs_f64();
        let t_s = 0.5 * (asked_s + answered_s);
        Ok(samples.map(|readings| readings.into_iter().map(|v| (t_s, v)).collect()))
    }
}

/// The bounding time constant of the channel whose transient bound stands nearest its
/// allowed remainder (the one that settles last), seconds; 0 without a fit.
fn deciding_tau(assessments: &[trical_solver::settling::Assessment; 3]) -> f64 {
    assessments
        .iter()
        .filter_map(|a| Some((a.fit?, a.allowed_v?)))
        .filter(|(_, allowed)| *allowed > 0.0)
        .max_by(|(a, a_allowed), (b, b_allowed)| {
            (a.remaining_bound_v / a_allowed).total_cmp(&(b.remaining_bound_v / b_allowed))
        })
        .map_or(0.0, |(fit, _)| fit.bounding_tau_s)
}

/// A block's time, seconds since the move (its readings share it).
fn block_time_s(block: &[Vec<(f64, f64)>; 3]) -> f64 {
    block[0].first().map_or(0.0, |(t_s, _)| *t_s)
}

/// Each channel's mean over a block, volts.
fn block_means_v(block: &[Vec<(f64, f64)>; 3]) -> [f64; 3] {
    block
        .each_ref()
        .map(|readings| readings.iter().map(|(_, v)| v).sum::<f64>() / readings.len().max(1) as f64)
}
