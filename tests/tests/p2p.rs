//! `planner p2p` end to end: requests in, results out, every returned path re-checked
//! independently of the planner — the UR5 rebuilt with the `k` crate's FK from the URDF, its
//! collision cylinders, the attached L-tool and the scene's boxes as parry3d shapes made
//! here, the checked pairs derived here (links two or more joints apart, minus the SRDF's) —
//! at ≤ 0.5° per joint along every segment; limits kept; the statuses of bad starts and
//! goals name the joint or the pair; the time limit is kept; identical requests give
//! identical results.

use std::f64::consts::PI;
use std::time::Instant;

use cell_tests::{repo_file, run};
use k::nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde_json::{Value, json};

/// The test scene: a UR5 with an L-shaped tool, a table and a post that blocks the straight
/// sweep of the base joint.
fn request(planner: &str, start: [f64; 6], goal: [f64; 6], time_limit_s: f64) -> Value {
    json!({
        "robot": {"urdf": repo_file("robots/ur5.urdf"), "base": "base_link", "tip": "tool0",
                  "srdf": repo_file("robots/ur5.srdf")},
        "attached": [
            {"link": "tool0", "name": "shaft", "shape": {"box": [0.03, 0.03, 0.15]}, "pose": {"xyz": [0, 0, 0.075]}},
            {"link": "tool0", "name": "foot", "shape": {"box": [0.08, 0.03, 0.03]}, "pose": {"xyz": [0.04, 0, 0.15]}}
        ],
        "scene": [
            {"name": "table", "shape": {"box": [1.5, 1.5, 0.05]}, "pose": {"xyz": [0, 0, -0.03]}},
            {"name": "post", "shape": {"box": [0.4, 0.1, 0.35]}, "pose": {"xyz": [-0.62, -0.08, 0.175]}}
        ],
        "start": start, "goal": goal, "planner": planner, "time_limit_s": time_limit_s, "seed": 3
    })
}

const START: [f64; 6] = [0.5, -1.2, 1.5, -1.9, -1.57, 0.0];
const GOAL: [f64; 6] = [-0.5, -1.2, 1.5, -1.9, -1.57, 0.0];

