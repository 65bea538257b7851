//! The passport and the certificate of real solutions of the solver's simulated tests: the
//! numbers printed are read back and compared with the report.

mod common;

use common::{assert_self_contained, assert_widths, kv, plots};

use trical_report::{
    certificate_html, passport_text, solution_report_from_result_json, write_certificate,
    Certificate,
};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::report::SolutionReport;

fn values(report: &SolutionReport, std: bool) -> Option<[f64; 12]> {
    let c = if std {
        report.std.as_ref()?
    } else {
        &report.coefficients
    };
    let mut out = [0.0; 12];
    out[..3].copy_from_slice(&c.u0_v);
    for i in 0..3 {
        out[3 + 3 * i..6 + 3 * i].copy_from_slice(&c.k_v_per_g[i]);
    }
    Some(out)
}

/// The passport's row of coefficient `name`: `(unit, value, u, k, U)` as printed.
fn passport_row<'a>(text: &'a str, name: &str) -> (&'a str, &'a str, &'a str, &'a str, &'a str) {
    let line = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some(name) && l.contains('('))
        .unwrap_or_else(|| panic!("no row {name} in\n{text}"));
    let t: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(t.len(), 6, "{line}");
    (t[1], t[2], t[3], t[4], t[5])
}

/// The budget's coverage factor of coefficient `i` (2 without a budget).
fn coverage_factor(report: &SolutionReport, i: usize) -> f64 {
    report
        .uncertainty
        .as_ref()
        .map(|u| u.budget[i].coverage_factor)
        .unwrap_or(2.0)
}

fn check_coefficients_in_passport(cert: &Certificate, text: &str) {
    let v = values(&cert.report, false).unwrap();
    let s = values(&cert.report, true);
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let (unit, value, u, k, expanded) = passport_row(text, name);
        assert_eq!(unit, if i < 3 { "(V)" } else { "(V/g)" }, "{name}");
        let printed: f64 = value.parse().unwrap();
        assert!(
            (printed - v[i]).abs() <= 5e-9 + 1e-15,
            "{name}: printed {value}, report {}",
            v[i]
        );
        assert_eq!(value.split('.').nth(1).map(str::len), Some(8), "{value}");
        match s {
            Some(s) => {
                let u: f64 = u.parse().unwrap();
                let k_printed: f64 = k.parse().unwrap();
                let expanded: f64 = expanded.parse().unwrap();
                let k = coverage_factor(&cert.report, i);
                assert!(s[i] > 0.0, "{name}");
                assert!((u - s[i]).abs() <= 5e-3 * s[i], "{name}: u {u} vs {}", s[i]);
                assert!(
                    (k_printed - k).abs() <= 0.005,
                    "{name}: k {k_printed} vs {k}"
                );
                assert!(
                    (expanded - k * s[i]).abs() <= 5e-3 * k * s[i],
                    "{name}: U {expanded} vs {k} x {}",
                    s[i]
                );
            }
            None => {
                assert_eq!((u, k, expanded), ("n/a", "n/a", "n/a"), "{name}");
            }
        }
    }
}

#[test]
fn passport_of_a_least_squares_standard_test() {
    let cert = common::standard_least_squares();
    assert!(cert.report.std.is_some());
    let text = passport_text(&cert);
    assert_widths(&text);
    check_coefficients_in_passport(&cert, &text);
    for header in [
        "Unit serial",
        "BA-0042",
        "20250301-101500-ab12",
        "2025-03-01T10:15:00Z",
        "O. Kovalenko",
        "standard (54 stops)",
        "least-squares",
        "g = 9.80665 m/s^2 (configured)",
        "9.806650",
        "HEWLETT-PACKARD,34401A",
    ] {
        assert!(text.contains(header), "missing {header:?} in\n{text}");
    }
    // The verdict is the gravity check's.
    assert!(cert.report.gravity_check.pass);
    assert!(text.contains("RESULT: PASS"), "{text}");
    assert!(!text.contains("FAIL"), "{text}");
    assert_eq!(kv(&text, "Gravity check"), "PASS");
    // Worst deviation printed in µg, two decimals.
    let worst = format!("{:.2}", cert.report.gravity_check.worst_deviation_g * 1e6);
    let line = text
        .lines()
        .find(|l| l.contains("Worst |g_p - g| (µg)"))
        .unwrap();
    assert!(line.contains(&worst), "{line} vs {worst}");
    assert!(text.contains("+/-300.0"), "band: {text}");
    // Non-orthogonality: each angle with two decimals.
    for (name, value) in &cert.report.non_orthogonality_arcsec {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("no {name}"));
        let printed: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(
            (printed - value).abs() <= 0.005 + 1e-12,
            "{name}: {line} vs {value}"
        );
    }
    // Drift: one row per pass (2 mountings x 3 passes), in µV.
    assert_eq!(cert.report.drift.len(), 6);
    let d = &cert.report.drift[0];
    let row = text
        .lines()
        .find(|l| {
            let t: Vec<&str> = l.split_whitespace().collect();
            t.len() == 5 && t[0] == "M1" && t[1] == "1"
        })
        .expect("drift row M1 pass 1");
    let dux: f64 = row.split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!((dux - d.delta_v[0] * 1e6).abs() <= 5e-4, "{row}");
    // No mounting rotations from this estimator.
    assert!(!text.contains("rx (\")"));
    assert_eq!(kv(&text, "Outliers"), "none");
}

