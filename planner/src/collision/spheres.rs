//! Sphere sets: each link approximated by a few spheres that contain its collision primitives,
//! so a collision score is a sum over sphere pairs (eq 4.17) instead of a mesh query.
//!
//! [`generate`] covers each primitive conservatively: a cylinder (or capsule) of radius r and
//! length L gets k spheres on its axis at spacing d = L/(k−1), each of radius √(r² + (d/2)²),
//! which contains every point of the cylinder between two centres and at the end caps; a box
//! is split into near-cubic cells, one sphere per cell with the cell's half-diagonal as
//! radius; a sphere is kept as it is. A mesh is covered piece by piece: the bounding box of
//! the piece's vertices is split into cells as a box is, and every cell that no face plane of
//! the piece's convex hull separates from it keeps its sphere (centre, half-diagonal). Every
//! point of the hull, hence every vertex and every point of every triangle, lies in a kept
//! cell. Sets are stored next to the URDF as `<robot>.spheres.toml`, written by
//! `planner spheres`, so they can be hand-tuned and reviewed like any other robot data.

use serde::{Deserialize, Serialize};
use shared::embedded::FileRef;
use shared::kinematics::{RobotModel, Shape};
use shared::math::Pose;

use super::error::CollisionError;
use super::geometry::{Geometry, robot_elements};
use super::mesh::{Mesh, bounds};

/// A sphere in a link frame: centre (m) and radius (m).
pub type Sphere = [f64; 4];

/// The spheres of one link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpheres {
    /// Link name.
    pub link: String,
    /// `[x, y, z, r]` in the link frame.
    pub spheres: Vec<Sphere>,
}

/// A robot's sphere set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSet {
    /// Robot name (as in the URDF).
    pub robot: String,
    /// Links with spheres (links without collision geometry are absent).
    pub links: Vec<LinkSpheres>,
}

/// Largest spacing between sphere centres as a multiple of the primitive's radius.
const SPACING: f64 = 1.0;

/// Covers one collision element placed at `origin` in its frame (never empty).
pub fn cover(origin: &Pose, g: &Geometry) -> Vec<Sphere> {
    let local: Vec<[f64; 4]> = match (g.as_primitive(), g.as_mesh()) {
        (Some(Shape::Sphere { radius }), _) => vec![[0.0, 0.0, 0.0, *radius]],
        (Some(Shape::Cylinder { radius, length }), _) => along_z(*radius, *length, false),
        (Some(Shape::Capsule { radius, length }), _) => along_z(*radius, *length, true),
        (Some(Shape::Box { size }), _) => box_cells(size),
        (_, Some(m)) => mesh_cells(m),
        _ => unreachable!("a geometry is a primitive or a mesh"),
    };
    local
        .into_iter()
        .map(|[x, y, z, r]| {
            let p = origin * nalgebra::Point3::new(x, y, z);
            [p.x, p.y, p.z, r]
        })
        .collect()
}

/// The cells of each piece's vertex bounds that its hull may reach (module doc).
fn mesh_cells(m: &Mesh) -> Vec<Sphere> {
    let mut out = Vec::new();
    for piece in &m.pieces {
        let pts: Vec<_> = m.piece_points(piece).collect();
        let (lo, hi) = bounds(&pts);
        let size = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z];
        let mid = nalgebra::center(&lo, &hi);
        let e = cell_extent(&size);
        for [x, y, z, r] in box_cells(&size) {
            let c = nalgebra::Vector3::new(mid.x + x, mid.y + y, mid.z + z);
            // The cell's lowest value of n·x is n·c − Σ|n_k| e_k/2; it is separated when that
            // exceeds d (with 1 µm slack for the hull's f32 vertices).
            let separated = piece
                .planes
                .iter()
                .any(|(n, d)| n.dot(&c) - 0.5 * (n.x.abs() * e[0] + n.y.abs() * e[1] + n.z.abs() * e[2]) > d + 1e-6);
            if !separated {
                out.push([c.x, c.y, c.z, r]);
            }
        }
    }
    out
}

