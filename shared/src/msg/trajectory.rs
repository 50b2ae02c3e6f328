//! The trajectory message: one clamped B-spline per joint over s ∈ [0, 1] with a shared knot
//! vector, a duration and time scaling s(t), a start policy, and optionally the process
//! parameters of the move.
//!
//! **Parameters with the move** (format v3): `has_params = 1` attaches a [`ProcessParams`]
//! that the executor applies in the control cycle this trajectory becomes active — started
//! now, at its time, at the end of the one before it in the queue, or as a blend target —
//! exactly as if a `ProcessParams` message had arrived in that cycle (the law, the driver's
//! `process_params` hook and telemetry see them). A sequence of moves therefore switches
//! parameters on the executor's clock, whatever the planner's host is doing. Attach with
//! [`Trajectory::attach_params`] or a `TrajectoryFile`'s `params`; receivers validate the
//! embedded parameters exactly as a `ProcessParams` message ([`TrajectoryError::Params`]).
//!
//! All joints share one knot vector and degree, as the planner produces them (chapter 4 uses
//! the same N_cp for every configuration variable); a multi-segment spline travels as one
//! B-spline with knot multiplicity p + 1 at its breaks (see `MultiSegment::to_bspline`).
//! Control points are stored joint-major (`ctrl[joint][point]`), and [`Trajectory::evaluate`]
//! reads them in place, so the executor never copies a received trajectory.
//!
//! [`TrajectoryFile`] is the same content as JSON, for `planner send` and for planner output.

use serde::{Deserialize, Serialize};

use super::params::{ParamsError, ProcessParams, ProcessParamsFile};
use super::{FORMAT_VERSION, Header, MAX_CTRL, MAX_DOF, MAX_KNOTS, NAME_LEN, read_name, write_name};
use crate::kinematics::JointLimits;
use crate::spline::{
    BSpline, MAX_DEGREE, MAX_ORDER, SplineError, TimeProfile, TimeScaling, accel_bounds_with, apply_chain_rule, basis_derivs,
    find_span, speed_bounds_with,
};

/// When a trajectory starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StartPolicy {
    /// At once; the first point must match the current state within tolerance.
    Now,
    /// At a CLOCK_MONOTONIC time (ns).
    AtTime {
        /// Start time (ns).
        time_ns: u64,
    },
    /// After the active trajectory ends (its end must match this one's start).
    Queued,
    /// Replace the active trajectory in motion, blending over `blend_s` seconds.
    Blend {
        /// Blend duration (s).
        blend_s: f64,
    },
}

impl StartPolicy {
    fn code(&self) -> u32 {
        match self {
            StartPolicy::Now => 0,
            StartPolicy::AtTime { .. } => 1,
            StartPolicy::Queued => 2,
            StartPolicy::Blend { .. } => 3,
        }
    }
}

crate::wire_struct! {
#[wire_name = "finishing_cell::Trajectory/v4"]
/// A joint trajectory on the wire. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Trajectory {
    /// Header (`trajectory_id` identifies it).
    pub header: Header,
    /// Joints in use.
    pub n_joints: u32,
    /// Spline degree p.
    pub degree: u32,
    /// Control points per joint.
    pub n_ctrl: u32,
    /// Start policy code: 0 now, 1 at time, 2 queued, 3 blend.
    pub start_policy: u32,
    /// Time profile code: 0 linear, 1 quintic, 2 trapezoid.
    pub time_profile: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Trapezoid blend fraction (profile 2).
    pub blend_fraction: f64,
    /// Duration T (s).
    pub duration_s: f64,
    /// Start time for policy 1 (CLOCK_MONOTONIC ns).
    pub start_time_ns: u64,
    /// Blend duration for policy 3 (s).
    pub blend_s: f64,
    /// 1: `params` travel with this move and apply when it starts; 0: none (the parameters in
    /// force stay).
    pub has_params: u32,
    /// Reserved, zero.
    pub reserved2: u32,
    /// The move's process parameters (when `has_params` = 1; their trial id is their header's).
    pub params: ProcessParams,
    /// Joint names, NUL-padded UTF-8, in the order of `ctrl`.
    pub joint_names: [[u8; NAME_LEN]; MAX_DOF],
    /// Shared knot vector (`n_ctrl + degree + 1` used).
    pub knots: [f64; MAX_KNOTS],
    /// Control points, joint-major: `ctrl[joint][point]`.
    pub ctrl: [[f64; MAX_CTRL]; MAX_DOF],
}
}

