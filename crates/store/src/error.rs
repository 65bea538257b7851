//! [`StoreError`]: what can go wrong with the index, naming the database file.

use std::path::{Path, PathBuf};

/// An index failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite refused or failed a statement.
    #[error("{path}: {source}", path = path.display())]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// SQLite's error.
        #[source]
        source: rusqlite::Error,
    },
    /// The database was written by a newer trical (a schema version this one does not know).
    #[error(
        "{path}: index schema version {found} is newer than this tricald knows ({known}): \
         upgrade tricald, or remove the file to rebuild it from the journal",
        path = path.display()
    )]
    TooNew {
        /// The database file.
        path: PathBuf,
        /// Its schema version.
        found: i64,
        /// The newest version this build knows.
        known: i64,
    },
    /// A page token that this index did not give out.
    #[error("page_token: {0}")]
    BadCursor(String),
}

impl StoreError {
    pub(crate) fn sqlite(path: &Path, source: rusqlite::Error) -> StoreError {
        StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        }
    }
}
