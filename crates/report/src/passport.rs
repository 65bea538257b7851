//! The passport: the certificate as plain text for a terminal.

use std::fmt::Write as _;

use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;

use crate::certificate::{
    matched_readings, verdict, Certificate, TemperatureResult, ThermalSection,
};
use crate::format::second_order_rows;
use crate::format::{
    budget_rows, coefficient_rows, coefficient_values, dof_text, expanded_statement, sci,
    stop_label, tolerances_statement, worst_drift, BUDGET_COLUMNS, CHANNELS, COVERAGE_K, MICRO,
    NOT_AVAILABLE,
};
use crate::thermal::{
    celsius, coefficient_unit, main_temperature, margin_statement, model_index, range_statement,
    slope_budget_headers, slope_budget_rows, sorted, temperatures_statement, term_unit,
    verdict_reason, word, worst_residual, MAX_TERMS,
};

/// The passport's widest line, in characters (Unicode scalar values).
pub const PASSPORT_WIDTH: usize = 100;

/// Width of the labels of the key-value lines.
const LABEL: usize = 24;

/// The passport of `cert`: plain text, at most [`PASSPORT_WIDTH`] columns, every column header
/// with its unit. Sections: the header (unit, run, date, operator, plan, solver, site g,
/// instruments), the verdict, the 12 coefficients with their standard uncertainty `u` and
/// expanded uncertainty `U` (k = 2) (`n/a` when the estimator gives no covariance, as the
/// closed form), the K matrix, the non-orthogonality angles, the gravity check (worst
/// `|g_p - g|` against the admissible band, PASS or FAIL), the drift of each pass, the
/// mounting rotations (mounting-aware solutions), residuals and outliers, and notes.
///
/// A temperature calibration (a [`ThermalSection`]) adds the section "Temperature
/// calibration": each coefficient at each temperature (and its `u`), each temperature's
/// gravity check, every coefficient's model (degree, terms `c0..c3` with their units and
/// standard uncertainties, the largest residual, why this degree), the models' warnings and
/// the range of validity; the verdict is then [`Certificate::passed`]: PASS only when every
/// temperature's gravity check passed.
///
/// Free text (serial, operator, notes, instrument identities) is wrapped to the width and its
/// control characters replaced, so it cannot move the cursor or recolour a terminal.
pub fn passport_text(cert: &Certificate) -> String {
    let report = &cert.report;
    let readings = matched_readings(cert);
    let mut out = Text::default();

    out.title("CALIBRATION PASSPORT: TRIAXIAL ACCELEROMETER BLOCK", '=');
    out.kv("Certificate", &cert.certificate_id());
    if let Some(replaced) = &cert.admin.replaces {
        out.kv("Replaces certificate", replaced);
    }
    match &cert.admin.approval {
        Some(a) => out.kv("Status", &format!("approved by {} at {}", a.by, a.at_utc)),
        None => out.kv("Status", "DRAFT: not approved, not issued"),
    }
    out.kv("Unit serial", &cert.unit_serial);
    out.kv("Run", &cert.run_id);
    out.kv("Created (UTC)", &cert.created_utc);
    out.kv("Operator", &cert.operator);
    let stops = if cert.readings.is_empty() {
        String::new()
    } else {
        format!(" ({} stops)", cert.readings.len())
    };
    out.kv("Plan", &format!("{}{stops}", cert.plan_name));
    out.kv("Solver", &report.solver);
    out.kv("Site", &cert.site);
    out.kv("Local g (m/s^2)", &format!("{:.6}", cert.g_mps2));
    if (cert.g_mps2 - report.g_mps2).abs() > 1e-9 {
        out.kv(
            "WARNING",
            &format!(
                "the solution used g = {:.6} m/s^2, not the site's value",
                report.g_mps2
            ),
        );
    }
    out.kv("Run state", &cert.state);
    if let Some(from) = &cert.coefficients_from_run {
        out.kv("Coefficients of run", from);
    }
    if cert.instruments.is_empty() {
        out.kv("Instruments", "none recorded");
    } else {
        for (i, (role, identity)) in cert.instruments.iter().enumerate() {
            let label = if i == 0 { "Instruments" } else { "" };
            out.kv(label, &format!("{role}: {identity}"));
        }
    }
    if !cert.daemon_version.is_empty() {
        out.kv("Software", &cert.daemon_version);
    }
    administration_section(&mut out, cert);
    out.blank();

    // The verdict, where nobody can miss it.
    let check = &report.gravity_check;
    let band_ug = check.g_admissible_g * MICRO;
    let failing = check.attitudes.iter().filter(|a| !a.pass).count();
    let verdict_line = if let Some(section) = &cert.thermal {
        format!(
            "RESULT: {}. {}",
            if cert.passed() { "PASS" } else { "FAIL" },
            verdict_reason(cert, section, "+/-")
        )
    } else if verdict(report) {
        format!(
            "RESULT: PASS. |g_p - g| is within +/-{band_ug:.1} µg at all {} attitudes (worst {:.2} µg).",
            check.attitudes.len(),
            check.worst_deviation_g * MICRO
        )
    } else if check.attitudes.is_empty() {
        "RESULT: FAIL. No attitude was checked against gravity.".to_string()
    } else {
        format!(
            "RESULT: FAIL. |g_p - g| exceeds +/-{band_ug:.1} µg at {failing} of {} attitudes (worst {:.2} µg).",
            check.attitudes.len(),
            check.worst_deviation_g * MICRO
        )
    };
    out.boxed(&verdict_line);
    if let Some(section) = &cert.thermal {
        let warnings = section.model.warnings().len();
        if warnings > 0 {
            out.para(&format!(
                "The temperature models carry {warnings} warning{} (listed under Temperature \
                 calibration); they do not change the verdict, which is the gravity check's.",
                if warnings == 1 { "" } else { "s" }
            ));
        }
    }
    if cert.state != "completed" {
        out.para(&format!(
            "Note: the run is {}, not completed; this is not a calibration of record.",
            cert.state
        ));
    }
    out.blank();

    // Coefficients.
    out.title(
        "Coefficients (model 1: U = U0 + K a, a in units of local g)",
        '-',
    );
    if let Some(section) = &cert.thermal {
        let reference = celsius(section.model.reference_c);
        match main_temperature(cert) {
            Some(t) => out.para(&format!(
                "The solution at {} °C (set point {} °C), the temperature nearest T_ref = \
                 {reference} °C; every temperature and the temperature models are under \
                 Temperature calibration.",
                celsius(t.temperature_c),
                celsius(t.set_point_c)
            )),
            None => out.para(&format!(
                "The main solution of a temperature calibration (T_ref = {reference} °C); every \
                 temperature and the temperature models are under Temperature calibration."
            )),
        }
    }
    out.line(format!(
        "  {:<6} {:<5} {:>16} {:>14} {:>5} {:>14}",
        "name", "unit", "value", "u", "k", "U"
    ));
    for row in coefficient_rows(report) {
        let unit = format!("({})", row.unit);
        out.line(format!(
            "  {:<6} {:<5} {:>16} {:>14} {:>5} {:>14}",
            row.name,
            unit,
            row.value_text(),
            row.u_text(),
            row.k_text(),
            row.expanded_text()
        ));
    }
    if let Some(statement) = expanded_statement(report) {
        out.para(&statement);
        if let Some(rows) = budget_rows(report) {
            out.blank();
            out.line("  Uncertainty budget (each source's standard uncertainty, unit of the coefficient)".to_string());
            let mut header = format!("  {:<5}", "");
            for (_, h) in BUDGET_COLUMNS {
                header.push_str(&format!(" {:>8}", short_header(h)));
            }
            header.push_str(&format!(" {:>6}", "nu_eff"));
            out.line(header);
            for row in rows {
                let mut line = format!("  {:<5}", row.name);
                for part in &row.parts {
                    line.push_str(&format!(
                        " {:>8}",
                        part.map(|v| format!("{v:.1e}"))
                            .unwrap_or_else(|| "-".into())
                    ));
                }
                line.push_str(&format!(" {:>6}", dof_text(row.nu_eff)));
                out.line(line);
            }
            if let Some(t) = tolerances_statement(report) {
                out.para(&t);
            }
        }
    } else if report.std.is_some() {
        out.para(&format!(
            "u: standard uncertainty (1 sigma, from the estimator's covariance), in the unit of \
             the value; U = {COVERAGE_K} u, coverage factor k = {COVERAGE_K} (about 95 %)."
        ));
    } else {
        out.para(&format!(
            "u, U: {NOT_AVAILABLE}: the {} estimator gives no covariance, so no uncertainty.",
            report.solver
        ));
    }
    if let Some(rows) = second_order_rows(report) {
        out.blank();
        out.line("  Second-order terms (V/g^2), model second-order".to_string());
        out.line(format!("  {:<6} {:>14} {:>14}", "term", "value", "u"));
        for (name, value, u) in rows {
            out.line(format!(
                "  {name:<6} {value:>+14.3e} {:>14}",
                u.map(sci).unwrap_or_else(|| "fixed".to_string())
            ));
        }
        out.para(trical_solver::second_order::CONVENTION);
    }
    if let Some(selection) = &report.model_selection {
        out.para(&selection.describe());
    }
    out.blank();
    out.line("  K matrix (V/g): row = channel, column = block axis".to_string());
    let values = coefficient_values(&report.coefficients);
    out.line(format!(
        "  {:<9} {:>14} {:>14} {:>14}",
        "", "axis x", "axis y", "axis z"
    ));
    for (i, channel) in CHANNELS.iter().enumerate() {
        out.line(format!(
            "  {:<9} {:>+14.8} {:>+14.8} {:>+14.8}",
            format!("channel {channel}"),
            values[3 + 3 * i],
            values[4 + 3 * i],
            values[5 + 3 * i]
        ));
    }
    out.blank();

    out.title("Non-orthogonality angles (arcsec)", '-');
    out.line(format!("  {:<10} {:>12}", "angle", "value (\")"));
    for (name, value) in &report.non_orthogonality_arcsec {
        out.line(format!("  {name:<10} {value:>+12.2}"));
    }
    out.blank();

    gravity_section(&mut out, cert, readings);
    drift_section(&mut out, report);
    mounting_section(&mut out, report);
    residual_section(&mut out, cert);
    comparison_section(&mut out, cert);
    if let Some(section) = &cert.thermal {
        thermal_section(&mut out, section);
    }

    let mut notes: Vec<String> = report.notes.clone();
    if !cert.notes.trim().is_empty() {
        notes.push(format!("Operator's notes: {}", cert.notes.trim()));
    }
    if !notes.is_empty() {
        out.title("Notes", '-');
        for note in &notes {
            out.bullet(note);
        }
        out.blank();
    }
    out.0
}

