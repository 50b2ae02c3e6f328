//! Algorithm 13 (ParameterOptimization): the learner's state and its two moves, *propose* the
//! next experiment and *record* its outcome.
//!
//! State: the tested points X with their sampling resolutions, the candidate set C_x (each
//! candidate with its resolution and objective value), the best feasible point x_best, and
//! one GP per constraint (hyperparameters kept for warm starts).
//!
//! - A tested point of resolution r adds candidates at spacing r/2: n_c points in each
//!   direction along each axis (Table 7.1), clipped to the box (step 13).
//! - A new x_best of resolution r adds candidates around it at spacing r/4 (step 17; after
//!   the design, step 6, at r_initial/4).
//! - Propose: evaluate f on new candidates (asked from the oracle in one batch), fit the GPs,
//!   compute P^c (eq 7.2–7.3), pick by eq 7.4 (Algorithm 14), prune (Algorithm 15), and
//!   remove the pick from C_x.
//!
//! Rules the chapter leaves open, chosen here and stated:
//!
//! - **Only candidates that can improve are ranked.** Once x_best is known, a candidate with
//!   f ≥ f(x_best) cannot be a better optimum whatever its feasibility (f is known), so it is
//!   dropped; eq 7.4 runs on the rest. Kept in the ranking (`keep_worse`, the literal
//!   reading), such candidates win eq 7.4 whenever nothing better looks feasible, and since
//!   the lowest-f ones are the neighbours of x_best itself, the learner then creeps around
//!   x_best at ever finer spacing (TP3 misses the target within the budget either way,
//!   BENCHMARKS.md). Dropped, the least unlikely improvements are tested instead, which
//!   explores the constraint boundary.
//! - **Diagonal neighbours** ([`Settings::diagonal`]): besides the chapter's axis
//!   neighbours, the 3^d − 1 stencil around each tested point (a random subset above
//!   d = 4), so that a curved constraint boundary can be followed without first testing a
//!   worse point (axis neighbours alone: TP3 needs 143 experiments instead of 13, TP4
//!   misses).
//! - **Stopping** ([`StopRule`], the user's choice). By default the learner runs to its
//!   budget: when no candidate is left, it samples the neighbourhoods of every tested point
//!   again, refines the spacing around x_best, and, at the finest spacing, draws new
//!   candidates at random (in the box and around x_best), so that a budget is never left
//!   unspent because a lattice ran out. [`StopRule::Converged`] is the chapter's
//!   "terminate if x_best has converged" (step 18): once the probability that any
//!   candidate is feasible and better, 1 − Π(1 − P^c), is below `stop_probability` at the
//!   finest spacing. [`StopRule::Patience`] stops after k experiments without a better
//!   point. Every stop says why ([`StopReason`]).
//! - **Noisy measurements** (a spec with [`super::Noise`]; the process cases). The chapter
//!   reads each measurement as the truth, so on a real part, whose next patch scatters by
//!   ±4 µm of Ra, the best single trial is mostly the luckiest one. With noise, each GP fits
//!   an observation-noise term σ_n,i² (never below the caller's hint), tested points stay
//!   candidates (a repeat sharpens the estimate there instead of being read as news about the
//!   boundary), and
//!   - x_best is the **recommendation**: the tested point of lowest f whose predicted
//!     probability of meeting every constraint on the *next* experiment,
//!     P^next(x) = Π_i Φ(μ_i(x) / √(σ_i²(x) + σ_n,i²)), is at least 1 − α;
//!   - eq 7.2 asks for a margin: P(g_i(x) ≥ z·σ_n,i) from the latent posterior, with
//!     Φ(z) = (1 − α)^{1/n}, the chance that x is a point worth recommending, so that eq 7.4
//!     ranks candidates by how likely they are to be the best *robust* point.
//!
//!   Use it whenever repeating an experiment can give a different answer; keep the chapter's
//!   mode (no `noise`) for deterministic problems (simulations, test functions), where a
//!   repeat carries no information and one measurement settles a point.
//!
//! Owns: the algorithm's state. Does not do I/O: experiments and objective values come from
//! an [`Oracle`], persistence is [`super::store`]'s.

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::design;
use super::gp::{Gp, GpSettings, Hyper, PredictScratch};
use super::select::{self, PruneSettings};
use super::{LearnError, Oracle, Outcome, Spec};

/// Tunables of the method beyond the spec (defaults from the chapter where it gives them).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// GP kernel and hyperparameter bounds.
    pub gp: GpSettings,
    /// Algorithm 15's constants.
    pub prune: PruneSettings,
    /// Finest candidate spacing, as a fraction of each axis' range.
    pub min_resolution: f64,
    /// With [`StopRule::Converged`]: when the chance that any candidate better than x_best is
    /// feasible drops below this, the candidates around x_best are refined, and learning
    /// stops once they are at `min_resolution` and still hopeless.
    pub stop_probability: f64,
    /// Keep candidates with f ≥ f(x_best) in the ranking (the chapter's literal reading).
    pub keep_worse: bool,
    /// When to stop before the budget is spent.
    pub stop: StopRule,
    /// The exploratory design: Table 7.1's, or jittered by the seed (the default).
    pub design: design::Design,
    /// Noisy mode: how sure the learner must be that a point meets the 1 − α margin before
    /// it recommends it (the posterior probability that every latent g_i(x) ≥ z·σ_n,i).
    /// Recommending on the predicted probability alone puts the recommendation exactly on the
    /// 1 − α contour, where estimation error leaves it below in about half the runs.
    pub confidence: f64,
    /// Refit a GP's hyperparameters when the data grew by this fraction since its last fit
    /// (they are reused, warm, in between: the posterior is conditioned on every point).
    pub refit_growth: f64,
    /// Refit every due GP at once (the first version). By default, above
    /// 60 points (`gp::WARM_ONLY_ABOVE`) at most one due GP (the stalest) is refitted per
    /// iteration, so that an iteration at 250 points × 11 constraints costs one fit, not
    /// eleven (BENCHMARKS.md, `--example learner_scale`).
    pub refit_all: bool,
    /// Overrides n_c of Table 7.1.
    pub neighbours: Option<usize>,
    /// Diagonal neighbours per tested point, besides the chapter's axis neighbours: the
    /// whole 3^d − 1 stencil at the same spacing when it has at most this many points, else
    /// this many stencil directions drawn at random. 0: axis neighbours only.
    pub diagonal: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            gp: GpSettings::default(),
            prune: PruneSettings::default(),
            min_resolution: 1.0 / 16384.0,
            stop_probability: 1e-3,
            stop: StopRule::Budget,
            design: design::Design::Jittered,
            confidence: 0.9,
            keep_worse: false,
            refit_growth: 0.1,
            refit_all: false,
            neighbours: None,
            diagonal: 80,
        }
    }
}

/// When learning may end before its budget is spent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StopRule {
    /// Never: run every experiment of the budget (the default).
    #[default]
    Budget,
    /// The chapter's convergence test (step 18): no candidate is likely to be better and
    /// feasible, even at the finest spacing ([`Settings::stop_probability`]).
    Converged,
    /// This many experiments without a better x_best.
    Patience(usize),
}

