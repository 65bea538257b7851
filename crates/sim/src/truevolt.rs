//! Keysight's Truevolt 34465A on one channel of the block, DC volts only, as it answers on its
//! LAN ports (raw socket 5025 and VXI-11: see [`crate::lan`]).
//!
//! Commands end in `\n`; replies end in `\n` (no CR, as on LAN). In remote from the first
//! command. Handled (long or short forms): `*IDN?`
//! (`Keysight Technologies,34465A,MY57500123,A.03.01-02.40-03.01-00.52-04-01`), `*CLS`, `*RST`,
//! `*OPC?`, `*TRG`, `SYST:ERR?`, `CONF:VOLT:DC [range[,resolution]]`,
//! `[SENS:]VOLT[:DC]:NPLC n` and `?`, `[SENS:]VOLT[:DC]:RANG r`, `[SENS:]VOLT[:DC]:ZERO:AUTO`,
//! `TRIG:SOUR IMM|BUS|EXT` and `?`, `TRIG:COUN n`, `SAMP:COUN n` and `?`,
//! `SAMP:SOUR IMM|TIM`, `SAMP:TIM s`, `FORM[:DATA] ASC|REAL[,64]` and `?`, `FORM:BORD NORM|SWAP`,
//! `INIT`, `READ?`, `FETC?`, `R? [n]`, `DATA:REM? n[,WAIT]`, `DATA:POIN?`, `ABOR`.
//!
//! Timing: after `INIT` the meter waits for its trigger (`*TRG` for the bus, at once for
//! `IMM`); then it takes `SAMP:COUN` readings, reading k at `t_trigger + k * interval` where the
//! interval is the sample timer or one integration time (`NPLC / 50` s). A reading's value is
//! the block's output at that simulated instant, so three meters triggered together read the
//! same instants. `DATA:REM? n,WAIT` answers once n readings exist; `R?` sends those taken
//! so far. Readings in `REAL,64` go as a definite-length block (`#` digit length bytes, then
//! LF); `R?` sends a block in ASCII too, as the manual's example shows.

use std::collections::VecDeque;
use std::sync::Arc;

use crate::pty::{Emulator, ReplySink};
use crate::role::Role;
use crate::scpi::{
    self, format_reading, matches, parse_command, split_program, Command, ErrorQueue,
    LineAssembler, LineEvent, ScpiError, DATA_OUT_OF_RANGE, ILLEGAL_PARAMETER, MISSING_PARAMETER,
    PARAMETER_NOT_ALLOWED, SETTINGS_CONFLICT, TOO_MUCH_DATA, UNDEFINED_HEADER,
};
use crate::world::Shared;

/// `*IDN?` reply of the simulated 34465A (the serial number varies by channel).
pub const IDN_34465A_PREFIX: &str = "Keysight Technologies,34465A,MY575001";

/// Readings the meter's memory holds (without the MEM option).
const MEMORY_READINGS: usize = 50_000;

/// `-230,"Data corrupt or stale"`: nothing measured since the last `INIT`.
const DATA_STALE: ScpiError = ScpiError {
    code: -230,
    message: "Data corrupt or stale",
};
/// `-213,"Init ignored"`: `INIT` while measuring.
const INIT_IGNORED: ScpiError = ScpiError {
    code: -213,
    message: "Init ignored",
};
/// `-211,"Trigger ignored"`: `*TRG` while not waiting for a bus trigger.
const TRIGGER_IGNORED: ScpiError = ScpiError {
    code: -211,
    message: "Trigger ignored",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Identity,
    Clear,
    Reset,
    OperationComplete,
    Trigger,
    ErrorQuery,
    Configure,
    Nplc,
    NplcQuery,
    Range,
    Zero,
    TriggerSource,
    TriggerSourceQuery,
    TriggerCount,
    SampleCount,
    SampleCountQuery,
    SampleSource,
    SampleTimer,
    Format,
    FormatQuery,
    ByteOrder,
    Initiate,
    Read,
    Fetch,
    ReadMemory,
    Remove,
    Points,
    Abort,
    Ignored,
}

