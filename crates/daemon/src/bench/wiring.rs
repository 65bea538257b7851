//! From a loaded configuration to running parts: the simulated bench when `[sim]` asks for one,
//! and the instruments' actors (ports resolved, `sim:<role>` to the simulated bench's stable links),
//! ready to be opened.

use std::sync::Arc;

use trical_instruments::{
    AngleReadout, AsciiChamber, Chamber, Dmm34401a, Dmm34465a, Dmm3458a, NdReadout, RotaryStage,
    Scanner34970a, Smc100, Voltmeter, WatlowF4,
};
use trical_sim::{RunningBench, SimBench};

use crate::bench::actor::Actor;
use crate::bench::hardware::{Hardware, Voltmeters};
use crate::config::StandKind;
use crate::config::{Config, DmmDriver, PortRef, VoltmeterMode};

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
                let mut settings = dmm.settings.clone();
                if let Some(adapter) = &dmm.gpib_adapter {
                    settings.gpib_adapter = Some(adapter.with_path(&resolve(&adapter.port, sim)?));
                }
                let driver = dmm
                    .driver
                    .with_integration(instruments.nplc, instruments.samples_per_stop);
                let shown = trical_instruments::connect::shown_name_of(&path, &settings);
                let open_path = path.clone();
                actors.push(Actor::spawn(
                    name,
                    driver.kind().name(),
                    &shown,
                    Box::new(move || open_dmm(&open_path, &settings, &driver)),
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

/// Opens a voltmeter with its driver.
fn open_dmm(
    path: &str,
    settings: &trical_instruments::PortSettings,
    driver: &DmmDriver,
) -> Result<Box<dyn Voltmeter>, trical_instruments::Error> {
    Ok(match driver {
        DmmDriver::Dmm34401a(options) => {
            Box::new(Dmm34401a::open(path, settings.clone(), options.clone())?)
        }
        DmmDriver::Dmm34465a(options) => {
            Box::new(Dmm34465a::open(path, settings.clone(), options.clone())?)
        }
        DmmDriver::Dmm3458a(options) => {
            Box::new(Dmm3458a::open(path, settings.clone(), options.clone())?)
        }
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
