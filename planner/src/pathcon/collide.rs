//! Collision for the planner (eq 4.17, Fig 4.19): every link with collision geometry, and
//! every obstacle of the scenario, is a body with its exact primitives (boxes, cylinders,
//! capsules, spheres from the URDF) and a sphere set ([`crate::collision::spheres`]) that
//! contains them.
//!
//! **Score.** For every checked pair of primitives closer than the margin m, the optimiser
//! adds the residual w·(m − d), d the signed distance between them, linearised with the point
//! Jacobians at the two witness points p_a, p_b: ∂d/∂q = n̂ᵀ(J(p_a) − J(p_b)), n̂ the unit
//! normal from b to a. This is eq 4.17 made a penetration depth (Table 4.3 reports
//! "accumulated penetration depth"; the printed exponential of a sum of signed distances
//! over all pairs does not vanish when nothing touches).
//!
//! **Exact distances, not spheres, inside the optimiser (by default).** The dissertation
//! scores sphere pairs because mesh distances (FCL) were slow. Sphere sets that *contain*
//! these URDF primitives overestimate badly where it matters: the mobile base's chassis box
//! against the board is −184 mm by spheres and +92 mm exactly, an iiwa's links 5 and 7 are
//! −42 mm by spheres and +34 mm exactly. Penetrations that are not there make feasible paths
//! infeasible, and distances between primitives with parry3d cost microseconds, so the
//! optimiser measures those; `collision.model = "spheres"` keeps the dissertation's sphere
//! score (centres as witness points) for comparison (`planner bench --spheres`, BENCHMARKS.md).
//! The sphere sets stay the broad phase: one bounding sphere per body rejects distant pairs
//! with one distance (the dissertation's adaptive checking, in space).
//!
//! **Pairs.** Checked: every pair of bodies that can move relative to each other, except
//! links adjacent across one joint (they touch at the joint by construction), the moving
//! frame and the reference of each path (the tool works on the part: contact is the point),
//! and pairs the scenario allows. Bodies moved by exactly the same joints are one rigid group.
//!
//! **Final check.** [`CollisionModel::check`] computes exact distances of every checked pair
//! at the dense validation samples: the output is collision-free only if all are positive.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use parry3d::math::{Pose as PPose, Rot3, Vec3};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, Shape as PShape, SharedShape};
use serde::{Deserialize, Serialize};
use shared::embedded::FileRef;
use shared::kinematics::{Collision, Ensemble, EnsembleScratch, FrameId, RobotModel, Shape};
use shared::math::{Pose, pose_from_xyz_rpy};
use shared::spline::BSpline;

use super::scenario::{ScenarioError, err};
use crate::collision::spheres::{Sphere, cover};

/// An obstacle as written in a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Name (messages, allowed pairs).
    pub name: String,
    /// The frame it is fixed to: "world" or member/link.
    #[serde(default = "world")]
    pub frame: String,
    /// Position in that frame (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Orientation (rad).
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Its shape.
    pub shape: ObstacleShape,
}

fn world() -> String {
    "world".into()
}

/// An obstacle primitive.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ObstacleShape {
    /// A box with full side lengths (m).
    Box {
        /// Side lengths.
        size: [f64; 3],
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// A cylinder along the local z.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Full length (m).
        length_m: f64,
    },
}

/// Collision settings of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionConfig {
    /// Check and avoid collisions at all.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Gap the optimiser keeps between spheres (m); the spheres already contain the links.
    #[serde(default = "margin")]
    pub margin_m: f64,
    /// Weight of the penetration rows against pose error (m per m).
    #[serde(default = "weight")]
    pub weight: f64,
    /// Pairs that may touch: members, obstacles or single bodies (`member/link`), e.g.
    /// `[["spindle", "part"], ["arm/iiwa_link_5", "arm/iiwa_link_7"]]`.
    #[serde(default)]
    pub allow: Vec<[String; 2]>,
    /// Let each path's moving frame and reference touch (default: yes; the tool works on the
    /// part). Say `false` for "move the ring through the other without touching".
    #[serde(default = "yes")]
    pub allow_path_contact: bool,
    /// Distances inside the optimiser: "exact" (primitives, parry3d; default) or "spheres"
    /// (the sphere sets, eq 4.17). The final check is exact either way.
    #[serde(default = "exact")]
    pub model: String,
}

fn exact() -> String {
    "exact".into()
}

fn yes() -> bool {
    true
}
fn margin() -> f64 {
    0.005
}
fn weight() -> f64 {
    1.0
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            enabled: true,
            margin_m: margin(),
            weight: weight(),
            allow: Vec::new(),
            allow_path_contact: true,
            model: exact(),
        }
    }
}

