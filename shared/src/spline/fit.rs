//! Least-squares spline fits through samples (eq 4.24–4.25): find control points x minimising
//! `Σ_k ‖θ(s_k, x) − y_k‖²` (+ an optional smoothing term `μ Σ ‖x_{i+1} − 2x_i + x_{i−1}‖²`).
//!
//! The design matrix `B[k, i] = N_{i,p}(s_k)` has p + 1 nonzeros per row, so the normal
//! matrix `BᵀB` is banded and well conditioned when every basis function sees samples
//! (Schoenberg–Whitney); it is solved once by Cholesky for all coordinates together.
//! Multi-segment fits with C^k continuity are single fits on a knot vector with multiplicity
//! p − k at the breaks, split afterwards: the continuity then holds exactly, not by penalty.

use nalgebra::{Cholesky, DMatrix};

use super::basis::{BasisDerivs, MAX_DEGREE, MAX_ORDER, basis_derivs, find_span};
use super::bspline::check_knots;
use super::{BSpline, MultiSegment, SplineError};

/// Options of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Make the curve pass exactly through the first and last samples (which must be at
    /// s = 0 and s = 1).
    pub fix_endpoints: bool,
    /// Weight μ of the second-difference smoothing term (0 = pure least squares).
    pub smoothing: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { fix_endpoints: false, smoothing: 0.0 }
    }
}

/// How well a fit matches its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitReport {
    /// Largest |θ_j(s_k) − y_kj| over samples and coordinates.
    pub max_error: f64,
    /// Root mean square over samples and coordinates.
    pub rms_error: f64,
}

/// Fits a spline with the given knot vector through samples `y` (point-major, `s.len()`
/// points of dimension `dim`) at parameters `s` ∈ [0, 1].
pub fn fit_with_knots(
    s: &[f64],
    y: &[f64],
    dim: usize,
    degree: usize,
    knots: Vec<f64>,
    opts: FitOptions,
) -> Result<(BSpline, FitReport), SplineError> {
    if degree == 0 || degree > MAX_DEGREE {
        return Err(SplineError::BadDegree { degree, max: MAX_DEGREE });
    }
    if dim == 0 {
        return Err(SplineError::BadDimension { dim });
    }
    let m = s.len();
    if y.len() != m * dim {
        return Err(SplineError::Samples { reason: format!("{} values for {m} samples of dimension {dim}", y.len()) });
    }
    if let Some(k) = s.iter().position(|v| !(v.is_finite() && (0.0..=1.0).contains(v))) {
        return Err(SplineError::Samples { reason: format!("sample parameter s[{k}] = {} is outside [0, 1]", s[k]) });
    }
    if let Some(k) = y.iter().position(|v| !v.is_finite()) {
        return Err(SplineError::Samples {
            reason: format!("sample value {} (sample {}, coordinate {}) is not finite", y[k], k / dim, k % dim),
        });
    }
    check_knots(&knots, degree)?;
    let n = knots.len() - degree - 1;
    if opts.fix_endpoints && (m < 2 || s[0] != 0.0 || s[m - 1] != 1.0) {
        return Err(SplineError::Samples {
            reason: "fix_endpoints needs the first sample at s = 0 and the last at s = 1".into(),
        });
    }
    let (lo, hi) = if opts.fix_endpoints { (1, n - 1) } else { (0, n) };
    let nf = hi - lo; // free control points
    if nf == 0 {
        let mut ctrl = Vec::with_capacity(n * dim);
        ctrl.extend_from_slice(&y[..dim]);
        ctrl.extend_from_slice(&y[(m - 1) * dim..]);
        let sp = BSpline::new(degree, dim, knots, ctrl)?;
        let rep = report(&sp, s, y);
        return Ok((sp, rep));
    }
    let mut ata = DMatrix::<f64>::zeros(nf, nf);
    let mut atb = DMatrix::<f64>::zeros(nf, dim);
    let mut ders: BasisDerivs = [[0.0; MAX_DEGREE + 1]; MAX_ORDER + 1];
    let mut rhs = vec![0.0; dim];
    for k in 0..m {
        let span = find_span(n, degree, &knots, s[k]);
        basis_derivs(span, s[k], degree, &knots, 0, &mut ders);
        let first = span - degree;
        // Right-hand side with the fixed endpoints moved over.
        rhs.copy_from_slice(&y[k * dim..(k + 1) * dim]);
        if opts.fix_endpoints {
            for r in 0..=degree {
                let i = first + r;
                if i == 0 || i == n - 1 {
                    let fixed = if i == 0 { &y[..dim] } else { &y[(m - 1) * dim..] };
                    for j in 0..dim {
                        rhs[j] -= ders[0][r] * fixed[j];
                    }
                }
            }
        }
        for r in 0..=degree {
            let i = first + r;
            if i < lo || i >= hi {
                continue;
            }
            let bi = ders[0][r];
            for c in 0..=degree {
                let i2 = first + c;
                if i2 < lo || i2 >= hi {
                    continue;
                }
                ata[(i - lo, i2 - lo)] += bi * ders[0][c];
            }
            for j in 0..dim {
                atb[(i - lo, j)] += bi * rhs[j];
            }
        }
    }
    if opts.smoothing > 0.0 && nf >= 3 {
        // μ DᵀD with D the second-difference operator on the free points.
        let mu = opts.smoothing;
        for i in 1..nf - 1 {
            let idx = [i - 1, i, i + 1];
            let w = [1.0, -2.0, 1.0];
            for a in 0..3 {
                for b in 0..3 {
                    ata[(idx[a], idx[b])] += mu * w[a] * w[b];
                }
            }
        }
    }
    let chol = Cholesky::new(ata).ok_or(SplineError::Underdetermined { n_ctrl: n, samples: m })?;
    let x = chol.solve(&atb);
    if x.iter().any(|v| !v.is_finite()) {
        return Err(SplineError::Underdetermined { n_ctrl: n, samples: m });
    }
    let mut ctrl = Vec::with_capacity(n * dim);
    if opts.fix_endpoints {
        ctrl.extend_from_slice(&y[..dim]);
    }
    for i in 0..nf {
        for j in 0..dim {
            ctrl.push(x[(i, j)]);
        }
    }
    if opts.fix_endpoints {
        ctrl.extend_from_slice(&y[(m - 1) * dim..]);
    }
    let sp = BSpline::new(degree, dim, knots, ctrl)?;
    let rep = report(&sp, s, y);
    Ok((sp, rep))
}

