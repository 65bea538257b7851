//! The seed's closed-form solution (method.md section 3, the seed's formulas 7 and 8): pass
//! means per position, then explicit sums. Needs positions 1..9 of M1 and M2 at their nominal
//! angles; M3 rows are left out.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};

use crate::estimate::fit::{Estimator, Fit, SolveError, SolverKind};
use crate::geometry::{nominal_specific_force, Mounting};
use crate::model::Coefficients;
use crate::plan::{position_angle_deg, POSITIONS_PER_PASS};
use crate::reading::Reading;

/// How far (degrees) a row's set angle may be from its position's nominal angle.
const ANGLE_TOLERANCE_DEG: f64 = 1e-6;

/// The closed-form estimator.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClosedForm;

/// Mean voltage of each channel at each position 1..9 of one mounting (`u[l - 1][i]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionMeans {
    /// `u[l - 1]` = mean `(Ux, Uy, Uz)` at position `l`, volts.
    pub u: [[f64; 3]; 9],
}

impl PositionMeans {
    fn at(&self, channel: usize, position: usize) -> f64 {
        self.u[position - 1][channel]
    }

    /// `S(m, i)`: the sensitivity of channel `i` to the axis along `sin phi`.
    pub fn s(&self, i: usize) -> f64 {
        let u = |l| self.at(i, l);
        (u(3) - u(7) + u(2) + u(4) - u(6) - u(8)) / (2.0 * (1.0 + std::f64::consts::SQRT_2))
    }

    /// `C(m, i)`: the sensitivity of channel `i` to the axis along `cos phi`.
    pub fn c(&self, i: usize) -> f64 {
        let u = |l| self.at(i, l);
        (u(1) + u(9) - 2.0 * u(5) + std::f64::consts::SQRT_2 * (u(2) - u(4) - u(6) + u(8))) / 8.0
    }

    /// `(U_i1 + U_i9 - 2 U_i5) / 4`: the sensitivity to the axis up at `phi = 0`, 3 positions.
    pub fn up_sensitivity(&self, i: usize) -> f64 {
        (self.at(i, 1) + self.at(i, 9) - 2.0 * self.at(i, 5)) / 4.0
    }

    /// `(U_i3 - U_i7) / 2`: the sensitivity to the axis along `sin phi`, 2 positions.
    pub fn side_sensitivity(&self, i: usize) -> f64 {
        (self.at(i, 3) - self.at(i, 7)) / 2.0
    }

    /// `(U_i1 + U_i9 + 2 U_i5) / 4`: the offset of a channel whose axis is up at `phi = 0`.
    pub fn offset_from_up_down(&self, i: usize) -> f64 {
        (self.at(i, 1) + self.at(i, 9) + 2.0 * self.at(i, 5)) / 4.0
    }

    /// `(U_i3 + U_i7) / 2`: the offset of a channel whose axis is along `sin phi`.
    pub fn offset_from_sides(&self, i: usize) -> f64 {
        (self.at(i, 3) + self.at(i, 7)) / 2.0
    }

    /// `(1/8) sum_{l=1..8} U_il`: the offset of the channel along the shaft.
    pub fn offset_from_turn(&self, i: usize) -> f64 {
        (1..=8).map(|l| self.at(i, l)).sum::<f64>() / 8.0
    }
}

/// The per-mounting terms of method.md section 3 (`K1xx`, `U10x`, ...), volts and V/g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedFormTerms {
    /// M1: `K1xx, K1yx, K1zx, K1xz, K1yz, K1zz`.
    pub k1: [f64; 6],
    /// M1: `U10x, U10y, U10z`.
    pub u10: [f64; 3],
    /// M2: `K2xx, K2yx, K2zx, K2xy, K2yy, K2zy`.
    pub k2: [f64; 6],
    /// M2: `U20x, U20y, U20z`.
    pub u20: [f64; 3],
}

const X: usize = 0;
const Y: usize = 1;
const Z: usize = 2;

impl ClosedFormTerms {
    /// Evaluates every formula of method.md section 3 on the position means of M1 and M2.
    pub fn from_means(m1: &PositionMeans, m2: &PositionMeans) -> Self {
        ClosedFormTerms {
            k1: [
                m1.s(X),
                m1.side_sensitivity(Y),
                m1.side_sensitivity(Z),
                m1.up_sensitivity(X),
                m1.up_sensitivity(Y),
                m1.c(Z),
            ],
            u10: [
                m1.offset_from_up_down(X),
                m1.offset_from_turn(Y),
                m1.offset_from_sides(Z),
            ],
            k2: [
                m2.s(X),
                m2.side_sensitivity(Y),
                m2.side_sensitivity(Z),
                m2.up_sensitivity(X),
                m2.c(Y),
                m2.up_sensitivity(Z),
            ],
            u20: [
                m2.offset_from_up_down(X),
                m2.offset_from_sides(Y),
                m2.offset_from_turn(Z),
            ],
        }
    }

