//! The error budget (the seed's "future work", method.md section 6): how the bench's errors
//! propagate into each coefficient and into the error of a measured acceleration, by
//! linearisation and by a seeded Monte Carlo over simulated stands, and the inverse question of
//! what bench errors meet a wanted accuracy.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::estimate::{Estimator, SolveError, SolverKind};
use crate::geometry::BenchErrors;
use crate::gravity::{sphere_directions, worst_acceleration_error_g, worst_gravity_error_g};
use crate::model::{Coefficients, COEFFICIENT_COUNT};
use crate::plan::TestPlan;
use crate::reading::Reading;
use crate::simulate::BenchErrorMagnitudes;

/// What an error budget is computed for.
#[derive(Debug, Clone)]
pub struct BudgetSpec {
    /// The test plan.
    pub plan: TestPlan,
    /// The estimator.
    pub solver: SolverKind,
    /// The bench's error magnitudes.
    pub magnitudes: BenchErrorMagnitudes,
    /// Whether the encoder's angles are recorded and used.
    pub encoder: bool,
    /// The block simulated.
    pub truth: Coefficients,
    /// The block's measuring range, units of g, for the acceleration error.
    pub range_g: f64,
    /// How many attitudes the "worst over all attitudes" figures use.
    pub directions: usize,
}

impl BudgetSpec {
    /// A budget of `plan` and `solver` on the seed's bench with a typical block.
    pub fn new(plan: TestPlan, solver: SolverKind) -> Self {
        BudgetSpec {
            plan,
            solver,
            magnitudes: BenchErrorMagnitudes::seed(),
            encoder: true,
            truth: crate::simulate::typical_block(),
            range_g: 10.0,
            directions: 300,
        }
    }

    /// The estimator, with the mounting-aware one's angle priors from the simulated bench: the
    /// budget's encoder reads the shaft exactly, and without it each angle is known to alpha4.
    pub fn estimator(&self) -> Box<dyn crate::Estimator + Send + Sync> {
        let tolerances = crate::tolerances::BenchTolerances {
            encoder_noise_arcsec: 0.0,
            encoder_resolution_arcsec: 0.0,
            angle_setting_arcsec: self.magnitudes.alpha4_arcsec,
            ..crate::tolerances::BenchTolerances::none()
        };
        self.solver.estimator_for(&tolerances)
    }
}

/// Median, 95th percentile and maximum of a sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Distribution {
    /// The median.
    pub median: f64,
    /// The 95th percentile.
    pub p95: f64,
    /// The largest value.
    pub max: f64,
}

