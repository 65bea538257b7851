//! A temperature run's soaks: the chamber commanded (with the overdrive's plan when the
//! chamber model allows one), polled until air and block are in their bands.

use super::halt::{Halt, StopError};
use super::session::{ChamberWrite, Engine};
use std::time::{Duration, Instant};
use trical_proto::v1 as pb;
use trical_solver::Stop;

/// The most soak polls kept for the overdrive's model (the oldest go first).
pub(super) const SOAK_HISTORY_MAX: usize = 50_000;

/// How well a soak's own polls must pin the chamber model down (the larger relative standard
/// uncertainty of its two rates) before the overdrive drives the rest of that soak.
pub(super) const MID_SOAK_RELATIVE_U: f64 = 0.05;

impl Engine {
    /// The overdrive for a soak at `target` from the chamber's reading `now`, when the model
    /// `fitted` from this session's soak history allows one (see [`crate::run::overdrive`]); the
    /// plan is announced as an event, `learned` saying where the model came from.
    pub(super) fn overdrive_plan(
        &mut self,
        thermal: &crate::run::settings::ThermalSettings,
        target: f64,
        now: &crate::bench::hardware::ChamberReading,
        fitted: crate::run::overdrive::Fit,
        learned: &str,
    ) -> Option<crate::run::overdrive::Plan> {
        let limits = thermal.overdrive?;
        let band = if thermal.block_sensor {
            thermal.soak.block_band_c
        } else {
            thermal.soak.band_c
        };
        let model = fitted.model;
        let plan = crate::run::overdrive::plan(
            model,
            (now.air_c, now.block_or_air_c()),
            target,
            limits,
            band,
        )?;
        let bench_s = |wall_s: f64| self.settings.bench_s(wall_s);
        let brake = if plan.brake_s > 0.0 {
            format!(", {} C for {:.0} s", plan.brake_c, bench_s(plan.brake_s))
        } else {
            String::new()
        };
        self.run.emit(pb::run_event::Kind::Soak(format!(
            "overdrive: {} C for {:.0} s{brake}, then {target} C (time constants learned \
             {learned}: air {:.0} s, block {:.0} s, +/-{:.1} %)",
            plan.command_c,
            bench_s(plan.hold_s),
            bench_s(model.tau_air_s),
            bench_s(model.tau_block_s),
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
    pub(super) fn soak(&mut self, target: f64) -> Result<(), Halt> {
        let Some(thermal) = self.settings.thermal.clone() else {
            return Err(Halt::Fail(
                "the run has set points but the daemon has no chamber ([instruments.chamber])"
                    .into(),
            ));
        };
        let soak = thermal.soak;
        let overdrive_on = thermal.overdrive.is_some();
        let earlier = overdrive_on
            .then(|| crate::run::overdrive::fit(&self.soak_history))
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
        // Driven from its start (by a model from the earlier soaks): a soak that learned its
        // model from its own polls went plainly first, so is no guide to the driven ones.
        let overdriven = plan.is_some();
        let mut commanded = plan.map_or(target, |p| p.command_at(0.0, target));
        let mut write = self.command_chamber(commanded)?;
        // The plan's clock starts when the chamber took its first command.
        let mut drive = plan.map(|p| (p, write.at));
        self.run.emit(pb::run_event::Kind::Soak(format!(
            "set point {target} C commanded; soaking until the chamber is within +/-{} C{} for \
             {:.0} s",
            soak.band_c,
            if thermal.block_sensor {
                format!(" and the block within +/-{} C", soak.block_band_c)
            } else {
                String::new()
            },
            self.settings.bench_s(soak.min.as_secs_f64())
        )));
        let mut tracker = crate::run::soak::SoakTracker::new(target, soak);
        let mut rate_context = self.rate_context();
        let by_rate = rate_context.is_some();
        if let Some(context) = rate_context {
            tracker.set_rate_context(context);
        }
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
                    tracker = crate::run::soak::SoakTracker::new(target, soak);
                    if let Some(context) = rate_context {
                        tracker.set_rate_context(context);
                    }
                    started = Instant::now();
                    continue;
                }
            };
            // When the reading was taken: the middle of its exchange.
            let read_at = asked + asked.elapsed() / 2;

            if self.soak_history.len() >= SOAK_HISTORY_MAX {
                self.soak_history.drain(..SOAK_HISTORY_MAX / 2);
            }
            self.soak_history.push(crate::run::overdrive::Sample {
                t_s: (read_at - self.epoch).as_secs_f64(),
                air_c: reading.air_c,
                block_c: reading.block_or_air_c(),
                commanded_c: commanded,
            });
            if learn_mid_soak {
                let fitted = crate::run::overdrive::fit(&self.soak_history)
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
                    let then = crate::bench::hardware::ChamberReading {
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
                    }
                }
            }
            if rate_context.is_none() && soak.max_stop_change_c.is_some() {
                rate_context = self.rate_context();
                if let Some(context) = rate_context {
                    tracker.set_rate_context(context);
                    self.run.emit(pb::run_event::Kind::Soak(format!(
                        "soaking at {target} C until a stop of {} changes the block by at most \
                         {} C (the block's time constant learned: {:.0} s)",
                        crate::run::eta::duration_text(self.settings.bench_s(context.stop_s)),
                        soak.max_stop_change_c.unwrap_or_default(),
                        self.settings.bench_s(context.tau_block_s)
                    )));
                }
            }
            match tracker.observe(&reading, started.elapsed()) {
                crate::run::soak::SoakState::Settled => {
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
                        v.pace.soaks.push(crate::run::eta::SoakSample {
                            step_c,
                            seconds: took.as_secs_f64(),
                            overdriven,
                            by_rate,
                        });
                    });
                    let eta_s = crate::run::convert::run_to_pb(&self.run.view()).eta_s;
                    self.run.emit(pb::run_event::Kind::Soak(format!(
                        "soaked at {target} C: the chamber reads {:.2} C{}; about {} to go",
                        reading.air_c,
                        reading
                            .block_c
                            .map(|b| format!(", the block {b:.2} C"))
                            .unwrap_or_default(),
                        crate::run::eta::duration_text(self.settings.bench_s(eta_s))
                    )));
                    return Ok(());
                }
                crate::run::soak::SoakState::TimedOut(reason) => return Err(Halt::Fail(reason)),
                crate::run::soak::SoakState::Soaking { in_band_for } => {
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

    /// What the rate criterion of a soak needs (`[thermal] soak = "rate"`), once the chamber
    /// model learned from this session's soak history pins the block's time constant down
    /// ([`MID_SOAK_RELATIVE_U`]): the time a stop takes (this session's longest so far is not
    /// kept, so its mean, and before any stop the settling limit or the configured estimate,
    /// whichever is longer) and that time constant.
    pub(super) fn rate_context(&self) -> Option<crate::run::soak::RateContext> {
        self.settings.thermal.as_ref()?.soak.max_stop_change_c?;
        let fitted = crate::run::overdrive::fit(&self.soak_history)
            .filter(|f| f.relative_u <= MID_SOAK_RELATIVE_U)?;
        let pace = &self.run.view().pace;
        let stop_s = if pace.stops.count() > 0 {
            pace.stop_s()
        } else {
            self.settings
                .adaptive
                .as_ref()
                .map_or(0.0, |a| a.limit.as_secs_f64())
                .max(pace.stop_s())
        };
        Some(crate::run::soak::RateContext {
            stop_s,
            tau_block_s: fitted.model.tau_block_s,
        })
    }

    /// Commands the chamber's set point, through suspensions while it does not answer;
    /// returns when the chamber took it (the middle of the write that succeeded) and how long
    /// that write took.
    pub(super) fn command_chamber(&mut self, celsius: f64) -> Result<ChamberWrite, Halt> {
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
    pub(super) fn stop_temperature_c(&self, stop: &Stop) -> Result<Option<f64>, StopError> {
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
}
