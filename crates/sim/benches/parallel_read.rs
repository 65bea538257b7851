//! Reading three 34401A emulators at once (three threads) versus one after the other, with an
//! integration time of NPLC 10 (0.2 s simulated) scaled to 50 ms: the parallel read should cost
//! about one integration time, the sequential one three. Raw byte I/O on the ptys.
//!
//! Run: `cargo bench -p trical-sim --bench parallel_read` (prints the times and the ratio).

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::{remote, Client};
use trical_sim::{Role, SimBench, SimConfig};

const ROUNDS: u32 = 10;
const TIME_SCALE: f64 = 0.25;
const NPLC: f64 = 10.0;

fn main() {
    // `cargo test --benches` runs bench binaries with `--bench` absent: keep that quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let rounds = if quick { 2 } else { ROUNDS };
    let bench = SimBench::start(SimConfig::for_tests(TIME_SCALE)).expect("bench starts");
    let mut meters: Vec<Client> = [Role::DmmX, Role::DmmY, Role::DmmZ]
        .iter()
        .map(|role| {
            let mut dmm = Client::open(&bench.port(*role).expect("three 34401A"));
            remote(&mut dmm);
            dmm.command(&format!(
                "CONF:VOLT:DC 10;:VOLT:DC:NPLC {NPLC};:SAMP:COUN 1"
            ));
            assert_eq!(dmm.query("SYST:ERR?"), "+0,\"No error\"");
            dmm
        })
        .collect();
    let integration = Duration::from_secs_f64(NPLC / 50.0 * TIME_SCALE);

    let started = Instant::now();
    for _ in 0..rounds {
        for dmm in meters.iter_mut() {
            dmm.query("READ?");
        }
    }
    let sequential = started.elapsed() / rounds;

    let started = Instant::now();
    for _ in 0..rounds {
        std::thread::scope(|scope| {
            for dmm in meters.iter_mut() {
                scope.spawn(move || dmm.query("READ?"));
            }
        });
    }
    let parallel = started.elapsed() / rounds;

    let in_integrations = |d: Duration| d.as_secs_f64() / integration.as_secs_f64();
    println!("integration time per reading: {integration:?}");
    println!(
        "sequential (3 meters one after the other): {sequential:?} = {:.2} integration times",
        in_integrations(sequential)
    );
    println!(
        "parallel   (3 meters at once, 3 threads):  {parallel:?} = {:.2} integration times",
        in_integrations(parallel)
    );
    println!(
        "ratio parallel / sequential: {:.3}",
        parallel.as_secs_f64() / sequential.as_secs_f64()
    );
}
