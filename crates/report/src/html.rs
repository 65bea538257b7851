//! The certificate: one self-contained HTML5 page.

use std::fmt::Write as _;

use trical_solver::report::SolutionReport;
use trical_solver::thermal::CoefficientModel;
use trical_solver::Reading;

use crate::admin_html;
use crate::certificate::{matched_readings, verdict, Certificate, ThermalSection};
use crate::error::ReportError;
use crate::format::second_order_rows;
use crate::format::{
    budget_rows, coefficient_rows, coefficient_values, dof_text, expanded_statement, sci,
    stop_label, tolerances_statement, worst_drift, BUDGET_COLUMNS, CHANNELS, COVERAGE_K, MICRO,
    NOT_AVAILABLE,
};
use crate::markup::Html;
use crate::plot::{
    gravity_plot, gravity_y_limit_ug, residual_plot, thermal_cross_plot, thermal_offset_plot,
    thermal_scale_plot,
};
use crate::thermal::{
    anchor_words, celsius, coefficient_unit, main_temperature, margin_statement, model_index,
    range_statement, slope_budget_headers, slope_budget_rows, sorted, temperatures_statement,
    term_unit, verdict_reason, word, worst_residual, MAX_TERMS,
};

const STYLE: &str = r#"
:root { --pass: #1b6e3a; --fail: #b3261e; --rule: #c8c8c8; --muted: #555; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", "Liberation Sans", Arial, sans-serif; font-size: 14px;
  color: #111; background: #fff; margin: 0 auto; padding: 24px 32px; max-width: 1100px; }
h1 { font-size: 24px; margin: 0 0 4px; }
h2 { font-size: 17px; margin: 28px 0 8px; padding-bottom: 3px; border-bottom: 2px solid #333; }
h3 { font-size: 15px; margin: 16px 0 6px; }
p { margin: 6px 0; }
.subtitle, .muted { color: var(--muted); }
table { border-collapse: collapse; margin: 6px 0 10px; }
th, td { border: 1px solid var(--rule); padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; font-weight: 600; }
td.num, th.num { text-align: right; font-family: "DejaVu Sans Mono", "Liberation Mono", monospace;
  white-space: nowrap; }
table.kv th { width: 220px; }
table.compact td, table.compact th { padding: 1px 6px; font-size: 12px; }
.verdict { margin: 18px 0; padding: 14px 20px; border: 4px solid; display: flex;
  align-items: center; gap: 24px; }
.verdict .word { font-size: 48px; font-weight: 800; letter-spacing: 4px; }
.verdict .why { font-size: 15px; }
.verdict.pass { border-color: var(--pass); color: var(--pass); }
.verdict.fail { border-color: var(--fail); color: var(--fail); }
.warning { border-left: 4px solid var(--fail); padding: 4px 10px; color: var(--fail); }
.range { border-left: 4px solid #333; padding: 4px 10px; font-weight: 600; }
td.choice { min-width: 180px; }
td .u { display: block; color: var(--muted); font-size: 11px; }
td.pass { color: var(--pass); font-weight: 600; }
td.fail { color: var(--fail); font-weight: 700; }
svg.plot { display: block; max-width: 100%; height: auto; border: 1px solid var(--rule);
  margin: 6px 0; }
.columns { column-count: 2; column-gap: 24px; }
.certificate-id { font-weight: 600; margin: 4px 0; }
.draft { border: 3px dashed var(--fail); color: var(--fail); font-weight: 800; padding: 6px 12px;
  letter-spacing: 1px; }
footer { margin-top: 32px; font-size: 12px; color: var(--muted); border-top: 1px solid var(--rule);
  padding-top: 6px; }
@media print {
  body { padding: 0; max-width: none; font-size: 11px; }
  section, table, svg.plot, .verdict { break-inside: avoid; page-break-inside: avoid; }
  h2 { break-after: avoid; page-break-after: avoid; }
  .verdict { border-width: 3px; }
}
"#;

/// The certificate of `cert` as one self-contained HTML5 page: inline CSS, inline SVG plots,
/// no script, no external reference, laid out for print as well as screen.
///
/// Contents: a PASS or FAIL statement (the gravity check), the identification table, the 12
/// coefficients with `u` and `U` (k = 2), the K matrix, the non-orthogonality angles, the
/// gravity check (a plot of `|g_p| - g` per attitude against the shaded admissible band, and
/// the table), the comparison when there is one (its own gravity plot on the same scale and the
/// coefficient differences), the residuals per stop and channel (a plot), the drift of each
/// pass, the mounting rotations (mounting-aware solutions), outliers and notes.
///
/// A temperature calibration (a [`ThermalSection`]) adds the section "Temperature
/// calibration": the range of validity in words, each coefficient at each temperature, each
/// temperature's gravity check, three plots against temperature (the offsets' change from
/// `T_ref` in mV or µV, the scale factors' relative change in ppm, the cross terms' change in
/// ppm of the scale factor; points with ±1 sigma bars, model curves over the calibrated range
/// only), the models' terms with units and uncertainties, and their warnings. The verdict is
/// then [`Certificate::passed`]: PASS only when every temperature's gravity check passed.
///
/// Every string from the certificate is escaped with [`crate::escape_html`].
pub fn certificate_html(cert: &Certificate) -> Result<String, ReportError> {
    let report = &cert.report;
    let readings = matched_readings(cert);
    let mut checks = vec![&report.gravity_check];
    if let Some((_, other)) = &cert.comparison {
        checks.push(&other.gravity_check);
    }
    let y_limit = gravity_y_limit_ug(&checks);
    let gravity_svg = gravity_plot(&report.gravity_check, readings, y_limit, "this result")?;
    // A check run has no fit, so no residuals to plot.
    let residual_svg = if report.residuals.is_empty() {
        None
    } else {
        Some(residual_plot(report, readings)?)
    };

    let thermal_svgs = match &cert.thermal {
        Some(section) => Some([
            thermal_offset_plot(&section.model)?,
            thermal_scale_plot(&section.model)?,
            thermal_cross_plot(&section.model)?,
        ]),
        None => None,
    };

    let mut h = Html::default();
    h.raw("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.raw("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    h.raw("<title>");
    h.text(&format!(
        "Calibration certificate: {} (run {})",
        cert.unit_serial, cert.run_id
    ));
    h.raw("</title>\n<style>");
    h.raw(STYLE);
    h.raw(&admin_html::page_style(cert));
    h.raw("</style>\n</head>\n<body>\n<header>\n<h1>Calibration certificate</h1>\n");
    admin_html::heading(&mut h, cert);
    h.raw("<p class=\"subtitle\">Triaxial block of navigation accelerometers: 12-coefficient ");
    h.raw(
        "linear model calibrated on a one-axis rotary stand; quality by the gravity check.</p>\n",
    );
    h.raw("</header>\n");

    verdict_box(&mut h, cert);
    admin_html::administration(&mut h, cert);
    identification(&mut h, cert);
    admin_html::method(&mut h, cert);
    coefficients(&mut h, cert);
    gravity(&mut h, cert, readings, &gravity_svg);
    if let Some((label, other)) = &cert.comparison {
        let other_svg = gravity_plot(&other.gravity_check, None, y_limit, label)?;
        comparison(&mut h, report, label, other, &other_svg);
    }
    if let (Some(section), Some(svgs)) = (&cert.thermal, &thermal_svgs) {
        thermal(&mut h, section, svgs);
    }
    residuals(&mut h, cert, readings, residual_svg.as_deref());
    drift(&mut h, report);
    bench(&mut h, report);
    admin_html::conditions_and_traceability(&mut h, cert);
    admin_html::statements(&mut h, cert);
    notes(&mut h, cert);

    h.raw("<footer>");
    h.text(&format!(
        "Certificate {}{}. Rendered by trical-report {}. Software of the run: {}. Run {} of \
         unit {}.",
        cert.certificate_id(),
        if cert.is_draft() { " (DRAFT)" } else { "" },
        env!("CARGO_PKG_VERSION"),
        if cert.daemon_version.is_empty() {
            "not recorded"
        } else {
            &cert.daemon_version
        },
        cert.run_id,
        cert.unit_serial
    ));
    h.raw("</footer>\n</body>\n</html>\n");
    Ok(h.0)
}

fn verdict_box(h: &mut Html, cert: &Certificate) {
    let check = &cert.report.gravity_check;
    let pass = cert.passed();
    let band_ug = check.g_admissible_g * MICRO;
    let failing = check.attitudes.iter().filter(|a| !a.pass).count();
    let why = if let Some(section) = &cert.thermal {
        verdict_reason(cert, section, "±")
    } else if pass {
        format!(
            "Gravity check passed: |g_p - g| is within ±{band_ug:.1} µg at all {} attitudes \
             (worst {:.2} µg).",
            check.attitudes.len(),
            check.worst_deviation_g * MICRO
        )
    } else if check.attitudes.is_empty() {
        "Gravity check failed: no attitude was checked.".to_string()
    } else {
        format!(
            "Gravity check failed: |g_p - g| exceeds ±{band_ug:.1} µg at {failing} of {} \
             attitudes (worst {:.2} µg).",
            check.attitudes.len(),
            check.worst_deviation_g * MICRO
        )
    };
    let (class, word) = if pass {
        ("pass", "PASS")
    } else {
        ("fail", "FAIL")
    };
    let _ = write!(
        h.0,
        "<div class=\"verdict {class}\" id=\"verdict\"><span class=\"word\">{word}</span>\
         <span class=\"why\">"
    );
    h.text(&why);
    h.raw("</span></div>\n");
    if let Some(section) = &cert.thermal {
        let warnings = section.model.warnings().len();
        if warnings > 0 {
            h.raw("<p class=\"warning\">");
            h.text(&format!(
                "The temperature models carry {warnings} warning{} (listed under Temperature \
                 calibration); they do not change the verdict, which is the gravity check's.",
                if warnings == 1 { "" } else { "s" }
            ));
            h.raw("</p>\n");
        }
    }
    if cert.state != "completed" {
        h.raw("<p class=\"warning\">");
        h.text(&format!(
            "The run is {}, not completed: this is not a calibration of record.",
            cert.state
        ));
        h.raw("</p>\n");
    }
}

fn identification(h: &mut Html, cert: &Certificate) {
    h.raw("<section>\n<h2>Identification</h2>\n<table class=\"kv\">\n");
    let stops = if cert.readings.is_empty() {
        String::new()
    } else {
        format!(" ({} stops)", cert.readings.len())
    };
    h.kv("Unit serial", &cert.unit_serial);
    h.kv("Run", &cert.run_id);
    h.kv("Created (UTC)", &cert.created_utc);
    h.kv("Operator", &cert.operator);
    h.kv("Plan", &format!("{}{stops}", cert.plan_name));
    h.kv("Solver", &cert.report.solver);
    h.kv("Site", &cert.site);
    h.kv("Local g (m/s²)", &format!("{:.6}", cert.g_mps2));
    if (cert.g_mps2 - cert.report.g_mps2).abs() > 1e-9 {
        h.kv(
            "Warning",
            &format!(
                "the solution used g = {:.6} m/s², not the site's value",
                cert.report.g_mps2
            ),
        );
    }
    h.kv("Run state", &cert.state);
    if let Some(from) = &cert.coefficients_from_run {
        h.kv("Coefficients of run", from);
    }
    if cert.instruments.is_empty() {
        h.kv("Instruments", "none recorded");
    }
    for (role, identity) in &cert.instruments {
        h.kv(&format!("Instrument: {role}"), identity);
    }
    if !cert.daemon_version.is_empty() {
        h.kv("Software", &cert.daemon_version);
    }
    h.raw("</table>\n</section>\n");
}

/// The GUM budget: each coefficient's contributions, `u`, `nu_eff`, `k` and `U`.
fn budget(h: &mut Html, report: &trical_solver::report::SolutionReport) {
    let Some(rows) = budget_rows(report) else {
        return;
    };
    h.raw("<h3>Uncertainty budget</h3>\n<table id=\"budget\">\n<tr><th>Coefficient</th>");
    for (_, header) in BUDGET_COLUMNS {
        h.raw("<th class=\"num\">");
        h.text(header);
        h.raw("</th>");
    }
    h.raw("<th class=\"num\">u</th><th class=\"num\">nu_eff</th><th class=\"num\">k</th>");
    h.raw("<th class=\"num\">U</th></tr>\n");
    for row in rows {
        h.raw("<tr>");
        h.cell(&format!("{} ({})", row.name, row.unit));
        for part in &row.parts {
            h.num(&part.map(sci).unwrap_or_else(|| "-".to_string()));
        }
        h.num(&sci(row.u));
        h.num(&dof_text(row.nu_eff));
        h.num(&format!("{:.2}", row.k));
        h.num(&sci(row.expanded));
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<p class=\"muted\">");
    h.text(
        "Each column: the standard uncertainty the source contributes to the coefficient, in \
         its unit; u is their root sum of squares (with the correlations the estimator \
         creates in the covariance). ",
    );
    if let Some(t) = tolerances_statement(report) {
        h.text(&t);
    }
    h.raw("</p>\n");
}

fn coefficients(h: &mut Html, cert: &Certificate) {
    let report = &cert.report;
    h.raw("<section>\n<h2>Coefficients</h2>\n");
    if let Some(section) = &cert.thermal {
        let reference = celsius(section.model.reference_c);
        h.raw("<p>");
        match main_temperature(cert) {
            Some(t) => h.text(&format!(
                "The solution at {} °C (set point {} °C), the temperature nearest T_ref = \
                 {reference} °C. Every temperature and the temperature models are under \
                 Temperature calibration.",
                celsius(t.temperature_c),
                celsius(t.set_point_c)
            )),
            None => h.text(&format!(
                "The main solution of a temperature calibration (T_ref = {reference} °C). Every \
                 temperature and the temperature models are under Temperature calibration."
            )),
        }
        h.raw("</p>\n");
    }
    h.raw("<p>Model 1: <i>U</i> = <i>U</i><sub>0</sub> + <i>K a</i>, with <i>a</i> in units of ");
    h.raw("local g; <i>K<sub>ij</sub></i> is the sensitivity of channel <i>i</i> to block axis ");
    h.raw("<i>j</i>.</p>\n<table id=\"coefficients\">\n<tr><th>Coefficient</th><th>Unit</th>");
    h.raw("<th class=\"num\">Value</th><th class=\"num\">u (standard)</th>");
    h.raw("<th class=\"num\">k</th><th class=\"num\">U (expanded)</th></tr>\n");
    for row in coefficient_rows(report) {
        h.raw("<tr>");
        h.cell(row.name);
        h.cell(row.unit);
        h.num(&row.value_text());
        h.num(&row.u_text());
        h.num(&row.k_text());
        h.num(&row.expanded_text());
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<p class=\"muted\">");
    if let Some(statement) = expanded_statement(report) {
        h.text(&statement);
    } else if report.std.is_some() {
        h.text(&format!(
            "u: one standard deviation from the estimator's covariance, in the unit of the value. \
             U = {COVERAGE_K} u (coverage factor k = {COVERAGE_K}, about 95 %)."
        ));
    } else {
        h.text(&format!(
            "u, U: {NOT_AVAILABLE}. The {} estimator gives no covariance, so no uncertainty.",
            report.solver
        ));
    }
    h.raw("</p>\n");
    if let Some(rows) = second_order_rows(report) {
        h.raw("<h3>Second-order terms (V/g<sup>2</sup>)</h3>\n<table id=\"second-order\">\n");
        h.raw("<tr><th>Term</th><th class=\"num\">Value</th><th class=\"num\">u</th></tr>\n");
        for (name, value, u) in rows {
            h.raw("<tr>");
            h.cell(&name);
            h.num(&format!("{value:+.3e}"));
            h.num(&u.map(sci).unwrap_or_else(|| "fixed".to_string()));
            h.raw("</tr>\n");
        }
        h.raw("</table>\n<p class=\"muted\">");
        h.text(trical_solver::second_order::CONVENTION);
        h.raw("</p>\n");
    }
    if let Some(selection) = &report.model_selection {
        h.raw("<p class=\"muted\">");
        h.text(&selection.describe());
        h.raw("</p>\n");
    }
    budget(h, report);
    admin_html::correlation(h, report);
    h.raw("<h3>K matrix (V/g)</h3>\n<table id=\"k-matrix\">\n<tr><th></th>");
    for a in CHANNELS {
        let _ = write!(h.0, "<th class=\"num\">axis {a}</th>");
    }
    h.raw("</tr>\n");
    let values = coefficient_values(&report.coefficients);
    for (i, channel) in CHANNELS.iter().enumerate() {
        let _ = write!(h.0, "<tr><th>channel {channel}</th>");
        for j in 0..3 {
            h.num(&format!("{:+.8}", values[3 + 3 * i + j]));
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<h3>Non-orthogonality angles</h3>\n<table id=\"angles\">\n");
    h.raw("<tr><th>Angle</th><th class=\"num\">Value (arcsec)</th></tr>\n");
    for (name, value) in &report.non_orthogonality_arcsec {
        h.raw("<tr>");
        h.cell(name);
        h.num(&format!("{value:+.2}"));
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<p class=\"muted\">θ<sub>ji</sub> from K<sub>ij</sub> = ±K<sub>ii</sub> ");
    h.raw("θ<sub>ji</sub> (method.md section 1).</p>\n</section>\n");
}

fn gravity(h: &mut Html, cert: &Certificate, readings: Option<&[Reading]>, svg: &str) {
    let check = &cert.report.gravity_check;
    h.raw("<section>\n<h2>Gravity check</h2>\n<p>");
    h.text(&format!(
        "With the calibrated model, g_p = |K⁻¹ (U − U0)| at each of the test's {} attitudes \
         must be within ±g_adm = ±{:.1} µg ({} g) of local g (method.md section 5). \
         Worst |g_p − g|: {:.2} µg ({} m/s²).",
        check.attitudes.len(),
        check.g_admissible_g * MICRO,
        sci(check.g_admissible_g),
        check.worst_deviation_g * MICRO,
        sci(check.worst_deviation_g * check.g_mps2)
    ));
    h.raw("</p>\n");
    h.raw(svg);
    h.raw("\n<table class=\"compact\" id=\"gravity-table\">\n<tr><th class=\"num\">#</th>");
    h.raw("<th>Stop</th><th class=\"num\">|a| (g)</th><th class=\"num\">|g_p| − g (µg)</th>");
    h.raw("<th class=\"num\">|g_p| − g (m/s²)</th><th>Within band</th></tr>\n");
    for (i, a) in check.attitudes.iter().enumerate() {
        h.raw("<tr>");
        h.num(&(i + 1).to_string());
        h.cell(&stop_label(readings, i + 1));
        h.num(&format!("{:.9}", a.magnitude_g));
        h.num(&format!("{:+.2}", a.deviation_g * MICRO));
        h.num(&sci(a.deviation_mps2));
        if a.pass {
            h.raw("<td class=\"pass\">yes</td>");
        } else {
            h.raw("<td class=\"fail\">NO</td>");
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n</section>\n");
}

fn comparison(h: &mut Html, this: &SolutionReport, label: &str, other: &SolutionReport, svg: &str) {
    h.raw("<section>\n<h2>");
    h.text(&format!("Comparison with {label}"));
    h.raw("</h2>\n<table id=\"comparison\">\n<tr><th></th><th>This result</th><th>");
    h.text(label);
    h.raw("</th></tr>\n");
    let row = |h: &mut Html, name: &str, a: String, b: String| {
        h.raw("<tr>");
        h.raw("<th>");
        h.text(name);
        h.raw("</th>");
        h.num(&a);
        h.num(&b);
        h.raw("</tr>\n");
    };
    row(h, "Solver", this.solver.clone(), other.solver.clone());
    row(
        h,
        "Attitudes checked",
        this.gravity_check.attitudes.len().to_string(),
        other.gravity_check.attitudes.len().to_string(),
    );
    row(
        h,
        "Worst |g_p − g| (µg)",
        format!("{:.2}", this.gravity_check.worst_deviation_g * MICRO),
        format!("{:.2}", other.gravity_check.worst_deviation_g * MICRO),
    );
    row(
        h,
        "Admissible band (µg)",
        format!("±{:.1}", this.gravity_check.g_admissible_g * MICRO),
        format!("±{:.1}", other.gravity_check.g_admissible_g * MICRO),
    );
    let word = |r: &SolutionReport| if verdict(r) { "PASS" } else { "FAIL" }.to_string();
    row(h, "Gravity check", word(this), word(other));
    h.raw("</table>\n<p>");
    h.text(&format!(
        "Gravity check of {label}, on the same scale as the plot above:"
    ));
    h.raw("</p>\n");
    h.raw(svg);
    h.raw("\n<h3>Coefficients side by side</h3>\n<table class=\"compact\" id=\"comparison-coefficients\">\n");
    h.raw("<tr><th>Coefficient</th><th>Unit</th><th class=\"num\">This result</th>");
    h.raw("<th class=\"num\">");
    h.text(label);
    h.raw("</th><th class=\"num\">Difference</th></tr>\n");
    for (a, b) in coefficient_rows(this).iter().zip(coefficient_rows(other)) {
        h.raw("<tr>");
        h.cell(a.name);
        h.cell(a.unit);
        h.num(&a.value_text());
        h.num(&b.value_text());
        h.num(&sci(a.value - b.value));
        h.raw("</tr>\n");
    }
    h.raw("</table>\n</section>\n");
}

fn thermal(h: &mut Html, section: &ThermalSection, svgs: &[String; 3]) {
    let model = &section.model;
    let temperatures = sorted(section);
    h.raw("<section id=\"thermal\">\n<h2>Temperature calibration</h2>\n<p>");
    h.text(&format!(
        "The block was calibrated at {} temperatures, each solved on its own (how its stops' \
         temperatures were taken is said below); across them each coefficient is modelled as a polynomial in ΔT = T − T_ref, T_ref = {} °C, of the \
         lowest degree the data need.",
        temperatures.len(),
        celsius(model.reference_c)
    ));
    h.raw("</p>\n<p class=\"range\" id=\"thermal-range\">");
    h.text(&range_statement(model));
    h.raw("</p>\n<p class=\"muted\">");
    h.text(&margin_statement(model));
    h.raw("</p>\n<p id=\"thermal-temperatures\">");
    h.text(&temperatures_statement(section));
    h.raw("</p>\n");
    if let Some(rows) = slope_budget_rows(section) {
        h.raw("<h3>Each slope's standard uncertainty by component</h3>\n");
        h.raw("<table class=\"compact\" id=\"thermal-slope-budget\">\n<tr>");
        for (k, head) in slope_budget_headers(false).iter().enumerate() {
            h.raw(if k < 2 { "<th>" } else { "<th class=\"num\">" });
            h.text(head);
            h.raw("</th>");
        }
        h.raw("</tr>\n");
        for row in rows {
            h.raw("<tr>");
            for (k, cell) in row.iter().enumerate() {
                if k < 2 {
                    h.cell(cell);
                } else {
                    h.num(cell);
                }
            }
            h.raw("</tr>\n");
        }
        h.raw(
            "</table>\n<p class=\"muted\">Each temperature component's share is what it \
               adds alone to the slope's standard uncertainty from the readings, in quadrature; \
               the combined value is the model's own (1 σ).</p>\n",
        );
    }

    h.raw("<h3>Coefficients at each temperature</h3>\n");
    h.raw("<table class=\"compact\" id=\"thermal-coefficients\">\n<tr><th>Coefficient</th>");
    h.raw("<th>Unit</th>");
    for t in &temperatures {
        h.raw("<th class=\"num\">");
        h.text(&format!("set point {} °C", celsius(t.set_point_c)));
        h.raw("<br>");
        h.text(&format!("block {} °C", celsius(t.temperature_c)));
        h.raw("</th>");
    }
    h.raw("</tr>\n");
    let values: Vec<[f64; 12]> = temperatures
        .iter()
        .map(|t| coefficient_values(&t.report.coefficients))
        .collect();
    let stds: Vec<Option<[f64; 12]>> = temperatures
        .iter()
        .map(|t| t.report.std.as_ref().map(coefficient_values))
        .collect();
    for (i, name) in trical_solver::model::COEFFICIENT_NAMES.iter().enumerate() {
        h.raw("<tr>");
        h.cell(name);
        h.cell(coefficient_unit(i));
        for (v, s) in values.iter().zip(&stds) {
            h.raw("<td class=\"num\">");
            h.text(&format!("{:+.8}", v[i]));
            if let Some(s) = s {
                h.raw("<span class=\"u\">");
                h.text(&format!("u {}", sci(s[i])));
                h.raw("</span>");
            }
            h.raw("</td>");
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<p class=\"muted\">Under each value its standard uncertainty u (1 σ), ");
    h.raw("when the estimator gives one.</p>\n");

    h.raw("<h3>Gravity check at each temperature</h3>\n<table id=\"thermal-gravity\">\n<tr>");
    h.raw("<th class=\"num\">Set point (°C)</th><th class=\"num\">Block (°C), u</th>");
    h.raw("<th class=\"num\">Attitudes</th><th class=\"num\">Worst |g_p − g| (µg)</th>");
    h.raw("<th class=\"num\">Band (µg)</th><th>Gravity check</th></tr>\n");
    for t in &temperatures {
        let check = &t.report.gravity_check;
        h.raw("<tr>");
        h.num(&celsius(t.set_point_c));
        h.num(&match t.temperature_std_c {
            Some(u) => format!("{} (u {u:.3})", celsius(t.temperature_c)),
            None => celsius(t.temperature_c),
        });
        h.num(&check.attitudes.len().to_string());
        h.num(&format!("{:.2}", check.worst_deviation_g * MICRO));
        h.num(&format!("±{:.1}", check.g_admissible_g * MICRO));
        let w = word(t);
        let _ = write!(h.0, "<td class=\"{}\">{w}</td>", w.to_lowercase());
        h.raw("</tr>\n");
    }
    h.raw("</table>\n");

    h.raw("<h3>Coefficients against temperature</h3>\n<p>");
    h.text(&format!(
        "Each plot shows the change from {}: the solved values with their ±1 σ bars (when the \
         estimator gives uncertainties), and the fitted models drawn over the calibrated range \
         only; the shaded regions lie outside it, where the model is not used.",
        anchor_words(model)
    ));
    h.raw("</p>\n");
    for svg in svgs {
        h.raw(svg);
        h.raw("\n");
    }

    h.raw("<h3>Temperature models</h3>\n<p>");
    h.text(&format!(
        "c(T) = c0 + c1 ΔT + c2 ΔT² + c3 ΔT³, ΔT = T − {} °C; u is the standard uncertainty of \
         each term; the residual is the solved value minus the model at each temperature.",
        celsius(model.reference_c)
    ));
    h.raw("</p>\n");
    for (id, base, range) in [
        ("thermal-models-u0", 0usize, 0..3usize),
        ("thermal-models-k", 3, 3..12),
        ("thermal-models-q", 12, 12..30),
    ] {
        let in_table =
            |(position, m): &(usize, &CoefficientModel)| range.contains(&model_index(m, *position));
        if !model.models.iter().enumerate().any(|pm| in_table(&pm)) {
            continue;
        }
        // Only as many term columns as the table's models have terms.
        let columns = model
            .models
            .iter()
            .enumerate()
            .filter(in_table)
            .map(|(_, m)| m.terms.len())
            .max()
            .unwrap_or(1)
            .clamp(1, MAX_TERMS);
        let _ = write!(
            h.0,
            "<table class=\"compact\" id=\"{id}\">\n<tr><th>Coefficient</th><th class=\"num\">Degree</th>"
        );
        for k in 0..columns {
            h.raw("<th class=\"num\">");
            h.text(&format!("c{k} ({})", term_unit(base, k)));
            h.raw("</th><th class=\"num\">u</th>");
        }
        h.raw("<th class=\"num\">");
        h.text(&format!("max |residual| ({})", coefficient_unit(base)));
        h.raw("</th><th>Degree chosen</th></tr>\n");
        for (_, m) in model.models.iter().enumerate().filter(in_table) {
            h.raw("<tr>");
            h.cell(&m.name);
            h.num(&m.degree.to_string());
            for k in 0..columns {
                match m.terms.get(k) {
                    Some(c) => {
                        h.num(&format!("{c:+.8e}"));
                        h.num(
                            &m.terms_std
                                .as_ref()
                                .and_then(|s| s.get(k))
                                .map(|&s| sci(s))
                                .unwrap_or_else(|| NOT_AVAILABLE.to_string()),
                        );
                    }
                    None => {
                        h.num("—");
                        h.num("—");
                    }
                }
            }
            h.num(&sci(worst_residual(m)));
            h.raw("<td class=\"choice\">");
            h.text(&m.choice);
            h.raw("</td>");
            h.raw("</tr>\n");
        }
        h.raw("</table>\n");
    }

    h.raw("<h3>Model warnings</h3>\n");
    let warnings = model.warnings();
    if warnings.is_empty() {
        h.raw("<p>None: every coefficient is explained by its model.</p>\n");
    } else {
        h.raw("<ul id=\"thermal-warnings\">\n");
        for w in &warnings {
            h.raw("<li class=\"warning\">");
            h.text(w);
            h.raw("</li>\n");
        }
        h.raw("</ul>\n");
    }
    h.raw("<p class=\"range\">");
    h.text(&range_statement(model));
    h.raw("</p>\n</section>\n");
}

fn residuals(h: &mut Html, cert: &Certificate, readings: Option<&[Reading]>, svg: Option<&str>) {
    let report = &cert.report;
    h.raw("<section>\n<h2>Residuals</h2>\n");
    let Some(svg) = svg else {
        h.raw("<p>No residuals: this result has no fit of its own (a check run measures with ");
        h.raw("coefficients found before).</p>\n</section>\n");
        return;
    };
    h.raw("<p>");
    let rms = report
        .residual_rms_v
        .map(|r| format!("{:.3} µV", r * MICRO))
        .unwrap_or_else(|| NOT_AVAILABLE.into());
    let chi = match report.chi_square {
        Some(chi) => format!(
            "chi-square {chi:.1} for {} degrees of freedom",
            report.degrees_of_freedom
        ),
        None => format!(
            "no chi-square (no stds recorded), {} degrees of freedom",
            report.degrees_of_freedom
        ),
    };
    h.text(&format!(
        "Measured minus model voltage of every stop used, per channel. RMS {rms}; {chi}."
    ));
    h.raw("</p>\n");
    h.raw(svg);
    h.raw("\n<h3>Outliers</h3>\n");
    if report.outliers.is_empty() {
        h.raw("<p>None flagged.</p>\n");
    } else {
        h.raw("<table id=\"outliers\">\n<tr><th>Row</th><th>Stop</th>");
        for c in CHANNELS {
            let _ = write!(h.0, "<th class=\"num\">{c} (σ)</th>");
        }
        for c in CHANNELS {
            let _ = write!(h.0, "<th class=\"num\">{c} (µV)</th>");
        }
        h.raw("<th>Excluded</th></tr>\n");
        for &row in &report.outliers {
            h.raw("<tr>");
            h.num(&row.to_string());
            h.cell(&stop_label(readings, row));
            match report.residuals.iter().find(|r| r.row == row) {
                Some(r) => {
                    for v in r.normalized {
                        h.num(&format!("{v:+.1}"));
                    }
                    for v in r.residual_v {
                        h.num(&format!("{:+.3}", v * MICRO));
                    }
                }
                None => {
                    for _ in 0..6 {
                        h.num("—");
                    }
                }
            }
            h.cell(if report.excluded.contains(&row) {
                "yes"
            } else {
                "no"
            });
            h.raw("</tr>\n");
        }
        h.raw("</table>\n");
    }
    h.raw("</section>\n");
}

fn drift(h: &mut Html, report: &SolutionReport) {
    h.raw("<section>\n<h2>Drift per pass</h2>\n");
    if report.drift.is_empty() {
        h.raw("<p>No pass has both position 1 and position 9.</p>\n</section>\n");
        return;
    }
    h.raw("<p>Full-turn difference U(position 9) − U(position 1): the same attitude a turn ");
    h.raw("apart, so ideally zero.</p>\n<table id=\"drift\">\n<tr><th>Mounting</th>");
    h.raw("<th class=\"num\">Pass</th>");
    for c in CHANNELS {
        let _ = write!(h.0, "<th class=\"num\">ΔU{c} (µV)</th>");
    }
    h.raw("</tr>\n");
    for d in &report.drift {
        h.raw("<tr>");
        h.cell(&d.mounting.to_string());
        h.num(&d.pass.to_string());
        for v in d.delta_v {
            h.num(&format!("{:+.3}", v * MICRO));
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n");
    if let Some((worst, mounting, pass, c)) = worst_drift(report) {
        let scale = report.coefficients.k_v_per_g[c][c].abs();
        h.raw("<p>");
        h.text(&format!(
            "Largest |ΔU|: {:.3} µV ({mounting} pass {pass}, channel {}){}.",
            worst * MICRO,
            CHANNELS[c],
            if scale > 0.0 {
                format!(", about {:.2} µg", worst / scale * MICRO)
            } else {
                String::new()
            }
        ));
        h.raw("</p>\n");
    }
    h.raw("</section>\n");
}

fn bench(h: &mut Html, report: &SolutionReport) {
    h.raw("<section>\n<h2>Mounting rotations and shaft tilt</h2>\n");
    let Some(rotations) = &report.mounting_rotation_arcsec else {
        h.text(&format!(
            "Not estimated: the {} estimator takes every mounting as nominal. The \
             mounting-aware estimator estimates them.",
            report.solver
        ));
        h.raw("\n</section>\n");
        return;
    };
    h.raw("<p>Rotation vector of the block away from each nominal mounting, block axes.</p>\n");
    h.raw("<table id=\"mountings\">\n<tr><th>Mounting</th>");
    for c in CHANNELS {
        let _ = write!(
            h.0,
            "<th class=\"num\">r{c} (arcsec)</th><th class=\"num\">u (arcsec)</th>"
        );
    }
    h.raw("</tr>\n");
    let stds = report.mounting_rotation_std_arcsec.as_ref();
    for (m, r) in rotations {
        let s = stds.and_then(|s| s.get(m));
        h.raw("<tr>");
        h.cell(m);
        for c in 0..3 {
            h.num(&format!("{:+.2}", r[c]));
            h.num(
                &s.map(|s| format!("{:.2}", s[c]))
                    .unwrap_or_else(|| NOT_AVAILABLE.into()),
            );
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n");
    if let Some(tilt) = report.shaft_tilt_arcsec {
        h.raw("<p>");
        h.text(&format!(
            "Shaft tilt: {tilt:+.2} arcsec (u {}).",
            report
                .shaft_tilt_std_arcsec
                .map(|s| format!("{s:.2} arcsec"))
                .unwrap_or_else(|| NOT_AVAILABLE.into())
        ));
        h.raw("</p>\n");
    }
    if let Some(summary) = crate::passport::AngleSummary::of(report) {
        for line in [&summary.overview, &summary.largest, &summary.verdict] {
            h.raw("<p>");
            h.text(line);
            h.raw("</p>\n");
        }
        if !summary.suspect.is_empty() {
            h.raw("<ul id=\"suspect-angles\">\n");
            for line in &summary.suspect {
                h.raw("<li>");
                h.text(line);
                h.raw("</li>\n");
            }
            h.raw("</ul>\n");
        }
    }
    if !report.undetermined.is_empty() {
        h.raw("<p>Held by the priors alone (the data do not determine them):</p>\n<ul>\n");
        for u in &report.undetermined {
            h.raw("<li>");
            h.text(u);
            h.raw("</li>\n");
        }
        h.raw("</ul>\n");
    }
    h.raw("</section>\n");
}

fn notes(h: &mut Html, cert: &Certificate) {
    let report = &cert.report;
    if report.notes.is_empty() && cert.notes.trim().is_empty() && report.excluded.is_empty() {
        return;
    }
    h.raw("<section>\n<h2>Notes</h2>\n<ul id=\"notes\">\n");
    for note in &report.notes {
        h.raw("<li>");
        h.text(note);
        h.raw("</li>\n");
    }
    if !report.excluded.is_empty() {
        let rows: Vec<String> = report.excluded.iter().map(|r| r.to_string()).collect();
        h.raw("<li>");
        h.text(&format!(
            "Rows excluded from this solution: {}.",
            rows.join(", ")
        ));
        h.raw("</li>\n");
    }
    if !cert.notes.trim().is_empty() {
        h.raw("<li>Operator's notes: <span class=\"operator-notes\">");
        h.text(cert.notes.trim());
        h.raw("</span></li>\n");
    }
    h.raw("</ul>\n</section>\n");
}
