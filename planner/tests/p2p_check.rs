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

use shared::math::Pose;

use planner::collision::to_parry;
use planner::p2p::check::SphereChecker;
use planner::p2p::{CollisionCheck, ExactChecker, Request, Scene, SceneCache};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use test_support::{CountingAlloc, allocations};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A request for `urdf` (base → tip) with an L-shaped tool of two boxes on the tip and a
/// scene of two boxes, a sphere, a cylinder, the crate mesh (drawn in mm) and the pillar mesh.
fn request(urdf: &str, base: &str, tip: &str, dof: usize) -> Request {
    let zeros = vec![0.0; dof];
    // This UR5's base and upper-arm cylinders overlap in every configuration (as in MoveIt's
    // SRDF for the UR5, the pair is not checked: robots/ur5.srdf, which disables only it).
    // The iiwa7 has no such pair; its SRDF disables nothing.
    let srdf = if urdf.contains("ur5") { "robots/ur5.srdf" } else { "robots/iiwa7.srdf" };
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

#[test]
fn the_certified_checker_answers_as_the_exact_one() {
    for (name, s) in [
        ("ur5", scene("robots/ur5.urdf", "base_link", "tool0", 6)),
        ("iiwa7", scene("robots/iiwa7.urdf", "iiwa_link_0", "iiwa_link_ee", 7)),
    ] {
        let (mut exact, mut strict, mut cert) =
            (ExactChecker::new(&s), SphereChecker::new(&s), SphereChecker::with_certificates(&s));
        let mut colliding = 0;
        for q in configurations(&s, 50_000, 13) {
            let (e, f) = (exact.collides(&q), cert.collides(&q));
            strict.collides(&q);
            assert_eq!(e, f, "{name}: exact {e}, certified {f} at {q:?}");
            colliding += usize::from(e);
        }
        let (st, sc) = (strict.stats(), cert.stats());
        eprintln!(
            "{name}: {colliding} of 50 000 colliding; parry3d calls {} → {} with certificates",
            st.parry_tests, sc.parry_tests
        );
        assert!(colliding > 5_000 && colliding < 45_000, "{name}: {colliding} colliding: the scene tests both answers");
        assert!(2 * sc.parry_tests < st.parry_tests, "{name}: certificates saved fewer than half the parry3d calls");
    }
}

/// The case behind the checkers' definition of touching (exact.rs `shapes_touch`): at this
/// UR5 configuration parry3d's intersection test calls the wrist_3 cylinder and a box
/// touching; sampling the cylinder (surface and interior) finds every point outside the box,
/// ≥ 3 mm from it, and parry3d's contact query agrees. Both checkers: free.
#[test]
fn parrys_cylinder_false_positive_is_not_a_touch() {
    let mut req = request("robots/ur5.urdf", "base_link", "tool0", 6);
    req.attached.clear();
    req.scene = vec![
        serde_json::from_str(r#"{"name": "post", "shape": {"box": [0.4, 0.1, 0.35]}, "pose": {"xyz": [-0.62, -0.08, 0.175]}}"#)
            .unwrap(),
    ];
    let s = SceneCache::default().scene(&req, repo()).unwrap();
    let q = [
        -0.2971494926990146,
        -1.8133003426223584,
        1.9963726086464055,
        -1.7640901867551102,
        -1.5230623399664989,
        0.15967410501360962,
    ];
    let mut links = vec![Pose::identity(); s.chain.links().len()];
    s.chain.link_poses(&q, &mut links).unwrap();
    let wrist = s.robot.iter().find(|b| b.name == "wrist_3_link").unwrap();
    let (p, sh) = &wrist.shapes[0];
    let (pa, pb) = (to_parry(&(links[wrist.link] * p)), to_parry(&s.obstacles[0].shapes[0].0));
    let post = &s.obstacles[0].shapes[0].1;
    assert!(
        parry3d::query::intersection_test(&pa, sh.0.as_ref(), &pb, post.0.as_ref()).unwrap().intersecting,
        "parry3d's intersection test no longer errs here: this case and shapes_touch's confirmation can go"
    );
    let cyl = sh.as_cylinder().expect("the UR5 wrist is a cylinder");
    let mut min_gap = f32::INFINITY;
    for a in 0..360 {
        for h in 0..=40 {
            for k in 0..=4 {
                let (th, r) = ((a as f32).to_radians(), cyl.radius * k as f32 / 4.0);
                let y = -cyl.half_height + 2.0 * cyl.half_height * h as f32 / 40.0;
                let x = pa * parry3d::math::Vec3::new(r * th.cos(), y, r * th.sin());
                let proj = post.0.project_point(&pb, x, true);
                assert!(!proj.is_inside);
                min_gap = min_gap.min((proj.point - x).length());
            }
        }
    }
    assert!(min_gap > 3e-3, "sampled gap {min_gap} m");
    let c = parry3d::query::contact(&pa, sh.0.as_ref(), &pb, post.0.as_ref(), 0.01).unwrap().unwrap();
    assert!(c.dist > 3e-3, "parry3d's contact query: {} m", c.dist);
    assert!(!ExactChecker::new(&s).collides(&q) && !SphereChecker::new(&s).collides(&q));
}
