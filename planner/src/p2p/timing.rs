//! Timing of a joint-space path (§3.2): waypoints Θ_0 … Θ_m, joined by straight segments
//! that the planner checked for collision, become a [`JointTrajectory`] the executor accepts,
//! as fast as the joint speed and acceleration limits allow.
//!
//! **Problem.** Find q(t), t ∈ [0, T], with q(0) = Θ_0, q(T) = Θ_m, q̇ = 0 at both ends,
//! |q̇_j| ≤ v_j, |q̈_j| ≤ a_j, q on the polyline Θ_0 … Θ_m (or within a stated ∞-norm
//! deviation δ of it), minimising T.
//!
//! **Representation.** Every method here produces a motion of constant joint accelerations
//! between break times τ_0 = 0 < τ_1 < … < τ_N = T, C¹ at the breaks. That is exactly a
//! degree-2 B-spline in s = t/T with the breaks as simple knots, timed by the linear profile
//! (s = t/T): control points P_0 = q(0), P_i = q(τ_{i−1}) + q̇(τ_{i−1})·(τ_i − τ_{i−1})/2
//! (i = 1..N, the blossom of the quadratic piece), P_{N+1} = q(T). The executor's check
//! (`ControlTable::check_within`) is exact for it: |q̇| is extreme at the knots and |q̈| is
//! constant per span. All control points lie on the segments or at a waypoint, so the
//! position limits hold by the convex hull once the waypoints are within them.
//!
//! **Methods** ([`TimingMethod`]):
//! - `SeedRule`: the dissertation's rule — per given segment the joint that needs the
//!   longest time at full speed, max_j |ΔΘ_j|/v_j, sets the pace, the others are scaled so
//!   that all start and finish together, and the robot stops at every waypoint. The pure rule
//!   (instant speed changes) takes Σ_k max_j |ΔΘ_{jk}|/v_j ([`Timed::rule_time_s`]); with
//!   finite accelerations it is made executable as a stop-to-stop trapezoid per segment, the
//!   pacing joint at its speed and acceleration limit (the scalar bounds
//!   V = min_j v_j/|ΔΘ_j|, A = min_j a_j/|ΔΘ_j| on the segment parameter u ∈ [0, 1]:
//!   time 2√(1/A) if V² ≥ A, else 1/V + V/A). On the segments exactly.
//! - `StopAtCorners`: the same after merging exactly collinear runs (same direction within
//!   1e-9, relative): the time-optimal motion that stays on the polyline — a corner with a
//!   change of direction forces a stop under finite accelerations, and between stops the
//!   bang–coast–bang trapezoid is optimal for a straight line.
//! - `Blended { max_deviation_rad }`: the robot passes corner k at a speed fraction φ_k (of
//!   the segment's full speed, the same on both sides), with one constant-acceleration blend
//!   of duration b_k = φ_k β_k (β_k = max_j |Δ̂_{jk} − Δ̂_{j,k−1}|/a_j, Δ̂ = ΔΘ/max_j(|ΔΘ_j|/v_j))
//!   centred on the time the straight motion would reach the corner; between blends it
//!   accelerates and decelerates along the segment (scalar trapezoid with given end speeds).
//!   A blend from velocity w₁ to w₂ deviates from the polyline by at most
//!   max_j |w₂ − w₁|_j b/8 (∞-norm; q(t) − (Θ_k + w₁t) = Δw (t + b/2)²/(2b) for t ≤ 0, and
//!   Δw (t − b/2)²/(2b) from Θ_k + w₂t for t ≥ 0), which is kept ≤ δ; each blend uses at most
//!   half of each adjacent segment. With x_k = φ_k² every constraint is linear in x, and the
//!   largest feasible corner speeds are found by forward–backward passes as in TOPP
//!   (reachability): x_k ≤ min(1, δ/γ_k, half-segment caps), then
//!   |x_{k+1} − x_k|/D_k² ≤ 2A_k L_k(x) along each segment. The result is never slower than
//!   `StopAtCorners` (that one is returned, and said, when it is not). Leaves the segments
//!   only inside the blends ([`Timed::off_path`]); re-check those with the exact collision
//!   checker ([`Timed::first_collision`], [`time_path_checked`], which falls back to
//!   `StopAtCorners` on a hit).
//! - `Shortcut { max_deviation_rad }`: first replaces runs of waypoints by chords (greedy,
//!   from each kept waypoint the farthest one whose chord has every waypoint between within
//!   δ/2 of it, ∞-norm, projecting onto it in order — then every chord point is within δ/2 of
//!   the given polyline as well), then `Blended` with the rest of δ. A search path at 1°
//!   steps is mostly such runs (a staircase within 0.5° of its diagonal). The chords leave
//!   the checked segments for their whole traverse and are listed in [`Timed::off_path`]
//!   like the blends. [`TimingMethod::fallback`]: shortcut → blend → stop.
//!
//! **Wire capacity.** A message holds `MAX_CTRL` control points (≈ one per break);
//! [`Timed::wire_pieces`] splits a longer trajectory at breaks into queued pieces that join
//! in position and velocity. The trajectory's start policy is `Queued`; set it with
//! `JointTrajectory::with_start`.
//!
//! Owns: the timing of a checked joint path. Must not touch: planning, collision checking
//! itself (it only calls a [`CollisionCheck`]), the executor (it uses the same `shared`
//! bounds the executor checks with).

