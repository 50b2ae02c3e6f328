//! Exact joint-acceleration bounds of a time-scaled B-spline: the acceleration half of the
//! timing and the limit checks ([`super::speed_bounds_with`] is the speed half).
//!
//! # The problem
//! A joint spline q(s) of degree p, timed by s = σ(τ), τ = t/T, accelerates at
//! `q̈(t) = q''(s)·ṡ² + q'(s)·s̈ = [q''(σ(τ))·σ'(τ)² + q'(σ(τ))·σ''(τ)] / T² = g''(τ) / T²`
//! with `g(τ) = q(σ(τ))`. So `A = max_τ |g''(τ)|` does not depend on T, and `|q̈| ≤ a` holds at
//! every instant iff `T ≥ √(A / a)`. A knot u is a value of s; it sits at τ = σ⁻¹(u).
//!
//! # Exact per span
//! On a knot span `[u_k, u_{k+1}]` q is a polynomial of degree p in s. Over the span's τ-range
//! `[σ⁻¹(u_k), σ⁻¹(u_{k+1})]` every profile is a polynomial in τ on each of its phases (linear:
//! degree 1; trapezoid: degree 2 on its accelerating, cruising and braking phases; quintic:
//! degree 5). So on each (span, phase) piece g is a polynomial in τ of degree ≤ 5p, found
//! exactly by composing the two power forms (Horner's rule in polynomial arithmetic), and A
//! is the largest `max |P|` over the pieces of `P = g''`.
//!
//! `max |P|` on an interval comes from Bernstein branch and bound: the Bernstein
//! coefficients `b_i` of P on the interval enclose it (`min b ≤ P ≤ max b`) and the end ones
//! are values of P; halving the interval (de Casteljau) closes the gap between the largest
//! `|b_i|` and the largest value quadratically. A piece whose enclosure cannot beat the
//! largest value found by more than ε = 1e-12 (relative) is dropped with its enclosure as its
//! bound; the result is the largest such bound — never below the true maximum, at most ε
//! above it, up to the rounding of the coefficients (~1e-14 relative). No sampling: the bound
//! holds at every instant.
//!
//! A velocity jump at a knot (multiplicity ≥ p) is an infinite acceleration: the bound is ∞.
//!
//! Owns the bound and its pieces; used by [`super::min_duration`], the wire message's limit
//! check and [`super::ControlTable::check_within`], so planner and executor agree. Must not
//! allocate (the executor checks trajectories with it on receipt) and must not sample.

use super::TimeProfile;
use super::basis::{BasisDerivs, MAX_DEGREE, MAX_ORDER, basis_derivs, basis_derivs_n};

/// Relative tolerance of the branch and bound.
pub(crate) const ACCEL_REL_TOL: f64 = 1e-12;
/// Highest degree of σ in τ on one phase (the quintic).
const SIGMA_DEGREE: usize = 5;
/// Most coefficients of g = q ∘ σ on one piece.
const G_LEN: usize = SIGMA_DEGREE * MAX_DEGREE + 1;
/// Halvings per piece at most (~20 reach ε near a smooth peak; the rest is headroom).
const MAX_SPLITS: usize = 2000;
/// Depth of the branch-and-bound stack.
const STACK: usize = 64;
/// Largest condition of a piece's power form → Bernstein conversion before it is halved.
const MAX_KAPPA: f64 = 100.0;

/// Taylor matrix of a span: `m[k][r] = N^(k)_{span−p+r}(u_span) / k!`, so the power form of a
/// coordinate with control points `P` is `c_k = Σ_r m[k][r] P_{span−p+r}` in `(s − u_span)`.
pub(crate) type Taylor = [[f64; MAX_DEGREE + 1]; MAX_DEGREE + 1];

/// The Taylor matrix of `span` (degree `p`, `knots`) into `m`.
pub(crate) fn span_taylor(span: usize, p: usize, knots: &[f64], m: &mut Taylor) {
    basis_derivs_n(span, knots[span], p, knots, p, m);
    let mut fact = 1.0;
    for (k, row) in m.iter_mut().enumerate().take(p + 1).skip(1) {
        fact *= k as f64;
        for v in row.iter_mut().take(p + 1) {
            *v /= fact;
        }
    }
}

