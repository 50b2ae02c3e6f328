//! The sphere checker (`planner::p2p::check::SphereChecker`) against the exact checker, its
//! reference: on a UR5 and an iiwa7, each carrying an L-shaped tool, among boxes, a sphere, a
//! cylinder and two convex meshes, both give the same answer at every one of 20 000 seeded
//! random configurations within the joint limits (a good share colliding, a good share free,
//! and a good share of the sphere overlaps cleared by the exact narrow phase: the cases a
//! sphere-only checker gets wrong). A planted fault — spheres that no longer contain the
//! tool — breaks the agreement; checking allocates nothing. The certified checker differs
//! from the exact one only where parry3d calls a shape pair touching that a brute-force
//! search over 20 000 directions proves apart.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use parry3d::math::{Pose as PPose, Rot3, Vec3};
use parry3d::shape::{SharedShape, SupportMap};
use shared::math::Pose;

use planner::p2p::check::SphereChecker;
use planner::p2p::scene::Body;
use planner::p2p::{CollisionCheck, ExactChecker, Request, Scene, SceneCache};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use test_support::{CountingAlloc, allocations};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// A pose as parry's (f32), as the checkers make it.
fn to_parry(p: &Pose) -> PPose {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
    let t = p.translation.vector;
    PPose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A request for `urdf` (base → tip) with an L-shaped tool of two boxes on the tip and a
/// scene of two boxes, a sphere, a cylinder, the crate mesh (drawn in mm) and the pillar mesh.
fn request(urdf: &str, base: &str, tip: &str, dof: usize) -> Request {
    let zeros = vec![0.0; dof];
    // This UR5's base and upper-arm cylinders overlap in every configuration (as in MoveIt's
    // SRDF for the UR5, the pair is not checked).
    let srdf = std::env::temp_dir().join(format!("p2p_check_{}.srdf", std::process::id()));
    std::fs::write(
        &srdf,
        r#"<robot name="ur5"><disable_collisions link1="base_link" link2="upper_arm_link" reason="Never"/></robot>"#,
    )
    .unwrap();
    let srdf = srdf.display();
    let json = format!(
        r#"{{
        "robot": {{"urdf": "{urdf}", "base": "{base}", "tip": "{tip}", "srdf": "{srdf}"}},
        "attached": [
            {{"link": "{tip}", "name": "tool_shaft", "shape": {{"box": [0.03, 0.03, 0.16]}},
              "pose": {{"xyz": [0, 0, 0.08]}}}},
            {{"link": "{tip}", "name": "tool_foot", "shape": {{"box": [0.12, 0.03, 0.03]}},
              "pose": {{"xyz": [0.045, 0, 0.175]}}}}
        ],
        "scene": [
            {{"name": "table", "shape": {{"box": [1.6, 1.6, 0.04]}}, "pose": {{"xyz": [0, 0, -0.17]}}}},
            {{"name": "block", "shape": {{"box": [0.2, 0.3, 0.4]}},
              "pose": {{"xyz": [0.45, 0.25, 0.2], "quat_xyzw": [0, 0, 0.3826834, 0.9238795]}}}},
            {{"name": "ball", "shape": {{"sphere": 0.12}}, "pose": {{"xyz": [-0.35, 0.35, 0.45]}}}},
            {{"name": "post", "shape": {{"cylinder": {{"radius": 0.06, "length": 0.8}}}},
              "pose": {{"xyz": [0.05, -0.5, 0.4], "quat_xyzw": [0.2588190, 0, 0, 0.9659258]}}}},
            {{"name": "crate", "shape": {{"mesh": {{"path": "configs/meshes/crate.stl", "scale": [0.001, 0.001, 0.001]}}}},
              "pose": {{"xyz": [-0.45, -0.35, 0.15], "quat_xyzw": [0, 0, 0.2588190, 0.9659258]}}}},
            {{"name": "pillar", "shape": {{"mesh": {{"path": "configs/meshes/pillar.obj"}}}},
              "pose": {{"xyz": [0.35, -0.3, 0.75], "quat_xyzw": [0.3826834, 0, 0, 0.9238795]}}}}
        ],
        "start": {zeros:?}, "goal": {zeros:?}
    }}"#
    );
    Request::from_json(&json).unwrap_or_else(|e| panic!("{e}"))
}

