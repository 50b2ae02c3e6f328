//! The robot model: a URDF read once into a validated link/joint tree.
//!
//! Owns: links (with their collision and visual geometry), joints (type, origin, axis, limits, mimic),
//! the parent/child structure, and the checks that make the tree usable (unique names, known
//! links, no loops). It does not pick a chain; [`RobotModel::chain`] does that and only then
//! rejects what the chosen chain cannot model (floating joints, mimics on the chain, ...), so
//! grippers and other branches never stop a URDF from loading.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::chain::Chain;
use super::error::ModelError;
use crate::math::{Pose, pose_from_xyz_rpy};

/// The motion a joint allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rigid.
    Fixed,
    /// Rotation about the axis within [lower, upper] (rad).
    Revolute,
    /// Unbounded rotation about the axis.
    Continuous,
    /// Translation along the axis within [lower, upper] (m).
    Prismatic,
    /// A URDF type that we load but cannot put on a chain.
    Unsupported(&'static str),
}

impl JointKind {
    /// The URDF spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Revolute => "revolute",
            Self::Continuous => "continuous",
            Self::Prismatic => "prismatic",
            Self::Unsupported(s) => s,
        }
    }

    /// Whether the joint contributes a coordinate.
    pub fn is_movable(&self) -> bool {
        matches!(self, Self::Revolute | Self::Continuous | Self::Prismatic)
    }
}

/// Joint limits in SI units; absent limits are ±∞.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position bound (rad or m).
    pub lower: f64,
    /// Upper position bound (rad or m).
    pub upper: f64,
    /// Speed bound (rad/s or m/s); ∞ when the URDF gives none.
    pub velocity: f64,
    /// Acceleration bound (URDF 1.2 `acceleration`), ∞ when absent.
    pub acceleration: f64,
    /// Effort bound (N·m or N); ∞ when absent.
    pub effort: f64,
}

impl JointLimits {
    /// No bounds at all.
    pub const UNBOUNDED: JointLimits = JointLimits {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        acceleration: f64::INFINITY,
        effort: f64::INFINITY,
    };

    /// Clamps a position into [lower, upper].
    #[inline]
    pub fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.lower, self.upper)
    }

    /// Whether a position is within bounds (with a tolerance).
    #[inline]
    pub fn contains(&self, v: f64, tol: f64) -> bool {
        v >= self.lower - tol && v <= self.upper + tol
    }
}

/// A geometric element of a link (collision or visual), in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Axis-aligned box with full side lengths (m).
    Box {
        /// Side lengths along x, y, z.
        size: [f64; 3],
    },
    /// Cylinder along the local z axis, centred at the origin.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full length (m).
        length: f64,
    },
    /// Capsule along the local z axis (length of the straight part).
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Length between the hemisphere centres (m).
        length: f64,
    },
    /// Sphere at the origin.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// A mesh file, kept as its name as written (`package://pkg/...`, relative or absolute;
    /// `planner::collision` resolves and loads it).
    Mesh {
        /// The filename as written.
        filename: String,
        /// Scale along the mesh's x, y, z (the URDF `scale` attribute; 1 when absent).
        scale: [f64; 3],
    },
}

/// A collision primitive placed in its link.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The `name` attribute, if any.
    pub name: Option<String>,
    /// Pose of the primitive in the link frame.
    pub origin: Pose,
    /// The primitive.
    pub shape: Shape,
}

/// A visual element of a link: what a viewer draws (never used for collision).
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    /// The `name` attribute, if any.
    pub name: Option<String>,
    /// Pose of the element in the link frame.
    pub origin: Pose,
    /// Its geometry.
    pub shape: Shape,
    /// The material's name, if one is given (inline or a reference to a robot-level one).
    pub material: Option<String>,
    /// Colour as RGBA in [0, 1]: the inline `<color>`, else the robot-level material's.
    pub rgba: Option<[f64; 4]>,
}

