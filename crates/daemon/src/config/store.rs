//! `[bench]`, `[storage]` and `[store]`: this bench's name, its data directory and the lab's shared history.

use super::error::ConfigError;
use super::paths::resolve;
use super::prelude::*;
use super::server::Secret;
use super::source::Source;

/// `[bench]`: which bench this daemon runs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchConfig {
    /// The bench's id, tagged on every run in the index (a lab's benches share one history):
    /// 1 to 64 characters of `A-Z a-z 0-9 _ . -`. Default `local`.
    #[serde(default = "default_bench_id")]
    pub id: String,
}

/// The bench id when `[bench] id` is not given.
pub const DEFAULT_BENCH_ID: &str = "local";

pub(super) fn default_bench_id() -> String {
    DEFAULT_BENCH_ID.to_string()
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            id: default_bench_id(),
        }
    }
}

/// `[store]`: the lab's shared history on PostgreSQL (see [`crate::history::fleet`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StoreConfig {
    /// `postgres://user@host:port/database` (or PostgreSQL's key=value options); no password
    /// in it (use `password_env`).
    pub url: String,
    /// The environment variable holding the password, if the server wants one.
    pub password_env: Option<String>,
    /// The password read from it (never serialised, never shown).
    #[serde(skip)]
    pub password: Option<Secret>,
    /// With `sslmode=require` in the URL: the CA certificates (PEM) the server's certificate
    /// is verified against (default: the system's roots); resolved against the config's
    /// directory.
    pub ca_cert: Option<PathBuf>,
    /// How long a connection attempt may take, seconds. Default 3.
    pub connect_timeout_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStore {
    pub(super) url: String,
    pub(super) password_env: Option<String>,
    pub(super) ca_cert: Option<PathBuf>,
    pub(super) connect_timeout_s: Option<f64>,
}

/// `[storage]`: where runs are kept.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StorageConfig {
    /// The data directory (`<data_dir>/runs/<run_id>/...`); loaded configs hold it absolute,
    /// resolved against the config file's directory. Default `data`.
    pub data_dir: PathBuf,
    /// A running run warns (a `warning` event, once per run until the space is back) when the
    /// data disk has less free than this, MB (10^6 bytes). Default 100.
    pub low_space_warning_mb: f64,
}

/// The default of `[storage] low_space_warning_mb`.
pub const DEFAULT_LOW_SPACE_WARNING_MB: f64 = 100.0;

impl Default for StorageConfig {
    fn default() -> Self {
        StorageConfig {
            data_dir: PathBuf::from("data"),
            low_space_warning_mb: DEFAULT_LOW_SPACE_WARNING_MB,
        }
    }
}

impl StorageConfig {
    /// `<data_dir>/runs`.
    pub fn runs_dir(&self) -> PathBuf {
        self.data_dir.join("runs")
    }
}

pub(super) fn build_store(
    src: &Source<'_>,
    dir: &Path,
    raw: RawStore,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<StoreConfig, ConfigError> {
    let url = raw.url.trim().to_string();
    let is_url = url.starts_with("postgres://") || url.starts_with("postgresql://");
    let is_options = url.contains("host=") || url.contains("dbname=");
    if !(is_url || is_options) {
        return Err(src.invalid(
            "store.url",
            "[store] url must be postgres://user@host:port/database (or PostgreSQL's \
             key=value options)"
                .to_string(),
        ));
    }
    if let Some(scheme_end) = url.find("://") {
        let authority = url[scheme_end + 3..].split('/').next().unwrap_or("");
        if authority.contains('@') && authority.split('@').next().unwrap_or("").contains(':') {
            return Err(src.invalid(
                "store.url",
                "[store] url holds a password: give it in an environment variable named by \
                 password_env"
                    .to_string(),
            ));
        }
    }
    let password = match &raw.password_env {
        None => None,
        Some(name) => Some(Secret(env(name).ok_or_else(|| {
            src.invalid(
                "store.password_env",
                format!("[store] password_env = {name:?}: the variable is not set"),
            )
        })?)),
    };
    let connect_timeout_s = raw.connect_timeout_s.unwrap_or(3.0);
    if !(connect_timeout_s.is_finite() && connect_timeout_s > 0.0 && connect_timeout_s <= 60.0) {
        return Err(src.invalid(
            "store.connect_timeout_s",
            format!("[store] connect_timeout_s = {connect_timeout_s}: give 0 to 60 seconds"),
        ));
    }
    Ok(StoreConfig {
        url,
        password_env: raw.password_env,
        password,
        ca_cert: raw.ca_cert.map(|path| resolve(dir, &path)),
        connect_timeout_s,
    })
}

pub(super) fn check_bench(src: &Source<'_>, bench: &BenchConfig) -> Result<(), ConfigError> {
    let id = &bench.id;
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-');
    if id.is_empty() || id.chars().count() > 64 || !id.chars().all(allowed) {
        return Err(src.invalid(
            "bench.id",
            format!("[bench] id = {id:?}: give 1 to 64 characters of A-Z a-z 0-9 _ . -"),
        ));
    }
    Ok(())
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStorage {
    pub(super) data_dir: Option<PathBuf>,
    pub(super) low_space_warning_mb: Option<f64>,
}
