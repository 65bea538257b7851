//! When a stop has settled, judged from its own readings: each channel's approach to its new
//! value is fitted as an exponential, and the stop is settled when the transient the fit
//! predicts is left is a small fraction of the standard error its mean will have.
//!
//! # The method, and why this one
//!
//! After the head turns, a pendulous servo accelerometer's output approaches its new value as
//! `c + A exp(-t / tau)` while the heat inside it redistributes (first-order thermal
//! relaxation), after the fixture's ringing has died away. The recorded mean must carry less
//! transient than a tenth of its own standard error, or the bias is invisible in the scatter
//! and real in the coefficients.
//!
//! A slope test over a trailing window cannot certify that: with white noise `s` per reading,
//! `m` readings over a window `W` resolve a slope only to `s sqrt(12 / m) / W`, so a trend is
//! "indistinguishable from zero" while `A exp(-t / tau)` is still near `s tau sqrt(12/m) / W`,
//! about 0.7 s for `m = 500`, `W = tau / 3`: 30 times the bias allowed in a mean of 100
//! readings. Waiting until the trend is unseen therefore ends most stops too early.
//!
//! Fitting the exponential to every reading since the move (variable projection: for each
//! `tau` the offset and amplitude are linear least squares; `tau` is searched on a log grid
//! and refined by golden section) uses the approach's early part, where the transient stands
//! far above the noise, to pin `A` and `tau`; the remainder at time `t`, `A exp(-t / tau)`, is
//! then known to a few per cent, and its standard uncertainty follows from the fit's
//! covariance (linearised, inflated by the Birge ratio when the single exponential does not
//! describe the readings). The stop is settled when, for every channel, either
//!
//! - the exponential is not supported by the readings at all (it lowers chi-square by less
//!   than [`NO_TRANSIENT_CHI2`] against a constant, over at least [`MIN_SAMPLES`] readings),
//!   or
//! - `|A exp(-t/tau)| + 3 u` is below `allowed_fraction` of the standard error the mean will
//!   have (the target standard error, or less when the noise is lower).
//!
//! The noise `s` is estimated from successive differences (von Neumann), which a slow
//! transient does not inflate. A channel that creeps (a drift, a time constant longer than
//! the readings span) fits an exponential whose remainder is never bounded small: it does not
//! settle, which is the answer wanted.

use nalgebra::{Matrix3, Vector3};

/// Fewer readings than this are never judged free of a transient.
pub const MIN_SAMPLES: usize = 20;

/// How much an exponential must lower chi-square (against a constant) before the readings
/// are said to hold a transient. With `tau` free, noise alone lowers it by a few units; a
/// visible transient lowers it by hundreds.
pub const NO_TRANSIENT_CHI2: f64 = 25.0;

/// Coverage factor on the remainder's standard uncertainty.
pub const COVERAGE: f64 = 3.0;

/// Readings are averaged into at most this many equal-count bins before fitting.
const MAX_BINS: usize = 400;

/// What a settled stop must satisfy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettlingCriteria {
    /// The standard error each channel's recorded mean is to reach, volts.
    pub target_std_v: f64,
    /// The transient allowed to remain in a recorded mean, as a fraction of its standard error.
    pub allowed_fraction: f64,
    /// Fewest readings a mean averages.
    pub min_samples: usize,
    /// Most readings a mean averages.
    pub max_samples: usize,
}

impl SettlingCriteria {
    /// The standard error a mean will have for noise `noise_v` per reading: the target, or
    /// less when even `min_samples` readings beat it, or more when `max_samples` cannot reach
    /// it, volts.
    pub fn expected_std_of_mean_v(&self, noise_v: f64) -> f64 {
        let needed = (noise_v / self.target_std_v).powi(2).ceil();
        let n = needed.clamp(self.min_samples.max(1) as f64, self.max_samples.max(1) as f64);
        noise_v / n.sqrt()
    }

    /// The largest transient a mean may carry for noise `noise_v` per reading, volts.
    pub fn allowed_remainder_v(&self, noise_v: f64) -> f64 {
        self.allowed_fraction * self.expected_std_of_mean_v(noise_v)
    }
}