use shared::kinematics::JointLimits;
use shared::msg::{MAX_CTRL, StartPolicy};
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

use super::check::CollisionCheck;
use crate::trajectory::JointTrajectory;

/// How a path is timed (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimingMethod {
    /// The dissertation's rule: stop at every given waypoint, synchronized trapezoid per
    /// segment.
    SeedRule,
    /// Merge exactly collinear runs, stop at the remaining corners: on the path exactly.
    StopAtCorners,
    /// Pass the corners with parabolic blends that stay within `max_deviation_rad` (∞-norm,
    /// joint space) of the polyline.
    Blended {
        /// Largest deviation from the polyline (rad), > 0.
        max_deviation_rad: f64,
    },
    /// Replace runs of waypoints by straight shortcuts that stay within part of
    /// `max_deviation_rad` of them (both ways), then blend the corners of the result with the
    /// rest. The shortcuts leave the checked segments and are re-checked like the blends.
    Shortcut {
        /// Largest deviation from the polyline, shortcuts and blends together (rad), > 0.
        max_deviation_rad: f64,
    },
}

impl TimingMethod {
    /// The method to fall back on when this one's off-path configurations collide: shortcuts
    /// → blends → stops (`None` for the on-path methods).
    pub fn fallback(&self) -> Option<TimingMethod> {
        match *self {
            TimingMethod::Shortcut { max_deviation_rad } => Some(TimingMethod::Blended { max_deviation_rad }),
            TimingMethod::Blended { .. } => Some(TimingMethod::StopAtCorners),
            TimingMethod::SeedRule | TimingMethod::StopAtCorners => None,
        }
    }
}

/// Two directions closer than this (relative, ∞-norm of the unit difference) are collinear.
pub const COLLINEAR_TOL: f64 = 1e-9;

/// What leaves the checked segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffPathKind {
    /// The blend around waypoint `corner` of [`Timed::corners`].
    Blend {
        /// Index in [`Timed::corners`].
        corner: usize,
    },
    /// The straight shortcut from [`Timed::corners`]`[from]` to `[from + 1]`, which replaces
    /// several given segments.
    Shortcut {
        /// Index in [`Timed::corners`] of its start.
        from: usize,
    },
}

/// A time interval in which the trajectory leaves the straight segments of the given path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffPath {
    /// Start (s).
    pub t0_s: f64,
    /// End (s).
    pub t1_s: f64,
    /// A blend or a shortcut.
    pub kind: OffPathKind,
    /// Bound on the ∞-norm distance to the given polyline inside it (rad).
    pub deviation_rad: f64,
    /// Largest ∞-norm joint speed (rad/s) inside it (speeds are linear in t there).
    pub max_speed: f64,
}

/// A timed path.
#[derive(Debug, Clone)]
pub struct Timed {
    /// The trajectory (degree 2, linear time profile, starts and ends at rest).
    pub trajectory: JointTrajectory,
    /// Its duration T (s).
    pub execution_time_s: f64,
    /// Σ_k max_j |ΔΘ_{jk}|/v_j over the given segments: the pure rule of §3.2 without
    /// accelerations (not executable; for comparison).
    pub rule_time_s: f64,
    /// The method that produced it (`StopAtCorners` when `Blended` was asked for and was not
    /// faster).
    pub method: TimingMethod,
    /// The waypoints it was timed through (after merging collinear runs, except `SeedRule`).
    pub corners: Vec<Vec<f64>>,
    /// Where it leaves the segments (empty for the on-path methods).
    pub off_path: Vec<OffPath>,
    /// Bound on the ∞-norm distance of the whole trajectory from the polyline (rad): the
    /// largest blend deviation; 0 for the on-path methods (up to the merging tolerance).
    pub max_deviation_rad: f64,
    /// The break times and states (t, q, q̇) the spline was built from.
    breaks: Vec<Break>,
    /// The limits it was timed under.
    limits: Vec<JointLimits>,
}

