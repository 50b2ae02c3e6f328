//! `lab learn-vs-grid` and `lab try-point`: the learner on the simulated process, scored
//! against a dense grid of the same trials ([`crate::grid`]), and single trials at a point.

use std::path::Path;

use planner::job::{Job, ProcessProblem};
use planner::learn;
use planner::learn::Settings;
use shared::process::ProcessKind;

use crate::grid::{self, Trials};

/// What runs the trials (`--trials`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrialKind {
    /// The executor's controller and simulator in this process.
    Cell,
    /// The process model's 1-DOF reference trials.
    Reference,
}

impl TrialKind {
    fn name(self) -> &'static str {
        match self {
            TrialKind::Cell => "cell",
            TrialKind::Reference => "reference",
        }
    }
}

/// Options of `lab learn-vs-grid`.
#[derive(Debug, Clone)]
pub struct GridRun<'a> {
    /// The process.
    pub process: ProcessKind,
    /// What runs the trials.
    pub trials: TrialKind,
    /// Learner runs (seeds 0, 1, ...).
    pub seeds: usize,
    /// Trials per run.
    pub budget: usize,
    /// Grid levels per axis.
    pub levels: usize,
    /// Worker threads.
    pub threads: Option<usize>,
    /// Output folder.
    pub out: &'a Path,
    /// Run the grid again instead of reusing a kept one.
    pub fresh: bool,
    /// The job whose `[learn]` poses the problem (default: the embedded job).
    pub job: Option<&'a str>,
}

fn text(e: impl core::fmt::Display) -> String {
    e.to_string()
}

/// The learner on the simulated process against a dense grid of the same trials; returns the
/// Markdown report. `trials`: the executor's controller and simulator in this process
/// ([`crate::cell_trials::CellTrials`]) or the process model's own reference trials. The problem (box, weights, threshold) is the default job's `[learn]`. The grid is
/// kept in `OUT/grid-NAME-TRIALS-LEVELS.json` and reused while the problem is the same
/// (`fresh`: run it again).
pub fn learn_vs_grid(a: &GridRun<'_>, settings: &Settings) -> Result<String, String> {
    let (name, trials, seeds, budget, levels, threads, out, fresh) =
        (a.process.name(), a.trials.name(), a.seeds, a.budget, a.levels, a.threads, a.out, a.fresh);
    let (job, problem) = job_problem(a.job, a.process)?;
    if levels < 2 {
        return Err("--grid-levels must be at least 2".into());
    }
    let cell_trials = crate::cell_trials::CellTrials::new(job);
    let sim: &dyn Trials = match a.trials {
        TrialKind::Cell => &cell_trials,
        TrialKind::Reference => &grid::ReferenceTrials,
    };
    let threads = threads.unwrap_or_else(planner::learn::cores);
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
            let g = grid::dense_grid(&problem, sim, levels, threads, &progress).map_err(text)?;
            let json = serde_json::json!({"problem": problem, "grid": g, "trials": trials});
            planner::files::write_json(&grid_path, &json).map_err(text)?;
            g
        }
    };
    let grid_s = grid.wall_s;
    if grid.point.is_none() {
        return Err(format!("no grid point of {name} is feasible: nothing to score against"));
    }
    let target = grid.f + 0.01 * grid.f.abs();
    eprintln!(
        "learn: grid best f = {:.5} at {:?} ({} of {} feasible, {grid_s:.0} s); target f <= {target:.5}",
        grid.f, grid.point, grid.feasible, grid.trials
    );
    let runs: Vec<grid::ProcessRun> = planner::learn::par_map(seeds, threads, |k| {
        let r = grid::learn_on_sim(&problem, sim, budget, k as u64, target, settings);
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
    .map_err(text)?;
    let to_target: Vec<f64> = runs.iter().map(|r| r.to_target.map_or(f64::INFINITY, |k| k as f64)).collect();
    let q = learn::quartiles(&to_target);
    let reached = runs.iter().filter(|r| r.to_target.is_some()).count();
    let show = |v: f64| if v.is_finite() { format!("{v:.0}") } else { "∞".to_string() };
    let mut md = format!(
        "# Learner on simulated {name} ({trials} trials)\n\n{}, {threads} threads. Dense grid: {levels} levels per axis, {} trials ({} feasible), best f = {:.5} at {:?} ({grid_s:.0} s).\n\
         One {trials} trial: {:.3} s of CPU (the grid's wall time × its threads ÷ its trials).\n\n\
         Target: a feasible trial with f ≤ {target:.5} (1 % of the grid's best). Budget {budget} trials per seed.\n\n\
         Trials to target: median {} (IQR {}–{}), {reached}/{} seeds.\n\n| seed | trials | to target | best f | best at | best point | stop |\n|---|---|---|---|---|---|---|\n",
        shared::host::machine(),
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
    planner::files::write_json(&out.join(format!("process-{name}-{trials}.json")), &json).map_err(text)?;
    planner::files::write_atomic(&out.join(format!("process-{name}-{trials}.md")), &md).map_err(text)?;
    Ok(md)
}

/// The job's `[learn]` problem of `process`.
fn job_problem(job: Option<&str>, process: ProcessKind) -> Result<(Job, ProcessProblem), String> {
    let job = Job::load_or_default(job).map_err(text)?;
    let problem = ProcessProblem::from_config(process, &job.config.learn)?;
    Ok((job, problem))
}

/// A grid written by an earlier run for the same problem, if readable.
fn read_grid(path: &Path, problem: &ProcessProblem) -> Option<grid::GridBest> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    if v.get("problem")? != &serde_json::to_value(problem).ok()? {
        return None;
    }
    serde_json::from_value(v.get("grid")?.clone()).ok()
}

/// `lab try-point PROCESS X`: one trial of `process` at `x` on each of `seeds` patches
/// (seeds 1, 2, ...), printed with what was measured.
pub fn try_point(job: Option<&str>, process: ProcessKind, kind: TrialKind, x: &[f64], seeds: usize) -> Result<(), String> {
    let (job, problem) = job_problem(job, process)?;
    problem.check_in_box(x).map_err(|e| format!("try-point: {e}"))?;
    let cells = crate::cell_trials::CellTrials::new(job);
    println!("f = {:.5} at {}", problem.objective(x), planner::job::point_text(&problem, x));
    for seed in 1..=seeds as u64 {
        match kind {
            TrialKind::Cell => {
                let r = cells.run(&problem, x, seed).map_err(text)?;
                println!("patch {seed}: {} | g = {:?} | raster {:.1} s", planner::job::trial_line(&problem, &r), r.g, r.raster_s);
            }
            TrialKind::Reference => {
                let g = grid::reference_trial(&problem, x, seed).map_err(text)?;
                println!("patch {seed}: g = {g:?}");
            }
        }
    }
    Ok(())
}