/// Whether the slope from the left at a knot, `left`, and from the right, `right` (both
/// dθ/ds), differ: a velocity jump. Exactly equal for knots of multiplicity < p; the
/// tolerance only absorbs rounding.
#[inline]
pub(crate) fn slope_jumps(left: f64, right: f64) -> bool {
    !((left - right).abs() <= 1e-9 * (1.0 + left.abs() + right.abs()))
}

/// `(max σ', max |σ''|)` over `τ ∈ [ta, tb]`, in closed form: σ' rises to its peak at ½ and
/// falls symmetrically (the trapezoid's flat top included), so its maximum is at the τ of the
/// range nearest ½; the quintic's σ'' = 60τ(1 − τ)(1 − 2τ) peaks at the ends or at
/// τ = (3 ∓ √3)/6; the trapezoid's |σ''| is its acceleration on the blends and 0 between.
pub(crate) fn profile_extremes_on(profile: TimeProfile, ta: f64, tb: f64) -> (f64, f64) {
    let rate = profile.eval(0.5f64.clamp(ta, tb))[1];
    let accel = match profile {
        TimeProfile::Linear => 0.0,
        TimeProfile::Quintic => {
            let s2 = |t: f64| (60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)).abs();
            let r = 3f64.sqrt() / 6.0;
            let mut m = s2(ta).max(s2(tb));
            for t in [0.5 - r, 0.5 + r] {
                if t > ta && t < tb {
                    m = m.max(s2(t));
                }
            }
            m
        }
        TimeProfile::Trapezoid { blend_fraction: f } => {
            if ta < f || tb > 1.0 - f {
                profile.peak_accel()
            } else {
                0.0
            }
        }
    };
    (rate, accel)
}

/// The triangle-inequality bound `max|q''| · max σ'² + max|q'| · max|σ''|` on one span
/// (power form `c` over `x ∈ [0, h]`, τ-range `[ta, tb]`): cheap, ≥ the exact
/// [`span_accel_peak`], tight on narrow spans. q' and q'' extremes are exact for p ≤ 3 (q'' is
/// linear, q' a parabola with its vertex), else triangle bounds of the power form.
pub(crate) fn span_accel_cheap(profile: TimeProfile, ta: f64, tb: f64, c: &[f64], h: f64) -> f64 {
    let p = c.len() - 1;
    if p == 0 {
        return 0.0;
    }
    let (r1, r2) = profile_extremes_on(profile, ta, tb);
    let q1 = super::poly::span_slope_max(c, h);
    let q2 = if p <= 3 {
        let (c2, c3) = (c.get(2).copied().unwrap_or(0.0), c.get(3).copied().unwrap_or(0.0));
        (2.0 * c2).abs().max((2.0 * c2 + 6.0 * c3 * h).abs())
    } else {
        let mut hk = 1.0;
        let mut m = 0.0;
        for (k, ck) in c.iter().enumerate().skip(2) {
            m += (k * (k - 1)) as f64 * ck.abs() * hk;
            hk *= h;
        }
        m
    };
    q2 * r1 * r1 + q1 * r2
}

/// `|g''|` at the middle of the span's τ-range: a value the acceleration takes (T = 1).
pub(crate) fn span_accel_mid(profile: TimeProfile, a: f64, ta: f64, tb: f64, c: &[f64]) -> f64 {
    let tm = 0.5 * (ta + tb);
    let [s, r1, r2, _] = profile.eval(tm);
    let x = s - a;
    let p = c.len() - 1;
    let (mut d1, mut d2) = (0.0, 0.0);
    for k in (1..=p).rev() {
        d1 = d1 * x + k as f64 * c[k];
        if k >= 2 {
            d2 = d2 * x + (k * (k - 1)) as f64 * c[k];
        }
    }
    (d2 * r1 * r1 + d1 * r2).abs()
}

