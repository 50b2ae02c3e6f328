//! The cell's one time base: CLOCK_MONOTONIC in nanoseconds.
//!
//! Both daemons stamp message headers with it and the executor interprets `StartPolicy::AtTime`
//! in it, so planner and executor on one host agree on "now" to the nanosecond without any
//! synchronisation. It is not wall-clock time (it does not jump when the date is set).

/// CLOCK_MONOTONIC now (ns).
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    #[allow(unsafe_code)]
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts)
    };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    #[test]
    fn monotonic_and_in_step_with_std() {
        // Both are CLOCK_MONOTONIC on Linux: the difference of two readings matches
        // `Instant`'s elapsed time to well within a millisecond.
        let (a, i) = (super::now_ns(), std::time::Instant::now());
        std::thread::sleep(std::time::Duration::from_millis(20));
        let (b, e) = (super::now_ns(), i.elapsed().as_nanos() as u64);
        assert!(b > a);
        assert!((b - a).abs_diff(e) < 1_000_000, "clock {} ns, Instant {e} ns", b - a);
    }
}
