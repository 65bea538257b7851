//! `trical budget`: how a bench's errors propagate into the coefficients and the gravity check,
//! for a plan and an estimator (linearised and by Monte Carlo), and optionally the largest bench
//! errors that meet a target.

use serde_json::json;
use trical_solver::budget::{inverse, linearised, monte_carlo, BudgetSpec, Distribution};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::simulate::BenchErrorMagnitudes;
use trical_solver::{SolverKind, TestPlan};

use crate::exit::CliError;

/// Arguments of `trical budget`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The test plan: standard (M1+M2) or extended (M1+M2+M3).
    #[arg(long, default_value = "standard", value_parser = ["standard", "extended"])]
    pub plan: String,
    /// The estimator (default: closed-form for standard, mounting-aware for extended).
    #[arg(long, value_parser = ["closed-form", "least-squares", "mounting-aware"])]
    pub solver: Option<String>,
    /// alpha1: bound of the shaft's tilt (uniform), arc-seconds.
    #[arg(long, default_value_t = 5.0)]
    pub alpha1: f64,
    /// alpha2: bound of the zero of the angle (uniform), arc-seconds.
    #[arg(long, default_value_t = 5.0)]
    pub alpha2: f64,
    /// alpha3: bound of the bracket's rotation per axis per mounting (uniform), arc-seconds.
    #[arg(long, default_value_t = 90.0)]
    pub alpha3: f64,
    /// alpha4: three-sigma error of setting each angle, arc-seconds.
    #[arg(long, default_value_t = 10.0)]
    pub alpha4: f64,
    /// One-sigma noise of an averaged reading, volts.
    #[arg(long, default_value_t = 2e-6)]
    pub noise_v: f64,
    /// Monte Carlo trials.
    #[arg(long, default_value_t = 2000)]
    pub trials: usize,
    /// Seed of the Monte Carlo (same seed, same numbers).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The block's range for the acceleration error, g.
    #[arg(long, default_value_t = 10.0)]
    pub range_g: f64,
    /// Without an encoder: the solver uses the set angles, so alpha4 is an error.
    #[arg(long)]
    pub no_encoder: bool,
    /// Also find the largest bench errors that keep the 95th percentile of the worst
    /// |g_p - g| under this many g.
    #[arg(long)]
    pub target_g: Option<f64>,
    /// Monte Carlo trials per evaluation of the inverse search.
    #[arg(long, default_value_t = 200)]
    pub inverse_trials: usize,
    /// Print exactly one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    fn spec(&self) -> Result<BudgetSpec, CliError> {
        let magnitudes = BenchErrorMagnitudes {
            alpha1_arcsec: self.alpha1,
            alpha2_arcsec: self.alpha2,
            alpha3_arcsec: self.alpha3,
            alpha4_arcsec: self.alpha4,
            noise_v: self.noise_v,
        };
        for (name, value) in [
            ("--alpha1", self.alpha1),
            ("--alpha2", self.alpha2),
            ("--alpha3", self.alpha3),
            ("--alpha4", self.alpha4),
            ("--noise-v", self.noise_v),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(CliError::Input(format!(
                    "{name} must be a finite number >= 0, not {value}"
                )));
            }
        }
        if self.trials == 0 {
            return Err(CliError::Input("--trials must be at least 1".to_string()));
        }
        let plan = TestPlan::named(&self.plan).map_err(|e| CliError::Input(e.to_string()))?;
        let solver = match &self.solver {
            Some(s) => s.parse().map_err(CliError::Input)?,
            None if self.plan == "extended" => SolverKind::MountingAware,
            None => SolverKind::ClosedForm,
        };
        let mut spec = BudgetSpec::new(plan, solver);
        spec.magnitudes = magnitudes;
        spec.encoder = !self.no_encoder;
        spec.range_g = self.range_g;
        Ok(spec)
    }
}

fn dist_json(d: &Distribution) -> serde_json::Value {
    json!({"median": d.median, "p95": d.p95, "max": d.max})
}

