//! Serial port settings: baud, character framing (`8N1`, `7E2`, ...), flow control, timeouts,
//! and the line framing (terminators) of a protocol.
//!
//! [`PortSettings`] and [`LineFraming`] are serde-(de)serialisable so a daemon's TOML config
//! can embed them; framing and flow control (de)serialise as their usual short strings:
//!
//! ```
//! use trical_instruments::{FlowControl, Framing, PortSettings};
//!
//! let settings: PortSettings =
//!     serde_json::from_str(r#"{"baud": 9600, "framing": "7E2", "flow": "dtr-dsr"}"#).unwrap();
//! assert_eq!(settings.framing, "7E2".parse::<Framing>().unwrap());
//! assert_eq!(settings.flow, FlowControl::DtrDsr);
//! assert_eq!(settings.timeout_ms, 1000);
//! ```

use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Number of data bits per character.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataBits {
    /// 5 data bits.
    Five,
    /// 6 data bits.
    Six,
    /// 7 data bits.
    Seven,
    /// 8 data bits.
    Eight,
}

impl DataBits {
    /// The number of bits, 5..=8.
    pub fn count(self) -> u8 {
        match self {
            DataBits::Five => 5,
            DataBits::Six => 6,
            DataBits::Seven => 7,
            DataBits::Eight => 8,
        }
    }
}

/// Parity bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Parity {
    /// No parity bit (`N`).
    None,
    /// Even parity (`E`).
    Even,
    /// Odd parity (`O`).
    Odd,
}

impl Parity {
    /// The usual one-letter name: `N`, `E` or `O`.
    pub fn letter(self) -> char {
        match self {
            Parity::None => 'N',
            Parity::Even => 'E',
            Parity::Odd => 'O',
        }
    }
}

/// Number of stop bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StopBits {
    /// One stop bit.
    One,
    /// Two stop bits.
    Two,
}

/// Character framing: data bits, parity, stop bits; written and parsed as `8N1`, `7E2`, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Framing {
    /// Data bits per character.
    pub data_bits: DataBits,
    /// Parity.
    pub parity: Parity,
    /// Stop bits.
    pub stop_bits: StopBits,
}

impl Framing {
    /// `8N1`: 8 data bits, no parity, 1 stop bit.
    pub const EIGHT_NONE_ONE: Framing = Framing {
        data_bits: DataBits::Eight,
        parity: Parity::None,
        stop_bits: StopBits::One,
    };
    /// `7E2`: 7 data bits, even parity, 2 stop bits.
    pub const SEVEN_EVEN_TWO: Framing = Framing {
        data_bits: DataBits::Seven,
        parity: Parity::Even,
        stop_bits: StopBits::Two,
    };
}

impl fmt::Display for Framing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let stop = match self.stop_bits {
            StopBits::One => 1,
            StopBits::Two => 2,
        };
        write!(
            f,
            "{}{}{}",
            self.data_bits.count(),
            self.parity.letter(),
            stop
        )
    }
}

/// A framing or flow-control string that could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SettingsParseError(String);

impl SettingsParseError {
    /// An error with the given message.
    pub fn new(message: impl Into<String>) -> Self {
        SettingsParseError(message.into())
    }
}

impl FromStr for Framing {
    type Err = SettingsParseError;

    /// Parses `<data bits 5-8><parity N|E|O><stop bits 1|2>`, case-insensitive, e.g. `7e2`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = |why: &str| {
            SettingsParseError(format!(
                "invalid framing \"{text}\": {why} (expected e.g. 8N1 or 7E2)"
            ))
        };
        let chars: Vec<char> = text.trim().chars().collect();
        if chars.len() != 3 {
            return Err(bad("not three characters"));
        }
        let data_bits = match chars[0] {
            '5' => DataBits::Five,
            '6' => DataBits::Six,
            '7' => DataBits::Seven,
            '8' => DataBits::Eight,
            _ => return Err(bad("data bits must be 5, 6, 7 or 8")),
        };
        let parity = match chars[1].to_ascii_uppercase() {
            'N' => Parity::None,
            'E' => Parity::Even,
            'O' => Parity::Odd,
            'M' | 'S' => return Err(bad("mark and space parity are not supported")),
            _ => return Err(bad("parity must be N, E or O")),
        };
        let stop_bits = match chars[2] {
            '1' => StopBits::One,
            '2' => StopBits::Two,
            _ => return Err(bad("stop bits must be 1 or 2")),
        };
        Ok(Framing {
            data_bits,
            parity,
            stop_bits,
        })
    }
}

