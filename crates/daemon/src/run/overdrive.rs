//! Soak acceleration (`[thermal] overdrive`): command the chamber beyond a new set point for a
//! computed time, then short of it to brake the air, then the set point itself, so that the
//! block enters its band sooner.
//!
//! The model is the one the simulated chamber and most real ones follow: the air approaches
//! the commanded set point with time constant `tau_air`, the block approaches the air with
//! `tau_block`. Both are learned from the run's own soak history (air, block and commanded
//! set point at every poll): `d air/dt = (commanded - air) / tau_air` and
//! `d block/dt = (air - block) / tau_block`, each a least-squares rate fit through the origin
//! over the history thinned to steps well above the controller's 0.1 C resolution. A fit with
//! `r^2 < 0.8` (a rate-limited or overshooting controller, a noisy history) is refused, and the
//! soak is then the plain one. [`Fit::relative_u`] says how well the history pins the rates
//! down, so that the engine can learn from the first soak's own polls once they suffice.
//!
//! The plan is the time-optimal control of that two-state system under a bounded command
//! (bang-bang with one switch, Pontryagin's principle for a system with real poles): command
//! `target +- max_overshoot_c` (clamped to the block limits and the chamber's range) for
//! `hold_s`, then the other side, `target -+ max_overshoot_c`, for `brake_s`, chosen so that
//! the model's air and block both arrive at the target together, then the target. When the
//! limits leave no room to brake, the drive alone is held for the longest time after which the
//! model's block never passes the target by more than half its band. Either way the soak's
//! criterion (the band held for `soak_min_s`) is unchanged, so the data are as good as a plain
//! soak's. The engine keeps the commands within [`Limits`] whatever the model says.

/// How far the overdrive may go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Beyond the set point (either side), C.
    pub max_overshoot_c: f64,
    /// The lowest command: the block's limit within the chamber's range, C.
    pub min_c: f64,
    /// The highest command, C.
    pub max_c: f64,
}

/// One poll of the chamber during a soak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds on the engine's clock.
    pub t_s: f64,
    /// The air, C.
    pub air_c: f64,
    /// The block, C.
    pub block_c: f64,
    /// The set point commanded then, C.
    pub commanded_c: f64,
}

/// The learned time constants, seconds (the daemon's wall clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// The air's approach to the commanded set point.
    pub tau_air_s: f64,
    /// The block's approach to the air.
    pub tau_block_s: f64,
}

/// A model learned from a history, with how well the history determines it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The time constants.
    pub model: Model,
    /// The larger relative standard uncertainty of the two fitted rates (0.02: 2 %).
    pub relative_u: f64,
}

/// What to command and for how long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// The set point beyond the target, C.
    pub command_c: f64,
    /// How long to hold it, seconds.
    pub hold_s: f64,
    /// The set point short of the target that brakes the air, C.
    pub brake_c: f64,
    /// How long to hold the brake before commanding the target, seconds (0: no brake).
    pub brake_s: f64,
}

impl Plan {
    /// The set point to command `elapsed_s` after the plan started, for `target_c`.
    pub fn command_at(&self, elapsed_s: f64, target_c: f64) -> f64 {
        if elapsed_s < self.hold_s {
            self.command_c
        } else if elapsed_s < self.hold_s + self.brake_s {
            self.brake_c
        } else {
            target_c
        }
    }

    /// Seconds from the plan's start to the target's command.
    pub fn length_s(&self) -> f64 {
        self.hold_s + self.brake_s
    }

    /// The next time after `elapsed_s` (from the plan's start) at which the command changes,
    /// seconds from the start; None once the target is commanded.
    pub fn next_switch_s(&self, elapsed_s: f64) -> Option<f64> {
        [self.hold_s, self.length_s()]
            .into_iter()
            .find(|&t| t > elapsed_s)
    }
}

/// The lowest `r^2` of a rate fit the overdrive trusts.
pub const MIN_R2: f64 = 0.8;

