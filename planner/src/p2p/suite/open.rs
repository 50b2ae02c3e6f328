//! Open reaching problems in the style of MotionBenchMaker / VAMP: a shelf, a table with
//! clutter, a bin or a cage of bars in front of the robot, built from boxes and cylinders
//! with sizes and placement drawn from a seeded generator, and a start and a goal that both
//! reach into it (the gripper or flange inside a shelf cell, over the table between the
//! clutter, down into the bin, through the bars).
//!
//! **Validity.** Each start and goal is an IK solution (full pose) of a drawn tool-centre
//! pose, inside the joint limits, with [`ExactChecker::first_touch`] = none; a drawn pose
//! that fails is drawn again (bounded), a scene that yields no valid pair is drawn again.
//! A goal that no path can reach from its start — one on the other side of a joint value the
//! arm cannot pass ([`Arm::blocked_joint_values`]) — is drawn again too.
//! The same (robot, count, seed) always gives the same problems.
//!
//! Owns: the open scenes. Must not touch: the confined suite, planning.

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use shared::ik::{ChainIk, IkSettings, PoseTarget};
use shared::math::Pose;

use super::{Arm, SuiteError, resolved};
use crate::p2p::check::ExactChecker;
use crate::p2p::request::{Attached, PlannerName, PoseSpec, Request, SceneObject, ShapeSpec};
use crate::p2p::scene::SceneCache;

/// A robot of the open problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OpenRobot {
    /// UR5, bare flange.
    Ur5,
    /// iiwa7, bare flange.
    Iiwa7,
    /// iiwa7 with a parallel gripper (palm and two fingers, attached boxes).
    Iiwa7Gripper,
}

/// Gripper palm: size (m) and the distance from the flange to the tool centre between the
/// fingertips (m).
const PALM_M: [f64; 3] = [0.06, 0.10, 0.03];
const FINGER_M: [f64; 3] = [0.015, 0.015, 0.05];
const GRIPPER_TCP_M: f64 = 0.07;

impl OpenRobot {
    /// Every open robot.
    pub const ALL: [OpenRobot; 3] = [OpenRobot::Ur5, OpenRobot::Iiwa7, OpenRobot::Iiwa7Gripper];

    /// The name (file stem of `open/<name>.jsonl`).
    pub fn as_str(self) -> &'static str {
        match self {
            OpenRobot::Ur5 => "ur5",
            OpenRobot::Iiwa7 => "iiwa7",
            OpenRobot::Iiwa7Gripper => "iiwa7-gripper",
        }
    }

    fn arm(self) -> Arm {
        match self {
            OpenRobot::Ur5 => Arm::Ur5,
            OpenRobot::Iiwa7 | OpenRobot::Iiwa7Gripper => Arm::Iiwa7,
        }
    }

    /// The attached bodies.
    pub fn attached(self) -> Vec<Attached> {
        let tip = self.arm().chain().1;
        let at = |name: &str, size: [f64; 3], xyz: [f64; 3]| Attached {
            link: tip.into(),
            name: name.into(),
            shape: ShapeSpec::Box(size),
            pose: PoseSpec { xyz, quat_xyzw: [0.0, 0.0, 0.0, 1.0] },
        };
        match self {
            OpenRobot::Iiwa7Gripper => {
                let fz = PALM_M[2] + 0.5 * FINGER_M[2];
                vec![
                    at("palm", PALM_M, [0.0, 0.0, 0.5 * PALM_M[2]]),
                    at("finger_left", FINGER_M, [0.0, 0.035, fz]),
                    at("finger_right", FINGER_M, [0.0, -0.035, fz]),
                ]
            }
            _ => Vec::new(),
        }
    }

    /// The tool centre's distance along the flange z axis (m).
    fn tcp_m(self) -> f64 {
        match self {
            OpenRobot::Iiwa7Gripper => GRIPPER_TCP_M,
            _ => 0.0,
        }
    }
}

/// The kinds of open scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Shelf,
    Table,
    Bin,
    Cage,
}

/// A drawn scene: obstacles (base frame) and a way to draw tool-centre poses reaching into it.
struct Drawn {
    objects: Vec<SceneObject>,
    /// Frame of the scene: yaw about z and the front distance.
    frame: Pose,
    kind: Kind,
    /// Kind-specific numbers: shelf (board heights), table (top height), bin (rim height).
    levels: Vec<f64>,
    /// Half-width of the reachable band along the scene's y (m).
    half_width: f64,
    /// Distance of the scene's front line from the robot along the scene's x (m).
    front: f64,
    /// The scene's direction from the robot: yaw of its x axis about z (rad).
    yaw: f64,
}

