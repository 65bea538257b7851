//! Local gravity (WGS84 normal gravity, Somigliana form) and the gravity check of a calibration
//! (method.md section 5).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::model::{Coefficients, ModelError};

/// Local gravity in m/s^2 from geodetic latitude (degrees) and height above the ellipsoid
/// (metres): `9.7803253359 (1 + 0.00193185265241 s) / sqrt(1 - 0.00669437999013 s) - 3.086e-6 h`,
/// `s = sin^2(latitude)`.
pub fn somigliana_gravity_mps2(latitude_deg: f64, height_m: f64) -> f64 {
    let s = latitude_deg.to_radians().sin().powi(2);
    9.780_325_335_9 * (1.0 + 0.001_931_852_652_41 * s) / (1.0 - 0.006_694_379_990_13 * s).sqrt()
        - 3.086e-6 * height_m
}

/// The seed's admissible error of `|a|` (the Cyclone-4 launcher's INS), in units of g.
pub const DEFAULT_G_ADMISSIBLE_G: f64 = 3e-4;

/// The outcome of the gravity check at one attitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttitudeCheck {
    /// `|a|` by model 2, in units of local g (1 is perfect).
    pub magnitude_g: f64,
    /// `|a| - 1`, in units of local g.
    pub deviation_g: f64,
    /// The deviation in m/s^2 at the site's g.
    pub deviation_mps2: f64,
    /// Whether `|deviation_g| <= g_adm`.
    pub pass: bool,
}

/// The gravity check of a set of attitudes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GravityCheck {
    /// One entry per attitude, in input order.
    pub attitudes: Vec<AttitudeCheck>,
    /// The admissible deviation, units of g.
    pub g_admissible_g: f64,
    /// Local g used for the m/s^2 figures.
    pub g_mps2: f64,
    /// Largest `|deviation_g|`.
    pub worst_deviation_g: f64,
    /// True when every attitude passes.
    pub pass: bool,
}

/// Checks a calibration against gravity: for each voltage triple measured with the block at
/// rest, `|a|` by model 2 (`K^-1 (U - U0)`, or the second-order model's inverse) must be within
/// `g_admissible_g` of 1.
pub fn gravity_check(
    coefficients: &Coefficients,
    voltages_v: &[Vector3<f64>],
    g_mps2: f64,
    g_admissible_g: f64,
) -> Result<GravityCheck, ModelError> {
    let magnitudes = voltages_v
        .iter()
        .map(|u| coefficients.acceleration(u).map(|a| a.norm()))
        .collect::<Result<Vec<f64>, ModelError>>()?;
    let attitudes: Vec<AttitudeCheck> = magnitudes
        .into_iter()
        .map(|magnitude_g| {
            let deviation_g = magnitude_g - 1.0;
            AttitudeCheck {
                magnitude_g,
                deviation_g,
                deviation_mps2: deviation_g * g_mps2,
                pass: deviation_g.abs() <= g_admissible_g,
            }
        })
        .collect();
    let worst_deviation_g = attitudes
        .iter()
        .map(|a| a.deviation_g.abs())
        .fold(0.0, f64::max);
    Ok(GravityCheck {
        pass: attitudes.iter().all(|a| a.pass),
        attitudes,
        g_admissible_g,
        g_mps2,
        worst_deviation_g,
    })
}

/// Unit vectors spread evenly over the sphere (a Fibonacci lattice), for "worst over all
/// attitudes" figures. Deterministic for a given count.
pub fn sphere_directions(count: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|n| {
            let z = 1.0 - 2.0 * (n as f64 + 0.5) / count as f64;
            let r = (1.0 - z * z).sqrt();
            let angle = golden * n as f64;
            Vector3::new(r * angle.cos(), r * angle.sin(), z)
        })
        .collect()
}

