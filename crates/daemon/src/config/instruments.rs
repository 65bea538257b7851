//! `[instruments]`: the voltmeters, the readout or stage, the chamber, their ports and settings.

use super::*;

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

    /// Parses a `port` value: `sim:<role>` or a device path.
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

/// A 34401A voltmeter (`[instruments] dmm_x`, `dmm_y`, `dmm_z`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DmmConfig {
    /// Its port.
    pub port: PortRef,
    /// Serial settings: the driver's defaults (9600, 7E2, DTR/DSR) overlaid with `settings`.
    pub settings: PortSettings,
    /// Driver options; `nplc` is `[instruments] nplc`.
    pub options: Dmm34401aOptions,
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

pub(super) fn build_instruments(
    src: &Source<'_>,
    doc: &toml::Table,
    raw: RawInstruments,
    stand: &StandConfig,
    sim: Option<&SimSettings>,
) -> Result<InstrumentsConfig, ConfigError> {
    if !(raw.nplc.is_finite() && raw.nplc > 0.0 && raw.nplc <= 200.0) {
        return Err(src.invalid(
            "instruments.nplc",
            format!(
                "[instruments] nplc must be in (0, 200] power-line cycles, got {}",
                raw.nplc
            ),
        ));
    }
    if !(2..=100_000).contains(&raw.samples_per_stop) {
        return Err(src.invalid(
            "instruments.samples_per_stop",
            format!(
                "[instruments] samples_per_stop must be 2..=100000 (a stop's standard deviation \
                 needs two samples), got {}",
                raw.samples_per_stop
            ),
        ));
    }
    let mode = raw.voltmeter_mode;
    let ctx = InstrumentCtx { src, doc, sim };

    let mut dmms = Vec::new();
    for (name, entry) in [
        ("dmm_x", raw.dmm_x),
        ("dmm_y", raw.dmm_y),
        ("dmm_z", raw.dmm_z),
    ] {
        let dmm = match entry {
            None => None,
            Some(r) => {
                let port = ctx.port(name, &r.port, &[Role::DmmX, Role::DmmY, Role::DmmZ])?;
                if ctx.has_option(name, "nplc") {
                    return Err(src.invalid(
                        &format!("instruments.{name}.options.nplc"),
                        format!(
                            "[instruments.{name}] options.nplc: set nplc in [instruments] \
                             (it applies to every voltmeter)"
                        ),
                    ));
                }
                let mut options = r.options.unwrap_or_default();
                options.nplc = raw.nplc;
                ctx.validated(name, options.validate())?;
                Some(DmmConfig {
                    port,
                    settings: overlay(r.settings, Dmm34401a::default_settings()),
                    options,
                })
            }
        };
        dmms.push(dmm);
    }
    let [dmm_x, dmm_y, dmm_z]: [Option<DmmConfig>; 3] =
        dmms.try_into().expect("three voltmeter entries");

    let scanner = match raw.scanner {
        None => None,
        Some(r) => {
            let port = ctx.port("scanner", &r.port, &[Role::Scanner])?;
            let options = r.options.unwrap_or_default();
            ctx.validated("scanner", options.validate())?;
            if options.channels.len() != 3 {
                return Err(src.invalid(
                    "instruments.scanner.options.channels",
                    format!(
                        "[instruments.scanner] options.channels must be three channels (Ux, Uy, \
                         Uz), got {:?}",
                        options.channels
                    ),
                ));
            }
            if let (PortRef::Sim(_), Some(sim)) = (&port, sim) {
                let sim_channels = sim.bench.instruments.scanner_channels;
                if options.channels != sim_channels {
                    return Err(src.invalid(
                        "instruments.scanner.options.channels",
                        format!(
                            "[instruments.scanner] options.channels = {:?} differ from the \
                             simulated scanner's scanner_channels = {sim_channels:?}",
                            options.channels
                        ),
                    ));
                }
            }
            Some(ScannerConfig {
                port,
                settings: overlay(r.settings, Scanner34970a::default_settings()),
                options,
            })
        }
    };

    let readout = match raw.readout {
        None => {
            return Err(src.invalid(
                "instruments.readout",
                "[instruments] needs readout (the angle encoder's readout), e.g. \
                 readout = { port = \"/dev/ttyUSB3\", style = \"nd28x\" }"
                    .into(),
            ))
        }
        Some(r) => {
            let port = ctx.port("readout", &r.port, &[Role::Readout])?;
            let mut options = r.options.unwrap_or_default();
            if ctx.has_option("readout", "style") && options.style != r.style {
                return Err(src.invalid(
                    "instruments.readout.options.style",
                    "[instruments.readout] options.style differs from style (give style once)"
                        .into(),
                ));
            }
            options.style = r.style;
            if let (PortRef::Sim(_), Some(sim)) = (&port, sim) {
                let sim_style = match sim.bench.instruments.readout {
                    ReadoutKind::Nd28x => Some(NdStyle::Nd28x),
                    ReadoutKind::Nd1100 => Some(NdStyle::Nd1100),
                    ReadoutKind::None => None,
                };
                if sim_style.is_some_and(|s| s != r.style) {
                    return Err(src.invalid(
                        "instruments.readout.style",
                        format!(
                            "[instruments.readout] style = \"{}\" differs from the simulated \
                             readout ({:?})",
                            style_name(r.style),
                            sim.bench.instruments.readout
                        ),
                    ));
                }
            }
            ReadoutConfig {
                port,
                style: r.style,
                settings: overlay(r.settings, NdReadout::default_settings(r.style)),
                options,
            }
        }
    };

    let stage = match raw.stage {
        None => None,
        Some(r) => {
            let port = ctx.port("stage", &r.port, &[Role::Stage])?;
            let options = r.options.unwrap_or_default();
            ctx.validated("stage", options.validate())?;
            if let (PortRef::Sim(_), Some(sim)) = (&port, sim) {
                if let Some(sim_stage) = &sim.bench.instruments.stage {
                    if sim_stage.address != options.address {
                        return Err(src.invalid(
                            "instruments.stage.options.address",
                            format!(
                                "[instruments.stage] options.address = {} differs from the \
                                 simulated stage's address {}",
                                options.address, sim_stage.address
                            ),
                        ));
                    }
                }
            }
            Some(StageConfig {
                port,
                settings: overlay(r.settings, Smc100::default_settings()),
                options,
            })
        }
    };

    let chamber = match raw.chamber {
        None => None,
        Some(r) => {
            let port = ctx.port("chamber", &r.port, &[Role::Chamber])?;
            let options = toml::Value::Table(r.options.unwrap_or_default());
            let options_error = |e: toml::de::Error| {
                src.invalid(
                    "instruments.chamber.options",
                    format!("[instruments.chamber] options: {}", e.message()),
                )
            };
            let (driver, defaults) = match r.driver.as_str() {
                "watlow-f4" => {
                    let o: WatlowOptions = options.try_into().map_err(options_error)?;
                    ctx.validated("chamber", o.validate())?;
                    (ChamberDriver::WatlowF4(o), WatlowF4::default_settings())
                }
                "ascii" => {
                    let o: AsciiChamberOptions = options.try_into().map_err(options_error)?;
                    ctx.validated("chamber", o.validate())?;
                    (ChamberDriver::Ascii(o), AsciiChamber::default_settings())
                }
                other => {
                    return Err(src.invalid(
                        "instruments.chamber.driver",
                        format!(
                            "[instruments.chamber] driver = \"{other}\": expected \"watlow-f4\" \
                             or \"ascii\""
                        ),
                    ))
                }
            };
            Some(ChamberConfig {
                port,
                settings: overlay(r.settings, defaults),
                driver,
            })
        }
    };

    let config = InstrumentsConfig {
        voltmeter_mode: mode,
        nplc: raw.nplc,
        samples_per_stop: raw.samples_per_stop,
        dmm_x,
        dmm_y,
        dmm_z,
        scanner,
        readout,
        stage,
        chamber,
    };
    check_combination(src, &config, stand, sim)?;
    Ok(config)
}

