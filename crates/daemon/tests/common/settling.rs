//! A simulated bench with transients and a run on it to its end, for the settling tests and
//! the settling benchmark.

use std::sync::Arc;

use super::{client, config, config_text, daemon, operate, Stand};
use trical_proto::v1 as pb;
use trical_sim::{RunningBench, SimBench, SimConfig, StageConfig, TransientConfig};
use trical_solver::Reading;

/// Simulated seconds per wall second of these tests' bench.
pub const TIME_SCALE: f64 = 0.0005;

/// The bench: noise 2 uV, no bench errors, default transients, seed `seed`.
pub fn transient_bench(dir: &std::path::Path, stand: Stand, seed: u64) -> Arc<RunningBench> {
    transient_bench_at(dir, stand, seed, TIME_SCALE)
}

/// [`transient_bench`] at `time_scale` wall seconds per simulated second.
pub fn transient_bench_at(
    dir: &std::path::Path,
    stand: Stand,
    seed: u64,
    time_scale: f64,
) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(time_scale);
    config.seed = seed;
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    config.transient = Some(TransientConfig::default());
    if stand == Stand::Motorised {
        config.instruments.stage = Some(StageConfig::default());
    }
    Arc::new(SimBench::start(config).unwrap())
}

/// The settling limit of [`adaptive_plan`], simulated seconds: 2 wall seconds at
/// [`TIME_SCALE`], so that a machine stalled for a second (the daemon times a stop by its wall
/// clock) cannot flip a stop to NOT settled; the slowest transient (tau 30 s from 50 ug) needs
/// under 300.
pub const SETTLE_LIMIT_SIM_S: f64 = 4000.0;

/// `[plan]` for adaptive settling, its durations the simulated ones at [`TIME_SCALE`]: a
/// minimum of 1 s, a limit of [`SETTLE_LIMIT_SIM_S`], time constants credited up to 60 s.
pub fn adaptive_plan() -> String {
    adaptive_plan_with_limit(SETTLE_LIMIT_SIM_S)
}

/// [`adaptive_plan`] with another settling limit, simulated seconds (a test of a stop that
/// never settles: a stall only makes its verdict, NOT settled, come sooner).
pub fn adaptive_plan_with_limit(limit_sim_s: f64) -> String {
    adaptive_plan_at(limit_sim_s, TIME_SCALE)
}

/// [`adaptive_plan_with_limit`] for a bench at `time_scale`.
pub fn adaptive_plan_at(limit_sim_s: f64, time_scale: f64) -> String {
    format!(
        "[plan]\nsettling = \"adaptive\"\nsettle_s = {}\nsettle_limit_s = {}\nsettle_tau_max_s = {}\ntarget_std_v = 2e-7\n",
        1.0 * time_scale,
        limit_sim_s * time_scale,
        60.0 * time_scale
    )
}

/// A finished run and the bench's truth about it.
pub struct Finished {
    /// `readings.csv`.
    pub readings: Vec<Reading>,
    /// The run at its end.
    pub run: pb::Run,
    /// The solved coefficients (U0, then K by rows).
    pub coefficients: [f64; 12],
    /// The simulated block's.
    pub truth: [f64; 12],
    /// Every move's transient, with the readings served.
    pub transients: Vec<trical_sim::TransientRecord>,
    /// The certificate (report.html), whose method section lists the deviations.
    pub deviations: String,
    /// The gravity check's worst |g_p - g|, g.
    pub worst_gravity_g: f64,
    /// Simulated seconds from the start to the end of the run.
    pub bench_time_sim_s: f64,
    /// Every event a watcher asking for the live approach received (`WatchRunRequest.approach`),
    /// in order: the journal's and the seq-0 `stop_approach` ones ([`calibrate_watching_approach`]
    /// only; empty otherwise).
    pub watched_with_approach: Vec<pb::RunEvent>,
    /// Every event the watcher that answered the prompts (not asking for it) received.
    pub watched: Vec<pb::RunEvent>,
}

/// A run of `plan` (`standard`, `extended`) with `plan_toml` as `[plan]` on `bench`, to its
/// end; also the simulated seconds it took (start to completion).
pub async fn calibrate(
    dir: &std::path::Path,
    bench: &Arc<RunningBench>,
    stand: Stand,
    plan: &str,
    plan_toml: &str,
) -> Finished {
    calibrate_samples(dir, bench, stand, plan, plan_toml, 5).await
}

