//! VISA resource names, the one way to name a connection (as pyvisa, NI-VISA and lab scripts
//! write them), parsed into a [`Resource`]. Pure: no I/O.
//!
//! | text | connection |
//! |---|---|
//! | `/dev/ttyUSB0`, `ASRL/dev/ttyUSB0::INSTR` | a serial port |
//! | `TCPIP[board]::HOST::PORT::SOCKET` | SCPI over a raw TCP socket (LF-terminated), e.g. port 5025 |
//! | `TCPIP[board]::HOST[::DEVICE]::INSTR` | VXI-11 (ONC RPC: portmapper on 111, then the core channel); `DEVICE` defaults to `inst0` |
//! | `USB[board]::VID::PID::SERIAL[::IFACE]::INSTR` | USBTMC; VID and PID in hex (`0x2A8D`) or decimal |
//! | `GPIB[board]::ADDR[::SAD]::INSTR` | GPIB through an adapter (see [`GpibAdapter`]) |
//!
//! Keywords are case-insensitive (`tcpip0::...`); the host keeps its case. A plain path (no
//! `::`) is a serial port, so every existing `port = "/dev/ttyUSB0"` keeps its meaning.

use std::fmt;
use std::str::FromStr;

/// The standard port of SCPI over a raw socket (LXI, IEC 61850's "SCPI-RAW").
pub const SCPI_RAW_PORT: u16 = 5025;

/// Where an instrument is connected.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Resource {
    /// A serial port by path.
    Serial {
        /// The device path, e.g. `/dev/ttyUSB0`.
        path: String,
    },
    /// A raw TCP socket (`TCPIP::HOST::PORT::SOCKET`).
    Socket {
        /// Host name or address.
        host: String,
        /// TCP port.
        port: u16,
    },
    /// VXI-11 (`TCPIP::HOST::DEVICE::INSTR`).
    Vxi11 {
        /// Host name or address.
        host: String,
        /// The device name of `create_link`, e.g. `inst0` or `gpib0,22`.
        device: String,
    },
    /// USBTMC (`USB::VID::PID::SERIAL::INSTR`).
    Usbtmc {
        /// Vendor id (Keysight: 0x2A8D).
        vendor_id: u16,
        /// Product id (34465A: 0x0101).
        product_id: u16,
        /// The device's serial number string.
        serial: String,
    },
    /// A GPIB instrument (`GPIB::ADDR::INSTR`), reached through a [`GpibAdapter`].
    Gpib {
        /// Primary address, 0..=30.
        address: u8,
        /// Secondary address, 96..=126 as Prologix writes it, when there is one.
        secondary: Option<u8>,
    },
}