/// One body: a link of a member or an obstacle.
#[derive(Debug, Clone)]
pub struct Body {
    /// `member/link`, or `obstacle/name`.
    pub name: String,
    /// Member (or obstacle) name.
    pub group: String,
    /// Frame it is fixed to.
    pub frame: FrameId,
    /// Pose of the body in that frame (identity for links).
    pub offset: Pose,
    /// Joints that move it (bit k: global joint k).
    pub mask: u32,
    /// Spheres `[x, y, z, r]` in the frame.
    pub spheres: Vec<Sphere>,
    /// One sphere containing them all.
    pub bound: Sphere,
    /// Exact primitives: pose in the frame, shape.
    pub shapes: Vec<(Pose, Shape)>,
}

/// A scenario's collision model.
#[derive(Debug, Clone)]
pub struct CollisionModel {
    /// Bodies.
    pub bodies: Vec<Body>,
    /// Checked pairs (indices into `bodies`).
    pub pairs: Vec<(usize, usize)>,
    /// Margin (m).
    pub margin_m: f64,
    /// Weight.
    pub weight: f64,
    /// Links with collision geometry that are not on any member's base–tip chain (not checked).
    pub unattached: Vec<String>,
    /// parry3d primitives per body: pose in the body's frame, shape.
    pub shapes: Vec<Vec<(Pose, SharedShape)>>,
    /// Index of each body's first primitive among a [`Placement`]'s placed primitives.
    pub prim_start: Vec<usize>,
    /// The optimiser measures between sphere sets instead of primitives.
    pub use_spheres: bool,
}

/// Every body frame and primitive of a model placed at one configuration
/// ([`CollisionModel::place`]); reused across samples, so placing allocates nothing after
/// the first.
#[derive(Debug, Clone, Default)]
pub struct Placement {
    /// World pose of each body's frame.
    pub frames: Vec<Pose>,
    /// parry pose of each primitive, body after body.
    prims: Vec<PPose>,
}

/// The closest pair found along a trajectory.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Clearance {
    /// Smallest exact distance between checked bodies (m; 0 when touching or overlapping).
    pub min_m: f64,
    /// The pair.
    pub pair: String,
    /// Where (s).
    pub s: f64,
    /// Samples where checked bodies touch.
    pub colliding_samples: usize,
}

fn bound_of(spheres: &[Sphere]) -> Sphere {
    let n = spheres.len() as f64;
    let c = spheres.iter().fold(Vector3::zeros(), |a, s| a + Vector3::new(s[0], s[1], s[2])) / n;
    let r = spheres.iter().map(|s| (Vector3::new(s[0], s[1], s[2]) - c).norm() + s[3]).fold(0.0, f64::max);
    [c.x, c.y, c.z, r]
}

fn body_from(name: String, group: String, frame: FrameId, offset: Pose, mask: u32, cols: &[Collision]) -> Option<Body> {
    let mut spheres = Vec::new();
    let mut shapes = Vec::new();
    for c in cols {
        let local = Collision { name: c.name.clone(), origin: offset * c.origin, shape: c.shape.clone() };
        if let Some(s) = cover(&local) {
            spheres.extend(s);
            // parry's cylinders run along y, URDF's along z: turn y onto z (+90° about x).
            let fix = match c.shape {
                Shape::Cylinder { .. } => pose_from_xyz_rpy([0.0; 3], [core::f64::consts::FRAC_PI_2, 0.0, 0.0]),
                _ => Pose::identity(),
            };
            shapes.push((local.origin * fix, c.shape.clone()));
        }
    }
    if spheres.is_empty() {
        return None;
    }
    let bound = bound_of(&spheres);
    Some(Body { name, group, frame, offset, mask, spheres, bound, shapes })
}

