//! The live view of a run: a progress bar on a terminal, plain log lines without one (overnight
//! scripts, CI), or one JSON object per event for programs.
//!
//! The view only displays; [`crate::watch`] decides what to do about prompts.

use std::io::{IsTerminal, Write};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use trical_proto::v1 as pb;

use crate::names::state_name;

/// How the live view is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewMode {
    /// A progress bar on stderr (a terminal).
    Bar,
    /// One line per notable event on stdout.
    Plain,
    /// One JSON object per event on stdout.
    Json,
    /// Nothing (the caller prints its own summary).
    Quiet,
}

impl ViewMode {
    /// The bar on a terminal, plain lines otherwise; JSON when asked.
    pub fn choose(json: bool, plain: bool) -> ViewMode {
        if json {
            ViewMode::Json
        } else if plain || !std::io::stderr().is_terminal() {
            ViewMode::Plain
        } else {
            ViewMode::Bar
        }
    }
}

/// What the view knows of the run and the bench.
#[derive(Debug, Default, Clone)]
struct Status {
    stops_done: u64,
    stops_total: u64,
    current: Option<pb::StopRef>,
    angle_deg: Option<f64>,
    last_u_v: Vec<f64>,
    /// The chamber's air and (with a sensor) the block's temperature, C.
    temperatures_c: Option<(f64, Option<f64>)>,
    /// The daemon's estimate of the time left, seconds (0: none yet).
    eta_s: f64,
}

/// The live display of one run.
pub struct LiveView {
    mode: ViewMode,
    bar: Option<ProgressBar>,
    status: Status,
    /// Wall seconds per bench second (BenchInfo.time_scale): durations are shown in the bench's
    /// own seconds.
    time_scale: f64,
}

