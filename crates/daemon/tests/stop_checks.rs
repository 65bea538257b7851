//! Checks the engine makes of each stop beside its settling (issue 38), through the real
//! daemon, gRPC server and drivers over ptys on a bench with transients: each stop's approach
//! published live, and a stop out of family named after its pass. Apart from `settling.rs`, so
//! that its wall-clock settle-time ratios are not measured beside these runs.

mod common;

use common::settling::{adaptive_plan, calibrate_watching_approach, transient_bench, TIME_SCALE};
use common::Stand;
use trical_sim::Fault;

/// Issue 38 (2), through the real gRPC server: a watcher that asks for the live approach gets,
/// besides the journal's events (the same, numbered the same, as a watcher that does not ask),
/// seq-0 `stop_approach` events for every stop: points in time order, the detector's fit per
/// channel, and a last message whose settle time and verdict are the recorded stop's. The
/// fitted time constants follow the simulator's own record of each move's transient (which the
/// daemon never sees).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_that_asks_sees_each_stops_approach_with_the_verdict_the_stop_records() {
    use trical_proto::v1 as pb;
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, 34);
    let done = calibrate_watching_approach(
        dir.path(),
        &bench,
        Stand::Motorised,
        "standard",
        &adaptive_plan(),
    )
    .await;
    let journal_seqs = |events: &[pb::RunEvent]| -> Vec<u64> {
        events
            .iter()
            .filter(|e| !matches!(e.kind, Some(pb::run_event::Kind::StopApproach(_))))
            .map(|e| e.seq)
            .collect()
    };
    let plain = journal_seqs(&done.watched);
    assert_eq!(plain, (1..=plain.len() as u64).collect::<Vec<_>>());
    assert!(
        done.watched
            .iter()
            .all(|e| !matches!(e.kind, Some(pb::run_event::Kind::StopApproach(_)))),
        "a watcher that does not ask sees the journal only"
    );
    assert_eq!(journal_seqs(&done.watched_with_approach), plain);
    // Each stop's approach messages, from its `first` to its `done`.
    let mut stops: Vec<Vec<pb::StopApproach>> = Vec::new();
    for event in &done.watched_with_approach {
        if let Some(pb::run_event::Kind::StopApproach(a)) = &event.kind {
            assert_eq!(event.seq, 0);
            if a.first {
                stops.push(Vec::new());
            }
            stops
                .last_mut()
                .expect("a stop's first message first")
                .push(a.clone());
        }
    }
    assert_eq!(
        stops.len(),
        54,
        "one approach per stop, none measured again"
    );
    let moves = done.moves_with_readings();
    let mut tau_ratios = Vec::new();
    for ((messages, reading), record) in stops.iter().zip(&done.readings).zip(&moves) {
        let at = format!(
            "{} pass {} pos {}",
            reading.mounting, reading.pass, reading.position
        );
        let last = messages.last().unwrap();
        assert_eq!(last.phase, "done", "{at}");
        let stop = last.stop.as_ref().unwrap();
        assert_eq!(
            (stop.mounting.as_str(), stop.pass, stop.position),
            (
                reading.mounting.to_string().as_str(),
                reading.pass,
                reading.position
            )
        );
        let settling = reading.settling.expect("adaptive");
        assert_eq!(last.settle_s, settling.settle_s, "{at}");
        assert_eq!(last.settled, settling.settled, "{at}");
        let points: Vec<&pb::ApproachPoint> = messages.iter().flat_map(|m| &m.points).collect();
        assert!(points.len() >= 20, "{at}: {} points", points.len());
        assert!(points.windows(2).all(|w| w[1].t_s > w[0].t_s), "{at}");
        assert!(points.iter().all(|p| p.u_v.len() == 3), "{at}");
        // The points run past the verdict: the averaging's readings are drawn too.
        assert!(points.last().unwrap().t_s > settling.settle_s, "{at}");
        assert_eq!(last.judgements.len(), 3, "{at}");
        for (c, j) in last.judgements.iter().enumerate() {
            assert!(j.settled, "{at} channel {c}: the last judgement settled");
            assert!(j.remaining_bound_v < j.allowed_v, "{at} channel {c}: {j:?}");
            // The fit's settled value is the recorded mean's, within the transient allowed
            // and a few standard errors of the mean.
            let se = reading.std_v.unwrap()[c] / f64::from(reading.n_samples).sqrt();
            assert!(
                (j.settled_v - reading.u_v[c]).abs() < j.allowed_v + 5.0 * se,
                "{at} channel {c}: fitted {} against the mean {} (se {se:.2e})",
                j.settled_v,
                reading.u_v[c]
            );
            let truth = &record.channels[c];
            if truth.amplitude_v.abs() >= 30e-6 {
                tau_ratios.push(j.tau_s / (truth.tau_s * TIME_SCALE));
            }
        }
    }
    tau_ratios.sort_by(f64::total_cmp);
    let median = tau_ratios[tau_ratios.len() / 2];
    eprintln!(
        "fitted tau / the simulator's over {} channels with |A| >= 30 uV: median {median:.2}, \
         quartiles {:.2} .. {:.2}",
        tau_ratios.len(),
        tau_ratios[tau_ratios.len() / 4],
        tau_ratios[3 * tau_ratios.len() / 4]
    );
    assert!(
        tau_ratios.len() >= 20,
        "{} large transients",
        tau_ratios.len()
    );
    assert!(
        (0.7..=1.4).contains(&median),
        "the published fits' time constants against the simulator's: median ratio {median:.2}"
    );
}

