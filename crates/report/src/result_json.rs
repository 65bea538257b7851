//! Reading a run's stored `result.json` back as a [`SolutionReport`].

use trical_solver::report::SolutionReport;

/// The solution report in a stored result: `result.json` is the solver's report plus the run
/// id, except for a check run, whose result has only the checked coefficients and the gravity
/// check (the other parts are left empty).
pub fn solution_report_from_result_json(
    json: &serde_json::Value,
) -> Result<SolutionReport, String> {
    if json["kind"] != "check" {
        return serde_json::from_value(json.clone())
            .map_err(|e| format!("not a solution report: {e}"));
    }
    fn field<T: serde::de::DeserializeOwned>(
        json: &serde_json::Value,
        name: &str,
    ) -> Result<T, String> {
        serde_json::from_value(json[name].clone())
            .map_err(|e| format!("the check result's {name}: {e}"))
    }
    Ok(SolutionReport {
        solver: "check".to_string(),
        model: "linear".to_string(),
        model_selection: None,
        g_mps2: field(json, "g_mps2")?,
        coefficients: field(json, "coefficients")?,
        std: None,
        covariance: None,
        uncertainty: None,
        non_orthogonality_arcsec: Default::default(),
        residual_rms_v: None,
        chi_square: None,
        degrees_of_freedom: 0,
        outliers: Vec::new(),
        excluded: Vec::new(),
        residuals: Vec::new(),
        mounting_rotation_arcsec: None,
        mounting_rotation_std_arcsec: None,
        shaft_tilt_arcsec: None,
        shaft_tilt_std_arcsec: None,
        undetermined: Vec::new(),
        angle_corrections: Vec::new(),
        suspect_angles: Vec::new(),
        drift: Vec::new(),
        fit_diagnosis: None,
        gravity_check: field(json, "gravity_check")?,
        notes: vec![format!(
            "check run: |a| of the tilted block by the coefficients of run {}",
            json["coefficients_from_run"].as_str().unwrap_or("?")
        )],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_results_report_has_its_coefficients_and_gravity_check() {
        // The shape of the daemon's check result (tricald's results::check_run).
        let coefficients = trical_solver::Coefficients::new(
            [0.1, 0.2, 0.3],
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        );
        let voltages = [nalgebra::Vector3::new(0.1, 0.2, 1.3001)];
        let check =
            trical_solver::gravity::gravity_check(&coefficients, &voltages, 9.81, 3e-4).unwrap();
        let json = serde_json::json!({
            "run_id": "r2", "kind": "check", "solver": "check", "coefficients_from_run": "r1",
            "coefficients": {"u0_v": coefficients.u0_array(), "k_v_per_g": coefficients.k_rows()},
            "std": null, "g_mps2": 9.81, "gravity_check": check,
        });
        let report = solution_report_from_result_json(&json).unwrap();
        assert_eq!(report.solver, "check");
        assert_eq!(report.coefficients.u0_v, [0.1, 0.2, 0.3]);
        assert!(report.gravity_check.pass);
        assert!(report.notes[0].contains("run r1"));
        let broken = serde_json::json!({"kind": "check", "g_mps2": "x"});
        assert!(solution_report_from_result_json(&broken)
            .unwrap_err()
            .contains("g_mps2"));
    }
}
