//! The chapter's two process cases (§7.4.3) as learning problems, and the learner on the
//! simulated process in this process (`planner learn --sim-process sanding|scrubbing`).
//!
//! - **Sanding**: x = (v, f_n, k_z, k_xy) (k_x = k_y), minimise
//!   f = −w₁·v/v̄ + w₂·f_n/f̄_n + w₃·k_z/k̄_z (each term scaled by its upper bound), subject to
//!   Ra ≤ Ra_th (10 µm from 90 µm) and no burn: g₁ = (Ra_th − Ra)/Ra_th ≥ 0,
//!   g₂ = (T_burn − T_peak)/T_burn ≥ 0.
//! - **Scrubbing**: x = (v, f_n, k_x, f_x, A_x), minimise f = −(w₁·v/v̄ + w₂·(1 − f_n/f̄_n)),
//!   subject to Y ≥ Y_th (0.96) and no damage: g₁ = Y − Y_th ≥ 0, g₂ = 0.1 − (damaged
//!   fraction of the stain pixels) ≥ 0.
//!
//! Each experiment is one reference trial of [`executor::driver::process`] on a fresh patch
//! (the trial's seed), the same physics the simulated cell runs, with the model's 1-DOF
//! impedance robot instead of the cell's arm. A dense grid over the same box with the same
//! trials gives the reference best that the learner is scored against (trials until a
//! feasible experiment within 1 % of the grid's best objective).
//!
//! Owns: the problem definitions and the grid. The method is [`super::learner`]'s.

use executor::driver::process::{sanding, scrubbing};

use super::learner::{self, Learner, Settings};
use super::{LearnError, Oracle, Outcome, Spec};

/// Which process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Process {
    /// Drum sanding to a roughness target.
    Sanding,
    /// Pad scrubbing to a cleaning target.
    Scrubbing,
}

impl Process {
    /// Its name ("sanding", "scrubbing").
    pub fn name(self) -> &'static str {
        match self {
            Process::Sanding => "sanding",
            Process::Scrubbing => "scrubbing",
        }
    }

    /// From a command-line name.
    pub fn from_name(s: &str) -> Option<Process> {
        match s {
            "sanding" => Some(Process::Sanding),
            "scrubbing" => Some(Process::Scrubbing),
            _ => None,
        }
    }
}

/// A process learning problem: box, weights, thresholds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProcessProblem {
    /// Which process.
    pub process: Process,
    /// Parameter names, in order.
    pub names: Vec<&'static str>,
    /// Lower bounds.
    pub lower: Vec<f64>,
    /// Upper bounds.
    pub upper: Vec<f64>,
    /// Objective weights (w₁, w₂[, w₃]).
    pub weights: Vec<f64>,
    /// Ra threshold (m) for sanding, Y threshold for scrubbing.
    pub threshold: f64,
}

impl ProcessProblem {
    /// The sanding case with the dissertation's threshold (Ra ≤ 10 µm); the box contains the
    /// dissertation's optimum (0.01, 0.5 N, 400 N/m, 800 N/m) and the iiwa's stiffness range.
    pub fn sanding() -> ProcessProblem {
        ProcessProblem {
            process: Process::Sanding,
            names: vec!["v", "f_n_N", "k_z_N_per_m", "k_xy_N_per_m"],
            lower: vec![0.005, 0.25, 200.0, 200.0],
            upper: vec![0.05, 3.0, 5000.0, 5000.0],
            weights: vec![1.0, 1.0, 0.5],
            threshold: 10e-6,
        }
    }

    /// The scrubbing case with the dissertation's threshold (Y ≥ 0.96); the box contains the
    /// dissertation's optimum (0.3, 11.25 N, 3500 N/m, 3 Hz, 5 N).
    pub fn scrubbing() -> ProcessProblem {
        ProcessProblem {
            process: Process::Scrubbing,
            names: vec!["v", "f_n_N", "k_x_N_per_m", "f_x_Hz", "A_x_N"],
            lower: vec![0.1, 5.0, 500.0, 0.0, 0.0],
            upper: vec![0.6, 20.0, 5000.0, 5.0, 30.0],
            weights: vec![1.0, 1.0],
            threshold: 0.96,
        }
    }

