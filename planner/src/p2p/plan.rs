//! Answering requests: checks, the chosen search, exact re-validation, repair, timing.
//!
//! For each request: the scene (cached across a batch), start and goal within limits and
//! free (else `invalid_start` / `invalid_goal` naming the joint or the touching pair, by the
//! exact checker), the search, then every segment of its path re-checked at 0.5° per joint
//! with the exact answer. A segment that fails there (a search checks at its own resolution
//! and with certificates) is repaired by RRT-Connect between its ends at 0.5°, within the
//! remaining time; a path that cannot be repaired is never returned. The path is then timed
//! ([`super::timing`]: shortcut chords and corner blends within 1° of it, every configuration
//! off the checked segments re-checked, stopping at the corners where any touches).
//!
//! **Checkers.** Start and goal are checked with the [`ExactChecker`]'s answer and named by
//! it when they touch; searches, re-validation and timing use
//! [`SphereChecker::with_certificates`], whose answer is the exact checker's at every
//! configuration (tests/p2p_check.rs) at a quarter of its cost: spheres that contain the
//! geometry clear distant pairs, separating axes of the exact shapes prove most near pairs
//! apart, and parry3d decides the rest (exact.rs `shapes_touch`).
//!
//! **`auto`**: the straight line when it is free; else RRT-Connect for at most
//! [`AUTO_RRT_NODES`] tree nodes (open space: milliseconds); else CODES3 for at most
//! [`AUTO_CODES3_EXPANSIONS`] expansions (confined space, where sampling stalls); else
//! RRT-Connect again, on another seed, for the rest of the time (narrow passages that
//! CODES3's heuristics lead past). Budgets in nodes, not time slices, so that the answer does
//! not depend on the machine.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Point3;

use super::check::{CollisionCheck, ExactChecker, ONE_DEGREE, SphereChecker, VALIDATION_STEP, segment_free};
use super::request::{P2pResult, PlannerName, Request, Status};
use super::scene::{Scene, SceneCache};
use super::search::codes3::{self, Codes3Settings, Workspace};
use super::search::fmm::{DistanceField, Occupancy};
use super::search::grid::{self, GridCost};
use super::search::rrt::{self, RrtSettings};
use super::search::{Found, Problem, SearchOutcome};
use super::timing::{TimingError, TimingMethod, time_path_checked};

/// Answers requests, keeping what later requests can reuse: scenes, and distance fields per
/// start and goal.
#[derive(Default)]
pub struct P2pPlanner {
    scenes: SceneCache,
    fields: HashMap<(usize, [u64; 3], [u64; 3]), Arc<DistanceField>>,
    /// CODES3's settings ([`Codes3Settings::ours`] unless a bench sets an ablation).
    pub codes3: Codes3Settings,
    /// RRT-Connect's settings.
    pub rrt: RrtSettings,
}

impl Default for Codes3Settings {
    fn default() -> Self {
        Codes3Settings::ours()
    }
}

/// Tree nodes `auto` gives RRT-Connect before it hands over to CODES3.
pub const AUTO_RRT_NODES: usize = 4000;

/// Expansions `auto` gives CODES3 before RRT-Connect takes the rest of the time.
pub const AUTO_CODES3_EXPANSIONS: usize = 1000;

/// A search's answer before timing.
struct Searched {
    out: SearchOutcome,
    planner: PlannerName,
}

impl P2pPlanner {
    /// A planner with the default settings.
    pub fn new() -> P2pPlanner {
        P2pPlanner::default()
    }

    /// Loads `req`'s scene into the cache (robot, meshes, bodies) without planning, so that
    /// a later [`P2pPlanner::solve`] times only the planning.
    pub fn preload(&mut self, req: &Request, dir: &Path) {
        let _ = self.scenes.scene(req, dir);
    }

    /// Drops the distance fields kept from earlier requests (benchmarks time them anew).
    pub fn forget_fields(&mut self) {
        self.fields.clear();
    }

    /// Answers one request; paths in it are relative to `dir`. Never panics on bad input:
    /// every problem is a status with a reason.
    pub fn solve(&mut self, req: &Request, dir: &Path) -> P2pResult {
        let t0 = Instant::now();
        let mut r = self.solve_inner(req, dir, t0);
        r.planning_time_s = t0.elapsed().as_secs_f64();
        r
    }

