//! `trical solve` and `trical budget` end to end: the real binary on real files.

use std::path::PathBuf;

use assert_cmd::Command;
use predicates::prelude::*;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn trical() -> Command {
    Command::cargo_bin("trical").unwrap()
}

fn truth(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(repo().join(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn solve_json_has_the_documented_keys_and_the_truth() {
    let out = trical()
        .args(["solve", "--json", "--solver", "least-squares", "--input"])
        .arg(repo().join("tests/vectors/standard-perfect.csv"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["solver"], "least-squares");
    assert_eq!(json["g_mps2"], 9.80665);
    let t = truth("tests/vectors/standard-perfect.truth.json");
    for i in 0..3 {
        let got = json["coefficients"]["u0_v"][i].as_f64().unwrap();
        assert!((got - t["u0_v"][i].as_f64().unwrap()).abs() < 1e-9);
        for j in 0..3 {
            let got = json["coefficients"]["k_v_per_g"][i][j].as_f64().unwrap();
            assert!(
                (got - t["k_v_per_g"][i][j].as_f64().unwrap()).abs() < 1e-9,
                "K{i}{j}"
            );
        }
    }
    assert!(json["std"]["k_v_per_g"][0][0].as_f64().unwrap() >= 0.0);
    assert!(json["residual_rms_v"].as_f64().unwrap() < 1e-9);
    assert_eq!(json["outliers"], serde_json::json!([]));
    assert!(json["mounting_rotation_arcsec"].is_null());
    assert!(json["shaft_tilt_arcsec"].is_null());
}

#[test]
fn solve_mounting_aware_reports_the_bench_errors() {
    let out = trical()
        .args([
            "solve",
            "--json",
            "--latitude",
            "50.45",
            "--height",
            "180",
            "--input",
        ])
        .arg(repo().join("tests/vectors/extended-bench-errors.csv"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        json["solver"], "mounting-aware",
        "auto picks mounting-aware with M3"
    );
    assert!((json["g_mps2"].as_f64().unwrap() - 9.8104).abs() < 1e-3);
    assert!((json["shaft_tilt_arcsec"].as_f64().unwrap() - 2.792).abs() < 0.01);
    assert_eq!(
        json["mounting_rotation_arcsec"].as_object().unwrap().len(),
        3
    );
    assert!(json["gravity_check"]["worst_deviation_g"].as_f64().unwrap() < 1e-8);
}

#[test]
fn solve_table_is_readable() {
    trical()
        .args(["solve", "--input"])
        .arg(repo().join("config/examples/standard-plan.csv"))
        .assert()
        .success()
        .stdout(predicate::str::contains("Kxx"))
        .stdout(predicate::str::contains(
            "Non-orthogonality angles (arc-seconds)",
        ))
        .stdout(predicate::str::contains("Drift per pass"))
        .stdout(predicate::str::contains("PASS"));
}

#[test]
fn solve_flags_and_excludes_an_outlier_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("config/examples/extended-plan.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    // Line 12 (data row 11): push uy by 2 mV.
    let mut cells: Vec<String> = lines[11].split(',').map(str::to_string).collect();
    let uy: f64 = cells[6].parse().unwrap();
    cells[6] = (uy + 2e-3).to_string();
    lines[11] = cells.join(",");
    let path = dir.path().join("outlier.csv");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let out = trical()
        .args(["solve", "--json", "--exclude-outliers", "--input"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["outliers"], serde_json::json!([11]));
    assert_eq!(json["outlier_lines"], serde_json::json!([12]));
    assert_eq!(json["excluded"], serde_json::json!([11]));
}

/// Writes `content` to a temporary file and runs `trical solve` on it.
fn solve_text(content: &str) -> assert_cmd::assert::Assert {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("readings.csv");
    std::fs::write(&path, content).unwrap();
    let assert = trical().args(["solve", "--input"]).arg(&path).assert();
    drop(dir);
    assert
}

const HEADER: &str = "mounting,pass,position,phi_set_deg,phi_read_deg,ux_v,uy_v,uz_v,ux_std_v,uy_std_v,uz_std_v,n_samples,temperature_c,time_utc\n";

#[test]
fn bad_input_gets_a_clear_error_and_exit_code() {
    solve_text("")
        .code(3)
        .stderr(predicate::str::contains("empty"));
    solve_text("mounting,pass,position,phi_set_deg,ux_v,uy_v\nM1,1,1,0,1,2\n")
        .code(3)
        .stderr(predicate::str::contains("missing column \"uz_v\""));
    solve_text("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v,volts\nM1,1,1,0,1,2,3,4\n")
        .code(3)
        .stderr(predicate::str::contains("unknown column \"volts\""));
    solve_text(&format!("{HEADER}M1,1,1,0,,0.07,zero,1.4,,,,20,20,\n"))
        .code(3)
        .stderr(predicate::str::contains(
            "line 2, column uy_v: \"zero\" is not a number",
        ));
    solve_text(&format!("{HEADER}M5,1,1,0,,0.07,0.2,1.4,,,,20,20,\n"))
        .code(3)
        .stderr(predicate::str::contains(
            "column mounting: \"M5\" is not a mounting (M1, M2 or M3)",
        ));
    solve_text(&format!("{HEADER}M1,1,1,0,,0.07,NaN,1.4,,,,20,20,\n"))
        .code(3)
        .stderr(predicate::str::contains(
            "line 2, column uy_v: NaN is not a finite number",
        ));
    trical()
        .args(["solve", "--input", "/nonexistent/readings.csv"])
        .assert()
        .code(3)
        .stderr(predicate::str::contains(
            "cannot open /nonexistent/readings.csv",
        ));
}

#[test]
fn unobservable_and_incomplete_plans_say_what_is_missing() {
    let text = std::fs::read_to_string(repo().join("tests/vectors/standard-perfect.csv")).unwrap();
    let m1_only: String = text
        .lines()
        .filter(|l| !l.starts_with("M2"))
        .map(|l| format!("{l}\n"))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m1.csv");
    std::fs::write(&path, &m1_only).unwrap();
    trical()
        .args(["solve", "--solver", "least-squares", "--input"])
        .arg(&path)
        .assert()
        .code(4)
        .stderr(predicate::str::contains("cannot determine Kxy, Kyy, Kzy"));
    trical()
        .args(["solve", "--input"])
        .arg(&path)
        .assert()
        .code(4)
        .stderr(predicate::str::contains("missing: M2 position 1"));
    // A singular system: every row at the same attitude.
    let same: String = std::iter::once(HEADER.to_string())
        .chain((1..=6).map(|p| format!("M1,1,{p},0,,0.07,0.2,1.4,,,,20,20,\n")))
        .collect();
    std::fs::write(&path, same).unwrap();
    trical()
        .args(["solve", "--solver", "least-squares", "--input"])
        .arg(&path)
        .assert()
        .code(4)
        .stderr(predicate::str::contains("cannot determine"));
}

#[test]
fn budget_reproduces_the_seed_and_answers_the_inverse_question() {
    let out = trical()
        .args([
            "budget",
            "--plan",
            "standard",
            "--trials",
            "200",
            "--json",
            "--target-g",
            "3e-4",
            "--inverse-trials",
            "60",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["solver"], "closed-form");
    let median = json["monte_carlo"]["worst_gravity_error_g"]["median"]
        .as_f64()
        .unwrap();
    assert!((1e-4..4e-4).contains(&median), "{median}");
    // The bracket dominates the seed's result (method.md section 6).
    let kzy_std = &json["linearised_std_per_source"];
    assert!(
        kzy_std["alpha3"]["Kzy"].as_f64().unwrap()
            > 10.0 * kzy_std["noise"]["Kzy"].as_f64().unwrap()
    );
    let factor = json["inverse"]["all_together_factor"].as_f64().unwrap();
    assert!((0.5..4.0).contains(&factor), "{factor}");
    let alpha3_alone = json["inverse"]["per_source_factor"]["alpha3"]
        .as_f64()
        .unwrap();
    assert!(alpha3_alone > 0.5, "{alpha3_alone}");
}

#[test]
fn budget_refuses_bad_arguments() {
    trical()
        .args(["budget", "--alpha3=-5"])
        .assert()
        .code(3)
        .stderr(predicate::str::contains(
            "--alpha3 must be a finite number >= 0",
        ));
}

/// A sweep at -10, 20 and 50 C of a block whose U0x and Kxx change linearly and Kyy
/// quadratically with temperature: each temperature is solved and the models recover the
/// slopes within their uncertainty.
#[test]
fn solve_fits_temperature_models_to_a_sweep() {
    use rand::SeedableRng;
    use trical_solver::simulate::{typical_block, SimulatedTest};
    use trical_solver::{Coefficients, TestPlan};

    let (u0x_per_c, kxx_per_c, kyy_per_c2) = (2e-5, 5e-5, 3e-7);
    let base = typical_block();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut readings = Vec::new();
    for t in [-10.0, 20.0, 50.0] {
        let dt: f64 = t - 20.0;
        let mut u0 = base.u0_array();
        let mut k = base.k_rows();
        u0[0] += u0x_per_c * dt;
        k[0][0] += kxx_per_c * dt;
        k[1][1] += kyy_per_c2 * dt * dt;
        let test = SimulatedTest {
            noise_v: 2e-6,
            record_std: true,
            samples: 5,
            ..SimulatedTest::perfect(Coefficients::new(u0, k))
        };
        for mut r in test.readings(&TestPlan::standard(), &mut rng) {
            r.temperature_c = Some(t + 0.05);
            readings.push(r);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sweep.csv");
    trical_readings::write(std::fs::File::create(&path).unwrap(), &readings).unwrap();

    let out = trical()
        .args(["solve", "--json", "--solver", "least-squares", "--input"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["temperatures"].as_array().unwrap().len(), 3);
    let model = &json["thermal_model"];
    assert!((model["range_c"][0].as_f64().unwrap() + 9.95).abs() < 1e-9);
    // Each point's temperature is uncertain by the 0.1 C resolution's share (equal readings).
    for p in model["points"].as_array().unwrap() {
        let u = p["temperature_std_c"].as_f64().unwrap();
        assert!((u - 0.1 / 12f64.sqrt()).abs() < 1e-12, "{p}");
    }
    let coefficient = |name: &str| {
        model["models"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["name"] == name)
            .unwrap()
            .clone()
    };
    let within = |m: &serde_json::Value, k: usize, truth: f64| {
        let got = m["terms"][k].as_f64().unwrap();
        let std = m["terms_std"][k].as_f64().unwrap();
        assert!(
            (got - truth).abs() < 4.0 * std,
            "{}: term {k} {got} ± {std}, truth {truth}",
            m["name"]
        );
    };
    let u0x = coefficient("U0x");
    assert_eq!(u0x["degree"], 1, "{u0x}");
    within(&u0x, 1, u0x_per_c);
    let kxx = coefficient("Kxx");
    assert_eq!(kxx["degree"], 1, "{kxx}");
    within(&kxx, 1, kxx_per_c);
    let kyy = coefficient("Kyy");
    assert_eq!(kyy["degree"], 2, "the quadratic term is needed: {kyy}");
    // Three temperatures and a quadratic: exactly determined, which the model says.
    let warning = kyy["warnings"][0].as_str().unwrap();
    assert!(
        warning.contains("unchecked") && warning.contains("degree 2 needs 4 set points"),
        "{warning}"
    );
    let kyy_at_ref = kyy["terms"][0].as_f64().unwrap();
    assert!((kyy_at_ref - base.k_rows()[1][1]).abs() < 1e-5);

    // The table says the same, with the range of validity.
    let text = trical()
        .args(["solve", "--solver", "least-squares", "--input"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("3 temperatures") && text.contains("valid -9.95..50.05 C"),
        "{text}"
    );
}

/// `--tolerances FILE` (an `[uncertainty]` table) sets the type B budget: a bracket bound
/// stated as two sigma of a normal gives `u = bound / 2` (against the default's
/// `bound / sqrt 3`) and is named normal; a bad distribution is refused with the file and field.
#[test]
fn solve_takes_the_bench_tolerances_and_their_distributions_from_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let bracket_of = |tolerances: Option<&std::path::Path>| -> (f64, serde_json::Value) {
        let mut command = trical();
        command.args(["solve", "--json", "--solver", "least-squares", "--input"]);
        command.arg(repo().join("tests/vectors/standard-seed-bench.csv"));
        if let Some(path) = tolerances {
            command.arg("--tolerances").arg(path);
        }
        let out = command.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let kxy = &json["uncertainty"]["budget"][4];
        let bracket = kxy["contributions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["source"] == "bracket")
            .cloned()
            .unwrap();
        (bracket["standard_uncertainty"].as_f64().unwrap(), bracket)
    };
    let (default_u, default) = bracket_of(None);
    assert_eq!(default["distribution"], "rectangular");
    let path = dir.path().join("lab.toml");
    std::fs::write(
        &path,
        "[uncertainty]\nbracket_arcsec = 60.0\nbracket_distribution = { normal_k = 2.0 }\n",
    )
    .unwrap();
    let (normal_u, normal) = bracket_of(Some(&path));
    assert_eq!(normal["distribution"], "normal");
    // Kxy's bracket part scales with the bound's u: (60 / 2) / (90 / sqrt 3).
    let expected = 30.0 / (90.0 / 3f64.sqrt());
    assert!(
        (normal_u / default_u / expected - 1.0).abs() < 1e-6,
        "{normal_u:e} / {default_u:e}, expected ratio {expected}"
    );
    std::fs::write(
        &path,
        "[uncertainty]\nbracket_distribution = { normal_k = 0.5 }\n",
    )
    .unwrap();
    trical()
        .args(["solve", "--input"])
        .arg(repo().join("tests/vectors/standard-seed-bench.csv"))
        .arg("--tolerances")
        .arg(&path)
        .assert()
        .code(3)
        .stderr(predicate::str::contains(format!(
            "{}: [uncertainty] bracket_distribution = {{ normal_k = 0.5 }}: the bound must be at least one standard deviation",
            path.display()
        )));
}
