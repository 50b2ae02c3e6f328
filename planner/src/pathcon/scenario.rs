//! Scenario files: the cell, the path constraints and their tolerances, the process and the
//! solver settings of one path-constrained planning problem (schema: docs/SCENARIOS.md).
//!
//! Loading checks everything the solver relies on and names the field and value of the first
//! thing wrong (`paths[1].shape.radius_m = -0.1: must be positive`).

use nalgebra::{Unit, Vector3};
use serde::Deserialize;
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::ik::{OrientationMatch, PoseTarget, PositionMatch};
use shared::kinematics::FrameId;
use shared::math::pose_from_xyz_rpy;

use super::curve::Curve;
use crate::collision::{CollisionConfig, CollisionError, CollisionModel, Obstacle, ObstacleConfig};
use crate::path::Path;

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Short name (reports, bench tables).
    pub name: String,
    /// One line on what it is.
    #[serde(default)]
    pub description: String,
    /// The cell file, relative to the scenario file.
    pub cell: String,
    /// Start configuration for the first IK solve (default: the cell's home).
    #[serde(default)]
    pub start: Option<Vec<f64>>,
    /// The path constraints, all parametrised by the same s ∈ [0, 1].
    pub paths: Vec<PathConfig>,
    /// Process constraints and timing.
    #[serde(default)]
    pub process: ProcessConfig,
    /// Solver settings.
    #[serde(default)]
    pub solver: SolverConfig,
    /// Static obstacles (fixed to the world or to a link).
    #[serde(default)]
    pub obstacles: Vec<ObstacleConfig>,
    /// Collision settings.
    #[serde(default)]
    pub collision: CollisionConfig,
}

/// One path constraint c_i(s).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathConfig {
    /// The moving frame, `member/link` (default: the cell's tool).
    #[serde(default)]
    pub frame: Option<String>,
    /// The frame the curve is given in, `member/link` or `world` (default: the cell's part).
    #[serde(default)]
    pub reference: Option<String>,
    /// "exact" (eq 4.12), "ball" (eq 4.13) or "free".
    #[serde(default = "exact")]
    pub position: String,
    /// Ball radius β for `position = "ball"` (m).
    #[serde(default)]
    pub ball_radius_m: f64,
    /// "full" (eq 4.14), "axis" (eq 4.15), "cone" (eq 4.16) or "free".
    #[serde(default = "full")]
    pub orientation: String,
    /// The axis, in the moving frame, for "axis" and "cone".
    #[serde(default = "z_axis")]
    pub axis: [f64; 3],
    /// Cone half-angle ψ for "cone" (rad).
    #[serde(default)]
    pub cone_half_angle_rad: f64,
    /// The curve.
    pub shape: ShapeConfig,
}

fn exact() -> String {
    "exact".into()
}

fn full() -> String {
    "full".into()
}

fn z_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A curve, by kind.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeConfig {
    /// Zig-zag over the reference frame's xy plane, tool z into it.
    Raster {
        /// Extent along x (m).
        width_m: f64,
        /// Extent along y (m).
        height_m: f64,
        /// Lines.
        passes: usize,
        /// Height above the plane (m).
        #[serde(default)]
        standoff_m: f64,
    },
    /// A start pose rotated about an axis.
    Arc {
        /// A point on the axis (m).
        center: [f64; 3],
        /// Axis direction.
        axis: [f64; 3],
        /// Rotation over the path (rad).
        angle_rad: f64,
        /// Start position (m).
        start_xyz: [f64; 3],
        /// Start orientation, roll-pitch-yaw (rad).
        start_rpy: [f64; 3],
    },
    /// Poses as `[x, y, z, roll, pitch, yaw]`.
    Waypoints {
        /// At least two.
        poses: Vec<[f64; 6]>,
    },
    /// A sine wave over a line.
    Sine {
        /// Start of the centre line (m).
        start: [f64; 3],
        /// End of the centre line (m).
        end: [f64; 3],
        /// Direction of the oscillation.
        across: [f64; 3],
        /// Amplitude (m).
        amplitude_m: f64,
        /// Full periods.
        cycles: f64,
        /// Constant orientation (rad).
        rpy: [f64; 3],
    },
    /// One pose, held all along.
    Fixed {
        /// Position (m).
        xyz: [f64; 3],
        /// Orientation (rad).
        rpy: [f64; 3],
    },
}

