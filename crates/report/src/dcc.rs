//! The Digital Calibration Certificate: the certificate as DCC 3.3.0 XML (PTB,
//! `https://ptb.de/dcc`), with its quantities in D-SI 2.2.1 (`https://ptb.de/si`).
//!
//! The document follows the schema's order element by element (see
//! `tests/schemas/dcc/v3.3.0/dcc.xsd`): `administrativeData` (the software, the core data
//! with the certificate's unique id and its dates, the item, the laboratory, the responsible
//! persons, the customer, the statements: the conformity statement with its decision rule,
//! the item-only statement, traceability, and DRAFT while unapproved) and `measurementResults`
//! (the method, the software, the bench's instruments, the influence conditions, and the
//! results).
//!
//! Units are SI in the D-SI notation. The block's coefficients are solved in volts per local
//! g (V/g, V/g^2); the DCC states them per m/s^2 by dividing by the solution's local g,
//! `K [V s^2 m^-1] = K [V/g] / g [m s^-2]`, and states that g as an influence condition, so the
//! V/g values are `value * g`. Every coefficient carries its expanded uncertainty with its own
//! coverage factor and probability (the GUM budget's), and the result `covariance` holds all
//! coefficients as one `si:list` with the full combined covariance as an ellipsoidal coverage
//! region (coverage factor `sqrt(chi2_n(p))` for `n` coefficients).
//!
//! Written with `quick-xml`'s event writer: every text and attribute is escaped by it.

use std::io::Cursor;

use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, BytesText, Event};
use quick_xml::Writer;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;
use trical_solver::uncertainty::CoverageMethod;

use crate::admin::{DECISION_RULE, ITEM_ONLY_STATEMENT, TRACEABILITY_STATEMENT};
use crate::certificate::{Certificate, ThermalSection};

/// File name of the DCC written by [`crate::write_certificate`].
pub const DCC_FILE: &str = "dcc.xml";

/// The DCC schema version written.
pub const DCC_SCHEMA_VERSION: &str = "3.3.0";

/// Why a DCC could not be written.
#[derive(Debug, thiserror::Error)]
pub enum DccError {
    /// The XML writer failed (it writes to memory, so this is a bug, not an I/O fault).
    #[error("cannot write the DCC XML: {0}")]
    Xml(String),
}

/// One coefficient's SI unit as exponents of volt, second and metre.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SiUnit {
    volt: i32,
    second: i32,
    metre: i32,
}

impl SiUnit {
    /// V (an offset).
    const VOLT: SiUnit = SiUnit {
        volt: 1,
        second: 0,
        metre: 0,
    };
    /// V/(m s^-2) = V s^2 m^-1 (a scale factor or cross term).
    const PER_ACCELERATION: SiUnit = SiUnit {
        volt: 1,
        second: 2,
        metre: -1,
    };
    /// V/(m s^-2)^2 = V s^4 m^-2 (a second-order term).
    const PER_ACCELERATION2: SiUnit = SiUnit {
        volt: 1,
        second: 4,
        metre: -2,
    };

    fn times(self, other: SiUnit) -> SiUnit {
        SiUnit {
            volt: self.volt + other.volt,
            second: self.second + other.second,
            metre: self.metre + other.metre,
        }
    }

    /// The D-SI unit text, e.g. `\volt\second\tothe{2}\metre\tothe{-1}`; `\one` when
    /// dimensionless.
    fn dsi(self, per_kelvin: i32) -> String {
        let mut out = String::new();
        for (name, e) in [
            ("volt", self.volt),
            ("second", self.second),
            ("metre", self.metre),
            ("kelvin", -per_kelvin),
        ] {
            match e {
                0 => {}
                1 => out.push_str(&format!("\\{name}")),
                e => out.push_str(&format!("\\{name}\\tothe{{{e}}}")),
            }
        }
        if out.is_empty() {
            out.push_str("\\one");
        }
        out
    }
}

