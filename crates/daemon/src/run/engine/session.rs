//! One engine session on one run: its state ([`Engine`]), its start and end, and the result it
//! solves and stores after the last stop.

use super::halt::Halt;
use crate::bench::hardware::Hardware;
use crate::bench::operator::PromptHook;
use crate::run::handle::{Command, RunHandle};
use crate::run::results::CheckSource;
use crate::run::settings::EngineSettings;
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::{Duration, Instant};
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::TestPlan;

/// One engine session on one run.
pub struct Engine {
    pub(super) run: Arc<RunHandle>,
    /// The stops in the order they are taken (a sweep's plan at every set point).
    pub(super) plan: TestPlan,
    /// Each stop's chamber set point, C, in a temperature run.
    pub(super) set_points_c: Vec<Option<f64>>,
    /// The set point the block is soaked at (none yet in this session).
    pub(super) soaked_at: Option<f64>,
    pub(super) hardware: Arc<Hardware>,
    pub(super) settings: EngineSettings,
    pub(super) commands: Receiver<Command>,
    pub(super) hook: Option<Arc<dyn PromptHook>>,
    pub(super) check: Option<CheckSource>,
    pub(super) pause_requested: bool,
    /// In [`Engine::wait_out_journal`]: its waits do not halt on the journal's fault.
    pub(super) waiting_out_journal: bool,
    /// This session warned of the data disk's low space (once, until the space is back).
    pub(super) warned_low_space: bool,
    pub(super) prompt_counter: u64,
    /// The engine's clock for the soak history.
    pub(super) epoch: Instant,
    /// Every chamber poll of this session's soaks, for the overdrive's model.
    pub(super) soak_history: Vec<crate::run::overdrive::Sample>,
    /// The stop being taken, as its `stop_started` event named it.
    pub(super) current_stop: pb::StopRef,
    /// What shaped the last adaptively settled stop's time (for the ETA's pace).
    pub(super) last_settle: Option<crate::run::stop_pace::SettleTiming>,
}

/// A set point the chamber took: when (the middle of its write) and how long the write took.
#[derive(Debug, Clone, Copy)]
pub(super) struct ChamberWrite {
    pub(super) at: Instant,
    pub(super) took: Duration,
}

impl Engine {
    /// A session on `run` (its plan, at every set point of its sweep), the bench, the command
    /// channel and the prompt hook.
    pub fn new(
        run: Arc<RunHandle>,
        hardware: Arc<Hardware>,
        settings: EngineSettings,
        commands: Receiver<Command>,
        hook: Option<Arc<dyn PromptHook>>,
        check: Option<CheckSource>,
    ) -> Self {
        let meta = run.view().meta;
        let sequence = meta.sequence();
        let set_points_c = sequence
            .iter()
            .map(|s| meta.set_point_c(s.set_point))
            .collect();
        let plan = TestPlan {
            name: meta.plan.name.clone(),
            stops: sequence.iter().map(|s| s.stop).collect(),
        };
        Engine {
            run,
            plan,
            set_points_c,
            soaked_at: None,
            hardware,
            settings,
            commands,
            hook,
            check,
            pause_requested: false,
            waiting_out_journal: false,
            warned_low_space: false,
            prompt_counter: 0,
            epoch: Instant::now(),
            soak_history: Vec::new(),
            last_settle: None,
            current_stop: pb::StopRef::default(),
        }
    }

    /// Runs the session to its end and leaves the run in its final state for this session.
    pub fn run(mut self) {
        let outcome = self.work();
        let run = Arc::clone(&self.run);
        // No more commands: from here the run's state is final for this session, and no stop
        // is in progress when a client sees that state.
        run.detach();
        run.update(|v| {
            v.current = None;
            v.session = None;
        });
        match outcome {
            Ok(()) => {}
            Err(Halt::Pause) => run.set_state(RunState::Paused, None),
            Err(Halt::Shutdown) => {
                run.update(|v| v.meta.interrupted = true);
                run.set_state(
                    RunState::Paused,
                    Some("interrupted: the daemon stopped".to_string()),
                );
            }
            Err(Halt::Abort(reason)) => run.set_state(RunState::Aborted, Some(reason)),
            Err(Halt::Journal) => run.set_state(
                RunState::Failed,
                Some("the journal's fault escaped the plan's walk".to_string()),
            ),
            Err(Halt::Fail(reason)) => {
                run.emit(pb::run_event::Kind::Fault(reason.clone()));
                run.set_state(RunState::Failed, Some(reason));
            }
        }
        // Every event of the session is committed before the thread ends: a watcher that finds
        // the run ended and no engine on it finds the whole story in the history.
        run.flush_events();
        // A last write the disk refused (the final state's run.json, its events): retried
        // until the disk takes it, within the suspend limit (the run is at rest meanwhile;
        // its state is in the view and the index's retry).
        let started = std::time::Instant::now();
        let mut backoff = self.settings.backoff_initial;
        while let Some(reason) = run.journal_fault() {
            if started.elapsed() >= self.settings.suspend_limit {
                tracing::error!(run = %run.id, %reason,
                    "the run's last writes were not taken within the suspend limit; its journal is behind its view until the daemon restarts");
                break;
            }
            std::thread::sleep(backoff);
            if let Err(e) = run.retry_journal() {
                tracing::warn!(run = %run.id, error = %e, "the journal still cannot be written; retrying");
            }
            backoff = (backoff * 2).min(self.settings.backoff_max);
        }
        // The session's last writes are done: a run at rest holds no descriptor.
        run.with_journal(|j| j.close_files());
    }

    pub(super) fn finish(&mut self) -> Result<(), Halt> {
        let readings = self
            .run
            .with_journal(|j| j.solved_readings())
            .map_err(|e| Halt::Fail(format!("cannot read the journal: {e}")))?;
        let meta = self.run.view().meta;
        let solver = meta.solver.clone();
        let result = match &self.check {
            Some(source) => crate::run::results::check_run(
                &self.run.id,
                &readings,
                source,
                self.settings.g_mps2,
            ),
            None => {
                let options = self
                    .settings
                    .thermal
                    .as_ref()
                    .map(|t| t.models)
                    .unwrap_or_default();
                crate::run::results::solve_journalled(
                    &meta,
                    &readings,
                    &solver,
                    self.settings.g_mps2,
                    &options,
                    &crate::run::results::solve_options(
                        &self.settings.tolerances,
                        crate::run::results::run_model(&meta),
                    ),
                )
            }
        }
        .map_err(|e| Halt::Fail(format!("the readings cannot be solved: {e}")))?;
        while let Err(reason) = self.run.store_result(&result) {
            self.wait_out_journal(reason)?;
        }
        self.run.emit(pb::run_event::Kind::ResultReady(solver));
        self.run.update(|v| v.current = None);
        // The certificate is on disk before anyone hears of the completion: a client that
        // sees COMPLETED finds report.html, passport.txt and dcc.xml beside the result.
        let mut meta = self.run.view().meta;
        meta.state = RunState::Completed;
        self.run
            .with_journal(|j| {
                crate::run::results::store_certificate(j, &meta, &result, readings);
                Ok::<(), trical_journal::JournalError>(())
            })
            .ok();
        self.run.set_state(RunState::Completed, None);
        Ok(())
    }
}