/// Why a trajectory message is invalid. `Copy`: safe to build in the executor's loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrajectoryError {
    /// Wrong format version.
    Version(u32),
    /// n_joints is 0 or above capacity.
    JointCount(u32),
    /// Degree is 0 or above [`MAX_DEGREE`].
    Degree(u32),
    /// n_ctrl is below degree + 1 or above [`MAX_CTRL`].
    ControlCount(u32),
    /// A knot is NaN or infinite.
    NonFiniteKnot {
        /// Index.
        index: usize,
    },
    /// Knots decrease.
    KnotsDecreasing {
        /// Index of the offending knot.
        index: usize,
    },
    /// The first/last p + 1 knots are not 0/1.
    NotClamped,
    /// An interior knot repeats more than p + 1 times.
    KnotMultiplicity {
        /// Index of the first repeat.
        index: usize,
    },
    /// A control point is NaN or infinite.
    NonFiniteControl {
        /// Joint.
        joint: usize,
        /// Point.
        point: usize,
    },
    /// Duration not finite or not positive.
    Duration(f64),
    /// Unknown time profile code.
    TimeProfile(u32),
    /// Trapezoid blend fraction outside (0, 0.5].
    BlendFraction(f64),
    /// Unknown start policy code.
    StartPolicy(u32),
    /// Blend duration not finite or not positive.
    BlendDuration(f64),
    /// `has_params` is neither 0 nor 1.
    HasParams(u32),
    /// The attached process parameters are invalid (as a `ProcessParams` message would be).
    Params(ParamsError),
    /// A joint name is empty or not UTF-8.
    JointName {
        /// Joint index.
        index: usize,
    },
    /// Two joints have the same name.
    DuplicateJointName {
        /// First index.
        first: usize,
        /// Second index.
        second: usize,
    },
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(f, "trajectory format version {v}, expected {FORMAT_VERSION}"),
            Self::JointCount(n) => write!(f, "trajectory n_joints = {n}, must be 1..={MAX_DOF}"),
            Self::Degree(d) => write!(f, "trajectory degree = {d}, must be 1..={MAX_DEGREE}"),
            Self::ControlCount(n) => write!(f, "trajectory n_ctrl = {n}, must be degree+1..={MAX_CTRL}"),
            Self::NonFiniteKnot { index } => write!(f, "trajectory knot {index} is not finite"),
            Self::KnotsDecreasing { index } => {
                write!(f, "trajectory knot {index} is below knot {}; knots must not decrease", index - 1)
            }
            Self::NotClamped => write!(f, "trajectory knots must start with p+1 zeros and end with p+1 ones"),
            Self::KnotMultiplicity { index } => write!(f, "trajectory knot {index} repeats more than degree+1 times"),
            Self::NonFiniteControl { joint, point } => {
                write!(f, "trajectory control point {point} of joint {joint} is not finite")
            }
            Self::Duration(d) => write!(f, "trajectory duration {d} s must be finite and positive"),
            Self::TimeProfile(c) => write!(f, "trajectory time profile code {c} is unknown (0 linear, 1 quintic, 2 trapezoid)"),
            Self::BlendFraction(b) => write!(f, "trajectory trapezoid blend fraction {b} must be in (0, 0.5]"),
            Self::StartPolicy(c) => {
                write!(f, "trajectory start policy code {c} is unknown (0 now, 1 at time, 2 queued, 3 blend)")
            }
            Self::BlendDuration(b) => write!(f, "trajectory blend duration {b} s must be finite and positive"),
            Self::HasParams(c) => write!(f, "trajectory has_params = {c}: must be 0 (none) or 1 (attached)"),
            Self::Params(e) => write!(f, "trajectory params: {e}"),
            Self::JointName { index } => write!(f, "trajectory joint name {index} is empty or not UTF-8"),
            Self::DuplicateJointName { first, second } => write!(f, "trajectory joints {first} and {second} have the same name"),
        }
    }
}

impl core::error::Error for TrajectoryError {}

/// Content that does not fit a [`Trajectory`].
#[derive(Debug, Clone, PartialEq)]
pub struct CapacityError {
    /// What overflowed ("joints", "control points", "degree", "joint name", ...).
    pub field: &'static str,
    /// How many were given (bytes for names).
    pub value: usize,
    /// The capacity.
    pub max: usize,
}

impl core::fmt::Display for CapacityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "trajectory message capacity exceeded: {} {} > {}", self.value, self.field, self.max)
    }
}

impl core::error::Error for CapacityError {}

/// Which limit a trajectory breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitKind {
    /// Position.
    Position,
    /// Velocity.
    Velocity,
    /// Acceleration.
    Acceleration,
}

/// A joint limit a trajectory would break, with the offending bound value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// Joint index.
    pub joint: usize,
    /// Position, velocity or acceleration.
    pub kind: LimitKind,
    /// The trajectory's extreme (control-polygon bound for positions, the exact per-span
    /// bound for speeds and accelerations; ∞ for an acceleration where the velocity jumps).
    pub value: f64,
    /// The limit it exceeds.
    pub limit: f64,
}

impl LimitViolation {
    /// The executor's reason code for it ([`crate::msg::event_code`]).
    pub fn event_code(&self) -> u32 {
        match self.kind {
            LimitKind::Position | LimitKind::Velocity => crate::msg::event_code::LIMIT,
            LimitKind::Acceleration => crate::msg::event_code::ACCELERATION_LIMIT,
        }
    }
}

