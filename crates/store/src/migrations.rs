//! The index schema, version by version. [`migrate`] applies, in one transaction each, every
//! migration above the database's `PRAGMA user_version`; a database newer than
//! [`MIGRATIONS`] knows is refused. Add a migration at the end; never edit one that shipped.

use rusqlite::Connection;

/// The schema migrations; version `n` is `MIGRATIONS[n - 1]`.
pub const MIGRATIONS: &[&str] = &[
    // 1: runs, results, instruments, units, store flags.
    "CREATE TABLE runs (
        id           TEXT PRIMARY KEY,
        bench_id     TEXT NOT NULL,
        unit_serial  TEXT NOT NULL,
        state        TEXT NOT NULL,
        plan_name    TEXT NOT NULL,
        solver       TEXT NOT NULL,
        is_check     INTEGER NOT NULL,
        created_utc  TEXT NOT NULL,
        stops_done   INTEGER NOT NULL,
        stops_total  INTEGER NOT NULL,
        summary_json TEXT NOT NULL,
        stamp        TEXT NOT NULL
    );
    CREATE INDEX runs_by_time ON runs (created_utc, id);
    CREATE INDEX runs_by_unit ON runs (unit_serial, created_utc, id);
    CREATE INDEX runs_by_state ON runs (state, created_utc, id);
    CREATE TABLE results (
        run_id            TEXT PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
        solver            TEXT NOT NULL,
        model             TEXT NOT NULL,
        coefficients_json TEXT NOT NULL,
        std_json          TEXT NOT NULL,
        gravity_pass      INTEGER
    );
    CREATE TABLE instruments (
        run_id   TEXT NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
        role     TEXT NOT NULL,
        identity TEXT NOT NULL,
        PRIMARY KEY (run_id, role)
    );
    CREATE VIEW units AS
        SELECT unit_serial, COUNT(*) AS runs, MIN(created_utc) AS first_utc,
               MAX(created_utc) AS last_utc
        FROM runs GROUP BY unit_serial;
    CREATE TABLE store_meta (
        key   TEXT PRIMARY KEY,
        value TEXT NOT NULL
    );",
];

/// Why a migration could not run.
#[derive(Debug)]
pub enum MigrateError {
    /// SQLite failed.
    Sqlite(rusqlite::Error),
    /// The database's version is newer than this build knows.
    TooNew {
        /// The database's version.
        found: i64,
        /// The newest known.
        known: i64,
    },
}

impl From<rusqlite::Error> for MigrateError {
    fn from(e: rusqlite::Error) -> Self {
        MigrateError::Sqlite(e)
    }
}

/// Migrates `conn` to the newest version; true when the database had no schema before.
pub fn migrate(conn: &Connection) -> Result<bool, MigrateError> {
    let found: i64 = conn.query_row("PRAGMA user_version", [], |row| row.get(0))?;
    let known = MIGRATIONS.len() as i64;
    if found > known {
        return Err(MigrateError::TooNew { found, known });
    }
    for (index, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
        let version = index as i64 + 1;
        conn.execute_batch(&format!(
            "BEGIN; {sql}; PRAGMA user_version = {version}; COMMIT;"
        ))?;
        tracing::info!(version, "index schema migrated");
    }
    Ok(found == 0)
}
