//! A stop out of family in its pass, found while the block is still mounted.
//!
//! Within one pass of one mounting the shaft turns about one axis, so each channel's output is
//! a constant plus the first harmonic of the angle (the gravity components in the plane of
//! rotation) plus, with the second-order model's terms, the second harmonic; nothing else
//! varies with the angle. Each channel of a pass is fitted by weighted least squares to
//! `a + b cos(phi) + c sin(phi) + d cos(2 phi) + e sin(2 phi)` (the second harmonic only with
//! at least 7 stops, so that 2 degrees of freedom are left), at the encoder's angles. A stop's
//! residual in units of the standard error of a stop's mean `s` (each stop's `std_i /
//! sqrt(n_i)`, pooled as an RMS over the pass: a stop's own from 5 readings has 4 degrees of
//! freedom, and its tails would raise a false alarm in one run of ten), studentized by its
//! leverage, `z_i = r_i / (s sqrt(1 - h_ii))`, is about N(0, 1) for a sound stop; a bump of
//! `D` volts at stop `i` shows as `z_i ~ D sqrt(1 - h_ii) / s` (0.6 D / s for 9 stops), and its
//! neighbours' share of it is smaller. The stop with the largest `|z|` beyond the threshold
//! is flagged.
//!
//! The readings' scatter does not show the angle's own error: the encoder's noise and
//! resolution `sigma_phi` (each stop's [`PassStop::angle_sigma_rad`]) move a stop's output by
//! the slope of its channel there, `dU/dphi sigma_phi` (about 0.5 uV at 1 V/g for 0.1"
//! on a navigation-grade block, more than the standard error of a mean averaged to 0.2 uV). So
//! the pass is fitted twice: once with the pooled standard error alone, whose harmonics give each
//! stop's slope, then with `se_i^2 = s^2 + (dU/dphi_i sigma_phi_i)^2`, whose residuals are the
//! ones judged. The threshold stays well above the noise: 10 by default.

use nalgebra::{DMatrix, DVector};

/// One stop of a pass as the check needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassStop {
    /// The angle the encoder read, degrees.
    pub phi_deg: f64,
    /// Each channel's mean, volts.
    pub u_v: [f64; 3],
    /// Each channel's standard error of the mean, volts.
    pub se_v: [f64; 3],
    /// The standard uncertainty of the angle (the encoder's noise and resolution), radians;
    /// 0 when it is to be left out.
    pub angle_sigma_rad: f64,
}

/// The stop found out of family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutOfFamily {
    /// Its index among the pass's stops.
    pub index: usize,
    /// The channel, 0 = x, 1 = y, 2 = z.
    pub channel: usize,
    /// Its residual from the pass's fit, volts.
    pub residual_v: f64,
    /// The residual in units of its own standard error (studentized).
    pub z: f64,
}

/// The stop of `stops` (one pass) whose studentized residual is the largest beyond
/// `threshold`, if any. Fewer than 5 stops (nothing left to judge with), or a stop without a
/// standard error, give none.
pub fn out_of_family(stops: &[PassStop], threshold: f64) -> Option<OutOfFamily> {
    let n = stops.len();
    let harmonics = if n >= 7 { 2 } else { 1 };
    let p = 1 + 2 * harmonics;
    if n < p + 2 {
        return None;
    }
    let mut worst: Option<OutOfFamily> = None;
    for channel in 0..3 {
        if stops
            .iter()
            .any(|s| !(s.se_v[channel].is_finite() && s.se_v[channel] > 0.0))
        {
            return None;
        }
        // The pass's standard error, pooled over its stops: a stop's own, from a few readings
        // (5 on a fixed settle: 4 degrees of freedom), would make every tenth run raise a
        // false alarm by its heavy tails; pooled over 9 stops it has 36.
        let pooled = (stops.iter().map(|s| s.se_v[channel].powi(2)).sum::<f64>() / n as f64).sqrt();
        let Some(first) = fit(stops, channel, &vec![pooled; n], harmonics) else {
            continue;
        };
        // Each stop's slope from the first fit, and the angle's share of its standard error.
        let se: Vec<f64> = stops
            .iter()
            .map(|s| {
                let phi = s.phi_deg.to_radians();
                let slope: f64 = (1..=harmonics)
                    .map(|k| {
                        let k_f = k as f64;
                        k_f * (-first.beta[2 * k - 1] * (k_f * phi).sin()
                            + first.beta[2 * k] * (k_f * phi).cos())
                    })
                    .sum();
                pooled.hypot(slope * s.angle_sigma_rad)
            })
            .collect();
        let Some(judged) = fit(stops, channel, &se, harmonics) else {
            continue;
        };
        for (i, (z, residual_v)) in judged.residuals.into_iter().enumerate() {
            if z.abs() > threshold && worst.is_none_or(|w| z.abs() > w.z.abs()) {
                worst = Some(OutOfFamily {
                    index: i,
                    channel,
                    residual_v,
                    z,
                });
            }
        }
    }
    worst
}

/// One channel of a pass fitted by weighted least squares.
struct ChannelFit {
    /// `a, b1, c1[, b2, c2]`: the constant, then each harmonic's cosine and sine, volts.
    beta: DVector<f64>,
    /// Each stop's studentized residual and its residual in volts.
    residuals: Vec<(f64, f64)>,
}

