//! Goodness of fit that speaks: when a solution's chi-square exceeds its 99.9 % quantile, what
//! the residuals look like, so that the person reading the result knows what the model missed.
//!
//! The residuals of each mounting and channel (weighted by the rows' std of the mean) are
//! projected on four patterns, each alone:
//! - a first harmonic of the platform angle (`cos phi`, `sin phi`): the bench's own errors in
//!   that mounting (bracket, levelling), which an estimator without them cannot take up;
//! - a second harmonic (`cos 2phi`, `sin 2phi`): a second-order term of the block (`K2 a^2`,
//!   cross-coupling), which the linear model does not have;
//! - each pass's own offset and slope along its stops, beyond what the harmonics explain: drift;
//! - the largest single stop: an outlier.
//!
//! Each share is that pattern's part of the chi-square; the warning names the largest.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::estimate::SolverKind;
use crate::geometry::Mounting;
use crate::reading::Reading;
use crate::solve::residuals::RowResidual;

/// The quantile of chi-square above which the fit is called poor.
pub const CHI_SQUARE_QUANTILE: f64 = 0.999;

/// A share of the chi-square below which a pattern is not named.
const NAMED_SHARE: f64 = 0.3;

/// What the residuals of a solution look like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitDiagnosis {
    /// The chi-square of the solution.
    pub chi_square: f64,
    /// Its degrees of freedom.
    pub degrees_of_freedom: usize,
    /// The 99.9 % quantile of chi-square at those degrees of freedom.
    pub quantile_999: f64,
    /// Whether the chi-square exceeds the quantile.
    pub exceeded: bool,
    /// Share of the chi-square in a first harmonic of the angle per mounting and channel.
    pub first_harmonic_share: f64,
    /// Share in a second harmonic (`cos 2phi`, `sin 2phi`) per mounting and channel.
    pub second_harmonic_share: f64,
    /// Share in each pass's own offset and slope along its stops (drift).
    pub trend_share: f64,
    /// Share of the single largest stop.
    pub largest_stop_share: f64,
    /// The largest stop (0-based row of the input).
    pub largest_stop_row: Option<usize>,
    /// What the residuals say, one sentence.
    pub verdict: String,
}

/// What the diagnosis reads of a solution.
#[derive(Debug, Clone, Copy)]
pub struct FitSummary<'a> {
    /// The estimator that made it.
    pub solver: SolverKind,
    /// Its chi-square, when it has one.
    pub chi_square: Option<f64>,
    /// Its residual degrees of freedom.
    pub degrees_of_freedom: usize,
    /// Its residuals, by row of the readings.
    pub residuals: &'a [RowResidual],
}

