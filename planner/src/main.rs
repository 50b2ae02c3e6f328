//! `planner`: plans jobs into joint trajectories, learns process parameters and debugs
//! robot models.
//!
//! With no arguments it runs the main job: learning the process parameters the default job's
//! `[learn]` names (sanding) on the simulated bi-manual cell (`learn --closed-loop sanding`),
//! with an executor started as a separate process. `planner run` plans and executes the
//! embedded default raster job.

use std::io::Read;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Parser, Subcommand};
use planner::cli::{self, CliError};
use planner::collision::spheres;
use planner::execute::{ExecOptions, execute};
use planner::job::{Job, plan_raster};
use planner::link::Link;
use shared::embedded::FileRef;
use shared::ik::IkSettings;
use shared::kinematics::RobotModel;

#[derive(Parser)]
#[command(
    name = "planner",
    version,
    about = "Plans joint trajectories for the finishing cell, learns its process parameters and debugs robot models. With no command: learn the sanding parameters on the simulated cell (the main job).",
    long_about = None
)]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
}

// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Plan a job (default: the embedded bi-manual sanding job) and write the trajectory.
    Run {
        /// Job file (TOML); omit for the embedded default.
        job: Option<String>,
        /// Output folder (overrides the job's `output.dir`).
        #[arg(long)]
        out: Option<String>,
        /// No progress lines on stderr.
        #[arg(long)]
        quiet: bool,
        /// Only plan and write the files; do not execute.
        #[arg(long)]
        plan_only: bool,
        /// Never start an executor; wait for one (two-terminal use).
        #[arg(long)]
        no_spawn: bool,
        #[command(flatten)]
        link: LinkArgs,
    },
    /// Send a trajectory file to the executor and report whether it was accepted and finished.
    Send {
        /// Trajectory file (JSON, as written by `planner run`).
        file: String,
        /// Start policy: now, queued, blend:SECONDS.
        #[arg(long, default_value = "now")]
        start: String,
        /// Return once accepted instead of waiting for the end. Heartbeats end with this
        /// process: an executor with `stale_policy = "stop"` (the default) then stops the
        /// motion after `heartbeat_timeout_s` if a planner had been beating before.
        #[arg(long)]
        no_wait: bool,
        /// First move from where the robot is to the trajectory's start (a joint-space move
        /// at a quarter of the speed limits, not collision-checked), then run the trajectory
        /// queued behind it. For files from `planner plan`, which start wherever the path starts.
        #[arg(long)]
        approach: bool,
        /// The cell the executor runs (TOML): namespace and speed limits; default: the
        /// embedded bi-manual cell.
        #[arg(long)]
        cell: Option<String>,
        #[command(flatten)]
        link: LinkArgs,
    },
    /// Plan a path-constrained trajectory for a scenario (chapter 4) and write it with a report.
    Plan {
        /// Scenario file (TOML, docs/SCENARIOS.md); default: the embedded bi-manual raster.
        #[arg(long)]
        scenario: Option<String>,
        /// An embedded scenario by repository path (see `planner bench --list`).
        #[arg(long, hide = true)]
        embedded: Option<String>,
        /// Trajectory file to write (default: out/<scenario name>.traj.json).
        #[arg(long)]
        out: Option<String>,
        /// Report file (default: next to the trajectory, .report.json).
        #[arg(long)]
        report: Option<String>,
        /// Progress lines on stderr.
        #[arg(long)]
        progress: bool,
        /// Override the scenario's solver.time_limit_s (s).
        #[arg(long)]
        time_limit: Option<f64>,
        /// Also run the baselines (IK + linear, IK + spline, single stage) into the report.
        #[arg(long)]
        baselines: bool,
        /// Override the scenario's collision.model: exact or spheres.
        #[arg(long)]
        collision_model: Option<String>,
    },
    /// Bench the path-constrained planner on every scenario (median of --runs solves, with the
    /// baselines and peak memory); writes bench.json and bench.md.
    Bench {
        /// Scenario files (default: every embedded scenario).
        scenarios: Vec<String>,
        /// Solves per scenario.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Output folder.
        #[arg(long, default_value = "out/pathcon")]
        out: String,
        /// List the embedded scenarios and exit.
        #[arg(long)]
        list: bool,
        /// Use the sphere sets (eq 4.17) inside the optimiser instead of exact distances.
        #[arg(long)]
        spheres: bool,
    },
    /// Run the executor daemon in this process (used by `planner run` to start one).
    #[command(name = "__executor", hide = true)]
    Executor(executor::cli::RunArgs),
    /// Forward kinematics: reads a JSON array of joint configurations on stdin and prints
    /// [{"T": 4x4 row-major, "J": 6xN, linear rows first, base axes}, ...].
    Kin {
        #[command(flatten)]
        chain: ChainArgs,
        /// Print the chain's joints (names, types, limits) instead; reads nothing.
        #[arg(long)]
        joints: bool,
    },
    /// Inverse kinematics: reads {"target": 4x4, "seed": [..]} objects on stdin (optional
    /// "position" / "orientation" match) and prints solutions with residuals.
    Ik {
        #[command(flatten)]
        chain: ChainArgs,
        /// Random restarts after the seeded attempt.
        #[arg(long, default_value_t = 60)]
        max_restarts: usize,
        /// Position tolerance (m) and orientation tolerance (rad).
        #[arg(long, default_value_t = 1e-9)]
        tolerance: f64,
        /// Seed of the restart generator.
        #[arg(long, default_value_t = 1)]
        rng_seed: u64,
    },
    /// Generate the sphere set of a URDF's collision elements, primitives and meshes (TOML).
    Spheres {
        /// URDF file.
        #[arg(long)]
        urdf: String,
        /// Write to this file instead of stdout.
        #[arg(long)]
        out: Option<String>,
    },
    /// Learn process parameters with few experiments (chapter 7): drive any experiment over
    /// stdin/stdout (--ask-tell), or score the learner on the test problems TP1–TP16 (--bench).
    Learn {
        /// Drive experiments over stdin/stdout, one JSON object per line (needs --spec).
        #[arg(long, conflicts_with = "bench")]
        ask_tell: bool,
        /// The problem: {"lower":[..],"upper":[..],"n_constraints":k,"budget":N,"seed":s}.
        #[arg(long, requires = "ask_tell")]
        spec: Option<String>,
        /// Experiment file (JSON lines; default: SPEC.experiments.jsonl next to the spec, or
        /// OUT/closed-loop-PROCESS.experiments.jsonl). An existing file is resumed.
        #[arg(long)]
        store: Option<String>,
        /// Start over: move an existing experiment file aside (to FILE.old).
        #[arg(long)]
        fresh: bool,
        /// Score the learner on TP1–TP16 against random search and a grid.
        #[arg(long)]
        bench: bool,
        /// Learn on the simulated process (sanding or scrubbing), scored against a dense grid.
        #[arg(long, conflicts_with_all = ["bench", "ask_tell"])]
        sim_process: Option<String>,
        /// Learn with trials on the executor: the closed loop across processes (sanding or
        /// scrubbing).
        /// Starts a simulating executor unless one runs (or --no-spawn).
        #[arg(long, conflicts_with_all = ["bench", "ask_tell", "sim_process"])]
        closed_loop: Option<String>,
        /// Simulated time per wall time of the executor started for --closed-loop (default:
        /// the job's learn.speedup).
        #[arg(long)]
        speedup: Option<f64>,
        /// Seed of the learner's random choices (--closed-loop, --ask-tell uses the spec's).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// After --closed-loop, run the parameters found again on this many fresh patches and
        /// report how many meet the constraints (0: do not).
        #[arg(long, default_value_t = CONFIRM_TRIALS)]
        confirm: usize,
        /// Never start an executor; wait for one (--closed-loop).
        #[arg(long)]
        no_spawn: bool,
        #[command(flatten)]
        link: LinkArgs,
        /// Trials (--closed-loop: default the job's learn.budget; --sim-process: per seed,
        /// default 100).
        #[arg(long)]
        budget: Option<usize>,
        /// Run single trials of --sim-process at this point (comma-separated, the process's
        /// parameter order) on --seeds patches, print each measurement, and stop.
        #[arg(long, value_delimiter = ',', requires = "sim_process")]
        try_point: Vec<f64>,
        /// What runs the trials of --sim-process: "cell" (the executor's controller and
        /// simulator, in this process) or "reference" (the process model's own trials).
        #[arg(long, default_value = "cell")]
        trials: String,
        /// Grid levels per axis (--sim-process).
        #[arg(long, default_value_t = 6)]
        grid_levels: usize,
        /// Problems to run (comma-separated, default all).
        #[arg(long, value_delimiter = ',', requires = "bench")]
        problems: Vec<String>,
        /// Seeds per problem and method (--bench: default 10; --sim-process: default 5).
        #[arg(long)]
        seeds: Option<usize>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Output folder of the benchmark.
        #[arg(long, default_value = "out/learn")]
        out: String,
        /// GP kernel: matern52 (default) or squared_exp.
        #[arg(long, default_value = "matern52")]
        kernel: String,
        /// Diagonal neighbours per tested point (0: the chapter's axis neighbours only).
        #[arg(long)]
        diagonal: Option<usize>,
        /// Keep candidates worse than the best point in the ranking (the literal reading).
        #[arg(long)]
        keep_worse: bool,
    },
}