impl Distribution {
    /// Summarises `values` (which it sorts).
    pub fn of(values: &mut [f64]) -> Self {
        values.sort_by(|a, b| a.total_cmp(b));
        let at = |q: f64| {
            if values.is_empty() {
                return f64::NAN;
            }
            let index = ((values.len() - 1) as f64 * q).round() as usize;
            values[index]
        };
        Distribution {
            median: at(0.5),
            p95: at(0.95),
            max: values.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// The Monte Carlo's findings.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloBudget {
    /// Trials run.
    pub trials: usize,
    /// Root-mean-square error of each coefficient over the trials.
    pub coefficient_rms_error: [f64; COEFFICIENT_COUNT],
    /// The worst `|g_p - g|` over all attitudes, units of g.
    pub worst_gravity_error_g: Distribution,
    /// The worst error of a measured acceleration up to the range, units of g.
    pub worst_acceleration_error_g: Distribution,
}

/// One stand's outcome in the Monte Carlo.
struct Trial {
    coefficient_error: [f64; COEFFICIENT_COUNT],
    worst_gravity_g: f64,
    worst_acceleration_g: f64,
}

fn run_trial(
    spec: &BudgetSpec,
    magnitudes: &BenchErrorMagnitudes,
    estimator: &dyn Estimator,
    directions: &[Vector3<f64>],
    seed: u64,
    index: u64,
) -> Result<Trial, SolveError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let mountings = spec.plan.mountings();
    let test = magnitudes.sample_test(spec.truth, &mountings, spec.encoder, &mut rng);
    let readings = test.readings(&spec.plan, &mut rng);
    let estimate = estimator.fit(&readings)?.coefficients;
    let truth = spec.truth.to_array();
    let est = estimate.to_array();
    Ok(Trial {
        coefficient_error: std::array::from_fn(|i| est[i] - truth[i]),
        worst_gravity_g: worst_gravity_error_g(&spec.truth, &estimate, directions)?,
        worst_acceleration_g: worst_acceleration_error_g(
            &spec.truth,
            &estimate,
            directions,
            spec.range_g,
        )?,
    })
}

/// Runs `trials` simulated stands of the given magnitudes on every core. Trial `i` uses its
/// own random stream of `seed`, so the result does not depend on the number of threads.
pub fn monte_carlo_with(
    spec: &BudgetSpec,
    magnitudes: &BenchErrorMagnitudes,
    trials: usize,
    seed: u64,
) -> Result<MonteCarloBudget, SolveError> {
    let directions = sphere_directions(spec.directions);
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(trials.max(1));
    let results: Vec<Result<Vec<Trial>, SolveError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let directions = &directions;
                scope.spawn(move || {
                    let estimator = spec.estimator();
                    (t..trials)
                        .step_by(threads)
                        .map(|i| {
                            run_trial(
                                spec,
                                magnitudes,
                                estimator.as_ref(),
                                directions,
                                seed,
                                i as u64,
                            )
                        })
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("trial thread panicked"))
            .collect()
    });
    let mut all = Vec::with_capacity(trials);
    for chunk in results {
        all.extend(chunk?);
    }
    let mut sum_sq = [0.0; COEFFICIENT_COUNT];
    for trial in &all {
        for (s, e) in sum_sq.iter_mut().zip(trial.coefficient_error) {
            *s += e * e;
        }
    }
    let n = all.len().max(1) as f64;
    let mut gravity: Vec<f64> = all.iter().map(|t| t.worst_gravity_g).collect();
    let mut acceleration: Vec<f64> = all.iter().map(|t| t.worst_acceleration_g).collect();
    Ok(MonteCarloBudget {
        trials: all.len(),
        coefficient_rms_error: sum_sq.map(|s| (s / n).sqrt()),
        worst_gravity_error_g: Distribution::of(&mut gravity),
        worst_acceleration_error_g: Distribution::of(&mut acceleration),
    })
}

/// [`monte_carlo_with`] at the spec's own magnitudes.
pub fn monte_carlo(
    spec: &BudgetSpec,
    trials: usize,
    seed: u64,
) -> Result<MonteCarloBudget, SolveError> {
    monte_carlo_with(spec, &spec.magnitudes, trials, seed)
}

/// A source of bench error, for the linearised budget and the inverse question.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ErrorSource {
    /// Shaft tilt.
    Alpha1,
    /// Zero of the angle.
    Alpha2,
    /// Bracket rotation.
    Alpha3,
    /// Angle setting.
    Alpha4,
    /// Voltmeter noise.
    Noise,
}

impl ErrorSource {
    /// Every source.
    pub const ALL: [ErrorSource; 5] = [
        ErrorSource::Alpha1,
        ErrorSource::Alpha2,
        ErrorSource::Alpha3,
        ErrorSource::Alpha4,
        ErrorSource::Noise,
    ];

    /// `alpha1` ... `noise`.
    pub fn name(self) -> &'static str {
        match self {
            ErrorSource::Alpha1 => "alpha1",
            ErrorSource::Alpha2 => "alpha2",
            ErrorSource::Alpha3 => "alpha3",
            ErrorSource::Alpha4 => "alpha4",
            ErrorSource::Noise => "noise",
        }
    }

    fn only(self, m: &BenchErrorMagnitudes, factor: f64) -> BenchErrorMagnitudes {
        let mut out = *m;
        match self {
            ErrorSource::Alpha1 => out.alpha1_arcsec *= factor,
            ErrorSource::Alpha2 => out.alpha2_arcsec *= factor,
            ErrorSource::Alpha3 => out.alpha3_arcsec *= factor,
            ErrorSource::Alpha4 => out.alpha4_arcsec *= factor,
            ErrorSource::Noise => out.noise_v *= factor,
        }
        out
    }
}

