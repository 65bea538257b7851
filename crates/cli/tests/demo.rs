//! `trical demo`, the README's first command: the binary starts its own simulated bench and
//! daemon, calibrates, prints the passport and writes the certificate.

mod common;

use common::trical;

/// Runs the demo in a fresh directory; returns its stdout and the directory.
fn demo(args: &[&str]) -> (String, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let out = trical()
        .args(["demo", "--time-scale", "0.0005", "--plain", "--out"])
        .arg(dir.path())
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "demo exited {:?}\n{stdout}\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    (stdout, dir)
}

/// The value printed after `name` in the passport's coefficient table.
fn coefficient(passport: &str, name: &str) -> f64 {
    let line = passport
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{name} ")))
        .unwrap_or_else(|| panic!("no {name} in\n{passport}"));
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

#[test]
fn the_standard_demo_calibrates_passes_and_writes_the_certificate() {
    let (stdout, dir) = demo(&["--seed", "11"]);
    assert!(stdout.contains("RESULT: PASS"), "{stdout}");
    // The simulated block's offsets and scale factors (config/sim-bench.toml), recovered.
    for (name, truth, tolerance) in [
        ("U0x", 0.071469, 1e-4),
        ("U0z", 0.411789, 1e-4),
        ("Kxx", 1.012514, 3e-4),
        ("Kzz", 1.019111, 3e-4),
    ] {
        let got = coefficient(&stdout, name);
        assert!(
            (got - truth).abs() < tolerance,
            "{name} = {got}, truth {truth}"
        );
    }
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("SIM-0001") && html.contains("<svg"));
    assert!(
        html.contains("HEWLETT-PACKARD,34401A"),
        "the instruments' identities are on the certificate"
    );
    let passport = std::fs::read_to_string(dir.path().join("passport.txt")).unwrap();
    assert!(
        stdout.contains(&passport),
        "the printed passport is the written one"
    );
    // The run's journal is in the demo's data directory: 54 readings after the header.
    let runs: Vec<_> = std::fs::read_dir(dir.path().join("data/runs"))
        .unwrap()
        .collect();
    assert_eq!(runs.len(), 1);
    let readings =
        std::fs::read_to_string(runs[0].as_ref().unwrap().path().join("readings.csv")).unwrap();
    assert_eq!(readings.lines().filter(|l| !l.starts_with('#')).count(), 55);
    // The certificate a lab signs (ISO/IEC 17025 7.8): a DRAFT with config/sim.toml's [lab],
    // the item StartRun named, the traceability of each meter; its DCC validates.
    for needle in [
        "id=\"draft\"",
        "trical demonstration laboratory",
        "simulated triaxial block",
        "SIM-CAL-DMM-X",
        "The results relate only to the item calibrated",
        "Decision rule: simple acceptance",
    ] {
        assert!(
            html.contains(needle),
            "the demo's certificate lacks {needle:?}"
        );
    }
    assert!(stdout.contains("is a DRAFT: approve it with"), "{stdout}");
    trical_testkit::dcc::validate_dcc(&dir.path().join("dcc.xml"));
}

#[test]
fn the_demo_approves_when_asked() {
    let (stdout, dir) = demo(&["--seed", "13", "--approve-by", "I. Petrenko"]);
    assert!(!stdout.contains("is a DRAFT"), "{stdout}");
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(!html.contains("id=\"draft\"") && html.contains("I. Petrenko at "));
    let dcc = dir.path().join("dcc.xml");
    trical_testkit::dcc::validate_dcc(&dcc);
    assert!(!trical_testkit::dcc::xpath(&dcc, "string(//*[local-name()='issueDate'])").is_empty());
}

