//! One emulated LAN instrument: its emulator served on a raw TCP socket (SCPI-RAW, any number
//! of connections, each one byte stream) and over VXI-11 (a core channel, and, when asked, a
//! portmapper on port 111 of the instrument's address). Replies pass through the role's reply
//! faults as on a pty.
//!
//! Vanishing (a pulled LAN cable, a meter switched off) closes the listeners and every open
//! connection: a client reading gets the end of the stream, a new connection is refused.
//! Coming back listens again on the same ports (a LAN instrument keeps its address).
//!
//! VXI-11 (rev. 1.0, ONC RPC of RFC 5531 with record marking): the portmapper answers
//! `GETPORT` (procedure 3) of program 0x0607AF with the core channel's port and `NULL` (0);
//! the core channel answers `create_link` (10), `device_write` (11: the data to the emulator),
//! `device_read` (12: the emulator's replies, up to the requested size, END when a reply is
//! complete; error 15 after `io_timeout` when there is none), `device_readstb` (13),
//! `device_clear` (15), `destroy_link` (23), and error 4 for an unknown link.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::error::SimError;
use crate::pty::{Emulator, PtySink};
use crate::role::Role;
use crate::world::Shared;

const POLL: Duration = Duration::from_millis(10);

/// What the connection threads share.
struct LanState {
    role: Role,
    up: AtomicBool,
    generation: AtomicU64,
    emulator: Mutex<Box<dyn Emulator>>,
    shared: Arc<Shared>,
}

impl LanState {
    fn alive(&self, generation: u64) -> bool {
        !self.shared.shutdown.is_stopped()
            && self.up.load(Ordering::SeqCst)
            && self.generation.load(Ordering::SeqCst) == generation
    }
}

/// The ports one LAN instrument listens on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LanPorts {
    /// The raw socket (SCPI-RAW).
    pub socket: SocketAddr,
    /// The VXI-11 core channel.
    pub vxi11_core: SocketAddr,
    /// The portmapper, when one was asked for.
    pub portmapper: Option<SocketAddr>,
}

/// The bench's handle on one LAN instrument.
pub(crate) struct LanHandle {
    state: Arc<LanState>,
    ports: LanPorts,
    threads: Vec<JoinHandle<()>>,
}

fn bind(host: &str, port: u16, role: Role) -> Result<TcpListener, SimError> {
    let listener = TcpListener::bind((host, port)).map_err(|source| SimError::Io {
        path: format!("{role} on {host}:{port}").into(),
        source,
    })?;
    listener
        .set_nonblocking(true)
        .map_err(|source| SimError::Io {
            path: format!("{role} on {host}:{port}").into(),
            source,
        })?;
    Ok(listener)
}

