//! The certificate of a run as a laboratory issues it (ISO/IEC 17025 clause 7.8): the
//! laboratory from `[lab]`, the customer and item from StartRun, the approvals from the run's
//! journal, and the certificate's id.
//!
//! Invariants:
//! - a certificate is a DRAFT until an approval in `run.json` names its id;
//! - the id is `<[lab] certificate_prefix>-<run id>`, with `-R<n>` after the n-th re-solve of
//!   an approved result; the approved certificate it replaces is kept, byte for byte, under
//!   `certificates/<old id>/` in the run's directory, and the new one cites it;
//! - everything here is read from `run.json` (its config snapshot holds `[lab]` as it was
//!   when the run started), so a certificate re-rendered later says what it said then.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use trical_journal::{CertificateFacts, RunMeta};
use trical_proto::v1 as pb;
use trical_report::{
    parse_date, Administration, Approval, Customer, InstrumentTrace, Item, Laboratory,
    MAX_CERTIFICATE_TEXT_CHARS,
};

use crate::common::limits::check_text;
use crate::common::ApiError;

/// Folder, in a run's directory, of the certificates a later one replaced.
pub const REPLACED_DIR: &str = "certificates";

/// The certificate facts of a StartRun request, checked: each at most
/// [`MAX_CERTIFICATE_TEXT_CHARS`], the receipt date a real `YYYY-MM-DD` not after `today`.
pub fn facts_of(request: &pb::StartRunRequest, today: &str) -> Result<CertificateFacts, ApiError> {
    let fields = [
        ("customer", &request.customer),
        ("customer_address", &request.customer_address),
        ("order_reference", &request.order_reference),
        ("manufacturer", &request.manufacturer),
        ("item_model", &request.item_model),
        ("condition", &request.condition),
        ("receipt_date", &request.receipt_date),
    ];
    for (field, value) in fields {
        check_text(field, value, MAX_CERTIFICATE_TEXT_CHARS, false)?;
    }
    let receipt = request.receipt_date.trim();
    if !receipt.is_empty() {
        let date = parse_date(receipt).map_err(|message| ApiError::InvalidArgument {
            field: "receipt_date",
            message,
        })?;
        if let Ok(today) = parse_date(today.get(..10).unwrap_or(today)) {
            if date > today {
                return Err(ApiError::InvalidArgument {
                    field: "receipt_date",
                    message: format!("{receipt} is after today ({today})"),
                });
            }
        }
    }
    Ok(CertificateFacts {
        customer: request.customer.trim().to_string(),
        customer_address: request.customer_address.trim().to_string(),
        order_reference: request.order_reference.trim().to_string(),
        manufacturer: request.manufacturer.trim().to_string(),
        item_model: request.item_model.trim().to_string(),
        condition: request.condition.trim().to_string(),
        receipt_date: receipt.to_string(),
    })
}

/// `[lab]` as it was when the run started (from its config snapshot); the default when the
/// snapshot has none (runs made before it existed).
pub fn lab_of(meta: &RunMeta) -> Laboratory {
    meta.config
        .get("lab")
        .and_then(|lab| serde_json::from_value(lab.clone()).ok())
        .unwrap_or_default()
}

/// The bench that measured the run, as its config snapshot says (`[bench] id`), else
/// `fallback`.
pub fn bench_of(meta: &RunMeta, fallback: &str) -> String {
    meta.config["bench"]["id"]
        .as_str()
        .filter(|id| !id.is_empty())
        .unwrap_or(fallback)
        .to_string()
}

/// The id of the run's current certificate.
pub fn certificate_id(meta: &RunMeta) -> String {
    id_of(meta, meta.certificate_revision)
}

fn id_of(meta: &RunMeta, revision: u32) -> String {
    let base = format!("{}-{}", lab_of(meta).prefix(), meta.id);
    if revision == 0 {
        base
    } else {
        format!("{base}-R{revision}")
    }
}

/// The approval of the run's current certificate, when it has one.
pub fn current_approval(meta: &RunMeta) -> Option<&trical_journal::ApprovalRecord> {
    let id = certificate_id(meta);
    meta.approvals.iter().rev().find(|a| a.certificate_id == id)
}

/// Most departures listed one by one on a certificate; the rest are counted.
const MAX_LISTED_DEVIATIONS: usize = 20;

