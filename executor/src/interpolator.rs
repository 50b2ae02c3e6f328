//! Interpolation of the active trajectory at the loop's actual time, with start policies,
//! a queue of moves behind it, blended replacement in motion, and controlled stops.
//!
//! Trajectories arrive [`Prepared`] (checked and copied off the real-time thread) in numbered
//! slots; the interpolator only ever holds slot numbers, in fixed arrays (a queue of up to
//! [`MAX_QUEUE_DEPTH`] slots, nothing on the heap). Each running trajectory carries the
//! power form of the knot span it is in, made when it enters the span (O(joints · p²), once
//! per many cycles), so installing a trajectory costs a copy, not a conversion. Each cycle
//! [`Interpolator::sample`] returns the set point (q, q̇, q̈ feed-forward) in the driver's
//! joint order, and slots that are no longer needed, for reuse.
//!
//! # Start policies
//! - **now**: only while idle; the first point must match the held position within
//!   `start_tolerance`.
//! - **at time**: as *now*, at a given CLOCK_MONOTONIC time.
//! - **queued**: waits in a FIFO of up to `queue_depth` moves (`[start] queue_depth`, default
//!   [`DEFAULT_QUEUE_DEPTH`]) and starts exactly when the one before it ends
//!   (`t0_k = t0_{k−1} + T_{k−1}`, on the loop's clock: back to back, no gap, whatever the
//!   sender's timing); its start must match the end position and velocity of the last move
//!   accepted before it (the active one when the queue is empty). With nothing running it
//!   starts at once, as *now*. A move offered to a full queue is refused
//!   ([`Rejection::QueueFull`], naming the depth). At most one start and one end happen per
//!   `sample`; a move shorter than a period therefore shows for one cycle, but its successor's
//!   start time still follows the chain above.
//! - **blend**: replaces the active trajectory in mid-motion. Over the blend time B the set
//!   point is `(1 − β) · old(t) + β · new(t)` with β the quintic smoothstep of (t − t_s)/B:
//!   β, β' vanish at both ends, so position **and** velocity are continuous at the switch and
//!   at the end of the blend. Accepted only if the blended command provably stays within every
//!   joint's speed and acceleration limit (*Blend check* below; refused with
//!   [`Rejection::BlendTooFast`] / [`Rejection::BlendTooHard`], naming the joint, the value
//!   and the limit). Positions need no check: a convex combination of two positions within
//!   a joint's range is within it. A blend empties the queue (the queued moves continued the
//!   replaced trajectory, not the new one). A blend while another is under way is refused
//!   ([`Rejection::Blending`]): blending out of the mixture would jump to its target.
//!
//! # Blend check
//! With `d = new − old`, `e = new' − old'` (per joint, t in the window [t_s, t_s + B]) the
//! command is `q̇ = (1−β)old' + βnew' + β'd` and `q̈ = (1−β)old'' + βnew'' + 2β'e + β''d`;
//! the difference d grows during the blend, so the speed is not bounded by the start values
//! (an old move at +0.9·limit blended over 0.6 s into one at −0.9·limit reaches 2.3× the
//! limit). The check, on the real-time thread when the move is offered, cuts the window at
//! the breakpoints where q̇ or q̈ of either move may jump (a move's end, a trapezoid's phase
//! changes) and into [`BLEND_PIECES`] uniform pieces, evaluates the exact command at the
//! piece ends (one-sided at breakpoints), and bounds it inside each piece of length h:
//! `|q̇| ≤ max(|q̇₀|, |q̇₀ + q̈₀h/2|, |q̇₁|, |q̇₁ − q̈₁h/2|) + L₂h²/8` and
//! `|q̈| ≤ (|q̈₀| + |q̈₁|)/2 + L₂h/2` (each also ≤ its first-order bound), where `L₂` bounds
//! |q⃛| of the blend from the moves' own bounds on |q̇|, |q̈|, |q⃛| ([`Prepared::bounds`],
//! made on ingest), |β'| ≤ 1.875/B, |β''| ≤ 5.774/B², |β'''| ≤ 60/B³ and the piece's |d|, |e|.
//! A piece whose bound breaks a limit is halved (depth ≤ 10, about [`BLEND_EVALS`]
//! evaluations at most); an evaluated value above a limit refuses at once with that value;
//! a bound that cannot be brought under the limit refuses with the bound. Measured (random
//! pairs, `tests/interpolator.rs`): every refused blend's true peak is above its limit (the
//! test allows 2 % below for speed, 10 % for acceleration), and accepted ones stay within at
//! dense samples. Cost (`cargo run --release -p cell-lab --example blend_cost`): an
//! accepted blend ≈ 7–11 µs, a refused one ≈ 1 µs; no allocation.
//!
//! A timed start waits alone: refused while moves are queued, and a queued move is refused
//! while a timed one waits.
//!
//! # Stops
//! [`Interpolator::stop`] turns whatever is running into a per-joint deceleration ramp from
//! the current set point to rest, hard enough never to reach a joint limit, then holds. It
//! empties the queue. Every trajectory dropped before its end (by a stop, or replaced by a
//! blend) is listed once in [`Interpolator::take_dropped`], so the caller can report it.

use shared::kinematics::JointLimits;
use shared::math::MAX_DOF;
use shared::msg::{ProcessParams, StartPolicy};
use shared::spline::{ControlTable, SpanCursor, TimeScaling, apply_chain_rule};

/// The most moves that can wait behind the running one (the fixed capacity of the queue).
pub const MAX_QUEUE_DEPTH: usize = 64;
/// The queue depth unless configured otherwise (`[start] queue_depth`).
pub const DEFAULT_QUEUE_DEPTH: usize = 16;
/// The most trajectories the interpolator holds at once: running, blending from, a timed
/// start, and a full queue.
pub const MAX_HELD: usize = MAX_QUEUE_DEPTH + 3;

