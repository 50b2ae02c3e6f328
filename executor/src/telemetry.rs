//! The telemetry thread: drains the loop's per-cycle samples and events, keeps timing
//! histograms, publishes `RobotState` (decimated), `ExecutorEvent` and per-trajectory
//! `Feedback`, and shows a live status line. Everything the loop hands over is `Copy` and
//! travels through lock-free queues; all formatting, allocation and I/O happen here.
//!
//! The loop's events are logged here (`tracing`): accepted, started, finished, measured and
//! stops asked for at `info`; rejections, faults, cancellations by a fault, a silent planner
//! and dropped samples at `warn`. The status line is a terminal redraw, not a log: it is
//! cleared before a log line and redrawn after it.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;
use hdrhistogram::Histogram;
use iceoryx2::config::Config;
use shared::config::Cell;
use shared::ipc::{self, service};
use shared::msg::{ExecutorEvent, Feedback, Header, Mode, RobotState, event_code, event_kind, flags};

use crate::controller::{Cancel, Event, Sample};
use crate::interpolator::{Motion, Rejection};
use crate::safety::{Fault, LeaseEnd, Notice};

/// What the telemetry thread needs.
pub struct TelemetrySetup {
    /// iceoryx2 settings.
    pub ipc: Config,
    /// Service namespace.
    pub namespace: String,
    /// The cell (for the tool pose).
    pub cell: Cell,
    /// Publish state every N cycles.
    pub state_every: u64,
    /// Show a status line (only on a terminal).
    pub status_line: bool,
    /// Nominal period (ns).
    pub period_ns: u64,
    /// Measurements of finished process trials to publish (crate::patches), if a process
    /// is simulated.
    pub measured: Option<Arc<ArrayQueue<Feedback>>>,
    /// Loop time per wall time (`sim.speedup`), for the timing report.
    pub speedup: f64,
}

/// Timing statistics of a run (ns).
#[derive(Debug, Clone)]
pub struct TimingReport {
    /// Wake-up lateness.
    pub lateness: Histogram<u64>,
    /// |period − nominal|.
    pub period_error: Histogram<u64>,
    /// Compute per cycle.
    pub compute: Histogram<u64>,
    /// Deadlines skipped.
    pub overruns: u64,
    /// Cycles seen.
    pub cycles: u64,
    /// Samples the loop had to drop (queue full).
    pub dropped: u64,
    /// Loop time per wall time (`sim.speedup`; 1: real time). Above 1 the loop runs on a
    /// virtual clock: lateness, period error and overruns are not measured (they read 0) and
    /// overrun supervision is off; compute time still is.
    pub speedup: f64,
}

impl TimingReport {
    fn new() -> TimingReport {
        let h = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds");
        TimingReport { lateness: h(), period_error: h(), compute: h(), overruns: 0, cycles: 0, dropped: 0, speedup: 1.0 }
    }

    /// One line: p50 / p99 / max in µs. Under a speed-up it says what was not measured
    /// instead of printing zeros.
    pub fn summary(&self) -> String {
        let q = |h: &Histogram<u64>| {
            format!(
                "p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
                h.value_at_quantile(0.5) as f64 / 1e3,
                h.value_at_quantile(0.99) as f64 / 1e3,
                h.max() as f64 / 1e3
            )
        };
        if self.speedup > 1.0 {
            return format!(
                "{} cycles on a virtual clock (sim.speedup = {}): lateness, period error and overruns not measured under speed-up (overrun supervision off); compute {}",
                self.cycles,
                self.speedup,
                q(&self.compute)
            );
        }
        format!(
            "{} cycles, {} overruns; lateness {}; period error {}; compute {}",
            self.cycles,
            self.overruns,
            q(&self.lateness),
            q(&self.period_error),
            q(&self.compute)
        )
    }
}

#[derive(Debug, Default, Clone, Copy)]
struct TrialStats {
    id: u64,
    trial: u64,
    t_start: f64,
    n: u64,
    in_contact: u64,
    force_sum: f64,
    force_max: f64,
    force_err_sq: f64,
    path_err_max: f64,
    path_err_sq: f64,
    flags: u32,
}

