//! After the last stop of a pass: the pass's stops judged against each other
//! ([`trical_solver::pass_check`]), so that a stop out of family (a bumped fixture, a
//! mis-seated block) is named in a warning while the block is still mounted, not found in the
//! residuals after the solve. The check reads the pass back from the journal (what the solve
//! will use). The named stop is measured again on the operator's word (a `remeasure` prompt:
//! Accept measures it again, Cancel with a reason keeps it) or, unanswered within
//! `[plan] remeasure_wait_s`, by the engine itself, once per pass; the new reading goes to
//! `remeasured.csv` and replaces the first in the solve, and both outcomes are warnings that
//! the certificate lists among its deviations.

use trical_proto::v1 as pb;
use trical_solver::estimate::AnglePriors;
use trical_solver::pass_check::{out_of_family, OutOfFamily, PassStop};
use trical_solver::uncertainty::BenchTolerances;
use trical_solver::Reading;

use super::halt::Halt;
use super::session::Engine;
use std::time::Instant;
use trical_journal::RunState;

/// How a stop the pass check named is dealt with: the operator's word, or the engine's own
/// once nobody answered within `[plan] remeasure_wait_s`.
enum Decision {
    /// Measure it again; who decided, for the record.
    Remeasure(String),
    /// Keep the first reading; the operator's reason.
    Keep(String),
}

/// The start of the warning that says a stop was measured again after the pass check (the
/// certificate lists it among the deviations: [`crate::run::certify::deviations_in`]).
pub const REMEASURED_PREFIX: &str = "Re-measured after the pass check: ";
/// The start of the warning that says a stop the pass check named was kept, with the reason.
pub const KEPT_PREFIX: &str = "Kept after the pass check: ";

impl Engine {
    /// When the stop at `index` (just recorded) ends its pass, checks the pass; a stop out of
    /// family is named in a warning and, while the block is still mounted, measured again on
    /// the operator's word (or by itself, unanswered) or kept with the operator's reason. The
    /// re-measurement goes to `remeasured.csv` (the solve takes it in place of the first). Off
    /// with `[plan] pass_check_z = 0`, for check runs, and in a temperature run (its block
    /// drifts within a pass, by design of the rate soak, and the drift is not a harmonic of
    /// the angle: the check would name sound stops).
    pub(super) fn check_pass(&mut self, index: usize) -> Result<(), Halt> {
        let threshold = self.settings.pass_check_z;
        if threshold <= 0.0 || self.check.is_some() || self.set_points_c[index].is_some() {
            return Ok(());
        }
        let Some(range) = self.pass_of(index) else {
            return Ok(());
        };
        let readings = match self.run.with_journal(|j| j.readings()) {
            Ok(recovered) => recovered.items,
            Err(e) => {
                tracing::warn!(run = %self.run.id, error = %e, "the pass check cannot read the readings");
                return Ok(());
            }
        };
        let Some(pass) = readings.get(range.clone()) else {
            return Ok(());
        };
        let Some(found) = judge(pass, threshold, &self.settings.tolerances) else {
            return Ok(());
        };
        let first = pass[found.index].clone();
        let stop_index = range.start + found.index;
        let named = stop_name(&first);
        self.run.emit(pb::run_event::Kind::Warning(warning_text(
            &first, &found, threshold,
        )));
        match self.ask_remeasure(&first, &found, stop_index)? {
            Decision::Keep(reason) => {
                self.run.emit(pb::run_event::Kind::Warning(format!(
                    "{KEPT_PREFIX}{named}, {:.1} standard errors off its pass on channel {}: {reason}",
                    found.z.abs(),
                    CHANNELS[found.channel]
                )));
                Ok(())
            }
            Decision::Remeasure(by) => self.remeasure(stop_index, pass, &found, threshold, &by),
        }
    }

