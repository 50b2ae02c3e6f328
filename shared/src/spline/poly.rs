//! The same curve as a B-spline, stored per knot span in power form:
//! `θ_j(s) = Σ_k c_{span,j,k} (s − u_span)^k` for `s ∈ [u_span, u_span+1)`.
//!
//! Why: de Boor / basis-function evaluation recomputes the basis (a triangle of divisions) at
//! every call; an executor samples the same trajectory thousands of times per second. The
//! power form costs one span lookup (O(1) with a hint, since time only moves forward) and a
//! Horner pass per joint, and it is exact: on each span a degree-p B-spline *is* a degree-p
//! polynomial, whose Taylor coefficients at the span start are `θ^(k)(u_span⁺)/k!`. The
//! conversion reads the B-spline once (O(spans · dim · p²)); [`PiecewisePoly::rebuild`] reuses
//! its buffers, so a preallocated table is refilled without allocating. BENCHMARKS.md has the
//! measured difference.

use super::basis::{MAX_DEGREE, basis_derivs_n};
use super::{BSpline, SplineError};

/// A piecewise polynomial equal to a clamped B-spline. See the module docs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PiecewisePoly {
    degree: usize,
    dim: usize,
    /// Span starts, plus the end (1.0).
    breaks: Vec<f64>,
    /// `coef[(span * dim + j) * (degree + 1) + k]`.
    coef: Vec<f64>,
}

impl PiecewisePoly {
    /// Converts a B-spline.
    pub fn from_bspline(sp: &BSpline) -> PiecewisePoly {
        let d = sp.dim();
        let mut p = PiecewisePoly::default();
        p.rebuild(sp.degree(), sp.knots(), sp.n_ctrl(), d, |i, j| sp.ctrl()[i * d + j]).expect("a valid B-spline converts");
        p
    }

    /// An empty table with room for `spans` spans of `dim` coordinates up to degree
    /// [`MAX_DEGREE`], so that [`PiecewisePoly::rebuild`] within that size never allocates.
    pub fn with_capacity(spans: usize, dim: usize) -> PiecewisePoly {
        PiecewisePoly {
            degree: 0,
            dim: 0,
            breaks: Vec::with_capacity(spans + 1),
            coef: Vec::with_capacity(spans * dim * (MAX_DEGREE + 1)),
        }
    }

