//! The closed loop's trials in this process: the executor's controller, impedance law and
//! simulator ([`executor::offline::OfflineCell`]) stepped on a virtual clock as fast as the
//! CPU goes, each trial from the home position on the patch of its seed — the physics of
//! `planner learn --closed-loop` without its pacing, deterministic, and safe to run on several
//! threads at once (dense grids, scored learner runs).
//!
//! The trial's moves are the planner's own ([`planner::job::plan_trial`]).

use executor::config::ExecutorConfig;
use executor::offline::{Move, OfflineCell};
use planner::job::{ProcessProblem, TrialMeasurement, TrialRecord, joint_move, plan_trial};
use planner::learn::LearnError;
use planner::trajectory::JointTrajectory;
use shared::msg::{ProcessParams, StartPolicy, Trajectory};

use crate::grid::Trials;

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

    /// Runs one trial of `problem` at `x` on patch `seed`.
    pub fn run(&self, problem: &ProcessProblem, x: &[f64], seed: u64) -> Result<TrialRecord, LearnError> {
        let oracle = |e: String| LearnError::Oracle(format!("trial at {x:?} (patch {seed}): {e}"));
        let trial_id = seed.max(1);
        let plan = plan_trial(&self.job, problem, x, trial_id).map_err(|e| oracle(e.to_string()))?;
        let mut cfg = self.executor.clone();
        cfg.sim.process = Some(problem.process);
        let mut cell = OfflineCell::new(&plan.job.cell, &cfg).map_err(|e| oracle(e.to_string()))?;
        let e = &plan.job.cell.ensemble;
        let approach = joint_move(cell.q(), &plan.q_start, e.limits(), e.joint_names()).map_err(|e| oracle(e.to_string()))?;
        // Each move carries its parameters (applied when it starts, as across the daemons).
        let free = ProcessParams::free();
        let mut msgs = vec![message(&approach.with_params(Some(free)).with_start(StartPolicy::Now), 1).map_err(oracle)?];
        for (k, s) in plan.steps.iter().enumerate() {
            msgs.push(message(&s.trajectory.clone().with_start(StartPolicy::Queued), 2 + k as u64).map_err(oracle)?);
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
            g: problem.constraints(&measurement),
            measurement,
            force_mean_n: run.force_mean_n,
            raster_s: run.contact_move_s,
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

/// A planned move as the message the executor receives, with id `id`.
fn message(t: &JointTrajectory, id: u64) -> Result<Box<Trajectory>, String> {
    let mut msg = Trajectory::boxed();
    t.write_wire(&mut msg).map_err(|e| e.to_string())?;
    msg.header.trajectory_id = id;
    Ok(msg)
}
