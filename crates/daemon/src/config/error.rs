//! The error a configuration is refused with: the file, the line and what was wrong.

use super::prelude::*;

/// A configuration that cannot be used. The `Display` text starts with the file and line.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read the configuration file {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The text is not valid TOML, or does not fit the configuration's structure (an unknown
    /// key, a wrong type, a missing field).
    #[error("{}:{line}:{column}: {message}{}", path.display(),
        field.as_ref().map(|f| format!(" (at {f})")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column, in characters.
        column: usize,
        /// The dotted key path at the error, when it could be found, e.g. `instruments.nplc`.
        field: Option<String>,
        /// What is wrong and what was expected (from the TOML parser).
        message: String,
    },
    /// The structure is right but a value or a combination of values is not.
    #[error("{}{}: {message}", path.display(),
        line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line of the field (or of its nearest enclosing table), when found.
        line: Option<usize>,
        /// The dotted path of the field at fault, e.g. `instruments.scanner`.
        field: String,
        /// What is wrong, naming the field.
        message: String,
    },
}

impl ConfigError {
    /// The file at fault.
    pub fn path(&self) -> &Path {
        match self {
            ConfigError::Read { path, .. }
            | ConfigError::Parse { path, .. }
            | ConfigError::Invalid { path, .. } => path,
        }
    }

    /// The 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ConfigError::Read { .. } => None,
            ConfigError::Parse { line, .. } => Some(*line),
            ConfigError::Invalid { line, .. } => *line,
        }
    }

    /// The dotted path of the field at fault, when known.
    pub fn field(&self) -> Option<&str> {
        match self {
            ConfigError::Read { .. } => None,
            ConfigError::Parse { field, .. } => field.as_deref(),
            ConfigError::Invalid { field, .. } => Some(field),
        }
    }
}
