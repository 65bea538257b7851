//! `trical solve` on the readings of a temperature sweep: each temperature solved on its own
//! (shown), then every coefficient's temperature model by the joint fit, each stop at its own
//! temperature (`trical_report::ThermalSection::fit_sweep`, as the daemon fits a sweep).

use std::path::Path;

use trical_report::ThermalSection;
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;
use trical_solver::thermal::{group_by_temperature, ThermalModel, ThermalOptions};
use trical_solver::{Coefficients, Reading, Solution};

use crate::exit::CliError;

/// The readings' temperature groups when they come from a sweep (every reading has a
/// temperature, and there are at least two groups); `None` for a one-temperature test.
pub fn temperature_groups(readings: &[Reading], gap_c: f64) -> Option<Vec<(f64, Vec<Reading>)>> {
    let groups = group_by_temperature(readings, gap_c).ok()?;
    (groups.len() >= 2).then_some(groups)
}

/// How a sweep is solved and shown.
pub struct Sweep<'a> {
    /// The readings file, for messages.
    pub input: &'a Path,
    /// Local g, m/s^2.
    pub g_mps2: f64,
    /// `T_ref` of the models.
    pub reference_c: f64,
    /// Highest degree of the models.
    pub max_degree: u8,
    /// One JSON object instead of tables.
    pub json: bool,
}

impl Sweep<'_> {
    /// Solves each temperature with `solve`, fits the models and prints them.
    pub fn run(
        &self,
        groups: Vec<(f64, Vec<Reading>)>,
        solve: impl Fn(&[Reading]) -> Result<Solution, CliError>,
    ) -> Result<(), CliError> {
        let mut reports = Vec::new();
        for (temperature_c, readings) in &groups {
            let solution = solve(readings).map_err(|e| {
                CliError::Solve(format!(
                    "at {temperature_c:.1} C ({} rows): {e}",
                    readings.len()
                ))
            })?;
            let report = SolutionReport::new(&solution, readings, self.g_mps2)
                .map_err(|e| CliError::Solve(e.to_string()))?;
            reports.push((*temperature_c, report));
        }
        let options = ThermalOptions {
            reference_c: self.reference_c,
            max_degree: usize::from(self.max_degree),
            ..ThermalOptions::default()
        };
        // The joint fit: every stop at its own temperature (the table above the models shows
        // each temperature's own solution, the diagnostic).
        let solve_report = |rows: &[Reading]| -> Result<SolutionReport, String> {
            let solution = solve(rows).map_err(|e| e.to_string())?;
            SolutionReport::new(&solution, rows, self.g_mps2).map_err(|e| e.to_string())
        };
        let model = ThermalSection::fit_sweep(&groups, solve_report, &options)
            .map_err(|e| CliError::Solve(format!("{}: {e}", self.input.display())))?
            .model;
        if self.json {
            let temperatures: Vec<_> = reports
                .iter()
                .zip(&groups)
                .map(|((t, r), (_, rows))| {
                    serde_json::json!({"temperature_c": t, "rows": rows.len(), "report": r})
                })
                .collect();
            println!(
                "{}",
                serde_json::json!({
                    "input": self.input.display().to_string(),
                    "temperatures": temperatures,
                    "thermal_model": model,
                })
            );
        } else {
            self.print(&reports, &groups, &model);
        }
        Ok(())
    }

    fn print(
        &self,
        reports: &[(f64, SolutionReport)],
        groups: &[(f64, Vec<Reading>)],
        model: &ThermalModel,
    ) {
        println!(
            "trical solve: temperature sweep on {}, {} temperatures, solver {}, g = {} m/s^2\n",
            self.input.display(),
            reports.len(),
            reports[0].1.solver,
            self.g_mps2
        );
        print!("  {:<5} {:<4}", "coeff", "unit");
        for (t, rows) in groups {
            print!(" {:>15}", format!("{t:.2} C ({})", rows.len()));
        }
        println!();
        for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
            print!("  {name:<5} {:<4}", if i < 3 { "V" } else { "V/g" });
            for (_, r) in reports {
                print!(" {:>+15.9}", flatten(&r.coefficients)[i]);
            }
            println!();
        }
        println!(
            "\n  gravity check:{}",
            reports
                .iter()
                .map(|(t, r)| format!(
                    "  {t:.1} C {} ({:.1e} g)",
                    if r.gravity_check.pass { "PASS" } else { "FAIL" },
                    r.gravity_check.worst_deviation_g
                ))
                .collect::<String>()
        );
        println!(
            "\nTemperature models: c0 + c1 dT + c2 dT^2 + c3 dT^3, dT = T - {} C, valid {:.2}..{:.2} C \
             (not extrapolated)",
            model.reference_c, model.range_c[0], model.range_c[1]
        );
        println!(
            "  {:<5} {:>3} {:>24} {:>24} {:>24} {:>24} {:>12}",
            "coeff", "deg", "c0", "c1 (/C)", "c2 (/C^2)", "c3 (/C^3)", "max |resid|"
        );
        for m in &model.models {
            let term = |k: usize| match (m.terms.get(k), &m.terms_std) {
                (Some(c), Some(s)) => format!("{c:+.4e} ±{:.1e}", s[k]),
                (Some(c), None) => format!("{c:+.4e}"),
                (None, _) => "-".to_string(),
            };
            let worst = m.residuals.iter().fold(0.0f64, |a, r| a.max(r.abs()));
            println!(
                "  {:<5} {:>3} {:>24} {:>24} {:>24} {:>24} {:>12.2e}",
                m.name,
                m.degree,
                term(0),
                term(1),
                term(2),
                term(3),
                worst
            );
        }
        let warnings = model.warnings();
        if warnings.is_empty() {
            println!("\n  every coefficient is explained by its model");
        } else {
            println!("\n  warnings:");
            for w in warnings {
                println!("  - {w}");
            }
        }
    }
}

fn flatten(c: &trical_solver::report::CoefficientsReport) -> [f64; 12] {
    Coefficients::new(c.u0_v, c.k_v_per_g).to_array()
}
