//! Counters of work in progress with a ceiling (uploads, visibility reports): a request beyond it is
//! answered 429 at once.

use super::ServiceError;
use std::sync::{Arc, Mutex};

/// A counter of work in progress with a ceiling; [`Slots::take`] hands out a guard or refuses.
#[derive(Clone)]
pub(super) struct Slots {
    used: Arc<Mutex<usize>>,
    max: usize,
}

/// A taken slot, given back when dropped (it may move to the thread doing the work).
pub(super) struct SlotGuard(Slots);

impl Slots {
    pub(super) fn new(max: usize) -> Slots {
        Slots {
            used: Arc::new(Mutex::new(0)),
            max: max.max(1),
        }
    }

    pub(super) fn take(&self, what: &str) -> Result<SlotGuard, ServiceError> {
        let mut n = self.used.lock().unwrap_or_else(|p| p.into_inner());
        if *n >= self.max {
            return Err(ServiceError::Busy {
                message: format!("{} {what} are already running; retry shortly", self.max),
                retry_after_s: 2,
            });
        }
        *n += 1;
        Ok(SlotGuard(self.clone()))
    }
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        let mut n = self.0.used.lock().unwrap_or_else(|p| p.into_inner());
        *n = n.saturating_sub(1);
    }
}
