//! Numerical inverse kinematics: damped least squares (Levenberg–Marquardt) with joint
//! limits, random restarts and the pose-match variants of chapter 4 (eq 4.12–4.16).
//!
//! # The problem
//! Find joint values `q` within `[q_lo, q_hi]` such that every target's residual vanishes
//! (see [`target`] for the residual of each variant). Each iteration stacks the residuals `r`
//! and their Jacobian rows `A` and takes the damped Gauss–Newton step
//!
//! `(AᵀA + λ I) Δq = Aᵀ r`,   `q ← clamp(q + Δq)`,
//!
//! accepting it if `‖r‖²` falls (then λ shrinks ×1/5) and retrying with λ ×10 otherwise. Near a
//! solution λ → 0 and the step is the minimum-norm Gauss–Newton step, so convergence is
//! quadratic; far away or near singularities the damping keeps steps short. When an attempt
//! stalls (no decrease, or the iteration budget is spent) it restarts from a uniformly random
//! configuration within the limits (seeded, so runs repeat).
//!
//! # Entry points
//! - [`ChainIk`]: one chain, one target in the chain's base frame.
//! - [`EnsembleIk`]: several relative targets across an [`Ensemble`] (tool in part frame,
//!   second arm relative to the first, ...), over all of the ensemble's joints.
//!
//! A solve never returns a silently bad answer: it is `Ok` only when every target is met to
//! the configured tolerances, and otherwise `Err(IkError::NotConverged(report))` carries the
//! best residual found (the best configuration is left in the output slice).

pub mod target;

pub use target::{MatchError, OrientationMatch, PoseTarget, PositionMatch, TargetError, match_error, residual_rows};

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::kinematics::{Chain, Ensemble, EnsembleScratch, FrameId, JointLimits, KinError};
use crate::math::MAX_DOF;

/// Most targets one [`EnsembleIk`] solve can take.
pub const MAX_TARGETS: usize = 4;
const MAX_ROWS: usize = 6 * MAX_TARGETS;

/// Solver settings. `Default` gives what the tests and benchmarks use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Random restarts after the seeded attempt.
    pub max_restarts: usize,
    /// Position tolerance (m).
    pub tol_position_m: f64,
    /// Orientation tolerance (rad).
    pub tol_orientation_rad: f64,
    /// Length (m) that one radian of orientation error counts as.
    pub rot_weight_m: f64,
    /// Initial damping λ.
    pub lambda0: f64,
    /// Largest joint step per iteration (rad or m); keeps far-off first steps sane.
    pub max_step: f64,
    /// Seed of the restart generator.
    pub seed: u64,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            // Short attempts and more restarts beat long attempts from random seeds: a
            // converging LM run needs ~5–15 iterations, a stuck one rarely recovers
            // (see BENCHMARKS.md, IK).
            max_iterations: 20,
            max_restarts: 60,
            tol_position_m: 1e-9,
            tol_orientation_rad: 1e-9,
            rot_weight_m: 0.2,
            lambda0: 1e-2,
            max_step: 0.6,
            seed: 0x005e_ed1c_2026,
        }
    }
}

impl IkSettings {
    /// Checks the settings; names the first bad field.
    pub fn validate(&self) -> Result<(), IkError> {
        let bad = |field: &'static str, value: f64| Err(IkError::BadSettings { field, value });
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0);
        }
        for (field, v) in [
            ("tol_position_m", self.tol_position_m),
            ("tol_orientation_rad", self.tol_orientation_rad),
            ("rot_weight_m", self.rot_weight_m),
            ("lambda0", self.lambda0),
            ("max_step", self.max_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v);
            }
        }
        Ok(())
    }
}

/// What a solve did, successful or not.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IkReport {
    /// Worst position violation over the targets (m).
    pub position_error_m: f64,
    /// Worst orientation violation over the targets (rad).
    pub orientation_error_rad: f64,
    /// Iterations over all attempts.
    pub iterations: usize,
    /// Restarts used.
    pub restarts: usize,
}