/// One parameter of a solution in SI units, with its uncertainty.
#[derive(Debug, Clone)]
struct SiParameter {
    name: String,
    unit: SiUnit,
    /// Factor from the solver's unit (V, V/g, V/g^2) to SI.
    to_si: f64,
    value: f64,
    /// Expanded uncertainty, coverage factor, coverage probability (SI), and the
    /// distribution the coverage factor came from.
    expanded: Option<(f64, f64, f64, &'static str)>,
}

/// The parameters of `report` in SI: the 12 coefficients, then any second-order terms.
fn si_parameters(report: &SolutionReport) -> Vec<SiParameter> {
    let g = report.g_mps2;
    let c = &report.coefficients;
    let mut values: Vec<(String, SiUnit, f64, f64)> = Vec::new();
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let (unit, to_si, value) = if i < 3 {
            (SiUnit::VOLT, 1.0, c.u0_v[i])
        } else {
            let k = i - 3;
            (SiUnit::PER_ACCELERATION, 1.0 / g, c.k_v_per_g[k / 3][k % 3])
        };
        values.push((name.to_string(), unit, to_si, value));
    }
    if let Some(q) = &c.second_order_v_per_g2 {
        let names = trical_solver::second_order::term_names();
        for (i, name) in names.into_iter().enumerate() {
            values.push((
                name,
                SiUnit::PER_ACCELERATION2,
                1.0 / (g * g),
                q[i / 6][i % 6],
            ));
        }
    }
    let budget = report.uncertainty.as_ref();
    values
        .into_iter()
        .enumerate()
        .map(|(i, (name, unit, to_si, value))| {
            let expanded = budget.and_then(|u| {
                let b = u.budget.get(i)?;
                let distribution = match b.coverage_method {
                    CoverageMethod::StudentT => "Student's t at the effective degrees of freedom",
                    CoverageMethod::Convolution => {
                        "convolution of the budget's rectangular and normal contributions"
                    }
                };
                Some((
                    b.expanded_uncertainty * to_si,
                    b.coverage_factor,
                    u.coverage_probability,
                    distribution,
                ))
            });
            SiParameter {
                name,
                unit,
                to_si,
                value: value * to_si,
                expanded,
            }
        })
        .collect()
}

/// A number as D-SI's `decimalType` (shortest round-trip text in exponent form; `NaN` for a
/// value that is not finite, which the type allows).
fn decimal(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        "NaN".to_string()
    }
}

/// A non-negative number as D-SI's `uncertaintyValueType`.
fn uncertainty(x: f64) -> String {
    if x.is_finite() && x >= 0.0 {
        format!("{x:e}")
    } else {
        "NaN".to_string()
    }
}

/// A coverage factor as D-SI's `kValueType` (a decimal of at least 1, no exponent): the
/// shortest text that reads back as the same double, so that a result read back from its DCC
/// compares exactly as it does from the database.
fn coverage_factor(k: f64) -> String {
    if k.is_finite() && k >= 1.0 {
        format!("{k}")
    } else {
        "NaN".to_string()
    }
}

/// A probability as D-SI's `probabilityValueType`.
fn probability(p: f64) -> String {
    if (0.0..1.0).contains(&p) {
        let text = format!("{p:.6}");
        text.trim_end_matches('0').to_string()
    } else if p == 1.0 {
        "1".to_string()
    } else {
        "NaN".to_string()
    }
}

/// The day of an RFC 3339 time, or the text itself when it is a date already.
fn day(text: &str) -> &str {
    text.get(..10).unwrap_or(text)
}

/// The XML under construction.
struct Doc {
    w: Writer<Cursor<Vec<u8>>>,
}

type Res = Result<(), DccError>;

fn xml_error(e: impl std::fmt::Display) -> DccError {
    DccError::Xml(e.to_string())
}

impl Doc {
    fn event(&mut self, event: Event<'_>) -> Res {
        self.w.write_event(event).map_err(xml_error)
    }

    /// `<name attrs..>` then `inner`, then `</name>`.
    fn el_with(
        &mut self,
        name: &str,
        attrs: &[(&str, &str)],
        inner: impl FnOnce(&mut Doc) -> Res,
    ) -> Res {
        let mut start = BytesStart::new(name);
        for attr in attrs {
            start.push_attribute(*attr);
        }
        self.event(Event::Start(start))?;
        inner(self)?;
        self.event(Event::End(BytesEnd::new(name)))
    }

    fn el(&mut self, name: &str, inner: impl FnOnce(&mut Doc) -> Res) -> Res {
        self.el_with(name, &[], inner)
    }

    /// `<name>text</name>`.
    fn leaf(&mut self, name: &str, text: &str) -> Res {
        self.event(Event::Start(BytesStart::new(name)))?;
        self.event(Event::Text(BytesText::new(text)))?;
        self.event(Event::End(BytesEnd::new(name)))
    }

    /// A `dcc:textType` element: `<name><dcc:content lang="en">text</dcc:content></name>`.
    fn text(&mut self, name: &str, text: &str) -> Res {
        self.el(name, |d| {
            d.el_with("dcc:content", &[("lang", "en")], |d| {
                d.event(Event::Text(BytesText::new(text)))
            })
        })
    }

    /// A `dcc:richContentType` element with one paragraph of text.
    fn rich(&mut self, name: &str, text: &str) -> Res {
        self.text(name, text)
    }
}

