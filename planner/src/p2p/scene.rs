//! The world of a point-to-point request: the chain's bodies (links with collision
//! geometry, merged by rigid group, and attached bodies), the fixed obstacles, and which
//! pairs are checked.
//!
//! **Bodies.** Every link the chain carries (the path from base to tip and links fixed to
//! it) with `<collision>` elements is a robot body, in its link frame; an attached body
//! joins the link that carries it. A body's *group* is the number of movable joints above
//! it (0: rigid with the base). Obstacles are fixed in the base frame.
//!
//! **Pairs.** Robot–obstacle pairs for every robot body that moves (group > 0); robot–robot
//! pairs whose groups differ by two or more (bodies in one group are rigid together, bodies
//! one joint apart touch at that joint by construction), minus the SRDF's
//! `<disable_collisions>` pairs. A link with collision geometry that the chain does not carry
//! (behind a joint off the chain) is an error: it would be a hole in the world.
//!
//! Owns: loading the request's robot, meshes and SRDF (cached across requests), bodies,
//! pairs. Must not touch: planning.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parry3d::shape::SharedShape;
use shared::embedded::FileRef;
use shared::kinematics::{Chain, JointLimits, RobotModel, Shape};
use shared::math::Pose;

use super::request::{Request, RequestError, ShapeSpec, resolve};
use crate::collision::spheres::{Sphere, cover};
use crate::collision::{Element, Geometry, Mesh, robot_elements};

/// A body: shapes and spheres in its frame (a link frame, or the base frame for obstacles).
#[derive(Debug, Clone)]
pub struct Body {
    /// `link`, `link+attached name`, or the obstacle's name.
    pub name: String,
    /// Index into [`Chain::links`] (obstacles: the base link, 0).
    pub link: usize,
    /// Movable joints above it (0: fixed with the base).
    pub group: usize,
    /// Collision elements in the frame.
    pub elements: Vec<Element>,
    /// parry3d shapes (primitives, convex mesh pieces) with their poses in the frame.
    pub shapes: Vec<(Pose, SharedShape)>,
    /// Spheres that contain the elements, in the frame.
    pub spheres: Vec<Sphere>,
    /// One sphere containing all of them.
    pub bound: Sphere,
}

/// The world of a request (module docs).
#[derive(Debug, Clone)]
pub struct Scene {
    /// Base to tip.
    pub chain: Chain,
    /// Joint names, chain order.
    pub joint_names: Vec<String>,
    /// Joint limits, chain order.
    pub limits: Vec<JointLimits>,
    /// Bodies carried by the chain.
    pub robot: Vec<Body>,
    /// Fixed obstacles (base frame).
    pub obstacles: Vec<Body>,
    /// Checked robot–robot pairs (indices into `robot`).
    pub self_pairs: Vec<(usize, usize)>,
    /// Checked robot–obstacle pairs (robot index, obstacle index).
    pub env_pairs: Vec<(usize, usize)>,
    /// SRDF pairs that named no body of the chain (ignored; for a notice).
    pub srdf_unknown: Vec<(String, String)>,
}

/// Robot models, meshes and SRDFs already read, so a batch loads each file once.
#[derive(Debug, Default)]
pub struct SceneCache {
    robots: HashMap<PathBuf, Arc<(RobotModel, Vec<crate::collision::LinkElements>)>>,
    meshes: HashMap<(PathBuf, [u64; 3]), Arc<Mesh>>,
    srdfs: HashMap<PathBuf, Arc<Vec<(String, String)>>>,
    scenes: HashMap<String, Arc<Scene>>,
}

fn bound_of(spheres: &[Sphere]) -> Sphere {
    if spheres.is_empty() {
        return [0.0, 0.0, 0.0, -1.0];
    }
    let n = spheres.len() as f64;
    let c = spheres.iter().fold([0.0; 3], |a, s| [a[0] + s[0] / n, a[1] + s[1] / n, a[2] + s[2] / n]);
    let r = spheres
        .iter()
        .map(|s| ((s[0] - c[0]).powi(2) + (s[1] - c[1]).powi(2) + (s[2] - c[2]).powi(2)).sqrt() + s[3])
        .fold(0.0, f64::max);
    [c[0], c[1], c[2], r]
}

