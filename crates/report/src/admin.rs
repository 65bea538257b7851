//! What a calibration certificate holds beyond the measurement: the contents ISO/IEC 17025
//! clause 7.8 asks of a report and of a calibration certificate (7.8.2.1 and 7.8.4.1).
//!
//! Everything here is filled by the caller (the daemon from its `[lab]` configuration, the
//! run's StartRun fields and its journal; the CLI from `GetRun`), so the report crate needs no
//! configuration of its own. Every field has a default, so certificates stored before these
//! existed still read, and a missing item is shown as missing on the certificate rather than
//! invented.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The clause 7.8 data of one certificate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Administration {
    /// The certificate's unique identification (7.8.2.1 d), on every page; empty: the run id.
    pub certificate_id: String,
    /// The certificate this one replaces (a result re-solved after approval), if any: the
    /// replaced certificate stays on disk and this one cites it (7.8.8).
    pub replaces: Option<String>,
    /// The laboratory and where it performed the calibration (7.8.2.1 b, c).
    pub laboratory: Laboratory,
    /// The customer (7.8.2.1 e); `None` for an in-house calibration.
    pub customer: Option<Customer>,
    /// The item calibrated beyond its serial number, and its condition (7.8.2.1 g).
    pub item: Item,
    /// Date the item was received, `YYYY-MM-DD` (7.8.2.1 h), when recorded.
    pub receipt_date: Option<String>,
    /// The approval (7.8.2.1 o); `None`: the certificate is a DRAFT. The date of issue
    /// (7.8.2.1 j) is the approval's: a draft is not issued.
    pub approval: Option<Approval>,
    /// Traceability of each instrument of the bench (7.8.4.1 c): its own calibration.
    pub traceability: Vec<InstrumentTrace>,
    /// Departures from the method (7.8.2.1 n): excluded outliers,
    /// re-measured stops, a resumed run, each in words.
    pub deviations: Vec<String>,
}

/// The laboratory that performed the calibration, as tricald's `[lab]` table writes it (one
/// type for the configuration and the certificate, so that a misspelt key fails where it is
/// written). Every field is optional; a certificate of an unconfigured laboratory says "not
/// configured".
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Laboratory {
    /// The laboratory's name.
    pub name: String,
    /// Street and number.
    pub street: String,
    /// Post code.
    pub post_code: String,
    /// City.
    pub city: String,
    /// ISO 3166-1 alpha-2 country code, two capital letters (`UA`, `DE`).
    pub country_code: String,
    /// The laboratory's e-mail.
    pub email: String,
    /// The accreditation body's id of the laboratory, when accredited.
    pub accreditation_id: Option<String>,
    /// Where calibrations are performed (a room, a bench), when not just "the laboratory".
    pub performed_at: String,
    /// Certificate ids are `<prefix>-<run id>`: letters, digits, `-` and `_`, at most 32.
    /// Default `TRICAL`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certificate_prefix: Option<String>,
    /// Each instrument's own calibration, by its role (`dmm_x`, `readout`, `chamber`, ...).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub calibrations: BTreeMap<String, InstrumentCalibration>,
    /// The units the laboratory keeps as check standards (`[lab] check_standards`): their
    /// calibrations are charted (`trical history`), and a bench whose standard went out of
    /// control names it among the deviations of its next certificates.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub check_standards: Vec<String>,
}

/// `[lab.calibrations.<role>]`: one instrument's own calibration, for traceability.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InstrumentCalibration {
    /// The id of its calibration certificate.
    pub certificate_id: String,
    /// Who calibrated it.
    pub calibrated_by: String,
    /// When the next calibration is due, `YYYY-MM-DD`.
    pub due_date: String,
}

impl Laboratory {
    /// The prefix of certificate ids.
    pub fn prefix(&self) -> &str {
        self.certificate_prefix
            .as_deref()
            .unwrap_or(DEFAULT_CERTIFICATE_PREFIX)
    }

    /// Checks every field; the error is `(dotted field, message)`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let texts = [
            ("name", &self.name),
            ("street", &self.street),
            ("post_code", &self.post_code),
            ("city", &self.city),
            ("email", &self.email),
            ("performed_at", &self.performed_at),
        ];
        for (field, value) in texts {
            if value.chars().count() > MAX_CERTIFICATE_TEXT_CHARS {
                return Err((
                    field.to_string(),
                    format!("{field} is longer than {MAX_CERTIFICATE_TEXT_CHARS} characters"),
                ));
            }
        }
        let alpha2 = self.country_code.len() == 2
            && self.country_code.bytes().all(|b| b.is_ascii_uppercase());
        if !self.country_code.is_empty() && !alpha2 {
            return Err((
                "country_code".to_string(),
                format!(
                    "country_code = \"{}\" is not an ISO 3166-1 alpha-2 code (two capital \
                     letters, e.g. \"UA\")",
                    self.country_code
                ),
            ));
        }
        if let Some(prefix) = &self.certificate_prefix {
            let ok = !prefix.is_empty()
                && prefix.len() <= 32
                && prefix
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !ok {
                return Err((
                    "certificate_prefix".to_string(),
                    format!(
                        "certificate_prefix = \"{prefix}\": use 1 to 32 letters, digits, - or _"
                    ),
                ));
            }
        }
        for (role, c) in &self.calibrations {
            if !c.due_date.is_empty() {
                parse_date(&c.due_date).map_err(|e| {
                    (
                        format!("calibrations.{role}.due_date"),
                        format!("calibrations.{role}.due_date: {e}"),
                    )
                })?;
            }
        }
        Ok(())
    }
}