impl core::str::FromStr for StopRule {
    type Err = String;
    /// `budget`, `converged` or `patience:K`.
    fn from_str(s: &str) -> Result<StopRule, String> {
        match s {
            "budget" => Ok(StopRule::Budget),
            "converged" => Ok(StopRule::Converged),
            _ => match s.strip_prefix("patience:").map(str::parse::<usize>) {
                Some(Ok(k)) if k > 0 => Ok(StopRule::Patience(k)),
                _ => Err(format!("`{s}`: expected budget, converged or patience:K with K ≥ 1")),
            },
        }
    }
}

/// Which part of Algorithm 13 an experiment belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The exploratory design (steps 2–5).
    Design,
    /// A refining experiment (steps 8–17).
    Refine,
    /// A repeat of the recommendation after learning (the job's confirmation on fresh
    /// parts): data like any other, outside the budget.
    Confirm,
}

impl Phase {
    /// Its name in reports and files: `design`, `refine`, `confirm`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Design => "design",
            Phase::Refine => "refine",
            Phase::Confirm => "confirm",
        }
    }
}

/// One completed experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// 0-based order of the experiment.
    pub index: usize,
    /// Design or refining experiment.
    pub phase: Phase,
    /// The tested point (original units).
    pub point: Vec<f64>,
    /// f at the point.
    pub f: f64,
    /// The constraint values.
    pub g: Vec<f64>,
    /// Every g_i ≥ 0.
    pub feasible: bool,
    /// Sampling resolution associated with the point (fraction of each axis' range).
    pub resolution: f64,
    /// The experiment could not be run (the client's reason): it counts against the
    /// budget, carries no constraint values (`g` is empty), and is never proposed again.
    pub failed: Option<String>,
}

/// Why the learner has nothing more to propose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The budget is spent.
    Budget,
    /// No candidate could improve on the best point and refinement reached the finest
    /// resolution.
    NoCandidates,
    /// The chance that any candidate is feasible and better fell below the threshold at the
    /// finest resolution.
    Converged {
        /// 1 − Π(1 − P^c) over the remaining candidates.
        p_improve: f64,
    },
    /// `patience` experiments without improvement.
    Patience {
        /// Experiments since the last improvement.
        since: usize,
    },
    /// Nothing better than x_best could be proposed: the neighbourhoods resampled, the
    /// spacing at its finest, and several rounds of random candidates all fell below
    /// f(x_best) or were pruned as hopeless.
    Exhausted {
        /// Rounds of random candidates drawn.
        rounds: usize,
    },
}

impl StopReason {
    /// A short label for reports.
    pub fn label(&self) -> String {
        match self {
            StopReason::Budget => "budget spent".into(),
            StopReason::NoCandidates => "converged: no candidate left that could improve".into(),
            StopReason::Converged { p_improve } => format!("converged: P(any candidate better and feasible) = {p_improve:.1e}"),
            StopReason::Patience { since } => format!("converged: no improvement in {since} experiments"),
            StopReason::Exhausted { rounds } => format!(
                "stopped with budget left: no candidate could improve on the best point after refining to the finest spacing and {rounds} rounds of random candidates"
            ),
        }
    }
}

/// The next move.
#[derive(Debug, Clone, PartialEq)]
pub enum Proposal {
    /// Run an experiment here.
    Experiment {
        /// The point (original units).
        point: Vec<f64>,
        /// Design or refining.
        phase: Phase,
        /// eq 7.4 probability of the pick (refining only).
        p_optimum: Option<f64>,
    },
    /// Nothing more to do.
    Done(StopReason),
}

/// Figures of the last proposal, for progress displays and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationStats {
    /// Candidates ranked.
    pub candidates: usize,
    /// Tested points the GPs were fitted on.
    pub tested: usize,
    /// Time fitting the GPs (s).
    pub fit_s: f64,
    /// Time predicting, ranking and pruning (s).
    pub select_s: f64,
    /// Whether the hyperparameters were re-optimised.
    pub refit: bool,
    /// Candidates pruned by Algorithm 15.
    pub pruned: usize,
    /// 1 − Π(1 − P^c) over the ranked candidates.
    pub p_improve: f64,
}

/// The learner's answer: the point it would run the process at now.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Recommendation {
    /// The point (original units).
    pub point: Vec<f64>,
    /// f at the point.
    pub f: f64,
    /// Noisy mode: the predicted probability that the next experiment here meets every
    /// constraint. `None` in the deterministic mode, where the point's one measurement met
    /// them.
    pub p_feasible: Option<f64>,
    /// Noisy mode: the posterior probability that the point meets every constraint with the
    /// margin that makes P(next passes) ≥ 1 − α.
    pub sure: Option<f64>,
    /// The learner is sure enough (`sure` ≥ [`Settings::confidence`]; always in the
    /// deterministic mode). Otherwise this is its best guess: the best point predicted to
    /// pass, or, if none is, the one most likely to.
    pub confident: bool,
    /// Experiments at this point.
    pub trials: usize,
    /// Of those, how many met every constraint.
    pub passed: usize,
    /// The first experiment at the point (0-based).
    pub index: usize,
}

/// A distinct measured point as the noisy mode's recommendation sees it.
#[derive(Debug, Clone, Copy)]
struct Scored {
    /// Its first experiment.
    index: usize,
    f: f64,
    /// Posterior probability of the margin.
    sure: f64,
    /// Predicted probability that the next experiment passes.
    p_next: f64,
}

/// The noisy mode's constants (module docs).
#[derive(Debug, Clone, PartialEq)]
struct NoiseModel {
    alpha: f64,
    /// Φ(z) = (1 − α)^{1/n}: the margin, in noise standard deviations, of eq 7.2.
    z: f64,
    /// Per constraint: the hint's floor on σ_n (constraint units).
    floor_sd: Vec<f64>,
}

/// Φ⁻¹(p) by bisection on eq 7.2's erfc (called once per learner).
fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-40.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if select::prob_nonnegative(mid, 1.0) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

type Key = Vec<i64>;

/// Rounds of random candidates before a learner whose lattice is exhausted gives up.
const MAX_RANDOM_ROUNDS: usize = 8;

/// A random point on the 2^-40 lattice, so that its key is exact.
fn snap(u: &[f64]) -> Vec<f64> {
    u.iter().map(|v| (v * (1u64 << 40) as f64).round() / (1u64 << 40) as f64).collect()
}

/// Exact key of a normalised point: all resolutions are dyadic, so 2^-40 steps are exact.
fn key(u: &[f64]) -> Key {
    u.iter().map(|v| (v * (1u64 << 40) as f64).round() as i64).collect()
}

#[derive(Debug, Clone)]
struct Candidate {
    u: Vec<f64>,
    resolution: f64,
    /// NaN until asked from the oracle.
    f: f64,
    /// P^c under the GPs of fit `pc_fit` (0: not computed). A proposal that refines or
    /// samples again ranks the old candidates under the same GPs: only new ones are computed.
    pc: f64,
    pc_fit: u64,
}

