//! The learner on the chapter's test problems TP1–TP16, against two baselines in the same
//! run (`planner learn --bench`).
//!
//! Scoring follows ../shared/TP_PROBLEMS.md: budget 150 experiments for d ≤ 5 and 250 above
//! (design included); the target is f ≤ f* + max(0.01·|f*|, 1e-3); per seed the figures are
//! the number of experiments until the best feasible point meets the target (+∞ if never)
//! and the best feasible f after 25, 50 and 100 experiments (+∞ before the first feasible
//! point). Summaries are medians and interquartile ranges over seeds.
//!
//! Baselines, same budgets and seeds:
//! - **random**: points drawn uniformly in the box;
//! - **grid**: a full-factorial grid with L = round(budget^(1/d)) levels per axis (at least
//!   2), visited in a seeded random order and cut at the budget.
//!
//! The peer in the dissertation's comparison is NOMAD 4 (MADS), which with the same design
//! and budgets reaches the target on TP1, 2, 3, 4, 8, 9, 10, 12 and 14 (median 18–132
//! experiments); the tables mark those problems. The same peer also runs **in the same run**
//! ([`Method::Nomad`]): `planner/peers/nomad.py` drives NOMAD 4 (PyPI `PyNomadBBO`, MADS with
//! the progressive barrier, started from the box's centre, seeded) through the learner's own
//! ask/tell protocol, answered by the same oracle ([`super::asktell::answer_asks`]). When
//! python3 or PyNomad is missing, the report says so and the peer's columns stay empty.
//!
//! Owns: running and scoring. Problems are [`super::problems`]'s, the method
//! [`super::learner`]'s.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::learner::{self, Learner, Settings};
use super::problems::{self, TestProblem};
use super::{LearnError, Oracle, Outcome, Spec};

/// Problems on which NOMAD 4 reaches the target (chapter 7 comparison, as given in the issue).
pub const NOMAD_REACHES: [&str; 9] = ["TP1", "TP2", "TP3", "TP4", "TP8", "TP9", "TP10", "TP12", "TP14"];

/// Checkpoints for "best after k experiments".
pub const CHECKPOINTS: [usize; 3] = [25, 50, 100];

/// The black box of a test problem: f as given, and −g so that feasible means g ≥ 0.
pub struct ProblemOracle<'a> {
    problem: &'a TestProblem,
    /// Experiments run.
    pub experiments: usize,
}

impl<'a> ProblemOracle<'a> {
    /// An oracle for `problem`.
    pub fn new(problem: &'a TestProblem) -> Self {
        ProblemOracle { problem, experiments: 0 }
    }
}

impl Oracle for ProblemOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| (self.problem.objective)(p)).collect())
    }

    fn experiment(&mut self, point: &[f64]) -> Result<Outcome, LearnError> {
        self.experiments += 1;
        let g = self.problem.eval_constraints(point).into_iter().map(|v| -v).collect();
        Ok(Outcome { f: (self.problem.objective)(point), g })
    }
}

/// A search method being scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The chapter's learner.
    Learner,
    /// Uniform random search.
    Random,
    /// Shuffled full-factorial grid.
    Grid,
    /// NOMAD 4 through the ask/tell protocol (`planner/peers/nomad.py`).
    Nomad,
}

impl Method {
    /// All methods, the learner first.
    pub const ALL: [Method; 4] = [Method::Learner, Method::Random, Method::Grid, Method::Nomad];

    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Method::Learner => "learner",
            Method::Random => "random",
            Method::Grid => "grid",
            Method::Nomad => "NOMAD 4 (same run)",
        }
    }
}

/// The NOMAD peer's script, embedded so that the bench runs from any folder.
pub const NOMAD_PEER: &str = include_str!("../../peers/nomad.py");

/// The peer's script written to a file of its own (once per process) and its version, or
/// why it cannot run (no python3, no PyNomad).
pub fn nomad_peer() -> Result<(std::path::PathBuf, String), String> {
    static PEER: std::sync::OnceLock<Result<(std::path::PathBuf, String), String>> = std::sync::OnceLock::new();
    PEER.get_or_init(|| {
        let path = std::env::temp_dir().join(format!("planner-nomad-peer-{}.py", std::process::id()));
        std::fs::write(&path, NOMAD_PEER).map_err(|e| format!("{}: {e}", path.display()))?;
        let out = std::process::Command::new("python3")
            .arg(&path)
            .arg("--version")
            .output()
            .map_err(|e| format!("python3 could not be started ({e})"))?;
        if !out.status.success() {
            return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
        }
        Ok((path, String::from_utf8_lossy(&out.stdout).trim().to_string()))
    })
    .clone()
}

