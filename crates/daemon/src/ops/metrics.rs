//! Prometheus metrics: `[metrics] listen` serves `GET /metrics` in the Prometheus text
//! exposition format 0.0.4 (the `prometheus` crate's encoder), for a lab that watches its
//! benches with Prometheus and Grafana.
//!
//! Two kinds of series:
//! - **kept as things happen** (fed by every run's events, see [`Metrics::observe_event`], and
//!   by the engine): the counters `trical_faults_total`, `trical_suspensions_total`, and the
//!   histograms `trical_stop_duration_seconds` (taking a recorded stop: move, settle, measure) and
//!   `trical_soak_duration_seconds` (a set point commanded to its soak settled), in the
//!   daemon's wall-clock seconds;
//! - **read at each scrape** from what the daemon already knows (never by asking an
//!   instrument: a scrape adds no traffic to a serial line): the active run
//!   (`trical_run_state`, one-hot by state, `idle` when none; `trical_run_stops_done`,
//!   `trical_run_stops_planned`, `trical_run_eta_seconds`, `trical_run_info`), each instrument's
//!   `trical_instrument_up` and `trical_instrument_last_reply_age_seconds`, and the chamber's
//!   last reading (`trical_chamber_air_temperature_celsius`, `..._block_temperature_celsius`,
//!   `trical_chamber_set_point_celsius`, `trical_chamber_reading_age_seconds`). A series with
//!   nothing to say (no active run, no chamber, an instrument that never answered) is left
//!   out rather than shown as 0.
//!
//! Plus `trical_build_info{version, bench_id}` = 1.

use std::net::SocketAddr;
use std::time::Duration;

use prometheus::{
    Encoder, GaugeVec, Histogram, HistogramOpts, IntCounter, IntGaugeVec, Opts, Registry,
    TextEncoder,
};
use trical_proto::v1 as pb;

use crate::bench::hardware::Hardware;

/// The states `trical_run_state` has a series for: `idle` and every run state a run can be in.
pub const RUN_STATES: [&str; 8] = [
    "idle",
    "running",
    "awaiting_operator",
    "paused",
    "suspended",
    "completed",
    "aborted",
    "failed",
];

/// Upper bounds of the stop-duration histogram, seconds (a simulated stop takes
/// milliseconds, a real one tens of seconds).
const STOP_BUCKETS_S: [f64; 12] = [
    0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 25.0, 50.0, 100.0, 250.0,
];

/// Upper bounds of the soak-duration histogram, seconds (up to 8 h).
const SOAK_BUCKETS_S: [f64; 12] = [
    1.0, 5.0, 15.0, 60.0, 300.0, 900.0, 1800.0, 3600.0, 7200.0, 14400.0, 21600.0, 28800.0,
];

/// The daemon's metrics.
pub struct Metrics {
    registry: Registry,
    faults: IntCounter,
    suspensions: IntCounter,
    stop_duration: Histogram,
    soak_duration: Histogram,
    run_state: IntGaugeVec,
    run_info: IntGaugeVec,
    run_stops_done: IntGaugeVec,
    run_stops_planned: IntGaugeVec,
    run_eta: GaugeVec,
    instrument_up: IntGaugeVec,
    instrument_reply_age: GaugeVec,
    chamber_air: GaugeVec,
    chamber_block: GaugeVec,
    chamber_set_point: GaugeVec,
    chamber_age: GaugeVec,
    disk_free: GaugeVec,
    disk_total: GaugeVec,
}

