//! Comparisons of calibration results, the one place they are judged (ISO/IEC 17025 7.7:
//! monitoring the validity of results): the En number of two results of the same quantity
//! (ISO 13528:2022 9.7, `En = (x_A - x_B) / sqrt(U_A^2 + U_B^2)`, `|En| >= 1` a signal), the
//! significance of a change between two calibrations (the same test), and a check standard's
//! control chart (limits from each calibration's own U, and an EWMA of the drift, Roberts
//! 1959 / ISO 7870-6).
//!
//! Each result enters with its own expanded uncertainty and coverage factor, never `2 * std`.
//! Two results that share a source (the same voltmeter with the same calibration certificate,
//! the same dividing head) have correlated errors: the variance of their difference is
//! `u_A^2 + u_B^2 - 2 sum_s u_A,s u_B,s` over the shared sources `s` (GUM 5.2.2 with
//! `r = 1`, the two results' sensitivities to the source of the same sign). The plain
//! denominator would overstate it; the shared contributions are removed by name, and the
//! comparison says which.
//!
//! Invariant: pure functions of the values given; a source is shared only when both results
//! name it identically (the caller builds the names from the source, the instrument's
//! identity and its calibration certificate).

use serde::{Deserialize, Serialize};

/// One result of one quantity, as a comparison needs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparedValue {
    /// The value, in the quantity's unit.
    pub value: f64,
    /// Its expanded uncertainty `U = k u`, same unit.
    pub expanded_uncertainty: f64,
    /// Its coverage factor `k` (> 0).
    pub coverage_factor: f64,
    /// The budget's contributions that another result could share, each by a name that
    /// identifies the source (its kind, the instrument's identity, its calibration
    /// certificate) and its standard uncertainty, same unit.
    #[serde(default)]
    pub contributions: Vec<(String, f64)>,
}

impl ComparedValue {
    /// A value without named contributions (nothing shared with anything).
    pub fn new(value: f64, expanded_uncertainty: f64, coverage_factor: f64) -> Self {
        ComparedValue {
            value,
            expanded_uncertainty,
            coverage_factor,
            contributions: Vec::new(),
        }
    }

    /// The standard uncertainty, `U / k`.
    pub fn standard_uncertainty(&self) -> f64 {
        self.expanded_uncertainty / self.coverage_factor
    }
}

/// The En number of two results and how it was formed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnNumber {
    /// `x_A - x_B`.
    pub difference: f64,
    /// The expanded uncertainty of the difference: `sqrt(U_A^2 + U_B^2 - 2 k_A k_B sum_s
    /// u_A,s u_B,s)`, the plain `sqrt(U_A^2 + U_B^2)` when nothing is shared.
    pub denominator: f64,
    /// `difference / denominator`.
    pub en: f64,
    /// The sources both results name, removed from the denominator, in `a`'s order.
    pub shared: Vec<String>,
    /// `|En| >= 1`: the results disagree.
    pub signal: bool,
}

/// The En number of `a` and `b` (module doc). A denominator that is not positive (two exact
/// values, or shared contributions that leave nothing) gives an infinite En for a difference
/// and 0 for none.
pub fn en_number(a: &ComparedValue, b: &ComparedValue) -> EnNumber {
    let mut shared = Vec::new();
    let mut covariance = 0.0;
    for (name, ua) in &a.contributions {
        if let Some((_, ub)) = b.contributions.iter().find(|(n, _)| n == name) {
            shared.push(name.clone());
            covariance += ua * ub;
        }
    }
    let variance = a.expanded_uncertainty.powi(2) + b.expanded_uncertainty.powi(2)
        - 2.0 * a.coverage_factor * b.coverage_factor * covariance;
    let denominator = variance.max(0.0).sqrt();
    let difference = a.value - b.value;
    let en = if denominator > 0.0 {
        difference / denominator
    } else if difference == 0.0 {
        0.0
    } else {
        f64::INFINITY.copysign(difference)
    };
    EnNumber {
        difference,
        denominator,
        en,
        shared,
        signal: en.abs() >= 1.0,
    }
}

/// Whether the change from `before` to `after` is significant: `|En| >= 1` with each result's
/// own U (the history's judgement of consecutive calibrations).
pub fn significant_change(before: &ComparedValue, after: &ComparedValue) -> bool {
    en_number(after, before).signal
}

