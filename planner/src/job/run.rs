//! Running a raster job (`planner run`): plan the job's raster, write the trajectory and its
//! report, then — unless only planning — execute it on the cell: approach, descent, the raster
//! in contact with the job's parameters, retreat. An executor the run started that dies is
//! started again (at most [`super::MAX_EXECUTOR_RESTARTS`] times) and the sequence starts over
//! from where its robot is; one someone else runs is waited for.
//!
//! Owns: the sequence and its files. Planning is [`super::plan_raster`]'s, execution the
//! link's.

use std::path::PathBuf;

use shared::msg::ProcessParams;

use super::moves::{FreeMoves, connecting_moves};
use super::{Job, JobError, Planned, plan_raster};
use crate::link::{
    Approach, ConnectError, ConnectOptions, ExecError, ExecOptions, ExecReport, OnLost, Step, Until, connect, run_moves,
};

/// How to run a job.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder (default: the job's `output.dir`).
    pub out_dir: Option<PathBuf>,
    /// Only plan and write the files.
    pub plan_only: bool,
    /// How to reach (or start) the executor.
    pub connect: ConnectOptions,
    /// How long to wait for an executor to appear or come back (s).
    pub executor_timeout_s: f64,
    /// After the retreat, wait up to this long for the trial's measurement (s).
    pub await_measurement_s: f64,
    /// Progress lines.
    pub progress: bool,
}

/// Why a run failed.
#[derive(Debug)]
pub enum RunError {
    /// Planning failed (or the job is bad).
    Plan(JobError),
    /// No executor.
    Connect(ConnectError),
    /// Executing failed.
    Exec(ExecError),
    /// A file could not be written.
    Io(PathBuf, std::io::Error),
}

impl core::fmt::Display for RunError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Plan(e) => write!(f, "{e}"),
            Self::Connect(e) => write!(f, "{e}"),
            Self::Exec(e) => write!(f, "{e}"),
            Self::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

impl core::error::Error for RunError {}

/// What a run produced.
#[derive(Debug)]
pub struct RunOutcome {
    /// The plan.
    pub planned: Planned,
    /// Where the trajectory and the report went.
    pub files: Vec<PathBuf>,
    /// What the executor measured (when executed).
    pub executed: Option<ExecReport>,
}

/// Plans `job` (progress through `progress`), writes the files (then `on_planned` hears of
/// them), and executes it unless `plan_only`. `interrupted()` is polled.
pub fn run_job(
    job: &Job,
    opts: &RunOptions,
    interrupted: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(&str),
    on_planned: &mut dyn FnMut(&Planned, &[PathBuf]),
) -> Result<RunOutcome, RunError> {
    let planned = plan_raster(job, |m| progress(m)).map_err(RunError::Plan)?;
    let dir = opts.out_dir.clone().unwrap_or_else(|| PathBuf::from(&job.config.output.dir));
    let traj_path = dir.join("trajectory.json");
    let io = |p: &PathBuf| {
        let p = p.clone();
        move |e| RunError::Io(p, e)
    };
    crate::files::write_json(&traj_path, &planned.trajectory.to_file()).map_err(io(&traj_path))?;
    let report_path = dir.join("report.json");
    #[derive(serde::Serialize)]
    struct ReportFile<'a> {
        #[serde(flatten)]
        report: &'a crate::pathcon::PlanReport,
        trajectory_file: String,
    }
    let file = ReportFile { report: &planned.report, trajectory_file: traj_path.display().to_string() };
    crate::files::write_json(&report_path, &file).map_err(io(&report_path))?;
    let mut files = vec![traj_path, report_path];
    on_planned(&planned, &files);
    if opts.plan_only {
        return Ok(RunOutcome { planned, files, executed: None });
    }
    let free = std::sync::Arc::new(FreeMoves::of_job(job).map_err(RunError::Plan)?);
    let conn = connecting_moves(job, &planned.trajectory, &free).map_err(|e| RunError::Plan(e.into()))?;
    let steps = [
        Step::new("descent", conn.descend),
        Step::new("raster", planned.trajectory.clone().with_params(Some(job.config.process.params()))),
        Step::new("retreat", conn.retreat.with_params(Some(ProcessParams::free()))),
    ];
    let namespace = opts.connect.namespace.clone().unwrap_or_else(|| job.cell.config.name.clone());
    let (mut link, mut child) =
        connect(&job.file.relative(&job.config.cell), &namespace, &opts.connect, &[], "", "").map_err(RunError::Connect)?;
    let exec = ExecOptions {
        executor_timeout_s: opts.executor_timeout_s,
        progress: opts.progress,
        await_measurement_s: opts.await_measurement_s,
        // Our own executor is restarted when it dies; someone else's is waited for.
        on_lost: if child.is_some() { OnLost::End } else { OnLost::WaitForAnother },
    };
    let e = &job.cell.ensemble;
    let approach = Approach::Checked(conn.q_above_start.clone(), 0.5, free.clone());
    let mut say = |m: &str| progress(m);
    let result = loop {
        let r = run_moves(
            &mut link,
            e.joint_names(),
            job.cell.ensemble.limits(),
            &approach,
            &steps,
            Until::Finished,
            exec,
            interrupted,
            &mut say,
        );
        match (r, child.as_mut()) {
            (Err(ExecError::Lost(how)), Some(c)) if c.restarts() < super::MAX_EXECUTOR_RESTARTS => match c.restart() {
                Ok(n) => {
                    tracing::warn!(
                        "run: the executor {how}; started it again (restart {n} of at most {}, pid {}), starting over from where its robot is",
                        super::MAX_EXECUTOR_RESTARTS,
                        c.id()
                    );
                }
                Err(e) => break Err(ExecError::NoExecutor(format!("the executor {how}; starting it again failed: {e}"))),
            },
            (r, _) => break r,
        }
    };
    drop(link);
    if let Some(c) = child {
        c.stop();
    }
    let r = result.map_err(RunError::Exec)?;
    let exec_path = dir.join("execution.json");
    crate::files::write_json(&exec_path, &r).map_err(io(&exec_path))?;
    files.push(exec_path);
    Ok(RunOutcome { planned, files, executed: Some(r) })
}
