//! The sphere checker: the exact checker's answer at a fraction of its cost, for planning.
//!
//! **Problem.** Does the robot at Θ touch the scene or itself (§3.2)? Every robot body B has
//! spheres S_B = {(c_i, r_i)} in its link frame that *contain* its geometry G_B
//! (`collision::spheres::cover`). For a checked pair (A, O):
//! - every sphere of A clear of O ⇒ T_A(Θ)·G_A ∩ O = ∅ (containment), and
//! - some sphere of A meets O ⇒ nothing yet: the exact parry3d test of that one pair decides
//!   (the test `exact::bodies_touch` of the [`ExactChecker`](super::ExactChecker): bounds,
//!   then parry3d shape pair by shape pair, on poses computed bit for bit as it computes them).
//!
//! So `SphereChecker::collides(Θ) == ExactChecker::collides(Θ)` for every Θ; only near
//! contacts pay for parry3d. The sphere tests run in f32 with every robot radius grown by
//! [`MARGIN_M`], far above f32 rounding of forward kinematics and shapes (~1 µm at 1 m), so
//! "clear in f32" is clear in exact arithmetic.
//!
//! **Certificates** ([`SphereChecker::with_certificates`]). Most pairs whose spheres meet are
//! apart (the sphere caps of a link's cylinders reach over the joint to the next-but-one
//! link), and parry3d's GJK costs about a microsecond a shape pair. A shape pair is *proved*
//! apart when some unit axis n has |n·(c_b − c_a)| > h_a(n) + h_b(n), h the exact support
//! half-width (box: Σ h_i |u_i·n|; cylinder along a: ½L|a·n| + r√(1 − (a·n)²); capsule or
//! ball: ½L|a·n| + r; other shapes: their box's), each grown by the margin. Axes tried: the
//! 15 of the oriented-box separating axis test (Gottschalk et al. 1996), then the direction
//! between the closest points of the two axis segments, between the centres, the shapes'
//! axes and their cross products. Proved pairs skip parry3d. Touching is defined as parry3d's
//! intersection test unless such a proof says otherwise (exact.rs `shapes_touch`: parry3d
//! 0.31 reports some apart cylinder pairs touching), so the certified checker answers as the
//! exact one does (tests/p2p_check.rs, 50 000 configurations per arm) with fewer than half its
//! parry3d calls.
//!
//! **Tests (obstacle frame, c a sphere centre, r its radius).** Box of half extents h:
//! ‖max(|p| − h, 0)‖ < r, p the centre in the box frame. Sphere (o, ρ): ‖c − o‖ < r + ρ.
//! Cylinder along z (radius ρ, half length h): (max(√(p_x² + p_y²) − ρ, 0))² +
//! (max(|p_z| − h, 0))² < r². Capsule: ‖(p_x, p_y, max(|p_z| − h, 0))‖ < r + ρ. Convex mesh
//! piece with face planes n·x ≤ d: clear when some plane has n·c − d > r (conservative near
//! edges and vertices, where the exact test decides). Robot–robot: ‖c_a − c_b‖ < r_a + r_b.
//!
//! **Layout.** The robot's spheres are one structure of arrays (x, y, z, r in f32), each
//! body's run padded to a multiple of [`LANES`] with spheres of negative radius that never
//! hit; posing is one forward-kinematics pass ([`Chain::link_poses`](shared::kinematics::Chain::link_poses))
//! and a 3×4 matrix per body over its run. Every test is a loop over chunks of [`LANES`] that
//! the compiler vectorises. Buffers are sized at construction: checking allocates nothing.
//!
//! **Not batched** (not built, so not measured). A VAMP-style layout (one SIMD lane per
//! configuration) would vectorise the FK pass and the sphere tests across configurations, but
//! the sphere tests already fill the lanes with spheres, FK is 15–20 % of a certified check
//! (benches/p2p_check.rs: `fk`), and the narrow phase and the early exit at the first
//! collision stay per configuration.
//!
//! Owns: the broad phase and the certificates. Must not touch: what "touching" means
//! (exact.rs decides).

use parry3d::math::Pose as PPose;
use parry3d::shape::SharedShape;
use shared::kinematics::Shape;
use shared::math::Pose;

use super::CollisionCheck;
use super::exact::{bound_centre, bounds_apart, shapes_touch};
use crate::collision::to_parry;
use crate::p2p::scene::{Body, Scene};

