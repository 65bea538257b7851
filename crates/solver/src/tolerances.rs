//! The bench's stated tolerances: what the GUM budget propagates (type B) and what the
//! mounting-aware estimator takes as its angle priors, as a configuration file writes them
//! ([`TolerancesConfig`]) and as the solver uses them ([`BenchTolerances`]).

use serde::{Deserialize, Serialize};

/// What a lab knows of an error within its stated bound, and so the standard uncertainty the
/// bound gives (GUM 4.3). A configuration file writes `"rectangular"` or `{ normal_k = 2.0 }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundDistribution {
    /// Only the bound is known: the error is as likely anywhere within it (GUM 4.3.7),
    /// `u = bound / sqrt 3`. The default, and the right statement for a bare tolerance or a
    /// manufacturer's specification that states no confidence level (EA-4/02 M:2022, 3.3.3).
    #[default]
    Rectangular,
    /// The bound is `k` standard deviations of a normal distribution (GUM 4.3.3-4.3.4): a
    /// calibration certificate's `U` at its `k`, a specification stated at a confidence level
    /// (95 %: `k = 1.96`), or the spread an inspection measured. `u = bound / k`.
    NormalK(f64),
}

impl BoundDistribution {
    /// The standard uncertainty of an error stated by `bound` with this distribution.
    pub fn standard_uncertainty(self, bound: f64) -> f64 {
        match self {
            BoundDistribution::Rectangular => bound / 3f64.sqrt(),
            BoundDistribution::NormalK(k) => bound / k,
        }
    }

    /// Whether the error is rectangular (else normal).
    pub fn is_rectangular(self) -> bool {
        self == BoundDistribution::Rectangular
    }

    /// The distribution's name in a budget table: `rectangular` or `normal`.
    pub fn name(self) -> &'static str {
        match self {
            BoundDistribution::Rectangular => "rectangular",
            BoundDistribution::NormalK(_) => "normal",
        }
    }

    /// How a statement of the tolerances describes a bound: `rectangular` or
    /// `normal, the bound 2 sigma`.
    pub fn describe(self) -> String {
        match self {
            BoundDistribution::Rectangular => "rectangular".to_string(),
            BoundDistribution::NormalK(k) => format!("normal, the bound {k} sigma"),
        }
    }

    /// Checks a stated distribution; the error names `field` and says what is wrong.
    pub fn validate(self, field: &str) -> Result<(), String> {
        match self {
            BoundDistribution::NormalK(k) if !(k.is_finite() && k >= 1.0) => Err(format!(
                "{field} = {{ normal_k = {k} }}: the bound must be at least one standard \
                 deviation (normal_k >= 1; 2 for a certificate's U at k = 2, 1.96 for 95 %)"
            )),
            _ => Ok(()),
        }
    }
}

/// A voltmeter's accuracy specification for its calibration interval, as the manufacturer
/// states it: `+-(reading_ppm of the reading + range_ppm of the range)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VoltmeterAccuracy {
    /// The part proportional to the reading, parts per million.
    pub reading_ppm: f64,
    /// The part proportional to the range, parts per million of `range_v`.
    pub range_ppm: f64,
    /// The range the channel is measured on, volts.
    pub range_v: f64,
    /// How the specification's bound is distributed (rectangular unless the manufacturer states
    /// a confidence level).
    #[serde(default)]
    pub distribution: BoundDistribution,
}

impl VoltmeterAccuracy {
    /// The HP/Agilent 34401A's 1-year DC voltage accuracy on the 10 V range,
    /// `+-(0.0035 % of reading + 0.0005 % of range)` (34401A User's Guide, chapter 8
    /// "Specifications", DC characteristics; its service guide's 1-year test limit at 10 V,
    /// +-400 uV, is the same figure). The 34970A's internal DMM has the same 1-year figure.
    pub fn hp34401a_one_year_10v() -> Self {
        VoltmeterAccuracy {
            reading_ppm: 35.0,
            range_ppm: 5.0,
            range_v: 10.0,
            distribution: BoundDistribution::Rectangular,
        }
    }

    /// No systematic voltmeter error (an ideal voltmeter).
    pub fn ideal() -> Self {
        VoltmeterAccuracy {
            reading_ppm: 0.0,
            range_ppm: 0.0,
            range_v: 10.0,
            distribution: BoundDistribution::Rectangular,
        }
    }

    /// Bound of the gain error, as a fraction.
    pub fn gain_bound(&self) -> f64 {
        self.reading_ppm * 1e-6
    }

    /// Bound of the offset error, volts.
    pub fn offset_bound_v(&self) -> f64 {
        self.range_ppm * 1e-6 * self.range_v
    }
}

