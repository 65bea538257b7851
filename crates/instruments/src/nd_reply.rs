//! Pure parsers of the Heidenhain angle-readout replies, and angle normalisation. Two readings
//! of two manuals (the emulators of `trical-sim` are the other reading; the byte fixtures in
//! `tests/fixtures/instruments/` join them):
//!
//! **ND 28x** (HEIDENHAIN ND 281 B operating instructions, "Measured value output", data
//! format of the reply to STX / Ctrl-B): the algebraic sign; the numerical value with its
//! decimal point, 10 characters in all, leading zeros sent as blanks; a blank; the unit (a
//! blank for mm and degrees, `"` for inch, `?` for a fault); the sorting status (`<`, `>`,
//! `=`, `?` when P18 > P19, or a blank); the series of measurements (`S` MIN, `A` ACTL, `G`
//! MAX, `D` DIFF, or a blank); CR LF. For example `+   45.0001    \r\n` or
//! `-  123.5000  =A\r\n`. The value may be decimal degrees (`45.0001`) or, with an angle
//! display in degrees, minutes and seconds, `45.00.01` (`45.00.01.5`). Other value widths (1
//! to [`MAX_FIELD_CHARS`]) are accepted; every other byte in the fixed positions is an error.
//!
//! **ND 1100** (HEIDENHAIN ND 1100 operating instructions, chapter 3 "Communications",
//! "Print formats"): label characters to be ignored (the axis label, e.g. `A`, `<1`, `X`, when
//! "Print axis labels" includes them), a blank for a positive sign or `-`, the value with
//! leading digits that may be blanks (factory default DMS, `ddd.mm.ss`; decimal degrees when
//! so set), trailing blanks (and the unit when "Print axis units" includes it), and the line
//! terminator: CR only by factory default, CR LF selectable. For example `A    45.00.01     \r`.
//!
//! Angles are normalised to `[0, 360)` degrees.

use serde::{Deserialize, Serialize};

use crate::error::ReplyError;

/// The widest value field accepted, in characters.
pub const MAX_FIELD_CHARS: usize = 16;

/// The value format of a Heidenhain readout's reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NdStyle {
    /// ND 28x measured-value output, e.g. `+   45.0001    \r\n`.
    Nd28x,
    /// ND 1100 print format, e.g. `A    45.00.01     \r`.
    Nd1100,
}

/// The ND 28x sorting status sent with a value (the ND 281 B's sorting mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sorting {
    /// `<`: below the lower sorting limit.
    Below,
    /// `=`: within the limits.
    Within,
    /// `>`: above the upper limit.
    Above,
    /// `?`: the limits are inverted (parameter P18 > P19).
    LimitsInverted,
}

/// The ND 28x measurement series a value belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Series {
    /// `S`: the minimum of the series.
    Min,
    /// `A`: the actual value.
    Actual,
    /// `G`: the maximum.
    Max,
    /// `D`: the difference (max - min).
    Diff,
}

/// One reply of a readout: the angle and the status characters sent with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NdReading {
    /// The angle, degrees in `[0, 360)`.
    pub angle_deg: f64,
    /// The sorting status, when one was sent (ND 28x).
    pub sorting: Option<Sorting>,
    /// The measurement series, when one was sent (ND 28x).
    pub series: Option<Series>,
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

/// Parses an ND 28x reply into degrees in `[0, 360)`.
pub fn parse_nd28x_reply(reply: &[u8]) -> Result<f64, ReplyError> {
    parse_nd_reply(reply, NdStyle::Nd28x)
}

/// Parses an ND 1100 reply into degrees in `[0, 360)`.
pub fn parse_nd1100_reply(reply: &[u8]) -> Result<f64, ReplyError> {
    parse_nd_reply(reply, NdStyle::Nd1100)
}

/// Parses a readout reply of the given style into degrees in `[0, 360)`.
pub fn parse_nd_reply(reply: &[u8], style: NdStyle) -> Result<f64, ReplyError> {
    parse_nd_line(reply, style).map(|r| r.angle_deg)
}

/// Parses a readout reply of the given style. The line terminator (CR LF, CR or LF, whichever
/// the transport left) is optional, at either end.
pub fn parse_nd_line(reply: &[u8], style: NdStyle) -> Result<NdReading, ReplyError> {
    let mut line = reply;
    while let [b'\r' | b'\n', rest @ ..] = line {
        line = rest;
    }
    while let [rest @ .., b'\r' | b'\n'] = line {
        line = rest;
    }
    if let Some(bad) = line.iter().find(|b| !(0x20..=0x7e).contains(*b)) {
        return Err(ReplyError::garbled(format!("unexpected byte 0x{bad:02X}")));
    }
    match style {
        NdStyle::Nd28x => parse_nd28x_line(line),
        NdStyle::Nd1100 => parse_nd1100_line(line),
    }
}

