//! The ingest thread: owns the executor's iceoryx2 subscribers, checks everything that
//! arrives, and hands the loop only what is safe to use.
//!
//! A trajectory is validated (`Trajectory::validate`: counts, knots, finite values, timing,
//! start policy, the process parameters it carries), mapped onto the driver's joints by name,
//! checked against the joint position, speed and acceleration limits
//! (`ControlTable::check_within`'s decisions, the bounds the planner times with), and copied into a preallocated [`Prepared`]
//! buffer — all off the real-time thread. A rejection is published at once as an event with
//! its reason; the loop never sees it. Parameters are validated the same way. Every half
//! second it also looks for dead planner nodes and removes what they left behind.
//!
//! **One pass over the control points** ([`Checker::prepare`]). The message sits in shared
//! memory written by the planner's core; a near-capacity one (21 joints × 400 points, 67 KB)
//! does not fit the level-1 cache. The checks therefore read the control points once: the
//! header and knots are validated first (`validate_head`, `validate_tail`), then each row is
//! copied into the buffer and, while it is in level 1, screened for finiteness, position hull
//! and per-span speed hull (`ControlTable::load_screened`); only joints the screen cannot
//! clear get the exact per-span test; accelerations are checked as `check_within` checks them. [`Checker::prepare_separate`] is the same checks as
//! separate passes (validate, load, check limits); the tests require both to return the same
//! outcome for every message, and the latency suite measures both.
//!
//! **Wake-up.** Between polls the thread waits on the `ingest-wake` event
//! (`shared::ipc::event::INGEST_WAKE`), which the planner notifies after each trajectory or
//! parameters it sends, so a message is taken when it arrives rather than at the next poll;
//! the poll period (`--ingest-poll-us`) stays the longest wait (a sender that does not notify,
//! a buffer coming back from the loop, the stop flag). 0 busy-polls (latency measurements).
//!
//! Flow: a trajectory is taken from iceoryx2 only when a buffer is free (four more buffers
//! than the queue is deep; the loop hands each back as soon as it has taken the move, accepted
//! or not), so a burst of moves waits in the service's buffer instead of being refused;
//! whether the queue has room is the interpolator's decision, named in its rejection.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;
use hdrhistogram::Histogram;
use iceoryx2::config::Config;
use iceoryx2::prelude::FileDescriptorBased;
use shared::ipc::{self, service};
use shared::kinematics::JointLimits;
use shared::math::MAX_DOF;
use shared::msg::{
    ExecutorEvent, Header, Heartbeat, LimitKind, LimitViolation, ProcessParams, StartPolicy, Trajectory, TrajectoryError,
    event_code, event_kind,
};
use shared::spline::{Quantity, RowScreen, ScreenLimits};

use crate::controller::Inbound;
use crate::interpolator::{PrepareError, Prepared};

/// What the ingest thread needs.
pub struct IngestSetup {
    /// iceoryx2 settings.
    pub ipc: Config,
    /// Service namespace (the cell name).
    pub namespace: String,
    /// Driver joint names, in order.
    pub joints: Vec<String>,
    /// Their limits.
    pub limits: Vec<JointLimits>,
    /// Buffers to prepare trajectories into.
    // Boxes: buffers travel between threads by pointer, never copied.
    #[allow(clippy::vec_box)]
    pub buffers: Vec<Box<Prepared>>,
    /// Longest wait between polls (µs) when no wake-up comes; 0 busy-polls (for latency
    /// measurements).
    pub poll_us: u64,
    /// Loop time per wall time (sim.speedup; 1 for real time), for `at time` starts.
    pub speedup: f64,
    /// Trajectory durations accepted (`[limits]`).
    pub durations: DurationBounds,
}

/// What the ingest thread saw, for the daemon's report and the latency suite.
#[derive(Debug, Clone)]
pub struct IngestReport {
    /// Per accepted trajectory with a stamp: its header stamp (the sender's clock when it
    /// began filling the message) to the moment it was handed to the loop (ns,
    /// CLOCK_MONOTONIC; a stamp of 0 is not measured).
    pub delivery: Histogram<u64>,
    /// Waits that ended with a wake-up notification.
    pub woken: u64,
    /// Waits that ran to the poll period.
    pub polled: u64,
}

/// Why ingest refused a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// The message is malformed.
    Invalid(TrajectoryError),
    /// Trajectory joint `index` is not a joint of the driver (or names a driver joint twice).
    UnknownJoint {
        /// Trajectory joint index.
        index: usize,
    },
    /// A validated message that the spline table refused (not expected after validation).
    Unloadable,
    /// A joint limit would be broken (`joint` in the message's order).
    Limit(LimitViolation),
    /// `duration_s` is outside the configured bounds (`[limits] min_duration_s`,
    /// `max_duration_s`); `bound_s` is the bound it breaks.
    Duration {
        /// The message's duration (s).
        duration_s: f64,
        /// The bound it breaks (s): the minimum if `duration_s` is below it, else the maximum.
        bound_s: f64,
    },
}

