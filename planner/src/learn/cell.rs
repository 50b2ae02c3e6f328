//! The closed loop: every experiment is a trial run by the executor's controller on its
//! simulated cell — across processes (`planner learn --closed-loop sanding|scrubbing`, and the
//! main job) or in this process on the same controller and simulator ([`CellTrials`], for
//! dense grids and scored learner runs: `planner learn --sim-process NAME`).
//!
//! For each point x the learner proposes, the planner plans the trial ([`plan_trial`]):
//! - sanding, x = (v, f_n, k_z, k_xy): PROCESS_MODEL.md §5.3's schedule on the arm — six
//!   18 mm passes along one line over the patch, alternately forward and back, at the feed
//!   v·V_ref, with f_n, stiffness (k_xy, k_xy, k_z) and the spindle at 6000 rpm; between
//!   passes the tool lifts 30 mm and waits 2 s (free parameters of the same trial: the patch
//!   stays and cools; the executor fits the P1200 sheet for passes 4–6). Back-to-back passes
//!   without the pause heat the surface far beyond the schedule the model is calibrated on
//!   (at 1 N, 2.5 mm/s: 155–165 °C against 90–97 °C), which leaves ~1 % of the box feasible;
//! - scrubbing, x = (v, f_n, k_x, f_x, A_x): the reference trial's four 49.5 mm strokes twice
//!   over the stain, as one zig-zag of eight lines across the same 22.5 mm, at v·V_ref, with
//!   f_n, stiffness (k_x, k_x, 2000 N/m) and the force oscillation A_x·sin(2π f_x t) along
//!   the tool's x;
//!
//! and runs it with the trial's ProcessParams (a new `trial_id`) after an approach. The
//! executor gives each trial a fresh patch (`--sim-process`), measures it when the trial ends
//! and sends the measurement back as Feedback (Ra, peak temperature, burn; or cleaned and
//! damaged fractions), which becomes the constraint values of [`super::process`]
//! ([`constraints`]).
//!
//! Owns: turning a point into a trial and a measurement into constraint values. Planning,
//! execution and the method are [`crate::job`]'s, [`crate::execute`]'s and
//! [`super::learner`]'s; the physics is the executor's.

use serde::{Deserialize, Serialize};

use executor::config::ExecutorConfig;
use executor::driver::process::scrubbing::ScrubbingConfig;
use executor::offline::{Move, OfflineCell};
use shared::msg::{ProcessParams, StartPolicy, Trajectory, TrajectoryFile};

use super::process::{Process, ProcessProblem, Trials};
use super::{LearnError, Oracle, Outcome};
use crate::execute::{ExecOptions, Step, TrialMeasurement, connecting_moves, execute_steps, joint_move, spline_move};
use crate::job::{Job, plan_raster};
use crate::link::Link;

/// Stroke length over the patch (m): x from 3 to 21 mm of the 24 mm sanding patch, the
/// reference schedule's pass (PROCESS_MODEL.md §5.3).
pub const STROKE_M: f64 = 0.018;
/// Sanding passes per trial, alternately forward and back along one line (§5.3).
pub const PASSES: usize = 6;
/// Time 30 mm above the part between sanding passes (s; §5.3's 2 s: the patch cools).
pub const ABOVE_S: f64 = 2.0;
/// Duration of the first descent onto the line (s).
pub const DESCENT_S: f64 = 1.5;
/// First trial id (the ids of a run are consecutive from here).
pub const FIRST_TRIAL: u64 = 1000;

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
}

/// The constraint values of `problem` from a cell measurement
/// ([`super::process::sanding_constraints`], [`super::process::scrubbing_constraints`]).
pub fn constraints(problem: &ProcessProblem, m: &TrialMeasurement) -> Vec<f64> {
    match problem.process {
        Process::Sanding => super::process::sanding_constraints(problem.threshold, m.ra_after_m, m.peak_temperature_c, m.burnt),
        Process::Scrubbing => {
            super::process::scrubbing_constraints(problem.threshold, m.cleaned_fraction, m.damaged_fraction, m.damaged)
        }
    }
}

