//! Pad scrubbing of an acrylic-paint stain on a plastic board (§5.4): a bevelled foam pad on a
//! Winkler foundation, non-Preston stain removal, scratching of the bare substrate,
//! regularised Coulomb friction, and a camera that counts stained pixels.
//!
//! # Board and stain
//! A 90 × 80 mm board on 0.5 mm pixels; in its centre a 30 mm square stain of thickness
//! `s = s_med·exp(σ_ln·G)`, s_med = 12 µm, σ_ln = 0.5, G a unit Gaussian field with
//! correlation `exp(−d²/ℓ²)`, ℓ = 1.5 mm (white noise filtered by a Gaussian of σ = ℓ/2).
//! The true surface is `s + e`, `e = e0 + θx·x + θy·y` (σ 0.5 mm, 0.3°), drawn per seed.
//!
//! # Contact (§5.2)
//! The pad (radius R = 12 mm) is flat inside R − 3 mm and bevelled 1 mm deep over the 3 mm
//! rim, rounded: `b(r) = 1 mm·((r − 9 mm)/3 mm)²` (a rounded rim, so that the Winkler
//! pressure has no step at the bevel — my choice; §5.4 gives only width and depth). Pixel
//! pressure `p = k_w·(s + e − z − b(r))₊`, k_w = 3e7 Pa/m (foam: ≈ 1e4 N/m contact stiffness,
//! §2); `F_c = (1 + 1.5·c_hc·(−ż))₊·Σ p·ΔA`, and the pressures carry the same factor.
//!
//! # Removal, damage, friction (§1, §5.4)
//! - Stain: `∂s/∂t = −K_s·(p − p_c)₊·v0·(|v|/v0)^β`, β = 0.5 — non-Preston (the modified
//!   Preston equation of the MRS paper, §1): slower scrubbing removes more per unit path.
//!   K_s = 2.3e-8 Pa⁻¹ × LN(0, 0.1) per seed, p_c = 10 kPa, v0 = 0.1 m/s.
//! - Substrate, only where the stain is gone: `∂d/∂t = K_sub·(p − p_c,sub)₊·v0·(|v|/v0)^β`,
//!   K_sub = 1.5e-10 Pa⁻¹, p_c,sub = 25 kPa; the board is damaged if more than 10 % of the
//!   stain pixels have d > 0.3 µm.
//!
//! # Calibration (deviation from the §5.4 table)
//! With §5.4's K_s = 1.6e-8 and K_sub = 1e-10 this implementation gave Y = 0.90 at the
//! dissertation's optimum (the prototype: 0.966) and no damage at 20 N (the prototype: 3 of 6
//! seeds); its pad, path and coverage details evidently differ from the prototype's. Both are
//! calibration constants (§7), re-fitted to the prototype's anchor points: K_s = 2.3e-8
//! (Y 0.969 ± 0.021 at the optimum) and K_sub = 1.5e-10 (3 of 6 seeds damaged at 20 N).
//! - Friction: `F_xy = −μ·F_c·v/√(|v|² + v_ε²)`, μ = 0.6, v_ε = 2 mm/s (regularised Coulomb).
//!
//! # Perception (§5.4)
//! A stain pixel counts as stained if `s > 0.5 µm·LN(0, 0.3)` (a fresh threshold per pixel
//! and image), and each decision flips with probability 0.3 %. The cleaned fraction is
//! `Y = 1 − N_after/N_before`, both images taken by [`StainPatch::measure`].
//!
//! # Reference trial (§5.1, §5.4)
//! [`run_trial`]: approach (0.4 s), 0.2 s dwell, a zigzag of 4 strokes along x (±24.75 mm) at
//! a pitch of 7.5 mm, covered twice (there and back): ≈ 441 mm of path, each straight
//! segment a rest-to-rest trapezoid at `v_f = v·V_ref` and 0.75 m/s² (my choice, giving
//! ≈ 7.3 s at v = 0.3 against §5.4's ≈ 7.5 s), then
//! a retract. Axes: [`ImpedanceAxis`] with m = 4 kg, k_z = 2000 N/m (fixed), k_xy from the
//! parameters, `F_ff,z = −f_n`, the overlay `A_x·sin(2πf_x·t)` lateral to the strokes (along
//! y), w ~ N(0, 0.2 N), dt = 1 ms.

use super::robot::{Phase, PhaseKind, RobotConfig};
use super::{ContactForce, ForceAccumulator, ForceSensor, ForceStats, ImpedanceAxis, NoiseStream, ParamError, ToolState, check};

