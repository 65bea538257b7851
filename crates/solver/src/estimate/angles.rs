//! Each stop's true shaft angle as a measured quantity (errors in variables): its prior from the
//! encoder (or, without one, from the dividing head's setting), the per-stop elimination that
//! keeps the solve as small as it was without the angles, and the correction each stop gets.
//!
//! The true angle of stop `k` is `phi_k + delta_k`, `phi_k` the encoder's reading (the commanded
//! angle without an encoder) and `delta_k` a nuisance parameter under the prior
//! `N(0, sigma_k^2)`: `sigma_k` is the encoder's noise and its quantisation
//! (`sqrt(noise^2 + resolution^2 / 12)`, GUM 4.3.7 for the rectangular quantisation error), or
//! alpha4 / 3 where the row has no encoder reading. The voltages' own gravity direction then
//! corrects each angle as far as the data allow. Beyond 3 sigma the prior is Huber's (the
//! estimator reweights it), so one slipped stop is taken up by its own angle.
//!
//! Each `delta_k` enters only the three rows of its stop and its own prior row, so it is
//! eliminated stop by stop (a Householder reflection of those four rows, the QR form of the
//! Schur complement): the reduced system has the same rows and columns as the one with exact
//! angles, its solution and its covariance are those of the full problem for the other
//! parameters, and `delta_k` follows by back-substitution.

use nalgebra::{DMatrix, DVector, Vector4};
use serde::{Deserialize, Serialize};

use crate::reading::Reading;
use crate::tolerances::BenchTolerances;
use crate::units::{arcsec_to_rad, rad_to_arcsec};

/// Default one-sigma noise of the encoder's reading, arc-seconds (the lab default of
/// [`crate::uncertainty::TolerancesConfig`]).
pub const DEFAULT_ENCODER_NOISE_ARCSEC: f64 = 1.0;
/// Default resolution (quantisation step) of the encoder, arc-seconds: 0.0001 deg.
pub const DEFAULT_ENCODER_RESOLUTION_ARCSEC: f64 = 0.36;
/// Default three-sigma setting error of the dividing head (alpha4), arc-seconds.
pub const DEFAULT_ANGLE_SETTING_ARCSEC: f64 = 10.0;

/// How well each stop's angle is known before the voltages are seen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnglePriors {
    /// One-sigma noise of the encoder's reading, arc-seconds.
    pub encoder_noise_arcsec: f64,
    /// The encoder's resolution, arc-seconds.
    pub encoder_resolution_arcsec: f64,
    /// alpha4: three-sigma setting error of the head, arc-seconds (rows without an encoder
    /// reading).
    pub angle_setting_arcsec: f64,
}

impl Default for AnglePriors {
    fn default() -> Self {
        AnglePriors {
            encoder_noise_arcsec: DEFAULT_ENCODER_NOISE_ARCSEC,
            encoder_resolution_arcsec: DEFAULT_ENCODER_RESOLUTION_ARCSEC,
            angle_setting_arcsec: DEFAULT_ANGLE_SETTING_ARCSEC,
        }
    }
}

impl AnglePriors {
    /// The priors a bench's stated tolerances give.
    pub fn from_tolerances(tolerances: &BenchTolerances) -> Self {
        AnglePriors {
            encoder_noise_arcsec: tolerances.encoder_noise_arcsec,
            encoder_resolution_arcsec: tolerances.encoder_resolution_arcsec,
            angle_setting_arcsec: tolerances.angle_setting_arcsec,
        }
    }

    /// One-sigma uncertainty of an angle read by the encoder (`true`) or only commanded,
    /// arc-seconds.
    pub fn sigma_arcsec(&self, encoder: bool) -> f64 {
        if encoder {
            (self.encoder_noise_arcsec.powi(2) + self.encoder_resolution_arcsec.powi(2) / 12.0)
                .sqrt()
        } else {
            self.angle_setting_arcsec / 3.0
        }
    }

    /// The prior of a row's angle, radians; `None` when it is exact (no angle parameter).
    pub(crate) fn sigma_rad(&self, reading: &Reading) -> Option<f64> {
        let s = self.sigma_arcsec(reading.phi_read_deg.is_some());
        (s.is_finite() && s > 0.0).then(|| arcsec_to_rad(s))
    }
}

