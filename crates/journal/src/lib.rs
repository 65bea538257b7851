//! # trical-journal
//!
//! The crash-safe per-run journal of `tricald` (architecture.md, "Storage"). Each run is a
//! directory `<data_dir>/runs/<run_id>/` holding
//!
//! - `run.json`: [`RunMeta`], rewritten atomically (temp file, fsync, rename, directory fsync);
//! - `readings.csv`: the `trical-readings` header, then one row per recorded stop, each
//!   appended and fsynced before [`RunJournal::append_reading`] returns (the checkpoint);
//! - `events.jsonl`: one JSON object per line, each fsynced ([`RunJournal::append_event`]) or
//!   written at once and fsynced in groups ([`RunJournal::write_event`], then
//!   [`RunJournal::sync_events`] or an [`EventsSync`] handle);
//! - `result.json`: the solver's result, written atomically;
//! - `remeasured.csv`, only when a stop was measured again after the pass check: a `stop`
//!   column (the `readings.csv` row it replaces, from 1), then the `trical-readings` columns;
//!   appended and fsynced as readings are. `readings.csv` keeps the first measurement, so both
//!   are journalled; [`RunJournal::solved_readings`] gives the solve the newest of each stop.
//!
//! A kill or power cut can leave a torn last line (a file not ending in `\n`), and a power cut
//! zero-filled blocks among lines written but not yet synced: the torn tail is everything after
//! the last complete line before the first NUL byte (the journal never writes one). Reads drop
//! it with a `tracing::warn!` and report it in [`Recovered::dropped_torn_line`]; it is never
//! parsed as data. Opening a run ([`Journal::open_run`]) changes nothing, so readers can open a run the
//! engine is writing; the first append through a handle truncates a torn tail first (recorded in
//! [`RunJournal::repairs`]), so appends always start on a clean line and a reopened run never
//! loses or duplicates a recorded reading.

#![warn(missing_docs)]

mod error;
pub mod faults;
mod fsutil;
mod meta;
mod run;

use std::path::{Path, PathBuf};

pub use error::JournalError;
pub use meta::{ApprovalRecord, CertificateFacts, RunMeta, RunState};
pub use run::{EventsSync, Recovered, Repair, RunJournal};

use error::IoContext;
use fsutil::sync_dir;

/// Longest accepted run id, in bytes.
pub const MAX_ID_LEN: usize = 128;

/// The runs directory `<data_dir>/runs`: creates, opens and lists runs.
#[derive(Debug, Clone)]
pub struct Journal {
    runs: PathBuf,
}

impl Journal {
    /// Opens the journal under `data_dir`, creating `<data_dir>/runs` if needed.
    pub fn open(data_dir: &Path) -> Result<Journal, JournalError> {
        let runs = data_dir.join("runs");
        std::fs::create_dir_all(&runs).at(&runs)?;
        Ok(Journal { runs })
    }

    /// The runs directory.
    pub fn runs_dir(&self) -> &Path {
        &self.runs
    }

