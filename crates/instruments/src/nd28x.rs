//! Driver of a Heidenhain ND 28x (or ND 1100 style) angle readout on the dividing head's
//! encoder.
//!
//! The request is the single byte STX (`0x02`); the reply is one line parsed by
//! [`crate::nd_reply`]. The readout has no set-up and no identity: a reconnect only reopens
//! the port.
//!
//! ```no_run
//! use trical_instruments::{AngleReadout, NdReadout, NdReadoutOptions, NdStyle};
//!
//! let mut head = NdReadout::open(
//!     "/dev/ttyUSB2",
//!     NdReadout::default_settings(NdStyle::Nd28x),
//!     NdReadoutOptions::default(),
//! )?;
//! let phi_read_deg = head.read_deg()?;
//! # Ok::<(), trical_instruments::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::nd_reply::{parse_nd_reply, NdStyle};
use crate::settings::{FlowControl, Framing, LineFraming, PortSettings};
use crate::traits::{AngleReadout, Instrument};
use crate::transport::Transport;

/// The request byte: STX.
pub const ND_REQUEST: u8 = 0x02;

/// How the readout is read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NdReadoutOptions {
    /// The reply's value format. Default ND 28x (decimal degrees).
    pub style: NdStyle,
    /// Line framing; only the read terminator matters (the request is a bare STX). Default:
    /// replies end in CR LF.
    pub line: LineFraming,
}

impl Default for NdReadoutOptions {
    fn default() -> Self {
        NdReadoutOptions {
            style: NdStyle::Nd28x,
            line: LineFraming::crlf(),
        }
    }
}

/// A Heidenhain ND readout on a serial port.
#[derive(Debug)]
pub struct NdReadout {
    transport: Transport,
    options: NdReadoutOptions,
}

impl NdReadout {
    /// The usual settings of each style: 9600 baud, 7E2 for the ND 28x, 8N1 for the ND 1100;
    /// no flow control.
    pub fn default_settings(style: NdStyle) -> PortSettings {
        let framing = match style {
            NdStyle::Nd28x => Framing::SEVEN_EVEN_TWO,
            NdStyle::Nd1100 => Framing::EIGHT_NONE_ONE,
        };
        PortSettings::new(9600, framing, FlowControl::None)
    }

    /// Opens the port at `path`. Nothing is sent until the first reading.
    pub fn open(path: &str, settings: PortSettings, options: NdReadoutOptions) -> Result<Self> {
        let transport = Transport::open(path, settings, options.line.clone())?;
        Ok(NdReadout { transport, options })
    }

    /// The reply style.
    pub fn style(&self) -> NdStyle {
        self.options.style
    }
}

impl Instrument for NdReadout {
    fn port(&self) -> &str {
        self.transport.path()
    }

    /// The readout reports no identity.
    fn identity(&self) -> Option<&str> {
        None
    }

    fn reconnect(&mut self) -> Result<()> {
        self.transport.reopen()
    }
}

impl AngleReadout for NdReadout {
    fn read_deg(&mut self) -> Result<f64> {
        const LABEL: &str = "STX (angle request)";
        self.transport.discard_input()?;
        self.transport.write_bytes(&[ND_REQUEST], LABEL)?;
        let reply = self.transport.read_line(LABEL)?;
        parse_nd_reply(&reply, self.options.style)
            .map_err(|e| e.at(self.transport.path(), LABEL, &reply))
    }
}
