//! The gRPC API's contract: watching with `after_seq` after a disconnect (no gap, no
//! duplicate), pause/resume/abort, every malformed argument, a second StartRun, tokens and
//! roles, health and reflection.

mod common;

use std::time::Duration;

use common::{bench, client, config, config_text, daemon, operate, wait_for_state, Stand};
use tonic::Code;
use trical_proto::v1 as pb;

fn start(plan: &str, solver: &str, unit: &str) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: "test".into(),
        plan: plan.into(),
        solver: solver.into(),
        notes: String::new(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watch_after_a_disconnect_has_no_gap_and_no_duplicate() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(start("standard", "", "SN-W"))
        .await
        .unwrap()
        .into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));

    // A watcher that reads 15 events, drops its stream, and reconnects from the last it saw.
    let mut watcher = client(&daemon).await;
    let mut seen = Vec::new();
    let mut stream = watcher
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    while seen.len() < 15 {
        seen.push(stream.message().await.unwrap().unwrap().seq);
    }
    drop(stream);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut stream = watcher
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: *seen.last().unwrap(),
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    while let Some(event) = stream.message().await.unwrap() {
        seen.push(event.seq);
    }
    tokio::time::timeout(Duration::from_secs(120), operator)
        .await
        .unwrap()
        .unwrap();
    let expected: Vec<u64> = (1..=seen.len() as u64).collect();
    assert_eq!(seen, expected);
    // The watch ended with the run; a full replay afterwards gives the same numbers.
    let mut replay = watcher
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut all = Vec::new();
    while let Some(event) = replay.message().await.unwrap() {
        all.push(event.seq);
    }
    assert_eq!(all, expected);
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_arguments_are_refused_with_the_field_named() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;
    let refused = |r: Result<tonic::Response<pb::Run>, tonic::Status>| r.expect_err("refused");

    let e = refused(api.start_run(start("standard", "", "  ")).await);
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("unit_serial"), "{}", e.message());
    let e = refused(api.start_run(start("M1:0,45,90,135,180", "", "SN")).await);
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().contains("plan") && e.message().contains("Kxy, Kyy, Kzy"),
        "{}",
        e.message()
    );
    let e = refused(api.start_run(start("M9:0,90", "", "SN")).await);
    assert!(e.message().contains("unknown mounting"), "{}", e.message());
    let e = refused(api.start_run(start("M1:zero", "", "SN")).await);
    assert!(e.message().contains("\"zero\""), "{}", e.message());
    let e = refused(api.start_run(start("standard", "fastest", "SN")).await);
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("solver"), "{}", e.message());

    let e = api
        .get_run(pb::GetRunRequest {
            run_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let e = api
        .get_run(pb::GetRunRequest {
            run_id: String::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let e = api
        .list_runs(pb::ListRunsRequest {
            state: 99,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    for (bad, field) in [
        (
            pb::ListRunsRequest {
                page_size: -1,
                ..Default::default()
            },
            "page_size",
        ),
        (
            pb::ListRunsRequest {
                page_token: "not-a-token".into(),
                ..Default::default()
            },
            "page_token",
        ),
        (
            pb::ListRunsRequest {
                created_after: "last tuesday".into(),
                ..Default::default()
            },
            "created_after",
        ),
    ] {
        let e = api.list_runs(bad).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(e.message().starts_with(field), "{}", e.message());
    }
    let e = api
        .watch_bench(pb::WatchBenchRequest { rate_hz: 500.0 })
        .await
        .err()
        .unwrap();
    assert_eq!(e.code(), Code::InvalidArgument);
    let e = api
        .resolve(pb::ResolveRequest {
            run_id: "nope".into(),
            solver: "closed-form".into(),
            model: String::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    // A run: its first prompt is the mounting; a wrong prompt id and a second StartRun fail.
    let run = api
        .start_run(start("standard", "", "SN-A"))
        .await
        .unwrap()
        .into_inner();
    let waiting = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::AwaitingOperator,
        Duration::from_secs(10),
    )
    .await;
    let prompt = waiting.prompt.unwrap();
    assert_eq!(prompt.kind, "mount");
    assert!(prompt.text.contains("M1"), "{}", prompt.text);
    let e = refused(
        api.respond_prompt(pb::RespondPromptRequest {
            run_id: run.id.clone(),
            prompt_id: "p-0".into(),
            accept: true,
            note: String::new(),
        })
        .await,
    );
    assert_eq!(e.code(), Code::InvalidArgument);
    let e = refused(api.start_run(start("standard", "", "SN-B")).await);
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains(&run.id), "{}", e.message());
    let e = api
        .get_result(pb::GetResultRequest {
            run_id: run.id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    // Pause at once, resume, abort: the states follow and the readings stay.
    api.pause_run(pb::PauseRunRequest {
        run_id: run.id.clone(),
        immediate: true,
    })
    .await
    .unwrap();
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Paused,
        Duration::from_secs(10),
    )
    .await;
    let e = refused(
        api.pause_run(pb::PauseRunRequest {
            run_id: run.id.clone(),
            immediate: false,
        })
        .await,
    );
    assert_eq!(e.code(), Code::FailedPrecondition);
    api.resume_run(pb::ResumeRunRequest {
        run_id: run.id.clone(),
    })
    .await
    .unwrap();
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::AwaitingOperator,
        Duration::from_secs(10),
    )
    .await;
    api.abort_run(pb::AbortRunRequest {
        run_id: run.id.clone(),
        reason: "test over".into(),
    })
    .await
    .unwrap();
    let aborted = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Aborted,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(aborted.last_fault, "test over");
    let e = refused(
        api.resume_run(pb::ResumeRunRequest {
            run_id: run.id.clone(),
        })
        .await,
    );
    assert_eq!(e.code(), Code::FailedPrecondition);
    let listed = api
        .list_runs(pb::ListRunsRequest {
            unit_serial: "SN-A".into(),
            state: pb::RunState::Aborted as i32,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let all = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(listed.runs.len(), 1, "{all:?}");
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_and_roles_are_enforced() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let text = config_text(Stand::Manual, "").replace(
        "[storage]",
        "[server]\ntokens = [{ role = \"operator\", token = \"op-secret-1\" }, { role = \"viewer\", token = \"view-secret-1\" }]\n[storage]",
    );
    let daemon = daemon(&config(dir.path(), &text), &bench).await;
    let mut api = client(&daemon).await;
    fn with<T>(token: &str, body: T) -> tonic::Request<T> {
        let mut request = tonic::Request::new(body);
        request
            .metadata_mut()
            .insert("authorization", format!("Bearer {token}").parse().unwrap());
        request
    }
    let e = api.get_bench(pb::GetBenchRequest {}).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let e = api
        .get_bench(with("wrong", pb::GetBenchRequest {}))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let info = api
        .get_bench(with("view-secret-1", pb::GetBenchRequest {}))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(info.stand_kind, "manual");
    assert_eq!(info.instruments.len(), 4);
    let kinds: Vec<&str> = info.instruments.iter().map(|i| i.kind.as_str()).collect();
    assert_eq!(
        kinds,
        vec!["dmm-34401a", "dmm-34401a", "dmm-34401a", "readout-nd28x"]
    );
    let e = api
        .start_run(with("view-secret-1", start("standard", "", "SN")))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    let run = api
        .start_run(with("op-secret-1", start("standard", "", "SN")))
        .await
        .unwrap()
        .into_inner();
    api.abort_run(with(
        "op-secret-1",
        pb::AbortRunRequest {
            run_id: run.id.clone(),
            reason: String::new(),
        },
    ))
    .await
    .unwrap();
    // Tokens never reach the journal.
    let meta = std::fs::read_to_string(dir.path().join("data/runs").join(&run.id).join("run.json"))
        .unwrap();
    assert!(!meta.contains("op-secret-1") && !meta.contains("view-secret-1"));
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let channel = tonic::transport::Channel::from_shared(format!("http://{}", daemon.addr))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let status = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "trical.v1.Bench".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        status.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    // Reflection (v1): the services listed, and one method described from its descriptor.
    {
        use prost::Message;
        use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
        use tonic_reflection::pb::v1::ServerReflectionRequest;
        let channel = tonic::transport::Channel::from_shared(format!("http://{}", daemon.addr))
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut reflection = ServerReflectionClient::new(channel);
        let ask = |request: MessageRequest| ServerReflectionRequest {
            host: String::new(),
            message_request: Some(request),
        };
        let requests = tokio_stream::iter(vec![
            ask(MessageRequest::ListServices(String::new())),
            ask(MessageRequest::FileContainingSymbol(
                "trical.v1.Bench".into(),
            )),
        ]);
        let mut replies = reflection
            .server_reflection_info(requests)
            .await
            .unwrap()
            .into_inner();
        let Some(MessageResponse::ListServicesResponse(list)) =
            replies.message().await.unwrap().unwrap().message_response
        else {
            panic!("no service list");
        };
        let names: Vec<&str> = list.service.iter().map(|s| s.name.as_str()).collect();
        assert!(names.contains(&"trical.v1.Bench"), "{names:?}");
        assert!(names.contains(&"grpc.health.v1.Health"), "{names:?}");
        let Some(MessageResponse::FileDescriptorResponse(files)) =
            replies.message().await.unwrap().unwrap().message_response
        else {
            panic!("no file descriptor");
        };
        let method = files
            .file_descriptor_proto
            .iter()
            .map(|bytes| prost_types::FileDescriptorProto::decode(bytes.as_slice()).unwrap())
            .flat_map(|file| file.service)
            .filter(|service| service.name() == "Bench")
            .flat_map(|service| service.method)
            .find(|m| m.name() == "StartRun")
            .expect("Bench.StartRun in the descriptor");
        assert_eq!(method.input_type(), ".trical.v1.StartRunRequest");
    }
    // The live bench stream between runs: angle and three voltages.
    let mut api = client(&daemon).await;
    let mut samples = api
        .watch_bench(pb::WatchBenchRequest { rate_hz: 10.0 })
        .await
        .unwrap()
        .into_inner();
    let sample = samples.message().await.unwrap().unwrap();
    assert_eq!(sample.u_v.len(), 3, "{}", sample.error);
    assert!((sample.u_v[2] - bench.truth().voltages_v[2]).abs() < 1e-4);
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deferred_pause_ends_the_stop_then_resume_finishes_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(start("standard", "", "SN-P"))
        .await
        .unwrap()
        .into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while common::get_run(&mut api, run.id.clone()).await.stops_done < 10 {
        assert!(tokio::time::Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    api.pause_run(pb::PauseRunRequest {
        run_id: run.id.clone(),
        immediate: false,
    })
    .await
    .unwrap();
    let paused = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Paused,
        Duration::from_secs(20),
    )
    .await;
    // Paused between stops: everything counted is on disk, nothing half-taken.
    let on_disk = trical_readings::parse(
        std::fs::read(
            dir.path()
                .join("data/runs")
                .join(&run.id)
                .join("readings.csv"),
        )
        .unwrap()
        .as_slice(),
    )
    .unwrap()
    .readings
    .len();
    assert_eq!(on_disk as u32, paused.stops_done);
    assert!(paused.current.is_none());
    api.resume_run(pb::ResumeRunRequest {
        run_id: run.id.clone(),
    })
    .await
    .unwrap();
    // The same operator goes on after the resume (its watch outlives the pause).
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(120),
    )
    .await;
    // A panic of the operator (a refused answer, a stream error) fails the test here.
    let events = tokio::time::timeout(Duration::from_secs(30), operator)
        .await
        .expect("the operator's watch ends with the run")
        .expect("the operator");
    let paused_at = events
        .iter()
        .position(|e| {
            matches!(
                e.kind,
                Some(pb::run_event::Kind::StateChanged(s)) if s == pb::RunState::Paused as i32
            )
        })
        .expect("a PAUSED event");
    // Deferred: the stop under way when the pause came was finished, not dropped: the last
    // stop started before PAUSED was recorded before it.
    let last_started = events[..paused_at]
        .iter()
        .rposition(|e| matches!(e.kind, Some(pb::run_event::Kind::StopStarted(_))))
        .expect("a stop before the pause");
    let Some(pb::run_event::Kind::StopStarted(stop)) = &events[last_started].kind else {
        unreachable!()
    };
    assert!(
        events[last_started..paused_at]
            .iter()
            .any(|e| matches!(&e.kind,
            Some(pb::run_event::Kind::StopRecorded(r)) if r.stop.as_ref() == Some(stop))),
        "the stop under way ({stop:?}) was dropped by the pause"
    );
    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(done.stops_done, 54);
    daemon.shutdown().await;
}