const TABLE: &[(&str, Op)] = &[
    ("*IDN?", Op::Identity),
    ("*CLS", Op::Clear),
    ("*RST", Op::Reset),
    ("*OPC?", Op::OperationComplete),
    ("*TRG", Op::Trigger),
    ("SYSTem:ERRor[:NEXT]?", Op::ErrorQuery),
    ("CONFigure[:VOLTage][:DC]", Op::Configure),
    ("[SENSe:]VOLTage[:DC]:NPLCycles", Op::Nplc),
    ("[SENSe:]VOLTage[:DC]:NPLCycles?", Op::NplcQuery),
    ("[SENSe:]VOLTage[:DC]:RANGe", Op::Range),
    ("[SENSe:]VOLTage[:DC]:ZERO:AUTO", Op::Zero),
    ("TRIGger:SOURce", Op::TriggerSource),
    ("TRIGger:SOURce?", Op::TriggerSourceQuery),
    ("TRIGger:COUNt", Op::TriggerCount),
    ("TRIGger:DELay", Op::Ignored),
    ("SAMPle:COUNt", Op::SampleCount),
    ("SAMPle:COUNt?", Op::SampleCountQuery),
    ("SAMPle:SOURce", Op::SampleSource),
    ("SAMPle:TIMer", Op::SampleTimer),
    ("FORMat[:DATA]", Op::Format),
    ("FORMat[:DATA]?", Op::FormatQuery),
    ("FORMat:BORDer", Op::ByteOrder),
    ("INITiate[:IMMediate]", Op::Initiate),
    ("READ?", Op::Read),
    ("FETCh?", Op::Fetch),
    ("R?", Op::ReadMemory),
    ("DATA:REMove?", Op::Remove),
    ("DATA:POINts?", Op::Points),
    ("ABORt", Op::Abort),
    ("DISPlay[:STATe]", Op::Ignored),
    ("SYSTem:BEEPer[:IMMediate]", Op::Ignored),
];

#[derive(Debug, Clone, PartialEq)]
struct Settings {
    range_v: Option<f64>,
    nplc: f64,
    trigger_source: &'static str,
    trigger_count: u32,
    sample_count: u32,
    sample_timer_s: Option<f64>,
    timer_interval_s: f64,
    real64: bool,
    swapped: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            range_v: None,
            nplc: 10.0,
            trigger_source: "IMM",
            trigger_count: 1,
            sample_count: 1,
            sample_timer_s: None,
            timer_interval_s: 1.0,
            real64: false,
            swapped: false,
        }
    }
}

/// What the meter is doing.
#[derive(Debug, Clone, PartialEq)]
enum State {
    Idle,
    /// Initiated, waiting for `*TRG`.
    WaitingForTrigger,
    /// Triggered at `t0_s`: readings `taken..count` still to take.
    Measuring {
        t0_s: f64,
        taken: u32,
        count: u32,
    },
}

/// The 34465A emulator of one channel.
pub(crate) struct Truevolt {
    role: Role,
    channel: usize,
    shared: Arc<Shared>,
    identity: String,
    settings: Settings,
    state: State,
    memory: VecDeque<f64>,
    /// Readings taken since the last `INIT` (for `DATA:REM?` and `FETC?`).
    initiated: bool,
    errors: ErrorQueue,
    lines: LineAssembler,
}

/// The 34465A's DC ranges, volts.
const RANGES_V: [f64; 5] = [0.1, 1.0, 10.0, 100.0, 1000.0];

impl Truevolt {
    /// A meter with power-on settings, reading channel 0..3 of the block.
    pub(crate) fn new(role: Role, channel: usize, shared: Arc<Shared>) -> Self {
        Truevolt {
            role,
            channel,
            shared,
            identity: format!("{IDN_34465A_PREFIX}{channel:02},A.03.01-02.40-03.01-00.52-04-01"),
            settings: Settings::default(),
            state: State::Idle,
            memory: VecDeque::new(),
            initiated: false,
            errors: ErrorQueue::default(),
            lines: LineAssembler::default(),
        }
    }

    fn interval_s(&self) -> f64 {
        self.settings
            .sample_timer_s
            .unwrap_or(self.settings.nplc / crate::dmm34401a::LINE_FREQUENCY_HZ)
    }

    fn count(&self) -> u32 {
        self.settings
            .sample_count
            .saturating_mul(self.settings.trigger_count)
    }

    fn trigger_now(&mut self) {
        self.state = State::Measuring {
            t0_s: self.shared.now_s(),
            taken: 0,
            count: self.count(),
        };
    }

