//! `trical bench`, `trical runs`, `trical export`: read what the daemon has.

use std::io::Write;
use std::path::PathBuf;

use trical_proto::v1 as pb;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_api_json;
use crate::names::{parse_state, state_name};

/// Arguments of `trical bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical runs`.
#[derive(clap::Args, Debug)]
pub struct RunsArgs {
    /// Only this unit's runs.
    #[arg(long)]
    pub unit: Option<String>,
    /// Only runs in this state (running, paused, completed, failed, ...).
    #[arg(long, value_parser = parse_state)]
    pub state: Option<pb::RunState>,
    /// Only runs of this plan (standard, extended, check, or a custom plan's text).
    #[arg(long)]
    pub plan: Option<String>,
    /// Only runs created at or after this time (RFC 3339, or a date: 2026-12-01).
    #[arg(long)]
    pub since: Option<String>,
    /// Show at most this many runs, newest first (0: all of them).
    #[arg(long, default_value_t = 50)]
    pub limit: usize,
    /// The runs of every bench sharing the lab's database (the daemon's `[store] url`).
    #[arg(long)]
    pub all_benches: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Which runs to list, newest first.
#[derive(Debug, Clone, Default)]
pub struct RunQuery {
    /// Only this unit.
    pub unit: Option<String>,
    /// Only this state.
    pub state: Option<pb::RunState>,
    /// Only this plan.
    pub plan: Option<String>,
    /// Created at or after.
    pub since: Option<String>,
    /// At most this many (0: all).
    pub limit: usize,
    /// Every bench of the lab's database.
    pub all_benches: bool,
}

/// Arguments of `trical export`.
#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The run.
    pub run: String,
    /// Write here instead of stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `trical bench`.
pub async fn bench(args: BenchArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let info = remote
        .client
        .get_bench(pb::GetBenchRequest {})
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    if args.json {
        print_api_json(&info);
        return Ok(());
    }
    println!(
        "tricald {} at {}: {} stand, g = {:.5} m/s^2, {}",
        info.daemon_version,
        remote.addr,
        info.stand_kind,
        info.g_mps2,
        if info.active_run_id.is_empty() {
            "idle".to_string()
        } else {
            format!("run {} active", info.active_run_id)
        }
    );
    if info.data_disk_total_bytes > 0 {
        println!(
            "  data {}: {:.1} MB free of {:.1} MB",
            info.data_dir,
            info.data_disk_free_bytes as f64 / 1e6,
            info.data_disk_total_bytes as f64 / 1e6
        );
    }
    println!(
        "  {:<8} {:<16} {:<10} {:<30} identity / last error",
        "role", "driver", "state", "port"
    );
    for i in &info.instruments {
        let state = if i.connected { "connected" } else { "offline" };
        let detail = if i.last_error.is_empty() {
            i.identity.clone()
        } else {
            format!("{} (last error: {})", i.identity, i.last_error)
        };
        println!(
            "  {:<8} {:<16} {:<10} {:<30} {detail}",
            i.role, i.kind, state, i.port
        );
    }
    Ok(())
}

/// The runs the daemon knows that match `query`, newest first, paging through `ListRuns`
/// (pages of up to 1000) until `query.limit` runs or the last page.
pub async fn list_runs(remote: &mut Remote, query: &RunQuery) -> Result<Vec<pb::Run>, CliError> {
    const PAGE: usize = 1000;
    let mut runs = Vec::new();
    let mut page_token = String::new();
    loop {
        let wanted = match query.limit {
            0 => PAGE,
            limit => (limit - runs.len()).min(PAGE),
        };
        let page = remote
            .client
            .list_runs(pb::ListRunsRequest {
                unit_serial: query.unit.clone().unwrap_or_default(),
                state: query.state.unwrap_or(pb::RunState::Unspecified) as i32,
                page_size: wanted as i32,
                page_token,
                plan: query.plan.clone().unwrap_or_default(),
                created_after: query.since.clone().unwrap_or_default(),
                created_before: String::new(),
                all_benches: query.all_benches,
            })
            .await
            .map_err(|s| remote.error(s))?
            .into_inner();
        runs.extend(page.runs);
        let full = query.limit != 0 && runs.len() >= query.limit;
        if page.next_page_token.is_empty() || full {
            runs.truncate(if query.limit == 0 {
                usize::MAX
            } else {
                query.limit
            });
            return Ok(runs);
        }
        page_token = page.next_page_token;
    }
}

/// Runs `trical runs`.
pub async fn runs(args: RunsArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let query = RunQuery {
        unit: args.unit,
        state: args.state,
        plan: args.plan,
        since: args.since,
        limit: args.limit,
        all_benches: args.all_benches,
    };
    let runs = list_runs(&mut remote, &query).await?;
    if args.json {
        // The pages merged into one response, as `ListRuns` would give it unpaged.
        print_api_json(&pb::ListRunsResponse {
            runs,
            next_page_token: String::new(),
        });
        return Ok(());
    }
    if runs.is_empty() {
        println!("no runs");
        return Ok(());
    }
    println!(
        "{:<12} {:<34} {:<12} {:<9} {:<15} {:<18} {:>9}  created",
        "bench", "run", "unit", "plan", "solver", "state", "stops"
    );
    for r in &runs {
        println!(
            "{:<12} {:<34} {:<12} {:<9} {:<15} {:<18} {:>4}/{:<4}  {}",
            r.bench_id,
            r.id,
            r.unit_serial,
            r.plan,
            r.solver,
            state_name(r.state),
            r.stops_done,
            r.stops_total,
            r.created_utc
        );
    }
    Ok(())
}

/// A run's readings.csv, byte for byte, from `ExportReadings`.
pub async fn export_bytes(remote: &mut Remote, run_id: &str) -> Result<Vec<u8>, CliError> {
    let mut stream = remote
        .client
        .export_readings(pb::ExportReadingsRequest {
            run_id: run_id.to_string(),
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.message().await.map_err(|s| remote.error(s))? {
        bytes.extend_from_slice(&chunk.data);
    }
    Ok(bytes)
}

/// Runs `trical export`: the run's readings.csv byte for byte.
pub async fn export(args: ExportArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let bytes = export_bytes(&mut remote, &args.run).await?;
    match args.out {
        Some(path) => std::fs::write(&path, &bytes)
            .map_err(|e| CliError::Internal(format!("cannot write {}: {e}", path.display())))?,
        None => std::io::stdout()
            .write_all(&bytes)
            .map_err(|e| CliError::Internal(format!("cannot write to stdout: {e}")))?,
    }
    Ok(())
}
