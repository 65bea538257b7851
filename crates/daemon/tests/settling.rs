//! Adaptive settling on the simulated bench with transients (trical-sim's `[transient]`: after
//! every move each channel approaches its value as `A exp(-t / tau)`, A 5-50 ug, tau 3-30 s,
//! plus the fixture's ringing), through the real daemon, gRPC server and drivers over ptys.
//!
//! The truth is the simulator's own record of every move's transient and of the transient in
//! every reading it served: the transient left in a recorded mean is the mean of the transient
//! in the readings that mean averaged (the last `n_samples` of its move), which the daemon
//! never sees.

mod common;

use std::sync::Arc;

use common::{client, config, config_text, daemon, operate, Stand};
use trical_proto::v1 as pb;
use trical_sim::{Fault, RunningBench, SimBench, SimConfig, StageConfig, TransientConfig};
use trical_solver::Reading;

/// Simulated seconds per wall second of these tests' bench.
const TIME_SCALE: f64 = 0.0005;

/// The bench: noise 2 uV, no bench errors, default transients, seed `seed`.
fn transient_bench(dir: &std::path::Path, stand: Stand, seed: u64) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(TIME_SCALE);
    config.seed = seed;
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    config.transient = Some(TransientConfig::default());
    if stand == Stand::Motorised {
        config.instruments.stage = Some(StageConfig::default());
    }
    Arc::new(SimBench::start(config).unwrap())
}

/// `[plan]` for adaptive settling, its durations the simulated ones at [`TIME_SCALE`]: a
/// minimum of 1 s, a limit of 500 s, time constants credited up to 60 s.
fn adaptive_plan() -> String {
    format!(
        "[plan]\nsettling = \"adaptive\"\nsettle_s = {}\nsettle_limit_s = {}\nsettle_tau_max_s = {}\ntarget_std_v = 2e-7\n",
        1.0 * TIME_SCALE,
        500.0 * TIME_SCALE,
        60.0 * TIME_SCALE
    )
}

struct Finished {
    readings: Vec<Reading>,
    run: pb::Run,
    coefficients: [f64; 12],
    truth: [f64; 12],
    transients: Vec<trical_sim::TransientRecord>,
    deviations: String,
}

