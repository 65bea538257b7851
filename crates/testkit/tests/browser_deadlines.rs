//! The browser scripts cannot hang the suite: a script stuck inside `main()` fails at its own
//! deadline (`SCRIPT_DEADLINE_S`), one stuck anywhere else is killed by `run_script`'s limit;
//! both fail the test that ran them, saying so.

use std::time::{Duration, Instant};

use trical_testkit::browser::run_script_within;

fn failure_of(env: &[(&str, &str)], limit: Duration) -> (String, Duration) {
    let started = Instant::now();
    let outcome = std::panic::catch_unwind(|| run_script_within("hang.mjs", env, limit));
    let message = match outcome {
        Ok(value) => panic!("a script that never finishes returned {value}"),
        Err(panic) => panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default(),
    };
    (message, started.elapsed())
}

#[test]
fn a_script_stuck_inside_main_fails_at_its_own_deadline() {
    let (message, took) = failure_of(
        &[("HANG", "inside"), ("SCRIPT_DEADLINE_S", "1")],
        Duration::from_secs(60),
    );
    assert!(
        message.contains("the script did not finish within 1 s"),
        "{message}"
    );
    assert!(took < Duration::from_secs(30), "{took:?}");
}

#[test]
fn a_script_stuck_outside_main_is_killed_at_the_limit() {
    let (message, took) = failure_of(&[("HANG", "outside")], Duration::from_secs(2));
    assert!(
        message.contains("did not finish within 2 s and was killed"),
        "{message}"
    );
    assert!(
        took >= Duration::from_secs(2) && took < Duration::from_secs(30),
        "{took:?}"
    );
}
