//! Many `READ?`s of the M1 positions average to model 1 of the truth within 4 sigma.

mod common;

use common::{readings, remote, Client};
use nalgebra::Vector3;
use trical_sim::{MagnitudesConfig, Role, SimBench, SimConfig};

#[test]
fn m1_position_readings_average_to_model_1() {
    let mut config = SimConfig::for_tests(0.001);
    config.seed = 11;
    config.block.noise_v = 5e-5;
    config.bench.magnitudes = Some(MagnitudesConfig::default());
    config.bench.angle_setting_sigma_arcsec = 3.3;
    let bench = SimBench::start(config).unwrap();
    let samples = 60;
    let mut meters: Vec<Client> = [Role::DmmX, Role::DmmY, Role::DmmZ]
        .iter()
        .map(|role| {
            let mut dmm = Client::open(&bench.port(*role).unwrap());
            remote(&mut dmm);
            dmm.command(&format!("CONF:VOLT:DC 10,MAX;:SAMP:COUN {samples}"));
            dmm
        })
        .collect();
    for position in 1..=8 {
        bench.turn_head_to(f64::from(position - 1) * 45.0).unwrap();
        let truth = bench.truth();
        let force = Vector3::from(truth.specific_force_g);
        let model_1 = truth.coefficients.voltages(&force);
        for (channel, dmm) in meters.iter_mut().enumerate() {
            let values = readings(&dmm.query("READ?"));
            assert_eq!(values.len(), samples);
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let sigma_of_mean = truth.noise_v / (samples as f64).sqrt();
            assert!(
                (mean - model_1[channel]).abs() < 4.0 * sigma_of_mean,
                "position {position} channel {channel}: mean {mean}, model 1 {}",
                model_1[channel]
            );
        }
    }
}
