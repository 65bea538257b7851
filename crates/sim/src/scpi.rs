//! The SCPI layer shared by the 34401A and 34970A emulators: line assembly, program-message
//! splitting, header matching (long/short forms, optional nodes), parameters, the error queue,
//! the remote/local rule, the common commands, and the reading format.
//!
//! Behaviour chosen for both meters (as on RS-232, where the real ones must be put in remote
//! first): until `SYST:REM` (or `SYST:RWL`), every known command except `SYST:REM`, `SYST:RWL`,
//! `SYST:LOC` and `SYST:ERR?` is refused with `+550,"Command not allowed in local"` (the
//! 34401A's own error for this) queued, and a refused query sends no reply. `SYST:ERR?` always
//! answers, so a driver can find out why. An unknown header queues `-113,"Undefined header"`.
//! Commands separated by `;` are each taken from the root (a simplification of SCPI's path rule).

use std::collections::VecDeque;

use crate::pty::{Emulator, ReplySink};

/// Longest command line kept, bytes; a longer one is discarded with `-223,"Too much data"`.
pub(crate) const MAX_LINE_BYTES: usize = 1024;

/// A SCPI error: code and message, as `SYST:ERR?` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ScpiError {
    /// The code (negative: SCPI standard; positive: the instrument's own).
    pub(crate) code: i32,
    /// The message.
    pub(crate) message: &'static str,
}

macro_rules! scpi_error {
    ($name:ident, $code:expr, $message:expr) => {
        #[doc = concat!("`", stringify!($code), ",\"", $message, "\"`")]
        pub(crate) const $name: ScpiError = ScpiError {
            code: $code,
            message: $message,
        };
    };
}

scpi_error!(UNDEFINED_HEADER, -113, "Undefined header");
scpi_error!(PARAMETER_NOT_ALLOWED, -108, "Parameter not allowed");
scpi_error!(MISSING_PARAMETER, -109, "Missing parameter");
scpi_error!(SETTINGS_CONFLICT, -221, "Settings conflict");
scpi_error!(DATA_OUT_OF_RANGE, -222, "Data out of range");
scpi_error!(TOO_MUCH_DATA, -223, "Too much data");
scpi_error!(ILLEGAL_PARAMETER, -224, "Illegal parameter value");
scpi_error!(DATA_STALE, -230, "Data stale");
scpi_error!(TOO_MANY_ERRORS, -350, "Too many errors");
scpi_error!(NOT_IN_LOCAL, 550, "Command not allowed in local");

/// The error queue (20 entries, as the 34401A; on overflow the last becomes -350).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct ErrorQueue {
    queue: VecDeque<ScpiError>,
}

/// Capacity of the error queue.
const ERROR_QUEUE_LEN: usize = 20;

impl ErrorQueue {
    /// Queues an error.
    pub(crate) fn push(&mut self, error: ScpiError) {
        if self.queue.len() >= ERROR_QUEUE_LEN {
            if let Some(last) = self.queue.back_mut() {
                *last = TOO_MANY_ERRORS;
            }
        } else {
            self.queue.push_back(error);
        }
    }

    /// Takes the oldest error, formatted as `SYST:ERR?` replies (`+0,"No error"` when empty).
    pub(crate) fn pop_formatted(&mut self) -> String {
        match self.queue.pop_front() {
            Some(e) => format!("{:+},\"{}\"", e.code, e.message),
            None => "+0,\"No error\"".to_string(),
        }
    }

    /// Empties the queue (`*CLS`).
    pub(crate) fn clear(&mut self) {
        self.queue.clear();
    }
}

/// Collects bytes into lines ending in one of `terminators` (CR before LF is dropped; empty
/// lines are skipped; a line longer than [`MAX_LINE_BYTES`] is reported as an overflow).
#[derive(Debug, Clone, Default)]
pub(crate) struct LineAssembler {
    buf: Vec<u8>,
    overflowed: bool,
}

/// One event of [`LineAssembler::push`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum LineEvent {
    /// A complete line (without its terminator), lossily decoded as UTF-8.
    Line(String),
    /// A line was too long and was discarded.
    Overflow,
}

impl LineAssembler {
    /// Feeds one byte; `terminators` ends a line.
    pub(crate) fn push(&mut self, byte: u8, terminators: &[u8]) -> Option<LineEvent> {
        if terminators.contains(&byte) {
            let overflowed = std::mem::take(&mut self.overflowed);
            let mut line = std::mem::take(&mut self.buf);
            while line.last().is_some_and(|b| *b == b'\r' || *b == b'\n') {
                line.pop();
            }
            if overflowed {
                return Some(LineEvent::Overflow);
            }
            let text = String::from_utf8_lossy(&line).trim().to_string();
            return (!text.is_empty()).then_some(LineEvent::Line(text));
        }
        if self.overflowed {
            return None;
        }
        if self.buf.len() >= MAX_LINE_BYTES {
            self.buf.clear();
            self.overflowed = true;
        } else {
            self.buf.push(byte);
        }
        None
    }

