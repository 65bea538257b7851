//! Temperature runs over a simulated chamber (Watlow F4 Modbus RTU on its own pty): a sweep
//! soaks at each set point and fits the temperature models, which match the simulated block's
//! temperature coefficients; a restart mid-sweep resumes at the right set point after a new
//! soak; a chamber that never settles fails the run cleanly; corrupted Modbus replies are
//! survived; the notification hook hears the run.

mod common;

use std::sync::Arc;
use std::time::Duration;

use trical_proto::v1 as pb;
use trical_sim::{Fault, Role};

use common::thermal::{daemon, sweep_request, thermal_bench, thermal_config, thermal_config_with};
use common::{client, operate, operate_from, wait_for_state, wait_for_stops};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_serpentine_sweep_fits_the_blocks_temperature_coefficients() {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let heard = dir.path().join("notified.jsonl");
    let notify = format!(
        "[notify]\ncommand = [\"sh\", \"-c\", \"cat >> {}\"]\n",
        heard.display()
    );
    let config = thermal_config(dir.path(), 20.0, &notify);
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let set_points = [0.0, 20.0, 45.0];
    // The default order: serpentine.
    let run = api
        .start_run(pb::StartRunRequest {
            order: String::new(),
            ..sweep_request("SN-T1", &set_points)
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(run.stops_total, 3 * 54);
    assert_eq!(run.set_points_c, set_points);
    assert_eq!(run.order, "serpentine");
    assert!(run.estimated_duration_s > 0.0);
    // A few corrupted chamber replies on the way: retried, never fatal.
    bench
        .inject(Fault::CorruptCrc {
            role: Role::Chamber,
            count: 2,
        })
        .unwrap();
    let events = operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    let done = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(done.stops_done, 162);
    // The corrupted replies were really sent (and the run got through them).
    assert_eq!(bench.remaining_faults(Role::Chamber).corrupt_crc, 0);

    // The soak events read as sentences (no run of blanks from a format gone wrong).
    for e in &events {
        if let Some(pb::run_event::Kind::Soak(text)) = &e.kind {
            assert!(!text.contains("  "), "{text:?}");
        }
    }
    assert!(events.iter().any(|e| matches!(&e.kind,
        Some(pb::run_event::Kind::Soak(t)) if t.contains("C for ") && t.ends_with(" s"))));

    // One mounting prompt per mounting, and a soak at each set point of each mounting.
    let mounts = events
        .iter()
        .filter(|e| matches!(&e.kind, Some(pb::run_event::Kind::Prompt(p)) if p.kind == "mount"))
        .count();
    assert_eq!(mounts, 2);
    let soaked = events
        .iter()
        .filter(
            |e| matches!(&e.kind, Some(pb::run_event::Kind::Soak(t)) if t.starts_with("soaked")),
        )
        .count();
    assert_eq!(soaked, 6, "M1 and M2 each at three set points");
    // Serpentine: M2 starts where M1 ended (45 C) and goes back down.
    let soaked_at: Vec<&str> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Soak(t)) if t.starts_with("soaked at ") => {
                t.strip_prefix("soaked at ")?.split(' ').next()
            }
            _ => None,
        })
        .collect();
    assert_eq!(soaked_at, ["0", "20", "45", "45", "20", "0"]);
    // The ETA: every recorded stop carries one; with soaks ahead it is more than the stops
    // left at the session's pace; at the last stop nothing is left.
    let etas: Vec<f64> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::StopRecorded(r)) => Some(r.run_eta_s),
            _ => None,
        })
        .collect();
    assert_eq!(etas.len(), 162);
    assert!(etas[..161].iter().all(|&t| t > 0.0), "{etas:?}");
    assert_eq!(etas[161], 0.0);
    // After the first set point, five soaks of at least soak_min_s (0.5 s) are still ahead.
    assert!(
        etas[26] > 5.0 * 0.5,
        "ETA {} s with five soaks ahead",
        etas[26]
    );
    assert!(events.iter().any(|e| matches!(&e.kind,
        Some(pb::run_event::Kind::Soak(t)) if t.starts_with("soaked at 0 C") && t.ends_with(" to go"))));

    // Every stop carries the block's temperature, near its set point.
    let readings = run_readings(&config, &run.id);
    assert_eq!(readings.len(), 162);
    for (i, r) in readings.iter().enumerate() {
        // 27 stops per set point; M2's 81 stops at the set points in reverse.
        let k = (i % 81) / 27;
        let set_point = set_points[if i < 81 { k } else { 2 - k }];
        let t = r.temperature_c.unwrap();
        assert!(
            (t - set_point).abs() <= 0.15,
            "stop {i} at {t} C, set point {set_point}"
        );
    }

    // The models against the simulated block's truth.
    let result = common::get_result(&mut api, run.id.clone()).await;
    let json: serde_json::Value = serde_json::from_str(&result.report_json).unwrap();
    assert_eq!(json["kind"], "thermal");
    let models = json["thermal"]["model"]["models"].as_array().unwrap();
    // One model per coefficient of the linear model, none missing.
    assert_eq!(models.len(), 12, "{models:?}");
    assert_eq!(bench.temperature_model().reference_temperature_c, 20.0);
    assert_slopes_match_truth(&json, &bench);
    // Each point's temperature carries its uncertainty: at least the 0.1 C resolution's.
    let points = json["thermal"]["model"]["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    for p in points {
        let u = p["temperature_std_c"].as_f64().unwrap();
        assert!((0.1 / 12f64.sqrt() - 1e-12..0.1).contains(&u), "{p}");
    }
    // The certificate is stored with the run, with its temperature section.
    let html = std::fs::read_to_string(run_file(&config, &run.id, "report.html")).unwrap();
    assert!(html.contains("id=\"thermal\""));
    // Its DCC validates, with one result per set point and the models after the main one.
    let dcc = config
        .storage
        .data_dir
        .join("runs")
        .join(&run.id)
        .join("dcc.xml");
    trical_testkit::dcc::validate_dcc(&dcc);
    let results = trical_testkit::dcc::xpath(&dcc, "count(//*[local-name()='measurementResult'])");
    assert_eq!(results, "5", "the main result, 3 set points, the models");
    // Each set point's block temperature states its standard uncertainty.
    let temperature_u = trical_testkit::dcc::xpath(
        &dcc,
        "count(//*[local-name()='measurementResult']//*[local-name()='influenceCondition']\
         [*[local-name()='name']/*[local-name()='content']='Block temperature']\
         //*[local-name()='valueStandardMU'])",
    );
    assert_eq!(temperature_u, "3", "one u(T) per set point");

    // The hook heard the prompts and the end.
    daemon.shutdown().await;
    let text = std::fs::read_to_string(&heard).unwrap_or_default();
    let kinds: Vec<String> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["kind"].to_string())
        .collect();
    assert!(
        kinds
            .iter()
            .filter(|k| k.contains("needs_operator"))
            .count()
            >= 2,
        "{text}"
    );
    assert!(kinds.iter().any(|k| k.contains("completed")), "{text}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_mid_sweep_resumes_at_the_right_set_point_after_a_new_soak() {
    restart_mid_sweep("", 0.15).await;
}

