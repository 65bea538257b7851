//! A Prologix GPIB-USB controller on a pseudo-terminal (role `gpib_adapter`) with GPIB
//! devices behind it (3458A meters, [`crate::hp3458a`]), after the Prologix GPIB-USB
//! Controller User Manual 6.107.
//!
//! From the host: bytes up to an unescaped CR or LF are one message; ESC makes the next byte
//! literal (section 7). A message starting with an unescaped `++` is a command to the adapter;
//! any other goes to the addressed device with the `++eos` termination appended (0 CR LF,
//! 1 CR, 2 LF, 3 none). Commands: `++addr [pad [sad]]`, `++auto [0|1]` (read-after-write),
//! `++clr`, `++eoi [0|1]`, `++eos [0..3]`, `++eot_enable [0|1]`, `++eot_char [n]`, `++ifc`,
//! `++loc`, `++mode [0|1]`, `++read [eoi|n]`, `++read_tmo_ms [n]`, `++rst`, `++savecfg`,
//! `++spoll`, `++trg`, `++ver`; unknown ones are ignored, as the adapter does.
//!
//! To the host: `++read` (or read-after-write) sends the addressed device's next message as
//! it is (plus `++eot_char` when `++eot_enable 1`); when the device has nothing within
//! `++read_tmo_ms` (wall time, as the adapter's clock is), nothing is sent. A device measures
//! when its reading is read, so devices behind one adapter measure in turn.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use crate::hp3458a::GpibDevice;
use crate::pty::{Emulator, ReplySink};
use crate::world::Shared;

/// `++ver`'s answer.
pub const PROLOGIX_VERSION: &str = "Prologix GPIB-USB Controller version 6.107";

const ESC: u8 = 0x1B;

/// The adapter and its bus.
pub(crate) struct PrologixAdapter {
    shared: Arc<Shared>,
    devices: BTreeMap<u8, Box<dyn GpibDevice>>,
    address: u8,
    auto: bool,
    eos: u8,
    eot_enable: bool,
    eot_char: u8,
    read_tmo_ms: u64,
    message: Vec<u8>,
    escaped: bool,
    /// The message so far started with an unescaped `++`.
    command_bytes: usize,
}

impl PrologixAdapter {
    /// An adapter in controller mode with `devices` by primary address.
    pub(crate) fn new(shared: Arc<Shared>, devices: BTreeMap<u8, Box<dyn GpibDevice>>) -> Self {
        PrologixAdapter {
            shared,
            devices,
            address: 0,
            auto: false,
            eos: 0,
            eot_enable: false,
            eot_char: 0,
            read_tmo_ms: 500,
            message: Vec::new(),
            escaped: false,
            command_bytes: 0,
        }
    }

    fn read_device(&mut self, out: &mut dyn ReplySink) {
        // Nobody at that address, or nothing to say: the adapter times out silently.
        let message = self
            .devices
            .get_mut(&self.address)
            .and_then(|device| device.next_message());
        match message {
            Some(mut bytes) => {
                if self.eot_enable {
                    bytes.push(self.eot_char);
                }
                out.send(&bytes);
            }
            None => {
                self.shared
                    .sleep_wall(Duration::from_millis(self.read_tmo_ms));
            }
        }
    }

    fn command(&mut self, text: &str, out: &mut dyn ReplySink) {
        let mut words = text.split_whitespace();
        let name = words.next().unwrap_or("").to_ascii_lowercase();
        let args: Vec<&str> = words.collect();
        let flag = || match args.first().map(|a| a.trim()) {
            Some("1") => Some(true),
            Some("0") => Some(false),
            _ => None,
        };
        let reply = |out: &mut dyn ReplySink, text: String| {
            out.send(format!("{text}\r\n").as_bytes());
        };
        match name.as_str() {
            "addr" => match args.first().and_then(|a| a.parse::<u8>().ok()) {
                Some(a) if a <= 30 => self.address = a,
                Some(_) => {}
                None => reply(out, self.address.to_string()),
            },
            "auto" => match flag() {
                Some(on) => self.auto = on,
                None => reply(out, u8::from(self.auto).to_string()),
            },
            "eoi" | "mode" | "savecfg" if args.is_empty() => reply(out, "1".into()),
            "eoi" | "mode" | "savecfg" | "lon" | "llo" => {}
            "eos" => match args.first().and_then(|a| a.parse::<u8>().ok()) {
                Some(e) if e <= 3 => self.eos = e,
                Some(_) => {}
                None => reply(out, self.eos.to_string()),
            },
            "eot_enable" => match flag() {
                Some(on) => self.eot_enable = on,
                None => reply(out, u8::from(self.eot_enable).to_string()),
            },
            "eot_char" => match args.first().and_then(|a| a.parse::<u8>().ok()) {
                Some(c) => self.eot_char = c,
                None => reply(out, self.eot_char.to_string()),
            },
            "read_tmo_ms" => match args.first().and_then(|a| a.parse::<u64>().ok()) {
                Some(t) if (1..=3000).contains(&t) => self.read_tmo_ms = t,
                Some(_) => {}
                None => reply(out, self.read_tmo_ms.to_string()),
            },
            "read" => self.read_device(out),
            "clr" => {
                if let Some(device) = self.devices.get_mut(&self.address) {
                    device.clear();
                }
            }
            "ifc" | "loc" | "rst" | "trg" => {}
            "spoll" => reply(out, "0".into()),
            "srq" => reply(out, "0".into()),
            "ver" => reply(out, PROLOGIX_VERSION.into()),
            _ => {}
        }
    }

