//! Jobs: what the cell should do, read from TOML, and the pipeline that turns a job into an
//! executable joint trajectory.
//!
//! The raster job (the default) follows the first half of the dissertation's chapter 4
//! pipeline (Algorithm 3, `GetSplineSeed`): sample the workspace path, solve IK for all arms
//! at every waypoint seeded from its neighbour so the branch stays continuous, fit joint
//! B-splines through the IK solutions (eq 4.24) with as many control points as it takes to
//! keep the tool on the path, then time the splines under the joint speed limits and the
//! requested feed speed. The optimisation stages that follow in the dissertation (successive
//! refinement, collision) are the `pathcon` planner's job.

use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shared::config::Cell;
use shared::ik::{EnsembleIk, IkError, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::msg::{StartPolicy, Trajectory, TrajectoryFile};
use shared::spline::{BSpline, FitOptions, Quantity, TimeProfile, TimeScaling, fit, min_duration_detail};

use crate::path::Path;
use shared::embedded::FileRef;

/// The raster to sand (see `configs/default_job.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RasterConfig {
    /// Extent along the part surface frame's x (m).
    pub width_m: f64,
    /// Extent along y (m).
    pub height_m: f64,
    /// Raster lines.
    pub passes: usize,
    /// Waypoint spacing (m).
    pub step_m: f64,
    /// Tool tip height above the surface (m).
    #[serde(default)]
    pub standoff_m: f64,
}

/// Timing of the job's trajectory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Feed speed along the path at cruise (m/s).
    pub tool_speed_mps: f64,
    /// "linear", "quintic" or "trapezoid".
    #[serde(default = "trapezoid")]
    pub profile: String,
    /// For "trapezoid": fraction of the time spent accelerating.
    #[serde(default = "blend")]
    pub blend_fraction: f64,
}

fn trapezoid() -> String {
    "trapezoid".into()
}

fn blend() -> f64 {
    0.1
}

/// How closely the fitted splines must follow the path.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitConfig {
    /// Largest tool position error along the path (m).
    pub max_position_error_m: f64,
    /// Validation density relative to the waypoints.
    #[serde(default = "ten")]
    pub check_density: usize,
}

fn ten() -> usize {
    10
}

/// Where results go.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Output folder (relative to the working directory).
    pub dir: String,
}

/// A job file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobConfig {
    /// The cell file, relative to the job file.
    pub cell: String,
    /// The raster.
    pub raster: RasterConfig,
    /// Timing.
    pub timing: TimingConfig,
    /// Fit tolerance.
    pub fit: FitConfig,
    /// Output.
    pub output: OutputConfig,
    /// Contact parameters for the raster (defaults: 10 N, k_z = 400 N/m).
    #[serde(default)]
    pub process: crate::execute::ProcessConfig,
    /// What the learner learns and how it scores trials (objective weights, thresholds, box).
    #[serde(default)]
    pub learn: crate::learn::process::LearnConfig,
}

/// Why a job could not run.
#[derive(Debug, Clone, PartialEq)]
pub enum JobError {
    /// A file is missing or malformed, or a field is out of range (names the field).
    Config(String),
    /// A waypoint has no IK solution close to its neighbour's.
    Unreachable {
        /// Waypoint index.
        waypoint: usize,
        /// Its path parameter.
        s: f64,
        /// Best position error found (m).
        position_error_m: f64,
        /// Best axis error found (rad).
        orientation_error_rad: f64,
    },
    /// The spline fit could not meet the tolerance with as many control points as waypoints.
    Fit(String),
    /// Writing results failed.
    Io(String),
}

impl core::fmt::Display for JobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "configuration: {e}"),
            Self::Unreachable { waypoint, s, position_error_m, orientation_error_rad } => write!(
                f,
                "waypoint {waypoint} (s = {s:.4}) is unreachable from its neighbour's configuration: best position error {position_error_m:.3e} m, axis error {orientation_error_rad:.3e} rad"
            ),
            Self::Fit(e) => write!(f, "spline fit: {e}"),
            Self::Io(e) => write!(f, "output: {e}"),
        }
    }
}