/// Every constant of the scrubbing model; `Default` is the §5.4 table with K_s and K_sub
/// re-calibrated (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrubbingConfig {
    /// Pad radius R (m).
    pub pad_radius_m: f64,
    /// Radial width of the rim bevel (m).
    pub bevel_width_m: f64,
    /// Depth of the rim bevel at the edge (m).
    pub bevel_depth_m: f64,
    /// Winkler pad stiffness k_w (Pa/m).
    pub pad_stiffness_pa_per_m: f64,
    /// Hunt–Crossley damping c_hc (s/m).
    pub hunt_crossley_s_per_m: f64,
    /// Normal stiffness of the reference trial, fixed (N/m).
    pub k_z_n_per_m: f64,
    /// Friction coefficient μ.
    pub friction: f64,
    /// Regularisation speed v_ε of the friction (m/s).
    pub slip_speed_mps: f64,
    /// Stain removal coefficient K_s (1/Pa).
    pub removal_per_pa: f64,
    /// σ of the per-seed lognormal factor on K_s.
    pub removal_sigma_ln: f64,
    /// Critical pressure of stain removal p_c (Pa).
    pub critical_pressure_pa: f64,
    /// Reference speed v0 (m/s).
    pub ref_speed_mps: f64,
    /// Speed exponent β.
    pub speed_exponent: f64,
    /// Substrate scratch coefficient K_sub (1/Pa).
    pub scratch_per_pa: f64,
    /// Critical pressure of scratching p_c,sub (Pa).
    pub scratch_pressure_pa: f64,
    /// Scratch depth that counts as damage (m).
    pub damage_depth_m: f64,
    /// Fraction of damaged stain pixels that makes the board damaged.
    pub damage_fraction: f64,
    /// Median stain thickness s_med (m).
    pub stain_median_m: f64,
    /// σ_ln of the stain thickness.
    pub stain_sigma_ln: f64,
    /// Correlation length ℓ of the stain field, `exp(−d²/ℓ²)` (m).
    pub stain_correlation_m: f64,
    /// Side of the stain square (m).
    pub stain_size_m: f64,
    /// Pixel size (m).
    pub pixel_m: f64,
    /// Half extent of the board in x and y (m).
    pub board_half_m: [f64; 2],
    /// Median perception threshold (m).
    pub perception_threshold_m: f64,
    /// σ_ln of the perception threshold.
    pub perception_sigma_ln: f64,
    /// Probability that a pixel's decision flips.
    pub perception_flip: f64,
    /// σ of the registration offset e0 (m).
    pub reg_offset_sigma_m: f64,
    /// σ of each registration tilt (degrees).
    pub reg_tilt_sigma_deg: f64,
    /// Robot layer of the reference trial.
    pub robot: RobotConfig,
    /// Half length of a stroke (its x runs over ±this) (m).
    pub stroke_half_length_m: f64,
    /// Distance between strokes (m).
    pub pitch_m: f64,
    /// Strokes per coverage.
    pub strokes: usize,
    /// Coverages (there and back).
    pub coverages: usize,
    /// Acceleration of each path segment (m/s²).
    pub accel_mps2: f64,
    /// Approach duration (s).
    pub approach_s: f64,
    /// Dwell before the path (s).
    pub dwell_s: f64,
    /// Retract duration (s).
    pub retract_s: f64,
    /// Set-point height above the surface before the approach (m).
    pub clearance_m: f64,
}

impl Default for ScrubbingConfig {
    fn default() -> Self {
        ScrubbingConfig {
            pad_radius_m: 12e-3,
            bevel_width_m: 3e-3,
            bevel_depth_m: 1e-3,
            pad_stiffness_pa_per_m: 3e7,
            hunt_crossley_s_per_m: 0.6,
            k_z_n_per_m: 2000.0,
            friction: 0.6,
            slip_speed_mps: 2e-3,
            removal_per_pa: 2.3e-8,
            removal_sigma_ln: 0.1,
            critical_pressure_pa: 10e3,
            ref_speed_mps: 0.1,
            speed_exponent: 0.5,
            scratch_per_pa: 1.5e-10,
            scratch_pressure_pa: 25e3,
            damage_depth_m: 0.3e-6,
            damage_fraction: 0.10,
            stain_median_m: 12e-6,
            stain_sigma_ln: 0.5,
            stain_correlation_m: 1.5e-3,
            stain_size_m: 30e-3,
            pixel_m: 0.5e-3,
            board_half_m: [45e-3, 40e-3],
            perception_threshold_m: 0.5e-6,
            perception_sigma_ln: 0.3,
            perception_flip: 0.003,
            reg_offset_sigma_m: 0.5e-3,
            reg_tilt_sigma_deg: 0.3,
            robot: RobotConfig { mass_kg: 4.0, dt_s: 1e-3, force_noise_n: 0.2, v_ref_mps: 0.25 },
            stroke_half_length_m: 24.75e-3,
            pitch_m: 7.5e-3,
            strokes: 4,
            coverages: 2,
            accel_mps2: 0.75,
            approach_s: 0.4,
            dwell_s: 0.2,
            retract_s: 0.3,
            clearance_m: 3e-3,
        }
    }
}

