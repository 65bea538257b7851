//! Pure SCPI reply parsers and command formatting shared by the 34401A and 34970A drivers:
//! `*IDN?` identities, `SYST:ERR?` error-queue entries, `READ?` number lists (with overload
//! detection), and scan lists. No I/O: every parser takes the reply as bytes and never panics.

use serde::{Deserialize, Serialize};

use crate::error::{InstrumentCode, ReplyError};

/// The value SCPI instruments send for an overload: `+9.90000000E+37` (or its negative).
pub const OVERLOAD_V: f64 = 9.9e37;

/// An instrument's `*IDN?` answer, split into its four fields.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    /// The whole reply as received (trimmed), kept for the records.
    pub raw: String,
    /// First field, e.g. `HEWLETT-PACKARD`.
    pub manufacturer: String,
    /// Second field, e.g. `34401A`.
    pub model: String,
    /// Third field (`0` when the instrument does not report it).
    pub serial: String,
    /// Fourth field, e.g. `11-5-2`.
    pub firmware: String,
}

/// An `AUTO ZERO` mode of the 34401A (`ZERO:AUTO <mode>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoZero {
    /// Zero measured before every reading.
    On,
    /// No zero measurement.
    Off,
    /// One zero measurement, then off.
    Once,
}

impl AutoZero {
    /// The SCPI argument: `ON`, `OFF` or `ONCE`.
    pub fn scpi(self) -> &'static str {
        match self {
            AutoZero::On => "ON",
            AutoZero::Off => "OFF",
            AutoZero::Once => "ONCE",
        }
    }
}

/// The reply as trimmed printable ASCII text (an ending CR LF is allowed), for the parsers of
/// other modules.
pub(crate) fn reply_text(reply: &[u8]) -> Result<&str, ReplyError> {
    text_of(reply)
}

/// One reading's number ([`parse_readings_v`]'s rule: an overload is
/// [`ReplyError::Overload`] at `index`), for the parsers of other modules.
pub(crate) fn parse_reading_number(field: &str, index: usize) -> Result<f64, ReplyError> {
    parse_number(field, index)
}

/// The reply as trimmed printable ASCII text; an ending CR LF is allowed.
fn text_of(reply: &[u8]) -> Result<&str, ReplyError> {
    let reply = reply.strip_suffix(b"\n").unwrap_or(reply);
    let reply = reply.strip_suffix(b"\r").unwrap_or(reply);
    let text = std::str::from_utf8(reply).map_err(|_| ReplyError::garbled("not ASCII text"))?;
    if let Some(bad) = text
        .chars()
        .find(|c| !(c.is_ascii_graphic() || *c == ' ' || *c == '\t'))
    {
        return Err(ReplyError::garbled(format!(
            "unexpected character {:?}",
            bad
        )));
    }
    Ok(text.trim())
}

/// Parses an `*IDN?` reply such as `HEWLETT-PACKARD,34401A,0,11-5-2`. Two to four
/// comma-separated non-empty fields; missing serial/firmware are left empty.
pub fn parse_identity(reply: &[u8]) -> Result<Identity, ReplyError> {
    let text = text_of(reply)?;
    let fields: Vec<&str> = text.split(',').map(str::trim).collect();
    if fields.len() < 2 || fields.len() > 4 {
        return Err(ReplyError::garbled(format!(
            "an identity has 2 to 4 comma-separated fields, this has {}",
            fields.len()
        )));
    }
    if fields[0].is_empty() || fields[1].is_empty() {
        return Err(ReplyError::garbled("empty manufacturer or model field"));
    }
    let field = |i: usize| fields.get(i).copied().unwrap_or_default().to_owned();
    Ok(Identity {
        raw: text.to_owned(),
        manufacturer: field(0),
        model: field(1),
        serial: field(2),
        firmware: field(3),
    })
}

/// Parses a `SYST:ERR?` reply: `Ok(None)` for `+0,"No error"`, `Ok(Some((code, text)))` for
/// an error such as `-113,"Undefined header"`. The text may be quoted (doubled quotes inside)
/// or bare.
pub fn parse_error_entry(reply: &[u8]) -> Result<Option<(i32, String)>, ReplyError> {
    let text = text_of(reply)?;
    let (code, message) = text
        .split_once(',')
        .ok_or_else(|| ReplyError::garbled("an error entry is <code>,\"<text>\""))?;
    let code = code.trim();
    let digits = code.strip_prefix(['+', '-']).unwrap_or(code);
    if digits.is_empty() || digits.len() > 9 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(ReplyError::garbled(format!(
            "error code {code:?} is not an integer"
        )));
    }
    let code: i32 = code
        .parse()
        .map_err(|_| ReplyError::garbled(format!("error code {code:?} is not an integer")))?;
    let message = message.trim();
    let message = match message.strip_prefix('"') {
        Some(rest) => rest
            .strip_suffix('"')
            .ok_or_else(|| ReplyError::garbled("unterminated quoted error text"))?
            .replace("\"\"", "\""),
        None => message.to_owned(),
    };
    Ok(if code == 0 {
        None
    } else {
        Some((code, message))
    })
}

