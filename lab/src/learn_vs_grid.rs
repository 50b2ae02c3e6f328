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
    /// Trials per grid point (each on its own patch): the robust optimum is the best point
    /// where all of them pass.
    pub replicates: usize,
    /// Fresh patches each run's final recommendation is tried on.
    pub fresh_patches: usize,
    /// The chapter's deterministic mode instead of the noisy one (the baseline).
    pub chapter_mode: bool,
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
    let replicates = a.replicates.max(1);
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
    let grid_path = out.join(format!("grid-{name}-{trials}-{levels}x{replicates}.json"));
    let cached = if fresh { None } else { read_grid(&grid_path, &problem).filter(|g| g.replicates == replicates) };
    let grid = match cached {
        Some(g) => {
            eprintln!("learn: dense grid from {} (--fresh runs it again)", grid_path.display());
            g
        }
        None => {
            let total = levels.pow(problem.lower.len() as u32) * replicates;
            eprintln!("learn: dense grid, {total} {trials} trials of {name} ({replicates} per point) on {threads} threads ...");
            let progress = |k: usize, n: usize| {
                let s = t0.elapsed().as_secs_f64();
                let eta = if k > 0 { s / k as f64 * (n - k) as f64 } else { f64::NAN };
                eprintln!("learn: grid {k}/{n}, {s:.0} s, about {eta:.0} s to go");
            };
            let g = grid::dense_grid(&problem, sim, levels, replicates, threads, &progress).map_err(text)?;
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
    let robust_target = grid.robust_f + 0.02 * grid.robust_f.abs();
    eprintln!(
        "learn: grid best f = {:.5} at {:?} ({} of {} points feasible on one patch, {grid_s:.0} s); target f <= {target:.5}",
        grid.f,
        grid.point,
        grid.feasible,
        grid.trials / replicates
    );
    eprintln!(
        "learn: grid robust optimum f = {:.5} at {:?} ({} points feasible on all {replicates} patches); recommendation target f <= {robust_target:.5}",
        grid.robust_f, grid.robust_point, grid.robust_feasible
    );
    let targets =
        grid::Targets { single: target, robust: robust_target, fresh_patches: a.fresh_patches, chapter_mode: a.chapter_mode };
    let mode = if a.chapter_mode { "-chapter" } else { "" };
    let runs: Vec<grid::ProcessRun> = planner::learn::par_map(seeds, threads, |k| {
        let r = grid::learn_on_sim(&problem, sim, budget, k as u64, targets, settings);
        if let Ok(run) = &r {
            eprintln!(
                "learn: seed {k}: {} trials, best single trial f = {:.5} (target {}); recommended f = {:.5} (target {}), passed {} of {} fresh patches",
                run.trials,
                run.best_f,
                run.to_target.map_or("missed".to_string(), |t| format!("at trial {t}")),
                run.recommended_f,
                run.recommended_to_target.map_or("missed".to_string(), |t| format!("at trial {t}")),
                run.fresh_passed,
                run.fresh_patches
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
    let rec_to: Vec<f64> = runs.iter().map(|r| r.recommended_to_target.map_or(f64::INFINITY, |k| k as f64)).collect();
    let qr = learn::quartiles(&rec_to);
    let rec_reached = runs.iter().filter(|r| r.recommended_to_target.is_some()).count();
    let rates: Vec<f64> =
        runs.iter().map(|r| if r.fresh_patches > 0 { r.fresh_passed as f64 / r.fresh_patches as f64 } else { 0.0 }).collect();
    let qp = learn::quartiles(&rates);
    let at_95 = rates.iter().filter(|p| **p >= 0.95).count();
    let show = |v: f64| if v.is_finite() { format!("{v:.0}") } else { "∞".to_string() };
    let pts = |p: &Option<Vec<f64>>| {
        p.as_ref().map_or("–".into(), |p| format!("{:?}", p.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>()))
    };
    let mut md = format!(
        "# Learner on simulated {name} ({trials} trials{})\n\n{}, {threads} threads. Dense grid: {levels} levels per axis, {replicates} trials per point on their own patches ({} trials, {grid_s:.0} s). \
         One-trial best f = {:.5} at {} ({} points feasible on their first patch); robust optimum (every replicate feasible) f = {:.5} at {} ({} points).\n\
         One {trials} trial: {:.3} s of CPU (the grid's wall time × its threads ÷ its trials).\n\n\
         Budget {budget} trials per seed; α = {}.\n\n\
         - **Recommendation** (the learner's answer): within 2 % of the robust optimum (f ≤ {robust_target:.5}) after median {} trials (IQR {}–{}), {rec_reached}/{} seeds; \
         its pass rate on {} fresh patches: median {:.0} % (IQR {:.0}–{:.0} %), ≥ 95 % in {at_95}/{} seeds.\n\
         - Best single trial within 1 % of the one-trial best (f ≤ {target:.5}): median {} trials (IQR {}–{}), {reached}/{} seeds.\n\n\
         | seed | trials | recommended f | P(next) | rec. to target | fresh patches passed | recommended point | best single f | to target | stop |\n|---|---|---|---|---|---|---|---|---|---|\n",
        if a.chapter_mode { ", the chapter's deterministic mode" } else { ", noisy mode" },
        shared::host::machine(),
        grid.trials,
        grid.f,
        pts(&grid.point),
        grid.feasible,
        grid.robust_f,
        pts(&grid.robust_point),
        grid.robust_feasible,
        grid.cpu_per_trial_s(),
        problem.alpha,
        show(qr.median),
        show(qr.q1),
        show(qr.q3),
        runs.len(),
        a.fresh_patches,
        qp.median * 100.0,
        qp.q1 * 100.0,
        qp.q3 * 100.0,
        runs.len(),
        show(q.median),
        show(q.q1),
        show(q.q3),
        runs.len()
    );
    for r in &runs {
        md.push_str(&format!(
            "| {} | {} | {:.5} | {} | {} | {}/{} | {} | {:.5} | {} | {} |\n",
            r.seed,
            r.trials,
            r.recommended_f,
            r.recommended_p.map_or("–".into(), |p| format!("{p:.3}{}", if r.recommended_confident { "" } else { " (guess)" })),
            r.recommended_to_target.map_or("–".into(), |t| t.to_string()),
            r.fresh_passed,
            r.fresh_patches,
            pts(&r.recommended),
            r.best_f,
            r.to_target.map_or("–".into(), |t| t.to_string()),
            r.stop
        ));
    }
    let json = serde_json::json!({"problem": problem, "trials": trials, "grid": grid, "target": target,
        "robust_target": robust_target, "runs": runs, "to_target": q, "recommended_to_target": qr, "fresh_pass_rate": qp});
    planner::files::write_json(&out.join(format!("process-{name}-{trials}{mode}.json")), &json).map_err(text)?;
    planner::files::write_atomic(&out.join(format!("process-{name}-{trials}{mode}.md")), &md).map_err(text)?;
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
