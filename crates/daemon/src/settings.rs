//! The run engine's settings, taken from the configuration: how the stand is driven, how a
//! stop is measured, and how faults are waited out.

use std::time::Duration;

/// How the platform gets to an angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StandKind {
    /// An operator turns the dividing head; the encoder confirms.
    Manual,
    /// The daemon commands the stage; the encoder confirms.
    Motorised,
}

impl StandKind {
    /// `manual` or `motorised`.
    pub fn name(self) -> &'static str {
        match self {
            StandKind::Manual => "manual",
            StandKind::Motorised => "motorised",
        }
    }
}

/// Everything the engine needs to take and check stops.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineSettings {
    /// Manual or motorised.
    pub stand: StandKind,
    /// How close the encoder must read to the target, degrees.
    pub angle_tolerance_deg: f64,
    /// How long the shaft must stay still before a stop is measured.
    pub stillness_window: Duration,
    /// How much it may move in that window (and during a measurement), degrees.
    pub stillness_tolerance_deg: f64,
    /// How often the encoder is read while waiting for the operator.
    pub poll_interval: Duration,
    /// Settling time after the shaft is in place.
    pub settle: Duration,
    /// Samples averaged per stop.
    pub samples_per_stop: usize,
    /// Largest sample std of a channel before the stop is measured again, volts.
    pub max_std_v: f64,
    /// How many times a stop is measured again before that is a fault.
    pub max_remeasure: u32,
    /// First back-off of a reconnect.
    pub backoff_initial: Duration,
    /// Longest back-off.
    pub backoff_max: Duration,
    /// How long a run may stay suspended before it fails.
    pub suspend_limit: Duration,
    /// Local gravity, m/s^2.
    pub g_mps2: f64,
    /// The gravity check's tilt of the block (its Y axis away from the shaft), degrees.
    pub check_beta_deg: f64,
}
