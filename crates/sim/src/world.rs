//! The shared state of one simulated bench (`World`: block, stand, attitude, faults, random
//! numbers) behind one lock, with the clock and the shutdown signal (`Shared`), and the
//! [`Truth`] snapshot that tests compare instrument replies with.

use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use trical_solver::{BenchErrors, Coefficients, Mounting};

use crate::clock::{Shutdown, SimClock};
use crate::faults::FaultState;
use crate::physics::{specific_force, Attitude, TrueBlock};
use crate::stand::Stand;
use crate::thermal::ChamberModel;
use crate::transient::Transients;

/// What is true on the bench at one instant (for tests and diagnosis).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    /// Simulated seconds since the bench started.
    pub sim_time_s: f64,
    /// The block's coefficients now (temperature and drift applied).
    #[serde(skip)]
    pub coefficients: Coefficients,
    /// The block's coefficients at its reference temperature, without drift.
    #[serde(skip)]
    pub reference_coefficients: Coefficients,
    /// The stand's systematic errors alpha1, alpha2, alpha3.
    pub bench_errors: BenchErrors,
    /// alpha4, one sigma, arc-seconds.
    pub angle_setting_sigma_arcsec: f64,
    /// The attitude the operator was asked for.
    pub requested_attitude: Attitude,
    /// The attitude the physics uses (differs under [`crate::Fault::WrongMounting`]).
    pub physical_attitude: Attitude,
    /// The shaft's true angle, degrees (not normalised).
    pub shaft_deg: f64,
    /// The operator's pending target (manual head), degrees.
    pub pending_target_deg: Option<f64>,
    /// The specific force in block axes, units of g.
    pub specific_force_g: [f64; 3],
    /// The noise-free settled voltages (model 1 plus second-order terms), volts.
    pub voltages_v: [f64; 3],
    /// The transient on each channel now (`[transient]`; zeros without), volts: a reading is
    /// `voltages_v + transient_v` plus noise.
    pub transient_v: [f64; 3],
    /// One-sigma noise of each reading, volts.
    pub noise_v: f64,
    /// The block's temperature, C.
    pub block_temperature_c: f64,
    /// The chamber air's temperature, C (no chamber: `None`).
    pub chamber_air_c: Option<f64>,
    /// The chamber controller's set point, C (no chamber: `None`).
    pub chamber_set_point_c: Option<f64>,
    /// Local gravity, m/s^2 (reported only).
    pub local_g_mps2: f64,
}

/// The noise stream of `channel` for `seed` (streams 1..=3 of the seed's ChaCha8; stream 0 is
/// the stand's).
pub(crate) fn noise_rng(seed: u64, channel: usize) -> ChaCha8Rng {
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    rng.set_stream(channel as u64 + 1);
    rng
}

/// The block on its stand, with the faults in force and the random generator.
#[derive(Debug)]
pub(crate) struct World {
    pub(crate) block: TrueBlock,
    pub(crate) errors: BenchErrors,
    pub(crate) angle_setting_sigma_arcsec: f64,
    pub(crate) requested: Attitude,
    pub(crate) stand: Stand,
    pub(crate) faults: FaultState,
    /// The stand's draws (angle setting errors), encoder jitter and garbled bytes.
    pub(crate) rng: ChaCha8Rng,
    /// Each channel's noise from its own stream: the meters are read in parallel, so one
    /// shared stream would hand out its numbers in a different order each run, and a seed
    /// would not reproduce the readings.
    pub(crate) noise_rngs: [ChaCha8Rng; 3],
    pub(crate) local_g_mps2: f64,
    /// The thermal chamber around the block, if any.
    pub(crate) chamber: Option<ChamberModel>,
    /// Each channel's settling after a move (`None`: outputs settle at once).
    pub(crate) transients: Option<Transients>,
}

impl World {
    /// The attitude the physics uses: the requested one, unless a wrong mounting is injected.
    pub(crate) fn physical_attitude(&self) -> Attitude {
        match (self.requested, self.faults.wrong_mounting) {
            (Attitude::Mounted(_), Some(actual)) => Attitude::Mounted(actual),
            (requested, _) => requested,
        }
    }

    /// Sets the requested mounting at `now_s` (a remount starts a transient).
    pub(crate) fn set_mounting(&mut self, mounting: Mounting, now_s: f64) {
        self.requested = Attitude::Mounted(mounting);
        if let Some(t) = self.transients.as_mut() {
            t.moved(now_s);
        }
    }

    /// Starts a new transient when the shaft has come to rest since the last one.
    fn follow_moves(&mut self, now_s: f64) {
        if self.transients.is_some() {
            let rest = self.stand.rest_since_s(now_s, &mut self.rng);
            if let Some(t) = self.transients.as_mut() {
                t.moved(rest);
            }
        }
    }

