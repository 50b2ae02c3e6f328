//! The command line's arguments (clap). Closed sets of names are value enums: clap lists
//! them in `--help` and refuses anything else with the choices.

use clap::{Parser, Subcommand};
use shared::process::ProcessKind;

use crate::learn::Kernel;

/// The planner's command line.
#[derive(Parser, Debug)]
#[command(
    name = "planner",
    version,
    about = "Plans joint trajectories for the finishing cell, learns its process parameters and debugs robot models. With no command: learn the sanding parameters on the simulated cell (the main job).",
    long_about = None
)]
pub struct Args {
    /// The command (none: the main job).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// A command.
// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Plan a job (default: the embedded bi-manual sanding job) and execute it.
    Run {
        /// Job file (TOML); omit for the embedded default.
        job: Option<String>,
        /// Job file (TOML), as a flag.
        #[arg(long = "job", value_name = "FILE", conflicts_with = "job")]
        job_file: Option<String>,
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
        /// How to reach the executor.
        #[command(flatten)]
        link: LinkArgs,
    },
    /// Send a trajectory file to the executor and report whether it was accepted and finished.
    Send {
        /// Trajectory file (JSON, as written by `planner run`).
        file: String,
        /// Start policy: now, queued, blend:SECONDS (default: the file's `start`).
        #[arg(long)]
        start: Option<String>,
        /// Return once accepted instead of waiting for the end. The cell's lease ends with
        /// this process (it releases it as it exits): an executor with `stale_policy =
        /// "stop"` (the default) then stops the motion at once; with "finish" the running
        /// move ends and nothing queued after it starts.
        #[arg(long)]
        no_wait: bool,
        /// First move from where the robot is to the trajectory's start, at a quarter of the
        /// speed limits, collision-free: the straight joint line when it is free, else a
        /// point-to-point plan around what is in the way (the cell's members, and the
        /// obstacles of `--scenario`); then run the trajectory queued behind it. For files
        /// from `planner plan`, which start wherever the path starts.
        #[arg(long)]
        approach: bool,
        /// The scenario the trajectory was planned for (TOML): its obstacles are in the
        /// approach's collision world, and its cell is the cell (instead of `--cell`).
        #[arg(long, requires = "approach")]
        scenario: Option<String>,
        /// The cell the executor runs (TOML): namespace and speed limits; default: the
        /// embedded bi-manual cell.
        #[arg(long)]
        cell: Option<String>,
        /// How to reach the executor.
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
        /// Trajectory file to write (default: `out/<scenario name>.traj.json`).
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
        /// Override the scenario's collision.model.
        #[arg(long, value_enum)]
        collision_model: Option<crate::collision::DistanceModel>,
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
    /// Forward kinematics: reads a JSON array of joint configurations on stdin and prints
    /// [{"T": 4x4 row-major, "J": 6xN, linear rows first, base axes}, ...].
    Kin {
        /// The chain.
        #[command(flatten)]
        chain: ChainArgs,
        /// Print the chain's joints (names, types, limits) instead; reads nothing.
        #[arg(long)]
        joints: bool,
    },
    /// Inverse kinematics: reads {"target": 4x4, "seed": [..]} objects on stdin (optional
    /// "position" / "orientation" match) and prints solutions with residuals.
    Ik {
        /// The chain.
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
    /// Point-to-point planning (chapter 3): a collision-free path and its trajectory for a
    /// JSON request (robot, attached bodies, scene, start, goal, planner, time limit, seed).
    #[command(group(clap::ArgGroup::new("input").required(true).args(["request", "batch"])))]
    P2p {
        /// The request file (JSON); paths in it are relative to its folder.
        #[arg(long, value_name = "REQ.json")]
        request: Option<String>,
        /// Write the result here instead of stdout.
        #[arg(long, value_name = "RESULT.json", requires = "request")]
        out: Option<String>,
        /// Read one request per line on stdin and print one result per line.
        #[arg(long)]
        batch: bool,
    },
    /// The chapter 3 tables (3.1–3.3) and the open-scene figures on a scenario suite, in one run.
    P2pBench {
        /// The suite folder (with `confined/` and `open/`).
        #[arg(long, default_value = "configs/p2p")]
        suite: String,
        /// Repetitions per cell (planning times are medians).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Override every request's time limit (s).
        #[arg(long)]
        time_limit_s: Option<f64>,
        /// Only CODES3 and RRT-Connect (no ±1° baselines, no ablation).
        #[arg(long)]
        quick: bool,
        /// Which tables: `all`, `confined` (Tables 3.1–3.3) or `open` (the open scenes).
        #[arg(long, value_enum, default_value_t = crate::p2p::bench::Tables::All)]
        tables: crate::p2p::bench::Tables,
        /// Also write the report here (markdown).
        #[arg(long)]
        out: Option<String>,
    },
    /// Generate an SRDF that disables the self-collision pairs that always touch (or touch
    /// at the zero configuration), as MoveIt's Setup Assistant does, for `p2p` requests.
    Srdf {
        /// The chain.
        #[command(flatten)]
        chain: ChainArgs,
        /// Random configurations sampled.
        #[arg(long, default_value_t = 10_000)]
        samples: usize,
        /// Write it here instead of stdout.
        #[arg(long)]
        out: Option<String>,
    },
    /// Generate the sphere set of a URDF's collision primitives (TOML).
    Spheres {
        /// URDF file.
        #[arg(long)]
        urdf: String,
        /// Write to this file instead of stdout.
        #[arg(long)]
        out: Option<String>,
    },
    /// Learn process parameters with few experiments (chapter 7): drive any experiment over
    /// stdin/stdout (--ask-tell), score the learner on the test problems TP1–TP16 (--bench),
    /// or learn on the cell (--closed-loop).
    Learn(LearnArgs),
}

/// `planner learn`: one of three modes, chosen by a flag.
#[derive(clap::Args, Debug, Clone)]
pub struct LearnArgs {
    /// Drive experiments over stdin/stdout, one JSON object per line (needs --spec).
    #[arg(long, conflicts_with_all = ["bench", "closed_loop"])]
    pub ask_tell: bool,
    /// The problem: {"lower":[..],"upper":[..],"n_constraints":k,"budget":N,"seed":s}.
    #[arg(long, requires = "ask_tell")]
    pub spec: Option<String>,
    /// Experiment file (JSON lines; default: SPEC.experiments.jsonl next to the spec, or
    /// OUT/closed-loop-PROCESS.experiments.jsonl). An existing file is resumed.
    #[arg(long)]
    pub store: Option<String>,
    /// Start over: move an existing experiment file aside (to FILE.old).
    #[arg(long)]
    pub fresh: bool,
    /// Score the learner on TP1–TP16 against random search and a grid.
    #[arg(long, conflicts_with = "closed_loop")]
    pub bench: bool,
    /// Learn with trials on the executor: the closed loop across processes. Starts a
    /// simulating executor unless one runs (or --no-spawn).
    #[arg(long, value_name = "PROCESS")]
    pub closed_loop: Option<ProcessKind>,
    /// The job whose `[learn]` and cell the session uses (default: the embedded job).
    #[arg(long, value_name = "FILE")]
    pub job: Option<String>,
    /// Simulated time per wall time of the executor started for --closed-loop (default:
    /// the job's learn.speedup).
    #[arg(long)]
    pub speedup: Option<f64>,
    /// Seed of the learner's random choices (--closed-loop; --ask-tell uses the spec's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// After --closed-loop, run the parameters found again on this many fresh patches and
    /// report how many meet the constraints (0: do not).
    #[arg(long, default_value_t = crate::job::CONFIRM_TRIALS)]
    pub confirm: usize,
    /// Never start an executor; wait for one (--closed-loop).
    #[arg(long)]
    pub no_spawn: bool,
    /// How to reach the executor.
    #[command(flatten)]
    pub link: LinkArgs,
    /// Trials (--closed-loop: default the job's learn.budget).
    #[arg(long)]
    pub budget: Option<usize>,
    /// Problems to run (comma-separated, default all).
    #[arg(long, value_delimiter = ',', requires = "bench")]
    pub problems: Vec<String>,
    /// Seeds per problem and method (--bench: default 10).
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/learn")]
    pub out: String,
    /// GP kernel.
    #[arg(long, value_enum, default_value_t = Kernel::Matern52)]
    pub kernel: Kernel,
    /// Diagonal neighbours per tested point (0: the chapter's axis neighbours only).
    #[arg(long)]
    pub diagonal: Option<usize>,
    /// Keep candidates worse than the best point in the ranking (the literal reading).
    #[arg(long)]
    pub keep_worse: bool,
    /// When to stop before the budget is spent: budget (never: the default), converged (the
    /// chapter's test at the finest spacing) or patience:K (K experiments without a better
    /// point). Every stop is reported with its reason.
    #[arg(long, default_value = "budget", value_parser = parse_stop_rule)]
    pub stop: crate::learn::StopRule,
    /// The exploratory design: jittered by the seed (the default; runs with different seeds
    /// are independent samples) or the chapter's Table 7.1 points exactly.
    #[arg(long, value_enum, default_value_t = crate::learn::Design::Jittered)]
    pub design: crate::learn::Design,
}

fn parse_stop_rule(s: &str) -> Result<crate::learn::StopRule, String> {
    s.parse()
}

impl LearnArgs {
    /// The main job's: a session of the default job's `[learn]` process with every default.
    pub fn main_job() -> LearnArgs {
        LearnArgs {
            ask_tell: false,
            spec: None,
            store: None,
            fresh: false,
            bench: false,
            closed_loop: None,
            job: None,
            speedup: None,
            seed: 0,
            confirm: crate::job::CONFIRM_TRIALS,
            no_spawn: false,
            link: LinkArgs::default(),
            budget: None,
            problems: Vec::new(),
            seeds: None,
            threads: None,
            out: "out/learn".into(),
            kernel: Kernel::Matern52,
            diagonal: None,
            keep_worse: false,
            stop: crate::learn::StopRule::Budget,
            design: crate::learn::Design::Jittered,
        }
    }
}

/// How to reach the executor.
#[derive(clap::Args, Debug, Clone)]
pub struct LinkArgs {
    /// Service namespace (default: the cell's name).
    #[arg(long)]
    pub namespace: Option<String>,
    /// iceoryx2 settings (TOML); default: the embedded configs/iceoryx2.toml.
    #[arg(long)]
    pub ipc_config: Option<String>,
    /// How long to wait for an executor (s).
    #[arg(long, default_value_t = 15.0)]
    pub executor_timeout: f64,
    /// After the retreat, wait up to this long (s) for the trial's measurement from an
    /// executor that simulates a process (`executor --sim-process sanding`).
    #[arg(long, default_value_t = 0.0)]
    pub await_measurement: f64,
}

impl Default for LinkArgs {
    fn default() -> Self {
        LinkArgs { namespace: None, ipc_config: None, executor_timeout: 15.0, await_measurement: 0.0 }
    }
}

/// The chain a tool works on.
#[derive(clap::Args, Debug, Clone)]
pub struct ChainArgs {
    /// URDF file.
    #[arg(long)]
    pub urdf: String,
    /// Base frame (link name).
    #[arg(long)]
    pub base: String,
    /// Tip frame (link name).
    #[arg(long)]
    pub tip: String,
}
