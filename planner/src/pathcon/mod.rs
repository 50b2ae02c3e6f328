//! `pathcon`: path-constrained, synchronised trajectories for all robots of a cell
//! (dissertation chapter 4, Algorithms 2–4).
//!
//! **Problem** (eq 4.2–4.8). Find joint trajectories Θ(s), s ∈ [0, 1], each a clamped cubic
//! B-spline θ_j(s) = Σ_c N_c(s) x_cj, such that every path constraint holds — frame F_i at
//! c_i(s) in frame R_i, within its tolerance variant (eq 4.12–4.16) — joint limits hold
//! (eq 4.3, 4.4), the motion is as fast as the speed limits allow (eq 4.2, via the surrogate
//! eq 4.18), and process constraints hold (minimum feed, cyclic motion eq 4.20).
//!
//! **Pipeline** (one call to [`plan`]):
//! 1. sampling resolution from the curvature-derivative peaks of the paths (eq 4.22);
//! 2. IK at every sample over the whole ensemble, all paths at once, each seeded from its
//!    neighbour so the branch stays continuous (unreachable samples are all listed);
//! 3. spline size from the peaks of the IK solutions and their derivatives (eq 4.23);
//! 4. seed splines fitted through the IK solutions (eq 4.24, least squares, ends fixed);
//! 5. successive refinement with Levenberg–Marquardt (`refine`): stage 1 pose error +
//!    execution time under joint limits, stage 2 adds the cyclic constraint; then a dense
//!    validation (`validate`) at `check_density` × the sample density: where the error
//!    exceeds half the tolerance between samples, samples are added there; where the
//!    optimiser cannot meet it at the samples, the control points grow (Algorithm 2's
//!    N_cp growth). Repeat until the validation holds or the time limit is reached;
//! 6. collision (`collide`): the pose-valid result is checked at the dense samples with
//!    exact distances; where bodies touch, samples are added there (adaptive collision
//!    checking) and stage 3 re-solves with everything, collision rows included, until the
//!    dense check finds every pair apart (Table 4.1's sequence: {t, pose} → {+c, +process}
//!    → {+collision});
//! 7. time scaling: the feed speed along the first path at cruise, slowed where the joint
//!    speed limits demand, checked as the executor checks it.
//!
//! The IK seed's branch is chosen at the first sample (the solution farthest from the joint
//! limits among 25 seeds around the start configuration); later samples follow it, and a step
//! that fails or jumps more than [`MAX_IK_STEP_RAD`] is redone by continuation in sub-steps.
//!
//! One spline with N_cp control points per joint replaces the dissertation's N_seg segments
//! of N_cp each: a uniform clamped spline with N_seg·(N_cp − 3) + 3 control points is the
//! same piecewise-cubic space with C² junctions built in, so continuity (eq 4.21, 4.26–4.27)
//! holds by construction and Algorithm 5's junction repair is not needed. The dissertation
//! split into segments because its dense interior-point solves grow with the cube of the
//! variables; the banded normal equations here grow linearly.
//!
//! IK with collision (Algorithm 3, step 4): when IK solutions put bodies in contact, all
//! samples are re-solved at once with pose and collision rows over the piecewise-linear path
//! through them, before the spline size is estimated.
//!
//! Not here: Algorithm 5's segment repair (see above), the chained relative constraints of
//! case 4, acceleration limits in the time scaling (the URDFs carry none).

mod band;
mod baseline;
mod curve;
mod refine;
pub mod scenario;
mod signal;
mod stages;
mod validate;

pub use band::Band;
pub use baseline::{BaselineResult, run as run_baselines};
pub use refine::RefineReport;
pub use scenario::{Scenario, ScenarioError};
pub use std::time::Instant;

use serde::Serialize;
use shared::ik::{EnsembleIk, IkError, IkSettings, RelativeTarget};
use shared::spline::{BSpline, FitOptions, TimeProfile, TimeScaling, fit};

use refine::Objective;
use stages::{PlanState, Stop};

