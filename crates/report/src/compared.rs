//! A result's coefficients as comparisons need them (`trical_solver::comparison`): each with its
//! own U and k and the contributions of its budget that another result could share, named by
//! what makes them common. The daemon stores them for its unit history and CompareUnit; the DCC
//! writes them (so that a result from another laboratory's trical compares the same way from its
//! file alone) and [`crate::compared_from_dcc`] reads them back.
//!
//! A source is common to two results when both name it identically: a voltmeter by its channel,
//! its role, its identity (`*IDN?`) and its calibration certificate; the angle readout likewise;
//! the stand's own errors (shaft tilt, angle zero, bracket) by the bench. Repeatability is never
//! shared.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use trical_solver::comparison::ComparedValue;
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;
use trical_solver::uncertainty::UncertaintySource;

/// One coefficient of one result as comparisons need it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparedCoefficient {
    /// `U0x` .. `Kzz`.
    pub name: String,
    /// `V` or `V/g`.
    pub unit: String,
    /// Its value, U, k and the shareable contributions, in `unit`.
    #[serde(flatten)]
    pub value: ComparedValue,
}

/// What names a result's sources: its bench, its instruments by role and their calibration
/// certificates by role.
#[derive(Debug, Clone, Copy)]
pub struct SourceContext<'a> {
    /// The bench the result was measured on.
    pub bench_id: &'a str,
    /// Role -> identity (`*IDN?`).
    pub instruments: &'a BTreeMap<String, String>,
    /// Role -> the instrument's calibration certificate id.
    pub certificates: &'a BTreeMap<String, String>,
}

/// The instrument roles a voltmeter channel's source may be on, in order of preference.
const VOLTMETER_ROLES: [[&str; 3]; 3] = [
    ["dmm_x", "dmm", "scanner"],
    ["dmm_y", "dmm", "scanner"],
    ["dmm_z", "dmm", "scanner"],
];

/// The roles of the angle readout.
const READOUT_ROLES: [&str; 3] = ["readout", "stage", "head"];

impl SourceContext<'_> {
    /// The first of `roles` with an instrument: `role identity (certificate id)`.
    fn instrument(&self, roles: &[&str]) -> Option<String> {
        roles.iter().find_map(|role| {
            let identity = self.instruments.get(*role)?;
            let certificate = self
                .certificates
                .get(*role)
                .filter(|c| !c.is_empty())
                .map_or("none", String::as_str);
            Some(format!("{role} {identity} (certificate {certificate})"))
        })
    }

    /// The name under which `source` can be common to two results (module doc); None when it
    /// is never shared.
    pub fn source_name(&self, source: UncertaintySource) -> Option<String> {
        let what = source.description();
        let stand = || format!("{what}: the stand of bench {}", self.bench_id);
        let instrument = |roles: &[&str]| {
            self.instrument(roles)
                .map(|i| format!("{what}: {i}"))
                .unwrap_or_else(stand)
        };
        match source {
            UncertaintySource::Repeatability => None,
            UncertaintySource::ShaftTilt
            | UncertaintySource::AngleZero
            | UncertaintySource::Bracket => Some(stand()),
            UncertaintySource::AngleReading => Some(instrument(&READOUT_ROLES)),
            UncertaintySource::VoltmeterX => Some(instrument(&VOLTMETER_ROLES[0])),
            UncertaintySource::VoltmeterY => Some(instrument(&VOLTMETER_ROLES[1])),
            UncertaintySource::VoltmeterZ => Some(instrument(&VOLTMETER_ROLES[2])),
        }
    }
}

/// The 12 coefficients of `report` with their budget; empty for a result without an
/// uncertainty budget (a check run, an estimator without one).
pub fn compared_coefficients(
    report: &SolutionReport,
    context: &SourceContext<'_>,
) -> Vec<ComparedCoefficient> {
    let Some(uncertainty) = &report.uncertainty else {
        return Vec::new();
    };
    let c = &report.coefficients;
    let values: Vec<f64> = c
        .u0_v
        .iter()
        .copied()
        .chain(c.k_v_per_g.iter().flatten().copied())
        .collect();
    COEFFICIENT_NAMES
        .iter()
        .zip(&values)
        .filter_map(|(name, value)| {
            let budget = uncertainty.budget.iter().find(|b| b.name == *name)?;
            Some(ComparedCoefficient {
                name: name.to_string(),
                unit: budget.unit.clone(),
                value: ComparedValue {
                    value: *value,
                    expanded_uncertainty: budget.expanded_uncertainty,
                    coverage_factor: budget.coverage_factor,
                    contributions: budget
                        .contributions
                        .iter()
                        .filter_map(|c| {
                            Some((context.source_name(c.source)?, c.standard_uncertainty))
                        })
                        .collect(),
                },
            })
        })
        .collect()
}

/// One coefficient of two results compared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoefficientComparison {
    /// `U0x` .. `Kzz`.
    pub name: String,
    /// `a`'s unit.
    pub unit: String,
    /// The first result's.
    pub a: ComparedValue,
    /// The second result's.
    pub b: ComparedValue,
    /// `a` against `b`.
    pub en: trical_solver::comparison::EnNumber,
}

/// Each coefficient both results have, `a` against `b` by the En number
/// (`trical_solver::comparison::en_number`), in `a`'s order.
pub fn compare_coefficients(
    a: &[ComparedCoefficient],
    b: &[ComparedCoefficient],
) -> Vec<CoefficientComparison> {
    a.iter()
        .filter_map(|ca| {
            let cb = b.iter().find(|c| c.name == ca.name)?;
            Some(CoefficientComparison {
                name: ca.name.clone(),
                unit: ca.unit.clone(),
                en: trical_solver::comparison::en_number(&ca.value, &cb.value),
                a: ca.value.clone(),
                b: cb.value.clone(),
            })
        })
        .collect()
}
