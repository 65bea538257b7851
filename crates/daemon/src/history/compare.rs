//! A unit's results as comparisons need them, and the comparisons the API serves: the judged
//! changes of its history and the En numbers of two calibrations. The judgement itself is
//! `trical_solver::comparison`'s; this module gives it each result's coefficients with their
//! own U and k, and names the budget's sources that another result could share.
//!
//! The sources are named as `trical_report::compared` says (a voltmeter by its channel, role,
//! identity and calibration certificate; the stand's own errors by the bench); two results that
//! name a source identically share it (`trical_solver::comparison::en_number`).
//!
//! Invariant: what is stored (`comparison_json` of the index and the lab database) is
//! [`StoredCoefficient`]s made from the run's own `result.json` and `run.json`; nothing here
//! reads a bench.

use trical_journal::RunMeta;
use trical_proto::v1 as pb;
use trical_solver::comparison::ComparedValue;
use trical_solver::model::COEFFICIENT_NAMES;

/// One coefficient of a stored result (what `comparison_json` holds).
pub type StoredCoefficient = trical_report::ComparedCoefficient;

/// The 12 coefficients of a stored result with their budget (value, U, k, shareable
/// contributions, named from the run's instruments, their calibration certificates and the
/// bench); empty for a result without an uncertainty budget (a check run, an estimator without
/// one).
pub fn stored_coefficients(
    bench_id: &str,
    meta: &RunMeta,
    result: &serde_json::Value,
) -> Vec<StoredCoefficient> {
    let Ok(report) = trical_report::solution_report_from_result_json(result) else {
        return Vec::new();
    };
    let bench_id = crate::run::certify::bench_of(meta, bench_id);
    let certificates = crate::run::certify::lab_of(meta)
        .calibrations
        .into_iter()
        .map(|(role, c)| (role, c.certificate_id))
        .collect();
    trical_report::compared_coefficients(
        &report,
        &trical_report::SourceContext {
            bench_id: &bench_id,
            instruments: &meta.instruments,
            certificates: &certificates,
        },
    )
}

/// `comparison_json` back into coefficients (empty when it is empty or unreadable: a row
/// from before schema 2).
pub fn parse_stored(json: &str) -> Vec<StoredCoefficient> {
    serde_json::from_str(json).unwrap_or_default()
}

/// A stored coefficient as the API shows it.
pub fn to_pb(c: &StoredCoefficient) -> pb::ComparedCoefficient {
    pb::ComparedCoefficient {
        name: c.name.clone(),
        value: c.value.value,
        unit: c.unit.clone(),
        expanded_uncertainty: c.value.expanded_uncertainty,
        coverage_factor: c.value.coverage_factor,
        contributions: c
            .value
            .contributions
            .iter()
            .map(|(source, u)| pb::SharedContribution {
                source: source.clone(),
                standard_uncertainty: *u,
            })
            .collect(),
    }
}

/// A coefficient of the API back into a stored one.
fn from_pb(c: &pb::ComparedCoefficient) -> StoredCoefficient {
    StoredCoefficient {
        name: c.name.clone(),
        unit: c.unit.clone(),
        value: ComparedValue {
            value: c.value,
            expanded_uncertainty: c.expanded_uncertainty,
            coverage_factor: c.coverage_factor,
            contributions: c
                .contributions
                .iter()
                .map(|s| (s.source.clone(), s.standard_uncertainty))
                .collect(),
        },
    }
}

/// A coefficient's comparison as the API shows it.
pub fn en_to_pb(c: &trical_report::CoefficientComparison) -> pb::CoefficientEn {
    pb::CoefficientEn {
        name: c.name.clone(),
        unit: c.unit.clone(),
        value_a: c.a.value,
        expanded_uncertainty_a: c.a.expanded_uncertainty,
        coverage_factor_a: c.a.coverage_factor,
        value_b: c.b.value,
        expanded_uncertainty_b: c.b.expanded_uncertainty,
        coverage_factor_b: c.b.coverage_factor,
        difference: c.en.difference,
        denominator: c.en.denominator,
        en: c.en.en,
        signal: c.en.signal,
        shared: c.en.shared.clone(),
    }
}

/// Each coefficient's En number of calibration `a` against `b` (both with their budgets).
pub fn compare(a: &pb::Calibration, b: &pb::Calibration) -> Vec<pb::CoefficientEn> {
    let side = |c: &pb::Calibration| c.compared.iter().map(from_pb).collect::<Vec<_>>();
    trical_report::compare_coefficients(&side(a), &side(b))
        .iter()
        .map(en_to_pb)
        .collect()
}