impl ScrubbingConfig {
    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("cfg.pad_radius_m", self.pad_radius_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.bevel_width_m", self.bevel_width_m, 0.0, false, self.pad_radius_m, "[0, pad_radius_m]")?;
        check("cfg.bevel_depth_m", self.bevel_depth_m, 0.0, false, 0.05, "[0, 0.05]")?;
        check("cfg.pad_stiffness_pa_per_m", self.pad_stiffness_pa_per_m, 0.0, true, 1e12, "(0, 1e12]")?;
        check("cfg.hunt_crossley_s_per_m", self.hunt_crossley_s_per_m, 0.0, false, 100.0, "[0, 100]")?;
        check("cfg.k_z_n_per_m", self.k_z_n_per_m, 0.0, true, 5000.0, "(0, 5000]")?;
        check("cfg.friction", self.friction, 0.0, false, 2.0, "[0, 2]")?;
        check("cfg.slip_speed_mps", self.slip_speed_mps, 0.0, true, 1.0, "(0, 1]")?;
        check("cfg.removal_per_pa", self.removal_per_pa, 0.0, false, 1e-3, "[0, 1e-3]")?;
        check("cfg.removal_sigma_ln", self.removal_sigma_ln, 0.0, false, 2.0, "[0, 2]")?;
        check("cfg.critical_pressure_pa", self.critical_pressure_pa, 0.0, false, 1e8, "[0, 1e8]")?;
        check("cfg.ref_speed_mps", self.ref_speed_mps, 0.0, true, 10.0, "(0, 10]")?;
        check("cfg.speed_exponent", self.speed_exponent, 0.0, false, 3.0, "[0, 3]")?;
        check("cfg.scratch_per_pa", self.scratch_per_pa, 0.0, false, 1e-3, "[0, 1e-3]")?;
        check("cfg.scratch_pressure_pa", self.scratch_pressure_pa, 0.0, false, 1e8, "[0, 1e8]")?;
        check("cfg.damage_depth_m", self.damage_depth_m, 0.0, false, 1e-3, "[0, 1e-3]")?;
        check("cfg.damage_fraction", self.damage_fraction, 0.0, false, 1.0, "[0, 1]")?;
        check("cfg.stain_median_m", self.stain_median_m, 0.0, true, 1e-3, "(0, 1e-3]")?;
        check("cfg.stain_sigma_ln", self.stain_sigma_ln, 0.0, false, 3.0, "[0, 3]")?;
        check("cfg.pixel_m", self.pixel_m, 1e-5, false, 5e-3, "[1e-5, 5e-3]")?;
        check("cfg.stain_correlation_m", self.stain_correlation_m, 0.0, true, 0.05, "(0, 0.05]")?;
        for v in self.board_half_m {
            check("cfg.board_half_m", v, 0.0, true, 0.5, "(0, 0.5]")?;
            check("cfg.board_half_m / pixel_m", 2.0 * v / self.pixel_m, 4.0, false, 4000.0, "[4, 4000] pixels")?;
        }
        check(
            "cfg.stain_size_m",
            self.stain_size_m,
            self.pixel_m,
            false,
            2.0 * self.board_half_m[0].min(self.board_half_m[1]),
            "[pixel_m, board]",
        )?;
        check("cfg.perception_threshold_m", self.perception_threshold_m, 0.0, false, 1e-3, "[0, 1e-3]")?;
        check("cfg.perception_sigma_ln", self.perception_sigma_ln, 0.0, false, 3.0, "[0, 3]")?;
        check("cfg.perception_flip", self.perception_flip, 0.0, false, 0.5, "[0, 0.5]")?;
        check("cfg.reg_offset_sigma_m", self.reg_offset_sigma_m, 0.0, false, 0.01, "[0, 0.01]")?;
        check("cfg.reg_tilt_sigma_deg", self.reg_tilt_sigma_deg, 0.0, false, 10.0, "[0, 10]")?;
        self.robot.validate()?;
        check("cfg.stroke_half_length_m", self.stroke_half_length_m, 0.0, true, self.board_half_m[0], "(0, board_half_m[0]]")?;
        check("cfg.pitch_m", self.pitch_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.strokes", self.strokes as f64, 1.0, false, 100.0, "[1, 100]")?;
        check("cfg.coverages", self.coverages as f64, 1.0, false, 20.0, "[1, 20]")?;
        check("cfg.accel_mps2", self.accel_mps2, 0.0, true, 100.0, "(0, 100]")?;
        check("cfg.approach_s", self.approach_s, 0.0, true, 60.0, "(0, 60]")?;
        check("cfg.dwell_s", self.dwell_s, 0.0, false, 60.0, "[0, 60]")?;
        check("cfg.retract_s", self.retract_s, 0.0, true, 60.0, "(0, 60]")?;
        check("cfg.clearance_m", self.clearance_m, 0.0, true, 0.1, "(0, 0.1]")
    }

    /// The reference path's corners, in order (m).
    pub fn path_waypoints(&self) -> Vec<[f64; 2]> {
        let n = self.strokes;
        let xh = self.stroke_half_length_m;
        let line_y = |k: usize| (k as f64 - 0.5 * (n as f64 - 1.0)) * self.pitch_m;
        let mut pts = Vec::new();
        let mut x = -xh;
        for cov in 0..self.coverages {
            for s in 0..n {
                let k = if cov % 2 == 0 { s } else { n - 1 - s };
                let y = line_y(k);
                pts.push([x, y]);
                x = -x;
                pts.push([x, y]);
            }
        }
        pts.dedup();
        pts
    }
}

/// What the camera reports after a scrubbing trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrubbingMeasurement {
    /// Cleaned fraction `Y = 1 − N_after/N_before`.
    pub cleaned_fraction: f64,
    /// Whether the substrate is damaged (more than the damage fraction of stain pixels
    /// scratched deeper than the damage depth).
    pub damaged: bool,
    /// Fraction of stain pixels scratched deeper than the damage depth.
    pub damaged_fraction: f64,
}

