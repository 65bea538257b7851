//! A small file system of its own for a test's data directory: a tmpfs mounted (as root; a
//! test that cannot mount fails, saying why) and unmounted on drop, to fill up or to make
//! read-only as a real disk would be.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A mounted tmpfs, unmounted on drop.
#[derive(Debug)]
pub struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts a tmpfs of `size_kib` KiB at `at` (created first).
    pub fn mount(at: &Path, size_kib: u64) -> Tmpfs {
        Self::mount_with(at, &format!("size={size_kib}k"))
    }

    /// Mounts a read-only tmpfs at `at` (created first): a disk remounted read-only.
    pub fn mount_read_only(at: &Path) -> Tmpfs {
        Self::mount_with(at, "ro,size=1024k")
    }

    fn mount_with(at: &Path, options: &str) -> Tmpfs {
        std::fs::create_dir_all(at).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(at)
            .output()
            .expect("mount(8) runs (util-linux)");
        assert!(
            out.status.success(),
            "this test mounts a tmpfs ({options}) as the data disk and needs root \
             (CAP_SYS_ADMIN): mount said {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Tmpfs(at.to_path_buf())
    }

    /// Where it is mounted.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Fills the file system that holds `filler` to its last byte, writing the file `filler`.
pub fn fill(filler: &Path) {
    use std::io::Write;
    let mut file = std::fs::File::create(filler).unwrap();
    let block = vec![0u8; 64 * 1024];
    while file.write_all(&block).is_ok() {}
    // The last partial block.
    let small = vec![0u8; 512];
    while file.write_all(&small).is_ok() {}
    let _ = file.flush();
}