/// The learner (Algorithm 13).
#[derive(Debug, Clone)]
pub struct Learner {
    spec: Spec,
    settings: Settings,
    dim: usize,
    n_c: usize,
    r_initial: f64,
    design: Vec<Vec<f64>>,
    experiments: Vec<Experiment>,
    /// Tested inputs, normalised, n × d row-major.
    tested_u: Vec<f64>,
    tested: HashSet<Key>,
    cands: Vec<Candidate>,
    cand_index: HashMap<Key, usize>,
    /// The best feasible single experiment.
    best: Option<usize>,
    /// x_best of the method: `best` in the deterministic mode, the recommendation's first
    /// experiment in the noisy mode.
    incumbent: Option<usize>,
    noise: Option<NoiseModel>,
    recommendation: Option<Recommendation>,
    /// GPs fitted on the first `.0` experiments.
    gps: Option<(usize, Vec<Gp>)>,
    /// Counts the fits (candidates' P^c are tagged with it).
    fit_id: u64,
    /// Noisy mode: σ_n,i² of those GPs, the fit's degrees of freedom given back.
    noise_var: Vec<f64>,
    /// Spacing of the latest candidates generated around x_best.
    best_spacing: f64,
    last_improvement: usize,
    /// The last proposal (normalised) and its resolution.
    pending: Option<(Vec<f64>, f64)>,
    hyper: Vec<Option<Hyper>>,
    /// Per constraint: experiments its hyperparameters were last optimised on (0: never).
    fitted_at: Vec<usize>,
    stats: IterationStats,
    rng: Xoshiro256PlusPlus,
}

impl Learner {
    /// A learner for `spec`.
    pub fn new(spec: Spec, settings: Settings) -> Result<Learner, LearnError> {
        spec.validate()?;
        let bad = |field: &str, message: String| Err(LearnError::Spec { field: field.into(), message });
        if !(settings.min_resolution > 0.0 && settings.min_resolution < 1.0) {
            return bad("min_resolution", format!("{} must be in (0, 1)", settings.min_resolution));
        }
        if !(0.0..1.0).contains(&settings.stop_probability) {
            return bad("stop_probability", format!("{} must be in [0, 1)", settings.stop_probability));
        }
        if !(settings.confidence > 0.0 && settings.confidence < 1.0) {
            return bad("confidence", format!("{} must be in (0, 1)", settings.confidence));
        }
        if settings.neighbours == Some(0) {
            return bad("neighbours", "must be at least 1".into());
        }
        let dim = spec.dim();
        let noise = spec.noise.as_ref().map(|n| NoiseModel {
            alpha: n.alpha,
            z: normal_quantile((1.0 - n.alpha).powf(1.0 / spec.n_constraints.max(1) as f64)),
            floor_sd: n.sd.as_ref().map_or(vec![0.0; spec.n_constraints], |sd| sd.iter().map(|v| 0.5 * v).collect()),
        });
        let (n_c, r_initial) = design::table_7_1(dim);
        let n_constraints = spec.n_constraints;
        let design = design::design(settings.design, dim, spec.seed);
        let seed = spec.seed;
        Ok(Learner {
            n_c: settings.neighbours.unwrap_or(n_c),
            r_initial,
            hyper: vec![None; spec.n_constraints],
            spec,
            settings,
            dim,
            design,
            experiments: Vec::new(),
            tested_u: Vec::new(),
            tested: HashSet::new(),
            cands: Vec::new(),
            cand_index: HashMap::new(),
            best: None,
            incumbent: None,
            noise,
            recommendation: None,
            gps: None,
            fit_id: 0,
            noise_var: Vec::new(),
            best_spacing: r_initial,
            last_improvement: 0,
            pending: None,
            fitted_at: vec![0; n_constraints],
            stats: IterationStats::default(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x6e65_6967_6862), // "neighb"
        })
    }

    /// The problem.
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// Raises or lowers the budget (e.g. when resuming with more experiments allowed).
    pub fn set_budget(&mut self, budget: usize) {
        self.spec.budget = budget.max(1);
    }

    /// Completed experiments, in order.
    pub fn experiments(&self) -> &[Experiment] {
        &self.experiments
    }

    /// The best feasible experiment so far (one measurement: in the noisy mode the
    /// luckiest, see [`Learner::recommend`]).
    pub fn best(&self) -> Option<&Experiment> {
        self.best.map(|i| &self.experiments[i])
    }

    /// Whether the spec declares noisy measurements.
    pub fn is_noisy(&self) -> bool {
        self.noise.is_some()
    }

    /// The point the learner recommends now: in the deterministic mode the best feasible
    /// experiment; in the noisy mode the best tested point whose next experiment is
    /// predicted to meet every constraint with probability ≥ 1 − α (the GPs are fitted on
    /// every experiment so far). `None` when no point qualifies.
    pub fn recommend(&mut self) -> Result<Option<Recommendation>, LearnError> {
        if self.noise.is_none() {
            return Ok(self.best.map(|b| self.recommendation_at(b, None)));
        }
        if self.experiments.is_empty() {
            return Ok(None);
        }
        self.ensure_fitted()?;
        self.update_recommendation();
        Ok(self.recommendation.clone())
    }

    /// The fitted scatter of one measurement of each g_i (standard deviation, constraint
    /// units), from the last fit; `None` before the first.
    pub fn noise_sd(&self) -> Option<Vec<f64>> {
        self.gps.as_ref().map(|_| self.noise_var.iter().map(|v| v.sqrt()).collect())
    }

    /// The recommendation as of the last proposal (noisy mode) or the best feasible
    /// experiment (deterministic), without fitting.
    pub fn last_recommendation(&self) -> Option<Recommendation> {
        match self.noise {
            None => self.best.map(|b| self.recommendation_at(b, None)),
            Some(_) => self.recommendation.clone(),
        }
    }

    fn recommendation_at(&self, i: usize, p_feasible: Option<f64>) -> Recommendation {
        let e = &self.experiments[i];
        let d = self.dim;
        let k = key(&self.tested_u[i * d..(i + 1) * d]);
        let at: Vec<&Experiment> = (0..self.experiments.len())
            .filter(|&j| self.experiments[j].failed.is_none() && key(&self.tested_u[j * d..(j + 1) * d]) == k)
            .map(|j| &self.experiments[j])
            .collect();
        Recommendation {
            point: e.point.clone(),
            f: e.f,
            p_feasible,
            sure: None,
            confident: true,
            trials: at.len(),
            passed: at.iter().filter(|o| o.feasible).count(),
            index: i,
        }
    }

    /// Size of the exploratory design.
    pub fn design_len(&self) -> usize {
        self.design.len()
    }

    /// Current number of candidates.
    pub fn candidate_count(&self) -> usize {
        self.cands.len()
    }

    /// Figures of the last refining proposal.
    pub fn stats(&self) -> IterationStats {
        self.stats
    }

    fn to_phys(&self, u: &[f64]) -> Vec<f64> {
        u.iter().enumerate().map(|(j, v)| self.spec.lower[j] + v * (self.spec.upper[j] - self.spec.lower[j])).collect()
    }

    fn to_unit(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .enumerate()
            .map(|(j, v)| ((v - self.spec.lower[j]) / (self.spec.upper[j] - self.spec.lower[j])).clamp(0.0, 1.0))
            .collect()
    }