impl core::fmt::Display for LimitViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "joint {} {:?} bound {:.6} exceeds limit {:.6}", self.joint, self.kind, self.value, self.limit)
    }
}

impl Default for Trajectory {
    /// The empty message (lets iceoryx2's `loan()` initialise a sample in shared memory).
    fn default() -> Self {
        Self::ZERO
    }
}

impl Trajectory {
    /// An empty (invalid until filled) message.
    pub const ZERO: Trajectory = Trajectory {
        header: Header::new(0, 0),
        n_joints: 0,
        degree: 0,
        n_ctrl: 0,
        start_policy: 0,
        time_profile: 0,
        reserved: 0,
        blend_fraction: 0.0,
        duration_s: 0.0,
        start_time_ns: 0,
        blend_s: 0.0,
        has_params: 0,
        reserved2: 0,
        params: ProcessParams::ZERO,
        joint_names: [[0; NAME_LEN]; MAX_DOF],
        knots: [0.0; MAX_KNOTS],
        ctrl: [[0.0; MAX_CTRL]; MAX_DOF],
    };

    /// A zeroed message on the heap (it is ~90 KB).
    pub fn boxed() -> Box<Trajectory> {
        Box::new(Self::ZERO)
    }

    /// Fills the message from a spline (dimension = joints), timing and start policy. Checks
    /// capacities; leaves the header's seq/stamp/ids to the sender. Removes attached
    /// parameters (a fill is a new move: attach its own with [`attach_params`](Self::attach_params)).
    pub fn fill(
        &mut self,
        spline: &BSpline,
        names: &[&str],
        timing: TimeScaling,
        start: StartPolicy,
    ) -> Result<(), CapacityError> {
        let n = spline.dim();
        if n > MAX_DOF {
            return Err(CapacityError { field: "joints", value: n, max: MAX_DOF });
        }
        if names.len() != n {
            return Err(CapacityError { field: "joint names (must equal joints)", value: names.len(), max: n });
        }
        if spline.n_ctrl() > MAX_CTRL {
            return Err(CapacityError { field: "control points", value: spline.n_ctrl(), max: MAX_CTRL });
        }
        for name in names {
            if name.len() > NAME_LEN {
                return Err(CapacityError { field: "bytes in a joint name", value: name.len(), max: NAME_LEN });
            }
        }
        self.header.format_version = FORMAT_VERSION;
        self.n_joints = n as u32;
        self.degree = spline.degree() as u32;
        self.n_ctrl = spline.n_ctrl() as u32;
        self.knots[..spline.knots().len()].copy_from_slice(spline.knots());
        self.knots[spline.knots().len()..].fill(0.0);
        for j in 0..n {
            for i in 0..spline.n_ctrl() {
                self.ctrl[j][i] = spline.ctrl_point(i)[j];
            }
            write_name(&mut self.joint_names[j], names[j]).map_err(|len| CapacityError {
                field: "bytes in a joint name (no NUL allowed)",
                value: len,
                max: NAME_LEN,
            })?;
        }
        for j in n..MAX_DOF {
            self.joint_names[j] = [0; NAME_LEN];
        }
        self.duration_s = timing.duration_s;
        (self.time_profile, self.blend_fraction) = match timing.profile {
            TimeProfile::Linear => (0, 0.0),
            TimeProfile::Quintic => (1, 0.0),
            TimeProfile::Trapezoid { blend_fraction } => (2, blend_fraction),
        };
        self.start_policy = start.code();
        self.start_time_ns = if let StartPolicy::AtTime { time_ns } = start { time_ns } else { 0 };
        self.blend_s = if let StartPolicy::Blend { blend_s } = start { blend_s } else { 0.0 };
        self.attach_params(None);
        Ok(())
    }

    /// Attaches the process parameters to apply when this move starts (`None`: removes
    /// them; the parameters in force then stay). They keep their trial id; their header gets
    /// the current format version.
    pub fn attach_params(&mut self, params: Option<&ProcessParams>) {
        match params {
            Some(p) => {
                self.params = *p;
                self.params.header.format_version = FORMAT_VERSION;
                self.has_params = 1;
            }
            None => {
                self.params = ProcessParams::ZERO;
                self.has_params = 0;
            }
        }
    }

    /// The parameters that travel with this move (valid message assumed).
    pub fn params(&self) -> Option<&ProcessParams> {
        (self.has_params == 1).then_some(&self.params)
    }

