//! The executor's command line ([`main_from`]), shared by the `executor` binary and by the
//! binaries that carry both daemons (`cell`, `lab`) and start the executor as a separate
//! process of themselves.
//!
//! Exit codes: 0 done (the daemon stopped cleanly); 1 `dry-run` rejected the trajectory, or
//! the daemon ran and ended in failure (a thread panicked, the driver did not deactivate); 2
//! bad input (arguments, files, fields) or a refusal to start ([`StartError`]: another
//! executor serves the cell, the iceoryx2 settings, the driver, a helper thread).
//!
//! The log (`tracing`; `RUST_LOG` filters, default `info`) goes to stderr, or with
//! `--log-file PATH` appended to that file. A refusal is printed on stderr either way.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::OnceLock;

use clap::builder::PossibleValue;
use clap::{Args as ClapArgs, Parser, Subcommand, ValueEnum};
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::process::ProcessKind;

use crate::config::{ExecutorConfig, sim_process_name};
use crate::daemon::{self, DaemonOptions, StartError};

/// `--sim-process`: "none", or a process (the names of `[sim] process`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessArg(pub Option<ProcessKind>);

impl ValueEnum for ProcessArg {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: OnceLock<Vec<ProcessArg>> = OnceLock::new();
        ALL.get_or_init(|| std::iter::once(None).chain(ProcessKind::ALL.map(Some)).map(ProcessArg).collect())
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(sim_process_name(self.0)))
    }
}

/// Settings of `executor run`.
#[derive(ClapArgs, Clone, Default)]
pub struct RunArgs {
    /// Cell file (TOML); default: the embedded bi-manual cell.
    #[arg(long, global = true)]
    pub cell: Option<String>,
    /// Executor settings (TOML); default: the embedded configs/executor.toml.
    #[arg(long, global = true)]
    pub config: Option<String>,
    /// iceoryx2 settings (TOML); default: the embedded configs/iceoryx2.toml.
    #[arg(long, global = true)]
    pub ipc_config: Option<String>,
    /// Service namespace; default: the cell's name.
    #[arg(long, global = true)]
    pub namespace: Option<String>,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, global = true)]
    pub run_for: Option<f64>,
    /// Loop rate (Hz), overriding the settings file.
    #[arg(long, global = true)]
    pub rate: Option<f64>,
    /// Ingest poll period (µs); 0 busy-polls (latency measurements).
    #[arg(long, global = true, default_value_t = 200)]
    pub ingest_poll_us: u64,
    /// Run the simulated cell this many times faster than real time (sim.speedup).
    #[arg(long, global = true)]
    pub sim_speedup: Option<f64>,
    /// Simulate a process on patches of the part (sim.process).
    #[arg(long, global = true)]
    pub sim_process: Option<ProcessArg>,
    /// No live status line.
    #[arg(long, global = true)]
    pub no_status: bool,
    /// Shut down (cleanly) when standard input closes: for a parent that starts the daemon.
    #[arg(long, global = true, hide = true)]
    pub stdin_lifetime: bool,
    /// Append the log to this file (created with its folder) instead of stderr.
    #[arg(long, global = true, value_name = "PATH")]
    pub log_file: Option<PathBuf>,
}

/// A file given on the command line, or the embedded default.
pub fn file(p: &Option<String>, default: FileRef) -> FileRef {
    p.as_ref().map_or(default, FileRef::disk)
}

/// Runs the daemon with command-line settings (also used by `planner` to start one).
pub fn run_daemon(a: &RunArgs) -> Result<(), StartError> {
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
    if let Some(ProcessArg(p)) = a.sim_process {
        config.sim.process = p;
    }
    config.check()?;
    if let Some(w) = config.speedup_warning() {
        tracing::warn!("executor: {w}");
    }
    let report = daemon::run(DaemonOptions {
        cell: file(&a.cell, FileRef::default_cell()),
        config,
        ipc: file(&a.ipc_config, FileRef::default_ipc()),
        namespace: a.namespace.clone(),
        run_for_s: a.run_for,
        ingest_poll_us: a.ingest_poll_us,
        stop: Some(stop),
    })?;
    tracing::info!("executor: stopped cleanly; {}", report.timing.summary());
    Ok(())
}

/// The exit code of a daemon that did not start or failed (see the module docs).
pub fn exit_code(e: &StartError) -> u8 {
    match e {
        StartError::Panicked { .. } | StartError::Deactivate { .. } => 1,
        StartError::Config(_)
        | StartError::Cell(_)
        | StartError::Ipc(_)
        | StartError::AlreadyRunning { .. }
        | StartError::Lock { .. }
        | StartError::Driver { .. }
        | StartError::Signals(_)
        | StartError::Spawn { .. }
        | StartError::Thread { .. } => 2,
    }
}

/// The executor's command line.
#[derive(Parser)]
#[command(name = "executor", version, about = "Executes joint trajectories at a fixed rate into a robot driver (the simulator by default).", long_about = None)]
pub struct Args {
    /// The command (none: run the daemon).
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The daemon's settings (for every command).
    #[command(flatten)]
    pub run: RunArgs,
}

