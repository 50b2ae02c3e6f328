//! Frictional-heat surface temperature (§5.3): the flash temperature of a semi-infinite body
//! under a surface heat flux q(t), as a Prony series so that it can be stepped in O(1) per
//! cell and mode.
//!
//! # Equations
//! The surface temperature rise of a half-space (1-D conduction, Carslaw & Jaeger; the
//! moving-source theory of Blok 1937 / Jaeger 1942 cited in §1) is
//!
//! `ΔT(t) = (1/e_w)·∫₀ᵗ q(τ)/√(π(t − τ)) dτ`, effusivity `e_w = √(k·ρ·c)` (W·s^½/(m²·K)).
//!
//! Under a constant flux it is `ΔT = 2q·√(t/π)/e_w`. The kernel is written as a sum of
//! exponentials from `1/√(πt) = (1/π)·∫₀^∞ e^(−st)·s^(−½) ds`, discretised in `u = ln s` with
//! step h: `1/√(πt) ≈ Σ_k w_k·(h/π)·√s_k·e^(−s_k t)`. Each mode is a first-order state
//!
//! `θ̇_k = −s_k·θ_k + q`,  `ΔT = Σ_k c_k·θ_k`,  `c_k = w_k·h·√s_k/(π·e_w)`,
//!
//! stepped exactly for a flux held constant over the step:
//! `θ_k ← θ_k·e^(−s_k·dt) + q·(1 − e^(−s_k·dt))/s_k`.
//!
//! Ten modes with time constants from 0.1 ms to τ_max = (π²/4)·l²/α ≈ 6 s (l = 0.6 mm, §5.3).
//! Interior weights are w_k = 1; the end weights (2.75 at 0.1 ms, which stands in for the
//! faster modes left out, and 1.75 at τ_max) were fitted so that the step response is within
//! 7 % of the exact one for 1 ms ≤ t ≤ 1 s (§5.3 asks for ≈10 % up to 1 s; its weights 1.1·h
//! are 35 % low at 1 ms). Beyond τ_max the rise levels off instead of growing as √t: the
//! lateral spreading of a finite spot, towards the low-Péclet limit ΔT ≈ q·l/k (§1).
//!
//! # Grid
//! [`SurfaceThermal`] holds the modes of every cell of a thermal grid and each cell's peak
//! rise. Cells are independent (1-D per cell), so a cell without flux only decays; it is
//! brought up to date lazily, when it is heated again, which makes a step cost proportional
//! to the heated cells only. The peak of a cell is reached while it is heated (the modes only
//! decay afterwards), so peaks are tracked exactly.

/// Number of Prony modes.
pub const MODES: usize = 10;
/// Shortest mode time constant (s).
pub const TAU_MIN_S: f64 = 1e-4;
/// Weight of the fastest mode (stands in for the truncated faster ones).
const W_FIRST: f64 = 2.75;
/// Weight of the slowest mode.
const W_LAST: f64 = 1.75;

/// Prony approximation of the semi-infinite surface-temperature kernel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PronyKernel {
    /// Decay rates s_k (1/s).
    pub rate_per_s: [f64; MODES],
    /// Output weights c_k (K·m²/J).
    pub weight: [f64; MODES],
}

impl PronyKernel {
    /// The kernel for a body of effusivity `e_w` (W·s^½/(m²·K)) with modes up to `tau_max_s`.
    pub fn new(effusivity: f64, tau_max_s: f64) -> PronyKernel {
        let h = (tau_max_s / TAU_MIN_S).ln() / (MODES - 1) as f64;
        let mut rate_per_s = [0.0; MODES];
        let mut weight = [0.0; MODES];
        for k in 0..MODES {
            let s = 1.0 / (TAU_MIN_S * (h * k as f64).exp());
            let w = match k {
                0 => W_FIRST,
                k if k == MODES - 1 => W_LAST,
                _ => 1.0,
            };
            rate_per_s[k] = s;
            weight[k] = w * h * s.sqrt() / (core::f64::consts::PI * effusivity);
        }
        PronyKernel { rate_per_s, weight }
    }

    /// `τ_max = (π²/4)·l²/α` for a lateral length `l_m` and diffusivity `alpha_m2_per_s`.
    pub fn tau_max_for(l_m: f64, alpha_m2_per_s: f64) -> f64 {
        core::f64::consts::PI * core::f64::consts::PI / 4.0 * l_m * l_m / alpha_m2_per_s
    }

    /// Temperature rise (K) after `t_s` of a constant flux `q_w_per_m2` from rest.
    pub fn step_response(&self, q_w_per_m2: f64, t_s: f64) -> f64 {
        (0..MODES)
            .map(|k| {
                let s = self.rate_per_s[k];
                self.weight[k] * q_w_per_m2 * (1.0 - (-s * t_s).exp()) / s
            })
            .sum()
    }
}

/// A grid of independent surface cells with Prony modes, lazily decayed, and their peak rise.
#[derive(Debug, Clone)]
pub struct SurfaceThermal {
    kernel: PronyKernel,
    /// Modes, `MODES` per cell (J/m²).
    theta: Vec<f64>,
    /// Time the cell's modes refer to (s).
    t_cell: Vec<f64>,
    /// Peak rise so far (K).
    peak_rise: Vec<f64>,
    /// Cached `e^(−s_k dt)` and `(1 − e^(−s_k dt))/s_k` for `cached_dt`.
    decay: [f64; MODES],
    gain: [f64; MODES],
    cached_dt: f64,
}

