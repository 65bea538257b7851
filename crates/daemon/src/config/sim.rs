//! `[sim]`: the simulated bench started in-process.

use super::error::ConfigError;
use super::paths::{config_dir, resolve};
use super::prelude::*;
use super::source::Source;

/// `[sim]`: the simulated bench, started in-process.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSettings {
    /// The trical-sim config file (`config`, resolved), or `None` for the sim's defaults.
    pub config_path: Option<PathBuf>,
    /// The bench's configuration: the file's, with `time_scale` overridden when given;
    /// validated.
    pub bench: SimConfig,
}

impl SimSettings {
    /// The roles whose emulators this bench starts.
    pub fn roles(&self) -> Vec<Role> {
        sim_roles(&self.bench)
    }
}

pub(super) fn build_sim(
    src: &Source<'_>,
    dir: &Path,
    raw: RawSim,
) -> Result<SimSettings, ConfigError> {
    let (config_path, mut bench) = match raw.config {
        None => (None, SimConfig::default()),
        Some(given) => {
            let path = resolve(dir, &given);
            let text = std::fs::read_to_string(&path).map_err(|e| {
                src.invalid(
                    "sim.config",
                    format!(
                        "[sim] config = \"{}\": cannot read {}: {e}",
                        given.display(),
                        path.display()
                    ),
                )
            })?;
            // Errors inside the sim's file are reported against that file.
            let shown = if given.is_absolute() {
                given.clone()
            } else {
                config_dir(src.path).join(&given)
            };
            let sim_src = Source::new(&shown, &text);
            let bench: SimConfig = sim_src.parse()?;
            (Some(path), bench)
        }
    };
    if let Some(time_scale) = raw.time_scale {
        bench.time_scale = time_scale;
    }
    bench.validate().map_err(|e| {
        let field = if raw.time_scale.is_some() && e.to_string().contains("time_scale") {
            "sim.time_scale"
        } else {
            "sim.config"
        };
        src.invalid(field, format!("[sim] {e}"))
    })?;
    Ok(SimSettings { config_path, bench })
}

pub(super) fn sim_roles(bench: &SimConfig) -> Vec<Role> {
    let i = &bench.instruments;
    let mut roles = Vec::new();
    match i.voltmeters {
        Voltmeters::Three34401a | Voltmeters::Three34465a => {
            roles.extend([Role::DmmX, Role::DmmY, Role::DmmZ])
        }
        Voltmeters::Three3458a => {
            roles.extend([Role::DmmX, Role::DmmY, Role::DmmZ, Role::GpibAdapter])
        }
        Voltmeters::Scanner34970a => roles.push(Role::Scanner),
        Voltmeters::None => {}
    }
    if i.readout != ReadoutKind::None {
        roles.push(Role::Readout);
    }
    if i.stage.is_some() {
        roles.push(Role::Stage);
    }
    if i.chamber.is_some() {
        roles.push(Role::Chamber);
    }
    roles
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    pub(super) config: Option<PathBuf>,
    pub(super) time_scale: Option<f64>,
}
