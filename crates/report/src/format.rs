//! What the passport and the certificate share: number formats, coefficient order and units,
//! stop labels.

use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::{CoefficientsReport, SolutionReport};
use trical_solver::uncertainty::{CoverageMethod, UncertaintySource};
use trical_solver::Reading;

/// Micro-units per unit (µg per g, µV per V).
pub(crate) const MICRO: f64 = 1e6;

/// Coverage factor of the expanded uncertainty.
pub(crate) const COVERAGE_K: f64 = 2.0;

/// Shown where the estimator gives no uncertainty.
pub(crate) const NOT_AVAILABLE: &str = "n/a";

/// The 12 coefficients in [`COEFFICIENT_NAMES`] order.
pub(crate) fn coefficient_values(c: &CoefficientsReport) -> [f64; 12] {
    let mut out = [0.0; 12];
    out[..3].copy_from_slice(&c.u0_v);
    for i in 0..3 {
        out[3 + 3 * i..6 + 3 * i].copy_from_slice(&c.k_v_per_g[i]);
    }
    out
}

/// One coefficient's row: name, unit, value, standard and expanded uncertainty.
pub(crate) struct CoefficientRow {
    pub name: &'static str,
    pub unit: &'static str,
    pub value: f64,
    pub u: Option<f64>,
    /// The coverage factor: the budget's (module `trical_solver::coverage`), else [`COVERAGE_K`].
    pub k: f64,
}

impl CoefficientRow {
    /// The value with eight decimals and a sign (10 nV, 10 nV/g); absurdly large values (a
    /// diverged solve) in scientific notation.
    pub fn value_text(&self) -> String {
        if self.value.abs() < 1e6 {
            format!("{:+.8}", self.value)
        } else {
            format!("{:+.8e}", self.value)
        }
    }

    /// `u` in scientific notation with three significant digits, or [`NOT_AVAILABLE`].
    pub fn u_text(&self) -> String {
        self.u.map(sci).unwrap_or_else(|| NOT_AVAILABLE.to_string())
    }

    /// `U = k u` in scientific notation, or [`NOT_AVAILABLE`].
    pub fn expanded_text(&self) -> String {
        self.u
            .map(|u| sci(self.k * u))
            .unwrap_or_else(|| NOT_AVAILABLE.to_string())
    }

    /// `k` with two decimals.
    pub fn k_text(&self) -> String {
        if self.u.is_some() {
            format!("{:.2}", self.k)
        } else {
            NOT_AVAILABLE.to_string()
        }
    }
}

/// The 12 rows of a report.
pub(crate) fn coefficient_rows(report: &SolutionReport) -> Vec<CoefficientRow> {
    let values = coefficient_values(&report.coefficients);
    let stds = report.std.as_ref().map(coefficient_values);
    let budget = report.uncertainty.as_ref().map(|u| &u.budget);
    COEFFICIENT_NAMES
        .iter()
        .enumerate()
        .map(|(i, &name)| CoefficientRow {
            name,
            unit: if i < 3 { "V" } else { "V/g" },
            value: values[i],
            u: budget
                .map(|b| b[i].standard_uncertainty)
                .or(stds.map(|s| s[i])),
            k: budget.map(|b| b[i].coverage_factor).unwrap_or(COVERAGE_K),
        })
        .collect()
}

/// The sources of a budget table's columns, with their short headers.
pub(crate) const BUDGET_COLUMNS: [(UncertaintySource, &str); 8] = [
    (UncertaintySource::Repeatability, "repeat A"),
    (UncertaintySource::ShaftTilt, "tilt a1"),
    (UncertaintySource::AngleZero, "zero a2"),
    (UncertaintySource::Bracket, "brack a3"),
    (UncertaintySource::AngleReading, "angle"),
    (UncertaintySource::VoltmeterX, "DMM Ux"),
    (UncertaintySource::VoltmeterY, "DMM Uy"),
    (UncertaintySource::VoltmeterZ, "DMM Uz"),
];