    /// Forgets a partial line.
    pub(crate) fn clear(&mut self) {
        self.buf.clear();
        self.overflowed = false;
    }
}

/// One parsed program message unit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Command {
    /// Header nodes, upper case (`["CONF", "VOLT", "DC"]`, or `["*IDN"]`).
    pub(crate) nodes: Vec<String>,
    /// The header ended in `?`.
    pub(crate) query: bool,
    /// Parameters, trimmed (a channel list stays one parameter).
    pub(crate) params: Vec<String>,
}

/// Splits a line on `;` outside quotes and parentheses.
pub(crate) fn split_program(line: &str) -> Vec<&str> {
    split_outside(line, ';')
        .into_iter()
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect()
}

fn split_outside(text: &str, separator: char) -> Vec<&str> {
    let mut parts = Vec::new();
    let mut depth = 0usize;
    let mut quote: Option<char> = None;
    let mut start = 0;
    for (i, c) in text.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '(') => depth += 1,
            (None, ')') => depth = depth.saturating_sub(1),
            (None, c) if c == separator && depth == 0 => {
                parts.push(&text[start..i]);
                start = i + c.len_utf8();
            }
            _ => {}
        }
    }
    parts.push(&text[start..]);
    parts
}

/// Parses one program message unit; `None` when the header is not well-formed.
pub(crate) fn parse_command(text: &str) -> Option<Command> {
    let text = text.trim();
    let (header, rest) = match text.find(char::is_whitespace) {
        Some(i) => (&text[..i], text[i..].trim()),
        None => (text, ""),
    };
    let (header, query) = match header.strip_suffix('?') {
        Some(h) => (h, true),
        None => (header, false),
    };
    let header = header.strip_prefix(':').unwrap_or(header);
    let valid = |node: &str| {
        let body = node.strip_prefix('*').unwrap_or(node);
        !body.is_empty() && body.chars().all(|c| c.is_ascii_alphanumeric())
    };
    let nodes: Vec<String> = header.split(':').map(|n| n.to_ascii_uppercase()).collect();
    if nodes.iter().any(|n| !valid(n))
        || (nodes.len() > 1 && nodes.iter().any(|n| n.starts_with('*')))
    {
        return None;
    }
    let params = if rest.is_empty() {
        Vec::new()
    } else {
        split_outside(rest, ',')
            .into_iter()
            .map(|p| p.trim().to_string())
            .collect()
    };
    Some(Command {
        nodes,
        query,
        params,
    })
}

/// Whether a command matches a header pattern such as `[SENSe:]VOLTage[:DC]:NPLCycles?` (a
/// trailing `?` means the query form; bracketed nodes are optional; each node matches its long
/// form or its short form, the upper-case letters).
pub(crate) fn matches(pattern: &str, command: &Command) -> bool {
    let (pattern, query) = match pattern.strip_suffix('?') {
        Some(p) => (p, true),
        None => (pattern, false),
    };
    if query != command.query {
        return false;
    }
    let nodes = pattern_nodes(pattern);
    match_nodes(&nodes, &command.nodes)
}

fn pattern_nodes(pattern: &str) -> Vec<(String, bool)> {
    let mut nodes = Vec::new();
    let mut current = String::new();
    let mut in_brackets = false;
    let mut current_optional = false;
    let flush = |current: &mut String, optional: bool, nodes: &mut Vec<(String, bool)>| {
        if !current.is_empty() {
            nodes.push((std::mem::take(current), optional));
        }
    };
    for c in pattern.chars() {
        match c {
            '[' => {
                flush(&mut current, current_optional, &mut nodes);
                in_brackets = true;
                current_optional = true;
            }
            ']' => {
                flush(&mut current, current_optional, &mut nodes);
                in_brackets = false;
                current_optional = false;
            }
            ':' => {
                flush(&mut current, current_optional, &mut nodes);
                current_optional = in_brackets;
            }
            c => current.push(c),
        }
    }
    flush(&mut current, current_optional, &mut nodes);
    nodes
}

fn node_matches(long: &str, given: &str) -> bool {
    let short: String = long.chars().filter(|c| !c.is_ascii_lowercase()).collect();
    given == long.to_ascii_uppercase() || given == short
}

