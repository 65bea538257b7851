//! The operator's commands end to end: the `trical` binary against a daemon serving gRPC on a
//! loopback port over its simulated bench (real ptys).

mod common;

use std::time::{Duration, Instant};

use common::{state_name, trical, Lab, U0_V};

#[test]
fn bench_shows_every_instrument_connected() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    // The daemon opens every instrument in the background as it starts: within seconds each
    // is connected, with its identity, before any run or bench stream asked for it.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let info = loop {
        let info = lab.json(&["bench"]);
        let all = info["instruments"]
            .as_array()
            .unwrap()
            .iter()
            .all(|i| i["connected"] == true);
        if all || std::time::Instant::now() > deadline {
            break info;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    for instrument in info["instruments"].as_array().unwrap() {
        assert_eq!(instrument["connected"], true, "{instrument}");
        assert!(
            !instrument["identity"]
                .as_str()
                .unwrap_or_default()
                .is_empty(),
            "{instrument}"
        );
    }
    assert_eq!(info["standKind"], "manual");
    assert!((info["gMps2"].as_f64().unwrap() - 9.80665).abs() < 1e-9);
    let roles: Vec<&str> = info["instruments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["role"].as_str().unwrap())
        .collect();
    assert_eq!(roles.len(), 4, "{info}");
    for role in ["dmm_x", "dmm_y", "dmm_z", "readout"] {
        assert!(roles.contains(&role), "{role} missing: {info}");
    }
    let text = lab.ok(&["bench"]);
    assert!(
        text.contains("manual stand") && text.contains("idle"),
        "{text}"
    );
    assert!(text.contains("dmm-34401a"), "{text}");
}

#[test]
fn a_calibration_started_watched_solved_exported_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let id = lab.calibrate("SN-100", "least-squares");

    let runs = lab.json(&["runs", "--unit", "SN-100"]);
    let run = &runs["runs"].as_array().unwrap()[0];
    assert_eq!(run["id"], id.as_str());
    assert_eq!(state_name(run), "completed");
    assert_eq!(run["stopsDone"], 54);

    // The passport: the coefficients with uncertainties and the verdict.
    let passport = lab.ok(&["result", &id]);
    assert!(
        passport.contains("SN-100") && passport.contains("PASS"),
        "{passport}"
    );
    let report = lab.json(&["result", &id]);
    assert_eq!(report["solver"], "least-squares");
    let u0 = report["coefficients"]["u0_v"].as_array().unwrap();
    for (got, want) in u0.iter().zip(U0_V) {
        assert!((got.as_f64().unwrap() - want).abs() < 3e-5, "{u0:?}");
    }
    assert!(report["std"]["u0_v"][0].as_f64().unwrap() > 0.0);

    // Recomputed with the closed form: the same data, and its GUM uncertainty too (the
    // bench's tolerances propagated through the seed's formulas).
    let resolved = lab.json(&["resolve", &id, "--solver", "closed-form"]);
    assert_eq!(resolved["solver"], "closed-form");
    let u_kxy = resolved["std"]["k_v_per_g"][0][1].as_f64().unwrap();
    let budget = &resolved["uncertainty"]["budget"][4];
    assert_eq!(budget["name"], "Kxy");
    assert_eq!(budget["standard_uncertainty"].as_f64().unwrap(), u_kxy);
    // The closed form ignores the bracket: alpha3 (90") dominates its cross terms.
    assert_eq!(budget["contributions"][0]["source"], "bracket", "{budget}");
    assert!((1e-4..1e-3).contains(&u_kxy), "{u_kxy}");
    let d = resolved["coefficients"]["u0_v"][0].as_f64().unwrap()
        - report["coefficients"]["u0_v"][0].as_f64().unwrap();
    assert!(
        d.abs() < 1e-5,
        "closed form and least squares differ by {d}"
    );

    // The export is the journal's file, byte for byte.
    let exported = lab.trical().args(["export", &id]).output().unwrap();
    assert!(exported.status.success());
    let journal =
        std::fs::read(dir.path().join("data/runs").join(&id).join("readings.csv")).unwrap();
    assert_eq!(exported.stdout, journal);

    // The daemon keeps the certificate with the run, rewritten by the resolve.
    let stored =
        std::fs::read_to_string(dir.path().join("data/runs").join(&id).join("passport.txt"))
            .unwrap();
    assert!(
        stored.contains("SN-100") && stored.contains("closed-form"),
        "{stored}"
    );
    assert!(dir
        .path()
        .join("data/runs")
        .join(&id)
        .join("report.html")
        .exists());

    // The certificate and the passport files.
    let out = dir.path().join("cert");
    let written = lab.json(&["report", &id, "--out", out.to_str().unwrap()]);
    assert_eq!(written["pass"], true);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("SN-100") && html.contains("<svg"));
    let text = std::fs::read_to_string(out.join("passport.txt")).unwrap();
    assert!(
        text.contains("closed-form"),
        "the report follows the resolved result: {text}"
    );
    // The client's certificate is the daemon's: a DRAFT with the daemon's certificate id.
    assert_eq!(written["draft"], true);
    let certificate_id = written["certificate_id"].as_str().unwrap().to_string();
    assert_eq!(certificate_id, format!("TRICAL-{id}"));
    assert!(html.contains("id=\"draft\""));

    // Approved from the command line: the certificate names the approver, and the DCC the
    // client writes validates and says so.
    let approved = lab.json(&["approve", &id, "--by", "I. Petrenko"]);
    assert_eq!(approved["certificate_id"], certificate_id.as_str());
    assert_eq!(approved["approved_by"], "I. Petrenko");
    let twice = lab
        .trical()
        .args(["approve", &id, "--by", "X"])
        .output()
        .unwrap();
    assert!(!twice.status.success());
    assert!(
        String::from_utf8_lossy(&twice.stderr).contains("approved already"),
        "{}",
        String::from_utf8_lossy(&twice.stderr)
    );
    let dcc = dir.path().join("approved.xml");
    let written = lab.json(&[
        "report",
        &id,
        "--out",
        out.to_str().unwrap(),
        "--dcc",
        dcc.to_str().unwrap(),
    ]);
    assert_eq!(written["draft"], false);
    trical_testkit::dcc::validate_dcc(&dcc);
    assert_eq!(
        trical_testkit::dcc::xpath(
            &dcc,
            "string(//*[local-name()='respPerson'][*[local-name()='mainSigner']='true']//*[local-name()='content'])"
        ),
        "I. Petrenko"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!html.contains("id=\"draft\"") && html.contains("I. Petrenko at "));
}

