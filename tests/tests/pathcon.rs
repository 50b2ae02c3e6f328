//! `planner plan` on every scenario in configs/scenarios, checked independently of the
//! planner: the cell rebuilt from its TOML with the `k` crate's FK, the trajectory evaluated
//! with a Cox–de Boor recursion written here, and each path's target recomputed here from the
//! scenario's numbers (arcs as rigid rotations, the raster by arc length, the sine by its own
//! arc-length table). Checked at 10× the optimiser's final sample density: position error
//! ≤ the scenario's tolerance (≤ 1 mm), orientation within tolerance, joint position and
//! speed limits; then `executor dry-run` accepts the file. Bad input ends with a clear error.

use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

use cell_tests::{eval_joint, repo_file, run, temp_dir};
use k::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

fn arr3(v: &toml::Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    let f = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)).unwrap();
    [f(&a[0]), f(&a[1]), f(&a[2])]
}

fn num(v: &toml::Value) -> f64 {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).unwrap()
}

fn rpy(r: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
}

/// A parry3d shape and its pose for a k collision primitive (parry's cylinders run along y).
fn parry_of(g: &k::link::Geometry<f64>, pose: &Isometry3<f64>) -> Option<(parry3d::math::Pose, Box<dyn parry3d::shape::Shape>)> {
    use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder};
    let v = |x: f64, y: f64, z: f64| parry3d::math::Vec3::new(x as f32, y as f32, z as f32);
    let (shape, fix): (Box<dyn parry3d::shape::Shape>, Isometry3<f64>) = match g {
        k::link::Geometry::Box { depth, width, height } => {
            (Box::new(Cuboid::new(v(depth / 2.0, width / 2.0, height / 2.0))), Isometry3::identity())
        }
        k::link::Geometry::Sphere { radius } => (Box::new(Ball::new(*radius as f32)), Isometry3::identity()),
        k::link::Geometry::Cylinder { radius, length } => (
            Box::new(Cylinder::new(*length as f32 / 2.0, *radius as f32)),
            Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_euler_angles(PI / 2.0, 0.0, 0.0)),
        ),
        k::link::Geometry::Capsule { radius, length } => {
            (Box::new(Capsule::new_z(*length as f32 / 2.0, *radius as f32)), Isometry3::identity())
        }
        k::link::Geometry::Mesh { .. } => return None,
    };
    let p = pose * fix;
    let q = p.rotation;
    let t = p.translation.vector;
    Some((
        parry3d::math::Pose::from_parts(
            v(t.x, t.y, t.z),
            parry3d::math::Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
        ),
        shape,
    ))
}

/// A mesh obstacle as the convex hull of its vertices, read here (OBJ `v` lines, ASCII STL
/// `vertex` lines), scaled and placed.
fn mesh_hull(
    file: &std::path::Path,
    shape: &toml::Value,
    pose: &Isometry3<f64>,
) -> (parry3d::math::Pose, Box<dyn parry3d::shape::Shape>) {
    let scale = shape.get("scale").map_or([1.0; 3], arr3);
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let pts: Vec<parry3d::math::Vec3> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("v ").or_else(|| l.trim().strip_prefix("vertex ")))
        .map(|l| {
            let c: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let p = pose * k::nalgebra::Point3::new(c[0] * scale[0], c[1] * scale[1], c[2] * scale[2]);
            parry3d::math::Vec3::new(p.x as f32, p.y as f32, p.z as f32)
        })
        .collect();
    let hull = parry3d::shape::ConvexPolyhedron::from_convex_hull(&pts).unwrap_or_else(|| panic!("{}: no hull", file.display()));
    (parry3d::math::Pose::identity(), Box::new(hull))
}

/// The cell rebuilt with `k`: every member's chain and mount, as its TOML says.
struct Cell {
    members: Vec<Member>,
}

struct Member {
    name: String,
    chain: k::SerialChain<f64>,
    mount_frame: String,
    mount: Isometry3<f64>,
    tip: String,
}

