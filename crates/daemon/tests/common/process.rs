//! The real `tricald` binary as a child process (optionally under an open-files limit), and
//! an operator that answers its prompts through gRPC.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::time::timeout;
use tonic::transport::Channel;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_proto::v1::run_event::Kind;

/// The simulated bench: deterministic readings (no noise, no angle-setting error, exact
/// encoder), bench errors drawn from magnitudes with a fixed seed, no operator delay.
pub const SIM_BENCH_TOML: &str = r#"
time_scale = 0.0005
seed = 7
[block]
noise_v = 0.0
[bench]
angle_setting_sigma_arcsec = 0.0
encoder_resolution_arcsec = 0.0
[bench.magnitudes]
alpha1_arcsec = 5.0
alpha2_arcsec = 5.0
alpha3_arcsec = 90.0
[operator]
delay_s = 0.0
"#;

/// The daemon's config, listening on `port`, with the simulated bench of `sim-bench.toml`.
pub fn daemon_toml(port: u16) -> String {
    format!(
        r#"
[server]
listen = "127.0.0.1:{port}"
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
[log]
level = "info"
"#
    )
}

/// A free loopback port: bind port 0, read it, let it go.
pub fn free_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

/// A log's text without terminal colour codes (CSI: ESC [ parameters final-byte).
pub fn without_colours(raw: &str) -> String {
    let mut text = String::with_capacity(raw.len());
    let mut chars = raw.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            text.push(c);
        }
    }
    text
}

/// A `tricald` child process; killed (and reaped) when dropped, on every exit path.
pub struct DaemonProcess {
    child: Option<Child>,
    addr: String,
    log: PathBuf,
}

impl DaemonProcess {
    /// Writes `dir/tricald.toml` (`daemon_toml` of a fresh port) and `dir/sim-bench.toml`,
    /// and starts the binary on them, its stderr going to `dir/<name>.log`. With
    /// `open_files_limit`, under `ulimit -n` of that many (soft and hard, so the daemon cannot
    /// raise it).
    pub fn start(
        dir: &Path,
        name: &str,
        daemon_toml: impl Fn(u16) -> String,
        sim_bench_toml: &str,
        open_files_limit: Option<u32>,
    ) -> DaemonProcess {
        Self::start_with_env(
            dir,
            name,
            daemon_toml,
            sim_bench_toml,
            open_files_limit,
            &[],
        )
    }

    /// [`DaemonProcess::start`] with `env` set for the process (e.g. `LD_PRELOAD`).
    pub fn start_with_env(
        dir: &Path,
        name: &str,
        daemon_toml: impl Fn(u16) -> String,
        sim_bench_toml: &str,
        open_files_limit: Option<u32>,
        env: &[(&str, String)],
    ) -> DaemonProcess {
        let port = free_port();
        std::fs::write(dir.join("sim-bench.toml"), sim_bench_toml).unwrap();
        let config = dir.join("tricald.toml");
        std::fs::write(&config, daemon_toml(port)).unwrap();
        let log = dir.join(format!("{name}.log"));
        let mut command = match open_files_limit {
            None => Command::new(env!("CARGO_BIN_EXE_tricald")),
            Some(limit) => {
                let mut sh = Command::new("sh");
                sh.arg("-c")
                    .arg(format!("ulimit -n {limit} && exec \"$0\" \"$@\""))
                    .arg(env!("CARGO_BIN_EXE_tricald"));
                sh
            }
        };
        let child = command
            .arg("--config")
            .arg(&config)
            .env_remove("TRICALD_CONFIG")
            .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("starting tricald");
        DaemonProcess {
            child: Some(child),
            addr: format!("http://127.0.0.1:{port}"),
            log,
        }
    }

    /// The daemon's log so far (terminal colour codes removed), for checks and failure
    /// messages.
    pub fn log_text(&self) -> String {
        without_colours(&std::fs::read_to_string(&self.log).unwrap_or_default())
    }

