//! The exact checker: the robot's real collision geometry (URDF primitives, convex mesh
//! pieces, attached bodies) posed by the chain's forward kinematics and tested pair by pair
//! with parry3d (its intersection test, overruled only where a separating axis of the exact
//! shapes proves a pair apart: [`shapes_touch`]); bounding spheres skip distant pairs. It is
//! the reference the sphere checkers answer as (tests/p2p_check.rs), names the touching pair
//! of an invalid start or goal, and is the narrow phase of the sphere checkers.

use nalgebra::Point3;
use parry3d::math::Pose as PPose;
use parry3d::shape::SharedShape;
use shared::math::Pose;

use super::CollisionCheck;
use crate::collision::to_parry;
use crate::p2p::scene::{Body, Scene};

/// Exact checks on one scene (module docs). Holds its buffers: checking allocates nothing.
#[derive(Debug, Clone)]
pub struct ExactChecker<'s> {
    scene: &'s Scene,
    links: Vec<Pose>,
    /// Placed shapes of each robot body.
    robot: Vec<Vec<PPose>>,
    /// World centre of each robot body's bound.
    centres: Vec<Point3<f64>>,
    /// Placed shapes of each obstacle (fixed).
    obstacles: Vec<Vec<PPose>>,
    obstacle_centres: Vec<Point3<f64>>,
    checks: u64,
}

/// Which pair touches.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Touch {
    /// Two bodies of the robot (names).
    SelfCollision(String, String),
    /// A robot body and an obstacle.
    Obstacle(String, String),
}

impl core::fmt::Display for Touch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Touch::SelfCollision(a, b) => write!(f, "robot bodies '{a}' and '{b}' collide"),
            Touch::Obstacle(a, b) => write!(f, "robot body '{a}' collides with obstacle '{b}'"),
        }
    }
}

fn centre(b: &Body) -> Point3<f64> {
    Point3::new(b.bound[0], b.bound[1], b.bound[2])
}

/// A body placed for the exact test: the body, the world centre of its bound, the world poses
/// of its shapes.
pub(crate) type Placed<'a> = (&'a Body, Point3<f64>, &'a [PPose]);

/// The exact test of one pair of placed bodies: bounds apart ⇒ clear, else parry3d's
/// intersection test shape by shape. The one definition of "touching" both checkers use.
pub(crate) fn bodies_touch((ba, ca, pa): Placed<'_>, (bb, cb, pb): Placed<'_>) -> bool {
    !bounds_apart((ba, ca), (bb, cb))
        && ba
            .shapes
            .iter()
            .zip(pa)
            .any(|((_, sa), pa)| bb.shapes.iter().zip(pb).any(|((_, sb), pb)| shapes_touch(pa, sa, pb, sb)))
}

/// Whether two bodies' bounds (world centres given) are apart.
pub(crate) fn bounds_apart((ba, ca): (&Body, Point3<f64>), (bb, cb): (&Body, Point3<f64>)) -> bool {
    (ca - cb).norm() > ba.bound[3] + bb.bound[3]
}

/// Whether two placed shapes touch: the one definition both checkers use.
///
/// parry3d's intersection test (GJK) answers, except that a "touching" it reports is
/// dropped when a separating axis of the two exact shapes, as placed for parry3d, proves
/// them apart (`spheres::proved_apart`: a plane with each shape's exact support on its own
/// side, margins included, is a proof). parry3d 0.31's GJK reports some cylinder pairs
/// touching that are millimetres apart — e.g. a UR5 wrist cylinder 3.4 mm from a box by
/// parry3d's own contact query, 3.5 mm by sampling the cylinder
/// (tests/p2p_check.rs: `parrys_cylinder_false_positive_is_not_a_touch`). An unsupported pair
/// counts as touching.
pub(crate) fn shapes_touch(pa: &PPose, sa: &SharedShape, pb: &PPose, sb: &SharedShape) -> bool {
    parry3d::query::intersection_test(pa, sa.0.as_ref(), pb, sb.0.as_ref()).map_or(true, |r| r.intersecting)
        && !super::spheres::proved_apart(pa, sa, pb, sb)
}

