//! The serial transport: open a port by path with [`PortSettings`], write commands framed by
//! a [`LineFraming`], read reply lines with a timeout on every read, and reconnect.
//!
//! Blocking and single-owner: one thread (an instrument's actor) owns one [`Transport`]. Every
//! failure is a crate [`Error`] naming the port:
//!
//! - no complete line within the timeout: [`Error::Timeout`] when nothing came,
//!   [`Error::Garbled`] when a partial line came (its bytes are kept in the error);
//! - a line longer than [`MAX_LINE_BYTES`] (or [`Transport::set_max_line_bytes`]) without
//!   terminator: [`Error::Garbled`];
//! - any other I/O error (EIO, ENXIO, broken pipe, end of file): [`Error::Disconnected`],
//!   after which the port is closed and [`Transport::reopen`] is the remedy.
//!
//! Binary protocols without terminators (Modbus RTU) read whole frames with
//! [`Transport::read_frame_within`] (by announced length, or up to a silence) and write with
//! [`Transport::write_bytes`].
//!
//! DTR/DSR flow control is emulated, see [`FlowControl::DtrDsr`].

use std::io;
use std::time::{Duration, Instant};

use crate::error::{hex_bytes, quoted_bytes, Error, Result};
use crate::link::Link;
use crate::resource::Resource;

pub use crate::link::WIRE;
use crate::settings::{FlowControl, LineFraming, PortSettings};

/// The longest reply line accepted, in bytes; a longer run of bytes without terminator is a
/// garbled reply (a babbling or misconfigured peer).
pub const MAX_LINE_BYTES: usize = 4096;

/// The longest binary frame accepted by [`Transport::read_frame_within`], in bytes (a Modbus
/// RTU frame is at most 256 bytes); that many bytes end a frame whatever its announced length.
pub const MAX_FRAME_BYTES: usize = 256;

/// The longest block [`Transport::read_exact_within`] and [`Transport::read_block_within`]
/// accept, bytes (a million `REAL,64` readings).
pub const MAX_BLOCK_BYTES: usize = 8 << 20;

/// How long a binary frame is, as far as its first bytes tell (see
/// [`Transport::read_frame_within`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameLength {
    /// The frame has this many bytes in all (perhaps more than received so far).
    Total(usize),
    /// The length cannot be told from the bytes: the frame ends at the first silence.
    UntilSilence,
}

/// Whether the port's DSR line can be read (for emulated DTR/DSR flow control).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dsr {
    /// Not tried yet since the port was opened.
    Unknown,
    /// Reading DSR works: writes wait for it.
    Supported,
    /// Reading DSR failed (e.g. on a pseudo-terminal): writes never wait.
    Unsupported,
}

/// An open (or, after a failed reconnect, closed) link with line framing.
pub struct Transport {
    /// How errors name the link: the resource (and for GPIB its adapter).
    path: String,
    resource: Resource,
    settings: PortSettings,
    framing: LineFraming,
    port: Option<Box<dyn Link>>,
    pending: Vec<u8>,
    dsr: Dsr,
    max_line_bytes: usize,
}

impl std::fmt::Debug for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transport")
            .field("path", &self.path)
            .field("settings", &self.settings)
            .field("framing", &self.framing)
            .field("open", &self.port.is_some())
            .finish()
    }
}

impl Transport {
    /// Opens the connection `path` names with `settings`; lines are framed by `framing`.
    /// `path` is a serial port's path or any VISA resource name ([`Resource`]: a raw socket,
    /// VXI-11, GPIB through `settings.gpib_adapter`).
    ///
    /// Fails with [`Error::Config`] for an empty read terminator or a resource that cannot be
    /// parsed, and [`Error::Open`] when the link cannot be opened (no such device, already
    /// open elsewhere, settings refused, connection refused).
    pub fn open(path: &str, settings: PortSettings, framing: LineFraming) -> Result<Self> {
        let resource: Resource =
            path.parse()
                .map_err(|e: crate::resource::ResourceError| Error::Config {
                    port: path.to_owned(),
                    reason: e.reason,
                })?;
        let shown = crate::connect::shown_name(&resource, &settings);
        if framing.read_terminator.is_empty() {
            return Err(Error::Config {
                port: path.to_owned(),
                reason: "the read terminator is empty".into(),
            });
        }
        let mut transport = Transport {
            path: shown,
            resource,
            settings,
            framing,
            port: None,
            pending: Vec::new(),
            dsr: Dsr::Unknown,
            max_line_bytes: MAX_LINE_BYTES,
        };
        transport.open_port()?;
        Ok(transport)
    }

