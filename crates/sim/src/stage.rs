//! The SMC100 controller's state machine and the stage's motion, as a pure function of
//! simulated time (no thread: motion is evaluated when someone looks).
//!
//! States (the two-character code of `TS`): `0A` NOT REFERENCED from reset (power-up), `0B`
//! from HOMING (a stopped home search), `0D` from DISABLE, `1E` HOMING, `28` MOVING, `32` READY
//! from HOMING, `33` READY from MOVING, `34` READY from DISABLE, `3C` DISABLE from READY, `3D`
//! DISABLE from MOVING (also where a stalled move ends, with the following-error bit `0x0020`).
//!
//! The stage reports its own idea of its position (`TP`: the commanded path); the shaft's true
//! angle follows the same path but ends at the target plus the positioning error (alpha4), which
//! only the external encoder sees.

use crate::config::StageConfig;

/// Positioner error bit of a following error (what a stalled motor gives).
pub(crate) const FOLLOWING_ERROR_BIT: u16 = 0x0020;

/// A controller error letter of `TE` (`@` = none).
pub(crate) type ErrorLetter = char;

/// `TE` letter: parameter missing or out of range.
pub(crate) const ERR_PARAMETER: ErrorLetter = 'C';
/// `TE` letter: home sequence already started.
pub(crate) const ERR_HOMING_STARTED: ErrorLetter = 'E';
/// `TE` letter: displacement out of limits.
pub(crate) const ERR_OUT_OF_LIMITS: ErrorLetter = 'G';
/// `TE` letter: not allowed in NOT REFERENCED.
pub(crate) const ERR_NOT_REFERENCED: ErrorLetter = 'H';
/// `TE` letter: not allowed in DISABLE.
pub(crate) const ERR_DISABLE: ErrorLetter = 'J';
/// `TE` letter: not allowed in READY.
pub(crate) const ERR_READY: ErrorLetter = 'K';
/// `TE` letter: not allowed in MOVING.
pub(crate) const ERR_MOVING: ErrorLetter = 'M';

#[derive(Debug, Clone, Copy, PartialEq)]
enum MotionKind {
    Homing,
    Move,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    kind: MotionKind,
    start_s: f64,
    duration_s: f64,
    from_nominal_deg: f64,
    to_nominal_deg: f64,
    from_true_deg: f64,
    to_true_deg: f64,
    /// Fraction of the path at which the move stalls, if it does.
    stall_at: Option<f64>,
}

impl Motion {
    fn fraction(&self, now_s: f64) -> f64 {
        if self.duration_s <= 0.0 {
            1.0
        } else {
            ((now_s - self.start_s) / self.duration_s).clamp(0.0, 1.0)
        }
    }

    fn positions(&self, fraction: f64) -> (f64, f64) {
        let nominal =
            self.from_nominal_deg + (self.to_nominal_deg - self.from_nominal_deg) * fraction;
        let truth = self.from_true_deg + (self.to_true_deg - self.from_true_deg) * fraction;
        (nominal, truth)
    }
}

/// The stage: controller state, positions, and the motion in progress.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StageModel {
    config: StageConfig,
    state: u8,
    nominal_deg: f64,
    true_deg: f64,
    target_deg: f64,
    motion: Option<Motion>,
    positioner_error: u16,
    last_error: ErrorLetter,
    stall_armed: bool,
    /// When the last motion that changed the angle ends (or ended), simulated seconds.
    rest_since_s: f64,
}

impl StageModel {
    /// A stage just powered up: NOT REFERENCED, at `shaft_deg`.
    pub(crate) fn new(config: StageConfig, shaft_deg: f64) -> Self {
        StageModel {
            config,
            state: 0x0A,
            nominal_deg: shaft_deg,
            true_deg: shaft_deg,
            target_deg: shaft_deg,
            motion: None,
            positioner_error: 0,
            last_error: '@',
            stall_armed: false,
            rest_since_s: 0.0,
        }
    }