/// `channel` of `stops` fitted to a constant and `harmonics` harmonics of the angle, each
/// stop weighted by `1 / se[i]`; none when the design is singular.
fn fit(stops: &[PassStop], channel: usize, se: &[f64], harmonics: usize) -> Option<ChannelFit> {
    let n = stops.len();
    let p = 1 + 2 * harmonics;
    // Rows scaled by 1 / se: ordinary least squares on the weighted problem.
    let design = DMatrix::from_fn(n, p, |i, j| {
        let phi = stops[i].phi_deg.to_radians();
        let k = j.div_ceil(2) as f64;
        let term = match j {
            0 => 1.0,
            j if j % 2 == 1 => (k * phi).cos(),
            _ => (k * phi).sin(),
        };
        term / se[i]
    });
    let y = DVector::from_fn(n, |i, _| stops[i].u_v[channel] / se[i]);
    let inverse = (design.transpose() * &design).try_inverse()?;
    let beta = &inverse * design.transpose() * &y;
    let fitted = &design * &beta;
    let residuals = (0..n)
        .map(|i| {
            let row = design.row(i);
            let leverage = (row * &inverse * row.transpose())[(0, 0)];
            let scaled = y[i] - fitted[i];
            (scaled / (1.0 - leverage).max(1e-12).sqrt(), scaled * se[i])
        })
        .collect();
    Some(ChannelFit { beta, residuals })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A pass of 8 stops 45 degrees apart (and the closing one at 360), each channel a first
    /// and second harmonic plus noise of `se` on each mean.
    fn pass(seed: u64, se: f64) -> Vec<PassStop> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..9)
            .map(|k| {
                let phi_deg = 45.0 * f64::from(k);
                let phi = phi_deg.to_radians();
                let u = |c: f64| {
                    0.01 * c + (1.0 + c) * phi.cos() - 0.5 * phi.sin() + 1e-5 * (2.0 * phi).cos()
                };
                let normal = rand_distr::Normal::new(0.0, se).unwrap();
                let noise = |rng: &mut rand_chacha::ChaCha8Rng| rng.sample(normal);
                PassStop {
                    phi_deg,
                    u_v: [
                        u(0.0) + noise(&mut rng),
                        u(1.0) + noise(&mut rng),
                        u(2.0) + noise(&mut rng),
                    ],
                    se_v: [se; 3],
                    angle_sigma_rad: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn a_sound_pass_is_never_flagged_at_the_default_threshold() {
        // 2,000 passes x 27 residuals: the largest |z| is about 4.5 for normal noise.
        for seed in 0..2000 {
            assert_eq!(out_of_family(&pass(seed, 2e-7), 10.0), None, "seed {seed}");
        }
    }

    #[test]
    fn standard_errors_from_5_readings_raise_no_false_alarm() {
        // Each stop's standard error estimated from its own 5 readings (a fixed settle): the
        // pooled one keeps the tails normal.
        let normal = rand_distr::Normal::new(0.0, 1e-6).unwrap();
        for seed in 0..2000 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10_000 + seed);
            let mut stops = pass(seed, 0.0);
            for stop in &mut stops {
                for c in 0..3 {
                    let r: Vec<f64> = (0..5).map(|_| rng.sample(normal)).collect();
                    let mean = r.iter().sum::<f64>() / 5.0;
                    let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0;
                    stop.u_v[c] += mean;
                    stop.se_v[c] = (var / 5.0).sqrt();
                }
            }
            assert_eq!(out_of_family(&stops, 10.0), None, "seed {seed}");
        }
    }

    #[test]
    fn a_bump_of_20_uv_is_flagged_at_its_stop_and_channel() {
        for seed in 0..200 {
            let mut stops = pass(seed, 2e-7);
            let bumped = (seed % 9) as usize;
            stops[bumped].u_v[1] += 20e-6;
            let found = out_of_family(&stops, 10.0).expect("flagged");
            assert_eq!((found.index, found.channel), (bumped, 1), "seed {seed}");
            assert!(found.z > 10.0 && found.residual_v > 5e-6, "{found:?}");
        }
    }

    #[test]
    fn the_encoders_error_at_the_gravity_slope_is_not_taken_for_a_bump() {
        // Each stop's angle read with 0.15" of noise (the simulated encoder's noise and
        // resolution together) on channels of 1-3 V amplitude: 0.7-2.2 uV at the slope, far
        // above the means' 0.2 uV. Without the angle in the standard error most passes raise a
        // false alarm; with it none does, and a 20 uV bump still shows.
        let sigma_rad = (0.15_f64 / 3600.0).to_radians();
        let normal = rand_distr::Normal::new(0.0, sigma_rad).unwrap();
        let mut false_without = 0;
        for seed in 0..500 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20_000 + seed);
            let mut stops = pass(seed, 2e-7);
            for stop in &mut stops {
                // The stop stood at phi + e; the encoder read phi.
                let e: f64 = rng.sample(normal);
                let phi = stop.phi_deg.to_radians();
                let slope = |c: f64| -(1.0 + c) * phi.sin() - 0.5 * phi.cos();
                for c in 0..3 {
                    stop.u_v[c] += slope(c as f64) * e;
                }
            }
            if out_of_family(&stops, 10.0).is_some() {
                false_without += 1;
            }
            for stop in &mut stops {
                stop.angle_sigma_rad = sigma_rad;
            }
            assert_eq!(out_of_family(&stops, 10.0), None, "seed {seed}");
            let bumped = (seed % 9) as usize;
            stops[bumped].u_v[0] += 20e-6;
            let found = out_of_family(&stops, 10.0).expect("a bump still flagged");
            assert_eq!((found.index, found.channel), (bumped, 0), "seed {seed}");
        }
        assert!(
            false_without > 250,
            "{false_without} of 500 without the angle's share"
        );
    }

    #[test]
    fn too_few_stops_or_no_standard_error_judge_nothing() {
        let stops = pass(1, 2e-7);
        assert_eq!(out_of_family(&stops[..4], 0.1), None);
        let mut unknown = stops.clone();
        unknown[3].se_v[0] = 0.0;
        assert_eq!(out_of_family(&unknown, 0.1), None);
    }
}
