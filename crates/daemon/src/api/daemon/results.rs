//! A run's result and certificate: reading, approving, re-solving with another estimator,
//! exporting the readings.

use super::registry::Daemon;
use crate::common::error::invalid;
use crate::common::ApiError;
use crate::run::handle::RunHandle;
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_solver::SolverKind;

impl Daemon {
    pub(super) fn result_json(&self, id: &str) -> Result<serde_json::Value, ApiError> {
        let run = self.run(id)?;
        run.with_journal(|j| j.result())
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .ok_or_else(|| {
                ApiError::NotFound(format!("run {id} has no result yet ({:?})", run.state()))
            })
    }

    /// The stored result of a run.
    pub fn result(&self, id: &str) -> Result<pb::RunResult, ApiError> {
        let run = self.run(id)?;
        let json = run
            .with_journal(|j| j.result())
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .ok_or_else(|| {
                ApiError::NotFound(format!("run {id} has no result yet ({:?})", run.state()))
            })?;
        Ok(self.result_pb(&run, &json))
    }

    /// A stored result with the run's current certificate (its id, approval and JSON).
    pub(super) fn result_pb(&self, run: &RunHandle, json: &serde_json::Value) -> pb::RunResult {
        let meta = &run.view().meta;
        let mut result = crate::run::results::result_to_pb(json);
        result.certificate_id = crate::run::certify::certificate_id(meta);
        if let Some(a) = crate::run::certify::current_approval(meta) {
            result.approved_by = a.by.clone();
            result.approved_utc = a.at_utc.clone();
        }
        let events = run
            .with_journal(|j| j.events())
            .map(|r| r.items)
            .unwrap_or_default();
        match crate::run::results::certificate(meta, json, Vec::new(), &events) {
            Ok(cert) => {
                result.certificate_json = serde_json::to_string(&cert).unwrap_or_default();
            }
            Err(e) => tracing::warn!(run = %meta.id, "no certificate for the result: {e}"),
        }
        result
    }

    /// Approves the run's current certificate: records who and when in `run.json` and the
    /// event journal, re-renders the certificate as approved.
    pub fn approve(&self, id: &str, by: &str) -> Result<pb::RunResult, ApiError> {
        crate::common::limits::check_text(
            "by",
            by,
            trical_report::MAX_CERTIFICATE_TEXT_CHARS,
            false,
        )?;
        if by.trim().is_empty() {
            return Err(invalid("by", "is empty: say who approves the certificate"));
        }
        let run = self.run(id)?;
        if run.state() != RunState::Completed {
            return Err(ApiError::FailedPrecondition(format!(
                "run {id} is {:?}, not completed: only a completed run's certificate can be \
                 approved",
                run.state()
            )));
        }
        let json = run
            .with_journal(|j| j.result())
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .ok_or_else(|| ApiError::FailedPrecondition(format!("run {id} has no result")))?;
        let meta = run.view().meta;
        if let Some(a) = crate::run::certify::current_approval(&meta) {
            return Err(ApiError::FailedPrecondition(format!(
                "certificate {} of run {id} is approved already (by {} at {})",
                a.certificate_id, a.by, a.at_utc
            )));
        }
        let record = trical_journal::ApprovalRecord {
            certificate_id: crate::run::certify::certificate_id(&meta),
            by: by.trim().to_string(),
            at_utc: crate::common::clock::now_utc(),
        };
        let text = format!("{} by {}", record.certificate_id, record.by);
        run.update(|v| v.meta.approvals.push(record));
        let meta = run.view().meta;
        run.with_journal(|j| j.write_meta(&meta))
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        run.emit(pb::run_event::Kind::Approved(text));
        run.flush_events();
        let readings = run
            .with_journal(|j| j.solved_readings())
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        let _ = run.with_journal(|j| {
            crate::run::results::store_certificate(j, &meta, &json, readings);
            Ok::<(), trical_journal::JournalError>(())
        });
        Ok(self.result_pb(&run, &json))
    }