/// A trajectory ready to run: checked, its control points copied, mapped onto the driver's
/// joints. Power-form coefficients are made span by span as the run reaches them (see
/// `shared::spline::ControlTable`): installing costs a copy, not a conversion.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The planner's trajectory id.
    pub id: u64,
    /// The sender's lease id (`header.owner`): runs only while it holds the cell's lease.
    pub owner: u64,
    /// The joint splines (trajectory joint order).
    pub spline: ControlTable,
    /// Its time scaling.
    pub timing: TimeScaling,
    /// How to start it.
    pub start: StartPolicy,
    /// Joints in the trajectory.
    pub n: usize,
    /// Driver index of each trajectory joint.
    pub map: [usize; MAX_DOF],
    /// Position and velocity at t = 0 and t = T (trajectory joint order).
    pub q_start: [f64; MAX_DOF],
    /// Velocity at t = 0.
    pub qd_start: [f64; MAX_DOF],
    /// Position at t = T.
    pub q_end: [f64; MAX_DOF],
    /// Velocity at t = T.
    pub qd_end: [f64; MAX_DOF],
    /// Process parameters to apply when it starts (validated with the message).
    pub params: Option<ProcessParams>,
    /// Per trajectory joint, bounds over the whole motion on |q̇|, |q̈| and |q⃛| (rad/s,
    /// rad/s², rad/s³; ∞ where the derivative below jumps at a knot), from the hulls of the
    /// derivative control points and the profile's peak rates: [`Prepared::compute_endpoints`]
    /// fills them (off the real-time thread); the blend check uses them.
    pub bounds: [[f64; 3]; MAX_DOF],
}

impl Prepared {
    /// An empty slot with room for `max_ctrl` control points of up to `MAX_DOF` joints.
    pub fn with_capacity(max_ctrl: usize) -> Prepared {
        Prepared {
            id: 0,
            owner: 0,
            spline: ControlTable::with_capacity(max_ctrl, MAX_DOF),
            timing: TimeScaling { profile: shared::spline::TimeProfile::Linear, duration_s: 1.0 },
            start: StartPolicy::Now,
            n: 0,
            map: [0; MAX_DOF],
            q_start: [0.0; MAX_DOF],
            qd_start: [0.0; MAX_DOF],
            q_end: [0.0; MAX_DOF],
            qd_end: [0.0; MAX_DOF],
            params: None,
            bounds: [[0.0; 3]; MAX_DOF],
        }
    }

    /// Loads a validated wire trajectory: maps its joints onto `driver_joints` by name,
    /// copies knots and control points within this slot's capacity (no allocation when the
    /// slot was made with enough room), takes the attached process parameters, and computes
    /// the endpoints. Not real-time (it reads
    /// the whole message), but cheap enough for the ingest thread.
    pub fn load(&mut self, msg: &shared::msg::Trajectory, driver_joints: &[String]) -> Result<(), PrepareError> {
        let n = msg.n_joints as usize;
        for k in 0..n {
            let name = msg.joint_name(k);
            self.map[k] = driver_joints.iter().position(|d| d == name).ok_or(PrepareError::UnknownJoint { index: k })?;
            if self.map[..k].contains(&self.map[k]) {
                return Err(PrepareError::UnknownJoint { index: k });
            }
        }
        let p = msg.degree as usize;
        let nc = msg.n_ctrl as usize;
        self.spline.load(p, &msg.knots[..nc + p + 1], nc, n, |j| &msg.ctrl[j][..nc]).map_err(|_| PrepareError::Spline)?;
        self.id = msg.header.trajectory_id;
        self.owner = msg.header.owner;
        self.n = n;
        self.timing = msg.timing();
        self.start = msg.start();
        self.params = msg.params().copied();
        self.compute_endpoints();
        Ok(())
    }

    /// Checks joint position, speed and acceleration limits (`limits` in the trajectory's
    /// joint order): control-point hulls first, then exactly per span where a hull touches a
    /// limit — positions at span ends and interior extrema, speeds and accelerations by the
    /// bounds the planner times with (`shared::spline::speed_bounds`, `accel_bounds`).
    /// No allocation.
    pub fn check_limits(&self, limits: &[JointLimits]) -> Result<(), shared::msg::LimitViolation> {
        use shared::msg::{LimitKind, LimitViolation};
        use shared::spline::Quantity;
        let n = self.n;
        let (mut lo, mut hi, mut v, mut a) = ([0.0; MAX_DOF], [0.0; MAX_DOF], [0.0; MAX_DOF], [0.0; MAX_DOF]);
        for j in 0..n {
            // Rounding slack well below any tolerance that matters (1e-12 rad, 1e-9 relative).
            lo[j] = limits[j].lower - 1e-12;
            hi[j] = limits[j].upper + 1e-12;
            v[j] = limits[j].velocity * (1.0 + 1e-9);
            a[j] = limits[j].acceleration * (1.0 + 1e-9);
        }
        let (profile, duration) = (self.timing.profile, self.timing.duration_s);
        self.spline.check_within(profile, duration, &lo[..n], &hi[..n], &v[..n], &a[..n]).map_err(|(j, what, value, _)| {
            let l = &limits[j];
            match what {
                Quantity::Speed => LimitViolation { joint: j, kind: LimitKind::Velocity, value, limit: l.velocity },
                Quantity::Acceleration => {
                    LimitViolation { joint: j, kind: LimitKind::Acceleration, value, limit: l.acceleration }
                }
                Quantity::Position => {
                    let limit = if value < l.lower { l.lower } else { l.upper };
                    LimitViolation { joint: j, kind: LimitKind::Position, value, limit }
                }
            }
        })
    }

    /// Fills the endpoint values and the motion [`bounds`](Self::bounds) from the spline and
    /// timing (call after both are set). O(joints · control points).
    pub fn compute_endpoints(&mut self) {
        self.compute_bounds();
        let n = self.n;
        let mut out = [0.0; 3 * MAX_DOF];
        let mut cursor = SpanCursor::new();
        for (t, q, qd) in
            [(0.0, &mut self.q_start, &mut self.qd_start), (self.timing.duration_s, &mut self.q_end, &mut self.qd_end)]
        {
            let ds = self.timing.eval(t);
            self.spline.evaluate(ds[0], 1, &mut out[..2 * n], &mut cursor);
            apply_chain_rule(&ds, n, 1, &mut out[..2 * n]);
            q[..n].copy_from_slice(&out[..n]);
            qd[..n].copy_from_slice(&out[n..2 * n]);
        }
    }
}

