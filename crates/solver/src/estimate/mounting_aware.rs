//! Least squares over the 12 coefficients plus the bench's own errors as nuisance parameters:
//! a small rotation per mounting (3 angles, block axes), the tilt of the shaft (one angle
//! for the levelling the readings were taken on) and each stop's true shaft angle (errors in
//! variables, [`super::angles`]), each under a zero-mean Gaussian prior of the bench's
//! accuracy. Gauss-Newton with an analytic Jacobian, solved by QR at each step after the
//! stops' angles are eliminated stop by stop.
//!
//! The model of a row in mounting `m` at recorded angle `phi` (the encoder's where present):
//! `U = U0 + K R(r_m)^T M_m g_P(phi + delta, t)`, `g_P` the specific force in platform axes with
//! shaft tilt `t` (see [`crate::geometry`]) and `delta` the stop's angle correction. A rotation
//! common to every mounting cannot be told from a rotation of `K`: that direction is held by
//! the priors alone and is reported as undetermined. Nor can a correction common to every stop
//! of a mounting be told from that mounting's rotation about the shaft: the angles' priors hold
//! it (alpha2, the zero of the angle, is absorbed by the rotations).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use super::angles::{AngleCorrection, AnglePriors, CorrectionSummary, Elimination};
use super::least_squares::LeastSquares;
use crate::estimate::fit::{covariance12, BenchEstimate, Estimator, Fit, SolveError, SolverKind};
use crate::geometry::{platform_specific_force, Mounting};
use crate::linalg::least_squares;
use crate::model::{Coefficients, COEFFICIENT_NAMES};
use crate::reading::Reading;
use crate::second_order::{free_terms, SecondOrder};
use crate::units::{arcsec_to_rad, rad_to_arcsec};

/// Default prior of the bracket's accuracy, per rotation axis, arc-seconds (one sigma).
pub const DEFAULT_BRACKET_PRIOR_ARCSEC: f64 = 90.0;
/// Default prior of the shaft's levelling, arc-seconds (one sigma).
pub const DEFAULT_TILT_PRIOR_ARCSEC: f64 = 30.0;

/// Voltage noise assumed for the first pass when rows carry no stds, volts.
const INITIAL_NOISE_GUESS_V: f64 = 1e-6;
/// Smallest noise estimate used from residuals, volts.
const NOISE_FLOOR_V: f64 = 1e-12;
/// Gauss-Newton steps at most (a stop under Huber's prior converges linearly, so more than
/// the handful a clean solve takes).
const MAX_ITERATIONS: usize = 100;
/// Beyond this many sigma of its prior a stop's angle prior turns from Gaussian to Huber's
/// (its pull on the angle stops growing), so that a slipped head or a misread encoder is taken
/// up by the stop's own angle instead of the coefficients; clean stops (almost all within 3
/// sigma) see the Gaussian prior.
pub const ANGLE_HUBER_SIGMA: f64 = 3.0;
/// A stop's angle correction beyond this many sigma of its spread under the encoder's noise is
/// reported as suspect (the solve's default outlier threshold).
pub const ANGLE_SUSPECT_SIGMA: f64 = 5.0;

/// One row's and channel's noise, volts.
type NoiseOf<'a> = dyn Fn(usize, usize) -> f64 + 'a;

/// The mounting-aware estimator and its priors.
#[derive(Debug, Clone, Copy)]
pub struct MountingAware {
    /// One-sigma prior of each rotation component of each mounting, arc-seconds.
    pub bracket_prior_arcsec: f64,
    /// One-sigma prior of the shaft's tilt, arc-seconds.
    pub tilt_prior_arcsec: f64,
    /// Estimate the shaft's tilt (otherwise it is taken as zero).
    pub estimate_tilt: bool,
    /// Each stop's angle as a measurement with these priors (errors in variables); `None`
    /// takes the recorded angles as exact.
    pub angles: Option<AnglePriors>,
}

impl Default for MountingAware {
    fn default() -> Self {
        MountingAware {
            bracket_prior_arcsec: DEFAULT_BRACKET_PRIOR_ARCSEC,
            tilt_prior_arcsec: DEFAULT_TILT_PRIOR_ARCSEC,
            estimate_tilt: true,
            angles: Some(AnglePriors::default()),
        }
    }
}

