//! The rows of the index and the statements that read and write them.

use rusqlite::types::Value;
use rusqlite::{params, params_from_iter, Connection, OptionalExtension, Row};

use crate::Cursor;

/// A run as the index holds it. `summary` is what the daemon shows of a run at rest (its API
/// message as JSON), so a listing needs no file of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The run id (its journal directory).
    pub id: String,
    /// The bench (`[bench] id`) that ran it.
    pub bench_id: String,
    /// The unit's serial number.
    pub unit_serial: String,
    /// The state as `run.json` spells it (`completed`, `paused`, ...).
    pub state: String,
    /// The plan's name (`standard`, `extended`, `check`, a custom text).
    pub plan_name: String,
    /// The solver asked for (or of the stored result).
    pub solver: String,
    /// A check run (the unit's coefficients against gravity), not a calibration.
    pub is_check: bool,
    /// Creation time, RFC 3339 UTC (sorts as text).
    pub created_utc: String,
    /// Stops recorded.
    pub stops_done: u32,
    /// Stops in the plan.
    pub stops_total: u32,
    /// Instrument identities by role, as recorded when the run started.
    pub instruments: Vec<(String, String)>,
    /// The daemon's summary of the run (JSON).
    pub summary: serde_json::Value,
    /// The journal files' stamp when this row was made (see the crate's docs).
    pub stamp: String,
}

/// A run's stored result, as far as the index keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRecord {
    /// The run.
    pub run_id: String,
    /// The estimator.
    pub solver: String,
    /// The model (`linear`, ...).
    pub model: String,
    /// U0x..U0z (V), Kxx..Kzz (V/g).
    pub coefficients: Vec<f64>,
    /// Their standard uncertainties; empty when the estimator gives none.
    pub std: Vec<f64>,
    /// The gravity check's verdict, when there was one.
    pub gravity_pass: Option<bool>,
}

/// One calibration in a unit's history.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryEntry {
    /// The run.
    pub run: RunRecord,
    /// Its result.
    pub result: ResultRecord,
}

/// A run's id, state and stamp, for reconciling the index with the journal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StampedRun {
    /// The run id.
    pub id: String,
    /// Its indexed state.
    pub state: String,
    /// Its indexed stamp.
    pub stamp: String,
}

/// Which runs a listing shows; every `None` matches all.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunFilter {
    /// Only this unit.
    pub unit_serial: Option<String>,
    /// Only this state (`run.json` spelling).
    pub state: Option<String>,
    /// Only this plan name.
    pub plan_name: Option<String>,
    /// Only runs created at or after this time (RFC 3339 UTC).
    pub created_after: Option<String>,
    /// Only runs created before this time (RFC 3339 UTC).
    pub created_before: Option<String>,
    /// Only this bench's runs.
    pub bench_id: Option<String>,
}

/// A page of runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Page {
    /// The runs, newest first.
    pub runs: Vec<RunRecord>,
    /// Where the next page starts; `None` on the last page.
    pub next: Option<Cursor>,
}

const RUN_COLUMNS: &str = "id, bench_id, unit_serial, state, plan_name, solver, is_check, \
    created_utc, stops_done, stops_total, summary_json, stamp";

fn run_from_row(row: &Row<'_>) -> rusqlite::Result<RunRecord> {
    let summary: String = row.get(10)?;
    Ok(RunRecord {
        id: row.get(0)?,
        bench_id: row.get(1)?,
        unit_serial: row.get(2)?,
        state: row.get(3)?,
        plan_name: row.get(4)?,
        solver: row.get(5)?,
        is_check: row.get(6)?,
        created_utc: row.get(7)?,
        stops_done: row.get(8)?,
        stops_total: row.get(9)?,
        instruments: Vec::new(),
        summary: serde_json::from_str(&summary).unwrap_or(serde_json::Value::Null),
        stamp: row.get(11)?,
    })
}

pub(crate) fn upsert_run(conn: &Connection, run: &RunRecord) -> rusqlite::Result<()> {
    conn.execute(
        &format!(
            "INSERT INTO runs ({RUN_COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)
             ON CONFLICT (id) DO UPDATE SET bench_id = excluded.bench_id,
               unit_serial = excluded.unit_serial, state = excluded.state,
               plan_name = excluded.plan_name, solver = excluded.solver,
               is_check = excluded.is_check, created_utc = excluded.created_utc,
               stops_done = excluded.stops_done, stops_total = excluded.stops_total,
               summary_json = excluded.summary_json, stamp = excluded.stamp"
        ),
        params![
            run.id,
            run.bench_id,
            run.unit_serial,
            run.state,
            run.plan_name,
            run.solver,
            run.is_check,
            run.created_utc,
            run.stops_done,
            run.stops_total,
            run.summary.to_string(),
            run.stamp
        ],
    )?;
    conn.execute("DELETE FROM instruments WHERE run_id = ?1", params![run.id])?;
    let mut insert = conn
        .prepare_cached("INSERT INTO instruments (run_id, role, identity) VALUES (?1, ?2, ?3)")?;
    for (role, identity) in &run.instruments {
        insert.execute(params![run.id, role, identity])?;
    }
    Ok(())
}

