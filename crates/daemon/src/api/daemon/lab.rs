//! The lab's page of benches (`GetLab`): each daemon reports its bench's state to the lab
//! database every [`LAB_REPORT_EVERY`], and reads every bench's last report back. Without a lab
//! database, or while it cannot be reached, the bench answers for itself alone and says why.

use std::sync::{Arc, Weak};
use std::time::Duration;

use trical_proto::v1 as pb;

use super::Daemon;

/// How often a daemon reports its bench to the lab database.
pub const LAB_REPORT_EVERY: Duration = Duration::from_secs(1);

impl Daemon {
    /// Says where this bench's console is reached (`[web] public_url`, else the address it
    /// serves on); once, later calls are ignored.
    pub fn set_console_url(&self, url: String) {
        let _ = self.console_url.set(url);
    }

    /// This bench now, as the lab page shows it.
    pub fn lab_bench(&self) -> pb::LabBench {
        let run = self.active_run_pb().unwrap_or_default();
        pb::LabBench {
            bench_id: self.index.bench_id().to_string(),
            reported_utc: crate::common::clock::now_utc(),
            age_s: 0.0,
            console_url: self.console_url.get().cloned().unwrap_or_default(),
            run_id: run.id,
            state: run.state,
            unit_serial: run.unit_serial,
            stops_done: run.stops_done,
            stops_total: run.stops_total,
            eta_s: run.eta_s,
            last_fault: run.last_fault,
            prompt: run.prompt.map(|p| p.text).unwrap_or_default(),
            time_scale: self.time_scale.get().copied().unwrap_or(1.0),
        }
    }

    /// Writes [`Daemon::lab_bench`] to the lab database (none configured: nothing to do).
    pub fn report_to_lab(&self) -> Result<(), String> {
        let Some(fleet) = self.fleet.get() else {
            return Ok(());
        };
        let bench = self.lab_bench();
        let json = serde_json::to_string(&bench).map_err(|e| e.to_string())?;
        fleet.query(|index| index.report_bench(&bench.bench_id, &json, &bench.reported_utc))
    }

    /// Every bench's last report, by bench id, each with its age; this bench alone (and the
    /// reason) without a reachable lab database.
    pub fn lab(&self) -> pb::Lab {
        let alone = |error: String| pb::Lab {
            benches: vec![self.lab_bench()],
            error,
        };
        let Some(fleet) = self.fleet.get() else {
            return alone("no lab database ([store] url): this bench only".to_string());
        };
        let rows = match fleet.query(|index| index.benches()) {
            Ok(rows) => rows,
            Err(e) => return alone(format!("the lab database cannot be reached: {e}")),
        };
        let own = self.index.bench_id();
        let mut benches: Vec<pb::LabBench> = rows
            .into_iter()
            .filter(|row| row.bench_id != own)
            .filter_map(|row| {
                let mut bench: pb::LabBench = serde_json::from_str(&row.status_json)
                    .map_err(|e| {
                        tracing::warn!(bench = %row.bench_id, error = %e,
                            "a bench's report in the lab database is not readable")
                    })
                    .ok()?;
                bench.bench_id = row.bench_id;
                bench.age_s = crate::common::clock::age_s(&row.updated_utc).unwrap_or(f64::NAN);
                bench.reported_utc = row.updated_utc;
                Some(bench)
            })
            .collect();
        // This bench as it is now, not as it last reported.
        benches.push(self.lab_bench());
        benches.sort_by(|a, b| a.bench_id.cmp(&b.bench_id));
        pb::Lab {
            benches,
            error: String::new(),
        }
    }
}

/// Reports `daemon`'s bench to the lab database every [`LAB_REPORT_EVERY`] on a thread of its
/// own, until the daemon is dropped. A database that is down is logged once until it is back.
pub fn report_to_lab_periodically(daemon: &Arc<Daemon>) {
    if daemon.fleet.get().is_none() {
        return;
    }
    let weak: Weak<Daemon> = Arc::downgrade(daemon);
    let spawned = std::thread::Builder::new()
        .name("lab-report".into())
        .spawn(move || {
            let mut failing = false;
            while let Some(daemon) = weak.upgrade() {
                match daemon.report_to_lab() {
                    Ok(()) if failing => {
                        tracing::info!("reporting the bench to the lab database again");
                        failing = false;
                    }
                    Ok(()) => {}
                    Err(e) if !failing => {
                        tracing::warn!(error = %e, "cannot report the bench to the lab database");
                        failing = true;
                    }
                    Err(_) => {}
                }
                drop(daemon);
                std::thread::sleep(LAB_REPORT_EVERY);
            }
        });
    if let Err(e) = spawned {
        tracing::error!(error = %e, "cannot start the lab report thread");
    }
}
