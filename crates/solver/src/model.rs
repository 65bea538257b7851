//! The block's linear model (method.md section 1): 12 coefficients, model 1 (specific force to
//! voltages), model 2 (voltages to specific force), and the cross terms' relation to the
//! non-orthogonality angles.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::second_order::SecondOrder;

/// One of the block's three measuring axes (also the index of its channel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Axis {
    /// Block axis X, channel `Ux`.
    X,
    /// Block axis Y, channel `Uy`.
    Y,
    /// Block axis Z, channel `Uz`.
    Z,
}

impl Axis {
    /// All three axes in index order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// Index 0, 1 or 2.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as used in coefficient names (`x`, `y`, `z`).
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

/// The 12 coefficients of the block at one temperature: zero offsets `u0` in volts and the
/// matrix `k` in V/g, `k[(i, j)]` being the sensitivity of channel `i` to block axis `j`; and,
/// for the second-order model, each channel's quadratic terms ([`crate::second_order`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// Zero offsets `U0x, U0y, U0z` (volts).
    pub u0_v: Vector3<f64>,
    /// Scale factors (diagonal) and cross-axis sensitivities (off-diagonal), V/g.
    pub k_v_per_g: Matrix3<f64>,
    /// The second-order terms, V/g^2; `None` for the linear model.
    pub second_order: Option<SecondOrder>,
}

/// Errors of the model's inverse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// `K` has no inverse, so voltages cannot be turned back into acceleration.
    #[error("the scale-factor matrix K is singular (determinant {determinant:e}); model 2 has no inverse")]
    SingularK {
        /// Determinant of K.
        determinant: f64,
    },
    /// The second-order model's inverse did not converge (terms far too large for a
    /// navigation accelerometer).
    #[error("the second-order model's inverse did not converge in {iterations} iterations")]
    InverseNotConverged {
        /// Iterations made.
        iterations: usize,
    },
}

/// Newton iterations allowed to invert the second-order model.
const INVERSE_ITERATIONS: usize = 50;

/// Number of coefficients in the model.
pub const COEFFICIENT_COUNT: usize = 12;

/// Names of the 12 coefficients in the parameter order used by every covariance in this crate:
/// `U0x, U0y, U0z`, then `K` row by row.
pub const COEFFICIENT_NAMES: [&str; COEFFICIENT_COUNT] = [
    "U0x", "U0y", "U0z", "Kxx", "Kxy", "Kxz", "Kyx", "Kyy", "Kyz", "Kzx", "Kzy", "Kzz",
];

/// Index of `U0_i` in the 12-parameter order.
pub fn u0_index(channel: Axis) -> usize {
    channel.index()
}

/// Index of `K_ij` in the 12-parameter order.
pub fn k_index(channel: Axis, axis: Axis) -> usize {
    3 + 3 * channel.index() + axis.index()
}

impl Coefficients {
    /// Builds the coefficients from `u0` (volts) and `k` (V/g, row `i` = channel `i`).
    pub fn new(u0_v: [f64; 3], k_v_per_g: [[f64; 3]; 3]) -> Self {
        Coefficients {
            u0_v: Vector3::from(u0_v),
            k_v_per_g: Matrix3::from_fn(|i, j| k_v_per_g[i][j]),
            second_order: None,
        }
    }

    /// An ideal block: no offsets, unit scale factors, no cross-axis sensitivity.
    pub fn ideal() -> Self {
        Coefficients {
            u0_v: Vector3::zeros(),
            k_v_per_g: Matrix3::identity(),
            second_order: None,
        }
    }

    /// Model 1: the voltages for a specific force `a_g` in block axes (units of local g), with
    /// the second-order terms when there are any.
    pub fn voltages(&self, a_g: &Vector3<f64>) -> Vector3<f64> {
        let linear = self.u0_v + self.k_v_per_g * a_g;
        match &self.second_order {
            Some(q) => linear + q.voltages(a_g),
            None => linear,
        }
    }

