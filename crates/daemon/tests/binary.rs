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