impl LiveView {
    /// A view of `run` (its progress so far) drawn in `mode`, its durations in the bench's own
    /// seconds (`time_scale`: BenchInfo's wall seconds per bench second; 0 or 1 for a real
    /// bench).
    pub fn new(mode: ViewMode, run: &pb::Run, time_scale: f64) -> LiveView {
        let time_scale = if time_scale.is_finite() && time_scale > 0.0 {
            time_scale
        } else {
            1.0
        };
        let status = Status {
            stops_done: u64::from(run.stops_done),
            stops_total: u64::from(run.stops_total),
            current: run.current.clone(),
            eta_s: run.eta_s,
            ..Status::default()
        };
        let bar = (mode == ViewMode::Bar).then(|| {
            let bar = ProgressBar::with_draw_target(
                Some(status.stops_total),
                ProgressDrawTarget::stderr_with_hz(8),
            );
            bar.set_style(
                ProgressStyle::with_template(
                    "{spinner} {prefix:.bold} [{bar:28}] {pos}/{len} stops  {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            bar.set_prefix(format!("{} {}", run.unit_serial, run.id));
            bar.set_position(status.stops_done);
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        });
        let view = LiveView {
            mode,
            bar,
            status,
            time_scale,
        };
        if mode == ViewMode::Plain {
            view.line(&format!(
                "watching run {} of unit {}: {} of {} stops done, {}",
                run.id,
                run.unit_serial,
                run.stops_done,
                run.stops_total,
                state_name(run.state)
            ));
            if time_scale != 1.0 {
                view.line(&format!(
                    "simulated bench: durations in simulated seconds (time scale {time_scale})"
                ));
            }
        }
        view
    }

    /// Shows an event of the run.
    pub fn event(&mut self, event: &pb::RunEvent) {
        use pb::run_event::Kind;
        if self.mode == ViewMode::Json {
            print_api_json(event);
        }
        let Some(kind) = &event.kind else { return };
        match kind {
            Kind::StopStarted(stop) => {
                self.status.current = Some(stop.clone());
                self.refresh();
            }
            Kind::StopRecorded(recorded) => {
                self.status.stops_done += 1;
                self.status.last_u_v = recorded.u_v.clone();
                self.status.eta_s = recorded.run_eta_s;
                if let Some(bar) = &self.bar {
                    bar.set_position(self.status.stops_done);
                }
                // The bar shows the progress itself; only plain lines list each stop.
                if let (Some(stop), ViewMode::Plain) = (&recorded.stop, self.mode) {
                    let settling = recorded
                        .settling
                        .as_ref()
                        .map(|s| format!("; {}", settling_text(s, self.time_scale)))
                        .unwrap_or_default();
                    self.line(&format!(
                        "recorded {} ({}/{}): phi {:.4} deg, U = {} V{settling}; ETA {}",
                        stop_text(stop),
                        self.status.stops_done,
                        self.status.stops_total,
                        recorded.phi_read_deg,
                        volts_text(&recorded.u_v),
                        duration_text(recorded.run_eta_s / self.time_scale)
                    ));
                }
                self.refresh();
            }
            // Running and awaiting the operator alternate at every turn of a manual head: the
            // prompt says enough.
            Kind::StateChanged(state)
                if !matches!(
                    pb::RunState::try_from(*state),
                    Ok(pb::RunState::Running | pb::RunState::AwaitingOperator)
                ) =>
            {
                self.note(&format!("run is {}", state_name(*state)))
            }
            Kind::StateChanged(_) => {}
            // On the bar, a turn of the head shows as the stop it leads to.
            Kind::Prompt(prompt) if self.bar.is_some() && prompt.kind == "turn" => {}
            Kind::Prompt(prompt) => self.note(&format!("operator: {}", prompt.text)),
            Kind::PromptAnswered(_) => {}
            Kind::Fault(fault) => self.important(&format!("fault: {fault}")),
            Kind::Recovered(what) => self.note(&format!("recovered: {what}")),
            Kind::ResultReady(solver) => self.note(&format!("result ready ({solver})")),
            Kind::Soak(text) => self.important(&format!("chamber: {text}")),
            Kind::Approved(text) => self.note(&format!("certificate approved: {text}")),
            Kind::Warning(text) => self.important(&format!("warning: {text}")),
            // Live only, and `trical watch` does not ask for it.
            Kind::StopApproach(_) => {}
        }
    }

    /// Shows a live sample of the bench.
    pub fn bench(&mut self, sample: &pb::BenchSample) {
        if sample.angle_deg.is_finite() {
            self.status.angle_deg = Some(sample.angle_deg);
        }
        if sample.u_v.len() == 3 {
            self.status.last_u_v = sample.u_v.clone();
        }
        if sample.temperature_c.is_finite() {
            let block = sample
                .block_temperature_c
                .is_finite()
                .then_some(sample.block_temperature_c);
            self.status.temperatures_c = Some((sample.temperature_c, block));
        }
        self.refresh();
    }

    /// A line the operator must see in every mode but JSON (prompts, instructions).
    pub fn important(&self, text: &str) {
        match (&self.bar, self.mode) {
            (_, ViewMode::Json | ViewMode::Quiet) => {}
            (Some(bar), _) => bar.println(text),
            (None, _) => self.line(text),
        }
    }

    /// Removes the bar.
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }

    fn note(&self, text: &str) {
        if self.mode == ViewMode::Plain {
            self.line(text);
        } else if let Some(bar) = &self.bar {
            bar.println(text);
        }
    }

    fn line(&self, text: &str) {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    }

    fn refresh(&self) {
        let Some(bar) = &self.bar else { return };
        let stop = self
            .status
            .current
            .as_ref()
            .map(stop_text)
            .unwrap_or_else(|| "-".to_string());
        let angle = self
            .status
            .angle_deg
            .map(|a| format!("{a:9.4} deg"))
            .unwrap_or_else(|| "    -    ".to_string());
        let volts = if self.status.last_u_v.is_empty() {
            "-".to_string()
        } else {
            volts_text(&self.status.last_u_v)
        };
        let temperature = match self.status.temperatures_c {
            Some((air, Some(block))) => format!("  chamber {air:.1} C, block {block:.1} C"),
            Some((air, None)) => format!("  chamber {air:.1} C"),
            None => String::new(),
        };
        // The daemon's ETA (it counts the soaks ahead; a rate of stops alone would not).
        let eta = duration_text(self.status.eta_s / self.time_scale);
        bar.set_message(format!(
            "ETA {eta}\n  {stop}  angle {angle}  U {volts} V{temperature}"
        ));
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.finish();
    }
}

/// `M2 pass 1 pos 3 (90 deg)`, with ` at 50 C` in a temperature run.
pub fn stop_text(stop: &pb::StopRef) -> String {
    let at = stop
        .set_point_c
        .map(|t| format!(" at {t} C"))
        .unwrap_or_default();
    format!(
        "{} pass {} pos {} ({} deg){at}",
        stop.mounting, stop.pass, stop.position, stop.phi_deg
    )
}

/// `3 h 25 min`, `12 min`, `40 s`: the daemon's own wording of durations.
pub use tricald::run::eta::duration_text;

/// A stop's adaptive settling in the bench's own seconds (the API's wall seconds over
/// `time_scale`): `settled in 41.5 s`, or `NOT settled in 300 s`.
pub fn settling_text(settling: &pb::StopSettling, time_scale: f64) -> String {
    let verdict = if settling.settled {
        "settled"
    } else {
        "NOT settled"
    };
    format!(
        "{verdict} in {}",
        seconds_text(settling.settle_s / time_scale)
    )
}

/// Seconds to three significant digits (`0.0912 s`, `41.5 s`), whole from 100 s (`182 s`).
pub fn seconds_text(s: f64) -> String {
    if !s.is_finite() || s <= 0.0 {
        return format!("{s} s");
    }
    let decimals = (2.0 - s.log10().floor()).max(0.0) as usize;
    format!("{s:.decimals$} s")
}

/// `+0.071469 +1.239550 +0.411790`.
pub fn volts_text(u_v: &[f64]) -> String {
    u_v.iter()
        .map(|u| format!("{u:+.6}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Prints an API message on its own line in the canonical proto3 JSON mapping (as `grpcurl`
/// prints it: lowerCamelCase names, enums by name, 64-bit integers as strings, defaults left
/// out).
pub fn print_api_json<M: prost::Message + prost::Name>(message: &M) {
    match trical_proto::json::to_json(message) {
        Ok(json) => print_json_line(&json),
        Err(e) => eprintln!("trical: {e}"),
    }
}

/// Prints one JSON object on its own line (the CLI's own documents; API messages go through
/// [`print_api_json`]).
pub fn print_json_line<T: serde::Serialize>(value: &T) {
    let mut out = std::io::stdout().lock();
    if let Ok(text) = serde_json::to_string(value) {
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settle_times_read_to_three_significant_digits() {
        assert_eq!(seconds_text(0.0912), "0.0912 s");
        assert_eq!(seconds_text(41.54), "41.5 s");
        assert_eq!(seconds_text(182.4), "182 s");
        assert_eq!(seconds_text(1500.0), "1500 s");
        let not = pb::StopSettling {
            settle_s: 300.2,
            residual_v: vec![0.0; 3],
            settled: false,
        };
        assert_eq!(settling_text(&not, 1.0), "NOT settled in 300 s");
        // 0.15 wall seconds on a clock 2000 times fast: 300 s of the bench.
        let fast = pb::StopSettling {
            settle_s: 0.15,
            ..not.clone()
        };
        assert_eq!(settling_text(&fast, 0.0005), "NOT settled in 300 s");
    }
}
