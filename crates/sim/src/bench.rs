//! The running simulated bench: starts the emulators a [`SimConfig`] asks for, each on its own
//! pseudo-terminal and thread, and is the control interface of tests and of `trical demo`
//! (mounting, head, temperature, chamber, faults, truth). Dropping it stops and joins every
//! thread.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_solver::simulate::BenchErrorMagnitudes;
use trical_solver::{BenchErrors, Coefficients, Mounting};

use crate::chamber::WatlowF4;
use crate::clock::SimClock;
use crate::config::{ReadoutKind, SimConfig, Voltmeters};
use crate::dmm34401a::Dmm34401a;
use crate::error::SimError;
use crate::faults::{Fault, FaultState};
use crate::gpib::PrologixAdapter;
use crate::hp3458a::{GpibDevice, Hp3458a};
use crate::lan::{LanHandle, LanPorts};
use crate::physics::{Attitude, TemperatureModel, TrueBlock};
use crate::ports_file::{ports_to_toml, write_ports_file};
use crate::pty::{Emulator, PortHandle};
use crate::readout::{Display, Readout};
use crate::role::Role;
use crate::scanner34970a::Scanner34970a;
use crate::smc100::Smc100;
use crate::stage::StageModel;
use crate::stand::{manual_head, Head, Stand};
use crate::thermal::ChamberModel;
use crate::truevolt::Truevolt;
use crate::world::{Shared, Truth, World};

/// The simulated bench's entry point.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimBench;

impl SimBench {
    /// Validates `config`, builds the block and stand, and starts the emulators.
    pub fn start(config: SimConfig) -> Result<RunningBench, SimError> {
        RunningBench::start(config)
    }
}

/// A bench whose emulators are serving their pseudo-terminals.
pub struct RunningBench {
    shared: Arc<Shared>,
    ports: BTreeMap<Role, PortHandle>,
    /// The LAN meters (`three_34465a`), by role.
    lan: BTreeMap<Role, LanHandle>,
    /// The GPIB meters' resource names (`three_3458a`), by role: they are behind the
    /// `gpib_adapter` pty.
    gpib: BTreeMap<Role, String>,
    config: SimConfig,
    ports_file: Mutex<Option<PathBuf>>,
}

impl std::fmt::Debug for RunningBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunningBench")
            .field("ports", &self.ports())
            .field("time_scale", &self.config.time_scale)
            .finish_non_exhaustive()
    }
}

/// The world a (validated) configuration describes, with its clock started.
pub(crate) fn build_shared(config: &SimConfig) -> Arc<Shared> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let errors = bench_errors(config, &mut rng);
    let shaft_deg = config.bench.initial_shaft_deg;
    let head = match config.instruments.stage {
        Some(stage) => Head::Stage(Box::new(StageModel::new(stage, shaft_deg))),
        None => manual_head(shaft_deg),
    };
    let world = World {
        block: TrueBlock::from_config(&config.block),
        errors,
        angle_setting_sigma_arcsec: config.bench.angle_setting_sigma_arcsec,
        requested: Attitude::Mounted(config.bench.initial_mounting),
        stand: Stand::new(
            head,
            config.bench.angle_setting_sigma_arcsec,
            config.bench.encoder_resolution_arcsec,
            config.operator.delay_s,
        ),
        faults: FaultState::default(),
        rng,
        noise_rngs: [0, 1, 2].map(|c| crate::world::noise_rng(config.seed, c)),
        local_g_mps2: config.local_g_mps2,
        chamber: config
            .instruments
            .chamber
            .map(|chamber| ChamberModel::new(chamber, config.block.temperature_c)),
        transients: config.transient.map(|t| {
            let k = config.block.k_v_per_g;
            crate::transient::Transients::new(t, [k[0][0], k[1][1], k[2][2]], config.seed)
        }),
    };
    Arc::new(Shared::new(world, SimClock::new(config.time_scale)))
}

fn bench_errors(config: &SimConfig, rng: &mut ChaCha8Rng) -> BenchErrors {
    if let Some(errors) = &config.bench.errors {
        return errors.clone();
    }
    match config.bench.magnitudes {
        Some(m) => BenchErrorMagnitudes {
            alpha1_arcsec: m.alpha1_arcsec,
            alpha2_arcsec: m.alpha2_arcsec,
            alpha3_arcsec: m.alpha3_arcsec,
            alpha4_arcsec: 0.0,
            noise_v: 0.0,
        }
        .sample_errors(&Mounting::ALL, rng),
        None => BenchErrors::default(),
    }
}