impl Prepared {
    /// [`Prepared::bounds`]: with `D_k = max |d^k q/ds^k|` over the hull of the k-th
    /// derivative's control points and `ṡ ≤ σ'_max/T`, `|s̈| ≤ σ''_max/T²`, `|s⃛| ≤ σ'''_max/T³`
    /// (the chain rule of `shared::spline::timing`): `|q̇| ≤ D₁ṡ`, `|q̈| ≤ D₂ṡ² + D₁|s̈|`,
    /// `|q⃛| ≤ D₃ṡ³ + 3D₂ṡ|s̈| + D₁|s⃛|`. Where q' (q'') jumps at a knot (interior multiplicity
    /// ≥ p (p − 1)), |q̈| (|q⃛|) is unbounded: ∞. Within a trapezoid's phases s⃛ = 0 (the
    /// blend check splits at the phase ends).
    fn compute_bounds(&mut self) {
        use shared::spline::TimeProfile;
        let (p, nc, t) = (self.spline.degree(), self.spline.n_ctrl(), self.timing.duration_s);
        let knots = self.spline.knots();
        let prof = self.timing.profile;
        let s3 = if matches!(prof, TimeProfile::Quintic) { 60.0 } else { 0.0 };
        let (sd, sdd, sddd) = (prof.peak_rate() / t, prof.peak_accel() / (t * t), s3 / (t * t * t));
        // Largest interior knot multiplicity.
        let (mut mult, mut run) = (0usize, 0usize);
        for i in p + 1..nc {
            run = if i > p + 1 && knots[i] == knots[i - 1] { run + 1 } else { 1 };
            mult = mult.max(run);
        }
        let (v_cont, a_cont) = (mult < p, mult + 2 <= p);
        const M: usize = shared::msg::MAX_CTRL;
        if nc > M {
            self.bounds = [[f64::INFINITY; 3]; MAX_DOF];
            return;
        }
        // The factors of D^(r)_i = (p − r + 1)(D^(r−1)_{i+1} − D^(r−1)_i) / (u_{i+p+1} − u_{i+r}),
        // i < nc − r, once for all joints; a point over an empty knot interval has no
        // support (factor 0).
        let orders = p.min(3);
        let mut f = [[0.0; M]; 3];
        for (r, fr) in f.iter_mut().enumerate().take(orders) {
            let order = r + 1;
            for (i, fi) in fr.iter_mut().enumerate().take(nc - order) {
                let den = knots[i + p + 1] - knots[i + order];
                *fi = if den > 0.0 { (p - order + 1) as f64 / den } else { 0.0 };
            }
        }
        let mut buf = [[0.0; M]; 2];
        for k in 0..self.n {
            buf[0][..nc].copy_from_slice(self.spline.row(k));
            let mut hull = [0.0f64; 4];
            for r in 0..orders {
                let m = nc - r - 1;
                let (x, y) = buf.split_at_mut(1);
                let (src, dst) = if r % 2 == 0 { (&x[0], &mut y[0]) } else { (&y[0], &mut x[0]) };
                let (s0, s1, fr, d) = (&src[..m], &src[1..m + 1], &f[r][..m], &mut dst[..m]);
                for i in 0..m {
                    d[i] = (s1[i] - s0[i]) * fr[i];
                }
                hull[r + 1] = max_abs(&dst[..m]);
            }
            let [_, d1, d2, d3] = hull;
            let speed = d1 * sd;
            let accel = if v_cont { d2 * sd * sd + d1 * sdd } else { f64::INFINITY };
            let jerk = if a_cont { d3 * sd * sd * sd + 3.0 * d2 * sd * sdd + d1 * sddd } else { f64::INFINITY };
            self.bounds[k] = [speed, accel, jerk];
        }
    }
}

/// max |x_i| (0 for none), in four independent lanes (no loop-carried dependency).
fn max_abs(x: &[f64]) -> f64 {
    let mut m = [0.0f64; 4];
    let mut chunks = x.chunks_exact(4);
    for c in &mut chunks {
        for k in 0..4 {
            let v = c[k].abs();
            m[k] = if v > m[k] { v } else { m[k] };
        }
    }
    for &v in chunks.remainder() {
        m[0] = m[0].max(v.abs());
    }
    m[0].max(m[1]).max(m[2].max(m[3]))
}

/// Why a validated message could not be prepared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrepareError {
    /// Trajectory joint `index` is not a joint of the driver (or appears twice).
    UnknownJoint {
        /// Trajectory joint index.
        index: usize,
    },
    /// The spline could not be converted (should not happen after validation).
    Spline,
}

/// What the set point is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Holding a position, nothing to do.
    Idle,
    /// Following a trajectory.
    Following,
    /// Blending from one trajectory into another.
    Blending,
    /// Decelerating to a stop.
    Stopping,
}

/// One cycle's set point in driver joint order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// Joints.
    pub n: usize,
    /// Positions.
    pub q: [f64; MAX_DOF],
    /// Velocities.
    pub qd: [f64; MAX_DOF],
    /// Accelerations.
    pub qdd: [f64; MAX_DOF],
    /// What is happening.
    pub motion: Motion,
    /// The trajectory being followed (0 when idle).
    pub trajectory_id: u64,
    /// Its path parameter s.
    pub s: f64,
}

/// Why a trajectory was not accepted. `Copy`: built on the real-time thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// `now`/`at time` while another trajectory runs (use queued or blend).
    Busy,
    /// No room to wait: `waiting` moves wait already and the queue holds `depth`; or
    /// (`waiting < depth`) a timed start is involved, which waits alone.
    QueueFull {
        /// Moves waiting (queued, or the timed one).
        waiting: usize,
        /// The queue depth.
        depth: usize,
    },
    /// The first point is too far from where the robot is (or from the previous end).
    StartMismatch {
        /// Driver joint.
        joint: usize,
        /// Distance (rad or m).
        error: f64,
        /// Tolerance.
        tolerance: f64,
    },
    /// The start velocity does not continue the previous trajectory's end velocity.
    VelocityMismatch {
        /// Driver joint.
        joint: usize,
        /// Difference (rad/s or m/s).
        error: f64,
    },
    /// The blend would move a joint faster than its limit.
    BlendTooFast {
        /// Driver joint.
        joint: usize,
        /// The blended command's speed: a value it reaches, or (refused for want of proof)
        /// the bound that could not be brought under the limit.
        speed: f64,
        /// The limit.
        limit: f64,
    },
    /// The blend would accelerate a joint beyond its limit.
    BlendTooHard {
        /// Driver joint.
        joint: usize,
        /// The blended command's |q̈|: a value it reaches, or the bound (as for
        /// [`Rejection::BlendTooFast`]).
        acceleration: f64,
        /// The limit.
        limit: f64,
    },
    /// A blend is under way (until `remaining_s` from now): blending out of a mixture would
    /// jump to the trajectory being blended into.
    Blending {
        /// Time left of the running blend (s).
        remaining_s: f64,
    },
    /// The start time has passed.
    StartTimePassed,
    /// The executor is stopping or faulted.
    NotReady,
    /// The sender does not hold the cell's lease (`held`: another client does); decided by the
    /// controller before the interpolator sees the move (`safety` module docs).
    NotOwner {
        /// Whether another client holds it.
        held: bool,
    },
}

