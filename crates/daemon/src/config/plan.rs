//! `[plan]`, `[faults]`, `[thermal]`, `[uncertainty]` and `[notify]`: how runs go.

use super::error::ConfigError;
use super::prelude::*;
use super::source::Source;

/// The event kinds a hook can be given, as `[notify] events` names them.
pub const EVENT_KINDS: [&str; 8] = [
    "needs_operator",
    "fault",
    "warning",
    "suspended",
    "resumed",
    "completed",
    "failed",
    "aborted",
];

/// How a stop decides it has settled (`[plan] settling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SettlingMode {
    /// Wait `settle_s`, then average `samples_per_stop` readings.
    #[default]
    Fixed,
    /// Read from the end of the move until the approach is judged settled
    /// (`trical_solver::settling`, `settle_s` the minimum, `settle_limit_s` the limit), then
    /// average until the standard error reaches `target_std_v`.
    Adaptive,
}

/// `[plan]`: the defaults of a run's plan and of its stop checks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanDefaults {
    /// Mountings, in order. Default `["M1", "M2"]`.
    pub mountings: Vec<Mounting>,
    /// Passes per mounting. Default 3.
    pub passes: u32,
    /// Wait after an angle is reached before measuring, seconds; with adaptive settling the
    /// minimum before readings count (the fixture's ringing). Default 2.
    pub settle_s: f64,
    /// `fixed` or `adaptive`. Default fixed.
    pub settling: SettlingMode,
    /// Adaptive: the standard error each channel's mean is to reach, volts. Default 2e-7.
    pub target_std_v: f64,
    /// Adaptive: the longest a stop may take to settle before it is measured again (and the
    /// second time recorded as not settled, a deviation), seconds. Default 300.
    pub settle_limit_s: f64,
    /// Adaptive: the most readings a mean averages. Default 5000.
    pub max_samples_per_stop: u32,
    /// Adaptive: the slowest time constant the block's approach is credited with, seconds (a
    /// channel that shows no transient waits until even one this slow would have decayed,
    /// about 4.5 times it). Default 60.
    pub settle_tau_max_s: f64,
    /// A stop whose sample standard deviation (any channel) exceeds this is measured again,
    /// volts. Default 5e-5.
    pub max_std_v: f64,
    /// How many times a stop may be measured again before it is a fault. Default 3.
    pub max_remeasure: u32,
    /// After each pass, a stop whose residual from its pass's fit exceeds this many of its
    /// own standard errors is named in a warning while the block is still mounted
    /// (`trical_solver::pass_check`); 0: no check. Default 10.
    pub pass_check_z: f64,
    /// How long the operator is asked whether a stop the pass check named is measured again
    /// (Accept) or kept (Cancel, with a reason) before the engine measures it again by itself
    /// (an unattended run; once per pass), seconds; 0: at once, without asking. Default 600.
    pub remeasure_wait_s: f64,
    /// Tilt of the block in the check attitude, degrees. Default 30.
    pub check_beta_deg: f64,
    /// Number of check angles of a check run. Default 4.
    pub check_angles: u32,
    /// The model of the coefficients when StartRun names none: `linear`, `second-order` or
    /// `auto`. Default linear.
    pub model: trical_solver::ModelKind,
}

impl Default for PlanDefaults {
    fn default() -> Self {
        PlanDefaults {
            mountings: vec![Mounting::M1, Mounting::M2],
            passes: 3,
            settle_s: 2.0,
            settling: SettlingMode::Fixed,
            target_std_v: 2e-7,
            settle_limit_s: 300.0,
            max_samples_per_stop: 5000,
            settle_tau_max_s: 60.0,
            max_std_v: 5e-5,
            max_remeasure: 3,
            pass_check_z: 10.0,
            remeasure_wait_s: 600.0,
            check_beta_deg: 30.0,
            check_angles: 4,
            model: trical_solver::ModelKind::Linear,
        }
    }
}

