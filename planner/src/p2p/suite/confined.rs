//! The confined scenarios of §3.4 (Table 3.1: 1a … 6a): the L tool carried into, inside and
//! out of the six parts, for the UR5 and the iiwa7.
//!
//! **Routes.** A scenario is a route of tool (flange) poses in the part frame: the first pose
//! gives Θ_start (IK from the arm's nominal configuration), the last Θ_goal. A `Cart` leg
//! moves the flange on the straight line (and the rotation on the geodesic) to its pose in
//! steps of at most 5 mm / 2°, each solved by IK seeded with the previous configuration, so
//! the joint path follows the tool route through the openings; a `Joint` leg is one straight
//! joint segment to an IK solution of its pose (used above and beside the part). The dense
//! path is checked with [`path_free`] at [`VALIDATION_STEP`], then shortcut ([`shortcut`]).
//!
//! **Tool poses.** [`down`]: the shank points down (flange z = −z), the foot along
//! (cos ψ, sin ψ, 0); (x, y) is the shank axis, z the flange height. [`side`]: the shank
//! points along +x, the foot along (0, sin φ, −cos φ). With the flange at z, the foot spans
//! z − 0.15 … z − 0.125 and the footprint along the foot is −0.0125 … +0.0675 from the axis.
//!
//! Owns: the scenario definitions and their witnesses. Must not touch: the planners.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use shared::ik::{ChainIk, IkSettings, PoseTarget};
use shared::math::Pose;

use super::{Arm, SuiteError, resolved};
use crate::p2p::check::{CollisionCheck, ExactChecker, VALIDATION_STEP, path_free, segment_free};
use crate::p2p::request::{PlannerName, PoseSpec, Request, SceneObject, ShapeSpec};
use crate::p2p::scene::SceneCache;

/// Where each part sits in the robot's base frame (m): on the table, 0.5 m in front. Part 6
/// is entered horizontally from the side facing the robot, with the flange 0.3 m before the
/// part: it stands at 0.62 m (UR5) or 0.86 m (iiwa7, whose elbow cannot fold closer than
/// ~0.41 m between shoulder and wrist).
pub fn part_origin_m(arm: Arm, part: usize) -> [f64; 3] {
    match (arm, part) {
        (Arm::Ur5, 6) => [0.62, 0.0, 0.0],
        (Arm::Iiwa7, 6) => [0.86, 0.0, 0.0],
        _ => [0.5, 0.0, 0.0],
    }
}

/// The goal tolerance of every scenario (rad, max-norm; ε of §3.2).
pub const GOAL_TOLERANCE_RAD: f64 = 0.01;

/// A leg of a route.
#[derive(Debug, Clone, Copy)]
enum Leg {
    /// Straight flange line to this pose (part frame).
    Cart(Pose),
    /// One straight joint segment to an IK solution of this pose.
    Joint(Pose),
}

/// A scenario's definition.
struct Def {
    name: &'static str,
    part: usize,
    about: &'static str,
    start: Pose,
    legs: Vec<Leg>,
    /// The leg whose end is the human subgoal of §3.3.7 (kept as a witness waypoint).
    subgoal_after_leg: Option<usize>,
}

/// A scenario left out: its name and why.
pub type LeftOut = (String, String);

/// A built scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// `1a` (UR5) or `iiwa7-1a`.
    pub name: String,
    /// What it tests.
    pub about: &'static str,
    /// The request (paths relative to `configs/p2p/confined/`).
    pub request: Request,
    /// The witness path, start first, goal last.
    pub witness: Vec<Vec<f64>>,
    /// The human subgoal (a witness waypoint), for 4e.
    pub subgoal: Option<Vec<f64>>,
    /// Whether the straight joint line start → goal is free at [`VALIDATION_STEP`].
    pub straight_line_free: bool,
}