#[derive(Debug, Clone)]
struct Break {
    t: f64,
    q: Vec<f64>,
    v: Vec<f64>,
}

/// Why a path could not be timed.
#[derive(Debug, Clone, PartialEq)]
pub enum TimingError {
    /// Fewer than two waypoints.
    TooFewWaypoints {
        /// Given.
        count: usize,
    },
    /// All waypoints are the same configuration: nothing to time.
    ZeroLength,
    /// A count does not match the number of joints.
    Dimension {
        /// What (`names`, `waypoint 3`, …).
        what: String,
        /// Its length.
        len: usize,
        /// Joints (the length of `limits`).
        joints: usize,
    },
    /// A waypoint holds NaN or infinity.
    NonFinite {
        /// Waypoint index.
        waypoint: usize,
        /// Joint name.
        joint: String,
    },
    /// A waypoint lies outside the joint's position limits.
    OutOfLimits {
        /// Waypoint index.
        waypoint: usize,
        /// Joint name.
        joint: String,
        /// Its value (rad or m).
        value: f64,
        /// Lower and upper limit.
        range: (f64, f64),
    },
    /// A speed or acceleration limit is zero, negative, NaN or missing (∞).
    BadLimit {
        /// Joint name.
        joint: String,
        /// `velocity` or `acceleration`.
        quantity: &'static str,
        /// The value.
        value: f64,
    },
    /// `max_deviation_rad` is not a positive finite number.
    BadDeviation {
        /// The value.
        value: f64,
    },
    /// The spline could not be built (not expected: the reason).
    Spline(String),
}

impl core::fmt::Display for TimingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooFewWaypoints { count } => write!(f, "a path needs at least 2 waypoints, {count} given"),
            Self::ZeroLength => write!(f, "all waypoints are the same configuration: the path has zero length"),
            Self::Dimension { what, len, joints } => write!(f, "{what} has {len} values for {joints} joints"),
            Self::NonFinite { waypoint, joint } => write!(f, "waypoint {waypoint}, joint '{joint}' is not finite"),
            Self::OutOfLimits { waypoint, joint, value, range } => {
                write!(f, "waypoint {waypoint}, joint '{joint}' = {value} is outside its limits [{}, {}]", range.0, range.1)
            }
            Self::BadLimit { joint, quantity, value } => write!(
                f,
                "joint '{joint}': {quantity} limit {value} must be positive and finite (an acceleration limit comes from the cell's max_joint_acceleration)"
            ),
            Self::BadDeviation { value } => write!(f, "max_deviation_rad = {value} must be positive and finite"),
            Self::Spline(e) => write!(f, "building the timed spline: {e}"),
        }
    }
}

impl core::error::Error for TimingError {}

