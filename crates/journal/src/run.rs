//! One run's directory: [`RunJournal`] appends readings line by line with an fsync each,
//! appends events either the same way or written now and fsynced later in groups (see
//! [`RunJournal::write_event`] and [`EventsSync`]), rewrites `run.json` and `result.json`
//! atomically, and reads everything back while dropping (never parsing) a torn tail.
//!
//! Opening a run does not modify it, so a reader may open a run that the engine is appending
//! to. A torn tail is cut off by the first append through a handle (see [`RunJournal::repairs`]),
//! so only the writer of a run ever truncates its files.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use trical_readings::ReadingsError;
use trical_solver::Reading;

use crate::error::{IoContext, JournalError};
use crate::fsutil::{atomic_write, read, split_torn};
use crate::meta::RunMeta;

/// The run metadata file.
pub(crate) const RUN_JSON: &str = "run.json";
/// The readings file.
pub(crate) const READINGS_CSV: &str = "readings.csv";
/// The event log.
pub(crate) const EVENTS_JSONL: &str = "events.jsonl";
/// The solver's result.
pub(crate) const RESULT_JSON: &str = "result.json";
/// Stops measured again after the pass check, each naming the `readings.csv` row it replaces.
pub(crate) const REMEASURED_CSV: &str = "remeasured.csv";
/// The first column of `remeasured.csv`: the 1-based number of the stop (its row in
/// `readings.csv`) that the row's reading replaces.
const REMEASURED_STOP_COLUMN: &str = "stop";

/// Items read back from a line-oriented file, and the torn last line dropped, if there was one.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered<T> {
    /// The items of the complete lines, in file order.
    pub items: Vec<T>,
    /// The text after the last `\n` (an interrupted write), which was not parsed.
    pub dropped_torn_line: Option<String>,
}

/// A torn tail cut off a file before this handle's first append to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repair {
    /// The file that was truncated.
    pub path: PathBuf,
    /// The text that was cut off.
    pub dropped: String,
}

/// An append-only line file and whether its tail has been checked since it was opened.
///
/// The file descriptor is opened by the first append and kept until [`LineFile::close`] (or
/// the handle's drop): reading never holds one, so a daemon that reads thousands of runs holds
/// descriptors only for the runs it is writing.
#[derive(Debug)]
struct LineFile {
    path: PathBuf,
    file: Option<File>,
    /// The header a new (empty) file starts with.
    header: Option<String>,
    checked: bool,
}

impl LineFile {
    /// A line file at `path`, not created until the first append; no descriptor is kept open.
    fn lazy(path: PathBuf, header: Option<String>) -> Self {
        LineFile {
            path,
            file: None,
            header,
            checked: false,
        }
    }

    /// A line file at `path`, created empty when absent; no descriptor is kept open.
    fn open(path: PathBuf, header: Option<String>) -> Result<Self, JournalError> {
        let file = Self::lazy(path, header);
        file.create_if_absent()?;
        Ok(file)
    }

    /// Creates the file empty when it is absent; true when it did.
    fn create_if_absent(&self) -> Result<bool, JournalError> {
        if self.path.exists() {
            return Ok(false);
        }
        OpenOptions::new()
            .append(true)
            .create(true)
            .open(&self.path)
            .at(&self.path)?;
        Ok(true)
    }

    /// The append descriptor, opened on first use.
    fn writer(&mut self) -> Result<&mut File, JournalError> {
        if self.file.is_none() {
            let file = OpenOptions::new()
                .append(true)
                .create(true)
                .open(&self.path)
                .at(&self.path)?;
            self.file = Some(file);
        }
        Ok(self.file.as_mut().expect("opened above"))
    }

    /// Closes the append descriptor (the next append opens it again and re-checks the tail).
    fn close(&mut self) {
        self.file = None;
        self.checked = false;
    }

    /// Fsyncs the file's data: through the open descriptor, or through a descriptor opened
    /// for the call (on Linux `fdatasync` flushes the file, whichever descriptor wrote it).
    fn sync(&self) -> Result<(), JournalError> {
        crate::faults::check(&self.path, crate::faults::Op::Sync).at(&self.path)?;
        match &self.file {
            Some(file) => file.sync_data().at(&self.path),
            None => sync_path(&self.path),
        }
    }

