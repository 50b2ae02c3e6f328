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
//! while the row is still in level 1, screens it in two branch-free passes (one loop doing
//! both did not vectorize):
//! - finiteness: `Σ 0 · x` is 0 exactly when every x is finite (±∞ and NaN give NaN);
//! - positions: `min_i P_ij ≥ lower_j` and `max_i P_ij ≤ upper_j` (the convex hull, tier 1 of
//!   `check_within`; for finite values the same decision as its comparisons);
//! - speeds, per block of 64 derivative points `D_i = p (P_{i+1} − P_i) / (u_{i+p+1} − u_{i+1})`:
//!   `max_i |D_i| · R̂_b ≤ vmax_j`, with `R̂_b` the profile's largest σ'/T over the block's
//!   s-range (one `peak_rate_on` per block: every profile's rate rises towards s = ½, so the
//!   peak over a range is read at its end nearer ½). `R̂_b` is at least `R_i`, the largest
//!   rate on the spans where `D_i` is active, and rounding is monotone, so a block that
//!   passes passes `check_within`'s tier 2 (`|D_i| · R_i ≤ vmax_j` for each i) too. The
//!   blocks' maxima also give `check_within`'s tier 1 (the profile's peak rate over the whole
//!   curve), which clears a joint as it does there.
//!
//! Only for a block that fails are its spans' rates computed and tier 2 evaluated with
//! `check_within`'s operations in its order, so a derivative point passes here exactly when
//! it passes there. [`ControlTable::check_screened`] then runs `check_within`'s exact tier on
//! the blocks tier 2 left open, in the same order (blocks, joints, spans), so it returns the
//! same first violation. A derivative point whose knot interval is empty (`D_i` = ∞ · 0) has
//! only empty spans, which both skip.
//!
//! Owns: the screen and its exact follow-up. Must not: change what `check_within` decides —
//! `executor/src/ingest.rs` tests that the two paths reject exactly the same messages.

use super::{ControlTable, ExactSpan};
use crate::math::MAX_DOF;
use crate::spline::{Quantity, SplineError, TimeProfile};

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
    /// Blocks of 64 derivative points where one fails (bit b: points 64 b ..; all bits when
    /// the table has more than 64 blocks).
    pub open_blocks: u64,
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
    /// Acceleration bounds (∞: none); checked by [`ControlTable::check_screened`] exactly as
    /// `check_within` checks them (the screen does not see accelerations).
    pub amax: &'a [f64],
}

/// Lanes of the branch-free passes (two SSE2 registers of f64).
const LANES: usize = 4;