fn rot_cols(x: Vector3<f64>, z: Vector3<f64>) -> Rotation3<f64> {
    let y = z.cross(&x);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}

fn spec(p: &Pose) -> PoseSpec {
    let mut s = PoseSpec::of(p);
    // Fixed decimals keep the files short and the bytes stable.
    for v in s.xyz.iter_mut().chain(s.quat_xyzw.iter_mut()) {
        *v = (*v * 1e9).round() / 1e9;
    }
    s
}

fn object(name: String, shape: ShapeSpec, frame: &Pose, local: Pose) -> SceneObject {
    let r = |v: f64| (v * 1e9).round() / 1e9;
    let shape = match shape {
        ShapeSpec::Box(s) => ShapeSpec::Box(s.map(r)),
        ShapeSpec::Cylinder { radius, length } => ShapeSpec::Cylinder { radius: r(radius), length: r(length) },
        other => other,
    };
    SceneObject { name, shape, pose: spec(&(frame * local)) }
}

fn at(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), Rotation3::identity())
}

fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn draw_scene(kind: Kind, rng: &mut Xoshiro256PlusPlus) -> Drawn {
    let yaw = round_mm(rng.random_range(-0.8..0.8));
    let mut objects = vec![SceneObject {
        name: "floor".into(),
        shape: ShapeSpec::Box([2.0, 2.0, 0.02]),
        pose: PoseSpec { xyz: [0.0, 0.0, -0.015], quat_xyzw: [0.0, 0.0, 0.0, 1.0] },
    }];
    let front = round_mm(rng.random_range(0.45..0.6));
    let frame = Pose::from_parts(Translation3::new(0.0, 0.0, 0.0), Rotation3::from_axis_angle(&Vector3::z_axis(), yaw));
    let local = |x: f64| at(front + x, 0.0, 0.0);
    let b = |s: [f64; 3]| ShapeSpec::Box(s);
    let mut levels = Vec::new();
    let half_width = match kind {
        Kind::Shelf => {
            let (w, dpt, t) = (round_mm(rng.random_range(0.5..0.7)), 0.3, 0.015);
            let z0 = round_mm(rng.random_range(0.05..0.3));
            let cell = round_mm(rng.random_range(0.24..0.3));
            let n = 3;
            for k in 0..n {
                let z = z0 + k as f64 * cell;
                levels.push(z + 0.5 * t);
                objects.push(object(format!("shelf_board{k}"), b([dpt, w, t]), &frame, local(0.5 * dpt) * at(0.0, 0.0, z)));
            }
            let h = z0 + (n - 1) as f64 * cell + t;
            for (k, y) in [-0.5 * w, 0.5 * w].into_iter().enumerate() {
                objects.push(object(format!("shelf_side{k}"), b([dpt, t, h]), &frame, local(0.5 * dpt) * at(0.0, y, 0.5 * h)));
            }
            objects.push(object("shelf_back".into(), b([t, w, h]), &frame, local(dpt) * at(0.0, 0.0, 0.5 * h)));
            0.5 * w - 0.1
        }
        Kind::Table => {
            let top = round_mm(rng.random_range(0.05..0.3));
            let (lx, ly) = (0.5, 0.8);
            objects.push(object("table_top".into(), b([lx, ly, 0.03]), &frame, local(0.5 * lx) * at(0.0, 0.0, top - 0.015)));
            for (k, (x, y)) in [(0.03, -0.37), (0.03, 0.37), (0.47, -0.37), (0.47, 0.37)].into_iter().enumerate() {
                let leg = ShapeSpec::Cylinder { radius: 0.02, length: top - 0.03 };
                objects.push(object(format!("table_leg{k}"), leg, &frame, local(x) * at(0.0, y, 0.5 * (top - 0.03))));
            }
            for k in 0..3 {
                let s = [
                    round_mm(rng.random_range(0.05..0.1)),
                    round_mm(rng.random_range(0.05..0.1)),
                    round_mm(rng.random_range(0.08..0.25)),
                ];
                let (x, y) = (round_mm(rng.random_range(0.12..0.38)), round_mm(rng.random_range(-0.3..0.3)));
                objects.push(object(format!("table_clutter{k}"), b(s), &frame, local(x) * at(0.0, y, top + 0.5 * s[2])));
            }
            levels.push(top);
            0.3
        }
        Kind::Bin => {
            let stand = round_mm(rng.random_range(0.0..0.2));
            let (l, h, t) = (round_mm(rng.random_range(0.3..0.4)), round_mm(rng.random_range(0.15..0.25)), 0.01);
            let c = local(0.5 * l);
            if stand > 0.0 {
                objects.push(object("bin_stand".into(), b([l, l, stand]), &frame, c * at(0.0, 0.0, 0.5 * stand)));
            }
            objects.push(object("bin_floor".into(), b([l, l, t]), &frame, c * at(0.0, 0.0, stand + 0.5 * t)));
            let wall = |name: &str, s: [f64; 3], x: f64, y: f64| object(name.into(), b(s), &frame, c * at(x, y, stand + 0.5 * h));
            objects.push(wall("bin_near", [t, l, h], -0.5 * l + 0.5 * t, 0.0));
            objects.push(wall("bin_far", [t, l, h], 0.5 * l - 0.5 * t, 0.0));
            objects.push(wall("bin_left", [l - 2.0 * t, t, h], 0.0, 0.5 * l - 0.5 * t));
            objects.push(wall("bin_right", [l - 2.0 * t, t, h], 0.0, -0.5 * l + 0.5 * t));
            levels.extend([stand + t, stand + h, l]);
            0.5 * l - 0.07
        }
        Kind::Cage => {
            // Vertical bars on the front line, two horizontal rails, a roof of bars.
            let gap = round_mm(rng.random_range(0.16..0.22));
            let height = round_mm(rng.random_range(0.7..0.9));
            let rail_low = round_mm(rng.random_range(0.15..0.3));
            let rail_high = rail_low + round_mm(rng.random_range(0.28..0.35));
            let n = 5;
            for k in 0..n {
                let y = (k as f64 - 0.5 * (n - 1) as f64) * gap;
                let bar = ShapeSpec::Cylinder { radius: 0.012, length: height };
                objects.push(object(format!("cage_bar{k}"), bar, &frame, local(0.0) * at(0.0, y, 0.5 * height)));
            }
            let span = (n - 1) as f64 * gap;
            for (k, z) in [rail_low, rail_high].into_iter().enumerate() {
                objects.push(object(format!("cage_rail{k}"), b([0.024, span, 0.024]), &frame, local(0.0) * at(0.0, 0.0, z)));
            }
            objects.push(object("cage_roof".into(), b([0.6, span, 0.024]), &frame, local(0.3) * at(0.0, 0.0, height)));
            levels.extend([rail_low, rail_high, gap]);
            0.5 * span
        }
    };
    Drawn { objects, frame, kind, levels, half_width, front, yaw }
}

