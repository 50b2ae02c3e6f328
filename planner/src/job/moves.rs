//! The free moves around a path: joint-space lines (the approach from wherever the robot
//! is), the descent onto a path's first point and the retreat from its last along the part
//! normal, and short multi-point joint moves (a trial's lifts between strokes).
//!
//! These are straight lines in joint space, checked against the joint limits but not yet
//! against collision: chapter 3's point-to-point planner replaces them.

use nalgebra::Vector3;
use shared::ik::{EnsembleIk, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::kinematics::JointLimits;
use shared::msg::StartPolicy;
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

use super::Job;
use crate::trajectory::JointTrajectory;

/// Height of the descent and the retreat above the part surface (m).
pub const LIFT_M: f64 = 0.03;

/// Why a free move could not be planned.
#[derive(Debug, Clone, PartialEq)]
pub enum MoveError {
    /// The spline or its timing could not be built (the reason).
    Spline(String),
    /// The lifted pose has no IK solution near the path's end (which end, and why).
    Lift(String),
}

impl core::fmt::Display for MoveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Spline(e) => write!(f, "planning a connecting move: {e}"),
            Self::Lift(e) => write!(f, "lifting off the surface: {e}"),
        }
    }
}

impl core::error::Error for MoveError {}

fn spline_err(e: impl core::fmt::Display) -> MoveError {
    MoveError::Spline(e.to_string())
}

/// The speed and acceleration bounds of a move at `fraction` of the joint limits.
fn scaled(limits: &[JointLimits], fraction: f64) -> (Vec<f64>, Vec<f64>) {
    (limits.iter().map(|l| fraction * l.velocity).collect(), limits.iter().map(|l| fraction * l.acceleration).collect())
}

/// A straight joint-space move from `a` to `b`, quintic in time, under half the speed and
/// acceleration limits.
pub fn joint_move(a: &[f64], b: &[f64], limits: &[JointLimits], names: &[String]) -> Result<JointTrajectory, MoveError> {
    joint_move_at(a, b, limits, 0.5, names)
}

/// [`joint_move`] under `fraction` of the limits.
pub fn joint_move_at(
    a: &[f64],
    b: &[f64],
    limits: &[JointLimits],
    fraction: f64,
    names: &[String],
) -> Result<JointTrajectory, MoveError> {
    let n = a.len();
    let m = 6;
    let ctrl: Vec<f64> = (0..m).flat_map(|i| (0..n).map(move |j| a[j] + (b[j] - a[j]) * i as f64 / (m - 1) as f64)).collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, m), ctrl).map_err(spline_err)?;
    let (v, acc) = scaled(limits, fraction);
    let t = min_duration(&sp, TimeProfile::Quintic, &v, &acc).map_err(spline_err)?;
    let timing = TimeScaling::new(TimeProfile::Quintic, t.max(0.5)).map_err(spline_err)?;
    Ok(JointTrajectory::new(names, sp, timing, StartPolicy::Now))
}

/// A joint-space move on a cubic B-spline with control points `ctrl` (uniform clamped knots,
/// linear in time) lasting `duration_s`, or longer where half the joint limits need it.
/// Repeating the first and last point twice starts and ends at rest; four equal points in a
/// row hold that configuration for one span.
pub fn spline_move(
    ctrl: &[&[f64]],
    duration_s: f64,
    limits: &[JointLimits],
    names: &[String],
) -> Result<JointTrajectory, MoveError> {
    let n = limits.len();
    let flat: Vec<f64> = ctrl.iter().flat_map(|q| q.iter().copied()).collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, ctrl.len()), flat).map_err(spline_err)?;
    let (v, acc) = scaled(limits, 0.5);
    let t = min_duration(&sp, TimeProfile::Linear, &v, &acc).map_err(spline_err)?;
    let timing = TimeScaling::new(TimeProfile::Linear, t.max(duration_s)).map_err(spline_err)?;
    Ok(JointTrajectory::new(names, sp, timing, StartPolicy::Queued))
}

/// The moves around a path on the part: a descent from [`LIFT_M`] above its first point
/// along the part normal, and a retreat to [`LIFT_M`] above its last.
#[derive(Debug, Clone)]
pub struct Connecting {
    /// The configuration above the path's first point (where the approach ends).
    pub q_above_start: Vec<f64>,
    /// The configuration above its last point (where the retreat ends).
    pub q_above_end: Vec<f64>,
    /// From there onto the path's first point.
    pub descend: JointTrajectory,
    /// From the path's last point up.
    pub retreat: JointTrajectory,
}

/// The descent onto `path` and the retreat from it (IK of the lifted end poses, joint moves
/// under half the speed limits).
pub fn connecting_moves(job: &Job, path: &JointTrajectory) -> Result<Connecting, MoveError> {
    let cell = &job.cell;
    let e = &cell.ensemble;
    let names: Vec<String> = e.joint_names().to_vec();
    let limits = e.limits();
    let lift = |q: &[f64], which: &str| -> Result<Vec<f64>, MoveError> {
        let mut scratch = e.scratch();
        e.update(q, &mut scratch).map_err(|err| MoveError::Lift(format!("{which}: {err}")))?;
        let lifted = nalgebra::Translation3::new(0.0, 0.0, LIFT_M) * e.relative_pose(&scratch, cell.tool, cell.part);
        let mut ik = EnsembleIk::new(e, IkSettings { max_restarts: 0, max_iterations: 200, ..IkSettings::default() })
            .map_err(|err| MoveError::Lift(err.to_string()))?;
        let target = RelativeTarget {
            frame: cell.tool,
            reference: cell.part,
            point: Vector3::zeros(),
            target: PoseTarget {
                pose: lifted,
                position: PositionMatch::Exact,
                orientation: OrientationMatch::Axis { axis: [0.0, 0.0, 1.0] },
            },
        };
        let mut out = vec![0.0; e.dof()];
        ik.solve(&[target], q, &mut out).map_err(|err| MoveError::Lift(format!("{which}: {err}")))?;
        Ok(out)
    };
    let q_start = path.start_q();
    let q_end = path.end_q();
    let q_above_start = lift(&q_start, "above the first point")?;
    let q_above_end = lift(&q_end, "above the last point")?;
    let descend = joint_move(&q_above_start, &q_start, limits, &names)?;
    let retreat = joint_move(&q_end, &q_above_end, limits, &names)?;
    Ok(Connecting { q_above_start, q_above_end, descend, retreat })
}
