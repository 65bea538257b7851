//! Pure parsers of the Heidenhain ND angle-readout replies, and angle normalisation.
//!
//! A reply is a sign (`+`, `-`, or a blank for plus), a right-aligned value field with
//! leading zeros sent as blanks (10 characters on the ND 28x), a blank, a unit letter, then
//! CR LF, e.g. `+   45.0001 D\r\n`. A `?` in the unit position means the readout reports a
//! fault. The ND 28x style field is a decimal number of degrees (`   45.0001`); the ND 1100
//! style field is degrees, minutes and seconds `DDD.MM.SS`, optionally with a fraction of a
//! second (`45.00.01` = 45° 0′ 1″, `45.00.01.5`). Field widths of 1 to 16 characters are
//! accepted. Angles are normalised to `[0, 360)` degrees.

use serde::{Deserialize, Serialize};

use crate::error::ReplyError;

/// The widest value field accepted, in characters.
pub const MAX_FIELD_CHARS: usize = 16;

/// The value format of a Heidenhain readout's reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NdStyle {
    /// ND 28x: decimal degrees, e.g. `+   45.0001 D`.
    Nd28x,
    /// ND 1100: degrees, minutes, seconds, e.g. `+  45.00.01 D`.
    Nd1100,
}

/// Normalises an angle in degrees to `[0, 360)` (never `-0` nor `360`).
pub fn normalize_deg(angle_deg: f64) -> f64 {
    let wrapped = angle_deg.rem_euclid(360.0);
    if wrapped >= 360.0 {
        0.0
    } else {
        wrapped + 0.0
    }
}

/// Parses an ND 28x style reply (decimal degrees), normalised to `[0, 360)`.
pub fn parse_nd28x_reply(reply: &[u8]) -> Result<f64, ReplyError> {
    parse_nd_reply(reply, NdStyle::Nd28x)
}

/// Parses an ND 1100 style reply (degrees.minutes.seconds), normalised to `[0, 360)`.
pub fn parse_nd1100_reply(reply: &[u8]) -> Result<f64, ReplyError> {
    parse_nd_reply(reply, NdStyle::Nd1100)
}

/// Parses a readout reply of the given style into degrees in `[0, 360)`. The trailing CR LF
/// is optional (a transport has usually removed it).
pub fn parse_nd_reply(reply: &[u8], style: NdStyle) -> Result<f64, ReplyError> {
    let line = reply.strip_suffix(b"\n").unwrap_or(reply);
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if let Some(bad) = line.iter().find(|b| !(0x20..=0x7e).contains(*b)) {
        return Err(ReplyError::garbled(format!("unexpected byte 0x{bad:02X}")));
    }
    let [sign, field @ .., blank, unit] = line else {
        return Err(ReplyError::garbled("too short for <sign><value> <unit>"));
    };
    if *blank != b' ' {
        return Err(ReplyError::garbled("no blank before the unit character"));
    }
    if *unit == b'?' {
        return Err(ReplyError::Fault(
            "the readout reports a fault ('?' unit)".into(),
        ));
    }
    if !unit.is_ascii_alphabetic() {
        return Err(ReplyError::garbled(format!(
            "unit {:?} is not a letter",
            char::from(*unit)
        )));
    }
    let sign = match sign {
        b'+' | b' ' => 1.0,
        b'-' => -1.0,
        other => {
            return Err(ReplyError::garbled(format!(
                "sign {:?} is not + or -",
                char::from(*other)
            )))
        }
    };
    if field.is_empty() || field.len() > MAX_FIELD_CHARS {
        return Err(ReplyError::garbled(format!(
            "value field of {} characters (1 to {MAX_FIELD_CHARS} expected)",
            field.len()
        )));
    }
    // Leading zeros are sent as blanks: trim them; no blank may remain.
    let start = field.iter().position(|&b| b != b' ').unwrap_or(field.len());
    let digits = &field[start..];
    if digits.is_empty() || digits.contains(&b' ') {
        return Err(ReplyError::garbled(
            "the value field is blank or has inner blanks",
        ));
    }
    let magnitude_deg = match style {
        NdStyle::Nd28x => decimal_deg(digits)?,
        NdStyle::Nd1100 => dms_deg(digits)?,
    };
    Ok(normalize_deg(sign * magnitude_deg))
}

/// `45.0001`, `.5`, `360.` : digits with exactly one decimal point.
fn decimal_deg(field: &[u8]) -> Result<f64, ReplyError> {
    let points = field.iter().filter(|&&b| b == b'.').count();
    let digits = field.iter().filter(|b| b.is_ascii_digit()).count();
    if points != 1 || digits == 0 || digits + points != field.len() {
        return Err(ReplyError::garbled(
            "the value is not digits with one decimal point",
        ));
    }
    // Only ASCII digits and one point: valid UTF-8 and a valid float.
    std::str::from_utf8(field)
        .ok()
        .and_then(|text| text.parse::<f64>().ok())
        .ok_or_else(|| ReplyError::garbled("the value is not a number"))
}

