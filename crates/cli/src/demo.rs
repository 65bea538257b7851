//! `trical demo`: the whole system in one command, with nothing to set up.
//!
//! Starts the simulated bench (its emulators on real pseudo-terminals) and `tricald` in this
//! process on a free loopback port, runs a calibration through the gRPC API as an operator
//! would (the simulated operator's hands turn the head and remount the block; this client
//! accepts the prompts), shows it live, prints the passport and writes the certificate.
//! `--plan extended` also solves the same block's M1+M2 stops the standard way and sets the two
//! gravity checks side by side, with the simulated block's truth as the referee.

use std::path::{Path, PathBuf};
use std::time::Instant;

use trical_proto::v1 as pb;
use trical_report::{passport_text, write_certificate, Certificate};
use trical_solver::gravity::{sphere_directions, worst_gravity_error_g};
use trical_solver::report::SolutionReport;
use trical_solver::{solve, Coefficients, Mounting, Reading, SolveOptions, SolverKind};
use tricald::api::server::{start, StartOptions};
use tricald::config::Config;

use crate::certificate::{fetch, readings_of, verdict};
use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::ViewMode;
use crate::watch::{follow, outcome, Answering};

/// The daemon's default configuration, written into the demo's directory.
const DAEMON_CONFIG: &str = include_str!("../../../config/sim.toml");
/// The simulated bench's configuration.
const BENCH_CONFIG: &str = include_str!("../../../config/sim-bench.toml");
/// Attitudes over the sphere at which the estimates are judged against the simulated truth.
const TRUTH_DIRECTIONS: usize = 2000;

/// Arguments of `trical demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// `standard` (M1+M2, closed form) or `extended` (M1+M2+M3, mounting-aware, compared with
    /// the standard test of the same block).
    #[arg(long, default_value = "standard", value_parser = ["standard", "extended"])]
    pub plan: String,
    /// Seed of the simulated block's bench errors and noise; default: a new one each time
    /// (printed, so the run can be repeated).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Wall seconds per simulated second; default: config/sim.toml's.
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Where the demo's configuration, journal and certificate go.
    #[arg(long, default_value = "trical-demo")]
    pub out: PathBuf,
    /// Serial number of the simulated block.
    #[arg(long, default_value = "SIM-0001")]
    pub unit: String,
    /// Plain log lines instead of the progress bar.
    #[arg(long)]
    pub plain: bool,
    /// No live view or passport: one JSON object at the end (run, verdict, figures, files).
    #[arg(long)]
    pub json: bool,
    /// Approve the certificate in this name before it is written (the Approve RPC, as
    /// `trical approve` does); without it the certificate is a DRAFT.
    #[arg(long)]
    pub approve_by: Option<String>,
    /// Serve the operator's console in the browser during the calibration (its URL printed
    /// first) and keep the demo's daemon up after it, until Ctrl-C. Optionally at ADDR
    /// (default 127.0.0.1:50052, config/sim.toml's `[web] listen`; port 0 picks a free one).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:50052")]
    pub console: Option<std::net::SocketAddr>,
}

/// What the demo found, for `--json` (and the closing lines).
#[derive(Debug, Default, serde::Serialize)]
struct Summary {
    seed: u64,
    run_id: String,
    plan: String,
    pass: bool,
    worst_deviation_g: f64,
    /// Worst `||a| - 1|` over the sphere against the simulated truth, per test.
    truth_error_g: std::collections::BTreeMap<String, f64>,
    certificate: PathBuf,
    passport: PathBuf,
    seconds: f64,
    /// The console's URL, with `--console`.
    #[serde(skip_serializing_if = "Option::is_none")]
    console_url: Option<String>,
}

/// Prints unless the demo is asked for JSON.
macro_rules! say {
    ($args:expr, $($t:tt)*) => {
        if !$args.json {
            println!($($t)*);
        }
    };
}