/// Sphere lanes per chunk: two SSE or one AVX register of f32.
pub const LANES: usize = 8;

/// How much every robot sphere is grown (m) so that f32 rounding never calls a touching pair
/// clear.
pub const MARGIN_M: f32 = 1e-4;

/// Radius of the padding spheres: negative, so r > 0 and r_a + r_b > 0 fail for them.
const PAD_R: f32 = -1e3;

/// A 3×4 row-major rigid transform in f32.
type Mat34 = [f32; 12];

fn mat34(p: &Pose) -> Mat34 {
    let m = p.rotation.matrix();
    let t = p.translation.vector;
    let f = |v: f64| v as f32;
    [
        f(m[(0, 0)]),
        f(m[(0, 1)]),
        f(m[(0, 2)]),
        f(t.x),
        f(m[(1, 0)]),
        f(m[(1, 1)]),
        f(m[(1, 2)]),
        f(t.y),
        f(m[(2, 0)]),
        f(m[(2, 1)]),
        f(m[(2, 2)]),
        f(t.z),
    ]
}

/// A primitive obstacle part in f32, with the base → part transform where it needs one.
#[derive(Debug, Clone)]
enum Part {
    Box {
        inv: Mat34,
        half: [f32; 3],
    },
    Ball {
        c: [f32; 3],
        r: f32,
    },
    Cylinder {
        inv: Mat34,
        r: f32,
        half: f32,
    },
    Capsule {
        inv: Mat34,
        r: f32,
        half: f32,
    },
    /// Face planes [n_x, n_y, n_z, d] in the base frame.
    Convex {
        planes: Vec<[f32; 4]>,
    },
}

/// An obstacle's parts, each with a bounding sphere [x, y, z, r] (base frame).
#[derive(Debug, Clone)]
struct ObstacleParts {
    parts: Vec<(Part, [f32; 4])>,
    bound: [f32; 4],
}

/// A robot body's run in the sphere arrays.
#[derive(Debug, Clone, Copy)]
struct Run {
    start: usize,
    /// Real spheres end here…
    real_end: usize,
    /// …padding ends here (a multiple of [`LANES`] after `start`).
    end: usize,
    link: usize,
    /// Bound in the link frame, radius grown by the margin.
    bound: [f32; 4],
}

/// Counts of the broad and narrow phases, for tuning and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SphereStats {
    /// Configurations checked.
    pub checks: u64,
    /// Pairs whose spheres met, handed to the exact test.
    pub exact_pairs: u64,
    /// Of those, pairs the exact test found touching.
    pub exact_hits: u64,
    /// Shape pairs (in those pairs) whose boxes met, tested by parry3d.
    pub parry_tests: u64,
}

/// Sphere broad phase with an exact narrow phase on one scene (module docs).
#[derive(Debug, Clone)]
pub struct SphereChecker<'s> {
    scene: &'s Scene,
    links: Vec<Pose>,
    mats: Vec<Mat34>,
    runs: Vec<Run>,
    /// Local sphere centres and grown radii, SoA, padded per run.
    lx: Vec<f32>,
    ly: Vec<f32>,
    lz: Vec<f32>,
    r: Vec<f32>,
    /// Posed centres of the current configuration.
    wx: Vec<f32>,
    wy: Vec<f32>,
    wz: Vec<f32>,
    /// World bound of each robot body at the current configuration.
    bounds: Vec<[f32; 4]>,
    obstacles: Vec<ObstacleParts>,
    /// Narrow phase: each robot body's bound centre (and boxes) at the current configuration,
    /// placed lazily (`placed_at`: the check number they were placed at); the obstacles'
    /// parry poses and bound centres.
    centres: Vec<nalgebra::Point3<f64>>,
    placed_at: Vec<u64>,
    obstacle_poses: Vec<Vec<PPose>>,
    obstacle_centres: Vec<nalgebra::Point3<f64>>,
    /// Middle phase: each robot shape's box in the link frame (pose, half extents), and the
    /// boxes placed with the shapes; the obstacles' boxes (base frame).
    local_boxes: Vec<Vec<(Pose, [f64; 3], Kind)>>,
    boxes: Vec<Vec<Obb>>,
    obstacle_boxes: Vec<Vec<Obb>>,
    stats: SphereStats,
    /// Whether separating-axis certificates skip parry3d (module docs: Certificates).
    certify: bool,
}

