//! From a loaded configuration to running parts: the simulated bench when `[sim]` asks for one,
//! the instruments' actors (ports resolved, `sim:<role>` to the simulated bench's stable links),
//! the engine's settings and the API tokens.

use std::sync::Arc;

use trical_instruments::{
    AngleReadout, AsciiChamber, Chamber, Dmm34401a, NdReadout, RotaryStage, Scanner34970a, Smc100,
    Voltmeter, WatlowF4,
};
use trical_sim::{RunningBench, SimBench};

use crate::actor::Actor;
use crate::auth::{Role, Tokens};
use crate::config::{Config, PortRef, TokenRole, VoltmeterMode};
use crate::hardware::{Hardware, Voltmeters};
use crate::settings::{EngineSettings, StandKind};

/// How often the encoder is read while waiting for the operator's turn and for stillness.
const ENCODER_POLL: std::time::Duration = std::time::Duration::from_millis(5);

/// How often it is read just after a turn prompt, when a quick operator may already be done:
/// the time from the head arriving to the engine seeing it is part of every stop.
const ARRIVAL_POLL: std::time::Duration = std::time::Duration::from_millis(1);

/// A port that cannot be resolved (a `sim:` port without a simulated bench).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct WiringError(pub String);

/// Starts the simulated bench of `[sim]`, with stable links under the data directory.
pub fn start_sim(config: &Config) -> Result<Option<Arc<RunningBench>>, WiringError> {
    let Some(sim) = &config.sim else {
        return Ok(None);
    };
    let mut bench_config = sim.bench.clone();
    if bench_config.links_dir.is_none() {
        bench_config.links_dir = Some(config.storage.data_dir.join("sim-ports"));
    }
    SimBench::start(bench_config)
        .map(|b| Some(Arc::new(b)))
        .map_err(|e| WiringError(format!("cannot start the simulated bench of [sim]: {e}")))
}

fn resolve(port: &PortRef, sim: Option<&RunningBench>) -> Result<String, WiringError> {
    match port {
        PortRef::Device(path) => Ok(path.clone()),
        PortRef::Sim(role) => sim.and_then(|b| b.port(*role)).ok_or_else(|| {
            WiringError(format!(
                "port sim:{} needs a simulated bench with that instrument",
                role.name()
            ))
        }),
    }
}

/// The instruments' actors. Drivers are opened on first use, so an unplugged instrument shows
/// as disconnected rather than stopping the daemon.
pub fn hardware(config: &Config, sim: Option<&RunningBench>) -> Result<Hardware, WiringError> {
    let instruments = &config.instruments;
    let voltmeters = match instruments.voltmeter_mode {
        VoltmeterMode::ThreeDmm => {
            let dmms = instruments.dmms().ok_or_else(|| {
                WiringError("three-dmm mode needs [instruments.dmm_x], dmm_y and dmm_z".into())
            })?;
            let names = ["dmm_x", "dmm_y", "dmm_z"];
            let mut actors = Vec::new();
            for (dmm, name) in dmms.iter().zip(names) {
                let path = resolve(&dmm.port, sim)?;
                let settings = dmm.settings.clone();
                let mut options = dmm.options.clone();
                options.nplc = instruments.nplc;
                options.samples = instruments.samples_per_stop;
                let open_path = path.clone();
                actors.push(Actor::spawn(
                    name,
                    "dmm-34401a",
                    &path,
                    Box::new(move || {
                        Dmm34401a::open(&open_path, settings.clone(), options.clone())
                            .map(|d| Box::new(d) as Box<dyn Voltmeter>)
                    }),
                ));
            }
            let [x, y, z]: [Actor<Box<dyn Voltmeter>>; 3] = actors
                .try_into()
                .map_err(|_| WiringError("three voltmeters expected".into()))?;
            Voltmeters::Three(Box::new([x, y, z]))
        }
        VoltmeterMode::Scanner => {
            let scanner = instruments
                .scanner
                .as_ref()
                .ok_or_else(|| WiringError("scanner mode needs [instruments.scanner]".into()))?;
            let path = resolve(&scanner.port, sim)?;
            let (settings, options, open_path) = (
                scanner.settings.clone(),
                scanner.options.clone(),
                path.clone(),
            );
            Voltmeters::Scanner(Actor::spawn(
                "scanner",
                "scanner-34970a",
                &path,
                Box::new(move || {
                    Scanner34970a::open(&open_path, settings.clone(), options.clone())
                        .map(|d| Box::new(d) as Box<dyn Voltmeter>)
                }),
            ))
        }
    };
    let readout = &instruments.readout;
    let path = resolve(&readout.port, sim)?;
    let mut options = readout.options.clone();
    options.style = readout.style;
    let readout_kind = match readout.style {
        trical_instruments::NdStyle::Nd28x => "readout-nd28x",
        trical_instruments::NdStyle::Nd1100 => "readout-nd1100",
    };
    let (settings, open_path) = (readout.settings.clone(), path.clone());
    let readout = Actor::spawn(
        "readout",
        readout_kind,
        &path,
        Box::new(move || {
            NdReadout::open(&open_path, settings.clone(), options.clone())
                .map(|d| Box::new(d) as Box<dyn AngleReadout>)
        }),
    );
    let stage = match (&instruments.stage, config.stand.kind) {
        (Some(stage), StandKind::Motorised) => {
            let path = resolve(&stage.port, sim)?;
            let (settings, options, open_path) =
                (stage.settings.clone(), stage.options.clone(), path.clone());
            Some(Actor::spawn(
                "stage",
                "stage-smc100",
                &path,
                Box::new(move || {
                    Smc100::open(&open_path, settings.clone(), options.clone())
                        .map(|d| Box::new(d) as Box<dyn RotaryStage>)
                }),
            ))
        }
        _ => None,
    };
    let chamber = match &instruments.chamber {
        Some(chamber) => Some(chamber_actor(chamber, sim)?),
        None => None,
    };
    Ok(Hardware {
        voltmeters,
        readout,
        stage,
        chamber,
        last_chamber: Default::default(),
    })
}

