//! What the passport and the certificate share about a temperature calibration: term units,
//! the range statement, the verdict per temperature.

use trical_solver::model::{COEFFICIENT_COUNT, COEFFICIENT_NAMES};
use trical_solver::thermal::{CoefficientModel, ThermalModel};

use crate::certificate::{verdict, Certificate, TemperatureResult, ThermalSection};
use crate::format::MICRO;

/// Highest polynomial degree a model can have (`c0..c3`).
pub(crate) const MAX_TERMS: usize = 4;

/// The unit of coefficient `index` (`V` for U0, `V/g` for K).
pub(crate) fn coefficient_unit(index: usize) -> &'static str {
    match index {
        0..3 => "V",
        3..COEFFICIENT_COUNT => "V/g",
        _ => "V/g²",
    }
}

/// The unit of term `k` (`c_k`, per degree C to the `k`) of coefficient `index`: `V`, `V/°C`,
/// `V/°C²`, `V/°C³`, or the same after `V/g`.
pub(crate) fn term_unit(index: usize, k: usize) -> String {
    let base = coefficient_unit(index);
    match k {
        0 => base.to_string(),
        1 => format!("{base}/°C"),
        2 => format!("{base}/°C²"),
        _ => format!("{base}/°C³"),
    }
}

/// The index of a model in parameter order ([`COEFFICIENT_NAMES`], then the second-order
/// terms): by its name, else by its position (the models are stored in that order).
pub(crate) fn model_index(m: &CoefficientModel, position: usize) -> usize {
    COEFFICIENT_NAMES
        .iter()
        .map(|n| n.to_string())
        .chain(trical_solver::second_order::term_names())
        .position(|n| n == m.name)
        .unwrap_or(position)
}

/// A temperature with two decimals (`-9.95`).
pub(crate) fn celsius(t: f64) -> String {
    let s = format!("{t:.2}");
    if s == "-0.00" {
        "0.00".to_string()
    } else {
        s
    }
}

/// The range of validity, in words.
pub(crate) fn range_statement(model: &ThermalModel) -> String {
    format!(
        "The model is valid from {} °C to {} °C; outside this range the model is not to be used \
         (not extrapolated).",
        celsius(model.range_c[0]),
        celsius(model.range_c[1])
    )
}

/// What the software does at the ends of the range.
pub(crate) fn margin_statement(model: &ThermalModel) -> String {
    format!(
        "The software evaluates the model up to {} °C beyond either end (the noise of the \
         temperature sensor) and refuses any temperature further out.",
        celsius(model.range_margin_c)
    )
}

/// How the block's temperatures were taken into the models (the certificate's temperature
/// section says it): each stop at its own temperature (the joint fit), or each set point's
/// stops at their mean.
pub(crate) fn temperatures_statement(section: &ThermalSection) -> String {
    let Some(joint) = &section.joint else {
        return "Each set point's stops were taken as if at their mean block temperature, the \
                spread of the stops' readings included in that temperature's uncertainty."
            .to_string();
    };
    let spans: Vec<String> = section
        .temperatures
        .iter()
        .zip(&joint.stop_range_c)
        .map(|(t, [lo, hi])| {
            format!(
                "{} to {} °C at the set point {} °C",
                celsius(*lo),
                celsius(*hi),
                celsius(t.set_point_c)
            )
        })
        .collect();
    format!(
        "Each stop was taken at its own block temperature: its voltages were referred by the \
         models to its set point's mean block temperature ({} rounds to converge), the models \
         fitted to the referred solutions. Each stop's temperature is uncertain by its sensor's \
         resolution, its change within the stop and the sensing elements' lag behind the \
         sensor while the block moves (the worst stop: {:.3} °C, {:.3} °C and {:.3} °C, \
         standard uncertainties), carried into its voltages through the models' temperature \
         sensitivity (each slope's share of each is tabulated); each set point's mean by the \
         resolution. A common offset of the sensor moves T_ref, not the slopes. The block \
         read {}.",
        joint.iterations,
        joint.worst_stop.resolution_c,
        joint.worst_stop.within_stop_c,
        joint.worst_stop.lag_c,
        spans.join("; ")
    )
}

/// The slopes' budget as table rows: coefficient, unit per °C, slope, then standard
/// uncertainties: from the readings, from the bench's shared errors, each temperature
/// component's share, combined. None
/// without a joint fit's budget.
pub(crate) fn slope_budget_rows(section: &ThermalSection) -> Option<Vec<Vec<String>>> {
    let joint = section.joint.as_ref()?;
    if joint.slope_budget.is_empty() {
        return None;
    }
    Some(
        joint
            .slope_budget
            .iter()
            .enumerate()
            .map(|(position, b)| {
                let index = COEFFICIENT_NAMES
                    .iter()
                    .position(|n| *n == b.coefficient)
                    .unwrap_or(position);
                let mut row = vec![
                    b.coefficient.clone(),
                    term_unit(index, 1),
                    format!("{:+.3e}", b.slope),
                    crate::format::sci(b.readings),
                    crate::format::sci(b.bench),
                ];
                row.extend(b.components.iter().map(|(_, u)| crate::format::sci(*u)));
                row.push(crate::format::sci(b.combined));
                row
            })
            .collect(),
    )
}

