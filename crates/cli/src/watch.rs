//! `trical watch`: follow a run live, and answer its prompts in place.
//!
//! The events come from `WatchRun` (from the first one, so a late watcher sees the whole run; a
//! watcher that falls behind reconnects from its last sequence number), the live angle from
//! `WatchBench`. Mounting prompts are answered at the terminal (Enter accepts, `abort` cancels),
//! automatically (`--yes`, the demo), or, without a terminal, left to `trical respond`.
//! Watching is only a view: stopping it (Ctrl-C) leaves the run going.

use std::io::IsTerminal;

use tonic::Code;
use trical_proto::v1 as pb;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::{LiveView, ViewMode};
use crate::names::{run_state, state_name};

/// Arguments of `trical watch`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run; default: the active run, else the newest.
    pub run: Option<String>,
    /// Accept every mounting prompt at once (the block is remounted by other means).
    #[arg(long)]
    pub yes: bool,
    /// Plain log lines even on a terminal.
    #[arg(long)]
    pub plain: bool,
    /// One JSON object per event on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Who answers mounting prompts while watching.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answering {
    /// Accept each at once.
    Auto,
    /// Ask at the terminal.
    Terminal,
    /// Someone else (`trical respond`); the view says how.
    Elsewhere,
}

impl Answering {
    /// `Auto` with `--yes`, the terminal when stdin is one, else elsewhere.
    pub fn choose(yes: bool, json: bool) -> Answering {
        if yes {
            Answering::Auto
        } else if !json && std::io::stdin().is_terminal() {
            Answering::Terminal
        } else {
            Answering::Elsewhere
        }
    }
}

/// Runs `trical watch`.
pub async fn run(args: Args) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let run_id = match args.run {
        Some(id) => id,
        None => default_run(&mut remote).await?,
    };
    let mode = ViewMode::choose(args.json, args.plain);
    let answering = Answering::choose(args.yes, args.json);
    let run = follow(&mut remote, &run_id, mode, answering).await?;
    if mode != ViewMode::Json {
        println!("run {} is {}", run.id, state_name(run.state));
    }
    outcome(&run)
}

