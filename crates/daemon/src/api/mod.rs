//! # api: the daemon as its clients see it
//!
//! The core, free of transport: the runs it knows, starting, steering, results ([`daemon`]);
//! the gRPC service over it ([`service`]) with bearer tokens and roles ([`auth`]) and
//! `WatchBench` samples ([`live`]), over-size requests refused as RESOURCE_EXHAUSTED
//! ([`request_size`]); the browser console, the same service over gRPC-Web beside the page
//! ([`web`]); and the daemon's start and stop: journal, core, gRPC server, console and
//! `/metrics` ([`server`]).
//!
//! Uses every room below it: [`crate::common`], [`crate::config`], [`crate::bench`],
//! [`crate::ops`], [`crate::run`], [`crate::history`]. Nothing below uses it.

pub mod auth;
pub mod daemon;
pub mod live;
pub mod request_size;
pub mod server;
pub mod service;
pub mod web;
