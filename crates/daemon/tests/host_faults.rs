//! The bench's own computer: a data disk that fills up mid-run (a real tmpfs the test mounts),
//! and a write or fsync failing in each of the run's files (`trical_journal::faults`, for the
//! cases a real disk stages only by chance). Each time the run is SUSPENDED naming the file
//! and the OS error, nothing is published that the journal does not hold, and once the disk
//! takes writes again the run resumes by itself and completes 54/54: every stop recorded once,
//! the events gapless, the live stream equal to the journal.

mod common;

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use prost::Message;
use trical_journal::faults::{self, Op};
use trical_proto::v1 as pb;
use trical_testkit::tmpfs::{fill, Tmpfs};

use common::{
    bench, client, config, config_text, daemon, operate, wait_for_state, wait_for_stops, Stand,
};

/// The test configuration, with a suspend limit long enough to wait out a full disk.
fn config_text_for_faults() -> String {
    config_text(Stand::Manual, "").replace("suspend_limit_s = 3.0", "suspend_limit_s = 30.0")
}

/// The events journalled for the run, as a daemon started afresh on the data directory replays
/// them (from `events.jsonl`); the first daemon is shut down first.
async fn journalled_events(
    running: tricald::api::server::RunningDaemon,
    config: &tricald::config::Config,
    bench: &Arc<trical_sim::RunningBench>,
    run_id: &str,
) -> Vec<pb::RunEvent> {
    running.shutdown().await;
    let again = daemon(config, bench).await;
    let mut api = client(&again).await;
    common::process::all_events(&mut api, run_id).await
}

fn readings_rows(data_dir: &Path, run_id: &str) -> Vec<String> {
    let text = std::fs::read_to_string(data_dir.join("runs").join(run_id).join("readings.csv"))
        .expect("readings.csv");
    text.lines()
        .skip(1)
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(str::to_string)
        .collect()
}

/// What every fault must leave: 54 stops each recorded once, events 1..n without a gap, and
/// every event seen live exactly as the journal holds it (nothing published that is not on
/// disk), the journal holding no event the watcher missed.
fn assert_whole(data_dir: &Path, run_id: &str, live: &[pb::RunEvent], journal: &[pb::RunEvent]) {
    for (i, e) in live.iter().enumerate() {
        assert_eq!(e.seq, i as u64 + 1, "live events are gapless");
    }
    assert_eq!(
        journal.len(),
        live.len(),
        "the journal holds every event seen live, and no other"
    );
    for (j, l) in journal.iter().zip(live) {
        assert_eq!(
            j.encode_to_vec(),
            l.encode_to_vec(),
            "seq {}: journal {j:?}\nlive {l:?}",
            l.seq
        );
    }
    let mut recorded: Vec<(String, u32, u32)> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::StopRecorded(r)) => r
                .stop
                .as_ref()
                .map(|s| (s.mounting.clone(), s.pass, s.position)),
            _ => None,
        })
        .collect();
    assert_eq!(recorded.len(), 54, "54 stops recorded");
    recorded.sort();
    recorded.dedup();
    assert_eq!(recorded.len(), 54, "each stop recorded once");
    assert_eq!(
        readings_rows(data_dir, run_id).len(),
        54,
        "54 rows in readings.csv"
    );
}

async fn start_standard(
    api: &mut pb::bench_client::BenchClient<tonic::transport::Channel>,
    unit: &str,
) -> pb::Run {
    api.start_run(pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: "test".into(),
        plan: "standard".into(),
        ..Default::default()
    })
    .await
    .unwrap()
    .into_inner()
}

