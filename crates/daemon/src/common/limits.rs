//! The limits on everything a client sends, enforced by the server before anything is stored
//! (each refusal is INVALID_ARGUMENT naming the field and the limit; the proto's comments state
//! the same numbers), and the trimming of over-long text journalled by an older version, so
//! that no response can outgrow the transport.

use std::ops::RangeInclusive;

use trical_proto::v1 as pb;

use crate::common::ApiError;

/// `unit_serial`: at most this many characters.
pub const MAX_UNIT_SERIAL_CHARS: usize = 64;
/// `operator`: at most this many characters.
pub const MAX_OPERATOR_CHARS: usize = 128;
/// `notes`, a prompt answer's `note`, an abort's `reason`: at most this many characters.
pub const MAX_NOTE_CHARS: usize = 4096;
/// `run_id`, `prompt_id`, `solver`, `order`: at most this many characters.
pub const MAX_NAME_CHARS: usize = 128;
/// A custom plan's text: at most this many characters.
pub const MAX_PLAN_TEXT_CHARS: usize = 8192;
/// A plan's angles, degrees (a dividing head turns through two turns either way at most).
pub const PLAN_ANGLE_RANGE_DEG: RangeInclusive<f64> = -720.0..=720.0;
/// A plan's stops, every pass counted.
pub const MAX_PLAN_STOPS: usize = 1000;
/// A temperature run's set points.
pub const MAX_SET_POINTS: usize = 16;
/// Requests larger than this are refused by the transport (RESOURCE_EXHAUSTED).
pub const MAX_REQUEST_BYTES: usize = 256 * 1024;
/// Responses are kept below this (gRPC clients' usual default limit is 4 MiB): a page or a
/// history that would be larger is cut short, with a token for the rest.
pub const MAX_RESPONSE_BYTES: usize = 3 * 1024 * 1024;

fn invalid(field: &'static str, message: String) -> ApiError {
    ApiError::InvalidArgument { field, message }
}

/// Checks a client's text: at most `max` characters, printable (no control characters; a
/// `multiline` field may hold line breaks and tabs).
pub fn check_text(
    field: &'static str,
    value: &str,
    max: usize,
    multiline: bool,
) -> Result<(), ApiError> {
    let chars = value.chars().count();
    if chars > max {
        return Err(invalid(
            field,
            format!("is {chars} characters long; the limit is {max}"),
        ));
    }
    let allowed = |c: char| !c.is_control() || (multiline && matches!(c, '\n' | '\r' | '\t'));
    if let Some((at, c)) = value.chars().enumerate().find(|(_, c)| !allowed(*c)) {
        return Err(invalid(
            field,
            format!(
                "holds the control character U+{:04X} at character {}: give printable text{}",
                c as u32,
                at + 1,
                if multiline {
                    " (line breaks and tabs allowed)"
                } else {
                    ""
                }
            ),
        ));
    }
    Ok(())
}

/// Checks a plan's angle, degrees.
pub fn check_angle(deg: f64, context: &str) -> Result<(), ApiError> {
    if !PLAN_ANGLE_RANGE_DEG.contains(&deg) {
        return Err(invalid(
            "plan",
            format!(
                "angle {deg} deg in {context:.40?} is outside {}..{} deg",
                PLAN_ANGLE_RANGE_DEG.start(),
                PLAN_ANGLE_RANGE_DEG.end()
            ),
        ));
    }
    Ok(())
}

/// Checks the size of a plan (every pass counted).
pub fn check_plan_stops(stops: usize) -> Result<(), ApiError> {
    if stops > MAX_PLAN_STOPS {
        return Err(invalid(
            "plan",
            format!("has {stops} stops (passes counted); the limit is {MAX_PLAN_STOPS}"),
        ));
    }
    Ok(())
}

/// Checks the number of set points.
pub fn check_set_points(count: usize) -> Result<(), ApiError> {
    if count > MAX_SET_POINTS {
        return Err(invalid(
            "set_points_c",
            format!("has {count} set points; the limit is {MAX_SET_POINTS}"),
        ));
    }
    Ok(())
}

/// Text journalled by an older version beyond today's limit, cut to it with a note.
fn trimmed(text: &mut String, max: usize) {
    let chars = text.chars().count();
    if chars > max {
        let keep: String = text.chars().take(max.saturating_sub(60)).collect();
        *text = format!("{keep}... [trimmed: {chars} characters in run.json]");
    }
}

/// A run's API message with every client-given text within today's limits (a run journalled
/// by an older version may hold more: it is trimmed here, with a note, and stays whole in its
/// run.json).
pub fn trim_run(run: &mut pb::Run) {
    trimmed(&mut run.unit_serial, MAX_UNIT_SERIAL_CHARS);
    trimmed(&mut run.operator, MAX_OPERATOR_CHARS);
    trimmed(&mut run.notes, MAX_NOTE_CHARS);
    trimmed(&mut run.plan, MAX_PLAN_TEXT_CHARS);
    trimmed(&mut run.last_fault, MAX_NOTE_CHARS);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_limits_name_the_field_and_the_limit() {
        check_text("operator", &"a".repeat(128), MAX_OPERATOR_CHARS, false).unwrap();
        let e = check_text("operator", &"a".repeat(129), MAX_OPERATOR_CHARS, false).unwrap_err();
        assert_eq!(
            e.to_string(),
            "operator: is 129 characters long; the limit is 128"
        );
        // Characters, not bytes.
        check_text("unit_serial", &"Ж".repeat(64), MAX_UNIT_SERIAL_CHARS, false).unwrap();
        let e = check_text("unit_serial", "SN\u{1b}[2J", 64, false).unwrap_err();
        assert!(e.to_string().contains("U+001B at character 3"), "{e}");
        check_text("notes", "line 1\nline 2\ttab", MAX_NOTE_CHARS, true).unwrap();
        assert!(check_text("notes", "bell\u{7}", MAX_NOTE_CHARS, true).is_err());
        assert!(check_text("unit_serial", "a\nb", 64, false).is_err());
    }

    #[test]
    fn old_over_long_text_is_trimmed_with_a_note() {
        let mut run = pb::Run {
            notes: "n".repeat(1_000_000),
            unit_serial: "S".repeat(70),
            ..Default::default()
        };
        trim_run(&mut run);
        assert!(run.notes.chars().count() <= MAX_NOTE_CHARS);
        assert!(run
            .notes
            .ends_with("[trimmed: 1000000 characters in run.json]"));
        assert!(run.unit_serial.contains("[trimmed: 70 characters"));
    }
}
