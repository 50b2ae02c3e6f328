//! Self-directed learning of process parameters (dissertation chapter 7).
//!
//! Problem (eq 7.1): find x in the box a ≤ x ≤ b that minimises a *known* objective f(x)
//! subject to *black-box* constraints g_i(x) ≥ 0, i = 1…n, that can only be measured by an
//! experiment (a trial run of the robot, a simulator, a test function). Experiments are
//! expensive; f is free.
//!
//! Method (Algorithm 13): run an exploratory design (`design`); fit one GP per constraint
//! (`gp`); keep a set of candidate points around every tested point at halving resolutions
//! (finer around the best feasible point); rank the candidates by f and by their probability
//! of meeting all constraints, and test the one most likely to be the optimum (eq 7.2–7.4,
//! `select`); prune hopeless candidates (Algorithm 15); repeat until converged or out of
//! budget (`learner`).
//!
//! Beyond the chapter (`learner`'s docs say why and how): a **noisy mode** for measurements
//! that scatter (a spec with [`Noise`]: fitted noise, repeats, a recommendation that meets the
//! constraints on the next experiment with probability ≥ 1 − α), **stopping rules** the user
//! chooses ([`StopRule`]; by default the budget is spent), a design jittered by the seed
//! ([`Design`]), failed experiments ([`Experiment::failed`]) and staggered hyperparameter
//! refits.
//!
//! Around it: `store` appends every experiment to a file as it completes and replays it on
//! restart; `asktell` drives any experiment over a line protocol on stdin/stdout (and answers
//! an optimiser that speaks it, [`answer_asks`]); `problems` holds the chapter's test
//! problems TP1–TP16 and `bench` scores the learner on them against NOMAD 4 in the same run
//! (through the protocol), random search and a plain grid; `plot` draws a run's convergence.
//!
//! The method only: the process cases (sanding, scrubbing) are posed by the job layer
//! (`crate::job::ProcessProblem`), which runs their trials on the cell.
//!
//! Conventions: the learner's constraints are feasible when g ≥ 0 (the chapter's form); the
//! test problems are written g ≤ 0 (the appendix's form) and are negated by their oracle.

mod asktell;
mod bench;
mod design;
mod gp;
mod learner;
mod plot;
mod problems;
mod select;
mod store;

use core::fmt;

pub use asktell::{LineOracle, PeerRun, answer_asks, default_store, read_spec, run as ask_tell};
pub use bench::{
    BenchReport, CHECKPOINTS, Method, MethodSummary, NOMAD_PEER, NOMAD_REACHES, ProblemOracle, ProblemReport, Quartiles, SeedRun,
    markdown as bench_markdown, nomad_peer, quartiles, run_bench, run_one,
};
pub use design::{Design, MAX_CORNERS, design, exploratory, table_7_1};
pub use gp::{Gp, GpError, GpSettings, Hyper, Kernel, PredictScratch};
pub use learner::{
    Event, Experiment, IterationStats, Learner, Phase, Proposal, Recommendation, Settings, StopReason, StopRule, run,
};
pub use plot::convergence_svg;
pub use problems::{TestProblem, all as test_problems, by_name as test_problem};
pub use select::{Pick, PruneSettings, pick, prob_nonnegative, prune};
pub use store::{Opened, Store};

/// What the learner is asked to solve: the box, the number of black-box constraints, the
/// experiment budget (design included) and the seed of its random choices. This is the
/// ask/tell protocol's SPEC.json; the optional fields are protocol version 2 (a spec without
/// them is version 1, read and written byte for byte as before).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// Lower bounds a_j.
    pub lower: Vec<f64>,
    /// Upper bounds b_j.
    pub upper: Vec<f64>,
    /// Number of black-box constraints n.
    pub n_constraints: usize,
    /// Most experiments to run, the exploratory design included.
    pub budget: usize,
    /// Seed of the learner's random choices (the design's jitter, sampled candidates,
    /// stencil directions).
    #[serde(default)]
    pub seed: u64,
    /// v2: the parameters' names, one per axis (reports, the protocol's asks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub names: Option<Vec<String>>,
    /// v2: the measurements scatter (a part, a patch, a sensor): model it and recommend
    /// robustly ([`Noise`]). Absent: every measurement is the truth (the chapter's method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<Noise>,
}

/// Noisy measurements (spec v2): each constraint's GP fits an observation-noise term, tested
/// points may be tested again, and the learner recommends the best point whose predicted
/// probability of meeting every constraint on the *next* experiment is at least 1 − α.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    /// α: the recommendation fails on the next experiment with probability at most α.
    #[serde(default = "Noise::default_alpha")]
    pub alpha: f64,
    /// Optional hints: the standard deviation of each g_i's measurement at one point
    /// (constraint units); the fitted noise is never taken below half of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd: Option<Vec<f64>>,
}