/// `k`, `r^2` and the relative standard uncertainty of `k` of `y = k x` by least squares.
fn rate_fit(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let sxx: f64 = points.iter().map(|(x, _)| x * x).sum();
    let syy: f64 = points.iter().map(|(_, y)| y * y).sum();
    if sxx <= 0.0 || syy <= 0.0 || points.len() < 2 {
        return None;
    }
    let k = points.iter().map(|(x, y)| x * y).sum::<f64>() / sxx;
    let residual: f64 = points.iter().map(|(x, y)| (y - k * x).powi(2)).sum();
    let u_k = (residual / (points.len() - 1) as f64 / sxx).sqrt();
    Some((k, 1.0 - residual / syy, u_k / k.abs()))
}

/// The time constants the history shows, when both fits are good (see the module docs).
pub fn fit(history: &[Sample]) -> Option<Fit> {
    // Thin the history: keep a sample once the air or the block moved 0.5 C (five counts of
    // the controller's resolution) since the last kept one, or the command changed.
    let mut kept: Vec<Sample> = Vec::new();
    for s in history {
        match kept.last() {
            Some(k)
                if (s.air_c - k.air_c).abs() < 0.5
                    && (s.block_c - k.block_c).abs() < 0.5
                    && s.commanded_c == k.commanded_c =>
            {
                continue
            }
            _ => kept.push(*s),
        }
    }
    let mut air = Vec::new();
    let mut block = Vec::new();
    for w in kept.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dt = b.t_s - a.t_s;
        // Only pairs under one command, not across a gap between soaks.
        if dt.is_nan() || dt <= 0.0 || a.commanded_c != b.commanded_c {
            continue;
        }
        let mid_air = 0.5 * (a.air_c + b.air_c);
        let mid_block = 0.5 * (a.block_c + b.block_c);
        air.push((a.commanded_c - mid_air, (b.air_c - a.air_c) / dt));
        block.push((mid_air - mid_block, (b.block_c - a.block_c) / dt));
    }
    // A step must have happened: drives of more than 2 C.
    let moved = |points: &[(f64, f64)]| points.iter().any(|(x, _)| x.abs() > 2.0);
    if air.len() < 5 || block.len() < 5 || !moved(&air) || !moved(&block) {
        return None;
    }
    let (k_air, r2_air, u_air) = rate_fit(&air)?;
    let (k_block, r2_block, u_block) = rate_fit(&block)?;
    let good = |k: f64, r2: f64| k.is_finite() && k > 0.0 && r2 >= MIN_R2;
    (good(k_air, r2_air) && good(k_block, r2_block)).then(|| Fit {
        model: Model {
            tau_air_s: 1.0 / k_air,
            tau_block_s: 1.0 / k_block,
        },
        relative_u: u_air.max(u_block),
    })
}

impl Model {
    /// The air and the block `t_s` after `(air_c, block_c)` with `command_c` held: the exact
    /// solution of the two lags.
    pub fn respond(&self, (air_c, block_c): (f64, f64), command_c: f64, t_s: f64) -> (f64, f64) {
        let (ta, tb) = (self.tau_air_s, self.tau_block_s);
        let x0 = air_c - command_c;
        let y0 = block_c - command_c;
        let ea = (-t_s / ta).exp();
        let eb = (-t_s / tb).exp();
        let y = if ((ta - tb) / tb).abs() < 1e-6 {
            // Equal lags: the limit of the general form.
            y0 * eb + x0 * (t_s / tb) * eb
        } else {
            let k = x0 * ta / (ta - tb);
            (y0 - k) * eb + k * ea
        };
        (command_c + x0 * ea, command_c + y)
    }

