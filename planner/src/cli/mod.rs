//! The `planner` command line: argument parsing ([`Args`]), dispatch to the job layer, the
//! planners and the tools, and exit codes.
//!
//! Exit codes: 0 done; 1 a plan failed or the executor rejected or stopped what was sent;
//! 2 bad input (arguments, files, fields, protocol replies); 130 interrupted by SIGINT or
//! SIGTERM (what was measured is kept).
//!
//! The tools (`planner kin`, `planner ik`) read JSON on stdin and write JSON on stdout, so
//! other tools can drive them; errors go to stderr and name the request and field.

mod args;
pub mod ik;
pub mod kin;
pub mod learn;
pub mod p2p;
pub mod plan;
mod send;

use std::io::Read;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

pub use args::{Args, ChainArgs, Command, LearnArgs, LinkArgs};
use shared::ik::IkSettings;
use shared::kinematics::{Chain, RobotModel};

use crate::collision::spheres;
use crate::job::{Job, JobError};
use crate::job::{
    Progress, RunError, RunOptions, SessionError, SessionOptions, run_job, run_session, session_summary as summary,
    trial_progress_line,
};
use crate::link::{ConnectError, ConnectOptions, ExecError, ExecutorLauncher};

/// What kind of failure ended a command: decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// Arguments, files, fields or replies that cannot be used (exit code 2).
    BadInput,
    /// A plan failed, or the executor rejected or stopped what was sent (exit code 1).
    Failed,
    /// Interrupted by a signal (exit code 130).
    Interrupted,
}

impl Failure {
    /// The process exit code.
    pub fn exit_code(self) -> u8 {
        match self {
            Failure::Failed => 1,
            Failure::BadInput => 2,
            Failure::Interrupted => 130,
        }
    }
}

/// A command-line failure: its kind and the message for stderr.
#[derive(Debug, Clone, PartialEq)]
pub struct CliError {
    /// What kind of failure.
    pub kind: Failure,
    /// What to tell the user.
    pub message: String,
}

impl CliError {
    /// Bad input.
    pub fn bad(message: impl Into<String>) -> CliError {
        CliError { kind: Failure::BadInput, message: message.into() }
    }

    /// A failed plan or execution.
    pub fn failed(message: impl Into<String>) -> CliError {
        CliError { kind: Failure::Failed, message: message.into() }
    }

    /// Interrupted.
    pub fn interrupted(message: impl Into<String>) -> CliError {
        CliError { kind: Failure::Interrupted, message: message.into() }
    }
}

impl core::fmt::Display for CliError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.message)
    }
}

impl core::error::Error for CliError {}

impl From<JobError> for CliError {
    fn from(e: JobError) -> Self {
        match e {
            JobError::Config(_) | JobError::Io(_) => CliError::bad(e.to_string()),
            _ => CliError::failed(e.to_string()),
        }
    }
}

impl From<ConnectError> for CliError {
    fn from(e: ConnectError) -> Self {
        match e {
            ConnectError::Ipc(_) => CliError::bad(e.to_string()),
            _ => CliError::failed(e.to_string()),
        }
    }
}

impl From<ExecError> for CliError {
    fn from(e: ExecError) -> Self {
        match e {
            ExecError::Interrupted => CliError::interrupted(e.to_string()),
            _ => CliError::failed(e.to_string()),
        }
    }
}

impl From<RunError> for CliError {
    fn from(e: RunError) -> Self {
        match e {
            RunError::Plan(e) => e.into(),
            RunError::Connect(e) => e.into(),
            RunError::Exec(e) => e.into(),
            RunError::Io(..) => CliError::failed(e.to_string()),
        }
    }
}

impl From<SessionError> for CliError {
    fn from(e: SessionError) -> Self {
        let text = format!("learn: {e}");
        match e {
            SessionError::Config(_) | SessionError::Learn(_) => CliError::bad(text),
            SessionError::Connect(c) => CliError { kind: CliError::from(c).kind, message: text },
            SessionError::Interrupted => CliError::interrupted(text),
            _ => CliError::failed(text),
        }
    }
}

/// Writes `text` to `path` atomically ([`crate::files::write_atomic`]).
pub fn write_atomic(path: &std::path::Path, text: &str) -> Result<(), CliError> {
    crate::files::write_atomic(path, text).map_err(|e| CliError::failed(format!("{}: {e}", path.display())))
}

/// Loads a chain from a URDF file.
pub fn load_chain(urdf: &str, base: &str, tip: &str) -> Result<Chain, CliError> {
    let model = RobotModel::from_urdf_file(urdf).map_err(|e| CliError::bad(format!("{urdf}: {e}")))?;
    model.chain(base, tip).map_err(|e| CliError::bad(format!("{urdf}: {e}")))
}

