//! The move-sequence runner: a sequence of moves with process parameters, run on the
//! executor behind a [`Link`] after a joint-space approach from wherever the robot is, with
//! heartbeats, progress, validation of everything received, and recovery when the executor
//! goes away and comes back.
//!
//! The sequence: read the robot's state; send a joint-space approach (start policy *now*, with
//! free-motion parameters attached) from where the robot is to the first move's start, then
//! the moves, all queued, each with the parameters that travel with it (the executor applies
//! them in the cycle the move starts). All moves are sent up front — as many as the
//! executor's queue holds (its depth comes with the approach's ACCEPTED event), the rest as
//! moves start — so nothing depends on when the planner runs. The executor's feedback for the
//! contact moves becomes the report. If the executor stops answering (killed), the runner says
//! so, waits for one to come back, and starts over from where that one's robot is.

use std::time::{Duration, Instant};

use serde::Serialize;
use shared::msg::{
    ExecutorEvent, Feedback, Mode, ProcessParams, RobotState, StartPolicy, TrajectoryFile, event_code, event_kind,
};

use super::{Link, describe};
use crate::job::{MoveError, TrialMeasurement, joint_move};

/// Why a run on the executor failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ExecError {
    /// No executor answered in time.
    NoExecutor(String),
    /// The executor refused a trajectory or parameters (the reason in words).
    Rejected(String),
    /// A fault stopped the robot.
    Fault(String),
    /// Planning a connecting move failed.
    Plan(MoveError),
    /// Interrupted by a signal.
    Interrupted,
}

impl core::fmt::Display for ExecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NoExecutor(e) => write!(f, "no executor: {e}"),
            Self::Rejected(e) => write!(f, "executor rejected: {e}"),
            Self::Fault(e) => write!(f, "executor fault: {e}"),
            Self::Plan(e) => write!(f, "{e}"),
            Self::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl core::error::Error for ExecError {}

/// The figures of an executed job.
#[derive(Debug, Clone, Serialize)]
pub struct ExecReport {
    /// Approach duration (s).
    pub approach_s: f64,
    /// Raster duration as executed (s).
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
    /// Missed deadlines of the loop during the raster.
    pub deadline_misses: u64,
    /// Executor restarts survived.
    pub reconnects: usize,
    /// Invalid messages received and dropped.
    pub invalid_messages: usize,
    /// The measured outcome of the trial, when the executor simulates a process
    /// (`[sim] process`) and it arrived in time.
    pub measurement: Option<TrialMeasurement>,
}

/// How long to wait for things.
#[derive(Debug, Clone, Copy)]
pub struct ExecOptions {
    /// For an executor to appear, or to come back after it went away (s).
    pub executor_timeout_s: f64,
    /// Print progress lines.
    pub progress: bool,
    /// After the retreat, wait this long (s) for the measurement of the trial (0: do not
    /// wait; a simulated process measures within a fraction of a second).
    pub await_measurement_s: f64,
}

/// One move after the approach, with the parameters that travel with it (applied when it
/// starts).
#[derive(Debug, Clone)]
pub struct Step {
    /// What it is ("descent", "raster", "pass 3", ...).
    pub name: String,
    /// The move.
    pub trajectory: TrajectoryFile,
    /// Parameters applied when it starts (`None`: keep the ones in force).
    pub params: Option<ProcessParams>,
}

