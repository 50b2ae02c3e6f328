//! Running a planned job on the executor over iceoryx2: approach, raster in contact,
//! retreat, with heartbeats, progress, validation of everything received, and recovery when
//! the executor goes away and comes back.
//!
//! The sequence: read the robot's state; send free-motion parameters and a joint-space
//! approach (start policy *now*) from where the robot is to the raster's first point; queue the
//! raster; when the raster starts, switch to the job's contact parameters and queue a retreat
//! (30 mm back along the part normal); when the retreat starts, switch back to free motion.
//! The executor's feedback for the raster becomes the report. If the executor stops
//! answering (killed), the planner says so, waits for one to come back, and starts over from
//! where that one's robot is.

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::Serialize;
use shared::ik::{EnsembleIk, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::msg::{
    ExecutorEvent, Feedback, Mode, ProcessParams, RobotState, StartPolicy, TrajectoryFile, event_code, event_kind, params_mode,
};
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

use crate::job::Job;
use crate::link::{Link, describe};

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
    Plan(String),
    /// Interrupted by a signal.
    Interrupted,
}

impl core::fmt::Display for ExecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NoExecutor(e) => write!(f, "no executor: {e}"),
            Self::Rejected(e) => write!(f, "executor rejected: {e}"),
            Self::Fault(e) => write!(f, "executor fault: {e}"),
            Self::Plan(e) => write!(f, "planning a connecting move: {e}"),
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

/// What the cell's sensors measured on the part after a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct TrialMeasurement {
    /// The trial.
    pub trial_id: u64,
    /// Roughness Ra before (m).
    pub ra_before_m: f64,
    /// Roughness Ra after (m).
    pub ra_after_m: f64,
    /// Highest surface temperature (°C).
    pub peak_temperature_c: f64,
    /// Fraction of the stain removed.
    pub cleaned_fraction: f64,
    /// Fraction of the patch damaged.
    pub damaged_fraction: f64,
    /// The surface burnt.
    pub burnt: bool,
    /// The part was damaged.
    pub damaged: bool,
}

impl TrialMeasurement {
    /// From a measurement feedback message.
    pub fn from_feedback(fb: &Feedback) -> TrialMeasurement {
        use shared::msg::flags;
        TrialMeasurement {
            trial_id: fb.header.trial_id,
            ra_before_m: fb.ra_before_m,
            ra_after_m: fb.ra_after_m,
            peak_temperature_c: fb.peak_temperature_c,
            cleaned_fraction: fb.cleaned_fraction,
            damaged_fraction: fb.damaged_fraction,
            burnt: fb.flags & flags::BURN != 0,
            damaged: fb.flags & flags::DAMAGE != 0,
        }
    }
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

/// A straight joint-space move from `a` to `b`, quintic in time, under half the speed limits.
pub fn joint_move(a: &[f64], b: &[f64], vmax: &[f64], names: &[String]) -> Result<TrajectoryFile, ExecError> {
    joint_move_at(a, b, vmax, 0.5, names)
}

/// [`joint_move`] under `fraction` of the speed limits.
pub fn joint_move_at(a: &[f64], b: &[f64], vmax: &[f64], fraction: f64, names: &[String]) -> Result<TrajectoryFile, ExecError> {
    let n = a.len();
    let m = 6;
    let ctrl: Vec<f64> = (0..m).flat_map(|i| (0..n).map(move |j| a[j] + (b[j] - a[j]) * i as f64 / (m - 1) as f64)).collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, m), ctrl).map_err(|e| ExecError::Plan(e.to_string()))?;
    let half: Vec<f64> = vmax.iter().map(|v| fraction * v).collect();
    let t =
        min_duration(&sp, TimeProfile::Quintic, &half, &vec![f64::INFINITY; n]).map_err(|e| ExecError::Plan(e.to_string()))?;
    let timing = TimeScaling::new(TimeProfile::Quintic, t.max(0.5)).map_err(|e| ExecError::Plan(e.to_string()))?;
    Ok(TrajectoryFile::from_spline(&sp, names, timing, StartPolicy::Now))
}

fn q_at(file: &TrajectoryFile, s: f64) -> Vec<f64> {
    let (sp, _, _, _) = file.to_parts().expect("a planned trajectory converts");
    let mut q = vec![0.0; sp.dim()];
    sp.position(s, &mut q);
    q
}

