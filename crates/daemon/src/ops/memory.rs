//! The daemon's memory over a long life. Each run has threads of its own (the engine's, the
//! event committer's), and glibc's malloc gives threads arenas of their own (up to eight per
//! core), each keeping the pages it once held: measured, the resident set then grew about
//! 8 kB with every run executed (`cargo bench -p tricald --bench memory`), while the live heap
//! stayed flat (dhat). Two arenas serve a daemon whose threads mostly wait on instruments and
//! disks, and keep the resident set flat.

/// The most malloc arenas (glibc's `M_ARENA_MAX`).
pub const MALLOC_ARENAS: i32 = 2;

/// Caps glibc's malloc arenas at [`MALLOC_ARENAS`]; call it first thing in a process that runs
/// the daemon (its binary, `trical demo`, the benchmarks). Elsewhere (another libc) a no-op.
pub fn limit_malloc_arenas() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets a parameter of the allocator; it is called before the
        // daemon's threads start, and M_ARENA_MAX takes any positive value.
        let ok = unsafe { libc::mallopt(libc::M_ARENA_MAX, MALLOC_ARENAS) };
        if ok != 1 {
            tracing::warn!(
                "mallopt(M_ARENA_MAX) was refused; memory may grow with the runs executed"
            );
        }
    }
}