impl core::error::Error for JobError {}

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
    /// Reads and checks a job and its cell.
    pub fn load(file: FileRef) -> Result<Job, JobError> {
        let text = file.read().map_err(JobError::Config)?;
        let config: JobConfig =
            toml::from_str(&text).map_err(|e| JobError::Config(format!("{}: {}", file.display(), e.to_string().trim_end())))?;
        let cell = Cell::load(&file.relative(&config.cell)).map_err(|e| JobError::Config(e.to_string()))?;
        let t = &config.timing;
        if !(t.tool_speed_mps.is_finite() && t.tool_speed_mps > 0.0) {
            return Err(JobError::Config(format!("timing.tool_speed_mps = {} must be positive", t.tool_speed_mps)));
        }
        if !(config.fit.max_position_error_m > 0.0) {
            return Err(JobError::Config(format!(
                "fit.max_position_error_m = {} must be positive",
                config.fit.max_position_error_m
            )));
        }
        if config.fit.check_density == 0 {
            return Err(JobError::Config("fit.check_density must be at least 1".into()));
        }
        config.learn.check().map_err(|e| JobError::Config(format!("{}: {e}", file.display())))?;
        Ok(Job { file, config, cell })
    }

    fn profile(&self) -> Result<TimeProfile, JobError> {
        TimeProfile::from_name(&self.config.timing.profile, self.config.timing.blend_fraction)
            .map_err(|r| JobError::Config(format!("timing.profile = {r}")))
    }
}

/// IK figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct IkFigures {
    /// Waypoints solved.
    pub waypoints: usize,
    /// Median time per waypoint (µs).
    pub median_us: f64,
    /// Slowest waypoint (µs).
    pub max_us: f64,
    /// Iterations over all waypoints.
    pub iterations: usize,
    /// Worst position error at the waypoints (m).
    pub max_position_error_m: f64,
    /// Worst tool-axis error at the waypoints (rad).
    pub max_axis_error_rad: f64,
    /// Largest joint step between neighbouring waypoints (rad or m).
    pub max_joint_step: f64,
}

/// Spline figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct FitFigures {
    /// Control points per joint.
    pub n_ctrl: usize,
    /// Fits tried (control points grown until the tolerance held).
    pub attempts: usize,
    /// Worst joint deviation from the IK solutions (rad or m).
    pub max_joint_error: f64,
    /// Samples checked along the path.
    pub checked_samples: usize,
    /// Worst tool position error along the path (m), at `checked_samples` points.
    pub max_position_error_m: f64,
    /// Mean tool position error along the path (m).
    pub mean_position_error_m: f64,
    /// Worst tool-axis error along the path (rad).
    pub max_axis_error_rad: f64,
}

/// Timing figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct TimingFigures {
    /// Trajectory duration (s).
    pub duration_s: f64,
    /// Duration the feed speed asks for (s).
    pub feed_duration_s: f64,
    /// Shortest duration the joint speed and acceleration limits allow (s).
    pub limit_duration_s: f64,
    /// Which one decides: "feed speed", or "joint speed limits" / "joint acceleration
    /// limits" with the joint that sets the duration.
    pub limited_by: String,
    /// Cruise tool speed of the result (m/s).
    pub cruise_speed_mps: f64,
}

/// Everything a run measured.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// Job file.
    pub job: String,
    /// Cell name.
    pub cell: String,
    /// Joints planned.
    pub joints: usize,
    /// Path length (m).
    pub path_length_m: f64,
    /// IK.
    pub ik: IkFigures,
    /// Fit.
    pub fit: FitFigures,
    /// Timing.
    pub timing: TimingFigures,
    /// Wall time of the whole plan (ms).
    pub plan_ms: f64,
    /// Trajectory file written.
    pub trajectory_file: String,
}

/// The planned result.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The figures.
    pub report: RunReport,
    /// The trajectory (joint names in ensemble order).
    pub trajectory: TrajectoryFile,
}

