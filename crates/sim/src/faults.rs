//! Faults injectable at run time ([`Fault`]) and the per-instrument bookkeeping that applies
//! them: replies delayed, dropped, garbled or with a broken checksum, overloaded readings,
//! encoder jitter and error, a wrong mounting. (A vanished port is handled by the port's thread, a stalled stage by the
//! stage model; both are requested through [`Fault`] too.)

use std::collections::BTreeMap;
use std::time::Duration;

use rand::Rng;
use serde::{Deserialize, Serialize};
use trical_solver::Mounting;

use crate::role::Role;

/// A fault to inject with [`crate::RunningBench::inject`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Fault {
    /// The next `count` replies of `role` are sent `wall_delay_s` wall-clock seconds late (not
    /// scaled by the time scale: this exercises a driver's real timeouts).
    DelayReplies {
        /// The instrument.
        role: Role,
        /// How many replies.
        count: u32,
        /// The delay, wall-clock seconds.
        wall_delay_s: f64,
    },
    /// The next `count` replies of `role` are not sent at all (the command still takes effect).
    DropReplies {
        /// The instrument.
        role: Role,
        /// How many replies.
        count: u32,
    },
    /// The next `count` replies of `role` have about a third of their bytes (never the line
    /// terminator) replaced by bytes in 0x80..=0xFF, so they are not valid ASCII.
    GarbleReplies {
        /// The instrument.
        role: Role,
        /// How many replies.
        count: u32,
    },
    /// The next `count` replies of `role` have their last byte inverted: for the chamber's
    /// Modbus RTU frames, a CRC mismatch (a line protocol's reply loses its terminator).
    CorruptCrc {
        /// The instrument.
        role: Role,
        /// How many replies.
        count: u32,
    },
    /// The port of `role` disappears: the emulator closes the pseudo-terminal's master, so a
    /// driver holding the slave end reads and writes an error (EIO / hang-up) and the path is gone.
    Vanish {
        /// The instrument.
        role: Role,
    },
    /// A vanished port comes back on a new pseudo-terminal (a new path, see
    /// [`crate::RunningBench::ports`]; the ports file and links are rewritten).
    Reappear {
        /// The instrument.
        role: Role,
    },
    /// The next `count` `READ?` replies of a voltmeter (`dmm_*` or `scanner`: every channel) are
    /// overloads (`+9.90000000E+37`, with the reading's sign).
    Overload {
        /// The instrument.
        role: Role,
        /// How many replies.
        count: u32,
    },
    /// After the next move, voltmeter channel `channel` (0 = x, 1 = y, 2 = z) creeps at
    /// `volts_per_s` on top of its transient until the move after: a stop that never settles
    /// (needs `[transient]`).
    Creep {
        /// The channel, 0..=2.
        channel: u8,
        /// The creep, volts per simulated second.
        volts_per_s: f64,
    },
    /// After the next move, voltmeter channel `channel` reads `volts` off until the move
    /// after: a bumped fixture or a mis-seated block at one stop (needs `[transient]`).
    Bump {
        /// The channel, 0..=2.
        channel: u8,
        /// The offset, volts.
        volts: f64,
    },
    /// The readout reports the angle plus a random offset, uniform in `+-amplitude_arcsec`, new
    /// at each reply (0 turns it off).
    EncoderJitter {
        /// The amplitude, arc-seconds.
        amplitude_arcsec: f64,
    },
    /// The readout reports an encoder fault (`?` in the unit position) while `active`.
    EncoderError {
        /// On or off.
        active: bool,
    },
    /// The stage's move in progress (or else its next move) stalls half-way and the stage stays
    /// in DISABLE (`3D`, following error) until the host sends `MM1`.
    StageStall,
    /// The block is physically in `actual` whatever mounting the operator is asked for, until
    /// this fault is cleared (`None`) or [`Fault::Clear`].
    WrongMounting {
        /// The mounting the physics uses, or `None` to clear.
        actual: Option<Mounting>,
    },
    /// Clears every fault above except a vanished port (use [`Fault::Reappear`]).
    Clear,
}

/// How one reply is to be sent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct ReplyAction {
    /// Wait this long (wall clock) before sending.
    pub(crate) delay: Option<Duration>,
    /// Do not send it.
    pub(crate) drop: bool,
    /// Corrupt it.
    pub(crate) garble: bool,
    /// Invert its last byte (a Modbus CRC error).
    pub(crate) corrupt_crc: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct ReplyFaults {
    delay_count: u32,
    delay: Duration,
    drop_count: u32,
    garble_count: u32,
    corrupt_crc_count: u32,
    overload_count: u32,
}

/// The replies of one instrument each injected reply fault has still to spoil: a test sees
/// that its fault was really hit (0 left) rather than only injected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RemainingFaults {
    /// Replies still to delay.
    pub delay: u32,
    /// Replies still to drop.
    pub drop: u32,
    /// Replies still to garble.
    pub garble: u32,
    /// Modbus replies still to send with a bad CRC.
    pub corrupt_crc: u32,
    /// `READ?` replies still to overload.
    pub overload: u32,
}

/// The faults in force, per instrument and for the encoder and the block.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct FaultState {
    replies: BTreeMap<Role, ReplyFaults>,
    /// Encoder jitter amplitude, arc-seconds.
    pub(crate) jitter_arcsec: f64,
    /// The readout reports a fault.
    pub(crate) encoder_error: bool,
    /// The mounting the physics uses instead of the requested one.
    pub(crate) wrong_mounting: Option<Mounting>,
}

