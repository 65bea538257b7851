//! The configuration as written: the tables serde reads before they are checked and resolved.

use super::*;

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
    pub(super) lab: crate::certify::LabConfig,
    pub(super) metrics: Option<RawMetrics>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMetrics {
    pub(super) listen: Option<String>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawServer {
    pub(super) listen: Option<String>,
    pub(super) tls_cert: Option<PathBuf>,
    pub(super) tls_key: Option<PathBuf>,
    #[serde(default)]
    pub(super) tokens: Vec<RawToken>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawToken {
    pub(super) role: TokenRole,
    pub(super) token: Option<Secret>,
    pub(super) token_env: Option<String>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStorage {
    pub(super) data_dir: Option<PathBuf>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSite {
    pub(super) g_mps2: Option<f64>,
    pub(super) latitude_deg: Option<f64>,
    pub(super) height_m: Option<f64>,
}

pub(super) fn default_nplc() -> f64 {
    1.0
}

pub(super) fn default_samples_per_stop() -> u32 {
    5
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInstruments {
    pub(super) voltmeter_mode: VoltmeterMode,
    #[serde(default = "default_nplc")]
    pub(super) nplc: f64,
    #[serde(default = "default_samples_per_stop")]
    pub(super) samples_per_stop: u32,
    pub(super) dmm_x: Option<RawInstrument<Dmm34401aOptions>>,
    pub(super) dmm_y: Option<RawInstrument<Dmm34401aOptions>>,
    pub(super) dmm_z: Option<RawInstrument<Dmm34401aOptions>>,
    pub(super) scanner: Option<RawInstrument<Scanner34970aOptions>>,
    pub(super) readout: Option<RawReadout>,
    pub(super) stage: Option<RawInstrument<Smc100Options>>,
    pub(super) chamber: Option<RawChamber>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawChamber {
    pub(super) driver: String,
    pub(super) port: String,
    pub(super) settings: Option<RawSettings>,
    pub(super) options: Option<toml::Table>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInstrument<O> {
    pub(super) port: String,
    pub(super) settings: Option<RawSettings>,
    pub(super) options: Option<O>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReadout {
    pub(super) port: String,
    pub(super) style: NdStyle,
    pub(super) settings: Option<RawSettings>,
    pub(super) options: Option<NdReadoutOptions>,
}

/// `settings = { ... }`: any subset of [`PortSettings`], overlaid on the driver's defaults.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSettings {
    pub(super) baud: Option<u32>,
    pub(super) framing: Option<Framing>,
    pub(super) flow: Option<FlowControl>,
    pub(super) timeout_ms: Option<u64>,
    pub(super) dsr_wait_ms: Option<u64>,
    pub(super) reconnect_delay_ms: Option<u64>,
}

impl RawSettings {
    pub(super) fn over(self, mut base: PortSettings) -> PortSettings {
        if let Some(v) = self.baud {
            base.baud = v;
        }
        if let Some(v) = self.framing {
            base.framing = v;
        }
        if let Some(v) = self.flow {
            base.flow = v;
        }
        if let Some(v) = self.timeout_ms {
            base.timeout_ms = v;
        }
        if let Some(v) = self.dsr_wait_ms {
            base.dsr_wait_ms = v;
        }
        if let Some(v) = self.reconnect_delay_ms {
            base.reconnect_delay_ms = v;
        }
        base
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    pub(super) config: Option<PathBuf>,
    pub(super) time_scale: Option<f64>,
}
