//! The operating-system side of real time: the monotonic clock, absolute-deadline sleep
//! (optionally sleep-then-spin), SCHED_FIFO, CPU pinning, memory locking and timer slack;
//! for the ingest thread, a fine-grained wait on a file descriptor and cache prefetch.
//!
//! Every request is best effort: [`prepare_thread`] reports what was granted and what was
//! refused (and why, in the OS's words), and the loop runs either way. This module is the
//! only `unsafe` code in the executor: plain libc calls, each with its safety argument.
#![allow(unsafe_code)]

/// CLOCK_MONOTONIC now, in nanoseconds.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns`: an absolute-deadline
/// `clock_nanosleep` to `deadline − spin_ns`, then a busy wait for the rest (spin_ns = 0: no
/// spin). Interrupted sleeps are resumed.
#[inline]
pub fn sleep_until(deadline_ns: u64, spin_ns: u64) {
    let wake = deadline_ns.saturating_sub(spin_ns);
    let ts = libc::timespec { tv_sec: (wake / 1_000_000_000) as libc::time_t, tv_nsec: (wake % 1_000_000_000) as libc::c_long };
    loop {
        // SAFETY: `ts` is a valid timespec; TIMER_ABSTIME makes it a deadline; the remainder
        // pointer may be null for absolute sleeps.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut()) };
        if r != libc::EINTR {
            break;
        }
    }
    while spin_ns > 0 && now_ns() < deadline_ns {
        core::hint::spin_loop();
    }
}

/// What to ask the OS for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RtRequest {
    /// SCHED_FIFO priority (1–99), or none.
    pub fifo_priority: Option<i32>,
    /// Pin to this CPU, or none.
    pub cpu: Option<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Timer slack (ns) for this thread (Linux default 50 µs), or leave it.
    pub timer_slack_ns: Option<u64>,
}

/// What the OS granted, per request: `Ok` or the reason it refused.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RtGranted {
    /// SCHED_FIFO.
    pub fifo: Option<Result<i32, String>>,
    /// CPU pinning.
    pub cpu: Option<Result<usize, String>>,
    /// Memory locking.
    pub lock_memory: Option<Result<(), String>>,
    /// Timer slack.
    pub timer_slack: Option<Result<u64, String>>,
}

impl core::fmt::Display for RtGranted {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let show = |f: &mut core::fmt::Formatter<'_>, what: &str, r: &Option<Result<String, String>>| match r {
            None => write!(f, "{what}: not requested"),
            Some(Ok(v)) => write!(f, "{what}: {v}"),
            Some(Err(e)) => write!(f, "{what}: refused ({e})"),
        };
        show(f, "SCHED_FIFO", &self.fifo.as_ref().map(|r| r.as_ref().map(|p| format!("priority {p}")).map_err(Clone::clone)))?;
        write!(f, ", ")?;
        show(f, "CPU", &self.cpu.as_ref().map(|r| r.as_ref().map(|c| format!("pinned to {c}")).map_err(Clone::clone)))?;
        write!(f, ", ")?;
        show(f, "mlockall", &self.lock_memory.as_ref().map(|r| r.as_ref().map(|_| "locked".to_string()).map_err(Clone::clone)))?;
        write!(f, ", ")?;
        show(f, "timer slack", &self.timer_slack.as_ref().map(|r| r.as_ref().map(|s| format!("{s} ns")).map_err(Clone::clone)))
    }
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies `req` to the calling thread (and, for memory locking, the process).
pub fn prepare_thread(req: &RtRequest) -> RtGranted {
    let mut g = RtGranted::default();
    if let Some(slack) = req.timer_slack_ns {
        // SAFETY: PR_SET_TIMERSLACK takes one unsigned long; no pointers involved.
        let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack.max(1) as libc::c_ulong, 0, 0, 0) };
        g.timer_slack = Some(if r == 0 { Ok(slack.max(1)) } else { Err(os_error()) });
    }
    if req.lock_memory {
        // SAFETY: mlockall takes flags only.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        g.lock_memory = Some(if r == 0 { Ok(()) } else { Err(os_error()) });
    }
    if let Some(cpu) = req.cpu {
        // SAFETY: `set` is a zeroed, properly sized cpu_set_t; CPU_SET indexes within it
        // (checked against CPU_SETSIZE); pid 0 means the calling thread.
        let r = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            if cpu >= libc::CPU_SETSIZE as usize {
                -1
            } else {
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            }
        };
        g.cpu = Some(if r == 0 { Ok(cpu) } else { Err(os_error()) });
    }
    if let Some(prio) = req.fifo_priority {
        let param = libc::sched_param { sched_priority: prio };
        // SAFETY: `param` is a valid sched_param for the call's duration; the target is the
        // calling thread.
        let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        g.fifo = Some(if r == 0 { Ok(prio) } else { Err(std::io::Error::from_raw_os_error(r).to_string()) });
    }
    g
}

/// Keeps the calling thread off `cpu` (the loop's): its allowed set minus that CPU, when
/// anything remains. The daemon's helper threads call it so the loop's core runs the loop.
pub fn keep_off_cpu(cpu: usize) -> Result<(), String> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(format!("CPU {cpu} is beyond CPU_SETSIZE"));
    }
    // SAFETY: `set` is a zeroed, properly sized cpu_set_t read and written by the libc calls
    // and macros, with `cpu` checked against CPU_SETSIZE; pid 0 means the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(os_error());
        }
        libc::CPU_CLR(cpu, &mut set);
        if libc::CPU_COUNT(&set) == 0 {
            return Err(format!("CPU {cpu} is the only one this thread may use"));
        }
        if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(os_error());
        }
    }
    Ok(())
}