/// Longest certificate text accepted from StartRun or Approve, characters.
pub const MAX_CERTIFICATE_TEXT_CHARS: usize = 256;

/// The default certificate id prefix.
pub const DEFAULT_CERTIFICATE_PREFIX: &str = "TRICAL";

/// A `YYYY-MM-DD` calendar date, checked.
pub fn parse_date(text: &str) -> Result<time::Date, String> {
    time::Date::parse(
        text.trim(),
        time::macros::format_description!("[year]-[month]-[day]"),
    )
    .map_err(|e| format!("\"{text}\" is not a YYYY-MM-DD date ({e})"))
}

/// The customer of a calibration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Customer {
    /// Name.
    pub name: String,
    /// Address, free text (one line).
    pub address: String,
    /// The customer's order reference.
    pub order_reference: String,
}

/// The item calibrated: the block of accelerometers.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Item {
    /// Manufacturer.
    pub manufacturer: String,
    /// Model or type designation.
    pub model: String,
    /// Condition on receipt, in words.
    pub condition: String,
}

/// Who approved a certificate, and when.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Approval {
    /// The approver's name.
    pub by: String,
    /// When, RFC 3339 UTC.
    pub at_utc: String,
}

/// One instrument's own calibration, for the traceability statement.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct InstrumentTrace {
    /// The instrument's role on the bench (`dmm_x`, `readout`, `chamber`, ...).
    pub role: String,
    /// Its identity as it answered (`*IDN?` reply, ...), or the configured model.
    pub identity: String,
    /// The id of its own calibration certificate; empty when not configured.
    pub certificate_id: String,
    /// Who issued that certificate.
    pub calibrated_by: String,
    /// When its calibration is due, `YYYY-MM-DD`; empty when not configured.
    pub due_date: String,
}

impl InstrumentTrace {
    /// True when the due date is before `on` (both `YYYY-MM-DD`, compared as text, which is
    /// the calendar order for that format).
    pub fn overdue_on(&self, on: &str) -> bool {
        let date = |s: &str| s.get(..10).map(str::to_string);
        match (date(&self.due_date), date(on)) {
            (Some(due), Some(on)) => due < on,
            _ => false,
        }
    }
}

/// The decision rule behind PASS and FAIL, for the certificate (7.8.6.1).
pub const DECISION_RULE: &str = "Decision rule: simple acceptance (ILAC-G8:09/2019 section 4.2.1, \
    no guard band). The calibration passes when the magnitude g_p of the acceleration computed \
    by the calibrated model from the block's own readings is within the admissible band \
    |g_p - g| <= g_adm of local gravity at every attitude of the test (method.md section 5). \
    With simple acceptance a result near the band's limit has up to a 50 % probability of \
    lying on the other side of it (the specific risk); the worst deviation and the band are \
    stated so the reader can judge the margin.";

/// The statement that the results relate only to the item calibrated (7.8.2.1 l).
pub const ITEM_ONLY_STATEMENT: &str =
    "The results relate only to the item calibrated, as received.";

/// Where local g comes from, and the traceability of the angle and voltage measurements.
pub const TRACEABILITY_STATEMENT: &str = "Traceability: voltages are measured with the listed \
    voltmeters and angles with the listed encoder readout, each calibrated as stated beside \
    it; the input acceleration is local gravity, whose value and source are stated under the \
    conditions.";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lab_is_checked_field_by_field() {
        let mut lab = Laboratory {
            country_code: "ua".to_string(),
            ..Laboratory::default()
        };
        assert_eq!(lab.validate().unwrap_err().0, "country_code");
        lab.country_code = "UA".to_string();
        lab.certificate_prefix = Some("ISL/2025".to_string());
        assert_eq!(lab.validate().unwrap_err().0, "certificate_prefix");
        lab.certificate_prefix = Some("ISL-2025".to_string());
        lab.calibrations.insert(
            "dmm_x".to_string(),
            InstrumentCalibration {
                due_date: "2026-02-30".to_string(),
                ..Default::default()
            },
        );
        let (field, message) = lab.validate().unwrap_err();
        assert_eq!(field, "calibrations.dmm_x.due_date");
        assert!(message.contains("2026-02-30"), "{message}");
        lab.calibrations.get_mut("dmm_x").unwrap().due_date = "2026-02-28".to_string();
        assert_eq!(lab.validate(), Ok(()));
        assert_eq!(lab.prefix(), "ISL-2025");
    }
}
