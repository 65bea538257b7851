//! Reading a trical DCC back for a comparison: the 12 coefficients of its first measurement
//! result (the block at the reference temperature), each with its expanded uncertainty, coverage
//! factor and shareable contributions (`trical_sharedContribution`, see [`crate::compared`]),
//! converted from D-SI back to the solver's units (V, V/g with the DCC's own local gravity).
//!
//! Only what [`crate::dcc_xml`] writes is understood; a file without the 12 coefficients is an
//! error that says which are missing.

use quick_xml::events::Event;
use quick_xml::Reader;
use trical_solver::comparison::ComparedValue;
use trical_solver::model::COEFFICIENT_NAMES;

use crate::compared::ComparedCoefficient;
use crate::dcc::SHARED_CONTRIBUTION_REF;

/// What a DCC says of its result for a comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct DccComparison {
    /// The certificate's unique identifier.
    pub certificate_id: String,
    /// The local gravity the coefficients were stated with, m/s^2.
    pub g_mps2: f64,
    /// The 12 coefficients, in the solver's order and units.
    pub coefficients: Vec<ComparedCoefficient>,
}

/// One coefficient while it is read, in SI.
#[derive(Debug, Default, Clone)]
struct Partial {
    value: Option<f64>,
    expanded: Option<f64>,
    k: Option<f64>,
    contributions: Vec<(String, f64)>,
}

/// The coefficients of a trical DCC (module doc); an error names the file's problem.
pub fn compared_from_dcc(xml: &str) -> Result<DccComparison, String> {
    let mut reader = Reader::from_str(xml);
    // The open elements: (local name, refType).
    let mut stack: Vec<(String, String)> = Vec::new();
    let mut text = String::new();
    let mut certificate_id = String::new();
    let mut g_mps2 = None;
    let mut results_done = 0;
    let mut partial: Vec<Partial> = vec![Partial::default(); COEFFICIENT_NAMES.len()];
    // The si:real being read: label, value, unit; the shared contribution's source name.
    let (mut label, mut value, mut unit) = (String::new(), None::<f64>, String::new());
    let mut source = String::new();
    let number = |t: &str, what: &str| -> Result<f64, String> {
        t.trim()
            .parse::<f64>()
            .map_err(|e| format!("{what} {t:?} is not a number: {e}"))
    };
    loop {
        let event = reader
            .read_event()
            .map_err(|e| format!("not XML at byte {}: {e}", reader.buffer_position()))?;
        match event {
            Event::Start(e) => {
                let name = String::from_utf8_lossy(e.local_name().as_ref()).to_string();
                let ref_type = e
                    .attributes()
                    .flatten()
                    .find(|a| a.key.local_name().as_ref() == b"refType")
                    .map(|a| String::from_utf8_lossy(&a.value).to_string())
                    .unwrap_or_default();
                if name == "real" {
                    (label, value, unit) = (String::new(), None, String::new());
                }
                stack.push((name, ref_type));
                text.clear();
            }
            Event::Text(t) => {
                text.push_str(&t.unescape().map_err(|e| format!("bad text: {e}"))?);
            }
            Event::End(_) => {
                let Some((name, _)) = stack.pop() else {
                    return Err("an end tag without a start".into());
                };
                let parent = |n: &str| stack.iter().any(|(s, _)| s == n);
                let shared = stack
                    .iter()
                    .any(|(s, r)| s == "quantity" && r == SHARED_CONTRIBUTION_REF);
                let coefficient = stack.iter().find_map(|(s, r)| {
                    (s == "result")
                        .then(|| r.strip_prefix("trical_"))
                        .flatten()
                        .and_then(|n| COEFFICIENT_NAMES.iter().position(|c| *c == n))
                });
                let first = results_done == 0;
                match name.as_str() {
                    "uniqueIdentifier" if parent("coreData") => certificate_id = text.trim().into(),
                    "measurementResult" => results_done += 1,
                    "label" if parent("real") => label = text.trim().into(),
                    "value" if parent("real") && !parent("covarianceMatrix") => {
                        value = Some(number(&text, "a value")?)
                    }
                    "unit" if parent("real") => unit = text.trim().into(),
                    "content" if shared && parent("name") => source = text.trim().into(),
                    "uncertainty" if first && parent("expandedUnc") => {
                        if let Some(i) = coefficient.filter(|_| !shared) {
                            partial[i].expanded = Some(number(&text, "an uncertainty")?);
                        }
                    }
                    "coverageFactor" if first && parent("expandedUnc") => {
                        if let Some(i) = coefficient.filter(|_| !shared) {
                            partial[i].k = Some(number(&text, "a coverage factor")?);
                        }
                    }
                    "real" if first => {
                        if label == "g" && unit == "\\metre\\second\\tothe{-2}" && g_mps2.is_none()
                        {
                            g_mps2 = value;
                        }
                        if let (Some(i), Some(v)) = (coefficient, value) {
                            if shared {
                                partial[i].contributions.push((source.clone(), v));
                            } else if partial[i].value.is_none() {
                                partial[i].value = Some(v);
                            }
                        }
                    }
                    _ => {}
                }
                text.clear();
            }
            Event::Eof => break,
            _ => {}
        }
    }
    let g = g_mps2.ok_or("no local gravity (an influence condition with g in m/s^2)")?;
    let missing: Vec<&str> = COEFFICIENT_NAMES
        .iter()
        .zip(&partial)
        .filter(|(_, p)| p.value.is_none() || p.expanded.is_none() || p.k.is_none())
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "no value with an expanded uncertainty and coverage factor for {} (a trical DCC of \
             a result with an uncertainty budget has all 12)",
            missing.join(", ")
        ));
    }
    let coefficients = COEFFICIENT_NAMES
        .iter()
        .zip(partial)
        .enumerate()
        .map(|(i, (name, p))| {
            // D-SI states K per m/s^2: back to V/g with the DCC's own g.
            let (unit, scale) = if i < 3 { ("V", 1.0) } else { ("V/g", g) };
            ComparedCoefficient {
                name: name.to_string(),
                unit: unit.to_string(),
                value: ComparedValue {
                    value: p.value.unwrap_or_default() * scale,
                    expanded_uncertainty: p.expanded.unwrap_or_default() * scale,
                    coverage_factor: p.k.unwrap_or_default(),
                    contributions: p
                        .contributions
                        .into_iter()
                        .map(|(s, u)| (s, u * scale))
                        .collect(),
                },
            }
        })
        .collect();
    Ok(DccComparison {
        certificate_id,
        g_mps2: g,
        coefficients,
    })
}
