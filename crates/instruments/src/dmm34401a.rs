//! Driver of the HP/Agilent 34401A digital multimeter over RS-232 (SCPI), measuring DC volts.
//!
//! Set-up, re-sent after every reconnect because the configuration is volatile:
//! `SYST:REM`, `*CLS`, `*IDN?` (model `34401A`), `CONF:VOLT:DC <range>,<resolution>`,
//! `VOLT:DC:NPLC <n>`, `ZERO:AUTO <mode>`, `TRIG:SOUR IMM`, `SAMP:COUN <n>`, `SYST:ERR?`.
//! A reading is `READ?`, answered by one value or `SAMP:COUN` comma-separated values.
//!
//! ```no_run
//! use trical_instruments::{Dmm34401a, Dmm34401aOptions, Voltmeter};
//!
//! let mut dmm = Dmm34401a::open(
//!     "/dev/ttyUSB0",
//!     Dmm34401a::default_settings(),
//!     Dmm34401aOptions { nplc: 100.0, ..Dmm34401aOptions::default() },
//! )?;
//! let volts = dmm.read_volts()?;
//! # Ok::<(), trical_instruments::Error>(())
//! ```

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::scpi::{format_number, AutoZero, Identity};
use crate::scpi_session;
use crate::settings::{FlowControl, Framing, LineFraming, PortSettings};
use crate::traits::{Instrument, Voltmeter};
use crate::transport::Transport;

/// The models this driver accepts in the `*IDN?` reply.
pub const DMM_34401A_MODELS: &[&str] = &["34401A"];

/// How the 34401A is configured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dmm34401aOptions {
    /// DC voltage range in volts (`CONF:VOLT:DC <range>,...`). Default 10.
    pub range_v: f64,
    /// Resolution in volts (`CONF:VOLT:DC ...,<resolution>`). Default 1e-5 (6½ digits on the
    /// 10 V range at 10 NPLC).
    pub resolution_v: f64,
    /// Integration time in power-line cycles (`VOLT:DC:NPLC`). Default 10.
    pub nplc: f64,
    /// Auto-zero mode (`ZERO:AUTO`). Default on.
    pub auto_zero: AutoZero,
    /// Samples per `READ?` (`SAMP:COUN`), 1..=50000. Default 1.
    pub samples: u32,
    /// Timeout of a `READ?` reply in milliseconds; `None` (the default) allows the port's
    /// timeout plus the integration time of every sample (at 50 Hz, doubled for auto-zero).
    pub read_timeout_ms: Option<u64>,
    /// Line framing. Default: commands end in `\n`, replies in `\n` or `\r\n`.
    pub line: LineFraming,
}

impl Default for Dmm34401aOptions {
    fn default() -> Self {
        Dmm34401aOptions {
            range_v: 10.0,
            resolution_v: 1e-5,
            nplc: 10.0,
            auto_zero: AutoZero::On,
            samples: 1,
            read_timeout_ms: None,
            line: LineFraming::newline(),
        }
    }
}

impl Dmm34401aOptions {
    /// Checks the options; the reason of the first problem found.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let positive = |name: &str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} must be a positive number, got {value}"))
            }
        };
        positive("range_v", self.range_v)?;
        positive("resolution_v", self.resolution_v)?;
        positive("nplc", self.nplc)?;
        if !(1..=50_000).contains(&self.samples) {
            return Err(format!("samples must be 1..=50000, got {}", self.samples));
        }
        Ok(())
    }

    /// The configuration commands of the set-up, in order (between `*IDN?` and `SYST:ERR?`).
    pub fn configuration_commands(&self) -> Vec<String> {
        vec![
            format!(
                "CONF:VOLT:DC {},{}",
                format_number(self.range_v),
                format_number(self.resolution_v)
            ),
            format!("VOLT:DC:NPLC {}", format_number(self.nplc)),
            format!("ZERO:AUTO {}", self.auto_zero.scpi()),
            "TRIG:SOUR IMM".to_owned(),
            format!("SAMP:COUN {}", self.samples),
        ]
    }

    /// The effective `READ?` timeout given the port's timeout.
    pub fn read_timeout(&self, port_timeout_ms: u64) -> Duration {
        let ms = self.read_timeout_ms.unwrap_or_else(|| {
            let cycles_ms = self.nplc
                * 20.0
                * if self.auto_zero == AutoZero::On {
                    2.0
                } else {
                    1.0
                };
            let per_sample_ms = cycles_ms + 5.0;
            port_timeout_ms.saturating_add((per_sample_ms * f64::from(self.samples)).ceil() as u64)
        });
        Duration::from_millis(ms)
    }
}

