//! Live bench samples for `WatchBench`: the angle always; the chamber's temperatures and set
//! point when there is a chamber; the voltages when no run is measuring (a run's engine owns
//! the meters then, and its last recorded stop stands in).

use trical_proto::v1 as pb;

use crate::api::daemon::Daemon;

/// One sample of the bench now.
pub fn bench_sample(daemon: &Daemon) -> pb::BenchSample {
    let hardware = daemon.hardware();
    let mut errors = Vec::new();
    let angle_deg = hardware.read_angle_deg().unwrap_or_else(|e| {
        errors.push(e.to_string());
        f64::NAN
    });
    let busy = !daemon.bench_info().active_run_id.is_empty();
    let u_v = if busy {
        Vec::new()
    } else {
        match hardware.measure(1) {
            Ok(channels) => channels
                .iter()
                .map(|c| c.iter().sum::<f64>() / c.len().max(1) as f64)
                .collect(),
            Err(e) => {
                errors.push(e.to_string());
                Vec::new()
            }
        }
    };
    let chamber = hardware.chamber.as_ref().and_then(|_| {
        hardware
            .read_chamber()
            .map_err(|e| errors.push(e.to_string()))
            .ok()
    });
    pb::BenchSample {
        time_utc: crate::common::clock::now_utc(),
        angle_deg,
        u_v,
        temperature_c: chamber.map_or(f64::NAN, |c| c.air_c),
        error: errors.join("; "),
        block_temperature_c: chamber.and_then(|c| c.block_c).unwrap_or(f64::NAN),
        set_point_c: chamber.map_or(f64::NAN, |c| c.set_point_c),
    }
}