    /// The next experiment, or why there is none. May ask the oracle for objective values.
    pub fn propose(&mut self, oracle: &mut dyn Oracle) -> Result<Proposal, LearnError> {
        let n = self.experiments.len();
        if n >= self.spec.budget {
            return Ok(Proposal::Done(StopReason::Budget));
        }
        if n < self.design.len() {
            let u = self.design[n].clone();
            self.pending = Some((u.clone(), self.r_initial));
            return Ok(Proposal::Experiment { point: self.to_phys(&u), phase: Phase::Design, p_optimum: None });
        }
        let mut refinements = 0;
        let mut regenerated = false;
        let mut random_rounds = 0;
        let (mut fit_s, mut select_s) = (0.0, 0.0);
        loop {
            self.evaluate_pending(oracle)?;
            if self.noise.is_some() {
                // The recommendation (x_best of the noisy mode) needs the GPs of every
                // experiment; a new one gets finer candidates around it (step 17), which
                // need their objective values first.
                self.ensure_fitted()?;
                if self.update_recommendation() {
                    continue;
                }
            }
            if let (StopRule::Patience(p), Some(_)) = (self.settings.stop, self.incumbent)
                && n - self.last_improvement >= p
            {
                return Ok(Proposal::Done(StopReason::Patience { since: n - self.last_improvement }));
            }
            if let Some(b) = self.incumbent
                && !self.settings.keep_worse
            {
                let fb = self.experiments[b].f;
                self.retain(|c| c.f < fb);
            }
            if self.cands.is_empty() {
                // Pruning and improvement have used up the pool: sample the neighbourhoods of
                // every tested point again (the GPs now know more than when they were pruned).
                if !regenerated {
                    regenerated = true;
                    if self.regenerate() > 0 {
                        continue;
                    }
                }
                if self.refine_best() {
                    continue;
                }
                // The lattice is at its finest: a budget is not left unspent for that.
                if self.settings.stop != StopRule::Converged && random_rounds < MAX_RANDOM_ROUNDS {
                    random_rounds += 1;
                    self.sample_random();
                    continue;
                }
                return Ok(Proposal::Done(match self.settings.stop {
                    StopRule::Converged => StopReason::NoCandidates,
                    _ => StopReason::Exhausted { rounds: random_rounds },
                }));
            }
            let t0 = Instant::now();
            let refit = self.ensure_fitted()?;
            fit_s += t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let pc = self.feasibility();
            // The chance that some candidate is feasible and better than x_best.
            let f_best = self.incumbent.map_or(f64::INFINITY, |b| self.experiments[b].f);
            let p_none: f64 = self.cands.iter().zip(&pc).filter(|(c, _)| c.f < f_best).map(|(_, p)| 1.0 - p).product();
            let p_improve = 1.0 - p_none;
            // Nothing here is likely to improve: look closer around x_best first — to the
            // finest spacing before declaring convergence, one level per proposal otherwise
            // (more would send eq 7.4 creeping around x_best at ever finer steps instead of
            // exploring the boundary: TP10 stalls at −292 of −310 that way).
            let levels = if self.settings.stop == StopRule::Converged { 64 } else { 1 };
            if self.incumbent.is_some() && p_improve < self.settings.stop_probability && refinements < levels {
                select_s += t1.elapsed().as_secs_f64();
                refinements += 1;
                if self.refine_best() {
                    continue;
                }
                if self.settings.stop == StopRule::Converged {
                    return Ok(Proposal::Done(StopReason::Converged { p_improve }));
                }
            }
            let f: Vec<f64> = self.cands.iter().map(|c| c.f).collect();
            let pick = select::pick(&f, &pc).expect("candidates are not empty");
            let mut remove = select::prune(&pc, &self.settings.prune);
            remove[pick.index] = true;
            let pruned = remove.iter().filter(|r| **r).count() - 1;
            let chosen = self.cands[pick.index].clone();
            let mut k = 0;
            self.retain(|_| {
                k += 1;
                !remove[k - 1]
            });
            self.stats = IterationStats {
                candidates: f.len(),
                tested: n,
                fit_s,
                select_s: select_s + t1.elapsed().as_secs_f64(),
                refit,
                pruned,
                p_improve,
            };
            let point = self.to_phys(&chosen.u);
            self.pending = Some((chosen.u, chosen.resolution));
            return Ok(Proposal::Experiment { point, phase: Phase::Refine, p_optimum: Some(pick.p_optimum) });
        }
    }

    /// Fits the GPs on every experiment unless that is done; whether the hyperparameters were
    /// re-optimised.
    fn ensure_fitted(&mut self) -> Result<bool, LearnError> {
        let n = self.experiments.len();
        if self.gps.as_ref().is_some_and(|(at, _)| *at == n) {
            return Ok(false);
        }
        let (gps, refit) = self.fit()?;
        // Noisy mode: the scatter of one measurement, each constraint's (module docs).
        self.noise_var = match &self.noise {
            Some(m) => gps.iter().zip(&m.floor_sd).map(|(g, f)| g.noise_var_unbiased().max(f * f)).collect(),
            None => Vec::new(),
        };
        self.gps = Some((n, gps));
        self.fit_id += 1;
        Ok(refit)
    }

    /// Noisy mode: the recommendation from the current GPs (module docs); when it moves to
    /// another point, that point becomes x_best and gets finer candidates (step 17, or step 6
    /// for the first one). Returns whether x_best changed.
    fn update_recommendation(&mut self) -> bool {
        let Some(noise) = &self.noise else { return false };
        let Some((_, gps)) = &self.gps else { return false };
        let (confidence, z, asked) = (self.settings.confidence, noise.z, 1.0 - noise.alpha);
        let mut scratch = PredictScratch::default();
        let mut seen: HashSet<Key> = HashSet::new();
        let mut points: Vec<Scored> = Vec::new();
        for (i, e) in self.experiments.iter().enumerate() {
            let u = &self.tested_u[i * self.dim..(i + 1) * self.dim];
            if e.failed.is_some() || !seen.insert(key(u)) {
                continue;
            }
            let (mut sure, mut p_next) = (1.0, 1.0);
            for (gp, sn2) in gps.iter().zip(&self.noise_var) {
                let (m, v) = gp.predict(u, &mut scratch);
                sure *= select::prob_nonnegative(m - z * sn2.sqrt(), v);
                p_next *= select::prob_nonnegative(m, v + sn2);
            }
            points.push(Scored { index: i, f: e.f, sure, p_next });
        }
        // Lowest f, then the higher chance of passing.
        let lowest = |keep: &dyn Fn(&Scored) -> bool| {
            points.iter().filter(|p| keep(p)).min_by(|a, b| a.f.total_cmp(&b.f).then(b.p_next.total_cmp(&a.p_next))).copied()
        };
        let sure = lowest(&|p| p.sure >= confidence);
        // x_best is a point the learner is sure of. What it answers falls back, so that it
        // always has an answer: the best point predicted to pass (not yet sure), else the
        // point most likely to pass; `confident` says which.
        let answer = sure
            .map(|p| (p, true))
            .or_else(|| lowest(&|p| p.p_next >= asked).map(|p| (p, false)))
            .or_else(|| points.iter().max_by(|a, b| a.p_next.total_cmp(&b.p_next)).map(|p| (*p, false)));
        self.recommendation = answer.map(|(p, confident)| Recommendation {
            sure: Some(p.sure),
            confident,
            ..self.recommendation_at(p.index, Some(p.p_next))
        });
        let new = sure.map(|p| p.index);
        if new == self.incumbent {
            return false;
        }
        let first = self.incumbent.is_none();
        self.incumbent = new;
        let Some(i) = new else { return true };
        self.last_improvement = self.experiments.len();
        let u = self.tested_u[i * self.dim..(i + 1) * self.dim].to_vec();
        let r = if first { self.r_initial } else { self.experiments[i].resolution };
        self.best_spacing = r / 4.0;
        self.add_neighbours(&u, self.best_spacing);
        true
    }

