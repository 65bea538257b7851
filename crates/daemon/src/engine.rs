//! The run engine: one thread per engine session works through a run's plan from its first
//! unrecorded stop. For each stop: make sure the block is in the right mounting (an operator
//! prompt), bring the shaft to the angle (prompt the operator and watch the encoder on a manual
//! head; command the stage and verify with the encoder on a motorised one), settle, measure the
//! three channels, check the stop (sample std, encoder still), record it in the journal. After
//! the last stop it solves and stores the result.
//!
//! Every wait polls the run's command channel, so pause, abort and shutdown are honoured
//! promptly. An instrument fault suspends the run: the engine reconnects with back-off and, once
//! the bench answers, takes the stop again (re-verifying the angle); past the suspend limit the
//! run fails with the reason. A session ends in PAUSED, ABORTED, FAILED or COMPLETED; never in
//! RUNNING.
//!
//! Events are emitted without waiting for the disk; every wait (and every long instrument call)
//! first starts the commit of the events emitted before it (one fsync for the burst, then
//! watchers see them: [`crate::events`]), and the session's last act is to wait for the last
//! commit. A stop counts as recorded only once its readings.csv row is fsynced, which the
//! engine does wait for, before it emits `StopRecorded`.
//!
//! The gravity signature: the first two stops of each mounting are held back until the channel
//! along the shaft is seen to stay flat between them; if another channel is the flat one, the
//! block is in another mounting, the operator is told which, and the mounting starts again.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use trical_instruments::Error as InstrumentError;
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::{Mounting, Reading, Stop, TestPlan};

use crate::hardware::Hardware;
use crate::operator::PromptHook;
use crate::run::{Command, RunHandle};
use crate::settings::{EngineSettings, StandKind};

/// Why a session stops before the plan is done.
#[derive(Debug, Clone, PartialEq)]
pub enum Halt {
    /// Paused by a client.
    Pause,
    /// Aborted, with the reason.
    Abort(String),
    /// The daemon is shutting down.
    Shutdown,
    /// A fault that cannot be waited out, with the reason.
    Fail(String),
}

/// Why one attempt at a stop did not give a reading.
enum StopError {
    Halt(Halt),
    Instrument(InstrumentError),
    Unstable(String),
}

impl From<Halt> for StopError {
    fn from(h: Halt) -> Self {
        StopError::Halt(h)
    }
}

impl From<InstrumentError> for StopError {
    fn from(e: InstrumentError) -> Self {
        StopError::Instrument(e)
    }
}

/// Stillness windows in a row that may fail, with the head at its target, before the stop
/// counts as unstable (an encoder that jitters, a shaft that creeps).
const RESTLESS_WINDOWS: u32 = 20;

/// For this long after a turn prompt opens, the encoder is read every
/// [`EngineSettings::arrival_poll`] (a quick operator, or the simulated one, is the wait); later
/// every [`EngineSettings::poll_interval`], which a turn taking seconds does not notice.
const QUICK_ARRIVAL: Duration = Duration::from_secs(2);

/// One engine session on one run.
pub struct Engine {
    run: Arc<RunHandle>,
    /// The stops in the order they are taken (a sweep's plan at every set point).
    plan: TestPlan,
    /// Each stop's chamber set point, C, in a temperature run.
    set_points_c: Vec<Option<f64>>,
    /// The set point the block is soaked at (none yet in this session).
    soaked_at: Option<f64>,
    hardware: Arc<Hardware>,
    settings: EngineSettings,
    commands: Receiver<Command>,
    hook: Option<Arc<dyn PromptHook>>,
    check: Option<CheckSource>,
    pause_requested: bool,
    prompt_counter: u64,
    /// The engine's clock for the soak history.
    epoch: Instant,
    /// Every chamber poll of this session's soaks, for the overdrive's model.
    soak_history: Vec<crate::overdrive::Sample>,
}

/// The most soak polls kept for the overdrive's model (the oldest go first).
const SOAK_HISTORY_MAX: usize = 50_000;