/// The EWMA's weight of the newest calibration (Montgomery's 0.2: sensitive to a drift of
/// about one standard uncertainty).
pub const EWMA_LAMBDA: f64 = 0.2;

/// The EWMA's limit, in its own standard deviations (3: a false alarm in about 500 points).
pub const EWMA_LIMIT_SIGMA: f64 = 3.0;

/// One calibration on a check standard's chart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChartPoint {
    /// The calibration's value.
    pub value: f64,
    /// Its En number against the reference value.
    pub en: f64,
    /// The action limits' half width at this point: the expanded uncertainty of the
    /// difference from the reference (`|En| = 1`).
    pub limit: f64,
    /// The EWMA of the values so far (started at the reference).
    pub ewma: f64,
    /// The EWMA's limit's half width at this point.
    pub ewma_limit: f64,
    /// Why the point is out of control, None when it is in.
    pub out_of_control: Option<String>,
}

/// A check standard's control chart for one quantity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlChart {
    /// The reference value: the first calibration's.
    pub reference: f64,
    /// Each calibration in order, the first included (its En 0).
    pub points: Vec<ChartPoint>,
}

impl ControlChart {
    /// The indices of the points out of control.
    pub fn out_of_control(&self) -> Vec<usize> {
        self.points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.out_of_control.is_some())
            .map(|(i, _)| i)
            .collect()
    }
}

