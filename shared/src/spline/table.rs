//! A clamped B-spline kept as it arrives — knots and joint-major control points — and sampled
//! through the power form of one knot span at a time.
//!
//! Why: [`super::PiecewisePoly`] converts every span up front (O(spans · dim · p²)); for an
//! executor that must accept a trajectory within microseconds of its arrival, that conversion
//! was the largest part of the delivery latency. Here loading is a copy, and the span's
//! Taylor coefficients `c_{j,k} = θ_j^(k)(u_span⁺)/k!` are computed by [`SpanCursor`] when the
//! parameter enters a span — at a fixed-rate loop once per many cycles, O(dim · p²) each time.
//! Sampling within a span is the same Horner pass as the eager table.
//!
//! # Limit checks
//! [`ControlTable::check_within`] bounds position and `|dθ/ds| · σ'(τ) / T` in three tiers,
//! each only where the one before cannot decide:
//! 1. per joint, the whole curve: by the convex hull property θ_j lies within
//!    `[min_i P_ij, max_i P_ij]`, and dθ_j/ds within the hull of the derivative's control
//!    points `D_i = p (P_{i+1} − P_i) / (u_{i+p+1} − u_{i+1})`, times the profile's peak rate;
//! 2. per joint and span `[u_k, u_{k+1})`: the hull of `P_{k−p..=k}` and `D_{k−p..k−1}`, times
//!    the largest rate on the span (for speed, all spans in one pass per joint: each `D_i`
//!    times the largest rate on the spans where it is active);
//! 3. exact on the span: the power form's extremes (ends and interior critical points for
//!    p ≤ 3), the same bound as [`super::PiecewisePoly::check_within`].
//!
//! A curve well inside its limits is decided by tier 1 in one pass over the control points.
//!
//! Accelerations `|q̈| = |q''σ'² + q'σ''| / T²` (only for coordinates with a finite limit) go
//! the same way: (1) the hulls of q' (`D_i`) and q'' (`E_i`) times the profile's peak σ'² and
//! |σ''|; (2) per span the hulls of the points active on it times max σ'² and max |σ''| over
//! the span's τ-range `[σ⁻¹(u_k), σ⁻¹(u_{k+1})]`; (3) the power form's extremes of q', q''
//! times the same, then the exact bound of `crate::spline::accel_bounds_with` (the one the
//! planner times with). A knot of multiplicity ≥ p where the slope jumps is refused (value ∞).
//!
//! ```
//! use shared::spline::{BSpline, ControlTable, SpanCursor};
//! let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 6), (0..12).map(|k| k as f64 * 0.1).collect()).unwrap();
//! let rows: Vec<Vec<f64>> = (0..2).map(|j| (0..6).map(|i| sp.ctrl()[i * 2 + j]).collect()).collect();
//! let mut table = ControlTable::with_capacity(6, 2);
//! table.load(3, sp.knots(), 6, 2, |j| &rows[j]).unwrap();
//! let (mut cursor, mut a, mut b) = (SpanCursor::new(), [0.0; 4], [0.0; 4]);
//! table.evaluate(0.37, 1, &mut a, &mut cursor);
//! sp.evaluate(0.37, 1, &mut b);
//! assert!((a[0] - b[0]).abs() < 1e-12 && (a[3] - b[3]).abs() < 1e-12);
//! ```

use super::accel::{ACCEL_REL_TOL, Taylor, profile_extremes_on, slope_jumps, span_accel_cheap, span_accel_peak, span_taylor};
use super::basis::{MAX_DEGREE, find_span};
use super::poly::{horner, span_extremes, span_slope_max};
use super::{Quantity, SplineError, TimeProfile};
use crate::math::MAX_DOF;

mod screen;
pub use screen::{RowScreen, ScreenLimits};

/// Knots and control points of a clamped B-spline. See the module docs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControlTable {
    degree: usize,
    dim: usize,
    n_ctrl: usize,
    knots: Vec<f64>,
    /// `ctrl[j * n_ctrl + i]`: control point i of coordinate j.
    ctrl: Vec<f64>,
    /// `p / (u_{i+p+1} − u_{i+1})`, the factor of the derivative's control point i
    /// (infinite where that knot interval is empty).
    dscale: Vec<f64>,
    /// Scratch of [`ControlTable::load_screened`]: the span-rate bound of each derivative point.
    sbound: Vec<f64>,
}