    /// Creates the directory of run `meta.id` with `run.json`, a header-only `readings.csv` and
    /// an empty `events.jsonl`, all fsynced. Fails with [`JournalError::Exists`] if the
    /// directory exists; a half-created directory is removed on error.
    pub fn create_run(&self, meta: &RunMeta) -> Result<RunJournal, JournalError> {
        let dir = self.run_dir(&meta.id)?;
        match std::fs::create_dir(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(JournalError::Exists {
                    id: meta.id.clone(),
                    path: dir,
                })
            }
            Err(source) => return Err(JournalError::Io { path: dir, source }),
        }
        let fill = || -> Result<RunJournal, JournalError> {
            let readings = dir.join(run::READINGS_CSV);
            let header = format!("{}\n", trical_readings::header_line());
            write_synced(&readings, header.as_bytes())?;
            write_synced(&dir.join(run::EVENTS_JSONL), b"")?;
            run::write_json(&dir.join(run::RUN_JSON), meta)?;
            sync_dir(&self.runs)?;
            RunJournal::open(&meta.id, dir.clone())
        };
        fill().inspect_err(|_| {
            let _ = std::fs::remove_dir_all(&dir);
        })
    }

    /// Opens an existing run without modifying it. [`JournalError::NotFound`] if there is no
    /// such run, [`JournalError::BadId`] for an id that cannot be a run directory name.
    pub fn open_run(&self, id: &str) -> Result<RunJournal, JournalError> {
        let dir = self.run_dir(id)?;
        if !dir.is_dir() {
            return Err(JournalError::NotFound {
                id: id.to_string(),
                path: dir,
            });
        }
        RunJournal::open(id, dir)
    }

    /// The ids of all runs (directories with valid id names), sorted.
    pub fn run_ids(&self) -> Result<Vec<String>, JournalError> {
        let mut ids = Vec::new();
        for entry in std::fs::read_dir(&self.runs).at(&self.runs)? {
            let entry = entry.at(&self.runs)?;
            let is_dir = entry.file_type().at(&entry.path())?.is_dir();
            if let Some(name) = entry.file_name().to_str() {
                if is_dir && check_id(name).is_ok() {
                    ids.push(name.to_string());
                }
            }
        }
        ids.sort();
        Ok(ids)
    }

    /// A new run id `<timestamp>-<serial>`: the timestamp is `now_utc` without separators or
    /// fractional seconds (`2026-12-13T16:31:02.5Z` -> `20261213T163102Z`), the serial has every
    /// character outside `A-Z a-z 0-9 _ -` replaced by `_` and is cut to 64 bytes. If a run
    /// with that id exists, `-2`, `-3`, ... is appended. Two concurrent callers can get the same
    /// id; [`Journal::create_run`] then fails with `Exists` for one of them.
    pub fn new_run_id(&self, unit_serial: &str, now_utc: &str) -> String {
        let mut stamp = String::new();
        let mut in_fraction = false;
        for c in now_utc.chars() {
            if c == '.' {
                in_fraction = true;
            } else if in_fraction && c.is_ascii_digit() {
                continue;
            } else {
                in_fraction = false;
                if c.is_ascii_alphanumeric() {
                    stamp.push(c);
                }
            }
        }
        let serial: String = unit_serial
            .trim()
            .chars()
            .map(|c| match c {
                'A'..='Z' | 'a'..='z' | '0'..='9' | '_' | '-' => c,
                _ => '_',
            })
            .take(64)
            .collect();
        let parts: Vec<&str> = [stamp.as_str(), serial.as_str()]
            .into_iter()
            .filter(|p| !p.is_empty())
            .collect();
        let base = if parts.is_empty() {
            "run".to_string()
        } else {
            parts.join("-")
        };
        let mut id = base.clone();
        let mut n = 2;
        while self.runs.join(&id).exists() {
            id = format!("{base}-{n}");
            n += 1;
        }
        id
    }

    fn run_dir(&self, id: &str) -> Result<PathBuf, JournalError> {
        check_id(id).map_err(|reason| JournalError::BadId {
            id: id.to_string(),
            reason,
            path: self.runs.clone(),
        })?;
        Ok(self.runs.join(id))
    }
}

/// Checks that `id` can name a run directory: non-empty, at most [`MAX_ID_LEN`] bytes, only
/// `A-Z a-z 0-9 . _ -`, no leading dot and no `..`.
fn check_id(id: &str) -> Result<(), &'static str> {
    if id.is_empty() {
        Err("empty")
    } else if id.len() > MAX_ID_LEN {
        Err("longer than 128 bytes")
    } else if id.contains(['/', '\\']) {
        Err("contains a path separator")
    } else if id.contains("..") {
        Err("contains `..`")
    } else if id.starts_with('.') {
        Err("starts with a dot")
    } else if !id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        Err("contains a character outside A-Z a-z 0-9 . _ -")
    } else {
        Ok(())
    }
}

/// Creates `path` with `bytes` and fsyncs it.
fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), JournalError> {
    use std::io::Write;
    let mut file = std::fs::File::create(path).at(path)?;
    file.write_all(bytes).at(path)?;
    file.sync_all().at(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_checked() {
        for good in ["20261213T163102Z-SN123", "a", "run-2", "x.y_z"] {
            assert_eq!(check_id(good), Ok(()), "{good}");
        }
        for bad in [
            "", "a/b", "..", "a..b", ".hidden", "a\\b", "sp ace", "é", "a\0",
        ] {
            assert!(check_id(bad).is_err(), "{bad:?}");
        }
        assert!(check_id(&"x".repeat(MAX_ID_LEN + 1)).is_err());
    }

    #[test]
    fn run_states_classify_and_serialise() {
        use RunState::*;
        for s in [Running, AwaitingOperator, Paused, Suspended] {
            assert!(s.is_active() && !s.is_terminal(), "{s}");
        }
        for s in [Completed, Aborted, Failed] {
            assert!(s.is_terminal() && !s.is_active(), "{s}");
        }
        let all = [
            Running,
            AwaitingOperator,
            Paused,
            Suspended,
            Completed,
            Aborted,
            Failed,
        ];
        for s in all {
            assert_eq!(
                serde_json::to_value(s).unwrap(),
                serde_json::json!(s.as_str())
            );
        }
    }
}
