//! Gaussian-process regression: the surrogate of one black-box constraint (chapter 7, §7.3.1,
//! "GPR \[157\]").
//!
//! Model: g(u) ~ GP(m, k) with inputs u ∈ [0, 1]^d (the box normalised) and outputs
//! standardised, y = (g − ḡ)/s. The kernel is anisotropic (one length scale ℓ_i per axis):
//!
//! - Matérn 5/2 (default): k(r) = σ_f² (1 + √5 r + 5r²/3) e^{−√5 r},
//! - squared exponential: k(r) = σ_f² e^{−r²/2},
//!
//! with r² = Σ_i (u_i − u'_i)²/ℓ_i², and observation noise σ_n² on the diagonal. With
//! K = K_f + σ_n² I, L Lᵀ = K and α = K⁻¹ y, the posterior at u* is (Rasmussen & Williams,
//! Alg. 2.1)
//!
//! μ(u*) = k*ᵀ α,  σ²(u*) = k(u*, u*) − ‖L⁻¹ k*‖².
//!
//! The hyperparameters θ = (log ℓ, log σ_f², log σ_n²) maximise the log marginal likelihood
//! log p(y|θ) = −½ yᵀα − Σ log L_ii − (n/2) log 2π, whose gradient is
//! ∂/∂θ_j = ½ tr((ααᵀ − K⁻¹) ∂K/∂θ_j); each θ_j lives in a box (mapped through a logistic
//! function, so the optimiser is unconstrained) and is found by BFGS from a default start and
//! from the previous fit (warm start; alone once the data set is large). Cholesky, triangular solves and the prediction loop are
//! hand-written on a packed row-major triangle: they are this module's hot path.
//!
//! Owns: the fit and the posterior. Does not know about candidates, feasibility or files.

use core::fmt;

/// Covariance function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// Matérn ν = 5/2: twice differentiable sample paths (the default).
    #[default]
    Matern52,
    /// Squared exponential: infinitely smooth sample paths.
    #[value(name = "squared_exp", alias = "se", alias = "rbf")]
    SquaredExp,
}

impl Kernel {
    /// The kernel named in a config: `matern52` or `squared_exp`.
    pub fn from_name(name: &str) -> Option<Kernel> {
        match name {
            "matern52" => Some(Kernel::Matern52),
            "squared_exp" | "se" | "rbf" => Some(Kernel::SquaredExp),
            _ => None,
        }
    }

    /// k(r)/σ_f² from r².
    #[inline]
    fn unit(self, r2: f64) -> f64 {
        match self {
            Kernel::Matern52 => {
                let r = (5.0 * r2).sqrt();
                (1.0 + r + r * r / 3.0) * (-r).exp()
            }
            Kernel::SquaredExp => (-0.5 * r2).exp(),
        }
    }

    /// h(r) with ∂(k/σ_f²)/∂(log ℓ_i) = h(r)·(Δ_i/ℓ_i)².
    #[inline]
    fn dlog_len(self, r2: f64) -> f64 {
        match self {
            Kernel::Matern52 => {
                let r = (5.0 * r2).sqrt();
                (5.0 / 3.0) * (1.0 + r) * (-r).exp()
            }
            Kernel::SquaredExp => (-0.5 * r2).exp(),
        }
    }
}

/// Bounds and effort of the hyperparameter fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpSettings {
    /// Covariance function.
    pub kernel: Kernel,
    /// Length scales in normalised input units (the box is [0, 1] per axis).
    pub length_bounds: (f64, f64),
    /// Signal variance σ_f² of the standardised outputs.
    pub signal_bounds: (f64, f64),
    /// Noise variance σ_n² of the standardised outputs.
    pub noise_bounds: (f64, f64),
    /// BFGS iterations per start.
    pub max_iterations: usize,
    /// BFGS iterations of a refit from the previous fit alone (above `WARM_ONLY_ABOVE` (60)
    /// points, where the data changed little since and each step costs O(n³)).
    pub warm_iterations: usize,
    /// The observation noise's standard deviation is never below this (output units, not
    /// standardised; 0: only `noise_bounds` apply). A caller's hint of the measurement
    /// scatter, so that a few lucky agreements cannot make the surrogate trust one trial.
    pub noise_floor_sd: f64,
}

impl Default for GpSettings {
    fn default() -> Self {
        GpSettings {
            kernel: Kernel::Matern52,
            length_bounds: (0.01, 20.0),
            signal_bounds: (0.01, 100.0),
            noise_bounds: (1e-8, 1.0),
            max_iterations: 50,
            warm_iterations: 15,
            noise_floor_sd: 0.0,
        }
    }
}

