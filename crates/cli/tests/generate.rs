//! `trical generate`: the bash completion, called as bash calls it, completes the subcommands
//! and their options; the man pages render with `man -l`, one for each subcommand.

mod common;

use common::trical;

fn generated(what: &str) -> String {
    let out = trical().args(["generate", what]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// What bash's completion offers for the words typed so far (the last one being completed).
fn complete(script: &std::path::Path, words: &[&str]) -> Vec<String> {
    let quoted: Vec<String> = words.iter().map(|w| format!("'{w}'")).collect();
    let n = words.len();
    let previous = if n >= 2 { words[n - 2] } else { "" };
    // As bash calls a completion function: the command, the word completed, the one before.
    let program = format!(
        "source '{}'; COMP_WORDS=({}); COMP_CWORD={}; COMP_LINE='{}'; COMP_POINT=${{#COMP_LINE}}; \
         _trical trical '{}' '{}'; printf '%s\\n' \"${{COMPREPLY[@]}}\"",
        script.display(),
        quoted.join(" "),
        n - 1,
        words.join(" "),
        words[n - 1],
        previous
    );
    let out = std::process::Command::new("bash")
        .args(["--norc", "-c", &program])
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn the_bash_completion_completes_subcommands_and_options() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("trical.bash");
    std::fs::write(&script, generated("complete-bash")).unwrap();
    let top = complete(&script, &["trical", ""]);
    for sub in [
        "demo", "run", "watch", "runs", "approve", "report", "history", "generate",
    ] {
        assert!(
            top.iter().any(|w| w == sub),
            "trical <TAB> offers {sub}: {top:?}"
        );
    }
    assert_eq!(complete(&script, &["trical", "ap"]), ["approve"]);
    let run = complete(&script, &["trical", "run", ""]);
    assert!(
        run.iter().any(|w| w == "start"),
        "trical run <TAB>: {run:?}"
    );
    let demo = complete(&script, &["trical", "demo", "--con"]);
    assert_eq!(demo, ["--console"], "trical demo --con<TAB>");
}

#[test]
fn zsh_and_fish_completions_name_every_subcommand() {
    for what in ["complete-zsh", "complete-fish"] {
        let text = generated(what);
        for sub in ["demo", "watch", "approve", "generate"] {
            assert!(text.contains(sub), "{what} names {sub}");
        }
    }
}

/// man's bold and underline for a terminal (`N\x08N`, `_\x08x`) as plain text.
fn without_overstrike(text: &str) -> String {
    let mut out: Vec<char> = Vec::with_capacity(text.len());
    for c in text.chars() {
        if c == '\u{8}' {
            out.pop();
        } else {
            out.push(c);
        }
    }
    out.into_iter().collect()
}

#[test]
fn the_man_pages_render_one_for_each_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let out = trical()
        .args(["generate", "man", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for page in [
        "trical.1",
        "trical-demo.1",
        "trical-run-start.1",
        "trical-approve.1",
    ] {
        assert!(dir.path().join(page).exists(), "{page} is written");
    }
    let man = |page: &str| {
        let out = std::process::Command::new("man")
            .arg("-l")
            .arg(dir.path().join(page))
            .env("MANWIDTH", "100")
            .output()
            .unwrap_or_else(|e| {
                panic!("cannot run man ({e}): install man-db (bash scripts/install-test-deps.sh)")
            });
        assert!(
            out.status.success(),
            "man -l {page}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // Plain text, with man's justification spaces collapsed.
        without_overstrike(&String::from_utf8_lossy(&out.stdout))
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
    };
    let top = man("trical.1");
    assert!(top.contains("NAME trical - "), "{top}");
    assert!(
        top.contains("SUBCOMMANDS") && top.contains("trical-demo(1)"),
        "{top}"
    );
    let start = man("trical-run-start.1");
    assert!(
        start.contains("trical run start") && start.contains("--unit"),
        "{start}"
    );
}