/// Derivative points per block (the block of `check_within`'s tiers 2 and 3).
const BLOCK: usize = 64;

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
        let (profile, duration_s) = (limits.profile, limits.duration_s);
        let m = n - 1;
        let blocks = m.div_ceil(BLOCK);
        let peak = profile.peak_rate() / duration_s;
        // R̂_b per block: the spans k = i0+1 ..= i0+len−1+p (inside [p, n−1]) of its points.
        let mut rhat = [0.0f64; 64];
        let few = blocks <= 64;
        if few {
            for (b, r) in rhat.iter_mut().enumerate().take(blocks) {
                let i0 = b * BLOCK;
                let len = BLOCK.min(m - i0);
                let (k0, k1) = ((i0 + 1).max(p), (i0 + len - 1 + p).min(n - 1));
                *r = if k0 <= k1 && knots[k1 + 1] > knots[k0] {
                    profile.peak_rate_on(knots[k0], knots[k1 + 1]) / duration_s
                } else {
                    0.0
                };
            }
        }
        // Per row: copy, then (in level 1) finiteness, hull and the block test.
        self.ctrl.clear();
        for (j, o) in out.iter_mut().enumerate().take(dim) {
            let start = self.ctrl.len();
            self.ctrl.extend_from_slice(&row(j)[..n]);
            let c = &self.ctrl[start..];
            let (finite, lo, hi) = finite_min_max(c);
            let (mut open, mut top_all) = (0u64, 0.0f64);
            for b in 0..blocks {
                let i0 = b * BLOCK;
                let len = BLOCK.min(m - i0);
                let top = slope_max(&c[i0..=i0 + len], &self.dscale[i0..i0 + len]);
                top_all = if top > top_all { top } else { top_all };
                // A NaN product (an empty interval: ∞ · 0) compares false and passes; its
                // spans are empty.
                if !few || top * rhat[b] > limits.vmax[j] {
                    open |= if few { 1 << b } else { u64::MAX };
                }
            }
            // check_within's tier 1 (the peak rate over the whole curve) clears a joint as well.
            if top_all <= limits.vmax[j] / peak {
                open = 0;
            }
            *o = RowScreen {
                non_finite: if finite { None } else { c.iter().position(|v| !v.is_finite()) },
                within: lo >= limits.lower[j] && hi <= limits.upper[j],
                slow: open == 0,
                open_blocks: open,
            };
        }
        // Tier 2 on the blocks that failed: R_i as check_within computes it — the largest
        // rate over spans i+1..=i+p inside [p, n−1] (0 for an empty span) — for those blocks
        // only, then each point with check_within's operations.
        let wanted = out[..dim].iter().fold(0u64, |a, o| a | o.open_blocks);
        if wanted == 0 {
            return Ok(());
        }
        let rate = |k: usize| -> f64 {
            let (a, b) = if k >= p && k < n { (knots[k], knots[k + 1]) } else { (0.0, 0.0) };
            if b > a { profile.peak_rate_on(a, b) / duration_s } else { 0.0 }
        };
        self.sbound.clear();
        self.sbound.resize(m, 0.0);
        for b in (0..blocks).filter(|&b| !few || wanted & (1 << b) != 0) {
            let i0 = b * BLOCK;
            let len = BLOCK.min(m - i0);
            // Rates of spans i0+1 ..= i0+len−1+p into a window, then R_i.
            let mut win = [0.0f64; BLOCK + super::MAX_DEGREE];
            for (r, w) in win.iter_mut().enumerate().take(len + p - 1) {
                *w = rate(i0 + 1 + r);
            }
            for r in 0..len {
                let mut mx = 0.0f64;
                for &v in &win[r..r + p] {
                    mx = mx.max(v);
                }
                self.sbound[i0 + r] = mx;
            }
        }
        for (j, o) in out.iter_mut().enumerate().take(dim) {
            if o.slow {
                continue;
            }
            let c = &self.ctrl[j * n..(j + 1) * n];
            let mut open = 0u64;
            for b in (0..blocks).filter(|&b| !few || o.open_blocks & (1 << b) != 0) {
                let i0 = b * BLOCK;
                let len = BLOCK.min(m - i0);
                if !super::all_slow_rated(
                    &c[i0..=i0 + len],
                    &self.dscale[i0..i0 + len],
                    &self.sbound[i0..i0 + len],
                    limits.vmax[j],
                ) {
                    open |= if few { 1 << b } else { u64::MAX };
                }
            }
            o.open_blocks = open;
            o.slow = open == 0;
        }
        Ok(())
    }

    /// The exact tier of [`ControlTable::check_within`] for what [`ControlTable::load_screened`]
    /// could not clear (`screen` from the same load, same `limits`), then its acceleration
    /// check: the same result as `check_within(profile, duration_s, lower, upper, vmax, amax)`
    /// on finite control points.
    pub fn check_screened(
        &self,
        screen: &[RowScreen; MAX_DOF],
        limits: &ScreenLimits<'_>,
    ) -> Result<(), (usize, Quantity, f64, f64)> {
        let (n, d) = (self.n_ctrl, self.dim);
        let (profile, duration_s) = (limits.profile, limits.duration_s);
        let mut exact = ExactSpan::new(self);
        if screen[..d].iter().any(|s| !s.slow) {
            // As check_within's tiers 2 and 3: blocks of derivative points, the joints, the
            // failing points' spans, each span tested once per joint.
            let mut checked_to = [0usize; MAX_DOF];
            for i0 in (0..n - 1).step_by(BLOCK) {
                let len = BLOCK.min(n - 1 - i0);
                let b = i0 / BLOCK;
                for j in (0..d).filter(|&j| !screen[j].slow && (b >= 64 || screen[j].open_blocks & (1 << b) != 0)) {
                    let rate = super::SpeedBlock { i0, bound: &self.sbound[i0..i0 + len], profile, duration_s };
                    self.speed_block_exact(&mut exact, j, &rate, limits.vmax[j], &mut checked_to[j])?;
                }
            }
        }
        // Positions as check_within: span hulls, then the exact extremes where one crosses.
        // A fresh span cache, as check_position's: a cached power-form matrix is reused for
        // spans with the same knot differences (to 1e-12), so sharing the speed pass's cache
        // could move a reported extreme by an ulp.
        let mut exact = ExactSpan::new(self);
        for j in (0..d).filter(|&j| !screen[j].within) {
            self.position_row_exact(&mut exact, j, limits.lower[j], limits.upper[j])?;
        }
        self.check_acceleration(profile, duration_s, limits.amax)
    }
}

/// `max_i |c[i+1] − c[i]| · scale[i]` (`c` one longer than `scale`), multiplied as
/// `check_within`'s tier 1. Branch-free over fixed lanes so that it compiles to packed
/// arithmetic; NaN products (an empty knot interval: ∞ · 0) are dropped by the max, as their
/// spans are empty.
#[inline]
fn slope_max(c: &[f64], scale: &[f64]) -> f64 {
    let m = scale.len();
    let (a, b) = (&c[..m], &c[1..=m]);
    let mut sp = [0.0f64; LANES];
    let (ac, bc, sc) = (a.chunks_exact(LANES), b.chunks_exact(LANES), scale.chunks_exact(LANES));
    let mut top = 0.0f64;
    for ((x, y), s) in ac.remainder().iter().zip(bc.remainder()).zip(sc.remainder()) {
        let v = (y - x).abs() * s;
        top = if v > top { v } else { top };
    }
    for ((x, y), s) in ac.zip(bc).zip(sc) {
        for l in 0..LANES {
            let v = (y[l] - x[l]).abs() * s[l];
            sp[l] = if v > sp[l] { v } else { sp[l] };
        }
    }
    sp.iter().fold(top, |t, &v| if v > t { v } else { t })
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
