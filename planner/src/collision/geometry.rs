//! Collision elements, loaded: a URDF primitive (checked) or a mesh (resolved, read, split
//! into convex pieces), placed in its link or obstacle frame; and their parry3d shapes.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::UnitQuaternion;
use parry3d::math::{Pose as PPose, Rot3, Vec3};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, SharedShape};
use shared::embedded::FileRef;
use shared::kinematics::{RobotModel, Shape};
use shared::math::{Pose, pose_from_xyz_rpy};

use super::config::{ObstacleConfig, ObstacleShape};
use super::error::{CollisionError, invalid};
use super::mesh::{Mesh, resolve};

/// The geometry of one collision element: a primitive or a loaded mesh (never a mesh by name
/// only, so nothing reaches the world unloaded).
#[derive(Debug, Clone)]
pub struct Geometry(Kind);

#[derive(Debug, Clone)]
enum Kind {
    Primitive(Shape),
    Mesh(Arc<Mesh>),
}

impl Geometry {
    /// A box, cylinder, capsule or sphere with finite, positive dimensions.
    pub fn primitive(shape: Shape) -> Result<Geometry, String> {
        let pos =
            |name: &str, v: f64| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{name} {v} must be positive")) };
        match &shape {
            Shape::Box { size } => size.iter().try_for_each(|v| pos("box size", *v))?,
            Shape::Sphere { radius } => pos("sphere radius", *radius)?,
            Shape::Cylinder { radius, length } => {
                pos("cylinder radius", *radius)?;
                pos("cylinder length", *length)?
            }
            Shape::Capsule { radius, length } => {
                pos("capsule radius", *radius)?;
                // A capsule of length 0 is a sphere: fine.
                if !(length.is_finite() && *length >= 0.0) {
                    return Err(format!("capsule length {length} must not be negative"));
                }
            }
            Shape::Mesh { filename, .. } => return Err(format!("mesh '{filename}' must be loaded (Geometry::mesh)")),
        }
        Ok(Geometry(Kind::Primitive(shape)))
    }

    /// A loaded mesh.
    pub fn mesh(mesh: Arc<Mesh>) -> Geometry {
        Geometry(Kind::Mesh(mesh))
    }

    /// The primitive, if it is one.
    pub fn as_primitive(&self) -> Option<&Shape> {
        match &self.0 {
            Kind::Primitive(s) => Some(s),
            Kind::Mesh(_) => None,
        }
    }

    /// The mesh, if it is one.
    pub fn as_mesh(&self) -> Option<&Mesh> {
        match &self.0 {
            Kind::Mesh(m) => Some(m),
            Kind::Primitive(_) => None,
        }
    }

    /// The parry3d shapes (one for a primitive, one per convex piece of a mesh) with their
    /// poses in the element frame. parry's cylinders run along y, URDF's along z: their pose
    /// carries a +90° turn about x.
    pub fn parry_shapes(&self) -> Vec<(Pose, SharedShape)> {
        match &self.0 {
            Kind::Primitive(s) => {
                let v = |x: f64, y: f64, z: f64| Vec3::new(x as f32, y as f32, z as f32);
                let (shape, fix) = match *s {
                    Shape::Box { size } => (SharedShape::new(Cuboid::new(v(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0))), None),
                    Shape::Sphere { radius } => (SharedShape::new(Ball::new(radius as f32)), None),
                    Shape::Cylinder { radius, length } => (
                        SharedShape::new(Cylinder::new(length as f32 / 2.0, radius as f32)),
                        Some(pose_from_xyz_rpy([0.0; 3], [core::f64::consts::FRAC_PI_2, 0.0, 0.0])),
                    ),
                    Shape::Capsule { radius, length } => {
                        (SharedShape::new(Capsule::new_z(length as f32 / 2.0, radius as f32)), None)
                    }
                    Shape::Mesh { .. } => unreachable!("Geometry::primitive rejects meshes"),
                };
                vec![(fix.unwrap_or_else(Pose::identity), shape)]
            }
            Kind::Mesh(m) => m.pieces.iter().map(|p| (Pose::identity(), p.hull.clone())).collect(),
        }
    }
}

/// A collision element placed in its frame.
#[derive(Debug, Clone)]
pub struct Element {
    /// Pose of the element in the link (or obstacle) frame.
    pub origin: Pose,
    /// Its geometry.
    pub geometry: Geometry,
}

/// The collision elements of one link.
#[derive(Debug, Clone)]
pub struct LinkElements {
    /// The link's name in the URDF.
    pub link: String,
    /// Its elements, in URDF order.
    pub elements: Vec<Element>,
}

/// Meshes already loaded in one build, by resolved file and scale.
#[derive(Debug, Default)]
pub(crate) struct MeshCache(HashMap<(String, [u64; 3]), Arc<Mesh>>);

/// Loads the collision elements of every link of `model` that has any: primitives checked,
/// meshes resolved against `urdf` and loaded. `field` names the URDF in errors (a cell's
/// `members[0].urdf`, or the file); `prefix` is put before link names (`arm/`).
pub fn robot_elements(
    model: &RobotModel,
    urdf: &FileRef,
    field: &str,
    prefix: &str,
) -> Result<Vec<LinkElements>, CollisionError> {
    robot_elements_cached(model, urdf, field, prefix, &mut MeshCache::default())
}