    /// Cuts a torn tail and writes the header into an empty file, so appends start clean.
    fn repair(&mut self, repairs: &mut Vec<Repair>) -> Result<(), JournalError> {
        let (clean, torn) = split_torn(&read(&self.path)?);
        let path = self.path.clone();
        let header = self.header.clone();
        let file = self.writer()?;
        if let Some(dropped) = torn {
            tracing::warn!(file = %path.display(), dropped = %dropped,
                "truncating a torn last line (an interrupted write) before appending");
            file.set_len(clean as u64).at(&path)?;
            repairs.push(Repair {
                path: path.clone(),
                dropped,
            });
        }
        if clean == 0 {
            if let Some(header) = &header {
                file.write_all(format!("{header}\n").as_bytes()).at(&path)?;
            }
        }
        file.sync_data().at(&path)
    }

    /// Appends one line (which must end in `\n`), and fsyncs it when `sync`; on failure, cuts
    /// the file back.
    fn append(
        &mut self,
        line: &str,
        sync: bool,
        repairs: &mut Vec<Repair>,
    ) -> Result<(), JournalError> {
        if !self.checked {
            self.repair(repairs)?;
            self.checked = true;
        }
        let path = self.path.clone();
        let file = self.writer()?;
        let before = file.metadata().at(&path)?.len();
        let written = crate::faults::check(&path, crate::faults::Op::Write)
            .and_then(|()| file.write_all(line.as_bytes()))
            .and_then(|()| {
                if sync {
                    crate::faults::check(&path, crate::faults::Op::Sync)?;
                    file.sync_data()
                } else {
                    Ok(())
                }
            });
        if let Err(source) = written {
            // Best effort: leave no partial line behind; re-check the tail on the next append.
            let _ = file.set_len(before).and_then(|()| file.sync_data());
            self.close();
            return Err(JournalError::Io {
                path: self.path.clone(),
                source,
            });
        }
        Ok(())
    }

    /// The complete lines' bytes and the torn tail, with a warning naming the file.
    fn read_complete(&self) -> Result<(Vec<u8>, Option<String>), JournalError> {
        let mut bytes = read(&self.path)?;
        let (clean, torn) = split_torn(&bytes);
        if let Some(dropped) = &torn {
            tracing::warn!(file = %self.path.display(), dropped = %dropped,
                "ignoring a torn last line (an interrupted write)");
        }
        bytes.truncate(clean);
        Ok((bytes, torn))
    }
}

/// Fsyncs a run's `events.jsonl` independently of its [`RunJournal`] (see
/// [`RunJournal::events_sync`]). It holds no descriptor between calls.
#[derive(Debug, Clone)]
pub struct EventsSync {
    path: PathBuf,
}

impl EventsSync {
    /// Fsyncs the file (`fdatasync` through a descriptor opened for the call, which on Linux
    /// flushes every page of the file, whichever descriptor wrote it): every line written
    /// through the journal before the call began is on the disk when this returns `Ok`.
    pub fn sync(&self) -> Result<(), JournalError> {
        sync_path(&self.path)
    }
}

/// Opens `path` and fdatasyncs it.
fn sync_path(path: &Path) -> Result<(), JournalError> {
    crate::faults::check(path, crate::faults::Op::Sync).at(path)?;
    File::open(path).and_then(|file| file.sync_data()).at(path)
}

/// An open run directory: `run.json`, `readings.csv`, `events.jsonl`, `result.json`, and
/// `remeasured.csv` once a stop was measured again after the pass check.
#[derive(Debug)]
pub struct RunJournal {
    id: String,
    dir: PathBuf,
    readings: LineFile,
    events: LineFile,
    remeasured: LineFile,
    repairs: Vec<Repair>,
    /// `readings.csv` has the pre-settling header (learnt on the first append).
    legacy_readings: Option<bool>,
}

impl RunJournal {
    /// Opens the files of an existing run directory (creating an absent readings or events
    /// file, empty) without changing their contents.
    pub(crate) fn open(id: &str, dir: PathBuf) -> Result<Self, JournalError> {
        Ok(RunJournal {
            id: id.to_string(),
            readings: LineFile::open(dir.join(READINGS_CSV), Some(trical_readings::header_line()))?,
            events: LineFile::open(dir.join(EVENTS_JSONL), None)?,
            remeasured: LineFile::lazy(
                dir.join(REMEASURED_CSV),
                Some(format!(
                    "{REMEASURED_STOP_COLUMN},{}",
                    trical_readings::header_line()
                )),
            ),
            dir,
            repairs: Vec::new(),
            legacy_readings: None,
        })
    }

