//! The passport and the certificate of a temperature calibration: three set points of a
//! simulated block whose coefficients change with temperature, each solved by least squares,
//! the models fitted by the solver; the numbers printed are read back and compared with the
//! models.

mod common;

use common::{assert_self_contained, assert_widths, kv, plots};
use trical_report::{certificate_html, passport_text, Certificate, ThermalSection};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::thermal::ThermalOptions;

/// The text with every run of whitespace made one space (a wrapped sentence becomes one line).
fn flat(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The passport from its "Temperature calibration" section on.
fn thermal_part(text: &str) -> &str {
    let start = text
        .find("Temperature calibration\n-----")
        .unwrap_or_else(|| panic!("no Temperature calibration section in\n{text}"));
    &text[start..]
}

/// The passport's model rows of `name`: `(term, value, u, unit)` for `c0, c1, ..`, and the
/// degree, read from the models table.
fn model_rows(text: &str, name: &str) -> (usize, Vec<(String, f64, f64, String)>) {
    let part = thermal_part(text);
    let part = &part[part.find("Temperature models:").expect("the models table")..];
    let lines: Vec<&str> = part.lines().collect();
    let first = lines
        .iter()
        .position(|l| {
            let t: Vec<&str> = l.split_whitespace().collect();
            t.len() == 6 && t[0] == name && t[2] == "c0"
        })
        .unwrap_or_else(|| panic!("no model row of {name} in\n{part}"));
    let head: Vec<&str> = lines[first].split_whitespace().collect();
    let degree: usize = head[1].parse().unwrap();
    let mut rows = Vec::new();
    for (k, line) in lines[first..].iter().enumerate() {
        let mut t: Vec<&str> = line.split_whitespace().collect();
        if k == 0 {
            t.drain(..2);
        }
        if t.len() != 4 || t[0] != format!("c{k}") {
            break;
        }
        rows.push((
            t[0].to_string(),
            t[1].parse().unwrap(),
            t[2].parse().unwrap(),
            t[3].to_string(),
        ));
    }
    (degree, rows)
}

#[test]
fn passport_of_a_temperature_calibration() {
    let cert = common::thermal_certificate(None);
    let section = cert.thermal.as_ref().unwrap();
    let model = &section.model;
    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(cert.passed());
    assert!(text.contains("RESULT: PASS"), "{text}");
    assert!(!text.contains("RESULT: FAIL"), "{text}");
    assert!(
        flat(&text)
            .contains("The gravity check passed at all 3 temperatures (-9.95, 20.05, 50.05 °C)"),
        "{text}"
    );
    let part = thermal_part(&text);

    // The range of validity, plainly.
    assert!(
        flat(part).contains(
            "The model is valid from -9.95 °C to 50.05 °C; outside this range the model is not \
             to be used (not extrapolated)."
        ),
        "{part}"
    );
    assert_eq!(kv(part, "Calibrated range (°C)"), "-9.95 to 50.05");
    assert_eq!(kv(part, "Reference T_ref (°C)"), "20.00");

    // Every model's terms, read back: value, uncertainty, unit.
    for (i, m) in model.models.iter().enumerate() {
        let (degree, rows) = model_rows(&text, &m.name);
        assert_eq!(degree, m.degree, "{}", m.name);
        assert_eq!(rows.len(), m.terms.len(), "{}: {rows:?}", m.name);
        let base = if i < 3 { "V" } else { "V/g" };
        for (k, (_, value, u, unit)) in rows.iter().enumerate() {
            let term = m.terms[k];
            assert!(
                (value - term).abs() <= 1e-8 * term.abs() + 1e-300,
                "{} c{k}: printed {value}, model {term}",
                m.name
            );
            let std = m.terms_std.as_ref().unwrap()[k];
            assert!(
                (u - std).abs() <= 5e-3 * std,
                "{} u{k}: {u} vs {std}",
                m.name
            );
            let expected = [
                base.to_string(),
                format!("{base}/°C"),
                format!("{base}/°C²"),
                format!("{base}/°C³"),
            ];
            assert_eq!(unit, &expected[k], "{} c{k}", m.name);
        }
    }
    // The slopes printed are the simulated block's, within their uncertainties.
    let slope = |name: &str, k: usize| {
        let (_, rows) = model_rows(&text, name);
        (rows[k].1, rows[k].2)
    };
    let (u0x, u_u0x) = slope("U0x", 1);
    assert!(
        (u0x - common::U0X_PER_C).abs() < 4.0 * u_u0x,
        "{u0x} ± {u_u0x}"
    );
    let (kxx, u_kxx) = slope("Kxx", 1);
    assert!(
        (kxx - common::KXX_PER_C).abs() < 4.0 * u_kxx,
        "{kxx} ± {u_kxx}"
    );
    let (kyy2, u_kyy2) = slope("Kyy", 2);
    assert!(
        (kyy2 - common::KYY_PER_C2).abs() < 4.0 * u_kyy2,
        "{kyy2} ± {u_kyy2}"
    );
    assert_eq!(model_rows(&text, "U0x").0, 1);
    assert_eq!(
        model_rows(&text, "Kyy").0,
        2,
        "the quadratic term is needed"
    );

    // The degree choice and the warnings, listed.
    for m in &model.models {
        assert!(
            flat(part).contains(&flat(&m.choice)),
            "{}: {}",
            m.name,
            m.choice
        );
    }
    let warnings = model.warnings();
    assert!(!warnings.is_empty(), "Kyy's exactly determined fit warns");
    assert!(part.contains(&format!("Model warnings ({})", warnings.len())));
    for w in &warnings {
        assert!(flat(part).contains(&flat(w)), "warning {w:?} not listed");
    }
    assert!(flat(&text).contains(&format!(
        "The temperature models carry {} warning",
        warnings.len()
    )));

    // The coefficients at each temperature: Kxx's row holds the three solved values.
    let row = part
        .lines()
        .find(|l| l.split_whitespace().next() == Some("Kxx"))
        .unwrap();
    let t: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(t[1], "(V/g)", "{row}");
    for (k, temperature) in section.temperatures.iter().enumerate() {
        let printed: f64 = t[2 + k].parse().unwrap();
        let solved = temperature.report.coefficients.k_v_per_g[0][0];
        assert!((printed - solved).abs() <= 5e-9 + 1e-15, "{row}");
    }
    assert!(part.contains("Standard uncertainty u (1 sigma) at each temperature"));

    // Each temperature's gravity check.
    for temperature in &section.temperatures {
        let block = format!("{:.2}", temperature.temperature_c);
        let line = part
            .lines()
            .find(|l| {
                let t: Vec<&str> = l.split_whitespace().collect();
                t.len() == 6 && t[1] == block
            })
            .unwrap_or_else(|| panic!("no gravity row at {block} in\n{part}"));
        let t: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(t[2], "54", "{line}");
        let worst: f64 = t[3].parse().unwrap();
        let truth = temperature.report.gravity_check.worst_deviation_g * 1e6;
        assert!((worst - truth).abs() <= 0.005 + 1e-9, "{line}");
        assert_eq!(t[4], "+/-300.0");
        assert_eq!(t[5], "PASS");
    }
    // The main result is said to be the one nearest T_ref.
    assert!(
        flat(&text).contains("The solution at 20.05 °C (set point 20.00 °C), the temperature nearest T_ref = 20.00 °C"),
        "{text}"
    );
}

#[test]
fn certificate_of_a_temperature_calibration() {
    let cert = common::thermal_certificate(None);
    let section = cert.thermal.as_ref().unwrap();
    let model = &section.model;
    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert_eq!(
        plots(&html),
        5,
        "gravity check, residuals, offsets, scale factors, cross terms"
    );
    assert!(html.contains("<span class=\"word\">PASS</span>"));
    assert!(html.contains("<h2>Temperature calibration</h2>"));
    assert!(html.contains(
        "<p class=\"range\" id=\"thermal-range\">The model is valid from -9.95 °C to 50.05 °C; \
         outside this range the model is not to be used (not extrapolated).</p>"
    ));

    // The coefficient-per-temperature table: a column per temperature, a row per coefficient.
    let table = &html[html
        .find("<table class=\"compact\" id=\"thermal-coefficients\">")
        .unwrap()..];
    let table = &table[..table.find("</table>").unwrap()];
    assert_eq!(table.matches("<tr>").count(), 13);
    for t in &section.temperatures {
        assert!(table.contains(&format!(
            "set point {:.2} °C<br>block {:.2} °C",
            t.set_point_c, t.temperature_c
        )));
        let kxx = t.report.coefficients.k_v_per_g[0][0];
        let u = t.report.std.as_ref().unwrap().k_v_per_g[0][0];
        assert!(
            table.contains(&format!(
                "<td class=\"num\">{kxx:+.8}<span class=\"u\">u {u:.2e}</span></td>"
            )),
            "Kxx at {}",
            t.temperature_c
        );
    }

    // Each temperature's gravity check.
    let gravity = &html[html.find("<table id=\"thermal-gravity\">").unwrap()..];
    let gravity = &gravity[..gravity.find("</table>").unwrap()];
    assert_eq!(gravity.matches("<td class=\"pass\">PASS</td>").count(), 3);
    assert!(!gravity.contains("FAIL"));

    // The models: every term with its uncertainty, in the tables with units in the headers.
    assert!(html.contains("<th class=\"num\">c1 (V/°C)</th>"));
    assert!(html.contains("<th class=\"num\">c2 (V/g/°C²)</th>"));
    for m in &model.models {
        let std = m.terms_std.as_ref().unwrap();
        for (k, c) in m.terms.iter().enumerate() {
            assert!(
                html.contains(&format!(
                    "<td class=\"num\">{c:+.8e}</td><td class=\"num\">{:.2e}</td>",
                    std[k]
                )),
                "{} c{k}",
                m.name
            );
        }
    }
    for w in model.warnings() {
        assert!(html.contains(&trical_report::escape_html(&w)), "{w}");
    }

    // The three plots against temperature.
    let svgs: Vec<&str> = html
        .split("<svg class=\"plot\"")
        .skip(1)
        .map(|s| &s[..s.find("</svg>").unwrap()])
        .filter(|s| s.contains("against temperature"))
        .collect();
    assert_eq!(svgs.len(), 3);
    assert!(svgs[0].contains("Offsets U0x, U0y, U0z"));
    assert!(svgs[0].contains("(µV)"), "a 0.6 mV change is shown in µV");
    assert!(svgs[1].contains("Kxx") && svgs[1].contains("(ppm)"));
    assert!(svgs[2].contains("Kzy"));
    for svg in &svgs {
        assert!(svg.contains("fitted model"));
        assert!(svg.contains("outside the calibrated range"));
        assert!(svg.contains("block temperature (°C)"));
        assert!(svg.contains("calibrated range -9.95 to 50.05 °C"));
        // Error bars (a vertical line and two caps per point) and the model curves.
        assert!(svg.matches("<polyline").count() >= 3 * 3 * 3, "error bars");
    }
}

#[test]
fn one_failing_temperature_fails_the_whole_certificate() {
    let cert = common::thermal_certificate(Some(50.0));
    // The main result (20 °C) passes on its own; the 50 °C one does not.
    assert!(cert.report.gravity_check.pass);
    let section = cert.thermal.as_ref().unwrap();
    let hot = section
        .temperatures
        .iter()
        .find(|t| t.set_point_c == 50.0)
        .unwrap();
    assert!(!hot.report.gravity_check.pass);
    assert!(!section.passed());
    assert!(!cert.passed());

    let text = passport_text(&cert);
    assert_widths(&text);
    assert!(text.contains("RESULT: FAIL"), "{text}");
    assert!(!text.contains("RESULT: PASS"));
    assert!(
        flat(&text).contains("The gravity check failed at 1 of 3 temperatures: 50.05 °C (worst"),
        "{text}"
    );
    let part = thermal_part(&text);
    let verdicts: Vec<&str> = part
        .lines()
        .filter_map(|l| {
            let t: Vec<&str> = l.split_whitespace().collect();
            (t.len() == 6 && (t[5] == "PASS" || t[5] == "FAIL")).then(|| t[5])
        })
        .collect();
    assert_eq!(verdicts, ["PASS", "PASS", "FAIL"]);

    let html = certificate_html(&cert).unwrap();
    assert_self_contained(&html);
    assert!(html.contains("<span class=\"word\">FAIL</span>"));
    assert!(!html.contains("<span class=\"word\">PASS</span>"));
    assert!(html.contains("<td class=\"fail\">FAIL</td>"));

    // A thermal section without any temperature proves nothing either.
    let mut empty = common::thermal_certificate(None);
    empty.thermal.as_mut().unwrap().temperatures.clear();
    assert!(!empty.passed());
    assert!(passport_text(&empty).contains("RESULT: FAIL"));
}

#[test]
fn a_thermal_certificate_round_trips_and_old_json_still_loads() {
    let cert = common::thermal_certificate(None);
    let json = serde_json::to_value(&cert).unwrap();
    assert!(json["thermal"]["model"]["models"].is_array());
    let back: Certificate = serde_json::from_value(json.clone()).unwrap();
    let section = back.thermal.as_ref().unwrap();
    assert_eq!(section.temperatures.len(), 3);
    assert_eq!(section.model.models.len(), 12);
    assert_eq!(
        section.model.range_c,
        cert.thermal.as_ref().unwrap().model.range_c
    );

    // A certificate written before the thermal field existed.
    let mut old = json;
    old.as_object_mut().unwrap().remove("thermal");
    let back: Certificate = serde_json::from_value(old).unwrap();
    assert!(back.thermal.is_none());
    assert!(back.passed());
    assert!(!passport_text(&back).contains("Temperature calibration"));
}

#[test]
fn thermal_section_fit_sorts_and_fits_every_coefficient() {
    let mut results: Vec<_> = common::temperature_results(None)
        .into_iter()
        .map(|(t, _)| t)
        .collect();
    results.reverse();
    let section = ThermalSection::fit(results, &ThermalOptions::default()).unwrap();
    let temperatures: Vec<f64> = section
        .temperatures
        .iter()
        .map(|t| t.temperature_c)
        .collect();
    assert_eq!(temperatures, [-9.95, 20.05, 50.05]);
    let names: Vec<&str> = section
        .model
        .models
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, COEFFICIENT_NAMES);
    assert!(section.passed());
    // The model is not extrapolated.
    assert!(section.model.evaluate(80.0).is_err());
}