/// The trajectory durations ingest accepts (`[limits] min_duration_s`, `max_duration_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DurationBounds {
    /// Shortest accepted (s).
    pub min_s: f64,
    /// Longest accepted (s).
    pub max_s: f64,
}

impl Default for DurationBounds {
    /// 1 ms (a cycle at 1 kHz) to 1 h.
    fn default() -> Self {
        DurationBounds { min_s: 1e-3, max_s: 3600.0 }
    }
}

impl DurationBounds {
    /// Whether `duration_s` (finite and positive after validation) is within the bounds.
    pub fn check(&self, duration_s: f64) -> Result<(), Rejection> {
        if duration_s < self.min_s {
            Err(Rejection::Duration { duration_s, bound_s: self.min_s })
        } else if duration_s > self.max_s || !duration_s.is_finite() {
            Err(Rejection::Duration { duration_s, bound_s: self.max_s })
        } else {
            Ok(())
        }
    }
}

impl Rejection {
    /// The rejection event's `(code, joint, value, limit)`.
    pub fn event(&self) -> (u32, u32, f64, f64) {
        match *self {
            Rejection::Invalid(_) | Rejection::Unloadable => (event_code::INVALID, u32::MAX, 0.0, 0.0),
            Rejection::UnknownJoint { index } => (event_code::UNKNOWN_JOINT, index as u32, 0.0, 0.0),
            Rejection::Limit(v) => (v.event_code(), v.joint as u32, v.value, v.limit),
            Rejection::Duration { duration_s, bound_s } => (event_code::DURATION, u32::MAX, duration_s, bound_s),
        }
    }

    /// The reason in words, naming the joint (`msg` is the rejected message, `joints` the
    /// driver's).
    pub fn describe(&self, msg: &Trajectory, joints: &[String]) -> String {
        match self {
            Rejection::Invalid(e) => e.to_string(),
            Rejection::UnknownJoint { index } => {
                format!("joint '{}' is not one of {} (or is named twice)", msg.joint_name(*index), joints.join(", "))
            }
            Rejection::Unloadable => "the spline table refused the validated message".into(),
            Rejection::Limit(v) => format!("joint '{}': {v}", msg.joint_name(v.joint)),
            Rejection::Duration { duration_s, bound_s } if duration_s < bound_s => {
                format!("duration_s = {duration_s:e} is below the shortest accepted, {bound_s} s ([limits] min_duration_s)")
            }
            Rejection::Duration { duration_s, bound_s } => {
                format!("duration_s = {duration_s:e} is above the longest accepted, {bound_s} s ([limits] max_duration_s)")
            }
        }
    }
}

/// The driver's joints and limits, and the checks of a trajectory against them.
#[derive(Debug, Clone)]
pub struct Checker {
    joints: Vec<String>,
    limits: Vec<JointLimits>,
    durations: DurationBounds,
}

/// Rounding slack of the limit checks, as `Prepared::check_limits` (1e-12 rad, 1e-9 relative).
const POSITION_SLACK: f64 = 1e-12;
const SPEED_SLACK: f64 = 1e-9;
/// Relative slack on acceleration limits (as `Prepared::check_limits`).
const ACCELERATION_SLACK: f64 = 1e-9;

impl Checker {
    /// The checks for a driver with these joints (names unique) and limits (same order).
    pub fn new(joints: Vec<String>, limits: Vec<JointLimits>) -> Result<Checker, String> {
        if joints.len() != limits.len() {
            return Err(format!("{} joint names but {} joint limits", joints.len(), limits.len()));
        }
        if joints.len() > MAX_DOF {
            return Err(format!("{} joints, at most {MAX_DOF}", joints.len()));
        }
        Ok(Checker { joints, limits, durations: DurationBounds::default() })
    }

    /// The same with these duration bounds (default [`DurationBounds::default`]).
    pub fn with_durations(mut self, durations: DurationBounds) -> Checker {
        self.durations = durations;
        self
    }

    /// The duration bounds in force.
    pub fn durations(&self) -> DurationBounds {
        self.durations
    }

