//! Soak: after a new set point, wait until the chamber (and the block, with a block sensor)
//! has been within its band of the set point continuously for the minimum time; a soak that
//! does not settle within the limit is a fault with the reason, never an endless wait.
//!
//! With `[thermal] soak = "rate"` the soak ends sooner: each stop carries its own block
//! temperature (the joint fit, `trical_solver::thermal_referral`), so the block need not sit
//! in a band of the set point; it need only change by less than `max_stop_change_c` within one
//! stop. Once the air is in its band (the air's own approach is over, so the block's rate only
//! falls from there), the block's rate is `|T_air - T_block| / tau_block` (the chamber's
//! physics, with `tau_block` learned from the run's own soaks: no derivative of readings
//! quantised to 0.1 C), and the soak is over when that rate times the time a stop takes stays
//! within the limit for [`RATE_HOLD_POLLS`] polls in a row. Without a learned model yet, or
//! without a block sensor, the band criterion decides.
//!
//! [`SoakTracker`] is the decision alone (readings and times in, a verdict out), so it is
//! tested without a chamber; the engine feeds it readings at the configured poll interval.

use std::time::Duration;

use crate::bench::hardware::ChamberReading;

/// How far past a band's edge a reading may be and still count as on the edge, C: far below
/// any controller's resolution, far above a decimal reading's binary rounding.
pub const BAND_EDGE_C: f64 = 1e-9;

/// The soak criteria of `[thermal]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoakSettings {
    /// The chamber must read within this of the set point, C.
    pub band_c: f64,
    /// The block (when it has a sensor) within this, C.
    pub block_band_c: f64,
    /// Continuously for this long.
    pub min: Duration,
    /// Settled within this from the set point's command, or the run fails.
    pub limit: Duration,
    /// How often the chamber is read.
    pub poll: Duration,
    /// The rate criterion (`soak = "rate"`): the most the block may change within one stop,
    /// C; `None`: the band criterion.
    pub max_stop_change_c: Option<f64>,
}

/// Polls in a row the rate criterion must hold (a reading's quantisation is not a verdict).
pub const RATE_HOLD_POLLS: u32 = 3;

/// What the rate criterion needs besides a reading: how long a stop takes and the block's
/// time constant, both in the engine's (wall) seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateContext {
    /// The time one stop takes, seconds.
    pub stop_s: f64,
    /// The block's time constant behind the air, seconds.
    pub tau_block_s: f64,
}

/// Where a soak stands after a reading.
#[derive(Debug, Clone, PartialEq)]
pub enum SoakState {
    /// Not in the band, or not long enough yet.
    Soaking {
        /// How long the temperatures have been in the band (zero when outside).
        in_band_for: Duration,
    },
    /// In the band for the minimum time.
    Settled,
    /// Not settled within the limit.
    TimedOut(String),
}

/// The soak of one set point.
#[derive(Debug, Clone)]
pub struct SoakTracker {
    set_point_c: f64,
    settings: SoakSettings,
    in_band_since: Option<Duration>,
    rate: Option<RateContext>,
    rate_held: u32,
}

impl SoakTracker {
    /// A soak at `set_point_c`, started (commanded) at time zero.
    pub fn new(set_point_c: f64, settings: SoakSettings) -> Self {
        SoakTracker {
            set_point_c,
            settings,
            in_band_since: None,
            rate: None,
            rate_held: 0,
        }
    }

    /// Gives the rate criterion what it needs (the engine, once the chamber model is known).
    pub fn set_rate_context(&mut self, context: RateContext) {
        self.rate = Some(context);
    }

    /// The block's change within one stop at `reading`, C, when the rate criterion decides
    /// (configured, a block sensor, a model); `None`: the band criterion decides.
    pub fn change_within_stop_c(&self, reading: &ChamberReading) -> Option<f64> {
        self.settings.max_stop_change_c?;
        let context = self.rate?;
        let block = reading.block_c?;
        Some((reading.air_c - block).abs() / context.tau_block_s.max(1e-9) * context.stop_s)
    }

