//! The Heidenhain encoder readouts: ND 28x (decimal degrees) and ND 1100 (degrees, minutes,
//! seconds). On the single byte STX (0x02) the readout sends one frame; every other byte is
//! ignored.
//!
//! Frame: sign, a 10-character value right-aligned with leading zeros sent as blanks, a blank,
//! the unit character `D` (or `?` while the encoder reports a fault), CR LF:
//! - ND 28x, 4 decimals (0.0001 deg = 0.36"): `+   45.0001 D\r\n`;
//! - ND 1100, `DDD.MM.SS` in the same 10-character field: `+  45.00.01 D\r\n`.
//!
//! Angles are the encoder's reading in [0, 360), quantised to the configured encoder resolution
//! before display; a value that rounds to 360 is shown as 0.

use std::sync::Arc;

use crate::pty::{Emulator, ReplySink};
use crate::world::Shared;

/// The byte that asks the readout for a frame.
pub const STX: u8 = 0x02;

/// How the readout shows the angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Display {
    /// Decimal degrees with this many decimals.
    Decimal(u8),
    /// Degrees, minutes, whole seconds.
    Dms,
}

/// Formats one frame for `angle_deg` (any finite value; normalised to [0, 360)).
pub(crate) fn frame(angle_deg: f64, display: Display, fault: bool) -> String {
    let unit = if fault { '?' } else { 'D' };
    let angle = trical_solver::units::normalize_deg(if angle_deg.is_finite() {
        angle_deg
    } else {
        0.0
    });
    let value = match display {
        Display::Decimal(decimals) => {
            let decimals = usize::from(decimals.clamp(1, 6));
            let text = format!("{angle:.decimals$}");
            if text.parse::<f64>().is_ok_and(|v| v >= 360.0) {
                format!("{:.decimals$}", 0.0)
            } else {
                text
            }
        }
        Display::Dms => {
            let mut total_arcsec = (angle * 3600.0).round() as u64;
            if total_arcsec >= 360 * 3600 {
                total_arcsec = 0;
            }
            format!(
                "{}.{:02}.{:02}",
                total_arcsec / 3600,
                (total_arcsec % 3600) / 60,
                total_arcsec % 60
            )
        }
    };
    format!("+{value:>10} {unit}\r\n")
}

/// The readout emulator.
pub(crate) struct Readout {
    shared: Arc<Shared>,
    display: Display,
}

impl Readout {
    /// A readout showing the bench's encoder.
    pub(crate) fn new(display: Display, shared: Arc<Shared>) -> Self {
        Readout { shared, display }
    }
}

impl Emulator for Readout {
    fn on_bytes(&mut self, bytes: &[u8], out: &mut dyn ReplySink) {
        for _ in bytes.iter().filter(|b| **b == STX) {
            let now = self.shared.now_s();
            let (angle_deg, fault) = self.shared.world().encoder_reading(now);
            out.send(frame(angle_deg, self.display, fault).as_bytes());
        }
    }

    fn reset_input(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_frames() {
        assert_eq!(
            frame(45.0001, Display::Decimal(4), false),
            "+   45.0001 D\r\n"
        );
        assert_eq!(frame(0.0, Display::Decimal(4), false), "+    0.0000 D\r\n");
        assert_eq!(
            frame(359.99999, Display::Decimal(4), false),
            "+    0.0000 D\r\n"
        );
        assert_eq!(
            frame(359.9999, Display::Decimal(4), true),
            "+  359.9999 ?\r\n"
        );
        assert_eq!(
            frame(-90.0, Display::Decimal(4), false),
            "+  270.0000 D\r\n"
        );
        assert_eq!(frame(12.5, Display::Decimal(6), false), "+ 12.500000 D\r\n");
        assert_eq!(
            frame(f64::NAN, Display::Decimal(4), false),
            "+    0.0000 D\r\n"
        );
        assert_eq!(frame(45.0, Display::Decimal(4), false).len(), 15);
    }

    #[test]
    fn dms_frames() {
        assert_eq!(
            frame(45.0 + 1.0 / 3600.0, Display::Dms, false),
            "+  45.00.01 D\r\n"
        );
        assert_eq!(
            frame(359.0 + 59.0 / 60.0 + 59.6 / 3600.0, Display::Dms, false),
            "+   0.00.00 D\r\n"
        );
        assert_eq!(frame(123.5, Display::Dms, true), "+ 123.30.00 ?\r\n");
    }
}
