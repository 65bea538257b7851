//! The rows of the store and the statements that read and write them, written once for both
//! databases (see [`crate::db`]).

use crate::db::{Conn, DbError, Dialect, Value};
use crate::Cursor;

/// A run as the store holds it. `summary` is what the daemon shows of a run at rest (its API
/// message as JSON), so a listing needs no file of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The run id (its journal directory on its bench).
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

/// A run's stored result, as far as the store keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRecord {
    /// The bench of the run.
    pub bench_id: String,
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
    /// The coefficients as comparisons need them (the daemon's JSON, opaque to the store;
    /// empty for a row made before schema 2 and not yet made again).
    pub comparison_json: String,
}

/// One calibration in a unit's history.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryEntry {
    /// The run.
    pub run: RunRecord,
    /// Its result.
    pub result: ResultRecord,
}

/// A run's id, bench, state and stamp, for reconciling the index with the journal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StampedRun {
    /// The run id.
    pub id: String,
    /// Its bench.
    pub bench_id: String,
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

const RUN_COLUMNS: &str = "runs.id, runs.bench_id, runs.unit_serial, runs.state, runs.plan_name, \
    runs.solver, runs.is_check, runs.created_utc, runs.stops_done, runs.stops_total, \
    runs.summary_json, runs.stamp";

fn run_from_row(row: &[Value]) -> RunRecord {
    RunRecord {
        id: row[0].text(),
        bench_id: row[1].text(),
        unit_serial: row[2].text(),
        state: row[3].text(),
        plan_name: row[4].text(),
        solver: row[5].text(),
        is_check: row[6].int() != 0,
        created_utc: row[7].text(),
        stops_done: row[8].int().clamp(0, i64::from(u32::MAX)) as u32,
        stops_total: row[9].int().clamp(0, i64::from(u32::MAX)) as u32,
        instruments: Vec::new(),
        summary: serde_json::from_str(&row[10].text()).unwrap_or(serde_json::Value::Null),
        stamp: row[11].text(),
    }
}

fn floats_json(values: &[f64]) -> Value {
    Value::Text(serde_json::to_string(values).unwrap_or_else(|_| "[]".to_string()))
}

fn floats(value: &Value) -> Vec<f64> {
    serde_json::from_str(&value.text()).unwrap_or_default()
}

pub(crate) fn upsert_run(conn: &mut Conn, run: &RunRecord) -> Result<(), DbError> {
    conn.execute(
        "INSERT INTO runs (bench_id, id, unit_serial, state, plan_name, solver, is_check,
           created_utc, stops_done, stops_total, summary_json, stamp)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)
         ON CONFLICT (bench_id, id) DO UPDATE SET unit_serial = excluded.unit_serial,
           state = excluded.state, plan_name = excluded.plan_name, solver = excluded.solver,
           is_check = excluded.is_check, created_utc = excluded.created_utc,
           stops_done = excluded.stops_done, stops_total = excluded.stops_total,
           summary_json = excluded.summary_json, stamp = excluded.stamp",
        &[
            (&run.bench_id).into(),
            (&run.id).into(),
            (&run.unit_serial).into(),
            (&run.state).into(),
            (&run.plan_name).into(),
            (&run.solver).into(),
            run.is_check.into(),
            (&run.created_utc).into(),
            run.stops_done.into(),
            run.stops_total.into(),
            run.summary.to_string().into(),
            (&run.stamp).into(),
        ],
    )?;
    conn.execute(
        "DELETE FROM instruments WHERE bench_id = ?1 AND run_id = ?2",
        &[(&run.bench_id).into(), (&run.id).into()],
    )?;
    for (role, identity) in &run.instruments {
        conn.execute(
            "INSERT INTO instruments (bench_id, run_id, role, identity) VALUES (?1, ?2, ?3, ?4)",
            &[
                (&run.bench_id).into(),
                (&run.id).into(),
                role.into(),
                identity.into(),
            ],
        )?;
    }
    Ok(())
}

