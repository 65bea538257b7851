//! A full standard run on the simulated bench, for both stand kinds, through the real gRPC
//! server and the real drivers over ptys: 54 stops, coefficients near the sim's truth, the
//! result retrievable, the readings exportable byte for byte.

mod common;

use common::{bench, client, config, config_text, daemon, operate, Stand};
use trical_proto::v1 as pb;

async fn full_standard_run(stand: Stand) {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), stand);
    let config = config(dir.path(), &config_text(stand, ""));
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-001".into(),
            operator: "test".into(),
            plan: "standard".into(),
            solver: String::new(),
            notes: String::new(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(run.stops_total, 54);
    let events = tokio::time::timeout(
        std::time::Duration::from_secs(120),
        operate(client(&daemon).await, bench.clone(), run.id.clone()),
    )
    .await
    .expect("the run ends within two minutes");

    let done = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(
        done.state(),
        pb::RunState::Completed,
        "{:?}",
        done.last_fault
    );
    assert_eq!(done.stops_done, 54);
    // Identities: the meters' own; the readout, whose protocol has none, says so.
    assert_eq!(done.instruments["dmm_x"], "HEWLETT-PACKARD,34401A,0,11-5-2");
    assert_eq!(
        done.instruments["readout"],
        "no identity command (readout-nd28x)"
    );
    let bench_info = api
        .get_bench(pb::GetBenchRequest {})
        .await
        .unwrap()
        .into_inner();
    let readout = bench_info
        .instruments
        .iter()
        .find(|i| i.role == "readout")
        .unwrap();
    assert_eq!(readout.identity, "no identity command (readout-nd28x)");
    let recorded = events
        .iter()
        .filter(|e| matches!(e.kind, Some(pb::run_event::Kind::StopRecorded(_))))
        .count();
    assert_eq!(recorded, 54);
    // Sequence numbers 1..n without a gap.
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e.seq, i as u64 + 1);
    }

    let result = common::get_result(&mut api, run.id.clone()).await;
    assert_eq!(result.solver, "closed-form");
    let truth = bench.truth().coefficients.to_array();
    let got = result.coefficients.unwrap();
    let values: Vec<f64> = got
        .u0_v
        .iter()
        .chain(got.k_v_per_g.iter())
        .copied()
        .collect();
    assert_eq!(
        values.len(),
        truth.len(),
        "3 offsets and 9 scale/cross terms"
    );
    for (i, (g, t)) in values.iter().zip(truth).enumerate() {
        assert!((g - t).abs() < 3e-5, "coefficient {i}: {g} vs {t}");
    }
    assert!(result.gravity_check.unwrap().pass);
    // The DCC beside the certificate validates against the PTB schema.
    trical_testkit::dcc::validate_dcc(
        &config
            .storage
            .data_dir
            .join("runs")
            .join(&run.id)
            .join("dcc.xml"),
    );

    let mut export = api
        .export_readings(pb::ExportReadingsRequest {
            run_id: run.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let mut bytes = Vec::new();
    while let Some(chunk) = export.message().await.unwrap() {
        bytes.extend(chunk.data);
    }
    let on_disk = std::fs::read(
        dir.path()
            .join("data/runs")
            .join(&run.id)
            .join("readings.csv"),
    )
    .unwrap();
    assert_eq!(bytes, on_disk);
    assert_eq!(
        trical_readings::parse(bytes.as_slice())
            .unwrap()
            .readings
            .len(),
        54
    );

    // Another estimator on the same journal, without measuring again.
    let resolved = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: "least-squares".into(),
            model: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(resolved.solver, "least-squares");
    assert!(resolved.std.unwrap().k_v_per_g[0] > 0.0);
    // The second-order model: refused by the closed form with the reason, solved by least
    // squares.
    let refused = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: "closed-form".into(),
            model: "second-order".into(),
        })
        .await
        .unwrap_err();
    assert!(
        refused
            .message()
            .contains("closed-form estimator has the linear model only"),
        "{refused:?}"
    );
    let second = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: "least-squares".into(),
            model: "second-order".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(second.solver, "least-squares");
    let bad = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: "least-squares".into(),
            model: "cubic".into(),
        })
        .await
        .unwrap_err();
    assert!(bad.message().contains("model"), "{bad:?}");
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_standard_run_on_a_manual_head() {
    full_standard_run(Stand::Manual).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_standard_run_on_a_motorised_stage() {
    full_standard_run(Stand::Motorised).await;
}

/// The `[lab]` of the certificate tests: the readout's calibration was due long ago.
const LAB: &str = r#"
[lab]
name = "Inertial Sensors Laboratory"
city = "Kyiv"
country_code = "UA"
accreditation_id = "NAAU 2-0001"
certificate_prefix = "ISL"
[lab.calibrations.dmm_x]
certificate_id = "UMTS-V-1"
calibrated_by = "Ukrmetrteststandard"
due_date = "2099-12-31"
[lab.calibrations.readout]
certificate_id = "UMTS-A-7"
calibrated_by = "Ukrmetrteststandard"
due_date = "2001-01-31"
"#;

/// The events of a run after `after_seq`, to the end of the stream.
async fn events_of(
    api: &mut trical_proto::v1::bench_client::BenchClient<tonic::transport::Channel>,
    run_id: &str,
    after_seq: u64,
) -> Vec<pb::RunEvent> {
    let mut stream = api
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.to_string(),
            after_seq,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut events = Vec::new();
    while let Some(e) = tokio::time::timeout(std::time::Duration::from_secs(30), stream.message())
        .await
        .expect("the history streams")
        .unwrap()
    {
        events.push(e);
    }
    events
}

/// A calibration's certificate from StartRun to approval and re-solve (ISO/IEC 17025 clause
/// 7.8): a DRAFT with the lab, customer and item; approved by name (recorded in run.json and
/// the events); a re-solve after approval makes a new certificate citing the old, which stays
/// on disk. Every dcc.xml validates against the PTB schema and holds the result's values.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_certificate_is_a_draft_until_approved_and_a_resolve_replaces_it() {
    use trical_testkit::dcc::{validate_dcc, xpath};
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let config = config(dir.path(), &config_text(Stand::Manual, LAB));
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let request = pb::StartRunRequest {
        unit_serial: "SN-CERT".into(),
        operator: "O. Kovalenko".into(),
        plan: "standard".into(),
        customer: "Yuzhnoye Design Office".into(),
        customer_address: "Kryvorizka St. 3, Dnipro".into(),
        order_reference: "PO-77/25".into(),
        manufacturer: "Arsenal".into(),
        item_model: "BA-3".into(),
        condition: "no visible damage".into(),
        receipt_date: "2025-02-27".into(),
        ..Default::default()
    };
    let bad = api
        .start_run(pb::StartRunRequest {
            receipt_date: "27.02.2025".into(),
            ..request.clone()
        })
        .await
        .unwrap_err();
    assert_eq!(bad.code(), tonic::Code::InvalidArgument);
    assert!(bad.message().starts_with("receipt_date:"), "{bad:?}");
    let run = api.start_run(request).await.unwrap().into_inner();
    tokio::time::timeout(
        std::time::Duration::from_secs(120),
        operate(client(&daemon).await, bench.clone(), run.id.clone()),
    )
    .await
    .expect("the run ends within two minutes");

    let run_dir = config.storage.data_dir.join("runs").join(&run.id);
    let draft_id = format!("ISL-{}", run.id);
    let result = common::get_result(&mut api, run.id.clone()).await;
    assert_eq!(result.certificate_id, draft_id);
    assert!(result.approved_by.is_empty());
    let cert: trical_report::Certificate = serde_json::from_str(&result.certificate_json).unwrap();
    assert!(cert.is_draft());
    assert_eq!(cert.admin.item.model, "BA-3");

    // The draft's DCC: valid, its values the result's, the lab's, the customer's.
    let dcc = run_dir.join("dcc.xml");
    validate_dcc(&dcc);
    let text = |expr: &str| xpath(&dcc, &format!("string({expr})"));
    assert_eq!(text("//*[local-name()='uniqueIdentifier']"), draft_id);
    assert_eq!(
        text("//*[local-name()='customer']/*[local-name()='name']/*"),
        "Yuzhnoye Design Office"
    );
    assert_eq!(text("//*[local-name()='receiptDate']"), "2025-02-27");
    assert_eq!(text("//*[local-name()='issueDate']"), "");
    let report: serde_json::Value = serde_json::from_str(&result.report_json).unwrap();
    let u0x: f64 =
        text("(//*[local-name()='result'][@refType='trical_U0x'])[1]//*[local-name()='value']")
            .parse()
            .unwrap();
    assert_eq!(u0x, report["coefficients"]["u0_v"][0].as_f64().unwrap());
    let kxx: f64 =
        text("(//*[local-name()='result'][@refType='trical_Kxx'])[1]//*[local-name()='value']")
            .parse()
            .unwrap();
    let g = report["g_mps2"].as_f64().unwrap();
    let kxx_json = report["coefficients"]["k_v_per_g"][0][0].as_f64().unwrap();
    assert!(
        (kxx * g - kxx_json).abs() < 1e-14,
        "{kxx} * {g} vs {kxx_json}"
    );
    // The readout was past due when the run started: a warning, on the DCC and the page.
    assert_eq!(
        text("count(//*[local-name()='statement'][contains(*[local-name()='name']/*, 'past its calibration')])"),
        "1"
    );
    let html = std::fs::read_to_string(run_dir.join("report.html")).unwrap();
    for needle in [
        "id=\"draft\"",
        "Inertial Sensors Laboratory",
        "NAAU 2-0001",
        "Yuzhnoye Design Office",
        "PO-77/25",
        "2001-01-31 OVERDUE",
        "UMTS-V-1",
    ] {
        assert!(html.contains(needle), "the draft lacks {needle:?}");
    }

    // Approval: named, recorded, re-rendered; once only.
    let empty = api
        .approve(pb::ApproveRequest {
            run_id: run.id.clone(),
            by: " ".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(empty.code(), tonic::Code::InvalidArgument);
    let approved = api
        .approve(pb::ApproveRequest {
            run_id: run.id.clone(),
            by: "I. Petrenko".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(approved.certificate_id, draft_id);
    assert_eq!(approved.approved_by, "I. Petrenko");
    let again = api
        .approve(pb::ApproveRequest {
            run_id: run.id.clone(),
            by: "Someone Else".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(again.code(), tonic::Code::FailedPrecondition);
    assert!(
        again.message().contains("approved already (by I. Petrenko"),
        "{again:?}"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(meta["approvals"][0]["by"], "I. Petrenko");
    assert_eq!(meta["approvals"][0]["certificate_id"], draft_id.as_str());
    // The watch of the run ends at its terminal state; the approval comes after it.
    let events = events_of(&mut api, &run.id, 0).await;
    let completed = events.last().expect("the run's events").seq;
    assert!(matches!(
        events.last().unwrap().kind,
        Some(pb::run_event::Kind::StateChanged(s)) if s == pb::RunState::Completed as i32
    ));
    let events = events_of(&mut api, &run.id, completed).await;
    assert!(events.iter().any(|e| matches!(&e.kind,
        Some(pb::run_event::Kind::Approved(t)) if *t == format!("{draft_id} by I. Petrenko"))));
    validate_dcc(&dcc);
    assert_eq!(
        text("//*[local-name()='issueDate']"),
        &approved.approved_utc[..10]
    );
    assert_eq!(
        text("count(//*[local-name()='statement'][*[local-name()='name']/*='DRAFT'])"),
        "0"
    );
    let html = std::fs::read_to_string(run_dir.join("report.html")).unwrap();
    assert!(!html.contains("id=\"draft\""));
    assert!(html.contains("I. Petrenko at "));

    // A re-solve after approval: a new certificate, citing the approved one, which is kept.
    let resolved = api
        .resolve(pb::ResolveRequest {
            run_id: run.id.clone(),
            solver: "least-squares".into(),
            model: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let new_id = format!("{draft_id}-R1");
    assert_eq!(resolved.certificate_id, new_id);
    assert!(
        resolved.approved_by.is_empty(),
        "the new certificate is a draft"
    );
    let kept = run_dir.join("certificates").join(&draft_id).join("dcc.xml");
    validate_dcc(&kept);
    assert_eq!(
        xpath(&kept, "string(//*[local-name()='uniqueIdentifier'])"),
        draft_id
    );
    assert_eq!(
        xpath(&kept, "string(//*[local-name()='respPerson'][*[local-name()='mainSigner']='true']//*[local-name()='content'])"),
        "I. Petrenko"
    );
    validate_dcc(&dcc);
    assert_eq!(text("//*[local-name()='uniqueIdentifier']"), new_id);
    assert_eq!(
        text("//*[local-name()='replacedUniqueIdentifier']"),
        draft_id
    );
    let resolved_json: serde_json::Value = serde_json::from_str(&resolved.report_json).unwrap();
    let u0x: f64 =
        text("(//*[local-name()='result'][@refType='trical_U0x'])[1]//*[local-name()='value']")
            .parse()
            .unwrap();
    assert_eq!(
        u0x,
        resolved_json["coefficients"]["u0_v"][0].as_f64().unwrap()
    );
    let approved_again = api
        .approve(pb::ApproveRequest {
            run_id: run.id.clone(),
            by: "I. Petrenko".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(approved_again.certificate_id, new_id);
    daemon.shutdown().await;
}
