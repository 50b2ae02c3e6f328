//! Drum sanding of an additively manufactured ABS patch (§5.2, §5.3, §4): a Dremel-like drum
//! on a Winkler pad pressed onto a height field, Preston removal with a threshold pressure and
//! sheet wear, sub-grid fine texture, frictional heat and burn, and a profilometer.
//!
//! # Patch
//! A 24 × 12 mm height field `h(x, y)` on 600 × 8 cells (x along the feed, y along the drum
//! axis), with the fine-texture RMS `r(x, y)` of each cell. The initial surface is the
//! stair-step of AM layers: equal layer steps with a period of 0.8 mm (± 8 % per part), each
//! riser jittered by 10 % of the period about its nominal place (not accumulated: layers sit
//! at fixed heights, so the steps do not random-walk into a waviness of ≈ 0.2 mm), each riser a
//! raised cosine over a quarter period (rounded corners), least-squares levelled, scaled so that
//! the profilometer below reads Ra = 90 µm (step height ≈ 0.36 mm; a sawtooth has Ra = H/4);
//! r₀ = 4 µm. The part's true surface is `h + e` with the registration error
//! `e = e0 + θx(x − xc) + ½κe(x − xc)² + θy(y − yc)` (σ: 0.2 mm, 0.3°, 3 m⁻¹, 0.1°), drawn
//! per seed.
//!
//! # Contact (§5.2)
//! The drum (radius R, width w) touches along its lowest generator; with the part curvature
//! κ_part folded into it, `1/R_eff = 1/R + κ_part`, its surface is
//! `z_tool(x) = z + (x − x_t)²/(2R_eff)`. Each cell under the drum has the pad deflection
//! `δ_ij = h_ij + e_ij − z_tool(x_ij)` and pressure `p_ij = k_w·δ_ij` where positive (Winkler
//! pad, `k_w ≈ E_pad/t_pad`); the normal force is
//! `F_c = (1 + 1.5·c_hc·(−ż))₊·Σ k_w·δ_ij·ΔA` (Hunt–Crossley damping), and the pressures
//! used below carry the same factor. The drum's surface slides at `v_rel = |ω·R·x̂ + v_tool|`
//! (≈ 4 m/s at 6000 rpm); the tangential force on the tool is `μ·F_c` against that sliding
//! direction. Cells partly covered by the drum width count by their covered fraction.
//!
//! # Removal (Preston with threshold and wear, §1, §5.3)
//! `∂h/∂t = −K_p·(p − p_th)₊·v_rel`, `K_p = K_ref·(d_g/22 µm)/(1 + E_paper/E0)·LN(0, 0.1)`,
//! with `E_paper = ∫ μ·F_c·v_rel dt` the friction energy spent on the current sheet (a new
//! sheet resets it and draws a new lognormal factor). Sources: Preston's equation
//! (attawaygems; LLNL OSTI 10193440), Archard `K_p = k/H` (NPTEL tribology 7.5).
//!
//! # Calibration (deviation from the §5.3 table)
//! §5.3's K_ref = 4e-10 Pa⁻¹ and η = 0.25 were calibrated on a prototype; here they gave
//! Ra ≈ 20 µm and T_peak ≈ 85 °C at the dissertation's optimum (v = 0.01, f_n = 0.5 N,
//! k_z = 400 N/m) instead of the intended ≈ 10 µm on the constraint boundary. Two things differ:
//! the mean normal force is ≈ 0.44 N, not 0.5 N, because the surface sinks away from the
//! nominal one as it is removed (`F ≈ f_n + k_z·(e − removed) − k_z·δ_pad`, §3), and an
//! asperity under the drum is heated for the whole time the drum passes over it, not only for
//! L/v_f. Re-calibrated: K_ref = 5.3e-10 Pa⁻¹ (Archard k ≈ 0.05, inside the 0.01–0.1 of §1)
//! and η = 0.22; with them the optimum reads Ra 10.2 ± 4.5 µm at 74 °C, f_n = 1 N 1.0 µm and
//! f_n = 2 N burns at ≈ 120 °C, as the prototype of §6 did.
//!
//! # Fine texture (§5.3)
//! Each removal of Δh moves the cell's sub-grid RMS towards the grit's:
//! `r ← r + (r_g − r)·min(1, Δh/d_g)`, `r_g = 0.06·d_g` (P800 ≈ 22 µm, P1200 ≈ 15 µm).
//!
//! # Heat and burn (§1, §5.3)
//! Per cell row the frictional power `η·μ·v_rel·Σ_i p_ij·Δx` (W per metre of drum width) is
//! spread over the row's contact length L as `q = η·μ·v_rel·Σ(p·Δx)/max(L, 0.4 mm)` on a
//! 0.2 mm thermal grid (contact cells carry q if L ≥ 0.4 mm; a shorter contact spreads q over
//! 0.4 mm centred on it — lateral spreading; either way the power is conserved), linearly
//! interpolated across rows. The surface temperature of every thermal cell is the 1-D
//! semi-infinite response `ΔT = (1/e_w)∫q/√(π(t − τ))dτ`, `e_w = √(kρc)`, as the Prony series
//! of [`thermal`](super::thermal); `T = T_amb + ΔT` with T_amb = 23 °C (my assumption). The part
//! is burnt if the peak temperature exceeds 110 °C (ABS: Tg ≈ 115 °C) over more than 0.2 mm².
//!
//! # Measurement (§4)
//! Three profilometer traces along x at y = −1.5, 0, +1.5 mm (each jittered by N(0, 0.3 mm)),
//! centred on the patch, sampled every 1 µm: the bilinearly interpolated `h + r·ξ` (ξ a
//! unit-RMS Gaussian texture with correlation `exp(−d²/ℓ²)`, ℓ = 3 µm) plus 0.02 µm of white
//! noise, evaluated by [`ProfilometerConfig::ra`] (least-squares line, λs = 8 µm,
//! λc = 2.5 mm Gaussian, Ra over 12.5 mm); Ra is the mean of the three.
//!
//! # Reference trial (§5.1, §5.3)
//! [`run_trial`]: six zigzag passes x = 3 → 21 mm → 3 mm …, each an approach (0.5 s: set point
//! lowered 2 mm and f_n ramped in), 0.3 s dwell, the feed at `v_f = v·V_ref` with
//! a = 0.2 m/s², 0.3 s dwell and a retract (0.3 s), then 2 s above the part; grit P800 for
//! passes 1–3 and P1200 (a new sheet) for 4–6. Axes: the [`ImpedanceAxis`] of §5.1 with
//! m = 4 kg, `F_ff,z = −f_n`, w ~ N(0, 0.05 N), dt = 2 ms.

use super::profilometer::ProfilometerConfig;
use super::robot::{Phase, PhaseKind, RobotConfig};
use super::thermal::{PronyKernel, SurfaceThermal};
use super::{ContactForce, ForceAccumulator, ForceSensor, ForceStats, ImpedanceAxis, NoiseStream, ParamError, ToolState, check};

/// Passes of the reference schedule.
pub const PASSES: usize = 6;