/// How well a soak's own polls must pin the chamber model down (the larger relative standard
/// uncertainty of its two rates) before the overdrive drives the rest of that soak.
const MID_SOAK_RELATIVE_U: f64 = 0.05;

/// A set point the chamber took: when (the middle of its write) and how long the write took.
#[derive(Debug, Clone, Copy)]
struct ChamberWrite {
    at: Instant,
    took: Duration,
}

/// For a check run: the calibration whose coefficients are checked.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckSource {
    /// The calibration run.
    pub run_id: String,
    /// Its coefficients.
    pub coefficients: trical_solver::Coefficients,
}

/// The smaller angle between two directions, degrees.
pub fn angle_distance_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn mean_and_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// The mounting whose shaft axis is `channel` (the channel that stays flat as the shaft turns).
fn mounting_with_shaft_channel(channel: usize) -> Mounting {
    match channel {
        0 => Mounting::M3,
        1 => Mounting::M1,
        _ => Mounting::M2,
    }
}

impl Engine {
    /// A session on `run` (its plan, at every set point of its sweep), the bench, the command
    /// channel and the prompt hook.
    pub fn new(
        run: Arc<RunHandle>,
        hardware: Arc<Hardware>,
        settings: EngineSettings,
        commands: Receiver<Command>,
        hook: Option<Arc<dyn PromptHook>>,
        check: Option<CheckSource>,
    ) -> Self {
        let meta = run.view().meta;
        let sequence = meta.sequence();
        let set_points_c = sequence
            .iter()
            .map(|s| meta.set_point_c(s.set_point))
            .collect();
        let plan = TestPlan {
            name: meta.plan.name.clone(),
            stops: sequence.iter().map(|s| s.stop).collect(),
        };
        Engine {
            run,
            plan,
            set_points_c,
            soaked_at: None,
            hardware,
            settings,
            commands,
            hook,
            check,
            pause_requested: false,
            prompt_counter: 0,
            epoch: Instant::now(),
            soak_history: Vec::new(),
        }
    }

    /// Runs the session to its end and leaves the run in its final state for this session.
    pub fn run(mut self) {
        let outcome = self.work();
        let run = Arc::clone(&self.run);
        // No more commands: from here the run's state is final for this session, and no stop
        // is in progress when a client sees that state.
        run.detach();
        run.update(|v| {
            v.current = None;
            v.session = None;
        });
        match outcome {
            Ok(()) => {}
            Err(Halt::Pause) => run.set_state(RunState::Paused, None),
            Err(Halt::Shutdown) => {
                run.update(|v| v.meta.interrupted = true);
                run.set_state(
                    RunState::Paused,
                    Some("interrupted: the daemon stopped".to_string()),
                );
            }
            Err(Halt::Abort(reason)) => run.set_state(RunState::Aborted, Some(reason)),
            Err(Halt::Fail(reason)) => {
                run.emit(pb::run_event::Kind::Fault(reason.clone()));
                run.set_state(RunState::Failed, Some(reason));
            }
        }
        // Every event of the session is committed before the thread ends: a watcher that finds
        // the run ended and no engine on it finds the whole story in the history.
        run.flush_events();
        // The session's last writes are done: a run at rest holds no descriptor.
        run.with_journal(|j| j.close_files());
    }