/// Process constraints and timing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessConfig {
    /// Feed speed along the first path at cruise (m/s); for a path that does not move its
    /// origin, the duration is set by the joint limits alone.
    #[serde(default = "feed")]
    pub tool_speed_mps: f64,
    /// The slowest feed the process accepts (m/s): if the joint speed limits force the cruise
    /// below it, the plan fails naming this constraint. 0 = no minimum.
    #[serde(default)]
    pub min_tool_speed_mps: f64,
    /// Cyclic motion (eq 4.20): the trajectory must end in the configuration it starts in.
    #[serde(default)]
    pub cyclic: bool,
    /// A member whose first three joints are a planar base (x, y prismatic, yaw revolute)
    /// that cannot slide sideways (eq 4.19: a differential-drive or car-like base).
    #[serde(default)]
    pub nonholonomic_base: Option<String>,
    /// Joint acceleration bound for the time scaling (rad/s² or m/s²), for every joint whose
    /// URDF gives none or a larger one.
    #[serde(default)]
    pub max_joint_acceleration: Option<f64>,
    /// Sideways slip the non-holonomic base may accumulate over the whole path (m).
    #[serde(default = "slip")]
    pub max_lateral_slip_m: f64,
    /// Time profile.
    #[serde(default)]
    pub profile: shared::spline::ProfileKind,
    /// For "trapezoid": fraction of the time spent accelerating (each end).
    #[serde(default = "blend")]
    pub blend_fraction: f64,
}

fn feed() -> f64 {
    0.05
}

fn slip() -> f64 {
    0.005
}

fn blend() -> f64 {
    0.1
}

impl Default for ProcessConfig {
    fn default() -> Self {
        ProcessConfig {
            tool_speed_mps: feed(),
            min_tool_speed_mps: 0.0,
            cyclic: false,
            nonholonomic_base: None,
            max_joint_acceleration: None,
            max_lateral_slip_m: slip(),
            profile: shared::spline::ProfileKind::Trapezoid,
            blend_fraction: blend(),
        }
    }
}

/// Solver settings; the defaults are what the bench uses.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Wall-clock limit for the whole plan (s).
    #[serde(default = "time_limit")]
    pub time_limit_s: f64,
    /// Largest position error along the path the output may have (m).
    #[serde(default = "pos_tol")]
    pub position_tolerance_m: f64,
    /// Largest orientation error (rad) for "full" and "axis" matches.
    #[serde(default = "ori_tol")]
    pub orientation_tolerance_rad: f64,
    /// Validation density relative to the optimizer's samples (≥ 10 for the checks).
    #[serde(default = "density")]
    pub check_density: usize,
    /// Samples per curvature peak (the constant of δ ∝ 1/N_peaks, eq 4.22).
    #[serde(default = "per_peak")]
    pub samples_per_peak: usize,
    /// Largest spacing of the optimizer's samples along a path (m).
    #[serde(default = "spacing")]
    pub max_sample_spacing_m: f64,
    /// Most control points per joint (the wire message's capacity bounds it too).
    #[serde(default = "max_ctrl")]
    pub max_ctrl: usize,
    /// Weight of the execution-time surrogate (eq 4.18) against pose error (m per unit).
    #[serde(default = "time_weight")]
    pub time_weight: f64,
    /// Random restarts for the first IK solve.
    #[serde(default = "restarts")]
    pub ik_restarts: usize,
    /// How the IK branch of the whole path is chosen at its first sample.
    #[serde(default)]
    pub first_branch: FirstBranch,
    /// What follows the seed: the successive refinement, or none.
    #[serde(default)]
    pub refinement: Refinement,
}

/// What follows the seed fit (eq 4.24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Refinement {
    /// Successive refinement with Levenberg–Marquardt (pose + time surrogate, process
    /// constraints, collision), Algorithm 2: the planner's default.
    #[default]
    Full,
    /// The seed only (Algorithm 3, `GetSplineSeed`): IK at the samples, a least-squares fit
    /// grown ×1.3 in control points until the dense check holds; collision is checked, not
    /// avoided. The redundancy stays where IK continuation from the start put it, spread over
    /// all joints — what a sanding trial on a redundant cell wants (the time surrogate of the
    /// full refinement moves motion onto the fastest joints, here the part holder's wrist,
    /// at accelerations its drive cannot track).
    SeedOnly,
}

/// How the first sample's IK solution — and with it the branch the whole path follows — is
/// chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstBranch {
    /// The solution farthest from the joint limits among 25 seeds around the start
    /// configuration: the path does not begin against a limit (scenarios' default).
    #[default]
    LimitMargin,
    /// The solution nearest the start configuration (seeded there, restarts only if that
    /// fails): for a job that starts where the robot is, so the free move to the path stays
    /// short and on the robot's own branch.
    NearStart,
}

