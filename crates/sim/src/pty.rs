//! One emulator on one pseudo-terminal: the thread that owns the master end, reads the bytes a
//! driver writes to the slave end, feeds them to the instrument's `Emulator`, and writes its
//! replies back through the reply faults (delay, drop, garble). It also makes the port vanish
//! and come back.
//!
//! Pseudo-terminal facts this relies on (checked on Linux with serialport 4.10):
//! - The thread keeps the pair's slave handle open for the port's whole life and never calls
//!   `set_exclusive(false)` on it: that call takes a shared `flock`, which makes a driver's
//!   default (exclusive) `serialport::new(path, baud).open()` fail with "Unable to acquire
//!   exclusive lock". Untouched, the kept handle lets one driver open the path exclusively (a
//!   second open fails, as with a real port), close it and reopen it.
//! - Without an open slave handle, reading the master reports a hang-up (POLLHUP, which
//!   serialport turns into `BrokenPipe`) at once, until some process opens the slave: keeping
//!   the slave open avoids that busy loop and keeps the emulator alive between driver sessions.
//! - Vanishing closes the master (and the kept slave): a driver holding the slave gets
//!   `BrokenPipe` (POLLHUP) on its next read or write, and the path `/dev/pts/N` is gone at
//!   once (opening it fails with NotFound). A pty cannot get its old path back, so coming back
//!   makes a new pair: the new path is reported by the bench (ports, ports file, links). The
//!   kernel may hand out the same number again once every handle of the old pty is closed, so
//!   the new path can equal the old one when the driver had already closed its handle.

use std::io::{Read, Write};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use crate::error::SimError;
use crate::faults::garble;
use crate::role::Role;
use crate::world::Shared;

/// How long a read of the master waits before the thread looks at its control channel.
const POLL: Duration = Duration::from_millis(10);
/// How long a control request waits for the port thread's answer.
const CONTROL_TIMEOUT: Duration = Duration::from_secs(10);

/// Where an emulator sends its replies (the port thread applies the reply faults).
pub(crate) trait ReplySink {
    /// Sends one complete reply, terminator included.
    fn send(&mut self, reply: &[u8]);
}

impl ReplySink for Vec<Vec<u8>> {
    fn send(&mut self, reply: &[u8]) {
        self.push(reply.to_vec());
    }
}

/// An instrument's byte protocol.
pub(crate) trait Emulator: Send {
    /// Handles bytes received from the driver (any bytes: never panics).
    fn on_bytes(&mut self, bytes: &[u8], out: &mut dyn ReplySink);
    /// Forgets a partial command (the port came back).
    fn reset_input(&mut self);
    /// Nothing arrived for one poll interval (10 ms): a silence, which ends a frame of a
    /// protocol framed by silence (Modbus RTU). Line protocols ignore it.
    fn on_idle(&mut self, _out: &mut dyn ReplySink) {}
}

/// One pseudo-terminal pair: the master the thread serves, the slave it keeps open.
struct Pty {
    master: TTYPort,
    _slave: TTYPort,
    path: String,
}

fn open_pty(role: Role) -> Result<Pty, SimError> {
    let (mut master, slave) = TTYPort::pair().map_err(|source| SimError::Pty { role, source })?;
    master
        .set_timeout(POLL)
        .map_err(|source| SimError::Pty { role, source })?;
    let path = slave.name().ok_or_else(|| SimError::Pty {
        role,
        source: serialport::Error::new(
            serialport::ErrorKind::Unknown,
            "the pseudo-terminal has no name",
        ),
    })?;
    Ok(Pty {
        master,
        _slave: slave,
        path,
    })
}

enum PortCommand {
    Vanish(SyncSender<Result<(), SimError>>),
    Reappear(SyncSender<Result<String, SimError>>),
}

/// The bench's handle on one port thread.
pub(crate) struct PortHandle {
    role: Role,
    commands: Option<Sender<PortCommand>>,
    path: Arc<Mutex<Option<String>>>,
    thread: Option<JoinHandle<()>>,
}

impl PortHandle {
    /// Opens a pseudo-terminal for `role` and starts serving it with `emulator`.
    pub(crate) fn spawn(
        role: Role,
        emulator: Box<dyn Emulator>,
        shared: Arc<Shared>,
    ) -> Result<Self, SimError> {
        let pty = open_pty(role)?;
        let path = Arc::new(Mutex::new(Some(pty.path.clone())));
        let (tx, rx) = mpsc::channel();
        let thread_path = Arc::clone(&path);
        let thread = std::thread::Builder::new()
            .name(format!("sim-{role}"))
            .spawn(move || serve(role, emulator, shared, rx, thread_path, Some(pty)))
            .map_err(|source| SimError::Io {
                path: role.name().into(),
                source,
            })?;
        Ok(PortHandle {
            role,
            commands: Some(tx),
            path,
            thread: Some(thread),
        })
    }