/// An upper bound `U` on `max |g''(τ)|` over one knot span that starts at `a` (s) and covers
/// `τ ∈ [ta, tb]`, for `c`, the power form of q on the span in `(s − a)` (degree
/// `c.len() − 1`). `max ≤ U ≤ max(max, floor) · (1 + ε)`: a `floor` the caller does not need
/// to beat saves work. No allocation.
pub(crate) fn span_accel_peak(profile: TimeProfile, a: f64, ta: f64, tb: f64, c: &[f64], floor: f64) -> f64 {
    if c.len() < 2 || tb <= ta {
        return 0.0;
    }
    let (breaks, nb) = profile.phase_breaks();
    let mut ends = [ta, tb, tb, tb];
    let mut m = 1;
    for &x in &breaks[..nb] {
        if x > ta && x < tb {
            ends[m] = x;
            m += 1;
        }
    }
    ends[m] = tb;
    let (mut bound, mut attained) = (0.0f64, 0.0f64);
    // Pieces still to bound: (start, end, phase), the phase named by a τ inside it.
    let mut todo = [(0.0, 0.0, 0.0); 48];
    let mut len = 0;
    for w in ends[..=m].windows(2).rev() {
        if w[1] > w[0] {
            todo[len] = (w[0], w[1], 0.5 * (w[0] + w[1]));
            len += 1;
        }
    }
    while len > 0 {
        len -= 1;
        let (t0, t1, phase) = todo[len];
        // σ(t0 + x) − a on this phase: σ's Taylor form at t0, its constant the offset of
        // σ(t0) from the span start (exactly 0 at the span start: σ(ta) = a by definition).
        let (mut d, dd) = profile.local_poly(t0, phase);
        d[0] = if t0 == ta { 0.0 } else { profile.eval(t0)[0] - a };
        let mut g = [0.0; G_LEN];
        let glen = compose(c, &d[..=dd], &mut g);
        if glen < 3 {
            continue;
        }
        let mut pp = [0.0; G_LEN];
        for k in 0..glen - 2 {
            pp[k] = (k + 2) as f64 * (k + 1) as f64 * g[k + 2];
        }
        let mut b = [0.0; G_LEN];
        let kappa = bernstein(&pp[..glen - 2], t1 - t0, &mut b);
        // A power form over a wide interval loses digits to cancellation: halve the piece
        // until its power form is well conditioned (κ·n·2⁻⁵³ ≲ 1e-13).
        if kappa > MAX_KAPPA && t1 - t0 > 1e-9 && len + 2 <= todo.len() {
            let mid = 0.5 * (t0 + t1);
            todo[len] = (mid, t1, phase);
            todo[len + 1] = (t0, mid, phase);
            len += 2;
            continue;
        }
        let (u, v) = branch_and_bound(&b[..glen - 2], floor.max(attained));
        bound = bound.max(u);
        attained = attained.max(v);
    }
    bound
}

/// `out[..] = Σ_k c_k δ(x)^k` (Horner in polynomial arithmetic); returns its length.
fn compose(c: &[f64], delta: &[f64], out: &mut [f64; G_LEN]) -> usize {
    let p = c.len() - 1;
    let dd = delta.len() - 1;
    out.fill(0.0);
    out[0] = c[p];
    let mut len = 1;
    let mut tmp = [0.0; G_LEN];
    for k in (0..p).rev() {
        let new_len = len + dd;
        tmp[..new_len].fill(0.0);
        for (i, &gi) in out[..len].iter().enumerate() {
            for (l, &dl) in delta.iter().enumerate() {
                tmp[i + l] += gi * dl;
            }
        }
        tmp[0] += c[k];
        out[..new_len].copy_from_slice(&tmp[..new_len]);
        len = new_len;
    }
    len
}

