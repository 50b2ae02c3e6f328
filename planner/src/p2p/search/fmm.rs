//! The workspace distance k^w is built on (§3.3.4): the fast-marching (FMM) solution of the
//! eikonal equation |∇T(x)| = 1 over a 3-D grid of the workspace, T = 0 at the goal's tool
//! point, through cells the tool point can occupy. T(x) is the length of the shortest path
//! from x to the goal around the obstacles (to first order in the cell size h).
//!
//! **Occupancy.** A cell is blocked when its centre is closer than h/2 to an obstacle: a wall
//! of any thickness then blocks at least one centre of every axis-aligned line of cells
//! crossing it (consecutive centres are h apart), and the first-order scheme only couples
//! axis neighbours, so distances never leak through walls; an opening of width w keeps about
//! w − h of free cells. The caller chooses the grid (`p2p::plan`: the box of the start and
//! goal tool points padded by 0.25 m); h is the chapter's 0.01 m unless that exceeds
//! [`MAX_CELLS`], when it grows. The planner builds grid and T once per (scene, start tool
//! point, goal tool point) and keeps them for later requests of a batch.
//!
//! **Scheme.** Sethian's fast marching: accepted cells in order of T; a cell's tentative T
//! solves Σ_axes max(0, T − a_k)² = h² with a_k the smaller accepted neighbour along axis k
//! (the largest root, dropping axes whose a_k exceeds it). The order comes from a binary heap
//! ([`March::Heap`], Sethian's) or, the default, from buckets of width h/8 taken in order,
//! each as a stack ([`March::Untidy`]: the untidy priority queue of Yatziv, Bartesaghi and
//! Sapiro 2006, O(1) per cell instead of O(log n)); cells within one bucket may be accepted
//! out of order, which changes T by a fraction of a cell (tests/p2p_suite.rs measures it on
//! the suite's parts, with the times of both).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Point3;
use parry3d::bounding_volume::BoundingVolume;
use parry3d::math::Vec3;

use crate::collision::to_parry;
use crate::p2p::scene::Scene;

/// Most cells of a grid (h grows above 0.01 m beyond this).
pub const MAX_CELLS: usize = 150_000;

/// The chapter's workspace resolution (m).
pub const CELL_M: f64 = 0.01;

/// Which cells the tool point can occupy.
#[derive(Debug, Clone)]
pub struct Occupancy {
    /// Corner of cell (0, 0, 0) (m, base frame).
    pub origin: [f64; 3],
    /// Cell size (m).
    pub h: f64,
    /// Cells per axis.
    pub dims: [usize; 3],
    /// Blocked cells, x fastest.
    pub blocked: Vec<bool>,
}

impl Occupancy {
    /// The grid over `lo`–`hi` (padded by the caller) for `scene`'s obstacles.
    ///
    /// Each cell centre c in a shape's loosened box is decided by bounds where they settle
    /// it: for a convex piece or a box with face planes n·x ≤ d, s = max(n·c − d) is a lower
    /// bound of the distance (s ≥ h/2: free) and s < 0 means inside (blocked); parry3d's
    /// distance decides the band 0 ≤ s < h/2 and every other shape. The same cells as
    /// [`Occupancy::new_exact`] (parry3d everywhere), tested on the suite's parts.
    pub fn new(scene: &Scene, lo: [f64; 3], hi: [f64; 3]) -> Occupancy {
        Occupancy::build(scene, lo, hi, true)
    }

    /// [`Occupancy::new`] asking parry3d at every cell (the reference).
    pub fn new_exact(scene: &Scene, lo: [f64; 3], hi: [f64; 3]) -> Occupancy {
        Occupancy::build(scene, lo, hi, false)
    }

