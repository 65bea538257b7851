//! A wake-up flag between the run index (which raises it on each change) and the lab
//! database's replay thread (which waits for it).

use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// A wake-up flag: set by a change, waited for by the replay thread.
#[derive(Debug, Default)]
pub struct Signal {
    pending: Mutex<bool>,
    changed: Condvar,
}

impl Signal {
    /// Wakes the waiter.
    pub fn raise(&self) {
        *crate::common::lock(&self.pending) = true;
        self.changed.notify_all();
    }

    /// Waits until raised or `timeout` passes; clears the flag.
    pub(crate) fn wait(&self, timeout: Duration) {
        let mut pending = crate::common::lock(&self.pending);
        if !*pending {
            pending = self
                .changed
                .wait_timeout(pending, timeout)
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
        *pending = false;
    }
}
