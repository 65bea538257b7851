//! The schema, version by version, the same for the embedded index (SQLite) and a lab's shared
//! database (PostgreSQL), apart from what only the embedded index needs (the outbox of rows
//! still to send to the shared database). [`migrate`] applies, in one transaction each, every
//! migration above the version in `store_meta` (`schema_version`); a database newer than this
//! build knows is refused. On PostgreSQL the migrations of several daemons starting together
//! are serialised by an advisory lock. Add a migration at the end; never edit one that shipped.

use crate::db::{Conn, DbError, Dialect, Value};

/// One version of the schema: statements for both databases, then for SQLite only.
pub struct Migration {
    /// Statements run on both.
    pub common: &'static str,
    /// Statements run on the embedded index only.
    pub sqlite_only: &'static str,
}

/// The migrations; version `n` is `MIGRATIONS[n - 1]`.
pub const MIGRATIONS: &[Migration] = &[
    Migration {
        // 1: runs, results, instruments (per bench), units, and the embedded index's outbox.
        common: "
    CREATE TABLE runs (
        bench_id     TEXT NOT NULL,
        id           TEXT NOT NULL,
        unit_serial  TEXT NOT NULL,
        state        TEXT NOT NULL,
        plan_name    TEXT NOT NULL,
        solver       TEXT NOT NULL,
        is_check     BIGINT NOT NULL,
        created_utc  TEXT NOT NULL,
        stops_done   BIGINT NOT NULL,
        stops_total  BIGINT NOT NULL,
        summary_json TEXT NOT NULL,
        stamp        TEXT NOT NULL,
        PRIMARY KEY (bench_id, id)
    );
    CREATE INDEX runs_by_time ON runs (created_utc, id);
    CREATE INDEX runs_by_unit ON runs (unit_serial, created_utc, id);
    CREATE INDEX runs_by_state ON runs (state, created_utc, id);
    CREATE TABLE results (
        bench_id          TEXT NOT NULL,
        run_id            TEXT NOT NULL,
        solver            TEXT NOT NULL,
        model             TEXT NOT NULL,
        coefficients_json TEXT NOT NULL,
        std_json          TEXT NOT NULL,
        gravity_pass      BIGINT,
        PRIMARY KEY (bench_id, run_id),
        FOREIGN KEY (bench_id, run_id) REFERENCES runs (bench_id, id) ON DELETE CASCADE
    );
    CREATE TABLE instruments (
        bench_id TEXT NOT NULL,
        run_id   TEXT NOT NULL,
        role     TEXT NOT NULL,
        identity TEXT NOT NULL,
        PRIMARY KEY (bench_id, run_id, role),
        FOREIGN KEY (bench_id, run_id) REFERENCES runs (bench_id, id) ON DELETE CASCADE
    );
    CREATE VIEW units AS
        SELECT unit_serial, COUNT(*) AS runs, MIN(created_utc) AS first_utc,
               MAX(created_utc) AS last_utc
        FROM runs GROUP BY unit_serial;",
        sqlite_only: "
    CREATE TABLE outbox (
        seq    INTEGER PRIMARY KEY AUTOINCREMENT,
        run_id TEXT NOT NULL
    );",
    },
    Migration {
        // 2: each result's coefficients as comparisons need them (value, U, k, the shareable
        // sources' contributions; the daemon's JSON, opaque here). The embedded index's stamps are
        // cleared so that reconciling makes every row again from the journal with it.
        common: "ALTER TABLE results ADD COLUMN comparison_json TEXT NOT NULL DEFAULT '';",
        sqlite_only: "UPDATE runs SET stamp = '';",
    },
    Migration {
        // 3: each bench's last word (its state, active run, prompt, fault; the daemon's JSON,
        // opaque here) and when it said it, for the lab's page of benches.
        common: "
    CREATE TABLE benches (
        bench_id    TEXT PRIMARY KEY,
        status_json TEXT NOT NULL,
        updated_utc TEXT NOT NULL
    );",
        sqlite_only: "",
    },
];

/// Why a migration could not run.
#[derive(Debug)]
pub enum MigrateError {
    /// The database failed.
    Db(DbError),
    /// The database's version is newer than this build knows.
    TooNew {
        /// The database's version.
        found: i64,
        /// The newest known.
        known: i64,
    },
}

impl From<DbError> for MigrateError {
    fn from(e: DbError) -> Self {
        MigrateError::Db(e)
    }
}

/// The PostgreSQL advisory lock that one migrating daemon holds at a time.
const MIGRATION_LOCK: i64 = 7268537;

/// The schema version recorded in the database (0: none yet).
fn version(conn: &mut Conn) -> Result<i64, DbError> {
    let rows = conn.query(
        "SELECT value FROM store_meta WHERE key = 'schema_version'",
        &[],
    )?;
    Ok(rows
        .first()
        .and_then(|row| row[0].text().parse().ok())
        .unwrap_or(0))
}

/// Migrates `conn` to the newest version; true when the database had no schema before.
pub fn migrate(conn: &mut Conn) -> Result<bool, MigrateError> {
    const META: &str =
        "CREATE TABLE IF NOT EXISTS store_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)";
    if conn.dialect() == Dialect::Postgres {
        // Under the migration lock too: PostgreSQL's IF NOT EXISTS is no guard against two
        // daemons creating the table at the same instant (a duplicate key in pg_type).
        conn.batch(&format!(
            "BEGIN; SELECT pg_advisory_xact_lock({MIGRATION_LOCK}); {META}; COMMIT"
        ))?;
    } else {
        conn.batch(META)?;
    }
    let known = MIGRATIONS.len() as i64;
    let mut first = None;
    loop {
        let dialect = conn.dialect();
        conn.batch("BEGIN")?;
        if dialect == Dialect::Postgres {
            // One daemon migrates at a time; the others then find the schema current.
            conn.batch(&format!("SELECT pg_advisory_xact_lock({MIGRATION_LOCK})"))?;
        }
        let found = version(conn)?;
        first.get_or_insert(found);
        if found > known {
            conn.batch("ROLLBACK")?;
            return Err(MigrateError::TooNew { found, known });
        }
        if found == known {
            conn.batch("COMMIT")?;
            return Ok(first == Some(0));
        }
        let migration = &MIGRATIONS[found as usize];
        let applied = (|| {
            conn.batch(migration.common)?;
            if dialect == Dialect::Sqlite {
                conn.batch(migration.sqlite_only)?;
            }
            conn.execute(
                "INSERT INTO store_meta (key, value) VALUES ('schema_version', ?1)
                 ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                &[Value::from((found + 1).to_string())],
            )
        })();
        match applied {
            Ok(_) => {
                conn.batch("COMMIT")?;
                tracing::info!(version = found + 1, database = ?dialect, "store schema migrated");
            }
            Err(e) => {
                let _ = conn.batch("ROLLBACK");
                return Err(e.into());
            }
        }
    }
}