#[test]
fn passport_of_a_closed_form_test_has_its_gum_uncertainties_and_budget() {
    let cert = common::standard_closed_form();
    assert!(cert.report.std.is_some());
    let text = passport_text(&cert);
    assert_widths(&text);
    check_coefficients_in_passport(&cert, &text);
    assert!(
        text.contains("propagated through the closed-form") && text.contains("approximately 95 %"),
        "{text}"
    );
    // The budget: a row per coefficient, the bracket's part of Kxy as in the report.
    let budget = &cert.report.uncertainty.as_ref().unwrap().budget[4];
    let bracket = budget
        .contributions
        .iter()
        .find(|c| c.source == trical_solver::uncertainty::UncertaintySource::Bracket)
        .unwrap();
    let row = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some("Kxy") && !l.contains('('))
        .unwrap_or_else(|| panic!("no budget row Kxy in\n{text}"));
    let cells: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cells.len(), 10, "{row}");
    let printed: f64 = cells[4].parse().unwrap();
    assert!(
        (printed - bracket.standard_uncertainty).abs() <= 0.06 * bracket.standard_uncertainty,
        "{row}"
    );
    assert!(text.contains("alpha3 +-90\" per axis"), "{text}");
    assert_eq!(
        text.contains("RESULT: PASS"),
        cert.report.gravity_check.pass,
        "{text}"
    );
}

#[test]
fn passport_of_a_mounting_aware_extended_test() {
    let cert = common::extended_mounting_aware();
    let text = passport_text(&cert);
    assert_widths(&text);
    check_coefficients_in_passport(&cert, &text);
    assert!(text.contains("extended (81 stops)"));
    assert!(text.contains("RESULT: PASS"));
    let rotations = cert.report.mounting_rotation_arcsec.as_ref().unwrap();
    assert_eq!(rotations.len(), 3);
    for (m, r) in rotations {
        let line = text
            .lines()
            .find(|l| {
                let t: Vec<&str> = l.split_whitespace().collect();
                t.len() == 7 && t[0] == m
            })
            .unwrap_or_else(|| panic!("no rotation row {m} in\n{text}"));
        let t: Vec<f64> = line
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        for c in 0..3 {
            assert!((t[2 * c] - r[c]).abs() <= 0.005 + 1e-9, "{line} vs {r:?}");
        }
    }
    let tilt = cert.report.shaft_tilt_arcsec.unwrap();
    assert!(text.contains(&format!("{tilt:+.2}")), "tilt {tilt}");
    // 9 drift rows: 3 mountings x 3 passes.
    assert_eq!(cert.report.drift.len(), 9);
}

#[test]
fn a_spoiled_calibration_fails_in_both_documents() {
    let cert = common::spoiled_standard();
    let check = &cert.report.gravity_check;
    assert!(!check.pass);
    assert!(
        check.worst_deviation_g > 5e-4,
        "{}",
        check.worst_deviation_g
    );
    let failing = check.attitudes.iter().filter(|a| !a.pass).count();
    assert!(failing > 0);
    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(text.contains("RESULT: FAIL"), "{text}");
    assert!(
        text.contains(&format!("at {failing} of 54 attitudes")),
        "{text}"
    );
    assert!(!text.contains("RESULT: PASS"));
    assert_eq!(kv(&text, "Gravity check"), "FAIL");
    let html = certificate_html(&cert).unwrap();
    assert!(html.contains("<span class=\"word\">FAIL</span>"));
    assert!(!html.contains("<span class=\"word\">PASS</span>"));
    assert_eq!(html.matches("<td class=\"fail\">NO</td>").count(), failing);
    assert!(
        html.contains("this result: outside the band"),
        "legend of red points"
    );
}

