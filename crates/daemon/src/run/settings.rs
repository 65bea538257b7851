//! The run engine's settings, taken from the configuration: how the stand is driven, how a
//! stop is measured, and how faults are waited out.

use std::time::Duration;

/// How the platform gets to an angle: the configuration's `[stand] kind`.
pub use crate::config::StandKind;

use crate::config::Config;

/// Everything the engine needs to take and check stops.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineSettings {
    /// Manual or motorised.
    pub stand: StandKind,
    /// How close the encoder must read to the target, degrees.
    pub angle_tolerance_deg: f64,
    /// How long the shaft must stay still before a stop is measured.
    pub stillness_window: Duration,
    /// How much it may move in that window (and during a measurement), degrees.
    pub stillness_tolerance_deg: f64,
    /// How often the encoder is read while waiting for the operator, and within the stillness
    /// window.
    pub poll_interval: Duration,
    /// How often it is read in the first seconds after a turn prompt (a quick operator).
    pub arrival_poll: Duration,
    /// Settling time after the shaft is in place.
    pub settle: Duration,
    /// Samples averaged per stop (fixed settling), and the readings of one block (adaptive).
    pub samples_per_stop: usize,
    /// Settling judged from the readings (`[plan] settling = "adaptive"`); `None`: a fixed
    /// settle time.
    pub adaptive: Option<AdaptiveSettling>,
    /// Largest sample std of a channel before the stop is measured again, volts.
    pub max_std_v: f64,
    /// The pass check's threshold in a stop's own standard errors (`[plan] pass_check_z`;
    /// 0: off).
    pub pass_check_z: f64,
    /// How long a stop the pass check named waits for the operator's word before it is
    /// measured again by the engine (`[plan] remeasure_wait_s`).
    pub remeasure_wait: Duration,
    /// How many times a stop is measured again before that is a fault.
    pub max_remeasure: u32,
    /// First back-off of a reconnect.
    pub backoff_initial: Duration,
    /// Longest back-off.
    pub backoff_max: Duration,
    /// How long a run may stay suspended before it fails.
    pub suspend_limit: Duration,
    /// Local gravity, m/s^2.
    pub g_mps2: f64,
    /// The gravity check's tilt of the block (its Y axis away from the shaft), degrees.
    pub check_beta_deg: f64,
    /// Temperature runs: soak criteria, models and the chamber's set-point range (`None`
    /// without a chamber).
    pub thermal: Option<ThermalSettings>,
    /// The bench's tolerances, for every result's type B uncertainty.
    pub tolerances: trical_solver::uncertainty::BenchTolerances,
    /// What a stop takes besides turning the head or moving the stage (settle, stillness,
    /// integration), plus an allowance for the turn, seconds: for duration estimates.
    pub stop_estimate_s: f64,
    /// The data directory, whose disk the engine watches as the run goes on.
    pub data_dir: std::path::PathBuf,
    /// Below this many free bytes on the data disk, a running run warns (`[storage]
    /// low_space_warning_mb`).
    pub low_space_warning_bytes: u64,
    /// Wall seconds per second of the bench's own time: 1 on a real bench, the simulated
    /// bench's `time_scale` on it. The engine times everything by the wall clock; the
    /// durations its event texts state are the bench's ([`EngineSettings::bench_s`]).
    pub bench_time_scale: f64,
}

/// Adaptive settling: `settle` is the minimum, then readings until the approach is judged
/// settled (at most `limit` after the move), then averaging to the criteria's target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSettling {
    /// What a settled stop must satisfy.
    pub criteria: trical_solver::settling::SettlingCriteria,
    /// The longest a stop may take to settle.
    pub limit: Duration,
}

/// The transient a recorded mean may carry, as a fraction of its standard error: the tenth the
/// coefficients' accuracy needs, compared with an upper bound (three standard uncertainties
/// over every time constant the readings allow) at the start of the averaging, where the
/// transient is largest; the benchmark measures what is really left (under 0.05).
pub const ALLOWED_TRANSIENT_FRACTION: f64 = 0.1;

