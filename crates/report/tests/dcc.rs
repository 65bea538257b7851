//! The Digital Calibration Certificate of real solutions: every `dcc.xml` written is validated
//! against the PTB's DCC 3.3.0 schema with `xmllint` (an independent validator), and its
//! values are read back with `xmllint --xpath` (an independent parser) and compared with the
//! solution's JSON (`result.json`).
//!
//! The schema and `xmllint` are found as `trical_testkit::dcc` says.

mod common;

use std::path::{Path, PathBuf};

use trical_report::{
    dcc_xml, write_certificate, Approval, Certificate, Customer, InstrumentTrace, Item, Laboratory,
    DCC_FILE,
};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::second_order::{term_names, ModelKind};
use trical_solver::{solve, SolveOptions, SolverKind, TestPlan};

use trical_testkit::dcc::{validate_dcc as validate, xpath};

fn number(path: &Path, expr: &str) -> f64 {
    let text = xpath(path, &format!("string({expr})"));
    text.parse()
        .unwrap_or_else(|e| panic!("{expr} is {text:?}, not a number: {e}"))
}

/// `//result[@refType='trical_<name>']//real/<field>`.
fn result_field(name: &str, field: &str) -> String {
    format!(
        "(//*[local-name()='measurementResult'])[1]//*[local-name()='result'][@refType='trical_{name}']\
         //*[local-name()='real']/*[local-name()='{field}'] | \
         (//*[local-name()='measurementResult'])[1]//*[local-name()='result'][@refType='trical_{name}']\
         //*[local-name()='expandedUnc']/*[local-name()='{field}']"
    )
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-12 * b.abs().max(1e-300),
        "{what}: the DCC says {a:e}, result.json {b:e}"
    );
}

/// Writes `cert`'s DCC, validates it, and compares every coefficient's value, expanded
/// uncertainty, coverage factor and probability with the solution's JSON; returns the path.
fn check(dir: &Path, name: &str, cert: &Certificate) -> PathBuf {
    let path = dir.join(format!("{name}.xml"));
    std::fs::write(&path, dcc_xml(cert).unwrap()).unwrap();
    validate(&path);
    let json = serde_json::to_value(&cert.report).unwrap();
    let g = json["g_mps2"].as_f64().unwrap();
    let budget = json["uncertainty"]["budget"]
        .as_array()
        .expect("a GUM budget");
    let mut names: Vec<String> = COEFFICIENT_NAMES.iter().map(|s| s.to_string()).collect();
    if !json["coefficients"]["second_order_v_per_g2"].is_null() {
        names.extend(term_names());
    }
    for (i, name) in names.iter().enumerate() {
        let (value, scale) = if i < 3 {
            (json["coefficients"]["u0_v"][i].as_f64().unwrap(), 1.0)
        } else if i < 12 {
            let k = i - 3;
            (
                json["coefficients"]["k_v_per_g"][k / 3][k % 3]
                    .as_f64()
                    .unwrap(),
                g,
            )
        } else {
            let q = i - 12;
            (
                json["coefficients"]["second_order_v_per_g2"][q / 6][q % 6]
                    .as_f64()
                    .unwrap(),
                g * g,
            )
        };
        let b = &budget[i];
        assert_eq!(b["name"], name.as_str());
        close(
            number(&path, &result_field(name, "value")) * scale,
            value,
            name,
        );
        close(
            number(&path, &result_field(name, "uncertainty")) * scale,
            b["expanded_uncertainty"].as_f64().unwrap(),
            &format!("U of {name}"),
        );
        let k = number(&path, &result_field(name, "coverageFactor"));
        assert!(
            k == b["coverage_factor"].as_f64().unwrap(),
            "k of {name}: {k}"
        );
        assert_eq!(
            number(&path, &result_field(name, "coverageProbability")),
            json["uncertainty"]["coverage_probability"]
                .as_f64()
                .unwrap()
        );
    }
    // The covariance: n x n, in SI, its diagonal u^2.
    let n = names.len();
    let cov = "(//*[local-name()='measurementResult'])[1]//*[local-name()='result']\
               [@refType='trical_covariance']";
    let count = number(
        &path,
        &format!("count({cov}//*[local-name()='covariance'])"),
    );
    assert_eq!(count as usize, n * n);
    for i in [0, 4, n - 1] {
        let u = budget[i]["standard_uncertainty"].as_f64().unwrap();
        let scale = if i < 3 {
            1.0
        } else if i < 12 {
            g
        } else {
            g * g
        };
        let diag = number(
            &path,
            &format!(
                "({cov}//*[local-name()='column'])[{}]/*[local-name()='covariance'][{}]\
                 /*[local-name()='value']",
                i + 1,
                i + 1
            ),
        );
        let cov_json = json["uncertainty"]["covariance"][i][i].as_f64().unwrap();
        close(
            diag * scale * scale,
            cov_json,
            &format!("covariance {i},{i}"),
        );
        assert!((cov_json.sqrt() - u).abs() <= 1e-9 * u, "u of {i}");
    }
    let conformity = xpath(
        &path,
        "string(//*[local-name()='statement']/*[local-name()='conformity'])",
    );
    assert_eq!(conformity, if cert.passed() { "pass" } else { "fail" });
    assert_eq!(
        xpath(&path, "string(//*[local-name()='uniqueIdentifier'])"),
        cert.certificate_id()
    );
    path
}

