//! One stop: the shaft brought to its angle (the operator's turn watched, or the stage
//! commanded and verified), stillness, then the three channels measured and checked.

use super::halt::{Halt, StopError};
use super::session::Engine;
use crate::run::settings::StandKind;
use std::time::{Duration, Instant};
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::{Reading, Stop};

/// Stillness windows in a row that may fail, with the head at its target, before the stop
/// counts as unstable (an encoder that jitters, a shaft that creeps).
pub(super) const RESTLESS_WINDOWS: u32 = 20;

/// For this long after a turn prompt opens, the encoder is read every
/// [`EngineSettings::arrival_poll`] (a quick operator, or the simulated one, is the wait); later
/// every [`EngineSettings::poll_interval`], which a turn taking seconds does not notice.
pub(super) const QUICK_ARRIVAL: Duration = Duration::from_secs(2);

/// The smaller angle between two directions, degrees.
pub fn angle_distance_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

pub(super) fn mean_and_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

impl Engine {
    /// Takes one stop, waiting out instrument faults and re-measuring unstable stops.
    pub(super) fn take_stop(&mut self, stop: &Stop) -> Result<Reading, Halt> {
        let mut unstable = 0;
        let mut accept_unsettled = false;
        loop {
            match self.try_stop(stop, accept_unsettled) {
                Ok(reading) => return Ok(reading),
                Err(StopError::Halt(h)) => return Err(h),
                Err(StopError::Instrument(e)) => self.suspend(e)?,
                Err(StopError::Unsettled(why)) => {
                    // Once more from a fresh approach; the second time it is recorded, flagged.
                    accept_unsettled = true;
                    self.run.emit(pb::run_event::Kind::Fault(format!(
                        "{why}: measuring the stop again"
                    )));
                }
                Err(StopError::Unstable(why)) => {
                    unstable += 1;
                    if unstable > self.settings.max_remeasure {
                        return Err(Halt::Fail(format!(
                            "{} pass {} position {}: {why}, {} times",
                            stop.mounting, stop.pass, stop.position, unstable
                        )));
                    }
                    self.run.emit(pb::run_event::Kind::Fault(format!(
                        "{why}: measuring the stop again"
                    )));
                }
            }
        }
    }

    pub(super) fn try_stop(
        &mut self,
        stop: &Stop,
        accept_unsettled: bool,
    ) -> Result<Reading, StopError> {
        match self.settings.stand {
            StandKind::Manual => self.await_head(stop.phi_deg)?,
            StandKind::Motorised => {
                self.run.commit_events();
                self.hardware.move_stage_to(stop.phi_deg)?;
                let read = self.hardware.read_angle_deg()?;
                if angle_distance_deg(read, stop.phi_deg) > self.settings.angle_tolerance_deg {
                    return Err(StopError::Unstable(format!(
                        "the stage is at {:.4} deg by the encoder, not {:.4}",
                        read, stop.phi_deg
                    )));
                }
            }
        }
        let rested = Instant::now();
        let (before, samples, settling) = match self.settings.adaptive {
            None => {
                self.sleep(self.settings.settle)?;
                let before = self.hardware.read_angle_deg()?;
                // The events so far are committed (fsync, watchers) while the meters integrate.
                self.run.commit_events();
                let samples = self.hardware.measure(self.settings.samples_per_stop)?;
                (before, samples, None)
            }
            Some(adaptive) => {
                let before = self.hardware.read_angle_deg()?;
                self.run.commit_events();
                let floor = self.floor_reference(stop);
                let settled =
                    self.settle_and_average(&adaptive, floor, rested, accept_unsettled)?;
                self.last_settle = Some(settled.timing);
                (before, settled.samples, Some(settled.settling))
            }
        };
        let after = self.hardware.read_angle_deg()?;
        if angle_distance_deg(before, after) > self.settings.stillness_tolerance_deg {
            return Err(StopError::Unstable(format!(
                "the shaft moved from {before:.4} to {after:.4} deg during the measurement"
            )));
        }
        let mut u_v = [0.0; 3];
        let mut std_v = [0.0; 3];
        for c in 0..3 {
            (u_v[c], std_v[c]) = mean_and_std(&samples[c]);
        }
        if let Some(c) = (0..3).find(|c| std_v[*c] > self.settings.max_std_v) {
            return Err(StopError::Unstable(format!(
                "channel {} scattered by {:.3e} V (limit {:.1e} V)",
                ["x", "y", "z"][c],
                std_v[c],
                self.settings.max_std_v
            )));
        }
        let temperature_c = self.stop_temperature_c(stop)?;
        let n = samples.iter().map(Vec::len).min().unwrap_or(0) as u32;
        Ok(Reading {
            mounting: stop.mounting,
            pass: stop.pass,
            position: stop.position,
            phi_set_deg: stop.phi_deg,
            phi_read_deg: Some(before),
            u_v,
            std_v: (n > 1).then_some(std_v),
            n_samples: n,
            temperature_c,
            time_utc: Some(crate::common::clock::now_utc()),
            settling,
        })
    }

    /// Manual head: until the encoder reads within tolerance of `target_deg` and stays still
    /// for the stillness window. The operator is prompted only when the head is elsewhere.
    /// Within the window the encoder is read every poll interval, the last time as the window
    /// ends (not up to a poll interval later).
    pub(super) fn await_head(&mut self, target_deg: f64) -> Result<(), StopError> {
        let tolerance = self.settings.angle_tolerance_deg;
        let mut prompted: Option<Instant> = None;
        let mut restless = 0;
        loop {
            let angle = self.hardware.read_angle_deg()?;
            if angle_distance_deg(angle, target_deg) <= tolerance {
                // Still for the window?
                let end = Instant::now() + self.settings.stillness_window;
                let mut still = true;
                loop {
                    let now = Instant::now();
                    if now >= end {
                        break;
                    }
                    self.sleep((end - now).min(self.settings.poll_interval))?;
                    let now = self.hardware.read_angle_deg()?;
                    if angle_distance_deg(now, angle) > self.settings.stillness_tolerance_deg {
                        still = false;
                        break;
                    }
                }
                if still {
                    if prompted.is_some() {
                        self.run.emit(pb::run_event::Kind::PromptAnswered(format!(
                            "the head is at {angle:.4} deg"
                        )));
                        self.run.set_state(RunState::Running, None);
                    }
                    return Ok(());
                }
                restless += 1;
                if restless > RESTLESS_WINDOWS {
                    return Err(StopError::Unstable(format!(
                        "the encoder does not stay within {:.1}\" for {:.1} s at {target_deg:.4} deg",
                        self.settings.stillness_tolerance_deg * 3600.0,
                        self.settings.bench_s(self.settings.stillness_window.as_secs_f64())
                    )));
                }
                continue;
            }
            let since = match prompted {
                Some(at) => at.elapsed(),
                None => {
                    let prompt = self.new_prompt(
                        "turn",
                        format!("Turn the dividing head to {target_deg:.4} deg (the encoder reads {angle:.4} deg)"),
                        None,
                        target_deg,
                    );
                    self.open_prompt(prompt);
                    prompted = Some(Instant::now());
                    Duration::ZERO
                }
            };
            self.sleep(if since < QUICK_ARRIVAL {
                self.settings.arrival_poll
            } else {
                self.settings.poll_interval
            })?;
        }
    }
}