    /// Refills from a B-spline given by degree, knots and a control accessor
    /// `ctrl(point, joint)` (e.g. the wire message, read in place). The knots must form a
    /// valid clamped vector (as checked by the message's `validate`).
    pub fn rebuild(
        &mut self,
        degree: usize,
        knots: &[f64],
        n_ctrl: usize,
        dim: usize,
        ctrl: impl Fn(usize, usize) -> f64,
    ) -> Result<(), SplineError> {
        if degree == 0 || degree > MAX_DEGREE {
            return Err(SplineError::BadDegree { degree, max: MAX_DEGREE });
        }
        if knots.len() != n_ctrl + degree + 1 {
            return Err(SplineError::KnotCount { knots: knots.len(), expected: n_ctrl + degree + 1 });
        }
        let p = degree;
        self.degree = p;
        self.dim = dim;
        self.breaks.clear();
        self.coef.clear();
        // Taylor matrix of the span: m[k][r] = N^(k)_{span−p+r}(a) / k!. It depends only on
        // the knot differences around the span, so spans of a uniform knot vector share it:
        // recompute only when the neighbourhood changes (the ends of a clamped vector).
        let mut m = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
        let mut prev_diffs = [f64::NAN; 2 * MAX_DEGREE];
        let stride = dim * (p + 1);
        let mut w = 0; // write position in `coef`
        for span in p..n_ctrl {
            let (a, b) = (knots[span], knots[span + 1]);
            if b <= a {
                continue;
            }
            self.breaks.push(a);
            let mut diffs = [0.0; 2 * MAX_DEGREE];
            for (k, d) in diffs.iter_mut().enumerate().take(2 * p) {
                *d = knots[span + 1 - p + k] - knots[span - p + k];
            }
            let same = diffs[..2 * p].iter().zip(&prev_diffs[..2 * p]).all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(1e-300));
            if !same {
                basis_derivs_n(span, a, p, knots, p, &mut m);
                let mut fact = 1.0;
                for (k, row) in m.iter_mut().enumerate().take(p + 1) {
                    if k > 0 {
                        fact *= k as f64;
                    }
                    for v in row.iter_mut().take(p + 1) {
                        *v /= fact;
                    }
                }
                prev_diffs = diffs;
            }
            // Grow without reallocating when the capacity was reserved.
            if self.coef.len() < w + stride {
                self.coef.resize(w + stride, 0.0);
            }
            let out = &mut self.coef[w..w + stride];
            if p == 3 {
                // The common case, unrolled.
                let mm: [[f64; 4]; 4] = core::array::from_fn(|k| [m[k][0], m[k][1], m[k][2], m[k][3]]);
                let s0 = span - 3;
                for j in 0..dim {
                    let c = [ctrl(s0, j), ctrl(s0 + 1, j), ctrl(s0 + 2, j), ctrl(s0 + 3, j)];
                    let o = &mut out[j * 4..j * 4 + 4];
                    for k in 0..4 {
                        o[k] = mm[k][0] * c[0] + mm[k][1] * c[1] + mm[k][2] * c[2] + mm[k][3] * c[3];
                    }
                }
                w += stride;
                continue;
            }
            for j in 0..dim {
                let mut c = [0.0; MAX_DEGREE + 1];
                for (r, cr) in c.iter_mut().enumerate().take(p + 1) {
                    *cr = ctrl(span - p + r, j);
                }
                let o = &mut out[j * (p + 1)..(j + 1) * (p + 1)];
                for k in 0..=p {
                    let row = &m[k];
                    let mut v = 0.0;
                    for r in 0..=p {
                        v += row[r] * c[r];
                    }
                    o[k] = v;
                }
            }
            w += stride;
        }
        self.coef.truncate(w);
        self.breaks.push(knots[n_ctrl]);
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

    /// Number of (non-empty) spans.
    pub fn spans(&self) -> usize {
        self.breaks.len().saturating_sub(1)
    }