/// The power form of the span last evaluated, for all coordinates. One per running
/// trajectory; `Copy`, fixed size, no allocation.
#[derive(Debug, Clone, Copy)]
pub struct SpanCursor {
    /// Knot span index held (`usize::MAX`: none).
    span: usize,
    /// Its start and end.
    a: f64,
    b: f64,
    /// `coef[j * (p + 1) + k]`.
    coef: [f64; MAX_DOF * (MAX_DEGREE + 1)],
}

impl Default for SpanCursor {
    fn default() -> Self {
        SpanCursor::new()
    }
}

impl SpanCursor {
    /// A cursor holding no span.
    pub const fn new() -> SpanCursor {
        SpanCursor { span: usize::MAX, a: 0.0, b: 0.0, coef: [0.0; MAX_DOF * (MAX_DEGREE + 1)] }
    }

    /// Forget the held span (the table it belonged to changed).
    pub fn reset(&mut self) {
        self.span = usize::MAX;
    }
}

impl ControlTable {
    /// An empty table with room for `n_ctrl` control points of `dim` coordinates up to degree
    /// [`MAX_DEGREE`], so that [`ControlTable::load`] within that size never allocates.
    pub fn with_capacity(n_ctrl: usize, dim: usize) -> ControlTable {
        ControlTable {
            knots: Vec::with_capacity(n_ctrl + MAX_DEGREE + 1),
            ctrl: Vec::with_capacity(n_ctrl * dim),
            dscale: Vec::with_capacity(n_ctrl),
            sbound: Vec::with_capacity(n_ctrl),
            ..ControlTable::default()
        }
    }