/// One channel's approach: its readings since the end of the move, `(seconds, volts)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Approach {
    points: Vec<(f64, f64)>,
}

/// An exponential fitted to an approach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachFit {
    /// The value approached, volts.
    pub settled_v: f64,
    /// The transient's amplitude at `t = 0` (the end of the move), volts.
    pub amplitude_v: f64,
    /// Its time constant, seconds.
    pub tau_s: f64,
    /// The transient left at the last reading, volts (signed).
    pub remaining_v: f64,
    /// `|remaining_v|` plus [`COVERAGE`] standard uncertainties, volts.
    pub remaining_bound_v: f64,
    /// The noise of one reading, from successive differences, volts.
    pub noise_v: f64,
    /// How much the exponential lowers chi-square against a constant.
    pub chi2_drop: f64,
}

/// Whether a channel (or a stop) has settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Settled: the transient left (volts, signed; 0 when none is seen).
    Settled {
        /// The fitted transient left at the last reading, volts.
        remaining_v: f64,
    },
    /// Not yet: judge again once the readings reach `next_check_s` (seconds since the move).
    NotYet {
        /// The fitted transient left now (volts, signed), when a fit exists.
        remaining_v: f64,
        /// When judging again is worth it.
        next_check_s: f64,
    },
}

impl Approach {
    /// An empty approach.
    pub fn new() -> Self {
        Approach::default()
    }

    /// Adds a reading taken `t_s` seconds after the end of the move.
    pub fn push(&mut self, t_s: f64, volts: f64) {
        if t_s.is_finite() && volts.is_finite() {
            self.points.push((t_s, volts));
        }
    }

    /// Readings held.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// No readings yet.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The last reading's time, seconds since the move.
    pub fn last_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.0)
    }

    /// The noise of one reading from successive differences, volts.
    pub fn noise_v(&self) -> f64 {
        let n = self.points.len();
        if n < 3 {
            return 0.0;
        }
        let sum: f64 = self
            .points
            .windows(2)
            .map(|w| (w[1].1 - w[0].1).powi(2))
            .sum();
        (sum / (2.0 * (n - 1) as f64)).sqrt()
    }

    /// Fits `c + A exp(-t / tau)`; `None` with fewer than 4 readings or a degenerate span.
    pub fn fit(&self) -> Option<ApproachFit> {
        let n = self.points.len();
        if n < 4 {
            return None;
        }
        let t_first = self.points[0].0;
        let t_last = self.last_s();
        let span = t_last - t_first;
        if !(span > 0.0) {
            return None;
        }
        let bins = bin(&self.points, t_first);
        let noise = self.noise_v().max(noise_floor(&self.points));
        let constant = constant_rss(&bins);
        let tau_lo = (span / bins.len() as f64).max(span * 1e-3);
        let tau_hi = span * 20.0;
        let best = search_tau(&bins, tau_lo, tau_hi)?;
        let (c, a, rss) = linear_fit(&bins, best)?;
        let dt_now = t_last - t_first;
        let e_now = (-dt_now / best).exp();
        let remaining = a * e_now;
        // Covariance of (c, A, tau) from the weighted Jacobian, inflated by the Birge ratio.
        let mut jtj = Matrix3::zeros();
        for b in &bins {
            let e = (-b.t / best).exp();
            let j = Vector3::new(1.0, e, a * e * b.t / (best * best));
            jtj += b.w * j * j.transpose();
        }
        // rss is over bin means weighted by their counts: in units of one reading's variance.
        let dof = (bins.len() as f64 - 3.0).max(1.0);
        let birge2 = (rss / (noise * noise) / dof).max(1.0);
        let gradient = Vector3::new(0.0, e_now, a * e_now * dt_now / (best * best));
        let u_remaining = match jtj.try_inverse() {
            Some(inv) => (noise * noise * birge2 * (gradient.transpose() * inv * gradient)[0])
                .max(0.0)
                .sqrt(),
            // Amplitude and time constant not separable (a pure drift, or nothing): as
            // uncertain as the amplitude.
            None => a.abs() + noise,
        };
        let u_remaining = if u_remaining.is_finite() {
            u_remaining
        } else {
            f64::INFINITY
        };
        Some(ApproachFit {
            settled_v: c,
            amplitude_v: a * (t_first / best).exp(),
            tau_s: best,
            remaining_v: remaining,
            remaining_bound_v: remaining.abs() + COVERAGE * u_remaining,
            noise_v: noise,
            chi2_drop: (constant - rss) / (noise * noise),
        })
    }

    /// Judges the approach against `criteria` (see the module's doc).
    pub fn judge(&self, criteria: &SettlingCriteria) -> Verdict {
        let now = self.last_s();
        let Some(fit) = self.fit() else {
            return Verdict::NotYet {
                remaining_v: 0.0,
                next_check_s: now,
            };
        };
        if self.len() >= MIN_SAMPLES && fit.chi2_drop < NO_TRANSIENT_CHI2 {
            return Verdict::Settled { remaining_v: 0.0 };
        }
        let allowed = criteria.allowed_remainder_v(fit.noise_v);
        if fit.remaining_bound_v < allowed {
            return Verdict::Settled {
                remaining_v: fit.remaining_v,
            };
        }
        // The bound falls about as exp(-t / tau): judge again when it should be met, but not
        // before the readings have grown by a few per cent nor after they have grown by a
        // quarter (the prediction sharpens as they come).
        let predicted = now + fit.tau_s * (fit.remaining_bound_v / allowed).ln();
        let next_check_s = if predicted.is_finite() {
            predicted.clamp(now * 1.03, now * 1.25)
        } else {
            now * 1.25
        };
        Verdict::NotYet {
            remaining_v: fit.remaining_v,
            next_check_s,
        }
    }
}

