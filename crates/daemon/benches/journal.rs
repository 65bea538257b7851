//! The long-journal benchmark (issue 13): the real `tricald` binary (`CARGO_BIN_EXE_tricald`)
//! on a journal of many completed runs. A plain binary (`harness = false`) that prints its
//! numbers; `cargo bench -p tricald --bench journal` runs it with 50,000 runs (about two
//! minutes and 0.5 GB of disk), `-- --runs N` with N.
//!
//! The journal: one real standard calibration run on the simulated bench, then its files
//! repeated N times (`run.json` written per run with its own id, unit and time; `readings.csv`,
//! `events.jsonl` and `result.json` hard-linked, which the daemon cannot tell from copies and
//! which keeps the disk use small). Units: N / 20 of them, so a unit has 20 calibrations.
//!
//! Measured:
//! 1. the first start, which builds the index from the journal (time to the first answered
//!    `GetBench`);
//! 2. a start on a clean index (after a graceful stop): time to SERVING, and the idle RSS two
//!    seconds later (goals: < 2 s, < 50 MB);
//! 3. `ListRuns` pages of 100 (the first page, and pages deep in the list through their
//!    tokens), a unit's history (`GetUnitHistory`, 20 calibrations), `GetRun` of an old run:
//!    mean and worst round trip on a warm connection, client side (goals: a page < 20 ms, a
//!    history < 100 ms);
//! 4. a new standard calibration on that journal (under `ulimit -n 1024`): it completes;
//! 5. a start after `kill -9` (an unclean index: every run's stamp is checked).

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::process::{daemon_toml, operate, DaemonProcess, SIM_BENCH_TOML};
use tonic::transport::Channel;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;

/// Calibrations per unit in the generated journal.
const RUNS_PER_UNIT: usize = 20;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1))
        .map(|n| n.parse().expect("--runs N"))
        .unwrap_or(50_000);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(bench(runs));
}

async fn calibrate(api: &mut BenchClient<Channel>) -> String {
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-SOURCE".into(),
            operator: "bench".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    operate(
        api.clone(),
        run.id.clone(),
        0,
        Arc::new(Mutex::new(Vec::new())),
    )
    .await
    .unwrap();
    run.id
}

/// `n` runs from the files of run `source` (see the module's docs).
fn generate(data: &Path, source: &str, n: usize) {
    let runs = data.join("runs");
    let from = runs.join(source);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(from.join("run.json")).unwrap()).unwrap();
    let units = (n / RUNS_PER_UNIT).max(1);
    for i in 0..n {
        let id = format!("20250101T000000Z-gen{i:06}");
        let dir = runs.join(&id);
        std::fs::create_dir(&dir).unwrap();
        for file in ["readings.csv", "events.jsonl", "result.json"] {
            std::fs::hard_link(from.join(file), dir.join(file)).unwrap();
        }
        let mut meta = meta.clone();
        meta["id"] = id.clone().into();
        meta["unit_serial"] = format!("SN-{:05}", i % units).into();
        let minutes = i as u64 * 7;
        meta["created_utc"] = format!(
            "2025-{:02}-{:02}T{:02}:{:02}:00Z",
            1 + (minutes / (60 * 24 * 28)) % 12,
            1 + (minutes / (60 * 24)) % 28,
            (minutes / 60) % 24,
            minutes % 60
        )
        .into();
        std::fs::write(dir.join("run.json"), serde_json::to_vec(&meta).unwrap()).unwrap();
    }
}

/// Starts the daemon and waits for its first answered `GetBench`: (process, client, seconds).
async fn start(dir: &Path, name: &str) -> (DaemonProcess, BenchClient<Channel>, f64) {
    let t0 = Instant::now();
    let mut daemon = DaemonProcess::start(dir, name, daemon_toml, SIM_BENCH_TOML, Some(1024));
    let api = tokio::time::timeout(Duration::from_secs(600), daemon.connect())
        .await
        .expect("the daemon answers within 10 minutes");
    (daemon, api, t0.elapsed().as_secs_f64())
}

fn rss_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Mean and worst milliseconds of `n` calls of `call`.
async fn time_calls<F, Fut>(n: usize, mut call: F) -> (f64, f64)
where
    F: FnMut(usize) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    call(0).await;
    let (mut total, mut worst) = (0.0, 0.0f64);
    for i in 0..n {
        let t0 = Instant::now();
        call(i).await;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        total += ms;
        worst = worst.max(ms);
    }
    (total / n as f64, worst)
}

