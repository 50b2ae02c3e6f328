//! The closed loop across processes: every experiment is a trial run by the executor
//! (`planner learn --closed-loop sanding`).
//!
//! For each point x = (v, f_n, k_z, k_xy) the learner proposes, the planner plans the trial's
//! trajectory — a raster of six 18 mm strokes 2 mm apart over the patch at the feed v·V_ref
//! (PROCESS_MODEL.md §5.3 strokes six times along one line, with dwells; a joint-space
//! trajectory cannot reverse on the spot without stopping) — sends it over iceoryx2 with the
//! trial's ProcessParams (f_n, k_xy, k_xy, k_z, the spindle speed, a new `trial_id`), the
//! executor runs it at its loop rate on its driver, and the measurement of the patch comes
//! back as Feedback (Ra, peak temperature, burn); the learner turns it into the constraint
//! values of [`super::process`] and proposes the next point. On the simulator the executor
//! gives each trial a fresh patch (`--sim-process sanding`) and can run faster than real
//! time (`--sim-speedup`).
//!
//! Owns: turning a point into a trial and a measurement into constraint values. Planning,
//! execution and the method are [`crate::job`]'s, [`crate::execute`]'s and
//! [`super::learner`]'s.

use serde::Serialize;

use super::process::{Process, ProcessProblem};
use super::{LearnError, Oracle, Outcome};
use crate::execute::{ExecOptions, TrialMeasurement, execute};
use crate::job::{Job, plan_raster};
use crate::link::Link;

/// Stroke length over the patch (m): x from 3 to 21 mm of the 24 mm patch.
pub const STROKE_M: f64 = 0.018;
/// Strokes per trial (three with each grit in the model's schedule).
pub const STROKES: usize = 6;
/// Distance between the first and the last stroke across the patch (m).
pub const STROKE_SPREAD_M: f64 = 0.01;
/// First trial id (the ids of a run are consecutive from here).
pub const FIRST_TRIAL: u64 = 1000;

/// One trial as run.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRecord {
    /// Trial id sent with the parameters.
    pub trial_id: u64,
    /// The point (v, f_n, k_z, k_xy).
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

/// Sanding constraints from a cell measurement ([`super::process::sanding_constraints`]).
pub fn sanding_constraints(threshold_m: f64, m: &TrialMeasurement) -> Vec<f64> {
    super::process::sanding_constraints(threshold_m, m.ra_after_m, m.peak_temperature_c, m.burnt)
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
        if problem.process != Process::Sanding {
            return Err(LearnError::Spec {
                field: "--closed-loop".into(),
                message: "only sanding runs on the cell so far".into(),
            });
        }
        Ok(CellOracle { problem, job, link, opts, interrupted, next_trial: first_trial, trials: Vec::new(), on_trial })
    }

    /// The job of one trial at x = (v, f_n, k_z, k_xy).
    pub fn trial_job(&self, x: &[f64], trial_id: u64) -> Job {
        let mut job = self.job.clone();
        let c = &mut job.config;
        c.raster.width_m = STROKE_M;
        // Six strokes 2 mm apart across the 12 mm patch: the 12 mm drum covers the
        // profilometer's traces (y = 0, ±1.5 mm) on most of them. The joint splines must follow
        // the 2 mm turns, hence the fine waypoint spacing.
        c.raster.height_m = STROKE_SPREAD_M;
        c.raster.passes = STROKES;
        c.raster.step_m = 0.0005;
        c.raster.standoff_m = 0.0;
        c.timing.tool_speed_mps = x[0] * super::process::v_ref_mps();
        c.process.normal_force_n = x[1];
        c.process.stiffness_n_per_m = [x[3], x[3], x[2]];
        c.process.tool_rpm = 6000.0;
        c.process.trial_id = Some(trial_id);
        job
    }
}

impl Oracle for CellOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| self.problem.objective(p)).collect())
    }

    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        let trial_id = self.next_trial;
        self.next_trial += 1;
        let job = self.trial_job(x, trial_id);
        let planned = plan_raster(&job, |_| {}).map_err(|e| LearnError::Oracle(format!("trial {trial_id}: planning: {e}")))?;
        let report = execute(&job, &planned.trajectory, self.link, self.opts, self.interrupted)
            .map_err(|e| LearnError::Oracle(format!("trial {trial_id}: {e}")))?;
        let m = report.measurement.filter(|m| m.trial_id == trial_id).ok_or_else(|| {
            LearnError::Oracle(format!(
                "trial {trial_id}: no measurement arrived within {} s after the retreat (does the executor simulate the process? `executor --sim-process sanding`)",
                self.opts.await_measurement_s
            ))
        })?;
        let g = sanding_constraints(self.problem.threshold, &m);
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
        let g = sanding_constraints(10e-6, &m);
        assert!((g[0] - 0.2).abs() < 1e-12 && (g[1] - 0.1).abs() < 1e-12, "{g:?}");
        // A reported burn is infeasible even if the peak reading is below the limit.
        let g = sanding_constraints(10e-6, &TrialMeasurement { burnt: true, ..m });
        assert!(g[1] < 0.0);
    }
}