fn along_z(r: f64, len: f64, capsule: bool) -> Vec<Sphere> {
    if capsule {
        // Hemispheres of radius r at ±L/2 and spheres of radius r along the axis at spacing ≤ r
        // would leave gaps at the surface between them; use the cylinder cover plus end caps.
        let mut v = along_z(r, len, false);
        v.push([0.0, 0.0, len / 2.0, r]);
        v.push([0.0, 0.0, -len / 2.0, r]);
        return v;
    }
    let k = ((len / (SPACING * r)).ceil() as usize + 1).max(2);
    let d = len / (k - 1) as f64;
    let rad = (r * r + d * d / 4.0).sqrt();
    (0..k).map(|i| [0.0, 0.0, -len / 2.0 + i as f64 * d, rad]).collect()
}

/// The edge lengths of the cells [`box_cells`] splits a box into: about as wide as the
/// thinnest side, but at most 4 along the longest side.
fn cell_extent(size: &[f64; 3]) -> [f64; 3] {
    let n = cell_counts(size);
    core::array::from_fn(|i| size[i] / n[i] as f64)
}

fn cell_counts(size: &[f64; 3]) -> [usize; 3] {
    let min = size.iter().cloned().fold(f64::INFINITY, f64::min).max(1e-6);
    let max = size.iter().cloned().fold(0.0, f64::max);
    let cell = min.max(max / 4.0);
    core::array::from_fn(|i| (size[i] / cell).ceil().max(1.0) as usize)
}

fn box_cells(size: &[f64; 3]) -> Vec<Sphere> {
    let n = cell_counts(size);
    let e = cell_extent(size);
    let r = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let mut v = Vec::new();
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let c = [
                    -size[0] / 2.0 + (i as f64 + 0.5) * e[0],
                    -size[1] / 2.0 + (j as f64 + 0.5) * e[1],
                    -size[2] / 2.0 + (k as f64 + 0.5) * e[2],
                ];
                v.push([c[0], c[1], c[2], r]);
            }
        }
    }
    v
}

/// Generates the sphere set of every link with collision elements; meshes resolve against
/// `urdf` (errors name the link and the file).
pub fn generate(model: &RobotModel, urdf: &FileRef) -> Result<SphereSet, CollisionError> {
    let links = robot_elements(model, urdf, &urdf.display(), "")?
        .into_iter()
        .map(|l| LinkSpheres { link: l.link, spheres: l.elements.iter().flat_map(|e| cover(&e.origin, &e.geometry)).collect() })
        .collect();
    Ok(SphereSet { robot: model.name().to_string(), links })
}

impl SphereSet {
    /// TOML text with a header saying how it was made.
    pub fn to_toml(&self, source: &str) -> String {
        let body = toml::to_string(self).expect("sphere sets serialise");
        format!(
            "# Sphere set of '{}' for fast collision checks, generated by `planner spheres --urdf {source}`.\n# Each sphere is [x, y, z, radius] in metres, in the link frame.\n{body}",
            self.robot
        )
    }

    /// Parses a sphere file and checks it against the model (every link known, radii > 0).
    pub fn from_toml(text: &str, model: &RobotModel) -> Result<SphereSet, String> {
        let set: SphereSet = toml::from_str(text).map_err(|e| e.to_string())?;
        if set.robot != model.name() {
            return Err(format!("sphere set is for robot '{}', the URDF is '{}'", set.robot, model.name()));
        }
        for (i, l) in set.links.iter().enumerate() {
            model.link_index(&l.link).map_err(|e| format!("links[{i}].link: {e}"))?;
            for (k, s) in l.spheres.iter().enumerate() {
                if !s.iter().all(|v| v.is_finite()) || s[3] <= 0.0 {
                    return Err(format!("links[{i}].spheres[{k}] = {s:?}: needs finite values and a positive radius"));
                }
            }
        }
        Ok(set)
    }

