//! Certificates built from the solver's own simulated tests.

#![allow(dead_code)]

use std::collections::BTreeMap;

use rand_chacha::rand_core::SeedableRng;
use trical_report::{Certificate, TemperatureResult, ThermalSection, PASSPORT_WIDTH};
use trical_solver::report::SolutionReport;
use trical_solver::simulate::{example_test, typical_block, SimulatedTest};
use trical_solver::thermal::ThermalOptions;
use trical_solver::units::STANDARD_GRAVITY_MPS2;
use trical_solver::{solve, Coefficients, Reading, SolveOptions, SolverKind, TestPlan};

/// The seed of the simulated stand (any fixed value: the tests read the numbers back from the
/// report itself).
pub const SEED: u64 = 7;

/// Readings of `plan` on the seeded simulated stand, solved with `kind`.
pub fn solved(plan: &TestPlan, kind: SolverKind) -> (SolutionReport, Vec<Reading>) {
    let (_, readings) = example_test(plan, SEED);
    let solution = solve(
        kind.estimator().as_ref(),
        &readings,
        &SolveOptions::default(),
    )
    .expect("the simulated test solves");
    let report =
        SolutionReport::new(&solution, &readings, STANDARD_GRAVITY_MPS2).expect("K is invertible");
    (report, readings)
}

/// A certificate around `report`.
pub fn certificate(plan: &TestPlan, report: SolutionReport, readings: Vec<Reading>) -> Certificate {
    let mut instruments = BTreeMap::new();
    instruments.insert(
        "dmm_x".to_string(),
        "HEWLETT-PACKARD,34401A,0,11-5-2".to_string(),
    );
    instruments.insert("readout".to_string(), "ND 287 encoder readout".to_string());
    Certificate {
        run_id: "20250301-101500-ab12".to_string(),
        unit_serial: "BA-0042".to_string(),
        operator: "O. Kovalenko".to_string(),
        created_utc: "2025-03-01T10:15:00Z".to_string(),
        plan_name: plan.name.clone(),
        solver: report.solver.clone(),
        site: format!("g = {STANDARD_GRAVITY_MPS2} m/s^2 (configured)"),
        g_mps2: STANDARD_GRAVITY_MPS2,
        instruments,
        bench_id: "bench-a".to_string(),
        daemon_version: "tricald 0.1.0".to_string(),
        notes: "Chamber at 20 C.".to_string(),
        state: "completed".to_string(),
        coefficients_from_run: None,
        report,
        readings,
        comparison: None,
        thermal: None,
        admin: Default::default(),
    }
}

/// The standard plan (M1 + M2, 54 stops) solved by least squares.
pub fn standard_least_squares() -> Certificate {
    let plan = TestPlan::standard();
    let (report, readings) = solved(&plan, SolverKind::LeastSquares);
    certificate(&plan, report, readings)
}

/// The standard plan solved by the closed form (no covariance).
pub fn standard_closed_form() -> Certificate {
    let plan = TestPlan::standard();
    let (report, readings) = solved(&plan, SolverKind::ClosedForm);
    certificate(&plan, report, readings)
}

/// The extended plan (M1 + M2 + M3, 81 stops) solved by the mounting-aware estimator.
pub fn extended_mounting_aware() -> Certificate {
    let plan = TestPlan::extended();
    let (report, readings) = solved(&plan, SolverKind::MountingAware);
    certificate(&plan, report, readings)
}

/// The standard test whose `Kxx` was then spoiled by 0.1 %: the gravity check of its own
/// attitudes sees up to 1e-3 g, beyond the 3e-4 g band, and fails.
pub fn spoiled_standard() -> Certificate {
    let plan = TestPlan::standard();
    let (_, readings) = example_test(&plan, SEED);
    let mut solution = solve(
        SolverKind::LeastSquares.estimator().as_ref(),
        &readings,
        &SolveOptions::default(),
    )
    .unwrap();
    solution.coefficients.k_v_per_g[(0, 0)] *= 1.001;
    let report = SolutionReport::new(&solution, &readings, STANDARD_GRAVITY_MPS2).unwrap();
    certificate(&plan, report, readings)
}

/// The chamber set points of the simulated temperature calibration, degrees Celsius.
pub const SET_POINTS: [f64; 3] = [-10.0, 20.0, 50.0];
/// The block's mean temperature is this far above each set point.
pub const BLOCK_OFFSET_C: f64 = 0.05;
/// The simulated block's temperature dependence: U0x per degree C (V/°C).
pub const U0X_PER_C: f64 = 2e-5;
/// Kxx per degree C (V/g/°C).
pub const KXX_PER_C: f64 = 5e-5;
/// Kyy per degree C squared (V/g/°C²).
pub const KYY_PER_C2: f64 = 3e-7;