/// The active run, else the newest one.
pub async fn default_run(remote: &mut Remote) -> Result<String, CliError> {
    let bench = remote
        .client
        .get_bench(pb::GetBenchRequest {})
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    if !bench.active_run_id.is_empty() {
        return Ok(bench.active_run_id);
    }
    let runs = remote
        .client
        .list_runs(pb::ListRunsRequest {
            page_size: 1,
            ..pb::ListRunsRequest::default()
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner()
        .runs;
    runs.into_iter()
        .next()
        .map(|r| r.id)
        .ok_or_else(|| CliError::NotFound("no runs yet: start one with `trical run start`".into()))
}

/// Ok for a completed run, [`CliError::RunFailed`] for a failed or aborted one.
pub fn outcome(run: &pb::Run) -> Result<(), CliError> {
    match run_state(run) {
        pb::RunState::Failed | pb::RunState::Aborted => Err(CliError::RunFailed(format!(
            "run {} {}{}",
            run.id,
            state_name(run.state),
            if run.last_fault.is_empty() {
                String::new()
            } else {
                format!(": {}", run.last_fault)
            }
        ))),
        _ => Ok(()),
    }
}

/// Follows `run_id` until it ends (completed, aborted, failed), answering prompts as
/// `answering` says; returns the run as it ended.
pub async fn follow(
    remote: &mut Remote,
    run_id: &str,
    mode: ViewMode,
    answering: Answering,
) -> Result<pb::Run, CliError> {
    let run = get_run(remote, run_id).await?;
    // The bench's clock: a simulated one runs faster, and durations are shown in its seconds.
    let time_scale = remote
        .client
        .get_bench(pb::GetBenchRequest {})
        .await
        .map_or(1.0, |b| b.into_inner().time_scale);
    let mut view = LiveView::new(mode, &run, time_scale);
    let mut samples = bench_samples(remote, mode);
    let mut lines = match answering {
        Answering::Terminal => terminal_lines(),
        _ => tokio::sync::mpsc::unbounded_channel().1,
    };
    let mut open_prompt: Option<pb::Prompt> = None;
    let mut last_seq = 0;
    let mut stream = watch_from(remote, run_id, last_seq).await?;
    // While the daemon's data disk refuses writes its events are held (none is shown before it
    // is on disk): a quiet stream asks GetRun, so the last line says what the run is.
    let mut quiet = Box::pin(tokio::time::sleep(QUIET));
    let mut told_fault = String::new();
    loop {
        tokio::select! {
            () = &mut quiet => {
                quiet.as_mut().reset(tokio::time::Instant::now() + QUIET);
                let now = get_run(remote, run_id).await?;
                if run_state(&now) == pb::RunState::Suspended && now.last_fault != told_fault {
                    view.important(&format!(
                        "run is SUSPENDED: {} (the daemon retries; the events follow once it clears)",
                        now.last_fault
                    ));
                    told_fault = now.last_fault;
                }
            }
            message = stream.message() => match message {
                Ok(Some(event)) => {
                    quiet.as_mut().reset(tokio::time::Instant::now() + QUIET);
                    last_seq = event.seq;
                    view.event(&event);
                    match &event.kind {
                        Some(pb::run_event::Kind::Prompt(prompt)) if needs_answer(prompt) => {
                            open_prompt = Some(prompt.clone());
                            ask(remote, run_id, prompt, answering, &view, &mut open_prompt).await?;
                        }
                        Some(pb::run_event::Kind::PromptAnswered(_)) => open_prompt = None,
                        _ => {}
                    }
                }
                Ok(None) => break,
                Err(status) if status.code() == Code::ResourceExhausted => {
                    // Fell behind: catch up from the last event seen.
                    stream = watch_from(remote, run_id, last_seq).await?;
                }
                Err(status) => return Err(remote.error(status)),
            },
            Some(sample) = samples.recv() => view.bench(&sample),
            Some(line) = lines.recv(), if open_prompt.is_some() => {
                if let Some(prompt) = open_prompt.take() {
                    let (accept, note) = terminal_answer(&prompt, &line);
                    respond(remote, run_id, &prompt, accept, &note).await?;
                }
            }
        }
    }
    view.finish();
    get_run(remote, run_id).await
}

/// What a line typed at the terminal answers: `abort` or `cancel` cancels, and for the pass
/// check's `remeasure` prompt `keep <reason>` keeps the stop with that reason; anything else
/// accepts.
fn terminal_answer(prompt: &pb::Prompt, line: &str) -> (bool, String) {
    let line = line.trim();
    if prompt.kind == "remeasure" {
        if let Some(reason) = line.strip_prefix("keep") {
            let reason = reason.trim();
            let reason = if reason.is_empty() {
                "kept at the terminal"
            } else {
                reason
            };
            return (false, reason.to_string());
        }
        return (true, "measured again, answered at the terminal".to_string());
    }
    let accept = !matches!(line, "abort" | "cancel");
    (accept, "answered at the terminal".to_string())
}

/// How long a watch waits without an event before it asks the daemon for the run's state.
const QUIET: std::time::Duration = std::time::Duration::from_secs(1);

/// Mounting prompts need an answer; `turn` prompts end by themselves when the encoder reads
/// the angle.
fn needs_answer(prompt: &pb::Prompt) -> bool {
    prompt.kind != "turn"
}

/// Deals with a prompt that needs an answer, if it is still open (a watcher replaying the
/// history sees prompts answered long ago).
async fn ask(
    remote: &mut Remote,
    run_id: &str,
    prompt: &pb::Prompt,
    answering: Answering,
    view: &LiveView,
    open_prompt: &mut Option<pb::Prompt>,
) -> Result<(), CliError> {
    let current = get_run(remote, run_id).await?;
    if current.prompt.as_ref().map(|p| &p.prompt_id) != Some(&prompt.prompt_id) {
        *open_prompt = None;
        return Ok(());
    }
    match answering {
        Answering::Auto => {
            *open_prompt = None;
            respond(remote, run_id, prompt, true, "accepted by trical (--yes)").await
        }
        Answering::Terminal if prompt.kind == "remeasure" => {
            view.important(&format!(
                ">>> {}\n>>> press Enter to measure it again, or type `keep <reason>` and Enter \
                 to keep it",
                prompt.text
            ));
            Ok(())
        }
        Answering::Terminal => {
            view.important(&format!(
                ">>> {}\n>>> then press Enter (or type `abort` and Enter to abort the run)",
                prompt.text
            ));
            Ok(())
        }
        Answering::Elsewhere => {
            view.important(&format!(
                "waiting for the operator: {}\n  answer with: trical respond {run_id} {}",
                prompt.text, prompt.prompt_id
            ));
            Ok(())
        }
    }
}

/// Answers a prompt; one answered meanwhile (by another client) is not an error.
async fn respond(
    remote: &mut Remote,
    run_id: &str,
    prompt: &pb::Prompt,
    accept: bool,
    note: &str,
) -> Result<(), CliError> {
    let answer = remote
        .client
        .respond_prompt(pb::RespondPromptRequest {
            run_id: run_id.to_string(),
            prompt_id: prompt.prompt_id.clone(),
            accept,
            note: note.to_string(),
        })
        .await;
    match answer {
        Ok(_) => Ok(()),
        Err(status) if status.code() == Code::FailedPrecondition => Ok(()),
        Err(status) => Err(remote.error(status)),
    }
}

async fn get_run(remote: &mut Remote, run_id: &str) -> Result<pb::Run, CliError> {
    remote
        .client
        .get_run(pb::GetRunRequest {
            run_id: run_id.to_string(),
        })
        .await
        .map(|r| r.into_inner())
        .map_err(|s| remote.error(s))
}

async fn watch_from(
    remote: &mut Remote,
    run_id: &str,
    after_seq: u64,
) -> Result<tonic::Streaming<pb::RunEvent>, CliError> {
    remote
        .client
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.to_string(),
            after_seq,
            approach: false,
        })
        .await
        .map(|r| r.into_inner())
        .map_err(|s| remote.error(s))
}