/// The [`ReplyError::Instrument`] for an error-queue entry.
pub fn instrument_error(code: i32, text: String) -> ReplyError {
    ReplyError::Instrument {
        code: InstrumentCode::Scpi(code),
        text,
    }
}

/// Parses one SCPI number (NR1/NR2/NR3, e.g. `+1.23456789E+00`). An overload value is
/// [`ReplyError::Overload`] with the given `index`.
fn parse_number(field: &str, index: usize) -> Result<f64, ReplyError> {
    let field = field.trim();
    let well_formed = !field.is_empty()
        && field.len() <= 40
        && field
            .bytes()
            .all(|b| b.is_ascii_digit() || matches!(b, b'+' | b'-' | b'.' | b'e' | b'E'))
        && field.bytes().any(|b| b.is_ascii_digit());
    if !well_formed {
        return Err(ReplyError::garbled(format!("{field:?} is not a number")));
    }
    let value: f64 = field
        .parse()
        .map_err(|_| ReplyError::garbled(format!("{field:?} is not a number")))?;
    if !value.is_finite() {
        return Err(ReplyError::garbled(format!("{field:?} is not finite")));
    }
    if (value.abs() - OVERLOAD_V).abs() <= OVERLOAD_V * 1e-6 {
        return Err(ReplyError::Overload { index });
    }
    if value.abs() >= 1e37 {
        return Err(ReplyError::garbled(format!(
            "{field:?} is a SCPI out-of-range or not-a-number marker"
        )));
    }
    Ok(value)
}

/// Parses a `READ?` reply: one number, or a comma-separated list of them, in volts.
/// `expected` is the number of values the configuration asks for (`SAMP:COUN`, or the scan
/// list's length); another count is garbled. The first overload found is
/// [`ReplyError::Overload`] carrying its index; an overload is never returned as a number.
pub fn parse_readings_v(reply: &[u8], expected: usize) -> Result<Vec<f64>, ReplyError> {
    let text = text_of(reply)?;
    if text.is_empty() {
        return Err(ReplyError::garbled("empty reply"));
    }
    let values = text
        .split(',')
        .enumerate()
        .map(|(index, field)| parse_number(field, index))
        .collect::<Result<Vec<f64>, ReplyError>>()?;
    if values.len() != expected {
        return Err(ReplyError::garbled(format!(
            "expected {expected} value(s), got {}",
            values.len()
        )));
    }
    Ok(values)
}

/// Decodes `FORM:DATA REAL,64` readings (the data bytes of a definite-length block, IEEE 754
/// doubles, most significant byte first as `FORM:BORD NORM` sends them) in volts, by the rules
/// of [`parse_readings_v`]: `expected` values, an overload is [`ReplyError::Overload`] with its
/// index, NaN and infinities are garbled.
pub fn decode_real64_v(data: &[u8], expected: usize) -> Result<Vec<f64>, ReplyError> {
    if data.len() != expected * 8 {
        return Err(ReplyError::garbled(format!(
            "expected {expected} REAL,64 value(s) ({} bytes), got {} bytes",
            expected * 8,
            data.len()
        )));
    }
    data.chunks_exact(8)
        .enumerate()
        .map(|(index, bytes)| {
            let value = f64::from_be_bytes(bytes.try_into().unwrap_or([0; 8]));
            check_reading(value, index)
        })
        .collect()
}

/// A decoded reading by the rules of [`parse_number`]: finite, an overload refused.
pub(crate) fn check_reading(value: f64, index: usize) -> Result<f64, ReplyError> {
    if !value.is_finite() {
        return Err(ReplyError::garbled(format!(
            "reading {index} is not finite ({value})"
        )));
    }
    if (value.abs() - OVERLOAD_V).abs() <= OVERLOAD_V * 1e-6 {
        return Err(ReplyError::Overload { index });
    }
    if value.abs() >= 1e37 {
        return Err(ReplyError::garbled(format!(
            "reading {index} ({value:e}) is an out-of-range or not-a-number marker"
        )));
    }
    Ok(value)
}

/// Formats a scan list: `(@101:103)` when the channels are contiguous and ascending,
/// otherwise `(@101,102,105)`. Returns `None` for an empty list.
pub fn format_scan_list(channels: &[u16]) -> Option<String> {
    let first = *channels.first()?;
    let last = *channels.last()?;
    let contiguous = channels.len() > 1
        && channels
            .windows(2)
            .all(|pair| pair[1].checked_sub(pair[0]) == Some(1));
    Some(if contiguous {
        format!("(@{first}:{last})")
    } else {
        let list: Vec<String> = channels.iter().map(u16::to_string).collect();
        format!("(@{})", list.join(","))
    })
}