/// A drawn tool-centre pose (base frame) reaching into the scene, and its slot: the shelf
/// cell, the cage gap, or the side (y < 0 or ≥ 0) of the table or bin. A slot in `avoid` is
/// not drawn, so a start and a goal sit in different slots.
fn draw_target(d: &Drawn, rng: &mut Xoshiro256PlusPlus, avoid: Option<usize>) -> (Pose, usize) {
    let inward = d.frame.rotation * Vector3::x();
    let down = -Vector3::z();
    let side = match avoid {
        Some(s) => 1 - s.min(1),
        None => rng.random_range(0..2),
    };
    let y = round_mm(rng.random_range(0.0..d.half_width)) * if side == 1 { 1.0 } else { -1.0 };
    let other = |n: usize, rng: &mut Xoshiro256PlusPlus| match avoid {
        Some(a) => (a + 1 + rng.random_range(0..n - 1)) % n,
        None => rng.random_range(0..n),
    };
    let roll = if rng.random_bool(0.5) { 0.0 } else { FRAC_PI_2 };
    // Horizontal approach: tool z inward, tool x down or sideways.
    let horizontal = |roll: f64| {
        let x = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(inward), roll) * down;
        rot_cols(x, inward)
    };
    let vertical = |yaw: f64| {
        let x = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * inward;
        rot_cols(x, down)
    };
    let base = |x: f64, z: f64| d.frame * nalgebra::Point3::new(x, y, z);
    let front = d.front;
    let (p, r, slot) = match d.kind {
        Kind::Shelf => {
            let k = other(d.levels.len() - 1, rng);
            let z = d.levels[k] + round_mm(rng.random_range(0.08..0.12));
            (base(front + round_mm(rng.random_range(0.08..0.18)), z), horizontal(roll), k)
        }
        Kind::Table => {
            let z = d.levels[0] + round_mm(rng.random_range(0.06..0.2));
            (base(front + round_mm(rng.random_range(0.1..0.4)), z), vertical(round_mm(rng.random_range(-1.5..1.5))), side)
        }
        Kind::Bin => {
            let (floor, rim, l) = (d.levels[0], d.levels[1], d.levels[2]);
            let z = round_mm(rng.random_range(floor + 0.04..rim - 0.03));
            let x = front + 0.5 * l + round_mm(rng.random_range(-0.5 * l + 0.07..0.5 * l - 0.07));
            (base(x, z), vertical(round_mm(rng.random_range(-1.5..1.5))), side)
        }
        Kind::Cage => {
            let (low, high, gap) = (d.levels[0], d.levels[1], d.levels[2]);
            // Through a gap between two bars, between the rails.
            let nb = other(4, rng);
            let yy = (nb as f64 - 1.5) * gap;
            let z = round_mm(rng.random_range(low + 0.08..high - 0.08));
            let x = front + round_mm(rng.random_range(0.05..0.15));
            (d.frame * nalgebra::Point3::new(x, yy, z), horizontal(roll), nb)
        }
    };
    let q = UnitQuaternion::from_rotation_matrix(&r);
    (Pose::from_parts(Translation3::from(p.coords), q.to_rotation_matrix()), slot)
}