/// Every constant of the sanding model; `Default` is the §5.3 table with K_ref and η
/// re-calibrated (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SandingConfig {
    /// Drum radius R (m).
    pub drum_radius_m: f64,
    /// Drum width w along y (m).
    pub drum_width_m: f64,
    /// Spindle speed of the reference trial (rpm).
    pub spindle_rpm: f64,
    /// Winkler pad stiffness k_w (Pa/m).
    pub pad_stiffness_pa_per_m: f64,
    /// Hunt–Crossley damping c_hc (s/m).
    pub hunt_crossley_s_per_m: f64,
    /// Friction coefficient μ.
    pub friction: f64,
    /// Part curvature κ_part along x, folded into the drum (1/m).
    pub part_curvature_per_m: f64,
    /// Preston coefficient K_ref at the reference grit, new sheet (1/Pa).
    pub preston_ref_per_pa: f64,
    /// Reference grit size for K_ref (µm).
    pub preston_ref_grit_um: f64,
    /// σ of the per-sheet lognormal factor on K_p.
    pub preston_sigma_ln: f64,
    /// Threshold pressure p_th (Pa).
    pub threshold_pressure_pa: f64,
    /// Sheet-wear energy E0 (J).
    pub wear_energy_j: f64,
    /// Fine-texture RMS per grit size, r_g/d_g.
    pub texture_per_grit: f64,
    /// Fraction η of the friction power that enters the part.
    pub heat_partition: f64,
    /// Part thermal conductivity k (W/(m·K)).
    pub conductivity_w_per_m_k: f64,
    /// Part density ρ (kg/m³).
    pub density_kg_per_m3: f64,
    /// Part specific heat c (J/(kg·K)).
    pub specific_heat_j_per_kg_k: f64,
    /// Lateral length l setting the longest thermal mode, τ_max = (π²/4)·l²/α (m).
    pub lateral_length_m: f64,
    /// Shortest length a contact's heat is spread over (m).
    pub min_heat_length_m: f64,
    /// Thermal grid cell (m).
    pub thermal_cell_m: f64,
    /// Ambient (initial part) temperature (°C).
    pub ambient_c: f64,
    /// Burn temperature (°C).
    pub burn_temp_c: f64,
    /// Area above the burn temperature that makes the part burnt (m²).
    pub burn_area_m2: f64,
    /// Patch length along x (m).
    pub patch_length_m: f64,
    /// Patch width along y (m).
    pub patch_width_m: f64,
    /// Height cells along x.
    pub cells_x: usize,
    /// Height cells along y.
    pub cells_y: usize,
    /// Mean stair-step period (m).
    pub step_period_m: f64,
    /// Relative σ of the stair-step period (per part).
    pub step_period_jitter: f64,
    /// σ of each riser's position about its nominal place, as a fraction of the period.
    pub step_jitter: f64,
    /// Width of a rounded riser as a fraction of the period.
    pub step_rounding: f64,
    /// Initial Ra the stair-step is scaled to (m).
    pub initial_ra_m: f64,
    /// Initial fine-texture RMS r₀ (m).
    pub initial_texture_m: f64,
    /// σ of the registration offset e0 (m).
    pub reg_offset_sigma_m: f64,
    /// σ of the registration tilt θx about y (degrees).
    pub reg_tilt_x_sigma_deg: f64,
    /// σ of the registration curvature κe (1/m).
    pub reg_curvature_sigma_per_m: f64,
    /// σ of the registration tilt θy about x (degrees).
    pub reg_tilt_y_sigma_deg: f64,
    /// The profilometer.
    pub profilometer: ProfilometerConfig,
    /// Nominal y of the three traces (m).
    pub trace_offsets_m: [f64; 3],
    /// σ of the jitter of each trace's y (m).
    pub trace_jitter_m: f64,
    /// Correlation length ℓ of the fine texture, `exp(−d²/ℓ²)` (m).
    pub texture_correlation_m: f64,
    /// White measurement noise (m).
    pub measurement_noise_m: f64,
    /// Robot layer of the reference trial.
    pub robot: RobotConfig,
    /// Feed start x of the first pass (m).
    pub pass_start_x_m: f64,
    /// Feed end x of the first pass (m).
    pub pass_end_x_m: f64,
    /// Dwell at each end of a pass (s).
    pub dwell_s: f64,
    /// Feed acceleration (m/s²).
    pub feed_accel_mps2: f64,
    /// Time above the part between passes (s).
    pub pause_s: f64,
    /// Approach duration (s).
    pub approach_s: f64,
    /// Retract duration (s).
    pub retract_s: f64,
    /// Set-point height above the surface before the approach (m).
    pub clearance_m: f64,
    /// Grit size of each pass (µm); a change means a new sheet.
    pub grit_by_pass_um: [f64; PASSES],
}

impl Default for SandingConfig {
    fn default() -> Self {
        SandingConfig {
            drum_radius_m: 6.35e-3,
            drum_width_m: 12e-3,
            spindle_rpm: 6000.0,
            pad_stiffness_pa_per_m: 2e9,
            hunt_crossley_s_per_m: 0.6,
            friction: 0.5,
            part_curvature_per_m: 10.0,
            preston_ref_per_pa: 5.3e-10,
            preston_ref_grit_um: 22.0,
            preston_sigma_ln: 0.10,
            threshold_pressure_pa: 3e3,
            wear_energy_j: 60.0,
            texture_per_grit: 0.06,
            heat_partition: 0.22,
            conductivity_w_per_m_k: 0.2,
            density_kg_per_m3: 1040.0,
            specific_heat_j_per_kg_k: 1300.0,
            lateral_length_m: 0.6e-3,
            min_heat_length_m: 0.4e-3,
            thermal_cell_m: 0.2e-3,
            ambient_c: 23.0,
            burn_temp_c: 110.0,
            burn_area_m2: 0.2e-6,
            patch_length_m: 24e-3,
            patch_width_m: 12e-3,
            cells_x: 600,
            cells_y: 8,
            step_period_m: 0.8e-3,
            step_period_jitter: 0.08,
            step_jitter: 0.10,
            step_rounding: 0.25,
            initial_ra_m: 90e-6,
            initial_texture_m: 4e-6,
            reg_offset_sigma_m: 0.2e-3,
            reg_tilt_x_sigma_deg: 0.3,
            reg_curvature_sigma_per_m: 3.0,
            reg_tilt_y_sigma_deg: 0.1,
            profilometer: ProfilometerConfig::default(),
            trace_offsets_m: [-1.5e-3, 0.0, 1.5e-3],
            trace_jitter_m: 0.3e-3,
            texture_correlation_m: 3e-6,
            measurement_noise_m: 0.02e-6,
            robot: RobotConfig { mass_kg: 4.0, dt_s: 2e-3, force_noise_n: 0.05, v_ref_mps: 0.25 },
            pass_start_x_m: 3e-3,
            pass_end_x_m: 21e-3,
            dwell_s: 0.3,
            feed_accel_mps2: 0.2,
            pause_s: 2.0,
            approach_s: 0.5,
            retract_s: 0.3,
            clearance_m: 2e-3,
            grit_by_pass_um: [22.0, 22.0, 22.0, 15.0, 15.0, 15.0],
        }
    }
}

