//! The instrument roles of the bench: the names under which the emulators' ports are reported
//! (`dmm_x`, `dmm_y`, `dmm_z`, `scanner`, `readout`, `stage`, `chamber`).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// What an emulated instrument does on the bench; also the key of its port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The 34401A reading channel `Ux`.
    DmmX,
    /// The 34401A reading channel `Uy`.
    DmmY,
    /// The 34401A reading channel `Uz`.
    DmmZ,
    /// The 34970A scanner reading all three channels.
    Scanner,
    /// The angle encoder's readout (ND 28x or ND 1100).
    Readout,
    /// The SMC100 motorised stage.
    Stage,
    /// The thermal chamber's Watlow F4 controller (Modbus RTU).
    Chamber,
    /// The Prologix GPIB-USB adapter the 3458A meters are behind.
    GpibAdapter,
}

impl Role {
    /// Every role, in report order.
    pub const ALL: [Role; 8] = [
        Role::DmmX,
        Role::DmmY,
        Role::DmmZ,
        Role::Scanner,
        Role::Readout,
        Role::Stage,
        Role::Chamber,
        Role::GpibAdapter,
    ];

    /// The role's name as used in ports files and commands (`dmm_x`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Role::DmmX => "dmm_x",
            Role::DmmY => "dmm_y",
            Role::DmmZ => "dmm_z",
            Role::Scanner => "scanner",
            Role::Readout => "readout",
            Role::Stage => "stage",
            Role::Chamber => "chamber",
            Role::GpibAdapter => "gpib_adapter",
        }
    }

    /// The voltmeter role of a channel (0 = x, 1 = y, 2 = z), if any.
    pub fn dmm(channel: usize) -> Option<Role> {
        [Role::DmmX, Role::DmmY, Role::DmmZ].get(channel).copied()
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A role name that is none of [`Role::ALL`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownRole(pub String);

impl fmt::Display for UnknownRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown role {:?}: expected dmm_x, dmm_y, dmm_z, scanner, readout, stage, chamber or gpib_adapter",
            self.0
        )
    }
}

impl std::error::Error for UnknownRole {}

impl FromStr for Role {
    type Err = UnknownRole;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let wanted = s.trim();
        Role::ALL
            .into_iter()
            .find(|r| r.name().eq_ignore_ascii_case(wanted))
            .ok_or_else(|| UnknownRole(wanted.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for role in Role::ALL {
            assert_eq!(role.name().parse::<Role>().unwrap(), role);
        }
        assert!("dmm_w".parse::<Role>().is_err());
        assert_eq!(Role::dmm(2), Some(Role::DmmZ));
        assert_eq!(Role::dmm(3), None);
    }
}