/// The certificate as DCC 3.3.0 XML, UTF-8 text.
pub fn dcc_xml(cert: &Certificate) -> Result<String, DccError> {
    let mut doc = Doc {
        w: Writer::new_with_indent(Cursor::new(Vec::new()), b' ', 1),
    };
    doc.event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)))?;
    doc.el_with(
        "dcc:digitalCalibrationCertificate",
        &[
            ("xmlns:dcc", "https://ptb.de/dcc"),
            ("xmlns:si", "https://ptb.de/si"),
            ("xmlns:xsi", "http://www.w3.org/2001/XMLSchema-instance"),
            (
                "xsi:schemaLocation",
                "https://ptb.de/dcc https://ptb.de/dcc/v3.3.0/dcc.xsd",
            ),
            ("schemaVersion", DCC_SCHEMA_VERSION),
        ],
        |d| {
            administrative_data(d, cert)?;
            measurement_results(d, cert)
        },
    )?;
    let bytes = doc.w.into_inner().into_inner();
    let mut text = String::from_utf8(bytes).map_err(xml_error)?;
    text.push('\n');
    Ok(text)
}

fn administrative_data(d: &mut Doc, cert: &Certificate) -> Res {
    let admin = &cert.admin;
    d.el("dcc:administrativeData", |d| {
        d.el("dcc:dccSoftware", |d| software(d, cert))?;
        d.el("dcc:refTypeDefinitions", |d| {
            d.el("dcc:refTypeDefinition", |d| {
                d.text("dcc:name", "trical coefficient names")?;
                d.rich(
                    "dcc:description",
                    "refType trical_<name> names a parameter of the accelerometer block's \
                     model: U0x..U0z (offsets), Kij (scale factors and cross terms: channel i, \
                     acceleration axis j), Qi.jk (second-order terms: channel i, product of \
                     axes j and k), in the block's frame of method.md section 1. A \
                     coefficient's further quantities of refType trical_sharedContribution \
                     state the contributions of its budget that another result could share: \
                     the source by name (its kind, the instrument's role, identity and \
                     calibration certificate, or the bench for the stand's own errors) and its \
                     standard uncertainty; a comparison of two results (the En number) removes \
                     the sources both name.",
                )?;
                d.leaf("dcc:namespace", "trical")?;
                d.leaf("dcc:link", "urn:trical:method")
            })
        })?;
        d.el("dcc:coreData", |d| {
            let country = country_code(&admin.laboratory.country_code);
            d.leaf("dcc:countryCodeISO3166_1", &country)?;
            d.leaf("dcc:usedLangCodeISO639_1", "en")?;
            d.leaf("dcc:mandatoryLangCodeISO639_1", "en")?;
            d.leaf("dcc:uniqueIdentifier", &cert.certificate_id())?;
            d.el("dcc:identifications", |d| {
                identification(d, "calibrationLaboratory", &cert.run_id, "Run id")?;
                if let Some(order) = admin
                    .customer
                    .as_ref()
                    .map(|c| c.order_reference.as_str())
                    .filter(|o| !o.is_empty())
                {
                    identification(d, "customer", order, "Order reference")?;
                }
                Ok(())
            })?;
            if let Some(receipt) = &admin.receipt_date {
                d.leaf("dcc:receiptDate", day(receipt))?;
            }
            let (begin, end) = cert.performance_dates();
            d.leaf("dcc:beginPerformanceDate", &begin)?;
            d.leaf("dcc:endPerformanceDate", &end)?;
            d.leaf("dcc:performanceLocation", "laboratory")?;
            if let Some(issued) = cert.issue_date() {
                d.leaf("dcc:issueDate", &issued)?;
            }
            if let Some(replaced) = &admin.replaces {
                d.el("dcc:reportAmendedSubstituted", |d| {
                    d.leaf("dcc:typeOfChange", "substituted")?;
                    d.leaf("dcc:replacedUniqueIdentifier", replaced)
                })?;
            }
            Ok(())
        })?;
        d.el("dcc:items", |d| {
            d.el("dcc:item", |d| {
                d.text("dcc:name", "Triaxial block of navigation accelerometers")?;
                if !admin.item.condition.is_empty() {
                    d.rich(
                        "dcc:description",
                        &format!("Condition: {}", admin.item.condition),
                    )?;
                }
                if !admin.item.manufacturer.is_empty() {
                    d.el("dcc:manufacturer", |d| {
                        d.text("dcc:name", &admin.item.manufacturer)
                    })?;
                }
                if !admin.item.model.is_empty() {
                    d.leaf("dcc:model", &admin.item.model)?;
                }
                d.el("dcc:identifications", |d| {
                    identification(d, "manufacturer", &cert.unit_serial, "Serial number")
                })
            })
        })?;
        d.el("dcc:calibrationLaboratory", |d| {
            if let Some(id) = admin
                .laboratory
                .accreditation_id
                .as_deref()
                .filter(|s| !s.is_empty())
            {
                d.leaf("dcc:calibrationLaboratoryCode", id)?;
            }
            laboratory_contact(d, cert)
        })?;
        d.el("dcc:respPersons", |d| {
            d.el("dcc:respPerson", |d| {
                d.el("dcc:person", |d| {
                    d.text("dcc:name", &non_empty(&cert.operator))
                })?;
                d.leaf("dcc:role", "Operator: performed the calibration")
            })?;
            if let Some(approval) = &admin.approval {
                d.el("dcc:respPerson", |d| {
                    d.el("dcc:person", |d| {
                        d.text("dcc:name", &non_empty(&approval.by))
                    })?;
                    d.rich(
                        "dcc:description",
                        &format!("Approved the certificate at {}", approval.at_utc),
                    )?;
                    d.leaf("dcc:role", "Approved the certificate")?;
                    d.leaf("dcc:mainSigner", "true")
                })?;
            }
            Ok(())
        })?;
        d.el("dcc:customer", |d| customer(d, cert))?;
        d.el("dcc:statements", |d| statements(d, cert))
    })
}