    /// Refills from degree, knots (a valid clamped vector, e.g. as checked by the message's
    /// `validate`), and per coordinate `j` its control points `row(j)[..n_ctrl]`.
    pub fn load<'a>(
        &mut self,
        degree: usize,
        knots: &[f64],
        n_ctrl: usize,
        dim: usize,
        row: impl Fn(usize) -> &'a [f64],
    ) -> Result<(), SplineError> {
        self.load_knots(degree, knots, n_ctrl, dim)?;
        self.ctrl.clear();
        for j in 0..dim {
            self.ctrl.extend_from_slice(&row(j)[..n_ctrl]);
        }
        Ok(())
    }

    /// Checks the sizes; sets degree, dimension, knots and the derivative-point factors.
    fn load_knots(&mut self, degree: usize, knots: &[f64], n_ctrl: usize, dim: usize) -> Result<(), SplineError> {
        if degree == 0 || degree > MAX_DEGREE {
            return Err(SplineError::BadDegree { degree, max: MAX_DEGREE });
        }
        if dim == 0 || dim > MAX_DOF {
            return Err(SplineError::BadDimension { dim });
        }
        if n_ctrl < degree + 1 {
            return Err(SplineError::TooFewControlPoints { n_ctrl, degree });
        }
        if knots.len() != n_ctrl + degree + 1 {
            return Err(SplineError::KnotCount { knots: knots.len(), expected: n_ctrl + degree + 1 });
        }
        let p = degree;
        self.degree = p;
        self.dim = dim;
        self.n_ctrl = n_ctrl;
        self.knots.clear();
        self.knots.extend_from_slice(knots);
        self.dscale.clear();
        self.dscale.extend((0..n_ctrl - 1).map(|i| p as f64 / (knots[i + p + 1] - knots[i + 1])));
        Ok(())
    }

    /// Degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Control points per coordinate.
    pub fn n_ctrl(&self) -> usize {
        self.n_ctrl
    }

    /// The knot vector (`n_ctrl + degree + 1` values).
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The control points of coordinate `j` (`n_ctrl` values).
    pub fn row(&self, j: usize) -> &[f64] {
        &self.ctrl[j * self.n_ctrl..(j + 1) * self.n_ctrl]
    }

    /// The knot span holding `s` (clamped to the domain), trying the cursor's span and the
    /// next one before a binary search.
    #[inline]
    fn span_of(&self, s: f64, cursor: &SpanCursor) -> usize {
        let k = cursor.span;
        if k != usize::MAX {
            let last = self.n_ctrl - 1;
            if s >= cursor.a && (s < cursor.b || k == last) {
                return k;
            }
            if k < last && s >= cursor.b && (s < self.knots[k + 2] || k + 1 == last) {
                return k + 1;
            }
        }
        find_span(self.n_ctrl, self.degree, &self.knots, s)
    }

    fn taylor(&self, span: usize, m: &mut Taylor) {
        span_taylor(span, self.degree, &self.knots, m);
    }

    /// Power-form coefficients of coordinate `j` on `span` into `out[..p + 1]`.
    #[inline]
    fn span_coefficients(&self, m: &Taylor, span: usize, j: usize, out: &mut [f64]) {
        let p = self.degree;
        let c = &self.ctrl[j * self.n_ctrl + span - p..j * self.n_ctrl + span + 1];
        if p == 3 {
            for (k, o) in out.iter_mut().enumerate().take(4) {
                *o = m[k][0] * c[0] + m[k][1] * c[1] + m[k][2] * c[2] + m[k][3] * c[3];
            }
            return;
        }
        for (k, o) in out.iter_mut().enumerate().take(p + 1) {
            *o = (0..=p).map(|r| m[k][r] * c[r]).sum();
        }
    }

    /// Moves the cursor onto `span`.
    fn enter(&self, span: usize, cursor: &mut SpanCursor) {
        let p = self.degree;
        let mut m: Taylor = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
        self.taylor(span, &mut m);
        for j in 0..self.dim {
            let mut o = [0.0; MAX_DEGREE + 1];
            self.span_coefficients(&m, span, j, &mut o);
            cursor.coef[j * (p + 1)..(j + 1) * (p + 1)].copy_from_slice(&o[..p + 1]);
        }
        cursor.span = span;
        cursor.a = self.knots[span];
        cursor.b = self.knots[span + 1];
    }

    /// Derivatives 0..=order (≤ 3) with respect to s at `s` (clamped to [0, 1]) into
    /// `out[k * dim + j]`, through `cursor` (which must only ever be used with this table
    /// since its last load, or be reset). No allocation; O(dim · p²) extra when `s` enters a
    /// new span.
    #[inline]
    pub fn evaluate(&self, s: f64, order: usize, out: &mut [f64], cursor: &mut SpanCursor) {
        let s = s.clamp(self.knots[0], self.knots[self.n_ctrl]);
        let span = self.span_of(s, cursor);
        if span != cursor.span {
            self.enter(span, cursor);
        }
        let x = s - cursor.a;
        let p = self.degree;
        let d = self.dim;
        let order = order.min(3);
        for j in 0..d {
            let c = &cursor.coef[j * (p + 1)..(j + 1) * (p + 1)];
            horner(c, x, order, d, j, out);
        }
    }

    /// Checks every coordinate against `[lower_j, upper_j]`, the speed bound `vmax_j` and the
    /// acceleration bound `amax_j` (∞: none) under `profile` over `duration_s`; returns the
    /// first violation found as `(coordinate, quantity, value, limit)`, with the exact extreme
    /// of the span where it occurs. Tiers as in the module docs. No allocation.
    pub fn check_within(
        &self,
        profile: TimeProfile,
        duration_s: f64,
        lower: &[f64],
        upper: &[f64],
        vmax: &[f64],
        amax: &[f64],
    ) -> Result<(), (usize, Quantity, f64, f64)> {
        self.check_speed(profile, duration_s, vmax)?;
        self.check_position(lower, upper)?;
        self.check_acceleration(profile, duration_s, amax)
    }

    /// Speeds: tiers 1–3 of the module docs.
    fn check_speed(&self, profile: TimeProfile, duration_s: f64, vmax: &[f64]) -> Result<(), (usize, Quantity, f64, f64)> {
        let (p, n, d) = (self.degree, self.n_ctrl, self.dim);
        let peak = profile.peak_rate() / duration_s;
        // Tier 1, one pass per coordinate. Comparisons folded with a non-short-circuit `&`
        // vectorize; a NaN fails them.
        let mut slow = [true; MAX_DOF];
        for j in 0..d {
            let c = &self.ctrl[j * n..(j + 1) * n];
            slow[j] = all_slow(c, &self.dscale[..n - 1], vmax[j] / peak);
        }
        if slow[..d].iter().all(|&b| b) {
            return Ok(());
        }
        // Tiers 2 and 3 over blocks of derivative points i (active on spans k = i+1..=i+p).
        // Per block: the largest rate on each span, shared by all coordinates, and from it
        // R_i = max rate over the spans where D_i is active; then per coordinate one
        // branch-free pass of |D_i| · R_i ≤ vmax (the span hulls of all spans at once), and
        // the exact test only on spans next to a failing D_i.
        const BLOCK: usize = 64;
        let mut rate = [0.0; BLOCK + MAX_DEGREE];
        let mut bound = [0.0; BLOCK];
        let mut exact = ExactSpan::new(self);
        let mut checked_to = [0usize; MAX_DOF]; // spans < this were tested exactly
        for i0 in (0..n - 1).step_by(BLOCK) {
            let len = BLOCK.min(n - 1 - i0);
            if slow[..d].iter().all(|&v| v) {
                break;
            }
            // rate[r]: span k = i0 + 1 + r (0 if outside [p, n − 1] or empty).
            for (r, v) in rate.iter_mut().enumerate().take(len + p) {
                let k = i0 + 1 + r;
                let (a, b) = if k >= p && k < n { (self.knots[k], self.knots[k + 1]) } else { (0.0, 0.0) };
                *v = if b > a { profile.peak_rate_on(a, b) / duration_s } else { 0.0 };
            }
            for (r, bnd) in bound.iter_mut().enumerate().take(len) {
                *bnd = rate[r..r + p].iter().fold(0.0, |m: f64, &v| m.max(v));
            }
            for j in (0..d).filter(|&j| !slow[j]) {
                let rate = SpeedBlock { i0, bound: &bound[..len], profile, duration_s };
                self.speed_block_exact(&mut exact, j, &rate, vmax[j], &mut checked_to[j])?;
            }
        }
        Ok(())
    }

    /// Tiers 2 and 3 of the speed check for coordinate `j` on one block of derivative points:
    /// the rated hulls `|D_i| · R_i ≤ vmax` at once, then the exact test on the spans next to
    /// each failing `D_i`, each span once (`checked_to`: spans below it were tested). Shared
    /// by [`ControlTable::check_within`] and the one-pass check (`screen`).
    fn speed_block_exact(
        &self,
        exact: &mut ExactSpan<'_>,
        j: usize,
        rate: &SpeedBlock<'_>,
        vmax: f64,
        checked_to: &mut usize,
    ) -> Result<(), (usize, Quantity, f64, f64)> {
        let (p, n) = (self.degree, self.n_ctrl);
        let (i0, len) = (rate.i0, rate.bound.len());
        let c = &self.ctrl[j * n + i0..j * n + i0 + len + 1];
        let sc = &self.dscale[i0..i0 + len];
        if all_slow_rated(c, sc, rate.bound, vmax) {
            return Ok(());
        }
        for r in 0..len {
            if (c[r + 1] - c[r]).abs() * sc[r] * rate.bound[r] <= vmax {
                continue;
            }
            let i = i0 + r;
            for k in (i + 1).max(p).max(*checked_to)..=(i + p).min(n - 1) {
                *checked_to = k + 1;
                let (a, b) = (self.knots[k], self.knots[k + 1]);
                if b <= a {
                    continue;
                }
                let rk = rate.profile.peak_rate_on(a, b) / rate.duration_s;
                let slope = exact.slope_max(k, j);
                if slope * rk > vmax {
                    return Err((j, Quantity::Speed, slope * rk, vmax));
                }
            }
        }
        Ok(())
    }

    /// Positions of coordinate `j`: span hulls, then the exact extremes on the spans whose
    /// hull crosses `[lo, hi]`. Shared by [`ControlTable::check_within`] and `screen`.
    fn position_row_exact(
        &self,
        exact: &mut ExactSpan<'_>,
        j: usize,
        lo: f64,
        hi: f64,
    ) -> Result<(), (usize, Quantity, f64, f64)> {
        let (p, n) = (self.degree, self.n_ctrl);
        let c = &self.ctrl[j * n..(j + 1) * n];
        for k in p..n {
            if self.knots[k + 1] <= self.knots[k] || all_within(&c[k - p..=k], lo, hi) {
                continue;
            }
            let (mn, mx) = exact.value_range(k, j);
            if mn < lo {
                return Err((j, Quantity::Position, mn, lo));
            }
            if mx > hi {
                return Err((j, Quantity::Position, mx, hi));
            }
        }
        Ok(())
    }

    /// Positions: the control points, then for coordinates whose control points leave the
    /// range the span hulls, then the exact extremes where a hull crosses a limit.
    fn check_position(&self, lower: &[f64], upper: &[f64]) -> Result<(), (usize, Quantity, f64, f64)> {
        let (n, d) = (self.n_ctrl, self.dim);
        let mut exact = ExactSpan::new(self);
        for j in 0..d {
            if !all_within(&self.ctrl[j * n..(j + 1) * n], lower[j], upper[j]) {
                self.position_row_exact(&mut exact, j, lower[j], upper[j])?;
            }
        }
        Ok(())
    }

    /// Accelerations `|q̈_j| = |g_j''(τ)| / T²` (`crate::spline::accel_bounds_with`), for
    /// coordinates with a finite limit. Tier 1: the hulls of q' (`D_i`) and q'' (`E_i`, the
    /// derivative's derivative points) times the profile's peak σ'² and |σ''|, valid when q'
    /// is continuous (no interior knot of multiplicity ≥ p). Then per span the exact bound the
    /// planner times with, its Bernstein enclosure first; a velocity jump at a knot fails.
    fn check_acceleration(&self, profile: TimeProfile, duration_s: f64, amax: &[f64]) -> Result<(), (usize, Quantity, f64, f64)> {
        let (p, n, d) = (self.degree, self.n_ctrl, self.dim);
        let t2 = duration_s * duration_s;
        let (r1, r2) = (profile.peak_rate(), profile.peak_accel());
        let mut exact = ExactSpan::new(self);
        // Joints left for the exact tier, their limits on |g''| = |q̈|·T², and the slope
        // from the left at the current span's start (for the velocity-jump test).
        let mut open = [false; MAX_DOF];
        let mut lim = [0.0; MAX_DOF];
        for j in (0..d).filter(|&j| amax[j].is_finite()) {
            lim[j] = amax[j] * t2;
            open[j] = p < 2 || {
                let (q1, q2) = self.slope_hulls(j);
                !(q2 * r1 * r1 + q1 * r2 <= lim[j])
            };
        }
        if !open[..d].iter().any(|&o| o) {
            return Ok(());
        }
        // Per span, shared by the joints: its τ-range and the profile's max σ'² and |σ''| there,
        // and the factors of the second-derivative points E_i = (D_{i+1} − D_i)·escale_i.
        const BLOCK: usize = 64;
        let mut tau = [0.0; BLOCK + 1];
        let mut rates = [(0.0, 0.0); BLOCK];
        let mut escale = [0.0; BLOCK + MAX_DEGREE];
        let (mut dpt, mut ept) = ([0.0; BLOCK + MAX_DEGREE], [0.0; BLOCK + MAX_DEGREE]);
        let mut k0 = p;
        tau[0] = profile.tau_at_s(self.knots[p]);
        while k0 < n {
            let len = BLOCK.min(n - k0);
            for r in 0..len {
                tau[r + 1] = profile.tau_at_s(self.knots[k0 + r + 1]);
                let (r1, r2) = profile_extremes_on(profile, tau[r], tau[r + 1]);
                rates[r] = (r1 * r1, r2);
            }
            // Points i = k0 − p + m, m < len + p − 1, active on the block's spans.
            let i0 = k0 - p;
            let m_len = len + p - 1;
            for (m, e) in escale.iter_mut().enumerate().take(m_len.saturating_sub(1)) {
                let i = i0 + m;
                *e = (p - 1) as f64 / (self.knots[i + p + 1] - self.knots[i + 2]);
            }
            for j in (0..d).filter(|&j| open[j]) {
                let c = &self.ctrl[j * n..(j + 1) * n];
                // |D_i| and |E_i| (∞ for a NaN, so that a comparison with them fails).
                let mut d_prev = 0.0;
                for m in 0..m_len {
                    let di = (c[i0 + m + 1] - c[i0 + m]) * self.dscale[i0 + m];
                    if m > 0 {
                        let e = ((di - d_prev) * escale[m - 1]).abs();
                        ept[m - 1] = if e.is_nan() { f64::INFINITY } else { e };
                    }
                    d_prev = di;
                    dpt[m] = if di.is_nan() { f64::INFINITY } else { di.abs() };
                }
                for r in 0..len {
                    let k = k0 + r;
                    let (a, b) = (self.knots[k], self.knots[k + 1]);
                    if b <= a {
                        continue;
                    }
                    // A knot of multiplicity ≥ p at the span start may carry a velocity jump.
                    if k > p && self.knots[k + 1 - p] == a {
                        let prev = (p..k).rev().find(|&i| self.knots[i + 1] > self.knots[i]).expect("a span before");
                        let (pc, ph) = exact.coefficients(prev, j);
                        let left = (1..=p).rev().fold(0.0, |acc, i| acc * ph + i as f64 * pc[i]);
                        if slope_jumps(left, exact.coefficients(k, j).0[1]) {
                            return Err((j, Quantity::Acceleration, f64::INFINITY, amax[j]));
                        }
                    }
                    // Tier 2: the hulls of q' and q'' active on the span (D_{k−p..k−1},
                    // E_{k−p..k−2}) with the span's rates; a NaN or ∞ fails.
                    let (r1sq, r2) = rates[r];
                    let (mut q1, mut q2) = (dpt[r], 0.0);
                    for m in r + 1..r + p {
                        q1 = if dpt[m] > q1 { dpt[m] } else { q1 };
                        q2 = if ept[m - 1] > q2 { ept[m - 1] } else { q2 };
                    }
                    if q2 * r1sq + q1 * r2 <= lim[j] {
                        continue;
                    }
                    // Tier 3: the power form's cheap bound, then the exact one.
                    let (cf, h) = exact.coefficients(k, j);
                    let cf = &cf[..=p];
                    let (ta, tb) = (tau[r], tau[r + 1]);
                    if span_accel_cheap(profile, ta, tb, cf, h) <= lim[j] {
                        continue;
                    }
                    if span_accel_peak(profile, a, ta, tb, cf, lim[j] / (1.0 + ACCEL_REL_TOL)) > lim[j] {
                        let peak = span_accel_peak(profile, a, ta, tb, cf, 0.0);
                        return Err((j, Quantity::Acceleration, peak / t2, amax[j]));
                    }
                }
            }
            tau[0] = tau[len];
            k0 += len;
        }
        Ok(())
    }

    /// `(max_i |D_i|, max_i |E_i|)` of coordinate `j`: hulls of dθ/ds and d²θ/ds² (∞ if a
    /// knot interval they divide by is empty, or a value is not finite). Needs p ≥ 2.
    fn slope_hulls(&self, j: usize) -> (f64, f64) {
        let (p, n) = (self.degree, self.n_ctrl);
        let c = &self.ctrl[j * n..(j + 1) * n];
        let (mut q1, mut q2, mut finite) = (0.0f64, 0.0f64, true);
        let mut prev = (c[1] - c[0]) * self.dscale[0];
        q1 = q1.max(prev.abs());
        finite &= prev.is_finite();
        for i in 1..n - 1 {
            let di = (c[i + 1] - c[i]) * self.dscale[i];
            let e = (p - 1) as f64 * (di - prev) / (self.knots[i + p] - self.knots[i + 1]);
            finite &= di.is_finite() & e.is_finite();
            q1 = q1.max(di.abs());
            q2 = q2.max(e.abs());
            prev = di;
        }
        if finite { (q1, q2) } else { (f64::INFINITY, f64::INFINITY) }
    }
}