/// How temperature runs are controlled and modelled.
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalSettings {
    /// When a soak is complete.
    pub soak: crate::run::soak::SoakSettings,
    /// How the temperature models are fitted.
    pub models: trical_solver::thermal::ThermalOptions,
    /// The set points the chamber accepts, C.
    pub set_point_range_c: (f64, f64),
    /// The chamber's ramp, C per second (for estimates).
    pub ramp_c_per_s: f64,
    /// The chamber also reads the block's temperature (soaks wait for it too).
    pub block_sensor: bool,
    /// Soak acceleration and its limits, when on (`[thermal] overdrive`).
    pub overdrive: Option<crate::run::overdrive::Limits>,
    /// A stop's averaging target no finer than its temperature's noise (`[thermal]
    /// temperature_floor`, with the joint fit; see `crate::run::engine`'s `floor.rs`).
    pub temperature_floor: bool,
}

impl EngineSettings {
    /// `wall_s` wall seconds in the bench's own seconds (simulated seconds on a simulated
    /// bench), as event texts state durations.
    pub fn bench_s(&self, wall_s: f64) -> f64 {
        wall_s / self.bench_time_scale
    }

    /// The estimated duration of `sequence`, seconds: every stop's estimate, and at every set
    /// point change (and remount) of a sweep a ramp from the previous temperature (the first
    /// from `start_c`) and the minimum soak.
    pub fn estimate_s(
        &self,
        sequence: &[trical_solver::sweep::SweepStop],
        set_points_c: &[f64],
        start_c: f64,
    ) -> f64 {
        let stops = sequence.len() as f64 * self.stop_estimate_s;
        let Some(thermal) = &self.thermal else {
            return stops;
        };
        if set_points_c.is_empty() {
            return stops;
        }
        let mut soaks = 0.0;
        let mut at_c = start_c;
        let mut previous: Option<(usize, trical_solver::Mounting)> = None;
        for s in sequence {
            let key = (s.set_point, s.stop.mounting);
            if previous != Some(key) {
                let target = set_points_c[s.set_point];
                soaks +=
                    (target - at_c).abs() / thermal.ramp_c_per_s + thermal.soak.min.as_secs_f64();
                at_c = target;
                previous = Some(key);
            }
        }
        stops + soaks
    }
}

/// How often the encoder is read while waiting for the operator's turn and for stillness.
const ENCODER_POLL: std::time::Duration = std::time::Duration::from_millis(5);

/// How often it is read just after a turn prompt, when a quick operator may already be done:
/// the time from the head arriving to the engine seeing it is part of every stop.
const ARRIVAL_POLL: std::time::Duration = std::time::Duration::from_millis(1);

/// The engine's settings from the configuration.
pub fn engine_settings(config: &Config) -> EngineSettings {
    EngineSettings {
        stand: config.stand.kind,
        angle_tolerance_deg: config.stand.angle_tolerance_deg(),
        stillness_window: config.stand.stillness_window(),
        stillness_tolerance_deg: config.stand.stillness_tolerance_deg(),
        poll_interval: ENCODER_POLL,
        arrival_poll: ARRIVAL_POLL,
        settle: config.plan.settle(),
        samples_per_stop: config.instruments.samples_per_stop as usize,
        adaptive: (config.plan.settling == crate::config::SettlingMode::Adaptive).then(|| {
            AdaptiveSettling {
                criteria: trical_solver::settling::SettlingCriteria {
                    target_std_v: config.plan.target_std_v,
                    allowed_fraction: ALLOWED_TRANSIENT_FRACTION,
                    min_samples: config.instruments.samples_per_stop as usize,
                    max_samples: config.plan.max_samples_per_stop as usize,
                    tau_max_s: config.plan.settle_tau_max_s,
                },
                limit: Duration::from_secs_f64(config.plan.settle_limit_s),
            }
        }),
        max_std_v: config.plan.max_std_v,
        pass_check_z: config.plan.pass_check_z,
        remeasure_wait: Duration::try_from_secs_f64(config.plan.remeasure_wait_s)
            .unwrap_or(Duration::MAX),
        max_remeasure: config.plan.max_remeasure,
        backoff_initial: config.faults.backoff(0),
        backoff_max: std::time::Duration::from_secs_f64(config.faults.backoff_max_s),
        suspend_limit: config.faults.suspend_limit(),
        g_mps2: config.g_mps2(),
        check_beta_deg: config.plan.check_beta_deg,
        thermal: config
            .instruments
            .chamber
            .as_ref()
            .map(|chamber| thermal_settings(&config.thermal, chamber)),
        tolerances: config
            .uncertainty
            .tolerances(config.instruments.scanner.is_some()),
        stop_estimate_s: stop_estimate_s(config),
        data_dir: config.storage.data_dir.clone(),
        low_space_warning_bytes: (config.storage.low_space_warning_mb * 1e6) as u64,
        bench_time_scale: config
            .sim
            .as_ref()
            .map_or(1.0, |sim| sim.bench.time_scale)
            .max(f64::MIN_POSITIVE),
    }
}

