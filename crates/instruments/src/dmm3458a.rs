//! Driver of the HP/Agilent/Keysight 3458A multimeter measuring DC volts, in its own HP
//! language (not SCPI), usually on GPIB (`GPIB::22::INSTR` through a Prologix or AR488
//! adapter).
//!
//! Syntax from the 3458A User's Guide, chapter 6 "Command Reference": `PRESET NORM`, `ID?`
//! (`HP3458A`), `END ALWAYS` (EOI with the last byte of every reading), `OFORMAT DREAL` (each
//! reading an 8-byte IEEE double, most significant byte first) or `OFORMAT ASCII`
//! (`-1.234567890E-01` and CR LF), `DCV <range>`, `NPLC <n>`, `AZERO ON|OFF|ONCE`,
//! `NRDGS <n>,AUTO`, `TRIG AUTO`, `TARM HOLD` / `TARM SGL`, `ERR?` (the error register: 0 when
//! clear) and `AUXERR?` (the auxiliary error register).
//!
//! Set-up, re-sent after every reconnect: `PRESET NORM`, `ID?`, then
//! [`Dmm3458aOptions::configuration_commands`], then `ERR?` (and `AUXERR?` when it is not 0).
//! A reading: `TARM SGL` (arm once: `NRDGS` readings, each triggered at once), then the readings
//! as they come: 8 bytes each in `DREAL`, a line each in `ASCII`.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::{Error, InstrumentCode, Result};
use crate::scpi::{self, format_number, AutoZero};
use crate::settings::{FlowControl, Framing, LineFraming, PortSettings};
use crate::traits::{Instrument, Voltmeter};
use crate::transport::Transport;

/// The identities this driver accepts from `ID?`.
pub const DMM_3458A_MODELS: &[&str] = &["HP3458A", "3458A"];

/// How readings travel from the 3458A.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputFormat {
    /// `OFORMAT DREAL`: 8 bytes a reading.
    Dreal,
    /// `OFORMAT ASCII`: a text line a reading.
    Ascii,
}

/// How the 3458A is configured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dmm3458aOptions {
    /// DC voltage range in volts (`DCV <range>`): 0.1, 1, 10, 100 or 1000. Default 10.
    pub range_v: f64,
    /// Integration time in power-line cycles (`NPLC`): 0 .. 1000. Default 10.
    pub nplc: f64,
    /// Auto-zero (`AZERO`). Default on.
    pub auto_zero: AutoZero,
    /// Readings per arm (`NRDGS <n>,AUTO`), 1..=16777215 (a block of the daemon: at most 50000).
    /// Default 1.
    pub samples: u32,
    /// How readings travel. Default DREAL.
    pub format: OutputFormat,
    /// Timeout of the readings in ms; `None` (the default) allows the port's timeout plus the
    /// integration time of every sample (at 50 Hz, doubled for auto-zero).
    pub read_timeout_ms: Option<u64>,
    /// Line framing. Default: commands end in `\n`, replies in `\r\n`.
    pub line: LineFraming,
}

impl Default for Dmm3458aOptions {
    fn default() -> Self {
        Dmm3458aOptions {
            range_v: 10.0,
            nplc: 10.0,
            auto_zero: AutoZero::On,
            samples: 1,
            format: OutputFormat::Dreal,
            read_timeout_ms: None,
            line: LineFraming::newline(),
        }
    }
}

impl Dmm3458aOptions {
    /// Checks the options; the reason of the first problem found.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if ![0.1, 1.0, 10.0, 100.0, 1000.0].contains(&self.range_v) {
            return Err(format!(
                "range_v must be 0.1, 1, 10, 100 or 1000 V, got {}",
                self.range_v
            ));
        }
        if !(self.nplc.is_finite() && self.nplc > 0.0 && self.nplc <= 1000.0) {
            return Err(format!("nplc must be within (0, 1000], got {}", self.nplc));
        }
        if !(1..=50_000).contains(&self.samples) {
            return Err(format!("samples must be 1..=50000, got {}", self.samples));
        }
        Ok(())
    }

    /// The configuration commands of the set-up, in order (between `ID?` and `ERR?`).
    pub fn configuration_commands(&self) -> Vec<String> {
        vec![
            "END ALWAYS".to_owned(),
            format!(
                "OFORMAT {}",
                match self.format {
                    OutputFormat::Dreal => "DREAL",
                    OutputFormat::Ascii => "ASCII",
                }
            ),
            format!("DCV {}", format_number(self.range_v)),
            format!("NPLC {}", format_number(self.nplc)),
            format!("AZERO {}", self.auto_zero.scpi()),
            format!("NRDGS {},AUTO", self.samples),
            "TRIG AUTO".to_owned(),
            "TARM HOLD".to_owned(),
        ]
    }

    /// The timeout of one arm's readings given the port's timeout.
    pub fn read_timeout(&self, port_timeout_ms: u64) -> Duration {
        let ms = self.read_timeout_ms.unwrap_or_else(|| {
            let zero = if self.auto_zero == AutoZero::On {
                2.0
            } else {
                1.0
            };
            let per_sample_ms = self.nplc * 20.0 * zero + 5.0;
            port_timeout_ms.saturating_add((per_sample_ms * f64::from(self.samples)).ceil() as u64)
        });
        Duration::from_millis(ms)
    }
}