/// A standard run with `plan_toml` on `bench`, to its end.
async fn standard_run(
    dir: &std::path::Path,
    bench: &Arc<RunningBench>,
    stand: Stand,
    plan_toml: &str,
) -> Finished {
    let text = config_text(stand, "").replace("[plan]\nsettle_s = 0.0\n", plan_toml);
    let config = config(dir, &text);
    let daemon = daemon(&config, bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-SETTLE".into(),
            operator: "test".into(),
            plan: "standard".into(),
            solver: "least-squares".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    tokio::time::timeout(
        std::time::Duration::from_secs(240),
        operate(client(&daemon).await, bench.clone(), run.id.clone()),
    )
    .await
    .expect("the run ends within four minutes");
    let run = api
        .get_run(pb::GetRunRequest {
            run_id: run.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(run.state(), pb::RunState::Completed, "{:?}", run.last_fault);
    let result = api
        .get_result(pb::GetResultRequest {
            run_id: run.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let c = result.coefficients.unwrap();
    let mut coefficients = [0.0; 12];
    for (slot, v) in coefficients
        .iter_mut()
        .zip(c.u0_v.iter().chain(c.k_v_per_g.iter()))
    {
        *slot = *v;
    }
    let run_dir = config.storage.data_dir.join("runs").join(&run.id);
    let readings = trical_readings::parse(
        std::fs::read(run_dir.join("readings.csv"))
            .unwrap()
            .as_slice(),
    )
    .unwrap()
    .readings;
    let deviations = std::fs::read_to_string(run_dir.join("report.html")).unwrap();
    Finished {
        readings,
        run,
        coefficients,
        truth: bench.truth().coefficients.to_array(),
        transients: bench.transients(),
        deviations,
    }
}

/// For each recorded stop that ends its move (in order) and channel: the transient in its mean
/// and the mean's standard error, volts. The moves that served readings, in order, are the
/// stops'; a stop at the angle of the stop before it in the same mounting (position 1 of the
/// next pass after position 9, on a manual head: no turn) shares that stop's move, and only
/// the later of the two is judged (the readings of the earlier lie somewhere before it).
fn transient_in_means(done: &Finished, stand: Stand) -> Vec<[(f64, f64); 3]> {
    let moves: Vec<_> = done
        .transients
        .iter()
        .filter(|t| t.served_v.iter().all(|s| !s.is_empty()))
        .collect();
    let ends_its_move: Vec<bool> = (0..done.readings.len())
        .map(|i| {
            done.readings.get(i + 1).is_none_or(|next| {
                let r = &done.readings[i];
                stand == Stand::Motorised
                    || next.mounting != r.mounting
                    || tricald::run::engine::angle_distance_deg(next.phi_set_deg, r.phi_set_deg)
                        > 1e-9
            })
        })
        .collect();
    let judged: Vec<&Reading> = done
        .readings
        .iter()
        .zip(&ends_its_move)
        .filter(|(_, ends)| **ends)
        .map(|(r, _)| r)
        .collect();
    assert_eq!(moves.len(), judged.len(), "one move with readings per stop");
    judged
        .into_iter()
        .zip(moves)
        .map(|(r, t)| {
            let n = r.n_samples as usize;
            let std = r.std_v.expect("stds recorded");
            [0, 1, 2].map(|c| {
                let served = &t.served_v[c];
                assert!(served.len() >= n, "the mean's readings were served");
                let last = &served[served.len() - n..];
                (
                    last.iter().sum::<f64>() / n as f64,
                    std[c] / (n as f64).sqrt(),
                )
            })
        })
        .collect()
}

/// The largest |coefficient - truth| over the 12, in the coefficients' own units.
fn worst_error(done: &Finished) -> f64 {
    done.coefficients
        .iter()
        .zip(done.truth)
        .map(|(g, t)| (g - t).abs())
        .fold(0.0, f64::max)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fixed_settle_shorter_than_the_transients_biases_the_coefficients_and_adaptive_settling_does_not(
) {
    let dir = tempfile::tempdir().unwrap();
    // Fixed: 2 simulated seconds after each move, 5 readings.
    let fixed_bench = transient_bench(dir.path(), Stand::Manual, 21);
    let fixed = standard_run(
        dir.path(),
        &fixed_bench,
        Stand::Manual,
        &format!("[plan]\nsettle_s = {}\n", 2.0 * TIME_SCALE),
    )
    .await;
    drop(fixed_bench);
    let fixed_means = transient_in_means(&fixed, Stand::Manual);
    let fixed_worst_ratio = fixed_means
        .iter()
        .flatten()
        .map(|(t, se)| t.abs() / se)
        .fold(0.0, f64::max);
    assert!(
        fixed_worst_ratio > 10.0,
        "a 2 s settle leaves transients of {fixed_worst_ratio:.1} standard errors"
    );

    let dir2 = tempfile::tempdir().unwrap();
    let adaptive_bench = transient_bench(dir2.path(), Stand::Manual, 21);
    let adaptive = standard_run(
        dir2.path(),
        &adaptive_bench,
        Stand::Manual,
        &adaptive_plan(),
    )
    .await;
    let means = transient_in_means(&adaptive, Stand::Manual);
    for r in &adaptive.readings {
        let settling = r.settling.expect("adaptive stops say how they settled");
        assert!(settling.settled, "settled: {r:?}");
    }
    assert_eq!(means.len(), 50, "50 of the 54 stops end their move");
    for (stop, channels) in means.iter().enumerate() {
        for (c, (transient, se)) in channels.iter().enumerate() {
            assert!(
                transient.abs() < 0.1 * se,
                "stop {stop} channel {c}: a transient of {transient:.3e} V left in a mean of standard error {se:.3e} V"
            );
        }
    }
    assert_eq!(
        adaptive.run.stops_done, 54,
        "every stop recorded once, none measured again"
    );
    assert!(
        !adaptive.deviations.contains("NOT settled"),
        "no stop flagged"
    );
    // The coefficients: the fixed run's bias is many times the adaptive run's error.
    let (fixed_error, adaptive_error) = (worst_error(&fixed), worst_error(&adaptive));
    assert!(
        fixed_error > 5.0 * adaptive_error,
        "worst coefficient error: fixed {fixed_error:.3e}, adaptive {adaptive_error:.3e}"
    );
    assert!(
        adaptive_error < 3e-6,
        "adaptive worst coefficient error {adaptive_error:.3e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_motorised_stage_settles_each_stop_by_its_readings_too() {
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, 33);
    let done = standard_run(dir.path(), &bench, Stand::Motorised, &adaptive_plan()).await;
    let means = transient_in_means(&done, Stand::Motorised);
    let settle: Vec<f64> = done
        .readings
        .iter()
        .map(|r| r.settling.expect("settling recorded").settle_s)
        .collect();
    for (stop, channels) in means.iter().enumerate() {
        for (c, (transient, se)) in channels.iter().enumerate() {
            assert!(
                transient.abs() < 0.1 * se,
                "stop {stop} channel {c}: {transient:.3e} V in a mean of standard error {se:.3e} V"
            );
        }
    }
    // Each stop as long as its own transient: the settle times differ from stop to stop.
    let (min, max) = settle
        .iter()
        .fold((f64::MAX, 0.0f64), |(lo, hi), s| (lo.min(*s), hi.max(*s)));
    assert!(max > 1.5 * min, "settle times {min:.4}..{max:.4} s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_that_never_settles_is_measured_again_then_flagged_and_the_run_completes() {
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Manual, 44);
    // The first move the run makes is the mount of M1: its stop 1 creeps on channel y.
    bench
        .inject(Fault::Creep {
            channel: 1,
            volts_per_s: 1e-6,
        })
        .unwrap();
    let done = standard_run(dir.path(), &bench, Stand::Manual, &adaptive_plan()).await;
    let flagged: Vec<(String, u32, u32)> = done
        .readings
        .iter()
        .filter(|r| !r.settling.expect("settling recorded").settled)
        .map(|r| (r.mounting.to_string(), r.pass, r.position))
        .collect();
    assert_eq!(flagged, vec![("M1".to_string(), 1, 1)]);
    assert_eq!(done.readings.len(), 54, "the run completes");
    let html = &done.deviations;
    assert!(
        html.contains("Stop re-measured at M1 pass 1 position 1: channel y did not settle within"),
        "{html}"
    );
    assert!(
        html.contains(
            "Stop recorded as NOT settled at M1 pass 1 position 1: channel y did not settle within"
        ),
        "{html}"
    );
}