/// How to reach the executor.
#[derive(clap::Args, Clone)]
struct LinkArgs {
    /// Service namespace (default: the cell's name).
    #[arg(long)]
    namespace: Option<String>,
    /// iceoryx2 settings (TOML); default: the embedded configs/iceoryx2.toml.
    #[arg(long)]
    ipc_config: Option<String>,
    /// How long to wait for an executor (s).
    #[arg(long, default_value_t = 15.0)]
    executor_timeout: f64,
    /// After the retreat, wait up to this long (s) for the trial's measurement from an
    /// executor that simulates a process (`executor --sim-process sanding`).
    #[arg(long, default_value_t = 0.0)]
    await_measurement: f64,
}

impl LinkArgs {
    fn ipc(&self) -> Result<iceoryx2::config::Config, CliError> {
        let f = self.ipc_config.as_ref().map_or_else(FileRef::default_ipc, FileRef::disk);
        shared::ipc::load_config(&f).map_err(|e| CliError(e.to_string()))
    }
}

/// The chain a tool works on.
#[derive(clap::Args)]
struct ChainArgs {
    /// URDF file.
    #[arg(long)]
    urdf: String,
    /// Base frame (link name).
    #[arg(long)]
    base: String,
    /// Tip frame (link name).
    #[arg(long)]
    tip: String,
}

