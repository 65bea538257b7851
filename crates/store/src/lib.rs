//! # trical-store
//!
//! The run index of `tricald`: an embedded SQLite database in the data directory
//! (`<data_dir>/index.sqlite3`) that lists runs, their results (coefficients, uncertainties,
//! model, solver), units and instruments, so that listing, paging and a unit's history are
//! indexed queries instead of a walk through every run's files.
//!
//! The journal (`trical-journal`) stays the source of truth: every row here is derived from a
//! run's files and can be rebuilt from them at any time ([`Index::clear`] and the daemon's
//! `tricald reindex`). Each row carries the `stamp` of the journal files it was made from, so
//! a reconciliation after a crash re-reads only the runs whose files changed.
//!
//! The schema is versioned (`PRAGMA user_version`) and migrated forward by [`Index::open`]
//! ([`migrations`]). The connection runs in WAL mode with `synchronous = NORMAL`: a power cut
//! may lose the last index writes, never corrupt the database, and the daemon re-derives what
//! was lost from the journal at its next start ([`Index::open`] reports an unclean close).

#![warn(missing_docs)]

mod cursor;
mod error;
pub mod migrations;
mod records;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rusqlite::{params, Connection, OptionalExtension};

pub use cursor::Cursor;
pub use error::StoreError;
pub use records::{HistoryEntry, Page, ResultRecord, RunFilter, RunRecord, StampedRun};

/// The file name of the index in the data directory.
pub const INDEX_FILE: &str = "index.sqlite3";

/// The largest page [`Index::list_runs`] returns, whatever is asked.
pub const MAX_PAGE_SIZE: usize = 1000;

/// The run index (one SQLite connection behind a mutex; every call is one short statement or
/// transaction).
#[derive(Debug)]
pub struct Index {
    path: PathBuf,
    conn: Mutex<Connection>,
    was_clean: bool,
}

/// How the index was found when it was opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenState {
    /// It did not exist (or had no schema): every run must be indexed.
    Created,
    /// It was closed cleanly by [`Index::close_cleanly`]: its rows match the journal.
    Clean,
    /// The last process did not close it (a crash, a kill, a power cut): rows may be stale.
    Unclean,
}

