//! Synthetic readings of a known block on a stand with known errors: the ground truth for
//! tests, the error budget's Monte Carlo, and the shipped example files. The simulated bench
//! (`trical-sim`) uses the same geometry through [`BenchErrors::specific_force`].

use std::collections::BTreeMap;

use rand::Rng;
use rand_distr::{Distribution, Normal, Uniform};

use crate::geometry::{BenchErrors, Mounting};
use crate::model::Coefficients;
use crate::plan::TestPlan;
use crate::reading::Reading;
use crate::tolerances::{BoundDistribution, VoltmeterAccuracy};
use crate::units::normalize_deg;

/// A typical navigation-grade block: offsets of a few hundred mV, scale factors near 1 V/g and
/// cross terms of a few hundred ppm (the vectors' magnitudes).
pub fn typical_block() -> Coefficients {
    Coefficients::new(
        [0.071469, 0.196485, 0.411789],
        [
            [1.012514, -0.000297, 0.000431],
            [-0.000022, 1.043287, -0.000971],
            [0.001056, 0.000942, 1.019111],
        ],
    )
}

/// A simulated test: the true block, the stand's errors, and how the readings are taken.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedTest {
    /// The true coefficients.
    pub truth: Coefficients,
    /// The stand's systematic errors (alpha1, alpha2, alpha3).
    pub errors: BenchErrors,
    /// alpha4: one-sigma random error of setting each angle, arc-seconds.
    pub angle_setting_sigma_arcsec: f64,
    /// One-sigma noise of each averaged reading, per channel, volts.
    pub noise_v: f64,
    /// Record the encoder's angle in `phi_read_deg` (else leave it empty).
    pub encoder: bool,
    /// Encoder resolution, arc-seconds (0 for exact).
    pub encoder_resolution_arcsec: f64,
    /// One-sigma noise of the encoder's reading, arc-seconds.
    pub encoder_noise_arcsec: f64,
    /// Each channel's voltmeter gain error (a fraction): it reads `U (1 + gain) + offset`.
    pub voltmeter_gain: [f64; 3],
    /// Each channel's voltmeter offset error, volts.
    pub voltmeter_offset_v: [f64; 3],
    /// Samples averaged per stop (sets `n_samples`; `std_v = noise_v sqrt(n)` when noisy).
    pub samples: u32,
    /// Record the rows' sample stds.
    pub record_std: bool,
}

impl SimulatedTest {
    /// A perfect stand and no noise.
    pub fn perfect(truth: Coefficients) -> Self {
        SimulatedTest {
            truth,
            errors: BenchErrors::default(),
            angle_setting_sigma_arcsec: 0.0,
            noise_v: 0.0,
            encoder: false,
            encoder_resolution_arcsec: 0.0,
            encoder_noise_arcsec: 0.0,
            voltmeter_gain: [0.0; 3],
            voltmeter_offset_v: [0.0; 3],
            samples: 20,
            record_std: false,
        }
    }

    /// The readings of every stop of `plan`.
    pub fn readings<R: Rng + ?Sized>(&self, plan: &TestPlan, rng: &mut R) -> Vec<Reading> {
        let angle_noise =
            Normal::new(0.0, self.angle_setting_sigma_arcsec.max(0.0)).expect("finite");
        let volt_noise = Normal::new(0.0, self.noise_v.max(0.0)).expect("finite");
        let encoder_noise = Normal::new(0.0, self.encoder_noise_arcsec.max(0.0)).expect("finite");
        plan.stops
            .iter()
            .map(|stop| {
                let shaft_deg = stop.phi_deg + angle_noise.sample(rng) / 3600.0;
                let force = self.errors.specific_force(stop.mounting, shaft_deg);
                let clean = self.truth.voltages(&force);
                let u_v = [0, 1, 2].map(|c| {
                    (clean[c] + volt_noise.sample(rng)) * (1.0 + self.voltmeter_gain[c])
                        + self.voltmeter_offset_v[c]
                });
                // Drawn only for a noisy encoder, so that the random streams (and the shipped
                // example files) of an exact one stay as they were.
                let encoder_error_deg = if self.encoder_noise_arcsec > 0.0 {
                    encoder_noise.sample(rng) / 3600.0
                } else {
                    0.0
                };
                let phi_read_deg = self.encoder.then(|| {
                    let shaft_deg = shaft_deg + encoder_error_deg;
                    let read = if self.encoder_resolution_arcsec > 0.0 {
                        let step = self.encoder_resolution_arcsec / 3600.0;
                        (shaft_deg / step).round() * step
                    } else {
                        shaft_deg
                    };
                    normalize_deg(read)
                });
                let sample_std = self.noise_v * (self.samples.max(1) as f64).sqrt();
                Reading {
                    mounting: stop.mounting,
                    pass: stop.pass,
                    position: stop.position,
                    phi_set_deg: stop.phi_deg,
                    phi_read_deg,
                    u_v,
                    std_v: (self.record_std && self.noise_v > 0.0).then_some([sample_std; 3]),
                    n_samples: self.samples,
                    temperature_c: Some(20.0),
                    time_utc: None,
                    settling: None,
                }
            })
            .collect()
    }
}