    /// The slave's path, or `None` while vanished.
    pub(crate) fn path(&self) -> Option<String> {
        crate::sync::lock(&self.path).clone()
    }

    fn request<T>(
        &self,
        make: impl FnOnce(SyncSender<Result<T, SimError>>) -> PortCommand,
    ) -> Result<T, SimError> {
        let (ack_tx, ack_rx) = mpsc::sync_channel(1);
        let sender = self
            .commands
            .as_ref()
            .ok_or(SimError::NotResponding(self.role))?;
        sender
            .send(make(ack_tx))
            .map_err(|_| SimError::NotResponding(self.role))?;
        ack_rx
            .recv_timeout(CONTROL_TIMEOUT)
            .map_err(|_| SimError::NotResponding(self.role))?
    }

    /// Closes the pseudo-terminal (returns once it is closed).
    pub(crate) fn vanish(&self) -> Result<(), SimError> {
        self.request(PortCommand::Vanish)
    }

    /// Opens a new pseudo-terminal for a vanished port; returns its path.
    pub(crate) fn reappear(&self) -> Result<String, SimError> {
        self.request(PortCommand::Reappear)
    }

    /// Stops the thread (the caller has signalled the shutdown) and waits for it.
    pub(crate) fn join(&mut self) {
        self.commands = None;
        if let Some(thread) = self.thread.take() {
            if thread.join().is_err() {
                tracing::error!(role = %self.role, "emulator thread panicked");
            }
        }
    }
}

impl Drop for PortHandle {
    fn drop(&mut self) {
        self.join();
    }
}

/// Writes replies to the master (or any writer: a LAN connection) through the reply faults.
pub(crate) struct PtySink<'a, W: Write> {
    /// Where the replies go.
    pub(crate) master: &'a mut W,
    /// Whose faults apply.
    pub(crate) role: Role,
    /// The bench (its faults and clock).
    pub(crate) shared: &'a Shared,
}

impl<W: Write> ReplySink for PtySink<'_, W> {
    fn send(&mut self, reply: &[u8]) {
        let action = self.shared.world().faults.take_reply_action(self.role);
        if let Some(delay) = action.delay {
            if !self.shared.sleep_wall(delay) {
                return;
            }
        }
        if action.drop {
            tracing::debug!(role = %self.role, "reply dropped by fault");
            return;
        }
        let mut bytes = if action.garble {
            garble(reply, &mut self.shared.world().rng)
        } else {
            reply.to_vec()
        };
        if action.corrupt_crc {
            if let Some(last) = bytes.last_mut() {
                *last ^= 0xFF;
            }
        }
        if let Err(e) = self.master.write_all(&bytes) {
            tracing::debug!(role = %self.role, error = %e, "reply not written");
        }
    }
}

fn serve(
    role: Role,
    mut emulator: Box<dyn Emulator>,
    shared: Arc<Shared>,
    commands: Receiver<PortCommand>,
    path: Arc<Mutex<Option<String>>>,
    mut pty: Option<Pty>,
) {
    let mut buf = [0u8; 512];
    while !shared.shutdown.is_stopped() {
        let command = if pty.is_some() {
            match commands.try_recv() {
                Ok(c) => Some(c),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => break,
            }
        } else {
            match commands.recv_timeout(POLL) {
                Ok(c) => Some(c),
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        };
        match command {
            Some(PortCommand::Vanish(ack)) => {
                let result = match pty.take() {
                    Some(closed) => {
                        drop(closed);
                        *crate::sync::lock(&path) = None;
                        tracing::info!(%role, "port vanished");
                        Ok(())
                    }
                    None => Err(SimError::PortState {
                        role,
                        state: "vanished",
                    }),
                };
                let _ = ack.send(result);
                continue;
            }
            Some(PortCommand::Reappear(ack)) => {
                let result = if pty.is_some() {
                    Err(SimError::PortState {
                        role,
                        state: "present",
                    })
                } else {
                    open_pty(role).map(|new| {
                        let new_path = new.path.clone();
                        *crate::sync::lock(&path) = Some(new_path.clone());
                        emulator.reset_input();
                        pty = Some(new);
                        tracing::info!(%role, path = %new_path, "port came back");
                        new_path
                    })
                };
                let _ = ack.send(result);
                continue;
            }
            None => {}
        }
        let Some(port) = pty.as_mut() else { continue };
        match port.master.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                let mut sink = PtySink {
                    master: &mut port.master,
                    role,
                    shared: &shared,
                };
                emulator.on_bytes(&buf[..n], &mut sink);
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                let mut sink = PtySink {
                    master: &mut port.master,
                    role,
                    shared: &shared,
                };
                emulator.on_idle(&mut sink);
            }
            Err(e) => {
                tracing::debug!(%role, error = %e, "master read failed");
                shared.shutdown.sleep(POLL);
            }
        }
    }
}