/// `DDD.MM.SS` or `DDD.MM.SS.f`: degrees (1-4 digits), minutes and seconds (2 digits, < 60).
fn dms_deg(field: &[u8]) -> Result<f64, ReplyError> {
    let parts: Vec<&[u8]> = field.split(|&b| b == b'.').collect();
    let all_digits = |part: &[u8]| !part.is_empty() && part.iter().all(u8::is_ascii_digit);
    let number = |part: &[u8]| {
        part.iter()
            .fold(0.0_f64, |acc, &b| acc * 10.0 + f64::from(b - b'0'))
    };
    let (degrees, minutes, seconds, fraction) = match parts[..] {
        [d, m, s] => (d, m, s, None),
        [d, m, s, f] => (d, m, s, Some(f)),
        _ => {
            return Err(ReplyError::garbled(
                "the value is not degrees.minutes.seconds",
            ))
        }
    };
    let well_formed = all_digits(degrees)
        && degrees.len() <= 4
        && all_digits(minutes)
        && minutes.len() == 2
        && all_digits(seconds)
        && seconds.len() == 2
        && fraction.is_none_or(|f| all_digits(f) && f.len() <= 6);
    if !well_formed {
        return Err(ReplyError::garbled(
            "the value is not DDD.MM.SS with two-digit minutes and seconds",
        ));
    }
    let (minutes, mut seconds) = (number(minutes), number(seconds));
    if minutes >= 60.0 || seconds >= 60.0 {
        return Err(ReplyError::garbled("minutes or seconds of 60 or more"));
    }
    if let Some(fraction) = fraction {
        seconds += number(fraction) / 10f64.powi(fraction.len() as i32);
    }
    Ok(number(degrees) + minutes / 60.0 + seconds / 3600.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn parses_nd28x_replies() {
        assert!(close(
            parse_nd28x_reply(b"+   45.0001 D\r\n").unwrap(),
            45.0001
        ));
        assert!(close(parse_nd28x_reply(b"+   45.0001 D").unwrap(), 45.0001));
        assert!(close(parse_nd28x_reply(b"+    0.0000 D\r\n").unwrap(), 0.0));
        assert!(close(parse_nd28x_reply(b"+      .5000 D").unwrap(), 0.5));
        assert!(close(parse_nd28x_reply(b"-   45.0000 D").unwrap(), 315.0));
        assert!(close(parse_nd28x_reply(b"+  405.2500 D").unwrap(), 45.25));
        assert!(close(parse_nd28x_reply(b"+  360.0000 D").unwrap(), 0.0));
        assert!(close(parse_nd28x_reply(b"    90.0000 W").unwrap(), 90.0));
        assert_eq!(
            parse_nd28x_reply(b"-    0.0000 D").unwrap().to_bits(),
            0.0f64.to_bits()
        );
    }

    #[test]
    fn parses_nd1100_replies() {
        let expected = 45.0 + 1.0 / 3600.0;
        assert!(close(
            parse_nd1100_reply(b"+ 45.00.01 D").unwrap(),
            expected
        ));
        assert!(close(
            parse_nd1100_reply(b"+  45.00.01 D\r\n").unwrap(),
            expected
        ));
        assert!(close(
            parse_nd1100_reply(b"+359.59.59 D").unwrap(),
            360.0 - 1.0 / 3600.0
        ));
        assert!(close(parse_nd1100_reply(b"-  0.30.00 D").unwrap(), 359.5));
        assert!(close(
            parse_nd1100_reply(b"+ 10.20.30.5 D").unwrap(),
            10.0 + 20.0 / 60.0 + 30.5 / 3600.0
        ));
    }

    #[test]
    fn a_question_mark_unit_is_a_fault() {
        assert!(matches!(
            parse_nd28x_reply(b"+   45.0001 ?\r\n"),
            Err(ReplyError::Fault(_))
        ));
        assert!(matches!(
            parse_nd1100_reply(b"+ --.--.-- ?"),
            Err(ReplyError::Fault(_))
        ));
    }

    #[test]
    fn rejects_garbage() {
        let garbage: [&[u8]; 16] = [
            b"",
            b"\r\n",
            b"+ D",
            b"+45.0001D",
            b"*   45.0001 D",
            b"+   45.0001 1",
            b"+   45.00x1 D",
            b"+   45 0001 D",
            b"+   45.0.01 D",
            b"+      45   D",
            b"+           D",
            b"+   45.0001 D\x00",
            b"+ 45.0001\xff D",
            b"+0000000000000000045.0 D",
            b"+   -45.000 D",
            b"+   ... D",
        ];
        for reply in garbage {
            assert!(
                matches!(parse_nd28x_reply(reply), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
        for reply in [
            &b"+ 45.60.00 D"[..],
            b"+ 45.00.60 D",
            b"+ 45.0.01 D",
            b"+ 45.00 D",
            b"+ 45.0001 D",
            b"+ 45.00.01.1234567 D",
            b"+12345.00.00 D",
        ] {
            assert!(
                matches!(parse_nd1100_reply(reply), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
    }

    #[test]
    fn normalises_angles() {
        assert_eq!(normalize_deg(360.0), 0.0);
        assert_eq!(normalize_deg(-90.0), 270.0);
        assert_eq!(normalize_deg(720.5), 0.5);
        assert_eq!(normalize_deg(-1e-20), 0.0);
        assert_eq!(normalize_deg(-0.0).to_bits(), 0.0f64.to_bits());
    }
}