/// Runs `steps` on `cell`'s executor behind `link`, after a joint-space approach from wherever
/// the robot is to `q_start` (the first step's start). The report's contact figures aggregate the
/// steps that start impedance parameters (duration-weighted means, maxima, sums); the
/// measurement is the one that arrives after the last step started. `interrupted()` is polled.
pub fn run_moves(
    cell: &shared::config::Cell,
    q_start: &[f64],
    steps: &[Step],
    link: &mut Link,
    opts: ExecOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<ExecReport, ExecError> {
    let e = &cell.ensemble;
    let names: Vec<String> = e.joint_names().to_vec();
    let vmax: Vec<f64> = e.limits().iter().map(|l| l.velocity).collect();
    let mut report = ExecReport {
        approach_s: 0.0,
        raster_s: 0.0,
        force_mean_n: 0.0,
        force_max_n: 0.0,
        force_rms_error_n: 0.0,
        force_setpoint_n: steps.iter().filter_map(|s| s.params).find(|p| p.is_trial_contact()).map_or(0.0, |p| p.normal_force_n),
        path_error_max_m: 0.0,
        path_error_rms_m: 0.0,
        deadline_misses: 0,
        reconnects: 0,
        invalid_messages: 0,
        measurement: None,
    };
    let say = |s: &str| {
        if opts.progress {
            eprintln!("  {s}");
        }
    };
    let is_contact: Vec<bool> = steps.iter().map(|s| s.params.is_some_and(|p| p.is_trial_contact())).collect();
    let mut contact_feedback: Vec<Option<Feedback>>;
    // Trajectories of an abandoned attempt: their late events are ignored.
    let mut stale: Vec<u64> = Vec::new();
    let mut start_retries = 0;
    'session: loop {
        // Wait for an executor and its state.
        let mut deadline = Instant::now() + Duration::from_secs_f64(opts.executor_timeout_s);
        let mut waiting_for_other = false;
        let mut state: Option<RobotState> = None;
        let mut last_beat = Instant::now() - Duration::from_secs(1);
        while state.is_none() {
            if interrupted() {
                return Err(ExecError::Interrupted);
            }
            if Instant::now() > deadline {
                return Err(ExecError::NoExecutor(format!(
                    "none answered within {:.0} s (start one with `executor`, or let `planner run` start it)",
                    opts.executor_timeout_s
                )));
            }
            if last_beat.elapsed() >= Duration::from_millis(100) {
                link.beat();
                last_beat = Instant::now();
            }
            let r = link.poll();
            report.invalid_messages += r.invalid;
            if let Some(s) = r.state
                && link.executors() > 0
                && s.n_joints as usize == e.dof()
            {
                // Someone else's motion (a `planner send`, or what a killed planner left
                // queued) runs to its end or stop first: our approach starts from rest.
                if matches!(Mode::from_u32(s.mode), Some(Mode::Following | Mode::Stopping)) {
                    if !waiting_for_other {
                        say("the executor is running another trajectory; waiting for it to end");
                        waiting_for_other = true;
                    }
                    deadline = Instant::now() + Duration::from_secs_f64(opts.executor_timeout_s);
                } else {
                    state = Some(s);
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let st = state.unwrap();
        if st.mode == Mode::Fault as u32 {
            say("the executor holds after a fault; a new trajectory clears it");
        }
        let q_now: Vec<f64> = st.q[..e.dof()].to_vec();
        let approach = joint_move(&q_now, q_start, &vmax, &names).map_err(ExecError::Plan)?;
        report.approach_s = approach.duration_s + steps.first().map_or(0.0, |s| s.trajectory.duration_s);
        // The sequence; each waits in the executor's queue until the one before it ends and
        // carries the parameters that apply when it starts (the executor's clock, not ours).
        // The approach goes first; its ACCEPTED event gives the queue depth, and then the
        // rest go as long as fewer than `depth` wait and at most the service's buffer is
        // unacknowledged (a full buffer would block the send).
        let free = ProcessParams::free();
        let mut moves: Vec<(&str, TrajectoryFile, StartPolicy)> =
            vec![("approach", approach.clone().with_params(Some(&free)), StartPolicy::Now)];
        moves.extend(
            steps.iter().map(|s| (s.name.as_str(), s.trajectory.clone().with_params(s.params.as_ref()), StartPolicy::Queued)),
        );
        let window = shared::ipc::service::TRAJECTORY.1.buffer;
        let (mut depth, mut sent, mut acked, mut started) = (0usize, 0usize, 0usize, 0usize);
        let mut ids = vec![0u64; moves.len()];
        ids[0] = link.send_trajectory(&moves[0].1, moves[0].2).map_err(ExecError::Rejected)?;
        sent += 1;
        say(&format!(
            "approach {:.1} s, then {} moves, {:.1} s",
            approach.duration_s,
            steps.len(),
            steps.iter().map(|s| s.trajectory.duration_s).sum::<f64>()
        ));
        let mut last_state = Instant::now();
        let mut last_progress = Instant::now();
        contact_feedback = vec![None; steps.len()];
        let mut done_at: Option<Instant> = None;
        let mut last_started = false;
        loop {
            if interrupted() {
                return Err(ExecError::Interrupted);
            }
            if last_beat.elapsed() >= Duration::from_millis(100) {
                link.beat();
                last_beat = Instant::now();
            }
            let r = link.poll();
            report.invalid_messages += r.invalid;
            if let Some(s) = r.state {
                last_state = Instant::now();
                if opts.progress && last_progress.elapsed() >= Duration::from_millis(1000) {
                    last_progress = Instant::now();
                    let what = ids.iter().position(|&i| i == s.header.trajectory_id).map_or("holding", |k| moves[k].0);
                    say(&format!("{what} {:>3.0} % | force {:5.1} N", s.path_s * 100.0, -s.wrench[2]));
                }
            }
            for ev in &r.events {
                if ev.kind == event_kind::OFFLINE {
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
                    && start_retries < 3
                {
                    start_retries += 1;
                    say("the robot moved since its state was read; planning the approach again");
                    stale.extend(ids.iter().copied().filter(|&i| i != 0));
                    std::thread::sleep(Duration::from_millis(200));
                    continue 'session;
                }
                handle_event(ev, &names)?;
                let Some(k) = ids.iter().position(|&i| i != 0 && i == ev.header.trajectory_id) else { continue };
                match ev.kind {
                    event_kind::ACCEPTED => {
                        acked += 1;
                        depth = ev.limit as usize;
                    }
                    event_kind::STARTED => {
                        started += 1;
                        say(&format!("{} started", moves[k].0));
                        last_started |= k == moves.len() - 1;
                    }
                    event_kind::FINISHED if k == moves.len() - 1 => done_at = Some(Instant::now()),
                    _ => {}
                }
            }
            // Room in the queue (fewer than `depth` waiting behind the running move) and in
            // the service's buffer: send the next moves.
            while sent < moves.len() && depth > 0 && sent - acked < window && sent < started.max(1) + depth {
                ids[sent] = link.send_trajectory(&moves[sent].1, moves[sent].2).map_err(ExecError::Rejected)?;
                sent += 1;
            }
            for fb in r.feedback {
                if fb.flags & shared::msg::flags::MEASUREMENT != 0 {
                    // The patch is measured once the last move has ended the trial; an earlier
                    // one is another run's.
                    if last_started {
                        report.measurement = Some(TrialMeasurement::from_feedback(&fb));
                    }
                } else if let Some(k) = ids.iter().position(|&i| i != 0 && i == fb.header.trajectory_id)
                    && k >= 1
                    && is_contact[k - 1]
                {
                    contact_feedback[k - 1] = Some(fb);
                }
            }
            if let Some(d) = done_at
                && (contact_feedback.iter().zip(&is_contact).all(|(f, c)| f.is_some() || !c)
                    || d.elapsed() > Duration::from_secs(1))
                && (report.measurement.is_some() || d.elapsed().as_secs_f64() >= opts.await_measurement_s)
            {
                break 'session;
            }
            if last_state.elapsed() > Duration::from_secs(2) {
                say("the executor stopped answering (killed?); waiting for one to come back");
                report.reconnects += 1;
                continue 'session;
            }
            std::thread::sleep(Duration::from_millis(2));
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

fn handle_event(ev: &ExecutorEvent, names: &[String]) -> Result<(), ExecError> {
    match ev.kind {
        event_kind::REJECTED => {
            Err(ExecError::Rejected(format!("trajectory {:#x}: {}", ev.header.trajectory_id, describe(ev, names))))
        }
        event_kind::FAULT => Err(ExecError::Fault(describe(ev, names))),
        _ => Ok(()),
    }
}