/// `<sign><value> <unit><sorting><series>`.
fn parse_nd28x_line(line: &[u8]) -> Result<NdReading, ReplyError> {
    let [sign, field @ .., blank, unit, sorting, series] = line else {
        return Err(ReplyError::garbled(
            "too short for <sign><value> <unit><sorting><series>",
        ));
    };
    if *blank != b' ' {
        return Err(ReplyError::garbled(format!(
            "{:?} where the blank before the unit belongs (the reply has {} characters before \
             CR LF; the ND 28x sends sign, 10-character value, blank, unit, sorting, series)",
            char::from(*blank),
            line.len()
        )));
    }
    match unit {
        b' ' => {}
        b'?' => {
            return Err(ReplyError::Fault(
                "the readout reports a fault ('?' in the unit position)".into(),
            ))
        }
        b'"' => {
            return Err(ReplyError::garbled(
                "the readout shows inches ('\"' unit), not an angle: set it to degrees",
            ))
        }
        other => {
            return Err(ReplyError::garbled(format!(
            "unit {:?} is none of the manual's (blank for mm and degrees, '\"' inch, '?' fault)",
            char::from(*other)
        )))
        }
    }
    let sorting = match sorting {
        b' ' => None,
        b'<' => Some(Sorting::Below),
        b'=' => Some(Sorting::Within),
        b'>' => Some(Sorting::Above),
        b'?' => Some(Sorting::LimitsInverted),
        other => {
            return Err(ReplyError::garbled(format!(
                "sorting status {:?} is none of '<', '=', '>', '?' or a blank",
                char::from(*other)
            )))
        }
    };
    let series = match series {
        b' ' => None,
        b'S' => Some(Series::Min),
        b'A' => Some(Series::Actual),
        b'G' => Some(Series::Max),
        b'D' => Some(Series::Diff),
        other => {
            return Err(ReplyError::garbled(format!(
                "measurement series {:?} is none of 'S', 'A', 'G', 'D' or a blank",
                char::from(*other)
            )))
        }
    };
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
    let magnitude_deg = value_deg(field)?;
    Ok(NdReading {
        angle_deg: normalize_deg(sign * magnitude_deg),
        sorting,
        series,
    })
}

/// `[label] [-]<value>[ unit]`, trailing blanks allowed.
fn parse_nd1100_line(line: &[u8]) -> Result<NdReading, ReplyError> {
    let end = line.iter().rposition(|b| *b != b' ').map_or(0, |i| i + 1);
    let line = &line[..end];
    // The value is the last run of digits and points; after it, at most a unit.
    let is_value = |b: &u8| b.is_ascii_digit() || *b == b'.';
    let Some(value_end) = line.iter().rposition(is_value).map(|i| i + 1) else {
        return Err(ReplyError::garbled("no value (digits) in the line"));
    };
    let unit = &line[value_end..];
    let unit_ok = match unit {
        [] => true,
        [b' ', rest @ ..] => rest.iter().all(u8::is_ascii_graphic),
        _ => false,
    };
    if !unit_ok {
        return Err(ReplyError::garbled(format!(
            "{:?} after the value is not a blank and a unit",
            String::from_utf8_lossy(unit)
        )));
    }
    let value_start = line[..value_end]
        .iter()
        .rposition(|b| !is_value(b))
        .map_or(0, |i| i + 1);
    let digits = &line[value_start..value_end];
    // Before the value: leading digits sent as blanks, the sign position, then the label.
    let before = &line[..value_start];
    let sign_at = before.iter().rposition(|b| *b != b' ');
    let sign = match sign_at.map(|i| before[i]) {
        Some(b'-') => -1.0,
        _ => 1.0,
    };
    let magnitude_deg = value_deg(digits)?;
    Ok(NdReading {
        angle_deg: normalize_deg(sign * magnitude_deg),
        sorting: None,
        series: None,
    })
}