    /// How the link is named: the serial port's path or the resource name.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Allows reply lines up to `max_bytes` (default [`MAX_LINE_BYTES`]), for an instrument
    /// that sends thousands of ASCII readings on one line; at most [`MAX_BLOCK_BYTES`].
    pub fn set_max_line_bytes(&mut self, max_bytes: usize) {
        self.max_line_bytes = max_bytes.clamp(MAX_LINE_BYTES, MAX_BLOCK_BYTES);
    }

    /// The settings the port was opened with.
    pub fn settings(&self) -> &PortSettings {
        &self.settings
    }

    /// The line framing.
    pub fn framing(&self) -> &LineFraming {
        &self.framing
    }

    /// True while the port is open (false after [`Transport::close`], a disconnection or a
    /// failed reopen).
    pub fn is_open(&self) -> bool {
        self.port.is_some()
    }

    /// Closes the port (idempotent). Reads and writes fail with [`Error::Disconnected`] until
    /// [`Transport::reopen`] succeeds.
    pub fn close(&mut self) {
        if self.port.take().is_some() {
            tracing::debug!(port = %self.path, "closed");
        }
        self.pending.clear();
        self.dsr = Dsr::Unknown;
    }

    /// Closes the port, waits [`PortSettings::reconnect_delay_ms`], and opens it again with
    /// the same settings. The instrument's set-up is the driver's business (see
    /// [`crate::Instrument::reconnect`]).
    pub fn reopen(&mut self) -> Result<()> {
        self.close();
        std::thread::sleep(Duration::from_millis(self.settings.reconnect_delay_ms));
        self.open_port()
    }

    /// Drops every byte received but not yet read (stale or late replies).
    pub fn discard_input(&mut self) -> Result<()> {
        self.discard_input_before("discarding input")
    }

    /// [`Transport::discard_input`], with errors naming `command`.
    fn discard_input_before(&mut self, command: &str) -> Result<()> {
        self.pending.clear();
        let path = &self.path;
        let port = self.port.as_mut().ok_or_else(|| closed(path, command))?;
        match port.clear_input() {
            Ok(()) => Ok(()),
            Err(e) => Err(self.lost(command, &e)),
        }
    }

    /// Writes `command` followed by the write terminator.
    pub fn write_line(&mut self, command: &str) -> Result<()> {
        let mut bytes = Vec::with_capacity(command.len() + self.framing.write_terminator.len());
        bytes.extend_from_slice(command.as_bytes());
        bytes.extend_from_slice(self.framing.write_terminator.as_bytes());
        self.write_bytes(&bytes, command)
    }

    /// Writes raw `bytes` (no terminator added); `label` names them in errors and logs.
    pub fn write_bytes(&mut self, bytes: &[u8], label: &str) -> Result<()> {
        self.wait_for_dsr(label)?;
        let timeout = self.settings.timeout();
        let path = &self.path;
        let port = self.port.as_mut().ok_or_else(|| closed(path, label))?;
        tracing::trace!(target: WIRE, port = %path, bytes = %quoted_bytes(bytes), "sent");
        let outcome = port.write_all(bytes, timeout);
        match outcome {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Err(Error::Timeout {
                port: path.clone(),
                command: format!("{label} (write blocked)"),
                timeout_ms: self.settings.timeout_ms,
            }),
            Err(e) => Err(self.lost(label, &e)),
        }
    }

    /// Reads one reply line within the port's timeout, without the terminator (and without a
    /// trailing `\r`). `command` names what is being answered, for errors.
    pub fn read_line(&mut self, command: &str) -> Result<Vec<u8>> {
        self.read_line_within(command, self.settings.timeout())
    }

