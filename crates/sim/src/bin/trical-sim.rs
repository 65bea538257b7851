//! `trical-sim`: runs the simulated bench as a process. Starts the emulators, writes the ports
//! file (`--ports-file`), prints the ports as TOML on standard output, then reads commands from
//! standard input (`help` lists them) until `quit` or end of input; with `--no-stdin` it runs
//! until killed (SIGINT/SIGTERM: the kernel closes the pseudo-terminals; links and the ports
//! file are then left behind).

use std::io::BufRead;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use trical_sim::{parse_console_line, run_console_command, ConsoleCommand, SimBench, SimConfig};

/// The simulated calibration bench: instrument emulators on pseudo-terminals.
#[derive(Debug, Parser)]
#[command(name = "trical-sim", version, about)]
struct Args {
    /// The simulator's TOML configuration (default: every default, see config/sim-bench.toml).
    #[arg(long, env = "TRICAL_SIM_CONFIG")]
    config: Option<PathBuf>,
    /// Write the ports (`[ports]` table, role = path) to this file; rewritten when a port
    /// comes back on a new path.
    #[arg(long)]
    ports_file: Option<PathBuf>,
    /// Keep one stable symbolic link per role in this directory.
    #[arg(long)]
    links_dir: Option<PathBuf>,
    /// Override the configuration's time scale (wall seconds per simulated second).
    #[arg(long)]
    time_scale: Option<f64>,
    /// Override the configuration's random seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Do not read commands from standard input: run until killed.
    #[arg(long)]
    no_stdin: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trical-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), trical_sim::SimError> {
    let mut config = match &args.config {
        Some(path) => SimConfig::from_file(path)?,
        None => SimConfig::default(),
    };
    if let Some(scale) = args.time_scale {
        config.time_scale = scale;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if args.ports_file.is_some() {
        config.ports_file = args.ports_file.clone();
    }
    if args.links_dir.is_some() {
        config.links_dir = args.links_dir.clone();
    }
    let bench = SimBench::start(config)?;
    print!("{}", bench.ports_toml());
    eprintln!(
        "trical-sim: running (time scale {}); type `help` for commands",
        bench.config().time_scale
    );
    if args.no_stdin {
        loop {
            std::thread::park();
        }
    }
    for line in std::io::stdin().lock().lines() {
        let Ok(line) = line else { break };
        match parse_console_line(&line) {
            Ok(None) => {}
            Ok(Some(ConsoleCommand::Quit)) => break,
            Ok(Some(command)) => match run_console_command(&bench, &command) {
                Ok(text) => println!("{text}"),
                Err(e) => println!("error: {e}"),
            },
            Err(e) => println!("error: {e}"),
        }
    }
    bench.shutdown();
    Ok(())
}
