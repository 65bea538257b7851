//! `tricald`: the trical daemon.
//!
//! ```text
//! tricald [--config config/sim.toml] [--insecure]     serve until SIGINT/SIGTERM
//! tricald check [--config FILE]                       open every instrument, print identities
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tricald::config::{Config, LogFormat, DEFAULT_CONFIG_PATH};

/// The trical daemon: runs calibrations on the bench and serves them over gRPC.
#[derive(Parser)]
#[command(name = "tricald", version, about)]
struct Cli {
    /// The configuration file.
    #[arg(long, short, global = true, default_value = DEFAULT_CONFIG_PATH, env = "TRICALD_CONFIG")]
    config: PathBuf,
    /// Allow listening beyond loopback without TLS and tokens.
    #[arg(long)]
    insecure: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open every configured instrument, print its identity and one reading, and exit.
    Check,
}

fn init_logging(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&config.log.level));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match config.log.format {
        LogFormat::Json => builder.json().init(),
        LogFormat::Human => builder.init(),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let config = match Config::load(&cli.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("tricald: {e}");
            return ExitCode::from(3);
        }
    };
    init_logging(&config);
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("tricald: cannot start the runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match cli.command {
        Some(Command::Check) => tricald::check::run(&config),
        None => runtime.block_on(serve(&config, cli.insecure)),
    }
}

async fn serve(config: &Config, insecure: bool) -> ExitCode {
    let options = tricald::server::StartOptions {
        insecure,
        ..Default::default()
    };
    let running = match tricald::server::start(config, options).await {
        Ok(r) => r,
        Err(e) => {
            eprintln!("tricald: {e}");
            return ExitCode::from(4);
        }
    };
    eprintln!(
        "tricald {} listening on {}",
        env!("CARGO_PKG_VERSION"),
        running.addr
    );
    wait_for_signal().await;
    tracing::info!("stopping: active runs are paused at a consistent point");
    running.shutdown().await;
    ExitCode::SUCCESS
}

async fn wait_for_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    match signal(SignalKind::terminate()) {
        Ok(mut term) => {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}
