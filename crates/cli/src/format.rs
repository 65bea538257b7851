//! Plain-text tables of solutions for the terminal.

use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;

/// Prints the coefficients, angles, residuals, outliers, drift, bench errors and the gravity
/// check of a solution; `lines` maps 1-based data rows to file lines.
pub fn print_solution(report: &SolutionReport, lines: &[u64]) {
    let values = flatten(&report.coefficients);
    match &report.uncertainty {
        Some(u) => {
            println!(
                "  coefficient   unit         value              u    nu_eff      k              U"
            );
            for (i, b) in u.budget.iter().enumerate().take(12) {
                println!(
                    "  {:<12}  {:<4} {:>+18.10}  {:>12.3e}  {:>8}  {:>5.2}  {:>13.3e}",
                    b.name,
                    b.unit,
                    values[i],
                    b.standard_uncertainty,
                    trical_solver::uncertainty::degrees_of_freedom_text(
                        b.effective_degrees_of_freedom
                    ),
                    b.coverage_factor,
                    b.expanded_uncertainty
                );
            }
            println!(
                "  u: combined standard uncertainty (type A and B); U = k u, k from Student's t for a\n  coverage probability of about {:.0} % (GUM)",
                u.coverage_probability * 100.0
            );
            if let Some(q) = &report.coefficients.second_order_v_per_g2 {
                println!("\nSecond-order terms (V/g^2), model {}:", report.model);
                println!("  term        value           u            U");
                for (c, row) in q.iter().enumerate() {
                    for (t, value) in row.iter().enumerate() {
                        let b = &u.budget[12 + 6 * c + t];
                        let text = if b.standard_uncertainty == 0.0 {
                            "(fixed by the convention)".to_string()
                        } else {
                            format!(
                                "{:>11.3e}  {:>11.3e}",
                                b.standard_uncertainty, b.expanded_uncertainty
                            )
                        };
                        println!("  {:<8} {value:>+12.3e}  {text}", b.name);
                    }
                }
            }
            print_budget(u);
        }
        None => {
            let stds = report.std.as_ref().map(flatten);
            println!("  coefficient   unit         value            std");
            for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
                let unit = if i < 3 { "V" } else { "V/g" };
                let std = stds
                    .as_ref()
                    .map(|s| format!("{:.3e}", s[i]))
                    .unwrap_or_else(|| "-".to_string());
                println!("  {name:<12}  {unit:<4} {:>+18.10}  {std:>12}", values[i]);
            }
        }
    }
    println!("\nNon-orthogonality angles (arc-seconds):");
    let angles: Vec<String> = report
        .non_orthogonality_arcsec
        .iter()
        .map(|(name, v)| format!("{name} {v:+8.2}"))
        .collect();
    println!("  {}", angles.join("   "));
    println!("\nResiduals:");
    if let Some(rms) = report.residual_rms_v {
        print!("  rms {rms:.3e} V");
    }
    match report.chi_square {
        Some(chi) => println!(
            ", chi-square {chi:.1} for {} degrees of freedom",
            report.degrees_of_freedom
        ),
        None => println!(
            " ({} degrees of freedom; no stds in the file, so no chi-square)",
            report.degrees_of_freedom
        ),
    }
    if report.outliers.is_empty() {
        println!("  outliers: none");
    } else {
        let rows: Vec<String> = report
            .outliers
            .iter()
            .map(|r| format!("row {r} (line {})", lines.get(r - 1).copied().unwrap_or(0)))
            .collect();
        println!("  outliers: {}", rows.join(", "));
    }
    if !report.excluded.is_empty() {
        println!("  excluded from this solution: rows {:?}", report.excluded);
    }
    if !report.drift.is_empty() {
        println!("\nDrift per pass (position 9 minus position 1, microvolts):");
        for d in &report.drift {
            println!(
                "  {} pass {}:  x {:+9.2}  y {:+9.2}  z {:+9.2}",
                d.mounting,
                d.pass,
                d.delta_v[0] * 1e6,
                d.delta_v[1] * 1e6,
                d.delta_v[2] * 1e6
            );
        }
    }
    if let Some(rotations) = &report.mounting_rotation_arcsec {
        println!("\nBench errors estimated (arc-seconds):");
        for (m, r) in rotations {
            let s = report
                .mounting_rotation_std_arcsec
                .as_ref()
                .and_then(|s| s.get(m))
                .copied()
                .unwrap_or([0.0; 3]);
            println!(
                "  {m} rotation  x {:+8.2} ± {:.2}   y {:+8.2} ± {:.2}   z {:+8.2} ± {:.2}",
                r[0], s[0], r[1], s[1], r[2], s[2]
            );
        }
        if let Some(t) = report.shaft_tilt_arcsec {
            println!(
                "  shaft tilt  {t:+8.2} ± {:.2}",
                report.shaft_tilt_std_arcsec.unwrap_or(0.0)
            );
        }
        if !report.angle_corrections.is_empty() {
            let suspect: Vec<String> = report
                .angle_corrections
                .iter()
                .filter(|c| c.suspect)
                .map(|c| {
                    format!(
                        "row {} (line {}) {:+.2}\" ({:.1} sigma)",
                        c.row,
                        lines.get(c.row - 1).copied().unwrap_or(0),
                        c.correction_arcsec,
                        c.normalized.abs()
                    )
                })
                .collect();
            println!(
                "  stop angles: {} corrected from the voltages; suspect (beyond {} sigma of the \
                 encoder's noise): {}",
                report.angle_corrections.len(),
                trical_solver::estimate::ANGLE_SUSPECT_SIGMA,
                if suspect.is_empty() {
                    "none".to_string()
                } else {
                    suspect.join(", ")
                }
            );
        }
        for u in &report.undetermined {
            println!("  not determined by the data: {u}");
        }
    }
    let check = &report.gravity_check;
    println!(
        "\nGravity check at the test's own {} attitudes: worst |g_p - g| = {:.3e} g ({:.3e} m/s^2), admissible {:.1e} g: {}",
        check.attitudes.len(),
        check.worst_deviation_g,
        check.worst_deviation_g * check.g_mps2,
        check.g_admissible_g,
        if check.pass { "PASS" } else { "FAIL" }
    );
    for note in &report.notes {
        println!("note: {note}");
    }
}