impl Metrics {
    /// The metrics of the daemon of bench `bench_id`, all registered.
    pub fn new(bench_id: &str) -> Metrics {
        let registry = Registry::new();
        let add = |collector: Box<dyn prometheus::core::Collector>| {
            registry
                .register(collector)
                .expect("every metric has its own name");
        };
        let counter = |name: &str, help: &str| {
            let c = IntCounter::new(name, help).expect("valid metric");
            add(Box::new(c.clone()));
            c
        };
        let histogram = |name: &str, help: &str, buckets: &[f64]| {
            let h = Histogram::with_opts(HistogramOpts::new(name, help).buckets(buckets.to_vec()))
                .expect("valid metric");
            add(Box::new(h.clone()));
            h
        };
        let int_gauges = |name: &str, help: &str, labels: &[&str]| {
            let g = IntGaugeVec::new(Opts::new(name, help), labels).expect("valid metric");
            add(Box::new(g.clone()));
            g
        };
        let gauges = |name: &str, help: &str, labels: &[&str]| {
            let g = GaugeVec::new(Opts::new(name, help), labels).expect("valid metric");
            add(Box::new(g.clone()));
            g
        };
        let build_info = int_gauges(
            "trical_build_info",
            "The daemon's version and bench (always 1).",
            &["version", "bench_id"],
        );
        build_info
            .with_label_values(&[env!("CARGO_PKG_VERSION"), bench_id])
            .set(1);
        Metrics {
            faults: counter(
                "trical_faults_total",
                "Faults met by runs since the daemon started (each re-try, suspension or failure).",
            ),
            suspensions: counter(
                "trical_suspensions_total",
                "Times a run was suspended (waiting for an instrument) since the daemon started.",
            ),
            stop_duration: histogram(
                "trical_stop_duration_seconds",
                "Wall-clock time of taking each recorded stop (move, settle, measure).",
                &STOP_BUCKETS_S,
            ),
            soak_duration: histogram(
                "trical_soak_duration_seconds",
                "Wall-clock time from a set point commanded to the chamber settled in its band.",
                &SOAK_BUCKETS_S,
            ),
            run_state: int_gauges(
                "trical_run_state",
                "The active run's state, one series per state, 1 for the current one (idle: no active run).",
                &["state"],
            ),
            run_info: int_gauges(
                "trical_run_info",
                "The active run (always 1).",
                &["run_id", "unit_serial", "plan"],
            ),
            run_stops_done: int_gauges(
                "trical_run_stops_done",
                "Stops the active run has recorded.",
                &[],
            ),
            run_stops_planned: int_gauges(
                "trical_run_stops_planned",
                "Stops in the active run's plan.",
                &[],
            ),
            run_eta: gauges(
                "trical_run_eta_seconds",
                "The active run's estimated time to finish.",
                &[],
            ),
            instrument_up: int_gauges(
                "trical_instrument_up",
                "1 when the instrument answered its last request, else 0.",
                &["role", "kind", "port"],
            ),
            instrument_reply_age: gauges(
                "trical_instrument_last_reply_age_seconds",
                "Seconds since the instrument last answered (absent if it never has).",
                &["role"],
            ),
            chamber_air: gauges(
                "trical_chamber_air_temperature_celsius",
                "The chamber controller's process value (the air) at its last reading.",
                &[],
            ),
            chamber_block: gauges(
                "trical_chamber_block_temperature_celsius",
                "The block's sensor at the chamber's last reading (absent without one).",
                &[],
            ),
            chamber_set_point: gauges(
                "trical_chamber_set_point_celsius",
                "The set point the chamber held at its last reading.",
                &[],
            ),
            chamber_age: gauges(
                "trical_chamber_reading_age_seconds",
                "Seconds since the chamber's last reading.",
                &[],
            ),
            disk_free: gauges(
                "trical_data_disk_free_bytes",
                "Bytes the daemon may still write on its data directory's disk.",
                &[],
            ),
            disk_total: gauges(
                "trical_data_disk_total_bytes",
                "Size of the data directory's disk, bytes.",
                &[],
            ),
            registry,
        }
    }

    /// Counts what a run's event says: faults and suspensions.
    pub fn observe_event(&self, kind: &pb::run_event::Kind) {
        use pb::run_event::Kind;
        match kind {
            Kind::Fault(_) => self.faults.inc(),
            Kind::StateChanged(state) if *state == pb::RunState::Suspended as i32 => {
                self.suspensions.inc()
            }
            _ => {}
        }
    }

    /// Records a stop that took `duration` to take (move, settle, measure), when recorded.
    pub fn observe_stop(&self, duration: Duration) {
        self.stop_duration.observe(duration.as_secs_f64());
    }

    /// Records a soak that settled after `duration`.
    pub fn observe_soak(&self, duration: Duration) {
        self.soak_duration.observe(duration.as_secs_f64());
    }

    /// Every series now, in the Prometheus text format: the kept ones as they stand and the
    /// read-at-scrape ones from the `active` run, the bench's `hardware` and the data `disk`.
    pub fn render(
        &self,
        active: Option<pb::Run>,
        hardware: &Hardware,
        disk: Option<crate::ops::disk::DiskSpace>,
    ) -> String {
        self.read_bench(active, hardware);
        self.disk_free.reset();
        self.disk_total.reset();
        if let Some(d) = disk {
            self.disk_free
                .with_label_values::<&str>(&[])
                .set(d.free_bytes as f64);
            self.disk_total
                .with_label_values::<&str>(&[])
                .set(d.total_bytes as f64);
        }
        let mut out = Vec::new();
        if let Err(e) = TextEncoder::new().encode(&self.registry.gather(), &mut out) {
            tracing::error!(error = %e, "cannot encode the metrics");
        }
        String::from_utf8(out).unwrap_or_default()
    }