    /// Takes the readings due by now, or (with `wait_for`) until that many are in memory;
    /// false if the bench shut down.
    fn take_readings(&mut self, wait_for: Option<usize>) -> bool {
        let forced = self.shared.world().faults.take_overload(self.role);
        loop {
            let State::Measuring { t0_s, taken, count } = self.state else {
                return true;
            };
            if taken >= count {
                self.state = State::Idle;
                return true;
            }
            let due_s = t0_s + f64::from(taken + 1) * self.interval_s();
            let now = self.shared.now_s();
            let enough = wait_for.is_none_or(|n| self.memory.len() >= n);
            if due_s > now {
                if enough {
                    return true;
                }
                if !self.shared.sleep_sim(due_s - now) {
                    return false;
                }
            }
            let value = self
                .shared
                .world()
                .sample_channel_v(self.channel, self.shared.now_s());
            let value = crate::dmm34401a::apply_range(value, self.settings.range_v, forced);
            if self.memory.len() >= MEMORY_READINGS {
                self.memory.pop_front();
            }
            self.memory.push_back(value);
            self.state = State::Measuring {
                t0_s,
                taken: taken + 1,
                count,
            };
        }
    }

    fn format_values(&self, values: &[f64], always_block: bool) -> Vec<u8> {
        if self.settings.real64 {
            let data: Vec<u8> = values
                .iter()
                .flat_map(|v| {
                    if self.settings.swapped {
                        v.to_le_bytes()
                    } else {
                        v.to_be_bytes()
                    }
                })
                .collect();
            block(&data)
        } else {
            let text: Vec<String> = values.iter().map(|v| format_reading(*v)).collect();
            let text = text.join(",");
            if always_block {
                block(text.as_bytes())
            } else {
                text.into_bytes()
            }
        }
    }

    fn take_from_memory(&mut self, n: usize) -> Vec<f64> {
        let n = n.min(self.memory.len());
        self.memory.drain(..n).collect()
    }