fn lab_admin(cert: &mut Certificate) {
    cert.admin.certificate_id = "KYIV-ACC-2025-0042".to_string();
    cert.admin.laboratory = Laboratory {
        name: "Inertial Sensors Laboratory".to_string(),
        street: "Peremohy Ave. 37".to_string(),
        post_code: "03056".to_string(),
        city: "Kyiv".to_string(),
        country_code: "UA".to_string(),
        email: "lab@example.org".to_string(),
        accreditation_id: Some("NAAU 2-0001".to_string()),
        performed_at: "room 114, bench 2".to_string(),
        ..Laboratory::default()
    };
    cert.admin.customer = Some(Customer {
        name: "Yuzhnoye <Design> & Co".to_string(),
        address: "Kryvorizka St. 3, Dnipro".to_string(),
        order_reference: "PO-77/25".to_string(),
    });
    cert.admin.item = Item {
        manufacturer: "Arsenal".to_string(),
        model: "BA-3".to_string(),
        condition: "no visible damage".to_string(),
    };
    cert.admin.receipt_date = Some("2025-02-27".to_string());
    cert.admin.traceability = vec![
        InstrumentTrace {
            role: "dmm_x".to_string(),
            identity: "HEWLETT-PACKARD,34401A,0,11-5-2".to_string(),
            certificate_id: "UKRCSM-V-1234".to_string(),
            calibrated_by: "Ukrmetrteststandard".to_string(),
            due_date: "2026-01-31".to_string(),
        },
        InstrumentTrace {
            role: "readout".to_string(),
            identity: "ND 287 encoder readout".to_string(),
            certificate_id: "PTB-A-9".to_string(),
            calibrated_by: "PTB".to_string(),
            due_date: "2024-12-31".to_string(),
        },
    ];
    cert.admin.deviations = vec!["M2 pass 3 re-measured after a chamber fault".to_string()];
}

#[test]
fn every_dcc_validates_and_holds_the_results_values() {
    let dir = tempfile::tempdir().unwrap();
    // The standard test, closed form and least squares; the extended, mounting-aware.
    for (name, cert) in [
        ("standard-closed-form", common::standard_closed_form()),
        ("standard-least-squares", common::standard_least_squares()),
        ("extended-mounting-aware", common::extended_mounting_aware()),
    ] {
        check(dir.path(), name, &cert);
    }

    // The second-order model: 30 parameters, 30 x 30 covariance, units per (m/s^2)^2.
    let plan = TestPlan::extended();
    let (_, readings) = trical_solver::simulate::example_test(&plan, common::SEED);
    let options = SolveOptions {
        model: ModelKind::SecondOrder,
        ..SolveOptions::default()
    };
    let solution = solve(
        SolverKind::MountingAware.estimator().as_ref(),
        &readings,
        &options,
    )
    .unwrap();
    let report = trical_solver::report::SolutionReport::new(
        &solution,
        &readings,
        trical_solver::units::STANDARD_GRAVITY_MPS2,
    )
    .unwrap();
    let cert = common::certificate(&plan, report, readings);
    let path = check(dir.path(), "second-order", &cert);
    assert_eq!(
        xpath(
            &path,
            "string(//*[local-name()='result'][@refType='trical_Qx.xx']//*[local-name()='unit'])"
        ),
        "\\volt\\second\\tothe{4}\\metre\\tothe{-2}"
    );
}