/// An oriented box around a shape: centre, axes (rows, unit), half extents (m, grown by the
/// margin), and what the shape is inside it (its exact support).
#[derive(Debug, Clone, Copy)]
struct Obb {
    c: [f64; 3],
    u: [[f64; 3]; 3],
    h: [f64; 3],
    kind: Kind,
}

/// A shape inside its box, for its support function.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// The box itself (cuboids; anything else is bounded by its box).
    Box,
    /// A cylinder along box axis `k`: half length, radius (m).
    Cylinder { k: usize, half: f64, r: f64 },
    /// A capsule along box axis `k` (a ball: half length 0): half length, radius (m).
    Round { k: usize, half: f64, r: f64 },
}

impl Obb {
    const ZERO: Obb = Obb { c: [0.0; 3], u: [[0.0; 3]; 3], h: [0.0; 3], kind: Kind::Box };

    fn at(p: &Pose, h: [f64; 3], kind: Kind) -> Obb {
        let m = p.rotation.matrix();
        let t = p.translation.vector;
        Obb { c: [t.x, t.y, t.z], u: core::array::from_fn(|i| [m[(0, i)], m[(1, i)], m[(2, i)]]), h, kind }
    }

    /// max over the shape of n·(x − c) for a unit n, grown by the margin: the shape's exact
    /// support where it has one, else its box's.
    fn half_width(&self, n: &[f64; 3]) -> f64 {
        let m = MARGIN_M as f64;
        match self.kind {
            Kind::Box => {
                self.h[0] * dot(&self.u[0], n).abs() + self.h[1] * dot(&self.u[1], n).abs() + self.h[2] * dot(&self.u[2], n).abs()
            }
            Kind::Cylinder { k, half, r } => {
                let a = dot(&self.u[k], n);
                half * a.abs() + r * (1.0 - a * a).max(0.0).sqrt() + m
            }
            Kind::Round { k, half, r } => half * dot(&self.u[k], n).abs() + r + m,
        }
    }

    /// The axis segment's end points (the centre twice for a box).
    fn segment(&self) -> ([f64; 3], [f64; 3]) {
        match self.kind {
            Kind::Box => (self.c, self.c),
            Kind::Cylinder { k, half, .. } | Kind::Round { k, half, .. } => {
                let e = self.u[k].map(|v| v * half);
                ([self.c[0] - e[0], self.c[1] - e[1], self.c[2] - e[2]], [self.c[0] + e[0], self.c[1] + e[1], self.c[2] + e[2]])
            }
        }
    }
}

/// The box of a parry shape placed at `p` in its body's frame: its local AABB (which contains
/// it) grown by the margin, as a pose and half extents, and the shape's kind.
fn shape_box(p: &Pose, s: &SharedShape) -> (Pose, [f64; 3], Kind) {
    let bb = s.compute_local_aabb();
    let (lo, hi) = (bb.mins, bb.maxs);
    let c = nalgebra::Translation3::new(
        0.5 * (lo.x as f64 + hi.x as f64),
        0.5 * (lo.y as f64 + hi.y as f64),
        0.5 * (lo.z as f64 + hi.z as f64),
    );
    let grow = |l: f32, h: f32| 0.5 * (h as f64 - l as f64) * (1.0 + 1e-6) + MARGIN_M as f64;
    // The f32 sizes grown as the box is: the support then contains the f32 shape.
    let up = |v: f32| v as f64 * (1.0 + 1e-6);
    let kind = if let Some(cy) = s.as_cylinder() {
        Kind::Cylinder { k: 1, half: up(cy.half_height), r: up(cy.radius) }
    } else if let Some(b) = s.as_ball() {
        Kind::Round { k: 0, half: 0.0, r: up(b.radius) }
    } else if let Some(cap) = s.as_capsule().filter(|c| {
        let (a, b) = (c.segment.a, c.segment.b);
        a.x == 0.0 && a.y == 0.0 && b.x == 0.0 && b.y == 0.0 && a.z == -b.z
    }) {
        Kind::Round { k: 2, half: up(cap.segment.b.z.abs()), r: up(cap.radius) }
    } else {
        Kind::Box
    };
    (p * Pose::from_parts(c, nalgebra::Rotation3::identity()), [grow(lo.x, hi.x), grow(lo.y, hi.y), grow(lo.z, hi.z)], kind)
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The closest points of segments p0p1 and q0q1 (Ericson, Real-Time Collision Detection §5.1.9).
fn closest_on_segments(p0: &[f64; 3], p1: &[f64; 3], q0: &[f64; 3], q1: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (d1, d2, r) = (sub(p1, p0), sub(q1, q0), sub(p0, q0));
    let (a, e, f) = (dot(&d1, &d1), dot(&d2, &d2), dot(&d2, &r));
    let (s, t) = if a <= 1e-12 && e <= 1e-12 {
        (0.0, 0.0)
    } else if a <= 1e-12 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = dot(&d1, &r);
        if e <= 1e-12 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = dot(&d1, &d2);
            let den = a * e - b * b;
            let mut s = if den > 1e-12 { ((b * f - c * e) / den).clamp(0.0, 1.0) } else { 0.0 };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    let at = |o: &[f64; 3], d: &[f64; 3], k: f64| [o[0] + k * d[0], o[1] + k * d[1], o[2] + k * d[2]];
    (at(p0, &d1, s), at(q0, &d2, t))
}

/// Whether a separating axis proves two shapes placed for parry3d (f32 poses) apart: the
/// certificate of [`apart`] on the shapes exactly as parry3d tests them.
pub(crate) fn proved_apart(pa: &PPose, sa: &SharedShape, pb: &PPose, sb: &SharedShape) -> bool {
    let obb = |p: &PPose, s: &SharedShape| {
        let (t, r) = (p.translation, p.rotation);
        let pose = Pose::from_parts(
            nalgebra::Translation3::new(t.x as f64, t.y as f64, t.z as f64),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w as f64, r.x as f64, r.y as f64, r.z as f64))
                .to_rotation_matrix(),
        );
        let (local, h, kind) = shape_box(&pose, s);
        Obb::at(&local, h, kind)
    };
    apart(&obb(pa, sa), &obb(pb, sb))
}