    /// Checks everything that can be checked without the robot: version, counts, knots,
    /// finiteness, timing, start policy, attached parameters (as `ProcessParams::validate`),
    /// names. Cost is linear in the used size. The same checks in three parts, in this order:
    /// [`validate_head`](Self::validate_head), the control points, and
    /// [`validate_tail`](Self::validate_tail) — so that a receiver can check the control
    /// points while it copies them, reading them once (the executor's ingest does).
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        self.validate_head()?;
        let (n, nc) = (self.n_joints as usize, self.n_ctrl as usize);
        for j in 0..n {
            let row = &self.ctrl[j][..nc];
            if !all_finite(row) {
                let point = row.iter().position(|v| !v.is_finite()).unwrap_or(0);
                return Err(TrajectoryError::NonFiniteControl { joint: j, point });
            }
        }
        self.validate_tail()
    }

    /// The first part of [`validate`](Self::validate): format version, joint, degree and
    /// control-point counts, and the knot vector (finite, non-decreasing, clamped, no interior
    /// multiplicity above p + 1). After it, `n_joints`, `degree`, `n_ctrl` and the used knots
    /// may be relied on. Reads no control point.
    pub fn validate_head(&self) -> Result<(), TrajectoryError> {
        self.header.check_version().map_err(TrajectoryError::Version)?;
        let n = self.n_joints as usize;
        if n == 0 || n > MAX_DOF {
            return Err(TrajectoryError::JointCount(self.n_joints));
        }
        let p = self.degree as usize;
        if p == 0 || p > MAX_DEGREE {
            return Err(TrajectoryError::Degree(self.degree));
        }
        let nc = self.n_ctrl as usize;
        if nc < p + 1 || nc > MAX_CTRL {
            return Err(TrajectoryError::ControlCount(self.n_ctrl));
        }
        let nk = nc + p + 1;
        let k = &self.knots[..nk];
        if knots_look_valid(k, p) {
            return Ok(());
        }
        // Something is wrong: find the first fault, in this order.
        for (i, v) in k.iter().enumerate() {
            if !v.is_finite() {
                return Err(TrajectoryError::NonFiniteKnot { index: i });
            }
            if i > 0 && *v < k[i - 1] {
                return Err(TrajectoryError::KnotsDecreasing { index: i });
            }
        }
        for i in 0..=p {
            if k[i] != 0.0 || k[nk - 1 - i] != 1.0 {
                return Err(TrajectoryError::NotClamped);
            }
        }
        let mut run = 1;
        for i in p + 2..nk - p - 1 {
            run = if k[i] == k[i - 1] { run + 1 } else { 1 };
            if run > p + 1 {
                return Err(TrajectoryError::KnotMultiplicity { index: i });
            }
        }
        Ok(())
    }

    /// The last part of [`validate`](Self::validate): duration, time profile, start policy,
    /// attached parameters and joint names. Reads no control point; assumes
    /// [`validate_head`](Self::validate_head) passed (it reads `n_joints` names).
    pub fn validate_tail(&self) -> Result<(), TrajectoryError> {
        let n = (self.n_joints as usize).min(MAX_DOF);
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(TrajectoryError::Duration(self.duration_s));
        }
        match self.time_profile {
            0 | 1 => {}
            2 => {
                if !(self.blend_fraction > 0.0 && self.blend_fraction <= 0.5) {
                    return Err(TrajectoryError::BlendFraction(self.blend_fraction));
                }
            }
            c => return Err(TrajectoryError::TimeProfile(c)),
        }
        match self.start_policy {
            0..=2 => {}
            3 => {
                if !(self.blend_s.is_finite() && self.blend_s > 0.0) {
                    return Err(TrajectoryError::BlendDuration(self.blend_s));
                }
            }
            c => return Err(TrajectoryError::StartPolicy(c)),
        }
        match self.has_params {
            0 => {}
            1 => self.params.validate().map_err(TrajectoryError::Params)?,
            c => return Err(TrajectoryError::HasParams(c)),
        }
        for j in 0..n {
            match read_name(&self.joint_names[j]) {
                Some(s) if !s.is_empty() => {}
                _ => return Err(TrajectoryError::JointName { index: j }),
            }
            for i in 0..j {
                if self.joint_names[i] == self.joint_names[j] {
                    return Err(TrajectoryError::DuplicateJointName { first: i, second: j });
                }
            }
        }
        Ok(())
    }

    /// The time scaling (valid message assumed).
    pub fn timing(&self) -> TimeScaling {
        let profile = match self.time_profile {
            1 => TimeProfile::Quintic,
            2 => TimeProfile::Trapezoid { blend_fraction: self.blend_fraction },
            _ => TimeProfile::Linear,
        };
        TimeScaling { profile, duration_s: self.duration_s }
    }

    /// The start policy (valid message assumed).
    pub fn start(&self) -> StartPolicy {
        match self.start_policy {
            1 => StartPolicy::AtTime { time_ns: self.start_time_ns },
            2 => StartPolicy::Queued,
            3 => StartPolicy::Blend { blend_s: self.blend_s },
            _ => StartPolicy::Now,
        }
    }

    /// Joint name `j` ("" if invalid).
    pub fn joint_name(&self, j: usize) -> &str {
        read_name(&self.joint_names[j]).unwrap_or("")
    }

    /// Derivatives 0..=order (≤ 3) with respect to s, read in place from the message:
    /// `out[k * n_joints + j]`. No allocation. The message must have passed `validate`.
    #[inline]
    pub fn evaluate_s(&self, s: f64, order: usize, out: &mut [f64]) {
        let n = self.n_joints as usize;
        let p = self.degree as usize;
        let nc = self.n_ctrl as usize;
        let order = order.min(MAX_ORDER);
        let knots = &self.knots[..nc + p + 1];
        let s = s.clamp(0.0, 1.0);
        let span = find_span(nc, p, knots, s);
        let mut ders = [[0.0; MAX_DEGREE + 1]; MAX_ORDER + 1];
        basis_derivs(span, s, p, knots, order, &mut ders);
        let out = &mut out[..(order + 1) * n];
        out.fill(0.0);
        for j in 0..n {
            let c = &self.ctrl[j][span - p..=span];
            for k in 0..=order {
                let mut acc = 0.0;
                for r in 0..=p {
                    acc += ders[k][r] * c[r];
                }
                out[k * n + j] = acc;
            }
        }
    }

    /// Joint position, velocity, ... at time t ∈ [0, T] through the time scaling:
    /// `out[k * n_joints + j]`. No allocation. The message must have passed `validate`.
    #[inline]
    pub fn evaluate_t(&self, t: f64, order: usize, out: &mut [f64]) {
        let ds = self.timing().eval(t);
        self.evaluate_s(ds[0], order, out);
        apply_chain_rule(&ds, self.n_joints as usize, order.min(MAX_ORDER), out);
    }

    /// Checks joint position limits through the control polygon (convex hull: never misses a
    /// violation), velocity limits through [`crate::spline::speed_bounds_with`] and
    /// acceleration limits (where finite) through [`crate::spline::accel_bounds_with`] — the
    /// bounds the planner times trajectories with. `limits` in the message's joint order.
    /// No allocation.
    pub fn check_limits(&self, limits: &[JointLimits]) -> Result<(), LimitViolation> {
        let n = self.n_joints as usize;
        let p = self.degree as usize;
        let nc = self.n_ctrl as usize;
        let ts = self.timing();
        for (j, lim) in limits.iter().enumerate().take(n) {
            for &v in &self.ctrl[j][..nc] {
                if v < lim.lower {
                    return Err(LimitViolation { joint: j, kind: LimitKind::Position, value: v, limit: lim.lower });
                }
                if v > lim.upper {
                    return Err(LimitViolation { joint: j, kind: LimitKind::Position, value: v, limit: lim.upper });
                }
            }
        }
        let knots = &self.knots[..nc + p + 1];
        let mut bounds = [0.0; MAX_DOF];
        speed_bounds_with(p, knots, nc, n, |i, j| self.ctrl[j][i], ts.profile, &mut bounds);
        for (j, lim) in limits.iter().enumerate().take(n) {
            let v = bounds[j] / ts.duration_s;
            // Relative slack for the rounding of T = bound / limit on the planner side.
            if v > lim.velocity * (1.0 + 1e-9) {
                return Err(LimitViolation { joint: j, kind: LimitKind::Velocity, value: v, limit: lim.velocity });
            }
        }
        if limits.iter().take(n).any(|l| l.acceleration.is_finite()) {
            accel_bounds_with(p, knots, nc, n, |i, j| self.ctrl[j][i], ts.profile, &mut bounds);
            let t2 = ts.duration_s * ts.duration_s;
            for (j, lim) in limits.iter().enumerate().take(n) {
                let a = bounds[j] / t2;
                // The same slack, for T = √(bound / limit).
                if a > lim.acceleration * (1.0 + 1e-9) {
                    return Err(LimitViolation { joint: j, kind: LimitKind::Acceleration, value: a, limit: lim.acceleration });
                }
            }
        }
        Ok(())
    }

    /// The spline as a [`BSpline`] (allocates; non-RT use).
    pub fn to_spline(&self) -> Result<BSpline, SplineError> {
        let n = self.n_joints as usize;
        let p = self.degree as usize;
        let nc = self.n_ctrl as usize;
        let mut ctrl = Vec::with_capacity(n * nc);
        for i in 0..nc {
            for j in 0..n {
                ctrl.push(self.ctrl[j][i]);
            }
        }
        BSpline::new(p, n, self.knots[..nc + p + 1].to_vec(), ctrl)
    }
}

