//! Facts about the machine for benchmark reports: CPU model and count, kernel, and a
//! process's peak resident memory (all read from `/proc`).

/// The CPU model, CPU count and kernel, e.g. "AMD EPYC 7B13, 2 CPUs, Linux 6.1.0".
pub fn machine() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let cpu = info
        .lines()
        .find(|l| l.starts_with("model name"))
        .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        .unwrap_or_else(|| "unknown CPU".into());
    // Count CPUs from /proc (the calling thread may already be pinned to one).
    let cores = info.lines().filter(|l| l.starts_with("processor")).count();
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    format!("{cpu}, {cores} CPUs, Linux {}", kernel.trim())
}

/// Peak resident set of process `pid` (KiB, `VmHWM` in /proc/PID/status).
pub fn peak_rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Peak resident set of this process (MiB).
pub fn own_peak_rss_mib() -> Option<f64> {
    peak_rss_kib(std::process::id()).map(|kib| kib as f64 / 1024.0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn this_process_has_a_peak_and_the_machine_a_cpu() {
        let mib = super::own_peak_rss_mib().expect("/proc/self/status has VmHWM");
        // A test binary holds at least a megabyte and far less than this machine's memory.
        assert!(mib > 1.0 && mib < 64.0 * 1024.0, "{mib} MiB");
        assert!(super::machine().contains("CPUs, Linux"));
    }
}
