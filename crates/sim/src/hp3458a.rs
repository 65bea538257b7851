//! The HP 3458A on one channel of the block, DC volts only, in its HP language, as a device on
//! a GPIB bus (behind the emulated adapter of [`crate::gpib`]).
//!
//! Commands are separated by `;` or end with the message (LF, or EOI); parameters follow the
//! header after a space, separated by commas. Handled: `PRESET [NORM|FAST|DIG]`, `RESET`,
//! `ID?` (`HP3458A`), `END [OFF|ON|ALWAYS]`, `OFORMAT ASCII|DREAL`, `DCV [range]`,
//! `NPLC n`, `AZERO ON|OFF|ONCE`, `NDIG n`, `NRDGS n[,AUTO]`, `TRIG AUTO|SYN|SGL` (readings when read) or `HOLD|EXT` (none),
//! `TARM AUTO|HOLD|SGL`, `ERR?`, `AUXERR?`, `DISP ON|OFF`, `MATH OFF`.
//!
//! `TARM SGL` with `TRIG AUTO` takes `NRDGS` readings, reading k at `t_arm + (k+1) NPLC/50`
//! simulated seconds; they are produced when the controller reads them (so meters armed
//! together read the same instants). With `END ALWAYS` each reading is one GPIB message (EOI
//! on its last byte): 8 bytes in `DREAL` (IEEE double, most significant byte first), the text
//! `-1.234567890E-01` and CR LF in `ASCII`. A reading beyond 120 % of a fixed range is
//! `1.0E+38` (the meter's overload). `ERR?` answers the error register (and clears it):
//! 16 an undefined command, 32 an undefined parameter, 64 a parameter out of range, 128 a
//! missing parameter; `AUXERR?` 0.

use std::collections::VecDeque;
use std::sync::Arc;

use crate::role::Role;
use crate::world::Shared;

/// `ID?` reply.
pub const ID_3458A: &str = "HP3458A";
/// The meter's overload value.
pub const OVERLOAD_3458A_V: f64 = 1.0e38;

const UNDEFINED_COMMAND: u32 = 16;
const UNDEFINED_PARAMETER: u32 = 32;
const OUT_OF_RANGE: u32 = 64;
const MISSING_PARAMETER: u32 = 128;

/// A device on the emulated GPIB bus.
pub(crate) trait GpibDevice: Send {
    /// One message from the controller (the adapter's EOS already appended).
    fn on_message(&mut self, bytes: &[u8]);
    /// The next message the device has to send, waiting for a measurement in progress;
    /// `None` when it has nothing to say (or the bench shut down).
    fn next_message(&mut self) -> Option<Vec<u8>>;
    /// A device clear (`++clr`, SDC): output and pending measurement dropped.
    fn clear(&mut self);
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Settings {
    range_v: Option<f64>,
    nplc: f64,
    readings: u32,
    dreal: bool,
    trigger_auto: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            range_v: None,
            nplc: 10.0,
            readings: 1,
            dreal: false,
            trigger_auto: true,
        }
    }
}

/// The 3458A emulator of one channel.
pub(crate) struct Hp3458a {
    role: Role,
    channel: usize,
    shared: Arc<Shared>,
    settings: Settings,
    error_register: u32,
    output: VecDeque<Vec<u8>>,
    /// Armed at `t0_s`: readings `taken..count` still to take.
    measuring: Option<(f64, u32, u32)>,
    text: String,
}

impl Hp3458a {
    /// A meter with power-on settings reading channel 0..3 of the block.
    pub(crate) fn new(role: Role, channel: usize, shared: Arc<Shared>) -> Self {
        Hp3458a {
            role,
            channel,
            shared,
            settings: Settings::default(),
            error_register: 0,
            output: VecDeque::new(),
            measuring: None,
            text: String::new(),
        }
    }

    fn say(&mut self, text: &str) {
        self.output.push_back(format!("{text}\r\n").into_bytes());
    }