use crate::trajectory::JointTrajectory;
use scenario::{PathConstraint, ProcessConfig};
use validate::Validation;

/// Spline degree (cubic: the dissertation's "third order", 4 control points per segment).
pub const DEGREE: usize = 3;
/// Orientation rows scale in the optimiser (m/rad), as in the IK.
pub const ROT_WEIGHT_M: f64 = 0.2;
/// Largest joint step between neighbouring IK samples before the step is redone by
/// continuation in sub-steps (rad or m): more means the IK jumped to another branch.
pub const MAX_IK_STEP_RAD: f64 = 0.3;
/// Refinement rounds (validate, add samples or control points, re-solve) at most.
pub const MAX_ROUNDS: usize = 16;

/// The time profile a process section names.
pub fn time_profile(p: &ProcessConfig) -> Result<TimeProfile, String> {
    let prof = p.profile.with_blend(p.blend_fraction);
    TimeScaling::new(prof, 1.0).map_err(|e| e.to_string())?;
    Ok(prof)
}

/// A sample with no IK solution.
#[derive(Debug, Clone, Serialize)]
pub struct Unreachable {
    /// Sample index.
    pub index: usize,
    /// Its s.
    pub s: f64,
    /// Best position error found (m).
    pub position_error_m: f64,
    /// Best orientation error found (rad).
    pub orientation_error_rad: f64,
}

/// What planning came to (Clarabel's `SolverStatus` is the model): a trajectory, or the
/// constraint that cannot be met and where, or the time limit. Callers that plan in loops
/// (setup search, assignment) take infeasibility as data.
#[derive(Debug, Clone)]
pub enum PlanOutcome {
    /// A trajectory that meets every constraint.
    Planned(Box<Plan>),
    /// A constraint cannot be met.
    Infeasible(Infeasible),
    /// The time limit ran out.
    TimedOut(TimedOut),
}

/// Which constraint cannot be met.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Constraint {
    /// Samples of the path have no IK solution continuing from their neighbour's.
    Reach,
    /// The tool cannot follow the path within its tolerance (eq 4.12–4.16).
    PathTolerance,
    /// Bodies cannot be kept apart along the path (the closest pair).
    Collision {
        /// The pair, `body – body`.
        pair: String,
    },
    /// The motion cannot end where it began (eq 4.20).
    Cyclic,
    /// The non-holonomic base would slide sideways (eq 4.19).
    NonholonomicSlip,
    /// The joint limits do not allow the minimum feed.
    MinFeed,
    /// The cell does not fit the trajectory message.
    Capacity,
}

impl core::fmt::Display for Constraint {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Reach => f.write_str("reachability"),
            Self::PathTolerance => f.write_str("path tolerance"),
            Self::Collision { pair } if pair.is_empty() => f.write_str("collision avoidance"),
            Self::Collision { pair } => write!(f, "collision avoidance ({pair})"),
            Self::Cyclic => f.write_str("cyclic motion (eq 4.20)"),
            Self::NonholonomicSlip => f.write_str("non-holonomic base (eq 4.19)"),
            Self::MinFeed => f.write_str("minimum feed"),
            Self::Capacity => f.write_str("message capacity"),
        }
    }
}

/// A plan that cannot meet a constraint: which, where, and what was reached.
#[derive(Debug, Clone, Serialize)]
pub struct Infeasible {
    /// The constraint.
    pub constraint: Constraint,
    /// Where it fails (values of s), when known.
    pub samples: Vec<f64>,
    /// For [`Constraint::Reach`]: every sample without a solution.
    pub unreachable: Vec<Unreachable>,
    /// What was reached, in words.
    pub detail: String,
}

impl core::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.constraint == Constraint::Reach {
            return f.write_str(&self.detail);
        }
        write!(f, "constraint not met: {}", self.constraint)?;
        if !self.detail.is_empty() {
            write!(f, ": {}", self.detail)?;
        }
        Ok(())
    }
}

/// A plan that ran out of time.
#[derive(Debug, Clone, Serialize)]
pub struct TimedOut {
    /// The stage.
    pub stage: &'static str,
    /// The limit (s).
    pub limit_s: f64,
    /// The best result so far.
    pub detail: String,
}

