//! The bench as the run engine sees it: the voltmeters (three meters read in parallel, or one
//! scanner), the encoder readout, the stage when the stand is motorised, and the thermal
//! chamber for temperature runs, each behind its actor. No protocol detail shows here.

use trical_instruments::{AngleReadout, Chamber, Error, RotaryStage, Voltmeter};

use crate::bench::actor::{wait, Actor, Status};

/// How the three channels are read.
pub enum Voltmeters {
    /// One meter per channel (x, y, z), read at the same time.
    Three(Box<[Actor<Box<dyn Voltmeter>>; 3]>),
    /// One scanner whose scan gives the three channels in order.
    Scanner(Actor<Box<dyn Voltmeter>>),
}

/// The bench's instruments.
pub struct Hardware {
    /// The voltmeters.
    pub voltmeters: Voltmeters,
    /// The encoder readout of the shaft angle.
    pub readout: Actor<Box<dyn AngleReadout>>,
    /// The motorised stage, when there is one.
    pub stage: Option<Actor<Box<dyn RotaryStage>>>,
    /// The thermal chamber, when there is one.
    pub chamber: Option<Actor<Box<dyn Chamber>>>,
    /// The chamber's last reading and when it was taken (shown by the metrics, which never
    /// talk to an instrument themselves).
    pub last_chamber: std::sync::Mutex<Option<(ChamberReading, std::time::Instant)>>,
}

/// The chamber's temperatures at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberReading {
    /// The controller's process value (the air), C.
    pub air_c: f64,
    /// The block's sensor, C, when there is one.
    pub block_c: Option<f64>,
    /// The set point the controller holds, C.
    pub set_point_c: f64,
}

impl ChamberReading {
    /// The temperature a stop records: the block's when measured, else the air's.
    pub fn block_or_air_c(&self) -> f64 {
        self.block_c.unwrap_or(self.air_c)
    }
}

/// One instrument's entry in `GetBench`.
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentEntry {
    /// Role name (`dmm_x`, `scanner`, `readout`, `stage`, ...).
    pub role: String,
    /// Driver kind (`dmm-34401a`, ...).
    pub kind: String,
    /// Its port.
    pub port: String,
    /// What is known of it.
    pub status: Status,
}

impl InstrumentEntry {
    /// The identity to show: the instrument's own once it has answered; for an instrument
    /// whose protocol has no identity command, a note saying so (never an empty cell); empty
    /// while an instrument that can tell has not been reached yet.
    pub fn identity_text(&self) -> String {
        match &self.status.identity {
            Some(identity) => identity.clone(),
            None if NO_IDENTITY_COMMAND.contains(&self.kind.as_str()) => {
                format!("no identity command ({})", self.kind)
            }
            None => String::new(),
        }
    }
}

/// Driver kinds whose protocol (as the drivers speak it) has no identity command: the
/// readouts' measured-value output, the template-driven ASCII chamber, and the Watlow F4,
/// whose driver reads only the process values and set point registers.
const NO_IDENTITY_COMMAND: [&str; 4] = [
    "readout-nd28x",
    "readout-nd1100",
    "chamber-ascii",
    "chamber-watlow-f4",
];

impl Hardware {
    /// The shaft angle, degrees in [0, 360).
    pub fn read_angle_deg(&self) -> Result<f64, Error> {
        self.readout.call(|r| r.read_deg())
    }

