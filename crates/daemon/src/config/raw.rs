//! The configuration as written: the tables serde reads before they are checked and resolved.

use super::instruments::RawInstruments;
use super::log::LogConfig;
use super::plan::{FaultsConfig, NotifyConfig, PlanDefaults, ThermalConfig, UncertaintyConfig};
use super::prelude::*;
use super::server::{RawMetrics, RawServer, RawWeb};
use super::sim::RawSim;
use super::stand::{RawSite, StandConfig};
use super::store::{BenchConfig, RawStorage, RawStore};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawConfig {
    #[serde(default)]
    pub(super) server: RawServer,
    #[serde(default)]
    pub(super) bench: BenchConfig,
    #[serde(default)]
    pub(super) storage: RawStorage,
    pub(super) store: Option<RawStore>,
    #[serde(default)]
    pub(super) site: RawSite,
    #[serde(default)]
    pub(super) stand: StandConfig,
    pub(super) instruments: RawInstruments,
    #[serde(default)]
    pub(super) plan: PlanDefaults,
    #[serde(default)]
    pub(super) faults: FaultsConfig,
    pub(super) sim: Option<RawSim>,
    #[serde(default)]
    pub(super) log: LogConfig,
    #[serde(default)]
    pub(super) notify: NotifyConfig,
    #[serde(default)]
    pub(super) thermal: ThermalConfig,
    #[serde(default)]
    pub(super) uncertainty: UncertaintyConfig,
    #[serde(default)]
    pub(super) lab: trical_report::Laboratory,
    pub(super) metrics: Option<RawMetrics>,
    pub(super) web: Option<RawWeb>,
}
