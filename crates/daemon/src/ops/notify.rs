//! The notification hook of `[notify]`: for an unattended (overnight) run, a command is run
//! with the event as JSON on stdin whenever the run needs the operator, faults, suspends,
//! resumes, completes, fails or is aborted.
//!
//! The engine never waits for it: events go into a bounded queue served by one thread, which
//! runs the command once per event (in order), kills it after the timeout, and logs every
//! failure (cannot start, non-zero exit, timeout, queue full). A broken hook never stops a run.
//!
//! Events reach the hook as they are emitted, before the group commit that makes them durable
//! (watchers see them only after it): a crash in that millisecond can leave a notification of
//! an event the journal lost. A notification is advice to a person; the journal is the record.

use std::io::Write;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use trical_proto::v1 as pb;

use crate::config::NotifyConfig;

/// Notifications waiting for the command; more are dropped (and logged).
const QUEUE: usize = 64;

/// What the command reads on stdin: one JSON object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Notification {
    /// One of [`EVENT_KINDS`].
    pub kind: String,
    /// The run.
    pub run_id: String,
    /// The unit under test.
    pub unit_serial: String,
    /// The event's sequence number in the run.
    pub seq: u64,
    /// The event's time, RFC 3339 UTC.
    pub time_utc: String,
    /// What happened, in words (the prompt's text, the fault, ...).
    pub text: String,
}

/// The kind of notification an event is, if any.
pub fn classify(event: &pb::RunEvent) -> Option<(&'static str, String)> {
    use pb::run_event::Kind;
    match event.kind.as_ref()? {
        Kind::Prompt(prompt) if prompt.kind != "turn" => {
            Some(("needs_operator", prompt.text.clone()))
        }
        Kind::Fault(text) => Some(("fault", text.clone())),
        Kind::Warning(text) => Some(("warning", text.clone())),
        Kind::Recovered(text) => Some(("resumed", text.clone())),
        Kind::StateChanged(state) => {
            let kind = match pb::RunState::try_from(*state).ok()? {
                pb::RunState::Suspended => "suspended",
                pb::RunState::Completed => "completed",
                pb::RunState::Failed => "failed",
                pb::RunState::Aborted => "aborted",
                _ => return None,
            };
            Some((kind, format!("the run is {kind}")))
        }
        _ => None,
    }
}

/// The hook: a queue and the thread that runs the command.
#[derive(Debug, Clone)]
pub struct Notifier {
    queue: SyncSender<Notification>,
    events: Vec<String>,
    counts: Arc<Counters>,
}

/// What became of the notifications so far (for the log's readers, metrics and tests).
#[derive(Debug, Default)]
struct Counters {
    delivered: AtomicU64,
    failed: AtomicU64,
    killed: AtomicU64,
    dropped: AtomicU64,
}

/// What became of the notifications so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NotifyCounts {
    /// The command ran and exited 0.
    pub delivered: u64,
    /// The command could not be started or exited non-zero.
    pub failed: u64,
    /// The command outlived `timeout_s` and was killed.
    pub killed: u64,
    /// Dropped because the queue was full (or its thread gone).
    pub dropped: u64,
}

/// How one run of the command ended.
enum Outcome {
    Delivered,
    Failed,
    Killed,
}

impl Notifier {
    /// The notifier of `config`, or `None` when no command is configured.
    pub fn start(config: &NotifyConfig) -> Option<Notifier> {
        let (program, args) = config.command.split_first()?;
        let (program, args) = (program.clone(), args.to_vec());
        let timeout = Duration::from_secs_f64(config.timeout_s);
        let (queue, pending) = sync_channel::<Notification>(QUEUE);
        let counts = Arc::new(Counters::default());
        let thread_counts = Arc::clone(&counts);
        std::thread::Builder::new()
            .name("notify".into())
            .spawn(move || {
                for notification in pending {
                    let counter = match run_command(&program, &args, timeout, &notification) {
                        Outcome::Delivered => &thread_counts.delivered,
                        Outcome::Failed => &thread_counts.failed,
                        Outcome::Killed => &thread_counts.killed,
                    };
                    counter.fetch_add(1, Ordering::Relaxed);
                }
            })
            .ok()?;
        Some(Notifier {
            queue,
            events: config.events.clone(),
            counts,
        })
    }