    /// The specific force in block axes now, units of g.
    pub(crate) fn specific_force_g(&mut self, now_s: f64) -> Vector3<f64> {
        let shaft_deg = self.stand.shaft_deg(now_s, &mut self.rng);
        specific_force(&self.errors, self.physical_attitude(), shaft_deg)
    }

    /// Brings the chamber air and the block's temperature to `now_s` (nothing without a
    /// chamber: the block keeps the temperature it was given).
    pub(crate) fn advance_thermal(&mut self, now_s: f64) {
        if let Some(chamber) = self.chamber.as_mut() {
            let mut block_c = self.block.temperature_c();
            chamber.advance(now_s, &mut block_c);
            self.block.set_temperature_c(block_c);
        }
    }

    /// One noisy reading of channel 0..3 now, volts (the coefficients at the block's
    /// temperature now).
    pub(crate) fn sample_channel_v(&mut self, channel: usize, now_s: f64) -> f64 {
        self.advance_thermal(now_s);
        let force = self.specific_force_g(now_s);
        self.follow_moves(now_s);
        let transient_v = self
            .transients
            .as_mut()
            .map_or(0.0, |t| t.serve_v(channel, now_s));
        self.block
            .sample_v(channel, &force, now_s, &mut self.noise_rngs[channel])
            + transient_v
    }

    /// The encoder readout's angle now (jitter applied), degrees in [0, 360), and whether it
    /// reports a fault.
    pub(crate) fn encoder_reading(&mut self, now_s: f64) -> (f64, bool) {
        let read = self.stand.encoder_deg(now_s, &mut self.rng);
        let amplitude = self.faults.jitter_arcsec;
        let jitter_deg = if amplitude > 0.0 {
            self.rng.random_range(-amplitude..=amplitude) / 3600.0
        } else {
            0.0
        };
        (
            trical_solver::units::normalize_deg(read + jitter_deg),
            self.faults.encoder_error,
        )
    }

    /// A snapshot of the truth now.
    pub(crate) fn truth(&mut self, now_s: f64) -> Truth {
        self.advance_thermal(now_s);
        let shaft_deg = self.stand.shaft_deg(now_s, &mut self.rng);
        let force = specific_force(&self.errors, self.physical_attitude(), shaft_deg);
        let voltages = self.block.clean_voltages(&force, now_s);
        self.follow_moves(now_s);
        let transient_v = [0, 1, 2].map(|c| {
            self.transients
                .as_ref()
                .map_or(0.0, |t| t.value_v(c, now_s))
        });
        Truth {
            sim_time_s: now_s,
            coefficients: self.block.coefficients_at(now_s),
            reference_coefficients: self.block.reference_coefficients(),
            bench_errors: self.errors.clone(),
            angle_setting_sigma_arcsec: self.angle_setting_sigma_arcsec,
            requested_attitude: self.requested,
            physical_attitude: self.physical_attitude(),
            shaft_deg,
            pending_target_deg: self.stand.pending_target_deg(),
            specific_force_g: [force[0], force[1], force[2]],
            voltages_v: [voltages[0], voltages[1], voltages[2]],
            transient_v,
            noise_v: self.block.noise_v(),
            block_temperature_c: self.block.temperature_c(),
            chamber_air_c: self.chamber.as_ref().map(ChamberModel::air_c),
            chamber_set_point_c: self.chamber.as_ref().map(ChamberModel::set_point_c),
            local_g_mps2: self.local_g_mps2,
        }
    }
}

/// What every emulator thread shares: the world, the clock, the shutdown signal.
#[derive(Debug)]
pub(crate) struct Shared {
    world: Mutex<World>,
    pub(crate) clock: SimClock,
    pub(crate) shutdown: Shutdown,
}

impl Shared {
    /// Wraps a world.
    pub(crate) fn new(world: World, clock: SimClock) -> Self {
        Shared {
            world: Mutex::new(world),
            clock,
            shutdown: Shutdown::default(),
        }
    }

    /// Locks the world (a panicked holder does not poison it for the others).
    pub(crate) fn world(&self) -> MutexGuard<'_, World> {
        crate::sync::lock(&self.world)
    }

    /// Simulated seconds since the start.
    pub(crate) fn now_s(&self) -> f64 {
        self.clock.now_s()
    }

    /// The bench's calendar at simulated time `sim_s` ([`SimClock::calendar_time`]).
    pub(crate) fn calendar_time(&self, sim_s: f64) -> String {
        self.clock.calendar_time(sim_s)
    }

    /// Sleeps `sim_s` simulated seconds; false if the bench is shutting down.
    pub(crate) fn sleep_sim(&self, sim_s: f64) -> bool {
        self.shutdown.sleep(self.clock.wall_duration(sim_s))
    }

    /// Sleeps a wall-clock duration; false if the bench is shutting down.
    pub(crate) fn sleep_wall(&self, wall: Duration) -> bool {
        self.shutdown.sleep(wall)
    }
}
