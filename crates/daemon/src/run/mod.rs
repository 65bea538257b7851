//! # run: one calibration run, from its plan to its certificate
//!
//! A run as the daemon holds it: journal, event log, view ([`view`]) and command channel
//! ([`handle`]); its
//! numbered, group-committed events with live watchers ([`events`]); the live-only approach
//! of each stop as it settles ([`approach`]); the engine that works
//! through its plan ([`engine`]) with its settings ([`settings`]), the soak of a temperature
//! step ([`soak`]) and its acceleration ([`overdrive`]); the ETA ([`eta`]) and its stops' pace ([`stop_pace`]); the result solved
//! from the journalled readings ([`results`]); the certificate's laboratory, customer, approvals
//! and id ([`certify`]); the run's types as API messages ([`convert`]).
//!
//! Uses: [`crate::common`], [`crate::config`], [`crate::bench`], [`crate::ops`] (the metrics
//! and notifications its events feed). Must not use the history or the API: the run index is
//! told of changes through [`handle::IndexUpdates`], and the engine knows nothing of gRPC
//! transport, tokens or the console.

pub mod approach;
pub mod certify;
pub mod convert;
pub mod engine;
pub mod eta;
pub mod events;
pub mod handle;
pub mod overdrive;
pub mod results;
pub mod settings;
pub mod soak;
pub mod stop_pace;
pub mod view;