/// [`calibrate`] with `samples_per_stop = samples` (a fixed settle's readings, an adaptive
/// one's block).
pub async fn calibrate_samples(
    dir: &std::path::Path,
    bench: &Arc<RunningBench>,
    stand: Stand,
    plan: &str,
    plan_toml: &str,
    samples: u32,
) -> Finished {
    calibrate_with(dir, bench, stand, plan, plan_toml, samples, false).await
}

/// [`calibrate`] with a second watcher asking for the live approach
/// ([`Finished::watched_with_approach`]).
pub async fn calibrate_watching_approach(
    dir: &std::path::Path,
    bench: &Arc<RunningBench>,
    stand: Stand,
    plan: &str,
    plan_toml: &str,
) -> Finished {
    calibrate_with(dir, bench, stand, plan, plan_toml, 5, true).await
}

async fn calibrate_with(
    dir: &std::path::Path,
    bench: &Arc<RunningBench>,
    stand: Stand,
    plan: &str,
    plan_toml: &str,
    samples: u32,
    watch_approach: bool,
) -> Finished {
    let text = config_text(stand, "")
        .replace("[plan]\nsettle_s = 0.0\n", plan_toml)
        .replace(
            "samples_per_stop = 5",
            &format!("samples_per_stop = {samples}"),
        );
    let config = config(dir, &text);
    let daemon = daemon(&config, bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-SETTLE".into(),
            operator: "test".into(),
            plan: plan.into(),
            solver: "least-squares".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let started_sim_s = bench.sim_time_s();
    let approach_watcher = if watch_approach {
        let mut approach_stream = client(&daemon)
            .await
            .watch_run(pb::WatchRunRequest {
                run_id: run.id.clone(),
                after_seq: 0,
                approach: true,
            })
            .await
            .unwrap()
            .into_inner();
        Some(tokio::spawn(async move {
            let mut seen = Vec::new();
            while let Ok(Some(event)) = approach_stream.message().await {
                seen.push(event);
            }
            seen
        }))
    } else {
        None
    };
    let watched = tokio::time::timeout(
        std::time::Duration::from_secs(240),
        operate(client(&daemon).await, bench.clone(), run.id.clone()),
    )
    .await
    .expect("the run ends within four minutes");
    let watched_with_approach = match approach_watcher {
        Some(watcher) => watcher.await.unwrap(),
        None => Vec::new(),
    };
    let bench_time_sim_s = bench.sim_time_s() - started_sim_s;
    let run = super::get_run(&mut api, run.id.clone()).await;
    assert_eq!(run.state(), pb::RunState::Completed, "{:?}", run.last_fault);
    let result = super::get_result(&mut api, run.id.clone()).await;
    let worst_gravity_g = result
        .gravity_check
        .as_ref()
        .map_or(f64::NAN, |g| g.worst_deviation_g);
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
        worst_gravity_g,
        bench_time_sim_s,
        watched_with_approach,
        watched,
    }
}

impl Finished {
    /// The moves that served readings to all three channels, in order: one per stop that
    /// ends its move.
    pub fn moves_with_readings(&self) -> Vec<&trical_sim::TransientRecord> {
        self.transients
            .iter()
            .filter(|t| t.served_v.iter().all(|s| !s.is_empty()))
            .collect()
    }

    /// The largest |coefficient - truth| over the 12, in the coefficients' own units.
    pub fn worst_error(&self) -> f64 {
        self.coefficients
            .iter()
            .zip(self.truth)
            .map(|(g, t)| (g - t).abs())
            .fold(0.0, f64::max)
    }
}

/// Per channel of `reading`, whose mean averaged the last `n_samples` readings `record`
/// served: the transient in that mean and the mean's standard error, volts.
pub fn transient_in_mean(
    reading: &Reading,
    record: &trical_sim::TransientRecord,
) -> [(f64, f64); 3] {
    let n = reading.n_samples as usize;
    let std = reading.std_v.expect("stds recorded");
    [0, 1, 2].map(|c| {
        let served = &record.served_v[c];
        assert!(served.len() >= n, "the mean's readings were served");
        let last = &served[served.len() - n..];
        (
            last.iter().sum::<f64>() / n as f64,
            std[c] / (n as f64).sqrt(),
        )
    })
}