fn time_limit() -> f64 {
    10.0
}
fn pos_tol() -> f64 {
    1e-3
}
fn ori_tol() -> f64 {
    0.01
}
fn density() -> usize {
    10
}
fn per_peak() -> usize {
    8
}
fn spacing() -> f64 {
    0.02
}
fn max_ctrl() -> usize {
    400
}
fn time_weight() -> f64 {
    1e-3
}
fn restarts() -> usize {
    60
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            time_limit_s: time_limit(),
            position_tolerance_m: pos_tol(),
            orientation_tolerance_rad: ori_tol(),
            check_density: density(),
            samples_per_peak: per_peak(),
            max_sample_spacing_m: spacing(),
            max_ctrl: max_ctrl(),
            time_weight: time_weight(),
            ik_restarts: restarts(),
            first_branch: FirstBranch::default(),
            refinement: Refinement::default(),
        }
    }
}

/// A path constraint ready for the solver.
#[derive(Debug, Clone)]
pub struct PathConstraint {
    /// `paths[i]` with its frames, for messages.
    pub label: String,
    /// Moving frame.
    pub frame: FrameId,
    /// Reference frame.
    pub reference: FrameId,
    /// The curve.
    pub curve: Curve,
    /// Position requirement.
    pub position: PositionMatch,
    /// Orientation requirement.
    pub orientation: OrientationMatch,
}

impl PathConstraint {
    /// The pose target at s.
    pub fn target_at(&self, s: f64) -> PoseTarget {
        PoseTarget { pose: self.curve.pose_at(s), position: self.position, orientation: self.orientation }
    }
}

/// What is wrong with a scenario: the field (dotted path) and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// File and field.
    pub field: String,
    /// The rule broken, with the value.
    pub reason: String,
}

impl core::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl core::error::Error for ScenarioError {}

/// A loaded scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Where it came from.
    pub file: FileRef,
    /// As written.
    pub config: ScenarioConfig,
    /// The cell.
    pub cell: Cell,
    /// The path constraints.
    pub paths: Vec<PathConstraint>,
    /// Start configuration of the first IK solve.
    pub start: Vec<f64>,
    /// Collision model (None when disabled or nothing to check).
    pub collision: Option<CollisionModel>,
    /// Joint indices (x, y, yaw) of the non-holonomic base, if any.
    pub nonholonomic: Option<[usize; 3]>,
}

impl From<CollisionError> for ScenarioError {
    fn from(e: CollisionError) -> Self {
        ScenarioError { field: e.field().to_string(), reason: e.reason() }
    }
}

pub(super) fn err(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError { field: field.into(), reason: reason.into() }
}

fn positive(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(err(field, format!("{v} must be positive"))) }
}

fn finite(field: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(err(field, format!("{v:?} must be finite"))) }
}