fn match_nodes(pattern: &[(String, bool)], given: &[String]) -> bool {
    let Some(((long, optional), rest)) = pattern.split_first() else {
        return given.is_empty();
    };
    let here = given
        .split_first()
        .is_some_and(|(first, others)| node_matches(long, first) && match_nodes(rest, others));
    here || (*optional && match_nodes(rest, given))
}

/// A numeric parameter: a number (an optional `V` unit suffix is allowed), or `MIN`, `MAX`,
/// `DEF` for the given values.
pub(crate) fn parse_numeric(
    param: &str,
    min: f64,
    max: f64,
    default: f64,
) -> Result<f64, ScpiError> {
    let upper = param.trim().to_ascii_uppercase();
    match upper.as_str() {
        "MIN" | "MINIMUM" => return Ok(min),
        "MAX" | "MAXIMUM" => return Ok(max),
        "DEF" | "DEFAULT" => return Ok(default),
        _ => {}
    }
    let number = upper.strip_suffix('V').unwrap_or(&upper).trim();
    let is_numeric = !number.is_empty()
        && number
            .chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '+' | '-' | '.' | 'E'));
    match number.parse::<f64>() {
        Ok(v) if is_numeric && v.is_finite() => Ok(v),
        _ => Err(ILLEGAL_PARAMETER),
    }
}

/// A boolean parameter (`ON`, `OFF`, `1`, `0`).
pub(crate) fn parse_bool(param: &str) -> Result<bool, ScpiError> {
    match param.trim().to_ascii_uppercase().as_str() {
        "ON" | "1" => Ok(true),
        "OFF" | "0" => Ok(false),
        _ => Err(ILLEGAL_PARAMETER),
    }
}

/// Most channels one list may name.
const MAX_CHANNELS_IN_LIST: usize = 400;

/// A channel list `(@101:103)`, `(@101,103)`, `(@101:102,103)`.
pub(crate) fn parse_channel_list(param: &str) -> Result<Vec<u16>, ScpiError> {
    let inner = param
        .trim()
        .strip_prefix("(@")
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(ILLEGAL_PARAMETER)?;
    let mut channels = Vec::new();
    for item in inner.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (first, last) = match item.split_once(':') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (item, item),
        };
        let first: u16 = first.parse().map_err(|_| ILLEGAL_PARAMETER)?;
        let last: u16 = last.parse().map_err(|_| ILLEGAL_PARAMETER)?;
        if last < first || usize::from(last - first) + channels.len() >= MAX_CHANNELS_IN_LIST {
            return Err(ILLEGAL_PARAMETER);
        }
        channels.extend(first..=last);
    }
    Ok(channels)
}

/// The value the meters report for an overload (with the reading's sign).
pub(crate) const OVERLOAD_V: f64 = 9.9e37;

/// Formats a reading as the meters do: `+1.02345678E+00` (sign, 8 decimals, signed two-digit
/// exponent). A non-finite value is reported as an overload.
pub(crate) fn format_reading(value_v: f64) -> String {
    let value_v = if value_v.is_finite() {
        value_v
    } else {
        OVERLOAD_V
    };
    let text = format!("{:.8E}", value_v.abs());
    let (mantissa, exponent) = text.split_once('E').unwrap_or((text.as_str(), "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    format!(
        "{}{}E{}{:02}",
        if value_v < 0.0 { '-' } else { '+' },
        mantissa,
        if exponent < 0 { '-' } else { '+' },
        exponent.unsigned_abs()
    )
}

/// The commands both meters handle the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CoreOp {
    Remote,
    Local,
    ErrorQuery,
    VersionQuery,
    Identity,
    Clear,
    Reset,
    OperationCompleteQuery,
    OperationComplete,
    SelfTestQuery,
}

const CORE_TABLE: &[(&str, CoreOp)] = &[
    ("SYSTem:REMote", CoreOp::Remote),
    ("SYSTem:RWLock", CoreOp::Remote),
    ("SYSTem:LOCal", CoreOp::Local),
    ("SYSTem:ERRor[:NEXT]?", CoreOp::ErrorQuery),
    ("SYSTem:VERSion?", CoreOp::VersionQuery),
    ("*IDN?", CoreOp::Identity),
    ("*CLS", CoreOp::Clear),
    ("*RST", CoreOp::Reset),
    ("*OPC?", CoreOp::OperationCompleteQuery),
    ("*OPC", CoreOp::OperationComplete),
    ("*TST?", CoreOp::SelfTestQuery),
];

