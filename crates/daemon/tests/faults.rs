//! Faults during a run, end to end: a voltmeter port that vanishes and comes back (SUSPENDED,
//! then resumed by itself), one that never returns (FAILED after the limit with the reason),
//! and a block mounted the wrong way (caught by the gravity signature before anything of that
//! mounting is recorded).

mod common;

use std::time::Duration;

use common::{
    bench, client, config, config_text, daemon, neutral_ports, operate, wait_for_state, Stand,
};
use trical_proto::v1 as pb;
use trical_sim::{Fault, Role};
use trical_solver::Mounting;

fn start_request() -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: "SN-FAULT".into(),
        operator: "test".into(),
        plan: "standard".into(),
        solver: String::new(),
        notes: String::new(),
        ..Default::default()
    }
}

async fn wait_for_stops(
    api: &mut trical_proto::v1::bench_client::BenchClient<tonic::transport::Channel>,
    id: &str,
    stops: u32,
) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    loop {
        let run = common::get_run(api, id).await;
        if run.stops_done >= stops {
            return;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "stuck at {} stops ({:?})",
            run.stops_done,
            run.state()
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vanished_voltmeter_suspends_the_run_which_resumes_by_itself() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(
        &config(
            dir.path(),
            &neutral_ports(dir.path(), &config_text(Stand::Manual, "")),
        ),
        &bench,
    )
    .await;
    let mut api = client(&daemon).await;
    let run = api.start_run(start_request()).await.unwrap().into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));

    wait_for_stops(&mut api, &run.id, 5).await;
    bench.inject(Fault::Vanish { role: Role::DmmY }).unwrap();
    let suspended = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Suspended,
        Duration::from_secs(20),
    )
    .await;
    assert!(
        suspended.last_fault.starts_with("dmm_y (dmm-34401a on ")
            && suspended.last_fault.contains("ttyUSB1"),
        "{}",
        suspended.last_fault
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Still suspended while the port is gone, and no stop recorded meanwhile.
    let still = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(still.state(), pb::RunState::Suspended);
    assert_eq!(still.stops_done, suspended.stops_done);
    bench.reappear(Role::DmmY).unwrap();

    let events = tokio::time::timeout(Duration::from_secs(120), operator)
        .await
        .unwrap()
        .unwrap();
    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    assert_eq!(done.stops_done, 54);
    assert!(events
        .iter()
        .any(|e| matches!(&e.kind, Some(pb::run_event::Kind::Recovered(_)))));
    let readings = std::fs::read(
        dir.path()
            .join("data/runs")
            .join(&run.id)
            .join("readings.csv"),
    )
    .unwrap();
    assert_eq!(
        trical_readings::parse(readings.as_slice())
            .unwrap()
            .readings
            .len(),
        54
    );
    // The certificate lists the fault as a departure from the method, at its stop.
    let html = std::fs::read_to_string(
        dir.path()
            .join("data/runs")
            .join(&run.id)
            .join("report.html"),
    )
    .unwrap();
    let deviations = &html[html.find("id=\"deviations\"").expect("a deviations list")..];
    let deviations = &deviations[..deviations.find("</ul>").unwrap()];
    assert!(
        deviations.contains(", waited out: dmm_y (dmm-34401a on "),
        "{deviations}"
    );
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_voltmeter_that_never_returns_fails_the_run_after_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(
        &config(
            dir.path(),
            &neutral_ports(dir.path(), &config_text(Stand::Manual, "")),
        ),
        &bench,
    )
    .await;
    let mut api = client(&daemon).await;
    let run = api.start_run(start_request()).await.unwrap().into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));
    wait_for_stops(&mut api, &run.id, 3).await;
    bench.inject(Fault::Vanish { role: Role::DmmX }).unwrap();
    // The config's suspend limit is 3 s.
    let failed = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Failed,
        Duration::from_secs(20),
    )
    .await;
    assert!(
        failed.last_fault.contains("suspend limit"),
        "{}",
        failed.last_fault
    );
    assert!(
        failed.last_fault.contains("dmm_x (dmm-34401a on ")
            && failed.last_fault.contains("ttyUSB0"),
        "{}",
        failed.last_fault
    );
    let _ = tokio::time::timeout(Duration::from_secs(10), operator).await;
    // What was recorded stays on disk.
    let readings = std::fs::read(
        dir.path()
            .join("data/runs")
            .join(&run.id)
            .join("readings.csv"),
    )
    .unwrap();
    let kept = trical_readings::parse(readings.as_slice())
        .map(|f| f.readings.len())
        .unwrap_or(0);
    assert_eq!(kept as u32, failed.stops_done);
    assert!(kept >= 3);
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrongly_mounted_block_is_caught_by_the_gravity_signature() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(
        &config(
            dir.path(),
            &neutral_ports(dir.path(), &config_text(Stand::Manual, "")),
        ),
        &bench,
    )
    .await;
    let mut api = client(&daemon).await;
    // The block is really in M2 whatever the operator is asked.
    bench
        .inject(Fault::WrongMounting {
            actual: Some(Mounting::M2),
        })
        .unwrap();
    let run = api.start_run(start_request()).await.unwrap().into_inner();
    let mut watch = client(&daemon).await;
    let mut stream = watch
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut caught = None;
    let deadline = Duration::from_secs(120);
    tokio::time::timeout(deadline, async {
        while let Some(event) = stream.message().await.unwrap() {
            let Some(pb::run_event::Kind::Prompt(prompt)) = &event.kind else {
                continue;
            };
            match prompt.kind.as_str() {
                "turn" => bench.turn_head_to(prompt.target_deg).unwrap(),
                kind => {
                    if kind == "wrong_mounting" {
                        let done = common::get_run(&mut api, run.id.clone()).await;
                        caught = Some((prompt.text.clone(), done.stops_done));
                        bench.inject(Fault::WrongMounting { actual: None }).unwrap();
                    }
                    bench.set_mounting(prompt.mounting.parse().unwrap());
                    api.respond_prompt(pb::RespondPromptRequest {
                        run_id: run.id.clone(),
                        prompt_id: prompt.prompt_id.clone(),
                        accept: true,
                        note: String::new(),
                    })
                    .await
                    .unwrap();
                }
            }
        }
    })
    .await
    .unwrap();
    let (text, stops_when_caught) = caught.expect("a wrong_mounting prompt");
    assert!(text.contains("looks mounted as M2"), "{text}");
    assert_eq!(
        stops_when_caught, 0,
        "nothing of the wrong mounting was recorded"
    );
    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    let result = common::get_result(&mut api, run.id.clone()).await;
    let truth = bench.truth().coefficients.to_array();
    let k = result.coefficients.unwrap().k_v_per_g;
    assert!(
        (k[0] - truth[3]).abs() < 3e-5,
        "Kxx {} vs {}",
        k[0],
        truth[3]
    );
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_jittering_encoder_fails_the_run_after_bounded_remeasures() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(
        &config(
            dir.path(),
            &neutral_ports(dir.path(), &config_text(Stand::Manual, "")),
        ),
        &bench,
    )
    .await;
    let mut api = client(&daemon).await;
    // +-20" of jitter: within the 30" angle tolerance, never still to 5".
    bench
        .inject(Fault::EncoderJitter {
            amplitude_arcsec: 20.0,
        })
        .unwrap();
    let run = api.start_run(start_request()).await.unwrap().into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));
    let failed = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Failed,
        Duration::from_secs(60),
    )
    .await;
    // Either the head never reads still, or it moves during the measurement: each is measured
    // again a bounded number of times (max_remeasure = 3), then the run fails with the reason.
    let f = &failed.last_fault;
    assert!(
        f.contains("does not stay within") || f.contains("moved"),
        "{f}"
    );
    assert!(f.ends_with("4 times"), "{f}");
    let _ = tokio::time::timeout(Duration::from_secs(10), operator).await;
    daemon.shutdown().await;
}
