//! Conversions between the daemon's types and the API's messages.

use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::{Reading, Stop};

use crate::run::view::RunView;

/// The API's state for a journalled state.
pub fn state_to_pb(state: RunState) -> pb::RunState {
    match state {
        RunState::Running => pb::RunState::Running,
        RunState::AwaitingOperator => pb::RunState::AwaitingOperator,
        RunState::Paused => pb::RunState::Paused,
        RunState::Suspended => pb::RunState::Suspended,
        RunState::Completed => pb::RunState::Completed,
        RunState::Aborted => pb::RunState::Aborted,
        RunState::Failed => pb::RunState::Failed,
    }
}

/// The journalled state for an API state (`None` for UNSPECIFIED).
pub fn state_from_pb(state: pb::RunState) -> Option<RunState> {
    Some(match state {
        pb::RunState::Unspecified => return None,
        pb::RunState::Running => RunState::Running,
        pb::RunState::AwaitingOperator => RunState::AwaitingOperator,
        pb::RunState::Paused => RunState::Paused,
        pb::RunState::Suspended => RunState::Suspended,
        pb::RunState::Completed => RunState::Completed,
        pb::RunState::Aborted => RunState::Aborted,
        pb::RunState::Failed => RunState::Failed,
    })
}

/// A stop as the API shows it.
pub fn stop_to_pb(stop: &Stop) -> pb::StopRef {
    pb::StopRef {
        mounting: stop.mounting.to_string(),
        pass: stop.pass,
        position: stop.position,
        phi_deg: stop.phi_deg,
        set_point_c: None,
    }
}

/// A recorded stop as the API shows it.
pub fn recorded_to_pb(r: &Reading) -> pb::StopRecorded {
    pb::StopRecorded {
        stop: Some(pb::StopRef {
            mounting: r.mounting.to_string(),
            pass: r.pass,
            position: r.position,
            phi_deg: r.phi_set_deg,
            set_point_c: None,
        }),
        phi_read_deg: r.phi_read_deg.unwrap_or(f64::NAN),
        u_v: r.u_v.to_vec(),
        std_v: r.std_v.map(|s| s.to_vec()).unwrap_or_default(),
        n_samples: r.n_samples,
        temperature_c: r.temperature_c.unwrap_or(f64::NAN),
        run_eta_s: 0.0,
        settling: r.settling.map(|s| pb::StopSettling {
            settle_s: s.settle_s,
            residual_v: s.residual_v.to_vec(),
            settled: s.settled,
        }),
    }
}

/// A run as the API shows it.
pub fn run_to_pb(view: &RunView) -> pb::Run {
    let meta = &view.meta;
    let total = meta.stop_count();
    // While an engine works on the run: its measured pace and learned soaks (crate::run::eta).
    let eta_s = match view.session {
        Some(_) if !meta.state.is_terminal() => {
            let set_points: &[f64] = meta
                .sweep
                .as_ref()
                .map(|s| s.set_points_c.as_slice())
                .unwrap_or_default();
            crate::run::eta::remaining_s(
                &meta.sequence(),
                set_points,
                view.stops_done,
                view.pace
                    .start_c
                    .unwrap_or_else(|| set_points.first().copied().unwrap_or(20.0)),
                &view.pace,
            )
        }
        _ => 0.0,
    };
    let mut run = pb::Run {
        id: meta.id.clone(),
        unit_serial: meta.unit_serial.clone(),
        operator: meta.operator.clone(),
        plan: meta.plan_name.clone(),
        solver: meta.solver.clone(),
        notes: meta.notes.clone(),
        state: state_to_pb(meta.state) as i32,
        stops_done: view.stops_done as u32,
        stops_total: total as u32,
        eta_s,
        current: view.current.as_ref().map(stop_to_pb),
        last_fault: meta.last_fault.clone().unwrap_or_default(),
        created_utc: meta.created_utc.clone(),
        prompt: view.prompt.clone(),
        instruments: meta.instruments.clone().into_iter().collect(),
        daemon_version: meta.daemon_version.clone(),
        coefficients_from_run: meta.coefficients_from_run.clone().unwrap_or_default(),
        coefficients_from_bench: meta.coefficients_from_bench.clone().unwrap_or_default(),
        bench_id: String::new(),
        set_points_c: meta
            .sweep
            .as_ref()
            .map(|s| s.set_points_c.clone())
            .unwrap_or_default(),
        order: meta
            .sweep
            .as_ref()
            .map(|s| s.order.name().to_string())
            .unwrap_or_default(),
        estimated_duration_s: meta.estimated_duration_s,
    };
    crate::common::limits::trim_run(&mut run);
    run
}
