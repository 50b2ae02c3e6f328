//! A stylus profilometer's evaluation of a primary profile (§4): least-squares form removal,
//! λs low-pass, ISO 16610-21 Gaussian λc high-pass, and Ra (ISO 4287).
//!
//! # Equations
//! - Gaussian weighting function (ISO 16610-21; NIST Gaussian-filter page, §4):
//!   `s(x) = (1/(α·λ))·exp(−π·(x/(α·λ))²)`, `α = √(ln 2/π) ≈ 0.4697`. Its transmission is
//!   `exp(−π·(α·λ/λ_w)²)` for a wavelength λ_w, exactly 50 % at λ_w = λ. As a low-pass at λs it
//!   removes the stylus-scale content; at λc it gives the mean line `w = s ∗ z`, and the
//!   roughness profile is `r = z − w` (transmission `1 − exp(−π(α·λc/λ_w)²)`: 50 % at λc).
//! - `Ra = (1/l)·∫₀ˡ |r(x)| dx` over the evaluation length l (ISO 4287); for a sinusoid of
//!   amplitude A well inside the pass band, `Ra = 2A/π`.
//!
//! # Choices
//! - λc = 2.5 mm, λs = 8 µm, evaluation length 12.5 mm (ISO 4288 for 2 < Ra ≤ 10 µm, the
//!   decision boundary; §4), samples every 1 µm (ISO 3274 allows 1.5 µm at λs = 8 µm).
//! - The λc weighting function is truncated at ±0.75·λc and renormalised, so the trace has
//!   0.75·λc of run-in and run-out instead of ISO 4288's λc/2: truncating at ±λc/2 leaves the
//!   transmission at λc at 48.9 %, while ±0.75·λc gives 50.0 % (weights beyond are < 3e-4).
//! - The mean line is evaluated every λc/250 (10 µm) and interpolated linearly between: its
//!   content at that scale is below 1e-4 of the profile's.
//! - No stylus-tip morphology (the 2 µm tip acts below λs).

/// α = √(ln 2/π) of the Gaussian weighting function.
pub const ALPHA: f64 = 0.469_718_639_349_825_9;

/// What the profilometer does to a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilometerConfig {
    /// Long-wave cutoff λc (m).
    pub cutoff_m: f64,
    /// Short-wave cutoff λs (m).
    pub lambda_s_m: f64,
    /// Evaluation length (m).
    pub eval_length_m: f64,
    /// Truncation of the λc weighting function and run-in/run-out at each end, as a
    /// fraction of λc.
    pub truncation: f64,
    /// Sampling interval (m).
    pub sample_m: f64,
}

impl Default for ProfilometerConfig {
    fn default() -> Self {
        ProfilometerConfig { cutoff_m: 2.5e-3, lambda_s_m: 8e-6, eval_length_m: 12.5e-3, truncation: 0.75, sample_m: 1e-6 }
    }
}

impl ProfilometerConfig {
    /// Run-in (= run-out) length (m).
    pub fn run_m(&self) -> f64 {
        self.truncation * self.cutoff_m
    }

    /// Traversing length: evaluation length plus run-in and run-out (m).
    pub fn traverse_m(&self) -> f64 {
        self.eval_length_m + 2.0 * self.run_m()
    }

    /// Samples in a trace of [`traverse_m`](Self::traverse_m).
    pub fn samples(&self) -> usize {
        (self.traverse_m() / self.sample_m).round() as usize + 1
    }

    /// Ra (m) of a primary profile sampled every `sample_m` over the traversing length.
    pub fn ra(&self, primary: &[f64]) -> f64 {
        let rough = roughness_profile(primary, self.sample_m, self.cutoff_m, self.lambda_s_m, self.run_m());
        ra(&rough)
    }
}

