//! The coverage interval of a measurand whose error is a sum of rectangular errors and one
//! normal (or Student's t) part: the distribution the uncertainty budget describes, convolved
//! numerically, instead of the normal distribution it is only near to.
//!
//! Why: the GUM's `k = t_p(nu_eff)` assumes that the combined error is normal (the central
//! limit theorem, GUM G.2). When one rectangular contribution dominates (a voltmeter's gain on
//! a scale factor, one bracket axis on a cross term) the combined error is itself nearly
//! rectangular, and `|e| <= 2 u` holds on every bench (a rectangular of half-width `a` has
//! `u = a / sqrt 3`, so `2 u = 1.15 a`): `U = 2 u` then covers 100 %, not 95.45 %. The GUM
//! (G.2.3, G.6.5) and EA-4/02 M:2022 (5.6, annex E) give `k = 1.65` for a dominant rectangular
//! at 95 %; JCGM 101 (GUM Supplement 1) propagates the distributions themselves. This module
//! does what JCGM 101 does, deterministically: the density of the sum is the normal (or t)
//! part's density smoothed by one moving average per rectangular contribution, on a grid.
//!
//! Accuracy: the grid has [`GRID_POINTS`] points over the sum's whole range; rectangulars
//! narrower than [`FOLD_STEPS`] grid steps are folded into the normal part by their variance
//! (their shape cannot matter at that width). The coverage factor is good to about 0.2 %
//! (checked against the closed forms in the tests below).

use statrs::distribution::{Continuous, ContinuousCDF, Normal, StudentsT};

/// Student's t quantile for a two-sided coverage probability `p` at `nu` degrees of freedom
/// (`None`: infinite).
pub fn coverage_factor(nu: Option<f64>, p: f64) -> f64 {
    let q = 0.5 + p / 2.0;
    let normal = statrs::distribution::Normal::new(0.0, 1.0)
        .expect("unit normal")
        .inverse_cdf(q);
    match nu {
        Some(nu) if nu < 1e7 => StudentsT::new(0.0, 1.0, nu.max(1.0))
            .map(|t| t.inverse_cdf(q))
            .unwrap_or(normal),
        _ => normal,
    }
}

/// Points of the density's grid.
pub const GRID_POINTS: usize = 2049;

/// Rectangulars narrower than this many grid steps (half-width) are folded into the normal part.
const FOLD_STEPS: f64 = 4.0;

/// Degrees of freedom above which the normal part is normal rather than Student's t.
const NORMAL_DOF: f64 = 1e4;

/// The errors behind one coefficient: rectangulars by their half-widths, the rest as one
/// normal part (or a scaled Student's t when it has finite degrees of freedom).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ErrorComposition {
    /// Half-width of each rectangular contribution, in the coefficient's unit.
    pub rectangular_half_widths: Vec<f64>,
    /// Standard deviation of the normal part.
    pub normal_sigma: f64,
    /// Degrees of freedom of the normal part; `None` for infinite.
    pub normal_dof: Option<f64>,
}

/// How a coverage factor was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage {
    /// The half-width of the shortest symmetric interval holding `p` of the distribution.
    pub half_width: f64,
    /// `half_width / u_c`.
    pub coverage_factor: f64,
    /// Whether rectangular contributions were convolved (else the normal part's t quantile).
    pub convolved: bool,
}

impl ErrorComposition {
    /// The combined standard uncertainty: the root sum of squares of every part.
    pub fn standard_uncertainty(&self) -> f64 {
        let rect: f64 = self
            .rectangular_half_widths
            .iter()
            .map(|w| w * w / 3.0)
            .sum();
        (self.normal_sigma.powi(2) + rect).sqrt()
    }

