//! The SCPI conversation shared by the 34401A and 34970A drivers, over a [`Transport`]:
//! the set-up sequence (remote mode, clear status, identity check, configuration commands,
//! error-queue check) and the `READ?` measurement. Every query's reply is read before the
//! next command is sent.

use std::time::Duration;

use crate::error::{Error, Result};
use crate::scpi::{self, Identity};
use crate::transport::Transport;

/// Runs the SCPI set-up on `transport`: `SYST:REM`, `*CLS`, `*IDN?` (the model must be one
/// of `models`), then each of `configuration` in order, then `SYST:ERR?`, which must answer
/// `+0,"No error"`. Returns the identity.
pub(crate) fn run_setup(
    transport: &mut Transport,
    models: &[&str],
    configuration: &[String],
) -> Result<Identity> {
    transport.discard_input()?;
    transport.write_line("SYST:REM")?;
    transport.write_line("*CLS")?;
    let identity = identify(transport, models)?;
    for command in configuration {
        transport.write_line(command)?;
    }
    check_error_queue(transport, "set-up")?;
    tracing::info!(port = %transport.path(), identity = %identity.raw, "set up");
    Ok(identity)
}

/// Queries `*IDN?` and checks that the model field is one of `models` (case-insensitive).
pub(crate) fn identify(transport: &mut Transport, models: &[&str]) -> Result<Identity> {
    let reply = transport.query("*IDN?")?;
    let identity =
        scpi::parse_identity(&reply).map_err(|e| e.at(transport.path(), "*IDN?", &reply))?;
    if !models
        .iter()
        .any(|m| m.eq_ignore_ascii_case(&identity.model))
    {
        return Err(Error::WrongIdentity {
            port: transport.path().to_owned(),
            expected: models.join(" or "),
            got: identity.raw,
        });
    }
    Ok(identity)
}

/// Queries `SYST:ERR?`; an entry other than `+0,"No error"` is an [`Error::Instrument`]
/// with the instrument's code and text, reported as found after `after`.
pub(crate) fn check_error_queue(transport: &mut Transport, after: &str) -> Result<()> {
    let reply = transport.query("SYST:ERR?")?;
    match scpi::parse_error_entry(&reply) {
        Ok(None) => Ok(()),
        Ok(Some((code, text))) => {
            Err(scpi::instrument_error(code, text).at(transport.path(), after, &reply))
        }
        Err(e) => Err(e.at(transport.path(), "SYST:ERR?", &reply)),
    }
}

/// Sends `READ?` and parses the `expected` values of its reply, waiting at most `timeout`.
pub(crate) fn read_values_v(
    transport: &mut Transport,
    expected: usize,
    timeout: Duration,
) -> Result<Vec<f64>> {
    let reply = transport.query_within("READ?", timeout)?;
    scpi::parse_readings_v(&reply, expected).map_err(|e| e.at(transport.path(), "READ?", &reply))
}
