//! Building the resolved [`Config`] from the raw one: every section checked, paths resolved.

use super::*;

pub(super) fn build(
    src: &Source<'_>,
    doc: &toml::Table,
    raw: RawConfig,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Config, ConfigError> {
    let dir = config_dir(src.path);
    let server = build_server(src, &dir, raw.server, env)?;
    let storage = StorageConfig {
        data_dir: resolve(&dir, &raw.storage.data_dir.unwrap_or_else(|| "data".into())),
    };
    let site = build_site(src, raw.site)?;
    check_bench(src, &raw.bench)?;
    let store = match raw.store {
        Some(store) => Some(build_store(src, &dir, store, env)?),
        None => None,
    };
    check_stand(src, &raw.stand)?;
    let sim = match raw.sim {
        Some(raw_sim) => Some(build_sim(src, &dir, raw_sim)?),
        None => None,
    };
    let instruments = build_instruments(src, doc, raw.instruments, &raw.stand, sim.as_ref())?;
    check_plan(src, &raw.plan)?;
    check_faults(src, &raw.faults)?;
    check_log(src, &raw.log)?;
    check_notify(src, &raw.notify)?;
    check_thermal(src, &raw.thermal)?;
    check_uncertainty(src, &raw.uncertainty)?;
    raw.lab.validate().map_err(|(field, message)| {
        src.invalid(&format!("lab.{field}"), format!("[lab] {message}"))
    })?;
    let metrics = match raw.metrics {
        Some(m) => Some(build_metrics(src, m)?),
        None => None,
    };
    Ok(Config {
        origin: src.path.to_path_buf(),
        server,
        bench: raw.bench,
        storage,
        store,
        site,
        stand: raw.stand,
        instruments,
        plan: raw.plan,
        faults: raw.faults,
        sim,
        log: raw.log,
        notify: raw.notify,
        thermal: raw.thermal,
        uncertainty: raw.uncertainty,
        lab: raw.lab,
        metrics,
    })
}

/// The directory of a config file: its parent, or `.` for a bare file name.
pub(super) fn config_dir(origin: &Path) -> PathBuf {
    match origin.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `path` if absolute, else `dir/path`, made absolute: the directory is canonicalised when it
/// exists (so `..` in `path` is then removed lexically without crossing a symbolic link).
pub(super) fn resolve(dir: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    let base = std::fs::canonicalize(dir)
        .or_else(|_| std::path::absolute(dir))
        .unwrap_or_else(|_| dir.to_path_buf());
    let mut out = base;
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}