/// A value field: leading blanks (leading zeros sent as blanks), then decimal degrees (one
/// point) or degrees.minutes.seconds (two points, optionally a third before a fraction of a
/// second).
fn value_deg(field: &[u8]) -> Result<f64, ReplyError> {
    if field.is_empty() || field.len() > MAX_FIELD_CHARS {
        return Err(ReplyError::garbled(format!(
            "value field of {} characters (1 to {MAX_FIELD_CHARS} expected)",
            field.len()
        )));
    }
    let start = field.iter().position(|&b| b != b' ').unwrap_or(field.len());
    let digits = &field[start..];
    if digits.is_empty() || digits.contains(&b' ') {
        return Err(ReplyError::garbled(
            "the value field is blank or has inner blanks",
        ));
    }
    match digits.iter().filter(|&&b| b == b'.').count() {
        2 | 3 => dms_deg(digits),
        _ => decimal_deg(digits),
    }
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

    fn nd28x(reply: &[u8]) -> NdReading {
        parse_nd_line(reply, NdStyle::Nd28x).unwrap()
    }

    #[test]
    fn nd28x_replies_with_and_without_status_characters() {
        let r = nd28x(b"+   45.0001    \r\n");
        assert!(close(r.angle_deg, 45.0001));
        assert_eq!((r.sorting, r.series), (None, None));
        let r = nd28x(b"-   45.0000  =A\r\n");
        assert!(close(r.angle_deg, 315.0));
        assert_eq!(
            (r.sorting, r.series),
            (Some(Sorting::Within), Some(Series::Actual))
        );
        assert_eq!(nd28x(b"+   10.0000  <S").sorting, Some(Sorting::Below));
        assert_eq!(nd28x(b"+   10.0000  >G").series, Some(Series::Max));
        assert_eq!(
            nd28x(b"+   10.0000  ?D").sorting,
            Some(Sorting::LimitsInverted)
        );
        assert_eq!(nd28x(b"+   10.0000   D").series, Some(Series::Diff));
        assert!(close(nd28x(b"+      .5000    ").angle_deg, 0.5));
        assert!(close(nd28x(b"+  405.2500    ").angle_deg, 45.25));
        assert!(close(
            nd28x(b"+  45.00.01    ").angle_deg,
            45.0 + 1.0 / 3600.0
        ));
        assert_eq!(
            nd28x(b"-    0.0000    ").angle_deg.to_bits(),
            0.0f64.to_bits()
        );
    }

    #[test]
    fn nd28x_unit_fault_inch_and_the_old_letter_unit() {
        assert!(matches!(
            parse_nd28x_reply(b"+   45.0001 ?  \r\n"),
            Err(ReplyError::Fault(_))
        ));
        let inch = parse_nd28x_reply(b"+   45.0001 \"  ").unwrap_err();
        assert!(inch.to_string().contains("inches"), "{inch}");
        // A letter where the manual has the unit: not an ND 28x reply.
        assert!(matches!(
            parse_nd28x_reply(b"+   45.0001 D\r\n"),
            Err(ReplyError::Garbled(_))
        ));
    }

    #[test]
    fn nd1100_print_formats() {
        let expected = 45.0 + 1.0 / 3600.0;
        for reply in [
            &b"<1   45.00.01     \r"[..],
            b"A    45.00.01     \r\n",
            b"     45.00.01     \r",
            b"   45.00.01\r",
            b"X   45.00.01 DMS\r",
        ] {
            assert!(
                close(parse_nd1100_reply(reply).unwrap(), expected),
                "{reply:?}"
            );
        }
        assert!(close(
            parse_nd1100_reply(b"A  -  5.23.00     \r").unwrap(),
            360.0 - (5.0 + 23.0 / 60.0)
        ));
        assert!(close(
            parse_nd1100_reply(b"A  -5.23.00\r").unwrap(),
            360.0 - (5.0 + 23.0 / 60.0)
        ));
        assert!(close(
            parse_nd1100_reply(b"r   123.4567\r").unwrap(),
            123.4567
        ));
        assert!(close(
            parse_nd1100_reply(b"A   10.20.30.5 \r").unwrap(),
            10.0 + 20.0 / 60.0 + 30.5 / 3600.0
        ));
        // A CR-only line read up to CR leaves the next line's start: tolerated at either end.
        assert!(close(
            parse_nd1100_reply(b"\nA    45.00.01     ").unwrap(),
            expected
        ));
    }

    #[test]
    fn rejects_garbage() {
        let garbage: [&[u8]; 14] = [
            b"",
            b"\r\n",
            b"+ D",
            b"+45.0001D",
            b"*   45.0001    ",
            b"+   45.0001 1  ",
            b"+   45.00x1    ",
            b"+   45 0001    ",
            b"+      45      ",
            b"+              ",
            b"+   45.0001    \x00",
            b"+ 45.0001\xff    ",
            b"+   45.0001  X ",
            b"+   45.0001  =Q",
        ];
        for reply in garbage {
            assert!(
                matches!(parse_nd28x_reply(reply), Err(ReplyError::Garbled(_))),
                "{reply:?}"
            );
        }
        for reply in [
            &b"A 45.60.00\r"[..],
            b"A 45.00.60\r",
            b"A 45.0.01.\r",
            b"A  \r",
            b"A 45.00.01.1234567\r",
            b"A 45.00.01 X Y\r",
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