impl core::fmt::Display for TimedOut {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "time limit of {} s reached during {}: {}", self.limit_s, self.stage, self.detail)
    }
}

impl PlanOutcome {
    /// The plan, or what prevented it as an error-like value (for callers that only want a
    /// trajectory).
    pub fn planned(self) -> Result<Plan, NotPlanned> {
        match self {
            PlanOutcome::Planned(p) => Ok(*p),
            PlanOutcome::Infeasible(i) => Err(NotPlanned::Infeasible(i)),
            PlanOutcome::TimedOut(t) => Err(NotPlanned::TimedOut(t)),
        }
    }
}

/// Why there is no plan: the two outcomes that are not a plan.
#[derive(Debug, Clone)]
pub enum NotPlanned {
    /// A constraint cannot be met.
    Infeasible(Infeasible),
    /// Out of time.
    TimedOut(TimedOut),
}

impl core::fmt::Display for NotPlanned {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Infeasible(i) => write!(f, "{i}"),
            Self::TimedOut(t) => write!(f, "{t}"),
        }
    }
}

impl core::error::Error for NotPlanned {}

/// Why planning could not even be attempted to the end: bad input or a bug. Infeasibility and
/// time limits are outcomes ([`PlanOutcome`]), not errors.
#[derive(Debug, Clone)]
pub enum PlanError {
    /// The scenario is malformed (names the field).
    Scenario(ScenarioError),
    /// Something the planner should have caught earlier.
    Internal(String),
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "scenario: {e}"),
            Self::Internal(e) => write!(f, "internal: {e}"),
        }
    }
}

impl core::error::Error for PlanError {}

/// Wall time per stage (ms).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageTimes {
    /// Sampling resolution (eq 4.22).
    pub resolution_ms: f64,
    /// IK at the samples.
    pub ik_ms: f64,
    /// N_seg / N_cp estimate (eq 4.23).
    pub estimate_ms: f64,
    /// Seed fit (eq 4.24).
    pub fit_ms: f64,
    /// Refinement (all rounds, LM only).
    pub refine_ms: f64,
    /// Dense validations.
    pub validate_ms: f64,
    /// IK with collision and the dense exact collision checks.
    pub collision_ms: f64,
    /// Time scaling and wire checks.
    pub timing_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// IK figures.
#[derive(Debug, Clone, Default, Serialize)]
pub struct IkFigures {
    /// Samples solved.
    pub samples: usize,
    /// IK iterations (one FK + Jacobian each).
    pub fk_calls: usize,
    /// Worst position error at the samples (m).
    pub max_position_error_m: f64,
    /// Largest joint step between neighbouring samples (rad or m).
    pub max_joint_step: f64,
    /// Samples with bodies in contact before and after IK with collision.
    pub samples_in_contact: [usize; 2],
}

/// One refinement round.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    /// Control points per joint.
    pub n_ctrl: usize,
    /// Optimiser samples.
    pub samples: usize,
    /// Stage 1: pose + time.
    pub stage1: Option<RefineReport>,
    /// Stage 2: + the process constraints (cyclic, non-holonomic base), when asked for.
    pub stage2: Option<RefineReport>,
    /// Stage 3: everything with collision (after a collision was found).
    pub stage3: Option<RefineReport>,
    /// Dense worst position error after the round (m).
    pub max_position_error_m: f64,
    /// Dense worst orientation error (rad).
    pub max_orientation_error_rad: f64,
}

/// Collision figures of the result.
#[derive(Debug, Clone, Serialize)]
pub struct CollisionFigures {
    /// Bodies (links with geometry, obstacles).
    pub bodies: usize,
    /// Spheres over all bodies (their bounds make the broad phase).
    pub spheres: usize,
    /// Body pairs checked.
    pub pairs: usize,
    /// Optimiser margin (m).
    pub margin_m: f64,
    /// Final check: exact distances of the primitives (parry3d) at the dense samples.
    pub exact: crate::collision::Clearance,
    /// Links with geometry off every chain (not checked).
    pub unattached: Vec<String>,
}