/// The same with the rate soak (issue 35): the stops are taken while the block still
/// approaches (so further from the set point), and the joint fit uses every stop once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_mid_sweep_with_the_rate_soak_resumes_and_the_joint_fit_uses_every_stop_once() {
    let json = restart_mid_sweep("soak = \"rate\"", 1.5).await;
    let thermal = &json["thermal"];
    assert!(thermal["joint"].is_object(), "{thermal}");
    let per_set_point: Vec<usize> = thermal["temperatures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            t["report"]["gravity_check"]["attitudes"]
                .as_array()
                .unwrap()
                .len()
        })
        .collect();
    assert_eq!(per_set_point, [54, 54], "each set point's stops, each once");
}

/// A two-set-point sweep stopped mid-way and resumed by a new daemon: the stops after the
/// resume follow a new soak, every stop is recorded once and within `tolerance_c` of its set
/// point. Returns the result's JSON.
async fn restart_mid_sweep(thermal_extra: &str, tolerance_c: f64) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config_with(dir.path(), 20.0, thermal_extra, "");
    let first = daemon(&config, &bench).await;
    let mut api = client(&first).await;
    let set_points = [10.0, 30.0];
    let run = api
        .start_run(sweep_request("SN-T2", &set_points))
        .await
        .unwrap()
        .into_inner();
    let operator = tokio::spawn(operate(api.clone(), Arc::clone(&bench), run.id.clone()));
    // Into the second set point of M1.
    wait_for_stops(&mut api, &run.id, 32, Duration::from_secs(20)).await;
    first.shutdown().await;
    operator.abort();

    let second = daemon(&config, &bench).await;
    let mut api = client(&second).await;
    let paused = common::get_run(&mut api, run.id.clone()).await;
    assert_eq!(paused.state(), pb::RunState::Paused);
    let done_before = paused.stops_done;
    assert!(
        (32..108).contains(&done_before),
        "{done_before} stops before the restart"
    );
    // The set point of the first stop not taken (the shutdown lets the engine finish its
    // stop, so it may have gone on a little).
    let resume_set_point = set_points[(done_before as usize / 27) % 2];
    let events_file = config
        .storage
        .data_dir
        .join("runs")
        .join(&run.id)
        .join("events.jsonl");
    let last_seq = std::fs::read_to_string(&events_file)
        .unwrap()
        .lines()
        .count() as u64;
    api.resume_run(pb::ResumeRunRequest {
        run_id: run.id.clone(),
    })
    .await
    .unwrap();
    let after = operate_from(api.clone(), Arc::clone(&bench), run.id.clone(), last_seq).await;
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    // After the resume, a soak at the second set point comes before the next stop.
    let first_soak = after
        .iter()
        .position(|e| matches!(&e.kind, Some(pb::run_event::Kind::Soak(t)) if t.starts_with(&format!("soaked at {resume_set_point} C"))))
        .unwrap_or_else(|| panic!("no soak at {resume_set_point} C after the resume: {after:?}"));
    let first_stop = after
        .iter()
        .position(|e| matches!(e.kind, Some(pb::run_event::Kind::StopRecorded(_))))
        .unwrap();
    assert!(first_soak < first_stop, "{after:?}");

    // Every stop once, each at its set point.
    let readings = run_readings(&config, &run.id);
    assert_eq!(readings.len(), 108);
    for (i, r) in readings.iter().enumerate() {
        let set_point = set_points[(i / 27) % 2];
        assert!(
            (r.temperature_c.unwrap() - set_point).abs() <= tolerance_c,
            "stop {i}: {r:?}"
        );
    }
    let result = common::get_result(&mut api, run.id.clone()).await;
    second.shutdown().await;
    serde_json::from_str(&result.report_json).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chamber_that_never_settles_fails_the_run_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    // A very slow chamber: it cannot reach 60 C within the limit.
    let bench = thermal_bench(dir.path(), 1e6);
    let config = thermal_config(dir.path(), 0.6, "");
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(sweep_request("SN-T3", &[60.0]))
        .await
        .unwrap()
        .into_inner();
    let events = operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    let failed = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Failed,
        Duration::from_secs(10),
    )
    .await;
    assert!(
        failed.last_fault.contains("did not settle"),
        "{}",
        failed.last_fault
    );
    assert!(failed.last_fault.contains("60 C"), "{}", failed.last_fault);
    assert_eq!(failed.stops_done, 0);
    assert!(events.iter().any(
        |e| matches!(&e.kind, Some(pb::run_event::Kind::Fault(f)) if f.contains("did not settle"))
    ));
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn set_points_without_a_chamber_or_out_of_its_range_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config(dir.path(), 20.0, "");
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    for (points, order, field) in [
        (vec![20.0, 500.0], "mounting-major", "set_points_c"),
        (vec![20.0, 20.0], "mounting-major", "set_points_c"),
        (vec![20.0, 40.0], "sideways", "order"),
    ] {
        let mut request = sweep_request("SN-T4", &points);
        request.order = order.into();
        let status = api.start_run(request).await.unwrap_err();
        assert_eq!(status.code(), tonic::Code::InvalidArgument);
        assert!(status.message().starts_with(field), "{}", status.message());
    }
    daemon.shutdown().await;
}

