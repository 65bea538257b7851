//! The pace of a run's stops for its ETA: how long each stop of this session took and, with
//! adaptive settling, what shaped that time, so that a stop ahead is timed at the target it
//! will average to rather than at the mean of whatever stops came first.
//!
//! An adaptively settled stop ([`crate::run::engine`]'s settle) waits until its slowest
//! channel's transient bound falls below a tenth of its mean's standard error, then averages
//! as many readings as that standard error needs. Against a target `k` times coarser, an
//! exponential of time constant `tau` meets the threshold `tau ln k` sooner, and the averaging
//! needs `k^2` times fewer readings. With `[thermal] temperature_floor` the targets do change
//! through a sweep: a stop with an earlier visit is averaged only to its temperature's floor,
//! and the floors of the later set points and mountings are coarser or finer than the first
//! ones. So each stop of this session is re-timed at the target of the stop ahead
//! ([`StopPace::stop_s_at`]): its settling shifted by its own deciding time constant times
//! the log of the targets' ratio (never quicker than the quickest settling seen), its
//! averaging scaled by the readings the new target needs; the mean over the stops taken is
//! the stop ahead's time.
//!
//! The target of a stop ahead ([`StopPace::target_of`]): the plan's when it has no floor; with
//! one, the floor its mounting and position got at the last set point they were floored at
//! (a straight line through the block's sensitivity: the same chord, so the same floor). A
//! mounting not floored yet is bounded by its shaft channel: that channel sees no change of
//! gravity as the shaft turns, so its sensitivity is its bias's temperature slope, which any
//! mounting measured at two temperatures shows as the mean of that channel's chords over a
//! turn (the gravity terms cancel over equally spaced positions), and the floor, set by the
//! least sensitive channel, is at most the shaft channel's ([`StopPace::bias_slope_v_per_c`]).
//! Without that, the geometric mean of the floors seen so far, else the plan's. Where another
//! channel is less sensitive than the shaft's the stops ahead take longer than so predicted;
//! with the curvature the floors of the later set points cannot show before their first
//! readings, that is what is left of the ETA's error besides the stops' own scatter (README,
//! "Known limits").
//!
//! All times are the engine's wall seconds (a simulated bench's time scale needs no case).

use std::collections::HashMap;

use trical_solver::{Mounting, Reading, Stop};

/// What shaped an adaptively settled stop's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleTiming {
    /// From the end of the move to settled, seconds.
    pub settle_s: f64,
    /// The averaging after it, seconds.
    pub averaging_s: f64,
    /// The readings averaged (per channel).
    pub samples: usize,
    /// The standard error the mean was averaged to (the plan's or the temperature floor), V.
    pub target_std_v: f64,
    /// The time constant bounding the channel that settled last, seconds: how much sooner
    /// (per e-fold of a coarser target) the stop would have settled.
    pub tau_s: f64,
}

/// One stop of this session: its wall time and, with adaptive settling, what shaped it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedStop {
    /// From the stop's start (its turn) to its reading, seconds.
    pub took_s: f64,
    /// Its settling and averaging (adaptive settling only).
    pub settle: Option<SettleTiming>,
}

/// What predicts a temperature floor before a mounting's first floored stop
/// (`[thermal] temperature_floor`; the engine's floor module holds the values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorModel {
    /// The share of the estimated floor a stop's target takes.
    pub share: f64,
    /// A stop temperature's standard uncertainty from the sensor's resolution, C.
    pub u_t_c: f64,
    /// How far apart two visits of a stop must be for their chord, C.
    pub min_step_c: f64,
}

/// Distinct angles a mounting's chords must cover for their mean to stand for the bias
/// (the standard plan's turn has 8).
const MIN_TURN_ANGLES: usize = 4;

/// One visit of a stop: its block temperature, C, and mean voltages, V.
type Visit = (f64, [f64; 3]);

/// The stops of this session, for timing the stops ahead.
#[derive(Debug, Clone, Default)]
pub struct StopPace {
    /// Seconds per stop before any stop was taken (the configured estimate).
    pub prior_s: f64,
    /// The plan's target standard error, V (adaptive settling only).
    pub plan_target_std_v: Option<f64>,
    /// The fewest readings a mean averages.
    pub min_samples: usize,
    /// The most readings a mean averages.
    pub max_samples: usize,
    /// With the temperature floor: how to predict it.
    pub floor_model: Option<FloorModel>,
    timed: Vec<TimedStop>,
    /// Every visit of each stop (mounting, pass, position) with its angle, deg: this session's
    /// and the journal's before it.
    visits: HashMap<(Mounting, u32, u32), (f64, Vec<Visit>)>,
    /// The last floor each mounting and position was averaged to, V.
    floors: HashMap<(Mounting, u32), f64>,
}