/// Whether two shapes are apart, by their boxes (the separating axis test) or, for round
/// shapes, by their exact supports along a few candidate axes: each axis that separates is a
/// proof, so "apart" is always true; "not apart" only sends the pair to parry3d.
fn apart(a: &Obb, b: &Obb) -> bool {
    if obb_apart(a, b) {
        return true;
    }
    if a.kind == Kind::Box && b.kind == Kind::Box {
        return false;
    }
    let d = sub(&b.c, &a.c);
    let separates = |l: [f64; 3]| {
        let n2 = dot(&l, &l);
        if n2 < 1e-12 {
            return false;
        }
        let n = l.map(|v| v / n2.sqrt());
        dot(&d, &n).abs() > a.half_width(&n) + b.half_width(&n)
    };
    let ((a0, a1), (b0, b1)) = (a.segment(), b.segment());
    let (pa, pb) = closest_on_segments(&a0, &a1, &b0, &b1);
    if separates(sub(&pb, &pa)) || separates(d) {
        return true;
    }
    let axis = |o: &Obb| match o.kind {
        Kind::Cylinder { k, .. } | Kind::Round { k, .. } => Some(o.u[k]),
        Kind::Box => None,
    };
    match (axis(a), axis(b)) {
        (Some(x), Some(y)) => separates(x) || separates(y) || separates(cross(&x, &y)),
        (Some(x), None) => separates(x) || b.u.iter().any(|y| separates(cross(&x, y))),
        (None, Some(y)) => separates(y) || a.u.iter().any(|x| separates(cross(x, &y))),
        (None, None) => false,
    }
}

/// Whether two oriented boxes are apart: the separating axis test over the 15 axes (face
/// normals of each, cross products of edge pairs; Gottschalk et al., OBBTree, 1996). The
/// small constant on |R| keeps near-parallel edge pairs from a false separation.
fn obb_apart(a: &Obb, b: &Obb) -> bool {
    let mut r = [[0.0; 3]; 3];
    let mut ar = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = dot(&a.u[i], &b.u[j]);
            ar[i][j] = r[i][j].abs() + 1e-9;
        }
    }
    let d = [b.c[0] - a.c[0], b.c[1] - a.c[1], b.c[2] - a.c[2]];
    let t = [dot(&d, &a.u[0]), dot(&d, &a.u[1]), dot(&d, &a.u[2])];
    let (ha, hb) = (&a.h, &b.h);
    for i in 0..3 {
        if t[i].abs() > ha[i] + hb[0] * ar[i][0] + hb[1] * ar[i][1] + hb[2] * ar[i][2] {
            return true;
        }
    }
    for j in 0..3 {
        let tj = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
        if tj.abs() > ha[0] * ar[0][j] + ha[1] * ar[1][j] + ha[2] * ar[2][j] + hb[j] {
            return true;
        }
    }
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            let ra = ha[i1] * ar[i2][j] + ha[i2] * ar[i1][j];
            let rb = hb[j1] * ar[i][j2] + hb[j2] * ar[i][j1];
            if (t[i2] * r[i1][j] - t[i1] * r[i2][j]).abs() > ra + rb {
                return true;
            }
        }
    }
    false
}