/// One NOMAD run on `problem` through the protocol; the (f, feasible) trace.
fn run_nomad(problem: &TestProblem, spec: &Spec) -> Result<(Vec<(f64, bool)>, String), LearnError> {
    use std::io::BufRead as _;
    let (script, _) = nomad_peer().map_err(LearnError::Oracle)?;
    let dir = std::env::temp_dir();
    let spec_path = dir.join(format!("planner-nomad-{}-{}-{}.json", std::process::id(), problem.name, spec.seed));
    std::fs::write(&spec_path, serde_json::to_string(spec).map_err(|e| LearnError::Oracle(e.to_string()))?)
        .map_err(|e| LearnError::Oracle(format!("{}: {e}", spec_path.display())))?;
    let mut child = std::process::Command::new("python3")
        .arg(&script)
        .arg(&spec_path)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .map_err(|e| LearnError::Oracle(format!("python3: {e}")))?;
    let mut to_peer = child.stdin.take().expect("piped");
    let mut from_peer = std::io::BufReader::new(child.stdout.take().expect("piped"));
    let mut oracle = ProblemOracle::new(problem);
    let answered = super::asktell::answer_asks(&mut from_peer, &mut to_peer, &mut oracle, spec.budget);
    drop(to_peer);
    let _ = from_peer.lines().count();
    let _ = child.wait();
    let _ = std::fs::remove_file(&spec_path);
    let (asked, _) = answered?;
    let stop = if asked.len() < spec.budget {
        format!("NOMAD stopped after {} evaluations", asked.len())
    } else {
        "budget spent".into()
    };
    Ok((asked.iter().map(|(x, _)| ((problem.objective)(x), problem.is_feasible(x))).collect(), stop))
}

/// One method on one problem with one seed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SeedRun {
    /// Seed.
    pub seed: u64,
    /// Experiments run (may stop before the budget when the learner converges).
    pub experiments: usize,
    /// Experiments until the target was met, if it was.
    pub to_target: Option<usize>,
    /// Best feasible f after each checkpoint (+∞ none yet; the final value is carried when
    /// a run stopped early).
    pub best_at: Vec<f64>,
    /// Best feasible f at the end.
    pub best: f64,
    /// Why the run ended.
    pub stop: String,
    /// Median time of one refining iteration (GP fit + selection), s (learner only).
    pub iteration_s_median: f64,
    /// Longest refining iteration, s (learner only).
    pub iteration_s_max: f64,
    /// Wall time of the run, s.
    pub wall_s: f64,
}

fn score(problem: &TestProblem, seed: u64, trace: &[(f64, bool)], stop: String, iter: &mut [f64], wall_s: f64) -> SeedRun {
    let target = problem.target();
    let mut best = f64::INFINITY;
    let mut to_target = None;
    let mut best_by_count = Vec::with_capacity(trace.len());
    for (k, (f, feasible)) in trace.iter().enumerate() {
        if *feasible && *f < best {
            best = *f;
        }
        if to_target.is_none() && best <= target {
            to_target = Some(k + 1);
        }
        best_by_count.push(best);
    }
    let best_at = CHECKPOINTS.iter().map(|&c| if c <= best_by_count.len() { best_by_count[c - 1] } else { best }).collect();
    iter.sort_by(f64::total_cmp);
    SeedRun {
        seed,
        experiments: trace.len(),
        to_target,
        best_at,
        best,
        stop,
        iteration_s_median: if iter.is_empty() { 0.0 } else { iter[iter.len() / 2] },
        iteration_s_max: iter.last().copied().unwrap_or(0.0),
        wall_s,
    }
}