/// Waits until the run is SUSPENDED; returns it then.
async fn wait_suspended(
    api: &mut pb::bench_client::BenchClient<tonic::transport::Channel>,
    run_id: &str,
) -> pb::Run {
    wait_for_state(
        api,
        run_id,
        pb::RunState::Suspended,
        Duration::from_secs(30),
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_data_disk_that_fills_mid_run_suspends_it_and_it_resumes_once_space_is_freed() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount(&data, 16 * 1024);
    let bench = bench(dir.path(), Stand::Manual);
    let config = config(dir.path(), &config_text_for_faults());
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = start_standard(&mut api, "SN-FULL").await;
    let watcher = tokio::spawn(operate(
        client(&running).await,
        Arc::clone(&bench),
        run.id.clone(),
    ));
    wait_for_stops(&mut api, &run.id, 12, Duration::from_secs(60)).await;

    let filler = data.join("filler.bin");
    fill(&filler);
    let suspended = wait_suspended(&mut api, &run.id).await;
    assert!(
        suspended.last_fault.contains("data disk full")
            && (suspended.last_fault.contains("No space left on device")
                || suspended.last_fault.contains("disk is full")),
        "the reason names the disk's state and the OS error: {:?}",
        suspended.last_fault
    );
    assert!(
        suspended.last_fault.contains(&data.display().to_string()),
        "and the file: {:?}",
        suspended.last_fault
    );
    // While full, the run stays suspended and records nothing.
    let stops = suspended.stops_done;
    tokio::time::sleep(Duration::from_millis(800)).await;
    let still = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(still.state(), pb::RunState::Suspended, "{still:?}");
    assert_eq!(still.stops_done, stops);
    // Resume asks for a retry now (a run suspended for its disk has its engine): still full,
    // so still suspended, with the same reason.
    let resumed = api
        .resume_run(pb::ResumeRunRequest {
            run_id: run.id.clone(),
        })
        .await
        .expect("resume retries a run suspended for its disk")
        .into_inner();
    assert_eq!(resumed.state(), pb::RunState::Suspended, "{resumed:?}");
    tokio::time::sleep(Duration::from_millis(100)).await;
    let after = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(after.state(), pb::RunState::Suspended);
    assert_eq!(after.stops_done, stops);

    std::fs::remove_file(&filler).unwrap();
    let live = tokio::time::timeout(Duration::from_secs(120), watcher)
        .await
        .expect("the run ends once space is back")
        .unwrap();
    let done = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(done.stops_done, 54);
    let texts: Vec<String> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Fault(t) | pb::run_event::Kind::Recovered(t)) => {
                Some(t.clone())
            }
            _ => None,
        })
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t.contains("data disk full") && t.contains("suspended")),
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("the data disk takes writes again")),
        "{texts:?}"
    );
    drop(api);
    let journal = journalled_events(running, &config, &bench, &run.id).await;
    assert_whole(&data, &run.id, &live, &journal);
}