/// Timing of the result.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TimingFigures {
    /// Duration (s).
    pub duration_s: f64,
    /// What the feed asks for (s).
    pub feed_duration_s: f64,
    /// The shortest the joint speed and acceleration limits allow (s).
    pub limit_duration_s: f64,
    /// "feed speed", or "joint speed limits" / "joint acceleration limits" with the joint
    /// that sets the duration.
    pub limited_by: String,
    /// Cruise feed along the first path (m/s).
    pub cruise_speed_mps: f64,
    /// The shortest duration the seed splines would have allowed (s).
    pub seed_limit_duration_s: f64,
}

/// Everything a plan measured.
#[derive(Debug, Clone, Serialize)]
pub struct PlanReport {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub file: String,
    /// Cell name.
    pub cell: String,
    /// Joints.
    pub joints: usize,
    /// Path constraints.
    pub paths: usize,
    /// Length of the first path (m).
    pub path_length_m: f64,
    /// Curvature-derivative peaks (eq 4.22), the largest over the paths.
    pub curvature_peaks: usize,
    /// Initial samples.
    pub samples_initial: usize,
    /// Final samples (after adaptive insertion).
    pub samples_final: usize,
    /// N_seg estimate (mode of the IK solutions' peaks).
    pub n_seg_estimate: usize,
    /// N_cp estimate per segment (eq 4.23).
    pub n_cp_estimate: usize,
    /// Control points per joint of the seed.
    pub n_ctrl_seed: usize,
    /// Control points per joint of the result.
    pub n_ctrl: usize,
    /// IK.
    pub ik: IkFigures,
    /// Dense check of the seed fit (before refinement).
    pub seed: Validation,
    /// Refinement rounds.
    pub rounds: Vec<Round>,
    /// Dense check of the result.
    pub validation: Validation,
    /// Timing.
    pub timing: TimingFigures,
    /// Minimum clearance (m) of every checked pair along the path (exact primitives), when
    /// the scenario checks collisions.
    pub min_clearance_m: Option<f64>,
    /// Collision figures.
    pub collision: Option<CollisionFigures>,
    /// FK (+ Jacobian) evaluations over all stages, IK included.
    pub fk_calls: usize,
    /// Stage wall times.
    pub stage_ms: StageTimes,
}

/// A planned trajectory.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Figures.
    pub report: PlanReport,
    /// Joint splines (ensemble order) over s.
    pub spline: BSpline,
    /// The time law.
    pub timing: TimeScaling,
    /// The trajectory (the file written and the move sent are made from it).
    pub trajectory: JointTrajectory,
    /// The initial samples (s) and their IK solutions (sample-major), for the baselines.
    pub ik_samples: (Vec<f64>, Vec<f64>),
    /// The optimiser's final samples.
    pub samples: Vec<f64>,
}

/// The sampling resolution of eq 4.22: curvature-derivative peaks of every moving path.
/// Returns (peaks, samples).
pub fn resolution(paths: &[PathConstraint], samples_per_peak: usize, max_spacing_m: f64) -> (usize, usize) {
    const G: usize = 2000;
    let h = 1.0 / G as f64;
    let mut peaks = 0;
    let mut longest = 0.0f64;
    for p in paths {
        let len = p.curve.length();
        longest = longest.max(len);
        if len < 1e-9 {
            continue;
        }
        let pts: Vec<_> = (0..=G).map(|k| p.curve.pose_at(k as f64 * h).translation.vector).collect();
        let kappa: Vec<f64> = (1..G)
            .map(|k| {
                let d1 = (pts[k + 1] - pts[k - 1]) / (2.0 * h);
                let d2 = (pts[k + 1] - 2.0 * pts[k] + pts[k - 1]) / (h * h);
                let n1 = d1.norm();
                if n1 < 1e-12 { 0.0 } else { d1.cross(&d2).norm() / (n1 * n1 * n1) }
            })
            .collect();
        let dk = signal::diff(&kappa, h);
        // Constant curvature (lines, circles) leaves only rounding noise in dκ/ds: a range
        // below 1e-3 of the largest curvature (per unit s) is no feature.
        let k_max = kappa.iter().fold(0.0f64, |a, &b| a.max(b));
        if k_max * len < 1e-4 {
            continue; // straight
        }
        peaks = peaks.max(signal::peaks(&dk, 1e-3 * k_max));
    }
    let by_peaks = samples_per_peak * peaks.max(1);
    let by_space = (longest / max_spacing_m).ceil() as usize;
    (peaks, by_peaks.max(by_space).max(16) + 1)
}