/// The clause 7.8 lines: laboratory, customer, item, dates, conditions, traceability and the
/// statements, wrapped to the width.
fn administration_section(out: &mut Text, cert: &Certificate) {
    let admin = &cert.admin;
    let lab = &admin.laboratory;
    let stated = |s: &str| {
        if s.trim().is_empty() {
            "not stated".to_string()
        } else {
            s.to_string()
        }
    };
    out.kv(
        "Laboratory",
        &if lab.name.is_empty() {
            "not configured ([lab] of tricald's configuration)".to_string()
        } else {
            let address: Vec<&str> = [&lab.street, &lab.post_code, &lab.city, &lab.country_code]
                .into_iter()
                .map(String::as_str)
                .filter(|s| !s.is_empty())
                .collect();
            format!("{}, {}", lab.name, stated(&address.join(", ")))
        },
    );
    if let Some(id) = &lab.accreditation_id {
        out.kv("Accreditation", id);
    }
    match &admin.customer {
        Some(c) => out.kv(
            "Customer",
            &format!(
                "{}, {} (order {})",
                stated(&c.name),
                stated(&c.address),
                stated(&c.order_reference)
            ),
        ),
        None => out.kv("Customer", "in-house calibration"),
    }
    out.kv(
        "Item",
        &format!(
            "manufacturer {}, model {}, serial {}; condition: {}",
            stated(&admin.item.manufacturer),
            stated(&admin.item.model),
            cert.unit_serial,
            stated(&admin.item.condition)
        ),
    );
    let (begin, end) = cert.performance_dates();
    out.kv(
        "Dates",
        &format!(
            "received {}, performed {begin} to {end}, {}",
            admin.receipt_date.as_deref().unwrap_or("not stated"),
            cert.issue_date()
                .map(|d| format!("issued {d}"))
                .unwrap_or_else(|| "not issued (draft)".to_string())
        ),
    );
    if let Some((min, mean, max)) = cert.block_temperature_c() {
        out.kv(
            "Block temperature",
            &format!("min {min:.2} °C, mean {mean:.2} °C, max {max:.2} °C"),
        );
    }
    for (i, t) in admin.traceability.iter().enumerate() {
        let label = if i == 0 { "Traceability" } else { "" };
        let overdue = if t.overdue_on(&begin) { " OVERDUE" } else { "" };
        out.kv(
            label,
            &format!(
                "{}: certificate {} by {}, due {}{overdue}",
                t.role,
                stated(&t.certificate_id),
                stated(&t.calibrated_by),
                stated(&t.due_date)
            ),
        );
    }
    for t in cert.overdue_instruments() {
        out.kv(
            "WARNING",
            &format!(
                "the {} was past its calibration due date ({}) when the calibration was \
                 performed",
                t.role, t.due_date
            ),
        );
    }
    for d in &admin.deviations {
        out.kv("Deviation", d);
    }
    out.kv("Statement", crate::admin::ITEM_ONLY_STATEMENT);
    out.kv("", crate::admin::DECISION_RULE);
}