/// The changes between consecutive `calibrations` (oldest first), each coefficient's judged
/// by the En number of the two results (unjudged, `judged` false, when either has no budget).
pub fn judged_changes(calibrations: &[pb::Calibration]) -> Vec<pb::JudgedChange> {
    let flat = |c: &pb::Calibration| -> Vec<f64> {
        c.coefficients
            .as_ref()
            .map(|c| c.u0_v.iter().chain(&c.k_v_per_g).copied().collect())
            .unwrap_or_default()
    };
    let run_id = |c: &pb::Calibration| c.run.as_ref().map(|r| r.id.clone()).unwrap_or_default();
    let mut changes = Vec::new();
    for pair in calibrations.windows(2) {
        let (from, to) = (&pair[0], &pair[1]);
        let (a, b) = (flat(from), flat(to));
        if a.len() != 12 || b.len() != 12 {
            continue;
        }
        let judged = compare(to, from);
        for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
            let en = judged.iter().find(|e| e.name == *name);
            changes.push(pb::JudgedChange {
                coefficient: name.to_string(),
                from_run: run_id(from),
                to_run: run_id(to),
                delta: b[i] - a[i],
                expanded_uncertainty: en.map_or(0.0, |e| e.denominator),
                en: en.map_or(0.0, |e| e.en),
                significant: en.is_some_and(|e| e.signal),
                judged: en.is_some(),
            });
        }
    }
    changes
}

/// Which two of a unit's `calibrations` (oldest first) to compare by default: the newest of
/// the bench with the newest calibration against the newest of another bench; on one bench,
/// the two newest. Their indices (a, b) and the choice in words; None with fewer than two.
pub fn default_pair(calibrations: &[pb::Calibration]) -> Option<(usize, usize, String)> {
    let bench = |i: usize| {
        calibrations[i]
            .run
            .as_ref()
            .map(|r| r.bench_id.clone())
            .unwrap_or_default()
    };
    let newest = calibrations.len().checked_sub(1)?;
    let other = (0..newest).rev().find(|&i| bench(i) != bench(newest));
    match other {
        Some(b) => Some((
            newest,
            b,
            format!(
                "the newest calibration on bench {} against the newest on bench {}",
                bench(newest),
                bench(b)
            ),
        )),
        None if newest >= 1 => Some((
            newest,
            newest - 1,
            format!(
                "the two newest calibrations, both on bench {}",
                bench(newest)
            ),
        )),
        None => None,
    }
}

/// A check standard's control charts (`trical_solver::comparison::control_chart`): for each
/// bench its calibrations appear on (in order of first appearance), each coefficient's chart
/// over that bench's calibrations with budgets, oldest first.
pub fn charts(calibrations: &[pb::Calibration]) -> Vec<pb::ControlChart> {
    let bench = |c: &pb::Calibration| {
        c.run
            .as_ref()
            .map(|r| r.bench_id.clone())
            .unwrap_or_default()
    };
    let mut benches: Vec<String> = Vec::new();
    for c in calibrations.iter().filter(|c| !c.compared.is_empty()) {
        if !benches.contains(&bench(c)) {
            benches.push(bench(c));
        }
    }
    let mut out = Vec::new();
    for b in benches {
        let own: Vec<&pb::Calibration> = calibrations
            .iter()
            .filter(|c| bench(c) == b && !c.compared.is_empty())
            .collect();
        for name in COEFFICIENT_NAMES {
            let values: Vec<(&pb::Calibration, StoredCoefficient)> = own
                .iter()
                .filter_map(|c| {
                    let found = c.compared.iter().find(|x| x.name == name)?;
                    Some((*c, from_pb(found)))
                })
                .collect();
            let Some((_, first)) = values.first() else {
                continue;
            };
            let unit = first.unit.clone();
            let chart = trical_solver::comparison::control_chart(
                &values
                    .iter()
                    .map(|(_, v)| v.value.clone())
                    .collect::<Vec<_>>(),
            );
            out.push(pb::ControlChart {
                bench_id: b.clone(),
                coefficient: name.to_string(),
                unit,
                reference: chart.reference,
                points: chart
                    .points
                    .iter()
                    .zip(&values)
                    .map(|(p, (c, _))| pb::ControlChartPoint {
                        run_id: c.run.as_ref().map(|r| r.id.clone()).unwrap_or_default(),
                        created_utc: c
                            .run
                            .as_ref()
                            .map(|r| r.created_utc.clone())
                            .unwrap_or_default(),
                        value: p.value,
                        en: p.en,
                        limit: p.limit,
                        ewma: p.ewma,
                        ewma_limit: p.ewma_limit,
                        out_of_control: p.out_of_control.clone().unwrap_or_default(),
                    })
                    .collect(),
            });
        }
    }
    out
}

/// The deviations a new certificate of `bench_id` names: each check standard whose newest
/// calibration on this bench is out of control on some coefficient's chart, in words.
pub fn check_standard_deviations(
    standard: &str,
    bench_id: &str,
    charts: &[pb::ControlChart],
) -> Option<String> {
    let out: Vec<String> = charts
        .iter()
        .filter(|c| c.bench_id == bench_id)
        .filter_map(|c| {
            let last = c.points.last()?;
            (!last.out_of_control.is_empty())
                .then(|| format!("{}: {}", c.coefficient, last.out_of_control))
        })
        .collect();
    let run = charts
        .iter()
        .filter(|c| c.bench_id == bench_id)
        .find_map(|c| c.points.last())
        .map(|p| p.run_id.clone())?;
    (!out.is_empty()).then(|| {
        format!(
            "The bench's check standard {standard} was out of control at its latest \
             calibration on this bench (run {run}): {}. Results of this bench since then are \
             to be reviewed (ISO/IEC 17025 7.7).",
            out.join("; ")
        )
    })
}