    fn solve_inner(&mut self, req: &Request, dir: &Path, t0: Instant) -> P2pResult {
        let fail = |status, reason: String| P2pResult::failed(status, reason, req.planner);
        let scene = match self.scenes.scene(req, dir) {
            Ok(s) => s,
            Err(e) => return fail(Status::InvalidRequest, e.to_string()),
        };
        for (k, sg) in req.subgoals.iter().enumerate() {
            if let Err(e) = scene.check_configuration(&format!("subgoals[{k}]"), sg) {
                return fail(Status::InvalidRequest, e.to_string());
            }
        }
        // One checker for the whole request (its layout is built once): start, goal and
        // subgoals, the search, re-validation and timing. `collision_checks` counts from the
        // search on.
        let mut checker = SphereChecker::with_certificates(&scene);
        for (status, name, q) in [(Status::InvalidStart, "start", &req.start), (Status::InvalidGoal, "goal", &req.goal)] {
            if let Some((joint, v, lo, hi)) = scene.outside_limits(q) {
                return fail(status, format!("{name}: joint '{joint}' at {v} is outside its limits [{lo}, {hi}]"));
            }
            if checker.collides(q) {
                let touch = ExactChecker::new(&scene).first_touch(q);
                let what = touch.map_or("touches (the exact checker names no pair)".to_string(), |t| t.to_string());
                return fail(status, format!("{name}: {what}"));
            }
        }
        for (k, sg) in req.subgoals.iter().enumerate() {
            if scene.outside_limits(sg).is_some() || checker.collides(sg) {
                return fail(Status::InvalidRequest, format!("subgoals[{k}] is outside the limits or in collision"));
            }
        }
        let deadline = t0 + Duration::from_secs_f64(req.time_limit_s);
        let lower: Vec<f64> = scene.limits.iter().map(|l| l.lower).collect();
        let upper: Vec<f64> = scene.limits.iter().map(|l| l.upper).collect();
        let problem = Problem {
            start: &req.start,
            goal: &req.goal,
            goal_tolerance: req.goal_tolerance,
            lower: &lower,
            upper: &upper,
            deadline,
            seed: req.seed,
        };
        let checks_before = checker.checks();
        let searched = self.search(&scene, &mut checker, &problem, req);
        let mut result = P2pResult::failed(Status::NoPath, String::new(), searched.planner);
        result.expanded = searched.out.expanded;
        let notes = searched.out.notes.join("; ");
        let mut path = match searched.out.found {
            Found::Path(p) => p,
            Found::Exhausted => {
                result.reason = format!("the search space was exhausted: no path at the planner's resolution{}", tail(&notes));
                result.collision_checks = checker.checks() - checks_before;
                return result;
            }
            Found::TimedOut => {
                result.status = Status::TimedOut;
                result.reason = format!("no path within {} s{}", req.time_limit_s, tail(&notes));
                result.collision_checks = checker.checks() - checks_before;
                return result;
            }
        };
        // Exact re-validation at 0.5°, repairing what fails.
        let validated = validate_and_repair(&mut checker, &mut path, &problem, &self.rrt);
        result.collision_checks = checker.checks() - checks_before;
        if let Err(k) = validated {
            result.status = if Instant::now() >= deadline { Status::TimedOut } else { Status::NoPath };
            result.reason = format!("segment {k} of the found path failed the exact check and could not be repaired");
            return result;
        }
        // Timing: shortcut chords and blends within 1°, re-checked exactly, falling back to
        // stopping at the corners (on the checked segments) where a blend touches anything.
        let limits = timing_limits(&scene);
        let method = TimingMethod::Shortcut { max_deviation_rad: ONE_DEGREE };
        match time_path_checked(&path, &limits, &scene.joint_names, method, &mut checker, VALIDATION_STEP) {
            Ok((timed, _)) => {
                result.execution_time_s = timed.execution_time_s;
                result.trajectory = Some(timed.trajectory.to_file());
            }
            Err(TimingError::ZeroLength) => {} // start = goal: nothing to move
            Err(e) => {
                result.status = Status::NoPath;
                result.reason = format!("the path could not be timed: {e}");
                return result;
            }
        }
        result.collision_checks = checker.checks() - checks_before;
        result.status = Status::Solved;
        result.reason = notes;
        result.path = path;
        result
    }

