//! The overnight sweep as a lab runs it (issue 35): the shipped `config/sim.toml` and
//! `config/sim-bench.toml` (transients, adaptive settling, the slow chamber: air 600 s, block
//! 1,800 s), a 0/20/40 C sweep of the standard plan, this program playing the operator through
//! the API. Returns the sweep's simulated hours, the ETA's errors, and the 12 temperature
//! slopes against the simulator's own truth (`[block] temperature_coefficients_per_c`, which
//! the daemon never reads).

use std::path::Path;
use std::time::Instant;

use trical_proto::v1 as pb;
use tricald::config::Config;

/// The shipped daemon configuration.
pub const DAEMON_CONFIG: &str = include_str!("../../../../config/sim.toml");
/// The shipped simulated bench.
pub const BENCH_CONFIG: &str = include_str!("../../../../config/sim-bench.toml");

/// One overnight sweep's set-up.
#[derive(Debug, Clone)]
pub struct Night {
    /// The simulator's seed (its bench errors, noise, transients).
    pub seed: u64,
    /// Wall seconds per simulated second (default: the shipped configuration's).
    pub time_scale: f64,
    /// The set points, C.
    pub set_points_c: Vec<f64>,
    /// `[thermal]` lines added to (or overriding) the shipped ones.
    pub thermal: String,
    /// `[instruments.chamber]` lines added to the shipped simulated bench (its time constants).
    pub chamber: String,
    /// The estimator (empty: the plan's default).
    pub solver: String,
    /// The sweep order (empty: serpentine).
    pub order: String,
    /// Text replacements in the shipped daemon configuration (`from`, `to`), applied first.
    pub replace: Vec<(String, String)>,
    /// Run in this directory and leave it (its configuration and journal) for
    /// [`resolve_night`]; `None`: a temporary directory.
    pub keep: Option<std::path::PathBuf>,
}

/// The shipped daemon configuration's `[sim] time_scale`: the bench as configured.
pub fn shipped_time_scale() -> f64 {
    DAEMON_CONFIG
        .lines()
        .find_map(|l| {
            let (key, value) = l.split_once('=')?;
            (key.trim() == "time_scale").then(|| value.split('#').next()?.trim().parse().ok())?
        })
        .expect("config/sim.toml sets [sim] time_scale")
}

impl Default for Night {
    fn default() -> Self {
        Night {
            seed: 1,
            time_scale: shipped_time_scale(),
            set_points_c: vec![0.0, 20.0, 40.0],
            thermal: String::new(),
            chamber: String::new(),
            solver: String::new(),
            order: String::new(),
            replace: Vec::new(),
            keep: None,
        }
    }
}

/// What one overnight sweep gave.
#[derive(Debug, Clone)]
pub struct NightResult {
    /// The run's final state.
    pub state: pb::RunState,
    /// Stops recorded.
    pub stops: u32,
    /// From the start request to the run's end, simulated hours.
    pub sim_hours: f64,
    /// Of which soaking (a set point commanded to its soak complete), simulated hours.
    pub soak_hours: f64,
    /// The mean settle time of a stop (its move's end to settled), simulated seconds.
    pub mean_settle_s: f64,
    /// The mean samples a stop averaged per channel.
    pub mean_samples: f64,
    /// The daemon's ETA error at 25, 50 and 75 % of the stops: (ETA - really left) / really
    /// left.
    pub eta_errors: [f64; 3],
    /// Every recorded stop's ETA and the wall time really left after it, simulated seconds.
    pub eta_trace: Vec<(f64, f64)>,
    /// Each temperature model's name, first-order term, its standard uncertainty and the
    /// simulator's true first-order coefficient.
    pub slopes: Vec<(String, f64, f64, f64)>,
    /// The largest |coefficient at T_ref - truth at T_ref| over the 12, each in units of the
    /// coefficient's scale (V for biases, V/g for scale factors and cross terms).
    pub worst_reference_error: f64,
    /// The result's JSON.
    pub result: serde_json::Value,
}