impl SandingConfig {
    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("cfg.drum_radius_m", self.drum_radius_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.drum_width_m", self.drum_width_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.spindle_rpm", self.spindle_rpm, -40_000.0, false, 40_000.0, "[-40000, 40000]")?;
        check("cfg.pad_stiffness_pa_per_m", self.pad_stiffness_pa_per_m, 0.0, true, 1e13, "(0, 1e13]")?;
        check("cfg.hunt_crossley_s_per_m", self.hunt_crossley_s_per_m, 0.0, false, 100.0, "[0, 100]")?;
        check("cfg.friction", self.friction, 0.0, false, 2.0, "[0, 2]")?;
        check("cfg.part_curvature_per_m", self.part_curvature_per_m, 0.0, false, 1e3, "[0, 1000]")?;
        check("cfg.preston_ref_per_pa", self.preston_ref_per_pa, 0.0, false, 1e-6, "[0, 1e-6]")?;
        check("cfg.preston_ref_grit_um", self.preston_ref_grit_um, 0.0, true, 1e4, "(0, 1e4]")?;
        check("cfg.preston_sigma_ln", self.preston_sigma_ln, 0.0, false, 2.0, "[0, 2]")?;
        check("cfg.threshold_pressure_pa", self.threshold_pressure_pa, 0.0, false, 1e8, "[0, 1e8]")?;
        check("cfg.wear_energy_j", self.wear_energy_j, 0.0, true, 1e9, "(0, 1e9]")?;
        check("cfg.texture_per_grit", self.texture_per_grit, 0.0, false, 10.0, "[0, 10]")?;
        check("cfg.heat_partition", self.heat_partition, 0.0, false, 1.0, "[0, 1]")?;
        check("cfg.conductivity_w_per_m_k", self.conductivity_w_per_m_k, 0.0, true, 1e4, "(0, 1e4]")?;
        check("cfg.density_kg_per_m3", self.density_kg_per_m3, 0.0, true, 1e5, "(0, 1e5]")?;
        check("cfg.specific_heat_j_per_kg_k", self.specific_heat_j_per_kg_k, 0.0, true, 1e5, "(0, 1e5]")?;
        check("cfg.lateral_length_m", self.lateral_length_m, 0.0, true, 1.0, "(0, 1]")?;
        check("cfg.min_heat_length_m", self.min_heat_length_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.ambient_c", self.ambient_c, -100.0, false, 500.0, "[-100, 500]")?;
        check("cfg.burn_temp_c", self.burn_temp_c, self.ambient_c, true, 2000.0, "(ambient_c, 2000]")?;
        check("cfg.burn_area_m2", self.burn_area_m2, 0.0, false, 1.0, "[0, 1]")?;
        check("cfg.patch_length_m", self.patch_length_m, 0.0, true, 1.0, "(0, 1]")?;
        check("cfg.patch_width_m", self.patch_width_m, 0.0, true, 1.0, "(0, 1]")?;
        check("cfg.thermal_cell_m", self.thermal_cell_m, 0.0, true, self.patch_width_m.min(self.patch_length_m), "(0, patch]")?;
        check("cfg.cells_x", self.cells_x as f64, 16.0, false, 1e5, "[16, 100000]")?;
        check("cfg.cells_y", self.cells_y as f64, 1.0, false, 1e3, "[1, 1000]")?;
        check("cfg.step_period_m", self.step_period_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.step_period_jitter", self.step_period_jitter, 0.0, false, 0.3, "[0, 0.3]")?;
        check("cfg.step_jitter", self.step_jitter, 0.0, false, 0.5, "[0, 0.5]")?;
        check("cfg.step_rounding", self.step_rounding, 0.0, true, 1.0, "(0, 1]")?;
        check("cfg.initial_ra_m", self.initial_ra_m, 0.0, true, 1e-3, "(0, 1e-3]")?;
        check("cfg.initial_texture_m", self.initial_texture_m, 0.0, false, 1e-3, "[0, 1e-3]")?;
        check("cfg.reg_offset_sigma_m", self.reg_offset_sigma_m, 0.0, false, 0.01, "[0, 0.01]")?;
        check("cfg.reg_tilt_x_sigma_deg", self.reg_tilt_x_sigma_deg, 0.0, false, 10.0, "[0, 10]")?;
        check("cfg.reg_curvature_sigma_per_m", self.reg_curvature_sigma_per_m, 0.0, false, 1e3, "[0, 1000]")?;
        check("cfg.reg_tilt_y_sigma_deg", self.reg_tilt_y_sigma_deg, 0.0, false, 10.0, "[0, 10]")?;
        let pc = &self.profilometer;
        check("cfg.profilometer.cutoff_m", pc.cutoff_m, 0.0, true, 0.1, "(0, 0.1]")?;
        check("cfg.profilometer.lambda_s_m", pc.lambda_s_m, 0.0, false, pc.cutoff_m / 10.0, "[0, cutoff_m/10]")?;
        check("cfg.profilometer.truncation", pc.truncation, 0.1, false, 2.0, "[0.1, 2]")?;
        check("cfg.profilometer.sample_m", pc.sample_m, 1e-8, false, pc.cutoff_m / 100.0, "[1e-8, cutoff_m/100]")?;
        check("cfg.profilometer.eval_length_m", pc.eval_length_m, pc.cutoff_m, false, 1.0, "[cutoff_m, 1]")?;
        check("cfg.profilometer traverse_m()", pc.traverse_m(), 0.0, true, self.patch_length_m, "(0, patch_length_m]")?;
        check("cfg.profilometer samples()", pc.samples() as f64, 16.0, false, 1e7, "[16, 1e7]")?;
        for y in self.trace_offsets_m {
            check("cfg.trace_offsets_m", y, -self.patch_width_m / 2.0, false, self.patch_width_m / 2.0, "[-width/2, width/2]")?;
        }
        check("cfg.trace_jitter_m", self.trace_jitter_m, 0.0, false, self.patch_width_m, "[0, patch_width_m]")?;
        check("cfg.texture_correlation_m", self.texture_correlation_m, 0.0, true, 1e-3, "(0, 1e-3]")?;
        check("cfg.measurement_noise_m", self.measurement_noise_m, 0.0, false, 1e-3, "[0, 1e-3]")?;
        self.robot.validate()?;
        for (f, v) in [("cfg.pass_start_x_m", self.pass_start_x_m), ("cfg.pass_end_x_m", self.pass_end_x_m)] {
            check(f, v, 0.0, false, self.patch_length_m, "[0, patch_length_m]")?;
        }
        check("cfg.dwell_s", self.dwell_s, 0.0, false, 60.0, "[0, 60]")?;
        check("cfg.feed_accel_mps2", self.feed_accel_mps2, 0.0, true, 100.0, "(0, 100]")?;
        check("cfg.pause_s", self.pause_s, 0.0, false, 600.0, "[0, 600]")?;
        check("cfg.approach_s", self.approach_s, 0.0, true, 60.0, "(0, 60]")?;
        check("cfg.retract_s", self.retract_s, 0.0, true, 60.0, "(0, 60]")?;
        check("cfg.clearance_m", self.clearance_m, 0.0, true, 0.1, "(0, 0.1]")?;
        for g in self.grit_by_pass_um {
            check("cfg.grit_by_pass_um", g, 0.0, true, 1e4, "(0, 1e4]")?;
        }
        Ok(())
    }

    /// Thermal effusivity `e_w = √(kρc)` (W·s^½/(m²·K)).
    pub fn effusivity(&self) -> f64 {
        (self.conductivity_w_per_m_k * self.density_kg_per_m3 * self.specific_heat_j_per_kg_k).sqrt()
    }

    /// Thermal diffusivity `α = k/(ρc)` (m²/s).
    pub fn diffusivity(&self) -> f64 {
        self.conductivity_w_per_m_k / (self.density_kg_per_m3 * self.specific_heat_j_per_kg_k)
    }

    /// Drum surface speed `2πnR/60` at `rpm` (m/s).
    pub fn surface_speed_mps(&self, rpm: f64) -> f64 {
        rpm * core::f64::consts::TAU / 60.0 * self.drum_radius_m
    }
}

/// The true pose error of the part relative to the nominal one the robot program uses (§5.2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Registration {
    /// Offset e0 along z (m).
    pub offset_m: f64,
    /// Tilt θx: slope of e along x (rad).
    pub tilt_x_rad: f64,
    /// Curvature κe along x (1/m).
    pub curvature_per_m: f64,
    /// Tilt θy: slope of e along y (rad).
    pub tilt_y_rad: f64,
}

impl Registration {
    /// `e` at `(dx, dy)` from the registration centre (m).
    pub fn at(&self, dx_m: f64, dy_m: f64) -> f64 {
        self.offset_m + self.tilt_x_rad * dx_m + 0.5 * self.curvature_per_m * dx_m * dx_m + self.tilt_y_rad * dy_m
    }
}

/// What the cell's sensors report after a sanding trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SandingMeasurement {
    /// Ra, mean of the three traces (m).
    pub ra_m: f64,
    /// Ra of each trace (y = −1.5, 0, +1.5 mm nominal) (m).
    pub ra_traces_m: [f64; 3],
    /// Whether more than the burn area exceeded the burn temperature.
    pub burnt: bool,
    /// Highest surface temperature reached anywhere (°C).
    pub peak_temp_c: f64,
    /// Area that exceeded the burn temperature (m²).
    pub burnt_area_m2: f64,
}