    fn run(&mut self, command: &str) {
        let command = command.trim();
        if command.is_empty() {
            return;
        }
        let (header, rest) = command
            .split_once(|c: char| c.is_ascii_whitespace())
            .unwrap_or((command, ""));
        let params: Vec<String> = rest
            .split(',')
            .map(|p| p.trim().to_ascii_uppercase())
            .filter(|p| !p.is_empty())
            .collect();
        let first = params.first().map(String::as_str);
        let number = |p: Option<&str>| p.and_then(|p| p.parse::<f64>().ok());
        match header.to_ascii_uppercase().as_str() {
            "PRESET" | "RESET" => {
                self.settings = Settings::default();
                self.output.clear();
                self.measuring = None;
            }
            "ID?" => self.say(ID_3458A),
            "ERR?" => {
                let value = std::mem::take(&mut self.error_register);
                self.say(&value.to_string());
            }
            "AUXERR?" => self.say("0"),
            "END" => match first {
                None | Some("OFF" | "ON" | "ALWAYS" | "0" | "1" | "2") => {}
                Some(_) => self.error_register |= UNDEFINED_PARAMETER,
            },
            "OFORMAT" => match first {
                Some("ASCII" | "1") => self.settings.dreal = false,
                Some("DREAL" | "5") => self.settings.dreal = true,
                Some("SINT" | "DINT" | "SREAL" | "2" | "3" | "4") => {
                    self.error_register |= UNDEFINED_PARAMETER
                }
                Some(_) => self.error_register |= UNDEFINED_PARAMETER,
                None => self.error_register |= MISSING_PARAMETER,
            },
            "DCV" => match first {
                None | Some("AUTO") => self.settings.range_v = None,
                Some(p) => match number(Some(p)) {
                    Some(v) if v.abs() <= 1000.0 => {
                        self.settings.range_v = [0.1, 1.0, 10.0, 100.0, 1000.0]
                            .into_iter()
                            .find(|r| v.abs() <= *r * 1.2)
                    }
                    Some(_) => self.error_register |= OUT_OF_RANGE,
                    None => self.error_register |= UNDEFINED_PARAMETER,
                },
            },
            "NPLC" => match number(first) {
                Some(v) if (0.0..=1000.0).contains(&v) => self.settings.nplc = v.max(0.0001),
                Some(_) => self.error_register |= OUT_OF_RANGE,
                None if first.is_none() => self.error_register |= MISSING_PARAMETER,
                None => self.error_register |= UNDEFINED_PARAMETER,
            },
            "AZERO" => match first {
                Some("ON" | "OFF" | "ONCE" | "0" | "1" | "2") => {}
                Some(_) => self.error_register |= UNDEFINED_PARAMETER,
                None => self.error_register |= MISSING_PARAMETER,
            },
            "TRIG" => match first {
                // SYN triggers when the controller reads, which is when readings are made here.
                Some("AUTO" | "SYN" | "SGL") => self.settings.trigger_auto = true,
                Some("HOLD" | "EXT") => self.settings.trigger_auto = false,
                Some(_) => self.error_register |= UNDEFINED_PARAMETER,
                None => self.error_register |= MISSING_PARAMETER,
            },
            "NDIG" | "DISP" | "MATH" => {}
            "NRDGS" => match number(first) {
                Some(v) if (1.0..=16_777_215.0).contains(&v) && v.fract() == 0.0 => {
                    self.settings.readings = v as u32;
                    if let Some(event) = params.get(1) {
                        if event != "AUTO" {
                            self.error_register |= UNDEFINED_PARAMETER;
                        }
                    }
                }
                Some(_) => self.error_register |= OUT_OF_RANGE,
                None if first.is_none() => self.error_register |= MISSING_PARAMETER,
                None => self.error_register |= UNDEFINED_PARAMETER,
            },
            "TARM" => match first {
                Some("SGL") => {
                    self.output.clear();
                    let now = self.shared.now_s();
                    self.measuring = Some((now, 0, self.settings.readings));
                }
                Some("HOLD") => self.measuring = None,
                Some("AUTO") => {}
                Some(_) => self.error_register |= UNDEFINED_PARAMETER,
                None => self.error_register |= MISSING_PARAMETER,
            },
            _ => self.error_register |= UNDEFINED_COMMAND,
        }
    }