impl LanHandle {
    /// Listens for `role` on `host`: the raw socket on `socket_port` (0: any free port), the
    /// VXI-11 core channel on a free port, and the portmapper on `portmapper_port` when given.
    pub(crate) fn spawn(
        role: Role,
        emulator: Box<dyn Emulator>,
        shared: Arc<Shared>,
        host: &str,
        socket_port: u16,
        portmapper_port: Option<u16>,
    ) -> Result<Self, SimError> {
        let state = Arc::new(LanState {
            role,
            up: AtomicBool::new(true),
            generation: AtomicU64::new(0),
            emulator: Mutex::new(emulator),
            shared,
        });
        let socket = bind(host, socket_port, role)?;
        let core = bind(host, 0, role)?;
        let local = |l: &TcpListener| {
            l.local_addr().map_err(|source| SimError::Io {
                path: format!("{role} on {host}").into(),
                source,
            })
        };
        let core_addr = local(&core)?;
        let portmapper = match portmapper_port {
            Some(port) => Some(bind(host, port, role)?),
            None => None,
        };
        let ports = LanPorts {
            socket: local(&socket)?,
            vxi11_core: core_addr,
            portmapper: portmapper.as_ref().map(local).transpose()?,
        };
        let mut threads = Vec::new();
        let spawn = |name: String, job: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(name)
                .spawn(job)
                .map_err(|source| SimError::Io {
                    path: role.name().into(),
                    source,
                })
        };
        let s = Arc::clone(&state);
        threads.push(spawn(
            format!("sim-{role}-socket"),
            Box::new(move || listen(s, socket, serve_socket)),
        )?);
        let s = Arc::clone(&state);
        threads.push(spawn(
            format!("sim-{role}-vxi11"),
            Box::new(move || listen(s, core, serve_core)),
        )?);
        if let Some(port) = portmapper_port {
            let udp = std::net::UdpSocket::bind((host, port)).map_err(|source| SimError::Io {
                path: format!("{role}'s portmapper on {host}:{port}/udp").into(),
                source,
            })?;
            let s = Arc::clone(&state);
            let core_port = u32::from(core_addr.port());
            threads.push(spawn(
                format!("sim-{role}-portmap-udp"),
                Box::new(move || serve_portmapper_udp(&s, &udp, core_port)),
            )?);
        }
        if let Some(listener) = portmapper {
            let s = Arc::clone(&state);
            let core_port = u32::from(core_addr.port());
            threads.push(spawn(
                format!("sim-{role}-portmap"),
                Box::new(move || {
                    listen(s, listener, move |state, stream, generation| {
                        serve_portmapper(state, stream, generation, core_port)
                    })
                }),
            )?);
        }
        Ok(LanHandle {
            state,
            ports,
            threads,
        })
    }

    /// The ports it listens on.
    pub(crate) fn ports(&self) -> LanPorts {
        self.ports
    }

    /// True unless vanished.
    pub(crate) fn is_up(&self) -> bool {
        self.state.up.load(Ordering::SeqCst)
    }

    /// Drops every connection and refuses new ones.
    pub(crate) fn vanish(&self) -> Result<(), SimError> {
        if !self.state.up.swap(false, Ordering::SeqCst) {
            return Err(SimError::PortState {
                role: self.state.role,
                state: "vanished",
            });
        }
        self.state.generation.fetch_add(1, Ordering::SeqCst);
        // Let the threads see it: listeners closed, connections shut, before returning.
        std::thread::sleep(3 * POLL);
        tracing::info!(role = %self.state.role, "LAN instrument vanished");
        Ok(())
    }

    /// Listens again on the same ports.
    pub(crate) fn reappear(&self) -> Result<(), SimError> {
        if self.state.up.swap(true, Ordering::SeqCst) {
            return Err(SimError::PortState {
                role: self.state.role,
                state: "present",
            });
        }
        lock(&self.state.emulator).reset_input();
        tracing::info!(role = %self.state.role, "LAN instrument came back");
        Ok(())
    }

    /// Waits for the threads (the bench has signalled the shutdown).
    pub(crate) fn join(&mut self) {
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

fn lock<T: ?Sized>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|p| p.into_inner())
}

/// Accepts connections while up (the listener is closed while vanished, so connecting is
/// refused), each served on its own thread by `serve`.
fn listen<F>(state: Arc<LanState>, listener: TcpListener, serve: F)
where
    F: Fn(&LanState, TcpStream, u64) + Send + Sync + Clone + 'static,
{
    let address = listener.local_addr().ok();
    let mut listener = Some(listener);
    let mut connections: Vec<JoinHandle<()>> = Vec::new();
    while !state.shared.shutdown.is_stopped() {
        if !state.up.load(Ordering::SeqCst) {
            listener = None;
            state.shared.shutdown.sleep(POLL);
            continue;
        }
        if listener.is_none() {
            listener = address.and_then(|a| TcpListener::bind(a).ok());
            if let Some(l) = &listener {
                let _ = l.set_nonblocking(true);
            } else {
                state.shared.shutdown.sleep(POLL);
                continue;
            }
        }
        let Some(l) = &listener else { continue };
        match l.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                let generation = state.generation.load(Ordering::SeqCst);
                let s = Arc::clone(&state);
                let serve = serve.clone();
                if let Ok(handle) = std::thread::Builder::new()
                    .name(format!("sim-{}-conn", state.role))
                    .spawn(move || serve(&s, stream, generation))
                {
                    connections.push(handle);
                }
                connections.retain(|c| !c.is_finished());
            }
            Err(_) => {
                state.shared.shutdown.sleep(POLL);
            }
        }
    }
    for connection in connections {
        let _ = connection.join();
    }
}