impl MountingAware {
    /// The estimator with its angle priors from the bench's stated tolerances (the encoder's
    /// noise and resolution, the head's setting error) and the default bracket and tilt priors.
    pub fn for_tolerances(tolerances: &crate::tolerances::BenchTolerances) -> Self {
        MountingAware {
            angles: Some(AnglePriors::from_tolerances(tolerances)),
            ..MountingAware::default()
        }
    }
}

/// The left Jacobian of SO(3) at rotation vector `r`.
fn left_jacobian(r: &Vector3<f64>) -> Matrix3<f64> {
    let theta = r.norm();
    let skew = r.cross_matrix();
    let (a, b) = if theta < 1e-3 {
        let t2 = theta * theta;
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / (theta * theta),
            (theta - theta.sin()) / (theta * theta * theta),
        )
    };
    Matrix3::identity() + skew * a + skew * skew * b
}

/// Parameter layout of one problem: the 12 coefficients, the free second-order terms (if
/// any), a rotation per mounting, the shaft's tilt.
struct Layout {
    mountings: Vec<Mounting>,
    /// The free second-order terms `(channel, term)`, at `12..12 + second_order.len()`.
    second_order: Vec<(usize, usize)>,
    /// Whether the model is the second-order one (even with no free term).
    quadratic: bool,
    tilt: Option<usize>,
    count: usize,
}

impl Layout {
    fn new(readings: &[Reading], estimate_tilt: bool, free: Option<&[[bool; 6]; 3]>) -> Self {
        let mut mountings: Vec<Mounting> = readings.iter().map(|r| r.mounting).collect();
        mountings.sort();
        mountings.dedup();
        let second_order: Vec<(usize, usize)> = free
            .map(|free| {
                (0..3)
                    .flat_map(|c| (0..6).filter(move |&t| free[c][t]).map(move |t| (c, t)))
                    .collect()
            })
            .unwrap_or_default();
        let base = 12 + second_order.len() + 3 * mountings.len();
        Layout {
            tilt: estimate_tilt.then_some(base),
            count: base + usize::from(estimate_tilt),
            mountings,
            second_order,
            quadratic: free.is_some(),
        }
    }

    fn rotation_offset(&self, mounting: Mounting) -> usize {
        12 + self.second_order.len()
            + 3 * self
                .mountings
                .iter()
                .position(|m| *m == mounting)
                .expect("known mounting")
    }

    /// Where parameter `index` lands in [`Coefficients::parameters`] (12 or 30), if it is one.
    fn coefficient_slot(&self, index: usize) -> Option<usize> {
        if index < 12 {
            return Some(index);
        }
        self.second_order
            .get(index - 12)
            .map(|(c, t)| 12 + 6 * c + t)
    }

    fn name(&self, index: usize) -> String {
        if index < 12 {
            return COEFFICIENT_NAMES[index].to_string();
        }
        if let Some((c, t)) = self.second_order.get(index - 12) {
            return format!(
                "Q{}.{}",
                ["x", "y", "z"][*c],
                crate::second_order::TERM_NAMES[*t]
            );
        }
        if Some(index) == self.tilt {
            return "shaft tilt".to_string();
        }
        let k = index - 12 - self.second_order.len();
        format!("{}.r{}", self.mountings[k / 3], ["x", "y", "z"][k % 3])
    }
}

/// The state of one Gauss-Newton iterate.
struct State<'a> {
    layout: &'a Layout,
    params: DVector<f64>,
    /// Each row's angle correction, radians (zero where the angle is taken as exact).
    angles: DVector<f64>,
}