    /// `samples` readings of each channel (volts), the three meters read at once.
    pub fn measure(&self, samples: usize) -> Result<[Vec<f64>; 3], Error> {
        match &self.voltmeters {
            Voltmeters::Three(meters) => {
                // The meters were set up to take `samples` readings per reading. Those with a
                // shared trigger (Truevolt, TRIG:SOUR BUS) are armed first, all three, then
                // triggered together, so that their readings are simultaneous; for the others
                // arming and triggering do nothing and the reading triggers itself.
                let armed: Vec<_> = meters.iter().map(|m| m.submit(|v| v.arm())).collect();
                let mut arm_error = None;
                for (answer, meter) in armed.into_iter().zip(meters.iter()) {
                    if let Err(e) = wait(meter.label(), answer) {
                        arm_error.get_or_insert(e);
                    }
                }
                if let Some(e) = arm_error {
                    return Err(e);
                }
                let pending: Vec<_> = meters
                    .iter()
                    .map(|m| {
                        m.submit(|v| {
                            v.trigger()?;
                            v.read_volts()
                        })
                    })
                    .collect();
                let mut out: [Vec<f64>; 3] = Default::default();
                let mut first_error = None;
                for ((slot, answer), meter) in out.iter_mut().zip(pending).zip(meters.iter()) {
                    match wait(meter.label(), answer) {
                        Ok(values) => *slot = values,
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
                match first_error {
                    Some(e) => Err(e),
                    None => Ok(out),
                }
            }
            Voltmeters::Scanner(scanner) => {
                let mut out: [Vec<f64>; 3] = Default::default();
                for _ in 0..samples.max(1) {
                    let scan = scanner.call(|v| v.read_volts())?;
                    if scan.len() != 3 {
                        return Err(Error::Garbled {
                            port: scanner.port().to_string(),
                            command: "READ?".to_string(),
                            reply: format!("{scan:?}"),
                            reason: format!("{} readings where the scan list has 3", scan.len()),
                        });
                    }
                    for (channel, value) in out.iter_mut().zip(scan) {
                        channel.push(value);
                    }
                }
                Ok(out)
            }
        }
    }

    /// Moves the stage to `target_deg` (motorised stands only) and waits until it is there.
    pub fn move_stage_to(&self, target_deg: f64) -> Result<(), Error> {
        match &self.stage {
            Some(stage) => stage.call(move |s| {
                if s.state()?.state == trical_instruments::StageState::NotReferenced {
                    s.home()?;
                }
                s.move_to_deg(target_deg)
            }),
            None => Ok(()),
        }
    }

    /// Commands the chamber's set point (an error when there is no chamber).
    pub fn set_chamber_c(&self, celsius: f64) -> Result<(), Error> {
        self.chamber_actor()?.call(move |c| c.set_point_c(celsius))
    }

    /// The chamber's air and block temperatures (an error when there is no chamber).
    pub fn read_chamber(&self) -> Result<ChamberReading, Error> {
        let reading = self.chamber_actor()?.call(|c| {
            Ok(ChamberReading {
                air_c: c.read_temperature_c()?,
                block_c: c.read_block_temperature_c()?,
                set_point_c: c.read_set_point_c()?,
            })
        })?;
        *crate::common::lock(&self.last_chamber) = Some((reading, std::time::Instant::now()));
        Ok(reading)
    }

    /// The chamber's last reading, without asking it.
    pub fn last_chamber_reading(&self) -> Option<ChamberReading> {
        crate::common::lock(&self.last_chamber).map(|(reading, _)| reading)
    }

    fn chamber_actor(&self) -> Result<&Actor<Box<dyn Chamber>>, Error> {
        self.chamber.as_ref().ok_or_else(|| Error::Config {
            port: "(none)".to_string(),
            reason: "no thermal chamber is configured ([instruments.chamber])".to_string(),
        })
    }

    /// Opens every instrument not open yet, so its identity is known (for a new run's
    /// records); one that does not answer is left for the run to find.
    pub fn identify(&self) {
        let pending: Vec<_> = match &self.voltmeters {
            Voltmeters::Three(meters) => meters.iter().map(|m| m.submit(|_| Ok(()))).collect(),
            Voltmeters::Scanner(s) => vec![s.submit(|_| Ok(()))],
        };
        let _ = self.readout.call(|_| Ok(()));
        if let Some(stage) = &self.stage {
            let _ = stage.call(|_| Ok(()));
        }
        if let Some(chamber) = &self.chamber {
            let _ = chamber.call(|_| Ok(()));
        }
        for answer in pending {
            let _ = wait("a voltmeter", answer);
        }
    }

    /// The roles of the instruments that have not answered (yet, or since they were lost).
    pub fn not_connected(&self) -> Vec<String> {
        self.entries()
            .into_iter()
            .filter(|e| !e.status.connected)
            .map(|e| e.role)
            .collect()
    }

    /// Reconnects every instrument; the first failure is returned after all were tried.
    pub fn reconnect_all(&self) -> Result<(), Error> {
        let mut results = vec![self.readout.reconnect()];
        match &self.voltmeters {
            Voltmeters::Three(meters) => results.extend(meters.iter().map(|m| m.reconnect())),
            Voltmeters::Scanner(s) => results.push(s.reconnect()),
        }
        if let Some(stage) = &self.stage {
            results.push(stage.reconnect());
        }
        if let Some(chamber) = &self.chamber {
            results.push(chamber.reconnect());
        }
        results.into_iter().collect()
    }

    /// Every instrument with its status.
    pub fn entries(&self) -> Vec<InstrumentEntry> {
        let mut out = Vec::new();
        let mut add = |name: &str, kind: &str, port: &str, status: Status| {
            out.push(InstrumentEntry {
                role: name.to_string(),
                kind: kind.to_string(),
                port: port.to_string(),
                status,
            })
        };
        match &self.voltmeters {
            Voltmeters::Three(meters) => {
                for m in meters.iter() {
                    add(m.name(), m.kind(), m.port(), m.status());
                }
            }
            Voltmeters::Scanner(s) => add(s.name(), s.kind(), s.port(), s.status()),
        }
        add(
            self.readout.name(),
            self.readout.kind(),
            self.readout.port(),
            self.readout.status(),
        );
        if let Some(stage) = &self.stage {
            add(stage.name(), stage.kind(), stage.port(), stage.status());
        }
        if let Some(chamber) = &self.chamber {
            add(
                chamber.name(),
                chamber.kind(),
                chamber.port(),
                chamber.status(),
            );
        }
        out
    }
}

/// First wait between two attempts of [`open_in_background`]; it doubles up to
/// [`OPEN_RETRY_MAX`].
pub const OPEN_RETRY_FIRST: std::time::Duration = std::time::Duration::from_secs(1);

/// Longest wait between two attempts of [`open_in_background`].
pub const OPEN_RETRY_MAX: std::time::Duration = std::time::Duration::from_secs(60);

/// Opens every instrument on a thread of its own, right after the daemon starts, so that
/// `GetBench` shows identities and connection states within seconds: one attempt for all,
/// then again for those that did not answer, the wait doubling from [`OPEN_RETRY_FIRST`] to
/// [`OPEN_RETRY_MAX`], until every instrument has answered or the daemon is gone. Each
/// failure is in the instrument's `last_error`. A run still checks its instruments itself.
pub fn open_in_background(hardware: &std::sync::Arc<Hardware>) {
    let weak = std::sync::Arc::downgrade(hardware);
    let spawned = std::thread::Builder::new()
        .name("open-instruments".into())
        .spawn(move || {
            let mut wait = OPEN_RETRY_FIRST;
            loop {
                let Some(hardware) = weak.upgrade() else {
                    return;
                };
                hardware.identify();
                let missing = hardware.not_connected();
                drop(hardware);
                if missing.is_empty() {
                    tracing::info!("every instrument answers");
                    return;
                }
                tracing::info!(instruments = ?missing, "not answering yet; trying again in {wait:?}");
                std::thread::sleep(wait);
                wait = (wait * 2).min(OPEN_RETRY_MAX);
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the thread that opens the instruments: {e}");
    }
}