    /// The run id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The torn tails this handle cut off before its first append to each file (also logged
    /// with `tracing::warn!`). Reads before that append report them as `dropped_torn_line`.
    pub fn repairs(&self) -> &[Repair] {
        &self.repairs
    }

    /// Reads `run.json`.
    pub fn meta(&self) -> Result<RunMeta, JournalError> {
        let path = self.dir.join(RUN_JSON);
        serde_json::from_slice(&read(&path)?).map_err(|source| JournalError::Json { path, source })
    }

    /// Replaces `run.json` atomically. Refuses metadata whose `id` is not this run's.
    pub fn write_meta(&self, meta: &RunMeta) -> Result<(), JournalError> {
        let path = self.dir.join(RUN_JSON);
        if meta.id != self.id {
            return Err(JournalError::Invalid {
                path,
                reason: format!("metadata of run {:?} given to run {:?}", meta.id, self.id),
            });
        }
        write_json(&path, meta)
    }

    /// Appends one reading as a `readings.csv` row and fsyncs it: when this returns `Ok`, the
    /// stop is recorded. Refuses a reading whose row would span lines (a newline in `time_utc`)
    /// or hold a NUL (which reads back as a torn tail).
    ///
    /// A file begun before the settling columns (its header is
    /// [`trical_readings::legacy_header_line`], a run resumed after an upgrade) gets rows in its
    /// own 14 columns; the stop's settling is then in its events only.
    pub fn append_reading(&mut self, reading: &Reading) -> Result<(), JournalError> {
        let row = if self.readings_are_legacy()? {
            trical_readings::format_legacy_row(reading)
        } else {
            trical_readings::format_row(reading)
        };
        if row.contains(['\n', '\r', '\0']) {
            return Err(JournalError::Invalid {
                path: self.readings.path.clone(),
                reason: format!("the reading's row would span lines: {row:?}"),
            });
        }
        self.readings
            .append(&format!("{row}\n"), true, &mut self.repairs)
    }

    /// Whether `readings.csv` has the header of files written before the settling columns.
    fn readings_are_legacy(&mut self) -> Result<bool, JournalError> {
        if let Some(legacy) = self.legacy_readings {
            return Ok(legacy);
        }
        let bytes = read(&self.readings.path)?;
        let first = bytes.split(|b| *b == b'\n').next().unwrap_or_default();
        let legacy = first == trical_readings::legacy_header_line().as_bytes();
        self.legacy_readings = Some(legacy);
        Ok(legacy)
    }

    /// The recorded readings. A header-only (or empty) file is zero readings; a bad complete
    /// line is [`JournalError::Corrupt`] with its line number.
    pub fn readings(&self) -> Result<Recovered<Reading>, JournalError> {
        let (bytes, dropped_torn_line) = self.readings.read_complete()?;
        let path = &self.readings.path;
        let items = match trical_readings::parse(bytes.as_slice()) {
            Ok(file) => file.readings,
            Err(ReadingsError::NoRows | ReadingsError::NoHeader) => Vec::new(),
            Err(ReadingsError::Io(source)) => {
                return Err(JournalError::Io {
                    path: path.clone(),
                    source,
                })
            }
            Err(e) => return Err(corrupt_readings(path, &e)),
        };
        Ok(Recovered {
            items,
            dropped_torn_line,
        })
    }

    /// Appends a stop measured again (after the pass check named the first reading out of
    /// family) as a `remeasured.csv` row and fsyncs it. `stop` is the 1-based number of the
    /// stop it replaces (its row in `readings.csv`, which stays as it was: both are kept, and
    /// [`RunJournal::solved_readings`] gives the solve the newest).
    pub fn append_remeasured(
        &mut self,
        stop: usize,
        reading: &Reading,
    ) -> Result<(), JournalError> {
        let row = format!("{stop},{}", trical_readings::format_row(reading));
        if row.contains(['\n', '\r', '\0']) {
            return Err(JournalError::Invalid {
                path: self.remeasured.path.clone(),
                reason: format!("the reading's row would span lines: {row:?}"),
            });
        }
        if self.remeasured.create_if_absent()? {
            // The run's first re-measurement: the file's directory entry on the disk before
            // its first row counts.
            crate::fsutil::sync_dir(&self.dir)?;
        }
        self.remeasured
            .append(&format!("{row}\n"), true, &mut self.repairs)
    }