/// The sizes of the bench's errors, as an error budget takes them.
///
/// alpha1, alpha2 and alpha3 are bounds of uniform distributions (alpha3 on each rotation axis
/// of each mounting); alpha4 is a three-sigma bound of a normal error of each set angle; the
/// noise is the one-sigma noise of an averaged reading. These are the conventions of method.md
/// section 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchErrorMagnitudes {
    /// Shaft tilt bound, arc-seconds.
    pub alpha1_arcsec: f64,
    /// Zero-of-angle bound, arc-seconds.
    pub alpha2_arcsec: f64,
    /// Bracket rotation bound per axis, arc-seconds.
    pub alpha3_arcsec: f64,
    /// Angle-setting error, three-sigma, arc-seconds.
    pub alpha4_arcsec: f64,
    /// Noise of an averaged reading, volts.
    pub noise_v: f64,
}

impl BenchErrorMagnitudes {
    /// The seed's bench (method.md section 4): 5", 5", 90", 10", 2e-6 V.
    pub fn seed() -> Self {
        BenchErrorMagnitudes {
            alpha1_arcsec: 5.0,
            alpha2_arcsec: 5.0,
            alpha3_arcsec: 90.0,
            alpha4_arcsec: 10.0,
            noise_v: 2e-6,
        }
    }

    /// Every magnitude times `factor`.
    pub fn scaled(&self, factor: f64) -> Self {
        BenchErrorMagnitudes {
            alpha1_arcsec: self.alpha1_arcsec * factor,
            alpha2_arcsec: self.alpha2_arcsec * factor,
            alpha3_arcsec: self.alpha3_arcsec * factor,
            alpha4_arcsec: self.alpha4_arcsec * factor,
            noise_v: self.noise_v * factor,
        }
    }

    /// Draws one stand's systematic errors for the given mountings.
    pub fn sample_errors<R: Rng + ?Sized>(
        &self,
        mountings: &[Mounting],
        rng: &mut R,
    ) -> BenchErrors {
        let mut uniform = |bound: f64| -> f64 {
            if bound > 0.0 {
                Uniform::new_inclusive(-bound, bound)
                    .expect("finite bound")
                    .sample(rng)
            } else {
                0.0
            }
        };
        let shaft_tilt_arcsec = uniform(self.alpha1_arcsec);
        let phi_zero_arcsec = uniform(self.alpha2_arcsec);
        let mut bracket_arcsec = BTreeMap::new();
        for &m in mountings {
            bracket_arcsec.insert(m, [(); 3].map(|_| uniform(self.alpha3_arcsec)));
        }
        BenchErrors {
            shaft_tilt_arcsec,
            phi_zero_arcsec,
            bracket_arcsec,
        }
    }

    /// A simulated test of `truth` on one random stand of these magnitudes.
    pub fn sample_test<R: Rng + ?Sized>(
        &self,
        truth: Coefficients,
        mountings: &[Mounting],
        encoder: bool,
        rng: &mut R,
    ) -> SimulatedTest {
        SimulatedTest {
            truth,
            errors: self.sample_errors(mountings, rng),
            angle_setting_sigma_arcsec: self.alpha4_arcsec / 3.0,
            noise_v: self.noise_v,
            encoder,
            encoder_resolution_arcsec: 0.0,
            encoder_noise_arcsec: 0.0,
            voltmeter_gain: [0.0; 3],
            voltmeter_offset_v: [0.0; 3],
            samples: 20,
            record_std: true,
        }
    }
}

/// The error a uniform draw `uniform` in `[-bound, bound]` stands for under `distribution`:
/// itself when rectangular, else the normal quantile of the same probability (so a seed draws
/// the same stream of numbers whatever the distributions stated).
fn as_distributed(uniform: f64, bound: f64, distribution: BoundDistribution) -> f64 {
    match distribution {
        BoundDistribution::Rectangular => uniform,
        BoundDistribution::NormalK(_) if bound <= 0.0 => 0.0,
        BoundDistribution::NormalK(k) => {
            use statrs::distribution::ContinuousCDF;
            let p = ((uniform / bound + 1.0) / 2.0).clamp(1e-12, 1.0 - 1e-12);
            statrs::distribution::Normal::new(0.0, bound / k).map_or(0.0, |n| n.inverse_cdf(p))
        }
    }
}