/// Parses stdin as either a JSON array of values or a stream of values.
pub fn parse_requests(text: &str) -> Result<Vec<serde_json::Value>, CliError> {
    let mut out = Vec::new();
    let stream = serde_json::Deserializer::from_str(text).into_iter::<serde_json::Value>();
    for (i, v) in stream.enumerate() {
        let v = v.map_err(|e| CliError::bad(format!("stdin: value {i} is not valid JSON: {e}")))?;
        out.push(v);
    }
    // One array of requests (or an empty one) is the list itself; a lone array of numbers
    // is a single configuration.
    if out.len() == 1
        && let serde_json::Value::Array(items) = &out[0]
        && items.iter().all(|x| x.is_object() || x.is_array())
    {
        return Ok(items.clone());
    }
    Ok(out)
}

/// Reads a JSON array of finite numbers.
pub fn numbers(v: &serde_json::Value, what: &str) -> Result<Vec<f64>, CliError> {
    let arr = v.as_array().ok_or_else(|| CliError::bad(format!("{what}: expected an array of numbers")))?;
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| CliError::bad(format!("{what}[{i}]: {x} is not a finite number")))
        })
        .collect()
}

fn stdin() -> Result<String, CliError> {
    let mut s = String::new();
    std::io::stdin().read_to_string(&mut s).map_err(|e| CliError::bad(format!("stdin: {e}")))?;
    Ok(s)
}

/// A flag set by SIGINT or SIGTERM.
fn interrupt_flag() -> Result<Arc<AtomicBool>, CliError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag)).map_err(|e| CliError::failed(format!("signal handler: {e}")))?;
    }
    Ok(flag)
}

/// Runs the planner's command line as `name` (in messages and help), starting executors with
/// `launcher` when a command needs one and none runs; returns the exit code.
pub fn main(name: &'static str, launcher: ExecutorLauncher) -> ExitCode {
    main_from(name, std::env::args_os(), launcher)
}

/// [`main`] on `args` (the program name first).
pub fn main_from(name: &'static str, args: impl IntoIterator<Item = std::ffi::OsString>, launcher: ExecutorLauncher) -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    crate::logging::init_stderr();
    let matches = Args::command().name(name).bin_name(name).get_matches_from(args);
    let args = match Args::from_arg_matches(&matches) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    match run(args, &launcher) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::from(e.kind.exit_code())
        }
    }
}

impl LinkArgs {
    /// The connection settings, starting executors with `launcher` unless `no_spawn`.
    pub fn connect(
        &self,
        launcher: &ExecutorLauncher,
        no_spawn: bool,
        quiet: bool,
        log: Option<std::path::PathBuf>,
    ) -> ConnectOptions {
        ConnectOptions {
            namespace: self.namespace.clone(),
            ipc_config: self.ipc_config.clone(),
            no_spawn,
            quiet,
            launcher: launcher.clone(),
            log,
        }
    }
}

