//! The HP/Agilent 34401A digital multimeter, DC volts only, on one channel of the block.
//!
//! Commands end in `\n` (a CR before it is ignored); replies end in `\r\n`. See [`crate::scpi`]
//! for the remote/local rule and the error queue. Handled (long or short forms): `*IDN?`
//! (`HEWLETT-PACKARD,34401A,0,11-5-2`), `*CLS`, `*RST`, `*OPC?`, `*TST?`, `SYST:REM|RWL|LOC`,
//! `SYST:ERR?`, `SYST:VERS?`, `CONF:VOLT:DC [range[,resolution]]`, `CONF?`,
//! `MEAS:VOLT:DC? [range[,resolution]]`, `[SENS:]VOLT[:DC]:NPLC n` and `?`,
//! `[SENS:]VOLT[:DC]:RANG r` and `?`, `[SENS:]VOLT[:DC]:RANG:AUTO ON|OFF`,
//! `[SENS:]ZERO:AUTO ON|OFF|ONCE` and `?`, `TRIG:SOUR IMM|BUS|EXT` and `?`, `TRIG:DEL`,
//! `TRIG:COUN` and `?`, `SAMP:COUN n` and `?`, `READ?`, `INIT`, `FETC?`, `DISP ON|OFF`.
//!
//! `READ?` takes `SAMP:COUN x TRIG:COUN` readings, each after one integration time of
//! `NPLC / 50` simulated seconds (50 Hz mains; the autozero's extra time is not modelled), and
//! replies with them comma-separated. A reading beyond 120 % of a fixed range is an overload
//! (`+9.90000000E+37` with the reading's sign). The trigger source is recorded but every read
//! triggers at once. A resolution argument chooses the NPLC as the real meter's table does.

use std::sync::Arc;

use crate::role::Role;
use crate::scpi::{
    self, format_reading, matches, Command, ErrorQueue, ScpiDevice, ScpiEmulator,
    DATA_OUT_OF_RANGE, DATA_STALE, ILLEGAL_PARAMETER, MISSING_PARAMETER, OVERLOAD_V,
    PARAMETER_NOT_ALLOWED, TOO_MUCH_DATA,
};
use crate::world::Shared;

/// `*IDN?` reply of the 34401A.
pub const IDN_34401A: &str = "HEWLETT-PACKARD,34401A,0,11-5-2";

/// DC voltage ranges, volts.
pub(crate) const RANGES_V: [f64; 5] = [0.1, 1.0, 10.0, 100.0, 1000.0];
/// Integration times, power-line cycles.
pub(crate) const NPLC_STEPS: [f64; 5] = [0.02, 0.2, 1.0, 10.0, 100.0];
/// Resolution of each NPLC step, parts per million of the range (the 34401A's table).
const RESOLUTION_PPM: [f64; 5] = [100.0, 10.0, 3.0, 1.0, 0.3];
/// Readable fraction of a range before an overload.
pub(crate) const OVER_RANGE: f64 = 1.2;
/// Mains frequency, Hz: one power-line cycle is 1/50 s.
pub(crate) const LINE_FREQUENCY_HZ: f64 = 50.0;
/// The most readings one `READ?` may take.
pub(crate) const MAX_READINGS: u32 = 50_000;

/// Smallest range holding `|value_v|`, or an error above the largest.
pub(crate) fn range_for(value_v: f64) -> Result<f64, scpi::ScpiError> {
    RANGES_V
        .into_iter()
        .find(|r| value_v.abs() <= *r)
        .ok_or(DATA_OUT_OF_RANGE)
}

/// The allowed NPLC at or above `value` (the meter rounds up), or an error outside 0.02..=100.
pub(crate) fn nplc_for(value: f64) -> Result<f64, scpi::ScpiError> {
    NPLC_STEPS
        .into_iter()
        .find(|n| value <= *n * (1.0 + 1e-9))
        .filter(|_| value > 0.0)
        .ok_or(DATA_OUT_OF_RANGE)
}

/// The NPLC that gives `resolution_v` on `range_v` (the finest step if none is fine enough).
pub(crate) fn nplc_for_resolution(range_v: f64, resolution_v: f64) -> f64 {
    let ppm = resolution_v.abs() / range_v * 1e6;
    NPLC_STEPS
        .into_iter()
        .zip(RESOLUTION_PPM)
        .find(|(_, step_ppm)| *step_ppm <= ppm * (1.0 + 1e-9))
        .map_or(100.0, |(nplc, _)| nplc)
}

