//! `planner learn`: the learner's command-line modes.
//!
//! - `--ask-tell --spec SPEC.json [--store FILE] [--fresh]`: the line protocol of
//!   [`crate::learn::asktell`] on stdin/stdout;
//! - `--bench [--problems TP1,TP3] [--seeds 10] [--threads N] [--out out/learn]`: TP1–TP16
//!   against random search and a grid ([`crate::learn::bench`]), written to
//!   `OUT/bench.json` and `OUT/bench.md`;
//! - `--sim-process sanding|scrubbing [--trials cell|reference] [--seeds 5] [--budget N]
//!   [--grid-levels L] [--fresh]`: the learner on the simulated process, scored against a
//!   dense grid of the same trials ([`crate::learn::process`], [`crate::learn::cell`]),
//!   written to `OUT/process-NAME-TRIALS.{json,md}`.

use std::path::Path;

use super::{CliError, write_atomic};
use crate::learn::process::{self, Process, ProcessProblem};
use crate::learn::{Settings, asktell, bench};

/// Runs the ask/tell protocol on this process' stdin/stdout.
pub fn ask_tell(spec: &Path, store: Option<&Path>, fresh: bool, settings: Settings) -> Result<(), CliError> {
    let s = asktell::read_spec(spec).map_err(|e| CliError(e.to_string()))?;
    let store = store.map(Path::to_path_buf).unwrap_or_else(|| asktell::default_store(spec));
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    asktell::run(s, &store, fresh, settings, stdin, stdout, &mut std::io::stderr())
        .map(|_| ())
        .map_err(|e| CliError(format!("learn: {e} (experiments so far are kept in {})", store.display())))
}

/// Runs the TP benchmark and writes its report.
pub fn run_bench(
    problems: &[String],
    seeds: usize,
    threads: Option<usize>,
    out: &Path,
    settings: &Settings,
) -> Result<String, CliError> {
    if seeds == 0 {
        return Err(CliError("--seeds must be at least 1".into()));
    }
    let threads = threads.unwrap_or_else(crate::learn::cores);
    let report =
        bench::run_bench(problems, seeds, threads, settings, &|line| eprintln!("{line}")).map_err(|e| CliError(e.to_string()))?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| CliError(e.to_string()))?;
    let md = bench::markdown(&report);
    write_atomic(&out.join("bench.json"), &json)?;
    write_atomic(&out.join("bench.md"), &md)?;
    Ok(md)
}

/// The learner on the simulated process against a dense grid of the same trials; returns the
/// Markdown report. `trials`: "cell" (the executor's controller and simulator in this
/// process, [`crate::learn::cell::CellTrials`]) or "reference" (the process model's own
/// trials). The problem (box, weights, threshold) is the default job's `[learn]`. The grid is
/// kept in `OUT/grid-NAME-TRIALS-LEVELS.json` and reused while the problem is the same
/// (`fresh`: run it again).
#[allow(clippy::too_many_arguments)]
pub fn sim_process(
    name: &str,
    trials: &str,
    seeds: usize,
    budget: usize,
    levels: usize,
    threads: Option<usize>,
    out: &Path,
    fresh: bool,
    settings: &Settings,
) -> Result<String, CliError> {
    let (job, problem) = job_problem(name)?;
    if levels < 2 {
        return Err(CliError("--grid-levels must be at least 2".into()));
    }
    let cell_trials = crate::learn::cell::CellTrials::new(job);
    let sim: &dyn process::Trials = match TrialKind::from_name(trials)? {
        TrialKind::Cell => &cell_trials,
        TrialKind::Reference => &process::ReferenceTrials,
    };
    let threads = threads.unwrap_or_else(crate::learn::cores);
    let t0 = std::time::Instant::now();
    let grid_path = out.join(format!("grid-{name}-{trials}-{levels}.json"));
    let cached = if fresh { None } else { read_grid(&grid_path, &problem) };
    let grid = match cached {
        Some(g) => {
            eprintln!("learn: dense grid from {} (--fresh runs it again)", grid_path.display());
            g
        }
        None => {
            let total = levels.pow(problem.lower.len() as u32);
            eprintln!("learn: dense grid, {total} {trials} trials of {name} on {threads} threads ...");
            let progress = |k: usize, n: usize| {
                let s = t0.elapsed().as_secs_f64();
                let eta = if k > 0 { s / k as f64 * (n - k) as f64 } else { f64::NAN };
                eprintln!("learn: grid {k}/{n}, {s:.0} s, about {eta:.0} s to go");
            };
            let g = process::dense_grid(&problem, sim, levels, threads, &progress).map_err(|e| CliError(e.to_string()))?;
            let json = serde_json::json!({"problem": problem, "grid": g, "trials": trials});
            write_atomic(&grid_path, &serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?)?;
            g
        }
    };
    let grid_s = grid.wall_s;
    if grid.point.is_none() {
        return Err(CliError(format!("no grid point of {name} is feasible: nothing to score against")));
    }
    let target = grid.f + 0.01 * grid.f.abs();
    eprintln!(
        "learn: grid best f = {:.5} at {:?} ({} of {} feasible, {grid_s:.0} s); target f <= {target:.5}",
        grid.f, grid.point, grid.feasible, grid.trials
    );
    let runs: Vec<process::ProcessRun> = crate::learn::par_map(seeds, threads, |k| {
        let r = process::learn_on_sim(&problem, sim, budget, k as u64, target, settings);
        if let Ok(run) = &r {
            eprintln!(
                "learn: seed {k}: {} trials, target {}, best f = {:.5} at trial {:?}",
                run.trials,
                run.to_target.map_or("missed".to_string(), |t| format!("at trial {t}")),
                run.best_f,
                run.best_at
            );
        }
        r
    })
    .into_iter()
    .collect::<Result<_, _>>()
    .map_err(|e| CliError(e.to_string()))?;
    let to_target: Vec<f64> = runs.iter().map(|r| r.to_target.map_or(f64::INFINITY, |k| k as f64)).collect();
    let q = bench::quartiles(&to_target);
    let reached = runs.iter().filter(|r| r.to_target.is_some()).count();
    let show = |v: f64| if v.is_finite() { format!("{v:.0}") } else { "∞".to_string() };
    let mut md = format!(
        "# Learner on simulated {name} ({trials} trials)\n\n{}, {threads} threads. Dense grid: {levels} levels per axis, {} trials ({} feasible), best f = {:.5} at {:?} ({grid_s:.0} s).\n\
         One {trials} trial: {:.3} s of CPU (the grid's wall time × its threads ÷ its trials).\n\n\
         Target: a feasible trial with f ≤ {target:.5} (1 % of the grid's best). Budget {budget} trials per seed.\n\n\
         Trials to target: median {} (IQR {}–{}), {reached}/{} seeds.\n\n| seed | trials | to target | best f | best at | best point | stop |\n|---|---|---|---|---|---|---|\n",
        executor::latency::machine(),
        grid.trials,
        grid.feasible,
        grid.f,
        grid.point.as_ref().map(|p| p.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>()),
        grid.cpu_per_trial_s(),
        show(q.median),
        show(q.q1),
        show(q.q3),
        runs.len()
    );
    for r in &runs {
        md.push_str(&format!(
            "| {} | {} | {} | {:.5} | {} | {} | {} |\n",
            r.seed,
            r.trials,
            r.to_target.map_or("–".into(), |t| t.to_string()),
            r.best_f,
            r.best_at.map_or("–".into(), |t| t.to_string()),
            r.best_point
                .as_ref()
                .map_or("–".into(), |p| format!("{:?}", p.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>())),
            r.stop
        ));
    }
    let json =
        serde_json::json!({"problem": problem, "trials": trials, "grid": grid, "target": target, "runs": runs, "to_target": q});
    write_atomic(
        &out.join(format!("process-{name}-{trials}.json")),
        &serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?,
    )?;
    write_atomic(&out.join(format!("process-{name}-{trials}.md")), &md)?;
    Ok(md)
}

