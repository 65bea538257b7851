//! A serialisable summary of a [`Solution`]: the shape of `trical solve --json` and of a run's
//! `result.json`. Units are in the field names.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::estimate::AngleCorrection;
use crate::gravity::{gravity_check, GravityCheck, DEFAULT_G_ADMISSIBLE_G};
use crate::model::{Coefficients, ModelError};
use crate::reading::Reading;
use crate::solve::diagnosis::FitDiagnosis;
use crate::solve::{ModelSelection, PassDrift, Solution};
use crate::uncertainty::Uncertainty;

/// The 12 coefficients as plain arrays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoefficientsReport {
    /// `[U0x, U0y, U0z]`, volts.
    pub u0_v: [f64; 3],
    /// `K` row by row, V/g.
    pub k_v_per_g: [[f64; 3]; 3],
    /// The second-order model's terms, one row of six per channel in the order `xx, yy, zz,
    /// xy, xz, yz` (V/g^2); absent for the linear model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_order_v_per_g2: Option<[[f64; 6]; 3]>,
}

impl From<&Coefficients> for CoefficientsReport {
    fn from(c: &Coefficients) -> Self {
        CoefficientsReport {
            u0_v: c.u0_array(),
            k_v_per_g: c.k_rows(),
            second_order_v_per_g2: c.second_order.map(|q| q.q_v_per_g2),
        }
    }
}

impl CoefficientsReport {
    /// The coefficients back (with their second-order terms).
    pub fn coefficients(&self) -> Coefficients {
        let mut c = Coefficients::new(self.u0_v, self.k_v_per_g);
        c.second_order = self
            .second_order_v_per_g2
            .map(|q| crate::second_order::SecondOrder { q_v_per_g2: q });
        c
    }
}

/// One flagged row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualReport {
    /// 1-based data row.
    pub row: usize,
    /// Measured minus model, volts.
    pub residual_v: [f64; 3],
    /// Residual over the channel's robust scale.
    pub normalized: [f64; 3],
}

/// Everything a person or a script needs from a solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolutionReport {
    /// `closed-form`, `least-squares` or `mounting-aware`.
    pub solver: String,
    /// `linear` or `second-order`: the model of the coefficients.
    #[serde(default = "linear_model")]
    pub model: String,
    /// The `auto` model's nested-model test, when the model was chosen by it.
    #[serde(default)]
    pub model_selection: Option<ModelSelection>,
    /// Local g used, m/s^2.
    pub g_mps2: f64,
    /// The coefficients.
    pub coefficients: CoefficientsReport,
    /// Their combined standard uncertainties (type A and B, GUM).
    pub std: Option<CoefficientsReport>,
    /// The 12x12 combined covariance (order `U0x..U0z, Kxx, Kxy, .., Kzz`), when there is one.
    pub covariance: Option<Vec<Vec<f64>>>,
    /// The GUM uncertainty: the budget of each coefficient (contributions, `u`, `nu_eff`, `k`,
    /// `U`), the type A covariance, the correlation matrix and the tolerances used. Absent from
    /// results made before it existed.
    #[serde(default)]
    pub uncertainty: Option<Uncertainty>,
    /// Non-orthogonality angles `theta_ji`, arc-seconds.
    pub non_orthogonality_arcsec: BTreeMap<String, f64>,
    /// RMS of the residuals, volts.
    pub residual_rms_v: Option<f64>,
    /// Chi-square against the rows' stds, when every row has them.
    pub chi_square: Option<f64>,
    /// Residual degrees of freedom.
    pub degrees_of_freedom: usize,
    /// Flagged rows (1-based data rows).
    pub outliers: Vec<usize>,
    /// Rows left out of this solution (1-based).
    pub excluded: Vec<usize>,
    /// Residuals per row used.
    pub residuals: Vec<ResidualReport>,
    /// Rotation of each mounting, arc-seconds (mounting-aware only).
    pub mounting_rotation_arcsec: Option<BTreeMap<String, [f64; 3]>>,
    /// Their standard deviations, arc-seconds.
    pub mounting_rotation_std_arcsec: Option<BTreeMap<String, [f64; 3]>>,
    /// Shaft tilt, arc-seconds (mounting-aware only).
    pub shaft_tilt_arcsec: Option<f64>,
    /// Its standard deviation.
    pub shaft_tilt_std_arcsec: Option<f64>,
    /// Directions held by the priors alone.
    pub undetermined: Vec<String>,
    /// Each stop's estimated angle correction against its recorded angle (mounting-aware
    /// only; `row` is the 1-based data row), with its residual against the encoder in sigma.
    #[serde(default)]
    pub angle_corrections: Vec<AngleCorrection>,
    /// The rows (1-based) whose angle correction is far beyond the encoder's noise
    /// ([`crate::estimate::ANGLE_SUSPECT_SIGMA`]): a slipped head, a misread encoder.
    #[serde(default)]
    pub suspect_angles: Vec<usize>,
    /// Full-turn difference of each pass.
    pub drift: Vec<PassDrift>,
    /// What the residuals look like (chi-square against its 99.9 % quantile, the patterns).
    #[serde(default)]
    pub fit_diagnosis: Option<FitDiagnosis>,
    /// `|a|` at every attitude of the test itself against the admissible band.
    pub gravity_check: GravityCheck,
    /// Remarks.
    pub notes: Vec<String>,
}