fn gravity_section(
    out: &mut Text,
    cert: &Certificate,
    readings: Option<&[trical_solver::Reading]>,
) {
    let check = &cert.report.gravity_check;
    out.title(
        "Gravity check (method.md section 5): |g_p - g| at every attitude",
        '-',
    );
    out.kv("Attitudes checked", &check.attitudes.len().to_string());
    out.kv(
        "Admissible band (µg)",
        &format!(
            "+/-{:.1} (+/-{} g)",
            check.g_admissible_g * MICRO,
            sci(check.g_admissible_g)
        ),
    );
    let worst = check
        .attitudes
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.deviation_g.abs().total_cmp(&b.1.deviation_g.abs()));
    if let Some((i, a)) = worst {
        out.kv(
            "Worst |g_p - g| (µg)",
            &format!(
                "{:.2} ({} m/s^2) at attitude {}: {}",
                check.worst_deviation_g * MICRO,
                sci(a.deviation_mps2.abs()),
                i + 1,
                stop_label(readings, i + 1)
            ),
        );
    }
    let failing: Vec<usize> = check
        .attitudes
        .iter()
        .enumerate()
        .filter(|(_, a)| !a.pass)
        .map(|(i, _)| i + 1)
        .collect();
    out.kv("Outside the band", &failing.len().to_string());
    for &i in failing.iter().take(12) {
        let a = &check.attitudes[i - 1];
        out.kv(
            "",
            &format!(
                "attitude {i} ({}): {:+.2} µg",
                stop_label(readings, i),
                a.deviation_g * MICRO
            ),
        );
    }
    if failing.len() > 12 {
        out.kv("", &format!("... and {} more", failing.len() - 12));
    }
    out.kv(
        "Gravity check",
        if verdict(&cert.report) {
            "PASS"
        } else {
            "FAIL"
        },
    );
    out.blank();
}

