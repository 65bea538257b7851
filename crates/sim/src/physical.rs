//! A physical bench for honesty runs: a stand, an encoder and three voltmeters drawn from
//! trical-sim's own error model, not from the distributions the GUM budget assumes.
//!
//! The budget (`trical_solver::uncertainty`) takes a lab's stated bounds as uniform
//! distributions (alpha1..alpha3, each voltmeter's gain and offset), independent of each
//! other, and no drift. A real bench is not like that, and this one is not either:
//!
//! - the shaft's tilt and zero are **normal**, one sigma half the stated bound;
//! - each mounting's bracket rotation is **normal per axis, correlated between axes**
//!   (correlation [`PhysicalSpread::bracket_correlation`], [`BRACKET_AXIS_CORRELATION`] by
//!   default: one machining error tilts it about two axes at
//!   once), one sigma half the bound;
//! - each voltmeter's gain and offset error are **normal**, one sigma half its 1-year
//!   specification (the specification as a 95 % bound);
//! - each channel **drifts within a pass**, linearly from the pass's first stop to its last,
//!   by a normal amount of one sigma [`PhysicalSpread::drift_v_per_pass`];
//! - the angle setting error is normal (its stated bound three sigma, as the budget takes it),
//!   the encoder's noise normal and its reading quantised.
//!
//! The voltages come from [`crate::physics`] (model 1 of the true block at the true
//! attitude), through the meters' errors; the solver's `simulate` module is not used.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use trical_solver::uncertainty::BenchTolerances;
use trical_solver::{BenchErrors, Coefficients, Mounting, Reading, TestPlan};

use crate::physics::{specific_force, Attitude};

/// The usual correlation of a bracket's rotation about its three axes.
pub const BRACKET_AXIS_CORRELATION: f64 = 0.5;

/// How widely the physical bench's errors spread, from what a lab states.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicalSpread {
    /// The lab's statement, whose bounds set the spreads (see the module doc).
    pub stated: BenchTolerances,
    /// One sigma of each channel's drift over a pass, volts.
    pub drift_v_per_pass: f64,
    /// The correlation of a bracket's rotation between its axes (0 to 1).
    pub bracket_correlation: f64,
    /// One sigma of the noise of an averaged reading, volts.
    pub noise_v: f64,
    /// Readings averaged per stop (their std is recorded as `noise_v * sqrt(samples)`).
    pub samples: u32,
}

/// One drawn bench: its stand's errors, its meters' errors and each channel's drift.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicalBench {
    /// alpha1, alpha2 and each mounting's bracket.
    pub errors: BenchErrors,
    /// Each voltmeter's relative gain error.
    pub gain: [f64; 3],
    /// Each voltmeter's offset error, volts.
    pub offset_v: [f64; 3],
    /// Each channel's drift over one pass, volts.
    pub drift_v_per_pass: [f64; 3],
    spread: PhysicalSpread,
}

