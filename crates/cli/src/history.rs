//! `trical history --unit SN`: each coefficient across a unit's calibrations, oldest first, with
//! the change between consecutive calibrations flagged where it exceeds their combined expanded
//! uncertainty `k * sqrt(u1^2 + u2^2)` (k = 2): the block has drifted, not the measurement.

use serde::Serialize;
use trical_proto::v1 as pb;
use trical_solver::model::COEFFICIENT_NAMES;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_json_line;

/// The coverage factor of the expanded uncertainty a change is compared with.
pub const COVERAGE_K: f64 = 2.0;

/// Arguments of `trical history`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The unit's serial number.
    #[arg(long)]
    pub unit: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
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
    /// `k * sqrt(u1^2 + u2^2)`, `None` when either lacks an uncertainty.
    pub expanded_uncertainty: Option<f64>,
    /// The change exceeds its expanded uncertainty.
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
        changes: changes(&calibrations),
        calibrations,
        checks,
        source: history.source,
    };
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

/// The changes between consecutive calibrations, each judged against its uncertainty.
pub fn changes(calibrations: &[Calibration]) -> Vec<Change> {
    let mut changes = Vec::new();
    for pair in calibrations.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if a.values.len() != 12 || b.values.len() != 12 {
            continue;
        }
        for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
            let delta = b.values[i] - a.values[i];
            let expanded_uncertainty = (a.std.len() == 12 && b.std.len() == 12)
                .then(|| COVERAGE_K * a.std[i].hypot(b.std[i]));
            changes.push(Change {
                coefficient: name.to_string(),
                from_run: a.run_id.clone(),
                to_run: b.run_id.clone(),
                delta,
                expanded_uncertainty,
                significant: expanded_uncertainty.is_some_and(|u| delta.abs() > u),
            });
        }
    }
    changes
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
        "\n  changes between consecutive calibrations (* exceeds k={COVERAGE_K} combined uncertainty):"
    );
    let mut any = false;
    for change in &history.changes {
        let u = match change.expanded_uncertainty {
            Some(u) => format!("{u:.3e}"),
            None => "no uncertainty (closed form: `trical resolve RUN --solver least-squares`)"
                .to_string(),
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cal(id: &str, u0x: f64, std: f64) -> Calibration {
        let mut values = vec![0.0; 12];
        values[0] = u0x;
        Calibration {
            run_id: id.into(),
            bench_id: "local".into(),
            created_utc: String::new(),
            solver: "least-squares".into(),
            values,
            std: if std > 0.0 { vec![std; 12] } else { vec![] },
        }
    }

    #[test]
    fn a_change_is_significant_only_beyond_its_expanded_uncertainty() {
        // 2 * hypot(1e-5, 1e-5) = 2.83e-5.
        let c = changes(&[cal("a", 0.0, 1e-5), cal("b", 2.8e-5, 1e-5)]);
        assert_eq!(c.len(), 12);
        assert!(!c[0].significant);
        assert!((c[0].expanded_uncertainty.unwrap() - 2.0 * 2f64.sqrt() * 1e-5).abs() < 1e-18);
        let c = changes(&[cal("a", 0.0, 1e-5), cal("b", 2.9e-5, 1e-5)]);
        assert!(c[0].significant);
        assert!(!c[1].significant, "an unchanged coefficient is not flagged");
        let c = changes(&[cal("a", 0.0, 0.0), cal("b", 1.0, 1e-5)]);
        assert!(c[0].expanded_uncertainty.is_none() && !c[0].significant);
    }
}