/// The moves around a raster: a descent from 30 mm above its first point along the part
/// normal, and a retreat to 30 mm above its last.
#[derive(Debug, Clone)]
pub struct Connecting {
    /// The configuration 30 mm above the raster's first point (where the approach ends).
    pub q_above_start: Vec<f64>,
    /// The configuration 30 mm above its last point (where the retreat ends).
    pub q_above_end: Vec<f64>,
    /// From there onto the raster's first point.
    pub descend: TrajectoryFile,
    /// From the raster's last point 30 mm up.
    pub retreat: TrajectoryFile,
}

/// The descent onto `raster` and the retreat from it (IK of the lifted end poses, joint moves
/// under half the speed limits).
pub fn connecting_moves(job: &Job, raster: &TrajectoryFile) -> Result<Connecting, ExecError> {
    let cell = &job.cell;
    let e = &cell.ensemble;
    let names: Vec<String> = e.joint_names().to_vec();
    let vmax: Vec<f64> = e.limits().iter().map(|l| l.velocity).collect();
    let lift = |q: &[f64]| -> Result<Vec<f64>, ExecError> {
        let mut scratch = e.scratch();
        e.update(q, &mut scratch).map_err(|err| ExecError::Plan(err.to_string()))?;
        let lifted = nalgebra::Translation3::new(0.0, 0.0, 0.03) * e.relative_pose(&scratch, cell.tool, cell.part);
        let mut ik = EnsembleIk::new(e, IkSettings { max_restarts: 0, max_iterations: 200, ..IkSettings::default() })
            .map_err(|err| ExecError::Plan(err.to_string()))?;
        let target = RelativeTarget {
            frame: cell.tool,
            reference: cell.part,
            point: Vector3::zeros(),
            target: PoseTarget {
                pose: lifted,
                position: PositionMatch::Exact,
                orientation: OrientationMatch::Axis { axis: [0.0, 0.0, 1.0] },
            },
        };
        let mut out = vec![0.0; e.dof()];
        ik.solve(&[target], q, &mut out).map_err(|err| ExecError::Plan(format!("lifting off the surface: {err}")))?;
        Ok(out)
    };
    let q_start = q_at(raster, 0.0);
    let q_end = q_at(raster, 1.0);
    let q_above_start = lift(&q_start)?;
    let q_above_end = lift(&q_end)?;
    let descend = joint_move(&q_above_start, &q_start, &vmax, &names)?;
    let retreat = joint_move(&q_end, &q_above_end, &vmax, &names)?;
    Ok(Connecting { q_above_start, q_above_end, descend, retreat })
}

/// One move after the approach, with the parameters to send when it starts.
#[derive(Debug, Clone)]
pub struct Step {
    /// What it is ("descent", "raster", "pass 3", ...).
    pub name: String,
    /// The move.
    pub trajectory: TrajectoryFile,
    /// Parameters sent when it starts (`None`: keep the ones in force).
    pub params: Option<ProcessParams>,
}

/// A joint-space move on a cubic B-spline with control points `ctrl` (uniform clamped knots,
/// linear in time) lasting `duration_s`, or longer where half the speed limits `vmax` need
/// it. Repeating the first and last point twice starts and ends at rest; four equal points
/// in a row hold that configuration for one span.
pub fn spline_move(ctrl: &[&[f64]], duration_s: f64, vmax: &[f64], names: &[String]) -> Result<TrajectoryFile, ExecError> {
    let n = vmax.len();
    let flat: Vec<f64> = ctrl.iter().flat_map(|q| q.iter().copied()).collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, ctrl.len()), flat).map_err(|e| ExecError::Plan(e.to_string()))?;
    let half: Vec<f64> = vmax.iter().map(|v| 0.5 * v).collect();
    let t = min_duration(&sp, TimeProfile::Linear, &half, &vec![f64::INFINITY; n]).map_err(|e| ExecError::Plan(e.to_string()))?;
    let timing = TimeScaling::new(TimeProfile::Linear, t.max(duration_s)).map_err(|e| ExecError::Plan(e.to_string()))?;
    Ok(TrajectoryFile::from_spline(&sp, names, timing, StartPolicy::Queued))
}

