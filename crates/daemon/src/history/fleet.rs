//! A lab's shared history: with `[store] url = "postgres://..."` every bench's daemon also
//! writes its runs and results, tagged with its `[bench] id`, to one PostgreSQL database, so
//! that a unit's history, the runs of every bench and a check run's "latest calibration" span
//! the lab.
//!
//! Invariants:
//! - A run never waits for the shared database. Every change is written to the embedded
//!   index and, in the same transaction, queued in its outbox; a replay thread sends the
//!   queued runs' current rows, in order, each once, and only then removes them (and the
//!   entries its row covers) from the outbox. A
//!   database that is down (or a daemon killed meanwhile) leaves them queued; they go out when
//!   it is back. Rows are upserted by (bench, run), so a replay sent twice leaves one row.
//! - Reads of the shared database fail fast (a connect timeout, a dropped connection is
//!   reconnected on the next call), and every caller has a local fallback or says the shared
//!   database is unreachable.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use trical_store::{Index, StoreError};

use crate::history::index::RunIndex;

/// Outbox entries sent to the shared database in one transaction.
const REPLAY_BATCH: usize = 200;
/// The longest wait between replay attempts while the database is unreachable.
const MAX_BACKOFF: Duration = Duration::from_secs(10);

/// The connection to the shared database and the replay of the outbox.
pub struct Fleet {
    url: String,
    password: Option<String>,
    ca_cert: Option<std::path::PathBuf>,
    timeout: Duration,
    local: Arc<RunIndex>,
    shared: Mutex<Option<Arc<Index>>>,
    last_error: Mutex<Option<String>>,
    stop: AtomicBool,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet")
            .field("bench", &self.local.bench_id())
            .finish_non_exhaustive()
    }
}

impl Fleet {
    /// Starts the replay of `local`'s outbox to the database at `url` (the password, when
    /// given, from the environment variable the config names; with `sslmode=require`, TLS
    /// verified against `ca_cert` or the system's roots), woken by `local`'s changes.
    pub fn start(
        url: &str,
        password: Option<String>,
        ca_cert: Option<std::path::PathBuf>,
        timeout: Duration,
        local: Arc<RunIndex>,
    ) -> Arc<Fleet> {
        let fleet = Arc::new(Fleet {
            url: url.to_string(),
            password,
            ca_cert,
            timeout,
            local,
            shared: Mutex::new(None),
            last_error: Mutex::new(None),
            stop: AtomicBool::new(false),
        });
        let replay = Arc::clone(&fleet);
        std::thread::Builder::new()
            .name("fleet-replay".into())
            .spawn(move || replay.replay_loop())
            .expect("spawning the fleet replay thread");
        fleet
    }

    /// The connected database, connecting when there is none.
    fn connection(&self) -> Result<Arc<Index>, String> {
        let mut shared = crate::common::lock(&self.shared);
        if let Some(index) = shared.as_ref() {
            return Ok(Arc::clone(index));
        }
        match Index::connect_postgres(
            &self.url,
            self.password.as_deref(),
            self.timeout,
            self.ca_cert.as_deref(),
        ) {
            Ok(index) => {
                tracing::info!(database = %index.place(), tls = index.is_tls().unwrap_or(false),
                    "connected to the lab's shared database");
                let index = Arc::new(index);
                *shared = Some(Arc::clone(&index));
                *crate::common::lock(&self.last_error) = None;
                Ok(index)
            }
            Err(e) => {
                let text = e.to_string();
                *crate::common::lock(&self.last_error) = Some(text.clone());
                Err(text)
            }
        }
    }