    /// Finishes (or stalls) the motion in progress if its time has come.
    pub(crate) fn update(&mut self, now_s: f64) {
        let Some(motion) = self.motion else { return };
        if let Some(stall_at) = motion.stall_at {
            if motion.fraction(now_s) >= stall_at {
                let (nominal, truth) = motion.positions(stall_at);
                self.rest_since_s = motion.start_s + motion.duration_s * stall_at;
                self.nominal_deg = nominal;
                self.true_deg = truth;
                self.motion = None;
                self.state = 0x3D;
                self.positioner_error |= FOLLOWING_ERROR_BIT;
                return;
            }
        }
        if motion.fraction(now_s) >= 1.0 {
            self.nominal_deg = motion.to_nominal_deg;
            self.true_deg = motion.to_true_deg;
            self.motion = None;
            self.state = match motion.kind {
                MotionKind::Homing => 0x32,
                MotionKind::Move => 0x33,
            };
        }
    }

    /// The state code of `TS` now.
    pub(crate) fn state_code(&mut self, now_s: f64) -> u8 {
        self.update(now_s);
        self.state
    }

    /// The positioner error bits of `TS` now.
    pub(crate) fn positioner_error(&mut self, now_s: f64) -> u16 {
        self.update(now_s);
        self.positioner_error
    }

    /// The stage's own position reading (`TP`), degrees.
    pub(crate) fn reported_deg(&mut self, now_s: f64) -> f64 {
        self.update(now_s);
        match self.motion {
            Some(m) => m.positions(m.fraction(now_s)).0,
            None => self.nominal_deg,
        }
    }

    /// The shaft's true angle, degrees.
    pub(crate) fn true_deg(&mut self, now_s: f64) -> f64 {
        self.update(now_s);
        match self.motion {
            Some(m) => m.positions(m.fraction(now_s)).1,
            None => self.true_deg,
        }
    }

    /// The last target of `PA` / `PR`, degrees.
    pub(crate) fn target_deg(&self) -> f64 {
        self.target_deg
    }

    /// Takes the last command error (`TE`), leaving `@`.
    pub(crate) fn take_error(&mut self) -> ErrorLetter {
        std::mem::replace(&mut self.last_error, '@')
    }

    /// Records a command error for `TE`.
    pub(crate) fn set_error(&mut self, letter: ErrorLetter) {
        self.last_error = letter;
    }

    /// Speed of a move, degrees per simulated second.
    pub(crate) fn speed_deg_per_s(&self) -> f64 {
        self.config.speed_deg_per_s
    }

    /// Sets the speed of later moves (`VA`).
    pub(crate) fn set_speed(&mut self, speed_deg_per_s: f64) -> Result<(), ErrorLetter> {
        if speed_deg_per_s.is_finite() && speed_deg_per_s > 0.0 && speed_deg_per_s <= 1e4 {
            self.config.speed_deg_per_s = speed_deg_per_s;
            Ok(())
        } else {
            Err(ERR_PARAMETER)
        }
    }

    /// The travel limits `(min, max)`, degrees.
    pub(crate) fn limits_deg(&self) -> (f64, f64) {
        (self.config.min_deg, self.config.max_deg)
    }

    fn is_ready(&self) -> bool {
        (0x32..=0x35).contains(&self.state)
    }

    fn refuse_by_state(&self) -> ErrorLetter {
        match self.state {
            0x0A..=0x11 => ERR_NOT_REFERENCED,
            0x1E | 0x1F => ERR_HOMING_STARTED,
            0x28 => ERR_MOVING,
            0x3C..=0x3E => ERR_DISABLE,
            _ => ERR_READY,
        }
    }

