//! The true block and the specific force it feels: model 1 of the solver's coefficients plus
//! the simulator's extras (temperature, bias drift, second-order terms, white noise), and the
//! attitudes the block can have on the stand (a mounting, or the gravity check's tilted attitude).
//!
//! The geometry is the simulator's own, written from method.md's description of the stand
//! (see [`specific_force`]): the lab, the tilted shaft, the platform turned about it, the block
//! in its mounting and its bracket error, each a rotation (quaternions), and gravity's reaction
//! read in block axes. It uses nothing of `trical_solver::geometry` but the `BenchErrors` it
//! is given, so a sign or frame error in the solver cannot hide in the simulator's truth
//! (`crates/sim/tests/geometry.rs` compares the two on random attitudes).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use trical_solver::units::arcsec_to_rad;
use trical_solver::{BenchErrors, Coefficients, Mounting};

use crate::config::BlockConfig;

/// Simulated seconds in one hour (the unit of the bias drift).
const SECONDS_PER_HOUR: f64 = 3600.0;

/// How the block sits on the platform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Attitude {
    /// One of the method's mountings, with that mounting's bracket error.
    Mounted(Mounting),
    /// The gravity check's attitude (method.md section 5): as M1, then turned by `beta_deg`
    /// about block X so that block Y leaves the shaft by `beta`.
    Check {
        /// The tilt of block Y out of the shaft, degrees.
        beta_deg: f64,
    },
}

/// The specific force in block axes (units of g) for an attitude and a true shaft angle.
///
/// Built from the stand as method.md describes it, in the lab frame `(e1, e2, e3)`: `e3` up,
/// `e2` along the shaft when it is level, `e1 = e2 x e3`. A block at rest feels `+e3` (it reads
/// `+1` on an axis that points up).
///
/// - The shaft's tilt alpha1 (positive: the shaft's `+` end down) turns the shaft about `e1`
///   by `-alpha1`.
/// - The platform turns about the shaft by the true angle `phi + alpha2`, counted so that a
///   block axis that is up at 0 reads `cos phi` and the axis across the shaft `sin phi`: a turn
///   about the (tilted) shaft axis by `-(phi + alpha2)`.
/// - The block sits in the platform as its mounting says (M1: X across, Y along the shaft, Z
///   up; M2: a quarter turn about X, Y up and Z along the shaft's `-` end; M3: a quarter turn
///   back about Z, X along the shaft's `-` end), then turned by its bracket error alpha3 (three
///   small angles about block Z, Y and X in turn); the gravity check's attitude is M1 turned by
///   `beta` about block X (no bracket error).
///
/// The force in block axes is the block's orientation's inverse applied to `e3`.
pub fn specific_force(errors: &BenchErrors, attitude: Attitude, shaft_deg: f64) -> Vector3<f64> {
    let arcsec = |v: f64| arcsec_to_rad(v);
    let tilt =
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -arcsec(errors.shaft_tilt_arcsec));
    let true_angle = shaft_deg.to_radians() + arcsec(errors.phi_zero_arcsec);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -true_angle);
    let platform = tilt * turn;
    let quarter = std::f64::consts::FRAC_PI_2;
    let in_platform = match attitude {
        Attitude::Mounted(mounting) => {
            let nominal = match mounting {
                Mounting::M1 => UnitQuaternion::identity(),
                Mounting::M2 => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), quarter),
                Mounting::M3 => UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -quarter),
            };
            // Turned about block Z, then Y, then X (each small): the shared vectors'
            // convention (they match it to their nine decimals; the solver's rotation vector
            // differs from it by the square of the angles, 1e-7 g at the seed's 90").
            let bracket = errors
                .bracket_arcsec
                .get(&mounting)
                .map(|r| {
                    let about = |axis, v: f64| UnitQuaternion::from_axis_angle(&axis, arcsec(v));
                    about(Vector3::z_axis(), r[2])
                        * about(Vector3::y_axis(), r[1])
                        * about(Vector3::x_axis(), r[0])
                })
                .unwrap_or_else(UnitQuaternion::identity);
            nominal * bracket
        }
        Attitude::Check { beta_deg } => {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), beta_deg.to_radians())
        }
    };
    let block = platform * in_platform;
    block.inverse() * Vector3::z()
}

