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
pub mod db;
mod error;
pub mod migrations;
mod records;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub use cursor::Cursor;
use db::{Conn, Value};
pub use db::{DbError, Dialect};
pub use error::StoreError;
pub use records::{HistoryEntry, Page, ResultRecord, RunFilter, RunRecord, StampedRun};

/// The file name of the index in the data directory.
pub const INDEX_FILE: &str = "index.sqlite3";

/// The largest page [`Index::list_runs`] returns, whatever is asked.
pub const MAX_PAGE_SIZE: usize = 1000;

/// A bench's last status in the lab database.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BenchStatusRow {
    /// The bench (`[bench] id`).
    pub bench_id: String,
    /// Its status, the daemon's JSON.
    pub status_json: String,
    /// When it was taken, UTC (RFC 3339).
    pub updated_utc: String,
}

/// A store of runs: the embedded index (SQLite) or a lab's shared database (PostgreSQL), with
/// the same calls and the same statements. One connection behind a mutex; every call is one
/// short statement or transaction.
#[derive(Debug)]
pub struct Index {
    place: String,
    conn: Mutex<Conn>,
    was_clean: bool,
}

/// How the store was found when it was opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenState {
    /// It did not exist (or had no schema): every run must be indexed.
    Created,
    /// It was closed cleanly by [`Index::close_cleanly`]: its rows match the journal.
    Clean,
    /// The last process did not close it (a crash, a kill, a power cut): rows may be stale.
    Unclean,
}

/// The TLS connector of a PostgreSQL connection: rustls (ring), trusting `ca_cert`'s
/// certificates (PEM) or, without a file, the system's roots.
fn tls_connector(
    ca_cert: Option<&Path>,
) -> Result<tokio_postgres_rustls::MakeRustlsConnect, String> {
    use rustls::pki_types::pem::PemObject;
    use rustls::pki_types::CertificateDer;
    let mut roots = rustls::RootCertStore::empty();
    match ca_cert {
        Some(path) => {
            let certs = CertificateDer::pem_file_iter(path)
                .map_err(|e| format!("cannot read the CA certificates {}: {e}", path.display()))?;
            for cert in certs {
                let cert =
                    cert.map_err(|e| format!("{}: not a PEM certificate: {e}", path.display()))?;
                roots
                    .add(cert)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
        }
        None => {
            for cert in rustls_native_certs::load_native_certs().certs {
                let _ = roots.add(cert);
            }
        }
    }
    if roots.is_empty() {
        return Err("no CA certificate to verify the server with (give [store] ca_cert)".into());
    }
    // ring, as tonic's TLS uses (deprecated in rustls 0.23.48 for lacking post-quantum key
    // exchange; aws-lc-rs would need a C toolchain build).
    #[allow(deprecated)]
    let provider = std::sync::Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| e.to_string())?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(tokio_postgres_rustls::MakeRustlsConnect::new(config))
}

/// A PostgreSQL URL with its password left out, for messages.
fn redacted(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let user_part = &url[scheme + 3..at];
            let user = user_part.split(':').next().unwrap_or("");
            format!("{}{user}@{}", &url[..scheme + 3], &url[at + 1..])
        }
        _ => url.to_string(),
    }
}

/// The embedded index's page cache, KiB (as `PRAGMA cache_size` takes it: negative).
const SQLITE_CACHE_KIB: i64 = -512;

impl Index {
    /// Opens (creating and migrating as needed) the embedded index at `path`, and marks it
    /// open, so a crash before [`Index::close_cleanly`] shows as [`OpenState::Unclean`] next
    /// time.
    pub fn open(path: &Path) -> Result<(Index, OpenState), StoreError> {
        let place = path.display().to_string();
        let sqlite =
            rusqlite::Connection::open(path).map_err(|e| StoreError::db(&place, e.into()))?;
        let at = |e: rusqlite::Error| StoreError::db(&place, e.into());
        sqlite
            .pragma_update(None, "journal_mode", "WAL")
            .map_err(at)?;
        sqlite
            .pragma_update(None, "synchronous", "NORMAL")
            .map_err(at)?;
        sqlite
            .pragma_update(None, "foreign_keys", "ON")
            .map_err(at)?;
        // SQLite's page cache grows with the file up to its limit (2 MB by default): bounded
        // lower, a daemon's resident set stops growing with the runs it indexes sooner (the
        // kernel's page cache still holds the file for reads).
        sqlite
            .pragma_update(None, "cache_size", SQLITE_CACHE_KIB)
            .map_err(at)?;
        sqlite
            .busy_timeout(std::time::Duration::from_secs(5))
            .map_err(at)?;
        Index::start(place, Conn::Sqlite(sqlite))
    }