    /// The default problem of `process`.
    pub fn of(process: Process) -> ProcessProblem {
        match process {
            Process::Sanding => Self::sanding(),
            Process::Scrubbing => Self::scrubbing(),
        }
    }

    /// The problem of `process` as a job's `[learn]` table sets it (box, weights, threshold),
    /// checked: errors name the field and the value.
    pub fn from_config(process: Process, c: &LearnConfig) -> Result<ProcessProblem, String> {
        let (table, lower, upper, weights, threshold, names) = match process {
            Process::Sanding => {
                let s = &c.sanding;
                ("learn.sanding", s.lower.to_vec(), s.upper.to_vec(), s.weights.to_vec(), s.ra_max_m, Self::sanding().names)
            }
            Process::Scrubbing => {
                let s = &c.scrubbing;
                (
                    "learn.scrubbing",
                    s.lower.to_vec(),
                    s.upper.to_vec(),
                    s.weights.to_vec(),
                    s.cleaned_min,
                    Self::scrubbing().names,
                )
            }
        };
        for (j, name) in names.iter().enumerate() {
            let (lo, hi) = (lower[j], upper[j]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!("{table}.lower[{j}] = {lo}, upper[{j}] = {hi} ({name}): need finite lower < upper"));
            }
            // Frequency and amplitude of the oscillation may be 0; everything else is positive.
            let may_be_zero = process == Process::Scrubbing && j >= 3;
            if lo < 0.0 || (lo == 0.0 && !may_be_zero) {
                return Err(format!("{table}.lower[{j}] = {lo} ({name}) must be positive"));
            }
        }
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || weights.iter().all(|w| *w == 0.0) {
            return Err(format!("{table}.weights = {weights:?}: finite, non-negative, not all zero"));
        }
        match process {
            Process::Sanding if !(threshold > 0.0 && threshold < sanding::SandingConfig::default().initial_ra_m) => {
                return Err(format!(
                    "learn.sanding.ra_max_m = {threshold} must lie between 0 and the raw surface's {} m",
                    sanding::SandingConfig::default().initial_ra_m
                ));
            }
            Process::Scrubbing if !(threshold > 0.0 && threshold <= 1.0) => {
                return Err(format!("learn.scrubbing.cleaned_min = {threshold} must lie in (0, 1]"));
            }
            _ => {}
        }
        Ok(ProcessProblem { process, names, lower, upper, weights, threshold })
    }

    /// The known objective (lower is better).
    pub fn objective(&self, x: &[f64]) -> f64 {
        let w = &self.weights;
        match self.process {
            Process::Sanding => -w[0] * x[0] / self.upper[0] + w[1] * x[1] / self.upper[1] + w[2] * x[2] / self.upper[2],
            Process::Scrubbing => -(w[0] * x[0] / self.upper[0] + w[1] * (1.0 - x[1] / self.upper[1])),
        }
    }

    /// Runs one trial at `x` on the fresh patch `seed`; returns the constraint values.
    pub fn trial(&self, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError> {
        let bad = |e: executor::driver::process::ParamError| LearnError::BadResult(e.to_string());
        match self.process {
            Process::Sanding => {
                let cfg = sanding::SandingConfig::default();
                let p = sanding::SandingParams {
                    v_rel: x[0],
                    normal_force_n: x[1],
                    k_z_n_per_m: x[2],
                    k_xy_n_per_m: x[3],
                    ..sanding::SandingParams::default()
                };
                let m = sanding::run_trial(&cfg, &p, seed).map_err(bad)?.measurement;
                Ok(sanding_constraints(self.threshold, m.ra_m, m.peak_temp_c, m.burnt))
            }
            Process::Scrubbing => {
                let cfg = scrubbing::ScrubbingConfig::default();
                let p = scrubbing::ScrubbingParams {
                    v_rel: x[0],
                    normal_force_n: x[1],
                    k_xy_n_per_m: x[2],
                    osc_freq_hz: x[3],
                    osc_amp_n: x[4],
                    ..scrubbing::ScrubbingParams::default()
                };
                let m = scrubbing::run_trial(&cfg, &p, seed).map_err(bad)?.measurement;
                Ok(scrubbing_constraints(self.threshold, m.cleaned_fraction, m.damaged_fraction, m.damaged))
            }
        }
    }

    /// The learner's spec.
    pub fn spec(&self, budget: usize, seed: u64) -> Spec {
        Spec { lower: self.lower.clone(), upper: self.upper.clone(), n_constraints: 2, budget, seed }
    }
}

