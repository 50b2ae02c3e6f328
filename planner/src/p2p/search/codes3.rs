//! CODES3, context-dependent search strategy switching (chapter 3, Algorithm 1 — printed
//! "Alg. 11"; §3.3.3–3.3.9).
//!
//! **Costs (§3.3.3–3.3.4).** g(n) = g(parent) + ‖Θ_n − Θ_parent‖∞ / v, k^c(n) =
//! ‖Θ_n − Θ_goal‖∞ / v, k^w(n) = w^{k,w}_1·FMM(x_n) + w^{k,w}_2·Q(n) with FMM the
//! fast-marching distance of the tool point x_n to the goal's ([`super::fmm`]) and
//! Q(n) = 2·acos|q_n·q_goal| the tool's angle to the goal orientation; each guiding heuristic
//! h_i = w1·g + w2·k^c + w3·k^w (+ w4·l in bottlenecks) orders its own priority queue, and
//! every child is pushed into all of them (lines 24–27).
//!
//! **Switching (§3.3.5, SelectGH).** The search starts with the heuristic suited to the
//! congestion around the start (workspace-guided inside a part, configuration-guided in the
//! open) and moves to the next one when the mean decrease of the current h over the last
//! `history` expanded nodes falls below ε_h.
//!
//! **Congestion (RandomSampling, line 15).** Around each expanded node, `samples`
//! configurations drawn uniformly within ±σ per joint from a stream seeded by the request and
//! the node, checked for collision: the free fraction φ, and the principal spread of the free
//! samples per joint and of their tool points per workspace axis (the diagonal of their
//! covariance against that of all samples: the PCA's scale along the coordinate axes). The
//! chapter runs this in a parallel thread; here it runs inline on the same seeded stream, so a
//! search is reproducible — the same numbers a thread would deliver, without the race.
//!
//! **Primitives (§3.3.8, SelectMP).** P^c moves one joint by ±δ, δ ∈ [1°, 20°]; P^w moves the
//! tool point by ±δ along a base axis (δ ∈ [0.01, 0.15] m) or turns the tool about a base axis
//! through the tool point (±[1°, 20°]), through IK seeded at the node. The set is chosen by
//! congestion (P^c in bottlenecks, P^w near obstacles, P^c in the open) and by history (a set
//! whose recent children did not lower h gives way to the other); each primitive's length is
//! the largest free one found by binary search between δ_min and a δ_max scaled by the free
//! spread in its direction.
//!
//! **Diversity (§3.3.6).** In a bottleneck (the largest mean decrease over all heuristics
//! below ε_l) a popped node is expanded only if h + w4·l < h(previous expanded node), l the
//! normalised joint distance to that node (w4 < 0); pruned nodes wait in a reserve that is
//! used when the queues run dry, so pruning never makes a solvable problem unsolvable.
//!
//! **Backtracking (§3.3.9, GetParentByBT).** A child connects to the farthest of the current
//! node's first `backtrack` ancestors with a free straight segment, which never increases g.
//!
//! **Goal.** A node reaches the goal when it is within ε of it, or within the longest
//! primitive (20° in max-norm) with a free straight segment to it (a final primitive onto the
//! goal). **Human aid (§3.7).** Subgoals given by the caller split the search into legs
//! (`p2p::plan`); a search that stalls (every heuristic's mean change below ε_human,h and the
//! joint change below ε_human,j) says so in its notes, so a caller knows a subgoal would help.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use nalgebra::{Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shared::ik::{ChainIk, IkSettings, PoseTarget};
use shared::math::Pose;

use super::fmm::DistanceField;
use super::{Found, Problem, SearchOutcome, free, max_norm, shortcut};
use crate::p2p::check::{CollisionCheck, ONE_DEGREE};
use crate::p2p::scene::Scene;

/// Weights of one guiding heuristic h = w1·g + w2·k^c + w3·k^w.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// On g.
    pub g: f64,
    /// On k^c.
    pub kc: f64,
    /// On k^w.
    pub kw: f64,
}

/// Which primitive sets the search may use (Table 3.2's M1 uses P^w only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrimitiveSets {
    /// Workspace primitives only.
    Workspace,
    /// Both, chosen per node.
    Hybrid,
}