fn serve_socket(state: &LanState, mut stream: TcpStream, generation: u64) {
    let _ = stream.set_read_timeout(Some(POLL));
    let mut buf = [0u8; 1024];
    while state.alive(generation) {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(_) if !state.alive(generation) => break,
            Ok(n) => {
                let mut emulator = lock(&state.emulator);
                let mut sink = PtySink {
                    master: &mut stream,
                    role: state.role,
                    shared: &state.shared,
                };
                emulator.on_bytes(&buf[..n], &mut sink);
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
    }
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

/// One ONC RPC record (all fragments), or `None` at the end of the stream or when the
/// instrument went away.
fn read_record(state: &LanState, stream: &mut TcpStream, generation: u64) -> Option<Vec<u8>> {
    let mut record = Vec::new();
    loop {
        let mut header = [0u8; 4];
        read_full(state, stream, generation, &mut header)?;
        let word = u32::from_be_bytes(header);
        let len = (word & 0x7FFF_FFFF) as usize;
        if record.len() + len > 1 << 20 {
            return None;
        }
        let start = record.len();
        record.resize(start + len, 0);
        read_full(state, stream, generation, &mut record[start..])?;
        if word & 0x8000_0000 != 0 {
            return Some(record);
        }
    }
}

fn read_full(
    state: &LanState,
    stream: &mut TcpStream,
    generation: u64,
    buf: &mut [u8],
) -> Option<()> {
    let _ = stream.set_read_timeout(Some(POLL));
    let mut filled = 0;
    while filled < buf.len() {
        if !state.alive(generation) {
            return None;
        }
        match stream.read(&mut buf[filled..]) {
            Ok(0) => return None,
            Ok(n) => filled += n,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return None,
        }
    }
    Some(())
}

/// Big-endian words of an XDR message.
struct Words<'a>(&'a [u8]);

impl Words<'_> {
    fn u32(&mut self) -> Option<u32> {
        let (word, rest) = self.0.split_first_chunk::<4>()?;
        self.0 = rest;
        Some(u32::from_be_bytes(*word))
    }

    fn opaque(&mut self) -> Option<Vec<u8>> {
        let len = self.u32()? as usize;
        let padded = len.checked_add((4 - len % 4) % 4)?;
        if self.0.len() < padded {
            return None;
        }
        let data = self.0[..len].to_vec();
        self.0 = &self.0[padded..];
        Some(data)
    }
}

fn push_u32(out: &mut Vec<u8>, value: u32) {
    out.extend_from_slice(&value.to_be_bytes());
}

fn push_opaque(out: &mut Vec<u8>, data: &[u8]) {
    push_u32(out, data.len() as u32);
    out.extend_from_slice(data);
    out.resize(out.len() + (4 - data.len() % 4) % 4, 0);
}

/// A call's header: xid, program, version, procedure, and the arguments after it.
fn parse_call(record: &[u8]) -> Option<(u32, u32, u32, u32, Words<'_>)> {
    let mut w = Words(record);
    let xid = w.u32()?;
    if w.u32()? != 0 || w.u32()? != 2 {
        return None;
    }
    let (program, version, procedure) = (w.u32()?, w.u32()?, w.u32()?);
    let _cred_flavor = w.u32()?;
    w.opaque()?;
    let _verf_flavor = w.u32()?;
    w.opaque()?;
    Some((xid, program, version, procedure, w))
}

/// Sends an accepted reply with `accept_stat` and `results`.
fn reply(stream: &mut TcpStream, xid: u32, accept_stat: u32, results: &[u8]) -> bool {
    let mut body = Vec::with_capacity(24 + results.len());
    for word in [xid, 1, 0, 0, 0, accept_stat] {
        push_u32(&mut body, word);
    }
    body.extend_from_slice(results);
    let mut record = (0x8000_0000u32 | body.len() as u32).to_be_bytes().to_vec();
    record.extend_from_slice(&body);
    stream.write_all(&record).is_ok()
}

fn serve_portmapper(state: &LanState, mut stream: TcpStream, generation: u64, core_port: u32) {
    while let Some(record) = read_record(state, &mut stream, generation) {
        let Some((xid, program, _version, procedure, mut args)) = parse_call(&record) else {
            return;
        };
        let ok = match (program, procedure) {
            (100_000, 0) => reply(&mut stream, xid, 0, &[]),
            (100_000, 3) => {
                let wanted = args.u32();
                let mut results = Vec::new();
                push_u32(
                    &mut results,
                    if wanted == Some(0x0607AF) {
                        core_port
                    } else {
                        0
                    },
                );
                reply(&mut stream, xid, 0, &results)
            }
            (100_000, _) => reply(&mut stream, xid, 3, &[]),
            _ => reply(&mut stream, xid, 1, &[]),
        };
        if !ok {
            return;
        }
    }
}

/// The portmapper over UDP (how VISA libraries find instruments: `GETPORT` sent to every
/// address of a subnet or its broadcast address); silent while the instrument is vanished.
fn serve_portmapper_udp(state: &LanState, socket: &std::net::UdpSocket, core_port: u32) {
    let _ = socket.set_read_timeout(Some(POLL));
    let mut buf = [0u8; 1024];
    while !state.shared.shutdown.is_stopped() {
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        if !state.up.load(Ordering::SeqCst) {
            continue;
        }
        let Some((xid, program, _version, procedure, mut args)) = parse_call(&buf[..n]) else {
            continue;
        };
        if program != 100_000 || procedure != 3 {
            continue;
        }
        let wanted = args.u32();
        let mut reply = Vec::new();
        for word in [xid, 1, 0, 0, 0, 0] {
            push_u32(&mut reply, word);
        }
        push_u32(
            &mut reply,
            if wanted == Some(0x0607AF) {
                core_port
            } else {
                0
            },
        );
        let _ = socket.send_to(&reply, from);
    }
}

