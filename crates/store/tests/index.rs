//! The store against a real SQLite file and a real PostgreSQL server, with the same calls:
//! upserts, keyset paging with filters, a unit's history across benches, clean and unclean
//! reopen, and a schema from the future.

use std::time::Duration;

use trical_store::{Cursor, Index, OpenState, ResultRecord, RunFilter, RunRecord, StoreError};
use trical_testkit::PgCluster;

fn sqlite() -> (tempfile::TempDir, Index) {
    let tmp = tempfile::tempdir().unwrap();
    let (index, state) = Index::open(&tmp.path().join("index.sqlite3")).unwrap();
    assert_eq!(state, OpenState::Created);
    (tmp, index)
}

fn postgres(cluster: &PgCluster) -> Index {
    Index::connect_postgres(&cluster.url(), None, Duration::from_secs(10), None).unwrap()
}

fn run(i: usize, unit: &str, state: &str) -> RunRecord {
    RunRecord {
        id: format!("run-{i:05}"),
        bench_id: "bench-a".to_string(),
        unit_serial: unit.to_string(),
        state: state.to_string(),
        plan_name: if i % 5 == 0 { "check" } else { "standard" }.to_string(),
        solver: "closed-form".to_string(),
        is_check: i % 5 == 0,
        // Two runs share each second, so the id breaks ties.
        created_utc: format!("2026-01-01T00:{:02}:{:02}Z", (i / 2) / 60, (i / 2) % 60),
        stops_done: 54,
        stops_total: 54,
        instruments: vec![("dmm_x".to_string(), format!("HP,34401A,{i}"))],
        summary: serde_json::json!({ "id": format!("run-{i:05}") }),
        stamp: format!("stamp-{i}"),
    }
}

fn result(id: &str, value: f64) -> ResultRecord {
    ResultRecord {
        bench_id: "bench-a".to_string(),
        run_id: id.to_string(),
        solver: "closed-form".to_string(),
        model: "linear".to_string(),
        coefficients: vec![value; 12],
        std: vec![1e-6; 12],
        gravity_pass: Some(true),
        comparison_json: format!("{{\"run\":\"{id}\"}}"),
    }
}

#[test]
fn pages_cover_every_run_once_in_order_with_filters_on_sqlite() {
    let (_tmp, index) = sqlite();
    pages_cover_every_run_once_in_order_with_filters(&index);
}

#[test]
fn pages_cover_every_run_once_in_order_with_filters_on_postgres() {
    let cluster = PgCluster::start();
    pages_cover_every_run_once_in_order_with_filters(&postgres(&cluster));
}

fn pages_cover_every_run_once_in_order_with_filters(index: &Index) {
    let runs: Vec<_> = (0..250)
        .map(|i| {
            let unit = if i % 2 == 0 { "SN-A" } else { "SN-B" };
            (run(i, unit, "completed"), None)
        })
        .collect();
    index.upsert_many(&runs).unwrap();
    assert_eq!(index.run_count().unwrap(), 250);

    let mut seen = Vec::new();
    let mut after: Option<Cursor> = None;
    loop {
        let page = index
            .list_runs(&RunFilter::default(), 100, after.as_ref())
            .unwrap();
        assert!(page.runs.len() <= 100);
        seen.extend(page.runs.iter().map(|r| r.id.clone()));
        match page.next {
            // The token is what a client carries between calls.
            Some(next) => after = Some(Cursor::from_token(&next.to_token()).unwrap()),
            None => break,
        }
    }
    let expected: Vec<_> = (0..250).rev().map(|i| format!("run-{i:05}")).collect();
    assert_eq!(seen, expected);

    let only_a = index
        .list_runs(
            &RunFilter {
                unit_serial: Some("SN-A".to_string()),
                created_after: Some("2026-01-01T00:01:00Z".to_string()),
                ..RunFilter::default()
            },
            1000,
            None,
        )
        .unwrap();
    assert!(only_a.next.is_none());
    // Runs 120..249 are created at or after 00:01:00; the even ones are SN-A.
    assert_eq!(only_a.runs.len(), 65);
    assert!(only_a.runs.iter().all(|r| r.unit_serial == "SN-A"));
    assert_eq!(
        only_a.runs[0].instruments,
        [("dmm_x".to_string(), "HP,34401A,248".to_string())]
    );
}

#[test]
fn history_on_sqlite() {
    let (_tmp, index) = sqlite();
    history_is_the_units_completed_calibrations_with_results_oldest_first(&index);
}

#[test]
fn history_on_postgres_across_benches_and_two_clients() {
    let cluster = PgCluster::start();
    let index = postgres(&cluster);
    history_is_the_units_completed_calibrations_with_results_oldest_first(&index);
    // A second client (another bench's daemon) sees the same history, and its own runs join it.
    let other = postgres(&cluster);
    let mut b_run = run(21, "SN-H", "completed");
    b_run.bench_id = "bench-b".into();
    b_run.created_utc = "2026-06-01T00:00:00Z".into();
    other.upsert_run(&b_run).unwrap();
    let mut b_result = result("run-00021", 21.0);
    b_result.bench_id = "bench-b".into();
    other.upsert_result(&b_result).unwrap();
    let latest = index.latest_calibration("SN-H").unwrap().unwrap();
    assert_eq!(
        (latest.run.bench_id.as_str(), latest.run.id.as_str()),
        ("bench-b", "run-00021")
    );
    assert_eq!(latest.result.coefficients, vec![21.0; 12]);
    // Runs of one bench, or of all.
    let only_b = index
        .list_runs(
            &RunFilter {
                bench_id: Some("bench-b".into()),
                ..RunFilter::default()
            },
            100,
            None,
        )
        .unwrap();
    assert_eq!(only_b.runs.len(), 1);
    assert_eq!(index.run_count().unwrap(), 14);
}