impl State<'_> {
    fn coefficients(&self) -> Coefficients {
        let mut values = [0.0; 12];
        values.copy_from_slice(&self.params.as_slice()[..12]);
        let mut out = Coefficients::from_array(&values);
        if self.layout.quadratic {
            let mut q = SecondOrder::zero();
            for (k, (c, t)) in self.layout.second_order.iter().enumerate() {
                q.q_v_per_g2[*c][*t] = self.params[12 + k];
            }
            out.second_order = Some(q);
        }
        out
    }

    fn rotation_vector(&self, mounting: Mounting) -> Vector3<f64> {
        let o = self.layout.rotation_offset(mounting);
        Vector3::new(self.params[o], self.params[o + 1], self.params[o + 2])
    }

    fn tilt_rad(&self) -> f64 {
        self.layout.tilt.map(|i| self.params[i]).unwrap_or(0.0)
    }

    /// The shaft angle the model uses for row `k`, radians.
    fn phi_rad(&self, k: usize, reading: &Reading) -> f64 {
        reading.phi_used_deg().to_radians() + self.angles[k]
    }

    /// The model's specific force in block axes for row `k`.
    fn force(&self, k: usize, reading: &Reading) -> Vector3<f64> {
        let platform = platform_specific_force(self.phi_rad(k, reading), self.tilt_rad());
        Rotation3::from_scaled_axis(-self.rotation_vector(reading.mounting))
            * (reading.mounting.platform_to_block() * platform)
    }

    fn predicted(&self, k: usize, reading: &Reading) -> Vector3<f64> {
        self.coefficients().voltages(&self.force(k, reading))
    }
}

/// The linearised system with the stops' angles eliminated: what one Gauss-Newton step solves.
struct Reduced {
    /// Whitened Jacobian in the global parameters: 3 rows per reading, then the priors.
    jac: DMatrix<f64>,
    /// Whitened residuals of the same rows.
    res: DVector<f64>,
    /// The eliminated angle of each reading, where it has one.
    eliminated: Vec<Option<Elimination>>,
}

impl MountingAware {
    /// The prior of each row's angle, radians; `None` where it is taken as exact.
    fn angle_priors(&self, readings: &[Reading]) -> Vec<Option<f64>> {
        readings
            .iter()
            .map(|r| self.angles.and_then(|p| p.sigma_rad(r)))
            .collect()
    }

    /// The angle priors Huber's weights give at the current corrections: the prior's sigma times
    /// `sqrt(|z| / c)` where `|z| = |delta / sigma|` exceeds `c` ([`ANGLE_HUBER_SIGMA`]).
    fn robust_priors(priors: &[Option<f64>], angles: &DVector<f64>) -> Vec<Option<f64>> {
        priors
            .iter()
            .enumerate()
            .map(|(k, prior)| {
                prior.map(|s| {
                    let z = (angles[k] / s).abs();
                    s * (z / ANGLE_HUBER_SIGMA).max(1.0).sqrt()
                })
            })
            .collect()
    }

    /// The linearised system at `state` with each stop's angle eliminated from its rows.
    fn reduce(
        &self,
        state: &State,
        readings: &[Reading],
        priors: &[Option<f64>],
        sigma: &dyn Fn(usize, usize) -> f64,
    ) -> Reduced {
        let (mut jac, mut res, d_angle) = self.linearise(state, readings, sigma);
        let eliminated = priors
            .iter()
            .enumerate()
            .map(|(k, prior)| {
                prior.map(|s| {
                    Elimination::apply(k, &mut jac, &mut res, d_angle[k], s, state.angles[k])
                })
            })
            .collect();
        Reduced {
            jac,
            res,
            eliminated,
        }
    }