impl CollisionModel {
    /// Builds the model of a cell (`cell_file` to find its URDFs) with `obstacles`.
    pub fn build(
        e: &Ensemble,
        cell: &shared::config::CellConfig,
        cell_file: &FileRef,
        obstacles: &[ObstacleConfig],
        cfg: &CollisionConfig,
        path_frames: &[(FrameId, FrameId)],
    ) -> Result<CollisionModel, ScenarioError> {
        if !(cfg.margin_m.is_finite() && cfg.margin_m >= 0.0) {
            return Err(err("collision.margin_m", format!("{} must not be negative", cfg.margin_m)));
        }
        let use_spheres = match cfg.model.as_str() {
            "exact" => false,
            "spheres" => true,
            other => return Err(err("collision.model", format!("'{other}' is not one of exact, spheres"))),
        };
        if !(cfg.weight.is_finite() && cfg.weight > 0.0) {
            return Err(err("collision.weight", format!("{} must be positive", cfg.weight)));
        }
        let mask_of = |f: FrameId| (0..e.dof()).fold(0u32, |m, k| if e.moves(k, f) { m | (1 << k) } else { m });
        let mut bodies = Vec::new();
        let mut unattached = Vec::new();
        for (i, m) in cell.members.iter().enumerate() {
            let text = cell_file.relative(&m.urdf).read().map_err(|r| err(format!("members[{i}].urdf"), r))?;
            let model = RobotModel::from_urdf_str(&text).map_err(|x| err(format!("members[{i}].urdf"), x.to_string()))?;
            for l in model.links() {
                if l.collisions.is_empty() {
                    continue;
                }
                let fname = format!("{}/{}", m.name, l.name);
                match e.frame(&fname) {
                    Ok(f) => {
                        if let Some(b) = body_from(fname, m.name.clone(), f, Pose::identity(), mask_of(f), &l.collisions) {
                            bodies.push(b);
                        }
                    }
                    Err(_) => unattached.push(fname),
                }
            }
        }
        for (i, o) in obstacles.iter().enumerate() {
            let f = |n: &str| format!("obstacles[{i}].{n}");
            let frame = e.frame(&o.frame).map_err(|_| err(f("frame"), format!("'{}' is not a frame of the cell", o.frame)))?;
            let pos =
                |n: &str, v: f64| if v.is_finite() && v > 0.0 { Ok(v) } else { Err(err(f(n), format!("{v} must be positive"))) };
            let shape = match &o.shape {
                ObstacleShape::Box { size } => {
                    for (k, v) in size.iter().enumerate() {
                        pos(&format!("shape.size[{k}]"), *v)?;
                    }
                    Shape::Box { size: *size }
                }
                ObstacleShape::Sphere { radius_m } => Shape::Sphere { radius: pos("shape.radius_m", *radius_m)? },
                ObstacleShape::Cylinder { radius_m, length_m } => {
                    Shape::Cylinder { radius: pos("shape.radius_m", *radius_m)?, length: pos("shape.length_m", *length_m)? }
                }
            };
            if !o.xyz.iter().chain(&o.rpy).all(|v| v.is_finite()) {
                return Err(err(f("xyz"), "pose values must be finite"));
            }
            let col = Collision { name: Some(o.name.clone()), origin: Pose::identity(), shape };
            let b = body_from(
                format!("obstacle/{}", o.name),
                o.name.clone(),
                frame,
                pose_from_xyz_rpy(o.xyz, o.rpy),
                mask_of(frame),
                &[col],
            )
            .ok_or_else(|| err(f("shape"), "cannot be covered with spheres"))?;
            bodies.push(b);
        }
        let groups: Vec<&str> =
            cell.members.iter().map(|m| m.name.as_str()).chain(obstacles.iter().map(|o| o.name.as_str())).collect();
        let names: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
        for (k, [a, b]) in cfg.allow.iter().enumerate() {
            for n in [a, b] {
                if !groups.contains(&n.as_str()) && !names.contains(&n.as_str()) {
                    return Err(err(
                        format!("collision.allow[{k}]"),
                        format!(
                            "'{n}' is not a member, obstacle or body with collision geometry (members and obstacles: {})",
                            groups.join(", ")
                        ),
                    ));
                }
            }
        }
        // Member lineage: who is mounted (through any chain of mounts) on whom.
        let parent: Vec<Option<usize>> = cell
            .members
            .iter()
            .map(|m| m.mount.frame.split('/').next().and_then(|p| cell.members.iter().position(|x| x.name == p)))
            .collect();
        let lineage = |a: &str, b: &str| {
            let idx = |n: &str| cell.members.iter().position(|m| m.name == n);
            let up = |mut i: usize, t: usize| loop {
                if i == t {
                    return true;
                }
                match parent[i] {
                    Some(p) => i = p,
                    None => return false,
                }
            };
            match (idx(a), idx(b)) {
                (Some(x), Some(y)) => up(x, y) || up(y, x),
                _ => false,
            }
        };
        let group_of_frame = |f: FrameId| e.frame_name(f).split('/').next().unwrap_or("").to_string();
        let allowed = |a: &Body, b: &Body| {
            let is = |body: &Body, n: &String| body.group == *n || body.name == *n;
            cfg.allow.iter().any(|[x, y]| (is(a, x) && is(b, y)) || (is(a, y) && is(b, x)))
                || (cfg.allow_path_contact
                    && path_frames.iter().any(|(fr, rf)| {
                        let (gf, gr) = (group_of_frame(*fr), group_of_frame(*rf));
                        (a.group == gf && b.group == gr) || (a.group == gr && b.group == gf)
                    }))
        };
        let mut pairs = Vec::new();
        for i in 0..bodies.len() {
            for j in i + 1..bodies.len() {
                let (a, b) = (&bodies[i], &bodies[j]);
                if a.mask == b.mask {
                    continue; // rigid together
                }
                let diff = a.mask ^ b.mask;
                let nested = (a.mask & b.mask) == a.mask.min(b.mask) && (a.mask | b.mask) == a.mask.max(b.mask);
                if diff.count_ones() == 1 && nested && (a.group == b.group || lineage(&a.group, &b.group)) {
                    continue; // adjacent across one joint
                }
                if allowed(a, b) {
                    continue;
                }
                pairs.push((i, j));
            }
        }
        let shapes: Vec<Vec<(Pose, SharedShape)>> =
            bodies.iter().map(|b| b.shapes.iter().map(|(p, s)| (*p, SharedShape(parry_shape(s).into()))).collect()).collect();
        let prim_start = shapes
            .iter()
            .scan(0, |n, s| {
                let start = *n;
                *n += s.len();
                Some(start)
            })
            .collect();
        Ok(CollisionModel {
            bodies,
            pairs,
            margin_m: cfg.margin_m,
            weight: cfg.weight,
            unattached,
            shapes,
            prim_start,
            use_spheres,
        })
    }