impl PlanDefaults {
    /// The eight-point plan with these mountings and passes, named `standard` (M1, M2,
    /// 3 passes), `extended` (M1, M2, M3, 3 passes) or `custom`.
    pub fn test_plan(&self) -> TestPlan {
        let name = match (self.mountings.as_slice(), self.passes) {
            ([Mounting::M1, Mounting::M2], 3) => "standard",
            ([Mounting::M1, Mounting::M2, Mounting::M3], 3) => "extended",
            _ => "custom",
        };
        TestPlan::eight_point(name, &self.mountings, self.passes)
    }

    /// [`PlanDefaults::settle_s`] as a duration.
    pub fn settle(&self) -> Duration {
        Duration::from_secs_f64(self.settle_s)
    }

    /// The platform angles of a check run, degrees.
    pub fn check_angles_deg(&self) -> Vec<f64> {
        trical_solver::plan::check_angles_deg(self.check_angles)
    }
}

/// `[faults]`: how instrument faults are retried and waited out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultsConfig {
    /// Retries of a failed request before the instrument counts as faulty. Default 3.
    pub retries: u32,
    /// First wait between reconnect attempts, seconds. Default 0.5.
    pub backoff_initial_s: f64,
    /// Longest wait between reconnect attempts (the wait doubles up to it), seconds.
    /// Default 10.
    pub backoff_max_s: f64,
    /// How long a run may stay SUSPENDED before it FAILS, seconds. Default 1800 (30 min).
    pub suspend_limit_s: f64,
}

impl Default for FaultsConfig {
    fn default() -> Self {
        FaultsConfig {
            retries: 3,
            backoff_initial_s: 0.5,
            backoff_max_s: 10.0,
            suspend_limit_s: 1800.0,
        }
    }
}

impl FaultsConfig {
    /// The wait before reconnect attempt `attempt` (0-based): the initial back-off doubled
    /// per attempt, capped at the maximum.
    pub fn backoff(&self, attempt: u32) -> Duration {
        let factor = 2f64.powi(attempt.min(62) as i32);
        Duration::from_secs_f64((self.backoff_initial_s * factor).min(self.backoff_max_s))
    }

    /// [`FaultsConfig::suspend_limit_s`] as a duration.
    pub fn suspend_limit(&self) -> Duration {
        Duration::from_secs_f64(self.suspend_limit_s)
    }
}

/// `[thermal]`: soak control and temperature models of temperature runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThermalConfig {
    /// Soaked when the chamber reads within this of the set point, degrees C. Default 0.5.
    pub soak_band_c: f64,
    /// ... and the block (with a block sensor) within this of the set point. Default 1.0.
    pub block_band_c: f64,
    /// ... continuously for this long, seconds. Default 900.
    pub soak_min_s: f64,
    /// A soak not reached within this fails the run, seconds. Default 14400 (4 h).
    pub soak_limit_s: f64,
    /// How often the chamber is read while soaking, seconds. Default 10.
    pub poll_s: f64,
    /// The chamber's ramp, for the duration estimate only, degrees C per minute. Default 1.
    pub ramp_c_per_min: f64,
    /// `T_ref` of the temperature models, degrees C. Default 20.
    pub reference_c: f64,
    /// Highest degree of the temperature models, 1 to 3. Default 3.
    pub max_degree: usize,
    /// The resolution of the block's temperature readings, degrees C: a point's temperature
    /// is uncertain by at least `r / sqrt(12)`, which the temperature models carry (see
    /// `trical_solver::thermal::point_temperature`). Default 0.1 (a controller that reads to
    /// a tenth of a degree, the Watlow F4's one decimal place).
    pub temperature_resolution_c: f64,
    /// Soak acceleration: command the chamber beyond a new set point for a time computed from
    /// the chamber and block time constants learned from the run's own soaks, so that the
    /// block reaches the band sooner (see `crate::run::overdrive`). Default false.
    pub overdrive: bool,
    /// How far beyond the set point the overdrive may command, degrees C. Default 10.
    pub max_overshoot_c: f64,
    /// The coldest the block may be taken (the overdrive never commands below it), degrees C.
    /// Default: the chamber's own range only.
    pub block_min_c: Option<f64>,
    /// The warmest the block may be taken, degrees C. Default: the chamber's range only.
    pub block_max_c: Option<f64>,
    /// How a sweep's stops enter the temperature models: `"joint"` (default: each stop at its
    /// own block temperature) or `"per-set-point"` (each set point's stops at their mean).
    pub fit: trical_solver::thermal::SweepFit,
    /// When a soak is over: `"band"` (default: air and block within their bands of the set
    /// point for `soak_min_s`) or `"rate"` (once the air is in its band and the block's
    /// temperature changes by less than `max_stop_change_c` within one stop; with `fit =
    /// "joint"`, see `crate::run::soak`).
    pub soak: SoakCriterion,
    /// With `soak = "rate"`: the most the block may change within one stop, degrees C.
    /// Default 0.1 (one count of the controller's 0.1 C).
    pub max_stop_change_c: f64,
    /// With adaptive settling and `fit = "joint"`: average each stop of a temperature run only
    /// down to the noise its temperature already carries, `|dU/dT| r / sqrt(12)` (the
    /// channel's sensitivity from the same stop at an earlier set point, the sensor's
    /// resolution `r`), where `[plan] target_std_v` is smaller; the transient is judged against
    /// that target too. Default false.
    pub temperature_floor: bool,
    /// How long the block's sensing elements lag behind its temperature sensor, seconds (the
    /// readings' time stamps' clock): while the block moves, a component `|dT/dt| lag /
    /// sqrt(3)` of each stop's temperature (see
    /// `trical_solver::thermal_referral::StopTemperatureBudget::lag_c`). Default 0 (the sensor
    /// reads the elements' temperature); a sensor in a pocket of the block's case: its
    /// measured time constant.
    pub sensor_lag_s: f64,
}

