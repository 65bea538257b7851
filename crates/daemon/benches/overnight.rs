//! The overnight sweep's benchmark (issue 35): the shipped bench (`config/sim.toml`,
//! `config/sim-bench.toml`: transients, adaptive settling, block time constant 1,800 s), a
//! 0/20/40 C sweep of the standard plan, seeded. For each method and seed it prints the sweep's
//! simulated hours, the ETA's errors at 25/50/75 % and the 12 temperature slopes against the
//! simulator's truth (RMS z, max |z|), the worst error of the coefficients at `T_ref`; then
//! the methods' ratios.
//!
//! `cargo bench -p tricald --bench overnight` (`-- seeds=N`: seeds 1..N, default 8;
//! `-- method=NAME`: only that method; `-- slopes`: every slope; `-- eta`: the ETA every 9 stops;
//! `-- seeds=3,4`: those seeds only; `-- scale=0.004`: wall seconds per simulated second,
//! default the shipped `config/sim.toml`'s (0.003); `-- keep=DIR`: leave each night's configuration and journal in
//! `DIR/<method>-<seed>`; `-- resolve=DIR`: run no night, solve the nights kept in `DIR` again
//! with this build, for a change of the solver in seconds instead of hours).

#[path = "../tests/common/mod.rs"]
mod common;

use common::overnight::{resolve_night, run_night, Night, NightResult};

/// The methods compared: a name, its `[thermal]` lines and its changes to the shipped
/// configuration. "today" is the shipped configuration before issue 35: one temperature per
/// set point, the band soak, and a stillness window of 0.2 wall seconds (67 simulated at the
/// shipped time scale, meant to be short).
const METHODS: [(&str, &str, &str); 2] = [
    (
        "today (per-set-point fit, band soak, 67 s stillness)",
        "overdrive = true\nfit = \"per-set-point\"\nsoak = \"band\"\ntemperature_floor = false",
        "stillness_window_s = 0.006=>stillness_window_s = 0.2",
    ),
    (
        "new (joint fit, rate soak, 2 s stillness)",
        "overdrive = true",
        "",
    ),
];

/// `FROM=>TO;FROM=>TO` as pairs.
fn replacements(text: &str) -> Vec<(String, String)> {
    text.split(';')
        .filter_map(|p| p.split_once("=>"))
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect()
}

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a runtime");
    let arg = |name: &str| {
        std::env::args().find_map(|a| a.strip_prefix(&format!("{name}=")).map(str::to_string))
    };
    // `seeds=N` runs seeds 1..=N; `seeds=3,4` runs those.
    let seeds: Vec<u64> = match arg("seeds") {
        Some(list) if list.contains(',') => {
            list.split(',').filter_map(|s| s.parse().ok()).collect()
        }
        Some(n) => (1..=n.parse().unwrap_or(8)).collect(),
        None => (1..=8).collect(),
    };
    let print_eta = std::env::args().any(|a| a == "eta");
    let only = arg("method");
    let print_slopes = std::env::args().any(|a| a == "slopes");
    // `-- scale=0.004`: a slower clock, so that the daemon's and the simulator's own wall-time
    // overheads (each wall millisecond is a third of a simulated second at the shipped 0.003)
    // inflate the simulated hours less.
    let time_scale: f64 = arg("scale")
        .and_then(|s| s.parse().ok())
        .filter(|s: &f64| s.is_finite() && *s > 0.0)
        .unwrap_or(Night::default().time_scale);
    // `-- replace=FROM=>TO;FROM=>TO`: try another daemon configuration.
    let replace = replacements(&arg("replace").unwrap_or_default());
    let keep = arg("keep").map(std::path::PathBuf::from);
    let resolve = arg("resolve").map(std::path::PathBuf::from);
    let mut summaries = Vec::new();
    for (name, thermal, shipped_changes) in METHODS {
        if only.as_deref().is_some_and(|m| !name.starts_with(m)) {
            continue;
        }
        let mut results: Vec<NightResult> = Vec::new();
        for &seed in &seeds {
            let night = Night {
                seed,
                thermal: thermal.to_string(),
                replace: [replacements(shipped_changes), replace.clone()].concat(),
                time_scale,
                keep: resolve.as_ref().or(keep.as_ref()).map(|d| {
                    d.join(format!(
                        "{}-{seed}",
                        name.split(' ').next().unwrap_or("night")
                    ))
                }),
                ..Night::default()
            };
            let r = if resolve.is_some() {
                runtime.block_on(resolve_night(&night))
            } else {
                runtime.block_on(run_night(&night))
            };
            let (rms, max) = r.slope_z_summary();
            println!(
                "{name}, seed {seed}: {:?}, {} stops, {:.2} simulated h ({:.2} h soaking, a stop settling {:.0} s and averaging {:.0} samples on the mean); ETA error at 25/50/75 %: \
                 {:+.1} / {:+.1} / {:+.1} %; slopes RMS z {rms:.2}, max |z| {max:.2}; worst \
                 error at T_ref {:.2e}",
                r.state,
                r.stops,
                r.sim_hours,
                r.soak_hours,
                r.mean_settle_s,
                r.mean_samples,
                100.0 * r.eta_errors[0],
                100.0 * r.eta_errors[1],
                100.0 * r.eta_errors[2],
                r.worst_reference_error
            );
            if print_eta {
                let n = r.eta_trace.len();
                for (i, (eta, left)) in r.eta_trace.iter().enumerate() {
                    let next = r.eta_trace.get(i + 1).map_or(0.0, |(_, l)| *l);
                    println!(
                        "    stop {i}/{n}: ETA {:.2} h, really left {:.2} h ({:+.1} %), the next stop {:.0} s",
                        eta / 3600.0,
                        left / 3600.0,
                        100.0 * (eta - left) / left,
                        left - next
                    );
                }
            }
            if print_slopes {
                for ((n, fitted, u, truth), z) in r.slopes.iter().zip(r.slope_z()) {
                    println!("    {n}: {fitted:.4e} +- {u:.1e} (truth {truth:.4e}, z {z:+.2})");
                }
            }
            results.push(r);
        }
        let hours: Vec<f64> = results.iter().map(|r| r.sim_hours).collect();
        let rms: Vec<f64> = results.iter().map(|r| r.slope_z_summary().0).collect();
        let max: Vec<f64> = results.iter().map(|r| r.slope_z_summary().1).collect();
        let mut worst: Vec<f64> = results.iter().map(|r| r.worst_reference_error).collect();
        worst.sort_by(f64::total_cmp);
        let median = worst[worst.len() / 2];
        let top = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        println!(
            "{name}: {} seeds: simulated hours mean {:.2} (max {:.2}); slopes RMS z max {:.2}, \
             max |z| max {:.2}; median worst error at T_ref {median:.2e}",
            results.len(),
            hours.iter().sum::<f64>() / hours.len() as f64,
            top(&hours),
            top(&rms),
            top(&max)
        );
        summaries.push((name, hours.iter().sum::<f64>() / hours.len() as f64, median));
    }
    if let [(a, hours_a, err_a), (b, hours_b, err_b)] = summaries.as_slice() {
        println!(
            "{b} / {a}: simulated hours {:.3}, median worst error at T_ref {:.3}",
            hours_b / hours_a,
            err_b / err_a
        );
    }
}
