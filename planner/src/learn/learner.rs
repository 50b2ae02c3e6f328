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
//! - **Convergence** ("terminate if x_best has converged", step 18), with `converge`: when
//!   the probability that any remaining candidate is feasible, 1 − Π(1 − P^c), is below
//!   `stop_probability`, or no candidate is left, the candidates around x_best are refined
//!   to half their spacing; once that spacing is below `min_resolution`, learning has
//!   converged. Optionally also after `patience` experiments without improvement.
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
    /// With `converge`: when the chance that any candidate better than x_best is feasible
    /// drops below this, the candidates around x_best are refined, and learning stops once
    /// they are at `min_resolution` and still hopeless.
    pub stop_probability: f64,
    /// Keep candidates with f ≥ f(x_best) in the ranking (the chapter's literal reading).
    pub keep_worse: bool,
    /// Stop on convergence; without it the learner runs to the budget (benchmarks), and
    /// when nothing better looks feasible eq 7.4 picks among the worse candidates.
    pub converge: bool,
    /// Also converge after this many experiments without a better feasible point.
    pub patience: Option<usize>,
    /// Refit hyperparameters when the data grew by this fraction since the last fit (they
    /// are reused, warm, in between).
    pub refit_growth: f64,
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
            converge: true,
            keep_worse: false,
            patience: None,
            refit_growth: 0.1,
            neighbours: None,
            diagonal: 80,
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
}

