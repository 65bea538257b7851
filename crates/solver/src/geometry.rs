//! Mountings of the block on the stand's platform and the specific force the block feels
//! (method.md sections 2 and 4).
//!
//! Frames. The platform frame has axes `(p_a, p_s, p_u)`: `p_s` along the shaft, `p_u` up when
//! the platform angle `phi` is zero, and `p_a = p_s x p_u`. At angle `phi` (from the horizontal)
//! the specific force of a block at rest, in platform axes, is `(sin phi, 0, cos phi)`. With a
//! shaft tilted by `alpha1` out of the horizontal (positive: its `+p_s` end down), it is
//! `(cos alpha1 sin phi, -sin alpha1, cos alpha1 cos phi)`.
//!
//! A bracket error `alpha3` is a rotation of the block by the rotation vector `alpha3` (block
//! axes) away from its nominal mounting, so a fixed vector's block components change by the
//! inverse rotation: `f_block = R(alpha3)^T M f_platform`.
//!
//! The signs of alpha1 and alpha3 are those of the shared test vectors (their truth files):
//! the mounting-aware estimator recovers the vectors' alpha1 with its sign, and their alpha3 up
//! to the common rotation that no test can observe.
//!
//! A mounting is the proper rotation that takes platform axes to block axes:
//!
//! | mounting | block X | block Y | block Z | nominal specific force |
//! |---|---|---|---|---|
//! | M1 | `p_a` | `p_s` | `p_u` | `(sin phi, 0, cos phi)` |
//! | M2 | `p_a` | `p_u` | `-p_s` | `(sin phi, cos phi, 0)` |
//! | M3 | `-p_s` | `p_a` | `p_u` | `(0, sin phi, cos phi)` |
//!
//! The signs along the shaft (M2's `-p_s`, M3's `-p_s`) keep the block right-handed; they only
//! matter for the shaft's tilt.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::units::arcsec_to_rad;

/// A mounting of the block on the platform (method.md section 2 table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Mounting {
    /// Block Y along the shaft, Z up at `phi = 0`.
    M1,
    /// Block Z along the shaft, Y up at `phi = 0`.
    M2,
    /// Block X along the shaft, Z up at `phi = 0` (this project's third mounting).
    M3,
}

impl Mounting {
    /// All mountings in order.
    pub const ALL: [Mounting; 3] = [Mounting::M1, Mounting::M2, Mounting::M3];

    /// `M1`, `M2` or `M3`.
    pub fn name(self) -> &'static str {
        match self {
            Mounting::M1 => "M1",
            Mounting::M2 => "M2",
            Mounting::M3 => "M3",
        }
    }

    /// What an operator is told to do for this mounting.
    pub fn description(self) -> &'static str {
        match self {
            Mounting::M1 => "Y along the shaft, Z up at 0 deg",
            Mounting::M2 => "Z along the shaft, Y up at 0 deg",
            Mounting::M3 => "X along the shaft, Z up at 0 deg",
        }
    }

    /// The block axis that lies along the shaft (its channel should not change with `phi`).
    pub fn shaft_axis(self) -> crate::model::Axis {
        match self {
            Mounting::M1 => crate::model::Axis::Y,
            Mounting::M2 => crate::model::Axis::Z,
            Mounting::M3 => crate::model::Axis::X,
        }
    }

    /// The rotation from platform axes `(p_a, p_s, p_u)` to block axes: `f_block = M f_platform`.
    pub fn platform_to_block(self) -> Matrix3<f64> {
        match self {
            Mounting::M1 => Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            Mounting::M2 => Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
            Mounting::M3 => Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        }
    }
}

impl fmt::Display for Mounting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A mounting name that is not `M1`, `M2` or `M3`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown mounting {0:?}: expected M1, M2 or M3")]
pub struct UnknownMounting(pub String);

impl FromStr for Mounting {
    type Err = UnknownMounting;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "M1" | "m1" => Ok(Mounting::M1),
            "M2" | "m2" => Ok(Mounting::M2),
            "M3" | "m3" => Ok(Mounting::M3),
            other => Err(UnknownMounting(other.to_string())),
        }
    }
}

/// Specific force in platform axes `(p_a, p_s, p_u)` at platform angle `phi_rad` with the shaft
/// tilted by `tilt_rad` (units of g).
pub fn platform_specific_force(phi_rad: f64, tilt_rad: f64) -> Vector3<f64> {
    let (sp, cp) = phi_rad.sin_cos();
    let (st, ct) = tilt_rad.sin_cos();
    Vector3::new(ct * sp, -st, ct * cp)
}

/// The nominal specific force in block axes for a mounting and platform angle (degrees): the
/// method's table, with a perfect stand.
pub fn nominal_specific_force(mounting: Mounting, phi_deg: f64) -> Vector3<f64> {
    mounting.platform_to_block() * platform_specific_force(phi_deg.to_radians(), 0.0)
}

