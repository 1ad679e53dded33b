//! The atomics the protocol is built on: `std`'s normally, loom's model types under
//! `--cfg loom` (see `tests/loom.rs`), so that the model checker explores the real code.

#[cfg(loom)]
pub(crate) use loom::sync::atomic::{AtomicI64, AtomicU64, Ordering, fence};

#[cfg(not(loom))]
pub(crate) use std::sync::atomic::{AtomicI64, AtomicU64, Ordering, fence};

/// Back off while a slot is still being written by the writer one lap behind us.
#[inline]
pub(crate) fn backoff() {
    #[cfg(loom)]
    loom::thread::yield_now();
    #[cfg(not(loom))]
    {
        std::hint::spin_loop();
        std::thread::yield_now();
    }
}