    /// Whether `reading` is within the bands, their edges included: a controller that reads
    /// to 0.1 C and shows 20.1 C is within a 0.1 C band of 20 C (`20.1 - 20.0` is a hair
    /// above 0.1 in binary floating point, so the comparison allows [`BAND_EDGE_C`]).
    pub fn in_band(&self, reading: &ChamberReading) -> bool {
        let within = |value: f64, band: f64| (value - self.set_point_c).abs() <= band + BAND_EDGE_C;
        let air = within(reading.air_c, self.settings.band_c);
        let block = reading
            .block_c
            .is_none_or(|b| within(b, self.settings.block_band_c));
        air && block
    }

    /// The verdict after `reading`, taken `elapsed` after the set point was commanded.
    pub fn observe(&mut self, reading: &ChamberReading, elapsed: Duration) -> SoakState {
        if let (Some(change), Some(limit)) = (
            self.change_within_stop_c(reading),
            self.settings.max_stop_change_c,
        ) {
            let air_in_band =
                (reading.air_c - self.set_point_c).abs() <= self.settings.band_c + BAND_EDGE_C;
            if air_in_band && change <= limit {
                self.rate_held += 1;
                if self.rate_held >= RATE_HOLD_POLLS {
                    return SoakState::Settled;
                }
            } else {
                self.rate_held = 0;
            }
        }
        if self.in_band(reading) {
            let since = *self.in_band_since.get_or_insert(elapsed);
            let in_band_for = elapsed.saturating_sub(since);
            if in_band_for >= self.settings.min {
                return SoakState::Settled;
            }
            if elapsed >= self.settings.limit {
                return self.timed_out(reading);
            }
            SoakState::Soaking { in_band_for }
        } else {
            self.in_band_since = None;
            if elapsed >= self.settings.limit {
                return self.timed_out(reading);
            }
            SoakState::Soaking {
                in_band_for: Duration::ZERO,
            }
        }
    }