impl StopPace {
    /// No stops yet: `prior_s` per stop until there is one; with adaptive settling the plan's
    /// `target_std_v` and the fewest and most readings a mean averages.
    pub fn new(prior_s: f64, adaptive: Option<(f64, usize, usize)>) -> Self {
        StopPace {
            prior_s,
            plan_target_std_v: adaptive.map(|a| a.0),
            min_samples: adaptive.map_or(0, |a| a.1),
            max_samples: adaptive.map_or(0, |a| a.2),
            ..StopPace::default()
        }
    }

    /// Notes a recorded reading's temperature and voltages (the journal's, at a session's
    /// start; each new one through [`StopPace::record`]).
    pub fn observe(&mut self, reading: &Reading) {
        let Some(t_c) = reading.temperature_c.filter(|t| t.is_finite()) else {
            return;
        };
        self.visits
            .entry((reading.mounting, reading.pass, reading.position))
            .or_insert_with(|| (reading.phi_set_deg, Vec::new()))
            .1
            .push((t_c, reading.u_v));
    }

    /// Records a stop taken, `floored` when it was averaged to its temperature floor.
    pub fn record(&mut self, reading: &Reading, floored: bool, timed: TimedStop) {
        if let (true, Some(settle)) = (floored, timed.settle) {
            self.floors
                .insert((reading.mounting, reading.position), settle.target_std_v);
        }
        self.observe(reading);
        self.timed.push(timed);
    }

    /// The temperature slope of `channel`'s bias, V/C, from the mountings whose stops were
    /// each visited at two temperatures at least `min_step_c` apart: the mean over a turn's
    /// angles of the channel's chords (the farthest pair of each stop's visits), averaged over
    /// such mountings; `None` without one covering [`MIN_TURN_ANGLES`] angles.
    pub fn bias_slope_v_per_c(&self, channel: usize, min_step_c: f64) -> Option<f64> {
        // Per mounting, per angle (millidegrees of the turn): the chords' sum and count.
        let mut turns: HashMap<Mounting, HashMap<i64, (f64, usize)>> = HashMap::new();
        for ((mounting, _, _), (phi_deg, visits)) in &self.visits {
            let Some(chord) = farthest_chord(visits, channel, min_step_c) else {
                continue;
            };
            let angle = (phi_deg.rem_euclid(360.0) * 1000.0).round() as i64 % 360_000;
            let at = turns
                .entry(*mounting)
                .or_default()
                .entry(angle)
                .or_default();
            at.0 += chord;
            at.1 += 1;
        }
        let means: Vec<f64> = turns
            .values()
            .filter(|angles| angles.len() >= MIN_TURN_ANGLES)
            .map(|angles| {
                angles.values().map(|(sum, n)| sum / *n as f64).sum::<f64>() / angles.len() as f64
            })
            .collect();
        (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64)
    }

    /// Stops timed in this session.
    pub fn count(&self) -> usize {
        self.timed.len()
    }

    /// The mean time of this session's stops as they were taken, or the prior before any.
    pub fn mean_s(&self) -> f64 {
        if self.timed.is_empty() {
            return self.prior_s;
        }
        self.timed.iter().map(|t| t.took_s).sum::<f64>() / self.timed.len() as f64
    }

    /// The target the stop ahead `stop` will average to (`floored`: it has an earlier visit,
    /// so a temperature floor); `None` without adaptive settling.
    pub fn target_of(&self, stop: &Stop, floored: bool) -> Option<f64> {
        let plan = self.plan_target_std_v?;
        if !floored {
            return Some(plan);
        }
        if let Some(floor) = self.floors.get(&(stop.mounting, stop.position)) {
            return Some(*floor);
        }
        if let Some(model) = self.floor_model {
            let shaft = stop.mounting.shaft_axis().index();
            if let Some(slope) = self.bias_slope_v_per_c(shaft, model.min_step_c) {
                return Some(plan.max(model.share * slope.abs() * model.u_t_c));
            }
        }
        if self.floors.is_empty() {
            return Some(plan);
        }
        let mean_ln = self.floors.values().map(|f| f.ln()).sum::<f64>() / self.floors.len() as f64;
        Some(mean_ln.exp())
    }