pub(crate) fn upsert_result(conn: &mut Conn, result: &ResultRecord) -> Result<(), DbError> {
    conn.execute(
        "INSERT INTO results (bench_id, run_id, solver, model, coefficients_json, std_json,
           gravity_pass, comparison_json)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)
         ON CONFLICT (bench_id, run_id) DO UPDATE SET solver = excluded.solver,
           model = excluded.model, coefficients_json = excluded.coefficients_json,
           std_json = excluded.std_json, gravity_pass = excluded.gravity_pass,
           comparison_json = excluded.comparison_json",
        &[
            (&result.bench_id).into(),
            (&result.run_id).into(),
            (&result.solver).into(),
            (&result.model).into(),
            floats_json(&result.coefficients),
            floats_json(&result.std),
            result.gravity_pass.into(),
            (&result.comparison_json).into(),
        ],
    )
    .map(drop)
}

fn instruments_of(conn: &mut Conn, run: &mut RunRecord) -> Result<(), DbError> {
    let rows = conn.query(
        "SELECT role, identity FROM instruments WHERE bench_id = ?1 AND run_id = ?2 ORDER BY role",
        &[(&run.bench_id).into(), (&run.id).into()],
    )?;
    run.instruments = rows.iter().map(|r| (r[0].text(), r[1].text())).collect();
    Ok(())
}

pub(crate) fn run_by_id(
    conn: &mut Conn,
    bench_id: Option<&str>,
    id: &str,
) -> Result<Option<RunRecord>, DbError> {
    let rows = match bench_id {
        Some(bench) => conn.query(
            &format!("SELECT {RUN_COLUMNS} FROM runs WHERE id = ?1 AND bench_id = ?2"),
            &[id.into(), bench.into()],
        )?,
        None => conn.query(
            &format!("SELECT {RUN_COLUMNS} FROM runs WHERE id = ?1 ORDER BY bench_id LIMIT 1"),
            &[id.into()],
        )?,
    };
    let mut run = rows.first().map(|r| run_from_row(r));
    if let Some(run) = &mut run {
        instruments_of(conn, run)?;
    }
    Ok(run)
}

pub(crate) fn result_of(
    conn: &mut Conn,
    bench_id: &str,
    run_id: &str,
) -> Result<Option<ResultRecord>, DbError> {
    let rows = conn.query(
        "SELECT solver, model, coefficients_json, std_json, gravity_pass, comparison_json
         FROM results WHERE bench_id = ?1 AND run_id = ?2",
        &[bench_id.into(), run_id.into()],
    )?;
    Ok(rows.first().map(|r| ResultRecord {
        bench_id: bench_id.to_string(),
        run_id: run_id.to_string(),
        solver: r[0].text(),
        model: r[1].text(),
        coefficients: floats(&r[2]),
        std: floats(&r[3]),
        gravity_pass: r[4].opt_int().map(|v| v != 0),
        comparison_json: r[5].text(),
    }))
}

pub(crate) fn stamps(conn: &mut Conn) -> Result<Vec<StampedRun>, DbError> {
    let rows = conn.query(
        "SELECT id, bench_id, state, stamp FROM runs ORDER BY id",
        &[],
    )?;
    Ok(rows
        .iter()
        .map(|r| StampedRun {
            id: r[0].text(),
            bench_id: r[1].text(),
            state: r[2].text(),
            stamp: r[3].text(),
        })
        .collect())
}

