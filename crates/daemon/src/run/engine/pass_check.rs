//! After the last stop of a pass: the pass's stops judged against each other
//! ([`trical_solver::pass_check`]), so that a stop out of family (a bumped fixture, a
//! mis-seated block) is named in a warning while the block is still mounted, not found in the
//! residuals after the solve. The check reads the pass back from the journal (what the solve
//! will use) and changes nothing that is measured.

use trical_proto::v1 as pb;
use trical_solver::pass_check::{out_of_family, OutOfFamily, PassStop};
use trical_solver::Reading;

use super::session::Engine;

impl Engine {
    /// When the stop at `index` (just recorded) ends its pass, checks the pass and warns of a
    /// stop out of family. Off with `[plan] pass_check_z = 0`, for check runs, and in a
    /// temperature run (its block drifts within a pass, by design of the rate soak, and the
    /// drift is not a harmonic of the angle: the check would name sound stops).
    pub(super) fn check_pass(&mut self, index: usize) {
        let threshold = self.settings.pass_check_z;
        if threshold <= 0.0 || self.check.is_some() || self.set_points_c[index].is_some() {
            return;
        }
        let Some(range) = self.pass_of(index) else {
            return;
        };
        let readings = match self.run.with_journal(|j| j.readings()) {
            Ok(recovered) => recovered.items,
            Err(e) => {
                tracing::warn!(run = %self.run.id, error = %e, "the pass check cannot read the readings");
                return;
            }
        };
        let Some(pass) = readings.get(range) else {
            return;
        };
        let stops: Option<Vec<PassStop>> = pass.iter().map(pass_stop).collect();
        let Some(found) = stops.and_then(|stops| out_of_family(&stops, threshold)) else {
            return;
        };
        self.run.emit(pb::run_event::Kind::Warning(warning_text(
            &pass[found.index],
            &found,
            threshold,
        )));
    }

    /// The plan indices of the pass whose last stop is `index`; none when `index` is not the
    /// last stop of its pass (the pass is a contiguous run of one mounting, pass number and
    /// set point).
    fn pass_of(&self, index: usize) -> Option<std::ops::Range<usize>> {
        let stops = &self.plan.stops;
        let same = |i: usize| {
            stops[i].mounting == stops[index].mounting
                && stops[i].pass == stops[index].pass
                && self.set_points_c[i] == self.set_points_c[index]
        };
        if index + 1 < stops.len() && same(index + 1) {
            return None;
        }
        let mut start = index;
        while start > 0 && same(start - 1) {
            start -= 1;
        }
        Some(start..index + 1)
    }
}

/// A recorded stop as the check needs it; none without a standard deviation.
fn pass_stop(r: &Reading) -> Option<PassStop> {
    let std_v = r.std_v?;
    let n = f64::from(r.n_samples.max(1));
    Some(PassStop {
        phi_deg: r.phi_read_deg.unwrap_or(r.phi_set_deg),
        u_v: r.u_v,
        se_v: std_v.map(|s| s / n.sqrt()),
    })
}

/// "M1 pass 2 pos 5 (phi 180 deg): channel y is 62.3 of its standard errors (1.98e-5 V) off
/// its pass's fit (threshold 10) ...".
fn warning_text(r: &Reading, found: &OutOfFamily, threshold: f64) -> String {
    format!(
        "{} pass {} pos {} (phi {} deg): channel {} is {:.1} of its standard errors ({:.2e} V) \
         off its pass's fit (the pass check's threshold is {threshold}): a bumped fixture or a \
         mis-seated block? Check the mounting while the block is on the head; the run goes on",
        r.mounting,
        r.pass,
        r.position,
        r.phi_set_deg,
        ["x", "y", "z"][found.channel],
        found.z.abs(),
        found.residual_v
    )
}
