//! `trical`: the operator's command-line client.
//!
//! Each subcommand lives in its own module with its clap arguments and a `run` function that
//! returns the process's exit status. Exit codes are listed in [`exit`].

mod budget;
mod exit;
mod format;
mod probe;
mod site;
mod solve;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Calibrate triaxial accelerometer blocks on a one-axis rotary stand.
#[derive(Parser)]
#[command(name = "trical", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a readings file offline: the 12 coefficients, their uncertainties and diagnostics.
    Solve(solve::Args),
    /// Error budget of a test plan on a bench with given errors (linearised and Monte Carlo).
    Budget(budget::Args),
    /// Open one instrument, run its set-up, print its identity and a few readings.
    Probe(probe::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Budget(args) => budget::run(args),
        Command::Probe(args) => probe::run(args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("trical: {error}");
            error.exit_code()
        }
    }
}