    fn build(scene: &Scene, lo: [f64; 3], hi: [f64; 3], bounds: bool) -> Occupancy {
        let vol: f64 = (0..3).map(|k| (hi[k] - lo[k]).max(CELL_M)).product();
        let h = CELL_M.max((vol / MAX_CELLS as f64).cbrt());
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / h).ceil() as usize).max(1));
        let mut blocked = vec![false; dims[0] * dims[1] * dims[2]];
        let half = 0.5 * h;
        let mut planes: Vec<[f64; 4]> = Vec::new();
        for ob in &scene.obstacles {
            for (pose, shape) in &ob.shapes {
                let pp = to_parry(pose);
                planes.clear();
                if bounds {
                    face_planes(pose, shape, &mut planes);
                }
                let aabb = shape.compute_aabb(&pp).loosened(half as f32);
                let range = |k: usize| {
                    let (mn, mx) = (aabb.mins[k] as f64, aabb.maxs[k] as f64);
                    let a = (((mn - lo[k]) / h - 0.5).floor().max(0.0)) as usize;
                    let b = (((mx - lo[k]) / h - 0.5).ceil().max(0.0) as usize).min(dims[k].saturating_sub(1));
                    a..=b
                };
                let (rx, ry, rz) = (range(0), range(1), range(2));
                for z in rz.clone() {
                    for y in ry.clone() {
                        for x in rx.clone() {
                            let i = x + dims[0] * (y + dims[1] * z);
                            if blocked[i] {
                                continue;
                            }
                            let c = [0, 1, 2].map(|k| lo[k] + ([x, y, z][k] as f64 + 0.5) * h);
                            if !planes.is_empty() {
                                let s = planes
                                    .iter()
                                    .map(|p| p[0] * c[0] + p[1] * c[1] + p[2] * c[2] - p[3])
                                    .fold(f64::NEG_INFINITY, f64::max);
                                // A margin for the f32 shape parry3d holds (~1 µm at 1 m).
                                if s >= half + 1e-5 {
                                    continue;
                                }
                                if s < -1e-5 {
                                    blocked[i] = true;
                                    continue;
                                }
                            }
                            let p = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
                            if (shape.distance_to_point(&pp, p, true) as f64) < half {
                                blocked[i] = true;
                            }
                        }
                    }
                }
            }
        }
        Occupancy { origin: lo, h, dims, blocked }
    }

    fn cell_of(&self, p: &Point3<f64>) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - self.origin[k]) / self.h).floor().max(0.0) as usize).min(self.dims[k] - 1))
    }

    fn centre(&self, c: [usize; 3]) -> Point3<f64> {
        Point3::new(
            self.origin[0] + (c[0] as f64 + 0.5) * self.h,
            self.origin[1] + (c[1] as f64 + 0.5) * self.h,
            self.origin[2] + (c[2] as f64 + 0.5) * self.h,
        )
    }

    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }
}

/// The face planes [n, d] (n·x ≤ d inside, n unit, base frame) of a box or convex piece placed
/// at `pose`; none for other shapes.
fn face_planes(pose: &shared::math::Pose, shape: &parry3d::shape::SharedShape, out: &mut Vec<[f64; 4]>) {
    let r = pose.rotation;
    let t = pose.translation.vector;
    let mut push = |n: nalgebra::Vector3<f64>, on: nalgebra::Vector3<f64>| {
        let (nw, pw) = (r * n, r * on + t);
        out.push([nw.x, nw.y, nw.z, nw.dot(&pw)]);
    };
    if let Some(b) = shape.as_cuboid() {
        let he = [b.half_extents.x as f64, b.half_extents.y as f64, b.half_extents.z as f64];
        for k in 0..3 {
            for sign in [-1.0, 1.0] {
                let mut n = nalgebra::Vector3::zeros();
                n[k] = sign;
                push(n, n * he[k]);
            }
        }
    } else if let Some(cp) = shape.as_convex_polyhedron() {
        let (pts, adj) = (cp.points(), cp.vertices_adj_to_face());
        for f in cp.faces() {
            let v = pts[adj[f.first_vertex_or_edge as usize] as usize];
            let n = nalgebra::Vector3::new(f.normal.x as f64, f.normal.y as f64, f.normal.z as f64);
            push(n, nalgebra::Vector3::new(v.x as f64, v.y as f64, v.z as f64));
        }
    }
}

/// T(x) for one goal (module docs).
#[derive(Debug, Clone)]
pub struct DistanceField {
    /// T per cell (m; ∞ where blocked, cut off, or beyond where the march stopped).
    pub t: Vec<f64>,
    occ: std::sync::Arc<Occupancy>,
    /// The march stopped once T passed this (m; ∞ when it ran to the end).
    stopped_at: f64,
    goal: Point3<f64>,
}

/// How far past the start's T the march goes before it stops: 1.5 × T(start) + this (m).
pub const MARCH_BEYOND_M: f64 = 0.15;

/// How the march orders its cells (module docs: Scheme).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum March {
    /// Sethian's binary heap: exact order.
    Heap,
    /// Buckets of width h/8, each a stack (Yatziv et al. 2006).
    Untidy,
}

/// The march's queue of (T, cell): stale entries (a cell pushed again with a lower T, or
/// accepted) are skipped by the caller.
enum Queue {
    Heap(BinaryHeap<Item>),
    Untidy { width: f64, buckets: Vec<Vec<(f64, usize)>>, current: usize },
}

impl Queue {
    fn new(how: March, width: f64) -> Queue {
        match how {
            March::Heap => Queue::Heap(BinaryHeap::new()),
            March::Untidy => Queue::Untidy { width, buckets: Vec::new(), current: 0 },
        }
    }

