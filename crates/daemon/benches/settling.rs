//! The adaptive settling benchmark (issue 28): standard and extended calibrations on the
//! simulated bench with transients (A 5-50 ug, tau 3-30 s per move and channel, the fixture's
//! ringing; noise 2 uV, a motorised stage), over seeded benches, three ways:
//!
//! - **adaptive**: `[plan] settling = "adaptive"`, target standard error 0.2 uV;
//! - **fixed, sized for the slowest stop**: `settle_s` the longest any stop of that bench
//!   needs for its transient to fall below a tenth of its mean's standard error, and the
//!   readings the target needs (100 at 2 uV) at every stop;
//! - **the physical floor**: the adaptive run with each stop's settle replaced by its own
//!   transient's time (exponential and ringing) to fall below a tenth of its mean's standard
//!   error, known from the simulator's truth; the averaging and the moves kept. The floor at the
//!   per-reading noise instead (each transient below 2 uV) is printed too: a run stopped
//!   there leaves transients of about 10 standard errors in its means.
//!
//! Bench time is simulated seconds from the run's start to its end. Accuracy: the gravity
//! check's worst |g_p - g| and the worst coefficient error, medians over the seeds.
//!
//! `cargo bench -p tricald --bench settling` (`-- seeds N`, default 8).

#[path = "../tests/common/mod.rs"]
mod common;

use common::settling::{
    adaptive_plan, calibrate, transient_bench, transient_in_mean, Finished, TIME_SCALE,
};
use common::Stand;

/// The readings' noise and the target standard error of a mean, volts.
const NOISE_V: f64 = 2e-6;
const TARGET_STD_V: f64 = 2e-7;

fn main() {
    let seeds: u64 = std::env::args()
        .skip_while(|a| a != "seeds")
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or(8);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a runtime");
    for plan in ["standard", "extended"] {
        let mut rows = Vec::new();
        for seed in 1..=seeds {
            rows.push(runtime.block_on(compare(plan, seed)));
        }
        report(plan, &rows);
    }
}

/// One seed's three numbers and the two runs' accuracy.
struct Row {
    adaptive_s: f64,
    fixed_s: f64,
    floor_s: f64,
    floor_at_noise_s: f64,
    fixed_settle_s: f64,
    adaptive_gravity_g: f64,
    fixed_gravity_g: f64,
    adaptive_error: f64,
    fixed_error: f64,
    worst_transient_in_se: f64,
}

async fn compare(plan: &str, seed: u64) -> Row {
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, seed);
    let adaptive = calibrate(dir.path(), &bench, Stand::Motorised, plan, &adaptive_plan()).await;
    drop(bench);
    let stops = stop_moves(&adaptive);
    // Each stop's own floor: its transient below a tenth of its mean's standard error (and,
    // for the other floor, below one reading's noise), from the end of its move.
    let mut floor_settle_sum = 0.0;
    let mut floor_noise_sum = 0.0;
    let mut adaptive_settle_sum = 0.0;
    let mut slowest: f64 = 0.0;
    let mut worst_transient_in_se: f64 = 0.0;
    for (reading, record) in &stops {
        let n = reading.n_samples as f64;
        let std = reading.std_v.expect("stds");
        let own = (0..3)
            .map(|c| time_below(record, c, 0.1 * std[c] / n.sqrt()))
            .fold(0.0, f64::max);
        let at_noise = (0..3)
            .map(|c| time_below(record, c, NOISE_V))
            .fold(0.0, f64::max);
        floor_settle_sum += own;
        floor_noise_sum += at_noise;
        slowest = slowest.max(own);
        adaptive_settle_sum += reading.settling.expect("adaptive").settle_s / TIME_SCALE;
        for (transient, se) in transient_in_mean(reading, record) {
            worst_transient_in_se = worst_transient_in_se.max(transient.abs() / se);
        }
    }
    let floor_s = adaptive.bench_time_sim_s - adaptive_settle_sum + floor_settle_sum;
    let floor_at_noise_s = adaptive.bench_time_sim_s - adaptive_settle_sum + floor_noise_sum;
    // The fixed run on the same bench, its settle sized for that bench's slowest stop.
    let dir = tempfile::tempdir().unwrap();
    let bench = transient_bench(dir.path(), Stand::Motorised, seed);
    let samples = ((NOISE_V / TARGET_STD_V).powi(2)).ceil() as u32;
    let fixed_plan = format!("[plan]\nsettle_s = {}\n", slowest * TIME_SCALE);
    let fixed = common::settling::calibrate_samples(
        dir.path(),
        &bench,
        Stand::Motorised,
        plan,
        &fixed_plan,
        samples,
    )
    .await;
    Row {
        adaptive_s: adaptive.bench_time_sim_s,
        fixed_s: fixed.bench_time_sim_s,
        floor_s,
        floor_at_noise_s,
        fixed_settle_s: slowest,
        adaptive_gravity_g: adaptive.worst_gravity_g,
        fixed_gravity_g: fixed.worst_gravity_g,
        adaptive_error: adaptive.worst_error(),
        fixed_error: fixed.worst_error(),
        worst_transient_in_se,
    }
}

