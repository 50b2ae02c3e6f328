//! Loading a [`ControlTable`] and checking it in one pass over the control points: the path
//! of a trajectory that has just arrived in shared memory, written by another core.
//!
//! # The problem
//! A receiver must copy the control points `P_ij` (joint-major rows), reject a non-finite one,
//! and decide `lower_j ≤ θ_j(s) ≤ upper_j` and `|θ_j'(s)| · σ'(τ(s)) / T ≤ vmax_j` for all s —
//! the decisions of [`ControlTable::check_within`]. Done as separate passes (validate the
//! message, copy it, check the copy) the rows are read three to four times; a near-capacity
//! message (21 × 400 points, 67 KB) does not fit the level-1 cache, so every pass after the
//! first streams it again from level 2, and the first one pulls it from the writer's core.
//!
//! # What this does
//! [`ControlTable::load_screened`] copies each row (the one read of the sender's memory) and,
//! while the row is still in level 1, screens it in one branch-free pass:
//! - finiteness: `Σ 0 · x` is 0 exactly when every x is finite (±∞ and NaN give NaN);
//! - positions: `min_i P_ij ≥ lower_j` and `max_i P_ij ≤ upper_j` (the convex hull, tier 1 of
//!   `check_within`; for finite values the same decision as its comparisons);
//! - speeds: `max_i |P_{i+1,j} − P_ij| · p / (u_{i+p+1} − u_{i+1}) · R_i ≤ vmax_j`, with
//!   `R_i` the largest σ'/T on the spans where derivative point `D_i` is active — tier 2 of
//!   `check_within`, computed with the same operations in the same order, so a derivative
//!   point passes here exactly when it passes there. (Tier 1's coarser bound is skipped: this
//!   pass costs the same and decides more.)
//!
//! [`ControlTable::check_screened`] then runs `check_within`'s exact tier only on the joints
//! the screen could not clear, in the same order (blocks of derivative points, joints,
//! spans), so it returns the same first violation. A derivative point whose knot interval
//! is empty (`D_i` = ∞ · 0) has only empty spans, which both skip.
//!
//! Owns: the screen and its exact follow-up. Must not: change what `check_within` decides —
//! `executor/src/ingest.rs` tests that the two paths reject exactly the same messages.

use super::{ControlTable, ExactSpan};
use crate::math::MAX_DOF;
use crate::spline::{SplineError, TimeProfile};

/// What the one pass found in a coordinate's control points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RowScreen {
    /// The first control point that is not finite, if any.
    pub non_finite: Option<usize>,
    /// Every control point lies within `[lower, upper]` (then so does the curve).
    pub within: bool,
    /// Every derivative point passes its span hull with the span rates (then the speed is
    /// within the limit everywhere).
    pub slow: bool,
}

/// Limits of [`ControlTable::load_screened`], per coordinate, with the time scaling.
#[derive(Debug, Clone, Copy)]
pub struct ScreenLimits<'a> {
    /// Time profile σ.
    pub profile: TimeProfile,
    /// Duration T (s).
    pub duration_s: f64,
    /// Lower position bounds.
    pub lower: &'a [f64],
    /// Upper position bounds.
    pub upper: &'a [f64],
    /// Speed bounds.
    pub vmax: &'a [f64],
}

/// Lanes of the branch-free passes (two SSE2 registers of f64).
const LANES: usize = 4;