    /// New candidates at random when the lattice is exhausted: uniform in the box, and
    /// around x_best at distances from the finest spacing to a quarter of the box
    /// (log-uniform), so that both a missed basin and a closer look at x_best are possible.
    fn sample_random(&mut self) -> usize {
        let count = 20 * self.dim;
        let mut added = 0;
        let centre = self.incumbent.map(|b| self.tested_u[b * self.dim..(b + 1) * self.dim].to_vec());
        let (lo, hi) = (self.settings.min_resolution.ln(), 0.25f64.ln());
        let r = self.r_initial / 4.0;
        for _ in 0..count {
            let p: Vec<f64> = (0..self.dim).map(|_| self.rng.random::<f64>()).collect();
            added += self.add_candidate(&snap(&p), r) as usize;
            if let Some(c) = &centre {
                let radius = (lo + (hi - lo) * self.rng.random::<f64>()).exp();
                let p: Vec<f64> =
                    c.iter().map(|v| (v + radius * (2.0 * self.rng.random::<f64>() - 1.0)).clamp(0.0, 1.0)).collect();
                let dyadic = 2f64.powi(radius.log2().floor() as i32).max(self.settings.min_resolution);
                added += self.add_candidate(&snap(&p), dyadic) as usize;
            }
        }
        added
    }

    /// Records an experiment's outcome at `point` (normally the last proposal; any point in
    /// the box is accepted, e.g. when replaying a file).
    pub fn record(&mut self, point: &[f64], outcome: Outcome) -> Result<&Experiment, LearnError> {
        self.record_as(point, outcome, None)
    }

    /// Records a repeat of the recommendation after learning ([`Phase::Confirm`]): data like
    /// any experiment, outside the budget.
    pub fn record_confirmation(&mut self, point: &[f64], outcome: Outcome) -> Result<&Experiment, LearnError> {
        self.record_as(point, outcome, Some(Phase::Confirm))
    }

    /// Records an experiment that could not be run at `point` (f known, `why` the client's
    /// reason): counted, never proposed again, no data for the GPs.
    pub fn record_failed(&mut self, point: &[f64], f: f64, why: &str) -> Result<&Experiment, LearnError> {
        let n = self.experiments.len();
        self.check_point(n, point)?;
        if !f.is_finite() {
            return Err(LearnError::BadResult(format!("experiment {n}: f = {f} is not finite")));
        }
        let u = self.to_unit(point);
        let k = key(&u);
        let resolution = self.claim(&k);
        let phase = if n < self.design.len() { Phase::Design } else { Phase::Refine };
        self.experiments.push(Experiment {
            index: n,
            phase,
            point: point.to_vec(),
            f,
            g: Vec::new(),
            feasible: false,
            resolution,
            failed: Some(why.to_string()),
        });
        self.tested_u.extend_from_slice(&u);
        self.tested.insert(k);
        Ok(&self.experiments[n])
    }

    /// The sampling resolution of the point with key `k` about to be recorded (the pending
    /// proposal's, else its candidate's, else half the design's), and its candidate removed.
    fn claim(&mut self, k: &Key) -> f64 {
        let pending = self.pending.take().filter(|(pu, _)| key(pu) == *k).map(|(_, r)| r);
        let candidate = self.cand_index.get(k).copied();
        let resolution = pending.or(candidate.map(|i| self.cands[i].resolution)).unwrap_or(self.r_initial / 2.0);
        if let Some(i) = candidate {
            self.remove_at(i);
        }
        resolution
    }

    fn check_point(&self, n: usize, point: &[f64]) -> Result<(), LearnError> {
        if point.len() != self.dim {
            return Err(LearnError::BadResult(format!(
                "experiment {n}: point has {} values, expected {}",
                point.len(),
                self.dim
            )));
        }
        for (j, v) in point.iter().enumerate() {
            let (a, b) = (self.spec.lower[j], self.spec.upper[j]);
            let slack = 1e-9 * (b - a);
            if !v.is_finite() || *v < a - slack || *v > b + slack {
                return Err(LearnError::BadResult(format!("experiment {n}: point[{j}] = {v} is outside [{a}, {b}]")));
            }
        }
        Ok(())
    }

    fn record_as(&mut self, point: &[f64], outcome: Outcome, phase: Option<Phase>) -> Result<&Experiment, LearnError> {
        let n = self.experiments.len();
        self.check_point(n, point)?;
        if !outcome.f.is_finite() {
            return Err(LearnError::BadResult(format!("experiment {n}: f = {} is not finite", outcome.f)));
        }
        if outcome.g.len() != self.spec.n_constraints {
            return Err(LearnError::BadResult(format!(
                "experiment {n}: {} constraint values, expected {}",
                outcome.g.len(),
                self.spec.n_constraints
            )));
        }
        if let Some(i) = outcome.g.iter().position(|v| !v.is_finite()) {
            return Err(LearnError::BadResult(format!("experiment {n}: g[{i}] = {} is not finite", outcome.g[i])));
        }
        let u = self.to_unit(point);
        let k = key(&u);
        let resolution = self.claim(&k);
        let phase = phase.unwrap_or(if n < self.design.len() { Phase::Design } else { Phase::Refine });
        let feasible = outcome.g.iter().all(|v| *v >= 0.0);
        self.experiments.push(Experiment {
            index: n,
            phase,
            point: point.to_vec(),
            f: outcome.f,
            g: outcome.g,
            feasible,
            resolution,
            failed: None,
        });
        self.tested_u.extend_from_slice(&u);
        self.tested.insert(k);
        // Step 4 / 13: candidates around the tested point at half its resolution.
        self.add_neighbours(&u, resolution / 2.0);
        if self.noise.is_some() {
            // A repeat here is a candidate like any other (its f is known).
            self.add_candidate(&u, resolution);
        }
        let f_new = self.experiments[n].f;
        if feasible && self.best.is_none_or(|b| f_new < self.experiments[b].f) {
            self.best = Some(n);
            if self.noise.is_none() {
                // x_best of the chapter: the best feasible measurement.
                self.incumbent = Some(n);
                self.last_improvement = n + 1;
                if phase == Phase::Refine {
                    // Step 17: finer candidates around the new best.
                    self.best_spacing = resolution / 4.0;
                    self.add_neighbours(&u, self.best_spacing);
                }
            }
        }
        if n + 1 == self.design.len()
            && self.noise.is_none()
            && let Some(b) = self.best
        {
            // Step 6: after the design, finer candidates around its best point.
            self.best_spacing = self.r_initial / 4.0;
            let ub = self.to_unit(&self.experiments[b].point);
            self.add_neighbours(&ub, self.best_spacing);
        }
        Ok(&self.experiments[n])
    }

