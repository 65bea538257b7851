//! Issue 13: a bench that lasts for years. The real `tricald` binary under `ulimit -n 256`
//! (soft and hard, so it cannot raise it) on a journal of 1,000 completed runs (copies of one
//! real run's files): it builds its index, lists every run page by page, shows a unit's
//! history, completes a new calibration, and holds a few dozen descriptors, not one per run.
//! Restarted, it reconciles without re-reading the completed runs; with the index deleted, it
//! rebuilds it. Each copy carries 4,000 characters of notes, so that a page of 1,000 runs would
//! pass the 3 MiB a page is kept under: the listing is cut short and continues on the next page.
//! A run whose directory is removed leaves the index at the next start.

mod common;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::process::{all_events, daemon_toml, operate, DaemonProcess, SIM_BENCH_TOML};
use tokio::time::timeout;
use tonic::transport::Channel;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;

/// Runs copied into the journal.
const COPIES: usize = 1000;
/// The open-files limit the daemon runs under.
const OPEN_FILES_LIMIT: u32 = 256;

async fn calibrate(api: &mut BenchClient<Channel>, unit: &str) -> pb::Run {
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: unit.into(),
            operator: "test".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let seen = Arc::new(Mutex::new(Vec::new()));
    timeout(
        Duration::from_secs(60),
        operate(api.clone(), run.id.clone(), 0, seen),
    )
    .await
    .expect("the run ends within 60 s")
    .expect("the operator follows the run");
    let done = common::get_run(api, run.id.clone()).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{done:?}");
    done
}

/// Copies run `source` of `data` into `COPIES` runs `copy-NNNN`, each with its id, a
/// created time one minute apart and one of ten units in its run.json.
fn copy_runs(data: &Path, source: &str) {
    let runs = data.join("runs");
    let from = runs.join(source);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(from.join("run.json")).unwrap()).unwrap();
    for i in 0..COPIES {
        let id = format!("copy-{i:04}");
        let dir = runs.join(&id);
        std::fs::create_dir(&dir).unwrap();
        for file in ["readings.csv", "events.jsonl", "result.json"] {
            std::fs::copy(from.join(file), dir.join(file)).unwrap();
        }
        let mut meta = meta.clone();
        meta["id"] = id.clone().into();
        meta["unit_serial"] = format!("SN-{}", i % 10).into();
        meta["notes"] = format!("copy {i:04}: {}", "a long note. ".repeat(307)).into();
        meta["created_utc"] = format!(
            "2025-01-{:02}T{:02}:{:02}:00Z",
            1 + i / 1440,
            (i / 60) % 24,
            i % 60
        )
        .into();
        std::fs::write(
            dir.join("run.json"),
            serde_json::to_vec_pretty(&meta).unwrap(),
        )
        .unwrap();
    }
}