    /// Runs `f` on the shared database; on failure the connection is dropped (the next call
    /// reconnects) and the error returned as text. The call runs on a thread of its own: the
    /// PostgreSQL client blocks on a runtime of its own, which cannot start on a thread that
    /// belongs to (or has entered) the daemon's tokio runtime, as its `spawn_blocking` ones do.
    pub fn query<R: Send>(
        &self,
        f: impl FnOnce(&Index) -> Result<R, StoreError> + Send,
    ) -> Result<R, String> {
        std::thread::scope(|scope| {
            scope
                .spawn(|| {
                    let index = self.connection()?;
                    f(&index).map_err(|e| {
                        *crate::common::lock(&self.shared) = None;
                        let text = e.to_string();
                        *crate::common::lock(&self.last_error) = Some(text.clone());
                        text
                    })
                })
                .join()
                .unwrap_or_else(|_| Err("the lab database call panicked".to_string()))
        })
    }

    /// The last error talking to the shared database, while it lasts.
    pub fn last_error(&self) -> Option<String> {
        crate::common::lock(&self.last_error).clone()
    }

    /// Runs waiting to be sent.
    pub fn pending(&self) -> usize {
        self.local.store().outbox_len().unwrap_or(0)
    }

    /// Sends one batch of the outbox; how many entries were sent. Each run of the batch is sent
    /// once, as it is now, in the order of its first entry; that row covers every entry queued
    /// for it before it was read, so those leave the outbox with the batch, even beyond it (a
    /// run changed 300 times while the database was down is written once, not twice).
    fn replay_once(&self) -> Result<usize, String> {
        let local = self.local.store();
        let covered = local.outbox_last_seq().map_err(|e| e.to_string())?;
        let queued = local.outbox(REPLAY_BATCH).map_err(|e| e.to_string())?;
        let Some(&(last_seq, _)) = queued.last() else {
            return Ok(0);
        };
        let mut ids: Vec<&str> = Vec::new();
        for (_, id) in &queued {
            if !ids.contains(&id.as_str()) {
                ids.push(id);
            }
        }
        let bench = self.local.bench_id();
        let mut rows = Vec::new();
        for &id in &ids {
            // The run as it is now (a run removed since is simply not sent).
            if let Some(run) = local.run(Some(bench), id).map_err(|e| e.to_string())? {
                let result = local.result(bench, id).map_err(|e| e.to_string())?;
                rows.push((run, result));
            }
        }
        self.query(|shared| shared.upsert_many(&rows))?;
        local.outbox_done(last_seq).map_err(|e| e.to_string())?;
        for id in ids {
            local
                .outbox_done_for_run(id, covered)
                .map_err(|e| e.to_string())?;
        }
        Ok(queued.len())
    }

    fn replay_loop(self: Arc<Self>) {
        let signal = self.local.changes();
        let mut backoff = Duration::from_millis(200);
        let mut reported = false;
        while !self.stop.load(Ordering::Relaxed) {
            match self.replay_once() {
                Ok(0) => {
                    backoff = Duration::from_millis(200);
                    signal.wait(Duration::from_millis(500));
                }
                Ok(sent) => {
                    if reported {
                        tracing::info!(sent, "the lab's shared database is back: queued runs sent");
                        reported = false;
                    }
                    backoff = Duration::from_millis(200);
                }
                Err(e) => {
                    if !reported {
                        tracing::warn!(error = %e, pending = self.pending(),
                            "cannot reach the lab's shared database; runs stay queued and are sent when it is back");
                        reported = true;
                    }
                    signal.wait(backoff);
                    backoff = (backoff * 2).min(MAX_BACKOFF);
                }
            }
        }
    }

    /// Ends the replay thread (at the daemon's stop; what is queued stays queued) and closes
    /// the connection.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
        self.local.changes().raise();
        close_off_runtime(crate::common::lock(&self.shared).take());
    }
}

/// Drops a connection on a thread of its own (closing it blocks on the client's runtime,
/// which cannot run inside the daemon's).
fn close_off_runtime(connection: Option<Arc<Index>>) {
    if let Some(connection) = connection {
        let _ = std::thread::spawn(move || drop(connection)).join();
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        let connection = self
            .shared
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        close_off_runtime(connection);
    }
}