/// Simulated seconds until `record`'s channel `channel` (exponential and ringing) stays below
/// `level_v`.
fn time_below(record: &trical_sim::TransientRecord, channel: usize, level_v: f64) -> f64 {
    let exponential = record.time_below_s(channel, level_v);
    let ringing_v = record.channels[channel].ringing_v;
    let ringing = if ringing_v > level_v {
        record.ringing_tau_s * (ringing_v / level_v).ln()
    } else {
        0.0
    };
    exponential.max(ringing)
}

/// Each recorded stop with its move (on the stage every stop has its own).
fn stop_moves(done: &Finished) -> Vec<(&trical_solver::Reading, &trical_sim::TransientRecord)> {
    let moves = done.moves_with_readings();
    assert_eq!(moves.len(), done.readings.len(), "one move per stop");
    done.readings.iter().zip(moves).collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn report(plan: &str, rows: &[Row]) {
    let hours = |s: f64| s / 3600.0;
    for (seed, r) in rows.iter().enumerate() {
        println!(
            "{plan} seed {}: adaptive {:.2} h, fixed {:.2} h (settle {:.0} s), floor {:.2} h (at the noise {:.2} h); adaptive/fixed {:.3}, adaptive/floor {:.3}; worst transient in a mean {:.3} SE",
            seed + 1,
            hours(r.adaptive_s),
            hours(r.fixed_s),
            r.fixed_settle_s,
            hours(r.floor_s),
            hours(r.floor_at_noise_s),
            r.adaptive_s / r.fixed_s,
            r.adaptive_s / r.floor_s,
            r.worst_transient_in_se
        );
    }
    let ratio = |f: fn(&Row) -> f64| median(rows.iter().map(f).collect());
    let adaptive_g = ratio(|r| r.adaptive_gravity_g);
    let fixed_g = ratio(|r| r.fixed_gravity_g);
    println!(
        "{plan}: adaptive / fixed-worst-case bench time = {:.3} (median over {} seeds; worst {:.3})",
        ratio(|r| r.adaptive_s / r.fixed_s),
        rows.len(),
        rows.iter().map(|r| r.adaptive_s / r.fixed_s).fold(0.0, f64::max)
    );
    println!(
        "{plan}: adaptive / physical floor (0.1 SE) = {:.3} (median; worst {:.3}); adaptive / floor at the noise = {:.3}",
        ratio(|r| r.adaptive_s / r.floor_s),
        rows.iter().map(|r| r.adaptive_s / r.floor_s).fold(0.0, f64::max),
        ratio(|r| r.adaptive_s / r.floor_at_noise_s)
    );
    println!(
        "{plan}: the physical floor / fixed-worst-case = {:.3} (median; best {:.3}): no settling can do better",
        ratio(|r| r.floor_s / r.fixed_s),
        rows.iter().map(|r| r.floor_s / r.fixed_s).fold(f64::MAX, f64::min)
    );
    println!(
        "{plan}: median worst |g_p - g|: adaptive {:.3} ug, fixed {:.3} ug, ratio {:.3}; median worst coefficient error: adaptive {:.2e}, fixed {:.2e}",
        adaptive_g * 1e6,
        fixed_g * 1e6,
        adaptive_g / fixed_g,
        ratio(|r| r.adaptive_error),
        ratio(|r| r.fixed_error)
    );
}