/// N_seg and N_cp (eq 4.23) from IK solutions `q` (`m × n`, sample-major) at even s.
pub fn estimate_sizes(q: &[f64], m: usize, n: usize) -> (usize, usize) {
    let ds = 1.0 / (m - 1).max(1) as f64;
    let mut n_seg_votes = Vec::with_capacity(n);
    let mut n_cp = DEGREE + 1;
    for j in 0..n {
        let y0: Vec<f64> = (0..m).map(|k| q[k * n + j]).collect();
        let range = y0.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b)) - y0.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        if !(range > 1e-6) {
            // A joint that does not move needs no shape.
            continue;
        }
        let y1 = signal::diff(&y0, ds);
        let y2 = signal::diff(&y1, ds);
        let y3 = signal::diff(&y2, ds);
        let counts = [signal::peaks(&y0, 1e-9), signal::peaks(&y1, 1e-9), signal::peaks(&y2, 1e-9), signal::peaks(&y3, 1e-9)];
        n_seg_votes.push(counts[0]);
        n_cp = n_cp.max(signal::mode(&counts));
    }
    let n_seg = signal::mode(&n_seg_votes).max(1);
    (n_seg, n_cp.max(DEGREE + 1))
}

fn targets_at(paths: &[PathConstraint], s: f64, out: &mut Vec<RelativeTarget>) {
    out.clear();
    out.extend(paths.iter().map(|p| RelativeTarget {
        frame: p.frame,
        reference: p.reference,
        point: nalgebra::Vector3::zeros(),
        target: p.target_at(s),
    }));
}