/// `[learn]` of a job file: what the main job learns, and each process's problem (the
/// objective weights, the quality threshold and the box). Defaults: the dissertation's
/// (§7.4.3) — [`ProcessProblem::sanding`], [`ProcessProblem::scrubbing`].
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnConfig {
    /// The process the main job learns ("sanding" or "scrubbing").
    pub process: String,
    /// Trials of the main job.
    pub budget: usize,
    /// Simulated time per wall time of the executor the main job starts.
    pub speedup: f64,
    /// The sanding problem.
    pub sanding: SandingLearn,
    /// The scrubbing problem.
    pub scrubbing: ScrubbingLearn,
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            process: "sanding".into(),
            budget: 50,
            speedup: 30.0,
            sanding: SandingLearn::default(),
            scrubbing: ScrubbingLearn::default(),
        }
    }
}

impl LearnConfig {
    /// Checks every field (the problems, the process name, budget and speed-up).
    pub fn check(&self) -> Result<(), String> {
        if Process::from_name(&self.process).is_none() {
            return Err(format!("learn.process = '{}' must be \"sanding\" or \"scrubbing\"", self.process));
        }
        if self.budget == 0 {
            return Err("learn.budget = 0 must be at least 1".into());
        }
        if !(self.speedup >= 1.0 && self.speedup <= 100.0) {
            return Err(format!("learn.speedup = {} must lie in [1, 100]", self.speedup));
        }
        ProcessProblem::from_config(Process::Sanding, self)?;
        ProcessProblem::from_config(Process::Scrubbing, self)?;
        Ok(())
    }
}

/// `[learn.sanding]`: x = (v, f_n, k_z, k_xy).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SandingLearn {
    /// Roughness target: Ra ≤ this after the trial (m).
    pub ra_max_m: f64,
    /// w₁ (speed), w₂ (force), w₃ (normal stiffness).
    pub weights: [f64; 3],
    /// Lower bounds of (v, f_n N, k_z N/m, k_xy N/m).
    pub lower: [f64; 4],
    /// Upper bounds.
    pub upper: [f64; 4],
}

impl Default for SandingLearn {
    fn default() -> Self {
        let p = ProcessProblem::sanding();
        SandingLearn {
            ra_max_m: p.threshold,
            weights: [p.weights[0], p.weights[1], p.weights[2]],
            lower: [p.lower[0], p.lower[1], p.lower[2], p.lower[3]],
            upper: [p.upper[0], p.upper[1], p.upper[2], p.upper[3]],
        }
    }
}

/// `[learn.scrubbing]`: x = (v, f_n, k_x, f_x, A_x).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScrubbingLearn {
    /// Cleaning target: cleaned fraction Y ≥ this.
    pub cleaned_min: f64,
    /// w₁ (speed), w₂ (low force).
    pub weights: [f64; 2],
    /// Lower bounds of (v, f_n N, k_x N/m, f_x Hz, A_x N).
    pub lower: [f64; 5],
    /// Upper bounds.
    pub upper: [f64; 5],
}

