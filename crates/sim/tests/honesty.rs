//! The GUM budget's honesty against a truth it did not assume: 1000 benches drawn from
//! trical-sim's physical model ([`trical_sim::physical`]: normal tilts, brackets correlated
//! between axes, voltmeters' gain and offset normal within their specification, each channel
//! drifting within a pass, the encoder's own noise), solved with the lab's stated tolerances by
//! every estimator on the standard and the extended plan. Every coefficient's
//! z = (estimate - truth) / u must have an RMS within [0.8, 1.25], and its expanded uncertainty
//! must cover 93-97 % of the benches (95.45 % within binomial three sigma): a budget that is
//! honest only for its own forward model and its own distributions fails here.
//!
//! The lab states what it knows of this bench: each bound is two sigma of a normal
//! ([`BoundDistribution::NormalK`]), which is what the physical bench draws. It does not state
//! the bracket's correlation between axes nor the drift, and the budget does not model them.
//! Measured: RMS z 0.96-1.05, U covering 93.8-96.7 %.
//!
//! Stated as bare rectangular bounds instead (the default), the same benches give RMS z
//! 0.83-0.91 and U covering 92.4-92.7 % for the coefficients one bound dominates (the closed
//! form's Kxz from the bracket, its extended Kxx from a voltmeter's gain): the budget's `k` is
//! then a rectangle's (about 1.65) while each error lies beyond its stated bound on 4.6 % of
//! these benches, and elsewhere the overstated u makes U cover over 97 %. That is a lab stating
//! its bench wrongly, not the budget, and the band catches it
//! (`normal_bounds_stated_as_rectangular_fail_the_honesty_band`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_sim::physical::{PhysicalBench, PhysicalSpread};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::simulate::typical_block;
use trical_solver::uncertainty::{BenchTolerances, BoundDistribution};
use trical_solver::{solve, SolveOptions, SolverKind, TestPlan};

/// Benches per estimator and plan.
const BENCHES: u64 = 1000;

/// The seed's bench as a lab states it, with a 1" encoder quantised to 0.36", each bound two
/// sigma of a normal (as the physical bench draws it).
fn stated() -> BenchTolerances {
    let two_sigma = BoundDistribution::NormalK(2.0);
    let mut t = BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        shaft_tilt_distribution: two_sigma,
        phi_zero_distribution: two_sigma,
        bracket_distribution: two_sigma,
        ..BenchTolerances::seed()
    };
    for m in &mut t.voltmeters {
        m.distribution = two_sigma;
    }
    t
}

/// The coefficients outside the honesty bands (RMS z within [0.8, 1.25], U covering
/// 93-97 %) on [`BENCHES`] physical benches drawn with two-sigma bounds, solved by `solver` on
/// `plan` with the lab's `stated` tolerances; each named with its plan, estimator and figures.
fn band_failures(plan: &TestPlan, solver: SolverKind, stated: &BenchTolerances) -> Vec<String> {
    band_failures_on(&usual_spread(), BENCHES, plan, solver, stated)
}

/// The physical benches of the honesty run: brackets correlated 0.5 between their axes, a
/// drift of 0.5 uV a pass, 2 uV of noise.
fn usual_spread() -> PhysicalSpread {
    PhysicalSpread {
        stated: self::stated(),
        drift_v_per_pass: 0.5e-6,
        bracket_correlation: trical_sim::physical::BRACKET_AXIS_CORRELATION,
        noise_v: 2e-6,
        samples: 20,
    }
}