/// Bernstein coefficients of `Σ a_k x^k` on `x ∈ [0, h]` into `b[..a.len()]`:
/// `b_i = Σ_{k ≤ i} C(i,k)/C(n,k) · a_k h^k`. Returns the condition of the conversion,
/// `Σ |a_k h^k| / max |b_i|` (1 when the terms do not cancel; ∞ for the zero polynomial).
fn bernstein(a: &[f64], h: f64, b: &mut [f64; G_LEN]) -> f64 {
    let n = a.len() - 1;
    b.fill(0.0);
    let (mut hk, mut cnk, mut terms) = (1.0, 1.0, 0.0);
    for (k, &ak) in a.iter().enumerate() {
        let ak = ak * hk;
        terms += ak.abs();
        // r = C(i,k)/C(n,k), from i = k upwards.
        let mut r = 1.0 / cnk;
        for (i, bi) in b.iter_mut().enumerate().take(n + 1).skip(k) {
            *bi += r * ak;
            r *= (i + 1) as f64 / (i + 1 - k) as f64;
        }
        hk *= h;
        cnk *= (n - k) as f64 / (k + 1) as f64;
    }
    let top = b[..=n].iter().fold(0.0f64, |m, &v| m.max(v.abs()));
    if terms == 0.0 { 1.0 } else { terms / top }
}

/// `(U, V)` for a polynomial given by its Bernstein coefficients `root` on an interval: U an
/// upper bound on max |P| within ε of `max(max |P|, floor)`, V the largest |P| found at a
/// point. See the module docs.
fn branch_and_bound(root: &[f64], floor: f64) -> (f64, f64) {
    let n = root.len() - 1;
    let ub = |c: &[f64]| c.iter().fold(0.0f64, |m, &v| m.max(v.abs()));
    let root_ub = ub(root);
    let mut attained = root[0].abs().max(root[n].abs());
    if n == 0 || !(root_ub > 0.0) {
        // Constant, zero, or not finite (NaN compares false: an infinite bound).
        return (if root_ub.is_nan() { f64::INFINITY } else { root_ub }, attained);
    }
    // Below the rounding of the coefficients nothing can be decided.
    let abs_tol = 1e-15 * root_ub;
    if root_ub <= floor.max(attained) * (1.0 + ACCEL_REL_TOL) + abs_tol {
        return (root_ub, attained);
    }
    let mut bound = attained;
    let mut stack = [[0.0; G_LEN]; STACK];
    stack[0][..=n].copy_from_slice(root);
    let (mut len, mut splits) = (1usize, 0usize);
    while len > 0 {
        len -= 1;
        let c = stack[len];
        let u = ub(&c[..=n]);
        let thr = floor.max(attained) * (1.0 + ACCEL_REL_TOL) + abs_tol;
        if u <= thr || splits >= MAX_SPLITS || len + 2 > STACK {
            bound = bound.max(u);
            continue;
        }
        // de Casteljau at ½: left half into l, right half into r.
        let (mut l, mut r, mut t) = ([0.0; G_LEN], [0.0; G_LEN], c);
        l[0] = t[0];
        r[n] = t[n];
        for lev in 1..=n {
            for i in 0..=n - lev {
                t[i] = 0.5 * (t[i] + t[i + 1]);
            }
            l[lev] = t[0];
            r[n - lev] = t[n - lev];
        }
        splits += 1;
        attained = attained.max(l[n].abs());
        // The more promising half is searched first (pushed last).
        let (first, second) = if ub(&l[..=n]) >= ub(&r[..=n]) { (r, l) } else { (l, r) };
        stack[len] = first;
        stack[len + 1] = second;
        len += 2;
    }
    (bound.max(attained), attained)
}

