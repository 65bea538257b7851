//! The temperature sweep's benchmark (issues 6 and 15): a three-set-point sweep of the
//! standard plan on the simulated chamber, in the plain mounting-major order and in the
//! serpentine order, this program playing the operator through the API. For each it prints
//! the sweep's wall time against the sum of its soak times (a set point commanded to its soak
//! complete, as this client sees the events) and its test times (a soak complete to the last
//! stop recorded at that set point), in wall and in simulated seconds (the ratio is what the
//! daemon adds around them: mounting prompts, the first turns, the final solve), each soak
//! against its share of the physical floor, and the error of the daemon's ETA
//! (`StopRecorded.run_eta_s`) at 25, 50 and 75 % of the stops against the time that really
//! remained to the last stop. For the overdriven sweeps it compares the fitted temperature
//! models with the mounting-major sweep's (the same simulated block): the data must be as good.
//!
//! `cargo bench -p tricald --bench thermal` (`-- slow`: only the slow
//! chamber's two sweeps; `-- events`: print every soak event).

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use trical_proto::v1 as pb;

use common::thermal::{daemon, sweep_request, thermal_bench_with, thermal_config_with, TIME_SCALE};
use trical_sim::config::ChamberConfig;

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a runtime");
    // `cargo bench -p tricald --bench thermal -- slow`: only the slow chamber's sweeps.
    let slow_only = std::env::args().any(|a| a == "slow");
    if !slow_only {
        fast_chamber(&runtime);
    }
    slow_chamber(&runtime);
}

/// The sweeps on a fast chamber (air 100 s, block 300 s), ideal and like a real one.
fn fast_chamber(runtime: &tokio::runtime::Runtime) {
    let ideal = ChamberConfig {
        tau_air_s: 100.0,
        tau_block_s: 300.0,
        ..ChamberConfig::default()
    };
    let plain = runtime.block_on(sweep("mounting-major", ideal, ""));
    let serpentine = runtime.block_on(sweep("serpentine", ideal, ""));
    let overdriven = runtime.block_on(sweep("serpentine", ideal, OVERDRIVE));
    // A chamber like a real one: heating at most 3 C/min, cooling 1.5 C/min, 10 % overshoot.
    runtime.block_on(sweep(
        "serpentine",
        ChamberConfig {
            max_heating_c_per_min: 3.0,
            max_cooling_c_per_min: 1.5,
            overshoot: 0.1,
            ..ideal
        },
        OVERDRIVE,
    ));
    println!(
        "serpentine / mounting-major sweep time (simulated) = {:.3} ({:.2} h vs {:.2} h)",
        serpentine.wall_sim_s / plain.wall_sim_s,
        serpentine.wall_sim_s / 3600.0,
        plain.wall_sim_s / 3600.0
    );
    println!(
        "serpentine with overdrive / mounting-major = {:.3} ({:.2} h); / the physical floor = {:.3}",
        overdriven.wall_sim_s / plain.wall_sim_s,
        overdriven.wall_sim_s / 3600.0,
        overdriven.wall_sim_s / overdriven.floor_sim_s
    );
    print_model_agreement("serpentine with overdrive", &plain, &overdriven);
}

/// The sweeps on the slow chamber.
fn slow_chamber(runtime: &tokio::runtime::Runtime) {
    // The default simulated bench's chamber (config/sim-bench.toml: air 600 s, block 1800 s),
    // where the soaks are most of a sweep.
    let slow = ChamberConfig {
        tau_air_s: 600.0,
        tau_block_s: 1800.0,
        ..ChamberConfig::default()
    };
    let slow_plain = runtime.block_on(sweep("mounting-major", slow, ""));
    let slow_fast = runtime.block_on(sweep("serpentine", slow, OVERDRIVE));
    println!(
        "slow chamber: serpentine with overdrive / mounting-major = {:.3} ({:.2} h vs {:.2} h); / the physical floor = {:.3}",
        slow_fast.wall_sim_s / slow_plain.wall_sim_s,
        slow_fast.wall_sim_s / 3600.0,
        slow_plain.wall_sim_s / 3600.0,
        slow_fast.wall_sim_s / slow_fast.floor_sim_s
    );
    print_model_agreement(
        "slow chamber, serpentine with overdrive",
        &slow_plain,
        &slow_fast,
    );
}

/// `[thermal]` lines of the overdriven sweeps.
const OVERDRIVE: &str = "overdrive = true\nmax_overshoot_c = 10.0";

