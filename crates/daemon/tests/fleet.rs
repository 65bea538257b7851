//! Issue 13: a lab of several benches on one PostgreSQL database (a real server, started as a
//! throwaway cluster on a loopback port). Two daemons, each with its own simulated bench and
//! data directory: a unit calibrated on bench A and checked on bench B shows both in the
//! unit's history, the check run uses A's calibration, and every bench's runs are listed.
//! With the database stopped mid-run, the run completes, and its records reach the database
//! once it is back.

mod common;

use std::path::Path;
use std::time::Duration;

use common::{bench, client, config, config_text, daemon, get_run, operate, Stand};
use tonic::transport::Channel;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_testkit::PgCluster;

fn lab_config(dir: &Path, bench_id: &str, url: &str) -> tricald::config::Config {
    let extra = format!("[bench]\nid = \"{bench_id}\"\n[store]\nurl = \"{url}\"\n");
    config(dir, &config_text(Stand::Manual, &extra))
}

fn start(unit: &str, plan: &str) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: "test".into(),
        plan: plan.into(),
        ..Default::default()
    }
}

/// Polls `probe` every 50 ms until it gives `Some`, for at most `seconds`.
async fn eventually<T, F, Fut>(seconds: u64, what: &str, mut probe: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = tokio::time::Instant::now() + Duration::from_secs(seconds);
    loop {
        if let Some(found) = probe().await {
            return found;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what} within {seconds} s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn history(api: &mut BenchClient<Channel>, unit: &str) -> pb::UnitHistory {
    api.get_unit_history(pb::GetUnitHistoryRequest {
        unit_serial: unit.into(),
        limit: 0,
    })
    .await
    .unwrap()
    .into_inner()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_benches_share_one_history_and_a_check_uses_the_other_benchs_calibration() {
    let cluster = PgCluster::start();
    let (dir_a, dir_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (sim_a, sim_b) = (
        bench(dir_a.path(), Stand::Manual),
        bench(dir_b.path(), Stand::Manual),
    );
    let daemon_a = daemon(&lab_config(dir_a.path(), "bench-a", &cluster.url()), &sim_a).await;
    let daemon_b = daemon(&lab_config(dir_b.path(), "bench-b", &cluster.url()), &sim_b).await;
    let (mut api_a, mut api_b) = (client(&daemon_a).await, client(&daemon_b).await);

    // Calibrated on bench A.
    let calibration = api_a
        .start_run(start("SN-LAB", "standard"))
        .await
        .unwrap()
        .into_inner();
    operate(
        client(&daemon_a).await,
        sim_a.clone(),
        calibration.id.clone(),
    )
    .await;
    assert_eq!(
        get_run(&mut api_a, &calibration.id).await.state(),
        pb::RunState::Completed
    );

    // Bench B sees it in the lab's history once A's outbox has been replayed.
    let seen = eventually(20, "bench B sees bench A's calibration", || {
        let mut api = api_b.clone();
        async move {
            let h = history(&mut api, "SN-LAB").await;
            (h.calibrations.len() == 1).then_some(h)
        }
    })
    .await;
    assert_eq!(seen.source, "lab database");
    let run = seen.calibrations[0].run.as_ref().unwrap();
    assert_eq!(
        (run.id.as_str(), run.bench_id.as_str()),
        (calibration.id.as_str(), "bench-a")
    );
    assert_eq!(
        seen.calibrations[0]
            .coefficients
            .as_ref()
            .unwrap()
            .k_v_per_g
            .len(),
        9
    );

    // A check run on bench B checks bench A's calibration.
    let check = api_b
        .start_run(start("SN-LAB", "check"))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(check.coefficients_from_run, calibration.id);
    assert_eq!(check.coefficients_from_bench, "bench-a");
    assert_eq!(check.bench_id, "bench-b");
    operate(client(&daemon_b).await, sim_b.clone(), check.id.clone()).await;
    let done = get_run(&mut api_b, &check.id).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    let result = common::get_result(&mut api_b, check.id.clone()).await;
    assert_eq!(result.coefficients_from_run, calibration.id);

    // Both show in the unit's history, asked on either bench.
    for api in [&mut api_a, &mut api_b] {
        let h = eventually(20, "both runs in the history", || {
            let mut api = api.clone();
            async move {
                let h = history(&mut api, "SN-LAB").await;
                (h.checks.len() == 1).then_some(h)
            }
        })
        .await;
        assert_eq!(h.calibrations.len(), 1);
        assert_eq!(h.checks[0].id, check.id);
        assert_eq!(h.checks[0].bench_id, "bench-b");
        assert_eq!(h.checks[0].coefficients_from_bench, "bench-a");
    }

    // Every bench's runs, from either; this bench's alone without all_benches.
    let all = api_a
        .list_runs(pb::ListRunsRequest {
            all_benches: true,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut benches: Vec<_> = all
        .runs
        .iter()
        .map(|r| (r.bench_id.clone(), r.id.clone()))
        .collect();
    benches.sort();
    let mut expected = vec![
        ("bench-a".to_string(), calibration.id.clone()),
        ("bench-b".to_string(), check.id.clone()),
    ];
    expected.sort();
    assert_eq!(benches, expected);
    let mine = api_a
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(mine.runs.len(), 1);
    daemon_a.shutdown().await;
    daemon_b.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_stopped_mid_run_never_stops_the_run_and_catches_up() {
    let mut cluster = PgCluster::start();
    let dir = tempfile::tempdir().unwrap();
    let sim = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&lab_config(dir.path(), "bench-a", &cluster.url()), &sim).await;
    let mut api = client(&daemon).await;
    let run = api
        .start_run(start("SN-DOWN", "standard"))
        .await
        .unwrap()
        .into_inner();
    let operator = tokio::spawn(operate(client(&daemon).await, sim.clone(), run.id.clone()));
    eventually(30, "5 stops recorded", || {
        let mut api = api.clone();
        let id = run.id.clone();
        async move { (get_run(&mut api, &id).await.stops_done >= 5).then_some(()) }
    })
    .await;

    cluster.stop();
    operator.await.unwrap();
    let done = get_run(&mut api, &run.id).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    // The history falls back to this bench, and says why.
    let h = history(&mut api, "SN-DOWN").await;
    assert_eq!(h.calibrations.len(), 1);
    assert!(
        h.source
            .starts_with("this bench only: the lab database is unreachable"),
        "{}",
        h.source
    );
    let fleet = daemon.daemon.fleet().expect("a lab database is configured");
    assert!(fleet.pending() > 0, "the run's records wait in the outbox");
    let all = api
        .list_runs(pb::ListRunsRequest {
            all_benches: true,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(all.code(), tonic::Code::Unavailable, "{}", all.message());

    // Back: the queued records reach the database, once each.
    cluster.resume();
    let url = cluster.url();
    let stored = eventually(30, "the run reaches the database", || {
        let url = url.clone();
        let id = run.id.clone();
        async move {
            // A thread of its own: the PostgreSQL client cannot block inside the test's runtime.
            std::thread::spawn(move || {
                let db =
                    trical_store::Index::connect_postgres(&url, None, Duration::from_secs(2), None)
                        .ok()?;
                let row = db.run(Some("bench-a"), &id).ok()??;
                let result = db.result("bench-a", &id).ok()??;
                (row.state == "completed").then_some((row, result, db.run_count().ok()?))
            })
            .join()
            .unwrap()
        }
    })
    .await;
    assert_eq!(stored.0.stops_done, 54);
    assert_eq!(stored.1.coefficients.len(), 12);
    assert_eq!(stored.2, 1, "one row, however often it was replayed");
    eventually(10, "the outbox is empty", || async {
        (fleet.pending() == 0).then_some(())
    })
    .await;
    let h = history(&mut api, "SN-DOWN").await;
    assert_eq!(h.source, "lab database");
    daemon.shutdown().await;
}

/// The outbox's promise, with a restart: two runs completed while the lab database is down,
/// the daemon restarted while it is still down, then the database back. Every write to the
/// shared `runs` table is logged by a trigger (installed while it was up), so the test sees the
/// order of the writes, not only the rows they leave.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn runs_queued_while_the_database_is_down_reach_it_in_order_once_each_across_a_restart() {
    let mut cluster = PgCluster::start();
    let dir = tempfile::tempdir().unwrap();
    let sim = bench(dir.path(), Stand::Manual);
    let config = lab_config(dir.path(), "bench-a", &cluster.url());
    let first = daemon(&config, &sim).await;
    let fleet = first.daemon.fleet().expect("a lab database is configured");
    // The shared schema, as any daemon's first connection makes it (a thread of its own: the
    // PostgreSQL client cannot block inside the test's runtime).
    let url = cluster.url();
    std::thread::spawn(move || {
        trical_store::Index::connect_postgres(&url, None, Duration::from_secs(5), None).unwrap();
    })
    .join()
    .unwrap();
    cluster.psql(
        "CREATE TABLE write_log (n BIGSERIAL PRIMARY KEY, run_id TEXT NOT NULL, state TEXT NOT NULL);
         CREATE FUNCTION log_write() RETURNS trigger AS $$
           BEGIN INSERT INTO write_log (run_id, state) VALUES (NEW.id, NEW.state); RETURN NEW; END
         $$ LANGUAGE plpgsql;
         CREATE TRIGGER runs_written AFTER INSERT OR UPDATE ON runs
           FOR EACH ROW EXECUTE FUNCTION log_write();",
    );
    cluster.stop();

    // Two calibrations, one after the other, while the database is down.
    let mut api = client(&first).await;
    let mut ids = Vec::new();
    for unit in ["SN-Q1", "SN-Q2"] {
        let run = api
            .start_run(start(unit, "standard"))
            .await
            .unwrap()
            .into_inner();
        operate(client(&first).await, sim.clone(), run.id.clone()).await;
        assert_eq!(
            get_run(&mut api, &run.id).await.state(),
            pb::RunState::Completed
        );
        ids.push(run.id);
    }
    let queued = fleet.pending();
    assert!(
        queued >= 2,
        "both runs wait in the outbox: {queued} entries"
    );
    first.shutdown().await;

    // Restarted while the database is still down: the outbox is on disk, nothing is lost.
    let second = daemon(&config, &sim).await;
    let fleet = second.daemon.fleet().expect("a lab database is configured");
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        fleet.pending(),
        queued,
        "the restart kept the outbox as it was"
    );

    cluster.resume();
    eventually(30, "the outbox is empty", || async {
        (fleet.pending() == 0).then_some(())
    })
    .await;
    let log = cluster.psql("SELECT run_id, state FROM write_log ORDER BY n");
    let writes: Vec<(String, String)> = log
        .lines()
        .map(|l| {
            let (id, state) = l.split_once('\t').unwrap();
            (id.to_string(), state.to_string())
        })
        .collect();
    eprintln!("{queued} queued entries; writes in order: {writes:?}");
    let of = |id: &str| writes.iter().filter(|(w, _)| w == id).count();
    assert_eq!(of(&ids[0]), 1, "run 1 written once: {writes:?}");
    assert_eq!(of(&ids[1]), 1, "run 2 written once: {writes:?}");
    assert_eq!(
        writes,
        [
            (ids[0].clone(), "completed".to_string()),
            (ids[1].clone(), "completed".to_string())
        ],
        "in the order they ran, each as it ended"
    );
    second.shutdown().await;
}

/// Issue 39: the same block calibrated on two benches of one lab database (each its own
/// simulated stand errors and seed): CompareUnit gives every coefficient's En number, equal to
/// the formula from the two results' own budgets (to 1e-12), the sources both name removed and
/// named; the history's judged change is the same number; the two DCC files give the same
/// (to 1e-12: D-SI's per-m/s^2 and back).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_benches_compare_one_unit_by_en_numbers_from_the_database_and_the_dcc_files() {
    let cluster = PgCluster::start();
    let (dir_a, dir_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sim_a = bench(dir_a.path(), Stand::Manual);
    let sim_b = {
        let mut config = trical_sim::SimConfig::for_tests(0.0005);
        config.block.noise_v = 2e-6;
        config.seed = 7;
        config.links_dir = Some(dir_b.path().join("links"));
        std::sync::Arc::new(trical_sim::SimBench::start(config).unwrap())
    };
    let daemon_a = daemon(&lab_config(dir_a.path(), "bench-a", &cluster.url()), &sim_a).await;
    let daemon_b = daemon(&lab_config(dir_b.path(), "bench-b", &cluster.url()), &sim_b).await;
    let (mut api_a, mut api_b) = (client(&daemon_a).await, client(&daemon_b).await);
    let least_squares = |unit: &str| pb::StartRunRequest {
        solver: "least-squares".into(),
        ..start(unit, "standard")
    };
    let mut runs = Vec::new();
    for (api, sim, daemon) in [
        (&mut api_a, sim_a.clone(), &daemon_a),
        (&mut api_b, sim_b.clone(), &daemon_b),
    ] {
        let run = api
            .start_run(least_squares("SN-EN"))
            .await
            .unwrap()
            .into_inner();
        operate(client(daemon).await, sim, run.id.clone()).await;
        assert_eq!(get_run(api, &run.id).await.state(), pb::RunState::Completed);
        let result = common::get_result(api, run.id.clone()).await;
        let json: serde_json::Value = serde_json::from_str(&result.report_json).unwrap();
        let dcc = api
            .get_certificate(pb::GetCertificateRequest {
                run_id: run.id.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .dcc_xml;
        runs.push((run.id, json, dcc));
    }
    // Both calibrations in the lab's history, asked on bench A.
    let history = eventually(20, "both calibrations in the lab's history", || {
        let mut api = api_a.clone();
        async move {
            let h = history(&mut api, "SN-EN").await;
            (h.calibrations.len() == 2).then_some(h)
        }
    })
    .await;
    let compared = api_a
        .compare_unit(pb::CompareUnitRequest {
            unit_serial: "SN-EN".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(compared.source, "lab database");
    assert_eq!(
        compared.chosen,
        "the newest calibration on bench bench-b against the newest on bench bench-a"
    );
    let (b_run, b_json, b_dcc) = &runs[1];
    let (a_run, a_json, a_dcc) = &runs[0];
    assert_eq!(
        compared.a.as_ref().unwrap().run.as_ref().unwrap().id,
        *b_run
    );
    assert_eq!(
        compared.b.as_ref().unwrap().run.as_ref().unwrap().id,
        *a_run
    );
    assert_eq!(compared.coefficients.len(), 12);
    // The formula from the two result.json budgets: the benches' meters and readouts report
    // the same identity (the simulator's) and certificate, so those are common; the stands
    // are each bench's own.
    let common_sources = ["voltmeter_x", "voltmeter_y", "voltmeter_z", "angle_reading"];
    for (i, c) in compared.coefficients.iter().enumerate() {
        let (ba, bb) = (
            &b_json["uncertainty"]["budget"][i],
            &a_json["uncertainty"]["budget"][i],
        );
        assert_eq!(c.name, ba["name"].as_str().unwrap());
        let f = |b: &serde_json::Value, k: &str| b[k].as_f64().unwrap();
        let u = |b: &serde_json::Value, source: &str| {
            b["contributions"]
                .as_array()
                .unwrap()
                .iter()
                .find(|x| x["source"] == source)
                .map_or(0.0, |x| f(x, "standard_uncertainty"))
        };
        let common: f64 = common_sources.iter().map(|s| u(ba, s) * u(bb, s)).sum();
        let value = |j: &serde_json::Value| {
            let k = &j["coefficients"];
            if i < 3 {
                k["u0_v"][i].as_f64().unwrap()
            } else {
                k["k_v_per_g"][(i - 3) / 3][(i - 3) % 3].as_f64().unwrap()
            }
        };
        let (ua, ub) = (f(ba, "expanded_uncertainty"), f(bb, "expanded_uncertainty"));
        let formula = (value(b_json) - value(a_json))
            / (ua * ua + ub * ub
                - 2.0 * f(ba, "coverage_factor") * f(bb, "coverage_factor") * common)
                .sqrt();
        assert!(
            (c.en - formula).abs() <= 1e-12 * formula.abs().max(1.0),
            "{}: En {} vs the formula {formula}",
            c.name,
            c.en
        );
        assert!(
            c.shared.iter().any(|s| s.starts_with("angle of each stop"))
                && !c.shared.iter().any(|s| s.contains("the stand of bench")),
            "{}: {:?}",
            c.name,
            c.shared
        );
        // The history judged the same change with the same number.
        let change = history
            .changes
            .iter()
            .find(|h| h.coefficient == c.name)
            .unwrap();
        assert!(change.judged && (change.en - c.en).abs() <= 1e-12 * c.en.abs().max(1.0));
        assert_eq!(change.significant, c.signal);
    }
    // The same numbers from the two benches' DCC files alone.
    let read = |xml: &str| trical_report::compared_from_dcc(xml).unwrap().coefficients;
    let from_files = trical_report::compare_coefficients(&read(b_dcc), &read(a_dcc));
    for (c, f) in compared.coefficients.iter().zip(&from_files) {
        assert_eq!(c.name, f.name);
        assert!(
            (c.en - f.en.en).abs() <= 1e-12 * c.en.abs().max(1.0),
            "{}: {} from the database, {} from the DCC files",
            c.name,
            c.en,
            f.en.en
        );
        assert_eq!(c.shared, f.en.shared);
    }
    daemon_a.shutdown().await;
    daemon_b.shutdown().await;
}

/// Issue 38 (4): the lab's benches on one page. Two daemons on one PostgreSQL, a run on each
/// waiting for its first mounting: bench A's console lists both benches with their runs, the
/// prompt bench B waits on, each bench's console link, and a last word seconds old; `GetLab`
/// on A says the same.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_lab_page_on_one_bench_shows_every_bench_and_the_prompt_another_waits_on() {
    let cluster = PgCluster::start();
    let (dir_a, dir_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (sim_a, sim_b) = (
        bench(dir_a.path(), Stand::Manual),
        bench(dir_b.path(), Stand::Manual),
    );
    let with_console = |dir: &Path, id: &str| {
        let extra = format!(
            "[bench]\nid = \"{id}\"\n[store]\nurl = \"{}\"\n[web]\nlisten = \"127.0.0.1:0\"\n",
            cluster.url()
        );
        config(dir, &config_text(Stand::Manual, &extra))
    };
    let daemon_a = daemon(&with_console(dir_a.path(), "bench-a"), &sim_a).await;
    let daemon_b = daemon(&with_console(dir_b.path(), "bench-b"), &sim_b).await;
    let (mut api_a, mut api_b) = (client(&daemon_a).await, client(&daemon_b).await);
    let run_a = api_a
        .start_run(start("SN-LAB-A", "standard"))
        .await
        .unwrap()
        .into_inner();
    let run_b = api_b
        .start_run(start("SN-LAB-B", "standard"))
        .await
        .unwrap()
        .into_inner();
    // Nobody mounts the blocks: both wait for the operator.
    let waiting_b = eventually(20, "bench B waits for its operator", || {
        let mut api = api_b.clone();
        let id = run_b.id.clone();
        async move {
            let run = get_run(&mut api, &id).await;
            let waiting = run.state() == pb::RunState::AwaitingOperator;
            run.prompt.filter(|_| waiting)
        }
    })
    .await;
    let lab = eventually(20, "GetLab on A lists both benches with their runs", || {
        let mut api = api_a.clone();
        let (a, b) = (run_a.id.clone(), run_b.id.clone());
        async move {
            let lab = api
                .get_lab(pb::GetLabRequest {})
                .await
                .unwrap()
                .into_inner();
            let ids: Vec<(&str, &str)> = lab
                .benches
                .iter()
                .map(|b| (b.bench_id.as_str(), b.run_id.as_str()))
                .collect();
            (ids == [("bench-a", a.as_str()), ("bench-b", b.as_str())]).then_some(lab)
        }
    })
    .await;
    assert_eq!(lab.error, "");
    let b = &lab.benches[1];
    assert_eq!(b.prompt, waiting_b.text);
    assert_eq!(b.state(), pb::RunState::AwaitingOperator);
    assert_eq!(b.unit_serial, "SN-LAB-B");
    assert_eq!(b.stops_total, run_b.stops_total);
    assert!(
        (0.0..5.0).contains(&b.age_s),
        "bench B's last word {} s old",
        b.age_s
    );
    let web_a = daemon_a.web_url.clone().expect("A serves its console");
    let web_b = daemon_b.web_url.clone().expect("B serves its console");
    assert_eq!(b.console_url, web_b);

    // The browser on a thread of its own: the daemons answer it from this test's runtime.
    let page_url = web_a.clone();
    let shown = tokio::task::spawn_blocking(move || {
        trical_testkit::browser::run_script(
            "lab.mjs",
            &[("CONSOLE_URL", &page_url), ("BENCHES", "bench-a,bench-b")],
        )
    })
    .await
    .expect("the browser script");
    assert!(
        shown["problems"].as_array().unwrap().is_empty(),
        "console problems: {shown}"
    );
    let rows = shown["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{shown}");
    for (row, (bench, run, url)) in rows.iter().zip([
        ("bench-a", &run_a.id, &web_a),
        ("bench-b", &run_b.id, &web_b),
    ]) {
        assert_eq!(row["bench"], bench, "{shown}");
        assert_eq!(row["run"].as_str(), Some(run.as_str()), "{shown}");
        assert_eq!(row["console"].as_str(), Some(url.as_str()), "{shown}");
        assert_eq!(row["state"], "AWAITING_OPERATOR", "{shown}");
        assert_eq!(row["waiting"], true, "{shown}");
    }
    assert_eq!(rows[1]["prompt"].as_str(), Some(waiting_b.text.as_str()));
}