/// The departures from the method that the run's journalled events show (`events.jsonl`
/// lines): each stop measured again (after an unsettled approach or a high standard deviation,
/// or after the pass check named it out of family), each stop out of family kept with the
/// operator's reason, and each instrument fault waited out, with the stop it happened at.
pub fn deviations_in(events: &[serde_json::Value]) -> Vec<String> {
    let mut stop = String::new();
    let mut found = Vec::new();
    for event in events {
        let kind = &event["kind"];
        if let Some(s) = kind.get("StopStarted") {
            stop = format!(
                "{} pass {} position {}",
                s["mounting"].as_str().unwrap_or("?"),
                s["pass"].as_u64().unwrap_or(0),
                s["position"].as_u64().unwrap_or(0)
            );
        } else if let Some(text) = kind.get("Warning").and_then(|f| f.as_str()) {
            use crate::run::engine::{KEPT_PREFIX, REMEASURED_PREFIX};
            if let Some(what) = text.strip_prefix(REMEASURED_PREFIX) {
                found.push(format!("Stop re-measured after the pass check: {what}."));
            } else if let Some(what) = text.strip_prefix(KEPT_PREFIX) {
                found.push(format!(
                    "Stop out of family in its pass kept as measured: {what}."
                ));
            }
        } else if let Some(text) = kind.get("Fault").and_then(|f| f.as_str()) {
            let at = if stop.is_empty() {
                String::new()
            } else {
                format!(" at {stop}")
            };
            if let Some(why) = text.strip_suffix(": measuring the stop again") {
                found.push(format!("Stop re-measured{at}: {why}."));
            } else if let Some(why) = text.strip_suffix(": recorded as not settled") {
                found.push(format!("Stop recorded as NOT settled{at}: {why}."));
            } else {
                found.push(format!("Fault{at}, waited out: {text}."));
            }
        }
    }
    if found.len() > MAX_LISTED_DEVIATIONS {
        let more = found.len() - MAX_LISTED_DEVIATIONS;
        found.truncate(MAX_LISTED_DEVIATIONS);
        found.push(format!(
            "... and {more} more (the run's events.jsonl lists every one)."
        ));
    }
    found
}

/// The clause 7.8 contents of the run's current certificate; `events` are the run's
/// journalled events (for the deviations, see [`deviations_in`]).
pub fn administration(meta: &RunMeta, events: &[serde_json::Value]) -> Administration {
    let lab = lab_of(meta);
    let facts = &meta.certificate;
    let traceability = meta
        .instruments
        .iter()
        .map(|(role, identity)| {
            let c = lab.calibrations.get(role).cloned().unwrap_or_default();
            InstrumentTrace {
                role: role.clone(),
                identity: identity.clone(),
                certificate_id: c.certificate_id,
                calibrated_by: c.calibrated_by,
                due_date: c.due_date,
            }
        })
        .collect();
    let mut deviations = Vec::new();
    if meta.interrupted {
        deviations.push(
            "The run was interrupted (the daemon stopped) and resumed from its journal."
                .to_string(),
        );
    }
    deviations.extend(meta.check_standard_deviations.iter().cloned());
    deviations.extend(deviations_in(events));
    Administration {
        certificate_id: certificate_id(meta),
        replaces: (meta.certificate_revision > 0)
            .then(|| id_of(meta, meta.certificate_revision - 1)),
        laboratory: Laboratory {
            // What the certificate names: the traceability above lists the calibrations, and
            // the id carries the prefix.
            certificate_prefix: None,
            calibrations: BTreeMap::new(),
            check_standards: Vec::new(),
            ..lab.clone()
        },
        customer: (!facts.customer.is_empty()).then(|| Customer {
            name: facts.customer.clone(),
            address: facts.customer_address.clone(),
            order_reference: facts.order_reference.clone(),
        }),
        item: Item {
            manufacturer: facts.manufacturer.clone(),
            model: facts.item_model.clone(),
            condition: facts.condition.clone(),
        },
        receipt_date: (!facts.receipt_date.is_empty()).then(|| facts.receipt_date.clone()),
        approval: current_approval(meta).map(|a| Approval {
            by: a.by.clone(),
            at_utc: a.at_utc.clone(),
        }),
        traceability,
        deviations,
    }
}

