//! VXI-11 (TCP/IP Instrument Protocol, VXIbus Consortium VXI-11 rev. 1.0): ONC RPC (RFC 5531)
//! over TCP with record marking, XDR (RFC 4506) arguments. The portmapper (program 100000,
//! version 2, on port 111) gives the core channel's port (`GETPORT` of program 0x0607AF,
//! version 1, TCP); on it `create_link` (10) opens a link to a device name (`inst0`),
//! `device_write` (11) sends one message with the END flag, `device_read` (12) reads until
//! END or the requested count, `destroy_link` (23) closes the link.
//!
//! Device errors (VXI-11 table B.2) become `io::Error`s: 15 (I/O timeout) is `TimedOut`, the
//! others name their code and meaning.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use crate::link::{connect_tcp, timed_out_kind, Link};

/// The portmapper's well-known port.
pub const PORTMAPPER_PORT: u16 = 111;
/// The portmapper's program number.
pub const PORTMAPPER_PROGRAM: u32 = 100_000;
/// The VXI-11 core channel's program number.
pub const DEVICE_CORE: u32 = 0x0607AF;
/// `device_write`'s and `device_read`'s END flag / reason bit.
pub const END: u32 = 0x08;
/// `device_read`'s reason: the request count was reached.
pub const REASON_REQCNT: u32 = 0x01;
/// `device_read`'s reason: the END indicator came.
pub const REASON_END: u32 = 0x04;

/// The biggest `device_read` asked for, bytes.
const READ_CHUNK: u32 = 65_536;

/// XDR writer: big-endian 32-bit words, opaque data padded to four bytes.
#[derive(Default)]
pub struct Xdr(pub Vec<u8>);

impl Xdr {
    /// Appends an unsigned int.
    pub fn u32(mut self, value: u32) -> Self {
        self.0.extend_from_slice(&value.to_be_bytes());
        self
    }

    /// Appends variable-length opaque data (or a string): length, bytes, padding.
    pub fn opaque(mut self, data: &[u8]) -> Self {
        self.0.extend_from_slice(&(data.len() as u32).to_be_bytes());
        self.0.extend_from_slice(data);
        self.0.resize(self.0.len() + (4 - data.len() % 4) % 4, 0);
        self
    }
}

/// XDR reader over a reply's bytes.
pub struct XdrReader<'a> {
    bytes: &'a [u8],
}

fn garbled(what: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("VXI-11: {what}"))
}

impl<'a> XdrReader<'a> {
    /// A reader at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        XdrReader { bytes }
    }

    /// Reads an unsigned int.
    pub fn u32(&mut self) -> io::Result<u32> {
        let (word, rest) = self
            .bytes
            .split_first_chunk::<4>()
            .ok_or_else(|| garbled("reply too short"))?;
        self.bytes = rest;
        Ok(u32::from_be_bytes(*word))
    }

    /// Reads variable-length opaque data.
    pub fn opaque(&mut self) -> io::Result<Vec<u8>> {
        let len = self.u32()? as usize;
        let padded = len + (4 - len % 4) % 4;
        if self.bytes.len() < padded {
            return Err(garbled("opaque data longer than the reply"));
        }
        let data = self.bytes[..len].to_vec();
        self.bytes = &self.bytes[padded..];
        Ok(data)
    }
}

/// The meaning of a VXI-11 device error code.
pub fn device_error_text(code: u32) -> &'static str {
    match code {
        1 => "syntax error",
        3 => "device not accessible",
        4 => "invalid link identifier",
        5 => "parameter error",
        6 => "channel not established",
        8 => "operation not supported",
        9 => "out of resources",
        11 => "device locked by another link",
        12 => "no lock held by this link",
        15 => "I/O timeout",
        17 => "I/O error",
        21 => "invalid address",
        23 => "abort",
        29 => "channel already established",
        _ => "unknown error",
    }
}

fn device_error(code: u32, call: &str) -> io::Error {
    let kind = if code == 15 {
        io::ErrorKind::TimedOut
    } else {
        io::ErrorKind::Other
    };
    io::Error::new(
        kind,
        format!("VXI-11 {call}: error {code} ({})", device_error_text(code)),
    )
}

