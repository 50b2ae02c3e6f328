//! The learner against a dense grid of the same trials: how many trials the chapter 7 learner
//! needs to come within 1 % of the best a full-factorial grid finds, on the simulated process
//! (`lab learn-vs-grid sanding|scrubbing`, BENCHMARKS.md).
//!
//! Two kinds of trials ([`Trials`]): the process model's own reference trials
//! ([`ReferenceTrials`]: the physics with a 1-DOF impedance robot per axis, `process_sim`),
//! and the closed loop's trials on the executor's controller and simulator stepped in this
//! process ([`crate::cell_trials::CellTrials`]). A grid's trials run on every core.
//!
//! Owns: the grid, the scored learner runs. The problems are the job's
//! (`planner::job::ProcessProblem`), the method the planner's learner.

use planner::job::{ProcessPoint, ProcessProblem};
use planner::learn::{self as learner, Learner, Settings};
use planner::learn::{LearnError, Oracle, Outcome};
use process_sim::{sanding, scrubbing};

/// One reference trial of `problem` at `x` on the fresh patch `seed`
/// ([`process_sim::sanding::run_trial`], [`process_sim::scrubbing::run_trial`]); returns the
/// constraint values.
pub fn reference_trial(problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError> {
    let bad = |e: process_sim::ParamError| LearnError::BadResult(e.to_string());
    let m = match problem.point(x) {
        Some(ProcessPoint::Sanding(p)) => {
            let cfg = sanding::SandingConfig::default();
            let params = sanding::SandingParams {
                v_rel: p.v,
                normal_force_n: p.normal_force_n,
                k_z_n_per_m: p.k_z_n_per_m,
                k_xy_n_per_m: p.k_xy_n_per_m,
                ..sanding::SandingParams::default()
            };
            let m = sanding::run_trial(&cfg, &params, seed).map_err(bad)?.measurement;
            planner::job::TrialMeasurement {
                trial_id: seed,
                ra_before_m: cfg.initial_ra_m,
                ra_after_m: m.ra_m,
                peak_temperature_c: m.peak_temp_c,
                cleaned_fraction: 0.0,
                damaged_fraction: 0.0,
                burnt: m.burnt,
                damaged: false,
            }
        }
        Some(ProcessPoint::Scrubbing(p)) => {
            let cfg = scrubbing::ScrubbingConfig::default();
            let params = scrubbing::ScrubbingParams {
                v_rel: p.v,
                normal_force_n: p.normal_force_n,
                k_xy_n_per_m: p.k_x_n_per_m,
                osc_freq_hz: p.osc_freq_hz,
                osc_amp_n: p.osc_amp_n,
                ..scrubbing::ScrubbingParams::default()
            };
            let m = scrubbing::run_trial(&cfg, &params, seed).map_err(bad)?.measurement;
            planner::job::TrialMeasurement {
                trial_id: seed,
                ra_before_m: 0.0,
                ra_after_m: 0.0,
                peak_temperature_c: 0.0,
                cleaned_fraction: m.cleaned_fraction,
                damaged_fraction: m.damaged_fraction,
                burnt: false,
                damaged: m.damaged,
            }
        }
        None => return Err(LearnError::BadResult(format!("{x:?} is not a {} point", problem.process))),
    };
    Ok(problem.constraints(&m))
}

/// A simulator of trials: the constraint values of `problem` at `x` on the fresh patch
/// `seed`. Deterministic in (x, seed), and callable from several threads at once.
pub trait Trials: Sync {
    /// Runs one trial.
    fn trial(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError>;
    /// What runs the trials ("reference", "cell").
    fn name(&self) -> &'static str;
}

/// The process model's reference trials ([`reference_trial`]): the physics with a 1-DOF
/// impedance robot per axis, no cell.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReferenceTrials;

impl Trials for ReferenceTrials {
    fn trial(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError> {
        reference_trial(problem, x, seed)
    }

    fn name(&self) -> &'static str {
        "reference"
    }
}

/// Trials of the simulated process; trial k of run `seed` uses patch seed `seed·10⁶ + k`.
pub struct SimProcessOracle<'a> {
    problem: &'a ProcessProblem,
    sim: &'a dyn Trials,
    seed: u64,
    /// Trials run.
    pub trials: u64,
}

impl<'a> SimProcessOracle<'a> {
    /// An oracle for `problem` with trials from `sim`.
    pub fn new(problem: &'a ProcessProblem, sim: &'a dyn Trials, seed: u64) -> Self {
        SimProcessOracle { problem, sim, seed, trials: 0 }
    }
}

impl Oracle for SimProcessOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| self.problem.objective(p)).collect())
    }

    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        let g = self.sim.trial(self.problem, x, self.seed * 1_000_000 + self.trials)?;
        self.trials += 1;
        Ok(Outcome { f: self.problem.objective(x), g })
    }
}

