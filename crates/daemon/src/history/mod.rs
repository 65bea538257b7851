//! # history: every run the bench (and the lab) has made
//!
//! The run index (`trical-store`): rows from runs, reconciled with the journal at start-up and
//! kept current as runs change ([`index`]); the lab's shared PostgreSQL history, its outbox
//! replayed in order, and cross-bench reads ([`fleet`]); the flag between them ([`signal`]);
//! a unit's results as comparisons need them and the comparisons served ([`compare`]).
//!
//! Uses: [`crate::common`], [`crate::run`] (a run's view and its API form). Must not use the
//! API, operations or the bench.

pub mod compare;
pub mod fleet;
pub mod index;
pub mod signal;