/// Tolerances for starting trajectories.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartTolerances {
    /// Largest position mismatch at a start (rad or m).
    pub position: f64,
    /// Largest velocity mismatch for a queued start (rad/s or m/s).
    pub velocity: f64,
}

/// A trajectory in motion: its slot, start time, and the power form of the span it is in.
#[derive(Debug, Clone, Copy)]
struct Run {
    slot: usize,
    t0: f64,
    cursor: SpanCursor,
}

impl Run {
    fn new(slot: usize, t0: f64) -> Run {
        Run { slot, t0, cursor: SpanCursor::new() }
    }
}

#[derive(Debug, Clone, Copy)]
struct Ramp {
    q0: [f64; MAX_DOF],
    v0: [f64; MAX_DOF],
    a: [f64; MAX_DOF],
    t0: f64,
}

/// Slots the interpolator gave up this cycle (after a stop: everything it held).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Released {
    // A blend replacing a blend and a stop in the same cycle release at most MAX_HELD; the
    // margin makes that bound not the only guard against a lost slot.
    slots: [usize; MAX_HELD + 4],
    len: usize,
}

impl Default for Released {
    fn default() -> Self {
        Released { slots: [0; MAX_HELD + 4], len: 0 }
    }
}

impl Released {
    fn push(&mut self, s: usize) {
        if self.len < self.slots.len() {
            self.slots[self.len] = s;
            self.len += 1;
        }
    }

    /// The released slot numbers.
    pub fn as_slice(&self) -> &[usize] {
        &self.slots[..self.len]
    }
}

/// Trajectories dropped before their end (see [`Interpolator::take_dropped`]): slot numbers,
/// each with whether it had started. The slots stay intact until they are released (the next
/// `sample`), so their ids can still be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dropped {
    slots: [(usize, bool); MAX_HELD + 4],
    len: usize,
}

impl Default for Dropped {
    fn default() -> Self {
        Dropped { slots: [(0, false); MAX_HELD + 4], len: 0 }
    }
}

impl Dropped {
    fn push(&mut self, slot: usize, started: bool) {
        if slot != usize::MAX && self.len < self.slots.len() {
            self.slots[self.len] = (slot, started);
            self.len += 1;
        }
    }

    /// (slot, had started), in the order running, queued (front first), timed.
    pub fn as_slice(&self) -> &[(usize, bool)] {
        &self.slots[..self.len]
    }
}

/// The queue: a ring of slot numbers, FIFO, fixed capacity.
#[derive(Debug, Clone, Copy)]
struct SlotQueue {
    ring: [usize; MAX_QUEUE_DEPTH],
    head: usize,
    len: usize,
}

impl SlotQueue {
    const EMPTY: SlotQueue = SlotQueue { ring: [0; MAX_QUEUE_DEPTH], head: 0, len: 0 };

    fn push_back(&mut self, s: usize) {
        debug_assert!(self.len < MAX_QUEUE_DEPTH);
        self.ring[(self.head + self.len) % MAX_QUEUE_DEPTH] = s;
        self.len += 1;
    }

    fn pop_front(&mut self) -> Option<usize> {
        if self.len == 0 {
            return None;
        }
        let s = self.ring[self.head];
        self.head = (self.head + 1) % MAX_QUEUE_DEPTH;
        self.len -= 1;
        Some(s)
    }

    fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len).map(move |k| self.ring[(self.head + k) % MAX_QUEUE_DEPTH])
    }
}

/// A queue depth outside 1..=[`MAX_QUEUE_DEPTH`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueueDepthError(pub usize);

impl core::fmt::Display for QueueDepthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "queue depth {} must be within 1..={MAX_QUEUE_DEPTH}", self.0)
    }
}

impl core::error::Error for QueueDepthError {}

/// Events of one `sample` call.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transitions {
    /// A trajectory started (its id).
    pub started: Option<u64>,
    /// The slot of the trajectory that started (its parameters apply now).
    pub started_slot: Option<usize>,
    /// A trajectory ended normally (its id).
    pub finished: Option<u64>,
    /// A timed trajectory could not start when its time came.
    pub rejected: Option<(u64, Rejection)>,
    /// The set point of this driver joint came out non-finite (q, q̇ or q̈); the returned set
    /// point is the last finite one instead. The caller must fault and stop.
    pub non_finite: Option<usize>,
    /// Slots to give back.
    pub released: Released,
}

/// The interpolator. See the module docs.
#[derive(Debug, Clone)]
pub struct Interpolator {
    n: usize,
    limits: [JointLimits; MAX_DOF],
    tol: StartTolerances,
    hold: [f64; MAX_DOF],
    active: Option<Run>,
    blend_from: Option<(Run, f64, f64)>, // (old run, blend start, duration)
    queue: SlotQueue,
    depth: usize,
    timed: Option<(usize, f64)>,
    ramp: Option<Ramp>,
    stop_decel: f64,
    last: Setpoint,
    pending_release: Released,
    dropped: Dropped,
}

/// Uniform pieces the blend window is first cut into (module docs, *Blend check*).
pub const BLEND_PIECES: usize = 16;
/// The evaluations of the blended command after which a blend check stops halving pieces
/// (its time bound; the pieces already split are finished, at most `BLEND_DEPTH` more).
pub const BLEND_EVALS: usize = 384;
/// Halvings of a piece at most.
const BLEND_DEPTH: usize = 10;
/// One-sided limits at a breakpoint are taken this far inside the piece (s).
const BLEND_SIDE_S: f64 = 1e-9;