#[test]
fn certificate_of_a_least_squares_standard_test() {
    let cert = common::standard_least_squares();
    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert_eq!(plots(&html), 2, "gravity check and residuals");
    assert!(html.contains("<span class=\"word\">PASS</span>"));
    // Every coefficient row with its value, u and U as in the passport.
    let v = values(&cert.report, false).unwrap();
    let s = values(&cert.report, true).unwrap();
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let k = coverage_factor(&cert.report, i);
        let row = format!(
            "<td>{name}</td><td>{}</td><td class=\"num\">{:+.8}</td><td class=\"num\">{:.2e}</td><td class=\"num\">{k:.2}</td><td class=\"num\">{:.2e}</td>",
            if i < 3 { "V" } else { "V/g" },
            v[i],
            s[i],
            k * s[i]
        );
        assert!(html.contains(&row), "no row {row}");
    }
    // One row per attitude in the gravity table, labelled by mounting, pass and position.
    let attitudes = cert.report.gravity_check.attitudes.len();
    assert_eq!(attitudes, 54);
    assert_eq!(html.matches("<td class=\"pass\">yes</td>").count(), 54);
    assert!(html.contains("<td>M2 pass 1 pos 3 (90°)</td>"));
    assert!(html.contains("<td>M1 pass 3 pos 9 (360°)</td>"));
    // The gravity plot: the shaded band and 54 points.
    let gravity_svg = &html[html.find("<svg class=\"plot\"").unwrap()..];
    let gravity_svg = &gravity_svg[..gravity_svg.find("</svg>").unwrap()];
    assert!(gravity_svg.contains("admissible band ±300 µg"));
    assert!(gravity_svg.contains("opacity=\"0.16\""), "the shaded band");
    assert_eq!(
        gravity_svg.matches("<circle").count(),
        54 + 1,
        "points and the legend's"
    );
    assert!(
        gravity_svg.contains(">\nM2\n</text>"),
        "mounting divider label"
    );
    // Drift and the absence of mounting rotations.
    assert_eq!(
        html.matches("<tr><td>M1</td>").count(),
        3,
        "drift rows of M1"
    );
    assert!(html.contains("Not estimated: the least-squares estimator"));
    assert!(html.contains("Chamber at 20 C."));
}

#[test]
fn certificate_of_a_mounting_aware_extended_test_with_a_comparison() {
    let standard = common::standard_least_squares();
    let mut cert = common::extended_mounting_aware();
    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert_eq!(plots(&html), 2);
    assert!(html.contains("<table id=\"mountings\">"));
    for (m, r) in cert.report.mounting_rotation_arcsec.as_ref().unwrap() {
        assert!(
            html.contains(&format!(
                "<tr><td>{m}</td><td class=\"num\">{:+.2}</td>",
                r[0]
            )),
            "rotation row {m}"
        );
    }
    assert_eq!(html.matches("<td class=\"pass\">yes</td>").count(), 81);

    cert.comparison = Some((
        "the standard test (least squares)".to_string(),
        standard.report.clone(),
    ));
    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert_eq!(plots(&html), 3, "gravity, comparison's gravity, residuals");
    assert!(html.contains("<h2>Comparison with the standard test (least squares)</h2>"));
    let worst = |r: &SolutionReport| format!("{:.2}", r.gravity_check.worst_deviation_g * 1e6);
    assert!(html.contains(&format!(
        "<tr><th>Worst |g_p − g| (µg)</th><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
        worst(&cert.report),
        worst(&standard.report)
    )));
    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(text.contains("Comparison with the standard test (least squares)"));
}

#[test]
fn user_strings_are_escaped() {
    let mut cert = common::standard_least_squares();
    cert.unit_serial = "<script>alert(1)</script>".to_string();
    cert.operator = "O'Brien & \"Sons\"".to_string();
    cert.notes = "</td></tr></table><img src=x onerror=alert(2)>".to_string();
    cert.instruments
        .insert("dmm_y".to_string(), "<b>bold</b>".to_string());
    let html = certificate_html(&cert).unwrap();
    assert!(!html.contains("<script"), "raw serial");
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    assert!(html.contains("O&#39;Brien &amp; &quot;Sons&quot;"));
    assert!(!html.contains("<img"));
    assert!(html.contains("&lt;/td&gt;&lt;/tr&gt;&lt;/table&gt;&lt;img src=x onerror=alert(2)&gt;"));
    assert!(html.contains("&lt;b&gt;bold&lt;/b&gt;"));
    assert_self_contained(&html);
}

