//! Full standard calibrations on the instruments a lab has today, through the real daemon:
//! three Truevolt 34465A over raw LAN sockets, and three 3458A behind one Prologix GPIB adapter
//! (addresses 22, 23, 24), each with the same seed as a bench of three 34401A on RS-232. The
//! coefficients agree with the 34401A bench's within the meters' noise (and with the truth),
//! and a LAN meter whose connection drops mid-run suspends the run, named with its resource,
//! until it answers again.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{client, config, config_text, daemon, operate, wait_for_state, wait_for_stops, Stand};
use trical_proto::v1 as pb;
use trical_sim::{Fault, Role, RunningBench, SimBench, SimConfig, Voltmeters};

const SEED: u64 = 11;

fn bench_with(dir: &std::path::Path, voltmeters: Voltmeters) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(0.0005);
    config.seed = SEED;
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    config.instruments.voltmeters = voltmeters;
    Arc::new(SimBench::start(config).unwrap())
}

/// The three voltmeters' tables for `voltmeters`.
fn dmm_lines(voltmeters: Voltmeters) -> String {
    let line = |role: &str| match voltmeters {
        Voltmeters::Three34465a => {
            format!("dmm_{role} = {{ kind = \"dmm-34465a\", resource = \"sim:dmm_{role}\" }}")
        }
        Voltmeters::Three3458a => format!(
            "dmm_{role} = {{ kind = \"dmm-3458a\", resource = \"sim:dmm_{role}\", \
             gpib_adapter = \"prologix:sim:gpib_adapter\" }}"
        ),
        _ => format!("dmm_{role} = {{ port = \"sim:dmm_{role}\" }}"),
    };
    ["x", "y", "z"].map(line).join("\n")
}

/// The daemon's config in `dir` for a bench with `voltmeters`, failing a run after
/// `suspend_limit_s` without an instrument. The daemon is handed the bench; its [sim] table
/// (`sim-meters.toml`) says which instruments that bench has.
fn meters_config(
    dir: &std::path::Path,
    voltmeters: Voltmeters,
    suspend_limit_s: f64,
) -> tricald::config::Config {
    let kind = match voltmeters {
        Voltmeters::Three34465a => "three_34465a",
        Voltmeters::Three3458a => "three_3458a",
        _ => "three_34401a",
    };
    std::fs::write(
        dir.join("sim-meters.toml"),
        format!("time_scale = 0.0005\n[instruments]\nvoltmeters = \"{kind}\"\n"),
    )
    .unwrap();
    let text = config_text(Stand::Manual, "config = \"sim-meters.toml\"")
        .replace(&dmm_lines(Voltmeters::Three34401a), &dmm_lines(voltmeters))
        .replace(
            "suspend_limit_s = 3.0",
            &format!("suspend_limit_s = {suspend_limit_s:.1}"),
        );
    config(dir, &text)
}

fn request() -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: "SN-LAN".into(),
        operator: "test".into(),
        plan: "standard".into(),
        ..Default::default()
    }
}

struct Calibration {
    values: Vec<f64>,
    stds: Vec<f64>,
    identity_x: String,
    truth: Vec<f64>,
}

fn twelve(c: &pb::Coefficients) -> Vec<f64> {
    c.u0_v.iter().chain(c.k_v_per_g.iter()).copied().collect()
}

