//! `trical solve`: solve a readings file offline and print the passport of the coefficients.

use std::path::PathBuf;

use trical_solver::report::SolutionReport;
use trical_solver::uncertainty::{BenchTolerances, TolerancesConfig};
use trical_solver::{
    solve, Mounting, MountingAware, Reading, SolveError, SolveOptions, SolverKind,
};

use crate::exit::CliError;
use crate::format::print_solution;
use crate::site::SiteArgs;

/// Arguments of `trical solve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The readings file (readings.csv schema; header required, columns in any order).
    #[arg(long, short)]
    pub input: PathBuf,
    /// The estimator; `auto` picks closed-form for M1+M2 and mounting-aware when M3 is present.
    #[arg(long, default_value = "auto", value_parser = ["auto", "closed-form", "least-squares", "mounting-aware"])]
    pub solver: String,
    #[command(flatten)]
    pub site: SiteArgs,
    /// Leave rows flagged as outliers out and solve again.
    #[arg(long)]
    pub exclude_outliers: bool,
    /// Normalised residual above which a row is flagged, sigma.
    #[arg(long, default_value_t = 5.0)]
    pub outlier_sigma: f64,
    /// Mounting-aware: one-sigma prior of the bracket's accuracy per axis, arc-seconds.
    #[arg(long, default_value_t = trical_solver::estimate::DEFAULT_BRACKET_PRIOR_ARCSEC)]
    pub bracket_prior_arcsec: f64,
    /// Mounting-aware: one-sigma prior of the shaft's levelling, arc-seconds.
    #[arg(long, default_value_t = trical_solver::estimate::DEFAULT_TILT_PRIOR_ARCSEC)]
    pub tilt_prior_arcsec: f64,
    /// Readings whose temperatures differ by more than this belong to different temperatures
    /// of a sweep, degrees C; with several, each temperature is solved and every coefficient
    /// gets a temperature model.
    #[arg(long, default_value_t = 2.0)]
    pub temperature_gap_c: f64,
    /// A sweep's reference temperature T_ref of the models, degrees C.
    #[arg(long, default_value_t = 20.0)]
    pub reference_c: f64,
    /// A sweep's highest polynomial degree of the models (1 to 3; the data choose up to it).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(1..=3))]
    pub max_degree: u8,
    /// The bench's tolerances for the type B uncertainty: a TOML file with an
    /// `[uncertainty]` table (tricald's configuration will do) or those keys at the top level.
    /// Default: the seed's bench, a 1" encoder read to 0.36" and a 34401A per channel.
    #[arg(long)]
    pub tolerances: Option<PathBuf>,
    /// The model: linear (the 12 coefficients), second-order (and the quadratic terms the plan
    /// determines; least-squares and mounting-aware) or auto (second-order when an F-test at
    /// 0.001 finds its terms significant).
    #[arg(long, default_value = "linear", value_parser = ["linear", "second-order", "auto"])]
    pub model: String,
    /// One voltmeter (a scanner) reads every channel: its errors are common to them.
    #[arg(long)]
    pub shared_voltmeter: bool,
    /// Print exactly one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The tolerances of `--tolerances` (or the defaults), checked.
