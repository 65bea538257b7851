//! # trical-sim
//!
//! The simulated calibration bench: a true triaxial accelerometer block on a one-axis rotary
//! stand with the bench errors of method.md section 4, and emulators of the bench's instruments
//! that speak the real byte protocols over Linux pseudo-terminals, so the daemon under test
//! runs its real serial drivers against them.
//!
//! - Physics ([`physics`]): model 1 of the solver's [`trical_solver::Coefficients`] of the
//!   specific force (units of g, block axes, the solver's geometry), plus temperature
//!   coefficients, bias drift, second-order terms and white noise in volts.
//! - The stand: alpha1..alpha3 from [`trical_solver::BenchErrors`], the angle-setting error
//!   alpha4 of the manual head's simulated operator or of the stage, the encoder's resolution.
//! - Emulators, one thread and one pty each, by [`Role`]: three HP 34401A (`dmm_x`, `dmm_y`,
//!   `dmm_z`) or one 34970A (`scanner`), a Heidenhain ND 28x / ND 1100 (`readout`), a Newport
//!   SMC100 (`stage`), a thermal chamber's Watlow F4 controller on Modbus RTU (`chamber`,
//!   optional). Module docs give each protocol.
//! - The chamber ([`thermal`]): the air follows the set point (first order, `tau_air_s`, an
//!   optional ramp limit), the block follows the air (`tau_block_s`); the block's coefficients
//!   are those of its temperature ([`TemperatureModel`]: first- and second-order coefficients
//!   around the reference temperature; zero unless configured, see
//!   [`SimConfig::with_thermal_example`]).
//! - Time ([`SimClock`]): every physical duration is scaled by `time_scale`.
//! - Faults ([`Fault`]), injected with [`RunningBench::inject`].
//!
//! ```no_run
//! use trical_sim::{Role, SimBench, SimConfig};
//! let bench = SimBench::start(SimConfig::for_tests(0.001))?;
//! let path = bench.port(Role::DmmX).expect("three 34401A by default");
//! let _port = serialport::new(path, 9600).open()?;
//! bench.turn_head_to(90.0)?;
//! println!("{:?}", bench.truth().voltages_v);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Pseudo-terminal behaviour (vanishing, exclusivity, reopening) is described in [`pty`].

#![warn(missing_docs)]

pub mod bench;
pub mod chamber;
pub mod clock;
pub mod config;
pub mod console;
pub mod dmm34401a;
pub mod error;
pub mod faults;
pub mod gpib;
pub mod hp3458a;
pub mod lan;
pub mod physical;
pub mod physics;
pub mod ports_file;
pub mod pty;
pub mod readout;
pub mod role;
pub mod scanner34970a;
pub mod scpi;
pub mod smc100;
pub mod stage;
pub mod stand;
mod sync;
pub mod thermal;
pub mod transient;
pub mod truevolt;
pub mod world;

pub use bench::{RunningBench, SimBench};
pub use clock::SimClock;
pub use config::{
    BenchConfig, BlockConfig, ChamberConfig, InstrumentsConfig, MagnitudesConfig, OperatorConfig,
    ReadoutKind, SimConfig, StageConfig, Voltmeters,
};
pub use console::{parse_console_line, run_console_command, ConsoleCommand, CONSOLE_HELP};
pub use error::SimError;
pub use faults::{Fault, RemainingFaults};
pub use lan::LanPorts;
pub use physics::{Attitude, TemperatureModel, TrueBlock};
pub use ports_file::{ports_from_toml, ports_to_toml, read_ports_file, write_ports_file};
pub use role::Role;
pub use transient::{ChannelTransient, TransientConfig, TransientRecord};
pub use world::Truth;

#[cfg(test)]
mod fuzz_tests;
