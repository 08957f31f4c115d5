//! A counting global allocator for tests that prove a hot path does not touch the heap.
//!
//! [`CountingAlloc`] forwards to [`System`] and counts every allocation (`alloc`,
//! `alloc_zeroed`, `realloc`) process-wide and per thread, and every deallocation per thread.
//! Tests run on parallel threads, so per-thread counts ([`thread_allocations`], [`counted`])
//! see only the measuring test; the process-wide count ([`allocations`]) needs the tests of a
//! binary to take turns.
//!
//! A `#[global_allocator]` has to be declared in the test binary, once, at the top level of
//! the test file:
//!
//! ```text
//! locoref_test_support::counting_allocator!();
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, counting allocations and deallocations (see the module docs).
pub struct CountingAlloc;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static THREAD_ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    static THREAD_DEALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    // `try_with` so that allocations during thread teardown do not panic.
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn note_deallocation() {
    let _ = THREAD_DEALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the counters neither allocate nor touch the memory.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note_deallocation();
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (`alloc`, `alloc_zeroed`, `realloc`) of all threads so far.
pub fn allocations() -> usize {
    ALLOCATIONS.load(Ordering::SeqCst)
}

/// Allocations (`alloc`, `alloc_zeroed`, `realloc`) of the current thread so far.
pub fn thread_allocations() -> usize {
    THREAD_ALLOCATIONS.with(|c| c.get())
}

/// Deallocations of the current thread so far.
pub fn thread_deallocations() -> usize {
    THREAD_DEALLOCATIONS.with(|c| c.get())
}

/// Runs `f` and returns its result with the heap operations (allocations and deallocations)
/// the current thread performed meanwhile.
pub fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = thread_allocations() + thread_deallocations();
    let r = f();
    let after = thread_allocations() + thread_deallocations();
    (r, after - before)
}

/// Declares [`CountingAlloc`] the test binary's `#[global_allocator]`; use once, at the top
/// level of an integration test file.
#[macro_export]
macro_rules! counting_allocator {
    () => {
        #[global_allocator]
        static GLOBAL: $crate::alloc::CountingAlloc = $crate::alloc::CountingAlloc;
    };
}