fn batch(reqs: &[Value]) -> Vec<Value> {
    let input: String = reqs.iter().map(|r| format!("{r}\n")).collect();
    let out = run("planner", &["p2p", "--batch"], &input);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

type Shape = (Isometry3<f64>, Box<dyn parry3d::shape::Shape>);

/// A link's name, depth and shapes placed in the world.
type Placed<'a> = (&'a str, usize, Vec<(Isometry3<f64>, &'a dyn parry3d::shape::Shape)>);

fn to_parry(p: &Isometry3<f64>) -> parry3d::math::Pose {
    let (t, q) = (p.translation.vector, p.rotation);
    parry3d::math::Pose::from_parts(
        parry3d::math::Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::math::Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn cuboid(s: [f64; 3]) -> Box<dyn parry3d::shape::Shape> {
    Box::new(parry3d::shape::Cuboid::new(parry3d::math::Vec3::new(s[0] as f32 / 2.0, s[1] as f32 / 2.0, s[2] as f32 / 2.0)))
}

/// The UR5 and the scene, rebuilt here.
struct World {
    chain: k::SerialChain<f64>,
    /// Per movable-joint depth (0 = base): the link's shapes in the link frame.
    links: Vec<(String, usize, Vec<Shape>)>,
    scene: Vec<Shape>,
    disabled: Vec<(String, String)>,
}

impl World {
    fn new(req: &Value) -> World {
        let urdf = urdf_rs::read_file(req["robot"]["urdf"].as_str().unwrap()).unwrap();
        let c = k::Chain::<f64>::from_urdf_file(req["robot"]["urdf"].as_str().unwrap()).unwrap();
        let chain = k::SerialChain::from_end(c.find_link("tool0").unwrap());
        let names: Vec<String> = chain.iter().map(|n| n.link().as_ref().map(|l| l.name.clone()).unwrap_or_default()).collect();
        let mut links = Vec::new();
        let mut depth = 0;
        for (i, node) in chain.iter().enumerate() {
            if !matches!(node.joint().joint_type, k::JointType::Fixed) {
                depth += 1;
            }
            let name = names[i].clone();
            let Some(l) = urdf.links.iter().find(|l| l.name == name) else { continue };
            let mut shapes: Vec<Shape> = Vec::new();
            for col in &l.collision {
                let o = &col.origin;
                let pose = Isometry3::from_parts(
                    Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
                    UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
                );
                match &col.geometry {
                    urdf_rs::Geometry::Cylinder { radius, length } => {
                        let fix = UnitQuaternion::from_euler_angles(PI / 2.0, 0.0, 0.0);
                        shapes.push((
                            pose * Isometry3::from_parts(Translation3::identity(), fix),
                            Box::new(parry3d::shape::Cylinder::new(*length as f32 / 2.0, *radius as f32)),
                        ));
                    }
                    urdf_rs::Geometry::Box { size } => shapes.push((pose, cuboid([size[0], size[1], size[2]]))),
                    g => panic!("test world: unexpected geometry {g:?}"),
                }
            }
            if name == "tool0" {
                for a in req["attached"].as_array().unwrap() {
                    let s: Vec<f64> = a["shape"]["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                    let x: Vec<f64> = a["pose"]["xyz"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                    shapes.push((Isometry3::translation(x[0], x[1], x[2]), cuboid([s[0], s[1], s[2]])));
                }
            }
            // A link's depth: the movable joints up to and including the one above it.
            links.push((name, depth, shapes));
        }
        let scene = req["scene"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| {
                let s: Vec<f64> = o["shape"]["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                let x: Vec<f64> = o["pose"]["xyz"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                (Isometry3::translation(x[0], x[1], x[2]), cuboid([s[0], s[1], s[2]]))
            })
            .collect();
        let srdf = std::fs::read_to_string(req["robot"]["srdf"].as_str().unwrap()).unwrap();
        let disabled = srdf
            .lines()
            .filter(|l| l.contains("disable_collisions"))
            .map(|l| {
                let attr = |n: &str| l.split(&format!("{n}=\"")).nth(1).unwrap().split('"').next().unwrap().to_string();
                (attr("link1"), attr("link2"))
            })
            .collect();
        World { chain, links, scene, disabled }
    }

    /// Whether the robot at q touches the scene or itself.
    fn collides(&self, q: &[f64]) -> bool {
        self.chain.set_joint_positions_clamped(q);
        self.chain.update_transforms();
        let poses: Vec<Isometry3<f64>> = self.chain.iter().map(|n| n.world_transform().unwrap()).collect();
        let test = |pa: &Isometry3<f64>, sa: &dyn parry3d::shape::Shape, pb: &Isometry3<f64>, sb: &dyn parry3d::shape::Shape| {
            // parry3d 0.31's GJK intersection test calls some cylinder pairs touching that are
            // millimetres apart; its contact query (signed distance, zero prediction) confirms.
            let (pa, pb) = (to_parry(pa), to_parry(pb));
            parry3d::query::intersection_test(&pa, sa, &pb, sb).unwrap().intersecting
                && parry3d::query::contact(&pa, sa, &pb, sb, 0.0).unwrap().is_some_and(|c| c.dist <= 0.0)
        };
        let placed: Vec<Placed<'_>> = self
            .links
            .iter()
            .map(|(name, d, shapes)| {
                let i = self.chain.iter().position(|n| n.link().as_ref().is_some_and(|l| &l.name == name)).unwrap();
                (name.as_str(), *d, shapes.iter().map(|(p, s)| (poses[i] * p, s.as_ref())).collect())
            })
            .collect();
        for (_, d, shapes) in &placed {
            if *d == 0 {
                continue;
            }
            for (pa, sa) in shapes {
                if self.scene.iter().any(|(pb, sb)| test(pa, *sa, pb, sb.as_ref())) {
                    return true;
                }
            }
        }
        for (i, (na, da, sa)) in placed.iter().enumerate() {
            for (nb, db, sb) in &placed[i + 1..] {
                let off = self.disabled.iter().any(|(x, y)| (x == na && y == nb) || (x == nb && y == na));
                if da.abs_diff(*db) < 2 || off {
                    continue;
                }
                if sa.iter().any(|(pa, a)| sb.iter().any(|(pb, b)| test(pa, *a, pb, *b))) {
                    return true;
                }
            }
        }
        false
    }
}

/// Every segment at ≤ 0.5° per joint: free, within the URDF's limits.
fn assert_path_free(world: &World, path: &[Vec<f64>], what: &str) {
    if let Some(f) = path_fault(world, path) {
        panic!("{what}: {f}");
    }
}

/// The first configuration along `path` (≤ 0.5° per joint) that collides or leaves the limits.
fn path_fault(world: &World, path: &[Vec<f64>]) -> Option<String> {
    let limits: Vec<(f64, f64)> =
        world.chain.iter_joints().map(|j| j.limits.as_ref().map_or((-2.0 * PI, 2.0 * PI), |l| (l.min, l.max))).collect();
    let step = 0.5 * PI / 180.0;
    for (k, w) in path.windows(2).enumerate() {
        let span = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let n = ((span / step).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let q: Vec<f64> = w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)).collect();
            for (j, (v, (lo, hi))) in q.iter().zip(&limits).enumerate() {
                if *v < lo - 1e-9 || *v > hi + 1e-9 {
                    return Some(format!("segment {k}, joint {j} at {v} outside [{lo}, {hi}]"));
                }
            }
            if world.collides(&q) {
                return Some(format!("segment {k} collides at t = {t}: {q:?}"));
            }
        }
    }
    None
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn every_planner_returns_a_path_the_independent_check_accepts() {
    let planners = ["auto", "codes3", "rrt-connect", "bfs"];
    let reqs: Vec<Value> = planners.iter().map(|p| request(p, START, GOAL, 20.0)).collect();
    let world = World::new(&reqs[0]);
    // The planted fault: the straight line really is blocked (else nothing is tested).
    let straight = vec![START.to_vec(), GOAL.to_vec()];
    assert!(path_fault(&world, &straight).is_some(), "the post must block the straight sweep");
    assert!(!world.collides(&START) && !world.collides(&GOAL));
    for (p, r) in planners.iter().zip(batch(&reqs)) {
        assert_eq!(r["status"], "solved", "{p}: {r}");
        let path: Vec<Vec<f64>> = r["path"].as_array().unwrap().iter().map(numbers).collect();
        assert_eq!(path.first().unwrap(), &START.to_vec(), "{p}: starts at the start");
        assert_eq!(path.last().unwrap(), &GOAL.to_vec(), "{p}: ends at the goal");
        assert!(path.len() >= 3, "{p}: a detour has an intermediate waypoint");
        assert_path_free(&world, &path, p);
        assert!(r["expanded"].as_u64().unwrap() > 0 && r["collision_checks"].as_u64().unwrap() > 0);
        // The trajectory through it: evaluated here (Cox–de Boor), free at ≤ 0.5° steps, from
        // the start to the goal, within the speed limits by finite differences.
        let traj = &r["trajectory"];
        let t_total = traj["duration_s"].as_f64().unwrap();
        assert!((t_total - r["execution_time_s"].as_f64().unwrap()).abs() < 1e-9);
        assert_eq!(traj["timing"]["profile"], "linear", "{p}: the helper's splines run at s = t/T");
        let joints = traj["joints"].as_array().unwrap();
        let at = |s: f64| -> Vec<f64> { joints.iter().map(|j| cell_tests::eval_joint(j, s)).collect() };
        let (n, mut prev) = (20_000, at(0.0));
        for (a, b) in prev.iter().zip(&START) {
            assert!((a - b).abs() < 1e-9, "{p}: the trajectory starts at the start");
        }
        // Read from the URDF (every UR5 joint has the same velocity limit), not assumed.
        let speed_limit = ur5_velocity_limit() + 1e-6;
        for k in 1..=n {
            let q = at(k as f64 / n as f64);
            let step = q.iter().zip(&prev).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(step <= 0.5f64.to_radians(), "{p}: samples {step} rad apart");
            assert!(
                step / (t_total / n as f64) <= speed_limit,
                "{p}: speed {} at s = {}",
                step / (t_total / n as f64),
                k as f64 / n as f64
            );
            assert!(!world.collides(&q), "{p}: the trajectory collides at s = {}", k as f64 / n as f64);
            prev = q;
        }
        for (a, b) in prev.iter().zip(&GOAL) {
            assert!((a - b).abs() < 1e-9, "{p}: the trajectory ends at the goal");
        }
    }
}

#[test]
fn bad_starts_and_goals_are_named() {
    let mut inside_post = START;
    inside_post[0] = 0.0; // the tool in the post
    let mut beyond = GOAL;
    beyond[2] = 7.0; // the elbow past its limit (±2π)
    let reqs = [request("auto", inside_post, GOAL, 5.0), request("auto", START, beyond, 5.0)];
    let out = batch(&reqs);
    assert_eq!(out[0]["status"], "invalid_start", "{}", out[0]);
    let reason = out[0]["reason"].as_str().unwrap();
    assert!(reason.contains("post") && reason.contains("collides"), "{reason}");
    assert_eq!(out[1]["status"], "invalid_goal", "{}", out[1]);
    assert!(out[1]["reason"].as_str().unwrap().contains("elbow_joint"), "{}", out[1]);
    // A malformed line keeps its place in the batch.
    let text = format!("{}\n{{\"robot\": 3}}\n{}\n", reqs[0], reqs[1]);
    let o = run("planner", &["p2p", "--batch"], &text);
    let lines: Vec<Value> = String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[1]["status"], "invalid_request");
    assert!(lines[1]["reason"].as_str().unwrap().contains("robot"), "{}", lines[1]);
}

#[test]
fn the_time_limit_ends_a_search_with_timed_out() {
    // ARA* at ±1° needs far longer than 0.2 s here.
    let t = Instant::now();
    let out = batch(&[request("ara-star", START, GOAL, 0.2)]);
    let wall = t.elapsed().as_secs_f64();
    assert_eq!(out[0]["status"], "timed_out", "{}", out[0]);
    assert!(out[0]["planning_time_s"].as_f64().unwrap() < 0.5, "{}", out[0]);
    assert!(wall < 5.0, "the process took {wall} s");
}

#[test]
fn identical_requests_give_identical_results() {
    let reqs: Vec<Value> = ["codes3", "rrt-connect"].iter().map(|p| request(p, START, GOAL, 20.0)).collect();
    let strip = |mut v: Value| {
        v["planning_time_s"] = json!(0);
        v.to_string()
    };
    let a: Vec<String> = batch(&reqs).into_iter().map(strip).collect();
    let b: Vec<String> = batch(&reqs).into_iter().map(strip).collect();
    assert_eq!(a, b);
    // A different seed changes RRT-Connect's path (the seed is used).
    let mut other = reqs[1].clone();
    other["seed"] = json!(99);
    let c = strip(batch(&[other]).remove(0));
    assert_ne!(c, a[1]);
}

#[test]
fn a_request_file_and_its_result_file() {
    let dir = cell_tests::temp_dir("p2p-file");
    let req = dir.join("req.json");
    std::fs::write(&req, request("auto", START, GOAL, 20.0).to_string()).unwrap();
    let res = dir.join("res.json");
    let o = run("planner", &["p2p", "--request", req.to_str().unwrap(), "--out", res.to_str().unwrap()], "");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&res).unwrap()).unwrap();
    assert_eq!(r["status"], "solved");
    // A request whose file is missing: exit code 2 and the file named.
    let o = run("planner", &["p2p", "--request", dir.join("nope.json").to_str().unwrap()], "");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.json"));
}

/// The UR5's joint velocity limit as its URDF states it (the same for all six joints), rad/s.
fn ur5_velocity_limit() -> f64 {
    let urdf = urdf_rs::read_file(repo_file("robots/ur5.urdf")).unwrap();
    let limits: Vec<f64> =
        urdf.joints.iter().filter(|j| !matches!(j.joint_type, urdf_rs::JointType::Fixed)).map(|j| j.limit.velocity).collect();
    assert!(limits.windows(2).all(|w| w[0] == w[1]), "one limit for all joints: {limits:?}");
    limits[0]
}
