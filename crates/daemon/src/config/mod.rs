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

use std::collections::HashMap;
use std::fmt;
use std::net::SocketAddr;
use std::path::{Component, Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize, Serializer};
use trical_instruments::{
    AsciiChamber, AsciiChamberOptions, Dmm34401a, Dmm34401aOptions, FlowControl, Framing,
    NdReadout, NdReadoutOptions, NdStyle, PortSettings, Scanner34970a, Scanner34970aOptions,
    Smc100, Smc100Options, WatlowF4, WatlowOptions,
};
use trical_sim::config::{ReadoutKind, Voltmeters};
use trical_sim::{Role, SimConfig};
use trical_solver::{Mounting, TestPlan};

mod build;
mod error;
mod instruments;
mod log;
mod plan;
mod raw;
mod server;
mod sim;
mod source;
mod stand;
mod store;

pub use error::*;
pub use instruments::*;
pub use log::*;
pub use plan::*;
pub use server::*;
pub use sim::*;
pub use stand::*;
pub use store::*;

use build::*;
use raw::*;
use source::*;

/// The config file the daemon reads when none is given.
pub const DEFAULT_CONFIG_PATH: &str = "config/sim.toml";

/// The default listen address: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:50051";

/// Where `[metrics]` serves `/metrics` when it names no address: loopback, Prometheus's
/// registered default port range.
pub const DEFAULT_METRICS_LISTEN: &str = "127.0.0.1:9464";

/// Standard gravity, m/s^2: `[site]` when neither `g_mps2` nor `latitude_deg` is given.
pub const STANDARD_GRAVITY_MPS2: f64 = trical_solver::units::STANDARD_GRAVITY_MPS2;

/// The accepted range of local gravity, m/s^2 (Earth's surface is 9.76..9.84).
pub const G_RANGE_MPS2: std::ops::RangeInclusive<f64> = 9.7..=9.9;

/// The daemon's whole configuration, validated, with paths resolved and secrets read.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    /// The file it was read from, as given to [`Config::load`] (or the `origin`).
    pub origin: PathBuf,
    /// `[server]`.
    pub server: ServerConfig,
    /// `[bench]`.
    pub bench: BenchConfig,
    /// `[storage]`.
    pub storage: StorageConfig,
    /// `[store]`: the lab's shared database, when any.
    pub store: Option<StoreConfig>,
    /// `[site]`.
    pub site: SiteConfig,
    /// `[stand]`.
    pub stand: StandConfig,
    /// `[instruments]`.
    pub instruments: InstrumentsConfig,
    /// `[plan]`: the defaults of a run's plan.
    pub plan: PlanDefaults,
    /// `[faults]`.
    pub faults: FaultsConfig,
    /// `[sim]`: the in-process simulated bench, when present.
    pub sim: Option<SimSettings>,
    /// `[log]`.
    pub log: LogConfig,
    /// `[notify]`: the command run on events that need a person.
    pub notify: NotifyConfig,
    /// `[thermal]`: soak control of temperature runs.
    pub thermal: ThermalConfig,
    /// `[uncertainty]`: the bench's tolerances behind every result's type B uncertainty.
    pub uncertainty: UncertaintyConfig,
    /// `[lab]`: the laboratory its certificates name, and its instruments' calibrations.
    pub lab: crate::certify::LabConfig,
    /// `[metrics]`: the Prometheus endpoint, when the section is present (off without it).
    pub metrics: Option<MetricsConfig>,
}

impl Config {
    /// Reads, parses and validates a config file; tokens given by `token_env` are read from
    /// the process environment.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates config text; `origin` names the file in messages and relative
    /// paths are resolved against its directory.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Config, ConfigError> {
        Self::from_toml_str_with_env(text, origin, &|name| std::env::var(name).ok())
    }

    /// As [`Config::from_toml_str`], with `env` looking up `token_env` variables (tests use
    /// this instead of changing the process environment).
    pub fn from_toml_str_with_env(
        text: &str,
        origin: &Path,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Config, ConfigError> {
        let source = Source::new(origin, text);
        let raw: RawConfig = source.parse()?;
        let doc: toml::Table = toml::from_str(text).map_err(|e| source.parse_error(&e))?;
        build(&source, &doc, raw, env)
    }

    /// Local gravity, m/s^2.
    pub fn g_mps2(&self) -> f64 {
        self.site.g_mps2
    }

    /// True when the daemon must not start without `--insecure`: the listen address is not
    /// loopback and TLS or tokens are missing.
    pub fn requires_insecure_flag(&self) -> bool {
        !self.server.listen.ip().is_loopback()
            && (self.server.tls.is_none() || self.server.tokens.is_empty())
    }

    /// The directory of the config file (against which relative paths were resolved).
    pub fn config_dir(&self) -> PathBuf {
        config_dir(&self.origin)
    }

    /// True when `[sim]` is present: the daemon starts the simulated bench in-process.
    pub fn uses_sim(&self) -> bool {
        self.sim.is_some()
    }

    /// The configuration as JSON for `run.json`: every section, tokens reduced to their role
    /// and variable name (never the secret). A path that is not UTF-8 cannot be written
    /// as JSON: the snapshot is then `{"error": "..."}`.
    pub fn snapshot_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_else(|e| {
            serde_json::json!({ "error": format!("the configuration cannot be written as JSON: {e}") })
        })
    }
}