/// Kernel hyperparameters (natural units; lengths in normalised input units, variances of
/// the standardised outputs).
#[derive(Debug, Clone, PartialEq)]
pub struct Hyper {
    /// ℓ_i per input axis.
    pub length: Vec<f64>,
    /// σ_f².
    pub signal_var: f64,
    /// σ_n².
    pub noise_var: f64,
}

impl Hyper {
    /// The default start: ℓ = 0.3 on every axis, σ_f² = 1, σ_n² = 1e-4.
    pub fn start(dim: usize) -> Hyper {
        Hyper { length: vec![0.3; dim], signal_var: 1.0, noise_var: 1e-4 }
    }
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq)]
pub enum GpError {
    /// No data.
    Empty,
    /// Inputs and outputs disagree in count, or an input has the wrong dimension.
    Shape(String),
    /// An input or output is NaN or infinite.
    NotFinite {
        /// Which observation.
        index: usize,
    },
    /// K is not positive definite even with the largest noise.
    NotPositiveDefinite,
}

impl fmt::Display for GpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GpError::Empty => f.write_str("no observations"),
            GpError::Shape(s) => write!(f, "shape mismatch: {s}"),
            GpError::NotFinite { index } => write!(f, "observation {index} is not finite"),
            GpError::NotPositiveDefinite => f.write_str("covariance matrix is not positive definite"),
        }
    }
}

impl core::error::Error for GpError {}

/// Above this many observations a refit starts from the previous hyperparameters only.
pub const WARM_ONLY_ABOVE: usize = 60;

/// Jitter added to the diagonal on top of σ_n² (relative to σ_f²).
const JITTER: f64 = 1e-10;

/// A fitted GP (posterior given the data).
#[derive(Debug, Clone)]
pub struct Gp {
    kernel: Kernel,
    dim: usize,
    n: usize,
    /// Inputs, n × d row-major.
    x: Vec<f64>,
    y_mean: f64,
    y_std: f64,
    hyper: Hyper,
    inv_len2: Vec<f64>,
    /// Cholesky factor L, packed row-major lower triangle (row i starts at i(i+1)/2).
    chol: Vec<f64>,
    /// K⁻¹ y (standardised outputs).
    alpha: Vec<f64>,
    log_ml: f64,
}

/// Reusable buffers for [`Gp::predict`].
#[derive(Debug, Default, Clone)]
pub struct PredictScratch {
    k: Vec<f64>,
}

impl Gp {
    /// Fits a GP to `(x_j, y_j)`: `x` is n × d row-major in [0, 1]^d. With `optimise` the
    /// hyperparameters maximise the marginal likelihood (from the default start and from
    /// `warm`, if given); without it `warm` (or the default) is used as is.
    pub fn fit(
        x: &[f64],
        dim: usize,
        y: &[f64],
        settings: &GpSettings,
        warm: Option<&Hyper>,
        optimise: bool,
    ) -> Result<Gp, GpError> {
        let n = y.len();
        if n == 0 {
            return Err(GpError::Empty);
        }
        if dim == 0 || x.len() != n * dim {
            return Err(GpError::Shape(format!("{} input values for {n} observations of dimension {dim}", x.len())));
        }
        for j in 0..n {
            if !y[j].is_finite() || x[j * dim..(j + 1) * dim].iter().any(|v| !v.is_finite()) {
                return Err(GpError::NotFinite { index: j });
            }
        }
        if let Some(w) = warm
            && w.length.len() != dim
        {
            return Err(GpError::Shape(format!("warm start has {} length scales for dimension {dim}", w.length.len())));
        }
        let y_mean = y.iter().sum::<f64>() / n as f64;
        let var = y.iter().map(|v| (v - y_mean) * (v - y_mean)).sum::<f64>() / n as f64;
        let y_std = if var.sqrt() > 1e-300 && var.is_finite() { var.sqrt() } else { 1.0 };
        let ys: Vec<f64> = y.iter().map(|v| (v - y_mean) / y_std).collect();
        let floored;
        let settings = if settings.noise_floor_sd > 0.0 {
            let floor = (settings.noise_floor_sd / y_std).powi(2).min(settings.noise_bounds.1);
            floored = GpSettings { noise_bounds: (settings.noise_bounds.0.max(floor), settings.noise_bounds.1), ..*settings };
            &floored
        } else {
            settings
        };
        let in_bounds =
            |h: &Hyper| Hyper { noise_var: h.noise_var.clamp(settings.noise_bounds.0, settings.noise_bounds.1), ..h.clone() };

        let hyper = if optimise {
            // From the default start, and from the previous fit when there is one; above
            // `WARM_ONLY_ABOVE` points (where a fit costs O(n³) per step) from the previous fit
            // alone, since the data changed little.
            let mut starts = Vec::with_capacity(2);
            if warm.is_none() || n <= WARM_ONLY_ABOVE {
                starts.push(Hyper::start(dim));
            }
            if let Some(w) = warm {
                starts.push(w.clone());
            }
            let warm_only = starts.len() == 1 && warm.is_some();
            let capped;
            let settings = if warm_only {
                capped = GpSettings { max_iterations: settings.max_iterations.min(settings.warm_iterations), ..*settings };
                &capped
            } else {
                settings
            };
            let mut fitter = Fitter::new(x, dim, &ys, settings);
            let mut best: Option<(f64, Hyper)> = None;
            for s in &starts {
                let (h, nll) = fitter.optimise(s);
                if nll.is_finite() && best.as_ref().is_none_or(|(b, _)| nll < *b) {
                    best = Some((nll, h));
                }
            }
            best.map(|(_, h)| h).unwrap_or_else(|| starts[0].clone())
        } else {
            in_bounds(&warm.cloned().unwrap_or_else(|| Hyper::start(dim)))
        };
        Gp::condition(settings.kernel, x, dim, ys, y_mean, y_std, hyper, settings.noise_bounds.1)
    }