/// How the block's 12 coefficients depend on its temperature: for each, in the solver's order
/// (`U0x, U0y, U0z`, then `K` row by row), `c(T) = c_ref + tc1 (T - T_ref) + tc2 (T - T_ref)^2`.
/// This is the truth a temperature model fitted to calibrations at several temperatures is
/// compared with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemperatureModel {
    /// The temperature at which `reference` holds, C.
    pub reference_temperature_c: f64,
    /// The coefficients at the reference temperature (without drift).
    pub reference: Coefficients,
    /// First-order coefficients: V/C for offsets, V/g/C for `K`.
    pub first_order_per_c: [f64; 12],
    /// Second-order coefficients: V/C^2 for offsets, V/g/C^2 for `K`.
    pub second_order_per_c2: [f64; 12],
}

impl TemperatureModel {
    /// The coefficients at `temperature_c` (without drift).
    pub fn coefficients_at_c(&self, temperature_c: f64) -> Coefficients {
        let dt_c = temperature_c - self.reference_temperature_c;
        let mut values = self.reference.to_array();
        for (i, value) in values.iter_mut().enumerate() {
            *value += self.first_order_per_c[i] * dt_c + self.second_order_per_c2[i] * dt_c * dt_c;
        }
        Coefficients::from_array(&values)
    }
}

/// The true block: coefficients at a reference temperature, their first- and second-order
/// temperature dependence, the offsets' drift, second-order terms and white noise.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueBlock {
    thermal: TemperatureModel,
    temperature_c: f64,
    second_order_v_per_g2: Matrix3<f64>,
    second_order_products_v_per_g2: Matrix3<f64>,
    bias_drift_v_per_h: Vector3<f64>,
    noise: Option<Normal<f64>>,
    noise_v: f64,
}

impl TrueBlock {
    /// The block a configuration describes (the configuration is validated beforehand).
    pub fn from_config(config: &BlockConfig) -> Self {
        let noise_v = if config.noise_v.is_finite() && config.noise_v > 0.0 {
            config.noise_v
        } else {
            0.0
        };
        TrueBlock {
            thermal: TemperatureModel {
                reference_temperature_c: config.reference_temperature_c,
                reference: Coefficients::new(config.u0_v, config.k_v_per_g),
                first_order_per_c: config.temperature_coefficients_per_c,
                second_order_per_c2: config.temperature_coefficients_per_c2,
            },
            temperature_c: config.temperature_c,
            second_order_v_per_g2: Matrix3::from_fn(|i, j| config.second_order_v_per_g2[i][j]),
            second_order_products_v_per_g2: Matrix3::from_fn(|i, j| {
                config.second_order_products_v_per_g2[i][j]
            }),
            bias_drift_v_per_h: Vector3::from(config.bias_drift_v_per_h),
            noise: (noise_v > 0.0)
                .then(|| Normal::new(0.0, noise_v).ok())
                .flatten(),
            noise_v,
        }
    }

    /// The coefficients at the reference temperature, without drift.
    pub fn reference_coefficients(&self) -> Coefficients {
        self.thermal.reference
    }

    /// The temperature dependence of the coefficients.
    pub fn temperature_model(&self) -> TemperatureModel {
        self.thermal
    }

    /// The block's temperature, C.
    pub fn temperature_c(&self) -> f64 {
        self.temperature_c
    }

    /// Sets the block's temperature, C (the caller checks it is finite).
    pub fn set_temperature_c(&mut self, temperature_c: f64) {
        self.temperature_c = temperature_c;
    }

    /// One-sigma noise of every reading, volts.
    pub fn noise_v(&self) -> f64 {
        self.noise_v
    }

    /// The true coefficients now: the reference coefficients moved by the temperature
    /// coefficients to the block's temperature, and the offsets by their drift after
    /// `sim_time_s` simulated seconds.
    pub fn coefficients_at(&self, sim_time_s: f64) -> Coefficients {
        let mut coefficients = self.thermal.coefficients_at_c(self.temperature_c);
        coefficients.u0_v += self.bias_drift_v_per_h * (sim_time_s / SECONDS_PER_HOUR);
        coefficients
    }