/// A standard run in which, after 10 stops, the next `times` `op`s on `file` fail with
/// `errno` (and, when given, a second fault at the same time).
async fn run_with_injected(faults_to_inject: &[(&str, Op, i32, u32)], says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let config = config(dir.path(), &config_text_for_faults());
    let data = config.storage.data_dir.clone();
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = start_standard(&mut api, "SN-INJECT").await;
    let watcher = tokio::spawn(operate(
        client(&running).await,
        Arc::clone(&bench),
        run.id.clone(),
    ));
    wait_for_stops(&mut api, &run.id, 10, Duration::from_secs(60)).await;
    for (file, op, errno, times) in faults_to_inject {
        faults::inject(&data, file, *op, *errno, *times);
    }
    let live = tokio::time::timeout(Duration::from_secs(120), watcher)
        .await
        .expect("the run ends")
        .unwrap();
    assert_eq!(
        faults::remaining(&data),
        0,
        "every injected failure was met"
    );
    let done = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(done.stops_done, 54, "{done:?}");
    let faults_seen: Vec<&str> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Fault(t)) => Some(t.as_str()),
            _ => None,
        })
        .collect();
    assert!(
        faults_seen
            .iter()
            .any(|t| t.contains(says) && t.contains("suspended")),
        "a fault naming {says:?}: {faults_seen:?}"
    );
    let states: Vec<pb::RunState> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::StateChanged(s)) => pb::RunState::try_from(*s).ok(),
            _ => None,
        })
        .collect();
    assert!(states.contains(&pb::RunState::Suspended), "{states:?}");
    assert_eq!(states.last(), Some(&pb::RunState::Completed));
    drop(api);
    let journal = journalled_events(running, &config, &bench, &run.id).await;
    assert_whole(&data, &run.id, &live, &journal);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_write_of_the_events_suspends_the_run_until_it_takes() {
    run_with_injected(
        &[("events.jsonl", Op::Write, 28, 3)],
        "events.jsonl: No space left on device",
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_fsync_of_the_events_holds_them_until_they_are_read_back_and_synced() {
    run_with_injected(&[("events.jsonl", Op::Sync, 5, 2)], "data disk I/O error").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_write_of_the_readings_takes_the_stop_again() {
    run_with_injected(
        &[("readings.csv", Op::Write, 28, 2)],
        "readings.csv: No space left on device",
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_fsync_of_the_readings_takes_the_stop_again() {
    run_with_injected(&[("readings.csv", Op::Sync, 5, 1)], "readings.csv").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_rewrite_of_run_json_is_retried_with_the_rest() {
    // The events' failure suspends the run; the suspension's run.json fails twice more.
    run_with_injected(
        &[
            ("events.jsonl", Op::Write, 30, 1),
            ("run.json", Op::Write, 30, 2),
        ],
        "data disk read-only",
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_write_of_the_index_suspends_the_run_until_it_takes() {
    run_with_injected(
        &[(trical_store::INDEX_FILE, Op::Write, 28, 2)],
        trical_store::INDEX_FILE,
    )
    .await;
}

/// `GET /metrics` of the daemon, as text.
async fn scrape(addr: std::net::SocketAddr) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream
        .write_all(b"GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n")
        .await
        .unwrap();
    let mut text = String::new();
    stream.read_to_string(&mut text).await.unwrap();
    text
}

/// The value of an unlabelled gauge in a scrape.
fn gauge(scrape: &str, name: &str) -> f64 {
    scrape
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name} ")))
        .unwrap_or_else(|| panic!("{name} in the scrape"))
        .trim()
        .parse()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_the_data_disk_has_no_room_for_is_refused_with_the_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount(&data, 1024);
    let bench = bench(dir.path(), Stand::Manual);
    let text = format!(
        "{}\n[metrics]\nlisten = \"127.0.0.1:0\"\n",
        config_text_for_faults()
    );
    let config = config(dir.path(), &text);
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let info = api
        .get_bench(pb::GetBenchRequest {})
        .await
        .unwrap()
        .into_inner();
    assert_eq!(info.data_dir, data.display().to_string());
    assert_eq!(info.data_disk_total_bytes, 1024 * 1024);
    assert!(
        info.data_disk_free_bytes > 0 && info.data_disk_free_bytes < info.data_disk_total_bytes,
        "{info:?}"
    );
    let metrics = scrape(running.metrics_addr.unwrap()).await;
    assert_eq!(
        gauge(&metrics, "trical_data_disk_total_bytes"),
        (1024 * 1024) as f64
    );
    let free = gauge(&metrics, "trical_data_disk_free_bytes");
    assert!(
        (free - info.data_disk_free_bytes as f64).abs() < 256.0 * 1024.0,
        "{free}"
    );
    // A standard run asks for 2 x (0.5 MB + 54 x 3 kB) = 1.3 MB: more than the disk has.
    let status = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-ROOM".into(),
            operator: "test".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .expect_err("no room for the run");
    assert_eq!(status.code(), tonic::Code::FailedPrecondition, "{status:?}");
    let says = status.message();
    assert!(says.contains(&data.display().to_string()), "{says}");
    assert!(says.contains("free of 1.0 MB"), "{says}");
    assert!(says.contains("54 stops needs about 1.3 MB"), "{says}");
    let runs = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(runs.runs.is_empty(), "no run was made");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_running_run_warns_when_the_data_disk_runs_low() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount(&data, 16 * 1024);
    let bench = bench(dir.path(), Stand::Manual);
    // Warn below 15 MB: the 16 MiB disk is below it once the run has written a little.
    let text = config_text_for_faults().replace(
        "data_dir = \"data\"",
        "data_dir = \"data\"\nlow_space_warning_mb = 16.7",
    );
    let config = config(dir.path(), &text);
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = start_standard(&mut api, "SN-LOW").await;
    let live = operate(client(&running).await, Arc::clone(&bench), run.id.clone()).await;
    let warnings: Vec<&str> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Warning(t)) => Some(t.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        warnings.len(),
        1,
        "one warning while the space stays low: {warnings:?}"
    );
    assert!(warnings[0].starts_with("data disk low: "), "{warnings:?}");
    assert!(
        warnings[0].contains("(warning below 16.7 MB)"),
        "{warnings:?}"
    );
    let done = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(done.stops_done, 54);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_data_directory_is_refused_at_start_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount_read_only(&data);
    let bench = bench(dir.path(), Stand::Manual);
    let config = config(dir.path(), &config_text_for_faults());
    let err = match tricald::api::server::start(
        &config,
        tricald::api::server::StartOptions {
            sim: Some(Arc::clone(&bench)),
            listen: Some("127.0.0.1:0".parse().unwrap()),
            ..Default::default()
        },
    )
    .await
    {
        Ok(_) => panic!("a read-only data directory must be refused"),
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains(&format!(
            "the data directory {} cannot be written",
            data.display()
        )),
        "{err}"
    );
    assert!(
        err.contains("data disk read-only") && err.contains("Read-only file system"),
        "{err}"
    );
}

/// A disk fault is seen where an operator looks (`/metrics`, the index's list of runs, the
/// `[notify]` hook) and, past `[faults] suspend_limit_s`, fails the run with the reason; what
/// was recorded stays on disk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disk_fault_reaches_metrics_index_and_notify_and_past_the_limit_fails_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount(&data, 16 * 1024);
    let notified = dir.path().join("notified.jsonl");
    let hook = dir.path().join("notify.sh");
    std::fs::write(
        &hook,
        format!(
            "#!/bin/sh\ncat >> '{}'\necho >> '{}'\n",
            notified.display(),
            notified.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&hook, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let text = format!(
        "{}\n[metrics]\nlisten = \"127.0.0.1:0\"\n[notify]\ncommand = [\"{}\"]\n",
        config_text(Stand::Manual, ""),
        hook.display()
    );
    let config = config(dir.path(), &text);
    assert_eq!(config.faults.suspend_limit_s, 3.0);
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = start_standard(&mut api, "SN-LIMIT").await;
    let _watcher = tokio::spawn(operate(
        client(&running).await,
        Arc::clone(&bench),
        run.id.clone(),
    ));
    wait_for_stops(&mut api, &run.id, 5, Duration::from_secs(60)).await;
    let filler = data.join("filler.bin");
    fill(&filler);
    let suspended = wait_suspended(&mut api, &run.id).await;
    assert!(
        suspended.last_fault.contains("data disk full"),
        "{}",
        suspended.last_fault
    );

    // /metrics: the run's state is suspended, and the suspension is counted.
    let metrics = scrape(running.metrics_addr.unwrap()).await;
    assert!(
        metrics.contains("trical_run_state{state=\"suspended\"} 1"),
        "{}",
        metrics
            .lines()
            .filter(|l| l.starts_with("trical_run_state"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    // The index (ListRuns) lists the run as suspended.
    let listed = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    let entry = listed
        .runs
        .iter()
        .find(|r| r.id == run.id)
        .expect("the run is listed");
    assert_eq!(entry.state(), pb::RunState::Suspended, "{entry:?}");

    // Past the limit (3 s), still full: the run fails, naming the limit and the disk.
    let failed = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Failed,
        Duration::from_secs(30),
    )
    .await;
    assert!(
        failed.last_fault.contains("suspend limit") && failed.last_fault.contains("data disk full"),
        "{}",
        failed.last_fault
    );
    std::fs::remove_file(&filler).unwrap();
    // The hook heard the suspension and the failure (it runs outside the full disk).
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let heard = loop {
        let heard = std::fs::read_to_string(&notified).unwrap_or_default();
        if heard.contains("FAILED")
            || heard.contains("failed")
            || std::time::Instant::now() > deadline
        {
            break heard;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(
        heard.contains("data disk full"),
        "the hook's events: {heard}"
    );
    assert!(
        heard.to_lowercase().contains("suspend"),
        "the hook's events: {heard}"
    );
    assert!(
        heard.to_lowercase().contains("failed"),
        "the hook's events: {heard}"
    );
    // Every stop recorded before the fault is still in readings.csv.
    let rows = readings_rows(&data, &run.id);
    assert_eq!(rows.len() as u32, failed.stops_done, "{rows:?}");
    assert!(rows.len() >= 5);
}
