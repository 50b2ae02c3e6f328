//! The chapter's discrete baselines (§3.4): best-first search with f = k^c and ARA* with
//! f = g + ε·k^c (ε = 5), both over the 1° lattice of joint space with the ±1° single-joint
//! primitives.
//!
//! k^c(Θ) = ‖Θ − Θ_goal‖∞ / v and g(Θ) = g(parent) + ‖Θ − Θ_parent‖∞ / v (§3.3.4, v = 1
//! rad/s as in the chapter). States are lattice points Θ_start + δ·z, z ∈ ℤⁿ (δ = 1°); a
//! state within max(ε_goal, δ) of the goal whose straight segment to the goal is free ends
//! the search. Each state is expanded once (a closed set); ties in f go to the state pushed
//! first, so a run is reproducible. ARA* here is its first, ε-inflated search (the one that
//! produces the chapter's first solution); the later searches with smaller ε only improve a
//! path already found.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use super::{Found, Problem, SearchOutcome, free, max_norm};
use crate::p2p::check::{CollisionCheck, ONE_DEGREE};

/// Which cost orders the open list.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GridCost {
    /// f = k^c (best-first search).
    BestFirst,
    /// f = g + ε·k^c (ARA*'s first search).
    Inflated {
        /// ε.
        epsilon: f64,
    },
}

/// A key in the open list: smaller f first, then the earlier push.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    f: f64,
    seq: u64,
    node: u32,
}

impl Eq for Key {}

impl Ord for Key {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then(o.seq.cmp(&self.seq))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Joint speed of the cost (rad/s), as in the chapter.
pub const COST_SPEED: f64 = 1.0;

/// Plans on the lattice (module docs).
pub fn plan(c: &mut impl CollisionCheck, p: &Problem<'_>, cost: GridCost) -> SearchOutcome {
    let n = p.dof();
    let d = ONE_DEGREE;
    let step = crate::p2p::check::VALIDATION_STEP;
    let goal_reach = p.goal_tolerance.max(d);
    let mut scratch = Vec::new();
    let mut cells: Vec<i32> = vec![0; n];
    let mut parent: Vec<u32> = vec![u32::MAX];
    let mut g: Vec<f64> = vec![0.0];
    let mut index: HashMap<Vec<i32>, u32> = HashMap::new();
    index.insert(cells.clone(), 0);
    let mut closed: Vec<bool> = vec![false];
    let q_of = |z: &[i32], out: &mut Vec<f64>| {
        out.clear();
        out.extend(z.iter().zip(p.start).map(|(k, s)| s + *k as f64 * d));
    };
    let f_of = |gv: f64, q: &[f64]| {
        let k = max_norm(q, p.goal) / COST_SPEED;
        match cost {
            GridCost::BestFirst => k,
            GridCost::Inflated { epsilon } => gv + epsilon * k,
        }
    };
    let mut open = BinaryHeap::new();
    let mut seq = 0u64;
    open.push(Key { f: f_of(0.0, p.start), seq, node: 0 });
    let (mut q, mut qc) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut expanded = 0u64;
    let mut z = vec![0i32; n];
    while let Some(Key { node, .. }) = open.pop() {
        let ni = node as usize;
        if closed[ni] {
            continue;
        }
        closed[ni] = true;
        expanded += 1;
        if expanded.is_multiple_of(64) && p.out_of_time() {
            return SearchOutcome { found: Found::TimedOut, expanded, notes: vec![] };
        }
        z.copy_from_slice(&cells[ni * n..(ni + 1) * n]);
        q_of(&z, &mut q);
        if max_norm(&q, p.goal) <= goal_reach && free(c, &q, p.goal, step, &mut scratch) {
            let mut path = vec![p.goal.to_vec()];
            let mut i = ni;
            loop {
                let zi = &cells[i * n..(i + 1) * n];
                q_of(zi, &mut qc);
                if max_norm(&qc, path.last().expect("non-empty")) > 0.0 {
                    path.push(qc.clone());
                }
                if parent[i] == u32::MAX {
                    break;
                }
                i = parent[i] as usize;
            }
            path.reverse();
            return SearchOutcome { found: Found::Path(merge_collinear(path)), expanded, notes: vec![] };
        }
        for j in 0..n {
            for sign in [-1i32, 1] {
                z[j] += sign;
                q_of(&z, &mut qc);
                let fresh = !index.contains_key(&z);
                if p.within_limits(&qc) && fresh {
                    // The parent is free; the 1° segment needs its midpoint and end.
                    if free(c, &q, &qc, step, &mut scratch) {
                        let id = parent.len() as u32;
                        index.insert(z.clone(), id);
                        cells.extend_from_slice(&z);
                        parent.push(node);
                        closed.push(false);
                        let gv = g[ni] + d / COST_SPEED;
                        g.push(gv);
                        seq += 1;
                        open.push(Key { f: f_of(gv, &qc), seq, node: id });
                    } else {
                        index.insert(z.clone(), u32::MAX); // known blocked
                    }
                }
                z[j] -= sign;
            }
        }
    }
    SearchOutcome { found: Found::Exhausted, expanded, notes: vec![] }
}

/// Drops waypoints that lie on the straight segment between their neighbours (same
/// direction of motion): ±1° paths are mostly long runs of one joint.
pub fn merge_collinear(path: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    if path.len() < 3 {
        return path;
    }
    let mut out: Vec<Vec<f64>> = vec![path[0].clone()];
    for k in 1..path.len() - 1 {
        let a = out.last().expect("non-empty");
        let (b, c) = (&path[k], &path[k + 1]);
        let u: Vec<f64> = b.iter().zip(a).map(|(x, y)| x - y).collect();
        let w: Vec<f64> = c.iter().zip(b).map(|(x, y)| x - y).collect();
        let (nu, nw) = (u.iter().map(|x| x * x).sum::<f64>().sqrt(), w.iter().map(|x| x * x).sum::<f64>().sqrt());
        let dot: f64 = u.iter().zip(&w).map(|(x, y)| x * y).sum();
        if nu > 0.0 && nw > 0.0 && dot > (1.0 - 1e-12) * nu * nw {
            continue; // b is on the line a → c
        }
        out.push(b.clone());
    }
    out.push(path.last().expect("non-empty").clone());
    out
}