/// Upper bounds `A_j` on `|q̈_j| · T²` per joint over the whole motion (see the module docs:
/// at most 1e-12 relative above the true peak), for a spline given by its degree, knots and a
/// control-point accessor `ctrl(point, joint)`; ∞ for a joint whose velocity jumps at a knot.
/// Writes `out[..dim]`. Allocates nothing.
pub fn accel_bounds_with(
    degree: usize,
    knots: &[f64],
    n_ctrl: usize,
    dim: usize,
    ctrl: impl Fn(usize, usize) -> f64,
    profile: TimeProfile,
    out: &mut [f64],
) {
    let p = degree;
    let out = &mut out[..dim];
    out.fill(0.0);
    let mut m: Taylor = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
    let coef = |m: &Taylor, span: usize, j: usize| {
        let mut c = [0.0; MAX_DEGREE + 1];
        for (k, ck) in c.iter_mut().enumerate().take(p + 1) {
            *ck = (0..=p).map(|r| m[k][r] * ctrl(span - p + r, j)).sum();
        }
        c
    };
    // Pass 1: values the acceleration takes (mid-span), a floor below the maximum that lets
    // pass 2 skip every span whose cheap bound cannot reach it.
    let mut ta = 0.0;
    for span in p..n_ctrl {
        let (a, b) = (knots[span], knots[span + 1]);
        if b <= a {
            continue;
        }
        let tb = profile.tau_at_s(b);
        span_taylor(span, p, knots, &mut m);
        for (j, o) in out.iter_mut().enumerate() {
            *o = o.max(span_accel_mid(profile, a, ta, tb, &coef(&m, span, j)[..=p]));
        }
        ta = tb;
    }
    // Pass 2: velocity jumps, then per span the cheap bound and, where it exceeds the
    // largest value so far, the exact one.
    let mut left: BasisDerivs = [[0.0; MAX_DEGREE + 1]; MAX_ORDER + 1];
    let mut prev: Option<usize> = None;
    let mut ta = 0.0;
    for span in p..n_ctrl {
        let (a, b) = (knots[span], knots[span + 1]);
        if b <= a {
            continue;
        }
        let tb = profile.tau_at_s(b);
        span_taylor(span, p, knots, &mut m);
        for (j, o) in out.iter_mut().enumerate() {
            let c = coef(&m, span, j);
            if let Some(ps) = prev {
                let slope_left: f64 = (0..=p).map(|r| left[1][r] * ctrl(ps - p + r, j)).sum();
                if slope_jumps(slope_left, c[1]) {
                    *o = f64::INFINITY;
                }
            }
            if o.is_finite() && span_accel_cheap(profile, ta, tb, &c[..=p], b - a) > *o {
                *o = o.max(span_accel_peak(profile, a, ta, tb, &c[..=p], *o));
            }
        }
        // Slopes from the left at this span's end, for the jump test at the next span.
        basis_derivs(span, b, p, knots, 1, &mut left);
        prev = Some(span);
        ta = tb;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bernstein branch and bound against a brute-force scan of known polynomials.
    #[test]
    fn max_abs_matches_a_dense_scan() {
        let polys: [&[f64]; 5] =
            [&[0.3, -2.0, 1.5, 4.0, -3.0], &[0.0, 1.0, -1.0], &[1e-3, 0.0, 0.0, -7.0, 0.0, 9.0, -2.0], &[2.0], &[-1.0, 3.0]];
        for a in polys {
            for h in [0.05, 0.7, 1.0] {
                let n = 1_000_000;
                let scan = (0..=n)
                    .map(|k| {
                        let x = h * k as f64 / n as f64;
                        a.iter().rev().fold(0.0, |acc, &c| acc * x + c).abs()
                    })
                    .fold(0.0f64, f64::max);
                let mut b = [0.0; G_LEN];
                bernstein(a, h, &mut b);
                let (u, v) = branch_and_bound(&b[..a.len()], 0.0);
                assert!(u >= scan * (1.0 - 1e-13), "{a:?} on [0, {h}]: bound {u} below the scan {scan}");
                assert!(u <= scan * (1.0 + 1e-11), "{a:?} on [0, {h}]: bound {u} not tight vs {scan}");
                assert!(v <= u && v >= scan * (1.0 - 1e-9));
            }
        }
    }

    /// Composition against direct evaluation.
    #[test]
    fn compose_equals_evaluation() {
        let c = [0.5, -1.0, 2.0, 0.7];
        let d = [0.1, 0.3, -0.2, 0.05];
        let mut g = [0.0; G_LEN];
        let len = compose(&c, &d, &mut g);
        assert_eq!(len, 10);
        for x in [0.0, 0.3, -0.8, 1.7] {
            let dx = d.iter().rev().fold(0.0, |acc, &v| acc * x + v);
            let want = c.iter().rev().fold(0.0, |acc, &v| acc * dx + v);
            let got = g[..len].iter().rev().fold(0.0, |acc, &v| acc * x + v);
            assert!((want - got).abs() < 1e-12 * (1.0 + want.abs()), "{want} vs {got}");
        }
    }
}