    /// Connects to a lab's shared PostgreSQL database at `url` (`postgres://user@host:port/db`,
    /// with PostgreSQL's connection options; the password from `password` when given), within
    /// `timeout`, and migrates its schema. With `sslmode=require` the connection is TLS
    /// (rustls), the server's certificate verified against `ca_cert` (PEM) or, without one,
    /// the system's roots; otherwise (`disable`, and `prefer`, PostgreSQL's default) it is
    /// plain TCP, as `prefer` falls back to with a server that offers no TLS.
    pub fn connect_postgres(
        url: &str,
        password: Option<&str>,
        timeout: std::time::Duration,
        ca_cert: Option<&Path>,
    ) -> Result<Index, StoreError> {
        let place = redacted(url);
        let mut config: postgres::Config = url
            .parse()
            .map_err(|e: postgres::Error| StoreError::db(&place, e.into()))?;
        if let Some(password) = password {
            config.password(password);
        }
        config.connect_timeout(timeout);
        let client = if config.get_ssl_mode() == postgres::config::SslMode::Require {
            let tls = tls_connector(ca_cert).map_err(|reason| StoreError::Tls {
                place: place.clone(),
                reason,
            })?;
            config.connect(tls)
        } else {
            config.connect(postgres::NoTls)
        }
        .map_err(|e| StoreError::db(&place, e.into()))?;
        Index::start(place, Conn::Postgres(client)).map(|(index, _)| index)
    }

    fn start(place: String, mut conn: Conn) -> Result<(Index, OpenState), StoreError> {
        let created = migrations::migrate(&mut conn).map_err(|e| match e {
            migrations::MigrateError::Db(e) => StoreError::db(&place, e),
            migrations::MigrateError::TooNew { found, known } => StoreError::TooNew {
                path: PathBuf::from(&place),
                found,
                known,
            },
        })?;
        let clean = conn
            .query("SELECT value FROM store_meta WHERE key = 'clean'", &[])
            .map_err(|e| StoreError::db(&place, e))?;
        let state = if created {
            OpenState::Created
        } else if clean.first().map(|r| r[0].text()).as_deref() == Some("1") {
            OpenState::Clean
        } else {
            OpenState::Unclean
        };
        if conn.dialect() == Dialect::Sqlite {
            conn.execute(
                "INSERT INTO store_meta (key, value) VALUES ('clean', '0')
                 ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                &[],
            )
            .map_err(|e| StoreError::db(&place, e))?;
        }
        Ok((
            Index {
                place,
                conn: Mutex::new(conn),
                was_clean: state == OpenState::Clean,
            },
            state,
        ))
    }

    /// Whether the connection is encrypted (TLS to PostgreSQL); false for SQLite.
    pub fn is_tls(&self) -> Result<bool, StoreError> {
        let mut conn = self.conn();
        if conn.dialect() == Dialect::Sqlite {
            return Ok(false);
        }
        let rows = conn
            .query(
                "SELECT CAST(COUNT(*) AS BIGINT) FROM pg_stat_ssl WHERE pid = pg_backend_pid() AND ssl",
                &[],
            )
            .map_err(|e| self.err(e))?;
        Ok(rows.first().is_some_and(|r| r[0].int() == 1))
    }

    /// Where the store is (the file, or the database URL without its password).
    pub fn place(&self) -> &str {
        &self.place
    }