    /// Adds candidate points of the caller's choice (original units), e.g. a dense grid as
    /// in §7.4.2, with the sampling `resolution` their own neighbours derive from; returns
    /// how many were new (points outside the box or already known are skipped).
    pub fn add_candidates(&mut self, points: &[Vec<f64>], resolution: f64) -> Result<usize, LearnError> {
        if !(resolution > 0.0 && resolution <= 1.0) {
            return Err(LearnError::Spec { field: "resolution".into(), message: format!("{resolution} must be in (0, 1]") });
        }
        let mut added = 0;
        for (i, x) in points.iter().enumerate() {
            if x.len() != self.dim || x.iter().any(|v| !v.is_finite()) {
                return Err(LearnError::BadResult(format!("candidate {i}: expected {} finite values, got {x:?}", self.dim)));
            }
            let inside = x.iter().enumerate().all(|(j, v)| *v >= self.spec.lower[j] && *v <= self.spec.upper[j]);
            if inside {
                let u = self.to_unit(x);
                added += self.add_candidate(&u, resolution) as usize;
            }
        }
        Ok(added)
    }

    /// Adds the axis neighbours u ± k·spacing e_i, k = 1…n_c, and the diagonal stencil
    /// points u + spacing·s, s ∈ {−1, 0, 1}^d (see [`Settings::diagonal`]), that are new and
    /// in the box.
    fn add_neighbours(&mut self, u: &[f64], spacing: f64) -> usize {
        if spacing < self.settings.min_resolution {
            return 0;
        }
        let mut added = 0;
        let mut p = u.to_vec();
        for i in 0..self.dim {
            for k in 1..=self.n_c {
                for sign in [-1.0, 1.0] {
                    p.copy_from_slice(u);
                    p[i] += sign * k as f64 * spacing;
                    added += self.add_candidate(&p, spacing) as usize;
                }
            }
        }
        let cap = self.settings.diagonal;
        if cap == 0 || self.dim < 2 {
            return added;
        }
        let full = 3f64.powi(self.dim as i32) - 1.0;
        let mut steps = vec![0i8; self.dim];
        if full <= cap as f64 {
            // Every s with at least two non-zero entries (one non-zero is an axis neighbour).
            for code in 0..full as usize + 1 {
                let mut c = code;
                for s in steps.iter_mut() {
                    *s = (c % 3) as i8 - 1;
                    c /= 3;
                }
                if steps.iter().filter(|s| **s != 0).count() < 2 {
                    continue;
                }
                for i in 0..self.dim {
                    p[i] = u[i] + steps[i] as f64 * spacing;
                }
                added += self.add_candidate(&p, spacing) as usize;
            }
        } else {
            for _ in 0..cap {
                loop {
                    for s in steps.iter_mut() {
                        *s = self.rng.random_range(-1i8..=1);
                    }
                    if steps.iter().filter(|s| **s != 0).count() >= 2 {
                        break;
                    }
                }
                for i in 0..self.dim {
                    p[i] = u[i] + steps[i] as f64 * spacing;
                }
                added += self.add_candidate(&p, spacing) as usize;
            }
        }
        added
    }

    /// Adds `p` as a candidate of resolution `spacing` if it is in the box and new.
    fn add_candidate(&mut self, p: &[f64], spacing: f64) -> bool {
        // The chapter's lattice holds the box's faces (its design is on them), so a neighbour
        // outside is dropped. A jittered design's lattice misses the faces, where constrained
        // optima often lie (TP10's, for one): there a neighbour outside moves onto the face.
        let onto_faces = self.settings.design == design::Design::Jittered;
        if !onto_faces && p.iter().any(|v| !(-1e-12..=1.0 + 1e-12).contains(v)) {
            return false;
        }
        let p: Vec<f64> = p.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let kp = key(&p);
        if (self.noise.is_none() && self.tested.contains(&kp)) || self.cand_index.contains_key(&kp) {
            return false;
        }
        self.cand_index.insert(kp, self.cands.len());
        self.cands.push(Candidate { u: p, resolution: spacing, f: f64::NAN, pc: f64::NAN, pc_fit: 0 });
        true
    }

    /// Halves the spacing around x_best and adds candidates there; false once below the
    /// finest resolution.
    fn regenerate(&mut self) -> usize {
        let mut added = 0;
        for i in 0..self.experiments.len() {
            let u = self.tested_u[i * self.dim..(i + 1) * self.dim].to_vec();
            let r = self.experiments[i].resolution;
            added += self.add_neighbours(&u, r / 2.0);
        }
        added
    }

    fn refine_best(&mut self) -> bool {
        let Some(b) = self.incumbent else { return false };
        let ub = self.to_unit(&self.experiments[b].point);
        loop {
            let s = self.best_spacing / 2.0;
            if s < self.settings.min_resolution {
                return false;
            }
            self.best_spacing = s;
            if self.add_neighbours(&ub, s) > 0 {
                return true;
            }
        }
    }

    fn remove_at(&mut self, i: usize) {
        let c = self.cands.swap_remove(i);
        self.cand_index.remove(&key(&c.u));
        if i < self.cands.len() {
            self.cand_index.insert(key(&self.cands[i].u), i);
        }
    }

    fn retain(&mut self, mut keep: impl FnMut(&Candidate) -> bool) {
        self.cands.retain(|c| keep(c));
        self.cand_index.clear();
        for (i, c) in self.cands.iter().enumerate() {
            self.cand_index.insert(key(&c.u), i);
        }
    }

    /// Asks the oracle for f at every candidate that has none yet (one batch).
    fn evaluate_pending(&mut self, oracle: &mut dyn Oracle) -> Result<(), LearnError> {
        let idx: Vec<usize> = (0..self.cands.len()).filter(|&i| self.cands[i].f.is_nan()).collect();
        if idx.is_empty() {
            return Ok(());
        }
        let pts: Vec<Vec<f64>> = idx.iter().map(|&i| self.to_phys(&self.cands[i].u)).collect();
        let f = oracle.objective(&pts)?;
        if f.len() != pts.len() {
            return Err(LearnError::BadResult(format!("{} objective values for {} points", f.len(), pts.len())));
        }
        for (k, &i) in idx.iter().enumerate() {
            if !f[k].is_finite() {
                return Err(LearnError::BadResult(format!("objective at {:?} is {}", pts[k], f[k])));
            }
            self.cands[i].f = f[k];
        }
        Ok(())
    }

