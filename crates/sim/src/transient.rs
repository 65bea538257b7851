//! Each channel's settling after a move: its output approaches the settled value as
//! `A exp(-t / tau)` (the heat inside a servo accelerometer redistributing with the new
//! attitude) plus the fixture's short damped ringing, `t` from the end of the move. `A` and
//! `tau` are drawn per move and channel from the configured ranges, so the truth of every
//! stop is known (and kept, with the transient of every reading served, for the tests).
//!
//! A move is a turn of the manual head, a stage motion that changes the angle, or a remount.

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The ranges transients are drawn from (`[transient]` of the sim configuration). The
/// defaults are those of pendulous servo accelerometers on a rigid fixture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TransientConfig {
    /// `|A|`, micro-g of the channel's own scale factor, drawn uniformly in `[min, max]`
    /// (the sign at random). Default 5-50 ug.
    pub amplitude_ug: [f64; 2],
    /// `tau`, simulated seconds, drawn log-uniformly in `[min, max]`. Default 3-30 s.
    pub tau_s: [f64; 2],
    /// The ringing's amplitude at the end of the move, micro-g, uniform. Default 20-100 ug.
    pub ringing_ug: [f64; 2],
    /// The ringing's frequency, Hz. Default 12 Hz.
    pub ringing_hz: f64,
    /// The ringing's decay time constant, simulated seconds. Default 0.15 s.
    pub ringing_tau_s: f64,
}

impl Default for TransientConfig {
    fn default() -> Self {
        TransientConfig {
            amplitude_ug: [5.0, 50.0],
            tau_s: [3.0, 30.0],
            ringing_ug: [20.0, 100.0],
            ringing_hz: 12.0,
            ringing_tau_s: 0.15,
        }
    }
}