/// CODES3's settings; [`Codes3Settings::m4`] is the full method, `m1`–`m3` the ablation of
/// Table 3.2.
#[derive(Debug, Clone, PartialEq)]
pub struct Codes3Settings {
    /// The guiding heuristics (GH), in switching order.
    pub heuristics: Vec<Weights>,
    /// Primitive sets.
    pub primitives: PrimitiveSets,
    /// w4 < 0 turns diversity pruning on (0: off).
    pub w4: f64,
    /// Ancestors tried by backtracking (0: off; the chapter used 1).
    pub backtrack: usize,
    /// Nodes in the history window (n of §3.3.5).
    pub history: usize,
    /// ε_h: the mean decrease of h per node below which the heuristic is switched.
    pub eps_h: f64,
    /// ε_l: the mean decrease below which the region is a bottleneck.
    pub eps_l: f64,
    /// Congestion samples per expanded node.
    pub samples: usize,
    /// Their half-width per joint (rad).
    pub sample_radius: f64,
    /// Joint speed v of g and k^c (rad/s; the chapter's 1).
    pub speed: f64,
    /// Tool-point speed that turns FMM metres into seconds (w^{k,w}_1 = 1/this).
    pub tool_speed_m_s: f64,
    /// Weight of Q (w^{k,w}_2, s/rad).
    pub q_weight: f64,
    /// Collision resolution of the search's segments (per joint).
    pub step: f64,
    /// Random shortcut attempts on the found path (0: the path as searched).
    pub shortcut_rounds: usize,
    /// Add a goal-directed primitive to each set: a joint move along Θ_goal − Θ (P^c) and a
    /// tool move toward the goal's tool pose (P^w), scaled like the others. Not in the
    /// chapter (off in M1–M4); on in [`Codes3Settings::ours`].
    pub goal_primitives: bool,
    /// Expansions at most, then `Exhausted` with a note (`usize::MAX`: the time limit only).
    pub max_expanded: usize,
}

impl Codes3Settings {
    /// The full method (M4) with the chapter's constants (§3.4): ε_h = 0.01, v = 1 rad/s,
    /// backtracking to the immediate parent; plus a shortcut pass on the result.
    pub fn m4() -> Codes3Settings {
        Codes3Settings {
            heuristics: vec![
                Weights { g: 0.0, kc: 1.0, kw: 1.0 },
                Weights { g: 0.0, kc: 0.25, kw: 1.0 },
                Weights { g: 0.0, kc: 1.0, kw: 0.25 },
            ],
            primitives: PrimitiveSets::Hybrid,
            w4: -0.5,
            backtrack: 1,
            history: 8,
            eps_h: 0.01,
            eps_l: 0.005,
            samples: 16,
            sample_radius: 0.2,
            speed: 1.0,
            tool_speed_m_s: 0.5,
            q_weight: 0.5,
            step: ONE_DEGREE,
            shortcut_rounds: 64,
            goal_primitives: false,
            max_expanded: usize::MAX,
        }
    }

    /// The default: M4 with the goal-directed primitives (measured in BENCHMARKS.md against
    /// M4 as the chapter describes it).
    pub fn ours() -> Codes3Settings {
        Codes3Settings { goal_primitives: true, ..Codes3Settings::m4() }
    }

    /// M1: workspace primitives, h = k^w only.
    pub fn m1() -> Codes3Settings {
        Codes3Settings {
            heuristics: vec![Weights { g: 0.0, kc: 0.0, kw: 1.0 }],
            primitives: PrimitiveSets::Workspace,
            w4: 0.0,
            backtrack: 0,
            shortcut_rounds: 0,
            ..Codes3Settings::m4()
        }
    }

    /// M2: hybrid primitives, h = k^c + k^w.
    pub fn m2() -> Codes3Settings {
        Codes3Settings {
            heuristics: vec![Weights { g: 0.0, kc: 1.0, kw: 1.0 }],
            primitives: PrimitiveSets::Hybrid,
            ..Codes3Settings::m1()
        }
    }

    /// M3: M2 with diversity pruning.
    pub fn m3() -> Codes3Settings {
        Codes3Settings { w4: -0.5, ..Codes3Settings::m2() }
    }
}

