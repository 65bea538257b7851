//! # bench: the instruments as the daemon drives them
//!
//! One actor thread per instrument owning its driver ([`actor`]); the bench as the engine sees
//! it: measure, read the angle, move the stage, command the chamber ([`hardware`]); the
//! operator's hands for prompts ([`operator`]); from the configuration to these parts, with the
//! simulated bench when `[sim]` asks for one ([`wiring`]); and `tricald check` ([`check`]).
//!
//! Uses: [`crate::common`], [`crate::config`]. Must not use runs, the history, operations or
//! the API: the bench knows nothing of what a run is.

pub mod actor;
pub mod check;
pub mod hardware;
pub mod operator;
pub mod wiring;
