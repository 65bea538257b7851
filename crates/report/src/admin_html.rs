//! The certificate's ISO/IEC 17025 clause 7.8 sections in HTML: the certificate block
//! (id, status, laboratory, customer, item, dates), the method with its deviations, the
//! conditions and traceability, the statements, and the correlation matrix of the
//! uncertainty section. Every string is escaped by [`Html::text`].

use std::fmt::Write as _;

use trical_solver::report::SolutionReport;

use crate::admin::{DECISION_RULE, ITEM_ONLY_STATEMENT, TRACEABILITY_STATEMENT};
use crate::certificate::Certificate;
use crate::markup::Html;

/// A value, or "not stated" for an empty one (a certificate shows what is missing).
fn or_not_stated(text: &str) -> &str {
    if text.trim().is_empty() {
        "not stated"
    } else {
        text
    }
}

/// The certificate id as CSS string content: only the characters an id is made of, so that
/// nothing in it can end the string or the style sheet.
pub(crate) fn css_safe(text: &str) -> String {
    text.chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ':' | ' '))
        .collect()
}

/// The print layout: the certificate id and DRAFT on every page, page x of y.
pub(crate) fn page_style(cert: &Certificate) -> String {
    let id = css_safe(&cert.certificate_id());
    let status = if cert.is_draft() {
        "DRAFT: not approved"
    } else {
        ""
    };
    format!(
        "@page {{ size: A4; margin: 16mm 14mm 16mm 14mm;\n  \
         @top-left {{ content: \"{status}\"; font-size: 10px; color: #b3261e; font-weight: 700; }}\n  \
         @top-right {{ content: \"Certificate {id}\"; font-size: 9px; }}\n  \
         @bottom-right {{ content: \"Page \" counter(page) \" of \" counter(pages); font-size: 9px; }}\n}}\n"
    )
}

/// The id line and, for a draft, the DRAFT banner, under the title.
pub(crate) fn heading(h: &mut Html, cert: &Certificate) {
    h.raw("<p class=\"certificate-id\" id=\"certificate-id\">Certificate ");
    h.text(&cert.certificate_id());
    if let Some(replaced) = &cert.admin.replaces {
        h.text(&format!(" (replaces certificate {replaced})"));
    }
    h.raw("</p>\n");
    if cert.is_draft() {
        h.raw("<p class=\"draft\" id=\"draft\">DRAFT: this certificate is not approved and ");
        h.raw("is not issued (trical approve RUN --by NAME approves it).</p>\n");
    }
}

/// The certificate block: id, status, laboratory, customer, item, dates.
pub(crate) fn administration(h: &mut Html, cert: &Certificate) {
    let admin = &cert.admin;
    let lab = &admin.laboratory;
    h.raw("<section id=\"administration\">\n<h2>Certificate</h2>\n<table class=\"kv\">\n");
    h.kv("Certificate id", &cert.certificate_id());
    if let Some(replaced) = &admin.replaces {
        h.kv("Replaces certificate", replaced);
    }
    match &admin.approval {
        Some(a) => {
            h.kv("Status", "Approved");
            h.kv(
                "Approved by",
                &format!("{} at {}", or_not_stated(&a.by), a.at_utc),
            );
        }
        None => h.kv("Status", "DRAFT: not approved, not issued"),
    }
    h.kv(
        "Date of issue",
        cert.issue_date().as_deref().unwrap_or("not issued (draft)"),
    );
    if lab.name.is_empty() {
        h.kv(
            "Laboratory",
            "not configured (the [lab] section of tricald's configuration)",
        );
    } else {
        h.kv("Laboratory", &lab.name);
    }
    let address: Vec<&str> = [&lab.street, &lab.post_code, &lab.city, &lab.country_code]
        .into_iter()
        .map(String::as_str)
        .filter(|s| !s.is_empty())
        .collect();
    h.kv("Address", or_not_stated(&address.join(", ")));
    if !lab.email.is_empty() {
        h.kv("E-mail", &lab.email);
    }
    h.kv(
        "Accreditation",
        admin
            .laboratory
            .accreditation_id
            .as_deref()
            .unwrap_or("none stated"),
    );
    h.kv(
        "Place of calibration",
        if lab.performed_at.is_empty() {
            "the laboratory"
        } else {
            &lab.performed_at
        },
    );
    match &admin.customer {
        Some(c) => {
            h.kv("Customer", or_not_stated(&c.name));
            h.kv("Customer's address", or_not_stated(&c.address));
            h.kv("Order reference", or_not_stated(&c.order_reference));
        }
        None => h.kv("Customer", "in-house calibration (the laboratory itself)"),
    }
    h.kv("Item", "Triaxial block of navigation accelerometers");
    h.kv("Manufacturer", or_not_stated(&admin.item.manufacturer));
    h.kv("Model", or_not_stated(&admin.item.model));
    h.kv("Serial number", &cert.unit_serial);
    h.kv("Condition", or_not_stated(&admin.item.condition));
    h.kv(
        "Date of receipt",
        admin.receipt_date.as_deref().unwrap_or("not stated"),
    );
    let (begin, end) = cert.performance_dates();
    h.kv(
        "Calibration performed",
        &if begin == end {
            begin
        } else {
            format!("{begin} to {end}")
        },
    );
    h.raw("</table>\n</section>\n");
}