    /// The posterior for fixed hyperparameters; raises the noise if K is not numerically
    /// positive definite.
    #[allow(clippy::too_many_arguments)] // the training data, its scaling and the hyperparameters
    fn condition(
        kernel: Kernel,
        x: &[f64],
        dim: usize,
        ys: Vec<f64>,
        y_mean: f64,
        y_std: f64,
        mut hyper: Hyper,
        max_noise: f64,
    ) -> Result<Gp, GpError> {
        let n = ys.len();
        let mut chol = vec![0.0; n * (n + 1) / 2];
        loop {
            let inv_len2: Vec<f64> = hyper.length.iter().map(|l| 1.0 / (l * l)).collect();
            fill_cov(kernel, x, dim, &inv_len2, hyper.signal_var, hyper.noise_var, &mut chol);
            if cholesky_packed(&mut chol, n) {
                let mut alpha = ys.clone();
                solve_lower(&chol, n, &mut alpha);
                let fit_term: f64 = alpha.iter().map(|a| a * a).sum();
                solve_upper(&chol, n, &mut alpha);
                let log_det: f64 = (0..n).map(|i| chol[i * (i + 1) / 2 + i].ln()).sum::<f64>() * 2.0;
                let log_ml = -0.5 * fit_term - 0.5 * log_det - 0.5 * n as f64 * (2.0 * core::f64::consts::PI).ln();
                return Ok(Gp { kernel, dim, n, x: x.to_vec(), y_mean, y_std, hyper, inv_len2, chol, alpha, log_ml });
            }
            if hyper.noise_var >= max_noise {
                return Err(GpError::NotPositiveDefinite);
            }
            hyper.noise_var = (hyper.noise_var * 10.0).min(max_noise);
        }
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no observations (never true for a fitted GP).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The hyperparameters in use.
    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }

    /// log p(y|θ) of the standardised outputs.
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.log_ml
    }

    /// The fitted observation-noise variance σ_n² in output units (the scatter of one
    /// measurement about the latent function).
    pub fn noise_var(&self) -> f64 {
        self.hyper.noise_var * self.y_std * self.y_std
    }

    /// The observation-noise variance with the degrees of freedom the fit spent on the
    /// latent function given back (output units): σ_n² · n / (n − tr S), where
    /// S = K_f K⁻¹ is the smoother, so n − tr S = σ_n² tr K⁻¹ and the result is
    /// n / tr K⁻¹ · s². The maximum-likelihood σ_n² divides the residuals by n, like a
    /// regression's biased variance, and reads as less scatter than there is.
    pub fn noise_var_unbiased(&self) -> f64 {
        let n = self.n;
        let mut trace = 0.0;
        let mut e = vec![0.0; n];
        for j in 0..n {
            // Column j of L⁻¹ (zero above j): ‖L⁻¹ e_j‖² summed is tr(L⁻ᵀ L⁻¹) = tr K⁻¹.
            e.iter_mut().for_each(|v| *v = 0.0);
            e[j] = 1.0;
            for i in j..n {
                let ri = i * (i + 1) / 2;
                let s = e[i] - dot(&self.chol[ri + j..ri + i], &e[j..i]);
                e[i] = s / self.chol[ri + i];
            }
            trace += e[j..].iter().map(|v| v * v).sum::<f64>();
        }
        let corrected = (n as f64 / trace).max(self.hyper.noise_var);
        corrected * self.y_std * self.y_std
    }

    /// Posterior mean and variance of the latent function at `u` (original output units).
    pub fn predict(&self, u: &[f64], scratch: &mut PredictScratch) -> (f64, f64) {
        debug_assert_eq!(u.len(), self.dim);
        let n = self.n;
        scratch.k.resize(n, 0.0);
        let k = &mut scratch.k;
        for j in 0..n {
            let xj = &self.x[j * self.dim..(j + 1) * self.dim];
            let mut r2 = 0.0;
            for i in 0..self.dim {
                let d = u[i] - xj[i];
                r2 += d * d * self.inv_len2[i];
            }
            k[j] = self.hyper.signal_var * self.kernel.unit(r2);
        }
        let mean: f64 = k.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        solve_lower(&self.chol, n, k);
        let explained: f64 = k.iter().map(|v| v * v).sum();
        let var = (self.hyper.signal_var - explained).max(0.0);
        (self.y_mean + self.y_std * mean, var * self.y_std * self.y_std)
    }
}