    fn read_bench(&self, active: Option<pb::Run>, hardware: &Hardware) {
        let current = match &active {
            Some(run) => state_label(run.state),
            None => "idle",
        };
        for state in RUN_STATES {
            self.run_state
                .with_label_values(&[state])
                .set(i64::from(state == current));
        }
        self.run_info.reset();
        self.run_stops_done.reset();
        self.run_stops_planned.reset();
        self.run_eta.reset();
        if let Some(run) = &active {
            self.run_info
                .with_label_values(&[&run.id, &run.unit_serial, &run.plan])
                .set(1);
            self.run_stops_done
                .with_label_values::<&str>(&[])
                .set(i64::from(run.stops_done));
            self.run_stops_planned
                .with_label_values::<&str>(&[])
                .set(i64::from(run.stops_total));
            if run.eta_s.is_finite() {
                self.run_eta.with_label_values::<&str>(&[]).set(run.eta_s);
            }
        }

        self.instrument_up.reset();
        self.instrument_reply_age.reset();
        for entry in hardware.entries() {
            self.instrument_up
                .with_label_values(&[&entry.role, &entry.kind, &entry.port])
                .set(i64::from(entry.status.connected));
            if let Some(at) = entry.status.last_reply {
                self.instrument_reply_age
                    .with_label_values(&[&entry.role])
                    .set(at.elapsed().as_secs_f64());
            }
        }

        for gauge in [
            &self.chamber_air,
            &self.chamber_block,
            &self.chamber_set_point,
            &self.chamber_age,
        ] {
            gauge.reset();
        }
        let last = *crate::common::lock(&hardware.last_chamber);
        if let Some((reading, at)) = last {
            self.chamber_air
                .with_label_values::<&str>(&[])
                .set(reading.air_c);
            if let Some(block_c) = reading.block_c {
                self.chamber_block
                    .with_label_values::<&str>(&[])
                    .set(block_c);
            }
            self.chamber_set_point
                .with_label_values::<&str>(&[])
                .set(reading.set_point_c);
            self.chamber_age
                .with_label_values::<&str>(&[])
                .set(at.elapsed().as_secs_f64());
        }
    }
}

/// `running` for `RUN_STATE_RUNNING`, ... (`idle` for an unknown number).
fn state_label(state: i32) -> &'static str {
    match pb::RunState::try_from(state) {
        Ok(pb::RunState::Running) => "running",
        Ok(pb::RunState::AwaitingOperator) => "awaiting_operator",
        Ok(pb::RunState::Paused) => "paused",
        Ok(pb::RunState::Suspended) => "suspended",
        Ok(pb::RunState::Completed) => "completed",
        Ok(pb::RunState::Aborted) => "aborted",
        Ok(pb::RunState::Failed) => "failed",
        _ => "idle",
    }
}

/// Renders the metrics at a scrape; `None` once the daemon is gone.
pub type Render = std::sync::Arc<dyn Fn() -> Option<String> + Send + Sync>;

/// Serves `GET /metrics` on `listener` until the task is aborted; each scrape calls `render`
/// on a blocking thread (the daemon's locks are std mutexes). When it gives nothing (the
/// daemon is gone) a scrape gets 503.
pub async fn serve(listener: tokio::net::TcpListener, render: Render) {
    use axum::http::{header, StatusCode};
    let app = axum::Router::new().route(
        "/metrics",
        axum::routing::get(move || {
            let render = std::sync::Arc::clone(&render);
            async move {
                let rendered = tokio::task::spawn_blocking(move || render())
                    .await
                    .ok()
                    .flatten();
                match rendered {
                    Some(text) => (
                        StatusCode::OK,
                        [(header::CONTENT_TYPE, prometheus::TEXT_FORMAT)],
                        text,
                    ),
                    None => (
                        StatusCode::SERVICE_UNAVAILABLE,
                        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
                        "the daemon is stopping\n".to_string(),
                    ),
                }
            }
        }),
    );
    if let Err(e) = axum::serve(listener, app).await {
        tracing::error!(error = %e, "the metrics endpoint stopped");
    }
}

/// Binds `[metrics] listen`, saying why it cannot.
pub async fn bind(listen: SocketAddr) -> Result<tokio::net::TcpListener, std::io::Error> {
    if !listen.ip().is_loopback() {
        tracing::warn!(%listen, "the metrics endpoint listens beyond loopback, without authentication");
    }
    tokio::net::TcpListener::bind(listen).await
}
