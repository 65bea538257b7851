//! Hooks called when the engine opens a prompt. With a simulated bench nobody can turn its
//! head by hand, so [`SimOperator`] plays the operator's hands: it turns the simulated head to
//! an announced angle and puts the block in the asked-for mounting. Answering mounting prompts
//! stays with the client, as at a real bench.

use std::sync::Arc;

use trical_proto::v1 as pb;
use trical_sim::RunningBench;
use trical_solver::Mounting;

/// Something that acts when a prompt opens.
pub trait PromptHook: Send + Sync {
    /// Called as the prompt is announced.
    fn on_prompt(&self, prompt: &pb::Prompt);
}

/// The simulated bench's operator hands.
pub struct SimOperator {
    bench: Arc<RunningBench>,
}

impl SimOperator {
    /// Hands on `bench`.
    pub fn new(bench: Arc<RunningBench>) -> Self {
        SimOperator { bench }
    }
}

impl PromptHook for SimOperator {
    fn on_prompt(&self, prompt: &pb::Prompt) {
        match prompt.kind.as_str() {
            "turn" => {
                if let Err(e) = self.bench.announce_target(prompt.target_deg) {
                    tracing::warn!(error = %e, "the simulated operator cannot turn the head");
                }
            }
            "mount_check" => {
                if let Err(e) = self.bench.set_check_attitude(prompt.target_deg) {
                    tracing::warn!(error = %e, "the simulated operator cannot tilt the block");
                }
            }
            "mount" | "wrong_mounting" => match prompt.mounting.parse::<Mounting>() {
                Ok(m) => self.bench.set_mounting(m),
                Err(e) => tracing::warn!(error = %e, "the simulated operator cannot remount"),
            },
            _ => {}
        }
    }
}
