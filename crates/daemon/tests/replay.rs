//! A replay is what was sent live: the events a watcher received while a run went on, and the
//! same run's events replayed from its journal by a daemon started afresh on the same data
//! directory, are the same messages, byte for byte in the protobuf encoding (floats included:
//! the journal's JSON keeps each f64's shortest round-trip text and reads it back exactly).

mod common;

use std::sync::Arc;
use std::time::Duration;

use prost::Message;
use trical_proto::v1 as pb;

use common::{bench, client, config, config_text, daemon, operate, wait_for_state, Stand};

fn assert_same_bytes(live: &[pb::RunEvent], replayed: &[pb::RunEvent]) {
    assert_eq!(
        live.len(),
        replayed.len(),
        "as many events replayed as sent live"
    );
    let mut differ = Vec::new();
    for (a, b) in live.iter().zip(replayed) {
        if a.encode_to_vec() != b.encode_to_vec() {
            differ.push(format!("seq {}: live {a:?}\n  replayed {b:?}", a.seq));
        }
    }
    assert!(
        differ.is_empty(),
        "{} of {} events differ:\n{}",
        differ.len(),
        live.len(),
        differ
            .iter()
            .take(5)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_standard_runs_replay_from_the_journal_equals_its_live_stream() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let config = config(dir.path(), &config_text(Stand::Manual, ""));
    let running = daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-REPLAY".into(),
            operator: "test".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let live = tokio::time::timeout(
        Duration::from_secs(120),
        operate(client(&running).await, Arc::clone(&bench), run.id.clone()),
    )
    .await
    .expect("the run ends within two minutes");
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    // Floats with long expansions are there to be compared (voltages, angles, stds).
    let recorded = live
        .iter()
        .filter(|e| matches!(e.kind, Some(pb::run_event::Kind::StopRecorded(_))))
        .count();
    assert_eq!(recorded, 54);
    drop(api);
    running.shutdown().await;

    let again = daemon(&config, &bench).await;
    let mut api = client(&again).await;
    let replayed = common::process::all_events(&mut api, &run.id).await;
    assert_same_bytes(&live, &replayed);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_temperature_runs_replay_from_the_journal_equals_its_live_stream() {
    use common::thermal::{daemon as thermal_daemon, sweep_request, thermal_bench, thermal_config};
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config(dir.path(), 20.0, "");
    let running = thermal_daemon(&config, &bench).await;
    let mut api = client(&running).await;
    let run = api
        .start_run(sweep_request("SN-T-REPLAY", &[10.0, 30.0]))
        .await
        .unwrap()
        .into_inner();
    let live = operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert!(
        live.iter()
            .any(|e| matches!(e.kind, Some(pb::run_event::Kind::Soak(_)))),
        "the sweep's soaks are among the events"
    );
    drop(api);
    running.shutdown().await;

    let again = thermal_daemon(&config, &bench).await;
    let mut api = client(&again).await;
    let replayed = common::process::all_events(&mut api, &run.id).await;
    assert_same_bytes(&live, &replayed);
}
