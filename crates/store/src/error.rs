//! [`StoreError`]: what can go wrong with the index, naming the database file.

use std::path::PathBuf;

/// An index failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database refused or failed a statement, or could not be reached.
    #[error("{place}: {source}")]
    Db {
        /// The database file, or its URL without the password.
        place: String,
        /// The database's error.
        #[source]
        source: crate::db::DbError,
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
    /// TLS to the database could not be set up (its CA certificates).
    #[error("{place}: TLS: {reason}")]
    Tls {
        /// The database's URL without the password.
        place: String,
        /// What is wrong.
        reason: String,
    },
    /// A page token that this index did not give out.
    #[error("page_token: {0}")]
    BadCursor(String),
}

impl StoreError {
    pub(crate) fn db(place: &str, source: crate::db::DbError) -> StoreError {
        StoreError::Db {
            place: place.to_string(),
            source,
        }
    }
}