    /// Total number of spheres.
    pub fn spheres(&self) -> usize {
        self.bodies.iter().map(|b| b.spheres.len()).sum()
    }

    /// Places every body and every primitive in the world after `e.update`: each primitive's
    /// parry pose is made once per configuration, not once per pair it is tested in.
    pub fn place(&self, e: &Ensemble, s: &EnsembleScratch, out: &mut Placement) {
        out.frames.clear();
        out.frames.extend(self.bodies.iter().map(|b| e.pose(s, b.frame)));
        out.prims.clear();
        for (frame, shapes) in out.frames.iter().zip(&self.shapes) {
            out.prims.extend(shapes.iter().map(|(p, _)| to_parry(&(frame * p))));
        }
    }

    /// The primitives of body `b` with their placed poses.
    fn placed<'p>(&'p self, pl: &'p Placement, b: usize) -> impl Iterator<Item = (&'p PPose, &'p dyn PShape)> {
        let start = self.prim_start[b];
        pl.prims[start..start + self.shapes[b].len()].iter().zip(self.shapes[b].iter().map(|(_, s)| s.0.as_ref()))
    }

    /// Lower bound of the distance of pair (a, b) from the bounding spheres.
    fn bound_gap(&self, poses: &[Pose], a: usize, b: usize) -> f64 {
        let (ba, bb) = (&self.bodies[a].bound, &self.bodies[b].bound);
        let ca = poses[a] * Point3::new(ba[0], ba[1], ba[2]);
        let cb = poses[b] * Point3::new(bb[0], bb[1], bb[2]);
        (ca - cb).norm() - ba[3] - bb[3]
    }

    /// Every primitive pair of the checked body pairs closer than `within` (m), with witness
    /// points and normal, into `out`; returns the smallest distance seen (≥ `within` when none
    /// is closer) and its pair.
    pub fn contacts(&self, pl: &Placement, within: f64, out: &mut Vec<Contact>) -> (f64, Option<(usize, usize)>) {
        let poses = &pl.frames;
        out.clear();
        let mut min_d = within;
        let mut worst = None;
        for &(a, b) in &self.pairs {
            if self.bound_gap(poses, a, b) > within {
                continue;
            }
            if self.use_spheres {
                // eq 4.17 as a penetration depth between sphere pairs, centres as witnesses.
                for si in &self.bodies[a].spheres {
                    let ci = poses[a] * Point3::new(si[0], si[1], si[2]);
                    for sj in &self.bodies[b].spheres {
                        let cj = poses[b] * Point3::new(sj[0], sj[1], sj[2]);
                        let d = ci - cj;
                        let norm = d.norm();
                        let dist = norm - si[3] - sj[3];
                        if dist < min_d {
                            min_d = dist;
                            worst = Some((a, b));
                        }
                        if dist < within {
                            let normal = if norm > 1e-12 { d / norm } else { Vector3::z() };
                            out.push(Contact { a, b, point_a: ci.coords, point_b: cj.coords, dist, normal });
                        }
                    }
                }
                continue;
            }
            for (pa, sa) in self.placed(pl, a) {
                for (pb, sb) in self.placed(pl, b) {
                    let c = parry3d::query::contact(pa, sa, pb, sb, within as f32);
                    let Ok(Some(c)) = c else { continue };
                    let dist = c.dist as f64;
                    if dist < min_d {
                        min_d = dist;
                        worst = Some((a, b));
                    }
                    if dist < within {
                        let v = |p: Vec3| Vector3::new(p.x as f64, p.y as f64, p.z as f64);
                        out.push(Contact { a, b, point_a: v(c.point1), point_b: v(c.point2), dist, normal: -v(c.normal1) });
                    }
                }
            }
        }
        (min_d, worst)
    }

    /// Exact clearance of every checked pair at `dense + 1` points (parry3d distances), and
    /// the s values (local minima) where bodies touch or overlap, for adaptive sampling.
    pub fn check(&self, e: &Ensemble, spline: &BSpline, dense: usize) -> (Clearance, Vec<f64>) {
        let mut scratch = e.scratch();
        let mut q = vec![0.0; e.dof()];
        let mut pl = Placement::default();
        let mut best = Clearance { min_m: f64::INFINITY, ..Default::default() };
        let mut mins = vec![f64::INFINITY; dense + 1];
        for (k, mk) in mins.iter_mut().enumerate() {
            let s = k as f64 / dense as f64;
            spline.position(s, &mut q);
            if e.update(&q, &mut scratch).is_err() {
                continue;
            }
            self.place(e, &scratch, &mut pl);
            let mut sample_min = f64::INFINITY;
            let mut sample_pair = (0, 0);
            for &(a, b) in &self.pairs {
                // Bounding spheres bound the distance from below: skip pairs that cannot beat
                // the closest pair of this sample.
                if self.bound_gap(&pl.frames, a, b) > sample_min {
                    continue;
                }
                for (pa, sa) in self.placed(&pl, a) {
                    for (pb, sb) in self.placed(&pl, b) {
                        let d = parry3d::query::distance(pa, sa, pb, sb).map_or(f64::INFINITY, |r| r.distance as f64);
                        if d < sample_min {
                            sample_min = d;
                            sample_pair = (a, b);
                        }
                    }
                }
            }
            *mk = sample_min;
            if sample_min <= 0.0 {
                best.colliding_samples += 1;
            }
            if sample_min < best.min_m {
                best.min_m = sample_min;
                best.s = s;
                best.pair = format!("{} – {}", self.bodies[sample_pair.0].name, self.bodies[sample_pair.1].name);
            }
        }
        // Contact regions (distance 0 inside overlaps): their midpoints.
        let mut bad = Vec::new();
        let mut k = 0;
        while k <= dense {
            if mins[k] <= 0.0 {
                let start = k;
                while k < dense && mins[k + 1] <= 0.0 {
                    k += 1;
                }
                bad.push((start + k) as f64 / (2 * dense) as f64);
            }
            k += 1;
        }
        (best, bad)
    }
}