/// The best feasible grid point, by one trial and robustly.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct GridBest {
    /// Levels per axis.
    pub levels: usize,
    /// Trials run (points × replicates).
    pub trials: usize,
    /// Trials per point, each on its own patch.
    #[serde(default = "one")]
    pub replicates: usize,
    /// Points whose first trial was feasible.
    pub feasible: usize,
    /// Best point whose first trial was feasible (one patch's luck).
    pub point: Option<Vec<f64>>,
    /// Its objective.
    pub f: f64,
    /// Points where every replicate was feasible.
    #[serde(default)]
    pub robust_feasible: usize,
    /// The robust optimum: the best point where every replicate was feasible.
    #[serde(default)]
    pub robust_point: Option<Vec<f64>>,
    /// Its objective (∞ when none).
    #[serde(default = "infinity")]
    pub robust_f: f64,
    /// Wall time of the grid (s).
    #[serde(default)]
    pub wall_s: f64,
    /// Threads it ran on.
    #[serde(default)]
    pub threads: usize,
}

fn one() -> usize {
    1
}

fn infinity() -> f64 {
    f64::INFINITY
}

/// Patch seed of replicate `r` at grid point `k` (replicate 0: the single-trial grid's).
fn grid_seed(k: usize, r: usize) -> u64 {
    900_000_000 + k as u64 + 10_000_000 * r as u64
}

impl GridBest {
    /// CPU time per trial (s): wall time × threads ÷ trials (the threads were busy throughout).
    pub fn cpu_per_trial_s(&self) -> f64 {
        self.wall_s * self.threads as f64 / self.trials.max(1) as f64
    }
}

/// A full-factorial grid of `levels` per axis, `replicates` trials of `sim` per point (each on
/// its own patch), on `threads` threads; `progress` gets the count done now and then.
pub fn dense_grid(
    problem: &ProcessProblem,
    sim: &dyn Trials,
    levels: usize,
    replicates: usize,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GridBest, LearnError> {
    let d = problem.lower.len();
    let points = levels.pow(d as u32);
    let replicates = replicates.max(1);
    let total = points * replicates;
    let point = |mut k: usize| -> Vec<f64> {
        (0..d)
            .map(|j| {
                let l = k % levels;
                k /= levels;
                problem.lower[j] + (problem.upper[j] - problem.lower[j]) * l as f64 / (levels - 1) as f64
            })
            .collect()
    };
    let started = std::time::Instant::now();
    // Per trial (replicate-major: all points' first trials, then the second, ...): feasible?
    let outcomes = planner::learn::par_map(total, threads, |t| {
        if t.is_multiple_of((total / 20).max(1)) {
            progress(t, total);
        }
        let (k, r) = (t % points, t / points);
        sim.trial(problem, &point(k), grid_seed(k, r)).map(|g| g.iter().all(|v| *v >= 0.0))
    });
    let outcomes: Vec<bool> = outcomes.into_iter().collect::<Result<_, _>>()?;
    let (mut feasible, mut f, mut best) = (0, f64::INFINITY, None);
    let (mut robust_feasible, mut robust_f, mut robust) = (0, f64::INFINITY, None);
    for k in 0..points {
        let fk = problem.objective(&point(k));
        if outcomes[k] {
            feasible += 1;
            if fk < f {
                (f, best) = (fk, Some(k));
            }
        }
        if (0..replicates).all(|r| outcomes[r * points + k]) {
            robust_feasible += 1;
            if fk < robust_f {
                (robust_f, robust) = (fk, Some(k));
            }
        }
    }
    Ok(GridBest {
        levels,
        trials: total,
        replicates,
        feasible,
        point: best.map(point),
        f,
        robust_feasible,
        robust_point: robust.map(point),
        robust_f,
        wall_s: started.elapsed().as_secs_f64(),
        threads,
    })
}

/// One learner run on the simulated process.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProcessRun {
    /// Seed.
    pub seed: u64,
    /// Trials run.
    pub trials: usize,
    /// Trials until a feasible trial within 1 % of the grid's best objective.
    pub to_target: Option<usize>,
    /// The best feasible trial's point and objective.
    pub best_point: Option<Vec<f64>>,
    /// Its objective.
    pub best_f: f64,
    /// Trial at which the best was found.
    pub best_at: Option<usize>,
    /// Why the learner stopped.
    pub stop: String,
    /// The learner's recommendation at the end (noisy mode: predicted to pass the next patch
    /// with probability ≥ 1 − α).
    pub recommended: Option<Vec<f64>>,
    /// Its objective (∞ when nothing is recommended).
    pub recommended_f: f64,
    /// Its predicted probability of passing the next patch.
    pub recommended_p: Option<f64>,
    /// Whether the learner was sure of it (else its best guess).
    pub recommended_confident: bool,
    /// Trials until the recommendation first had f within the robust target.
    pub recommended_to_target: Option<usize>,
    /// Fresh patches the final recommendation was run on, and how many of them passed.
    pub fresh_patches: usize,
    /// Of those, how many met every constraint.
    pub fresh_passed: usize,
}