impl TryFrom<String> for Framing {
    type Error = SettingsParseError;
    fn try_from(text: String) -> Result<Self, Self::Error> {
        text.parse()
    }
}

impl From<Framing> for String {
    fn from(framing: Framing) -> String {
        framing.to_string()
    }
}

/// Flow control; (de)serialised and parsed as `none`, `rts-cts`, `dtr-dsr`, `xon-xoff`.
///
/// `DtrDsr` is emulated by the transport (the serial library has no DTR/DSR flow control):
/// DTR is asserted on open, and before each write the transport waits, at most
/// [`PortSettings::dsr_wait_ms`], for DSR. Where the modem lines cannot be read (a
/// pseudo-terminal answers `ENOTTY`), DSR is treated as not supported and writes never wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowControl {
    /// No flow control.
    None,
    /// Hardware flow control on RTS/CTS.
    RtsCts,
    /// DTR/DSR handshake, emulated (see the type's docs).
    DtrDsr,
    /// Software flow control with XON/XOFF characters.
    XonXoff,
}

impl FlowControl {
    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            FlowControl::None => "none",
            FlowControl::RtsCts => "rts-cts",
            FlowControl::DtrDsr => "dtr-dsr",
            FlowControl::XonXoff => "xon-xoff",
        }
    }
}

impl fmt::Display for FlowControl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for FlowControl {
    type Err = SettingsParseError;

    /// Parses `none`, `rts-cts`, `dtr-dsr` or `xon-xoff` (case-insensitive, `_` accepted for
    /// `-`).
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text.trim().to_ascii_lowercase().replace('_', "-").as_str() {
            "none" => Ok(FlowControl::None),
            "rts-cts" => Ok(FlowControl::RtsCts),
            "dtr-dsr" => Ok(FlowControl::DtrDsr),
            "xon-xoff" => Ok(FlowControl::XonXoff),
            _ => Err(SettingsParseError(format!(
                "invalid flow control \"{text}\" (expected none, rts-cts, dtr-dsr or xon-xoff)"
            ))),
        }
    }
}

fn default_timeout_ms() -> u64 {
    1000
}

fn default_dsr_wait_ms() -> u64 {
    500
}

fn default_reconnect_delay_ms() -> u64 {
    200
}

/// Everything needed to open a serial port, except its path.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSettings {
    /// Baud rate, e.g. 9600.
    pub baud: u32,
    /// Character framing, e.g. `7E2`.
    pub framing: Framing,
    /// Flow control.
    pub flow: FlowControl,
    /// Timeout of every read (one reply line), in milliseconds. Default 1000.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// With [`FlowControl::DtrDsr`]: how long a write waits for DSR, in milliseconds.
    /// Default 500.
    #[serde(default = "default_dsr_wait_ms")]
    pub dsr_wait_ms: u64,
    /// How long a reconnect waits between closing and reopening, in milliseconds. Default 200.
    #[serde(default = "default_reconnect_delay_ms")]
    pub reconnect_delay_ms: u64,
    /// For a `GPIB::ADDR::INSTR` resource: the adapter it goes through,
    /// `prologix:<serial port>` or `ar488:<serial port>` (see [`crate::resource::GpibAdapter`]).
    /// Unused by every other connection. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gpib_adapter: Option<String>,
}