fn software(d: &mut Doc, cert: &Certificate) -> Res {
    d.el("dcc:software", |d| {
        d.text("dcc:name", "trical-report")?;
        d.leaf("dcc:release", env!("CARGO_PKG_VERSION"))?;
        d.leaf("dcc:type", "application")?;
        d.rich("dcc:description", "Wrote this DCC and the certificate.")
    })?;
    if !cert.daemon_version.is_empty() {
        d.el("dcc:software", |d| {
            d.text("dcc:name", "tricald")?;
            d.leaf("dcc:release", &cert.daemon_version)?;
            d.leaf("dcc:type", "application")?;
            d.rich(
                "dcc:description",
                "Ran the test and solved the coefficients.",
            )
        })?;
    }
    Ok(())
}

fn identification(d: &mut Doc, issuer: &str, value: &str, name: &str) -> Res {
    d.el("dcc:identification", |d| {
        d.leaf("dcc:issuer", issuer)?;
        d.leaf("dcc:value", &non_empty(value))?;
        d.text("dcc:name", name)
    })
}

/// The text, or `not stated` (the schema refuses empty strings).
fn non_empty(text: &str) -> String {
    if text.trim().is_empty() {
        "not stated".to_string()
    } else {
        text.to_string()
    }
}

/// A configured ISO 3166-1 code, else `ZZ` (the code for "unknown").
fn country_code(code: &str) -> String {
    let code = code.trim().to_ascii_uppercase();
    if code.len() == 2 && code.bytes().all(|b| b.is_ascii_uppercase()) {
        code
    } else {
        "ZZ".to_string()
    }
}

fn laboratory_contact(d: &mut Doc, cert: &Certificate) -> Res {
    let lab = &cert.admin.laboratory;
    d.el("dcc:contact", |d| {
        d.text(
            "dcc:name",
            if lab.name.is_empty() {
                "Laboratory not configured ([lab] section of tricald's configuration)"
            } else {
                &lab.name
            },
        )?;
        if !lab.email.is_empty() {
            d.leaf("dcc:eMail", &lab.email)?;
        }
        d.el("dcc:location", |d| {
            let mut any = false;
            for (name, value) in [
                ("dcc:city", &lab.city),
                ("dcc:postCode", &lab.post_code),
                ("dcc:street", &lab.street),
            ] {
                if !value.is_empty() {
                    d.leaf(name, value)?;
                    any = true;
                }
            }
            d.leaf("dcc:countryCode", &country_code(&lab.country_code))?;
            if !lab.performed_at.is_empty() {
                d.rich(
                    "dcc:further",
                    &format!("Performed at: {}", lab.performed_at),
                )?;
            } else if !any {
                d.rich("dcc:further", "Address not configured")?;
            }
            Ok(())
        })
    })
}

fn customer(d: &mut Doc, cert: &Certificate) -> Res {
    match &cert.admin.customer {
        Some(c) => {
            d.text("dcc:name", &non_empty(&c.name))?;
            d.el("dcc:location", |d| {
                d.rich("dcc:further", &non_empty(&c.address))
            })
        }
        None => {
            d.text("dcc:name", "In-house calibration: the laboratory itself")?;
            d.el("dcc:location", |d| {
                d.leaf(
                    "dcc:countryCode",
                    &country_code(&cert.admin.laboratory.country_code),
                )
            })
        }
    }
}