/// Replies the emulator produced for one VXI-11 link, not yet read.
#[derive(Default)]
struct Outbox {
    messages: VecDeque<Vec<u8>>,
}

fn serve_core(state: &LanState, mut stream: TcpStream, generation: u64) {
    let mut links: std::collections::BTreeMap<u32, Outbox> = Default::default();
    let mut next_link = 1u32;
    while let Some(record) = read_record(state, &mut stream, generation) {
        let Some((xid, program, _version, procedure, mut args)) = parse_call(&record) else {
            return;
        };
        if program != 0x0607AF {
            if !reply(&mut stream, xid, 1, &[]) {
                return;
            }
            continue;
        }
        let mut results = Vec::new();
        match procedure {
            0 => {}
            10 => {
                let _client = args.u32();
                let _lock = args.u32();
                let _lock_timeout = args.u32();
                let device = args.opaque().unwrap_or_default();
                if device.eq_ignore_ascii_case(b"inst0") || device.eq_ignore_ascii_case(b"inst") {
                    let id = next_link;
                    next_link += 1;
                    links.insert(id, Outbox::default());
                    for word in [0, id, 0, 1024] {
                        push_u32(&mut results, word);
                    }
                } else {
                    for word in [3, 0, 0, 0] {
                        push_u32(&mut results, word);
                    }
                }
            }
            11 => {
                let link = args.u32().unwrap_or(0);
                let (_io, _lock, _flags) = (args.u32(), args.u32(), args.u32());
                let data = args.opaque().unwrap_or_default();
                match links.get_mut(&link) {
                    Some(outbox) => {
                        let mut written: Vec<u8> = Vec::new();
                        {
                            let mut emulator = lock(&state.emulator);
                            let mut sink = PtySink {
                                master: &mut written,
                                role: state.role,
                                shared: &state.shared,
                            };
                            emulator.on_bytes(&data, &mut sink);
                        }
                        if !written.is_empty() {
                            outbox.messages.push_back(written);
                        }
                        push_u32(&mut results, 0);
                        push_u32(&mut results, data.len() as u32);
                    }
                    None => {
                        push_u32(&mut results, 4);
                        push_u32(&mut results, 0);
                    }
                }
            }
            12 => {
                let link = args.u32().unwrap_or(0);
                let request = args.u32().unwrap_or(0).max(1) as usize;
                let io_timeout_ms = args.u32().unwrap_or(0);
                match links.get_mut(&link) {
                    Some(outbox) => {
                        if outbox.messages.is_empty() {
                            let wait = Duration::from_millis(u64::from(io_timeout_ms).min(10_000));
                            state.shared.sleep_wall(wait);
                            for word in [15, 0] {
                                push_u32(&mut results, word);
                            }
                            push_opaque(&mut results, &[]);
                        } else {
                            let message = outbox.messages.front_mut().expect("not empty");
                            let n = request.min(message.len());
                            let data: Vec<u8> = message.drain(..n).collect();
                            let reason = if message.is_empty() {
                                outbox.messages.pop_front();
                                0x04
                            } else {
                                0x01
                            };
                            push_u32(&mut results, 0);
                            push_u32(&mut results, reason);
                            push_opaque(&mut results, &data);
                        }
                    }
                    None => {
                        for word in [4, 0] {
                            push_u32(&mut results, word);
                        }
                        push_opaque(&mut results, &[]);
                    }
                }
            }
            13 => {
                let known = links.contains_key(&args.u32().unwrap_or(0));
                push_u32(&mut results, if known { 0 } else { 4 });
                push_u32(&mut results, 0);
            }
            15 | 23 => {
                let link = args.u32().unwrap_or(0);
                let known = if procedure == 23 {
                    links.remove(&link).is_some()
                } else {
                    links.get_mut(&link).map(|o| o.messages.clear()).is_some()
                };
                push_u32(&mut results, if known { 0 } else { 4 });
            }
            _ => {
                if !reply(&mut stream, xid, 3, &[]) {
                    return;
                }
                continue;
            }
        }
        if !reply(&mut stream, xid, 0, &results) {
            return;
        }
    }
    let _ = stream.shutdown(std::net::Shutdown::Both);
}