/// Runs `trical budget`.
pub fn run(args: Args) -> Result<(), CliError> {
    let spec = args.spec()?;
    let solve_error = |e: trical_solver::SolveError| CliError::Solve(e.to_string());
    let lin = linearised(&spec).map_err(solve_error)?;
    let mc = monte_carlo(&spec, args.trials, args.seed).map_err(solve_error)?;
    let inv = match args.target_g {
        Some(target) if target.is_nan() || target <= 0.0 => {
            return Err(CliError::Input(format!(
                "--target-g must be positive, not {target}"
            )))
        }
        Some(target) => Some(
            inverse(&spec, target, args.inverse_trials.max(1), args.seed).map_err(solve_error)?,
        ),
        None => None,
    };
    if args.json {
        let per_coefficient = |values: &[f64; 12]| -> serde_json::Value {
            COEFFICIENT_NAMES
                .iter()
                .zip(values)
                .map(|(n, v)| (n.to_string(), json!(v)))
                .collect()
        };
        let value = json!({
            "plan": spec.plan.name,
            "solver": spec.solver.name(),
            "encoder": spec.encoder,
            "magnitudes": {"alpha1_arcsec": args.alpha1, "alpha2_arcsec": args.alpha2, "alpha3_arcsec": args.alpha3,
                           "alpha4_arcsec": args.alpha4, "noise_v": args.noise_v},
            "linearised_std": per_coefficient(&lin.coefficient_std),
            "linearised_std_per_source": lin.per_source.iter().map(|(s, v)| (s.name().to_string(), per_coefficient(v))).collect::<serde_json::Map<_, _>>(),
            "monte_carlo": {
                "trials": mc.trials,
                "seed": args.seed,
                "coefficient_rms_error": per_coefficient(&mc.coefficient_rms_error),
                "worst_gravity_error_g": dist_json(&mc.worst_gravity_error_g),
                "worst_acceleration_error_g": dist_json(&mc.worst_acceleration_error_g),
                "range_g": spec.range_g,
            },
            "inverse": inv.as_ref().map(|i| json!({
                "target_g": i.target_g,
                "all_together_factor": i.all_together,
                "per_source_factor": i.per_source.iter().map(|(s, f)| (s.name().to_string(), json!(f))).collect::<serde_json::Map<_, _>>(),
            })),
        });
        println!("{value}");
        return Ok(());
    }
    println!(
        "trical budget: {} plan, {} solver, {} encoder",
        spec.plan.name,
        spec.solver,
        if spec.encoder { "with" } else { "without" }
    );
    println!(
        "bench: alpha1 {}\" alpha2 {}\" alpha3 {}\" (uniform bounds), alpha4 {}\" (3 sigma), noise {:e} V (1 sigma)\n",
        args.alpha1, args.alpha2, args.alpha3, args.alpha4, args.noise_v
    );
    println!("  coefficient   linearised std   MC rms error   largest source");
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let largest = lin
            .per_source
            .iter()
            .max_by(|a, b| a.1[i].total_cmp(&b.1[i]))
            .map(|(s, _)| s.name())
            .unwrap_or("-");
        println!(
            "  {name:<12}  {:>14.3e}   {:>12.3e}   {largest}",
            lin.coefficient_std[i], mc.coefficient_rms_error[i]
        );
    }
    let g = &mc.worst_gravity_error_g;
    let a = &mc.worst_acceleration_error_g;
    println!("\nMonte Carlo, {} trials (seed {}):", mc.trials, args.seed);
    println!(
        "  worst |g_p - g| over all attitudes:   median {:.3e} g, 95% {:.3e} g, max {:.3e} g",
        g.median, g.p95, g.max
    );
    println!(
        "  worst acceleration error up to {} g:  median {:.3e} g, 95% {:.3e} g, max {:.3e} g",
        spec.range_g, a.median, a.p95, a.max
    );
    if let Some(inv) = inv {
        println!(
            "\nLargest bench errors keeping the 95th percentile under {:e} g ({} trials each):",
            inv.target_g, args.inverse_trials
        );
        let describe = |f: Option<f64>| match f {
            Some(f) => format!("{f:.3} x the given size"),
            None => "not reachable: the other errors alone miss the target".to_string(),
        };
        println!("  all together: {}", describe(inv.all_together));
        for (source, factor) in &inv.per_source {
            println!("  {} alone:  {}", source.name(), describe(*factor));
        }
    }
    Ok(())
}