/// A bin of readings: mean time since the first reading, mean volts, count.
#[derive(Debug, Clone, Copy)]
struct Bin {
    t: f64,
    v: f64,
    w: f64,
}

fn bin(points: &[(f64, f64)], t_first: f64) -> Vec<Bin> {
    let per_bin = points.len().div_ceil(MAX_BINS).max(1);
    points
        .chunks(per_bin)
        .map(|chunk| {
            let w = chunk.len() as f64;
            Bin {
                t: chunk.iter().map(|p| p.0 - t_first).sum::<f64>() / w,
                v: chunk.iter().map(|p| p.1).sum::<f64>() / w,
                w,
            }
        })
        .collect()
}

/// A noise estimate that keeps chi-square finite on noise-free readings, volts.
fn noise_floor(points: &[(f64, f64)]) -> f64 {
    let scale = points.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
    (scale * 1e-12).max(1e-15)
}

fn constant_rss(bins: &[Bin]) -> f64 {
    let w: f64 = bins.iter().map(|b| b.w).sum();
    let mean = bins.iter().map(|b| b.w * b.v).sum::<f64>() / w;
    bins.iter().map(|b| b.w * (b.v - mean).powi(2)).sum()
}

/// Offset, amplitude (at the first reading) and weighted RSS for a fixed `tau`.
fn linear_fit(bins: &[Bin], tau: f64) -> Option<(f64, f64, f64)> {
    let (mut sw, mut se, mut see, mut sv, mut sev) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for b in bins {
        let e = (-b.t / tau).exp();
        sw += b.w;
        se += b.w * e;
        see += b.w * e * e;
        sv += b.w * b.v;
        sev += b.w * e * b.v;
    }
    let det = sw * see - se * se;
    if !(det > 1e-12 * sw * see) {
        return None;
    }
    let a = (sw * sev - se * sv) / det;
    let c = (sv - a * se) / sw;
    let rss = bins
        .iter()
        .map(|b| b.w * (b.v - c - a * (-b.t / tau).exp()).powi(2))
        .sum();
    Some((c, a, rss))
}