/// Writes K = σ_f² k(x_a, x_b) + (σ_n² + jitter) δ_ab into a packed lower triangle.
fn fill_cov(kernel: Kernel, x: &[f64], dim: usize, inv_len2: &[f64], sf2: f64, sn2: f64, out: &mut [f64]) {
    let n = x.len() / dim;
    for a in 0..n {
        let row = a * (a + 1) / 2;
        let xa = &x[a * dim..(a + 1) * dim];
        for b in 0..a {
            let xb = &x[b * dim..(b + 1) * dim];
            let mut r2 = 0.0;
            for i in 0..dim {
                let d = xa[i] - xb[i];
                r2 += d * d * inv_len2[i];
            }
            out[row + b] = sf2 * kernel.unit(r2);
        }
        out[row + a] = sf2 * (1.0 + JITTER) + sn2;
    }
}

/// In-place Cholesky of a packed row-major lower triangle; false if not positive definite.
fn cholesky_packed(a: &mut [f64], n: usize) -> bool {
    for i in 0..n {
        let ri = i * (i + 1) / 2;
        for j in 0..=i {
            let rj = j * (j + 1) / 2;
            let mut s = a[ri + j];
            s -= dot(&a[ri..ri + j], &a[rj..rj + j]);
            if i == j {
                if !(s > 0.0) {
                    return false;
                }
                a[ri + i] = s.sqrt();
            } else {
                a[ri + j] = s / a[rj + j];
            }
        }
    }
    true
}

/// Four-way unrolled dot product (the compiler keeps four independent sums).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (mut s0, mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0, 0.0);
    let chunks = n / 4;
    for c in 0..chunks {
        let k = c * 4;
        s0 += a[k] * b[k];
        s1 += a[k + 1] * b[k + 1];
        s2 += a[k + 2] * b[k + 2];
        s3 += a[k + 3] * b[k + 3];
    }
    let mut s = (s0 + s1) + (s2 + s3);
    for k in chunks * 4..n {
        s += a[k] * b[k];
    }
    s
}

/// Solves L z = b in place.
fn solve_lower(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let ri = i * (i + 1) / 2;
        let s = b[i] - dot(&l[ri..ri + i], &b[..i]);
        b[i] = s / l[ri + i];
    }
}

/// Solves Lᵀ z = b in place.
fn solve_upper(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let ri = i * (i + 1) / 2;
        b[i] /= l[ri + i];
        let bi = b[i];
        for j in 0..i {
            b[j] -= l[ri + j] * bi;
        }
    }
}

/// K⁻¹ from its packed Cholesky factor, as a full n × n row-major matrix.
fn inverse_from_cholesky(l: &[f64], n: usize, out: &mut Vec<f64>) {
    // Z = L⁻¹ (lower), then K⁻¹ = Zᵀ Z. Column c of Z solves L z = e_c.
    out.clear();
    out.resize(n * n, 0.0);
    let mut z = vec![0.0; n * (n + 1) / 2]; // packed lower, row-major
    for c in 0..n {
        // Row-wise forward substitution restricted to rows ≥ c.
        for i in c..n {
            let ri = i * (i + 1) / 2;
            let mut s = if i == c { 1.0 } else { 0.0 };
            for j in c..i {
                s -= l[ri + j] * z[j * (j + 1) / 2 + c];
            }
            z[ri + c] = s / l[ri + i];
        }
    }
    // (Zᵀ Z)_ab = Σ_{i ≥ max(a,b)} Z_ia Z_ib.
    for i in 0..n {
        let ri = i * (i + 1) / 2;
        let row = &z[ri..ri + i + 1];
        for a in 0..=i {
            let za = row[a];
            if za == 0.0 {
                continue;
            }
            let base = a * n;
            for b in 0..=a {
                out[base + b] += za * row[b];
            }
        }
    }
    for a in 0..n {
        for b in 0..a {
            out[b * n + a] = out[a * n + b];
        }
    }
}