/// Runs `trical demo`.
pub async fn run(args: Args) -> Result<(), CliError> {
    let started = Instant::now();
    let seed = args.seed.unwrap_or_else(fresh_seed);
    let config = demo_config(&args, seed)?;
    let time_scale = config.sim.as_ref().map_or(1.0, |s| s.bench.time_scale);
    say!(
        args,
        "trical demo: {} calibration of simulated block {} (seed {seed}, time scale {time_scale}); \
         files in {}",
        args.plan,
        args.unit,
        args.out.display()
    );
    let daemon = start(
        &config,
        StartOptions {
            listen: Some(([127, 0, 0, 1], 0).into()),
            web_listen: args.console,
            ..StartOptions::default()
        },
    )
    .await
    .map_err(|e| CliError::Internal(format!("cannot start the demo's daemon: {e}")))?;
    if let Some(url) = &daemon.web_url {
        say!(args, "the console: open {url} in a browser");
    }
    let connect = ConnectArgs {
        addr: daemon.addr.to_string(),
        token: None,
        ca_cert: None,
    };
    let outcome = calibrate(&args, &connect, &daemon).await;
    let console_url = daemon.web_url.clone();
    // With the console, the daemon stays up after a calibration for the browser.
    let kept = match (&outcome, &console_url) {
        (Ok(_), Some(_)) => Some(daemon),
        _ => {
            daemon.shutdown().await;
            None
        }
    };
    let (cert, mut summary) = outcome?;
    summary.seed = seed;
    summary.seconds = started.elapsed().as_secs_f64();
    summary.console_url = console_url;
    let scale = args
        .time_scale
        .map(|s| format!(" --time-scale {s}"))
        .unwrap_or_default();
    say!(
        args,
        "\n(`trical demo --plan {} --seed {seed}{scale}` simulates the same block again; {:.1} s)",
        args.plan,
        summary.seconds
    );
    if args.json {
        crate::live::print_json_line(&summary);
    }
    if let (Some(daemon), Some(url)) = (kept, &summary.console_url) {
        say!(
            args,
            "the demo's daemon stays up for the console at {url}: Ctrl-C stops it"
        );
        wait_for_interrupt().await;
        daemon.shutdown().await;
    }
    verdict(&cert)
}

/// Until Ctrl-C (SIGINT) or SIGTERM.
async fn wait_for_interrupt() {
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

/// Runs the calibration against the demo's daemon and writes its certificate.
async fn calibrate(
    args: &Args,
    connect: &ConnectArgs,
    daemon: &tricald::api::server::RunningDaemon,
) -> Result<(Certificate, Summary), CliError> {
    let mut remote = Remote::connect(connect).await?;
    let run = remote
        .client
        .start_run(pb::StartRunRequest {
            unit_serial: args.unit.clone(),
            operator: "trical demo".into(),
            plan: args.plan.clone(),
            solver: String::new(),
            notes: "simulated bench (trical demo)".into(),
            manufacturer: "trical simulator".into(),
            item_model: "simulated triaxial block (config/sim-bench.toml)".into(),
            condition: "simulated: no physical item".into(),
            receipt_date: tricald::common::clock::now_utc()[..10].to_string(),
            ..Default::default()
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    say!(
        args,
        "run {}: {} stops, solver {}",
        run.id,
        run.stops_total,
        run.solver
    );
    let mode = match args.json {
        true => ViewMode::Quiet,
        false => ViewMode::choose(false, args.plain),
    };
    let ended = follow(&mut remote, &run.id, mode, Answering::Auto).await?;
    outcome(&ended)?;
    if let Some(by) = &args.approve_by {
        remote
            .client
            .approve(pb::ApproveRequest {
                run_id: run.id.clone(),
                by: by.clone(),
            })
            .await
            .map_err(|s| remote.error(s))?;
    }
    let mut cert = fetch(&mut remote, &run.id, None).await?;
    let truth = daemon.sim.as_ref().map(|bench| bench.truth().coefficients);
    let mut summary = Summary {
        run_id: run.id.clone(),
        plan: args.plan.clone(),
        ..Summary::default()
    };
    if let Some(truth) = &truth {
        summary
            .truth_error_g
            .insert(args.plan.clone(), truth_error_g(truth, &cert.report)?);
    }
    if args.plan == "extended" {
        let readings = readings_of(&mut remote, &run.id).await?;
        let standard = standard_subset_report(&readings, cert.g_mps2)?;
        if let Some(truth) = &truth {
            summary
                .truth_error_g
                .insert("standard".into(), truth_error_g(truth, &standard)?);
        }
        if !args.json {
            print_comparison(&standard, &cert.report, truth.as_ref())?;
        }
        cert.comparison = Some((
            "standard test (M1+M2 stops of this run, closed form)".to_string(),
            standard,
        ));
    } else if let Some(worst) = summary.truth_error_g.get("standard") {
        say!(
            args,
            "worst |g_p - g| over {TRUTH_DIRECTIONS} attitudes against the simulated truth: {worst:.2e} g"
        );
    }
    if !args.json {
        println!();
        print!("{}", passport_text(&cert));
    }
    let (html, passport) = write_certificate(&args.out, &cert)
        .map_err(|e| CliError::Internal(format!("the certificate: {e}")))?;
    say!(
        args,
        "\ncertificate: {}\npassport:    {}\nDCC:         {}",
        html.display(),
        passport.display(),
        args.out.join(trical_report::DCC_FILE).display()
    );
    if cert.is_draft() {
        say!(
            args,
            "certificate {} is a DRAFT: approve it with `trical demo --approve-by NAME`, or \
             serve this demo's data (`tricald --config {}`) and run `trical approve {} --by \
             NAME` then `trical report {} --out {}`",
            cert.certificate_id(),
            args.out.join("tricald.toml").display(),
            run.id,
            run.id,
            args.out.display()
        );
    }
    summary.pass = cert.passed();
    summary.worst_deviation_g = cert.report.gravity_check.worst_deviation_g;
    summary.certificate = html;
    summary.passport = passport;
    Ok((cert, summary))
}

/// The daemon's default configuration in `args.out`, with the demo's seed, time scale and
/// data directory.
fn demo_config(args: &Args, seed: u64) -> Result<Config, CliError> {
    let write = |name: &str, text: &str| -> Result<PathBuf, CliError> {
        let path = args.out.join(name);
        std::fs::write(&path, text)
            .map_err(|e| CliError::Internal(format!("cannot write {}: {e}", path.display())))?;
        Ok(path)
    };
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::Internal(format!("cannot create {}: {e}", args.out.display())))?;
    write("sim-bench.toml", BENCH_CONFIG)?;
    // The written file serves the demo's own data (`tricald --config <out>/tricald.toml`).
    let path = write(
        "tricald.toml",
        &DAEMON_CONFIG.replace("data_dir = \"../data\"", "data_dir = \"data\""),
    )?;
    let mut config = Config::load(&path).map_err(|e| CliError::Internal(e.to_string()))?;
    config.storage.data_dir = absolute(&args.out.join("data"));
    // The console only on request (`--console`): demos side by side must not share its port.
    config.web = None;
    let sim = config
        .sim
        .as_mut()
        .ok_or_else(|| CliError::Internal("config/sim.toml has no [sim] section".into()))?;
    sim.bench.seed = seed;
    if let Some(scale) = args.time_scale {
        if !(scale.is_finite() && scale > 0.0 && scale <= 1000.0) {
            return Err(CliError::Input(format!(
                "--time-scale {scale}: expected a positive number of wall seconds per simulated second"
            )));
        }
        // The daemon's settle time and stillness window are wall time; keep them the same
        // simulated time at the new scale.
        let factor = scale / sim.bench.time_scale;
        sim.bench.time_scale = scale;
        config.stand.stillness_window_s *= factor;
        config.plan.settle_s *= factor;
        config.plan.settle_limit_s *= factor;
        config.plan.settle_tau_max_s *= factor;
    }
    Ok(config)
}

fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

/// A seed that differs from run to run.
fn fresh_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos() as u64 % 100_000)
        .unwrap_or(1)
}

