//! The operator's console in headless Chromium (issue 27), against a real daemon on the
//! simulated bench: a full standard calibration from the page alone, equal to the same run
//! started from the CLI; a viewer token that can watch but not act; every view free of console
//! errors and warnings. The browser is Debian's `chromium`, driven by Playwright
//! (`crates/console/web/tests/*.mjs`); both come from `scripts/install-test-deps.sh`.

mod common;

use std::time::Duration;

use common::Lab;
use trical_testkit::browser::{epoch_ms, run_script};

const SERIAL: &str = "CONSOLE-1";
/// The linear least-squares estimator: the deterministic bench (no noise) leaves the
/// mounting-aware estimator's nuisance angles undetermined.
const SOLVER: &str = "least-squares";
const APPROVER: &str = "Q. Manager";

/// The 12 coefficients of the `trical result --json` report, by the page's names
/// (`u0_v[i]`, `k_v_per_g[3 row + column]`).
fn cli_coefficients(lab: &Lab, run_id: &str) -> Vec<(String, f64)> {
    let result = lab.json(&["result", run_id]);
    let c = &result["coefficients"];
    let mut out = Vec::new();
    for i in 0..3 {
        out.push((format!("u0_v[{i}]"), c["u0_v"][i].as_f64().unwrap()));
    }
    for n in 0..9 {
        out.push((
            format!("k_v_per_g[{n}]"),
            c["k_v_per_g"][n / 3][n % 3].as_f64().unwrap(),
        ));
    }
    out
}

fn page_coefficients(shown: &serde_json::Value) -> Vec<(String, f64)> {
    let map = shown["coefficients"].as_object().unwrap();
    let mut out: Vec<(String, f64)> = map
        .iter()
        .map(|(k, v)| (k.clone(), v.as_f64().unwrap()))
        .collect();
    let order = |name: &str| {
        let index: usize = name[name.find('[').unwrap() + 1..name.len() - 1]
            .parse()
            .unwrap();
        (name.starts_with('k'), index)
    };
    out.sort_by_key(|(k, _)| order(k));
    out
}

fn assert_no_console_problems(shown: &serde_json::Value) {
    let problems = shown["problems"].as_array().unwrap();
    assert!(
        problems.is_empty(),
        "Chromium's console: {}",
        serde_json::to_string_pretty(problems).unwrap()
    );
}