fn statements(d: &mut Doc, cert: &Certificate) -> Res {
    let check = &cert.report.gravity_check;
    d.el("dcc:statement", |d| {
        d.text("dcc:name", "Conformity: gravity check")?;
        d.rich(
            "dcc:description",
            &format!(
                "Worst |g_p - g| over the {} attitudes of the test: {:e} g; admissible band \
                 +-{:e} g.{}",
                check.attitudes.len(),
                check.worst_deviation_g,
                check.g_admissible_g,
                if cert.thermal.is_some() {
                    " A temperature calibration passes only when the check passed at every \
                     set point."
                } else {
                    ""
                }
            ),
        )?;
        d.leaf("dcc:convention", "simple acceptance")?;
        d.leaf("dcc:norm", "ILAC-G8:09/2019")?;
        d.rich("dcc:declaration", DECISION_RULE)?;
        d.leaf(
            "dcc:conformity",
            if cert.passed() { "pass" } else { "fail" },
        )
    })?;
    d.el("dcc:statement", |d| {
        d.text("dcc:name", "Scope of the results")?;
        d.rich("dcc:declaration", ITEM_ONLY_STATEMENT)
    })?;
    d.el("dcc:statement", |d| {
        d.text("dcc:name", "Metrological traceability")?;
        d.leaf("dcc:traceable", "true")?;
        d.rich(
            "dcc:declaration",
            &format!("{TRACEABILITY_STATEMENT} Local g: {}.", cert.site),
        )
    })?;
    d.el("dcc:statement", |d| {
        d.text("dcc:name", "Measurement uncertainty")?;
        d.leaf("dcc:norm", "JCGM 100:2008")?;
        d.rich(
            "dcc:declaration",
            "The expanded uncertainty U = k u_c of each result is its combined standard \
             uncertainty u_c (GUM, JCGM 100:2008: type A from the readings, type B from the \
             bench's tolerances) times the coverage factor k stated with it, for the coverage \
             probability stated with it.",
        )
    })?;
    if cert.is_draft() {
        d.el("dcc:statement", |d| {
            d.text("dcc:name", "DRAFT")?;
            d.rich(
                "dcc:declaration",
                "DRAFT: this certificate is not approved and is not issued.",
            )?;
            d.leaf("dcc:valid", "false")
        })?;
    }
    for t in cert.overdue_instruments() {
        d.el("dcc:statement", |d| {
            d.text(
                "dcc:name",
                "Warning: instrument past its calibration due date",
            )?;
            d.rich(
                "dcc:declaration",
                &format!(
                    "The {} ({}) was due for calibration on {}, before the calibration was \
                     performed.",
                    t.role, t.identity, t.due_date
                ),
            )
        })?;
    }
    for deviation in &cert.admin.deviations {
        d.el("dcc:statement", |d| {
            d.text("dcc:name", "Deviation from the method")?;
            d.rich("dcc:declaration", deviation)
        })?;
    }
    Ok(())
}

fn measurement_results(d: &mut Doc, cert: &Certificate) -> Res {
    d.el("dcc:measurementResults", |d| {
        d.el("dcc:measurementResult", |d| {
            let report = &cert.report;
            d.text(
                "dcc:name",
                if cert.thermal.is_some() {
                    "Model coefficients of the block at the reference temperature"
                } else {
                    "Model coefficients of the block"
                },
            )?;
            used_methods(d, cert)?;
            d.el("dcc:measuringEquipments", |d| equipment(d, cert))?;
            d.el("dcc:influenceConditions", |d| {
                influence_conditions(d, cert, report, cert.block_temperature_c())
            })?;
            d.el("dcc:results", |d| {
                results(d, report, &cert.compared_coefficients())
            })
        })?;
        if let Some(section) = &cert.thermal {
            thermal_results(d, cert, section)?;
        }
        Ok(())
    })
}

fn used_methods(d: &mut Doc, cert: &Certificate) -> Res {
    d.el("dcc:usedMethods", |d| {
        d.el("dcc:usedMethod", |d| {
            d.text(
                "dcc:name",
                "Eight-point, triple-pass test on a one-axis rotary stand (method.md)",
            )?;
            d.rich(
                "dcc:description",
                &format!(
                    "Plan {} ({} stops); estimator {}; model {}: U_i = U0_i + sum_j K_ij a_j{}, \
                     a in units of local g.",
                    cert.plan_name,
                    cert.readings.len(),
                    cert.report.solver,
                    cert.report.model,
                    if cert.report.coefficients.second_order_v_per_g2.is_some() {
                        " + sum_jk Q_i.jk a_j a_k (the second-order terms of IEEE Std 1293)"
                    } else {
                        ""
                    }
                ),
            )?;
            d.leaf("dcc:norm", "IEEE Std 1293-2018")
        })?;
        d.el("dcc:usedMethod", |d| {
            d.text("dcc:name", "Evaluation of measurement uncertainty (GUM)")?;
            d.leaf("dcc:norm", "JCGM 100:2008")
        })
    })
}