/// Normalised Gaussian weights for cutoff `lambda_m`, sample spacing `dx_m`, over ±`half_m`
/// (index `half_n + k` holds offset k).
pub fn gaussian_weights(lambda_m: f64, dx_m: f64, half_m: f64) -> Vec<f64> {
    let half_n = (half_m / dx_m).round() as usize;
    let al = ALPHA * lambda_m;
    let mut w: Vec<f64> = (0..=2 * half_n)
        .map(|i| {
            let x = (i as f64 - half_n as f64) * dx_m / al;
            (-core::f64::consts::PI * x * x).exp()
        })
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= sum);
    w
}

/// Subtracts the least-squares line from `z` (form removal).
pub fn remove_ls_line(z: &mut [f64]) {
    let n = z.len();
    if n < 2 {
        return;
    }
    let xm = (n - 1) as f64 / 2.0;
    let zm = z.iter().sum::<f64>() / n as f64;
    let (mut sxz, mut sxx) = (0.0, 0.0);
    for (i, v) in z.iter().enumerate() {
        let dx = i as f64 - xm;
        sxz += dx * (v - zm);
        sxx += dx * dx;
    }
    let slope = sxz / sxx;
    for (i, v) in z.iter_mut().enumerate() {
        *v -= zm + slope * (i as f64 - xm);
    }
}

/// Gaussian low-pass of `z` at `lambda_m` (kernel ±λ), same length; near the ends the weights
/// are renormalised over the samples available.
pub fn lowpass(z: &[f64], dx_m: f64, lambda_m: f64) -> Vec<f64> {
    let w = gaussian_weights(lambda_m, dx_m, lambda_m);
    let h = w.len() / 2;
    let n = z.len();
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(h);
            let hi = (i + h + 1).min(n);
            let (mut acc, mut norm) = (0.0, 0.0);
            for j in lo..hi {
                let wk = w[j + h - i];
                acc += wk * z[j];
                norm += wk;
            }
            acc / norm
        })
        .collect()
}

/// Gaussian high-pass (roughness) of `z` at cutoff `cutoff_m` with the weighting function
/// truncated at ±`run_m`: the output covers the samples `run..n − run` (the evaluation
/// length) of the input. No form removal, no λs.
pub fn highpass(z: &[f64], dx_m: f64, cutoff_m: f64, run_m: f64) -> Vec<f64> {
    let w = gaussian_weights(cutoff_m, dx_m, run_m);
    let h = w.len() / 2;
    let n = z.len();
    if n <= 2 * h {
        return Vec::new();
    }
    let (lo, hi) = (h, n - h);
    let stride = ((cutoff_m / 250.0 / dx_m).floor() as usize).max(1);
    let mean_at = |i: usize| -> f64 { w.iter().zip(&z[i - h..=i + h]).map(|(a, b)| a * b).sum() };
    // Mean line at lo, lo + stride, ..., and hi − 1.
    let mut knots: Vec<usize> = (lo..hi).step_by(stride).collect();
    if *knots.last().unwrap_or(&lo) != hi - 1 {
        knots.push(hi - 1);
    }
    let means: Vec<f64> = knots.iter().map(|&i| mean_at(i)).collect();
    let mut out = Vec::with_capacity(hi - lo);
    let mut m = 0;
    for i in lo..hi {
        while m + 1 < knots.len() && knots[m + 1] <= i {
            m += 1;
        }
        let wline = if m + 1 < knots.len() {
            let (i0, i1) = (knots[m], knots[m + 1]);
            let u = (i - i0) as f64 / (i1 - i0) as f64;
            means[m] + u * (means[m + 1] - means[m])
        } else {
            means[m]
        };
        out.push(z[i] - wline);
    }
    out
}

/// The roughness profile over the evaluation length of a primary trace: least-squares line
/// removed, λs low-pass, λc Gaussian high-pass (weights truncated at ±`run_m`).
pub fn roughness_profile(primary: &[f64], dx_m: f64, cutoff_m: f64, lambda_s_m: f64, run_m: f64) -> Vec<f64> {
    let mut z = primary.to_vec();
    remove_ls_line(&mut z);
    let z = if lambda_s_m > 0.0 { lowpass(&z, dx_m, lambda_s_m) } else { z };
    highpass(&z, dx_m, cutoff_m, run_m)
}

