//! The raster job's planner: the first half of the dissertation's chapter 4 pipeline
//! (Algorithm 3, `GetSplineSeed`): sample the workspace path, solve IK for all arms at every
//! waypoint seeded from its neighbour so the branch stays continuous, fit joint B-splines
//! through the IK solutions (eq 4.24) with as many control points as it takes to keep the tool
//! on the path, then time the splines under the joint speed limits and the requested feed.
//! The optimisation stages that follow in the dissertation (successive refinement, collision)
//! are the `pathcon` planner's.

use std::time::Instant;

use nalgebra::Vector3;
use serde::Serialize;
use shared::config::Cell;
use shared::ik::{EnsembleIk, IkError, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::msg::{StartPolicy, Trajectory};
use shared::spline::{BSpline, FitOptions, Quantity, TimeScaling, fit, min_duration_detail};

use super::{Job, JobError};
use crate::path::Path;
use crate::trajectory::JointTrajectory;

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
    pub trajectory: JointTrajectory,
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
    let trajectory = JointTrajectory::new(&names, spline, timing, StartPolicy::Now);
    let mut msg = Trajectory::boxed();
    trajectory.write_wire(&mut msg).map_err(|err| JobError::Fit(err.to_string()))?;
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
    Ok(Planned { report, trajectory })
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