/// One row of the budget table: the coefficient, each column's contribution (`None`: none),
/// `u_c`, `nu_eff` (`None`: infinite), `k`, `U`.
pub(crate) struct BudgetRow<'a> {
    pub name: &'a str,
    pub unit: &'a str,
    pub parts: Vec<Option<f64>>,
    pub u: f64,
    pub nu_eff: Option<f64>,
    pub k: f64,
    pub expanded: f64,
}

/// The budget of `report` as table rows, when it has one.
pub(crate) fn budget_rows(report: &SolutionReport) -> Option<Vec<BudgetRow<'_>>> {
    let u = report.uncertainty.as_ref()?;
    Some(
        u.budget
            .iter()
            .map(|b| BudgetRow {
                name: &b.name,
                unit: &b.unit,
                parts: BUDGET_COLUMNS
                    .iter()
                    .map(|(source, _)| {
                        b.contributions
                            .iter()
                            .find(|c| c.source == *source)
                            .map(|c| c.standard_uncertainty)
                            // Below a thousandth of u it changes no digit of u: shown as none.
                            .filter(|v| *v >= 1e-3 * b.standard_uncertainty)
                    })
                    .collect(),
                u: b.standard_uncertainty,
                nu_eff: b.effective_degrees_of_freedom,
                k: b.coverage_factor,
                expanded: b.expanded_uncertainty,
            })
            .collect(),
    )
}

pub(crate) use trical_solver::uncertainty::degrees_of_freedom_text as dof_text;

/// The GUM's statement of the expanded uncertainty (EA-4/02 wording), naming the coefficients
/// whose coverage factor comes from the convolution of their budget's distributions.
pub(crate) fn expanded_statement(report: &SolutionReport) -> Option<String> {
    let u = report.uncertainty.as_ref()?;
    let convolved: Vec<&str> = u
        .budget
        .iter()
        .filter(|b| b.coverage_method == CoverageMethod::Convolution)
        .map(|b| b.name.as_str())
        .collect();
    let t_part = "for a t-distribution with nu_eff effective degrees of freedom \
                  (Welch-Satterthwaite)";
    let how_k = if convolved.is_empty() {
        format!("which {t_part} corresponds to")
    } else if convolved.len() == u.budget.len() {
        "which, from the convolution of the budget's distributions (GUM G.6.5, JCGM \
         101:2008: rectangular contributions shape the combined error, so k is below 2), \
         corresponds to"
            .to_string()
    } else {
        format!(
            "which {t_part}, and for {} (whose combined error rectangular contributions \
             shape, so k is below 2) from the convolution of the budget's distributions \
             (GUM G.6.5, JCGM 101:2008), corresponds to",
            convolved.join(", ")
        )
    };
    Some(format!(
        "The expanded uncertainty U is the combined standard uncertainty u (type A from the \
         readings' scatter, type B from the bench's tolerances, propagated through the {} \
         estimator) multiplied by the coverage factor k, {how_k} a coverage \
         probability of approximately {:.0} % (GUM, JCGM 100:2008).",
        report.solver,
        u.coverage_probability * 100.0
    ))
}

