//! Test plans: the ordered stops of a calibration test (method.md section 2).

use serde::{Deserialize, Serialize};

use crate::geometry::{nominal_specific_force, Mounting};
use crate::observability::{unobservable_coefficients, Unobservable};

/// Number of positions in one pass of the eight-point test (position 9 is back at 360 deg).
pub const POSITIONS_PER_PASS: u32 = 9;
/// Number of passes in the standard test ("triple passage").
pub const STANDARD_PASSES: u32 = 3;

/// The platform angle of test position `l` (1-based): `(l - 1) * 45` degrees.
pub fn position_angle_deg(position: u32) -> f64 {
    (position.saturating_sub(1)) as f64 * 45.0
}

/// One stop of a test: where the block is and which reading this is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    /// The mounting of the block.
    pub mounting: Mounting,
    /// Pass number, 1-based.
    pub pass: u32,
    /// Position number within the pass, 1-based.
    pub position: u32,
    /// Commanded platform angle, degrees.
    pub phi_deg: f64,
}

/// A named, ordered list of stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestPlan {
    /// `standard`, `extended` or `custom`.
    pub name: String,
    /// The stops in the order the test visits them (mounting-major, then pass, then position).
    pub stops: Vec<Stop>,
}

/// A plan that cannot be run or solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The plan has no stops.
    #[error("the plan has no stops")]
    Empty,
    /// A stop's angle is not a finite number.
    #[error("stop {index} ({mounting}) has a non-finite angle")]
    NonFiniteAngle {
        /// 0-based stop index.
        index: usize,
        /// Its mounting.
        mounting: Mounting,
    },
    /// The plan's attitudes cannot determine every coefficient.
    #[error("{0}")]
    Unobservable(Unobservable),
    /// A plan name that is not known.
    #[error("unknown plan {0:?}: expected standard or extended")]
    UnknownName(String),
}

impl TestPlan {
    /// The seed's test: M1 then M2, positions 1..9, three passes (54 stops).
    pub fn standard() -> Self {
        Self::eight_point("standard", &[Mounting::M1, Mounting::M2], STANDARD_PASSES)
    }

    /// This project's extended test: M1, M2 and M3, positions 1..9, three passes (81 stops).
    pub fn extended() -> Self {
        Self::eight_point("extended", &Mounting::ALL, STANDARD_PASSES)
    }

    /// A named plan: `standard` or `extended`.
    pub fn named(name: &str) -> Result<Self, PlanError> {
        match name {
            "standard" => Ok(Self::standard()),
            "extended" => Ok(Self::extended()),
            other => Err(PlanError::UnknownName(other.to_string())),
        }
    }

    /// The eight-point test with the given mountings and passes.
    pub fn eight_point(name: &str, mountings: &[Mounting], passes: u32) -> Self {
        let mut stops = Vec::new();
        for &mounting in mountings {
            for pass in 1..=passes {
                for position in 1..=POSITIONS_PER_PASS {
                    stops.push(Stop {
                        mounting,
                        pass,
                        position,
                        phi_deg: position_angle_deg(position),
                    });
                }
            }
        }
        TestPlan {
            name: name.to_string(),
            stops,
        }
    }

    /// A custom plan from a list of (mounting, angle in degrees) stops, repeated `passes` times
    /// per mounting; positions are numbered 1.. in list order within each mounting.
    pub fn custom(stops: &[(Mounting, f64)], passes: u32) -> Self {
        let mut mountings: Vec<Mounting> = Vec::new();
        for (m, _) in stops {
            if !mountings.contains(m) {
                mountings.push(*m);
            }
        }
        let mut out = Vec::new();
        for mounting in mountings {
            let angles: Vec<f64> = stops
                .iter()
                .filter(|(m, _)| *m == mounting)
                .map(|(_, a)| *a)
                .collect();
            for pass in 1..=passes {
                for (i, &phi_deg) in angles.iter().enumerate() {
                    out.push(Stop {
                        mounting,
                        pass,
                        position: i as u32 + 1,
                        phi_deg,
                    });
                }
            }
        }
        TestPlan {
            name: "custom".to_string(),
            stops: out,
        }
    }

    /// The mountings the plan uses, in order of first use.
    pub fn mountings(&self) -> Vec<Mounting> {
        let mut out = Vec::new();
        for stop in &self.stops {
            if !out.contains(&stop.mounting) {
                out.push(stop.mounting);
            }
        }
        out
    }

    /// Checks that the plan is non-empty, finite and observes all 12 coefficients.
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.stops.is_empty() {
            return Err(PlanError::Empty);
        }
        if let Some((index, stop)) = self
            .stops
            .iter()
            .enumerate()
            .find(|(_, s)| !s.phi_deg.is_finite())
        {
            return Err(PlanError::NonFiniteAngle {
                index,
                mounting: stop.mounting,
            });
        }
        let forces: Vec<_> = self
            .stops
            .iter()
            .map(|s| nominal_specific_force(s.mounting, s.phi_deg))
            .collect();
        match unobservable_coefficients(&forces) {
            Some(missing) => Err(PlanError::Unobservable(missing)),
            None => Ok(()),
        }
    }
}

/// The platform angles of the seed's gravity check: `theta_j = 45 + (j - 1) * 90` degrees.
pub fn check_angles_deg(count: u32) -> Vec<f64> {
    (0..count)
        .map(|j| 45.0 + j as f64 * 360.0 / count as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_and_extended_sizes() {
        let s = TestPlan::standard();
        assert_eq!(s.stops.len(), 54);
        assert_eq!(s.stops[8].phi_deg, 360.0);
        assert_eq!(s.stops[9].pass, 2);
        assert_eq!(s.mountings(), vec![Mounting::M1, Mounting::M2]);
        assert_eq!(TestPlan::extended().stops.len(), 81);
        assert!(s.validate().is_ok());
        assert!(TestPlan::extended().validate().is_ok());
    }

    #[test]
    fn one_mounting_is_refused_with_the_missing_coefficients() {
        let plan = TestPlan::eight_point("m1-only", &[Mounting::M1], 3);
        let err = plan.validate().unwrap_err().to_string();
        assert!(
            err.contains("Kxy") && err.contains("Kyy") && err.contains("Kzy"),
            "{err}"
        );
        assert!(!err.contains("Kxx"), "{err}");
    }

    #[test]
    fn custom_plan_numbers_positions_per_mounting() {
        let plan = TestPlan::custom(
            &[
                (Mounting::M1, 0.0),
                (Mounting::M2, 90.0),
                (Mounting::M1, 180.0),
            ],
            2,
        );
        assert_eq!(plan.stops.len(), 6);
        assert_eq!(plan.stops[1].position, 2);
        assert_eq!(plan.stops[1].phi_deg, 180.0);
        assert_eq!(plan.stops[4].mounting, Mounting::M2);
    }

    #[test]
    fn seed_check_angles() {
        assert_eq!(check_angles_deg(4), vec![45.0, 135.0, 225.0, 315.0]);
    }
}