fn drift_section(out: &mut Text, report: &SolutionReport) {
    out.title(
        "Drift per pass: U(position 9) - U(position 1), a full turn apart",
        '-',
    );
    if report.drift.is_empty() {
        out.para("No pass has both position 1 and position 9.");
        out.blank();
        return;
    }
    out.line(format!(
        "  {:<8} {:>4} {:>12} {:>12} {:>12}",
        "mounting", "pass", "dUx (µV)", "dUy (µV)", "dUz (µV)"
    ));
    for d in &report.drift {
        out.line(format!(
            "  {:<8} {:>4} {:>+12.3} {:>+12.3} {:>+12.3}",
            d.mounting.to_string(),
            d.pass,
            d.delta_v[0] * MICRO,
            d.delta_v[1] * MICRO,
            d.delta_v[2] * MICRO
        ));
    }
    if let Some((worst, mounting, pass, c)) = worst_drift(report) {
        let scale = report.coefficients.k_v_per_g[c][c];
        let in_ug = if scale.abs() > 0.0 {
            format!(
                " (about {:.2} µg on channel {})",
                worst / scale.abs() * MICRO,
                CHANNELS[c]
            )
        } else {
            String::new()
        };
        out.para(&format!(
            "Largest |dU|: {:.3} µV, {mounting} pass {pass}, channel {}{in_ug}.",
            worst * MICRO,
            CHANNELS[c]
        ));
    }
    out.blank();
}

