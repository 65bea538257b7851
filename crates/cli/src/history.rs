//! `trical history --unit SN`: each coefficient across a unit's calibrations, oldest first, with
//! the change between consecutive calibrations as the daemon judged it (GetUnitHistory's
//! `changes`: the En number of the two results with each one's own U and k, the sources they
//! share removed; significant at `|En| >= 1`): the block has drifted, not the measurement.
//! Nothing is judged here.

use serde::Serialize;
use trical_proto::v1 as pb;
use trical_solver::model::COEFFICIENT_NAMES;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_json_line;

/// Arguments of `trical history`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The unit's serial number.
    #[arg(long)]
    pub unit: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// For a check standard ([lab] check_standards): write its control charts (each bench's,
    /// each coefficient's) to this SVG file.
    #[arg(long, value_name = "FILE.svg")]
    pub chart: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// One calibration of the unit.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    /// The run.
    pub run_id: String,
    /// The bench that ran it.
    pub bench_id: String,
    /// When it was made.
    pub created_utc: String,
    /// The estimator of its result.
    pub solver: String,
    /// U0x..U0z, Kxx..Kzz.
    pub values: Vec<f64>,
    /// Their standard uncertainties; empty when the estimator gives none.
    pub std: Vec<f64>,
}

/// The change of one coefficient between consecutive calibrations.
#[derive(Debug, Clone, Serialize)]
pub struct Change {
    /// `U0x`, `Kxy`, ...
    pub coefficient: String,
    /// The earlier run.
    pub from_run: String,
    /// The later run.
    pub to_run: String,
    /// Later minus earlier, V or V/g.
    pub delta: f64,
    /// The expanded uncertainty of the difference (the En number's denominator), `None` when
    /// either result lacks a budget.
    pub expanded_uncertainty: Option<f64>,
    /// `delta / expanded_uncertainty`, `None` when not judged.
    pub en: Option<f64>,
    /// `|En| >= 1`.
    pub significant: bool,
}

/// A unit's history.
#[derive(Debug, Clone, Serialize)]
pub struct History {
    /// The unit.
    pub unit_serial: String,
    /// Its completed calibrations, oldest first.
    pub calibrations: Vec<Calibration>,
    /// Every coefficient's change between consecutive calibrations.
    pub changes: Vec<Change>,
    /// The unit's check runs, oldest first.
    pub checks: Vec<Check>,
    /// Where the history comes from (the lab's database, or this bench).
    pub source: String,
    /// Whether the unit is one of the lab's check standards.
    pub check_standard: bool,
    /// Its control charts (check standards only), as the daemon drew them up.
    pub charts: Vec<Chart>,
}

/// A check standard's control chart of one coefficient on one bench.
#[derive(Debug, Clone, Serialize)]
pub struct Chart {
    /// The bench.
    pub bench_id: String,
    /// `U0x`, `Kxy`, ...
    pub coefficient: String,
    /// `V` or `V/g`.
    pub unit: String,
    /// The chart (the first calibration the reference).
    #[serde(flatten)]
    pub chart: trical_solver::comparison::ControlChart,
    /// Each point's run.
    pub runs: Vec<String>,
}

/// A chart of the API as the solver's.
fn chart(c: &pb::ControlChart) -> Chart {
    Chart {
        bench_id: c.bench_id.clone(),
        coefficient: c.coefficient.clone(),
        unit: c.unit.clone(),
        chart: trical_solver::comparison::ControlChart {
            reference: c.reference,
            points: c
                .points
                .iter()
                .map(|p| trical_solver::comparison::ChartPoint {
                    value: p.value,
                    en: p.en,
                    limit: p.limit,
                    ewma: p.ewma,
                    ewma_limit: p.ewma_limit,
                    out_of_control: (!p.out_of_control.is_empty())
                        .then(|| p.out_of_control.clone()),
                })
                .collect(),
        },
        runs: c.points.iter().map(|p| p.run_id.clone()).collect(),
    }
}

/// A check run of the unit: its coefficients against gravity.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// The check run.
    pub run_id: String,
    /// Its bench.
    pub bench_id: String,
    /// When it was made.
    pub created_utc: String,
    /// Its state (`completed`, ...).
    pub state: String,
    /// The calibration it checked.
    pub checked_run: String,
    /// That calibration's bench.
    pub checked_bench: String,
}