/// The thermal chamber's actor, with the configured protocol.
fn chamber_actor(
    chamber: &crate::config::ChamberConfig,
    sim: Option<&RunningBench>,
) -> Result<Actor<Box<dyn Chamber>>, WiringError> {
    use crate::config::ChamberDriver;
    let path = resolve(&chamber.port, sim)?;
    let (settings, driver, open_path) = (
        chamber.settings.clone(),
        chamber.driver.clone(),
        path.clone(),
    );
    let kind = match driver {
        ChamberDriver::WatlowF4(_) => "chamber-watlow-f4",
        ChamberDriver::Ascii(_) => "chamber-ascii",
    };
    Ok(Actor::spawn(
        "chamber",
        kind,
        &path,
        Box::new(move || match &driver {
            ChamberDriver::WatlowF4(options) => {
                WatlowF4::open(&open_path, settings.clone(), options.clone())
                    .map(|d| Box::new(d) as Box<dyn Chamber>)
            }
            ChamberDriver::Ascii(options) => {
                AsciiChamber::open(&open_path, settings.clone(), options.clone())
                    .map(|d| Box::new(d) as Box<dyn Chamber>)
            }
        }),
    ))
}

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
        max_std_v: config.plan.max_std_v,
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
    }
}

/// The soak and model settings of `[thermal]` for `chamber`.
fn thermal_settings(
    thermal: &crate::config::ThermalConfig,
    chamber: &crate::config::ChamberConfig,
) -> crate::settings::ThermalSettings {
    let secs = std::time::Duration::from_secs_f64;
    crate::settings::ThermalSettings {
        soak: crate::soak::SoakSettings {
            band_c: thermal.soak_band_c,
            block_band_c: thermal.block_band_c,
            min: secs(thermal.soak_min_s),
            limit: secs(thermal.soak_limit_s),
            poll: secs(thermal.poll_s),
        },
        models: trical_solver::thermal::ThermalOptions {
            reference_c: thermal.reference_c,
            max_degree: thermal.max_degree,
            temperature_resolution_c: thermal.temperature_resolution_c,
            ..Default::default()
        },
        set_point_range_c: chamber.set_point_range_c(),
        ramp_c_per_s: thermal.ramp_c_per_min / 60.0,
        block_sensor: chamber.has_block_sensor(),
        overdrive: thermal.overdrive.then(|| {
            let (lo, hi) = chamber.set_point_range_c();
            crate::overdrive::Limits {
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

/// The API tokens from the configuration.
pub fn tokens(config: &Config) -> Tokens {
    Tokens::new(
        config
            .server
            .tokens
            .iter()
            .map(|t| {
                let role = match t.role {
                    TokenRole::Operator => Role::Operator,
                    TokenRole::Viewer => Role::Viewer,
                };
                (t.secret().to_string(), role)
            })
            .collect(),
    )
}