/// The rotation from platform axes to block axes for the gravity check's attitude (method.md
/// section 5): the block as in M1, then turned by `beta_deg` about its X axis, so that its Y
/// axis leaves the shaft by `beta`. Specific force: `(sin phi, sin beta cos phi, cos beta cos phi)`.
pub fn check_platform_to_block(beta_deg: f64) -> Matrix3<f64> {
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), -beta_deg.to_radians());
    tilt.matrix() * Mounting::M1.platform_to_block()
}

/// The stand's own errors for one levelling and one set of mountings (method.md section 4).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BenchErrors {
    /// alpha1: tilt of the shaft out of the horizontal, arc-seconds (positive: `+p_s` end down).
    pub shaft_tilt_arcsec: f64,
    /// alpha2: the zero of the shaft angle is off the horizontal by this much: the true platform
    /// angle is the shaft angle plus alpha2, arc-seconds.
    pub phi_zero_arcsec: f64,
    /// alpha3: the small rotation of the block away from each nominal mounting (rotation vector
    /// in block axes, arc-seconds; `f_block = R(alpha3)^T M f_platform`).
    pub bracket_arcsec: BTreeMap<Mounting, [f64; 3]>,
}

/// A small rotation from a rotation vector given in arc-seconds.
pub fn rotation_from_arcsec(rotation_arcsec: &[f64; 3]) -> Rotation3<f64> {
    Rotation3::from_scaled_axis(Vector3::new(
        arcsec_to_rad(rotation_arcsec[0]),
        arcsec_to_rad(rotation_arcsec[1]),
        arcsec_to_rad(rotation_arcsec[2]),
    ))
}

impl BenchErrors {
    /// The true specific force in block axes (units of g) with the block in `mounting` and the
    /// shaft at `shaft_angle_deg` (the angle the shaft truly has, as an ideal encoder reads it).
    pub fn specific_force(&self, mounting: Mounting, shaft_angle_deg: f64) -> Vector3<f64> {
        let phi_rad = shaft_angle_deg.to_radians() + arcsec_to_rad(self.phi_zero_arcsec);
        let platform = platform_specific_force(phi_rad, arcsec_to_rad(self.shaft_tilt_arcsec));
        let bracket = self
            .bracket_arcsec
            .get(&mounting)
            .map(rotation_from_arcsec)
            .unwrap_or_else(Rotation3::identity);
        bracket.inverse() * (mounting.platform_to_block() * platform)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
        (a - b).norm() < 1e-15
    }

    #[test]
    fn nominal_forces_match_the_method_table() {
        for phi in [0.0f64, 45.0, 90.0, 135.0, 210.0] {
            let (s, c) = phi.to_radians().sin_cos();
            assert!(close(
                nominal_specific_force(Mounting::M1, phi),
                Vector3::new(s, 0.0, c)
            ));
            assert!(close(
                nominal_specific_force(Mounting::M2, phi),
                Vector3::new(s, c, 0.0)
            ));
            assert!(close(
                nominal_specific_force(Mounting::M3, phi),
                Vector3::new(0.0, s, c)
            ));
        }
    }

    #[test]
    fn mountings_are_proper_rotations() {
        for m in Mounting::ALL {
            let r = m.platform_to_block();
            assert!((r.determinant() - 1.0).abs() < 1e-15, "{m}");
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-15);
        }
    }

    #[test]
    fn shaft_tilt_shows_on_the_shaft_axis_only() {
        let errors = BenchErrors {
            shaft_tilt_arcsec: 5.0,
            ..Default::default()
        };
        let tilt = arcsec_to_rad(5.0).sin();
        for phi in [0.0, 90.0, 200.0] {
            assert!((errors.specific_force(Mounting::M1, phi)[1] + tilt).abs() < 1e-15);
            assert!((errors.specific_force(Mounting::M2, phi)[2] - tilt).abs() < 1e-15);
            assert!((errors.specific_force(Mounting::M3, phi)[0] - tilt).abs() < 1e-15);
        }
    }

    #[test]
    fn phi_zero_offset_shifts_the_angle() {
        let errors = BenchErrors {
            phi_zero_arcsec: 3600.0,
            ..Default::default()
        };
        assert!(close(
            errors.specific_force(Mounting::M1, 44.0),
            nominal_specific_force(Mounting::M1, 45.0)
        ));
    }

    #[test]
    fn check_attitude_tilts_y_out_of_the_shaft() {
        let beta = 30f64.to_radians();
        let m = check_platform_to_block(30.0);
        let f = m * platform_specific_force(0.0, 0.0);
        assert!(close(f, Vector3::new(0.0, beta.sin(), beta.cos())));
        assert!((m.determinant() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn mounting_names_parse() {
        assert_eq!("M2".parse::<Mounting>().unwrap(), Mounting::M2);
        assert!("M4".parse::<Mounting>().is_err());
    }
}
