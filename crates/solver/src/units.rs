//! Angle units and conversions. Every angle in this crate says its unit in its name
//! (`_deg`, `_rad`, `_arcsec`); this module is the one place the factors live.

/// Arc-seconds in one radian.
pub const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// Converts arc-seconds to radians.
pub fn arcsec_to_rad(arcsec: f64) -> f64 {
    arcsec / ARCSEC_PER_RAD
}

/// Converts radians to arc-seconds.
pub fn rad_to_arcsec(rad: f64) -> f64 {
    rad * ARCSEC_PER_RAD
}

/// Normalises an angle in degrees to [0, 360).
pub fn normalize_deg(deg: f64) -> f64 {
    let wrapped = deg.rem_euclid(360.0);
    // rem_euclid can return exactly 360.0 for tiny negative inputs.
    if wrapped >= 360.0 {
        0.0
    } else {
        wrapped
    }
}

/// Standard gravity in m/s^2 (the conventional value, used when a site gives none).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arcsec_round_trip() {
        assert!((rad_to_arcsec(arcsec_to_rad(90.0)) - 90.0).abs() < 1e-12);
        assert!((arcsec_to_rad(3600.0) - 1f64.to_radians() / 1.0).abs() < 1e-15);
    }

    #[test]
    fn normalize_wraps_into_range() {
        assert_eq!(normalize_deg(360.0), 0.0);
        assert_eq!(normalize_deg(-90.0), 270.0);
        assert_eq!(normalize_deg(725.0), 5.0);
        assert!(normalize_deg(-1e-18) < 360.0);
    }
}
