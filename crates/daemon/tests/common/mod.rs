//! Shared set-up of the daemon's end-to-end tests: a simulated bench on real ptys, a daemon on
//! a loopback port with its real gRPC server, a client, and a simulated operator that answers
//! prompts through the API.
#![allow(dead_code)]

pub mod overnight;
pub mod process;
pub mod settling;
pub mod thermal;

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use tonic::transport::Channel;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_sim::{RunningBench, SimBench, SimConfig, StageConfig};
use trical_solver::Mounting;
use tricald::api::server::{start, RunningDaemon, StartOptions};
use tricald::config::Config;

/// How the bench is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stand {
    /// Dividing head turned by the (simulated) operator.
    Manual,
    /// SMC100 stage.
    Motorised,
}

/// A simulated bench for the tests: noise, no bench errors, fast time, stable links.
pub fn bench(dir: &Path, stand: Stand) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(0.0005);
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    if stand == Stand::Motorised {
        config.instruments.stage = Some(StageConfig::default());
    }
    Arc::new(SimBench::start(config).unwrap())
}

/// The daemon's config text for the tests' bench.
pub fn config_text(stand: Stand, extra: &str) -> String {
    let (kind, stage, sim_config) = match stand {
        Stand::Manual => ("manual", "", ""),
        Stand::Motorised => (
            "motorised",
            "stage = { port = \"sim:stage\", options = { poll_interval_ms = 2 } }\n",
            "config = \"sim-bench.toml\"",
        ),
    };
    format!(
        r#"
[storage]
data_dir = "data"
[stand]
kind = "{kind}"
stillness_window_s = 0.02
[instruments]
voltmeter_mode = "three-dmm"
nplc = 1.0
samples_per_stop = 5
dmm_x = {{ port = "sim:dmm_x" }}
dmm_y = {{ port = "sim:dmm_y" }}
dmm_z = {{ port = "sim:dmm_z" }}
readout = {{ port = "sim:readout", style = "nd28x" }}
{stage}
[plan]
settle_s = 0.0
[faults]
backoff_initial_s = 0.02
backoff_max_s = 0.2
suspend_limit_s = 3.0
[sim]
{sim_config}
time_scale = 0.0005
{extra}
"#
    )
}

/// `text` with each simulated instrument's port given as a real bench names its ports
/// (`<dir>/dev/ttyUSB0`, ...: symbolic links to the bench's role links, made here), not after
/// its role, so a message that names the instrument must do so by itself.
pub fn neutral_ports(dir: &Path, text: &str) -> String {
    let dev = dir.join("dev");
    std::fs::create_dir_all(&dev).unwrap();
    let mut text = text.to_string();
    for (i, role) in ["dmm_x", "dmm_y", "dmm_z", "readout", "stage"]
        .iter()
        .enumerate()
    {
        let link = dev.join(format!("ttyUSB{i}"));
        if !link.exists() {
            std::os::unix::fs::symlink(dir.join("links").join(role), &link).unwrap();
        }
        text = text.replace(
            &format!("\"sim:{role}\""),
            &format!("\"{}\"", link.display()),
        );
    }
    // No `sim:` port is left, so no `[sim]` either: the test hands the daemon its bench.
    let mut in_sim = false;
    text.lines()
        .filter(|line| {
            let header = line.trim_start().starts_with('[');
            if header {
                in_sim = line.trim() == "[sim]";
            }
            !in_sim
        })
        .map(|line| format!("{line}\n"))
        .collect()
}

/// Loads a config written into `dir` (with the sim config file its `[sim]` names).
pub fn config(dir: &Path, text: &str) -> Config {
    std::fs::write(
        dir.join("sim-bench.toml"),
        "time_scale = 0.0005\n[instruments.stage]\n",
    )
    .unwrap();
    let path = dir.join("tricald.toml");
    std::fs::write(&path, text).unwrap();
    Config::load(&path).unwrap()
}

/// Starts a daemon on 127.0.0.1:0 over `bench`.
pub async fn daemon(config: &Config, bench: &Arc<RunningBench>) -> RunningDaemon {
    start(
        config,
        StartOptions {
            sim: Some(Arc::clone(bench)),
            listen: Some("127.0.0.1:0".parse().unwrap()),
            ..Default::default()
        },
    )
    .await
    .unwrap()
}

/// `GetRun` of `run_id`, which must answer.
pub async fn get_run(api: &mut BenchClient<Channel>, run_id: impl Into<String>) -> pb::Run {
    api.get_run(pb::GetRunRequest {
        run_id: run_id.into(),
    })
    .await
    .unwrap()
    .into_inner()
}

/// `GetResult` of `run_id`, which must answer.
pub async fn get_result(
    api: &mut BenchClient<Channel>,
    run_id: impl Into<String>,
) -> pb::RunResult {
    api.get_result(pb::GetResultRequest {
        run_id: run_id.into(),
    })
    .await
    .unwrap()
    .into_inner()
}

/// A client of the daemon.
pub async fn client(daemon: &RunningDaemon) -> BenchClient<Channel> {
    BenchClient::connect(format!("http://{}", daemon.addr))
        .await
        .unwrap()
}

