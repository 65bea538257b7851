//! # tricald
//!
//! The trical daemon: it runs the calibration test on the bench's instruments, journals every
//! stop crash-safely, solves the result, and serves runs, live events and results over gRPC
//! (`trical.v1.Bench`, with health and reflection alongside).
//!
//! The daemon is six rooms over a shared vocabulary; imports run one way, from a room to the
//! rooms below it (`cargo run -p trical-imports` checks it, and a test keeps it so):
//!
//! | room | holds | may use |
//! |---|---|---|
//! | [`api`] | the core (runs started, steered, listed, solved), the gRPC service, auth, start-up | every room below |
//! | [`history`] | the run index and the lab's shared database | run, common |
//! | [`run`] | a run: handle, events, engine, soak, overdrive, ETA, results, certificate | ops, bench, config, common |
//! | [`ops`] | `/metrics` and `[notify]` | bench, config, common |
//! | [`bench`] | instrument actors, the hardware the engine sees, the operator's hooks, `tricald check` | config, common |
//! | [`config`] | the configuration file, parsed strictly | common |
//! | [`common`] | `ApiError`, UTC time stamps, the client-input limits, `lock` | nothing of the daemon |
//!
//! The binary (`main.rs`) is thin: arguments, logging, then [`api::server`].

pub mod api;
pub mod bench;
pub mod common;
pub mod config;
pub mod history;
pub mod ops;
pub mod run;