impl NightResult {
    /// The slopes' z = (fitted - truth) / u.
    pub fn slope_z(&self) -> Vec<f64> {
        self.slopes
            .iter()
            .map(|(_, fitted, u, truth)| (fitted - truth) / u)
            .collect()
    }

    /// RMS and max |z| of the slopes.
    pub fn slope_z_summary(&self) -> (f64, f64) {
        let z = self.slope_z();
        let rms = (z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64).sqrt();
        (rms, z.iter().map(|z| z.abs()).fold(0.0, f64::max))
    }
}

/// The shipped configuration in `dir`, at `night`'s seed and time scale: every wall-time
/// setting scaled so that it stays the same simulated time.
pub fn night_config(dir: &Path, night: &Night) -> Config {
    let bench = format!("{BENCH_CONFIG}\n")
        .replace("seed = 1\n", &format!("seed = {}\n", night.seed))
        .replace(
            "max_ramp_c_per_min = 0.0",
            &format!("max_ramp_c_per_min = 0.0\n{}", night.chamber),
        );
    std::fs::write(dir.join("sim-bench.toml"), bench).unwrap();
    let shipped = night
        .replace
        .iter()
        .fold(DAEMON_CONFIG.to_string(), |text, (from, to)| {
            text.replace(from, to)
        });
    // The shipped `[thermal]` lines of the keys the night sets go; the night's lines open
    // the section.
    let keys: Vec<&str> = night
        .thermal
        .lines()
        .filter_map(|l| l.split_once('=').map(|(k, _)| k.trim()))
        .collect();
    let mut in_thermal = false;
    let daemon: String = shipped
        .replace("data_dir = \"../data\"", "data_dir = \"data\"")
        .lines()
        .filter(|line| {
            if line.starts_with('[') {
                in_thermal = line.starts_with("[thermal]");
                return true;
            }
            let key = line.split('=').next().unwrap_or("").trim();
            !(in_thermal && keys.contains(&key))
        })
        .map(|l| {
            if l.starts_with("[thermal]") {
                format!("{l}\n{}\n", night.thermal)
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let path = dir.join("tricald.toml");
    std::fs::write(&path, daemon).unwrap();
    let mut config = Config::load(&path).unwrap();
    let sim = config.sim.as_mut().expect("[sim]");
    let factor = night.time_scale / sim.bench.time_scale;
    sim.bench.time_scale = night.time_scale;
    config.web = None;
    config.stand.stillness_window_s *= factor;
    config.plan.settle_s *= factor;
    config.plan.settle_limit_s *= factor;
    config.plan.settle_tau_max_s *= factor;
    config.thermal.soak_min_s *= factor;
    config.thermal.soak_limit_s *= factor;
    config.thermal.poll_s *= factor;
    config.thermal.ramp_c_per_min /= factor;
    config
}

/// The daemon of `config` on 127.0.0.1:0 with its own simulated bench (`[sim]`), and a client.
async fn start_daemon(
    config: &Config,
) -> (
    tricald::api::server::RunningDaemon,
    std::sync::Arc<trical_sim::RunningBench>,
    trical_proto::v1::bench_client::BenchClient<tonic::transport::Channel>,
) {
    let daemon = tricald::api::server::start(
        config,
        tricald::api::server::StartOptions {
            listen: Some("127.0.0.1:0".parse().unwrap()),
            ..Default::default()
        },
    )
    .await
    .expect("the daemon starts");
    let bench = daemon.sim.clone().expect("the simulated bench");
    let api = super::client(&daemon).await;
    (daemon, bench, api)
}

/// Runs one overnight sweep to its end, accepting every prompt.
pub async fn run_night(night: &Night) -> NightResult {
    let temporary = tempfile::tempdir().expect("a temporary directory");
    let dir = match &night.keep {
        Some(kept) => {
            std::fs::create_dir_all(kept).expect("the kept directory");
            kept.clone()
        }
        None => temporary.path().to_path_buf(),
    };
    let config = night_config(&dir, night);
    let (daemon, bench, mut api) = start_daemon(&config).await;
    let started = Instant::now();
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: format!("SN-NIGHT-{}", night.seed),
            operator: "night shift".into(),
            plan: "standard".into(),
            solver: night.solver.clone(),
            set_points_c: night.set_points_c.clone(),
            order: night.order.clone(),
            ..Default::default()
        })
        .await
        .expect("the sweep starts")
        .into_inner();
    let mut stream = api
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .expect("a watch")
        .into_inner();
    let mut etas: Vec<(Instant, f64)> = Vec::new();
    let mut last_recorded = started;
    let mut soak_wall_s = 0.0;
    let (mut settle_wall_s, mut samples) = (0.0, 0.0);
    let mut soak_since: Option<Instant> = None;
    while let Ok(Some(event)) = stream.message().await {
        match &event.kind {
            Some(pb::run_event::Kind::Soak(text)) if text.starts_with("set point") => {
                soak_since = Some(Instant::now());
            }
            Some(pb::run_event::Kind::Soak(text)) if text.starts_with("soaked") => {
                if let Some(since) = soak_since.take() {
                    soak_wall_s += since.elapsed().as_secs_f64();
                }
            }
            Some(pb::run_event::Kind::StopRecorded(recorded)) => {
                last_recorded = Instant::now();
                settle_wall_s += recorded.settling.as_ref().map_or(0.0, |s| s.settle_s);
                samples += f64::from(recorded.n_samples);
                etas.push((last_recorded, recorded.run_eta_s));
            }
            Some(pb::run_event::Kind::Prompt(prompt)) => {
                // The daemon's simulated operator may have answered it first.
                let answered = api
                    .respond_prompt(pb::RespondPromptRequest {
                        run_id: run.id.clone(),
                        prompt_id: prompt.prompt_id.clone(),
                        accept: true,
                        note: "night shift".into(),
                    })
                    .await;
                if let Err(status) = answered {
                    assert_eq!(
                        status.code(),
                        tonic::Code::FailedPrecondition,
                        "the prompt is answered: {status}"
                    );
                }
            }
            _ => {}
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let done = super::get_run(&mut api, &run.id).await;
    let eta_errors = [25, 50, 75].map(|percent| {
        if etas.is_empty() {
            return f64::NAN;
        }
        let (at, eta_s) = etas[(etas.len() * percent / 100).min(etas.len() - 1)];
        let left = (last_recorded - at).as_secs_f64();
        (eta_s - left) / left
    });
    let eta_trace = etas
        .iter()
        .map(|(at, eta_s)| {
            (
                eta_s / night.time_scale,
                (last_recorded - *at).as_secs_f64() / night.time_scale,
            )
        })
        .collect();
    let result = api
        .get_result(pb::GetResultRequest {
            run_id: run.id.clone(),
        })
        .await
        .map(|r| serde_json::from_str(&r.into_inner().report_json).expect("JSON"))
        .unwrap_or(serde_json::Value::Null);
    let (slopes, worst_reference_error) = judge(&result, &bench.temperature_model());
    daemon.shutdown().await;
    NightResult {
        state: done.state(),
        stops: done.stops_done,
        sim_hours: wall_s / night.time_scale / 3600.0,
        soak_hours: soak_wall_s / night.time_scale / 3600.0,
        mean_settle_s: settle_wall_s / night.time_scale / f64::from(done.stops_done.max(1)),
        mean_samples: samples / f64::from(done.stops_done.max(1)),
        eta_errors,
        eta_trace,
        slopes,
        worst_reference_error,
        result,
    }
}

/// The slopes of a result against the simulator's `truth` (name, fitted, u, true) and the worst
/// error of the coefficients at `T_ref`.
#[allow(clippy::type_complexity)]
fn judge(
    result: &serde_json::Value,
    truth: &trical_sim::TemperatureModel,
) -> (Vec<(String, f64, f64, f64)>, f64) {
    let model = &result["thermal"]["model"];
    let point_temperatures: Vec<f64> = model["points"]
        .as_array()
        .map(|p| {
            p.iter()
                .filter_map(|p| p["temperature_c"].as_f64())
                .collect()
        })
        .unwrap_or_default();
    let slopes = model["models"]
        .as_array()
        .map(|models| {
            models
                .iter()
                .take(12)
                .enumerate()
                .map(|(i, m)| {
                    let degree = m["degree"].as_u64().unwrap_or(1);
                    (
                        m["name"].as_str().unwrap_or("?").to_string(),
                        m["terms"][1].as_f64().unwrap_or(f64::NAN),
                        m["terms_std"][1].as_f64().unwrap_or(f64::NAN),
                        true_slope(truth, i, degree, &point_temperatures),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let reference = truth.coefficients_at_c(truth.reference_temperature_c);
    let worst_reference_error = result["thermal"]["model"]["models"]
        .as_array()
        .map(|models| {
            let true_values = reference_values(&reference);
            models
                .iter()
                .take(12)
                .zip(true_values)
                .map(|(m, t)| (m["terms"][0].as_f64().unwrap_or(f64::NAN) - t).abs())
                .fold(0.0, f64::max)
        })
        .unwrap_or(f64::NAN);
    (slopes, worst_reference_error)
}

/// Solves a night kept by [`run_night`] (`night.keep`) again with this build's solver, through
/// the daemon's `Resolve`, and judges it as `run_night` does: the same readings, a new fit.
/// The hours and the ETA are those of no run (0 and NaN).
pub async fn resolve_night(night: &Night) -> NightResult {
    let dir = night.keep.clone().expect("a kept night");
    let config = night_config(&dir, night);
    let (daemon, bench, mut api) = start_daemon(&config).await;
    let runs = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .expect("the runs")
        .into_inner()
        .runs;
    let run = runs.first().expect("the kept night's run").clone();
    let resolved = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: run.solver.clone(),
            model: String::new(),
        })
        .await;
    let result = match resolved {
        Ok(_) => api
            .get_result(pb::GetResultRequest {
                run_id: run.id.clone(),
            })
            .await
            .map(|r| serde_json::from_str(&r.into_inner().report_json).expect("JSON"))
            .unwrap_or(serde_json::Value::Null),
        Err(status) => panic!("{}: cannot be solved again: {status}", dir.display()),
    };
    let (slopes, worst_reference_error) = judge(&result, &bench.temperature_model());
    daemon.shutdown().await;
    NightResult {
        state: run.state(),
        stops: run.stops_done,
        sim_hours: 0.0,
        soak_hours: 0.0,
        mean_settle_s: 0.0,
        mean_samples: 0.0,
        eta_errors: [f64::NAN; 3],
        eta_trace: Vec::new(),
        slopes,
        worst_reference_error,
        result,
    }
}

/// `U0x..U0z, Kxx..Kzz` of `c`.
fn reference_values(c: &trical_solver::Coefficients) -> [f64; 12] {
    let u0 = c.u0_array();
    let k = c.k_rows();
    [
        u0[0], u0[1], u0[2], k[0][0], k[0][1], k[0][2], k[1][0], k[1][1], k[1][2], k[2][0],
        k[2][1], k[2][2],
    ]
}

/// The true first-order term of coefficient `i`'s model of `degree`: the simulator's first-order
/// coefficient when the model is at least quadratic (the truth is quadratic); for a straight
/// line, the slope of the true quadratic's least-squares line over the temperatures fitted
/// (its curvature seen from those temperatures: `tc1 + tc2 * S(dT^2 (dT - m)) / S((dT - m)^2)`).
pub fn true_slope(
    truth: &trical_sim::TemperatureModel,
    i: usize,
    degree: u64,
    temperatures_c: &[f64],
) -> f64 {
    let (tc1, tc2) = (truth.first_order_per_c[i], truth.second_order_per_c2[i]);
    if degree >= 2 || temperatures_c.len() < 2 {
        return tc1;
    }
    let dt: Vec<f64> = temperatures_c
        .iter()
        .map(|t| t - truth.reference_temperature_c)
        .collect();
    let m = dt.iter().sum::<f64>() / dt.len() as f64;
    let sxy: f64 = dt.iter().map(|d| d * d * (d - m)).sum();
    let sxx: f64 = dt.iter().map(|d| (d - m).powi(2)).sum();
    tc1 + tc2 * sxy / sxx
}
