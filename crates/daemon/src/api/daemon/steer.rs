//! Steering a run: answering its prompt, pause, abort and resume.

use super::registry::Daemon;
use crate::common::error::invalid;
use crate::common::ApiError;
use crate::run::handle::Command;
use trical_journal::RunState;
use trical_proto::v1 as pb;

impl Daemon {
    pub(super) fn command(&self, id: &str, command: Command) -> Result<pb::Run, ApiError> {
        let run = self.run(id)?;
        if !run.send(command) {
            return Err(ApiError::FailedPrecondition(format!(
                "run {id} is {:?}: nothing is working on it",
                run.state()
            )));
        }
        Ok(self.run_pb(&run))
    }

    /// Answers the open prompt of a run.
    pub fn respond(
        &self,
        id: &str,
        prompt_id: &str,
        accept: bool,
        note: &str,
    ) -> Result<pb::Run, ApiError> {
        crate::common::limits::check_text(
            "prompt_id",
            prompt_id,
            crate::common::limits::MAX_NAME_CHARS,
            false,
        )?;
        crate::common::limits::check_text(
            "note",
            note,
            crate::common::limits::MAX_NOTE_CHARS,
            true,
        )?;
        let run = self.run(id)?;
        let open_prompt = run.view().prompt;
        if !accept
            && note.trim().is_empty()
            && open_prompt
                .as_ref()
                .is_some_and(|p| p.prompt_id == prompt_id && p.kind == "remeasure")
        {
            return Err(invalid(
                "note",
                "keeping a stop the pass check named out of family needs a reason (the \
                 certificate lists it among its deviations)"
                    .to_string(),
            ));
        }
        let open = open_prompt.map(|p| p.prompt_id);
        if open.as_deref() != Some(prompt_id) {
            return Err(match open {
                Some(open) => invalid(
                    "prompt_id",
                    format!("{prompt_id:?} is not the open prompt (that is {open:?})"),
                ),
                None => ApiError::FailedPrecondition(format!("run {id} has no open prompt")),
            });
        }
        self.command(
            id,
            Command::Respond {
                prompt_id: prompt_id.to_string(),
                accept,
                note: note.to_string(),
            },
        )
    }

    /// Pauses a run.
    pub fn pause(&self, id: &str, immediate: bool) -> Result<pb::Run, ApiError> {
        self.command(id, Command::Pause { immediate })
    }

    /// Aborts a run (a paused one directly).
    pub fn abort(&self, id: &str, reason: &str) -> Result<pb::Run, ApiError> {
        crate::common::limits::check_text(
            "reason",
            reason,
            crate::common::limits::MAX_NOTE_CHARS,
            true,
        )?;
        let run = self.run(id)?;
        let reason = if reason.trim().is_empty() {
            "aborted by a client".to_string()
        } else {
            reason.to_string()
        };
        if run.send(Command::Abort {
            reason: reason.clone(),
        }) {
            return Ok(self.run_pb(&run));
        }
        if run.state().is_terminal() {
            return Err(ApiError::FailedPrecondition(format!(
                "run {id} has already ended ({:?})",
                run.state()
            )));
        }
        run.set_state(RunState::Aborted, Some(reason));
        run.flush_events();
        Ok(self.run_pb(&run))
    }

    /// Resumes a paused run at its first unrecorded stop.
    pub fn resume(&self, id: &str) -> Result<pb::Run, ApiError> {
        let run = self.run(id)?;
        if run.state() == RunState::Suspended && run.journal_fault().is_some() && run.has_engine() {
            // Suspended for its data disk: the engine retries the journal now.
            run.send(Command::Retry);
            return Ok(self.run_pb(&run));
        }
        if run.state() != RunState::Paused {
            return Err(ApiError::FailedPrecondition(format!(
                "run {id} is {:?}; only a paused run can be resumed",
                run.state()
            )));
        }
        if let Some(active) = self.active_run() {
            return Err(ApiError::FailedPrecondition(format!(
                "run {} is active: pause or abort it first",
                active.id
            )));
        }
        // A paused run's engine thread is ending or gone.
        run.join();
        self.spawn_engine(&run)?;
        Ok(self.run_pb(&run))
    }
}
