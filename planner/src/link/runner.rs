//! The move-sequence runner: one protocol for running a sequence of moves with process
//! parameters on an executor — the raster job, every learning trial, `planner send` — over any
//! [`MoveTarget`]: the executor behind the iceoryx2 [`Link`], or (in the lab) the offline cell
//! stepped in process.
//!
//! The sequence: wait for the executor and its state (someone else's motion runs to its end
//! first); optionally send a joint-space approach (start policy *now*, free-motion parameters
//! attached) from where the robot is to the first move's start; then the moves, queued, each
//! with the parameters that travel with it (the executor applies them in the cycle the move
//! starts). All moves are sent up front — as many as the executor's queue holds (its depth
//! comes with the first ACCEPTED event), the rest as moves start — so nothing depends on when
//! the planner runs. Between messages the runner waits on the target (iceoryx2 events for the
//! link), beating every 100 ms of the target's clock. The executor's feedback for the contact
//! moves becomes the report. If the executor stops answering (killed), the runner says so,
//! waits for one to come back, and starts over from where that one's robot is.
//!
//! Owns: the protocol. Not the moves (the planners'), not the transport (the target's).

use std::time::Duration;

use serde::Serialize;
use shared::msg::{ExecutorEvent, Feedback, Mode, ProcessParams, RobotState, StartPolicy, event_code, event_kind, flags};

use super::{Received, describe};
use shared::kinematics::JointLimits;

use crate::job::{FreeMoves, MoveError, TrialMeasurement, joint_move_at};
use crate::trajectory::JointTrajectory;

/// What moves run on: an executor, reached somehow.
pub trait MoveTarget {
    /// Sends a move (its start policy and parameters as they are); returns its id.
    fn send(&mut self, t: &JointTrajectory) -> Result<u64, SendError>;
    /// Waits up to `timeout` of this target's time for messages (returns early when some
    /// arrive), and returns what arrived, validated.
    fn wait(&mut self, timeout: Duration) -> Received;
    /// Tells the executor that its owner is alive (a target whose heartbeats come from
    /// elsewhere, as the link's lease thread, does nothing).
    fn beat(&mut self);
    /// This client's lease id: the executor runs its moves only while it holds the cell's
    /// lease (`RobotState::lease_owner`).
    fn owner(&self) -> u64;
    /// Whether an executor listens.
    fn connected(&self) -> bool;
    /// This target's clock (wall time for the link; loop time for an offline cell).
    fn now(&self) -> Duration;
}

/// Why a move could not be sent.
#[derive(Debug, Clone, PartialEq)]
pub enum SendError {
    /// It does not fit the wire message (joints, control points).
    Capacity(String),
    /// It failed the message's own validation (the field).
    Invalid(String),
    /// The transport refused (iceoryx2's reason).
    Transport(String),
}

impl core::fmt::Display for SendError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Capacity(e) => write!(f, "the move does not fit the message: {e}"),
            Self::Invalid(e) => write!(f, "the move is not a valid message: {e}"),
            Self::Transport(e) => write!(f, "sending failed: {e}"),
        }
    }
}

impl core::error::Error for SendError {}

/// Why a run on the executor failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ExecError {
    /// No executor answered in time.
    NoExecutor(String),
    /// A move could not be sent.
    Send(SendError),
    /// The executor refused a move (its id, the reason code and the reason in words).
    Rejected {
        /// The move's name.
        name: String,
        /// Its id.
        id: u64,
        /// The executor's reason code (`shared::msg::event_code`).
        code: u32,
        /// In words.
        reason: String,
    },
    /// A fault stopped the robot (the reason code and the reason in words).
    Fault {
        /// The executor's reason code.
        code: u32,
        /// In words.
        reason: String,
    },
    /// Nothing was heard about a move within its time.
    NoAnswer(u64),
    /// Planning a connecting move failed.
    Plan(MoveError),
    /// Another client held the cell's lease for the whole wait (its process id).
    LeaseHeld {
        /// The holder's process id, as its heartbeats say.
        pid: u32,
    },
    /// The executor went away during the run (shut down or stopped answering) and
    /// [`OnLost::End`] was asked for (how it went away).
    Lost(String),
    /// Interrupted by a signal.
    Interrupted,
}

