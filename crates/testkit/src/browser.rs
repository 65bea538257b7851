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

/// Runs `tests/<script>` with `env`; returns its `RESULT` JSON, or panics with its output.
pub fn run_script(script: &str, env: &[(&str, &str)]) -> serde_json::Value {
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
    let out = command.output().expect("node runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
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
