//! `trical watch` on a run whose daemon's data disk fills up: the events are held (none is
//! shown before it is on disk), so the watch asks GetRun when its stream goes quiet and its
//! last line says the run is SUSPENDED and why; once space is back the run completes and the
//! watch ends with it.

mod common;

use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::Lab;

fn mount_tmpfs(at: &Path, size_kib: u64) {
    std::fs::create_dir_all(at).unwrap();
    let out = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
        .arg(at)
        .output()
        .expect("mount(8) runs (util-linux)");
    assert!(
        out.status.success(),
        "this test mounts a small tmpfs as the data disk and needs root (CAP_SYS_ADMIN): {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

struct Unmount<'a>(&'a Path);

impl Drop for Unmount<'_> {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(self.0).status();
    }
}

#[test]
fn a_watch_says_when_the_run_waits_for_its_data_disk() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    mount_tmpfs(&data, 16 * 1024);
    let _unmount = Unmount(&data);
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
    {
        use std::io::Write;
        let mut file = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 64 * 1024];
        while file.write_all(&block).is_ok() {}
        let small = vec![0u8; 512];
        while file.write_all(&small).is_ok() {}
    }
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
