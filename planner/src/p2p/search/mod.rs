//! The searches of chapter 3: CODES3 (Algorithm 1) and the baselines the chapter ran it
//! against (RRT-Connect, ARA*, best-first search), over one [`Problem`].
//!
//! Every search returns a [`Found`] outcome as data: a path of waypoints joined by straight
//! joint-space segments that its checker found free at the search's resolution (the caller
//! re-validates it exactly at 0.5°), `Exhausted` when the discrete space ran out, or
//! `TimedOut`. All randomness comes from the request's seed, and nothing depends on the
//! clock except where the time limit stops a search: the same request gives the same path.
//!
//! Owns: search. Must not touch: timing, files, the request format.

pub mod codes3;
pub mod fmm;
pub mod grid;
pub mod rrt;

use std::time::Instant;

use super::check::CollisionCheck;

/// What every search is given.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    /// Start configuration (free, within limits: checked by the caller).
    pub start: &'a [f64],
    /// Goal configuration (free, within limits).
    pub goal: &'a [f64],
    /// ε of §3.2 (max-norm, rad or m).
    pub goal_tolerance: f64,
    /// Lower joint limits.
    pub lower: &'a [f64],
    /// Upper joint limits.
    pub upper: &'a [f64],
    /// When to give up.
    pub deadline: Instant,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Problem<'_> {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.start.len()
    }

    /// Whether `q` is within the joint limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.iter().zip(self.lower).zip(self.upper).all(|((v, l), u)| *v >= *l && *v <= *u)
    }

    /// Whether the time is up (read every few hundred checks, not per check).
    pub fn out_of_time(&self) -> bool {
        Instant::now() >= self.deadline
    }
}

/// How a search ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// Waypoints from start to goal (joined by straight, checked segments).
    Path(Vec<Vec<f64>>),
    /// Every reachable state was expanded: no path at this resolution.
    Exhausted,
    /// The deadline passed first.
    TimedOut,
}

/// A search's outcome and effort.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOutcome {
    /// What was found.
    pub found: Found,
    /// States expanded (graph searches) or nodes added to the trees (RRT-Connect).
    pub expanded: u64,
    /// Notes for the result's `reason` (heuristic switches, a stall that a subgoal would help).
    pub notes: Vec<String>,
}

/// ‖a − b‖∞.
pub fn max_norm(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Whether a straight segment is free at `step` (reusing a scratch configuration).
pub(crate) fn free(c: &mut impl CollisionCheck, a: &[f64], b: &[f64], step: f64, scratch: &mut Vec<f64>) -> bool {
    super::check::segment_free(c, a, b, step, scratch)
}

/// Shortcutting (the chapter's RRT-Connect "plus shortcutting", and a final smoothing any
/// search may use): repeatedly join two waypoints i < j by a straight segment when it is
/// free, dropping those between; pairs drawn from a seeded stream, then one greedy pass from
/// the start (farthest reachable waypoint first).
pub fn shortcut(
    c: &mut impl CollisionCheck,
    path: &mut Vec<Vec<f64>>,
    step: f64,
    rounds: usize,
    rng: &mut impl rand::RngExt,
    p: &Problem<'_>,
) {
    let mut scratch = Vec::new();
    for _ in 0..rounds {
        if path.len() < 3 || p.out_of_time() {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if free(c, &path[i], &path[j], step, &mut scratch) {
            path.drain(i + 1..j);
        }
    }
    // Greedy: from each kept waypoint, the farthest one reachable in a straight line.
    let mut out = vec![path[0].clone()];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !free(c, &path[i], &path[j], step, &mut scratch) {
            j -= 1;
        }
        out.push(path[j].clone());
        i = j;
    }
    *path = out;
}