/// The blended command's state at one instant, per driver joint: q̇, q̈ (of the blend),
/// `d = q_new − q_old` and `e = q̇_new − q̇_old`.
#[derive(Debug, Clone, Copy)]
struct BlendState {
    v: [f64; MAX_DOF],
    a: [f64; MAX_DOF],
    d: [f64; MAX_DOF],
    e: [f64; MAX_DOF],
}

/// The inputs of one blend check (copies of the runs: evaluating moves their cursors).
struct BlendCheck {
    hold: [f64; MAX_DOF],
    old: Run,
    new: Run,
    now: f64,
    b: f64,
    n: usize,
    /// Per driver joint, [`Prepared::bounds`] of the old and the new trajectory (0: not moved).
    bo: [[f64; 3]; MAX_DOF],
    bn: [[f64; 3]; MAX_DOF],
    vmax: [f64; MAX_DOF],
    amax: [f64; MAX_DOF],
    evals: usize,
}

impl BlendCheck {
    /// The state at `u` s into the blend; `side` −1/+1 takes the limit from the left/right
    /// (at a breakpoint), 0 the value.
    fn state(&mut self, slots: &[Prepared], u: f64, side: f64) -> BlendState {
        self.evals += 1;
        let t = self.now + u + side * BLEND_SIDE_S;
        let blank = Setpoint {
            n: self.n,
            q: self.hold,
            qd: [0.0; MAX_DOF],
            qdd: [0.0; MAX_DOF],
            motion: Motion::Blending,
            trajectory_id: 0,
            s: 0.0,
        };
        let (mut o, mut w) = (blank, blank);
        Interpolator::eval_run(&self.hold, &mut self.old, slots, t, &mut o);
        Interpolator::eval_run(&self.hold, &mut self.new, slots, t, &mut w);
        let [beta, b1, b2] = smoothstep(u / self.b);
        let (b1, b2) = (b1 / self.b, b2 / (self.b * self.b));
        let mut st = BlendState { v: [0.0; MAX_DOF], a: [0.0; MAX_DOF], d: [0.0; MAX_DOF], e: [0.0; MAX_DOF] };
        for j in 0..self.n {
            let (d, e) = (w.q[j] - o.q[j], w.qd[j] - o.qd[j]);
            st.d[j] = d;
            st.e[j] = e;
            st.v[j] = (1.0 - beta) * o.qd[j] + beta * w.qd[j] + b1 * d;
            st.a[j] = (1.0 - beta) * o.qdd[j] + beta * w.qdd[j] + 2.0 * b1 * e + b2 * d;
        }
        st
    }

    /// Proves the limits on the piece `[u0, u1]` (q̇ continuous, q̈ Lipschitz inside), halving
    /// it where the bound fails, or refuses: with a value the command reaches if an evaluated
    /// one breaks a limit, else with the bound that could not be brought under it.
    fn piece(
        &mut self,
        slots: &[Prepared],
        u0: f64,
        u1: f64,
        l: &BlendState,
        r: &BlendState,
        depth: usize,
    ) -> Result<(), Rejection> {
        let h = u1 - u0;
        let b = self.b;
        // max |β'|, |β''|, |β'''| of the quintic smoothstep over the blend.
        let (g1, g2, g3) = (1.875 / b, 5.773_502_691_896_26 / (b * b), 60.0 / (b * b * b));
        let mut fail = None;
        for j in 0..self.n {
            let (vmax, amax) = (self.vmax[j], self.amax[j]);
            let (vlim, alim) = (vmax / (1.0 + 1e-9), amax / (1.0 + 1e-9));
            for (v, a) in [(l.v[j], l.a[j]), (r.v[j], r.a[j])] {
                if !(v.abs() <= vmax) {
                    return Err(Rejection::BlendTooFast { joint: j, speed: v.abs(), limit: vlim });
                }
                if !(a.abs() <= amax) {
                    return Err(Rejection::BlendTooHard { joint: j, acceleration: a.abs(), limit: alim });
                }
            }
            let ([vo, ao, jo], [vn, an, jn]) = (self.bo[j], self.bn[j]);
            // |e| and |d| on the piece: e' = q̈_new − q̈_old, d' = e.
            let ee = (vo + vn).min(l.e[j].abs().max(r.e[j].abs()) + (ao + an) * h / 2.0);
            let dd = l.d[j].abs().max(r.d[j].abs()) + ee * h / 2.0;
            // |q̈| and |q⃛| of the blended command on the piece: a = (1−β)q̈_o + βq̈_n + 2β′e
            // + β″d, a′ = (1−β)q⃛_o + βq⃛_n + 3β′(q̈_n − q̈_o) + 3β″e + β‴d.
            let l1 = ao.max(an) + 2.0 * g1 * ee + g2 * dd;
            let l2 = jo.max(jn) + 3.0 * g1 * (ao + an) + 3.0 * g2 * ee + g3 * dd;
            // Speed: second order from each end over its half (|q̇″| ≤ l2), or first order.
            let (v0, v1, a0, a1) = (l.v[j], r.v[j], l.a[j], r.a[j]);
            let ends = v0.abs().max((v0 + a0 * h / 2.0).abs()).max(v1.abs()).max((v1 - a1 * h / 2.0).abs());
            let speed = (ends + l2 * h * h / 8.0).min((v0.abs() + v1.abs()) / 2.0 + l1 * h / 2.0);
            let accel = ((a0.abs() + a1.abs()) / 2.0 + l2 * h / 2.0).min(l1);
            if !(speed <= vmax) {
                fail = fail.or(Some(Rejection::BlendTooFast { joint: j, speed, limit: vlim }));
            } else if !(accel <= amax) {
                fail = fail.or(Some(Rejection::BlendTooHard { joint: j, acceleration: accel, limit: alim }));
            }
        }
        let Some(fail) = fail else { return Ok(()) };
        if depth >= BLEND_DEPTH || self.evals >= BLEND_EVALS {
            return Err(fail);
        }
        let um = 0.5 * (u0 + u1);
        let m = self.state(slots, um, 0.0);
        self.piece(slots, u0, um, l, &m, depth + 1)?;
        self.piece(slots, um, u1, &m, r, depth + 1)
    }
}

