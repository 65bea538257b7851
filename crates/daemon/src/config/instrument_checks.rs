//! `[instruments]` built and checked: each instrument's table over `[instruments.defaults]`,
//! its port resolved, and the combination of meters, readout, stage and chamber checked
//! against the stand.

use super::error::ConfigError;
use super::instruments::{
    ChamberConfig, ChamberDriver, DmmConfig, DmmDriver, GpibAdapterRef, InstrumentsConfig, PortRef,
    RawDmm, RawInstruments, RawSettings, ReadoutConfig, ScannerConfig, StageConfig, VoltmeterMode,
};
use super::prelude::*;
use super::sim::{sim_roles, SimSettings};
use super::source::Source;
use super::stand::{StandConfig, StandKind};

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
                if ctx.has_option(name, "nplc") {
                    return Err(src.invalid(
                        &format!("instruments.{name}.options.nplc"),
                        format!(
                            "[instruments.{name}] options.nplc: set nplc in [instruments] \
                             (it applies to every voltmeter)"
                        ),
                    ));
                }
                Some(ctx.dmm(name, r, raw.nplc, raw.samples_per_stop)?)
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
        self.port_at(name, "port", text, allowed)
    }

    /// [`InstrumentCtx::port`] for the key `key` (`port`, `resource`, `gpib_adapter`).
    pub(super) fn port_at(
        &self,
        name: &str,
        key: &str,
        text: &str,
        allowed: &[Role],
    ) -> Result<PortRef, ConfigError> {
        let field = format!("instruments.{name}.{key}");
        let port = PortRef::parse(text).map_err(|e| {
            self.src
                .invalid(&field, format!("[instruments.{name}] {key}: {e}"))
        })?;
        if let PortRef::Device(text) = &port {
            if let Err(e) = text.parse::<trical_instruments::Resource>() {
                return Err(self
                    .src
                    .invalid(&field, format!("[instruments.{name}] {key}: {e}")));
            }
        }
        if let PortRef::Sim(role) = port {
            let Some(sim) = self.sim else {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] {key} = \"{port}\" is a simulated port, which \
                         needs a [sim] section"
                    ),
                ));
            };
            if !allowed.contains(&role) {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] {key} = \"{port}\" is the simulated {role}, not \
                         a {name}"
                    ),
                ));
            }
            if !sim_roles(&sim.bench).contains(&role) {
                return Err(self.src.invalid(
                    &field,
                    format!(
                        "[instruments.{name}] {key} = \"{port}\": the simulated bench has no \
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

    /// One voltmeter's table: its kind, where it is (`port` or `resource`, and for GPIB the
    /// adapter), its settings over the kind's defaults, its options with `nplc` and `samples`.
    pub(super) fn dmm(
        &self,
        name: &str,
        raw: RawDmm,
        nplc: f64,
        samples: u32,
    ) -> Result<DmmConfig, ConfigError> {
        let field = |key: &str| format!("instruments.{name}.{key}");
        let kind_text = raw.kind.as_deref().unwrap_or("dmm-34401a");
        let kind = match kind_text.parse::<InstrumentKind>() {
            Ok(
                k @ (InstrumentKind::Dmm34401a
                | InstrumentKind::Dmm34465a
                | InstrumentKind::Dmm3458a),
            ) => k,
            _ => {
                return Err(self.src.invalid(
                    &field("kind"),
                    format!(
                        "[instruments.{name}] kind = \"{kind_text}\": a voltmeter is \
                         dmm-34401a, dmm-34465a (also 34470A, 34461A) or dmm-3458a"
                    ),
                ))
            }
        };
        let (key, text) = match (&raw.port, &raw.resource) {
            (Some(port), None) => ("port", port),
            (None, Some(resource)) => ("resource", resource),
            (Some(_), Some(_)) => {
                return Err(self.src.invalid(
                    &field("resource"),
                    format!("[instruments.{name}] has both port and resource: give one"),
                ))
            }
            (None, None) => {
                return Err(self.src.invalid(
                    &field("port"),
                    format!(
                        "[instruments.{name}] needs port = \"/dev/ttyUSB0\" or a resource such \
                         as resource = \"TCPIP::192.168.1.20::5025::SOCKET\""
                    ),
                ))
            }
        };
        let port = self.port_at(name, key, text, &[Role::DmmX, Role::DmmY, Role::DmmZ])?;
        let is_gpib = match &port {
            PortRef::Device(text) => matches!(
                text.parse::<trical_instruments::Resource>(),
                Ok(trical_instruments::Resource::Gpib { .. })
            ),
            PortRef::Sim(_) => self
                .sim
                .is_some_and(|sim| sim.bench.instruments.voltmeters == Voltmeters::Three3458a),
        };
        let gpib_adapter = match (&raw.gpib_adapter, is_gpib) {
            (Some(text), true) => {
                let (kind_name, adapter_port) = text.split_once(':').unwrap_or(("", ""));
                let adapter_kind = match kind_name.to_ascii_lowercase().as_str() {
                    "prologix" => GpibAdapterKind::Prologix,
                    "ar488" => GpibAdapterKind::Ar488,
                    _ => {
                        return Err(self.src.invalid(
                            &field("gpib_adapter"),
                            format!(
                                "[instruments.{name}] gpib_adapter = \"{text}\": expected \
                                 prologix:<serial port> or ar488:<serial port>"
                            ),
                        ))
                    }
                };
                Some(GpibAdapterRef {
                    kind: adapter_kind,
                    port: self.port_at(name, "gpib_adapter", adapter_port, &[Role::GpibAdapter])?,
                })
            }
            (None, true) => {
                return Err(self.src.invalid(
                    &field("gpib_adapter"),
                    format!(
                        "[instruments.{name}] {key} = \"{text}\" is on GPIB: it needs \
                         gpib_adapter = \"prologix:/dev/ttyUSB0\" (or ar488:)"
                    ),
                ))
            }
            (Some(_), false) => {
                return Err(self.src.invalid(
                    &field("gpib_adapter"),
                    format!(
                        "[instruments.{name}] gpib_adapter is only for a GPIB::ADDR::INSTR resource"
                    ),
                ))
            }
            (None, false) => None,
        };
        let options = toml::Value::Table(raw.options.unwrap_or_default());
        let options_error = |e: toml::de::Error| {
            self.src.invalid(
                &field("options"),
                format!("[instruments.{name}] options for {kind}: {}", e.message()),
            )
        };
        let driver = match kind {
            InstrumentKind::Dmm34465a => {
                DmmDriver::Dmm34465a(options.try_into().map_err(options_error)?)
            }
            InstrumentKind::Dmm3458a => {
                DmmDriver::Dmm3458a(options.try_into().map_err(options_error)?)
            }
            _ => DmmDriver::Dmm34401a(options.try_into().map_err(options_error)?),
        }
        .with_integration(nplc, samples);
        self.validated(name, driver.validate())?;
        Ok(DmmConfig {
            port,
            gpib_adapter,
            settings: overlay(raw.settings, driver.default_settings()),
            driver,
        })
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