/// Negative log marginal likelihood and its gradient, over unconstrained coordinates φ
/// (θ_j = lo_j + (hi_j − lo_j)·σ(φ_j) in log space).
struct Fitter<'a> {
    x: &'a [f64],
    dim: usize,
    y: &'a [f64],
    settings: &'a GpSettings,
    lo: Vec<f64>,
    hi: Vec<f64>,
    chol: Vec<f64>,
    kinv: Vec<f64>,
    alpha: Vec<f64>,
}

impl<'a> Fitter<'a> {
    fn new(x: &'a [f64], dim: usize, y: &'a [f64], settings: &'a GpSettings) -> Self {
        let n = y.len();
        let (ll, lh) = settings.length_bounds;
        let mut lo = vec![ll.ln(); dim];
        let mut hi = vec![lh.ln(); dim];
        lo.push(settings.signal_bounds.0.ln());
        hi.push(settings.signal_bounds.1.ln());
        lo.push(settings.noise_bounds.0.ln());
        hi.push(settings.noise_bounds.1.ln());
        Fitter { x, dim, y, settings, lo, hi, chol: vec![0.0; n * (n + 1) / 2], kinv: Vec::new(), alpha: vec![0.0; n] }
    }

    fn to_phi(&self, h: &Hyper) -> Vec<f64> {
        let theta: Vec<f64> = h.length.iter().map(|l| l.ln()).chain([h.signal_var.ln(), h.noise_var.ln()]).collect();
        theta
            .iter()
            .enumerate()
            .map(|(j, t)| {
                let s = ((t - self.lo[j]) / (self.hi[j] - self.lo[j])).clamp(1e-6, 1.0 - 1e-6);
                (s / (1.0 - s)).ln()
            })
            .collect()
    }

    fn to_hyper(&self, phi: &[f64]) -> Hyper {
        let t: Vec<f64> = phi.iter().enumerate().map(|(j, p)| self.lo[j] + (self.hi[j] - self.lo[j]) * sigmoid(*p)).collect();
        Hyper {
            length: t[..self.dim].iter().map(|v| v.exp()).collect(),
            signal_var: t[self.dim].exp(),
            noise_var: t[self.dim + 1].exp(),
        }
    }

    /// −log p(y|θ(φ)) and ∂/∂φ into `grad`; +∞ when K is not positive definite.
    fn nll(&mut self, phi: &[f64], grad: &mut [f64]) -> f64 {
        let h = self.to_hyper(phi);
        let (dim, n) = (self.dim, self.y.len());
        let inv_len2: Vec<f64> = h.length.iter().map(|l| 1.0 / (l * l)).collect();
        let kernel = self.settings.kernel;
        fill_cov(kernel, self.x, dim, &inv_len2, h.signal_var, h.noise_var, &mut self.chol);
        if !cholesky_packed(&mut self.chol, n) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            return f64::INFINITY;
        }
        self.alpha.copy_from_slice(self.y);
        solve_lower(&self.chol, n, &mut self.alpha);
        let fit_term: f64 = self.alpha.iter().map(|a| a * a).sum();
        solve_upper(&self.chol, n, &mut self.alpha);
        let log_det: f64 = (0..n).map(|i| self.chol[i * (i + 1) / 2 + i].ln()).sum::<f64>() * 2.0;
        let nll = 0.5 * fit_term + 0.5 * log_det + 0.5 * n as f64 * (2.0 * core::f64::consts::PI).ln();

