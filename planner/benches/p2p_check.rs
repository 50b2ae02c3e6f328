//! Configurations checked per second by the point-to-point checkers (planner::p2p::check):
//! the exact checker (parry3d on every pair whose bounds meet) against the sphere checker
//! (sphere broad phase, the exact test only for pairs whose spheres meet), on a UR5 with an
//! L-shaped tool (two boxes) in two scenes:
//! - `open`: a table, three boxes, a ball and the crate mesh; 512 seeded configurations
//!   around an upright posture (±0.9 rad per joint): mostly free;
//! - `cluttered`: a hollow box part (five 1 cm walls) around the tool at a working posture;
//!   512 configurations within ±0.06 rad of it: near contacts everywhere.
//!
//! `spheres` is `SphereChecker::new` (answers as the exact checker), `spheres_certified`
//! `SphereChecker::with_certificates` (separating axes skip parry3d). `fk` is the
//! forward-kinematics pass alone (`Chain::link_poses`), the floor of any checker
//! that poses the robot once per configuration. Each iteration checks all 512 configurations
//! (criterion's throughput is configurations per second).
//! Run: `cargo bench -p planner --bench p2p_check -- --warm-up-time 1 --measurement-time 4`.
#![allow(missing_docs)]

use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use planner::p2p::check::SphereChecker;
use planner::p2p::{CollisionCheck, ExactChecker, Request, Scene, SceneCache};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::{Value, json};
use shared::math::{Pose, pose_from_xyz_rpy};

const N: usize = 512;
const UPRIGHT: [f64; 6] = [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0];
const WORKING: [f64; 6] = [0.3, -1.2, 1.5, -1.9, -FRAC_PI_2, 0.2];

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn pose_json(p: &Pose) -> Value {
    let s = planner::p2p::request::PoseSpec::of(p);
    json!({"xyz": s.xyz, "quat_xyzw": s.quat_xyzw})
}

fn boxed(name: &str, size: [f64; 3], p: &Pose) -> Value {
    json!({"name": name, "shape": {"box": size}, "pose": pose_json(p)})
}

fn request(scene: Vec<Value>) -> Request {
    // This UR5's base and upper-arm cylinders overlap in every configuration (as in MoveIt's
    // SRDF for the UR5, the pair is not checked).
    let srdf = std::env::temp_dir().join(format!("p2p_check_bench_{}.srdf", std::process::id()));
    std::fs::write(
        &srdf,
        r#"<robot name="ur5"><disable_collisions link1="base_link" link2="upper_arm_link" reason="Never"/></robot>"#,
    )
    .unwrap();
    let r = json!({
        "robot": {"urdf": "robots/ur5.urdf", "base": "base_link", "tip": "tool0", "srdf": srdf.display().to_string()},
        "attached": [
            {"link": "tool0", "name": "tool_shaft", "shape": {"box": [0.03, 0.03, 0.16]}, "pose": {"xyz": [0, 0, 0.08]}},
            {"link": "tool0", "name": "tool_foot", "shape": {"box": [0.12, 0.03, 0.03]}, "pose": {"xyz": [0.045, 0, 0.175]}}
        ],
        "scene": scene,
        "start": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "goal": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    });
    Request::from_json(&r.to_string()).unwrap_or_else(|e| panic!("{e}"))
}

fn open_scene() -> Request {
    let at = |x: f64, y: f64, z: f64, yaw: f64| pose_from_xyz_rpy([x, y, z], [0.0, 0.0, yaw]);
    request(vec![
        boxed("table", [1.6, 1.6, 0.04], &at(0.0, 0.0, -0.03, 0.0)),
        boxed("box_a", [0.2, 0.3, 0.3], &at(0.55, 0.3, 0.15, 0.4)),
        boxed("box_b", [0.25, 0.25, 0.2], &at(-0.5, 0.35, 0.1, -0.3)),
        boxed("box_c", [0.15, 0.15, 0.5], &at(0.1, -0.6, 0.25, 0.0)),
        json!({"name": "ball", "shape": {"sphere": 0.1}, "pose": pose_json(&at(-0.45, -0.4, 0.6, 0.0))}),
        json!({"name": "crate", "shape": {"mesh": {"path": "configs/meshes/crate.stl", "scale": [0.001, 0.001, 0.001]}},
               "pose": pose_json(&at(0.5, -0.35, 0.15, 0.5))}),
    ])
}