impl RunningBench {
    fn start(config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        let shared = build_shared(&config);
        let mut bench = RunningBench {
            shared: Arc::clone(&shared),
            ports: BTreeMap::new(),
            lan: BTreeMap::new(),
            gpib: BTreeMap::new(),
            ports_file: Mutex::new(config.ports_file.clone()),
            config,
        };
        // On an error, dropping `bench` stops and joins the ports already started.
        for (role, emulator) in bench.emulators() {
            let handle = PortHandle::spawn(role, emulator, Arc::clone(&shared))?;
            bench.ports.insert(role, handle);
        }
        bench.start_lan_and_gpib()?;
        for role in bench.ports.keys().copied().collect::<Vec<_>>() {
            bench.update_link(role)?;
        }
        bench.rewrite_ports_file()?;
        tracing::info!(ports = ?bench.ports(), "simulated bench started");
        Ok(bench)
    }

    fn emulators(&self) -> Vec<(Role, Box<dyn Emulator>)> {
        let shared = &self.shared;
        let instruments = &self.config.instruments;
        let mut out: Vec<(Role, Box<dyn Emulator>)> = Vec::new();
        match instruments.voltmeters {
            Voltmeters::Three34401a => {
                for (channel, role) in [Role::DmmX, Role::DmmY, Role::DmmZ].into_iter().enumerate()
                {
                    out.push((
                        role,
                        Box::new(Dmm34401a::new(role, channel, Arc::clone(shared))),
                    ));
                }
            }
            Voltmeters::Scanner34970a => out.push((
                Role::Scanner,
                Box::new(Scanner34970a::new(
                    instruments.scanner_channels,
                    Arc::clone(shared),
                )),
            )),
            Voltmeters::Three3458a => {
                let mut devices: BTreeMap<u8, Box<dyn GpibDevice>> = BTreeMap::new();
                for (channel, address) in instruments.gpib_addresses.into_iter().enumerate() {
                    let role = Role::dmm(channel).unwrap_or(Role::DmmX);
                    devices.insert(
                        address,
                        Box::new(Hp3458a::new(role, channel, Arc::clone(shared))),
                    );
                }
                out.push((
                    Role::GpibAdapter,
                    Box::new(PrologixAdapter::new(Arc::clone(shared), devices)),
                ));
            }
            Voltmeters::Three34465a | Voltmeters::None => {}
        }
        let first = |text: &str| text.chars().next().unwrap_or(' ');
        let display = match instruments.readout {
            ReadoutKind::Nd28x => Some(Display::Nd28x {
                decimals: instruments.readout_decimals,
                sorting: first(&instruments.readout_sorting),
                series: first(&instruments.readout_series),
            }),
            ReadoutKind::Nd1100 => Some(Display::Nd1100 {
                label: instruments.readout_label.clone(),
                crlf: instruments.readout_line_end == "crlf",
            }),
            ReadoutKind::None => None,
        };
        if let Some(display) = display {
            out.push((
                Role::Readout,
                Box::new(Readout::new(display, Arc::clone(shared))),
            ));
        }
        if let Some(stage) = instruments.stage {
            out.push((
                Role::Stage,
                Box::new(Smc100::new(stage.address, Arc::clone(shared))),
            ));
        }
        if let Some(chamber) = instruments.chamber {
            out.push((
                Role::Chamber,
                Box::new(WatlowF4::new(chamber, Arc::clone(shared))),
            ));
        }
        out
    }