/// A link of the model.
#[derive(Debug, Clone)]
pub struct Link {
    /// Unique name.
    pub name: String,
    /// Collision elements.
    pub collisions: Vec<Collision>,
    /// Visual elements.
    pub visuals: Vec<Visual>,
}

/// A joint of the model.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Unique name.
    pub name: String,
    /// Its motion.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// Pose of the joint frame in the parent link frame (at q = 0).
    pub origin: Pose,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Limits (±∞ where absent; continuous joints have no position limits).
    pub limits: JointLimits,
    /// The joint this one follows, if it is a mimic joint.
    pub mimic: Option<String>,
    /// The axis as written in the URDF, unchecked (for error messages).
    axis_raw: [f64; 3],
}

/// A URDF read into a tree of links and joints.
#[derive(Debug, Clone)]
pub struct RobotModel {
    name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    link_by_name: HashMap<String, usize>,
    /// For each link, the joint whose child it is (None for a root).
    parent_joint: Vec<Option<usize>>,
}

impl RobotModel {
    /// Reads a URDF file.
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ModelError::Io { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_urdf_str(&text)
    }

    /// Reads a URDF document held in memory.
    pub fn from_urdf_str(xml: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::MalformedUrdf { reason: e.to_string() })?;
        Self::from_urdf(&robot)
    }

    /// Builds the model from a parsed URDF, validating the tree.
    pub fn from_urdf(robot: &urdf_rs::Robot) -> Result<Self, ModelError> {
        let mut link_by_name = HashMap::with_capacity(robot.links.len());
        let mut links = Vec::with_capacity(robot.links.len());
        for l in &robot.links {
            if link_by_name.insert(l.name.clone(), links.len()).is_some() {
                return Err(ModelError::DuplicateLink { link: l.name.clone() });
            }
            links.push(Link {
                name: l.name.clone(),
                collisions: l.collision.iter().map(convert_collision).collect(),
                visuals: l.visual.iter().map(|v| convert_visual(v, &robot.materials)).collect(),
            });
        }
        let mut joints: Vec<Joint> = Vec::with_capacity(robot.joints.len());
        let mut joint_names = HashMap::with_capacity(robot.joints.len());
        let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
        for j in &robot.joints {
            if joint_names.insert(j.name.clone(), joints.len()).is_some() {
                return Err(ModelError::DuplicateJoint { joint: j.name.clone() });
            }
            let find = |name: &str| {
                link_by_name
                    .get(name)
                    .copied()
                    .ok_or_else(|| ModelError::UnknownLink { joint: j.name.clone(), link: name.to_string() })
            };
            let parent = find(&j.parent.link)?;
            let child = find(&j.child.link)?;
            if parent == child {
                return Err(ModelError::KinematicLoop { link: links[child].name.clone(), joints: vec![j.name.clone()] });
            }
            if let Some(other) = parent_joint[child] {
                return Err(ModelError::KinematicLoop {
                    link: links[child].name.clone(),
                    joints: vec![joints[other].name.clone(), j.name.clone()],
                });
            }
            parent_joint[child] = Some(joints.len());
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Floating => JointKind::Unsupported("floating"),
                urdf_rs::JointType::Planar => JointKind::Unsupported("planar"),
                urdf_rs::JointType::Spherical => JointKind::Unsupported("spherical"),
            };
            let axis_raw = j.axis.xyz.0;
            let a = Vector3::from(axis_raw);
            let axis = if a.iter().all(|v| v.is_finite()) && a.norm() > 1e-12 {
                a / a.norm()
            } else {
                Vector3::zeros() // rejected by `chain` if the joint is movable and on the chain
            };
            let lim = &j.limit;
            // Acceleration and effort are optional in URDF (absent reads as 0): none, ∞. The
            // speed limit is required on a movable joint and kept as written, so that a zero,
            // negative or missing one is refused by `check_limits` (naming the joint), never
            // read as "unlimited".
            let opt = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
            let limits = match kind {
                JointKind::Continuous => JointLimits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    velocity: lim.velocity,
                    acceleration: opt(lim.acceleration),
                    effort: opt(lim.effort),
                },
                _ => JointLimits {
                    lower: lim.lower,
                    upper: lim.upper,
                    velocity: if kind == JointKind::Fixed { f64::INFINITY } else { lim.velocity },
                    acceleration: opt(lim.acceleration),
                    effort: opt(lim.effort),
                },
            };
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                origin: pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0),
                axis,
                limits,
                mimic: j.mimic.as_ref().map(|m| m.joint.clone()),
                axis_raw,
            });
        }
        let model = RobotModel { name: robot.name.clone(), links, joints, link_by_name, parent_joint };
        model.check_acyclic()?;
        Ok(model)
    }

    /// Every link has at most one parent (checked on insert); here: no cycle of parents.
    fn check_acyclic(&self) -> Result<(), ModelError> {
        let n = self.links.len();
        for start in 0..n {
            let mut link = start;
            let mut steps = 0;
            let mut path = Vec::new();
            while let Some(j) = self.parent_joint[link] {
                path.push(self.joints[j].name.clone());
                link = self.joints[j].parent;
                steps += 1;
                if steps > n {
                    path.truncate(n.min(8));
                    return Err(ModelError::KinematicLoop { link: self.links[start].name.clone(), joints: path });
                }
            }
        }
        Ok(())
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// All links.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Lowers joint `name`'s acceleration bound to `limit` (rad/s² or m/s²) where that is
    /// tighter than the URDF's; `false` if the model has no such joint. For cell files, which
    /// can set the bounds URDFs rarely carry.
    pub fn tighten_acceleration(&mut self, name: &str, limit: f64) -> bool {
        match self.joints.iter_mut().find(|j| j.name == name) {
            Some(j) => {
                j.limits.acceleration = j.limits.acceleration.min(limit);
                true
            }
            None => false,
        }
    }

    /// Index of a link by name, with a helpful error.
    pub fn link_index(&self, name: &str) -> Result<usize, ModelError> {
        self.link_by_name
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownFrame { name: name.to_string(), known: self.suggest(name) })
    }

    /// The joint whose child is `link` (None for a root link).
    pub fn parent_joint(&self, link: usize) -> Option<usize> {
        self.parent_joint[link]
    }

    /// Root links (no parent joint). A valid URDF has exactly one.
    pub fn roots(&self) -> Vec<usize> {
        (0..self.links.len()).filter(|&l| self.parent_joint[l].is_none()).collect()
    }

    /// Link names closest to `name` (shared prefix/substring first), at most 8.
    fn suggest(&self, name: &str) -> Vec<String> {
        let lower = name.to_lowercase();
        let mut scored: Vec<(usize, &str)> = self
            .links
            .iter()
            .map(|l| {
                let ln = l.name.to_lowercase();
                let common = ln.chars().zip(lower.chars()).take_while(|(a, b)| a == b).count();
                let sub = if ln.contains(&lower) || lower.contains(&ln) { 100 } else { 0 };
                (sub + common, l.name.as_str())
            })
            .collect();
        scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(b.1)));
        scored.into_iter().take(8).map(|(_, n)| n.to_string()).collect()
    }

    /// Builds the flat kinematic chain from `base` down to `tip`.
    ///
    /// Fails with a named error if either frame is unknown, if `tip` is not below `base`, or if
    /// a joint on the way cannot be modelled (unsupported type, mimic, bad axis, bad limits).
    pub fn chain(&self, base: &str, tip: &str) -> Result<Chain, ModelError> {
        let base_i = self.link_index(base)?;
        let tip_i = self.link_index(tip)?;
        // Walk up from the tip until the base.
        let mut path = Vec::new();
        let mut ancestry = vec![self.links[tip_i].name.clone()];
        let mut link = tip_i;
        while link != base_i {
            match self.parent_joint[link] {
                Some(j) => {
                    path.push(j);
                    link = self.joints[j].parent;
                    ancestry.push(self.links[link].name.clone());
                }
                None => {
                    return Err(ModelError::NotOnChain { base: base.to_string(), tip: tip.to_string(), tip_ancestry: ancestry });
                }
            }
        }
        path.reverse();
        for &j in &path {
            self.check_chain_joint(j)?;
        }
        Chain::build(self, base_i, tip_i, &path)
    }

    fn check_chain_joint(&self, j: usize) -> Result<(), ModelError> {
        let joint = &self.joints[j];
        if let JointKind::Unsupported(kind) = joint.kind {
            return Err(ModelError::UnsupportedJoint { joint: joint.name.clone(), kind: kind.to_string() });
        }
        if !joint.origin.translation.vector.iter().all(|v| v.is_finite())
            || !joint.origin.rotation.matrix().iter().all(|v| v.is_finite())
        {
            return Err(ModelError::NonFiniteOrigin { joint: joint.name.clone() });
        }
        if !joint.kind.is_movable() {
            return Ok(());
        }
        if let Some(master) = &joint.mimic {
            return Err(ModelError::MimicOnChain { joint: joint.name.clone(), master: master.clone() });
        }
        if joint.axis.norm() < 0.5 {
            return Err(ModelError::BadAxis { joint: joint.name.clone(), axis: joint.axis_raw });
        }
        let l = &joint.limits;
        if joint.kind != JointKind::Continuous {
            if !(l.lower.is_finite() && l.upper.is_finite()) {
                return Err(ModelError::BadLimits {
                    joint: joint.name.clone(),
                    reason: format!(
                        "position limits must be finite for a {} joint (lower {}, upper {})",
                        joint.kind.as_str(),
                        l.lower,
                        l.upper
                    ),
                });
            }
            if l.lower > l.upper {
                return Err(ModelError::BadLimits {
                    joint: joint.name.clone(),
                    reason: format!("lower limit {} is above upper limit {}", l.lower, l.upper),
                });
            }
            if l.lower == l.upper {
                return Err(ModelError::BadLimits {
                    joint: joint.name.clone(),
                    reason: format!(
                        "lower and upper limit are both {}: a {} joint needs a <limit lower=.. upper=..> range (make it fixed if it cannot move)",
                        l.lower,
                        joint.kind.as_str()
                    ),
                });
            }
        }
        if !(l.velocity.is_finite() && l.velocity > 0.0) {
            return Err(ModelError::BadLimits {
                joint: joint.name.clone(),
                reason: format!(
                    "velocity limit {} must be positive and finite (<limit velocity=\"..\">, required for a {} joint; a missing one reads as 0)",
                    l.velocity,
                    joint.kind.as_str()
                ),
            });
        }
        Ok(())
    }
}