impl SurfaceThermal {
    /// `cells` cells at rest.
    pub fn new(kernel: PronyKernel, cells: usize) -> SurfaceThermal {
        SurfaceThermal {
            kernel,
            theta: vec![0.0; cells * MODES],
            t_cell: vec![0.0; cells],
            peak_rise: vec![0.0; cells],
            decay: [0.0; MODES],
            gain: [0.0; MODES],
            cached_dt: f64::NAN,
        }
    }

    /// The kernel.
    pub fn kernel(&self) -> &PronyKernel {
        &self.kernel
    }

    /// Prepares the per-step factors for a step of `dt_s` (cheap if unchanged).
    pub fn prepare(&mut self, dt_s: f64) {
        if dt_s == self.cached_dt {
            return;
        }
        for k in 0..MODES {
            let s = self.kernel.rate_per_s[k];
            let d = (-s * dt_s).exp();
            self.decay[k] = d;
            self.gain[k] = (1.0 - d) / s;
        }
        self.cached_dt = dt_s;
    }

    /// Applies flux `q_w_per_m2` to `cell` over the step `[t0_s, t0_s + dt]` (`dt` as given to
    /// [`prepare`](Self::prepare)); returns the cell's rise (K) at the end of the step.
    pub fn heat(&mut self, cell: usize, t0_s: f64, q_w_per_m2: f64) -> f64 {
        let th = &mut self.theta[cell * MODES..(cell + 1) * MODES];
        let gap = t0_s - self.t_cell[cell];
        if gap > 0.0 {
            for k in 0..MODES {
                th[k] *= (-self.kernel.rate_per_s[k] * gap).exp();
            }
        }
        let mut rise = 0.0;
        for k in 0..MODES {
            th[k] = th[k] * self.decay[k] + q_w_per_m2 * self.gain[k];
            rise += self.kernel.weight[k] * th[k];
        }
        self.t_cell[cell] = t0_s + self.cached_dt;
        if rise > self.peak_rise[cell] {
            self.peak_rise[cell] = rise;
        }
        rise
    }

    /// A cell's rise (K) at time `t_s` ≥ its last update (no flux since).
    pub fn rise_at(&self, cell: usize, t_s: f64) -> f64 {
        let th = &self.theta[cell * MODES..(cell + 1) * MODES];
        let gap = (t_s - self.t_cell[cell]).max(0.0);
        (0..MODES).map(|k| self.kernel.weight[k] * th[k] * (-self.kernel.rate_per_s[k] * gap).exp()).sum()
    }

    /// Peak rise of every cell so far (K).
    pub fn peak_rise(&self) -> &[f64] {
        &self.peak_rise
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ABS (§5.3 table).
    fn abs_kernel() -> (PronyKernel, f64) {
        let (k, rho, c) = (0.2f64, 1040.0f64, 1300.0f64);
        let ew = (k * rho * c).sqrt();
        let tau = PronyKernel::tau_max_for(0.6e-3, k / (rho * c));
        assert!((tau - 6.0).abs() < 0.1, "τ_max {tau}");
        (PronyKernel::new(ew, tau), ew)
    }

    #[test]
    fn constant_flux_matches_the_semi_infinite_solution() {
        let (kern, ew) = abs_kernel();
        let q = 5e4;
        for i in 0..=30 {
            let t = 10f64.powf(-3.0 + 3.0 * i as f64 / 30.0);
            let exact = 2.0 * q * (t / core::f64::consts::PI).sqrt() / ew;
            let prony = kern.step_response(q, t);
            assert!((prony / exact - 1.0).abs() < 0.10, "t={t}: {prony} vs {exact}");
        }
    }

    #[test]
    fn stepping_a_cell_reproduces_the_step_response_and_decays_lazily() {
        let (kern, _) = abs_kernel();
        let mut g = SurfaceThermal::new(kern, 2);
        let dt = 2e-3;
        g.prepare(dt);
        let q = 5e4;
        let mut t = 0.0;
        let mut rise = 0.0;
        for _ in 0..150 {
            rise = g.heat(0, t, q);
            t += dt;
        }
        assert!((rise / kern.step_response(q, t) - 1.0).abs() < 1e-9);
        assert_eq!(g.peak_rise()[0], rise);
        // Heating resumes after a pause: the lazy decay equals stepping with zero flux.
        g.heat(1, 0.0, q);
        let pause_end = 0.5;
        let mut lazy = g.clone();
        let mut tt = dt;
        let mut eager = 0.0;
        while tt < pause_end - 1e-12 {
            eager = g.heat(1, tt, 0.0);
            tt += dt;
        }
        let lazy_rise = lazy.rise_at(1, tt);
        assert!((lazy_rise / eager - 1.0).abs() < 1e-9, "{lazy_rise} vs {eager}");
        let a = lazy.heat(1, tt, q);
        let b = g.heat(1, tt, q);
        assert!((a / b - 1.0).abs() < 1e-9);
    }
}