/// A resource name that cannot be parsed: the text and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("resource \"{text}\": {reason}")]
pub struct ResourceError {
    /// The text as given.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

fn bad(text: &str, reason: impl Into<String>) -> ResourceError {
    ResourceError {
        text: text.to_owned(),
        reason: reason.into(),
    }
}

/// Splits a keyword with an optional board number (`TCPIP0`) into the keyword, upper-cased.
fn keyword(field: &str) -> String {
    field
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .to_ascii_uppercase()
}

fn parse_id(text: &str, field: &str, what: &str) -> Result<u16, ResourceError> {
    let parsed = match field
        .strip_prefix("0x")
        .or_else(|| field.strip_prefix("0X"))
    {
        Some(hex) => u16::from_str_radix(hex, 16),
        None => field.parse(),
    };
    parsed.map_err(|_| bad(text, format!("{what} \"{field}\" is not a 16-bit number")))
}

impl FromStr for Resource {
    type Err = ResourceError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let trimmed = text.trim();
        if trimmed.is_empty() {
            return Err(bad(text, "empty"));
        }
        if !trimmed.contains("::") {
            return Ok(Resource::Serial {
                path: trimmed.to_owned(),
            });
        }
        let fields: Vec<&str> = trimmed.split("::").map(str::trim).collect();
        if fields.iter().any(|f| f.is_empty()) {
            return Err(bad(text, "an empty field between \"::\""));
        }
        let class = fields
            .last()
            .map(|c| c.to_ascii_uppercase())
            .unwrap_or_default();
        let asrl = fields[0]
            .get(..4)
            .is_some_and(|k| k.eq_ignore_ascii_case("ASRL"));
        let head = if asrl {
            "ASRL".to_owned()
        } else {
            keyword(fields[0])
        };
        match (head.as_str(), class.as_str(), fields.len()) {
            ("ASRL", "INSTR", 2) => {
                let path = &fields[0][4..];
                if path.is_empty() || path.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(bad(
                        text,
                        "give the serial port's path (ASRL/dev/ttyUSB0::INSTR): port numbers are Windows names",
                    ));
                }
                Ok(Resource::Serial {
                    path: path.to_owned(),
                })
            }
            ("TCPIP", "SOCKET", 4) => {
                let port = fields[2]
                    .parse()
                    .map_err(|_| bad(text, format!("port \"{}\" is not 1..=65535", fields[2])))?;
                if port == 0 {
                    return Err(bad(text, "port 0 is not a TCP port"));
                }
                Ok(Resource::Socket {
                    host: fields[1].to_owned(),
                    port,
                })
            }
            ("TCPIP", "INSTR", 3 | 4) => Ok(Resource::Vxi11 {
                host: fields[1].to_owned(),
                device: fields.get(3).map_or("inst0", |_| fields[2]).to_owned(),
            }),
            ("USB", "INSTR", 5 | 6) => Ok(Resource::Usbtmc {
                vendor_id: parse_id(text, fields[1], "the vendor id")?,
                product_id: parse_id(text, fields[2], "the product id")?,
                serial: fields[3].to_owned(),
            }),
            ("GPIB", "INSTR", 3 | 4) => {
                let address: u8 = fields[1]
                    .parse()
                    .ok()
                    .filter(|a| *a <= 30)
                    .ok_or_else(|| bad(text, format!("GPIB address \"{}\" is not 0..=30", fields[1])))?;
                let secondary = match fields.len() {
                    4 => Some(
                        fields[2]
                            .parse::<u8>()
                            .ok()
                            .filter(|s| *s <= 30)
                            .map(|s| s + 96)
                            .ok_or_else(|| {
                                bad(text, format!("secondary address \"{}\" is not 0..=30", fields[2]))
                            })?,
                    ),
                    _ => None,
                };
                Ok(Resource::Gpib { address, secondary })
            }
            _ => Err(bad(
                text,
                "expected TCPIP::HOST::PORT::SOCKET, TCPIP::HOST[::DEVICE]::INSTR, \
                 USB::VID::PID::SERIAL::INSTR, GPIB::ADDR::INSTR, ASRL<path>::INSTR or a serial port's path",
            )),
        }
    }
}

impl fmt::Display for Resource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Resource::Serial { path } => f.write_str(path),
            Resource::Socket { host, port } => write!(f, "TCPIP::{host}::{port}::SOCKET"),
            Resource::Vxi11 { host, device } => write!(f, "TCPIP::{host}::{device}::INSTR"),
            Resource::Usbtmc {
                vendor_id,
                product_id,
                serial,
            } => write!(
                f,
                "USB::0x{vendor_id:04X}::0x{product_id:04X}::{serial}::INSTR"
            ),
            Resource::Gpib {
                address,
                secondary: None,
            } => write!(f, "GPIB::{address}::INSTR"),
            Resource::Gpib {
                address,
                secondary: Some(s),
            } => write!(f, "GPIB::{address}::{}::INSTR", s - 96),
        }
    }
}

/// Which GPIB adapter a `GPIB::` resource goes through, and on which serial port.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct GpibAdapter {
    /// Its command dialect.
    pub kind: GpibAdapterKind,
    /// The adapter's own serial port (its virtual COM port), e.g. `/dev/ttyUSB0`.
    pub port: String,
}

/// The GPIB-USB adapters spoken: both take `++` commands on a serial port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GpibAdapterKind {
    /// Prologix GPIB-USB (or GPIB-ETHERNET on its serial side).
    Prologix,
    /// AR488 (Arduino), Prologix-compatible; it also wants `++read_tmo_ms` within 1..=32000.
    Ar488,
}