#[test]
fn an_approved_lab_certificate_carries_clause_7_8_and_replaces_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut cert = common::standard_least_squares();
    lab_admin(&mut cert);

    // A draft first.
    let draft = check(dir.path(), "draft", &cert);
    assert!(xpath(&draft, "string(//*[local-name()='issueDate'])").is_empty());
    assert_eq!(
        xpath(
            &draft,
            "string(//*[local-name()='statement'][*[local-name()='name']/*='DRAFT']\
             /*[local-name()='valid'])"
        ),
        "false"
    );

    // Approved, replacing an earlier certificate.
    cert.admin.approval = Some(Approval {
        by: "I. Petrenko".to_string(),
        at_utc: "2025-03-03T09:30:00Z".to_string(),
    });
    cert.admin.replaces = Some("KYIV-ACC-2025-0041".to_string());
    let approved = check(dir.path(), "approved", &cert);
    let text = |expr: &str| xpath(&approved, &format!("string({expr})"));
    assert_eq!(text("//*[local-name()='issueDate']"), "2025-03-03");
    assert_eq!(text("//*[local-name()='receiptDate']"), "2025-02-27");
    assert_eq!(text("//*[local-name()='countryCodeISO3166_1']"), "UA");
    assert_eq!(
        text("//*[local-name()='replacedUniqueIdentifier']"),
        "KYIV-ACC-2025-0041"
    );
    assert_eq!(
        text("//*[local-name()='calibrationLaboratoryCode']"),
        "NAAU 2-0001"
    );
    assert_eq!(
        text("//*[local-name()='customer']/*[local-name()='name']/*"),
        "Yuzhnoye <Design> & Co"
    );
    assert_eq!(
        text("//*[local-name()='respPerson'][*[local-name()='mainSigner']='true']//*[local-name()='content']"),
        "I. Petrenko"
    );
    assert_eq!(
        text("//*[local-name()='item']/*[local-name()='model']"),
        "BA-3"
    );
    assert_eq!(
        text("//*[local-name()='item']//*[local-name()='identification']/*[local-name()='value']"),
        "BA-0042"
    );
    assert_eq!(
        text("//*[local-name()='identification'][*[local-name()='issuer']='customer']/*[local-name()='value']"),
        "PO-77/25"
    );
    // The readout was due before the run (2025-03-01): a warning statement; the voltmeter was
    // not.
    let warnings = text(
        "count(//*[local-name()='statement'][contains(*[local-name()='name']/*, 'past its calibration')])",
    );
    assert_eq!(warnings, "1");
    assert_eq!(
        text("//*[local-name()='measuringEquipment'][*[local-name()='name']/*='readout']//*[local-name()='identification']/*[local-name()='value']"),
        "PTB-A-9"
    );
    assert_eq!(
        text("count(//*[local-name()='statement'][*[local-name()='name']/*='DRAFT'])"),
        "0"
    );

    // write_certificate puts the DCC beside the certificate and the passport.
    let (html_path, passport_path) = write_certificate(&dir.path().join("run"), &cert).unwrap();
    validate(&dir.path().join("run").join(DCC_FILE));
    let html = std::fs::read_to_string(html_path).unwrap();
    for needle in [
        "KYIV-ACC-2025-0042",
        "replaces certificate KYIV-ACC-2025-0041",
        "Inertial Sensors Laboratory",
        "NAAU 2-0001",
        "room 114, bench 2",
        "Yuzhnoye &lt;Design&gt; &amp; Co",
        "PO-77/25",
        "Arsenal",
        "no visible damage",
        "2025-02-27",
        "I. Petrenko at 2025-03-03T09:30:00Z",
        "2024-12-31 OVERDUE",
        "M2 pass 3 re-measured",
        "The results relate only to the item calibrated",
        "simple acceptance",
        "counter(pages)",
        "id=\"correlation\"",
    ] {
        assert!(html.contains(needle), "the certificate lacks {needle:?}");
    }
    assert!(
        !html.contains("id=\"draft\""),
        "an approved certificate is no draft"
    );
    let passport = std::fs::read_to_string(passport_path).unwrap();
    assert_eq!(
        common::kv(&passport, "Status"),
        "approved by I. Petrenko at 2025-03-03T09:30:00Z"
    );
    assert!(passport.contains("readout: certificate PTB-A-9 by PTB, due 2024-12-31 OVERDUE"));
    common::assert_widths(&passport);
}