    /// The time of a stop ahead averaged to `target_std_v` (`None`: as the stops were taken):
    /// the mean of this session's stops re-timed at that target, or the prior before any.
    pub fn stop_s_at(&self, target_std_v: Option<f64>) -> f64 {
        let Some(target) = target_std_v.filter(|t| *t > 0.0) else {
            return self.mean_s();
        };
        if self.timed.is_empty() {
            return self.prior_s;
        }
        let quickest_settle_s = self
            .timed
            .iter()
            .filter_map(|t| t.settle.map(|s| s.settle_s))
            .fold(f64::INFINITY, f64::min);
        let total: f64 = self
            .timed
            .iter()
            .map(|t| match t.settle {
                Some(s) if s.target_std_v > 0.0 => {
                    let ratio = s.target_std_v / target;
                    let settle_s = (s.settle_s + s.tau_s * ratio.ln()).max(quickest_settle_s);
                    let samples = (s.samples.max(1) as f64 * ratio * ratio).clamp(
                        self.min_samples.max(1) as f64,
                        self.max_samples.max(1) as f64,
                    );
                    let averaging_s = s.averaging_s * samples / s.samples.max(1) as f64;
                    t.took_s - s.settle_s - s.averaging_s + settle_s + averaging_s
                }
                _ => t.took_s,
            })
            .sum();
        total / self.timed.len() as f64
    }
}

