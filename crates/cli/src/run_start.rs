//! `trical run start`: start a calibration (or check) run on the daemon, and optionally watch
//! it to the end.

use std::path::Path;

use trical_proto::v1 as pb;

use crate::client::{ConnectArgs, Remote};
use crate::exit::CliError;
use crate::live::{print_api_json, ViewMode};
use crate::watch::{follow, outcome, Answering};

/// `trical run ...`.
#[derive(clap::Subcommand, Debug)]
pub enum RunCommand {
    /// Start a run.
    Start(StartArgs),
}

/// Arguments of `trical run start`.
#[derive(clap::Args, Debug)]
pub struct StartArgs {
    /// Serial number of the block under test.
    #[arg(long)]
    pub unit: String,
    /// `standard` (M1+M2), `extended` (M1+M2+M3), `check` (tilted block, the unit's latest
    /// coefficients), a custom plan `M1:0,90,180;M2:0,90`, or a file with one `M1: 0, 45, ...`
    /// line per mounting (`#` starts a comment).
    #[arg(long, default_value = "standard")]
    pub plan: String,
    /// closed-form, least-squares or mounting-aware; default: the plan's.
    #[arg(long, value_parser = ["closed-form", "least-squares", "mounting-aware"])]
    pub solver: Option<String>,
    /// The model of the coefficients: linear, second-order or auto; default: the daemon's
    /// `[plan] model`.
    #[arg(long, value_parser = ["linear", "second-order", "auto"])]
    pub model: Option<String>,
    /// Who runs the test; default: $USER.
    #[arg(long)]
    pub operator: Option<String>,
    /// Free-text notes kept with the run.
    #[arg(long, default_value = "")]
    pub notes: String,
    /// Chamber set points, degrees C (`-10,20,50`): the whole plan at each, after soak (needs a
    /// chamber in the daemon's config).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub set_points: Vec<f64>,
    /// With --set-points: `serpentine` (each mounting through every temperature, one mounting
    /// prompt per mounting, every other mounting in reverse so a remount happens at the
    /// temperature reached), `mounting-major` (the same, every mounting in the order given) or
    /// `temperature-major` (every mounting at each temperature).
    #[arg(long, default_value = "serpentine", value_parser = ["serpentine", "mounting-major", "temperature-major"])]
    pub order: String,
    /// Follow the run live after starting it (as `trical watch`).
    #[arg(long)]
    pub watch: bool,
    /// With --watch: accept every mounting prompt at once.
    #[arg(long)]
    pub yes: bool,
    /// Print the run as JSON (with --watch: one JSON object per event).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub certificate: CertificateFactsArgs,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// What the certificate says about the customer and the item (ISO/IEC 17025 clause 7.8);
/// all optional.
#[derive(clap::Args, Debug, Default)]
pub struct CertificateFactsArgs {
    /// The customer (default: an in-house calibration).
    #[arg(long, default_value = "")]
    pub customer: String,
    /// The customer's address.
    #[arg(long, default_value = "")]
    pub customer_address: String,
    /// The customer's order reference.
    #[arg(long, default_value = "")]
    pub order_reference: String,
    /// The block's manufacturer.
    #[arg(long, default_value = "")]
    pub manufacturer: String,
    /// The block's model designation.
    #[arg(long, default_value = "")]
    pub item_model: String,
    /// The block's condition on receipt.
    #[arg(long, default_value = "")]
    pub condition: String,
    /// The date the block was received, YYYY-MM-DD.
    #[arg(long, default_value = "")]
    pub received: String,
}

/// Runs `trical run ...`.
pub async fn run(command: RunCommand) -> Result<(), CliError> {
    match command {
        RunCommand::Start(args) => start(args).await,
    }
}

async fn start(args: StartArgs) -> Result<(), CliError> {
    let plan = plan_argument(&args.plan)?;
    let mut remote = Remote::connect(&args.connect).await?;
    let run = remote
        .client
        .start_run(pb::StartRunRequest {
            unit_serial: args.unit.clone(),
            operator: args
                .operator
                .clone()
                .or_else(|| std::env::var("USER").ok())
                .unwrap_or_else(|| "operator".to_string()),
            plan,
            solver: args.solver.clone().unwrap_or_default(),
            model: args.model.clone().unwrap_or_default(),
            notes: args.notes.clone(),
            set_points_c: args.set_points.clone(),
            order: if args.set_points.is_empty() {
                String::new()
            } else {
                args.order.clone()
            },
            customer: args.certificate.customer.clone(),
            customer_address: args.certificate.customer_address.clone(),
            order_reference: args.certificate.order_reference.clone(),
            manufacturer: args.certificate.manufacturer.clone(),
            item_model: args.certificate.item_model.clone(),
            condition: args.certificate.condition.clone(),
            receipt_date: args.certificate.received.clone(),
        })
        .await
        .map_err(|s| remote.error(s))?
        .into_inner();
    if args.json {
        print_api_json(&run);
    } else {
        println!(
            "started run {} of unit {}: plan {}, solver {}, {} stops",
            run.id, run.unit_serial, run.plan, run.solver, run.stops_total
        );
        if !run.set_points_c.is_empty() {
            // In the bench's own time (a simulated bench's clock runs time_scale times fast).
            let time_scale = remote
                .client
                .get_bench(pb::GetBenchRequest {})
                .await
                .map(|b| b.into_inner().time_scale)
                .ok()
                .filter(|t| *t > 0.0)
                .unwrap_or(1.0);
            let simulated = if time_scale == 1.0 {
                String::new()
            } else {
                format!(" (simulated; time scale {time_scale})")
            };
            println!("  {}", checkable_degree_text(run.set_points_c.len()));
            println!(
                "  at {} C ({}); estimated duration {}{simulated}",
                run.set_points_c
                    .iter()
                    .map(|t| format!("{t}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                run.order,
                crate::live::duration_text(run.estimated_duration_s / time_scale)
            );
        }
    }
    if !args.watch {
        return Ok(());
    }
    let mode = ViewMode::choose(args.json, false);
    let ended = follow(
        &mut remote,
        &run.id,
        mode,
        Answering::choose(args.yes, args.json),
    )
    .await?;
    if mode != ViewMode::Json {
        println!(
            "run {} is {}",
            ended.id,
            crate::names::state_name(ended.state)
        );
    }
    outcome(&ended)
}

/// The plan as the API takes it: a name or custom text as given, or a plan file's lines joined.
pub fn plan_argument(plan: &str) -> Result<String, CliError> {
    let path = Path::new(plan);
    if !path.is_file() {
        return Ok(plan.to_string());
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("--plan {plan}: cannot read ({e})")))?;
    let mountings: Vec<String> = text
        .lines()
        .map(|line| line.split('#').next().unwrap_or("").trim())
        .filter(|line| !line.is_empty())
        .map(|line| line.split_whitespace().collect::<String>())
        .collect();
    if mountings.is_empty() {
        return Err(CliError::Input(format!(
            "--plan {plan}: no mountings in the file (expected lines like `M1: 0, 45, 90`)"
        )));
    }
    Ok(mountings.join(";"))
}

/// What degree of temperature model `set_points` distinct set points can check: a model of
/// degree `d` needs `d + 2` set points to leave a degree of freedom that tests it.
pub fn checkable_degree_text(set_points: usize) -> String {
    match set_points {
        0 | 1 => format!(
            "{set_points} set point: no temperature model (it needs 2 set points, and 3 to be \
             checked)"
        ),
        2 => "2 set points: a degree-1 temperature model, unchecked (3 set points check degree \
              1, 4 check degree 2)"
            .to_string(),
        n => format!(
            "{n} set points: temperature models up to degree {} can be checked against the set \
             points' own uncertainties (degree d needs d + 2 set points)",
            (n - 2).min(3)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_file_lines_become_the_custom_plan_text() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.txt");
        std::fs::write(
            &path,
            "# my plan\nM1: 0, 90, 180, 270\n\nM2: 0, 90 # short\n",
        )
        .unwrap();
        assert_eq!(
            plan_argument(path.to_str().unwrap()).unwrap(),
            "M1:0,90,180,270;M2:0,90"
        );
        assert_eq!(plan_argument("standard").unwrap(), "standard");
        std::fs::write(&path, "# nothing\n").unwrap();
        assert!(matches!(
            plan_argument(path.to_str().unwrap()),
            Err(CliError::Input(m)) if m.contains("no mountings")
        ));
    }

    #[test]
    fn the_set_points_say_what_degree_they_can_check() {
        assert!(checkable_degree_text(3).contains("up to degree 1 can be checked"));
        assert!(checkable_degree_text(4).contains("up to degree 2"));
        assert!(checkable_degree_text(9).contains("up to degree 3"));
        assert!(checkable_degree_text(2).contains("unchecked"));
        assert!(checkable_degree_text(1).contains("no temperature model"));
    }
}
