//! Reading the history: ListRuns (paged, under the response limit), GetUnitHistory and GetRun.

use super::registry::Daemon;
use crate::common::error::invalid;
use crate::common::ApiError;
use trical_journal::RunState;
use trical_proto::v1 as pb;

/// The default and the largest page of `ListRuns`.
pub const DEFAULT_PAGE_SIZE: usize = 100;

/// The largest page of `ListRuns` (larger asks are served this many).
pub const MAX_PAGE_SIZE: usize = trical_store::MAX_PAGE_SIZE;

/// The most calibrations `GetUnitHistory` returns (the latest ones).
pub const MAX_HISTORY: usize = 1000;

/// The most check runs `GetUnitHistory` returns (the latest ones).
pub const MAX_CHECKS: usize = 100;

impl Daemon {
    /// One page of runs, newest first (see `ListRunsRequest` in the proto for the contract);
    /// a run in memory shows its live view (current stop, prompt, ETA).
    pub fn list_runs(
        &self,
        request: &pb::ListRunsRequest,
        state: Option<RunState>,
    ) -> Result<pb::ListRunsResponse, ApiError> {
        let page_size = match request.page_size {
            n if n < 0 => {
                return Err(invalid(
                    "page_size",
                    format!("is {n}: give 0 (the default, {DEFAULT_PAGE_SIZE}) to {MAX_PAGE_SIZE}"),
                ))
            }
            0 => DEFAULT_PAGE_SIZE,
            n => (n as usize).min(MAX_PAGE_SIZE),
        };
        let after = match request.page_token.as_str() {
            "" => None,
            token => Some(trical_store::Cursor::from_token(token).map_err(|_| {
                invalid(
                    "page_token",
                    "is not a token this server gave out: start again with an empty page_token",
                )
            })?),
        };
        let time = |field: &'static str, value: &str| -> Result<Option<String>, ApiError> {
            match value.trim() {
                "" => Ok(None),
                text => crate::common::clock::parse_utc(text)
                    .map(Some)
                    .map_err(|e| invalid(field, e)),
            }
        };
        let some = |text: &str| (!text.trim().is_empty()).then(|| text.trim().to_string());
        let filter = trical_store::RunFilter {
            unit_serial: some(&request.unit_serial),
            state: state.map(|s| s.as_str().to_string()),
            plan_name: some(&request.plan),
            created_after: time("created_after", &request.created_after)?,
            created_before: time("created_before", &request.created_before)?,
            bench_id: None,
        };
        let page = if request.all_benches {
            let Some(fleet) = self.fleet.get() else {
                return Err(ApiError::FailedPrecondition(
                    "all_benches: this daemon shares no lab database ([store] url in its config)"
                        .to_string(),
                ));
            };
            fleet
                .query(|db| db.list_runs(&filter, page_size, after.as_ref()))
                .map_err(|e| ApiError::Unavailable(format!("the lab database: {e}")))?
        } else {
            self.index
                .store()
                .list_runs(&filter, page_size, after.as_ref())
                .map_err(|e| ApiError::Internal(e.to_string()))?
        };
        // The page is cut short where it would outgrow the transport; the token then points
        // after the last run sent.
        let mut runs: Vec<pb::Run> = Vec::new();
        let mut bytes = 0;
        let mut next = page.next;
        for record in &page.runs {
            let mine = record.bench_id == self.index.bench_id();
            let run = match self.live_run(&record.id).filter(|_| mine) {
                Some(run) => self.run_pb(&run),
                None => crate::history::index::run_from_record(record),
            };
            bytes += prost::Message::encoded_len(&run) + 8;
            if bytes > crate::common::limits::MAX_RESPONSE_BYTES && !runs.is_empty() {
                next = runs.last().map(|last| trical_store::Cursor {
                    created_utc: last.created_utc.clone(),
                    id: last.id.clone(),
                });
                break;
            }
            runs.push(run);
        }
        Ok(pb::ListRunsResponse {
            runs,
            next_page_token: next.map(|c| c.to_token()).unwrap_or_default(),
        })
    }

    /// A unit's completed calibrations with their results, oldest first (one indexed query).
    pub fn unit_history(&self, unit_serial: &str, limit: i32) -> Result<pb::UnitHistory, ApiError> {
        let unit = unit_serial.trim();
        if unit.is_empty() {
            return Err(invalid(
                "unit_serial",
                "is empty: give the block's serial number",
            ));
        }
        let limit = match limit {
            n if n < 0 => return Err(invalid("limit", format!("is {n}: give 0 to {MAX_HISTORY}"))),
            0 => MAX_HISTORY,
            n => (n as usize).min(MAX_HISTORY),
        };
        // The lab's database when there is one and it answers, else this bench's index. One
        // more than asked tells whether older ones were left out.
        let local = || -> Result<_, ApiError> {
            let store = self.index.store();
            let internal = |e: trical_store::StoreError| ApiError::Internal(e.to_string());
            Ok((
                store.unit_history(unit, limit + 1).map_err(internal)?,
                store.unit_checks(unit, MAX_CHECKS).map_err(internal)?,
            ))
        };
        let ((mut entries, checks), source) = match self.fleet.get() {
            None => (local()?, "this bench".to_string()),
            Some(fleet) => match fleet.query(|db| {
                Ok((
                    db.unit_history(unit, limit + 1)?,
                    db.unit_checks(unit, MAX_CHECKS)?,
                ))
            }) {
                Ok(found) => (found, "lab database".to_string()),
                Err(e) => (
                    local()?,
                    format!("this bench only: the lab database is unreachable: {e}"),
                ),
            },
        };
        let mut truncated = entries.len() > limit;
        if truncated {
            entries.remove(0);
        }
        let coefficients = |flat: &[f64]| {
            (flat.len() == 12).then(|| pb::Coefficients {
                u0_v: flat[..3].to_vec(),
                k_v_per_g: flat[3..].to_vec(),
            })
        };
        // Newest first until the response would outgrow the transport, then oldest first.
        let mut calibrations = Vec::new();
        let mut bytes = 0;
        for entry in entries.iter().rev() {
            let calibration = pb::Calibration {
                run: Some(crate::history::index::run_from_record(&entry.run)),
                solver: entry.result.solver.clone(),
                model: entry.result.model.clone(),
                coefficients: coefficients(&entry.result.coefficients),
                std: coefficients(&entry.result.std),
                gravity_pass: entry.result.gravity_pass.unwrap_or(false),
                compared: crate::history::compare::parse_stored(&entry.result.comparison_json)
                    .iter()
                    .map(crate::history::compare::to_pb)
                    .collect(),
            };
            bytes += prost::Message::encoded_len(&calibration) + 8;
            if bytes > crate::common::limits::MAX_RESPONSE_BYTES {
                truncated = true;
                break;
            }
            calibrations.push(calibration);
        }
        calibrations.reverse();
        let changes = crate::history::compare::judged_changes(&calibrations);
        let check_standard = self.check_standards().iter().any(|s| s == unit);
        let charts = if check_standard {
            crate::history::compare::charts(&calibrations)
        } else {
            Vec::new()
        };
        Ok(pb::UnitHistory {
            unit_serial: unit.to_string(),
            changes,
            check_standard,
            charts,
            calibrations,
            truncated,
            source,
            checks: checks
                .iter()
                .map(crate::history::index::run_from_record)
                .collect(),
        })
    }

    /// The lab's check standards (`[lab] check_standards`).
    pub(super) fn check_standards(&self) -> Vec<String> {
        self.config_snapshot["lab"]["check_standards"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// What a run starting now names among its certificate's deviations: each check standard
    /// out of control at its latest calibration on this bench. A history that cannot be read
    /// is logged and names nothing (the run is not refused for it).
    pub(super) fn check_standard_deviations(&self) -> Vec<String> {
        let bench = self.index.bench_id().to_string();
        self.check_standards()
            .iter()
            .filter_map(|standard| match self.unit_history(standard, 0) {
                Ok(history) => crate::history::compare::check_standard_deviations(
                    standard,
                    &bench,
                    &history.charts,
                ),
                Err(e) => {
                    tracing::warn!(standard = %standard, error = ?e, "the check standard's history cannot be read");
                    None
                }
            })
            .collect()
    }

    /// Each coefficient's En number between two calibrations of a unit (the API's
    /// CompareUnit): the two runs named, else [`crate::history::compare::default_pair`].
    pub fn compare_unit(
        &self,
        request: &pb::CompareUnitRequest,
    ) -> Result<pb::UnitComparison, ApiError> {
        let history = self.unit_history(&request.unit_serial, 0)?;
        let calibrations = &history.calibrations;
        let unit = history.unit_serial.clone();
        let find = |run: &str, bench: &str, field: &'static str| -> Result<usize, ApiError> {
            calibrations
                .iter()
                .position(|c| {
                    c.run.as_ref().is_some_and(|r| {
                        r.id == run.trim()
                            && (bench.trim().is_empty() || r.bench_id == bench.trim())
                    })
                })
                .ok_or_else(|| {
                    invalid(
                        field,
                        format!("is {run}: not a completed calibration of {unit}"),
                    )
                })
        };
        let (a, b, chosen) = match (request.run_a.trim(), request.run_b.trim()) {
            ("", "") => crate::history::compare::default_pair(calibrations).ok_or_else(|| {
                ApiError::FailedPrecondition(format!(
                    "{unit} has {} completed calibration(s) ({}): a comparison needs two",
                    calibrations.len(),
                    history.source
                ))
            })?,
            (run_a, run_b) if !run_a.is_empty() && !run_b.is_empty() => (
                find(run_a, &request.bench_a, "run_a")?,
                find(run_b, &request.bench_b, "run_b")?,
                "the two runs asked for".to_string(),
            ),
            _ => {
                return Err(invalid(
                    if request.run_a.trim().is_empty() {
                        "run_a"
                    } else {
                        "run_b"
                    },
                    "is empty: give both run_a and run_b, or neither",
                ))
            }
        };
        let (ca, cb) = (&calibrations[a], &calibrations[b]);
        for c in [ca, cb] {
            if c.compared.is_empty() {
                return Err(ApiError::FailedPrecondition(format!(
                    "the result of run {} has no expanded uncertainties (its estimator gives                      no budget, or its index row predates them: `tricald reindex`)",
                    c.run.as_ref().map(|r| r.id.as_str()).unwrap_or("?")
                )));
            }
        }
        Ok(pb::UnitComparison {
            unit_serial: unit,
            coefficients: crate::history::compare::compare(ca, cb),
            a: Some(ca.clone()),
            b: Some(cb.clone()),
            source: history.source.clone(),
            chosen,
        })
    }

    /// One run: its live view when in memory, else its index row (or its journal, when the
    /// index has no row for it).
    pub fn get_run(&self, id: &str) -> Result<pb::Run, ApiError> {
        if let Some(run) = self.live_run(id) {
            return Ok(self.run_pb(&run));
        }
        if !id.is_empty() {
            if let Ok(Some(record)) = self.index.store().run(Some(self.index.bench_id()), id) {
                return Ok(crate::history::index::run_from_record(&record));
            }
        }
        let run = self.run(id)?;
        Ok(self.run_pb(&run))
    }
}