/// Whether every value lies in `[lo, hi]` (a NaN does not). Branch-free over fixed-size
/// chunks, so it compiles to SIMD compares.
#[inline]
fn all_within(c: &[f64], lo: f64, hi: f64) -> bool {
    let mut miss = [0u64; 4];
    let chunks = c.chunks_exact(4);
    let tail = chunks.remainder().iter().fold(0u64, |m, &v| m | u64::from(!((v >= lo) & (v <= hi))));
    for q in chunks {
        let q: &[f64; 4] = q.try_into().expect("chunks of 4");
        for l in 0..4 {
            miss[l] |= u64::from(!((q[l] >= lo) & (q[l] <= hi)));
        }
    }
    miss.iter().fold(tail, |a, &b| a | b) == 0
}

/// Power forms of single spans for the exact tier; the Taylor matrix is shared by spans
/// with the same knot neighbourhood (all interior spans of a uniform vector).
/// The rates of one block of derivative points for the exact speed tier: `bound[r]` is
/// `R_{i0+r}`, the largest rate on the spans where `D_{i0+r}` is active.
struct SpeedBlock<'a> {
    i0: usize,
    bound: &'a [f64],
    profile: TimeProfile,
    duration_s: f64,
}

struct ExactSpan<'a> {
    table: &'a ControlTable,
    m: Taylor,
    /// Knot differences around the span `m` was made for.
    m_for: Option<[f64; 2 * MAX_DEGREE]>,
}