#[test]
fn passport_keeps_its_width_and_terminal_with_hostile_text() {
    let mut cert = common::standard_least_squares();
    cert.unit_serial = "S".repeat(250);
    cert.notes = format!(
        "{} \u{1b}[2J cleared? {}",
        "word ".repeat(80),
        "x".repeat(130)
    );
    cert.instruments.insert("scanner".into(), "A".repeat(300));
    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(!text.contains('\u{1b}'), "escape sequences are replaced");
    let serial_chars: usize = text.lines().map(|l| l.matches('S').count()).sum();
    assert!(serial_chars >= 250, "the serial is wrapped, not cut");
}

#[test]
fn readings_label_the_stops_when_they_match() {
    let mut cert = common::standard_least_squares();
    let html = certificate_html(&cert).unwrap();
    assert!(html.contains("<td>M1 pass 1 pos 2 (45°)</td>"));
    cert.readings.clear();
    let html = certificate_html(&cert).unwrap();
    assert!(!html.contains("pass 1 pos 2"));
    assert!(html.contains("<td>row 2</td>"));
    assert_eq!(kv(&passport_text(&cert), "Plan"), "standard");
    // Readings of another length are not used to label rows.
    let mut cert2 = common::standard_least_squares();
    cert2.readings.truncate(10);
    assert!(certificate_html(&cert2).unwrap().contains("<td>row 2</td>"));
}

#[test]
fn an_incomplete_run_is_said_to_be_so() {
    let mut cert = common::standard_least_squares();
    cert.state = "aborted".to_string();
    assert!(passport_text(&cert).contains("the run is aborted, not completed"));
    assert!(certificate_html(&cert)
        .unwrap()
        .contains("The run is aborted, not completed"));
}