/// Parses `[range[,resolution]]` of `CONF`/`MEAS`: returns `(range, or None for auto, nplc)`.
pub(crate) fn parse_range_resolution(
    params: &[String],
    current_nplc: f64,
) -> Result<(Option<f64>, f64), scpi::ScpiError> {
    if params.len() > 2 {
        return Err(PARAMETER_NOT_ALLOWED);
    }
    let range = match params.first().map(|p| p.to_ascii_uppercase()) {
        None => None,
        Some(p) if p == "AUTO" || p == "DEF" || p == "DEFAULT" => None,
        Some(p) => Some(range_for(scpi::parse_numeric(&p, 0.1, 1000.0, 10.0)?)?),
    };
    let nplc = match params.get(1).map(|p| p.to_ascii_uppercase()) {
        None => current_nplc,
        Some(p) if p == "DEF" || p == "DEFAULT" => 10.0,
        Some(p) if p == "MIN" || p == "MINIMUM" => 100.0,
        Some(p) if p == "MAX" || p == "MAXIMUM" => 0.02,
        Some(p) => {
            let resolution = scpi::parse_numeric(&p, 0.0, 0.0, 0.0)?;
            if resolution <= 0.0 {
                return Err(ILLEGAL_PARAMETER);
            }
            nplc_for_resolution(range.unwrap_or(10.0), resolution)
        }
    };
    Ok((range, nplc))
}

/// Whether a reading is an overload: forced by a fault, not finite, or beyond 120 % of a fixed
/// range (of the 1000 V range on autorange); the rule every emulated meter follows.
pub(crate) fn is_overload(value_v: f64, range_v: Option<f64>, forced_overload: bool) -> bool {
    forced_overload
        || !value_v.is_finite()
        || value_v.abs() > range_v.unwrap_or(1000.0) * OVER_RANGE
}