    /// Asks whether the named stop is measured again; unanswered within
    /// `[plan] remeasure_wait_s`, it is.
    fn ask_remeasure(
        &mut self,
        first: &Reading,
        found: &OutOfFamily,
        stop_index: usize,
    ) -> Result<Decision, Halt> {
        let wait = self.settings.remeasure_wait;
        if wait.is_zero() {
            return Ok(Decision::Remeasure(
                "by the engine ([plan] remeasure_wait_s = 0)".to_string(),
            ));
        }
        let stop = self.plan.stops[stop_index];
        let text = format!(
            "{} is {:.1} standard errors off its pass on channel {}: Accept to measure it again \
             (the block stays mounted as {}), or Cancel with a reason to keep it; unanswered in \
             {:.0} s, it is measured again",
            stop_name(first),
            found.z.abs(),
            CHANNELS[found.channel],
            stop.mounting,
            wait.as_secs_f64()
        );
        let prompt = self.new_prompt("remeasure", text, Some(stop.mounting), stop.phi_deg);
        let id = prompt.prompt_id.clone();
        self.open_prompt(prompt);
        let Some((accept, note)) = self.wait_for_answer(&id, Some(Instant::now() + wait))? else {
            self.run.update(|v| v.prompt = None);
            self.run.emit(pb::run_event::Kind::PromptAnswered(format!(
                "{id} unanswered in {:.0} s: measuring the stop again",
                wait.as_secs_f64()
            )));
            self.run.set_state(RunState::Running, None);
            return Ok(Decision::Remeasure(format!(
                "by the engine, unanswered in {:.0} s",
                wait.as_secs_f64()
            )));
        };
        let verb = if accept { "accepted" } else { "kept" };
        self.run.update(|v| v.prompt = None);
        self.run.emit(pb::run_event::Kind::PromptAnswered(format!(
            "{id} {verb}: {note}"
        )));
        self.run.set_state(RunState::Running, None);
        let note = if note.trim().is_empty() {
            "no reason given".to_string()
        } else {
            note
        };
        Ok(if accept {
            Decision::Remeasure(format!("on the operator's word ({note})"))
        } else {
            Decision::Keep(note)
        })
    }

    /// Measures the stop at `stop_index` again, journals it in `remeasured.csv` and says how
    /// its pass looks with it. Once: a re-measured stop still out of family is kept as
    /// re-measured, and the warning says so.
    fn remeasure(
        &mut self,
        stop_index: usize,
        pass: &[Reading],
        found: &OutOfFamily,
        threshold: f64,
        by: &str,
    ) -> Result<(), Halt> {
        let stop = self.plan.stops[stop_index];
        let started = crate::run::convert::stop_to_pb(&stop);
        self.current_stop = started.clone();
        self.run.update(|v| v.current = Some(stop));
        self.run.emit(pb::run_event::Kind::StopStarted(started));
        let again = self.take_stop(&stop)?;
        if let Err(e) = self
            .run
            .with_journal(|j| j.append_remeasured(stop_index + 1, &again))
        {
            self.run
                .set_journal_fault(crate::run::handle::host_fault_reason(&e));
            return Ok(());
        }
        let mut with_it = pass.to_vec();
        with_it[found.index] = again.clone();
        let now = match judge(&with_it, threshold, &self.settings.tolerances) {
            Some(still) if still.index == found.index => format!(
                "still {:.1} standard errors off on channel {} (was {:.1}): the re-measured \
                 reading is kept; check the block and its fixture",
                still.z.abs(),
                CHANNELS[still.channel],
                found.z.abs()
            ),
            _ => format!(
                "now within its pass's family (was {:.1} standard errors off on channel {})",
                found.z.abs(),
                CHANNELS[found.channel]
            ),
        };
        self.run.emit(pb::run_event::Kind::Warning(format!(
            "{REMEASURED_PREFIX}{} {by}: {now}; the new reading replaces the first in the \
             solve (remeasured.csv), both are journalled",
            stop_name(&again)
        )));
        Ok(())
    }
}