/// Runs `trical history`.
pub async fn run(args: Args) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let history = remote
        .client
        .get_unit_history(pb::GetUnitHistoryRequest {
            unit_serial: args.unit.clone(),
            limit: 0,
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    if history.calibrations.is_empty() {
        return Err(CliError::NotFound(format!(
            "unit {} has no completed calibration (see `trical runs --unit {}`)",
            args.unit, args.unit
        )));
    }
    let calibrations: Vec<Calibration> = history.calibrations.iter().map(calibration).collect();
    let checks = history
        .checks
        .iter()
        .map(|r| Check {
            run_id: r.id.clone(),
            bench_id: r.bench_id.clone(),
            created_utc: r.created_utc.clone(),
            state: crate::names::state_name(r.state),
            checked_run: r.coefficients_from_run.clone(),
            checked_bench: r.coefficients_from_bench.clone(),
        })
        .collect();
    let history = History {
        unit_serial: args.unit,
        changes: history.changes.iter().map(change).collect(),
        calibrations,
        checks,
        source: history.source,
        check_standard: history.check_standard,
        charts: history.charts.iter().map(chart).collect(),
    };
    if let Some(path) = &args.chart {
        write_charts(&history, path)?;
    }
    if args.json {
        print_json_line(&history);
    } else {
        print_history(&history);
    }
    Ok(())
}

fn calibration(entry: &pb::Calibration) -> Calibration {
    let run = entry.run.clone().unwrap_or_default();
    let flat = |c: &Option<pb::Coefficients>| -> Vec<f64> {
        c.as_ref()
            .map(|c| c.u0_v.iter().chain(&c.k_v_per_g).copied().collect())
            .filter(|v: &Vec<f64>| v.len() == 12)
            .unwrap_or_default()
    };
    Calibration {
        run_id: run.id.clone(),
        bench_id: run.bench_id.clone(),
        created_utc: run.created_utc.clone(),
        solver: entry.solver.clone(),
        values: flat(&entry.coefficients),
        std: flat(&entry.std),
    }
}

/// A change as the daemon judged it.
fn change(c: &pb::JudgedChange) -> Change {
    Change {
        coefficient: c.coefficient.clone(),
        from_run: c.from_run.clone(),
        to_run: c.to_run.clone(),
        delta: c.delta,
        expanded_uncertainty: c.judged.then_some(c.expanded_uncertainty),
        en: c.judged.then_some(c.en),
        significant: c.significant,
    }
}

/// The check standard's charts as one SVG file.
fn write_charts(history: &History, path: &std::path::Path) -> Result<(), CliError> {
    if !history.check_standard {
        return Err(CliError::Input(format!(
            "--chart: unit {} is not a check standard (the daemon's [lab] check_standards)",
            history.unit_serial
        )));
    }
    let inputs: Vec<trical_report::ChartInput<'_>> = history
        .charts
        .iter()
        .map(|c| trical_report::ChartInput {
            title: format!("{} on bench {}", c.coefficient, c.bench_id),
            unit: c.unit.clone(),
            chart: &c.chart,
        })
        .collect();
    let svg = trical_report::control_charts_svg(&inputs)
        .map_err(|e| CliError::Internal(format!("--chart: {e}")))?;
    std::fs::write(path, svg)
        .map_err(|e| CliError::Input(format!("--chart: {}: {e}", path.display())))
}

fn print_history(history: &History) {
    println!(
        "unit {}: {} calibrations, {} check runs ({})",
        history.unit_serial,
        history.calibrations.len(),
        history.checks.len(),
        history.source
    );
    for (n, c) in history.calibrations.iter().enumerate() {
        println!(
            "  #{} {}  {}  {}  bench {}",
            n + 1,
            c.created_utc,
            c.run_id,
            c.solver,
            c.bench_id
        );
    }
    for check in &history.checks {
        println!(
            "  check {}  {}  bench {}  {}, of {} (bench {})",
            check.created_utc,
            check.run_id,
            check.bench_id,
            check.state,
            check.checked_run,
            check.checked_bench
        );
    }
    println!(
        "\n  {:<6} {:<4} {}",
        "coeff",
        "unit",
        (1..=history.calibrations.len())
            .map(|n| format!("{:>16}", format!("#{n}")))
            .collect::<String>()
    );
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let unit = if i < 3 { "V" } else { "V/g" };
        let values: String = history
            .calibrations
            .iter()
            .map(|c| match c.values.get(i) {
                Some(v) => format!("{v:>+16.9}"),
                None => format!("{:>16}", "-"),
            })
            .collect();
        println!("  {name:<6} {unit:<4} {values}");
    }
    println!(
        "\n  changes between consecutive calibrations (* |En| >= 1, each result's own U and k):"
    );
    let mut any = false;
    for change in &history.changes {
        let u = match (change.expanded_uncertainty, change.en) {
            (Some(u), Some(en)) => format!("{u:.3e}  En {en:+.2}"),
            _ => {
                "no expanded uncertainty (closed form: `trical resolve RUN --solver least-squares`)"
                    .to_string()
            }
        };
        let mark = if change.significant { "*" } else { " " };
        any |= change.significant;
        println!(
            "  {mark} {:<6} {:+.3e}  U = {u}   {} -> {}",
            change.coefficient, change.delta, change.from_run, change.to_run
        );
    }
    if !any {
        println!("  no change exceeds its uncertainty");
    }
    if history.check_standard {
        println!("\n  check standard: control charts (the first calibration on each bench the reference):");
        let mut out = false;
        for c in &history.charts {
            for (point, run) in c.chart.points.iter().zip(&c.runs) {
                if let Some(why) = &point.out_of_control {
                    out = true;
                    println!(
                        "  ! {:<6} bench {}  run {run}: {why}",
                        c.coefficient, c.bench_id
                    );
                }
            }
        }
        if !out {
            println!("  every point in control");
        }
    }
}