fn body(name: String, link: usize, group: usize, elements: Vec<Element>) -> Body {
    let shapes = elements.iter().flat_map(|el| el.geometry.parry_shapes().into_iter().map(|(p, s)| (el.origin * p, s))).collect();
    let spheres: Vec<Sphere> = elements.iter().flat_map(|e| cover(&e.origin, &e.geometry)).collect();
    let bound = bound_of(&spheres);
    Body { name, link, group, elements, shapes, spheres, bound }
}

impl SceneCache {
    /// The scene of `req` (paths relative to `dir`): built once per distinct robot, attached
    /// bodies and scene, then shared.
    pub fn scene(&mut self, req: &Request, dir: &Path) -> Result<Arc<Scene>, RequestError> {
        let key = serde_json::to_string(&(&req.robot, &req.attached, &req.scene, dir)).unwrap_or_default();
        if let Some(s) = self.scenes.get(&key) {
            return Ok(s.clone());
        }
        let s = Arc::new(self.build(req, dir)?);
        self.scenes.insert(key, s.clone());
        Ok(s)
    }

    /// The scene of `req` without checking its start and goal (for tools that only need the
    /// bodies).
    pub fn scene_unchecked(&mut self, req: &Request, dir: &Path) -> Result<Scene, RequestError> {
        self.build_bodies(req, dir)
    }

    fn robot(&mut self, file: &Path) -> Result<Arc<(RobotModel, Vec<crate::collision::LinkElements>)>, RequestError> {
        if let Some(r) = self.robots.get(file) {
            return Ok(r.clone());
        }
        let fr = FileRef::disk(file);
        let text = fr.read().map_err(|e| RequestError::new("robot.urdf", format!("'{}': {e}", file.display())))?;
        let model = RobotModel::from_urdf_str(&text)
            .map_err(|e| RequestError::new("robot.urdf", format!("'{}': {e}", file.display())))?;
        let elements = robot_elements(&model, &fr, "robot.urdf", "").map_err(|e| RequestError::new(e.field(), e.reason()))?;
        let r = Arc::new((model, elements));
        self.robots.insert(file.to_path_buf(), r.clone());
        Ok(r)
    }

    fn mesh(&mut self, file: &Path, scale: [f64; 3], field: &str) -> Result<Arc<Mesh>, RequestError> {
        let key = (file.to_path_buf(), scale.map(f64::to_bits));
        if let Some(m) = self.meshes.get(&key) {
            return Ok(m.clone());
        }
        let m = Mesh::load(&FileRef::disk(file), scale)
            .map_err(|e| RequestError::new(field, format!("mesh '{}': {e}", file.display())))?;
        let m = Arc::new(m);
        self.meshes.insert(key, m.clone());
        Ok(m)
    }

    fn srdf(&mut self, file: &Path) -> Result<Arc<Vec<(String, String)>>, RequestError> {
        if let Some(s) = self.srdfs.get(file) {
            return Ok(s.clone());
        }
        let text =
            std::fs::read_to_string(file).map_err(|e| RequestError::new("robot.srdf", format!("'{}': {e}", file.display())))?;
        let s =
            Arc::new(disabled_pairs(&text).map_err(|e| RequestError::new("robot.srdf", format!("'{}': {e}", file.display())))?);
        self.srdfs.insert(file.to_path_buf(), s.clone());
        Ok(s)
    }