    /// `OR`: starts the home search (allowed only when NOT REFERENCED); `error_deg` is the
    /// shaft's true error at home.
    pub(crate) fn home(&mut self, now_s: f64, error_deg: f64) -> Result<(), ErrorLetter> {
        self.update(now_s);
        if !(0x0A..=0x11).contains(&self.state) {
            return Err(match self.state {
                0x1E | 0x1F => ERR_HOMING_STARTED,
                s if (0x32..=0x35).contains(&s) => ERR_READY,
                _ => self.refuse_by_state(),
            });
        }
        let travel_s = self.nominal_deg.abs() / self.config.speed_deg_per_s;
        self.start_motion(
            MotionKind::Homing,
            0.0,
            error_deg,
            travel_s + self.config.home_search_s,
            now_s,
        );
        self.state = 0x1E;
        self.positioner_error = 0;
        Ok(())
    }

    /// `PA`: moves to `target_deg`; `error_deg` is the positioning error of this move. Allowed
    /// when READY or MOVING (a new target replaces the old one).
    pub(crate) fn move_to(
        &mut self,
        target_deg: f64,
        now_s: f64,
        error_deg: f64,
    ) -> Result<(), ErrorLetter> {
        self.update(now_s);
        if !(self.is_ready() || self.state == 0x28) {
            return Err(self.refuse_by_state());
        }
        if !target_deg.is_finite() {
            return Err(ERR_PARAMETER);
        }
        if target_deg < self.config.min_deg || target_deg > self.config.max_deg {
            return Err(ERR_OUT_OF_LIMITS);
        }
        let from = self.reported_deg(now_s);
        let duration_s = (target_deg - from).abs() / self.config.speed_deg_per_s;
        self.start_motion(MotionKind::Move, target_deg, error_deg, duration_s, now_s);
        self.target_deg = target_deg;
        self.state = 0x28;
        Ok(())
    }

    fn start_motion(
        &mut self,
        kind: MotionKind,
        to_deg: f64,
        error_deg: f64,
        duration_s: f64,
        now_s: f64,
    ) {
        let from_nominal = self.reported_deg(now_s);
        let from_true = self.true_deg(now_s);
        let stall_at =
            (kind == MotionKind::Move && std::mem::take(&mut self.stall_armed)).then_some(0.5);
        if (to_deg + error_deg - from_true).abs() > 1e-9 {
            self.rest_since_s = now_s + duration_s.max(0.0);
        }
        self.motion = Some(Motion {
            kind,
            start_s: now_s,
            duration_s,
            from_nominal_deg: from_nominal,
            to_nominal_deg: to_deg,
            from_true_deg: from_true,
            to_true_deg: to_deg + error_deg,
            stall_at,
        });
    }

    /// When the shaft last came (or will come) to rest, simulated seconds.
    pub(crate) fn rest_since_s(&self) -> f64 {
        self.rest_since_s
    }

    /// `ST`: stops a move or a home search where the stage is now.
    pub(crate) fn stop(&mut self, now_s: f64) {
        self.update(now_s);
        if let Some(m) = self.motion.take() {
            self.rest_since_s = now_s;
            let (nominal, truth) = m.positions(m.fraction(now_s));
            self.nominal_deg = nominal;
            self.true_deg = truth;
            self.state = match m.kind {
                MotionKind::Homing => 0x0B,
                MotionKind::Move => 0x33,
            };
        }
    }

    /// `RS`: resets the controller to NOT REFERENCED (motion stops).
    pub(crate) fn reset(&mut self, now_s: f64) {
        self.stop(now_s);
        self.state = 0x0A;
        self.positioner_error = 0;
        self.last_error = '@';
    }

    /// `MM0` (disable) / `MM1` (enable).
    pub(crate) fn set_enabled(&mut self, enabled: bool, now_s: f64) -> Result<(), ErrorLetter> {
        self.update(now_s);
        match (enabled, self.state) {
            (true, 0x3C..=0x3E) => {
                self.state = 0x34;
                self.positioner_error = 0;
                Ok(())
            }
            (true, s) if (0x32..=0x35).contains(&s) => Ok(()),
            (false, s) if (0x32..=0x35).contains(&s) => {
                self.state = 0x3C;
                Ok(())
            }
            (false, 0x3C..=0x3E) => Ok(()),
            _ => Err(self.refuse_by_state()),
        }
    }

