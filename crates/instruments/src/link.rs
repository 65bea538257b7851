//! The byte links under a [`crate::Transport`]: one trait, [`Link`], with the serial port and
//! the raw TCP socket (VXI-11 in [`crate::vxi11`], GPIB in [`crate::prologix`]; how a
//! resource name becomes one of them is [`crate::connect`]). A link moves bytes with a timeout on every call; framing (lines, binary frames)
//! is the transport's business, the instrument's language the driver's.
//!
//! Errors are `io::Error`s: `TimedOut` (nothing within the timeout), `UnexpectedEof` or any
//! other kind (the link is lost; the transport closes it and a reopen is the remedy).

use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

use serialport::{ClearBuffer, SerialPort};

use crate::error::{Error, Result};
use crate::settings::{DataBits, FlowControl, Parity, PortSettings, StopBits};

/// The tracing target of the wire trace: every chunk of bytes sent and received on every link,
/// as text and hex, at `trace` level (`RUST_LOG=trical_wire=trace`, `trical probe --trace`).
pub const WIRE: &str = "trical_wire";

/// A bidirectional byte link with timeouts.
pub trait Link: Send {
    /// Reads at least one byte into `buf` (`Ok(0)` is the end of the link), waiting at most
    /// `timeout`; `TimedOut` when nothing came. A message-based link (VXI-11, GPIB)
    /// may take `buf.len()` as the number of bytes the caller wants.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;

    /// Writes every byte of `bytes` within `timeout`: one message on message-based links.
    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()>;

    /// Drops every byte received and not yet read.
    fn clear_input(&mut self) -> io::Result<()>;

    /// Sets the DTR line (serial ports only).
    fn set_dtr(&mut self, _on: bool) -> io::Result<()> {
        Err(io::ErrorKind::Unsupported.into())
    }

    /// Reads the DSR line (serial ports only).
    fn read_dsr(&mut self) -> io::Result<bool> {
        Err(io::ErrorKind::Unsupported.into())
    }
}

/// Opens a serial port exclusively with `settings` (errors name `shown`).
pub(crate) fn open_serial(
    path: &str,
    settings: &PortSettings,
    shown: &str,
) -> Result<Box<dyn SerialPort>> {
    let builder = serialport::new(path, settings.baud)
        .data_bits(match settings.framing.data_bits {
            DataBits::Five => serialport::DataBits::Five,
            DataBits::Six => serialport::DataBits::Six,
            DataBits::Seven => serialport::DataBits::Seven,
            DataBits::Eight => serialport::DataBits::Eight,
        })
        .parity(match settings.framing.parity {
            Parity::None => serialport::Parity::None,
            Parity::Even => serialport::Parity::Even,
            Parity::Odd => serialport::Parity::Odd,
        })
        .stop_bits(match settings.framing.stop_bits {
            StopBits::One => serialport::StopBits::One,
            StopBits::Two => serialport::StopBits::Two,
        })
        .flow_control(match settings.flow {
            FlowControl::None | FlowControl::DtrDsr => serialport::FlowControl::None,
            FlowControl::RtsCts => serialport::FlowControl::Hardware,
            FlowControl::XonXoff => serialport::FlowControl::Software,
        })
        .timeout(settings.timeout());
    let port = builder.open().map_err(|e| Error::Open {
        port: shown.to_owned(),
        reason: match e.kind {
            serialport::ErrorKind::NoDevice => {
                format!("{} (busy: opened by another process?)", e.description)
            }
            _ => e.description,
        },
    })?;
    // Bytes that arrived before we opened belong to nobody.
    let _ = port.clear(ClearBuffer::Input);
    Ok(port)
}

/// A serial port.
pub(crate) struct SerialLink(Box<dyn SerialPort>);

impl SerialLink {
    /// The link over an open port.
    pub(crate) fn new(port: Box<dyn SerialPort>) -> Self {
        SerialLink(port)
    }
}

impl Link for SerialLink {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.0.set_timeout(timeout)?;
        self.0.read(buf)
    }

    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        self.0.set_timeout(timeout)?;
        self.0.write_all(bytes)
    }

    fn clear_input(&mut self) -> io::Result<()> {
        Ok(self.0.clear(ClearBuffer::Input)?)
    }

    fn set_dtr(&mut self, on: bool) -> io::Result<()> {
        Ok(self.0.write_data_terminal_ready(on)?)
    }

    fn read_dsr(&mut self) -> io::Result<bool> {
        Ok(self.0.read_data_set_ready()?)
    }
}

/// Connects to `host:port` within `timeout` (every address the name resolves to is tried);
/// the reason names what failed.
pub(crate) fn connect_tcp(
    host: &str,
    port: u16,
    timeout: Duration,
) -> std::result::Result<TcpStream, String> {
    let addresses: Vec<_> = (host, port)
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve {host}: {e}"))?
        .collect();
    let mut last = format!("{host} resolves to no address");
    for address in addresses {
        match TcpStream::connect_timeout(&address, timeout.max(Duration::from_millis(1))) {
            Ok(stream) => {
                let _ = stream.set_nodelay(true);
                return Ok(stream);
            }
            Err(e) => last = format!("cannot connect to {address}: {e}"),
        }
    }
    Err(last)
}

/// Maps a socket's "no data yet" to `TimedOut`.
pub(crate) fn timed_out_kind(error: io::Error) -> io::Error {
    match error.kind() {
        io::ErrorKind::WouldBlock => io::Error::new(io::ErrorKind::TimedOut, error),
        _ => error,
    }
}

/// SCPI over a raw TCP socket: a byte stream.
pub(crate) struct SocketLink {
    stream: TcpStream,
}

impl SocketLink {
    /// The link over a connected stream.
    pub(crate) fn new(stream: TcpStream) -> Self {
        SocketLink { stream }
    }
}

impl Link for SocketLink {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.stream
            .set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
        self.stream.read(buf).map_err(timed_out_kind)
    }

    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        self.stream
            .set_write_timeout(Some(timeout.max(Duration::from_millis(1))))?;
        self.stream.write_all(bytes).map_err(timed_out_kind)
    }

    fn clear_input(&mut self) -> io::Result<()> {
        self.stream.set_nonblocking(true)?;
        let mut sink = [0u8; 512];
        let outcome = loop {
            match self.stream.read(&mut sink) {
                Ok(0) => {
                    break Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "the instrument closed the connection",
                    ))
                }
                Ok(_) => continue,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break Ok(()),
                Err(e) => break Err(e),
            }
        };
        self.stream.set_nonblocking(false)?;
        outcome
    }
}
