//! `trical`: the operator's command-line client.
//!
//! Offline commands (`solve`, `budget`, `probe`) work on files and ports directly; operator
//! commands talk to a running `tricald` over gRPC (`--addr`, `--token`, or `TRICAL_ADDR`,
//! `TRICAL_TOKEN`); `demo` starts a simulated bench and a daemon in-process and calibrates.
//! Each subcommand lives in its own module with its clap arguments and a `run` function.
//! Exit codes are listed in [`exit`].

mod budget;
mod certificate;
mod client;
mod compare;
mod control;
mod demo;
mod exit;
mod format;
mod generate;
mod history;
mod live;
mod names;
mod probe;
mod query;
mod run_start;
mod site;
mod solve;
mod sweep;
mod watch;

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

use crate::exit::CliError;

/// Calibrate triaxial accelerometer blocks on a one-axis rotary stand.
#[derive(Parser)]
#[command(name = "trical", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a whole calibration on the built-in simulated bench: live view, passport, certificate.
    Demo(demo::Args),
    /// The daemon's instruments and their state.
    Bench(query::BenchArgs),
    /// Start a run (`trical run start --unit SN`).
    #[command(subcommand)]
    Run(Box<run_start::RunCommand>),
    /// Follow a run live and answer its prompts.
    Watch(watch::Args),
    /// Answer a run's open prompt.
    Respond(control::RespondArgs),
    /// Pause a run at the end of its current stop (or at once).
    Pause(control::PauseArgs),
    /// Resume a paused or interrupted run at its first unrecorded stop.
    Resume(control::ResumeArgs),
    /// Abort a run; its readings stay on disk.
    Abort(control::AbortArgs),
    /// The daemon's runs, newest first.
    Runs(query::RunsArgs),
    /// A run's result as the calibration passport.
    Result(certificate::ResultArgs),
    /// Recompute a run's result with another estimator, without re-measuring.
    Resolve(certificate::ResolveArgs),
    /// A run's readings.csv, byte for byte.
    Export(query::ExportArgs),
    /// Each coefficient across a unit's calibrations, with significant changes flagged.
    History(history::Args),
    /// Each coefficient's En number between two calibrations of a unit (two benches, or twice
    /// on one), from the daemon or from two DCC files.
    Compare(compare::Args),
    /// Approve a completed run's certificate (it is a DRAFT until then).
    Approve(certificate::ApproveArgs),
    /// Write a run's certificate (report.html), passport (passport.txt) and DCC (dcc.xml).
    Report(certificate::ReportArgs),
    /// Solve a readings file offline: the 12 coefficients, their uncertainties and diagnostics.
    Solve(solve::Args),
    /// Error budget of a test plan on a bench with given errors (linearised and Monte Carlo).
    Budget(budget::Args),
    /// Open one instrument, run its set-up, print its identity and a few readings.
    Probe(probe::Args),
    /// Write shell completions (bash, zsh, fish) to stdout or the man pages into a directory
    /// (for packagers).
    Generate(generate::Args),
}

fn main() -> ExitCode {
    // `trical demo` runs the daemon in this process.
    tricald::ops::memory::limit_malloc_arenas();
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Budget(args) => budget::run(args),
        Command::Probe(args) => probe::run(args),
        Command::Generate(args) => generate::run(args, Cli::command()),
        remote => on_runtime(remote),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("trical: {error}");
            error.exit_code()
        }
    }
}

/// Runs a command that talks to a daemon (or starts one) on a tokio runtime.
fn on_runtime(command: Command) -> Result<(), CliError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::Internal(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(async move {
        match command {
            Command::Demo(args) => demo::run(args).await,
            Command::Bench(args) => query::bench(args).await,
            Command::Run(command) => run_start::run(*command).await,
            Command::Watch(args) => watch::run(args).await,
            Command::Respond(args) => control::respond(args).await,
            Command::Pause(args) => control::pause(args).await,
            Command::Resume(args) => control::resume(args).await,
            Command::Abort(args) => control::abort(args).await,
            Command::Runs(args) => query::runs(args).await,
            Command::Result(args) => certificate::result(args).await,
            Command::Resolve(args) => certificate::resolve(args).await,
            Command::Approve(args) => certificate::approve(args).await,
            Command::Export(args) => query::export(args).await,
            Command::History(args) => history::run(args).await,
            Command::Compare(args) => compare::run(args).await,
            Command::Report(args) => certificate::report(args).await,
            Command::Solve(_) | Command::Budget(_) | Command::Probe(_) | Command::Generate(_) => {
                unreachable!("offline commands run without the runtime")
            }
        }
    })
}