impl Default for ScrubbingLearn {
    fn default() -> Self {
        let p = ProcessProblem::scrubbing();
        let a5 = |v: &[f64]| [v[0], v[1], v[2], v[3], v[4]];
        ScrubbingLearn {
            cleaned_min: p.threshold,
            weights: [p.weights[0], p.weights[1]],
            lower: a5(&p.lower),
            upper: a5(&p.upper),
        }
    }
}

/// The simulated part's burn temperature (°C).
pub fn burn_temp_c() -> f64 {
    sanding::SandingConfig::default().burn_temp_c
}

/// Feed per unit of relative speed (m/s): the process model's V_ref (PROCESS_MODEL.md §5.1).
pub fn v_ref_mps() -> f64 {
    sanding::SandingConfig::default().robot.v_ref_mps
}

/// The sanding constraints from a measurement: g₁ = (Ra_th − Ra)/Ra_th ≥ 0 and
/// g₂ = (T_burn − T_peak)/T_burn ≥ 0, the latter at most −1e-3 when the patch burnt (a burn
/// is infeasible whatever the peak reading says).
pub fn sanding_constraints(threshold_m: f64, ra_m: f64, peak_temp_c: f64, burnt: bool) -> Vec<f64> {
    let t = burn_temp_c();
    let burn = (t - peak_temp_c) / t;
    vec![(threshold_m - ra_m) / threshold_m, if burnt { burn.min(-1e-3) } else { burn }]
}

/// The scrubbing constraints from a measurement: g₁ = Y − Y_th ≥ 0 and g₂ = 0.1 − (damaged
/// fraction of the stain pixels) ≥ 0, the latter at most −1e-3 when the board is damaged.
pub fn scrubbing_constraints(threshold: f64, cleaned_fraction: f64, damaged_fraction: f64, damaged: bool) -> Vec<f64> {
    let damage = 0.1 - damaged_fraction;
    vec![cleaned_fraction - threshold, if damaged { damage.min(-1e-3) } else { damage }]
}

