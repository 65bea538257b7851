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
//! Fitting the exponential to every reading since the move uses the approach's early part,
//! where the transient stands far above the noise, to pin `A` and `tau`; the remainder at
//! time `t`, `A exp(-t / tau)`, is then known to a few per cent. For each `tau` on a log grid
//! up to `tau_max_s` (the slowest time constant the block is credited with) the offset and
//! amplitude are linear least squares (variable projection); every `tau` the readings do not
//! reject (chi-square within [`PLAUSIBLE_CHI2`] of the best, scaled by the Birge ratio when a
//! single exponential does not describe them) is kept, and the bound on the remainder is the
//! largest `|A exp(-t/tau)| + COVERAGE u(A) exp(-t/tau)` among them: a profile over `tau`,
//! not a linearisation, so a time constant the readings cannot yet tell from a drift keeps
//! the stop waiting. The stop is settled when, for every channel, that bound is below
//! `allowed_fraction` of the standard error the mean will have (the target, or less when the
//! noise is lower).
//!
//! Without `tau_max_s` nothing could be certified: a transient slower than the readings span
//! looks like no transient. With it, a channel that shows no transient at all waits until even
//! an unseen one of time constant `tau_max_s` would have decayed (about `4.5 tau_max_s`), and
//! a channel with a visible one waits about its own `tau ln(A / allowed)`.
//!
//! The noise `s` is estimated from successive differences (von Neumann), which a slow
//! transient does not inflate. A channel that creeps (a drift) keeps a large bound at
//! `tau_max_s` and does not settle, which is the answer wanted.

/// Fewer readings than this are never judged settled.
pub const MIN_SAMPLES: usize = 20;

/// A time constant is kept while its chi-square is within this of the best (3 sigma for one
/// parameter).
pub const PLAUSIBLE_CHI2: f64 = 9.0;

/// Time constants tried, log-spaced.
const TAU_GRID: usize = 48;

/// Time constants tried again, finer, around the best of them.
const FINE_GRID: usize = 40;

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
    /// The slowest time constant the block's approach is credited with, seconds.
    pub tau_max_s: f64,
}

impl SettlingCriteria {
    /// The standard error a mean will have for noise `noise_v` per reading: the target, or
    /// less when even `min_samples` readings beat it, or more when `max_samples` cannot reach
    /// it, volts.
    pub fn expected_std_of_mean_v(&self, noise_v: f64) -> f64 {
        let needed = (noise_v / self.target_std_v).powi(2).ceil();
        let n = needed.clamp(
            self.min_samples.max(1) as f64,
            self.max_samples.max(1) as f64,
        );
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

/// An exponential fitted to an approach, and the bound on what is left of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachFit {
    /// The value approached, volts.
    pub settled_v: f64,
    /// The transient's amplitude at `t = 0` (the end of the move), volts.
    pub amplitude_v: f64,
    /// Its time constant (the best fit), seconds.
    pub tau_s: f64,
    /// The transient left at the last reading, volts (signed, the best fit).
    pub remaining_v: f64,
    /// The largest `|remaining| + COVERAGE u` over every time constant the readings allow,
    /// volts.
    pub remaining_bound_v: f64,
    /// The time constant that gives the bound, seconds.
    pub bounding_tau_s: f64,
    /// The noise of one reading, from successive differences, volts.
    pub noise_v: f64,
}

/// A judgement with what it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// Settled or not yet.
    pub verdict: Verdict,
    /// The exponential fitted (none with fewer than 4 readings or a degenerate span).
    pub fit: Option<ApproachFit>,
    /// The largest transient the stop's mean may carry at the noise the fit saw, volts (the
    /// bound must fall below it); none without a fit.
    pub allowed_v: Option<f64>,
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

    /// Fits `c + A exp(-t / tau)` with `tau` up to `tau_max_s`; `None` with fewer than 4
    /// readings or a degenerate span.
    pub fn fit(&self, tau_max_s: f64) -> Option<ApproachFit> {
        let n = self.points.len();
        if n < 4 {
            return None;
        }
        let t_first = self.points[0].0;
        let t_last = self.last_s();
        let span = t_last - t_first;
        if span.is_nan() || span <= 0.0 || tau_max_s.is_nan() || tau_max_s <= 0.0 {
            return None;
        }
        let bins = bin(&self.points, t_first);
        let noise = self.noise_v().max(noise_floor(&self.points));
        let tau_hi = tau_max_s;
        let tau_lo = (span / bins.len() as f64).min(tau_hi / 10.0);
        let step = (tau_hi / tau_lo).ln() / (TAU_GRID - 1) as f64;
        let mut fits: Vec<(f64, LinearFit)> = (0..TAU_GRID)
            .filter_map(|i| {
                let tau = tau_lo * (step * i as f64).exp();
                linear_fit(&bins, tau).map(|f| (tau, f))
            })
            .collect();
        let best_of = |fits: &[(f64, LinearFit)]| {
            fits.iter()
                .min_by(|a, b| a.1.rss.total_cmp(&b.1.rss))
                .copied()
        };
        // A fine grid over two coarse steps either side of the best: the kept time constants
        // are resolved finer than their spread.
        let (coarse_tau, _) = best_of(&fits)?;
        fits.extend((0..=FINE_GRID).filter_map(|i| {
            let x = -2.0 * step + 4.0 * step * i as f64 / FINE_GRID as f64;
            let tau = (coarse_tau * x.exp()).min(tau_hi);
            linear_fit(&bins, tau).map(|f| (tau, f))
        }));
        let (best_tau, best) = best_of(&fits)?;
        let dof = (bins.len() as f64 - 3.0).max(1.0);
        // rss is over bin means weighted by their counts: in units of one reading's variance.
        let birge2 = (best.rss / (noise * noise) / dof).max(1.0);
        let plausible = best.rss + PLAUSIBLE_CHI2 * noise * noise * birge2;
        let dt_now = t_last - t_first;
        let (bound, bounding_tau) = fits
            .iter()
            .filter(|(_, f)| f.rss <= plausible)
            .map(|(tau, f)| {
                let e_now = (-dt_now / tau).exp();
                let u_a = noise * (birge2 * f.var_a_per_noise2).sqrt();
                ((f.a.abs() + COVERAGE * u_a) * e_now, *tau)
            })
            .fold((0.0, best_tau), |acc, x| if x.0 > acc.0 { x } else { acc });
        Some(ApproachFit {
            settled_v: best.c,
            amplitude_v: best.a * (t_first / best_tau).exp(),
            tau_s: best_tau,
            remaining_v: best.a * (-dt_now / best_tau).exp(),
            remaining_bound_v: bound,
            bounding_tau_s: bounding_tau,
            noise_v: noise,
        })
    }