/// Why a solve failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkError {
    /// The seed or output buffer is unusable.
    Input(KinError),
    /// A target is unusable (which one, and why).
    BadTarget {
        /// Index of the target.
        index: usize,
        /// What is wrong.
        error: TargetError,
    },
    /// Too many targets for one solve.
    TooManyTargets {
        /// Given.
        count: usize,
        /// Capacity ([`MAX_TARGETS`]).
        max: usize,
    },
    /// A setting is out of range.
    BadSettings {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// No configuration met the tolerances; the best one is in the output slice.
    NotConverged(IkReport),
}

impl core::fmt::Display for IkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Input(e) => write!(f, "IK input: {e}"),
            Self::BadTarget { index, error } => write!(f, "IK target {index}: {error}"),
            Self::TooManyTargets { count, max } => write!(f, "IK got {count} targets, at most {max} supported"),
            Self::BadSettings { field, value } => write!(f, "IK setting {field} = {value} is out of range"),
            Self::NotConverged(r) => write!(
                f,
                "IK did not converge after {} iterations and {} restarts: best position error {:.3e} m, orientation error {:.3e} rad",
                r.iterations, r.restarts, r.position_error_m, r.orientation_error_rad
            ),
        }
    }
}

impl core::error::Error for IkError {}

impl From<KinError> for IkError {
    fn from(e: KinError) -> Self {
        IkError::Input(e)
    }
}

/// The residual model a solve works on.
trait Residual {
    /// Stacks residuals and Jacobian rows for `q`; returns (rows, worst pos err, worst rot err).
    fn eval(&mut self, q: &[f64], r: &mut [f64; MAX_ROWS], a: &mut [f64]) -> (usize, f64, f64);
}

/// Preallocated LM workspace shared by both front-ends.
#[derive(Debug, Clone)]
struct Lm {
    n: usize,
    lo: [f64; MAX_DOF],
    hi: [f64; MAX_DOF],
    settings: IkSettings,
    rng: Xoshiro256PlusPlus,
    a: Vec<f64>,
    a_try: Vec<f64>,
}

impl Lm {
    fn new(limits: &[JointLimits], settings: IkSettings) -> Result<Lm, IkError> {
        settings.validate()?;
        let n = limits.len();
        let mut lo = [0.0; MAX_DOF];
        let mut hi = [0.0; MAX_DOF];
        for (i, l) in limits.iter().enumerate() {
            // Unbounded (continuous) joints restart within one turn.
            lo[i] = if l.lower.is_finite() { l.lower } else { -core::f64::consts::PI };
            hi[i] = if l.upper.is_finite() { l.upper } else { core::f64::consts::PI };
        }
        Ok(Lm {
            n,
            lo,
            hi,
            settings,
            rng: Xoshiro256PlusPlus::seed_from_u64(settings.seed),
            a: vec![0.0; MAX_ROWS * n],
            a_try: vec![0.0; MAX_ROWS * n],
        })
    }

    fn clamp(&self, i: usize, v: f64, limits: &[JointLimits]) -> f64 {
        limits[i].clamp(v)
    }