/// What runs the trials of `--sim-process` (`--trials`).
#[derive(Debug, Clone, Copy)]
enum TrialKind {
    /// The executor's controller and simulator in this process.
    Cell,
    /// The process model's 1-DOF reference trials.
    Reference,
}

impl TrialKind {
    fn from_name(s: &str) -> Result<TrialKind, CliError> {
        match s {
            "cell" => Ok(TrialKind::Cell),
            "reference" => Ok(TrialKind::Reference),
            o => Err(CliError(format!("--trials: unknown `{o}` (cell, reference)"))),
        }
    }
}

/// The default job and its `[learn]` problem of the process `name`.
fn job_problem(name: &str) -> Result<(crate::job::Job, ProcessProblem), CliError> {
    let p = Process::from_name(name)
        .ok_or_else(|| CliError(format!("--sim-process: unknown process `{name}` (sanding, scrubbing)")))?;
    let job = crate::job::Job::load(shared::embedded::FileRef::default_job()).map_err(|e| CliError(e.to_string()))?;
    let problem = ProcessProblem::from_config(p, &job.config.learn).map_err(CliError)?;
    Ok((job, problem))
}

/// A grid written by an earlier run for the same problem, if readable.
fn read_grid(path: &Path, problem: &ProcessProblem) -> Option<process::GridBest> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    if v.get("problem")? != &serde_json::to_value(problem).ok()? {
        return None;
    }
    serde_json::from_value(v.get("grid")?.clone()).ok()
}

/// `--sim-process NAME --try-point X`: one trial of `name` at `x` on each of `seeds` patches
/// (seeds 1, 2, ...), printed with what was measured.
pub fn try_point(name: &str, trials: &str, x: &[f64], seeds: usize) -> Result<(), CliError> {
    let (job, problem) = job_problem(name)?;
    let kind = TrialKind::from_name(trials)?;
    if x.len() != problem.names.len() {
        return Err(CliError(format!(
            "--try-point: {} values given, {name} has {} parameters ({})",
            x.len(),
            problem.names.len(),
            problem.names.join(", ")
        )));
    }
    for (j, name) in problem.names.iter().enumerate() {
        if !(x[j] >= problem.lower[j] && x[j] <= problem.upper[j]) {
            return Err(CliError(format!(
                "--try-point: {name} = {} is outside the box [{}, {}] (learn.{}.lower/upper of the job)",
                x[j],
                problem.lower[j],
                problem.upper[j],
                problem.process.name()
            )));
        }
    }
    let cells = crate::learn::cell::CellTrials::new(job);
    println!("f = {:.5} at {}", problem.objective(x), crate::learn::report::point_text(&problem, x));
    for seed in 1..=seeds as u64 {
        match kind {
            TrialKind::Cell => {
                let r = cells.run(&problem, x, seed).map_err(|e| CliError(e.to_string()))?;
                println!(
                    "patch {seed}: {} | g = {:?} | raster {:.1} s",
                    crate::learn::report::trial_line(&problem, &r),
                    r.g,
                    r.raster_s
                );
            }
            TrialKind::Reference => {
                let g = problem.trial(x, seed).map_err(|e| CliError(e.to_string()))?;
                println!("patch {seed}: g = {g:?}");
            }
        }
    }
    Ok(())
}