/// Issue 11's temperature run: three set points (0, 20, 40 C) of a block with second-order
/// temperature terms on one stand (a mounting-major run: the same bracket errors at every set
/// point), solved by the default closed form with its GUM budget. Every model reproduces every
/// set point's own solution within 3 of the point's own u, or its warnings say it is
/// unchecked and what it needs; a curved coefficient is never fitted by a line silently.
#[test]
fn temperature_models_are_judged_by_the_set_points_own_uncertainties() {
    use trical_solver::simulate::typical_block;
    use trical_solver::{Coefficients, SolveOptions, SolverKind, TestPlan};
    let plan = TestPlan::standard();
    let block_at = |t: f64| {
        let base = typical_block();
        let dt = t - 20.0;
        let mut u0 = base.u0_array();
        let mut k = base.k_rows();
        // Offsets and scale factors with second-order temperature terms (the simulated
        // block's magnitudes: tens of uV/C, tenths of uV/C^2).
        u0[0] += 30e-6 * dt + 5e-7 * dt * dt;
        u0[1] += -25e-6 * dt - 3e-7 * dt * dt;
        k[0][0] += 1e-4 * dt + 4e-7 * dt * dt;
        k[2][2] += 1.2e-4 * dt + 3e-7 * dt * dt;
        Coefficients::new(u0, k)
    };
    // One stand for the whole run: its errors are drawn once.
    let results = sweep_on_one_stand(
        &plan,
        41,
        &[0.0, 20.0, 40.0],
        block_at,
        SolverKind::ClosedForm,
        &SolveOptions::default(),
    );
    let section = ThermalSection::fit(results, &ThermalOptions::default()).unwrap();
    assert_eq!(section.model.models.len(), 12);
    for (i, m) in section.model.models.iter().enumerate() {
        let misses: Vec<(f64, f64)> = m
            .residuals
            .iter()
            .zip(&section.model.points)
            .map(|(e, p)| (p.temperature_c, (e / p.std.unwrap()[i]).abs()))
            .filter(|(_, z)| *z > 3.0)
            .collect();
        assert_each_miss_is_warned(m, &misses);
        // The common part (the brackets, the levelling, the voltmeters) is in c0's u.
        let common = section.model.points[0].common_std.unwrap()[i];
        assert!(
            m.terms_std.as_ref().unwrap()[0] >= common * 0.999,
            "{}",
            m.name
        );
    }
    // The curved offset takes degree 2, which three set points cannot check: it says so.
    let u0x = &section.model.models[0];
    assert_eq!(u0x.degree, 2, "{}", u0x.choice);
    assert!(
        u0x.warnings
            .iter()
            .any(|w| w.contains("unchecked") && w.contains("degree 2 needs 4 set points")),
        "{:?}",
        u0x.warnings
    );
    // Its line would have missed the 20 C solution by far more than 3 u: that is why.
    assert!(
        u0x.warnings[0].contains("degree 1 misses a set point by"),
        "{:?}",
        u0x.warnings
    );
}

