//! `tricald`: the trical daemon.
//!
//! ```text
//! tricald [--config config/sim.toml] [--insecure]     serve until SIGINT/SIGTERM
//! tricald check [--config FILE]                       open every instrument, print identities
//! tricald reindex [--config FILE]                     rebuild the run index from the journal
//! tricald generate-man DIR                            write the man pages (for packagers)
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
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
    /// Rebuild the run index (`<data_dir>/index.sqlite3`) from every run's journal files, and
    /// exit. Stop the daemon first.
    Reindex,
    /// Write the man pages (`tricald.1`, `tricald-check.1`, ...) into DIR, and exit (for
    /// packagers; no configuration is read).
    GenerateMan {
        /// Where to write them.
        dir: PathBuf,
    },
}

/// Raises the soft limit of open files to the hard limit and logs both: the daemon holds a
/// few descriptors per instrument, connection and active run, never per run in its journal,
/// but a low soft limit (1024, or less under a service manager) should not be what stops it.
fn raise_open_files_limit() {
    use rlimit::Resource;
    match Resource::NOFILE.get() {
        Ok((soft, hard)) => match rlimit::increase_nofile_limit(hard) {
            Ok(now) => tracing::info!(soft_was = soft, hard, soft_now = now, "open files limit"),
            Err(e) => tracing::warn!(soft, hard, error = %e, "cannot raise the open files limit"),
        },
        Err(e) => tracing::warn!(error = %e, "cannot read the open files limit"),
    }
}

fn reindex(config: &Config) -> ExitCode {
    let journal = match trical_journal::Journal::open(&config.storage.data_dir) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("tricald reindex: {e}");
            return ExitCode::from(4);
        }
    };
    match tricald::api::daemon::Daemon::reindex(&journal, &config.bench.id) {
        Ok(report) => {
            println!(
                "indexed {} of {} runs ({} unreadable, left out: see the log)",
                report.reindexed, report.runs, report.unreadable
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("tricald reindex: {e}");
            ExitCode::from(4)
        }
    }
}

fn init_logging(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&config.log.level));
    // Colours only for a person at a terminal: a log piped to a file or to systemd's journal
    // gets plain text, and NO_COLOR (https://no-color.org) turns them off everywhere.
    let colour = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(colour)
        .with_writer(std::io::stderr);
    match config.log.format {
        LogFormat::Json => builder.json().init(),
        LogFormat::Human => builder.init(),
    }
}

fn main() -> ExitCode {
    tricald::ops::memory::limit_malloc_arenas();
    let cli = Cli::parse();
    if let Some(Command::GenerateMan { dir }) = &cli.command {
        return match tricald::ops::manual::write_man_pages(Cli::command(), dir) {
            Ok(_) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!(
                    "tricald generate-man: cannot write into {}: {e}",
                    dir.display()
                );
                ExitCode::from(1)
            }
        };
    }
    let config = match Config::load(&cli.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("tricald: {e}");
            return ExitCode::from(3);
        }
    };
    init_logging(&config);
    raise_open_files_limit();
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("tricald: cannot start the runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match cli.command {
        Some(Command::Check) => tricald::bench::check::run(&config),
        Some(Command::Reindex) => reindex(&config),
        Some(Command::GenerateMan { .. }) => unreachable!("handled before the configuration"),
        None => runtime.block_on(serve(&config, cli.insecure)),
    }
}

async fn serve(config: &Config, insecure: bool) -> ExitCode {
    let options = tricald::api::server::StartOptions {
        insecure,
        ..Default::default()
    };
    let running = match tricald::api::server::start(config, options).await {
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
    if let Some(url) = &running.web_url {
        eprintln!("the console: open {url} in a browser");
    }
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
