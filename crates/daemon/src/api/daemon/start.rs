//! StartRun: the request checked, the run created in the journal, and an engine spawned on it.

use super::plans::{check_plan, parse_plan};
use super::registry::Daemon;
use crate::common::error::invalid;
use crate::common::ApiError;
use crate::run::engine::Engine;
use crate::run::handle::RunHandle;
use crate::run::results::CheckSource;
use std::sync::{mpsc, Arc};
use trical_journal::{RunMeta, RunState};
use trical_proto::v1 as pb;
use trical_solver::SolverKind;

impl Daemon {
    /// Refuses a run of `stops` stops when the data disk has less free space than it needs
    /// (FAILED_PRECONDITION with the numbers); a disk whose space cannot be read is let be.
    fn check_disk_space(&self, stops: usize) -> Result<(), ApiError> {
        use crate::ops::disk::{mb, run_needs_bytes, space, MARGIN};
        let dir = self.journal.runs_dir();
        match space(dir) {
            Ok(s) => {
                let needs = run_needs_bytes(stops);
                if s.free_bytes < needs {
                    return Err(ApiError::FailedPrecondition(format!(
                        "the data disk ({}) has {} free of {}; a run of {stops} stops needs about {} \
                         (its estimate x{MARGIN}): free some space or move [storage] data_dir",
                        dir.display(),
                        mb(s.free_bytes),
                        mb(s.total_bytes),
                        mb(needs),
                    )));
                }
                Ok(())
            }
            Err(e) => {
                tracing::warn!(dir = %dir.display(), error = %e, "cannot read the data disk's free space");
                Ok(())
            }
        }
    }

    /// Starts a run.
    pub fn start_run(&self, request: &pb::StartRunRequest) -> Result<pb::Run, ApiError> {
        use crate::common::limits::{check_text, MAX_NAME_CHARS, MAX_NOTE_CHARS};
        use crate::common::limits::{MAX_OPERATOR_CHARS, MAX_UNIT_SERIAL_CHARS};
        check_text(
            "unit_serial",
            &request.unit_serial,
            MAX_UNIT_SERIAL_CHARS,
            false,
        )?;
        check_text("operator", &request.operator, MAX_OPERATOR_CHARS, false)?;
        check_text("notes", &request.notes, MAX_NOTE_CHARS, true)?;
        check_text("solver", &request.solver, MAX_NAME_CHARS, false)?;
        check_text("order", &request.order, MAX_NAME_CHARS, false)?;
        if request.unit_serial.trim().is_empty() {
            return Err(invalid(
                "unit_serial",
                "is empty: give the block's serial number",
            ));
        }
        if request.operator.trim().is_empty() {
            return Err(invalid("operator", "is empty: say who runs the test"));
        }
        let check_source = if request.plan.trim() == "check" {
            Some(self.latest_calibration(request.unit_serial.trim())?)
        } else {
            None
        };
        let plan = match &check_source {
            Some(_) => check_plan(&self.defaults.check_angles_deg),
            None => parse_plan(&request.plan, self.defaults.passes)?,
        };
        let solver = match request.solver.trim() {
            _ if check_source.is_some() => "check".to_string(),
            "" => crate::run::results::default_solver(&plan.mountings())
                .name()
                .to_string(),
            name => name
                .parse::<SolverKind>()
                .map_err(|e| invalid("solver", e))?
                .name()
                .to_string(),
        };
        check_text("model", &request.model, MAX_NAME_CHARS, false)?;
        let model = match request.model.trim() {
            "" => self.defaults.model,
            name => name
                .parse::<trical_solver::ModelKind>()
                .map_err(|e| invalid("model", e))?,
        };
        if model == trical_solver::ModelKind::SecondOrder && solver == "closed-form" {
            return Err(invalid(
                "model",
                "second-order needs the least-squares or mounting-aware solver: the closed form \
                 is linear"
                    .to_string(),
            ));
        }
        let sweep = self.parse_sweep(request, check_source.is_some())?;
        let facts = crate::run::certify::facts_of(request, &crate::common::clock::now_utc())?;
        if let Some(active) = self.active_run() {
            return Err(ApiError::FailedPrecondition(format!(
                "run {} is active ({:?}): pause or abort it first",
                active.id,
                active.state()
            )));
        }
        self.check_disk_space(
            plan.stops.len() * sweep.as_ref().map_or(1, |s| s.set_points_c.len().max(1)),
        )?;
        // The instruments' identities go into run.json: open the ones not open yet.
        self.hardware.identify();
        let now = crate::common::clock::now_utc();
        let id = self.journal.new_run_id(request.unit_serial.trim(), &now);
        let mut meta = RunMeta {
            id: id.clone(),
            unit_serial: request.unit_serial.trim().to_string(),
            operator: request.operator.trim().to_string(),
            plan_name: if request.plan.trim().is_empty() {
                "standard".to_string()
            } else {
                request.plan.trim().to_string()
            },
            plan,
            solver,
            model: model.name().to_string(),
            notes: request.notes.clone(),
            created_utc: now,
            state: RunState::Paused,
            daemon_version: env!("CARGO_PKG_VERSION").to_string(),
            instruments: self
                .hardware
                .entries()
                .into_iter()
                .map(|e| (e.role.clone(), e.identity_text()))
                .collect(),
            config: self.config_snapshot.clone(),
            check_standard_deviations: self.check_standard_deviations(),
            last_fault: None,
            coefficients_from_run: check_source.as_ref().map(|c| c.run.id.clone()),
            coefficients_from_bench: check_source.as_ref().map(|c| c.run.bench_id.clone()),
            checked_coefficients: check_source
                .as_ref()
                .map(|c| c.result.coefficients.clone())
                .filter(|c| c.len() == 12),
            interrupted: false,
            sweep,
            estimated_duration_s: 0.0,
            certificate: facts,
            approvals: Vec::new(),
            certificate_revision: 0,
        };
        meta.estimated_duration_s = self.settings.estimate_s(
            &meta.sequence(),
            meta.sweep
                .as_ref()
                .map(|s| s.set_points_c.as_slice())
                .unwrap_or_default(),
            self.hardware
                .read_chamber()
                .map(|c| c.block_or_air_c())
                .unwrap_or(20.0),
        );
        let journal = self.journal.create_run(&meta).map_err(|e| match &e {
            trical_journal::JournalError::Io { .. } => {
                ApiError::FailedPrecondition(crate::run::handle::host_fault_reason(&e))
            }
            _ => ApiError::Internal(e.to_string()),
        })?;
        let run = Arc::new(
            RunHandle::new(journal, meta, Vec::new(), 0)
                .map_err(|e| ApiError::Internal(e.to_string()))?,
        );
        self.adopt(&run);
        run.reindex();
        crate::common::lock(&self.live).insert(id, Arc::downgrade(&run));
        self.spawn_engine(&run)?;
        Ok(self.run_pb(&run))
    }

