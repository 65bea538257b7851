//! The one error type of the journal: every variant names the file, directory or id involved.

use std::path::PathBuf;

/// What went wrong reading or writing a run journal.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// A file-system operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// No run with this id exists.
    #[error("{}: no run {id:?}", path.display())]
    NotFound {
        /// The run id asked for.
        id: String,
        /// The directory that was looked for.
        path: PathBuf,
    },
    /// A run with this id already exists.
    #[error("{}: run {id:?} already exists", path.display())]
    Exists {
        /// The run id.
        id: String,
        /// The existing directory.
        path: PathBuf,
    },
    /// The id cannot name a run directory (empty, a path separator, `..`, a leading dot, or a
    /// character outside `A-Z a-z 0-9 . _ -`).
    #[error("{}: {id:?} is not a valid run id ({reason})", path.display())]
    BadId {
        /// The rejected id.
        id: String,
        /// Why it is rejected.
        reason: &'static str,
        /// The runs directory it would have been resolved in.
        path: PathBuf,
    },
    /// A complete line of a journal file cannot be parsed.
    #[error("{}: line {line}: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the parser could not tell).
        line: u64,
        /// What is wrong with it.
        reason: String,
    },
    /// A JSON file (`run.json`, `result.json`) cannot be parsed or a value cannot be serialised.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The serde error.
        source: serde_json::Error,
    },
    /// A value that cannot be recorded as one journal line, or metadata for another run.
    #[error("{}: {reason}", path.display())]
    Invalid {
        /// The file it was to be written to.
        path: PathBuf,
        /// Why it was refused.
        reason: String,
    },
}

/// Attaches a path to an I/O result.
pub(crate) trait IoContext<T> {
    /// Maps the error to [`JournalError::Io`] naming `path`.
    fn at(self, path: &std::path::Path) -> Result<T, JournalError>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, path: &std::path::Path) -> Result<T, JournalError> {
        self.map_err(|source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}
