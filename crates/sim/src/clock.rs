//! Simulated time: one scale factor between simulated and wall-clock durations, the elapsed
//! simulated time (for drift and motion), and sleeps that a shutdown interrupts.
//!
//! `time_scale` is wall seconds per simulated second: every physical duration (integration,
//! motion, homing, operator delay) of `d` simulated seconds takes `d * time_scale` wall seconds,
//! and `t` wall seconds after the start the simulated clock reads `t / time_scale`.

use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// The simulated clock of one bench.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    start: Instant,
    /// The wall clock's UNIX time at the start, seconds.
    start_unix_s: f64,
    time_scale: f64,
}

/// The longest wall-clock sleep a single call makes (a guard against absurd durations).
const MAX_WALL_SLEEP_S: f64 = 86_400.0;

impl SimClock {
    /// A clock starting now; `time_scale` must be positive and finite (the caller validates).
    pub fn new(time_scale: f64) -> Self {
        SimClock {
            start: Instant::now(),
            start_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64()),
            time_scale,
        }
    }

    /// Wall seconds per simulated second.
    pub fn time_scale(&self) -> f64 {
        self.time_scale
    }

    /// Simulated seconds since the bench started.
    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64() / self.time_scale
    }

    /// The bench's calendar at simulated time `sim_s`, UTC: the wall clock at the start plus
    /// the simulated time since, as the 34970A's absolute time stamp writes it
    /// (`2026,12,17,08,15,30.017`).
    pub fn calendar_time(&self, sim_s: f64) -> String {
        let nanos = ((self.start_unix_s + sim_s.max(0.0)) * 1e9) as i128;
        match time::OffsetDateTime::from_unix_timestamp_nanos(nanos) {
            Ok(t) => format!(
                "{:04},{:02},{:02},{:02},{:02},{:06.3}",
                t.year(),
                u8::from(t.month()),
                t.day(),
                t.hour(),
                t.minute(),
                f64::from(t.second()) + f64::from(t.millisecond()) / 1e3
            ),
            Err(_) => "1970,01,01,00,00,00.000".to_string(),
        }
    }

    /// The wall-clock duration of `sim_s` simulated seconds (zero for negative or NaN input).
    pub fn wall_duration(&self, sim_s: f64) -> Duration {
        wall_from_secs(sim_s * self.time_scale)
    }
}

/// A non-negative, finite, bounded [`Duration`] from seconds (never panics).
pub fn wall_from_secs(wall_s: f64) -> Duration {
    if wall_s.is_nan() || wall_s <= 0.0 {
        Duration::ZERO
    } else {
        Duration::from_secs_f64(wall_s.min(MAX_WALL_SLEEP_S))
    }
}

/// A shutdown signal shared by the bench's threads; sleeping on it wakes up early on stop.
#[derive(Debug, Default)]
pub(crate) struct Shutdown {
    stopped: Mutex<bool>,
    wake: Condvar,
}

impl Shutdown {
    /// Signals every thread to stop and wakes the sleepers.
    pub(crate) fn stop(&self) {
        *crate::sync::lock(&self.stopped) = true;
        self.wake.notify_all();
    }

    /// True once [`Shutdown::stop`] was called.
    pub(crate) fn is_stopped(&self) -> bool {
        *crate::sync::lock(&self.stopped)
    }

    /// Sleeps `wall` unless stopped first; returns false when the sleep was cut short by a stop.
    pub(crate) fn sleep(&self, wall: Duration) -> bool {
        let deadline = Instant::now() + wall;
        let mut stopped = crate::sync::lock(&self.stopped);
        loop {
            if *stopped {
                return false;
            }
            let now = Instant::now();
            if now >= deadline {
                return true;
            }
            stopped = match self.wake.wait_timeout(stopped, deadline - now) {
                Ok((guard, _)) => guard,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn scale_converts_both_ways() {
        let clock = SimClock::new(0.001);
        assert_eq!(clock.wall_duration(2.0), Duration::from_millis(2));
        assert_eq!(clock.wall_duration(-1.0), Duration::ZERO);
        assert_eq!(clock.wall_duration(f64::NAN), Duration::ZERO);
        std::thread::sleep(Duration::from_millis(5));
        assert!(clock.now_s() >= 5.0);
    }

    #[test]
    fn stop_interrupts_a_sleep() {
        let shutdown = Arc::new(Shutdown::default());
        let other = Arc::clone(&shutdown);
        let t = std::thread::spawn(move || other.sleep(Duration::from_secs(30)));
        std::thread::sleep(Duration::from_millis(20));
        let started = Instant::now();
        shutdown.stop();
        assert!(!t.join().unwrap());
        assert!(started.elapsed() < Duration::from_secs(5));
        assert!(!shutdown.sleep(Duration::from_secs(5)));
    }
}