impl Engine {
    /// At the start of a session: when the last recorded stop (`last`) ended a pass whose
    /// check was never answered (the run paused, or the daemon stopped, while it asked), the
    /// pass is checked again, so that a stop out of family is not kept without a word. A pass
    /// is answered when `remeasured.csv` holds one of its stops or a warning after its last
    /// stop says it was measured again or kept.
    pub(super) fn recheck_unanswered_pass(&mut self, last: usize) -> Result<(), Halt> {
        let Some(range) = self.pass_of(last) else {
            return Ok(());
        };
        let remeasured = self
            .run
            .with_journal(|j| j.remeasured())
            .map(|r| r.items)
            .unwrap_or_default();
        if remeasured
            .iter()
            .any(|(stop, _)| range.contains(&(stop - 1)))
        {
            return Ok(());
        }
        let events = self
            .run
            .with_journal(|j| j.events())
            .map(|r| r.items)
            .unwrap_or_default();
        let after_last_stop = events
            .iter()
            .rposition(|e| e["kind"].get("StopRecorded").is_some())
            .map_or(&events[..], |i| &events[i + 1..]);
        let answered = after_last_stop.iter().any(|e| {
            e["kind"]["Warning"]
                .as_str()
                .is_some_and(|t| t.starts_with(REMEASURED_PREFIX) || t.starts_with(KEPT_PREFIX))
        });
        if answered {
            return Ok(());
        }
        self.check_pass(last)
    }

    /// The plan indices of the pass whose last stop is `index`; none when `index` is not the
    /// last stop of its pass (the pass is a contiguous run of one mounting, pass number and
    /// set point).
    fn pass_of(&self, index: usize) -> Option<std::ops::Range<usize>> {
        let stops = &self.plan.stops;
        let same = |i: usize| {
            stops[i].mounting == stops[index].mounting
                && stops[i].pass == stops[index].pass
                && self.set_points_c[i] == self.set_points_c[index]
        };
        if index + 1 < stops.len() && same(index + 1) {
            return None;
        }
        let mut start = index;
        while start > 0 && same(start - 1) {
            start -= 1;
        }
        Some(start..index + 1)
    }
}

/// The channels' names, by index.
const CHANNELS: [&str; 3] = ["x", "y", "z"];

/// The pass's stop out of family beyond `threshold`, if any (none when a stop has no
/// standard deviation); each angle known as well as `tolerances` say.
fn judge(pass: &[Reading], threshold: f64, tolerances: &BenchTolerances) -> Option<OutOfFamily> {
    let angles = AnglePriors::from_tolerances(tolerances);
    let stops: Option<Vec<PassStop>> = pass.iter().map(|r| pass_stop(r, &angles)).collect();
    stops.and_then(|stops| out_of_family(&stops, threshold))
}

/// "M1 pass 2 pos 5 (phi 180 deg)".
fn stop_name(r: &Reading) -> String {
    format!(
        "{} pass {} pos {} (phi {} deg)",
        r.mounting, r.pass, r.position, r.phi_set_deg
    )
}

/// A recorded stop as the check needs it; none without a standard deviation.
fn pass_stop(r: &Reading, angles: &AnglePriors) -> Option<PassStop> {
    let std_v = r.std_v?;
    let n = f64::from(r.n_samples.max(1));
    let angle_sigma_arcsec = angles.sigma_arcsec(r.phi_read_deg.is_some());
    Some(PassStop {
        phi_deg: r.phi_read_deg.unwrap_or(r.phi_set_deg),
        u_v: r.u_v,
        se_v: std_v.map(|s| s / n.sqrt()),
        angle_sigma_rad: (angle_sigma_arcsec / 3600.0).to_radians(),
    })
}

/// "M1 pass 2 pos 5 (phi 180 deg): channel y is 62.3 of its standard errors (1.98e-5 V) off
/// its pass's fit (threshold 10) ...".
fn warning_text(r: &Reading, found: &OutOfFamily, threshold: f64) -> String {
    format!(
        "{}: channel {} is {:.1} of its standard errors ({:.2e} V) off its pass's fit (the \
         pass check's threshold is {threshold}): a bumped fixture or a mis-seated block? Check \
         the mounting while the block is on the head; the stop is measured again or kept",
        stop_name(r),
        CHANNELS[found.channel],
        found.z.abs(),
        found.residual_v
    )
}