/// Runs `method` on `problem` with `seed`.
pub fn run_one(problem: &TestProblem, method: Method, seed: u64, settings: &Settings) -> Result<SeedRun, LearnError> {
    let t0 = Instant::now();
    let budget = problem.budget();
    let feasible = |x: &[f64]| problem.is_feasible(x);
    match method {
        Method::Learner => {
            let spec = problem.spec(seed);
            // Scored on a fixed budget: the learner runs to it rather than stopping on convergence.
            let mut l = Learner::new(spec, Settings { stop: learner::StopRule::Budget, ..settings.clone() })?;
            let mut oracle = ProblemOracle::new(problem);
            let mut iter = Vec::new();
            let stop = learner::run(&mut l, &mut oracle, Vec::new(), &mut |_| Ok(()), &mut |l, ev| {
                if let learner::Event::Ran(e) = ev
                    && e.phase == learner::Phase::Refine
                {
                    let s = l.stats();
                    iter.push(s.fit_s + s.select_s);
                }
            })?;
            // Feasibility as the problem defines it (the learner's g ≥ 0 on −g is the same test).
            let trace: Vec<(f64, bool)> = l.experiments().iter().map(|e| (e.f, feasible(&e.point))).collect();
            Ok(score(problem, seed, &trace, stop.label(), &mut iter, t0.elapsed().as_secs_f64()))
        }
        Method::Nomad => {
            let spec = problem.spec(seed);
            let (trace, stop) = run_nomad(problem, &spec)?;
            Ok(score(problem, seed, &trace, stop, &mut [], t0.elapsed().as_secs_f64()))
        }
        Method::Random => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x72616e64); // "rand"
            let trace: Vec<(f64, bool)> = (0..budget)
                .map(|_| {
                    let x: Vec<f64> = (0..problem.dim).map(|j| rng.random_range(problem.lower[j]..=problem.upper[j])).collect();
                    ((problem.objective)(&x), feasible(&x))
                })
                .collect();
            Ok(score(problem, seed, &trace, "budget spent".into(), &mut [], t0.elapsed().as_secs_f64()))
        }
        Method::Grid => {
            let d = problem.dim;
            let levels = ((budget as f64).powf(1.0 / d as f64).round() as usize).max(2);
            let total = levels.checked_pow(d as u32).unwrap_or(usize::MAX);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x67726964); // "grid"
            // A seeded random order: a partial Fisher–Yates over the (possibly huge) index
            // space, drawing without repetition.
            let mut chosen: Vec<usize> = Vec::with_capacity(budget.min(total));
            if total <= 1 << 20 {
                let mut all: Vec<usize> = (0..total).collect();
                for i in 0..budget.min(total) {
                    let j = rng.random_range(i..total);
                    all.swap(i, j);
                    chosen.push(all[i]);
                }
            } else {
                let mut seen = std::collections::HashSet::new();
                while chosen.len() < budget {
                    let k = rng.random_range(0..total);
                    if seen.insert(k) {
                        chosen.push(k);
                    }
                }
            }
            let trace: Vec<(f64, bool)> = chosen
                .into_iter()
                .map(|mut k| {
                    let x: Vec<f64> = (0..d)
                        .map(|j| {
                            let l = k % levels;
                            k /= levels;
                            problem.lower[j] + (problem.upper[j] - problem.lower[j]) * l as f64 / (levels - 1) as f64
                        })
                        .collect();
                    ((problem.objective)(&x), feasible(&x))
                })
                .collect();
            let stop = if trace.len() < budget { "grid exhausted" } else { "budget spent" };
            Ok(score(problem, seed, &trace, stop.into(), &mut [], t0.elapsed().as_secs_f64()))
        }
    }
}

/// Median and quartiles (linear interpolation; +∞ entries sort last).
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Quartiles {
    /// 25th percentile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// 75th percentile.
    pub q3: f64,
}

/// Quartiles of `v`.
pub fn quartiles(v: &[f64]) -> Quartiles {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let at = |p: f64| {
        if s.is_empty() {
            return f64::NAN;
        }
        let pos = p * (s.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        if s[lo] == s[hi] || !s[hi].is_finite() {
            if pos - lo as f64 > 0.0 && !s[hi].is_finite() { f64::INFINITY } else { s[lo] }
        } else {
            s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
        }
    };
    Quartiles { q1: at(0.25), median: at(0.5), q3: at(0.75) }
}

/// One method on one problem over all seeds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MethodSummary {
    /// The method.
    pub method: Method,
    /// Seeds that reached the target.
    pub reached: usize,
    /// Experiments to the target (+∞ for a seed that never reached it).
    pub to_target: Quartiles,
    /// Median best feasible f at each checkpoint.
    pub best_at_median: Vec<f64>,
    /// Median best feasible f at the end.
    pub best_median: f64,
    /// Median experiments run.
    pub experiments_median: f64,
    /// Median over seeds of the median refining iteration time, s.
    pub iteration_s_median: f64,
    /// Longest refining iteration over all seeds, s.
    pub iteration_s_max: f64,
    /// Median wall time of one run, s.
    pub wall_s_median: f64,
    /// The runs.
    pub runs: Vec<SeedRun>,
}