impl SolutionReport {
    /// Summarises `solution` of `readings` at local gravity `g_mps2`; the gravity check uses the
    /// test's own attitudes and the seed's admissible error.
    pub fn new(solution: &Solution, readings: &[Reading], g_mps2: f64) -> Result<Self, ModelError> {
        let voltages: Vec<_> = readings.iter().map(Reading::voltages).collect();
        let check = gravity_check(
            &solution.coefficients,
            &voltages,
            g_mps2,
            DEFAULT_G_ADMISSIBLE_G,
        )?;
        let names = |m: &BTreeMap<crate::Mounting, [f64; 3]>| {
            m.iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect::<BTreeMap<_, _>>()
        };
        let bench = solution.bench.as_ref();
        Ok(SolutionReport {
            solver: solution.solver.to_string(),
            model: if solution.coefficients.second_order.is_some() {
                "second-order"
            } else {
                "linear"
            }
            .to_string(),
            model_selection: solution.model_selection,
            g_mps2,
            coefficients: (&solution.coefficients).into(),
            std: solution.std().as_ref().map(CoefficientsReport::from),
            covariance: solution.covariance.map(|c| {
                (0..12)
                    .map(|i| (0..12).map(|j| c[(i, j)]).collect())
                    .collect()
            }),
            uncertainty: solution.uncertainty.clone(),
            non_orthogonality_arcsec: solution
                .coefficients
                .non_orthogonality()
                .named_arcsec()
                .into_iter()
                .collect(),
            residual_rms_v: Some(solution.residual_rms_v),
            chi_square: solution.chi_square,
            degrees_of_freedom: solution.degrees_of_freedom,
            outliers: solution.outliers.iter().map(|r| r + 1).collect(),
            excluded: solution.excluded.iter().map(|r| r + 1).collect(),
            residuals: solution
                .residuals
                .iter()
                .map(|r| ResidualReport {
                    row: r.row + 1,
                    residual_v: r.residual_v,
                    normalized: r.normalized,
                })
                .collect(),
            mounting_rotation_arcsec: bench.map(|b| names(&b.mounting_rotation_arcsec)),
            mounting_rotation_std_arcsec: bench.map(|b| names(&b.mounting_rotation_std_arcsec)),
            shaft_tilt_arcsec: bench.map(|b| b.shaft_tilt_arcsec),
            shaft_tilt_std_arcsec: bench.map(|b| b.shaft_tilt_std_arcsec),
            undetermined: bench.map(|b| b.undetermined.clone()).unwrap_or_default(),
            angle_corrections: bench
                .map(|b| {
                    b.angle_corrections
                        .iter()
                        .map(|c| AngleCorrection {
                            row: c.row + 1,
                            ..*c
                        })
                        .collect()
                })
                .unwrap_or_default(),
            suspect_angles: bench
                .map(|b| {
                    b.angle_corrections
                        .iter()
                        .filter(|c| c.suspect)
                        .map(|c| c.row + 1)
                        .collect()
                })
                .unwrap_or_default(),
            drift: solution.drift.clone(),
            fit_diagnosis: solution.fit_diagnosis.clone(),
            gravity_check: check,
            notes: solution.notes.clone(),
        })
    }
}

fn linear_model() -> String {
    "linear".to_string()
}
