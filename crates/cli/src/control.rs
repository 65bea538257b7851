//! `trical respond`, `pause`, `resume`, `abort`: act on a run.

use trical_proto::v1 as pb;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_api_json;
use crate::names::state_name;

/// Arguments of `trical respond`.
#[derive(clap::Args, Debug)]
pub struct RespondArgs {
    /// The run.
    pub run: String,
    /// The prompt; default: the run's open prompt.
    pub prompt: Option<String>,
    /// Cancel instead of accepting: a mounting prompt's cancel aborts the run; a `remeasure`
    /// prompt's (the pass check's) keeps the stop as first measured, and needs `--note` with
    /// the reason.
    #[arg(long)]
    pub cancel: bool,
    /// A note kept in the run's events.
    #[arg(long, default_value = "")]
    pub note: String,
    /// Print the run as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical pause`.
#[derive(clap::Args, Debug)]
pub struct PauseArgs {
    /// The run.
    pub run: String,
    /// Pause at once instead of at the end of the current stop.
    #[arg(long)]
    pub immediate: bool,
    /// Print the run as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical resume`.
#[derive(clap::Args, Debug)]
pub struct ResumeArgs {
    /// The run.
    pub run: String,
    /// Print the run as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical abort`.
#[derive(clap::Args, Debug)]
pub struct AbortArgs {
    /// The run.
    pub run: String,
    /// Why, for the record.
    #[arg(long, default_value = "aborted by the operator")]
    pub reason: String,
    /// Print the run as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `trical respond`.
pub async fn respond(args: RespondArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let prompt_id = match args.prompt {
        Some(id) => id,
        None => {
            let run = remote
                .client
                .get_run(pb::GetRunRequest {
                    run_id: args.run.clone(),
                })
                .await
                .map_err(|s| remote.error(s))?
                .into_inner();
            run.prompt.map(|p| p.prompt_id).ok_or_else(|| {
                CliError::Conflict(format!(
                    "run {} has no open prompt (it is {})",
                    args.run,
                    state_name(run.state)
                ))
            })?
        }
    };
    let run = remote
        .client
        .respond_prompt(pb::RespondPromptRequest {
            run_id: args.run,
            prompt_id: prompt_id.clone(),
            accept: !args.cancel,
            note: args.note,
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    show(&run, args.json, &format!("answered prompt {prompt_id}"));
    Ok(())
}

/// Runs `trical pause`.
pub async fn pause(args: PauseArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let run = remote
        .client
        .pause_run(pb::PauseRunRequest {
            run_id: args.run,
            immediate: args.immediate,
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    let what = if args.immediate {
        "pausing now"
    } else {
        "pausing at the end of the current stop"
    };
    show(&run, args.json, what);
    Ok(())
}

/// Runs `trical resume`.
pub async fn resume(args: ResumeArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let run = remote
        .client
        .resume_run(pb::ResumeRunRequest { run_id: args.run })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    show(&run, args.json, "resumed");
    Ok(())
}

/// Runs `trical abort`.
pub async fn abort(args: AbortArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let run = remote
        .client
        .abort_run(pb::AbortRunRequest {
            run_id: args.run,
            reason: args.reason,
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    show(&run, args.json, "aborted; its readings stay on disk");
    Ok(())
}

fn show(run: &pb::Run, json: bool, what: &str) {
    if json {
        print_api_json(run);
    } else {
        println!(
            "run {}: {what} ({}, {} of {} stops done)",
            run.id,
            state_name(run.state),
            run.stops_done,
            run.stops_total
        );
    }
}
