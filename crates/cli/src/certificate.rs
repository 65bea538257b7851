//! `trical result`, `trical resolve`, `trical approve`, `trical report`: a run's result as the
//! passport on the terminal, the approval of its certificate, and the certificate
//! (`report.html`, `passport.txt`, `dcc.xml`) written to a directory.
//!
//! The certificate is the daemon's own (`RunResult.certificate_json`: the laboratory, the
//! customer, the approval, as the daemon renders them) with the run's exported readings, so
//! the client writes the same document on any machine that reaches the daemon. Against a
//! daemon too old to send it, the certificate is assembled from the run and its result.

use std::path::PathBuf;

use trical_proto::v1 as pb;
use trical_report::{passport_text, write_certificate, Certificate};
use trical_solver::Reading;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::print_json_line;
use crate::names::state_name;

/// Arguments of `trical result`.
#[derive(clap::Args, Debug)]
pub struct ResultArgs {
    /// The run.
    pub run: String,
    /// Print the result as JSON (the whole solution report).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical resolve`.
#[derive(clap::Args, Debug)]
pub struct ResolveArgs {
    /// The run.
    pub run: String,
    /// The estimator to recompute with.
    #[arg(long, value_parser = ["closed-form", "least-squares", "mounting-aware"])]
    pub solver: String,
    /// The model: linear, second-order or auto; default: the run's own.
    #[arg(long, value_parser = ["linear", "second-order", "auto"])]
    pub model: Option<String>,
    /// Print the new result as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical approve`.
#[derive(clap::Args, Debug)]
pub struct ApproveArgs {
    /// The run whose certificate is approved.
    pub run: String,
    /// Who approves it (recorded in the run's journal and named on the certificate).
    #[arg(long)]
    pub by: String,
    /// Print the approved result's certificate id, approver and time as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Arguments of `trical report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// The run.
    pub run: String,
    /// The directory to write `report.html`, `passport.txt` and `dcc.xml` into.
    #[arg(long, short, default_value = ".")]
    pub out: PathBuf,
    /// Also write the Digital Calibration Certificate (DCC 3.3.0 XML) to this file.
    #[arg(long)]
    pub dcc: Option<PathBuf>,
    /// Print the written paths as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `trical result`.
pub async fn result(args: ResultArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let cert = fetch(&mut remote, &args.run, None).await?;
    show(&cert, args.json)
}

/// Runs `trical resolve`.
pub async fn resolve(args: ResolveArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let result = remote
        .client
        .resolve(pb::ResolveRequest {
            run_id: args.run.clone(),
            solver: args.solver,
            model: args.model.unwrap_or_default(),
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    let cert = fetch(&mut remote, &args.run, Some(result)).await?;
    show(&cert, args.json)
}

/// Runs `trical approve`.
pub async fn approve(args: ApproveArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let result = remote
        .client
        .approve(pb::ApproveRequest {
            run_id: args.run.clone(),
            by: args.by,
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    if args.json {
        print_json_line(&serde_json::json!({
            "run_id": result.run_id,
            "certificate_id": result.certificate_id,
            "approved_by": result.approved_by,
            "approved_utc": result.approved_utc,
        }));
    } else {
        println!(
            "certificate {} of run {} approved by {} at {}",
            result.certificate_id, result.run_id, result.approved_by, result.approved_utc
        );
    }
    Ok(())
}

/// Runs `trical report`.
pub async fn report(args: ReportArgs) -> Result<(), CliError> {
    let mut remote = Remote::connect(&args.connect).await?;
    let cert = fetch(&mut remote, &args.run, None).await?;
    let (html, passport) = write_certificate(&args.out, &cert)
        .map_err(|e| CliError::Internal(format!("the certificate of {}: {e}", args.run)))?;
    let mut dcc = args.out.join(trical_report::DCC_FILE);
    if let Some(path) = &args.dcc {
        let xml = trical_report::dcc_xml(&cert)
            .map_err(|e| CliError::Internal(format!("the DCC of {}: {e}", args.run)))?;
        std::fs::write(path, xml).map_err(|e| {
            CliError::Internal(format!("cannot write the DCC to {}: {e}", path.display()))
        })?;
        dcc = path.clone();
    }
    if args.json {
        print_json_line(&serde_json::json!({
            "run_id": cert.run_id,
            "certificate_id": cert.certificate_id(),
            "draft": cert.is_draft(),
            "report_html": html,
            "passport_txt": passport,
            "dcc_xml": dcc,
            "pass": cert.passed(),
        }));
    } else {
        println!("certificate: {}", html.display());
        println!("passport:    {}", passport.display());
        println!("DCC:         {}", dcc.display());
    }
    verdict(&cert)
}

/// Prints the passport (or the report as JSON) and turns a failed check into exit code 9.
fn show(cert: &Certificate, json: bool) -> Result<(), CliError> {
    if json {
        print_json_line(&cert.report);
    } else {
        print!("{}", passport_text(cert));
    }
    verdict(cert)
}

/// Ok when the calibration passed its gravity check.
pub fn verdict(cert: &Certificate) -> Result<(), CliError> {
    if cert.passed() {
        Ok(())
    } else {
        Err(CliError::RunFailed(format!(
            "run {} of unit {} failed its gravity check: worst |g_p - g| {:.3e} g exceeds {:.3e} g",
            cert.run_id,
            cert.unit_serial,
            cert.report.gravity_check.worst_deviation_g,
            cert.report.gravity_check.g_admissible_g
        )))
    }
}

/// The run, its result (the stored one unless given) and its readings, as a certificate.
pub async fn fetch(
    remote: &mut Remote,
    run_id: &str,
    result: Option<pb::RunResult>,
) -> Result<Certificate, CliError> {
    let run = remote
        .client
        .get_run(pb::GetRunRequest {
            run_id: run_id.to_string(),
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    let result = match result {
        Some(r) => r,
        None => remote
            .client
            .get_result(pb::GetResultRequest {
                run_id: run_id.to_string(),
            })
            .await
            .map_err(|s| remote.error(s))?
            .into_inner(),
    };
    let readings = readings_of(remote, run_id).await?;
    certificate(&run, &result, readings)
}

/// A run's readings, parsed from its export.
pub async fn readings_of(remote: &mut Remote, run_id: &str) -> Result<Vec<Reading>, CliError> {
    let bytes = crate::query::export_bytes(remote, run_id).await?;
    trical_readings::parse(bytes.as_slice())
        .map(|file| file.readings)
        .map_err(|e| CliError::Internal(format!("the readings of run {run_id}: {e}")))
}

/// The certificate of `run` with `result` and `readings`.
pub fn certificate(
    run: &pb::Run,
    result: &pb::RunResult,
    readings: Vec<Reading>,
) -> Result<Certificate, CliError> {
    if !result.certificate_json.is_empty() {
        let mut cert: Certificate = serde_json::from_str(&result.certificate_json)
            .map_err(|e| CliError::Internal(format!("the certificate of run {}: {e}", run.id)))?;
        cert.readings = readings;
        return Ok(cert);
    }
    let json: serde_json::Value = serde_json::from_str(&result.report_json).map_err(|e| {
        CliError::Internal(format!("the result of run {} is not JSON: {e}", run.id))
    })?;
    let report = trical_report::solution_report_from_result_json(&json)
        .map_err(|e| CliError::Internal(format!("the result of run {}: {e}", run.id)))?;
    Ok(Certificate {
        run_id: run.id.clone(),
        unit_serial: run.unit_serial.clone(),
        operator: run.operator.clone(),
        created_utc: run.created_utc.clone(),
        plan_name: run.plan.clone(),
        solver: result.solver.clone(),
        site: format!("g = {:.6} m/s^2 (the daemon's [site])", result.g_mps2),
        g_mps2: result.g_mps2,
        instruments: run.instruments.clone().into_iter().collect(),
        bench_id: run.bench_id.clone(),
        daemon_version: run.daemon_version.clone(),
        notes: run.notes.clone(),
        state: state_name(run.state),
        coefficients_from_run: (!run.coefficients_from_run.is_empty())
            .then(|| run.coefficients_from_run.clone()),
        report,
        readings,
        comparison: None,
        thermal: json
            .get("thermal")
            .map(|t| serde_json::from_value(t.clone()))
            .transpose()
            .map_err(|e| {
                CliError::Internal(format!("the temperature result of run {}: {e}", run.id))
            })?,
        admin: Default::default(),
    })
}