    fn geometry(&mut self, shape: &ShapeSpec, dir: &Path, field: &str) -> Result<Geometry, RequestError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(RequestError::new(format!("{field}.{name}"), format!("{v} must be positive")))
            }
        };
        let prim = |s: Shape| Geometry::primitive(s).map_err(|r| RequestError::new(field, r));
        match shape {
            ShapeSpec::Box(size) => {
                for (k, v) in size.iter().enumerate() {
                    pos(&format!("box[{k}]"), *v)?;
                }
                prim(Shape::Box { size: *size })
            }
            ShapeSpec::Sphere(r) => prim(Shape::Sphere { radius: pos("sphere", *r)? }),
            ShapeSpec::Cylinder { radius, length } => {
                prim(Shape::Cylinder { radius: pos("cylinder.radius", *radius)?, length: pos("cylinder.length", *length)? })
            }
            ShapeSpec::Mesh { path, scale } => {
                Ok(Geometry::mesh(self.mesh(&resolve(dir, path), *scale, &format!("{field}.mesh.path"))?))
            }
        }
    }

    fn build(&mut self, req: &Request, dir: &Path) -> Result<Scene, RequestError> {
        let scene = self.build_bodies(req, dir)?;
        scene.check_configuration("start", &req.start)?;
        scene.check_configuration("goal", &req.goal)?;
        Ok(scene)
    }

    fn build_bodies(&mut self, req: &Request, dir: &Path) -> Result<Scene, RequestError> {
        let urdf = resolve(dir, &req.robot.urdf);
        let robot = self.robot(&urdf)?;
        let (model, link_elements) = (&robot.0, &robot.1);
        let chain = model.chain(&req.robot.base, &req.robot.tip).map_err(|e| {
            let field = if model.link_index(&req.robot.base).is_err() { "robot.base" } else { "robot.tip" };
            RequestError::new(field, e.to_string())
        })?;
        let links = chain.links();
        let mut robot_bodies: Vec<Body> = Vec::new();
        for le in link_elements.iter() {
            let Some(li) = links.iter().position(|l| l.name == le.link) else {
                return Err(RequestError::new(
                    "robot.tip",
                    format!(
                        "link '{}' has collision geometry but the chain {} → {} does not carry it (it sits behind a joint off the chain): choose a base and tip whose chain carries it",
                        le.link, req.robot.base, req.robot.tip
                    ),
                ));
            };
            let group = links[li].after_joint.map_or(0, |j| j + 1);
            robot_bodies.push(body(le.link.clone(), li, group, le.elements.clone()));
        }
        for (i, a) in req.attached.iter().enumerate() {
            let field = format!("attached[{i}]");
            let Some(li) = links.iter().position(|l| l.name == a.link) else {
                let known: Vec<&str> = links.iter().map(|l| l.name.as_str()).collect();
                return Err(RequestError::new(
                    format!("{field}.link"),
                    format!("'{}' is not a link of the chain (links: {})", a.link, known.join(", ")),
                ));
            };
            if req.attached[..i].iter().any(|b| b.name == a.name) || a.name.is_empty() {
                return Err(RequestError::new(format!("{field}.name"), format!("'{}' is empty or used twice", a.name)));
            }
            let geometry = self.geometry(&a.shape, dir, &format!("{field}.shape"))?;
            let origin = a.pose.to_pose(&format!("{field}.pose"))?;
            let group = links[li].after_joint.map_or(0, |j| j + 1);
            robot_bodies.push(body(a.name.clone(), li, group, vec![Element { origin, geometry }]));
        }
        let mut obstacles = Vec::new();
        for (i, o) in req.scene.iter().enumerate() {
            let field = format!("scene[{i}]");
            if req.scene[..i].iter().any(|b| b.name == o.name) || o.name.is_empty() {
                return Err(RequestError::new(format!("{field}.name"), format!("'{}' is empty or used twice", o.name)));
            }
            let geometry = self.geometry(&o.shape, dir, &format!("{field}.shape"))?;
            let origin = o.pose.to_pose(&format!("{field}.pose"))?;
            obstacles.push(body(o.name.clone(), 0, 0, vec![Element { origin, geometry }]));
        }
        let disabled = match &req.robot.srdf {
            Some(p) => self.srdf(&resolve(dir, p))?,
            None => Arc::new(Vec::new()),
        };
        // An attached body is disabled with whatever its link is disabled with.
        let link_name = |b: &Body| links[b.link].name.clone();
        let is_disabled = |a: &Body, b: &Body| {
            let (la, lb) = (link_name(a), link_name(b));
            disabled.iter().any(|(x, y)| {
                let m = |u: &str, v: &str| (u == a.name || u == la) && (v == b.name || v == lb);
                m(x, y) || m(y, x)
            })
        };
        let mut self_pairs = Vec::new();
        for i in 0..robot_bodies.len() {
            for j in i + 1..robot_bodies.len() {
                let (a, b) = (&robot_bodies[i], &robot_bodies[j]);
                if a.group.abs_diff(b.group) >= 2 && !is_disabled(a, b) {
                    self_pairs.push((i, j));
                }
            }
        }
        let mut env_pairs = Vec::new();
        for (i, a) in robot_bodies.iter().enumerate() {
            if a.group == 0 {
                continue;
            }
            for j in 0..obstacles.len() {
                env_pairs.push((i, j));
            }
        }
        let srdf_unknown = disabled
            .iter()
            .filter(|(x, y)| {
                let known =
                    |n: &str| robot_bodies.iter().any(|b| b.name == n || link_name(b) == n) || links.iter().any(|l| l.name == n);
                !(known(x) && known(y))
            })
            .cloned()
            .collect();
        let joint_names = chain.joints().iter().map(|j| j.name.clone()).collect();
        let limits = chain.limits().copied().collect();
        Ok(Scene { chain, joint_names, limits, robot: robot_bodies, obstacles, self_pairs, env_pairs, srdf_unknown })
    }
}