#[test]
fn prompts_are_answered_through_respond() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let started = lab.json(&["run", "start", "--unit", "SN-200"]);
    let id = started["id"].as_str().unwrap().to_string();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut answered = Vec::new();
    loop {
        let runs = lab.json(&["runs", "--unit", "SN-200"]);
        let run = &runs["runs"][0];
        match state_name(run) {
            "completed" => break,
            "awaiting_operator" if run["prompt"]["kind"] != "turn" => {
                let prompt = run["prompt"]["promptId"].as_str().unwrap().to_string();
                if !answered.contains(&prompt) {
                    let out = lab.ok(&["respond", &id, "--note", "mounted by the test"]);
                    assert!(out.contains(&format!("answered prompt {prompt}")), "{out}");
                    answered.push(prompt);
                }
            }
            "failed" | "aborted" => panic!("run ended {run}"),
            _ => {}
        }
        assert!(Instant::now() < deadline, "run never completed: {run}");
        std::thread::sleep(Duration::from_millis(10));
    }
    // One mounting prompt each for M1 and M2.
    assert_eq!(answered.len(), 2, "{answered:?}");
    // No prompt is left: respond says so with the conflict code.
    let out = lab.trical().args(["respond", &id]).output().unwrap();
    assert_eq!(out.status.code(), Some(10));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no open prompt"));
}