/// The slope budget table's headers, in [`slope_budget_rows`]' order (`short`: one word per
/// component, for the passport's fixed width).
pub(crate) fn slope_budget_headers(short: bool) -> Vec<String> {
    let mut h = vec![
        "Coefficient".to_string(),
        "Unit".to_string(),
        "Slope".to_string(),
        "u readings".to_string(),
        if short { "u bench" } else { "u bench (shared)" }.to_string(),
    ];
    h.extend(
        trical_solver::thermal_referral::TemperatureComponent::ALL
            .iter()
            .map(|c| {
                if short {
                    format!("u {}", c.short_label())
                } else {
                    format!("u {}", c.label())
                }
            }),
    );
    h.push("u combined".to_string());
    h
}

/// The largest `|residual|` of a model, in the coefficient's unit.
pub(crate) fn worst_residual(m: &CoefficientModel) -> f64 {
    m.residuals.iter().fold(0.0f64, |a, r| a.max(r.abs()))
}

/// The temperatures in order of block temperature.
pub(crate) fn sorted(section: &ThermalSection) -> Vec<&TemperatureResult> {
    let mut out: Vec<&TemperatureResult> = section.temperatures.iter().collect();
    out.sort_by(|a, b| a.temperature_c.total_cmp(&b.temperature_c));
    out
}

/// The temperature whose solution is the certificate's main result, when it is one of them.
pub(crate) fn main_temperature(cert: &Certificate) -> Option<&TemperatureResult> {
    cert.thermal
        .as_ref()?
        .temperatures
        .iter()
        .find(|t| t.report == cert.report)
}

/// `PASS` or `FAIL` of one temperature's gravity check.
pub(crate) fn word(t: &TemperatureResult) -> &'static str {
    if verdict(&t.report) {
        "PASS"
    } else {
        "FAIL"
    }
}

/// The verdict's explanation for a thermal certificate, with `pm` the plus-minus sign to use.
pub(crate) fn verdict_reason(cert: &Certificate, section: &ThermalSection, pm: &str) -> String {
    let temperatures = sorted(section);
    if temperatures.is_empty() {
        return "The temperature calibration holds no temperature.".to_string();
    }
    let worst = temperatures
        .iter()
        .map(|t| t.report.gravity_check.worst_deviation_g)
        .fold(0.0f64, f64::max);
    let failing: Vec<String> = temperatures
        .iter()
        .filter(|t| !verdict(&t.report))
        .map(|t| {
            let check = &t.report.gravity_check;
            if check.attitudes.is_empty() {
                format!("{} °C (no attitude checked)", celsius(t.temperature_c))
            } else {
                format!(
                    "{} °C (worst {:.2} µg, band {pm}{:.1} µg)",
                    celsius(t.temperature_c),
                    check.worst_deviation_g * MICRO,
                    check.g_admissible_g * MICRO
                )
            }
        })
        .collect();
    if failing.is_empty() && verdict(&cert.report) {
        let list: Vec<String> = temperatures
            .iter()
            .map(|t| celsius(t.temperature_c))
            .collect();
        format!(
            "The gravity check passed at all {} temperatures ({} °C); worst |g_p - g| {:.2} µg.",
            temperatures.len(),
            list.join(", "),
            worst * MICRO
        )
    } else if failing.is_empty() {
        "The gravity check of the main result failed.".to_string()
    } else {
        format!(
            "The gravity check failed at {} of {} temperatures: {}.",
            failing.len(),
            temperatures.len(),
            failing.join("; ")
        )
    }
}

/// Where the reference values of the plots are taken: `T_ref`, or the end of the calibrated
/// range nearest it when `T_ref` lies outside (the model is not evaluated out of range).
pub(crate) fn anchor_c(model: &ThermalModel) -> f64 {
    let [lo, hi] = model.range_c;
    if model.reference_c >= lo && model.reference_c <= hi {
        model.reference_c
    } else if (model.reference_c - lo).abs() <= (model.reference_c - hi).abs() {
        lo
    } else {
        hi
    }
}

/// In words, what the plots' changes are measured from.
pub(crate) fn anchor_words(model: &ThermalModel) -> String {
    let anchor = anchor_c(model);
    if anchor == model.reference_c {
        format!("the model's value at T_ref = {} °C", celsius(anchor))
    } else {
        format!(
            "the model's value at {} °C (T_ref = {} °C is outside the calibrated range)",
            celsius(anchor),
            celsius(model.reference_c)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_units_follow_the_power_of_the_temperature() {
        assert_eq!(term_unit(0, 0), "V");
        assert_eq!(term_unit(2, 1), "V/°C");
        assert_eq!(term_unit(3, 2), "V/g/°C²");
        assert_eq!(term_unit(11, 3), "V/g/°C³");
        assert_eq!(celsius(-0.001), "0.00");
        assert_eq!(celsius(-9.954), "-9.95");
    }
}
