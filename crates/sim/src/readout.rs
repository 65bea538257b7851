//! The Heidenhain encoder readouts, from their manuals (the drivers in `trical-instruments`
//! are the other, independent reading; the byte fixtures in `tests/fixtures/instruments/`
//! join the two). On the single byte STX (0x02, Ctrl-B) the readout sends one line; every
//! other byte is ignored.
//!
//! - **ND 28x** (ND 281 B operating instructions, "Measured value output", data format): the
//!   sign, the value with its decimal point in 10 characters (leading zeros sent as blanks), a
//!   blank, the unit (a blank for mm and degrees; `?` while the encoder reports a fault), the
//!   sorting status and the measurement series (each a blank unless configured), CR LF:
//!   `+   45.0001    \r\n`, with sorting `=` and series `A`: `+   45.0001  =A\r\n`.
//! - **ND 1100** (ND 1100 operating instructions, "Print formats", angle format DMS, the
//!   factory default): the axis label in 2 characters (to be ignored by a reader; blanks when
//!   labels are suppressed), a blank, the sign position (a blank for positive), degrees in 3
//!   characters (leading digits as blanks), `.`, minutes, `.`, seconds, 5 trailing blanks and
//!   the terminator, CR by factory default or CR LF: `A    45.00.01     \r`. The manual gives no
//!   fault output; while the encoder reports a fault this emulator sends dashes where the
//!   digits belong (`A    ---.--.--     \r`), which carries no value.
//!
//! Angles are the encoder's reading in [0, 360), quantised to the configured encoder resolution
//! before display; a value that rounds to 360 is shown as 0.

use std::sync::Arc;

use crate::pty::{Emulator, ReplySink};
use crate::world::Shared;

/// The byte that asks the readout for a frame.
pub const STX: u8 = 0x02;

/// How the readout shows the angle and what it sends around it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Display {
    /// ND 28x: decimal degrees with this many decimals, and the sorting and series characters.
    Nd28x {
        /// Decimal places.
        decimals: u8,
        /// The sorting-status character (`' '` when sorting is off).
        sorting: char,
        /// The measurement-series character (`' '` without a series).
        series: char,
    },
    /// ND 1100: degrees, minutes, whole seconds, with its label and terminator.
    Nd1100 {
        /// The axis label (at most 2 characters; empty when suppressed).
        label: String,
        /// CR LF instead of CR.
        crlf: bool,
    },
}

impl Display {
    /// The ND 28x with 4 decimals and no status characters.
    #[cfg(test)]
    pub(crate) fn nd28x() -> Display {
        Display::Nd28x {
            decimals: 4,
            sorting: ' ',
            series: ' ',
        }
    }

    /// The ND 1100 as it leaves the factory, labelled `A`.
    #[cfg(test)]
    pub(crate) fn nd1100() -> Display {
        Display::Nd1100 {
            label: "A".to_string(),
            crlf: false,
        }
    }
}

/// Formats one frame for `angle_deg` (any finite value; normalised to [0, 360)).
pub(crate) fn frame(angle_deg: f64, display: &Display, fault: bool) -> String {
    let angle = trical_solver::units::normalize_deg(if angle_deg.is_finite() {
        angle_deg
    } else {
        0.0
    });
    match display {
        Display::Nd28x {
            decimals,
            sorting,
            series,
        } => {
            let decimals = usize::from((*decimals).clamp(1, 6));
            let mut value = format!("{angle:.decimals$}");
            if value.parse::<f64>().is_ok_and(|v| v >= 360.0) {
                value = format!("{:.decimals$}", 0.0);
            }
            let unit = if fault { '?' } else { ' ' };
            format!("+{value:>10} {unit}{sorting}{series}\r\n")
        }
        Display::Nd1100 { label, crlf } => {
            let mut total_arcsec = (angle * 3600.0).round() as u64;
            if total_arcsec >= 360 * 3600 {
                total_arcsec = 0;
            }
            let value = if fault {
                "---.--.--".to_string()
            } else {
                format!(
                    "{:>3}.{:02}.{:02}",
                    total_arcsec / 3600,
                    (total_arcsec % 3600) / 60,
                    total_arcsec % 60
                )
            };
            let end = if *crlf { "\r\n" } else { "\r" };
            format!("{label:<2}  {value}     {end}")
        }
    }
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
            out.send(frame(angle_deg, &self.display, fault).as_bytes());
        }
    }

    fn reset_input(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nd28x_frames() {
        let d = Display::nd28x();
        assert_eq!(frame(45.0001, &d, false), "+   45.0001    \r\n");
        assert_eq!(frame(0.0, &d, false), "+    0.0000    \r\n");
        assert_eq!(frame(359.99999, &d, false), "+    0.0000    \r\n");
        assert_eq!(frame(359.9999, &d, true), "+  359.9999 ?  \r\n");
        assert_eq!(frame(-90.0, &d, false), "+  270.0000    \r\n");
        assert_eq!(frame(f64::NAN, &d, false), "+    0.0000    \r\n");
        let six = Display::Nd28x {
            decimals: 6,
            sorting: '=',
            series: 'A',
        };
        assert_eq!(frame(12.5, &six, false), "+ 12.500000  =A\r\n");
        assert_eq!(frame(45.0, &d, false).len(), 17);
    }

    #[test]
    fn nd1100_frames() {
        let d = Display::nd1100();
        assert_eq!(
            frame(45.0 + 1.0 / 3600.0, &d, false),
            "A    45.00.01     \r"
        );
        assert_eq!(
            frame(359.0 + 59.0 / 60.0 + 59.6 / 3600.0, &d, false),
            "A     0.00.00     \r"
        );
        assert_eq!(frame(123.5, &d, true), "A   ---.--.--     \r");
        let crlf_unlabelled = Display::Nd1100 {
            label: String::new(),
            crlf: true,
        };
        assert_eq!(
            frame(123.5, &crlf_unlabelled, false),
            "    123.30.00     \r\n"
        );
    }
}