/// What the loop's samples and events become on the wire: `RobotState` every `state_every`
/// cycles, one `ExecutorEvent` per event, and a `Feedback` per trajectory (contact force and
/// in-plane path error while it ran), plus the timing histograms. Pure: the telemetry thread
/// publishes what it hands out; the offline cell (`crate::offline`) hands it to its caller —
/// so the two report a trajectory alike.
#[derive(Debug)]
pub struct Reporter {
    cell: Cell,
    state_every: u64,
    period_ns: u64,
    scratch: shared::kinematics::EnsembleScratch,
    scratch_d: shared::kinematics::EnsembleScratch,
    trial: Option<TrialStats>,
    seq: u64,
    last: Option<Sample>,
    report: TimingReport,
}

/// One message for the wire.
// Handed straight to a publisher by value; boxing the state would allocate every cycle.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Output {
    /// Robot state.
    State(RobotState),
    /// An event.
    Event(ExecutorEvent),
    /// A trajectory's feedback.
    Feedback(Feedback),
}

impl Reporter {
    /// A reporter for `cell`, state every `state_every` cycles of `period_ns`.
    pub fn new(cell: &Cell, state_every: u64, period_ns: u64) -> Reporter {
        let ens = &cell.ensemble;
        Reporter {
            cell: cell.clone(),
            state_every: state_every.max(1),
            period_ns,
            scratch: ens.scratch(),
            scratch_d: ens.scratch(),
            trial: None,
            seq: 0,
            last: None,
            report: TimingReport::new(),
        }
    }

    /// The timing so far.
    pub fn timing(&self) -> &TimingReport {
        &self.report
    }

    /// The last sample seen.
    pub fn last(&self) -> Option<&Sample> {
        self.last.as_ref()
    }

    /// One cycle's sample: timing, the running trajectory's statistics, and the state when
    /// it is due.
    pub fn sample(&mut self, smp: &Sample, out: &mut dyn FnMut(Output)) {
        let report = &mut self.report;
        report.cycles += 1;
        report.overruns += smp.wake.missed;
        let _ = report.lateness.record(smp.wake.lateness_ns.max(1));
        let _ = report.period_error.record((smp.wake.period_ns as i64 - self.period_ns as i64).unsigned_abs().max(1));
        let _ = report.compute.record(smp.compute_ns.max(1));
        let ens = &self.cell.ensemble;
        let n = smp.measured.n;
        // Tool pose (part frame) measured and commanded, for state and path error.
        let tool = if ens.update(&smp.measured.q[..n], &mut self.scratch).is_ok() {
            Some(ens.relative_pose(&self.scratch, self.cell.tool, self.cell.part))
        } else {
            None
        };
        if let Some(st) = self.trial.as_mut()
            && matches!(smp.setpoint.motion, Motion::Following | Motion::Blending)
            && let Some(tp) = tool
            && ens.update(&smp.setpoint.q[..n], &mut self.scratch_d).is_ok()
        {
            let want = ens.relative_pose(&self.scratch_d, self.cell.tool, self.cell.part);
            // In-plane deviation only: along the normal the impedance moves the tool on
            // purpose (pressing), which is not a path error.
            let d = want.translation.vector - tp.translation.vector;
            let e = d.x.hypot(d.y);
            st.n += 1;
            st.path_err_max = st.path_err_max.max(e);
            st.path_err_sq += e * e;
            let f = -smp.measured.wrench[2];
            // In contact above half the set point (at most 0.5 N, at least 0.1 N: above
            // the sensor noise), so sub-newton set points are not judged by their spikes.
            let contact = if smp.force_setpoint_n > 0.0 { (0.5 * smp.force_setpoint_n).clamp(0.1, 0.5) } else { 0.5 };
            if f > contact {
                st.in_contact += 1;
                st.force_sum += f;
                st.force_max = st.force_max.max(f);
                st.force_err_sq += (f - smp.force_setpoint_n).powi(2);
            }
        }
        if smp.cycle.is_multiple_of(self.state_every) {
            self.seq += 1;
            let mut rs =
                RobotState { header: Header::new(self.seq, crate::rt::now_ns()), n_joints: n as u32, ..RobotState::default() };
            rs.header.trajectory_id = smp.setpoint.trajectory_id;
            rs.header.trial_id = smp.trial_id;
            rs.mode = if smp.faulted {
                Mode::Fault
            } else {
                match smp.setpoint.motion {
                    Motion::Idle => Mode::Holding,
                    Motion::Following | Motion::Blending => Mode::Following,
                    Motion::Stopping => Mode::Stopping,
                }
            } as u32;
            rs.q[..n].copy_from_slice(&smp.measured.q[..n]);
            rs.qd[..n].copy_from_slice(&smp.measured.qd[..n]);
            rs.tau[..n].copy_from_slice(&smp.measured.tau[..n]);
            rs.wrench = smp.measured.wrench;
            if let Some(tp) = tool {
                rs.tcp_position_m = tp.translation.vector.into();
                let q = nalgebra::UnitQuaternion::from_rotation_matrix(&tp.rotation);
                rs.tcp_orientation_wxyz = [q.w, q.i, q.j, q.k];
            }
            rs.path_s = smp.setpoint.s;
            rs.time_s = smp.t;
            (rs.lease_owner, rs.lease_pid) = smp.lease;
            out(Output::State(rs));
        }
        self.last = Some(*smp);
    }