/// One ONC RPC client on a TCP connection.
struct RpcClient {
    stream: TcpStream,
    program: u32,
    version: u32,
    xid: u32,
}

impl RpcClient {
    fn connect(
        host: &str,
        port: u16,
        program: u32,
        version: u32,
        timeout: Duration,
    ) -> io::Result<Self> {
        let stream = connect_tcp(host, port, timeout)
            .map_err(|reason| io::Error::new(io::ErrorKind::ConnectionRefused, reason))?;
        Ok(RpcClient {
            stream,
            program,
            version,
            xid: std::process::id().wrapping_mul(2_654_435_761),
        })
    }

    /// Calls `procedure` with `args`, waiting at most `timeout`; the results' bytes.
    fn call(&mut self, procedure: u32, args: &[u8], timeout: Duration) -> io::Result<Vec<u8>> {
        self.xid = self.xid.wrapping_add(1);
        let mut message = Xdr::default()
            .u32(self.xid)
            .u32(0) // CALL
            .u32(2) // RPC version
            .u32(self.program)
            .u32(self.version)
            .u32(procedure)
            .u32(0) // credentials: AUTH_NONE
            .u32(0)
            .u32(0) // verifier: AUTH_NONE
            .u32(0)
            .0;
        message.extend_from_slice(args);
        let mut record = (0x8000_0000u32 | message.len() as u32)
            .to_be_bytes()
            .to_vec();
        record.extend_from_slice(&message);
        let timeout = timeout.max(Duration::from_millis(1));
        self.stream.set_write_timeout(Some(timeout))?;
        self.stream.write_all(&record).map_err(timed_out_kind)?;
        self.stream.set_read_timeout(Some(timeout))?;
        loop {
            let reply = self.read_record()?;
            let mut r = XdrReader::new(&reply);
            if r.u32()? != self.xid {
                continue; // a late reply to an earlier call
            }
            if r.u32()? != 1 {
                return Err(garbled("not a reply"));
            }
            if r.u32()? != 0 {
                return Err(garbled("the call was denied"));
            }
            let _flavor = r.u32()?;
            let _verifier = r.opaque()?;
            match r.u32()? {
                0 => return Ok(r.bytes.to_vec()),
                1 => return Err(garbled("program unavailable")),
                2 => return Err(garbled("program version mismatch")),
                3 => return Err(garbled("procedure unavailable")),
                4 => return Err(garbled("garbage arguments")),
                other => return Err(garbled(&format!("accept status {other}"))),
            }
        }
    }

    fn read_record(&mut self) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        loop {
            let mut header = [0u8; 4];
            self.stream
                .read_exact(&mut header)
                .map_err(timed_out_kind)?;
            let word = u32::from_be_bytes(header);
            let len = (word & 0x7FFF_FFFF) as usize;
            if out.len() + len > 16 << 20 {
                return Err(garbled("record longer than 16 MiB"));
            }
            let start = out.len();
            out.resize(start + len, 0);
            self.stream
                .read_exact(&mut out[start..])
                .map_err(timed_out_kind)?;
            if word & 0x8000_0000 != 0 {
                return Ok(out);
            }
        }
    }
}

/// The core channel's port from `host`'s portmapper.
pub fn core_port(host: &str, portmapper_port: u16, timeout: Duration) -> io::Result<u16> {
    let mut portmapper = RpcClient::connect(host, portmapper_port, PORTMAPPER_PROGRAM, 2, timeout)?;
    let args = Xdr::default().u32(DEVICE_CORE).u32(1).u32(6).u32(0).0;
    let reply = portmapper.call(3, &args, timeout)?;
    let port = XdrReader::new(&reply).u32()?;
    match u16::try_from(port) {
        Ok(0) | Err(_) => Err(io::Error::new(
            io::ErrorKind::ConnectionRefused,
            format!("{host}'s portmapper knows no VXI-11 core channel"),
        )),
        Ok(port) => Ok(port),
    }
}

/// A link to one VXI-11 device.
pub struct Vxi11Link {
    core: RpcClient,
    link_id: u32,
    max_receive: u32,
    inbox: VecDeque<u8>,
    timeout: Duration,
}

impl Vxi11Link {
    /// Opens a link to `device` (`inst0`) at `host`: portmapper, core channel, `create_link`.
    pub fn open(host: &str, device: &str, timeout: Duration) -> io::Result<Vxi11Link> {
        Self::open_via(host, PORTMAPPER_PORT, device, timeout)
    }