/// One scrape of `/metrics`, fetched and parsed by Python's `prometheus_client` (the
/// Prometheus project's own parser of the text format), as JSON.
fn scrape(addr: std::net::SocketAddr) -> serde_json::Value {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/common/scrape_metrics.py"
    );
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(format!("http://{addr}/metrics"))
        .output()
        .expect("python3 runs (scripts/install-test-deps.sh installs prometheus_client)");
    assert!(
        out.status.success(),
        "the scrape failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The samples named `name` (a family's `_total`, `_count`, `_bucket`, ... included), with
/// their labels and values, and the type of the family they are in.
fn samples(scrape: &serde_json::Value, name: &str) -> Vec<(serde_json::Value, f64, String)> {
    let mut found = Vec::new();
    for family in scrape["families"].as_object().unwrap().values() {
        for s in family["samples"].as_array().unwrap() {
            if s["name"] == name {
                found.push((
                    s["labels"].clone(),
                    s["value"].as_f64().unwrap_or(f64::NAN),
                    family["type"].as_str().unwrap().to_string(),
                ));
            }
        }
    }
    found
}

/// The one sample named `name` whose labels include `labels`.
fn value(scrape: &serde_json::Value, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
    let matching: Vec<f64> = samples(scrape, name)
        .into_iter()
        .filter(|(l, _, _)| labels.iter().all(|(k, v)| l[*k] == *v))
        .map(|(_, v, _)| v)
        .collect();
    assert!(matching.len() <= 1, "{name} {labels:?}: {matching:?}");
    matching.first().copied()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_in_the_prometheus_text_format_follow_a_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config(dir.path(), 20.0, "[metrics]\nlisten = \"127.0.0.1:0\"\n");
    let daemon = daemon(&config, &bench).await;
    let addr = daemon.metrics_addr.expect("[metrics] is configured");
    let mut api = client(&daemon).await;

    // Idle, with every instrument opened in the background at start.
    let roles = ["dmm_x", "dmm_y", "dmm_z", "readout", "chamber"];
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let idle = loop {
        let now = scrape(addr);
        let up: Vec<f64> = roles
            .iter()
            .filter_map(|r| value(&now, "trical_instrument_up", &[("role", r)]))
            .collect();
        if up.len() == roles.len() && up.iter().all(|&u| u == 1.0) {
            break now;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "instruments never up: {now}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(
        idle["content_type"]
            .as_str()
            .unwrap()
            .starts_with("text/plain; version=0.0.4"),
        "{}",
        idle["content_type"]
    );
    assert_eq!(
        value(
            &idle,
            "trical_build_info",
            &[("version", env!("CARGO_PKG_VERSION"))]
        ),
        Some(1.0)
    );
    assert_eq!(
        value(&idle, "trical_run_state", &[("state", "idle")]),
        Some(1.0)
    );
    assert_eq!(
        value(&idle, "trical_run_state", &[("state", "running")]),
        Some(0.0)
    );
    assert_eq!(
        value(&idle, "trical_run_stops_done", &[]),
        None,
        "no active run"
    );
    for role in roles {
        let age = value(
            &idle,
            "trical_instrument_last_reply_age_seconds",
            &[("role", role)],
        )
        .unwrap_or_else(|| panic!("{role} has answered"));
        assert!((0.0..30.0).contains(&age), "{role}: {age} s");
    }

    let set_points = [10.0, 30.0];
    let run = api
        .start_run(sweep_request("SN-M1", &set_points))
        .await
        .unwrap()
        .into_inner();
    // A garbled voltmeter reply on the way: a fault the run re-tries, which the counter counts.
    bench
        .inject(Fault::GarbleReplies {
            role: Role::DmmX,
            count: 1,
        })
        .unwrap();
    let operator = tokio::spawn(operate(api.clone(), Arc::clone(&bench), run.id.clone()));

    // Mid-run: into M1's second set point.
    wait_for_stops(&mut api, &run.id, 32, Duration::from_secs(30)).await;
    let before = common::get_run(&mut api, run.id.clone()).await;
    let mid = scrape(addr);
    let after = common::get_run(&mut api, run.id.clone()).await;
    let active: Vec<String> = samples(&mid, "trical_run_state")
        .into_iter()
        .filter(|(_, v, _)| *v == 1.0)
        .map(|(l, _, _)| l["state"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(active.len(), 1, "one state at a time: {active:?}");
    assert!(
        ["running", "awaiting_operator", "suspended"].contains(&active[0].as_str()),
        "{active:?}"
    );
    let done = value(&mid, "trical_run_stops_done", &[]).expect("a run is active");
    assert!(
        (f64::from(before.stops_done)..=f64::from(after.stops_done)).contains(&done),
        "{done} between {} and {}",
        before.stops_done,
        after.stops_done
    );
    assert_eq!(value(&mid, "trical_run_stops_planned", &[]), Some(108.0));
    // The ETA gauge is GetRun's eta_s at the moment of the scrape: between the two calls round it.
    let eta = value(&mid, "trical_run_eta_seconds", &[]).expect("an active run has an ETA");
    let (low, high) = (before.eta_s.min(after.eta_s), before.eta_s.max(after.eta_s));
    assert!(
        eta > 0.0 && (low - 1e-6..=high + 1e-6).contains(&eta),
        "trical_run_eta_seconds {eta} outside GetRun's eta_s {} .. {}",
        before.eta_s,
        after.eta_s
    );
    let age = value(&mid, "trical_chamber_reading_age_seconds", &[])
        .expect("the chamber is read during a sweep");
    assert!((0.0..5.0).contains(&age), "the chamber read {age} s ago");
    assert_eq!(
        value(
            &mid,
            "trical_run_info",
            &[("run_id", &run.id), ("unit_serial", "SN-M1")]
        ),
        Some(1.0)
    );
    let set_point = value(&mid, "trical_chamber_set_point_celsius", &[]).unwrap();
    assert_eq!(set_point, 30.0, "M1's second set point");
    let air = value(&mid, "trical_chamber_air_temperature_celsius", &[]).unwrap();
    let block = value(&mid, "trical_chamber_block_temperature_celsius", &[]).unwrap();
    assert!((9.0..31.0).contains(&air), "air {air} C");
    assert!((9.0..31.0).contains(&block), "block {block} C");
    // One soak settled (M1 at 10 C), the stops so far timed.
    let soaks = samples(&mid, "trical_soak_duration_seconds_count");
    assert_eq!(soaks.len(), 1);
    assert_eq!(soaks[0].2, "histogram");
    assert!((1.0..=2.0).contains(&soaks[0].1), "{soaks:?}");
    let timed = value(&mid, "trical_stop_duration_seconds_count", &[]).unwrap();
    // A scrape reads the run's counters, then the histograms: one more stop may land between.
    assert!((27.0..=done + 1.0).contains(&timed), "{timed} of {done}");

    let events = operator.await.unwrap();
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    let end = scrape(addr);
    assert_eq!(
        value(&end, "trical_run_state", &[("state", "idle")]),
        Some(1.0)
    );
    assert_eq!(value(&end, "trical_run_stops_done", &[]), None);
    // Every stop timed, every soak counted, the counters equal to the run's events.
    assert_eq!(
        value(&end, "trical_stop_duration_seconds_count", &[]),
        Some(108.0)
    );
    assert_eq!(
        value(
            &end,
            "trical_stop_duration_seconds_bucket",
            &[("le", "+Inf")]
        ),
        Some(108.0)
    );
    assert_eq!(
        value(&end, "trical_soak_duration_seconds_count", &[]),
        Some(4.0)
    );
    let soak_sum = value(&end, "trical_soak_duration_seconds_sum", &[]).unwrap();
    assert!(
        soak_sum > 4.0 * 0.5,
        "each soak holds the band 0.5 s at least: {soak_sum}"
    );
    let faults = events
        .iter()
        .filter(|e| matches!(e.kind, Some(pb::run_event::Kind::Fault(_))))
        .count() as f64;
    let suspensions = events
        .iter()
        .filter(|e| {
            e.kind
                == Some(pb::run_event::Kind::StateChanged(
                    pb::RunState::Suspended as i32,
                ))
        })
        .count() as f64;
    let faults_total = samples(&end, "trical_faults_total");
    assert_eq!(faults_total.len(), 1, "{faults_total:?}");
    assert_eq!(faults_total[0].2, "counter");
    assert_eq!(faults_total[0].1, faults);
    assert!(faults >= 1.0, "the garbled reply was a fault");
    assert_eq!(
        value(&end, "trical_suspensions_total", &[]),
        Some(suspensions)
    );

    // A voltmeter that vanishes shows as down (the bench's live samples read it), and as up
    // again once it is back.
    let mut samples_stream = api
        .watch_bench(pb::WatchBenchRequest { rate_hz: 20.0 })
        .await
        .unwrap()
        .into_inner();
    let reader =
        tokio::spawn(async move { while let Ok(Some(_)) = samples_stream.message().await {} });
    bench.inject(Fault::Vanish { role: Role::DmmY }).unwrap();
    let up = |scrape: &serde_json::Value, role: &str| {
        value(scrape, "trical_instrument_up", &[("role", role)])
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let gone = loop {
        let now = scrape(addr);
        if up(&now, "dmm_y") == Some(0.0) {
            break now;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "a vanished dmm_y is never down: {:?}",
            up(&now, "dmm_y")
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(
        up(&gone, "dmm_x"),
        Some(1.0),
        "only the vanished meter is down"
    );
    bench.reappear(Role::DmmY).unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while up(&scrape(addr), "dmm_y") != Some(1.0) {
        assert!(
            std::time::Instant::now() < deadline,
            "dmm_y never comes back up"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    reader.abort();
    daemon.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_overdrive_never_commands_beyond_its_limits_and_the_models_still_fit() {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config_with(
        dir.path(),
        20.0,
        "overdrive = true\nmax_overshoot_c = 3.0\nblock_min_c = -2.0\nblock_max_c = 47.0",
        "",
    );
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let set_points = [0.0, 20.0, 45.0];
    let run = api
        .start_run(pb::StartRunRequest {
            order: String::new(),
            ..sweep_request("SN-OD", &set_points)
        })
        .await
        .unwrap()
        .into_inner();
    let events = operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;

    // The first soak learns from its own polls and is driven for the rest of it; the later
    // steps are driven from the start with what the earlier soaks taught.
    let plans: Vec<&str> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Soak(t)) if t.contains("time constants learned") => {
                Some(t.as_str())
            }
            _ => None,
        })
        .collect();
    assert!(plans.len() >= 3, "{plans:#?}");
    assert!(plans[0].contains("learned from this soak"), "{plans:#?}");
    assert!(
        plans[1..]
            .iter()
            .all(|p| p.contains("learned from the earlier soaks")),
        "{plans:#?}"
    );
    // What the chamber was really told, from the simulated controller's side.
    let written = bench.chamber_set_points_written();
    for v in &written {
        let near_a_target = set_points.iter().any(|t| (v - t).abs() <= 3.0 + 1e-9);
        assert!(
            near_a_target && (-2.0 - 1e-9..=47.0 + 1e-9).contains(v),
            "{v} C in {written:?}"
        );
    }
    // The limits were where the overdrive stopped: 48 C and -3 C were wanted.
    assert!(
        written.iter().any(|v| (v - 47.0).abs() < 1e-9),
        "{written:?}"
    );
    assert!(
        written.iter().any(|v| (v + 2.0).abs() < 1e-9),
        "{written:?}"
    );

    // The data are as good: the models against the block's truth, as in a plain sweep.
    let result = common::get_result(&mut api, run.id.clone()).await;
    let json: serde_json::Value = serde_json::from_str(&result.report_json).unwrap();
    assert_slopes_match_truth(&json, &bench);
    daemon.shutdown().await;
}

/// Each temperature model's slope in a result's JSON is within 4 of its standard
/// uncertainties of the simulated block's first-order coefficient.
fn assert_slopes_match_truth(json: &serde_json::Value, bench: &trical_sim::RunningBench) {
    let models = json["thermal"]["model"]["models"].as_array().unwrap();
    let truth = bench.temperature_model();
    for (i, model) in models.iter().enumerate() {
        let slope = model["terms"][1].as_f64().unwrap();
        let slope_std = model["terms_std"][1].as_f64().unwrap();
        let truth_slope = truth.first_order_per_c[i];
        // Bounds the estimator does not set: the slope within 1 % of the simulated truth (plus
        // 2e-8 per C; measured: 0.4 % at worst), and a standard uncertainty under 2e-6 per C
        // (measured: 1.2e-7 at worst but where the 90" brackets the budget states, shared by
        // the set points, reach a slope through the estimator's weights, which differ between
        // set points with each stop's 5-sample std: Kyx 1.07e-6, U0y 6.4e-7; this test's
        // stand is perfect, so its slopes are far closer than that), so that an inflated
        // uncertainty cannot pass the check below by widening it.
        let what = &model["name"];
        assert!(
            (slope - truth_slope).abs() <= 0.01 * truth_slope.abs() + 2e-8,
            "{what}: slope {slope:e}, truth {truth_slope:e}"
        );
        assert!(
            slope_std > 0.0 && slope_std < 2e-6,
            "{what}: the slope's standard uncertainty {slope_std:e} per C"
        );
        assert!(
            (slope - truth_slope).abs() < 4.0 * slope_std,
            "{}: slope {slope:e} +- {slope_std:e}, truth {truth_slope:e}",
            model["name"]
        );
    }
}

/// The ETA a sweep shows against the time that really remained, at a quarter, half and three
/// quarters of its stops: within 15 % (the benchmark's sweeps stay within about 6 %; the rest
/// is room for a loaded 2-core machine).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_eta_is_within_15_percent_of_the_time_that_really_remained() {
    eta_within_15_percent("").await;
}

/// The same for the schedule of issue 35: the rate soak, the joint fit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_eta_of_the_rate_soak_schedule_is_within_15_percent_of_the_time_that_remained() {
    eta_within_15_percent("soak = \"rate\"").await;
}

/// A three-set-point sweep with `thermal_extra` in `[thermal]`: its ETA at 25, 50 and 75 %
/// of the stops within 15 % of the time that really remained.
async fn eta_within_15_percent(thermal_extra: &str) {
    let dir = tempfile::tempdir().unwrap();
    let bench = thermal_bench(dir.path(), 100.0);
    let config = thermal_config_with(dir.path(), 20.0, thermal_extra, "");
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(pb::StartRunRequest {
            order: String::new(),
            ..sweep_request("SN-ETA", &[0.0, 20.0, 45.0])
        })
        .await
        .unwrap()
        .into_inner();
    // A second watcher stamps each recorded stop as it arrives.
    let mut stream = api
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let stamps = tokio::spawn(async move {
        let mut stamps = Vec::new();
        while let Some(event) = stream.message().await.unwrap() {
            if let Some(pb::run_event::Kind::StopRecorded(r)) = &event.kind {
                stamps.push((std::time::Instant::now(), r.run_eta_s));
            }
        }
        stamps
    });
    operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    let stamps = stamps.await.unwrap();
    assert_eq!(stamps.len(), 162);
    let (last, _) = *stamps.last().unwrap();
    for fraction in [0.25, 0.5, 0.75] {
        let k = (162.0 * fraction) as usize;
        let (at, eta_s) = stamps[k];
        let remained_s = last.duration_since(at).as_secs_f64();
        let error = (eta_s - remained_s) / remained_s;
        eprintln!(
            "at {:.0} %: ETA {eta_s:.2} s, remained {remained_s:.2} s ({:+.1} %)",
            fraction * 100.0,
            error * 100.0
        );
        assert!(
            error.abs() <= 0.15,
            "at {:.0} % of the sweep the ETA said {eta_s:.2} s, {remained_s:.2} s remained \
             ({:+.1} %)",
            fraction * 100.0,
            error * 100.0
        );
    }
    daemon.shutdown().await;
}

/// One serpentine sweep (0, 20, 45 C) on `bench` with `thermal` in `[thermal]`: each soak's wall
/// time (from its "commanded" event to its "soaked at" event, stamped as they arrive) and the
/// soak events' texts.
async fn soaks_of_a_sweep(
    dir: &std::path::Path,
    bench: Arc<trical_sim::RunningBench>,
    thermal: &str,
) -> (Vec<f64>, Vec<String>) {
    let config = thermal_config_with(dir, 60.0, thermal, "");
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(pb::StartRunRequest {
            order: "serpentine".into(),
            ..sweep_request("SN-OD-SAVE", &[0.0, 20.0, 45.0])
        })
        .await
        .unwrap()
        .into_inner();
    let mut stream = api
        .watch_run(pb::WatchRunRequest {
            run_id: run.id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .unwrap()
        .into_inner();
    let watcher = tokio::spawn(async move {
        let (mut soaks, mut texts, mut started) = (Vec::new(), Vec::new(), None);
        while let Some(event) = stream.message().await.unwrap() {
            if let Some(pb::run_event::Kind::Soak(text)) = &event.kind {
                if text.starts_with("set point ") && text.contains(" commanded") {
                    started = Some(std::time::Instant::now());
                }
                if text.starts_with("soaked at ") {
                    soaks.push(started.take().unwrap().elapsed().as_secs_f64());
                }
                texts.push(text.clone());
            }
        }
        (soaks, texts)
    });
    operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    let done = wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(done.stops_done, 162);
    daemon.shutdown().await;
    watcher.await.unwrap()
}

/// The README's claim for the overdrive, held by a test: on a chamber that follows the
/// first-order model it shortens the soaks; on a rate-limited, overshooting one (heating
/// 3 C/min, cooling 1.5 C/min, 10 % overshoot) its model is refused and the soaks are plain.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_overdrive_shortens_the_soaks_and_falls_back_to_plain_ones_on_an_unruly_chamber() {
    let overdrive =
        "overdrive = true\nmax_overshoot_c = 10.0\nblock_min_c = -10.0\nblock_max_c = 55.0";
    let plain_dir = tempfile::tempdir().unwrap();
    let (plain, _) =
        soaks_of_a_sweep(plain_dir.path(), thermal_bench(plain_dir.path(), 100.0), "").await;
    let fast_dir = tempfile::tempdir().unwrap();
    let (driven, texts) = soaks_of_a_sweep(
        fast_dir.path(),
        thermal_bench(fast_dir.path(), 100.0),
        overdrive,
    )
    .await;
    assert_eq!(
        plain.len(),
        driven.len(),
        "the same soaks: {plain:?} {driven:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("overdrive: ") && t.contains(" C for ")),
        "the overdrive drove at least one soak: {texts:?}"
    );
    let (plain_s, driven_s): (f64, f64) = (plain.iter().sum(), driven.iter().sum());
    eprintln!("soaks: plain {plain_s:.2} s {plain:.2?}, overdriven {driven_s:.2} s {driven:.2?}");
    assert!(
        driven_s <= 0.85 * plain_s,
        "the overdrive's soaks take {driven_s:.2} s against plain soaks' {plain_s:.2} s"
    );

    let unruly_dir = tempfile::tempdir().unwrap();
    let unruly = common::thermal::thermal_bench_with(
        unruly_dir.path(),
        trical_sim::ChamberConfig {
            tau_air_s: 100.0,
            tau_block_s: 300.0,
            max_heating_c_per_min: 3.0,
            max_cooling_c_per_min: 1.5,
            overshoot: 0.1,
            ..trical_sim::ChamberConfig::default()
        },
    );
    let (_, texts) = soaks_of_a_sweep(unruly_dir.path(), unruly, overdrive).await;
    assert!(
        texts
            .iter()
            .any(|t| t.contains("does not fit a first-order model")),
        "the unruly chamber's model is refused, and said so: {texts:?}"
    );
    assert!(
        !texts
            .iter()
            .any(|t| t.starts_with("overdrive: ") && t.contains(" C for ")),
        "no overdrive on a chamber its model does not fit: {texts:?}"
    );
}

/// A block held away from equilibrium (issue 35): a slow block (tau 3,600 s) and a loose block
/// band (2 C), so that each set point's stops are taken while the block still moves toward the
/// chamber. One temperature per set point (the mean of its stops) is biased there: a drift
/// within a pass projects onto the harmonics of the cross terms, which its budget does not know
/// (max |z| of the 12 slopes beyond 4 against the simulator's truth). The joint fit, every stop
/// at its own temperature, is not (RMS z <= 1.3, max |z| <= 4) on the same readings.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_block_away_from_equilibrium_biases_one_temperature_per_set_point_not_the_joint_fit() {
    let dir = tempfile::tempdir().unwrap();
    let bench = common::thermal::thermal_bench_with(
        dir.path(),
        trical_sim::config::ChamberConfig {
            tau_air_s: 100.0,
            tau_block_s: 3600.0,
            ..trical_sim::config::ChamberConfig::default()
        },
    );
    let loose = thermal_config_with(dir.path(), 60.0, "", "");
    let path = dir.path().join("tricald.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("block_band_c = 0.1", "block_band_c = 2.0")
        .replace("samples_per_stop = 5", "samples_per_stop = 40");
    std::fs::write(&path, text).unwrap();
    let config = tricald::config::Config::load(&path).unwrap();
    assert_eq!(loose.thermal.fit, trical_solver::thermal::SweepFit::Joint);
    let daemon = daemon(&config, &bench).await;
    let mut api = client(&daemon).await;
    let set_points = [0.0, 20.0, 40.0];
    let run = api
        .start_run(pb::StartRunRequest {
            order: String::new(),
            ..sweep_request("SN-DRIFT", &set_points)
        })
        .await
        .unwrap()
        .into_inner();
    operate(api.clone(), Arc::clone(&bench), run.id.clone()).await;
    wait_for_state(
        &mut api,
        &run.id,
        pb::RunState::Completed,
        Duration::from_secs(10),
    )
    .await;
    let readings = run_readings(&config, &run.id);
    assert_eq!(readings.len(), 162);
    // The set points' stops in the order taken (serpentine: M1 up, M2 down).
    let mut groups: Vec<(f64, Vec<trical_solver::Reading>)> =
        set_points.iter().map(|&t| (t, Vec::new())).collect();
    for (i, r) in readings.iter().enumerate() {
        let k = (i % 81) / 27;
        groups[if i < 81 { k } else { 2 - k }].1.push(r.clone());
    }
    // The block did move within each set point.
    for (t, rows) in &groups {
        let temps: Vec<f64> = rows.iter().filter_map(|r| r.temperature_c).collect();
        let spread = temps.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - temps.iter().copied().fold(f64::INFINITY, f64::min);
        eprintln!("set point {t} C: the block's readings span {spread:.2} C");
        assert!(
            spread >= 0.4,
            "set point {t} C: the block moved only {spread} C"
        );
    }
    let z_of = |json: &serde_json::Value| -> Vec<f64> {
        let truth = bench.temperature_model();
        let model = &json["thermal"]["model"];
        let temperatures: Vec<f64> = model["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["temperature_c"].as_f64().unwrap())
            .collect();
        model["models"]
            .as_array()
            .unwrap()
            .iter()
            .take(12)
            .enumerate()
            .map(|(i, m)| {
                let t = common::overnight::true_slope(
                    &truth,
                    i,
                    m["degree"].as_u64().unwrap(),
                    &temperatures,
                );
                (m["terms"][1].as_f64().unwrap() - t) / m["terms_std"][1].as_f64().unwrap()
            })
            .collect()
    };
    let summary = |z: &[f64]| {
        let rms = (z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64).sqrt();
        (rms, z.iter().map(|z| z.abs()).fold(0.0, f64::max))
    };
    let solve = |fit: trical_solver::thermal::SweepFit| {
        tricald::run::results::solve_thermal_run(
            &run.id,
            &groups,
            "least-squares",
            config.g_mps2(),
            &trical_solver::thermal::ThermalOptions {
                fit,
                ..trical_solver::thermal::ThermalOptions::default()
            },
            &tricald::run::results::solve_options(
                &config.uncertainty.tolerances(false),
                trical_solver::ModelKind::Linear,
            ),
        )
        .unwrap()
    };
    // The daemon's own result is the joint fit.
    let stored: serde_json::Value = serde_json::from_str(
        &common::get_result(&mut api, run.id.clone())
            .await
            .report_json,
    )
    .unwrap();
    assert!(
        stored["thermal"]["joint"].is_object(),
        "{}",
        stored["thermal"]
    );
    let (joint_rms, joint_max) = summary(&z_of(&stored));
    let (one_rms, one_max) = summary(&z_of(&solve(trical_solver::thermal::SweepFit::PerSetPoint)));
    let (again_rms, _) = summary(&z_of(&solve(trical_solver::thermal::SweepFit::Joint)));
    eprintln!(
        "slopes against the truth: one temperature per set point RMS z {one_rms:.2}, max \
         {one_max:.2}; joint RMS z {joint_rms:.2}, max {joint_max:.2}"
    );
    assert!(
        (again_rms - joint_rms).abs() < 1e-9,
        "the stored result is the joint fit"
    );
    assert!(
        one_max > 4.0,
        "one temperature per set point was expected biased here: max |z| {one_max:.2}"
    );
    assert!(
        joint_rms <= 1.3 && joint_max <= 4.0,
        "the joint fit: RMS z {joint_rms:.2}, max |z| {joint_max:.2}"
    );
    // Each slope's budget by component: the readings' share, the bench's shared errors' and
    // each temperature component's, which add up in quadrature to the model's own
    // uncertainty (to the few per cent the reweighting of the fit moves); no lag without one
    // configured. Returned as (combined, readings and bench, [resolution, in-stop, lag]).
    let slope_budget = |json: &serde_json::Value| -> Vec<(f64, f64, [f64; 3])> {
        json["thermal"]["joint"]["slope_budget"]
            .as_array()
            .expect("the slopes' budget")
            .iter()
            .map(|b| {
                let c = &b["components"];
                (
                    b["combined"].as_f64().unwrap(),
                    b["readings"]
                        .as_f64()
                        .unwrap()
                        .hypot(b["bench"].as_f64().unwrap()),
                    [0, 1, 2].map(|k| c[k][1].as_f64().unwrap()),
                )
            })
            .collect()
    };
    let stored_budget = slope_budget(&stored);
    assert_eq!(stored_budget.len(), 12);
    let mut moved = 0;
    let mut discrepancy = 0.0;
    for (i, (combined, readings, [resolution, in_stop, lag])) in stored_budget.iter().enumerate() {
        let sum = (readings.powi(2) + resolution.powi(2) + in_stop.powi(2) + lag.powi(2)).sqrt();
        // Each component is what it adds alone; together they reweight the fit, so the
        // quadrature sum is near the model's u, not equal (measured: within 12 %).
        assert!(
            (sum / combined - 1.0).abs() < 0.25,
            "slope {i}: the components add to {sum:.3e}, the model says {combined:.3e}"
        );
        discrepancy += (sum / combined - 1.0).abs() / 12.0;
        assert!(*resolution > 0.0, "slope {i}: {stored_budget:?}");
        assert_eq!(*lag, 0.0, "slope {i}: a lag without sensor_lag_s");
        if *in_stop > 0.0 {
            moved += 1;
        }
    }
    assert!(
        // (a component refitted alone can also leave a slope's u where it was, where the
        // readings dominate it: 6-12 of 12 measured)
        moved >= 4,
        "the block's motion within the stops: {stored_budget:?}"
    );
    assert!(
        discrepancy < 0.08,
        "the components' quadrature sums are {:.1} % off the models' u on average",
        100.0 * discrepancy
    );
    // With the elements 60 s behind the sensor (the stops time-stamped 200 s apart, the
    // bench's own pace, instead of the compressed wall clock): a lag share in several slopes
    // (measured 6-8 of 12: a widened stop can also move a fit's weights so that a slope the
    // readings dominate keeps its u), and the slopes' uncertainties larger together.
    let stamped: Vec<(f64, Vec<trical_solver::Reading>)> = groups
        .iter()
        .scan(0u64, |n, (t, rows)| {
            let rows = rows
                .iter()
                .map(|r| {
                    *n += 1;
                    let mut r = r.clone();
                    r.time_utc = Some(tricald::common::clock::format_utc(1_798_000_000 + 200 * *n));
                    r
                })
                .collect();
            Some((*t, rows))
        })
        .collect();
    let lagged = tricald::run::results::solve_thermal_run(
        &run.id,
        &stamped,
        "least-squares",
        config.g_mps2(),
        &trical_solver::thermal::ThermalOptions {
            sensor_lag_s: 60.0,
            ..trical_solver::thermal::ThermalOptions::default()
        },
        &tricald::run::results::solve_options(
            &config.uncertainty.tolerances(false),
            trical_solver::ModelKind::Linear,
        ),
    )
    .unwrap();
    let (with_lag, without_lag) = (
        slope_budget(&lagged),
        slope_budget(&solve(trical_solver::thermal::SweepFit::Joint)),
    );
    let lagging = with_lag
        .iter()
        .filter(|(_, _, [_, _, lag])| *lag > 0.0)
        .count();
    assert!(
        lagging >= 4,
        "a lag share in only {lagging} of 12 slopes with sensor_lag_s = 60: {with_lag:?}"
    );
    let relative: f64 = with_lag
        .iter()
        .zip(&without_lag)
        .map(|((with, ..), (without, ..))| (with / without).powi(2))
        .sum::<f64>()
        / 12.0;
    assert!(
        relative > 1.0,
        "the slopes' uncertainties do not grow with the lag (mean (u_lag / u)^2 {relative:.4})"
    );
    // The certificate says how the temperatures were taken.
    let html = std::fs::read_to_string(run_file(&config, &run.id, "report.html")).unwrap();
    assert!(
        html.contains("id=\"thermal-slope-budget\""),
        "the certificate has no slope budget table"
    );
    assert!(
        html.contains(
            "id=\"thermal-temperatures\">Each stop was taken at its own block temperature"
        ),
        "the certificate's temperature section does not say how temperatures were taken"
    );
    daemon.shutdown().await;
}

/// A file of the run's journal directory.
fn run_file(config: &tricald::config::Config, run_id: &str, name: &str) -> std::path::PathBuf {
    config.storage.data_dir.join("runs").join(run_id).join(name)
}

/// The run's journalled readings (`readings.csv`).
fn run_readings(config: &tricald::config::Config, run_id: &str) -> Vec<trical_solver::Reading> {
    trical_readings::parse(std::fs::File::open(run_file(config, run_id, "readings.csv")).unwrap())
        .unwrap()
        .readings
}