/// A meter's own commands, as [`run_line`] drives them.
pub(crate) trait ScpiDevice {
    /// The device's operations.
    type Op: Copy;
    /// The operation a command names, if the device knows its header.
    fn lookup(&self, command: &Command) -> Option<Self::Op>;
    /// Executes a known operation in remote; returns the reply, if any (without terminator).
    fn execute(
        &mut self,
        op: Self::Op,
        command: &Command,
        errors: &mut ErrorQueue,
    ) -> Option<String>;
    /// `*RST`: back to the power-on settings.
    fn reset(&mut self);
}

/// Remote/local and the error queue of one meter.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScpiCore {
    /// The error queue.
    pub(crate) errors: ErrorQueue,
    /// In remote (commands accepted).
    pub(crate) remote: bool,
    identity: &'static str,
}

impl ScpiCore {
    /// A meter in local with an empty queue, answering `*IDN?` with `identity`.
    pub(crate) fn new(identity: &'static str) -> Self {
        ScpiCore {
            errors: ErrorQueue::default(),
            remote: false,
            identity,
        }
    }
}

/// The front end every emulated SCPI meter shares: it assembles `\n`-terminated lines from the
/// port's bytes and runs each on the meter's [`ScpiCore`] and its own device.
pub(crate) struct ScpiEmulator<D> {
    core: ScpiCore,
    device: D,
    lines: LineAssembler,
}

impl<D: ScpiDevice> ScpiEmulator<D> {
    /// A meter in local answering `*IDN?` with `identity`, with its own commands in `device`.
    pub(crate) fn with_device(identity: &'static str, device: D) -> Self {
        ScpiEmulator {
            core: ScpiCore::new(identity),
            device,
            lines: LineAssembler::default(),
        }
    }
}

impl<D: ScpiDevice + Send> Emulator for ScpiEmulator<D> {
    fn on_bytes(&mut self, bytes: &[u8], out: &mut dyn ReplySink) {
        for &byte in bytes {
            match self.lines.push(byte, b"\n") {
                Some(LineEvent::Line(line)) => {
                    run_line(&mut self.core, &mut self.device, &line, out)
                }
                Some(LineEvent::Overflow) => self.core.errors.push(TOO_MUCH_DATA),
                None => {}
            }
        }
    }

    fn reset_input(&mut self) {
        self.lines.clear();
    }
}

/// Runs one command line on a meter: each `;`-separated command in turn; replies are sent
/// with `\r\n` as they are produced.
pub(crate) fn run_line<D: ScpiDevice>(
    core: &mut ScpiCore,
    device: &mut D,
    line: &str,
    out: &mut dyn ReplySink,
) {
    for text in split_program(line) {
        let reply = run_command(core, device, text);
        if let Some(reply) = reply {
            let mut bytes = reply.into_bytes();
            bytes.extend_from_slice(b"\r\n");
            out.send(&bytes);
        }
    }
}