    fn timed_out(&self, reading: &ChamberReading) -> SoakState {
        let block = reading
            .block_c
            .map(|b| {
                format!(
                    ", the block {b:.2} C (band +/-{} C)",
                    self.settings.block_band_c
                )
            })
            .unwrap_or_default();
        SoakState::TimedOut(format!(
            "the soak at {} C did not settle within {:.0} s: the chamber reads {:.2} C (band \
             +/-{} C for {:.0} s){block}",
            self.set_point_c,
            self.settings.limit.as_secs_f64(),
            reading.air_c,
            self.settings.band_c,
            self.settings.min.as_secs_f64()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> SoakSettings {
        SoakSettings {
            band_c: 0.5,
            block_band_c: 1.0,
            min: Duration::from_secs(600),
            limit: Duration::from_secs(3600),
            poll: Duration::from_secs(10),
            max_stop_change_c: None,
        }
    }

    fn at(air_c: f64, block_c: Option<f64>) -> ChamberReading {
        ChamberReading {
            air_c,
            block_c,
            set_point_c: 50.0,
        }
    }

    fn secs(s: u64) -> Duration {
        Duration::from_secs(s)
    }

    #[test]
    fn settles_after_the_minimum_time_in_the_band_and_restarts_when_it_leaves() {
        let mut soak = SoakTracker::new(50.0, settings());
        assert!(matches!(
            soak.observe(&at(30.0, None), secs(0)),
            SoakState::Soaking { .. }
        ));
        assert_eq!(
            soak.observe(&at(49.7, None), secs(100)),
            SoakState::Soaking {
                in_band_for: Duration::ZERO
            }
        );
        assert_eq!(
            soak.observe(&at(50.2, None), secs(400)),
            SoakState::Soaking {
                in_band_for: secs(300)
            }
        );
        // Out of the band: the clock restarts.
        soak.observe(&at(50.8, None), secs(500));
        assert_eq!(
            soak.observe(&at(50.1, None), secs(600)),
            SoakState::Soaking {
                in_band_for: Duration::ZERO
            }
        );
        assert!(matches!(
            soak.observe(&at(50.0, None), secs(1100)),
            SoakState::Soaking { .. }
        ));
        assert_eq!(
            soak.observe(&at(50.0, None), secs(1200)),
            SoakState::Settled
        );
    }

    #[test]
    fn a_reading_on_the_edge_of_the_band_is_within_it() {
        // 20.1 - 20.0 and 45.1 - 45.0 are a hair above 0.1 in binary; 0.1 - 0.0 is not.
        let tight = SoakSettings {
            band_c: 0.2,
            block_band_c: 0.1,
            ..settings()
        };
        for (set_point, air, block) in [
            (20.0, 20.2, 20.1),
            (20.0, 19.8, 19.9),
            (45.0, 45.2, 44.9),
            (0.0, -0.2, 0.1),
        ] {
            let soak = SoakTracker::new(set_point, tight);
            let reading = ChamberReading {
                air_c: air,
                block_c: Some(block),
                set_point_c: set_point,
            };
            assert!(soak.in_band(&reading), "{reading:?}");
            let beyond = ChamberReading {
                block_c: Some(block + (block - set_point).signum() * 0.1),
                ..reading
            };
            assert!(!soak.in_band(&beyond), "{beyond:?}");
        }
    }

    #[test]
    fn the_block_must_follow_when_it_has_a_sensor() {
        let mut soak = SoakTracker::new(50.0, settings());
        soak.observe(&at(50.0, Some(45.0)), secs(0));
        assert!(matches!(
            soak.observe(&at(50.0, Some(48.0)), secs(700)),
            SoakState::Soaking { .. }
        ));
        soak.observe(&at(50.0, Some(49.2)), secs(800));
        assert_eq!(
            soak.observe(&at(50.0, Some(49.5)), secs(1400)),
            SoakState::Settled
        );
    }

    #[test]
    fn the_rate_criterion_ends_the_soak_once_a_stop_would_change_the_block_by_little() {
        // A stop of 200 s, tau_block 1800 s, at most 0.1 C per stop: |air - block| <= 0.9 C.
        let rate = SoakSettings {
            max_stop_change_c: Some(0.1),
            ..settings()
        };
        let mut soak = SoakTracker::new(50.0, rate);
        // Without a model, the band criterion decides: far outside the band, soaking.
        assert!(matches!(
            soak.observe(&at(50.0, Some(49.0)), secs(0)),
            SoakState::Soaking { .. }
        ));
        assert_eq!(soak.change_within_stop_c(&at(50.0, Some(49.0))), None);
        soak.set_rate_context(RateContext {
            stop_s: 200.0,
            tau_block_s: 1800.0,
        });
        let change = soak.change_within_stop_c(&at(50.0, Some(49.0))).unwrap();
        assert!((change - 1.0 / 9.0).abs() < 1e-12, "{change}");
        // 1.0 C behind: 0.111 C per stop, too much.
        for t in 1..10 {
            assert!(matches!(
                soak.observe(&at(50.0, Some(49.0)), secs(10 * t)),
                SoakState::Soaking { .. }
            ));
        }
        // 0.8 C behind, the air in its band: settled at the third poll in a row, where the
        // band criterion would still want its 600 s.
        let mut polls = 0;
        let state = loop {
            polls += 1;
            match soak.observe(&at(50.3, Some(49.5)), secs(200 + 10 * polls)) {
                SoakState::Soaking { .. } => continue,
                other => break other,
            }
        };
        assert_eq!(
            (state, polls),
            (SoakState::Settled, u64::from(RATE_HOLD_POLLS))
        );
        // The air out of its band (an overdrive's hold) never passes, however slow the block.
        let mut driven = SoakTracker::new(50.0, rate);
        driven.set_rate_context(RateContext {
            stop_s: 200.0,
            tau_block_s: 1800.0,
        });
        for t in 0..10 {
            assert!(matches!(
                driven.observe(&at(55.0, Some(50.0 + 0.1 * t as f64)), secs(10 * t)),
                SoakState::Soaking { .. }
            ));
        }
    }

    #[test]
    fn a_soak_that_never_settles_times_out_with_the_reason() {
        let mut soak = SoakTracker::new(50.0, settings());
        let state = soak.observe(&at(46.3, Some(44.0)), secs(3600));
        let SoakState::TimedOut(reason) = state else {
            panic!("{state:?}")
        };
        assert!(
            reason.contains("50 C") && reason.contains("46.30 C"),
            "{reason}"
        );
        assert!(reason.contains("the block 44.00 C"), "{reason}");
    }
}
