//! A run's result: solving its journalled readings with an estimator, the stored `result.json`
//! (the solver's `SolutionReport` plus the run's id) and the API's `RunResult` made from it.

use trical_proto::v1 as pb;
use trical_solver::report::SolutionReport;
use trical_solver::uncertainty::BenchTolerances;
use trical_solver::{solve, Mounting, Reading, SolveOptions, SolverKind};

/// The model a run asked for (`linear` for runs made before the model existed).
pub fn run_model(meta: &trical_journal::RunMeta) -> trical_solver::ModelKind {
    meta.model.parse().unwrap_or_default()
}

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
    options: &SolveOptions,
) -> Result<serde_json::Value, String> {
    let kind: SolverKind = solver.parse()?;
    let solution = solve(
        kind.estimator_for(&options.tolerances).as_ref(),
        readings,
        options,
    )
    .map_err(|e| e.to_string())?;
    let report = SolutionReport::new(&solution, readings, g_mps2).map_err(|e| e.to_string())?;
    let mut json = serde_json::to_value(&report).map_err(|e| e.to_string())?;
    json["run_id"] = serde_json::json!(run_id);
    Ok(json)
}

/// The `result.json` of a calibration run's journalled `readings` with `solver`: one solution,
/// or per set point and the temperature models for a temperature run.
pub fn solve_journalled(
    meta: &trical_journal::RunMeta,
    readings: &[Reading],
    solver: &str,
    g_mps2: f64,
    models: &trical_solver::thermal::ThermalOptions,
    options: &SolveOptions,
) -> Result<serde_json::Value, String> {
    let Some(sweep) = &meta.sweep else {
        return solve_run(&meta.id, readings, solver, g_mps2, options);
    };
    let mut groups: Vec<(f64, Vec<Reading>)> = sweep
        .set_points_c
        .iter()
        .map(|&t| (t, Vec::new()))
        .collect();
    for (reading, stop) in readings.iter().zip(meta.sequence()) {
        groups[stop.set_point].1.push(reading.clone());
    }
    // Serpentine or mounting-major: the block stays in each mounting through every set point,
    // so the brackets' errors are common to the set points and must not hide a curvature.
    let models = trical_solver::thermal::ThermalOptions {
        bracket_common: sweep.order.keeps_mounting_through_set_points(),
        ..*models
    };
    solve_thermal_run(&meta.id, &groups, solver, g_mps2, &models, options)
}

/// The solver's options for a run: the bench's tolerances and the run's model.
pub fn solve_options(
    tolerances: &BenchTolerances,
    model: trical_solver::ModelKind,
) -> SolveOptions {
    SolveOptions {
        tolerances: *tolerances,
        model,
        ..SolveOptions::default()
    }
}

/// A temperature run's `result.json`: each set point's readings solved with `solver`, the
/// temperature models across them (`thermal`), and at the top level the solution at the
/// temperature nearest `T_ref` (so every reader of a plain result reads this one too).
/// `groups` are the set points with their readings, in any order.
pub fn solve_thermal_run(
    run_id: &str,
    groups: &[(f64, Vec<Reading>)],
    solver: &str,
    g_mps2: f64,
    options: &trical_solver::thermal::ThermalOptions,
    solve_options: &SolveOptions,
) -> Result<serde_json::Value, String> {
    let kind: SolverKind = solver.parse()?;
    let estimator = kind.estimator_for(&solve_options.tolerances);
    let solve_one = |readings: &[Reading]| -> Result<SolutionReport, String> {
        let solution =
            solve(estimator.as_ref(), readings, solve_options).map_err(|e| e.to_string())?;
        SolutionReport::new(&solution, readings, g_mps2).map_err(|e| e.to_string())
    };
    let section = match options.fit {
        trical_solver::thermal::SweepFit::Joint => {
            trical_report::ThermalSection::fit_sweep(groups, solve_one, options)?
        }
        trical_solver::thermal::SweepFit::PerSetPoint => {
            trical_report::ThermalSection::fit_per_set_point(groups, solve_one, options)?
        }
    };
    let nearest = section
        .temperatures
        .iter()
        .min_by(|a, b| {
            let d = |t: &trical_report::TemperatureResult| {
                (t.temperature_c - options.reference_c).abs()
            };
            d(a).total_cmp(&d(b))
        })
        .ok_or("no temperatures")?;
    let mut json = serde_json::to_value(&nearest.report).map_err(|e| e.to_string())?;
    json["run_id"] = serde_json::json!(run_id);
    json["kind"] = serde_json::json!("thermal");
    json["thermal"] = serde_json::to_value(&section).map_err(|e| e.to_string())?;
    Ok(json)
}