/// Live bench samples for the bar (none in the other modes): a task forwards `WatchBench`.
fn bench_samples(
    remote: &Remote,
    mode: ViewMode,
) -> tokio::sync::mpsc::UnboundedReceiver<pb::BenchSample> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    if mode == ViewMode::Bar {
        let mut client = remote.client.clone();
        tokio::spawn(async move {
            let request = pb::WatchBenchRequest { rate_hz: 4.0 };
            let Ok(stream) = client.watch_bench(request).await else {
                return;
            };
            let mut stream = stream.into_inner();
            while let Ok(Some(sample)) = stream.message().await {
                if tx.send(sample).is_err() {
                    return;
                }
            }
        });
    }
    rx
}

/// Lines typed at the terminal, read on their own thread (stdin reads cannot be cancelled).
fn terminal_lines() -> tokio::sync::mpsc::UnboundedReceiver<String> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
            if tx.send(std::mem::take(&mut line)).is_err() {
                return;
            }
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_remeasure_prompt_is_kept_with_the_reason_typed_and_measured_again_otherwise() {
        let prompt = |kind: &str| trical_proto::v1::Prompt {
            kind: kind.to_string(),
            ..Default::default()
        };
        let keep = super::terminal_answer(&prompt("remeasure"), " keep  fixture checked \n");
        assert_eq!(keep, (false, "fixture checked".to_string()));
        assert!(!super::terminal_answer(&prompt("remeasure"), "keep")
            .1
            .is_empty());
        assert!(super::terminal_answer(&prompt("remeasure"), "").0);
        assert!(!super::terminal_answer(&prompt("mount"), "abort").0);
        assert!(super::terminal_answer(&prompt("mount"), "").0);
    }
}
