//! One learning trial on the cell: the learner proposes a point x, the job turns it into
//! moves with process parameters ([`plan_trial`]), the link runs them on the executor, and
//! the cell's measurement becomes the constraint values ([`super::ProcessProblem::constraints`]).
//!
//! - Sanding, x = (v, f_n, k_z, k_xy): PROCESS_MODEL.md §5.3's schedule on the arm
//!   (`[learn.sanding.trial]`) — `passes` strokes of `stroke_m` along one line over the patch,
//!   alternately forward and back, at the feed v·V_ref, with f_n, stiffness (k_xy, k_xy, k_z)
//!   and the spindle at `tool_rpm`; between strokes the tool lifts 30 mm and waits `above_s`
//!   (free parameters of the same trial: the patch stays and cools; the executor fits the
//!   P1200 sheet for passes 4–6). Back-to-back strokes without the pause heat the surface far
//!   beyond the schedule the model is calibrated on (at 1 N, 2.5 mm/s: 155–165 °C against
//!   90–97 °C), which leaves ~1 % of the box feasible.
//! - Scrubbing, x = (v, f_n, k_x, f_x, A_x) (`[learn.scrubbing.trial]`): one zig-zag of
//!   `lines` strokes of `stroke_m` across `across_m` over the stain, at v·V_ref, with f_n,
//!   stiffness (k_x, k_x, k_z) and the force oscillation A_x·sin(2π f_x t) along the tool's x.
//!
//! Each trial carries a new `trial_id`; the executor simulating the process gives it a fresh
//! patch and measures it when the trial's parameters go free.
//!
//! Owns: turning a point into a trial and a measurement into a record. Execution is the
//! link's; the physics is the executor's.

use serde::{Deserialize, Serialize};
use shared::msg::{Feedback, ProcessParams};

use super::moves::{FreeMoves, connecting_moves, spline_move};
use super::problem::{ProcessPoint, ProcessProblem};
use super::{Job, JobError, plan_raster};
use crate::link::Step;
use crate::trajectory::JointTrajectory;

/// First trial id (the ids of a run are consecutive from here).
pub const FIRST_TRIAL: u64 = 1000;

/// What the cell's sensors measured on the part after a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

/// One trial as run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Trial id sent with the parameters.
    pub trial_id: u64,
    /// The point.
    pub point: Vec<f64>,
    /// Feed along the strokes (m/s).
    pub feed_mps: f64,
    /// What the cell measured.
    pub measurement: TrialMeasurement,
    /// Mean normal force in contact (N).
    pub force_mean_n: f64,
    /// Raster duration as executed (s, loop time).
    pub raster_s: f64,
    /// The constraint values given to the learner.
    pub g: Vec<f64>,
    /// Why the executor stopped the trial, when a fault did (then the trial counts as
    /// infeasible and nothing was measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
}

/// The job of one trial of `problem` at `x` (module docs), from `base`'s cell and timing: its
/// raster (for sanding one stroke) and contact parameters.
pub fn trial_job(base: &Job, problem: &ProcessProblem, x: &[f64], trial_id: u64) -> Result<Job, JobError> {
    let point = problem.point(x).ok_or_else(|| {
        JobError::Config(format!("a {} point has {} values, not {}", problem.process, problem.names.len(), x.len()))
    })?;
    let mut job = base.clone();
    let c = &mut job.config;
    c.raster.standoff_m = 0.0;
    match point {
        ProcessPoint::Sanding(p) => {
            let t = &c.learn.sanding.trial;
            c.raster.width_m = t.stroke_m;
            c.raster.height_m = 0.0;
            c.raster.passes = 1;
            c.raster.step_m = 0.001;
            c.timing.tool_speed_mps = p.v * problem.v_ref_mps;
            c.process.normal_force_n = p.normal_force_n;
            c.process.stiffness_n_per_m = [p.k_xy_n_per_m, p.k_xy_n_per_m, p.k_z_n_per_m];
            c.process.osc_amp_n = [0.0; 2];
            c.process.osc_freq_hz = [0.0; 2];
            c.process.tool_rpm = t.tool_rpm;
        }
        ProcessPoint::Scrubbing(p) => {
            let t = &c.learn.scrubbing.trial;
            c.raster.width_m = t.stroke_m;
            c.raster.height_m = t.across_m;
            c.raster.passes = t.lines;
            c.raster.step_m = 0.001;
            c.timing.tool_speed_mps = p.v * problem.v_ref_mps;
            c.process.normal_force_n = p.normal_force_n;
            c.process.stiffness_n_per_m = [p.k_x_n_per_m, p.k_x_n_per_m, t.k_z_n_per_m];
            c.process.osc_amp_n = [p.osc_amp_n, 0.0];
            c.process.osc_freq_hz = [p.osc_freq_hz, 0.0];
            c.process.tool_rpm = 0.0;
        }
    }
    c.process.trial_id = Some(trial_id);
    // The point must make parameters the executor accepts.
    c.process.check().map_err(|e| JobError::Config(format!("trial {trial_id} at {x:?}: {e}")))?;
    Ok(job)
}