/// Runs `planned` on the executor reachable through `link`: approach, descent, the raster with
/// the job's contact parameters, retreat. `interrupted()` is polled.
pub fn execute(
    job: &Job,
    raster: &TrajectoryFile,
    link: &mut Link,
    opts: ExecOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<ExecReport, ExecError> {
    let Connecting { q_above_start, descend, retreat, .. } = connecting_moves(job, raster)?;
    let steps = [
        Step { name: "descent".into(), trajectory: descend, params: None },
        Step { name: "raster".into(), trajectory: raster.clone(), params: Some(job.config.process.params()) },
        Step { name: "retreat".into(), trajectory: retreat, params: Some(ProcessParams::free()) },
    ];
    execute_steps(job, &q_above_start, &steps, link, opts, interrupted)
}

/// Runs `steps` on the executor behind `link`, after a joint-space approach from wherever the
/// robot is to `q_start` (the first step's start). The report's contact figures aggregate the
/// steps that start impedance parameters (duration-weighted means, maxima, sums); the
/// measurement is the one that arrives after the last step started. `interrupted()` is polled.
pub fn execute_steps(
    job: &Job,
    q_start: &[f64],
    steps: &[Step],
    link: &mut Link,
    opts: ExecOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<ExecReport, ExecError> {
    let cell = &job.cell;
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
        let approach = joint_move(&q_now, q_start, &vmax, &names)?;
        report.approach_s = approach.duration_s + steps.first().map_or(0.0, |s| s.trajectory.duration_s);
        // The sequence; each waits in the executor's queue until the one before it ends. The
        // queue holds one, so move k + 1 is sent when move k starts (leaves the queue); a
        // move's parameters are sent when it starts.
        let free = ProcessParams::free();
        let mut moves: Vec<(&str, &TrajectoryFile, StartPolicy, Option<ProcessParams>)> =
            vec![("approach", &approach, StartPolicy::Now, None)];
        moves.extend(steps.iter().map(|s| (s.name.as_str(), &s.trajectory, StartPolicy::Queued, s.params)));
        link.send_params(free).map_err(ExecError::Rejected)?;
        let mut ids = vec![0u64; moves.len()];
        for k in 0..moves.len().min(2) {
            ids[k] = link.send_trajectory(moves[k].1, moves[k].2).map_err(ExecError::Rejected)?;
        }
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
                    event_kind::STARTED => {
                        if let Some(p) = moves[k].3 {
                            link.send_params(p).map_err(ExecError::Rejected)?;
                        }
                        // Move k left the queue: the next may wait there now.
                        if k >= 1 && k + 1 < moves.len() {
                            ids[k + 1] = link.send_trajectory(moves[k + 1].1, moves[k + 1].2).map_err(ExecError::Rejected)?;
                        }
                        say(&format!("{} started", moves[k].0));
                        last_started |= k == moves.len() - 1;
                    }
                    event_kind::FINISHED if k == moves.len() - 1 => done_at = Some(Instant::now()),
                    _ => {}
                }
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

/// The job's contact parameters, from the `[process]` table.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessConfig {
    /// Normal force set point (N).
    pub normal_force_n: f64,
    /// Cartesian stiffness x, y, z (N/m).
    pub stiffness_n_per_m: [f64; 3],
    /// Damping ratio for the 2 kg virtual mass of the admittance.
    pub damping_ratio: f64,
    /// Force oscillation amplitude x, y (N).
    pub osc_amp_n: [f64; 2],
    /// Force oscillation frequency x, y (Hz).
    pub osc_freq_hz: [f64; 2],
    /// Spindle speed (rpm).
    pub tool_rpm: f64,
    /// The trial these parameters belong to (set by the learner; 1 for a job).
    #[serde(skip)]
    pub trial_id: Option<u64>,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        ProcessConfig {
            normal_force_n: 10.0,
            stiffness_n_per_m: [1500.0, 1500.0, 400.0],
            damping_ratio: 1.5,
            osc_amp_n: [0.0; 2],
            osc_freq_hz: [0.0; 2],
            tool_rpm: 6000.0,
            trial_id: None,
        }
    }
}

impl ProcessConfig {
    /// As wire parameters (trial `trial_id`, default 1).
    pub fn params(&self) -> ProcessParams {
        let mut p =
            ProcessParams { mode: params_mode::IMPEDANCE, normal_force_n: self.normal_force_n, ..ProcessParams::default() };
        for i in 0..3 {
            p.stiffness[i] = self.stiffness_n_per_m[i];
            p.damping[i] = 2.0 * self.damping_ratio * (self.stiffness_n_per_m[i] * 2.0).sqrt();
        }
        p.osc_amp_n = self.osc_amp_n;
        p.osc_freq_hz = self.osc_freq_hz;
        p.tool_rpm = self.tool_rpm;
        p.header.trial_id = self.trial_id.unwrap_or(1);
        p
    }
}
