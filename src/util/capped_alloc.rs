//! A global allocator that can cap live heap bytes, for the hostile-input suite: with a cap set
//! ([`set_cap`], from `VAPO_MAX_LIVE_BYTES` in `main`), an allocation that would take the live bytes past
//! it fails, so a reader that trusts a declared size aborts (a failed case) instead of swapping, while a
//! reader that reserves with `try_reserve` gets an error it can report. Without a cap it is the system
//! allocator plus one relaxed load per call.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};

/// The system allocator with an optional cap on live bytes.
pub struct CappedAllocator;

static CAP: AtomicU64 = AtomicU64::new(0);
/// Live bytes counted since the cap was set (frees of earlier blocks may take it below zero).
static LIVE: AtomicI64 = AtomicI64::new(0);

/// Caps live heap bytes at `bytes` from now on (0: no cap).
pub fn set_cap(bytes: u64) {
    LIVE.store(0, Ordering::SeqCst);
    CAP.store(bytes, Ordering::SeqCst);
}

fn admit(size: usize) -> bool {
    let cap = CAP.load(Ordering::Relaxed);
    if cap == 0 {
        return true;
    }
    let now = LIVE.fetch_add(size as i64, Ordering::Relaxed) + size as i64;
    if now > cap as i64 {
        LIVE.fetch_sub(size as i64, Ordering::Relaxed);
        return false;
    }
    true
}

fn release(size: usize) {
    if CAP.load(Ordering::Relaxed) != 0 {
        LIVE.fetch_sub(size as i64, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded to `System` with the same layout; the counters do not touch memory
// handed out.
unsafe impl GlobalAlloc for CappedAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        let p = unsafe { System.alloc(layout) };
        if p.is_null() {
            release(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        let p = unsafe { System.alloc_zeroed(layout) };
        if p.is_null() {
            release(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        release(layout.size());
        // SAFETY: `ptr` came from this allocator with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let grow = new_size.saturating_sub(layout.size());
        if grow > 0 && !admit(grow) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's pointer, layout and size.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if p.is_null() {
            release(grow);
        } else if new_size < layout.size() {
            release(layout.size() - new_size);
        }
        p
    }
}