impl<'a> ExactSpan<'a> {
    fn new(table: &'a ControlTable) -> ExactSpan<'a> {
        ExactSpan { table, m: [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1], m_for: None }
    }

    /// Coefficients of coordinate `j` on span `k` and the span length.
    fn coefficients(&mut self, k: usize, j: usize) -> ([f64; MAX_DEGREE + 1], f64) {
        let t = self.table;
        let p = t.degree;
        let mut diffs = [0.0; 2 * MAX_DEGREE];
        for (i, df) in diffs.iter_mut().enumerate().take(2 * p) {
            *df = t.knots[k + 1 - p + i] - t.knots[k - p + i];
        }
        let same = self.m_for.is_some_and(|prev| {
            diffs[..2 * p].iter().zip(&prev[..2 * p]).all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(1e-300))
        });
        if !same {
            t.taylor(k, &mut self.m);
            self.m_for = Some(diffs);
        }
        let mut coef = [0.0; MAX_DEGREE + 1];
        t.span_coefficients(&self.m, k, j, &mut coef);
        (coef, t.knots[k + 1] - t.knots[k])
    }

    /// Largest |dθ_j/ds| on span `k` (see `span_extremes`).
    fn slope_max(&mut self, k: usize, j: usize) -> f64 {
        let p = self.table.degree;
        let (c, h) = self.coefficients(k, j);
        span_slope_max(&c[..p + 1], h)
    }