    /// Like [`Transport::read_line`] with another timeout (for slow measurements).
    pub fn read_line_within(&mut self, command: &str, timeout: Duration) -> Result<Vec<u8>> {
        let deadline = Instant::now() + timeout;
        let mut searched = 0;
        loop {
            if let Some(line) = self.take_line(&mut searched) {
                return Ok(line);
            }
            let max_line = self.max_line_bytes;
            if self.pending.len() > max_line {
                let bytes = std::mem::take(&mut self.pending);
                return Err(Error::Garbled {
                    port: self.path.clone(),
                    command: command.to_owned(),
                    reply: quoted_bytes(&bytes[..MAX_LINE_BYTES.min(bytes.len())]),
                    reason: format!("more than {max_line} bytes without a line terminator"),
                });
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(self.timed_out(command, timeout));
            }
            self.receive(command, 256, deadline - now)?;
        }
    }

    /// Reads one binary frame (no terminator: Modbus RTU style) within `timeout`: bytes are
    /// collected until `length` (called on the bytes received so far, from the first) says the
    /// frame is complete, or, when it answers [`FrameLength::UntilSilence`], until no byte
    /// arrives for `silence`. Bytes beyond the frame stay pending (a later
    /// [`Transport::discard_input`] drops them). At most [`MAX_FRAME_BYTES`] are collected.
    ///
    /// Nothing within the timeout is [`Error::Timeout`]; a frame cut short is
    /// [`Error::ShortFrame`] (its bytes kept in hexadecimal); bytes that never fall silent are
    /// [`Error::Garbled`].
    pub fn read_frame_within(
        &mut self,
        command: &str,
        timeout: Duration,
        silence: Duration,
        length: impl Fn(&[u8]) -> FrameLength,
    ) -> Result<Vec<u8>> {
        let deadline = Instant::now() + timeout;
        let mut last_byte = (!self.pending.is_empty()).then(Instant::now);
        loop {
            let wanted = length(&self.pending);
            let complete = match wanted {
                FrameLength::Total(n) => self.pending.len() >= n,
                FrameLength::UntilSilence => {
                    last_byte.is_some_and(|t| t.elapsed() >= silence) && !self.pending.is_empty()
                }
            };
            if complete || self.pending.len() >= MAX_FRAME_BYTES {
                let n = match wanted {
                    FrameLength::Total(n) => n.min(self.pending.len()),
                    FrameLength::UntilSilence => self.pending.len(),
                }
                .min(MAX_FRAME_BYTES);
                let frame: Vec<u8> = self.pending.drain(..n).collect();
                tracing::trace!(port = %self.path, received = %hex_bytes(&frame), "frame");
                return Ok(frame);
            }
            let now = Instant::now();
            if now >= deadline {
                let timeout_ms = timeout.as_millis().try_into().unwrap_or(u64::MAX);
                let bytes = std::mem::take(&mut self.pending);
                return Err(match wanted {
                    _ if bytes.is_empty() => Error::Timeout {
                        port: self.path.clone(),
                        command: command.to_owned(),
                        timeout_ms,
                    },
                    FrameLength::Total(expected_len) => Error::ShortFrame {
                        port: self.path.clone(),
                        command: command.to_owned(),
                        reply: hex_bytes(&bytes),
                        expected_len,
                        received_len: bytes.len(),
                    },
                    FrameLength::UntilSilence => Error::Garbled {
                        port: self.path.clone(),
                        command: command.to_owned(),
                        reply: hex_bytes(&bytes),
                        reason: format!("no silence ending the frame within {timeout_ms} ms"),
                    },
                });
            }
            let mut wait = deadline - now;
            if let (FrameLength::UntilSilence, Some(t)) = (wanted, last_byte) {
                wait = wait.min(
                    silence
                        .saturating_sub(t.elapsed())
                        .max(Duration::from_micros(100)),
                );
            }
            let want = match wanted {
                FrameLength::Total(n) => n.saturating_sub(self.pending.len()).clamp(1, 256),
                FrameLength::UntilSilence => 256,
            };
            if self.receive(command, want, wait)? > 0 {
                last_byte = Some(Instant::now());
            }
        }
    }

