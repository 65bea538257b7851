//! The daemon's configuration: one TOML file (`config/sim.toml` by default), parsed strictly
//! and validated before anything starts.
//!
//! [`Config::load`] reads a file; [`Config::from_toml_str`] parses text and resolves relative
//! paths against the directory of `origin`. Every table refuses unknown keys. A bad file is
//! refused with a [`ConfigError`] whose message starts with the file and the line (and, for
//! parse errors, the column) and names the field and what was expected:
//!
//! ```text
//! config/lab.toml:12:1: unknown field `nplcc`, expected one of `voltmeter_mode`, `nplc`, ... (at instruments.nplcc)
//! config/lab.toml:7: [instruments] voltmeter_mode = "scanner" needs [instruments.scanner]
//! ```
//!
//! ## Sections
//!
//! ```toml
//! [server]                  # all optional
//! listen = "127.0.0.1:50051"
//! tls_cert = "tls/cert.pem" # both or neither; relative to this file
//! tls_key = "tls/key.pem"
//! [[server.tokens]]
//! role = "operator"         # or "viewer" (read and watch only)
//! token_env = "TRICAL_OPERATOR_TOKEN"   # or token = "..." (inline)
//!
//! [bench]
//! id = "bench-a"            # this bench's name in a lab's shared history; default "local"
//!
//! [storage]
//! data_dir = "data"         # relative to this file; holds runs/ and index.sqlite3
//!
//! [store]                   # optional: the lab's shared history on PostgreSQL
//! url = "postgres://trical@db.lab:5432/trical"   # PostgreSQL's connection options
//! password_env = "TRICAL_PG_PASSWORD"            # the password from this variable, if any
//! ca_cert = "tls/lab-db-ca.pem"                  # with sslmode=require in url: trust this CA
//! connect_timeout_s = 3.0
//!
//! [site]                    # g_mps2, or latitude_deg (+ height_m); neither: 9.80665
//! latitude_deg = 50.45
//! height_m = 180.0
//!
//! [stand]
//! kind = "manual"           # or "motorised" (needs [instruments.stage])
//! angle_tolerance_arcsec = 30.0
//! stillness_window_s = 1.0
//! stillness_tolerance_arcsec = 5.0
//!
//! [instruments]
//! voltmeter_mode = "three-dmm"   # dmm_x, dmm_y, dmm_z; or "scanner" (scanner)
//! nplc = 1.0
//! samples_per_stop = 5
//! dmm_x = { port = "/dev/ttyUSB0", settings = { baud = 9600, framing = "7E2", flow = "dtr-dsr" } }
//! dmm_y = { port = "/dev/ttyUSB1" }       # settings: the driver's defaults
//! dmm_z = { port = "/dev/ttyUSB2", options = { range_v = 10.0 } }
//! readout = { port = "/dev/ttyUSB3", style = "nd28x" }
//! # scanner = { port = "...", options = { channels = [101, 102, 103] } }
//! # stage = { port = "...", options = { address = 1 } }
//!
//! [plan]      # defaults of a run's plan
//! [faults]    # retries, back-off, suspension limit
//! [sim]       # present: start the simulated bench in-process; ports "sim:<role>"
//! config = "sim-bench.toml"
//! time_scale = 0.01
//! [log]
//! format = "human"          # or "json"
//! level = "info"
//! ```
//!
//! `settings` may give only some keys (e.g. `settings = { timeout_ms = 2000 }`): the others
//! are the driver's defaults ([`trical_instruments::Dmm34401a::default_settings`], ...).
//!
//! ## Code map
//!
//! This file holds [`Config`] and its loading; each section's resolved types and their checks
//! are in a file of their own (`server.rs`, `store.rs`, `stand.rs`, `instruments.rs`,
//! `plan.rs`, `sim.rs`, `log.rs`), the tables as written in `raw.rs`, their assembly in
//! `build.rs`, the errors in `error.rs`, and the source text's key locations (for `file:line`
//! in every error) in `source.rs`.
//!
//! ## Secrets
//!
//! Tokens are held in [`ApiToken`], whose `Debug` shows only the role; they are absent from
//! [`Config::snapshot_json`] (which goes into `run.json`) and from every error message.

mod defaults;
mod error;
mod instrument_checks;
mod instruments;
mod load;
mod log;
mod paths;
mod plan;
mod prelude;
mod raw;
mod server;
mod sim;
mod source;
mod stand;
mod store;

pub use defaults::*;
pub use error::*;
pub use instruments::*;
pub use load::Config;
pub use log::*;
pub use plan::*;
pub use server::*;
pub use sim::*;
pub use stand::*;
pub use store::*;