pub(crate) fn list_runs(
    conn: &mut Conn,
    filter: &RunFilter,
    limit: usize,
    after: Option<&Cursor>,
) -> Result<crate::Page, DbError> {
    let mut sql = format!("SELECT {RUN_COLUMNS} FROM runs WHERE 1 = 1");
    let mut values: Vec<Value> = Vec::new();
    // With a unit, SQLite is kept from choosing the state's index (most rows match it) by a
    // unary `+`; PostgreSQL plans from statistics.
    let hint = if filter.unit_serial.is_some() && conn.dialect() == Dialect::Sqlite {
        "+"
    } else {
        ""
    };
    let mut condition = |sql_part: String, value: &Option<String>| {
        if let Some(value) = value {
            values.push(Value::Text(value.clone()));
            sql.push_str(&format!(" AND {sql_part} ?{}", values.len()));
        }
    };
    condition("runs.unit_serial =".into(), &filter.unit_serial);
    condition(format!("{hint}runs.state ="), &filter.state);
    condition("runs.plan_name =".into(), &filter.plan_name);
    condition("runs.created_utc >=".into(), &filter.created_after);
    condition("runs.created_utc <".into(), &filter.created_before);
    condition("runs.bench_id =".into(), &filter.bench_id);
    if let Some(cursor) = after {
        values.push(Value::Text(cursor.created_utc.clone()));
        values.push(Value::Text(cursor.id.clone()));
        let (c, i) = (values.len() - 1, values.len());
        sql.push_str(&format!(
            " AND (runs.created_utc < ?{c} OR (runs.created_utc = ?{c} AND runs.id < ?{i}))"
        ));
    }
    sql.push_str(&format!(
        " ORDER BY runs.created_utc DESC, runs.id DESC LIMIT {}",
        limit + 1
    ));
    let rows = conn.query(&sql, &values)?;
    let mut runs: Vec<RunRecord> = rows.iter().map(|r| run_from_row(r)).collect();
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
    conn: &mut Conn,
    unit_serial: &str,
    limit: usize,
) -> Result<Vec<crate::HistoryEntry>, DbError> {
    let hint = if conn.dialect() == Dialect::Sqlite {
        "+"
    } else {
        ""
    };
    let rows = conn.query(
        &format!(
            "SELECT {RUN_COLUMNS}, results.solver, results.model, results.coefficients_json,
                    results.std_json, results.gravity_pass, results.comparison_json
             FROM runs JOIN results
               ON results.bench_id = runs.bench_id AND results.run_id = runs.id
             WHERE runs.unit_serial = ?1 AND {hint}runs.state = 'completed'
               AND {hint}runs.is_check = 0
             ORDER BY runs.created_utc DESC, runs.id DESC LIMIT ?2"
        ),
        &[unit_serial.into(), Value::Int(limit as i64)],
    )?;
    let mut entries: Vec<crate::HistoryEntry> = rows
        .iter()
        .map(|row| {
            let run = run_from_row(row);
            let result = crate::ResultRecord {
                bench_id: run.bench_id.clone(),
                run_id: run.id.clone(),
                solver: row[12].text(),
                model: row[13].text(),
                coefficients: floats(&row[14]),
                std: floats(&row[15]),
                gravity_pass: row[16].opt_int().map(|v| v != 0),
                comparison_json: row[17].text(),
            };
            crate::HistoryEntry { run, result }
        })
        .collect();
    entries.reverse();
    for entry in &mut entries {
        instruments_of(conn, &mut entry.run)?;
    }
    Ok(entries)
}

pub(crate) fn unit_checks(
    conn: &mut Conn,
    unit_serial: &str,
    limit: usize,
) -> Result<Vec<RunRecord>, DbError> {
    let hint = if conn.dialect() == Dialect::Sqlite {
        "+"
    } else {
        ""
    };
    let rows = conn.query(
        &format!(
            "SELECT {RUN_COLUMNS} FROM runs
             WHERE runs.unit_serial = ?1 AND {hint}runs.is_check = 1
             ORDER BY runs.created_utc DESC, runs.id DESC LIMIT ?2"
        ),
        &[unit_serial.into(), Value::Int(limit as i64)],
    )?;
    let mut runs: Vec<RunRecord> = rows.iter().map(|r| run_from_row(r)).collect();
    runs.reverse();
    Ok(runs)
}