    fn end_of_message(&mut self, out: &mut dyn ReplySink) {
        let message = std::mem::take(&mut self.message);
        let is_command = std::mem::take(&mut self.command_bytes) >= 2;
        if is_command {
            let text = String::from_utf8_lossy(&message[2..]).into_owned();
            self.command(&text, out);
            return;
        }
        if message.is_empty() {
            return;
        }
        let mut data = message;
        data.extend_from_slice(match self.eos {
            0 => b"\r\n".as_slice(),
            1 => b"\r",
            2 => b"\n",
            _ => b"",
        });
        if let Some(device) = self.devices.get_mut(&self.address) {
            device.on_message(&data);
        }
        if self.auto {
            self.read_device(out);
        }
    }
}

impl Emulator for PrologixAdapter {
    fn on_bytes(&mut self, bytes: &[u8], out: &mut dyn ReplySink) {
        for &byte in bytes {
            if self.escaped {
                self.escaped = false;
                self.message.push(byte);
                continue;
            }
            match byte {
                ESC => self.escaped = true,
                b'\r' | b'\n' => self.end_of_message(out),
                b'+' if self.message.len() == self.command_bytes && self.command_bytes < 2 => {
                    self.command_bytes += 1;
                    self.message.push(byte);
                }
                _ => {
                    if self.command_bytes == 1 {
                        self.command_bytes = 0;
                    }
                    if self.message.len() < 1 << 16 {
                        self.message.push(byte);
                    }
                }
            }
        }
    }

    fn reset_input(&mut self) {
        self.message.clear();
        self.escaped = false;
        self.command_bytes = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hp3458a::Hp3458a;
    use crate::role::Role;

    #[test]
    fn commands_escapes_and_addressed_reads() {
        let shared = crate::bench::build_shared(&crate::SimConfig::for_tests(0.0001));
        let mut devices: BTreeMap<u8, Box<dyn GpibDevice>> = BTreeMap::new();
        devices.insert(
            22,
            Box::new(Hp3458a::new(Role::DmmX, 0, Arc::clone(&shared))),
        );
        devices.insert(
            23,
            Box::new(Hp3458a::new(Role::DmmY, 1, Arc::clone(&shared))),
        );
        let mut adapter = PrologixAdapter::new(shared, devices);
        let mut out: Vec<Vec<u8>> = Vec::new();
        adapter.on_bytes(
            b"++ver\n++mode 1\n++auto 0\n++eos 2\n++read_tmo_ms 5\n",
            &mut out,
        );
        assert_eq!(out, [format!("{PROLOGIX_VERSION}\r\n").into_bytes()]);
        out.clear();
        adapter.on_bytes(b"++addr 23\nID?\n++read eoi\n", &mut out);
        assert_eq!(out, [b"HP3458A\r\n".to_vec()]);
        out.clear();
        // An escaped "+" at the start is data, not a command: the 3458A does not know it.
        adapter.on_bytes(b"\x1b+\x1b+X\n++addr\nERR?\n++read eoi\n", &mut out);
        assert_eq!(out, [b"23\r\n".to_vec(), b"16\r\n".to_vec()]);
        out.clear();
        adapter.on_bytes(b"++addr 22\n++read eoi\n", &mut out);
        assert!(
            out.is_empty(),
            "nothing to say: the adapter times out silently"
        );
    }
}