pub(crate) fn robot_elements_cached(
    model: &RobotModel,
    urdf: &FileRef,
    field: &str,
    prefix: &str,
    cache: &mut MeshCache,
) -> Result<Vec<LinkElements>, CollisionError> {
    let mut out = Vec::new();
    for l in model.links() {
        let mut elements = Vec::new();
        for (k, c) in l.collisions.iter().enumerate() {
            let owner = || format!("link '{prefix}{}' <collision> {k}", l.name);
            let geometry = match &c.shape {
                Shape::Mesh { filename, scale } => {
                    let fail = |file: String, reason: String| CollisionError::Element {
                        field: field.to_string(),
                        owner: owner(),
                        file,
                        reason,
                    };
                    let file = resolve(urdf, filename).map_err(|e| fail(format!("mesh '{filename}'"), e.to_string()))?;
                    let mesh = cache
                        .load(&file, *scale)
                        .map_err(|e| fail(format!("mesh '{filename}' (→ {})", file.display()), e.to_string()))?;
                    Geometry::mesh(mesh)
                }
                shape => Geometry::primitive(shape.clone()).map_err(|reason| CollisionError::Element {
                    field: field.to_string(),
                    owner: owner(),
                    file: urdf.display(),
                    reason,
                })?,
            };
            elements.push(Element { origin: c.origin, geometry });
        }
        if !elements.is_empty() {
            out.push(LinkElements { link: l.name.clone(), elements });
        }
    }
    Ok(out)
}

impl MeshCache {
    pub(crate) fn load(&mut self, file: &FileRef, scale: [f64; 3]) -> Result<Arc<Mesh>, super::MeshError> {
        let key = (file.display(), scale.map(f64::to_bits));
        if let Some(m) = self.0.get(&key) {
            return Ok(m.clone());
        }
        let m = Arc::new(Mesh::load(file, scale)?);
        self.0.insert(key, m.clone());
        Ok(m)
    }
}

/// An obstacle ready for the world: a name, the frame it is fixed to, its pose there and its
/// geometry.
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Name (messages, allowed pairs).
    pub name: String,
    /// "world" or `member/link`.
    pub frame: String,
    /// Pose in that frame.
    pub pose: Pose,
    /// Geometry.
    pub geometry: Geometry,
}

impl Obstacle {
    /// Checks and loads obstacles as written; mesh files resolve against `file`'s folder
    /// (the scenario file). Errors name `obstacles[i].…` and the value.
    pub fn from_configs(list: &[ObstacleConfig], file: &FileRef) -> Result<Vec<Obstacle>, CollisionError> {
        let mut cache = MeshCache::default();
        let mut out = Vec::with_capacity(list.len());
        for (i, o) in list.iter().enumerate() {
            let f = |n: &str| format!("obstacles[{i}].{n}");
            let pos = |n: &str, v: f64| {
                if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(f(n), format!("{v} must be positive"))) }
            };
            if out.iter().any(|x: &Obstacle| x.name == o.name) {
                return Err(invalid(f("name"), format!("'{}' is used twice", o.name)));
            }
            if !o.xyz.iter().chain(&o.rpy).all(|v| v.is_finite()) {
                return Err(invalid(f("xyz"), format!("pose {:?} {:?}: values must be finite", o.xyz, o.rpy)));
            }
            let geometry = match &o.shape {
                ObstacleShape::Box { size } => {
                    for (k, v) in size.iter().enumerate() {
                        pos(&format!("shape.size[{k}]"), *v)?;
                    }
                    Geometry(Kind::Primitive(Shape::Box { size: *size }))
                }
                ObstacleShape::Sphere { radius_m } => {
                    Geometry(Kind::Primitive(Shape::Sphere { radius: pos("shape.radius_m", *radius_m)? }))
                }
                ObstacleShape::Cylinder { radius_m, length_m } => Geometry(Kind::Primitive(Shape::Cylinder {
                    radius: pos("shape.radius_m", *radius_m)?,
                    length: pos("shape.length_m", *length_m)?,
                })),
                ObstacleShape::Mesh { file: name, scale } => {
                    let mf = file.relative(name);
                    let mesh = cache.load(&mf, *scale).map_err(|e| CollisionError::Element {
                        field: f("shape"),
                        owner: format!("obstacle '{}'", o.name),
                        file: format!("mesh '{name}' (→ {})", mf.display()),
                        reason: e.to_string(),
                    })?;
                    Geometry::mesh(mesh)
                }
            };
            out.push(Obstacle { name: o.name.clone(), frame: o.frame.clone(), pose: pose_from_xyz_rpy(o.xyz, o.rpy), geometry });
        }
        Ok(out)
    }
}

/// A pose as parry's (f32): the one conversion every parry3d query here is posed with.
pub fn to_parry(p: &Pose) -> PPose {
    let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
    let t = p.translation.vector;
    PPose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}