    fn work(&mut self) -> Result<(), Halt> {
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
        let pace = crate::eta::Pace {
            prior: self
                .settings
                .thermal
                .as_ref()
                .map(|t| crate::eta::SoakPrior {
                    ramp_c_per_s: t.ramp_c_per_s,
                    band_c: if t.block_sensor {
                        t.soak.block_band_c
                    } else {
                        t.soak.band_c
                    },
                    soak_min_s: t.soak.min.as_secs_f64(),
                }),
            stop_prior_s: self.settings.stop_estimate_s,
            overdrive: self
                .settings
                .thermal
                .as_ref()
                .is_some_and(|t| t.overdrive.is_some()),
            start_c: self
                .hardware
                .last_chamber_reading()
                .map(|r| r.block_or_air_c()),
            ..crate::eta::Pace::default()
        };
        self.run.update(|v| {
            v.stops_done = index;
            v.session = Some((Instant::now(), index));
            v.pace = pace;
            v.meta.interrupted = false;
        });
        self.run.set_state(RunState::Running, None);
        let mut mounted: Option<Mounting> = None;
        // Held readings with the wall time each took (for the stop-duration metric).
        let mut held: Vec<(Reading, Duration)> = Vec::new();
        while index < self.plan.stops.len() {
            if self.pause_requested {
                return Err(Halt::Pause);
            }
            let stop = self.plan.stops[index];
            let set_point_c = self.set_points_c[index];
            if mounted != Some(stop.mounting) {
                self.prompt_mount(stop.mounting, None)?;
                mounted = Some(stop.mounting);
                // The block was handled (the chamber opened): soak again.
                self.soaked_at = None;
            }
            if let Some(target) = set_point_c {
                if self.soaked_at != Some(target) {
                    self.soak(target)?;
                    self.soaked_at = Some(target);
                }
            }
            self.run.update(|v| v.current = Some(stop));
            let mut started = crate::convert::stop_to_pb(&stop);
            started.set_point_c = set_point_c;
            self.run.emit(pb::run_event::Kind::StopStarted(started));
            let taking = Instant::now();
            let reading = self.take_stop(&stop)?;
            let took = taking.elapsed();
            if self.is_signature_stop(index) {
                held.push((reading, took));
                if held.len() == 2 {
                    if let Some(actual) =
                        self.signature_mismatch(stop.mounting, &held[0].0, &held[1].0)
                    {
                        held.clear();
                        self.prompt_mount(stop.mounting, Some(actual))?;
                        index = self.segment_start(index);
                        continue;
                    }
                    for (r, took) in std::mem::take(&mut held) {
                        self.record(r, set_point_c, took)?;
                    }
                }
            } else {
                self.record(reading, set_point_c, took)?;
            }
            index += 1;
        }
        self.finish()
    }

    /// The index of the first stop of the contiguous block of stops in `index`'s mounting.
    fn segment_start(&self, index: usize) -> usize {
        let mounting = self.plan.stops[index].mounting;
        let mut start = index;
        while start > 0 && self.plan.stops[start - 1].mounting == mounting {
            start -= 1;
        }
        start
    }