/// One problem's table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProblemReport {
    /// TP name.
    pub name: String,
    /// Where it comes from.
    pub source: String,
    /// Dimension.
    pub dim: usize,
    /// Constraints.
    pub n_constraints: usize,
    /// Budget.
    pub budget: usize,
    /// Best known optimum.
    pub f_star: f64,
    /// Target value.
    pub target: f64,
    /// Whether NOMAD 4 reaches the target here.
    pub nomad_reaches: bool,
    /// Learner, random, grid.
    pub methods: Vec<MethodSummary>,
    /// Median experiments to target, random ÷ learner (a lower bound when random never
    /// reaches it in the budget; `None` when the learner does not reach it at the median).
    pub ratio_vs_random: Option<f64>,
    /// True when `ratio_vs_random` is only a lower bound.
    pub ratio_is_lower_bound: bool,
}

/// The whole benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    /// Seeds per problem and method.
    pub seeds: usize,
    /// Worker threads.
    pub threads: usize,
    /// Wall time, s.
    pub wall_s: f64,
    /// The machine (`executor::latency::machine`).
    pub machine: String,
    /// The same-run peer: its version, or why it did not run.
    pub peer: Result<String, String>,
    /// Per problem.
    pub problems: Vec<ProblemReport>,
}

/// (problem index, method, outcome) of one run.
type JobResult = (usize, Method, Result<SeedRun, LearnError>);

