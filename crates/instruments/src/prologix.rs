//! GPIB through a Prologix GPIB-USB (or AR488) adapter: a serial port that takes `++`
//! commands (Prologix GPIB-USB Controller User Manual 6.107, sections 7 and 8).
//!
//! One adapter is one bus, shared by every instrument behind it: the first link opened on an
//! adapter's port opens the port and sets the adapter up (`++mode 1`, `++auto 0`, `++eoi 1`,
//! `++eos 2`, `++eot_enable 0`, `++read_tmo_ms`, checked by `++ver`); later links to other
//! addresses share it (a process-wide registry by port path). Each write and each read takes
//! the bus for itself, addresses its instrument first when another one was addressed last
//! (`++addr PAD [SAD]`), and gives the bus back, so the commands of several instruments never
//! interleave within one message.
//!
//! Writing: the data is escaped (CR, LF, ESC and `+` preceded by ESC, section 7.1), the one
//! terminator the transport added is sent unescaped (it ends the adapter's message, which the
//! adapter replaces by `++eos 2`: LF, with EOI on it). Reading: `++read eoi`, then the bytes
//! the instrument sends until its EOI; the adapter does not mark the end, so a read ends when
//! the bytes asked for have come, at a line feed, or after a silence of [`SILENCE`]. With no
//! byte within the adapter's `++read_tmo_ms`, `++read eoi` is sent again until the caller's
//! timeout.

use std::collections::{HashMap, VecDeque};
use std::io::{self, Read, Write};
use std::sync::{Arc, Mutex, OnceLock, Weak};
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, SerialPort};

use crate::error::{quoted_bytes, Error, Result};
use crate::link::{open_serial, Link, WIRE};
use crate::resource::GpibAdapter;
use crate::settings::PortSettings;

/// How long the bytes of one GPIB message may pause before the message is taken as complete.
pub const SILENCE: Duration = Duration::from_millis(20);

/// The adapter's `++read_tmo_ms`: its wait for each byte of a `++read`, ms (Prologix allows
/// 1..=3000).
pub const READ_TMO_MS: u64 = 500;

/// Escapes `data` for the adapter: CR, LF, ESC and `+` are preceded by ESC.
pub fn escape(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + 4);
    for &byte in data {
        if matches!(byte, b'\r' | b'\n' | 0x1B | b'+') {
            out.push(0x1B);
        }
        out.push(byte);
    }
    out
}

/// The adapter's commands to address `address` (and `secondary`): `++addr 22` or `++addr 9 96`.
pub fn addr_command(address: u8, secondary: Option<u8>) -> String {
    match secondary {
        Some(s) => format!("++addr {address} {s}"),
        None => format!("++addr {address}"),
    }
}

/// The set-up sent to the adapter when its port is opened, in order. AR488 takes the same
/// commands (its manual: "Prologix compatible"); only the range of `++read_tmo_ms` differs, and
/// [`READ_TMO_MS`] lies in both.
pub fn setup_commands() -> Vec<String> {
    vec![
        "++mode 1".to_owned(),
        "++auto 0".to_owned(),
        "++eoi 1".to_owned(),
        "++eos 2".to_owned(),
        "++eot_enable 0".to_owned(),
        format!("++read_tmo_ms {READ_TMO_MS}"),
    ]
}

/// One adapter: its serial port and the address it last talked to.
struct Bus {
    adapter: String,
    port: Box<dyn SerialPort>,
    addressed: Option<(u8, Option<u8>)>,
    version: String,
}

type Registry = Mutex<HashMap<String, Weak<Mutex<Bus>>>>;

fn registry() -> &'static Registry {
    static BUSES: OnceLock<Registry> = OnceLock::new();
    BUSES.get_or_init(Default::default)
}

