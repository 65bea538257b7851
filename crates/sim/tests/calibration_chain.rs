//! The whole chain without the daemon: the simulated bench, the real drivers over its ptys, the
//! readings.csv format and the solver. A standard test (54 stops) taken stop by stop as the
//! daemon will take it, and the coefficients it gives against the sim's truth.

use trical_instruments::{
    AngleReadout, Dmm34401a, Dmm34401aOptions, NdReadout, NdReadoutOptions, NdStyle, PortSettings,
    Voltmeter,
};
use trical_sim::{Role, SimBench, SimConfig};
use trical_solver::gravity::{sphere_directions, worst_gravity_error_g};
use trical_solver::{solve, ClosedForm, LeastSquares, Reading, SolveOptions, TestPlan};

const SAMPLES: u32 = 5;

fn fast(settings: PortSettings) -> PortSettings {
    PortSettings {
        timeout_ms: 500,
        dsr_wait_ms: 20,
        ..settings
    }
}

fn mean_and_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn a_standard_test_through_the_real_drivers_recovers_the_sims_block() {
    let mut config = SimConfig::for_tests(0.0005);
    config.block.noise_v = 2e-6;
    let bench = SimBench::start(config).unwrap();
    let options = Dmm34401aOptions {
        samples: SAMPLES,
        nplc: 1.0,
        ..Default::default()
    };
    let mut dmms: Vec<Dmm34401a> = [Role::DmmX, Role::DmmY, Role::DmmZ]
        .iter()
        .map(|role| {
            let path = bench.port(*role).unwrap();
            Dmm34401a::open(&path, fast(Dmm34401a::default_settings()), options.clone()).unwrap()
        })
        .collect();
    let readout_path = bench.port(Role::Readout).unwrap();
    let mut readout = NdReadout::open(
        &readout_path,
        fast(NdReadout::default_settings(NdStyle::Nd28x)),
        NdReadoutOptions::default(),
    )
    .unwrap();

    let plan = TestPlan::standard();
    let mut readings = Vec::new();
    for stop in &plan.stops {
        bench.set_mounting(stop.mounting);
        bench.turn_head_to(stop.phi_deg).unwrap();
        let phi_read_deg = readout.read_deg().unwrap();
        let mut u_v = [0.0; 3];
        let mut std_v = [0.0; 3];
        for (c, dmm) in dmms.iter_mut().enumerate() {
            let samples = dmm.read_volts().unwrap();
            assert_eq!(samples.len(), SAMPLES as usize);
            (u_v[c], std_v[c]) = mean_and_std(&samples);
        }
        readings.push(Reading {
            mounting: stop.mounting,
            pass: stop.pass,
            position: stop.position,
            phi_set_deg: stop.phi_deg,
            phi_read_deg: Some(phi_read_deg),
            u_v,
            std_v: Some(std_v),
            n_samples: SAMPLES,
            temperature_c: Some(20.0),
            time_utc: None,
            settling: None,
        });
    }
    // Through the interchange format, as the journal will store it.
    let mut csv = Vec::new();
    trical_readings::write(&mut csv, &readings).unwrap();
    let parsed = trical_readings::parse(csv.as_slice()).unwrap().readings;
    assert_eq!(parsed, readings);

    let truth = bench.truth().coefficients;
    let directions = sphere_directions(500);
    for solution in [
        solve(&ClosedForm, &parsed, &SolveOptions::default()).unwrap(),
        solve(&LeastSquares, &parsed, &SolveOptions::default()).unwrap(),
    ] {
        let worst = worst_gravity_error_g(&truth, &solution.coefficients, &directions).unwrap();
        // 2e-6 V of noise per sample, 5 samples, 3 passes: a few microvolts, far below 3e-4 g.
        assert!(
            worst < 2e-5,
            "{}: worst |g_p - g| {worst:e}",
            solution.solver
        );
        let (got, want) = (solution.coefficients.to_array(), truth.to_array());
        for i in 0..12 {
            assert!(
                (got[i] - want[i]).abs() < 2e-5,
                "{} coefficient {i}: {} vs {}",
                solution.solver,
                got[i],
                want[i]
            );
        }
    }
}
