//! Wall-clock time as RFC 3339 UTC text at second resolution (`YYYY-MM-DDTHH:MM:SSZ`, which
//! sorts as text in time order: the journal's and the index's `created_utc`), with the `time`
//! crate.

use time::format_description::well_known::Rfc3339;
use time::macros::format_description;
use time::{Date, OffsetDateTime, UtcOffset};

/// The one text form of a time in the journal, the index and the API.
const UTC_SECONDS: &[time::format_description::BorrowedFormatItem<'static>] =
    format_description!("[year]-[month]-[day]T[hour]:[minute]:[second]Z");

/// Now, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn now_utc() -> String {
    format(OffsetDateTime::now_utc())
}

/// Seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic Gregorian calendar).
pub fn format_utc(secs: u64) -> String {
    OffsetDateTime::from_unix_timestamp(secs as i64)
        .map(format)
        .unwrap_or_else(|_| "9999-12-31T23:59:59Z".to_string())
}

fn format(t: OffsetDateTime) -> String {
    t.to_offset(UtcOffset::UTC)
        .replace_nanosecond(0)
        .unwrap_or(t)
        .format(UTC_SECONDS)
        .unwrap_or_else(|_| "1970-01-01T00:00:00Z".to_string())
}

/// A time a client gives (RFC 3339 with any offset, or a date `YYYY-MM-DD` meaning its
/// midnight UTC) as `YYYY-MM-DDTHH:MM:SSZ` (fractions of a second dropped); an error says what
/// was expected.
pub fn parse_utc(text: &str) -> Result<String, String> {
    let text = text.trim();
    if let Ok(t) = OffsetDateTime::parse(text, &Rfc3339) {
        return Ok(format(t));
    }
    if let Ok(date) = Date::parse(text, format_description!("[year]-[month]-[day]")) {
        return Ok(format(date.midnight().assume_utc()));
    }
    Err(format!(
        "{text:.40?} is not a time: give RFC 3339 (2026-12-15T08:00:00Z) or a date (2026-12-15)"
    ))
}

/// Seconds from the RFC 3339 time `text` until now (negative for a time ahead of this clock);
/// none when `text` is not a time.
pub fn age_s(text: &str) -> Option<f64> {
    let then = OffsetDateTime::parse(text.trim(), &Rfc3339).ok()?;
    Some((OffsetDateTime::now_utc() - then).as_seconds_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_age_is_seconds_until_now() {
        let age = age_s(&format_utc(
            (OffsetDateTime::now_utc().unix_timestamp() - 60) as u64,
        ))
        .unwrap();
        assert!((60.0..62.0).contains(&age), "{age}");
        assert_eq!(age_s("yesterday"), None);
    }

    #[test]
    fn known_dates() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(1_796_999_999), "2026-12-11T14:39:59Z");
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(now_utc().len(), 20);
    }

    #[test]
    fn client_times_are_normalised_to_utc_seconds() {
        assert_eq!(
            parse_utc("2026-12-15T10:00:00.75+02:00").unwrap(),
            "2026-12-15T08:00:00Z"
        );
        assert_eq!(parse_utc("2026-12-15").unwrap(), "2026-12-15T00:00:00Z");
        assert_eq!(
            parse_utc(" 2026-12-15T08:00:00Z ").unwrap(),
            "2026-12-15T08:00:00Z"
        );
        for bad in ["", "yesterday", "2026-13-01", "2026-12-15 08:00"] {
            assert!(parse_utc(bad).is_err(), "{bad:?}");
        }
    }
}