fn scene(urdf: &str, base: &str, tip: &str, dof: usize) -> std::sync::Arc<Scene> {
    SceneCache::default().scene(&request(urdf, base, tip, dof), repo()).unwrap_or_else(|e| panic!("{e}"))
}

/// Seeded uniform configurations within the joint limits.
fn configurations(s: &Scene, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n).map(|_| s.limits.iter().map(|l| rng.random_range(l.lower..=l.upper)).collect()).collect()
}

fn agree(name: &str, s: &Scene) {
    let qs = configurations(s, 20_000, 7);
    let (mut exact, mut fast) = (ExactChecker::new(s), SphereChecker::new(s));
    let mut colliding = 0;
    for q in &qs {
        let (e, f) = (exact.collides(q), fast.collides(q));
        assert_eq!(e, f, "{name}: exact {e}, spheres {f} at q = {q:?}");
        colliding += e as usize;
    }
    let st = fast.stats();
    let n = qs.len();
    eprintln!("{name}: {colliding} of {n} colliding; {} pairs to the exact test, {} touching", st.exact_pairs, st.exact_hits);
    assert_eq!((fast.checks(), exact.checks()), (n as u64, n as u64));
    assert!(colliding > n / 5 && colliding < 4 * n / 5, "{name}: {colliding} of {n} colliding: the scene tests too little");
    // Sphere overlaps the exact test cleared: where spheres alone would be wrong.
    let cleared = st.exact_pairs - st.exact_hits;
    assert!(cleared > (n / 20) as u64, "{name}: only {cleared} sphere overlaps were free: near contacts untested");
}

#[test]
fn ur5_sphere_checker_agrees_with_exact() {
    agree("ur5", &scene("robots/ur5.urdf", "base_link", "tool0", 6));
}

#[test]
fn iiwa7_sphere_checker_agrees_with_exact() {
    agree("iiwa7", &scene("robots/iiwa7.urdf", "iiwa_link_0", "iiwa_link_ee", 7));
}

#[test]
fn spheres_that_do_not_contain_the_tool_are_caught() {
    let s = scene("robots/ur5.urdf", "base_link", "tool0", 6);
    // The planted fault: the tool's spheres at 60 % of their radii no longer contain it.
    let mut wrong = (*s).clone();
    let mut shrunk = 0;
    for b in wrong.robot.iter_mut().filter(|b| b.name.starts_with("tool_")) {
        for sp in &mut b.spheres {
            sp[3] *= 0.6;
            shrunk += 1;
        }
    }
    assert!(shrunk > 0, "no tool body in {:?}", s.robot.iter().map(|b| &b.name).collect::<Vec<_>>());
    let (mut exact, mut fast) = (ExactChecker::new(&s), SphereChecker::new(&wrong));
    let (mut missed, mut invented) = (0, 0);
    for q in &configurations(&s, 20_000, 7) {
        match (exact.collides(q), fast.collides(q)) {
            (true, false) => missed += 1,
            (false, true) => invented += 1,
            _ => {}
        }
    }
    eprintln!("shrunk tool spheres: {missed} collisions missed of 20 000 configurations");
    // Too small spheres can only miss collisions (the exact narrow phase never invents one).
    assert!(missed > 0 && invented == 0, "missed {missed}, invented {invented}");
}

#[test]
fn checking_allocates_nothing() {
    let s = scene("robots/iiwa7.urdf", "iiwa_link_0", "iiwa_link_ee", 7);
    let qs = configurations(&s, 2_000, 11);
    let mut fast = SphereChecker::new(&s);
    let mut colliding = 0;
    let n = allocations(|| {
        for q in &qs {
            colliding += fast.collides(q) as usize;
        }
    });
    assert_eq!(n, 0, "{n} allocations in {} checks", qs.len());
    assert!(colliding > 0 && colliding < qs.len() && fast.stats().exact_pairs > 0, "both phases ran");
}

/// Direction n (unit) in which the support of `a` stays below the support of `b`:
/// max_{x∈A} n·x − min_{y∈B} n·y (negative: n separates them by that much).
fn overlap_along(a: &(Pose, &dyn SupportMap), b: &(Pose, &dyn SupportMap), n: &Vector3<f64>) -> f64 {
    let support = |(p, s): &(Pose, &dyn SupportMap), n: Vector3<f64>| {
        let l = p.rotation.inverse() * n;
        let v = s.local_support_point(Vec3::new(l.x as f32, l.y as f32, l.z as f32));
        n.dot(&(p * Point3::new(v.x as f64, v.y as f64, v.z as f64)).coords)
    };
    support(a, *n) + support(b, -*n)
}

