//! The `tricald` binary: `tricald check`, a bad config refused with file and line, and the
//! refusal to listen beyond loopback without TLS and tokens.

mod common;

use std::process::Command;

use common::{config_text, Stand};

fn tricald() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tricald"))
}

/// Writes the tests' config (whose `[sim]` makes the daemon start its own bench).
fn write_config(dir: &std::path::Path, text: &str) -> std::path::PathBuf {
    std::fs::write(dir.join("sim-bench.toml"), "time_scale = 0.0005\n").unwrap();
    let path = dir.join("tricald.toml");
    std::fs::write(
        &path,
        text.replace("[sim]", "[sim]\nconfig = \"sim-bench.toml\""),
    )
    .unwrap();
    path
}

#[test]
fn check_opens_every_instrument_and_prints_identities() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), &config_text(Stand::Manual, ""));
    let out = tricald()
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for role in ["readout", "dmm_x", "dmm_y", "dmm_z"] {
        assert!(stdout.contains(&format!("ok    {role}")), "{stdout}");
    }
    assert!(stdout.contains("HEWLETT-PACKARD,34401A"), "{stdout}");
    // Piped (as systemd's journal receives it): no colour codes in the output or the log.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stdout.contains('\u{1b}') && !stderr.contains('\u{1b}'),
        "escape codes in piped output: {stdout:?} {stderr:?}"
    );
}

#[test]
fn a_bad_config_is_refused_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let text = config_text(Stand::Manual, "")
        .replace("samples_per_stop = 5", "samples_per_stop = 5\nnplcc = 10");
    let path = write_config(dir.path(), &text);
    let out = tricald().arg("--config").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("tricald.toml:") && stderr.contains("nplcc"),
        "{stderr}"
    );
    let line = text.lines().position(|l| l.starts_with("nplcc")).unwrap() + 1;
    assert!(
        stderr.contains(&format!("tricald.toml:{line}:")),
        "line {line}: {stderr}"
    );
}

#[test]
fn listening_beyond_loopback_needs_tls_and_tokens_or_insecure() {
    let dir = tempfile::tempdir().unwrap();
    let text = config_text(Stand::Manual, "")
        .replace("[storage]", "[server]\nlisten = \"0.0.0.0:0\"\n[storage]");
    let path = write_config(dir.path(), &text);
    let out = tricald().arg("--config").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(4));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing to listen on 0.0.0.0:0") && stderr.contains("--insecure"),
        "{stderr}"
    );
}