/// The bench's stated tolerances: what the type B uncertainty is computed from. The angles are
/// method.md section 4's alpha1..alpha4 with the same conventions as
/// [`crate::simulate::BenchErrorMagnitudes`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BenchTolerances {
    /// alpha1: bound of the shaft's tilt, arc-seconds.
    pub shaft_tilt_arcsec: f64,
    /// How alpha1's bound is distributed.
    #[serde(default)]
    pub shaft_tilt_distribution: BoundDistribution,
    /// alpha2: bound of the error of the zero of the angle, arc-seconds.
    pub phi_zero_arcsec: f64,
    /// How alpha2's bound is distributed.
    #[serde(default)]
    pub phi_zero_distribution: BoundDistribution,
    /// alpha3: bound of the bracket's rotation per axis and mounting, arc-seconds.
    pub bracket_arcsec: f64,
    /// How alpha3's bound is distributed.
    #[serde(default)]
    pub bracket_distribution: BoundDistribution,
    /// alpha4: three-sigma bound of the dividing head's setting error (normal), arc-seconds;
    /// used for estimators or rows without an encoder reading.
    pub angle_setting_arcsec: f64,
    /// One-sigma noise of the encoder's reading, arc-seconds.
    pub encoder_noise_arcsec: f64,
    /// The encoder's resolution (its quantisation step), arc-seconds.
    pub encoder_resolution_arcsec: f64,
    /// Each channel's voltmeter (`Ux`, `Uy`, `Uz`).
    pub voltmeters: [VoltmeterAccuracy; 3],
    /// Whether one voltmeter measures every channel (a scanning DMM): its gain and offset
    /// errors are then common to the three channels.
    pub shared_voltmeter: bool,
}

impl BenchTolerances {
    /// The seed's bench (method.md section 4: alpha1 = alpha2 = 5", alpha3 = 90", alpha4 = 10"),
    /// an exact encoder, and a 34401A on the 10 V range per channel.
    pub fn seed() -> Self {
        BenchTolerances {
            shaft_tilt_arcsec: 5.0,
            shaft_tilt_distribution: BoundDistribution::Rectangular,
            phi_zero_arcsec: 5.0,
            phi_zero_distribution: BoundDistribution::Rectangular,
            bracket_arcsec: 90.0,
            bracket_distribution: BoundDistribution::Rectangular,
            angle_setting_arcsec: 10.0,
            encoder_noise_arcsec: 0.0,
            encoder_resolution_arcsec: 0.0,
            voltmeters: [VoltmeterAccuracy::hp34401a_one_year_10v(); 3],
            shared_voltmeter: false,
        }
    }

    /// No bench error at all: the uncertainty is type A only.
    pub fn none() -> Self {
        BenchTolerances {
            shaft_tilt_arcsec: 0.0,
            shaft_tilt_distribution: BoundDistribution::Rectangular,
            phi_zero_arcsec: 0.0,
            phi_zero_distribution: BoundDistribution::Rectangular,
            bracket_arcsec: 0.0,
            bracket_distribution: BoundDistribution::Rectangular,
            angle_setting_arcsec: 0.0,
            encoder_noise_arcsec: 0.0,
            encoder_resolution_arcsec: 0.0,
            voltmeters: [VoltmeterAccuracy::ideal(); 3],
            shared_voltmeter: false,
        }
    }
}

/// A lab's bench: the seed's angles, an encoder of 1" noise read to 0.36" (0.0001 deg), a
/// 34401A per channel ([`TolerancesConfig::default`]).
impl Default for BenchTolerances {
    fn default() -> Self {
        TolerancesConfig::default().tolerances(false)
    }
}

/// The bench's tolerances as a configuration file writes them (tricald's `[uncertainty]`
/// table, `trical solve --tolerances`), one voltmeter specification for every channel. The angles are method.md section 4's
/// alpha1..alpha4; the defaults are the seed's bench, an encoder of 1" noise read to 0.0001 deg,
/// and a 34401A (or the 34970A's DMM) on its 10 V range for its 1-year specification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TolerancesConfig {
    /// alpha1: bound of the shaft's tilt, arc-seconds. Default 5.
    pub shaft_tilt_arcsec: f64,
    /// How alpha1's bound is distributed. Default rectangular.
    pub shaft_tilt_distribution: BoundDistribution,
    /// alpha2: bound of the error of the angle's zero, arc-seconds. Default 5.
    pub phi_zero_arcsec: f64,
    /// How alpha2's bound is distributed. Default rectangular.
    pub phi_zero_distribution: BoundDistribution,
    /// alpha3: bound of the bracket's rotation per axis and mounting, arc-seconds. Default 90.
    pub bracket_arcsec: f64,
    /// How alpha3's bound is distributed. Default rectangular.
    pub bracket_distribution: BoundDistribution,
    /// alpha4: three-sigma bound of the head's setting error (normal), arc-seconds; used where
    /// an estimator does not use the encoder. Default 10.
    pub angle_setting_arcsec: f64,
    /// One-sigma noise of the encoder's reading, arc-seconds. Default 1.
    pub encoder_noise_arcsec: f64,
    /// The encoder's resolution (its display step), arc-seconds. Default 0.36 (0.0001 deg).
    pub encoder_resolution_arcsec: f64,
    /// The voltmeters' accuracy, part proportional to the reading, ppm. Default 35 (34401A,
    /// 1 year, 10 V range: 0.0035 %).
    pub voltmeter_reading_ppm: f64,
    /// ... part proportional to the range, ppm of the range. Default 5 (0.0005 %).
    pub voltmeter_range_ppm: f64,
    /// ... the range the channels are measured on, volts. Default 10.
    pub voltmeter_range_v: f64,
    /// How the voltmeters' specification is distributed. Default rectangular (a specification
    /// without a stated confidence level, as the 34401A's).
    pub voltmeter_distribution: BoundDistribution,
}