fn apply(m: &Mat34, p: [f64; 3]) -> [f32; 3] {
    let p = p.map(|v| v as f32);
    [
        m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
        m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
        m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11],
    ]
}

fn parts_of(o: &Body) -> ObstacleParts {
    let mut parts = Vec::new();
    for el in &o.elements {
        let inv = mat34(&el.origin.inverse());
        let at = mat34(&el.origin);
        let t = el.origin.translation.vector;
        let centre = [t.x as f32, t.y as f32, t.z as f32];
        let g = &el.geometry;
        if let Some(shape) = g.as_primitive() {
            let (part, r) = match *shape {
                Shape::Box { size } => {
                    let half = size.map(|v| (v / 2.0) as f32);
                    (Part::Box { inv, half }, (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt())
                }
                Shape::Sphere { radius } => (Part::Ball { c: centre, r: radius as f32 }, radius as f32),
                Shape::Cylinder { radius, length } => {
                    let (r, half) = (radius as f32, (length / 2.0) as f32);
                    (Part::Cylinder { inv, r, half }, (r * r + half * half).sqrt())
                }
                Shape::Capsule { radius, length } => {
                    let (r, half) = (radius as f32, (length / 2.0) as f32);
                    (Part::Capsule { inv, r, half }, r + half)
                }
                Shape::Mesh { .. } => unreachable!("Geometry::primitive rejects meshes"),
            };
            // Grown by the margin: an f32 bound must not cut off the part.
            parts.push((part, [centre[0], centre[1], centre[2], r * (1.0 + 1e-5) + MARGIN_M]));
        } else if let Some(mesh) = g.as_mesh() {
            for piece in &mesh.pieces {
                // n·x ≤ d in the element frame; x = R·y + t in the base frame: (R n)·y ≤ d + (R n)·t.
                let planes = piece
                    .planes
                    .iter()
                    .map(|(n, d)| {
                        let nb = el.origin.rotation * n;
                        let db = d + nb.dot(&el.origin.translation.vector);
                        [nb.x as f32, nb.y as f32, nb.z as f32, db as f32]
                    })
                    .collect();
                let pts: Vec<[f32; 3]> = mesh.piece_points(piece).map(|p| apply(&at, [p.x, p.y, p.z])).collect::<Vec<_>>();
                let n = pts.len().max(1) as f32;
                let c = pts.iter().fold([0.0f32; 3], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]);
                let r = pts
                    .iter()
                    .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
                    .fold(0.0f32, f32::max);
                parts.push((Part::Convex { planes }, [c[0], c[1], c[2], r * (1.0 + 1e-5) + MARGIN_M]));
            }
        }
    }
    let b = o.bound;
    let bound = [b[0] as f32, b[1] as f32, b[2] as f32, (b[3] as f32) * (1.0 + 1e-5) + MARGIN_M];
    ObstacleParts { parts, bound }
}

/// Whether two spheres [x, y, z, r] meet.
#[inline]
fn spheres_meet(a: &[f32; 4], b: &[f32; 4]) -> bool {
    let (dx, dy, dz, s) = (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] + b[3]);
    dx * dx + dy * dy + dz * dz < s * s
}

/// p = m·c for a chunk of centres.
#[inline(always)]
fn to_frame(m: &Mat34, x: &[f32; LANES], y: &[f32; LANES], z: &[f32; LANES]) -> [[f32; LANES]; 3] {
    let mut out = [[0.0; LANES]; 3];
    for k in 0..LANES {
        out[0][k] = m[0] * x[k] + m[1] * y[k] + m[2] * z[k] + m[3];
        out[1][k] = m[4] * x[k] + m[5] * y[k] + m[6] * z[k] + m[7];
        out[2][k] = m[8] * x[k] + m[9] * y[k] + m[10] * z[k] + m[11];
    }
    out
}

