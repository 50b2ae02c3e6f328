//! The free moves around a path: the approach from wherever the robot is, the descent onto
//! a path's first point and the retreat from its last along the part normal, and short
//! multi-point joint moves (a trial's lifts between strokes).
//!
//! Every one is collision-checked on the job's collision world ([`FreeMoves`]: the cell's
//! members against each other and the job's obstacles, the tool and the part allowed to
//! touch), at ≤ 0.5° per joint. A move whose straight joint-space line is free stays that
//! line (a quintic in time, as before: the fast path); a blocked one is planned by
//! `p2p`'s RRT-Connect with shortcutting and timed by `p2p::timing` (chords and blends
//! re-checked); a lift that touches anything is refused, naming the pair.

use nalgebra::Vector3;
use shared::ik::{EnsembleIk, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::kinematics::JointLimits;
use shared::msg::StartPolicy;
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

use super::{Job, JobError};
use crate::collision::CollisionModel;
use crate::p2p::check::{ONE_DEGREE, VALIDATION_STEP, WorldChecker, segment_free};
use crate::p2p::search::rrt::{self, RrtSettings};
use crate::p2p::search::{Found, Problem};
use crate::p2p::timing::{TimingMethod, time_path_checked};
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
    /// No collision-free move (which move, the pair, why).
    Blocked(String),
}

impl core::fmt::Display for MoveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Spline(e) => write!(f, "planning a connecting move: {e}"),
            Self::Lift(e) => write!(f, "lifting off the surface: {e}"),
            Self::Blocked(e) => write!(f, "no collision-free move: {e}"),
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

/// The cell's free moves, collision-checked on the job's world (module docs).
#[derive(Debug, Clone)]
pub struct FreeMoves {
    ensemble: shared::kinematics::Ensemble,
    world: Option<CollisionModel>,
    names: Vec<String>,
    limits: Vec<JointLimits>,
    /// Budget of one blocked move's search (s).
    pub time_limit_s: f64,
}

impl FreeMoves {
    /// The free moves of `job`: its raster scenario's collision world (members, the job's
    /// obstacles, tool–part contact allowed); none when collision checking is off.
    pub fn of_job(job: &Job) -> Result<FreeMoves, JobError> {
        let world = super::raster::scenario(job)?.collision;
        Ok(FreeMoves::new(&job.cell.ensemble, world))
    }

    /// Free moves on `ensemble` checked against `world` (`None`: limits only).
    pub fn new(ensemble: &shared::kinematics::Ensemble, world: Option<CollisionModel>) -> FreeMoves {
        FreeMoves {
            ensemble: ensemble.clone(),
            world,
            names: ensemble.joint_names().to_vec(),
            limits: ensemble.limits().to_vec(),
            time_limit_s: 2.0,
        }
    }

    /// Whether moves are checked against a world.
    pub fn checks_collision(&self) -> bool {
        self.world.is_some()
    }

    /// A joint path a → b: the straight line when it is free, else RRT-Connect's (shortcut).
    pub fn path(&self, a: &[f64], b: &[f64], what: &str) -> Result<Vec<Vec<f64>>, MoveError> {
        let Some(world) = &self.world else { return Ok(vec![a.to_vec(), b.to_vec()]) };
        let mut c = WorldChecker::new(&self.ensemble, world);
        let mut scratch = Vec::new();
        if segment_free(&mut c, a, b, VALIDATION_STEP, &mut scratch) {
            return Ok(vec![a.to_vec(), b.to_vec()]);
        }
        for (end, q) in [("start", a), ("end", b)] {
            if let Some((x, y)) = c.first_touch(q) {
                return Err(MoveError::Blocked(format!("{what}: its {end} touches: {x} – {y}")));
            }
        }
        let lower: Vec<f64> = self.limits.iter().map(|l| l.lower).collect();
        let upper: Vec<f64> = self.limits.iter().map(|l| l.upper).collect();
        let p = Problem {
            start: a,
            goal: b,
            goal_tolerance: 0.0,
            lower: &lower,
            upper: &upper,
            deadline: std::time::Instant::now() + std::time::Duration::from_secs_f64(self.time_limit_s),
            seed: 0,
        };
        // Searched at the validation step itself: every edge of the path is then checked at
        // 0.5° (or 8.7 mm for a prismatic joint), with no separate re-validation.
        let settings = RrtSettings { step: VALIDATION_STEP, ..RrtSettings::default() };
        match rrt::plan(&mut c, &p, &settings).found {
            Found::Path(path) => Ok(path),
            Found::TimedOut => Err(MoveError::Blocked(format!("{what}: no path found within {} s", self.time_limit_s))),
            Found::Exhausted => Err(MoveError::Blocked(format!("{what}: RRT-Connect ran out of nodes"))),
        }
    }

