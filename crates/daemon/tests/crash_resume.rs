//! Issue 4: the daemon killed mid-run (SIGKILL, not a graceful stop) and restarted. The real
//! `tricald` binary runs as a child process with `[sim]` in its config, so it starts the
//! simulated bench itself (its simulated operator turns the head and remounts the block); the
//! test plays the operator's answers through gRPC. The bench is deterministic (no noise, no
//! angle-setting error, seeded bench errors), so the resumed run must record every one of the
//! 54 stops exactly once, in plan order, and give the same coefficients as an uninterrupted run
//! on the same seed.

mod common;

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::get_run;
use common::process::{all_events, daemon_toml, operate, DaemonProcess, SIM_BENCH_TOML};

use tokio::time::timeout;
use tonic::transport::Channel;
use trical_journal::{Journal, RunState};
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_proto::v1::run_event::Kind;
use trical_solver::{Reading, TestPlan};

/// Stops recorded before the daemon is killed (at least).
const KILL_AFTER_STOPS: u32 = 20;

async fn start_standard_run(client: &mut BenchClient<Channel>) -> pb::Run {
    let run = client
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-CRASH".into(),
            operator: "test".into(),
            plan: "standard".into(),
            solver: String::new(),
            notes: String::new(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(run.stops_total, 54);
    run
}

/// The 12 coefficients of a run's result: U0x, U0y, U0z, then K row by row.
async fn coefficients(client: &mut BenchClient<Channel>, run_id: &str) -> Vec<f64> {
    let result = common::get_result(client, run_id.to_string()).await;
    let c = result.coefficients.expect("the result has coefficients");
    let values: Vec<f64> = c.u0_v.iter().chain(c.k_v_per_g.iter()).copied().collect();
    assert_eq!(values.len(), 12, "{c:?}");
    values
}

/// JSON values equal, numbers within a relative 1e-12 (serde_json's default float parsing
/// may be an ulp off what was written); NaN is `null` on both sides.
fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_json(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

/// `event` as JSON (as the journal writes it) is `expected`.
fn assert_same_json(event: &pb::RunEvent, expected: &serde_json::Value, what: &str) {
    let got = serde_json::to_value(event).unwrap();
    assert!(
        same_json(&got, expected),
        "event {} ({what}):\n  got      {got}\n  expected {expected}",
        event.seq
    );
}

/// The same event (NaN fields equal).
fn assert_same_event(event: &pb::RunEvent, expected: &pb::RunEvent, what: &str) {
    assert_same_json(event, &serde_json::to_value(expected).unwrap(), what);
}

fn run_dir(dir: &Path, run_id: &str) -> PathBuf {
    dir.join("data/runs").join(run_id)
}

/// The complete (newline-terminated) lines of a file, as bytes.
fn complete_lines(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    bytes[..end].to_vec()
}

fn readings_on_disk(dir: &Path, run_id: &str) -> Vec<Reading> {
    let bytes = std::fs::read(run_dir(dir, run_id).join("readings.csv")).unwrap();
    trical_readings::parse(bytes.as_slice()).unwrap().readings
}

fn stop_key(stop: &pb::StopRef) -> (String, u32, u32) {
    (stop.mounting.clone(), stop.pass, stop.position)
}

fn assert_plan_order(readings: &[Reading], plan: &TestPlan) {
    assert_eq!(readings.len(), plan.stops.len(), "rows in readings.csv");
    for (i, (r, s)) in readings.iter().zip(&plan.stops).enumerate() {
        assert_eq!(
            (r.mounting, r.pass, r.position),
            (s.mounting, s.pass, s.position),
            "readings.csv row {} is not the plan's stop {}",
            i + 1,
            i + 1
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_daemon_resumes_the_run_with_every_stop_once_and_the_same_result() {
    // A bound on the whole scenario (each wait inside has its own): dropping it on timeout
    // kills every daemon still running.
    timeout(Duration::from_secs(150), kill_resume_and_compare())
        .await
        .expect("the scenario ends within 150 s");
}

/// Daemon A is killed after 20 stops; daemon B on the same data directory resumes the run to
/// completion; daemon C runs the same plan uninterrupted on a fresh data directory.
async fn kill_resume_and_compare() {
    let started = Instant::now();
    let plan = TestPlan::standard();
    assert_eq!(plan.stops.len(), 54);

    // --- Daemon A: start the run, kill the process once 20 stops are recorded. ---
    let dir = tempfile::tempdir().unwrap();
    let mut daemon_a =
        DaemonProcess::start(dir.path(), "daemon-a", daemon_toml, SIM_BENCH_TOML, None);
    let mut api = timeout(Duration::from_secs(25), daemon_a.connect())
        .await
        .expect("daemon A answers");
    let run = start_standard_run(&mut api).await;
    let run_id = run.id.clone();
    let seen_a = Arc::new(Mutex::new(Vec::new()));
    let operator_a = tokio::spawn(operate(api.clone(), run_id.clone(), 0, Arc::clone(&seen_a)));
    let before_kill = timeout(Duration::from_secs(30), async {
        loop {
            let run = get_run(&mut api, &run_id).await;
            assert!(
                !matches!(
                    run.state(),
                    pb::RunState::Failed | pb::RunState::Aborted | pb::RunState::Completed
                ),
                "run {run_id} ended before the kill: {run:?}"
            );
            if run.stops_done >= KILL_AFTER_STOPS {
                return run;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .unwrap_or_else(|_| {
        panic!(
            "{KILL_AFTER_STOPS} stops are not recorded within 30 s; daemon A's log:\n{}",
            daemon_a.log_text()
        )
    });
    let status = daemon_a.kill();
    assert_eq!(
        status.signal(),
        Some(9),
        "daemon A was killed by SIGKILL ({status})"
    );
    // The watcher's stream breaks with the process; what it saw stays in `seen_a`.
    let _ = timeout(Duration::from_secs(5), operator_a)
        .await
        .expect("the operator of daemon A stops with the process");
    let seen_a: Vec<pb::RunEvent> = seen_a.lock().unwrap().clone();
    let last_seen_a = seen_a.last().map_or(0, |e| e.seq);
    let killed_at = started.elapsed();

    // What the kill left on disk: an active run (no graceful pause), N complete rows.
    let journal = Journal::open(&dir.path().join("data")).unwrap();
    let run_journal = journal.open_run(&run_id).unwrap();
    let meta = run_journal.meta().unwrap();
    assert!(
        matches!(
            meta.state,
            RunState::Running | RunState::AwaitingOperator | RunState::Suspended
        ),
        "after SIGKILL run.json says {:?}: the run was not left active",
        meta.state
    );
    let recorded_before = run_journal.readings().unwrap().items;
    let n = recorded_before.len();
    assert!(
        (before_kill.stops_done as usize..54).contains(&n),
        "{n} rows on disk after the kill (GetRun said {} before it)",
        before_kill.stops_done
    );
    assert_plan_order(
        &recorded_before,
        &TestPlan {
            name: plan.name.clone(),
            stops: plan.stops[..n].to_vec(),
        },
    );
    let readings_prefix = complete_lines(&run_dir(dir.path(), &run_id).join("readings.csv"));
    let journalled_events = run_journal.events().unwrap().items;
    let last_journalled_seq = journalled_events
        .last()
        .and_then(|e| e["seq"].as_u64())
        .expect("events were journalled");
    assert!(
        last_journalled_seq >= last_seen_a,
        "a watcher saw event {last_seen_a}, the journal ends at {last_journalled_seq}"
    );
    drop(run_journal);

    // --- Daemon B on the same data directory (a new port): PAUSED, resume, complete. ---
    let mut daemon_b =
        DaemonProcess::start(dir.path(), "daemon-b", daemon_toml, SIM_BENCH_TOML, None);
    let mut api = timeout(Duration::from_secs(25), daemon_b.connect())
        .await
        .expect("daemon B answers");
    let paused = get_run(&mut api, &run_id).await;
    assert_eq!(
        paused.state(),
        pb::RunState::Paused,
        "the interrupted run after the restart: {paused:?}"
    );
    assert_eq!(paused.stops_done as usize, n);
    assert!(
        paused.last_fault.contains("interrupted"),
        "last_fault: {:?}",
        paused.last_fault
    );
    let seen_b = Arc::new(Mutex::new(Vec::new()));
    let operator_b = tokio::spawn(operate(
        api.clone(),
        run_id.clone(),
        last_seen_a,
        Arc::clone(&seen_b),
    ));
    let resumed = api
        .resume_run(pb::ResumeRunRequest {
            run_id: run_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_ne!(resumed.state(), pb::RunState::Paused, "{resumed:?}");
    let operated = timeout(Duration::from_secs(40), operator_b)
        .await
        .unwrap_or_else(|_| {
            panic!(
                "the resumed run does not end within 40 s; daemon B's log:\n{}",
                daemon_b.log_text()
            )
        })
        .unwrap();
    operated.unwrap_or_else(|e| panic!("{e}; daemon B's log:\n{}", daemon_b.log_text()));
    let done = get_run(&mut api, &run_id).await;
    assert_eq!(
        done.state(),
        pb::RunState::Completed,
        "{:?}; daemon B's log:\n{}",
        done.last_fault,
        daemon_b.log_text()
    );
    assert_eq!(done.stops_done, 54);

    // Every stop exactly once, in plan order; the rows from before the kill untouched.
    let readings = readings_on_disk(dir.path(), &run_id);
    assert_plan_order(&readings, &plan);
    let csv = std::fs::read(run_dir(dir.path(), &run_id).join("readings.csv")).unwrap();
    assert!(
        csv.starts_with(&readings_prefix),
        "the rows recorded before the kill changed"
    );

    // The event log: 1..=m without a gap or a duplicate; what daemon A's watcher saw and what
    // the journal held are its beginning; the restart's first event (L + 1) is the PAUSED
    // mark; the new session records exactly the missing stops.
    let events = timeout(Duration::from_secs(10), all_events(&mut api, &run_id))
        .await
        .expect("WatchRun of a completed run ends");
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e.seq, i as u64 + 1, "event {} of WatchRun from 0", i + 1);
        assert_eq!(e.run_id, run_id);
    }
    let last_journalled = last_journalled_seq as usize;
    assert!(events.len() > last_journalled);
    for seen in &seen_a {
        assert_same_event(
            &events[seen.seq as usize - 1],
            seen,
            "seen by daemon A's watcher",
        );
    }
    for (event, journalled) in events.iter().zip(&journalled_events) {
        assert_same_json(event, journalled, "journalled by daemon A");
    }
    assert_eq!(
        events[last_journalled].kind,
        Some(Kind::StateChanged(pb::RunState::Paused as i32)),
        "the first event after the restart (seq {})",
        last_journalled + 1
    );
    let seen_b: Vec<pb::RunEvent> = seen_b.lock().unwrap().clone();
    // The watcher of daemon B (after_seq = the last event A's watcher saw) got every later
    // event once.
    assert_eq!(seen_b.len(), events.len() - last_seen_a as usize);
    for (seen, event) in seen_b.iter().zip(&events[last_seen_a as usize..]) {
        assert_same_event(event, seen, "seen by daemon B's watcher");
    }
    let recorded_keys = |events: &[pb::RunEvent]| -> Vec<(String, u32, u32)> {
        events
            .iter()
            .filter_map(|e| match &e.kind {
                Some(Kind::StopRecorded(r)) => Some(stop_key(r.stop.as_ref().unwrap())),
                _ => None,
            })
            .collect()
    };
    let plan_keys: Vec<(String, u32, u32)> = plan
        .stops
        .iter()
        .map(|s| (s.mounting.to_string(), s.pass, s.position))
        .collect();
    let after_restart = recorded_keys(&events[last_journalled..]);
    assert_eq!(
        after_restart,
        plan_keys[n..].to_vec(),
        "stops recorded after the restart"
    );
    let before_restart = recorded_keys(&events[..last_journalled]);
    // A kill between the row's fsync and its event's loses at most that one event.
    assert!(
        before_restart == plan_keys[..n] || before_restart == plan_keys[..n - 1],
        "stops recorded before the kill: {} events for {n} rows",
        before_restart.len()
    );
    let mut prompt_ids: Vec<String> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(Kind::Prompt(p)) => Some(p.prompt_id.clone()),
            _ => None,
        })
        .collect();
    let prompts = prompt_ids.len();
    prompt_ids.sort();
    prompt_ids.dedup();
    assert_eq!(prompt_ids.len(), prompts, "prompt ids are unique");
    let resumed_coefficients = coefficients(&mut api, &run_id).await;
    drop(daemon_b);
    let resumed_at = started.elapsed();

    // --- Daemon C: the same config and seed on a fresh data directory, not interrupted. ---
    let dir_c = tempfile::tempdir().unwrap();
    let mut daemon_c =
        DaemonProcess::start(dir_c.path(), "daemon-c", daemon_toml, SIM_BENCH_TOML, None);
    let mut api = timeout(Duration::from_secs(25), daemon_c.connect())
        .await
        .expect("daemon C answers");
    let run_c = start_standard_run(&mut api).await;
    let seen_c = Arc::new(Mutex::new(Vec::new()));
    let operated = timeout(
        Duration::from_secs(40),
        operate(api.clone(), run_c.id.clone(), 0, Arc::clone(&seen_c)),
    )
    .await
    .unwrap_or_else(|_| {
        panic!(
            "the uninterrupted run does not end within 40 s; daemon C's log:\n{}",
            daemon_c.log_text()
        )
    });
    operated.unwrap_or_else(|e| panic!("{e}; daemon C's log:\n{}", daemon_c.log_text()));
    let done_c = get_run(&mut api, &run_c.id).await;
    assert_eq!(
        done_c.state(),
        pb::RunState::Completed,
        "{:?}",
        done_c.last_fault
    );
    let readings_c = readings_on_disk(dir_c.path(), &run_c.id);
    assert_plan_order(&readings_c, &plan);
    let uninterrupted_coefficients = coefficients(&mut api, &run_c.id).await;
    drop(daemon_c);

    // Deterministic readings: the same voltages and angles stop by stop, the same result.
    for (i, (a, b)) in readings.iter().zip(&readings_c).enumerate() {
        let same = a.phi_set_deg == b.phi_set_deg
            && a.phi_read_deg
                .zip(b.phi_read_deg)
                .is_some_and(|(x, y)| (x - y).abs() <= 1e-12)
            && a.u_v
                .iter()
                .zip(&b.u_v)
                .all(|(x, y)| (x - y).abs() <= 1e-12);
        assert!(
            same,
            "row {} (killed at row {}): resumed {a:?} vs uninterrupted {b:?}",
            i + 1,
            n + 1
        );
    }
    for (i, (a, b)) in resumed_coefficients
        .iter()
        .zip(&uninterrupted_coefficients)
        .enumerate()
    {
        assert!(
            (a - b).abs() <= 1e-12,
            "coefficient {i}: resumed {a:e} vs uninterrupted {b:e}"
        );
    }
    eprintln!(
        "killed after {n} rows at {:.1} s; resumed run done at {:.1} s; all done at {:.1} s",
        killed_at.as_secs_f64(),
        resumed_at.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
}