    /// The noise-free voltages for specific force `a_g`: model 1 of
    /// [`TrueBlock::coefficients_at`] plus the second-order terms.
    pub fn clean_voltages(&self, a_g: &Vector3<f64>, sim_time_s: f64) -> Vector3<f64> {
        let squares = a_g.component_mul(a_g);
        let products = Vector3::new(a_g[0] * a_g[1], a_g[0] * a_g[2], a_g[1] * a_g[2]);
        self.coefficients_at(sim_time_s).voltages(a_g)
            + self.second_order_v_per_g2 * squares
            + self.second_order_products_v_per_g2 * products
    }

    /// One noisy reading of channel `channel` (0..3) for specific force `a_g`.
    pub fn sample_v<R: Rng + ?Sized>(
        &self,
        channel: usize,
        a_g: &Vector3<f64>,
        sim_time_s: f64,
        rng: &mut R,
    ) -> f64 {
        let clean = self.clean_voltages(a_g, sim_time_s);
        let noise_v = self.noise.map_or(0.0, |n| n.sample(rng));
        clean.get(channel).copied().unwrap_or(0.0) + noise_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use trical_solver::geometry::nominal_specific_force;

    #[test]
    fn perfect_stand_gives_the_method_table() {
        let errors = BenchErrors::default();
        let f = specific_force(&errors, Attitude::Mounted(Mounting::M2), 90.0);
        assert!((f - nominal_specific_force(Mounting::M2, 90.0)).norm() < 1e-15);
        let beta = 30f64.to_radians();
        let f = specific_force(&errors, Attitude::Check { beta_deg: 30.0 }, 0.0);
        assert!((f - Vector3::new(0.0, beta.sin(), beta.cos())).norm() < 1e-15);
    }

    #[test]
    fn check_attitude_feels_the_tilt_and_zero_error() {
        let errors = BenchErrors {
            shaft_tilt_arcsec: 5.0,
            phi_zero_arcsec: 3600.0,
            ..Default::default()
        };
        let f = specific_force(&errors, Attitude::Check { beta_deg: 0.0 }, 44.0);
        // beta = 0 is M1 without bracket error, which is BenchErrors::specific_force for M1.
        assert!((f - errors.specific_force(Mounting::M1, 44.0)).norm() < 1e-15);
    }

    #[test]
    fn temperature_drift_and_second_order() {
        let mut config = BlockConfig {
            noise_v: 0.0,
            ..BlockConfig::default()
        };
        config.temperature_coefficients_per_c[0] = 1e-4; // U0x
        config.temperature_coefficients_per_c[3] = 1e-5; // Kxx
        config.bias_drift_v_per_h = [0.0, 2e-6, 0.0];
        config.second_order_v_per_g2[2][2] = 1e-3;
        let mut block = TrueBlock::from_config(&config);
        block.set_temperature_c(30.0);
        let c = block.coefficients_at(7200.0);
        let r = block.reference_coefficients();
        assert!((c.u0_v[0] - (r.u0_v[0] + 1e-3)).abs() < 1e-15);
        assert!((c.k_v_per_g[(0, 0)] - (r.k_v_per_g[(0, 0)] + 1e-4)).abs() < 1e-15);
        assert!((c.u0_v[1] - (r.u0_v[1] + 4e-6)).abs() < 1e-15);
        let a = Vector3::new(0.0, 0.0, 1.0);
        let u = block.clean_voltages(&a, 7200.0);
        assert!((u[2] - (c.voltages(&a)[2] + 1e-3)).abs() < 1e-15);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(block.sample_v(2, &a, 7200.0, &mut rng), u[2]);
    }

    #[test]
    fn second_order_temperature_terms() {
        let mut config = BlockConfig {
            noise_v: 0.0,
            ..BlockConfig::default()
        };
        config.temperature_coefficients_per_c[1] = 2e-5; // U0y
        config.temperature_coefficients_per_c2[1] = 1e-6;
        config.temperature_coefficients_per_c2[11] = -4e-7; // Kzz
        let block = TrueBlock::from_config(&config);
        let model = block.temperature_model();
        let r = block.reference_coefficients();
        let c = model.coefficients_at_c(0.0); // 20 C below the reference
        assert!((c.u0_v[1] - (r.u0_v[1] - 4e-4 + 4e-4)).abs() < 1e-15);
        assert!((c.k_v_per_g[(2, 2)] - (r.k_v_per_g[(2, 2)] - 1.6e-4)).abs() < 1e-15);
        assert_eq!(model.coefficients_at_c(20.0), r);
        assert_eq!(block.coefficients_at(0.0), r);
    }
}