/// Waits until `path` exists (a browser script's signal), failing with `what` after `within`.
fn wait_for_file(path: &std::path::Path, within: Duration, what: &str) {
    let deadline = std::time::Instant::now() + within;
    while !path.exists() {
        assert!(std::time::Instant::now() < deadline, "{what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until run `id` has recorded `stops` stops, failing after `within`.
fn wait_for_stops(lab: &Lab, id: &str, stops: u64, within: Duration) {
    let deadline = std::time::Instant::now() + within;
    let done = |lab: &Lab| -> u64 {
        lab.json(&["runs"])["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == id)
            .map_or(0, |r| r["stopsDone"].as_u64().unwrap_or(0))
    };
    while done(lab) < stops {
        assert!(
            std::time::Instant::now() < deadline,
            "no progress to {stops} stops"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_standard_calibration_from_the_page_alone_equals_the_same_run_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_deterministic(dir.path());
    let screenshots = std::env::var("TRICAL_SCREENSHOTS").unwrap_or_default();
    let mut env = vec![
        ("CONSOLE_URL", lab.web_url.as_str()),
        ("UNIT", SERIAL),
        ("SOLVER", SOLVER),
        ("APPROVER", APPROVER),
    ];
    if !screenshots.is_empty() {
        env.push(("SCREENSHOTS", screenshots.as_str()));
    }
    let shown = run_script("calibrate.mjs", &env);
    assert_no_console_problems(&shown);
    // The start form sent without an operator: the daemon's refusal, at its field.
    assert!(
        shown["operatorRefusal"]
            .as_str()
            .unwrap()
            .contains("is empty"),
        "{}",
        shown["operatorRefusal"]
    );
    assert_eq!(shown["finalState"], "COMPLETED", "{shown}");
    assert_eq!(shown["stops"], "54 / 54");
    let prompts: Vec<(&str, &str)> = shown["prompts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["kind"].as_str().unwrap(), p["mounting"].as_str().unwrap()))
        .collect();
    assert_eq!(
        prompts,
        [("mount", "M1"), ("mount", "M2")],
        "both mounting prompts were accepted by clicking, with their drawings"
    );
    let run_id = shown["runId"].as_str().unwrap();

    // Every event shown once, in order, as the journal holds them.
    let seqs: Vec<u64> = shown["seqs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    assert!(seqs.len() > 250, "{} events shown", seqs.len());
    assert_eq!(seqs, (1..=seqs.len() as u64).collect::<Vec<_>>());

    // What the page shows is the daemon's result, to the last bit.
    let page = page_coefficients(&shown);
    assert_eq!(page.len(), 12, "{page:?}");
    assert_eq!(page, cli_coefficients(&lab, run_id));

    // The approval from the page is the certificate's.
    assert_eq!(shown["draftMentionsApprover"], false);
    assert_eq!(shown["approvedMentionsApprover"], true);
    let approved = lab.json(&[
        "report",
        run_id,
        "--out",
        dir.path().join("cert").to_str().unwrap(),
    ]);
    assert_eq!(approved["draft"], false, "{approved}");
    let html = std::fs::read_to_string(approved["report_html"].as_str().unwrap()).unwrap();
    assert!(html.contains(APPROVER), "report.html names the approver");
    lab.stop();

    // The same run started from the CLI on a fresh daemon with the same seed.
    let dir_cli = tempfile::tempdir().unwrap();
    let lab_cli = Lab::start_deterministic(dir_cli.path());
    let cli_id = lab_cli.calibrate(SERIAL, SOLVER);
    for ((name, from_page), (_, from_cli)) in page.iter().zip(cli_coefficients(&lab_cli, &cli_id)) {
        assert!(
            (from_page - from_cli).abs() <= 1e-12,
            "{name}: the page's run {from_page:e}, the CLI's run of the same bench {from_cli:e}"
        );
    }
}

#[test]
fn a_viewer_token_watches_the_run_and_every_action_is_disabled_and_refused() {
    let dir = tempfile::tempdir().unwrap();
    let tokens = "[[server.tokens]]\ntoken = \"op-secret\"\nrole = \"operator\"\n\
                  [[server.tokens]]\ntoken = \"view-secret\"\nrole = \"viewer\"\n";
    let lab = Lab::start(dir.path(), tokens);
    let operator = |args: &[&str]| {
        let out = lab
            .trical()
            .env("TRICAL_TOKEN", "op-secret")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    // A completed run (for Approve), then one left waiting at its first mounting prompt.
    let started: serde_json::Value =
        serde_json::from_str(operator(&["run", "start", "--unit", "VIEW-1", "--json"]).trim())
            .unwrap();
    let done_id = started["id"].as_str().unwrap().to_string();
    let watched = operator(&["watch", &done_id, "--yes", "--plain"]);
    assert!(watched.contains("is completed"), "{watched}");
    let waiting: serde_json::Value =
        serde_json::from_str(operator(&["run", "start", "--unit", "VIEW-2", "--json"]).trim())
            .unwrap();
    let run_id = waiting["id"].as_str().unwrap().to_string();

    let shown = run_script(
        "viewer.mjs",
        &[
            ("CONSOLE_URL", lab.web_url.as_str()),
            ("TOKEN", "view-secret"),
            ("RUN_ID", &run_id),
            ("DONE_ID", &done_id),
        ],
    );
    // The wrong token is refused, the right one kept in this tab only, never in a URL.
    assert!(
        shown["wrongTokenError"]
            .as_str()
            .unwrap()
            .contains("UNAUTHENTICATED"),
        "{shown}"
    );
    assert_eq!(shown["storage"]["session"], "view-secret");
    assert_eq!(shown["storage"]["local"], 0);
    assert_eq!(shown["storage"]["cookie"], "");
    assert_eq!(shown["tokenInUrl"], false);
    // Watching works: the run's events are on the page.
    assert!(!shown["liveSeqs"].as_array().unwrap().is_empty());
    // Every control that acts is disabled and says why.
    for (id, control) in shown["controls"].as_object().unwrap() {
        assert_eq!(control["disabled"], true, "{id} is disabled for a viewer");
        assert!(
            control["title"].as_str().unwrap_or("").contains("viewer"),
            "{id} says why: {control}"
        );
    }
    // Forced anyway: the daemon refuses each, and the page says so.
    // Every write RPC: StartRun, RespondPrompt (accept, cancel), PauseRun, ResumeRun, AbortRun,
    // Approve, Resolve.
    for action in [
        "start", "answer", "cancel", "pause", "resume", "abort", "approve", "resolve",
    ] {
        let text = shown["refusals"][action].as_str().unwrap();
        assert!(
            text.contains("PERMISSION_DENIED") && text.contains("viewer"),
            "{action}: {text}"
        );
    }
    // And nothing changed: the run still waits for its operator, the result is a draft.
    assert_eq!(shown["stateAfter"], "AWAITING_OPERATOR");
    let result = lab
        .trical()
        .env("TRICAL_TOKEN", "op-secret")
        .args([
            "report",
            &done_id,
            "--out",
            dir.path().join("c").to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&result.stdout).unwrap();
    assert_eq!(
        report["draft"], true,
        "the viewer's Approve changed nothing"
    );
    // Console problems: the refused calls are answered with a gRPC status, not a failed load.
    assert_no_console_problems(&shown);
}

#[test]
fn every_view_of_a_temperature_run_is_free_of_console_errors_on_a_laptop_and_a_touch_screen() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_with_chamber(dir.path());
    let started = lab.json(&["run", "start", "--unit", "SWEEP-1", "--set-points", "20,30"]);
    let id = started["id"].as_str().unwrap().to_string();
    let out = lab.ok(&["watch", &id, "--yes", "--plain"]);
    assert!(out.contains("is completed"), "{out}");
    let screenshots = std::env::var("TRICAL_SCREENSHOTS").unwrap_or_default();
    let mut env = vec![
        ("CONSOLE_URL", lab.web_url.as_str()),
        ("RUN_ID", id.as_str()),
        ("UNIT", "SWEEP-1"),
    ];
    if !screenshots.is_empty() {
        env.push(("SCREENSHOTS", screenshots.as_str()));
    }
    let shown = run_script("views.mjs", &env);
    assert_no_console_problems(&shown);
    assert!(
        shown["failed"].as_array().unwrap().is_empty(),
        "failed requests: {}",
        shown["failed"]
    );
    let seen = shown["seen"].as_object().unwrap();
    assert_eq!(seen.len(), 16, "8 views at 2 sizes: {seen:?}");
    for (view, facts) in seen {
        assert!(
            // null: the view has no button (Math.min of none).
            facts["narrowest"].as_f64().is_none_or(|h| h >= 44.0),
            "{view}: a button under 44 px high is hard to touch: {facts}"
        );
        assert!(
            facts["overflow"].as_f64().unwrap() <= 0.0,
            "{view}: the page is wider than the screen: {facts}"
        );
        for plot in facts["plots"].as_array().unwrap() {
            assert!(
                plot["computerTicks"].as_array().unwrap().is_empty(),
                "{view}: tick labels in computer notation: {plot}"
            );
            assert_eq!(
                plot["legendOnData"], 0,
                "{view}: a legend on the data: {plot}"
            );
        }
    }
}

/// A run settled adaptively on a bench with transients, one stop creeping so that it never
/// settles: `trical watch --plain` ends each stop's line with its settling, and the run view
/// shows every stop's settle time and verdict exactly as readings.csv records them, its
/// settling fact naming the stop that did not settle.
#[test]
fn the_run_view_and_the_terminal_show_each_stops_settling_as_readings_csv_records_it() {
    // A slower clock than the other adaptive tests': the creeping stop's scatter grows with its
    // averaging time in simulated seconds, so at 0.0005 a 30 ms stall of a loaded machine put
    // it over the 5e-5 V scatter limit and failed the run (seen once in CI).
    const TIME_SCALE: f64 = 0.002;
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_adaptive_at(dir.path(), TIME_SCALE);
    // The run's first move is the mount of M1: its first stop creeps on channel y.
    lab.sim()
        .inject(trical_sim::Fault::Creep {
            channel: 1,
            volts_per_s: 1e-6,
        })
        .unwrap();
    let started = lab.json(&["run", "start", "--unit", "SETTLE-1", "--solver", SOLVER]);
    let id = started["id"].as_str().unwrap().to_string();
    // The terminal's view of the same: each stop's line ends with its settling.
    let watched = lab.ok(&["watch", &id, "--yes", "--plain"]);
    assert!(
        watched.contains(&format!("run {id} is completed")),
        "{watched}"
    );
    let lines: Vec<&str> = watched
        .lines()
        .filter(|l| l.contains("recorded M"))
        .collect();
    assert_eq!(lines.len(), 54, "{watched}");
    assert!(
        lines[0].contains("recorded M1 pass 1 pos 1 ") && lines[0].contains("; NOT settled in "),
        "{}",
        lines[0]
    );
    assert!(
        lines[1..].iter().all(|l| l.contains("; settled in ")),
        "{watched}"
    );
    assert!(watched.contains("recorded as not settled"), "{watched}");
    let csv = std::fs::read(dir.path().join("data/runs").join(&id).join("readings.csv")).unwrap();
    let recorded = trical_readings::parse(csv.as_slice()).unwrap().readings;
    assert_eq!(recorded.len(), 54);
    // Each line's settle time in the bench's own seconds: readings.csv's wall seconds over the
    // time scale, said once at the top.
    assert!(
        watched.contains(&format!(
            "simulated bench: durations in simulated seconds (time scale {TIME_SCALE})"
        )),
        "{watched}"
    );
    let number_after = |text: &str, marker: &str| -> f64 {
        text.split(marker)
            .nth(1)
            .and_then(|rest| rest.split(" s").next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no number after {marker:?} in {text}"))
    };
    for (line, reading) in lines.iter().zip(&recorded) {
        let wall_s = reading.settling.as_ref().unwrap().settle_s;
        let shown_s = number_after(line, "settled in ");
        assert!(
            (shown_s / (wall_s / TIME_SCALE) - 1.0).abs() < 5e-3,
            "{line}: readings.csv has {wall_s} wall s"
        );
    }
    let shown = run_script(
        "settling.mjs",
        &[("CONSOLE_URL", &lab.web_url), ("RUN_ID", &id)],
    );
    assert_no_console_problems(&shown);
    let stops = shown["stops"].as_array().unwrap();
    assert_eq!(stops.len(), 54, "{shown}");
    for (reading, stop) in recorded.iter().zip(stops) {
        let settling = reading
            .settling
            .as_ref()
            .expect("an adaptive stop's settling");
        let at = format!(
            "{} pass {} pos {}",
            reading.mounting, reading.pass, reading.position
        );
        assert_eq!(
            stop["settleS"].as_f64(),
            Some(settling.settle_s),
            "{at}: {stop}"
        );
        assert_eq!(
            stop["settled"].as_bool(),
            Some(settling.settled),
            "{at}: {stop}"
        );
        let text = stop["text"].as_str().unwrap();
        let verdict = if settling.settled {
            " · settled in "
        } else {
            " · NOT settled in "
        };
        assert!(
            text.starts_with(&at) && text.contains(verdict),
            "{at}: {text}"
        );
    }
    let unsettled: Vec<String> = recorded
        .iter()
        .filter(|r| r.settling.as_ref().is_some_and(|s| !s.settled))
        .map(|r| format!("{} pass {} pos {}", r.mounting, r.pass, r.position))
        .collect();
    assert_eq!(unsettled, ["M1 pass 1 pos 1"], "only the creeping stop");
    let fact = shown["settling"].as_str().unwrap();
    let longest = recorded
        .iter()
        .map(|r| r.settling.as_ref().unwrap().settle_s)
        .fold(0.0, f64::max);
    let shown_longest: f64 = fact
        .strip_prefix("54 stops, longest ")
        .and_then(|rest| rest.split(" s,").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no longest settle time in {fact:?}"));
    // In the bench's own seconds: readings.csv and the API hold wall seconds of the simulated
    // bench's fast clock, the page divides by its time scale (and says so once).
    let time_scale = lab.json(&["bench"])["timeScale"].as_f64().unwrap();
    assert_eq!(time_scale, TIME_SCALE);
    assert!(
        (shown_longest / (longest / time_scale) - 1.0).abs() < 5e-3,
        "{fact}: the longest recorded is {longest} wall s, {} bench s",
        longest / time_scale
    );
    assert_eq!(
        shown["clockNote"],
        format!("simulated bench: durations in simulated seconds (time scale {TIME_SCALE})")
    );
    assert!(
        fact.ends_with(", 1 NOT settled: M1 pass 1 pos 1 phi 0°"),
        "{fact}"
    );
    assert_eq!(shown["settlingWarns"], true);
}

/// Issue 39 in the console: the comparison view shows CompareUnit's En numbers and shared
/// sources exactly as `trical compare --json` prints them, and a check standard's history
/// draws each coefficient's control chart with its out-of-control points marked as
/// `trical history --json` says.
#[test]
fn the_comparison_view_and_the_check_standards_charts_show_the_daemons_judgement() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "[lab]\ncheck_standards = [\"REF-02\"]\n");
    for unit in ["CMP-1", "CMP-1", "REF-02", "REF-02", "REF-02"] {
        lab.calibrate(unit, SOLVER);
    }
    let compared = lab.json(&["compare", "--unit", "CMP-1"]);
    let history = lab.json(&["history", "--unit", "REF-02"]);
    let shown = run_script(
        "compare.mjs",
        &[
            ("CONSOLE_URL", lab.web_url.as_str()),
            ("UNIT", "CMP-1"),
            ("STANDARD", "REF-02"),
        ],
    );
    assert_no_console_problems(&shown);
    let coefficients = compared["coefficients"].as_array().unwrap();
    assert_eq!(shown["en"].as_object().unwrap().len(), 12, "{shown}");
    for c in coefficients {
        let name = c["name"].as_str().unwrap();
        assert_eq!(
            shown["en"][name].as_f64(),
            Some(c["en"].as_f64().unwrap_or(0.0)),
            "{name}: the page shows another En than the daemon's"
        );
    }
    let mut shared: Vec<String> = coefficients
        .iter()
        .flat_map(|c| c["shared"].as_array().unwrap().clone())
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    shared.sort();
    shared.dedup();
    let on_page: Vec<String> = shown["shared"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    assert_eq!(on_page, shared);
    let charts = shown["charts"].as_array().unwrap();
    let expected = history["charts"].as_array().unwrap();
    assert_eq!(charts.len(), 12);
    assert_eq!(charts.len(), expected.len());
    for (page, cli) in charts.iter().zip(expected) {
        assert_eq!(page["name"], cli["coefficient"]);
        assert_eq!(page["points"], 3, "{page}");
        let marked = cli["points"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["out_of_control"].is_string())
            .count();
        assert_eq!(page["marked"], marked as u64, "{page} vs {cli}");
    }
}

/// A run suspended by a vanished voltmeter: the run view's banner says SUSPENDED with the
/// daemon's own fault text, its "remaining" is the daemon's ETA, and the Bench view's disk
/// cell is the data disk's free and total bytes as GetBench gives them.
#[test]
fn the_run_views_banner_and_eta_and_the_bench_views_disk_are_the_daemons() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_patient(dir.path());
    let started = lab.json(&["run", "start", "--unit", "BANNER-1"]);
    let id = started["id"].as_str().unwrap().to_string();
    let mut watch = lab.trical();
    watch.args(["watch", &id, "--yes", "--plain"]);
    let watcher = std::thread::spawn(move || watch.output().unwrap());
    let run_of = |lab: &Lab| -> serde_json::Value {
        lab.json(&["runs"])["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == id.as_str())
            .cloned()
            .unwrap()
    };
    wait_for_stops(&lab, &id, 4, Duration::from_secs(60));
    let sim = lab.sim();
    sim.inject(trical_sim::Fault::Vanish {
        role: trical_sim::Role::DmmY,
    })
    .unwrap();
    let suspended = lab.wait_for(&id, "suspended");
    let env = [
        ("CONSOLE_URL", lab.web_url.as_str()),
        ("RUN_ID", id.as_str()),
    ];
    let bench_before = lab.json(&["bench"]);
    let shown = run_script("banner.mjs", &env);
    let now = run_of(&lab);
    let bench = lab.json(&["bench"]);
    sim.reappear(trical_sim::Role::DmmY).unwrap();
    let out = watcher.join().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The fault's text may move on while suspended (a timeout, then the port gone): the
    // banner is the daemon's text of a moment before or after the page read it.
    let before = suspended["lastFault"].as_str().unwrap();
    let after = now["lastFault"].as_str().unwrap();
    assert!(before.starts_with("dmm_y (dmm-34401a on "), "{before}");
    let banner = shown["banner"].as_str().unwrap();
    assert!(
        banner == format!("SUSPENDED: {before}") || banner == format!("SUSPENDED: {after}"),
        "the banner {banner:?}, the daemon's fault {before:?} then {after:?}"
    );
    assert_eq!(shown["bannerClass"], "banner banner-fault");
    assert_eq!(shown["state"], "SUSPENDED");
    // h:mm:ss on the page; the daemon's eta_s a moment later (it may move while suspended).
    let eta_text = shown["eta"].as_str().unwrap();
    let parts: Vec<f64> = eta_text.split(':').map(|p| p.parse().unwrap()).collect();
    assert_eq!(parts.len(), 3, "{eta_text}");
    let page_eta_s = parts[0] * 3600.0 + parts[1] * 60.0 + parts[2];
    // The daemon's ETA is wall seconds of the simulated bench's fast clock; the page shows
    // the bench's own seconds.
    let time_scale = lab.json(&["bench"])["timeScale"].as_f64().unwrap();
    let eta_s = now["etaS"].as_f64().unwrap() / time_scale;
    assert!(
        (page_eta_s - eta_s).abs() <= 2.0_f64.max(0.1 * eta_s),
        "page {eta_text} ({page_eta_s} s) vs the daemon's {eta_s} bench s"
    );
    let bytes = |bench: &serde_json::Value, key: &str| -> f64 {
        let value = &bench[key];
        value
            .as_f64()
            .or_else(|| value.as_str().and_then(|s| s.parse().ok()))
            .unwrap_or_else(|| panic!("{key} in {bench}"))
    };
    let total = bytes(&bench, "dataDiskTotalBytes");
    // Free space moves while other processes write (a build beside the tests): the page's
    // figure lies between GetBench's before and after it, within 1 % of the disk.
    let (free_a, free_b) = (
        bytes(&bench_before, "dataDiskFreeBytes"),
        bytes(&bench, "dataDiskFreeBytes"),
    );
    let disk = shown["disk"].as_str().unwrap();
    let (page_free, page_total) = disk
        .split_once(" / ")
        .map(|(f, t)| {
            let mb = |s: &str| s.trim_end_matches(" MB").parse::<f64>().unwrap();
            (mb(f), mb(t))
        })
        .unwrap();
    assert_eq!(page_total, (total / 1e6).round(), "{disk} vs {total} bytes");
    let slack_mb = 0.01 * total / 1e6 + 1.0;
    assert!(
        page_free >= free_a.min(free_b) / 1e6 - slack_mb
            && page_free <= free_a.max(free_b) / 1e6 + slack_mb,
        "{disk} vs {free_a} then {free_b} bytes free"
    );
    assert_no_console_problems(&shown);
}

/// A waiting run is seen from every view: the page on Bench, a run started from the CLI shows
/// its prompt in the attention bar within a second, the tab's title says what it waits for,
/// Accept there does the mounting; on History a fault injected mid-run shows, and the second
/// mounting is accepted there too; the run completes.
#[test]
fn a_waiting_run_is_seen_and_answered_from_the_bench_and_history_views() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_patient(dir.path());
    let ready = dir.path().join("page-ready");
    let fault_seen = dir.path().join("fault-seen");
    let (url, ready_s, fault_s) = (
        lab.web_url.clone(),
        ready.display().to_string(),
        fault_seen.display().to_string(),
    );
    let page = std::thread::spawn(move || {
        run_script(
            "waiting.mjs",
            &[
                ("CONSOLE_URL", url.as_str()),
                ("UNIT", "WAIT-1"),
                ("READY_FILE", ready_s.as_str()),
                ("FAULT_SEEN_FILE", fault_s.as_str()),
            ],
        )
    });
    wait_for_file(&ready, Duration::from_secs(60), "the page never opened");
    let started_ms = epoch_ms();
    let started = lab.json(&["run", "start", "--unit", "WAIT-1"]);
    let id = started["id"].as_str().unwrap().to_string();
    wait_for_stops(&lab, &id, 4, Duration::from_secs(120));
    let sim = lab.sim();
    sim.inject(trical_sim::Fault::Vanish {
        role: trical_sim::Role::DmmY,
    })
    .unwrap();
    wait_for_file(
        &fault_seen,
        Duration::from_secs(60),
        "the page never showed the fault",
    );
    sim.reappear(trical_sim::Role::DmmY).unwrap();
    let shown = page.join().unwrap();
    let done = lab.wait_for(&id, "completed");
    assert_eq!(done["stopsDone"], 54);

    let mountings = shown["mountings"].as_array().unwrap();
    assert_eq!(mountings.len(), 2, "{shown}");
    let first = &mountings[0];
    assert!(
        first["view"].as_str().unwrap().starts_with("#/bench"),
        "{first}"
    );
    assert_eq!(first["title"], "Waiting: mount M1 - trical", "{first}");
    assert!(
        first["text"].as_str().unwrap().starts_with("Waiting: "),
        "{first}"
    );
    let shown_after_ms = first["at"].as_u64().unwrap() - started_ms;
    eprintln!("the first prompt showed on the Bench view {shown_after_ms} ms after StartRun");
    assert!(
        shown_after_ms <= 1000,
        "the prompt showed {shown_after_ms} ms after the run started"
    );
    let second = &mountings[1];
    assert!(
        second["view"]
            .as_str()
            .unwrap()
            .starts_with("#/history/WAIT-1"),
        "{second}"
    );
    assert_eq!(second["title"], "Waiting: mount M2 - trical", "{second}");
    let fault = &shown["fault"];
    assert!(
        fault["view"].as_str().unwrap().starts_with("#/history/"),
        "{fault}"
    );
    assert!(
        fault["text"]
            .as_str()
            .unwrap()
            .starts_with("SUSPENDED: dmm_y (dmm-34401a on "),
        "{fault}"
    );
    assert!(
        fault["title"]
            .as_str()
            .unwrap()
            .starts_with("SUSPENDED: dmm_y"),
        "{fault}"
    );
    assert_no_console_problems(&shown);
}

/// Issue 38 (2): each stop's approach live. A run on a bench that settles, watched from the
/// run view while it runs: for each stop the page draws each channel's readings since the turn
/// (at least 20 points) with the settling detector's fitted exponential, and its verdict's
/// settle time is the one `readings.csv` records for that stop; the Bench view shows voltages
/// during the run (the engine's own readings: nothing reads the meters twice).
#[test]
fn each_stops_approach_is_drawn_live_with_its_fit_and_the_settle_time_readings_csv_records() {
    let dir = tempfile::tempdir().unwrap();
    // A slower clock than the other tests' (0.0005): a stop lasts about half a wall second,
    // long enough for the page to draw it several times.
    let time_scale = 0.003;
    let lab = Lab::start_adaptive_at(dir.path(), time_scale);
    let started = lab.json(&["run", "start", "--unit", "APPROACH-1", "--solver", SOLVER]);
    let id = started["id"].as_str().unwrap().to_string();
    let (web_url, run_id) = (lab.web_url.clone(), id.clone());
    let shown = std::thread::scope(|scope| {
        let page = scope.spawn(move || {
            let screenshots = std::env::var("TRICAL_SCREENSHOTS").unwrap_or_default();
            let mut env = vec![
                ("CONSOLE_URL", web_url.as_str()),
                ("RUN_ID", run_id.as_str()),
            ];
            if !screenshots.is_empty() {
                env.push(("SCREENSHOTS", screenshots.as_str()));
            }
            run_script("approach.mjs", &env)
        });
        // The mountings are accepted from the terminal; the page only watches.
        let watched = lab.ok(&["watch", &id, "--yes", "--plain"]);
        assert!(
            watched.contains(&format!("run {id} is completed")),
            "{watched}"
        );
        page.join().expect("the browser script")
    });
    assert_no_console_problems(&shown);
    let csv = std::fs::read(dir.path().join("data/runs").join(&id).join("readings.csv")).unwrap();
    let recorded = trical_readings::parse(csv.as_slice()).unwrap().readings;
    assert_eq!(recorded.len(), 54);
    let stops = shown["stops"].as_object().unwrap();
    let mut judged = 0;
    let mut drawn_in_full = 0;
    for reading in &recorded {
        let key = format!(
            "{}/{}/{}/",
            reading.mounting, reading.pass, reading.position
        );
        let Some(stop) = stops.get(&key) else {
            continue;
        };
        let points: Vec<u64> = stop["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_u64().unwrap())
            .collect();
        let fitted = stop["fitted"].as_array().unwrap();
        if points.iter().all(|n| *n >= 20) && fitted.iter().all(|f| f.as_bool() == Some(true)) {
            drawn_in_full += 1;
        }
        let Some(settle_s) = stop["settleS"].as_f64() else {
            continue;
        };
        judged += 1;
        let settling = reading.settling.as_ref().expect("an adaptive stop");
        assert_eq!(settle_s, settling.settle_s, "{key}: {stop}");
        assert_eq!(stop["settled"].as_bool(), Some(settling.settled), "{key}");
        // Said in the bench's own seconds.
        let verdict = stop["verdict"].as_str().unwrap();
        let shown_s: f64 = verdict
            .strip_prefix("settled in ")
            .and_then(|rest| rest.split(" s").next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{key}: no settle time in {verdict:?}"));
        assert!(
            (shown_s / (settling.settle_s / time_scale) - 1.0).abs() < 5e-3,
            "{key}: {verdict} against {} wall s",
            settling.settle_s
        );
    }
    println!("verdicts seen for {judged} of 54 stops, {drawn_in_full} drawn in full");
    // A stop that ends within a redraw of the next one's start may be drawn only part way;
    // most are seen to the end.
    assert!(judged >= 40, "{judged} of 54 stops' verdicts seen: {shown}");
    assert!(
        drawn_in_full >= 40,
        "{drawn_in_full} of 54 stops drawn with >= 20 points and the fit on every channel: {shown}"
    );
    let voltages = shown["benchVoltages"].as_array().unwrap();
    let with_volts = voltages
        .iter()
        .filter(|v| v.as_str().is_some_and(|t| t.matches(" V").count() == 3))
        .count();
    assert!(
        with_volts * 2 >= voltages.len() && with_volts >= 10,
        "the Bench view during the run: {with_volts} of {} samples with three voltages",
        voltages.len()
    );
}

/// Issue 38 (3), in the browser: the pass check's question answered from the attention bar of
/// the Bench view. A bench that settles; after the run's 12th stop the simulator bumps the next
/// stop's y by 20 uV; the bar then offers "Measure again" and "Keep it" with a reason field,
/// refuses Keep without a reason (the prompt stays open), and Keep with the reason typed closes
/// it: the run completes with the first reading kept (no `remeasured.csv`) and the operator's
/// reason in its events.
#[test]
fn a_stop_the_pass_check_names_is_kept_from_the_attention_bar_with_the_reason_typed() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_adaptive_at(dir.path(), 0.0005);
    let ready = dir.path().join("page-ready");
    let reason = "fixture re-seated, reading kept";
    let (url, ready_s) = (lab.web_url.clone(), ready.display().to_string());
    let page = std::thread::spawn(move || {
        run_script(
            "remeasure.mjs",
            &[
                ("CONSOLE_URL", url.as_str()),
                ("READY_FILE", ready_s.as_str()),
                ("REASON", reason),
            ],
        )
    });
    wait_for_file(&ready, Duration::from_secs(60), "the page never opened");
    let started = lab.json(&["run", "start", "--unit", "BUMP-1", "--solver", SOLVER]);
    let id = started["id"].as_str().unwrap().to_string();
    wait_for_stops(&lab, &id, 12, Duration::from_secs(120));
    lab.sim()
        .inject(trical_sim::Fault::Bump {
            channel: 1,
            volts: 20e-6,
        })
        .unwrap();
    let shown = page.join().unwrap();
    let done = lab.wait_for(&id, "completed");
    assert_eq!(done["stopsDone"], 54);
    let asked = &shown["asked"];
    assert_eq!(asked["accept"], "Measure again", "{asked}");
    assert_eq!(asked["cancel"], "Keep it", "{asked}");
    assert_eq!(asked["reasonShown"], true, "{asked}");
    assert_eq!(
        asked["title"], "Waiting: measure a stop again? - trical",
        "{asked}"
    );
    assert!(
        asked["text"]
            .as_str()
            .unwrap()
            .contains("standard errors off its pass on channel y"),
        "{asked}"
    );
    let refused = &shown["refused"];
    assert_eq!(refused["id"], asked["id"], "still open: {refused}");
    assert!(
        refused["text"]
            .as_str()
            .unwrap()
            .ends_with("(keeping the stop needs a reason)"),
        "{refused}"
    );
    let run_dir = dir.path().join("data/runs").join(&id);
    assert!(
        !run_dir.join("remeasured.csv").exists(),
        "kept, not measured again"
    );
    let events = std::fs::read_to_string(run_dir.join("events.jsonl")).unwrap();
    let kept: Vec<&str> = events
        .lines()
        .filter(|l| l.contains("Kept after the pass check: "))
        .collect();
    assert_eq!(kept.len(), 1, "{events}");
    assert!(kept[0].contains(reason), "{}", kept[0]);
    assert_no_console_problems(&shown);
}