fn mounting_section(out: &mut Text, report: &SolutionReport) {
    let Some(rotations) = &report.mounting_rotation_arcsec else {
        return;
    };
    out.title("Bench errors estimated (mounting-aware solution)", '-');
    out.line(format!(
        "  {:<8} {:>10} {:>8} {:>10} {:>8} {:>10} {:>8}",
        "mounting", "rx (\")", "u (\")", "ry (\")", "u (\")", "rz (\")", "u (\")"
    ));
    let stds = report.mounting_rotation_std_arcsec.as_ref();
    for (m, r) in rotations {
        let s = stds.and_then(|s| s.get(m));
        let u = |c: usize| {
            s.map(|s| format!("{:.2}", s[c]))
                .unwrap_or_else(|| NOT_AVAILABLE.into())
        };
        out.line(format!(
            "  {:<8} {:>+10.2} {:>8} {:>+10.2} {:>8} {:>+10.2} {:>8}",
            m,
            r[0],
            u(0),
            r[1],
            u(1),
            r[2],
            u(2)
        ));
    }
    out.para("Rotation vector of the block away from each nominal mounting, block axes.");
    if let Some(tilt) = report.shaft_tilt_arcsec {
        let u = report
            .shaft_tilt_std_arcsec
            .map(|s| format!("{s:.2}"))
            .unwrap_or_else(|| NOT_AVAILABLE.into());
        out.kv("Shaft tilt (\")", &format!("{tilt:+.2}, u {u}"));
    }
    angle_lines(out, report);
    if !report.undetermined.is_empty() {
        out.para("Held by the priors alone (the data do not determine them):");
        for u in &report.undetermined {
            out.bullet(u);
        }
    }
    out.blank();
}

/// The stops' angle corrections (errors in variables) in words, for the passport and the
/// certificate: their spread against the encoder's prior, the largest, and every suspect stop.
pub(crate) struct AngleSummary {
    /// How many stops were corrected and by how much, arc-seconds.
    pub overview: String,
    /// The largest correction in sigma.
    pub largest: String,
    /// What follows, or that no stop is suspect.
    pub verdict: String,
    /// One line per suspect stop.
    pub suspect: Vec<String>,
}

impl AngleSummary {
    /// The summary of a mounting-aware result; `None` when no angle was estimated.
    pub(crate) fn of(report: &SolutionReport) -> Option<Self> {
        let corrections = &report.angle_corrections;
        let summary = trical_solver::estimate::angles::CorrectionSummary::of(corrections)?;
        let largest = summary.largest;
        let suspect: Vec<String> = corrections
            .iter()
            .filter(|c| c.suspect)
            .map(|c| {
                format!(
                    "row {}: {:+.2} arcsec ({:.1} sigma)",
                    c.row,
                    c.correction_arcsec,
                    c.normalized.abs()
                )
            })
            .collect();
        Some(AngleSummary {
            overview: format!(
                "{} stop angles corrected from the voltages (errors in variables): RMS {:.2} \
                 arcsec against the encoder's {:.2} arcsec, u after {:.2} arcsec.",
                summary.count, summary.rms_arcsec, summary.prior_arcsec, summary.std_arcsec
            ),
            largest: format!(
                "Largest correction: row {}, {:+.2} arcsec ({:.1} sigma of the encoder's noise).",
                largest.row,
                largest.correction_arcsec,
                largest.normalized.abs()
            ),
            verdict: if suspect.is_empty() {
                "No stop's angle is beyond the encoder's noise.".to_string()
            } else {
                format!(
                    "Suspect angles (correction beyond {} sigma of the encoder's noise: a \
                     slipped head or a misread encoder):",
                    trical_solver::estimate::ANGLE_SUSPECT_SIGMA
                )
            },
            suspect,
        })
    }
}

fn angle_lines(out: &mut Text, report: &SolutionReport) {
    let Some(summary) = AngleSummary::of(report) else {
        return;
    };
    out.para(&summary.overview);
    out.para(&summary.largest);
    out.para(&summary.verdict);
    for line in &summary.suspect {
        out.bullet(line);
    }
}