/// A 34401A on a serial port, set up and ready to read.
#[derive(Debug)]
pub struct Dmm34401a {
    transport: Transport,
    options: Dmm34401aOptions,
    identity: Option<Identity>,
}

impl Dmm34401a {
    /// The instrument's factory RS-232 settings: 9600 baud, 7E2, DTR/DSR.
    pub fn default_settings() -> PortSettings {
        PortSettings::new(9600, Framing::SEVEN_EVEN_TWO, FlowControl::DtrDsr)
    }

    /// Opens the port at `path` and runs the set-up.
    pub fn open(path: &str, settings: PortSettings, options: Dmm34401aOptions) -> Result<Self> {
        options.validate().map_err(|reason| Error::Config {
            port: path.to_owned(),
            reason,
        })?;
        let transport = Transport::open(path, settings, options.line.clone())?;
        let mut dmm = Dmm34401a {
            transport,
            options,
            identity: None,
        };
        dmm.setup()?;
        Ok(dmm)
    }

    /// Runs the set-up sequence again (see the module docs) and keeps the identity.
    pub fn setup(&mut self) -> Result<()> {
        let commands = self.options.configuration_commands();
        let identity = scpi_session::run_setup(&mut self.transport, DMM_34401A_MODELS, &commands)?;
        self.identity = Some(identity);
        Ok(())
    }

    /// The parsed `*IDN?` reply of the last successful set-up.
    pub fn identity_fields(&self) -> Option<&Identity> {
        self.identity.as_ref()
    }

    /// The options the driver was opened with.
    pub fn options(&self) -> &Dmm34401aOptions {
        &self.options
    }
}

impl Instrument for Dmm34401a {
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

impl Voltmeter for Dmm34401a {
    fn read_volts(&mut self) -> Result<Vec<f64>> {
        let timeout = self
            .options
            .read_timeout(self.transport.settings().timeout_ms);
        scpi_session::read_values_v(&mut self.transport, self.options.samples as usize, timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_configuration_commands() {
        assert_eq!(
            Dmm34401aOptions::default().configuration_commands(),
            [
                "CONF:VOLT:DC 10,0.00001",
                "VOLT:DC:NPLC 10",
                "ZERO:AUTO ON",
                "TRIG:SOUR IMM",
                "SAMP:COUN 1"
            ]
        );
    }

    #[test]
    fn validates_options() {
        assert!(Dmm34401aOptions::default().validate().is_ok());
        for bad in [
            Dmm34401aOptions {
                nplc: 0.0,
                ..Default::default()
            },
            Dmm34401aOptions {
                range_v: f64::NAN,
                ..Default::default()
            },
            Dmm34401aOptions {
                resolution_v: -1.0,
                ..Default::default()
            },
            Dmm34401aOptions {
                samples: 0,
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn read_timeout_covers_the_integration_time() {
        let options = Dmm34401aOptions {
            samples: 3,
            ..Default::default()
        };
        // 3 samples x (10 NPLC x 20 ms x 2 + 5 ms) = 1215 ms over the port timeout.
        assert_eq!(options.read_timeout(1000), Duration::from_millis(2215));
        let fixed = Dmm34401aOptions {
            read_timeout_ms: Some(50),
            ..Default::default()
        };
        assert_eq!(fixed.read_timeout(1000), Duration::from_millis(50));
    }

    #[test]
    fn options_deserialise_with_defaults() {
        let options: Dmm34401aOptions =
            serde_json::from_str(r#"{"nplc": 100, "auto_zero": "once"}"#).unwrap();
        assert_eq!(options.nplc, 100.0);
        assert_eq!(options.auto_zero, AutoZero::Once);
        assert_eq!(options.samples, 1);
    }
}