/// Times `path` (waypoints, joint order of `limits` and `names`) by `method`.
pub fn time_path(
    path: &[Vec<f64>],
    limits: &[JointLimits],
    names: &[String],
    method: TimingMethod,
) -> Result<Timed, TimingError> {
    validate(path, limits, names)?;
    if let TimingMethod::Blended { max_deviation_rad } | TimingMethod::Shortcut { max_deviation_rad } = method
        && !(max_deviation_rad.is_finite() && max_deviation_rad > 0.0)
    {
        return Err(TimingError::BadDeviation { value: max_deviation_rad });
    }
    let v: Vec<f64> = limits.iter().map(|l| l.velocity).collect();
    let a: Vec<f64> = limits.iter().map(|l| l.acceleration).collect();
    let rule_time_s = path.windows(2).map(|w| pace(&w[0], &w[1], &v)).sum();
    let merged = merge_collinear(path, &v);
    if merged.len() < 2 {
        return Err(TimingError::ZeroLength);
    }
    let mut shortcuts: Vec<(usize, f64)> = Vec::new();
    let (corners, x) = match method {
        TimingMethod::SeedRule => {
            let w: Vec<Vec<f64>> = dedup(path);
            let n = w.len();
            (w, vec![0.0; n])
        }
        TimingMethod::StopAtCorners => {
            let n = merged.len();
            (merged, vec![0.0; n])
        }
        TimingMethod::Blended { max_deviation_rad } => {
            let x = corner_speeds(&merged, &v, &a, max_deviation_rad);
            (merged, x)
        }
        TimingMethod::Shortcut { max_deviation_rad } => {
            let (w, cuts) = simplify(&merged, 0.5 * max_deviation_rad);
            let used = cuts.iter().map(|c| c.1).fold(0.0, f64::max);
            shortcuts = cuts;
            let x = corner_speeds(&w, &v, &a, max_deviation_rad - used);
            (w, x)
        }
    };
    let (breaks, mut off_path, spans) = motion(&corners, &x, &v, &a);
    // The shortcut segments are off the given path for their whole traverse; the blends at
    // their ends deviate from the shortcut polyline, which is itself within its error.
    let cut_err = shortcuts.iter().map(|c| c.1).fold(0.0, f64::max);
    for o in &mut off_path {
        o.deviation_rad += cut_err;
    }
    for &(from, err) in &shortcuts {
        let (t0, t1) = spans[from];
        off_path.push(OffPath { t0_s: t0, t1_s: t1, kind: OffPathKind::Shortcut { from }, deviation_rad: err, max_speed: 0.0 });
    }
    off_path.sort_by(|p, q| p.t0_s.total_cmp(&q.t0_s));
    let mut timed = build(breaks, off_path, corners, limits, names, rule_time_s, method)?;
    if let TimingMethod::Blended { .. } | TimingMethod::Shortcut { .. } = method {
        // Never slower than stopping: the forward–backward passes are a heuristic once
        // blends eat segment length.
        let m = merge_collinear(path, &v);
        let (sb, so, _) = motion(&m, &vec![0.0; m.len()], &v, &a);
        // (Strictly faster: a path without corners gives the same motion either way.)
        if sb.last().expect("breaks").t < timed.execution_time_s * (1.0 - 1e-12) {
            timed = build(sb, so, m, limits, names, rule_time_s, TimingMethod::StopAtCorners)?;
        }
    }
    Ok(timed)
}

/// What [`time_path_checked`] checked.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedOutcome {
    /// Off-path configurations checked (all of them free for the method returned).
    pub samples: usize,
    /// The methods given up, each with the configuration of it that collided.
    pub rejected: Vec<(TimingMethod, Vec<f64>)>,
}

/// `method`, with every configuration it passes off the given segments checked by `checker`
/// at ≤ `max_step_rad` per joint; on a collision its [`TimingMethod::fallback`], down to
/// [`TimingMethod::StopAtCorners`], which stays on the checked segments and is returned
/// without checks.
pub fn time_path_checked(
    path: &[Vec<f64>],
    limits: &[JointLimits],
    names: &[String],
    method: TimingMethod,
    checker: &mut impl CollisionCheck,
    max_step_rad: f64,
) -> Result<(Timed, CheckedOutcome), TimingError> {
    let mut out = CheckedOutcome { samples: 0, rejected: Vec::new() };
    let mut m = method;
    loop {
        let timed = time_path(path, limits, names, m)?;
        let samples = timed.samples_off_path(max_step_rad);
        out.samples += samples.len();
        match samples.into_iter().find(|q| checker.collides(q)) {
            None => return Ok((timed, out)),
            Some(q) => {
                out.rejected.push((m, q));
                // Off-path samples exist only for the blending methods, which have a fallback.
                m = m.fallback().unwrap_or(TimingMethod::StopAtCorners);
            }
        }
    }
}

impl Timed {
    /// The configuration at time `t` (s), from the trajectory itself.
    pub fn q_at_time(&self, t: f64) -> Vec<f64> {
        self.trajectory.q_at((t / self.execution_time_s).clamp(0.0, 1.0))
    }