fn smoothstep(x: f64) -> [f64; 3] {
    let x = x.clamp(0.0, 1.0);
    let (x2, x3) = (x * x, x * x * x);
    [10.0 * x3 - 15.0 * x2 * x2 + 6.0 * x3 * x2, 30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2, 60.0 * x - 180.0 * x2 + 120.0 * x3]
}

impl Interpolator {
    /// Holding `q0` (driver order) for `limits.len()` joints, with a queue of
    /// [`DEFAULT_QUEUE_DEPTH`] (see [`with_queue_depth`](Self::with_queue_depth)).
    pub fn new(q0: &[f64], limits: &[JointLimits], tol: StartTolerances, stop_decel: f64) -> Interpolator {
        let n = q0.len();
        let mut hold = [0.0; MAX_DOF];
        hold[..n].copy_from_slice(q0);
        let mut lim = [JointLimits::UNBOUNDED; MAX_DOF];
        lim[..n].copy_from_slice(&limits[..n]);
        Interpolator {
            n,
            limits: lim,
            tol,
            hold,
            active: None,
            blend_from: None,
            queue: SlotQueue::EMPTY,
            depth: DEFAULT_QUEUE_DEPTH,
            timed: None,
            ramp: None,
            stop_decel,
            last: Setpoint {
                n,
                q: hold,
                qd: [0.0; MAX_DOF],
                qdd: [0.0; MAX_DOF],
                motion: Motion::Idle,
                trajectory_id: 0,
                s: 0.0,
            },
            pending_release: Released::default(),
            dropped: Dropped::default(),
        }
    }

    /// The same with room for `depth` queued moves behind the running one.
    pub fn with_queue_depth(mut self, depth: usize) -> Result<Interpolator, QueueDepthError> {
        if !(1..=MAX_QUEUE_DEPTH).contains(&depth) {
            return Err(QueueDepthError(depth));
        }
        self.depth = depth;
        Ok(self)
    }

    /// How many moves may wait behind the running one.
    pub fn queue_depth(&self) -> usize {
        self.depth
    }

    /// How many moves wait behind the running one now.
    pub fn queued(&self) -> usize {
        self.queue.len
    }

    /// The most trajectories held at once with this depth (running, blending from, timed,
    /// queued): the number of slots a caller needs.
    pub fn max_held(&self) -> usize {
        self.depth + 3
    }

    /// The trajectories dropped before their end since the last call (by [`stop`](Self::stop),
    /// or replaced by a blend in [`offer`](Self::offer)); each is listed once.
    pub fn take_dropped(&mut self) -> Dropped {
        core::mem::take(&mut self.dropped)
    }

    /// Holds `q` (driver order) from now on: where `activate` found the robot. Only while
    /// nothing runs; returns whether it was applied.
    pub fn hold_at(&mut self, q: &[f64]) -> bool {
        if self.busy() {
            return false;
        }
        let n = self.n.min(q.len());
        self.hold[..n].copy_from_slice(&q[..n]);
        self.last.q = self.hold;
        self.last.qd = [0.0; MAX_DOF];
        self.last.qdd = [0.0; MAX_DOF];
        true
    }

    /// The last set point.
    pub fn last(&self) -> &Setpoint {
        &self.last
    }

    /// Whether a controlled stop is under way.
    pub fn busy_stopping(&self) -> bool {
        self.ramp.is_some()
    }

    /// Whether a trajectory is running, blending or waiting.
    pub fn busy(&self) -> bool {
        self.active.is_some() || self.queue.len > 0 || self.timed.is_some() || self.ramp.is_some()
    }

    fn check_start(&self, p: &Prepared, q: &[f64; MAX_DOF]) -> Result<(), Rejection> {
        for k in 0..p.n {
            let j = p.map[k];
            let error = (p.q_start[k] - q[j]).abs();
            if error > self.tol.position {
                return Err(Rejection::StartMismatch { joint: j, error, tolerance: self.tol.position });
            }
        }
        Ok(())
    }

    /// Offers a prepared trajectory in `slot` at time `now` (s, executor clock); `start_s` is
    /// its `at time` start on the same clock. On success the slot belongs to the interpolator
    /// until it is released; `Ok(true)` means it started at once (otherwise it waits).
    pub fn offer(&mut self, slot: usize, slots: &[Prepared], now: f64, start_s: f64) -> Result<bool, Rejection> {
        let p = &slots[slot];
        if self.ramp.is_some() {
            return Err(Rejection::NotReady);
        }
        match p.start {
            StartPolicy::Now => {
                if self.active.is_some() || self.timed.is_some() {
                    return Err(Rejection::Busy);
                }
                self.check_start(p, &self.hold)?;
                self.active = Some(Run::new(slot, now));
                Ok(true)
            }
            StartPolicy::AtTime { .. } => {
                if self.timed.is_some() || self.queue.len > 0 {
                    let waiting = self.queue.len + self.timed.is_some() as usize;
                    return Err(Rejection::QueueFull { waiting, depth: self.depth });
                }
                if start_s < now {
                    return Err(Rejection::StartTimePassed);
                }
                if self.active.is_none() {
                    self.check_start(p, &self.hold)?;
                }
                self.timed = Some((slot, start_s));
                Ok(false)
            }
            StartPolicy::Queued => match self.active {
                None => {
                    self.check_start(p, &self.hold)?;
                    self.active = Some(Run::new(slot, now));
                    Ok(true)
                }
                Some(run) => {
                    if self.queue.len >= self.depth || self.timed.is_some() {
                        let waiting = self.queue.len + self.timed.is_some() as usize;
                        return Err(Rejection::QueueFull { waiting, depth: self.depth });
                    }
                    // Where everything accepted so far leaves the robot: the hold, moved by
                    // the running trajectory and then by each queued one in turn; the
                    // velocity is the last one's (joints it does not move are at rest).
                    let mut end = [0.0; MAX_DOF];
                    let mut vend = [0.0; MAX_DOF];
                    end[..self.n].copy_from_slice(&self.hold[..self.n]);
                    for s in core::iter::once(run.slot).chain(self.queue.iter()) {
                        let prev = &slots[s];
                        vend = [0.0; MAX_DOF];
                        for k in 0..prev.n {
                            end[prev.map[k]] = prev.q_end[k];
                            vend[prev.map[k]] = prev.qd_end[k];
                        }
                    }
                    self.check_start(p, &end)?;
                    for k in 0..p.n {
                        let j = p.map[k];
                        let error = (p.qd_start[k] - vend[j]).abs();
                        if error > self.tol.velocity {
                            return Err(Rejection::VelocityMismatch { joint: j, error });
                        }
                    }
                    self.queue.push_back(slot);
                    Ok(false)
                }
            },
            StartPolicy::Blend { blend_s } => {
                if let Some((_, t_s, b)) = self.blend_from {
                    return Err(Rejection::Blending { remaining_s: (t_s + b - now).max(0.0) });
                }
                self.check_blend(slot, slots, now, blend_s)?;
                let new = Run::new(slot, now);
                match self.active {
                    Some(old) => {
                        // Blended out: it will not run to its end.
                        self.dropped.push(old.slot, true);
                        self.blend_from = Some((old, now, blend_s));
                    }
                    None => {
                        // From rest: blend from the held position (a constant "trajectory").
                        self.blend_from = Some((Run::new(usize::MAX, now), now, blend_s));
                    }
                }
                while let Some(q) = self.queue.pop_front() {
                    self.dropped.push(q, false);
                    self.release_later(q);
                }
                self.active = Some(new);
                Ok(true)
            }
        }
    }