impl ChainArgs {
    fn load(&self) -> Result<shared::kinematics::Chain, CliError> {
        cli::load_chain(&self.urdf, &self.base, &self.tip)
    }
}

fn stdin() -> Result<String, CliError> {
    let mut s = String::new();
    std::io::stdin().read_to_string(&mut s).map_err(|e| CliError(format!("stdin: {e}")))?;
    Ok(s)
}

fn run(args: Args) -> Result<(), CliError> {
    let Some(command) = args.command else {
        // The main job: learn the sanding parameters on the simulated cell, both daemons as
        // separate processes, and report.
        let link = LinkArgs { namespace: None, ipc_config: None, executor_timeout: 15.0, await_measurement: 0.0 };
        let job = Job::load(FileRef::default_job()).map_err(|e| CliError(e.to_string()))?;
        let learn = job.config.learn.clone();
        return closed_loop(
            job,
            &learn.process,
            learn.budget,
            0,
            learn.speedup,
            None,
            false,
            "out/learn",
            false,
            &link,
            planner::learn::Settings::default(),
            CONFIRM_TRIALS,
        );
    };
    match command {
        Command::Kin { chain, joints } => {
            let chain = chain.load()?;
            if joints {
                println!("{}", cli::kin::joints(&chain));
            } else {
                println!("{}", cli::kin::run(&chain, &stdin()?)?);
            }
        }
        Command::Ik { chain, max_restarts, tolerance, rng_seed } => {
            let chain = chain.load()?;
            let settings = IkSettings {
                max_restarts,
                tol_position_m: tolerance,
                tol_orientation_rad: tolerance,
                seed: rng_seed,
                ..IkSettings::default()
            };
            println!("{}", cli::ik::run(&chain, settings, &stdin()?)?);
        }
        Command::Spheres { urdf, out } => {
            let model = RobotModel::from_urdf_file(&urdf).map_err(|e| CliError(format!("{urdf}: {e}")))?;
            let set = spheres::generate(&model, &shared::embedded::FileRef::disk(&urdf)).map_err(|e| CliError(e.to_string()))?;
            let text = set.to_toml(&urdf);
            match out {
                Some(path) => std::fs::write(&path, text).map_err(|e| CliError(format!("{path}: {e}")))?,
                None => print!("{text}"),
            }
        }
        Command::Run { job, out, quiet, plan_only, no_spawn, link } => run_job(job, out, quiet, plan_only, no_spawn, &link)?,
        Command::Send { file, start, no_wait, approach, cell, link } => {
            send(&file, &start, no_wait, approach, cell.as_deref(), &link)?
        }
        Command::Plan { scenario, embedded, out, report, progress, time_limit, baselines, collision_model } => {
            let args = cli::plan::PlanArgs {
                scenario: scenario.as_deref(),
                embedded: embedded.as_deref(),
                out: out.as_deref(),
                report: report.as_deref(),
                progress,
                time_limit_s: time_limit,
                baselines,
                collision_model: collision_model.as_deref(),
            };
            let (p, report_path) = cli::plan::run_plan(&args)?;
            println!("{}", cli::plan::summary(&p.report));
            println!("report: {}", report_path.display());
        }
        Command::Bench { scenarios, runs, out, list, spheres } => {
            if list {
                for s in cli::plan::embedded_scenarios() {
                    println!("{s}");
                }
            } else {
                if runs == 0 {
                    return Err(CliError("--runs must be at least 1".into()));
                }
                cli::plan::run_bench(&scenarios, runs, std::path::Path::new(&out), spheres)?;
                println!("{}", std::fs::read_to_string(std::path::Path::new(&out).join("bench.md")).unwrap_or_default());
            }
        }
        Command::Learn {
            ask_tell,
            spec,
            store,
            fresh,
            bench,
            sim_process,
            closed_loop: closed,
            speedup,
            seed,
            confirm,
            no_spawn,
            link,
            budget,
            try_point,
            trials,
            grid_levels,
            problems,
            seeds,
            threads,
            out,
            kernel,
            diagonal,
            keep_worse,
        } => {
            let mut settings = planner::learn::Settings::default();
            settings.gp.kernel = planner::learn::gp::Kernel::from_name(&kernel)
                .ok_or_else(|| CliError(format!("--kernel: unknown kernel `{kernel}` (matern52, squared_exp)")))?;
            if let Some(d) = diagonal {
                settings.diagonal = d;
            }
            settings.keep_worse = keep_worse;
            if ask_tell {
                let spec = spec.ok_or_else(|| CliError("learn --ask-tell needs --spec SPEC.json".into()))?;
                cli::learn::ask_tell(std::path::Path::new(&spec), store.as_deref().map(std::path::Path::new), fresh, settings)?;
            } else if bench {
                println!(
                    "{}",
                    cli::learn::run_bench(&problems, seeds.unwrap_or(10), threads, std::path::Path::new(&out), &settings)?
                );
            } else if let Some(p) = closed {
                let job = Job::load(FileRef::default_job()).map_err(|e| CliError(e.to_string()))?;
                let (b, k) = (budget.unwrap_or(job.config.learn.budget), speedup.unwrap_or(job.config.learn.speedup));
                closed_loop(job, &p, b, seed, k, store, fresh, &out, no_spawn, &link, settings, confirm)?;
            } else if let Some(p) = sim_process.as_ref().filter(|_| !try_point.is_empty()) {
                cli::learn::try_point(p, &trials, &try_point, seeds.unwrap_or(3))?;
            } else if let Some(p) = sim_process {
                let md = cli::learn::sim_process(
                    &p,
                    &trials,
                    seeds.unwrap_or(5),
                    budget.unwrap_or(100),
                    grid_levels,
                    threads,
                    std::path::Path::new(&out),
                    fresh,
                    &settings,
                )?;
                println!("{md}");
            } else {
                return Err(CliError(
                    "learn: choose a mode: --ask-tell --spec SPEC.json, --bench, --sim-process sanding|scrubbing or --closed-loop sanding|scrubbing".into(),
                ));
            }
        }
        Command::Executor(args) => executor::cli::run_daemon(&args).map_err(CliError)?,
    }
    Ok(())
}