    /// One event: its wire message, and the feedback of the trajectory it ends.
    pub fn event(&mut self, e: &Event, out: &mut dyn FnMut(Output)) -> ExecutorEvent {
        let msg = event_message(e);
        out(Output::Event(msg));
        let t = self.last.map_or(0.0, |l| l.t);
        match *e {
            Event::Started(id) => {
                self.trial =
                    Some(TrialStats { id, trial: self.last.map_or(0, |l| l.trial_id), t_start: t, ..TrialStats::default() });
            }
            // Parameters that came with the move: its trial (the sample that would show them
            // may not have been handed over yet).
            Event::ParamsApplied { trial, trajectory } if trajectory != 0 => {
                if let Some(st) = self.trial.as_mut().filter(|st| st.id == trajectory) {
                    st.trial = trial;
                }
            }
            Event::Finished(id) | Event::Rejected(id, _) if self.trial.is_some_and(|t| t.id == id) => {
                if let Some(st) = self.trial.take() {
                    out(Output::Feedback(self.feedback(&st)));
                }
            }
            // Stopped while running (a fault's feedback went out with the fault).
            Event::Cancelled { id, started: true, .. } if self.trial.is_some_and(|t| t.id == id) => {
                if let Some(mut st) = self.trial.take() {
                    st.flags |= flags::ABORTED;
                    out(Output::Feedback(self.feedback(&st)));
                }
            }
            Event::Fault(f) => {
                if let Some(mut st) = self.trial.take() {
                    st.flags |= flags::ABORTED;
                    if matches!(f, Fault::ForceLimit { .. }) {
                        st.flags |= flags::FORCE_LIMIT;
                    }
                    out(Output::Feedback(self.feedback(&st)));
                }
            }
            _ => {}
        }
        msg
    }

    fn feedback(&self, st: &TrialStats) -> Feedback {
        let report = &self.report;
        let mut fb = Feedback { header: Header::new(0, crate::rt::now_ns()), ..Feedback::default() };
        fb.header.trajectory_id = st.id;
        fb.header.trial_id = st.trial;
        fb.flags = st.flags;
        let nc = st.in_contact.max(1) as f64;
        fb.force_mean_n = st.force_sum / nc;
        fb.force_max_n = st.force_max;
        fb.force_rms_error_n = (st.force_err_sq / nc).sqrt();
        fb.path_error_max_m = st.path_err_max;
        fb.path_error_rms_m = (st.path_err_sq / st.n.max(1) as f64).sqrt();
        fb.deadline_misses = report.overruns;
        fb.duration_s = self.last.map_or(0.0, |l| l.t - st.t_start).max(0.0);
        fb.cycle_p50_s = report.compute.value_at_quantile(0.5) as f64 * 1e-9;
        fb.cycle_p99_s = report.compute.value_at_quantile(0.99) as f64 * 1e-9;
        fb
    }
}