/// Issue 38 (3): a bad stop caught while the block is mounted. The simulator's bump fault
/// offsets one move's readings on channel y by 20 uV (a bumped fixture). Five runs on one
/// bench: clean; bumped, the operator accepting the re-measure prompt; bumped, the operator
/// keeping the stop with a reason (a cancel without one refused); bumped, nobody answering
/// (measured again by the engine after `[plan] remeasure_wait_s`); bumped, the run paused
/// while asked and resumed (asked again, then accepted). After the bumped stop's pass the engine names that stop and
/// channel (by the simulator's record of which move it bumped) and asks; accepted, the stop is
/// measured again into `remeasured.csv` and the run's coefficients equal the clean run's
/// within their uncertainty; kept, they do not. Both outcomes are deviations on the
/// certificate; the clean run has neither warning nor re-measurement.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bumped_stop_is_measured_again_on_accept_and_only_then_agrees_with_a_clean_run() {
    use common::{
        client, config, config_text, daemon, operate_answering, wait_for_stops, Remeasure,
    };
    use trical_proto::v1 as pb;
    let pass_warnings = |events: &[pb::RunEvent]| -> Vec<String> {
        events
            .iter()
            .filter_map(|e| match &e.kind {
                Some(pb::run_event::Kind::Warning(t)) if t.contains("pass check") => {
                    Some(t.clone())
                }
                _ => None,
            })
            .collect()
    };
    let moves_of = |bench: &trical_sim::RunningBench| -> Vec<trical_sim::TransientRecord> {
        bench
            .transients()
            .into_iter()
            .filter(|t| t.served_v.iter().all(|s| !s.is_empty()))
            .collect()
    };
    struct Outcome {
        warnings: Vec<String>,
        readings: Vec<trical_solver::Reading>,
        remeasured: Option<String>,
        result: pb::RunResult,
        bumped_stop: Option<usize>,
    }
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, 35);
    // An operator who answers does so at once; the unattended run waits 2 s for nobody.
    let text = config_text(Stand::Motorised, "").replace(
        "[plan]\nsettle_s = 0.0\n",
        &format!("{}remeasure_wait_s = 2.0\n", adaptive_plan()),
    );
    let daemon = daemon(&config(dir.path(), &text), &bench).await;
    let mut api = client(&daemon).await;
    let mut outcomes = Vec::new();
    for (bump, answer) in [
        (false, Remeasure::Accept),
        (true, Remeasure::Accept),
        (true, Remeasure::Keep("fixture checked, kept")),
        (true, Remeasure::Ignore),
        (true, Remeasure::PauseThenAccept),
    ] {
        let moves_before = moves_of(&bench).len();
        let run = api
            .start_run(pb::StartRunRequest {
                unit_serial: "SN-BUMP".into(),
                operator: "test".into(),
                plan: "standard".into(),
                solver: "least-squares".into(),
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let operator = tokio::spawn(operate_answering(
            client(&daemon).await,
            bench.clone(),
            run.id.clone(),
            0,
            answer,
        ));
        if bump {
            // In M1's second pass: the next move's stop reads 20 uV high on y.
            wait_for_stops(&mut api, &run.id, 12, std::time::Duration::from_secs(120)).await;
            bench
                .inject(Fault::Bump {
                    channel: 1,
                    volts: 20e-6,
                })
                .unwrap();
        }
        let events = tokio::time::timeout(std::time::Duration::from_secs(300), operator)
            .await
            .expect("the run ends within five minutes")
            .unwrap();
        let retaken = events.iter().any(|e| {
            matches!(&e.kind, Some(pb::run_event::Kind::Fault(t)) if t.contains("measuring the stop again"))
        });
        // The bumped stop, by the simulator's record: on the stage one move per stop (no stop
        // taken again for its own settling before the bump), the re-measure's move after it.
        let moves = moves_of(&bench);
        let bumped: Vec<usize> = moves[moves_before..]
            .iter()
            .enumerate()
            .filter(|(_, m)| m.channels[1].offset_v != 0.0)
            .map(|(i, _)| i)
            .collect();
        assert_eq!(bumped.len(), usize::from(bump), "moves bumped: {bumped:?}");
        let dir_run = dir.path().join("data/runs").join(&run.id);
        let readings = trical_readings::parse(
            std::fs::read(dir_run.join("readings.csv"))
                .unwrap()
                .as_slice(),
        )
        .unwrap()
        .readings;
        let result = api
            .get_result(pb::GetResultRequest {
                run_id: run.id.clone(),
            })
            .await
            .unwrap()
            .into_inner();
        assert!(
            !retaken || !bump,
            "a stop taken again moves the bump's index"
        );
        outcomes.push(Outcome {
            warnings: pass_warnings(&events),
            readings,
            remeasured: std::fs::read_to_string(dir_run.join("remeasured.csv")).ok(),
            result,
            bumped_stop: bumped.first().copied(),
        });
    }
    let (clean, accepted, kept, unattended, paused) = (
        &outcomes[0],
        &outcomes[1],
        &outcomes[2],
        &outcomes[3],
        &outcomes[4],
    );
    assert!(
        clean.warnings.is_empty(),
        "a clean run: {:?}",
        clean.warnings
    );
    assert!(
        clean.remeasured.is_none(),
        "a clean run measures nothing again"
    );
    for (outcome, then) in [
        (accepted, tricald::run::engine::REMEASURED_PREFIX),
        (kept, tricald::run::engine::KEPT_PREFIX),
        (unattended, tricald::run::engine::REMEASURED_PREFIX),
    ] {
        let stop = outcome.bumped_stop.unwrap();
        let r = &outcome.readings[stop];
        let named = format!(
            "{} pass {} pos {} (phi {} deg)",
            r.mounting, r.pass, r.position, r.phi_set_deg
        );
        assert_eq!(outcome.warnings.len(), 2, "{:?}", outcome.warnings);
        eprintln!("{}\n  then: {}", outcome.warnings[0], outcome.warnings[1]);
        assert!(
            outcome.warnings[0].starts_with(&format!("{named}: channel y is ")),
            "{} does not name {named}",
            outcome.warnings[0]
        );
        assert!(
            outcome.warnings[1].starts_with(&format!("{then}{named}")),
            "{}",
            outcome.warnings[1]
        );
        let certificate = &outcome.result.certificate_json;
        let deviation = if then == tricald::run::engine::KEPT_PREFIX {
            "Stop out of family in its pass kept as measured: "
        } else {
            "Stop re-measured after the pass check: "
        };
        assert!(
            certificate.contains(&format!("{deviation}{named}")),
            "the certificate's deviations name the stop: {certificate}"
        );
    }
    assert!(
        accepted.warnings[1].contains("now within its pass's family"),
        "{}",
        accepted.warnings[1]
    );
    assert!(
        kept.warnings[1].ends_with("fixture checked, kept"),
        "{}",
        kept.warnings[1]
    );
    assert!(
        unattended.warnings[1].contains("by the engine, unanswered in 2 s")
            && unattended.warnings[1].contains("now within its pass's family"),
        "{}",
        unattended.warnings[1]
    );
    assert!(unattended.remeasured.is_some(), "measured again by itself");
    // Paused while asked: the resumed run asks again (the stop named a second time), and the
    // answer then given holds.
    assert_eq!(paused.warnings.len(), 3, "{:?}", paused.warnings);
    assert_eq!(
        paused.warnings[0], paused.warnings[1],
        "named again after the resume"
    );
    assert!(
        paused.warnings[2].starts_with(tricald::run::engine::REMEASURED_PREFIX),
        "{}",
        paused.warnings[2]
    );
    let rows = paused
        .remeasured
        .as_deref()
        .expect("remeasured.csv")
        .lines()
        .count();
    assert_eq!(rows, 2, "the header and one re-measurement");
    assert!(
        kept.remeasured.is_none(),
        "a kept stop is not measured again"
    );
    // The re-measurement: one row naming the bumped stop (1-based), about 20 uV below the
    // first reading on y and within a few microvolts on x and z.
    let text = accepted.remeasured.as_deref().expect("remeasured.csv");
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 1, "{text}");
    let stop = accepted.bumped_stop.unwrap();
    assert!(rows[0].starts_with(&format!("{},", stop + 1)), "{text}");
    let header = text.lines().next().unwrap().strip_prefix("stop,").unwrap();
    let again = trical_readings::parse(
        format!("{header}\n{}\n", rows[0].split_once(',').unwrap().1).as_bytes(),
    )
    .unwrap()
    .readings
    .remove(0);
    let first = &accepted.readings[stop];
    assert_eq!(
        (again.mounting, again.pass, again.position),
        (first.mounting, first.pass, first.position)
    );
    let dy = first.u_v[1] - again.u_v[1];
    assert!((dy - 20e-6).abs() < 5e-6, "the bump taken out: {dy:e} V");
    // The coefficients against the clean run's, in units of the type A standard uncertainty
    // of their difference (the stops' own standard errors propagated, the budget's
    // `covariance_type_a`): the runs share the bench, so its type B errors are common to both
    // and cancel in the difference (the combined u, 20-260 uV here, would hide any bump).
    let z_against_clean = |other: &pb::RunResult| -> Vec<f64> {
        let values = |r: &pb::RunResult| {
            let c = r.coefficients.as_ref().unwrap();
            let v: Vec<f64> = c.u0_v.iter().chain(&c.k_v_per_g).copied().collect();
            let report: serde_json::Value = serde_json::from_str(&r.report_json).unwrap();
            let cov = &report["uncertainty"]["covariance_type_a"];
            let u: Vec<f64> = (0..12)
                .map(|i| cov[i][i].as_f64().unwrap().sqrt())
                .collect();
            (v, u)
        };
        let ((a, ua), (b, ub)) = (values(&clean.result), values(other));
        (0..12)
            .map(|i| (b[i] - a[i]) / ua[i].hypot(ub[i]))
            .collect()
    };
    let z_accepted = z_against_clean(&accepted.result);
    let z_unattended = z_against_clean(&unattended.result);
    let z_paused = z_against_clean(&paused.result);
    let z_kept = z_against_clean(&kept.result);
    let max = |z: &[f64]| z.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    eprintln!(
        "|z| against the clean run: re-measured max {:.2} ({z_accepted:.2?}), kept max {:.2} \
         ({z_kept:.2?})",
        max(&z_accepted),
        max(&z_kept)
    );
    assert!(max(&z_accepted) < 4.0, "re-measured: {z_accepted:.2?}");
    assert!(
        max(&z_unattended) < 4.0,
        "re-measured unattended: {z_unattended:.2?}"
    );
    assert!(
        max(&z_paused) < 4.0,
        "re-measured after a pause: {z_paused:.2?}"
    );
    assert!(max(&z_kept) > 4.0, "kept: {z_kept:.2?}");
}