fn equipment(d: &mut Doc, cert: &Certificate) -> Res {
    let traces = &cert.admin.traceability;
    let mut roles: Vec<(String, String)> = cert
        .instruments
        .iter()
        .map(|(r, i)| (r.clone(), i.clone()))
        .collect();
    for t in traces {
        if !roles.iter().any(|(r, _)| r == &t.role) {
            roles.push((t.role.clone(), t.identity.clone()));
        }
    }
    if roles.is_empty() {
        roles.push(("bench".to_string(), "no instrument recorded".to_string()));
    }
    for (role, identity) in roles {
        let trace = traces.iter().find(|t| t.role == role);
        d.el("dcc:measuringEquipment", |d| {
            d.text("dcc:name", &role)?;
            let mut description = format!("Identity: {}.", non_empty(&identity));
            if let Some(t) = trace {
                if !t.due_date.is_empty() {
                    description.push_str(&format!(" Calibration due {}.", t.due_date));
                }
                if !t.calibrated_by.is_empty() {
                    description.push_str(&format!(" Calibrated by {}.", t.calibrated_by));
                }
            }
            d.rich("dcc:description", &description)?;
            if let Some(t) = trace.filter(|t| !t.certificate_id.is_empty()) {
                d.el("dcc:identifications", |d| {
                    identification(d, "other", &t.certificate_id, "Calibration certificate")
                })?;
            }
            Ok(())
        })?;
    }
    Ok(())
}

fn real(d: &mut Doc, label: &str, value: f64, unit: &str) -> Res {
    real_with_standard_u(d, label, value, unit, None)
}

/// An `si:real`, with its standard uncertainty (`si:standardMU`) when it has one.
fn real_with_standard_u(
    d: &mut Doc,
    label: &str,
    value: f64,
    unit: &str,
    standard_u: Option<f64>,
) -> Res {
    d.el("si:real", |d| {
        d.leaf("si:label", label)?;
        d.leaf("si:value", &decimal(value))?;
        d.leaf("si:unit", unit)?;
        if let Some(u) = standard_u {
            d.el("si:measurementUncertaintyUnivariate", |d| {
                d.el("si:standardMU", |d| {
                    d.leaf("si:valueStandardMU", &uncertainty(u))
                })
            })?;
        }
        Ok(())
    })
}

fn condition(d: &mut Doc, name: &str, description: &str, quantities: &[(&str, f64, &str)]) -> Res {
    d.el("dcc:influenceCondition", |d| {
        d.text("dcc:name", name)?;
        d.rich("dcc:description", description)?;
        d.el("dcc:data", |d| {
            for (label, value, unit) in quantities {
                d.el("dcc:quantity", |d| real(d, label, *value, unit))?;
            }
            Ok(())
        })
    })
}

fn influence_conditions(
    d: &mut Doc,
    cert: &Certificate,
    report: &SolutionReport,
    temperature: Option<(f64, f64, f64)>,
) -> Res {
    condition(
        d,
        "Local gravity",
        &format!(
            "The input acceleration of every stop; the coefficients per m s^-2 are those per g \
             divided by it. Source: {}.",
            cert.site
        ),
        &[("g", report.g_mps2, "\\metre\\second\\tothe{-2}")],
    )?;
    if let Some((min, mean, max)) = temperature {
        condition(
            d,
            "Block temperature",
            "The block's temperature over the stops: minimum, mean and maximum.",
            &[
                ("minimum", min, "\\degreecelsius"),
                ("mean", mean, "\\degreecelsius"),
                ("maximum", max, "\\degreecelsius"),
            ],
        )?;
    }
    if let Some(section) = &cert.thermal {
        let set_points: Vec<(String, f64)> = section
            .temperatures
            .iter()
            .map(|t| (format!("set point {:.1} C", t.set_point_c), t.set_point_c))
            .collect();
        let quantities: Vec<(&str, f64, &str)> = set_points
            .iter()
            .map(|(l, v)| (l.as_str(), *v, "\\degreecelsius"))
            .collect();
        condition(
            d,
            "Chamber set points",
            "The thermal chamber's set points of the temperature calibration.",
            &quantities,
        )?;
    }
    Ok(())
}

/// Each parameter as a result, then all of them with their covariance.
/// The `refType` of a coefficient's quantity that states one contribution of its budget another
/// result could share (`crate::compared`): its source by name, its standard uncertainty.
pub(crate) const SHARED_CONTRIBUTION_REF: &str = "trical_sharedContribution";