fn residual_section(out: &mut Text, cert: &Certificate) {
    let report = &cert.report;
    let readings = matched_readings(cert);
    out.title("Residuals and outliers", '-');
    if report.residuals.is_empty() {
        out.para("No residuals: this result has no fit of its own (a check run measures with coefficients found before).");
        out.blank();
        return;
    }
    out.kv(
        "Residual RMS (µV)",
        &report
            .residual_rms_v
            .map(|r| format!("{:.3}", r * MICRO))
            .unwrap_or_else(|| NOT_AVAILABLE.into()),
    );
    out.kv(
        "Chi-square / dof",
        &match report.chi_square {
            Some(chi) => format!("{chi:.1} / {}", report.degrees_of_freedom),
            None => format!(
                "{NOT_AVAILABLE} / {} (no stds recorded)",
                report.degrees_of_freedom
            ),
        },
    );
    if report.outliers.is_empty() {
        out.kv("Outliers", "none");
    } else {
        for (i, &row) in report.outliers.iter().enumerate() {
            let normalized = report
                .residuals
                .iter()
                .find(|r| r.row == row)
                .map(|r| {
                    format!(
                        ": {:+.1} {:+.1} {:+.1} sigma",
                        r.normalized[0], r.normalized[1], r.normalized[2]
                    )
                })
                .unwrap_or_default();
            out.kv(
                if i == 0 { "Outliers" } else { "" },
                &format!("{}{normalized}", stop_label(readings, row)),
            );
        }
    }
    if !report.excluded.is_empty() {
        let rows: Vec<String> = report
            .excluded
            .iter()
            .map(|&r| stop_label(readings, r))
            .collect();
        out.kv("Excluded from the fit", &rows.join("; "));
    }
    out.blank();
}

fn comparison_section(out: &mut Text, cert: &Certificate) {
    let Some((label, other)) = &cert.comparison else {
        return;
    };
    out.title(&format!("Comparison with {label}"), '-');
    out.line(format!(
        "  {:<22} {:>16} {:>16}",
        "", "this result", "comparison"
    ));
    let this = &cert.report;
    let pair = |name: &str, a: String, b: String, out: &mut Text| {
        out.line(format!("  {name:<22} {a:>16} {b:>16}"));
    };
    pair("solver", this.solver.clone(), other.solver.clone(), out);
    pair(
        "attitudes",
        this.gravity_check.attitudes.len().to_string(),
        other.gravity_check.attitudes.len().to_string(),
        out,
    );
    pair(
        "worst |g_p - g| (µg)",
        format!("{:.2}", this.gravity_check.worst_deviation_g * MICRO),
        format!("{:.2}", other.gravity_check.worst_deviation_g * MICRO),
        out,
    );
    pair(
        "band (µg)",
        format!("+/-{:.1}", this.gravity_check.g_admissible_g * MICRO),
        format!("+/-{:.1}", other.gravity_check.g_admissible_g * MICRO),
        out,
    );
    pair(
        "gravity check",
        if verdict(this) { "PASS" } else { "FAIL" }.into(),
        if verdict(other) { "PASS" } else { "FAIL" }.into(),
        out,
    );
    out.blank();
    out.line(format!(
        "  {:<6} {:<5} {:>16} {:>16} {:>16}",
        "name", "unit", "this", "comparison", "difference"
    ));
    let a = coefficient_rows(this);
    let b = coefficient_rows(other);
    for (x, y) in a.iter().zip(&b) {
        out.line(format!(
            "  {:<6} {:<5} {:>16} {:>16} {:>16}",
            x.name,
            format!("({})", x.unit),
            x.value_text(),
            y.value_text(),
            sci(x.value - y.value)
        ));
    }
    out.blank();
}

/// Temperatures per block of the coefficient tables (each column 16 characters).
const TEMPERATURE_COLUMNS: usize = 5;

