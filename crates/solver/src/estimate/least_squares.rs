//! Linear least squares on every reading of any plan. Each channel `i` is its own problem in
//! `(U0_i, K_ix, K_iy, K_iz)` with design rows `(1, a)`, `a` the nominal specific force at the
//! encoder's angle (else the set angle), weighted by the rows' std of the mean when present.
//! The covariance is scaled by each channel's residual variance (reduced chi-square).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::{covariance12, Estimator, Fit, SolveError, SolverKind};
use crate::geometry::nominal_specific_force;
use crate::linalg::least_squares;
use crate::model::{k_index, u0_index, Axis, Coefficients};
use crate::observability::unobservable_coefficients;
use crate::reading::Reading;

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
        let forces = row_forces(readings);
        if let Some(missing) = unobservable_coefficients(&forces) {
            return Err(SolveError::Unobservable(missing));
        }
        let n = readings.len();
        let mut u0 = Vector3::zeros();
        let mut k = Matrix3::zeros();
        let mut cov = DMatrix::zeros(12, 12);
        // d x / d U_kc = (A^T A)^-1 A_k^T w_k for the weighted design A of channel c.
        let mut influence = DMatrix::zeros(12, 3 * n);
        for channel in Axis::ALL {
            let c = channel.index();
            let weight = |row: usize| -> f64 {
                readings[row]
                    .std_of_mean_v()
                    .map(|s| 1.0 / s[c].max(1e-15))
                    .unwrap_or(1.0)
            };
            let a = DMatrix::from_fn(n, 4, |row, col| {
                let value = if col == 0 { 1.0 } else { forces[row][col - 1] };
                value * weight(row)
            });
            let b = DVector::from_fn(n, |row, _| readings[row].u_v[c] * weight(row));
            let (x, unscaled) = least_squares(&a, &b)?;
            let residual = &a * &x - &b;
            let dof = n.saturating_sub(4);
            let variance_factor = if dof > 0 {
                residual.norm_squared() / dof as f64
            } else {
                0.0
            };
            u0[c] = x[0];
            for j in 0..3 {
                k[(c, j)] = x[1 + j];
            }
            let index = |col: usize| {
                if col == 0 {
                    u0_index(channel)
                } else {
                    k_index(channel, Axis::ALL[col - 1])
                }
            };
            for p in 0..4 {
                for q in 0..4 {
                    cov[(index(p), index(q))] = unscaled[(p, q)] * variance_factor;
                }
            }
            let gain = &unscaled * a.transpose();
            for row in 0..n {
                for p in 0..4 {
                    influence[(index(p), 3 * row + c)] = gain[(p, row)] * weight(row);
                }
            }
        }
        let coefficients = Coefficients {
            u0_v: u0,
            k_v_per_g: k,
        };
        let predicted_v = forces
            .iter()
            .map(|f| Some(coefficients.voltages(f)))
            .collect();
        Ok(Fit {
            coefficients,
            covariance: Some(covariance12(&cov)),
            predicted_v,
            parameters: 12,
            bench: None,
            influence: Some(influence),
            notes: Vec::new(),
        })
    }
}