/// What a learner run is scored against.
#[derive(Debug, Clone, Copy)]
pub struct Targets {
    /// A feasible single trial with f ≤ this (1 % of the grid's one-trial best).
    pub single: f64,
    /// A recommendation with f ≤ this (2 % of the grid's robust optimum).
    pub robust: f64,
    /// Fresh patches the final recommendation is run on.
    pub fresh_patches: usize,
    /// Run the chapter's deterministic mode instead (every trial read as the truth; its
    /// recommendation is the best feasible trial): the same-run baseline.
    pub chapter_mode: bool,
}

/// Patch seed of fresh patch `i` for the recommendation of run `seed` (apart from the runs'
/// and the grid's patches).
fn fresh_seed(seed: u64, i: usize) -> u64 {
    700_000_000 + seed * 1000 + i as u64
}

/// Runs the learner on `problem` with `budget` trials of `sim` and `seed`, scored against
/// `targets`; then runs its recommendation on fresh patches.
pub fn learn_on_sim(
    problem: &ProcessProblem,
    sim: &dyn Trials,
    budget: usize,
    seed: u64,
    targets: Targets,
    settings: &Settings,
) -> Result<ProcessRun, LearnError> {
    let mut spec = problem.spec(budget, seed);
    if targets.chapter_mode {
        spec.noise = None;
    }
    let mut l = Learner::new(spec, settings.clone())?;
    let mut oracle = SimProcessOracle::new(problem, sim, seed);
    // The recommendation as each trial is proposed (from the trials before it).
    let mut recommended_to_target = None;
    let stop = learner::run(&mut l, &mut oracle, Vec::new(), &mut |_| Ok(()), &mut |l, e| {
        if let learner::Event::Ran(e) = e
            && recommended_to_target.is_none()
            && l.last_recommendation().is_some_and(|r| r.confident && r.f <= targets.robust)
        {
            recommended_to_target = Some(e.index);
        }
    })?;
    let rec = l.recommend()?;
    if recommended_to_target.is_none() && rec.as_ref().is_some_and(|r| r.confident && r.f <= targets.robust) {
        recommended_to_target = Some(l.experiments().len());
    }
    let mut fresh_passed = 0;
    if let Some(r) = &rec {
        for i in 0..targets.fresh_patches {
            let g = sim.trial(problem, &r.point, fresh_seed(seed, i))?;
            fresh_passed += g.iter().all(|v| *v >= 0.0) as usize;
        }
    }
    let to_target = l.experiments().iter().position(|e| e.feasible && e.f <= targets.single).map(|i| i + 1);
    let best = l.best();
    Ok(ProcessRun {
        seed,
        trials: l.experiments().len(),
        to_target,
        best_point: best.map(|b| b.point.clone()),
        best_f: best.map_or(f64::INFINITY, |b| b.f),
        best_at: best.map(|b| b.index + 1),
        stop: stop.label(),
        recommended: rec.as_ref().map(|r| r.point.clone()),
        recommended_f: rec.as_ref().map_or(f64::INFINITY, |r| r.f),
        recommended_p: rec.as_ref().and_then(|r| r.p_feasible),
        recommended_confident: rec.as_ref().is_some_and(|r| r.confident),
        recommended_to_target,
        fresh_patches: if rec.is_some() { targets.fresh_patches } else { 0 },
        fresh_passed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_job_states_the_process_model() {
        // The job carries what a real cell knows of its material and tool; for the simulated
        // cell those must be the process model's own values.
        let c = planner::job::LearnConfig::default();
        let (sa, sc) = (sanding::SandingConfig::default(), scrubbing::ScrubbingConfig::default());
        assert_eq!(c.sanding.burn_temp_c, sa.burn_temp_c);
        assert_eq!(c.sanding.ra_raw_m, sa.initial_ra_m);
        assert_eq!(c.sanding.v_ref_mps, sa.robot.v_ref_mps);
        assert_eq!(c.scrubbing.v_ref_mps, sc.robot.v_ref_mps);
        let t = &c.scrubbing.trial;
        assert_eq!(t.stroke_m, 2.0 * sc.stroke_half_length_m);
        assert!((t.across_m - sc.pitch_m * (sc.strokes - 1) as f64).abs() < 1e-15);
        assert_eq!(t.lines, sc.strokes * sc.coverages);
        assert_eq!(t.k_z_n_per_m, sc.k_z_n_per_m);
    }

    #[test]
    fn constraints_read_the_trial() {
        // The dissertation's sanding optimum lies near the Ra boundary; 2 N burns (the
        // model's calibration, PROCESS_MODEL.md §6).
        let s = ProcessProblem::sanding();
        let hot = reference_trial(&s, &[0.01, 2.0, 400.0, 800.0], 7).unwrap();
        assert!(hot[1] < 0.0, "2 N at v = 0.01 burns: {hot:?}");
        assert!(hot[0] > 0.0, "and is smooth: {hot:?}");
        let light = reference_trial(&s, &[0.01, 0.25, 400.0, 800.0], 7).unwrap();
        assert!(light[0] < 0.0, "0.25 N leaves Ra > 10 µm: {light:?}");
        let c = ProcessProblem::scrubbing();
        let weak = reference_trial(&c, &[0.3, 5.0, 3500.0, 3.0, 5.0], 3).unwrap();
        assert!(weak[0] < 0.0, "5 N does not clean: {weak:?}");
        // Out-of-range parameters are an error, not a panic.
        assert!(reference_trial(&c, &[-1.0, 5.0, 3500.0, 3.0, 5.0], 3).is_err());
    }

    #[test]
    fn refining_trials_improve_on_the_design() {
        // 40 sanding trials: the 17 of the design, then 23 refining ones, which must find a
        // feasible point with a lower objective than the design's best.
        // The chapter's method exactly (deterministic mode, Table 7.1's design): the noisy
        // mode's answer is deliberately not the best single trial (its tests are in
        // planner::learn and the lab's benchmark).
        let s = ProcessProblem::sanding();
        let spec = planner::learn::Spec { noise: None, ..s.spec(40, 0) };
        let chapter = Settings { design: planner::learn::Design::Table71, ..Settings::default() };
        let mut l = Learner::new(spec, chapter).unwrap();
        let mut o = SimProcessOracle::new(&s, &ReferenceTrials, 0);
        learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        let design_best = l.experiments()[..17].iter().filter(|e| e.feasible).map(|e| e.f).fold(f64::INFINITY, f64::min);
        let best = l.best().unwrap();
        assert!(best.index >= 17 && best.f < design_best, "best {best:?}, design best {design_best}");
        assert_eq!(o.trials, 40);
    }
}
