//! Live bench samples for `WatchBench`: the angle always; the chamber's temperatures and set
//! point when there is a chamber; the voltages read now when no run is measuring, and during a
//! run the ones its engine read last while a stop settled (it owns the meters; nothing reads
//! them twice), none between stops.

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
    let active = daemon.bench_info().active_run_id;
    let u_v = if !active.is_empty() {
        // The run's engine owns the meters: what it read last while a stop settled.
        daemon
            .run(&active)
            .ok()
            .and_then(|run| run.approach.latest_v())
            .map(|v| v.to_vec())
            .unwrap_or_default()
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