        // W = K⁻¹ − ααᵀ; ∂nll/∂θ_j = ½ tr(W ∂K/∂θ_j).
        inverse_from_cholesky(&self.chol, n, &mut self.kinv);
        let mut g_theta = vec![0.0; dim + 2];
        for a in 0..n {
            let xa = &self.x[a * dim..(a + 1) * dim];
            for b in 0..a {
                let w = self.kinv[a * n + b] - self.alpha[a] * self.alpha[b];
                let xb = &self.x[b * dim..(b + 1) * dim];
                let mut r2 = 0.0;
                for i in 0..dim {
                    let d = xa[i] - xb[i];
                    r2 += d * d * inv_len2[i];
                }
                // Off-diagonal pairs appear twice in the trace.
                let hw = 2.0 * w * h.signal_var * kernel.dlog_len(r2);
                for i in 0..dim {
                    let d = xa[i] - xb[i];
                    g_theta[i] += hw * d * d * inv_len2[i];
                }
                g_theta[dim] += 2.0 * w * h.signal_var * kernel.unit(r2);
            }
            let w = self.kinv[a * n + a] - self.alpha[a] * self.alpha[a];
            g_theta[dim] += w * h.signal_var * (1.0 + JITTER);
            g_theta[dim + 1] += w * h.noise_var;
        }
        for j in 0..dim + 2 {
            let s = sigmoid(phi[j]);
            grad[j] = 0.5 * g_theta[j] * (self.hi[j] - self.lo[j]) * s * (1.0 - s);
        }
        nll
    }

    fn optimise(&mut self, start: &Hyper) -> (Hyper, f64) {
        let phi0 = self.to_phi(start);
        let max_it = self.settings.max_iterations;
        let (phi, f) = bfgs(|p, g| self.nll(p, g), phi0, max_it);
        (self.to_hyper(&phi), f)
    }
}

#[inline]
fn sigmoid(p: f64) -> f64 {
    1.0 / (1.0 + (-p).exp())
}

