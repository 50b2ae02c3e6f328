//! Finishing jobs: the only room that knows the whole pipeline (chapter 8's orchestration).
//!
//! A job file ([`JobConfig`], `configs/default_job.toml`) names a cell and says what to do on
//! it: a raster to sand with contact parameters ([`run_job`]), and what to learn and how to score
//! trials ([`run_session`], chapter 7's closed loop on the cell). The job layer calls the planners
//! (the raster planner, `pathcon`) and the learner, and runs their moves on the executor
//! through [`crate::link`]; they never call it.
//!
//! Rooms:
//! - `config`: the job file's schema, validated completely at load;
//! - `problem`: the process learning problems and their typed points;
//! - `raster`: the job's raster as a `pathcon` scenario, planned;
//! - `moves`: the free moves around a path (approach, descent, retreat, lifts);
//! - `trial`: one learning trial as moves on the cell, and what it measured;
//! - `session`: a learning session on the cell (the main job), resumable, with its report;
//! - `run`: planning and executing a raster job;
//! - `report`: the reports of both, in words, Markdown and SVG.

pub(crate) mod config;
mod moves;
mod problem;
mod raster;
mod report;
mod run;
mod session;
mod trial;

pub use config::{
    ContactConfig, FitConfig, JobConfig, LearnConfig, OutputConfig, RasterConfig, SandingLearn, SandingTrial, ScrubbingLearn,
    ScrubbingTrial, TimingConfig,
};
pub use moves::{Connecting, FreeMoves, LIFT_M, MoveError, connecting_moves, joint_move, joint_move_at, spline_move};
pub use problem::{ProcessPoint, ProcessProblem, SandingPoint, ScrubbingPoint};
pub use raster::{JobSolver, Planned, plan_raster, scenario};
pub use report::{execution_summary, outcome_text, point_text, raster_summary, run_markdown, trial_line};
pub use run::{RunError, RunOptions, RunOutcome, run_job};
pub use session::{
    BestTrial, CONFIRM_TRIALS, Confirmation, MAX_EXECUTOR_RESTARTS, MAX_FAULTS_IN_A_ROW, Progress, SessionError, SessionFiles,
    SessionOptions, SessionReport, run_session, summary as session_summary, trial_progress_line,
};
pub use trial::{FIRST_TRIAL, TrialMeasurement, TrialPlan, TrialRecord, plan_trial, trial_job};

use shared::config::Cell;
use shared::embedded::FileRef;
use shared::spline::TimeProfile;

/// Why a job could not run.
#[derive(Debug, Clone)]
pub enum JobError {
    /// A file is missing or malformed, or a field is out of range (names the field).
    Config(String),
    /// The path cannot be planned: a constraint cannot be met (which, where) or the time
    /// limit ran out.
    Infeasible(crate::pathcon::NotPlanned),
    /// The planner failed where it should not (a bug; the reason).
    Plan(String),
    /// A free move around the path could not be planned.
    Move(MoveError),
    /// Writing results failed.
    Io(String),
}

impl core::fmt::Display for JobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "configuration: {e}"),
            Self::Infeasible(e) => write!(f, "planning the path: {e}"),
            Self::Plan(e) => write!(f, "planning the path: {e}"),
            Self::Move(e) => write!(f, "{e}"),
            Self::Io(e) => write!(f, "output: {e}"),
        }
    }
}

impl core::error::Error for JobError {}

impl From<MoveError> for JobError {
    fn from(e: MoveError) -> Self {
        JobError::Move(e)
    }
}

/// A loaded job: its configuration and built cell.
#[derive(Debug, Clone)]
pub struct Job {
    /// Where the job came from.
    pub file: FileRef,
    /// Its configuration.
    pub config: JobConfig,
    /// The cell it runs on.
    pub cell: Cell,
}

impl Job {
    /// Reads and checks a job and its cell: every field, before anything is planned or moved.
    pub fn load(file: FileRef) -> Result<Job, JobError> {
        let text = file.read().map_err(JobError::Config)?;
        let config: JobConfig =
            toml::from_str(&text).map_err(|e| JobError::Config(format!("{}: {}", file.display(), e.to_string().trim_end())))?;
        config.check().map_err(|e| JobError::Config(format!("{}: {e}", file.display())))?;
        let cell = Cell::load(&file.relative(&config.cell)).map_err(|e| JobError::Config(e.to_string()))?;
        Ok(Job { file, config, cell })
    }

    /// The job of `path` on disk, or the embedded default when `None`.
    pub fn load_or_default(path: Option<&str>) -> Result<Job, JobError> {
        Job::load(path.map_or_else(FileRef::default_job, FileRef::disk))
    }

    /// The time profile of `[timing]`.
    pub fn profile(&self) -> TimeProfile {
        self.config.timing.profile.with_blend(self.config.timing.blend_fraction)
    }

    /// The joint speed limits of the cell, in ensemble order.
    pub fn speed_limits(&self) -> Vec<f64> {
        self.cell.ensemble.limits().iter().map(|l| l.velocity).collect()
    }
}