    /// Checks `msg` and prepares it into `buf`, reading the control points once (module
    /// docs). The outcome is exactly that of [`Checker::prepare_separate`].
    pub fn prepare(&self, msg: &Trajectory, buf: &mut Prepared) -> Result<(), Rejection> {
        // The first row starts on its way from the sender's core while the header is checked.
        let nc0 = (msg.n_ctrl as usize).min(shared::msg::MAX_CTRL);
        crate::rt::prefetch(&msg.ctrl[0][..nc0]);
        crate::rt::prefetch(&msg.ctrl[1][..nc0]);
        msg.validate_head().map_err(Rejection::Invalid)?;
        if let Err(tail) = msg.validate_tail() {
            // Invalid anyway: report what `validate` reports (a non-finite control point
            // comes before the tail's checks there).
            return Err(Rejection::Invalid(msg.validate().err().unwrap_or(tail)));
        }
        // After everything `validate` checks (the separate path's order), before any work.
        if let Err(e) = self.durations.check(msg.duration_s) {
            // A non-finite control point is reported first, as `validate` reports it.
            return Err(msg.validate().err().map_or(e, Rejection::Invalid));
        }
        let n = msg.n_joints as usize;
        let (p, nc) = (msg.degree as usize, msg.n_ctrl as usize);
        // Joints by name; the limits in the message's order (with the checks' slack). An
        // unknown joint is reported after finiteness, as the separate path does.
        let mut ordered = [JointLimits::UNBOUNDED; MAX_DOF];
        let (mut lo, mut hi, mut v) = ([f64::NEG_INFINITY; MAX_DOF], [f64::INFINITY; MAX_DOF], [f64::INFINITY; MAX_DOF]);
        let mut a = [f64::INFINITY; MAX_DOF];
        let mut unknown = None;
        for k in 0..n {
            let name = msg.joint_name(k);
            match self.joints.iter().position(|d| d == name) {
                Some(d) if !buf.map[..k].contains(&d) => {
                    buf.map[k] = d;
                    let l = self.limits[d];
                    ordered[k] = l;
                    (lo[k], hi[k], v[k]) = (l.lower - POSITION_SLACK, l.upper + POSITION_SLACK, l.velocity * (1.0 + SPEED_SLACK));
                    a[k] = l.acceleration * (1.0 + ACCELERATION_SLACK);
                }
                _ => {
                    buf.map[k] = usize::MAX;
                    unknown = unknown.or(Some(k));
                }
            }
        }
        let timing = msg.timing();
        let limits =
            ScreenLimits { profile: timing.profile, duration_s: timing.duration_s, lower: &lo, upper: &hi, vmax: &v, amax: &a };
        let mut screen = [RowScreen::default(); MAX_DOF];
        // Each row is fetched from the sender's core while the one before is screened.
        let row = |j: usize| {
            if j + 2 < n {
                crate::rt::prefetch(&msg.ctrl[j + 2][..nc]);
            }
            &msg.ctrl[j][..nc]
        };
        buf.spline
            .load_screened(p, &msg.knots[..nc + p + 1], nc, n, row, &limits, &mut screen)
            .map_err(|_| Rejection::Unloadable)?;
        if let Some((joint, point)) = screen[..n].iter().enumerate().find_map(|(j, s)| s.non_finite.map(|i| (j, i))) {
            return Err(Rejection::Invalid(TrajectoryError::NonFiniteControl { joint, point }));
        }
        if let Some(index) = unknown {
            return Err(Rejection::UnknownJoint { index });
        }
        buf.id = msg.header.trajectory_id;
        buf.owner = msg.header.owner;
        buf.n = n;
        buf.timing = timing;
        buf.start = msg.start();
        buf.params = msg.params().copied();
        buf.compute_endpoints();
        buf.spline
            .check_screened(&screen, &limits)
            .map_err(|(j, quantity, value, _)| Rejection::Limit(violation(&ordered[j], j, quantity, value)))
    }

    /// The same checks as separate passes over the message: `Trajectory::validate`,
    /// `Prepared::load` (names, copy), `Prepared::check_limits`. The reference for
    /// [`Checker::prepare`] (tests, latency suite).
    pub fn prepare_separate(&self, msg: &Trajectory, buf: &mut Prepared) -> Result<(), Rejection> {
        msg.validate().map_err(Rejection::Invalid)?;
        self.durations.check(msg.duration_s)?;
        buf.load(msg, &self.joints).map_err(|e| match e {
            PrepareError::UnknownJoint { index } => Rejection::UnknownJoint { index },
            PrepareError::Spline => Rejection::Unloadable,
        })?;
        let mut ordered = [JointLimits::UNBOUNDED; MAX_DOF];
        for (k, o) in ordered.iter_mut().enumerate().take(buf.n) {
            *o = self.limits[buf.map[k]];
        }
        buf.check_limits(&ordered[..buf.n]).map_err(Rejection::Limit)
    }
}

