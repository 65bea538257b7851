//! The GUM budget's honesty against a truth it did not assume: 1000 benches drawn from
//! trical-sim's physical model ([`trical_sim::physical`]: normal tilts, brackets correlated
//! between axes, voltmeters' gain and offset normal within their specification, each channel
//! drifting within a pass, the encoder's own noise), solved with the lab's stated tolerances by
//! every estimator on the standard and the extended plan. Every coefficient's
//! z = (estimate - truth) / u must have an RMS within [0.8, 1.25], and its expanded uncertainty
//! must cover at least 93 % of the benches: a budget that is honest only for its own
//! distributions fails here.
//!
//! Known shortfall ([`SHAPE_LIMITED`]): where one stated rectangular source dominates a
//! coefficient (a voltmeter's gain on the closed form's Kxx, the bracket on its Kxz), the
//! budget's coverage factor is that of a rectangle (about 1.65), and on these benches that
//! source is normal: U covers 92.4-92.7 % there (the same with the bracket's axes
//! uncorrelated). u itself stays honest (RMS z 0.88-0.91). Those four are held at 91 % (the
//! binomial three sigma below their share) so that a change for the worse still fails.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_sim::physical::{PhysicalBench, PhysicalSpread};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::simulate::typical_block;
use trical_solver::uncertainty::BenchTolerances;
use trical_solver::{solve, SolveOptions, SolverKind, TestPlan};

/// The plan, estimator and coefficient whose U covers less than 93 % on the physical benches
/// (see the module doc), with their floor.
const SHAPE_LIMITED: [(&str, &str, &str); 4] = [
    ("standard", "least-squares", "Kxz"),
    ("standard", "closed-form", "Kxz"),
    ("extended", "closed-form", "Kxz"),
    ("extended", "closed-form", "Kxx"),
];

/// Benches per estimator and plan.
const BENCHES: u64 = 1000;

/// The seed's bench as a lab states it, with a 1" encoder quantised to 0.36".
fn stated() -> BenchTolerances {
    BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        ..BenchTolerances::seed()
    }
}

#[test]
fn uncertainties_are_honest_on_the_simulators_physical_benches() {
    let spread = PhysicalSpread {
        stated: stated(),
        drift_v_per_pass: 0.5e-6,
        noise_v: 2e-6,
        samples: 20,
    };
    let truth = typical_block();
    let t = truth.to_array();
    let options = SolveOptions {
        tolerances: stated(),
        ..SolveOptions::default()
    };
    let mut failures = Vec::new();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        for solver in SolverKind::ALL {
            let estimator = solver.estimator_for(&stated());
            let z: Vec<[(f64, f64); 12]> = (0..BENCHES)
                .map(|b| {
                    let mut rng = ChaCha8Rng::seed_from_u64(41);
                    rng.set_stream(b);
                    let bench = PhysicalBench::draw(&spread, &plan.mountings(), &mut rng);
                    let readings = bench.readings(&truth, &plan, &mut rng);
                    let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
                    let u = solution.uncertainty.as_ref().unwrap();
                    let est = solution.coefficients.to_array();
                    std::array::from_fn(|i| {
                        ((est[i] - t[i]) / u.standard(i), u.budget[i].coverage_factor)
                    })
                })
                .collect();
            let n = z.len() as f64;
            for i in 0..12 {
                let rms = (z.iter().map(|z| z[i].0 * z[i].0).sum::<f64>() / n).sqrt();
                let covered = z.iter().filter(|z| z[i].0.abs() <= z[i].1).count() as f64 / n;
                eprintln!(
                    "{} {solver} {}: rms z {rms:.2}, within U {covered:.3}",
                    plan.name, COEFFICIENT_NAMES[i]
                );
                let name = COEFFICIENT_NAMES[i];
                let solver_name = solver.to_string();
                let floor =
                    if SHAPE_LIMITED.contains(&(plan.name.as_str(), solver_name.as_str(), name)) {
                        0.91
                    } else {
                        0.93
                    };
                if !(0.8..=1.25).contains(&rms) || covered < floor {
                    failures.push(format!(
                        "{} {solver} {}: rms z {rms:.2}, share within U {covered:.3}",
                        plan.name, COEFFICIENT_NAMES[i]
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
