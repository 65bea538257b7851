//! A run's ETA: the stops still to take, each timed at the target it will average to from the
//! stops this session has taken ([`crate::run::stop_pace`]), plus the soaks still ahead as a
//! chamber model learned from this run's own soaks predicts them.
//!
//! The soak model: after a set-point step of `dT` the block settles (two first-order lags,
//! the air and the block) roughly as `dT e^(-t/tau)`, so the time to enter the band `b` and
//! hold it `soak_min` is `t(dT) = soak_min + c + tau ln(max(dT/b, 1))`. With two soaks of
//! different steps both `c` and `tau` are fitted (least squares); with one, `c = 0`; before
//! any, the configured ramp stands in (`dT / ramp + soak_min`, as the start-up estimate). A
//! remount at the same set point costs `soak_min` (+ `c`). Once the rate criterion decides
//! (`[thermal] soak = "rate"`, the chamber model learned), its soaks alone are the guide and
//! the band's minimum gives way to the criterion's hold. All times are the daemon's wall
//! clock, so a simulated bench's time scale needs no special case.

use std::time::Instant;

use trical_solver::sweep::SweepStop;

use crate::run::stop_pace::StopPace;

/// What the engine knows of soaks before it has measured any (from `[thermal]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoakPrior {
    /// The chamber's ramp, C per second.
    pub ramp_c_per_s: f64,
    /// The band the soak waits for (the block's when it has a sensor, else the air's), C.
    pub band_c: f64,
    /// How long the band must hold, seconds.
    pub soak_min_s: f64,
    /// How long the rate criterion must hold once met (`[thermal] soak = "rate"`), seconds.
    pub rate_hold_s: f64,
}

/// One settled soak: the step it followed and how long it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoakSample {
    /// |new set point - the temperature the step started from|, C.
    pub step_c: f64,
    /// Wall seconds from the set point commanded to the soak settled.
    pub seconds: f64,
    /// Whether the overdrive drove it from its start (see [`crate::run::overdrive`]; a first
    /// soak that learned its model from its own polls went plainly until then, so is not).
    pub overdriven: bool,
    /// Whether the rate criterion decided it from its start (`[thermal] soak = "rate"` with
    /// the chamber model already learned): such soaks end sooner than the first ones, which
    /// the band decided until the model was known.
    pub by_rate: bool,
}

/// What a session of the engine has measured of its own pace.
#[derive(Debug, Clone, Default)]
pub struct Pace {
    /// The soak settings, once the engine has set them (temperature runs only).
    pub prior: Option<SoakPrior>,
    /// This session's stops, each with what shaped its time ([`crate::run::stop_pace`]).
    pub stops: StopPace,
    /// This run's settled soaks.
    pub soaks: Vec<SoakSample>,
    /// The soak under way: when it started and its step.
    pub soaking: Option<(Instant, f64)>,
    /// The block's (or the air's) temperature when the session started, C.
    pub start_c: Option<f64>,
    /// Whether the overdrive is on: once one soak was overdriven, the steps ahead are
    /// predicted from the overdriven ones (and the remounts), not from the plain first soak.
    pub overdrive: bool,
}

impl Pace {
    /// Seconds per stop as this session's stops were taken (before any, the prior).
    pub fn stop_s(&self) -> f64 {
        self.stops.mean_s()
    }

    /// Whether the stop at `index` of `sequence` is averaged to its temperature floor
    /// (`[thermal] temperature_floor`: an earlier visit far enough away, [`floorable`]).
    pub fn floored(&self, sequence: &[SweepStop], set_points_c: &[f64], index: usize) -> bool {
        self.stops
            .floor_model
            .is_some_and(|m| floorable(sequence, set_points_c, index, m.min_step_c))
    }

    /// The predicted wall seconds of a soak after a step of `step_c`.
    pub fn soak_s(&self, step_c: f64) -> f64 {
        let Some(prior) = self.prior else {
            return 0.0;
        };
        let band = prior.band_c.max(1e-6);
        let log_step = |step: f64| (step / band).max(1.0).ln();
        // With the overdrive on and driving, a plain soak (the first, which it learned from)
        // is no guide to the steps ahead; remounts (no step) are never overdriven.
        let driven = self.overdrive && self.soaks.iter().any(|s| s.overdriven);
        // Once a soak was decided by the rate criterion from its start, the soaks the band
        // decided (the first, before the chamber model was learned, and a remount then) are
        // no guide: the rate criterion ends a soak after its hold, without the band's minimum.
        let rated = self.soaks.iter().any(|s| s.by_rate);
        let base_s = if rated {
            prior.rate_hold_s
        } else {
            prior.soak_min_s
        };
        let informative: Vec<(f64, f64)> = self
            .soaks
            .iter()
            .filter(|s| !driven || s.overdriven || s.step_c <= band)
            .filter(|s| !rated || s.by_rate)
            .map(|s| (log_step(s.step_c), s.seconds - base_s))
            .collect();
        match fit(&informative) {
            Some((offset_s, tau_s)) => base_s + (offset_s + tau_s * log_step(step_c)).max(0.0),
            None => step_c / prior.ramp_c_per_s.max(1e-9) + prior.soak_min_s,
        }
    }
}