    /// A timed free move a → b at `fraction` of the limits: the straight line as
    /// [`joint_move_at`] (quintic) when it is free, else the planned path timed with
    /// shortcut chords and blends (re-checked), starting now.
    pub fn joint_move(&self, a: &[f64], b: &[f64], fraction: f64, what: &str) -> Result<JointTrajectory, MoveError> {
        let path = self.path(a, b, what)?;
        if path.len() == 2 {
            return joint_move_at(a, b, &self.limits, fraction, &self.names);
        }
        let world = self.world.as_ref().expect("a detour needs a world");
        let mut c = WorldChecker::new(&self.ensemble, world);
        let limits: Vec<JointLimits> = crate::p2p::with_default_acceleration(&self.limits)
            .into_iter()
            .map(|mut l| {
                l.velocity *= fraction;
                l.acceleration *= fraction;
                l
            })
            .collect();
        let method = TimingMethod::Shortcut { max_deviation_rad: ONE_DEGREE };
        let (timed, _) = time_path_checked(&path, &limits, &self.names, method, &mut c, VALIDATION_STEP)
            .map_err(|e| MoveError::Spline(format!("{what}: {e}")))?;
        Ok(timed.trajectory.with_start(StartPolicy::Now))
    }

    /// Refuses a trajectory that touches anything at ≤ 0.5° per joint (naming the pair).
    pub fn check(&self, t: &JointTrajectory, what: &str) -> Result<(), MoveError> {
        let Some(world) = &self.world else { return Ok(()) };
        let mut c = WorldChecker::new(&self.ensemble, world);
        let n = t.spline.dim();
        let (mut qa, mut qb) = (vec![0.0; n], vec![0.0; n]);
        // Halve each interval until neighbouring samples are ≤ 0.5° apart in every joint.
        let mut stack = vec![(0.0, 1.0)];
        t.spline.position(0.0, &mut qa);
        if let Some((x, y)) = c.first_touch(&qa) {
            return Err(MoveError::Blocked(format!("{what} touches at its start: {x} – {y}")));
        }
        while let Some((s0, s1)) = stack.pop() {
            t.spline.position(s0, &mut qa);
            t.spline.position(s1, &mut qb);
            let gap = qa.iter().zip(&qb).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            if gap > VALIDATION_STEP && s1 - s0 > 1e-9 {
                let mid = 0.5 * (s0 + s1);
                stack.push((mid, s1));
                stack.push((s0, mid));
                continue;
            }
            if let Some((x, y)) = c.first_touch(&qb) {
                return Err(MoveError::Blocked(format!("{what} touches at s = {s1:.3}: {x} – {y}")));
            }
        }
        Ok(())
    }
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

/// The descent onto `path` and the retreat from it (IK of the lifted end poses, free moves
/// under half the speed limits, collision-checked by `free`).
pub fn connecting_moves(job: &Job, path: &JointTrajectory, free: &FreeMoves) -> Result<Connecting, MoveError> {
    let cell = &job.cell;
    let e = &cell.ensemble;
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
    let descend = free.joint_move(&q_above_start, &q_start, 0.5, "the descent")?;
    let retreat = free.joint_move(&q_end, &q_above_end, 0.5, "the retreat")?;
    Ok(Connecting { q_above_start, q_above_end, descend, retreat })
}