/// [`band_failures`] on `benches` benches drawn from `spread`.
fn band_failures_on(
    spread: &PhysicalSpread,
    benches: u64,
    plan: &TestPlan,
    solver: SolverKind,
    stated: &BenchTolerances,
) -> Vec<String> {
    let truth = typical_block();
    let t = truth.to_array();
    let options = SolveOptions {
        tolerances: *stated,
        ..SolveOptions::default()
    };
    let estimator = solver.estimator_for(stated);
    let z: Vec<[(f64, f64); 12]> = (0..benches)
        .map(|b| {
            let mut rng = ChaCha8Rng::seed_from_u64(41);
            rng.set_stream(b);
            let bench = PhysicalBench::draw(spread, &plan.mountings(), &mut rng);
            let readings = bench.readings(&truth, plan, &mut rng);
            let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
            let u = solution.uncertainty.as_ref().unwrap();
            let est = solution.coefficients.to_array();
            std::array::from_fn(|i| ((est[i] - t[i]) / u.standard(i), u.budget[i].coverage_factor))
        })
        .collect();
    let n = z.len() as f64;
    let mut failures = Vec::new();
    for i in 0..12 {
        let rms = (z.iter().map(|z| z[i].0 * z[i].0).sum::<f64>() / n).sqrt();
        let covered = z.iter().filter(|z| z[i].0.abs() <= z[i].1).count() as f64 / n;
        let line = format!(
            "{} {solver} {}: rms z {rms:.2}, share within U {covered:.3}",
            plan.name, COEFFICIENT_NAMES[i]
        );
        eprintln!("{line}");
        if !(0.8..=1.25).contains(&rms) || !(0.93..=0.97).contains(&covered) {
            failures.push(line);
        }
    }
    failures
}

#[test]
fn uncertainties_are_honest_on_the_simulators_physical_benches() {
    let mut failures = Vec::new();
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        for solver in SolverKind::ALL {
            failures.extend(band_failures(&plan, solver, &stated()));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The band catches a wrong shape: the same benches, their two-sigma bounds stated as bare
/// rectangular ones (u 15 % too large, `k` a rectangle's), leave it on several coefficients
/// (measured with least squares on the standard plan: U covers 97.2 % of Kyx and 97.5 % of
/// Kzx, where the overstated u dominates, and 92.4 % of Kxz; RMS z 0.83-0.91).
#[test]
fn normal_bounds_stated_as_rectangular_fail_the_honesty_band() {
    let rectangular = BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        ..BenchTolerances::seed()
    };
    let failures = band_failures(
        &TestPlan::standard(),
        SolverKind::LeastSquares,
        &rectangular,
    );
    assert!(failures.len() >= 2, "{failures:#?}");
}

/// What the budget does not model, made large. A drift within each pass: the budget's type A
/// part comes from the residuals, which a drift inflates, so the band holds at 10 uV a pass
/// (five times the 2 uV noise, twenty times the honesty run's 0.5 uV; measured: U0y's U covers
/// 93.9 %, the closest), it is at its edge at 20 uV (U0y 92.8 %), and at 50 uV the offsets and
/// Kxx leave it (RMS z 1.29-1.42, U covering 84-89 %): the band does see a drift that
/// matters. The brackets' correlation between their axes is not seen even at 0.9
/// (measured: all 12 coefficients within the band): each coefficient's bracket error comes
/// through its own axes, and the correlation changes only how coefficients co-vary, which the
/// per-coefficient band does not look at; the README says so rather than calling it
/// negligible.
#[test]
fn a_drift_of_25_times_the_noise_leaves_the_band_and_the_brackets_correlation_is_not_seen() {
    let plan = TestPlan::standard();
    let run = |spread: PhysicalSpread| {
        band_failures_on(&spread, 1000, &plan, SolverKind::LeastSquares, &stated())
    };
    let large = run(PhysicalSpread {
        drift_v_per_pass: 50e-6,
        ..usual_spread()
    });
    assert!(
        large.len() >= 2,
        "a drift of 50 uV a pass: the band does not see it: {large:#?}"
    );
    let absorbed = run(PhysicalSpread {
        drift_v_per_pass: 10e-6,
        ..usual_spread()
    });
    assert!(
        absorbed.is_empty(),
        "a drift of 10 uV a pass (the README: absorbed by the type A part) leaves the band: {absorbed:#?}"
    );
    let correlated = run(PhysicalSpread {
        bracket_correlation: 0.9,
        ..usual_spread()
    });
    assert!(
        correlated.is_empty(),
        "brackets correlated 0.9 now leave the band ({correlated:#?}): the README's statement that \
         the band does not see the correlation is out of date"
    );
}