/// How far beyond a set point the floor's chamber may drive the block's surroundings, C (the
/// overdrive's `max_overshoot_c`).
const FLOOR_OVERSHOOT_C: f64 = 10.0;

/// A sweep's simulated seconds, its physical floor and its fitted temperature models.
struct Swept {
    wall_sim_s: f64,
    floor_sim_s: f64,
    /// Each model's name, first-order slope and its standard uncertainty.
    slopes: Vec<(String, f64, f64)>,
}

/// How the temperature models of `fast` agree with those of `plain` (the same block): the
/// worst `|slope difference| / sqrt(u_1^2 + u_2^2)` over the models, and how many exceed 2.
fn print_model_agreement(what: &str, plain: &Swept, fast: &Swept) {
    let z: Vec<f64> = plain
        .slopes
        .iter()
        .zip(&fast.slopes)
        .map(|((_, a, ua), (_, b, ub))| (a - b).abs() / (ua * ua + ub * ub).sqrt())
        .collect();
    let worst = z.iter().copied().fold(0.0, f64::max);
    println!(
        "{what}: temperature models against mounting-major's: worst |difference| = {worst:.2} \
         combined standard uncertainties over {} slopes, {} beyond 2",
        z.len(),
        z.iter().filter(|&&z| z > 2.0).count()
    );
    if std::env::args().any(|a| a == "events") {
        for (((name, a, ua), (_, b, ub)), z) in plain.slopes.iter().zip(&fast.slopes).zip(&z) {
            println!("    {name}: {a:.4e} +- {ua:.1e} vs {b:.4e} +- {ub:.1e} ({z:.2})");
        }
    }
}

