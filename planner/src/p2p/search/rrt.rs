//! RRT-Connect (Kuffner & LaValle 2000), the chapter's "Bi-RRT" baseline, with
//! shortcutting.
//!
//! Two trees, rooted at the start and at the goal, grow in turn: one extends by at most
//! `range` (max-norm) toward a uniform sample of the joint box, the other then greedily
//! connects to the new node; a connection is a path. Every edge is checked at `step` per
//! joint. Samples come from a Xoshiro256++ stream seeded by the request, so a run is
//! reproducible. The found path is shortcut ([`super::shortcut`]).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{Found, Problem, SearchOutcome, free, max_norm, shortcut};
use crate::p2p::check::CollisionCheck;

/// RRT-Connect's edge resolution while it searches (per joint): 2°. Its path is then
/// re-validated at 0.5° and repaired where that fails ([`crate::p2p::P2pPlanner`]). On the UR5
/// open problems (`planner p2p-bench --tables open`, December 2026) 0.5°, 1°, 2° and 3° gave
/// median planning times of 1.43, 1.07, 0.88 and 0.81 ms with the same execution times; 3°
/// made the slowest problems slower (repairs), so 2°.
pub const PLANNING_STEP: f64 = 2.0 * crate::p2p::check::ONE_DEGREE;

/// RRT-Connect's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtSettings {
    /// Longest edge (max-norm, rad or m).
    pub range: f64,
    /// Edge checking resolution (per joint).
    pub step: f64,
    /// Random shortcut attempts on the found path.
    pub shortcut_rounds: usize,
    /// Nodes at most (both trees).
    pub max_nodes: usize,
}

impl Default for RrtSettings {
    fn default() -> Self {
        RrtSettings { range: 0.5, step: PLANNING_STEP, shortcut_rounds: 64, max_nodes: 200_000 }
    }
}

struct Tree {
    /// Configurations, `dof` values each.
    q: Vec<f64>,
    parent: Vec<u32>,
    dof: usize,
}

impl Tree {
    fn new(root: &[f64]) -> Tree {
        Tree { q: root.to_vec(), parent: vec![u32::MAX], dof: root.len() }
    }

    fn len(&self) -> usize {
        self.parent.len()
    }

    fn at(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }

    fn nearest(&self, q: &[f64]) -> usize {
        // Linear scan: trees here stay small (hundreds of nodes) and the scan vectorises.
        let mut best = (f64::INFINITY, 0);
        for i in 0..self.len() {
            let d: f64 = self.at(i).iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    fn push(&mut self, q: &[f64], parent: usize) -> usize {
        self.q.extend_from_slice(q);
        self.parent.push(parent as u32);
        self.len() - 1
    }

    /// Root-to-node configurations.
    fn branch(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.at(i).to_vec()];
        while self.parent[i] != u32::MAX {
            i = self.parent[i] as usize;
            out.push(self.at(i).to_vec());
        }
        out.reverse();
        out
    }
}

/// The step from `from` toward `to`, at most `range` in max-norm, into `out`; whether it
/// reached `to`.
fn steer(from: &[f64], to: &[f64], range: f64, out: &mut Vec<f64>) -> bool {
    let d = max_norm(from, to);
    out.clear();
    if d <= range {
        out.extend_from_slice(to);
        return true;
    }
    let t = range / d;
    out.extend(from.iter().zip(to).map(|(a, b)| a + t * (b - a)));
    false
}

enum Grow {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

fn extend(
    c: &mut impl CollisionCheck,
    t: &mut Tree,
    q: &[f64],
    s: &RrtSettings,
    buf: &mut Vec<f64>,
    scratch: &mut Vec<f64>,
) -> Grow {
    let near = t.nearest(q);
    let reached = steer(t.at(near), q, s.range, buf);
    if !free(c, t.at(near), buf, s.step, scratch) {
        return Grow::Trapped;
    }
    let i = t.push(buf, near);
    if reached { Grow::Reached(i) } else { Grow::Advanced(i) }
}

/// Plans with RRT-Connect (module docs).
pub fn plan(c: &mut impl CollisionCheck, p: &Problem<'_>, s: &RrtSettings) -> SearchOutcome {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(p.seed ^ 0x7272_7463); // "rrtc"
    let mut scratch = Vec::new();
    if free(c, p.start, p.goal, s.step, &mut scratch) {
        return SearchOutcome { found: Found::Path(vec![p.start.to_vec(), p.goal.to_vec()]), expanded: 0, notes: vec![] };
    }
    let mut a = Tree::new(p.start);
    let mut b = Tree::new(p.goal);
    let mut a_is_start = true;
    let (mut sample, mut buf, mut target) = (vec![0.0; p.dof()], Vec::new(), Vec::new());
    let mut iter = 0u64;
    loop {
        iter += 1;
        if a.len() + b.len() >= s.max_nodes || (iter.is_multiple_of(16) && p.out_of_time()) {
            let expanded = (a.len() + b.len() - 2) as u64;
            let found = if p.out_of_time() { Found::TimedOut } else { Found::Exhausted };
            return SearchOutcome { found, expanded, notes: vec![format!("{} tree nodes", a.len() + b.len())] };
        }
        for ((v, l), u) in sample.iter_mut().zip(p.lower).zip(p.upper) {
            *v = rng.random_range(*l..=*u);
        }
        let new = match extend(c, &mut a, &sample, s, &mut buf, &mut scratch) {
            Grow::Trapped => {
                std::mem::swap(&mut a, &mut b);
                a_is_start = !a_is_start;
                continue;
            }
            Grow::Reached(i) | Grow::Advanced(i) => i,
        };
        target.clear();
        target.extend_from_slice(a.at(new));
        // Connect: the other tree steps toward the new node until it reaches or is trapped.
        let joined = loop {
            match extend(c, &mut b, &target, s, &mut buf, &mut scratch) {
                Grow::Reached(j) => break Some(j),
                Grow::Advanced(_) => continue,
                Grow::Trapped => break None,
            }
        };
        if let Some(j) = joined {
            let (mut from_a, mut from_b) = (a.branch(new), b.branch(j));
            from_b.reverse();
            from_b.remove(0); // the joining configuration appears in both
            from_a.extend(from_b);
            if !a_is_start {
                from_a.reverse();
            }
            let expanded = (a.len() + b.len() - 2) as u64;
            shortcut(c, &mut from_a, s.step, s.shortcut_rounds, &mut rng, p);
            return SearchOutcome { found: Found::Path(from_a), expanded, notes: vec![] };
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
}
