//! # trical-instruments
//!
//! Links, transport and drivers of the bench's instruments: blocking, one owner per link
//! (thread-per-instrument friendly: every driver is `Send`), on serial ports (`serialport` with
//! its default features off), raw TCP sockets, VXI-11 and GPIB through a Prologix adapter, each
//! named by a VISA resource name. The daemon programs against the traits; protocol details stay in
//! the driver modules.
//!
//! ## Modules
//!
//! | module | job |
//! |---|---|
//! | [`error`] | the crate's one [`Error`] (every message names the port) and the parsers' [`ReplyError`] |
//! | [`settings`] | [`PortSettings`] (serde), [`Framing`] (`8N1`, `7E2`), [`FlowControl`] (`none`, `rts-cts`, `dtr-dsr`, `xon-xoff`), [`LineFraming`] |
//! | [`resource`] | [`Resource`]: VISA resource names (`TCPIP::H::5025::SOCKET`, `TCPIP::H::inst0::INSTR`, `GPIB::22::INSTR`, `USB::...`, serial paths), [`GpibAdapter`] |
//! | [`link`] | the [`link::Link`] trait under the transport, the serial and TCP socket links, [`link::WIRE`] |
//! | [`vxi11`] | VXI-11 client: ONC RPC, XDR, portmapper, core channel |
//! | [`usbtmc`] | USBTMC messages and a link over `nusb` (no libusb) |
//! | [`prologix`] | GPIB through a Prologix/AR488 adapter, a bus shared by the meters behind it |
//! | [`connect`] | a [`Resource`] to an open link (the one place that knows them all) |
//! | [`discover`] | LAN instruments on a subnet: the VXI-11 portmapper over UDP, then `*IDN?` |
//! | [`transport`] | [`Transport`]: open by path or resource, write framed lines, read lines with a timeout, binary frames by length or silence ([`FrameLength`]), exact bytes and definite-length blocks, reopen |
//! | [`traits`] | [`Instrument`], [`Voltmeter`], [`AngleReadout`], [`RotaryStage`], [`Chamber`], [`StageState`], [`StageStatus`] |
//! | [`scpi`] | pure SCPI parsers: `*IDN?`, `SYST:ERR?`, `READ?` (overloads), scan lists |
//! | `scpi_session` (private) | the SCPI set-up and `READ?` conversation shared by the two SCPI drivers |
//! | [`dmm34401a`] | [`Dmm34401a`], the HP/Agilent 34401A voltmeter |
//! | [`dmm34465a`] | [`Dmm34465a`], Keysight's Truevolt 34465A/34470A/34461A on LAN (REAL,64, bus trigger) |
//! | [`dmm3458a`] | [`Dmm3458a`], the 3458A in its HP language (DREAL, `TARM SGL`) |
//! | [`scanner34970a`] | [`Scanner34970a`], the Agilent 34970A/34972A with a multiplexer |
//! | [`nd_reply`] | pure parsers of Heidenhain ND 28x / ND 1100 replies, [`normalize_deg`] |
//! | [`nd28x`] | [`NdReadout`], the Heidenhain angle readout (both styles) |
//! | [`smc100_reply`] | pure parsers of Newport SMC100 replies |
//! | [`smc100`] | [`Smc100`], the SMC100 rotary stage |
//! | [`modbus_rtu`] | pure Modbus RTU frames: CRC, the 03/06 requests, reply lengths and parsers ([`RtuFault`]) |
//! | [`modbus_master`] | [`ModbusMaster`], a blocking RTU master: inter-frame silence, framing by length, typed errors |
//! | [`watlow_f4`] | [`WatlowF4`], a thermal chamber's Watlow F4 controller (registers 100/300, tenths of a degree) |
//! | [`ascii_chamber`] | [`AsciiChamber`], a chamber with a line-based ASCII interface set up by templates |
//! | [`kind`] | [`InstrumentKind`] (`dmm-34401a`, ...), default settings per kind, [`AnyInstrument`] |
//!
//! ## Traits
//!
//! - [`Instrument`]: `port()`, `identity() -> Option<&str>`, `reconnect()` (close, wait,
//!   reopen, re-run the set-up). Supertrait of the three below.
//! - [`Voltmeter`]: `read_volts() -> Result<Vec<f64>>`; `arm()` and `trigger()` for meters
//!   triggered together by the host (`shares_trigger()`).
//! - [`AngleReadout`]: `read_deg() -> Result<f64>`, in `[0, 360)`.
//! - [`RotaryStage`]: `home()`, `move_to_deg(target_deg)`, `position_deg()`, `state()`,
//!   `stop()`.
//! - [`Chamber`]: `read_temperature_c()` (process value), `set_point_c(celsius)`,
//!   `read_set_point_c()`.
//!
//! ## Constructing the drivers
//!
//! Each driver is opened by port path, [`PortSettings`] (start from the driver's
//! `default_settings()`) and its options struct (serde, every field defaulted); `open` runs
//! the instrument's set-up:
//!
//! ```no_run
//! use trical_instruments::*;
//!
//! let mut dmm = Dmm34401a::open("/dev/ttyS0", Dmm34401a::default_settings(),
//!     Dmm34401aOptions { nplc: 10.0, samples: 5, ..Default::default() })?;
//! let mut scanner = Scanner34970a::open("/dev/ttyS1", Scanner34970a::default_settings(),
//!     Scanner34970aOptions { channels: vec![101, 102, 103], ..Default::default() })?;
//! let mut head = NdReadout::open("/dev/ttyS2", NdReadout::default_settings(NdStyle::Nd28x),
//!     NdReadoutOptions { style: NdStyle::Nd28x, ..Default::default() })?;
//! let mut stage = Smc100::open("/dev/ttyS3", Smc100::default_settings(),
//!     Smc100Options { address: 1, poll_interval_ms: 50, ..Default::default() })?;
//! let mut chamber = WatlowF4::open("/dev/ttyS4", WatlowF4::default_settings(),
//!     WatlowOptions { address: 1, ..Default::default() })?;
//!
//! let volts: Vec<f64> = dmm.read_volts()?;
//! let phi_deg = head.read_deg()?;
//! stage.move_to_deg(90.0)?;
//! chamber.set_point_c(40.0)?;
//! println!("{:?} {volts:?} {phi_deg}", dmm.identity());
//! # Ok::<(), Error>(())
//! ```
//!
//! Or by kind name with default options: `"dmm-34401a".parse::<InstrumentKind>()?` then
//! [`InstrumentKind::open`], which returns an [`AnyInstrument`].
//!
//! ## Errors
//!
//! Every failure is an [`Error`]: `Open`, `Disconnected`, `Timeout`, `Garbled` (with the
//! reply's bytes escaped), `Instrument` (the instrument's code and text), `Overload`,
//! `Fault`, `WrongIdentity`, `Config`, and for binary (Modbus) frames `ModbusException`
//! (code, name, register), `Crc`, `WrongEcho` (slave, function, byte count, register, value)
//! and `ShortFrame`. Nothing panics on any byte sequence from a port: the
//! reply parsers are pure functions over `&[u8]`, property-tested against arbitrary bytes.
//!
//! `serialport` is re-exported so dependents (tests, the simulated bench) use the same
//! version, e.g. `trical_instruments::serialport::TTYPort::pair()` for a pseudo-terminal.