/// One branch-free pass deciding what `validate_head`'s knot loops decide: finite,
/// non-decreasing, clamped (`p + 1` zeros and ones at the ends), and no interior knot repeated
/// more than `p + 1` times — with non-decreasing knots that is `k[i] ≠ k[i − p − 1]` for
/// every `i` whose run would be interior. False means "look closer", not which fault.
fn knots_look_valid(k: &[f64], p: usize) -> bool {
    let nk = k.len();
    let mut bad = !all_finite(k);
    for w in k.windows(2) {
        bad |= w[1] < w[0];
    }
    for i in 0..=p {
        bad |= k[i] != 0.0 || k[nk - 1 - i] != 1.0;
    }
    // The precise loop counts runs over i in p+2..nk−p−1; a run longer than p + 1 ending at
    // i there has k[i] == k[i − p − 1] with i − p − 1 ≥ 1.
    for i in (2 * p + 2)..nk.saturating_sub(p + 1) {
        bad |= k[i] == k[i - p - 1];
    }
    !bad
}

/// Whether every value is finite: `0 · x` is ±0 for a finite x and NaN for ±∞ or NaN, and a
/// sum of them stays 0 only if all are finite. Four independent sums over fixed chunks, so it
/// compiles to packed multiplications and additions (a short-circuit `all(is_finite)` does not
/// vectorize: it was 5 instructions a value).
#[inline]
fn all_finite(v: &[f64]) -> bool {
    let chunks = v.chunks_exact(4);
    let mut acc = chunks.remainder().iter().fold(0.0, |a, &x| a + x * 0.0);
    let mut lanes = [0.0f64; 4];
    for q in chunks {
        let q: &[f64; 4] = q.try_into().expect("chunks of 4");
        for l in 0..4 {
            lanes[l] += q[l] * 0.0;
        }
    }
    acc += lanes[0] + lanes[1] + lanes[2] + lanes[3];
    acc == 0.0
}