/// A second-order block solved with the second-order model at four set points: the 18
/// second-order terms get temperature models beside the 12 coefficients (each within 3 u of
/// every set point's own solution, or warned), and the passport and the certificate show them.
#[test]
fn second_order_terms_get_temperature_models_too() {
    use trical_solver::simulate::typical_block;
    use trical_solver::{Coefficients, ModelKind, SecondOrder, SolveOptions, SolverKind, TestPlan};
    let plan = TestPlan::extended();
    // K2 of the x channel 20 ug/g^2 at 20 C, growing by 0.5 ug/g^2 per degree.
    let k2_at = |t: f64| (20e-6 + 0.5e-6 * (t - 20.0)) * typical_block().k_rows()[0][0];
    let block_at = |t: f64| -> Coefficients {
        let mut block = typical_block();
        let mut q = [[0.0; 6]; 3];
        q[0][0] = k2_at(t);
        q[1][1] = 15e-6 * block.k_rows()[1][1];
        q[2][2] = 25e-6 * block.k_rows()[2][2];
        block.second_order = Some(SecondOrder { q_v_per_g2: q });
        block
    };
    let options = SolveOptions {
        model: ModelKind::SecondOrder,
        ..SolveOptions::default()
    };
    let results = sweep_on_one_stand(
        &plan,
        43,
        &[0.0, 20.0, 40.0, 60.0],
        block_at,
        SolverKind::MountingAware,
        &options,
    );
    let section = ThermalSection::fit(results, &ThermalOptions::default()).unwrap();
    let names: Vec<&str> = section
        .model
        .models
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names.len(), 30, "{names:?}");
    assert_eq!(&names[..12], &COEFFICIENT_NAMES[..]);
    assert_eq!(names[12], "Qx.xx");
    assert_eq!(names[29], "Qz.yz");
    assert!(section.model.notes.is_empty(), "{:?}", section.model.notes);
    for (i, m) in section.model.models.iter().enumerate() {
        let own = |p: &trical_solver::thermal::TemperaturePoint| {
            if i < 12 {
                p.std.unwrap()[i]
            } else {
                p.second_order.as_ref().unwrap().std.unwrap()[i - 12]
            }
        };
        let misses: Vec<(f64, f64)> = m
            .residuals
            .iter()
            .zip(&section.model.points)
            .map(|(e, p)| (p.temperature_c, (e / own(p)).abs()))
            .filter(|(_, z)| *z > 3.0)
            .collect();
        assert_each_miss_is_warned(m, &misses);
    }
    // Qx.xx's model: its value at 20 C and its slope, within 3 u of the truth.
    let qxx = &section.model.models[12];
    let std = qxx.terms_std.as_ref().unwrap();
    assert!(
        (qxx.terms[0] - k2_at(20.0)).abs() <= 3.0 * std[0],
        "c0 {} vs {} (u {})",
        qxx.terms[0],
        k2_at(20.0),
        std[0]
    );
    let slope = k2_at(21.0) - k2_at(20.0);
    assert!(
        (qxx.terms[1] - slope).abs() <= 3.0 * std[1] && qxx.terms[1] > 0.0,
        "c1 {} vs {slope} (u {})",
        qxx.terms[1],
        std[1]
    );
    let at_30 = section.model.evaluate_parameters(30.0).unwrap();
    assert_eq!(at_30.len(), 30);
    assert!((at_30[12] - k2_at(30.0)).abs() <= 3.0 * std[0] + 10.0 * std[1]);
    // The certificate and the passport show the second-order models.
    let mut cert = common::thermal_certificate(None);
    cert.report = section.temperatures[1].report.clone();
    cert.thermal = Some(section);
    let html = certificate_html(&cert).unwrap();
    assert!(html.contains("id=\"thermal-models-q\""));
    assert!(html.contains("<td>Qx.xx</td>"));
    let text = passport_text(&cert);
    let (degree, rows) = model_rows(&text, "Qx.xx");
    assert!(degree >= 1, "{degree}");
    assert_eq!(rows[0].3, "V/g²", "{rows:?}");
}