impl Default for TolerancesConfig {
    fn default() -> Self {
        let meter = VoltmeterAccuracy::hp34401a_one_year_10v();
        TolerancesConfig {
            shaft_tilt_arcsec: 5.0,
            shaft_tilt_distribution: BoundDistribution::Rectangular,
            phi_zero_arcsec: 5.0,
            phi_zero_distribution: BoundDistribution::Rectangular,
            bracket_arcsec: 90.0,
            bracket_distribution: BoundDistribution::Rectangular,
            angle_setting_arcsec: 10.0,
            encoder_noise_arcsec: 1.0,
            encoder_resolution_arcsec: 0.36,
            voltmeter_reading_ppm: meter.reading_ppm,
            voltmeter_range_ppm: meter.range_ppm,
            voltmeter_range_v: meter.range_v,
            voltmeter_distribution: meter.distribution,
        }
    }
}

impl TolerancesConfig {
    /// The solver's tolerances; `shared_voltmeter` when one scanner reads every channel.
    pub fn tolerances(&self, shared_voltmeter: bool) -> BenchTolerances {
        let meter = VoltmeterAccuracy {
            reading_ppm: self.voltmeter_reading_ppm,
            range_ppm: self.voltmeter_range_ppm,
            range_v: self.voltmeter_range_v,
            distribution: self.voltmeter_distribution,
        };
        BenchTolerances {
            shaft_tilt_arcsec: self.shaft_tilt_arcsec,
            shaft_tilt_distribution: self.shaft_tilt_distribution,
            phi_zero_arcsec: self.phi_zero_arcsec,
            phi_zero_distribution: self.phi_zero_distribution,
            bracket_arcsec: self.bracket_arcsec,
            bracket_distribution: self.bracket_distribution,
            angle_setting_arcsec: self.angle_setting_arcsec,
            encoder_noise_arcsec: self.encoder_noise_arcsec,
            encoder_resolution_arcsec: self.encoder_resolution_arcsec,
            voltmeters: [meter; 3],
            shared_voltmeter,
        }
    }
}

impl TolerancesConfig {
    /// Checks every value: angles and ppm zero or positive, the range positive. The error names
    /// the field and says what is wrong.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (name, value) in [
            ("shaft_tilt_arcsec", self.shaft_tilt_arcsec),
            ("phi_zero_arcsec", self.phi_zero_arcsec),
            ("bracket_arcsec", self.bracket_arcsec),
            ("angle_setting_arcsec", self.angle_setting_arcsec),
            ("encoder_noise_arcsec", self.encoder_noise_arcsec),
            ("encoder_resolution_arcsec", self.encoder_resolution_arcsec),
            ("voltmeter_reading_ppm", self.voltmeter_reading_ppm),
            ("voltmeter_range_ppm", self.voltmeter_range_ppm),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err((
                    name,
                    format!("{name} = {value} must be zero or a positive number"),
                ));
            }
        }
        if !(self.voltmeter_range_v.is_finite() && self.voltmeter_range_v > 0.0) {
            return Err((
                "voltmeter_range_v",
                format!(
                    "voltmeter_range_v = {} must be a positive range in volts",
                    self.voltmeter_range_v
                ),
            ));
        }
        for (name, distribution) in [
            ("shaft_tilt_distribution", self.shaft_tilt_distribution),
            ("phi_zero_distribution", self.phi_zero_distribution),
            ("bracket_distribution", self.bracket_distribution),
            ("voltmeter_distribution", self.voltmeter_distribution),
        ] {
            distribution.validate(name).map_err(|e| (name, e))?;
        }
        Ok(())
    }
}