/// How the stops settled, when the daemon judged it from the readings: the criterion, the
/// settle times, and how many stops did not settle (`None` for a fixed settle time).
pub(crate) fn settling_statement(readings: &[trical_solver::Reading]) -> Option<String> {
    let settled: Vec<_> = readings.iter().filter_map(|r| r.settling).collect();
    if settled.is_empty() {
        return None;
    }
    let times = settled.iter().map(|s| s.settle_s);
    let (min, max) = times.fold((f64::MAX, 0.0f64), |(lo, hi), t| (lo.min(t), hi.max(t)));
    let unsettled = settled.iter().filter(|s| !s.settled).count();
    Some(format!(
        "Settling: each stop was read from the end of its move until an exponential fitted to \
         each channel's approach (every time constant the readings allow, up to the configured \
         slowest) bounded the transient left, at three standard uncertainties, below a tenth of the \
         standard error of the stop's mean; the mean was then averaged from fresh readings to \
         its target standard error. Settle times {min:.1} s to {max:.1} s over {} stops; {}.",
        settled.len(),
        match unsettled {
            0 => "every stop settled".to_string(),
            n => format!("{n} did not settle within the limit (listed below)"),
        }
    ))
}

/// The method, with every deviation from it.
pub(crate) fn method(h: &mut Html, cert: &Certificate) {
    let report = &cert.report;
    h.raw("<section id=\"method\">\n<h2>Method</h2>\n<p>");
    h.text(&format!(
        "The eight-point, triple-pass test of a triaxial accelerometer block on a one-axis \
         rotary stand (method.md): plan {} ({} stops), estimator {}, model {}{}. The input \
         acceleration is local gravity; the coefficients are those of the model U = U0 + K a \
         with a in units of local g.",
        cert.plan_name,
        cert.readings.len(),
        report.solver,
        report.model,
        if report.coefficients.second_order_v_per_g2.is_some() {
            " (with the second-order terms of the IEEE Std 1293 model)"
        } else {
            ""
        }
    ));
    h.raw("</p>\n");
    if let Some(text) = settling_statement(&cert.readings) {
        h.raw("<p id=\"settling\">");
        h.text(&text);
        h.raw("</p>\n");
    }
    let mut deviations: Vec<String> = cert.admin.deviations.clone();
    if !report.excluded.is_empty() {
        let rows: Vec<String> = report.excluded.iter().map(|r| r.to_string()).collect();
        deviations.push(format!(
            "Rows excluded from the solution: {}.",
            rows.join(", ")
        ));
    }
    if !report.outliers.is_empty() {
        let rows: Vec<String> = report.outliers.iter().map(|r| r.to_string()).collect();
        deviations.push(format!("Rows flagged as outliers: {}.", rows.join(", ")));
    }
    h.raw("<h3>Deviations from the method</h3>\n<ul id=\"deviations\">\n");
    if deviations.is_empty() {
        h.raw("<li>None.</li>\n");
    }
    for d in &deviations {
        h.raw("<li>");
        h.text(d);
        h.raw("</li>\n");
    }
    h.raw("</ul>\n</section>\n");
}