fn normal<R: Rng + ?Sized>(sigma: f64, rng: &mut R) -> f64 {
    if sigma > 0.0 {
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}

impl PhysicalBench {
    /// Draws a bench for `mountings` from `spread`.
    pub fn draw<R: Rng + ?Sized>(
        spread: &PhysicalSpread,
        mountings: &[Mounting],
        rng: &mut R,
    ) -> Self {
        let s = &spread.stated;
        let shaft_tilt_arcsec = normal(s.shaft_tilt_arcsec / 2.0, rng);
        let phi_zero_arcsec = normal(s.phi_zero_arcsec / 2.0, rng);
        let rho = spread.bracket_correlation.clamp(0.0, 1.0);
        let bracket_arcsec = mountings
            .iter()
            .map(|m| {
                // A common part and an own part per axis: correlation rho, one sigma b / 2.
                let sigma = s.bracket_arcsec / 2.0;
                let common = normal(1.0, rng);
                let axes = [(); 3]
                    .map(|_| sigma * (rho.sqrt() * common + (1.0 - rho).sqrt() * normal(1.0, rng)));
                (*m, axes)
            })
            .collect();
        let gain = [0, 1, 2].map(|c| normal(s.voltmeters[c].gain_bound() / 2.0, rng));
        let offset_v = [0, 1, 2].map(|c| normal(s.voltmeters[c].offset_bound_v() / 2.0, rng));
        let drift_v_per_pass = [(); 3].map(|_| normal(spread.drift_v_per_pass, rng));
        PhysicalBench {
            errors: BenchErrors {
                shaft_tilt_arcsec,
                phi_zero_arcsec,
                bracket_arcsec,
            },
            gain,
            offset_v,
            drift_v_per_pass,
            spread: spread.clone(),
        }
    }

    /// The readings of every stop of `plan` on this bench, for the block `truth`.
    pub fn readings<R: Rng + ?Sized>(
        &self,
        truth: &Coefficients,
        plan: &TestPlan,
        rng: &mut R,
    ) -> Vec<Reading> {
        let s = &self.spread;
        let setting_sigma_deg = s.stated.angle_setting_arcsec / 3.0 / 3600.0;
        let encoder_sigma_deg = s.stated.encoder_noise_arcsec / 3600.0;
        let step_deg = s.stated.encoder_resolution_arcsec / 3600.0;
        let per_pass = plan
            .stops
            .iter()
            .filter(|p| p.mounting == plan.stops[0].mounting && p.pass == plan.stops[0].pass)
            .count()
            .max(2);
        plan.stops
            .iter()
            .map(|stop| {
                let shaft_deg = stop.phi_deg + normal(setting_sigma_deg, rng);
                let force =
                    specific_force(&self.errors, Attitude::Mounted(stop.mounting), shaft_deg);
                let clean = truth.voltages(&force);
                let along_pass = (stop.position as f64 - 1.0) / (per_pass as f64 - 1.0);
                let u_v = [0, 1, 2].map(|c| {
                    let drifted = clean[c] + self.drift_v_per_pass[c] * along_pass;
                    (drifted + normal(s.noise_v, rng)) * (1.0 + self.gain[c]) + self.offset_v[c]
                });
                let read = shaft_deg + normal(encoder_sigma_deg, rng);
                let read = if step_deg > 0.0 {
                    (read / step_deg).round() * step_deg
                } else {
                    read
                };
                Reading {
                    mounting: stop.mounting,
                    pass: stop.pass,
                    position: stop.position,
                    phi_set_deg: stop.phi_deg,
                    phi_read_deg: Some(trical_solver::units::normalize_deg(read)),
                    u_v,
                    std_v: Some([s.noise_v * (s.samples.max(1) as f64).sqrt(); 3]),
                    n_samples: s.samples.max(1),
                    temperature_c: Some(20.0),
                    time_utc: None,
                    settling: None,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_bracket_axes_are_correlated_and_the_spreads_half_the_bounds() {
        let spread = PhysicalSpread {
            stated: BenchTolerances::seed(),
            bracket_correlation: BRACKET_AXIS_CORRELATION,
            drift_v_per_pass: 0.0,
            noise_v: 0.0,
            samples: 1,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let draws: Vec<[f64; 3]> = (0..4000)
            .map(|_| {
                PhysicalBench::draw(&spread, &[Mounting::M1], &mut rng)
                    .errors
                    .bracket_arcsec[&Mounting::M1]
            })
            .collect();
        let n = draws.len() as f64;
        let var = |i: usize| draws.iter().map(|d| d[i] * d[i]).sum::<f64>() / n;
        let cov = draws.iter().map(|d| d[0] * d[1]).sum::<f64>() / n;
        assert!(
            (var(0).sqrt() / 45.0 - 1.0).abs() < 0.05,
            "{}",
            var(0).sqrt()
        );
        assert!((cov / (var(0) * var(1)).sqrt() - 0.5).abs() < 0.05);
    }
}
