//! File-system faults on purpose: a test makes the next writes or fsyncs of one file fail with
//! the OS error it names (ENOSPC, EROFS, EIO), to stage what a real disk stages only
//! sometimes (a failed fsync, a full disk at one exact file). Nothing is injected unless a
//! test calls [`inject`]; the check on every write is one atomic load then.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Which operation fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// Writing the file's bytes (an append, a rewrite, an index row).
    Write,
    /// Fsyncing it.
    Sync,
}

#[derive(Debug)]
struct Injected {
    under: PathBuf,
    file_name: String,
    op: Op,
    errno: i32,
    times: u32,
}

static ANY: AtomicBool = AtomicBool::new(false);
static FAULTS: Mutex<Vec<Injected>> = Mutex::new(Vec::new());

fn faults() -> std::sync::MutexGuard<'static, Vec<Injected>> {
    FAULTS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Makes the next `times` `op`s on any file named `file_name` under `under` fail with OS
/// error `errno` (`libc`'s numbers: 28 ENOSPC, 30 EROFS, 5 EIO).
pub fn inject(under: &Path, file_name: &str, op: Op, errno: i32, times: u32) {
    faults().push(Injected {
        under: under.to_path_buf(),
        file_name: file_name.to_string(),
        op,
        errno,
        times,
    });
    ANY.store(true, Ordering::SeqCst);
}

/// How many injected failures under `under` are still to come.
pub fn remaining(under: &Path) -> u32 {
    faults()
        .iter()
        .filter(|f| f.under == under)
        .map(|f| f.times)
        .sum()
}

/// Fails with the injected error when one is due for `op` on `path`.
pub fn check(path: &Path, op: Op) -> std::io::Result<()> {
    if !ANY.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut faults = faults();
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
    let due = faults.iter_mut().find(|f| {
        f.times > 0
            && f.op == op
            && path.starts_with(&f.under)
            && name.as_deref() == Some(&f.file_name)
    });
    match due {
        Some(fault) => {
            fault.times -= 1;
            Err(std::io::Error::from_raw_os_error(fault.errno))
        }
        None => Ok(()),
    }
}