/// Five walls (1 cm) of a box part around the tool at WORKING, open towards the wrist.
fn cluttered_scene(s: &Scene) -> Request {
    let tool0 = s.chain.tip_pose(&WORKING).unwrap();
    // In tool0's frame: the tool spans x ∈ [−0.015, 0.105], y ∈ ±0.015, z ∈ [0, 0.19].
    let (c, h, t) = ([0.045, 0.0, 0.12], [0.1, 0.05, 0.09], 0.01);
    let wall = |name: &str, off: [f64; 3], size: [f64; 3]| {
        let p = tool0 * pose_from_xyz_rpy([c[0] + off[0], c[1] + off[1], c[2] + off[2]], [0.0; 3]);
        boxed(name, size, &p)
    };
    let (sx, sy, sz) = (2.0 * h[0] + 2.0 * t, 2.0 * h[1] + 2.0 * t, 2.0 * h[2] + 2.0 * t);
    request(vec![
        wall("floor", [0.0, 0.0, h[2] + t / 2.0], [sx, sy, t]),
        wall("wall_xp", [h[0] + t / 2.0, 0.0, 0.0], [t, sy, sz]),
        wall("wall_xm", [-h[0] - t / 2.0, 0.0, 0.0], [t, sy, sz]),
        wall("wall_yp", [0.0, h[1] + t / 2.0, 0.0], [sx, t, sz]),
        wall("wall_ym", [0.0, -h[1] - t / 2.0, 0.0], [sx, t, sz]),
    ])
}

fn around(centre: &[f64], spread: f64, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..N).map(|_| centre.iter().map(|c| c + rng.random_range(-spread..=spread)).collect()).collect()
}

fn run(c: &mut Criterion, name: &str, s: &Scene, qs: &[Vec<f64>]) {
    let mut exact = ExactChecker::new(s);
    let mut fast = SphereChecker::new(s);
    let mut cert = SphereChecker::with_certificates(s);
    let colliding = qs.iter().filter(|q| exact.collides(q)).count();
    for q in qs {
        assert_eq!(exact.collides(q), fast.collides(q), "checkers disagree at {q:?}");
        cert.collides(q);
    }
    let (st, sc) = (fast.stats(), cert.stats());
    eprintln!(
        "{name}: {colliding} of {} configurations collide; per configuration {:.2} pairs reach the narrow phase, {:.2} shape pairs reach parry3d ({:.2} with certificates)",
        qs.len(),
        st.exact_pairs as f64 / st.checks as f64,
        st.parry_tests as f64 / st.checks as f64,
        sc.parry_tests as f64 / sc.checks as f64
    );
    let mut g = c.benchmark_group(format!("p2p_check/{name}"));
    g.throughput(Throughput::Elements(qs.len() as u64));
    g.bench_function("exact", |b| b.iter(|| qs.iter().filter(|q| exact.collides(black_box(q))).count()));
    g.bench_function("spheres", |b| b.iter(|| qs.iter().filter(|q| fast.collides(black_box(q))).count()));
    g.bench_function("spheres_certified", |b| b.iter(|| qs.iter().filter(|q| cert.collides(black_box(q))).count()));
    let mut links = vec![Pose::identity(); s.chain.links().len()];
    g.bench_function("fk", |b| {
        b.iter(|| {
            for q in qs {
                s.chain.link_poses(black_box(q), &mut links).unwrap();
            }
            links[0].translation.x
        })
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let mut cache = SceneCache::default();
    let open = cache.scene(&open_scene(), repo()).unwrap_or_else(|e| panic!("{e}"));
    run(c, "open", &open, &around(&UPRIGHT, 0.9, 1));
    let cluttered = cache.scene(&cluttered_scene(&open), repo()).unwrap_or_else(|e| panic!("{e}"));
    run(c, "cluttered", &cluttered, &around(&WORKING, 0.06, 2));
}

criterion_group!(benches, bench);
criterion_main!(benches);