    /// The model's block under `plan` from `now`, then the target held: the furthest it gets
    /// beyond `target_c` in the direction of the step (`sign`), C (negative: it never reaches
    /// the target within the horizon).
    fn excursion(&self, now: (f64, f64), plan: &Plan, target_c: f64, sign: f64) -> f64 {
        let dt = self.tau_air_s.min(self.tau_block_s) / 100.0;
        let horizon = plan.length_s() + 10.0 * (self.tau_air_s + self.tau_block_s);
        let mut state = now;
        let mut furthest = f64::NEG_INFINITY;
        let mut t = 0.0;
        while t < horizon {
            state = self.respond(state, plan.command_at(t, target_c), dt);
            furthest = furthest.max(sign * (state.1 - target_c));
            t += dt;
        }
        furthest
    }
}

/// The overdrive for a soak at `target_c` from `now` (air, block), within `limits`; None when
/// there is nothing to gain (a step within a few bands, no room beyond the target).
pub fn plan(
    model: Model,
    now: (f64, f64),
    target_c: f64,
    limits: Limits,
    band_c: f64,
) -> Option<Plan> {
    let step = target_c - now.1;
    if step.abs() <= 4.0 * band_c || !(limits.min_c..=limits.max_c).contains(&target_c) {
        return None;
    }
    let sign = step.signum();
    let clamp = |c: f64| c.clamp(limits.min_c, limits.max_c);
    let command_c = clamp(target_c + sign * limits.max_overshoot_c);
    if (command_c - target_c).abs() < band_c {
        return None;
    }
    let brake_c = clamp(target_c - sign * limits.max_overshoot_c);
    let braked = if (brake_c - target_c).abs() >= band_c {
        braked_plan(model, now, target_c, command_c, brake_c)
    } else {
        None
    };
    let chosen = braked.or_else(|| held_plan(model, now, target_c, command_c, band_c))?;
    // Whatever the solution, the model's block stays within half a band beyond the target.
    (model.excursion(now, &chosen, target_c, sign) <= 0.5 * band_c + 1e-9).then_some(chosen)
}

/// The two-switch plan: drive for `hold_s` so that braking until the air reaches the target
/// brings the block there at the same moment (bisection on the hold; see the module docs).
fn braked_plan(
    model: Model,
    now: (f64, f64),
    target_c: f64,
    command_c: f64,
    brake_c: f64,
) -> Option<Plan> {
    let sign = (command_c - target_c).signum();
    // The block's lead over the target when the braked air reaches it, after `hold` of drive.
    let arrival = |hold: f64| -> (f64, f64) {
        let (air, block) = model.respond(now, command_c, hold);
        if sign * (air - target_c) <= 0.0 {
            return (sign * (block - target_c), 0.0);
        }
        let brake_s = model.tau_air_s * ((air - brake_c) / (target_c - brake_c)).ln();
        let (_, block) = model.respond((air, block), brake_c, brake_s);
        (sign * (block - target_c), brake_s)
    };
    if arrival(0.0).0 >= 0.0 {
        return None;
    }
    let hold_s = longest_hold(model, |hold| arrival(hold).0 >= 0.0)?;
    let (_, brake_s) = arrival(hold_s);
    Some(Plan {
        command_c,
        hold_s,
        brake_c,
        brake_s,
    })
}