/// Ra: the mean absolute value of a roughness profile.
pub fn ra(rough: &[f64]) -> f64 {
    if rough.is_empty() {
        return 0.0;
    }
    rough.iter().map(|v| v.abs()).sum::<f64>() / rough.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Roughness transmission at wavelength `lambda`: RMS of the output over the input's.
    fn transmission(lambda: f64, eval: f64, dx: f64) -> f64 {
        let cfg = ProfilometerConfig::default();
        let run = cfg.run_m();
        let n = ((eval + 2.0 * run) / dx).round() as usize + 1;
        let z: Vec<f64> = (0..n).map(|i| (core::f64::consts::TAU * i as f64 * dx / lambda).sin()).collect();
        let r = highpass(&z, dx, cfg.cutoff_m, run);
        let rms = (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt();
        rms * 2f64.sqrt()
    }

    #[test]
    fn gaussian_filter_transmits_half_at_the_cutoff() {
        let lc = ProfilometerConfig::default().cutoff_m;
        // Evaluation lengths hold whole periods.
        let t1 = transmission(lc, 10.0 * lc, 5e-6);
        assert!((t1 - 0.5).abs() < 0.01, "at λc: {t1}");
        let t01 = transmission(lc / 10.0, 5.0 * lc, 2e-6);
        assert!((t01 - 1.0).abs() < 0.01, "at λc/10: {t01}");
        let t10 = transmission(10.0 * lc, 40.0 * lc, 20e-6);
        // The ideal Gaussian passes 1 − exp(−π(α/10)²) = 0.7 %.
        assert!(t10 < 0.01, "at 10 λc: {t10}");
    }

    #[test]
    fn weighting_function_matches_iso_16610_21() {
        // s(x) at the sample spacing, before normalisation, integrates to 1 (within truncation).
        let (lc, dx) = (2.5e-3, 1e-6);
        let al = ALPHA * lc;
        let half = 0.75 * lc;
        let n = (half / dx) as i64;
        let integral: f64 = (-n..=n).map(|k| (-core::f64::consts::PI * (k as f64 * dx / al).powi(2)).exp() / al * dx).sum();
        assert!((integral - 1.0).abs() < 1e-3, "∫s = {integral}");
        assert!((ALPHA - (2f64.ln() / core::f64::consts::PI).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn ra_of_a_sinusoid_is_two_a_over_pi() {
        let cfg = ProfilometerConfig::default();
        let amp = 5e-6;
        let lambda = 0.2e-3; // ≪ λc, ≫ λs; the evaluation length holds 125 half periods
        let n = cfg.samples();
        // A tilted part: the least-squares line takes the form out.
        let z: Vec<f64> = (0..n)
            .map(|i| {
                let x = i as f64 * cfg.sample_m;
                amp * (core::f64::consts::TAU * x / lambda).sin() + 3e-3 * x + 1e-4
            })
            .collect();
        let ra = cfg.ra(&z);
        let exact = 2.0 * amp / core::f64::consts::PI;
        assert!((ra / exact - 1.0).abs() < 0.01, "Ra {ra} vs {exact}");
    }

    #[test]
    fn ls_line_removal_leaves_zero_mean_and_slope() {
        let mut z: Vec<f64> = (0..101).map(|i| 2.0 + 0.5 * i as f64 + ((i * 7) % 5) as f64).collect();
        remove_ls_line(&mut z);
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let slope: f64 = z.iter().enumerate().map(|(i, v)| (i as f64 - 50.0) * v).sum();
        assert!(mean.abs() < 1e-12 && slope.abs() < 1e-9);
    }
}