/// The best separation of two placed convex shapes a brute-force search finds: 20 000 directions
/// on a Fibonacci sphere, then a shrinking random walk from the best (m; positive: apart).
fn separation(a: &(Pose, &dyn SupportMap), b: &(Pose, &dyn SupportMap), rng: &mut Xoshiro256PlusPlus) -> f64 {
    let golden = core::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut best = (f64::INFINITY, Vector3::x());
    for k in 0..20_000 {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / 20_000.0;
        let (r, t) = ((1.0 - z * z).sqrt(), golden * k as f64);
        let n = Vector3::new(r * t.cos(), r * t.sin(), z);
        let o = overlap_along(a, b, &n);
        if o < best.0 {
            best = (o, n);
        }
    }
    let mut step = 0.05;
    while step > 1e-7 {
        let mut improved = false;
        for _ in 0..40 {
            let d: Vector3<f64> =
                Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let n = (best.1 + step * d).normalize();
            let o = overlap_along(a, b, &n);
            if o < best.0 {
                best = (o, n);
                improved = true;
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    -best.0
}

/// A body's shapes placed with its frame at `t`: f64 pose and support map (for the search),
/// parry pose and shape (for parry3d).
fn placed(b: &Body, t: Pose) -> Vec<(Pose, &dyn SupportMap, PPose, &SharedShape)> {
    b.shapes.iter().map(|(p, sh)| (t * p, sh.as_support_map().expect("convex"), to_parry(&(t * p)), sh)).collect()
}

#[test]
fn certificates_overrule_the_exact_checker_only_where_parry_is_wrong() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for (name, s) in [
        ("ur5", scene("robots/ur5.urdf", "base_link", "tool0", 6)),
        ("iiwa7", scene("robots/iiwa7.urdf", "iiwa_link_0", "iiwa_link_ee", 7)),
    ] {
        let (mut exact, mut strict, mut cert) =
            (ExactChecker::new(&s), SphereChecker::new(&s), SphereChecker::with_certificates(&s));
        let mut links = vec![Pose::identity(); s.chain.links().len()];
        let mut overruled = 0;
        for q in configurations(&s, 50_000, 13) {
            let (e, f) = (exact.collides(&q), cert.collides(&q));
            strict.collides(&q);
            if e == f {
                continue;
            }
            // Certificates only ever drop parry3d calls: they cannot invent a collision.
            assert!(e && !f, "{name}: exact {e}, certified {f} at {q:?}");
            // Every shape pair parry3d calls touching must be apart by the brute-force search.
            overruled += 1;
            s.chain.link_poses(&q, &mut links).unwrap();
            let robot = |a: usize| placed(&s.robot[a], links[s.robot[a].link]);
            let pairs = s.env_pairs.iter().map(|&(a, o)| (robot(a), placed(&s.obstacles[o], Pose::identity())));
            let pairs = pairs.chain(s.self_pairs.iter().map(|&(a, b)| (robot(a), robot(b))));
            for (ba, bb) in pairs {
                for (pa, sa, fa, ra) in &ba {
                    for (pb, sb, fb, rb) in &bb {
                        if parry3d::query::intersection_test(fa, ra.0.as_ref(), fb, rb.0.as_ref()).unwrap().intersecting {
                            let gap = separation(&(*pa, *sa), &(*pb, *sb), &mut rng);
                            assert!(gap > 1e-5, "{name}: parry says touching, search finds gap {gap} at {q:?}");
                            eprintln!("{name}: parry3d touching, apart by {:.2} mm", gap * 1e3);
                        }
                    }
                }
            }
        }
        let (st, sc) = (strict.stats(), cert.stats());
        eprintln!(
            "{name}: certificates overruled parry3d in {overruled} of 50 000 configurations; parry3d calls {} → {}",
            st.parry_tests, sc.parry_tests
        );
        assert!(overruled < 50, "{name}: {overruled} disagreements: more than parry's rare misses");
        assert!(sc.parry_tests < st.parry_tests, "{name}: certificates saved no parry3d call");
    }
}