    /// Builds the weighted, prior-augmented linearised system at `state`: `(J, r)` with one row
    /// per (reading, channel) and one per global prior, and each row's whitened derivative in
    /// its own angle.
    fn linearise(
        &self,
        state: &State,
        readings: &[Reading],
        sigma: &dyn Fn(usize, usize) -> f64,
    ) -> (DMatrix<f64>, DVector<f64>, Vec<[f64; 3]>) {
        let layout = state.layout;
        let priors = layout.count - 12 - layout.second_order.len();
        let rows = 3 * readings.len() + priors;
        let mut jac = DMatrix::zeros(rows, layout.count);
        let mut res = DVector::zeros(rows);
        let mut d_angle = Vec::with_capacity(readings.len());
        let coefficients = state.coefficients();
        let k = coefficients.k_v_per_g;
        let tilt = state.tilt_rad();
        for (r, reading) in readings.iter().enumerate() {
            let phi = state.phi_rad(r, reading);
            let rot_vec = state.rotation_vector(reading.mounting);
            // The force is R(-r) v; d(R(-r) v)/dr = [R(-r) v]x J_l(-r).
            let rotation = Rotation3::from_scaled_axis(-rot_vec);
            let mount = reading.mounting.platform_to_block();
            let force = rotation * (mount * platform_specific_force(phi, tilt));
            // d U / d a: K, plus the second-order terms' gradient.
            let sensitivity = match &coefficients.second_order {
                Some(q) => k + q.jacobian(&force),
                None => k,
            };
            let d_rotation = sensitivity * force.cross_matrix() * left_jacobian(&(-rot_vec));
            let (sp, cp) = phi.sin_cos();
            let (st, ct) = tilt.sin_cos();
            let d_tilt = sensitivity * (rotation * (mount * Vector3::new(-st * sp, -ct, -st * cp)));
            let d_phi = sensitivity * (rotation * (mount * Vector3::new(ct * cp, 0.0, -ct * sp)));
            d_angle.push([0, 1, 2].map(|c| d_phi[c] / sigma(r, c)));
            let squares = crate::second_order::monomials(&force);
            let predicted = coefficients.voltages(&force);
            let rot_offset = layout.rotation_offset(reading.mounting);
            for c in 0..3 {
                let row = 3 * r + c;
                let w = 1.0 / sigma(r, c);
                res[row] = (reading.u_v[c] - predicted[c]) * w;
                jac[(row, c)] = w;
                for j in 0..3 {
                    jac[(row, 3 + 3 * c + j)] = force[j] * w;
                    jac[(row, rot_offset + j)] = d_rotation[(c, j)] * w;
                }
                for (k, (channel, term)) in layout.second_order.iter().enumerate() {
                    if *channel == c {
                        jac[(row, 12 + k)] = squares[*term] * w;
                    }
                }
                if let Some(t) = layout.tilt {
                    jac[(row, t)] = d_tilt[c] * w;
                }
            }
        }
        let bracket_sigma = arcsec_to_rad(self.bracket_prior_arcsec);
        let tilt_sigma = arcsec_to_rad(self.tilt_prior_arcsec);
        for p in 0..priors {
            let index = 12 + layout.second_order.len() + p;
            let s = if Some(index) == layout.tilt {
                tilt_sigma
            } else {
                bracket_sigma
            };
            let row = 3 * readings.len() + p;
            jac[(row, index)] = 1.0 / s;
            res[row] = -state.params[index] / s;
        }
        (jac, res, d_angle)
    }

    /// Gauss-Newton from `start` with the given per-row noise; returns the final state's
    /// parameters and angle corrections.
    fn iterate(
        &self,
        layout: &Layout,
        start: &Coefficients,
        readings: &[Reading],
        priors: &[Option<f64>],
        sigma: &dyn Fn(usize, usize) -> f64,
    ) -> Result<(DVector<f64>, DVector<f64>), SolveError> {
        let mut params = DVector::zeros(layout.count);
        params.as_mut_slice()[..12].copy_from_slice(&start.to_array());
        let mut angles = DVector::zeros(readings.len());
        let mut last_step = f64::INFINITY;
        for _ in 0..MAX_ITERATIONS {
            let state = State {
                layout,
                params: params.clone(),
                angles: angles.clone(),
            };
            let robust = Self::robust_priors(priors, &state.angles);
            let reduced = self.reduce(&state, readings, &robust, sigma);
            let (step, _) = least_squares(&reduced.jac, &reduced.res)?;
            let mut angle_step = 0.0f64;
            for e in reduced.eliminated.iter().flatten() {
                let d = e.step(&step);
                angles[e.row] += d;
                angle_step = angle_step.max(d.abs());
            }
            params += &step;
            last_step = step
                .iter()
                .zip(params.iter())
                .map(|(d, p)| d.abs() / (1.0 + p.abs()))
                .fold(angle_step, f64::max);
            if last_step < 1e-12 {
                return Ok((params, angles));
            }
        }
        Err(SolveError::NotConverged {
            solver: SolverKind::MountingAware,
            iterations: MAX_ITERATIONS,
            last_step,
        })
    }