fn results(d: &mut Doc, report: &SolutionReport, compared: &[crate::ComparedCoefficient]) -> Res {
    let params = si_parameters(report);
    for p in &params {
        let shared = compared
            .iter()
            .find(|c| c.name == p.name)
            .map(|c| c.value.contributions.as_slice())
            .unwrap_or_default();
        d.el_with(
            "dcc:result",
            &[("refType", &format!("trical_{}", p.name))],
            |d| {
                d.text("dcc:name", &p.name)?;
                d.el("dcc:data", |d| {
                    d.el("dcc:quantity", |d| {
                        d.el("si:real", |d| {
                            d.leaf("si:label", &p.name)?;
                            d.leaf("si:value", &decimal(p.value))?;
                            d.leaf("si:unit", &p.unit.dsi(0))?;
                            if let Some((u, k, prob, distribution)) = p.expanded {
                                d.el("si:expandedUnc", |d| {
                                    d.leaf("si:uncertainty", &uncertainty(u))?;
                                    d.leaf("si:coverageFactor", &coverage_factor(k))?;
                                    d.leaf("si:coverageProbability", &probability(prob))?;
                                    d.leaf("si:distribution", distribution)
                                })?;
                            }
                            Ok(())
                        })
                    })?;
                    for (source, u) in shared {
                        d.el_with(
                            "dcc:quantity",
                            &[("refType", SHARED_CONTRIBUTION_REF)],
                            |d| {
                                d.text("dcc:name", source)?;
                                d.el("si:real", |d| {
                                    d.leaf("si:label", "u")?;
                                    d.leaf("si:value", &decimal(u * p.to_si))?;
                                    d.leaf("si:unit", &p.unit.dsi(0))
                                })
                            },
                        )?;
                    }
                    Ok(())
                })
            },
        )?;
    }
    let covariance = report
        .uncertainty
        .as_ref()
        .map(|u| &u.covariance)
        .filter(|c| c.len() == params.len())
        .or(report
            .covariance
            .as_ref()
            .filter(|c| c.len() == params.len()));
    if let Some(cov) = covariance {
        let p_cov = report
            .uncertainty
            .as_ref()
            .map(|u| u.coverage_probability)
            .unwrap_or(0.95);
        let n = params.len();
        let k = ChiSquared::new(n as f64)
            .map(|c| c.inverse_cdf(p_cov).sqrt())
            .unwrap_or(f64::NAN);
        d.el_with("dcc:result", &[("refType", "trical_covariance")], |d| {
            d.text("dcc:name", "Covariance of the parameters")?;
            d.rich(
                "dcc:description",
                &format!(
                    "All {n} parameters with their combined covariance (type A and B); the \
                     ellipsoidal region with coverage factor sqrt(chi2_{n}({p_cov})) covers \
                     them jointly with probability {p_cov}."
                ),
            )?;
            d.el("dcc:data", |d| {
                d.el("dcc:quantity", |d| {
                    d.el("si:list", |d| {
                        d.el("si:realList", |d| {
                            for p in &params {
                                d.el("si:real", |d| {
                                    d.leaf("si:label", &p.name)?;
                                    d.leaf("si:value", &decimal(p.value))?;
                                    d.leaf("si:unit", &p.unit.dsi(0))
                                })?;
                            }
                            d.el("si:ellipsoidalRegion", |d| {
                                d.el("si:covarianceMatrix", |d| {
                                    for (j, pj) in params.iter().enumerate() {
                                        d.el("si:column", |d| {
                                            for (i, pi) in params.iter().enumerate() {
                                                d.el("si:covariance", |d| {
                                                    let v = cov[i][j] * pi.to_si * pj.to_si;
                                                    d.leaf("si:value", &decimal(v))?;
                                                    d.leaf(
                                                        "si:unit",
                                                        &pi.unit.times(pj.unit).dsi(0),
                                                    )
                                                })?;
                                            }
                                            Ok(())
                                        })?;
                                    }
                                    Ok(())
                                })?;
                                d.leaf("si:coverageFactor", &coverage_factor(k))?;
                                d.leaf("si:coverageProbability", &probability(p_cov))?;
                                d.leaf("si:distribution", "normal")
                            })
                        })
                    })
                })
            })
        })?;
    }
    d.el_with("dcc:result", &[("refType", "trical_gravityCheck")], |d| {
        let check = &report.gravity_check;
        d.text("dcc:name", "Gravity check: worst |g_p - g| / g")?;
        d.el("dcc:data", |d| {
            d.el("dcc:quantity", |d| {
                real(d, "worst deviation", check.worst_deviation_g, "\\one")
            })?;
            d.el("dcc:quantity", |d| {
                real(d, "admissible deviation", check.g_admissible_g, "\\one")
            })
        })
    })
}