/// IK at every `s`, seeded from the neighbour. Returns the solutions and figures, or every
/// sample that failed.
fn ik_along(sc: &Scenario, s: &[f64], deadline: Instant, progress: &mut dyn FnMut(&str)) -> Result<(Vec<f64>, IkFigures), Stop> {
    let e = &sc.cell.ensemble;
    let n = e.dof();
    let m = s.len();
    let first = IkSettings { max_restarts: sc.config.solver.ik_restarts, ..IkSettings::default() };
    let follow = IkSettings { max_restarts: 0, max_iterations: 100, ..IkSettings::default() };
    let mut ik_first = EnsembleIk::new(e, first).map_err(|e| PlanError::Internal(e.to_string()))?;
    let mut ik = EnsembleIk::new(e, follow).map_err(|e| PlanError::Internal(e.to_string()))?;

    let mut qs = vec![0.0; m * n];
    let mut seed = sc.start.clone();
    let mut fig = IkFigures { samples: m, ..Default::default() };
    let mut failed = Vec::new();
    let mut targets = Vec::new();
    let mut last_good: Option<usize> = None;
    for k in 0..m {
        if Instant::now() >= deadline {
            return Err(Stop::TimedOut(TimedOut {
                stage: "IK at the samples",
                limit_s: sc.config.solver.time_limit_s,
                detail: format!("{k} of {m} samples solved, {} unreachable so far", failed.len()),
            }));
        }
        targets_at(&sc.paths, s[k], &mut targets);
        let (done, rest) = qs.split_at_mut(k * n);
        let out = &mut rest[..n];
        // The first sample (and the first after a failure) may restart; the others follow.
        let restart_ok = k == 0 || failed.last().is_none_or(|u: &Unreachable| u.index + 1 != k);
        let mut res = match (k, sc.config.solver.first_branch) {
            (0, scenario::FirstBranch::LimitMargin) => first_sample(e, &mut ik, &mut ik_first, &targets, &seed, out),
            (0, scenario::FirstBranch::NearStart) => ik_first.solve(&targets, &seed, out),
            _ => ik.solve(&targets, &seed, out),
        };
        // A failed or jumping follow-up (another IK branch) is retried by continuation: walk
        // from the previous sample in sub-steps, each seeded from the last.
        let jump = |q: &[f64], seed: &[f64]| q.iter().zip(seed).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        if k > 0 && (res.is_err() || jump(out, &seed) > MAX_IK_STEP_RAD) && last_good == Some(k - 1) {
            let mut tmp = vec![0.0; n];
            'subs: for subs in [4usize, 16] {
                let mut q = seed.clone();
                let mut iters = 0;
                for i in 1..=subs {
                    let si = s[k - 1] + (s[k] - s[k - 1]) * i as f64 / subs as f64;
                    targets_at(&sc.paths, si, &mut targets);
                    match ik.solve(&targets, &q, &mut tmp) {
                        Ok(r) if jump(&tmp, &q) <= MAX_IK_STEP_RAD => {
                            iters += r.iterations;
                            q.copy_from_slice(&tmp);
                        }
                        _ => continue 'subs,
                    }
                }
                out.copy_from_slice(&q);
                targets_at(&sc.paths, s[k], &mut targets);
                res = ik.solve(&targets, &q, out).map(|mut r| {
                    r.iterations += iters;
                    r
                });
                if res.is_ok() {
                    break;
                }
            }
        }
        if k > 0 && matches!(res, Err(IkError::NotConverged(_))) && restart_ok {
            res = ik_first.solve(&targets, &seed, out);
        }
        match res {
            Ok(rep) => {
                fig.fk_calls += rep.iterations;
                fig.max_position_error_m = fig.max_position_error_m.max(rep.position_error_m);
                if let Some(g) = last_good {
                    for j in 0..n {
                        fig.max_joint_step = fig.max_joint_step.max((out[j] - done[g * n + j]).abs());
                    }
                }
                seed.copy_from_slice(out);
                last_good = Some(k);
            }
            Err(IkError::NotConverged(rep)) => {
                fig.fk_calls += rep.iterations;
                failed.push(Unreachable {
                    index: k,
                    s: s[k],
                    position_error_m: rep.position_error_m,
                    orientation_error_rad: rep.orientation_error_rad,
                });
            }
            Err(other) => return Err(PlanError::Internal(other.to_string()).into()),
        }
        if k % 50 == 0 || k + 1 == m {
            progress(&format!("IK {}/{m} samples ({} unreachable)", k + 1, failed.len()));
        }
    }
    if !failed.is_empty() {
        let mut detail = format!("{} of {m} path samples are unreachable:", failed.len());
        for u in failed.iter().take(8) {
            detail.push_str(&format!(
                " #{} (s = {:.4}: {:.1} mm, {:.3} rad off);",
                u.index,
                u.s,
                u.position_error_m * 1e3,
                u.orientation_error_rad
            ));
        }
        if failed.len() > 8 {
            detail.push_str(&format!(" … and {} more", failed.len() - 8));
        }
        return Err(Stop::Infeasible(Infeasible {
            constraint: Constraint::Reach,
            samples: failed.iter().map(|u| u.s).collect(),
            unreachable: failed,
            detail,
        }));
    }
    Ok((qs, fig))
}

