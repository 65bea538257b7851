//! One 34401A reading through the real driver (`trical-instruments`) against the sim's
//! emulator over a pty, with the integration time scaled to (nearly) zero: the cost of the
//! serial round trip itself. Goal (issue 3): under 2 ms median.
//!
//! Run: `cargo bench -p trical-sim --bench driver_roundtrip` (prints median and 99th percentile).

use std::time::Instant;

use trical_instruments::{Dmm34401a, Dmm34401aOptions, PortSettings, Voltmeter};
use trical_sim::{Role, SimBench, SimConfig};

fn main() {
    // `cargo test --benches` runs bench binaries without `--bench`: keep that quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let rounds = if quick { 20 } else { 2000 };
    // 1e-9 wall seconds per simulated second: NPLC 0.02's 0.4 ms becomes 0.4 ps.
    let bench = SimBench::start(SimConfig::for_tests(1e-9)).expect("bench starts");
    let path = bench.port(Role::DmmX).expect("three 34401A");
    let settings = PortSettings {
        dsr_wait_ms: 0,
        ..Dmm34401a::default_settings()
    };
    let options = Dmm34401aOptions {
        nplc: 0.02,
        samples: 1,
        ..Default::default()
    };
    let mut dmm = Dmm34401a::open(&path, settings, options).expect("set-up");
    let mut times_us: Vec<f64> = (0..rounds)
        .map(|_| {
            let start = Instant::now();
            dmm.read_volts().expect("reading");
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times_us.sort_by(f64::total_cmp);
    let median = times_us[times_us.len() / 2];
    let p99 = times_us[(times_us.len() * 99) / 100];
    println!(
        "34401A READ? through the driver against the sim over a pty ({rounds} rounds): median {median:.0} us, 99th percentile {p99:.0} us (goal: median under 2000 us)"
    );
}