/// Asks the CPU to start bringing `data` into this core's caches (x86-64 `prefetcht0`, one
/// per 64-byte line; nothing on other architectures) and returns at once. For data another
/// core wrote (a message in shared memory): issued for the next block while working on this
/// one, the transfer overlaps the work instead of stalling it.
#[inline]
pub fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        let bytes = core::mem::size_of_val(data);
        let base = data.as_ptr().cast::<i8>();
        let mut off = 0;
        while off < bytes {
            // SAFETY: `base + off` lies within `data` (off < its size), so the pointer
            // arithmetic stays inside one allocation; a prefetch reads nothing
            // architecturally and cannot fault; SSE is part of every x86-64 CPU.
            unsafe { core::arch::x86_64::_mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>(base.add(off)) };
            off += 64;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// Waits until `fd` is readable or `timeout_ns` has passed (`ppoll`: high-resolution timer,
/// plus the thread's timer slack); true if readable. An interrupted wait (a signal) returns
/// false. For an iceoryx2 `Listener`, whose own timed wait uses a socket timeout that Linux
/// counts in jiffies (4 ms at HZ = 250: a 200 µs timeout waited 4–8 ms).
pub fn wait_readable(fd: &iceoryx2::prelude::FileDescriptor, timeout_ns: u64) -> bool {
    // SAFETY: the descriptor stays open while `fd` is borrowed; it is only passed to ppoll.
    let raw = unsafe { fd.native_handle() };
    let mut p = libc::pollfd { fd: raw, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `p` is one valid pollfd, `ts` a valid timespec, no signal mask (null).
    let r = unsafe { libc::ppoll(&mut p, 1, &ts, core::ptr::null()) };
    r > 0 && (p.revents & libc::POLLIN) != 0
}

/// Prefaults `bytes` of stack so the loop never takes a page fault growing it.
pub fn prefault_stack(bytes: usize) {
    fn touch(depth: usize) -> u8 {
        let buf = [0u8; 4096];
        let v = std::hint::black_box(&buf)[0];
        if depth == 0 { v } else { v.wrapping_add(touch(depth - 1)) }
    }
    std::hint::black_box(touch(bytes / 4096));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_until_the_deadline_not_before() {
        let start = now_ns();
        for k in 1..=5u64 {
            let d = start + k * 1_000_000;
            sleep_until(d, 0);
            assert!(now_ns() >= d);
        }
        let d = now_ns() + 500_000;
        sleep_until(d, 200_000);
        assert!(now_ns() >= d, "spin reaches the deadline");
    }

    #[test]
    fn waits_for_a_readable_descriptor_with_a_fine_timeout() {
        use iceoryx2::prelude::*;
        let cfg = {
            let mut c = shared::ipc::load_config(&shared::embedded::FileRef::default_ipc()).unwrap();
            c.global.prefix = FileName::new(format!("fcrt{}_", std::process::id()).as_bytes()).unwrap();
            c
        };
        let node = shared::ipc::node(&cfg, "rt-test").unwrap();
        let ev = shared::ipc::open_event(&node, "rttest", shared::ipc::event::INGEST_WAKE).unwrap();
        let listener = ev.listener_builder().create().unwrap();
        let notifier = ev.notifier_builder().create().unwrap();
        // Nothing pending: times out after about the timeout (not a 4 ms jiffy).
        let mut waits = Vec::new();
        for _ in 0..20 {
            let t = now_ns();
            assert!(!wait_readable(listener.file_descriptor(), 300_000));
            waits.push(now_ns() - t);
        }
        waits.sort_unstable();
        assert!(waits[0] >= 300_000, "woke before the timeout: {waits:?}");
        assert!(waits[10] < 3_000_000, "median wait {} ns for a 300 µs timeout", waits[10]);
        // A notification: readable at once, and no longer once consumed.
        notifier.notify().unwrap();
        assert!(wait_readable(listener.file_descriptor(), 1_000_000_000));
        assert!(listener.try_wait(|_| {}).unwrap() > 0);
        assert!(!wait_readable(listener.file_descriptor(), 1_000));
    }

    #[test]
    fn prefetch_changes_nothing() {
        let v: Vec<f64> = (0..1000).map(|k| k as f64).collect();
        prefetch(&v);
        prefetch(&v[999..]);
        prefetch::<f64>(&[]);
        assert!(v.iter().enumerate().all(|(k, &x)| x == k as f64));
    }

    #[test]
    fn reports_what_it_got() {
        let g = prepare_thread(&RtRequest { timer_slack_ns: Some(1000), ..RtRequest::default() });
        assert_eq!(g.timer_slack, Some(Ok(1000)));
        assert!(g.to_string().contains("timer slack: 1000 ns"), "{g}");
        assert!(g.to_string().contains("SCHED_FIFO: not requested"));
    }

    #[test]
    fn helper_threads_leave_the_loop_cpu() {
        let allowed = || -> Vec<usize> {
            // SAFETY: as in `keep_off_cpu`: a zeroed cpu_set_t filled by the call.
            unsafe {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                assert_eq!(libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set), 0);
                (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
            }
        };
        std::thread::spawn(move || {
            let before = allowed();
            let cpu = before[before.len() - 1];
            match keep_off_cpu(cpu) {
                Ok(()) => {
                    let after = allowed();
                    assert!(!after.contains(&cpu) && after.len() == before.len() - 1, "{before:?} → {after:?}");
                }
                // A single-CPU machine: refused, and nothing changed.
                Err(e) => assert!(before.len() == 1 && allowed() == before, "{e}"),
            }
        })
        .join()
        .unwrap();
    }
}