impl StopReason {
    /// A short label for reports.
    pub fn label(&self) -> String {
        match self {
            StopReason::Budget => "budget spent".into(),
            StopReason::NoCandidates => "converged: no candidate left that could improve".into(),
            StopReason::Converged { p_improve } => format!("converged: P(any candidate better and feasible) = {p_improve:.1e}"),
            StopReason::Patience { since } => format!("converged: no improvement in {since} experiments"),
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

type Key = Vec<i64>;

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
    best: Option<usize>,
    /// Spacing of the latest candidates generated around x_best.
    best_spacing: f64,
    last_improvement: usize,
    /// The last proposal (normalised) and its resolution.
    pending: Option<(Vec<f64>, f64)>,
    hyper: Vec<Option<Hyper>>,
    fitted_at: usize,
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
        if settings.neighbours == Some(0) {
            return bad("neighbours", "must be at least 1".into());
        }
        let dim = spec.dim();
        let (n_c, r_initial) = design::table_7_1(dim);
        let design = design::exploratory(dim, spec.seed);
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
            best_spacing: r_initial,
            last_improvement: 0,
            pending: None,
            fitted_at: 0,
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

    /// The best feasible experiment so far.
    pub fn best(&self) -> Option<&Experiment> {
        self.best.map(|i| &self.experiments[i])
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
        if let (Some(p), Some(_)) = (self.settings.patience, self.best)
            && n - self.last_improvement >= p
        {
            return Ok(Proposal::Done(StopReason::Patience { since: n - self.last_improvement }));
        }
        let mut refinements = 0;
        let mut regenerated = false;
        loop {
            self.evaluate_pending(oracle)?;
            if let Some(b) = self.best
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
                return Ok(Proposal::Done(StopReason::NoCandidates));
            }
            let t0 = Instant::now();
            let gps = self.fit()?;
            let fit_s = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let pc = self.feasibility(&gps);
            // The chance that some candidate is feasible and better than x_best.
            let f_best = self.best.map_or(f64::INFINITY, |b| self.experiments[b].f);
            let p_none: f64 = self.cands.iter().zip(&pc).filter(|(c, _)| c.f < f_best).map(|(_, p)| 1.0 - p).product();
            let p_improve = 1.0 - p_none;
            if self.settings.converge && self.best.is_some() && p_improve < self.settings.stop_probability && refinements < 64 {
                // Before declaring convergence, look closer around x_best.
                refinements += 1;
                if self.refine_best() {
                    continue;
                }
                return Ok(Proposal::Done(StopReason::Converged { p_improve }));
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
                select_s: t1.elapsed().as_secs_f64(),
                refit: self.fitted_at == n,
                pruned,
                p_improve,
            };
            let point = self.to_phys(&chosen.u);
            self.pending = Some((chosen.u, chosen.resolution));
            return Ok(Proposal::Experiment { point, phase: Phase::Refine, p_optimum: Some(pick.p_optimum) });
        }
    }

    /// Records an experiment's outcome at `point` (normally the last proposal; any point in
    /// the box is accepted, e.g. when replaying a file).
    pub fn record(&mut self, point: &[f64], outcome: Outcome) -> Result<&Experiment, LearnError> {
        let n = self.experiments.len();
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
        let resolution = match self.pending.take() {
            Some((pu, r)) if key(&pu) == k => r,
            _ => match self.cand_index.get(&k) {
                Some(&i) => self.cands[i].resolution,
                None => self.r_initial / 2.0,
            },
        };
        if let Some(&i) = self.cand_index.get(&k) {
            self.remove_at(i);
        }
        let phase = if n < self.design.len() { Phase::Design } else { Phase::Refine };
        let feasible = outcome.g.iter().all(|v| *v >= 0.0);
        self.experiments.push(Experiment {
            index: n,
            phase,
            point: point.to_vec(),
            f: outcome.f,
            g: outcome.g,
            feasible,
            resolution,
        });
        self.tested_u.extend_from_slice(&u);
        self.tested.insert(k);
        // Step 4 / 13: candidates around the tested point at half its resolution.
        self.add_neighbours(&u, resolution / 2.0);
        if feasible && self.best.is_none_or(|b| outcome.f < self.experiments[b].f) {
            self.best = Some(n);
            self.last_improvement = n + 1;
            if phase == Phase::Refine {
                // Step 17: finer candidates around the new best.
                self.best_spacing = resolution / 4.0;
                self.add_neighbours(&u, self.best_spacing);
            }
        }
        if n + 1 == self.design.len()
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
        if p.iter().any(|v| !(-1e-12..=1.0 + 1e-12).contains(v)) {
            return false;
        }
        let p: Vec<f64> = p.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let kp = key(&p);
        if self.tested.contains(&kp) || self.cand_index.contains_key(&kp) {
            return false;
        }
        self.cand_index.insert(kp, self.cands.len());
        self.cands.push(Candidate { u: p, resolution: spacing, f: f64::NAN });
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
        let Some(b) = self.best else { return false };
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

    /// One GP per constraint on all tested points (step 7 / 9).
    fn fit(&mut self) -> Result<Vec<Gp>, LearnError> {
        let n = self.experiments.len();
        let grow = ((self.fitted_at as f64 * self.settings.refit_growth).ceil() as usize).max(1);
        let optimise = self.fitted_at == 0 || n >= self.fitted_at + grow;
        if optimise {
            self.fitted_at = n;
        }
        let mut gps = Vec::with_capacity(self.spec.n_constraints);
        let mut y = vec![0.0; n];
        for c in 0..self.spec.n_constraints {
            for (j, e) in self.experiments.iter().enumerate() {
                y[j] = e.g[c];
            }
            let gp = Gp::fit(
                &self.tested_u,
                self.dim,
                &y,
                &self.settings.gp,
                self.hyper[c].as_ref(),
                optimise || self.hyper[c].is_none(),
            )?;
            self.hyper[c] = Some(gp.hyper().clone());
            gps.push(gp);
        }
        Ok(gps)
    }

    /// P^c of every candidate (eq 7.2–7.3).
    fn feasibility(&self, gps: &[Gp]) -> Vec<f64> {
        let mut scratch = PredictScratch::default();
        self.cands
            .iter()
            .map(|c| {
                let mut p = 1.0;
                for gp in gps {
                    let (m, v) = gp.predict(&c.u, &mut scratch);
                    p *= select::prob_nonnegative(m, v);
                    if p == 0.0 {
                        break;
                    }
                }
                p
            })
            .collect()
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
    let mut replay = replay.into_iter();
    loop {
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
            let exp = learner.record(&e.point, Outcome { f: e.f, g: e.g })?.clone();
            on_event(learner, Event::Replayed(&exp));
        } else {
            let outcome = oracle.experiment(&point)?;
            let exp = learner.record(&point, outcome)?.clone();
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
        Spec { lower: vec![0.0, 0.0], upper: vec![1.0, 1.0], n_constraints: 1, budget, seed: 1 }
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

    #[test]
    fn bad_outcomes_are_errors() {
        let mut l = Learner::new(spec(5), Settings::default()).unwrap();
        let e = l.record(&[0.5, 0.5], Outcome { f: 1.0, g: vec![] }).unwrap_err();
        assert!(e.to_string().contains("0 constraint values, expected 1"), "{e}");
        let e = l.record(&[0.5, 2.0], Outcome { f: 1.0, g: vec![0.0] }).unwrap_err();
        assert!(e.to_string().contains("point[1] = 2 is outside [0, 1]"), "{e}");
        let e = l.record(&[0.5, 0.5], Outcome { f: f64::NAN, g: vec![0.0] }).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let bad = Spec { lower: vec![0.0], upper: vec![0.0], n_constraints: 1, budget: 3, seed: 0 };
        let e = Learner::new(bad, Settings::default()).unwrap_err();
        assert!(e.to_string().contains("upper[0]"), "{e}");
    }
}