impl core::fmt::Display for ExecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NoExecutor(e) => write!(f, "no executor: {e}"),
            Self::Send(e) => write!(f, "{e}"),
            Self::Rejected { name, id, reason, .. } => write!(f, "executor rejected the {name} ({id:#x}): {reason}"),
            Self::Fault { reason, .. } => write!(f, "executor fault: {reason}"),
            Self::NoAnswer(id) => write!(f, "no answer about trajectory {id:#x}"),
            Self::Plan(e) => write!(f, "{e}"),
            Self::LeaseHeld { pid } => write!(
                f,
                "the cell is leased to another client (pid {pid}): one planner moves a cell at a time; it passes on when that one ends or goes quiet"
            ),
            Self::Lost(why) => write!(f, "the executor {why} during the run"),
            Self::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl core::error::Error for ExecError {}

/// The figures of an executed sequence.
#[derive(Debug, Clone, Serialize)]
pub struct ExecReport {
    /// Approach duration (s).
    pub approach_s: f64,
    /// Duration of the contact moves as executed (s).
    pub raster_s: f64,
    /// Mean normal force in contact (N).
    pub force_mean_n: f64,
    /// Peak normal force (N).
    pub force_max_n: f64,
    /// RMS force error against the set point (N).
    pub force_rms_error_n: f64,
    /// Set point (N).
    pub force_setpoint_n: f64,
    /// Largest tool deviation from the plan (m).
    pub path_error_max_m: f64,
    /// RMS tool deviation (m).
    pub path_error_rms_m: f64,
    /// Missed deadlines of the loop during the contact moves.
    pub deadline_misses: u64,
    /// Executor restarts survived.
    pub reconnects: usize,
    /// Invalid messages received and dropped.
    pub invalid_messages: usize,
    /// The measured outcome of the trial, when the executor simulates a process
    /// (`[sim] process`) and it arrived in time.
    pub measurement: Option<TrialMeasurement>,
}

/// How long to wait for things, and what to say.
#[derive(Debug, Clone, Copy)]
pub struct ExecOptions {
    /// For an executor to appear, or to come back after it went away (s).
    pub executor_timeout_s: f64,
    /// Print progress lines.
    pub progress: bool,
    /// After the last move, wait this long (s) for the measurement of the trial (0: do not
    /// wait; a simulated process measures within a fraction of a second).
    pub await_measurement_s: f64,
    /// What to do when the executor goes away during the run.
    pub on_lost: OnLost,
}

/// What the runner does when the executor goes away during a run (shuts down, or is silent
/// for [`SILENCE_S`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnLost {
    /// Wait up to `executor_timeout_s` for another one and start over from where its robot is
    /// (someone else runs the executor: it may come back).
    #[default]
    WaitForAnother,
    /// End the run with [`ExecError::Lost`] (the caller started the executor and restarts it).
    End,
}

/// One move of a sequence, with the parameters that travel with it (`trajectory.params`,
/// applied when it starts).
#[derive(Debug, Clone)]
pub struct Step {
    /// What it is ("descent", "raster", "pass 3", ...).
    pub name: String,
    /// The move (its start policy is set by the runner: queued behind the one before).
    pub trajectory: JointTrajectory,
}

impl Step {
    /// A step named `name`.
    pub fn new(name: impl Into<String>, trajectory: JointTrajectory) -> Step {
        Step { name: name.into(), trajectory }
    }
}

/// How the sequence begins.
#[derive(Debug, Clone)]
pub enum Approach {
    /// A joint-space move from wherever the robot is to this configuration, at this fraction
    /// of the speed limits (free parameters), then the steps queued behind it.
    To(Vec<f64>, f64),
    /// The same move, collision-checked and planned around what blocks it by `FreeMoves`.
    Checked(Vec<f64>, f64, std::sync::Arc<FreeMoves>),
    /// No approach: the first step goes with its own start policy, the others queued.
    None,
}