/// The job of one trial of `problem` at `x` (module docs), from `base`'s cell and timing:
/// its raster (for sanding one pass) and contact parameters.
pub fn trial_job(base: &Job, problem: &ProcessProblem, x: &[f64], trial_id: u64) -> Job {
    let mut job = base.clone();
    let c = &mut job.config;
    c.raster.standoff_m = 0.0;
    match problem.process {
        Process::Sanding => {
            c.raster.width_m = STROKE_M;
            c.raster.height_m = 0.0;
            c.raster.passes = 1;
            c.raster.step_m = 0.001;
            c.timing.tool_speed_mps = x[0] * super::process::v_ref_mps();
            c.process.normal_force_n = x[1];
            c.process.stiffness_n_per_m = [x[3], x[3], x[2]];
            c.process.osc_amp_n = [0.0; 2];
            c.process.osc_freq_hz = [0.0; 2];
            c.process.tool_rpm = 6000.0;
        }
        Process::Scrubbing => {
            let s = ScrubbingConfig::default();
            c.raster.width_m = 2.0 * s.stroke_half_length_m;
            c.raster.height_m = s.pitch_m * (s.strokes - 1) as f64;
            c.raster.passes = s.strokes * s.coverages;
            c.raster.step_m = 0.001;
            c.timing.tool_speed_mps = x[0] * s.robot.v_ref_mps;
            c.process.normal_force_n = x[1];
            c.process.stiffness_n_per_m = [x[2], x[2], s.k_z_n_per_m];
            c.process.osc_amp_n = [x[4], 0.0];
            c.process.osc_freq_hz = [x[3], 0.0];
            c.process.tool_rpm = 0.0;
        }
    }
    c.process.trial_id = Some(trial_id);
    job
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
}

/// Plans one trial of `problem` at `x` (module docs): for sanding, a descent onto the line,
/// then [`PASSES`] passes, each but the last followed by a lift of 30 mm, [`ABOVE_S`] there and
/// the descent back (one move, free parameters of the same trial: the patch stays and cools),
/// and a retreat ending the trial; for scrubbing, a descent, the raster in contact and the
/// retreat. Moves are seconds long in loop time: the executor queues one move ahead, and the
/// planner sends the next when one starts, so a short move at a high speed-up could end before
/// its successor arrives.
pub fn plan_trial(base: &Job, problem: &ProcessProblem, x: &[f64], trial_id: u64) -> Result<TrialPlan, String> {
    let job = trial_job(base, problem, x, trial_id);
    let raster = plan_raster(&job, |_| {}).map_err(|e| format!("planning: {e}"))?.trajectory;
    let conn = connecting_moves(&job, &raster).map_err(|e| e.to_string())?;
    let contact = job.config.process.params();
    let end = ProcessParams::free();
    let mut lifted = ProcessParams::free();
    lifted.header.trial_id = trial_id;
    let step = |name: String, trajectory: &TrajectoryFile, params| Step { name, trajectory: trajectory.clone(), params };
    let steps = match problem.process {
        Process::Scrubbing => vec![
            step("descent".into(), &conn.descend, None),
            step("raster".into(), &raster, Some(contact)),
            step("retreat".into(), &conn.retreat, Some(end)),
        ],
        Process::Sanding => {
            let e = &job.cell.ensemble;
            let (names, vmax): (&[String], Vec<f64>) = (e.joint_names(), e.limits().iter().map(|l| l.velocity).collect());
            let plan = |ctrl: &[&[f64]], s: f64| spline_move(ctrl, s, &vmax, names).map_err(|e| e.to_string());
            let (q0, q1) = (end_point(&conn.descend), end_point(&conn.retreat.reversed()));
            let (q0, q1) = (&q0[..], &q1[..]);
            let (a0, a1) = (&conn.q_above_start[..], &conn.q_above_end[..]);
            let back = raster.reversed();
            // Each move is long in loop time, so the next is queued well before it ends, even
            // at high speed-ups (the executor queues one move ahead).
            let descent = plan(&[a0, a0, q0, q0], DESCENT_S)?;
            // Up 30 mm, ABOVE_S there, down again onto the same end of the line: eight equal
            // spans, two rising, four held, two falling.
            let over_end = plan(&[q1, q1, a1, a1, a1, a1, a1, a1, a1, q1, q1], 2.0 * ABOVE_S)?;
            let over_start = plan(&[q0, q0, a0, a0, a0, a0, a0, a0, a0, q0, q0], 2.0 * ABOVE_S)?;
            let mut steps = vec![step("descent".into(), &descent, None)];
            for k in 0..PASSES {
                let (n, forward) = (k + 1, k % 2 == 0);
                steps.push(step(format!("pass {n}"), if forward { &raster } else { &back }, Some(contact)));
                if k + 1 < PASSES {
                    steps.push(step(format!("above {n}"), if forward { &over_end } else { &over_start }, Some(lifted)));
                } else {
                    let up = if forward { conn.retreat.clone() } else { conn.descend.reversed() };
                    steps.push(step("retreat".into(), &up, Some(end)));
                }
            }
            steps
        }
    };
    Ok(TrialPlan { job, q_start: conn.q_above_start, steps })
}