impl Cell {
    fn load(path: &std::path::Path) -> Cell {
        let text = std::fs::read_to_string(path).unwrap();
        let t: toml::Value = toml::from_str(&text).unwrap();
        let dir = path.parent().unwrap();
        let members = t["members"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| {
                let urdf = dir.join(m["urdf"].as_str().unwrap());
                let tip = m["tip"].as_str().unwrap().to_string();
                let c = k::Chain::<f64>::from_urdf_file(&urdf).unwrap();
                let chain = k::SerialChain::from_end(c.find_link(&tip).unwrap());
                let (frame, mount) = match m.get("mount") {
                    None => ("world".to_string(), Isometry3::identity()),
                    Some(mt) => {
                        let xyz = mt.get("xyz").map_or([0.0; 3], arr3);
                        let r = mt.get("rpy").map_or([0.0; 3], arr3);
                        let f = mt.get("frame").map_or("world", |f| f.as_str().unwrap()).to_string();
                        (f, Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rpy(r)))
                    }
                };
                Member { name: m["name"].as_str().unwrap().to_string(), chain, mount_frame: frame, mount, tip }
            })
            .collect();
        Cell { members }
    }

    fn dof(&self) -> usize {
        self.members.iter().map(|m| m.chain.dof()).sum()
    }

    /// World-placed collision primitives of every member at q: (member, moves, shapes).
    #[allow(clippy::type_complexity)]
    fn bodies(&self, q: &[f64]) -> Vec<(String, bool, Vec<(parry3d::math::Pose, Box<dyn parry3d::shape::Shape>)>)> {
        let tips = self.tips(q);
        let mut out = Vec::new();
        let mut moved_by_parent: HashMap<String, bool> = HashMap::new();
        for m in &self.members {
            let base = tips[&m.mount_frame] * m.mount;
            m.chain.update_transforms();
            let parent_moves = moved_by_parent.get(m.mount_frame.split('/').next().unwrap()).copied().unwrap_or(false);
            let moves = parent_moves || m.chain.dof() > 0;
            moved_by_parent.insert(m.name.clone(), moves);
            let mut shapes = Vec::new();
            for node in m.chain.iter() {
                let w = base * node.world_transform().unwrap();
                if let Some(link) = node.link().as_ref() {
                    for c in &link.collisions {
                        if let Some(sh) = parry_of(&c.geometry, &(w * c.origin())) {
                            shapes.push(sh);
                        }
                    }
                }
            }
            out.push((m.name.clone(), moves, shapes));
        }
        out
    }

    /// Poses of every member's tip frame (`member/tip`) at q, members in order.
    fn tips(&self, q: &[f64]) -> HashMap<String, Isometry3<f64>> {
        let mut out = HashMap::new();
        out.insert("world".to_string(), Isometry3::identity());
        let mut at = 0;
        for m in &self.members {
            let n = m.chain.dof();
            m.chain.set_joint_positions_unchecked(&q[at..at + n]);
            at += n;
            let parent =
                *out.get(&m.mount_frame).unwrap_or_else(|| panic!("mount '{}' is not a tip: test assumes tips", m.mount_frame));
            out.insert(format!("{}/{}", m.name, m.tip), parent * m.mount * m.chain.end_transform());
        }
        out
    }

    fn limits(&self) -> Vec<(f64, f64, f64)> {
        // Velocity from k's joint limits is not carried; read it from each URDF's text by
        // joint name below.
        self.members
            .iter()
            .flat_map(|m| m.chain.iter_joints().map(|j| j.limits.map_or((f64::NEG_INFINITY, f64::INFINITY), |l| (l.min, l.max))))
            .map(|(a, b)| (a, b, 0.0))
            .collect()
    }
}

