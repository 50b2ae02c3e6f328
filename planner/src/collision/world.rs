//! The collision world: bodies (links with collision elements, obstacles), the checked
//! pairs, and the queries on them (see the module doc of [`super`] for the problem).

use nalgebra::{Point3, Vector3};
use parry3d::math::{Pose as PPose, Vec3};
use parry3d::shape::{Shape as PShape, SharedShape};
use serde::Serialize;
use shared::config::CellConfig;
use shared::embedded::FileRef;
use shared::kinematics::{Ensemble, EnsembleScratch, FrameId, RobotModel};
use shared::math::Pose;
use shared::spline::BSpline;

use super::config::{CollisionConfig, DistanceModel};
use super::error::{CollisionError, invalid};
use super::geometry::{Element, MeshCache, Obstacle, robot_elements_cached, to_parry};
use super::spheres::{Sphere, cover};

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
    /// Collision elements, posed in the frame (`offset` included).
    pub elements: Vec<Element>,
}

/// A collision world: its bodies, the pairs checked, and the optimiser's settings.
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
    /// parry3d shapes per body (primitives, convex mesh pieces): pose in the body's frame.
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

fn body_from(name: String, group: String, frame: FrameId, offset: Pose, mask: u32, elements: &[Element]) -> Body {
    let elements: Vec<Element> =
        elements.iter().map(|e| Element { origin: offset * e.origin, geometry: e.geometry.clone() }).collect();
    let spheres: Vec<Sphere> = elements.iter().flat_map(|e| cover(&e.origin, &e.geometry)).collect();
    let bound = bound_of(&spheres);
    Body { name, group, frame, offset, mask, spheres, bound, elements }
}

impl CollisionModel {
    /// Builds the world of a cell (`cell_file` to find its URDFs and their meshes) with
    /// `obstacles`. `path_frames` are the (moving, reference) frames of the paths whose
    /// members may touch when `cfg.allow_path_contact` (empty when there is no path).
    pub fn build(
        e: &Ensemble,
        cell: &CellConfig,
        cell_file: &FileRef,
        obstacles: &[Obstacle],
        cfg: &CollisionConfig,
        path_frames: &[(FrameId, FrameId)],
    ) -> Result<CollisionModel, CollisionError> {
        if !(cfg.margin_m.is_finite() && cfg.margin_m >= 0.0) {
            return Err(invalid("collision.margin_m", format!("{} must not be negative", cfg.margin_m)));
        }
        if !(cfg.weight.is_finite() && cfg.weight > 0.0) {
            return Err(invalid("collision.weight", format!("{} must be positive", cfg.weight)));
        }
        if e.dof() > 32 {
            return Err(invalid("members", format!("{} joints: the collision world handles at most 32", e.dof())));
        }
        let mask_of = |f: FrameId| (0..e.dof()).fold(0u32, |m, k| if e.moves(k, f) { m | (1 << k) } else { m });
        let mut bodies = Vec::new();
        let mut unattached = Vec::new();
        let mut cache = MeshCache::default();
        for (i, m) in cell.members.iter().enumerate() {
            let field = format!("members[{i}].urdf");
            let file = cell_file.relative(&m.urdf);
            let urdf_err = |reason: String| CollisionError::Urdf { field: field.clone(), file: file.display(), reason };
            let text = file.read().map_err(urdf_err)?;
            let model = RobotModel::from_urdf_str(&text).map_err(|x| urdf_err(x.to_string()))?;
            for l in robot_elements_cached(&model, &file, &field, &format!("{}/", m.name), &mut cache)? {
                let fname = format!("{}/{}", m.name, l.link);
                match e.frame(&fname) {
                    Ok(f) => bodies.push(body_from(fname, m.name.clone(), f, Pose::identity(), mask_of(f), &l.elements)),
                    Err(_) => unattached.push(fname),
                }
            }
        }
        for (i, o) in obstacles.iter().enumerate() {
            let frame = e
                .frame(&o.frame)
                .map_err(|_| invalid(format!("obstacles[{i}].frame"), format!("'{}' is not a frame of the cell", o.frame)))?;
            let el = Element { origin: Pose::identity(), geometry: o.geometry.clone() };
            bodies.push(body_from(format!("obstacle/{}", o.name), o.name.clone(), frame, o.pose, mask_of(frame), &[el]));
        }
        let groups: Vec<&str> =
            cell.members.iter().map(|m| m.name.as_str()).chain(obstacles.iter().map(|o| o.name.as_str())).collect();
        let names: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
        for (k, [a, b]) in cfg.allow.iter().enumerate() {
            for n in [a, b] {
                if !groups.contains(&n.as_str()) && !names.contains(&n.as_str()) {
                    return Err(invalid(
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
        let shapes: Vec<Vec<(Pose, SharedShape)>> = bodies
            .iter()
            .map(|b| {
                b.elements.iter().flat_map(|el| el.geometry.parry_shapes().into_iter().map(|(p, s)| (el.origin * p, s))).collect()
            })
            .collect();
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
            use_spheres: cfg.model == DistanceModel::Spheres,
        })
    }

    /// Bodies with a non-convex mesh object that its hull fills in by more than `min_m`:
    /// (`body: mesh file, object`, how far in m), for a notice.
    pub fn filled_in_meshes(&self, min_m: f64) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        for b in &self.bodies {
            for m in b.elements.iter().filter_map(|e| e.geometry.as_mesh()) {
                for p in m.pieces.iter().filter(|p| p.hull_excess_m > min_m) {
                    out.push((format!("{}: {}, object '{}'", b.name, m.source, p.name), p.hull_excess_m));
                }
            }
        }
        out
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

    /// The first checked pair whose bodies intersect at a placement (exact parry3d tests,
    /// bounding spheres first), or none: the boolean question a free-motion planner asks.
    pub fn touching(&self, pl: &Placement) -> Option<(usize, usize)> {
        self.pairs.iter().copied().find(|&(a, b)| {
            self.bound_gap(&pl.frames, a, b) <= 0.0
                && self.placed(pl, a).any(|(pa, sa)| {
                    self.placed(pl, b)
                        .any(|(pb, sb)| parry3d::query::intersection_test(pa, sa, pb, sb).map_or(true, |r| r.intersecting))
                })
        })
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