/// The scrubbing board: stain and scratch fields, registration, removal coefficient.
#[derive(Debug, Clone)]
pub struct StainPatch {
    cfg: ScrubbingConfig,
    nx: usize,
    ny: usize,
    pix: f64,
    x0: f64,
    y0: f64,
    /// Stain thickness, row-major `j·nx + i` (m).
    s: Vec<f64>,
    s0: Vec<f64>,
    /// Scratch depth (m).
    d: Vec<f64>,
    /// Registration error (m).
    e: Vec<f64>,
    /// Stain square in pixels: [i0, i1) × [j0, j1).
    stain_box: [usize; 4],
    /// Scratch: elastic pressure of the pixels in the pad's box (Pa).
    p: Vec<f64>,
    removal_per_pa: f64,
    time_s: f64,
}

impl StainPatch {
    /// A fresh board for trial `seed` (stain field, registration, removal factor). Allocates
    /// everything [`step`](Self::step) needs.
    pub fn new(cfg: &ScrubbingConfig, seed: u64) -> Result<StainPatch, ParamError> {
        cfg.validate()?;
        let pix = cfg.pixel_m;
        let nx = (2.0 * cfg.board_half_m[0] / pix).round() as usize;
        let ny = (2.0 * cfg.board_half_m[1] / pix).round() as usize;
        let (x0, y0) = (-0.5 * nx as f64 * pix, -0.5 * ny as f64 * pix);
        let mut rr = NoiseStream::new(seed, "scrubbing.registration");
        let e0 = cfg.reg_offset_sigma_m * rr.gauss();
        let tx = (cfg.reg_tilt_sigma_deg * rr.gauss()).to_radians();
        let ty = (cfg.reg_tilt_sigma_deg * rr.gauss()).to_radians();
        let mut e = vec![0.0; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (x0 + (i as f64 + 0.5) * pix, y0 + (j as f64 + 0.5) * pix);
                e[j * nx + i] = e0 + tx * x + ty * y;
            }
        }
        // Stain square.
        let half = 0.5 * cfg.stain_size_m;
        let i0 = (((-half - x0) / pix).round().max(0.0) as usize).min(nx);
        let i1 = (((half - x0) / pix).round().max(0.0) as usize).min(nx);
        let j0 = (((-half - y0) / pix).round().max(0.0) as usize).min(ny);
        let j1 = (((half - y0) / pix).round().max(0.0) as usize).min(ny);
        let g =
            gaussian_field(i1 - i0, j1 - j0, 0.5 * cfg.stain_correlation_m / pix, &mut NoiseStream::new(seed, "scrubbing.stain"));
        let mut s = vec![0.0; nx * ny];
        for j in j0..j1 {
            for i in i0..i1 {
                s[j * nx + i] = cfg.stain_median_m * (cfg.stain_sigma_ln * g[(j - j0) * (i1 - i0) + (i - i0)]).exp();
            }
        }
        let box_n = (2.0 * cfg.pad_radius_m / pix).ceil() as usize + 3;
        let removal_per_pa = cfg.removal_per_pa * NoiseStream::new(seed, "scrubbing.removal").lognormal(cfg.removal_sigma_ln);
        Ok(StainPatch {
            cfg: *cfg,
            nx,
            ny,
            pix,
            x0,
            y0,
            s0: s.clone(),
            s,
            d: vec![0.0; nx * ny],
            e,
            stain_box: [i0, i1, j0, j1],
            p: vec![0.0; box_n * box_n],
            removal_per_pa,
            time_s: 0.0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ScrubbingConfig {
        &self.cfg
    }

    /// Simulated time so far (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The stain removal coefficient of this trial, K_s·LN (1/Pa).
    pub fn removal_per_pa(&self) -> f64 {
        self.removal_per_pa
    }

    /// Stain thickness left at `(x, y)`, nearest pixel, 0 off the board (m).
    pub fn stain_at(&self, x_m: f64, y_m: f64) -> f64 {
        let i = ((x_m - self.x0) / self.pix).floor();
        let j = ((y_m - self.y0) / self.pix).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return 0.0;
        }
        self.s[j as usize * self.nx + i as usize]
    }

    /// Advances the contact by `dt_s` with the pad at `tool` (face centre); removes stain,
    /// scratches the bare board and returns the force of the board on the pad.
    /// Real-time safe: no allocation; cost ∝ the pixels under the pad.
    pub fn step(&mut self, dt_s: f64, tool: &ToolState) -> ContactForce {
        if !(dt_s > 0.0) || !dt_s.is_finite() {
            return ContactForce::default();
        }
        self.time_s += dt_s;
        let [xt, yt, zt] = tool.pos_m;
        let [vx, vy, vz] = tool.vel_mps;
        if !(xt.is_finite() && yt.is_finite() && zt.is_finite() && vx.is_finite() && vy.is_finite() && vz.is_finite()) {
            return ContactForce::default();
        }
        let c = self.cfg;
        let (nx, ny, pix) = (self.nx, self.ny, self.pix);
        let rad = c.pad_radius_m;
        let r_in = (rad - c.bevel_width_m).max(0.0);
        let bevel_k = if c.bevel_width_m > 0.0 { c.bevel_depth_m / (c.bevel_width_m * c.bevel_width_m) } else { 0.0 };
        // Pixel box of the pad (clamped to the board).
        let fi0 = ((xt - rad - self.x0) / pix).floor();
        let fj0 = ((yt - rad - self.y0) / pix).floor();
        let fi1 = ((xt + rad - self.x0) / pix).ceil() + 1.0;
        let fj1 = ((yt + rad - self.y0) / pix).ceil() + 1.0;
        let clamp = |v: f64, n: usize| v.clamp(0.0, n as f64) as usize;
        let (i0, i1, j0, j1) = (clamp(fi0, nx), clamp(fi1, nx), clamp(fj0, ny), clamp(fj1, ny));
        if i0 >= i1 || j0 >= j1 {
            return ContactForce::default();
        }
        let bw = i1 - i0;
        if bw * (j1 - j0) > self.p.len() {
            // Cannot happen with the box size from `new`; be safe rather than index out of range.
            return ContactForce::default();
        }
        let mut sum = 0.0;
        let (rad2, rin2) = (rad * rad, r_in * r_in);
        for j in j0..j1 {
            let dyp = self.y0 + (j as f64 + 0.5) * pix - yt;
            for i in i0..i1 {
                let dxp = self.x0 + (i as f64 + 0.5) * pix - xt;
                let r2 = dxp * dxp + dyp * dyp;
                let k = j * nx + i;
                let mut p = 0.0;
                if r2 <= rad2 {
                    let b = if r2 > rin2 {
                        let u = r2.sqrt() - r_in;
                        bevel_k * u * u
                    } else {
                        0.0
                    };
                    let delta = self.s[k] + self.e[k] - zt - b;
                    if delta > 0.0 {
                        p = c.pad_stiffness_pa_per_m * delta;
                    }
                }
                self.p[(j - j0) * bw + (i - i0)] = p;
                sum += p;
            }
        }
        let hc = (1.0 - 1.5 * c.hunt_crossley_s_per_m * vz).max(0.0);
        let force = hc * sum * pix * pix;
        if force <= 0.0 {
            return ContactForce::default();
        }
        let speed = vx.hypot(vy);
        let rate = c.ref_speed_mps * (speed / c.ref_speed_mps).powf(c.speed_exponent) * dt_s;
        if rate > 0.0 {
            for j in j0..j1 {
                for i in i0..i1 {
                    let p = hc * self.p[(j - j0) * bw + (i - i0)];
                    if p <= c.critical_pressure_pa.min(c.scratch_pressure_pa) {
                        continue;
                    }
                    let k = j * nx + i;
                    if self.s[k] > 0.0 {
                        let ds = self.removal_per_pa * (p - c.critical_pressure_pa).max(0.0) * rate;
                        self.s[k] = (self.s[k] - ds).max(0.0);
                    }
                    if self.s[k] <= 0.0 {
                        self.d[k] += c.scratch_per_pa * (p - c.scratch_pressure_pa).max(0.0) * rate;
                    }
                }
            }
        }
        let reg = 1.0 / (speed * speed + c.slip_speed_mps * c.slip_speed_mps).sqrt();
        let ft = c.friction * force;
        ContactForce { normal_n: force, tangential_n: [-ft * vx * reg, -ft * vy * reg] }
    }

    /// Photographs the stain square before and after (perception noise from `seed`) and
    /// inspects the substrate. May allocate.
    pub fn measure(&self, seed: u64) -> ScrubbingMeasurement {
        let c = &self.cfg;
        let mut rng = NoiseStream::new(seed, "scrubbing.perception");
        let [i0, i1, j0, j1] = self.stain_box;
        let mut count = |field: &[f64]| -> usize {
            let mut n = 0;
            for j in j0..j1 {
                for i in i0..i1 {
                    let thr = c.perception_threshold_m * rng.lognormal(c.perception_sigma_ln);
                    let mut stained = field[j * self.nx + i] > thr;
                    if rng.uniform() < c.perception_flip {
                        stained = !stained;
                    }
                    n += stained as usize;
                }
            }
            n
        };
        let before = count(&self.s0);
        let after = count(&self.s);
        let pixels = (i1 - i0) * (j1 - j0);
        let mut damaged_px = 0;
        for j in j0..j1 {
            for i in i0..i1 {
                damaged_px += (self.d[j * self.nx + i] > c.damage_depth_m) as usize;
            }
        }
        let damaged_fraction = if pixels > 0 { damaged_px as f64 / pixels as f64 } else { 0.0 };
        ScrubbingMeasurement {
            cleaned_fraction: if before > 0 { 1.0 - after as f64 / before as f64 } else { 1.0 },
            damaged: damaged_fraction > c.damage_fraction,
            damaged_fraction,
        }
    }
}

/// A unit-variance Gaussian field on `nx × ny` pixels: white noise filtered by a separable
/// Gaussian of `sigma_px` pixels (correlation `exp(−d²/(2σ)²)`), normalised exactly.
fn gaussian_field(nx: usize, ny: usize, sigma_px: f64, rng: &mut NoiseStream) -> Vec<f64> {
    let half = (4.0 * sigma_px).ceil().max(1.0) as usize;
    let mut g: Vec<f64> = (0..=2 * half)
        .map(|i| {
            let u = (i as f64 - half as f64) / sigma_px;
            (-0.5 * u * u).exp()
        })
        .collect();
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    g.iter_mut().for_each(|v| *v /= norm);
    let (wx, wy) = (nx + 2 * half, ny + 2 * half);
    let white: Vec<f64> = (0..wx * wy).map(|_| rng.gauss()).collect();
    // Along x, then along y.
    let mut tmp = vec![0.0; nx * wy];
    for j in 0..wy {
        for i in 0..nx {
            tmp[j * nx + i] = g.iter().enumerate().map(|(k, gk)| gk * white[j * wx + i + k]).sum();
        }
    }
    let mut out = vec![0.0; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            out[j * nx + i] = g.iter().enumerate().map(|(k, gk)| gk * tmp[(j + k) * nx + i]).sum();
        }
    }
    out
}

