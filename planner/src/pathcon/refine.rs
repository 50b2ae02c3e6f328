//! Successive refinement of the joint splines (section 4.3.5): Levenberg–Marquardt over all
//! control points at once, with the weighted objective of eq 4.9 written as a sum of squares,
//!
//! ```text
//!   min_X  Σ_{s∈S} Σ_i ‖r_i(Θ(s, X))‖²                 pose error, eq 4.12–4.16
//!        + w_t² Σ_k Σ_j ((θ_j(s_{k+1}) − θ_j(s_k)) / θ̇max_j)²      execution time, eq 4.18
//!        + w_c² ‖Θ(1, X) − Θ(0, X)‖²                   cyclic motion, eq 4.20 (stages 2, 3)
//!        + w_n² Σ_{s∈S} (x' sin φ − y' cos φ)²          non-holonomic base, eq 4.19 (stages 2, 3)
//!        + w_k² Σ_{s∈S} Σ_pairs max(0, m − d_ab)²       collision, eq 4.17 (stage 3)
//!   s.t.   θ_min ≤ X ≤ θ_max                          joint limits, eq 4.10 (hull property)
//! ```
//!
//! (' = d/ds; the non-holonomic rows hold for any time law, since ṡ only scales them; d_ab
//! is the signed distance of two bodies, see [`super::collide`].)
//!
//! `r_i` are the residual rows of [`shared::ik::residual_rows`] for path i at s (zero exactly
//! when the tolerance variant holds), Θ(s, X) = Σ_c N_c(s) X_c the clamped cubic B-spline of
//! eq 4.8. The Jacobian is analytic: ∂r/∂X_c = −N_c(s) A(s), A the pose Jacobian of the
//! ensemble. Joint limits hold on the control points, hence everywhere on the spline (convex
//! hull), by projecting each step. Velocity limits are left to the final time scaling.
//!
//! Why Gauss–Newton/LM and not an interior-point NLP as in the dissertation: the objective is
//! a sum of squares whose Jacobian we have in closed form, and its normal equations are
//! banded ([`super::band`]), so an iteration costs one FK+Jacobian pass over the samples plus
//! a banded Cholesky: about a millisecond for the 13-joint cell (the banded factor-and-solve
//! against a dense Cholesky of the same system: `cargo bench -p planner --bench
//! normal_equations`, BENCHMARKS.md). An SQP with clarabel would solve a QP of the same size
//! per iteration and treat the joint bounds exactly; projecting the LM step onto the bounds
//! was enough here because the bounds sit on the control points (convex hull). eq 4.18 takes the ∞-norm of
//! each step; the sum of squares here is its smooth stand-in (both shrink the joint motion
//! per unit of path, weighted by the speed limits), and the true duration is computed by the
//! time scaling afterwards.

use std::time::Instant;

use shared::ik::{PoseTarget, residual_rows};
use shared::kinematics::{Ensemble, EnsembleScratch};
use shared::spline::{BSpline, BasisDerivs, basis_derivs, find_span};

use super::band::{Band, solve_low_rank};
use super::scenario::PathConstraint;
use crate::collision::{CollisionModel, Contact, Placement};

/// Weights and bounds of the objective.
#[derive(Debug, Clone)]
pub struct Objective {
    /// Orientation rows scale (m/rad).
    pub rot_weight_m: f64,
    /// w_t.
    pub time_weight: f64,
    /// w_c, when the motion must be cyclic.
    pub cyclic_weight: Option<f64>,
    /// Joint speed limits θ̇max (rad/s or m/s).
    pub vmax: Vec<f64>,
    /// Lower joint bounds for the control points.
    pub lower: Vec<f64>,
    /// Upper joint bounds.
    pub upper: Vec<f64>,
    /// Non-holonomic base (joint indices x, y, yaw) and its weight (eq 4.19).
    pub nonholonomic: Option<([usize; 3], f64)>,
}

/// The optimiser's samples: s values with their pose targets, one per path.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// Sorted s ∈ [0, 1].
    pub s: Vec<f64>,
    /// `targets[k * n_paths + i]`: path i at `s[k]`.
    pub targets: Vec<PoseTarget>,
}

