//! One averaged reading of a test stop: a row of `readings.csv` (architecture.md schema).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::geometry::Mounting;

/// One averaged stop: where the block was and what the three channels read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// The mounting.
    pub mounting: Mounting,
    /// Pass number, 1-based.
    pub pass: u32,
    /// Position within the pass, 1-based (1..9 in the eight-point test).
    pub position: u32,
    /// Commanded platform angle, degrees.
    pub phi_set_deg: f64,
    /// The encoder's reading of the shaft, degrees, when there is an encoder.
    pub phi_read_deg: Option<f64>,
    /// Mean voltages `(Ux, Uy, Uz)`, volts.
    pub u_v: [f64; 3],
    /// Sample standard deviations of the samples averaged into `u_v`, volts.
    pub std_v: Option<[f64; 3]>,
    /// Number of samples averaged.
    pub n_samples: u32,
    /// Temperature at the stop, degrees Celsius.
    pub temperature_c: Option<f64>,
    /// UTC time of the stop, RFC 3339 text as recorded.
    pub time_utc: Option<String>,
    /// How the stop settled, when the daemon judged it from the readings (adaptive
    /// settling); `None` for a fixed settle time and for older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settling: Option<StopSettling>,
}

/// How one stop settled ([`crate::settling`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StopSettling {
    /// Seconds from the end of the move until the stop was judged settled (or the settling
    /// limit passed).
    pub settle_s: f64,
    /// Each channel's fitted transient left when averaging began, volts (signed).
    pub residual_v: [f64; 3],
    /// Judged settled; `false`: the limit passed first and the stop is a deviation.
    pub settled: bool,
}

impl Reading {
    /// The voltages as a vector.
    pub fn voltages(&self) -> Vector3<f64> {
        Vector3::from(self.u_v)
    }

    /// The angle the solver uses: the encoder's where present, else the commanded one.
    pub fn phi_used_deg(&self) -> f64 {
        self.phi_read_deg.unwrap_or(self.phi_set_deg)
    }

    /// Standard error of the mean voltage per channel (`std / sqrt(n)`), when stds are present.
    pub fn std_of_mean_v(&self) -> Option<[f64; 3]> {
        let n = (self.n_samples.max(1)) as f64;
        self.std_v
            .map(|s| [s[0] / n.sqrt(), s[1] / n.sqrt(), s[2] / n.sqrt()])
    }
}