/// The target of one path at s, recomputed from the scenario's numbers.
fn target(shape: &toml::Value, s: f64, sine_table: &Option<Vec<f64>>) -> Isometry3<f64> {
    match shape["kind"].as_str().unwrap() {
        "arc" => {
            let c = Vector3::from(arr3(&shape["center"]));
            let axis = k::nalgebra::Unit::new_normalize(Vector3::from(arr3(&shape["axis"])));
            let r = UnitQuaternion::from_axis_angle(&axis, num(&shape["angle_rad"]) * s);
            let p0 = Vector3::from(arr3(&shape["start_xyz"]));
            let p = c + r * (p0 - c);
            Isometry3::from_parts(Translation3::from(p), r * rpy(arr3(&shape["start_rpy"])))
        }
        "raster" => {
            let (w, h, passes) =
                (num(&shape["width_m"]), num(&shape["height_m"]), shape["passes"].as_integer().unwrap() as usize);
            let sp = h / (passes - 1) as f64;
            let r = sp / 2.0;
            let arc = PI * r;
            let total = passes as f64 * w + (passes - 1) as f64 * arc;
            let mut d = s * total;
            let mut xy = [0.0; 2];
            for k in 0..passes {
                let y = -h / 2.0 + k as f64 * sp;
                let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
                if d <= w || k + 1 == passes {
                    xy = [-dir * w / 2.0 + dir * d.min(w), y];
                    break;
                }
                d -= w;
                if d <= arc {
                    let a = d / r;
                    xy = [dir * w / 2.0 + dir * r * a.sin(), y + r - r * a.cos()];
                    break;
                }
                d -= arc;
            }
            let z = shape.get("standoff_m").map_or(0.0, num);
            Isometry3::from_parts(Translation3::new(xy[0], xy[1], z), rpy([PI, 0.0, 0.0]))
        }
        "sine" => {
            let u_of = sine_table.as_ref().unwrap();
            let x = s * (u_of.len() - 1) as f64;
            let i = (x.floor() as usize).min(u_of.len() - 2);
            let u = u_of[i] + (u_of[i + 1] - u_of[i]) * (x - i as f64);
            Isometry3::from_parts(Translation3::from(sine_point(shape, u)), rpy(arr3(&shape["rpy"])))
        }
        other => panic!("test has no reference for shape '{other}'"),
    }
}

fn sine_point(shape: &toml::Value, u: f64) -> Vector3<f64> {
    let a = Vector3::from(arr3(&shape["start"]));
    let b = Vector3::from(arr3(&shape["end"]));
    let dir = (b - a).normalize();
    let c = Vector3::from(arr3(&shape["across"]));
    let c = (c - dir * dir.dot(&c)).normalize();
    a + (b - a) * u + c * num(&shape["amplitude_m"]) * (TAU * num(&shape["cycles"]) * u).sin()
}

/// u at even arc-length fractions (Simpson-free: a fine polyline, inverted by bisection).
fn sine_table(shape: &toml::Value) -> Vec<f64> {
    let n = 200_000;
    let mut cum = vec![0.0; n + 1];
    for k in 1..=n {
        cum[k] = cum[k - 1] + (sine_point(shape, k as f64 / n as f64) - sine_point(shape, (k - 1) as f64 / n as f64)).norm();
    }
    let total = cum[n];
    (0..=2000)
        .map(|i| {
            let t = total * i as f64 / 2000.0;
            let k = cum.partition_point(|&c| c < t).clamp(1, n);
            let f = (t - cum[k - 1]) / (cum[k] - cum[k - 1]).max(1e-300);
            ((k - 1) as f64 + f) / n as f64
        })
        .collect()
}

/// Speed limits of every movable joint of a URDF, by joint name.
fn velocity_limits(urdf: &std::path::Path) -> HashMap<String, f64> {
    let text = std::fs::read_to_string(urdf).unwrap();
    let mut out = HashMap::new();
    for block in text.split("<joint ").skip(1) {
        let name = block.split("name=\"").nth(1).unwrap().split('"').next().unwrap().to_string();
        if let Some(v) = block.split("velocity=\"").nth(1) {
            out.insert(name, v.split('"').next().unwrap().parse().unwrap());
        }
    }
    out
}

