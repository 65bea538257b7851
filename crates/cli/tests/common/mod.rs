//! Shared set-up of the CLI's end-to-end tests: a daemon with its own simulated bench (real
//! ptys, the simulated operator's hands) serving gRPC on a loopback port, and the `trical`
//! binary pointed at it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use tricald::api::server::{start, RunningDaemon, StartOptions};
use tricald::config::Config;

/// The daemon's config for the tests: a manual stand, three 34401A and an ND 28x readout on
/// the simulated bench, fast simulated time. `extra` is appended (e.g. a `[server]` table).
pub fn daemon_config_text(extra: &str) -> String {
    format!(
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
[plan]
settle_s = 0.0
[faults]
backoff_initial_s = 0.02
backoff_max_s = 0.2
suspend_limit_s = 3.0
[sim]
config = "sim-bench.toml"
time_scale = 0.0005
{extra}
"#
    )
}

/// The simulated bench's config: no operator delay, and the block's offsets `u0_v`.
pub fn bench_config_text(u0_v: [f64; 3]) -> String {
    format!(
        "time_scale = 0.0005\nseed = 5\n[operator]\ndelay_s = 0.0\n[block]\nu0_v = [{}, {}, {}]\n",
        u0_v[0], u0_v[1], u0_v[2]
    )
}

/// The simulated block's default offsets.
pub const U0_V: [f64; 3] = [0.071469, 0.196485, 0.411789];

/// A daemon on a loopback port over its own simulated bench.
pub struct Lab {
    /// The working directory (config files, `data/`).
    pub dir: PathBuf,
    /// The daemon's address.
    pub addr: String,
    /// The browser console's URL (`http://127.0.0.1:PORT/`).
    pub web_url: String,
    runtime: tokio::runtime::Runtime,
    daemon: Option<RunningDaemon>,
}

impl Lab {
    /// Starts a daemon in `dir` with the default block and `extra` config.
    pub fn start(dir: &Path, extra: &str) -> Lab {
        Self::start_with_block(dir, extra, U0_V)
    }

    /// Starts a daemon in `dir` whose simulated block has offsets `u0_v`.
    pub fn start_with_block(dir: &Path, extra: &str, u0_v: [f64; 3]) -> Lab {
        Self::start_with_bench(dir, extra, &bench_config_text(u0_v))
    }

    /// Starts a daemon in `dir` whose simulated bench is deterministic (no voltmeter noise, no
    /// angle-setting error, an exact encoder; the bench's errors drawn with a fixed seed): two
    /// such daemons running the same plan record the same readings.
    pub fn start_deterministic(dir: &Path) -> Lab {
        let bench = "time_scale = 0.0005\nseed = 5\n[operator]\ndelay_s = 0.0\n[block]\n\
                     noise_v = 0.0\n[bench]\nangle_setting_sigma_arcsec = 0.0\n\
                     encoder_resolution_arcsec = 0.0\n";
        Self::start_with_bench(dir, "", bench)
    }

    /// Starts a daemon in `dir` with the thermal example block in a fast simulated chamber
    /// (air tau 50 s, block tau 100 s) and short soaks.
    pub fn start_with_chamber(dir: &Path) -> Lab {
        let bench = format!(
            "{}temperature_coefficients_per_c = [30e-6, -25e-6, 40e-6, 1.0e-4, 2e-6, -3e-6, \
             -4e-6, -0.8e-4, 5e-6, 2.5e-6, -2e-6, 1.2e-4]\n[instruments.chamber]\n\
             tau_air_s = 50.0\ntau_block_s = 100.0\n",
            bench_config_text(U0_V)
        );
        let extra = "[instruments.chamber]\ndriver = \"watlow-f4\"\nport = \"sim:chamber\"\n\
                     options = { input2_register = 104 }\n[thermal]\nsoak_band_c = 0.3\n\
                     block_band_c = 0.2\nsoak_min_s = 0.1\nsoak_limit_s = 20.0\npoll_s = 0.01\n";
        Self::start_with_bench(dir, extra, &bench)
    }

    /// Starts a daemon in `dir` whose bench has the simulator's transients after every move
    /// (`[transient]`'s defaults) and settles each stop adaptively; its durations are the
    /// simulated ones at the time scale 0.0005: a minimum of 1 s, a limit of 500 s, time
    /// constants credited up to 60 s.
    pub fn start_adaptive(dir: &Path) -> Lab {
        Self::start_adaptive_at(dir, 0.0005)
    }

    /// As [`Lab::start_adaptive`], at `time_scale` wall seconds per simulated second (the same
    /// simulated durations).
    pub fn start_adaptive_at(dir: &Path, time_scale: f64) -> Lab {
        let bench = format!("{}[transient]\n", bench_config_text(U0_V)).replace(
            "time_scale = 0.0005\n",
            &format!("time_scale = {time_scale}\n"),
        );
        let plan = format!(
            "settling = \"adaptive\"\nsettle_limit_s = {}\nsettle_tau_max_s = {}\n\
             target_std_v = 2e-7\n",
            500.0 * time_scale,
            60.0 * time_scale
        );
        std::fs::write(dir.join("sim-bench.toml"), bench).unwrap();
        let text = daemon_config_text("")
            .replace(
                "[plan]\nsettle_s = 0.0\n",
                &format!("[plan]\nsettle_s = {}\n{plan}", 1.0 * time_scale),
            )
            .replace(
                "[sim]\nconfig = \"sim-bench.toml\"\ntime_scale = 0.0005\n",
                &format!("[sim]\nconfig = \"sim-bench.toml\"\ntime_scale = {time_scale}\n"),
            );
        Self::start_from_text(dir, &text)
    }