    /// Solves a run's journalled readings again with another estimator and stores that result.
    /// `model` empty: the run's own.
    pub fn resolve(&self, id: &str, solver: &str, model: &str) -> Result<pb::RunResult, ApiError> {
        crate::common::limits::check_text(
            "solver",
            solver,
            crate::common::limits::MAX_NAME_CHARS,
            false,
        )?;
        crate::common::limits::check_text(
            "model",
            model,
            crate::common::limits::MAX_NAME_CHARS,
            false,
        )?;
        let run = self.run(id)?;
        let kind: SolverKind = solver.parse().map_err(|e| invalid("solver", e))?;
        let model = match model.trim() {
            "" => crate::run::results::run_model(&run.view().meta),
            name => name
                .parse::<trical_solver::ModelKind>()
                .map_err(|e| invalid("model", e))?,
        };
        if run.state() != RunState::Completed {
            return Err(ApiError::FailedPrecondition(format!(
                "run {id} is {:?}, not completed",
                run.state()
            )));
        }
        let readings = run
            .with_journal(|j| j.solved_readings())
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        let models = self
            .settings
            .thermal
            .as_ref()
            .map(|t| t.models)
            .unwrap_or_default();
        let json = crate::run::results::solve_journalled(
            &run.view().meta,
            &readings,
            kind.name(),
            self.settings.g_mps2,
            &models,
            &crate::run::results::solve_options(&self.settings.tolerances, model),
        )
        .map_err(ApiError::FailedPrecondition)?;
        // An approved certificate is kept as it was; the new result gets a new certificate.
        let before = run.view().meta;
        let replaces_approved = crate::run::certify::current_approval(&before).is_some();
        if replaces_approved {
            let old = crate::run::certify::certificate_id(&before);
            run.with_journal(|j| {
                crate::run::certify::keep_replaced(j.dir(), &old).map_err(|e| {
                    trical_journal::JournalError::Io {
                        path: j.dir().join(crate::run::certify::REPLACED_DIR),
                        source: e,
                    }
                })
            })
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        }
        run.store_result(&json)
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        run.update(|v| {
            v.meta.solver = kind.name().to_string();
            v.meta.model = model.name().to_string();
            if replaces_approved {
                v.meta.certificate_revision += 1;
            }
        });
        let meta = run.view().meta;
        run.with_journal(|j| j.write_meta(&meta))
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        run.reindex();
        run.emit(pb::run_event::Kind::ResultReady(kind.name().to_string()));
        run.flush_events();
        let _ = run.with_journal(|j| {
            crate::run::results::store_certificate(j, &meta, &json, readings.clone());
            Ok::<(), trical_journal::JournalError>(())
        });
        Ok(self.result_pb(&run, &json))
    }

    /// A run's readings.csv, byte for byte.
    /// The run's current certificate rendered as `trical report` writes it: report.html,
    /// passport.txt and dcc.xml.
    pub fn certificate_documents(&self, id: &str) -> Result<pb::CertificateDocuments, ApiError> {
        let run = self.run(id)?;
        let json = run
            .with_journal(|j| j.result())
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .ok_or_else(|| {
                ApiError::FailedPrecondition(format!(
                    "run {id} has no result yet ({:?}): its certificate comes with the result",
                    run.state()
                ))
            })?;
        let readings = run
            .with_journal(|j| j.solved_readings())
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        let events = run
            .with_journal(|j| j.events())
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .items;
        let meta = run.view().meta;
        let cert = crate::run::results::certificate(&meta, &json, readings, &events)
            .map_err(|e| ApiError::Internal(format!("the certificate of run {id}: {e}")))?;
        let render = |e: trical_report::ReportError| {
            ApiError::Internal(format!("the certificate of run {id}: {e}"))
        };
        Ok(pb::CertificateDocuments {
            run_id: id.to_string(),
            certificate_id: cert.certificate_id(),
            draft: cert.is_draft(),
            pass: cert.passed(),
            report_html: trical_report::certificate_html(&cert).map_err(render)?,
            passport_txt: trical_report::passport_text(&cert),
            dcc_xml: trical_report::dcc_xml(&cert)
                .map_err(|e| ApiError::Internal(format!("the DCC of run {id}: {e}")))?,
        })
    }

    /// The run's readings.csv, byte for byte.
    pub fn export(&self, id: &str) -> Result<Vec<u8>, ApiError> {
        self.run(id)?
            .with_journal(|j| j.readings_csv_bytes())
            .map_err(|e| ApiError::Internal(e.to_string()))
    }
}