/// When a soak is over (`[thermal] soak`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SoakCriterion {
    /// Air and block within their bands for the minimum time.
    #[default]
    Band,
    /// The block's rate of change: its change within one stop below `max_stop_change_c`.
    Rate,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            soak_band_c: 0.5,
            block_band_c: 1.0,
            soak_min_s: 900.0,
            soak_limit_s: 14_400.0,
            poll_s: 10.0,
            ramp_c_per_min: 1.0,
            reference_c: 20.0,
            max_degree: 3,
            temperature_resolution_c: 0.1,
            overdrive: false,
            max_overshoot_c: 10.0,
            block_min_c: None,
            block_max_c: None,
            fit: trical_solver::thermal::SweepFit::Joint,
            soak: SoakCriterion::Band,
            max_stop_change_c: 0.1,
            temperature_floor: false,
            sensor_lag_s: 0.0,
        }
    }
}

/// `[uncertainty]`: the bench's tolerances behind every result's type B uncertainty (the
/// solver's flat form, shared with `trical solve --tolerances`).
pub type UncertaintyConfig = trical_solver::uncertainty::TolerancesConfig;

/// `[notify]`: a command run (the event as JSON on stdin) when a run needs the operator,
/// faults, suspends, resumes, completes, fails or is aborted. Its failures are logged, never
/// fatal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NotifyConfig {
    /// The program and its arguments (no shell); empty: no notifications.
    pub command: Vec<String>,
    /// Which events (see [`crate::config::EVENT_KINDS`]); empty: all of them.
    pub events: Vec<String>,
    /// How long the command may run before it is killed, seconds. Default 10.
    pub timeout_s: f64,
}

impl Default for NotifyConfig {
    fn default() -> Self {
        NotifyConfig {
            command: Vec::new(),
            events: Vec::new(),
            timeout_s: 10.0,
        }
    }
}