/// The sanding patch: height and texture fields, registration, sheet and heat state.
#[derive(Debug, Clone)]
pub struct SandingPatch {
    cfg: SandingConfig,
    nx: usize,
    ny: usize,
    dx: f64,
    dy: f64,
    /// Heights relative to the nominal surface, row-major `j·nx + i` (m).
    h: Vec<f64>,
    h0: Vec<f64>,
    /// Fine-texture RMS (m).
    r: Vec<f64>,
    /// Registration error at the cells (m).
    e: Vec<f64>,
    registration: Registration,
    /// Largest e in each row (m).
    row_e_max: Vec<f64>,
    /// An upper bound of h (its initial maximum: h only decreases) (m).
    h_top: f64,
    /// Scratch: elastic pressure of the cells in the window (Pa).
    p: Vec<f64>,
    /// Scratch: per row window [lo, hi), drum cover fraction, Σp, Σp·x, contact cells.
    row_lo: Vec<usize>,
    row_hi: Vec<usize>,
    row_cover: Vec<f64>,
    row_sum_p: Vec<f64>,
    row_sum_px: Vec<f64>,
    row_count: Vec<usize>,
    /// Scratch: heat flux per (cell row, thermal column) (W/m²).
    qbuf: Vec<f64>,
    thermal: SurfaceThermal,
    ntx: usize,
    nty: usize,
    dxt: f64,
    dyt: f64,
    /// Per thermal row: the two cell rows it interpolates and the weight of the second.
    trow: Vec<(usize, usize, f64)>,
    time_s: f64,
    grit_um: f64,
    sheet_energy_j: f64,
    sheet_factor: f64,
    preston_rng: NoiseStream,
}

impl SandingPatch {
    /// A fresh patch for trial `seed` (initial surface, registration, first sheet of
    /// `cfg.grit_by_pass_um[0]`). Allocates everything [`step`](Self::step) needs.
    pub fn new(cfg: &SandingConfig, seed: u64) -> Result<SandingPatch, ParamError> {
        cfg.validate()?;
        let (nx, ny) = (cfg.cells_x, cfg.cells_y);
        let dx = cfg.patch_length_m / nx as f64;
        let dy = cfg.patch_width_m / ny as f64;

        let mut rr = NoiseStream::new(seed, "sanding.registration");
        let registration = Registration {
            offset_m: cfg.reg_offset_sigma_m * rr.gauss(),
            tilt_x_rad: (cfg.reg_tilt_x_sigma_deg * rr.gauss()).to_radians(),
            curvature_per_m: cfg.reg_curvature_sigma_per_m * rr.gauss(),
            tilt_y_rad: (cfg.reg_tilt_y_sigma_deg * rr.gauss()).to_radians(),
        };
        let (xc, yc) = (cfg.patch_length_m / 2.0, 0.0);
        let mut e = vec![0.0; nx * ny];
        let mut row_e_max = vec![f64::NEG_INFINITY; ny];
        for j in 0..ny {
            let y = cell_y(j, dy, cfg.patch_width_m);
            for i in 0..nx {
                let v = registration.at((i as f64 + 0.5) * dx - xc, y - yc);
                e[j * nx + i] = v;
                row_e_max[j] = row_e_max[j].max(v);
            }
        }

        let profile = initial_profile(cfg, seed, dx, nx);
        let mut h = vec![0.0; nx * ny];
        for j in 0..ny {
            h[j * nx..(j + 1) * nx].copy_from_slice(&profile);
        }
        let h_top = profile.iter().cloned().fold(f64::NEG_INFINITY, f64::max);

        let ntx = ((cfg.patch_length_m / cfg.thermal_cell_m).round() as usize).max(1);
        let nty = ((cfg.patch_width_m / cfg.thermal_cell_m).round() as usize).max(1);
        let dxt = cfg.patch_length_m / ntx as f64;
        let dyt = cfg.patch_width_m / nty as f64;
        let kernel = PronyKernel::new(cfg.effusivity(), PronyKernel::tau_max_for(cfg.lateral_length_m, cfg.diffusivity()));
        let trow = (0..nty)
            .map(|ty| {
                let y = -cfg.patch_width_m / 2.0 + (ty as f64 + 0.5) * dyt;
                let f = ((y + cfg.patch_width_m / 2.0) / dy - 0.5).clamp(0.0, (ny - 1) as f64);
                let ja = (f.floor() as usize).min(ny - 1);
                let jb = (ja + 1).min(ny - 1);
                (ja, jb, f - ja as f64)
            })
            .collect();

        let mut patch = SandingPatch {
            cfg: *cfg,
            nx,
            ny,
            dx,
            dy,
            h0: h.clone(),
            h,
            r: vec![cfg.initial_texture_m; nx * ny],
            e,
            registration,
            row_e_max,
            h_top,
            p: vec![0.0; nx * ny],
            row_lo: vec![0; ny],
            row_hi: vec![0; ny],
            row_cover: vec![0.0; ny],
            row_sum_p: vec![0.0; ny],
            row_sum_px: vec![0.0; ny],
            row_count: vec![0; ny],
            qbuf: vec![0.0; ny * ntx],
            thermal: SurfaceThermal::new(kernel, ntx * nty),
            ntx,
            nty,
            dxt,
            dyt,
            trow,
            time_s: 0.0,
            grit_um: cfg.grit_by_pass_um[0],
            sheet_energy_j: 0.0,
            sheet_factor: 1.0,
            preston_rng: NoiseStream::new(seed, "sanding.preston"),
        };
        patch.new_sheet(cfg.grit_by_pass_um[0]);
        Ok(patch)
    }

    /// Fits a new abrasive sheet of grit size `grit_um` (µm; P800 ≈ 22, P1200 ≈ 15): resets
    /// the sheet's friction energy and draws its lognormal Preston factor.
    pub fn new_sheet(&mut self, grit_um: f64) {
        self.grit_um = if grit_um > 0.0 { grit_um } else { self.cfg.preston_ref_grit_um };
        self.sheet_energy_j = 0.0;
        self.sheet_factor = self.preston_rng.lognormal(self.cfg.preston_sigma_ln);
    }

    /// The configuration.
    pub fn config(&self) -> &SandingConfig {
        &self.cfg
    }

    /// This trial's registration error.
    pub fn registration(&self) -> Registration {
        self.registration
    }

    /// Simulated time so far (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Friction energy spent on the current sheet (J).
    pub fn sheet_energy_j(&self) -> f64 {
        self.sheet_energy_j
    }

    /// The current Preston coefficient K_p (1/Pa).
    pub fn preston_per_pa(&self) -> f64 {
        let c = &self.cfg;
        c.preston_ref_per_pa * (self.grit_um / c.preston_ref_grit_um) / (1.0 + self.sheet_energy_j / c.wear_energy_j)
            * self.sheet_factor
    }

