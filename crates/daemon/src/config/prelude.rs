//! The external names every section of the configuration uses (and no sibling's).

#![allow(unused_imports)]

pub(super) use std::collections::HashMap;
pub(super) use std::fmt;
pub(super) use std::net::SocketAddr;
pub(super) use std::path::{Component, Path, PathBuf};
pub(super) use std::str::FromStr;
pub(super) use std::time::Duration;

pub(super) use serde::de::DeserializeOwned;
pub(super) use serde::{Deserialize, Serialize, Serializer};
pub(super) use trical_instruments::{
    AsciiChamber, AsciiChamberOptions, Dmm34401a, Dmm34401aOptions, Dmm34465a, Dmm34465aOptions,
    Dmm3458a, Dmm3458aOptions, FlowControl, Framing, GpibAdapterKind, InstrumentKind, NdReadout,
    NdReadoutOptions, NdStyle, PortSettings, Scanner34970a, Scanner34970aOptions, Smc100,
    Smc100Options, WatlowF4, WatlowOptions,
};
pub(super) use trical_sim::config::{ReadoutKind, Voltmeters};
pub(super) use trical_sim::{Role, SimConfig};
pub(super) use trical_solver::{Mounting, TestPlan};