/// `(offset, tau)` of `y = offset + tau x` over the points: both by least squares when the
/// points' `x` differ, `tau` alone (offset 0) through the origin when they do not; None
/// without a point of `x > 0` or when the fit is not physical (tau <= 0).
fn fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let stepped: Vec<(f64, f64)> = points.iter().copied().filter(|(x, _)| *x > 0.0).collect();
    if stepped.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    if points.len() >= 2 && sxx > 0.25 * n {
        let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
        let tau = sxy / sxx;
        if tau > 0.0 {
            return Some((my - tau * mx, tau));
        }
    }
    let (xx, xy) = stepped
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x * x, b + x * y));
    let tau = xy / xx;
    (tau > 0.0).then_some((0.0, tau))
}

/// Whether the stop at `index` of `sequence` was taken before at a set point at least
/// `min_step_c` away (so its averaging has a temperature floor).
pub fn floorable(
    sequence: &[SweepStop],
    set_points_c: &[f64],
    index: usize,
    min_step_c: f64,
) -> bool {
    let Some(s) = sequence.get(index) else {
        return false;
    };
    let key = (s.stop.mounting, s.stop.pass, s.stop.position);
    let at = |i: usize| set_points_c.get(i).copied().unwrap_or(f64::NAN);
    sequence[..index].iter().any(|e| {
        (e.stop.mounting, e.stop.pass, e.stop.position) == key
            && (at(e.set_point) - at(s.set_point)).abs() >= min_step_c
    })
}

/// The remaining wall seconds of a run at `stops_done` of `sequence` (its set points
/// `set_points_c`, empty for a run without temperatures), starting from `start_c` when no stop
/// is done yet.
pub fn remaining_s(
    sequence: &[SweepStop],
    set_points_c: &[f64],
    stops_done: usize,
    start_c: f64,
    pace: &Pace,
) -> f64 {
    // A plan has few distinct targets ahead: each is timed once.
    let mut timed: Vec<(Option<f64>, f64)> = Vec::new();
    let stops: f64 = (stops_done..sequence.len())
        .map(|i| {
            let floored = !set_points_c.is_empty() && pace.floored(sequence, set_points_c, i);
            let target = pace.stops.target_of(&sequence[i].stop, floored);
            match timed.iter().find(|(t, _)| *t == target) {
                Some((_, s)) => *s,
                None => {
                    let s = pace.stops.stop_s_at(target);
                    timed.push((target, s));
                    s
                }
            }
        })
        .sum();
    if set_points_c.is_empty() || pace.prior.is_none() {
        return stops;
    }
    let mut previous = stops_done
        .checked_sub(1)
        .and_then(|i| sequence.get(i))
        .map(|s| (s.set_point, s.stop.mounting));
    let mut at_c = previous.map_or(start_c, |(p, _)| set_points_c[p]);
    let mut soaks = 0.0;
    let mut first = true;
    for s in sequence.iter().skip(stops_done) {
        let key = (s.set_point, s.stop.mounting);
        if previous != Some(key) {
            let target = set_points_c[s.set_point];
            let mut predicted = pace.soak_s((target - at_c).abs());
            // The soak under way has already run for a while.
            if first {
                if let Some((started, _)) = pace.soaking {
                    predicted = (predicted - started.elapsed().as_secs_f64()).max(0.0);
                }
            }
            soaks += predicted;
            at_c = target;
            previous = Some(key);
        }
        first = false;
    }
    stops + soaks
}