/// A simulator of trials: the constraint values of `problem` at `x` on the fresh patch
/// `seed`. Deterministic in (x, seed), and callable from several threads at once.
pub trait Trials: Sync {
    /// Runs one trial.
    fn trial(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError>;
    /// What runs the trials ("reference", "cell").
    fn name(&self) -> &'static str;
}

/// The process model's reference trials ([`ProcessProblem::trial`]): the physics with a 1-DOF
/// impedance robot per axis, no cell.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReferenceTrials;

impl Trials for ReferenceTrials {
    fn trial(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError> {
        problem.trial(x, seed)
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

/// The best feasible grid point.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct GridBest {
    /// Levels per axis.
    pub levels: usize,
    /// Trials run.
    pub trials: usize,
    /// Feasible trials.
    pub feasible: usize,
    /// Best feasible point.
    pub point: Option<Vec<f64>>,
    /// Its objective.
    pub f: f64,
    /// Wall time of the grid (s).
    #[serde(default)]
    pub wall_s: f64,
    /// Threads it ran on.
    #[serde(default)]
    pub threads: usize,
}

impl GridBest {
    /// CPU time per trial (s): wall time × threads ÷ trials (the threads were busy throughout).
    pub fn cpu_per_trial_s(&self) -> f64 {
        self.wall_s * self.threads as f64 / self.trials.max(1) as f64
    }
}

/// A full-factorial grid of `levels` per axis, one trial of `sim` (own patch seed) per point, on
/// `threads` threads; `progress` gets the count done now and then.
pub fn dense_grid(
    problem: &ProcessProblem,
    sim: &dyn Trials,
    levels: usize,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GridBest, LearnError> {
    let d = problem.lower.len();
    let total = levels.pow(d as u32);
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
    // Per grid point: its objective when the trial was feasible.
    let outcomes = super::par_map(total, threads, |k| {
        if k.is_multiple_of((total / 20).max(1)) {
            progress(k, total);
        }
        let x = point(k);
        sim.trial(problem, &x, 900_000_000 + k as u64).map(|g| g.iter().all(|v| *v >= 0.0).then(|| problem.objective(&x)))
    });
    let (mut feasible, mut f, mut best) = (0, f64::INFINITY, None);
    for (k, o) in outcomes.into_iter().enumerate() {
        if let Some(fk) = o? {
            feasible += 1;
            if fk < f {
                (f, best) = (fk, Some(k));
            }
        }
    }
    let point = best.map(point);
    Ok(GridBest { levels, trials: total, feasible, point, f, wall_s: started.elapsed().as_secs_f64(), threads })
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
}

/// Runs the learner on `problem` with `budget` trials of `sim` and `seed`, scored against `target`
/// (feasible with f ≤ target).
pub fn learn_on_sim(
    problem: &ProcessProblem,
    sim: &dyn Trials,
    budget: usize,
    seed: u64,
    target: f64,
    settings: &Settings,
) -> Result<ProcessRun, LearnError> {
    let mut l = Learner::new(problem.spec(budget, seed), settings.clone())?;
    let mut oracle = SimProcessOracle::new(problem, sim, seed);
    let stop = learner::run(&mut l, &mut oracle, Vec::new(), &mut |_| Ok(()), &mut |_, _| {})?;
    let to_target = l.experiments().iter().position(|e| e.feasible && e.f <= target).map(|i| i + 1);
    let best = l.best();
    Ok(ProcessRun {
        seed,
        trials: l.experiments().len(),
        to_target,
        best_point: best.map(|b| b.point.clone()),
        best_f: best.map_or(f64::INFINITY, |b| b.f),
        best_at: best.map(|b| b.index + 1),
        stop: stop.label(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objectives_follow_the_chapter() {
        let s = ProcessProblem::sanding();
        // Faster is better, more force and a stiffer normal axis are worse.
        let x = [0.01, 0.5, 400.0, 800.0];
        let f0 = s.objective(&x);
        assert!(s.objective(&[0.02, 0.5, 400.0, 800.0]) < f0);
        assert!(s.objective(&[0.01, 1.0, 400.0, 800.0]) > f0);
        assert!(s.objective(&[0.01, 0.5, 800.0, 800.0]) > f0);
        assert_eq!(s.objective(&[0.01, 0.5, 400.0, 200.0]), f0, "k_xy is not in the objective");
        let c = ProcessProblem::scrubbing();
        let y = [0.3, 11.25, 3500.0, 3.0, 5.0];
        let f1 = c.objective(&y);
        assert!(c.objective(&[0.4, 11.25, 3500.0, 3.0, 5.0]) < f1);
        assert!(c.objective(&[0.3, 15.0, 3500.0, 3.0, 5.0]) > f1);
        // −(w1·v/v̄ + w2·(1 − f_n/f̄_n)) by hand.
        assert!((f1 + (0.3 / 0.6 + (1.0 - 11.25 / 20.0))).abs() < 1e-12);
    }

    #[test]
    fn the_learn_table_sets_the_problem_and_bad_values_are_named() {
        let c = LearnConfig::default();
        c.check().unwrap();
        assert_eq!(ProcessProblem::from_config(Process::Sanding, &c).unwrap(), ProcessProblem::sanding());
        assert_eq!(ProcessProblem::from_config(Process::Scrubbing, &c).unwrap(), ProcessProblem::scrubbing());
        let parse = |t: &str| toml::from_str::<LearnConfig>(t);
        let c = parse("[sanding]\nweights = [2.0, 1.0, 0.0]\nra_max_m = 5e-6\n").unwrap();
        let p = ProcessProblem::from_config(Process::Sanding, &c).unwrap();
        assert_eq!((p.weights.clone(), p.threshold), (vec![2.0, 1.0, 0.0], 5e-6));
        // −2·v/v̄ + f_n/f̄_n: the weights reach the objective.
        assert!((p.objective(&[0.05, 3.0, 200.0, 200.0]) - (-2.0 + 1.0)).abs() < 1e-12);
        let err = |t: &str| parse(t).map_err(|e| e.to_string()).and_then(|c| c.check()).unwrap_err();
        assert!(err("[sanding]\nweights = [1.0, -1.0, 0.0]\n").contains("learn.sanding.weights = [1.0, -1.0, 0.0]"));
        assert!(err("[sanding]\nlower = [0.005, 4.0, 200.0, 200.0]\n").contains("learn.sanding.lower[1] = 4"));
        assert!(err("[scrubbing]\ncleaned_min = 1.5\n").contains("learn.scrubbing.cleaned_min = 1.5"));
        assert!(err("[sanding]\nra_max_m = 0.0001\n").contains("learn.sanding.ra_max_m = 0.0001"));
        assert!(err("process = \"polishing\"\n").contains("learn.process = 'polishing'"));
        assert!(err("speedup = 0.5\n").contains("learn.speedup = 0.5"));
        // Wrong lengths and unknown keys are the parser's errors, with the key.
        assert!(err("[sanding]\nweights = [1.0, 1.0]\n").contains("weights"));
        assert!(err("[sanding]\nweight = [1.0, 1.0, 1.0]\n").contains("weight"));
        // Oscillation may be off (0 Hz, 0 N); a zero force may not.
        assert!(parse("[scrubbing]\nlower = [0.1, 5.0, 500.0, 0.0, 0.0]\n").unwrap().check().is_ok());
        assert!(err("[scrubbing]\nlower = [0.1, 0.0, 500.0, 0.0, 0.0]\n").contains("learn.scrubbing.lower[1] = 0"));
    }

    #[test]
    fn the_default_job_states_the_defaults() {
        let job = crate::job::Job::load(shared::embedded::FileRef::default_job()).unwrap();
        assert_eq!(job.config.learn, LearnConfig::default(), "configs/default_job.toml [learn] and the code agree");
    }

    #[test]
    fn constraints_read_the_trial() {
        // The dissertation's sanding optimum lies near the Ra boundary; 2 N burns (the
        // model's calibration, PROCESS_MODEL.md §6).
        let s = ProcessProblem::sanding();
        let hot = s.trial(&[0.01, 2.0, 400.0, 800.0], 7).unwrap();
        assert!(hot[1] < 0.0, "2 N at v = 0.01 burns: {hot:?}");
        assert!(hot[0] > 0.0, "and is smooth: {hot:?}");
        let light = s.trial(&[0.01, 0.25, 400.0, 800.0], 7).unwrap();
        assert!(light[0] < 0.0, "0.25 N leaves Ra > 10 µm: {light:?}");
        let c = ProcessProblem::scrubbing();
        let weak = c.trial(&[0.3, 5.0, 3500.0, 3.0, 5.0], 3).unwrap();
        assert!(weak[0] < 0.0, "5 N does not clean: {weak:?}");
        // Out-of-range parameters are an error, not a panic.
        assert!(c.trial(&[-1.0, 5.0, 3500.0, 3.0, 5.0], 3).is_err());
    }

    #[test]
    fn refining_trials_improve_on_the_design() {
        // 30 sanding trials: the 17 of the design, then 13 refining ones, which must find a
        // feasible point with a lower objective than the design's best.
        let s = ProcessProblem::sanding();
        let mut l = Learner::new(s.spec(30, 0), Settings::default()).unwrap();
        let mut o = SimProcessOracle::new(&s, &ReferenceTrials, 0);
        learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        let design_best = l.experiments()[..17].iter().filter(|e| e.feasible).map(|e| e.f).fold(f64::INFINITY, f64::min);
        let best = l.best().unwrap();
        assert!(best.index >= 17 && best.f < design_best, "best {best:?}, design best {design_best}");
        assert_eq!(o.trials, 30);
    }
}