impl FromStr for GpibAdapter {
    type Err = ResourceError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (kind, port) = text
            .trim()
            .split_once(':')
            .ok_or_else(|| bad(text, "a GPIB adapter is prologix:<port> or ar488:<port>"))?;
        let kind = match kind.to_ascii_lowercase().as_str() {
            "prologix" => GpibAdapterKind::Prologix,
            "ar488" => GpibAdapterKind::Ar488,
            other => {
                return Err(bad(
                    text,
                    format!("unknown GPIB adapter \"{other}\": expected prologix or ar488"),
                ))
            }
        };
        if port.trim().is_empty() {
            return Err(bad(text, "the adapter's serial port is empty"));
        }
        Ok(GpibAdapter {
            kind,
            port: port.trim().to_owned(),
        })
    }
}

impl fmt::Display for GpibAdapter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.kind {
            GpibAdapterKind::Prologix => "prologix",
            GpibAdapterKind::Ar488 => "ar488",
        };
        write!(f, "{kind}:{}", self.port)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Resource {
        text.parse().unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn parses_every_class_and_prints_it_back() {
        assert_eq!(
            parse("/dev/ttyUSB0"),
            Resource::Serial {
                path: "/dev/ttyUSB0".into()
            }
        );
        assert_eq!(
            parse("ASRL/dev/ttyS1::INSTR"),
            Resource::Serial {
                path: "/dev/ttyS1".into()
            }
        );
        assert_eq!(
            parse("TCPIP0::192.168.1.20::5025::SOCKET"),
            Resource::Socket {
                host: "192.168.1.20".into(),
                port: 5025
            }
        );
        assert_eq!(
            parse("tcpip::Meter-X.lab::INSTR"),
            Resource::Vxi11 {
                host: "Meter-X.lab".into(),
                device: "inst0".into()
            }
        );
        assert_eq!(
            parse("TCPIP::10.0.0.5::gpib0,22::INSTR"),
            Resource::Vxi11 {
                host: "10.0.0.5".into(),
                device: "gpib0,22".into()
            }
        );
        assert_eq!(
            parse("USB0::0x2A8D::0x0101::MY57500123::0::INSTR"),
            Resource::Usbtmc {
                vendor_id: 0x2A8D,
                product_id: 0x0101,
                serial: "MY57500123".into()
            }
        );
        assert_eq!(
            parse("GPIB0::22::INSTR"),
            Resource::Gpib {
                address: 22,
                secondary: None
            }
        );
        assert_eq!(
            parse("GPIB::9::0::INSTR"),
            Resource::Gpib {
                address: 9,
                secondary: Some(96)
            }
        );
        for text in [
            "TCPIP::h::5025::SOCKET",
            "TCPIP::h::inst0::INSTR",
            "USB::0x2A8D::0x0101::S1::INSTR",
            "GPIB::22::INSTR",
            "GPIB::9::3::INSTR",
        ] {
            assert_eq!(parse(text).to_string(), text);
        }
    }

    #[test]
    fn refuses_what_is_not_a_resource_and_says_why() {
        for (text, says) in [
            ("", "empty"),
            ("TCPIP::h::99999::SOCKET", "port"),
            ("TCPIP::h::0::SOCKET", "port 0"),
            ("GPIB::31::INSTR", "0..=30"),
            ("GPIB::x::INSTR", "GPIB address"),
            ("USB::0xZZ::1::S::INSTR", "vendor id"),
            ("ASRL3::INSTR", "path"),
            ("VXI::1::INSTR", "expected"),
            ("TCPIP::::5025::SOCKET", "empty field"),
        ] {
            let error = text.parse::<Resource>().unwrap_err().to_string();
            assert!(error.contains(says), "{text}: {error}");
        }
    }

    #[test]
    fn parses_adapters() {
        assert_eq!(
            "prologix:/dev/ttyUSB0".parse::<GpibAdapter>().unwrap(),
            GpibAdapter {
                kind: GpibAdapterKind::Prologix,
                port: "/dev/ttyUSB0".into()
            }
        );
        assert_eq!(
            "AR488:/dev/ttyACM0".parse::<GpibAdapter>().unwrap().kind,
            GpibAdapterKind::Ar488
        );
        assert!("nic:/dev/x".parse::<GpibAdapter>().is_err());
        assert!("prologix:".parse::<GpibAdapter>().is_err());
        assert!("/dev/ttyUSB0".parse::<GpibAdapter>().is_err());
    }
}