/// An event for the log: what, which trajectory, why.
fn event_line(ev: &ExecutorEvent, names: &[String]) -> String {
    let id = ev.header.trajectory_id;
    match ev.kind {
        event_kind::ACCEPTED => {
            format!("trajectory {id:#x} accepted ({:.0} waiting, queue depth {:.0})", ev.value, ev.limit)
        }
        event_kind::STARTED | event_kind::FINISHED => format!("trajectory {id:#x} {}", ev.kind_name()),
        event_kind::CANCELLED => format!("trajectory {id:#x} cancelled, {}", ev.describe(names)),
        event_kind::REJECTED if id == 0 => {
            format!("process parameters of trial {} rejected: {}", ev.header.trial_id, ev.describe(names))
        }
        event_kind::REJECTED => format!("trajectory {id:#x} rejected: {}", ev.describe(names)),
        event_kind::LEASE_GRANTED => format!("lease granted to client {:#x} (pid {:.0})", ev.header.owner, ev.value),
        event_kind::PLANNER_STALE => format!(
            "lease of client {:#x} ended: its heartbeat was lost (what it queued is cancelled, what runs stops or finishes by safety.stale_policy)",
            ev.header.owner
        ),
        event_kind::LEASE_RELEASED => format!("client {:#x} released the lease", ev.header.owner),
        event_kind::FAULT if ev.code == event_code::STOP_REQUESTED => format!("stopping: {}", ev.describe(names)),
        event_kind::FAULT => format!("fault, stopping: {}", ev.describe(names)),
        _ => ev.kind_name().to_string(),
    }
}

/// Whether an event is logged as a warning: a rejection, a fault, a move a fault cancelled,
/// a silent planner. Moves accepted, started, finished, replaced or ended by a requested stop
/// are `info`.
fn is_warning(ev: &ExecutorEvent) -> bool {
    match ev.kind {
        event_kind::REJECTED | event_kind::PLANNER_STALE => true,
        event_kind::FAULT | event_kind::CANCELLED => !matches!(ev.code, event_code::STOP_REQUESTED | event_code::REPLACED),
        _ => false,
    }
}

/// Clears the status line (on a terminal) before a log line, and has it redrawn after.
fn clear_status(tty: bool, redraw: &mut bool) {
    if tty {
        eprint!("\r\x1b[2K");
        let _ = std::io::stderr().flush();
        *redraw = true;
    }
}

/// A fault's reason code and detail (joint, value).
fn fault_code(f: &Fault) -> (u32, u32, f64) {
    match *f {
        Fault::Driver(_) => (event_code::DRIVER, u32::MAX, 0.0),
        Fault::PathDeviation { joint, error } => (event_code::PATH_DEVIATION, joint as u32, error),
        Fault::GoalMissed { joint, error } => (event_code::GOAL_MISSED, joint as u32, error),
        Fault::ForceLimit { force_n } => (event_code::FORCE_LIMIT, u32::MAX, force_n),
        Fault::Overruns { missed } => (event_code::OVERRUNS, u32::MAX, missed as f64),
        Fault::StalePlanner => (event_code::STALE_PLANNER, u32::MAX, 0.0),
        Fault::NonFinite { joint } => (event_code::NON_FINITE, joint as u32, 0.0),
    }
}

