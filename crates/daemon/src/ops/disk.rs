//! The data disk as the daemon watches it: its free space (`statvfs`, what an unprivileged
//! writer may still use), what a run needs of it, and in words for refusals and warnings.

use std::path::Path;

/// A run's files beyond its stops: `run.json` with the configuration's snapshot, `result.json`,
/// the certificate (`report.html`, `passport.txt`, `dcc.xml`) and the index's rows, bytes.
/// Measured (`trical demo`, a standard run on a manual head): 0.23 MB; room is left for a
/// temperature run's larger result and a re-solve's kept certificate.
pub const RUN_BASE_BYTES: u64 = 500_000;

/// One stop's share of the journal: its `readings.csv` row and its events (started, prompts,
/// answers, recorded), bytes. Measured: 1.3 kB a stop on a manual head (events 1.15 kB, the
/// row 0.17 kB).
pub const STOP_BYTES: u64 = 3_000;

/// How much more than the estimate a run asks of the disk before it starts.
pub const MARGIN: u64 = 2;

/// The data disk's space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiskSpace {
    /// Bytes a writer may still use.
    pub free_bytes: u64,
    /// The file system's size, bytes.
    pub total_bytes: u64,
}

/// The space of the file system that holds `dir`.
pub fn space(dir: &Path) -> std::io::Result<DiskSpace> {
    let s = rustix::fs::statvfs(dir)?;
    Ok(DiskSpace {
        free_bytes: s.f_bavail.saturating_mul(s.f_frsize),
        total_bytes: s.f_blocks.saturating_mul(s.f_frsize),
    })
}

/// What a run of `stops` stops asks of the disk before it starts, bytes (with the margin).
pub fn run_needs_bytes(stops: usize) -> u64 {
    MARGIN * (RUN_BASE_BYTES + STOP_BYTES * stops as u64)
}

/// Bytes as MB (10^6 bytes) with one decimal.
pub fn mb(bytes: u64) -> String {
    format!("{:.1} MB", bytes as f64 / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_standard_run_asks_for_a_few_megabytes() {
        assert_eq!(run_needs_bytes(54), 2 * (500_000 + 54 * 3_000));
        assert_eq!(mb(run_needs_bytes(54)), "1.3 MB");
    }

    #[test]
    fn the_space_of_a_real_directory_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let s = space(dir.path()).unwrap();
        assert!(s.total_bytes > 0 && s.free_bytes <= s.total_bytes, "{s:?}");
    }
}