fn thermal_section(out: &mut Text, section: &ThermalSection) {
    let model = &section.model;
    let temperatures = sorted(section);
    out.title("Temperature calibration", '-');
    out.kv("Temperatures", &temperatures.len().to_string());
    out.kv("Reference T_ref (°C)", &celsius(model.reference_c));
    out.kv(
        "Calibrated range (°C)",
        &format!(
            "{} to {}",
            celsius(model.range_c[0]),
            celsius(model.range_c[1])
        ),
    );
    out.para(&range_statement(model));
    out.para(&margin_statement(model));
    out.para(&temperatures_statement(section));
    out.blank();
    if let Some(rows) = slope_budget_rows(section) {
        out.line(
            "  Each slope's standard uncertainty by component (in the row's unit)".to_string(),
        );
        let headers = slope_budget_headers(true);
        let widths: Vec<usize> = (0..headers.len())
            .map(|k| {
                rows.iter()
                    .map(|r| r[k].chars().count())
                    .chain([headers[k].chars().count()])
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let render = |cells: &[String]| {
            let mut line = String::from(" ");
            for (cell, w) in cells.iter().zip(&widths) {
                let _ = write!(line, " {cell:>w$}");
            }
            line
        };
        out.line(render(&headers));
        for row in &rows {
            out.line(render(row));
        }
        out.blank();
    }

    out.line("  Coefficients at each temperature (value in the row's unit)".to_string());
    let values: Vec<[f64; 12]> = temperatures
        .iter()
        .map(|t| coefficient_values(&t.report.coefficients))
        .collect();
    let stds: Option<Vec<[f64; 12]>> = temperatures
        .iter()
        .map(|t| t.report.std.as_ref().map(coefficient_values))
        .collect();
    for (block, chunk) in temperatures.chunks(TEMPERATURE_COLUMNS).enumerate() {
        let first = block * TEMPERATURE_COLUMNS;
        temperature_header(out, chunk);
        for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
            let mut line = format!("  {name:<6} {:<5}", format!("({})", coefficient_unit(i)));
            for v in &values[first..first + chunk.len()] {
                let _ = write!(line, " {:>+15.8}", v[i]);
            }
            out.line(line);
        }
        out.blank();
    }
    match &stds {
        Some(stds) => {
            out.line("  Standard uncertainty u (1 sigma) at each temperature".to_string());
            for (block, chunk) in temperatures.chunks(TEMPERATURE_COLUMNS).enumerate() {
                let first = block * TEMPERATURE_COLUMNS;
                temperature_header(out, chunk);
                for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
                    let mut line =
                        format!("  {name:<6} {:<5}", format!("({})", coefficient_unit(i)));
                    for s in &stds[first..first + chunk.len()] {
                        let _ = write!(line, " {:>15}", sci(s[i]));
                    }
                    out.line(line);
                }
                out.blank();
            }
        }
        None => {
            out.para(&format!(
                "u: {NOT_AVAILABLE} (the estimator gives no covariance at some temperature)."
            ));
            out.blank();
        }
    }

    out.line("  Gravity check at each temperature".to_string());
    out.line(format!(
        "  {:>12} {:>12} {:>9} {:>20} {:>12}  {}",
        "set pt (°C)", "block (°C)", "attitudes", "worst |g_p - g| (µg)", "band (µg)", "verdict"
    ));
    for t in &temperatures {
        let check = &t.report.gravity_check;
        out.line(format!(
            "  {:>12} {:>12} {:>9} {:>20.2} {:>12}  {}",
            celsius(t.set_point_c),
            celsius(t.temperature_c),
            check.attitudes.len(),
            check.worst_deviation_g * MICRO,
            format!("+/-{:.1}", check.g_admissible_g * MICRO),
            word(t)
        ));
    }
    out.blank();

    out.line(format!(
        "  Temperature models: c(T) = c0 + c1 dT + c2 dT^2 + c3 dT^3, dT = T - {} °C",
        celsius(model.reference_c)
    ));
    out.line(format!(
        "  {:<6} {:>3}  {:<4} {:>16} {:>12}  {}",
        "name", "deg", "term", "value", "u (1 sigma)", "unit"
    ));
    for (position, m) in model.models.iter().enumerate() {
        let index = model_index(m, position);
        for (k, term) in m.terms.iter().enumerate().take(MAX_TERMS) {
            let u = m
                .terms_std
                .as_ref()
                .and_then(|s| s.get(k))
                .map(|&s| sci(s))
                .unwrap_or_else(|| NOT_AVAILABLE.to_string());
            let (name, degree) = if k == 0 {
                (m.name.as_str(), m.degree.to_string())
            } else {
                ("", String::new())
            };
            out.line(format!(
                "  {name:<6} {degree:>3}  {:<4} {:>+16.8e} {u:>12}  {}",
                format!("c{k}"),
                term,
                term_unit(index, k)
            ));
        }
        out.indented(
            &format!(
                "max |residual| {} {}; {}",
                sci(worst_residual(m)),
                coefficient_unit(index),
                m.choice
            ),
            14,
        );
    }
    out.para(&range_statement(model));
    out.blank();

    let warnings = model.warnings();
    if warnings.is_empty() {
        out.kv(
            "Model warnings",
            "none: every coefficient is explained by its model",
        );
    } else {
        out.line(format!("  Model warnings ({})", warnings.len()));
        for w in &warnings {
            out.bullet(w);
        }
    }
    out.blank();
}

/// The two header lines of a coefficient-per-temperature table: set points and block
/// temperatures, degrees Celsius.
fn temperature_header(out: &mut Text, chunk: &[&TemperatureResult]) {
    let mut set = format!("  {:<12}", "set pt (°C)");
    let mut block = format!("  {:<12}", "block (°C)");
    for t in chunk {
        let _ = write!(set, " {:>15}", celsius(t.set_point_c));
        let _ = write!(block, " {:>15}", celsius(t.temperature_c));
    }
    out.line(set);
    out.line(block);
}