    /// One GP per constraint on all tested points (step 7 / 9), and whether the
    /// hyperparameters were re-optimised.
    fn fit(&mut self) -> Result<(Vec<Gp>, bool), LearnError> {
        let n = self.experiments.len();
        let growth = self.settings.refit_growth;
        let due: Vec<bool> =
            self.fitted_at.iter().map(|&at| at == 0 || n >= at + ((at as f64 * growth).ceil() as usize).max(1)).collect();
        let mut optimise = due.clone();
        if !self.settings.refit_all && n > super::gp::WARM_ONLY_ABOVE {
            // One refit per iteration, the stalest first; the others stay warm.
            let stalest = (0..due.len()).filter(|&c| due[c]).min_by_key(|&c| self.fitted_at[c]);
            optimise.iter_mut().enumerate().for_each(|(c, o)| *o = Some(c) == stalest);
        }
        for (c, &o) in optimise.iter().enumerate() {
            if o {
                self.fitted_at[c] = n;
            }
        }
        let mut gps = Vec::with_capacity(self.spec.n_constraints);
        // Failed experiments measured nothing.
        let measured: Vec<usize> = (0..n).filter(|&j| self.experiments[j].failed.is_none()).collect();
        let x: Vec<f64> =
            measured.iter().flat_map(|&j| self.tested_u[j * self.dim..(j + 1) * self.dim].iter().copied()).collect();
        let mut y = vec![0.0; measured.len()];
        for c in 0..self.spec.n_constraints {
            for (yj, &j) in y.iter_mut().zip(&measured) {
                *yj = self.experiments[j].g[c];
            }
            let mut settings = self.settings.gp;
            if let Some(noise) = &self.noise {
                // Repeats at one point need a noise term to keep K positive definite.
                settings.noise_bounds.0 = settings.noise_bounds.0.max(1e-6);
                settings.noise_floor_sd = settings.noise_floor_sd.max(noise.floor_sd[c]);
            }
            let gp = Gp::fit(&x, self.dim, &y, &settings, self.hyper[c].as_ref(), optimise[c] || self.hyper[c].is_none())?;
            self.hyper[c] = Some(gp.hyper().clone());
            gps.push(gp);
        }
        Ok((gps, optimise.iter().any(|o| *o)))
    }

    /// P^c of every candidate (eq 7.2–7.3) under the current GPs, computed for the
    /// candidates that do not have it yet; in the noisy mode with the margin z·σ_n,i.
    fn feasibility(&mut self) -> Vec<f64> {
        let Some((_, gps)) = &self.gps else { return vec![0.0; self.cands.len()] };
        let mut scratch = PredictScratch::default();
        let z = self.noise.as_ref().map_or(0.0, |n| n.z);
        let margin: Vec<f64> = (0..gps.len()).map(|i| self.noise_var.get(i).map_or(0.0, |v| z * v.sqrt())).collect();
        let id = self.fit_id;
        for c in self.cands.iter_mut().filter(|c| c.pc_fit != id) {
            let mut p = 1.0;
            for (gp, m0) in gps.iter().zip(&margin) {
                let (m, v) = gp.predict(&c.u, &mut scratch);
                p *= select::prob_nonnegative(m - m0, v);
                if p == 0.0 {
                    break;
                }
            }
            c.pc = p;
            c.pc_fit = id;
        }
        self.cands.iter().map(|c| c.pc).collect()
    }
}