    /// Starts the LAN meters (`three_34465a`) and names the GPIB ones (`three_3458a`).
    fn start_lan_and_gpib(&mut self) -> Result<(), SimError> {
        let instruments = &self.config.instruments;
        match instruments.voltmeters {
            Voltmeters::Three34465a => {
                for channel in 0..3 {
                    let role = Role::dmm(channel).unwrap_or(Role::DmmX);
                    let handle = LanHandle::spawn(
                        role,
                        Box::new(Truevolt::new(role, channel, Arc::clone(&self.shared))),
                        Arc::clone(&self.shared),
                        &instruments.lan_hosts[channel],
                        instruments.lan_socket_port,
                        instruments
                            .vxi11_portmapper
                            .then_some(trical_vxi11_portmapper_port()),
                    )?;
                    self.lan.insert(role, handle);
                }
            }
            Voltmeters::Three3458a => {
                for (channel, address) in instruments.gpib_addresses.into_iter().enumerate() {
                    let role = Role::dmm(channel).unwrap_or(Role::DmmX);
                    self.gpib.insert(role, format!("GPIB::{address}::INSTR"));
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The ports a LAN meter listens on (`three_34465a`).
    pub fn lan_ports(&self, role: Role) -> Option<LanPorts> {
        self.lan.get(&role).map(LanHandle::ports)
    }

    /// The resource name a driver should open for a LAN meter: its raw socket, or VXI-11
    /// when `lan_resource = "vxi11"`.
    fn lan_resource(&self, role: Role) -> Option<String> {
        let handle = self.lan.get(&role)?;
        if !handle.is_up() {
            return None;
        }
        let ports = handle.ports();
        Some(if self.config.instruments.lan_resource == "vxi11" {
            format!("TCPIP::{}::inst0::INSTR", ports.vxi11_core.ip())
        } else {
            format!(
                "TCPIP::{}::{}::SOCKET",
                ports.socket.ip(),
                ports.socket.port()
            )
        })
    }

    /// What a driver should open for each role: the stable link when `links_dir` is set, else
    /// the pseudo-terminal (a vanished port is then absent); for a LAN meter its resource name
    /// (`TCPIP::127.0.0.1::PORT::SOCKET`), for a GPIB meter `GPIB::ADDR::INSTR` (behind the
    /// `gpib_adapter` port).
    pub fn ports(&self) -> BTreeMap<Role, String> {
        self.roles()
            .into_iter()
            .filter_map(|role| self.port(role).map(|p| (role, p)))
            .collect()
    }

    /// What a driver should open for `role` (see [`RunningBench::ports`]).
    pub fn port(&self, role: Role) -> Option<String> {
        if self.lan.contains_key(&role) {
            return self.lan_resource(role);
        }
        if let Some(resource) = self.gpib.get(&role) {
            return Some(resource.clone());
        }
        let handle = self.ports.get(&role)?;
        match self.link_path(role) {
            Some(link) => Some(link.to_string_lossy().into_owned()),
            None => handle.path(),
        }
    }

    /// The current pseudo-terminal of each role that is not vanished (`/dev/pts/N`).
    pub fn pty_paths(&self) -> BTreeMap<Role, String> {
        self.ports
            .iter()
            .filter_map(|(role, handle)| handle.path().map(|p| (*role, p)))
            .collect()
    }

    /// The roles this bench runs.
    pub fn roles(&self) -> Vec<Role> {
        let mut roles: Vec<Role> = self
            .ports
            .keys()
            .chain(self.lan.keys())
            .chain(self.gpib.keys())
            .copied()
            .collect();
        roles.sort();
        roles
    }

    /// The ports as the ports file's TOML text.
    pub fn ports_toml(&self) -> String {
        ports_to_toml(&self.ports())
    }

    /// Writes the ports file to `path` now and again whenever a port changes.
    pub fn set_ports_file(&self, path: &Path) -> Result<(), SimError> {
        *crate::sync::lock(&self.ports_file) = Some(path.to_path_buf());
        self.rewrite_ports_file()
    }

    fn rewrite_ports_file(&self) -> Result<(), SimError> {
        let path = crate::sync::lock(&self.ports_file).clone();
        match path {
            Some(path) => write_ports_file(&path, &self.ports()),
            None => Ok(()),
        }
    }

    fn link_path(&self, role: Role) -> Option<PathBuf> {
        self.config
            .links_dir
            .as_ref()
            .map(|dir| dir.join(role.name()))
    }

    fn update_link(&self, role: Role) -> Result<(), SimError> {
        let Some(link) = self.link_path(role) else {
            return Ok(());
        };
        let io = |source| SimError::Io {
            path: link.clone(),
            source,
        };
        if let Some(dir) = link.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        match std::fs::remove_file(&link) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(e)),
        }
        if let Some(target) = self.ports.get(&role).and_then(PortHandle::path) {
            std::os::unix::fs::symlink(target, &link).map_err(io)?;
        }
        Ok(())
    }

    /// The configuration the bench runs.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The simulated clock.
    pub fn clock(&self) -> SimClock {
        self.shared.clock
    }

    /// Simulated seconds since the start.
    pub fn sim_time_s(&self) -> f64 {
        self.shared.now_s()
    }

    /// Every move's transient so far, oldest first (the last 4096 moves; empty without
    /// `[transient]`), with the transient of each reading served.
    pub fn transients(&self) -> Vec<crate::TransientRecord> {
        self.shared
            .world()
            .transients
            .as_ref()
            .map(|t| t.records())
            .unwrap_or_default()
    }

    /// The operator mounts the block in `mounting` (the physics follows, unless a
    /// [`Fault::WrongMounting`] is in force).
    pub fn set_mounting(&self, mounting: Mounting) {
        let now = self.shared.now_s();
        self.shared.world().set_mounting(mounting, now);
    }

    /// The operator puts the block in the gravity check's attitude with tilt `beta_deg`.
    pub fn set_check_attitude(&self, beta_deg: f64) -> Result<(), SimError> {
        finite("beta_deg", beta_deg)?;
        self.shared.world().requested = Attitude::Check { beta_deg };
        Ok(())
    }

    /// The operator turns the manual head to `target_deg` now (with the angle-setting error).
    pub fn turn_head_to(&self, target_deg: f64) -> Result<(), SimError> {
        finite("target_deg", target_deg)?;
        let now = self.shared.now_s();
        let mut guard = self.shared.world();
        let world = &mut *guard;
        world
            .stand
            .turn_head_to(target_deg, now, &mut world.rng)
            .map_err(|()| SimError::NoManualHead)
    }

    /// Tells the simulated operator the next target: the head is turned there after the
    /// configured operator delay (at once when it is zero).
    pub fn announce_target(&self, target_deg: f64) -> Result<(), SimError> {
        finite("target_deg", target_deg)?;
        let now = self.shared.now_s();
        let mut guard = self.shared.world();
        let world = &mut *guard;
        world
            .stand
            .announce_target(target_deg, now, &mut world.rng)
            .map_err(|()| SimError::NoManualHead)
    }

    /// Sets the block's temperature, C, now (the coefficients follow their temperature
    /// coefficients). With a chamber the block then goes on following the chamber air from
    /// there.
    pub fn set_block_temperature_c(&self, temperature_c: f64) -> Result<(), SimError> {
        finite("temperature_c", temperature_c)?;
        let now = self.shared.now_s();
        let mut world = self.shared.world();
        world.advance_thermal(now);
        world.block.set_temperature_c(temperature_c);
        Ok(())
    }

    /// The block's temperature now, C.
    pub fn block_temperature_c(&self) -> f64 {
        let now = self.shared.now_s();
        let mut world = self.shared.world();
        world.advance_thermal(now);
        world.block.temperature_c()
    }

    /// The chamber air's temperature now, C (`None` without a chamber).
    pub fn chamber_air_c(&self) -> Option<f64> {
        let now = self.shared.now_s();
        let mut world = self.shared.world();
        world.advance_thermal(now);
        world.chamber.as_ref().map(ChamberModel::air_c)
    }

    /// The chamber controller's set point, C (`None` without a chamber).
    pub fn chamber_set_point_c(&self) -> Option<f64> {
        self.shared
            .world()
            .chamber
            .as_ref()
            .map(ChamberModel::set_point_c)
    }

    /// Every set point the chamber was given since the bench started, in order, C (empty
    /// without a chamber).
    pub fn chamber_set_points_written(&self) -> Vec<f64> {
        self.shared
            .world()
            .chamber
            .as_ref()
            .map(|c| c.set_points_written().to_vec())
            .unwrap_or_default()
    }

    /// Sets the chamber's set point now, as from the controller's front panel (within the
    /// configured range; not rounded to the register's counts).
    pub fn set_chamber_set_point_c(&self, set_point_c: f64) -> Result<(), SimError> {
        finite("set_point_c", set_point_c)?;
        let now = self.shared.now_s();
        let mut world = self.shared.world();
        world.advance_thermal(now);
        let chamber = world
            .chamber
            .as_mut()
            .ok_or(SimError::NoSuchRole(Role::Chamber))?;
        let (min, max) = (
            chamber.config().set_point_min_c,
            chamber.config().set_point_max_c,
        );
        if !(min..=max).contains(&set_point_c) {
            return Err(SimError::InvalidValue(format!(
                "set point {set_point_c} C is outside the chamber's {min}..={max} C"
            )));
        }
        chamber.set_set_point_c(set_point_c);
        Ok(())
    }

    /// How the block's coefficients depend on its temperature (reference coefficients and
    /// temperature, first- and second-order coefficients): the truth a fitted temperature
    /// model is compared with.
    pub fn temperature_model(&self) -> TemperatureModel {
        self.shared.world().block.temperature_model()
    }

    /// The block's true coefficients at `temperature_c` (without drift):
    /// `temperature_model().coefficients_at_c(temperature_c)`.
    pub fn truth_at(&self, temperature_c: f64) -> Coefficients {
        self.temperature_model().coefficients_at_c(temperature_c)
    }

    /// What is true now: coefficients, bench errors, attitude, shaft angle, specific force,
    /// noise-free voltages.
    pub fn truth(&self) -> Truth {
        let now = self.shared.now_s();
        self.shared.world().truth(now)
    }

    fn require(&self, role: Role) -> Result<&PortHandle, SimError> {
        self.ports.get(&role).ok_or(SimError::NoSuchRole(role))
    }

    /// Checks that the bench runs `role` in any way (pty, LAN or GPIB).
    fn require_any(&self, role: Role) -> Result<(), SimError> {
        if self.ports.contains_key(&role)
            || self.lan.contains_key(&role)
            || self.gpib.contains_key(&role)
        {
            Ok(())
        } else {
            Err(SimError::NoSuchRole(role))
        }
    }

    /// How many replies of `role` the injected reply faults have still to spoil.
    pub fn remaining_faults(&self, role: Role) -> crate::faults::RemainingFaults {
        self.shared.world().faults.remaining(role)
    }

    /// Injects a fault (see [`Fault`] for each kind's effect).
    pub fn inject(&self, fault: Fault) -> Result<(), SimError> {
        match &fault {
            Fault::Vanish { role } if self.lan.contains_key(role) => {
                self.lan[role].vanish()?;
                return self.rewrite_ports_file();
            }
            Fault::Reappear { role } if self.lan.contains_key(role) => {
                self.lan[role].reappear()?;
                return self.rewrite_ports_file();
            }
            Fault::Vanish { role } => {
                self.require(*role)?.vanish()?;
                self.update_link(*role)?;
                return self.rewrite_ports_file();
            }
            Fault::Reappear { role } => {
                self.reappear(*role)?;
                return Ok(());
            }
            Fault::Bump { channel, volts } => {
                if *channel > 2 || !volts.is_finite() {
                    return Err(SimError::InvalidValue(format!(
                        "bump: channel must be 0..=2 and volts finite, got {channel} and {volts}"
                    )));
                }
                let mut world = self.shared.world();
                let transients = world.transients.as_mut().ok_or_else(|| {
                    SimError::InvalidValue(
                        "bump needs [transient] in the sim configuration".to_string(),
                    )
                })?;
                transients.bump_next_move(usize::from(*channel), *volts);
                return Ok(());
            }
            Fault::Creep {
                channel,
                volts_per_s,
            } => {
                if *channel > 2 || !volts_per_s.is_finite() {
                    return Err(SimError::InvalidValue(format!(
                        "creep: channel must be 0..=2 and volts_per_s finite, got {channel} and {volts_per_s}"
                    )));
                }
                let mut world = self.shared.world();
                let transients = world.transients.as_mut().ok_or_else(|| {
                    SimError::InvalidValue(
                        "creep needs [transient] in the sim configuration".to_string(),
                    )
                })?;
                transients.creep_next_move(usize::from(*channel), *volts_per_s);
                return Ok(());
            }
            Fault::StageStall => {
                let now = self.shared.now_s();
                let mut world = self.shared.world();
                let stage = world
                    .stand
                    .stage_mut()
                    .ok_or(SimError::NoSuchRole(Role::Stage))?;
                stage.arm_stall(now);
                return Ok(());
            }
            Fault::DelayReplies {
                role, wall_delay_s, ..
            } => {
                self.require_any(*role)?;
                if !(wall_delay_s.is_finite() && *wall_delay_s >= 0.0) {
                    return Err(SimError::InvalidValue(format!(
                        "wall_delay_s must be finite and >= 0, got {wall_delay_s}"
                    )));
                }
            }
            Fault::DropReplies { role, .. }
            | Fault::GarbleReplies { role, .. }
            | Fault::CorruptCrc { role, .. } => {
                self.require_any(*role)?;
            }
            Fault::Overload { role, .. } => {
                self.require_any(*role)?;
                if matches!(role, Role::Readout | Role::Stage | Role::Chamber) {
                    return Err(SimError::InvalidValue(format!(
                        "{role} has no readings to overload"
                    )));
                }
            }
            Fault::EncoderJitter { amplitude_arcsec } => {
                self.require(Role::Readout)?;
                finite("amplitude_arcsec", *amplitude_arcsec)?;
            }
            Fault::EncoderError { .. } => {
                self.require(Role::Readout)?;
            }
            Fault::WrongMounting { .. } => {}
            Fault::Clear => {
                if let Some(stage) = self.shared.world().stand.stage_mut() {
                    stage.clear_stall();
                }
            }
        }
        tracing::info!(?fault, "fault injected");
        self.shared.world().faults.apply(&fault);
        Ok(())
    }

    /// Brings a vanished port back on a new pseudo-terminal; returns the path a driver should
    /// open (the new pty, or the unchanged link when `links_dir` is set). Same as
    /// [`Fault::Reappear`].
    pub fn reappear(&self, role: Role) -> Result<String, SimError> {
        let pty = self.require(role)?.reappear()?;
        self.update_link(role)?;
        self.rewrite_ports_file()?;
        Ok(self.port(role).unwrap_or(pty))
    }

    /// Stops every emulator and waits for their threads (what dropping the bench does).
    pub fn shutdown(self) {
        drop(self);
    }
}

/// The port of the simulated meters' VXI-11 portmapper: 111 (as pyvisa and NI-VISA expect),
/// or `TRICAL_SIM_PORTMAPPER_PORT` (for a machine where 111 is taken or not allowed).
fn trical_vxi11_portmapper_port() -> u16 {
    std::env::var("TRICAL_SIM_PORTMAPPER_PORT")
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or(111)
}

fn finite(name: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SimError::InvalidValue(format!(
            "{name} must be finite, got {value}"
        )))
    }
}