    /// Model 2: the specific force (units of local g) for voltages `u_v`. With second-order
    /// terms it is solved by Newton's method from the linear inverse (a few iterations: the
    /// terms are small against `K`).
    pub fn acceleration(&self, u_v: &Vector3<f64>) -> Result<Vector3<f64>, ModelError> {
        let inverse = self.k_inverse()?;
        let mut a = inverse * (u_v - self.u0_v);
        let Some(q) = &self.second_order else {
            return Ok(a);
        };
        for _ in 0..INVERSE_ITERATIONS {
            let residual = self.voltages(&a) - u_v;
            let jacobian = self.k_v_per_g + q.jacobian(&a);
            let step = jacobian.try_inverse().ok_or(ModelError::SingularK {
                determinant: jacobian.determinant(),
            })? * residual;
            a -= step;
            if step.norm() <= 1e-15 * (1.0 + a.norm()) {
                return Ok(a);
            }
        }
        Err(ModelError::InverseNotConverged {
            iterations: INVERSE_ITERATIONS,
        })
    }

    /// `K^-1`, the matrix model 2 applies.
    pub fn k_inverse(&self) -> Result<Matrix3<f64>, ModelError> {
        self.k_v_per_g.try_inverse().ok_or(ModelError::SingularK {
            determinant: self.k_v_per_g.determinant(),
        })
    }

    /// The coefficients as a 12-vector in the order of [`COEFFICIENT_NAMES`].
    pub fn to_array(&self) -> [f64; COEFFICIENT_COUNT] {
        let mut out = [0.0; COEFFICIENT_COUNT];
        for i in 0..3 {
            out[i] = self.u0_v[i];
            for j in 0..3 {
                out[3 + 3 * i + j] = self.k_v_per_g[(i, j)];
            }
        }
        out
    }

    /// The inverse of [`Coefficients::to_array`].
    pub fn from_array(values: &[f64; COEFFICIENT_COUNT]) -> Self {
        Coefficients {
            u0_v: Vector3::new(values[0], values[1], values[2]),
            k_v_per_g: Matrix3::from_fn(|i, j| values[3 + 3 * i + j]),
            second_order: None,
        }
    }

    /// Every parameter: the 12 of [`Coefficients::to_array`], then, for the second-order
    /// model, the 18 terms of [`SecondOrder::to_array`].
    pub fn parameters(&self) -> Vec<f64> {
        let mut out = self.to_array().to_vec();
        if let Some(q) = &self.second_order {
            out.extend(q.to_array());
        }
        out
    }

    /// The names of [`Coefficients::parameters`].
    pub fn parameter_names(&self) -> Vec<String> {
        let mut out: Vec<String> = COEFFICIENT_NAMES.iter().map(|n| n.to_string()).collect();
        if self.second_order.is_some() {
            out.extend(crate::second_order::term_names());
        }
        out
    }

    /// The inverse of [`Coefficients::parameters`] (12 or 30 values).
    pub fn from_parameters(values: &[f64]) -> Self {
        let mut head = [0.0; COEFFICIENT_COUNT];
        head.copy_from_slice(&values[..COEFFICIENT_COUNT]);
        let mut out = Coefficients::from_array(&head);
        if values.len() > COEFFICIENT_COUNT {
            out.second_order = Some(SecondOrder::from_array(&values[COEFFICIENT_COUNT..]));
        }
        out
    }

    /// `u0` as a plain array (volts).
    pub fn u0_array(&self) -> [f64; 3] {
        [self.u0_v[0], self.u0_v[1], self.u0_v[2]]
    }

    /// `k` as nested rows (V/g).
    pub fn k_rows(&self) -> [[f64; 3]; 3] {
        let k = &self.k_v_per_g;
        [
            [k[(0, 0)], k[(0, 1)], k[(0, 2)]],
            [k[(1, 0)], k[(1, 1)], k[(1, 2)]],
            [k[(2, 0)], k[(2, 1)], k[(2, 2)]],
        ]
    }

    /// The non-orthogonality angles implied by the cross terms (method.md section 1).
    pub fn non_orthogonality(&self) -> NonOrthogonality {
        NonOrthogonality::from_k(&self.k_v_per_g)
    }
}