    fn push(&mut self, t: f64, i: usize) {
        match self {
            Queue::Heap(h) => h.push(Item(t, i)),
            Queue::Untidy { width, buckets, current } => {
                // Never behind the bucket being taken (a value a little below it joins it).
                let b = ((t / *width) as usize).max(*current);
                if b >= buckets.len() {
                    buckets.resize_with(b + 1, Vec::new);
                }
                buckets[b].push((t, i));
            }
        }
    }

    fn pop(&mut self) -> Option<(f64, usize)> {
        match self {
            Queue::Heap(h) => h.pop().map(|Item(t, i)| (t, i)),
            Queue::Untidy { buckets, current, .. } => loop {
                let bucket = buckets.get_mut(*current)?;
                if let Some(e) = bucket.pop() {
                    return Some(e);
                }
                *current += 1;
            },
        }
    }
}

#[derive(PartialEq)]
struct Item(f64, usize);

impl Eq for Item {}

impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl DistanceField {
    /// Marches from `goal` (its cell and, if that is blocked, the nearest free cell found by
    /// growing the search box). With `start`, the march stops once T exceeds
    /// 1.5·T(start) + [`MARCH_BEYOND_M`]: a search from the start rarely strays farther, and
    /// the cells beyond get the stop value plus their straight distance to the goal.
    pub fn new(occ: std::sync::Arc<Occupancy>, goal: &Point3<f64>, from: Option<&Point3<f64>>) -> DistanceField {
        DistanceField::march(occ, goal, from, March::Untidy)
    }

    /// [`DistanceField::new`] with the queue `how`.
    pub fn march(occ: std::sync::Arc<Occupancy>, goal: &Point3<f64>, from: Option<&Point3<f64>>, how: March) -> DistanceField {
        let n = occ.blocked.len();
        let mut t = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        let [nx, ny, nz] = occ.dims;
        let mut heap = Queue::new(how, occ.h / 8.0);
        let g = occ.cell_of(goal);
        let gi = occ.index(g);
        let seed = if occ.blocked[gi] { nearest_free(&occ, g) } else { Some(gi) };
        if let Some(s) = seed {
            t[s] = (occ.centre([s % nx, (s / nx) % ny, s / (nx * ny)]) - goal).norm();
            heap.push(t[s], s);
        }
        let h = occ.h;
        let start_cell = from.map(|p| occ.index(occ.cell_of(p)));
        let mut stop = f64::INFINITY;
        while let Some((ti, i)) = heap.pop() {
            if done[i] || ti > t[i] {
                continue;
            }
            if ti > stop {
                break;
            }
            done[i] = true;
            if Some(i) == start_cell {
                stop = 1.5 * ti + MARCH_BEYOND_M;
            }
            let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
            // The neighbour j at (jx, jy, jz): coordinates passed in, not divided out again
            // (integer division per neighbour was most of the march's time).
            let mut visit = |j: usize, jx: usize, jy: usize, jz: usize| {
                if done[j] || occ.blocked[j] {
                    return;
                }
                let v = |k: usize| if done[k] { t[k] } else { f64::INFINITY };
                let axis_min = |has_lo: bool, lo: usize, has_hi: bool, hi: usize| {
                    let a = if has_lo { v(lo) } else { f64::INFINITY };
                    let b = if has_hi { v(hi) } else { f64::INFINITY };
                    a.min(b)
                };
                let (sy, sz) = (nx, nx * ny);
                let mut a = [
                    axis_min(jx > 0, j.wrapping_sub(1), jx + 1 < nx, j + 1),
                    axis_min(jy > 0, j.wrapping_sub(sy), jy + 1 < ny, j + sy),
                    axis_min(jz > 0, j.wrapping_sub(sz), jz + 1 < nz, j + sz),
                ];
                // Sorted by a three-element network.
                if a[0] > a[1] {
                    a.swap(0, 1);
                }
                if a[1] > a[2] {
                    a.swap(1, 2);
                }
                if a[0] > a[1] {
                    a.swap(0, 1);
                }
                let tj = solve_eikonal(&a, h);
                if tj < t[j] {
                    t[j] = tj;
                    heap.push(tj, j);
                }
            };
            if x > 0 {
                visit(i - 1, x - 1, y, z);
            }
            if x + 1 < nx {
                visit(i + 1, x + 1, y, z);
            }
            if y > 0 {
                visit(i - nx, x, y - 1, z);
            }
            if y + 1 < ny {
                visit(i + nx, x, y + 1, z);
            }
            if z > 0 {
                visit(i - nx * ny, x, y, z - 1);
            }
            if z + 1 < nz {
                visit(i + nx * ny, x, y, z + 1);
            }
        }
        // Cells tentatively valued but not accepted are beyond the stop as well.
        if stop.is_finite() {
            for (v, d) in t.iter_mut().zip(&done) {
                if !d {
                    *v = f64::INFINITY;
                }
            }
        }
        DistanceField { t, occ, stopped_at: stop, goal: *goal }
    }

    /// T at `p`: the value of its cell plus the distance from its cell's centre to `p` (which
    /// also covers points outside the grid, clamped to its border). ∞ when that cell is
    /// blocked or cut off.
    pub fn at(&self, p: &Point3<f64>) -> f64 {
        let c = self.occ.cell_of(p);
        let i = self.occ.index(c);
        let t = self.t[i];
        if t.is_infinite() && self.stopped_at.is_finite() && !self.occ.blocked[i] {
            return self.stopped_at + (p - self.goal).norm();
        }
        t + (self.occ.centre(c) - p).norm()
    }

    /// The grid's cell size (m).
    pub fn cell_m(&self) -> f64 {
        self.occ.h
    }
}

