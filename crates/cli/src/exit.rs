//! The CLI's error type and the exit codes scripts can rely on.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | internal error |
//! | 2 | bad command line (clap's own code) |
//! | 3 | bad input data (a readings file, a plan) |
//! | 4 | the data cannot be solved (unobservable, singular) |
//! | 5 | an instrument could not be reached or answered wrongly |

use std::process::ExitCode;

/// Everything a subcommand can fail with, each mapped to an exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input data are malformed.
    #[error("{0}")]
    Input(String),
    /// The data are well-formed but cannot be solved.
    #[error("{0}")]
    Solve(String),
    /// An instrument failed.
    #[error("{0}")]
    Instrument(String),
    /// Anything else.
    #[error("{0}")]
    Internal(String),
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> ExitCode {
        ExitCode::from(match self {
            CliError::Internal(_) => 1,
            CliError::Input(_) => 3,
            CliError::Solve(_) => 4,
            CliError::Instrument(_) => 5,
        })
    }
}