/// The chord of `channel` between the farthest pair of `visits` (by temperature), V/C, when
/// they lie at least `min_step_c` apart.
fn farthest_chord(visits: &[Visit], channel: usize, min_step_c: f64) -> Option<f64> {
    let coldest = visits.iter().min_by(|a, b| a.0.total_cmp(&b.0))?;
    let warmest = visits.iter().max_by(|a, b| a.0.total_cmp(&b.0))?;
    let step = warmest.0 - coldest.0;
    (step >= min_step_c).then(|| (warmest.1[channel] - coldest.1[channel]) / step)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn stop(mounting: Mounting, position: u32) -> Stop {
        Stop {
            mounting,
            pass: 1,
            position,
            phi_deg: 45.0 * (position - 1) as f64,
        }
    }

    /// `stop`'s reading at `temperature_c` with the voltages `u_v` (also the ETA's tests').
    pub(crate) fn reading(stop: Stop, temperature_c: f64, u_v: [f64; 3]) -> Reading {
        Reading {
            mounting: stop.mounting,
            pass: stop.pass,
            position: stop.position,
            phi_set_deg: stop.phi_deg,
            phi_read_deg: None,
            u_v,
            std_v: None,
            n_samples: 0,
            temperature_c: Some(temperature_c),
            time_utc: None,
            settling: None,
        }
    }

    fn at(mounting: Mounting, position: u32) -> Reading {
        reading(stop(mounting, position), 20.0, [0.0; 3])
    }

    fn pace() -> StopPace {
        StopPace::new(10.0, Some((2e-7, 5, 5000)))
    }

    /// A stop of 10 s before its settling, `settle_s` settling with the time constant 20 s,
    /// and 0.1 s per reading.
    fn timed(settle_s: f64, target_std_v: f64, samples: usize) -> TimedStop {
        TimedStop {
            took_s: 10.0 + settle_s + 0.1 * samples as f64,
            settle: Some(SettleTiming {
                settle_s,
                averaging_s: 0.1 * samples as f64,
                samples,
                target_std_v,
                tau_s: 20.0,
            }),
        }
    }

    #[test]
    fn a_stop_ahead_is_timed_at_its_own_target() {
        let mut pace = pace();
        assert_eq!(
            pace.stop_s_at(Some(2e-7)),
            10.0,
            "the prior before any stop"
        );
        pace.record(&at(Mounting::M1, 1), false, timed(100.0, 2e-7, 100));
        pace.record(&at(Mounting::M1, 2), false, timed(140.0, 2e-7, 100));
        // At the plan's target: as taken, 10 + 120 + 10 s.
        assert!((pace.stop_s_at(Some(2e-7)) - 140.0).abs() < 1e-9);
        assert!((pace.mean_s() - 140.0).abs() < 1e-9);
        // At a target e times coarser: 20 s less settling (the first stop no quicker than
        // the quickest, 100 s), e^2 times fewer readings.
        let coarse = pace.stop_s_at(Some(2e-7 * std::f64::consts::E));
        let expected = 10.0 + (100.0 + 120.0) / 2.0 + 10.0 / std::f64::consts::E.powi(2);
        assert!((coarse - expected).abs() < 1e-9, "{coarse} vs {expected}");
        // Far coarser: never settling quicker than the quickest stop, never fewer than the
        // fewest readings.
        let far = pace.stop_s_at(Some(2e-4));
        assert!((far - (10.0 + 100.0 + 0.5)).abs() < 1e-9, "{far}");
        // Without a target (fixed settling): as taken.
        assert!((pace.stop_s_at(None) - 140.0).abs() < 1e-9);
    }

    #[test]
    fn a_floored_stop_ahead_takes_the_floor_of_its_mounting_and_position() {
        let mut pace = pace();
        let (m1, m2) = (Mounting::M1, Mounting::M2);
        // Before any floor: the plan's target, floored or not.
        assert_eq!(pace.target_of(&stop(m1, 3), true), Some(2e-7));
        pace.record(&at(m1, 3), true, timed(100.0, 4e-7, 25));
        pace.record(&at(m1, 4), true, timed(100.0, 9e-7, 5));
        pace.record(&at(m1, 5), false, timed(100.0, 2e-7, 100));
        // Its own mounting and position's last floor; a stop without a floor the plan's.
        assert_eq!(pace.target_of(&stop(m1, 3), true), Some(4e-7));
        assert_eq!(pace.target_of(&stop(m1, 3), false), Some(2e-7));
        // A mounting not floored yet: the geometric mean of the floors seen (6e-7).
        let other = pace.target_of(&stop(m2, 3), true).unwrap();
        assert!((other - 6e-7).abs() < 1e-15, "{other}");
        // A later floor replaces the earlier one.
        pace.record(&at(m1, 3), true, timed(100.0, 5e-7, 16));
        assert_eq!(pace.target_of(&stop(m1, 3), true), Some(5e-7));
        // Without adaptive settling there is no target.
        pace.plan_target_std_v = None;
        assert_eq!(pace.target_of(&stop(m1, 3), true), None);
    }

    #[test]
    fn a_mounting_not_floored_yet_is_bounded_by_its_shaft_channel() {
        let mut pace = pace();
        pace.floor_model = Some(FloorModel {
            share: 0.5,
            u_t_c: 0.1 / 12f64.sqrt(),
            min_step_c: 5.0,
        });
        // M1 at 0 and 20 C over a turn: each channel's bias slope (1e-5, -3e-5, 4e-5 V/C)
        // plus the turning channels' gravity terms (x and z see cos and sin of the angle with
        // slopes of 1e-4 V/C), which cancel over the 8 angles.
        let slopes = [1e-5, -3e-5, 4e-5];
        for position in 1..=9 {
            let s = stop(Mounting::M1, position);
            let phi = s.phi_deg.to_radians();
            let u_at = |t: f64| {
                [
                    0.1 + t * (slopes[0] + 1e-4 * phi.sin()),
                    0.2 + t * slopes[1],
                    0.9 + t * (slopes[2] + 1e-4 * phi.cos()),
                ]
            };
            pace.observe(&reading(s, 0.0, u_at(0.0)));
            pace.record(&reading(s, 20.0, u_at(20.0)), true, timed(100.0, 3e-7, 40));
        }
        for (channel, slope) in slopes.iter().enumerate() {
            let found = pace.bias_slope_v_per_c(channel, 5.0).unwrap();
            assert!((found - slope).abs() < 1e-12, "channel {channel}: {found}");
        }
        // M2 (Z along the shaft) is not floored yet: half of z's 4e-5 V/C times u(T).
        let m2 = pace.target_of(&stop(Mounting::M2, 2), true).unwrap();
        let expected = 0.5 * 4e-5 * 0.1 / 12f64.sqrt();
        assert!((m2 - expected).abs() < 1e-18, "{m2} vs {expected}");
        // M1's own floors stand; a shaft channel far less sensitive leaves the plan's target.
        assert_eq!(pace.target_of(&stop(Mounting::M1, 2), true), Some(3e-7));
        assert_eq!(pace.target_of(&stop(Mounting::M3, 2), true), Some(2e-7));
        // Visits too close in temperature give no chord.
        assert_eq!(pace.bias_slope_v_per_c(0, 25.0), None);
    }
}