    /// Whether the index was closed cleanly before this open.
    pub fn was_clean(&self) -> bool {
        self.was_clean
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Conn> {
        self.conn
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn err(&self, e: DbError) -> StoreError {
        StoreError::db(&self.place, e)
    }

    /// Runs `f` in a transaction (rolled back on error).
    fn transaction<R>(
        &self,
        f: impl FnOnce(&mut Conn) -> Result<R, DbError>,
    ) -> Result<R, StoreError> {
        let mut conn = self.conn();
        conn.batch("BEGIN").map_err(|e| self.err(e))?;
        match f(&mut conn) {
            Ok(r) => {
                conn.batch("COMMIT").map_err(|e| self.err(e))?;
                Ok(r)
            }
            Err(e) => {
                let _ = conn.batch("ROLLBACK");
                Err(self.err(e))
            }
        }
    }

    /// Records that the rows match the journal (the daemon stops with every run's state
    /// written): the next open is [`OpenState::Clean`].
    pub fn close_cleanly(&self) -> Result<(), StoreError> {
        self.conn()
            .execute("UPDATE store_meta SET value = '1' WHERE key = 'clean'", &[])
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// Removes every row (before a rebuild from the journal).
    pub fn clear(&self) -> Result<(), StoreError> {
        self.conn()
            .batch("DELETE FROM results; DELETE FROM instruments; DELETE FROM runs;")
            .map_err(|e| self.err(e))
    }

    /// Queues a run for the shared database (the embedded index's outbox).
    fn enqueue(conn: &mut Conn, run_id: &str) -> Result<(), DbError> {
        if conn.dialect() == Dialect::Sqlite {
            conn.execute("INSERT INTO outbox (run_id) VALUES (?1)", &[run_id.into()])?;
        }
        Ok(())
    }

    /// Inserts or replaces a run's row and its instruments, and queues it in the outbox (one
    /// transaction).
    pub fn upsert_run(&self, run: &RunRecord) -> Result<(), StoreError> {
        self.transaction(|conn| {
            records::upsert_run(conn, run)?;
            Index::enqueue(conn, &run.id)
        })
    }

    /// Inserts or replaces many runs (and their results) in one transaction (a rebuild, or a
    /// replay into the shared database), queueing each in the outbox.
    pub fn upsert_many(
        &self,
        runs: &[(RunRecord, Option<ResultRecord>)],
    ) -> Result<(), StoreError> {
        self.transaction(|conn| {
            for (run, result) in runs {
                records::upsert_run(conn, run)?;
                match result {
                    Some(result) => records::upsert_result(conn, result)?,
                    None => {
                        conn.execute(
                            "DELETE FROM results WHERE bench_id = ?1 AND run_id = ?2",
                            &[(&run.bench_id).into(), (&run.id).into()],
                        )?;
                    }
                }
                Index::enqueue(conn, &run.id)?;
            }
            Ok(())
        })
    }

    /// Inserts or replaces a run's result (the run's row must exist), queueing the run.
    pub fn upsert_result(&self, result: &ResultRecord) -> Result<(), StoreError> {
        self.transaction(|conn| {
            records::upsert_result(conn, result)?;
            Index::enqueue(conn, &result.run_id)
        })
    }

    /// Records `bench_id`'s status now (`status_json`, the daemon's; `updated_utc` when it
    /// was taken), replacing its last.
    pub fn report_bench(
        &self,
        bench_id: &str,
        status_json: &str,
        updated_utc: &str,
    ) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "INSERT INTO benches (bench_id, status_json, updated_utc) VALUES (?1, ?2, ?3)
                 ON CONFLICT (bench_id) DO UPDATE SET status_json = excluded.status_json,
                   updated_utc = excluded.updated_utc",
                &[bench_id.into(), status_json.into(), updated_utc.into()],
            )
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// Every bench's last status, by bench id.
    pub fn benches(&self) -> Result<Vec<BenchStatusRow>, StoreError> {
        self.conn()
            .query(
                "SELECT bench_id, status_json, updated_utc FROM benches ORDER BY bench_id",
                &[],
            )
            .map(|rows| {
                rows.iter()
                    .map(|r| BenchStatusRow {
                        bench_id: r[0].text(),
                        status_json: r[1].text(),
                        updated_utc: r[2].text(),
                    })
                    .collect()
            })
            .map_err(|e| self.err(e))
    }

    /// Removes a run (its directory is gone from the journal).
    pub fn remove_run(&self, bench_id: &str, id: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "DELETE FROM runs WHERE bench_id = ?1 AND id = ?2",
                &[bench_id.into(), id.into()],
            )
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// One run's row (of `bench_id`, or of any bench).
    pub fn run(&self, bench_id: Option<&str>, id: &str) -> Result<Option<RunRecord>, StoreError> {
        records::run_by_id(&mut self.conn(), bench_id, id).map_err(|e| self.err(e))
    }

    /// One run's result row.
    pub fn result(&self, bench_id: &str, run_id: &str) -> Result<Option<ResultRecord>, StoreError> {
        records::result_of(&mut self.conn(), bench_id, run_id).map_err(|e| self.err(e))
    }

    /// Every run's id, bench, state and journal stamp (for reconciling with the journal).
    pub fn stamps(&self) -> Result<Vec<StampedRun>, StoreError> {
        records::stamps(&mut self.conn()).map_err(|e| self.err(e))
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
        records::list_runs(&mut self.conn(), filter, limit, after).map_err(|e| self.err(e))
    }

    /// The unit's completed calibrations (not check runs) that have a result, oldest first:
    /// the last `limit` of them, on every bench the store holds.
    pub fn unit_history(
        &self,
        unit_serial: &str,
        limit: usize,
    ) -> Result<Vec<HistoryEntry>, StoreError> {
        records::unit_history(&mut self.conn(), unit_serial, limit).map_err(|e| self.err(e))
    }

    /// The unit's check runs, oldest first: the last `limit` of them.
    pub fn unit_checks(
        &self,
        unit_serial: &str,
        limit: usize,
    ) -> Result<Vec<RunRecord>, StoreError> {
        records::unit_checks(&mut self.conn(), unit_serial, limit).map_err(|e| self.err(e))
    }

    /// The unit's latest completed calibration (not a check run) with a result.
    pub fn latest_calibration(
        &self,
        unit_serial: &str,
    ) -> Result<Option<HistoryEntry>, StoreError> {
        Ok(self.unit_history(unit_serial, 1)?.pop())
    }

    /// How many runs the store holds.
    pub fn run_count(&self) -> Result<usize, StoreError> {
        let rows = self
            .conn()
            .query("SELECT COUNT(*) FROM runs", &[])
            .map_err(|e| self.err(e))?;
        Ok(rows.first().map_or(0, |r| r[0].int()) as usize)
    }

    /// The oldest `limit` entries of the outbox (the embedded index only): `(seq, run_id)`.
    pub fn outbox(&self, limit: usize) -> Result<Vec<(i64, String)>, StoreError> {
        let rows = self
            .conn()
            .query(
                "SELECT seq, run_id FROM outbox ORDER BY seq LIMIT ?1",
                &[Value::Int(limit as i64)],
            )
            .map_err(|e| self.err(e))?;
        Ok(rows.iter().map(|r| (r[0].int(), r[1].text())).collect())
    }

    /// Removes the outbox entries up to `seq` (sent).
    pub fn outbox_done(&self, seq: i64) -> Result<(), StoreError> {
        self.conn()
            .execute("DELETE FROM outbox WHERE seq <= ?1", &[Value::Int(seq)])
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// The newest outbox entry's number (0 when the outbox is empty).
    pub fn outbox_last_seq(&self) -> Result<i64, StoreError> {
        let rows = self
            .conn()
            .query("SELECT COALESCE(MAX(seq), 0) FROM outbox", &[])
            .map_err(|e| self.err(e))?;
        Ok(rows.first().map_or(0, |r| r[0].int()))
    }

    /// Removes `run_id`'s outbox entries up to `seq`: its row, read after they were queued and
    /// sent, covers them (a run queued again later stays queued).
    pub fn outbox_done_for_run(&self, run_id: &str, seq: i64) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "DELETE FROM outbox WHERE run_id = ?1 AND seq <= ?2",
                &[run_id.into(), Value::Int(seq)],
            )
            .map(drop)
            .map_err(|e| self.err(e))
    }

    /// How many runs wait in the outbox.
    pub fn outbox_len(&self) -> Result<usize, StoreError> {
        let rows = self
            .conn()
            .query("SELECT COUNT(*) FROM outbox", &[])
            .map_err(|e| self.err(e))?;
        Ok(rows.first().map_or(0, |r| r[0].int()) as usize)
    }
}