/// When the run is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Until {
    /// The last move finished (and its feedback and measurement arrived).
    Finished,
    /// The executor accepted every move.
    Accepted,
}

/// Beat interval (s of the target's clock).
const BEAT_S: f64 = 0.1;
/// Silence of the executor after which it counts as gone (s).
pub const SILENCE_S: f64 = 2.0;

/// Runs `steps` on the executor behind `target`, for the joints `joints` with their `limits`
/// (the approach's), beginning as `approach` says, until `until`. The report's contact
/// figures aggregate the steps whose parameters are a trial's contact (duration-weighted
/// means, maxima, sums); the measurement is the one that arrives after the last step started.
/// `interrupted()` is polled.
#[allow(clippy::too_many_arguments)] // the sequence, where it runs, how it begins and ends, and the caller's hooks
pub fn run_moves(
    target: &mut dyn MoveTarget,
    joints: &[String],
    limits: &[JointLimits],
    approach: &Approach,
    steps: &[Step],
    until: Until,
    opts: ExecOptions,
    interrupted: &dyn Fn() -> bool,
    say: &mut dyn FnMut(&str),
) -> Result<ExecReport, ExecError> {
    let n = joints.len();
    let params_of = |s: &Step| s.trajectory.params;
    let mut report = ExecReport {
        approach_s: 0.0,
        raster_s: 0.0,
        force_mean_n: 0.0,
        force_max_n: 0.0,
        force_rms_error_n: 0.0,
        force_setpoint_n: steps.iter().filter_map(params_of).find(|p| p.is_trial_contact()).map_or(0.0, |p| p.normal_force_n),
        path_error_max_m: 0.0,
        path_error_rms_m: 0.0,
        deadline_misses: 0,
        reconnects: 0,
        invalid_messages: 0,
        measurement: None,
    };
    let mut say = |s: &str| {
        if opts.progress {
            say(s);
        }
    };
    let secs = |d: Duration| d.as_secs_f64();
    let mut contact_feedback: Vec<Option<Feedback>>;
    // Trajectories of an abandoned attempt: their late events are ignored.
    let mut stale: Vec<u64> = Vec::new();
    let mut start_retries = 0;
    let mut last_beat = f64::NEG_INFINITY;
    'session: loop {
        // Wait for an executor and its state.
        let mut deadline = secs(target.now()) + opts.executor_timeout_s;
        let mut waiting_for_other = false;
        // Another client holds the cell's lease (its pid): our moves would be refused.
        let mut held_by: Option<u32> = None;
        let mut state: Option<RobotState> = None;
        while state.is_none() {
            if interrupted() {
                return Err(ExecError::Interrupted);
            }
            let now = secs(target.now());
            if now > deadline {
                if let Some(pid) = held_by {
                    return Err(ExecError::LeaseHeld { pid });
                }
                return Err(ExecError::NoExecutor(format!(
                    "none answered within {:.0} s (start one with `executor`, or let the planner start it)",
                    opts.executor_timeout_s
                )));
            }
            if now - last_beat >= BEAT_S {
                target.beat();
                last_beat = now;
            }
            let r = target.wait(Duration::from_millis(20));
            report.invalid_messages += r.invalid;
            if let Some(s) = r.state
                && target.connected()
                && s.n_joints as usize == n
            {
                // Ours once our heartbeat took the lease (within a beat when it is free).
                if s.lease_owner != target.owner() {
                    if s.lease_owner != 0 && held_by.is_none() {
                        say(&format!(
                            "the cell's lease is held by another client (pid {}); waiting for it to release it or go quiet",
                            s.lease_pid
                        ));
                        held_by = Some(s.lease_pid);
                    }
                    continue;
                }
                // Someone else's motion (a `planner send`, or what a killed planner left
                // queued) runs to its end or stop first: our first move starts from rest.
                if matches!(Mode::from_u32(s.mode), Some(Mode::Following | Mode::Stopping)) {
                    if !waiting_for_other {
                        say("the executor is running another trajectory; waiting for it to end");
                        waiting_for_other = true;
                    }
                    deadline = secs(target.now()) + opts.executor_timeout_s;
                } else {
                    state = Some(s);
                }
            }
        }
        let st = state.expect("the loop above ends with a state");
        if st.mode == Mode::Fault as u32 {
            say("the executor holds after a fault; a new trajectory clears it");
        }
        // The sequence: the approach (if any) from where the robot is, then the steps queued.
        let mut moves: Vec<(&str, JointTrajectory)> = Vec::with_capacity(steps.len() + 1);
        let planned = match approach {
            Approach::To(q_start, fraction) => Some(joint_move_at(&st.q[..n], q_start, limits, *fraction, joints)),
            Approach::Checked(q_start, fraction, free) => Some(free.joint_move(&st.q[..n], q_start, *fraction, "the approach")),
            Approach::None => None,
        };
        if let Some(mv) = planned {
            let mv = mv.map_err(ExecError::Plan)?.with_start(StartPolicy::Now).with_params(Some(ProcessParams::free()));
            report.approach_s = mv.duration_s() + steps.first().map_or(0.0, |s| s.trajectory.duration_s());
            moves.push(("approach", mv));
        }
        for (k, s) in steps.iter().enumerate() {
            let start = if k == 0 && moves.is_empty() { s.trajectory.start } else { StartPolicy::Queued };
            moves.push((s.name.as_str(), s.trajectory.clone().with_start(start)));
        }
        let first_step = moves.len() - steps.len();
        let is_contact: Vec<bool> =
            moves.iter().map(|(_, t)| t.params.is_some_and(|p: ProcessParams| p.is_trial_contact())).collect();
        // The first move goes alone; its ACCEPTED event gives the queue depth, and then the
        // rest go as long as fewer than `depth` wait and at most the service's buffer is
        // unacknowledged (a full buffer would block the send).
        let window = shared::ipc::service::TRAJECTORY.1.buffer;
        let (mut depth, mut sent, mut acked, mut started) = (0usize, 0usize, 0usize, 0usize);
        let mut ids = vec![0u64; moves.len()];
        ids[0] = target.send(&moves[0].1).map_err(ExecError::Send)?;
        sent += 1;
        say(&format!(
            "{}{} moves, {:.1} s",
            if first_step == 1 { format!("approach {:.1} s, then ", moves[0].1.duration_s()) } else { String::new() },
            steps.len(),
            steps.iter().map(|s| s.trajectory.duration_s()).sum::<f64>()
        ));
        // A move that nobody answers about within its time (and the executor's timeout) is
        // given up on.
        let total_s: f64 = moves.iter().map(|(_, t)| t.duration_s()).sum();
        let give_up = secs(target.now()) + opts.executor_timeout_s + 2.0 * total_s + 5.0;
        let mut last_state = secs(target.now());
        let mut last_progress = f64::NEG_INFINITY;
        contact_feedback = vec![None; moves.len()];
        let mut done_at: Option<f64> = None;
        let mut last_started = false;
        loop {
            if interrupted() {
                return Err(ExecError::Interrupted);
            }
            let now = secs(target.now());
            if now - last_beat >= BEAT_S {
                target.beat();
                last_beat = now;
            }
            if now > give_up {
                return Err(ExecError::NoAnswer(ids[sent - 1]));
            }
            let r = target.wait(Duration::from_secs_f64((last_beat + BEAT_S - now).clamp(0.001, BEAT_S)));
            report.invalid_messages += r.invalid;
            let now = secs(target.now());
            if let Some(s) = r.state {
                last_state = now;
                if opts.progress && now - last_progress >= 1.0 {
                    last_progress = now;
                    let what = ids.iter().position(|&i| i == s.header.trajectory_id).map_or("holding", |k| moves[k].0);
                    say(&format!("{what} {:>3.0} % | force {:5.1} N", s.path_s * 100.0, -s.wrench[2]));
                }
            }
            for ev in &r.events {
                if ev.kind == event_kind::OFFLINE {
                    if opts.on_lost == OnLost::End {
                        return Err(ExecError::Lost("shut down".into()));
                    }
                    say("the executor shut down; waiting for one to come back");
                    report.reconnects += 1;
                    continue 'session;
                }
                if stale.contains(&ev.header.trajectory_id) {
                    continue;
                }
                // The robot crept between the state the approach was planned from and its
                // arrival (it settles after a stop): plan the approach again from where it is.
                if ev.kind == event_kind::REJECTED
                    && ev.code == event_code::START_MISMATCH
                    && ev.header.trajectory_id == ids[0]
                    && first_step == 1
                    && start_retries < 3
                {
                    start_retries += 1;
                    say("the robot moved since its state was read; planning the approach again");
                    stale.extend(ids.iter().copied().filter(|&i| i != 0));
                    std::thread::sleep(Duration::from_millis(200));
                    continue 'session;
                }
                let k = ids.iter().position(|&i| i != 0 && i == ev.header.trajectory_id);
                check_event(ev, k.map(|k| moves[k].0), joints)?;
                let Some(k) = k else { continue };
                match ev.kind {
                    event_kind::ACCEPTED => {
                        acked += 1;
                        depth = ev.limit as usize;
                        if until == Until::Accepted && acked == moves.len() {
                            say(&format!("{} accepted", moves[k].0));
                            return Ok(report);
                        }
                    }
                    event_kind::STARTED => {
                        started += 1;
                        say(&format!("{} started", moves[k].0));
                        last_started |= k == moves.len() - 1;
                    }
                    event_kind::FINISHED if k == moves.len() - 1 => done_at = Some(now),
                    _ => {}
                }
            }
            // Room in the queue (fewer than `depth` waiting behind the running move) and in
            // the service's buffer: send the next moves.
            while sent < moves.len() && depth > 0 && sent - acked < window && sent < started.max(1) + depth {
                ids[sent] = target.send(&moves[sent].1).map_err(ExecError::Send)?;
                sent += 1;
            }
            for fb in r.feedback {
                if fb.flags & flags::MEASUREMENT != 0 {
                    // The patch is measured once the last move has ended the trial; an earlier
                    // one is another run's.
                    if last_started {
                        report.measurement = Some(TrialMeasurement::from_feedback(&fb));
                    }
                } else if let Some(k) = ids.iter().position(|&i| i != 0 && i == fb.header.trajectory_id)
                    && is_contact[k]
                {
                    contact_feedback[k] = Some(fb);
                }
            }
            if let Some(d) = done_at
                && (contact_feedback.iter().zip(&is_contact).all(|(f, c)| f.is_some() || !c) || now - d > 1.0)
                && (report.measurement.is_some() || now - d >= opts.await_measurement_s)
            {
                break 'session;
            }
            if now - last_state > SILENCE_S {
                if opts.on_lost == OnLost::End {
                    return Err(ExecError::Lost(format!("stopped answering for {SILENCE_S} s (killed?)")));
                }
                say("the executor stopped answering (killed?); waiting for one to come back");
                report.reconnects += 1;
                continue 'session;
            }
        }
    }
    // Contact figures over the contact moves, weighted by their durations.
    let got: Vec<&Feedback> = contact_feedback.iter().flatten().collect();
    let total_s: f64 = got.iter().map(|f| f.duration_s).sum();
    if total_s > 0.0 {
        let mean = |v: &dyn Fn(&Feedback) -> f64| got.iter().map(|f| v(f) * f.duration_s).sum::<f64>() / total_s;
        report.raster_s = total_s;
        report.force_mean_n = mean(&|f| f.force_mean_n);
        report.force_rms_error_n = mean(&|f| f.force_rms_error_n.powi(2)).sqrt();
        report.path_error_rms_m = mean(&|f| f.path_error_rms_m.powi(2)).sqrt();
        report.force_max_n = got.iter().map(|f| f.force_max_n).fold(0.0, f64::max);
        report.path_error_max_m = got.iter().map(|f| f.path_error_max_m).fold(0.0, f64::max);
        report.deadline_misses = got.iter().map(|f| f.deadline_misses).sum();
    }
    Ok(report)
}