/// Runs a standard calibration on `voltmeters`; with `drop_lan`, dmm_x's LAN connection is
/// dropped after 5 stops and comes back once the run is suspended.
async fn calibrate(voltmeters: Voltmeters, drop_lan: bool) -> Calibration {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench_with(dir.path(), voltmeters);
    let config = meters_config(dir.path(), voltmeters, 3.0);
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api.start_run(request()).await.unwrap().into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));
    if drop_lan {
        let resource = bench.port(Role::DmmX).unwrap();
        wait_for_stops(&mut api, &run.id, 5, Duration::from_secs(60)).await;
        bench.inject(Fault::Vanish { role: Role::DmmX }).unwrap();
        let suspended = wait_for_state(
            &mut api,
            &run.id,
            pb::RunState::Suspended,
            Duration::from_secs(30),
        )
        .await;
        assert!(
            suspended.last_fault.starts_with("dmm_x (dmm-34465a on ")
                && suspended.last_fault.contains(&resource),
            "{}",
            suspended.last_fault
        );
        tokio::time::sleep(Duration::from_millis(300)).await;
        let still = common::get_run(&mut api, run.id.clone()).await;
        assert_eq!(
            still.state(),
            pb::RunState::Suspended,
            "while the meter is away"
        );
        bench.inject(Fault::Reappear { role: Role::DmmX }).unwrap();
    }
    tokio::time::timeout(Duration::from_secs(180), operator)
        .await
        .expect("the run ends within three minutes")
        .unwrap();
    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    assert_eq!(done.stops_done, 54);
    let result = common::get_result(&mut api, run.id.clone()).await;
    let calibration = Calibration {
        values: twelve(result.coefficients.as_ref().unwrap()),
        stds: twelve(result.std.as_ref().unwrap()),
        identity_x: done.instruments["dmm_x"].clone(),
        truth: bench.truth().coefficients.to_array().to_vec(),
    };
    daemon.shutdown().await;
    calibration
}

fn assert_agree(a: &Calibration, b: &Calibration, what: &str) {
    for i in 0..12 {
        let tolerance = 4.0 * a.stds[i].hypot(b.stds[i]);
        assert!(
            (a.values[i] - b.values[i]).abs() <= tolerance,
            "{what}: coefficient {i}: {} vs 34401A {} (4 sigma {tolerance:e})",
            a.values[i],
            b.values[i]
        );
        assert!(
            (a.values[i] - a.truth[i]).abs() < 3e-5,
            "{what}: coefficient {i} off the truth"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lan_and_gpib_benches_calibrate_as_the_rs232_bench_does() {
    let rs232 = calibrate(Voltmeters::Three34401a, false).await;
    assert_eq!(rs232.identity_x, "HEWLETT-PACKARD,34401A,0,11-5-2");
    let lan = calibrate(Voltmeters::Three34465a, false).await;
    assert!(
        lan.identity_x.starts_with("Keysight Technologies,34465A,"),
        "{}",
        lan.identity_x
    );
    assert_agree(&lan, &rs232, "three 34465A on raw sockets");
    let gpib = calibrate(Voltmeters::Three3458a, false).await;
    assert_eq!(gpib.identity_x, "HP3458A");
    assert_agree(&gpib, &rs232, "three 3458A behind one Prologix adapter");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lan_meter_dropped_mid_run_suspends_it_until_it_answers_again() {
    let lan = calibrate(Voltmeters::Three34465a, true).await;
    for i in 0..12 {
        assert!(
            (lan.values[i] - lan.truth[i]).abs() < 3e-5,
            "coefficient {i}"
        );
    }
}

/// A LAN cable pulled looks like a meter that hears and never answers (its replies lost): the
/// reads time out, the run is SUSPENDED naming the meter and its resource, and once replies
/// flow again it resumes by itself and completes 54/54.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lan_meter_that_stops_answering_suspends_the_run_until_it_answers() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench_with(dir.path(), Voltmeters::Three34465a);
    let config = meters_config(dir.path(), Voltmeters::Three34465a, 60.0);
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api.start_run(request()).await.unwrap().into_inner();
    let operator = tokio::spawn(operate(
        client(&daemon).await,
        bench.clone(),
        run.id.clone(),
    ));
    let resource = bench.port(Role::DmmZ).unwrap();
    wait_for_stops(&mut api, &run.id, 5, Duration::from_secs(60)).await;
    bench
        .inject(Fault::DropReplies {
            role: Role::DmmZ,
            count: 12,
        })
        .unwrap();
    let suspended = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Suspended,
        Duration::from_secs(60),
    )
    .await;
    assert!(
        suspended.last_fault.starts_with("dmm_z (dmm-34465a on ")
            && suspended.last_fault.contains(&resource)
            && suspended.last_fault.contains("timed out"),
        "{}",
        suspended.last_fault
    );
    tokio::time::timeout(Duration::from_secs(180), operator)
        .await
        .expect("the run ends once the meter answers")
        .unwrap();
    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    assert_eq!(done.stops_done, 54);
    assert_eq!(
        bench.remaining_faults(Role::DmmZ).drop,
        0,
        "every dropped reply was asked for"
    );
    daemon.shutdown().await;
}