/// Whether some sphere of a chunk meets the part (module docs: the tests).
#[inline]
fn chunk_meets(part: &Part, x: &[f32; LANES], y: &[f32; LANES], z: &[f32; LANES], r: &[f32; LANES]) -> bool {
    let mut hit = 0u32;
    match part {
        Part::Box { inv, half } => {
            let [px, py, pz] = to_frame(inv, x, y, z);
            for k in 0..LANES {
                let qx = (px[k].abs() - half[0]).max(0.0);
                let qy = (py[k].abs() - half[1]).max(0.0);
                let qz = (pz[k].abs() - half[2]).max(0.0);
                hit |= ((qx * qx + qy * qy + qz * qz < r[k] * r[k]) & (r[k] > 0.0)) as u32;
            }
        }
        Part::Ball { c, r: rb } => {
            for k in 0..LANES {
                let (dx, dy, dz, s) = (x[k] - c[0], y[k] - c[1], z[k] - c[2], r[k] + rb);
                hit |= ((dx * dx + dy * dy + dz * dz < s * s) & (r[k] > 0.0)) as u32;
            }
        }
        Part::Cylinder { inv, r: rc, half } => {
            let [px, py, pz] = to_frame(inv, x, y, z);
            for k in 0..LANES {
                let dr = ((px[k] * px[k] + py[k] * py[k]).sqrt() - rc).max(0.0);
                let dz = (pz[k].abs() - half).max(0.0);
                hit |= ((dr * dr + dz * dz < r[k] * r[k]) & (r[k] > 0.0)) as u32;
            }
        }
        Part::Capsule { inv, r: rc, half } => {
            let [px, py, pz] = to_frame(inv, x, y, z);
            for k in 0..LANES {
                let dz = (pz[k].abs() - half).max(0.0);
                let s = r[k] + rc;
                hit |= ((px[k] * px[k] + py[k] * py[k] + dz * dz < s * s) & (r[k] > 0.0)) as u32;
            }
        }
        Part::Convex { planes } => {
            let mut sep = [f32::NEG_INFINITY; LANES];
            for p in planes {
                for k in 0..LANES {
                    sep[k] = sep[k].max(p[0] * x[k] + p[1] * y[k] + p[2] * z[k] - p[3]);
                }
            }
            for k in 0..LANES {
                hit |= ((sep[k] <= r[k]) & (r[k] > 0.0)) as u32;
            }
        }
    }
    hit != 0
}

#[inline(always)]
fn lanes(v: &[f32]) -> &[f32; LANES] {
    v.try_into().expect("runs are padded to whole chunks")
}

