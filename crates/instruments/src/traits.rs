//! The instrument traits the daemon programs against: [`Instrument`] (what every driver
//! has: port, identity, reconnect), [`Voltmeter`], [`AngleReadout`], [`RotaryStage`] and
//! [`Chamber`].
//! No protocol detail appears here.

use serde::{Deserialize, Serialize};

use crate::error::Result;

/// What every instrument driver offers. Drivers are `Send` so an actor thread can own one.
pub trait Instrument: Send {
    /// The path of the port the instrument is on.
    fn port(&self) -> &str;

    /// The instrument's identity string for the records (e.g. the `*IDN?` reply), if the
    /// instrument reports one.
    fn identity(&self) -> Option<&str>;

    /// Closes the port, waits, reopens it and re-runs the instrument's set-up (volatile
    /// configuration such as NPLC is lost when a link drops).
    fn reconnect(&mut self) -> Result<()>;
}

/// A voltmeter (or scanner) measuring one or more DC voltages per reading.
pub trait Voltmeter: Instrument {
    /// Triggers one reading and returns its values in volts: the configured number of samples
    /// (34401A) or one value per channel in scan-list order (34970A). An overload is
    /// [`crate::Error::Overload`], never a number.
    fn read_volts(&mut self) -> Result<Vec<f64>>;

    /// True when the host can arm and trigger the meter ([`Voltmeter::arm`] then
    /// [`Voltmeter::trigger`] then [`Voltmeter::read_volts`]), so that several meters take
    /// their readings at the same instants (a shared software trigger: `TRIG:SOUR BUS` and
    /// `*TRG` on the Truevolt meters). False by default: `read_volts` triggers by itself.
    fn shares_trigger(&self) -> bool {
        false
    }

    /// Arms the next reading to wait for [`Voltmeter::trigger`] (`INIT` with a bus trigger);
    /// a no-op without a shared trigger.
    fn arm(&mut self) -> Result<()> {
        Ok(())
    }

    /// Triggers an armed reading (`*TRG`); a no-op without a shared trigger.
    fn trigger(&mut self) -> Result<()> {
        Ok(())
    }
}

/// An angle readout (encoder display) of the dividing head.
pub trait AngleReadout: Instrument {
    /// Requests and returns the current angle in degrees, normalised to `[0, 360)`.
    fn read_deg(&mut self) -> Result<f64>;
}

/// The motion state of a rotary stage, independent of the controller's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StageState {
    /// Powered but not homed: absolute moves are not possible yet.
    NotReferenced,
    /// Configuration mode.
    Configuring,
    /// Homing in progress.
    Homing,
    /// Moving.
    Moving,
    /// Referenced and at rest: ready for a move.
    Ready,
    /// Motor disabled: a fault.
    Disabled,
    /// Jogging (manual motion).
    Jogging,
    /// A state code the driver does not know.
    Unknown,
}

/// A stage's state together with the faults it reports.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageStatus {
    /// The motion state.
    pub state: StageState,
    /// Human-readable descriptions of every fault flag raised (empty when none).
    pub faults: Vec<String>,
}

impl StageStatus {
    /// True when the stage is disabled or reports a fault flag.
    pub fn is_fault(&self) -> bool {
        self.state == StageState::Disabled || !self.faults.is_empty()
    }
}

/// A motorised rotary stage.
pub trait RotaryStage: Instrument {
    /// Homes the stage (finds its reference) and waits until it is ready.
    fn home(&mut self) -> Result<()>;

    /// Moves to the absolute angle `target_deg` and waits until the stage is ready and
    /// within tolerance of the target, or the move's timeout expires.
    fn move_to_deg(&mut self, target_deg: f64) -> Result<()>;

    /// The current position in degrees, as the controller reports it.
    fn position_deg(&mut self) -> Result<f64>;

    /// The current state and faults.
    fn state(&mut self) -> Result<StageStatus>;

    /// Stops any motion at once.
    fn stop(&mut self) -> Result<()>;
}

/// A thermal chamber's temperature controller: its process value (the controlled temperature,
/// usually the chamber air) and its set point, in degrees Celsius.
pub trait Chamber: Instrument {
    /// The process value now, C (the controller's resolution, e.g. 0.1 C).
    fn read_temperature_c(&mut self) -> Result<f64>;

    /// Sends a new set point, C. A value that is not a number or lies outside the driver's
    /// configured range is refused with [`crate::Error::Config`] before anything is sent;
    /// the controller keeps the value to its own resolution (read it back with
    /// [`Chamber::read_set_point_c`]).
    fn set_point_c(&mut self, celsius: f64) -> Result<()>;

    /// The set point the controller holds, C.
    fn read_set_point_c(&mut self) -> Result<f64>;

    /// The block's own temperature, C, when the controller has a sensor on it (a second
    /// input); `None` without one.
    fn read_block_temperature_c(&mut self) -> Result<Option<f64>> {
        Ok(None)
    }
}
