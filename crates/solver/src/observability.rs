//! Which of the 12 coefficients a set of attitudes can determine.
//!
//! Every channel has the same four unknowns `(U0_i, K_ix, K_iy, K_iz)` and the same design rows
//! `(1, a_x, a_y, a_z)`, so observability is a property of the attitudes alone: the coefficients
//! are all determined exactly when the `N x 4` design matrix has rank 4.

use nalgebra::{DMatrix, Vector3};

use crate::model::{Axis, COEFFICIENT_NAMES};

/// The coefficients a set of attitudes leaves undetermined.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unobservable {
    /// Names such as `Kxy`, in the order of [`COEFFICIENT_NAMES`].
    pub coefficients: Vec<String>,
}

impl std::fmt::Display for Unobservable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the readings cannot determine {} (no combination of the test attitudes separates them); \
             add stops in another mounting",
            self.coefficients.join(", ")
        )
    }
}

/// Relative singular-value threshold below which a direction counts as undetermined.
const RANK_TOLERANCE: f64 = 1e-9;

/// The coefficients that the specific forces `forces` (block axes, units of g) cannot determine,
/// or `None` when all 12 are determined.
pub fn unobservable_coefficients(forces: &[Vector3<f64>]) -> Option<Unobservable> {
    // Columns: 1, a_x, a_y, a_z. Which of these enter a null direction?
    let mut involved = [forces.is_empty(); 4];
    if !forces.is_empty() {
        let design = DMatrix::from_fn(
            forces.len(),
            4,
            |r, c| {
                if c == 0 {
                    1.0
                } else {
                    forces[r][c - 1]
                }
            },
        );
        let svd = design.svd(false, true);
        let v_t = svd.v_t.expect("requested V^T");
        let largest = svd.singular_values.max();
        for (k, &s) in svd.singular_values.iter().enumerate() {
            if s <= RANK_TOLERANCE * largest.max(1e-300) {
                for (c, flag) in involved.iter_mut().enumerate() {
                    if v_t[(k, c)].abs() > 1e-6 {
                        *flag = true;
                    }
                }
            }
        }
        // Fewer than 4 rows leaves 4 - rows directions that the SVD above does not list.
        if forces.len() < 4 {
            involved = [true; 4];
        }
    }
    let mut names = Vec::new();
    for (c, &flag) in involved.iter().enumerate() {
        if !flag {
            continue;
        }
        for channel in Axis::ALL {
            let index = if c == 0 {
                crate::model::u0_index(channel)
            } else {
                crate::model::k_index(channel, Axis::ALL[c - 1])
            };
            names.push((index, COEFFICIENT_NAMES[index].to_string()));
        }
    }
    names.sort();
    (!names.is_empty()).then(|| Unobservable {
        coefficients: names.into_iter().map(|(_, n)| n).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{nominal_specific_force, Mounting};

    #[test]
    fn m2_alone_misses_the_z_column() {
        let forces: Vec<_> = (0..8)
            .map(|l| nominal_specific_force(Mounting::M2, l as f64 * 45.0))
            .collect();
        let missing = unobservable_coefficients(&forces).unwrap();
        assert_eq!(missing.coefficients, vec!["Kxz", "Kyz", "Kzz"]);
    }

    #[test]
    fn one_angle_mixes_offset_and_scale() {
        let forces = vec![nominal_specific_force(Mounting::M1, 0.0); 5];
        let missing = unobservable_coefficients(&forces).unwrap();
        assert!(missing.coefficients.contains(&"U0x".to_string()));
        assert!(missing.coefficients.contains(&"Kzz".to_string()));
    }

    #[test]
    fn two_mountings_observe_everything() {
        let mut forces: Vec<_> = (0..8)
            .map(|l| nominal_specific_force(Mounting::M1, l as f64 * 45.0))
            .collect();
        forces.extend((0..8).map(|l| nominal_specific_force(Mounting::M2, l as f64 * 45.0)));
        assert_eq!(unobservable_coefficients(&forces), None);
    }
}
