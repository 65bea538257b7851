//! [`Config`]: the whole configuration, read, parsed and validated; and its assembly from the
//! raw tables ([`build`]): every section checked, paths resolved.

use super::error::ConfigError;
use super::instrument_checks::build_instruments;
use super::instruments::InstrumentsConfig;
use super::log::{check_log, LogConfig};
use super::paths::{config_dir, resolve};
use super::plan::{
    check_faults, check_notify, check_plan, check_thermal, check_uncertainty, FaultsConfig,
    NotifyConfig, PlanDefaults, ThermalConfig, UncertaintyConfig,
};
use super::prelude::*;
use super::raw::RawConfig;
use super::server::{
    build_metrics, build_server, build_web, MetricsConfig, ServerConfig, WebConfig,
};
use super::sim::{build_sim, SimSettings};
use super::source::Source;
use super::stand::{build_site, check_stand, SiteConfig, StandConfig};
use super::store::{
    build_store, check_bench, BenchConfig, StorageConfig, StoreConfig, DEFAULT_LOW_SPACE_WARNING_MB,
};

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
    pub lab: trical_report::Laboratory,
    /// `[metrics]`: the Prometheus endpoint, when the section is present (off without it).
    pub metrics: Option<MetricsConfig>,
    /// `[web]`: the browser console, when the section is present (off without it).
    pub web: Option<WebConfig>,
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

    /// True when the daemon must not start without `--insecure`: the gRPC or the console's
    /// address is not loopback and TLS or tokens are missing.
    pub fn requires_insecure_flag(&self) -> bool {
        let beyond_loopback = !self.server.listen.ip().is_loopback()
            || self
                .web
                .as_ref()
                .is_some_and(|w| !w.listen.ip().is_loopback());
        beyond_loopback && (self.server.tls.is_none() || self.server.tokens.is_empty())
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

pub(super) fn build(
    src: &Source<'_>,
    doc: &toml::Table,
    raw: RawConfig,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Config, ConfigError> {
    let dir = config_dir(src.path);
    let server = build_server(src, &dir, raw.server, env)?;
    let storage = StorageConfig {
        data_dir: resolve(&dir, &raw.storage.data_dir.unwrap_or_else(|| "data".into())),
        low_space_warning_mb: match raw.storage.low_space_warning_mb {
            Some(mb) if !(mb.is_finite() && mb >= 0.0) => {
                return Err(src.invalid(
                    "storage.low_space_warning_mb",
                    format!(
                    "[storage] low_space_warning_mb = {mb} must be zero or a positive number of MB"
                ),
                ))
            }
            Some(mb) => mb,
            None => DEFAULT_LOW_SPACE_WARNING_MB,
        },
    };
    let site = build_site(src, raw.site)?;
    check_bench(src, &raw.bench)?;
    let store = match raw.store {
        Some(store) => Some(build_store(src, &dir, store, env)?),
        None => None,
    };
    check_stand(src, &raw.stand)?;
    let sim = match raw.sim {
        Some(raw_sim) => Some(build_sim(src, &dir, raw_sim)?),
        None => None,
    };
    let instruments = build_instruments(src, doc, raw.instruments, &raw.stand, sim.as_ref())?;
    check_plan(src, &raw.plan)?;
    check_faults(src, &raw.faults)?;
    check_log(src, &raw.log)?;
    check_notify(src, &raw.notify)?;
    check_thermal(src, &raw.thermal)?;
    check_uncertainty(src, &raw.uncertainty)?;
    raw.lab.validate().map_err(|(field, message)| {
        src.invalid(&format!("lab.{field}"), format!("[lab] {message}"))
    })?;
    let metrics = match raw.metrics {
        Some(m) => Some(build_metrics(src, m)?),
        None => None,
    };
    let web = match raw.web {
        Some(w) => Some(build_web(src, w)?),
        None => None,
    };
    Ok(Config {
        origin: src.path.to_path_buf(),
        server,
        bench: raw.bench,
        storage,
        store,
        site,
        stand: raw.stand,
        instruments,
        plan: raw.plan,
        faults: raw.faults,
        sim,
        log: raw.log,
        notify: raw.notify,
        thermal: raw.thermal,
        uncertainty: raw.uncertainty,
        lab: raw.lab,
        metrics,
        web,
    })
}