/// The world centre of a body's bound, its frame at `t`.
pub(crate) fn bound_centre(t: &Pose, b: &Body) -> Point3<f64> {
    t * centre(b)
}

impl<'s> ExactChecker<'s> {
    /// A checker for `scene`.
    pub fn new(scene: &'s Scene) -> ExactChecker<'s> {
        let obstacles = scene.obstacles.iter().map(|b| b.shapes.iter().map(|(p, _)| to_parry(p)).collect()).collect();
        let obstacle_centres = scene.obstacles.iter().map(centre).collect();
        ExactChecker {
            scene,
            links: vec![Pose::identity(); scene.chain.links().len()],
            robot: scene.robot.iter().map(|b| vec![PPose::IDENTITY; b.shapes.len()]).collect(),
            centres: vec![Point3::origin(); scene.robot.len()],
            obstacles,
            obstacle_centres,
            checks: 0,
        }
    }

    fn place(&mut self, q: &[f64]) {
        // A configuration of the wrong length is a caller's bug: the scene checked the request.
        self.scene.chain.link_poses(q, &mut self.links).expect("configuration of the chain's length");
        for (k, b) in self.scene.robot.iter().enumerate() {
            let t = &self.links[b.link];
            for (slot, (p, _)) in self.robot[k].iter_mut().zip(&b.shapes) {
                *slot = to_parry(&(t * p));
            }
            self.centres[k] = bound_centre(t, b);
        }
    }

    fn robot_pair(&self, a: usize, b: usize) -> bool {
        let s = self.scene;
        bodies_touch(
            (&s.robot[a], self.centres[a], self.robot[a].as_slice()),
            (&s.robot[b], self.centres[b], self.robot[b].as_slice()),
        )
    }

    fn obstacle_pair(&self, a: usize, o: usize) -> bool {
        let s = self.scene;
        bodies_touch(
            (&s.robot[a], self.centres[a], self.robot[a].as_slice()),
            (&s.obstacles[o], self.obstacle_centres[o], self.obstacles[o].as_slice()),
        )
    }

    /// The first pair that touches at `q` (obstacles first), or none.
    pub fn first_touch(&mut self, q: &[f64]) -> Option<Touch> {
        self.checks += 1;
        self.place(q);
        let s = self.scene;
        if let Some(&(a, o)) = s.env_pairs.iter().find(|&&(a, o)| self.obstacle_pair(a, o)) {
            return Some(Touch::Obstacle(s.robot[a].name.clone(), s.obstacles[o].name.clone()));
        }
        s.self_pairs
            .iter()
            .find(|&&(a, b)| self.robot_pair(a, b))
            .map(|&(a, b)| Touch::SelfCollision(s.robot[a].name.clone(), s.robot[b].name.clone()))
    }
}

impl ExactChecker<'_> {
    /// Indices into `scene.self_pairs` of every self pair touching at `q`.
    pub fn touching_self_pairs(&mut self, q: &[f64]) -> Vec<usize> {
        self.checks += 1;
        self.place(q);
        (0..self.scene.self_pairs.len())
            .filter(|&k| {
                let (a, b) = self.scene.self_pairs[k];
                self.robot_pair(a, b)
            })
            .collect()
    }
}

impl CollisionCheck for ExactChecker<'_> {
    fn collides(&mut self, q: &[f64]) -> bool {
        self.checks += 1;
        self.place(q);
        let s = self.scene;
        s.env_pairs.iter().any(|&(a, o)| self.obstacle_pair(a, o)) || s.self_pairs.iter().any(|&(a, b)| self.robot_pair(a, b))
    }

    fn checks(&self) -> u64 {
        self.checks
    }
}
