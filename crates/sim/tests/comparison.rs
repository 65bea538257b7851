//! Two benches, one block (issue 39): pairs of benches drawn from trical-sim's physical model
//! (each its own stand, meters, drift and noise; [`trical_sim::physical`]), the same true block
//! calibrated on both with the lab's honest statement, compared by each coefficient's En number
//! (`trical_solver::comparison::en_number`, each result's own U and k; the benches share no
//! source). Honest U: |En| < 1 for at least 95 % of the coefficients (95.45 % expected for
//! two independent results with k = 2 coverage). A bench whose voltmeters read 50 ppm high
//! while its budget does not know it: |En| > 1 on the scale factors Kxx, Kyy, Kzz in most
//! pairs. The truth is the simulator's; the comparison never sees it.
//!
//! The lab here reads its block with 3458A-class meters (8 ppm of reading, 1 year, 10 V),
//! stated as two-sigma bounds of normals, as the physical bench draws them: with the 34401A's
//! 35 ppm a 50 ppm gain error is within the two results' combined U and no comparison could
//! see it (measured with these 40 pairs: Kxx's |En| > 1 in 20, mean En -1.02; honest pairs
//! 97.1 % within). Measured here: honest pairs 96.7 % within (464 of 480, RMS En 0.43-0.58
//! against the 0.5 of two independent k = 2 results); 50 ppm high, every pair's Kxx, Kyy and
//! Kzz beyond (mean En -4.2 to -4.5), the cross terms 97.5 % within.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trical_sim::physical::{PhysicalBench, PhysicalSpread};
use trical_solver::comparison::{en_number, ComparedValue};
use trical_solver::model::COEFFICIENT_NAMES;
use trical_solver::simulate::typical_block;
use trical_solver::tolerances::VoltmeterAccuracy;
use trical_solver::uncertainty::{BenchTolerances, BoundDistribution};
use trical_solver::{solve, SolveOptions, SolverKind, TestPlan};

/// Pairs of benches.
const PAIRS: u64 = 40;

/// The lab's statement: the seed's stand, a 1" encoder read to 0.36", 3458A-class meters;
/// every bound two sigma of a normal.
fn stated() -> BenchTolerances {
    let two_sigma = BoundDistribution::NormalK(2.0);
    let meter = VoltmeterAccuracy {
        reading_ppm: 8.0,
        range_ppm: 0.3,
        range_v: 10.0,
        distribution: two_sigma,
    };
    BenchTolerances {
        encoder_noise_arcsec: 1.0,
        encoder_resolution_arcsec: 0.36,
        shaft_tilt_distribution: two_sigma,
        phi_zero_distribution: two_sigma,
        bracket_distribution: two_sigma,
        voltmeters: [meter; 3],
        ..BenchTolerances::seed()
    }
}

/// Each pair's 12 En numbers, bench B's meters `gain_error` off (its budget unaware).
fn en_numbers(gain_error: f64) -> Vec<[f64; 12]> {
    let spread = PhysicalSpread {
        stated: stated(),
        bracket_correlation: trical_sim::physical::BRACKET_AXIS_CORRELATION,
        drift_v_per_pass: 0.5e-6,
        noise_v: 2e-6,
        samples: 20,
    };
    let plan = TestPlan::standard();
    let truth = typical_block();
    let options = SolveOptions {
        tolerances: stated(),
        ..SolveOptions::default()
    };
    let estimator = SolverKind::LeastSquares.estimator_for(&stated());
    let calibrate = |seed: u64, stream: u64, gain_error: f64| -> Vec<ComparedValue> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let mut bench = PhysicalBench::draw(&spread, &plan.mountings(), &mut rng);
        for g in &mut bench.gain {
            *g += gain_error;
        }
        let readings = bench.readings(&truth, &plan, &mut rng);
        let solution = solve(estimator.as_ref(), &readings, &options).unwrap();
        let u = solution.uncertainty.unwrap();
        let values = solution.coefficients.to_array();
        (0..12)
            .map(|i| {
                ComparedValue::new(
                    values[i],
                    u.budget[i].expanded_uncertainty,
                    u.budget[i].coverage_factor,
                )
            })
            .collect()
    };
    (0..PAIRS)
        .map(|pair| {
            let a = calibrate(39, 2 * pair, 0.0);
            let b = calibrate(39, 2 * pair + 1, gain_error);
            std::array::from_fn(|i| en_number(&a[i], &b[i]).en)
        })
        .collect()
}

#[test]
fn honest_results_agree_and_an_unknown_gain_error_shows_on_the_scale_factors() {
    let honest = en_numbers(0.0);
    let all = honest.len() * 12;
    let within = honest.iter().flatten().filter(|en| en.abs() < 1.0).count();
    let share = within as f64 / all as f64;
    for (i, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let rms = (honest.iter().map(|e| e[i] * e[i]).sum::<f64>() / honest.len() as f64).sqrt();
        eprintln!("honest pairs: {name} RMS En {rms:.2}");
    }
    eprintln!(
        "honest pairs: |En| < 1 for {within} of {all} ({:.1} %)",
        100.0 * share
    );
    assert!(share >= 0.95, "|En| < 1 for only {:.1} %", 100.0 * share);

    let off = en_numbers(50e-6);
    for (i, name) in [(3, "Kxx"), (7, "Kyy"), (11, "Kzz")] {
        let signals = off.iter().filter(|e| e[i].abs() > 1.0).count();
        let mean = off.iter().map(|e| e[i]).sum::<f64>() / off.len() as f64;
        eprintln!(
            "bench B's meters 50 ppm high: {name} |En| > 1 in {signals} of {} pairs (mean En {mean:+.2})",
            off.len()
        );
        assert!(
            2 * signals > off.len(),
            "{name}: |En| > 1 in only {signals} of {} pairs",
            off.len()
        );
    }
    // The cross terms (a thousandth of a scale factor) do not see a 50 ppm gain error; the
    // offsets do, in proportion to their size (a gain error scales every output).
    let cross = off
        .iter()
        .flat_map(|e| [4, 5, 6, 8, 9, 10].map(|i| e[i]))
        .filter(|en| en.abs() < 1.0)
        .count();
    eprintln!(
        "bench B's meters 50 ppm high: the cross terms' |En| < 1 in {cross} of {}",
        off.len() * 6
    );
    assert!(
        cross as f64 >= 0.95 * (off.len() * 6) as f64,
        "the cross terms: {cross} of {} within",
        off.len() * 6
    );
    for (i, name) in [(0, "U0x"), (1, "U0y"), (2, "U0z")] {
        let signals = off.iter().filter(|e| e[i].abs() > 1.0).count();
        eprintln!(
            "bench B's meters 50 ppm high: {name} |En| > 1 in {signals} of {} pairs",
            off.len()
        );
    }
}