/// A violation reported as `Prepared::check_limits` reports it.
fn violation(l: &JointLimits, joint: usize, quantity: Quantity, value: f64) -> LimitViolation {
    match quantity {
        Quantity::Speed => LimitViolation { joint, kind: LimitKind::Velocity, value, limit: l.velocity },
        Quantity::Acceleration => LimitViolation { joint, kind: LimitKind::Acceleration, value, limit: l.acceleration },
        Quantity::Position => {
            let limit = if value < l.lower { l.lower } else { l.upper };
            LimitViolation { joint, kind: LimitKind::Position, value, limit }
        }
    }
}

/// Publishes one rejection event.
fn reject(p: &ipc::Pub<ExecutorEvent>, id: u64, code: u32, joint: u32, value: f64, limit: f64) {
    let mut h = Header::new(0, crate::rt::now_ns());
    h.trajectory_id = id;
    let ev = ExecutorEvent { header: h, kind: event_kind::REJECTED, code, joint, reserved: 0, value, limit };
    let _ = p.send_copy(ev);
}

/// Runs until `stop` is set. `t0_ns` is the loop's time origin (for `at time` starts).
pub fn run(
    s: IngestSetup,
    inbox: Arc<ArrayQueue<Inbound>>,
    returns: Arc<ArrayQueue<Box<Prepared>>>,
    stop: Arc<AtomicBool>,
    t0_ns: Arc<AtomicU64>,
    ready: Arc<AtomicU64>,
) -> Result<IngestReport, String> {
    let node = ipc::node(&s.ipc, "executor-ingest").map_err(|e| e.to_string())?;
    let ns = &s.namespace;
    let traj = ipc::open::<Trajectory>(&node, ns, service::TRAJECTORY).map_err(|e| e.to_string())?;
    let params = ipc::open::<ProcessParams>(&node, ns, service::PARAMS).map_err(|e| e.to_string())?;
    let beats = ipc::open::<Heartbeat>(&node, ns, service::HEARTBEAT).map_err(|e| e.to_string())?;
    let events = ipc::open::<ExecutorEvent>(&node, ns, service::EVENTS).map_err(|e| e.to_string())?;
    let wake = ipc::open_event(&node, ns, ipc::event::INGEST_WAKE).map_err(|e| e.to_string())?;
    let traj_sub = traj.subscriber_builder().create().map_err(|e| format!("trajectory subscriber: {e:?}"))?;
    let params_sub = params.subscriber_builder().create().map_err(|e| format!("params subscriber: {e:?}"))?;
    let beat_sub = beats.subscriber_builder().create().map_err(|e| format!("heartbeat subscriber: {e:?}"))?;
    let ev_pub = events.publisher_builder().create().map_err(|e| format!("events publisher: {e:?}"))?;
    let listener = wake.listener_builder().create().map_err(|e| format!("ingest wake-up listener: {e:?}"))?;
    let checker = Checker::new(s.joints.clone(), s.limits.clone())?.with_durations(s.durations);
    ready.fetch_add(1, Ordering::Release);
    let speedup = s.speedup;
    let poll_ns = s.poll_us.saturating_mul(1000);
    let mut free = s.buffers;
    let mut report = IngestReport {
        delivery: Histogram::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| e.to_string())?,
        woken: 0,
        polled: 0,
    };
    let mut last_scan = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed) {
        while let Some(b) = returns.pop() {
            free.push(b);
        }
        let mut worked = false;
        // Heartbeats first: a client's first beat, sent before its first move, reaches the
        // loop ahead of it whenever both arrived by this pass (it still should wait for
        // LEASE_GRANTED before sending: a move that overtakes its beat is refused).
        while let Ok(Some(sample)) = beat_sub.receive() {
            worked = true;
            let b: &Heartbeat = sample.payload();
            if b.validate().is_ok() {
                let _ = inbox.push(Inbound::Heartbeat { owner: b.header.owner, pid: b.pid, release: b.releases() });
            }
        }
        // Only with a buffer to prepare into: otherwise the move waits in iceoryx2's buffer
        // until the loop hands one back (within a cycle or two).
        while let Some(mut buf) = free.pop() {
            let Ok(Some(sample)) = traj_sub.receive() else {
                free.push(buf);
                break;
            };
            worked = true;
            let msg: &Trajectory = sample.payload();
            let id = msg.header.trajectory_id;
            if let Err(r) = checker.prepare(msg, &mut buf) {
                let (code, joint, value, limit) = r.event();
                reject(&ev_pub, id, code, joint, value, limit);
                tracing::warn!("executor: trajectory {id} rejected: {}", r.describe(msg, &s.joints));
                free.push(buf);
                continue;
            }
            let start_s = match buf.start {
                StartPolicy::AtTime { time_ns } => (time_ns as f64 - t0_ns.load(Ordering::Relaxed) as f64) * 1e-9 * speedup,
                _ => 0.0,
            };
            let stamp = msg.header.stamp_ns;
            match inbox.push(Inbound::Trajectory(buf, start_s)) {
                // A stamp of 0 is a sender that does not stamp: not measured.
                Ok(()) if stamp != 0 => {
                    let _ = report.delivery.record(crate::rt::now_ns().saturating_sub(stamp).max(1));
                }
                Ok(()) => {}
                Err(Inbound::Trajectory(b, _)) => {
                    reject(&ev_pub, id, event_code::QUEUE_FULL, u32::MAX, 0.0, 0.0);
                    free.push(b);
                }
                Err(_) => {}
            }
        }
        while let Ok(Some(sample)) = params_sub.receive() {
            worked = true;
            let p: &ProcessParams = sample.payload();
            match p.validate() {
                Ok(()) => {
                    let _ = inbox.push(Inbound::Params(*p));
                }
                Err(e) => {
                    let mut h = Header::new(0, crate::rt::now_ns());
                    h.trial_id = p.header.trial_id;
                    let _ = ev_pub.send_copy(ExecutorEvent {
                        header: h,
                        kind: event_kind::REJECTED,
                        code: event_code::INVALID,
                        joint: u32::MAX,
                        reserved: 0,
                        value: 0.0,
                        limit: 0.0,
                    });
                    tracing::warn!("executor: process parameters of trial {} rejected: {e}", p.header.trial_id);
                }
            }
        }

        if last_scan.elapsed().as_millis() >= 500 {
            last_scan = std::time::Instant::now();
            let (_, cleaned) = ipc::scan_nodes(&s.ipc, "planner");
            if cleaned > 0 {
                tracing::info!("executor: removed what {cleaned} dead node(s) left behind");
            }
        }
        if !worked {
            if s.poll_us == 0 {
                core::hint::spin_loop();
            } else {
                // Until the planner's notification or the poll period (`rt::wait_readable`:
                // the listener's own timed wait rounds up to jiffies); then consume it.
                if crate::rt::wait_readable(listener.file_descriptor(), poll_ns) {
                    let _ = listener.try_wait(|_| {});
                    report.woken += 1;
                } else {
                    report.polled += 1;
                }
            }
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use shared::spline::{BSpline, TimeProfile, TimeScaling};

    const DRIVER_JOINTS: usize = MAX_DOF;

    fn checker() -> Checker {
        let names = (0..DRIVER_JOINTS).map(|j| format!("joint{j}")).collect();
        let limits = (0..DRIVER_JOINTS)
            .map(|j| JointLimits {
                lower: -1.0 - 0.1 * j as f64,
                upper: 1.2 + 0.05 * j as f64,
                velocity: 1.0 + 0.2 * j as f64,
                acceleration: 5.0 + j as f64,
                effort: f64::INFINITY,
            })
            .collect();
        Checker::new(names, limits).unwrap()
    }

    /// A random valid trajectory over a random subset of the driver's joints (any order),
    /// timed so that its speed bound lands near the joints' limits (either side) and its
    /// positions near their position limits (either side).
    fn random_message(rng: &mut Xoshiro256PlusPlus, c: &Checker, msg: &mut Trajectory) {
        let n = rng.random_range(1..=MAX_DOF.min(DRIVER_JOINTS));
        let p = rng.random_range(1..=4usize);
        let nc = if rng.random_bool(0.1) { rng.random_range(300..=shared::msg::MAX_CTRL) } else { rng.random_range(p + 1..=40) };
        // Knots: uniform, or random interior ones with repeats up to p + 1 (empty spans).
        let mut knots = BSpline::uniform_knots(p, nc);
        if rng.random_bool(0.4) {
            let inner = nc - p - 1;
            let mut u: Vec<f64> = (0..inner).map(|_| rng.random_range(0.0..1.0)).collect();
            u.sort_by(f64::total_cmp);
            let mut k = 0;
            while k + 1 < u.len() {
                if rng.random_bool(0.1) {
                    let m = rng.random_range(1..=p).min(u.len() - k - 1);
                    for r in 1..=m {
                        u[k + r] = u[k];
                    }
                    k += m;
                }
                k += 1;
            }
            knots[p + 1..p + 1 + inner].copy_from_slice(&u);
        }
        // Joints: a random subset of the driver's, shuffled.
        let mut pick: Vec<usize> = (0..DRIVER_JOINTS).collect();
        for i in (1..pick.len()).rev() {
            pick.swap(i, rng.random_range(0..=i));
        }
        let names: Vec<String> = pick[..n].iter().map(|&d| c.joints[d].clone()).collect();
        let mut ctrl = vec![0.0; n * nc];
        for j in 0..n {
            let l = c.limits[pick[j]];
            let amp = (l.upper - l.lower) * 0.5 * rng.random_range(0.3..1.08);
            let mid = 0.5 * (l.upper + l.lower);
            let f = rng.random_range(0.05..0.8);
            let ph = rng.random_range(0.0..6.3);
            for i in 0..nc {
                ctrl[i * n + j] = mid + amp * ((i as f64 * f + ph).sin() + rng.random_range(-0.05..0.05));
            }
        }
        let sp = BSpline::new(p, n, knots, ctrl).unwrap();
        let profile = match rng.random_range(0..3) {
            0 => TimeProfile::Linear,
            1 => TimeProfile::Quintic,
            _ => TimeProfile::Trapezoid { blend_fraction: rng.random_range(0.05..0.5) },
        };
        let bounds = shared::spline::speed_bounds(&sp, profile);
        let t = (0..n).map(|j| bounds[j] / c.limits[pick[j]].velocity).fold(1e-3, f64::max);
        let timing = TimeScaling::new(profile, t * rng.random_range(0.98..1.1)).unwrap();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let start = match rng.random_range(0..4) {
            0 => StartPolicy::Now,
            1 => StartPolicy::AtTime { time_ns: rng.random_range(0..1u64 << 50) },
            2 => StartPolicy::Queued,
            _ => StartPolicy::Blend { blend_s: rng.random_range(0.01..1.0) },
        };
        msg.fill(&sp, &refs, timing, start).unwrap();
        if rng.random_bool(0.3) {
            let mut pp = ProcessParams::default();
            pp.header.trial_id = rng.random_range(1..1000);
            msg.attach_params(Some(&pp));
        }
        msg.header.trajectory_id = rng.random_range(1..u64::MAX);
    }

    /// Plants one fault of a random kind (or none).
    fn plant(rng: &mut Xoshiro256PlusPlus, msg: &mut Trajectory) -> &'static str {
        let (n, nc, p) = (msg.n_joints as usize, msg.n_ctrl as usize, msg.degree as usize);
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..3)];
        match rng.random_range(0..22) {
            0..=2 => {
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = bad;
                "non-finite control point"
            }
            3 => {
                // Two, the earlier one must be reported.
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = bad;
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = f64::NAN;
                "two non-finite control points"
            }
            4 => {
                msg.knots[rng.random_range(0..nc + p + 1)] = bad;
                "non-finite knot"
            }
            5 => {
                msg.duration_s = [0.0, -1.0, f64::NAN][rng.random_range(0..3)];
                "duration"
            }
            6 => {
                msg.time_profile = 7;
                "time profile"
            }
            7 => {
                shared::msg::write_name(&mut msg.joint_names[rng.random_range(0..n)], "not-a-joint").unwrap();
                "unknown joint"
            }
            8 => {
                // Unknown joint and a non-finite point: invalid comes first.
                shared::msg::write_name(&mut msg.joint_names[rng.random_range(0..n)], "not-a-joint").unwrap();
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = bad;
                "unknown joint and non-finite point"
            }
            9 => {
                // A bad tail and a non-finite point: the point comes first, as in validate.
                msg.has_params = 5;
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = bad;
                "bad tail and non-finite point"
            }
            10 => {
                msg.n_ctrl = (shared::msg::MAX_CTRL + 1) as u32;
                "capacity"
            }
            11 => {
                let j = rng.random_range(0..n);
                let i = rng.random_range(0..nc);
                msg.ctrl[j][i] += rng.random_range(-3.0..3.0);
                "displaced control point"
            }
            12 => {
                msg.duration_s *= rng.random_range(0.3..0.95);
                "too fast"
            }
            13..=14 => {
                // An end point (on the curve: the knots are clamped) just beyond or just
                // inside a position limit, by less than any tolerance that matters.
                let j = rng.random_range(0..n);
                let i = if rng.random_bool(0.5) { 0 } else { nc - 1 };
                let Some(d) = (0..DRIVER_JOINTS).find(|&d| format!("joint{d}") == msg.joint_name(j)) else { return "none" };
                let (lo, hi) = (-1.0 - 0.1 * d as f64, 1.2 + 0.05 * d as f64);
                let delta =
                    [1e-13, 1e-11, 1e-9, 1e-7, 1e-5][rng.random_range(0..5)] * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                msg.ctrl[j][i] = if rng.random_bool(0.5) { lo - delta } else { hi + delta };
                "end point at a limit"
            }
            15 => {
                msg.duration_s = [1e-300, 1e-4, 2e5, 1e9, 1e300][rng.random_range(0..5)];
                "duration out of bounds"
            }
            16 => {
                // Out of bounds and a non-finite point: the point comes first, as in validate.
                msg.duration_s = [1e-300, 1e300][rng.random_range(0..2)];
                msg.ctrl[rng.random_range(0..n)][rng.random_range(0..nc)] = bad;
                "duration out of bounds and non-finite point"
            }
            _ => "none",
        }
    }

    fn same_prepared(a: &Prepared, b: &Prepared) -> Result<(), String> {
        let n = a.n;
        let fields = (
            a.id,
            a.owner,
            a.n,
            &a.map[..n],
            a.timing,
            a.start,
            a.params,
            &a.q_start[..n],
            &a.qd_start[..n],
            &a.q_end[..n],
            &a.qd_end[..n],
        );
        let other = (
            b.id,
            b.owner,
            b.n,
            &b.map[..n],
            b.timing,
            b.start,
            b.params,
            &b.q_start[..n],
            &b.qd_start[..n],
            &b.q_end[..n],
            &b.qd_end[..n],
        );
        if format!("{fields:?}") != format!("{other:?}") {
            return Err(format!("{fields:?}\nvs {other:?}"));
        }
        let (mut ca, mut cb) = (shared::spline::SpanCursor::new(), shared::spline::SpanCursor::new());
        let (mut oa, mut ob) = ([0.0; 4 * MAX_DOF], [0.0; 4 * MAX_DOF]);
        for k in 0..=50 {
            let s = k as f64 / 50.0;
            a.spline.evaluate(s, 3, &mut oa[..4 * n], &mut ca);
            b.spline.evaluate(s, 3, &mut ob[..4 * n], &mut cb);
            if oa[..4 * n].iter().zip(&ob[..4 * n]).any(|(x, y)| x.to_bits() != y.to_bits()) {
                return Err(format!("the splines differ at s = {s}"));
            }
        }
        Ok(())
    }

    /// The one-pass path decides exactly as the separate passes — same rejection (kind,
    /// joint, point, value, limit) or the same prepared buffer — on random trajectories near
    /// their limits, with one planted fault of each kind, and reaches every outcome.
    #[test]
    fn one_pass_checks_reject_exactly_what_the_separate_checks_reject() {
        let c = checker();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let mut msg = Trajectory::boxed();
        let (mut a, mut b) =
            (Box::new(Prepared::with_capacity(shared::msg::MAX_CTRL)), Box::new(Prepared::with_capacity(shared::msg::MAX_CTRL)));
        let mut seen = std::collections::BTreeMap::<String, usize>::new();
        for case in 0..6000 {
            random_message(&mut rng, &c, &mut msg);
            let fault = plant(&mut rng, &mut msg);
            let fused = c.prepare(&msg, &mut a);
            let separate = c.prepare_separate(&msg, &mut b);
            assert_eq!(format!("{fused:?}"), format!("{separate:?}"), "case {case}, fault '{fault}'");
            if fused.is_ok() {
                same_prepared(&a, &b).unwrap_or_else(|e| panic!("case {case}: {e}"));
            }
            let outcome = match fused {
                Ok(()) => "accepted".to_string(),
                Err(Rejection::Limit(v)) => format!("limit {:?}", v.kind),
                Err(Rejection::Invalid(e)) => format!("invalid {}", format!("{e:?}").split(['(', ' ']).next().unwrap_or("")),
                Err(r) => format!("{:?}", r).split([' ', '(']).next().unwrap_or("").to_string(),
            };
            *seen.entry(outcome).or_default() += 1;
        }
        eprintln!("{seen:?}");
        for want in [
            "accepted",
            "limit Velocity",
            "limit Position",
            "invalid NonFiniteControl",
            "invalid NonFiniteKnot",
            "invalid Duration",
            "Duration",
            "invalid TimeProfile",
            "invalid ControlCount",
            "UnknownJoint",
        ] {
            assert!(seen.get(want).copied().unwrap_or(0) >= 20, "outcome '{want}' too rare: {seen:?}");
        }
    }

    /// Durations outside `[limits]` are refused on receipt by both paths, naming the field,
    /// the value and the bound (issue 12, item 8: 1e-300 s made NaN set points; 2e5, 1e9 and
    /// 1e300 s held the cell); the bounds themselves are accepted, and configured bounds apply.
    #[test]
    fn durations_outside_the_bounds_are_refused_naming_value_and_bound() {
        let c = checker();
        let names: Vec<String> = (0..DRIVER_JOINTS).map(|j| format!("joint{j}")).collect();
        let mut msg = Trajectory::boxed();
        let mut buf = Prepared::with_capacity(shared::msg::MAX_CTRL);
        // A no-motion move (every control point the same) over one driver joint.
        let sp = BSpline::new(3, 1, BSpline::uniform_knots(3, 6), vec![0.1; 6]).unwrap();
        let fill = |msg: &mut Trajectory, d: f64| {
            msg.fill(&sp, &["joint0"], TimeScaling::new(TimeProfile::Quintic, 1.0).unwrap(), StartPolicy::Now).unwrap();
            msg.duration_s = d;
        };
        let d = DurationBounds::default();
        assert_eq!((d.min_s, d.max_s), (1e-3, 3600.0));
        for (value, bound, which) in [
            (1e-300, 1e-3, "min_duration_s"),
            (9.99e-4, 1e-3, "min_duration_s"),
            (3600.001, 3600.0, "max_duration_s"),
            (2e5, 3600.0, "max_duration_s"),
            (1e9, 3600.0, "max_duration_s"),
            (1e300, 3600.0, "max_duration_s"),
        ] {
            fill(&mut msg, value);
            for r in [c.prepare(&msg, &mut buf), c.prepare_separate(&msg, &mut buf)] {
                let r = r.unwrap_err();
                assert_eq!(r, Rejection::Duration { duration_s: value, bound_s: bound }, "{value}");
                assert_eq!(r.event(), (event_code::DURATION, u32::MAX, value, bound));
                let text = r.describe(&msg, &names);
                assert!(text.contains("duration_s") && text.contains(which) && text.contains(&format!("{value:e}")), "{text}");
                let ev = ExecutorEvent { code: r.event().0, value, limit: bound, ..Default::default() };
                assert!(ev.describe(&names).contains(which), "{}", ev.describe(&names));
            }
        }
        for ok in [1e-3, 1.0, 3600.0] {
            fill(&mut msg, ok);
            c.prepare(&msg, &mut buf).unwrap();
            c.prepare_separate(&msg, &mut buf).unwrap();
        }
        // Configured bounds.
        let c = c.with_durations(DurationBounds { min_s: 0.5, max_s: 2.0 });
        fill(&mut msg, 0.4);
        assert_eq!(c.prepare(&msg, &mut buf), Err(Rejection::Duration { duration_s: 0.4, bound_s: 0.5 }));
        fill(&mut msg, 2.5);
        assert_eq!(c.prepare_separate(&msg, &mut buf), Err(Rejection::Duration { duration_s: 2.5, bound_s: 2.0 }));
    }

    /// Independent of the separate path: what the one-pass check accepts stays within every
    /// limit at 4000 samples of the timed motion, and a planted non-finite point is named.
    #[test]
    fn one_pass_check_is_sound_against_dense_samples() {
        // Long random moves (hours) are valid here: this test is about the joint limits.
        let c = checker().with_durations(DurationBounds { min_s: 1e-3, max_s: 1e6 });
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
        let mut msg = Trajectory::boxed();
        let mut buf = Box::new(Prepared::with_capacity(shared::msg::MAX_CTRL));
        let mut out = [0.0; 2 * MAX_DOF];
        let (mut accepted, mut rejected) = (0, 0);
        for _ in 0..400 {
            random_message(&mut rng, &c, &mut msg);
            let n = msg.n_joints as usize;
            match c.prepare(&msg, &mut buf) {
                Ok(()) => {
                    accepted += 1;
                    let t = msg.duration_s;
                    for k in 0..=4000 {
                        msg.evaluate_t(t * k as f64 / 4000.0, 1, &mut out);
                        for j in 0..n {
                            let l = c.limits[buf.map[j]];
                            assert!(out[j] >= l.lower - 1e-9 && out[j] <= l.upper + 1e-9, "position {} of joint {j}", out[j]);
                            assert!(out[n + j].abs() <= l.velocity * (1.0 + 1e-6), "speed {} of joint {j}", out[n + j]);
                        }
                    }
                }
                Err(Rejection::Limit(v)) => {
                    rejected += 1;
                    assert!(v.value > v.limit || (v.kind == LimitKind::Position && v.value < v.limit), "{v}");
                }
                Err(e) => panic!("a valid message was refused: {e:?}"),
            }
            let (j, i) = (rng.random_range(0..n), rng.random_range(0..msg.n_ctrl as usize));
            msg.ctrl[j][i] = f64::NAN;
            assert_eq!(
                c.prepare(&msg, &mut buf),
                Err(Rejection::Invalid(TrajectoryError::NonFiniteControl { joint: j, point: i }))
            );
        }
        assert!(accepted > 50 && rejected > 50, "accepted {accepted}, rejected {rejected}");
    }

    #[test]
    fn a_checker_needs_a_limit_per_joint() {
        let e = Checker::new(vec!["a".into(), "b".into()], vec![JointLimits::UNBOUNDED]).unwrap_err();
        assert!(e.contains("2 joint names but 1 joint limits"), "{e}");
    }
}