fn check_scenario(file: &str) {
    let dir = temp_dir(&format!("pathcon-{}", file.replace('/', "-")));
    let traj_path = dir.join("t.json");
    let report_path = dir.join("r.json");
    let path = repo_file(file);
    let out = run(
        "planner",
        &["plan", "--scenario", &path, "--out", traj_path.to_str().unwrap(), "--report", report_path.to_str().unwrap()],
        "",
    );
    assert!(out.status.success(), "{file}: {}", String::from_utf8_lossy(&out.stderr));
    let traj: Value = serde_json::from_str(&std::fs::read_to_string(&traj_path).unwrap()).unwrap();
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report_path).unwrap()).unwrap();
    let sc: toml::Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let sc_path = std::path::Path::new(&path);
    let cell_path = sc_path.parent().unwrap().join(sc["cell"].as_str().unwrap());
    let cell = Cell::load(&cell_path);
    let cell_toml: toml::Value = toml::from_str(&std::fs::read_to_string(&cell_path).unwrap()).unwrap();
    let joints = traj["joints"].as_array().unwrap();
    assert_eq!(joints.len(), cell.dof(), "{file}");

    let solver = sc.get("solver");
    let pos_tol = solver.and_then(|s| s.get("position_tolerance_m")).map_or(1e-3, num);
    let ori_tol = solver.and_then(|s| s.get("orientation_tolerance_rad")).map_or(0.01, num);
    assert!(pos_tol <= 1e-3, "{file}: the issue asks for 1 mm or tighter");
    let paths: Vec<&toml::Value> = sc["paths"].as_array().unwrap().iter().collect();
    let tables: Vec<Option<Vec<f64>>> =
        paths.iter().map(|p| (p["shape"]["kind"].as_str() == Some("sine")).then(|| sine_table(&p["shape"]))).collect();

    // Velocity limits by joint name ("member/joint" in the trajectory).
    let mut vmax = HashMap::new();
    for m in cell_toml["members"].as_array().unwrap() {
        let urdf = cell_path.parent().unwrap().join(m["urdf"].as_str().unwrap());
        for (j, v) in velocity_limits(&urdf) {
            vmax.insert(format!("{}/{j}", m["name"].as_str().unwrap()), v);
        }
    }
    let limits = cell.limits();
    let samples = 10 * report["samples_final"].as_u64().unwrap() as usize;
    let t = traj["duration_s"].as_f64().unwrap();
    let f = traj["timing"]["blend_fraction"].as_f64().unwrap_or(0.0);
    let s_rate = 1.0 / ((1.0 - f) * t);
    let (mut worst_p, mut worst_o) = (0.0f64, 0.0f64);
    let mut prev: Option<Vec<f64>> = None;
    let collision_on = sc.get("collision").and_then(|c| c.get("enabled")).and_then(|v| v.as_bool()) != Some(false);
    let mut min_static = f64::INFINITY;
    for k in 0..=samples {
        let s = k as f64 / samples as f64;
        let q: Vec<f64> = joints.iter().map(|j| eval_joint(j, s)).collect();
        for (i, (v, (lo, hi, _))) in q.iter().zip(&limits).enumerate() {
            assert!(*v >= lo - 1e-9 && *v <= hi + 1e-9, "{file}: joint {i} = {v} outside [{lo}, {hi}] at s = {s}");
        }
        if let Some(p) = &prev {
            for (i, j) in joints.iter().enumerate() {
                let name = j["name"].as_str().unwrap();
                let rate = (q[i] - p[i]).abs() * samples as f64 * s_rate;
                assert!(rate <= vmax[name] * 1.001, "{file}: {name} at {rate} > {} near s = {s}", vmax[name]);
            }
        }
        let tips = cell.tips(&q);
        let frame_pose = |name: &str| -> Isometry3<f64> {
            if let Some(p) = tips.get(name) {
                return *p;
            }
            // A link that is not a tip: the tip of a fixed (0-DOF) member chain ends there.
            panic!("{file}: frame '{name}' is not a member tip; extend the test")
        };
        for (p, table) in paths.iter().zip(&tables) {
            let fr = p.get("frame").map_or(cell_toml["tool"].as_str().unwrap(), |v| v.as_str().unwrap());
            let rf = p.get("reference").map_or(cell_toml["part"].as_str().unwrap(), |v| v.as_str().unwrap());
            let rel = frame_pose(rf).inverse() * frame_pose(fr);
            let want = target(&p["shape"], s, table);
            worst_p = worst_p.max((rel.translation.vector - want.translation.vector).norm());
            let o = match p.get("orientation").map_or("full", |v| v.as_str().unwrap()) {
                "full" => rel.rotation.angle_to(&want.rotation),
                "axis" => {
                    let a = p.get("axis").map_or(Vector3::z(), |v| Vector3::from(arr3(v)).normalize());
                    (rel.rotation * a).angle(&(want.rotation * a))
                }
                "cone" => {
                    let a = p.get("axis").map_or(Vector3::z(), |v| Vector3::from(arr3(v)).normalize());
                    ((rel.rotation * a).angle(&(want.rotation * a)) - num(&p["cone_half_angle_rad"])).max(0.0)
                }
                other => panic!("test has no reference for orientation '{other}'"),
            };
            worst_o = worst_o.max(o);
        }
        // Independent collision check (k FK, k's URDF primitives, parry3d): every moving
        // member against the scenario's obstacles and the static members, except the pairs a
        // path puts in contact (tool on part).
        if collision_on && k % 4 == 0 {
            let bodies = cell.bodies(&q);
            let obstacles: Vec<(parry3d::math::Pose, Box<dyn parry3d::shape::Shape>)> = sc
                .get("obstacles")
                .and_then(|o| o.as_array())
                .into_iter()
                .flatten()
                .filter_map(|o| {
                    assert_eq!(o.get("frame").map_or("world", |f| f.as_str().unwrap()), "world", "test handles world obstacles");
                    let xyz = o.get("xyz").map_or([0.0; 3], arr3);
                    let r = o.get("rpy").map_or([0.0; 3], arr3);
                    let sh = &o["shape"];
                    let pose = Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rpy(r));
                    let g = match sh["kind"].as_str().unwrap() {
                        "mesh" => {
                            return Some(mesh_hull(&sc_path.parent().unwrap().join(sh["file"].as_str().unwrap()), sh, &pose));
                        }
                        "box" => {
                            let s3 = arr3(&sh["size"]);
                            k::link::Geometry::Box { depth: s3[0], width: s3[1], height: s3[2] }
                        }
                        "sphere" => k::link::Geometry::Sphere { radius: num(&sh["radius_m"]) },
                        "cylinder" => k::link::Geometry::Cylinder { radius: num(&sh["radius_m"]), length: num(&sh["length_m"]) },
                        other => panic!("obstacle kind {other}"),
                    };
                    parry_of(&g, &pose)
                })
                .collect();
            let member_of = |f: &str| f.split('/').next().unwrap().to_string();
            let touching: Vec<(String, String)> = paths
                .iter()
                .map(|p| {
                    let fr = p.get("frame").map_or(cell_toml["tool"].as_str().unwrap(), |v| v.as_str().unwrap());
                    let rf = p.get("reference").map_or(cell_toml["part"].as_str().unwrap(), |v| v.as_str().unwrap());
                    (member_of(fr), member_of(rf))
                })
                .collect();
            for (name, moves, shapes) in bodies.iter().filter(|b| b.1) {
                let _ = moves;
                let mut statics: Vec<&(parry3d::math::Pose, Box<dyn parry3d::shape::Shape>)> = obstacles.iter().collect();
                for (other, other_moves, other_shapes) in &bodies {
                    let allowed = touching.iter().any(|(a, b)| (a == name && b == other) || (a == other && b == name));
                    if !*other_moves && !allowed {
                        statics.extend(other_shapes.iter());
                    }
                }
                for (pa, sa) in shapes {
                    for (pb, sb) in &statics {
                        let d = parry3d::query::distance(pa, sa.as_ref(), pb, sb.as_ref()).unwrap().distance;
                        min_static = min_static.min(d as f64);
                        assert!(d > 0.0, "{file}: member '{name}' touches a static body at s = {s}");
                    }
                }
            }
        }
        prev = Some(q);
    }
    assert!(worst_p <= pos_tol, "{file}: tool {:.3} mm off the path (tolerance {:.3} mm)", worst_p * 1e3, pos_tol * 1e3);
    assert!(worst_o <= ori_tol, "{file}: orientation {worst_o} rad off (tolerance {ori_tol})");
    let reported = report["validation"]["max_position_error_m"].as_f64().unwrap();
    assert!((reported - worst_p).abs() < 0.25 * pos_tol, "{file}: report {reported} vs measured {worst_p}");
    // Collision: the planner's final check (exact primitive distances with parry3d at the
    // dense samples) must find every checked pair apart.
    if collision_on {
        eprintln!("{file}: independent robot–static clearance {:.1} mm", min_static * 1e3);
        let clearance = report["min_clearance_m"].as_f64().unwrap_or_else(|| panic!("{file}: no clearance reported"));
        assert!(clearance > 0.0, "{file}: bodies touch ({})", report["collision"]["exact"]["pair"]);
        assert!(report["collision"]["pairs"].as_u64().unwrap() > 0, "{file}: nothing was checked");
    }
    // Non-holonomic base (eq 4.19): sideways slip ∫ |x' sin φ − y' cos φ| ds by central
    // differences of the independently evaluated splines.
    if let Some(base) = sc.get("process").and_then(|p| p.get("nonholonomic_base")).and_then(|v| v.as_str()) {
        let idx: Vec<usize> = joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j["name"].as_str().unwrap().starts_with(&format!("{base}/")))
            .map(|(i, _)| i)
            .take(3)
            .collect();
        let n = 4000;
        let h = 1e-5;
        let mut slip = 0.0;
        for k in 0..=n {
            let s = (k as f64 / n as f64).clamp(h, 1.0 - h);
            let d = |i: usize| (eval_joint(&joints[i], s + h) - eval_joint(&joints[i], s - h)) / (2.0 * h);
            let phi = eval_joint(&joints[idx[2]], s);
            slip += (d(idx[0]) * phi.sin() - d(idx[1]) * phi.cos()).abs() / n as f64;
        }
        let allowed = sc["process"].get("max_lateral_slip_m").map_or(0.005, num);
        assert!(slip <= allowed * 1.05, "{file}: the base slides {slip} m sideways (allowed {allowed})");
        eprintln!("{file}: sideways slip {:.3} mm", slip * 1e3);
    }
    if sc.get("process").and_then(|p| p.get("cyclic")).and_then(|c| c.as_bool()) == Some(true) {
        let (a, b): (Vec<f64>, Vec<f64>) = joints.iter().map(|j| (eval_joint(j, 0.0), eval_joint(j, 1.0))).unzip();
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5), "{file}: not cyclic");
    }
    let out = run("executor", &["dry-run", "--cell", cell_path.to_str().unwrap(), traj_path.to_str().unwrap()], "");
    assert!(out.status.success(), "{file}: executor rejected it: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn every_scenario_plans_within_tolerance_under_independent_checks() {
    let dir = std::path::Path::new(&repo_file("configs/scenarios")).to_path_buf();
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.ends_with(".toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "{files:?}");
    for f in files {
        check_scenario(&format!("configs/scenarios/{f}"));
    }
}

/// Plans a scenario that must fail; returns stderr. Bad scenarios exit with 2, plans that fail
/// (unreachable, constraints not met, out of time) with 1.
fn plan_err(dir: &std::path::Path, name: &str, text: &str, extra: &[&str]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    let mut args = vec!["plan", "--scenario", p.to_str().unwrap(), "--out"];
    let out_path = dir.join(format!("{name}.json"));
    args.push(out_path.to_str().unwrap());
    args.extend_from_slice(extra);
    let out = run("planner", &args, "");
    assert!(!out.status.success(), "{name} should fail");
    assert!(!out_path.exists(), "{name}: no trajectory may be written on failure");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let bad_input = err.contains("scenario:");
    assert_eq!(out.status.code(), Some(if bad_input { 2 } else { 1 }), "{name}: {err}");
    err
}

#[test]
fn bad_unreachable_and_late_scenarios_end_with_a_clear_error() {
    let dir = temp_dir("pathcon-bad");
    let cell = repo_file("configs/cell.toml");
    let head = format!("name = \"t\"\ncell = \"{cell}\"\n");
    let raster = "shape = { kind = \"raster\", width_m = 0.1, height_m = 0.05, passes = 2 }\n";

    let e = plan_err(&dir, "bad_orientation.toml", &format!("{head}[[paths]]\norientation = \"sideways\"\n{raster}"), &[]);
    assert!(e.contains("paths[0].orientation") && e.contains("sideways"), "{e}");
    let e = plan_err(&dir, "bad_frame.toml", &format!("{head}[[paths]]\nframe = \"iiwa/nope\"\n{raster}"), &[]);
    assert!(e.contains("paths[0].frame") && e.contains("iiwa/nope"), "{e}");
    let e =
        plan_err(&dir, "bad_radius.toml", &format!("{head}[[paths]]\nposition = \"ball\"\nball_radius_m = -1.0\n{raster}"), &[]);
    assert!(e.contains("paths[0].ball_radius_m") && e.contains("-1"), "{e}");
    let e = plan_err(&dir, "typo.toml", &format!("{head}[[paths]]\norientaton = \"full\"\n{raster}"), &[]);
    assert!(e.contains("orientaton"), "{e}");

    // 3 m above the part: nothing reaches; every sample is listed as unreachable.
    let far =
        "shape = { kind = \"waypoints\", poses = [[0.0, 0.0, 3.0, 3.14159, 0.0, 0.0], [0.1, 0.0, 3.0, 3.14159, 0.0, 0.0]] }\n";
    let e =
        plan_err(&dir, "far.toml", &format!("{head}[[paths]]\norientation = \"axis\"\n{far}[solver]\nik_restarts = 3\n"), &[]);
    assert!(e.contains("unreachable") && e.contains("#0 (s = 0.0000") && !e.contains("scenario:"), "{e}");

    // A feed the joints cannot reach: the process constraint is named.
    let e = plan_err(
        &dir,
        "fast.toml",
        &format!(
            "{head}[[paths]]\norientation = \"axis\"\n{raster}[process]\ntool_speed_mps = 50.0\nmin_tool_speed_mps = 20.0\n"
        ),
        &[],
    );
    assert!(e.contains("process.min_tool_speed_mps = 20") && e.contains("cruise feed"), "{e}");

    // An obstacle on the path itself (a block on the panel, fixed to it): contact cannot be
    // avoided; the plan ends within its time limit naming what failed.
    let t0 = std::time::Instant::now();
    let e = plan_err(
        &dir,
        "blocked.toml",
        &format!(
            "{head}[[paths]]\norientation = \"axis\"\n{raster}[solver]\ntime_limit_s = 4.0\n\
             [[obstacles]]\nname = \"block\"\nframe = \"part/surface\"\nxyz = [0.0, 0.0, 0.03]\nshape = {{ kind = \"box\", size = [0.04, 0.04, 0.06] }}\n"
        ),
        &[],
    );
    assert!(t0.elapsed().as_secs_f64() < 8.0, "took {:?}", t0.elapsed());
    assert!(e.contains("collision") || e.contains("time limit of 4 s"), "{e}");

    // A time limit too short for the IK.
    let e =
        plan_err(&dir, "late.toml", &format!("{head}[[paths]]\norientation = \"axis\"\n{raster}"), &["--time-limit", "0.000001"]);
    assert!(e.contains("time limit of 0.000001 s"), "{e}");
}

/// `planner plan` output runs on a live executor: `planner send --approach --scenario` moves
/// the robot from home to the path's start, collision-checked against the scenario's world,
/// and then runs the door-opening motion to its end (a separate executor process on the
/// scenario's cell, the simulated drive).
#[test]
fn a_planned_scenario_executes_on_the_executor() {
    let _l = cell_tests::daemon_lock();
    let dir = temp_dir("pathcon-send");
    let traj = dir.join("door.json");
    // At a third of the shipped feed: this shared VM stalls up to ~0.1 s at times, and the
    // executor's time-based setpoint then jumps ahead of the simulated drive; slower joints
    // keep such a jump inside the path tolerance.
    let cell = repo_file("configs/cells/mobile_iiwa_gripper.toml");
    let text = std::fs::read_to_string(repo_file("configs/scenarios/door_opening.toml"))
        .unwrap()
        .replace("cell = \"../cells/mobile_iiwa_gripper.toml\"", &format!("cell = \"{cell}\""))
        .replace("tool_speed_mps = 0.15", "tool_speed_mps = 0.05");
    assert!(text.contains(&cell) && text.contains("0.05"), "the scenario this test edits changed");
    let scenario = dir.join("door.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = run("planner", &["plan", "--scenario", scenario.to_str().unwrap(), "--out", traj.to_str().unwrap()], "");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ns = cell_tests::unique_namespace("pathcon");
    let exec = cell_tests::Daemon::executor(&ns, &["--cell", &cell]);
    let out = run(
        "planner",
        &[
            "send",
            traj.to_str().unwrap(),
            "--approach",
            "--scenario",
            scenario.to_str().unwrap(),
            "--namespace",
            &ns,
            "--executor-timeout",
            "10",
        ],
        "",
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("approach") && text.contains("finished"), "{text}");
    drop(exec);
}

/// `planner bench` on one scenario writes both tables, with the baselines and peak memory.
#[test]
fn bench_command_writes_its_tables() {
    let dir = temp_dir("pathcon-bench");
    let out = run(
        "planner",
        &["bench", &repo_file("configs/scenarios/door_opening.toml"), "--runs", "1", "--out", dir.to_str().unwrap()],
        "",
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(dir.join("bench.md")).unwrap();
    assert!(md.contains("| door-opening | 10 |") && md.contains("single stage, constant seed"), "{md}");
    let rows: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
    let row = &rows[0];
    assert!(row["error"].is_null(), "{row}");
    assert!(row["max_position_error_m"].as_f64().unwrap() <= 1e-3);
    assert!(row["peak_rss_mib"].as_f64().unwrap() > 1.0, "peak memory of the child process is measured");
    assert_eq!(row["baselines"].as_array().unwrap().len(), 3);
}