    fn encode(&self, value_v: f64) -> Vec<u8> {
        if self.settings.dreal {
            value_v.to_be_bytes().to_vec()
        } else {
            let text = format!("{:.9E}", value_v.abs());
            let (mantissa, exponent) = text.split_once('E').unwrap_or((text.as_str(), "0"));
            let exponent: i32 = exponent.parse().unwrap_or(0);
            format!(
                "{}{}E{}{:02}\r\n",
                if value_v < 0.0 { '-' } else { ' ' },
                mantissa,
                if exponent < 0 { '-' } else { '+' },
                exponent.unsigned_abs()
            )
            .into_bytes()
        }
    }
}

impl GpibDevice for Hp3458a {
    fn on_message(&mut self, bytes: &[u8]) {
        self.text.push_str(&String::from_utf8_lossy(bytes));
        while let Some(end) = self.text.find(['\n', ';']) {
            let command: String = self.text.drain(..=end).collect();
            let command = command.trim_end_matches(['\n', ';', '\r']).to_owned();
            self.run(&command);
        }
        // A message ends the command even without LF (EOI): nothing is left over.
        let rest = std::mem::take(&mut self.text);
        if !rest.trim().is_empty() {
            self.run(&rest);
        }
    }

    fn next_message(&mut self) -> Option<Vec<u8>> {
        if let Some(message) = self.output.pop_front() {
            return Some(message);
        }
        let (t0_s, taken, count) = self.measuring?;
        if !self.settings.trigger_auto && taken == 0 {
            return None;
        }
        let due_s = t0_s + f64::from(taken + 1) * self.settings.nplc / 50.0;
        let now = self.shared.now_s();
        if due_s > now && !self.shared.sleep_sim(due_s - now) {
            return None;
        }
        let forced = self.shared.world().faults.take_overload(self.role);
        let value = self
            .shared
            .world()
            .sample_channel_v(self.channel, self.shared.now_s());
        let value = if crate::dmm34401a::is_overload(value, self.settings.range_v, forced) {
            OVERLOAD_3458A_V.copysign(value)
        } else {
            value
        };
        self.measuring = (taken + 1 < count).then_some((t0_s, taken + 1, count));
        Some(self.encode(value))
    }

    fn clear(&mut self) {
        self.output.clear();
        self.measuring = None;
        self.text.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dreal_readings_one_message_each() {
        let shared = crate::bench::build_shared(&crate::SimConfig::for_tests(0.0001));
        let mut meter = Hp3458a::new(Role::DmmX, 0, shared);
        meter.on_message(b"PRESET NORM\n");
        meter.on_message(b"ID?\n");
        assert_eq!(meter.next_message().unwrap(), b"HP3458A\r\n");
        meter.on_message(b"END ALWAYS;OFORMAT DREAL;DCV 10;NPLC 0.1;NRDGS 3,AUTO\n");
        meter.on_message(b"TRIG AUTO\n");
        meter.on_message(b"TARM HOLD\n");
        meter.on_message(b"ERR?\n");
        assert_eq!(meter.next_message().unwrap(), b"0\r\n");
        meter.on_message(b"TARM SGL\n");
        for _ in 0..3 {
            let message = meter.next_message().unwrap();
            assert_eq!(message.len(), 8);
            assert!(f64::from_be_bytes(message.try_into().unwrap()).abs() < 2.0);
        }
        assert_eq!(meter.next_message(), None);
        meter.on_message(b"BOGUS 1\n");
        meter.on_message(b"ERR?\n");
        assert_eq!(meter.next_message().unwrap(), b"16\r\n");
        meter.on_message(b"OFORMAT ASCII;TARM SGL\n");
        let text = String::from_utf8(meter.next_message().unwrap()).unwrap();
        assert!(text.ends_with("\r\n") && text.contains('E'), "{text:?}");
    }
}