/// The conditions that influence the result, and each instrument's traceability.
pub(crate) fn conditions_and_traceability(h: &mut Html, cert: &Certificate) {
    h.raw("<section id=\"traceability\">\n<h2>Conditions and traceability</h2>\n");
    h.raw("<table class=\"kv\">\n");
    match cert.block_temperature_c() {
        Some((min, mean, max)) => h.kv(
            "Block temperature",
            &format!("min {min:.2} °C, mean {mean:.2} °C, max {max:.2} °C over the stops"),
        ),
        None => h.kv("Block temperature", "not recorded"),
    }
    if let Some(section) = &cert.thermal {
        let set: Vec<String> = section
            .temperatures
            .iter()
            .map(|t| format!("{:.1} °C", t.set_point_c))
            .collect();
        h.kv("Chamber set points", &set.join(", "));
    }
    h.kv("Local g", &cert.site);
    h.raw("</table>\n");
    h.raw("<table id=\"instruments\">\n<tr><th>Instrument</th><th>Identity</th>");
    h.raw("<th>Calibration certificate</th><th>Calibrated by</th><th>Due</th></tr>\n");
    let start = cert.performance_dates().0;
    let mut roles: Vec<(&str, &str)> = cert
        .instruments
        .iter()
        .map(|(r, i)| (r.as_str(), i.as_str()))
        .collect();
    for t in &cert.admin.traceability {
        if !roles.iter().any(|(r, _)| *r == t.role) {
            roles.push((&t.role, &t.identity));
        }
    }
    for (role, identity) in &roles {
        let trace = cert.admin.traceability.iter().find(|t| t.role == *role);
        h.raw("<tr>");
        h.cell(role);
        h.cell(identity);
        h.cell(or_not_stated(trace.map_or("", |t| &t.certificate_id)));
        h.cell(or_not_stated(trace.map_or("", |t| &t.calibrated_by)));
        match trace.filter(|t| !t.due_date.is_empty()) {
            Some(t) if t.overdue_on(&start) => {
                h.raw("<td class=\"fail\">");
                h.text(&format!("{} OVERDUE", t.due_date));
                h.raw("</td>");
            }
            Some(t) => h.cell(&t.due_date),
            None => h.cell("not stated"),
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n");
    for t in cert.overdue_instruments() {
        h.raw("<p class=\"warning overdue\">");
        h.text(&format!(
            "Warning: the {} ({}) was past its calibration due date ({}) when the calibration \
             was performed ({start}).",
            t.role, t.identity, t.due_date
        ));
        h.raw("</p>\n");
    }
    h.raw("<p class=\"muted\">");
    h.text(TRACEABILITY_STATEMENT);
    h.raw("</p>\n</section>\n");
}

/// The statements: the item-only statement, the decision rule, the uncertainty wording.
pub(crate) fn statements(h: &mut Html, cert: &Certificate) {
    h.raw("<section id=\"statements\">\n<h2>Statements</h2>\n<ul>\n<li id=\"item-only\">");
    h.text(ITEM_ONLY_STATEMENT);
    h.raw("</li>\n<li id=\"decision-rule\">");
    h.text(DECISION_RULE);
    h.raw("</li>\n<li id=\"gum\">");
    h.text(
        "The reported expanded uncertainty of measurement is stated as the standard \
         uncertainty of measurement multiplied by the coverage factor k stated with it, which \
         for the distribution stated corresponds to the coverage probability stated \
         (JCGM 100:2008, GUM). The standard uncertainty was determined in accordance with the \
         GUM from the readings (type A) and the bench's tolerances (type B).",
    );
    h.raw("</li>\n");
    if cert.is_draft() {
        h.raw("<li class=\"warning\">This is a DRAFT: it is not approved.</li>\n");
    }
    h.raw("</ul>\n</section>\n");
}

/// The correlation matrix of the 12 coefficients, from the GUM budget.
pub(crate) fn correlation(h: &mut Html, report: &SolutionReport) {
    let Some(u) = &report.uncertainty else {
        return;
    };
    let n = trical_solver::model::COEFFICIENT_NAMES.len();
    if u.correlation.len() < n {
        return;
    }
    h.raw("<h3>Correlation matrix of the coefficients</h3>\n");
    h.raw("<table id=\"correlation\" class=\"compact\">\n<tr><th></th>");
    for name in trical_solver::model::COEFFICIENT_NAMES {
        let _ = write!(h.0, "<th class=\"num\">{name}</th>");
    }
    h.raw("</tr>\n");
    for (i, name) in trical_solver::model::COEFFICIENT_NAMES.iter().enumerate() {
        let _ = write!(h.0, "<tr><th>{name}</th>");
        for j in 0..n {
            h.num(&format!("{:+.3}", u.correlation[i][j]));
        }
        h.raw("</tr>\n");
    }
    h.raw("</table>\n<p class=\"muted\">");
    h.text(
        "r_ij = u(i, j) / (u(i) u(j)) of the combined covariance (type A and B); the DCC \
         (dcc.xml) holds the covariance itself.",
    );
    h.raw("</p>\n");
}