    /// Mean depth removed so far over `x0_m ≤ x < x1_m`, all rows (m).
    pub fn removed_mean_m(&self, x0_m: f64, x1_m: f64) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for j in 0..self.ny {
            for i in 0..self.nx {
                let x = (i as f64 + 0.5) * self.dx;
                if x >= x0_m && x < x1_m {
                    let k = j * self.nx + i;
                    sum += self.h0[k] - self.h[k];
                    n += 1;
                }
            }
        }
        if n > 0 { sum / n as f64 } else { 0.0 }
    }

    /// Height of the surface at `(x, y)`, bilinear between cell centres, without the
    /// registration error (m).
    pub fn height_at(&self, x_m: f64, y_m: f64) -> f64 {
        bilinear(&self.h, self.nx, self.ny, self.dx, self.dy, self.cfg.patch_width_m, x_m, y_m)
    }

    /// Advances the contact by `dt_s` with the tool at `tool` and the spindle at
    /// `spindle_rpm` (positive: the drum surface moves along +x at the contact); removes
    /// material, heats the surface and returns the force of the part on the tool.
    /// Real-time safe: no allocation; cost ∝ the cells under the drum.
    pub fn step(&mut self, dt_s: f64, tool: &ToolState, spindle_rpm: f64) -> ContactForce {
        let t0 = self.time_s;
        if !(dt_s > 0.0) || !dt_s.is_finite() {
            return ContactForce::default();
        }
        self.time_s = t0 + dt_s;
        let [xt, yt, zt] = tool.pos_m;
        let [vx, vy, vz] = tool.vel_mps;
        if !(xt.is_finite() && yt.is_finite() && zt.is_finite() && vx.is_finite() && vy.is_finite() && vz.is_finite()) {
            return ContactForce::default();
        }
        let c = self.cfg;
        let (nx, ny, dx, dy) = (self.nx, self.ny, self.dx, self.dy);
        let inv_2r = 0.5 * (1.0 / c.drum_radius_m + c.part_curvature_per_m);
        let half_w = 0.5 * c.patch_width_m;

        // 1. Elastic pressures in each row's window.
        let mut f_el = 0.0;
        let mut any = false;
        for j in 0..ny {
            self.row_lo[j] = 0;
            self.row_hi[j] = 0;
            self.row_count[j] = 0;
            self.row_sum_p[j] = 0.0;
            self.row_sum_px[j] = 0.0;
            let yj = -half_w + (j as f64 + 0.5) * dy;
            let lo_y = (yj - 0.5 * dy).max(yt - 0.5 * c.drum_width_m);
            let hi_y = (yj + 0.5 * dy).min(yt + 0.5 * c.drum_width_m);
            let cover = ((hi_y - lo_y) / dy).clamp(0.0, 1.0);
            self.row_cover[j] = cover;
            let pen_max = self.h_top + self.row_e_max[j] - zt;
            if cover <= 0.0 || pen_max <= 0.0 {
                continue;
            }
            let a = (pen_max / inv_2r).sqrt();
            let lo = ((xt - a) / dx - 0.5).floor().max(0.0) as usize;
            let hi = (((xt + a) / dx + 0.5).ceil().max(0.0) as usize).min(nx);
            if lo >= hi {
                continue;
            }
            let (a0, a1) = (j * nx + lo, j * nx + hi);
            let (hs, es, ps) = (&self.h[a0..a1], &self.e[a0..a1], &mut self.p[a0..a1]);
            let mut sum = 0.0;
            let (mut first, mut last) = (hi, lo);
            let x0 = (lo as f64 + 0.5) * dx - xt;
            for (n, ((pk, hk), ek)) in ps.iter_mut().zip(hs).zip(es).enumerate() {
                let xr = x0 + n as f64 * dx;
                let d = hk + ek - zt - xr * xr * inv_2r;
                let p = if d > 0.0 { c.pad_stiffness_pa_per_m * d } else { 0.0 };
                *pk = p;
                if p > 0.0 {
                    sum += p;
                    first = first.min(lo + n);
                    last = lo + n;
                }
            }
            if sum > 0.0 {
                // The later loops only visit the cells between the first and last contact.
                self.row_lo[j] = first;
                self.row_hi[j] = last + 1;
                any = true;
                f_el += sum * dx * dy * cover;
            }
        }
        let hc = (1.0 - 1.5 * c.hunt_crossley_s_per_m * vz).max(0.0);
        let force = hc * f_el;
        if !any || force <= 0.0 {
            return ContactForce::default();
        }

        // 2. Removal, texture and the per-row heat sums.
        let u = self.cfg.surface_speed_mps(spindle_rpm);
        let (sx, sy) = (u + vx, vy);
        let v_rel = sx.hypot(sy);
        let kp = self.preston_per_pa();
        let d_g = self.grit_um * 1e-6;
        let r_g = c.texture_per_grit * d_g;
        for j in 0..ny {
            let (lo, hi, cover) = (self.row_lo[j], self.row_hi[j], self.row_cover[j]);
            let base = j * nx;
            let (mut sum_p, mut sum_px, mut count) = (0.0, 0.0, 0usize);
            for i in lo..hi {
                let k = base + i;
                let p = hc * self.p[k];
                if p <= 0.0 {
                    continue;
                }
                sum_p += p;
                sum_px += p * (i as f64 + 0.5) * dx;
                count += 1;
                let dh = kp * (p - c.threshold_pressure_pa).max(0.0) * v_rel * dt_s * cover;
                if dh > 0.0 {
                    self.h[k] -= dh;
                    self.r[k] += (r_g - self.r[k]) * (dh / d_g).min(1.0);
                }
            }
            self.row_sum_p[j] = sum_p;
            self.row_sum_px[j] = sum_px;
            self.row_count[j] = count;
        }
        self.sheet_energy_j += c.friction * force * v_rel * dt_s;

        // 3. Heat: power per row → flux per thermal column → thermal cells.
        let (ntx, dxt) = (self.ntx, self.dxt);
        let lmin = c.min_heat_length_m;
        let (mut c_lo, mut c_hi) = (ntx, 0usize);
        for j in 0..ny {
            if self.row_count[j] == 0 {
                continue;
            }
            let power = c.heat_partition * c.friction * v_rel * self.row_sum_p[j] * dx * self.row_cover[j];
            let len = self.row_count[j] as f64 * dx;
            let qrow = &mut self.qbuf[j * ntx..(j + 1) * ntx];
            if len >= lmin {
                let q_cell = power / len * (dx / dxt);
                for i in self.row_lo[j]..self.row_hi[j] {
                    if self.p[j * nx + i] > 0.0 {
                        let col = (((i as f64 + 0.5) * dx / dxt) as usize).min(ntx - 1);
                        qrow[col] += q_cell;
                        c_lo = c_lo.min(col);
                        c_hi = c_hi.max(col + 1);
                    }
                }
            } else {
                let q = power / lmin;
                let xm = self.row_sum_px[j] / self.row_sum_p[j];
                let (a, b) = (xm - 0.5 * lmin, xm + 0.5 * lmin);
                let c0 = ((a / dxt).floor().max(0.0) as usize).min(ntx - 1);
                let c1 = ((b / dxt).floor().max(0.0) as usize).min(ntx - 1);
                for col in c0..=c1 {
                    let ov = b.min((col + 1) as f64 * dxt) - a.max(col as f64 * dxt);
                    if ov > 0.0 {
                        qrow[col] += q * ov / dxt;
                        c_lo = c_lo.min(col);
                        c_hi = c_hi.max(col + 1);
                    }
                }
            }
        }
        if c_lo < c_hi {
            self.thermal.prepare(dt_s);
            for ty in 0..self.nty {
                let (ja, jb, w) = self.trow[ty];
                for col in c_lo..c_hi {
                    let q = (1.0 - w) * self.qbuf[ja * ntx + col] + w * self.qbuf[jb * ntx + col];
                    if q > 0.0 {
                        self.thermal.heat(ty * ntx + col, t0, q);
                    }
                }
            }
            for j in 0..ny {
                self.qbuf[j * ntx + c_lo..j * ntx + c_hi].iter_mut().for_each(|v| *v = 0.0);
            }
        }

        let (tx, ty) = if v_rel > 0.0 { (sx / v_rel, sy / v_rel) } else { (0.0, 0.0) };
        let ft = c.friction * force;
        ContactForce { normal_n: force, tangential_n: [-ft * tx, -ft * ty] }
    }

    /// Highest surface temperature so far (°C).
    pub fn peak_temp_c(&self) -> f64 {
        self.cfg.ambient_c + self.thermal.peak_rise().iter().cloned().fold(0.0, f64::max)
    }

    /// Peak surface temperature of every thermal cell so far (°C), row-major
    /// `ty·nx + tx`, with the grid's `(nx, ny, cell_x_m, cell_y_m)`.
    pub fn peak_temp_field_c(&self) -> (Vec<f64>, [usize; 2], [f64; 2]) {
        let t: Vec<f64> = self.thermal.peak_rise().iter().map(|r| self.cfg.ambient_c + r).collect();
        (t, [self.ntx, self.nty], [self.dxt, self.dyt])
    }

    /// Reads the patch like the cell's sensors after a trial: the profilometer's three traces
    /// (texture, jitter and noise drawn from `seed`) and the burn marks. May allocate.
    pub fn measure(&self, seed: u64) -> SandingMeasurement {
        let c = &self.cfg;
        let pc = c.profilometer;
        let mut rng = NoiseStream::new(seed, "sanding.trace");
        let n = pc.samples();
        let ds = pc.sample_m;
        let x_start = 0.5 * c.patch_length_m - 0.5 * pc.traverse_m();
        let kern = texture_kernel(c.texture_correlation_m, ds);
        let hk = kern.len() / 2;
        let mut white = vec![0.0; n + 2 * hk];
        let mut z = vec![0.0; n];
        let mut ra_traces_m = [0.0; 3];
        let half_w = 0.5 * c.patch_width_m;
        for (t, ra_t) in ra_traces_m.iter_mut().enumerate() {
            let y = (c.trace_offsets_m[t] + c.trace_jitter_m * rng.gauss()).clamp(-half_w, half_w);
            white.iter_mut().for_each(|w| *w = rng.gauss());
            for (i, zi) in z.iter_mut().enumerate() {
                let x = x_start + i as f64 * ds;
                let xi: f64 = kern.iter().zip(&white[i..i + 2 * hk + 1]).map(|(a, b)| a * b).sum();
                let hr = bilinear(&self.h, self.nx, self.ny, self.dx, self.dy, c.patch_width_m, x, y);
                let rr = bilinear(&self.r, self.nx, self.ny, self.dx, self.dy, c.patch_width_m, x, y);
                *zi = hr + rr * xi + c.measurement_noise_m * rng.gauss();
            }
            *ra_t = pc.ra(&z);
        }
        let peaks = self.thermal.peak_rise();
        let hot = peaks.iter().filter(|&&r| c.ambient_c + r > c.burn_temp_c).count();
        let burnt_area_m2 = hot as f64 * self.dxt * self.dyt;
        SandingMeasurement {
            ra_m: ra_traces_m.iter().sum::<f64>() / 3.0,
            ra_traces_m,
            burnt: burnt_area_m2 > c.burn_area_m2,
            peak_temp_c: self.peak_temp_c(),
            burnt_area_m2,
        }
    }
}

