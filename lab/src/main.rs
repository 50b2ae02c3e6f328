//! `lab`: the cell's measurements that need both daemons (`lab --help`). It carries both
//! daemons, so that what it measures runs as separate processes of this one binary
//! (`lab __executor`, `lab __planner`).

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use lab::learn_vs_grid::{GridRun, TrialKind, learn_vs_grid, try_point};
use shared::process::ProcessKind;

#[derive(Parser)]
#[command(
    name = "lab",
    version,
    about = "Measurements of the finishing cell: the latency suite and the learner against dense grids of simulated trials."
)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure the link, the loop timing, compute per cycle and memory against same-run
    /// baselines; writes latency.json, latency.md and latency.svg.
    Latency {
        /// Output folder.
        #[arg(long, default_value = "out/latency")]
        out: String,
        /// Fewer samples, shorter loops (about 20 s instead of a minute).
        #[arg(long)]
        quick: bool,
    },
    /// The learner on the simulated process, scored against a dense grid of the same trials:
    /// trials to within 1 % of the grid's best, per seed.
    LearnVsGrid {
        /// The process.
        process: ProcessKind,
        /// What runs the trials.
        #[arg(long, value_enum, default_value_t = TrialKind::Cell)]
        trials: TrialKind,
        /// Learner runs.
        #[arg(long, default_value_t = 5)]
        seeds: usize,
        /// Trials per run.
        #[arg(long, default_value_t = 100)]
        budget: usize,
        /// Grid levels per axis.
        #[arg(long, default_value_t = 6)]
        grid_levels: usize,
        /// Trials per grid point, each on its own patch (the robust optimum passes all).
        #[arg(long, default_value_t = 5)]
        replicates: usize,
        /// Fresh patches each run's final recommendation is tried on.
        #[arg(long, default_value_t = 20)]
        fresh_patches: usize,
        /// The chapter's deterministic mode (every trial read as the truth; the recommendation
        /// is the best feasible trial): the baseline for the noisy mode.
        #[arg(long)]
        chapter_mode: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Output folder.
        #[arg(long, default_value = "out/learn")]
        out: String,
        /// Run the grid again instead of reusing the kept one.
        #[arg(long)]
        fresh: bool,
        /// Job file whose `[learn]` poses the problem (default: the embedded job).
        #[arg(long)]
        job: Option<String>,
    },
    /// Single trials of a process at a point (comma-separated, the process's parameter order)
    /// on several patches; prints what was measured.
    TryPoint {
        /// The process.
        process: ProcessKind,
        /// The point.
        #[arg(value_delimiter = ',', allow_negative_numbers = true)]
        point: Vec<f64>,
        /// What runs the trials.
        #[arg(long, value_enum, default_value_t = TrialKind::Cell)]
        trials: TrialKind,
        /// Patches (seeds 1, 2, ...).
        #[arg(long, default_value_t = 3)]
        seeds: usize,
        /// Job file (default: the embedded job).
        #[arg(long)]
        job: Option<String>,
    },
    /// The fault-injection suite: hostile clients against a real executor (timed starts
    /// left behind, no heartbeats, two owners, releases, two executors at once); prints the
    /// table and writes attacks.json and attacks.md.
    Attacks {
        /// Runs of each attack.
        #[arg(long, default_value_t = 10)]
        runs: usize,
        /// Only these attacks (default: all).
        #[arg(long, value_enum, value_delimiter = ',')]
        only: Vec<lab::attacks::Attack>,
        /// Output folder (the executors' logs go under it too).
        #[arg(long, default_value = "out/attacks")]
        out: String,
    },
    /// A helper process of the latency suite.
    #[command(name = "latency-peer", hide = true)]
    LatencyPeer {
        /// Mode and arguments.
        args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    // The daemons, as separate processes of this binary.
    match argv.get(1).and_then(|a| a.to_str()) {
        Some("__executor") => {
            let rest = std::iter::once(std::ffi::OsString::from("executor")).chain(argv[2..].iter().cloned());
            return executor::cli::main_from("lab __executor", rest);
        }
        Some("__planner") => {
            let rest = std::iter::once(std::ffi::OsString::from("planner")).chain(argv[2..].iter().cloned());
            return planner::cli::main_from("planner", rest, planner::link::ExecutorLauncher::this_binary("__executor"));
        }
        _ => {}
    }
    let _ = shared::logging::init(None);
    let result = match Args::parse().command {
        Command::Latency { out, quick } => {
            lab::latency::run_suite(&lab::latency::SuiteOptions { out: out.clone().into(), quick }).map(|r| {
                print!("{}", lab::latency::markdown(&r));
                println!("\nwrote {out}/latency.json, latency.md and latency.svg");
            })
        }
        Command::LatencyPeer { args } => lab::latency::peer_main(&args),
        Command::Attacks { runs, only, out } => {
            let attacks = if only.is_empty() { lab::attacks::Attack::ALL.to_vec() } else { only };
            let dir = std::path::PathBuf::from(&out);
            let exe = lab::attacks::lab_executor(&dir.join("logs"));
            lab::attacks::run_suite(&attacks, runs, &exe, true).and_then(|o| {
                let md = lab::attacks::markdown(&o);
                print!("{md}");
                let json = serde_json::to_string_pretty(&o).map_err(|e| e.to_string())?;
                std::fs::write(dir.join("attacks.json"), json).map_err(|e| format!("{out}/attacks.json: {e}"))?;
                std::fs::write(dir.join("attacks.md"), &md).map_err(|e| format!("{out}/attacks.md: {e}"))?;
                println!("\nwrote {out}/attacks.json and attacks.md");
                if o.iter().all(|x| x.held) { Ok(()) } else { Err("an attack broke through (see the table)".into()) }
            })
        }
        Command::LearnVsGrid {
            process,
            trials,
            seeds,
            budget,
            grid_levels,
            replicates,
            fresh_patches,
            chapter_mode,
            threads,
            out,
            fresh,
            job,
        } => {
            let run = GridRun {
                process,
                trials,
                seeds,
                budget,
                levels: grid_levels,
                replicates,
                fresh_patches,
                chapter_mode,
                threads,
                out: std::path::Path::new(&out),
                fresh,
                job: job.as_deref(),
            };
            learn_vs_grid(&run, &planner::learn::Settings::default()).map(|md| println!("{md}"))
        }
        Command::TryPoint { process, point, trials, seeds, job } => try_point(job.as_deref(), process, trials, &point, seeds),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lab: {e}");
            ExitCode::from(2)
        }
    }
}