/// The worst `abs(|a| - 1)` over `directions` when the true block `truth` is read with the
/// estimated coefficients `estimate` (the vectors' "worst |g_p - g|", units of g).
pub fn worst_gravity_error_g(
    truth: &Coefficients,
    estimate: &Coefficients,
    directions: &[Vector3<f64>],
) -> Result<f64, ModelError> {
    if truth.second_order.is_some() || estimate.second_order.is_some() {
        let mut worst = 0.0f64;
        for d in directions {
            let a = estimate.acceleration(&truth.voltages(d))?;
            worst = worst.max((a.norm() - 1.0).abs());
        }
        return Ok(worst);
    }
    let inverse = estimate.k_inverse()?;
    let gain = inverse * truth.k_v_per_g;
    let offset = inverse * (truth.u0_v - estimate.u0_v);
    Ok(directions
        .iter()
        .map(|d| ((gain * d + offset).norm() - 1.0).abs())
        .fold(0.0, f64::max))
}

/// The worst error `|a_measured - a|` (units of g) of a measured acceleration of any direction
/// in `directions` and magnitude `range_g`, when the block `truth` is read with `estimate`.
pub fn worst_acceleration_error_g(
    truth: &Coefficients,
    estimate: &Coefficients,
    directions: &[Vector3<f64>],
    range_g: f64,
) -> Result<f64, ModelError> {
    if truth.second_order.is_some() || estimate.second_order.is_some() {
        let zero = estimate
            .acceleration(&truth.voltages(&Vector3::zeros()))?
            .norm();
        let mut worst = zero;
        for d in directions {
            let a = d * range_g;
            worst = worst.max((estimate.acceleration(&truth.voltages(&a))? - a).norm());
        }
        return Ok(worst);
    }
    let inverse = estimate.k_inverse()?;
    let gain_error = inverse * truth.k_v_per_g - nalgebra::Matrix3::identity();
    let offset = inverse * (truth.u0_v - estimate.u0_v);
    Ok(directions
        .iter()
        .map(|d| (gain_error * d * range_g + offset).norm())
        .fold(offset.norm(), f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn somigliana_reference_values() {
        // Normal gravity at the equator and the pole of WGS84.
        assert!((somigliana_gravity_mps2(0.0, 0.0) - 9.780_325_335_9).abs() < 1e-9);
        assert!((somigliana_gravity_mps2(90.0, 0.0) - 9.832_184_937_8).abs() < 1e-6);
        // Kyiv, 50.45 N, 180 m.
        let g = somigliana_gravity_mps2(50.45, 180.0);
        assert!((g - 9.810_39).abs() < 1e-3, "{g}");
        assert!(
            (somigliana_gravity_mps2(45.0, 1000.0) - somigliana_gravity_mps2(45.0, 0.0) + 3.086e-3)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn check_flags_the_attitude_beyond_the_band() {
        let c = Coefficients::ideal();
        let good = Vector3::new(0.0, 0.6, 0.8);
        let bad = Vector3::new(0.0, 0.0, 1.001);
        let check = gravity_check(&c, &[good, bad], 9.81, 3e-4).unwrap();
        assert!(check.attitudes[0].pass);
        assert!(!check.attitudes[1].pass);
        assert!(!check.pass);
        assert!((check.worst_deviation_g - 1e-3).abs() < 1e-12);
        assert!((check.attitudes[1].deviation_mps2 - 9.81e-3).abs() < 1e-12);
    }

    #[test]
    fn sphere_directions_are_unit_and_spread() {
        let dirs = sphere_directions(500);
        assert!(dirs.iter().all(|d| (d.norm() - 1.0).abs() < 1e-12));
        let mean: Vector3<f64> = dirs.iter().sum::<Vector3<f64>>() / 500.0;
        assert!(mean.norm() < 0.01);
    }

    #[test]
    fn worst_errors_of_a_scale_error() {
        let truth = Coefficients::ideal();
        let mut est = truth;
        est.k_v_per_g[(0, 0)] = 1.0 + 1e-4;
        let dirs = sphere_directions(2000);
        let worst = worst_gravity_error_g(&truth, &est, &dirs).unwrap();
        assert!((worst - 1e-4).abs() < 2e-6, "{worst}");
        let acc = worst_acceleration_error_g(&truth, &est, &dirs, 10.0).unwrap();
        assert!((acc - 1e-3).abs() < 2e-5, "{acc}");
    }
}