    fn solve(
        &mut self,
        res: &mut impl Residual,
        limits: &[JointLimits],
        seed: &[f64],
        out: &mut [f64],
    ) -> Result<IkReport, IkError> {
        let n = self.n;
        let st = self.settings;
        let mut q = [0.0; MAX_DOF];
        let mut q_try = [0.0; MAX_DOF];
        for i in 0..n {
            q[i] = self.clamp(i, seed[i], limits);
        }
        let mut best = IkReport { position_error_m: f64::INFINITY, orientation_error_rad: f64::INFINITY, ..Default::default() };
        let mut best_score = f64::INFINITY;
        let mut total_iters = 0;
        let mut r = [0.0; MAX_ROWS];
        let mut r_try = [0.0; MAX_ROWS];
        for attempt in 0..=st.max_restarts {
            if attempt > 0 {
                for i in 0..n {
                    q[i] = self.rng.random_range(self.lo[i]..=self.hi[i]);
                }
            }
            let mut lambda = st.lambda0;
            let (mut m, mut pe, mut oe) = res.eval(&q[..n], &mut r, &mut self.a);
            let mut cost: f64 = r[..m].iter().map(|v| v * v).sum();
            let mut stall = 0;
            for _ in 0..st.max_iterations {
                let score = pe / st.tol_position_m.max(1e-300) + oe / st.tol_orientation_rad.max(1e-300);
                if score < best_score {
                    best_score = score;
                    best.position_error_m = pe;
                    best.orientation_error_rad = oe;
                    out[..n].copy_from_slice(&q[..n]);
                }
                if pe <= st.tol_position_m && oe <= st.tol_orientation_rad {
                    best.iterations = total_iters;
                    best.restarts = attempt;
                    best.position_error_m = pe;
                    best.orientation_error_rad = oe;
                    out[..n].copy_from_slice(&q[..n]);
                    return Ok(best);
                }
                total_iters += 1;
                // Normal equations (AᵀA + λI) Δq = Aᵀ r.
                let mut h = [0.0; MAX_DOF * MAX_DOF];
                let mut g = [0.0; MAX_DOF];
                for row in 0..m {
                    let ar = &self.a[row * n..row * n + n];
                    let rv = r[row];
                    for i in 0..n {
                        g[i] += ar[i] * rv;
                        let ai = ar[i];
                        if ai != 0.0 {
                            for j in 0..=i {
                                h[i * MAX_DOF + j] += ai * ar[j];
                            }
                        }
                    }
                }
                let mut accepted = false;
                for _ in 0..8 {
                    let mut hd = h;
                    for i in 0..n {
                        hd[i * MAX_DOF + i] += lambda;
                    }
                    let mut dq = g;
                    if !cholesky_solve(&mut hd, &mut dq, n) {
                        lambda *= 10.0;
                        continue;
                    }
                    let mut norm = 0.0f64;
                    for i in 0..n {
                        norm = norm.max(dq[i].abs());
                    }
                    let scale = if norm > st.max_step { st.max_step / norm } else { 1.0 };
                    for i in 0..n {
                        q_try[i] = self.clamp(i, q[i] + scale * dq[i], limits);
                    }
                    let (m2, pe2, oe2) = res.eval(&q_try[..n], &mut r_try, &mut self.a_try);
                    let cost2: f64 = r_try[..m2].iter().map(|v| v * v).sum();
                    if cost2 < cost {
                        let rel = (cost - cost2) / cost.max(1e-300);
                        stall = if rel < 1e-4 { stall + 1 } else { 0 };
                        q[..n].copy_from_slice(&q_try[..n]);
                        core::mem::swap(&mut self.a, &mut self.a_try);
                        r = r_try;
                        (m, pe, oe, cost) = (m2, pe2, oe2, cost2);
                        lambda = (lambda * 0.2).max(1e-12);
                        accepted = true;
                        break;
                    }
                    lambda *= 10.0;
                }
                if !accepted || stall >= 6 || lambda > 1e8 {
                    break;
                }
            }
            // Final check of the last iterate of this attempt.
            if pe <= st.tol_position_m && oe <= st.tol_orientation_rad {
                best = IkReport { position_error_m: pe, orientation_error_rad: oe, iterations: total_iters, restarts: attempt };
                out[..n].copy_from_slice(&q[..n]);
                return Ok(best);
            }
            let score = pe / st.tol_position_m + oe / st.tol_orientation_rad;
            if score < best_score {
                best_score = score;
                best.position_error_m = pe;
                best.orientation_error_rad = oe;
                out[..n].copy_from_slice(&q[..n]);
            }
        }
        best.iterations = total_iters;
        best.restarts = st.max_restarts;
        Err(IkError::NotConverged(best))
    }
}