    /// What became of the notifications so far.
    pub fn counts(&self) -> NotifyCounts {
        let c = &self.counts;
        NotifyCounts {
            delivered: c.delivered.load(Ordering::Relaxed),
            failed: c.failed.load(Ordering::Relaxed),
            killed: c.killed.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
        }
    }

    /// Queues `event` of the run if it is one the hook wants; never blocks.
    pub fn event(&self, run_id: &str, unit_serial: &str, event: &pb::RunEvent) {
        let Some((kind, text)) = classify(event) else {
            return;
        };
        if !self.events.is_empty() && !self.events.iter().any(|e| e == kind) {
            return;
        }
        let notification = Notification {
            kind: kind.to_string(),
            run_id: run_id.to_string(),
            unit_serial: unit_serial.to_string(),
            seq: event.seq,
            time_utc: event.time_utc.clone(),
            text,
        };
        match self.queue.try_send(notification) {
            Ok(()) => {}
            Err(TrySendError::Full(n)) => {
                self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    run = %n.run_id, kind = %n.kind,
                    "notification dropped: {QUEUE} are already waiting for the [notify] command"
                )
            }
            Err(TrySendError::Disconnected(n)) => {
                self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    run = %n.run_id, kind = %n.kind,
                    "notification dropped: the [notify] thread has stopped"
                )
            }
        }
    }
}