/// The soak and model settings of `[thermal]` for `chamber`.
fn thermal_settings(
    thermal: &crate::config::ThermalConfig,
    chamber: &crate::config::ChamberConfig,
) -> ThermalSettings {
    let secs = std::time::Duration::from_secs_f64;
    ThermalSettings {
        soak: crate::run::soak::SoakSettings {
            band_c: thermal.soak_band_c,
            block_band_c: thermal.block_band_c,
            min: secs(thermal.soak_min_s),
            limit: secs(thermal.soak_limit_s),
            poll: secs(thermal.poll_s),
            max_stop_change_c: (thermal.soak == crate::config::SoakCriterion::Rate)
                .then_some(thermal.max_stop_change_c),
        },
        models: trical_solver::thermal::ThermalOptions {
            reference_c: thermal.reference_c,
            max_degree: thermal.max_degree,
            temperature_resolution_c: thermal.temperature_resolution_c,
            fit: thermal.fit,
            sensor_lag_s: thermal.sensor_lag_s,
            ..Default::default()
        },
        set_point_range_c: chamber.set_point_range_c(),
        ramp_c_per_s: thermal.ramp_c_per_min / 60.0,
        block_sensor: chamber.has_block_sensor(),
        temperature_floor: thermal.temperature_floor
            && thermal.fit == trical_solver::thermal::SweepFit::Joint,
        overdrive: thermal.overdrive.then(|| {
            let (lo, hi) = chamber.set_point_range_c();
            crate::run::overdrive::Limits {
                max_overshoot_c: thermal.max_overshoot_c,
                min_c: thermal.block_min_c.map_or(lo, |b| b.max(lo)),
                max_c: thermal.block_max_c.map_or(hi, |b| b.min(hi)),
            }
        }),
    }
}

/// A stop's settle time, stillness window and integration (50 Hz line cycles), plus an
/// allowance for the turn: 5 s for an operator, 3 s for the stage.
fn stop_estimate_s(config: &Config) -> f64 {
    let integration = config.instruments.samples_per_stop as f64 * config.instruments.nplc / 50.0;
    let turn = match config.stand.kind {
        StandKind::Manual => 5.0,
        StandKind::Motorised => 3.0,
    };
    config.plan.settle_s + config.stand.stillness_window_s + integration + turn
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_texts_state_the_benchs_own_seconds() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let simulated = Config::load(&root.join("sim.toml")).unwrap();
        let scale = simulated.sim.as_ref().unwrap().bench.time_scale;
        let settings = engine_settings(&simulated);
        assert_eq!(settings.bench_time_scale, scale);
        // 1.5 wall seconds at the shipped 0.003 are 500 simulated seconds.
        assert!((settings.bench_s(1.5) - 1.5 / scale).abs() < 1e-9);
        // A real bench (no [sim]): wall seconds are its own.
        let mut real = simulated;
        real.sim = None;
        assert_eq!(engine_settings(&real).bench_s(1.5), 1.5);
    }
}