impl Samples {
    /// Samples `paths` at `s`.
    pub fn new(paths: &[PathConstraint], s: Vec<f64>) -> Samples {
        let targets = s.iter().flat_map(|&v| paths.iter().map(move |p| p.target_at(v))).collect();
        Samples { s, targets }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.s.len()
    }
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub struct LmSettings {
    /// Most accepted + rejected iterations.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub rel_tolerance: f64,
    /// Stop when the worst sample is this close (m) and the cost has settled.
    pub pose_tolerance_m: f64,
    /// Wall-clock deadline.
    pub deadline: Instant,
}

/// What a refinement did.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct RefineReport {
    /// Iterations (trials).
    pub iterations: usize,
    /// Forward kinematics + Jacobian evaluations.
    pub fk_calls: usize,
    /// Objective before.
    pub cost_start: f64,
    /// Objective after.
    pub cost_end: f64,
    /// Worst position error at the samples (m), after.
    pub max_position_error_m: f64,
    /// Worst orientation error at the samples (rad), after.
    pub max_orientation_error_rad: f64,
    /// Smallest sphere gap at the samples (m; negative: penetration), when collision is on.
    pub min_sphere_gap_m: Option<f64>,
    /// Whether it stopped at the deadline.
    pub timed_out: bool,
}

/// Evaluation of the objective at one X.
struct Eval {
    cost: f64,
    max_p: f64,
    max_o: f64,
    min_gap: f64,
}

const BAD: Eval = Eval { cost: f64::INFINITY, max_p: f64::INFINITY, max_o: f64::INFINITY, min_gap: f64::NEG_INFINITY };

/// The optimiser's workspace for one (spline layout, samples) pair.
pub struct Refiner<'a> {
    ensemble: &'a Ensemble,
    n_paths: usize,
    frames: Vec<(shared::kinematics::FrameId, shared::kinematics::FrameId)>,
    obj: Objective,
    degree: usize,
    n_ctrl: usize,
    n: usize,
    /// Per sample: first control point index and basis values.
    first: Vec<usize>,
    basis: Vec<[f64; 8]>,
    dbasis: Vec<[f64; 8]>,
    h: Band,
    g: Vec<f64>,
    q: Vec<f64>,
    scratch: EnsembleScratch,
    jac: Vec<[f64; 6]>,
    r: Vec<f64>,
    a: Vec<f64>,
    gram: Vec<f64>,
    atr: Vec<f64>,
    coef: Vec<f64>,
    fk_calls: usize,
    collision: Option<&'a CollisionModel>,
    placement: Placement,
    contacts: Vec<Contact>,
    jac_b: Vec<[f64; 6]>,
    row: Vec<f64>,
}