async fn bench(n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    println!("long journal: {n} completed standard runs (files of one real run)");

    let (mut first, mut api, _) = start(dir.path(), "source").await;
    let source = calibrate(&mut api).await;
    drop(api);
    first.terminate();
    let t0 = Instant::now();
    generate(&data, &source, n);
    println!("  generated in {:.1} s", t0.elapsed().as_secs_f64());
    std::fs::remove_file(data.join("index.sqlite3")).unwrap();

    let (mut building, api, build_s) = start(dir.path(), "build").await;
    drop(api);
    building.terminate();
    println!("  first start, index built from the journal: {build_s:.2} s to SERVING");

    let (mut daemon, mut api, serving_s) = start(dir.path(), "clean").await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let rss = rss_mb(daemon.pid());
    let descriptors = daemon.open_descriptors();
    println!(
        "  start on a clean index: {serving_s:.3} s to SERVING (goal < 2 s); idle RSS {rss:.1} MB \
         (goal < 50 MB); {descriptors} open descriptors"
    );

    let first_page = pb::ListRunsRequest {
        page_size: 100,
        ..Default::default()
    };
    let (mean, worst) = time_calls(100, |_| {
        let mut api = api.clone();
        let request = first_page.clone();
        async move {
            let page = api.list_runs(request).await.unwrap().into_inner();
            assert_eq!(page.runs.len(), 100);
        }
    })
    .await;
    println!(
        "  ListRuns, first page of 100: {mean:.2} ms mean, {worst:.2} ms worst (goal < 20 ms)"
    );

    // Tokens of pages deep in the list (every 10th page).
    let mut tokens = Vec::new();
    let mut token = String::new();
    let walk = Instant::now();
    let mut pages = 0;
    loop {
        let page = api
            .list_runs(pb::ListRunsRequest {
                page_size: 100,
                page_token: token.clone(),
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        pages += 1;
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
        if pages % 10 == 0 {
            tokens.push(token.clone());
        }
    }
    let walk_s = walk.elapsed().as_secs_f64();
    println!("  every run through {pages} pages of 100: {walk_s:.2} s");
    let (mean, worst) = time_calls(100, |i| {
        let mut api = api.clone();
        let token = tokens[i % tokens.len().max(1)].clone();
        async move {
            api.list_runs(pb::ListRunsRequest {
                page_size: 100,
                page_token: token,
                ..Default::default()
            })
            .await
            .unwrap();
        }
    })
    .await;
    println!("  ListRuns, a page of 100 deep in the list: {mean:.2} ms mean, {worst:.2} ms worst");

    let units = (n / RUNS_PER_UNIT).max(1);
    let (mean, worst) = time_calls(100, |i| {
        let mut api = api.clone();
        async move {
            let history = api
                .get_unit_history(pb::GetUnitHistoryRequest {
                    unit_serial: format!("SN-{:05}", (i * 37) % units),
                    limit: 0,
                })
                .await
                .unwrap()
                .into_inner();
            assert_eq!(history.calibrations.len(), n.min(RUNS_PER_UNIT));
        }
    })
    .await;
    println!(
        "  GetUnitHistory ({} calibrations): {mean:.2} ms mean, {worst:.2} ms worst (goal < 100 ms)",
        n.min(RUNS_PER_UNIT)
    );
    let (mean, worst) = time_calls(100, |i| {
        let mut api = api.clone();
        async move {
            api.get_run(pb::GetRunRequest {
                run_id: format!("20250101T000000Z-gen{:06}", (i * 7919) % n),
            })
            .await
            .unwrap();
        }
    })
    .await;
    println!("  GetRun of an old run: {mean:.2} ms mean, {worst:.2} ms worst");
    let rss_after = rss_mb(daemon.pid());
    println!("  RSS after the queries: {rss_after:.1} MB");
    let t0 = Instant::now();
    let new_run = calibrate(&mut api).await;
    let done = api
        .get_run(pb::GetRunRequest {
            run_id: new_run.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(done.state(), pb::RunState::Completed);
    println!(
        "  a new standard calibration under ulimit -n 1024 with {n} runs in the journal: \
         completed in {:.1} s, {} descriptors open after it, RSS {:.1} MB",
        t0.elapsed().as_secs_f64(),
        daemon.open_descriptors(),
        rss_mb(daemon.pid())
    );
    drop(api);
    daemon.kill();

    let (mut unclean, api, unclean_s) = start(dir.path(), "unclean").await;
    println!("  start after kill -9 (every run's stamp checked): {unclean_s:.2} s to SERVING");
    drop(api);
    unclean.terminate();
}
