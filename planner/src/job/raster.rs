//! The raster job's path, planned by the path-constrained planner (chapter 4, `pathcon`): the
//! job's raster (`[raster]`) becomes a scenario on the job's cell — the tool over the part's
//! surface frame, position exact, tool axis against the surface normal with its spin free
//! (eq 4.15), the job's feed and time profile (`[timing]`), the job's tolerance (`[fit]`) —
//! and `pathcon::plan` does the rest: IK seed, refinement, dense validation, collision,
//! time scaling. The raster run and every learning trial plan their paths this way, with one
//! set of report types (`pathcon::PlanReport`).

use serde::{Deserialize, Serialize};

use super::{Job, JobError};
use crate::pathcon::scenario::{
    FirstBranch, PathConfig, ProcessConfig, Refinement, Scenario, ScenarioConfig, ShapeConfig, SolverConfig,
};
use crate::pathcon::{NotPlanned, PlanError, PlanOutcome, PlanReport, plan};
use crate::trajectory::JointTrajectory;

/// `[solver]` of a job: what the path planner may take (optional; the defaults plan the
/// shipped jobs).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct JobSolver {
    /// Wall-time limit of one plan (s).
    pub time_limit_s: f64,
    /// Weight of the execution-time term (eq 4.18). The default is stronger than pathcon's
    /// 0.001: it keeps the C3's wrist from swinging through its singularity under the raster
    /// (as in `configs/scenarios/bimanual_raster.toml`).
    pub time_weight: f64,
    /// Tool-axis tolerance along the path (rad).
    pub orientation_tolerance_rad: f64,
    /// What follows the seed (default: none — pathcon's `seed_only`; `full` refines).
    pub refinement: Refinement,
}

impl Default for JobSolver {
    fn default() -> Self {
        JobSolver { time_limit_s: 10.0, time_weight: 0.03, orientation_tolerance_rad: 0.01, refinement: Refinement::SeedOnly }
    }
}

/// The planned result.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The planner's figures.
    pub report: PlanReport,
    /// The trajectory (joint names in ensemble order).
    pub trajectory: JointTrajectory,
}

/// The job's raster as a path-constrained scenario (module docs).
pub fn scenario(job: &Job) -> Result<Scenario, JobError> {
    let c = &job.config;
    let r = &c.raster;
    let solver = SolverConfig {
        time_limit_s: c.solver.time_limit_s,
        position_tolerance_m: c.fit.max_position_error_m,
        orientation_tolerance_rad: c.solver.orientation_tolerance_rad,
        check_density: c.fit.check_density,
        time_weight: c.solver.time_weight,
        // The job starts where the robot is (the cell's home): stay on its branch.
        first_branch: FirstBranch::NearStart,
        refinement: c.solver.refinement,
        // IK at the raster's waypoint spacing, as the job says.
        max_sample_spacing_m: r.step_m,
        ..SolverConfig::default()
    };
    let process = ProcessConfig {
        tool_speed_mps: c.timing.tool_speed_mps,
        profile: c.timing.profile,
        blend_fraction: c.timing.blend_fraction,
        ..ProcessConfig::default()
    };
    let path = PathConfig {
        frame: None,
        reference: None,
        position: "exact".into(),
        ball_radius_m: 0.0,
        orientation: "axis".into(),
        axis: [0.0, 0.0, 1.0],
        cone_half_angle_rad: 0.0,
        shape: ShapeConfig::Raster { width_m: r.width_m, height_m: r.height_m, passes: r.passes, standoff_m: r.standoff_m },
    };
    let config = ScenarioConfig {
        name: format!("raster of {}", job.file.display()),
        description: String::new(),
        cell: c.cell.clone(),
        start: None,
        paths: vec![path],
        process,
        solver,
        obstacles: Vec::new(),
        collision: Default::default(),
    };
    Scenario::from_config(job.file.clone(), config).map_err(|e| JobError::Config(format!("the job's raster: {e}")))
}

/// Plans the job's raster with pathcon. `progress(message)` hears of every stage.
pub fn plan_raster(job: &Job, mut progress: impl FnMut(&str)) -> Result<Planned, JobError> {
    let sc = scenario(job)?;
    let outcome = plan(&sc, &mut progress).map_err(|e| match e {
        PlanError::Scenario(e) => JobError::Config(format!("the job's raster: {e}")),
        PlanError::Internal(e) => JobError::Plan(format!("internal: {e}")),
    })?;
    match outcome {
        PlanOutcome::Planned(p) => Ok(Planned { report: p.report, trajectory: p.trajectory }),
        PlanOutcome::Infeasible(i) => Err(JobError::Infeasible(NotPlanned::Infeasible(i))),
        PlanOutcome::TimedOut(t) => Err(JobError::Infeasible(NotPlanned::TimedOut(t))),
    }
}