/// A set point no polynomial explains (U0z jumps by 200 uV at 30 C alone, of five set points)
/// is missed, and the model's warning names that set point and by how much: the check above
/// has a miss to excuse here, and fails if the warning stops naming it.
#[test]
fn a_set_point_no_polynomial_explains_is_named_in_its_models_warning() {
    use trical_solver::simulate::typical_block;
    use trical_solver::{Coefficients, SolveOptions, SolverKind, TestPlan};
    let plan = TestPlan::standard();
    let block_at = |t: f64| {
        let mut u0 = typical_block().u0_array();
        u0[0] += 30e-6 * (t - 20.0);
        if t == 30.0 {
            u0[2] += 200e-6;
        }
        Coefficients::new(u0, typical_block().k_rows())
    };
    let results = sweep_on_one_stand(
        &plan,
        43,
        &[0.0, 10.0, 20.0, 30.0, 40.0],
        block_at,
        SolverKind::ClosedForm,
        &SolveOptions::default(),
    );
    let section = ThermalSection::fit(results, &ThermalOptions::default()).unwrap();
    let u0z = &section.model.models[2];
    let misses: Vec<(f64, f64)> = u0z
        .residuals
        .iter()
        .zip(&section.model.points)
        .map(|(e, p)| (p.temperature_c, (e / p.std.unwrap()[2]).abs()))
        .filter(|(_, z)| *z > 3.0)
        .collect();
    assert!(
        misses.iter().any(|(t, _)| *t == 30.0),
        "the jump at 30 C is missed: {misses:?} ({:?})",
        u0z.warnings
    );
    assert_each_miss_is_warned(u0z, &misses);
}

