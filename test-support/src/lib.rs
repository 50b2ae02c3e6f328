//! What the workspace's tests and benchmarks share.
//!
//! - [`CountingAlloc`]: a global allocator that forwards to the system's and counts
//!   allocations per thread, to prove that real-time code allocates nothing. Install it in a
//!   test binary with `#[global_allocator] static A: CountingAlloc = CountingAlloc;` and
//!   measure with [`allocations`] (per thread, so the harness and parallel tests do not
//!   interfere).
//! - [`median`], [`quantile`]: order statistics of measurements (benchmarks report medians of
//!   several runs; NaN-free input).

#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting this thread's allocations and reallocations.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAlloc;

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as our caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations this thread has made so far (only counted where [`CountingAlloc`] is the
/// global allocator).
pub fn allocation_count() -> usize {
    ALLOCS.with(|c| c.get())
}

/// Allocations `f` makes on this thread.
pub fn allocations(f: impl FnOnce()) -> usize {
    let before = allocation_count();
    f();
    allocation_count() - before
}

/// The median of `v` (the mean of the two middle values for an even count); NaN when empty.
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// The `q`-quantile of `v` by the nearest rank (q in [0, 1]); NaN when empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((s.len() as f64 * q.clamp(0.0, 1.0)) as usize).min(s.len() - 1);
    s[k]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_statistics() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(quantile(&[5.0, 1.0, 4.0, 2.0, 3.0], 0.0), 1.0);
        assert_eq!(quantile(&[5.0, 1.0, 4.0, 2.0, 3.0], 1.0), 5.0);
        assert_eq!(quantile(&(1..=100).map(f64::from).collect::<Vec<_>>(), 0.99), 100.0);
    }
}