/// Every run, page by page (pages of `page_size`).
async fn list_all(api: &mut BenchClient<Channel>, page_size: i32) -> (Vec<pb::Run>, usize) {
    let mut runs = Vec::new();
    let mut pages = 0;
    let mut page_token = String::new();
    loop {
        let page = api
            .list_runs(pb::ListRunsRequest {
                page_size,
                page_token,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        pages += 1;
        assert!(page.runs.len() <= page_size as usize);
        let bytes = prost::Message::encoded_len(&page);
        assert!(
            bytes < 3 * 1024 * 1024,
            "a page of {} runs is {bytes} bytes, above 3 MiB",
            page.runs.len()
        );
        runs.extend(page.runs);
        if page.next_page_token.is_empty() {
            return (runs, pages);
        }
        page_token = page.next_page_token;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_runs_under_256_open_files() {
    timeout(Duration::from_secs(240), scenario())
        .await
        .expect("the scenario ends within 240 s");
}

async fn scenario() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");

    // One real calibration, then its files copied 1,000 times.
    let mut first = DaemonProcess::start(dir.path(), "first", daemon_toml, SIM_BENCH_TOML, None);
    let mut api = first.connect().await;
    let source = calibrate(&mut api, "SN-SOURCE").await;
    drop(api);
    assert!(first.terminate().success());
    copy_runs(&data, &source.id);
    std::fs::remove_file(data.join("index.sqlite3")).unwrap();

    // Under 256 open files: the index is built from the journal, every run is listed.
    let mut daemon = DaemonProcess::start(
        dir.path(),
        "limited",
        daemon_toml,
        SIM_BENCH_TOML,
        Some(OPEN_FILES_LIMIT),
    );
    let mut api = timeout(Duration::from_secs(60), daemon.connect())
        .await
        .expect("the daemon answers");
    let limits = std::fs::read_to_string(format!("/proc/{}/limits", daemon.pid())).unwrap();
    let open_files = limits
        .lines()
        .find(|l| l.starts_with("Max open files"))
        .unwrap()
        .to_string();
    assert!(
        open_files.contains(&format!("{OPEN_FILES_LIMIT}")),
        "the daemon runs under the limit: {open_files}"
    );
    let (runs, pages) = list_all(&mut api, 100).await;
    assert_eq!(runs.len(), COPIES + 1, "every run is listed");
    assert_eq!(pages, 11);
    let mut ids: Vec<_> = runs.iter().map(|r| r.id.clone()).collect();
    assert_eq!(
        ids[0], source.id,
        "newest first: the real run is the newest"
    );
    assert_eq!(ids[1], format!("copy-{:04}", COPIES - 1));
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), COPIES + 1, "no run twice across pages");
    assert!(runs
        .iter()
        .all(|r| r.state() == pb::RunState::Completed && r.stops_done == 54));

    // A unit's history in one call: 100 copies of SN-3.
    let history = api
        .get_unit_history(pb::GetUnitHistoryRequest {
            unit_serial: "SN-3".into(),
            limit: 0,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(history.calibrations.len(), COPIES / 10);
    let created: Vec<_> = history
        .calibrations
        .iter()
        .map(|c| c.run.as_ref().unwrap().created_utc.clone())
        .collect();
    assert!(created.windows(2).all(|w| w[0] < w[1]), "oldest first");
    let coefficients = history.calibrations[0].coefficients.clone().unwrap();
    assert_eq!(coefficients.u0_v.len(), 3);
    assert_eq!(coefficients.k_v_per_g.len(), 9);
    assert!(
        (coefficients.k_v_per_g[0] - 1.0).abs() < 0.5,
        "{coefficients:?}"
    );

    // Old runs are read from their journal when asked for, and let go.
    for i in [0, 499, 999] {
        let id = format!("copy-{i:04}");
        let events = all_events(&mut api, &id).await;
        assert!(events.len() > 54, "{id}: {} events", events.len());
        let result = common::get_result(&mut api, id.clone()).await;
        assert_eq!(
            result.run_id, source.id,
            "the copy's result.json names its source"
        );
    }
    let held = daemon.open_descriptors();
    assert!(
        held < 64,
        "the daemon holds {held} descriptors with {} runs in its journal",
        COPIES + 1
    );

    // A new calibration completes, and a check run uses it as the unit's latest.
    let new = calibrate(&mut api, "SN-3").await;
    let history = api
        .get_unit_history(pb::GetUnitHistoryRequest {
            unit_serial: "SN-3".into(),
            limit: 2,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(history.calibrations.len(), 2);
    assert_eq!(history.calibrations[1].run.as_ref().unwrap().id, new.id);
    let held = daemon.open_descriptors();
    assert!(held < 64, "after a run the daemon holds {held} descriptors");
    drop(api);
    assert!(daemon.terminate().success());
    let log = daemon.log_text();
    assert!(
        log.contains("reindexed=1001"),
        "the first start indexed every run:\n{log}"
    );

    // Restarted cleanly: nothing to re-read; every run still listed.
    let mut again = DaemonProcess::start(
        dir.path(),
        "again",
        daemon_toml,
        SIM_BENCH_TOML,
        Some(OPEN_FILES_LIMIT),
    );
    let mut api = again.connect().await;
    // 1,002 runs of about 4 kB each do not fit one page of 3 MiB: cut short, then continued.
    let (runs, pages) = list_all(&mut api, 1000).await;
    assert_eq!(runs.len(), COPIES + 2);
    assert!(
        pages >= 2,
        "a page of 1000 runs with long notes was not cut: {pages} page"
    );
    let mut ids: Vec<_> = runs.iter().map(|r| r.id.clone()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(
        ids.len(),
        COPIES + 2,
        "the cut page loses and repeats no run"
    );
    drop(api);
    assert!(again.terminate().success());
    let log = again.log_text();
    assert!(
        log.contains("reindexed=0"),
        "a clean restart re-reads nothing:\n{log}"
    );

    // A run removed from the journal leaves the index at the next start.
    std::fs::remove_dir_all(data.join("runs/copy-0500")).unwrap();
    let mut pruned = DaemonProcess::start(
        dir.path(),
        "pruned",
        daemon_toml,
        SIM_BENCH_TOML,
        Some(OPEN_FILES_LIMIT),
    );
    let mut api = pruned.connect().await;
    let (runs, _) = list_all(&mut api, 100).await;
    assert_eq!(runs.len(), COPIES + 1);
    assert!(
        !runs.iter().any(|r| r.id == "copy-0500"),
        "the removed run is not listed"
    );
    let gone = api
        .get_run(pb::GetRunRequest {
            run_id: "copy-0500".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(gone.code(), tonic::Code::NotFound, "{gone:?}");
    drop(api);
    assert!(pruned.terminate().success());
    let log = pruned.log_text();
    assert!(
        log.contains("removed=1"),
        "the reconciliation says so:\n{log}"
    );
}