/// The tolerances behind the type B part, in one sentence.
pub(crate) fn tolerances_statement(report: &SolutionReport) -> Option<String> {
    let t = &report.uncertainty.as_ref()?.tolerances;
    let m = &t.voltmeters[0];
    let of = |d: trical_solver::uncertainty::BoundDistribution| format!(" ({})", d.describe());
    // One note after the three angles when they share a distribution, else one each.
    let (tilt, zero, bracket) = if t.shaft_tilt_distribution == t.bracket_distribution
        && t.phi_zero_distribution == t.bracket_distribution
    {
        (String::new(), String::new(), of(t.bracket_distribution))
    } else {
        (
            of(t.shaft_tilt_distribution),
            of(t.phi_zero_distribution),
            of(t.bracket_distribution),
        )
    };
    Some(format!(
        "Type B from the bench's tolerances: shaft tilt alpha1 +-{}\"{tilt}, zero of the angle \
         alpha2 +-{}\"{zero}, bracket alpha3 +-{}\" per axis{bracket}; angle setting alpha4 {}\" \
         (3 sigma); encoder noise {}\" (1 sigma) and resolution {}\"; voltmeters +-({} ppm of \
         reading + {} ppm of the {} V range) ({}{}).",
        t.shaft_tilt_arcsec,
        t.phi_zero_arcsec,
        t.bracket_arcsec,
        t.angle_setting_arcsec,
        t.encoder_noise_arcsec,
        t.encoder_resolution_arcsec,
        m.reading_ppm,
        m.range_ppm,
        m.range_v,
        m.distribution.describe(),
        if t.shared_voltmeter {
            ", one voltmeter for every channel"
        } else {
            ", one per channel"
        }
    ))
}

/// Scientific notation with three significant digits (`1.23e-7`).
pub(crate) fn sci(v: f64) -> String {
    format!("{v:.2e}")
}

/// `M1 pass 2 pos 3 (90°)` for 1-based `row`, or `row 12` without readings.
pub(crate) fn stop_label(readings: Option<&[Reading]>, row: usize) -> String {
    match readings.and_then(|r| r.get(row.wrapping_sub(1))) {
        Some(r) => format!(
            "{} pass {} pos {} ({}°)",
            r.mounting,
            r.pass,
            r.position,
            trim_float(r.phi_set_deg)
        ),
        None => format!("row {row}"),
    }
}

/// The first row (1-based) of each mounting, in order: where the plots draw a divider.
pub(crate) fn mounting_starts(readings: Option<&[Reading]>) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = Vec::new();
    for (i, r) in readings.unwrap_or(&[]).iter().enumerate() {
        let name = r.mounting.to_string();
        if out.last().map(|(_, m)| m != &name).unwrap_or(true) {
            out.push((i + 1, name));
        }
    }
    out
}

/// A float without trailing zeros (`90`, `22.5`).
pub(crate) fn trim_float(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// The largest magnitude among the drift deltas, volts, with its mounting, pass and channel.
pub(crate) fn worst_drift(report: &SolutionReport) -> Option<(f64, String, u32, usize)> {
    report
        .drift
        .iter()
        .flat_map(|d| (0..3).map(move |c| (d.delta_v[c].abs(), d.mounting.to_string(), d.pass, c)))
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

/// `x`, `y`, `z`.
pub(crate) const CHANNELS: [&str; 3] = ["x", "y", "z"];

/// The second-order terms as rows `(name, value, u)` (`u` `None` where the convention or the
/// plan fixes the term), when the model is second-order.
pub(crate) fn second_order_rows(
    report: &SolutionReport,
) -> Option<Vec<(String, f64, Option<f64>)>> {
    let q = report.coefficients.second_order_v_per_g2?;
    let names = trical_solver::second_order::term_names();
    let budget = report.uncertainty.as_ref().map(|u| &u.budget);
    Some(
        (0..18)
            .map(|k| {
                let value = q[k / 6][k % 6];
                let u = budget
                    .and_then(|b| b.get(12 + k))
                    .map(|b| b.standard_uncertainty)
                    .filter(|u| *u > 0.0);
                (names[k].clone(), value, u)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trim_float_drops_trailing_zeros() {
        assert_eq!(trim_float(90.0), "90");
        assert_eq!(trim_float(22.5), "22.5");
        assert_eq!(trim_float(-0.0), "0");
        assert_eq!(trim_float(359.999_999_9), "360");
    }

    #[test]
    fn sci_has_three_significant_digits() {
        assert_eq!(sci(1.234_56e-7), "1.23e-7");
        assert_eq!(sci(2.0), "2.00e0");
    }
}