fn thermal_results(d: &mut Doc, cert: &Certificate, section: &ThermalSection) -> Res {
    for t in &section.temperatures {
        d.el("dcc:measurementResult", |d| {
            d.text(
                "dcc:name",
                &format!(
                    "Model coefficients at the set point {:.1} C (block at {:.2} C)",
                    t.set_point_c, t.temperature_c
                ),
            )?;
            d.el("dcc:influenceConditions", |d| {
                d.el("dcc:influenceCondition", |d| {
                    d.text("dcc:name", "Block temperature")?;
                    d.rich(
                        "dcc:description",
                        "The block's mean temperature over the stops of this set point, with \
                         its standard uncertainty (the readings' scatter and the sensor's \
                         resolution), which the temperature models carry.",
                    )?;
                    d.el("dcc:data", |d| {
                        d.el("dcc:quantity", |d| {
                            real_with_standard_u(
                                d,
                                "mean",
                                t.temperature_c,
                                "\\degreecelsius",
                                t.temperature_std_c,
                            )
                        })
                    })
                })?;
                condition(
                    d,
                    "Local gravity",
                    &format!("Source: {}.", cert.site),
                    &[("g", t.report.g_mps2, "\\metre\\second\\tothe{-2}")],
                )
            })?;
            d.el("dcc:results", |d| results(d, &t.report, &[]))
        })?;
    }
    let model = &section.model;
    d.el("dcc:measurementResult", |d| {
        d.text("dcc:name", "Temperature models of the coefficients")?;
        d.rich(
            "dcc:description",
            &format!(
                "Each parameter p(T) = c0 + c1 (T - T_ref) + c2 (T - T_ref)^2 ..., T_ref = {} C, \
                 valid over the calibrated range {} C to {} C only; c_n per kelvin^n, with its \
                 standard uncertainty.",
                model.reference_c, model.range_c[0], model.range_c[1]
            ),
        )?;
        d.el("dcc:results", |d| {
            let g = cert.report.g_mps2;
            for m in &model.models {
                let (unit, to_si) = if m.name.starts_with("U0") {
                    (SiUnit::VOLT, 1.0)
                } else if m.name.starts_with('Q') {
                    (SiUnit::PER_ACCELERATION2, 1.0 / (g * g))
                } else {
                    (SiUnit::PER_ACCELERATION, 1.0 / g)
                };
                d.el_with(
                    "dcc:result",
                    &[("refType", &format!("trical_{}", m.name))],
                    |d| {
                        d.text("dcc:name", &format!("{} temperature model", m.name))?;
                        d.rich("dcc:description", &m.choice)?;
                        d.el("dcc:data", |d| {
                            for (n, c) in m.terms.iter().enumerate() {
                                let std = m.terms_std.as_ref().and_then(|s| s.get(n)).copied();
                                d.el("dcc:quantity", |d| {
                                    d.el("si:real", |d| {
                                        d.leaf("si:label", &format!("c{n}"))?;
                                        d.leaf("si:value", &decimal(c * to_si))?;
                                        d.leaf("si:unit", &unit.dsi(n as i32))?;
                                        if let Some(s) = std {
                                            d.el("si:measurementUncertaintyUnivariate", |d| {
                                                d.el("si:standardMU", |d| {
                                                    d.leaf(
                                                        "si:valueStandardMU",
                                                        &uncertainty(s * to_si),
                                                    )
                                                })
                                            })?;
                                        }
                                        Ok(())
                                    })
                                })?;
                            }
                            Ok(())
                        })
                    },
                )?;
            }
            Ok(())
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_are_written_in_dsi_notation() {
        assert_eq!(SiUnit::VOLT.dsi(0), "\\volt");
        assert_eq!(
            SiUnit::PER_ACCELERATION.dsi(0),
            "\\volt\\second\\tothe{2}\\metre\\tothe{-1}"
        );
        assert_eq!(
            SiUnit::PER_ACCELERATION
                .times(SiUnit::PER_ACCELERATION)
                .dsi(0),
            "\\volt\\tothe{2}\\second\\tothe{4}\\metre\\tothe{-2}"
        );
        assert_eq!(SiUnit::VOLT.dsi(2), "\\volt\\kelvin\\tothe{-2}");
        assert_eq!(SiUnit::VOLT.dsi(1), "\\volt\\kelvin\\tothe{-1}");
    }

    #[test]
    fn numbers_follow_the_dsi_patterns() {
        assert_eq!(decimal(-2.5e-5), "-2.5e-5");
        assert_eq!(decimal(f64::INFINITY), "NaN");
        assert_eq!(uncertainty(-1.0), "NaN");
        assert_eq!(coverage_factor(2.0), "2");
        assert_eq!(coverage_factor(1.6449), "1.6449");
        assert_eq!(coverage_factor(2.0000000000000004), "2.0000000000000004");
        assert_eq!(coverage_factor(2.318_204_1), "2.3182041");
        assert_eq!(coverage_factor(0.5), "NaN");
        assert_eq!(probability(0.95), "0.95");
        assert_eq!(probability(1.0), "1");
        assert_eq!(country_code("ua"), "UA");
        assert_eq!(country_code(""), "ZZ");
    }
}
