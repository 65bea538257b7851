//! A run's result: solving its journalled readings with an estimator, the stored `result.json`
//! (the solver's `SolutionReport` plus the run's id) and the API's `RunResult` made from it.

use trical_proto::v1 as pb;
use trical_solver::report::SolutionReport;
use trical_solver::{solve, Mounting, Reading, SolveOptions, SolverKind};

/// The estimator a plan uses when the client names none: the closed form for M1+M2, the
/// mounting-aware estimator when M3 is in the plan.
pub fn default_solver(mountings: &[Mounting]) -> SolverKind {
    if mountings.contains(&Mounting::M3) {
        SolverKind::MountingAware
    } else {
        SolverKind::ClosedForm
    }
}

/// Solves `readings` with `solver` (a `SolverKind` name) and returns `result.json`'s content.
pub fn solve_run(
    run_id: &str,
    readings: &[Reading],
    solver: &str,
    g_mps2: f64,
) -> Result<serde_json::Value, String> {
    let kind: SolverKind = solver.parse()?;
    let solution = solve(
        kind.estimator().as_ref(),
        readings,
        &SolveOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    let report = SolutionReport::new(&solution, readings, g_mps2).map_err(|e| e.to_string())?;
    let mut json = serde_json::to_value(&report).map_err(|e| e.to_string())?;
    json["run_id"] = serde_json::json!(run_id);
    Ok(json)
}

/// A check run's `result.json`: `|a|` of every reading by the checked calibration's
/// coefficients against the admissible band (method.md section 5).
pub fn check_run(
    run_id: &str,
    readings: &[Reading],
    source: &crate::engine::CheckSource,
    g_mps2: f64,
) -> Result<serde_json::Value, String> {
    let voltages: Vec<_> = readings.iter().map(Reading::voltages).collect();
    let check = trical_solver::gravity::gravity_check(
        &source.coefficients,
        &voltages,
        g_mps2,
        trical_solver::gravity::DEFAULT_G_ADMISSIBLE_G,
    )
    .map_err(|e| e.to_string())?;
    let c = &source.coefficients;
    Ok(serde_json::json!({
        "run_id": run_id,
        "kind": "check",
        "solver": "check",
        "coefficients_from_run": source.run_id,
        "coefficients": {"u0_v": c.u0_array(), "k_v_per_g": c.k_rows()},
        "std": null,
        "g_mps2": g_mps2,
        "gravity_check": check,
    }))
}

/// The coefficients of a stored result.
pub fn coefficients_of(json: &serde_json::Value) -> Option<trical_solver::Coefficients> {
    let u0 = numbers(&json["coefficients"]["u0_v"]);
    let k = numbers(&json["coefficients"]["k_v_per_g"]);
    (u0.len() == 3 && k.len() == 9).then(|| {
        trical_solver::Coefficients::new(
            [u0[0], u0[1], u0[2]],
            [[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]],
        )
    })
}

fn numbers(value: &serde_json::Value) -> Vec<f64> {
    match value {
        serde_json::Value::Array(items) => items.iter().flat_map(numbers).collect(),
        serde_json::Value::Number(n) => n.as_f64().into_iter().collect(),
        _ => Vec::new(),
    }
}

fn coefficients(value: &serde_json::Value) -> Option<pb::Coefficients> {
    value.is_object().then(|| pb::Coefficients {
        u0_v: numbers(&value["u0_v"]),
        k_v_per_g: numbers(&value["k_v_per_g"]),
    })
}

/// The API's view of a stored result.
pub fn result_to_pb(json: &serde_json::Value) -> pb::RunResult {
    let check = &json["gravity_check"];
    let attitudes = check["attitudes"].as_array().cloned().unwrap_or_default();
    pb::RunResult {
        run_id: json["run_id"].as_str().unwrap_or_default().to_string(),
        solver: json["solver"].as_str().unwrap_or_default().to_string(),
        coefficients: coefficients(&json["coefficients"]),
        std: coefficients(&json["std"]),
        non_orthogonality_arcsec: json["non_orthogonality_arcsec"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| v.as_f64().map(|v| (k.clone(), v)))
                    .collect()
            })
            .unwrap_or_default(),
        residual_rms_v: json["residual_rms_v"].as_f64().unwrap_or(f64::NAN),
        outlier_rows: numbers(&json["outliers"])
            .into_iter()
            .map(|r| r as u32)
            .collect(),
        mounting_rotation_arcsec: json["mounting_rotation_arcsec"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, v)| (k.clone(), pb::Angles { arcsec: numbers(v) }))
                    .collect()
            })
            .unwrap_or_default(),
        shaft_tilt_arcsec: json["shaft_tilt_arcsec"].as_f64().unwrap_or(f64::NAN),
        gravity_check: Some(pb::GravityCheck {
            magnitude_g: attitudes
                .iter()
                .filter_map(|a| a["magnitude_g"].as_f64())
                .collect(),
            deviation_g: attitudes
                .iter()
                .filter_map(|a| a["deviation_g"].as_f64())
                .collect(),
            g_admissible_g: check["g_admissible_g"].as_f64().unwrap_or(f64::NAN),
            worst_deviation_g: check["worst_deviation_g"].as_f64().unwrap_or(f64::NAN),
            pass: check["pass"].as_bool().unwrap_or(false),
        }),
        coefficients_from_run: json["coefficients_from_run"]
            .as_str()
            .unwrap_or_default()
            .to_string(),
        report_json: json.to_string(),
        g_mps2: json["g_mps2"].as_f64().unwrap_or(f64::NAN),
    }
}
