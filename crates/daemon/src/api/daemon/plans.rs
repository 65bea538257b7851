//! Plans as clients write them (`standard`, `extended`, custom stops) and temperature sweeps,
//! checked against the limits.

use super::registry::Daemon;
use crate::common::error::invalid;
use crate::common::ApiError;
use trical_proto::v1 as pb;
use trical_solver::sweep::{SweepOrder, TemperatureSweep};
use trical_solver::{Mounting, TestPlan};

/// The plan of a check run: the block in the check attitude (based on M1) at each angle.
pub fn check_plan(angles_deg: &[f64]) -> TestPlan {
    let mut plan = TestPlan::custom(
        &angles_deg
            .iter()
            .map(|a| (Mounting::M1, *a))
            .collect::<Vec<_>>(),
        1,
    );
    plan.name = "check".to_string();
    plan
}

/// Parses a plan as a client gives it: `standard`, `extended`, or custom stops
/// `M1:0,90,180;M2:0,90` (each mounting's angles in degrees), with `passes` passes.
pub fn parse_plan(text: &str, passes: u32) -> Result<TestPlan, ApiError> {
    let plan = match text.trim() {
        "" | "standard" => TestPlan::standard(),
        "extended" => TestPlan::extended(),
        "check" => return Err(invalid("plan", "a check plan is made by start_run")),

        custom => {
            crate::common::limits::check_text(
                "plan",
                custom,
                crate::common::limits::MAX_PLAN_TEXT_CHARS,
                false,
            )?;
            let mut stops = Vec::new();
            let mut order: Vec<Mounting> = Vec::new();
            for part in custom.split(';').filter(|p| !p.trim().is_empty()) {
                let (name, angles) = part.split_once(':').ok_or_else(|| {
                    invalid(
                        "plan",
                        format!("{part:?} is not MOUNTING:ANGLE,ANGLE,... (e.g. M1:0,90,180)"),
                    )
                })?;
                let mounting: Mounting =
                    name.parse()
                        .map_err(|e: trical_solver::geometry::UnknownMounting| {
                            invalid("plan", e.to_string())
                        })?;
                // A mounting that comes back would be merged into its first block (no
                // remount back): refused rather than silently reordered.
                match order.last() {
                    Some(last) if *last == mounting => {}
                    _ if order.contains(&mounting) => {
                        return Err(invalid(
                            "plan",
                            format!(
                                "{mounting} comes back after {} in {custom:.60?}: give each \
                                 mounting's angles in one block (a remount back to a mounting \
                                 is not supported)",
                                order.last().map(|m| m.to_string()).unwrap_or_default()
                            ),
                        ))
                    }
                    _ => order.push(mounting),
                }
                for angle in angles.split(',') {
                    let deg: f64 = angle.trim().parse().map_err(|_| {
                        invalid(
                            "plan",
                            format!("{angle:.40?} in {part:.60?} is not an angle in degrees"),
                        )
                    })?;
                    crate::common::limits::check_angle(deg, part)?;
                    stops.push((mounting, deg));
                    crate::common::limits::check_plan_stops(stops.len() * passes as usize)?;
                }
            }
            TestPlan::custom(&stops, passes)
        }
    };
    plan.validate()
        .map_err(|e| invalid("plan", e.to_string()))?;
    Ok(plan)
}

impl Daemon {
    /// The temperature sweep a request asks for, checked against the chamber.
    pub(super) fn parse_sweep(
        &self,
        request: &pb::StartRunRequest,
        is_check: bool,
    ) -> Result<Option<TemperatureSweep>, ApiError> {
        if request.set_points_c.is_empty() {
            if !request.order.trim().is_empty() {
                return Err(invalid("order", "is only used with set_points_c"));
            }
            return Ok(None);
        }
        crate::common::limits::check_set_points(request.set_points_c.len())?;
        let order: SweepOrder = request.order.parse().map_err(|e| invalid("order", e))?;
        if is_check {
            return Err(invalid(
                "set_points_c",
                "a check run is taken at the bench's temperature: give no set points",
            ));
        }
        let Some(thermal) = &self.settings.thermal else {
            return Err(invalid(
                "set_points_c",
                "this daemon has no thermal chamber ([instruments.chamber] in its config)",
            ));
        };
        let sweep = TemperatureSweep {
            set_points_c: request.set_points_c.clone(),
            order,
        };
        sweep
            .validate()
            .map_err(|e| invalid("set_points_c", e.to_string()))?;
        let (min_c, max_c) = thermal.set_point_range_c;
        if let Some(t) = sweep
            .set_points_c
            .iter()
            .find(|t| !(min_c..=max_c).contains(*t))
        {
            return Err(invalid(
                "set_points_c",
                format!("{t} C is outside the chamber's range {min_c}..{max_c} C"),
            ));
        }
        Ok(Some(sweep))
    }
}