/// A command.
#[derive(Subcommand)]
pub enum Command {
    /// Run the daemon (the default).
    Run,
    /// Check a trajectory file against a cell and interpolate it at the loop rate, no robot.
    DryRun {
        /// Trajectory file (JSON, as written by `planner run`).
        trajectory: String,
        /// Loop rate (Hz).
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
    },
    /// Remove iceoryx2 files left by killed daemons (safe while others run: only dead
    /// nodes' resources are removed).
    Clean,
}

/// Runs the executor's command line as `name` on `args` (the program name first); returns the
/// exit code (see the module docs): 0 done, 1 a trajectory rejected by `dry-run` or a failed
/// run, 2 bad input or a refusal to start.
pub fn main_from(name: &'static str, args: impl IntoIterator<Item = std::ffi::OsString>) -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    let matches = Args::command().name(name).bin_name(name).get_matches_from(args);
    let args = match Args::from_arg_matches(&matches) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    let log_file = args.run.log_file.clone();
    if let Err(e) = shared::logging::init(log_file.as_deref()) {
        let f = log_file.as_deref().map_or(String::new(), |p| p.display().to_string());
        eprintln!("{name}: cannot open the log file '{f}': {e}");
        return ExitCode::from(2);
    }
    // A refusal goes to stderr, and into the log too when the log is a file.
    let refuse = |e: &dyn core::fmt::Display| {
        if log_file.is_some() {
            tracing::error!("{name}: {e}");
        }
        eprintln!("{name}: {e}");
    };
    let result = match args.command.unwrap_or(Command::Run) {
        Command::Run => {
            return match run_daemon(&args.run) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    refuse(&e);
                    ExitCode::from(exit_code(&e))
                }
            };
        }
        Command::Clean => {
            let ipc = file(&args.run.ipc_config, FileRef::default_ipc());
            shared::ipc::load_config(&ipc).map(|cfg| {
                let (alive, cleaned) = shared::ipc::scan_nodes(&cfg, "");
                println!("removed the resources of {cleaned} dead node(s); {} node(s) alive", alive.len());
                for (name, pid) in alive {
                    println!("  alive: {name} (pid {pid})");
                }
            })
        }
        Command::DryRun { trajectory, rate } => {
            let cell = match Cell::load(&file(&args.run.cell, FileRef::default_cell())) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("{name}: {e}");
                    return ExitCode::from(2);
                }
            };
            let text = match std::fs::read_to_string(&trajectory) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("executor: cannot read '{trajectory}': {e}");
                    return ExitCode::from(2);
                }
            };
            // The daemon's settings: the same duration bounds as ingest.
            let cfg = match ExecutorConfig::load(&file(&args.run.config, FileRef::default_executor())) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("{name}: {e}");
                    return ExitCode::from(2);
                }
            };
            return match crate::dry_run::dry_run(&text, &cell, cfg.duration_bounds(), rate) {
                Ok(r) => {
                    println!(
                        "trajectory accepted: {} joints, {:.3} s, {} cycles at {rate} Hz; evaluation {:.0} ns median, {:.0} ns p99 per cycle",
                        r.joints.len(),
                        r.duration_s,
                        r.cycles,
                        r.eval_median_ns,
                        r.eval_p99_ns
                    );
                    if r.stride > 1 {
                        println!(
                            "(every {}th cycle evaluated: at most {} per dry run)",
                            r.stride,
                            crate::dry_run::MAX_EVAL_CYCLES
                        );
                    }
                    println!("{:<24} {:>10} {:>10} {:>11} {:>11} {:>11}", "joint", "min", "max", "|q̇| peak", "limit", "|q̈| peak");
                    for j in &r.joints {
                        println!(
                            "{:<24} {:>10.4} {:>10.4} {:>11.4} {:>11.4} {:>11.4}",
                            j.name, j.min, j.max, j.speed, j.speed_limit, j.acceleration
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("{name}: {e}");
                    ExitCode::from(1)
                }
            };
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            refuse(&e);
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_process_takes_none_and_every_process_and_refuses_the_rest() {
        let parse = |v: &str| Args::try_parse_from(["executor", "--sim-process", v]).map(|a| a.run.sim_process);
        assert_eq!(parse("none").unwrap(), Some(ProcessArg(None)));
        for p in ProcessKind::ALL {
            assert_eq!(parse(p.name()).unwrap(), Some(ProcessArg(Some(p))));
        }
        let e = parse("polishing").unwrap_err().to_string();
        assert!(e.contains("'polishing'") && e.contains("--sim-process"), "{e}");
        assert!(e.contains("[possible values: none, sanding, scrubbing]"), "{e}");
        let a = Args::try_parse_from(["executor", "run", "--log-file", "out/x.log", "--run-for", "1"]).unwrap();
        assert_eq!(a.run.log_file.as_deref(), Some(std::path::Path::new("out/x.log")));
        assert!(matches!(a.command, Some(Command::Run)));
    }

    #[test]
    fn refusals_to_start_exit_2_failed_runs_1() {
        let ns = StartError::AlreadyRunning { namespace: "c".into(), pid: Some(7), lock: "/tmp/x.lock".into() };
        assert_eq!(exit_code(&ns), 2);
        assert_eq!(exit_code(&StartError::Panicked { thread: "loop" }), 1);
        let e = crate::config::ExecutorConfig {
            sim: crate::config::SimSection { speedup: 0.0, ..Default::default() },
            ..Default::default()
        };
        assert_eq!(exit_code(&StartError::Config(e.check().unwrap_err())), 2);
    }
}