pub mod ascii_chamber;
pub mod connect;
pub mod discover;
pub mod dmm34401a;
pub mod dmm34465a;
pub mod dmm3458a;
pub mod error;
pub mod kind;
pub mod link;
pub mod modbus_master;
pub mod modbus_rtu;
pub mod nd28x;
pub mod nd_reply;
pub mod prologix;
pub mod resource;
pub mod scan_format;
pub mod scanner34970a;
pub mod scpi;
mod scpi_session;
pub mod settings;
pub mod smc100;
pub mod smc100_reply;
pub mod traits;
pub mod transport;
pub mod usbtmc;
pub mod vxi11;
pub mod watlow_f4;

pub use serialport;

pub use ascii_chamber::{AsciiChamber, AsciiChamberOptions, CommandTemplate, ReplyPattern};
pub use dmm34401a::{Dmm34401a, Dmm34401aOptions, DMM_34401A_MODELS};
pub use dmm34465a::{DataFormat, Dmm34465a, Dmm34465aOptions, TriggerSource, DMM_TRUEVOLT_MODELS};
pub use dmm3458a::{Dmm3458a, Dmm3458aOptions, OutputFormat, DMM_3458A_MODELS};
pub use error::{
    escape_bytes, hex_bytes, quoted_bytes, EchoField, Error, InstrumentCode, ReplyError, Result,
};
pub use kind::{AnyInstrument, InstrumentKind};
pub use modbus_master::ModbusMaster;
pub use modbus_rtu::RtuFault;
pub use nd28x::{NdReadout, NdReadoutOptions};
pub use nd_reply::{normalize_deg, NdReading, NdStyle, Series, Sorting};
pub use resource::{GpibAdapter, GpibAdapterKind, Resource, ResourceError};
pub use scan_format::{ScanFormat, ScanReading, TimeStamp};
pub use scanner34970a::{Scanner34970a, Scanner34970aOptions, SCANNER_34970A_MODELS};
pub use scpi::{AutoZero, Identity};
pub use settings::{
    DataBits, FlowControl, Framing, LineFraming, Parity, PortSettings, SettingsParseError, StopBits,
};
pub use smc100::{Smc100, Smc100Options};
pub use smc100_reply::Smc100Status;
pub use traits::{
    AngleReadout, Chamber, Instrument, RotaryStage, StageState, StageStatus, Voltmeter,
};
pub use transport::{FrameLength, Transport, MAX_FRAME_BYTES, MAX_LINE_BYTES};
pub use watlow_f4::{WatlowF4, WatlowOptions};
