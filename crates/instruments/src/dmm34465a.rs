//! Driver of Keysight's Truevolt multimeters (34465A, 34470A, 34461A) measuring DC volts,
//! over LAN (`TCPIP::HOST::5025::SOCKET`, `TCPIP::HOST::inst0::INSTR`) or any other link.
//!
//! Syntax from the Keysight Truevolt Series Operating and Service Guide, "SCPI Programming
//! Reference": `CONFigure:VOLTage:DC`, `[SENSe:]VOLTage[:DC]:NPLC`,
//! `[SENSe:]VOLTage[:DC]:ZERO:AUTO`, `TRIGger:SOURce`, `TRIGger:COUNt`, `SAMPle:COUNt`,
//! `SAMPle:SOURce TIMer` with `SAMPle:TIMer` (equally spaced readings), `FORMat[:DATA]`,
//! `FORMat:BORDer`, `INITiate`, `*TRG`, `DATA:REMove? <n>,WAIT` and `SYSTem:ERRor?`.
//!
//! Set-up, re-sent after every reconnect: `*CLS`, `*IDN?` (model 34465A, 34470A or 34461A),
//! the configuration commands ([`Dmm34465aOptions::configuration_commands`]), `SYST:ERR?`.
//! (On LAN the meter is in remote from the first command: no `SYST:REM`.)
//!
//! A reading: `INIT` (the meter waits for its trigger), `*TRG` when the trigger source is the
//! bus, then `DATA:REM? <samples>,WAIT`, which answers once every sample is in reading memory
//! and removes them. With `FORM:DATA REAL,64` the answer is a definite-length block of IEEE
//! doubles (`#280` and 80 bytes for ten readings, then LF); with ASCII a comma-separated list.
//! With the bus trigger the daemon arms the three meters of a block, then triggers them
//! together ([`Voltmeter::arm`], [`Voltmeter::trigger`]), so that their readings are
//! simultaneous within the latency of one `*TRG` (the external trigger input, wired from one
//! meter's VM Comp output to the others' Ext Trig, does the same in hardware:
//! `trigger = "external"` sends `TRIG:SOUR EXT`).

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::scpi::{self, format_number, AutoZero, Identity};
use crate::scpi_session;
use crate::settings::{FlowControl, Framing, LineFraming, PortSettings};
use crate::traits::{Instrument, Voltmeter};
use crate::transport::Transport;

/// The models this driver accepts in the `*IDN?` reply.
pub const DMM_TRUEVOLT_MODELS: &[&str] = &["34465A", "34470A", "34461A"];

/// How readings travel from the meter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataFormat {
    /// `FORM:DATA REAL,64`: IEEE doubles in a definite-length block, 8 bytes a reading.
    Real64,
    /// `FORM:DATA ASC`: comma-separated text, about 16 bytes a reading.
    Ascii,
}

/// What starts the readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerSource {
    /// `TRIG:SOUR IMM`: at once on `INIT`.
    Immediate,
    /// `TRIG:SOUR BUS`: on `*TRG`, sent to the three meters of a block together.
    Bus,
    /// `TRIG:SOUR EXT`: on the rear Ext Trig input (wired by the lab).
    External,
}

/// How a Truevolt meter is configured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dmm34465aOptions {
    /// DC voltage range in volts (`CONF:VOLT:DC <range>`). Default 10.
    pub range_v: f64,
    /// Integration time in power-line cycles (`VOLT:DC:NPLC`): 0.001 .. 100. Default 10.
    pub nplc: f64,
    /// Auto-zero (`VOLT:DC:ZERO:AUTO`). Default on.
    pub auto_zero: AutoZero,
    /// Readings per trigger (`SAMP:COUN`), 1..=50000. Default 1.
    pub samples: u32,
    /// The interval of equally spaced readings in seconds (`SAMP:SOUR TIM`, `SAMP:TIM`);
    /// `None` (the default): each reading starts when the previous one ends.
    pub sample_interval_s: Option<f64>,
    /// How readings travel. Default REAL,64.
    pub format: DataFormat,
    /// The trigger source. Default bus (the shared software trigger).
    pub trigger: TriggerSource,
    /// Timeout of a reading's answer in ms; `None` (the default) allows the port's timeout plus
    /// the integration time of every sample (at 50 Hz, doubled for auto-zero) or the sample
    /// timer's span.
    pub read_timeout_ms: Option<u64>,
    /// Line framing. Default: commands and replies end in `\n`.
    pub line: LineFraming,
}

