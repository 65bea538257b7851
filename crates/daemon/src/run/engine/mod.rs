//! # The run engine
//!
//! One thread per engine session works through a run's plan from its first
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
//! watchers see them: [`crate::run::events`]), and the session's last act is to wait for the last
//! commit. A stop counts as recorded only once its readings.csv row is fsynced, which the
//! engine does wait for, before it emits `StopRecorded`.
//!
//! The gravity signature: the first two stops of each mounting are held back until the channel
//! along the shaft is seen to stay flat between them; if another channel is the flat one, the
//! block is in another mounting, the operator is told which, and the mounting starts again.

//!
//! | file | job |
//! |---|---|
//! | `session.rs` | the [`Engine`] of one session: its start, its end, the result it stores |
//! | `walk.rs` | the plan's walk: stop after stop, the gravity signature, recording |
//! | `stop.rs` | one stop: the head to its angle, stillness, the three channels measured and checked |
//! | `settle.rs` | adaptive settling: readings until the approach is settled, then to the target standard error |
//! | `approach.rs` | a stop's approach decimated into points and published live with the detector's judgement |
//! | `pass_check.rs` | after each pass, a stop out of family in its pass named, then measured again or kept |
//! | `floor.rs` | a temperature run's stop target: no finer than the noise its temperature already carries |
//! | `thermal.rs` | a temperature run's soaks, with the overdrive's drive-and-brake plans |
//! | `prompts.rs` | the operator's prompts (mount, turn; `remeasure` is the pass check's) |
//! | `waiting.rs` | waiting: faults suspended and retried, sleeps and commands honoured |
//! | `halt.rs` | why a session or an attempt at a stop ends early |

mod approach;
mod floor;
mod halt;
mod pass_check;
mod prompts;
mod session;
mod settle;
mod stop;
mod thermal;
mod waiting;
mod walk;

pub use halt::Halt;
pub use pass_check::{KEPT_PREFIX, REMEASURED_PREFIX};
pub use session::Engine;
pub use stop::angle_distance_deg;