/// A 3458A, set up and ready to read.
#[derive(Debug)]
pub struct Dmm3458a {
    transport: Transport,
    options: Dmm3458aOptions,
    identity: Option<String>,
}

/// Parses the 3458A's register answers (`ERR?`, `AUXERR?`): a decimal integer.
pub fn parse_register(reply: &[u8]) -> std::result::Result<u32, crate::error::ReplyError> {
    let text = scpi::reply_text(reply)?;
    text.trim()
        .trim_start_matches('+')
        .parse()
        .map_err(|_| crate::error::ReplyError::garbled(format!("{text:?} is not a register value")))
}

/// Parses one ASCII reading of the 3458A (`-1.234567890E-01`); an overload (`+1.0E+38`) is
/// [`crate::error::ReplyError::Overload`] at `index`.
pub fn parse_ascii_reading(
    reply: &[u8],
    index: usize,
) -> std::result::Result<f64, crate::error::ReplyError> {
    let text = scpi::reply_text(reply)?;
    scpi::parse_reading_number(text, index).map_err(|e| match e {
        crate::error::ReplyError::Garbled(_)
            if text.trim().parse::<f64>().is_ok_and(|v| v.abs() >= 1e37) =>
        {
            crate::error::ReplyError::Overload { index }
        }
        other => other,
    })
}

/// Decodes one `DREAL` reading; an overload (`1.0E+38`) is an overload at `index`.
pub fn decode_dreal(
    bytes: &[u8],
    index: usize,
) -> std::result::Result<f64, crate::error::ReplyError> {
    let array: [u8; 8] = bytes.try_into().map_err(|_| {
        crate::error::ReplyError::garbled(format!(
            "a DREAL reading is 8 bytes, got {}",
            bytes.len()
        ))
    })?;
    let value = f64::from_be_bytes(array);
    if value.is_finite() && value.abs() >= 1e37 {
        return Err(crate::error::ReplyError::Overload { index });
    }
    scpi::check_reading(value, index)
}

impl Dmm3458a {
    /// Settings for the adapter's port (a virtual COM port: the values are unused), 2 s timeout.
    pub fn default_settings() -> PortSettings {
        PortSettings::new(115_200, Framing::EIGHT_NONE_ONE, FlowControl::None).with_timeout_ms(2000)
    }

    /// Opens `resource` (e.g. `GPIB::22::INSTR` with `settings.gpib_adapter`) and runs the
    /// set-up.
    pub fn open(resource: &str, settings: PortSettings, options: Dmm3458aOptions) -> Result<Self> {
        options.validate().map_err(|reason| Error::Config {
            port: resource.to_owned(),
            reason,
        })?;
        let transport = Transport::open(resource, settings, options.line.clone())?;
        let mut dmm = Dmm3458a {
            transport,
            options,
            identity: None,
        };
        dmm.setup()?;
        Ok(dmm)
    }

    /// Runs the set-up sequence again (see the module docs) and keeps the identity.
    pub fn setup(&mut self) -> Result<()> {
        self.transport.discard_input()?;
        self.transport.write_line("PRESET NORM")?;
        let reply = self.transport.query("ID?")?;
        let identity = scpi::reply_text(&reply)
            .map_err(|e| e.at(self.transport.path(), "ID?", &reply))?
            .to_owned();
        if !DMM_3458A_MODELS
            .iter()
            .any(|m| m.eq_ignore_ascii_case(&identity))
        {
            return Err(Error::WrongIdentity {
                port: self.transport.path().to_owned(),
                expected: DMM_3458A_MODELS.join(" or "),
                got: identity,
            });
        }
        for command in self.options.configuration_commands() {
            self.transport.write_line(&command)?;
        }
        self.check_errors("set-up")?;
        tracing::info!(port = %self.transport.path(), %identity, "set up");
        self.identity = Some(identity);
        Ok(())
    }