fn tolerances(args: &Args) -> Result<BenchTolerances, CliError> {
    let Some(path) = &args.tolerances else {
        return Ok(TolerancesConfig::default().tolerances(args.shared_voltmeter));
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    let section = match table.remove("uncertainty") {
        Some(toml::Value::Table(t)) => t,
        Some(_) => {
            return Err(CliError::Input(format!(
                "{}: [uncertainty] must be a table",
                path.display()
            )))
        }
        None => table,
    };
    let config: TolerancesConfig = toml::Value::Table(section)
        .try_into()
        .map_err(|e| CliError::Input(format!("{}: [uncertainty]: {e}", path.display())))?;
    config.validate().map_err(|(_, message)| {
        CliError::Input(format!("{}: [uncertainty] {message}", path.display()))
    })?;
    Ok(config.tolerances(args.shared_voltmeter))
}

/// The solver `auto` stands for, given the readings.
pub fn auto_solver(readings: &[Reading]) -> SolverKind {
    if readings.iter().any(|r| r.mounting == Mounting::M3) {
        SolverKind::MountingAware
    } else {
        SolverKind::ClosedForm
    }
}

/// Runs `trical solve`.
pub fn run(args: Args) -> Result<(), CliError> {
    let g_mps2 = args.site.g_mps2()?;
    if args.outlier_sigma.is_nan() || args.outlier_sigma <= 0.0 {
        return Err(CliError::Input(format!(
            "--outlier-sigma must be positive, not {}",
            args.outlier_sigma
        )));
    }
    let file = std::fs::File::open(&args.input)
        .map_err(|e| CliError::Input(format!("cannot open {}: {e}", args.input.display())))?;
    let parsed = trical_readings::parse(file)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.input.display())))?;
    let readings = parsed.readings;
    let kind = match args.solver.as_str() {
        "auto" => auto_solver(&readings),
        other => other.parse().map_err(CliError::Input)?,
    };
    let options = SolveOptions {
        outlier_threshold_sigma: args.outlier_sigma,
        exclude_outliers: args.exclude_outliers,
        tolerances: tolerances(&args)?,
        model: args.model.parse().map_err(CliError::Input)?,
    };
    let solve_with = |readings: &[Reading]| match kind {
        SolverKind::MountingAware => {
            let estimator = MountingAware {
                bracket_prior_arcsec: args.bracket_prior_arcsec,
                tilt_prior_arcsec: args.tilt_prior_arcsec,
                ..MountingAware::for_tolerances(&options.tolerances)
            };
            solve(&estimator, readings, &options)
        }
        other => solve(other.estimator().as_ref(), readings, &options),
    };
    if let Some(groups) = crate::sweep::temperature_groups(&readings, args.temperature_gap_c) {
        let sweep = crate::sweep::Sweep {
            input: &args.input,
            g_mps2,
            reference_c: args.reference_c,
            max_degree: args.max_degree,
            json: args.json,
        };
        return sweep.run(groups, |r| {
            solve_with(r).map_err(|e| CliError::Solve(format!("{}: {e}", args.input.display())))
        });
    }
    let solution =
        solve_with(&readings).map_err(|e| solve_error(&e, &parsed.lines, &args.input))?;
    let report = SolutionReport::new(&solution, &readings, g_mps2)
        .map_err(|e| CliError::Solve(e.to_string()))?;
    if args.json {
        let mut value =
            serde_json::to_value(&report).map_err(|e| CliError::Internal(e.to_string()))?;
        let lines = |rows: &[usize]| rows.iter().map(|r| parsed.lines[r - 1]).collect::<Vec<_>>();
        value["outlier_lines"] = serde_json::json!(lines(&report.outliers));
        value["input"] = serde_json::json!(args.input.display().to_string());
        value["rows"] = serde_json::json!(readings.len());
        println!("{value}");
    } else {
        println!(
            "trical solve: {} on {} ({} rows, g = {} m/s^2)\n",
            report.solver,
            args.input.display(),
            readings.len(),
            g_mps2
        );
        print_solution(&report, &parsed.lines);
    }
    Ok(())
}

/// A solve error, with row numbers turned into file lines.
fn solve_error(error: &SolveError, lines: &[u64], path: &std::path::Path) -> CliError {
    let at = |row: usize| lines.get(row).copied().unwrap_or(0);
    let text = match error {
        SolveError::NonFinite { row, field, value } => {
            return CliError::Input(format!(
                "{}: line {}, column {field}: {value} is not a finite number",
                path.display(),
                at(*row)
            ))
        }
        SolveError::AngleMismatch { row, .. } => format!("{error} (line {})", at(*row)),
        other => other.to_string(),
    };
    CliError::Solve(format!("{}: {text}", path.display()))
}
