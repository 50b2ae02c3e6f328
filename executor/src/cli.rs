//! The daemon's command line, shared by the `executor` binary and by `planner`, which starts
//! the same daemon as a child process when no executor is running.

use clap::Args as ClapArgs;
use shared::embedded::FileRef;

use crate::config::ExecutorConfig;
use crate::daemon::{self, DaemonOptions};

/// Settings of `executor run`.
#[derive(ClapArgs, Clone, Default)]
pub struct RunArgs {
    /// Cell file (TOML); default: the embedded bi-manual cell.
    #[arg(long, global = true)]
    pub cell: Option<String>,
    /// Executor settings (TOML); default: the embedded configs/executor.toml.
    #[arg(long)]
    pub config: Option<String>,
    /// iceoryx2 settings (TOML); default: the embedded configs/iceoryx2.toml.
    #[arg(long, global = true)]
    pub ipc_config: Option<String>,
    /// Service namespace; default: the cell's name.
    #[arg(long, global = true)]
    pub namespace: Option<String>,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub run_for: Option<f64>,
    /// Loop rate (Hz), overriding the settings file.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Ingest poll period (µs); 0 busy-polls (latency measurements).
    #[arg(long, default_value_t = 200)]
    pub ingest_poll_us: u64,
    /// Run the simulated cell this many times faster than real time (sim.speedup).
    #[arg(long)]
    pub sim_speedup: Option<f64>,
    /// Simulate a process on patches of the part: none, sanding or scrubbing (sim.process).
    #[arg(long)]
    pub sim_process: Option<String>,
    /// No live status line.
    #[arg(long)]
    pub no_status: bool,
    /// Shut down (cleanly) when standard input closes: for a parent that starts the daemon.
    #[arg(long, hide = true)]
    pub stdin_lifetime: bool,
}

/// A file given on the command line, or the embedded default.
pub fn file(p: &Option<String>, default: FileRef) -> FileRef {
    p.as_ref().map_or(default, FileRef::disk)
}

/// Runs the daemon with command-line settings (also used by `planner` to start one).
pub fn run_daemon(a: &RunArgs) -> Result<(), String> {
    let mut config = ExecutorConfig::load(&file(&a.config, FileRef::default_executor()))?;
    if a.no_status {
        config.telemetry.status_line = false;
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    if a.stdin_lifetime {
        let s = std::sync::Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut sink = Vec::new();
            let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut sink);
            s.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    if let Some(r) = a.rate {
        config.loop_.rate_hz = r;
    }
    if let Some(k) = a.sim_speedup {
        config.sim.speedup = k;
    }
    if let Some(p) = &a.sim_process {
        config.sim.process = p.clone();
    }
    config.check()?;
    let report = daemon::run(DaemonOptions {
        cell: file(&a.cell, FileRef::default_cell()),
        config,
        ipc: file(&a.ipc_config, FileRef::default_ipc()),
        namespace: a.namespace.clone(),
        run_for_s: a.run_for,
        ingest_poll_us: a.ingest_poll_us,
        stop: Some(stop),
    })?;
    eprintln!("executor: stopped cleanly; {}", report.timing.summary());
    Ok(())
}