    /// Configurations inside every off-path interval, both ends included, at most
    /// `max_step_rad` apart per joint (speeds are linear in t inside a blend, so a time step
    /// of `max_step_rad / max_speed` suffices).
    pub fn samples_off_path(&self, max_step_rad: f64) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        let step = if max_step_rad > 0.0 { max_step_rad } else { super::check::VALIDATION_STEP };
        for o in &self.off_path {
            let span = o.max_speed * (o.t1_s - o.t0_s);
            let n = ((span / step).ceil() as usize).max(1);
            for k in 0..=n {
                out.push(self.q_at_time(o.t0_s + (o.t1_s - o.t0_s) * k as f64 / n as f64));
            }
        }
        out
    }

    /// The first off-path configuration (at ≤ `max_step_rad` per joint) that collides.
    pub fn first_collision(&self, checker: &mut impl CollisionCheck, max_step_rad: f64) -> Option<Vec<f64>> {
        self.samples_off_path(max_step_rad).into_iter().find(|q| checker.collides(q))
    }

    /// The trajectory split at breaks into pieces of at most a wire message's `MAX_CTRL`
    /// control points, to be sent queued: each piece starts where the one before ends, at its
    /// velocity (the executor checks both for a queued move). A split goes at the farthest
    /// instant at rest that leaves a piece of at least half the capacity, else at the farthest
    /// break. One piece when it fits.
    pub fn wire_pieces(&self) -> Result<Vec<JointTrajectory>, TimingError> {
        if self.trajectory.spline.n_ctrl() <= MAX_CTRL {
            return Ok(vec![self.trajectory.clone()]);
        }
        let rest: Vec<usize> = (0..self.breaks.len()).filter(|&i| self.breaks[i].v.iter().all(|&x| x == 0.0)).collect();
        let mut pieces = Vec::new();
        let mut from = 0usize;
        let last = self.breaks.len() - 1;
        while from < last {
            // A piece over breaks from..=to has to − from + 2 control points.
            let far = (from + MAX_CTRL - 2).min(last);
            let to =
                rest.iter().copied().filter(|&r| r > from && r <= far && 2 * (r - from + 2) >= MAX_CTRL).max().unwrap_or(far);
            let t0 = self.breaks[from].t;
            let part: Vec<Break> =
                self.breaks[from..=to].iter().map(|b| Break { t: b.t - t0, q: b.q.clone(), v: b.v.clone() }).collect();
            let (sp, timing) = timed_spline(&part, &self.limits)?;
            let start = if from == 0 { self.trajectory.start } else { StartPolicy::Queued };
            pieces.push(JointTrajectory::new(&self.trajectory.joints, sp, timing, start));
            from = to;
        }
        Ok(pieces)
    }
}

fn validate(path: &[Vec<f64>], limits: &[JointLimits], names: &[String]) -> Result<(), TimingError> {
    let n = limits.len();
    if names.len() != n {
        return Err(TimingError::Dimension { what: "names".into(), len: names.len(), joints: n });
    }
    for (j, l) in limits.iter().enumerate() {
        for (quantity, value) in [("velocity", l.velocity), ("acceleration", l.acceleration)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(TimingError::BadLimit { joint: names[j].clone(), quantity, value });
            }
        }
    }
    if path.len() < 2 {
        return Err(TimingError::TooFewWaypoints { count: path.len() });
    }
    for (k, q) in path.iter().enumerate() {
        if q.len() != n {
            return Err(TimingError::Dimension { what: format!("waypoint {k}"), len: q.len(), joints: n });
        }
        for (j, &x) in q.iter().enumerate() {
            if !x.is_finite() {
                return Err(TimingError::NonFinite { waypoint: k, joint: names[j].clone() });
            }
            if x < limits[j].lower || x > limits[j].upper {
                return Err(TimingError::OutOfLimits {
                    waypoint: k,
                    joint: names[j].clone(),
                    value: x,
                    range: (limits[j].lower, limits[j].upper),
                });
            }
        }
    }
    Ok(())
}

/// max_j |b_j − a_j| / v_j: the segment's time at full speed of its pacing joint (§3.2).
fn pace(a: &[f64], b: &[f64], v: &[f64]) -> f64 {
    a.iter().zip(b).zip(v).map(|((x, y), v)| (y - x).abs() / v).fold(0.0, f64::max)
}

/// The waypoints without repeats (zero-length segments).
fn dedup(path: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(path.len());
    for q in path {
        if out.last().is_none_or(|l| l != q) {
            out.push(q.clone());
        }
    }
    out
}

/// The waypoints without repeats and without interior points of collinear runs (same
/// direction within [`COLLINEAR_TOL`], directions normalised by the pace).
fn merge_collinear(path: &[Vec<f64>], v: &[f64]) -> Vec<Vec<f64>> {
    let w = dedup(path);
    if w.len() < 3 {
        return w;
    }
    let dir = |a: &[f64], b: &[f64]| -> Vec<f64> {
        let p = pace(a, b, v);
        a.iter().zip(b).map(|(x, y)| (y - x) / p).collect()
    };
    let mut out = vec![w[0].clone()];
    for k in 1..w.len() - 1 {
        let d0 = dir(out.last().expect("one"), &w[k]);
        let d1 = dir(&w[k], &w[k + 1]);
        let diff = d0.iter().zip(&d1).zip(v).map(|((x, y), v)| (x - y).abs() / v).fold(0.0, f64::max);
        if diff > COLLINEAR_TOL {
            out.push(w[k].clone());
        }
    }
    out.push(w[w.len() - 1].clone());
    out
}