    /// Reads exactly `n` bytes within `timeout` (binary readings of a known length, e.g. the
    /// 3458A's `DREAL`). Nothing within the timeout is [`Error::Timeout`], fewer bytes
    /// [`Error::ShortFrame`]; at most [`MAX_BLOCK_BYTES`].
    pub fn read_exact_within(
        &mut self,
        command: &str,
        n: usize,
        timeout: Duration,
    ) -> Result<Vec<u8>> {
        if n > MAX_BLOCK_BYTES {
            return Err(Error::Config {
                port: self.path.clone(),
                reason: format!("{command}: {n} bytes asked for, more than {MAX_BLOCK_BYTES}"),
            });
        }
        let deadline = Instant::now() + timeout;
        while self.pending.len() < n {
            let now = Instant::now();
            if now >= deadline {
                let bytes = std::mem::take(&mut self.pending);
                let timeout_ms = timeout.as_millis().try_into().unwrap_or(u64::MAX);
                return Err(if bytes.is_empty() {
                    Error::Timeout {
                        port: self.path.clone(),
                        command: command.to_owned(),
                        timeout_ms,
                    }
                } else {
                    Error::ShortFrame {
                        port: self.path.clone(),
                        command: command.to_owned(),
                        reply: hex_bytes(&bytes[..bytes.len().min(64)]),
                        expected_len: n,
                        received_len: bytes.len(),
                    }
                });
            }
            self.receive(command, n - self.pending.len(), deadline - now)?;
        }
        Ok(self.pending.drain(..n).collect())
    }

    /// Reads an IEEE 488.2 definite-length arbitrary block (`#<d><length><bytes>`, as SCPI
    /// instruments send `FORM:DATA REAL,64` readings) and the line terminator after it;
    /// returns the block's bytes. A reply that is no such block is [`Error::Garbled`].
    pub fn read_block_within(&mut self, command: &str, timeout: Duration) -> Result<Vec<u8>> {
        let deadline = Instant::now() + timeout;
        let left = |deadline: Instant| deadline.saturating_duration_since(Instant::now());
        let head = self.read_exact_within(command, 2, left(deadline))?;
        let garbled = |path: &str, bytes: &[u8], reason: String| Error::Garbled {
            port: path.to_owned(),
            command: command.to_owned(),
            reply: quoted_bytes(bytes),
            reason,
        };
        let digits = match head.as_slice() {
            [b'#', d @ b'1'..=b'9'] => usize::from(d - b'0'),
            _ => {
                let mut shown = head.clone();
                shown.extend(self.pending.drain(..self.pending.len().min(32)));
                return Err(garbled(
                    &self.path,
                    &shown,
                    "not a definite-length block (#<digit><length>...)".into(),
                ));
            }
        };
        let length_text = self.read_exact_within(command, digits, left(deadline))?;
        let length: usize = std::str::from_utf8(&length_text)
            .ok()
            .filter(|t| t.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| {
                garbled(
                    &self.path,
                    &length_text,
                    "the block's length is not a number".into(),
                )
            })?;
        let data = self.read_exact_within(command, length, left(deadline))?;
        let rest = self.read_line_within(command, left(deadline).max(Duration::from_millis(1)))?;
        if !rest.is_empty() {
            return Err(garbled(
                &self.path,
                &rest,
                format!("{} bytes after the block's {length}", rest.len()),
            ));
        }
        Ok(data)
    }

    /// Discards stale input, writes `command` with the terminator and reads its reply line
    /// within the port's timeout.
    pub fn query(&mut self, command: &str) -> Result<Vec<u8>> {
        self.query_within(command, self.settings.timeout())
    }

    /// Like [`Transport::query`] with another timeout for the reply.
    pub fn query_within(&mut self, command: &str, timeout: Duration) -> Result<Vec<u8>> {
        self.discard_input_before(command)?;
        self.write_line(command)?;
        self.read_line_within(command, timeout)
    }