    /// The stops measured again, in file order: each with the 1-based number of the stop it
    /// replaces. None when the run has no `remeasured.csv`.
    pub fn remeasured(&self) -> Result<Recovered<(usize, Reading)>, JournalError> {
        let path = &self.remeasured.path;
        if !path.exists() {
            return Ok(Recovered {
                items: Vec::new(),
                dropped_torn_line: None,
            });
        }
        let (bytes, dropped_torn_line) = self.remeasured.read_complete()?;
        let text = String::from_utf8_lossy(&bytes);
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default();
        let Some(reading_header) = header.strip_prefix(&format!("{REMEASURED_STOP_COLUMN},"))
        else {
            return Err(JournalError::Corrupt {
                path: path.clone(),
                line: 1,
                reason: format!("the header does not begin with {REMEASURED_STOP_COLUMN:?}"),
            });
        };
        let mut stops = Vec::new();
        let mut rows = format!("{reading_header}\n");
        for (index, line) in lines.enumerate() {
            let line_no = index as u64 + 2;
            let (stop, row) = line.split_once(',').unwrap_or((line, ""));
            let stop: usize = stop.trim().parse().map_err(|_| JournalError::Corrupt {
                path: path.clone(),
                line: line_no,
                reason: format!("{REMEASURED_STOP_COLUMN} {stop:?} is not a stop number"),
            })?;
            if stop == 0 {
                return Err(JournalError::Corrupt {
                    path: path.clone(),
                    line: line_no,
                    reason: format!("{REMEASURED_STOP_COLUMN} 0: stops count from 1"),
                });
            }
            stops.push(stop);
            rows.push_str(row);
            rows.push('\n');
        }
        let readings = match trical_readings::parse(rows.as_bytes()) {
            Ok(file) => file.readings,
            Err(ReadingsError::NoRows) => Vec::new(),
            Err(e) => return Err(corrupt_readings(path, &e)),
        };
        Ok(Recovered {
            items: stops.into_iter().zip(readings).collect(),
            dropped_torn_line,
        })
    }

    /// The readings the solve uses: `readings.csv`'s, each stop measured again replaced by its
    /// newest re-measurement (`remeasured.csv`). A re-measurement naming a stop beyond the
    /// recorded ones is [`JournalError::Corrupt`].
    pub fn solved_readings(&self) -> Result<Vec<Reading>, JournalError> {
        let mut readings = self.readings()?.items;
        for (stop, reading) in self.remeasured()?.items {
            match readings.get_mut(stop - 1) {
                Some(slot) => *slot = reading,
                None => {
                    return Err(JournalError::Corrupt {
                        path: self.remeasured.path.clone(),
                        line: 0,
                        reason: format!(
                            "a re-measurement of stop {stop}, of {} recorded",
                            readings.len()
                        ),
                    })
                }
            }
        }
        Ok(readings)
    }

    /// Appends one event (a JSON object) as a line of `events.jsonl` and fsyncs it.
    pub fn append_event(&mut self, event: &serde_json::Value) -> Result<(), JournalError> {
        self.append_event_line(event, true)
    }

    /// Writes one event (a JSON object) as a line of `events.jsonl` without waiting for the
    /// disk: the line survives the process being killed (it is in the kernel's page cache) but
    /// not a power cut until the next [`RunJournal::sync_events`] or [`EventsSync::sync`]
    /// returns. A caller that shows events to anyone must do so only after that sync (group
    /// commit: one fsync covers every line written before it began).
    pub fn write_event(&mut self, event: &serde_json::Value) -> Result<(), JournalError> {
        self.append_event_line(event, false)
    }

    fn append_event_line(
        &mut self,
        event: &serde_json::Value,
        sync: bool,
    ) -> Result<(), JournalError> {
        if !event.is_object() {
            return Err(JournalError::Invalid {
                path: self.events.path.clone(),
                reason: format!("an event must be a JSON object, not {event}"),
            });
        }
        // Compact JSON escapes newlines (and every control character) inside strings, so this
        // is one line without a NUL.
        self.events
            .append(&format!("{event}\n"), sync, &mut self.repairs)
    }

    /// Fsyncs `events.jsonl`: every line written before the call is on the disk when it
    /// returns `Ok`.
    pub fn sync_events(&self) -> Result<(), JournalError> {
        self.events.sync()
    }