    fn search(&mut self, scene: &Arc<Scene>, c: &mut impl CollisionCheck, p: &Problem<'_>, req: &Request) -> Searched {
        let planner = req.planner;
        let mut scratch = Vec::new();
        match planner {
            PlannerName::Auto => {
                if segment_free(c, p.start, p.goal, VALIDATION_STEP, &mut scratch) {
                    let out =
                        SearchOutcome { found: Found::Path(vec![p.start.to_vec(), p.goal.to_vec()]), expanded: 0, notes: vec![] };
                    return Searched { out, planner: PlannerName::Auto };
                }
                let budget = RrtSettings { max_nodes: AUTO_RRT_NODES, ..self.rrt };
                let out = via(c, p, &req.subgoals, |c, leg| rrt::plan(c, leg, &budget));
                if matches!(out.found, Found::Path(_) | Found::TimedOut) {
                    return Searched { out, planner: PlannerName::RrtConnect };
                }
                let mut expanded = out.expanded;
                let settings = Codes3Settings { max_expanded: AUTO_CODES3_EXPANSIONS, ..self.codes3.clone() };
                let mut out = self.codes3_with(&settings, scene, c, p, &req.subgoals);
                out.expanded += expanded;
                out.notes.insert(0, format!("RRT-Connect found nothing in {AUTO_RRT_NODES} nodes"));
                if !matches!(out.found, Found::Exhausted) {
                    return Searched { out, planner: PlannerName::Codes3 };
                }
                expanded = out.expanded;
                let mut notes = out.notes;
                let again = Problem { seed: p.seed.wrapping_add(1), ..p.clone() };
                let mut out = via(c, &again, &req.subgoals, |c, leg| rrt::plan(c, leg, &self.rrt));
                out.expanded += expanded;
                notes.append(&mut out.notes);
                out.notes = notes;
                Searched { out, planner: PlannerName::RrtConnect }
            }
            PlannerName::Codes3 => {
                let settings = self.codes3.clone();
                Searched { out: self.codes3_with(&settings, scene, c, p, &req.subgoals), planner }
            }
            PlannerName::RrtConnect => Searched { out: via(c, p, &req.subgoals, |c, leg| rrt::plan(c, leg, &self.rrt)), planner },
            PlannerName::AraStar => Searched {
                out: via(c, p, &req.subgoals, |c, leg| grid::plan(c, leg, GridCost::Inflated { epsilon: 5.0 })),
                planner,
            },
            PlannerName::Bfs => {
                Searched { out: via(c, p, &req.subgoals, |c, leg| grid::plan(c, leg, GridCost::BestFirst)), planner }
            }
        }
    }

    fn codes3_with(
        &mut self,
        settings: &Codes3Settings,
        scene: &Arc<Scene>,
        c: &mut impl CollisionCheck,
        p: &Problem<'_>,
        subgoals: &[Vec<f64>],
    ) -> SearchOutcome {
        let point = codes3::tool_point(scene);
        let mut legs = vec![p.start.to_vec()];
        legs.extend(subgoals.iter().cloned());
        legs.push(p.goal.to_vec());
        let mut fields = Vec::new();
        for w in legs.windows(2) {
            fields.push(self.field(scene, &point, &w[0], &w[1]));
        }
        let mut k = 0;
        via(c, p, subgoals, |c, leg| {
            let field = &fields[k];
            k += 1;
            let goal_rotation = scene.chain.tip_pose(leg.goal).expect("checked length").rotation;
            let ws = Workspace { scene, tool_point: point, field, goal_rotation };
            codes3::plan(c, leg, settings, &ws)
        })
    }

    /// The distance field toward `goal`'s tool point, over the grid around both tool points
    /// (once per scene, start and goal).
    fn field(&mut self, scene: &Arc<Scene>, point: &nalgebra::Vector3<f64>, start: &[f64], goal: &[f64]) -> Arc<DistanceField> {
        let id = Arc::as_ptr(scene) as usize;
        let x = |q: &[f64]| codes3::tool_pose(scene, point, q).0;
        let (xs, xg) = (x(start), x(goal));
        let bits = |p: &Point3<f64>| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let key = (id, bits(&xs), bits(&xg));
        self.fields
            .entry(key)
            .or_insert_with(|| Arc::new(DistanceField::new(Arc::new(workspace_grid(scene, &[xs, xg])), &xg, Some(&xs))))
            .clone()
    }
}