/// Fits with `n_ctrl` control points on a clamped uniform knot vector.
pub fn fit(
    s: &[f64],
    y: &[f64],
    dim: usize,
    degree: usize,
    n_ctrl: usize,
    opts: FitOptions,
) -> Result<(BSpline, FitReport), SplineError> {
    if n_ctrl < degree + 1 {
        return Err(SplineError::TooFewControlPoints { n_ctrl, degree });
    }
    fit_with_knots(s, y, dim, degree, BSpline::uniform_knots(degree, n_ctrl), opts)
}

/// Fits `n_seg` segments of `n_ctrl_per_seg` control points each on equal parts of [0, 1],
/// joined with C^`continuity` continuity (0 ≤ continuity < degree), exactly.
#[allow(clippy::too_many_arguments)] // the fit's data and its shape: each is one number of the problem
pub fn fit_segments(
    s: &[f64],
    y: &[f64],
    dim: usize,
    degree: usize,
    n_seg: usize,
    n_ctrl_per_seg: usize,
    continuity: usize,
    opts: FitOptions,
) -> Result<(MultiSegment, FitReport), SplineError> {
    if n_seg == 0 {
        return Err(SplineError::Segments { reason: "n_seg must be at least 1".into() });
    }
    if continuity >= degree {
        return Err(SplineError::Segments {
            reason: format!("C{continuity} continuity needs degree > {continuity}, got {degree}"),
        });
    }
    if n_ctrl_per_seg < degree + 1 {
        return Err(SplineError::TooFewControlPoints { n_ctrl: n_ctrl_per_seg, degree });
    }
    let inner = n_ctrl_per_seg - degree - 1;
    let mut knots = vec![0.0; degree + 1];
    for q in 0..n_seg {
        let (a, b) = (q as f64 / n_seg as f64, (q + 1) as f64 / n_seg as f64);
        for i in 1..=inner {
            knots.push(a + (b - a) * i as f64 / (inner + 1) as f64);
        }
        if q + 1 < n_seg {
            knots.extend(std::iter::repeat_n(b, degree - continuity));
        }
    }
    knots.extend(std::iter::repeat_n(1.0, degree + 1));
    let (sp, rep) = fit_with_knots(s, y, dim, degree, knots, opts)?;
    let breaks: Vec<f64> = (1..n_seg).map(|q| q as f64 / n_seg as f64).collect();
    Ok((MultiSegment::split(&sp, &breaks)?, rep))
}

fn report(sp: &BSpline, s: &[f64], y: &[f64]) -> FitReport {
    let d = sp.dim();
    let mut v = vec![0.0; d];
    let (mut max, mut sum) = (0.0f64, 0.0);
    for (k, &sk) in s.iter().enumerate() {
        sp.position(sk, &mut v);
        for j in 0..d {
            let e = (v[j] - y[k * d + j]).abs();
            max = max.max(e);
            sum += e * e;
        }
    }
    FitReport { max_error: max, rms_error: (sum / (s.len() * d).max(1) as f64).sqrt() }
}