/// What [`run`] reports as it goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// An experiment ran and was recorded (and persisted, when a store is given).
    Ran(&'a Experiment),
    /// An experiment came from the file being resumed (not run again).
    Replayed(&'a Experiment),
    /// The file's experiment `index` is not the one this learner would have chosen; it is
    /// used anyway.
    Diverged {
        /// Index in the file.
        index: usize,
    },
}

/// Runs the learner to the end: replays `replay` (experiments loaded from a file) instead of
/// running them, then asks `oracle` for new ones, passing each to `persist` before the next.
pub fn run(
    learner: &mut Learner,
    oracle: &mut dyn Oracle,
    replay: Vec<Experiment>,
    persist: &mut dyn FnMut(&Experiment) -> Result<(), LearnError>,
    on_event: &mut dyn FnMut(&Learner, Event<'_>),
) -> Result<StopReason, LearnError> {
    let mut replay = replay.into_iter().peekable();
    loop {
        // Confirmations are not proposals: they replay as they were.
        while let Some(e) = replay.next_if(|e| e.phase == Phase::Confirm) {
            let exp = learner.record_confirmation(&e.point, Outcome { f: e.f, g: e.g })?.clone();
            on_event(learner, Event::Replayed(&exp));
        }
        let point = match learner.propose(oracle)? {
            Proposal::Done(reason) => return Ok(reason),
            Proposal::Experiment { point, .. } => point,
        };
        if let Some(e) = replay.next() {
            let same = e.point.len() == point.len()
                && e.point.iter().zip(&point).all(|(a, b)| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs())));
            if !same {
                on_event(learner, Event::Diverged { index: e.index });
            }
            let exp = match &e.failed {
                Some(why) => learner.record_failed(&e.point, e.f, why)?.clone(),
                None => learner.record(&e.point, Outcome { f: e.f, g: e.g })?.clone(),
            };
            on_event(learner, Event::Replayed(&exp));
        } else {
            let exp = match oracle.experiment(&point) {
                Ok(outcome) => learner.record(&point, outcome)?.clone(),
                Err(LearnError::Failed(why)) => {
                    let f = oracle.objective(std::slice::from_ref(&point))?;
                    let f = f.first().copied().ok_or_else(|| LearnError::BadResult("no objective value".into()))?;
                    learner.record_failed(&point, f, &why)?.clone()
                }
                Err(e) => return Err(e),
            };
            persist(&exp)?;
            on_event(learner, Event::Ran(&exp));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f = x1 + x2 on [0, 1]², one constraint g = x1² + x2² − 0.5 ≥ 0 (outside a circle):
    /// the optimum is on the circle where it crosses an axis, f* = √0.5 ≈ 0.7071.
    struct Circle {
        experiments: usize,
    }

    impl Oracle for Circle {
        fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
            Ok(points.iter().map(|p| p[0] + p[1]).collect())
        }
        fn experiment(&mut self, p: &[f64]) -> Result<Outcome, LearnError> {
            self.experiments += 1;
            Ok(Outcome { f: p[0] + p[1], g: vec![p[0] * p[0] + p[1] * p[1] - 0.5] })
        }
    }

    fn spec(budget: usize) -> Spec {
        Spec { lower: vec![0.0, 0.0], upper: vec![1.0, 1.0], n_constraints: 1, budget, seed: 1, ..Default::default() }
    }

    #[test]
    fn finds_the_constrained_optimum() {
        let mut l = Learner::new(spec(60), Settings::default()).unwrap();
        let mut o = Circle { experiments: 0 };
        let reason = run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        let best = l.best().unwrap();
        assert!(best.feasible);
        assert!(best.f < 0.5f64.sqrt() * 1.01, "best {best:?} after {} experiments ({reason:?})", o.experiments);
        assert_eq!(o.experiments, l.experiments().len());
        // The design came first, in order.
        assert!(l.experiments()[..9].iter().all(|e| e.phase == Phase::Design));
    }

    #[test]
    fn never_repeats_a_point_and_stays_in_the_box() {
        let mut l = Learner::new(spec(40), Settings::default()).unwrap();
        let mut o = Circle { experiments: 0 };
        run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        let pts: Vec<&Vec<f64>> = l.experiments().iter().map(|e| &e.point).collect();
        for i in 0..pts.len() {
            assert!(pts[i].iter().all(|v| (0.0..=1.0).contains(v)));
            for j in 0..i {
                assert_ne!(pts[i], pts[j], "experiments {j} and {i}");
            }
        }
    }

    #[test]
    fn replay_reproduces_the_same_run() {
        let mut a = Learner::new(spec(30), Settings::default()).unwrap();
        run(&mut a, &mut Circle { experiments: 0 }, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        // Resume from the first 12 experiments: no divergence, and the same run in the end.
        let total = a.experiments().len();
        assert!(total > 14, "{total}");
        let mut b = Learner::new(spec(30), Settings::default()).unwrap();
        let mut o = Circle { experiments: 0 };
        let mut diverged = false;
        run(&mut b, &mut o, a.experiments()[..12].to_vec(), &mut |_| Ok(()), &mut |_, e| {
            diverged |= matches!(e, Event::Diverged { .. })
        })
        .unwrap();
        assert!(!diverged);
        assert_eq!(o.experiments, total - 12, "only the missing experiments run");
        assert_eq!(a.experiments(), b.experiments());
    }

    /// The circle with measurement noise: g = x1² + x2² − 0.5 + ε, ε ~ N(0, σ²). The chance
    /// that the next experiment at x passes is Φ((x1² + x2² − 0.5)/σ) exactly.
    struct NoisyCircle {
        sd: f64,
        rng: Xoshiro256PlusPlus,
    }

    impl NoisyCircle {
        fn p_pass(&self, x: &[f64]) -> f64 {
            select::prob_nonnegative(x[0] * x[0] + x[1] * x[1] - 0.5, self.sd * self.sd)
        }
    }

    impl Oracle for NoisyCircle {
        fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
            Ok(points.iter().map(|p| p[0] + p[1]).collect())
        }
        fn experiment(&mut self, p: &[f64]) -> Result<Outcome, LearnError> {
            // Box–Muller.
            let (a, b): (f64, f64) = (self.rng.random(), self.rng.random());
            let eps = (-2.0 * (1.0 - a).ln()).sqrt() * (2.0 * core::f64::consts::PI * b).cos() * self.sd;
            Ok(Outcome { f: p[0] + p[1], g: vec![p[0] * p[0] + p[1] * p[1] - 0.5 + eps] })
        }
    }

    #[test]
    fn noisy_mode_recommends_points_that_pass_the_next_experiment() {
        // σ = 0.05: the robust optimum (P(pass) = 0.95) is at r² = 0.5 + 1.645 σ, f = 0.763;
        // the deterministic optimum f = 0.707 passes half of the time.
        let sd = 0.05;
        let (mut robust_ok, mut chapter_ok, seeds) = (0, 0, 10);
        for seed in 0..seeds {
            let mut noisy = spec(60);
            noisy.seed = seed;
            noisy.noise = Some(crate::learn::Noise::fitted());
            let mut l = Learner::new(noisy, Settings::default()).unwrap();
            let mut o = NoisyCircle { sd, rng: Xoshiro256PlusPlus::seed_from_u64(seed) };
            let reason = run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
            assert_eq!(reason, StopReason::Budget, "runs to its budget");
            let r = l.recommend().unwrap().expect("some point is recommended");
            let p_true = o.p_pass(&r.point);
            let p_pred = r.p_feasible.unwrap();
            assert!(p_pred >= 0.95 && r.confident, "{r:?}");
            assert!(!(r.trials >= 2 && r.passed <= 1), "recommends a point that passed once in {} trials: {r:?}", r.trials);
            // Not needlessly timid: within 10 % of the robust optimum's objective.
            assert!(r.f < 0.763 * 1.1, "seed {seed}: {r:?}");
            robust_ok += (p_true >= 0.95) as usize;
            // The chapter's mode on the same noise: its best trial.
            let mut plain = spec(60);
            plain.seed = seed;
            let mut l = Learner::new(plain, Settings::default()).unwrap();
            let mut o = NoisyCircle { sd, rng: Xoshiro256PlusPlus::seed_from_u64(seed) };
            run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
            chapter_ok += (o.p_pass(&l.best().unwrap().point) >= 0.95) as usize;
        }
        // State the rates: the robust recommendation meets 1 − α in most seeds, the
        // chapter's best single trial rarely.
        eprintln!("true P(pass) ≥ 0.95: noisy mode {robust_ok}/{seeds} seeds, chapter's mode {chapter_ok}/{seeds}");
        assert!(robust_ok >= 8, "noisy mode: {robust_ok}/{seeds}");
        assert!(chapter_ok < robust_ok, "chapter {chapter_ok} vs noisy {robust_ok}");
    }

    #[test]
    fn the_default_never_stops_with_budget_left() {
        // A 1-D problem whose lattice runs out quickly: f = x, g = x − 0.3 (deterministic).
        struct Line;
        impl Oracle for Line {
            fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
                Ok(points.iter().map(|p| p[0]).collect())
            }
            fn experiment(&mut self, p: &[f64]) -> Result<Outcome, LearnError> {
                Ok(Outcome { f: p[0], g: vec![p[0] - 0.3] })
            }
        }
        let spec = Spec { lower: vec![0.0], upper: vec![1.0], n_constraints: 1, budget: 80, ..Default::default() };
        let mut l = Learner::new(spec.clone(), Settings::default()).unwrap();
        let reason = run(&mut l, &mut Line, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        // Either the budget is spent, or the stop says exactly why.
        match reason {
            StopReason::Budget => assert_eq!(l.experiments().len(), 80),
            StopReason::Exhausted { rounds } => assert!(rounds > 0 && reason.label().contains("budget left")),
            other => panic!("stopped by {other:?} with the default rule"),
        }
        assert!(
            (l.best().unwrap().f - 0.3).abs() < 1e-3,
            "{:?} {reason:?} {:?}",
            l.best(),
            l.experiments().iter().map(|e| e.point[0]).collect::<Vec<_>>()
        );
        // The chapter's rule stops early, and says so.
        let mut l = Learner::new(spec, Settings { stop: StopRule::Converged, ..Settings::default() }).unwrap();
        let reason = run(&mut l, &mut Line, Vec::new(), &mut |_| Ok(()), &mut |_, _| {}).unwrap();
        assert!(matches!(reason, StopReason::Converged { .. } | StopReason::NoCandidates), "{reason:?}");
        assert!(l.experiments().len() < 80);
        assert_eq!("patience:5".parse::<StopRule>(), Ok(StopRule::Patience(5)));
        assert!("patience:0".parse::<StopRule>().is_err());
    }

    #[test]
    fn bad_outcomes_are_errors() {
        let mut l = Learner::new(spec(5), Settings::default()).unwrap();
        let e = l.record(&[0.5, 0.5], Outcome { f: 1.0, g: vec![] }).unwrap_err();
        assert!(e.to_string().contains("0 constraint values, expected 1"), "{e}");
        let e = l.record(&[0.5, 2.0], Outcome { f: 1.0, g: vec![0.0] }).unwrap_err();
        assert!(e.to_string().contains("point[1] = 2 is outside [0, 1]"), "{e}");
        let e = l.record(&[0.5, 0.5], Outcome { f: f64::NAN, g: vec![0.0] }).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let bad = Spec { lower: vec![0.0], upper: vec![0.0], n_constraints: 1, budget: 3, seed: 0, ..Default::default() };
        let e = Learner::new(bad, Settings::default()).unwrap_err();
        assert!(e.to_string().contains("upper[0]"), "{e}");
    }
}
