//! Faults at the system call (issue 37): the daemon binary under an LD_PRELOAD shim
//! (`tests/common/fsfault.c`, built here with gcc) whose failures happen below the journal,
//! where a real disk fails. A failed fsync returns EIO after the file was cut back to what the
//! last good fsync covered (the kernel may drop the dirty pages of a failed writeback, so what
//! was written since is gone, not waiting in the page cache for a retry); a failed write leaves
//! half a line on the disk. The daemon's promise, held through each: the run suspends naming
//! the file, reads back what is really on disk, drops the torn line, measures the lost stop
//! again, and completes 54/54, every stop once in readings.csv, the events gapless, nothing
//! published that the journal does not hold (the live stream equals the journal as a fresh
//! daemon replays it).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use prost::Message;
use trical_proto::v1 as pb;

use common::process::{all_events, daemon_toml, operate, DaemonProcess, SIM_BENCH_TOML};

/// Builds the shim into `dir`; a missing gcc fails the test saying what to install.
fn build_shim(dir: &Path) -> PathBuf {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/common/fsfault.c");
    let out = dir.join("fsfault.so");
    let built = Command::new("gcc")
        .args(["-shared", "-fPIC", "-O2", "-Wall", "-o"])
        .arg(&out)
        .arg(&source)
        .args(["-ldl", "-lpthread"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run gcc ({e}): apt install gcc"));
    assert!(
        built.status.success(),
        "gcc {}: {}",
        source.display(),
        String::from_utf8_lossy(&built.stderr)
    );
    out
}

/// The injections the shim reported: (what, path, before, after).
fn injections(log: &Path) -> Vec<(String, String, i64, i64)> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            Some((
                f.first()?.to_string(),
                f.get(1)?.to_string(),
                f.get(2)?.parse().ok()?,
                f.get(3)?.parse().ok()?,
            ))
        })
        .collect()
}

/// A standard calibration on the daemon binary with the shim failing `file` (its `mode`, the
/// `after`-th call, `times` in a row); returns what the checks need.
async fn run_under_shim(file: &str, mode: &str, after: u32, times: u32, says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let shim = build_shim(dir.path());
    let log = dir.path().join("fsfault.log");
    let env = [
        ("LD_PRELOAD", shim.display().to_string()),
        ("FSFAULT_PATH", file.to_string()),
        ("FSFAULT_MODE", mode.to_string()),
        ("FSFAULT_AFTER", after.to_string()),
        ("FSFAULT_TIMES", times.to_string()),
        ("FSFAULT_LOG", log.display().to_string()),
    ];
    // Long enough a suspend limit to read back and resume, short backoffs.
    let toml =
        |port: u16| daemon_toml(port).replace("suspend_limit_s = 3.0", "suspend_limit_s = 30.0");
    let mut daemon =
        DaemonProcess::start_with_env(dir.path(), "shim", toml, SIM_BENCH_TOML, None, &env);
    let mut api = daemon.connect().await;
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-SYSCALL".into(),
            operator: "test".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let watched = tokio::time::timeout(
        Duration::from_secs(180),
        operate(daemon.connect().await, run.id.clone(), 0, Arc::clone(&seen)),
    )
    .await;
    daemon.assert_alive();
    assert!(
        matches!(watched, Ok(Ok(()))),
        "the run's stream: {watched:?}\n{}",
        daemon.log_text()
    );
    let done = api
        .get_run(pb::GetRunRequest {
            run_id: run.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        done.state(),
        pb::RunState::Completed,
        "{}",
        daemon.log_text()
    );
    assert_eq!(done.stops_done, 54);
    // The shim did fail the system call, as asked.
    let injected = injections(&log);
    assert_eq!(
        injected.len(),
        times as usize,
        "the shim's injections: {injected:?}"
    );
    for (what, path, before, after) in &injected {
        assert_eq!(what, mode);
        assert!(path.ends_with(file), "{path}");
        if mode == "fsync-eio" {
            assert!(after <= before, "cut back from {before} to {after}");
        } else {
            assert!(
                *after > 0 && after < before,
                "half of {before} bytes written: {after}"
            );
        }
    }
    let live: Vec<pb::RunEvent> = seen.lock().unwrap().clone();
    let faults: Vec<String> = live
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Fault(t)) => Some(t.clone()),
            _ => None,
        })
        .collect();
    assert!(
        faults
            .iter()
            .any(|t| t.contains(says) && t.contains("suspended")),
        "a fault naming {says:?} and the suspension: {faults:?}"
    );
    // Every event once, in order; the journal as a fresh daemon (no shim) replays it equal to
    // what was published.
    for (i, e) in live.iter().enumerate() {
        assert_eq!(e.seq, i as u64 + 1, "live events are gapless");
    }
    daemon.kill();
    let mut again = DaemonProcess::start(dir.path(), "again", toml, SIM_BENCH_TOML, None);
    let mut api = again.connect().await;
    let journal = all_events(&mut api, &run.id).await;
    assert_eq!(
        journal.len(),
        live.len(),
        "the journal holds every event published, no other"
    );
    for (j, l) in journal.iter().zip(&live) {
        assert_eq!(j.encode_to_vec(), l.encode_to_vec(), "seq {}", l.seq);
    }
    // readings.csv: 54 whole rows, each stop once, no torn line.
    let text = std::fs::read_to_string(
        dir.path()
            .join("data/runs")
            .join(&run.id)
            .join("readings.csv"),
    )
    .unwrap();
    assert!(text.ends_with('\n'), "a torn last line in readings.csv");
    let rows: Vec<&str> = text
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .collect();
    assert_eq!(rows.len(), 54, "{text}");
    let mut stops: Vec<String> = rows
        .iter()
        .map(|r| r.split(',').take(3).collect::<Vec<_>>().join(","))
        .collect();
    stops.sort();
    stops.dedup();
    assert_eq!(stops.len(), 54, "each stop once");
    again.assert_alive();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_fsync_of_the_readings_failing_at_the_system_call_loses_the_page_and_the_stop_is_taken_again(
) {
    run_under_shim("readings.csv", "fsync-eio", 12, 1, "readings.csv").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_fsync_of_the_events_failing_at_the_system_call_is_never_just_retried() {
    run_under_shim("events.jsonl", "fsync-eio", 20, 2, "events.jsonl").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_write_torn_at_the_system_call_leaves_no_torn_line_and_the_stop_is_taken_again() {
    run_under_shim("readings.csv", "torn-write", 15, 1, "readings.csv").await;
}