/// Runs one parsed command line.
pub fn run(args: Args, launcher: &ExecutorLauncher) -> Result<(), CliError> {
    let Some(command) = args.command else {
        // The main job: learn the default job's process on the simulated cell, both daemons as
        // separate processes, and report.
        return learn_on_cell(&LearnArgs::main_job(), launcher, crate::learn::Settings::default());
    };
    match command {
        Command::Kin { chain, joints } => {
            let chain = load_chain(&chain.urdf, &chain.base, &chain.tip)?;
            if joints {
                println!("{}", kin::joints(&chain));
            } else {
                println!("{}", kin::run(&chain, &stdin()?)?);
            }
        }
        Command::Ik { chain, max_restarts, tolerance, rng_seed } => {
            let chain = load_chain(&chain.urdf, &chain.base, &chain.tip)?;
            let settings = IkSettings {
                max_restarts,
                tol_position_m: tolerance,
                tol_orientation_rad: tolerance,
                seed: rng_seed,
                ..IkSettings::default()
            };
            println!("{}", ik::run(&chain, settings, &stdin()?)?);
        }
        Command::P2p { request, out, batch } => match request {
            Some(path) => p2p::request(&path, out.as_deref())?,
            None if batch => p2p::batch()?,
            None => return Err(CliError::bad("p2p: give --request REQ.json or --batch")),
        },
        Command::P2pBench { suite, runs, time_limit_s, quick, tables, out } => {
            let opts = crate::p2p::bench::BenchOptions { suite: suite.into(), runs, time_limit_s, quick, tables };
            let report = crate::p2p::bench::run(&opts, &mut |l| eprintln!("{l}")).map_err(CliError::bad)?;
            print!("{report}");
            if let Some(path) = out {
                std::fs::write(&path, &report).map_err(|e| CliError::failed(format!("{path}: {e}")))?;
            }
        }
        Command::Srdf { chain, samples, out } => {
            let text = p2p::srdf(&chain.urdf, &chain.base, &chain.tip, samples)?;
            match out {
                Some(path) => std::fs::write(&path, text).map_err(|e| CliError::failed(format!("{path}: {e}")))?,
                None => print!("{text}"),
            }
        }
        Command::Spheres { urdf, out } => {
            let model = RobotModel::from_urdf_file(&urdf).map_err(|e| CliError::bad(format!("{urdf}: {e}")))?;
            let set =
                spheres::generate(&model, &shared::embedded::FileRef::disk(&urdf)).map_err(|e| CliError::bad(e.to_string()))?;
            let text = set.to_toml(&urdf);
            match out {
                Some(path) => std::fs::write(&path, text).map_err(|e| CliError::failed(format!("{path}: {e}")))?,
                None => print!("{text}"),
            }
        }
        Command::Run { job, job_file, out, quiet, plan_only, no_spawn, link } => {
            run_raster(job_file.or(job), out, quiet, plan_only, no_spawn, &link, launcher)?
        }
        Command::Send { file, start, no_wait, approach, scenario, cell, link } => {
            send::send(&file, start.as_deref(), no_wait, approach, scenario.as_deref(), cell.as_deref(), &link)?
        }
        Command::Plan { scenario, embedded, out, report, progress, time_limit, baselines, collision_model } => {
            let a = plan::PlanArgs {
                scenario: scenario.as_deref(),
                embedded: embedded.as_deref(),
                out: out.as_deref(),
                report: report.as_deref(),
                progress,
                time_limit_s: time_limit,
                baselines,
                collision_model,
            };
            let (p, report_path) = plan::run_plan(&a)?;
            println!("{}", plan::summary(&p.report));
            println!("report: {}", report_path.display());
        }
        Command::Bench { scenarios, runs, out, list, spheres } => {
            if list {
                for s in plan::embedded_scenarios() {
                    println!("{s}");
                }
            } else {
                if runs == 0 {
                    return Err(CliError::bad("--runs must be at least 1"));
                }
                plan::run_bench(&scenarios, runs, std::path::Path::new(&out), spheres)?;
                println!("{}", std::fs::read_to_string(std::path::Path::new(&out).join("bench.md")).unwrap_or_default());
            }
        }
        Command::Learn(l) => {
            let mut settings = crate::learn::Settings::default();
            settings.gp.kernel = l.kernel;
            if let Some(d) = l.diagonal {
                settings.diagonal = d;
            }
            settings.keep_worse = l.keep_worse;
            settings.stop = l.stop;
            settings.design = l.design;
            if l.ask_tell {
                let spec = l.spec.ok_or_else(|| CliError::bad("learn --ask-tell needs --spec SPEC.json"))?;
                learn::ask_tell(std::path::Path::new(&spec), l.store.as_deref().map(std::path::Path::new), l.fresh, settings)?;
            } else if l.bench {
                let out = std::path::Path::new(&l.out);
                println!("{}", learn::run_bench(&l.problems, l.seeds.unwrap_or(10), l.threads, out, &settings)?);
            } else if l.closed_loop.is_some() {
                learn_on_cell(&l, launcher, settings)?;
            } else {
                return Err(CliError::bad(
                    "learn: choose a mode: --ask-tell --spec SPEC.json, --bench or --closed-loop sanding|scrubbing",
                ));
            }
        }
    }
    Ok(())
}

/// `planner run`: plan the raster job (default: the embedded one) and execute it.
fn run_raster(
    job: Option<String>,
    out: Option<String>,
    quiet: bool,
    plan_only: bool,
    no_spawn: bool,
    link: &LinkArgs,
    launcher: &ExecutorLauncher,
) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let job = Job::load_or_default(job.as_deref())?;
    if !quiet {
        eprintln!("planning {} on cell '{}' ({} joints)", job.file.display(), job.cell.config.name, job.cell.ensemble.dof());
    }
    let out_dir = std::path::PathBuf::from(out.unwrap_or_else(|| job.config.output.dir.clone()));
    let opts = RunOptions {
        out_dir: Some(out_dir.clone()),
        plan_only,
        connect: link.connect(launcher, no_spawn, quiet, Some(out_dir.join("executor.log"))),
        executor_timeout_s: link.executor_timeout,
        await_measurement_s: link.await_measurement,
        progress: !quiet,
    };
    // One self-overwriting progress line on a terminal, plain lines otherwise.
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut progress = |msg: &str| {
        if quiet {
        } else if tty {
            eprint!("\r\x1b[2K  {msg}");
        } else {
            eprintln!("  {msg}");
        }
    };
    let flag = Arc::clone(&interrupted);
    let is_interrupted = move || flag.load(Ordering::Relaxed);
    // The plan is reported before the robot moves.
    let mut on_planned = |planned: &crate::job::Planned, files: &[std::path::PathBuf]| {
        if tty && !quiet {
            eprintln!();
        }
        println!("{}", crate::job::raster_summary(&planned.report));
        println!("wrote {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" and "));
    };
    let outcome = run_job(&job, &opts, &is_interrupted, &mut progress, &mut on_planned)?;
    if let Some(r) = &outcome.executed {
        println!("{}", crate::job::execution_summary(r));
        println!("wrote {}", outcome.files.last().map(|f| f.display().to_string()).unwrap_or_default());
    }
    Ok(())
}