/// The time constant with the smallest RSS in `[lo, hi]`: a log grid, then golden section
/// around the best grid point.
fn search_tau(bins: &[Bin], lo: f64, hi: f64) -> Option<f64> {
    const GRID: usize = 32;
    let rss = |tau: f64| linear_fit(bins, tau).map_or(f64::INFINITY, |f| f.2);
    let (log_lo, log_hi) = (lo.ln(), hi.ln());
    let step = (log_hi - log_lo) / (GRID - 1) as f64;
    let grid: Vec<(f64, f64)> = (0..GRID)
        .map(|i| {
            let x = log_lo + step * i as f64;
            (x, rss(x.exp()))
        })
        .collect();
    let (best, _) = grid
        .iter()
        .enumerate()
        .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?;
    if !grid[best].1.is_finite() {
        return None;
    }
    let mut a = grid[best.saturating_sub(1)].0;
    let mut b = grid[(best + 1).min(GRID - 1)].0;
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = b - ratio * (b - a);
    let mut x2 = a + ratio * (b - a);
    let (mut f1, mut f2) = (rss(x1.exp()), rss(x2.exp()));
    for _ in 0..30 {
        if f1 < f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - ratio * (b - a);
            f1 = rss(x1.exp());
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + ratio * (b - a);
            f2 = rss(x2.exp());
        }
    }
    let x = if f1 < f2 { x1 } else { x2 };
    Some(if rss(x.exp()) <= grid[best].1 {
        x.exp()
    } else {
        grid[best].0.exp()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn approach(a_v: f64, tau_s: f64, noise_v: f64, until_s: f64, seed: u64) -> Approach {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, noise_v).unwrap();
        let mut out = Approach::new();
        let mut t = 0.5;
        while t <= until_s {
            out.push(t, 1.0 + a_v * (-t / tau_s).exp() + noise.sample(&mut rng));
            t += 0.02;
        }
        out
    }

    const CRITERIA: SettlingCriteria = SettlingCriteria {
        target_std_v: 2e-7,
        allowed_fraction: 0.05,
        min_samples: 5,
        max_samples: 5000,
    };

    #[test]
    fn the_fit_recovers_the_transient_it_was_given() {
        let a = approach(50e-6, 20.0, 2e-6, 60.0, 1);
        let fit = a.fit().unwrap();
        assert!((fit.tau_s / 20.0 - 1.0).abs() < 0.05, "{fit:?}");
        assert!((fit.amplitude_v / 50e-6 - 1.0).abs() < 0.05, "{fit:?}");
        assert!((fit.settled_v - 1.0).abs() < 2e-7, "{fit:?}");
        assert!((fit.noise_v / 2e-6 - 1.0).abs() < 0.05, "{fit:?}");
        let truth = 50e-6 * (-a.last_s() / 20.0f64).exp();
        assert!((fit.remaining_v - truth).abs() < fit.remaining_bound_v, "{fit:?}");
    }

    #[test]
    fn a_visible_transient_is_not_settled_until_its_remainder_is_small() {
        // 50 uV at tau 20 s must fall to 0.05 * 2e-7 = 1e-8 V: 20 ln(5000) = 170 s.
        assert!(matches!(
            approach(50e-6, 20.0, 2e-6, 100.0, 2).judge(&CRITERIA),
            Verdict::NotYet { .. }
        ));
        assert!(matches!(
            approach(50e-6, 20.0, 2e-6, 220.0, 2).judge(&CRITERIA),
            Verdict::Settled { .. }
        ));
    }

    #[test]
    fn no_transient_settles_at_once_and_a_creep_never() {
        assert_eq!(
            approach(0.0, 1.0, 2e-6, 2.0, 3).judge(&CRITERIA),
            Verdict::Settled { remaining_v: 0.0 }
        );
        let mut creep = Approach::new();
        let mut t = 0.5;
        while t < 400.0 {
            creep.push(t, 1.0 + 1e-7 * t);
            t += 0.05;
        }
        assert!(matches!(creep.judge(&CRITERIA), Verdict::NotYet { .. }));
    }

    #[test]
    fn the_expected_standard_error_follows_the_sample_limits() {
        assert!((CRITERIA.expected_std_of_mean_v(2e-6) - 2e-7).abs() < 1e-12);
        // Quiet: 5 readings already beat the target.
        assert!((CRITERIA.expected_std_of_mean_v(1e-7) - 1e-7 / 5f64.sqrt()).abs() < 1e-15);
        // Loud: 5000 readings cannot reach it.
        assert!((CRITERIA.expected_std_of_mean_v(1e-4) - 1e-4 / 5000f64.sqrt()).abs() < 1e-15);
    }
}