/// `count` valid open problems for `robot` from `seed` (module docs). Requests name their
/// files as `<suite_dir>/open/` sees them; `suite_dir` must hold the arm's SRDF
/// ([`Arm::srdf`], written by [`super::write_suite`]).
pub fn open_problems(robot: OpenRobot, count: usize, seed: u64, suite_dir: &Path) -> Result<Vec<Request>, SuiteError> {
    let dir = suite_dir.join("open");
    let arm = robot.arm();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ (0x09e1_u64 << (8 * robot as u64)));
    let mut cache = SceneCache::default();
    let kinds = [Kind::Shelf, Kind::Table, Kind::Bin, Kind::Cage];
    let mut out = Vec::with_capacity(count);
    let mut scene_draws = 0;
    while out.len() < count {
        scene_draws += 1;
        if scene_draws > 20 * count + 20 {
            return Err(SuiteError::build(
                robot.as_str(),
                format!("only {} of {count} valid problems in {scene_draws} scenes", out.len()),
            ));
        }
        let kind = kinds[out.len() % kinds.len()];
        let drawn = draw_scene(kind, &mut rng);
        let mut request = Request {
            robot: arm.spec(),
            attached: robot.attached(),
            scene: drawn.objects.clone(),
            start: arm.nominal(),
            goal: arm.nominal(),
            goal_tolerance: 0.01,
            planner: PlannerName::Auto,
            time_limit_s: 5.0,
            seed: 0,
            subgoals: Vec::new(),
        };
        let scene = cache.scene(&resolved(&request), &dir).map_err(|e| SuiteError::build(robot.as_str(), e.to_string()))?;
        let mut checker = ExactChecker::new(&scene);
        let mut ik = ChainIk::new(&scene.chain, IkSettings { max_iterations: 30, max_restarts: 10, ..IkSettings::default() })
            .map_err(|e| SuiteError::build(robot.as_str(), e.to_string()))?;
        // The nominal configuration faces +x; turn its first (vertical) joint to face the scene.
        let mut seed_q = arm.nominal();
        seed_q[0] += drawn.yaw;
        let mut found: Vec<Vec<f64>> = Vec::new();
        let mut start_slot = None;
        for _ in 0..12 {
            if found.len() == 2 {
                break;
            }
            let (tcp, slot) = draw_target(&drawn, &mut rng, start_slot);
            let flange = tcp * at(0.0, 0.0, -robot.tcp_m());
            // The facing seed first, then drawn seeds: a converged solution can still touch
            // the scene, and another branch may not.
            let mut q = vec![0.0; scene.dof()];
            let mut ok = false;
            for attempt in 0..4 {
                let seed: Vec<f64> = if attempt == 0 {
                    seed_q.clone()
                } else {
                    scene.limits.iter().map(|l| rng.random_range(l.lower.max(-PI)..l.upper.min(PI))).collect()
                };
                if ik.solve(&PoseTarget::full(flange), &seed, &mut q).is_ok()
                    && scene.outside_limits(&q).is_none()
                    && checker.first_touch(&q).is_none()
                {
                    ok = true;
                    break;
                }
            }
            if !ok {
                continue;
            }
            // A start and goal far enough apart to be a problem.
            if let Some(s) = found.first() {
                let d = s.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                if d < 0.3 || arm.separated(s, &q) {
                    continue;
                }
            }
            found.push(q.iter().map(|v| (v * 1e9).round() / 1e9).collect());
            start_slot = Some(slot);
        }
        if found.len() < 2 || found.iter().any(|q| checker.first_touch(q).is_some()) {
            continue;
        }
        request.goal = found.pop().unwrap_or_default();
        request.start = found.pop().unwrap_or_default();
        request.seed = out.len() as u64;
        out.push(request);
    }
    Ok(out)
}