impl ControlTable {
    /// [`ControlTable::load`] and the screen of the module docs in one pass over the control
    /// points, writing one [`RowScreen`] per coordinate into `out[..dim]`. The table holds the
    /// curve afterwards even when a row is not finite (the caller rejects it). No allocation
    /// within the capacity the table was made with.
    #[allow(clippy::too_many_arguments)]
    pub fn load_screened<'a>(
        &mut self,
        degree: usize,
        knots: &[f64],
        n_ctrl: usize,
        dim: usize,
        row: impl Fn(usize) -> &'a [f64],
        limits: &ScreenLimits<'_>,
        out: &mut [RowScreen; MAX_DOF],
    ) -> Result<(), SplineError> {
        self.load_knots(degree, knots, n_ctrl, dim)?;
        let (p, n) = (degree, n_ctrl);
        // R_i for each derivative point, computed as check_within computes it: the largest
        // rate over spans i+1..=i+p inside [p, n−1] (0 for an empty span). In place: rate_k
        // first, then R_i overwrites index i, which no later R reads.
        let rate = |k: usize| -> f64 {
            let (a, b) = if k >= p && k < n { (knots[k], knots[k + 1]) } else { (0.0, 0.0) };
            if b > a { limits.profile.peak_rate_on(a, b) / limits.duration_s } else { 0.0 }
        };
        self.sbound.clear();
        self.sbound.extend((0..n).map(rate));
        let r = &mut self.sbound[..n];
        for i in 0..n - 1 {
            let mut m = 0.0f64;
            for &v in &r[i + 1..=(i + p).min(n - 1)] {
                m = m.max(v);
            }
            r[i] = m;
        }
        self.ctrl.clear();
        for (j, o) in out.iter_mut().enumerate().take(dim) {
            let src = &row(j)[..n];
            let start = self.ctrl.len();
            self.ctrl.extend_from_slice(src);
            let c = &self.ctrl[start..];
            *o = screen_row(c, &self.dscale[..n - 1], &self.sbound[..n - 1], limits.lower[j], limits.upper[j], limits.vmax[j]);
        }
        Ok(())
    }

    /// The exact tier of [`ControlTable::check_within`] for what [`ControlTable::load_screened`]
    /// could not clear (`screen` from the same load, same `limits`): the same result as
    /// `check_within(profile, duration_s, lower, upper, vmax)` on finite control points.
    pub fn check_screened(
        &self,
        screen: &[RowScreen; MAX_DOF],
        limits: &ScreenLimits<'_>,
    ) -> Result<(), (usize, bool, f64, f64)> {
        let (p, n, d) = (self.degree, self.n_ctrl, self.dim);
        let (profile, duration_s) = (limits.profile, limits.duration_s);
        let mut exact = ExactSpan::new(self);
        if screen[..d].iter().any(|s| !s.slow) {
            // As check_within's tiers 2 and 3: blocks of derivative points, the joints, the
            // failing points' spans, each span tested once per joint.
            const BLOCK: usize = 64;
            let mut checked_to = [0usize; MAX_DOF];
            for i0 in (0..n - 1).step_by(BLOCK) {
                let len = BLOCK.min(n - 1 - i0);
                for j in (0..d).filter(|&j| !screen[j].slow) {
                    let c = &self.ctrl[j * n + i0..j * n + i0 + len + 1];
                    let sc = &self.dscale[i0..i0 + len];
                    let bound = &self.sbound[i0..i0 + len];
                    let vm = limits.vmax[j];
                    if super::all_slow_rated(c, sc, bound, vm) {
                        continue;
                    }
                    for r in 0..len {
                        if (c[r + 1] - c[r]).abs() * sc[r] * bound[r] <= vm {
                            continue;
                        }
                        let i = i0 + r;
                        for k in (i + 1).max(p).max(checked_to[j])..=(i + p).min(n - 1) {
                            checked_to[j] = k + 1;
                            let (a, b) = (self.knots[k], self.knots[k + 1]);
                            if b <= a {
                                continue;
                            }
                            let rk = profile.peak_rate_on(a, b) / duration_s;
                            let slope = exact.slope_max(k, j);
                            if slope * rk > vm {
                                return Err((j, true, slope * rk, vm));
                            }
                        }
                    }
                }
            }
        }
        // Positions as check_within: span hulls, then the exact extremes where one crosses.
        for j in (0..d).filter(|&j| !screen[j].within) {
            let c = &self.ctrl[j * n..(j + 1) * n];
            let (lo, hi) = (limits.lower[j], limits.upper[j]);
            for k in p..n {
                if self.knots[k + 1] <= self.knots[k] || super::all_within(&c[k - p..=k], lo, hi) {
                    continue;
                }
                let (mn, mx) = exact.value_range(k, j);
                if mn < lo {
                    return Err((j, false, mn, lo));
                }
                if mx > hi {
                    return Err((j, false, mx, hi));
                }
            }
        }
        Ok(())
    }
}

