//! The closed loop's trials in this process: the executor's controller, impedance law and
//! simulator ([`executor::offline::OfflineCell`]) stepped on a virtual clock as fast as the
//! CPU goes, each trial from the home position on the patch of its seed — the physics of
//! `planner learn --closed-loop` without its pacing, deterministic, and safe to run on several
//! threads at once (dense grids, scored learner runs).
//!
//! The trial's moves are the planner's own ([`planner::job::plan_trial`]), run by the
//! planner's move runner on the offline cell ([`crate::offline_target`]).

use executor::config::ExecutorConfig;
use executor::offline::OfflineCell;
use planner::job::{ProcessProblem, TrialRecord, plan_trial};
use planner::learn::LearnError;
use planner::link::{Approach, ExecOptions, Until, run_moves};

use crate::grid::Trials;
use crate::offline_target::OfflineTarget;

/// Trials in this process on the executor's controller and simulator ([`OfflineCell`]), from
/// the home position each, on the patch of the trial's seed: the closed loop's physics without
/// its pacing, deterministic, and safe to run on several threads at once.
#[derive(Debug, Clone)]
pub struct CellTrials {
    /// The job whose cell and timing the trials use.
    pub job: planner::job::Job,
    /// The executor's settings (the simulator's; its `[sim] process` is set per problem).
    pub executor: ExecutorConfig,
}

impl CellTrials {
    /// Trials on `job`'s cell with the default executor settings.
    pub fn new(job: planner::job::Job) -> CellTrials {
        CellTrials { job, executor: ExecutorConfig::default() }
    }

    /// Runs one trial of `problem` at `x` on patch `seed`: the planner's move runner drives
    /// the offline cell through the same sequence it sends the daemon.
    pub fn run(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<TrialRecord, LearnError> {
        let oracle = |e: String| LearnError::Oracle(format!("trial at {x:?} (patch {seed}): {e}"));
        let trial_id = seed.max(1);
        let plan = plan_trial(&self.job, problem, x, trial_id).map_err(|e| oracle(e.to_string()))?;
        let mut cfg = self.executor.clone();
        cfg.sim.process = Some(problem.process);
        let mut cell = OfflineCell::new(&plan.job.cell, &cfg).map_err(|e| oracle(e.to_string()))?;
        cell.fresh_patch(seed).map_err(|e| oracle(e.to_string()))?;
        let mut target = OfflineTarget::new(cell);
        let e = &plan.job.cell.ensemble;
        let opts = ExecOptions {
            executor_timeout_s: 15.0,
            progress: false,
            await_measurement_s: 10.0,
            on_lost: planner::link::OnLost::WaitForAnother,
        };
        let approach = Approach::Checked(plan.q_start.clone(), 0.5, plan.free.clone());
        let report = run_moves(
            &mut target,
            e.joint_names(),
            e.limits(),
            &approach,
            &plan.steps,
            Until::Finished,
            opts,
            &|| false,
            &mut |_| {},
        )
        .map_err(|e| oracle(e.to_string()))?;
        let measurement = report
            .measurement
            .filter(|m| m.trial_id == trial_id)
            .ok_or_else(|| oracle("no patch was measured: no move applied this trial's parameters".into()))?;
        Ok(TrialRecord {
            trial_id,
            point: x.to_vec(),
            feed_mps: plan.job.config.timing.tool_speed_mps,
            g: problem.constraints(&measurement),
            measurement,
            force_mean_n: report.force_mean_n,
            raster_s: report.raster_s,
            fault: None,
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