    /// Parameter directions the data alone leave undetermined (held by the priors alone).
    fn undetermined(&self, layout: &Layout, jac: &DMatrix<f64>, data_rows: usize) -> Vec<String> {
        let mut data = jac.rows(0, data_rows).into_owned();
        for c in 0..data.ncols() {
            let norm = data.column(c).norm();
            if norm > 0.0 {
                data.column_mut(c).scale_mut(1.0 / norm);
            }
        }
        let svd = data.svd(false, true);
        let v_t = svd.v_t.expect("requested V^T");
        let largest = svd.singular_values.max();
        let mut out = Vec::new();
        for (k, &s) in svd.singular_values.iter().enumerate() {
            if s > 1e-7 * largest {
                continue;
            }
            let row = v_t.row(k);
            let mut parts: Vec<(usize, f64)> =
                row.iter().enumerate().map(|(i, v)| (i, v.abs())).collect();
            parts.sort_by(|a, b| b.1.total_cmp(&a.1));
            let named: Vec<String> = parts
                .iter()
                .take_while(|(_, v)| *v > 0.15)
                .take(6)
                .map(|(i, _)| layout.name(*i))
                .collect();
            out.push(format!(
                "a combination of {} (held by the priors)",
                named.join(", ")
            ));
        }
        out
    }
}

impl Estimator for MountingAware {
    fn kind(&self) -> SolverKind {
        SolverKind::MountingAware
    }

    fn fit(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        self.fit_with(readings, None)
    }

    fn fit_second_order(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        let free = free_terms(&super::least_squares::row_forces(readings));
        self.fit_with(readings, Some(free))
    }
}