    /// Judges the approach against `criteria` (see the module's doc).
    pub fn judge(&self, criteria: &SettlingCriteria) -> Verdict {
        self.assess(criteria).verdict
    }

    /// Judges the approach against `criteria` and says what the judgement rests on: the fit
    /// and the remainder it allows (what a console draws beside the readings).
    pub fn assess(&self, criteria: &SettlingCriteria) -> Assessment {
        let now = self.last_s();
        let fit = match self.fit(criteria.tau_max_s) {
            Some(fit) if self.len() >= MIN_SAMPLES => fit,
            fit => {
                return Assessment {
                    verdict: Verdict::NotYet {
                        remaining_v: fit.map_or(0.0, |f| f.remaining_v),
                        next_check_s: now,
                    },
                    allowed_v: fit.map(|f| criteria.allowed_remainder_v(f.noise_v)),
                    fit,
                }
            }
        };
        let allowed = criteria.allowed_remainder_v(fit.noise_v);
        let verdict = self.verdict_of(&fit, allowed);
        Assessment {
            verdict,
            fit: Some(fit),
            allowed_v: Some(allowed),
        }
    }

    /// The verdict of `fit` against the remainder `allowed` (volts).
    fn verdict_of(&self, fit: &ApproachFit, allowed: f64) -> Verdict {
        let now = self.last_s();
        if fit.remaining_bound_v < allowed {
            return Verdict::Settled {
                remaining_v: fit.remaining_v,
            };
        }
        // The bound falls about as exp(-t / tau) of its bounding tau: judge again when it
        // should be met, but not before the readings have grown by 2 % nor after they have
        // grown by a tenth (the bound sharpens as they come).
        let predicted = now + fit.bounding_tau_s * (fit.remaining_bound_v / allowed).ln();
        let next_check_s = if predicted.is_finite() {
            predicted.clamp(now * 1.02, now * 1.1)
        } else {
            now * 1.1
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

/// The linear least squares of one time constant.
#[derive(Debug, Clone, Copy)]
struct LinearFit {
    /// Offset, volts.
    c: f64,
    /// Amplitude at the first reading, volts.
    a: f64,
    /// Weighted residual sum of squares, volts^2.
    rss: f64,
    /// The amplitude's variance per unit variance of one reading.
    var_a_per_noise2: f64,
}

/// Offset and amplitude (at the first reading) for a fixed `tau`.
fn linear_fit(bins: &[Bin], tau: f64) -> Option<LinearFit> {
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
    if det.is_nan() || det <= 1e-12 * sw * see {
        return None;
    }
    let a = (sw * sev - se * sv) / det;
    let c = (sv - a * se) / sw;
    let rss = bins
        .iter()
        .map(|b| b.w * (b.v - c - a * (-b.t / tau).exp()).powi(2))
        .sum();
    Some(LinearFit {
        c,
        a,
        rss,
        var_a_per_noise2: sw / det,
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
        tau_max_s: 60.0,
    };

    #[test]
    fn the_fit_recovers_the_transient_it_was_given() {
        let a = approach(50e-6, 20.0, 2e-6, 60.0, 1);
        let fit = a.fit(60.0).unwrap();
        assert!((fit.tau_s / 20.0 - 1.0).abs() < 0.05, "{fit:?}");
        assert!((fit.amplitude_v / 50e-6 - 1.0).abs() < 0.05, "{fit:?}");
        assert!((fit.settled_v - 1.0).abs() < 2e-7, "{fit:?}");
        assert!((fit.noise_v / 2e-6 - 1.0).abs() < 0.05, "{fit:?}");
        let truth = 50e-6 * (-a.last_s() / 20.0f64).exp();
        assert!(truth.abs() < fit.remaining_bound_v, "{fit:?}");
        assert!(fit.remaining_bound_v < 3.0 * truth.abs(), "{fit:?}");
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
    fn no_visible_transient_waits_for_an_unseen_slow_one_and_a_creep_never_settles() {
        // Nothing seen: an unseen transient of tau_max 60 s must have decayed first.
        assert!(matches!(
            approach(0.0, 1.0, 2e-6, 60.0, 3).judge(&CRITERIA),
            Verdict::NotYet { .. }
        ));
        assert!(matches!(
            approach(0.0, 1.0, 2e-6, 400.0, 3).judge(&CRITERIA),
            Verdict::Settled { .. }
        ));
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