/// A simulated test of `truth` on one random stand drawn from the tolerances a lab states for
/// it (the distributions of [`crate::uncertainty`]): alpha1..alpha3 and each voltmeter's gain
/// and offset as their bounds are stated (uniform within them unless stated normal, see
/// [`BoundDistribution`]), alpha4 normal with its three-sigma bound, the
/// encoder's noise normal and its reading quantised to its resolution, the readings' noise
/// `noise_v` (one sigma of an averaged reading). The ground truth of the honesty tests.
pub fn sample_from_tolerances<R: Rng + ?Sized>(
    truth: Coefficients,
    mountings: &[Mounting],
    tolerances: &crate::tolerances::BenchTolerances,
    noise_v: f64,
    rng: &mut R,
) -> SimulatedTest {
    let magnitudes = BenchErrorMagnitudes {
        alpha1_arcsec: tolerances.shaft_tilt_arcsec,
        alpha2_arcsec: tolerances.phi_zero_arcsec,
        alpha3_arcsec: tolerances.bracket_arcsec,
        alpha4_arcsec: tolerances.angle_setting_arcsec,
        noise_v,
    };
    let mut test = magnitudes.sample_test(truth, mountings, true, rng);
    let errors = &mut test.errors;
    errors.shaft_tilt_arcsec = as_distributed(
        errors.shaft_tilt_arcsec,
        tolerances.shaft_tilt_arcsec,
        tolerances.shaft_tilt_distribution,
    );
    errors.phi_zero_arcsec = as_distributed(
        errors.phi_zero_arcsec,
        tolerances.phi_zero_arcsec,
        tolerances.phi_zero_distribution,
    );
    for axes in errors.bracket_arcsec.values_mut() {
        for e in axes.iter_mut() {
            *e = as_distributed(
                *e,
                tolerances.bracket_arcsec,
                tolerances.bracket_distribution,
            );
        }
    }
    test.encoder_noise_arcsec = tolerances.encoder_noise_arcsec;
    test.encoder_resolution_arcsec = tolerances.encoder_resolution_arcsec;
    let mut uniform = |bound: f64| -> f64 {
        if bound > 0.0 {
            Uniform::new_inclusive(-bound, bound)
                .expect("finite bound")
                .sample(rng)
        } else {
            0.0
        }
    };
    let mut meter_errors = |meter: VoltmeterAccuracy| {
        let (gain, offset) = (meter.gain_bound(), meter.offset_bound_v());
        (
            as_distributed(uniform(gain), gain, meter.distribution),
            as_distributed(uniform(offset), offset, meter.distribution),
        )
    };
    if tolerances.shared_voltmeter {
        let (gain, offset) = meter_errors(tolerances.voltmeters[0]);
        test.voltmeter_gain = [gain; 3];
        test.voltmeter_offset_v = [offset; 3];
    } else {
        for c in 0..3 {
            let (gain, offset) = meter_errors(tolerances.voltmeters[c]);
            test.voltmeter_gain[c] = gain;
            test.voltmeter_offset_v[c] = offset;
        }
    }
    test
}

/// The seeded simulated test behind the repository's example readings files: the typical
/// block on a stand with the seed's bench errors (drawn with `seed`), an encoder, 20 samples
/// per stop. Returns the test (with its truth) and its readings.
pub fn example_test(plan: &TestPlan, seed: u64) -> (SimulatedTest, Vec<Reading>) {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let test = BenchErrorMagnitudes::seed().sample_test(
        typical_block(),
        &plan.mountings(),
        true,
        &mut rng,
    );
    let readings = test.readings(plan, &mut rng);
    (test, readings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_bound_stated_normal_is_drawn_normal_with_its_sigma() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let uniform = Uniform::new_inclusive(-90.0, 90.0).unwrap();
        let draws: Vec<f64> = (0..20_000)
            .map(|_| {
                as_distributed(
                    uniform.sample(&mut rng),
                    90.0,
                    BoundDistribution::NormalK(2.0),
                )
            })
            .collect();
        let n = draws.len() as f64;
        let std = (draws.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
        assert!((std / 45.0 - 1.0).abs() < 0.02, "{std}");
        // A normal's 4.55 % beyond two sigma (a rectangle has none beyond its bound).
        let beyond = draws.iter().filter(|d| d.abs() > 90.0).count() as f64 / n;
        assert!((beyond - 0.0455).abs() < 0.005, "{beyond}");
        assert_eq!(
            as_distributed(12.5, 90.0, BoundDistribution::Rectangular),
            12.5
        );
    }

    #[test]
    fn perfect_readings_follow_the_model() {
        let test = SimulatedTest::perfect(typical_block());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let readings = test.readings(&TestPlan::standard(), &mut rng);
        assert_eq!(readings.len(), 54);
        let r = &readings[2]; // M1 position 3, 90 deg: a = (1, 0, 0)
        let k = typical_block();
        assert!((r.u_v[0] - (k.u0_v[0] + k.k_v_per_g[(0, 0)])).abs() < 1e-15);
        assert!(r.std_v.is_none() && r.phi_read_deg.is_none());
    }

    #[test]
    fn encoder_reads_the_disturbed_angle() {
        let mut test = SimulatedTest::perfect(typical_block());
        test.angle_setting_sigma_arcsec = 10.0;
        test.encoder = true;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let readings = test.readings(&TestPlan::standard(), &mut rng);
        let moved = readings
            .iter()
            .filter(|r| (r.phi_read_deg.unwrap() - r.phi_set_deg).abs() > 1e-5)
            .count();
        assert!(moved > 40, "{moved}");
        let wrapped = |r: &Reading| {
            let d = (r.phi_read_deg.unwrap() - r.phi_set_deg).rem_euclid(360.0);
            d.min(360.0 - d)
        };
        assert!(readings.iter().all(|r| wrapped(r) < 60.0 / 3600.0));
    }
}
