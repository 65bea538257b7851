//! Adaptive settling on the simulated bench with transients (trical-sim's `[transient]`: after
//! every move each channel approaches its value as `A exp(-t / tau)`, A 5-50 ug, tau 3-30 s,
//! plus the fixture's ringing), through the real daemon, gRPC server and drivers over ptys.
//!
//! The truth is the simulator's own record of every move's transient and of the transient in
//! every reading it served: the transient left in a recorded mean is the mean of the transient
//! in the readings that mean averaged (the last `n_samples` of its move), which the daemon
//! never sees.

mod common;

use common::settling::{
    adaptive_plan, adaptive_plan_with_limit, calibrate, transient_bench, transient_in_mean,
    Finished, TIME_SCALE,
};
use common::Stand;
use trical_sim::Fault;
use trical_solver::Reading;

/// For each recorded stop that ends its move (in order) and channel: the transient in its mean
/// and the mean's standard error, volts. The moves that served readings, in order, are the
/// stops'; a stop at the angle of the stop before it in the same mounting (position 1 of the
/// next pass after position 9, on a manual head: no turn) shares that stop's move, and only
/// the later of the two is judged (the readings of the earlier lie somewhere before it).
fn transient_in_means(done: &Finished, stand: Stand) -> Vec<[(f64, f64); 3]> {
    let moves = done.moves_with_readings();
    let ends_its_move: Vec<bool> = (0..done.readings.len())
        .map(|i| {
            done.readings.get(i + 1).is_none_or(|next| {
                let r = &done.readings[i];
                stand == Stand::Motorised
                    || next.mounting != r.mounting
                    || tricald::run::engine::angle_distance_deg(next.phi_set_deg, r.phi_set_deg)
                        > 1e-9
            })
        })
        .collect();
    let judged: Vec<&Reading> = done
        .readings
        .iter()
        .zip(&ends_its_move)
        .filter(|(_, ends)| **ends)
        .map(|(r, _)| r)
        .collect();
    assert_eq!(moves.len(), judged.len(), "one move with readings per stop");
    judged
        .into_iter()
        .zip(moves)
        .map(|(r, t)| transient_in_mean(r, t))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fixed_settle_shorter_than_the_transients_biases_the_coefficients_and_adaptive_settling_does_not(
) {
    let dir = tempfile::tempdir().unwrap();
    // Fixed: 2 simulated seconds after each move, 5 readings.
    let fixed_bench = transient_bench(dir.path(), Stand::Manual, 21);
    let fixed = calibrate(
        dir.path(),
        &fixed_bench,
        Stand::Manual,
        "standard",
        &format!("[plan]\nsettle_s = {}\n", 2.0 * TIME_SCALE),
    )
    .await;
    drop(fixed_bench);
    let fixed_means = transient_in_means(&fixed, Stand::Manual);
    let fixed_worst_ratio = fixed_means
        .iter()
        .flatten()
        .map(|(t, se)| t.abs() / se)
        .fold(0.0, f64::max);
    assert!(
        fixed_worst_ratio > 10.0,
        "a 2 s settle leaves transients of {fixed_worst_ratio:.1} standard errors"
    );

    let dir2 = tempfile::tempdir().unwrap();
    let adaptive_bench = transient_bench(dir2.path(), Stand::Manual, 21);
    let adaptive = calibrate(
        dir2.path(),
        &adaptive_bench,
        Stand::Manual,
        "standard",
        &adaptive_plan(),
    )
    .await;
    let means = transient_in_means(&adaptive, Stand::Manual);
    for r in &adaptive.readings {
        let settling = r.settling.expect("adaptive stops say how they settled");
        assert!(settling.settled, "settled: {r:?}");
    }
    assert_eq!(means.len(), 50, "50 of the 54 stops end their move");
    for (stop, channels) in means.iter().enumerate() {
        for (c, (transient, se)) in channels.iter().enumerate() {
            assert!(
                transient.abs() < 0.1 * se,
                "stop {stop} channel {c}: a transient of {transient:.3e} V left in a mean of standard error {se:.3e} V"
            );
        }
    }
    assert_eq!(
        adaptive.run.stops_done, 54,
        "every stop recorded once, none measured again"
    );
    assert!(
        !adaptive.deviations.contains("NOT settled"),
        "no stop flagged"
    );
    assert!(
        adaptive
            .deviations
            .contains("Settling: each stop was read from the end of its move")
            && adaptive
                .deviations
                .contains("over 54 stops; every stop settled."),
        "the certificate states the settling criterion"
    );
    // The coefficients: the fixed run's bias is many times the adaptive run's error.
    let (fixed_error, adaptive_error) = (fixed.worst_error(), adaptive.worst_error());
    assert!(
        fixed_error > 5.0 * adaptive_error,
        "worst coefficient error: fixed {fixed_error:.3e}, adaptive {adaptive_error:.3e}"
    );
    assert!(
        adaptive_error < 3e-6,
        "adaptive worst coefficient error {adaptive_error:.3e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_motorised_stage_settles_each_stop_by_its_readings_too() {
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, 33);
    let done = calibrate(
        dir.path(),
        &bench,
        Stand::Motorised,
        "standard",
        &adaptive_plan(),
    )
    .await;
    let means = transient_in_means(&done, Stand::Motorised);
    let settle: Vec<f64> = done
        .readings
        .iter()
        .map(|r| r.settling.expect("settling recorded").settle_s)
        .collect();
    for (stop, channels) in means.iter().enumerate() {
        for (c, (transient, se)) in channels.iter().enumerate() {
            assert!(
                transient.abs() < 0.1 * se,
                "stop {stop} channel {c}: {transient:.3e} V in a mean of standard error {se:.3e} V"
            );
        }
    }
    // Each stop as long as its own transient: the quarter of the stops whose move's slowest
    // channel needs the longest to decay to the target (`tau ln(|A| / target)`, from the
    // simulator's record of that move, which the daemon never sees) settle at least 1.5 times
    // as long, by their medians, as the quarter that need the shortest. Measured: 2.0-2.6 on an
    // idle machine, 1.9-2.5 beside a build; a fixed settle (the mutation of this claim) gives
    // 1.03-1.04. (A rank correlation was tried first: it is 0.35-0.80 for adaptive settling
    // and 0.54-0.70 for the fixed settle, since the stops' wall-clock durations share the
    // moves' lengths; it is printed, not judged.)
    let moves = done.moves_with_readings();
    assert_eq!(moves.len(), settle.len(), "one move per stop on the stage");
    let needed: Vec<f64> = moves
        .iter()
        .map(|m| {
            m.channels
                .iter()
                .map(|c| c.tau_s * (c.amplitude_v.abs() / 2e-7).max(1.0).ln())
                .fold(0.0, f64::max)
        })
        .collect();
    let rho = spearman(&settle, &needed);
    let (slow, quick) = quartile_medians(&settle, &needed);
    eprintln!(
        "settle time against the transient's decay: Spearman rho {rho:.2}; median settle of the \
         quarter of stops that need the longest {slow:.4} s, of the quarter that need the \
         shortest {quick:.4} s (ratio {:.2})",
        slow / quick
    );
    assert!(
        slow / quick >= 1.5,
        "the settle times do not follow the transients: the slowest quarter's median {slow:.4} s \
         is {:.2} times the quickest's {quick:.4} s (Spearman rho {rho:.2})",
        slow / quick
    );
}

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
    let done = calibrate(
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

/// The median of `settle` over the quarter of the stops whose `needed` is largest, and over the
/// quarter whose `needed` is smallest.
fn quartile_medians(settle: &[f64], needed: &[f64]) -> (f64, f64) {
    let mut order: Vec<usize> = (0..needed.len()).collect();
    order.sort_by(|&i, &j| needed[i].total_cmp(&needed[j]));
    let quarter = (order.len() / 4).max(1);
    let median = |idx: &[usize]| {
        let mut v: Vec<f64> = idx.iter().map(|&i| settle[i]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (
        median(&order[order.len() - quarter..]),
        median(&order[..quarter]),
    )
}

/// Spearman's rank correlation of two samples (ties ranked by position).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let ranks = |v: &[f64]| {
        let mut order: Vec<usize> = (0..v.len()).collect();
        order.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (rank, &i) in order.iter().enumerate() {
            r[i] = rank as f64;
        }
        r
    };
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let mean = (n - 1.0) / 2.0;
    let cov: f64 = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| (x - mean) * (y - mean))
        .sum();
    let var: f64 = ra.iter().map(|x| (x - mean).powi(2)).sum();
    cov / var
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_that_never_settles_is_measured_again_then_flagged_and_the_run_completes() {
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Manual, 44);
    // The first move the run makes is the mount of M1: its stop 1 creeps on channel y.
    bench
        .inject(Fault::Creep {
            channel: 1,
            volts_per_s: 1e-6,
        })
        .unwrap();
    let done = calibrate(
        dir.path(),
        &bench,
        Stand::Manual,
        "standard",
        &adaptive_plan_with_limit(500.0),
    )
    .await;
    let flagged: Vec<(String, u32, u32)> = done
        .readings
        .iter()
        .filter(|r| !r.settling.expect("settling recorded").settled)
        .map(|r| (r.mounting.to_string(), r.pass, r.position))
        .collect();
    assert_eq!(flagged, vec![("M1".to_string(), 1, 1)]);
    assert_eq!(done.readings.len(), 54, "the run completes");
    let html = &done.deviations;
    assert!(
        html.contains("Stop re-measured at M1 pass 1 position 1: channel y did not settle within"),
        "{html}"
    );
    assert!(
        html.contains(
            "Stop recorded as NOT settled at M1 pass 1 position 1: channel y did not settle within"
        ),
        "{html}"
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