    /// The first two stops of a mounting's block, when their angles differ enough to see the
    /// signature and neither is recorded yet.
    fn is_signature_stop(&self, index: usize) -> bool {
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
    fn signature_mismatch(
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

    /// Journals a stop's reading and announces it; `took` (the wall time of taking it) goes to
    /// the stop-duration metric.
    fn record(
        &mut self,
        reading: Reading,
        set_point_c: Option<f64>,
        took: Duration,
    ) -> Result<(), Halt> {
        self.run
            .with_journal(|j| j.append_reading(&reading))
            .map_err(|e| Halt::Fail(format!("cannot record the stop in the journal: {e}")))?;
        self.run.update(|v| {
            v.stops_done += 1;
            v.pace.stop_time += took;
            v.pace.stops_timed += 1;
        });
        // After the count: a scrape never sees more stops timed than done.
        self.run.observe_stop(took);
        let mut recorded = crate::convert::recorded_to_pb(&reading);
        if let Some(stop) = recorded.stop.as_mut() {
            stop.set_point_c = set_point_c;
        }
        recorded.run_eta_s = crate::convert::run_to_pb(&self.run.view()).eta_s;
        self.run.emit(pb::run_event::Kind::StopRecorded(recorded));
        Ok(())
    }

    /// The overdrive for a soak at `target` from the chamber's reading `now`, when the model
    /// `fitted` from this session's soak history allows one (see [`crate::overdrive`]); the
    /// plan is announced as an event, `learned` saying where the model came from.
    fn overdrive_plan(
        &mut self,
        thermal: &crate::settings::ThermalSettings,
        target: f64,
        now: &crate::hardware::ChamberReading,
        fitted: crate::overdrive::Fit,
        learned: &str,
    ) -> Option<crate::overdrive::Plan> {
        let limits = thermal.overdrive?;
        let band = if thermal.block_sensor {
            thermal.soak.block_band_c
        } else {
            thermal.soak.band_c
        };
        let model = fitted.model;
        let plan = crate::overdrive::plan(
            model,
            (now.air_c, now.block_or_air_c()),
            target,
            limits,
            band,
        )?;
        let brake = if plan.brake_s > 0.0 {
            format!(", {} C for {:.3} s", plan.brake_c, plan.brake_s)
        } else {
            String::new()
        };
        self.run.emit(pb::run_event::Kind::Soak(format!(
            "overdrive: {} C for {:.3} s{brake}, then {target} C (time constants learned \
             {learned}: air {:.3} s, block {:.3} s, +/-{:.1} %)",
            plan.command_c,
            plan.hold_s,
            model.tau_air_s,
            model.tau_block_s,
            100.0 * fitted.relative_u
        )));
        Some(plan)
    }

    /// Commands `target` C and waits for the soak (`[thermal]`); instrument faults suspend the
    /// run (the soak starts over once the chamber is back, without overdrive), a soak that does
    /// not settle within the limit fails it.
    ///
    /// With `[thermal] overdrive`, the chamber model is learned from this session's earlier
    /// soaks; without a model that fits them (the first soak), from this soak's own polls as
    /// soon as they pin it down ([`MID_SOAK_RELATIVE_U`]), and the rest of the soak is driven.
    fn soak(&mut self, target: f64) -> Result<(), Halt> {
        let Some(thermal) = self.settings.thermal.clone() else {
            return Err(Halt::Fail(
                "the run has set points but the daemon has no chamber ([instruments.chamber])"
                    .into(),
            ));
        };
        let soak = thermal.soak;
        let overdrive_on = thermal.overdrive.is_some();
        let earlier = overdrive_on
            .then(|| crate::overdrive::fit(&self.soak_history))
            .flatten();
        if overdrive_on && earlier.is_none() && !self.soak_history.is_empty() {
            self.run.emit(pb::run_event::Kind::Soak(format!(
                "overdrive: the chamber's history does not fit a first-order model yet; \
                 soaking at {target} C plainly until this soak's own polls do"
            )));
        }
        // The chamber is read for the plan only when there is a model to plan with.
        let plan = earlier.and_then(|fitted| {
            let now = self.hardware.read_chamber().ok()?;
            self.overdrive_plan(&thermal, target, &now, fitted, "from the earlier soaks")
        });
        // Learn from this soak's polls only when no earlier soak gave a model.
        let mut learn_mid_soak = overdrive_on && earlier.is_none();
        let mut overdriven = plan.is_some();
        let mut commanded = plan.map_or(target, |p| p.command_at(0.0, target));
        let mut write = self.command_chamber(commanded)?;
        // The plan's clock starts when the chamber took its first command.
        let mut drive = plan.map(|p| (p, write.at));
        self.run.emit(pb::run_event::Kind::Soak(format!(
            "set point {target} C commanded; soaking until the chamber is within +/-{} C{} for \
             {} s",
            soak.band_c,
            if thermal.block_sensor {
                format!(" and the block within +/-{} C", soak.block_band_c)
            } else {
                String::new()
            },
            soak.min.as_secs_f64()
        )));
        let mut tracker = crate::soak::SoakTracker::new(target, soak);
        let mut started = Instant::now();
        let mut was_in_band = false;
        // The step this soak follows, from the chamber's last reading (for the ETA's model).
        let step_c = self
            .hardware
            .last_chamber_reading()
            .map_or(0.0, |r| (target - r.block_or_air_c()).abs());
        self.run
            .update(|v| v.pace.soaking = Some((Instant::now(), step_c)));
        loop {
            // The overdrive's next command when it is due, written before the poll so that
            // the chamber gets it on time (half a write early: it lands mid-write).
            if let Some((plan, since)) = drive {
                let at_s = (since.elapsed() + write.took / 2).as_secs_f64();
                let wanted = plan.command_at(at_s, target);
                if wanted != commanded {
                    write = self.command_chamber(wanted)?;
                    tracing::debug!(
                        run = %self.run.id,
                        command_c = wanted,
                        at_s = (write.at - since).as_secs_f64(),
                        hold_s = plan.hold_s,
                        length_s = plan.length_s(),
                        write_s = write.took.as_secs_f64(),
                        "overdrive switch"
                    );
                    commanded = wanted;
                    let block_c = self
                        .hardware
                        .last_chamber_reading()
                        .map_or(f64::NAN, |r| r.block_or_air_c());
                    self.run
                        .emit(pb::run_event::Kind::Soak(if wanted == target {
                            drive = None;
                            format!(
                                "overdrive done: set point {target} C commanded; the block reads \
                             {block_c:.2} C"
                            )
                        } else {
                            format!(
                                "overdrive: braking at {wanted} C; the block reads {block_c:.2} C"
                            )
                        }));
                }
            }
            let asked = Instant::now();
            let reading = match self.hardware.read_chamber() {
                Ok(r) => r,
                Err(e) => {
                    self.suspend(e)?;
                    // The chamber was away: its soak starts over, without overdrive.
                    drive = None;
                    learn_mid_soak = false;
                    if commanded != target {
                        write = self.command_chamber(target)?;
                        commanded = target;
                    }
                    tracker = crate::soak::SoakTracker::new(target, soak);
                    started = Instant::now();
                    continue;
                }
            };
            // When the reading was taken: the middle of its exchange.
            let read_at = asked + asked.elapsed() / 2;

            if self.soak_history.len() >= SOAK_HISTORY_MAX {
                self.soak_history.drain(..SOAK_HISTORY_MAX / 2);
            }
            self.soak_history.push(crate::overdrive::Sample {
                t_s: (read_at - self.epoch).as_secs_f64(),
                air_c: reading.air_c,
                block_c: reading.block_or_air_c(),
                commanded_c: commanded,
            });
            if learn_mid_soak {
                let fitted = crate::overdrive::fit(&self.soak_history)
                    .filter(|f| f.relative_u <= MID_SOAK_RELATIVE_U);
                if let Some(fitted) = fitted {
                    learn_mid_soak = false;
                    // The chamber moves on while the plan is made and sent: plan from where
                    // the model says it will be when the first command lands.
                    let lands_in = (read_at.elapsed() + write.took / 2).as_secs_f64();
                    let (air_c, block_c) = fitted.model.respond(
                        (reading.air_c, reading.block_or_air_c()),
                        commanded,
                        lands_in,
                    );
                    let then = crate::hardware::ChamberReading {
                        air_c,
                        block_c: Some(block_c),
                        ..reading
                    };
                    if let Some(plan) =
                        self.overdrive_plan(&thermal, target, &then, fitted, "from this soak")
                    {
                        commanded = plan.command_at(0.0, target);
                        write = self.command_chamber(commanded)?;
                        drive = Some((plan, write.at));
                        overdriven = true;
                    }
                }
            }
            match tracker.observe(&reading, started.elapsed()) {
                crate::soak::SoakState::Settled => {
                    if commanded != target {
                        // Settled under the drive (the model was off): the target from now.
                        self.command_chamber(target)?;
                    }
                    let took = match self.run.view().pace.soaking {
                        Some((since, _)) => since.elapsed(),
                        None => started.elapsed(),
                    };
                    self.run.observe_soak(started.elapsed());
                    self.run.update(|v| {
                        v.pace.soaking = None;
                        v.pace.soaks.push(crate::eta::SoakSample {
                            step_c,
                            seconds: took.as_secs_f64(),
                            overdriven,
                        });
                    });
                    let eta_s = crate::convert::run_to_pb(&self.run.view()).eta_s;
                    self.run.emit(pb::run_event::Kind::Soak(format!(
                        "soaked at {target} C: the chamber reads {:.2} C{}; about {} to go",
                        reading.air_c,
                        reading
                            .block_c
                            .map(|b| format!(", the block {b:.2} C"))
                            .unwrap_or_default(),
                        crate::eta::duration_text(eta_s)
                    )));
                    return Ok(());
                }
                crate::soak::SoakState::TimedOut(reason) => return Err(Halt::Fail(reason)),
                crate::soak::SoakState::Soaking { in_band_for } => {
                    let in_band = in_band_for > Duration::ZERO || tracker.in_band(&reading);
                    if in_band != was_in_band {
                        self.run.emit(pb::run_event::Kind::Soak(format!(
                            "{} the band at {target} C: the chamber reads {:.2} C",
                            if in_band { "within" } else { "out of" },
                            reading.air_c
                        )));
                        was_in_band = in_band;
                    }
                }
            }
            // The next poll, or the overdrive's next switch when that comes sooner.
            let next_poll = Instant::now() + soak.poll;
            let next_switch = drive.and_then(|(plan, since)| {
                let elapsed = (since.elapsed() + write.took / 2).as_secs_f64();
                plan.next_switch_s(elapsed)
                    .map(|t| Instant::now() + Duration::from_secs_f64(t - elapsed))
            });
            // A poll that would still be reading when the switch is due waits for the switch.
            let read_took = read_at.duration_since(asked) * 2;
            let wake = match next_switch {
                Some(switch) if switch <= next_poll + read_took => switch,
                _ => next_poll,
            };
            self.sleep_until(wake)?;
        }
    }

    /// Commands the chamber's set point, through suspensions while it does not answer;
    /// returns when the chamber took it (the middle of the write that succeeded) and how long
    /// that write took.
    fn command_chamber(&mut self, celsius: f64) -> Result<ChamberWrite, Halt> {
        loop {
            let asked = Instant::now();
            match self.hardware.set_chamber_c(celsius) {
                Ok(()) => {
                    let took = asked.elapsed();
                    return Ok(ChamberWrite {
                        at: asked + took / 2,
                        took,
                    });
                }
                Err(e) => self.suspend(e)?,
            }
        }
    }

    /// The temperature a stop records: the block's (or the chamber air's) in a temperature run,
    /// where a chamber that does not answer suspends the run like any instrument; in another
    /// run with a chamber on the bench, the same when it answers, and none (logged) when not.
    fn stop_temperature_c(&self, stop: &Stop) -> Result<Option<f64>, StopError> {
        if self.hardware.chamber.is_none() {
            return Ok(None);
        }
        match self.hardware.read_chamber() {
            Ok(reading) => Ok(Some(reading.block_or_air_c())),
            Err(e) if self.set_points_c.iter().any(Option::is_some) => Err(e.into()),
            Err(e) => {
                tracing::warn!(
                    run = %self.run.id, mounting = %stop.mounting, pass = stop.pass,
                    position = stop.position, error = %e,
                    "the chamber did not answer: the stop is recorded without a temperature"
                );
                Ok(None)
            }
        }
    }

    fn finish(&mut self) -> Result<(), Halt> {
        let readings = self
            .run
            .with_journal(|j| j.readings())
            .map_err(|e| Halt::Fail(format!("cannot read the journal: {e}")))?
            .items;
        let meta = self.run.view().meta;
        let solver = meta.solver.clone();
        let result = match &self.check {
            Some(source) => {
                crate::results::check_run(&self.run.id, &readings, source, self.settings.g_mps2)
            }
            None => {
                let options = self
                    .settings
                    .thermal
                    .as_ref()
                    .map(|t| t.models)
                    .unwrap_or_default();
                crate::results::solve_journalled(
                    &meta,
                    &readings,
                    &solver,
                    self.settings.g_mps2,
                    &options,
                    &crate::results::solve_options(
                        &self.settings.tolerances,
                        crate::daemon::run_model(&meta),
                    ),
                )
            }
        }
        .map_err(|e| Halt::Fail(format!("the readings cannot be solved: {e}")))?;
        self.run
            .store_result(&result)
            .map_err(|e| Halt::Fail(format!("cannot store the result: {e}")))?;
        self.run.emit(pb::run_event::Kind::ResultReady(solver));
        self.run.update(|v| v.current = None);
        // The certificate is on disk before anyone hears of the completion: a client that
        // sees COMPLETED finds report.html, passport.txt and dcc.xml beside the result.
        let mut meta = self.run.view().meta;
        meta.state = RunState::Completed;
        self.run
            .with_journal(|j| {
                crate::results::store_certificate(j, &meta, &result, readings);
                Ok::<(), trical_journal::JournalError>(())
            })
            .ok();
        self.run.set_state(RunState::Completed, None);
        Ok(())
    }

    /// Takes one stop, waiting out instrument faults and re-measuring unstable stops.
    fn take_stop(&mut self, stop: &Stop) -> Result<Reading, Halt> {
        let mut unstable = 0;
        loop {
            match self.try_stop(stop) {
                Ok(reading) => return Ok(reading),
                Err(StopError::Halt(h)) => return Err(h),
                Err(StopError::Instrument(e)) => self.suspend(e)?,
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

    fn try_stop(&mut self, stop: &Stop) -> Result<Reading, StopError> {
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
        self.sleep(self.settings.settle)?;
        let before = self.hardware.read_angle_deg()?;
        // The events so far are committed (fsync, watchers) while the meters integrate.
        self.run.commit_events();
        let samples = self.hardware.measure(self.settings.samples_per_stop)?;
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
            time_utc: Some(crate::clock::now_utc()),
        })
    }

    /// Manual head: until the encoder reads within tolerance of `target_deg` and stays still
    /// for the stillness window. The operator is prompted only when the head is elsewhere.
    /// Within the window the encoder is read every poll interval, the last time as the window
    /// ends (not up to a poll interval later).
    fn await_head(&mut self, target_deg: f64) -> Result<(), StopError> {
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
                        self.settings.stillness_window.as_secs_f64()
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

    fn new_prompt(
        &mut self,
        kind: &str,
        text: String,
        mounting: Option<Mounting>,
        target_deg: f64,
    ) -> pb::Prompt {
        self.prompt_counter += 1;
        pb::Prompt {
            prompt_id: format!("{}-{}", self.run.events.last_seq() + 1, self.prompt_counter),
            kind: kind.to_string(),
            text,
            mounting: mounting.map(|m| m.to_string()).unwrap_or_default(),
            target_deg,
        }
    }

    fn open_prompt(&self, prompt: pb::Prompt) {
        self.run.update(|v| v.prompt = Some(prompt.clone()));
        self.run.set_state(RunState::AwaitingOperator, None);
        self.run.update(|v| v.prompt = Some(prompt.clone()));
        if let Some(hook) = &self.hook {
            hook.on_prompt(&prompt);
        }
        self.run.emit(pb::run_event::Kind::Prompt(prompt));
    }

    /// Asks the operator to mount the block as `mounting` (saying what it looks like, when a
    /// wrong mounting was seen) and waits for the answer.
    fn prompt_mount(&mut self, mounting: Mounting, seen: Option<Mounting>) -> Result<(), Halt> {
        let beta = self.settings.check_beta_deg;
        let (kind, text, target) = match (seen, &self.check) {
            (_, Some(source)) => (
                "mount_check",
                format!(
                    "Mount the block for the gravity check of run {}: as {mounting} ({}), then tilted by {beta} deg about its X axis; then accept",
                    source.run_id,
                    mounting.description()
                ),
                beta,
            ),
            (None, None) => (
                "mount",
                format!("Mount the block as {mounting} ({}), then accept", mounting.description()),
                0.0,
            ),
            (Some(actual), None) => (
                "wrong_mounting",
                format!(
                    "The block looks mounted as {actual} ({}), not {mounting}: remount it as {mounting} ({}), then accept",
                    actual.description(),
                    mounting.description()
                ),
                0.0,
            ),
        };
        let prompt = self.new_prompt(kind, text, Some(mounting), target);
        let id = prompt.prompt_id.clone();
        self.open_prompt(prompt);
        loop {
            match self.next_command(None)? {
                Some(Command::Respond {
                    prompt_id,
                    accept,
                    note,
                }) if prompt_id == id => {
                    if !accept {
                        return Err(Halt::Abort(format!(
                            "the operator cancelled the prompt {id}: {note}"
                        )));
                    }
                    self.run.emit(pb::run_event::Kind::PromptAnswered(format!(
                        "{id} accepted: {note}"
                    )));
                    self.run.set_state(RunState::Running, None);
                    return Ok(());
                }
                _ => {
                    if self.pause_requested {
                        return Err(Halt::Pause);
                    }
                }
            }
        }
    }

    /// Waits out an instrument fault: SUSPENDED, reconnect with back-off until the bench
    /// answers (then RUNNING again) or the suspend limit passes (then a failure).
    fn suspend(&mut self, error: InstrumentError) -> Result<(), Halt> {
        let reason = error.to_string();
        self.run.emit(pb::run_event::Kind::Fault(format!(
            "{reason}: suspended, reconnecting"
        )));
        self.run
            .set_state(RunState::Suspended, Some(reason.clone()));
        let started = Instant::now();
        let mut backoff = self.settings.backoff_initial;
        loop {
            self.sleep(backoff)?;
            match self.hardware.reconnect_all() {
                Ok(()) => {
                    self.run.emit(pb::run_event::Kind::Recovered(format!(
                        "the bench answers again after {reason}"
                    )));
                    self.run.set_state(RunState::Running, None);
                    return Ok(());
                }
                Err(e) => {
                    if started.elapsed() >= self.settings.suspend_limit {
                        return Err(Halt::Fail(format!(
                            "{e}; not recovered within the suspend limit of {:.0} s (first fault: {reason})",
                            self.settings.suspend_limit.as_secs_f64()
                        )));
                    }
                    tracing::warn!(run = %self.run.id, error = %e, "reconnect failed; retrying");
                }
            }
            backoff = (backoff * 2).min(self.settings.backoff_max);
        }
    }

    /// Sleeps for `duration`, handling commands as they come. The events emitted so far are
    /// committed meanwhile (as in every wait).
    fn sleep(&mut self, duration: Duration) -> Result<(), Halt> {
        self.sleep_until(Instant::now() + duration)
    }

    /// As [`Engine::sleep`], to `deadline` (the events' commit counts against it).
    fn sleep_until(&mut self, deadline: Instant) -> Result<(), Halt> {
        self.run.commit_events();
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            // Commands other than halts are not expected here: a response to a stale prompt.
            self.next_command(Some(deadline - now))?;
        }
    }

    /// The next command within `timeout` (forever when `None`), with pause, abort and shutdown
    /// turned into halts (a deferred pause only sets the flag).
    fn next_command(&mut self, timeout: Option<Duration>) -> Result<Option<Command>, Halt> {
        self.run.commit_events();
        let command = match timeout {
            Some(t) => match self.commands.recv_timeout(t) {
                Ok(c) => c,
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => return Err(Halt::Shutdown),
            },
            None => self.commands.recv().map_err(|_| Halt::Shutdown)?,
        };
        match command {
            Command::Pause { immediate: true } => Err(Halt::Pause),
            Command::Pause { immediate: false } => {
                self.pause_requested = true;
                Ok(None)
            }
            Command::Abort { reason } => Err(Halt::Abort(reason)),
            Command::Shutdown => Err(Halt::Shutdown),
            other => Ok(Some(other)),
        }
    }
}