/// Minimises `f` by BFGS with an Armijo backtracking line search; returns the best point.
fn bfgs(mut f: impl FnMut(&[f64], &mut [f64]) -> f64, x0: Vec<f64>, max_iterations: usize) -> (Vec<f64>, f64) {
    let m = x0.len();
    let mut x = x0;
    let mut g = vec![0.0; m];
    let mut fx = f(&x, &mut g);
    if !fx.is_finite() {
        return (x, fx);
    }
    // Inverse Hessian approximation, row-major.
    let mut hinv = vec![0.0; m * m];
    for i in 0..m {
        hinv[i * m + i] = 1.0;
    }
    let mut xn = vec![0.0; m];
    let mut gn = vec![0.0; m];
    let mut dir = vec![0.0; m];
    for _ in 0..max_iterations {
        for i in 0..m {
            dir[i] = -(0..m).map(|j| hinv[i * m + j] * g[j]).sum::<f64>();
        }
        let mut slope: f64 = dir.iter().zip(&g).map(|(d, gi)| d * gi).sum();
        if slope >= 0.0 {
            // Not a descent direction: reset to steepest descent.
            for i in 0..m {
                for j in 0..m {
                    hinv[i * m + j] = if i == j { 1.0 } else { 0.0 };
                }
                dir[i] = -g[i];
            }
            slope = -g.iter().map(|v| v * v).sum::<f64>();
        }
        if slope.abs() < 1e-10 {
            break;
        }
        // Keep steps in φ modest: the logistic map saturates beyond |φ| ≈ 10.
        let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut t = if norm > 3.0 { 3.0 / norm } else { 1.0 };
        let mut accepted = false;
        for _ in 0..30 {
            for i in 0..m {
                xn[i] = x[i] + t * dir[i];
            }
            let fnew = f(&xn, &mut gn);
            if fnew.is_finite() && fnew <= fx + 1e-4 * t * slope {
                // BFGS update with s = xn − x, y = gn − g.
                let s: Vec<f64> = (0..m).map(|i| xn[i] - x[i]).collect();
                let yv: Vec<f64> = (0..m).map(|i| gn[i] - g[i]).collect();
                let sy: f64 = s.iter().zip(&yv).map(|(a, b)| a * b).sum();
                if sy > 1e-12 {
                    let hy: Vec<f64> = (0..m).map(|i| (0..m).map(|j| hinv[i * m + j] * yv[j]).sum()).collect();
                    let yhy: f64 = yv.iter().zip(&hy).map(|(a, b)| a * b).sum();
                    for i in 0..m {
                        for j in 0..m {
                            hinv[i * m + j] += (sy + yhy) * s[i] * s[j] / (sy * sy) - (hy[i] * s[j] + s[i] * hy[j]) / sy;
                        }
                    }
                }
                let improvement = fx - fnew;
                x.copy_from_slice(&xn);
                g.copy_from_slice(&gn);
                fx = fnew;
                accepted = true;
                if improvement < 1e-9 * (1.0 + fx.abs()) {
                    return (x, fx);
                }
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    (x, fx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Closed-form posterior with nalgebra's dense Cholesky: an independent reference.
    fn reference(kernel: Kernel, x: &[f64], dim: usize, y: &[f64], h: &Hyper, u: &[f64]) -> (f64, f64) {
        let n = y.len();
        let mean = y.iter().sum::<f64>() / n as f64;
        let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let ys = DVector::from_iterator(n, y.iter().map(|v| (v - mean) / sd));
        let kf = |a: &[f64], b: &[f64]| {
            let r2: f64 = (0..dim).map(|i| ((a[i] - b[i]) / h.length[i]).powi(2)).sum();
            let r = r2.sqrt();
            h.signal_var
                * match kernel {
                    Kernel::Matern52 => (1.0 + 5f64.sqrt() * r + 5.0 * r2 / 3.0) * (-(5f64.sqrt()) * r).exp(),
                    Kernel::SquaredExp => (-0.5 * r2).exp(),
                }
        };
        let mut k = DMatrix::zeros(n, n);
        for a in 0..n {
            for b in 0..n {
                k[(a, b)] = kf(&x[a * dim..(a + 1) * dim], &x[b * dim..(b + 1) * dim]);
            }
            k[(a, a)] += h.noise_var + h.signal_var * JITTER;
        }
        let ks = DVector::from_iterator(n, (0..n).map(|j| kf(u, &x[j * dim..(j + 1) * dim])));
        let chol = k.cholesky().unwrap();
        let alpha = chol.solve(&ys);
        let v = chol.solve(&ks);
        let m = ks.dot(&alpha);
        let var = h.signal_var - ks.dot(&v);
        (mean + sd * m, var * sd * sd)
    }

    #[test]
    fn posterior_matches_closed_form() {
        for kernel in [Kernel::Matern52, Kernel::SquaredExp] {
            let dim = 2;
            let x = [0.1, 0.2, 0.5, 0.9, 0.8, 0.3, 0.3, 0.7, 0.65, 0.55];
            let y = [1.0, -0.5, 2.0, 0.3, 0.7];
            let h = Hyper { length: vec![0.4, 0.25], signal_var: 1.3, noise_var: 1e-3 };
            let settings = GpSettings { kernel, ..GpSettings::default() };
            let gp = Gp::fit(&x, dim, &y, &settings, Some(&h), false).unwrap();
            let mut s = PredictScratch::default();
            for u in [[0.0, 0.0], [0.5, 0.5], [0.1, 0.2], [0.95, 0.1]] {
                let (m, v) = gp.predict(&u, &mut s);
                let (mr, vr) = reference(kernel, &x, dim, &y, &h, &u);
                assert!((m - mr).abs() < 1e-10, "{kernel:?} mean {m} vs {mr}");
                assert!((v - vr).abs() < 1e-10, "{kernel:?} var {v} vs {vr}");
            }
            // At a training input with small noise the mean interpolates.
            let (m, v) = gp.predict(&[0.1, 0.2], &mut s);
            assert!((m - 1.0).abs() < 0.02 && v < 0.01, "{m} {v}");
        }
    }

    #[test]
    fn one_point_posterior_by_hand() {
        // n = 1: standardised y = 0, so μ = ȳ everywhere; σ² = s²(σ_f² − k²/(σ_f² + σ_n²)),
        // with s = 1 (zero spread falls back to unit scale).
        let h = Hyper { length: vec![0.5], signal_var: 2.0, noise_var: 0.5 };
        let settings = GpSettings { kernel: Kernel::SquaredExp, ..GpSettings::default() };
        let gp = Gp::fit(&[0.2], 1, &[3.0], &settings, Some(&h), false).unwrap();
        let mut s = PredictScratch::default();
        let (m, v) = gp.predict(&[0.7], &mut s);
        let k = 2.0 * (-0.5f64 * (0.5f64 / 0.5).powi(2)).exp();
        let expected = 2.0 - k * k / (2.0 * (1.0 + JITTER) + 0.5);
        assert!((m - 3.0).abs() < 1e-12);
        assert!((v - expected).abs() < 1e-12, "{v} vs {expected}");
    }

    #[test]
    fn likelihood_gradient_matches_finite_differences() {
        let dim = 3;
        let mut st = 7u64;
        let n = 25;
        let x: Vec<f64> = (0..n * dim).map(|_| lcg(&mut st)).collect();
        let y: Vec<f64> =
            (0..n).map(|j| (3.0 * x[j * dim]).sin() + x[j * dim + 1] * x[j * dim + 2] + 0.01 * lcg(&mut st)).collect();
        for kernel in [Kernel::Matern52, Kernel::SquaredExp] {
            let settings = GpSettings { kernel, ..GpSettings::default() };
            let mut f = Fitter::new(&x, dim, &y, &settings);
            let phi = f.to_phi(&Hyper { length: vec![0.3, 0.6, 1.1], signal_var: 0.8, noise_var: 1e-3 });
            let mut g = vec![0.0; dim + 2];
            f.nll(&phi, &mut g);
            let mut scratch = vec![0.0; dim + 2];
            for j in 0..dim + 2 {
                let h = 1e-5;
                let mut p = phi.clone();
                p[j] += h;
                let fp = f.nll(&p, &mut scratch);
                p[j] -= 2.0 * h;
                let fm = f.nll(&p, &mut scratch);
                let fd = (fp - fm) / (2.0 * h);
                assert!((fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()), "{kernel:?} θ_{j}: analytic {} vs fd {fd}", g[j]);
            }
        }
    }

    #[test]
    fn fitting_raises_the_likelihood_and_finds_the_scale() {
        // A function that varies along axis 0 only: the fitted ℓ_1 must be much longer than ℓ_0.
        let dim = 2;
        let mut st = 11u64;
        let n = 40;
        let x: Vec<f64> = (0..n * dim).map(|_| lcg(&mut st)).collect();
        let y: Vec<f64> = (0..n).map(|j| (6.0 * x[j * dim]).sin()).collect();
        let settings = GpSettings::default();
        let start = Gp::fit(&x, dim, &y, &settings, None, false).unwrap();
        let gp = Gp::fit(&x, dim, &y, &settings, None, true).unwrap();
        assert!(gp.log_marginal_likelihood() > start.log_marginal_likelihood() + 1.0);
        let l = &gp.hyper().length;
        assert!(l[1] > 5.0 * l[0], "length scales {l:?}");
    }

    #[test]
    fn intervals_are_calibrated_on_held_out_points() {
        // Branin-like smooth function on [0,1]², 60 training points, 2000 held-out points:
        // the standardised errors (g − μ)/σ must look like N(0, 1): about 68 % within 1σ,
        // 95 % within 2σ (accepting a slightly conservative or overconfident fit).
        let f = |u: &[f64]| {
            let (a, b) = (15.0 * u[0] - 5.0, 15.0 * u[1]);
            (b - 5.1 / (4.0 * core::f64::consts::PI.powi(2)) * a * a + 5.0 / core::f64::consts::PI * a - 6.0).powi(2)
                + 10.0 * (1.0 - 1.0 / (8.0 * core::f64::consts::PI)) * a.cos()
        };
        let dim = 2;
        let mut st = 3u64;
        let n = 60;
        let x: Vec<f64> = (0..n * dim).map(|_| lcg(&mut st)).collect();
        let y: Vec<f64> = (0..n).map(|j| f(&x[j * dim..(j + 1) * dim])).collect();
        let gp = Gp::fit(&x, dim, &y, &GpSettings::default(), None, true).unwrap();
        let mut s = PredictScratch::default();
        let (mut in1, mut in2, total) = (0, 0, 2000);
        for _ in 0..total {
            let u = [lcg(&mut st), lcg(&mut st)];
            let (m, v) = gp.predict(&u, &mut s);
            let z = (f(&u) - m).abs() / v.sqrt().max(1e-12);
            in1 += (z <= 1.0) as usize;
            in2 += (z <= 2.0) as usize;
        }
        let (p1, p2) = (in1 as f64 / total as f64, in2 as f64 / total as f64);
        assert!((0.55..=0.90).contains(&p1), "within 1σ: {p1}");
        assert!((0.88..=1.0).contains(&p2), "within 2σ: {p2}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let s = GpSettings::default();
        assert_eq!(Gp::fit(&[], 1, &[], &s, None, true).unwrap_err(), GpError::Empty);
        assert!(matches!(Gp::fit(&[0.1, 0.2], 1, &[1.0], &s, None, true), Err(GpError::Shape(_))));
        assert_eq!(Gp::fit(&[0.1, 0.2], 1, &[1.0, f64::NAN], &s, None, true).unwrap_err(), GpError::NotFinite { index: 1 });
        // Duplicate inputs with different outputs still fit (the noise absorbs them).
        let gp = Gp::fit(&[0.5, 0.5], 1, &[0.0, 1.0], &s, None, true).unwrap();
        let (m, _) = gp.predict(&[0.5], &mut PredictScratch::default());
        assert!((m - 0.5).abs() < 0.05, "{m}");
    }
}