pub(super) fn check_plan(src: &Source<'_>, plan: &PlanDefaults) -> Result<(), ConfigError> {
    if plan.mountings.is_empty() {
        return Err(src.invalid("plan.mountings", "[plan] mountings is empty".into()));
    }
    for (i, m) in plan.mountings.iter().enumerate() {
        if plan.mountings[..i].contains(m) {
            return Err(src.invalid(
                "plan.mountings",
                format!("[plan] mountings lists {} twice", m.name()),
            ));
        }
    }
    if !(1..=100).contains(&plan.passes) {
        return Err(src.invalid(
            "plan.passes",
            format!("[plan] passes must be 1..=100, got {}", plan.passes),
        ));
    }
    if let Err(e) = plan.test_plan().validate() {
        return Err(src.invalid(
            "plan.mountings",
            format!(
                "[plan] mountings = [{}]: {e}",
                plan.mountings
                    .iter()
                    .map(|m| format!("\"{}\"", m.name()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    src.non_negative("plan", "settle_s", plan.settle_s)?;
    src.positive("plan", "target_std_v", plan.target_std_v)?;
    src.positive("plan", "settle_limit_s", plan.settle_limit_s)?;
    src.positive("plan", "settle_tau_max_s", plan.settle_tau_max_s)?;
    if plan.settle_limit_s <= plan.settle_s {
        return Err(src.invalid(
            "plan.settle_limit_s",
            format!(
                "[plan] settle_limit_s ({} s) must exceed settle_s ({} s)",
                plan.settle_limit_s, plan.settle_s
            ),
        ));
    }
    if plan.max_samples_per_stop == 0 {
        return Err(src.invalid(
            "plan.max_samples_per_stop",
            "[plan] max_samples_per_stop must be at least 1".to_string(),
        ));
    }
    src.positive("plan", "max_std_v", plan.max_std_v)?;
    src.non_negative("plan", "pass_check_z", plan.pass_check_z)?;
    src.non_negative("plan", "remeasure_wait_s", plan.remeasure_wait_s)?;
    if !(plan.check_beta_deg.is_finite() && plan.check_beta_deg > 0.0 && plan.check_beta_deg < 90.0)
    {
        return Err(src.invalid(
            "plan.check_beta_deg",
            format!(
                "[plan] check_beta_deg must be in (0, 90) degrees, got {}",
                plan.check_beta_deg
            ),
        ));
    }
    if !(1..=360).contains(&plan.check_angles) {
        return Err(src.invalid(
            "plan.check_angles",
            format!(
                "[plan] check_angles must be 1..=360, got {}",
                plan.check_angles
            ),
        ));
    }
    Ok(())
}

pub(super) fn check_faults(src: &Source<'_>, faults: &FaultsConfig) -> Result<(), ConfigError> {
    if faults.retries > 1000 {
        return Err(src.invalid(
            "faults.retries",
            format!(
                "[faults] retries must be at most 1000, got {}",
                faults.retries
            ),
        ));
    }
    src.positive("faults", "backoff_initial_s", faults.backoff_initial_s)?;
    src.positive("faults", "backoff_max_s", faults.backoff_max_s)?;
    if faults.backoff_max_s < faults.backoff_initial_s {
        return Err(src.invalid(
            "faults.backoff_max_s",
            format!(
                "[faults] backoff_max_s ({}) is less than backoff_initial_s ({})",
                faults.backoff_max_s, faults.backoff_initial_s
            ),
        ));
    }
    src.positive("faults", "suspend_limit_s", faults.suspend_limit_s)
}

pub(super) fn check_thermal(src: &Source<'_>, t: &ThermalConfig) -> Result<(), ConfigError> {
    for (name, value, allow_zero) in [
        ("soak_band_c", t.soak_band_c, false),
        ("block_band_c", t.block_band_c, false),
        ("soak_min_s", t.soak_min_s, true),
        ("soak_limit_s", t.soak_limit_s, false),
        ("poll_s", t.poll_s, false),
        ("ramp_c_per_min", t.ramp_c_per_min, false),
        ("max_stop_change_c", t.max_stop_change_c, false),
        ("sensor_lag_s", t.sensor_lag_s, true),
    ] {
        if !(value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0))) {
            return Err(src.invalid(
                &format!("thermal.{name}"),
                format!("[thermal] {name} = {value} must be a positive number"),
            ));
        }
    }
    if t.soak == SoakCriterion::Rate && t.fit == trical_solver::thermal::SweepFit::PerSetPoint {
        return Err(src.invalid(
            "thermal.soak",
            "[thermal] soak = \"rate\" measures while the block still moves, which only fit = \
             \"joint\" models (each stop at its own temperature); with fit = \"per-set-point\" \
             use soak = \"band\""
                .into(),
        ));
    }
    if t.temperature_floor && t.fit == trical_solver::thermal::SweepFit::PerSetPoint {
        return Err(src.invalid(
            "thermal.temperature_floor",
            "[thermal] temperature_floor = true leaves each stop's temperature noise in its \
             voltages, which only fit = \"joint\" carries; with fit = \"per-set-point\" leave \
             it false"
                .into(),
        ));
    }
    if t.soak_limit_s < t.soak_min_s {
        return Err(src.invalid(
            "thermal.soak_limit_s",
            format!(
                "[thermal] soak_limit_s = {} is shorter than soak_min_s = {}",
                t.soak_limit_s, t.soak_min_s
            ),
        ));
    }
    if !t.reference_c.is_finite() {
        return Err(src.invalid(
            "thermal.reference_c",
            "[thermal] reference_c must be a finite temperature".into(),
        ));
    }
    if !(1..=3).contains(&t.max_degree) {
        return Err(src.invalid(
            "thermal.max_degree",
            format!("[thermal] max_degree = {} must be 1, 2 or 3", t.max_degree),
        ));
    }
    if !(t.temperature_resolution_c.is_finite()
        && (0.0..=10.0).contains(&t.temperature_resolution_c))
    {
        return Err(src.invalid(
            "thermal.temperature_resolution_c",
            format!(
                "[thermal] temperature_resolution_c = {} must be a temperature step within \
                 0..10 C (the block sensor's resolution)",
                t.temperature_resolution_c
            ),
        ));
    }
    if !(t.max_overshoot_c.is_finite() && t.max_overshoot_c >= 0.0) {
        return Err(src.invalid(
            "thermal.max_overshoot_c",
            format!(
                "[thermal] max_overshoot_c = {} must be a temperature difference >= 0",
                t.max_overshoot_c
            ),
        ));
    }
    for (name, value) in [
        ("block_min_c", t.block_min_c),
        ("block_max_c", t.block_max_c),
    ] {
        if value.is_some_and(|v| !v.is_finite()) {
            return Err(src.invalid(
                &format!("thermal.{name}"),
                format!("[thermal] {name} must be a finite temperature"),
            ));
        }
    }
    if let (Some(lo), Some(hi)) = (t.block_min_c, t.block_max_c) {
        if lo >= hi {
            return Err(src.invalid(
                "thermal.block_max_c",
                format!("[thermal] block_max_c = {hi} must be above block_min_c = {lo}"),
            ));
        }
    }
    Ok(())
}

pub(super) fn check_uncertainty(
    src: &Source<'_>,
    u: &UncertaintyConfig,
) -> Result<(), ConfigError> {
    u.validate().map_err(|(field, message)| {
        src.invalid(
            &format!("uncertainty.{field}"),
            format!("[uncertainty] {message}"),
        )
    })
}

pub(super) fn check_notify(src: &Source<'_>, notify: &NotifyConfig) -> Result<(), ConfigError> {
    if notify.command.first().is_some_and(|c| c.trim().is_empty()) {
        return Err(src.invalid(
            "notify.command",
            "[notify] command: the program (the first element) is empty".to_string(),
        ));
    }
    for event in &notify.events {
        if !crate::config::EVENT_KINDS.contains(&event.as_str()) {
            return Err(src.invalid(
                "notify.events",
                format!(
                    "[notify] events: unknown event {event:?}: expected some of {}",
                    crate::config::EVENT_KINDS.join(", ")
                ),
            ));
        }
    }
    if !(notify.timeout_s.is_finite() && notify.timeout_s > 0.0) {
        return Err(src.invalid(
            "notify.timeout_s",
            format!(
                "[notify] timeout_s = {} must be a positive number of seconds",
                notify.timeout_s
            ),
        ));
    }
    Ok(())
}
