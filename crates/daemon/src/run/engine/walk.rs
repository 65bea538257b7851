//! The plan's walk: from the first unrecorded stop to the last, each stop taken, checked
//! against the gravity signature of its mounting, and recorded.

use super::halt::Halt;
use super::session::Engine;
use super::stop::angle_distance_deg;
use crate::run::stop_pace::{SettleTiming, TimedStop};
use std::time::{Duration, Instant};
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::{Mounting, Reading};

/// The mounting whose shaft axis is `channel` (the channel that stays flat as the shaft turns).
fn mounting_with_shaft_channel(channel: usize) -> Mounting {
    match channel {
        0 => Mounting::M3,
        1 => Mounting::M1,
        _ => Mounting::M2,
    }
}

impl Engine {
    pub(super) fn work(&mut self) -> Result<(), Halt> {
        let recorded = self
            .run
            .with_journal(|j| j.readings())
            .map_err(|e| Halt::Fail(format!("cannot read the journal: {e}")))?
            .items;
        for (i, r) in recorded.iter().enumerate() {
            let stop = self.plan.stops.get(i);
            if stop.map(|s| (s.mounting, s.pass, s.position))
                != Some((r.mounting, r.pass, r.position))
            {
                return Err(Halt::Fail(format!(
                    "the journal's row {} ({} pass {} position {}) is not the plan's stop {}",
                    i + 1,
                    r.mounting,
                    r.pass,
                    r.position,
                    i + 1
                )));
            }
        }
        let mut index = recorded.len();
        let pace = crate::run::eta::Pace {
            prior: self
                .settings
                .thermal
                .as_ref()
                .map(|t| crate::run::eta::SoakPrior {
                    ramp_c_per_s: t.ramp_c_per_s,
                    band_c: if t.block_sensor {
                        t.soak.block_band_c
                    } else {
                        t.soak.band_c
                    },
                    soak_min_s: t.soak.min.as_secs_f64(),
                    rate_hold_s: t.soak.poll.as_secs_f64()
                        * f64::from(crate::run::soak::RATE_HOLD_POLLS),
                }),
            stops: self.stop_pace(&recorded),
            overdrive: self
                .settings
                .thermal
                .as_ref()
                .is_some_and(|t| t.overdrive.is_some()),
            start_c: self
                .hardware
                .last_chamber_reading()
                .map(|r| r.block_or_air_c()),
            ..crate::run::eta::Pace::default()
        };
        self.run.update(|v| {
            v.stops_done = index;
            v.session = Some((Instant::now(), index));
            v.pace = pace;
            v.meta.interrupted = false;
        });
        self.run.set_state(RunState::Running, None);
        let mut mounted: Option<Mounting> = None;
        // Held readings with the wall time each took (for the stop-duration metric) and what
        // shaped it (for the ETA).
        let mut held: Vec<(Reading, Duration, Option<SettleTiming>)> = Vec::new();
        // A step that meets a journal fault (`Halt::Journal`) goes back to the loop's top, which
        // waits the fault out; every other halt ends the walk.
        macro_rules! step {
            ($e:expr) => {
                match $e {
                    Err(Halt::Journal) => continue,
                    other => other?,
                }
            };
        }
        if let Some(last) = index.checked_sub(1) {
            match self.recheck_unanswered_pass(last) {
                Err(Halt::Journal) => {}
                other => other?,
            }
        }
        while index < self.plan.stops.len() {
            if let Some(reason) = self.run.journal_fault() {
                // A write of the data disk failed: wait until it takes writes, then go on from
                // the last stop the journal holds (a stop without its row is taken again).
                index = self.wait_out_journal(reason)?;
                held.clear();
                continue;
            }
            if self.pause_requested {
                return Err(Halt::Pause);
            }
            let stop = self.plan.stops[index];
            let set_point_c = self.set_points_c[index];
            if mounted != Some(stop.mounting) {
                step!(self.prompt_mount(stop.mounting, None));
                mounted = Some(stop.mounting);
                // The block was handled (the chamber opened): soak again.
                self.soaked_at = None;
            }
            if let Some(target) = set_point_c {
                if self.soaked_at != Some(target) {
                    step!(self.soak(target));
                    self.soaked_at = Some(target);
                }
            }
            self.run.update(|v| v.current = Some(stop));
            let mut started = crate::run::convert::stop_to_pb(&stop);
            started.set_point_c = set_point_c;
            self.current_stop = started.clone();
            self.run.emit(pb::run_event::Kind::StopStarted(started));
            let taking = Instant::now();
            self.last_settle = None;
            let reading = step!(self.take_stop(&stop));
            let took = taking.elapsed();
            let settle = self.last_settle.take();
            if self.is_signature_stop(index) {
                held.push((reading, took, settle));
                if held.len() == 2 {
                    if let Some(actual) =
                        self.signature_mismatch(stop.mounting, &held[0].0, &held[1].0)
                    {
                        held.clear();
                        step!(self.prompt_mount(stop.mounting, Some(actual)));
                        index = self.segment_start(index);
                        continue;
                    }
                    for (r, took, settle) in std::mem::take(&mut held) {
                        if !step!(self.record(r, set_point_c, took, settle)) {
                            break;
                        }
                    }
                }
            } else {
                step!(self.record(reading, set_point_c, took, settle));
            }
            if self.run.journal_fault().is_some() {
                continue;
            }
            step!(self.check_pass(index));
            index += 1;
        }
        self.finish()
    }