/// Keeps the current certificate's files (`report.html`, `passport.txt`, `dcc.xml`) under
/// `certificates/<id>/` of the run's directory before a new certificate replaces them.
/// Returns the folder.
pub fn keep_replaced(run_dir: &Path, id: &str) -> std::io::Result<PathBuf> {
    let target = run_dir.join(REPLACED_DIR).join(id);
    std::fs::create_dir_all(&target)?;
    for name in [
        trical_report::CERTIFICATE_FILE,
        trical_report::PASSPORT_FILE,
        trical_report::DCC_FILE,
    ] {
        let from = run_dir.join(name);
        if from.exists() {
            std::fs::copy(&from, target.join(name))?;
        }
    }
    std::fs::File::open(&target)?.sync_all()?;
    Ok(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remeasured_stops_and_faults_are_deviations_at_their_stop() {
        let events = vec![
            serde_json::json!({"kind": {"StopStarted": {"mounting": "M2", "pass": 3, "position": 4}}}),
            serde_json::json!({"kind": {"Fault": "channel x scattered by 2e-4 V (limit 5e-5 V): measuring the stop again"}}),
            serde_json::json!({"kind": {"Fault": "dmm_y on /dev/ttyUSB1: no reply"}}),
            serde_json::json!({"kind": {"Recovered": "dmm_y"}}),
        ];
        assert_eq!(
            deviations_in(&events),
            [
                "Stop re-measured at M2 pass 3 position 4: channel x scattered by 2e-4 V (limit \
                 5e-5 V).",
                "Fault at M2 pass 3 position 4, waited out: dmm_y on /dev/ttyUSB1: no reply."
            ]
        );
        let pass_check = vec![
            serde_json::json!({"kind": {"Warning": "M1 pass 2 pos 5 (phi 180 deg): channel y is 63.1 of its standard errors"}}),
            serde_json::json!({"kind": {"Warning": format!("{}M1 pass 2 pos 5 (phi 180 deg) on the operator's word (done): now within its pass's family", crate::run::engine::REMEASURED_PREFIX)}}),
            serde_json::json!({"kind": {"Warning": format!("{}M2 pass 1 pos 2 (phi 45 deg), 12.0 standard errors off its pass on channel z: the fixture was checked", crate::run::engine::KEPT_PREFIX)}}),
            serde_json::json!({"kind": {"Warning": "data disk low: 90 MB free"}}),
        ];
        assert_eq!(
            deviations_in(&pass_check),
            [
                "Stop re-measured after the pass check: M1 pass 2 pos 5 (phi 180 deg) on the \
                 operator's word (done): now within its pass's family.",
                "Stop out of family in its pass kept as measured: M2 pass 1 pos 2 (phi 45 deg), \
                 12.0 standard errors off its pass on channel z: the fixture was checked."
            ],
            "the naming warning itself and other warnings are not deviations"
        );
        let many: Vec<_> = (0..25)
            .map(|i| serde_json::json!({"kind": {"Fault": format!("f{i}")}}))
            .collect();
        let listed = deviations_in(&many);
        assert_eq!(listed.len(), MAX_LISTED_DEVIATIONS + 1);
        assert!(listed.last().unwrap().starts_with("... and 5 more"));
    }

    #[test]
    fn a_receipt_date_is_a_real_day_not_in_the_future() {
        let mut request = pb::StartRunRequest {
            receipt_date: "2026-12-01".to_string(),
            customer: " Yuzhnoye ".to_string(),
            ..Default::default()
        };
        let facts = facts_of(&request, "2026-12-15T10:00:00Z").unwrap();
        assert_eq!(facts.customer, "Yuzhnoye");
        assert_eq!(facts.receipt_date, "2026-12-01");
        request.receipt_date = "2026-12-16".to_string();
        let err = facts_of(&request, "2026-12-15T10:00:00Z").unwrap_err();
        assert!(err.to_string().contains("after today"), "{err}");
        request.receipt_date = "01.12.2026".to_string();
        let err = facts_of(&request, "2026-12-15T10:00:00Z").unwrap_err();
        assert!(err.to_string().contains("receipt_date"), "{err}");
        request.receipt_date = String::new();
        request.order_reference = "x".repeat(MAX_CERTIFICATE_TEXT_CHARS + 1);
        let err = facts_of(&request, "2026-12-15T10:00:00Z").unwrap_err();
        assert!(err.to_string().contains("order_reference"), "{err}");
    }
}