fn run_command<D: ScpiDevice>(core: &mut ScpiCore, device: &mut D, text: &str) -> Option<String> {
    let Some(command) = parse_command(text) else {
        core.errors.push(UNDEFINED_HEADER);
        return None;
    };
    let core_op = CORE_TABLE
        .iter()
        .find(|(pattern, _)| matches(pattern, &command))
        .map(|(_, op)| *op);
    let device_op = if core_op.is_none() {
        device.lookup(&command)
    } else {
        None
    };
    if core_op.is_none() && device_op.is_none() {
        core.errors.push(UNDEFINED_HEADER);
        return None;
    }
    let always_allowed = matches!(
        core_op,
        Some(CoreOp::Remote | CoreOp::Local | CoreOp::ErrorQuery)
    );
    if !core.remote && !always_allowed {
        core.errors.push(NOT_IN_LOCAL);
        return None;
    }
    if let Some(op) = device_op {
        return device.execute(op, &command, &mut core.errors);
    }
    if !command.params.is_empty() {
        core.errors.push(PARAMETER_NOT_ALLOWED);
        return None;
    }
    match core_op? {
        CoreOp::Remote => core.remote = true,
        CoreOp::Local => core.remote = false,
        CoreOp::ErrorQuery => return Some(core.errors.pop_formatted()),
        CoreOp::VersionQuery => return Some("1994.0".to_string()),
        CoreOp::Identity => return Some(core.identity.to_string()),
        CoreOp::Clear => core.errors.clear(),
        CoreOp::Reset => device.reset(),
        CoreOp::OperationCompleteQuery => return Some("1".to_string()),
        CoreOp::OperationComplete => {}
        CoreOp::SelfTestQuery => return Some("+0".to_string()),
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(text: &str) -> Command {
        parse_command(text).unwrap()
    }

    #[test]
    fn long_short_and_optional_nodes() {
        let pattern = "[SENSe:]VOLTage[:DC]:NPLCycles";
        for text in [
            "VOLT:DC:NPLC 10",
            "volt:nplc 10",
            "SENS:VOLT:DC:NPLC 1",
            ":VOLTAGE:DC:NPLCYCLES 1",
        ] {
            assert!(matches(pattern, &cmd(text)), "{text}");
        }
        assert!(!matches(pattern, &cmd("VOLT:DC:NPLC? ")));
        assert!(matches(
            "[SENSe:]VOLTage[:DC]:NPLCycles?",
            &cmd("VOLT:DC:NPLC?")
        ));
        assert!(!matches(pattern, &cmd("VOLTA:DC:NPLC 1")));
        assert!(matches("*IDN?", &cmd("*idn?")));
        assert!(matches("SYSTem:ERRor[:NEXT]?", &cmd("SYST:ERR?")));
        assert!(parse_command("CONF:*IDN").is_none());
        assert!(parse_command("CO$F").is_none());
    }

    #[test]
    fn parameters_and_lists() {
        let c = cmd("CONF:VOLT:DC 10,0.0001,(@101:103)");
        assert_eq!(c.params, vec!["10", "0.0001", "(@101:103)"]);
        assert_eq!(
            parse_channel_list("(@101:103)").unwrap(),
            vec![101, 102, 103]
        );
        assert_eq!(
            parse_channel_list("(@103,101:102)").unwrap(),
            vec![103, 101, 102]
        );
        assert!(parse_channel_list("(@103:101)").is_err());
        assert!(parse_channel_list("(@1:65535)").is_err());
        assert!(parse_channel_list("101").is_err());
        assert_eq!(parse_numeric("MAX", 0.1, 1000.0, 10.0), Ok(1000.0));
        assert_eq!(parse_numeric("1e1", 0.1, 1000.0, 10.0), Ok(10.0));
        assert_eq!(parse_numeric("10V", 0.1, 1000.0, 10.0), Ok(10.0));
        assert!(parse_numeric("inf", 0.0, 1.0, 0.0).is_err());
        assert!(parse_numeric("ten", 0.0, 1.0, 0.0).is_err());
        assert_eq!(split_program("*CLS; SYST:ERR?;"), vec!["*CLS", "SYST:ERR?"]);
    }

    #[test]
    fn reading_format_is_the_meters() {
        assert_eq!(format_reading(1.02345678), "+1.02345678E+00");
        assert_eq!(format_reading(-0.00123456789), "-1.23456789E-03");
        assert_eq!(format_reading(0.0), "+0.00000000E+00");
        assert_eq!(format_reading(OVERLOAD_V), "+9.90000000E+37");
        assert_eq!(format_reading(-OVERLOAD_V), "-9.90000000E+37");
        assert_eq!(format_reading(f64::NAN), "+9.90000000E+37");
        assert_eq!(format_reading(12.5), "+1.25000000E+01");
    }

    #[test]
    fn error_queue_order_and_overflow() {
        let mut q = ErrorQueue::default();
        assert_eq!(q.pop_formatted(), "+0,\"No error\"");
        q.push(UNDEFINED_HEADER);
        q.push(NOT_IN_LOCAL);
        assert_eq!(q.pop_formatted(), "-113,\"Undefined header\"");
        assert_eq!(q.pop_formatted(), "+550,\"Command not allowed in local\"");
        for _ in 0..30 {
            q.push(UNDEFINED_HEADER);
        }
        let all: Vec<String> = (0..21).map(|_| q.pop_formatted()).collect();
        assert_eq!(all[19], "-350,\"Too many errors\"");
        assert_eq!(all[20], "+0,\"No error\"");
    }

    #[test]
    fn lines_assemble_and_overflow() {
        let mut lines = LineAssembler::default();
        let mut events = Vec::new();
        for b in b"*IDN?\r\n\n  \nREAD?\n" {
            events.extend(lines.push(*b, b"\n"));
        }
        assert_eq!(
            events,
            vec![
                LineEvent::Line("*IDN?".into()),
                LineEvent::Line("READ?".into())
            ]
        );
        let mut events = Vec::new();
        for _ in 0..(MAX_LINE_BYTES + 10) {
            events.extend(lines.push(b'A', b"\n"));
        }
        events.extend(lines.push(b'\n', b"\n"));
        assert_eq!(events, vec![LineEvent::Overflow]);
    }
}