#[test]
fn the_extended_demo_shows_how_much_it_improves_on_the_standard_test() {
    let (stdout, dir) = demo(&["--seed", "12", "--plan", "extended"]);
    assert!(stdout.contains("RESULT: PASS"), "{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.contains("attitudes (sim truth)"))
        .unwrap_or_else(|| panic!("no comparison in\n{stdout}"));
    let numbers: Vec<f64> = line
        .split_whitespace()
        .rev()
        .take(2)
        .map(|n| n.parse().unwrap())
        .collect();
    let (extended, standard) = (numbers[0], numbers[1]);
    assert!(
        extended * 10.0 < standard,
        "extended {extended:e} g is not 10x better than standard {standard:e} g"
    );
    assert!(stdout.contains("more accurately on this block"), "{stdout}");
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(
        html.contains("standard test (M1+M2"),
        "the comparison is in the certificate"
    );
}

#[test]
fn a_bad_time_scale_is_refused_as_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = trical()
        .args(["demo", "--time-scale", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--time-scale"));
}

#[test]
fn a_seed_reproduces_the_calibration() {
    let coefficients = |stdout: &str| -> Vec<f64> {
        ["U0x", "U0y", "U0z", "Kxx", "Kxy", "Kyz", "Kzz"]
            .iter()
            .map(|n| coefficient(stdout, n))
            .collect()
    };
    let (first, _a) = demo(&["--seed", "21"]);
    let (second, _b) = demo(&["--seed", "21"]);
    let (other, _c) = demo(&["--seed", "22"]);
    // The same block and bench errors; the readings themselves depend on how long each stop
    // took to settle (wall time), so the two agree to the noise of the means, not bit for bit.
    let spread = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let same = spread(&coefficients(&first), &coefficients(&second));
    let different = spread(&coefficients(&first), &coefficients(&other));
    assert!(
        same < 1e-6,
        "seed 21 twice: coefficients differ by {same:.2e}"
    );
    assert!(
        different > 10.0 * same.max(1e-7),
        "seeds 21 and 22 (other bench errors): {different:.2e} against {same:.2e}"
    );
}

#[test]
fn the_demo_speaks_json_for_scripts() {
    let (stdout, dir) = demo(&["--seed", "5", "--json"]);
    let summary: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("not one JSON object ({e}):\n{stdout}"));
    assert_eq!(summary["seed"], 5);
    assert_eq!(summary["pass"], true);
    assert_eq!(summary["plan"], "standard");
    let truth_error = summary["truth_error_g"]["standard"].as_f64().unwrap();
    assert!(truth_error > 0.0 && truth_error < 1e-3, "{summary}");
    let worst = summary["worst_deviation_g"].as_f64().unwrap();
    assert!(worst > 0.0 && worst < 3e-4, "{summary}");
    let certificate = std::path::PathBuf::from(summary["certificate"].as_str().unwrap());
    assert!(certificate.starts_with(dir.path()) && certificate.exists());
}

/// `GET /` of the console at `url` (`http://host:port/`): the status line.
fn console_status(url: &str) -> String {
    use std::io::{Read, Write};
    let host = url.trim_start_matches("http://").trim_end_matches('/');
    let mut stream = std::net::TcpStream::connect(host).unwrap();
    write!(
        stream,
        "GET / HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    stream.read_to_string(&mut text).unwrap();
    text.lines().next().unwrap_or_default().to_string()
}

#[test]
fn the_console_demo_serves_the_page_during_and_after_its_calibration_until_ctrl_c() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_trical"))
        .args(["demo", "--plain", "--seed", "3", "--time-scale", "0.0005"])
        .args(["--console", "127.0.0.1:0", "--out"])
        .arg(dir.path().join("demo"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let mut next_line = |what: &str| loop {
        let line = lines
            .next()
            .unwrap_or_else(|| panic!("the demo ended before {what}"))
            .unwrap();
        if line.contains(what) {
            return line;
        }
    };
    let announced = next_line("the console: open ");
    let url = announced
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap()
        .to_string();
    assert_eq!(
        console_status(&url),
        "HTTP/1.1 200 OK",
        "during the calibration"
    );
    next_line("stays up for the console");
    assert_eq!(
        console_status(&url),
        "HTTP/1.1 200 OK",
        "after the calibration"
    );
    assert!(
        child.try_wait().unwrap().is_none(),
        "the demo waits for Ctrl-C"
    );
    let _ = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(status.success(), "Ctrl-C ends the demo cleanly: {status}");
    assert!(
        std::net::TcpStream::connect(url.trim_start_matches("http://").trim_end_matches('/'))
            .is_err(),
        "the console is gone after Ctrl-C"
    );
}
