//! `[instruments]`: the voltmeters, the readout or stage, the chamber, their ports and settings.

use super::prelude::*;

/// How the three channels are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VoltmeterMode {
    /// Three 34401A, one per channel: `[instruments] dmm_x`, `dmm_y`, `dmm_z`.
    ThreeDmm,
    /// One 34970A scanning three channels: `[instruments] scanner`.
    Scanner,
}

impl VoltmeterMode {
    /// `three-dmm` or `scanner`.
    pub fn name(self) -> &'static str {
        match self {
            VoltmeterMode::ThreeDmm => "three-dmm",
            VoltmeterMode::Scanner => "scanner",
        }
    }
}

impl fmt::Display for VoltmeterMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where an instrument is connected.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum PortRef {
    /// A serial device path, e.g. `/dev/ttyUSB0`.
    Device(String),
    /// `sim:<role>`: the in-process simulated bench's port of that role (needs `[sim]`).
    Sim(Role),
}

impl PortRef {
    /// The prefix of a simulated port.
    pub const SIM_PREFIX: &'static str = "sim:";

    /// Parses a `port` (or `resource`) value: `sim:<role>`, or a device path or VISA resource
    /// name.
    pub fn parse(text: &str) -> Result<PortRef, String> {
        let text = text.trim();
        if text.is_empty() {
            return Err("the port is empty".into());
        }
        match text.strip_prefix(Self::SIM_PREFIX) {
            Some(role) => Role::from_str(role).map(PortRef::Sim).map_err(|_| {
                format!(
                    "unknown simulated port \"{text}\": expected sim:dmm_x, sim:dmm_y, sim:dmm_z, \
                     sim:scanner, sim:readout, sim:stage or sim:chamber"
                )
            }),
            None => Ok(PortRef::Device(text.to_string())),
        }
    }

    /// The simulated role, for a `sim:` port.
    pub fn sim_role(&self) -> Option<Role> {
        match self {
            PortRef::Sim(role) => Some(*role),
            PortRef::Device(_) => None,
        }
    }

    /// The device path, for a real port.
    pub fn device(&self) -> Option<&str> {
        match self {
            PortRef::Device(path) => Some(path),
            PortRef::Sim(_) => None,
        }
    }
}

impl fmt::Display for PortRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortRef::Device(path) => f.write_str(path),
            PortRef::Sim(role) => write!(f, "{}{}", Self::SIM_PREFIX, role.name()),
        }
    }
}

impl Serialize for PortRef {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// A voltmeter's driver and its options (`[instruments.dmm_x] kind = ...`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", content = "options", rename_all = "kebab-case")]
pub enum DmmDriver {
    /// The HP/Agilent 34401A (RS-232): `kind = "dmm-34401a"`, the default.
    #[serde(rename = "dmm-34401a")]
    Dmm34401a(Dmm34401aOptions),
    /// A Keysight Truevolt 34465A / 34470A / 34461A (LAN): `kind = "dmm-34465a"`.
    #[serde(rename = "dmm-34465a")]
    Dmm34465a(Dmm34465aOptions),
    /// The 3458A (GPIB, HP language): `kind = "dmm-3458a"`.
    #[serde(rename = "dmm-3458a")]
    Dmm3458a(Dmm3458aOptions),
}

impl DmmDriver {
    /// The driver kind.
    pub fn kind(&self) -> InstrumentKind {
        match self {
            DmmDriver::Dmm34401a(_) => InstrumentKind::Dmm34401a,
            DmmDriver::Dmm34465a(_) => InstrumentKind::Dmm34465a,
            DmmDriver::Dmm3458a(_) => InstrumentKind::Dmm3458a,
        }
    }

    /// The integration time the options hold, power-line cycles.
    pub fn nplc(&self) -> f64 {
        match self {
            DmmDriver::Dmm34401a(o) => o.nplc,
            DmmDriver::Dmm34465a(o) => o.nplc,
            DmmDriver::Dmm3458a(o) => o.nplc,
        }
    }