/// Centre y of cell row `j`.
fn cell_y(j: usize, dy: f64, width: f64) -> f64 {
    -0.5 * width + (j as f64 + 0.5) * dy
}

/// Bilinear interpolation of a cell-centred field (clamped at the edges).
#[allow(clippy::too_many_arguments)] // a numeric kernel: the grid's shape and the query point
fn bilinear(f: &[f64], nx: usize, ny: usize, dx: f64, dy: f64, width: f64, x: f64, y: f64) -> f64 {
    let fx = (x / dx - 0.5).clamp(0.0, (nx - 1) as f64);
    let i0 = (fx.floor() as usize).min(nx.saturating_sub(2));
    let ux = fx - i0 as f64;
    let i1 = (i0 + 1).min(nx - 1);
    let fy = ((y + 0.5 * width) / dy - 0.5).clamp(0.0, (ny - 1) as f64);
    let j0 = (fy.floor() as usize).min(ny.saturating_sub(2));
    let uy = fy - j0 as f64;
    let j1 = (j0 + 1).min(ny - 1);
    let row = |j: usize| f[j * nx + i0] * (1.0 - ux) + f[j * nx + i1] * ux;
    row(j0) * (1.0 - uy) + row(j1) * uy
}

/// Kernel turning unit white noise at spacing `ds` into a unit-RMS Gaussian process with
/// correlation `exp(−d²/ℓ²)` (a Gaussian of σ = ℓ/2, normalised to Σg² = 1).
fn texture_kernel(corr_m: f64, ds: f64) -> Vec<f64> {
    let sigma = 0.5 * corr_m / ds;
    let half = (4.0 * sigma).ceil().max(1.0) as usize;
    let mut g: Vec<f64> = (0..=2 * half)
        .map(|i| {
            let u = (i as f64 - half as f64) / sigma;
            (-0.5 * u * u).exp()
        })
        .collect();
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    g.iter_mut().for_each(|v| *v /= norm);
    g
}

/// The initial rounded stair-step along x (one value per cell column), levelled and scaled
/// through the profilometer to `initial_ra_m`.
fn initial_profile(cfg: &SandingConfig, seed: u64, dx: f64, nx: usize) -> Vec<f64> {
    let mut rng = NoiseStream::new(seed, "sanding.surface");
    // The period varies per part (local slope); each riser is jittered about its nominal
    // place, without accumulating: layers sit at fixed heights, so the steps never wander.
    let p = cfg.step_period_m * (1.0 + cfg.step_period_jitter * rng.gauss()).clamp(0.5, 1.5);
    let phase = p * rng.uniform();
    let n_steps = ((cfg.patch_length_m + 4.0 * p) / p).ceil() as usize;
    let risers: Vec<(f64, f64)> = (0..n_steps)
        .map(|k| {
            let jitter = (cfg.step_jitter * rng.gauss()).clamp(-0.4, 0.4);
            (phase + (k as f64 - 2.0) * p + jitter * p, 1.0)
        })
        .collect();
    let wr = cfg.step_rounding * p;
    let mut z: Vec<f64> = (0..nx)
        .map(|i| {
            let xc = (i as f64 + 0.5) * dx;
            risers.iter().map(|&(xk, hk)| hk * super::smooth_ramp((xc - xk) / wr + 0.5)).sum()
        })
        .collect();
    super::profilometer::remove_ls_line(&mut z);
    // Scale through the profilometer (centre trace, no texture).
    let pc = cfg.profilometer;
    let x_start = 0.5 * cfg.patch_length_m - 0.5 * pc.traverse_m();
    let trace: Vec<f64> =
        (0..pc.samples()).map(|i| bilinear(&z, nx, 1, dx, 1.0, 1.0, x_start + i as f64 * pc.sample_m, 0.0)).collect();
    let ra = pc.ra(&trace);
    let scale = if ra > 0.0 { cfg.initial_ra_m / ra } else { 0.0 };
    z.iter_mut().for_each(|v| *v *= scale);
    z
}

/// Process parameters of a sanding trial (what the learner varies).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SandingParams {
    /// Speed relative to the robot's maximum, v ∈ [0.002, 1]; feed `v_f = v·V_ref`.
    pub v_rel: f64,
    /// Normal-force set point f_n ∈ (0, 20] N.
    pub normal_force_n: f64,
    /// Stiffness along the tool normal k_z ∈ (0, 5000] N/m (iiwa range).
    pub k_z_n_per_m: f64,
    /// Stiffness along x and y k_xy ∈ (0, 5000] N/m.
    pub k_xy_n_per_m: f64,
    /// Damping ratio ζ ∈ [0.1, 1] (all axes).
    pub damping_ratio: f64,
}

impl Default for SandingParams {
    /// The dissertation's optimum (§0): v = 0.01, f_n = 0.5 N, k_xy = 800, k_z = 400 N/m, ζ = 0.7.
    fn default() -> Self {
        SandingParams { v_rel: 0.01, normal_force_n: 0.5, k_z_n_per_m: 400.0, k_xy_n_per_m: 800.0, damping_ratio: 0.7 }
    }
}

impl SandingParams {
    /// Checks the documented ranges (NaN fails).
    pub fn validate(&self) -> Result<(), ParamError> {
        check("v_rel", self.v_rel, 0.002, false, 1.0, "[0.002, 1]")?;
        check("normal_force_n", self.normal_force_n, 0.0, true, 20.0, "(0, 20]")?;
        check("k_z_n_per_m", self.k_z_n_per_m, 0.0, true, 5000.0, "(0, 5000]")?;
        check("k_xy_n_per_m", self.k_xy_n_per_m, 0.0, true, 5000.0, "(0, 5000]")?;
        check("damping_ratio", self.damping_ratio, 0.1, false, 1.0, "[0.1, 1]")
    }
}

/// The result of a reference sanding trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SandingOutcome {
    /// The sensors' reading after the last pass.
    pub measurement: SandingMeasurement,
    /// Normal-force statistics over the feeds.
    pub force: ForceStats,
    /// Mean depth removed over the profilometer's traverse (m).
    pub removed_mean_m: f64,
    /// Simulated duration of the trial (s).
    pub sim_duration_s: f64,
}

/// Runs the §5.3 reference schedule (six zigzag passes) with `params` on a fresh patch of
/// trial `seed` and measures it.
pub fn run_trial(cfg: &SandingConfig, params: &SandingParams, seed: u64) -> Result<SandingOutcome, ParamError> {
    run(cfg, params, seed, None).map(|(o, _)| o)
}