/// Replaces control characters (escape sequences, carriage returns, tabs) by spaces or `?`.
fn clean(text: &str) -> String {
    text.chars()
        .map(|c| match c {
            '\n' | '\t' | '\r' => ' ',
            c if c.is_control() => '?',
            c => c,
        })
        .collect()
}

/// Splits `text` into lines of at most `width` characters at spaces, breaking words longer
/// than the width.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut lines = Vec::new();
    let mut current = String::new();
    for word in clean(text).split(' ').filter(|w| !w.is_empty()) {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let used = current.chars().count();
            let gap = usize::from(used > 0);
            if used + gap + word.len() <= width {
                if gap == 1 {
                    current.push(' ');
                }
                current.extend(word.iter());
                break;
            }
            if used > 0 {
                lines.push(std::mem::take(&mut current));
                continue;
            }
            let rest = word.split_off(width);
            lines.push(word.iter().collect());
            word = rest;
        }
    }
    if !current.is_empty() || lines.is_empty() {
        lines.push(current);
    }
    lines
}

/// A passport under construction.
#[derive(Default)]
struct Text(String);

impl Text {
    /// Appends a line; one wider than [`PASSPORT_WIDTH`] (only absurd numbers make one) is
    /// broken, so the width holds whatever the values.
    fn line(&mut self, line: String) {
        let chars: Vec<char> = line.trim_end().chars().collect();
        for chunk in chars.chunks(PASSPORT_WIDTH) {
            let _ = writeln!(self.0, "{}", chunk.iter().collect::<String>());
        }
        if chars.is_empty() {
            self.0.push('\n');
        }
    }

    fn blank(&mut self) {
        self.0.push('\n');
    }

    fn title(&mut self, title: &str, underline: char) {
        for line in wrap(title, PASSPORT_WIDTH) {
            let n = line.chars().count();
            self.line(line);
            self.line(underline.to_string().repeat(n));
        }
    }

    /// `label : value`, the value wrapped with a hanging indent.
    fn kv(&mut self, label: &str, value: &str) {
        let sep = if label.is_empty() { "  " } else { ": " };
        let indent = 2 + LABEL + 2;
        for (i, part) in wrap(value, PASSPORT_WIDTH - indent).into_iter().enumerate() {
            if i == 0 {
                self.line(format!("  {label:<LABEL$}{sep}{part}"));
            } else {
                self.line(format!("{:indent$}{part}", ""));
            }
        }
    }

    fn para(&mut self, text: &str) {
        for part in wrap(text, PASSPORT_WIDTH - 2) {
            self.line(format!("  {part}"));
        }
    }

    /// `text` wrapped with every line indented by `indent` columns.
    fn indented(&mut self, text: &str, indent: usize) {
        for part in wrap(text, PASSPORT_WIDTH - indent) {
            self.line(format!("{:indent$}{part}", ""));
        }
    }

    fn bullet(&mut self, text: &str) {
        for (i, part) in wrap(text, PASSPORT_WIDTH - 4).into_iter().enumerate() {
            let mark = if i == 0 { "- " } else { "  " };
            self.line(format!("  {mark}{part}"));
        }
    }

    fn boxed(&mut self, text: &str) {
        let inner = PASSPORT_WIDTH - 4;
        let lines = wrap(text, inner);
        let width = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let rule = format!("+{}+", "-".repeat(width + 2));
        self.line(rule.clone());
        for l in lines {
            let pad = width - l.chars().count();
            self.line(format!("| {l}{} |", " ".repeat(pad)));
        }
        self.line(rule);
    }
}

/// A budget column's header cut to the passport's 8 columns.
fn short_header(header: &str) -> String {
    header.chars().take(8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_respects_the_width_and_keeps_every_word() {
        let text = "alpha beta gamma delta epsilon";
        let lines = wrap(text, 11);
        assert_eq!(lines, ["alpha beta", "gamma delta", "epsilon"]);
        let long = "x".repeat(25);
        assert_eq!(
            wrap(&long, 10),
            ["x".repeat(10), "x".repeat(10), "x".repeat(5)]
        );
        assert_eq!(wrap("", 10), [""]);
    }

    #[test]
    fn control_characters_are_neutralised() {
        assert_eq!(clean("a\u{1b}[31mb\nc"), "a?[31mb c");
    }
}