    /// The final coefficients: the x column and the offsets averaged over both mountings.
    pub fn coefficients(&self) -> Coefficients {
        let [k1xx, k1yx, k1zx, k1xz, k1yz, k1zz] = self.k1;
        let [k2xx, k2yx, k2zx, k2xy, k2yy, k2zy] = self.k2;
        let k = Matrix3::new(
            (k1xx + k2xx) / 2.0,
            k2xy,
            k1xz,
            (k1yx + k2yx) / 2.0,
            k2yy,
            k1yz,
            (k1zx + k2zx) / 2.0,
            k2zy,
            k1zz,
        );
        let u0 = Vector3::new(
            (self.u10[0] + self.u20[0]) / 2.0,
            (self.u10[1] + self.u20[1]) / 2.0,
            (self.u10[2] + self.u20[2]) / 2.0,
        );
        Coefficients {
            u0_v: u0,
            k_v_per_g: k,
            second_order: None,
        }
    }
}

/// Averages the passes per position for M1 and M2, or says which positions are missing.
fn position_means(readings: &[Reading]) -> Result<(PositionMeans, PositionMeans), SolveError> {
    let mut sums: BTreeMap<(Mounting, u32), ([f64; 3], u32)> = BTreeMap::new();
    for (row, r) in readings.iter().enumerate() {
        if r.mounting == Mounting::M3 {
            continue;
        }
        if (1..=POSITIONS_PER_PASS).contains(&r.position) {
            let expected_deg = position_angle_deg(r.position);
            if (r.phi_set_deg - expected_deg).abs() > ANGLE_TOLERANCE_DEG {
                return Err(SolveError::AngleMismatch {
                    row,
                    mounting: r.mounting,
                    position: r.position,
                    phi_set_deg: r.phi_set_deg,
                    expected_deg,
                });
            }
            let entry = sums
                .entry((r.mounting, r.position))
                .or_insert(([0.0; 3], 0));
            for (sum, u) in entry.0.iter_mut().zip(r.u_v) {
                *sum += u;
            }
            entry.1 += 1;
        }
    }
    let mut missing = Vec::new();
    let mut means = [PositionMeans { u: [[0.0; 3]; 9] }; 2];
    for (m_index, mounting) in [Mounting::M1, Mounting::M2].into_iter().enumerate() {
        for l in 1..=POSITIONS_PER_PASS {
            match sums.get(&(mounting, l)) {
                Some((sum, n)) => {
                    means[m_index].u[l as usize - 1] = sum.map(|v| v / *n as f64);
                }
                None => missing.push(format!("{mounting} position {l}")),
            }
        }
    }
    if !missing.is_empty() {
        return Err(SolveError::MissingPositions { missing });
    }
    Ok((means[0], means[1]))
}

impl Estimator for ClosedForm {
    fn kind(&self) -> SolverKind {
        SolverKind::ClosedForm
    }

    /// The seed's formulas take every position at its nominal angle.
    fn uses_encoder_angles(&self) -> bool {
        false
    }