/// What k^w needs: the tool point on the tip link, the goal's distance field and orientation.
pub struct Workspace<'a> {
    /// The scene (chain, bodies).
    pub scene: &'a Scene,
    /// The tool point in the tip link's frame.
    pub tool_point: Vector3<f64>,
    /// FMM distance to the goal's tool point.
    pub field: &'a DistanceField,
    /// The tip's orientation at the goal.
    pub goal_rotation: Rotation3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    h: f64,
    seq: u64,
    node: u32,
}

impl Eq for Key {}

impl Ord for Key {
    fn cmp(&self, o: &Self) -> Ordering {
        o.h.total_cmp(&self.h).then(o.seq.cmp(&self.seq))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

struct Node {
    parent: u32,
    g: f64,
    kc: f64,
    kw: f64,
}

struct Congestion {
    free_fraction: f64,
    /// Free spread per joint, 0–1.
    joint_room: Vec<f64>,
    /// Free spread of the tool point per base axis, 0–1.
    work_room: [f64; 3],
}

struct Search<'a, 'w, C: CollisionCheck> {
    c: &'a mut C,
    p: &'a Problem<'a>,
    s: &'a Codes3Settings,
    ws: &'a Workspace<'w>,
    ik: ChainIk<'w>,
    q: Vec<f64>,
    nodes: Vec<Node>,
    scratch: Vec<f64>,
    rng: Xoshiro256PlusPlus,
}

impl<C: CollisionCheck> Search<'_, '_, C> {
    fn q(&self, i: usize) -> &[f64] {
        let n = self.p.dof();
        &self.q[i * n..(i + 1) * n]
    }

    fn tool(&self, q: &[f64]) -> (Point3<f64>, Rotation3<f64>) {
        let t = self.ws.scene.chain.tip_pose(q).expect("configuration of the chain's length");
        (t * Point3::from(self.ws.tool_point), t.rotation)
    }

    fn costs(&self, q: &[f64]) -> (f64, f64) {
        let kc = max_norm(q, self.p.goal) / self.s.speed;
        let (x, r) = self.tool(q);
        let fmm = self.ws.field.at(&x);
        let fmm = if fmm.is_finite() { fmm } else { 10.0 }; // cut off: far, not impossible
        let qa = (r.transpose() * self.ws.goal_rotation).angle();
        let kw = fmm / self.s.tool_speed_m_s + self.s.q_weight * qa;
        (kc, kw)
    }

    fn h(&self, w: &Weights, n: &Node) -> f64 {
        w.g * n.g + w.kc * n.kc + w.kw * n.kw
    }

    fn congestion(&mut self, node: usize) -> Congestion {
        let n = self.p.dof();
        let r = self.s.sample_radius;
        let base = self.q(node).to_vec();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.p.seed ^ (node as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut free_q: Vec<Vec<f64>> = Vec::new();
        let mut all_x: Vec<Point3<f64>> = Vec::new();
        let mut free_x: Vec<Point3<f64>> = Vec::new();
        let mut s = vec![0.0; n];
        for _ in 0..self.s.samples {
            for ((v, b), (l, u)) in s.iter_mut().zip(&base).zip(self.p.lower.iter().zip(self.p.upper)) {
                *v = (b + rng.random_range(-r..=r)).clamp(*l, *u);
            }
            let x = self.tool(&s).0;
            all_x.push(x);
            if !self.c.collides(&s) {
                free_q.push(s.clone());
                free_x.push(x);
            }
        }
        let phi = free_q.len() as f64 / self.s.samples.max(1) as f64;
        // Variance of a uniform on ±r is r²/3: the room is the free samples' spread against it.
        let joint_room = (0..n)
            .map(|j| {
                if free_q.len() < 2 {
                    return 0.0;
                }
                let m = free_q.iter().map(|q| q[j]).sum::<f64>() / free_q.len() as f64;
                let var = free_q.iter().map(|q| (q[j] - m).powi(2)).sum::<f64>() / free_q.len() as f64;
                (var / (r * r / 3.0)).sqrt().min(1.0)
            })
            .collect();
        let spread = |pts: &[Point3<f64>], k: usize| {
            if pts.len() < 2 {
                return 0.0;
            }
            let m = pts.iter().map(|p| p[k]).sum::<f64>() / pts.len() as f64;
            pts.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / pts.len() as f64
        };
        let work_room = [0, 1, 2].map(|k| {
            let all = spread(&all_x, k);
            if all <= 0.0 { 0.0 } else { (spread(&free_x, k) / all).sqrt().min(1.0) * phi.sqrt() }
        });
        Congestion { free_fraction: phi, joint_room, work_room }
    }

    /// The largest free δ in [lo, hi] along `dir` from `from` (binary search, 4 halvings),
    /// written to `out`.
    fn scaled(&mut self, from: &[f64], dir: &[f64], lo: f64, hi: f64, out: &mut Vec<f64>) -> bool {
        let try_at = |this: &mut Self, d: f64, out: &mut Vec<f64>| {
            out.clear();
            out.extend(from.iter().zip(dir).map(|(a, v)| a + d * v));
            this.p.within_limits(out) && {
                let mut scratch = std::mem::take(&mut this.scratch);
                let ok = free(this.c, from, out, this.s.step, &mut scratch);
                this.scratch = scratch;
                ok
            }
        };
        if try_at(self, hi, out) {
            return true;
        }
        if hi <= lo || !try_at(self, lo, out) {
            return false;
        }
        let (mut good, mut bad) = (lo, hi);
        for _ in 0..4 {
            let mid = 0.5 * (good + bad);
            if try_at(self, mid, out) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        try_at(self, good, out)
    }

    /// Children by P^c: each joint ±δ_j.
    fn joint_children(&mut self, node: usize, col: &Congestion, out: &mut Vec<Vec<f64>>) {
        let n = self.p.dof();
        let from = self.q(node).to_vec();
        let (lo, hi) = (ONE_DEGREE, 20.0 * ONE_DEGREE);
        let mut dir = vec![0.0; n];
        let mut child = Vec::with_capacity(n);
        for j in 0..n {
            let top = lo + (hi - lo) * col.joint_room[j].max(0.25) * col.free_fraction.max(0.25);
            for sign in [-1.0, 1.0] {
                dir.fill(0.0);
                dir[j] = sign;
                if self.scaled(&from, &dir, lo, top, &mut child) {
                    out.push(child.clone());
                }
            }
        }
        if self.s.goal_primitives {
            let d = max_norm(self.p.goal, &from);
            if d > 1e-9 {
                for ((v, g), a) in dir.iter_mut().zip(self.p.goal).zip(&from) {
                    *v = (g - a) / d;
                }
                if self.scaled(&from, &dir, lo.min(d), hi.min(d), &mut child) {
                    out.push(child.clone());
                }
            }
        }
    }

    /// Children by P^w: the tool point ±δ along x, y, z, and turns ±δ about x, y, z.
    fn work_children(&mut self, node: usize, col: &Congestion, out: &mut Vec<Vec<f64>>) {
        let n = self.p.dof();
        let from = self.q(node).to_vec();
        let (x, r) = self.tool(&from);
        let mut target_q = vec![0.0; n];
        let mut dir = vec![0.0; n];
        let mut child = Vec::with_capacity(n);
        let axes = if self.s.goal_primitives { 7 } else { 6 };
        for axis in 0..axes {
            if axis == 6 {
                // Toward the goal's tool pose: up to 0.15 m and 20° along the straight blend.
                let (xg, rg) = self.tool(self.p.goal);
                let dx = xg - x;
                let rel = r.transpose() * rg;
                let ang = rel.angle();
                let f = (0.15 / dx.norm().max(1e-9)).min((20.0 * ONE_DEGREE) / ang.max(1e-9)).min(1.0);
                let pose = Pose::from_parts(
                    Translation3::from(x.coords + f * dx),
                    r * Rotation3::from_scaled_axis(rel.scaled_axis() * f),
                );
                if let Ok(rep) = self.ik.solve(&PoseTarget::full(pose), &from, &mut target_q)
                    && rep.position_error_m <= 1e-4
                    && rep.orientation_error_rad <= 1e-3
                {
                    let span = max_norm(&from, &target_q);
                    if (1e-9..=0.6).contains(&span) {
                        for ((d, a), b) in dir.iter_mut().zip(&from).zip(&target_q) {
                            *d = (b - a) / span;
                        }
                        if self.scaled(&from, &dir, span * 0.1, span, &mut child) {
                            out.push(child.clone());
                        }
                    }
                }
                continue;
            }
            let (lo, hi) = if axis < 3 {
                (0.01, 0.01 + (0.15 - 0.01) * col.work_room[axis].max(0.2))
            } else {
                (ONE_DEGREE, ONE_DEGREE + 19.0 * ONE_DEGREE * col.free_fraction.max(0.25))
            };
            for sign in [-1.0, 1.0] {
                let mut e = Vector3::zeros();
                e[axis % 3] = sign;
                let pose = if axis < 3 {
                    Pose::from_parts(Translation3::from(x.coords + hi * e), r)
                } else {
                    let turn = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(e), hi);
                    Pose::from_parts(Translation3::from(x.coords), turn * r)
                };
                let Ok(rep) = self.ik.solve(&PoseTarget::full(pose), &from, &mut target_q) else { continue };
                if rep.position_error_m > 1e-4 || rep.orientation_error_rad > 1e-3 {
                    continue;
                }
                let span = max_norm(&from, &target_q);
                // A workspace step that needs a large joint jump is a branch flip: not a primitive.
                if !(1e-9..=0.6).contains(&span) {
                    continue;
                }
                for ((d, a), b) in dir.iter_mut().zip(&from).zip(&target_q) {
                    *d = (b - a) / span;
                }
                // Along the joint-space chord to the IK solution, scaled by binary search.
                if self.scaled(&from, &dir, span * lo / hi, span, &mut child) {
                    out.push(child.clone());
                }
            }
        }
    }

    /// GetParentByBT: the farthest of the first `backtrack` ancestors of `node` that sees `child`.
    fn parent_by_bt(&mut self, node: usize, child: &[f64]) -> usize {
        let mut chain = vec![node];
        let mut i = node;
        for _ in 0..self.s.backtrack {
            let p = self.nodes[i].parent;
            if p == u32::MAX {
                break;
            }
            i = p as usize;
            chain.push(i);
        }
        for &a in chain.iter().rev() {
            if a == node {
                return node;
            }
            let qa = self.q(a).to_vec();
            let mut scratch = std::mem::take(&mut self.scratch);
            let ok = free(self.c, &qa, child, self.s.step, &mut scratch);
            self.scratch = scratch;
            if ok {
                return a;
            }
        }
        node
    }

    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.q(i).to_vec()];
        while self.nodes[i].parent != u32::MAX {
            i = self.nodes[i].parent as usize;
            out.push(self.q(i).to_vec());
        }
        out.reverse();
        out
    }
}

/// Resolution of CLOSED (Algorithm 1) per joint: the chapter's 1°. (A quarter degree, so
/// that 1 cm workspace steps spread over several joints are not merged with their parent,
/// solved nothing more on the confined suite and cost a validation failure on 3e.)
const KEY_RESOLUTION: f64 = ONE_DEGREE;

/// Joint-space key of a configuration (CLOSED of Algorithm 1).
fn key(q: &[f64]) -> Vec<i32> {
    q.iter().map(|v| (v / KEY_RESOLUTION).round() as i32).collect()
}

/// Plans with CODES3 (module docs).
pub fn plan(c: &mut impl CollisionCheck, p: &Problem<'_>, s: &Codes3Settings, ws: &Workspace<'_>) -> SearchOutcome {
    let chain = &ws.scene.chain;
    let ik_settings = IkSettings {
        max_iterations: 12,
        max_restarts: 0,
        tol_position_m: 1e-6,
        tol_orientation_rad: 1e-6,
        ..IkSettings::default()
    };
    let ik = ChainIk::new(chain, ik_settings).expect("default IK settings are valid").with_frame(chain.tip(), ws.tool_point);
    let mut st = Search {
        c,
        p,
        s,
        ws,
        ik,
        q: p.start.to_vec(),
        nodes: Vec::new(),
        scratch: Vec::new(),
        rng: Xoshiro256PlusPlus::seed_from_u64(p.seed ^ 0x636f_6465_7333), // "codes3"
    };
    let (kc, kw) = st.costs(p.start);
    st.nodes.push(Node { parent: u32::MAX, g: 0.0, kc, kw });
    let m = s.heuristics.len().max(1);
    let mut queues: Vec<BinaryHeap<Key>> = (0..m).map(|_| BinaryHeap::new()).collect();
    let mut seq = 0u64;
    for (i, w) in s.heuristics.iter().enumerate() {
        queues[i].push(Key { h: st.h(w, &st.nodes[0]), seq, node: 0 });
    }
    let mut closed: HashSet<Vec<i32>> = HashSet::new();
    let mut reserve: Vec<u32> = Vec::new();
    // HIST: (node, h under each heuristic) of the last expanded nodes.
    let mut hist: Vec<(u32, Vec<f64>)> = Vec::new();
    let start_col = st.congestion(0);
    let mut gh = if start_col.free_fraction < 0.75 && m > 1 { 1 } else { 0 };
    let mut since_switch = 0usize;
    let mut prev: Option<(u32, f64)> = None;
    let mut set_score = [0.0f64, 0.0]; // recent success of P^c, P^w
    let mut expanded = 0u64;
    let mut notes = Vec::new();
    let mut stalled_noted = false;
    // The final primitive onto the goal: as long as the longest joint primitive (the chapter),
    // or any free straight segment within 1.2 rad with the goal-directed primitives.
    let goal_reach = if s.goal_primitives { 1.2 } else { 20.0 * ONE_DEGREE };
    let mut children: Vec<Vec<f64>> = Vec::new();
    let mut scratch = Vec::new();
    loop {
        if expanded.is_multiple_of(8) && p.out_of_time() {
            return SearchOutcome { found: Found::TimedOut, expanded, notes };
        }
        if expanded as usize >= s.max_expanded {
            notes.push(format!("stopped at its budget of {} expansions", s.max_expanded));
            return SearchOutcome { found: Found::Exhausted, expanded, notes };
        }
        // GetNextBestNode from PQ_gh (the reserve when every queue is dry).
        let popped = queues[gh]
            .pop()
            .map(|k| k.node)
            .or_else(|| (0..m).find_map(|i| queues[i].pop().map(|k| k.node)).or_else(|| reserve.pop()));
        let Some(node) = popped else {
            return SearchOutcome { found: Found::Exhausted, expanded, notes };
        };
        let ni = node as usize;
        let qn = st.q(ni).to_vec();
        let kq = key(&qn);
        if closed.contains(&kq) {
            continue;
        }
        let hs: Vec<f64> = s.heuristics.iter().map(|w| st.h(w, &st.nodes[ni])).collect();
        // Mean decrease of each h over HIST.
        let mean_change = |hist: &[(u32, Vec<f64>)], i: usize| {
            if hist.len() < 2 {
                return f64::INFINITY;
            }
            (hist[0].1[i] - hist[hist.len() - 1].1[i]) / (hist.len() - 1) as f64
        };
        let full = hist.len() >= s.history;
        let bottleneck = full && (0..m).map(|i| mean_change(&hist, i)).fold(f64::NEG_INFINITY, f64::max) < s.eps_l;
        // Diversity (§3.3.6): in a bottleneck, expand only nodes that differ enough.
        if s.w4 < 0.0
            && bottleneck
            && let Some((pn, ph)) = prev
        {
            let l = (max_norm(&qn, st.q(pn as usize)) / (20.0 * ONE_DEGREE)).min(1.0);
            if hs[gh] + s.w4 * l >= ph {
                reserve.push(node);
                // Without a chance to expand, the pruned node's h would never lower the
                // reference: decay it so the search keeps moving.
                prev = Some((pn, ph + 0.5 * s.eps_l));
                continue;
            }
        }
        // ReachedGoal: within ε, or a free final primitive onto the goal.
        let dg = max_norm(&qn, p.goal);
        if dg <= p.goal_tolerance || (dg <= goal_reach && free(st.c, &qn, p.goal, s.step, &mut scratch)) {
            let mut path = st.path_to(ni);
            if dg > 0.0 {
                path.push(p.goal.to_vec());
            }
            if s.shortcut_rounds > 0 {
                let mut rng = std::mem::replace(&mut st.rng, Xoshiro256PlusPlus::seed_from_u64(0));
                shortcut(st.c, &mut path, s.step, s.shortcut_rounds, &mut rng, p);
            }
            return SearchOutcome { found: Found::Path(path), expanded: expanded + 1, notes };
        }
        closed.insert(kq);
        expanded += 1;
        hist.push((node, hs.clone()));
        if hist.len() > s.history {
            hist.remove(0);
        }
        prev = Some((node, hs[gh]));
        // SelectGH: switch when the current heuristic stops making progress.
        since_switch += 1;
        if m > 1 && hist.len() >= s.history && since_switch >= s.history && mean_change(&hist, gh) < s.eps_h {
            gh = (gh + 1) % m;
            since_switch = 0;
        }
        // Human aid (§3.7): every heuristic flat and the joints barely moving.
        if !stalled_noted && hist.len() >= s.history {
            let flat = (0..m).all(|i| mean_change(&hist, i).abs() < s.eps_h * 0.1);
            let moved = max_norm(&qn, st.q(hist[0].0 as usize));
            if flat && moved < 2.0 * ONE_DEGREE && expanded > 200 {
                notes.push(format!("search stalled after {expanded} expansions: a subgoal (§3.7) would help"));
                stalled_noted = true;
            }
        }
        // RandomSampling, SelectMP, Expand.
        let col = st.congestion(ni);
        let use_joint = match s.primitives {
            PrimitiveSets::Workspace => false,
            PrimitiveSets::Hybrid => {
                let by_context = bottleneck || col.free_fraction > 0.9;
                // History overrides context when the other set has been clearly better lately.
                if by_context { set_score[0] + 0.2 >= set_score[1] } else { set_score[0] > set_score[1] + 0.2 }
            }
        };
        children.clear();
        if use_joint {
            st.joint_children(ni, &col, &mut children);
        } else {
            st.work_children(ni, &col, &mut children);
            if children.is_empty() && s.primitives == PrimitiveSets::Hybrid {
                st.joint_children(ni, &col, &mut children);
            }
        }
        let mut improved = 0usize;
        let total = children.len();
        for ch in std::mem::take(&mut children) {
            if closed.contains(&key(&ch)) {
                continue;
            }
            let parent = if s.backtrack > 0 { st.parent_by_bt(ni, &ch) } else { ni };
            let g = st.nodes[parent].g + max_norm(&ch, st.q(parent)) / s.speed;
            let (kc, kw) = st.costs(&ch);
            let id = st.nodes.len() as u32;
            st.q.extend_from_slice(&ch);
            st.nodes.push(Node { parent: parent as u32, g, kc, kw });
            let hc = st.h(&s.heuristics[gh], &st.nodes[id as usize]);
            if hc < hs[gh] {
                improved += 1;
            }
            for (i, w) in s.heuristics.iter().enumerate() {
                seq += 1;
                queues[i].push(Key { h: st.h(w, &st.nodes[id as usize]), seq, node: id });
            }
        }
        let rate = if total == 0 { 0.0 } else { improved as f64 / total as f64 };
        let k = if use_joint { 0 } else { 1 };
        set_score[k] = 0.7 * set_score[k] + 0.3 * rate;
    }
}

/// The tool point of a scene: the centre of the attached (or tip-link) sphere farthest from
/// the tip's origin, in the tip's frame — for an L-shaped tool, its far end; the tip's origin
/// when the tip link carries nothing.
pub fn tool_point(scene: &Scene) -> Vector3<f64> {
    let tip = scene.chain.tip().index();
    let mut best = (0.0, Vector3::zeros());
    for b in &scene.robot {
        // Bodies on the tip's rigid group carried by the tip link itself.
        if b.link != tip {
            continue;
        }
        for s in &b.spheres {
            let v = Vector3::new(s[0], s[1], s[2]);
            if v.norm() > best.0 {
                best = (v.norm(), v);
            }
        }
    }
    best.1
}

/// The tool's pose at `q` (tip pose with the tool point as origin).
pub fn tool_pose(scene: &Scene, point: &Vector3<f64>, q: &[f64]) -> (Point3<f64>, UnitQuaternion<f64>) {
    let t = scene.chain.tip_pose(q).expect("configuration of the chain's length");
    (t * Point3::from(*point), UnitQuaternion::from_rotation_matrix(&t.rotation))
}