    /// The spheres of a link (empty if none).
    pub fn of(&self, link: &str) -> &[Sphere] {
        self.links.iter().find(|l| l.link == link).map_or(&[], |l| &l.spheres)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::math::pose_from_xyz_rpy;

    /// Points inside a primitive (local frame), on a grid including the boundary.
    fn interior(shape: &Shape) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        let g = 8;
        for i in 0..=g {
            for j in 0..=g {
                for k in 0..=g {
                    let u = [i as f64 / g as f64, j as f64 / g as f64, k as f64 / g as f64];
                    match shape {
                        Shape::Box { size } => pts.push(core::array::from_fn(|a| (u[a] - 0.5) * size[a])),
                        Shape::Cylinder { radius, length } | Shape::Capsule { radius, length } => {
                            let (rr, th) = (radius * u[0], u[1] * core::f64::consts::TAU);
                            pts.push([rr * th.cos(), rr * th.sin(), (u[2] - 0.5) * length]);
                        }
                        Shape::Sphere { radius } => {
                            let (rr, th, ph) = (radius * u[0], u[1] * core::f64::consts::TAU, u[2] * core::f64::consts::PI);
                            pts.push([rr * ph.sin() * th.cos(), rr * ph.sin() * th.sin(), rr * ph.cos()]);
                        }
                        Shape::Mesh { .. } => {}
                    }
                }
            }
        }
        pts
    }

    fn covered(spheres: &[Sphere], p: &nalgebra::Point3<f64>) -> bool {
        spheres.iter().any(|s| ((p.x - s[0]).powi(2) + (p.y - s[1]).powi(2) + (p.z - s[2]).powi(2)).sqrt() <= s[3] + 1e-12)
    }

    #[test]
    fn covers_every_primitive_completely() {
        let shapes = [
            Shape::Cylinder { radius: 0.07, length: 0.2 },
            Shape::Cylinder { radius: 0.03, length: 0.5 },
            Shape::Cylinder { radius: 0.06, length: 0.012 },
            Shape::Capsule { radius: 0.04, length: 0.3 },
            Shape::Box { size: [0.3, 0.2, 0.02] },
            Shape::Box { size: [0.2, 0.2, 0.12] },
            Shape::Sphere { radius: 0.08 },
        ];
        for shape in shapes {
            let origin = pose_from_xyz_rpy([0.1, -0.2, 0.3], [0.4, 0.5, -0.6]);
            let s = cover(&origin, &Geometry::primitive(shape.clone()).unwrap());
            assert!(s.len() <= 40, "{shape:?}: {} spheres", s.len());
            for p in interior(&shape) {
                let world = origin * nalgebra::Point3::from(p);
                assert!(covered(&s, &world), "{shape:?}: point {p:?} not covered");
            }
        }
    }

    #[test]
    fn shipped_sphere_files_are_current_and_cover_their_links() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots");
        for robot in ["iiwa7", "ur5", "epson_c3", "planar_mobile_arm", "mobile_base", "spindle", "part_holder", "panel", "table"]
        {
            let urdf = format!("{root}/{robot}.urdf");
            let model = RobotModel::from_urdf_file(&urdf).unwrap();
            let text = std::fs::read_to_string(format!("{root}/{robot}.spheres.toml")).unwrap_or_else(|e| panic!("{robot}: {e}"));
            let set = SphereSet::from_toml(&text, &model).unwrap();
            let fresh = generate(&model, &FileRef::disk(&urdf)).unwrap();
            assert_eq!(
                set, fresh,
                "{robot}.spheres.toml is stale: rerun `planner spheres --urdf robots/{robot}.urdf --out robots/{robot}.spheres.toml`"
            );
            for l in model.links() {
                for c in &l.collisions {
                    for p in interior(&c.shape) {
                        let pt = c.origin * nalgebra::Point3::from(p);
                        assert!(covered(set.of(&l.name), &pt), "{robot}/{}: point not covered", l.name);
                    }
                }
            }
        }
    }
}