/// The true coefficients of the simulated block at `t` degrees Celsius: the typical block at
/// 20 °C, U0x and Kxx linear in `t - 20`, Kyy quadratic.
pub fn block_at(t: f64) -> Coefficients {
    let base = typical_block();
    let dt = t - 20.0;
    let mut u0 = base.u0_array();
    let mut k = base.k_rows();
    u0[0] += U0X_PER_C * dt;
    k[0][0] += KXX_PER_C * dt;
    k[1][1] += KYY_PER_C2 * dt * dt;
    Coefficients::new(u0, k)
}

/// The standard test at each set point (noisy readings with their stds), solved by least
/// squares; `spoil`, when given, multiplies that set point's solved Kxx by 1.001, which its
/// gravity check sees (up to 1e-3 g against the 3e-4 g band).
pub fn temperature_results(spoil: Option<f64>) -> Vec<(TemperatureResult, Vec<Reading>)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    SET_POINTS
        .iter()
        .map(|&set_point| {
            let temperature = set_point + BLOCK_OFFSET_C;
            let test = SimulatedTest {
                noise_v: 2e-6,
                record_std: true,
                samples: 5,
                ..SimulatedTest::perfect(block_at(temperature))
            };
            let mut readings = test.readings(&TestPlan::standard(), &mut rng);
            for r in &mut readings {
                r.temperature_c = Some(temperature);
            }
            let mut solution = solve(
                SolverKind::LeastSquares.estimator().as_ref(),
                &readings,
                &SolveOptions::default(),
            )
            .expect("each temperature solves");
            if spoil == Some(set_point) {
                solution.coefficients.k_v_per_g[(0, 0)] *= 1.001;
            }
            let report = SolutionReport::new(&solution, &readings, STANDARD_GRAVITY_MPS2)
                .expect("K is invertible");
            (
                TemperatureResult {
                    set_point_c: set_point,
                    temperature_c: temperature,
                    temperature_std_c: None,
                    report,
                },
                readings,
            )
        })
        .collect()
}

/// A temperature calibration's certificate: the models fitted by the solver to the three set
/// points, the main report the one at 20 °C (nearest T_ref), with its readings.
pub fn thermal_certificate(spoil: Option<f64>) -> Certificate {
    let results = temperature_results(spoil);
    let (main, readings) = results
        .iter()
        .find(|(t, _)| t.set_point_c == 20.0)
        .cloned()
        .expect("a 20 °C set point");
    let section = ThermalSection::fit(
        results.into_iter().map(|(t, _)| t).collect(),
        &ThermalOptions::default(),
    )
    .expect("the models fit");
    let plan = TestPlan::standard();
    let mut cert = certificate(&plan, main.report, readings);
    cert.plan_name = "standard at -10, 20, 50 °C".to_string();
    cert.notes = "Chamber set points -10, 20 and 50 °C.".to_string();
    cert.thermal = Some(section);
    cert
}

/// Every line of `text` within the passport's width.
pub fn assert_widths(text: &str) {
    for line in text.lines() {
        assert!(
            line.chars().count() <= PASSPORT_WIDTH,
            "line of {} columns: {line:?}",
            line.chars().count()
        );
    }
}

/// The value of the passport's `label : value` line.
pub fn kv<'a>(text: &'a str, label: &str) -> &'a str {
    text.lines()
        .find_map(|l| {
            let (k, v) = l.split_once(" : ")?;
            (k.trim() == label).then_some(v.trim())
        })
        .unwrap_or_else(|| panic!("no {label:?} line in\n{text}"))
}

/// `<svg` elements that are plots.
pub fn plots(html: &str) -> usize {
    html.matches("<svg class=\"plot\"").count()
}

/// No external reference, and the structural tags balanced.
pub fn assert_self_contained(html: &str) {
    for bad in [
        "src=\"http",
        "href=\"http",
        "<link",
        "<script",
        "http://",
        "https://",
        "url(",
        "@import",
        "<img",
        "<iframe",
    ] {
        assert!(!html.contains(bad), "the page holds {bad:?}");
    }
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.trim_end().ends_with("</html>"));
    for tag in ["table", "section", "svg", "tr", "ul", "p", "h2", "h3"] {
        let open =
            html.matches(&format!("<{tag}>")).count() + html.matches(&format!("<{tag} ")).count();
        let close = html.matches(&format!("</{tag}>")).count();
        assert_eq!(open, close, "<{tag}> opened {open} times, closed {close}");
    }
}