/// In-place Cholesky solve of the n×n SPD system stored (lower triangle) in `h` with row
/// stride `MAX_DOF`. Returns false if the matrix is not positive definite.
fn cholesky_solve(h: &mut [f64; MAX_DOF * MAX_DOF], b: &mut [f64; MAX_DOF], n: usize) -> bool {
    for j in 0..n {
        let mut d = h[j * MAX_DOF + j];
        for k in 0..j {
            d -= h[j * MAX_DOF + k] * h[j * MAX_DOF + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        h[j * MAX_DOF + j] = d;
        for i in j + 1..n {
            let mut s = h[i * MAX_DOF + j];
            for k in 0..j {
                s -= h[i * MAX_DOF + k] * h[j * MAX_DOF + k];
            }
            h[i * MAX_DOF + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= h[i * MAX_DOF + k] * b[k];
        }
        b[i] = s / h[i * MAX_DOF + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= h[k * MAX_DOF + i] * b[k];
        }
        b[i] = s / h[i * MAX_DOF + i];
    }
    true
}

/// IK for one chain: the tip (or any carried link, at an optional point) to a target given in
/// the chain's base frame.
///
/// ```
/// use shared::kinematics::RobotModel;
/// use shared::ik::{ChainIk, IkSettings, PoseTarget};
/// let model = RobotModel::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/ur5.urdf")).unwrap();
/// let chain = model.chain("base_link", "tool0").unwrap();
/// let goal = chain.tip_pose(&[0.3, -1.2, 1.4, -0.8, 1.2, 0.4]).unwrap();
/// let mut ik = ChainIk::new(&chain, IkSettings::default()).unwrap();
/// let mut q = [0.0; 6];
/// let report = ik.solve(&PoseTarget::full(goal), &[0.0; 6], &mut q).unwrap();
/// assert!(report.position_error_m < 1e-6);
/// ```
#[derive(Debug, Clone)]
pub struct ChainIk<'a> {
    chain: &'a Chain,
    limits: Vec<JointLimits>,
    lm: Lm,
    link: crate::kinematics::LinkId,
    point: Vector3<f64>,
    jac: Vec<[f64; 6]>,
}

struct ChainResidual<'b> {
    chain: &'b Chain,
    link: crate::kinematics::LinkId,
    point: Vector3<f64>,
    jac: &'b mut Vec<[f64; 6]>,
    target: &'b PoseTarget,
    rot_weight_m: f64,
}

impl Residual for ChainResidual<'_> {
    fn eval(&mut self, q: &[f64], r: &mut [f64; MAX_ROWS], a: &mut [f64]) -> (usize, f64, f64) {
        // q is always finite and the right length here (clamped copies of a checked seed).
        let pose = match self.chain.jacobian(q, self.link, &self.point, self.jac) {
            Ok(pose) => pose,
            Err(_) => return (0, f64::INFINITY, f64::INFINITY),
        };
        let (k, e) = target::residual_rows(self.target, &pose, self.jac, self.rot_weight_m, r, a);
        (k, e.position_m, e.orientation_rad)
    }
}

impl<'a> ChainIk<'a> {
    /// A solver for the chain's tip. Allocates its workspace once.
    pub fn new(chain: &'a Chain, settings: IkSettings) -> Result<Self, IkError> {
        let limits: Vec<JointLimits> = chain.limits().copied().collect();
        Ok(ChainIk {
            chain,
            lm: Lm::new(&limits, settings)?,
            limits,
            link: chain.tip(),
            point: Vector3::zeros(),
            jac: vec![[0.0; 6]; chain.dof()],
        })
    }

    /// Solve for a carried link other than the tip, at `point` in that link's frame.
    pub fn with_frame(mut self, link: crate::kinematics::LinkId, point: Vector3<f64>) -> Self {
        self.link = link;
        self.point = point;
        self
    }

    /// Solves for `target` starting at `seed`; writes the answer (or the best attempt) to `out`.
    pub fn solve(&mut self, target: &PoseTarget, seed: &[f64], out: &mut [f64]) -> Result<IkReport, IkError> {
        let n = self.chain.dof();
        crate::kinematics::check_q_pub(seed, n)?;
        if out.len() != n {
            return Err(IkError::Input(KinError::BufferSize { expected: n, got: out.len() }));
        }
        target.validate().map_err(|error| IkError::BadTarget { index: 0, error })?;
        let mut res = ChainResidual {
            chain: self.chain,
            link: self.link,
            point: self.point,
            jac: &mut self.jac,
            target,
            rot_weight_m: self.lm.settings.rot_weight_m,
        };
        self.lm.solve(&mut res, &self.limits, seed, out)
    }
}