fn interrupt_flag() -> Result<Arc<AtomicBool>, CliError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag)).map_err(|e| CliError(format!("signal handler: {e}")))?;
    }
    Ok(flag)
}

/// Starts the executor daemon as a child process of this binary, with `extra` arguments,
/// tied to our lifetime through its standard input.
fn spawn_executor_with(job: &Job, namespace: &str, link: &LinkArgs, extra: &[&str]) -> Result<std::process::Child, CliError> {
    let exe = std::env::current_exe().map_err(|e| CliError(format!("locate this binary: {e}")))?;
    let mut cmd = std::process::Command::new(exe);
    cmd.args(["__executor", "--namespace", namespace, "--no-status", "--stdin-lifetime"]);
    cmd.args(extra);
    let cell = job.file.relative(&job.config.cell);
    if cell.source == shared::embedded::Source::Disk {
        cmd.arg("--cell").arg(&cell.path);
    }
    if let Some(i) = &link.ipc_config {
        cmd.args(["--ipc-config", i]);
    }
    cmd.stdin(std::process::Stdio::piped());
    cmd.spawn().map_err(|e| CliError(format!("start the executor: {e}")))
}

/// The link to the job's cell: to an executor already serving it, or to one started as a
/// child with `extra` arguments (`how` ends the start message), or — with `no_spawn` —
/// waiting for one (`note` ends the message about a running one).
fn connect_executor(
    job: &Job,
    link_args: &LinkArgs,
    no_spawn: bool,
    quiet: bool,
    extra: &[&str],
    how: &str,
    note: &str,
) -> Result<(Link, Option<std::process::Child>), CliError> {
    let namespace = link_args.namespace.clone().unwrap_or_else(|| job.cell.config.name.clone());
    let ipc = link_args.ipc()?;
    let link = Link::connect(&ipc, &namespace, "planner").map_err(|e| CliError(e.to_string()))?;
    let t0 = std::time::Instant::now();
    while link.executors() == 0 && t0.elapsed() < std::time::Duration::from_millis(300) {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let mut child = None;
    if link.executors() == 0 {
        if no_spawn {
            let hint: Vec<&str> = std::iter::once("executor").chain(extra.iter().copied()).collect();
            eprintln!("waiting for an executor on cell/{namespace}/* (start one with `{}`)", hint.join(" "));
        } else {
            if !quiet {
                eprintln!("starting an executor for cell/{namespace}/* (separate process{how})");
            }
            child = Some(spawn_executor_with(job, &namespace, link_args, extra)?);
        }
    } else if !quiet {
        eprintln!("using the executor running on cell/{namespace}/*{note}");
    }
    Ok((link, child))
}

/// Asks a spawned executor to stop (closing its stdin) and waits up to 5 s, then kills it.
fn stop_child(mut c: std::process::Child) {
    drop(c.stdin.take());
    let t = std::time::Instant::now();
    while t.elapsed() < std::time::Duration::from_secs(5) {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
}

/// `planner learn --closed-loop PROCESS`: the learner's experiments as trials on the
/// executor (planner::learn::cell), persisted and resumable.
#[allow(clippy::too_many_arguments)]
fn closed_loop(
    job: Job,
    process: &str,
    budget: usize,
    seed: u64,
    speedup: f64,
    store: Option<String>,
    fresh: bool,
    out: &str,
    no_spawn: bool,
    link_args: &LinkArgs,
    settings: planner::learn::Settings,
    confirm: usize,
) -> Result<(), CliError> {
    use planner::learn::Oracle as _;
    use planner::learn::cell::{CellOracle, FIRST_TRIAL, TrialRecord};
    use planner::learn::learner::{self, Event};
    use planner::learn::process::{Process, ProcessProblem};
    use planner::learn::store::Store;
    let started = std::time::Instant::now();
    let interrupted = interrupt_flag()?;
    let kind = Process::from_name(process)
        .ok_or_else(|| CliError(format!("--closed-loop: unknown process `{process}` (sanding, scrubbing)")))?;
    let problem = ProcessProblem::from_config(kind, &job.config.learn).map_err(CliError)?;
    if !(1.0..=100.0).contains(&speedup) {
        return Err(CliError(format!("--speedup {speedup} must lie in [1, 100]")));
    }
    let out_dir = std::path::PathBuf::from(out);
    let store_path =
        store.map(std::path::PathBuf::from).unwrap_or_else(|| out_dir.join(format!("closed-loop-{process}.experiments.jsonl")));
    let confirm_path = out_dir.join(format!("closed-loop-{process}.confirmation.json"));
    let spec = problem.spec(budget, seed);
    let opened = Store::open(&store_path, &spec, fresh).map_err(|e| CliError(e.to_string()))?;
    let mut store = opened.store;
    let resumed = opened.experiments.len();
    if resumed > 0 {
        eprintln!("learn: resuming from {resumed} trials in {}", store_path.display());
    }
    let k = format!("{speedup}");
    let extra = ["--sim-process", process, "--sim-speedup", &k];
    let (mut link, child) = connect_executor(
        &job,
        link_args,
        no_spawn,
        false,
        &extra,
        &format!(", simulated {process}, {speedup}x real time"),
        &format!(" (it must measure the trials: --sim-process {process} on a simulator)"),
    )?;
    let opts = ExecOptions { executor_timeout_s: link_args.executor_timeout, progress: false, await_measurement_s: 10.0 };
    let flag = Arc::clone(&interrupted);
    let is_interrupted = move || flag.load(Ordering::Relaxed);
    let mut on_trial = |r: &TrialRecord| eprintln!("learn: {}", planner::learn::report::trial_line(&problem, r));
    let mut learner = planner::learn::Learner::new(spec, settings).map_err(|e| CliError(e.to_string()))?;
    let result = {
        let mut oracle =
            CellOracle::new(&problem, job, &mut link, opts, &is_interrupted, FIRST_TRIAL + resumed as u64, &mut on_trial)
                .map_err(|e| CliError(e.to_string()))?;
        let r = learner::run(&mut learner, &mut oracle, opened.experiments, &mut |e| store.append(e), &mut |l, ev| {
            if let Event::Ran(e) = ev {
                let best =
                    l.best().map(|b| format!("{:.4} (trial {})", b.f, b.index + 1)).unwrap_or_else(|| "none feasible".into());
                eprintln!(
                    "learn: {}/{budget} ({:?}) f = {:.4} {} | best {best}",
                    e.index + 1,
                    e.phase,
                    e.f,
                    if e.feasible { "feasible" } else { "infeasible" }
                );
            }
        });
        // Confirm the parameters found on fresh patches: one trial is one patch's luck.
        let r = r.and_then(|reason| {
            let Some(b) = learner.best().cloned().filter(|_| confirm > 0 && !is_interrupted()) else {
                return Ok((reason, None));
            };
            if let Some(c) = read_confirmation(&confirm_path, &b.point, confirm) {
                eprintln!("learn: confirmation of trial {} from {}", b.index + 1, confirm_path.display());
                return Ok((reason, Some(c)));
            }
            eprintln!("learn: confirming trial {}'s parameters on {confirm} fresh patches", b.index + 1);
            let first = oracle.trials.len();
            for _ in 0..confirm {
                oracle.experiment(&b.point)?;
            }
            let trials = oracle.trials[first..].to_vec();
            let c = serde_json::json!({"point": b.point, "trials": trials});
            write_json(&confirm_path, &c).map_err(|e| planner::learn::LearnError::Oracle(e.0))?;
            Ok((reason, Some(trials)))
        });
        r.map(|(reason, confirmation)| (reason, oracle.trials, confirmation))
    };
    drop(link);
    if let Some(c) = child {
        stop_child(c);
    }
    let (reason, trials, confirmation) =
        result.map_err(|e| CliError(format!("learn: {e} (trials so far are kept in {})", store_path.display())))?;
    let confirmed: Vec<(bool, String)> = confirmation
        .iter()
        .flatten()
        .map(|t| (t.g.iter().all(|v| *v >= 0.0), planner::learn::report::outcome_text(&problem, &t.measurement)))
        .collect();
    let best = learner.best().cloned();
    let report = serde_json::json!({
        "process": process,
        "problem": problem,
        "stop": reason.label(),
        "experiments": learner.experiments().len(),
        "resumed": resumed,
        "best": best.as_ref().map(|b| serde_json::json!({"point": b.point, "f": b.f, "trial": b.index + 1})),
        "trials_this_run": trials,
        "confirmation": confirmation.as_ref().zip(best.as_ref()).map(|(t, b)| serde_json::json!({"point": b.point, "trials": t})),
        "store": store_path.display().to_string(),
    });
    let report_path = out_dir.join(format!("closed-loop-{process}.json"));
    write_json(&report_path, &report)?;
    let title = format!("Learning {process} parameters on the cell: {} trials", learner.experiments().len());
    let svg_path = out_dir.join(format!("closed-loop-{process}.svg"));
    cli::write_atomic(&svg_path, &planner::learn::report::convergence_svg(learner.experiments(), &title))?;
    let md_path = out_dir.join(format!("closed-loop-{process}.md"));
    cli::write_atomic(
        &md_path,
        &planner::learn::report::run_markdown(
            &problem,
            learner.experiments(),
            &reason.label(),
            started.elapsed().as_secs_f64(),
            &confirmed,
        ),
    )?;
    match &best {
        Some(b) => println!(
            "learned {process}: best f = {:.4} at {} (trial {} of {}); {}",
            b.f,
            planner::learn::report::point_text(&problem, &b.point),
            b.index + 1,
            learner.experiments().len(),
            reason.label()
        ),
        None => println!("learned {process}: no feasible trial in {} ({})", learner.experiments().len(), reason.label()),
    }
    if !confirmed.is_empty() {
        let ok = confirmed.iter().filter(|c| c.0).count();
        let what: Vec<&str> = confirmed.iter().map(|c| c.1.as_str()).collect();
        println!("confirmed on {ok} of {} fresh patches: {}", confirmed.len(), what.join("; "));
    }
    println!("wrote {}, {}, {} and {}", md_path.display(), svg_path.display(), report_path.display(), store_path.display());
    Ok(())
}

/// Fresh-patch trials that confirm the main job's result.
const CONFIRM_TRIALS: usize = 3;

/// A confirmation written by an earlier run for the same point and count, if readable.
fn read_confirmation(path: &std::path::Path, point: &[f64], n: usize) -> Option<Vec<planner::learn::cell::TrialRecord>> {
    #[derive(serde::Deserialize)]
    struct Kept {
        point: Vec<f64>,
        trials: Vec<planner::learn::cell::TrialRecord>,
    }
    let k: Kept = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    (k.point == point && k.trials.len() == n).then_some(k.trials)
}

fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), CliError> {
    cli::write_atomic(path, &serde_json::to_string_pretty(value).expect("serialises"))
}

fn run_job(
    job: Option<String>,
    out: Option<String>,
    quiet: bool,
    plan_only: bool,
    no_spawn: bool,
    link_args: &LinkArgs,
) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let file = job.map_or_else(FileRef::default_job, FileRef::disk);
    let job = Job::load(file).map_err(|e| CliError(e.to_string()))?;
    if !quiet {
        eprintln!("planning {} on cell '{}' ({} joints)", job.file.display(), job.cell.config.name, job.cell.ensemble.dof());
    }
    // One self-overwriting progress line on a terminal, plain lines otherwise.
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let planned = plan_raster(&job, |msg| {
        if quiet {
        } else if tty {
            eprint!("\r\x1b[2K  {msg}");
        } else {
            eprintln!("  {msg}");
        }
    })
    .map_err(|e| CliError(e.to_string()))?;
    if tty && !quiet {
        eprintln!();
    }
    let dir = std::path::PathBuf::from(out.unwrap_or_else(|| job.config.output.dir.clone()));
    std::fs::create_dir_all(&dir).map_err(|e| CliError(format!("{}: {e}", dir.display())))?;
    let traj_path = dir.join("trajectory.json");
    let mut report = planned.report.clone();
    report.trajectory_file = traj_path.display().to_string();
    write_json(&traj_path, &planned.trajectory)?;
    let report_path = dir.join("report.json");
    write_json(&report_path, &report)?;
    print_report(&report);
    println!("wrote {} and {}", traj_path.display(), report_path.display());
    if plan_only {
        return Ok(());
    }

    let (mut link, child) = connect_executor(&job, link_args, no_spawn, quiet, &[], "", "")?;
    let opts = ExecOptions {
        executor_timeout_s: link_args.executor_timeout,
        progress: !quiet,
        await_measurement_s: link_args.await_measurement,
    };
    let flag = Arc::clone(&interrupted);
    let result = execute(&job, &planned.trajectory, &mut link, opts, &move || flag.load(Ordering::Relaxed));
    drop(link);
    if let Some(c) = child {
        stop_child(c);
    }
    let r = result.map_err(|e| CliError(e.to_string()))?;
    let exec_path = dir.join("execution.json");
    write_json(&exec_path, &r)?;
    println!(
        "executed: approach {:.1} s, raster {:.1} s; force {:.1} N mean (set {:.1} N), {:.1} N peak, {:.2} N RMS error; tool within {:.2} mm of the plan (RMS {:.2} mm); {} missed deadlines",
        r.approach_s,
        r.raster_s,
        r.force_mean_n,
        r.force_setpoint_n,
        r.force_max_n,
        r.force_rms_error_n,
        r.path_error_max_m * 1e3,
        r.path_error_rms_m * 1e3,
        r.deadline_misses
    );
    println!("wrote {}", exec_path.display());
    Ok(())
}