    /// The index of the first stop of the contiguous block of stops in `index`'s mounting.
    pub(super) fn segment_start(&self, index: usize) -> usize {
        let mounting = self.plan.stops[index].mounting;
        let mut start = index;
        while start > 0 && self.plan.stops[start - 1].mounting == mounting {
            start -= 1;
        }
        start
    }

    /// The first two stops of a mounting's block, when their angles differ enough to see the
    /// signature and neither is recorded yet.
    pub(super) fn is_signature_stop(&self, index: usize) -> bool {
        if self.check.is_some() {
            return false;
        }
        let start = self.segment_start(index);
        let done = self.run.stops_done();
        if index > start + 1 || start < done || start + 1 >= self.plan.stops.len() {
            return false;
        }
        let (a, b) = (self.plan.stops[start], self.plan.stops[start + 1]);
        a.mounting == b.mounting && angle_distance_deg(a.phi_deg, b.phi_deg) >= 20.0
    }

    /// The mounting the block seems to be in, when it is not `expected`.
    pub(super) fn signature_mismatch(
        &self,
        expected: Mounting,
        first: &Reading,
        second: &Reading,
    ) -> Option<Mounting> {
        let change: Vec<f64> = (0..3)
            .map(|c| (second.u_v[c] - first.u_v[c]).abs())
            .collect();
        let flat = (0..3).min_by(|a, b| change[*a].total_cmp(&change[*b]))?;
        let others = change
            .iter()
            .enumerate()
            .filter(|(c, _)| *c != flat)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max);
        // A clear signature: the flattest channel moves far less than the others.
        if change[flat] > 0.2 * others {
            return None;
        }
        let actual = mounting_with_shaft_channel(flat);
        (actual != expected).then_some(actual)
    }

    /// The ETA's pace of the stops at a session's start: the configured estimate, the
    /// averaging settings, the temperature floor's model and the journal's readings so far.
    fn stop_pace(&self, recorded: &[Reading]) -> crate::run::stop_pace::StopPace {
        let mut pace = crate::run::stop_pace::StopPace::new(
            self.settings.stop_estimate_s,
            self.settings.adaptive.as_ref().map(|a| {
                let c = &a.criteria;
                (c.target_std_v, c.min_samples, c.max_samples)
            }),
        );
        pace.floor_model = self.floor_model();
        for reading in recorded {
            pace.observe(reading);
        }
        pace
    }

    /// Journals a stop's reading and announces it; `took` (the wall time of taking it) goes to
    /// the stop-duration metric, and with `settle` (what shaped it) to the ETA's pace. False when the row could not be written (the journal is then
    /// at fault, the stop not recorded: it is taken again once the disk takes writes).
    pub(super) fn record(
        &mut self,
        reading: Reading,
        set_point_c: Option<f64>,
        took: Duration,
        settle: Option<SettleTiming>,
    ) -> Result<bool, Halt> {
        if let Err(e) = self.run.with_journal(|j| j.append_reading(&reading)) {
            self.run
                .set_journal_fault(crate::run::handle::host_fault_reason(&e));
            return Ok(false);
        }
        self.run.update(|v| {
            let sequence = v.meta.sequence();
            let set_points = v.meta.sweep.as_ref().map_or(&[][..], |s| &s.set_points_c);
            let floored = v.pace.floored(&sequence, set_points, v.stops_done);
            let timed = TimedStop {
                took_s: took.as_secs_f64(),
                settle,
            };
            v.pace.stops.record(&reading, floored, timed);
            v.stops_done += 1;
        });
        // After the count: a scrape never sees more stops timed than done.
        self.run.observe_stop(took);
        let mut recorded = crate::run::convert::recorded_to_pb(&reading);
        if let Some(stop) = recorded.stop.as_mut() {
            stop.set_point_c = set_point_c;
        }
        recorded.run_eta_s = crate::run::convert::run_to_pb(&self.run.view()).eta_s;
        self.run.emit(pb::run_event::Kind::StopRecorded(recorded));
        self.watch_disk();
        Ok(true)
    }

    /// Warns (once, until the space is back above the threshold) when the data disk has less
    /// free than `[storage] low_space_warning_mb`.
    pub(super) fn watch_disk(&mut self) {
        let Ok(space) = crate::ops::disk::space(&self.settings.data_dir) else {
            return;
        };
        let low = space.free_bytes < self.settings.low_space_warning_bytes;
        if low && !self.warned_low_space {
            self.run.emit(pb::run_event::Kind::Warning(format!(
                "data disk low: {} free on {} (warning below {}); the run suspends if it fills",
                crate::ops::disk::mb(space.free_bytes),
                self.settings.data_dir.display(),
                crate::ops::disk::mb(self.settings.low_space_warning_bytes),
            )));
        }
        self.warned_low_space = low;
    }
}