impl Drop for RunningBench {
    fn drop(&mut self) {
        self.shared.shutdown.stop();
        for handle in self.ports.values_mut() {
            handle.join();
        }
        for handle in self.lan.values_mut() {
            handle.join();
        }
        for role in self.ports.keys() {
            if let Some(link) = self.link_path(*role) {
                let _ = std::fs::remove_file(link);
            }
        }
        tracing::info!("simulated bench stopped");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each channel's readings depend on the seed alone, not on the order the meters are read
    /// in (they are read in parallel): a seed reproduces a run.
    #[test]
    fn a_seed_reproduces_each_channels_noise_whatever_the_read_order() {
        let mut config = SimConfig::for_tests(0.001);
        config.seed = 42;
        let read = |order: &[usize]| {
            let shared = build_shared(&config);
            let mut per_channel = [Vec::new(), Vec::new(), Vec::new()];
            for &c in order {
                per_channel[c].push(shared.world().sample_channel_v(c, 10.0));
            }
            per_channel
        };
        let grouped = read(&[0, 0, 0, 1, 1, 1, 2, 2, 2]);
        let interleaved = read(&[2, 0, 1, 1, 2, 0, 0, 2, 1]);
        assert_eq!(grouped, interleaved);
        assert_ne!(grouped[0][0], grouped[0][1], "the readings are noisy");
        config.seed = 43;
        let other = {
            let shared = build_shared(&config);
            let v = shared.world().sample_channel_v(0, 10.0);
            v
        };
        assert_ne!(other, grouped[0][0], "another seed, other noise");
    }
}
