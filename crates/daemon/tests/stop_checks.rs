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

/// Issue 38 (3, part): a bad stop named while the block is mounted. The simulator's new bump
/// fault offsets one move's readings on channel y by 20 uV (a bumped fixture); after that
/// stop's pass the engine warns, naming that stop and channel, and a clean run on the same
/// bench gives no such warning. (Measuring the stop again on the operator's word is not built.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bumped_stop_is_named_after_its_pass_and_a_clean_run_is_not() {
    use common::{client, config, config_text, daemon, operate, wait_for_stops};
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
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, 35);
    let text =
        config_text(Stand::Motorised, "").replace("[plan]\nsettle_s = 0.0\n", &adaptive_plan());
    let daemon = daemon(&config(dir.path(), &text), &bench).await;
    let mut api = client(&daemon).await;
    let mut runs = Vec::new();
    for bump in [false, true] {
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
        let operator = tokio::spawn(operate(
            client(&daemon).await,
            bench.clone(),
            run.id.clone(),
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
        let events = tokio::time::timeout(std::time::Duration::from_secs(240), operator)
            .await
            .expect("the run ends within four minutes")
            .unwrap();
        let dir_run = dir.path().join("data/runs").join(&run.id);
        let readings = trical_readings::parse(
            std::fs::read(dir_run.join("readings.csv"))
                .unwrap()
                .as_slice(),
        )
        .unwrap()
        .readings;
        runs.push((pass_warnings(&events), readings));
    }
    let (clean_warnings, _) = &runs[0];
    assert!(clean_warnings.is_empty(), "a clean run: {clean_warnings:?}");
    // The bumped stop, by the simulator's record: on the stage one move per stop.
    let (warnings, readings) = &runs[1];
    let moves: Vec<trical_sim::TransientRecord> = bench
        .transients()
        .into_iter()
        .filter(|t| t.served_v.iter().all(|s| !s.is_empty()))
        .collect();
    let bumped_moves: Vec<usize> = moves
        .iter()
        .enumerate()
        .filter(|(_, m)| m.channels[1].offset_v != 0.0)
        .map(|(i, _)| i)
        .collect();
    assert_eq!(bumped_moves.len(), 1, "one move bumped");
    // The second run's stops are the last 54 moves.
    let stop = bumped_moves[0] + readings.len() - moves.len();
    let bumped = &readings[stop];
    let named = format!(
        "{} pass {} pos {} (phi {} deg): channel y is ",
        bumped.mounting, bumped.pass, bumped.position, bumped.phi_set_deg
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].starts_with(&named),
        "{} does not start with {named}",
        warnings[0]
    );
}