fn send(
    file: &str,
    start: &str,
    no_wait: bool,
    approach: bool,
    cell_file: Option<&str>,
    link_args: &LinkArgs,
) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let text = std::fs::read_to_string(file).map_err(|e| CliError(format!("cannot read '{file}': {e}")))?;
    let traj = shared::msg::TrajectoryFile::from_json(&text).map_err(|e| CliError(format!("{file}: {e}")))?;
    let mut policy = match start {
        "now" => shared::msg::StartPolicy::Now,
        "queued" => shared::msg::StartPolicy::Queued,
        s if s.starts_with("blend:") => shared::msg::StartPolicy::Blend {
            blend_s: s[6..].parse().map_err(|_| CliError(format!("--start {s}: expected blend:SECONDS")))?,
        },
        s => return Err(CliError(format!("--start {s}: expected now, queued or blend:SECONDS"))),
    };
    let cell_ref = cell_file.map_or_else(FileRef::default_cell, FileRef::disk);
    let cell = shared::config::Cell::load(&cell_ref).map_err(|e| CliError(e.to_string()))?;
    let namespace = link_args.namespace.clone().unwrap_or_else(|| cell.config.name.clone());
    let mut link = Link::connect(&link_args.ipc()?, &namespace, "planner-send").map_err(|e| CliError(e.to_string()))?;
    let t0 = std::time::Instant::now();
    let names: Vec<String> = traj.joints.iter().map(|j| j.name.clone()).collect();
    let mut q_now: Option<Vec<f64>> = None;
    let mut last_beat = std::time::Instant::now();
    // Wait for an executor (and, to approach, for its state).
    while link.executors() == 0 || (approach && q_now.is_none()) {
        if t0.elapsed().as_secs_f64() > link_args.executor_timeout || interrupted.load(Ordering::Relaxed) {
            return Err(CliError(format!("no executor on cell/{namespace}/* within {:.0} s", link_args.executor_timeout)));
        }
        if let Some(st) = link.poll().state
            && st.n_joints as usize == names.len()
        {
            q_now = Some(st.q[..names.len()].to_vec());
        }
        if last_beat.elapsed().as_millis() >= 100 {
            link.beat();
            last_beat = std::time::Instant::now();
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let mut approach_id = None;
    if let Some(q) = q_now.filter(|_| approach) {
        if cell.ensemble.joint_names() != names.as_slice() {
            return Err(CliError(format!(
                "--approach: the trajectory's joints are not those of cell '{}' (pass the scenario's cell with --cell)",
                cell.config.name
            )));
        }
        let (sp, _, _, _) = traj.to_parts().map_err(|e| CliError(format!("{file}: {e}")))?;
        let mut q0 = vec![0.0; names.len()];
        sp.position(0.0, &mut q0);
        let vmax: Vec<f64> = cell.ensemble.limits().iter().map(|l| l.velocity).collect();
        // A quarter of the speed limits: long approaches (a base driving up to a door) are
        // where a drive lags most, and this move is not what the user planned.
        let mv = planner::execute::joint_move_at(&q, &q0, &vmax, 0.25, &names).map_err(|e| CliError(e.to_string()))?;
        let id = link.send_trajectory(&mv, shared::msg::StartPolicy::Now).map_err(CliError)?;
        println!("approach {id:#x}: {:.2} s to the start", mv.duration_s);
        approach_id = Some(id);
        policy = shared::msg::StartPolicy::Queued;
    }
    let id = link.send_trajectory(&traj, policy).map_err(CliError)?;
    let budget = link_args.executor_timeout + traj.duration_s + 5.0 + if approach_id.is_some() { 60.0 } else { 0.0 };
    loop {
        if interrupted.load(Ordering::Relaxed) {
            return Err(CliError("interrupted".into()));
        }
        if t0.elapsed().as_secs_f64() > budget {
            return Err(CliError(format!("no answer about trajectory {id:#x}")));
        }
        if last_beat.elapsed().as_millis() >= 100 {
            link.beat();
            last_beat = std::time::Instant::now();
        }
        for ev in link.poll().events {
            let ours = ev.header.trajectory_id == id;
            let approach_ev = approach_id == Some(ev.header.trajectory_id);
            if !ours && !approach_ev && ev.kind != shared::msg::event_kind::FAULT {
                continue;
            }
            match ev.kind {
                shared::msg::event_kind::ACCEPTED if ours => {
                    println!("trajectory {id:#x} accepted ({} joints, {:.2} s)", names.len(), traj.duration_s);
                    if no_wait {
                        return Ok(());
                    }
                }
                shared::msg::event_kind::FINISHED if ours => {
                    println!("trajectory {id:#x} finished");
                    return Ok(());
                }
                shared::msg::event_kind::REJECTED => {
                    return Err(CliError(format!(
                        "{} {:#x} rejected: {}",
                        if ours { "trajectory" } else { "approach" },
                        ev.header.trajectory_id,
                        planner::link::describe(&ev, &names)
                    )));
                }
                shared::msg::event_kind::FAULT => {
                    return Err(CliError(format!("executor fault: {}", planner::link::describe(&ev, &names))));
                }
                _ => {}
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

fn print_report(r: &planner::job::RunReport) {
    println!("cell {} — {} joints, raster path {:.3} m", r.cell, r.joints, r.path_length_m);
    println!(
        "IK      {} waypoints, median {:.1} µs, max {:.1} µs, worst residual {:.1e} m / {:.1e} rad, largest joint step {:.4}",
        r.ik.waypoints, r.ik.median_us, r.ik.max_us, r.ik.max_position_error_m, r.ik.max_axis_error_rad, r.ik.max_joint_step
    );
    println!(
        "spline  {} control points per joint ({} fits); tool off the path by max {:.3} mm, mean {:.3} mm, axis {:.3}° at {} checks",
        r.fit.n_ctrl,
        r.fit.attempts,
        r.fit.max_position_error_m * 1e3,
        r.fit.mean_position_error_m * 1e3,
        r.fit.max_axis_error_rad.to_degrees(),
        r.fit.checked_samples
    );
    println!(
        "timing  {:.2} s ({}; feed needs {:.2} s, joint limits {:.2} s), cruise {:.1} mm/s",
        r.timing.duration_s,
        r.timing.limited_by,
        r.timing.feed_duration_s,
        r.timing.limit_duration_s,
        r.timing.cruise_speed_mps * 1e3
    );
    println!("planned in {:.1} ms", r.plan_ms);
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("planner: {e}");
            ExitCode::from(2)
        }
    }
}