/// Trials on the cell behind `link`.
pub struct CellOracle<'a> {
    problem: &'a ProcessProblem,
    job: Job,
    link: &'a mut Link,
    opts: ExecOptions,
    interrupted: &'a dyn Fn() -> bool,
    next_trial: u64,
    /// Every trial run, in order.
    pub trials: Vec<TrialRecord>,
    on_trial: &'a mut dyn FnMut(&TrialRecord),
}

impl<'a> CellOracle<'a> {
    /// An oracle running `problem`'s trials with `job`'s cell and timing, through `link`.
    /// `first_trial` numbers the first trial (resumed runs continue the count).
    pub fn new(
        problem: &'a ProcessProblem,
        job: Job,
        link: &'a mut Link,
        opts: ExecOptions,
        interrupted: &'a dyn Fn() -> bool,
        first_trial: u64,
        on_trial: &'a mut dyn FnMut(&TrialRecord),
    ) -> Result<Self, LearnError> {
        Ok(CellOracle { problem, job, link, opts, interrupted, next_trial: first_trial, trials: Vec::new(), on_trial })
    }
}

impl Oracle for CellOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| self.problem.objective(p)).collect())
    }

    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        let trial_id = self.next_trial;
        self.next_trial += 1;
        let plan =
            plan_trial(&self.job, self.problem, x, trial_id).map_err(|e| LearnError::Oracle(format!("trial {trial_id}: {e}")))?;
        let report = execute_steps(&plan.job, &plan.q_start, &plan.steps, self.link, self.opts, self.interrupted)
            .map_err(|e| LearnError::Oracle(format!("trial {trial_id}: {e}")))?;
        let job = plan.job;
        let m = report.measurement.filter(|m| m.trial_id == trial_id).ok_or_else(|| {
            LearnError::Oracle(format!(
                "trial {trial_id}: no measurement arrived within {} s after the retreat (does the executor simulate the process? `executor --sim-process {}`)",
                self.opts.await_measurement_s,
                self.problem.process.name()
            ))
        })?;
        let g = constraints(self.problem, &m);
        let rec = TrialRecord {
            trial_id,
            point: x.to_vec(),
            feed_mps: job.config.timing.tool_speed_mps,
            measurement: m,
            force_mean_n: report.force_mean_n,
            raster_s: report.raster_s,
            g: g.clone(),
        };
        (self.on_trial)(&rec);
        self.trials.push(rec);
        Ok(Outcome { f: self.problem.objective(x), g })
    }
}

/// Trials in this process on the executor's controller and simulator ([`OfflineCell`]), from
/// the home position each, on the patch of the trial's seed: the closed loop's physics without
/// its pacing, deterministic, and safe to run on several threads at once.
#[derive(Debug, Clone)]
pub struct CellTrials {
    /// The job whose cell and timing the trials use.
    pub job: Job,
    /// The executor's settings (the simulator's; its `[sim] process` is set per problem).
    pub executor: ExecutorConfig,
}