    /// Smallest and largest θ_j on span `k`.
    fn value_range(&mut self, k: usize, j: usize) -> (f64, f64) {
        let p = self.table.degree;
        let (c, h) = self.coefficients(k, j);
        let (lo, hi, _) = span_extremes(&c[..p + 1], h);
        (lo, hi)
    }
}

/// Whether `|c[i+1] − c[i]| · scale[i] · rate[i] ≤ limit` for every i (NaN: no).
#[inline]
fn all_slow_rated(c: &[f64], scale: &[f64], rate: &[f64], limit: f64) -> bool {
    let m = scale.len();
    let mut miss = 0u64;
    for i in 0..m {
        miss |= u64::from(!((c[i + 1] - c[i]).abs() * scale[i] * rate[i] <= limit));
    }
    miss == 0
}

/// Whether `|c[i+1] − c[i]| · scale[i] ≤ limit` for every i < scale.len() (NaN: no).
#[inline]
fn all_slow(c: &[f64], scale: &[f64], limit: f64) -> bool {
    let m = scale.len();
    let (a, b) = (&c[..m], &c[1..=m]);
    let (ac, bc, sc) = (a.chunks_exact(4), b.chunks_exact(4), scale.chunks_exact(4));
    let mut tail = 0u64;
    for ((&x, &y), &s) in ac.remainder().iter().zip(bc.remainder()).zip(sc.remainder()) {
        tail |= u64::from(!((y - x).abs() * s <= limit));
    }
    let mut miss = [0u64; 4];
    for ((x, y), s) in ac.zip(bc).zip(sc) {
        let (x, y, s): (&[f64; 4], &[f64; 4], &[f64; 4]) =
            (x.try_into().expect("4"), y.try_into().expect("4"), s.try_into().expect("4"));
        for l in 0..4 {
            miss[l] |= u64::from(!((y[l] - x[l]).abs() * s[l] <= limit));
        }
    }
    miss.iter().fold(tail, |p, &q| p | q) == 0
}
