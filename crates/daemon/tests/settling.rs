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
    adaptive_plan, adaptive_plan_at, adaptive_plan_with_limit, calibrate, transient_bench,
    transient_bench_at, transient_in_mean, Finished, SETTLE_LIMIT_SIM_S, TIME_SCALE,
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
    // At 4 times the other tests' time scale: their stops last under 0.1 wall second, where
    // each block's round trip to the meters, not the transient, sets the settle time (this
    // test's ratio fell to 0.9-1.4 on a machine where it had been 2.0-2.6).
    let time_scale = 4.0 * TIME_SCALE;
    let bench = transient_bench_at(dir.path(), Stand::Motorised, 33, time_scale);
    let done = calibrate(
        dir.path(),
        &bench,
        Stand::Motorised,
        "standard",
        &adaptive_plan_at(SETTLE_LIMIT_SIM_S, time_scale),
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
    // as long, by their medians, as the quarter that need the shortest. Measured at this time
    // scale: 2.6-2.8 on an idle machine (at the other tests' 0.0005, 2.0-2.6 once, then
    // 0.9-1.75 on a machine with slower round trips); a fixed settle (the mutation of this claim) gives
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