/// Runs the command once with `notification` on stdin; logs what goes wrong.
fn run_command(
    program: &str,
    args: &[String],
    timeout: Duration,
    notification: &Notification,
) -> Outcome {
    let json = match serde_json::to_string(notification) {
        Ok(j) => j,
        Err(e) => {
            tracing::warn!("notification not serialisable: {e}");
            return Outcome::Failed;
        }
    };
    let child = Command::new(program)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => {
            tracing::warn!(
                command = program, kind = %notification.kind,
                "the [notify] command cannot be started: {e}"
            );
            return Outcome::Failed;
        }
    };
    if let Some(mut stdin) = child.stdin.take() {
        // A command that does not read its input is its own business.
        let _ = stdin.write_all(json.as_bytes());
        let _ = stdin.write_all(b"\n");
    }
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(status)) if status.success() => return Outcome::Delivered,
            Ok(Some(status)) => {
                let mut stderr = String::new();
                if let Some(mut e) = child.stderr.take() {
                    let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
                }
                tracing::warn!(
                    command = program, kind = %notification.kind, %status,
                    stderr = stderr.trim(), "the [notify] command failed"
                );
                return Outcome::Failed;
            }
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                tracing::warn!(
                    command = program, kind = %notification.kind,
                    "the [notify] command was killed after {:.1} s", timeout.as_secs_f64()
                );
                return Outcome::Killed;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => {
                tracing::warn!(command = program, "waiting for [notify]: {e}");
                return Outcome::Failed;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(seq: u64, kind: pb::run_event::Kind) -> pb::RunEvent {
        pb::RunEvent {
            run_id: "r".into(),
            seq,
            time_utc: "2026-12-13T00:00:00Z".into(),
            kind: Some(kind),
        }
    }

    fn prompt(kind: &str) -> pb::run_event::Kind {
        pb::run_event::Kind::Prompt(pb::Prompt {
            prompt_id: "1".into(),
            kind: kind.into(),
            text: "Mount the block as M2".into(),
            mounting: "M2".into(),
            target_deg: 0.0,
        })
    }

    #[test]
    fn events_are_classified_and_turns_are_not_worth_a_notification() {
        use pb::run_event::Kind;
        assert_eq!(
            classify(&event(1, prompt("mount"))).unwrap().0,
            "needs_operator"
        );
        assert!(classify(&event(1, prompt("turn"))).is_none());
        let state = |s: pb::RunState| event(2, Kind::StateChanged(s as i32));
        assert_eq!(
            classify(&state(pb::RunState::Suspended)).unwrap().0,
            "suspended"
        );
        assert_eq!(
            classify(&state(pb::RunState::Completed)).unwrap().0,
            "completed"
        );
        assert!(classify(&state(pb::RunState::Running)).is_none());
        assert_eq!(
            classify(&event(3, Kind::Fault("dmm_x gone".into())))
                .unwrap()
                .1,
            "dmm_x gone"
        );
    }

    #[test]
    fn the_command_gets_each_wanted_event_as_json_and_a_broken_one_is_survived() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("got.jsonl");
        let script = format!("cat >> {}", out.display());
        let notifier = Notifier::start(&NotifyConfig {
            command: vec!["sh".into(), "-c".into(), script],
            events: vec!["needs_operator".into(), "completed".into()],
            timeout_s: 5.0,
        })
        .unwrap();
        notifier.event("r1", "SN-1", &event(1, prompt("mount")));
        notifier.event(
            "r1",
            "SN-1",
            &event(2, pb::run_event::Kind::Fault("x".into())),
        );
        let done = pb::run_event::Kind::StateChanged(pb::RunState::Completed as i32);
        notifier.event("r1", "SN-1", &event(3, done));
        let deadline = Instant::now() + Duration::from_secs(10);
        let lines = loop {
            let text = std::fs::read_to_string(&out).unwrap_or_default();
            if text.lines().count() >= 2 || Instant::now() > deadline {
                break text;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let got: Vec<serde_json::Value> = lines
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(
            got.len(),
            2,
            "the fault is not among the wanted events: {lines}"
        );
        assert_eq!(got[0]["kind"], "needs_operator");
        assert_eq!(got[0]["unit_serial"], "SN-1");
        assert_eq!(got[0]["text"], "Mount the block as M2");
        assert_eq!(got[1]["kind"], "completed");
        assert_eq!(got[1]["seq"], 3);

        // A command that does not exist, and one that hangs: logged, and the caller goes on.
        let missing = Notifier::start(&NotifyConfig {
            command: vec!["/nonexistent/notify".into()],
            ..NotifyConfig::default()
        })
        .unwrap();
        missing.event("r1", "SN-1", &event(1, prompt("mount")));
        let hanging = Notifier::start(&NotifyConfig {
            command: vec!["sleep".into(), "30".into()],
            timeout_s: 0.2,
            ..NotifyConfig::default()
        })
        .unwrap();
        // More events than the queue holds while the command hangs: the excess is dropped at
        // once (the thread holds one, the queue QUEUE), and `event` never waited.
        for seq in 0..(QUEUE as u64 + 10) {
            hanging.event("r1", "SN-1", &event(seq, prompt("mount")));
        }
        let dropped = hanging.counts().dropped;
        assert!((9..=10).contains(&dropped), "{:?}", hanging.counts());
        // The missing command failed; the hanging one was killed after its timeout.
        let until = |done: &dyn Fn() -> bool| {
            let deadline = Instant::now() + Duration::from_secs(20);
            while !done() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        until(&|| missing.counts().failed == 1);
        assert_eq!(
            missing.counts(),
            NotifyCounts {
                failed: 1,
                ..NotifyCounts::default()
            }
        );
        until(&|| hanging.counts().killed >= 1);
        assert!(hanging.counts().killed >= 1, "{:?}", hanging.counts());
        assert_eq!(hanging.counts().delivered, 0);
        // The good command delivered its two.
        until(&|| notifier.counts().delivered == 2);
        assert_eq!(notifier.counts().delivered, 2, "{:?}", notifier.counts());
        assert!(Notifier::start(&NotifyConfig::default()).is_none());
    }
}