/// The first sample fixes the IK branch for the whole path: of the solutions from the start
/// configuration and from 24 seeds scattered around it, take the one farthest from its joint
/// limits (relative to each range), so the path does not begin against a limit.
fn first_sample(
    e: &shared::kinematics::Ensemble,
    ik: &mut EnsembleIk<'_>,
    ik_restarts: &mut EnsembleIk<'_>,
    targets: &[RelativeTarget],
    start: &[f64],
    out: &mut [f64],
) -> Result<shared::ik::IkReport, IkError> {
    let n = start.len();
    let limits = e.limits();
    let margin = |q: &[f64]| {
        q.iter()
            .zip(limits)
            .filter(|(_, l)| l.lower.is_finite() && l.upper.is_finite() && l.upper > l.lower)
            .map(|(v, l)| ((v - l.lower).min(l.upper - v)) / (l.upper - l.lower))
            .fold(f64::INFINITY, f64::min)
    };
    let mut best: Option<(f64, shared::ik::IkReport)> = None;
    let mut iterations = 0;
    let mut cand = vec![0.0; n];
    let mut seed = start.to_vec();
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    for attempt in 0..25 {
        if attempt > 0 {
            for (j, v) in seed.iter_mut().enumerate() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let u = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                let l = &limits[j];
                let span = if l.upper.is_finite() && l.lower.is_finite() { (l.upper - l.lower).min(2.0) } else { 2.0 };
                *v = l.clamp(start[j] + u * span);
            }
        }
        if let Ok(r) = ik.solve(targets, &seed, &mut cand) {
            iterations += r.iterations;
            let m = margin(&cand);
            if best.as_ref().is_none_or(|(bm, _)| m > *bm) {
                best = Some((m, r));
                out.copy_from_slice(&cand);
            }
        }
    }
    match best {
        Some((_, mut r)) => {
            r.iterations = iterations;
            Ok(r)
        }
        None => ik_restarts.solve(targets, start, out),
    }
}

/// Samples (configurations `q`, sample-major) at which checked bodies touch.
fn contacts_at(model: &crate::collision::CollisionModel, e: &shared::kinematics::Ensemble, q: &[f64], m: usize) -> usize {
    let n = e.dof();
    let mut scratch = e.scratch();
    let (mut placement, mut out) = (crate::collision::Placement::default(), Vec::new());
    (0..m)
        .filter(|&k| {
            e.update(&q[k * n..(k + 1) * n], &mut scratch).is_ok() && {
                model.place(e, &scratch, &mut placement);
                model.contacts(&placement, 0.0, &mut out).0 < 0.0
            }
        })
        .count()
}

/// The objective of stage 1 (`process = false`: pose + time) or of stages 2 and 3 (`true`:
/// + the process constraints the scenario names, cyclic eq 4.20 and non-holonomic eq 4.19).
fn objective(sc: &Scenario, process: bool) -> Objective {
    let cyclic = process && sc.config.process.cyclic;
    let l = sc.cell.ensemble.limits();
    Objective {
        rot_weight_m: ROT_WEIGHT_M,
        time_weight: sc.config.solver.time_weight,
        cyclic_weight: cyclic.then_some(10.0),
        vmax: l.iter().map(|l| if l.velocity.is_finite() && l.velocity > 0.0 { l.velocity } else { 1.0 }).collect(),
        lower: l.iter().map(|l| l.lower + 1e-7).collect(),
        upper: l.iter().map(|l| l.upper - 1e-7).collect(),
        nonholonomic: sc.nonholonomic.filter(|_| process).map(|j| (j, NONHOLONOMIC_WEIGHT)),
    }
}

/// Weight of the non-holonomic rows (eq 4.19): a sideways base speed of 1 m per unit s
/// weighs like 0.3 m of pose error at one sample.
pub const NONHOLONOMIC_WEIGHT: f64 = 0.3;

/// Sideways slip of the non-holonomic base over the whole path (m): ∫ |x' sin φ − y' cos φ| ds
/// at `dense + 1` points.
pub fn lateral_slip(spline: &BSpline, joints: [usize; 3], dense: usize) -> f64 {
    let n = spline.dim();
    let mut out = vec![0.0; 2 * n];
    let mut total = 0.0;
    for k in 0..=dense {
        let s = k as f64 / dense as f64;
        spline.evaluate(s, 1, &mut out);
        let (xd, yd, phi) = (out[n + joints[0]], out[n + joints[1]], out[joints[2]]);
        let w = if k == 0 || k == dense { 0.5 } else { 1.0 };
        total += w * (xd * phi.sin() - yd * phi.cos()).abs() / dense as f64;
    }
    total
}