pub(super) fn check_combination(
    src: &Source<'_>,
    config: &InstrumentsConfig,
    stand: &StandConfig,
    sim: Option<&SimSettings>,
) -> Result<(), ConfigError> {
    let mode = config.voltmeter_mode;
    let mode_field = "instruments.voltmeter_mode";
    match mode {
        VoltmeterMode::ThreeDmm => {
            for (name, entry) in [
                ("dmm_x", &config.dmm_x),
                ("dmm_y", &config.dmm_y),
                ("dmm_z", &config.dmm_z),
            ] {
                if entry.is_none() {
                    return Err(src.invalid(
                        mode_field,
                        format!(
                            "[instruments] voltmeter_mode = \"three-dmm\" needs \
                             [instruments.{name}]"
                        ),
                    ));
                }
            }
            if config.scanner.is_some() {
                return Err(src.invalid(
                    "instruments.scanner",
                    "[instruments.scanner] is not used with voltmeter_mode = \"three-dmm\": \
                     remove it or set voltmeter_mode = \"scanner\""
                        .into(),
                ));
            }
        }
        VoltmeterMode::Scanner => {
            if config.scanner.is_none() {
                return Err(src.invalid(
                    mode_field,
                    "[instruments] voltmeter_mode = \"scanner\" needs [instruments.scanner]".into(),
                ));
            }
            for (name, entry) in [
                ("dmm_x", &config.dmm_x),
                ("dmm_y", &config.dmm_y),
                ("dmm_z", &config.dmm_z),
            ] {
                if entry.is_some() {
                    return Err(src.invalid(
                        &format!("instruments.{name}"),
                        format!(
                            "[instruments.{name}] is not used with voltmeter_mode = \"scanner\": \
                             remove it or set voltmeter_mode = \"three-dmm\""
                        ),
                    ));
                }
            }
        }
    }
    match stand.kind {
        StandKind::Motorised if config.stage.is_none() => {
            return Err(src.invalid(
                "stand.kind",
                "[stand] kind = \"motorised\" needs [instruments.stage]".into(),
            ))
        }
        StandKind::Manual if config.stage.is_some() => {
            return Err(src.invalid(
                "instruments.stage",
                "[instruments.stage] is not used with [stand] kind = \"manual\": remove it or \
                 set kind = \"motorised\""
                    .into(),
            ))
        }
        _ => {}
    }
    let ports = config.ports();
    for (i, (role, port)) in ports.iter().enumerate() {
        if let Some((other, _)) = ports[..i].iter().find(|(_, p)| p == port) {
            return Err(src.invalid(
                &format!("instruments.{}.port", role.name()),
                format!(
                    "[instruments.{}] port = \"{port}\" is also the port of \
                     [instruments.{}] (a port has one instrument)",
                    role.name(),
                    other.name()
                ),
            ));
        }
    }
    if let Some(sim) = sim {
        if !config.uses_sim() {
            return Err(src.invalid(
                "sim",
                "[sim] is present but no [instruments] port is \"sim:<role>\": remove [sim] or \
                 use the simulated ports"
                    .into(),
            ));
        }
        let has_stage = sim.bench.instruments.stage.is_some();
        if has_stage && stand.kind == StandKind::Manual {
            return Err(src.invalid(
                "stand.kind",
                "[stand] kind = \"manual\" but the simulated bench has a stage \
                 ([instruments.stage] in its config): set kind = \"motorised\""
                    .into(),
            ));
        }
    }
    Ok(())
}