#[test]
fn a_draft_says_so_on_every_page_and_a_temperature_run_has_its_models() {
    let cert = common::thermal_certificate(None);
    let dir = tempfile::tempdir().unwrap();
    let path = check(dir.path(), "thermal", &cert);
    let set_points = cert.thermal.as_ref().unwrap().temperatures.len();
    let models = cert.thermal.as_ref().unwrap().model.models.len();
    assert_eq!(
        number(&path, "count(//*[local-name()='measurementResult'])") as usize,
        1 + set_points + 1,
        "the main result, one per set point, the models"
    );
    let model_results = number(
        &path,
        "count((//*[local-name()='measurementResult'])[last()]//*[local-name()='result'])",
    );
    assert_eq!(model_results as usize, models);
    // Each model's c0 is the model's value at T_ref, in SI.
    let model = &cert.thermal.as_ref().unwrap().model.models[3];
    let c0 = number(
        &path,
        &format!(
            "(//*[local-name()='measurementResult'])[last()]//*[local-name()='result']\
             [@refType='trical_{}']//*[local-name()='real'][*[local-name()='label']='c0']\
             /*[local-name()='value']",
            model.name
        ),
    );
    close(c0 * cert.report.g_mps2, model.terms[0], "c0 of Kxx");
    let html = trical_report::certificate_html(&cert).unwrap();
    assert!(html.contains("id=\"draft\""));
    assert!(html.contains("@top-left { content: \"DRAFT: not approved\""));
    assert!(html.contains("Chamber set points"));
    let passport = trical_report::passport_text(&cert);
    assert_eq!(
        common::kv(&passport, "Status"),
        "DRAFT: not approved, not issued"
    );
}

/// The validation can fail: a DCC without a required element, or with a quantity that is not
/// one, is rejected by the schema (so every `validate` above checks more than well-formedness).
#[test]
fn an_invalid_dcc_is_rejected_by_the_schema() {
    let dir = tempfile::tempdir().unwrap();
    let good = dcc_xml(&common::standard_closed_form()).unwrap();
    let path = dir.path().join("good.xml");
    std::fs::write(&path, &good).unwrap();
    trical_testkit::dcc::check_dcc(&path).expect("the DCC as written validates");

    let cut = |xml: &str, open: &str, close: &str| -> String {
        let start = xml
            .find(open)
            .unwrap_or_else(|| panic!("{open} in the DCC"));
        let end = xml[start..].find(close).unwrap() + start + close.len();
        format!("{}{}", &xml[..start], &xml[end..])
    };
    let cases = [
        (
            "no administrativeData",
            cut(
                &good,
                "<dcc:administrativeData>",
                "</dcc:administrativeData>",
            ),
        ),
        (
            "no measurementResults",
            cut(
                &good,
                "<dcc:measurementResults>",
                "</dcc:measurementResults>",
            ),
        ),
        (
            "a value that is not a number",
            good.replacen("<si:value>", "<si:value>0.1 V ", 1),
        ),
        (
            "a real without its unit",
            cut(&good, "<si:unit>", "</si:unit>"),
        ),
    ];
    for (what, xml) in cases {
        assert_ne!(xml, good, "{what}: the DCC was changed");
        let bad = dir.path().join("bad.xml");
        std::fs::write(&bad, &xml).unwrap();
        let why = trical_testkit::dcc::check_dcc(&bad)
            .expect_err(&format!("a DCC with {what} is rejected"));
        assert!(why.contains("does not validate against"), "{what}: {why}");
    }
}