    /// The unit's latest completed calibration (not a check run) with a stored result: of
    /// every bench sharing the lab's database when there is one (and it answers), and of this
    /// bench (whose newest may not have reached the database yet); the newer of the two.
    pub(super) fn latest_calibration(
        &self,
        unit_serial: &str,
    ) -> Result<trical_store::HistoryEntry, ApiError> {
        let local = self
            .index
            .store()
            .latest_calibration(unit_serial)
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        let shared = match self.fleet.get() {
            Some(fleet) => match fleet.query(|db| db.latest_calibration(unit_serial)) {
                Ok(found) => found,
                Err(e) => {
                    tracing::warn!(unit = %unit_serial, error = %e,
                        "the lab database is unreachable: checking against this bench's latest calibration");
                    None
                }
            },
            None => None,
        };
        let key = |e: &trical_store::HistoryEntry| (e.run.created_utc.clone(), e.run.id.clone());
        [local, shared]
            .into_iter()
            .flatten()
            .max_by_key(key)
            .ok_or_else(|| {
                ApiError::FailedPrecondition(format!(
                    "unit {unit_serial:?} has no completed calibration to check: calibrate it first"
                ))
            })
    }

    /// The checked calibration of a check run: the coefficients recorded in its run.json at
    /// the start (or, for a run made before they were, its source run's result here).
    pub(super) fn check_source(&self, run: &RunHandle) -> Result<Option<CheckSource>, ApiError> {
        let meta = run.view().meta;
        let Some(source_id) = meta.coefficients_from_run else {
            return Ok(None);
        };
        let coefficients = match meta.checked_coefficients.as_deref() {
            Some(&[u0x, u0y, u0z, kxx, kxy, kxz, kyx, kyy, kyz, kzx, kzy, kzz]) => {
                trical_solver::Coefficients::new(
                    [u0x, u0y, u0z],
                    [[kxx, kxy, kxz], [kyx, kyy, kyz], [kzx, kzy, kzz]],
                )
            }
            _ => {
                let result = self.result_json(&source_id)?;
                crate::run::results::coefficients_of(&result).ok_or_else(|| {
                    ApiError::Internal(format!("run {source_id}'s result has no coefficients"))
                })?
            }
        };
        Ok(Some(CheckSource {
            run_id: source_id,
            coefficients,
        }))
    }

    pub(super) fn spawn_engine(&self, run: &Arc<RunHandle>) -> Result<(), ApiError> {
        let check = self.check_source(run)?;
        let (tx, rx) = mpsc::channel();
        let engine = Engine::new(
            Arc::clone(run),
            Arc::clone(&self.hardware),
            self.settings.clone(),
            rx,
            self.hook.clone(),
            check,
        );
        // Running before the thread starts, so a client never sees a started run as paused.
        run.set_state(RunState::Running, None);
        let thread = std::thread::Builder::new()
            .name(format!("run-{}", run.id))
            .spawn(move || engine.run())
            .expect("spawning a run thread");
        run.attach(tx, thread);
        Ok(())
    }
}