pub(super) fn style_name(style: NdStyle) -> &'static str {
    match style {
        NdStyle::Nd28x => "nd28x",
        NdStyle::Nd1100 => "nd1100",
    }
}

pub(super) fn overlay(settings: Option<RawSettings>, defaults: PortSettings) -> PortSettings {
    match settings {
        Some(s) => s.over(defaults),
        None => defaults,
    }
}

pub(super) struct InstrumentCtx<'a> {
    pub(super) src: &'a Source<'a>,
    pub(super) doc: &'a toml::Table,
    pub(super) sim: Option<&'a SimSettings>,
}

impl InstrumentCtx<'_> {
    /// Parses `[instruments.<name>] port`; a `sim:` port must be one of `allowed` and
    /// present on the simulated bench.
    pub(super) fn port(
        &self,
        name: &str,
        text: &str,
        allowed: &[Role],
    ) -> Result<PortRef, ConfigError> {
        let field = format!("instruments.{name}.port");
        let port = PortRef::parse(text).map_err(|e| {
            self.src
                .invalid(&field, format!("[instruments.{name}] port: {e}"))
        })?;
        if let PortRef::Sim(role) = port {
            let Some(sim) = self.sim else {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] port = \"{port}\" is a simulated port, which \
                         needs a [sim] section"
                    ),
                ));
            };
            if !allowed.contains(&role) {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] port = \"{port}\" is the simulated {role}, not \
                         a {name}"
                    ),
                ));
            }
            if !sim_roles(&sim.bench).contains(&role) {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] port = \"{port}\": the simulated bench has no \
                         {role} (its instruments: {})",
                        sim_roles(&sim.bench)
                            .iter()
                            .map(|r| r.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(port)
    }

    /// True when `[instruments.<name>] options.<key>` is written in the file.
    pub(super) fn has_option(&self, name: &str, key: &str) -> bool {
        self.doc
            .get("instruments")
            .and_then(|v| v.get(name))
            .and_then(|v| v.get("options"))
            .and_then(|v| v.get(key))
            .is_some()
    }

    pub(super) fn validated(
        &self,
        name: &str,
        result: Result<(), String>,
    ) -> Result<(), ConfigError> {
        result.map_err(|reason| {
            self.src.invalid(
                &format!("instruments.{name}.options"),
                format!("[instruments.{name}] options: {reason}"),
            )
        })
    }
}