    /// The symmetric coverage interval for probability `p` (0.5 < p < 1).
    pub fn coverage(&self, p: f64) -> Coverage {
        let u = self.standard_uncertainty();
        let t_quantile = coverage_factor(self.normal_dof, p);
        if u <= 0.0 || !u.is_finite() {
            return Coverage {
                half_width: 0.0,
                coverage_factor: t_quantile,
                convolved: false,
            };
        }
        let tail_factor = coverage_factor(self.normal_dof, 0.999_99);
        let widths: Vec<f64> = self
            .rectangular_half_widths
            .iter()
            .map(|w| w.abs())
            .filter(|w| *w > 0.0)
            .collect();
        let half_range = widths.iter().sum::<f64>() + tail_factor * self.normal_sigma;
        let step = 2.0 * half_range / (GRID_POINTS - 1) as f64;
        let (wide, narrow): (Vec<f64>, Vec<f64>) =
            widths.iter().partition(|w| **w >= FOLD_STEPS * step);
        if wide.is_empty() {
            return Coverage {
                half_width: t_quantile * u,
                coverage_factor: t_quantile,
                convolved: false,
            };
        }
        let normal_sigma =
            (self.normal_sigma.powi(2) + narrow.iter().map(|w| w * w / 3.0).sum::<f64>()).sqrt();
        let centre = GRID_POINTS / 2;
        let mut density = vec![0.0; GRID_POINTS];
        if normal_sigma >= step {
            let pdf: Box<dyn Fn(f64) -> f64> = match self.normal_dof {
                Some(nu) if nu < NORMAL_DOF => {
                    let t = StudentsT::new(0.0, normal_sigma, nu.max(1.0)).expect("scale > 0");
                    Box::new(move |x| t.pdf(x))
                }
                _ => {
                    let n = Normal::new(0.0, normal_sigma).expect("sigma > 0");
                    Box::new(move |x| n.pdf(x))
                }
            };
            for (j, d) in density.iter_mut().enumerate() {
                *d = pdf((j as f64 - centre as f64) * step);
            }
        } else {
            density[centre] = 1.0;
        }
        for w in &wide {
            density = moving_average(&density, (w / step).round() as usize);
        }
        let total: f64 = density.iter().sum();
        // Mass within |x| <= m steps, growing m until it holds p.
        let mut mass = density[centre] / total;
        let mut m = 0;
        while mass < p && m < centre {
            m += 1;
            let ring = (density[centre - m] + density[centre + m]) / total;
            if mass + ring >= p {
                // Each grid point holds the mass of [x - step/2, x + step/2]: interpolate
                // within the ring's cell.
                let fraction = (p - mass) / ring;
                let half_width = (m as f64 - 0.5 + fraction) * step;
                return Coverage {
                    half_width,
                    coverage_factor: half_width / u,
                    convolved: true,
                };
            }
            mass += ring;
        }
        Coverage {
            half_width: m as f64 * step,
            coverage_factor: m as f64 * step / u,
            convolved: true,
        }
    }
}

/// The centred moving average of `f` over `2 m + 1` points (zero outside the grid).
fn moving_average(f: &[f64], m: usize) -> Vec<f64> {
    if m == 0 {
        return f.to_vec();
    }
    let n = f.len();
    let mut prefix = vec![0.0; n + 1];
    for (j, v) in f.iter().enumerate() {
        prefix[j + 1] = prefix[j] + v;
    }
    let window = (2 * m + 1) as f64;
    (0..n)
        .map(|j| {
            let lo = j.saturating_sub(m);
            let hi = (j + m + 1).min(n);
            (prefix[hi] - prefix[lo]) / window
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: f64 = 0.9545;

    #[test]
    fn one_rectangular_gives_k_of_p_times_sqrt_3() {
        let c = ErrorComposition {
            rectangular_half_widths: vec![1.0],
            ..Default::default()
        };
        let cov = c.coverage(P);
        assert!(cov.convolved);
        assert!((cov.half_width - P).abs() < 2e-3, "{cov:?}");
        assert!(
            (cov.coverage_factor - P * 3f64.sqrt()).abs() < 3e-3,
            "{cov:?}"
        );
        // EA-4/02's 1.65 at 95 %.
        let k95 = c.coverage(0.95).coverage_factor;
        assert!((k95 - 1.645).abs() < 3e-3, "{k95}");
    }

    #[test]
    fn two_equal_rectangulars_give_the_triangular_quantile() {
        // Triangular on [-2, 2]: P(|X| <= x) = 1 - (1 - x / 2)^2.
        let c = ErrorComposition {
            rectangular_half_widths: vec![1.0, 1.0],
            ..Default::default()
        };
        let x = 2.0 * (1.0 - (1.0 - P).sqrt());
        let cov = c.coverage(P);
        assert!((cov.half_width - x).abs() < 3e-3, "{cov:?} vs {x}");
    }

    #[test]
    fn a_normal_part_alone_keeps_students_t() {
        let c = ErrorComposition {
            normal_sigma: 2.0,
            normal_dof: Some(10.0),
            ..Default::default()
        };
        let cov = c.coverage(P);
        assert!(!cov.convolved);
        assert!((cov.coverage_factor - 2.28).abs() < 0.01, "{cov:?}");
    }

    #[test]
    fn a_small_rectangular_beside_a_normal_leaves_k_near_2() {
        let c = ErrorComposition {
            rectangular_half_widths: vec![0.3],
            normal_sigma: 1.0,
            normal_dof: None,
        };
        let k = c.coverage(P).coverage_factor;
        assert!((1.98..=2.003).contains(&k), "{k}");
    }

    #[test]
    fn a_rectangular_and_an_equal_normal_match_a_monte_carlo() {
        // X = R + N, R uniform on [-sqrt 3, sqrt 3], N standard normal: both of unit variance.
        use rand::{Rng, SeedableRng};
        let c = ErrorComposition {
            rectangular_half_widths: vec![3f64.sqrt()],
            normal_sigma: 1.0,
            normal_dof: None,
        };
        let cov = c.coverage(P);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let normal = rand_distr::StandardNormal;
        let n = 400_000;
        let inside = (0..n)
            .filter(|_| {
                let r: f64 = rng.random_range(-3f64.sqrt()..3f64.sqrt());
                let z: f64 = rng.sample(normal);
                (r + z).abs() <= cov.half_width
            })
            .count() as f64
            / n as f64;
        assert!((inside - P).abs() < 1.5e-3, "{inside} for {cov:?}");
    }
}