fn flatten(c: &trical_solver::report::CoefficientsReport) -> [f64; 12] {
    let mut out = [0.0; 12];
    out[..3].copy_from_slice(&c.u0_v);
    for i in 0..3 {
        out[3 + 3 * i..6 + 3 * i].copy_from_slice(&c.k_v_per_g[i]);
    }
    out
}

/// The GUM budget: each coefficient's contributions, largest first.
fn print_budget(u: &trical_solver::uncertainty::Uncertainty) {
    println!("\nUncertainty budget (standard uncertainty of each contribution, in the coefficient's unit):");
    for b in &u.budget {
        let parts: Vec<String> = b
            .contributions
            .iter()
            .filter(|c| c.standard_uncertainty >= 1e-3 * b.standard_uncertainty)
            .map(|c| {
                format!(
                    "{} {:.2e} ({:?}, {})",
                    c.source.description(),
                    c.standard_uncertainty,
                    c.evaluation,
                    c.distribution
                )
            })
            .collect();
        println!("  {:<4} {}", b.name, parts.join("; "));
    }
    let t = &u.tolerances;
    println!(
        "  type B from: alpha1 {}\" ({}), alpha2 {}\" ({}), alpha3 {}\" ({}), alpha4 {}\" (3 sigma), encoder noise {}\" and resolution {}\", voltmeters {}",
        t.shaft_tilt_arcsec,
        t.shaft_tilt_distribution.describe(),
        t.phi_zero_arcsec,
        t.phi_zero_distribution.describe(),
        t.bracket_arcsec,
        t.bracket_distribution.describe(),
        t.angle_setting_arcsec,
        t.encoder_noise_arcsec,
        t.encoder_resolution_arcsec,
        t.voltmeters
            .iter()
            .map(|m| {
                format!(
                    "{} ppm of reading + {} ppm of {} V ({})",
                    m.reading_ppm,
                    m.range_ppm,
                    m.range_v,
                    m.distribution.describe()
                )
            })
            .collect::<Vec<_>>()
            .join(" / ")
    );
}