    /// The same driver with `[instruments] nplc` and `samples_per_stop` applied.
    pub fn with_integration(&self, nplc: f64, samples: u32) -> DmmDriver {
        let mut driver = self.clone();
        match &mut driver {
            DmmDriver::Dmm34401a(o) => (o.nplc, o.samples) = (nplc, samples),
            DmmDriver::Dmm34465a(o) => (o.nplc, o.samples) = (nplc, samples),
            DmmDriver::Dmm3458a(o) => (o.nplc, o.samples) = (nplc, samples),
        }
        driver
    }

    /// Checks the options; the reason of the first problem found.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            DmmDriver::Dmm34401a(o) => o.validate(),
            DmmDriver::Dmm34465a(o) => o.validate(),
            DmmDriver::Dmm3458a(o) => o.validate(),
        }
    }

    /// The driver's default port settings.
    pub fn default_settings(&self) -> PortSettings {
        self.kind().default_settings()
    }
}

/// The GPIB adapter a `GPIB::ADDR::INSTR` voltmeter is behind (`gpib_adapter =
/// "prologix:/dev/ttyUSB0"`, or `"prologix:sim:gpib_adapter"` on the simulated bench).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GpibAdapterRef {
    /// Prologix or AR488.
    #[serde(skip)]
    pub kind: GpibAdapterKind,
    /// The adapter's serial port.
    pub port: PortRef,
}

impl GpibAdapterRef {
    /// The adapter's text for the driver (`prologix:<path>`), with its port resolved to `path`.
    pub fn with_path(&self, path: &str) -> String {
        let kind = match self.kind {
            GpibAdapterKind::Prologix => "prologix",
            GpibAdapterKind::Ar488 => "ar488",
        };
        format!("{kind}:{path}")
    }
}

/// A voltmeter (`[instruments] dmm_x`, `dmm_y`, `dmm_z`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DmmConfig {
    /// Its serial port (`port = "/dev/ttyUSB0"`) or VISA resource name (`resource =
    /// "TCPIP::10.0.0.5::5025::SOCKET"`), or `sim:<role>`.
    pub port: PortRef,
    /// The GPIB adapter of a `GPIB::` resource.
    pub gpib_adapter: Option<GpibAdapterRef>,
    /// Link settings: the driver's defaults overlaid with `settings`.
    pub settings: PortSettings,
    /// Driver and options; `nplc` and `samples` come from `[instruments]`.
    pub driver: DmmDriver,
}

/// The 34970A scanner (`[instruments] scanner`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScannerConfig {
    /// Its port.
    pub port: PortRef,
    /// Serial settings: the driver's defaults (9600, 8N1, no flow control) overlaid with
    /// `settings`.
    pub settings: PortSettings,
    /// Driver options; `channels` are exactly three, read as `Ux`, `Uy`, `Uz`.
    pub options: Scanner34970aOptions,
}

/// The angle encoder's readout (`[instruments] readout`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReadoutConfig {
    /// Its port.
    pub port: PortRef,
    /// `nd28x` or `nd1100` (required).
    pub style: NdStyle,
    /// Serial settings: the driver's defaults for the style overlaid with `settings`.
    pub settings: PortSettings,
    /// Driver options; `style` is the readout's `style`.
    pub options: NdReadoutOptions,
}

/// The SMC100 rotary stage (`[instruments] stage`, motorised stands only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageConfig {
    /// Its port.
    pub port: PortRef,
    /// Serial settings: the driver's defaults (57600, 8N1, XON/XOFF) overlaid with
    /// `settings`.
    pub settings: PortSettings,
    /// Driver options.
    pub options: Smc100Options,
}

/// The thermal chamber's controller protocol and its options.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "driver", content = "options", rename_all = "kebab-case")]
pub enum ChamberDriver {
    /// A Watlow F4 over Modbus RTU (`driver = "watlow-f4"`).
    WatlowF4(WatlowOptions),
    /// A line-based ASCII interface (`driver = "ascii"`).
    Ascii(AsciiChamberOptions),
}

/// The thermal chamber (`[instruments.chamber]`), for temperature runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChamberConfig {
    /// Its port.
    pub port: PortRef,
    /// Serial settings: the driver's defaults overlaid with `settings`.
    pub settings: PortSettings,
    /// Protocol and options.
    pub driver: ChamberDriver,
}

