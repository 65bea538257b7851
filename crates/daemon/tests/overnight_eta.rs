//! The ETA of the overnight sweep as shipped (issue 35): `config/sim.toml` and
//! `config/sim-bench.toml` as they are (transients, adaptive settling, the temperature floor,
//! the rate soak, the overdrive, the slow chamber), a 0/20/40 C sweep of the standard plan at
//! the shipped time scale, this program playing the operator through the API. A test binary
//! of its own, so that it runs alone: every wall millisecond of another test's load is a third
//! of a simulated second of its stops.

mod common;

use common::overnight::{run_night, Night};
use trical_proto::v1 as pb;

/// At a quarter, half and three quarters of the stops, the ETA the run showed against the
/// time that really remained: within 15 %. Seed 3 is the hardest of the benchmark's eight
/// (its first stops settle slowest, and the pace measured then carries forward); the ETA that
/// timed every stop at the mean of the stops so far said +16 % to +18 % there at a quarter.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_overnight_sweeps_eta_is_within_15_percent_at_a_quarter_half_and_three_quarters() {
    let night = Night {
        seed: 3,
        ..Night::default()
    };
    let result = run_night(&night).await;
    assert_eq!(result.state, pb::RunState::Completed);
    assert_eq!(result.stops, 162);
    for (percent, error) in [25, 50, 75].iter().zip(result.eta_errors) {
        eprintln!("at {percent} %: ETA error {:+.1} %", 100.0 * error);
    }
    for (percent, error) in [25, 50, 75].iter().zip(result.eta_errors) {
        assert!(
            error.abs() <= 0.15,
            "at {percent} % of the sweep the ETA was {:+.1} % off the time that really \
             remained (errors at 25/50/75 %: {:?})",
            100.0 * error,
            result.eta_errors
        );
    }
}
