//! `trical generate`: shell completions and man pages from the CLI's own clap definitions, so
//! they cannot drift from the commands (a package runs it at build time and installs the
//! output: `/usr/share/bash-completion/completions/trical`, `/usr/share/man/man1/trical*.1`).

use std::path::PathBuf;

use clap_complete::Shell;

use crate::exit::CliError;

/// What to generate.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum What {
    /// bash completion, to stdout.
    CompleteBash,
    /// zsh completion, to stdout.
    CompleteZsh,
    /// fish completion, to stdout.
    CompleteFish,
    /// The man pages (`trical.1`, `trical-run-start.1`, ...), into `--out`.
    Man,
}

/// Arguments of `trical generate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// complete-bash, complete-zsh, complete-fish or man.
    #[arg(value_enum)]
    pub what: What,
    /// The directory for the man pages.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
}

/// Runs `trical generate` for `command`, the CLI's clap definition.
pub fn run(args: Args, mut command: clap::Command) -> Result<(), CliError> {
    let shell = match args.what {
        What::CompleteBash => Shell::Bash,
        What::CompleteZsh => Shell::Zsh,
        What::CompleteFish => Shell::Fish,
        What::Man => {
            let written =
                tricald::ops::manual::write_man_pages(command, &args.out).map_err(|e| {
                    CliError::Internal(format!(
                        "cannot write the man pages into {}: {e}",
                        args.out.display()
                    ))
                })?;
            for path in written {
                println!("{}", path.display());
            }
            return Ok(());
        }
    };
    clap_complete::generate(shell, &mut command, "trical", &mut std::io::stdout());
    Ok(())
}