/// The linearised budget: each coefficient's standard deviation, in total and per source.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearisedBudget {
    /// Total standard deviation of each coefficient.
    pub coefficient_std: [f64; COEFFICIENT_COUNT],
    /// Each source's share (standard deviation of each coefficient from that source alone).
    pub per_source: Vec<(ErrorSource, [f64; COEFFICIENT_COUNT])>,
}

/// Applies a perturbation of size `h` to the stand's errors, the stops' angle offsets
/// (arc-seconds) or the stops' voltage offsets.
type ApplyPerturbation =
    Box<dyn Fn(&mut BenchErrors, &mut [f64], &mut [[f64; 3]], f64) + Send + Sync>;

/// One elementary perturbation of the test: its source, its one-sigma size, and how it changes
/// the simulated test.
struct Perturbation {
    source: ErrorSource,
    sigma: f64,
    apply: ApplyPerturbation,
}

/// Linearised propagation: central differences of the estimator's output with respect to each
/// elementary error (alpha1, alpha2, each bracket axis of each mounting, each stop's angle,
/// each stop's channel noise), combined with the one-sigma sizes implied by the magnitudes.
pub fn linearised(spec: &BudgetSpec) -> Result<LinearisedBudget, SolveError> {
    let m = &spec.magnitudes;
    let mountings = spec.plan.mountings();
    let stops = spec.plan.stops.len();
    let uniform_sigma = |bound: f64| bound / 3f64.sqrt();
    let mut perturbations: Vec<Perturbation> = vec![
        Perturbation {
            source: ErrorSource::Alpha1,
            sigma: uniform_sigma(m.alpha1_arcsec),
            apply: Box::new(|e, _, _, h| e.shaft_tilt_arcsec += h),
        },
        Perturbation {
            source: ErrorSource::Alpha2,
            sigma: uniform_sigma(m.alpha2_arcsec),
            apply: Box::new(|e, _, _, h| e.phi_zero_arcsec += h),
        },
    ];
    for &mounting in &mountings {
        for axis in 0..3 {
            perturbations.push(Perturbation {
                source: ErrorSource::Alpha3,
                sigma: uniform_sigma(m.alpha3_arcsec),
                apply: Box::new(move |e, _, _, h| {
                    e.bracket_arcsec.entry(mounting).or_insert([0.0; 3])[axis] += h
                }),
            });
        }
    }
    for stop in 0..stops {
        perturbations.push(Perturbation {
            source: ErrorSource::Alpha4,
            sigma: m.alpha4_arcsec / 3.0,
            apply: Box::new(move |_, angles, _, h| angles[stop] += h),
        });
        for channel in 0..3 {
            perturbations.push(Perturbation {
                source: ErrorSource::Noise,
                sigma: m.noise_v,
                apply: Box::new(move |_, _, volts, h| volts[stop][channel] += h),
            });
        }
    }
    let estimator = spec.estimator();
    let evaluate = |p: &Perturbation, h: f64| -> Result<[f64; COEFFICIENT_COUNT], SolveError> {
        let mut errors = BenchErrors::default();
        let mut angles = vec![0.0; stops];
        let mut volts = vec![[0.0; 3]; stops];
        (p.apply)(&mut errors, &mut angles, &mut volts, h);
        let readings = perturbed_readings(spec, &errors, &angles, &volts);
        Ok(estimator.fit(&readings)?.coefficients.to_array())
    };
    let mut per_source_var = vec![[0.0; COEFFICIENT_COUNT]; ErrorSource::ALL.len()];
    for p in &perturbations {
        if p.sigma == 0.0 {
            continue;
        }
        // Steps small against the errors yet far above rounding: 1" or 1 uV.
        let h = if p.source == ErrorSource::Noise {
            1e-6
        } else {
            1.0
        };
        let plus = evaluate(p, h)?;
        let minus = evaluate(p, -h)?;
        let slot = ErrorSource::ALL
            .iter()
            .position(|s| *s == p.source)
            .expect("listed");
        for i in 0..COEFFICIENT_COUNT {
            let derivative = (plus[i] - minus[i]) / (2.0 * h);
            per_source_var[slot][i] += (derivative * p.sigma).powi(2);
        }
    }
    let mut total = [0.0; COEFFICIENT_COUNT];
    for var in &per_source_var {
        for i in 0..COEFFICIENT_COUNT {
            total[i] += var[i];
        }
    }
    Ok(LinearisedBudget {
        coefficient_std: total.map(f64::sqrt),
        per_source: ErrorSource::ALL
            .iter()
            .zip(per_source_var)
            .map(|(s, v)| (*s, v.map(f64::sqrt)))
            .collect(),
    })
}