fn convert_shape(g: &urdf_rs::Geometry) -> Shape {
    match g {
        urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder { radius: *radius, length: *length },
        urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule { radius: *radius, length: *length },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            Shape::Mesh { filename: filename.clone(), scale: scale.map_or([1.0; 3], |s| s.0) }
        }
    }
}

fn convert_collision(c: &urdf_rs::Collision) -> Collision {
    Collision {
        name: c.name.clone(),
        origin: pose_from_xyz_rpy(c.origin.xyz.0, c.origin.rpy.0),
        shape: convert_shape(&c.geometry),
    }
}

/// A visual with its colour: the inline one, else that of the robot-level material of the same
/// name (URDF lets a link refer to a material defined once at the top).
fn convert_visual(v: &urdf_rs::Visual, materials: &[urdf_rs::Material]) -> Visual {
    let material = v.material.as_ref().filter(|m| !m.name.is_empty()).map(|m| m.name.clone());
    let rgba = v.material.as_ref().and_then(|m| m.color.as_ref()).map(|c| c.rgba.0).or_else(|| {
        let name = material.as_deref()?;
        materials.iter().find(|m| m.name == name).and_then(|m| m.color.as_ref()).map(|c| c.rgba.0)
    });
    Visual {
        name: v.name.clone(),
        origin: pose_from_xyz_rpy(v.origin.xyz.0, v.origin.rpy.0),
        shape: convert_shape(&v.geometry),
        material,
        rgba,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-joint robot whose joint writes `limit` inside its `<limit .../>`.
    fn one_joint(kind: &str, limit: &str) -> String {
        format!(
            r#"<robot name="r"><link name="a"/><link name="b"/>
  <joint name="j" type="{kind}"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit {limit}/></joint></robot>"#
        )
    }

    #[test]
    fn a_zero_negative_missing_or_infinite_speed_limit_is_an_error_naming_the_joint() {
        // Regression (planner issue 12, item 5): `velocity="0"` used to read as unlimited.
        for (kind, limit) in [
            ("revolute", r#"lower="-1" upper="1" effort="1" velocity="0""#),
            ("revolute", r#"lower="-1" upper="1" effort="1" velocity="-2""#),
            ("continuous", r#"effort="1" velocity="inf""#),
        ] {
            let m = RobotModel::from_urdf_str(&one_joint(kind, limit)).unwrap();
            let e = m.chain("a", "b").unwrap_err().to_string();
            assert!(e.contains("'j'") || e.contains("j:") || e.contains("joint j"), "{e}");
            assert!(e.contains("velocity limit") && e.contains("must be positive"), "{limit}: {e}");
        }
        // A missing one is the parser's error, naming the attribute.
        let e = RobotModel::from_urdf_str(&one_joint("prismatic", r#"lower="-1" upper="1" effort="1""#)).unwrap_err();
        assert!(e.to_string().contains("velocity"), "{e}");
        // A positive one is kept as written.
        let m = RobotModel::from_urdf_str(&one_joint("revolute", r#"lower="-1" upper="1" effort="1" velocity="1.5""#)).unwrap();
        assert_eq!(m.chain("a", "b").unwrap().limits().next().unwrap().velocity, 1.5);
    }

    #[test]
    fn visuals_and_mesh_scales_are_kept() {
        let urdf = r#"<robot name="r">
  <material name="steel"><color rgba="0.6 0.6 0.65 1"/></material>
  <link name="a">
    <visual name="shell">
      <origin xyz="0.1 0 0.2" rpy="0 0 1.5707963267948966"/>
      <geometry><mesh filename="package://r/meshes/a.dae" scale="0.001 0.002 0.003"/></geometry>
      <material name="steel"/>
    </visual>
    <visual><geometry><box size="1 2 3"/></geometry><material name="red"><color rgba="1 0 0 0.5"/></material></visual>
    <visual><geometry><sphere radius="0.1"/></geometry></visual>
    <collision><geometry><mesh filename="meshes/a.stl"/></geometry></collision>
  </link>
</robot>"#;
        let m = RobotModel::from_urdf_str(urdf).unwrap();
        let l = &m.links()[0];
        assert_eq!(l.visuals.len(), 3);
        let v = &l.visuals[0];
        assert_eq!(v.name.as_deref(), Some("shell"));
        assert_eq!(v.shape, Shape::Mesh { filename: "package://r/meshes/a.dae".into(), scale: [0.001, 0.002, 0.003] });
        assert_eq!(v.material.as_deref(), Some("steel"));
        assert_eq!(v.rgba, Some([0.6, 0.6, 0.65, 1.0]));
        let p = v.origin * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((p - nalgebra::Point3::new(0.1, 1.0, 0.2)).norm() < 1e-12, "{p}");
        assert_eq!(l.visuals[1].rgba, Some([1.0, 0.0, 0.0, 0.5]));
        assert_eq!(l.visuals[1].shape, Shape::Box { size: [1.0, 2.0, 3.0] });
        assert_eq!((l.visuals[2].material.clone(), l.visuals[2].rgba), (None, None));
        // No scale attribute: 1 along every axis.
        assert_eq!(l.collisions[0].shape, Shape::Mesh { filename: "meshes/a.stl".into(), scale: [1.0; 3] });
    }
}