/// Process parameters of a scrubbing trial (what the learner varies).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrubbingParams {
    /// Speed relative to the robot's maximum, v ∈ [0.01, 1]; feed `v_f = v·V_ref`.
    pub v_rel: f64,
    /// Normal-force set point f_n ∈ (0, 40] N.
    pub normal_force_n: f64,
    /// Lateral stiffness k_xy ∈ (0, 5000] N/m (the dissertation's k_x; both x and y).
    pub k_xy_n_per_m: f64,
    /// Oscillation frequency f_x ∈ [0, 20] Hz.
    pub osc_freq_hz: f64,
    /// Oscillation amplitude A_x ∈ [0, 50] N.
    pub osc_amp_n: f64,
    /// Damping ratio ζ ∈ [0.1, 1] (all axes).
    pub damping_ratio: f64,
}

impl Default for ScrubbingParams {
    /// The dissertation's optimum (§0): v = 0.3, f_n = 11.25 N, k_x = 3500 N/m, f_x = 3 Hz,
    /// A_x = 5 N; ζ = 0.7.
    fn default() -> Self {
        ScrubbingParams {
            v_rel: 0.3,
            normal_force_n: 11.25,
            k_xy_n_per_m: 3500.0,
            osc_freq_hz: 3.0,
            osc_amp_n: 5.0,
            damping_ratio: 0.7,
        }
    }
}