/// Kills the child on every exit path.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_leaves_the_active_run_paused_and_journalled() {
    use trical_proto::v1 as pb;
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let text = config_text(Stand::Manual, "").replace(
        "[storage]",
        &format!("[server]\nlisten = \"127.0.0.1:{port}\"\n[storage]"),
    );
    let path = write_config(dir.path(), &text);
    let mut child = Child(
        tricald()
            .arg("--config")
            .arg(&path)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut api = None;
    for _ in 0..200 {
        if let Ok(c) =
            pb::bench_client::BenchClient::connect(format!("http://127.0.0.1:{port}")).await
        {
            api = Some(c);
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    let mut api = api.expect("tricald answers");
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-T".into(),
            operator: "test".into(),
            plan: "standard".into(),
            solver: String::new(),
            notes: String::new(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    common::wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::AwaitingOperator,
        std::time::Duration::from_secs(10),
    )
    .await;
    let status = Command::new("kill")
        .args(["-TERM", &child.0.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let mut exited = None;
    for _ in 0..200 {
        if let Some(s) = child.0.try_wait().unwrap() {
            exited = Some(s);
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(25)).await;
    }
    assert!(exited.expect("tricald stops on SIGTERM").success());
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("data/runs").join(&run.id).join("run.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(meta["state"], "paused");
    assert_eq!(meta["interrupted"], true);
}

/// The wire trace (`[log] level = "info,trical_wire=trace"`): every chunk sent and received,
/// as text and hex, each line naming the instrument (role, kind, port) it belongs to.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_wire_trace_names_the_instrument_of_every_byte() {
    use common::process::{daemon_toml, DaemonProcess, SIM_BENCH_TOML};
    let dir = tempfile::tempdir().unwrap();
    let traced =
        |port| daemon_toml(port).replace("level = \"info\"", "level = \"info,trical_wire=trace\"");
    let mut daemon = DaemonProcess::start(dir.path(), "traced", traced, SIM_BENCH_TOML, None);
    let mut api = daemon.connect().await;
    let run = api
        .start_run(trical_proto::v1::StartRunRequest {
            unit_serial: "SN-TRACE".into(),
            operator: "test".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    api.abort_run(trical_proto::v1::AbortRunRequest {
        run_id: run.id,
        reason: "traced enough".into(),
    })
    .await
    .unwrap();
    drop(api);
    assert!(daemon.terminate().success());
    let log = daemon.log_text();
    let line = log
        .lines()
        .find(|l| l.contains("role=\"dmm_y\"") && l.contains("sent") && l.contains("*IDN?"))
        .unwrap_or_else(|| panic!("no traced *IDN? to dmm_y in:\n{log}"));
    assert!(line.contains("kind=\"dmm-34401a\""), "{line}");
    assert!(line.contains("(hex 2A 49 44 4E 3F"), "{line}");
    assert!(
        log.lines().any(|l| l.contains("role=\"dmm_y\"")
            && l.contains("received")
            && l.contains("HEWLETT-PACKARD,34401A")),
        "the identity reply is traced"
    );
}

/// The example systemd unit (`config/examples/tricald.service`) passes `systemd-analyze
/// verify` with this binary in place of the installed one, without a warning; where systemd
/// is not installed the check says so and is skipped (CI machines have it).
#[test]
fn the_systemd_unit_verifies() {
    let unit = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/examples/tricald.service"
    ))
    .unwrap();
    for needle in [
        "User=tricald",
        "SupplementaryGroups=dialout",
        "Restart=on-failure",
        "StateDirectory=tricald",
        "EnvironmentFile=",
        "DeviceAllow=char-ttyUSB rw",
        "ProtectSystem=strict",
    ] {
        assert!(unit.contains(needle), "the unit lacks {needle}");
    }
    assert!(
        Command::new("systemd-analyze")
            .arg("--version")
            .output()
            .is_ok(),
        "systemd-analyze is not installed: install Debian's systemd (scripts/install-test-deps.sh)"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tricald.service");
    std::fs::write(
        &path,
        unit.replace("/usr/local/bin/tricald", env!("CARGO_BIN_EXE_tricald")),
    )
    .unwrap();
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "systemd-analyze verify: {stderr}");
    assert!(
        !stderr.contains("tricald.service"),
        "warnings about the unit: {stderr}"
    );
}

/// `examples/python/run_calibration.py`, a second client written against the proto alone
/// (stubs generated by grpcio-tools), runs a whole calibration on the real binary's simulated
/// bench, answering the mount prompts; what it prints is what GetResult says.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_python_example_runs_a_calibration_through_the_api() {
    use common::process::{daemon_toml, DaemonProcess, SIM_BENCH_TOML};
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = DaemonProcess::start(dir.path(), "python", daemon_toml, SIM_BENCH_TOML, None);
    let mut api = daemon.connect().await;
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/python/run_calibration.py"
    );
    let addr = daemon.host_port().to_string();
    let stubs = dir.path().join("stubs");
    std::fs::create_dir_all(&stubs).unwrap();
    let out = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(script)
            .args(["--addr", &addr, "--unit", "PY-1", "--timeout", "300"])
            .arg("--stubs")
            .arg(&stubs)
            .output()
            .expect("python3 runs (scripts/install-test-deps.sh installs grpcio-tools)")
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "the example exited {:?}\nstdout:\n{stdout}\nstderr:\n{}\ndaemon:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr),
        daemon.log_text()
    );
    assert_eq!(
        stdout.matches("prompt: Mount the block as").count(),
        2,
        "{stdout}"
    );
    assert!(stdout.contains("54/54 stops"), "{stdout}");
    assert!(stdout.contains("gravity check: PASS"), "{stdout}");
    let run_id = stdout
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("run "))
        .and_then(|l| l.split(':').next())
        .expect("the run's id first")
        .to_string();
    let result = api
        .get_result(trical_proto::v1::GetResultRequest {
            run_id: run_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let coefficients = result.coefficients.unwrap();
    for (axis, u0) in ["x", "y", "z"].iter().zip(&coefficients.u0_v) {
        let line = format!("U0{axis} = {u0:+.6} V");
        assert!(stdout.contains(&line), "{line} not in\n{stdout}");
    }
    let kxx = format!("Kxx = {:+.6} V/g", coefficients.k_v_per_g[0]);
    assert!(stdout.contains(&kxx), "{kxx} not in\n{stdout}");
    assert!(stdout.contains(&format!("certificate {}", result.certificate_id)));
}

#[test]
fn a_soft_open_files_limit_below_the_hard_one_is_raised_and_logged() {
    let (_, hard) = rlimit::Resource::NOFILE.get().unwrap();
    assert!(
        hard > 256,
        "the test needs a hard limit above 256 (it is {hard})"
    );
    let dir = tempfile::tempdir().unwrap();
    let port = common::process::free_port();
    let config = write_config(
        dir.path(),
        &config_text(
            Stand::Manual,
            &format!("[server]\nlisten = \"127.0.0.1:{port}\"\n"),
        ),
    );
    let log = dir.path().join("tricald.log");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -Sn 256 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_tricald"))
        .arg("--config")
        .arg(&config)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let line = loop {
        let text =
            common::process::without_colours(&std::fs::read_to_string(&log).unwrap_or_default());
        if let Some(line) = text.lines().find(|l| l.contains("open files limit")) {
            break line.to_string();
        }
        if std::time::Instant::now() > deadline || child.try_wait().unwrap().is_some() {
            let _ = child.kill();
            panic!("no open-files line in the log:\n{text}");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let _ = child.kill();
    let _ = child.wait();
    // A log written to a file (as systemd's journal receives it) has no colour codes.
    let raw = std::fs::read_to_string(&log).unwrap();
    assert!(
        !raw.contains('\u{1b}'),
        "escape codes in a log that is not a terminal: {raw:?}"
    );
    assert!(
        line.contains("soft_was=256")
            && line.contains(&format!("hard={hard}"))
            && line.contains(&format!("soft_now={hard}")),
        "the raise from 256 to the hard limit {hard} is logged: {line}"
    );
}

#[test]
fn generate_man_writes_a_page_for_the_daemon_and_each_subcommand_without_a_config() {
    let dir = tempfile::tempdir().unwrap();
    let out = tricald()
        .args(["--config", "/nonexistent/tricald.toml", "generate-man"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for page in ["tricald.1", "tricald-check.1", "tricald-reindex.1"] {
        let text = std::fs::read_to_string(dir.path().join(page)).unwrap();
        assert!(
            text.starts_with(".ie") || text.contains(".TH"),
            "{page} is a man page"
        );
    }
    let top = std::fs::read_to_string(dir.path().join("tricald.1")).unwrap();
    assert!(
        top.contains("\\-\\-config") && top.contains("tricald\\-check(1)"),
        "{top}"
    );
}