impl Index {
    /// Opens (creating and migrating as needed) the index at `path`, and marks it open, so a
    /// crash before [`Index::close_cleanly`] shows as [`OpenState::Unclean`] next time.
    pub fn open(path: &Path) -> Result<(Index, OpenState), StoreError> {
        let conn = Connection::open(path).map_err(|e| StoreError::sqlite(path, e))?;
        let at = |e| StoreError::sqlite(path, e);
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(at)?;
        conn.pragma_update(None, "synchronous", "NORMAL")
            .map_err(at)?;
        conn.pragma_update(None, "foreign_keys", "ON").map_err(at)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(at)?;
        let created = migrations::migrate(&conn).map_err(|e| match e {
            migrations::MigrateError::Sqlite(e) => StoreError::sqlite(path, e),
            migrations::MigrateError::TooNew { found, known } => StoreError::TooNew {
                path: path.to_path_buf(),
                found,
                known,
            },
        })?;
        let clean: Option<String> = conn
            .query_row(
                "SELECT value FROM store_meta WHERE key = 'clean'",
                [],
                |row| row.get(0),
            )
            .optional()
            .map_err(at)?;
        let state = if created {
            OpenState::Created
        } else if clean.as_deref() == Some("1") {
            OpenState::Clean
        } else {
            OpenState::Unclean
        };
        conn.execute(
            "INSERT INTO store_meta (key, value) VALUES ('clean', '0')
             ON CONFLICT (key) DO UPDATE SET value = excluded.value",
            [],
        )
        .map_err(at)?;
        Ok((
            Index {
                path: path.to_path_buf(),
                conn: Mutex::new(conn),
                was_clean: state == OpenState::Clean,
            },
            state,
        ))
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the index was closed cleanly before this open.
    pub fn was_clean(&self) -> bool {
        self.was_clean
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        self.conn
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn err(&self, e: rusqlite::Error) -> StoreError {
        StoreError::sqlite(&self.path, e)
    }

    /// Records that the rows match the journal (the daemon stops with every run's state
    /// written): the next open is [`OpenState::Clean`].
    pub fn close_cleanly(&self) -> Result<(), StoreError> {
        self.conn()
            .execute("UPDATE store_meta SET value = '1' WHERE key = 'clean'", [])
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// Removes every row (before a rebuild from the journal).
    pub fn clear(&self) -> Result<(), StoreError> {
        self.conn()
            .execute_batch("DELETE FROM results; DELETE FROM instruments; DELETE FROM runs;")
            .map_err(|e| self.err(e))
    }

    /// Inserts or replaces a run's row and its instruments (one transaction).
    pub fn upsert_run(&self, run: &RunRecord) -> Result<(), StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        records::upsert_run(&tx, run).map_err(|e| self.err(e))?;
        tx.commit().map_err(|e| self.err(e))
    }

    /// Inserts or replaces many runs (and their results) in one transaction (a rebuild).
    pub fn upsert_many(
        &self,
        runs: &[(RunRecord, Option<ResultRecord>)],
    ) -> Result<(), StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        for (run, result) in runs {
            records::upsert_run(&tx, run).map_err(|e| self.err(e))?;
            match result {
                Some(result) => records::upsert_result(&tx, result),
                None => tx
                    .execute("DELETE FROM results WHERE run_id = ?1", params![run.id])
                    .map(drop),
            }
            .map_err(|e| self.err(e))?;
        }
        tx.commit().map_err(|e| self.err(e))
    }

    /// Inserts or replaces a run's result (the run's row must exist).
    pub fn upsert_result(&self, result: &ResultRecord) -> Result<(), StoreError> {
        let conn = self.conn();
        records::upsert_result(&conn, result).map_err(|e| self.err(e))
    }

    /// Removes a run (its directory is gone from the journal).
    pub fn remove_run(&self, id: &str) -> Result<(), StoreError> {
        self.conn()
            .execute("DELETE FROM runs WHERE id = ?1", params![id])
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// One run's row.
    pub fn run(&self, id: &str) -> Result<Option<RunRecord>, StoreError> {
        let conn = self.conn();
        records::run_by_id(&conn, id).map_err(|e| self.err(e))
    }

    /// Every run's id, state and journal stamp (for reconciling with the journal).
    pub fn stamps(&self) -> Result<Vec<StampedRun>, StoreError> {
        let conn = self.conn();
        records::stamps(&conn).map_err(|e| self.err(e))
    }

    /// A page of runs matching `filter`, newest first (`created_utc`, then `id`, descending),
    /// starting after `after`; at most `limit` (1..=[`MAX_PAGE_SIZE`]) rows. `next` is set
    /// when more rows may follow.
    pub fn list_runs(
        &self,
        filter: &RunFilter,
        limit: usize,
        after: Option<&Cursor>,
    ) -> Result<Page, StoreError> {
        let limit = limit.clamp(1, MAX_PAGE_SIZE);
        let conn = self.conn();
        records::list_runs(&conn, filter, limit, after).map_err(|e| self.err(e))
    }

    /// The unit's completed calibrations (not check runs) that have a result, oldest first:
    /// the last `limit` of them.
    pub fn unit_history(
        &self,
        unit_serial: &str,
        limit: usize,
    ) -> Result<Vec<HistoryEntry>, StoreError> {
        let conn = self.conn();
        records::unit_history(&conn, unit_serial, limit).map_err(|e| self.err(e))
    }

    /// The id of the unit's latest completed calibration (not a check run) with a result.
    pub fn latest_calibration(&self, unit_serial: &str) -> Result<Option<String>, StoreError> {
        Ok(self
            .unit_history(unit_serial, 1)?
            .pop()
            .map(|entry| entry.run.id))
    }

    /// How many runs the index holds.
    pub fn run_count(&self) -> Result<usize, StoreError> {
        self.conn()
            .query_row("SELECT COUNT(*) FROM runs", [], |row| row.get::<_, i64>(0))
            .map(|n| n as usize)
            .map_err(|e| self.err(e))
    }
}
