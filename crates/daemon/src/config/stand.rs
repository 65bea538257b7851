//! `[site]` and `[stand]`: local gravity and the rotary stand.

use super::defaults::{G_RANGE_MPS2, STANDARD_GRAVITY_MPS2};
use super::error::ConfigError;
use super::prelude::*;
use super::source::Source;

/// Where the value of local gravity came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "source")]
pub enum GravitySource {
    /// Nothing given: standard gravity.
    Standard,
    /// `g_mps2` given.
    Given,
    /// Somigliana's formula from latitude and height.
    Somigliana {
        /// Geodetic latitude, degrees.
        latitude_deg: f64,
        /// Height above the ellipsoid, metres.
        height_m: f64,
    },
}

/// `[site]`: local gravity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SiteConfig {
    /// Local gravity, m/s^2, in [`G_RANGE_MPS2`].
    pub g_mps2: f64,
    /// How it was obtained.
    pub source: GravitySource,
}

impl Default for SiteConfig {
    fn default() -> Self {
        SiteConfig {
            g_mps2: STANDARD_GRAVITY_MPS2,
            source: GravitySource::Standard,
        }
    }
}

/// How the platform is turned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StandKind {
    /// A manual dividing head: the operator turns it when prompted.
    Manual,
    /// A motorised stage (SMC100) turns it.
    Motorised,
}

impl StandKind {
    /// `manual` or `motorised`.
    pub fn name(self) -> &'static str {
        match self {
            StandKind::Manual => "manual",
            StandKind::Motorised => "motorised",
        }
    }
}

impl fmt::Display for StandKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `[stand]`: the turning platform and when an angle counts as reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StandConfig {
    /// Manual dividing head or motorised stage. Default manual.
    pub kind: StandKind,
    /// The encoder must read within this of the target, arc-seconds. Default 30.
    pub angle_tolerance_arcsec: f64,
    /// The encoder must stay still this long before a stop is measured, seconds. Default 1.
    pub stillness_window_s: f64,
    /// "Still": the encoder's readings within the window span at most this, arc-seconds.
    /// Default 5.
    pub stillness_tolerance_arcsec: f64,
}

impl Default for StandConfig {
    fn default() -> Self {
        StandConfig {
            kind: StandKind::Manual,
            angle_tolerance_arcsec: 30.0,
            stillness_window_s: 1.0,
            stillness_tolerance_arcsec: 5.0,
        }
    }
}

impl StandConfig {
    /// [`StandConfig::angle_tolerance_arcsec`] in degrees.
    pub fn angle_tolerance_deg(&self) -> f64 {
        self.angle_tolerance_arcsec / 3600.0
    }

    /// [`StandConfig::stillness_tolerance_arcsec`] in degrees.
    pub fn stillness_tolerance_deg(&self) -> f64 {
        self.stillness_tolerance_arcsec / 3600.0
    }

    /// [`StandConfig::stillness_window_s`] as a duration (simulated or real seconds: the run
    /// engine's clock).
    pub fn stillness_window(&self) -> Duration {
        Duration::from_secs_f64(self.stillness_window_s)
    }
}

pub(super) fn build_site(src: &Source<'_>, raw: RawSite) -> Result<SiteConfig, ConfigError> {
    let site = match (raw.g_mps2, raw.latitude_deg, raw.height_m) {
        (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
            return Err(src.invalid(
                "site.g_mps2",
                "[site] give either g_mps2 or latitude_deg (+ height_m), not both".into(),
            ))
        }
        (None, None, Some(_)) => {
            return Err(src.invalid("site.height_m", "[site] height_m needs latitude_deg".into()))
        }
        (Some(g), None, None) => SiteConfig {
            g_mps2: g,
            source: GravitySource::Given,
        },
        (None, Some(latitude_deg), height_m) => {
            let height_m = height_m.unwrap_or(0.0);
            if !(latitude_deg.is_finite() && (-90.0..=90.0).contains(&latitude_deg)) {
                return Err(src.invalid(
                    "site.latitude_deg",
                    format!("[site] latitude_deg must be in -90..=90, got {latitude_deg}"),
                ));
            }
            if !(height_m.is_finite() && (-500.0..=10_000.0).contains(&height_m)) {
                return Err(src.invalid(
                    "site.height_m",
                    format!("[site] height_m must be in -500..=10000 metres, got {height_m}"),
                ));
            }
            SiteConfig {
                g_mps2: trical_solver::gravity::somigliana_gravity_mps2(latitude_deg, height_m),
                source: GravitySource::Somigliana {
                    latitude_deg,
                    height_m,
                },
            }
        }
        (None, None, None) => SiteConfig::default(),
    };
    if !(site.g_mps2.is_finite() && G_RANGE_MPS2.contains(&site.g_mps2)) {
        return Err(src.invalid(
            "site.g_mps2",
            format!(
                "[site] g_mps2 must be in {}..={} m/s^2, got {}",
                G_RANGE_MPS2.start(),
                G_RANGE_MPS2.end(),
                site.g_mps2
            ),
        ));
    }
    Ok(site)
}

pub(super) fn check_stand(src: &Source<'_>, stand: &StandConfig) -> Result<(), ConfigError> {
    src.positive(
        "stand",
        "angle_tolerance_arcsec",
        stand.angle_tolerance_arcsec,
    )?;
    src.positive("stand", "stillness_window_s", stand.stillness_window_s)?;
    src.positive(
        "stand",
        "stillness_tolerance_arcsec",
        stand.stillness_tolerance_arcsec,
    )
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSite {
    pub(super) g_mps2: Option<f64>,
    pub(super) latitude_deg: Option<f64>,
    pub(super) height_m: Option<f64>,
}