#[test]
fn pause_resume_and_abort_and_the_exit_code_of_an_aborted_run() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let started = lab.json(&["run", "start", "--unit", "SN-300"]);
    let id = started["id"].as_str().unwrap().to_string();
    lab.wait_for(&id, "awaiting_operator");
    lab.ok(&["respond", &id]);
    let deadline = Instant::now() + Duration::from_secs(30);
    while lab.json(&["runs"])["runs"][0]["stopsDone"]
        .as_u64()
        .unwrap_or(0)
        < 3
    {
        assert!(Instant::now() < deadline, "no stops recorded");
        std::thread::sleep(Duration::from_millis(10));
    }
    let paused = lab.json(&["pause", &id, "--immediate"]);
    assert_eq!(paused["id"], id.as_str());
    let run = lab.wait_for(&id, "paused");
    let done = run["stopsDone"].as_u64().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let still = lab.wait_for(&id, "paused");
    assert_eq!(
        still["stopsDone"].as_u64().unwrap(),
        done,
        "a paused run takes no stops"
    );

    lab.ok(&["resume", &id]);
    // A second run cannot start while this one is active.
    let out = lab
        .trical()
        .args(["run", "start", "--unit", "SN-301"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(10), "{out:?}");

    let aborted = lab.ok(&["abort", &id, "--reason", "test"]);
    assert!(aborted.contains("aborted"), "{aborted}");
    lab.wait_for(&id, "aborted");
    let out = lab
        .trical()
        .args(["watch", &id, "--plain"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(9), "an aborted run's watch exits 9");
    assert!(String::from_utf8_lossy(&out.stdout).contains("aborted"));
}

#[test]
fn exit_codes_and_what_to_do_next() {
    // Nobody listens on port 1.
    let out = trical()
        .args(["runs", "--addr", "127.0.0.1:1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(6));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("is tricald running"), "{stderr}");

    let dir = tempfile::tempdir().unwrap();
    let tokens = "[[server.tokens]]\ntoken = \"op-secret\"\nrole = \"operator\"\n\
                  [[server.tokens]]\ntoken = \"view-secret\"\nrole = \"viewer\"\n";
    let lab = Lab::start(dir.path(), tokens);
    let code = |args: &[&str], token: Option<&str>| {
        let mut command = lab.trical();
        if let Some(t) = token {
            command.env("TRICAL_TOKEN", t);
        }
        let out = command.args(args).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (status, stderr) = code(&["runs"], None);
    assert_eq!(status, Some(7), "{stderr}");
    assert!(stderr.contains("--token"), "{stderr}");
    assert_eq!(code(&["runs"], Some("wrong")).0, Some(7));
    assert_eq!(code(&["runs"], Some("view-secret")).0, Some(0));
    let (status, stderr) = code(&["run", "start", "--unit", "X"], Some("view-secret"));
    assert_eq!(status, Some(7), "a viewer cannot start runs: {stderr}");
    let (status, stderr) = code(&["result", "no-such-run"], Some("view-secret"));
    assert_eq!(status, Some(8), "{stderr}");
    let (status, stderr) = code(
        &["run", "start", "--unit", "X", "--plan", "M1:0,90"],
        Some("op-secret"),
    );
    assert_eq!(
        status,
        Some(3),
        "an unobservable plan is bad input: {stderr}"
    );
    assert!(stderr.contains("plan"), "{stderr}");
}

#[test]
fn history_flags_a_change_beyond_the_combined_uncertainty() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let first = lab.calibrate("SN-400", "least-squares");
    let second = lab.calibrate("SN-400", "least-squares");
    lab.stop();
    // The block's X offset shifts by 2 mV before the third calibration.
    let shift_v = 0.002;
    let shifted = [U0_V[0] + shift_v, U0_V[1], U0_V[2]];
    let lab = Lab::start_with_block(dir.path(), "", shifted);
    let third = lab.calibrate("SN-400", "least-squares");

    let history = lab.json(&["history", "--unit", "SN-400"]);
    let ids: Vec<&str> = history["calibrations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["run_id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, [first.as_str(), second.as_str(), third.as_str()]);
    let changes = history["changes"].as_array().unwrap();
    assert_eq!(changes.len(), 24);
    let u0x = |from: &str| {
        changes
            .iter()
            .find(|c| c["coefficient"] == "U0x" && c["from_run"] == from)
            .unwrap()
    };
    let steady = u0x(&first);
    let u = steady["expanded_uncertainty"].as_f64().unwrap();
    assert!(u > 0.0 && u < 1e-4, "{steady}");
    assert!(
        steady["delta"].as_f64().unwrap().abs() < 5.0 * u,
        "{steady}"
    );
    let jump = u0x(&second);
    assert_eq!(jump["significant"], true, "{jump}");
    assert!(
        (jump["delta"].as_f64().unwrap() - shift_v).abs() < 1e-4,
        "{jump}"
    );
    let text = lab.ok(&["history", "--unit", "SN-400"]);
    assert!(text.contains("* U0x"), "{text}");
}

#[test]
fn a_temperature_run_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start_with_chamber(dir.path());
    let started = lab.ok(&[
        "run",
        "start",
        "--unit",
        "SN-500",
        "--solver",
        "least-squares",
        "--set-points",
        "-5,35",
        "--order",
        "temperature-major",
    ]);
    assert!(
        started.contains("at -5, 35 C (temperature-major); estimated duration"),
        "{started}"
    );
    let id = started.split_whitespace().nth(2).unwrap().to_string();
    let watched = lab.ok(&["watch", &id, "--yes", "--plain"]);
    assert!(
        watched.contains(&format!("run {id} is completed")),
        "{watched}"
    );
    assert!(watched.contains("chamber: soaked at -5 C"), "{watched}");
    assert!(
        watched.contains("at 35 C"),
        "stops show their set point: {watched}"
    );
    let runs = lab.json(&["runs", "--unit", "SN-500"]);
    assert_eq!(runs["runs"][0]["stopsDone"], 108);
    assert_eq!(runs["runs"][0]["order"], "temperature-major");
    // The passport has the temperature section and the range of validity.
    let passport = lab.ok(&["result", &id]);
    assert!(passport.contains("Temperature calibration"), "{passport}");
    assert!(
        passport.contains("outside this range the model is not to be used"),
        "{passport}"
    );
    let bench = lab.json(&["bench"]);
    let roles: Vec<&str> = bench["instruments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["role"].as_str().unwrap())
        .collect();
    assert!(roles.contains(&"chamber"), "{bench}");
    // Never an empty identity cell: the F4's protocol, as the driver speaks it, has none.
    let chamber = bench["instruments"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["role"] == "chamber")
        .unwrap();
    assert_eq!(
        chamber["identity"],
        "no identity command (chamber-watlow-f4)"
    );
}

/// grpcurl, the reference command-line client of gRPC (installed by
/// `scripts/install-test-deps.sh` with `go install`): `$TRICAL_GRPCURL`, else on the PATH,
/// else in Go's bin directory.
fn grpcurl() -> std::path::PathBuf {
    if let Some(path) = std::env::var_os("TRICAL_GRPCURL") {
        return path.into();
    }
    let on_path = std::env::var_os("PATH")
        .map(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join("grpcurl"))
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    let go_bin =
        std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join("go/bin/grpcurl"));
    on_path
        .into_iter()
        .chain(go_bin)
        .find(|p| p.is_file())
        .expect("grpcurl is installed: run scripts/install-test-deps.sh")
}

/// Runs grpcurl on `method` with the request `data` (JSON) against the lab's daemon (server
/// reflection supplies the schema) and parses the JSON objects it prints.
fn grpcurl_call(lab: &Lab, method: &str, data: &str) -> Vec<serde_json::Value> {
    let out = std::process::Command::new(grpcurl())
        .args(["-plaintext", "-d", data, &lab.addr, method])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "grpcurl {method} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::Deserializer::from_slice(&out.stdout)
        .into_iter::<serde_json::Value>()
        .map(Result::unwrap)
        .collect()
}

#[test]
fn json_output_is_what_grpcurl_prints_field_for_field() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let id = lab.calibrate("SN-600", "least-squares");

    // Every event of the run, replayed from the start by both clients.
    let ours: Vec<serde_json::Value> = lab
        .ok(&["watch", &id, "--json"])
        .lines()
        .map(|line| serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}")))
        .collect();
    let theirs = grpcurl_call(
        &lab,
        "trical.v1.Bench/WatchRun",
        &format!(r#"{{"runId": "{id}"}}"#),
    );
    assert!(
        ours.len() > 54,
        "a stop each at least: {} events",
        ours.len()
    );
    assert_eq!(ours.len(), theirs.len());
    for (a, b) in ours.iter().zip(&theirs) {
        assert_eq!(a, b, "trical watch --json vs grpcurl");
    }
    // What the canonical mapping means, seen in the objects themselves.
    assert_eq!(ours[0]["seq"], "1", "uint64 as a string");
    assert_eq!(ours[0]["runId"], id.as_str());
    assert!(ours
        .iter()
        .any(|e| e["stateChanged"] == "RUN_STATE_COMPLETED"));
    assert!(ours
        .iter()
        .any(|e| e["stopRecorded"]["stop"]["mounting"].is_string()));

    // The run list: one ListRunsResponse, as grpcurl prints the unpaged call.
    let runs = lab.json(&["runs", "--unit", "SN-600"]);
    let listed = grpcurl_call(
        &lab,
        "trical.v1.Bench/ListRuns",
        r#"{"unitSerial": "SN-600"}"#,
    );
    assert_eq!(listed.len(), 1);
    assert_eq!(runs, listed[0]);
    assert_eq!(runs["runs"][0]["state"], "RUN_STATE_COMPLETED");
    assert_eq!(runs["runs"][0]["stopsDone"], 54);

    // The bench: GetBench as grpcurl prints it (the data disk's free bytes, a live reading
    // that other writers change between the two calls, compared apart).
    let mut bench = lab.json(&["bench"]);
    let mut got = grpcurl_call(&lab, "trical.v1.Bench/GetBench", "{}");
    assert_eq!(got.len(), 1);
    let free = |v: &mut serde_json::Value| -> u64 {
        let text = v
            .as_object_mut()
            .unwrap()
            .remove("dataDiskFreeBytes")
            .expect("the data disk's free bytes");
        text.as_str()
            .expect("a 64-bit integer as a string")
            .parse()
            .unwrap()
    };
    let (ours, theirs) = (free(&mut bench), free(&mut got[0]));
    assert!(ours > 0 && theirs > 0);
    assert!(ours.abs_diff(theirs) < 1 << 30, "{ours} vs {theirs}");
    assert_eq!(vec![bench], got);
}

#[test]
fn compare_gives_each_coefficients_en_from_the_daemon_and_from_the_dcc_files() {
    let dir = tempfile::tempdir().unwrap();
    let lab = Lab::start(dir.path(), "");
    let first = lab.calibrate("SN-410", "least-squares");
    let second = lab.calibrate("SN-410", "least-squares");
    let compared = lab.json(&["compare", "--unit", "SN-410"]);
    assert_eq!(compared["a"]["run"]["id"], second.as_str(), "{compared}");
    assert_eq!(compared["b"]["run"]["id"], first.as_str());
    assert!(
        compared["chosen"]
            .as_str()
            .unwrap()
            .starts_with("the two newest calibrations"),
        "{compared}"
    );
    // The formula, from the two runs' own result.json (not the index the daemon compared
    // from): on one bench every source but repeatability is common to both results.
    let result = |id: &str| -> serde_json::Value {
        let path = dir.path().join("data/runs").join(id).join("result.json");
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    };
    let (ra, rb) = (result(&second), result(&first));
    let coefficients = compared["coefficients"].as_array().unwrap();
    assert_eq!(coefficients.len(), 12);
    for (i, c) in coefficients.iter().enumerate() {
        let (ba, bb) = (
            &ra["uncertainty"]["budget"][i],
            &rb["uncertainty"]["budget"][i],
        );
        assert_eq!(c["name"], ba["name"]);
        let f = |b: &serde_json::Value, k: &str| b[k].as_f64().unwrap();
        let common: f64 = ba["contributions"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|x| x["source"] != "repeatability")
            .map(|x| {
                let other = bb["contributions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|y| y["source"] == x["source"])
                    .map_or(0.0, |y| f(y, "standard_uncertainty"));
                f(x, "standard_uncertainty") * other
            })
            .sum();
        let value = |r: &serde_json::Value| {
            let k = &r["coefficients"];
            if i < 3 {
                k["u0_v"][i].as_f64().unwrap()
            } else {
                k["k_v_per_g"][(i - 3) / 3][(i - 3) % 3].as_f64().unwrap()
            }
        };
        let (ua, ub) = (f(ba, "expanded_uncertainty"), f(bb, "expanded_uncertainty"));
        let formula = (value(&ra) - value(&rb))
            / (ua * ua + ub * ub
                - 2.0 * f(ba, "coverage_factor") * f(bb, "coverage_factor") * common)
                .sqrt();
        let en = c["en"].as_f64().unwrap_or(0.0);
        assert!(
            (en - formula).abs() <= 1e-12 * formula.abs().max(1.0),
            "{}: En {en} vs the formula {formula}",
            c["name"]
        );
        let shared: Vec<&str> = c["shared"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap())
            .collect();
        assert!(
            shared
                .iter()
                .any(|s| s.contains("the stand of bench local")),
            "{shared:?}"
        );
    }
    // The same numbers from the two runs' DCC files alone: D-SI states K per m/s^2, and the
    // way back to V/g may move U by an ulp, which the denominator's cancellation (on one bench
    // nearly all of U is shared: U ~ 4e-4, the denominator ~ 7e-7) magnifies to ~1e-10.
    let dcc = |id: &str| {
        dir.path()
            .join("data/runs")
            .join(id)
            .join("dcc.xml")
            .to_str()
            .unwrap()
            .to_string()
    };
    let files = lab.json(&["compare", &dcc(&second), &dcc(&first)]);
    for (c, f) in coefficients
        .iter()
        .zip(files["coefficients"].as_array().unwrap())
    {
        let (a, b) = (
            c["en"].as_f64().unwrap_or(0.0),
            f["en"].as_f64().unwrap_or(0.0),
        );
        assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "{c} vs {f}");
        assert_eq!(c["shared"], f["shared"]);
    }
    let text = lab.ok(&["compare", "--unit", "SN-410"]);
    assert!(text.contains("En") && text.contains("Kxx"), "{text}");
    assert!(text.contains("the stand of bench local"), "{text}");
}

#[test]
fn a_check_standards_step_of_3_u_is_charted_and_named_on_the_next_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "[lab]\ncheck_standards = [\"REF-01\"]\n";
    let lab = Lab::start(dir.path(), extra);
    let mut runs: Vec<String> = (0..6)
        .map(|_| lab.calibrate("REF-01", "least-squares"))
        .collect();
    // U0x's expanded uncertainty, as the first calibration states it.
    let history = lab.json(&["history", "--unit", "REF-01"]);
    assert_eq!(history["check_standard"], true);
    let u0x = &history["charts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["coefficient"] == "U0x")
        .unwrap()["points"][1];
    let action_limit = u0x["limit"].as_f64().unwrap();
    assert!(action_limit > 0.0, "{u0x}");
    lab.stop();
    // The standard's X offset steps by 3 U (U of one calibration: the action limit of a
    // difference of two equal U is sqrt(2) U) before the 7th calibration.
    let step_v = 3.0 * action_limit / 2f64.sqrt();
    let shifted = [U0_V[0] + step_v, U0_V[1], U0_V[2]];
    let lab = Lab::start_with_block(dir.path(), extra, shifted);
    runs.extend((0..4).map(|_| lab.calibrate("REF-01", "least-squares")));
    let history = lab.json(&["history", "--unit", "REF-01"]);
    let chart = history["charts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["coefficient"] == "U0x" && c["bench_id"] == "local")
        .unwrap();
    let points = chart["points"].as_array().unwrap();
    assert_eq!(points.len(), 10);
    assert_eq!(chart["runs"][6], runs[6].as_str());
    for (i, p) in points.iter().enumerate().skip(6) {
        assert!(
            p["out_of_control"].is_string(),
            "calibration {}: the 3 U step is not marked: {p}",
            i + 1
        );
    }
    // The next certificate of the bench (the 8th calibration's) names the 7th's point.
    let html = std::fs::read_to_string(
        dir.path()
            .join("data/runs")
            .join(&runs[7])
            .join("report.html"),
    )
    .unwrap();
    assert!(
        html.contains("check standard REF-01 was out of control")
            && html.contains(&format!("run {}", runs[6])),
        "the 8th certificate does not name the out-of-control point"
    );
    let text = lab.ok(&["history", "--unit", "REF-01"]);
    assert!(text.contains(&format!("run {}", runs[6])), "{text}");
    // The charts as SVG.
    let svg_path = dir.path().join("ref-01.svg");
    lab.ok(&[
        "history",
        "--unit",
        "REF-01",
        "--chart",
        svg_path.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("U0x on bench local"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    // Not a check standard: no chart to write.
    let other = lab.calibrate("SN-1", "least-squares");
    assert!(!other.is_empty());
    let refused = lab
        .trical()
        .args([
            "history",
            "--unit",
            "SN-1",
            "--chart",
            svg_path.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("not a check standard"));
}