impl CellTrials {
    /// Trials on `job`'s cell with the default executor settings.
    pub fn new(job: Job) -> CellTrials {
        CellTrials { job, executor: ExecutorConfig::default() }
    }

    /// Runs one trial of `problem` at `x` on patch `seed`.
    pub fn run(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<TrialRecord, LearnError> {
        let oracle = |e: String| LearnError::Oracle(format!("trial at {x:?} (patch {seed}): {e}"));
        let trial_id = seed.max(1);
        let plan = plan_trial(&self.job, problem, x, trial_id).map_err(oracle)?;
        let mut cfg = self.executor.clone();
        cfg.sim.process = problem.process.name().to_string();
        let mut cell = OfflineCell::new(&plan.job.cell, &cfg).map_err(|e| oracle(e.to_string()))?;
        let e = &plan.job.cell.ensemble;
        let vmax: Vec<f64> = e.limits().iter().map(|l| l.velocity).collect();
        let approach = joint_move(cell.q(), &plan.q_start, &vmax, e.joint_names()).map_err(|e| oracle(e.to_string()))?;
        // Each move carries its parameters (applied when it starts, as across the daemons).
        let free = ProcessParams::free();
        let mut msgs = vec![message(&approach.with_params(Some(&free)), StartPolicy::Now, 1).map_err(oracle)?];
        for (k, s) in plan.steps.iter().enumerate() {
            let file = s.trajectory.clone().with_params(s.params.as_ref());
            msgs.push(message(&file, StartPolicy::Queued, 2 + k as u64).map_err(oracle)?);
        }
        let mut moves = vec![Move { name: "approach", trajectory: &msgs[0] }];
        for (s, m) in plan.steps.iter().zip(&msgs[1..]) {
            moves.push(Move { name: &s.name, trajectory: m });
        }
        let job = plan.job;
        let run = cell.run_trial(&moves, seed).map_err(|e| oracle(e.to_string()))?;
        let measurement = TrialMeasurement::from_feedback(&run.measurement);
        Ok(TrialRecord {
            trial_id,
            point: x.to_vec(),
            feed_mps: job.config.timing.tool_speed_mps,
            g: constraints(problem, &measurement),
            measurement,
            force_mean_n: run.force_mean_n,
            raster_s: run.contact_move_s,
        })
    }
}

impl Trials for CellTrials {
    fn trial(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<Vec<f64>, LearnError> {
        self.run(problem, x, seed).map(|r| r.g)
    }

    fn name(&self) -> &'static str {
        "cell"
    }
}

/// Where a planned move ends (a clamped spline ends on its last control point).
fn end_point(file: &TrajectoryFile) -> Vec<f64> {
    file.joints.iter().map(|j| *j.control_points.last().expect("a planned move has control points")).collect()
}

/// A planned trajectory as the message the executor receives, with id `id`.
fn message(file: &TrajectoryFile, start: StartPolicy, id: u64) -> Result<Box<Trajectory>, String> {
    let mut msg = Trajectory::boxed();
    file.to_wire_as(&mut msg, start).map_err(|e| e.to_string())?;
    msg.header.trajectory_id = id;
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constraints_from_a_measurement() {
        let m = TrialMeasurement {
            trial_id: 1,
            ra_before_m: 90e-6,
            ra_after_m: 8e-6,
            peak_temperature_c: 99.0,
            cleaned_fraction: 0.0,
            damaged_fraction: 0.0,
            burnt: false,
            damaged: false,
        };
        let p = ProcessProblem::sanding();
        let g = constraints(&p, &m);
        assert!((g[0] - 0.2).abs() < 1e-12 && (g[1] - 0.1).abs() < 1e-12, "{g:?}");
        // A reported burn is infeasible even if the peak reading is below the limit.
        let g = constraints(&p, &TrialMeasurement { burnt: true, ..m });
        assert!(g[1] < 0.0);
    }
}