    /// Whether blending from what runs now into `slots[slot]` over `b` seconds keeps every
    /// joint's blended command within its speed and acceleration limits (module docs, *Blend
    /// check*). No allocation; at most about [`BLEND_EVALS`] evaluations of the two
    /// trajectories.
    fn check_blend(&self, slot: usize, slots: &[Prepared], now: f64, b: f64) -> Result<(), Rejection> {
        let n = self.n;
        let mut bc = BlendCheck {
            hold: self.hold,
            old: self.active.unwrap_or(Run::new(usize::MAX, now)),
            new: Run::new(slot, now),
            now,
            b,
            n,
            bo: [[0.0; 3]; MAX_DOF],
            bn: [[0.0; 3]; MAX_DOF],
            vmax: [f64::INFINITY; MAX_DOF],
            amax: [f64::INFINITY; MAX_DOF],
            evals: 0,
        };
        for j in 0..n {
            bc.vmax[j] = self.limits[j].velocity * (1.0 + 1e-9);
            bc.amax[j] = self.limits[j].acceleration * (1.0 + 1e-9);
        }
        // Breakpoints in (0, B): where a trajectory ends (q̇ may jump) or a trapezoid changes
        // phase (q̈ jumps); between them q̇ is continuous and q̈ Lipschitz (with finite bounds).
        let mut cuts = [0.0f64; 8];
        let mut nc = 0;
        for (run, is_new) in [(bc.old, false), (bc.new, true)] {
            if run.slot == usize::MAX {
                continue;
            }
            let p = &slots[run.slot];
            let dst = if is_new { &mut bc.bn } else { &mut bc.bo };
            for k in 0..p.n {
                dst[p.map[k]] = p.bounds[k];
            }
            let tt = p.timing.duration_s;
            let f = match p.timing.profile {
                shared::spline::TimeProfile::Trapezoid { blend_fraction } => blend_fraction,
                _ => 0.0,
            };
            for at in [f * tt, (1.0 - f) * tt, tt] {
                let u = run.t0 + at - now;
                if u > 0.0 && u < b && nc < cuts.len() {
                    cuts[nc] = u;
                    nc += 1;
                }
            }
        }
        cuts[..nc].sort_unstable_by(f64::total_cmp);
        // Uniform pieces between the breakpoints, each refined where its bound fails.
        let mut left = bc.state(slots, 0.0, 1.0);
        let mut u0 = 0.0;
        for k in 0..=nc {
            let u1 = if k < nc { cuts[k] } else { b };
            if u1 <= u0 {
                continue;
            }
            let pieces = ((BLEND_PIECES as f64 * (u1 - u0) / b).ceil() as usize).max(1);
            for i in 0..pieces {
                let ua = u0 + (u1 - u0) * i as f64 / pieces as f64;
                let ub = if i + 1 == pieces { u1 } else { u0 + (u1 - u0) * (i + 1) as f64 / pieces as f64 };
                let right = bc.state(slots, ub, if i + 1 == pieces && k < nc { -1.0 } else { 0.0 });
                bc.piece(slots, ua, ub, &left, &right, 0)?;
                left = right;
            }
            // The right-hand limit at the breakpoint starts the next stretch.
            if k < nc {
                left = bc.state(slots, u1, 1.0);
            }
            u0 = u1;
        }
        Ok(())
    }

    fn release_later(&mut self, slot: usize) {
        if slot != usize::MAX {
            self.pending_release.push(slot);
        }
    }

    /// Evaluates a run at time `t` into `sp` (driver order; joints it does not move hold).
    fn eval_run(hold: &[f64; MAX_DOF], run: &mut Run, slots: &[Prepared], t: f64, sp: &mut Setpoint) {
        sp.q = *hold;
        sp.qd = [0.0; MAX_DOF];
        sp.qdd = [0.0; MAX_DOF];
        if run.slot == usize::MAX {
            return;
        }
        let p = &slots[run.slot];
        let n = p.n;
        let tt = p.timing.duration_s;
        let tau = (t - run.t0).clamp(0.0, tt);
        let ds = p.timing.eval(tau);
        let mut buf = [0.0; 3 * MAX_DOF];
        p.spline.evaluate(ds[0], 2, &mut buf[..3 * n], &mut run.cursor);
        apply_chain_rule(&ds, n, 2, &mut buf[..3 * n]);
        let moving = t - run.t0 < tt;
        for k in 0..n {
            let j = p.map[k];
            sp.q[j] = buf[k];
            if moving {
                sp.qd[j] = buf[n + k];
                sp.qdd[j] = buf[2 * n + k];
            }
        }
        sp.s = ds[0];
        sp.trajectory_id = p.id;
    }

    fn set_hold_to_end(&mut self, p: &Prepared) {
        for k in 0..p.n {
            self.hold[p.map[k]] = p.q_end[k];
        }
    }