/// One row's screen (module docs): `c[..n]`, `scale[i]` = p / (u_{i+p+1} − u_{i+1}),
/// `bound[i]` = R_i, both of length n − 1. Two branch-free passes over the row (in level 1
/// by now), each over fixed lanes so that it compiles to packed arithmetic (one fused loop
/// did not vectorize). NaN products (an empty knot interval: ∞ · 0) are dropped by the max,
/// as their spans are empty.
#[inline]
fn screen_row(c: &[f64], scale: &[f64], bound: &[f64], lo: f64, hi: f64, vmax: f64) -> RowScreen {
    let (finite, lo_v, hi_v) = finite_min_max(c);
    RowScreen {
        non_finite: if finite { None } else { c.iter().position(|v| !v.is_finite()) },
        within: lo_v >= lo && hi_v <= hi,
        slow: rated_slope_max(c, scale, bound) <= vmax,
    }
}

/// (all finite, min, max) of `c`: `Σ 0 · x` is 0 exactly when every x is finite.
#[inline]
fn finite_min_max(c: &[f64]) -> (bool, f64, f64) {
    let mut fin = [0.0f64; LANES];
    let mut mn = [f64::INFINITY; LANES];
    let mut mx = [f64::NEG_INFINITY; LANES];
    let chunks = c.chunks_exact(LANES);
    let rest = chunks.remainder();
    for x in chunks {
        let x: &[f64; LANES] = x.try_into().expect("lanes");
        for l in 0..LANES {
            fin[l] += x[l] * 0.0;
            mn[l] = if x[l] < mn[l] { x[l] } else { mn[l] };
            mx[l] = if x[l] > mx[l] { x[l] } else { mx[l] };
        }
    }
    let (mut f, mut lo, mut hi) = (fin.iter().sum::<f64>(), f64::INFINITY, f64::NEG_INFINITY);
    for &x in mn.iter().chain(rest) {
        lo = if x < lo { x } else { lo };
    }
    for &x in mx.iter().chain(rest) {
        hi = if x > hi { x } else { hi };
    }
    for &x in rest {
        f += x * 0.0;
    }
    (f == 0.0, lo, hi)
}

/// `max_i |c[i+1] − c[i]| · scale[i] · bound[i]`, multiplied in `check_within`'s order.
#[inline]
fn rated_slope_max(c: &[f64], scale: &[f64], bound: &[f64]) -> f64 {
    let m = scale.len();
    let (a, b) = (&c[..m], &c[1..=m]);
    let mut sp = [0.0f64; LANES];
    let (ac, bc, sc, rc) = (a.chunks_exact(LANES), b.chunks_exact(LANES), scale.chunks_exact(LANES), bound.chunks_exact(LANES));
    let mut top = 0.0f64;
    for (((x, y), s), r) in ac.remainder().iter().zip(bc.remainder()).zip(sc.remainder()).zip(rc.remainder()) {
        let v = (y - x).abs() * s * r;
        top = if v > top { v } else { top };
    }
    for (((x, y), s), r) in ac.zip(bc).zip(sc).zip(rc) {
        for l in 0..LANES {
            let v = (y[l] - x[l]).abs() * s[l] * r[l];
            sp[l] = if v > sp[l] { v } else { sp[l] };
        }
    }
    sp.iter().fold(top, |t, &v| if v > t { v } else { t })
}
