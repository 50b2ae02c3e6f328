//! The request and result of one point-to-point problem: the JSON contract of `planner p2p`
//! (other tools drive it; keep every field name as it is).
//!
//! ```text
//! REQ: {"robot": {"urdf": PATH, "base": FRAME, "tip": FRAME, "srdf": PATH (optional)},
//!       "attached": [{"link": LINK, "name": N, "shape": SHAPE, "pose": POSE}],   (optional)
//!       "scene": [{"name": N, "shape": SHAPE, "pose": POSE}],        poses in the base frame
//!       "start": [..], "goal": [..],     joint values in chain order (rad or m)
//!       "goal_tolerance": 0.0,           ε of §3.2, max-norm over joints
//!       "planner": "auto" | "codes3" | "rrt-connect" | "ara-star" | "bfs",
//!       "time_limit_s": 5.0, "seed": 0,
//!       "subgoals": [[..], ..]}          (optional: configurations to pass through, §3.7)
//! SHAPE: {"box": [sx, sy, sz]} | {"sphere": r} | {"cylinder": {"radius": r, "length": l}}
//!        | {"mesh": {"path": PATH, "scale": [1, 1, 1]}}
//! POSE:  {"xyz": [x, y, z], "quat_xyzw": [qx, qy, qz, qw]}
//! ```
//!
//! Paths in a request are relative to the directory it was read from (the current directory
//! for `--batch`). Everything a request names is checked before any planning: a bad field is
//! a [`RequestError`] naming it and its value.

use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use shared::math::Pose;
use shared::msg::TrajectoryFile;

/// One point-to-point problem (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Request {
    /// The robot and its chain.
    pub robot: RobotSpec,
    /// Bodies carried by links of the chain (a tool, a gripped part).
    #[serde(default)]
    pub attached: Vec<Attached>,
    /// Fixed obstacles, posed in the chain's base frame.
    #[serde(default)]
    pub scene: Vec<SceneObject>,
    /// Start configuration, chain order.
    pub start: Vec<f64>,
    /// Goal configuration, chain order.
    pub goal: Vec<f64>,
    /// ε of §3.2: a configuration within this max-norm distance of the goal is a goal.
    #[serde(default)]
    pub goal_tolerance: f64,
    /// Which planner.
    #[serde(default)]
    pub planner: PlannerName,
    /// Wall-clock budget (s).
    #[serde(default = "default_time_limit")]
    pub time_limit_s: f64,
    /// Seed of every random choice (same request and seed: the same result).
    #[serde(default)]
    pub seed: u64,
    /// Intermediate configurations to pass through, in order (§3.7: the human subgoal; any
    /// caller may give them). Optional; not part of the chapter's request.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub subgoals: Vec<Vec<f64>>,
}

fn default_time_limit() -> f64 {
    5.0
}

/// The robot of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// URDF file.
    pub urdf: String,
    /// First link of the chain (its frame is the request's frame).
    pub base: String,
    /// Last link of the chain.
    pub tip: String,
    /// MoveIt SRDF whose `<disable_collisions>` pairs are not checked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub srdf: Option<String>,
}

/// A body carried by a link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attached {
    /// The carrying link (a link of the chain).
    pub link: String,
    /// Its name (in messages and contact reports).
    pub name: String,
    /// Its shape.
    pub shape: ShapeSpec,
    /// Its pose in the link's frame.
    #[serde(default)]
    pub pose: PoseSpec,
}

/// A fixed obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Its name.
    pub name: String,
    /// Its shape.
    pub shape: ShapeSpec,
    /// Its pose in the base frame.
    #[serde(default)]
    pub pose: PoseSpec,
}

/// A shape (a cylinder runs along its z axis).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Full side lengths (m).
    Box([f64; 3]),
    /// Radius (m).
    Sphere(f64),
    /// Cylinder along z.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full length (m).
        length: f64,
    },
    /// A mesh file (STL, OBJ, DAE): one convex piece per object of the file.
    Mesh {
        /// The file (relative to the request's directory).
        path: String,
        /// Scale along x, y, z.
        #[serde(default = "unit_scale")]
        scale: [f64; 3],
    },
}

fn unit_scale() -> [f64; 3] {
    [1.0; 3]
}

/// A pose: translation (m) and unit quaternion (x, y, z, w).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Rotation as a quaternion, x y z w (normalised here; zero is an error).
    #[serde(default = "identity_quat")]
    pub quat_xyzw: [f64; 4],
}

fn identity_quat() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

impl Default for PoseSpec {
    fn default() -> Self {
        PoseSpec { xyz: [0.0; 3], quat_xyzw: identity_quat() }
    }
}