fn event_message(e: &Event) -> ExecutorEvent {
    let mut h = Header::new(0, crate::rt::now_ns());
    let (kind, code, joint, value, limit) = match *e {
        Event::Accepted { id, waiting, depth } => {
            h.trajectory_id = id;
            (event_kind::ACCEPTED, event_code::NONE, u32::MAX, waiting as f64, depth as f64)
        }
        Event::Rejected(id, r) => {
            h.trajectory_id = id;
            let (c, j, v, l) = match r {
                Rejection::Busy => (event_code::BUSY, u32::MAX, 0.0, 0.0),
                Rejection::QueueFull { waiting, depth } => (event_code::QUEUE_FULL, u32::MAX, waiting as f64, depth as f64),
                Rejection::StartMismatch { joint, error, tolerance } => {
                    (event_code::START_MISMATCH, joint as u32, error, tolerance)
                }
                Rejection::VelocityMismatch { joint, error } => (event_code::VELOCITY_MISMATCH, joint as u32, error, 0.0),
                Rejection::BlendTooFast { joint, speed, limit } => (event_code::BLEND_TOO_FAST, joint as u32, speed, limit),
                Rejection::BlendTooHard { joint, acceleration, limit } => {
                    (event_code::BLEND_TOO_HARD, joint as u32, acceleration, limit)
                }
                Rejection::Blending { remaining_s } => (event_code::BUSY, u32::MAX, remaining_s, 0.0),
                Rejection::StartTimePassed => (event_code::START_TIME_PASSED, u32::MAX, 0.0, 0.0),
                Rejection::NotReady => (event_code::NOT_READY, u32::MAX, 0.0, 0.0),
                Rejection::NotOwner { held } => (event_code::NOT_OWNER, u32::MAX, if held { 1.0 } else { 0.0 }, 0.0),
            };
            (event_kind::REJECTED, c, j, v, l)
        }
        Event::Started(id) => {
            h.trajectory_id = id;
            (event_kind::STARTED, event_code::NONE, u32::MAX, 0.0, 0.0)
        }
        Event::Finished(id) => {
            h.trajectory_id = id;
            (event_kind::FINISHED, event_code::NONE, u32::MAX, 0.0, 0.0)
        }
        Event::ParamsApplied { trial, trajectory } => {
            h.trial_id = trial;
            h.trajectory_id = trajectory;
            (event_kind::PARAMS_APPLIED, event_code::NONE, u32::MAX, 0.0, 0.0)
        }
        Event::Cancelled { id, started, why } => {
            h.trajectory_id = id;
            let (c, j, _) = match why {
                Cancel::Stop => (event_code::STOP_REQUESTED, u32::MAX, 0.0),
                Cancel::Fault(f) => fault_code(&f),
                Cancel::Replaced => (event_code::REPLACED, u32::MAX, 0.0),
            };
            (event_kind::CANCELLED, c, j, if started { 1.0 } else { 0.0 }, 0.0)
        }
        Event::Fault(f) => {
            let (c, j, v) = fault_code(&f);
            (event_kind::FAULT, c, j, v, 0.0)
        }
        Event::StopRequested => (event_kind::FAULT, event_code::STOP_REQUESTED, u32::MAX, 0.0, 0.0),
        Event::Stopped => (event_kind::STOPPED, event_code::NONE, u32::MAX, 0.0, 0.0),
        Event::Lease(Notice::LeaseGranted { owner, pid }) => {
            h.owner = owner;
            (event_kind::LEASE_GRANTED, event_code::NONE, u32::MAX, f64::from(pid), 0.0)
        }
        Event::Lease(Notice::LeaseEnded { owner, why }) => {
            h.owner = owner;
            let kind = match why {
                LeaseEnd::Silent => event_kind::PLANNER_STALE,
                LeaseEnd::Released => event_kind::LEASE_RELEASED,
            };
            (kind, event_code::NONE, u32::MAX, 0.0, 0.0)
        }
        Event::ParamsRefused { trial, held } => {
            h.trial_id = trial;
            (event_kind::REJECTED, event_code::NOT_OWNER, u32::MAX, if held { 1.0 } else { 0.0 }, 0.0)
        }
    };
    ExecutorEvent { header: h, kind, code, joint, reserved: 0, value, limit }
}

