//! The crate's error type: everything that can go wrong starting, configuring or controlling
//! the simulated bench.

use std::path::PathBuf;

use crate::role::{Role, UnknownRole};

/// An error of the simulated bench.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of its allowed range or inconsistent with another one.
    #[error("invalid simulator configuration: {0}")]
    Config(String),
    /// The configuration file could not be read.
    #[error("cannot read the configuration file {path}: {source}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The configuration text is not valid TOML for [`crate::SimConfig`].
    #[error("cannot parse the simulator configuration: {0}")]
    ConfigParse(#[from] toml::de::Error),
    /// A pseudo-terminal pair could not be created for an instrument.
    #[error("cannot create a pseudo-terminal for {role}: {source}")]
    Pty {
        /// The instrument's role.
        role: Role,
        /// The serialport error.
        source: serialport::Error,
    },
    /// No instrument with this role runs on this bench.
    #[error("no instrument with role {0} runs on this bench")]
    NoSuchRole(Role),
    /// A role name that is not one of the known roles.
    #[error(
        "unknown role {0:?}: expected dmm_x, dmm_y, dmm_z, scanner, readout, stage or chamber"
    )]
    UnknownRole(String),
    /// The bench has a motorised stage, so the manual head's operator calls do not apply.
    #[error("this bench's shaft is driven by the SMC100 stage; there is no manual head to turn")]
    NoManualHead,
    /// The port is already in the requested state (vanished, or present).
    #[error("the port of {role} is already {state}")]
    PortState {
        /// The instrument's role.
        role: Role,
        /// `vanished` or `present`.
        state: &'static str,
    },
    /// An emulator thread did not acknowledge a control request in time.
    #[error("the emulator of {0} did not answer a control request in time")]
    NotResponding(Role),
    /// A file (ports file, link) could not be written or removed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A control value is not acceptable (not finite, negative, ...).
    #[error("invalid value: {0}")]
    InvalidValue(String),
    /// A console command that could not be understood.
    #[error("{0}")]
    Command(String),
}

impl From<UnknownRole> for SimError {
    fn from(e: UnknownRole) -> Self {
        SimError::UnknownRole(e.0)
    }
}
