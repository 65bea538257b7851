//! The kinds of instrument this crate drives, by their config/command-line names, with each
//! kind's default port settings and a way to open any of them with default driver options.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::ascii_chamber::{AsciiChamber, AsciiChamberOptions};
use crate::dmm34401a::{Dmm34401a, Dmm34401aOptions};
use crate::dmm34465a::{Dmm34465a, Dmm34465aOptions};
use crate::dmm3458a::{Dmm3458a, Dmm3458aOptions};
use crate::error::Result;
use crate::nd28x::{NdReadout, NdReadoutOptions};
use crate::nd_reply::NdStyle;
use crate::scanner34970a::{Scanner34970a, Scanner34970aOptions};
use crate::settings::{PortSettings, SettingsParseError};
use crate::smc100::{Smc100, Smc100Options};
use crate::traits::{AngleReadout, Chamber, Instrument, RotaryStage, Voltmeter};
use crate::watlow_f4::{WatlowF4, WatlowOptions};

/// An instrument kind; (de)serialised and parsed as its [`InstrumentKind::name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum InstrumentKind {
    /// HP/Agilent 34401A voltmeter: `dmm-34401a`.
    #[serde(rename = "dmm-34401a")]
    Dmm34401a,
    /// Keysight Truevolt 34465A (also 34470A, 34461A) voltmeter, on LAN: `dmm-34465a`.
    #[serde(rename = "dmm-34465a")]
    Dmm34465a,
    /// HP/Agilent/Keysight 3458A voltmeter (HP language), on GPIB: `dmm-3458a`.
    #[serde(rename = "dmm-3458a")]
    Dmm3458a,
    /// Agilent 34970A/34972A scanner: `scanner-34970a`.
    #[serde(rename = "scanner-34970a")]
    Scanner34970a,
    /// Heidenhain ND 28x angle readout: `readout-nd28x`.
    #[serde(rename = "readout-nd28x")]
    ReadoutNd28x,
    /// Heidenhain ND 1100 style angle readout (degrees, minutes, seconds): `readout-nd1100`.
    #[serde(rename = "readout-nd1100")]
    ReadoutNd1100,
    /// Newport SMC100 rotary stage: `stage-smc100`.
    #[serde(rename = "stage-smc100")]
    StageSmc100,
    /// Thermal chamber with a Watlow F4 controller (Modbus RTU): `chamber-watlow-f4`.
    #[serde(rename = "chamber-watlow-f4")]
    ChamberWatlowF4,
    /// Thermal chamber with a configurable ASCII interface: `chamber-ascii`.
    #[serde(rename = "chamber-ascii")]
    ChamberAscii,
}

impl InstrumentKind {
    /// Every kind, in a stable order.
    pub const ALL: [InstrumentKind; 9] = [
        InstrumentKind::Dmm34401a,
        InstrumentKind::Dmm34465a,
        InstrumentKind::Dmm3458a,
        InstrumentKind::Scanner34970a,
        InstrumentKind::ReadoutNd28x,
        InstrumentKind::ReadoutNd1100,
        InstrumentKind::StageSmc100,
        InstrumentKind::ChamberWatlowF4,
        InstrumentKind::ChamberAscii,
    ];

    /// The config and command-line name, e.g. `dmm-34401a`.
    pub fn name(self) -> &'static str {
        match self {
            InstrumentKind::Dmm34401a => "dmm-34401a",
            InstrumentKind::Dmm34465a => "dmm-34465a",
            InstrumentKind::Dmm3458a => "dmm-3458a",
            InstrumentKind::Scanner34970a => "scanner-34970a",
            InstrumentKind::ReadoutNd28x => "readout-nd28x",
            InstrumentKind::ReadoutNd1100 => "readout-nd1100",
            InstrumentKind::StageSmc100 => "stage-smc100",
            InstrumentKind::ChamberWatlowF4 => "chamber-watlow-f4",
            InstrumentKind::ChamberAscii => "chamber-ascii",
        }
    }

    /// The kind's default port settings.
    pub fn default_settings(self) -> PortSettings {
        match self {
            InstrumentKind::Dmm34401a => Dmm34401a::default_settings(),
            InstrumentKind::Dmm34465a => Dmm34465a::default_settings(),
            InstrumentKind::Dmm3458a => Dmm3458a::default_settings(),
            InstrumentKind::Scanner34970a => Scanner34970a::default_settings(),
            InstrumentKind::ReadoutNd28x => NdReadout::default_settings(NdStyle::Nd28x),
            InstrumentKind::ReadoutNd1100 => NdReadout::default_settings(NdStyle::Nd1100),
            InstrumentKind::StageSmc100 => Smc100::default_settings(),
            InstrumentKind::ChamberWatlowF4 => WatlowF4::default_settings(),
            InstrumentKind::ChamberAscii => AsciiChamber::default_settings(),
        }
    }

    /// Opens an instrument of this kind at `path` (a serial path or a VISA resource name)
    /// with `settings` and the driver's default options, running its set-up.
    pub fn open(self, path: &str, settings: PortSettings) -> Result<AnyInstrument> {
        Ok(match self {
            InstrumentKind::Dmm34401a => AnyInstrument::Voltmeter(Box::new(Dmm34401a::open(
                path,
                settings,
                Dmm34401aOptions::default(),
            )?)),
            InstrumentKind::Dmm34465a => AnyInstrument::Voltmeter(Box::new(Dmm34465a::open(
                path,
                settings,
                Dmm34465aOptions::default(),
            )?)),
            InstrumentKind::Dmm3458a => AnyInstrument::Voltmeter(Box::new(Dmm3458a::open(
                path,
                settings,
                Dmm3458aOptions::default(),
            )?)),
            InstrumentKind::Scanner34970a => AnyInstrument::Voltmeter(Box::new(
                Scanner34970a::open(path, settings, Scanner34970aOptions::default())?,
            )),
            InstrumentKind::ReadoutNd28x | InstrumentKind::ReadoutNd1100 => {
                let style = if self == InstrumentKind::ReadoutNd28x {
                    NdStyle::Nd28x
                } else {
                    NdStyle::Nd1100
                };
                let options = NdReadoutOptions {
                    style,
                    ..NdReadoutOptions::default()
                };
                AnyInstrument::Readout(Box::new(NdReadout::open(path, settings, options)?))
            }
            InstrumentKind::StageSmc100 => AnyInstrument::Stage(Box::new(Smc100::open(
                path,
                settings,
                Smc100Options::default(),
            )?)),
            InstrumentKind::ChamberWatlowF4 => AnyInstrument::Chamber(Box::new(WatlowF4::open(
                path,
                settings,
                WatlowOptions::default(),
            )?)),
            InstrumentKind::ChamberAscii => AnyInstrument::Chamber(Box::new(AsciiChamber::open(
                path,
                settings,
                AsciiChamberOptions::default(),
            )?)),
        })
    }
}

