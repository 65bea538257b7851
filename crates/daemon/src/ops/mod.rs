//! # ops: what the daemon tells the people and programs that watch it
//!
//! `/metrics` for Prometheus: counters and histograms fed by the runs' events, gauges read from
//! the bench at each scrape ([`metrics`]); the `[notify]` command run on the events that need a
//! person ([`notify`]); the data disk's free space ([`disk`]); the process's memory over a long
//! life ([`memory`]); the binaries' man pages for a package ([`manual`]).
//!
//! Uses: [`crate::common`], [`crate::config`], [`crate::bench`] (the instruments' state for the
//! gauges). Must not use runs, the history or the API: the active run is handed to
//! [`metrics::Metrics::render`], and what renders at a scrape is the caller's closure.

pub mod disk;
pub mod manual;
pub mod memory;
pub mod metrics;
pub mod notify;