impl Noise {
    /// α = 0.05: the recommendation meets the specification on 19 of 20 parts.
    pub const DEFAULT_ALPHA: f64 = 0.05;

    fn default_alpha() -> f64 {
        Self::DEFAULT_ALPHA
    }

    /// Noisy measurements with the default α and no hints.
    pub fn fitted() -> Noise {
        Noise { alpha: Self::DEFAULT_ALPHA, sd: None }
    }
}

impl Spec {
    /// Checks the spec; the error names the field and the value.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |field: &str, message: String| Err(LearnError::Spec { field: field.to_string(), message });
        if self.lower.is_empty() {
            return bad("lower", "must have at least one value".into());
        }
        if self.lower.len() != self.upper.len() {
            return bad("upper", format!("has {} values but lower has {}", self.upper.len(), self.lower.len()));
        }
        for (j, (a, b)) in self.lower.iter().zip(&self.upper).enumerate() {
            if !a.is_finite() {
                return bad(&format!("lower[{j}]"), format!("{a} is not a finite number"));
            }
            if !b.is_finite() {
                return bad(&format!("upper[{j}]"), format!("{b} is not a finite number"));
            }
            if !(b > a) {
                return bad(&format!("upper[{j}]"), format!("{b} must be greater than lower[{j}] = {a}"));
            }
        }
        if self.budget == 0 {
            return bad("budget", "must be at least 1".into());
        }
        if let Some(names) = &self.names {
            if names.len() != self.lower.len() {
                return bad("names", format!("has {} names for {} parameters", names.len(), self.lower.len()));
            }
            if let Some(j) = names.iter().position(|n| n.trim().is_empty()) {
                return bad(&format!("names[{j}]"), "is empty".into());
            }
        }
        if let Some(noise) = &self.noise {
            if !(noise.alpha > 0.0 && noise.alpha < 0.5) {
                return bad("noise.alpha", format!("{} must be in (0, 0.5)", noise.alpha));
            }
            if let Some(sd) = &noise.sd {
                if sd.len() != self.n_constraints {
                    return bad("noise.sd", format!("has {} values for {} constraints", sd.len(), self.n_constraints));
                }
                if let Some(i) = sd.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                    return bad(&format!("noise.sd[{i}]"), format!("{} must be a finite number ≥ 0", sd[i]));
                }
            }
        }
        Ok(())
    }

    /// Dimension d.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }
}

/// The measured result of one experiment: the objective at the tested point and every
/// constraint value (feasible when all are ≥ 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// f(x).
    pub f: f64,
    /// g_i(x).
    pub g: Vec<f64>,
}

/// Whatever runs the experiments: a cell, a simulator, a test function, a remote client.
pub trait Oracle {
    /// The known objective at each point (cheap; not an experiment).
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError>;
    /// Runs one experiment at `point`.
    fn experiment(&mut self, point: &[f64]) -> Result<Outcome, LearnError>;
}

/// Why learning stopped or could not go on.
#[derive(Debug, Clone, PartialEq)]
pub enum LearnError {
    /// A bad field in the spec or settings.
    Spec {
        /// The field.
        field: String,
        /// What is wrong with its value.
        message: String,
    },
    /// An experiment or objective result that cannot be used.
    BadResult(String),
    /// The oracle failed (a protocol error, a lost link).
    Oracle(String),
    /// This one experiment could not be run (the client's reason); the learner records it
    /// as failed and goes on ([`Experiment::failed`]).
    Failed(String),
    /// The experiment file is unreadable or belongs to another problem.
    Store(String),
    /// The surrogate could not be fitted.
    Gp(gp::GpError),
}

impl fmt::Display for LearnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LearnError::Spec { field, message } => write!(f, "spec field `{field}`: {message}"),
            LearnError::BadResult(m) => write!(f, "unusable result: {m}"),
            LearnError::Oracle(m) => f.write_str(m),
            LearnError::Failed(m) => write!(f, "the experiment could not be run: {m}"),
            LearnError::Store(m) => write!(f, "experiment file: {m}"),
            LearnError::Gp(e) => write!(f, "surrogate fit: {e}"),
        }
    }
}

impl core::error::Error for LearnError {}

/// `f(0) … f(n−1)` on `threads` worker threads taking the next index as they finish (the
/// benchmarks' runs, the dense grids' trials); results in index order.
pub fn par_map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let out: std::sync::Mutex<Vec<(usize, T)>> = std::sync::Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= n {
                        break;
                    }
                    let r = f(k);
                    out.lock().unwrap_or_else(|e| e.into_inner()).push((k, r));
                }
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, r)| r).collect()
}

/// All cores of this machine (at least 1).
pub fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

impl From<gp::GpError> for LearnError {
    fn from(e: gp::GpError) -> Self {
        LearnError::Gp(e)
    }
}