/// Per-segment constants: Δ, D = pace, Δ̂ = Δ/D, A = min_j a_j/|Δ_j|.
struct Seg {
    d: Vec<f64>,
    pace: f64,
    unit: Vec<f64>,
    accel: f64,
}

fn segments(w: &[Vec<f64>], v: &[f64], a: &[f64]) -> Vec<Seg> {
    w.windows(2)
        .map(|p| {
            let d: Vec<f64> = p[0].iter().zip(&p[1]).map(|(x, y)| y - x).collect();
            let pace = pace(&p[0], &p[1], v);
            let unit = d.iter().map(|x| x / pace).collect();
            let accel = d.iter().zip(a).filter(|(x, _)| **x != 0.0).map(|(x, a)| a / x.abs()).fold(f64::INFINITY, f64::min);
            Seg { d, pace, unit, accel }
        })
        .collect()
}

/// β_k (blend duration per unit φ) and γ_k (deviation per unit x = φ²) of interior corner k.
fn corner_constants(s0: &Seg, s1: &Seg, a: &[f64]) -> (f64, f64) {
    let mut beta = 0.0f64;
    let mut dw = 0.0f64;
    for j in 0..a.len() {
        let diff = (s1.unit[j] - s0.unit[j]).abs();
        beta = beta.max(diff / a[j]);
        dw = dw.max(diff);
    }
    (beta, dw * beta / 8.0)
}