fn decrement(count: &mut u32) -> bool {
    if *count > 0 {
        *count -= 1;
        true
    } else {
        false
    }
}

impl FaultState {
    /// Records a reply-level, encoder or block fault (the others are not handled here).
    pub(crate) fn apply(&mut self, fault: &Fault) {
        match fault {
            Fault::DelayReplies {
                role,
                count,
                wall_delay_s,
            } => {
                let entry = self.replies.entry(*role).or_default();
                entry.delay_count = *count;
                entry.delay = crate::clock::wall_from_secs(*wall_delay_s);
            }
            Fault::DropReplies { role, count } => {
                self.replies.entry(*role).or_default().drop_count = *count
            }
            Fault::GarbleReplies { role, count } => {
                self.replies.entry(*role).or_default().garble_count = *count
            }
            Fault::CorruptCrc { role, count } => {
                self.replies.entry(*role).or_default().corrupt_crc_count = *count
            }
            Fault::Overload { role, count } => {
                self.replies.entry(*role).or_default().overload_count = *count
            }
            Fault::EncoderJitter { amplitude_arcsec } => {
                self.jitter_arcsec = amplitude_arcsec.abs()
            }
            Fault::EncoderError { active } => self.encoder_error = *active,
            Fault::WrongMounting { actual } => self.wrong_mounting = *actual,
            Fault::Clear => *self = FaultState::default(),
            Fault::Vanish { .. }
            | Fault::Reappear { .. }
            | Fault::StageStall
            | Fault::Creep { .. }
            | Fault::Bump { .. } => {}
        }
    }

    /// How the next reply of `role` is to be sent (consumes one count of each active fault).
    pub(crate) fn take_reply_action(&mut self, role: Role) -> ReplyAction {
        let Some(faults) = self.replies.get_mut(&role) else {
            return ReplyAction::default();
        };
        let delay = decrement(&mut faults.delay_count).then_some(faults.delay);
        let drop = decrement(&mut faults.drop_count);
        let garble = !drop && decrement(&mut faults.garble_count);
        let corrupt_crc = !drop && !garble && decrement(&mut faults.corrupt_crc_count);
        ReplyAction {
            delay,
            drop,
            garble,
            corrupt_crc,
        }
    }

    /// How many replies of `role` each reply fault still has to spoil.
    pub(crate) fn remaining(&self, role: Role) -> RemainingFaults {
        let f = self.replies.get(&role).cloned().unwrap_or_default();
        RemainingFaults {
            delay: f.delay_count,
            drop: f.drop_count,
            garble: f.garble_count,
            corrupt_crc: f.corrupt_crc_count,
            overload: f.overload_count,
        }
    }

    /// Whether the next `READ?` of `role` is an overload (consumes one count).
    pub(crate) fn take_overload(&mut self, role: Role) -> bool {
        self.replies
            .get_mut(&role)
            .is_some_and(|f| decrement(&mut f.overload_count))
    }
}

/// Corrupts a reply: about one byte in three of the payload (never the trailing CR/LF) becomes
/// a byte in 0x80..=0xFF; at least one byte changes.
pub(crate) fn garble<R: Rng + ?Sized>(reply: &[u8], rng: &mut R) -> Vec<u8> {
    let payload_len = reply
        .iter()
        .rposition(|b| *b != b'\r' && *b != b'\n')
        .map_or(0, |i| i + 1);
    let mut out = reply.to_vec();
    if payload_len == 0 {
        out.insert(0, 0xFF);
        return out;
    }
    let forced = rng.random_range(0..payload_len);
    for (i, byte) in out.iter_mut().take(payload_len).enumerate() {
        if i == forced || rng.random_range(0..3) == 0 {
            *byte = rng.random_range(0x80..=0xFF);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn counts_run_out() {
        let mut state = FaultState::default();
        state.apply(&Fault::DropReplies {
            role: Role::DmmX,
            count: 1,
        });
        state.apply(&Fault::GarbleReplies {
            role: Role::DmmX,
            count: 2,
        });
        let first = state.take_reply_action(Role::DmmX);
        assert!(first.drop && !first.garble);
        assert!(state.take_reply_action(Role::DmmX).garble);
        assert!(state.take_reply_action(Role::DmmX).garble);
        assert_eq!(state.take_reply_action(Role::DmmX), ReplyAction::default());
        assert_eq!(state.take_reply_action(Role::DmmY), ReplyAction::default());
        state.apply(&Fault::Overload {
            role: Role::Scanner,
            count: 1,
        });
        assert!(state.take_overload(Role::Scanner));
        assert!(!state.take_overload(Role::Scanner));
        state.apply(&Fault::CorruptCrc {
            role: Role::Chamber,
            count: 1,
        });
        assert!(state.take_reply_action(Role::Chamber).corrupt_crc);
        assert_eq!(
            state.take_reply_action(Role::Chamber),
            ReplyAction::default()
        );
        state.apply(&Fault::EncoderError { active: true });
        state.apply(&Fault::Clear);
        assert!(!state.encoder_error);
    }

    #[test]
    fn garble_keeps_the_terminator_and_breaks_ascii() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            let out = garble(b"+1.00000000E+00\r\n", &mut rng);
            assert!(out.ends_with(b"\r\n"));
            assert_eq!(out.len(), 17);
            assert!(!out.is_ascii());
        }
        assert_eq!(garble(b"\r\n", &mut rng), vec![0xFF, b'\r', b'\n']);
    }
}