    /// Reads at most `want` bytes (up to 4096) within `wait` onto the pending bytes; the
    /// number received, 0 when nothing came in time. The end of the link or an I/O error
    /// loses it ([`Error::Disconnected`]).
    fn receive(&mut self, command: &str, want: usize, wait: Duration) -> Result<usize> {
        let mut chunk = [0u8; 4096];
        let want = want.clamp(1, chunk.len());
        let path = &self.path;
        let port = self.port.as_mut().ok_or_else(|| closed(path, command))?;
        match port.read(&mut chunk[..want], wait) {
            Ok(0) => {
                let eof = io::Error::new(io::ErrorKind::UnexpectedEof, "end of file");
                Err(self.lost(command, &eof))
            }
            Ok(n) => {
                tracing::trace!(target: WIRE, port = %self.path,
                    bytes = %quoted_bytes(&chunk[..n]), "received");
                self.pending.extend_from_slice(&chunk[..n]);
                Ok(n)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                        | io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(self.lost(command, &e)),
        }
    }

    fn open_port(&mut self) -> Result<()> {
        let mut port = crate::connect::open(&self.resource, &self.settings, &self.path)?;
        self.dsr = Dsr::Unknown;
        if self.settings.flow == FlowControl::DtrDsr {
            if let Err(e) = port.set_dtr(true) {
                tracing::debug!(port = %self.path, error = %e, "cannot assert DTR: DTR/DSR not supported here");
                self.dsr = Dsr::Unsupported;
            }
        }
        self.pending.clear();
        self.port = Some(port);
        tracing::debug!(port = %self.path, settings = ?self.settings, "opened");
        Ok(())
    }

    /// With emulated DTR/DSR flow control, waits (bounded) until DSR is asserted.
    fn wait_for_dsr(&mut self, label: &str) -> Result<()> {
        if self.settings.flow != FlowControl::DtrDsr || self.dsr == Dsr::Unsupported {
            return Ok(());
        }
        let path = &self.path;
        let port = self.port.as_mut().ok_or_else(|| closed(path, label))?;
        let deadline = Instant::now() + Duration::from_millis(self.settings.dsr_wait_ms);
        loop {
            match port.read_dsr() {
                Ok(true) => {
                    self.dsr = Dsr::Supported;
                    return Ok(());
                }
                Ok(false) => {
                    self.dsr = Dsr::Supported;
                    if Instant::now() >= deadline {
                        return Err(Error::Timeout {
                            port: path.clone(),
                            command: format!("DSR before {label}"),
                            timeout_ms: self.settings.dsr_wait_ms,
                        });
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => {
                    tracing::debug!(port = %path, error = %e, "cannot read DSR: DTR/DSR not supported here");
                    self.dsr = Dsr::Unsupported;
                    return Ok(());
                }
            }
        }
    }

    /// Splits the first complete line off the pending bytes; `searched` remembers how far
    /// earlier calls looked.
    fn take_line(&mut self, searched: &mut usize) -> Option<Vec<u8>> {
        let terminator = self.framing.read_terminator.as_bytes();
        let start = searched.saturating_sub(terminator.len() - 1);
        let found = self.pending[start..]
            .windows(terminator.len())
            .position(|window| window == terminator)
            .map(|at| at + start);
        match found {
            Some(at) => {
                let mut line: Vec<u8> = self.pending.drain(..at + terminator.len()).collect();
                line.truncate(at);
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                *searched = 0;
                Some(line)
            }
            None => {
                *searched = self.pending.len();
                None
            }
        }
    }

    fn timed_out(&mut self, command: &str, timeout: Duration) -> Error {
        let timeout_ms = timeout.as_millis().try_into().unwrap_or(u64::MAX);
        if self.pending.is_empty() {
            Error::Timeout {
                port: self.path.clone(),
                command: command.to_owned(),
                timeout_ms,
            }
        } else {
            let bytes = std::mem::take(&mut self.pending);
            Error::Garbled {
                port: self.path.clone(),
                command: command.to_owned(),
                reply: quoted_bytes(&bytes),
                reason: format!("no line terminator within {timeout_ms} ms"),
            }
        }
    }

    /// The port failed: close it and report the disconnection.
    fn lost(&mut self, command: &str, error: &io::Error) -> Error {
        tracing::warn!(port = %self.path, command, error = %error, "port lost");
        self.close();
        Error::Disconnected {
            port: self.path.clone(),
            command: command.to_owned(),
            reason: error.to_string(),
        }
    }
}

fn closed(path: &str, command: &str) -> Error {
    Error::Disconnected {
        port: path.to_owned(),
        command: command.to_owned(),
        reason: "the port is closed".into(),
    }
}