/// Largest root of Σ_k max(0, T − a_k)² = h² over the sorted finite a_k.
fn solve_eikonal(a: &[f64; 3], h: f64) -> f64 {
    let mut best = a[0] + h;
    for m in 2..=3 {
        if !a[m - 1].is_finite() || a[m - 1] >= best {
            break;
        }
        let s: f64 = a[..m].iter().sum();
        let s2: f64 = a[..m].iter().map(|v| v * v).sum();
        let mf = m as f64;
        let disc = s * s - mf * (s2 - h * h);
        if disc < 0.0 {
            break;
        }
        best = (s + disc.sqrt()) / mf;
    }
    best
}

/// The nearest free cell to `c` (in growing boxes), if any.
fn nearest_free(occ: &Occupancy, c: [usize; 3]) -> Option<usize> {
    let max_r = occ.dims.iter().copied().max().unwrap_or(1);
    for r in 1..max_r {
        let mut best: Option<(usize, usize)> = None;
        let lo = |k: usize| c[k].saturating_sub(r);
        let hi = |k: usize| (c[k] + r).min(occ.dims[k] - 1);
        for z in lo(2)..=hi(2) {
            for y in lo(1)..=hi(1) {
                for x in lo(0)..=hi(0) {
                    let i = occ.index([x, y, z]);
                    let d = x.abs_diff(c[0]).pow(2) + y.abs_diff(c[1]).pow(2) + z.abs_diff(c[2]).pow(2);
                    if !occ.blocked[i] && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, i));
                    }
                }
            }
        }
        if let Some((_, i)) = best {
            return Some(i);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// In free space T is the straight-line distance to first order: within a few cells.
    #[test]
    fn free_space_distance_is_euclidean() {
        let occ = std::sync::Arc::new(Occupancy { origin: [0.0; 3], h: 0.01, dims: [40, 40, 40], blocked: vec![false; 64_000] });
        let goal = Point3::new(0.205, 0.205, 0.205);
        let f = DistanceField::new(occ, &goal, None);
        for p in [Point3::new(0.005, 0.205, 0.205), Point3::new(0.005, 0.005, 0.005), Point3::new(0.395, 0.1, 0.3)] {
            let exact = (p - goal).norm();
            let got = f.at(&p);
            // First-order FMM overestimates diagonals by at most a few per cent.
            assert!(got >= exact - 1e-9 && got <= exact * 1.1 + 0.01, "{p:?}: {got} vs {exact}");
        }
    }

    /// A wall with one hole: T around it equals the path through the hole.
    #[test]
    fn wall_forces_detour_through_hole() {
        let dims = [60, 20, 60];
        let mut blocked = vec![false; dims[0] * dims[1] * dims[2]];
        // A wall at x = 30 (all y), a hole at z = 50..54.
        for z in 0..60 {
            if (50..54).contains(&z) {
                continue;
            }
            for y in 0..20 {
                blocked[30 + 60 * (y + 20 * z)] = true;
            }
        }
        let occ = std::sync::Arc::new(Occupancy { origin: [0.0; 3], h: 0.01, dims, blocked });
        let goal = Point3::new(0.505, 0.105, 0.105);
        let f = DistanceField::new(occ, &goal, None);
        let p = Point3::new(0.105, 0.105, 0.105);
        let hole = Point3::new(0.305, 0.105, 0.52);
        let detour = (p - hole).norm() + (hole - goal).norm();
        let got = f.at(&p);
        assert!(got > 0.9 * detour && got < 1.12 * detour, "{got} vs detour {detour}");
        assert!(got > 1.5 * (p - goal).norm());
    }
}