    /// [`Vxi11Link::open`] with the portmapper on another port.
    pub fn open_via(
        host: &str,
        portmapper_port: u16,
        device: &str,
        timeout: Duration,
    ) -> io::Result<Vxi11Link> {
        let port = core_port(host, portmapper_port, timeout)?;
        let mut core = RpcClient::connect(host, port, DEVICE_CORE, 1, timeout)?;
        let args = Xdr::default()
            .u32(std::process::id())
            .u32(0) // lockDevice: false
            .u32(0) // lock_timeout
            .opaque(device.as_bytes())
            .0;
        let reply = core.call(10, &args, timeout)?;
        let mut r = XdrReader::new(&reply);
        let error = r.u32()?;
        if error != 0 {
            return Err(device_error(error, "create_link"));
        }
        let link_id = r.u32()?;
        let _abort_port = r.u32()?;
        let max_receive = r.u32()?.max(64);
        Ok(Vxi11Link {
            core,
            link_id,
            max_receive,
            inbox: VecDeque::new(),
            timeout,
        })
    }

    fn millis(timeout: Duration) -> u32 {
        u32::try_from(timeout.as_millis()).unwrap_or(u32::MAX)
    }
}

impl Link for Vxi11Link {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.inbox.is_empty() {
            let args = Xdr::default()
                .u32(self.link_id)
                .u32(READ_CHUNK)
                .u32(Self::millis(timeout))
                .u32(0) // lock_timeout
                .u32(0) // flags: no termination character
                .u32(0)
                .0;
            // The RPC itself may take the whole io_timeout, and a little more.
            let reply = self
                .core
                .call(12, &args, timeout + Duration::from_millis(500))?;
            let mut r = XdrReader::new(&reply);
            let error = r.u32()?;
            if error != 0 {
                return Err(device_error(error, "device_read"));
            }
            let _reason = r.u32()?;
            self.inbox.extend(r.opaque()?);
            if self.inbox.is_empty() {
                return Err(io::ErrorKind::TimedOut.into());
            }
        }
        let n = buf.len().min(self.inbox.len());
        for (slot, byte) in buf.iter_mut().zip(self.inbox.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }

    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        let chunks: Vec<&[u8]> = bytes.chunks(self.max_receive as usize).collect();
        for (i, chunk) in chunks.iter().enumerate() {
            let flags = if i + 1 == chunks.len() { END } else { 0 };
            let args = Xdr::default()
                .u32(self.link_id)
                .u32(Self::millis(timeout))
                .u32(0)
                .u32(flags)
                .opaque(chunk)
                .0;
            let reply = self
                .core
                .call(11, &args, timeout + Duration::from_millis(500))?;
            let error = XdrReader::new(&reply).u32()?;
            if error != 0 {
                return Err(device_error(error, "device_write"));
            }
        }
        Ok(())
    }

    fn clear_input(&mut self) -> io::Result<()> {
        self.inbox.clear();
        Ok(())
    }
}

impl Drop for Vxi11Link {
    fn drop(&mut self) {
        let args = Xdr::default().u32(self.link_id).0;
        let _ = self
            .core
            .call(23, &args, self.timeout.min(Duration::from_millis(500)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xdr_pads_opaque_data_to_four_bytes() {
        let bytes = Xdr::default().u32(7).opaque(b"inst0").0;
        assert_eq!(
            bytes,
            [0, 0, 0, 7, 0, 0, 0, 5, b'i', b'n', b's', b't', b'0', 0, 0, 0]
        );
        let mut r = XdrReader::new(&bytes);
        assert_eq!(r.u32().unwrap(), 7);
        assert_eq!(r.opaque().unwrap(), b"inst0");
        assert!(r.u32().is_err());
        let mut short = XdrReader::new(&[0, 0, 0, 9, 1, 2]);
        assert!(short.opaque().is_err());
    }

    #[test]
    fn device_errors_are_named() {
        assert_eq!(
            device_error(15, "device_read").kind(),
            io::ErrorKind::TimedOut
        );
        assert!(device_error(11, "create_link")
            .to_string()
            .contains("locked"));
    }
}