/// A trial ready to run: its job, where the approach must end, and the moves after it.
#[derive(Debug, Clone)]
pub struct TrialPlan {
    /// The trial's job (cell, raster, contact parameters).
    pub job: Job,
    /// The configuration the approach goes to (30 mm above the first contact).
    pub q_start: Vec<f64>,
    /// The moves after the approach, with their parameters.
    pub steps: Vec<Step>,
    /// The trial's free moves (the approach is planned with them when the robot's
    /// configuration is known).
    pub free: std::sync::Arc<FreeMoves>,
}

/// Plans one trial of `problem` at `x` (module docs): for sanding, a descent onto the line,
/// then the strokes, each but the last followed by a lift of 30 mm, the wait there and the
/// descent back (one move, free parameters of the same trial: the patch stays and cools), and
/// a retreat ending the trial; for scrubbing, a descent, the raster in contact and the
/// retreat.
pub fn plan_trial(base: &Job, problem: &ProcessProblem, x: &[f64], trial_id: u64) -> Result<TrialPlan, JobError> {
    let job = trial_job(base, problem, x, trial_id)?;
    let raster = plan_raster(&job, |_| {})?.trajectory;
    let free = std::sync::Arc::new(FreeMoves::of_job(&job)?);
    let conn = connecting_moves(&job, &raster, &free)?;
    let contact = job.config.process.params();
    let end = ProcessParams::free();
    let mut lifted = ProcessParams::free();
    lifted.header.trial_id = trial_id;
    let step = |name: String, trajectory: &JointTrajectory, params: Option<ProcessParams>| {
        Step::new(name, trajectory.clone().with_params(params))
    };
    let steps = match problem.process {
        shared::process::ProcessKind::Scrubbing => vec![
            step("descent".into(), &conn.descend, None),
            step("raster".into(), &raster, Some(contact)),
            step("retreat".into(), &conn.retreat, Some(end)),
        ],
        shared::process::ProcessKind::Sanding => {
            let t = &job.config.learn.sanding.trial;
            let e = &job.cell.ensemble;
            let (names, limits) = (e.joint_names(), e.limits());
            let plan = |ctrl: &[&[f64]], s: f64| spline_move(ctrl, s, limits, names);
            let (q0, q1) = (conn.descend.end_q(), conn.retreat.start_q());
            let (q0, q1) = (&q0[..], &q1[..]);
            let (a0, a1) = (&conn.q_above_start[..], &conn.q_above_end[..]);
            let back = raster.reversed();
            let descent = plan(&[a0, a0, q0, q0], t.descent_s)?;
            // Up 30 mm, `above_s` there, down again onto the same end of the line: eight equal
            // spans, two rising, four held, two falling.
            let over_end = plan(&[q1, q1, a1, a1, a1, a1, a1, a1, a1, q1, q1], 2.0 * t.above_s)?;
            let over_start = plan(&[q0, q0, a0, a0, a0, a0, a0, a0, a0, q0, q0], 2.0 * t.above_s)?;
            for (name, mv) in
                [("the descent", &descent), ("the lift at the line's end", &over_end), ("the lift at its start", &over_start)]
            {
                free.check(mv, name)?;
            }
            let mut steps = vec![step("descent".into(), &descent, None)];
            for k in 0..t.passes {
                let (n, forward) = (k + 1, k % 2 == 0);
                steps.push(step(format!("pass {n}"), if forward { &raster } else { &back }, Some(contact)));
                if k + 1 < t.passes {
                    steps.push(step(format!("above {n}"), if forward { &over_end } else { &over_start }, Some(lifted)));
                } else {
                    let up = if forward { conn.retreat.clone() } else { conn.descend.reversed() };
                    steps.push(step("retreat".into(), &up, Some(end)));
                }
            }
            steps
        }
    };
    Ok(TrialPlan { job, q_start: conn.q_above_start, steps, free })
}