impl TransientConfig {
    /// Checks the ranges (`[transient] <field>: <why>` on error).
    pub fn validate(&self) -> Result<(), String> {
        let range = |name: &str, r: [f64; 2], positive: bool| {
            let ok = r
                .iter()
                .all(|v| v.is_finite() && (*v > 0.0 || !positive && *v >= 0.0))
                && r[0] <= r[1];
            if ok {
                Ok(())
            } else {
                Err(format!(
                    "transient.{name} must be [min, max] with {} min <= max, got {r:?}",
                    if positive { "0 <" } else { "0 <=" }
                ))
            }
        };
        range("amplitude_ug", self.amplitude_ug, false)?;
        range("tau_s", self.tau_s, true)?;
        range("ringing_ug", self.ringing_ug, false)?;
        for (name, v) in [
            ("ringing_hz", self.ringing_hz),
            ("ringing_tau_s", self.ringing_tau_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("transient.{name} must be > 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// One channel's transient after one move.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelTransient {
    /// `A`, volts (signed).
    pub amplitude_v: f64,
    /// `tau`, simulated seconds.
    pub tau_s: f64,
    /// The ringing's amplitude, volts.
    pub ringing_v: f64,
    /// The ringing's phase, radians.
    pub ringing_phase_rad: f64,
    /// A creep that never settles, volts per simulated second (0: none; [`crate::Fault::Creep`]).
    pub creep_v_per_s: f64,
    /// A constant offset until the next move, volts (0: none; [`crate::Fault::Bump`]).
    pub offset_v: f64,
}

/// What one move left on the three channels, and the transient in every reading served
/// until the next move.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransientRecord {
    /// When the move ended, simulated seconds.
    pub start_s: f64,
    /// The transient of each channel.
    pub channels: [ChannelTransient; 3],
    /// The ringing's frequency, Hz.
    pub ringing_hz: f64,
    /// The ringing's decay time constant, simulated seconds.
    pub ringing_tau_s: f64,
    /// The transient part of each reading served, volts, per channel in serving order (the
    /// first [`MAX_SERVED`] at most).
    pub served_v: [Vec<f64>; 3],
}

/// Readings kept per channel and move.
pub const MAX_SERVED: usize = 100_000;

/// Moves kept.
const MAX_RECORDS: usize = 4096;

impl TransientRecord {
    /// The transient of `channel` at `now_s`, volts (the full amplitude before the move ends).
    pub fn value_v(&self, channel: usize, now_s: f64) -> f64 {
        let c = &self.channels[channel];
        let t = now_s - self.start_s;
        if t < 0.0 {
            return c.amplitude_v + c.offset_v;
        }
        let ringing = c.ringing_v
            * (-t / self.ringing_tau_s).exp()
            * (std::f64::consts::TAU * self.ringing_hz * t + c.ringing_phase_rad).sin();
        c.amplitude_v * (-t / c.tau_s).exp() + ringing + c.creep_v_per_s * t + c.offset_v
    }

    /// Simulated seconds after the move until channel `channel`'s exponential is below
    /// `level_v` (0 when it starts below; infinite for a creep).
    pub fn time_below_s(&self, channel: usize, level_v: f64) -> f64 {
        let c = &self.channels[channel];
        if c.creep_v_per_s != 0.0 {
            return f64::INFINITY;
        }
        let ratio = c.amplitude_v.abs() / level_v;
        if ratio <= 1.0 {
            0.0
        } else {
            c.tau_s * ratio.ln()
        }
    }
}

/// The transients of one bench: the current move's and the record of past moves.
#[derive(Debug)]
pub(crate) struct Transients {
    config: TransientConfig,
    /// Each channel's scale factor, V/g (amplitudes are in g of it).
    scale_v_per_g: [f64; 3],
    rng: ChaCha8Rng,
    records: VecDeque<TransientRecord>,
    /// A creep for the next move ([`crate::Fault::Creep`]): channel and volts per second.
    pending_creep: Option<(usize, f64)>,
    /// An offset for the next move ([`crate::Fault::Bump`]): channel and volts.
    pending_bump: Option<(usize, f64)>,
}

impl Transients {
    /// Transients drawn from `config` with their own random stream of `seed`.
    pub(crate) fn new(config: TransientConfig, scale_v_per_g: [f64; 3], seed: u64) -> Self {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        rng.set_stream(7);
        Transients {
            config,
            scale_v_per_g,
            rng,
            records: VecDeque::new(),
            pending_creep: None,
            pending_bump: None,
        }
    }

    /// The next move's channel `channel` creeps at `volts_per_s` and never settles.
    pub(crate) fn creep_next_move(&mut self, channel: usize, volts_per_s: f64) {
        self.pending_creep = Some((channel.min(2), volts_per_s));
    }

    /// The next move's channel `channel` reads `volts` off until the move after.
    pub(crate) fn bump_next_move(&mut self, channel: usize, volts: f64) {
        self.pending_bump = Some((channel.min(2), volts));
    }

    /// Starts a new transient for a move that ends at `end_s`, unless the current one began
    /// then or later (the same move seen again, or a remount after the shaft came to rest).
    pub(crate) fn moved(&mut self, end_s: f64) {
        if self.records.back().is_some_and(|r| r.start_s >= end_s) {
            return;
        }
        let c = self.config;
        let creep = self.pending_creep.take();
        let bump = self.pending_bump.take();
        let channels = [0, 1, 2].map(|channel| {
            let scale = self.scale_v_per_g[channel].abs().max(1e-12) * 1e-6;
            let magnitude = uniform(&mut self.rng, c.amplitude_ug);
            let sign = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let tau_s = log_uniform(&mut self.rng, c.tau_s);
            let ringing_v = uniform(&mut self.rng, c.ringing_ug) * scale;
            let ringing_phase_rad = self.rng.random_range(0.0..std::f64::consts::TAU);
            ChannelTransient {
                amplitude_v: sign * magnitude * scale,
                tau_s,
                ringing_v,
                ringing_phase_rad,
                creep_v_per_s: match creep {
                    Some((ch, rate)) if ch == channel => rate,
                    _ => 0.0,
                },
                offset_v: match bump {
                    Some((ch, volts)) if ch == channel => volts,
                    _ => 0.0,
                },
            }
        });
        if self.records.len() == MAX_RECORDS {
            self.records.pop_front();
        }
        self.records.push_back(TransientRecord {
            start_s: end_s,
            channels,
            ringing_hz: c.ringing_hz,
            ringing_tau_s: c.ringing_tau_s,
            served_v: Default::default(),
        });
    }

    /// The transient of a reading of `channel` served at `now_s` (kept in the record), volts.
    pub(crate) fn serve_v(&mut self, channel: usize, now_s: f64) -> f64 {
        let Some(record) = self.records.back_mut() else {
            return 0.0;
        };
        let value = record.value_v(channel, now_s);
        if record.served_v[channel].len() < MAX_SERVED {
            record.served_v[channel].push(value);
        }
        value
    }

    /// The transient of `channel` at `now_s` without serving a reading, volts.
    pub(crate) fn value_v(&self, channel: usize, now_s: f64) -> f64 {
        self.records
            .back()
            .map_or(0.0, |r| r.value_v(channel, now_s))
    }

    /// Every move's transient kept, oldest first.
    pub(crate) fn records(&self) -> Vec<TransientRecord> {
        self.records.iter().cloned().collect()
    }
}

fn uniform(rng: &mut ChaCha8Rng, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.random_range(range[0]..range[1])
    } else {
        range[0]
    }
}

fn log_uniform(rng: &mut ChaCha8Rng, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.random_range(range[0].ln()..range[1].ln()).exp()
    } else {
        range[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_move_draws_its_own_transient_within_the_ranges() {
        let mut t = Transients::new(TransientConfig::default(), [1.0, 2.0, 1.0], 5);
        assert_eq!(t.serve_v(0, 1.0), 0.0);
        t.moved(10.0);
        t.moved(10.0); // the same move seen twice
        t.moved(20.0);
        let records = t.records();
        assert_eq!(records.len(), 2);
        for r in &records {
            for (channel, c) in r.channels.iter().enumerate() {
                let scale = [1.0, 2.0, 1.0][channel] * 1e-6;
                assert!(
                    (5.0 * scale..=50.0 * scale).contains(&c.amplitude_v.abs()),
                    "{c:?}"
                );
                assert!((3.0..=30.0).contains(&c.tau_s), "{c:?}");
            }
        }
        assert_ne!(records[0].channels, records[1].channels);
        let r = &records[1];
        // Long after the ringing: the exponential alone.
        let c = r.channels[1];
        let at = 20.0 + 5.0;
        assert!((t.serve_v(1, at) - c.amplitude_v * (-5.0 / c.tau_s).exp()).abs() < 1e-15);
        assert_eq!(t.records()[1].served_v[1].len(), 1);
        assert_eq!(r.value_v(0, 19.0), r.channels[0].amplitude_v);
        let level = 1e-6;
        let below = r.time_below_s(0, level);
        assert!(
            (r.channels[0].amplitude_v.abs() * (-below / r.channels[0].tau_s).exp() - level).abs()
                < 1e-15
        );
    }

    #[test]
    fn a_creep_lasts_one_move() {
        let mut t = Transients::new(TransientConfig::default(), [1.0; 3], 5);
        t.creep_next_move(2, 1e-7);
        t.moved(0.0);
        t.moved(1.0);
        let records = t.records();
        assert_eq!(records[0].channels[2].creep_v_per_s, 1e-7);
        assert_eq!(records[0].time_below_s(2, 1e-6), f64::INFINITY);
        assert_eq!(records[1].channels[2].creep_v_per_s, 0.0);
    }

    #[test]
    fn bad_ranges_are_named() {
        let bad = TransientConfig {
            tau_s: [30.0, 3.0],
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().starts_with("transient.tau_s"));
    }
}