impl PortSettings {
    /// Settings with the given line parameters and the default timeouts.
    pub fn new(baud: u32, framing: Framing, flow: FlowControl) -> Self {
        PortSettings {
            baud,
            framing,
            flow,
            timeout_ms: default_timeout_ms(),
            dsr_wait_ms: default_dsr_wait_ms(),
            reconnect_delay_ms: default_reconnect_delay_ms(),
            gpib_adapter: None,
        }
    }

    /// The same settings with another read timeout.
    pub fn with_timeout_ms(mut self, timeout_ms: u64) -> Self {
        self.timeout_ms = timeout_ms;
        self
    }

    /// The read timeout as a [`Duration`].
    pub fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms)
    }
}

/// How a protocol frames its lines: what ends each command sent, and what ends each reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineFraming {
    /// Appended to every command written with [`crate::Transport::write_line`], e.g. `"\n"`.
    pub write_terminator: String,
    /// Ends every reply line, e.g. `"\n"` or `"\r\n"`. It must not be empty. A read line has
    /// the terminator removed, and then one trailing `\r` if any, so `"\n"` accepts replies
    /// ending in `\r\n` or `\n`.
    pub read_terminator: String,
}

impl LineFraming {
    /// Commands end in `\n`; replies end in `\n` or `\r\n` (SCPI over RS-232).
    pub fn newline() -> Self {
        LineFraming {
            write_terminator: "\n".into(),
            read_terminator: "\n".into(),
        }
    }

    /// Commands end in `\r\n`; replies end in `\r\n` (or `\n`).
    pub fn crlf() -> Self {
        LineFraming {
            write_terminator: "\r\n".into(),
            read_terminator: "\n".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_framings() {
        for text in ["8N1", "7E2", "7O1", "5N2", "6E1"] {
            let framing: Framing = text.parse().unwrap();
            assert_eq!(framing.to_string(), text);
        }
        assert_eq!("7e2".parse::<Framing>().unwrap(), Framing::SEVEN_EVEN_TWO);
        assert_eq!(" 8n1 ".parse::<Framing>().unwrap(), Framing::EIGHT_NONE_ONE);
    }

    #[test]
    fn rejects_bad_framings() {
        for text in ["", "8N", "9N1", "8X1", "8N3", "8M1", "8N1x", "8N1.5", "é81"] {
            let error = text.parse::<Framing>().unwrap_err();
            assert!(error.to_string().contains("invalid framing"), "{error}");
        }
    }

    #[test]
    fn parses_flow_names() {
        for flow in [
            FlowControl::None,
            FlowControl::RtsCts,
            FlowControl::DtrDsr,
            FlowControl::XonXoff,
        ] {
            assert_eq!(flow.name().parse::<FlowControl>().unwrap(), flow);
        }
        assert_eq!(
            "XON_XOFF".parse::<FlowControl>().unwrap(),
            FlowControl::XonXoff
        );
        assert!("hardware".parse::<FlowControl>().is_err());
    }

    #[test]
    fn settings_round_trip_through_serde() {
        let settings = PortSettings::new(57600, Framing::EIGHT_NONE_ONE, FlowControl::XonXoff);
        let json = serde_json::to_string(&settings).unwrap();
        assert!(json.contains("\"framing\":\"8N1\""), "{json}");
        assert!(json.contains("\"flow\":\"xon-xoff\""), "{json}");
        let back: PortSettings = serde_json::from_str(&json).unwrap();
        assert_eq!(back, settings);
    }

    #[test]
    fn serde_rejects_bad_strings_and_fields() {
        assert!(serde_json::from_str::<PortSettings>(
            r#"{"baud": 9600, "framing": "7X2", "flow": "none"}"#
        )
        .is_err());
        assert!(serde_json::from_str::<PortSettings>(
            r#"{"baud": 9600, "framing": "7E2", "flow": "dtr"}"#
        )
        .is_err());
        assert!(serde_json::from_str::<PortSettings>(
            r#"{"baud": 9600, "framing": "7E2", "flow": "none", "parity": "E"}"#
        )
        .is_err());
    }
}