impl PoseSpec {
    /// The pose, or why not (`field` names it).
    pub fn to_pose(&self, field: &str) -> Result<Pose, RequestError> {
        if self.xyz.iter().chain(&self.quat_xyzw).any(|v| !v.is_finite()) {
            return Err(RequestError::new(field, format!("{self:?} has a value that is not finite")));
        }
        let [x, y, z, w] = self.quat_xyzw;
        let n = (x * x + y * y + z * z + w * w).sqrt();
        if n < 1e-9 {
            return Err(RequestError::new(format!("{field}.quat_xyzw"), format!("{:?} has no length", self.quat_xyzw)));
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        Ok(Pose::from_parts(Translation3::from(self.xyz), q.to_rotation_matrix()))
    }

    /// The spec of a pose.
    pub fn of(p: &Pose) -> PoseSpec {
        let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
        PoseSpec { xyz: p.translation.vector.into(), quat_xyzw: [q.i, q.j, q.k, q.w] }
    }
}

/// Which planner answers a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerName {
    /// The straight line when it is free, else CODES3.
    #[default]
    Auto,
    /// Chapter 3's context-dependent search (Algorithm 1).
    Codes3,
    /// Bidirectional RRT with shortcutting (the chapter's Bi-RRT).
    RrtConnect,
    /// ARA*, f = g + 5·k^c, ±1° joint primitives.
    AraStar,
    /// Best-first search, f = k^c, ±1° joint primitives.
    Bfs,
}

impl PlannerName {
    /// Every planner name, as in requests.
    pub const ALL: [PlannerName; 5] =
        [PlannerName::Auto, PlannerName::Codes3, PlannerName::RrtConnect, PlannerName::AraStar, PlannerName::Bfs];

    /// The name as in requests and results.
    pub fn as_str(self) -> &'static str {
        match self {
            PlannerName::Auto => "auto",
            PlannerName::Codes3 => "codes3",
            PlannerName::RrtConnect => "rrt-connect",
            PlannerName::AraStar => "ara-star",
            PlannerName::Bfs => "bfs",
        }
    }
}

/// How a request ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A collision-free path, checked exactly.
    Solved,
    /// The search space was exhausted (or the goal is sealed off): there is no path at the
    /// planner's resolution.
    NoPath,
    /// The time limit ended the search.
    TimedOut,
    /// The start is in collision or outside the limits (the reason names the pair or joint).
    InvalidStart,
    /// The goal is in collision or outside the limits.
    InvalidGoal,
    /// The request itself is unusable (a field, a file): the reason names it.
    InvalidRequest,
}

/// The answer to a [`Request`] (module docs; `path` runs from the start to the goal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct P2pResult {
    /// How it ended.
    pub status: Status,
    /// Why, in words (empty when solved).
    pub reason: String,
    /// The planner that answered (`auto` names the one it chose).
    pub planner: String,
    /// Wall-clock planning time (s); the one field that differs between identical runs.
    pub planning_time_s: f64,
    /// Search nodes expanded (RRT: tree nodes added).
    pub expanded: u64,
    /// Configurations checked for collision (planner and final validation).
    pub collision_checks: u64,
    /// Waypoints, start first, goal last (empty unless solved).
    pub path: Vec<Vec<f64>>,
    /// Duration of the timed trajectory (s; 0 unless solved).
    pub execution_time_s: f64,
    /// The timed trajectory, as `planner send` reads it (absent unless solved).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryFile>,
}

impl P2pResult {
    /// A result without a path.
    pub fn failed(status: Status, reason: impl Into<String>, planner: PlannerName) -> P2pResult {
        P2pResult {
            status,
            reason: reason.into(),
            planner: planner.as_str().to_string(),
            planning_time_s: 0.0,
            expanded: 0,
            collision_checks: 0,
            path: Vec::new(),
            execution_time_s: 0.0,
            trajectory: None,
        }
    }
}

/// A field of a request that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct RequestError {
    /// The field (`scene[2].shape.box`).
    pub field: String,
    /// What is wrong with it, with its value.
    pub reason: String,
}

impl RequestError {
    /// A bad field.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> RequestError {
        RequestError { field: field.into(), reason: reason.into() }
    }
}

impl core::fmt::Display for RequestError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl core::error::Error for RequestError {}

impl Request {
    /// Parses a request from JSON; a syntax or shape error names the field path.
    pub fn from_json(text: &str) -> Result<Request, RequestError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let req: Request = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            RequestError::new(if path == "." { "request".to_string() } else { path }, e.into_inner().to_string())
        })?;
        req.check_numbers()?;
        Ok(req)
    }

    /// The numbers that need no model: finite, in range.
    fn check_numbers(&self) -> Result<(), RequestError> {
        if !(self.goal_tolerance.is_finite() && self.goal_tolerance >= 0.0) {
            return Err(RequestError::new("goal_tolerance", format!("{} must be finite and not negative", self.goal_tolerance)));
        }
        if !(self.time_limit_s.is_finite() && self.time_limit_s > 0.0) {
            return Err(RequestError::new("time_limit_s", format!("{} must be finite and positive", self.time_limit_s)));
        }
        let named = [("start".to_string(), &self.start), ("goal".to_string(), &self.goal)];
        let subs = self.subgoals.iter().enumerate().map(|(k, q)| (format!("subgoals[{k}]"), q));
        for (name, q) in named.into_iter().chain(subs) {
            if let Some(i) = q.iter().position(|v| !v.is_finite()) {
                return Err(RequestError::new(format!("{name}[{i}]"), format!("{} is not finite", q[i])));
            }
        }
        Ok(())
    }
}

/// A path of a request, resolved against the directory the request came from.
pub fn resolve(dir: &Path, path: &str) -> PathBuf {
    let p = Path::new(path);
    if p.is_absolute() { p.to_path_buf() } else { dir.join(p) }
}