/// Runs every method on `names` (empty: all sixteen) with seeds 0…`seeds`−1 on `threads`
/// worker threads; `progress` gets one line per finished run.
pub fn run_bench(
    names: &[String],
    seeds: usize,
    threads: usize,
    settings: &Settings,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<BenchReport, LearnError> {
    let t0 = Instant::now();
    let selected: Vec<TestProblem> = if names.is_empty() {
        problems::all()
    } else {
        names
            .iter()
            .map(|n| {
                problems::by_name(n).ok_or_else(|| LearnError::Spec {
                    field: "--problems".into(),
                    message: format!("unknown test problem `{n}` (TP1 … TP16)"),
                })
            })
            .collect::<Result<_, _>>()?
    };
    let peer = nomad_peer().map(|(_, version)| version);
    match &peer {
        Ok(v) => progress(&format!("learn: same-run peer: {v}")),
        Err(why) => progress(&format!("learn: the same-run peer does not run: {why}")),
    }
    let methods: Vec<Method> = Method::ALL.into_iter().filter(|m| *m != Method::Nomad || peer.is_ok()).collect();
    // Jobs, most expensive first (learner runs on large problems), so the threads finish together.
    let mut jobs: Vec<(usize, Method, u64)> = Vec::new();
    for p in 0..selected.len() {
        for &m in &methods {
            for s in 0..seeds as u64 {
                jobs.push((p, m, s));
            }
        }
    }
    jobs.sort_by_key(|&(p, m, _)| {
        (m != Method::Learner, std::cmp::Reverse(selected[p].budget() * selected[p].n_constraints * selected[p].dim))
    });
    let done = AtomicUsize::new(0);
    let mut results: Vec<JobResult> = super::par_map(jobs.len(), threads, |k| {
        let (p, m, s) = jobs[k];
        let r = run_one(&selected[p], m, s, settings);
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if matches!(m, Method::Learner | Method::Nomad) {
            let line = match &r {
                Ok(run) => format!(
                    "[{n}/{}] {} {} seed {s}: {} after {} experiments, best {:.6e} ({:.1} s)",
                    jobs.len(),
                    selected[p].name,
                    m.name(),
                    run.to_target.map(|k| format!("target at {k}")).unwrap_or_else(|| "target missed".into()),
                    run.experiments,
                    run.best,
                    run.wall_s
                ),
                Err(e) => format!("[{n}/{}] {} {} seed {s}: error: {e}", jobs.len(), selected[p].name, m.name()),
            };
            progress(&line);
        }
        (p, m, r)
    });
    results.sort_by_key(|(p, m, r)| (*p, Method::ALL.iter().position(|x| x == m), r.as_ref().map(|r| r.seed).unwrap_or(0)));
    let mut reports = Vec::new();
    for (p, prob) in selected.iter().enumerate() {
        let mut summaries = Vec::new();
        for &m in &methods {
            let mut runs = Vec::new();
            for (_, _, r) in results.iter().filter(|(pp, mm, _)| *pp == p && *mm == m) {
                runs.push(r.clone()?);
            }
            let to_target: Vec<f64> = runs.iter().map(|r| r.to_target.map_or(f64::INFINITY, |k| k as f64)).collect();
            let col = |f: &dyn Fn(&SeedRun) -> f64| quartiles(&runs.iter().map(f).collect::<Vec<_>>()).median;
            summaries.push(MethodSummary {
                method: m,
                reached: runs.iter().filter(|r| r.to_target.is_some()).count(),
                to_target: quartiles(&to_target),
                best_at_median: (0..CHECKPOINTS.len()).map(|c| col(&|r| r.best_at[c])).collect(),
                best_median: col(&|r| r.best),
                experiments_median: col(&|r| r.experiments as f64),
                iteration_s_median: col(&|r| r.iteration_s_median),
                iteration_s_max: runs.iter().map(|r| r.iteration_s_max).fold(0.0, f64::max),
                wall_s_median: col(&|r| r.wall_s),
                runs,
            });
        }
        let (l, r) = (summaries[0].to_target.median, summaries[1].to_target.median);
        let (ratio, lower) = if !l.is_finite() {
            (None, false)
        } else if r.is_finite() {
            (Some(r / l), false)
        } else {
            (Some(prob.budget() as f64 / l), true)
        };
        reports.push(ProblemReport {
            name: prob.name.to_string(),
            source: prob.source.to_string(),
            dim: prob.dim,
            n_constraints: prob.n_constraints,
            budget: prob.budget(),
            f_star: prob.f_star,
            target: prob.target(),
            nomad_reaches: NOMAD_REACHES.contains(&prob.name),
            methods: summaries,
            ratio_vs_random: ratio,
            ratio_is_lower_bound: lower,
        });
    }
    Ok(BenchReport {
        seeds,
        threads,
        wall_s: t0.elapsed().as_secs_f64(),
        machine: shared::host::machine(),
        peer,
        problems: reports,
    })
}

fn num(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else if v.is_nan() {
        "–".into()
    } else if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e6) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

fn count(v: f64) -> String {
    if v.is_finite() { format!("{v:.0}") } else { "∞".into() }
}

/// The report as Markdown: a summary table, then one table per problem.
pub fn markdown(r: &BenchReport) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "# Learner on TP1–TP16\n\n{} seeds per problem and method, {} threads, {:.0} s, {}.\n\
         Target: f ≤ f* + max(1 % |f*|, 1e-3); budget 150 (d ≤ 5) or 250 (d > 5), design included.\n\
         \"to target\": median experiments (IQR) until the best feasible point meets the target (∞: not within the budget).\n\n",
        r.seeds, r.threads, r.wall_s, r.machine
    ));
    match &r.peer {
        Ok(v) => s.push_str(&format!("Same-run peer: {v}, through the ask/tell protocol (`planner/peers/nomad.py`).\n\n")),
        Err(why) => s.push_str(&format!("Same-run peer: not run ({why}).\n\n")),
    }
    s.push_str("| TP | d | m | f* | NOMAD reaches (chapter) | learner reached | learner to target | NOMAD 4 same run reached | NOMAD to target | random to target | grid to target | random ÷ learner |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for p in &r.problems {
        let ratio = match (p.ratio_vs_random, p.ratio_is_lower_bound) {
            (Some(x), false) => format!("{x:.1}×"),
            (Some(x), true) => format!("> {x:.1}×"),
            (None, _) => "–".into(),
        };
        let nomad = p.methods.iter().find(|m| m.method == Method::Nomad);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {}/{} | {} ({}–{}) | {} | {} | {} | {} | {} |\n",
            p.name,
            p.dim,
            p.n_constraints,
            num(p.f_star),
            if p.nomad_reaches { "yes" } else { "no" },
            p.methods[0].reached,
            r.seeds,
            count(p.methods[0].to_target.median),
            count(p.methods[0].to_target.q1),
            count(p.methods[0].to_target.q3),
            nomad.map_or("–".into(), |m| format!("{}/{}", m.reached, r.seeds)),
            nomad.map_or("–".into(), |m| format!(
                "{} ({}–{})",
                count(m.to_target.median),
                count(m.to_target.q1),
                count(m.to_target.q3)
            )),
            count(p.methods[1].to_target.median),
            count(p.methods[2].to_target.median),
            ratio
        ));
    }
    for p in &r.problems {
        s.push_str(&format!(
            "\n## {} — {} (d = {}, m = {}, budget {}, f* = {}, target {})\n\n| method | reached | to target (IQR) | best @25 | best @50 | best @100 | best at end | experiments | iteration median / max (ms) |\n|---|---|---|---|---|---|---|---|---|\n",
            p.name,
            p.source,
            p.dim,
            p.n_constraints,
            p.budget,
            num(p.f_star),
            num(p.target)
        ));
        for m in &p.methods {
            let iter = if m.method == Method::Learner {
                format!("{:.1} / {:.1}", m.iteration_s_median * 1e3, m.iteration_s_max * 1e3)
            } else {
                "–".into()
            };
            s.push_str(&format!(
                "| {} | {}/{} | {} ({}–{}) | {} | {} | {} | {} | {} | {} |\n",
                m.method.name(),
                m.reached,
                r.seeds,
                count(m.to_target.median),
                count(m.to_target.q1),
                count(m.to_target.q3),
                num(m.best_at_median[0]),
                num(m.best_at_median[1]),
                num(m.best_at_median[2]),
                num(m.best_median),
                count(m.experiments_median),
                iter
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_with_misses() {
        let q = quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!((q.q1, q.median, q.q3), (2.0, 3.0, 4.0));
        let q = quartiles(&[1.0, 2.0, f64::INFINITY, f64::INFINITY, f64::INFINITY]);
        assert_eq!(q.median, f64::INFINITY);
        assert_eq!(q.q1, 2.0);
    }

    #[test]
    fn baselines_are_scored_against_the_problem() {
        // TP3's optimum 0.75 lies on the grid's axis levels only approximately; the grid and
        // random search must report feasible values that really are feasible and ≥ f*.
        let p = problems::by_name("TP3").unwrap();
        for m in [Method::Random, Method::Grid] {
            let r = run_one(&p, m, 1, &Settings::default()).unwrap();
            assert_eq!(r.experiments, p.budget().min(r.experiments));
            assert!(r.best >= p.f_star - 1e-9, "{m:?} best {} below f*", r.best);
            assert!(r.best_at[0] >= r.best_at[1] && r.best_at[1] >= r.best_at[2]);
        }
    }

    #[test]
    fn the_peer_speaks_the_protocol() {
        // NOMAD through the ask/tell protocol on TP3, where it reaches the target (chapter 7).
        // Skipped, loudly, where PyNomad is not installed; .ci/run installs it and sets
        // CELL_REQUIRE_NOMAD, so there a missing peer fails.
        if let Err(why) = nomad_peer() {
            assert!(std::env::var_os("CELL_REQUIRE_NOMAD").is_none(), "the NOMAD peer must run here: {why}");
            eprintln!("skipped: the NOMAD peer does not run here: {why}");
            return;
        }
        let p = problems::by_name("TP3").unwrap();
        let r = run_one(&p, Method::Nomad, 1, &Settings::default()).unwrap();
        assert_eq!(r.experiments, p.budget(), "{r:?}");
        assert!(r.best >= p.f_star - 1e-9, "{r:?}");
        assert!(r.to_target.is_some(), "NOMAD reaches TP3's target: {r:?}");
    }

    #[test]
    fn learner_reaches_tp3_target() {
        // TP3 (CEC g11 relaxed): f* = 0.75 at (±1/√2, 1/2). NOMAD reaches it; so must we.
        let p = problems::by_name("TP3").unwrap();
        let r = run_one(&p, Method::Learner, 0, &Settings::default()).unwrap();
        assert!(r.to_target.is_some(), "{r:?}");
        assert!(r.best >= p.f_star - 1e-9);
    }
}
