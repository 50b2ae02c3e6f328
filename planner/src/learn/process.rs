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
                let o = scrubbing::run_trial(&cfg, &p, seed).map_err(bad)?;
                let m = o.measurement;
                let damage = 0.1 - m.damaged_fraction;
                let damage = if m.damaged { damage.min(-1e-3) } else { damage };
                Ok(vec![m.cleaned_fraction - self.threshold, damage])
            }
        }
    }

    /// The learner's spec.
    pub fn spec(&self, budget: usize, seed: u64) -> Spec {
        Spec { lower: self.lower.clone(), upper: self.upper.clone(), n_constraints: 2, budget, seed }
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

/// Trials of the simulated process; trial k of run `seed` uses patch seed `seed·10⁶ + k`.
pub struct SimProcessOracle<'a> {
    problem: &'a ProcessProblem,
    seed: u64,
    /// Trials run.
    pub trials: u64,
}

impl<'a> SimProcessOracle<'a> {
    /// An oracle for `problem`.
    pub fn new(problem: &'a ProcessProblem, seed: u64) -> Self {
        SimProcessOracle { problem, seed, trials: 0 }
    }
}

impl Oracle for SimProcessOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| self.problem.objective(p)).collect())
    }

    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        let g = self.problem.trial(x, self.seed * 1_000_000 + self.trials)?;
        self.trials += 1;
        Ok(Outcome { f: self.problem.objective(x), g })
    }
}

/// The best feasible grid point.
#[derive(Debug, Clone, serde::Serialize)]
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
}

/// A full-factorial grid of `levels` per axis, one trial (own patch seed) per point, on
/// `threads` threads; `progress` gets the count done now and then.
pub fn dense_grid(
    problem: &ProcessProblem,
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
    // Per grid point: its objective when the trial was feasible.
    let outcomes = super::par_map(total, threads, |k| {
        if k.is_multiple_of(200) {
            progress(k, total);
        }
        let x = point(k);
        problem.trial(&x, 900_000_000 + k as u64).map(|g| g.iter().all(|v| *v >= 0.0).then(|| problem.objective(&x)))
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
    Ok(GridBest { levels, trials: total, feasible, point, f })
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

/// Runs the learner on `problem` with `budget` trials and `seed`, scored against `target`
/// (feasible with f ≤ target).
pub fn learn_on_sim(
    problem: &ProcessProblem,
    budget: usize,
    seed: u64,
    target: f64,
    settings: &Settings,
) -> Result<ProcessRun, LearnError> {
    let mut l = Learner::new(problem.spec(budget, seed), settings.clone())?;
    let mut oracle = SimProcessOracle::new(problem, seed);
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
        let mut o = SimProcessOracle::new(&s, 0);
        learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        let design_best = l.experiments()[..17].iter().filter(|e| e.feasible).map(|e| e.f).fold(f64::INFINITY, f64::min);
        let best = l.best().unwrap();
        assert!(best.index >= 17 && best.f < design_best, "best {best:?}, design best {design_best}");
        assert_eq!(o.trials, 30);
    }
}
