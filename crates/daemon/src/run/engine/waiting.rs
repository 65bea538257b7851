//! Waiting as the engine does it: an instrument fault suspends the run and is retried with
//! back-off; every sleep honours the run's commands.

use super::halt::Halt;
use super::session::Engine;
use crate::run::handle::Command;
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};
use trical_instruments::Error as InstrumentError;
use trical_journal::RunState;
use trical_proto::v1 as pb;

impl Engine {
    /// Waits out an instrument fault: SUSPENDED, reconnect with back-off until the bench
    /// answers (then RUNNING again) or the suspend limit passes (then a failure).
    pub(super) fn suspend(&mut self, error: InstrumentError) -> Result<(), Halt> {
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

    /// Waits out a fault of the bench's own computer (a write of the data disk failed,
    /// `reason` names the file and the OS error): SUSPENDED, the files retried with the fault
    /// back-off (at once on `Resume`) until they take the writes (then RUNNING again) or the
    /// suspend limit passes (then a failure). Returns the stops the journal holds, from which
    /// the walk goes on: a stop whose row was lost is taken again.
    pub(super) fn wait_out_journal(&mut self, reason: String) -> Result<usize, Halt> {
        self.waiting_out_journal = true;
        let waited = self.wait_out_journal_inner(reason);
        self.waiting_out_journal = false;
        waited
    }

    fn wait_out_journal_inner(&mut self, reason: String) -> Result<usize, Halt> {
        tracing::warn!(run = %self.run.id, %reason, "suspending: the data disk does not take writes");
        self.run.emit(pb::run_event::Kind::Fault(format!(
            "{reason}: suspended, retrying the journal"
        )));
        self.run
            .set_state(RunState::Suspended, Some(reason.clone()));
        let started = Instant::now();
        let mut backoff = self.settings.backoff_initial;
        loop {
            let deadline = Instant::now() + backoff;
            while Instant::now() < deadline {
                if let Some(Command::Retry) = self.next_command(Some(deadline - Instant::now()))? {
                    break;
                }
            }
            match self.run.retry_journal() {
                Ok(()) => break,
                Err(e) => {
                    if started.elapsed() >= self.settings.suspend_limit {
                        return Err(Halt::Fail(format!(
                            "{e}; the data disk did not take writes within the suspend limit of {:.0} s (first fault: {reason})",
                            self.settings.suspend_limit.as_secs_f64()
                        )));
                    }
                    tracing::warn!(run = %self.run.id, error = %e, "the journal still cannot be written; retrying");
                }
            }
            backoff = (backoff * 2).min(self.settings.backoff_max);
        }
        // The files as the disk holds them now: the stops recorded are the rows read back.
        let rows = self
            .run
            .with_journal(|j| j.readings())
            .map_err(|e| Halt::Fail(format!("cannot read the journal back: {e}")))?
            .items
            .len();
        self.run.update(|v| v.stops_done = rows);
        self.run.emit(pb::run_event::Kind::Recovered(format!(
            "the data disk takes writes again after {reason}"
        )));
        self.run.set_state(RunState::Running, None);
        Ok(rows)
    }

    /// Sleeps for `duration`, handling commands as they come. The events emitted so far are
    /// committed meanwhile (as in every wait).
    pub(super) fn sleep(&mut self, duration: Duration) -> Result<(), Halt> {
        self.sleep_until(Instant::now() + duration)
    }

    /// As [`Engine::sleep`], to `deadline` (the events' commit counts against it).
    pub(super) fn sleep_until(&mut self, deadline: Instant) -> Result<(), Halt> {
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
    pub(super) fn next_command(
        &mut self,
        timeout: Option<Duration>,
    ) -> Result<Option<Command>, Halt> {
        if !self.waiting_out_journal && self.run.journal_fault().is_some() {
            return Err(Halt::Journal);
        }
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