/// One joint of a [`TrajectoryFile`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryFileJoint {
    /// Joint name.
    pub name: String,
    /// Spline degree.
    pub degree: usize,
    /// Knot vector (clamped over [0, 1]).
    pub knots: Vec<f64>,
    /// Control points.
    pub control_points: Vec<f64>,
}

/// Time scaling of a [`TrajectoryFile`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryFileTiming {
    /// "linear", "quintic" or "trapezoid".
    pub profile: String,
    /// For "trapezoid": fraction of T spent accelerating.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend_fraction: Option<f64>,
}

/// A trajectory as JSON: the same content as the [`Trajectory`] message.
///
/// ```json
/// { "duration_s": 4.0, "timing": {"profile": "quintic"}, "start": "now",
///   "params": {"mode": "impedance", "trial_id": 7, "normal_force_n": 5.0},
///   "joints": [ {"name": "j1", "degree": 3, "knots": [0,0,0,0,1,1,1,1],
///                "control_points": [0.0, 0.1, 0.2, 0.3]} ] }
/// ```
///
/// `params` is optional (absent: the move carries none, as files before format v3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryFile {
    /// Duration T (s).
    pub duration_s: f64,
    /// Time scaling.
    pub timing: TrajectoryFileTiming,
    /// "now", "queued", or {"at_time_ns": t} / {"blend_s": b}.
    #[serde(default = "default_start")]
    pub start: serde_json_value::StartSpec,
    /// Process parameters applied when the move starts (module docs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<ProcessParamsFile>,
    /// Joints in order.
    pub joints: Vec<TrajectoryFileJoint>,
}

fn default_start() -> serde_json_value::StartSpec {
    serde_json_value::StartSpec::Keyword("now".into())
}

/// Serde helper types for the start policy.
pub mod serde_json_value {
    use serde::{Deserialize, Serialize};

    /// `"now"`, `"queued"`, `{"at_time_ns": t}` or `{"blend_s": b}`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(untagged)]
    pub enum StartSpec {
        /// "now" or "queued".
        Keyword(String),
        /// Start at a monotonic time.
        AtTime {
            /// Time (ns).
            at_time_ns: u64,
        },
        /// Blend over b seconds.
        Blend {
            /// Blend duration (s).
            blend_s: f64,
        },
    }
}

/// What is wrong with a trajectory file.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectoryFileError {
    /// Not JSON of the documented shape.
    Parse(String),
    /// A field is unusable (which one, and why).
    Field {
        /// JSON path of the field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// It does not fit the message.
    Capacity(CapacityError),
}

impl core::fmt::Display for TrajectoryFileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Parse(e) => write!(f, "trajectory file: {e}"),
            Self::Field { field, reason } => write!(f, "trajectory file: {field}: {reason}"),
            Self::Capacity(e) => write!(f, "trajectory file: {e}"),
        }
    }
}

impl core::error::Error for TrajectoryFileError {}

impl TrajectoryFile {
    /// The same path run backwards: q'(s) = q(1 − s) (knots mirrored, control points
    /// reversed), with the same duration, timing, start and parameters. A symmetric time profile
    /// (linear, quintic, trapezoid) makes the reversed motion the original played backwards.
    pub fn reversed(&self) -> TrajectoryFile {
        let mut r = self.clone();
        for j in &mut r.joints {
            j.knots = j.knots.iter().rev().map(|k| 1.0 - k).collect();
            j.control_points.reverse();
        }
        r
    }

