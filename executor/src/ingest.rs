//! The ingest thread: owns the executor's iceoryx2 subscribers, checks everything that
//! arrives, and hands the loop only what is safe to use.
//!
//! A trajectory is validated (`Trajectory::validate`: counts, knots, finite values, timing,
//! start policy, the process parameters it carries), mapped onto the driver's joints by name,
//! checked against the joint position, speed and acceleration limits
//! (`Prepared::check_limits`, the bounds the planner times with), and converted into a
//! preallocated [`Prepared`] buffer — all off the real-time thread. A rejection is published at
//! once as an event with its reason; the loop never sees it. Parameters are validated the same
//! way. Every half second it also looks for dead planner nodes and removes what they left
//! behind.
//!
//! Flow: a trajectory is taken from iceoryx2 only when a buffer is free (four more buffers
//! than the queue is deep; the loop hands each back as soon as it has taken the move, accepted
//! or not), so a burst of moves waits in the service's buffer instead of being refused;
//! whether the queue has room is the interpolator's decision, named in its rejection.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;
use iceoryx2::config::Config;
use shared::ipc::{self, service};
use shared::kinematics::JointLimits;
use shared::msg::{ExecutorEvent, Header, Heartbeat, ProcessParams, StartPolicy, Trajectory, event_code, event_kind};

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
    /// Poll period (µs); 0 busy-polls (for latency measurements).
    pub poll_us: u64,
    /// Loop time per wall time (sim.speedup; 1 for real time), for `at time` starts.
    pub speedup: f64,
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
) -> Result<(), String> {
    let node = ipc::node(&s.ipc, "executor-ingest").map_err(|e| e.to_string())?;
    let ns = &s.namespace;
    let traj = ipc::open::<Trajectory>(&node, ns, service::TRAJECTORY).map_err(|e| e.to_string())?;
    let params = ipc::open::<ProcessParams>(&node, ns, service::PARAMS).map_err(|e| e.to_string())?;
    let beats = ipc::open::<Heartbeat>(&node, ns, service::HEARTBEAT).map_err(|e| e.to_string())?;
    let events = ipc::open::<ExecutorEvent>(&node, ns, service::EVENTS).map_err(|e| e.to_string())?;
    let traj_sub = traj.subscriber_builder().create().map_err(|e| format!("trajectory subscriber: {e:?}"))?;
    let params_sub = params.subscriber_builder().create().map_err(|e| format!("params subscriber: {e:?}"))?;
    let beat_sub = beats.subscriber_builder().create().map_err(|e| format!("heartbeat subscriber: {e:?}"))?;
    let ev_pub = events.publisher_builder().create().map_err(|e| format!("events publisher: {e:?}"))?;
    ready.fetch_add(1, Ordering::Release);
    let speedup = s.speedup;
    let mut free = s.buffers;
    let mut ordered_limits = vec![JointLimits::UNBOUNDED; shared::math::MAX_DOF];
    let mut last_scan = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed) {
        while let Some(b) = returns.pop() {
            free.push(b);
        }
        let mut worked = false;
        // Only with a buffer to prepare into: otherwise the move waits in iceoryx2's buffer
        // until the loop hands one back (within a cycle or two).
        while !free.is_empty()
            && let Ok(Some(sample)) = traj_sub.receive()
        {
            worked = true;
            let msg: &Trajectory = sample.payload();
            let id = msg.header.trajectory_id;
            if let Err(e) = msg.validate() {
                reject(&ev_pub, id, event_code::INVALID, u32::MAX, 0.0, 0.0);
                tracing::warn!("executor: trajectory {id} rejected: {e}");
                continue;
            }
            // Limits in the message's joint order.
            let n = msg.n_joints as usize;
            let mut unknown = None;
            for k in 0..n {
                match s.joints.iter().position(|j| j == msg.joint_name(k)) {
                    Some(d) => ordered_limits[k] = s.limits[d],
                    None => unknown = Some(k),
                }
            }
            if let Some(k) = unknown {
                reject(&ev_pub, id, event_code::UNKNOWN_JOINT, k as u32, 0.0, 0.0);
                tracing::warn!(
                    "executor: trajectory {id} rejected: joint '{}' is not one of {}",
                    msg.joint_name(k),
                    s.joints.join(", ")
                );
                continue;
            }
            let Some(mut buf) = free.pop() else {
                // Not reached: the loop above takes a sample only with a free buffer.
                reject(&ev_pub, id, event_code::QUEUE_FULL, u32::MAX, 0.0, 0.0);
                continue;
            };
            if let Err(e) = buf.load(msg, &s.joints) {
                let k = match e {
                    PrepareError::UnknownJoint { index } => index as u32,
                    PrepareError::Spline => u32::MAX,
                };
                reject(&ev_pub, id, event_code::UNKNOWN_JOINT, k, 0.0, 0.0);
                free.push(buf);
                continue;
            }
            // Limits on the installed (power) form: exact per span, and cheap.
            if let Err(v) = buf.check_limits(&ordered_limits[..n]) {
                reject(&ev_pub, id, v.event_code(), v.joint as u32, v.value, v.limit);
                tracing::warn!("executor: trajectory {id} rejected: joint '{}': {v}", msg.joint_name(v.joint));
                free.push(buf);
                continue;
            }
            let start_s = match buf.start {
                StartPolicy::AtTime { time_ns } => (time_ns as f64 - t0_ns.load(Ordering::Relaxed) as f64) * 1e-9 * speedup,
                _ => 0.0,
            };
            if let Err(Inbound::Trajectory(b, _)) = inbox.push(Inbound::Trajectory(buf, start_s)) {
                reject(&ev_pub, id, event_code::QUEUE_FULL, u32::MAX, 0.0, 0.0);
                free.push(b);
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
        while let Ok(Some(sample)) = beat_sub.receive() {
            worked = true;
            if sample.payload().validate().is_ok() {
                let _ = inbox.push(Inbound::Heartbeat);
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
                std::thread::sleep(std::time::Duration::from_micros(s.poll_us));
            }
        }
    }
    Ok(())
}