/// Runs the sweep in `order` on `chamber` with the `[thermal]` lines `thermal`; returns its
/// simulated seconds and its physical floor: over the set-point changes, the time a block
/// (time constant `tau_block_s`) needs to enter the band with its surroundings at the limit
/// (`FLOOR_OVERSHOOT_C` beyond the set point) at once, plus each soak's hold and the test times.
async fn sweep(order: &str, chamber: ChamberConfig, thermal: &str) -> Swept {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let bench = thermal_bench_with(dir.path(), chamber);
    let config = thermal_config_with(dir.path(), 120.0, thermal, "");
    let daemon = daemon(&config, &bench).await;
    let mut api = common::client(&daemon).await;
    let set_points = [0.0, 20.0, 45.0];
    let sim = |d: Duration| d.as_secs_f64() / TIME_SCALE;
    let started = Instant::now();
    let run = api
        .start_run(pb::StartRunRequest {
            order: order.into(),
            ..sweep_request("SN-BENCH", &set_points)
        })
        .await
        .expect("the sweep starts")
        .into_inner();
    // The operator, timing every event as it arrives.
    let mut stream = api
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .expect("a watch")
        .into_inner();
    let mut soak_total = Duration::ZERO;
    let mut test_total = Duration::ZERO;
    let mut soak_started: Option<Instant> = None;
    let mut test_started: Option<Instant> = None;
    let mut last_recorded = started;
    let mut soaks = 0;
    // The set point of each settled soak and how long it took (wall), in order.
    let mut events_soaked: Vec<(String, Duration)> = Vec::new();
    // (when, the daemon's ETA) at every recorded stop.
    let mut etas: Vec<(Instant, f64)> = Vec::new();
    let close_test = |test_started: &mut Option<Instant>, total: &mut Duration, end: Instant| {
        if let Some(t) = test_started.take() {
            *total += end - t;
        }
    };
    // `-- events`: print the soak events as they come (what the overdrive planned and did).
    let print_events = std::env::args().any(|a| a == "events");
    while let Ok(Some(event)) = stream.message().await {
        let now = Instant::now();
        if let (true, Some(pb::run_event::Kind::Soak(text))) = (print_events, &event.kind) {
            println!("    [{:.0} s] {text}", sim(now - started));
        }
        match &event.kind {
            Some(pb::run_event::Kind::Soak(text)) if text.starts_with("set point") => {
                close_test(&mut test_started, &mut test_total, last_recorded);
                soak_started = Some(now);
            }
            Some(pb::run_event::Kind::Soak(text)) if text.starts_with("soaked") => {
                if let Some(s) = soak_started.take() {
                    soak_total += now - s;
                    soaks += 1;
                    if let Some(t) = text
                        .strip_prefix("soaked at ")
                        .and_then(|t| t.split(' ').next())
                    {
                        events_soaked.push((t.to_string(), now - s));
                    }
                }
                test_started = Some(now);
            }
            Some(pb::run_event::Kind::StopRecorded(recorded)) => {
                last_recorded = now;
                etas.push((now, recorded.run_eta_s));
            }
            Some(pb::run_event::Kind::Prompt(prompt)) if prompt.kind != "turn" => {
                close_test(&mut test_started, &mut test_total, last_recorded);
                bench.set_mounting(prompt.mounting.parse().expect("a mounting"));
                api.respond_prompt(pb::RespondPromptRequest {
                    run_id: run.id.clone(),
                    prompt_id: prompt.prompt_id.clone(),
                    accept: true,
                    note: "bench".into(),
                })
                .await
                .expect("the prompt is answered");
            }
            _ => {}
        }
    }
    close_test(&mut test_started, &mut test_total, last_recorded);
    let wall = started.elapsed();
    let done = api
        .get_run(pb::GetRunRequest {
            run_id: run.id.clone(),
        })
        .await
        .expect("the run")
        .into_inner();
    let sum = soak_total + test_total;
    // The floor: the steps the sweep took, from the block's start.
    let band_c = config.thermal.block_band_c;
    let soak_min_sim_s = config.thermal.soak_min_s / TIME_SCALE;
    let mut floor_sim_s = sim(test_total);
    let mut at_c = 20.0;
    let mut soak_lines = Vec::new();
    for (text, took) in events_soaked.iter() {
        let target: f64 = text.parse().expect("a set point");
        let step = (target - at_c).abs();
        let floor = chamber.tau_block_s
            * ((FLOOR_OVERSHOOT_C + step) / (FLOOR_OVERSHOOT_C + band_c))
                .max(1.0)
                .ln()
            + soak_min_sim_s;
        floor_sim_s += floor;
        soak_lines.push(format!(
            "    soak {at_c} -> {target} C: {:.0} s simulated, floor {floor:.0} s ({:.2}x)",
            sim(*took),
            sim(*took) / floor
        ));
        at_c = target;
    }
    println!(
        "sweep ({order}; {thermal:?}; chamber heating {} C/min, cooling {} C/min, overshoot {}): {} set points x 2 mountings, {} stops, state {:?}",
        chamber.max_heating_c_per_min,
        chamber.max_cooling_c_per_min,
        chamber.overshoot,
        set_points.len(),
        done.stops_done,
        done.state()
    );
    println!(
        "  soaks: {soaks}, {:.2} s wall ({:.0} s simulated)",
        soak_total.as_secs_f64(),
        sim(soak_total)
    );
    for line in &soak_lines {
        println!("{line}");
    }
    println!(
        "  tests: {:.2} s wall ({:.0} s simulated)",
        test_total.as_secs_f64(),
        sim(test_total)
    );
    println!(
        "  sweep: {:.2} s wall ({:.0} s simulated); estimated at the start: {:.0} s (wall)",
        wall.as_secs_f64(),
        sim(wall),
        run.estimated_duration_s
    );
    println!(
        "  wall / (soaks + tests) = {:.3}",
        wall.as_secs_f64() / sum.as_secs_f64()
    );
    for percent in [25, 50, 75] {
        let i = etas.len() * percent / 100;
        let (at, eta_s) = etas[i.min(etas.len() - 1)];
        let actual = (last_recorded - at).as_secs_f64();
        println!(
            "  ETA at {percent} % of the stops: {eta_s:.2} s, {actual:.2} s really left: error {:+.1} %",
            100.0 * (eta_s - actual) / actual
        );
    }
    println!(
        "  physical floor: {:.0} s simulated ({:.2} h); sweep / floor = {:.3}",
        floor_sim_s,
        floor_sim_s / 3600.0,
        sim(wall) / floor_sim_s
    );
    let result = api
        .get_result(pb::GetResultRequest {
            run_id: run.id.clone(),
        })
        .await
        .expect("the result")
        .into_inner();
    let json: serde_json::Value = serde_json::from_str(&result.report_json).expect("JSON");
    let slopes = json["thermal"]["model"]["models"]
        .as_array()
        .expect("temperature models")
        .iter()
        .map(|m| {
            (
                m["name"].to_string(),
                m["terms"][1].as_f64().expect("a slope"),
                m["terms_std"][1].as_f64().expect("its uncertainty"),
            )
        })
        .collect();
    daemon.shutdown().await;
    Swept {
        wall_sim_s: sim(wall),
        floor_sim_s,
        slopes,
    }
}
