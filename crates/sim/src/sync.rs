//! Shared-state helpers.

/// Locks a mutex, recovering the data if a holder panicked (no lock is ever left unusable).
pub(crate) fn lock<T>(mutex: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
