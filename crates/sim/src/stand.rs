//! The rotary stand's shaft: turned either by hand (a manual dividing head with a simulated
//! operator) or by the SMC100 stage, and read by the angle encoder.
//!
//! The manual head: `turn_head_to` leaves the shaft at the target plus a random
//! angle-setting error (alpha4); `announce_target` makes the simulated operator do the
//! same after the configured delay. Pending turns are applied lazily, whenever the shaft is
//! looked at, so no operator thread is needed.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::stage::StageModel;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PendingTurn {
    target_deg: f64,
    due_s: f64,
}

/// What drives the shaft.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Head {
    /// A dividing head turned by the (simulated) operator.
    Manual {
        /// The shaft's true angle, degrees.
        shaft_deg: f64,
        /// A target the operator was told about and will turn to.
        pending: Option<PendingTurn>,
    },
    /// The SMC100 motorised stage.
    Stage(Box<StageModel>),
}

/// The shaft, its angle-setting error and its encoder.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Stand {
    head: Head,
    setting_error: Option<Normal<f64>>,
    encoder_resolution_deg: f64,
    operator_delay_s: f64,
    /// When the manual head last came to rest, simulated seconds.
    manual_rest_s: f64,
}

impl Stand {
    /// A stand with the given head; `sigma_arcsec` is alpha4 (one sigma).
    pub(crate) fn new(
        head: Head,
        sigma_arcsec: f64,
        encoder_resolution_arcsec: f64,
        operator_delay_s: f64,
    ) -> Self {
        let sigma_deg = sigma_arcsec / 3600.0;
        Stand {
            head,
            setting_error: (sigma_deg > 0.0)
                .then(|| Normal::new(0.0, sigma_deg).ok())
                .flatten(),
            encoder_resolution_deg: encoder_resolution_arcsec / 3600.0,
            operator_delay_s,
            manual_rest_s: 0.0,
        }
    }

    /// One draw of the angle-setting error, degrees.
    pub(crate) fn draw_setting_error_deg<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        self.setting_error.map_or(0.0, |n| n.sample(rng))
    }

    /// Applies a pending operator turn whose time has come.
    pub(crate) fn advance<R: Rng + ?Sized>(&mut self, now_s: f64, rng: &mut R) {
        let setting_error = self.setting_error;
        if let Head::Manual { shaft_deg, pending } = &mut self.head {
            if let Some(turn) = *pending {
                if now_s >= turn.due_s {
                    *shaft_deg = turn.target_deg + setting_error.map_or(0.0, |n| n.sample(rng));
                    *pending = None;
                    self.manual_rest_s = turn.due_s;
                }
            }
        }
    }

    /// When the shaft last came (or will come) to rest after a move, simulated seconds: the
    /// manual head's last turn, or the end of the stage's last motion that changed its angle.
    pub(crate) fn rest_since_s<R: Rng + ?Sized>(&mut self, now_s: f64, rng: &mut R) -> f64 {
        self.advance(now_s, rng);
        match &mut self.head {
            Head::Manual { .. } => self.manual_rest_s,
            Head::Stage(stage) => stage.rest_since_s(),
        }
    }

    /// The shaft's true angle now, degrees (not normalised).
    pub(crate) fn shaft_deg<R: Rng + ?Sized>(&mut self, now_s: f64, rng: &mut R) -> f64 {
        self.advance(now_s, rng);
        match &mut self.head {
            Head::Manual { shaft_deg, .. } => *shaft_deg,
            Head::Stage(stage) => stage.true_deg(now_s),
        }
    }

    /// The encoder's reading of the shaft now: quantised to its resolution, in [0, 360).
    pub(crate) fn encoder_deg<R: Rng + ?Sized>(&mut self, now_s: f64, rng: &mut R) -> f64 {
        let shaft = self.shaft_deg(now_s, rng);
        let step = self.encoder_resolution_deg;
        let read = if step > 0.0 {
            (shaft / step).round() * step
        } else {
            shaft
        };
        trical_solver::units::normalize_deg(read)
    }

    /// The operator turns the manual head to `target_deg` now (error: the stage drives it).
    pub(crate) fn turn_head_to<R: Rng + ?Sized>(
        &mut self,
        target_deg: f64,
        now_s: f64,
        rng: &mut R,
    ) -> Result<(), ()> {
        let error = self.draw_setting_error_deg(rng);
        match &mut self.head {
            Head::Manual { shaft_deg, pending } => {
                *shaft_deg = target_deg + error;
                *pending = None;
                self.manual_rest_s = now_s;
                Ok(())
            }
            Head::Stage(_) => Err(()),
        }
    }

    /// Tells the operator the next target; the head is there `operator_delay_s` later.
    pub(crate) fn announce_target<R: Rng + ?Sized>(
        &mut self,
        target_deg: f64,
        now_s: f64,
        rng: &mut R,
    ) -> Result<(), ()> {
        if self.operator_delay_s <= 0.0 {
            return self.turn_head_to(target_deg, now_s, rng);
        }
        match &mut self.head {
            Head::Manual { pending, .. } => {
                *pending = Some(PendingTurn {
                    target_deg,
                    due_s: now_s + self.operator_delay_s,
                });
                Ok(())
            }
            Head::Stage(_) => Err(()),
        }
    }

    /// The operator's pending target, if any.
    pub(crate) fn pending_target_deg(&self) -> Option<f64> {
        match &self.head {
            Head::Manual { pending, .. } => pending.map(|p| p.target_deg),
            Head::Stage(_) => None,
        }
    }

    /// The stage, when the shaft is motorised.
    pub(crate) fn stage_mut(&mut self) -> Option<&mut StageModel> {
        match &mut self.head {
            Head::Stage(stage) => Some(stage),
            Head::Manual { .. } => None,
        }
    }
}

/// A manual head at `shaft_deg` with no pending turn.
pub(crate) fn manual_head(shaft_deg: f64) -> Head {
    Head::Manual {
        shaft_deg,
        pending: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn operator_turns_after_the_delay() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut stand = Stand::new(manual_head(0.0), 0.0, 0.36, 5.0);
        stand.announce_target(90.0, 10.0, &mut rng).unwrap();
        assert_eq!(stand.shaft_deg(14.9, &mut rng), 0.0);
        assert_eq!(stand.pending_target_deg(), Some(90.0));
        assert_eq!(stand.shaft_deg(15.0, &mut rng), 90.0);
        assert_eq!(stand.pending_target_deg(), None);
    }

    #[test]
    fn setting_error_and_encoder_quantisation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut stand = Stand::new(manual_head(0.0), 10.0, 0.36, 0.0);
        stand.turn_head_to(45.0, 0.0, &mut rng).unwrap();
        let shaft = stand.shaft_deg(0.0, &mut rng);
        assert!(shaft != 45.0 && (shaft - 45.0).abs() < 60.0 / 3600.0);
        let read = stand.encoder_deg(0.0, &mut rng);
        assert!((read - shaft).abs() <= 0.18 / 3600.0 + 1e-12);
        assert!(((read / 0.0001) - (read / 0.0001).round()).abs() < 1e-6);
        stand.turn_head_to(-0.00001, 0.0, &mut rng).unwrap();
        assert!(stand.encoder_deg(0.0, &mut rng) < 360.0);
    }
}
