//! The temperature floor of a stop's averaging target (`[thermal] temperature_floor`): in a
//! temperature run fitted jointly, each stop's voltages carry its temperature's uncertainty
//! through the coefficients' temperature sensitivity, `|dU/dT| u(T)` with `u(T) = r / sqrt(12)`
//! for a sensor of resolution `r` (`trical_solver::thermal_referral`). Averaging the voltages
//! below that floor buys nothing the fit can use, and judging the transient against a tenth
//! of a target far below it waits minutes a stop for nothing. So a stop's target standard
//! error is the larger of `[plan] target_std_v` and the smallest channel's floor.
//!
//! The sensitivity comes from the run itself: the same stop (mounting, pass, position) at an
//! earlier set point at least [`MIN_STEP_C`] away, and this stop's first readings, `|U_now -
//! U_then| / |T_now - T_then|` per channel. The first readings still carry the transient (tens
//! of microvolts against the hundreds a 20 C step moves a channel), so the floor is taken at
//! [`FLOOR_SHARE`] of that estimate. Without such a stop (each mounting's first set point),
//! the plan's target holds.

use super::session::Engine;
use trical_solver::Stop;

/// An earlier stop must lie this far from the block's temperature now, C, for its difference
/// to give a sensitivity (a few counts of a 0.1 C sensor would not).
pub(super) const MIN_STEP_C: f64 = 5.0;

/// The share of the estimated floor taken as the target: room for the transient in the first
/// readings and for the sensitivity's change across the range.
pub(super) const FLOOR_SHARE: f64 = 0.5;

/// What a stop's floor is computed from: the same stop at an earlier set point, and the
/// temperature now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct FloorReference {
    /// The earlier stop's block temperature, C.
    pub then_c: f64,
    /// Its mean voltages, V.
    pub then_v: [f64; 3],
    /// The block's temperature now, C.
    pub now_c: f64,
    /// A stop temperature's standard uncertainty from the sensor's resolution, C.
    pub u_t_c: f64,
}

impl FloorReference {
    /// The stop's target standard error from its first mean voltages `now_v`: the plan's
    /// `target_std_v`, or the smallest channel's floor share when that is larger.
    pub(super) fn target_std_v(&self, now_v: [f64; 3], target_std_v: f64) -> f64 {
        let step = (self.now_c - self.then_c).abs();
        let floor = (0..3)
            .map(|c| (now_v[c] - self.then_v[c]).abs() / step * self.u_t_c)
            .fold(f64::INFINITY, f64::min);
        if floor.is_finite() {
            target_std_v.max(FLOOR_SHARE * floor)
        } else {
            target_std_v
        }
    }
}

impl Engine {
    /// What predicts a stop's floor before its first readings (for the ETA), when
    /// `[thermal] temperature_floor` is on.
    pub(super) fn floor_model(&self) -> Option<crate::run::stop_pace::FloorModel> {
        let thermal = self.settings.thermal.as_ref()?;
        thermal
            .temperature_floor
            .then(|| crate::run::stop_pace::FloorModel {
                share: FLOOR_SHARE,
                u_t_c: temperature_u_c(thermal.models.temperature_resolution_c),
                min_step_c: MIN_STEP_C,
            })
    }

    /// The floor's reference for `stop`, when `[thermal] temperature_floor` is on, the run has
    /// set points and the journal holds the same stop at least [`MIN_STEP_C`] from the block's
    /// temperature now (the farthest such, the best lever).
    pub(super) fn floor_reference(&self, stop: &Stop) -> Option<FloorReference> {
        let thermal = self.settings.thermal.as_ref()?;
        if !thermal.temperature_floor || self.set_points_c.iter().all(Option::is_none) {
            return None;
        }
        let now_c = self.hardware.last_chamber_reading()?.block_or_air_c();
        let recorded = self.run.with_journal(|j| j.readings()).ok()?.items;
        let then = recorded
            .iter()
            .filter(|r| {
                (r.mounting, r.pass, r.position) == (stop.mounting, stop.pass, stop.position)
            })
            .filter_map(|r| Some((r.temperature_c?, r.u_v)))
            .filter(|(t, _)| (t - now_c).abs() >= MIN_STEP_C)
            .max_by(|a, b| (a.0 - now_c).abs().total_cmp(&(b.0 - now_c).abs()))?;
        Some(FloorReference {
            then_c: then.0,
            then_v: then.1,
            now_c,
            u_t_c: temperature_u_c(thermal.models.temperature_resolution_c),
        })
    }
}

/// A stop temperature's standard uncertainty from the sensor's resolution, C (a uniform
/// quantisation: `r / sqrt(12)`).
fn temperature_u_c(resolution_c: f64) -> f64 {
    resolution_c / 12f64.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_is_the_smallest_channels_floor_share_or_the_plans() {
        let reference = FloorReference {
            then_c: 0.0,
            then_v: [0.1, 0.2, 0.3],
            now_c: 20.0,
            u_t_c: 0.1 / 12f64.sqrt(),
        };
        // Channels moved 6e-4, 1e-3 and 4e-4 V over 20 C: 3e-5, 5e-5, 2e-5 V/C; the smallest
        // floor 2e-5 * 0.0289 = 5.77e-7 V, half of it 2.89e-7 V.
        let now = [0.1006, 0.201, 0.3004];
        let target = reference.target_std_v(now, 2e-7);
        assert!(
            (target - 0.5 * 2e-5 * 0.1 / 12f64.sqrt()).abs() < 1e-12,
            "{target}"
        );
        // A plan's target above the floor stands.
        assert_eq!(reference.target_std_v(now, 1e-6), 1e-6);
        // A channel that does not move with temperature: no floor.
        assert_eq!(reference.target_std_v([0.1006, 0.2, 0.3004], 2e-7), 2e-7);
    }
}