impl<'a> Refiner<'a> {
    /// Prepares for splines with `knots` (degree `degree`) over `samples`.
    pub fn new(
        ensemble: &'a Ensemble,
        paths: &[PathConstraint],
        obj: Objective,
        degree: usize,
        knots: &[f64],
        samples: &Samples,
    ) -> Refiner<'a> {
        let n = ensemble.dof();
        let n_ctrl = knots.len() - degree - 1;
        let m = samples.len();
        let mut first = Vec::with_capacity(m);
        let mut basis = Vec::with_capacity(m);
        let mut dbasis = Vec::with_capacity(m);
        let mut ders: BasisDerivs = Default::default();
        for &s in &samples.s {
            let span = find_span(n_ctrl, degree, knots, s);
            basis_derivs(span, s, degree, knots, 1, &mut ders);
            let (mut b, mut db) = ([0.0; 8], [0.0; 8]);
            b[..=degree].copy_from_slice(&ders[0][..=degree]);
            db[..=degree].copy_from_slice(&ders[1][..=degree]);
            first.push(span - degree);
            basis.push(b);
            dbasis.push(db);
        }
        // Coupled control points: a sample's own span, and two neighbouring samples (time rows).
        let mut reach = degree;
        for k in 1..m {
            reach = reach.max(first[k] + degree - first[k - 1]);
        }
        let w = ((reach + 1) * n - 1).min(n_ctrl * n - 1);
        let rows = paths.iter().map(|_| 6).sum::<usize>().max(1);
        Refiner {
            ensemble,
            n_paths: paths.len(),
            frames: paths.iter().map(|p| (p.frame, p.reference)).collect(),
            obj,
            degree,
            n_ctrl,
            n,
            first,
            basis,
            dbasis,
            h: Band::zeros(n_ctrl * n, w),
            g: vec![0.0; n_ctrl * n],
            q: vec![0.0; m * n],
            scratch: ensemble.scratch(),
            jac: vec![[0.0; 6]; n],
            r: vec![0.0; rows],
            a: vec![0.0; rows * n],
            gram: vec![0.0; n * n],
            atr: vec![0.0; n],
            coef: vec![0.0; reach + 1],
            fk_calls: 0,
            collision: None,
            placement: Placement::default(),
            contacts: Vec::new(),
            jac_b: vec![[0.0; 6]; n],
            row: vec![0.0; n],
        }
    }

    /// Adds the collision rows of `model` (stage 3).
    pub fn with_collision(mut self, model: &'a CollisionModel) -> Self {
        self.collision = Some(model);
        self
    }

    /// Configurations at every sample from control points `x`.
    fn sample_q(&mut self, x: &[f64]) {
        let (n, p) = (self.n, self.degree);
        for (k, (&f, b)) in self.first.iter().zip(&self.basis).enumerate() {
            let q = &mut self.q[k * n..(k + 1) * n];
            q.iter_mut().for_each(|v| *v = 0.0);
            for (c, &bc) in b[..=p].iter().enumerate() {
                let xc = &x[(f + c) * n..(f + c + 1) * n];
                for j in 0..n {
                    q[j] += bc * xc[j];
                }
            }
        }
    }

    /// Objective at `x`; with `assemble`, also JᵀJ (into `h`) and −Jᵀρ (into `g`).
    fn evaluate(&mut self, x: &[f64], samples: &Samples, assemble: bool) -> Eval {
        let (n, p) = (self.n, self.degree);
        self.sample_q(x);
        if assemble {
            self.h.clear();
            self.g.iter_mut().for_each(|v| *v = 0.0);
        }
        let (mut cost, mut max_p, mut max_o) = (0.0, 0.0f64, 0.0f64);
        let mut min_gap = f64::INFINITY;
        let m = samples.len();
        for k in 0..m {
            let q = &self.q[k * n..(k + 1) * n];
            self.fk_calls += 1;
            if self.ensemble.update(q, &mut self.scratch).is_err() {
                return BAD;
            }
            let mut rows = 0;
            for i in 0..self.n_paths {
                let (fr, rf) = self.frames[i];
                let pose =
                    match self.ensemble.relative_jacobian(&self.scratch, fr, rf, &nalgebra::Vector3::zeros(), &mut self.jac) {
                        Ok(pose) => pose,
                        Err(_) => return BAD,
                    };
                let t = &samples.targets[k * self.n_paths + i];
                let (kr, e) =
                    residual_rows(t, &pose, &self.jac, self.obj.rot_weight_m, &mut self.r[rows..], &mut self.a[rows * n..]);
                rows += kr;
                max_p = max_p.max(e.position_m);
                max_o = max_o.max(e.orientation_rad);
            }
            cost += self.r[..rows].iter().map(|v| v * v).sum::<f64>();
            // Collision rows: w·(m − d) for every primitive pair closer than the margin m.
            self.contacts.clear();
            if let Some(model) = self.collision {
                model.place(self.ensemble, &self.scratch, &mut self.placement);
                let (gap, _) = model.contacts(&self.placement, model.margin_m, &mut self.contacts);
                min_gap = min_gap.min(gap);
                for c in &self.contacts {
                    let rho = model.weight * (model.margin_m - c.dist);
                    cost += rho * rho;
                }
            }
            if !assemble || (rows == 0 && self.contacts.is_empty()) {
                continue;
            }
            // G = AᵀA and Aᵀr for this sample (joint space), then spread over its span.
            for u in 0..n {
                let mut s = 0.0;
                for row in 0..rows {
                    s += self.a[row * n + u] * self.r[row];
                }
                self.atr[u] = s;
                for v in u..n {
                    let mut s = 0.0;
                    for row in 0..rows {
                        s += self.a[row * n + u] * self.a[row * n + v];
                    }
                    self.gram[u * n + v] = s;
                }
            }
            if let Some(model) = self.collision {
                for ci in 0..self.contacts.len() {
                    let c = self.contacts[ci];
                    let (ba, bb) = (&model.bodies[c.a], &model.bodies[c.b]);
                    // Witness points in their bodies' frames, for the point Jacobians.
                    let pa = self.placement.frames[c.a].inverse_transform_point(&c.point_a.into()).coords;
                    let pb = self.placement.frames[c.b].inverse_transform_point(&c.point_b.into()).coords;
                    let (depth, nrm) = (model.margin_m - c.dist, c.normal);
                    let w = shared::kinematics::FrameId::WORLD;
                    if self.ensemble.relative_jacobian(&self.scratch, ba.frame, w, &pa, &mut self.jac).is_err()
                        || self.ensemble.relative_jacobian(&self.scratch, bb.frame, w, &pb, &mut self.jac_b).is_err()
                    {
                        continue;
                    }
                    // r(q + dq) ≈ r − A dq with A = w n̂ᵀ (J_a − J_b) (the gap grows along n̂).
                    let rho = model.weight * depth;
                    for c in 0..n {
                        let (ja, jb) = (self.jac[c], self.jac_b[c]);
                        self.row[c] =
                            model.weight * (nrm.x * (ja[0] - jb[0]) + nrm.y * (ja[1] - jb[1]) + nrm.z * (ja[2] - jb[2]));
                    }
                    for u in 0..n {
                        self.atr[u] += self.row[u] * rho;
                        for v in u..n {
                            self.gram[u * n + v] += self.row[u] * self.row[v];
                        }
                    }
                }
            }
            let f = self.first[k];
            let b = self.basis[k];
            for ca in 0..=p {
                let ia = (f + ca) * n;
                for u in 0..n {
                    self.g[ia + u] += b[ca] * self.atr[u];
                }
                for cb in ca..=p {
                    let ib = (f + cb) * n;
                    let w = b[ca] * b[cb];
                    if w == 0.0 {
                        continue;
                    }
                    for u in 0..n {
                        // Same block: upper triangle only; later block: all of it (below the
                        // diagonal of G mirrored).
                        let v0 = if ca == cb { u } else { 0 };
                        for v in v0..n {
                            let gv = if u <= v { self.gram[u * n + v] } else { self.gram[v * n + u] };
                            self.h.add(ia + u, ib + v, w * gv);
                        }
                    }
                }
            }
        }
        // Time surrogate rows, between consecutive samples, per joint.
        let wt = self.obj.time_weight;
        if wt > 0.0 {
            let mut coef = core::mem::take(&mut self.coef);
            for k in 1..m {
                let (f0, f1) = (self.first[k - 1], self.first[k]);
                let (b0, b1) = (self.basis[k - 1], self.basis[k]);
                let lo = f0.min(f1);
                let width = f0.max(f1) + p + 1 - lo;
                coef[..width].iter_mut().for_each(|v| *v = 0.0);
                for c in 0..=p {
                    coef[f1 + c - lo] += b1[c];
                    coef[f0 + c - lo] -= b0[c];
                }
                for j in 0..n {
                    let sc = wt / self.obj.vmax[j];
                    let rho = sc * (self.q[k * n + j] - self.q[(k - 1) * n + j]);
                    cost += rho * rho;
                    if !assemble {
                        continue;
                    }
                    for a in 0..width {
                        let ca = sc * coef[a];
                        if ca == 0.0 {
                            continue;
                        }
                        let ia = (lo + a) * n + j;
                        self.g[ia] -= ca * rho;
                        for b in a..width {
                            let cb = sc * coef[b];
                            if cb != 0.0 {
                                self.h.add(ia, (lo + b) * n + j, ca * cb);
                            }
                        }
                    }
                }
            }
            self.coef = coef;
        }
        // Non-holonomic base (eq 4.19), in s (the time law only scales it): no sideways
        // velocity, r = w (x' sin φ − y' cos φ) per sample, with ' = d/ds.
        if let Some(([ix, iy, iphi], w)) = self.obj.nonholonomic {
            for k in 0..m {
                let (f, b, db) = (self.first[k], self.basis[k], self.dbasis[k]);
                let (mut xd, mut yd) = (0.0, 0.0);
                for c in 0..=p {
                    xd += db[c] * x[(f + c) * n + ix];
                    yd += db[c] * x[(f + c) * n + iy];
                }
                let phi = self.q[k * n + iphi];
                let (sn, cs) = phi.sin_cos();
                let rho = w * (xd * sn - yd * cs);
                cost += rho * rho;
                if !assemble {
                    continue;
                }
                // Coefficients over (control point, joint) of this span.
                let mut idx = [0usize; 24];
                let mut val = [0.0f64; 24];
                let mut cnt = 0;
                for c in 0..=p {
                    for (j, v) in [(ix, w * db[c] * sn), (iy, -w * db[c] * cs), (iphi, w * b[c] * (xd * cs + yd * sn))] {
                        idx[cnt] = (f + c) * n + j;
                        val[cnt] = v;
                        cnt += 1;
                    }
                }
                for a in 0..cnt {
                    self.g[idx[a]] -= val[a] * rho;
                    for bb in 0..cnt {
                        if idx[bb] >= idx[a] {
                            self.h.add(idx[a], idx[bb], val[a] * val[bb]);
                        }
                    }
                }
            }
        }
        // Cyclic rows: the low-rank part, assembled in `step`.
        if let Some(wc) = self.obj.cyclic_weight {
            let last = (self.n_ctrl - 1) * n;
            for j in 0..n {
                let rho = wc * (x[last + j] - x[j]);
                cost += rho * rho;
                if assemble {
                    self.g[last + j] -= wc * rho;
                    self.g[j] += wc * rho;
                }
            }
        }
        Eval { cost, max_p, max_o, min_gap }
    }

    /// Runs LM from the spline's control points; writes the result back into it.
    pub fn run(&mut self, spline: &mut BSpline, samples: &Samples, st: LmSettings) -> RefineReport {
        let nn = self.n_ctrl * self.n;
        let n = self.n;
        let mut x = spline.ctrl().to_vec();
        self.project(&mut x);
        let mut cur = self.evaluate(&x, samples, true);
        let mut rep = RefineReport { cost_start: cur.cost, ..Default::default() };
        let mut lambda = 1e-4;
        let mut trial = vec![0.0; nn];
        let mut fact = self.h.clone();
        let mut h_saved = self.h.clone();
        let mut g_saved = self.g.clone();
        // Cyclic: u_j = w_c (e_last,j − e_0,j).
        let low_rank: Vec<Vec<f64>> = match self.obj.cyclic_weight {
            Some(wc) => (0..n)
                .map(|j| {
                    let mut u = vec![0.0; nn];
                    u[j] = -wc;
                    u[(self.n_ctrl - 1) * n + j] = wc;
                    u
                })
                .collect(),
            None => Vec::new(),
        };
        // D = diag(H) + a floor for joints the pose does not see; changes only with H.
        let damping = |h: &Band, d: &mut [f64]| {
            let mean = (0..nn).map(|i| h.get(i, 0)).sum::<f64>() / nn as f64;
            for (i, v) in d.iter_mut().enumerate() {
                *v = h.get(i, 0) + 1e-6 * mean + 1e-15;
            }
        };
        let mut damp = vec![0.0; nn];
        damping(&h_saved, &mut damp);
        let mut dx = vec![0.0; nn];
        let mut settled = 0;
        let mut nu = 2.0;
        while rep.iterations < st.max_iterations {
            if Instant::now() >= st.deadline {
                rep.timed_out = true;
                break;
            }
            rep.iterations += 1;
            // (H + λ D) dx = g.
            fact.clone_from(&h_saved);
            for (i, d) in damp.iter().enumerate() {
                fact.add(i, i, lambda * d);
            }
            dx.copy_from_slice(&g_saved);
            if fact.cholesky().is_err() || solve_low_rank(&fact, &low_rank, &mut dx).is_err() {
                lambda *= nu;
                nu *= 2.0;
                continue;
            }
            for i in 0..nn {
                trial[i] = x[i] + dx[i];
            }
            self.project(&mut trial);
            // Predicted decrease of the quadratic model (cost = Σ r², no ½): dxᵀ(g + λ D dx).
            let predicted: f64 = (0..nn).map(|i| dx[i] * (g_saved[i] + lambda * damp[i] * dx[i])).sum();
            let ev = self.evaluate(&trial, samples, true);
            if ev.cost < cur.cost {
                let gain = (cur.cost - ev.cost) / cur.cost.max(1e-300);
                let rho = (cur.cost - ev.cost) / predicted.max(1e-300);
                core::mem::swap(&mut x, &mut trial);
                cur = ev;
                h_saved.clone_from(&self.h);
                g_saved.clone_from(&self.g);
                damping(&h_saved, &mut damp);
                // Nielsen's update: shrink λ the more the model was right.
                lambda = (lambda * (1.0f64 / 3.0).max(1.0 - (2.0 * rho.min(1.0) - 1.0).powi(3))).max(1e-12);
                nu = 2.0;
                settled = if gain < st.rel_tolerance { settled + 1 } else { 0 };
                if settled >= 2 || (cur.max_p < st.pose_tolerance_m && gain < st.rel_tolerance * 10.0) {
                    break;
                }
            } else {
                lambda *= nu;
                nu *= 2.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
        spline.ctrl_mut().copy_from_slice(&x);
        rep.cost_end = cur.cost;
        rep.max_position_error_m = cur.max_p;
        rep.max_orientation_error_rad = cur.max_o;
        rep.min_sphere_gap_m = self.collision.map(|_| cur.min_gap);
        rep.fk_calls = self.fk_calls;
        rep
    }

    /// Clamps control points into the joint bounds.
    fn project(&self, x: &mut [f64]) {
        let n = self.n;
        for (i, v) in x.iter_mut().enumerate() {
            let j = i % n;
            *v = v.clamp(self.obj.lower[j], self.obj.upper[j]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pathcon::scenario::Scenario;
    use shared::embedded::{FileRef, Source};

    fn scenario(path: &str) -> Scenario {
        Scenario::load(FileRef { source: Source::Embedded, path: path.into() }).unwrap()
    }

    /// The assembled gradient (g = −½ ∇cost) against central differences of the cost, with
    /// every term on: pose rows (axis match), time rows, cyclic rows.
    #[test]
    fn analytic_gradient_matches_finite_differences() {
        for (file, cyclic, collide) in [
            ("configs/scenarios/bimanual_raster.toml", true, false),
            ("configs/scenarios/door_opening.toml", false, false),
            ("configs/scenarios/mobile_sanding.toml", false, true),
        ] {
            let sc = scenario(file);
            let e = &sc.cell.ensemble;
            let n = e.dof();
            let n_ctrl = 9;
            let knots = BSpline::uniform_knots(3, n_ctrl);
            // Home, bent a little differently at every control point; with collision, the base
            // driven into the board so that contacts exist.
            let mut start = sc.start.clone();
            if collide {
                start[0] = 0.45;
            }
            let ctrl: Vec<f64> = (0..n_ctrl)
                .flat_map(|i| {
                    start.iter().enumerate().map(move |(j, q)| q + 0.05 * ((i * 7 + j * 3) as f64).sin()).collect::<Vec<_>>()
                })
                .collect();
            let samples = Samples::new(&sc.paths, (0..40).map(|k| k as f64 / 39.0).collect());
            let l = e.limits();
            let obj = Objective {
                rot_weight_m: 0.2,
                time_weight: 0.05,
                cyclic_weight: cyclic.then_some(3.0),
                vmax: l.iter().map(|l| l.velocity).collect(),
                lower: vec![f64::NEG_INFINITY; n],
                upper: vec![f64::INFINITY; n],
                nonholonomic: collide.then_some(([0, 1, 2], 0.7)),
            };
            let model = sc.collision.as_ref().unwrap();
            let mut r = Refiner::new(e, &sc.paths, obj, 3, &knots, &samples);
            if collide {
                r = r.with_collision(model);
            }
            let ev = r.evaluate(&ctrl, &samples, true);
            if collide {
                assert!(ev.min_gap < 0.0, "{file}: the test needs contacts (closest {})", ev.min_gap);
            }
            let g = r.g.clone();
            // parry works in f32: larger steps for the collision terms.
            let h = if collide { 1e-4 } else { 1e-6 };
            let tol = if collide { 2e-3 } else { 1e-5 };
            for idx in [0, 1, 2, 5, n + 2, 2 * n + 2, 4 * n + 6, (n_ctrl - 1) * n + 3] {
                let (mut a, mut b) = (ctrl.clone(), ctrl.clone());
                a[idx] += h;
                b[idx] -= h;
                let fd = (r.evaluate(&a, &samples, false).cost - r.evaluate(&b, &samples, false).cost) / (2.0 * h);
                let an = -2.0 * g[idx];
                assert!(
                    (fd - an).abs() <= tol * (1.0 + an.abs()),
                    "{file}: dcost/dx[{idx}]: analytic {an}, finite differences {fd}"
                );
            }
        }
    }
}