/// One stop's estimated angle correction: the true angle the voltages and the encoder together
/// imply, minus the angle the row recorded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AngleCorrection {
    /// 0-based index into the readings solved.
    pub row: usize,
    /// Whether the recorded angle is the encoder's (else the commanded one).
    pub encoder: bool,
    /// The correction, arc-seconds (estimated true angle minus the recorded one).
    pub correction_arcsec: f64,
    /// Its posterior standard deviation, arc-seconds.
    pub std_arcsec: f64,
    /// The prior: the encoder's (or the head's) one-sigma uncertainty, arc-seconds.
    pub prior_arcsec: f64,
    /// The correction over its spread were the recorded angle right
    /// (`sqrt(prior^2 - std^2)`): the residual against the encoder, in sigma.
    pub normalized: f64,
    /// Whether `|normalized|` exceeds the solve's outlier threshold: an angle far beyond the
    /// encoder's noise (a slipped head, a misread encoder).
    pub suspect: bool,
}

/// The corrections of a solve at a glance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectionSummary {
    /// How many stops' angles were estimated.
    pub count: usize,
    /// RMS of the corrections, arc-seconds.
    pub rms_arcsec: f64,
    /// Mean prior, arc-seconds.
    pub prior_arcsec: f64,
    /// Mean posterior u, arc-seconds.
    pub std_arcsec: f64,
    /// The correction largest in sigma.
    pub largest: AngleCorrection,
}

impl CorrectionSummary {
    /// The summary of `corrections`; `None` when there are none.
    pub fn of(corrections: &[AngleCorrection]) -> Option<Self> {
        let largest = *corrections
            .iter()
            .max_by(|a, b| a.normalized.abs().total_cmp(&b.normalized.abs()))?;
        let n = corrections.len() as f64;
        let mean = |f: fn(&AngleCorrection) -> f64| corrections.iter().map(f).sum::<f64>() / n;
        Some(CorrectionSummary {
            count: corrections.len(),
            rms_arcsec: mean(|c| c.correction_arcsec.powi(2)).sqrt(),
            prior_arcsec: mean(|c| c.prior_arcsec),
            std_arcsec: mean(|c| c.std_arcsec),
            largest,
        })
    }
}

/// One stop's angle eliminated from its four rows (three channels and the angle's prior).
#[derive(Debug, Clone)]
pub(crate) struct Elimination {
    /// The stop's row.
    pub row: usize,
    /// The prior, radians.
    pub sigma_rad: f64,
    /// The reflection `H = I - 2 v v^T / v^T v` (symmetric, orthogonal).
    householder: Matrix4,
    /// `H j`'s first (only non-zero) element, `j` the angle's column.
    alpha: f64,
    /// First row of `H A`, `A` the stop's four rows in the other parameters.
    head: DVector<f64>,
    /// First element of `H r`.
    head_residual: f64,
}

type Matrix4 = nalgebra::Matrix4<f64>;

impl Elimination {
    /// Eliminates the angle from rows `3 row .. 3 row + 3` of `(jac, res)` in place (those rows
    /// become the three rows orthogonal to the angle's column), given the angle's data column
    /// `d_angle` (whitened), its prior `sigma_rad` and its current value `delta_rad`.
    pub fn apply(
        row: usize,
        jac: &mut DMatrix<f64>,
        res: &mut DVector<f64>,
        d_angle: [f64; 3],
        sigma_rad: f64,
        delta_rad: f64,
    ) -> Self {
        let j = Vector4::new(d_angle[0], d_angle[1], d_angle[2], 1.0 / sigma_rad);
        let norm = j.norm();
        // v = j + sign(j0) |j| e1, so that H j = -sign(j0) |j| e1 without cancellation.
        let sign = if j[0] >= 0.0 { 1.0 } else { -1.0 };
        let mut v = j;
        v[0] += sign * norm;
        let householder = Matrix4::identity() - v * v.transpose() * (2.0 / v.norm_squared());
        let alpha = -sign * norm;
        let base = 3 * row;
        let cols = jac.ncols();
        // The stop's four rows: three data rows and the prior's, which has no other parameter.
        let mut block = DMatrix::zeros(4, cols);
        block.rows_mut(0, 3).copy_from(&jac.rows(base, 3));
        let r = Vector4::new(
            res[base],
            res[base + 1],
            res[base + 2],
            -delta_rad / sigma_rad,
        );
        let reflected = DMatrix::from_fn(4, cols, |i, c| {
            (0..4).map(|m| householder[(i, m)] * block[(m, c)]).sum()
        });
        let reflected_r = householder * r;
        jac.rows_mut(base, 3).copy_from(&reflected.rows(1, 3));
        for i in 0..3 {
            res[base + i] = reflected_r[1 + i];
        }
        Elimination {
            row,
            sigma_rad,
            householder,
            alpha,
            head: reflected.row(0).transpose(),
            head_residual: reflected_r[0],
        }
    }

