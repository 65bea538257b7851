//! Why a session stops before its plan is done ([`Halt`]), and why one attempt at a stop gave
//! no reading.

use trical_instruments::Error as InstrumentError;

/// Why a session stops before the plan is done.
#[derive(Debug, Clone, PartialEq)]
pub enum Halt {
    /// Paused by a client.
    Pause,
    /// Aborted, with the reason.
    Abort(String),
    /// The daemon is shutting down.
    Shutdown,
    /// A fault that cannot be waited out, with the reason.
    Fail(String),
    /// The run's journal is at fault (a write of the data disk failed): the step in progress
    /// is abandoned, and the plan's walk waits the fault out before it goes on.
    Journal,
}

/// Why one attempt at a stop did not give a reading.
pub(super) enum StopError {
    Halt(Halt),
    Instrument(InstrumentError),
    Unstable(String),
    /// Adaptive settling's limit passed with a channel still moving.
    Unsettled(String),
}

impl From<Halt> for StopError {
    fn from(h: Halt) -> Self {
        StopError::Halt(h)
    }
}

impl From<InstrumentError> for StopError {
    fn from(e: InstrumentError) -> Self {
        StopError::Instrument(e)
    }
}