    /// The set point at `now`, and what changed.
    pub fn sample(&mut self, now: f64, slots: &[Prepared]) -> (Setpoint, Transitions) {
        let mut tr = Transitions { released: core::mem::take(&mut self.pending_release), ..Transitions::default() };
        let n = self.n;
        let mut sp =
            Setpoint { n, q: self.hold, qd: [0.0; MAX_DOF], qdd: [0.0; MAX_DOF], motion: Motion::Idle, trajectory_id: 0, s: 0.0 };

        if let Some(r) = self.ramp {
            let t = now - r.t0;
            let mut done = true;
            for j in 0..n {
                let (v0, a) = (r.v0[j], r.a[j]);
                let sgn = v0.signum();
                let tj = if a > 0.0 { v0.abs() / a } else { 0.0 };
                if t >= tj {
                    sp.q[j] = r.q0[j] + 0.5 * v0 * tj;
                } else {
                    done = false;
                    sp.q[j] = r.q0[j] + v0 * t - 0.5 * sgn * a * t * t;
                    sp.qd[j] = v0 - sgn * a * t;
                    sp.qdd[j] = -sgn * a;
                }
            }
            if done {
                self.hold = sp.q;
                self.ramp = None;
            } else {
                sp.motion = Motion::Stopping;
            }
            self.keep_finite(&mut sp, &mut tr);
            self.last = sp;
            return (sp, tr);
        }

        // A timed start whose time has come.
        if let Some((slot, t_start)) = self.timed
            && now >= t_start
        {
            self.timed = None;
            if self.active.is_some() {
                tr.rejected = Some((slots[slot].id, Rejection::Busy));
                tr.released.push(slot);
            } else if let Err(e) = self.check_start(&slots[slot], &self.hold) {
                tr.rejected = Some((slots[slot].id, e));
                tr.released.push(slot);
            } else {
                self.active = Some(Run::new(slot, t_start));
                tr.started = Some(slots[slot].id);
                tr.started_slot = Some(slot);
            }
        }

        if let Some((slot, t0)) = self.active.as_ref().map(|r| (r.slot, r.t0)) {
            let p = &slots[slot];
            if now - t0 >= p.timing.duration_s && self.blend_from.is_none() {
                tr.finished = Some(p.id);
                self.set_hold_to_end(&slots[slot]);
                tr.released.push(slot);
                self.active = None;
                if let Some(q) = self.queue.pop_front() {
                    let next = Run::new(q, t0 + slots[slot].timing.duration_s);
                    tr.started = Some(slots[q].id);
                    tr.started_slot = Some(q);
                    self.active = Some(next);
                }
            }
        }

        // The hold may have moved to a trajectory's end above. Runs are evaluated in place
        // (each carries its span's coefficients; copying it would cost more than the sample).
        sp.q = self.hold;
        let hold = self.hold;
        if let Some(run) = self.active.as_mut() {
            Self::eval_run(&hold, run, slots, now, &mut sp);
            sp.motion = Motion::Following;
            let mut blend_over = None;
            if let Some((old, t_s, b)) = self.blend_from.as_mut() {
                let (t_s, b) = (*t_s, *b);
                let x = (now - t_s) / b;
                if x >= 1.0 {
                    blend_over = Some(old.slot);
                } else {
                    let mut o = sp;
                    Self::eval_run(&hold, old, slots, now, &mut o);
                    let [beta, b1, b2] = smoothstep(x);
                    let (b1, b2) = (b1 / b, b2 / (b * b));
                    for j in 0..n {
                        let (qn, vn, an) = (sp.q[j], sp.qd[j], sp.qdd[j]);
                        let (qo, vo, ao) = (o.q[j], o.qd[j], o.qdd[j]);
                        sp.q[j] = (1.0 - beta) * qo + beta * qn;
                        sp.qd[j] = (1.0 - beta) * vo + beta * vn + b1 * (qn - qo);
                        sp.qdd[j] = (1.0 - beta) * ao + beta * an + 2.0 * b1 * (vn - vo) + b2 * (qn - qo);
                    }
                    sp.motion = Motion::Blending;
                }
            }
            if let Some(old_slot) = blend_over {
                if old_slot != usize::MAX {
                    tr.released.push(old_slot);
                }
                self.blend_from = None;
            }
        }
        self.keep_finite(&mut sp, &mut tr);
        self.last = sp;
        (sp, tr)
    }

    /// A non-finite set point never leaves: it is replaced by the last one (finite by
    /// induction: every `last` passed this check), and the joint is reported.
    fn keep_finite(&self, sp: &mut Setpoint, tr: &mut Transitions) {
        let bad = (0..self.n).find(|&j| !(sp.q[j].is_finite() && sp.qd[j].is_finite() && sp.qdd[j].is_finite()));
        if let Some(j) = bad {
            tr.non_finite = Some(j);
            sp.q = self.last.q;
            sp.qd = self.last.qd;
            sp.qdd = self.last.qdd;
        }
    }

    /// Starts a controlled stop from the last set point; gives back every slot and lists the
    /// running, queued and timed trajectories in [`take_dropped`](Self::take_dropped). Each
    /// joint decelerates at `stop_decel`, or harder if that is needed to stay inside its limits.
    pub fn stop(&mut self, now: f64) {
        let n = self.n;
        let cur = self.last;
        let mut a = [0.0; MAX_DOF];
        for j in 0..n {
            let v = cur.qd[j];
            let l = &self.limits[j];
            let room = if v > 0.0 { l.upper - cur.q[j] } else { cur.q[j] - l.lower };
            let need = if room > 1e-9 { v * v / (2.0 * room) } else { f64::INFINITY };
            a[j] = self.stop_decel.max(need).min(1e9);
        }
        if let Some(r) = self.active.take() {
            self.dropped.push(r.slot, true);
            self.release_later(r.slot);
        }
        if let Some((r, _, _)) = self.blend_from.take() {
            // Already listed when the blend replaced it.
            self.release_later(r.slot);
        }
        self.cancel_pending();
        self.ramp = Some(Ramp { q0: cur.q, v0: cur.qd, a, t0: now });
    }

    /// Drops what waits (the queue and a timed start) and lets what runs finish: listed in
    /// [`take_dropped`](Self::take_dropped) as not started. For a lease that ended under the
    /// `finish` policy.
    pub fn cancel_pending(&mut self) {
        while let Some(q) = self.queue.pop_front() {
            self.dropped.push(q, false);
            self.release_later(q);
        }
        if let Some((s, _)) = self.timed.take() {
            self.dropped.push(s, false);
            self.release_later(s);
        }
    }
}