/// A relative target for [`EnsembleIk`]: put `frame` (at `point`, in its own axes) on
/// `target`, which is expressed in `reference` (e.g. the spindle tcp on a waypoint given in the
/// part's frame).
#[derive(Debug, Clone, Copy)]
pub struct RelativeTarget {
    /// The moving frame (e.g. the tool tip).
    pub frame: FrameId,
    /// The frame the target is given in (e.g. the part, or `FrameId::WORLD`).
    pub reference: FrameId,
    /// Point on `frame`, in its axes (usually zero).
    pub point: Vector3<f64>,
    /// Where `frame` must go, and how exactly.
    pub target: PoseTarget,
}

/// IK over an [`Ensemble`]: several relative targets at once, over all its joints.
#[derive(Debug, Clone)]
pub struct EnsembleIk<'a> {
    ensemble: &'a Ensemble,
    lm: Lm,
    scratch: EnsembleScratch,
    jac: Vec<[f64; 6]>,
}

struct EnsembleResidual<'b> {
    ensemble: &'b Ensemble,
    scratch: &'b mut EnsembleScratch,
    jac: &'b mut Vec<[f64; 6]>,
    targets: &'b [RelativeTarget],
    rot_weight_m: f64,
}

impl Residual for EnsembleResidual<'_> {
    fn eval(&mut self, q: &[f64], r: &mut [f64; MAX_ROWS], a: &mut [f64]) -> (usize, f64, f64) {
        if self.ensemble.update(q, self.scratch).is_err() {
            return (0, f64::INFINITY, f64::INFINITY);
        }
        let n = q.len();
        let (mut rows, mut pe, mut oe) = (0, 0.0f64, 0.0f64);
        for t in self.targets {
            let pose = match self.ensemble.relative_jacobian(self.scratch, t.frame, t.reference, &t.point, self.jac) {
                Ok(p) => p,
                Err(_) => return (0, f64::INFINITY, f64::INFINITY),
            };
            let (k, e) = target::residual_rows(&t.target, &pose, self.jac, self.rot_weight_m, &mut r[rows..], &mut a[rows * n..]);
            rows += k;
            pe = pe.max(e.position_m);
            oe = oe.max(e.orientation_rad);
        }
        (rows, pe, oe)
    }
}

impl<'a> EnsembleIk<'a> {
    /// A solver over all joints of `ensemble`. Allocates its workspace once.
    pub fn new(ensemble: &'a Ensemble, settings: IkSettings) -> Result<Self, IkError> {
        Ok(EnsembleIk {
            ensemble,
            lm: Lm::new(ensemble.limits(), settings)?,
            scratch: ensemble.scratch(),
            jac: vec![[0.0; 6]; ensemble.dof()],
        })
    }

    /// Solves for all `targets` at once from `seed`; writes the answer (or best attempt) to `out`.
    pub fn solve(&mut self, targets: &[RelativeTarget], seed: &[f64], out: &mut [f64]) -> Result<IkReport, IkError> {
        let n = self.ensemble.dof();
        crate::kinematics::check_q_pub(seed, n)?;
        if out.len() != n {
            return Err(IkError::Input(KinError::BufferSize { expected: n, got: out.len() }));
        }
        if targets.len() > MAX_TARGETS {
            return Err(IkError::TooManyTargets { count: targets.len(), max: MAX_TARGETS });
        }
        for (index, t) in targets.iter().enumerate() {
            t.target.validate().map_err(|error| IkError::BadTarget { index, error })?;
        }
        let mut res = EnsembleResidual {
            ensemble: self.ensemble,
            scratch: &mut self.scratch,
            jac: &mut self.jac,
            targets,
            rot_weight_m: self.lm.settings.rot_weight_m,
        };
        self.lm.solve(&mut res, self.ensemble.limits(), seed, out)
    }
}