impl<'s> SphereChecker<'s> {
    /// A checker for `scene` that answers as [`ExactChecker`](super::ExactChecker) does, at
    /// every configuration (module docs).
    pub fn new(scene: &'s Scene) -> SphereChecker<'s> {
        SphereChecker::build(scene, false)
    }

    /// A checker for `scene` whose narrow phase skips parry3d for shape pairs a separating
    /// axis proves apart (module docs: Certificates): the exact checker's answer, faster.
    pub fn with_certificates(scene: &'s Scene) -> SphereChecker<'s> {
        SphereChecker::build(scene, true)
    }

    fn build(scene: &'s Scene, certify: bool) -> SphereChecker<'s> {
        let (mut lx, mut ly, mut lz, mut r) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut runs = Vec::with_capacity(scene.robot.len());
        for b in &scene.robot {
            let start = lx.len();
            for s in &b.spheres {
                lx.push(s[0] as f32);
                ly.push(s[1] as f32);
                lz.push(s[2] as f32);
                r.push(s[3] as f32 * (1.0 + 1e-5) + MARGIN_M);
            }
            let real_end = lx.len();
            while (lx.len() - start) % LANES != 0 || lx.len() == start {
                lx.push(0.0);
                ly.push(0.0);
                lz.push(0.0);
                r.push(PAD_R);
            }
            let bd = b.bound;
            let bound = [bd[0] as f32, bd[1] as f32, bd[2] as f32, bd[3] as f32 * (1.0 + 1e-5) + MARGIN_M];
            runs.push(Run { start, real_end, end: lx.len(), link: b.link, bound });
        }
        let n = lx.len();
        let nl = scene.chain.links().len();
        SphereChecker {
            scene,
            links: vec![Pose::identity(); nl],
            mats: vec![[0.0; 12]; nl],
            runs,
            lx,
            ly,
            lz,
            r,
            wx: vec![0.0; n],
            wy: vec![0.0; n],
            wz: vec![0.0; n],
            bounds: vec![[0.0; 4]; scene.robot.len()],
            obstacles: scene.obstacles.iter().map(parts_of).collect(),
            centres: vec![nalgebra::Point3::origin(); scene.robot.len()],
            placed_at: vec![u64::MAX; scene.robot.len()],
            obstacle_poses: scene.obstacles.iter().map(|b| b.shapes.iter().map(|(p, _)| to_parry(p)).collect()).collect(),
            obstacle_centres: scene.obstacles.iter().map(|b| bound_centre(&Pose::identity(), b)).collect(),
            local_boxes: scene.robot.iter().map(|b| b.shapes.iter().map(|(p, s)| shape_box(p, s)).collect()).collect(),
            boxes: scene.robot.iter().map(|b| vec![Obb::ZERO; b.shapes.len()]).collect(),
            obstacle_boxes: scene
                .obstacles
                .iter()
                .map(|b| {
                    b.shapes
                        .iter()
                        .map(|(p, s)| {
                            let (p, h, k) = shape_box(p, s);
                            Obb::at(&p, h, k)
                        })
                        .collect()
                })
                .collect(),
            stats: SphereStats::default(),
            certify,
        }
    }

    /// The broad and narrow phase counts so far.
    pub fn stats(&self) -> SphereStats {
        self.stats
    }

    /// Poses every robot sphere at `q`: one FK pass, one 3×4 transform per body.
    fn pose(&mut self, q: &[f64]) {
        // A configuration of the wrong length is a caller's bug: the scene checked the request.
        self.scene.chain.link_poses(q, &mut self.links).expect("configuration of the chain's length");
        for (m, l) in self.mats.iter_mut().zip(&self.links) {
            *m = mat34(l);
        }
        for (run, bound) in self.runs.iter().zip(self.bounds.iter_mut()) {
            let m = &self.mats[run.link];
            let (s, e) = (run.start, run.end);
            let (lx, ly, lz) = (&self.lx[s..e], &self.ly[s..e], &self.lz[s..e]);
            let (wx, wy, wz) = (&mut self.wx[s..e], &mut self.wy[s..e], &mut self.wz[s..e]);
            // Whole chunks of fixed length: no bounds checks, so the loop vectorises.
            for c in 0..lx.len() / LANES {
                let k = c * LANES..(c + 1) * LANES;
                let [x, y, z] = to_frame(m, lanes(&lx[k.clone()]), lanes(&ly[k.clone()]), lanes(&lz[k.clone()]));
                wx[k.clone()].copy_from_slice(&x);
                wy[k.clone()].copy_from_slice(&y);
                wz[k].copy_from_slice(&z);
            }
            let c = apply(m, [run.bound[0] as f64, run.bound[1] as f64, run.bound[2] as f64]);
            *bound = [c[0], c[1], c[2], run.bound[3]];
        }
    }

    /// Whether some sphere of robot body `a` meets obstacle `o`.
    fn spheres_meet_obstacle(&self, a: usize, o: usize) -> bool {
        let (run, obs) = (&self.runs[a], &self.obstacles[o]);
        if !spheres_meet(&self.bounds[a], &obs.bound) {
            return false;
        }
        obs.parts.iter().any(|(part, pb)| {
            spheres_meet(&self.bounds[a], pb)
                && (run.start..run.end).step_by(LANES).any(|i| {
                    let j = i + LANES;
                    chunk_meets(part, lanes(&self.wx[i..j]), lanes(&self.wy[i..j]), lanes(&self.wz[i..j]), lanes(&self.r[i..j]))
                })
        })
    }

    /// Whether some sphere of robot body `a` meets one of robot body `b`.
    fn spheres_meet_robot(&self, a: usize, b: usize) -> bool {
        if !spheres_meet(&self.bounds[a], &self.bounds[b]) {
            return false;
        }
        let (ra, rb) = (&self.runs[a], &self.runs[b]);
        let (bx, by, bz, br) =
            (&self.wx[rb.start..rb.end], &self.wy[rb.start..rb.end], &self.wz[rb.start..rb.end], &self.r[rb.start..rb.end]);
        (ra.start..ra.real_end).any(|i| {
            let (x, y, z, r) = (self.wx[i], self.wy[i], self.wz[i], self.r[i]);
            (0..bx.len()).step_by(LANES).any(|c| {
                let (bx, by, bz, br) =
                    (lanes(&bx[c..c + LANES]), lanes(&by[c..c + LANES]), lanes(&bz[c..c + LANES]), lanes(&br[c..c + LANES]));
                let mut hit = 0u32;
                for k in 0..LANES {
                    let (dx, dy, dz, s) = (x - bx[k], y - by[k], z - bz[k], r + br[k]);
                    hit |= ((dx * dx + dy * dy + dz * dz < s * s) & (s > 0.0)) as u32;
                }
                hit != 0
            })
        })
    }

    /// Places robot body `k`'s shapes for the exact test (once per check).
    fn place(&mut self, k: usize) {
        if self.placed_at[k] == self.stats.checks {
            return;
        }
        let b = &self.scene.robot[k];
        let t = &self.links[b.link];
        if self.certify {
            for (slot, (p, h, kind)) in self.boxes[k].iter_mut().zip(&self.local_boxes[k]) {
                *slot = Obb::at(&(t * p), *h, *kind);
            }
        }
        self.centres[k] = bound_centre(t, b);
        self.placed_at[k] = self.stats.checks;
    }

    fn exact_obstacle(&mut self, a: usize, o: usize) -> bool {
        self.place(a);
        let s = self.scene;
        let ra = Side {
            body: &s.robot[a],
            centre: self.centres[a],
            frame: &self.links[s.robot[a].link],
            fixed: None,
            boxes: &self.boxes[a],
        };
        let ob = Side {
            body: &s.obstacles[o],
            centre: self.obstacle_centres[o],
            frame: &self.links[0],
            fixed: Some(&self.obstacle_poses[o]),
            boxes: &self.obstacle_boxes[o],
        };
        narrow(&mut self.stats, self.certify, &ra, &ob)
    }

    fn exact_robot(&mut self, a: usize, b: usize) -> bool {
        self.place(a);
        self.place(b);
        let s = self.scene;
        let side = |k: usize| Side {
            body: &s.robot[k],
            centre: self.centres[k],
            frame: &self.links[s.robot[k].link],
            fixed: None,
            boxes: &self.boxes[k],
        };
        narrow(&mut self.stats, self.certify, &side(a), &side(b))
    }
}

/// One body of a pair for the narrow phase.
struct Side<'a> {
    body: &'a Body,
    /// Its bound's world centre.
    centre: nalgebra::Point3<f64>,
    /// Its frame at this configuration (robot bodies).
    frame: &'a Pose,
    /// Its shapes' parry poses if fixed (obstacles); robot shapes are placed when parry3d
    /// needs them, as the exact checker places them (`to_parry(frame · shape pose)`).
    fixed: Option<&'a [PPose]>,
    /// Its shapes' boxes (placed when certifying).
    boxes: &'a [Obb],
}

impl Side<'_> {
    fn parry_pose(&self, i: usize) -> PPose {
        self.fixed.map_or_else(|| to_parry(&(self.frame * self.body.shapes[i].0)), |f| f[i])
    }
}

/// The narrow phase of a pair whose spheres meet: the exact test of exact.rs (bounds, then
/// parry3d shape pair by shape pair); when certifying, shape pairs a separating axis proves
/// apart skip parry3d.
fn narrow(stats: &mut SphereStats, certify: bool, a: &Side<'_>, b: &Side<'_>) -> bool {
    stats.exact_pairs += 1;
    if bounds_apart((a.body, a.centre), (b.body, b.centre)) {
        return false;
    }
    for (i, (_, sa)) in a.body.shapes.iter().enumerate() {
        for (j, (_, sb)) in b.body.shapes.iter().enumerate() {
            if certify && apart(&a.boxes[i], &b.boxes[j]) {
                continue;
            }
            stats.parry_tests += 1;
            if shapes_touch(&a.parry_pose(i), sa, &b.parry_pose(j), sb) {
                stats.exact_hits += 1;
                return true;
            }
        }
    }
    false
}

impl CollisionCheck for SphereChecker<'_> {
    fn collides(&mut self, q: &[f64]) -> bool {
        self.stats.checks += 1;
        self.pose(q);
        let s = self.scene;
        for &(a, o) in &s.env_pairs {
            if self.spheres_meet_obstacle(a, o) && self.exact_obstacle(a, o) {
                return true;
            }
        }
        for &(a, b) in &s.self_pairs {
            if self.spheres_meet_robot(a, b) && self.exact_robot(a, b) {
                return true;
            }
        }
        false
    }

    fn checks(&self) -> u64 {
        self.stats.checks
    }
}