/// Same JSON tree, every number within 2 ulp: serde_json without its `float_roundtrip` feature
/// may parse a printed f64 one ulp off, so an exact `==` would test the parser, not the fields.
fn assert_same_json<T: serde::Serialize>(a: &T, b: &T) {
    fn same(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
        use serde_json::Value::*;
        match (a, b) {
            (Number(x), Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!(
                    (x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs()),
                    "{path}: {x} vs {y}"
                );
            }
            (Array(x), Array(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (i, (x, y)) in x.iter().zip(y).enumerate() {
                    same(x, y, &format!("{path}[{i}]"));
                }
            }
            (Object(x), Object(y)) => {
                assert_eq!(
                    x.keys().collect::<Vec<_>>(),
                    y.keys().collect::<Vec<_>>(),
                    "{path}"
                );
                for (k, v) in x {
                    same(v, &y[k], &format!("{path}.{k}"));
                }
            }
            (x, y) => assert_eq!(x, y, "{path}"),
        }
    }
    same(
        &serde_json::to_value(a).unwrap(),
        &serde_json::to_value(b).unwrap(),
        "",
    );
}

#[test]
fn certificate_round_trips_through_json() {
    let mut cert = common::extended_mounting_aware();
    cert.comparison = Some(("standard".into(), common::standard_closed_form().report));
    cert.coefficients_from_run = Some("20250228-090000-ffff".into());
    let json = serde_json::to_string(&cert).unwrap();
    let back: Certificate = serde_json::from_str(&json).unwrap();
    assert_same_json(&back, &cert);

    // A result.json as the daemon writes it (the report plus the run id) reads back as the
    // same report.
    let mut value = serde_json::to_value(&cert.report).unwrap();
    value["run_id"] = serde_json::json!("20250228-090000-ffff");
    let report = solution_report_from_result_json(&value).unwrap();
    assert_same_json(&report, &cert.report);

    // Readings and comparison may be absent.
    let mut value = serde_json::to_value(&cert).unwrap();
    let object = value.as_object_mut().unwrap();
    object.remove("readings");
    object.remove("comparison");
    object.remove("thermal");
    let back: Certificate = serde_json::from_value(value).unwrap();
    assert!(back.readings.is_empty() && back.comparison.is_none());
    assert!(back.thermal.is_none());
}

#[test]
fn write_certificate_writes_all_three_files_atomically() {
    let cert = common::standard_least_squares();
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("runs/20250301-101500-ab12");
    let (html_path, text_path) = write_certificate(&target, &cert).unwrap();
    assert_eq!(html_path, target.join("report.html"));
    assert_eq!(text_path, target.join("passport.txt"));
    assert_eq!(
        std::fs::read_to_string(&html_path).unwrap(),
        certificate_html(&cert).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(&text_path).unwrap(),
        passport_text(&cert)
    );
    // Rewriting replaces; no temporary file is left behind.
    let mut changed = cert.clone();
    changed.operator = "Second Operator".into();
    write_certificate(&target, &changed).unwrap();
    assert!(std::fs::read_to_string(&text_path)
        .unwrap()
        .contains("Second Operator"));
    let names: Vec<String> = std::fs::read_dir(&target)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut sorted = names.clone();
    sorted.sort();
    assert_eq!(
        sorted,
        ["dcc.xml", "passport.txt", "report.html"],
        "{names:?}"
    );
    assert_eq!(
        std::fs::read_to_string(target.join("dcc.xml")).unwrap(),
        trical_report::dcc_xml(&changed).unwrap()
    );
}

#[test]
fn write_certificate_reports_the_path_it_cannot_write() {
    let cert = common::standard_least_squares();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let err = write_certificate(&file.join("sub"), &cert).unwrap_err();
    assert!(err.to_string().contains("a-file"), "{err}");
}

#[test]
fn a_check_run_renders_without_a_fit() {
    use trical_solver::gravity::{gravity_check, DEFAULT_G_ADMISSIBLE_G};
    use trical_solver::simulate::example_test;
    use trical_solver::units::STANDARD_GRAVITY_MPS2;
    use trical_solver::{Coefficients, Mounting, TestPlan};

    // The standard test's coefficients checked on attitudes it never saw: the third mounting.
    let calibration = common::standard_least_squares();
    let (_, readings) = example_test(&TestPlan::extended(), common::SEED + 1);
    let readings: Vec<_> = readings
        .into_iter()
        .filter(|r| r.mounting == Mounting::M3 && r.pass == 1 && r.position <= 8)
        .collect();
    assert_eq!(readings.len(), 8);
    let c = &calibration.report.coefficients;
    let coefficients = Coefficients::new(c.u0_v, c.k_v_per_g);
    let voltages: Vec<_> = readings.iter().map(|r| r.voltages()).collect();
    let check = gravity_check(
        &coefficients,
        &voltages,
        STANDARD_GRAVITY_MPS2,
        DEFAULT_G_ADMISSIBLE_G,
    )
    .unwrap();
    let mut cert = calibration.clone();
    cert.plan_name = "check".into();
    cert.coefficients_from_run = Some(calibration.run_id.clone());
    cert.run_id = "20250302-080000-cc01".into();
    cert.report = SolutionReport {
        solver: "check".into(),
        model: "linear".into(),
        model_selection: None,
        g_mps2: STANDARD_GRAVITY_MPS2,
        coefficients: c.clone(),
        std: None,
        covariance: None,
        uncertainty: None,
        non_orthogonality_arcsec: Default::default(),
        residual_rms_v: None,
        chi_square: None,
        degrees_of_freedom: 0,
        outliers: vec![],
        excluded: vec![],
        residuals: vec![],
        mounting_rotation_arcsec: None,
        mounting_rotation_std_arcsec: None,
        shaft_tilt_arcsec: None,
        shaft_tilt_std_arcsec: None,
        undetermined: vec![],
        angle_corrections: vec![],
        suspect_angles: vec![],
        drift: vec![],
        fit_diagnosis: None,
        gravity_check: check.clone(),
        notes: vec![],
    };
    cert.readings = readings;

    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert_eq!(plots(&html), 1, "the gravity check only");
    assert!(html.contains("No residuals: this result has no fit of its own"));
    assert!(html.contains("<td>M3 pass 1 pos 2 (45°)</td>"));
    assert!(html.contains("<tr><th>Coefficients of run</th><td>20250301-101500-ab12</td></tr>"));
    // The standard test's coefficients (about 2e-4 g, method.md section 6) are within the
    // seed's 3e-4 g on these attitudes: PASS.
    assert!(check.pass, "worst {:e} g", check.worst_deviation_g);
    assert!(html.contains("<span class=\"word\">PASS</span>"));
    assert!(!html.contains("<span class=\"word\">FAIL</span>"));

    let text = passport_text(&cert);
    assert_widths(&text);
    assert_eq!(kv(&text, "Coefficients of run"), "20250301-101500-ab12");
    assert_eq!(kv(&text, "Gravity check"), "PASS");
    assert_eq!(kv(&text, "Attitudes checked"), "8");
    assert!(text.contains("RESULT: PASS"));

    // The same check against a band no real calibration meets: FAIL, in both.
    let strict = gravity_check(&coefficients, &voltages, STANDARD_GRAVITY_MPS2, 1e-7).unwrap();
    assert!(!strict.pass);
    cert.report.gravity_check = strict;
    let html = certificate_html(&cert).unwrap();
    assert!(html.contains("<span class=\"word\">FAIL</span>"));
    let text = passport_text(&cert);
    assert_eq!(kv(&text, "Gravity check"), "FAIL");
    assert!(text.contains("RESULT: FAIL"));
}

/// The stops' angle corrections of a mounting-aware result are summarised in the passport and
/// the certificate, and a suspect stop is named in both.
#[test]
fn passport_and_certificate_summarise_the_angle_corrections_and_name_a_suspect_stop() {
    let mut cert = common::extended_mounting_aware();
    let count = cert.report.angle_corrections.len();
    assert_eq!(count, 81);
    let text = passport_text(&cert);
    assert!(
        text.contains("81 stop angles corrected from the voltages"),
        "{text}"
    );
    assert!(text.contains("No stop's angle is beyond the encoder's noise."));
    let slipped = &mut cert.report.angle_corrections[5];
    slipped.correction_arcsec = -26.0;
    slipped.normalized = -28.1;
    slipped.suspect = true;
    cert.report.suspect_angles = vec![6];
    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(text.contains("Suspect angles"), "{text}");
    assert!(text.contains("row 6: -26.00 arcsec (28.1 sigma)"), "{text}");
    assert!(
        text.contains("Largest correction: row 6, -26.00 arcsec"),
        "{text}"
    );
    let html = certificate_html(&cert).unwrap();
    assert!(html.contains("<ul id=\"suspect-angles\">\n<li>row 6: -26.00 arcsec (28.1 sigma)</li>"));
}

/// The tolerances' statement says how each bound was taken: rectangular by default (the
/// seed's), and as a lab states it otherwise; passport and certificate alike.
#[test]
fn the_tolerances_statement_names_each_bounds_distribution() {
    use trical_solver::uncertainty::{BenchTolerances, BoundDistribution};
    // The passport wraps its paragraphs: compare with whitespace collapsed.
    let flat = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let cert = common::standard_least_squares();
    let text = flat(&passport_text(&cert));
    assert!(
        text.contains("alpha3 +-90\" per axis (rectangular);")
            && text.contains("V range) (rectangular, one per channel)."),
        "{text}"
    );
    let plan = trical_solver::TestPlan::standard();
    let (_, readings) = trical_solver::simulate::example_test(&plan, common::SEED);
    let mut tolerances = BenchTolerances {
        bracket_distribution: BoundDistribution::NormalK(2.0),
        ..BenchTolerances::default()
    };
    for m in &mut tolerances.voltmeters {
        m.distribution = BoundDistribution::NormalK(1.96);
    }
    let options = trical_solver::SolveOptions {
        tolerances,
        ..trical_solver::SolveOptions::default()
    };
    let solution = trical_solver::solve(
        trical_solver::SolverKind::LeastSquares
            .estimator_for(&tolerances)
            .as_ref(),
        &readings,
        &options,
    )
    .unwrap();
    let report = SolutionReport::new(
        &solution,
        &readings,
        trical_solver::units::STANDARD_GRAVITY_MPS2,
    )
    .unwrap();
    let cert = common::certificate(&plan, report, readings);
    let html = flat(&certificate_html(&cert).unwrap()).replace("&quot;", "\"");
    let text = flat(&passport_text(&cert));
    for doc in [&html, &text] {
        assert!(
            doc.contains(
                "alpha1 +-5\" (rectangular), zero of the angle alpha2 +-5\" (rectangular)"
            ) && doc.contains("alpha3 +-90\" per axis (normal, the bound 2 sigma);")
                && doc.contains("V range) (normal, the bound 1.96 sigma, one per channel)."),
            "{}",
            &doc[doc.find("Type B from").unwrap_or(0)..][..600]
        );
    }
}