/// The diagnosis of a solution (`fit`) of `readings`, when it has a chi-square.
pub fn diagnose(fit: FitSummary<'_>, readings: &[Reading]) -> Option<FitDiagnosis> {
    let chi_square = fit.chi_square?;
    let dof = fit.degrees_of_freedom.max(1);
    let quantile = ChiSquared::new(dof as f64)
        .ok()?
        .inverse_cdf(CHI_SQUARE_QUANTILE);
    let mut first = 0.0;
    let mut second = 0.0;
    let mut trend = 0.0;
    let mut largest = (0.0f64, None);
    let mut total = 0.0;
    for mounting in Mounting::ALL {
        let rows: Vec<_> = fit
            .residuals
            .iter()
            .filter(|r| readings[r.row].mounting == mounting)
            .collect();
        if rows.len() < 6 {
            continue;
        }
        for c in 0..3 {
            let weighted: Vec<f64> = rows
                .iter()
                .map(|r| {
                    let s = readings[r.row].std_of_mean_v().map(|s| s[c]).unwrap_or(1.0);
                    r.residual_v[c] / s.max(1e-15)
                })
                .collect();
            let phi: Vec<f64> = rows
                .iter()
                .map(|r| readings[r.row].phi_used_deg().to_radians())
                .collect();
            let n = rows.len();
            let y = DVector::from_vec(weighted.clone());
            total += y.norm_squared();
            let explained = |columns: &[&dyn Fn(usize) -> f64]| -> f64 {
                let a = DMatrix::from_fn(n, columns.len(), |i, j| columns[j](i));
                match a.clone().svd(true, true).solve(&y, 1e-12) {
                    Ok(x) => (a * x).norm_squared(),
                    Err(_) => 0.0,
                }
            };
            first += explained(&[&|i| phi[i].cos(), &|i| phi[i].sin()]);
            second += explained(&[&|i| (2.0 * phi[i]).cos(), &|i| (2.0 * phi[i]).sin()]);
            // Drift: each pass's own offset and slope along its stops (a block that drifts
            // leaves a sawtooth within the passes and steps between them once the fit has
            // taken its share).
            let passes: Vec<u32> = rows.iter().map(|r| readings[r.row].pass).collect();
            let mut distinct = passes.clone();
            distinct.sort_unstable();
            distinct.dedup();
            let mut drift_columns: Vec<Box<dyn Fn(usize) -> f64>> = Vec::new();
            for &p in &distinct {
                let members: Vec<usize> = (0..n).filter(|&i| passes[i] == p).collect();
                let mid = (members.len() as f64 - 1.0) / 2.0;
                let position: std::collections::HashMap<usize, f64> = members
                    .iter()
                    .enumerate()
                    .map(|(k, &i)| (i, k as f64 - mid))
                    .collect();
                let position = std::rc::Rc::new(position);
                let slope = position.clone();
                drift_columns.push(Box::new(
                    move |i| {
                        if position.contains_key(&i) {
                            1.0
                        } else {
                            0.0
                        }
                    },
                ));
                drift_columns.push(Box::new(move |i| slope.get(&i).copied().unwrap_or(0.0)));
            }
            // Counted beyond what the harmonics explain, since a pass's slope also catches part
            // of a harmonic of the angle.
            let cos1 = |i: usize| phi[i].cos();
            let sin1 = |i: usize| phi[i].sin();
            let cos2 = |i: usize| (2.0 * phi[i]).cos();
            let sin2 = |i: usize| (2.0 * phi[i]).sin();
            let harmonics: [&dyn Fn(usize) -> f64; 4] = [&cos1, &sin1, &cos2, &sin2];
            let mut with_drift: Vec<&dyn Fn(usize) -> f64> = harmonics.to_vec();
            with_drift.extend(drift_columns.iter().map(|f| f.as_ref()));
            trend += (explained(&with_drift) - explained(&harmonics)).max(0.0);
            for (i, r) in rows.iter().enumerate() {
                let v = weighted[i].powi(2);
                if v > largest.0 {
                    largest = (v, Some(r.row));
                }
            }
        }
    }
    let share = |v: f64| if total > 0.0 { v / total } else { 0.0 };
    let (first, second, trend, single) =
        (share(first), share(second), share(trend), share(largest.0));
    let exceeded = chi_square > quantile;
    let mut named: Vec<(f64, String)> = vec![
        (
            first,
            format!(
                "a first harmonic of the angle per mounting ({:.0} %): the bench's own errors \
                 in each mounting (bracket, levelling), which the {} estimator does not model \
                 (the mounting-aware estimator does, best with M3)",
                first * 100.0,
                fit.solver
            ),
        ),
        (
            second,
            format!(
                "a cos 2phi pattern per mounting ({:.0} %): a second-order term of the block \
                 (K2 a^2, cross-coupling) that a linear model does not have",
                second * 100.0
            ),
        ),
        (
            trend,
            format!(
                "a trend within and between the passes ({:.0} %): drift of the block or the \
                 voltmeters",
                trend * 100.0
            ),
        ),
        (
            single,
            format!(
                "one stop ({:.0} %, row {}): an outlier",
                single * 100.0,
                largest.1.map(|r| r + 1).unwrap_or(0)
            ),
        ),
    ];
    named.sort_by(|a, b| b.0.total_cmp(&a.0));
    let verdict = if !exceeded {
        format!(
            "chi-square {chi_square:.1} for {dof} degrees of freedom is within its 99.9 % \
             quantile {quantile:.1}"
        )
    } else {
        let patterns: Vec<&str> = named
            .iter()
            .filter(|(s, _)| *s >= NAMED_SHARE)
            .map(|(_, t)| t.as_str())
            .collect();
        let what = if patterns.is_empty() {
            "no simple pattern: the readings' stds may understate their scatter".to_string()
        } else {
            patterns.join("; ")
        };
        format!(
            "goodness of fit: chi-square {chi_square:.1} for {dof} degrees of freedom exceeds \
             its 99.9 % quantile {quantile:.1}; the residuals show {what}"
        )
    };
    Some(FitDiagnosis {
        chi_square,
        degrees_of_freedom: dof,
        quantile_999: quantile,
        exceeded,
        first_harmonic_share: first,
        second_harmonic_share: second,
        trend_share: trend,
        largest_stop_share: single,
        largest_stop_row: largest.1,
        verdict,
    })
}