/// The six small non-orthogonality angles `theta_ji` (radians) between the block axes and the
/// accelerometer axes, stored as `theta[(j, i)]` with a zero diagonal.
///
/// Convention (method.md section 1): `K_ij = (-1)^n K_ii theta_ji`, `n = 2` when `j` follows
/// `i` in the cycle x -> y -> z -> x, `n = 1` otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonOrthogonality {
    /// `theta[(j, i)]`, radians; the diagonal is zero.
    pub theta_rad: Matrix3<f64>,
}

/// `+1` when `j` follows `i` in the cycle x -> y -> z -> x, else `-1` (`(-1)^n` of method.md).
pub fn cyclic_sign(i: usize, j: usize) -> f64 {
    if (i + 1) % 3 == j {
        1.0
    } else {
        -1.0
    }
}

impl NonOrthogonality {
    /// The angles implied by the cross terms of `k`.
    pub fn from_k(k: &Matrix3<f64>) -> Self {
        let mut theta = Matrix3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    theta[(j, i)] = k[(i, j)] / (cyclic_sign(i, j) * k[(i, i)]);
                }
            }
        }
        NonOrthogonality { theta_rad: theta }
    }

    /// The cross terms implied by these angles and the given scale factors (diagonal of `K`).
    pub fn cross_terms(&self, scale_v_per_g: &Vector3<f64>) -> Matrix3<f64> {
        let mut k = Matrix3::from_diagonal(scale_v_per_g);
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    k[(i, j)] = cyclic_sign(i, j) * scale_v_per_g[i] * self.theta_rad[(j, i)];
                }
            }
        }
        k
    }

    /// `theta_ji` in arc-seconds, for display; `None` on the diagonal.
    pub fn arcsec(&self, j: Axis, i: Axis) -> Option<f64> {
        (i != j).then(|| crate::units::rad_to_arcsec(self.theta_rad[(j.index(), i.index())]))
    }

    /// The six angles as `(name, arc-seconds)`, `theta_yx` style names (`theta_ji`).
    pub fn named_arcsec(&self) -> Vec<(String, f64)> {
        let mut out = Vec::with_capacity(6);
        for i in Axis::ALL {
            for j in Axis::ALL {
                if let Some(value) = self.arcsec(j, i) {
                    out.push((format!("theta_{}{}", j.name(), i.name()), value));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Coefficients {
        Coefficients::new(
            [0.07, 0.19, 0.41],
            [
                [1.01, -3e-4, 4e-4],
                [-2e-5, 1.04, -9e-4],
                [1e-3, 9e-4, 1.02],
            ],
        )
    }

    #[test]
    fn model2_inverts_model1() {
        let c = sample();
        let a = Vector3::new(0.3, -0.5, 0.8);
        let back = c.acceleration(&c.voltages(&a)).unwrap();
        assert!((back - a).norm() < 1e-14);
    }

    #[test]
    fn array_round_trip_and_order() {
        let c = sample();
        let arr = c.to_array();
        assert_eq!(arr[k_index(Axis::X, Axis::Z)], 4e-4);
        assert_eq!(arr[u0_index(Axis::Y)], 0.19);
        assert_eq!(Coefficients::from_array(&arr), c);
    }

    #[test]
    fn cross_term_sign_convention() {
        // K_xy: j = y follows i = x in the cycle, so n = 2 and K_xy = +K_xx theta_yx.
        let mut theta = Matrix3::zeros();
        theta[(1, 0)] = 1e-3; // theta_yx
        theta[(0, 1)] = 2e-3; // theta_xy: j = x does not follow i = y, so K_yx = -K_yy theta_xy
        let n = NonOrthogonality { theta_rad: theta };
        let k = n.cross_terms(&Vector3::new(2.0, 3.0, 1.0));
        assert!((k[(0, 1)] - 2e-3).abs() < 1e-15);
        assert!((k[(1, 0)] + 6e-3).abs() < 1e-15);
    }

    #[test]
    fn singular_k_is_an_error() {
        let c = Coefficients::new(
            [0.0; 3],
            [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        );
        assert!(matches!(
            c.acceleration(&Vector3::zeros()),
            Err(ModelError::SingularK { .. })
        ));
    }
}