    /// Panics (with the log) if the process has exited.
    pub fn assert_alive(&mut self) {
        let child = self.child.as_mut().expect("the daemon was started");
        if let Some(status) = child.try_wait().unwrap() {
            panic!(
                "tricald exited with {status}; its log:\n{}",
                self.log_text()
            );
        }
    }

    /// The daemon's address as `host:port` (no scheme), for other clients.
    pub fn host_port(&self) -> &str {
        self.addr.trim_start_matches("http://")
    }

    /// Waits until the daemon answers `GetBench` and returns a client.
    pub async fn connect(&mut self) -> BenchClient<Channel> {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            self.assert_alive();
            if let Ok(Ok(mut client)) = timeout(
                Duration::from_secs(2),
                BenchClient::connect(self.addr.clone()),
            )
            .await
            {
                let answered = timeout(
                    Duration::from_secs(2),
                    client.get_bench(pb::GetBenchRequest {}),
                )
                .await;
                if let Ok(Ok(_)) = answered {
                    return client;
                }
            }
            assert!(
                Instant::now() < deadline,
                "tricald does not answer on {}; its log:\n{}",
                self.addr,
                self.log_text()
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("the daemon is running");
        child.kill().expect("killing tricald");
        child.wait().expect("reaping tricald")
    }
}

impl Drop for DaemonProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Plays the operator's answers: watches the run after `after_seq` and accepts every mount and
/// wrong-mounting prompt that is the run's open prompt (the daemon's simulated operator has
/// already turned the head or remounted the block). A prompt that is not open any more (one
/// of an earlier, killed session, replayed from the journal) is not answered. Every event is
/// pushed to `seen`; returns when the stream ends (the run ended) or fails.
pub async fn operate(
    mut client: BenchClient<Channel>,
    run_id: String,
    after_seq: u64,
    seen: Arc<Mutex<Vec<pb::RunEvent>>>,
) -> Result<(), String> {
    let mut stream = client
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.clone(),
            after_seq,
            approach: false,
        })
        .await
        .map_err(|e| format!("WatchRun: {e}"))?
        .into_inner();
    loop {
        let event = match stream.message().await {
            Ok(Some(event)) => event,
            Ok(None) => return Ok(()),
            Err(e) => return Err(format!("the event stream failed: {e}")),
        };
        let prompt = match &event.kind {
            Some(Kind::Prompt(p)) if p.kind == "mount" || p.kind == "wrong_mounting" => {
                Some(p.clone())
            }
            _ => None,
        };
        seen.lock().unwrap().push(event);
        let Some(prompt) = prompt else { continue };
        let run = client
            .get_run(pb::GetRunRequest {
                run_id: run_id.clone(),
            })
            .await
            .map_err(|e| format!("GetRun: {e}"))?
            .into_inner();
        if run.prompt.as_ref().map(|p| p.prompt_id.as_str()) != Some(prompt.prompt_id.as_str()) {
            continue;
        }
        client
            .respond_prompt(pb::RespondPromptRequest {
                run_id: run_id.clone(),
                prompt_id: prompt.prompt_id.clone(),
                accept: true,
                note: "mounted".into(),
            })
            .await
            .map_err(|e| format!("RespondPrompt {}: {e}", prompt.prompt_id))?;
    }
}

impl DaemonProcess {
    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("the daemon is running").id()
    }

    /// How many file descriptors the daemon holds open now (Linux `/proc`).
    pub fn open_descriptors(&self) -> usize {
        let dir = format!("/proc/{}/fd", self.pid());
        // A count that cannot be read must not pass a "fewer than" check.
        std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("cannot count the daemon's descriptors in {dir}: {e}"))
            .count()
    }

    /// SIGTERM (a graceful stop) and reap.
    pub fn terminate(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("the daemon is running");
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(child.id().to_string())
            .status();
        child.wait().expect("reaping tricald")
    }
}

/// Every event of the run from the start, as a new watcher gets it.
pub async fn all_events(client: &mut BenchClient<Channel>, run_id: &str) -> Vec<pb::RunEvent> {
    let mut stream = client
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.to_string(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut events = Vec::new();
    while let Some(event) = stream.message().await.unwrap() {
        events.push(event);
    }
    events
}
