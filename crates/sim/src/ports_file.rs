//! The ports file: a TOML `[ports]` table mapping each role to the path a driver should open,
//! which a daemon configuration can read. Written atomically (temporary file, then rename).
//!
//! ```toml
//! [ports]
//! dmm_x = "/dev/pts/5"
//! readout = "/dev/pts/8"
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::role::Role;

#[derive(Debug, Serialize, Deserialize)]
struct PortsTable {
    ports: BTreeMap<String, String>,
}

/// Renders the ports as the file's TOML text.
pub fn ports_to_toml(ports: &BTreeMap<Role, String>) -> String {
    let table = PortsTable {
        ports: ports
            .iter()
            .map(|(r, p)| (r.name().to_string(), p.clone()))
            .collect(),
    };
    let body = toml::to_string(&table).unwrap_or_else(|_| "[ports]\n".to_string());
    format!("# written by trical-sim; rewritten when a port comes back on a new path\n{body}")
}

/// Parses a ports file's text (unknown roles are an error).
pub fn ports_from_toml(text: &str) -> Result<BTreeMap<Role, String>, SimError> {
    let table: PortsTable = toml::from_str(text)?;
    table
        .ports
        .into_iter()
        .map(|(role, path)| Ok((role.parse::<Role>()?, path)))
        .collect()
}

/// Reads a ports file.
pub fn read_ports_file(path: &Path) -> Result<BTreeMap<Role, String>, SimError> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    ports_from_toml(&text)
}

/// Writes a ports file atomically.
pub fn write_ports_file(path: &Path, ports: &BTreeMap<Role, String>) -> Result<(), SimError> {
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(".tmp");
    let temporary = std::path::PathBuf::from(temporary);
    let io = |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&temporary, ports_to_toml(ports)).map_err(io)?;
    std::fs::rename(&temporary, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let ports = BTreeMap::from([
            (Role::DmmX, "/dev/pts/5".to_string()),
            (Role::Readout, "/dev/pts/8".to_string()),
        ]);
        let text = ports_to_toml(&ports);
        assert!(
            text.contains("[ports]\ndmm_x = \"/dev/pts/5\"\nreadout = \"/dev/pts/8\"\n"),
            "{text}"
        );
        assert_eq!(ports_from_toml(&text).unwrap(), ports);
        assert!(ports_from_toml("[ports]\nvoltmeter = \"/dev/x\"").is_err());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ports.toml");
        write_ports_file(&path, &ports).unwrap();
        assert_eq!(read_ports_file(&path).unwrap(), ports);
    }
}