impl Scene {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// A configuration's length (limits are a planning outcome, not a request error).
    pub fn check_configuration(&self, field: &str, q: &[f64]) -> Result<(), RequestError> {
        if q.len() != self.dof() {
            return Err(RequestError::new(
                field,
                format!("{} values for a chain of {} joints ({})", q.len(), self.dof(), self.joint_names.join(", ")),
            ));
        }
        Ok(())
    }

    /// The first joint outside its limits at `q`: (name, value, lower, upper).
    pub fn outside_limits(&self, q: &[f64]) -> Option<(String, f64, f64, f64)> {
        self.limits
            .iter()
            .zip(q)
            .zip(&self.joint_names)
            .find(|((l, v), _)| !l.contains(**v, 1e-9))
            .map(|((l, v), n)| (n.clone(), *v, l.lower, l.upper))
    }
}

/// The `<disable_collisions link1= link2=/>` pairs of an SRDF.
pub fn disabled_pairs(srdf: &str) -> Result<Vec<(String, String)>, String> {
    let doc = roxmltree::Document::parse(srdf).map_err(|e| format!("not XML: {e}"))?;
    let mut out = Vec::new();
    for n in doc.descendants().filter(|n| n.has_tag_name("disable_collisions")) {
        let (Some(a), Some(b)) = (n.attribute("link1"), n.attribute("link2")) else {
            let line = doc.text_pos_at(n.range().start).row;
            return Err(format!("line {line}: <disable_collisions> needs link1 and link2"));
        };
        out.push((a.to_string(), b.to_string()));
    }
    Ok(out)
}

/// Why a generated SRDF disables a pair (MoveIt Setup Assistant's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisableReason {
    /// The pair touches at the all-zero configuration.
    Default,
    /// The pair touches in at least 95 % of the sampled configurations.
    Always,
}

impl DisableReason {
    /// The SRDF `reason` attribute.
    pub fn as_str(self) -> &'static str {
        match self {
            DisableReason::Default => "Default",
            DisableReason::Always => "Always",
        }
    }
}

/// The self-collision pairs of `scene` a robot description should disable, found the way
/// MoveIt's Setup Assistant does: pairs (of links with geometry, two or more joints apart)
/// that touch at the zero configuration or in ≥ 95 % of `samples` uniform configurations
/// within the limits (continuous joints: ±π). Deterministic for a seed.
pub fn colliding_pairs(scene: &Scene, samples: usize, seed: u64) -> Vec<(String, String, DisableReason)> {
    use rand::{RngExt, SeedableRng};
    let mut exact = super::check::ExactChecker::new(scene);
    let n = scene.dof();
    let zero = vec![0.0; n];
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut hits = vec![0usize; scene.self_pairs.len()];
    let touching = |ex: &mut super::check::ExactChecker<'_>, q: &[f64]| ex.touching_self_pairs(q);
    let at_zero = touching(&mut exact, &zero);
    let mut q = vec![0.0; n];
    for _ in 0..samples {
        for (v, l) in q.iter_mut().zip(&scene.limits) {
            let (lo, hi) = (l.lower.max(-core::f64::consts::PI), l.upper.min(core::f64::consts::PI));
            *v = rng.random_range(lo..=hi);
        }
        for k in touching(&mut exact, &q) {
            hits[k] += 1;
        }
    }
    let mut out = Vec::new();
    for (k, &(a, b)) in scene.self_pairs.iter().enumerate() {
        let why = if at_zero.contains(&k) {
            Some(DisableReason::Default)
        } else if samples > 0 && hits[k] * 100 >= samples * 95 {
            Some(DisableReason::Always)
        } else {
            None
        };
        if let Some(w) = why {
            out.push((scene.robot[a].name.clone(), scene.robot[b].name.clone(), w));
        }
    }
    out
}

/// An SRDF with `pairs` as `<disable_collisions>`.
pub fn srdf_text(robot: &str, pairs: &[(String, String, DisableReason)]) -> String {
    let mut s = format!("<?xml version=\"1.0\"?>\n<robot name=\"{robot}\">\n");
    for (a, b, w) in pairs {
        s.push_str(&format!("  <disable_collisions link1=\"{a}\" link2=\"{b}\" reason=\"{}\"/>\n", w.as_str()));
    }
    s.push_str("</robot>\n");
    s
}