/// Runs until `rt_done` is set and the queues are empty. Returns the timing report.
pub fn run(
    s: TelemetrySetup,
    samples: Arc<ArrayQueue<Sample>>,
    events: Arc<ArrayQueue<Event>>,
    rt_done: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    rate_hz: f64,
    ready: Arc<AtomicU64>,
) -> Result<TimingReport, String> {
    let node = ipc::node(&s.ipc, "executor-telemetry").map_err(|e| e.to_string())?;
    let ns = &s.namespace;
    let state_pub = ipc::open::<RobotState>(&node, ns, service::STATE)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("state publisher: {e:?}"))?;
    let ev_pub = ipc::open::<ExecutorEvent>(&node, ns, service::EVENTS)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("events publisher: {e:?}"))?;
    let fb_pub = ipc::open::<Feedback>(&node, ns, service::FEEDBACK)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("feedback publisher: {e:?}"))?;
    // "Something was published": planners sleep on it instead of polling (shared::ipc).
    let notifier = ipc::open_event(&node, ns, ipc::event::NOTIFY)
        .map_err(|e| e.to_string())?
        .notifier_builder()
        .create()
        .map_err(|e| format!("notifier: {e:?}"))?;
    ready.fetch_add(1, Ordering::Release);
    let mut online = ExecutorEvent {
        header: Header::new(0, crate::rt::now_ns()),
        kind: event_kind::ONLINE,
        value: rate_hz,
        joint: u32::MAX,
        ..ExecutorEvent::default()
    };
    let _ = ev_pub.send_copy(online);
    let mut reporter = Reporter::new(&s.cell, s.state_every, s.period_ns);
    reporter.report.speedup = s.speedup;
    let names = s.cell.ensemble.joint_names().to_vec();
    let tty = s.status_line && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut last_status = std::time::Instant::now();
    let mut last_update = std::time::Instant::now();
    let mut fault_text = String::new();
    // The status line was cleared for a log line: draw it again at once.
    let mut redraw = false;
    let (mut last_drop_check, mut dropped_seen) = (std::time::Instant::now(), 0u64);
    loop {
        let mut idle = true;
        let mut published = false;
        let mut publish = |o: Output| match o {
            Output::State(rs) => {
                let _ = state_pub.send_copy(rs);
            }
            Output::Event(ev) => {
                let _ = ev_pub.send_copy(ev);
            }
            Output::Feedback(fb) => {
                let _ = fb_pub.send_copy(fb);
            }
        };
        while let Some(fb) = s.measured.as_ref().and_then(|q| q.pop()) {
            idle = false;
            published = true;
            clear_status(tty, &mut redraw);
            tracing::info!(
                "executor: trial {} measured: Ra {:.2} µm, cleaned {:.3}, peak {:.0} °C{}{}",
                fb.header.trial_id,
                fb.ra_after_m * 1e6,
                fb.cleaned_fraction,
                fb.peak_temperature_c,
                if fb.flags & flags::BURN != 0 { ", burnt" } else { "" },
                if fb.flags & flags::DAMAGE != 0 { ", damaged" } else { "" }
            );
            publish(Output::Feedback(fb));
        }
        while let Some(smp) = samples.pop() {
            idle = false;
            reporter.sample(&smp, &mut |o| {
                published = true;
                publish(o);
            });
        }
        while let Some(e) = events.pop() {
            idle = false;
            published = true;
            let msg = reporter.event(&e, &mut publish);
            if msg.kind != event_kind::PARAMS_APPLIED {
                // One line per event, above the status line on a terminal.
                clear_status(tty, &mut redraw);
                let (t, line) = (reporter.last().map_or(0.0, |l| l.t), event_line(&msg, &names));
                if is_warning(&msg) {
                    tracing::warn!("executor: t={t:.3} s {line}");
                } else {
                    tracing::info!("executor: t={t:.3} s {line}");
                }
            }
            if let Event::Fault(f) = e {
                fault_text = format!("{f:?}");
            }
        }
        if published {
            let _ = notifier.notify();
        }
        if last_update.elapsed().as_millis() >= 50 {
            last_update = std::time::Instant::now();
            use iceoryx2::port::update_connections::UpdateConnections;
            let _ = state_pub.update_connections();
            let _ = fb_pub.update_connections();
        }
        if last_drop_check.elapsed().as_secs() >= 1 {
            // At most one line a second, however far behind this thread falls.
            last_drop_check = std::time::Instant::now();
            let d = dropped.load(Ordering::Relaxed);
            if d > dropped_seen {
                clear_status(tty, &mut redraw);
                tracing::warn!(
                    "executor: the loop dropped {} telemetry sample(s) ({d} in all): its queue was full, so state and feedback miss those cycles",
                    d - dropped_seen
                );
                dropped_seen = d;
            }
        }
        if tty && (redraw || last_status.elapsed().as_millis() >= 250) {
            redraw = false;
            last_status = std::time::Instant::now();
            if let Some(l) = reporter.last() {
                let report = reporter.timing();
                let f = -l.measured.wrench[2];
                let motion = match l.setpoint.motion {
                    Motion::Idle => "holding".to_string(),
                    Motion::Following => format!("following #{} s={:.3}", l.setpoint.trajectory_id, l.setpoint.s),
                    Motion::Blending => format!("blending into #{}", l.setpoint.trajectory_id),
                    Motion::Stopping => "stopping".to_string(),
                };
                let timing = if report.speedup > 1.0 {
                    format!("timing not measured (speed-up {}x)", report.speedup)
                } else {
                    format!(
                        "lateness p50 {:.0} µs p99 {:.0} µs | overruns {}",
                        report.lateness.value_at_quantile(0.5) as f64 / 1e3,
                        report.lateness.value_at_quantile(0.99) as f64 / 1e3,
                        report.overruns
                    )
                };
                eprint!(
                    "\r\x1b[2Kexecutor t={:.1} s | {motion} | F={f:.1} N | {timing} | compute p99 {:.1} µs{}",
                    l.t,
                    report.compute.value_at_quantile(0.99) as f64 / 1e3,
                    if fault_text.is_empty() { String::new() } else { format!(" | fault {fault_text}") }
                );
                let _ = std::io::stderr().flush();
            }
        }
        if idle {
            if rt_done.load(Ordering::Acquire) && samples.is_empty() && events.is_empty() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_micros(500));
        }
    }
    if tty {
        eprintln!();
    }
    online.kind = event_kind::OFFLINE;
    online.header.stamp_ns = crate::rt::now_ns();
    let _ = ev_pub.send_copy(online);
    let _ = notifier.notify();
    let mut report = reporter.timing().clone();
    report.dropped = dropped.load(Ordering::Relaxed);
    // Give subscribers a moment to read the last samples before the publisher goes.
    std::thread::sleep(std::time::Duration::from_millis(50));
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Under a speed-up the summary says what it did not measure instead of printing zeros
    /// (issue 12, item 11); in real time it prints the figures.
    #[test]
    fn the_summary_says_what_a_speed_up_does_not_measure() {
        let mut r = TimingReport::new();
        r.cycles = 1000;
        r.compute.record(12_000).unwrap();
        let real = r.summary();
        assert!(real.starts_with("1000 cycles, 0 overruns; lateness p50 0.0 µs"), "{real}");
        r.speedup = 20.0;
        let fast = r.summary();
        assert!(fast.contains("sim.speedup = 20") && fast.contains("not measured under speed-up"), "{fast}");
        assert!(fast.contains("overrun supervision off") && fast.contains("compute p50 12.0 µs"), "{fast}");
        assert!(!fast.contains("lateness p50"), "{fast}");
    }

    /// The events added by issue 12 reach the wire with their codes and words.
    #[test]
    fn blend_and_non_finite_events_name_their_numbers() {
        let names: Vec<String> = vec!["a".into(), "b".into()];
        let m = event_message(&Event::Rejected(3, Rejection::BlendTooHard { joint: 1, acceleration: 12.5, limit: 8.0 }));
        assert_eq!((m.code, m.joint, m.value, m.limit), (event_code::BLEND_TOO_HARD, 1, 12.5, 8.0));
        assert!(
            event_line(&m, &names).contains("joint 'b': the blend would accelerate at 12.500, limit 8.000"),
            "{}",
            event_line(&m, &names)
        );
        let m = event_message(&Event::Rejected(4, Rejection::Blending { remaining_s: 0.25 }));
        assert_eq!((m.code, m.value), (event_code::BUSY, 0.25));
        assert!(event_line(&m, &names).contains("a blend is under way (0.250 s left)"), "{}", event_line(&m, &names));
        let m = event_message(&Event::Fault(Fault::NonFinite { joint: 0 }));
        assert_eq!((m.code, m.joint), (event_code::NON_FINITE, 0));
        assert!(event_line(&m, &names).contains("joint 'a': the set point was not finite"), "{}", event_line(&m, &names));
    }

    #[test]
    fn queue_events_reach_the_wire_with_their_numbers_and_words() {
        let names: Vec<String> = vec!["a".into(), "b".into()];
        let m = event_message(&Event::Accepted { id: 5, waiting: 3, depth: 16 });
        assert_eq!((m.kind, m.header.trajectory_id, m.value, m.limit), (event_kind::ACCEPTED, 5, 3.0, 16.0));
        m.validate().unwrap();
        let m = event_message(&Event::Rejected(6, Rejection::QueueFull { waiting: 16, depth: 16 }));
        assert_eq!((m.kind, m.code, m.value, m.limit), (event_kind::REJECTED, event_code::QUEUE_FULL, 16.0, 16.0));
        assert_eq!(
            event_line(&m, &names),
            "trajectory 0x6 rejected: the queue is full: 16 trajectories wait behind the running one ([start] queue_depth = 16)"
        );
        let m = event_message(&Event::Cancelled { id: 7, started: false, why: Cancel::Stop });
        assert_eq!((m.kind, m.code, m.value), (event_kind::CANCELLED, event_code::STOP_REQUESTED, 0.0));
        m.validate().unwrap();
        assert_eq!(event_line(&m, &names), "trajectory 0x7 cancelled, dropped before it started: a stop was requested");
        let f = Fault::GoalMissed { joint: 1, error: 0.0122 };
        let m = event_message(&Event::Cancelled { id: 8, started: true, why: Cancel::Fault(f) });
        assert_eq!((m.code, m.joint, m.value), (event_code::GOAL_MISSED, 1, 1.0));
        assert_eq!(
            event_line(&m, &names),
            "trajectory 0x8 cancelled, ended while running: a missed-goal fault stopped the motion"
        );
        let m = event_message(&Event::Cancelled { id: 9, started: false, why: Cancel::Replaced });
        assert_eq!(m.code, event_code::REPLACED);
        let m = event_message(&Event::ParamsApplied { trial: 1041, trajectory: 10 });
        assert_eq!((m.kind, m.header.trial_id, m.header.trajectory_id), (event_kind::PARAMS_APPLIED, 1041, 10));
    }

    #[test]
    fn rejections_faults_and_a_silent_planner_are_warnings_the_rest_info() {
        let warn = |e: Event| is_warning(&event_message(&e));
        let f = Fault::ForceLimit { force_n: 90.0 };
        for e in [
            Event::Rejected(1, Rejection::Busy),
            Event::Fault(f),
            Event::Fault(Fault::StalePlanner),
            Event::Cancelled { id: 2, started: true, why: Cancel::Fault(f) },
            Event::Lease(Notice::LeaseEnded { owner: 9, why: LeaseEnd::Silent }),
        ] {
            assert!(warn(e), "{e:?}");
        }
        for e in [
            Event::Accepted { id: 1, waiting: 0, depth: 16 },
            Event::Started(1),
            Event::Finished(1),
            Event::StopRequested,
            Event::Stopped,
            Event::Cancelled { id: 2, started: false, why: Cancel::Stop },
            Event::Cancelled { id: 3, started: true, why: Cancel::Replaced },
            Event::Lease(Notice::LeaseGranted { owner: 9, pid: 77 }),
            Event::Lease(Notice::LeaseEnded { owner: 9, why: LeaseEnd::Released }),
        ] {
            assert!(!warn(e), "{e:?}");
        }
        // The stop asked for keeps its words (tests of the daemons look for them).
        assert_eq!(event_line(&event_message(&Event::StopRequested), &[]), "stopping: a stop was requested");
    }
}
