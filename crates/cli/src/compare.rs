//! `trical compare`: each coefficient's En number between two calibrations of a unit (ISO
//! 13528 9.7; |En| >= 1 a signal), with both values and both expanded uncertainties and the
//! sources the two budgets share (removed from the denominator, named).
//!
//! `trical compare --unit SN` asks the daemon (CompareUnit: the newest calibration of each of
//! two benches on the lab database, or the two newest on one bench; `--run-a/--run-b` name
//! them); `trical compare a.dcc.xml b.dcc.xml` reads two trical DCC files (another
//! laboratory's result needs no database). The judgement is `trical_solver::comparison`'s, made
//! by the daemon for the first form; this file only prints.

use std::path::PathBuf;

use trical_proto::v1 as pb;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_api_json;

/// Arguments of `trical compare`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Two trical DCC files (`dcc.xml`) to compare instead of asking the daemon.
    #[arg(num_args = 0..=2, value_name = "DCC")]
    pub files: Vec<PathBuf>,
    /// The unit whose calibrations the daemon compares.
    #[arg(long, conflicts_with = "files")]
    pub unit: Option<String>,
    /// The first calibration (with --run-b; default: CompareUnit's choice).
    #[arg(long, requires = "run_b")]
    pub run_a: Option<String>,
    /// The second calibration.
    #[arg(long, requires = "run_a")]
    pub run_b: Option<String>,
    /// Print JSON (the API's UnitComparison in the canonical proto3 mapping).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `trical compare`.
pub async fn run(args: Args) -> Result<(), CliError> {
    let comparison = match (&args.unit, args.files.as_slice()) {
        (Some(unit), []) => {
            let mut remote = Remote::connect(&args.connect).await?;
            remote
                .client
                .compare_unit(pb::CompareUnitRequest {
                    unit_serial: unit.clone(),
                    run_a: args.run_a.clone().unwrap_or_default(),
                    run_b: args.run_b.clone().unwrap_or_default(),
                    ..Default::default()
                })
                .await
                .map_err(|s| remote.error(s))?
                .into_inner()
        }
        (None, [a, b]) => from_files(a, b)?,
        _ => {
            return Err(CliError::Input(
                "give --unit SN (the daemon compares its calibrations) or two DCC files \
                 (trical compare a.dcc.xml b.dcc.xml)"
                    .into(),
            ))
        }
    };
    if args.json {
        print_api_json(&comparison);
    } else {
        print_comparison(&comparison);
    }
    Ok(())
}

/// A DCC file's coefficients.
fn read_dcc(path: &PathBuf) -> Result<trical_report::DccComparison, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    trical_report::compared_from_dcc(&text)
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
}

/// A DCC's coefficients as a calibration of the API's comparison message (the daemon's own
/// mapping, `tricald::history::compare::to_pb`).
fn calibration_of(read: &trical_report::DccComparison) -> pb::Calibration {
    pb::Calibration {
        compared: read
            .coefficients
            .iter()
            .map(tricald::history::compare::to_pb)
            .collect(),
        ..Default::default()
    }
}

/// The comparison of two DCC files, in the message CompareUnit answers with.
fn from_files(a: &PathBuf, b: &PathBuf) -> Result<pb::UnitComparison, CliError> {
    let (ra, rb) = (read_dcc(a)?, read_dcc(b)?);
    let coefficients = trical_report::compare_coefficients(&ra.coefficients, &rb.coefficients)
        .iter()
        .map(tricald::history::compare::en_to_pb)
        .collect();
    Ok(pb::UnitComparison {
        coefficients,
        a: Some(calibration_of(&ra)),
        b: Some(calibration_of(&rb)),
        source: format!("DCC files {} and {}", a.display(), b.display()),
        chosen: format!(
            "certificate {} against certificate {}",
            ra.certificate_id, rb.certificate_id
        ),
        ..Default::default()
    })
}

fn print_comparison(c: &pb::UnitComparison) {
    let run = |cal: &Option<pb::Calibration>| {
        cal.as_ref()
            .and_then(|c| c.run.as_ref())
            .map(|r| format!("{} (bench {})", r.id, r.bench_id))
            .unwrap_or_default()
    };
    println!(
        "{}{}: {} ({})",
        c.unit_serial,
        if c.unit_serial.is_empty() { "" } else { " " },
        c.chosen,
        c.source
    );
    if c.a.as_ref().is_some_and(|a| a.run.is_some()) {
        println!("  a = {}\n  b = {}", run(&c.a), run(&c.b));
    }
    println!(
        "\n  {:<6} {:<4} {:>16} {:>10} {:>16} {:>10} {:>8}",
        "coeff", "unit", "a", "U_a", "b", "U_b", "En"
    );
    let mut signals = 0;
    for e in &c.coefficients {
        let mark = if e.signal { "*" } else { " " };
        signals += usize::from(e.signal);
        println!(
            "{mark} {:<6} {:<4} {:>+16.9} {:>10.2e} {:>+16.9} {:>10.2e} {:>+8.2}",
            e.name,
            e.unit,
            e.value_a,
            e.expanded_uncertainty_a,
            e.value_b,
            e.expanded_uncertainty_b,
            e.en
        );
    }
    let mut shared: Vec<&String> = c.coefficients.iter().flat_map(|e| &e.shared).collect();
    shared.sort();
    shared.dedup();
    println!(
        "\n  * |En| >= 1: {signals} of {} coefficients. En = (a - b) / sqrt(U_a^2 + U_b^2 - 2 k_a k_b \
         sum u_a,s u_b,s) over the sources both results share:",
        c.coefficients.len()
    );
    if shared.is_empty() {
        println!("    none");
    }
    for s in shared {
        println!("    {s}");
    }
}