/// Acceleration a URDF does not give, per unit of its joint's speed limit (1/s): full speed in
/// 0.25 s. URDFs rarely carry acceleration limits (URDF 1.2 `acceleration` is read when
/// present); a stop-to-stop move needs one.
pub const DEFAULT_ACCELERATION_PER_SPEED: f64 = 4.0;

/// The limits the timing uses: the URDF's, with [`DEFAULT_ACCELERATION_PER_SPEED`] where it
/// gives no acceleration.
pub fn timing_limits(scene: &Scene) -> Vec<shared::kinematics::JointLimits> {
    with_default_acceleration(&scene.limits)
}

/// `limits` with [`DEFAULT_ACCELERATION_PER_SPEED`] × speed where no acceleration is given.
pub fn with_default_acceleration(limits: &[shared::kinematics::JointLimits]) -> Vec<shared::kinematics::JointLimits> {
    limits
        .iter()
        .map(|l| {
            let mut l = *l;
            if !l.acceleration.is_finite() && l.velocity.is_finite() {
                l.acceleration = DEFAULT_ACCELERATION_PER_SPEED * l.velocity;
            }
            l
        })
        .collect()
}

/// The occupancy grid of a scene around the given tool points (start and goal): their box,
/// padded by 0.25 m — where a tool travels between them; beyond it, k^w continues as the
/// straight distance to the grid ([`DistanceField::at`]).
fn workspace_grid(scene: &Scene, points: &[Point3<f64>]) -> Occupancy {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let pad = 0.25;
    Occupancy::new(scene, lo.map(|v| v - pad), hi.map(|v| v + pad))
}

/// Runs `leg` over start → subgoals → goal and joins the legs.
fn via<C: CollisionCheck>(
    c: &mut C,
    p: &Problem<'_>,
    subgoals: &[Vec<f64>],
    mut leg: impl FnMut(&mut C, &Problem<'_>) -> SearchOutcome,
) -> SearchOutcome {
    let mut points = vec![p.start.to_vec()];
    points.extend(subgoals.iter().cloned());
    points.push(p.goal.to_vec());
    let mut path = vec![p.start.to_vec()];
    let mut expanded = 0;
    let mut notes = Vec::new();
    let last = points.len() - 2;
    for (k, w) in points.windows(2).enumerate() {
        let tol = if k == last { p.goal_tolerance } else { 0.0 };
        let lp = Problem { start: &w[0], goal: &w[1], goal_tolerance: tol, ..p.clone() };
        let out = leg(c, &lp);
        expanded += out.expanded;
        notes.extend(out.notes);
        match out.found {
            Found::Path(mut lpth) => {
                lpth.remove(0);
                path.extend(lpth);
            }
            other => return SearchOutcome { found: other, expanded, notes },
        }
    }
    SearchOutcome { found: Found::Path(path), expanded, notes }
}

fn tail(notes: &str) -> String {
    if notes.is_empty() { String::new() } else { format!(" ({notes})") }
}

/// Re-checks every segment of `path` exactly at 0.5°; a failing segment is replaced by an
/// RRT-Connect path between its ends (checked at 0.5° by the same checker). Err: the
/// index of a segment that could not be repaired.
fn validate_and_repair(
    exact: &mut impl CollisionCheck,
    path: &mut Vec<Vec<f64>>,
    p: &Problem<'_>,
    rrt_settings: &RrtSettings,
) -> Result<(), usize> {
    let mut scratch = Vec::new();
    let mut k = 0;
    let settings = RrtSettings { step: VALIDATION_STEP, ..*rrt_settings };
    while k + 1 < path.len() {
        if segment_free(exact, &path[k], &path[k + 1], VALIDATION_STEP, &mut scratch) {
            k += 1;
            continue;
        }
        let (a, b) = (path[k].clone(), path[k + 1].clone());
        let leg = Problem { start: &a, goal: &b, goal_tolerance: 0.0, ..p.clone() };
        match rrt::plan(exact, &leg, &settings).found {
            Found::Path(mut fix) => {
                fix.remove(0);
                fix.pop();
                let n = fix.len();
                path.splice(k + 1..k + 1, fix);
                k += n + 1;
            }
            _ => return Err(k),
        }
    }
    Ok(())
}