    /// Fsyncs `readings.csv`, `remeasured.csv` (when there is one) and `events.jsonl`: lines an earlier writer (a killed process)
    /// wrote but had not synced yet, which the page cache still holds and reads return, are on
    /// the disk when this returns `Ok`. Whoever shows a reopened run's lines to anyone calls it
    /// first, so nothing shown can be lost to a later power cut.
    pub fn sync_files(&self) -> Result<(), JournalError> {
        self.readings.sync()?;
        if self.remeasured.path.exists() {
            self.remeasured.sync()?;
        }
        self.sync_events()
    }

    /// A handle that fsyncs `events.jsonl` on its own, so a committer thread can wait for the
    /// disk without holding the journal while the writer goes on writing.
    pub fn events_sync(&self) -> Result<EventsSync, JournalError> {
        Ok(EventsSync {
            path: self.events.path.clone(),
        })
    }

    /// Closes the descriptors appends opened (a run whose writing session ended). The next
    /// append opens them again; reads never need them.
    pub fn close_files(&mut self) {
        self.readings.close();
        self.events.close();
        self.remeasured.close();
    }

    /// How many file descriptors this handle holds open now (0 unless it has appended since
    /// it was opened or last closed).
    pub fn open_descriptors(&self) -> usize {
        usize::from(self.readings.file.is_some())
            + usize::from(self.events.file.is_some())
            + usize::from(self.remeasured.file.is_some())
    }

    /// The recorded events. Blank lines are skipped; a bad complete line is
    /// [`JournalError::Corrupt`] with its line number.
    pub fn events(&self) -> Result<Recovered<serde_json::Value>, JournalError> {
        let (bytes, dropped_torn_line) = self.events.read_complete()?;
        let mut items = Vec::new();
        for (index, line) in bytes.split(|&b| b == b'\n').enumerate() {
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let value = serde_json::from_slice(line).map_err(|e| JournalError::Corrupt {
                path: self.events.path.clone(),
                line: index as u64 + 1,
                reason: e.to_string(),
            })?;
            items.push(value);
        }
        Ok(Recovered {
            items,
            dropped_torn_line,
        })
    }

    /// Replaces `result.json` atomically.
    pub fn write_result(&self, result: &serde_json::Value) -> Result<(), JournalError> {
        write_json(&self.dir.join(RESULT_JSON), result)
    }

    /// Reads `result.json`; `None` when the run has no result yet.
    pub fn result(&self) -> Result<Option<serde_json::Value>, JournalError> {
        let path = self.dir.join(RESULT_JSON);
        match std::fs::read(&path) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(json_err(&path)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(JournalError::Io { path, source }),
        }
    }

    /// The bytes of `readings.csv` exactly as on disk (for download). While another handle is
    /// appending, the last line may be incomplete.
    pub fn readings_csv_bytes(&self) -> Result<Vec<u8>, JournalError> {
        read(&self.readings.path)
    }
}

/// Writes pretty JSON with a final newline, atomically.
pub(crate) fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), JournalError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(json_err(path))?;
    bytes.push(b'\n');
    atomic_write(path, &bytes)
}

fn json_err(path: &Path) -> impl Fn(serde_json::Error) -> JournalError + '_ {
    move |source| JournalError::Json {
        path: path.to_path_buf(),
        source,
    }
}

/// A readings parse error as [`JournalError::Corrupt`], its line number lifted out.
fn corrupt_readings(path: &Path, e: &ReadingsError) -> JournalError {
    use ReadingsError as E;
    let line = match e {
        E::MissingColumn { line, .. }
        | E::UnknownColumn { line, .. }
        | E::DuplicateColumn { line, .. }
        | E::BadCell { line, .. }
        | E::EmptyCell { line, .. }
        | E::PartialStd { line }
        | E::PartialSettling { line }
        | E::Malformed { line, .. } => *line,
        E::Io(_) | E::NoHeader | E::NoRows => 0,
    };
    let text = e.to_string();
    let reason = [format!("line {line}: "), format!("line {line}, ")]
        .iter()
        .find_map(|prefix| text.strip_prefix(prefix.as_str()))
        .unwrap_or(&text)
        .to_string();
    JournalError::Corrupt {
        path: path.to_path_buf(),
        line,
        reason,
    }
}