/// `3 h 25 min`, `12 min`, `40 s` (`unknown` for no estimate).
pub fn duration_text(seconds: f64) -> String {
    if !(seconds.is_finite() && seconds > 0.0) {
        return "unknown".to_string();
    }
    let s = seconds.round() as u64;
    match s {
        0..=119 => format!("{s} s"),
        120..=7199 => format!("{} min", s / 60),
        _ => format!("{} h {} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::stop_pace::TimedStop;
    use trical_solver::sweep::{SweepOrder, TemperatureSweep};
    use trical_solver::TestPlan;

    fn prior() -> SoakPrior {
        SoakPrior {
            ramp_c_per_s: 1.0 / 60.0,
            band_c: 0.1,
            soak_min_s: 60.0,
            rate_hold_s: 0.45,
        }
    }

    #[test]
    fn soaks_follow_the_learned_time_constant() {
        // A chamber with tau 600 s and an offset of 120 s: t = 60 + 120 + 600 ln(dT / 0.1).
        let truth = |step: f64| 60.0 + 120.0 + 600.0 * (step / 0.1_f64).ln();
        let mut pace = Pace {
            prior: Some(prior()),
            ..Pace::default()
        };
        // Before any soak: the ramp.
        assert!((pace.soak_s(20.0) - (1200.0 + 60.0)).abs() < 1e-9);
        pace.soaks.push(SoakSample {
            step_c: 20.0,
            seconds: truth(20.0),
            overdriven: false,
            by_rate: false,
        });
        // One soak: tau through the origin, within 4 % at a double step.
        let one = pace.soak_s(40.0);
        assert!(
            (one / truth(40.0) - 1.0).abs() < 0.04,
            "{one} vs {}",
            truth(40.0)
        );
        pace.soaks.push(SoakSample {
            step_c: 5.0,
            seconds: truth(5.0),
            overdriven: false,
            by_rate: false,
        });
        // Two different steps: offset and tau both, exact for this model.
        assert!((pace.soak_s(40.0) - truth(40.0)).abs() < 1e-6);
        // A remount at the set point reached: the minimum soak and the offset.
        assert!((pace.soak_s(0.0) - 180.0).abs() < 1e-6);
        // With the overdrive driving, the plain soaks no longer count: an overdriven soak of
        // half the time is the guide.
        pace.overdrive = true;
        pace.soaks.push(SoakSample {
            step_c: 20.0,
            seconds: 0.5 * truth(20.0),
            overdriven: true,
            by_rate: false,
        });
        let driven = pace.soak_s(20.0);
        assert!(
            (driven / (0.5 * truth(20.0)) - 1.0).abs() < 0.01,
            "{driven}"
        );
        // Once a soak was decided by the rate criterion from its start, the band's soaks no
        // longer count either: a rate soak of a third of the time is the guide.
        pace.soaks.push(SoakSample {
            step_c: 20.0,
            seconds: truth(20.0) / 3.0,
            overdriven: true,
            by_rate: true,
        });
        let rated = pace.soak_s(20.0);
        assert!((rated / (truth(20.0) / 3.0) - 1.0).abs() < 0.01, "{rated}");
        // ... and a remount then ends once the rate criterion has held: no band minimum.
        assert!(
            (pace.soak_s(0.0) - 0.45).abs() < 1e-9,
            "{}",
            pace.soak_s(0.0)
        );
    }

    #[test]
    fn the_remaining_time_counts_stops_and_the_soaks_ahead() {
        let plan = TestPlan::standard();
        let sweep = TemperatureSweep {
            set_points_c: vec![0.0, 20.0, 40.0],
            order: SweepOrder::Serpentine,
        };
        let sequence = sweep.sequence(&plan);
        let mut pace = Pace {
            prior: Some(prior()),
            ..Pace::default()
        };
        pace.stops.prior_s = 10.0;
        for s in &sequence[..27] {
            let reading = crate::run::stop_pace::tests::reading(s.stop, 0.0, [0.0; 3]);
            let timed = TimedStop {
                took_s: 2.0,
                settle: None,
            };
            pace.stops.record(&reading, false, timed);
        }
        // After M1 at 0 C: 135 stops at 2 s; soaks 0->20, 20->40, remount at 40, 40->20,
        // 20->0 by the ramp (20 min each, the remount none) plus 60 s each.
        let left = remaining_s(&sequence, &sweep.set_points_c, 27, 25.0, &pace);
        let expected = 135.0 * 2.0 + 4.0 * 1200.0 + 5.0 * 60.0;
        assert!((left - expected).abs() < 1e-6, "{left} vs {expected}");
        // Without set points: the stops only.
        assert_eq!(remaining_s(&sequence, &[], 27, 25.0, &pace), 135.0 * 2.0);
        // Done: nothing left.
        assert_eq!(
            remaining_s(&sequence, &sweep.set_points_c, 162, 25.0, &pace),
            0.0
        );
    }
}
