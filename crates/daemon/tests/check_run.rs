//! A check run (method.md section 5): after a calibration, the block tilted on the platform at
//! the four check angles, `|a|` by the unit's latest coefficients against the admissible band.

mod common;

use std::time::Duration;

use common::{bench, client, config, config_text, daemon, operate, Stand};
use tonic::Code;
use trical_proto::v1 as pb;

fn start(plan: &str, unit: &str) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: "test".into(),
        plan: plan.into(),
        solver: String::new(),
        notes: String::new(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_check_run_uses_the_units_latest_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;

    let e = api.start_run(start("check", "SN-C")).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message().contains("no completed calibration"),
        "{}",
        e.message()
    );

    // Two calibrations of the unit: the check must take the later one's coefficients.
    let mut calibrations = Vec::new();
    for _ in 0..2 {
        let calibration = api
            .start_run(start("standard", "SN-C"))
            .await
            .unwrap()
            .into_inner();
        tokio::time::timeout(
            Duration::from_secs(120),
            operate(client(&daemon).await, bench.clone(), calibration.id.clone()),
        )
        .await
        .unwrap();
        calibrations.push(calibration);
    }
    assert_ne!(calibrations[0].id, calibrations[1].id);
    let calibration = &calibrations[1];
    let check = api
        .start_run(start("check", "SN-C"))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(check.stops_total, 4);
    let events = tokio::time::timeout(
        Duration::from_secs(60),
        operate(client(&daemon).await, bench.clone(), check.id.clone()),
    )
    .await
    .unwrap();
    assert!(events.iter().any(|e| matches!(&e.kind, Some(pb::run_event::Kind::Prompt(p)) if p.kind == "mount_check" && p.target_deg == 30.0)));
    let result = common::get_result(&mut api, check.id.clone()).await;
    assert_eq!(result.coefficients_from_run, calibration.id);
    let gravity = result.gravity_check.unwrap();
    assert_eq!(gravity.magnitude_g.len(), 4);
    assert!(gravity.pass, "{gravity:?}");
    assert!(
        gravity.worst_deviation_g < 5e-5,
        "{}",
        gravity.worst_deviation_g
    );
    // The four check attitudes really differ: the block was tilted and turned.
    let readings = trical_readings::parse(
        std::fs::read(
            dir.path()
                .join("data/runs")
                .join(&check.id)
                .join("readings.csv"),
        )
        .unwrap()
        .as_slice(),
    )
    .unwrap()
    .readings;
    let angles: Vec<f64> = readings.iter().map(|r| r.phi_set_deg).collect();
    assert_eq!(angles, vec![45.0, 135.0, 225.0, 315.0]);
    // Y sees sin(30 deg) cos(phi) = +-0.35 g in the tilted attitude.
    let u0_y = bench.truth().coefficients.u0_v[1];
    assert!(
        readings.iter().all(|r| (r.u_v[1] - u0_y).abs() > 0.3),
        "{readings:?}"
    );
    daemon.shutdown().await;
}