    /// Arms a stall: the move in progress stalls now, else the next move stalls half-way; the
    /// stage then stays in DISABLE (`3D`) until `MM1`.
    pub(crate) fn arm_stall(&mut self, now_s: f64) {
        self.update(now_s);
        match self.motion.as_mut() {
            Some(m) if m.kind == MotionKind::Move => m.stall_at = Some(m.fraction(now_s)),
            _ => self.stall_armed = true,
        }
        self.update(now_s);
    }

    /// Disarms a stall not yet happened.
    pub(crate) fn clear_stall(&mut self) {
        self.stall_armed = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage() -> StageModel {
        StageModel::new(
            StageConfig {
                speed_deg_per_s: 10.0,
                home_search_s: 1.0,
                ..StageConfig::default()
            },
            20.0,
        )
    }

    #[test]
    fn power_up_home_move_ready() {
        let mut s = stage();
        assert_eq!(s.state_code(0.0), 0x0A);
        assert_eq!(s.move_to(45.0, 0.0, 0.0), Err(ERR_NOT_REFERENCED));
        s.home(0.0, 0.001).unwrap();
        assert_eq!(s.state_code(1.0), 0x1E);
        assert_eq!(s.home(1.0, 0.0), Err(ERR_HOMING_STARTED));
        assert_eq!(s.state_code(3.1), 0x32); // 20 deg at 10 deg/s + 1 s search
        assert_eq!(s.reported_deg(3.1), 0.0);
        assert!((s.true_deg(3.1) - 0.001).abs() < 1e-12);
        s.move_to(90.0, 10.0, 0.002).unwrap();
        assert_eq!(s.state_code(13.0), 0x28);
        assert!((s.reported_deg(14.5) - 45.0).abs() < 1e-9);
        assert_eq!(s.state_code(19.1), 0x33);
        assert_eq!(s.reported_deg(20.0), 90.0);
        assert!((s.true_deg(20.0) - 90.002).abs() < 1e-12);
        assert_eq!(s.move_to(1000.0, 20.0, 0.0), Err(ERR_OUT_OF_LIMITS));
        assert_eq!(s.home(20.0, 0.0), Err(ERR_READY));
    }

    #[test]
    fn stall_ends_in_disable_until_enabled() {
        let mut s = stage();
        s.home(0.0, 0.0).unwrap();
        s.arm_stall(0.5);
        s.move_to(100.0, 10.0, 0.0).unwrap();
        assert_eq!(s.state_code(14.0), 0x28);
        assert_eq!(s.state_code(16.0), 0x3D);
        assert_eq!(s.positioner_error(16.0), FOLLOWING_ERROR_BIT);
        assert!((s.reported_deg(30.0) - 50.0).abs() < 1e-9);
        assert_eq!(s.move_to(10.0, 30.0, 0.0), Err(ERR_DISABLE));
        s.set_enabled(true, 30.0).unwrap();
        assert_eq!(s.state_code(30.0), 0x34);
        s.move_to(100.0, 30.0, 0.0).unwrap();
        assert_eq!(s.state_code(40.0), 0x33);
    }

    #[test]
    fn stop_freezes_the_motion() {
        let mut s = stage();
        s.home(0.0, 0.0).unwrap();
        s.move_to(100.0, 10.0, 0.0).unwrap();
        s.stop(12.0);
        assert_eq!(s.state_code(12.0), 0x33);
        assert!((s.reported_deg(50.0) - 20.0).abs() < 1e-9);
        s.reset(50.0);
        assert_eq!(s.state_code(50.0), 0x0A);
    }
}