/// Plans the job's raster. `progress(message)` is called as it goes (IK every few waypoints,
/// every fit attempt).
pub fn plan_raster(job: &Job, mut progress: impl FnMut(&str)) -> Result<Planned, JobError> {
    let t_start = Instant::now();
    let cfg = &job.config;
    let cell = &job.cell;
    let e = &cell.ensemble;
    let n = e.dof();
    let r = &cfg.raster;
    let path =
        Path::raster(r.width_m, r.height_m, r.passes, r.standoff_m).map_err(|e| JobError::Config(format!("raster.{e}")))?;
    let (s, poses) = path.sample(r.step_m).map_err(|e| JobError::Config(format!("raster.{e}")))?;
    let m = s.len();
    let target = |pose| RelativeTarget {
        frame: cell.tool,
        reference: cell.part,
        point: Vector3::zeros(),
        target: PoseTarget {
            pose,
            position: PositionMatch::Exact,
            orientation: OrientationMatch::Axis { axis: [0.0, 0.0, 1.0] },
        },
    };

    // IK at every waypoint: the first with restarts from home, the rest from the neighbour
    // without restarts (a restart would jump to another branch).
    let first = IkSettings { max_restarts: 60, ..IkSettings::default() };
    let follow = IkSettings { max_restarts: 0, max_iterations: 200, ..IkSettings::default() };
    let mut ik_first = EnsembleIk::new(e, first).map_err(|e| JobError::Config(e.to_string()))?;
    let mut ik = EnsembleIk::new(e, follow).map_err(|e| JobError::Config(e.to_string()))?;
    let mut qs = vec![0.0; m * n];
    let mut times = Vec::with_capacity(m);
    let mut seed = cell.home.clone();
    let mut iterations = 0;
    let (mut worst_p, mut worst_o, mut max_step) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..m {
        let t0 = Instant::now();
        let out = &mut qs[k * n..(k + 1) * n];
        let solver = if k == 0 { &mut ik_first } else { &mut ik };
        let res = solver.solve(&[target(poses[k])], &seed, out);
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        match res {
            Ok(rep) => {
                iterations += rep.iterations;
                worst_p = worst_p.max(rep.position_error_m);
                worst_o = worst_o.max(rep.orientation_error_rad);
            }
            Err(IkError::NotConverged(rep)) => {
                return Err(JobError::Unreachable {
                    waypoint: k,
                    s: s[k],
                    position_error_m: rep.position_error_m,
                    orientation_error_rad: rep.orientation_error_rad,
                });
            }
            Err(other) => return Err(JobError::Config(other.to_string())),
        }
        if k > 0 {
            for j in 0..n {
                max_step = max_step.max((qs[k * n + j] - qs[(k - 1) * n + j]).abs());
            }
        }
        seed.copy_from_slice(&qs[k * n..(k + 1) * n]);
        if k % 32 == 0 || k + 1 == m {
            progress(&format!("IK {}/{m} waypoints", k + 1));
        }
    }
    let mut sorted = times.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let ik_fig = IkFigures {
        waypoints: m,
        median_us: sorted[m / 2],
        max_us: sorted[m - 1],
        iterations,
        max_position_error_m: worst_p,
        max_axis_error_rad: worst_o,
        max_joint_step: max_step,
    };

    // Fit: grow the control points until the tool stays on the path everywhere checked.
    let dense = m * cfg.fit.check_density;
    let mut n_ctrl = (m / 12).max(8).min(m);
    let mut attempts = 0;
    let mut scratch = e.scratch();
    let (spline, fit_fig) = loop {
        attempts += 1;
        let (sp, rep) = fit(&s, &qs, n, 3, n_ctrl, FitOptions { fix_endpoints: true, smoothing: 0.0 })
            .map_err(|err| JobError::Fit(err.to_string()))?;
        let (max_p, mean_p, max_o) = path_error(&sp, &path, e, &mut scratch, cell, dense)?;
        progress(&format!("fit {n_ctrl} control points per joint: tool up to {:.3} mm off the path", max_p * 1e3));
        let ok = max_p <= cfg.fit.max_position_error_m;
        if ok || n_ctrl >= m {
            if !ok {
                return Err(JobError::Fit(format!(
                    "{n_ctrl} control points still leave the tool {:.3} mm off the path (tolerance {:.3} mm); use a smaller raster.step_m",
                    max_p * 1e3,
                    cfg.fit.max_position_error_m * 1e3
                )));
            }
            let fig = FitFigures {
                n_ctrl,
                attempts,
                max_joint_error: rep.max_error,
                checked_samples: dense + 1,
                max_position_error_m: max_p,
                mean_position_error_m: mean_p,
                max_axis_error_rad: max_o,
            };
            break (sp, fig);
        }
        n_ctrl = ((n_ctrl as f64 * 1.3).ceil() as usize).min(m);
    };

    // Timing: the feed speed at cruise, unless the joints cannot keep up.
    let profile = job.profile()?;
    let vmax: Vec<f64> = e.limits().iter().map(|l| l.velocity).collect();
    let amax: Vec<f64> = e.limits().iter().map(|l| l.acceleration).collect();
    let limit = min_duration_detail(&spline, profile, &vmax, &amax).map_err(|err| JobError::Fit(err.to_string()))?;
    let t_limits = limit.duration_s;
    let t_feed = path.length() * profile.peak_rate() / cfg.timing.tool_speed_mps;
    let duration = t_feed.max(t_limits);
    let timing = TimeScaling::new(profile, duration).map_err(|err| JobError::Config(err.to_string()))?;
    let timing_fig = TimingFigures {
        duration_s: duration,
        feed_duration_s: t_feed,
        limit_duration_s: t_limits,
        limited_by: match limit.set_by {
            _ if t_feed >= t_limits => "feed speed".into(),
            Some((j, Quantity::Acceleration)) => format!("joint acceleration limits ({})", e.joint_names()[j]),
            Some((j, _)) => format!("joint speed limits ({})", e.joint_names()[j]),
            None => "joint speed limits".into(),
        },
        cruise_speed_mps: path.length() * profile.peak_rate() / duration,
    };

    // The wire message must accept it: capacity, validation and the executor's limit check.
    let names: Vec<String> = e.joint_names().to_vec();
    let file = TrajectoryFile::from_spline(&spline, &names, timing, StartPolicy::Now);
    let mut msg = Trajectory::boxed();
    file.to_wire(&mut msg).map_err(|err| JobError::Fit(err.to_string()))?;
    msg.validate().map_err(|err| JobError::Fit(err.to_string()))?;
    msg.check_limits(e.limits()).map_err(|err| JobError::Fit(err.to_string()))?;

    let report = RunReport {
        job: job.file.display(),
        cell: cell.config.name.clone(),
        joints: n,
        path_length_m: path.length(),
        ik: ik_fig,
        fit: fit_fig,
        timing: timing_fig,
        plan_ms: t_start.elapsed().as_secs_f64() * 1e3,
        trajectory_file: String::new(),
    };
    Ok(Planned { report, trajectory: file })
}

/// Tool position and axis error of the spline against the path at `samples + 1` points.
fn path_error(
    sp: &BSpline,
    path: &Path,
    e: &shared::kinematics::Ensemble,
    scratch: &mut shared::kinematics::EnsembleScratch,
    cell: &Cell,
    samples: usize,
) -> Result<(f64, f64, f64), JobError> {
    let mut q = vec![0.0; sp.dim()];
    let (mut max_p, mut sum_p, mut max_o) = (0.0f64, 0.0, 0.0f64);
    for k in 0..=samples {
        let s = k as f64 / samples as f64;
        sp.position(s, &mut q);
        e.update(&q, scratch).map_err(|err| JobError::Fit(err.to_string()))?;
        let rel = e.relative_pose(scratch, cell.tool, cell.part);
        let want = path.pose_at(s);
        let dp = (rel.translation.vector - want.translation.vector).norm();
        let dz = (rel.rotation * Vector3::z()).angle(&(want.rotation * Vector3::z()));
        max_p = max_p.max(dp);
        sum_p += dp;
        max_o = max_o.max(dz);
    }
    Ok((max_p, sum_p / (samples + 1) as f64, max_o))
}