/// [`run_trial`], also returning the patch after the trial (for inspection: heights, heat).
pub fn run_trial_with_patch(
    cfg: &SandingConfig,
    params: &SandingParams,
    seed: u64,
) -> Result<(SandingOutcome, SandingPatch), ParamError> {
    run(cfg, params, seed, None)
}

/// [`run_trial`], also measuring Ra before the first and after every pass
/// (`[initial, pass 1, …, pass 6]`, m).
pub fn run_trial_by_pass(
    cfg: &SandingConfig,
    params: &SandingParams,
    seed: u64,
) -> Result<(SandingOutcome, [f64; PASSES + 1]), ParamError> {
    let mut ra = [0.0; PASSES + 1];
    let (out, _) = run(cfg, params, seed, Some(&mut ra))?;
    Ok((out, ra))
}

fn run(
    cfg: &SandingConfig,
    params: &SandingParams,
    seed: u64,
    mut by_pass: Option<&mut [f64; PASSES + 1]>,
) -> Result<(SandingOutcome, SandingPatch), ParamError> {
    params.validate()?;
    let mut patch = SandingPatch::new(cfg, seed)?;
    let rc = cfg.robot;
    let dt = rc.dt_s;
    let (m, zeta) = (rc.mass_kg, params.damping_ratio);
    let (xs, xe) = (cfg.pass_start_x_m, cfg.pass_end_x_m);
    let mut axes = [
        ImpedanceAxis::new(m, params.k_xy_n_per_m, zeta, xs),
        ImpedanceAxis::new(m, params.k_xy_n_per_m, zeta, 0.0),
        ImpedanceAxis::new(m, params.k_z_n_per_m, zeta, cfg.clearance_m),
    ];
    let mut noise = [
        NoiseStream::new(seed, "sanding.noise.x"),
        NoiseStream::new(seed, "sanding.noise.y"),
        NoiseStream::new(seed, "sanding.noise.z"),
    ];
    let mut sensor = ForceSensor::iiwa(seed, "sanding.sensor");
    let v_f = params.v_rel * rc.v_ref_mps;
    let f_n = params.normal_force_n;
    let mut acc = ForceAccumulator::default();
    let mut t = 0.0;
    if let Some(ra) = by_pass.as_deref_mut() {
        ra[0] = patch.measure(seed).ra_m;
    }
    for k in 0..PASSES {
        if k > 0 && cfg.grit_by_pass_um[k] != cfg.grit_by_pass_um[k - 1] {
            patch.new_sheet(cfg.grit_by_pass_um[k]);
        }
        let (a, b) = if k % 2 == 0 { (xs, xe) } else { (xe, xs) };
        let phases = [
            Phase::at(PhaseKind::Approach, [a, 0.0], cfg.approach_s, cfg.clearance_m),
            Phase::at(PhaseKind::Dwell, [a, 0.0], cfg.dwell_s, 0.0),
            Phase::feed([a, 0.0], [b, 0.0], v_f, cfg.feed_accel_mps2),
            Phase::at(PhaseKind::Dwell, [b, 0.0], cfg.dwell_s, 0.0),
            Phase::at(PhaseKind::Retract, [b, 0.0], cfg.retract_s, cfg.clearance_m),
            Phase::at(PhaseKind::Pause, [b, 0.0], if k + 1 < PASSES { cfg.pause_s } else { 0.0 }, cfg.clearance_m),
        ];
        for ph in &phases {
            for s in 0..ph.steps(dt) {
                let r = ph.reference(((s + 1) as f64 * dt).min(ph.duration_s));
                let tool = ToolState {
                    pos_m: [axes[0].pos_m, axes[1].pos_m, axes[2].pos_m],
                    vel_mps: [axes[0].vel_mps, axes[1].vel_mps, axes[2].vel_mps],
                };
                let f = patch.step(dt, &tool, cfg.spindle_rpm);
                let ext = [f.tangential_n[0], f.tangential_n[1], f.normal_n - f_n * r.force_scale];
                for i in 0..3 {
                    let w = rc.force_noise_n * noise[i].gauss();
                    axes[i].step(dt, r.pos[i], r.vel[i], ext[i] + w);
                }
                let sensed = sensor.update(dt, f.normal_n);
                if ph.kind == PhaseKind::Feed {
                    acc.add(f.normal_n, f_n, sensed);
                }
                t += dt;
            }
        }
        if let Some(ra) = by_pass.as_deref_mut() {
            ra[k + 1] = patch.measure(seed).ra_m;
        }
    }
    let pc = cfg.profilometer;
    let x0 = 0.5 * cfg.patch_length_m - 0.5 * pc.traverse_m();
    let out = SandingOutcome {
        measurement: patch.measure(seed),
        force: acc.stats(),
        removed_mean_m: patch.removed_mean_m(x0, x0 + pc.traverse_m()),
        sim_duration_s: t,
    };
    Ok((out, patch))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A patch whose surface and registration are flat (h = 0, e = 0).
    fn flat_patch(cfg: &SandingConfig) -> SandingPatch {
        let mut p = SandingPatch::new(cfg, 1).unwrap();
        p.h.iter_mut().for_each(|v| *v = 0.0);
        p.e.iter_mut().for_each(|v| *v = 0.0);
        p.row_e_max.iter_mut().for_each(|v| *v = 0.0);
        p.h_top = 0.0;
        p
    }

    fn median(v: &mut [f64]) -> f64 {
        test_support::median(v)
    }

    #[test]
    fn preston_removal_under_a_flat_constant_load_matches_the_closed_form() {
        // A large drum (R = 0.1 m), no part curvature, no wear, no lognormal factor: the cells
        // next to the tool line see δ within 1e-7 of the set value.
        let cfg = SandingConfig {
            drum_radius_m: 0.1,
            part_curvature_per_m: 0.0,
            wear_energy_j: 1e9,
            preston_sigma_ln: 0.0,
            ..SandingConfig::default()
        };
        let mut patch = flat_patch(&cfg);
        let v_rel = 4.0;
        let rpm = v_rel * 60.0 / (core::f64::consts::TAU * cfg.drum_radius_m);
        let delta = 20e-6; // pad deflection held constant: p = k_w·δ = 40 kPa
        let p = cfg.pad_stiffness_pa_per_m * delta;
        let xc = 0.5 * cfg.patch_length_m;
        let (dt, n) = (2e-3, 500);
        for _ in 0..n {
            let z = patch.height_at(xc, 0.0) - delta;
            patch.step(dt, &ToolState { pos_m: [xc, 0.0, z], vel_mps: [0.0; 3] }, rpm);
        }
        let kp = cfg.preston_ref_per_pa * cfg.grit_by_pass_um[0] / cfg.preston_ref_grit_um;
        let exact = kp * (p - cfg.threshold_pressure_pa) * v_rel * dt * n as f64;
        let removed = -patch.height_at(xc, 0.0);
        assert!((removed / exact - 1.0).abs() < 1e-3, "removed {removed} vs {exact}");
        // Below the threshold pressure nothing is removed.
        let mut patch = flat_patch(&cfg);
        let z = -0.5 * cfg.threshold_pressure_pa / cfg.pad_stiffness_pa_per_m;
        for _ in 0..100 {
            patch.step(dt, &ToolState { pos_m: [xc, 0.0, z], vel_mps: [0.0; 3] }, rpm);
        }
        assert_eq!(patch.height_at(xc, 0.0), 0.0);
    }

    #[test]
    fn sheet_wear_and_grit_scale_the_preston_coefficient() {
        let cfg = SandingConfig { preston_sigma_ln: 0.0, ..SandingConfig::default() };
        let mut patch = SandingPatch::new(&cfg, 3).unwrap();
        assert!((patch.preston_per_pa() - cfg.preston_ref_per_pa).abs() < 1e-22);
        patch.sheet_energy_j = cfg.wear_energy_j;
        assert!((patch.preston_per_pa() - 0.5 * cfg.preston_ref_per_pa).abs() < 1e-22);
        patch.new_sheet(11.0);
        assert!((patch.preston_per_pa() - 0.5 * cfg.preston_ref_per_pa).abs() < 1e-22);
        assert_eq!(patch.sheet_energy_j(), 0.0);
    }

    #[test]
    fn contact_force_of_the_drum_matches_the_winkler_integral() {
        // Drum on a flat: F = k_w·w·(4/3)·δ0·√(2·R_eff·δ0).
        let cfg = SandingConfig { preston_ref_per_pa: 0.0, ..SandingConfig::default() };
        let mut patch = flat_patch(&cfg);
        let r_eff = 1.0 / (1.0 / cfg.drum_radius_m + cfg.part_curvature_per_m);
        let d0 = 30e-6;
        let f = patch.step(1e-3, &ToolState { pos_m: [12e-3, 0.0, -d0], vel_mps: [0.0; 3] }, 6000.0);
        let exact = cfg.pad_stiffness_pa_per_m * cfg.drum_width_m * 4.0 / 3.0 * d0 * (2.0 * r_eff * d0).sqrt();
        assert!((f.normal_n / exact - 1.0).abs() < 0.01, "{} vs {exact}", f.normal_n);
        // Friction against the drum surface's motion (+x at positive rpm).
        assert!((f.tangential_n[0] + cfg.friction * f.normal_n).abs() < 1e-12);
        assert_eq!(f.tangential_n[1], 0.0);
        // Hunt–Crossley: pressing down at 10 mm/s raises the force by 1.5·c·v.
        let g = patch.step(1e-3, &ToolState { pos_m: [12e-3, 0.0, -d0], vel_mps: [0.0, 0.0, -0.01] }, 6000.0);
        assert!((g.normal_n / f.normal_n - (1.0 + 1.5 * cfg.hunt_crossley_s_per_m * 0.01)).abs() < 1e-9);
    }

    #[test]
    fn contact_heating_matches_the_semi_infinite_flash_temperature() {
        // A stationary drum on a flat, no removal: the flux is q = η·μ·v·F/(w·L) on the
        // contact, and the centre cell follows 2q√(t/π)/e_w (within the Prony accuracy).
        let cfg = SandingConfig { preston_ref_per_pa: 0.0, ..SandingConfig::default() };
        let mut patch = flat_patch(&cfg);
        let d0 = 30e-6;
        let tool = ToolState { pos_m: [12.1e-3, 0.0, -d0], vel_mps: [0.0; 3] };
        let (dt, n) = (1e-3, 100);
        let mut f = ContactForce::default();
        for _ in 0..n {
            f = patch.step(dt, &tool, 6000.0);
        }
        let v = cfg.surface_speed_mps(6000.0);
        let len = patch.row_count[3] as f64 * patch.dx;
        assert!(len > 2.0 * cfg.thermal_cell_m);
        let q = cfg.heat_partition * cfg.friction * v * f.normal_n / (cfg.drum_width_m * len);
        let t = n as f64 * dt;
        let exact = 2.0 * q * (t / core::f64::consts::PI).sqrt() / cfg.effusivity();
        let (temps, [nx, _], [dxt, _]) = patch.peak_temp_field_c();
        let col = (12.1e-3 / dxt) as usize;
        let rise = temps[30 * nx + col] - cfg.ambient_c;
        assert!((rise / exact - 1.0).abs() < 0.1, "rise {rise} vs {exact}");
    }

    #[test]
    fn initial_surface_reads_ra_90_um() {
        let cfg = SandingConfig::default();
        for seed in 0..3 {
            let m = SandingPatch::new(&cfg, seed).unwrap().measure(seed);
            assert!((m.ra_m / cfg.initial_ra_m - 1.0).abs() < 0.03, "seed {seed}: Ra {}", m.ra_m);
            assert!(!m.burnt && m.peak_temp_c == cfg.ambient_c);
        }
    }

    #[test]
    fn fn_sweep_follows_the_prototype_trends() {
        let cfg = SandingConfig::default();
        let mut med = Vec::new();
        let mut burns = Vec::new();
        for f_n in [0.25, 0.5, 1.0, 2.0] {
            let p = SandingParams { normal_force_n: f_n, ..SandingParams::default() };
            let mut ra: Vec<f64> = Vec::new();
            let mut burnt = 0;
            for seed in 0..6 {
                let o = run_trial(&cfg, &p, seed).unwrap();
                ra.push(o.measurement.ra_m);
                burnt += o.measurement.burnt as usize;
            }
            med.push(median(&mut ra));
            burns.push(burnt);
        }
        assert!(med[0] > med[1] && med[1] > med[2], "Ra medians {med:?}");
        assert!((5e-6..=20e-6).contains(&med[1]), "optimum Ra median {}", med[1]);
        assert_eq!(burns[1], 0, "the optimum does not burn");
        assert!(burns[3] >= 5, "2 N burns: {burns:?}");
    }

    #[test]
    fn faster_feed_removes_less() {
        let cfg = SandingConfig::default();
        let mut removed = Vec::new();
        for v in [0.01, 0.02, 0.04] {
            let p = SandingParams { v_rel: v, ..SandingParams::default() };
            let r: f64 = (0..3).map(|seed| run_trial(&cfg, &p, seed).unwrap().removed_mean_m).sum();
            removed.push(r);
        }
        assert!(removed[0] > removed[1] && removed[1] > removed[2], "removed {removed:?}");
    }

    #[test]
    fn same_seed_is_bit_identical_and_seeds_differ() {
        let cfg = SandingConfig::default();
        let p = SandingParams { v_rel: 0.04, ..SandingParams::default() };
        let a = run_trial(&cfg, &p, 5).unwrap();
        let b = run_trial(&cfg, &p, 5).unwrap();
        let bits = |o: &SandingOutcome| {
            [
                o.measurement.ra_m,
                o.measurement.ra_traces_m[0],
                o.measurement.peak_temp_c,
                o.force.mean_n,
                o.force.max_n,
                o.force.sensed_mean_n,
                o.removed_mean_m,
            ]
            .map(f64::to_bits)
        };
        assert_eq!(bits(&a), bits(&b));
        let c = run_trial(&cfg, &p, 6).unwrap();
        assert_ne!(bits(&a)[0], bits(&c)[0]);
        assert_ne!(bits(&a)[3], bits(&c)[3]);
    }

    #[test]
    fn bad_parameters_are_errors_naming_the_field() {
        let cfg = SandingConfig::default();
        let ok = SandingParams::default();
        let cases = [
            ("v_rel", SandingParams { v_rel: f64::NAN, ..ok }),
            ("v_rel", SandingParams { v_rel: -0.1, ..ok }),
            ("normal_force_n", SandingParams { normal_force_n: 0.0, ..ok }),
            ("normal_force_n", SandingParams { normal_force_n: f64::INFINITY, ..ok }),
            ("k_z_n_per_m", SandingParams { k_z_n_per_m: 6000.0, ..ok }),
            ("k_xy_n_per_m", SandingParams { k_xy_n_per_m: -1.0, ..ok }),
            ("damping_ratio", SandingParams { damping_ratio: 0.0, ..ok }),
        ];
        for (field, p) in cases {
            let e = run_trial(&cfg, &p, 0).unwrap_err();
            assert_eq!(e.field, field);
            assert!(e.to_string().contains(field));
        }
        let bad = SandingConfig { drum_radius_m: f64::NAN, ..cfg };
        assert_eq!(SandingPatch::new(&bad, 0).unwrap_err().field, "cfg.drum_radius_m");
        let bad = SandingConfig { cells_x: 0, ..cfg };
        assert_eq!(run_trial(&bad, &ok, 0).unwrap_err().field, "cfg.cells_x");
        // Non-finite tool states are ignored, not propagated.
        let mut patch = SandingPatch::new(&cfg, 0).unwrap();
        let f = patch.step(1e-3, &ToolState { pos_m: [f64::NAN, 0.0, 0.0], vel_mps: [0.0; 3] }, 6000.0);
        assert_eq!(f, ContactForce::default());
    }
}
