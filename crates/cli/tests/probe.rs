//! `trical probe` end to end: the real binary against a scripted instrument on the master end
//! of a pseudo-terminal pair, and the error cases.

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use assert_cmd::Command;
use predicates::prelude::*;
use trical_instruments::serialport::{SerialPort, TTYPort};

/// A responder thread on a pty master; the slave stays open while the peer lives.
struct Peer {
    path: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    _slave: TTYPort,
}

impl Peer {
    /// Answers each message (a line without `\r\n`, or a lone STX as "\u{2}") with `respond`.
    fn start(respond: impl Fn(&str) -> Option<&'static str> + Send + 'static) -> Peer {
        let (mut master, slave) = TTYPort::pair().unwrap();
        let path = slave.name().unwrap();
        master.set_timeout(Duration::from_millis(5)).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut pending = Vec::new();
            let mut chunk = [0u8; 256];
            while !flag.load(Ordering::Relaxed) {
                match master.read(&mut chunk) {
                    Ok(n) => pending.extend_from_slice(&chunk[..n]),
                    Err(_) => continue,
                }
                while let Some(at) = pending.iter().position(|&b| b == b'\n' || b == 0x02) {
                    let message: Vec<u8> = pending.drain(..=at).collect();
                    let text = if message == [0x02] {
                        "\u{2}".to_owned()
                    } else {
                        String::from_utf8_lossy(&message).trim_end().to_owned()
                    };
                    if let Some(reply) = respond(&text) {
                        let _ = master.write_all(reply.as_bytes());
                    }
                }
            }
        });
        Peer {
            path,
            stop,
            thread: Some(thread),
            _slave: slave,
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn dmm(identity: &'static str) -> impl Fn(&str) -> Option<&'static str> + Send {
    move |line| match line {
        "*IDN?" => Some(identity),
        "SYST:ERR?" => Some("+0,\"No error\"\r\n"),
        "READ?" => Some("+1.23456789E+00\r\n"),
        _ => None,
    }
}

const HP: &str = "HEWLETT-PACKARD,34401A,0,11-5-2\r\n";

fn trical() -> Command {
    let mut command = Command::cargo_bin("trical").unwrap();
    command.timeout(Duration::from_secs(20));
    command
}

#[test]
fn probe_dmm_json() {
    let peer = Peer::start(dmm(HP));
    let out = trical()
        .args([
            "probe",
            "dmm-34401a",
            "--port",
            &peer.path,
            "--count",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["kind"], "dmm-34401a");
    assert_eq!(json["port"], peer.path.as_str());
    assert_eq!(json["identity"], "HEWLETT-PACKARD,34401A,0,11-5-2");
    assert_eq!(
        json["readings"],
        serde_json::json!([1.23456789, 1.23456789, 1.23456789])
    );
    assert_eq!(json.as_object().unwrap().len(), 4);
}

#[test]
fn probe_dmm_text_with_explicit_settings() {
    let peer = Peer::start(dmm(HP));
    trical()
        .args([
            "probe",
            "dmm-34401a",
            "--port",
            &peer.path,
            "--baud",
            "19200",
        ])
        .args(["--framing", "8N1", "--flow", "none", "--timeout-ms", "500"])
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "identity: HEWLETT-PACKARD,34401A,0,11-5-2",
        ))
        .stdout(predicate::str::contains("19200 8N1 none"))
        .stdout(predicate::str::contains("reading 1: +1.234567890 V"));
}

#[test]
fn probe_nd28x_json_has_no_identity() {
    let peer = Peer::start(|line| (line == "\u{2}").then_some("-   90.0000    \r\n"));
    let out = trical()
        .args([
            "probe",
            "readout-nd28x",
            "--port",
            &peer.path,
            "--count",
            "2",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["identity"], serde_json::Value::Null);
    assert_eq!(json["readings"], serde_json::json!([270.0, 270.0]));
}

#[test]
fn probe_missing_port_exits_5_naming_it() {
    trical()
        .args(["probe", "dmm-34401a", "--port", "/dev/does-not-exist"])
        .assert()
        .code(5)
        .stdout(predicate::str::is_empty())
        .stderr(predicate::str::contains(
            "/dev/does-not-exist: cannot open the port",
        ));
}

#[test]
fn probe_wrong_identity_exits_5() {
    let peer = Peer::start(dmm("Agilent Technologies,34410A,MY1,2.35\r\n"));
    trical()
        .args(["probe", "dmm-34401a", "--port", &peer.path, "--json"])
        .assert()
        .code(5)
        .stdout(predicate::str::is_empty())
        .stderr(predicate::str::contains("wrong identity: expected 34401A"));
}

#[test]
fn probe_instrument_error_and_timeout_exit_5() {
    let peer = Peer::start(|line| match line {
        "*IDN?" => Some(HP),
        "SYST:ERR?" => Some("-113,\"Undefined header\"\r\n"),
        _ => None,
    });
    trical()
        .args(["probe", "dmm-34401a", "--port", &peer.path])
        .assert()
        .code(5)
        .stderr(predicate::str::contains("-113").and(predicate::str::contains("Undefined header")));

    let silent = Peer::start(|_| None);
    trical()
        .args([
            "probe",
            "readout-nd1100",
            "--port",
            &silent.path,
            "--timeout-ms",
            "100",
        ])
        .assert()
        .code(5)
        .stderr(
            predicate::str::contains("timed out after 100 ms")
                .and(predicate::str::contains(silent.path.as_str())),
        );
}

#[test]
fn probe_rejects_unknown_kinds_and_framings() {
    trical()
        .args(["probe", "dmm-3457a", "--port", "/dev/null"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("dmm-34401a"));
    trical()
        .args([
            "probe",
            "dmm-34401a",
            "--port",
            "/dev/null",
            "--framing",
            "9Z9",
        ])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("invalid framing"));
}

/// `trical probe` on a readout that sends exactly the manual's reply (ND 281 B, "Measured value
/// output": sign, 10-character value, blank, unit blank for degrees, sorting, series, CR LF),
/// with and without the status characters; and an ND 1100 with its factory-default CR-only
/// lines (ND 1100, "Print formats").
#[test]
fn probe_reads_the_manuals_readout_replies() {
    for (kind, reply, framing, angle) in [
        ("readout-nd28x", "+   45.0001    \r\n", "7E2", 45.0001),
        ("readout-nd28x", "+   45.0001  =A\r\n", "7E2", 45.0001),
        ("readout-nd28x", "+  123.5000  >G\r\n", "7E2", 123.5),
        ("readout-nd1100", "A    45.30.00     \r", "8N2", 45.5),
        ("readout-nd1100", "<1  123.30.00     \r\n", "8N2", 123.5),
    ] {
        let peer = Peer::start(move |line| (line == "\u{2}").then_some(reply));
        let out = trical()
            .args(["probe", kind, "--port", &peer.path, "--flow", "none"])
            .args(["--framing", framing, "--count", "2", "--json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{kind} {reply:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            json["readings"],
            serde_json::json!([angle, angle]),
            "{reply:?}"
        );
    }
    // The old letter-unit reply is not an ND 28x's: refused, with the bytes shown.
    let peer = Peer::start(|line| (line == "\u{2}").then_some("+   45.0001 D\r\n"));
    trical()
        .args([
            "probe",
            "readout-nd28x",
            "--port",
            &peer.path,
            "--flow",
            "none",
        ])
        .assert()
        .code(5)
        .stderr(predicate::str::contains(
            "(hex 2B 20 20 20 34 35 2E 30 30 30 31 20 44)",
        ));
}

/// `trical probe --trace` prints every byte sent and received, with a timestamp, as text and
/// in hex, on stderr (stdout keeps the readings).
#[test]
fn probe_trace_shows_every_byte_sent_and_received() {
    let peer = Peer::start(|line| (line == "\u{2}").then_some("+   45.0001  =A\r\n"));
    let out = trical()
        .args([
            "probe",
            "readout-nd28x",
            "--port",
            &peer.path,
            "--flow",
            "none",
        ])
        .args(["--count", "1", "--trace"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trace = String::from_utf8_lossy(&out.stderr);
    let sent = trace
        .lines()
        .find(|l| l.contains("sent"))
        .unwrap_or_else(|| panic!("no sent line in:\n{trace}"));
    assert!(sent.contains("\"\\x02\" (hex 02)"), "{sent}");
    assert!(sent.starts_with("20"), "a timestamp first: {sent}");
    let received: String = trace
        .lines()
        .filter(|l| l.contains("received"))
        .collect::<Vec<_>>()
        .join("\n");
    assert!(received.contains("0D 0A"), "the CR LF is shown: {received}");
    assert!(
        received.contains("3D 41"),
        "the status characters are shown: {received}"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("reading 1: +45.000100000 deg"));
}

/// `trical probe` on the instruments a lab has today, emulated by the simulated bench: a
/// 34465A on a raw LAN socket, and a 3458A at GPIB address 23 behind a Prologix adapter.
#[test]
fn probe_lan_and_gpib_meters_by_resource() {
    use trical_sim::{Role, SimBench, SimConfig, Voltmeters};
    let probe = |args: &[&str]| -> serde_json::Value {
        let out = trical().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three34465a;
    let lan = SimBench::start(config).unwrap();
    lan.turn_head_to(90.0).unwrap();
    let resource = lan.port(Role::DmmX).unwrap();
    let json = probe(&[
        "probe",
        "dmm-34465a",
        "--resource",
        &resource,
        "--count",
        "4",
        "--json",
    ]);
    assert_eq!(json["port"], resource.as_str());
    assert!(json["identity"]
        .as_str()
        .unwrap()
        .starts_with("Keysight Technologies,34465A,"));
    let truth = lan.truth().voltages_v[0];
    let readings = json["readings"].as_array().unwrap();
    assert_eq!(readings.len(), 4);
    assert!(
        readings
            .iter()
            .all(|v| (v.as_f64().unwrap() - truth).abs() < 1e-4),
        "{readings:?} vs {truth}"
    );

    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three3458a;
    let gpib = SimBench::start(config).unwrap();
    gpib.turn_head_to(180.0).unwrap();
    let adapter = format!("prologix:{}", gpib.port(Role::GpibAdapter).unwrap());
    let json = probe(&[
        "probe",
        "dmm-3458a",
        "--resource",
        "GPIB::23::INSTR",
        "--gpib-adapter",
        &adapter,
        "--count",
        "3",
        "--json",
    ]);
    assert_eq!(json["identity"], "HP3458A");
    assert_eq!(json["gpib_adapter"], adapter.as_str());
    let truth = gpib.truth().voltages_v[1];
    let readings = json["readings"].as_array().unwrap();
    assert_eq!(readings.len(), 3);
    assert!(
        readings
            .iter()
            .all(|v| (v.as_f64().unwrap() - truth).abs() < 1e-4),
        "{readings:?} vs {truth}"
    );

    // Nothing at that address: the error names the resource and the adapter, exit code 5.
    trical()
        .args([
            "probe",
            "dmm-3458a",
            "--resource",
            "GPIB::7::INSTR",
            "--gpib-adapter",
            &adapter,
            "--timeout-ms",
            "300",
        ])
        .assert()
        .code(5)
        .stderr(predicate::str::contains("GPIB::7::INSTR via prologix:"));
}

/// `trical probe --discover` finds the simulated LAN meters on their loopback subnet by the
/// VXI-11 portmapper over UDP and names each by its resources and `*IDN?`.
#[test]
fn probe_discovers_lan_meters_on_a_subnet() {
    use trical_sim::{SimBench, SimConfig, Voltmeters};
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three34465a;
    config.instruments.vxi11_portmapper = true;
    config.instruments.lan_socket_port = 5025;
    config.instruments.lan_hosts = ["127.0.0.51", "127.0.0.52", "127.0.0.53"].map(String::from);
    let _bench = SimBench::start(config)
        .unwrap_or_else(|e| panic!("the emulated portmapper binds port 111 (run as root): {e}"));
    let out = trical()
        .args([
            "probe",
            "--discover",
            "127.0.0.48/29",
            "--timeout-ms",
            "500",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let found: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let found = found.as_array().unwrap();
    assert_eq!(found.len(), 3, "{found:?}");
    for (i, meter) in found.iter().enumerate() {
        let host = format!("127.0.0.{}", 51 + i);
        assert_eq!(meter["resource"], format!("TCPIP::{host}::inst0::INSTR"));
        assert_eq!(
            meter["socket_resource"],
            format!("TCPIP::{host}::5025::SOCKET")
        );
        assert!(meter["identity"]
            .as_str()
            .unwrap()
            .starts_with("Keysight Technologies,34465A,"));
    }
    trical()
        .args([
            "probe",
            "--discover",
            "127.0.0.60/30",
            "--timeout-ms",
            "200",
        ])
        .assert()
        .success()
        .stdout(predicate::str::contains("no VXI-11 instrument answered"));
    trical()
        .args(["probe", "--discover", "10.0.0.0/8"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("/20"));
}