pub(crate) fn upsert_result(conn: &Connection, result: &ResultRecord) -> rusqlite::Result<()> {
    let json = |v: &[f64]| serde_json::to_string(v).unwrap_or_else(|_| "[]".to_string());
    conn.execute(
        "INSERT INTO results (run_id, solver, model, coefficients_json, std_json, gravity_pass)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)
         ON CONFLICT (run_id) DO UPDATE SET solver = excluded.solver, model = excluded.model,
           coefficients_json = excluded.coefficients_json, std_json = excluded.std_json,
           gravity_pass = excluded.gravity_pass",
        params![
            result.run_id,
            result.solver,
            result.model,
            json(&result.coefficients),
            json(&result.std),
            result.gravity_pass
        ],
    )
    .map(drop)
}

fn instruments_of(conn: &Connection, run: &mut RunRecord) -> rusqlite::Result<()> {
    let mut select = conn
        .prepare_cached("SELECT role, identity FROM instruments WHERE run_id = ?1 ORDER BY role")?;
    run.instruments = select
        .query_map(params![run.id], |row| Ok((row.get(0)?, row.get(1)?)))?
        .collect::<rusqlite::Result<_>>()?;
    Ok(())
}

pub(crate) fn run_by_id(conn: &Connection, id: &str) -> rusqlite::Result<Option<RunRecord>> {
    let mut run = conn
        .query_row(
            &format!("SELECT {RUN_COLUMNS} FROM runs WHERE id = ?1"),
            params![id],
            run_from_row,
        )
        .optional()?;
    if let Some(run) = &mut run {
        instruments_of(conn, run)?;
    }
    Ok(run)
}

pub(crate) fn stamps(conn: &Connection) -> rusqlite::Result<Vec<StampedRun>> {
    let mut select = conn.prepare("SELECT id, state, stamp FROM runs ORDER BY id")?;
    let rows = select.query_map([], |row| {
        Ok(StampedRun {
            id: row.get(0)?,
            state: row.get(1)?,
            stamp: row.get(2)?,
        })
    })?;
    rows.collect()
}

pub(crate) fn list_runs(
    conn: &Connection,
    filter: &RunFilter,
    limit: usize,
    after: Option<&Cursor>,
) -> rusqlite::Result<crate::Page> {
    let mut sql = format!("SELECT {RUN_COLUMNS} FROM runs WHERE 1 = 1");
    let mut values: Vec<Value> = Vec::new();
    let mut condition = |sql_part: &str, value: &Option<String>| {
        if let Some(value) = value {
            values.push(Value::Text(value.clone()));
            sql.push_str(&format!(" AND {sql_part} ?{}", values.len()));
        }
    };
    // A unit's rows are few: with a unit, the unit's index is the one to use (unary `+` keeps
    // SQLite from choosing the state's, which matches most rows).
    let state_column = if filter.unit_serial.is_some() {
        "+state ="
    } else {
        "state ="
    };
    condition("unit_serial =", &filter.unit_serial);
    condition(state_column, &filter.state);
    condition("plan_name =", &filter.plan_name);
    condition("created_utc >=", &filter.created_after);
    condition("created_utc <", &filter.created_before);
    condition("bench_id =", &filter.bench_id);
    if let Some(cursor) = after {
        values.push(Value::Text(cursor.created_utc.clone()));
        values.push(Value::Text(cursor.id.clone()));
        let (c, i) = (values.len() - 1, values.len());
        sql.push_str(&format!(
            " AND (created_utc < ?{c} OR (created_utc = ?{c} AND id < ?{i}))"
        ));
    }
    sql.push_str(&format!(
        " ORDER BY created_utc DESC, id DESC LIMIT {}",
        limit + 1
    ));
    let mut select = conn.prepare_cached(&sql)?;
    let mut runs = select
        .query_map(params_from_iter(values), run_from_row)?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    let next = if runs.len() > limit {
        runs.truncate(limit);
        runs.last().map(|r| Cursor {
            created_utc: r.created_utc.clone(),
            id: r.id.clone(),
        })
    } else {
        None
    };
    for run in &mut runs {
        instruments_of(conn, run)?;
    }
    Ok(crate::Page { runs, next })
}

pub(crate) fn unit_history(
    conn: &Connection,
    unit_serial: &str,
    limit: usize,
) -> rusqlite::Result<Vec<crate::HistoryEntry>> {
    let columns: String = RUN_COLUMNS
        .split(", ")
        .map(|c| format!("runs.{c}"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut select = conn.prepare_cached(&format!(
        "SELECT {columns}, results.solver, results.model, results.coefficients_json,
                results.std_json, results.gravity_pass
         FROM runs JOIN results ON results.run_id = runs.id
         WHERE runs.unit_serial = ?1 AND +runs.state = 'completed' AND +runs.is_check = 0
         ORDER BY runs.created_utc DESC, runs.id DESC LIMIT ?2"
    ))?;
    let mut entries = select
        .query_map(params![unit_serial, limit as i64], |row| {
            let run = run_from_row(row)?;
            let floats = |i: usize| -> rusqlite::Result<Vec<f64>> {
                let text: String = row.get(i)?;
                Ok(serde_json::from_str(&text).unwrap_or_default())
            };
            let result = crate::ResultRecord {
                run_id: run.id.clone(),
                solver: row.get(12)?,
                model: row.get(13)?,
                coefficients: floats(14)?,
                std: floats(15)?,
                gravity_pass: row.get(16)?,
            };
            Ok(crate::HistoryEntry { run, result })
        })?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    entries.reverse();
    for entry in &mut entries {
        instruments_of(conn, &mut entry.run)?;
    }
    Ok(entries)
}