    /// The span containing s, starting the search at `hint` (updated): O(1) when s moves
    /// forward a little between calls, binary search otherwise.
    #[inline]
    pub fn span_at(&self, s: f64, hint: &mut usize) -> usize {
        let n = self.spans();
        let mut i = (*hint).min(n - 1);
        if s >= self.breaks[i] && (i + 1 == n || s < self.breaks[i + 1]) {
            return i;
        }
        if i + 1 < n && s >= self.breaks[i + 1] && (i + 2 >= n || s < self.breaks[i + 2]) {
            *hint = i + 1;
            return i + 1;
        }
        // Binary search: last break ≤ s.
        let (mut lo, mut hi) = (0usize, n);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if s < self.breaks[mid] {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        i = lo;
        *hint = i;
        i
    }

    /// Derivatives 0..=order (≤ 3) at `s` (clamped to [0, 1]) into `out[k * dim + j]`,
    /// using and updating the span `hint`. No allocation.
    #[inline]
    pub fn evaluate_hint(&self, s: f64, order: usize, out: &mut [f64], hint: &mut usize) {
        let s = s.clamp(self.breaks[0], self.breaks[self.breaks.len() - 1]);
        let i = self.span_at(s, hint);
        let x = s - self.breaks[i];
        let p = self.degree;
        let d = self.dim;
        let order = order.min(3);
        let base = i * d * (p + 1);
        for j in 0..d {
            let c = &self.coef[base + j * (p + 1)..base + (j + 1) * (p + 1)];
            horner(c, x, order, d, j, out);
        }
    }

    /// Per coordinate j: the smallest and largest value over s ∈ [0, 1], and an upper bound
    /// on `|dθ_j/ds| · σ'` under `profile` (multiply by 1/T for the speed bound of duration
    /// T). Exact per span for degree ≤ 3 (values and slopes at the ends and at the interior
    /// critical points); for higher degrees the per-span triangle-inequality bound. Writes
    /// `min[..dim]`, `max[..dim]`, `speed[..dim]`; no allocation.
    pub fn extremes(&self, profile: super::TimeProfile, min: &mut [f64], max: &mut [f64], speed: &mut [f64]) {
        let d = self.dim;
        min[..d].fill(f64::INFINITY);
        max[..d].fill(f64::NEG_INFINITY);
        speed[..d].fill(0.0);
        for i in 0..self.spans() {
            let rate = profile.peak_rate_on(self.breaks[i], self.breaks[i + 1]);
            for j in 0..d {
                let (lo, hi, s) = self.span_extremes(i, j);
                min[j] = min[j].min(lo);
                max[j] = max[j].max(hi);
                speed[j] = speed[j].max(s * rate);
            }
        }
    }

    /// Checks every coordinate against `[lower_j, upper_j]` and the speed bound `vmax_j`
    /// under `profile` over `duration_s`; returns the first violation as
    /// `(coordinate, is_speed, value, limit)`. The same bounds as [`PiecewisePoly::extremes`],
    /// computed faster: each span is first tested through the convex hull of its Bézier form
    /// (cubic: `b0 = c0, b1 = c0 + c1 h/3, b2 = c0 + 2c1 h/3 + c2 h²/3, b3 = q(h)`; the slope's
    /// Bézier points are `3 (b_{i+1} − b_i) / h`), and only spans whose hull touches a limit
    /// get the exact test. No allocation.
    pub fn check_within(
        &self,
        profile: super::TimeProfile,
        duration_s: f64,
        lower: &[f64],
        upper: &[f64],
        vmax: &[f64],
    ) -> Result<(), (usize, bool, f64, f64)> {
        let p = self.degree;
        let d = self.dim;
        for i in 0..self.spans() {
            let (a, b) = (self.breaks[i], self.breaks[i + 1]);
            let h = b - a;
            let rate = profile.peak_rate_on(a, b) / duration_s;
            for j in 0..d {
                if p == 3 {
                    let base = (i * d + j) * 4;
                    let c = &self.coef[base..base + 4];
                    let b0 = c[0];
                    let b1 = c[0] + c[1] * h / 3.0;
                    let b2 = c[0] + 2.0 * c[1] * h / 3.0 + c[2] * h * h / 3.0;
                    let b3 = c[0] + h * (c[1] + h * (c[2] + h * c[3]));
                    let (lo, hi) = (b0.min(b1).min(b2).min(b3), b0.max(b1).max(b2).max(b3));
                    let s = 3.0 / h * (b1 - b0).abs().max((b2 - b1).abs()).max((b3 - b2).abs());
                    if lo >= lower[j] && hi <= upper[j] && s * rate <= vmax[j] {
                        continue;
                    }
                }
                // Exact on this span.
                let (mn, mx, sp) = self.span_extremes(i, j);
                if mn < lower[j] {
                    return Err((j, false, mn, lower[j]));
                }
                if mx > upper[j] {
                    return Err((j, false, mx, upper[j]));
                }
                if sp * rate > vmax[j] {
                    return Err((j, true, sp * rate, vmax[j]));
                }
            }
        }
        Ok(())
    }

    /// Extremes of coordinate `j` on span `i` (see [`span_extremes`]).
    fn span_extremes(&self, i: usize, j: usize) -> (f64, f64, f64) {
        let p = self.degree;
        let base = (i * self.dim + j) * (p + 1);
        span_extremes(&self.coef[base..base + p + 1], self.breaks[i + 1] - self.breaks[i])
    }

    /// [`PiecewisePoly::evaluate_hint`] without a hint (binary search).
    #[inline]
    pub fn evaluate(&self, s: f64, order: usize, out: &mut [f64]) {
        let mut hint = 0;
        self.evaluate_hint(s, order, out, &mut hint);
    }
}

/// Extremes of one span's power form `c[..p + 1]` over `x ∈ [0, h]`: (smallest value, largest
/// value, largest |slope|). Exact for degree ≤ 3 (ends and interior critical points); for
/// higher degrees a triangle-inequality bound.
pub(crate) fn span_extremes(c: &[f64], h: f64) -> (f64, f64, f64) {
    let p = c.len() - 1;
    let val = |x: f64| c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck);
    let slope = |x: f64| (1..=p).rev().fold(0.0, |acc, k| acc * x + k as f64 * c[k]);
    let (mut lo, mut hi) = (val(0.0).min(val(h)), val(0.0).max(val(h)));
    let mut smax = slope(0.0).abs().max(slope(h).abs());
    if p <= 3 {
        let (c1, c2, c3) = (c.get(1).copied().unwrap_or(0.0), c.get(2).copied().unwrap_or(0.0), c.get(3).copied().unwrap_or(0.0));
        let mut crit = |x: f64| {
            if x > 0.0 && x < h {
                let v = val(x);
                lo = lo.min(v);
                hi = hi.max(v);
            }
        };
        if c3.abs() > 1e-300 {
            let disc = 4.0 * c2 * c2 - 12.0 * c3 * c1;
            if disc >= 0.0 {
                let r = disc.sqrt();
                crit((-2.0 * c2 + r) / (6.0 * c3));
                crit((-2.0 * c2 - r) / (6.0 * c3));
            }
            let xv = -c2 / (3.0 * c3);
            if xv > 0.0 && xv < h {
                smax = smax.max(slope(xv).abs());
            }
        } else if c2.abs() > 1e-300 {
            crit(-c1 / (2.0 * c2));
        }
    } else {
        let (mut bound_v, mut bound_s, mut hk) = (0.0, 0.0, 1.0);
        for k in 1..=p {
            bound_s += k as f64 * c[k].abs() * hk;
            hk *= h;
            bound_v += c[k].abs() * hk;
        }
        lo = lo.min(c[0] - bound_v);
        hi = hi.max(c[0] + bound_v);
        smax = smax.max(bound_s);
    }
    (lo, hi, smax)
}