/// Applies the range and overload rule to one reading.
pub(crate) fn apply_range(value_v: f64, range_v: Option<f64>, forced_overload: bool) -> f64 {
    if is_overload(value_v, range_v, forced_overload) {
        if value_v < 0.0 {
            -OVERLOAD_V
        } else {
            OVERLOAD_V
        }
    } else {
        value_v
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Op {
    Configure,
    ConfigureQuery,
    Measure,
    Nplc,
    NplcQuery,
    Range,
    RangeQuery,
    RangeAuto,
    RangeAutoQuery,
    Zero,
    ZeroQuery,
    TriggerSource,
    TriggerSourceQuery,
    TriggerDelay,
    TriggerCount,
    TriggerCountQuery,
    SampleCount,
    SampleCountQuery,
    Read,
    Initiate,
    Fetch,
    Display,
    Function,
}

const TABLE: &[(&str, Op)] = &[
    ("CONFigure[:VOLTage][:DC]", Op::Configure),
    ("CONFigure?", Op::ConfigureQuery),
    ("MEASure[:VOLTage][:DC]?", Op::Measure),
    ("[SENSe:]VOLTage[:DC]:NPLCycles", Op::Nplc),
    ("[SENSe:]VOLTage[:DC]:NPLCycles?", Op::NplcQuery),
    ("[SENSe:]VOLTage[:DC]:RANGe", Op::Range),
    ("[SENSe:]VOLTage[:DC]:RANGe?", Op::RangeQuery),
    ("[SENSe:]VOLTage[:DC]:RANGe:AUTO", Op::RangeAuto),
    ("[SENSe:]VOLTage[:DC]:RANGe:AUTO?", Op::RangeAutoQuery),
    ("[SENSe:]ZERO:AUTO", Op::Zero),
    ("[SENSe:]ZERO:AUTO?", Op::ZeroQuery),
    ("[SENSe:]FUNCtion", Op::Function),
    ("TRIGger:SOURce", Op::TriggerSource),
    ("TRIGger:SOURce?", Op::TriggerSourceQuery),
    ("TRIGger:DELay", Op::TriggerDelay),
    ("TRIGger:DELay:AUTO", Op::TriggerDelay),
    ("TRIGger:COUNt", Op::TriggerCount),
    ("TRIGger:COUNt?", Op::TriggerCountQuery),
    ("SAMPle:COUNt", Op::SampleCount),
    ("SAMPle:COUNt?", Op::SampleCountQuery),
    ("READ?", Op::Read),
    ("INITiate[:IMMediate]", Op::Initiate),
    ("FETCh?", Op::Fetch),
    ("DISPlay", Op::Display),
    ("DISPlay:TEXT", Op::Display),
    ("DISPlay:TEXT:CLEar", Op::Display),
];

/// The meter's settings (reset by `*RST`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DmmSettings {
    /// Fixed range, or `None` for autorange.
    pub(crate) range_v: Option<f64>,
    /// Integration time, power-line cycles.
    pub(crate) nplc: f64,
    /// `ON`, `OFF` or `ONCE` (recorded only).
    pub(crate) autozero: &'static str,
    /// `IMM`, `BUS` or `EXT` (recorded only).
    pub(crate) trigger_source: &'static str,
    /// Readings per trigger.
    pub(crate) sample_count: u32,
    /// Triggers per `READ?`.
    pub(crate) trigger_count: u32,
}

impl Default for DmmSettings {
    fn default() -> Self {
        DmmSettings {
            range_v: None,
            nplc: 10.0,
            autozero: "ON",
            trigger_source: "IMM",
            sample_count: 1,
            trigger_count: 1,
        }
    }
}

pub(crate) struct Device {
    role: Role,
    channel: usize,
    shared: Arc<Shared>,
    settings: DmmSettings,
    stored: Option<String>,
}

fn one_param(command: &Command) -> Result<&str, scpi::ScpiError> {
    match command.params.as_slice() {
        [p] => Ok(p.as_str()),
        [] => Err(MISSING_PARAMETER),
        _ => Err(PARAMETER_NOT_ALLOWED),
    }
}

fn parse_count(command: &Command) -> Result<u32, scpi::ScpiError> {
    let value = scpi::parse_numeric(one_param(command)?, 1.0, f64::from(MAX_READINGS), 1.0)?;
    if (1.0..=f64::from(MAX_READINGS)).contains(&value) && value.fract() == 0.0 {
        Ok(value as u32)
    } else {
        Err(DATA_OUT_OF_RANGE)
    }
}

impl Device {
    /// Takes the readings of one `READ?`; `None` if the bench shut down meanwhile.
    fn measure(&mut self, errors: &mut ErrorQueue) -> Option<String> {
        let count = self
            .settings
            .sample_count
            .saturating_mul(self.settings.trigger_count);
        if count > MAX_READINGS {
            errors.push(TOO_MUCH_DATA);
            return None;
        }
        let integration_s = self.settings.nplc / LINE_FREQUENCY_HZ;
        let forced = self.shared.world().faults.take_overload(self.role);
        let mut readings = Vec::with_capacity(count as usize);
        for _ in 0..count {
            if !self.shared.sleep_sim(integration_s) {
                return None;
            }
            let now = self.shared.now_s();
            let value = self.shared.world().sample_channel_v(self.channel, now);
            readings.push(format_reading(apply_range(
                value,
                self.settings.range_v,
                forced,
            )));
        }
        Some(readings.join(","))
    }

    fn apply(
        &mut self,
        op: Op,
        command: &Command,
        errors: &mut ErrorQueue,
    ) -> Result<Option<String>, scpi::ScpiError> {
        let s = &mut self.settings;
        let no_params = || {
            if command.params.is_empty() {
                Ok(())
            } else {
                Err(PARAMETER_NOT_ALLOWED)
            }
        };
        match op {
            Op::Configure => {
                let (range, nplc) = parse_range_resolution(&command.params, s.nplc)?;
                s.range_v = range;
                s.nplc = nplc;
                s.sample_count = 1;
                s.trigger_count = 1;
                s.trigger_source = "IMM";
                Ok(None)
            }
            Op::ConfigureQuery => {
                no_params()?;
                let range = s.range_v.unwrap_or(10.0);
                let resolution = nplc_resolution_v(range, s.nplc);
                Ok(Some(format!(
                    "\"VOLT {},{}\"",
                    format_short(range),
                    format_short(resolution)
                )))
            }
            Op::Measure => {
                let (range, nplc) = parse_range_resolution(&command.params, s.nplc)?;
                s.range_v = range;
                s.nplc = nplc;
                s.sample_count = 1;
                s.trigger_count = 1;
                Ok(self.measure(errors))
            }
            Op::Nplc => {
                let value = scpi::parse_numeric(one_param(command)?, 0.02, 100.0, 10.0)?;
                s.nplc = nplc_for(value)?;
                Ok(None)
            }
            Op::NplcQuery => Ok(Some(format_short(s.nplc))),
            Op::Range => {
                let value = scpi::parse_numeric(one_param(command)?, 0.1, 1000.0, 10.0)?;
                s.range_v = Some(range_for(value)?);
                Ok(None)
            }
            Op::RangeQuery => Ok(Some(format_short(s.range_v.unwrap_or(10.0)))),
            Op::RangeAuto => {
                let on = scpi::parse_bool(one_param(command)?)?;
                s.range_v = if on {
                    None
                } else {
                    Some(s.range_v.unwrap_or(10.0))
                };
                Ok(None)
            }
            Op::RangeAutoQuery => Ok(Some(
                if s.range_v.is_none() { "1" } else { "0" }.to_string(),
            )),
            Op::Zero => {
                s.autozero = match one_param(command)?.to_ascii_uppercase().as_str() {
                    "ON" | "1" => "ON",
                    "OFF" | "0" | "ONCE" => "OFF",
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                Ok(None)
            }
            Op::ZeroQuery => Ok(Some(if s.autozero == "ON" { "1" } else { "0" }.to_string())),
            Op::TriggerSource => {
                s.trigger_source = match one_param(command)?.to_ascii_uppercase().as_str() {
                    "IMM" | "IMMEDIATE" => "IMM",
                    "BUS" => "BUS",
                    "EXT" | "EXTERNAL" => "EXT",
                    _ => return Err(ILLEGAL_PARAMETER),
                };
                Ok(None)
            }
            Op::TriggerSourceQuery => Ok(Some(s.trigger_source.to_string())),
            Op::TriggerDelay => Ok(None),
            Op::TriggerCount => {
                s.trigger_count = parse_count(command)?;
                Ok(None)
            }
            Op::TriggerCountQuery => Ok(Some(format_short(f64::from(s.trigger_count)))),
            Op::SampleCount => {
                s.sample_count = parse_count(command)?;
                Ok(None)
            }
            Op::SampleCountQuery => Ok(Some(format!("{:+}", s.sample_count))),
            Op::Read => {
                no_params()?;
                Ok(self.measure(errors))
            }
            Op::Initiate => {
                no_params()?;
                self.stored = self.measure(errors);
                Ok(None)
            }
            Op::Fetch => {
                no_params()?;
                self.stored.clone().map(Some).ok_or(DATA_STALE)
            }
            // DC volts is all this meter measures: FUNC "VOLT:DC" is accepted as is.
            Op::Display | Op::Function => Ok(None),
        }
    }
}

/// The resolution of an NPLC step on a range, volts.
fn nplc_resolution_v(range_v: f64, nplc: f64) -> f64 {
    let index = NPLC_STEPS
        .iter()
        .position(|n| *n >= nplc)
        .unwrap_or(NPLC_STEPS.len() - 1);
    range_v * RESOLUTION_PPM[index] * 1e-6
}

/// `+1.000000E+01` style (7 significant digits), as the meter answers setting queries.
pub(crate) fn format_short(value: f64) -> String {
    let text = format!("{:.6E}", value.abs());
    let (mantissa, exponent) = text.split_once('E').unwrap_or((text.as_str(), "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    format!(
        "{}{}E{}{:02}",
        if value < 0.0 { '-' } else { '+' },
        mantissa,
        if exponent < 0 { '-' } else { '+' },
        exponent.unsigned_abs()
    )
}

impl ScpiDevice for Device {
    type Op = Op;

    fn lookup(&self, command: &Command) -> Option<Op> {
        TABLE
            .iter()
            .find(|(pattern, _)| matches(pattern, command))
            .map(|(_, op)| *op)
    }

    fn execute(&mut self, op: Op, command: &Command, errors: &mut ErrorQueue) -> Option<String> {
        match self.apply(op, command, errors) {
            Ok(reply) => reply,
            Err(e) => {
                errors.push(e);
                None
            }
        }
    }

    fn reset(&mut self) {
        self.settings = DmmSettings::default();
        self.stored = None;
    }
}

/// The 34401A emulator of one channel.
pub(crate) type Dmm34401a = ScpiEmulator<Device>;

impl Dmm34401a {
    /// A meter in local with power-on settings, reading channel 0..3 of the block.
    pub(crate) fn new(role: Role, channel: usize, shared: Arc<Shared>) -> Self {
        ScpiEmulator::with_device(
            IDN_34401A,
            Device {
                role,
                channel,
                shared,
                settings: DmmSettings::default(),
                stored: None,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_nplc_steps() {
        assert_eq!(range_for(0.5), Ok(1.0));
        assert_eq!(range_for(10.0), Ok(10.0));
        assert!(range_for(1001.0).is_err());
        assert_eq!(nplc_for(10.0), Ok(10.0));
        assert_eq!(nplc_for(5.0), Ok(10.0));
        assert_eq!(nplc_for(0.02), Ok(0.02));
        assert!(nplc_for(200.0).is_err());
        assert!(nplc_for(0.0).is_err());
        assert_eq!(nplc_for_resolution(10.0, 1e-5), 10.0);
        assert_eq!(nplc_for_resolution(10.0, 1e-3), 0.02);
        assert_eq!(nplc_for_resolution(10.0, 1e-9), 100.0);
    }

    #[test]
    fn overload_rule() {
        assert_eq!(apply_range(11.9, Some(10.0), false), 11.9);
        assert_eq!(apply_range(12.1, Some(10.0), false), OVERLOAD_V);
        assert_eq!(apply_range(-12.1, Some(10.0), false), -OVERLOAD_V);
        assert_eq!(apply_range(0.5, None, true), OVERLOAD_V);
        assert_eq!(apply_range(0.5, None, false), 0.5);
        assert_eq!(format_short(10.0), "+1.000000E+01");
    }
}