impl ScrubbingParams {
    /// Checks the documented ranges (NaN fails).
    pub fn validate(&self) -> Result<(), ParamError> {
        check("v_rel", self.v_rel, 0.01, false, 1.0, "[0.01, 1]")?;
        check("normal_force_n", self.normal_force_n, 0.0, true, 40.0, "(0, 40]")?;
        check("k_xy_n_per_m", self.k_xy_n_per_m, 0.0, true, 5000.0, "(0, 5000]")?;
        check("osc_freq_hz", self.osc_freq_hz, 0.0, false, 20.0, "[0, 20]")?;
        check("osc_amp_n", self.osc_amp_n, 0.0, false, 50.0, "[0, 50]")?;
        check("damping_ratio", self.damping_ratio, 0.1, false, 1.0, "[0.1, 1]")
    }
}

/// The result of a reference scrubbing trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrubbingOutcome {
    /// The camera's reading.
    pub measurement: ScrubbingMeasurement,
    /// Normal-force statistics over the path.
    pub force: ForceStats,
    /// Length of the reference path (m).
    pub path_length_m: f64,
    /// Simulated duration of the trial (s).
    pub sim_duration_s: f64,
}

/// Runs the §5.4 reference schedule with `params` on a fresh board of trial `seed` and
/// measures it.
pub fn run_trial(cfg: &ScrubbingConfig, params: &ScrubbingParams, seed: u64) -> Result<ScrubbingOutcome, ParamError> {
    params.validate()?;
    let mut patch = StainPatch::new(cfg, seed)?;
    let rc = cfg.robot;
    let dt = rc.dt_s;
    let (m, zeta) = (rc.mass_kg, params.damping_ratio);
    let pts = cfg.path_waypoints();
    let start = pts[0];
    let mut axes = [
        ImpedanceAxis::new(m, params.k_xy_n_per_m, zeta, start[0]),
        ImpedanceAxis::new(m, params.k_xy_n_per_m, zeta, start[1]),
        ImpedanceAxis::new(m, cfg.k_z_n_per_m, zeta, cfg.clearance_m),
    ];
    let mut noise = [
        NoiseStream::new(seed, "scrubbing.noise.x"),
        NoiseStream::new(seed, "scrubbing.noise.y"),
        NoiseStream::new(seed, "scrubbing.noise.z"),
    ];
    let mut sensor = ForceSensor::iiwa(seed, "scrubbing.sensor");
    let v_f = params.v_rel * rc.v_ref_mps;
    let f_n = params.normal_force_n;
    let end = *pts.last().unwrap_or(&start);
    let mut phases = vec![
        Phase::at(PhaseKind::Approach, start, cfg.approach_s, cfg.clearance_m),
        Phase::at(PhaseKind::Dwell, start, cfg.dwell_s, 0.0),
    ];
    let mut path_length_m = 0.0;
    for w in pts.windows(2) {
        phases.push(Phase::feed(w[0], w[1], v_f, cfg.accel_mps2));
        path_length_m += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
    }
    phases.push(Phase::at(PhaseKind::Retract, end, cfg.retract_s, cfg.clearance_m));
    let mut acc = ForceAccumulator::default();
    let mut t = 0.0;
    let mut t_path = 0.0;
    let omega = core::f64::consts::TAU * params.osc_freq_hz;
    for ph in &phases {
        for s in 0..ph.steps(dt) {
            let r = ph.reference(((s + 1) as f64 * dt).min(ph.duration_s));
            let tool = ToolState {
                pos_m: [axes[0].pos_m, axes[1].pos_m, axes[2].pos_m],
                vel_mps: [axes[0].vel_mps, axes[1].vel_mps, axes[2].vel_mps],
            };
            let f = patch.step(dt, &tool);
            let overlay = if ph.kind == PhaseKind::Feed { params.osc_amp_n * (omega * t_path).sin() } else { 0.0 };
            let ext = [f.tangential_n[0], f.tangential_n[1] + overlay, f.normal_n - f_n * r.force_scale];
            for i in 0..3 {
                let w = rc.force_noise_n * noise[i].gauss();
                axes[i].step(dt, r.pos[i], r.vel[i], ext[i] + w);
            }
            let sensed = sensor.update(dt, f.normal_n);
            if ph.kind == PhaseKind::Feed {
                acc.add(f.normal_n, f_n, sensed);
                t_path += dt;
            }
            t += dt;
        }
    }
    Ok(ScrubbingOutcome { measurement: patch.measure(seed), force: acc.stats(), path_length_m, sim_duration_s: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn median(v: &mut [f64]) -> f64 {
        test_support::median(v)
    }

    fn median_y(p: &ScrubbingParams) -> (f64, usize) {
        let cfg = ScrubbingConfig::default();
        let mut y = Vec::new();
        let mut damaged = 0;
        for seed in 0..6 {
            let o = run_trial(&cfg, p, seed).unwrap();
            y.push(o.measurement.cleaned_fraction);
            damaged += o.measurement.damaged as usize;
        }
        (median(&mut y), damaged)
    }

    /// A board with a uniform stain of `s` in the square and no registration error.
    fn uniform_board(cfg: &ScrubbingConfig, s: f64) -> StainPatch {
        let mut b = StainPatch::new(cfg, 2).unwrap();
        b.e.iter_mut().for_each(|v| *v = 0.0);
        let [i0, i1, j0, j1] = b.stain_box;
        for j in j0..j1 {
            for i in i0..i1 {
                b.s[j * b.nx + i] = s;
            }
        }
        b
    }

    #[test]
    fn stain_removal_matches_the_non_preston_closed_form() {
        let cfg = ScrubbingConfig { removal_sigma_ln: 0.0, ..ScrubbingConfig::default() };
        let s0 = 12e-6;
        let mut b = uniform_board(&cfg, s0);
        let delta = 0.7e-3; // held constant at the pad centre: p = k_w·δ = 21 kPa
        let v = 0.05;
        let (dt, n) = (1e-3, 200);
        let mut f = ContactForce::default();
        for _ in 0..n {
            let z = b.stain_at(0.1e-3, 0.1e-3) - delta;
            f = b.step(dt, &ToolState { pos_m: [0.0, 0.0, z], vel_mps: [v, 0.0, 0.0] });
        }
        let p = cfg.pad_stiffness_pa_per_m * delta;
        let rate = cfg.removal_per_pa * (p - cfg.critical_pressure_pa) * cfg.ref_speed_mps * (v / cfg.ref_speed_mps).sqrt();
        let exact = s0 - rate * dt * n as f64;
        let got = b.stain_at(0.1e-3, 0.1e-3);
        assert!((got - exact).abs() < 1e-3 * s0, "stain {got} vs {exact}");
        // Regularised Coulomb friction against the velocity.
        let expect = -cfg.friction * f.normal_n * v / (v * v + cfg.slip_speed_mps * cfg.slip_speed_mps).sqrt();
        assert!((f.tangential_n[0] - expect).abs() < 1e-9 && f.tangential_n[1] == 0.0);
        // Nothing is scratched while stain remains.
        assert!(b.d.iter().all(|&d| d == 0.0));
    }

    #[test]
    fn pad_force_matches_the_bevelled_winkler_integral() {
        // F = k_w·(π R²·δ − ∫ b dA), ∫ b dA = 2π·(depth/w²)·∫₀^w u²(r_in + u) du, once δ > depth.
        let cfg = ScrubbingConfig { pixel_m: 0.1e-3, board_half_m: [30e-3, 30e-3], ..ScrubbingConfig::default() };
        let mut b = uniform_board(&cfg, 0.0);
        let delta = 1.2e-3;
        let f = b.step(1e-3, &ToolState { pos_m: [0.0, 0.0, -delta], vel_mps: [0.0; 3] });
        let (r, w, dep) = (cfg.pad_radius_m, cfg.bevel_width_m, cfg.bevel_depth_m);
        let rin = r - w;
        let vb = core::f64::consts::TAU * dep / (w * w) * (rin * w.powi(3) / 3.0 + w.powi(4) / 4.0);
        let exact = cfg.pad_stiffness_pa_per_m * (core::f64::consts::PI * r * r * delta - vb);
        assert!((f.normal_n / exact - 1.0).abs() < 0.01, "{} vs {exact}", f.normal_n);
    }

    #[test]
    fn perception_counts_flips_only_on_an_untouched_or_clean_board() {
        let cfg = ScrubbingConfig::default();
        let b = StainPatch::new(&cfg, 4).unwrap();
        let m = b.measure(4);
        assert!(m.cleaned_fraction.abs() < 0.01, "untouched: Y = {}", m.cleaned_fraction);
        let mut clean = b.clone();
        clean.s.iter_mut().for_each(|v| *v = 0.0);
        let y = clean.measure(4).cleaned_fraction;
        assert!((y - (1.0 - cfg.perception_flip)).abs() < 0.003, "clean: Y = {y}");
    }

    #[test]
    fn stain_field_has_unit_variance_and_the_stated_correlation() {
        let sigma_px = 1.5; // ℓ = 3 pixels
        let n = 300;
        let g = gaussian_field(n, n, sigma_px, &mut NoiseStream::new(9, "test.field"));
        let var = g.iter().map(|v| v * v).sum::<f64>() / g.len() as f64;
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        // Correlation at lag ℓ = 2σ = 3 pixels: exp(−1).
        let mut c = 0.0;
        let mut m = 0;
        for j in 0..n {
            for i in 0..n - 3 {
                c += g[j * n + i] * g[j * n + i + 3];
                m += 1;
            }
        }
        let rho = c / m as f64 / var;
        assert!((rho - (-1.0f64).exp()).abs() < 0.05, "ρ(ℓ) = {rho}");
    }

    #[test]
    fn optimum_and_trends_follow_the_prototype() {
        let opt = ScrubbingParams::default();
        let (y_opt, dmg_opt) = median_y(&opt);
        assert!((0.93..=0.99).contains(&y_opt), "Y at the optimum {y_opt}");
        assert_eq!(dmg_opt, 0);
        let (y8, _) = median_y(&ScrubbingParams { normal_force_n: 8.0, ..opt });
        let (y15, _) = median_y(&ScrubbingParams { normal_force_n: 15.0, ..opt });
        let (y20, dmg20) = median_y(&ScrubbingParams { normal_force_n: 20.0, ..opt });
        assert!(y8 < y_opt && y_opt < y15 && y15 <= y20, "Y(f_n): {y8} {y_opt} {y15} {y20}");
        assert!((1..6).contains(&dmg20), "damaged at 20 N in {dmg20} of 6 seeds");
        let (y02, _) = median_y(&ScrubbingParams { v_rel: 0.2, ..opt });
        let (y06, _) = median_y(&ScrubbingParams { v_rel: 0.6, ..opt });
        assert!(y02 > y_opt && y_opt > y06, "Y(v): {y02} {y_opt} {y06}");
    }

    #[test]
    fn same_seed_is_bit_identical_and_seeds_differ() {
        let cfg = ScrubbingConfig::default();
        let p = ScrubbingParams::default();
        let key = |o: &ScrubbingOutcome| {
            [o.measurement.cleaned_fraction, o.measurement.damaged_fraction, o.force.mean_n, o.force.max_n, o.force.sensed_mean_n]
                .map(f64::to_bits)
        };
        let a = run_trial(&cfg, &p, 11).unwrap();
        let b = run_trial(&cfg, &p, 11).unwrap();
        assert_eq!(key(&a), key(&b));
        let c = run_trial(&cfg, &p, 12).unwrap();
        assert_ne!(key(&a)[0], key(&c)[0]);
        assert_ne!(key(&a)[2], key(&c)[2]);
    }

    #[test]
    fn bad_parameters_are_errors_naming_the_field() {
        let cfg = ScrubbingConfig::default();
        let ok = ScrubbingParams::default();
        let cases = [
            ("v_rel", ScrubbingParams { v_rel: 0.0, ..ok }),
            ("normal_force_n", ScrubbingParams { normal_force_n: f64::NAN, ..ok }),
            ("normal_force_n", ScrubbingParams { normal_force_n: -5.0, ..ok }),
            ("k_xy_n_per_m", ScrubbingParams { k_xy_n_per_m: 1e9, ..ok }),
            ("osc_freq_hz", ScrubbingParams { osc_freq_hz: -1.0, ..ok }),
            ("osc_amp_n", ScrubbingParams { osc_amp_n: f64::NAN, ..ok }),
            ("damping_ratio", ScrubbingParams { damping_ratio: 2.0, ..ok }),
        ];
        for (field, p) in cases {
            let e = run_trial(&cfg, &p, 0).unwrap_err();
            assert_eq!(e.field, field);
            assert!(e.to_string().contains(field));
        }
        let bad = ScrubbingConfig { pixel_m: 0.0, ..cfg };
        assert_eq!(StainPatch::new(&bad, 0).unwrap_err().field, "cfg.pixel_m");
        let mut b = StainPatch::new(&cfg, 0).unwrap();
        let f = b.step(1e-3, &ToolState { pos_m: [0.0, f64::INFINITY, 0.0], vel_mps: [0.0; 3] });
        assert_eq!(f, ContactForce::default());
        // Far off the board: no contact, no panic.
        let f = b.step(1e-3, &ToolState { pos_m: [1.0, -1.0, -1e-3], vel_mps: [0.0; 3] });
        assert_eq!(f, ContactForce::default());
    }
}