/// The flange pose with the shank down at axis (x, y), flange height z, foot yaw ψ (deg).
pub fn down(x: f64, y: f64, z: f64, yaw_deg: f64) -> Pose {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    let xa = Vector3::new(c, s, 0.0);
    let za = Vector3::new(0.0, 0.0, -1.0);
    let ya = za.cross(&xa);
    Pose::from_parts(Translation3::new(x, y, z), Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[xa, ya, za])))
}

/// The flange pose with the shank along +x at (y, z), flange at x, foot roll φ (deg; 0 = down).
pub fn side(x: f64, y: f64, z: f64, roll_deg: f64) -> Pose {
    let (s, c) = roll_deg.to_radians().sin_cos();
    let xa = Vector3::new(0.0, s, -c);
    let za = Vector3::new(1.0, 0.0, 0.0);
    let ya = za.cross(&xa);
    Pose::from_parts(Translation3::new(x, y, z), Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[xa, ya, za])))
}

use Leg::{Cart, Joint};

/// Flange heights for a part whose top is at `h`: inside (foot 2–4.5 cm over the floor, the
/// wrist 4 cm over the lid) and above (the foot 4 cm over the top).
fn heights(h: f64) -> (f64, f64) {
    (h + 0.04, h + 0.19)
}

fn defs() -> Vec<Def> {
    let mut d = Vec::new();
    // Part 1: open box, inner walls at ±0.14, top 0.13.
    let (zi, zu) = heights(0.13);
    d.push(Def {
        name: "1a",
        part: 1,
        about: "outside (beside the box, low) -> inside, foot into a corner",
        start: down(0.0, -0.30, 0.20, 0.0),
        legs: vec![
            Cart(down(0.0, -0.30, zu, 0.0)),
            Joint(down(0.0, 0.0, zu, 0.0)),
            Cart(down(0.0, 0.0, zi, 0.0)),
            Cart(down(0.06, 0.06, zi, 45.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "1b",
        part: 1,
        about: "inside, foot at a wall -> outside (beside the box, low)",
        start: down(-0.05, 0.0, zi, 180.0),
        legs: vec![Cart(down(-0.05, 0.0, zu, 180.0)), Joint(down(0.0, 0.30, zu, 0.0)), Cart(down(0.0, 0.30, 0.20, 0.0))],
        subgoal_after_leg: None,
    });
    // Part 2: slot x ±0.0575, y ±0.03 in a lid at 0.13..0.14; inner walls ±0.12.
    let (zi, zu) = heights(0.14);
    d.push(Def {
        name: "2a",
        part: 2,
        about: "outside (above) -> inside, enter along the slot and turn the foot under the lid",
        start: down(-0.0275, 0.0, zu, 0.0),
        legs: vec![Cart(down(-0.0275, 0.0, zi, 0.0)), Cart(down(0.0, 0.0, zi, 90.0))],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "2b",
        part: 2,
        about: "inside -> inside: foot under the lid at +y to under the lid at -x (turn inside)",
        start: down(0.0, 0.0, zi, 90.0),
        legs: vec![Cart(down(-0.035, 0.0, zi, 180.0))],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "2c",
        part: 2,
        about: "inside (foot under the lid at -y) -> outside (beside the box)",
        start: down(0.0, 0.0, zi, -90.0),
        legs: vec![
            Cart(down(-0.0275, 0.0, zi, 0.0)),
            Cart(down(-0.0275, 0.0, zu, 0.0)),
            Joint(down(0.0, -0.30, zu, 0.0)),
            Cart(down(0.0, -0.30, 0.22, 0.0)),
        ],
        subgoal_after_leg: None,
    });
    // Part 3: large hole x ±0.07, y -0.15..0.025 (region A); slot x ±0.0575, y 0.0825..0.1375
    // (region B); partition y 0.04..0.05 with a window x ±0.06 up to z 0.07.
    d.push(Def {
        name: "3a",
        part: 3,
        about: "outside (beside the part, low) -> region A, foot under the lid",
        start: down(0.0, -0.32, 0.22, 90.0),
        legs: vec![
            Cart(down(0.0, -0.32, zu, 90.0)),
            Joint(down(-0.0275, -0.08, zu, 0.0)),
            Cart(down(-0.0275, -0.08, zi, 0.0)),
            Cart(down(0.02, -0.08, zi, 0.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "3b",
        part: 3,
        about: "region A under the large hole -> outside (beside the part)",
        start: down(0.0, -0.06, zi, 180.0),
        legs: vec![Cart(down(0.0, -0.06, zu, 180.0)), Joint(down(0.0, -0.32, zu, 90.0)), Cart(down(0.0, -0.32, 0.22, 90.0))],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "3c",
        part: 3,
        about: "region A (large hole) -> region B (small hole), foot under the lid",
        start: down(0.0, -0.07, zi, -90.0),
        legs: vec![
            Cart(down(0.0, -0.07, zu, -90.0)),
            Joint(down(-0.0275, 0.11, zu, 0.0)),
            Cart(down(-0.0275, 0.11, zi, 0.0)),
            Cart(down(0.02, 0.11, zi, 0.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "3d",
        part: 3,
        about: "region A, foot through the window into B -> region B, foot through the window into A",
        start: down(0.0, 0.0, zi, 90.0),
        legs: vec![
            Cart(down(0.0, -0.07, zi, 90.0)),
            Cart(down(0.0, -0.07, zu, 90.0)),
            Joint(down(-0.0275, 0.11, zu, 0.0)),
            Cart(down(-0.0275, 0.11, zi, 0.0)),
            Cart(down(0.0, 0.11, zi, -90.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "3e",
        part: 3,
        about: "region B, foot through the window -> out of the small hole (beside the part)",
        start: down(0.0, 0.11, zi, -90.0),
        legs: vec![
            Cart(down(-0.0275, 0.11, zi, 0.0)),
            Cart(down(-0.0275, 0.11, zu, 0.0)),
            Joint(down(0.0, 0.32, zu, 0.0)),
            Cart(down(0.0, 0.32, 0.22, 0.0)),
        ],
        subgoal_after_leg: None,
    });
    // Part 4: hole A x ±0.07, y -0.185..-0.09; hole B x ±0.07, y -0.045..0.055; partition AB
    // y -0.07..-0.06 with a 0.015 m slit; partition BC y 0.07..0.08 with a window x ±0.06 up
    // to z 0.07; region C (y 0.08..0.20) has no opening of its own; inner walls x ±0.10.
    d.push(Def {
        name: "4a",
        part: 4,
        about: "outside (above) -> region A",
        start: down(0.0275, -0.14, zu, 180.0),
        legs: vec![Cart(down(0.0275, -0.14, zi, 180.0))],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "4b",
        part: 4,
        about: "region A -> region B, foot under the lid",
        start: down(0.0275, -0.14, zi, 180.0),
        legs: vec![
            Cart(down(0.0275, -0.14, zu, 180.0)),
            Joint(down(-0.0275, 0.0, zu, 0.0)),
            Cart(down(-0.0275, 0.0, zi, 0.0)),
            Cart(down(0.0175, 0.0, zi, 0.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "4c",
        part: 4,
        about: "outside (above) -> region C, reached only through region B's window",
        start: down(-0.0275, -0.02, zu, 0.0),
        legs: vec![Cart(down(-0.0275, -0.02, zi, 0.0)), Cart(down(0.0, -0.02, zi, 90.0)), Cart(down(0.0, 0.03, zi, 90.0))],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "4d",
        part: 4,
        about: "region A -> region C (through B)",
        start: down(0.02, -0.14, zi, 0.0),
        legs: vec![
            Cart(down(-0.0275, -0.14, zi, 0.0)),
            Cart(down(-0.0275, -0.14, zu, 0.0)),
            Joint(down(-0.0275, -0.02, zu, 0.0)),
            Cart(down(-0.0275, -0.02, zi, 0.0)),
            Cart(down(0.0, -0.02, zi, 90.0)),
            Cart(down(0.0, 0.03, zi, 90.0)),
        ],
        subgoal_after_leg: None,
    });
    d.push(Def {
        name: "4e",
        part: 4,
        about: "region A -> region B facing each other across the slit the tool cannot pass: leave and re-enter",
        start: down(0.0, -0.145, zi, 90.0),
        legs: vec![
            Cart(down(0.0275, -0.14, zi, 180.0)),
            Cart(down(0.0275, -0.14, zu, 180.0)),
            Joint(down(-0.0275, 0.0, zu, 0.0)),
            Cart(down(-0.0275, 0.0, zi, 0.0)),
            Cart(down(0.0, 0.015, zi, -90.0)),
        ],
        subgoal_after_leg: Some(1),
    });
    // Part 5: slot x ±0.0575, y ±0.0275 in a lid at 0.11..0.12; inner walls ±0.07.
    let (zi, zu) = heights(0.12);
    let zi = zi + 0.01;
    d.push(Def {
        name: "5a",
        part: 5,
        about: "outside (above) -> inside the small cup, foot turned across the narrow slot",
        start: down(-0.0275, 0.0, zu, 0.0),
        legs: vec![Cart(down(-0.0275, 0.0, zi, 0.0)), Cart(down(0.0, -0.005, zi, 90.0))],
        subgoal_after_leg: None,
    });
    // Part 6: side window y ±0.03, z 0.035..0.145 over the pedestal in the -x wall (x
    // -0.09..-0.08); the shank axis at the window's height centre less 1.25 cm, so the foot
    // (pointing down) clears both window edges by 1.5 cm.
    let zs = super::parts::PART6_PEDESTAL_M + 0.1175;
    d.push(Def {
        name: "6a",
        part: 6,
        about: "outside (in front, foot sideways) -> inside through the side window (foot down), foot rolled sideways inside",
        start: side(-0.32, 0.0, zs, -90.0),
        legs: vec![Cart(side(-0.27, 0.0, zs, 0.0)), Cart(side(-0.105, 0.0, zs, 0.0)), Cart(side(-0.105, 0.0, zs, -90.0))],
        subgoal_after_leg: None,
    });
    d
}

/// The table the parts stand on (top at z = 0) and the part.
fn scene_objects(arm: Arm, part: usize) -> Vec<SceneObject> {
    vec![
        SceneObject {
            name: "table".into(),
            shape: ShapeSpec::Box([0.7, 0.9, 0.04]),
            pose: PoseSpec { xyz: [0.6, 0.0, -0.02], quat_xyzw: [0.0, 0.0, 0.0, 1.0] },
        },
        SceneObject {
            name: format!("part{part}"),
            shape: ShapeSpec::Mesh { path: format!("../parts/part{part}.obj"), scale: [1.0; 3] },
            pose: PoseSpec { xyz: part_origin_m(arm, part), quat_xyzw: [0.0, 0.0, 0.0, 1.0] },
        },
    ]
}

/// The flange pose in the base frame for the tool frame `p` in the part frame.
fn in_base(arm: Arm, part: usize, p: &Pose) -> Pose {
    let mount = Rotation3::from_axis_angle(&Vector3::z_axis(), -arm.tool_mount_rad());
    Pose::from_parts(Translation3::from(Vector3::from(part_origin_m(arm, part))), Rotation3::identity())
        * p
        * Pose::from_parts(Translation3::identity(), mount)
}

/// Drops waypoints of `path` while the segment over them stays free (exponential then binary
/// search for the farthest free waypoint from each kept one); ends are kept.
pub fn shortcut(c: &mut impl CollisionCheck, path: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![path[0].clone()];
    let mut scratch = Vec::new();
    let mut i = 0;
    let n = path.len();
    while i + 1 < n {
        // Largest k with i + k free, found by doubling, then bisecting (i + 1 is free: the
        // dense path was checked).
        let mut good = 1;
        let mut step = 2;
        while i + step < n && segment_free(c, &path[i], &path[i + step], VALIDATION_STEP, &mut scratch) {
            good = step;
            step *= 2;
        }
        let mut bad = step.min(n - i);
        if i + bad == n && segment_free(c, &path[i], &path[n - 1], VALIDATION_STEP, &mut scratch) {
            good = n - 1 - i;
            bad = good + 1;
        }
        while bad - good > 1 {
            let mid = (good + bad) / 2;
            if segment_free(c, &path[i], &path[i + mid], VALIDATION_STEP, &mut scratch) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        i += good;
        out.push(path[i].clone());
    }
    out
}

/// The scenarios for `arm` (UR5: 1a … 6a; iiwa7: the same, named `iiwa7-…`), their mesh
/// paths relative to `dir` (`configs/p2p/confined/`, where the parts are already written
/// under `../parts/`), and the ones left out with why. A UR5 scenario that cannot be built
/// is an error; an iiwa7 one is left out and named (the iiwa7 set is "as many as reach").
pub fn confined_scenarios(arm: Arm, dir: &Path) -> Result<(Vec<Scenario>, Vec<LeftOut>), SuiteError> {
    let mut cache = SceneCache::default();
    let mut out = Vec::new();
    let mut left_out = Vec::new();
    for def in defs() {
        let name = match arm {
            Arm::Ur5 => def.name.to_string(),
            Arm::Iiwa7 => format!("iiwa7-{}", def.name),
        };
        match build(arm, &def, &name, dir, &mut cache) {
            Ok(s) => out.push(s),
            Err(SuiteError::Build { name, reason }) if arm == Arm::Iiwa7 => left_out.push((name, reason)),
            Err(e) => return Err(e),
        }
    }
    Ok((out, left_out))
}

/// Moves each revolute joint of `q` by whole turns to within π of `near` where its limits
/// allow (the same pose; UR5 joints span ±2π): keeps routes away from the limits and joint
/// legs short.
fn wrap_near(q: &mut [f64], near: &[f64], limits: &[shared::kinematics::JointLimits]) {
    use core::f64::consts::{PI, TAU};
    for ((v, n), l) in q.iter_mut().zip(near).zip(limits) {
        let w = *v - TAU * ((*v - n + PI) / TAU).floor();
        if l.contains(w, 0.0) {
            *v = w;
        }
    }
}

fn build(arm: Arm, def: &Def, name: &str, dir: &Path, cache: &mut SceneCache) -> Result<Scenario, SuiteError> {
    let fail = |r: String| SuiteError::build(name, r);
    let mut request = Request {
        robot: arm.spec(),
        attached: arm.tool(),
        scene: scene_objects(arm, def.part),
        start: arm.nominal(),
        goal: arm.nominal(),
        goal_tolerance: GOAL_TOLERANCE_RAD,
        planner: PlannerName::Auto,
        time_limit_s: 5.0,
        seed: 0,
        subgoals: Vec::new(),
    };
    let scene = cache.scene(&resolved(&request), dir).map_err(|e| fail(e.to_string()))?;
    let mut checker = ExactChecker::new(&scene);
    let chain = &scene.chain;
    let mut ik_far =
        ChainIk::new(chain, IkSettings { max_iterations: 40, ..IkSettings::default() }).map_err(|e| fail(e.to_string()))?;
    // Route steps need the pose to well under the clearances, not to 1e-9: 1 µm / 10 µrad.
    let near = IkSettings {
        max_iterations: 60,
        max_restarts: 0,
        tol_position_m: 1e-6,
        tol_orientation_rad: 1e-5,
        ..IkSettings::default()
    };
    let mut ik_near = ChainIk::new(chain, near).map_err(|e| fail(e.to_string()))?;
    let n = chain.dof();

    let mut q = vec![0.0; n];
    // The branch nearest the nominal configuration first; any branch if that fails.
    let start_target = PoseTarget::full(in_base(arm, def.part, &def.start));
    if ik_near.solve(&start_target, &arm.nominal(), &mut q).is_err() {
        ik_far.solve(&start_target, &arm.nominal(), &mut q).map_err(|e| fail(format!("start pose: IK: {e}")))?;
    }
    wrap_near(&mut q, &arm.nominal(), &scene.limits);
    if let Some(t) = checker.first_touch(&q) {
        return Err(fail(format!("start configuration {q:?}: {t}")));
    }
    let mut dense = vec![q.clone()];
    // Which leg produced each dense waypoint (the start: none).
    let mut leg_of = vec![usize::MAX];
    let mut subgoal_index = None;
    let mut pose = def.start;
    for (li, leg) in def.legs.iter().enumerate() {
        match *leg {
            Cart(to) => {
                let (p0, p1) = (pose.translation.vector, to.translation.vector);
                let (r0, r1) =
                    (UnitQuaternion::from_rotation_matrix(&pose.rotation), UnitQuaternion::from_rotation_matrix(&to.rotation));
                let steps = (((p1 - p0).norm() / 0.005).ceil() as usize)
                    .max((r0.angle_to(&r1) / 2f64.to_radians()).ceil() as usize)
                    .max(1);
                for k in 1..=steps {
                    let t = k as f64 / steps as f64;
                    let r = r0.slerp(&r1, t);
                    let p = Pose::from_parts(Translation3::from(p0.lerp(&p1, t)), r.to_rotation_matrix());
                    let mut next = vec![0.0; n];
                    ik_near
                        .solve(&PoseTarget::full(in_base(arm, def.part, &p)), &q, &mut next)
                        .map_err(|e| fail(format!("leg {li} step {k}/{steps} from {q:?}: IK: {e}")))?;
                    let jump = q.iter().zip(&next).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    if jump > 0.2 {
                        return Err(fail(format!("leg {li} step {k}/{steps}: IK jumped {jump:.3} rad")));
                    }
                    q = next;
                    dense.push(q.clone());
                    leg_of.push(li);
                }
            }
            Joint(to) => {
                let mut next = vec![0.0; n];
                ik_far
                    .solve(&PoseTarget::full(in_base(arm, def.part, &to)), &q, &mut next)
                    .map_err(|e| fail(format!("leg {li}: IK: {e}")))?;
                wrap_near(&mut next, &arm.nominal(), &scene.limits);
                q = next;
                dense.push(q.clone());
                leg_of.push(li);
            }
        }
        pose = match *leg {
            Cart(p) | Joint(p) => p,
        };
        if def.subgoal_after_leg == Some(li) {
            subgoal_index = Some(dense.len() - 1);
        }
    }
    if let Some(i) = path_free(&mut checker, &dense, VALIDATION_STEP) {
        let touch = (0..=20).find_map(|k| {
            let t = k as f64 / 20.0;
            let m: Vec<f64> = dense[i].iter().zip(&dense[i + 1]).map(|(a, b)| a + t * (b - a)).collect();
            checker.first_touch(&m)
        });
        return Err(fail(format!(
            "the designed route is blocked in leg {} (waypoint {i} of {}): {}",
            leg_of[i + 1],
            dense.len(),
            touch.map_or("between checked points".into(), |t| t.to_string())
        )));
    }
    let (witness, subgoal) = match subgoal_index {
        Some(s) => {
            let mut w = shortcut(&mut checker, &dense[..=s]);
            w.pop();
            w.extend(shortcut(&mut checker, &dense[s..]));
            (w, Some(dense[s].clone()))
        }
        None => (shortcut(&mut checker, &dense), None),
    };
    if let Some(i) = path_free(&mut checker, &witness, VALIDATION_STEP) {
        return Err(fail(format!("the shortcut witness is blocked at segment {i} (a bug in shortcut)")));
    }
    let goal = witness.last().cloned().unwrap_or_default();
    if let Some(t) = checker.first_touch(&goal) {
        return Err(fail(format!("goal configuration: {t}")));
    }
    request.start = witness[0].clone();
    request.goal = goal;
    let mut scratch = Vec::new();
    let straight_line_free = segment_free(&mut checker, &request.start, &request.goal, VALIDATION_STEP, &mut scratch);
    Ok(Scenario { name: name.to_string(), about: def.about, request, witness, subgoal, straight_line_free })
}
