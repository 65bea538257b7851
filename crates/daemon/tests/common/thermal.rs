//! The thermal bench of the temperature-run tests and benchmark: the thermal example block in a
//! simulated chamber (Watlow F4 Modbus RTU on its own pty), and the daemon's config for it.

use std::path::Path;
use std::sync::Arc;

use trical_proto::v1 as pb;
use trical_sim::config::ChamberConfig;
use trical_sim::{RunningBench, SimBench, SimConfig};
use tricald::config::Config;

/// Simulated seconds per wall second in these tests.
pub const TIME_SCALE: f64 = 0.0005;

/// A bench with the thermal example block in a chamber (air tau 100 s, block tau 300 s).
pub fn thermal_bench(dir: &Path, chamber_tau_air_s: f64) -> Arc<RunningBench> {
    thermal_bench_with(
        dir,
        ChamberConfig {
            tau_air_s: chamber_tau_air_s,
            tau_block_s: 300.0,
            ..ChamberConfig::default()
        },
    )
}

/// As [`thermal_bench`], with the chamber `chamber` (rate limits, overshoot, ...).
#[allow(dead_code)] // Not every test binary that shares this module uses it.
pub fn thermal_bench_with(dir: &Path, chamber: ChamberConfig) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(TIME_SCALE).with_thermal_example();
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    config.instruments.chamber = Some(chamber);
    Arc::new(SimBench::start(config).unwrap())
}

/// The daemon's config for the thermal bench: a manual head, three 34401A, an ND 28x and the
/// chamber with its block sensor (input 2); soak criteria in wall seconds.
pub fn thermal_config(dir: &Path, soak_limit_s: f64, extra: &str) -> Config {
    thermal_config_with(dir, soak_limit_s, "", extra)
}

/// As [`thermal_config`], with `thermal_extra` lines in its `[thermal]` section.
pub fn thermal_config_with(
    dir: &Path,
    soak_limit_s: f64,
    thermal_extra: &str,
    extra: &str,
) -> Config {
    std::fs::write(
        dir.join("sim-bench.toml"),
        "time_scale = 0.0005\n[instruments.chamber]\n",
    )
    .unwrap();
    let text = format!(
        r#"
[storage]
data_dir = "data"
[stand]
kind = "manual"
stillness_window_s = 0.02
[instruments]
voltmeter_mode = "three-dmm"
nplc = 1.0
samples_per_stop = 5
dmm_x = {{ port = "sim:dmm_x" }}
dmm_y = {{ port = "sim:dmm_y" }}
dmm_z = {{ port = "sim:dmm_z" }}
readout = {{ port = "sim:readout", style = "nd28x" }}
[instruments.chamber]
driver = "watlow-f4"
port = "sim:chamber"
options = {{ input2_register = 104, timeout_ms = 200 }}
[plan]
settle_s = 0.0
[faults]
backoff_initial_s = 0.02
backoff_max_s = 0.2
suspend_limit_s = 3.0
[thermal]
soak_band_c = 0.2
block_band_c = 0.1
soak_min_s = 0.5
soak_limit_s = {soak_limit_s}
poll_s = 0.01
{thermal_extra}
[sim]
config = "sim-bench.toml"
time_scale = {TIME_SCALE}
{extra}
"#
    );
    let path = dir.join("tricald.toml");
    std::fs::write(&path, text).unwrap();
    Config::load(&path).unwrap()
}

pub async fn daemon(
    config: &Config,
    bench: &Arc<RunningBench>,
) -> tricald::api::server::RunningDaemon {
    tricald::api::server::start(
        config,
        tricald::api::server::StartOptions {
            sim: Some(Arc::clone(bench)),
            listen: Some("127.0.0.1:0".parse().unwrap()),
            sim_operator: true,
            ..Default::default()
        },
    )
    .await
    .unwrap()
}

pub fn sweep_request(unit: &str, set_points_c: &[f64]) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: "night shift".into(),
        plan: "standard".into(),
        solver: "least-squares".into(),
        set_points_c: set_points_c.to_vec(),
        order: "mounting-major".into(),
        ..Default::default()
    }
}