/// The thermal section of a stored result, when it is a temperature run's.
pub fn thermal_of(json: &serde_json::Value) -> Option<trical_report::ThermalSection> {
    serde_json::from_value(json.get("thermal")?.clone()).ok()
}

/// A check run's `result.json`: `|a|` of every reading by the checked calibration's
/// coefficients against the admissible band (method.md section 5).
pub fn check_run(
    run_id: &str,
    readings: &[Reading],
    source: &crate::run::results::CheckSource,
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
        suspect_angle_rows: numbers(&json["suspect_angles"])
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
        // The certificate's fields are the daemon's to fill (they need the run's meta).
        certificate_id: String::new(),
        approved_by: String::new(),
        approved_utc: String::new(),
        certificate_json: String::new(),
    }
}

/// The certificate of a run with its stored result `json`, its `readings` and its journalled
/// `events` (for the deviations).
pub fn certificate(
    meta: &trical_journal::RunMeta,
    json: &serde_json::Value,
    readings: Vec<Reading>,
    events: &[serde_json::Value],
) -> Result<trical_report::Certificate, String> {
    let report = trical_report::solution_report_from_result_json(json)?;
    let g_mps2 = report.g_mps2;
    Ok(trical_report::Certificate {
        run_id: meta.id.clone(),
        unit_serial: meta.unit_serial.clone(),
        operator: meta.operator.clone(),
        created_utc: meta.created_utc.clone(),
        plan_name: meta.plan_name.clone(),
        solver: report.solver.clone(),
        site: format!("g = {g_mps2:.6} m/s^2 (the daemon's [site])"),
        g_mps2,
        instruments: meta.instruments.clone(),
        bench_id: crate::run::certify::bench_of(meta, crate::config::DEFAULT_BENCH_ID),
        daemon_version: meta.daemon_version.clone(),
        notes: meta.notes.clone(),
        state: meta.state.to_string(),
        coefficients_from_run: meta.coefficients_from_run.clone(),
        report,
        readings,
        comparison: None,
        thermal: thermal_of(json),
        admin: crate::run::certify::administration(meta, events),
    })
}

/// Writes `report.html`, `passport.txt` and `dcc.xml` beside the run's journal. A certificate
/// that cannot be made is logged, never fatal: the result itself is stored already.
pub fn store_certificate(
    journal: &trical_journal::RunJournal,
    meta: &trical_journal::RunMeta,
    json: &serde_json::Value,
    readings: Vec<Reading>,
) {
    let events = journal.events().map(|r| r.items).unwrap_or_default();
    let written = certificate(meta, json, readings, &events).and_then(|c| {
        trical_report::write_certificate(journal.dir(), &c).map_err(|e| e.to_string())
    });
    if let Err(e) = written {
        tracing::warn!(run = %meta.id, "the certificate was not written: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stop whose encoder reading slipped by 30" comes out of the daemon's solve as the one
    /// suspect angle row of the API's result, and every stop's correction is in report_json.
    #[test]
    fn a_slipped_angle_reaches_the_api_result() {
        let (_, mut readings) =
            trical_solver::simulate::example_test(&trical_solver::TestPlan::extended(), 5);
        let slipped = 40;
        *readings[slipped].phi_read_deg.as_mut().unwrap() += 30.0 / 3600.0;
        let json = solve_run(
            "R1",
            &readings,
            "mounting-aware",
            9.81,
            &SolveOptions::default(),
        )
        .unwrap();
        let pb = result_to_pb(&json);
        assert_eq!(pb.suspect_angle_rows, vec![slipped as u32 + 1]);
        let report: serde_json::Value = serde_json::from_str(&pb.report_json).unwrap();
        let corrections = report["angle_corrections"].as_array().unwrap();
        assert_eq!(corrections.len(), readings.len());
        let c = &corrections[slipped];
        assert_eq!(c["row"], serde_json::json!(slipped + 1));
        assert!(c["correction_arcsec"].as_f64().unwrap() < -20.0, "{c}");
    }
}

/// For a check run: the calibration whose coefficients are checked.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckSource {
    /// The calibration run.
    pub run_id: String,
    /// Its coefficients.
    pub coefficients: trical_solver::Coefficients,
}