/// Clamps every control point into the joint limits (hull property: the spline follows).
fn clamp_ctrl(sp: &mut BSpline, obj: &Objective) {
    let n = obj.lower.len();
    for (i, v) in sp.ctrl_mut().iter_mut().enumerate() {
        *v = v.clamp(obj.lower[i % n], obj.upper[i % n]);
    }
}

/// Refits `sp` with `n_ctrl` control points (same curve, more freedom).
fn regrow(sp: &BSpline, n_ctrl: usize) -> Result<BSpline, PlanError> {
    let m = 4 * n_ctrl;
    let s: Vec<f64> = (0..=m).map(|k| k as f64 / m as f64).collect();
    let n = sp.dim();
    let mut q = vec![0.0; (m + 1) * n];
    for (k, &v) in s.iter().enumerate() {
        sp.position(v, &mut q[k * n..(k + 1) * n]);
    }
    fit(&s, &q, n, DEGREE, n_ctrl, FitOptions { fix_endpoints: true, smoothing: 0.0 })
        .map(|(sp, _)| sp)
        .map_err(|e| PlanError::Internal(e.to_string()))
}

/// Samples `m` even s with the extra ones merged in (sorted, near-duplicates dropped).
fn merge_samples(s: &[f64], extra: &[f64]) -> Vec<f64> {
    let mut all: Vec<f64> = s.iter().chain(extra).copied().collect();
    all.sort_by(|a, b| a.partial_cmp(b).unwrap());
    all.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    all
}

/// The wire capacity in control points for `n` joints.
fn wire_capacity(n: usize) -> usize {
    if n > shared::msg::MAX_DOF { 0 } else { shared::msg::MAX_CTRL }
}

/// Plans `sc`; `progress` gets a line per step. The outcome says whether a trajectory was
/// found, or which constraint cannot be met where, or that the time limit ran out; an error
/// is bad input or a bug.
pub fn plan(sc: &Scenario, progress: &mut dyn FnMut(&str)) -> Result<PlanOutcome, PlanError> {
    let mut run = || -> Result<Plan, Stop> {
        let mut st = PlanState::sample_and_solve(sc, progress)?;
        st.size_and_seed()?;
        let validation = st.refine()?;
        st.time_and_finish(validation)
    };
    match run() {
        Ok(p) => Ok(PlanOutcome::Planned(Box::new(p))),
        Err(Stop::Infeasible(i)) => Ok(PlanOutcome::Infeasible(i)),
        Err(Stop::TimedOut(t)) => Ok(PlanOutcome::TimedOut(t)),
        Err(Stop::Error(e)) => Err(e),
    }
}

/// A line of summary for humans.
pub fn summary(r: &PlanReport) -> String {
    let v = &r.validation;
    format!(
        "{}: {} joints, {} path(s), {:.3} m; {} → {} control points/joint, {} samples (checked at {}); \
         position error max {:.3} mm mean {:.3} mm, orientation max {:.4} rad; clearance {}; \
         trajectory {:.2} s ({}; seed splines allowed {:.2} s); solve {:.0} ms \
         (IK {:.0}, refine {:.0}, validate {:.0}, collision {:.0}); {} FK calls",
        r.scenario,
        r.joints,
        r.paths,
        r.path_length_m,
        r.n_ctrl_seed,
        r.n_ctrl,
        r.samples_final,
        v.samples,
        v.max_position_error_m * 1e3,
        v.paths.iter().map(|p| p.mean_position_error_m).fold(0.0, f64::max) * 1e3,
        v.max_orientation_error_rad,
        r.min_clearance_m.map_or("not checked".to_string(), |c| format!("{:.1} mm", c * 1e3)),
        r.timing.duration_s,
        r.timing.limited_by,
        r.timing.seed_limit_duration_s,
        r.stage_ms.total_ms,
        r.stage_ms.ik_ms,
        r.stage_ms.refine_ms,
        r.stage_ms.validate_ms,
        r.stage_ms.collision_ms,
        r.fk_calls
    )
}
