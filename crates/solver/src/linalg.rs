//! Dense least squares by Householder QR with column equilibration: better conditioned than the
//! normal equations, which matters when a prior holds a direction the data do not.

use nalgebra::{DMatrix, DVector};

/// The system has (numerically) dependent columns.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the least-squares system is singular: parameter {column} is not determined (|R_ii| = {pivot:e})")]
pub struct Singular {
    /// 0-based column (parameter) index.
    pub column: usize,
    /// The pivot found.
    pub pivot: f64,
}

/// Relative pivot below which a column counts as dependent.
const PIVOT_TOLERANCE: f64 = 1e-13;

/// The least-squares solution `x` of `A x ~ b` and `(A^T A)^-1`, its unscaled covariance.
pub fn least_squares(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
) -> Result<(DVector<f64>, DMatrix<f64>), Singular> {
    let n = a.ncols();
    let scale: Vec<f64> = (0..n)
        .map(|c| {
            let norm = a.column(c).norm();
            if norm > 0.0 {
                1.0 / norm
            } else {
                1.0
            }
        })
        .collect();
    let mut scaled = a.clone();
    for (c, s) in scale.iter().enumerate() {
        scaled.column_mut(c).scale_mut(*s);
    }
    let qr = scaled.qr();
    let r = qr.r();
    let largest = (0..n).map(|i| r[(i, i)].abs()).fold(0.0, f64::max);
    for i in 0..n {
        let pivot = r[(i, i)].abs();
        // Written so that a NaN pivot also counts as singular.
        if pivot.is_nan() || pivot <= PIVOT_TOLERANCE * largest {
            return Err(Singular {
                column: i,
                pivot: r[(i, i)].abs(),
            });
        }
    }
    let mut qtb = b.clone();
    qr.q_tr_mul(&mut qtb);
    let top = qtb.rows(0, n).into_owned();
    let y = r.solve_upper_triangular(&top).ok_or(Singular {
        column: 0,
        pivot: 0.0,
    })?;
    let r_inv = r
        .solve_upper_triangular(&DMatrix::identity(n, n))
        .ok_or(Singular {
            column: 0,
            pivot: 0.0,
        })?;
    let mut cov = &r_inv * r_inv.transpose();
    let x = DVector::from_fn(n, |i, _| y[i] * scale[i]);
    for i in 0..n {
        for j in 0..n {
            cov[(i, j)] *= scale[i] * scale[j];
        }
    }
    Ok((x, cov))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_line_and_its_covariance() {
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
        let b = DVector::from_row_slice(&[1.0, 3.0, 5.0, 7.0]);
        let (x, cov) = least_squares(&a, &b).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
        let expected = (a.transpose() * &a).try_inverse().unwrap();
        assert!((cov - expected).norm() < 1e-12);
    }

    #[test]
    fn dependent_columns_are_refused() {
        let a = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 2.0, 4.0, 3.0, 6.0]);
        let b = DVector::from_row_slice(&[1.0, 2.0, 3.0]);
        assert!(least_squares(&a, &b).is_err());
    }
}