    /// The file form of a spline with names and timing.
    pub fn from_spline(spline: &BSpline, names: &[String], timing: TimeScaling, start: StartPolicy) -> TrajectoryFile {
        let profile = match timing.profile {
            TimeProfile::Linear => ("linear", None),
            TimeProfile::Quintic => ("quintic", None),
            TimeProfile::Trapezoid { blend_fraction } => ("trapezoid", Some(blend_fraction)),
        };
        let start = match start {
            StartPolicy::Now => serde_json_value::StartSpec::Keyword("now".into()),
            StartPolicy::Queued => serde_json_value::StartSpec::Keyword("queued".into()),
            StartPolicy::AtTime { time_ns } => serde_json_value::StartSpec::AtTime { at_time_ns: time_ns },
            StartPolicy::Blend { blend_s } => serde_json_value::StartSpec::Blend { blend_s },
        };
        TrajectoryFile {
            duration_s: timing.duration_s,
            timing: TrajectoryFileTiming { profile: profile.0.into(), blend_fraction: profile.1 },
            start,
            params: None,
            joints: names
                .iter()
                .enumerate()
                .map(|(j, name)| TrajectoryFileJoint {
                    name: name.clone(),
                    degree: spline.degree(),
                    knots: spline.knots().to_vec(),
                    control_points: spline.joint_ctrl(j),
                })
                .collect(),
        }
    }

    /// Parses JSON text.
    pub fn from_json(text: &str) -> Result<TrajectoryFile, TrajectoryFileError> {
        serde_json_parse(text)
    }

    /// The spline, timing and start policy, with every field checked and named on error.
    pub fn to_parts(&self) -> Result<(BSpline, Vec<String>, TimeScaling, StartPolicy), TrajectoryFileError> {
        let field = |f: String, r: String| TrajectoryFileError::Field { field: f, reason: r };
        if self.joints.is_empty() {
            return Err(field("joints".into(), "must list at least one joint".into()));
        }
        let j0 = &self.joints[0];
        for (j, jt) in self.joints.iter().enumerate().skip(1) {
            if jt.degree != j0.degree {
                return Err(field(
                    format!("joints[{j}].degree"),
                    format!("{} differs from joints[0].degree {}; the wire format shares one degree", jt.degree, j0.degree),
                ));
            }
            if jt.knots != j0.knots {
                return Err(field(
                    format!("joints[{j}].knots"),
                    "differ from joints[0].knots; the wire format shares one knot vector".into(),
                ));
            }
            if jt.control_points.len() != j0.control_points.len() {
                return Err(field(
                    format!("joints[{j}].control_points"),
                    format!("{} points, joints[0] has {}", jt.control_points.len(), j0.control_points.len()),
                ));
            }
        }
        let n = self.joints.len();
        let nc = j0.control_points.len();
        let mut ctrl = Vec::with_capacity(n * nc);
        for i in 0..nc {
            for jt in &self.joints {
                ctrl.push(jt.control_points[i]);
            }
        }
        let spline = BSpline::new(j0.degree, n, j0.knots.clone(), ctrl).map_err(|e| field("joints".into(), e.to_string()))?;
        let profile = match (self.timing.profile.as_str(), self.timing.blend_fraction) {
            ("linear", _) => TimeProfile::Linear,
            ("quintic", _) => TimeProfile::Quintic,
            ("trapezoid", Some(b)) => TimeProfile::Trapezoid { blend_fraction: b },
            ("trapezoid", None) => {
                return Err(field("timing.blend_fraction".into(), "is required for the trapezoid profile".into()));
            }
            (other, _) => {
                return Err(field("timing.profile".into(), format!("'{other}' is not one of linear, quintic, trapezoid")));
            }
        };
        let timing =
            TimeScaling::new(profile, self.duration_s).map_err(|e| field("duration_s / timing".into(), e.to_string()))?;
        let start = match &self.start {
            serde_json_value::StartSpec::Keyword(k) if k == "now" => StartPolicy::Now,
            serde_json_value::StartSpec::Keyword(k) if k == "queued" => StartPolicy::Queued,
            serde_json_value::StartSpec::Keyword(k) => {
                return Err(field(
                    "start".into(),
                    format!("'{k}' is not now, queued, {{\"at_time_ns\": t}} or {{\"blend_s\": b}}"),
                ));
            }
            serde_json_value::StartSpec::AtTime { at_time_ns } => StartPolicy::AtTime { time_ns: *at_time_ns },
            serde_json_value::StartSpec::Blend { blend_s } => {
                if !(blend_s.is_finite() && *blend_s > 0.0) {
                    return Err(field("start.blend_s".into(), format!("{blend_s} must be finite and positive")));
                }
                StartPolicy::Blend { blend_s: *blend_s }
            }
        };
        let names = self.joints.iter().map(|j| j.name.clone()).collect();
        Ok((spline, names, timing, start))
    }

    /// The same move with `params` attached (`None`: without parameters).
    pub fn with_params(mut self, params: Option<&ProcessParams>) -> TrajectoryFile {
        self.params = params.map(ProcessParamsFile::from);
        self
    }

    /// The attached parameters in wire form, validated (`Err` names `params.<field>`).
    pub fn wire_params(&self) -> Result<Option<ProcessParams>, TrajectoryFileError> {
        self.params
            .as_ref()
            .map(ProcessParamsFile::to_params)
            .transpose()
            .map_err(|e| TrajectoryFileError::Field { field: "params".into(), reason: e.to_string() })
    }

