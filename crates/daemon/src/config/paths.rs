//! Paths in the configuration: the file's directory, and relative paths resolved against it.

use super::prelude::*;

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
