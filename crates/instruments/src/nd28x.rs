//! Driver of a Heidenhain ND 28x (or ND 1100 style) angle readout on the dividing head's
//! encoder.
//!
//! The request is the single byte STX (`0x02`, Ctrl-B: "STX calls the value", ND 281 B
//! operating instructions, "Measured value output"); the reply is one line parsed by
//! [`crate::nd_reply`]: CR LF ends the ND 28x's, CR (factory default) or CR LF the ND 1100's,
//! so the default read terminator is LF for the ND 28x and CR for the ND 1100 (a CR LF line
//! read up to its CR leaves an LF, which the next request discards). The readout is not set
//! up and reports no identity over this protocol: a reconnect only reopens the port.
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
use crate::nd_reply::{parse_nd_line, NdReading, NdStyle};
use crate::settings::{FlowControl, Framing, LineFraming, PortSettings};
use crate::traits::{AngleReadout, Instrument};
use crate::transport::Transport;

/// The request byte: STX.
pub const ND_REQUEST: u8 = 0x02;

/// How the readout is read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NdReadoutOptions {
    /// The reply's format. Default ND 28x.
    pub style: NdStyle,
    /// Line framing; only the read terminator matters (the request is a bare STX). Default:
    /// the style's ([`NdReadoutOptions::line_framing`]).
    pub line: Option<LineFraming>,
}

impl Default for NdReadoutOptions {
    fn default() -> Self {
        NdReadoutOptions {
            style: NdStyle::Nd28x,
            line: None,
        }
    }
}

impl NdReadoutOptions {
    /// The line framing in use: the configured one, else the style's manual default (ND 28x:
    /// replies end in CR LF, read up to LF; ND 1100: CR by factory default, read up to CR,
    /// which also reads CR LF lines).
    pub fn line_framing(&self) -> LineFraming {
        self.line.clone().unwrap_or_else(|| match self.style {
            NdStyle::Nd28x => LineFraming::crlf(),
            NdStyle::Nd1100 => LineFraming {
                write_terminator: "\r".into(),
                read_terminator: "\r".into(),
            },
        })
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
        let transport = Transport::open(path, settings, options.line_framing())?;
        Ok(NdReadout { transport, options })
    }

    /// The reply style.
    pub fn style(&self) -> NdStyle {
        self.options.style
    }

    /// One reading with the status characters the readout sent with it (the ND 28x's sorting
    /// status and measurement series), which are logged at debug level.
    pub fn read_reading(&mut self) -> Result<NdReading> {
        const LABEL: &str = "STX (angle request)";
        self.transport.discard_input()?;
        self.transport.write_bytes(&[ND_REQUEST], LABEL)?;
        let reply = self.transport.read_line(LABEL)?;
        let reading = parse_nd_line(&reply, self.options.style)
            .map_err(|e| e.at(self.transport.path(), LABEL, &reply))?;
        if reading.sorting.is_some() || reading.series.is_some() {
            tracing::debug!(port = %self.transport.path(), sorting = ?reading.sorting,
                series = ?reading.series, "readout status characters");
        }
        Ok(reading)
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
        self.read_reading().map(|r| r.angle_deg)
    }
}
