//! The console's browser scripts (`crates/console/web/tests/*.mjs`, Playwright driving Debian's
//! Chromium) run by Node for a Rust test, their one `RESULT {json}` line parsed. A missing
//! tool fails the test saying what to install; it never skips.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The console's web directory (its `package.json`, `node_modules`, `tests/`).
pub fn console_web_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../console/web")
}

/// Fails with what to install when Node, the console's packages or Chromium are missing.
pub fn require_browser_tools() {
    let web = console_web_dir();
    let node = Command::new("node").arg("--version").output();
    assert!(
        node.is_ok_and(|o| o.status.success()),
        "node is missing: install Node.js 20 (bash scripts/install-test-deps.sh)"
    );
    assert!(
        web.join("node_modules/playwright").exists(),
        "Playwright is not installed in {}: run `npm ci` there (bash scripts/install-test-deps.sh)",
        web.display()
    );
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} is missing: install Debian's chromium (bash scripts/install-test-deps.sh)"
    );
}

/// Milliseconds since the Unix epoch: the clock of the browser's `Date.now()`, for comparing
/// the times a page reports with the test's own.
pub fn epoch_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// How long [`run_script`] lets a script run before it kills it: `TRICAL_BROWSER_LIMIT_S`,
/// default 300 s (the scripts' own deadline is 240 s, so they normally fail first, with a
/// screenshot).
fn script_limit() -> std::time::Duration {
    let seconds = std::env::var("TRICAL_BROWSER_LIMIT_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    std::time::Duration::from_secs(seconds)
}

/// Runs `tests/<script>` with `env`; returns its `RESULT` JSON, or panics with its output
/// (also when it runs past [`script_limit`], killed).
pub fn run_script(script: &str, env: &[(&str, &str)]) -> serde_json::Value {
    run_script_within(script, env, script_limit())
}

/// [`run_script`], killing the script after `limit`.
pub fn run_script_within(
    script: &str,
    env: &[(&str, &str)],
    limit: std::time::Duration,
) -> serde_json::Value {
    require_browser_tools();
    let web = console_web_dir();
    let failure_dir = tempfile::tempdir().expect("a temporary directory");
    let mut command = Command::new("node");
    command
        .arg(format!("tests/{script}"))
        .current_dir(&web)
        .env("FAILURE_DIR", failure_dir.path());
    for (k, v) in env {
        command.env(k, v);
    }
    // Output to files, so that a script that hangs can be killed and its output still read.
    let (out_path, err_path) = (
        failure_dir.path().join("stdout"),
        failure_dir.path().join("stderr"),
    );
    command
        .stdout(std::fs::File::create(&out_path).expect("a stdout file"))
        .stderr(std::fs::File::create(&err_path).expect("a stderr file"));
    let mut child = command.spawn().expect("node runs");
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting for node") {
            break Some(status);
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let Some(status) = status else {
        panic!(
            "node tests/{script} did not finish within {} s and was killed\nstdout:\n{stdout}\nstderr:\n{stderr}",
            limit.as_secs()
        );
    };
    let out = std::process::Output {
        status,
        stdout: Vec::new(),
        stderr: Vec::new(),
    };
    let result = stdout
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("RESULT "))
        .map(|json| serde_json::from_str(json).expect("the script's RESULT is JSON"));
    match (out.status.success(), result) {
        (true, Some(value)) => value,
        _ => {
            // Keep the failure's screenshot where a person can open it.
            let kept = std::env::temp_dir().join(format!("console-failure-{script}.png"));
            let _ = std::fs::copy(failure_dir.path().join("console-failure.png"), &kept);
            panic!(
                "node tests/{script} failed ({:?}); screenshot {}\nstdout:\n{stdout}\nstderr:\n{stderr}",
                out.status.code(),
                kept.display()
            )
        }
    }
}
