//! Local gravity from the command line: `--g` in m/s^2, or `--latitude` and `--height`.

use trical_solver::gravity::somigliana_gravity_mps2;
use trical_solver::units::STANDARD_GRAVITY_MPS2;

use crate::exit::CliError;

/// The site's gravity options.
#[derive(clap::Args, Debug, Clone)]
pub struct SiteArgs {
    /// Local gravity, m/s^2 (default: standard gravity 9.80665).
    #[arg(long, conflicts_with_all = ["latitude", "height"])]
    pub g: Option<f64>,
    /// Geodetic latitude of the site, degrees (with --height: WGS84 normal gravity).
    #[arg(long, requires = "height", allow_hyphen_values = true)]
    pub latitude: Option<f64>,
    /// Height of the site above the ellipsoid, metres.
    #[arg(long, requires = "latitude", allow_hyphen_values = true)]
    pub height: Option<f64>,
}

impl SiteArgs {
    /// Local g in m/s^2, checked for sanity.
    pub fn g_mps2(&self) -> Result<f64, CliError> {
        let g = match (self.g, self.latitude, self.height) {
            (Some(g), _, _) => g,
            (None, Some(lat), Some(h)) => {
                if !(-90.0..=90.0).contains(&lat) {
                    return Err(CliError::Input(format!(
                        "--latitude {lat} is not within -90..90 degrees"
                    )));
                }
                somigliana_gravity_mps2(lat, h)
            }
            _ => STANDARD_GRAVITY_MPS2,
        };
        if !(9.7..=9.9).contains(&g) {
            return Err(CliError::Input(format!(
                "local g of {g} m/s^2 is not plausible on Earth's surface (expected 9.7..9.9)"
            )));
        }
        Ok(g)
    }
}