/// A learning session on the cell: the main job, and `planner learn --closed-loop`.
fn learn_on_cell(l: &LearnArgs, launcher: &ExecutorLauncher, settings: crate::learn::Settings) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let job = Job::load_or_default(l.job.as_deref())?;
    let out_dir = std::path::PathBuf::from(&l.out);
    let connect = l.link.connect(launcher, l.no_spawn, false, Some(out_dir.join("executor.log")));
    let mut opts = SessionOptions::of_job(&job, connect);
    opts.process = l.closed_loop.unwrap_or(opts.process);
    opts.budget = l.budget.unwrap_or(opts.budget);
    opts.speedup = l.speedup.unwrap_or(opts.speedup);
    opts.seed = l.seed;
    opts.store = l.store.as_ref().map(std::path::PathBuf::from);
    opts.fresh = l.fresh;
    opts.out_dir = out_dir;
    opts.confirm = l.confirm;
    opts.executor_timeout_s = l.link.executor_timeout;
    opts.settings = settings;
    let problem = crate::job::ProcessProblem::from_config(opts.process, &job.config.learn).map_err(CliError::bad)?;
    let flag = Arc::clone(&interrupted);
    let is_interrupted = move || flag.load(Ordering::Relaxed);
    let store_path = opts.store_path();
    let mut progress = |p: Progress<'_>| match p {
        Progress::Resumed(n, path) => eprintln!("learn: resuming from {n} trials in {}", path.display()),
        Progress::Repaired(what, path) => eprintln!("learn: warning: {}: {what}", path.display()),
        Progress::Trial(r, e, budget, best) => eprintln!("{}", trial_progress_line(&problem, r, e, budget, best)),
        Progress::Confirming(trial, n, false) => eprintln!("learn: confirming trial {trial}'s parameters on {n} fresh patches"),
        Progress::Confirming(trial, _, true) => {
            eprintln!("learn: the confirmation of trial {trial} was kept from an earlier run")
        }
        Progress::Confirmed(r) => {
            eprintln!("learn: confirmation trial {} measured: {}", r.trial_id, crate::job::outcome_text(&problem, &r.measurement))
        }
    };
    let (report, files) = run_session(&job, &opts, &is_interrupted, &mut progress).map_err(|e| {
        let mut c = CliError::from(e);
        c.message.push_str(&format!(" (trials so far are kept in {})", store_path.display()));
        c
    })?;
    println!("{}", summary(&report, &files));
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;
    use crate::job::config::tests::{BAD, job_with};

    /// A bad job field ends `planner run` and `planner learn --closed-loop` with exit code 2
    /// before anything is planned or an executor is started: the launcher here would leave a
    /// marker file if it were ever started.
    #[test]
    fn a_bad_job_field_exits_2_without_starting_an_executor() {
        let dir = std::env::temp_dir().join(format!("fcell-cli-badjob-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let marker = dir.join("executor-started");
        let launcher = ExecutorLauncher {
            program: "/bin/sh".into(),
            prefix: vec!["-c".into(), format!("touch '{}'", marker.display()).into(), "sh".into()],
        };
        for (i, (key, value, expect)) in BAD.iter().enumerate().filter(|(_, b)| b.0.starts_with("process.")) {
            let job = job_with(&format!("cli{i}"), key, value);
            let job = job.to_str().unwrap();
            let out = dir.join("out");
            let out = out.to_str().unwrap();
            for argv in [
                vec!["planner", "run", job, "--out", out, "--quiet"],
                vec!["planner", "learn", "--closed-loop", "sanding", "--job", job, "--out", out],
            ] {
                let args = Args::try_parse_from(&argv).unwrap();
                let e = run(args, &launcher).err().unwrap_or_else(|| panic!("{argv:?} ran"));
                assert_eq!(e.kind.exit_code(), 2, "{argv:?}: {e}");
                assert!(e.to_string().contains(expect), "{argv:?}: {e}");
                assert!(!marker.exists(), "{argv:?} started an executor");
            }
        }
        // The marker launcher does start when asked: the check above can fail.
        std::process::Command::new(&launcher.program).args(&launcher.prefix).status().unwrap();
        assert!(marker.exists());
    }
}