impl MountingAware {
    /// The fit of the linear model, or with `free` of the second-order one.
    fn fit_with(
        &self,
        readings: &[Reading],
        free: Option<[[bool; 6]; 3]>,
    ) -> Result<Fit, SolveError> {
        let start = LeastSquares.fit(readings)?.coefficients;
        let layout = Layout::new(readings, self.estimate_tilt, free.as_ref());
        let priors = self.angle_priors(readings);
        let all_have_std = readings.iter().all(|r| r.std_v.is_some());
        let (params, angles, sigma, noise_note): (_, _, Box<NoiseOf>, _) = if all_have_std {
            let sigma =
                |r: usize, c: usize| readings[r].std_of_mean_v().expect("checked")[c].max(1e-15);
            let (p, a) = self.iterate(&layout, &start, readings, &priors, &sigma)?;
            (p, a, Box::new(sigma), None)
        } else {
            // No stds: a first pass with a guessed noise, then the noise from its residuals,
            // over the degrees of freedom the parameters leave (each angle counts by the share
            // of it the data determine).
            let guess = |_: usize, _: usize| INITIAL_NOISE_GUESS_V;
            let (first, first_angles) = self.iterate(&layout, &start, readings, &priors, &guess)?;
            let state = State {
                layout: &layout,
                params: first,
                angles: first_angles,
            };
            let rss: f64 = readings
                .iter()
                .enumerate()
                .map(|(k, r)| (r.voltages() - state.predicted(k, r)).norm_squared())
                .sum();
            let robust = Self::robust_priors(&priors, &state.angles);
            let reduced = self.reduce(&state, readings, &robust, &guess);
            let (_, cov) = least_squares(&reduced.jac, &reduced.res)?;
            let angle_share = determined_angle_share(&reduced, &cov);
            let dof = (3 * readings.len()) as f64 - layout.count as f64 - angle_share;
            let noise = (rss / dof.max(1.0)).sqrt().max(NOISE_FLOOR_V);
            let estimated = move |_: usize, _: usize| noise;
            let (p, a) = self.iterate(
                &layout,
                &state.coefficients(),
                readings,
                &priors,
                &estimated,
            )?;
            (
                p,
                a,
                Box::new(estimated),
                Some(format!(
                    "rows carry no stds: noise estimated from the residuals as {noise:.3e} V"
                )),
            )
        };
        let state = State {
            layout: &layout,
            params,
            angles,
        };
        // The covariance and the influence matrix at the converged state: a change dU of row k,
        // channel c moves the whitened residual by dU / sigma, which the angle's elimination
        // mixes into the stop's three reduced rows (H[1 + i, c]); the Gauss-Newton step (and so
        // the estimate) moves by (J^T J)^-1 J^T of those rows.
        let robust = Self::robust_priors(&priors, &state.angles);
        let reduced = self.reduce(&state, readings, &robust, sigma.as_ref());
        let (_, cov) = least_squares(&reduced.jac, &reduced.res)?;
        let data_rows = 3 * readings.len();
        let estimated = 12 + layout.second_order.len();
        let gain = cov.rows(0, estimated) * reduced.jac.rows(0, data_rows).transpose();
        let parameters = if layout.quadratic { 30 } else { 12 };
        let mut influence = DMatrix::zeros(parameters, data_rows);
        for index in 0..estimated {
            let slot = layout.coefficient_slot(index).expect("a coefficient");
            for r in 0..readings.len() {
                for c in 0..3 {
                    let through = match &reduced.eliminated[r] {
                        Some(e) => (0..3)
                            .map(|i| gain[(index, 3 * r + i)] * e.mixing(i, c))
                            .sum(),
                        None => gain[(index, 3 * r + c)],
                    };
                    influence[(slot, 3 * r + c)] = through / sigma(r, c);
                }
            }
        }
        let residual_spread = residual_spread(&reduced, &cov, readings.len());
        let sigma_for_diagnosis = |_: usize, _: usize| 1.0;
        let (jac, _, _) = self.linearise(&state, readings, &sigma_for_diagnosis);
        let undetermined = self.undetermined(&layout, &jac, 3 * readings.len());
        let params = &state.params;
        let mut rotation = BTreeMap::new();
        let mut rotation_std = BTreeMap::new();
        for &m in &layout.mountings {
            let o = layout.rotation_offset(m);
            rotation.insert(m, [0, 1, 2].map(|j| rad_to_arcsec(params[o + j])));
            rotation_std.insert(
                m,
                [0, 1, 2].map(|j| rad_to_arcsec(cov[(o + j, o + j)].max(0.0).sqrt())),
            );
        }
        let (tilt, tilt_std) = match layout.tilt {
            Some(t) => (
                rad_to_arcsec(params[t]),
                rad_to_arcsec(cov[(t, t)].max(0.0).sqrt()),
            ),
            None => (0.0, 0.0),
        };
        let angle_corrections: Vec<AngleCorrection> = reduced
            .eliminated
            .iter()
            .flatten()
            .map(|e| {
                e.correction(
                    state.angles[e.row],
                    e.variance(&cov),
                    priors[e.row].expect("an eliminated angle has a prior"),
                    readings[e.row].phi_read_deg.is_some(),
                    ANGLE_SUSPECT_SIGMA,
                )
            })
            .collect();
        let angle_share = determined_angle_share(&reduced, &cov);
        let coefficients = state.coefficients();
        let predicted_v = readings
            .iter()
            .enumerate()
            .map(|(k, r)| Some(state.predicted(k, r)))
            .collect();
        let mut notes: Vec<String> = noise_note.into_iter().collect();
        if layout.tilt.is_none() {
            notes.push("shaft tilt not estimated (taken as zero)".to_string());
        }
        if !angle_corrections.is_empty() {
            notes.push(angle_note(&angle_corrections, angle_share));
        }
        if let Some(free) = &free {
            notes.extend(super::least_squares::second_order_notes(free));
        }
        Ok(Fit {
            coefficients,
            covariance: Some(covariance12(&cov)),
            predicted_v,
            parameters: layout.count + angle_share.round() as usize,
            bench: Some(BenchEstimate {
                mounting_rotation_arcsec: rotation,
                mounting_rotation_std_arcsec: rotation_std,
                shaft_tilt_arcsec: tilt,
                shaft_tilt_std_arcsec: tilt_std,
                undetermined,
                angle_corrections,
            }),
            notes,
            influence: Some(influence),
            residual_spread: Some(residual_spread),
        })
    }
}