/// Two primitives closer than the margin: witness points (world), signed distance, and the
/// unit normal from b to a (the direction a must move to separate).
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    /// Body a.
    pub a: usize,
    /// Body b.
    pub b: usize,
    /// Witness point on a (world, m).
    pub point_a: Vector3<f64>,
    /// Witness point on b (world, m).
    pub point_b: Vector3<f64>,
    /// Signed distance (m; negative: penetration depth).
    pub dist: f64,
    /// Unit normal from b towards a.
    pub normal: Vector3<f64>,
}

fn to_parry(p: &Pose) -> PPose {
    let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
    let t = p.translation.vector;
    PPose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// The parry primitive (cylinders along parry's y: their pose carries the turn, see
/// `body_from`; capsules are built along z directly).
fn parry_shape(s: &Shape) -> Box<dyn PShape> {
    match s {
        Shape::Box { size } => Box::new(Cuboid::new(Vec3::new(size[0] as f32 / 2.0, size[1] as f32 / 2.0, size[2] as f32 / 2.0))),
        Shape::Sphere { radius } => Box::new(Ball::new(*radius as f32)),
        Shape::Cylinder { radius, length } => Box::new(Cylinder::new(*length as f32 / 2.0, *radius as f32)),
        Shape::Capsule { radius, length } => Box::new(Capsule::new_z(*length as f32 / 2.0, *radius as f32)),
        Shape::Mesh { .. } => Box::new(Ball::new(0.0)),
    }
}