/// The control chart of `calibrations` (oldest first) of one quantity of a check standard:
/// the first is the reference; each later one is out of control when its En against the
/// reference reaches 1 (its own U and the reference's: the action limit), or when the EWMA of
/// the values (weight [`EWMA_LAMBDA`]) leaves `reference +- L sigma_z` (`sigma_z = u
/// sqrt(lambda / (2 - lambda) (1 - (1 - lambda)^(2i)))`, `u` the standard uncertainty of the
/// calibrations' difference from the reference, [`EWMA_LIMIT_SIGMA`]): a slow drift that no
/// single point shows. Empty for no calibrations.
pub fn control_chart(calibrations: &[ComparedValue]) -> ControlChart {
    let Some(reference) = calibrations.first() else {
        return ControlChart {
            reference: f64::NAN,
            points: Vec::new(),
        };
    };
    let mut ewma = reference.value;
    let points = calibrations
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if i == 0 {
                return ChartPoint {
                    value: c.value,
                    en: 0.0,
                    limit: 0.0,
                    ewma,
                    ewma_limit: 0.0,
                    out_of_control: None,
                };
            }
            let en = en_number(c, reference);
            ewma = EWMA_LAMBDA * c.value + (1.0 - EWMA_LAMBDA) * ewma;
            let u = c
                .standard_uncertainty()
                .hypot(reference.standard_uncertainty());
            let ewma_limit = EWMA_LIMIT_SIGMA
                * u
                * (EWMA_LAMBDA / (2.0 - EWMA_LAMBDA)
                    * (1.0 - (1.0 - EWMA_LAMBDA).powi(2 * i as i32)))
                .sqrt();
            let out_of_control = if en.signal {
                Some(format!(
                    "En {:+.2} against the reference (|En| >= 1)",
                    en.en
                ))
            } else if (ewma - reference.value).abs() > ewma_limit {
                Some(format!(
                    "the EWMA drifted {:+.3e} from the reference, beyond its limit {:.3e}",
                    ewma - reference.value,
                    ewma_limit
                ))
            } else {
                None
            };
            ChartPoint {
                value: c.value,
                en: en.en,
                limit: en.denominator,
                ewma,
                ewma_limit,
                out_of_control,
            }
        })
        .collect();
    ControlChart {
        reference: reference.value,
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn en_is_the_difference_over_the_combined_expanded_uncertainty() {
        let a = ComparedValue::new(1.000_13, 4e-5, 2.0);
        let b = ComparedValue::new(1.000_07, 3e-5, 2.3);
        let en = en_number(&a, &b);
        assert!((en.en - (a.value - b.value) / 5e-5).abs() < 1e-12, "{en:?}");
        assert!((en.en - 1.2).abs() < 1e-9);
        assert!((en.denominator - 5e-5).abs() < 1e-18);
        assert!(en.signal && en.shared.is_empty());
        // Antisymmetric; the change test is the same judgement.
        assert!((en_number(&b, &a).en + en.en).abs() < 1e-12);
        assert!(significant_change(&b, &a));
        assert!(!significant_change(
            &ComparedValue::new(1.0, 4e-5, 2.0),
            &ComparedValue::new(1.00003, 4e-5, 2.0)
        ));
    }

    #[test]
    fn a_shared_source_is_removed_from_the_denominator_and_named() {
        // u_A = 2e-5 of which 1.2e-5 the shared voltmeter, u_B = 1.5e-5 of which 0.9e-5.
        let shared = "voltmeter Ux: 34465A MY123 (cert K-001)".to_string();
        let a = ComparedValue {
            contributions: vec![(shared.clone(), 1.2e-5), ("repeatability".into(), 1.6e-5)],
            ..ComparedValue::new(0.5, 4e-5, 2.0)
        };
        let b = ComparedValue {
            contributions: vec![("repeatability".into(), 1.2e-5), (shared.clone(), 0.9e-5)],
            ..ComparedValue::new(0.5 + 3e-5, 3e-5, 2.0)
        };
        let en = en_number(&a, &b);
        // Both name "repeatability" too (the caller never shares it; here it stands for
        // another shared source): both are removed.
        assert_eq!(en.shared, vec![shared.clone(), "repeatability".to_string()]);
        let variance: f64 = 16e-10 + 9e-10 - 2.0 * 4.0 * (1.2e-5 * 0.9e-5 + 1.6e-5 * 1.2e-5);
        assert!((en.denominator - variance.sqrt()).abs() < 1e-18, "{en:?}");
        assert!((en.en - (a.value - b.value) / variance.sqrt()).abs() < 1e-9);
        assert!((en.en + 3.0).abs() < 1e-6, "{en:?}");
        // The plain denominator would say less.
        assert!(en.en.abs() > (3e-5 / 5e-5));
    }

    #[test]
    fn a_step_of_3_u_at_the_7th_is_out_of_control_and_few_points_are_before_it() {
        // A check standard calibrated 10 times, each with u = 1e-5 (k = 2), its true value
        // stepping by 3 U at the 7th; seeded benches, so that both halves are tested.
        let u = 1e-5;
        let mut false_alarms = 0;
        let mut caught = 0;
        for seed in 0..200u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let noise = Normal::new(0.0, u).unwrap();
            let values: Vec<ComparedValue> = (0..10)
                .map(|i| {
                    let truth = if i >= 6 { 1.0 + 3.0 * 2.0 * u } else { 1.0 };
                    ComparedValue::new(truth + noise.sample(&mut rng), 2.0 * u, 2.0)
                })
                .collect();
            let chart = control_chart(&values);
            assert_eq!(chart.points.len(), 10);
            assert_eq!(chart.reference, values[0].value);
            let flagged = chart.out_of_control();
            false_alarms += flagged.iter().filter(|&&i| i < 6).count();
            if flagged.contains(&6) {
                caught += 1;
            }
            // The limit is the difference's expanded uncertainty.
            assert!((chart.points[3].limit - 2.0 * u * 2f64.sqrt()).abs() < 1e-18);
        }
        // 5 in-control points a chart, 1000 in all: En >= 1 at k = 2 on a difference of two
        // results is 2 sigma of that difference (4.6 %), the EWMA adds few.
        assert!(
            false_alarms < 80,
            "{false_alarms} false alarms in 1000 points"
        );
        // The step is 3 U = 6 u against an action limit of 2 u sqrt(2) on a difference of
        // standard deviation u sqrt(2): caught at once but for 1.3 % (z -2.24).
        assert!(
            caught >= 190,
            "the step caught at the 7th on {caught} of 200 charts"
        );
    }

    #[test]
    fn the_ewma_catches_a_drift_no_single_point_shows() {
        // A drift of 0.3 u per calibration: no point reaches |En| = 1 in ten (9 x 0.3 u
        // against 2 u sqrt(2)); the EWMA leaves its limit first.
        let u = 1e-5;
        let values: Vec<ComparedValue> = (0..10)
            .map(|i| ComparedValue::new(1.0 + 0.3 * u * i as f64, 2.0 * u, 2.0))
            .collect();
        let chart = control_chart(&values);
        assert!(chart.points.iter().all(|p| p.en.abs() < 1.0));
        let flagged = chart.out_of_control();
        assert!(!flagged.is_empty(), "{chart:?}");
        assert!(chart.points[flagged[0]]
            .out_of_control
            .as_deref()
            .unwrap()
            .contains("EWMA"));
    }
}