/// The largest corner speeds x_k = φ_k² (module docs); x_0 = x_m = 0.
fn corner_speeds(w: &[Vec<f64>], v: &[f64], a: &[f64], delta: f64) -> Vec<f64> {
    let m = w.len() - 1;
    let segs = segments(w, v, a);
    let mut beta = vec![0.0; m + 1];
    let mut x = vec![0.0; m + 1];
    for k in 1..m {
        let (b, g) = corner_constants(&segs[k - 1], &segs[k], a);
        beta[k] = b;
        let mut cap = 1.0f64;
        if g > 0.0 {
            cap = cap.min(delta / g);
        }
        if b > 0.0 {
            // At most half of each adjacent segment: x β/(2D) ≤ ½.
            cap = cap.min(segs[k - 1].pace / b).min(segs[k].pace / b);
        }
        x[k] = cap;
    }
    // Along segment k (from corner k to k+1), with D = pace, A = accel:
    //   |x_{k+1} − x_k| ≤ 2 A D² L,  L = 1 − (x_k β_k + x_{k+1} β_{k+1})/(2D).
    // Forward: x_{k+1}(1 + A D β_{k+1}) ≤ x_k (1 − A D β_k) + 2 A D²; backward symmetric.
    for _pass in 0..10_000 {
        let mut changed = false;
        for k in 0..m {
            let (dd, aa) = (segs[k].pace, segs[k].accel);
            let lim = (x[k] * (1.0 - aa * dd * beta[k]) + 2.0 * aa * dd * dd) / (1.0 + aa * dd * beta[k + 1]);
            if x[k + 1] > lim {
                x[k + 1] = lim.max(0.0);
                changed = true;
            }
        }
        for k in (0..m).rev() {
            let (dd, aa) = (segs[k].pace, segs[k].accel);
            let lim = (x[k + 1] * (1.0 - aa * dd * beta[k + 1]) + 2.0 * aa * dd * dd) / (1.0 + aa * dd * beta[k]);
            if x[k] > lim {
                x[k] = lim.max(0.0);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    x[0] = 0.0;
    x[m] = 0.0;
    x
}

/// The break states of the motion through corners `w` at speed fractions √x (module docs),
/// and its off-path intervals.
/// Also the time span of each segment's straight part (between its blends).
fn motion(w: &[Vec<f64>], x: &[f64], v: &[f64], a: &[f64]) -> (Vec<Break>, Vec<OffPath>, Vec<(f64, f64)>) {
    let m = w.len() - 1;
    let n = v.len();
    let segs = segments(w, v, a);
    let mut breaks = vec![Break { t: 0.0, q: w[0].clone(), v: vec![0.0; n] }];
    let mut off = Vec::new();
    let mut spans = Vec::with_capacity(m);
    let mut t = 0.0;
    let at = |k: usize, u: f64, rate: f64| -> (Vec<f64>, Vec<f64>) {
        let s = &segs[k];
        ((0..n).map(|j| w[k][j] + u * s.d[j]).collect(), (0..n).map(|j| rate * s.d[j]).collect())
    };
    let phi: Vec<f64> = x.iter().map(|x| x.max(0.0).sqrt()).collect();
    // Blend duration at each corner (0 at the ends and where φ = 0).
    let blend: Vec<f64> = (0..=m)
        .map(|k| if k == 0 || k == m || phi[k] == 0.0 { 0.0 } else { phi[k] * corner_constants(&segs[k - 1], &segs[k], a).0 })
        .collect();
    for k in 0..m {
        let s = &segs[k];
        // Rates on the segment parameter u ∈ [0, 1] at its ends, and where the blends leave it.
        let (w0, w1) = (phi[k] / s.pace, phi[k + 1] / s.pace);
        let u0 = w0 * blend[k] / 2.0;
        let u1 = 1.0 - w1 * blend[k + 1] / 2.0;
        let len = (u1 - u0).max(0.0);
        let (vmax, amax) = (1.0 / s.pace, s.accel);
        // Scalar trapezoid from rate w0 to w1 over len: peak² = (2 A L + w0² + w1²)/2.
        let peak = ((2.0 * amax * len + w0 * w0 + w1 * w1) / 2.0).sqrt().min(vmax).max(w0).max(w1);
        let ta = (peak - w0) / amax;
        let td = (peak - w1) / amax;
        let la = (peak * peak - w0 * w0) / (2.0 * amax);
        let ld = (peak * peak - w1 * w1) / (2.0 * amax);
        let lc = (len - la - ld).max(0.0);
        let tc = lc / peak.max(f64::MIN_POSITIVE);
        let tiny = 1e-12 * s.pace.max(1e-6);
        let mut u = u0;
        let t_seg = t;
        for (dt, du, rate) in [(ta, la, peak), (tc, lc, peak), (td, ld, w1)] {
            if dt > tiny {
                t += dt;
                u += du;
                let (q, vel) = at(k, u.min(u1), rate);
                breaks.push(Break { t, q, v: vel });
            }
        }
        spans.push((t_seg, t));
        // The blend at corner k + 1 (an interior corner passed with φ > 0).
        if k + 1 < m && blend[k + 1] > 0.0 {
            let b = blend[k + 1];
            let next = &segs[k + 1];
            let w_in: Vec<f64> = s.d.iter().map(|d| d * w1).collect();
            let w_out: Vec<f64> = next.d.iter().map(|d| d * phi[k + 1] / next.pace).collect();
            // Make the blend's start exactly the state just pushed (rounding of u).
            let start = breaks.last_mut().expect("a break");
            start.q = (0..n).map(|j| w[k + 1][j] - w_in[j] * b / 2.0).collect();
            start.v = w_in.clone();
            let t0 = t;
            t += b;
            let q_end: Vec<f64> = (0..n).map(|j| w[k + 1][j] + w_out[j] * b / 2.0).collect();
            let dev = (0..n).map(|j| (w_out[j] - w_in[j]).abs()).fold(0.0, f64::max) * b / 8.0;
            off.push(OffPath {
                t0_s: t0,
                t1_s: t,
                kind: OffPathKind::Blend { corner: k + 1 },
                deviation_rad: dev,
                max_speed: 0.0,
            });
            breaks.push(Break { t, q: q_end, v: w_out });
        }
    }
    // End exactly at the last waypoint, at rest.
    let last = breaks.last_mut().expect("a break");
    last.q = w[m].clone();
    last.v = vec![0.0; n];
    (breaks, off, spans)
}

/// Greedy shortcuts (module docs): from each kept waypoint the farthest later one such that
/// every waypoint between projects (ℓ2, clamped) onto the chord in order and lies within
/// `tol` (∞-norm) of its projection; then every chord point is within `tol` of the given
/// polyline too (between consecutive projections, the convex combination of the two offsets).
/// Returns the kept waypoints and, per chord that replaces more than one segment, its index
/// and its largest offset.
fn simplify(w: &[Vec<f64>], tol: f64) -> (Vec<Vec<f64>>, Vec<(usize, f64)>) {
    let chord_err = |a: usize, b: usize| -> Option<f64> {
        let (p, q) = (&w[a], &w[b]);
        let d: Vec<f64> = p.iter().zip(q).map(|(x, y)| y - x).collect();
        let dd: f64 = d.iter().map(|x| x * x).sum();
        let (mut last, mut err) = (0.0f64, 0.0f64);
        for r in &w[a + 1..b] {
            let lam = (r.iter().zip(p).zip(&d).map(|((r, p), d)| (r - p) * d).sum::<f64>() / dd).clamp(0.0, 1.0);
            let e = r.iter().zip(p).zip(&d).map(|((r, p), d)| (r - p - lam * d).abs()).fold(0.0, f64::max);
            // (Rounding slack: a grid path's corners lie exactly half a step off its diagonals.)
            if lam < last || e > tol * (1.0 + 1e-9) {
                return None;
            }
            last = lam;
            err = err.max(e);
        }
        Some(err)
    };
    let mut out = vec![w[0].clone()];
    let mut cuts = Vec::new();
    let mut a = 0;
    while a + 1 < w.len() {
        let (mut b, mut err) = (a + 1, 0.0);
        while b + 1 < w.len() {
            match chord_err(a, b + 1) {
                Some(e) => {
                    b += 1;
                    err = e;
                }
                None => break,
            }
        }
        if b > a + 1 {
            cuts.push((out.len() - 1, err));
        }
        out.push(w[b].clone());
        a = b;
    }
    (out, cuts)
}

/// The degree-2 B-spline over s = t/T through the break states (module docs) and T.
fn spline_of(breaks: &[Break]) -> Result<(BSpline, f64), TimingError> {
    let n = breaks[0].q.len();
    let tt = breaks.last().expect("breaks").t;
    let nb = breaks.len() - 1; // pieces
    let mut knots = vec![0.0; 3];
    knots.extend(breaks[1..nb].iter().map(|b| b.t / tt));
    knots.extend([1.0; 3]);
    let mut ctrl = Vec::with_capacity((nb + 2) * n);
    ctrl.extend_from_slice(&breaks[0].q);
    for i in 1..=nb {
        let (b, h) = (&breaks[i - 1], breaks[i].t - breaks[i - 1].t);
        ctrl.extend((0..n).map(|j| b.q[j] + b.v[j] * h / 2.0));
    }
    ctrl.extend_from_slice(&breaks[nb].q);
    let sp = BSpline::new(2, n, knots, ctrl).map_err(|e| TimingError::Spline(e.to_string()))?;
    Ok((sp, tt))
}

fn build(
    breaks: Vec<Break>,
    off_path: Vec<OffPath>,
    corners: Vec<Vec<f64>>,
    limits: &[JointLimits],
    names: &[String],
    rule_time_s: f64,
    method: TimingMethod,
) -> Result<Timed, TimingError> {
    let (sp, timing) = timed_spline(&breaks, limits)?;
    let duration = timing.duration_s;
    let scale = duration / breaks.last().expect("breaks").t;
    let breaks: Vec<Break> =
        breaks.into_iter().map(|b| Break { t: b.t * scale, v: b.v.iter().map(|x| x / scale).collect(), q: b.q }).collect();
    // Joint speeds are linear in t between breaks: the largest inside an interval is at a
    // break within or at its ends.
    let off_path: Vec<OffPath> = off_path
        .into_iter()
        .map(|o| {
            let (t0, t1) = (o.t0_s * scale, o.t1_s * scale);
            let tol = 1e-12 * duration;
            let max_speed = breaks
                .iter()
                .filter(|b| b.t >= t0 - tol && b.t <= t1 + tol)
                .flat_map(|b| b.v.iter().map(|x| x.abs()))
                .fold(0.0, f64::max);
            OffPath { t0_s: t0, t1_s: t1, max_speed, ..o }
        })
        .collect();
    let max_deviation_rad = off_path.iter().map(|o| o.deviation_rad).fold(0.0, f64::max);
    Ok(Timed {
        trajectory: JointTrajectory::new(names, sp, timing, StartPolicy::Queued),
        execution_time_s: duration,
        rule_time_s,
        method,
        corners,
        off_path,
        max_deviation_rad,
        breaks,
        limits: limits.to_vec(),
    })
}

/// The spline of `breaks` and its timing: the motion is at its limits by construction, and
/// the executor's own bound ([`min_duration`], rounding included) decides the duration.
fn timed_spline(breaks: &[Break], limits: &[JointLimits]) -> Result<(BSpline, TimeScaling), TimingError> {
    let (sp, t) = spline_of(breaks)?;
    let v: Vec<f64> = limits.iter().map(|l| l.velocity).collect();
    let a: Vec<f64> = limits.iter().map(|l| l.acceleration).collect();
    let t_min = min_duration(&sp, TimeProfile::Linear, &v, &a).map_err(|e| TimingError::Spline(e.to_string()))?;
    let timing = TimeScaling::new(TimeProfile::Linear, t.max(t_min)).map_err(|e| TimingError::Spline(e.to_string()))?;
    Ok((sp, timing))
}