fn lock(bus: &Mutex<Bus>) -> std::sync::MutexGuard<'_, Bus> {
    bus.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Bus {
    fn open(adapter: &GpibAdapter, settings: &PortSettings) -> Result<Bus> {
        let shown = adapter.to_string();
        let port = open_serial(&adapter.port, settings, &shown)?;
        let mut bus = Bus {
            adapter: shown.clone(),
            port,
            addressed: None,
            version: String::new(),
        };
        let lost = |e: io::Error| Error::Open {
            port: shown.clone(),
            reason: format!("the GPIB adapter does not answer: {e}"),
        };
        for command in setup_commands() {
            bus.send_line(command.as_bytes(), settings.timeout())
                .map_err(lost)?;
        }
        bus.send_line(b"++ver", settings.timeout()).map_err(lost)?;
        let version = bus.read_until_lf(settings.timeout()).map_err(lost)?;
        let version = String::from_utf8_lossy(&version).trim().to_owned();
        if version.is_empty() {
            return Err(Error::Open {
                port: shown,
                reason: "the GPIB adapter sent nothing to ++ver: is this its port?".into(),
            });
        }
        tracing::info!(adapter = %bus.adapter, %version, "GPIB adapter set up");
        bus.version = version;
        Ok(bus)
    }

    fn send_line(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        let mut line = bytes.to_vec();
        line.push(b'\n');
        tracing::trace!(target: WIRE, port = %self.adapter, bytes = %quoted_bytes(&line), "sent");
        self.port.set_timeout(timeout)?;
        self.port.write_all(&line)
    }

    fn address(&mut self, address: u8, secondary: Option<u8>, timeout: Duration) -> io::Result<()> {
        if self.addressed != Some((address, secondary)) {
            self.addressed = None;
            self.send_line(addr_command(address, secondary).as_bytes(), timeout)?;
            self.addressed = Some((address, secondary));
        }
        Ok(())
    }

    /// Reads up to a line feed (the adapter's own replies).
    fn read_until_lf(&mut self, timeout: Duration) -> io::Result<Vec<u8>> {
        let deadline = Instant::now() + timeout;
        let mut out = Vec::new();
        let mut byte = [0u8; 1];
        while Instant::now() < deadline {
            self.port
                .set_timeout(deadline.saturating_duration_since(Instant::now()))?;
            match self.port.read(&mut byte) {
                Ok(0) => return Err(io::ErrorKind::UnexpectedEof.into()),
                Ok(_) if byte[0] == b'\n' => return Ok(out),
                Ok(_) => out.push(byte[0]),
                Err(e) if e.kind() == io::ErrorKind::TimedOut => break,
                Err(e) => return Err(e),
            }
        }
        Err(io::ErrorKind::TimedOut.into())
    }

    /// One `++read eoi`: the instrument's bytes into `inbox` until `wanted` bytes, a line feed
    /// or a silence; nothing within the adapter's read timeout leaves `inbox` as it was.
    fn read_message(
        &mut self,
        inbox: &mut VecDeque<u8>,
        wanted: usize,
        wait: Duration,
    ) -> io::Result<()> {
        self.send_line(b"++read eoi", wait)?;
        let first_deadline = Instant::now() + wait;
        let mut last_byte: Option<Instant> = None;
        let mut chunk = [0u8; 256];
        let mut got = 0usize;
        loop {
            let timeout = match last_byte {
                Some(t) => SILENCE.saturating_sub(t.elapsed()),
                None => first_deadline.saturating_duration_since(Instant::now()),
            };
            if timeout.is_zero() {
                return Ok(());
            }
            self.port.set_timeout(timeout)?;
            match self.port.read(&mut chunk) {
                Ok(0) => return Err(io::ErrorKind::UnexpectedEof.into()),
                Ok(n) => {
                    tracing::trace!(target: WIRE, port = %self.adapter,
                        bytes = %quoted_bytes(&chunk[..n]), "received");
                    inbox.extend(&chunk[..n]);
                    got += n;
                    if got >= wanted || chunk[n - 1] == b'\n' {
                        return Ok(());
                    }
                    last_byte = Some(Instant::now());
                }
                Err(e) if e.kind() == io::ErrorKind::TimedOut => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }
}

/// One instrument on an adapter's bus.
pub struct PrologixLink {
    bus: Arc<Mutex<Bus>>,
    address: u8,
    secondary: Option<u8>,
    inbox: VecDeque<u8>,
}

impl PrologixLink {
    /// The link to `address` on `adapter`'s bus, opening and setting up the adapter if no
    /// other link holds it. `shown` names the instrument in errors.
    pub fn open(
        adapter: &GpibAdapter,
        address: u8,
        secondary: Option<u8>,
        settings: &PortSettings,
        shown: &str,
    ) -> Result<PrologixLink> {
        let mut buses = registry().lock().unwrap_or_else(|p| p.into_inner());
        buses.retain(|_, bus| bus.strong_count() > 0);
        let bus = match buses.get(&adapter.port).and_then(Weak::upgrade) {
            Some(bus) => bus,
            None => {
                let bus = Arc::new(Mutex::new(Bus::open(adapter, settings).map_err(
                    |e| match e {
                        Error::Open { reason, .. } => Error::Open {
                            port: shown.to_owned(),
                            reason,
                        },
                        other => other,
                    },
                )?));
                buses.insert(adapter.port.clone(), Arc::downgrade(&bus));
                bus
            }
        };
        Ok(PrologixLink {
            bus,
            address,
            secondary,
            inbox: VecDeque::new(),
        })
    }

    /// The adapter's `++ver` answer.
    pub fn adapter_version(&self) -> String {
        lock(&self.bus).version.clone()
    }
}

impl Link for PrologixLink {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let deadline = Instant::now() + timeout;
        while self.inbox.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(io::ErrorKind::TimedOut.into());
            }
            let wait = left.min(Duration::from_millis(READ_TMO_MS + 50));
            let mut bus = lock(&self.bus);
            bus.address(self.address, self.secondary, wait)?;
            bus.read_message(&mut self.inbox, buf.len(), wait)?;
        }
        let n = buf.len().min(self.inbox.len());
        for (slot, byte) in buf.iter_mut().zip(self.inbox.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }

    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        let body = bytes
            .strip_suffix(b"\r\n")
            .or_else(|| bytes.strip_suffix(b"\n"))
            .unwrap_or(bytes);
        let mut bus = lock(&self.bus);
        bus.address(self.address, self.secondary, timeout)?;
        bus.send_line(&escape(body), timeout)
    }

    fn clear_input(&mut self) -> io::Result<()> {
        self.inbox.clear();
        let bus = lock(&self.bus);
        bus.port.clear(ClearBuffer::Input)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_as_the_manual_shows() {
        // Section 7.1's example: 00 01 02 13 03 10 04 27 05 43 06.
        let data = [0u8, 1, 2, 13, 3, 10, 4, 27, 5, 43, 6];
        assert_eq!(
            escape(&data),
            [0u8, 1, 2, 27, 13, 3, 27, 10, 4, 27, 27, 5, 27, 43, 6]
        );
        assert_eq!(escape(b"DCV 10"), b"DCV 10");
    }

    #[test]
    fn addresses_and_set_up() {
        assert_eq!(addr_command(22, None), "++addr 22");
        assert_eq!(addr_command(9, Some(96)), "++addr 9 96");
        let setup = setup_commands();
        assert_eq!(setup[0], "++mode 1");
        assert!(setup.contains(&"++auto 0".to_owned()));
        assert!(setup.contains(&format!("++read_tmo_ms {READ_TMO_MS}")));
    }
}