/// Each data row's residual spread relative to its noise, `sqrt(1 - h)`, `h` the row's leverage
/// in the full problem: after a stop's reflection `H` its first row is taken whole by the
/// stop's angle and the other three have the reduced system's leverage, so a data row `c` has
/// `h = H[0, c]^2 + m^T C m`, `m = sum_i H[1 + i, c] J_red[3 k + i]`.
fn residual_spread(reduced: &Reduced, cov: &DMatrix<f64>, rows: usize) -> Vec<[f64; 3]> {
    (0..rows)
        .map(|k| {
            [0, 1, 2].map(|c| {
                let (angle, m) = match &reduced.eliminated[k] {
                    Some(e) => {
                        let m = (0..3)
                            .map(|i| reduced.jac.row(3 * k + i) * e.mixing(i, c))
                            .fold(nalgebra::RowDVector::zeros(reduced.jac.ncols()), |a, b| {
                                a + b
                            });
                        (e.absorbed(c), m)
                    }
                    None => (0.0, reduced.jac.row(3 * k + c).into_owned()),
                };
                let h = angle + (&m * cov * m.transpose())[(0, 0)];
                (1.0 - h).max(0.0).sqrt()
            })
        })
        .collect()
}

/// How many of the stops' angles the data determine, summed over the stops: each angle counts
/// by `1 - posterior variance / prior variance` (0 when its prior alone holds it, 1 when the
/// voltages alone fix it), the effective number of parameters they add.
fn determined_angle_share(reduced: &Reduced, cov: &DMatrix<f64>) -> f64 {
    reduced
        .eliminated
        .iter()
        .flatten()
        .map(|e| (1.0 - e.variance(cov) / (e.sigma_rad * e.sigma_rad)).clamp(0.0, 1.0))
        .sum()
}

/// One line on the stops' angle corrections: their spread against the encoder's noise and the
/// stops whose correction is suspect.
fn angle_note(corrections: &[AngleCorrection], share: f64) -> String {
    let Some(summary) = CorrectionSummary::of(corrections) else {
        return "no stop angle estimated".to_string();
    };
    let largest = summary.largest;
    let suspect: Vec<String> = corrections
        .iter()
        .filter(|c| c.suspect)
        .map(|c| format!("row {} ({:+.1}\")", c.row + 1, c.correction_arcsec))
        .collect();
    let mut note = format!(
        "stop angles estimated with the voltages (errors in variables): corrections RMS \
         {:.2}\" against a prior of {:.2}\", the data determine {share:.1} of {} \
         angles; largest {:+.2}\" at row {} ({:.1} sigma)",
        summary.rms_arcsec,
        summary.prior_arcsec,
        summary.count,
        largest.correction_arcsec,
        largest.row + 1,
        largest.normalized.abs(),
    );
    if !suspect.is_empty() {
        note.push_str(&format!(
            "; suspect angles (beyond {ANGLE_SUSPECT_SIGMA} sigma of the encoder's noise: a \
             slipped head or a misread encoder): {}",
            suspect.join(", ")
        ));
    }
    note
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn left_jacobian_matches_finite_differences() {
        let r = Vector3::new(3e-4, -2e-4, 5e-4);
        let v = Vector3::new(0.3, 0.5, -0.8);
        let analytic = -((Rotation3::from_scaled_axis(r) * v).cross_matrix() * left_jacobian(&r));
        for j in 0..3 {
            let mut dr = Vector3::zeros();
            dr[j] = 1e-7;
            let numeric = (Rotation3::from_scaled_axis(r + dr) * v
                - Rotation3::from_scaled_axis(r - dr) * v)
                / 2e-7;
            for i in 0..3 {
                assert!((numeric[i] - analytic[(i, j)]).abs() < 1e-9, "{i}{j}");
            }
        }
        // Also far from zero, where the closed form is used.
        let big = Vector3::new(0.3, 0.2, -0.4);
        let analytic =
            -((Rotation3::from_scaled_axis(big) * v).cross_matrix() * left_jacobian(&big));
        let mut dr = Vector3::zeros();
        dr[1] = 1e-7;
        let numeric = (Rotation3::from_scaled_axis(big + dr) * v
            - Rotation3::from_scaled_axis(big - dr) * v)
            / 2e-7;
        assert!((numeric - analytic.column(1)).norm() < 1e-8);
    }
}