impl ChamberConfig {
    /// True when the chamber also reads the block's temperature (a Watlow F4 with
    /// `input2_register`).
    pub fn has_block_sensor(&self) -> bool {
        matches!(&self.driver, ChamberDriver::WatlowF4(o) if o.input2_register.is_some())
    }

    /// The set points the controller accepts, degrees C.
    pub fn set_point_range_c(&self) -> (f64, f64) {
        match &self.driver {
            ChamberDriver::WatlowF4(o) => (o.set_point_min_c, o.set_point_max_c),
            ChamberDriver::Ascii(o) => (o.set_point_min_c, o.set_point_max_c),
        }
    }
}

/// `[instruments]`: every instrument of the bench.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InstrumentsConfig {
    /// Three 34401A or one 34970A.
    pub voltmeter_mode: VoltmeterMode,
    /// Integration time of every voltmeter reading, power-line cycles. Default 1. Applied to
    /// the 34401A options; the 34970A driver has no NPLC setting (its `resolution_v` sets
    /// the integration time).
    pub nplc: f64,
    /// Samples averaged into one stop (at least 2, for their standard deviation). Default 5.
    pub samples_per_stop: u32,
    /// The `Ux` voltmeter (three-dmm mode).
    pub dmm_x: Option<DmmConfig>,
    /// The `Uy` voltmeter (three-dmm mode).
    pub dmm_y: Option<DmmConfig>,
    /// The `Uz` voltmeter (three-dmm mode).
    pub dmm_z: Option<DmmConfig>,
    /// The scanner (scanner mode).
    pub scanner: Option<ScannerConfig>,
    /// The angle readout (always).
    pub readout: ReadoutConfig,
    /// The stage (motorised stands).
    pub stage: Option<StageConfig>,
    /// The thermal chamber (temperature runs).
    pub chamber: Option<ChamberConfig>,
}

impl InstrumentsConfig {
    /// The three voltmeters `[x, y, z]` in three-dmm mode.
    pub fn dmms(&self) -> Option<[&DmmConfig; 3]> {
        match (&self.dmm_x, &self.dmm_y, &self.dmm_z) {
            (Some(x), Some(y), Some(z)) => Some([x, y, z]),
            _ => None,
        }
    }

    /// Every configured instrument's role and port, in the order dmm_x, dmm_y, dmm_z,
    /// scanner, readout, stage.
    pub fn ports(&self) -> Vec<(Role, &PortRef)> {
        let mut out = Vec::new();
        for (role, dmm) in [
            (Role::DmmX, &self.dmm_x),
            (Role::DmmY, &self.dmm_y),
            (Role::DmmZ, &self.dmm_z),
        ] {
            if let Some(dmm) = dmm {
                out.push((role, &dmm.port));
            }
        }
        if let Some(scanner) = &self.scanner {
            out.push((Role::Scanner, &scanner.port));
        }
        out.push((Role::Readout, &self.readout.port));
        if let Some(stage) = &self.stage {
            out.push((Role::Stage, &stage.port));
        }
        if let Some(chamber) = &self.chamber {
            out.push((Role::Chamber, &chamber.port));
        }
        out
    }

    /// True when some instrument is on a `sim:` port.
    pub fn uses_sim(&self) -> bool {
        self.ports().iter().any(|(_, p)| p.sim_role().is_some())
    }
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
    pub(super) dmm_x: Option<RawDmm>,
    pub(super) dmm_y: Option<RawDmm>,
    pub(super) dmm_z: Option<RawDmm>,
    pub(super) scanner: Option<RawInstrument<Scanner34970aOptions>>,
    pub(super) readout: Option<RawReadout>,
    pub(super) stage: Option<RawInstrument<Smc100Options>>,
    pub(super) chamber: Option<RawChamber>,
}

/// `[instruments.dmm_x]`: `kind` (default `dmm-34401a`), `port` or `resource`,
/// `gpib_adapter` for GPIB, `settings`, `options` (the kind's).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDmm {
    pub(super) kind: Option<String>,
    pub(super) port: Option<String>,
    pub(super) resource: Option<String>,
    pub(super) gpib_adapter: Option<String>,
    pub(super) settings: Option<RawSettings>,
    pub(super) options: Option<toml::Table>,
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