fn unit(field: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>, ScenarioError> {
    finite(field, &v)?;
    let a = Vector3::from(v);
    if a.norm() < 1e-9 {
        return Err(err(field, format!("{v:?} is not a direction")));
    }
    Ok(Unit::new_normalize(a))
}

impl Scenario {
    /// Reads a scenario and its cell.
    pub fn load(file: FileRef) -> Result<Scenario, ScenarioError> {
        let text = file.read().map_err(|e| err(file.display(), e))?;
        Self::from_toml(file, &text)
    }

    /// Parses a scenario whose text is `text` (relative paths resolve against `file`).
    pub fn from_toml(file: FileRef, text: &str) -> Result<Scenario, ScenarioError> {
        let config: ScenarioConfig =
            toml::from_str(text).map_err(|e| err(file.display(), e.to_string().trim_end().to_string()))?;
        Self::from_config(file, config)
    }

    /// Checks and builds a scenario as written (relative paths resolve against `file`): how a
    /// job poses its path to the planner.
    pub fn from_config(file: FileRef, config: ScenarioConfig) -> Result<Scenario, ScenarioError> {
        let cell = Cell::load(&file.relative(&config.cell)).map_err(|e| err("cell", e.to_string()))?;
        let e = &cell.ensemble;
        if config.paths.is_empty() {
            return Err(err("paths", "at least one [[paths]] is needed"));
        }
        let frame = |field: &str, name: &Option<String>, default: FrameId| -> Result<FrameId, ScenarioError> {
            match name {
                None => Ok(default),
                Some(n) => e.frame(n).map_err(|_| {
                    err(
                        field,
                        format!("'{n}' is not a frame of cell '{}' (frames: {})", cell.config.name, e.frame_names().join(", ")),
                    )
                }),
            }
        };
        let mut paths = Vec::new();
        for (i, p) in config.paths.iter().enumerate() {
            let f = |name: &str| format!("paths[{i}].{name}");
            let moving = frame(&f("frame"), &p.frame, cell.tool)?;
            let reference = frame(&f("reference"), &p.reference, cell.part)?;
            if moving == reference {
                return Err(err(f("reference"), "is the moving frame itself"));
            }
            let position = match p.position.as_str() {
                "exact" => PositionMatch::Exact,
                "ball" => {
                    positive(&f("ball_radius_m"), p.ball_radius_m)?;
                    PositionMatch::Ball { radius_m: p.ball_radius_m }
                }
                "free" => PositionMatch::Free,
                other => return Err(err(f("position"), format!("'{other}' is not one of exact, ball, free"))),
            };
            let axis = unit(&f("axis"), p.axis)?;
            let axis = [axis.x, axis.y, axis.z];
            let orientation = match p.orientation.as_str() {
                "full" => OrientationMatch::Full,
                "axis" => OrientationMatch::Axis { axis },
                "cone" => {
                    let a = p.cone_half_angle_rad;
                    if !(a.is_finite() && a > 0.0 && a < core::f64::consts::PI) {
                        return Err(err(f("cone_half_angle_rad"), format!("{a} must be in (0, π)")));
                    }
                    OrientationMatch::Cone { axis, half_angle_rad: a }
                }
                "free" => OrientationMatch::Free,
                other => return Err(err(f("orientation"), format!("'{other}' is not one of full, axis, cone, free"))),
            };
            if matches!(position, PositionMatch::Free) && matches!(orientation, OrientationMatch::Free) {
                return Err(err(f("position"), "position and orientation are both free: the path constrains nothing"));
            }
            let curve = build_curve(&f("shape"), &p.shape)?;
            let label = format!("paths[{i}] ({} in {})", e.frame_name(moving), e.frame_name(reference));
            paths.push(PathConstraint { label, frame: moving, reference, curve, position, orientation });
        }
        let pr = &config.process;
        positive("process.tool_speed_mps", pr.tool_speed_mps)?;
        if !(pr.min_tool_speed_mps.is_finite() && pr.min_tool_speed_mps >= 0.0 && pr.min_tool_speed_mps <= pr.tool_speed_mps) {
            return Err(err(
                "process.min_tool_speed_mps",
                format!("{} must be in [0, tool_speed_mps = {}]", pr.min_tool_speed_mps, pr.tool_speed_mps),
            ));
        }
        super::time_profile(pr).map_err(|r| err("process.profile", r))?;
        let so = &config.solver;
        positive("solver.time_limit_s", so.time_limit_s)?;
        positive("solver.position_tolerance_m", so.position_tolerance_m)?;
        positive("solver.orientation_tolerance_rad", so.orientation_tolerance_rad)?;
        positive("solver.max_sample_spacing_m", so.max_sample_spacing_m)?;
        if !(so.time_weight.is_finite() && so.time_weight >= 0.0) {
            return Err(err("solver.time_weight", format!("{} must not be negative", so.time_weight)));
        }
        if so.check_density == 0 {
            return Err(err("solver.check_density", "0 must be at least 1"));
        }
        if so.samples_per_peak == 0 {
            return Err(err("solver.samples_per_peak", "0 must be at least 1"));
        }
        if so.max_ctrl < 4 {
            return Err(err("solver.max_ctrl", format!("{} must be at least 4 (a cubic)", so.max_ctrl)));
        }
        let start = match &config.start {
            None => cell.home.clone(),
            Some(q) => {
                if q.len() != e.dof() {
                    return Err(err("start", format!("has {} values, the cell has {} joints", q.len(), e.dof())));
                }
                finite("start", q)?;
                for (j, (v, l)) in q.iter().zip(e.limits()).enumerate() {
                    if !l.contains(*v, 1e-9) {
                        return Err(err(
                            format!("start[{j}]"),
                            format!("{v} is outside joint '{}' limits [{}, {}]", e.joint_names()[j], l.lower, l.upper),
                        ));
                    }
                }
                q.clone()
            }
        };
        let nonholonomic = match &config.process.nonholonomic_base {
            None => None,
            Some(name) => {
                let f = "process.nonholonomic_base";
                let (chain, range) = e.member(name).ok_or_else(|| err(f, format!("'{name}' is not a member of the cell")))?;
                use shared::kinematics::JointKind;
                let j = chain.joints();
                let ok = j.len() >= 3
                    && j[0].kind == JointKind::Prismatic
                    && j[1].kind == JointKind::Prismatic
                    && matches!(j[2].kind, JointKind::Revolute | JointKind::Continuous);
                if !ok {
                    return Err(err(
                        f,
                        format!("member '{name}' does not start with x, y (prismatic) and yaw (revolute) joints"),
                    ));
                }
                Some([range.start, range.start + 1, range.start + 2])
            }
        };
        if let Some(a) = config.process.max_joint_acceleration
            && !(a.is_finite() && a > 0.0)
        {
            return Err(err("process.max_joint_acceleration", format!("{a} must be positive")));
        }
        if !(config.process.max_lateral_slip_m.is_finite() && config.process.max_lateral_slip_m > 0.0) {
            return Err(err("process.max_lateral_slip_m", format!("{} must be positive", config.process.max_lateral_slip_m)));
        }
        let cell_file = file.relative(&config.cell);
        let frames: Vec<_> = paths.iter().map(|p| (p.frame, p.reference)).collect();
        let collision = if config.collision.enabled {
            let obstacles = Obstacle::from_configs(&config.obstacles, &file)?;
            let m = CollisionModel::build(e, &cell.config, &cell_file, &obstacles, &config.collision, &frames)?;
            (!m.pairs.is_empty()).then_some(m)
        } else {
            None
        };
        Ok(Scenario { file, config, cell, paths, start, collision, nonholonomic })
    }
}

fn build_curve(field: &str, s: &ShapeConfig) -> Result<Curve, ScenarioError> {
    let f = |name: &str| format!("{field}.{name}");
    match s {
        ShapeConfig::Raster { width_m, height_m, passes, standoff_m } => Path::raster(*width_m, *height_m, *passes, *standoff_m)
            .map(Curve::Raster)
            .map_err(|e| err(f(e.field), format!("{} {}", e.value, e.rule))),
        ShapeConfig::Arc { center, axis, angle_rad, start_xyz, start_rpy } => {
            finite(&f("center"), center)?;
            finite(&f("start_xyz"), start_xyz)?;
            finite(&f("start_rpy"), start_rpy)?;
            let axis = unit(&f("axis"), *axis)?;
            if !(angle_rad.is_finite() && angle_rad.abs() > 1e-6) {
                return Err(err(f("angle_rad"), format!("{angle_rad} must be a non-zero angle")));
            }
            // A path, not a spin: beyond a hundred turns nothing samples it (and 1e300 rad
            // made the sample count overflow).
            if angle_rad.abs() > 200.0 * core::f64::consts::PI {
                return Err(err(
                    f("angle_rad"),
                    format!("{angle_rad:e} is more than 100 turns (±{:.1} rad)", 200.0 * core::f64::consts::PI),
                ));
            }
            Ok(Curve::Arc {
                center: Vector3::from(*center),
                axis,
                angle_rad: *angle_rad,
                start: pose_from_xyz_rpy(*start_xyz, *start_rpy),
            })
        }
        ShapeConfig::Waypoints { poses } => {
            if poses.len() < 2 {
                return Err(err(f("poses"), format!("{} poses: at least 2 are needed", poses.len())));
            }
            for (k, p) in poses.iter().enumerate() {
                finite(&f(&format!("poses[{k}]")), p)?;
            }
            Ok(Curve::waypoints(poses.iter().map(|p| pose_from_xyz_rpy([p[0], p[1], p[2]], [p[3], p[4], p[5]])).collect()))
        }
        ShapeConfig::Sine { start, end, across, amplitude_m, cycles, rpy } => {
            finite(&f("start"), start)?;
            finite(&f("end"), end)?;
            finite(&f("rpy"), rpy)?;
            let (a, b) = (Vector3::from(*start), Vector3::from(*end));
            if (b - a).norm() < 1e-6 {
                return Err(err(f("end"), "must differ from start"));
            }
            let c = unit(&f("across"), *across)?;
            let dir = (b - a).normalize();
            if (c.into_inner() - dir * dir.dot(&c)).norm() < 1e-6 {
                return Err(err(f("across"), format!("{across:?} is parallel to end − start")));
            }
            if !(amplitude_m.is_finite() && *amplitude_m >= 0.0) {
                return Err(err(f("amplitude_m"), format!("{amplitude_m} must not be negative")));
            }
            positive(&f("cycles"), *cycles)?;
            let rot = pose_from_xyz_rpy([0.0; 3], *rpy).rotation;
            Ok(Curve::sine(a, b, c.into_inner(), *amplitude_m, *cycles, rot))
        }
        ShapeConfig::Fixed { xyz, rpy } => {
            finite(&f("xyz"), xyz)?;
            finite(&f("rpy"), rpy)?;
            Ok(Curve::Fixed(pose_from_xyz_rpy(*xyz, *rpy)))
        }
    }
}