/// Every set point a model misses by more than 3 u (`misses`: its temperature and the miss in
/// u) is named in the model's "not explained" warning: a warning about something else (an
/// unchecked degree, say) does not excuse a miss.
fn assert_each_miss_is_warned(m: &trical_solver::thermal::CoefficientModel, misses: &[(f64, f64)]) {
    for (temperature_c, z) in misses {
        let named = format!("{temperature_c} C by {z:.1} u");
        assert!(
            m.warnings
                .iter()
                .any(|w| w.starts_with("not explained") && w.contains(&named)),
            "{}: misses {temperature_c} C by {z:.1} u and no warning names it ({:?}; {})",
            m.name,
            m.warnings,
            m.choice
        );
    }
}

/// One set point's readings at `t` C solved by `solver` into the sweep's result at that point.
fn set_point_result(
    t: f64,
    readings: &[trical_solver::Reading],
    solver: trical_solver::SolverKind,
    options: &trical_solver::SolveOptions,
) -> trical_report::TemperatureResult {
    let solution = trical_solver::solve(solver.estimator().as_ref(), readings, options).unwrap();
    trical_report::TemperatureResult {
        set_point_c: t,
        temperature_c: t,
        temperature_std_c: None,
        report: trical_solver::report::SolutionReport::new(&solution, readings, 9.80665).unwrap(),
    }
}

/// A temperature sweep on one stand, its errors drawn once from `seed`: at each set point the
/// block `block_at(t)` measured on `plan` (the same generator, on from the stand's draw) and
/// solved by `solver` into that point's result.
fn sweep_on_one_stand(
    plan: &trical_solver::TestPlan,
    seed: u64,
    set_points_c: &[f64],
    block_at: impl Fn(f64) -> trical_solver::Coefficients,
    solver: trical_solver::SolverKind,
    options: &trical_solver::SolveOptions,
) -> Vec<trical_report::TemperatureResult> {
    use rand_chacha::rand_core::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let stand = trical_solver::simulate::BenchErrorMagnitudes::seed().sample_test(
        trical_solver::simulate::typical_block(),
        &plan.mountings(),
        true,
        &mut rng,
    );
    set_points_c
        .iter()
        .map(|&t| {
            let mut test = stand.clone();
            test.truth = block_at(t);
            let readings = test.readings(plan, &mut rng);
            set_point_result(t, &readings, solver, options)
        })
        .collect()
}