/// Formats a number for a SCPI command argument: the shortest decimal that reads back as the
/// same `f64`, never in exponent form (e.g. `10`, `0.00001`).
pub fn format_number(value: f64) -> String {
    format!("{value}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_34401a_identity() {
        let id = parse_identity(b"HEWLETT-PACKARD,34401A,0,11-5-2").unwrap();
        assert_eq!(id.manufacturer, "HEWLETT-PACKARD");
        assert_eq!(id.model, "34401A");
        assert_eq!(id.serial, "0");
        assert_eq!(id.firmware, "11-5-2");
        assert_eq!(id.raw, "HEWLETT-PACKARD,34401A,0,11-5-2");
        let short = parse_identity(b"Agilent,34970A").unwrap();
        assert_eq!(short.model, "34970A");
        assert_eq!(short.firmware, "");
    }

    #[test]
    fn rejects_bad_identities() {
        for reply in [
            &b""[..],
            b"34401A",
            b",34401A,0,1",
            b"a,b,c,d,e",
            b"HP,\x0134401A",
            b"\xff\xfe",
        ] {
            assert!(
                matches!(parse_identity(reply), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
    }

    #[test]
    fn parses_error_entries() {
        assert_eq!(parse_error_entry(b"+0,\"No error\"").unwrap(), None);
        assert_eq!(parse_error_entry(b"0,No error").unwrap(), None);
        assert_eq!(
            parse_error_entry(b"-113,\"Undefined header\"").unwrap(),
            Some((-113, "Undefined header".into()))
        );
        assert_eq!(
            parse_error_entry(b"-222,\"Data out of range\"").unwrap(),
            Some((-222, "Data out of range".into()))
        );
        assert_eq!(
            parse_error_entry(b"+531,\"Say \"\"hi\"\"\"").unwrap(),
            Some((531, "Say \"hi\"".into()))
        );
    }

    #[test]
    fn rejects_bad_error_entries() {
        for reply in [
            &b""[..],
            b"No error",
            b"x,\"a\"",
            b"-,\"a\"",
            b"1,\"open",
            b"99999999999,\"a\"",
        ] {
            assert!(
                matches!(parse_error_entry(reply), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
    }

    #[test]
    fn parses_readings() {
        assert_eq!(
            parse_readings_v(b"+1.23456789E+00", 1).unwrap(),
            vec![1.23456789]
        );
        assert_eq!(
            parse_readings_v(b"-1.00000000E-03,+2.5E+00,+0.00000000E+00", 3).unwrap(),
            vec![-1e-3, 2.5, 0.0]
        );
        assert_eq!(parse_readings_v(b" 4.5 ", 1).unwrap(), vec![4.5]);
        assert_eq!(parse_readings_v(b"+4.5E+00\r\n", 1).unwrap(), vec![4.5]);
    }

    #[test]
    fn overloads_are_never_numbers() {
        assert_eq!(
            parse_readings_v(b"+9.90000000E+37", 1),
            Err(ReplyError::Overload { index: 0 })
        );
        assert_eq!(
            parse_readings_v(b"+1.0E+00,-9.90000000E+37,+1.0", 3),
            Err(ReplyError::Overload { index: 1 })
        );
        assert!(matches!(
            parse_readings_v(b"+9.91000000E+37", 1),
            Err(ReplyError::Garbled(_))
        ));
    }

    #[test]
    fn rejects_garbage_readings() {
        for reply in [
            &b""[..],
            b"+",
            b"1.0,",
            b"abc",
            b"inf",
            b"NaN",
            b"1e999",
            b"1.0.0",
            b"--1",
            b"1.0\x00",
            b"\xc3\xa9",
        ] {
            assert!(
                matches!(parse_readings_v(reply, 1), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
        assert!(matches!(
            parse_readings_v(b"1.0,2.0", 3),
            Err(ReplyError::Garbled(_))
        ));
    }

    #[test]
    fn formats_scan_lists() {
        assert_eq!(format_scan_list(&[101, 102, 103]).unwrap(), "(@101:103)");
        assert_eq!(
            format_scan_list(&[101, 103, 105]).unwrap(),
            "(@101,103,105)"
        );
        assert_eq!(
            format_scan_list(&[103, 102, 101]).unwrap(),
            "(@103,102,101)"
        );
        assert_eq!(format_scan_list(&[201]).unwrap(), "(@201)");
        assert_eq!(format_scan_list(&[]), None);
    }

    #[test]
    fn formats_numbers_without_exponents() {
        assert_eq!(format_number(10.0), "10");
        assert_eq!(format_number(1e-5), "0.00001");
        assert_eq!(format_number(0.02), "0.02");
    }
}
