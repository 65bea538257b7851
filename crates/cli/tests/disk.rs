//! `trical watch` on a run whose daemon's data disk fills up: the events are held (none is
//! shown before it is on disk), so the watch asks GetRun when its stream goes quiet and its
//! last line says the run is SUSPENDED and why; once space is back the run completes and the
//! watch ends with it.

mod common;

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::Lab;
use trical_testkit::tmpfs::{fill, Tmpfs};

#[test]
fn a_watch_says_when_the_run_waits_for_its_data_disk() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _tmpfs = Tmpfs::mount(&data, 16 * 1024);
    let lab = Lab::start(dir.path(), "");
    let started = lab.json(&["run", "start", "--unit", "SN-DISK"]);
    let id = started["id"].as_str().unwrap().to_string();
    let mut watch = Command::new(env!("CARGO_BIN_EXE_trical"))
        .args(["watch", &id, "--plain", "--yes"])
        .env("TRICAL_ADDR", &lab.addr)
        .env_remove("TRICAL_TOKEN")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let reader = {
        let lines = Arc::clone(&lines);
        let stdout = watch.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
            {
                lines.lock().unwrap().push(line);
            }
        })
    };
    let seen = |text: &str| lines.lock().unwrap().iter().any(|l| l.contains(text));
    let deadline = Instant::now() + Duration::from_secs(60);
    while !seen("(10/54)") {
        assert!(
            Instant::now() < deadline,
            "no progress: {:?}",
            lines.lock().unwrap()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Fill the disk; the config's suspend limit is 3 s, so space comes back within 2.5 s.
    let filler = data.join("filler.bin");
    fill(&filler);
    let full = Instant::now();
    while !seen("run is SUSPENDED: data disk full") && full.elapsed() < Duration::from_millis(2500)
    {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::fs::remove_file(&filler).unwrap();
    let status = watch.wait().unwrap();
    reader.join().unwrap();
    let lines = lines.lock().unwrap();
    assert!(
        status.success(),
        "the run completes once space is back: {lines:?}"
    );
    let suspended = lines
        .iter()
        .find(|l| l.contains("run is SUSPENDED"))
        .unwrap_or_else(|| panic!("the watch said the run waits for its disk: {lines:?}"));
    assert!(suspended.contains("data disk full"), "{suspended}");
    assert!(
        lines
            .iter()
            .any(|l| l.contains("recovered: the data disk takes writes again")),
        "{lines:?}"
    );
    assert!(seen_last(&lines, "(54/54)"), "{lines:?}");
}

/// Whether one of the last lines holds `text`.
fn seen_last(lines: &[String], text: &str) -> bool {
    lines.iter().rev().take(10).any(|l| l.contains(text))
}