#[test]
fn a_dccs_coefficients_read_back_compare_as_the_results_own() {
    let dir = tempfile::tempdir().unwrap();
    // The same block on two benches sharing the X voltmeter (same identity and certificate)
    // and the encoder readout, each with its own stand.
    let mut a = common::standard_least_squares();
    lab_admin(&mut a);
    let mut b = common::extended_mounting_aware();
    lab_admin(&mut b);
    b.bench_id = "bench-b".to_string();
    let read = |name: &str, cert: &Certificate| {
        let path = check(dir.path(), name, cert);
        trical_report::compared_from_dcc(&std::fs::read_to_string(path).unwrap()).unwrap()
    };
    let (ra, rb) = (read("a", &a), read("b", &b));
    assert_eq!(ra.certificate_id, "KYIV-ACC-2025-0042");
    for (cert, back) in [(&a, &ra), (&b, &rb)] {
        let own = cert.compared_coefficients();
        assert_eq!(own.len(), 12);
        assert_eq!(back.coefficients.len(), 12);
        for (o, r) in own.iter().zip(&back.coefficients) {
            assert_eq!(
                (o.name.as_str(), o.unit.as_str()),
                (r.name.as_str(), r.unit.as_str())
            );
            let rel = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
            assert!(
                rel(r.value.value, o.value.value),
                "{}: {r:?} vs {o:?}",
                o.name
            );
            assert!(rel(
                r.value.expanded_uncertainty,
                o.value.expanded_uncertainty
            ));
            assert_eq!(r.value.coverage_factor, o.value.coverage_factor);
            assert_eq!(r.value.contributions.len(), o.value.contributions.len());
            for ((sr, ur), (so, uo)) in r.value.contributions.iter().zip(&o.value.contributions) {
                assert_eq!(sr, so);
                assert!(rel(*ur, *uo), "{}: {sr} {ur:e} vs {uo:e}", o.name);
            }
        }
    }
    // The En numbers from the files are the results' own, and the formula's from the two
    // result.json budgets (independently of trical_report::compared).
    let from_files = trical_report::compare_coefficients(&ra.coefficients, &rb.coefficients);
    let direct =
        trical_report::compare_coefficients(&a.compared_coefficients(), &b.compared_coefficients());
    let json_a = serde_json::to_value(&a.report).unwrap();
    let json_b = serde_json::to_value(&b.report).unwrap();
    for (i, (f, d)) in from_files.iter().zip(&direct).enumerate() {
        assert!(
            (f.en.en - d.en.en).abs() <= 1e-12 * d.en.en.abs().max(1.0),
            "{f:?} vs {d:?}"
        );
        assert_eq!(f.en.shared, d.en.shared);
        let shared: Vec<&str> = d.en.shared.iter().map(String::as_str).collect();
        // Channel x's coefficients (U0x, Kxx, Kxy, Kxz) see the X voltmeter; every one the angle.
        let channel_x = i == 0 || (3..6).contains(&i);
        assert_eq!(
            shared.iter().any(|s| s.starts_with("voltmeter Ux")),
            channel_x,
            "{}: {shared:?}",
            d.name
        );
        assert!(
            shared.iter().any(|s| s.starts_with("angle of each stop")),
            "{shared:?}"
        );
        assert!(
            !shared.iter().any(|s| s.contains("the stand of bench")),
            "{shared:?}"
        );
        let (ba, bb) = (
            &json_a["uncertainty"]["budget"][i],
            &json_b["uncertainty"]["budget"][i],
        );
        let u = |b: &serde_json::Value, source: &str| {
            b["contributions"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["source"] == source)
                .map_or(0.0, |c| c["standard_uncertainty"].as_f64().unwrap())
        };
        let (ka, kb) = (
            ba["coverage_factor"].as_f64().unwrap(),
            bb["coverage_factor"].as_f64().unwrap(),
        );
        let (ua, ub) = (
            ba["expanded_uncertainty"].as_f64().unwrap(),
            bb["expanded_uncertainty"].as_f64().unwrap(),
        );
        let common = u(ba, "voltmeter_x") * u(bb, "voltmeter_x")
            + u(ba, "angle_reading") * u(bb, "angle_reading");
        let value = |j: &serde_json::Value| {
            let c = &j["coefficients"];
            if i < 3 {
                c["u0_v"][i].as_f64().unwrap()
            } else {
                c["k_v_per_g"][(i - 3) / 3][(i - 3) % 3].as_f64().unwrap()
            }
        };
        let formula =
            (value(&json_a) - value(&json_b)) / (ua * ua + ub * ub - 2.0 * ka * kb * common).sqrt();
        assert!(
            (d.en.en - formula).abs() <= 1e-12 * formula.abs().max(1.0),
            "{}: En {} vs the formula {formula}",
            d.name,
            d.en.en
        );
    }
}
