//! `[log]`: the log's format and level.

use super::error::ConfigError;
use super::prelude::*;
use super::source::Source;

/// Log line format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    Human,
    /// One JSON object per line.
    Json,
}

/// `[log]`: tracing output.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// `human` (default) or `json`.
    pub format: LogFormat,
    /// A tracing filter: a level (`info`, the default) or directives (`info,tricald=debug`).
    pub level: String,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            format: LogFormat::Human,
            level: "info".into(),
        }
    }
}

pub(super) fn check_log(src: &Source<'_>, log: &LogConfig) -> Result<(), ConfigError> {
    if let Err(e) = tracing_subscriber::EnvFilter::try_new(&log.level) {
        return Err(src.invalid(
            "log.level",
            format!(
                "[log] level = \"{}\" is not a tracing filter (e.g. \"info\" or \
                 \"info,tricald=debug\"): {e}",
                log.level
            ),
        ));
    }
    Ok(())
}