/// The longest hold that is not `too_long`, seconds: doubling from `tau_air + tau_block`
/// until one is, then bisection; None when none is within a thousand of those (a model with
/// no effect) or only no hold at all is short enough.
fn longest_hold(model: Model, too_long: impl Fn(f64) -> bool) -> Option<f64> {
    let scale = model.tau_air_s + model.tau_block_s;
    let mut hi = scale;
    while !too_long(hi) {
        hi *= 2.0;
        if hi > 1e3 * scale {
            return None;
        }
    }
    let mut lo = 0.0;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if too_long(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (lo > 0.0).then_some(lo)
}

/// The drive alone: the longest hold that keeps the model's block within half a band beyond
/// the target once the target is commanded (bisection).
fn held_plan(
    model: Model,
    now: (f64, f64),
    target_c: f64,
    command_c: f64,
    band_c: f64,
) -> Option<Plan> {
    let sign = (command_c - target_c).signum();
    let held = |hold_s: f64| Plan {
        command_c,
        hold_s,
        brake_c: target_c,
        brake_s: 0.0,
    };
    let allowed = 0.5 * band_c;
    let hold_s = longest_hold(model, |hold| {
        model.excursion(now, &held(hold), target_c, sign) > allowed
    })?;
    Some(held(hold_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A history of the model's own step response, polled every `dt_s`, quantised to 0.1 C.
    fn history(model: Model, from_c: f64, to_c: f64, dt_s: f64, n: usize) -> Vec<Sample> {
        let mut state = (from_c, from_c);
        let q = |x: f64| (x * 10.0).round() / 10.0;
        (0..n)
            .map(|i| {
                let s = Sample {
                    t_s: i as f64 * dt_s,
                    air_c: q(state.0),
                    block_c: q(state.1),
                    commanded_c: to_c,
                };
                state = model.respond(state, to_c, dt_s);
                s
            })
            .collect()
    }

    /// Seconds until `model`'s block is within `band_c` of `target_c` to stay, under `plan`
    /// from `now` (a plain soak: `plan` None), looking at most `horizon_s` ahead.
    fn time_to_band_s(
        model: &Model,
        now: (f64, f64),
        plan: Option<&Plan>,
        target_c: f64,
        band_c: f64,
        horizon_s: f64,
    ) -> f64 {
        let plain = Plan {
            command_c: target_c,
            hold_s: 0.0,
            brake_c: target_c,
            brake_s: 0.0,
        };
        let plan = plan.unwrap_or(&plain);
        let dt = model.tau_air_s.min(model.tau_block_s) / 50.0;
        let (mut state, mut t, mut entered) = (now, 0.0, 0.0);
        while t < horizon_s {
            if (state.1 - target_c).abs() > band_c || t < plan.length_s() {
                entered = t + dt;
            } else if t - entered > 5.0 * (model.tau_air_s + model.tau_block_s) {
                break;
            }
            state = model.respond(state, plan.command_at(t, target_c), dt);
            t += dt;
        }
        entered
    }

    const MODEL: Model = Model {
        tau_air_s: 100.0,
        tau_block_s: 300.0,
    };

    const LIMITS: Limits = Limits {
        max_overshoot_c: 10.0,
        min_c: -40.0,
        max_c: 50.0,
    };

    /// Seconds until the block, stepped by `dt` through the true lags (not the closed form),
    /// is within `band` of `target` to stay, under `plan`.
    fn settled_s(model: Model, from: f64, target: f64, plan: Option<Plan>, band: f64) -> f64 {
        let dt = 0.05;
        let (mut a, mut b, mut t, mut entered) = (from, from, 0.0, 0.0);
        while t < 20.0 * (model.tau_air_s + model.tau_block_s) {
            let c = plan.map_or(target, |p| p.command_at(t, target));
            let a_next = a + dt * (c - a) / model.tau_air_s;
            b += dt * (0.5 * (a + a_next) - b) / model.tau_block_s;
            a = a_next;
            t += dt;
            if (b - target).abs() > band {
                entered = t;
            }
        }
        entered
    }

    #[test]
    fn the_closed_form_follows_the_two_lags() {
        let (mut a, mut b) = (20.0_f64, 25.0_f64);
        let dt = 0.01;
        for _ in 0..50_000 {
            let a_next = a + dt * (45.0 - a) / 100.0;
            b += dt * (0.5 * (a + a_next) - b) / 300.0;
            a = a_next;
        }
        let (air, block) = MODEL.respond((20.0, 25.0), 45.0, 500.0);
        assert!(
            (air - a).abs() < 1e-3 && (block - b).abs() < 1e-3,
            "{air} {block} {a} {b}"
        );
        // Equal lags take the limit.
        let equal = Model {
            tau_air_s: 200.0,
            tau_block_s: 200.0,
        };
        let near = Model {
            tau_air_s: 200.0,
            tau_block_s: 200.01,
        };
        let (_, y) = equal.respond((0.0, 0.0), 10.0, 300.0);
        let (_, y_near) = near.respond((0.0, 0.0), 10.0, 300.0);
        assert!((y - y_near).abs() < 1e-3, "{y} {y_near}");
    }

    #[test]
    fn the_time_constants_are_learned_from_a_quantised_step() {
        let fitted = fit(&history(MODEL, 20.0, 45.0, 10.0, 200)).expect("a good fit");
        assert!(
            (fitted.model.tau_air_s / 100.0 - 1.0).abs() < 0.1,
            "{fitted:?}"
        );
        assert!(
            (fitted.model.tau_block_s / 300.0 - 1.0).abs() < 0.1,
            "{fitted:?}"
        );
        assert!(fitted.relative_u < 0.05, "{fitted:?}");
        // No step, no model.
        assert!(fit(&history(MODEL, 20.0, 20.0, 10.0, 200)).is_none());
    }

    #[test]
    fn the_first_minutes_of_a_step_say_how_well_they_know_the_model() {
        // The slow chamber (air 600 s, block 1800 s) polled every 20 s after a 20 C step:
        // the stated uncertainty shrinks as the step goes on, and once it is below 5 % the
        // time constants are within 10 % of the truth.
        let truth = Model {
            tau_air_s: 600.0,
            tau_block_s: 1800.0,
        };
        let full = history(truth, 20.0, 0.0, 20.0, 300);
        let mut first_good = None;
        let mut last_u = f64::INFINITY;
        for n in (10..=300).step_by(10) {
            let Some(f) = fit(&full[..n]) else { continue };
            if f.relative_u < 0.05 {
                first_good.get_or_insert(n);
                assert!(
                    (f.model.tau_air_s / 600.0 - 1.0).abs() < 0.1
                        && (f.model.tau_block_s / 1800.0 - 1.0).abs() < 0.1,
                    "{n} polls: {f:?}"
                );
            }
            if n >= 100 {
                assert!(f.relative_u < last_u * 1.5, "{n} polls: {f:?}");
            }
            last_u = f.relative_u;
        }
        // Learned well before the block is near the band (a plain soak takes ~510 polls).
        let n = first_good.expect("a good fit within the step");
        assert!(n <= 120, "first good fit after {n} polls");
    }

    #[test]
    fn a_history_the_model_does_not_fit_is_refused() {
        // A rate-limited chamber: the air ramps at a constant 0.05 C/s whatever the drive.
        let h: Vec<Sample> = (0..200)
            .map(|i| {
                let t = f64::from(i) * 10.0;
                let air = (20.0 + 0.05 * t).min(45.0);
                Sample {
                    t_s: t,
                    air_c: air,
                    block_c: 20.0 + (air - 20.0) * 0.3,
                    commanded_c: 45.0,
                }
            })
            .collect();
        assert!(fit(&h).is_none());
    }

    #[test]
    fn the_braked_plan_brings_air_and_block_to_the_target_together() {
        let p = plan(MODEL, (20.0, 20.0), 45.0, LIMITS, 0.1).expect("a plan");
        // 55 C would be 10 beyond; the block limit is 50. The brake is 10 short: 35 C.
        assert_eq!((p.command_c, p.brake_c), (50.0, 35.0));
        assert!(p.hold_s > 0.0 && p.brake_s > 0.0, "{p:?}");
        let (air, block) =
            MODEL.respond(MODEL.respond((20.0, 20.0), 50.0, p.hold_s), 35.0, p.brake_s);
        assert!(
            (air - 45.0).abs() < 1e-6 && (block - 45.0).abs() < 1e-6,
            "{air} {block}"
        );
        // Within half a band beyond the target, and in the band much sooner than plain.
        assert!(MODEL.excursion((20.0, 20.0), &p, 45.0, 1.0) <= 0.05 + 1e-9);
        let faster = settled_s(MODEL, 20.0, 45.0, Some(p), 0.1);
        let slower = settled_s(MODEL, 20.0, 45.0, None, 0.1);
        assert!(faster < 0.5 * slower, "{faster} s vs {slower} s");
        // The model's own prediction of both agrees with the stepped lags.
        let predicted = time_to_band_s(&MODEL, (20.0, 20.0), Some(&p), 45.0, 0.1, 1e5);
        assert!(
            (predicted / faster - 1.0).abs() < 0.05,
            "{predicted} vs {faster}"
        );
        let predicted_plain = time_to_band_s(&MODEL, (20.0, 20.0), None, 45.0, 0.1, 1e5);
        assert!(
            (predicted_plain / slower - 1.0).abs() < 0.05,
            "{predicted_plain} vs {slower}"
        );
        // Downwards, the lower limit and a brake above the target.
        let down = plan(MODEL, (20.0, 20.0), -35.0, LIMITS, 0.1).expect("a plan");
        assert_eq!((down.command_c, down.brake_c), (-40.0, -25.0));
    }

    #[test]
    fn a_plan_from_the_middle_of_a_soak_starts_where_the_chamber_is() {
        // Learned after the air has nearly arrived and the block is half-way.
        let now = MODEL.respond((20.0, 20.0), 45.0, 300.0);
        let p = plan(MODEL, now, 45.0, LIMITS, 0.1).expect("a plan");
        let (air, block) = MODEL.respond(
            MODEL.respond(now, p.command_c, p.hold_s),
            p.brake_c,
            p.brake_s,
        );
        assert!(
            (air - 45.0).abs() < 1e-6 && (block - 45.0).abs() < 1e-6,
            "{air} {block}"
        );
        let rest = time_to_band_s(&MODEL, now, Some(&p), 45.0, 0.1, 1e5);
        let plain_rest = time_to_band_s(&MODEL, now, None, 45.0, 0.1, 1e5);
        assert!(rest < 0.7 * plain_rest, "{rest} s vs {plain_rest} s");
    }

    #[test]
    fn without_room_to_brake_the_drive_alone_is_held() {
        // The block may not be commanded below 48.95 C: no room to brake a step up to 49.
        let no_brake = Limits {
            min_c: 48.95,
            ..LIMITS
        };
        let p = plan(MODEL, (45.0, 45.0), 49.0, no_brake, 0.1).expect("a plan");
        assert_eq!((p.command_c, p.brake_s), (50.0, 0.0));
        assert!(p.hold_s > 0.0);
        assert!(MODEL.excursion((45.0, 45.0), &p, 49.0, 1.0) <= 0.05 + 1e-9);
        // No room beyond the target, or a small step: no plan.
        let tight = Limits {
            max_c: 45.0,
            ..LIMITS
        };
        assert!(plan(MODEL, (20.0, 20.0), 45.0, tight, 0.1).is_none());
        assert!(plan(MODEL, (44.8, 44.8), 45.0, LIMITS, 0.1).is_none());
    }

    #[test]
    fn a_plan_never_commands_beyond_its_limits() {
        let limits = Limits {
            max_overshoot_c: 3.0,
            min_c: -5.0,
            max_c: 42.0,
        };
        for &(from, target) in &[
            (20.0, 40.0),
            (20.0, -4.0),
            (40.0, 0.0),
            (0.0, 41.5),
            (30.0, 31.0),
        ] {
            for tau_air_s in [50.0, 300.0, 900.0] {
                let model = Model {
                    tau_air_s,
                    tau_block_s: 600.0,
                };
                if let Some(p) = plan(model, (from, from), target, limits, 0.1) {
                    for c in [p.command_c, p.brake_c] {
                        assert!(
                            (limits.min_c..=limits.max_c).contains(&c)
                                && (c - target).abs() <= limits.max_overshoot_c + 1e-12,
                            "{from} -> {target}: {p:?}"
                        );
                    }
                }
            }
        }
    }
}
