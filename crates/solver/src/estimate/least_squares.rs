//! Linear least squares on every reading of any plan. Each channel `i` is its own problem in
//! `(U0_i, K_ix, K_iy, K_iz)` with design rows `(1, a)`, `a` the nominal specific force at the
//! encoder's angle (else the set angle), weighted by the rows' std of the mean when present.
//! The covariance is scaled by each channel's residual variance (reduced chi-square).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::estimate::fit::{covariance12, Estimator, Fit, SolveError, SolverKind};
use crate::geometry::nominal_specific_force;
use crate::linalg::least_squares;
use crate::model::{k_index, u0_index, Axis, Coefficients};
use crate::observability::unobservable_coefficients;
use crate::reading::Reading;
use crate::second_order::{free_terms, monomials, undetermined_products, CONVENTION};

/// The linear least-squares estimator.
#[derive(Debug, Clone, Copy, Default)]
pub struct LeastSquares;

/// The nominal specific force of every row, at the angle the solver uses.
pub(crate) fn row_forces(readings: &[Reading]) -> Vec<Vector3<f64>> {
    readings
        .iter()
        .map(|r| nominal_specific_force(r.mounting, r.phi_used_deg()))
        .collect()
}

impl Estimator for LeastSquares {
    fn kind(&self) -> SolverKind {
        SolverKind::LeastSquares
    }

    fn fit(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        fit_channels(readings, None)
    }

    fn fit_second_order(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        let free = free_terms(&row_forces(readings));
        fit_channels(readings, Some(free))
    }
}

/// Each channel's weighted least squares in `(U0_i, K_ix, K_iy, K_iz)` and, with `free`, the
/// channel's free second-order terms.
fn fit_channels(readings: &[Reading], free: Option<[[bool; 6]; 3]>) -> Result<Fit, SolveError> {
    let forces = row_forces(readings);
    if let Some(missing) = unobservable_coefficients(&forces) {
        return Err(SolveError::Unobservable(missing));
    }
    let n = readings.len();
    let parameters = if free.is_some() { 30 } else { 12 };
    let mut values = vec![0.0; parameters];
    let mut cov = DMatrix::zeros(12, 12);
    // d x / d U_kc = (A^T A)^-1 A_k^T w_k for the weighted design A of channel c.
    let mut influence = DMatrix::zeros(parameters, 3 * n);
    let mut fitted = 0;
    for channel in Axis::ALL {
        let c = channel.index();
        let weight = |row: usize| -> f64 {
            readings[row]
                .std_of_mean_v()
                .map(|s| 1.0 / s[c].max(1e-15))
                .unwrap_or(1.0)
        };
        // The channel's columns and where each lands in the parameter vector.
        let mut slots: Vec<usize> = vec![u0_index(channel)];
        slots.extend(Axis::ALL.map(|axis| k_index(channel, axis)));
        if let Some(free) = &free {
            slots.extend((0..6).filter(|&t| free[c][t]).map(|t| 12 + 6 * c + t));
        }
        let column = |row: usize, slot: usize| -> f64 {
            match slot {
                s if s < 3 => 1.0,
                s if s < 12 => forces[row][(s - 3) % 3],
                s => monomials(&forces[row])[(s - 12) % 6],
            }
        };
        let a = DMatrix::from_fn(n, slots.len(), |row, col| {
            column(row, slots[col]) * weight(row)
        });
        let b = DVector::from_fn(n, |row, _| readings[row].u_v[c] * weight(row));
        let (x, unscaled) = least_squares(&a, &b)?;
        let residual = &a * &x - &b;
        let dof = n.saturating_sub(slots.len());
        let variance_factor = if dof > 0 {
            residual.norm_squared() / dof as f64
        } else {
            0.0
        };
        for (p, &slot) in slots.iter().enumerate() {
            values[slot] = x[p];
            for (q, &other) in slots.iter().enumerate() {
                if slot < 12 && other < 12 {
                    cov[(slot, other)] = unscaled[(p, q)] * variance_factor;
                }
            }
        }
        let gain = &unscaled * a.transpose();
        for row in 0..n {
            for (p, &slot) in slots.iter().enumerate() {
                influence[(slot, 3 * row + c)] = gain[(p, row)] * weight(row);
            }
        }
        fitted += slots.len();
    }
    let coefficients = Coefficients::from_parameters(&values);
    let predicted_v = forces
        .iter()
        .map(|f| Some(coefficients.voltages(f)))
        .collect();
    let mut notes = Vec::new();
    if let Some(free) = &free {
        notes.extend(second_order_notes(free));
    }
    Ok(Fit {
        coefficients,
        covariance: Some(covariance12(&cov)),
        predicted_v,
        parameters: fitted,
        bench: None,
        influence: Some(influence),
        residual_spread: None,
        notes,
    })
}

/// The notes of a second-order fit: the convention, and the products the test leaves
/// undetermined.
pub(crate) fn second_order_notes(free: &[[bool; 6]; 3]) -> Vec<String> {
    let mut notes = vec![CONVENTION.to_string()];
    let undetermined = undetermined_products(free);
    if !undetermined.is_empty() {
        notes.push(format!(
            "second-order terms the test does not determine (taken as zero): {}",
            undetermined.join(", ")
        ));
    }
    notes
}