impl fmt::Display for InstrumentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for InstrumentKind {
    type Err = SettingsParseError;

    fn from_str(text: &str) -> std::result::Result<Self, Self::Err> {
        InstrumentKind::ALL
            .into_iter()
            .find(|kind| kind.name().eq_ignore_ascii_case(text.trim()))
            .ok_or_else(|| {
                let names: Vec<&str> = InstrumentKind::ALL.iter().map(|k| k.name()).collect();
                SettingsParseError::new(format!(
                    "unknown instrument kind \"{text}\" (expected one of {})",
                    names.join(", ")
                ))
            })
    }
}

/// An opened instrument of any kind, behind its trait.
pub enum AnyInstrument {
    /// A voltmeter or scanner.
    Voltmeter(Box<dyn Voltmeter>),
    /// An angle readout.
    Readout(Box<dyn AngleReadout>),
    /// A rotary stage.
    Stage(Box<dyn RotaryStage>),
    /// A thermal chamber's controller.
    Chamber(Box<dyn Chamber>),
}

impl AnyInstrument {
    /// The instrument's common interface.
    pub fn instrument(&self) -> &dyn Instrument {
        match self {
            AnyInstrument::Voltmeter(v) => v.as_ref(),
            AnyInstrument::Readout(r) => r.as_ref(),
            AnyInstrument::Stage(s) => s.as_ref(),
            AnyInstrument::Chamber(c) => c.as_ref(),
        }
    }

    /// One reading: volts for a voltmeter, the angle in degrees for a readout, the position
    /// in degrees for a stage, the process value in degrees Celsius for a chamber.
    pub fn read(&mut self) -> Result<Vec<f64>> {
        match self {
            AnyInstrument::Voltmeter(v) => v.read_volts(),
            AnyInstrument::Readout(r) => Ok(vec![r.read_deg()?]),
            AnyInstrument::Stage(s) => Ok(vec![s.position_deg()?]),
            AnyInstrument::Chamber(c) => Ok(vec![c.read_temperature_c()?]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::{FlowControl, Framing};

    #[test]
    fn names_round_trip() {
        for kind in InstrumentKind::ALL {
            assert_eq!(kind.name().parse::<InstrumentKind>().unwrap(), kind);
            let json = serde_json::to_string(&kind).unwrap();
            assert_eq!(json, format!("\"{}\"", kind.name()));
        }
        let error = "dmm".parse::<InstrumentKind>().unwrap_err().to_string();
        assert!(error.contains("dmm-34401a"), "{error}");
    }

    #[test]
    fn default_settings_per_kind() {
        let dmm = InstrumentKind::Dmm34401a.default_settings();
        assert_eq!(
            (dmm.baud, dmm.framing, dmm.flow),
            (9600, Framing::SEVEN_EVEN_TWO, FlowControl::DtrDsr)
        );
        let scanner = InstrumentKind::Scanner34970a.default_settings();
        assert_eq!(
            (scanner.baud, scanner.framing, scanner.flow),
            (9600, Framing::EIGHT_NONE_ONE, FlowControl::None)
        );
        assert_eq!(
            InstrumentKind::ReadoutNd28x.default_settings().framing,
            Framing::SEVEN_EVEN_TWO
        );
        assert_eq!(
            InstrumentKind::ReadoutNd1100.default_settings().framing,
            Framing::EIGHT_NONE_ONE
        );
        let stage = InstrumentKind::StageSmc100.default_settings();
        assert_eq!(
            (stage.baud, stage.framing, stage.flow),
            (57600, Framing::EIGHT_NONE_ONE, FlowControl::XonXoff)
        );
        for kind in [
            InstrumentKind::ChamberWatlowF4,
            InstrumentKind::ChamberAscii,
        ] {
            let chamber = kind.default_settings();
            assert_eq!(
                (chamber.baud, chamber.framing, chamber.flow),
                (9600, Framing::EIGHT_NONE_ONE, FlowControl::None)
            );
        }
        assert_eq!(
            "chamber-watlow-f4".parse::<InstrumentKind>().unwrap(),
            InstrumentKind::ChamberWatlowF4
        );
    }
}