/// Plays the operator through the API until the run ends: turns the simulated head to each
/// announced angle, remounts (or tilts, for a check) the block as asked and accepts; returns
/// every event seen.
pub async fn operate(
    client: BenchClient<Channel>,
    bench: Arc<RunningBench>,
    run_id: String,
) -> Vec<pb::RunEvent> {
    operate_from(client, bench, run_id, 0).await
}

/// As [`operate`], for the events after `after_seq` only (a run resumed after a restart,
/// whose earlier prompts are answered already).
pub async fn operate_from(
    client: BenchClient<Channel>,
    bench: Arc<RunningBench>,
    run_id: String,
    after_seq: u64,
) -> Vec<pb::RunEvent> {
    operate_answering(client, bench, run_id, after_seq, Remeasure::Accept).await
}

/// How a test's operator answers the pass check's `remeasure` prompt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Remeasure {
    /// Accept: the stop is measured again.
    Accept,
    /// Cancel with this reason: the stop is kept as first measured.
    Keep(&'static str),
    /// Leave it unanswered (an unattended run): the engine measures again by itself.
    Ignore,
    /// Pause the run (at once) while the first is open, resume it, and accept the prompt the
    /// resumed run opens again.
    PauseThenAccept,
}

/// As [`operate_from`], answering a `remeasure` prompt (the pass check's) as `remeasure` says.
pub async fn operate_answering(
    mut client: BenchClient<Channel>,
    bench: Arc<RunningBench>,
    run_id: String,
    after_seq: u64,
    remeasure: Remeasure,
) -> Vec<pb::RunEvent> {
    let mut seen = Vec::new();
    let mut paused_once = false;
    let mut stream = client
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.clone(),
            after_seq,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    while let Some(event) = stream.message().await.unwrap() {
        if let Some(pb::run_event::Kind::Prompt(prompt)) = &event.kind {
            match prompt.kind.as_str() {
                "turn" => bench.turn_head_to(prompt.target_deg).unwrap(),
                kind => {
                    if kind == "mount_check" {
                        bench.set_check_attitude(prompt.target_deg).unwrap();
                    } else {
                        bench.set_mounting(prompt.mounting.parse::<Mounting>().unwrap());
                    }
                    let (accept, note) = match (kind, remeasure) {
                        ("remeasure", Remeasure::Ignore) => {
                            seen.push(event);
                            continue;
                        }
                        ("remeasure", Remeasure::PauseThenAccept) if !paused_once => {
                            paused_once = true;
                            client
                                .pause_run(pb::PauseRunRequest {
                                    run_id: run_id.clone(),
                                    immediate: true,
                                })
                                .await
                                .unwrap();
                            let deadline = std::time::Instant::now() + Duration::from_secs(30);
                            loop {
                                let run = client
                                    .get_run(pb::GetRunRequest {
                                        run_id: run_id.clone(),
                                    })
                                    .await
                                    .unwrap()
                                    .into_inner();
                                if run.state == pb::RunState::Paused as i32 {
                                    break;
                                }
                                assert!(std::time::Instant::now() < deadline, "never paused");
                                tokio::time::sleep(Duration::from_millis(10)).await;
                            }
                            client
                                .resume_run(pb::ResumeRunRequest {
                                    run_id: run_id.clone(),
                                })
                                .await
                                .unwrap();
                            seen.push(event);
                            continue;
                        }
                        ("remeasure", Remeasure::Keep(reason)) => {
                            // Keeping a stop out of family needs a reason.
                            let refused = client
                                .respond_prompt(pb::RespondPromptRequest {
                                    run_id: run_id.clone(),
                                    prompt_id: prompt.prompt_id.clone(),
                                    accept: false,
                                    note: " ".into(),
                                })
                                .await
                                .unwrap_err();
                            assert_eq!(refused.code(), tonic::Code::InvalidArgument);
                            assert!(refused.message().contains("needs a reason"), "{refused:?}");
                            (false, reason)
                        }
                        _ => (true, "done"),
                    };
                    client
                        .respond_prompt(pb::RespondPromptRequest {
                            run_id: run_id.clone(),
                            prompt_id: prompt.prompt_id.clone(),
                            accept,
                            note: note.into(),
                        })
                        .await
                        .unwrap();
                }
            }
        }
        seen.push(event);
    }
    seen
}

/// Waits until the run has recorded `stops` stops (or panics after `timeout`); returns it then.
#[allow(dead_code)] // Not every test binary that shares this module uses it.
pub async fn wait_for_stops(
    client: &mut BenchClient<Channel>,
    run_id: &str,
    stops: u32,
    timeout: Duration,
) -> pb::Run {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let now = client
            .get_run(pb::GetRunRequest {
                run_id: run_id.to_string(),
            })
            .await
            .unwrap()
            .into_inner();
        if now.stops_done >= stops {
            return now;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "no progress: {now:?}"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Waits until the run is in `state` (or panics after `timeout`).
pub async fn wait_for_state(
    client: &mut BenchClient<Channel>,
    run_id: &str,
    state: pb::RunState,
    timeout: Duration,
) -> pb::Run {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let run = client
            .get_run(pb::GetRunRequest {
                run_id: run_id.to_string(),
            })
            .await
            .unwrap()
            .into_inner();
        if run.state == state as i32 {
            return run;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "run {run_id} is {:?}, not {state:?}",
            run.state()
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
