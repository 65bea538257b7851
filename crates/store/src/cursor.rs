//! [`Cursor`]: the position after the last run of a page, as an opaque page token.

use crate::StoreError;

/// Where a page of runs ended: the sort key (`created_utc`, `id`) of its last run. Pages are
/// keyset-paged, so a run started while a client pages through the list never shifts a page.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cursor {
    /// The last run's creation time.
    pub created_utc: String,
    /// The last run's id.
    pub id: String,
}

/// Prefix of every token, so a token from another source is refused rather than misread.
const TOKEN_VERSION: &str = "r1";

impl Cursor {
    /// The opaque token a client sends back (lowercase hex of a versioned key).
    pub fn to_token(&self) -> String {
        let text = format!("{TOKEN_VERSION}\n{}\n{}", self.created_utc, self.id);
        text.bytes().map(|b| format!("{b:02x}")).collect()
    }

    /// Reads a token given out by [`Cursor::to_token`].
    pub fn from_token(token: &str) -> Result<Cursor, StoreError> {
        let bad =
            || StoreError::BadCursor(format!("{token:.40?} is not a token this server gave out"));
        if token.len() % 2 != 0 || token.len() > 1024 {
            return Err(bad());
        }
        let bytes = (0..token.len())
            .step_by(2)
            .map(|i| {
                u8::from_str_radix(token.get(i..i + 2).ok_or_else(bad)?, 16).map_err(|_| bad())
            })
            .collect::<Result<Vec<u8>, _>>()?;
        let text = String::from_utf8(bytes).map_err(|_| bad())?;
        let mut parts = text.splitn(3, '\n');
        match (parts.next(), parts.next(), parts.next()) {
            (Some(TOKEN_VERSION), Some(created_utc), Some(id)) if !id.is_empty() => Ok(Cursor {
                created_utc: created_utc.to_string(),
                id: id.to_string(),
            }),
            _ => Err(bad()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_round_trip_and_strangers_are_refused() {
        let cursor = Cursor {
            created_utc: "2026-12-15T10:00:00.123Z".to_string(),
            id: "20261215T100000Z-SN1".to_string(),
        };
        assert_eq!(Cursor::from_token(&cursor.to_token()).unwrap(), cursor);
        for bad in ["", "zz", "abc", "7231", "deadbeef", &"00".repeat(600)] {
            assert!(Cursor::from_token(bad).is_err(), "{bad:?}");
        }
    }
}