    fn run(&mut self, op: Op, command: &Command) -> Result<Option<Vec<u8>>, ScpiError> {
        let params = &command.params;
        let no_params = || {
            if params.is_empty() {
                Ok(())
            } else {
                Err(PARAMETER_NOT_ALLOWED)
            }
        };
        let one = || match params.as_slice() {
            [p] => Ok(p.to_ascii_uppercase()),
            [] => Err(MISSING_PARAMETER),
            _ => Err(PARAMETER_NOT_ALLOWED),
        };
        let count = |text: &str| -> Result<u32, ScpiError> {
            let value = scpi::parse_numeric(text, 1.0, 1e6, 1.0)?;
            if (1.0..=1e6).contains(&value) && value.fract() == 0.0 {
                Ok(value as u32)
            } else {
                Err(DATA_OUT_OF_RANGE)
            }
        };
        let text = |s: String| Ok(Some(s.into_bytes()));
        match op {
            Op::Identity => text(self.identity.clone()),
            Op::Clear => {
                self.errors.clear();
                Ok(None)
            }
            Op::Reset => {
                self.settings = Settings::default();
                self.state = State::Idle;
                self.memory.clear();
                Ok(None)
            }
            Op::OperationComplete => {
                if !self.take_readings(Some(usize::MAX)) {
                    return Ok(None);
                }
                text("1".into())
            }
            Op::Trigger => {
                if self.state == State::WaitingForTrigger && self.settings.trigger_source == "BUS" {
                    self.trigger_now();
                    Ok(None)
                } else {
                    Err(TRIGGER_IGNORED)
                }
            }
            Op::ErrorQuery => text(self.errors.pop_formatted()),
            Op::Configure => {
                let (range, nplc) =
                    crate::dmm34401a::parse_range_resolution(params, self.settings.nplc)?;
                self.settings.range_v = range;
                self.settings.nplc = nplc;
                self.settings.sample_count = 1;
                self.settings.trigger_count = 1;
                self.settings.trigger_source = "IMM";
                self.memory.clear();
                Ok(None)
            }
            Op::Nplc => {
                let value = scpi::parse_numeric(&one()?, 0.001, 100.0, 10.0)?;
                if !(0.001..=100.0).contains(&value) {
                    return Err(DATA_OUT_OF_RANGE);
                }
                self.settings.nplc = value;
                Ok(None)
            }
            Op::NplcQuery => text(crate::dmm34401a::format_short(self.settings.nplc)),
            Op::Range => {
                let value = scpi::parse_numeric(&one()?, 0.1, 1000.0, 10.0)?;
                let range = RANGES_V
                    .into_iter()
                    .find(|r| value.abs() <= *r)
                    .ok_or(DATA_OUT_OF_RANGE)?;
                self.settings.range_v = Some(range);
                Ok(None)
            }
            Op::Zero => match one()?.as_str() {
                "ON" | "OFF" | "ONCE" | "1" | "0" => Ok(None),
                _ => Err(ILLEGAL_PARAMETER),
            },
            Op::TriggerSource => {
                self.settings.trigger_source = match one()?.as_str() {
                    "IMM" | "IMMEDIATE" => "IMM",
                    "BUS" => "BUS",
                    "EXT" | "EXTERNAL" => "EXT",
                    "INT" | "INTERNAL" => "INT",
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                Ok(None)
            }
            Op::TriggerSourceQuery => text(self.settings.trigger_source.to_owned()),
            Op::TriggerCount => {
                self.settings.trigger_count = count(&one()?)?;
                Ok(None)
            }
            Op::SampleCount => {
                self.settings.sample_count = count(&one()?)?;
                Ok(None)
            }
            Op::SampleCountQuery => text(format!("{:+}", self.settings.sample_count)),
            Op::SampleSource => {
                let timer = match one()?.as_str() {
                    "IMM" | "IMMEDIATE" => false,
                    "TIM" | "TIMER" => true,
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                self.settings.sample_timer_s = timer.then_some(self.settings.timer_interval_s);
                Ok(None)
            }
            Op::SampleTimer => {
                let value = scpi::parse_numeric(&one()?, 20e-6, 3600.0, 1.0)?;
                if !(20e-6..=3600.0).contains(&value) {
                    return Err(DATA_OUT_OF_RANGE);
                }
                self.settings.timer_interval_s = value;
                if self.settings.sample_timer_s.is_some() {
                    self.settings.sample_timer_s = Some(value);
                }
                Ok(None)
            }
            Op::Format => {
                let kind = params.first().map(|p| p.to_ascii_uppercase());
                self.settings.real64 = match (kind.as_deref(), params.get(1).map(String::as_str)) {
                    (Some("ASC" | "ASCII"), _) => false,
                    (Some("REAL"), None | Some("64")) => true,
                    (Some("REAL"), Some(_)) => return Err(ILLEGAL_PARAMETER),
                    (None, _) => return Err(MISSING_PARAMETER),
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                Ok(None)
            }
            Op::FormatQuery => text(
                if self.settings.real64 {
                    "REAL,64"
                } else {
                    "ASC,9"
                }
                .into(),
            ),
            Op::ByteOrder => {
                self.settings.swapped = match one()?.as_str() {
                    "NORM" | "NORMAL" => false,
                    "SWAP" | "SWAPPED" => true,
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                Ok(None)
            }
            Op::Initiate => {
                no_params()?;
                if matches!(self.state, State::Measuring { .. }) {
                    return Err(INIT_IGNORED);
                }
                self.memory.clear();
                self.initiated = true;
                if self.settings.trigger_source == "BUS" || self.settings.trigger_source == "EXT" {
                    self.state = State::WaitingForTrigger;
                } else {
                    self.trigger_now();
                }
                Ok(None)
            }
            Op::Read => {
                no_params()?;
                if self.settings.trigger_source != "IMM" {
                    return Err(SETTINGS_CONFLICT);
                }
                self.memory.clear();
                self.trigger_now();
                let count = self.count() as usize;
                if !self.take_readings(Some(count)) {
                    return Ok(None);
                }
                let values = self.take_from_memory(count);
                Ok(Some(self.format_values(&values, false)))
            }
            Op::Fetch => {
                no_params()?;
                if !self.initiated {
                    return Err(DATA_STALE);
                }
                if self.state == State::WaitingForTrigger {
                    return Err(DATA_STALE);
                }
                if !self.take_readings(Some(usize::MAX)) {
                    return Ok(None);
                }
                let values: Vec<f64> = self.memory.iter().copied().collect();
                Ok(Some(self.format_values(&values, false)))
            }
            Op::ReadMemory => {
                let max = match params.as_slice() {
                    [] => usize::MAX,
                    [n] => count(n)? as usize,
                    _ => return Err(PARAMETER_NOT_ALLOWED),
                };
                if !self.take_readings(None) {
                    return Ok(None);
                }
                let values = self.take_from_memory(max);
                Ok(Some(self.format_values(&values, true)))
            }
            Op::Remove => {
                let (n, wait) = match params.as_slice() {
                    [n] => (count(n)? as usize, false),
                    [n, w] if w.eq_ignore_ascii_case("WAIT") => (count(n)? as usize, true),
                    [] => return Err(MISSING_PARAMETER),
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                if self.state == State::WaitingForTrigger && wait {
                    // Nothing will come without a trigger: the real meter would block until its
                    // I/O times out; the emulator reports the conflict instead.
                    return Err(SETTINGS_CONFLICT);
                }
                if !self.take_readings(wait.then_some(n)) {
                    return Ok(None);
                }
                if self.memory.len() < n {
                    return Err(DATA_STALE);
                }
                let values = self.take_from_memory(n);
                Ok(Some(self.format_values(&values, false)))
            }
            Op::Points => {
                if !self.take_readings(None) {
                    return Ok(None);
                }
                text(format!("{:+}", self.memory.len()))
            }
            Op::Abort => {
                self.state = State::Idle;
                Ok(None)
            }
            Op::Ignored => Ok(None),
        }
    }

    fn run_line(&mut self, line: &str, out: &mut dyn ReplySink) {
        for text in split_program(line) {
            let Some(command) = parse_command(text) else {
                self.errors.push(UNDEFINED_HEADER);
                continue;
            };
            let Some(op) = TABLE
                .iter()
                .find(|(pattern, _)| matches(pattern, &command))
                .map(|(_, op)| *op)
            else {
                self.errors.push(UNDEFINED_HEADER);
                continue;
            };
            match self.run(op, &command) {
                Ok(Some(mut reply)) => {
                    reply.push(b'\n');
                    out.send(&reply);
                }
                Ok(None) => {}
                Err(e) => self.errors.push(e),
            }
        }
    }
}

/// An IEEE 488.2 definite-length block of `data`.
fn block(data: &[u8]) -> Vec<u8> {
    let length = data.len().to_string();
    let mut out = format!("#{}{}", length.len(), length).into_bytes();
    out.extend_from_slice(data);
    out
}

impl Emulator for Truevolt {
    fn on_bytes(&mut self, bytes: &[u8], out: &mut dyn ReplySink) {
        for &byte in bytes {
            match self.lines.push(byte, b"\n") {
                Some(LineEvent::Line(line)) => self.run_line(&line, out),
                Some(LineEvent::Overflow) => self.errors.push(TOO_MUCH_DATA),
                None => {}
            }
        }
    }

    fn reset_input(&mut self) {
        self.lines.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meter() -> Truevolt {
        let shared = crate::bench::build_shared(&crate::SimConfig::for_tests(0.0001));
        Truevolt::new(Role::DmmX, 0, shared)
    }

    fn send(meter: &mut Truevolt, line: &str) -> Vec<Vec<u8>> {
        let mut out: Vec<Vec<u8>> = Vec::new();
        meter.on_bytes(format!("{line}\n").as_bytes(), &mut out);
        out
    }

    #[test]
    fn bus_trigger_real64_block() {
        let mut m = meter();
        assert!(send(&mut m, "*IDN?")[0].starts_with(b"Keysight Technologies,34465A,"));
        send(
            &mut m,
            "CONF:VOLT:DC 10;:VOLT:DC:NPLC 0.02;:TRIG:SOUR BUS;:SAMP:COUN 3",
        );
        send(&mut m, "FORM:DATA REAL,64");
        send(&mut m, "INIT");
        assert_eq!(send(&mut m, "DATA:POIN?"), [b"+0\n".to_vec()]);
        send(&mut m, "*TRG");
        let reply = send(&mut m, "DATA:REM? 3,WAIT").remove(0);
        assert_eq!(&reply[..3], b"#22");
        assert_eq!(&reply[3..4], b"4");
        assert_eq!(reply.len(), 4 + 24 + 1);
        assert_eq!(reply.last(), Some(&b'\n'));
        let first = f64::from_be_bytes(reply[4..12].try_into().unwrap());
        assert!(first.abs() < 2.0, "{first}");
        assert_eq!(send(&mut m, "SYST:ERR?"), [b"+0,\"No error\"\n".to_vec()]);
        assert!(send(&mut m, "*TRG").is_empty());
        assert!(send(&mut m, "SYST:ERR?")[0].starts_with(b"-211"));
    }

    #[test]
    fn r_query_sends_a_block_in_ascii_too() {
        let mut m = meter();
        send(&mut m, "SAMP:COUN 2;:VOLT:NPLC 0.02");
        send(&mut m, "INIT");
        assert_eq!(send(&mut m, "*OPC?"), [b"1\n".to_vec()]);
        let reply = send(&mut m, "R?").remove(0);
        let text = String::from_utf8(reply).unwrap();
        assert!(text.starts_with("#231"), "{text}");
        assert_eq!(text.trim_end().len(), 4 + 31);
    }
}