    /// `ERR?`; when not 0, `AUXERR?` too, and an [`Error::Instrument`] naming both registers.
    fn check_errors(&mut self, after: &str) -> Result<()> {
        let path = self.transport.path().to_owned();
        let reply = self.transport.query("ERR?")?;
        let error = parse_register(&reply).map_err(|e| e.at(&path, "ERR?", &reply))?;
        if error == 0 {
            return Ok(());
        }
        let aux_reply = self.transport.query("AUXERR?")?;
        let aux = parse_register(&aux_reply).map_err(|e| e.at(&path, "AUXERR?", &aux_reply))?;
        Err(Error::Instrument {
            port: path,
            command: after.to_owned(),
            code: InstrumentCode::Scpi(i32::try_from(error).unwrap_or(i32::MAX)),
            text: format!("error register {error}, auxiliary error register {aux} (3458A User's Guide, ERR? and AUXERR?)"),
        })
    }

    /// The options the driver was opened with.
    pub fn options(&self) -> &Dmm3458aOptions {
        &self.options
    }
}

impl Instrument for Dmm3458a {
    fn port(&self) -> &str {
        self.transport.path()
    }

    fn identity(&self) -> Option<&str> {
        self.identity.as_deref()
    }

    fn reconnect(&mut self) -> Result<()> {
        self.identity = None;
        self.transport.reopen()?;
        self.setup()
    }
}

impl Voltmeter for Dmm3458a {
    fn read_volts(&mut self) -> Result<Vec<f64>> {
        let timeout = self
            .options
            .read_timeout(self.transport.settings().timeout_ms);
        let deadline = std::time::Instant::now() + timeout;
        let path = self.transport.path().to_owned();
        self.transport.discard_input()?;
        self.transport.write_line("TARM SGL")?;
        let mut volts = Vec::with_capacity(self.options.samples as usize);
        for index in 0..self.options.samples as usize {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let value = match self.options.format {
                OutputFormat::Dreal => {
                    let bytes = self.transport.read_exact_within("TARM SGL", 8, left)?;
                    decode_dreal(&bytes, index).map_err(|e| e.at(&path, "TARM SGL", &bytes))?
                }
                OutputFormat::Ascii => {
                    let line = self.transport.read_line_within("TARM SGL", left)?;
                    parse_ascii_reading(&line, index).map_err(|e| e.at(&path, "TARM SGL", &line))?
                }
            };
            volts.push(value);
        }
        Ok(volts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ReplyError;

    #[test]
    fn default_configuration_commands() {
        assert_eq!(
            Dmm3458aOptions::default().configuration_commands(),
            [
                "END ALWAYS",
                "OFORMAT DREAL",
                "DCV 10",
                "NPLC 10",
                "AZERO ON",
                "NRDGS 1,AUTO",
                "TRIG AUTO",
                "TARM HOLD"
            ]
        );
    }

    #[test]
    fn parses_readings_and_registers() {
        assert_eq!(parse_register(b"0\r\n").unwrap(), 0);
        assert_eq!(parse_register(b"+16\r\n").unwrap(), 16);
        assert!(parse_register(b"X").is_err());
        assert_eq!(
            parse_ascii_reading(b"-1.234567890E-01\r\n", 0).unwrap(),
            -0.123456789
        );
        assert_eq!(
            parse_ascii_reading(b" 1.000000000E+38\r\n", 2),
            Err(ReplyError::Overload { index: 2 })
        );
        assert_eq!(decode_dreal(&0.5f64.to_be_bytes(), 0).unwrap(), 0.5);
        assert_eq!(
            decode_dreal(&1e38f64.to_be_bytes(), 1),
            Err(ReplyError::Overload { index: 1 })
        );
        assert!(decode_dreal(&f64::NAN.to_be_bytes(), 0).is_err());
        assert!(decode_dreal(&[0; 7], 0).is_err());
    }

    #[test]
    fn validates_options() {
        assert!(Dmm3458aOptions::default().validate().is_ok());
        for bad in [
            Dmm3458aOptions {
                range_v: 3.0,
                ..Default::default()
            },
            Dmm3458aOptions {
                nplc: 0.0,
                ..Default::default()
            },
            Dmm3458aOptions {
                samples: 0,
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