impl Default for Dmm34465aOptions {
    fn default() -> Self {
        Dmm34465aOptions {
            range_v: 10.0,
            nplc: 10.0,
            auto_zero: AutoZero::On,
            samples: 1,
            sample_interval_s: None,
            format: DataFormat::Real64,
            trigger: TriggerSource::Bus,
            read_timeout_ms: None,
            line: LineFraming::newline(),
        }
    }
}

impl Dmm34465aOptions {
    /// Checks the options; the reason of the first problem found.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.range_v.is_finite() && self.range_v > 0.0) {
            return Err(format!(
                "range_v must be a positive number, got {}",
                self.range_v
            ));
        }
        if !(self.nplc.is_finite() && (0.001..=100.0).contains(&self.nplc)) {
            return Err(format!("nplc must be 0.001..=100, got {}", self.nplc));
        }
        if !(1..=50_000).contains(&self.samples) {
            return Err(format!("samples must be 1..=50000, got {}", self.samples));
        }
        if let Some(interval) = self.sample_interval_s {
            if !(interval.is_finite() && interval > 0.0 && interval <= 3600.0) {
                return Err(format!(
                    "sample_interval_s must be within (0, 3600] s, got {interval}"
                ));
            }
        }
        Ok(())
    }

    /// The configuration commands of the set-up, in order (between `*IDN?` and `SYST:ERR?`).
    pub fn configuration_commands(&self) -> Vec<String> {
        let mut commands = vec![
            format!("CONF:VOLT:DC {}", format_number(self.range_v)),
            format!("VOLT:DC:NPLC {}", format_number(self.nplc)),
            format!("VOLT:DC:ZERO:AUTO {}", self.auto_zero.scpi()),
            format!(
                "TRIG:SOUR {}",
                match self.trigger {
                    TriggerSource::Immediate => "IMM",
                    TriggerSource::Bus => "BUS",
                    TriggerSource::External => "EXT",
                }
            ),
            "TRIG:COUN 1".to_owned(),
            format!("SAMP:COUN {}", self.samples),
        ];
        match self.sample_interval_s {
            Some(interval) => {
                commands.push("SAMP:SOUR TIM".to_owned());
                commands.push(format!("SAMP:TIM {}", format_number(interval)));
            }
            None => commands.push("SAMP:SOUR IMM".to_owned()),
        }
        match self.format {
            DataFormat::Real64 => {
                commands.push("FORM:DATA REAL,64".to_owned());
                commands.push("FORM:BORD NORM".to_owned());
            }
            DataFormat::Ascii => commands.push("FORM:DATA ASC".to_owned()),
        }
        commands
    }

    /// The command that fetches one trigger's readings.
    pub fn fetch_command(&self) -> String {
        format!("DATA:REM? {},WAIT", self.samples)
    }

    /// The effective timeout of a reading's answer given the port's timeout.
    pub fn read_timeout(&self, port_timeout_ms: u64) -> Duration {
        let ms = self.read_timeout_ms.unwrap_or_else(|| {
            let zero = if self.auto_zero == AutoZero::On {
                2.0
            } else {
                1.0
            };
            let per_sample_ms =
                (self.nplc * 20.0 * zero + 2.0).max(self.sample_interval_s.unwrap_or(0.0) * 1000.0);
            port_timeout_ms.saturating_add((per_sample_ms * f64::from(self.samples)).ceil() as u64)
        });
        Duration::from_millis(ms)
    }
}

/// A Truevolt meter, set up and ready to read.
#[derive(Debug)]
pub struct Dmm34465a {
    transport: Transport,
    options: Dmm34465aOptions,
    identity: Option<Identity>,
    /// `INIT` sent and the readings not fetched yet.
    armed: bool,
}

impl Dmm34465a {
    /// Settings for a LAN or USB meter: no serial line (the values are unused), 2 s timeout.
    pub fn default_settings() -> PortSettings {
        PortSettings::new(9600, Framing::EIGHT_NONE_ONE, FlowControl::None).with_timeout_ms(2000)
    }

    /// Opens `resource` (a VISA resource name or a serial path) and runs the set-up.
    pub fn open(resource: &str, settings: PortSettings, options: Dmm34465aOptions) -> Result<Self> {
        options.validate().map_err(|reason| Error::Config {
            port: resource.to_owned(),
            reason,
        })?;
        let mut transport = Transport::open(resource, settings, options.line.clone())?;
        // An ASCII reading is at most 16 bytes and a comma.
        transport.set_max_line_bytes(options.samples as usize * 17 + 64);
        let mut dmm = Dmm34465a {
            transport,
            options,
            identity: None,
            armed: false,
        };
        dmm.setup()?;
        Ok(dmm)
    }