/// The standard test's solution of the same block: the closed form on the M1 and M2 stops.
fn standard_subset_report(readings: &[Reading], g_mps2: f64) -> Result<SolutionReport, CliError> {
    let subset: Vec<Reading> = readings
        .iter()
        .filter(|r| r.mounting != Mounting::M3)
        .cloned()
        .collect();
    let solution = solve(
        SolverKind::ClosedForm.estimator().as_ref(),
        &subset,
        &SolveOptions::default(),
    )
    .map_err(|e| CliError::Solve(format!("the standard subset: {e}")))?;
    SolutionReport::new(&solution, &subset, g_mps2)
        .map_err(|e| CliError::Solve(format!("the standard subset: {e}")))
}

/// The worst `||a| - 1|` over the sphere when the simulated block is read with the report's
/// coefficients.
fn truth_error_g(truth: &Coefficients, report: &SolutionReport) -> Result<f64, CliError> {
    let c = &report.coefficients;
    let estimate = Coefficients::new(c.u0_v, c.k_v_per_g);
    worst_gravity_error_g(truth, &estimate, &sphere_directions(TRUTH_DIRECTIONS))
        .map_err(|e| CliError::Solve(e.to_string()))
}

/// The standard and the extended test of the same block, side by side.
fn print_comparison(
    standard: &SolutionReport,
    extended: &SolutionReport,
    truth: Option<&Coefficients>,
) -> Result<(), CliError> {
    println!("\nThe same simulated block, two tests:");
    println!("  {:<52} {:>14} {:>14}", "", "standard", "extended");
    println!(
        "  {:<52} {:>14} {:>14}",
        "stops / estimator",
        format!("M1+M2 {}", short(&standard.solver)),
        format!("M1-M3 {}", short(&extended.solver))
    );
    println!(
        "  {:<52} {:>14.2e} {:>14.2e}",
        "gravity check on the test's own stops, worst, g",
        standard.gravity_check.worst_deviation_g,
        extended.gravity_check.worst_deviation_g
    );
    if let Some(truth) = truth {
        let s = truth_error_g(truth, standard)?;
        let e = truth_error_g(truth, extended)?;
        println!(
            "  {:<52} {:>14.2e} {:>14.2e}",
            format!("worst |g_p - g| over {TRUTH_DIRECTIONS} attitudes (sim truth), g"),
            s,
            e
        );
        if e > 0.0 {
            println!(
                "  the extended test reads gravity {:.0}x more accurately on this block",
                s / e
            );
        }
    }
    Ok(())
}

fn short(solver: &str) -> &str {
    match solver {
        "closed-form" => "CF",
        "least-squares" => "LS",
        "mounting-aware" => "MA",
        other => other,
    }
}