fn history_is_the_units_completed_calibrations_with_results_oldest_first(index: &Index) {
    for i in 1..=12 {
        let state = if i == 7 { "aborted" } else { "completed" };
        index.upsert_run(&run(i, "SN-H", state)).unwrap();
        if i != 3 {
            index
                .upsert_result(&result(&format!("run-{i:05}"), i as f64))
                .unwrap();
        }
    }
    index.upsert_run(&run(13, "SN-OTHER", "completed")).unwrap();
    index.upsert_result(&result("run-00013", 13.0)).unwrap();
    let history = index.unit_history("SN-H", 100).unwrap();
    let ids: Vec<_> = history.iter().map(|e| e.run.id.as_str()).collect();
    // Not 3 (no result), 5 and 10 (check runs), 7 (aborted), 13 (another unit).
    assert_eq!(
        ids,
        [
            "run-00001",
            "run-00002",
            "run-00004",
            "run-00006",
            "run-00008",
            "run-00009",
            "run-00011",
            "run-00012"
        ]
    );
    assert_eq!(history[2].result.coefficients, vec![4.0; 12]);
    let latest = |index: &Index| index.latest_calibration("SN-H").unwrap().map(|e| e.run.id);
    assert_eq!(latest(index).as_deref(), Some("run-00012"));
    assert_eq!(index.latest_calibration("nobody").unwrap(), None);
    assert_eq!(index.unit_history("SN-H", 2).unwrap().len(), 2);
    let checks: Vec<_> = index
        .unit_checks("SN-H", 10)
        .unwrap()
        .into_iter()
        .map(|r| r.id)
        .collect();
    assert_eq!(checks, ["run-00005", "run-00010"]);
    index.remove_run("bench-a", "run-00012").unwrap();
    assert_eq!(latest(index).as_deref(), Some("run-00011"));
    assert_eq!(index.result("bench-a", "run-00012").unwrap(), None);
    assert_eq!(
        index
            .result("bench-a", "run-00011")
            .unwrap()
            .unwrap()
            .coefficients,
        vec![11.0; 12]
    );
    index.upsert_run(&run(12, "SN-H", "completed")).unwrap();
}

#[test]
fn reopening_tells_a_clean_close_from_a_crash_and_refuses_a_newer_schema() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("index.sqlite3");
    {
        let (index, _) = Index::open(&path).unwrap();
        index.upsert_run(&run(1, "SN", "running")).unwrap();
        // Dropped without close_cleanly: as a crash leaves it.
    }
    {
        let (index, state) = Index::open(&path).unwrap();
        assert_eq!(state, OpenState::Unclean);
        let stamps = index.stamps().unwrap();
        assert_eq!(stamps.len(), 1);
        assert_eq!(stamps[0].state, "running");
        index.close_cleanly().unwrap();
    }
    {
        let (index, state) = Index::open(&path).unwrap();
        assert_eq!(state, OpenState::Clean);
        assert_eq!(
            index.run(None, "run-00001").unwrap().unwrap().unit_serial,
            "SN"
        );
        index.clear().unwrap();
        assert_eq!(index.run_count().unwrap(), 0);
    }
    assert!(set_schema_version_99(&path).success());
    match Index::open(&path) {
        Err(e @ StoreError::TooNew { found: 99, .. }) => {
            assert!(e.to_string().contains("rebuild it from the journal"), "{e}")
        }
        other => panic!("a newer schema was accepted: {other:?}"),
    }
}

/// Sets the file's schema version to 99, as a future trical would leave it.
fn set_schema_version_99(path: &std::path::Path) -> std::process::ExitStatus {
    // The sqlite3 shell may be absent; python's sqlite3 module is always there.
    std::process::Command::new("python3")
        .args([
            "-c",
            "import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); c.execute(\"UPDATE store_meta SET value='99' WHERE key='schema_version'\"); c.commit()",
        ])
        .arg(path)
        .status()
        .unwrap()
}

#[test]
fn tls_when_the_url_requires_it_with_the_servers_certificate_verified() {
    let cluster = PgCluster::start_tls();
    let timeout = Duration::from_secs(10);
    let tls = Index::connect_postgres(&cluster.tls_url(), None, timeout, Some(cluster.ca_cert()))
        .unwrap();
    assert!(tls.is_tls().unwrap(), "sslmode=require gives TLS");
    tls.upsert_run(&run(1, "SN-TLS", "completed")).unwrap();
    assert_eq!(tls.run_count().unwrap(), 1);
    // Without sslmode=require: plain TCP, as PostgreSQL's `prefer` falls back to.
    let plain = Index::connect_postgres(&cluster.url(), None, timeout, None).unwrap();
    assert!(!plain.is_tls().unwrap());
    // A server whose certificate nothing trusts is refused, naming the database.
    let untrusted = Index::connect_postgres(&cluster.tls_url(), None, timeout, None).unwrap_err();
    assert!(
        untrusted
            .to_string()
            .starts_with("postgres://trical@localhost:"),
        "{untrusted}"
    );
    let missing = Index::connect_postgres(
        &cluster.tls_url(),
        None,
        timeout,
        Some(std::path::Path::new("/nonexistent/ca.pem")),
    )
    .unwrap_err();
    assert!(
        missing
            .to_string()
            .contains("cannot read the CA certificates"),
        "{missing}"
    );
}