/// A rejection of one of ours, or any fault, ends the run.
fn check_event(ev: &ExecutorEvent, ours: Option<&str>, joints: &[String]) -> Result<(), ExecError> {
    match ev.kind {
        event_kind::REJECTED if ours.is_some() => Err(ExecError::Rejected {
            name: ours.unwrap_or("move").to_string(),
            id: ev.header.trajectory_id,
            code: ev.code,
            reason: describe(ev, joints),
        }),
        event_kind::FAULT => Err(ExecError::Fault { code: ev.code, reason: describe(ev, joints) }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An executor that answers with its state until it accepts the first move, then dies
    /// (says nothing more). Its clock advances by each wait's timeout.
    struct DyingExecutor {
        t: Duration,
        sent: u64,
        pending: Vec<ExecutorEvent>,
    }

    impl MoveTarget for DyingExecutor {
        fn send(&mut self, _t: &JointTrajectory) -> Result<u64, SendError> {
            self.sent += 1;
            let mut ev = ExecutorEvent { kind: event_kind::ACCEPTED, limit: 4.0, ..ExecutorEvent::default() };
            ev.header.trajectory_id = self.sent;
            self.pending.push(ev);
            Ok(self.sent)
        }
        fn wait(&mut self, timeout: Duration) -> Received {
            self.t += timeout;
            let state = (self.sent == 0).then(|| RobotState {
                n_joints: 2,
                mode: Mode::Holding as u32,
                lease_owner: self.owner(),
                ..RobotState::default()
            });
            Received { state, events: std::mem::take(&mut self.pending), feedback: Vec::new(), invalid: 0 }
        }
        fn beat(&mut self) {}
        fn owner(&self) -> u64 {
            7
        }
        fn connected(&self) -> bool {
            true
        }
        fn now(&self) -> Duration {
            self.t
        }
    }

    fn run_until_lost(on_lost: OnLost) -> (Result<ExecReport, ExecError>, f64) {
        let mut target = DyingExecutor { t: Duration::ZERO, sent: 0, pending: Vec::new() };
        let lim = JointLimits { lower: -3.0, upper: 3.0, velocity: 1.0, acceleration: 5.0, effort: f64::INFINITY };
        let joints = ["a".to_string(), "b".to_string()];
        let opts = ExecOptions { executor_timeout_s: 15.0, progress: false, await_measurement_s: 0.0, on_lost };
        let r = run_moves(
            &mut target,
            &joints,
            &[lim, lim],
            &Approach::To(vec![0.5, -0.5], 0.5),
            &[],
            Until::Finished,
            opts,
            &|| false,
            &mut |_| {},
        );
        (r, target.t.as_secs_f64())
    }

    #[test]
    fn a_lost_executor_ends_the_run_at_once_only_when_asked() {
        // End: the run ends as soon as the silence counts as a loss.
        let (r, t) = run_until_lost(OnLost::End);
        assert!(matches!(&r, Err(ExecError::Lost(why)) if why.contains("stopped answering")), "{r:?}");
        assert!(t > SILENCE_S && t < SILENCE_S + 1.0, "{t}");
        assert!(r.unwrap_err().to_string().contains("during the run"));
        // WaitForAnother: it waits the executor timeout for another one, then gives up.
        let (r, t) = run_until_lost(OnLost::WaitForAnother);
        assert!(matches!(&r, Err(ExecError::NoExecutor(_))), "{r:?}");
        assert!(t > SILENCE_S + 15.0, "{t}");
    }
}