    /// Runs the set-up sequence again (see the module docs) and keeps the identity.
    pub fn setup(&mut self) -> Result<()> {
        self.armed = false;
        self.transport.discard_input()?;
        self.transport.write_line("*CLS")?;
        let identity = scpi_session::identify(&mut self.transport, DMM_TRUEVOLT_MODELS)?;
        for command in self.options.configuration_commands() {
            self.transport.write_line(&command)?;
        }
        scpi_session::check_error_queue(&mut self.transport, "set-up")?;
        tracing::info!(port = %self.transport.path(), identity = %identity.raw, "set up");
        self.identity = Some(identity);
        Ok(())
    }

    /// The parsed `*IDN?` reply of the last successful set-up.
    pub fn identity_fields(&self) -> Option<&Identity> {
        self.identity.as_ref()
    }

    /// The options the driver was opened with.
    pub fn options(&self) -> &Dmm34465aOptions {
        &self.options
    }

    fn fetch(&mut self) -> Result<Vec<f64>> {
        self.armed = false;
        let command = self.options.fetch_command();
        let timeout = self
            .options
            .read_timeout(self.transport.settings().timeout_ms);
        let expected = self.options.samples as usize;
        self.transport.write_line(&command)?;
        let path = self.transport.path().to_owned();
        match self.options.format {
            DataFormat::Real64 => {
                let data = self.transport.read_block_within(&command, timeout)?;
                scpi::decode_real64_v(&data, expected).map_err(|e| e.at(&path, &command, &data))
            }
            DataFormat::Ascii => {
                let reply = self.transport.read_line_within(&command, timeout)?;
                scpi::parse_readings_v(&reply, expected).map_err(|e| e.at(&path, &command, &reply))
            }
        }
    }
}

impl Instrument for Dmm34465a {
    fn port(&self) -> &str {
        self.transport.path()
    }

    fn identity(&self) -> Option<&str> {
        self.identity.as_ref().map(|id| id.raw.as_str())
    }

    fn reconnect(&mut self) -> Result<()> {
        self.identity = None;
        self.transport.reopen()?;
        self.setup()
    }
}

impl Voltmeter for Dmm34465a {
    fn read_volts(&mut self) -> Result<Vec<f64>> {
        if !self.armed {
            self.arm()?;
            self.trigger()?;
        }
        self.fetch()
    }

    fn shares_trigger(&self) -> bool {
        self.options.trigger == TriggerSource::Bus
    }

    fn arm(&mut self) -> Result<()> {
        self.transport.discard_input()?;
        self.transport.write_line("INIT")?;
        self.armed = true;
        Ok(())
    }

    fn trigger(&mut self) -> Result<()> {
        if self.options.trigger == TriggerSource::Bus {
            self.transport.write_line("*TRG")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_configuration_commands() {
        assert_eq!(
            Dmm34465aOptions::default().configuration_commands(),
            [
                "CONF:VOLT:DC 10",
                "VOLT:DC:NPLC 10",
                "VOLT:DC:ZERO:AUTO ON",
                "TRIG:SOUR BUS",
                "TRIG:COUN 1",
                "SAMP:COUN 1",
                "SAMP:SOUR IMM",
                "FORM:DATA REAL,64",
                "FORM:BORD NORM",
            ]
        );
        let timed = Dmm34465aOptions {
            samples: 5,
            sample_interval_s: Some(0.2),
            format: DataFormat::Ascii,
            trigger: TriggerSource::Immediate,
            ..Default::default()
        };
        let commands = timed.configuration_commands();
        assert!(commands.contains(&"SAMP:SOUR TIM".to_owned()));
        assert!(commands.contains(&"SAMP:TIM 0.2".to_owned()));
        assert!(commands.contains(&"FORM:DATA ASC".to_owned()));
        assert_eq!(timed.fetch_command(), "DATA:REM? 5,WAIT");
        // 5 x max(10 NPLC x 20 ms x 2 + 2 ms, 200 ms) over the port's timeout.
        assert_eq!(timed.read_timeout(1000), Duration::from_millis(3010));
    }

    #[test]
    fn validates_options() {
        assert!(Dmm34465aOptions::default().validate().is_ok());
        for bad in [
            Dmm34465aOptions {
                nplc: 0.0,
                ..Default::default()
            },
            Dmm34465aOptions {
                nplc: 200.0,
                ..Default::default()
            },
            Dmm34465aOptions {
                samples: 0,
                ..Default::default()
            },
            Dmm34465aOptions {
                sample_interval_s: Some(-1.0),
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