/// Readings of the spec's block with the given errors, angle offsets (arc-seconds) and voltage
/// offsets per stop, without noise.
fn perturbed_readings(
    spec: &BudgetSpec,
    errors: &BenchErrors,
    angle_offsets_arcsec: &[f64],
    volt_offsets: &[[f64; 3]],
) -> Vec<Reading> {
    spec.plan
        .stops
        .iter()
        .enumerate()
        .map(|(k, stop)| {
            let shaft_deg = stop.phi_deg + angle_offsets_arcsec[k] / 3600.0;
            let v = spec
                .truth
                .voltages(&errors.specific_force(stop.mounting, shaft_deg));
            Reading {
                mounting: stop.mounting,
                pass: stop.pass,
                position: stop.position,
                phi_set_deg: stop.phi_deg,
                phi_read_deg: spec.encoder.then_some(shaft_deg),
                u_v: [0, 1, 2].map(|c| v[c] + volt_offsets[k][c]),
                std_v: None,
                n_samples: 1,
                temperature_c: None,
                time_utc: None,
                settling: None,
            }
        })
        .collect()
}

/// The answer to "what bench errors keep the 95th percentile of the worst `|g_p - g|` under a
/// target": a factor on the given magnitudes, for all of them together and for each alone (the
/// others held at their given size). `None` when even zero of that source misses the target.
#[derive(Debug, Clone, PartialEq)]
pub struct InverseBudget {
    /// The target, units of g.
    pub target_g: f64,
    /// The largest common factor on every magnitude.
    pub all_together: Option<f64>,
    /// The largest factor on each source alone.
    pub per_source: Vec<(ErrorSource, Option<f64>)>,
}

/// Largest factor considered by the inverse search.
const MAX_FACTOR: f64 = 1024.0;

/// Solves the inverse question by bisection on a log scale, with `trials` Monte Carlo trials per
/// evaluation and the same random streams for every factor (so the criterion is smooth in it).
pub fn inverse(
    spec: &BudgetSpec,
    target_g: f64,
    trials: usize,
    seed: u64,
) -> Result<InverseBudget, SolveError> {
    let search = |at: &dyn Fn(f64) -> BenchErrorMagnitudes| -> Result<Option<f64>, SolveError> {
        let p95 = |factor: f64| -> Result<f64, SolveError> {
            Ok(monte_carlo_with(spec, &at(factor), trials, seed)?
                .worst_gravity_error_g
                .p95)
        };
        if p95(0.0)? > target_g {
            return Ok(None);
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        while p95(hi)? <= target_g {
            lo = hi;
            hi *= 4.0;
            if hi > MAX_FACTOR {
                return Ok(Some(MAX_FACTOR));
            }
        }
        for _ in 0..10 {
            let mid = if lo == 0.0 {
                hi / 4.0
            } else {
                (lo * hi).sqrt()
            };
            if p95(mid)? <= target_g {
                lo = mid;
            } else {
                hi = mid;
            }
            if lo > 0.0 && hi / lo < 1.02 {
                break;
            }
        }
        Ok(Some(lo))
    };
    let all_together = search(&|f| spec.magnitudes.scaled(f))?;
    let mut per_source = Vec::new();
    for source in ErrorSource::ALL {
        per_source.push((source, search(&|f| source.only(&spec.magnitudes, f))?));
    }
    Ok(InverseBudget {
        target_g,
        all_together,
        per_source,
    })
}
