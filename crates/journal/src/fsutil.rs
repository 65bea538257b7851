//! File-system primitives for crash safety: atomic replace, directory fsync, torn-tail split.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use crate::error::{IoContext, JournalError};

/// Replaces `path` with `bytes` atomically: writes `<path>.tmp`, fsyncs it, renames it over
/// `path` and fsyncs the directory. After a crash the file is either the old or the new one.
pub(crate) fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), JournalError> {
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(".tmp");
    let tmp = Path::new(&tmp_name);
    let written = (|| {
        crate::faults::check(path, crate::faults::Op::Write).at(path)?;
        let mut file = File::create(tmp).at(tmp)?;
        file.write_all(bytes).at(tmp)?;
        crate::faults::check(path, crate::faults::Op::Sync).at(path)?;
        file.sync_all().at(tmp)?;
        drop(file);
        std::fs::rename(tmp, path).at(path)
    })();
    if written.is_err() {
        // A full disk: the partial temporary file would hold the space the retry needs.
        let _ = std::fs::remove_file(tmp);
    }
    written?;
    sync_dir(path.parent().unwrap_or(Path::new(".")))
}

/// Fsyncs a directory so that entries created or renamed in it survive a power cut.
/// A no-op where directories cannot be opened as files (not Unix).
pub(crate) fn sync_dir(dir: &Path) -> Result<(), JournalError> {
    #[cfg(unix)]
    File::open(dir).and_then(|d| d.sync_all()).at(dir)?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Splits file contents at the end of the last complete (`\n`-terminated) line before the
/// first NUL byte: returns the length of the complete part and, when bytes follow it, those
/// bytes as (lossy) text.
///
/// The journal never writes a NUL (JSON escapes control characters; a readings row holding one
/// is refused), but a power cut can leave zero-filled blocks where written-but-unsynced data
/// was not yet on the disk, and later unsynced lines may have reached it: everything from the
/// line holding the first NUL on was never covered by a completed fsync, so it is all torn.
pub(crate) fn split_torn(bytes: &[u8]) -> (usize, Option<String>) {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let clean = bytes[..end]
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let torn = (clean < bytes.len()).then(|| String::from_utf8_lossy(&bytes[clean..]).into_owned());
    (clean, torn)
}

/// Reads a whole file, naming it in the error.
pub(crate) fn read(path: &Path) -> Result<Vec<u8>, JournalError> {
    std::fs::read(path).at(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_torn_finds_the_last_complete_line() {
        assert_eq!(split_torn(b""), (0, None));
        assert_eq!(split_torn(b"a\nb\n"), (4, None));
        assert_eq!(split_torn(b"a\nb\nc,1"), (4, Some("c,1".to_string())));
        assert_eq!(split_torn(b"header"), (0, Some("header".to_string())));
        assert_eq!(split_torn(b"a\n\0\0"), (2, Some("\0\0".to_string())));
        // Zeros where an unsynced block was lost, then a later unsynced line that was not.
        assert_eq!(
            split_torn(b"a\nb\0\0c\nd\n"),
            (2, Some("b\0\0c\nd\n".to_string()))
        );
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_tmp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.json");
        atomic_write(&path, b"one").unwrap();
        atomic_write(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert!(!dir.path().join("x.json.tmp").exists());
    }
}