/// The largest |slope| of one span's power form `c[..p + 1]` over `x ∈ [0, h]`: the third
/// value of [`span_extremes`], without the value extremes (no square root).
pub(crate) fn span_slope_max(c: &[f64], h: f64) -> f64 {
    let p = c.len() - 1;
    if p > 3 {
        return span_extremes(c, h).2;
    }
    let (c1, c2, c3) = (c.get(1).copied().unwrap_or(0.0), c.get(2).copied().unwrap_or(0.0), c.get(3).copied().unwrap_or(0.0));
    let slope = |x: f64| c1 + x * (2.0 * c2 + x * 3.0 * c3);
    let mut smax = c1.abs().max(slope(h).abs());
    if c3.abs() > 1e-300 {
        let xv = -c2 / (3.0 * c3);
        if xv > 0.0 && xv < h {
            smax = smax.max(slope(xv).abs());
        }
    }
    smax
}

/// Evaluates the power-form polynomial `c[0] + c[1] x + … + c[p] x^p` and its derivatives up
/// to `order` (≤ 3) at `x` by Horner's rule, all four together, into `out[k * d + j]`. The
/// one evaluation kernel of [`PiecewisePoly`] and the executor's `ControlTable`.
#[inline(always)]
pub(crate) fn horner(c: &[f64], x: f64, order: usize, d: usize, j: usize, out: &mut [f64]) {
    let p = c.len() - 1;
    let (mut v0, mut v1, mut v2, mut v3) = (c[p], 0.0, 0.0, 0.0);
    for k in (0..p).rev() {
        v3 = v3 * x + v2;
        v2 = v2 * x + v1;
        v1 = v1 * x + v0;
        v0 = v0 * x + c[k];
    }
    out[j] = v0;
    if order >= 1 {
        out[d + j] = v1;
    }
    if order >= 2 {
        out[2 * d + j] = 2.0 * v2;
    }
    if order >= 3 {
        out[3 * d + j] = 6.0 * v3;
    }
}