    fn fit(&self, readings: &[Reading]) -> Result<Fit, SolveError> {
        let (m1, m2) = position_means(readings)?;
        let coefficients = ClosedFormTerms::from_means(&m1, &m2).coefficients();
        let mut notes = Vec::new();
        let m3_rows = readings
            .iter()
            .filter(|r| r.mounting == Mounting::M3)
            .count();
        if m3_rows > 0 {
            notes.push(format!(
                "the closed form uses M1 and M2 only: {m3_rows} M3 row(s) left out"
            ));
        }
        let predicted_v = readings
            .iter()
            .map(|r| {
                (r.mounting != Mounting::M3 && (1..=POSITIONS_PER_PASS).contains(&r.position)).then(
                    || coefficients.voltages(&nominal_specific_force(r.mounting, r.phi_set_deg)),
                )
            })
            .collect();
        Ok(Fit {
            coefficients,
            covariance: None,
            predicted_v,
            parameters: 12,
            bench: None,
            influence: None,
            residual_spread: None,
            notes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Position means of a block whose outputs are `u0 + K a` exactly.
    fn means_of(coefficients: &Coefficients, mounting: Mounting) -> PositionMeans {
        let mut u = [[0.0; 3]; 9];
        for (l, slot) in u.iter_mut().enumerate() {
            let v = coefficients.voltages(&nominal_specific_force(mounting, l as f64 * 45.0));
            *slot = [v[0], v[1], v[2]];
        }
        PositionMeans { u }
    }

    fn block() -> Coefficients {
        Coefficients::new(
            [0.07, 0.19, 0.41],
            [
                [1.01, -3e-4, 4e-4],
                [-2e-5, 1.04, -9e-4],
                [1e-3, 9e-4, 1.02],
            ],
        )
    }

    /// A hand-made case: every mean is a distinct round number, so each formula's value can be
    /// worked out on paper.
    fn hand_means() -> PositionMeans {
        let mut u = [[0.0; 3]; 9];
        for (l, slot) in u.iter_mut().enumerate() {
            let l = l as f64 + 1.0;
            *slot = [l, 10.0 * l, l * l];
        }
        PositionMeans { u }
    }

    const R2: f64 = std::f64::consts::SQRT_2;

    #[test]
    fn s_formula_by_hand() {
        // x: U3 - U7 + U2 + U4 - U6 - U8 = 3 - 7 + 2 + 4 - 6 - 8 = -12.
        let m = hand_means();
        assert!((m.s(X) - (-12.0 / (2.0 * (1.0 + R2)))).abs() < 1e-15);
    }

    #[test]
    fn c_formula_by_hand() {
        // z = l^2: 1 + 81 - 50 + r2 (4 - 16 - 36 + 64) = 32 + 16 r2, over 8.
        let m = hand_means();
        assert!((m.c(Z) - (32.0 + 16.0 * R2) / 8.0).abs() < 1e-14);
    }

    #[test]
    fn three_position_formulas_by_hand() {
        let m = hand_means();
        // (U1 + U9 - 2 U5) / 4 on y = 10 l: (10 + 90 - 100) / 4 = 0.
        assert_eq!(m.up_sensitivity(Y), 0.0);
        // on z: (1 + 81 - 50) / 4 = 8.
        assert_eq!(m.up_sensitivity(Z), 8.0);
        // (U1 + U9 + 2 U5) / 4 on x: (1 + 9 + 10) / 4 = 5.
        assert_eq!(m.offset_from_up_down(X), 5.0);
        // (U3 - U7) / 2 on z: (9 - 49) / 2 = -20; (U3 + U7) / 2 on z: 29.
        assert_eq!(m.side_sensitivity(Z), -20.0);
        assert_eq!(m.offset_from_sides(Z), 29.0);
        // (1/8) sum_{1..8} on y: 10 * 36 / 8 = 45.
        assert_eq!(m.offset_from_turn(Y), 45.0);
    }

    #[test]
    fn terms_pick_the_right_formula_and_channel() {
        let m1 = hand_means();
        let mut m2 = hand_means();
        for row in m2.u.iter_mut() {
            for v in row.iter_mut() {
                *v *= 2.0;
            }
        }
        let t = ClosedFormTerms::from_means(&m1, &m2);
        assert_eq!(t.k1[0], m1.s(X)); // K1xx
        assert_eq!(t.k1[1], (m1.u[2][1] - m1.u[6][1]) / 2.0); // K1yx
        assert_eq!(t.k1[2], (m1.u[2][2] - m1.u[6][2]) / 2.0); // K1zx
        assert_eq!(t.k1[3], (m1.u[0][0] + m1.u[8][0] - 2.0 * m1.u[4][0]) / 4.0); // K1xz
        assert_eq!(t.k1[4], (m1.u[0][1] + m1.u[8][1] - 2.0 * m1.u[4][1]) / 4.0); // K1yz
        assert_eq!(t.k1[5], m1.c(Z)); // K1zz
        assert_eq!(t.u10, [5.0, 45.0, 29.0]); // U10x, U10y, U10z
        assert_eq!(t.k2[0], m2.s(X)); // K2xx
        assert_eq!(t.k2[1], (m2.u[2][1] - m2.u[6][1]) / 2.0); // K2yx
        assert_eq!(t.k2[2], (m2.u[2][2] - m2.u[6][2]) / 2.0); // K2zx
        assert_eq!(t.k2[3], (m2.u[0][0] + m2.u[8][0] - 2.0 * m2.u[4][0]) / 4.0); // K2xy
        assert_eq!(t.k2[4], m2.c(Y)); // K2yy
        assert_eq!(t.k2[5], (m2.u[0][2] + m2.u[8][2] - 2.0 * m2.u[4][2]) / 4.0); // K2zy
        assert_eq!(t.u20, [10.0, 2.0 * (30.0 + 70.0) / 2.0, 2.0 * 204.0 / 8.0]); // U20x, U20y, U20z
        let c = t.coefficients();
        assert_eq!(c.k_v_per_g[(0, 0)], (t.k1[0] + t.k2[0]) / 2.0);
        assert_eq!(c.k_v_per_g[(0, 1)], t.k2[3]);
        assert_eq!(c.k_v_per_g[(1, 2)], t.k1[4]);
        assert_eq!(c.u0_v[1], (45.0 + 100.0) / 2.0);
    }

    #[test]
    fn exact_data_gives_the_truth() {
        let truth = block();
        let c = ClosedFormTerms::from_means(
            &means_of(&truth, Mounting::M1),
            &means_of(&truth, Mounting::M2),
        )
        .coefficients();
        for (a, b) in c.to_array().iter().zip(truth.to_array()) {
            assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        }
    }
}
