//! The operator's prompts: opened, shown to the hook and the watchers, answered.

use super::halt::Halt;
use super::session::Engine;
use crate::run::handle::Command;
use std::time::Instant;
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::Mounting;

impl Engine {
    pub(super) fn new_prompt(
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

    pub(super) fn open_prompt(&self, prompt: pb::Prompt) {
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
    pub(super) fn prompt_mount(
        &mut self,
        mounting: Mounting,
        seen: Option<Mounting>,
    ) -> Result<(), Halt> {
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
        let Some((accept, note)) = self.wait_for_answer(&id, None)? else {
            unreachable!("no deadline");
        };
        if !accept {
            return Err(Halt::Abort(format!(
                "the operator cancelled the prompt {id}: {note}"
            )));
        }
        self.run.emit(pb::run_event::Kind::PromptAnswered(format!(
            "{id} accepted: {note}"
        )));
        self.run.set_state(RunState::Running, None);
        Ok(())
    }

    /// Waits for the answer to prompt `id` (accepted, and the note) until `deadline` (none:
    /// forever); `None` once the deadline passed. A deferred pause asked for meanwhile is a
    /// [`Halt::Pause`].
    pub(super) fn wait_for_answer(
        &mut self,
        id: &str,
        deadline: Option<Instant>,
    ) -> Result<Option<(bool, String)>, Halt> {
        loop {
            let timeout = match deadline {
                Some(deadline) => match deadline.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => Some(left),
                    _ => return Ok(None),
                },
                None => None,
            };
            match self.next_command(timeout)? {
                Some(Command::Respond {
                    prompt_id,
                    accept,
                    note,
                }) if prompt_id == id => return Ok(Some((accept, note))),
                _ => {
                    if self.pause_requested {
                        return Err(Halt::Pause);
                    }
                }
            }
        }
    }
}