    /// The angle's step, given the other parameters' step `x`.
    pub fn step(&self, x: &DVector<f64>) -> f64 {
        (self.head_residual - self.head.dot(x)) / self.alpha
    }

    /// The angle's posterior variance, radians^2, given the other parameters' covariance `cov`
    /// (whitened: the `(J^T J)^-1` of the reduced system).
    pub fn variance(&self, cov: &DMatrix<f64>) -> f64 {
        (1.0 + (self.head.transpose() * cov * &self.head)[(0, 0)]) / (self.alpha * self.alpha)
    }

    /// How reduced row `3 row + i` (i = 0..3) depends on the stop's whitened data row `c`:
    /// `H[1 + i, c]`.
    pub fn mixing(&self, i: usize, c: usize) -> f64 {
        self.householder[(1 + i, c)]
    }

    /// The share of the stop's whitened data row `c` its angle takes whole: `H[0, c]^2`.
    pub fn absorbed(&self, c: usize) -> f64 {
        self.householder[(0, c)].powi(2)
    }

    /// The correction's report, from its value, its posterior variance and the stated prior
    /// (not the robust one the solve may have given the stop).
    pub fn correction(
        &self,
        delta_rad: f64,
        variance_rad2: f64,
        prior_rad: f64,
        encoder: bool,
        threshold_sigma: f64,
    ) -> AngleCorrection {
        let prior = prior_rad;
        // The spread of the estimate were the recorded angle right: prior minus posterior.
        let spread = (prior * prior - variance_rad2)
            .max(1e-6 * prior * prior)
            .sqrt();
        let normalized = delta_rad / spread;
        AngleCorrection {
            row: self.row,
            encoder,
            correction_arcsec: rad_to_arcsec(delta_rad),
            std_arcsec: rad_to_arcsec(variance_rad2.max(0.0).sqrt()),
            prior_arcsec: rad_to_arcsec(prior),
            normalized,
            suspect: normalized.abs() > threshold_sigma,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::least_squares;

    /// The reduced system gives the full system's solution and covariance for the other
    /// parameters, and the back-substituted angles and their variances are the full ones.
    #[test]
    fn elimination_equals_the_full_solve() {
        // Two stops, two other parameters, one angle per stop.
        let a = DMatrix::from_row_slice(
            6,
            2,
            &[1.0, 0.2, 0.5, 1.0, -0.3, 0.7, 0.9, -0.4, 0.1, 1.2, 0.6, 0.3],
        );
        let res = DVector::from_row_slice(&[0.3, -0.2, 0.5, 0.1, 0.4, -0.6]);
        let d = [[0.8, -0.1, 0.4], [-0.5, 0.9, 0.2]];
        let sigma = [0.7, 1.3];
        let delta = [0.05, -0.02];
        // The full system: columns (x0, x1, delta0, delta1), rows 6 data + 2 priors.
        let mut full = DMatrix::zeros(8, 4);
        let mut full_r = DVector::zeros(8);
        for i in 0..6 {
            full[(i, 0)] = a[(i, 0)];
            full[(i, 1)] = a[(i, 1)];
            full[(i, 2 + i / 3)] = d[i / 3][i % 3];
            full_r[i] = res[i];
        }
        for k in 0..2 {
            full[(6 + k, 2 + k)] = 1.0 / sigma[k];
            full_r[6 + k] = -delta[k] / sigma[k];
        }
        let (x_full, cov_full) = least_squares(&full, &full_r).unwrap();
        let mut jac = a.clone();
        let mut r = res.clone();
        let eliminated: Vec<Elimination> = (0..2)
            .map(|k| Elimination::apply(k, &mut jac, &mut r, d[k], sigma[k], delta[k]))
            .collect();
        let (x, cov) = least_squares(&jac, &r).unwrap();
        for i in 0..2 {
            assert!((x[i] - x_full[i]).abs() < 1e-12, "x{i}");
            for j in 0..2 {
                assert!((cov[(i, j)] - cov_full[(i, j)]).abs() < 1e-12);
            }
        }
        for k in 0..2 {
            let e = &eliminated[k];
            assert!((e.step(&x) - x_full[2 + k]).abs() < 1e-12, "delta{k}");
            assert!((e.variance(&cov) - cov_full[(2 + k, 2 + k)]).abs() < 1e-12);
        }
    }

    #[test]
    fn the_prior_combines_noise_and_quantisation() {
        let p = AnglePriors::default();
        // sqrt(1 + 0.36^2 / 12) = 1.0054
        assert!((p.sigma_arcsec(true) - 1.005385).abs() < 1e-6);
        assert!((p.sigma_arcsec(false) - 10.0 / 3.0).abs() < 1e-12);
    }
}