    /// Fills a message from the file (capacity-checked), with its parameters attached.
    pub fn to_wire(&self, out: &mut Trajectory) -> Result<(), TrajectoryFileError> {
        let start = self.to_parts()?.3;
        self.to_wire_as(out, start)
    }

    /// [`to_wire`](Self::to_wire) with another start policy than the file's.
    pub fn to_wire_as(&self, out: &mut Trajectory, start: StartPolicy) -> Result<(), TrajectoryFileError> {
        let (spline, names, timing, _) = self.to_parts()?;
        let params = self.wire_params()?;
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        out.fill(&spline, &refs, timing, start).map_err(TrajectoryFileError::Capacity)?;
        out.attach_params(params.as_ref());
        Ok(())
    }
}

/// Parses, naming the field a type or value error is in (`joints[0].control_points[3]: invalid
/// type: string "0.5", expected f64 at line 1 column 124`).
fn serde_json_parse(text: &str) -> Result<TrajectoryFile, TrajectoryFileError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let parsed: TrajectoryFile = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        TrajectoryFileError::Parse(if path == "." || path.is_empty() { inner.to_string() } else { format!("{path}: {inner}") })
    })?;
    // Nothing but whitespace after the value (as serde_json::from_str checks).
    de.end().map_err(|e| TrajectoryFileError::Parse(e.to_string()))?;
    Ok(parsed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// The knot loops of `validate_head` as they were before the branch-free pass: the
    /// reference for it.
    fn knots_ok_by_loops(k: &[f64], p: usize) -> bool {
        let nk = k.len();
        for (i, v) in k.iter().enumerate() {
            if !v.is_finite() || (i > 0 && *v < k[i - 1]) {
                return false;
            }
        }
        if (0..=p).any(|i| k[i] != 0.0 || k[nk - 1 - i] != 1.0) {
            return false;
        }
        let mut run = 1;
        for i in p + 2..nk - p - 1 {
            run = if k[i] == k[i - 1] { run + 1 } else { 1 };
            if run > p + 1 {
                return false;
            }
        }
        true
    }

    /// The branch-free knot check decides as the loops on random clamped vectors with runs of
    /// repeated knots (up to p + 2 long, also next to the clamped ends) and planted faults,
    /// and `validate_head` reports the loops' first fault.
    #[test]
    fn branch_free_knot_check_agrees_with_the_loops() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut msg = Trajectory::boxed();
        let (mut valid, mut invalid) = (0, 0);
        for _ in 0..20_000 {
            let p = rng.random_range(1..=MAX_DEGREE);
            let nc = rng.random_range(p + 1..=60);
            let nk = nc + p + 1;
            let mut k = vec![0.0; nk];
            let inner = nc - p - 1;
            let mut u: Vec<f64> = (0..inner).map(|_| rng.random_range(0.0..1.0)).collect();
            u.sort_by(f64::total_cmp);
            let mut i = 0;
            while i < u.len() {
                if rng.random_bool(0.2) {
                    let run = rng.random_range(1..=p + 2).min(u.len() - i);
                    let v = if rng.random_bool(0.1) {
                        0.0
                    } else if rng.random_bool(0.1) {
                        1.0
                    } else {
                        u[i]
                    };
                    u[i..i + run].fill(v);
                    i += run;
                } else {
                    i += 1;
                }
            }
            u.sort_by(f64::total_cmp);
            k[p + 1..p + 1 + inner].copy_from_slice(&u);
            k[nk - p - 1..].fill(1.0);
            match rng.random_range(0..8) {
                0 => k[rng.random_range(0..nk)] = [f64::NAN, f64::INFINITY, -0.5][rng.random_range(0..3)],
                1 => {
                    let a = rng.random_range(0..nk);
                    k[a] = rng.random_range(0.0..1.0);
                }
                _ => {}
            }
            msg.header.format_version = super::super::FORMAT_VERSION;
            (msg.n_joints, msg.degree, msg.n_ctrl) = (1, p as u32, nc as u32);
            msg.knots[..nk].copy_from_slice(&k);
            let fast = knots_look_valid(&k, p);
            let slow = knots_ok_by_loops(&k, p);
            assert_eq!(fast, slow, "p {p} knots {k:?}");
            assert_eq!(msg.validate_head().is_ok(), slow, "p {p} knots {k:?}: {:?}", msg.validate_head());
            if slow { valid += 1 } else { invalid += 1 }
        }
        assert!(valid > 3000 && invalid > 3000, "valid {valid}, invalid {invalid}");
    }

    #[test]
    fn all_finite_finds_every_kind_of_non_finite_value_anywhere() {
        for len in [0usize, 1, 3, 4, 5, 17, 400] {
            let mut v: Vec<f64> = (0..len).map(|i| (i as f64 - 7.0) * 1e300).collect();
            assert!(all_finite(&v));
            for i in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let keep = v[i];
                    v[i] = bad;
                    assert!(!all_finite(&v), "len {len}, {bad} at {i}");
                    v[i] = keep;
                }
            }
        }
    }
}
