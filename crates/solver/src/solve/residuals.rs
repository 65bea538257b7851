//! The residuals of a solution: per row, and the full-turn drift of each pass.

use serde::{Deserialize, Serialize};

use crate::geometry::Mounting;

/// Residual of one row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RowResidual {
    /// 0-based index into the input readings.
    pub row: usize,
    /// Measured minus model voltages, volts.
    pub residual_v: [f64; 3],
    /// Residuals divided by the channel's robust residual scale.
    pub normalized: [f64; 3],
}

/// The full-turn difference of one pass: position 9 minus position 1, per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PassDrift {
    /// Mounting.
    pub mounting: Mounting,
    /// Pass.
    pub pass: u32,
    /// `U(9) - U(1)`, volts.
    pub delta_v: [f64; 3],
}