    /// Starts a daemon in `dir` that waits up to two minutes for a lost instrument (the
    /// others fail a run after 3 s), so a test can look at a suspended run.
    pub fn start_patient(dir: &Path) -> Lab {
        std::fs::write(dir.join("sim-bench.toml"), bench_config_text(U0_V)).unwrap();
        let text =
            daemon_config_text("").replace("suspend_limit_s = 3.0", "suspend_limit_s = 120.0");
        Self::start_from_text(dir, &text)
    }

    /// The simulated bench the daemon runs on (to inject faults).
    pub fn sim(&self) -> std::sync::Arc<trical_sim::RunningBench> {
        let daemon = self.daemon.as_ref().expect("the daemon runs");
        daemon.sim.clone().expect("[sim] started a bench")
    }

    fn start_with_bench(dir: &Path, extra: &str, bench_config: &str) -> Lab {
        Self::start_with_bench_and_plan(dir, extra, bench_config, "", 0.0)
    }

    /// As [`Lab::start_with_bench`], with `plan` added to `[plan]` and its `settle_s`.
    fn start_with_bench_and_plan(
        dir: &Path,
        extra: &str,
        bench_config: &str,
        plan: &str,
        settle_s: f64,
    ) -> Lab {
        std::fs::write(dir.join("sim-bench.toml"), bench_config).unwrap();
        let path = dir.join("tricald.toml");
        let text = daemon_config_text(extra).replace(
            "[plan]\nsettle_s = 0.0\n",
            &format!("[plan]\nsettle_s = {settle_s}\n{plan}"),
        );
        std::fs::write(&path, &text).unwrap();
        Self::start_from_text(dir, &text)
    }

    /// Starts a daemon in `dir` with the config `text` (the sim's file already written).
    fn start_from_text(dir: &Path, text: &str) -> Lab {
        let path = dir.join("tricald.toml");
        std::fs::write(&path, text).unwrap();
        let config = Config::load(&path).unwrap();
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let daemon = runtime
            .block_on(start(
                &config,
                StartOptions {
                    listen: Some("127.0.0.1:0".parse().unwrap()),
                    web_listen: Some("127.0.0.1:0".parse().unwrap()),
                    ..Default::default()
                },
            ))
            .unwrap();
        Lab {
            dir: dir.to_path_buf(),
            addr: daemon.addr.to_string(),
            web_url: daemon.web_url.clone().expect("the console is served"),
            runtime,
            daemon: Some(daemon),
        }
    }

    /// The `trical` binary, pointed at this daemon through `TRICAL_ADDR`.
    pub fn trical(&self) -> Command {
        let mut command = trical();
        command
            .env("TRICAL_ADDR", &self.addr)
            .env_remove("TRICAL_TOKEN");
        command
    }

    /// Runs `trical args...` and returns its stdout, asserting it succeeded.
    pub fn ok(&self, args: &[&str]) -> String {
        let out = self.trical().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "trical {args:?} exited {:?}\nstdout:\n{}\nstderr:\n{}",
            out.status.code(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    }

    /// Runs `trical args... --json` and parses its one JSON document.
    pub fn json(&self, args: &[&str]) -> serde_json::Value {
        let mut all = args.to_vec();
        all.push("--json");
        let text = self.ok(&all);
        serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    /// Starts a standard run of `unit` with `solver` and watches it to the end, accepting the
    /// prompts; returns the run id.
    pub fn calibrate(&self, unit: &str, solver: &str) -> String {
        let started = self.json(&["run", "start", "--unit", unit, "--solver", solver]);
        let id = started["id"].as_str().unwrap().to_string();
        let out = self.ok(&["watch", &id, "--yes", "--plain"]);
        assert!(out.contains(&format!("run {id} is completed")), "{out}");
        id
    }

    /// Waits until `trical runs` shows `id` in `state`.
    pub fn wait_for(&self, id: &str, state: &str) -> serde_json::Value {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let runs = self.json(&["runs"]);
            let run = runs["runs"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .cloned()
                .unwrap();
            if state_name(&run) == state {
                return run;
            }
            assert!(
                Instant::now() < deadline,
                "run {id} never became {state}: {run}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops the daemon (its active run is left PAUSED).
    pub fn stop(mut self) {
        if let Some(daemon) = self.daemon.take() {
            self.runtime.block_on(daemon.shutdown());
        }
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if let Some(daemon) = self.daemon.take() {
            self.runtime.block_on(daemon.shutdown());
        }
    }
}

/// The `trical` binary.
pub fn trical() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trical"))
}

/// A run's state as the canonical JSON of `trical runs --json` has it (the enum's proto name,
/// left out at its default, UNSPECIFIED), in the CLI's lower-case spelling.
pub fn state_name(run: &serde_json::Value) -> &'static str {
    match run["state"].as_str().unwrap_or("RUN_STATE_UNSPECIFIED") {
        "RUN_STATE_RUNNING" => "running",
        "RUN_STATE_AWAITING_OPERATOR" => "awaiting_operator",
        "RUN_STATE_PAUSED" => "paused",
        "RUN_STATE_SUSPENDED" => "suspended",
        "RUN_STATE_COMPLETED" => "completed",
        "RUN_STATE_ABORTED" => "aborted",
        "RUN_STATE_FAILED" => "failed",
        _ => "unspecified",
    }
}
