//! The job file's schema (`configs/default_job.toml` is the annotated default) and its
//! validation: everything is checked when the file is loaded, with the same checks the
//! executor makes on what the job will send, so that a bad value is refused before the robot
//! moves (the error names the field and the value).

use serde::{Deserialize, Serialize};
use shared::msg::{ProcessParams, params_mode};
use shared::process::ProcessKind;

/// A job file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobConfig {
    /// The cell file, relative to the job file.
    pub cell: String,
    /// The raster.
    pub raster: RasterConfig,
    /// Timing.
    pub timing: TimingConfig,
    /// Fit tolerance.
    pub fit: FitConfig,
    /// Output.
    pub output: OutputConfig,
    /// What the path planner may take (defaults plan the shipped jobs).
    #[serde(default)]
    pub solver: super::JobSolver,
    /// Contact parameters for the raster (defaults: 10 N, k_z = 400 N/m).
    #[serde(default)]
    pub process: ContactConfig,
    /// What the learner learns and how it scores trials (objective weights, thresholds, box,
    /// trial geometry).
    #[serde(default)]
    pub learn: LearnConfig,
}

/// The raster to sand.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RasterConfig {
    /// Extent along the part surface frame's x (m).
    pub width_m: f64,
    /// Extent along y (m).
    pub height_m: f64,
    /// Raster lines.
    pub passes: usize,
    /// Waypoint spacing (m).
    pub step_m: f64,
    /// Tool tip height above the surface (m).
    #[serde(default)]
    pub standoff_m: f64,
}

/// Timing of the job's trajectory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Feed speed along the path at cruise (m/s).
    pub tool_speed_mps: f64,
    /// The time profile.
    #[serde(default)]
    pub profile: shared::spline::ProfileKind,
    /// For "trapezoid": fraction of the time spent accelerating.
    #[serde(default = "blend")]
    pub blend_fraction: f64,
}

fn blend() -> f64 {
    0.1
}

/// How closely the fitted splines must follow the path.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitConfig {
    /// Largest tool position error along the path (m).
    pub max_position_error_m: f64,
    /// Validation density relative to the waypoints.
    #[serde(default = "ten")]
    pub check_density: usize,
}

fn ten() -> usize {
    10
}

/// Where results go.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Output folder (relative to the working directory).
    pub dir: String,
}

/// The job's contact parameters, from the `[process]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Normal force set point (N).
    pub normal_force_n: f64,
    /// Cartesian stiffness x, y, z (N/m).
    pub stiffness_n_per_m: [f64; 3],
    /// Damping ratio for the 2 kg virtual mass of the admittance.
    pub damping_ratio: f64,
    /// Force oscillation amplitude x, y (N).
    pub osc_amp_n: [f64; 2],
    /// Force oscillation frequency x, y (Hz).
    pub osc_freq_hz: [f64; 2],
    /// Spindle speed (rpm).
    pub tool_rpm: f64,
    /// The trial these parameters belong to (set by the learner; 1 for a job).
    #[serde(skip)]
    pub trial_id: Option<u64>,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            normal_force_n: 10.0,
            stiffness_n_per_m: [1500.0, 1500.0, 400.0],
            damping_ratio: 1.5,
            osc_amp_n: [0.0; 2],
            osc_freq_hz: [0.0; 2],
            tool_rpm: 6000.0,
            trial_id: None,
        }
    }
}

/// Virtual mass of the executor's admittance, for the damping of a damping ratio (kg).
const ADMITTANCE_MASS_KG: f64 = 2.0;

impl ContactConfig {
    /// As wire parameters (trial `trial_id`, default 1).
    pub fn params(&self) -> ProcessParams {
        let mut p =
            ProcessParams { mode: params_mode::IMPEDANCE, normal_force_n: self.normal_force_n, ..ProcessParams::default() };
        for i in 0..3 {
            p.stiffness[i] = self.stiffness_n_per_m[i];
            p.damping[i] = 2.0 * self.damping_ratio * (self.stiffness_n_per_m[i] * ADMITTANCE_MASS_KG).sqrt();
        }
        p.osc_amp_n = self.osc_amp_n;
        p.osc_freq_hz = self.osc_freq_hz;
        p.tool_rpm = self.tool_rpm;
        p.header.trial_id = self.trial_id.unwrap_or(1);
        p
    }

    /// Checks every field with the rules the executor applies to the parameters it receives
    /// (`ProcessParams::validate`: finite, stiffness positive, the rest not negative), named
    /// as the job file's fields (`process.normal_force_n = -1: must not be negative`); then
    /// runs the executor's own check on the parameters they make, so that nothing the
    /// executor would refuse passes (a stiffness so large that its damping overflows).
    pub fn check(&self) -> Result<(), String> {
        use core::slice::from_ref as one;
        let rules: [(&str, &[f64], bool); 6] = [
            ("normal_force_n", one(&self.normal_force_n), false),
            ("stiffness_n_per_m", &self.stiffness_n_per_m, true),
            ("damping_ratio", one(&self.damping_ratio), false),
            ("osc_amp_n", &self.osc_amp_n, false),
            ("osc_freq_hz", &self.osc_freq_hz, false),
            ("tool_rpm", one(&self.tool_rpm), false),
        ];
        for (key, values, positive) in rules {
            for (i, &v) in values.iter().enumerate() {
                let field = if values.len() == 1 { format!("process.{key}") } else { format!("process.{key}[{i}]") };
                if !v.is_finite() {
                    return Err(format!("{field} = {v}: must be finite"));
                }
                if positive && v <= 0.0 {
                    return Err(format!("{field} = {v}: must be positive"));
                }
                if v < 0.0 {
                    return Err(format!("{field} = {v}: must not be negative"));
                }
            }
        }
        self.params().validate().map_err(|e| {
            let which = match e {
                shared::msg::ParamsError::NonFinite { field: "damping", .. }
                | shared::msg::ParamsError::OutOfRange { field: "damping", .. } => format!(
                    "process.damping_ratio = {} with stiffness_n_per_m = {:?}",
                    self.damping_ratio, self.stiffness_n_per_m
                ),
                _ => "process".to_string(),
            };
            format!("{which}: the executor would refuse the parameters they make: {e}")
        })
    }
}

/// `[learn]`: what the main job learns, and each process's problem (the objective weights,
/// the quality threshold, the box, the material's limits and the trial's geometry).
/// Defaults: the dissertation's (§7.4.3) and the calibrated process model's
/// (`../shared/PROCESS_MODEL.md`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnConfig {
    /// The process the main job learns.
    pub process: ProcessKind,
    /// Trials of the main job.
    pub budget: usize,
    /// Simulated time per wall time of the executor the main job starts.
    pub speedup: f64,
    /// The parameters found must meet the specification on the next part with probability
    /// at least 1 − alpha (the learner's noisy mode: trials scatter from patch to patch).
    pub alpha: f64,
    /// The sanding problem.
    pub sanding: SandingLearn,
    /// The scrubbing problem.
    pub scrubbing: ScrubbingLearn,
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            process: ProcessKind::Sanding,
            budget: 50,
            speedup: 30.0,
            alpha: crate::learn::Noise::DEFAULT_ALPHA,
            sanding: SandingLearn::default(),
            scrubbing: ScrubbingLearn::default(),
        }
    }
}

/// `[learn.sanding]`: x = (v, f_n, k_z, k_xy).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SandingLearn {
    /// Roughness target: Ra ≤ this after the trial (m).
    pub ra_max_m: f64,
    /// The part's raw roughness (m): a target at or above it is no target.
    pub ra_raw_m: f64,
    /// The material's burn temperature (°C): a trial whose surface reaches it is infeasible.
    pub burn_temp_c: f64,
    /// The feed of v = 1 (m/s): v is the feed relative to this.
    pub v_ref_mps: f64,
    /// w₁ (speed), w₂ (force), w₃ (normal stiffness).
    pub weights: [f64; 3],
    /// Lower bounds of (v, f_n N, k_z N/m, k_xy N/m).
    pub lower: [f64; 4],
    /// Upper bounds.
    pub upper: [f64; 4],
    /// One trial's moves.
    pub trial: SandingTrial,
}

impl Default for SandingLearn {
    fn default() -> Self {
        SandingLearn {
            ra_max_m: 10e-6,
            ra_raw_m: 90e-6,
            burn_temp_c: 110.0,
            v_ref_mps: 0.25,
            weights: [1.0, 1.0, 0.5],
            lower: [0.005, 0.25, 200.0, 200.0],
            upper: [0.05, 3.0, 5000.0, 5000.0],
            trial: SandingTrial::default(),
        }
    }
}

/// `[learn.sanding.trial]`: PROCESS_MODEL.md §5.3's schedule on the arm — `passes` strokes of
/// `stroke_m` along one line, alternately forward and back; between strokes the tool lifts
/// 30 mm and waits `above_s` there (the patch cools).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SandingTrial {
    /// Stroke length over the patch (m).
    pub stroke_m: f64,
    /// Strokes per trial.
    pub passes: usize,
    /// Time above the part between strokes (s).
    pub above_s: f64,
    /// Duration of the first descent onto the line (s).
    pub descent_s: f64,
    /// Spindle speed (rpm).
    pub tool_rpm: f64,
}

impl Default for SandingTrial {
    fn default() -> Self {
        SandingTrial { stroke_m: 0.018, passes: 6, above_s: 2.0, descent_s: 1.5, tool_rpm: 6000.0 }
    }
}

/// `[learn.scrubbing]`: x = (v, f_n, k_x, f_x, A_x).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScrubbingLearn {
    /// Cleaning target: cleaned fraction Y ≥ this.
    pub cleaned_min: f64,
    /// Most of the stain's pixels that may be scratched (fraction).
    pub damaged_max: f64,
    /// The feed of v = 1 (m/s).
    pub v_ref_mps: f64,
    /// w₁ (speed), w₂ (low force).
    pub weights: [f64; 2],
    /// Lower bounds of (v, f_n N, k_x N/m, f_x Hz, A_x N).
    pub lower: [f64; 5],
    /// Upper bounds.
    pub upper: [f64; 5],
    /// One trial's moves.
    pub trial: ScrubbingTrial,
}

impl Default for ScrubbingLearn {
    fn default() -> Self {
        ScrubbingLearn {
            cleaned_min: 0.96,
            damaged_max: 0.1,
            v_ref_mps: 0.25,
            weights: [1.0, 1.0],
            lower: [0.1, 5.0, 500.0, 0.0, 0.0],
            upper: [0.6, 20.0, 5000.0, 5.0, 30.0],
            trial: ScrubbingTrial::default(),
        }
    }
}

/// `[learn.scrubbing.trial]`: one zig-zag of `lines` strokes of `stroke_m` across `across_m`
/// over the stain (the reference trial's four strokes twice), in contact throughout.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScrubbingTrial {
    /// Stroke length (m).
    pub stroke_m: f64,
    /// Extent across the strokes (m).
    pub across_m: f64,
    /// Strokes.
    pub lines: usize,
    /// Normal stiffness of the pad (N/m).
    pub k_z_n_per_m: f64,
}

impl Default for ScrubbingTrial {
    fn default() -> Self {
        ScrubbingTrial { stroke_m: 0.0495, across_m: 0.0225, lines: 8, k_z_n_per_m: 2000.0 }
    }
}

fn positive(field: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{field} = {v}: must be positive")) }
}

impl LearnConfig {
    /// Checks every field (the problems, budget, speed-up and trial geometry).
    pub fn check(&self) -> Result<(), String> {
        if self.budget == 0 {
            return Err("learn.budget = 0 must be at least 1".into());
        }
        if !(self.speedup >= 1.0 && self.speedup <= 100.0) {
            return Err(format!("learn.speedup = {} must lie in [1, 100]", self.speedup));
        }
        let s = &self.sanding;
        positive("learn.sanding.ra_raw_m", s.ra_raw_m)?;
        if !(s.ra_max_m > 0.0 && s.ra_max_m < s.ra_raw_m) {
            return Err(format!(
                "learn.sanding.ra_max_m = {} must lie between 0 and the raw surface's {} m (ra_raw_m)",
                s.ra_max_m, s.ra_raw_m
            ));
        }
        positive("learn.sanding.burn_temp_c", s.burn_temp_c)?;
        positive("learn.sanding.v_ref_mps", s.v_ref_mps)?;
        positive("learn.sanding.trial.stroke_m", s.trial.stroke_m)?;
        positive("learn.sanding.trial.above_s", s.trial.above_s)?;
        positive("learn.sanding.trial.descent_s", s.trial.descent_s)?;
        if s.trial.passes == 0 {
            return Err("learn.sanding.trial.passes = 0 must be at least 1".into());
        }
        if !(s.trial.tool_rpm.is_finite() && s.trial.tool_rpm >= 0.0) {
            return Err(format!("learn.sanding.trial.tool_rpm = {} must not be negative", s.trial.tool_rpm));
        }
        let c = &self.scrubbing;
        if !(c.cleaned_min > 0.0 && c.cleaned_min <= 1.0) {
            return Err(format!("learn.scrubbing.cleaned_min = {} must lie in (0, 1]", c.cleaned_min));
        }
        if !(c.damaged_max >= 0.0 && c.damaged_max < 1.0) {
            return Err(format!("learn.scrubbing.damaged_max = {} must lie in [0, 1)", c.damaged_max));
        }
        positive("learn.scrubbing.v_ref_mps", c.v_ref_mps)?;
        positive("learn.scrubbing.trial.stroke_m", c.trial.stroke_m)?;
        positive("learn.scrubbing.trial.across_m", c.trial.across_m)?;
        positive("learn.scrubbing.trial.k_z_n_per_m", c.trial.k_z_n_per_m)?;
        if c.trial.lines < 2 {
            return Err(format!("learn.scrubbing.trial.lines = {} must be at least 2", c.trial.lines));
        }
        for p in ProcessKind::ALL {
            super::problem::ProcessProblem::from_config(p, self)?;
        }
        Ok(())
    }
}

impl JobConfig {
    /// Checks every field the job's planning and execution rely on.
    pub fn check(&self) -> Result<(), String> {
        let t = &self.timing;
        positive("timing.tool_speed_mps", t.tool_speed_mps)?;
        shared::spline::TimeScaling::new(t.profile.with_blend(t.blend_fraction), 1.0)
            .map_err(|e| format!("timing.blend_fraction = {}: {e}", t.blend_fraction))?;
        positive("fit.max_position_error_m", self.fit.max_position_error_m)?;
        if self.fit.check_density == 0 {
            return Err("fit.check_density = 0: must be at least 1".into());
        }
        let r = &self.raster;
        positive("raster.step_m", r.step_m)?;
        for (field, v) in [("raster.width_m", r.width_m), ("raster.height_m", r.height_m), ("raster.standoff_m", r.standoff_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{field} = {v}: must be finite and not negative"));
            }
        }
        if r.passes == 0 {
            return Err("raster.passes = 0: must be at least 1".into());
        }
        positive("solver.time_limit_s", self.solver.time_limit_s)?;
        positive("solver.orientation_tolerance_rad", self.solver.orientation_tolerance_rad)?;
        if !(self.solver.time_weight.is_finite() && self.solver.time_weight >= 0.0) {
            return Err(format!("solver.time_weight = {}: must be finite and not negative", self.solver.time_weight));
        }
        self.process.check()?;
        self.learn.check()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::job::Job;
    use shared::embedded::FileRef;

    /// The default job with `key` (a dotted path) set to `value` (TOML), written to a file
    /// whose cell is the shipped one.
    pub(crate) fn job_with(tag: &str, key: &str, value: &str) -> std::path::PathBuf {
        let text = FileRef::default_job().read().unwrap();
        let mut doc: toml::Value = toml::from_str(&text).unwrap();
        let cell = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/cell.toml");
        doc["cell"] = toml::Value::String(cell.into());
        if !key.is_empty() {
            let v: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}")).unwrap()["v"].clone();
            let mut t = &mut doc;
            let parts: Vec<&str> = key.split('.').collect();
            for p in &parts[..parts.len() - 1] {
                let table = t.as_table_mut().unwrap();
                t = table.entry(p.to_string()).or_insert_with(|| toml::Value::Table(Default::default()));
            }
            t.as_table_mut().unwrap().insert(parts[parts.len() - 1].to_string(), v);
        }
        let dir = std::env::temp_dir().join(format!("fcell-jobcheck-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{tag}.toml"));
        std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
        path
    }

    /// A bad value of every checked field, and what the error must say.
    pub(crate) const BAD: &[(&str, &str, &str)] = &[
        ("process.normal_force_n", "-1.0", "process.normal_force_n = -1: must not be negative"),
        ("process.normal_force_n", "nan", "process.normal_force_n = NaN: must be finite"),
        ("process.stiffness_n_per_m", "[1500.0, 0.0, 400.0]", "process.stiffness_n_per_m[1] = 0: must be positive"),
        ("process.stiffness_n_per_m", "[1500.0, 1500.0, -400.0]", "process.stiffness_n_per_m[2] = -400: must be positive"),
        ("process.stiffness_n_per_m", "[1e308, 1500.0, 400.0]", "process.damping_ratio = 1.5 with stiffness_n_per_m"),
        ("process.damping_ratio", "-0.5", "process.damping_ratio = -0.5: must not be negative"),
        ("process.damping_ratio", "inf", "process.damping_ratio = inf: must be finite"),
        ("process.osc_amp_n", "[-1.0, 0.0]", "process.osc_amp_n[0] = -1: must not be negative"),
        ("process.osc_freq_hz", "[0.0, -2.0]", "process.osc_freq_hz[1] = -2: must not be negative"),
        ("process.tool_rpm", "-1.0", "process.tool_rpm = -1: must not be negative"),
        ("process.normal_force", "3.0", "unknown field `normal_force`"),
        ("process.normal_force_n", "\"ten\"", "normal_force_n"),
        ("timing.tool_speed_mps", "0.0", "timing.tool_speed_mps = 0: must be positive"),
        ("timing.blend_fraction", "0.9", "timing.blend_fraction = 0.9"),
        ("fit.max_position_error_m", "-1.0", "fit.max_position_error_m = -1: must be positive"),
        ("fit.check_density", "0", "fit.check_density = 0: must be at least 1"),
        ("raster.step_m", "0.0", "raster.step_m = 0: must be positive"),
        ("raster.width_m", "-0.1", "raster.width_m = -0.1: must be finite and not negative"),
        ("raster.height_m", "nan", "raster.height_m = NaN: must be finite and not negative"),
        ("raster.standoff_m", "-0.01", "raster.standoff_m = -0.01: must be finite and not negative"),
        ("raster.passes", "0", "raster.passes = 0: must be at least 1"),
        ("solver.time_limit_s", "0.0", "solver.time_limit_s = 0: must be positive"),
        ("solver.orientation_tolerance_rad", "-1.0", "solver.orientation_tolerance_rad = -1: must be positive"),
        ("solver.time_weight", "-1.0", "solver.time_weight = -1: must be finite and not negative"),
        ("learn.budget", "0", "learn.budget = 0 must be at least 1"),
        ("learn.speedup", "0.5", "learn.speedup = 0.5"),
        ("learn.sanding.lower", "[0.005, -1.0, 200.0, 200.0]", "learn.sanding.lower[1] = -1"),
        ("learn.sanding.trial.tool_rpm", "-1.0", "learn.sanding.trial.tool_rpm = -1"),
        ("learn.scrubbing.trial.lines", "1", "learn.scrubbing.trial.lines = 1"),
    ];

    #[test]
    fn every_bad_field_is_refused_at_load_naming_field_and_value() {
        let good = job_with("good", "", "");
        Job::load(FileRef::disk(good.to_str().unwrap())).unwrap();
        for (i, (key, value, expect)) in BAD.iter().enumerate() {
            let path = job_with(&format!("bad{i}"), key, value);
            let e = Job::load(FileRef::disk(path.to_str().unwrap())).err().unwrap_or_else(|| panic!("{key} = {value} loaded"));
            let text = e.to_string();
            assert!(text.contains(expect), "{key} = {value}: {text}");
            assert!(text.contains(path.to_str().unwrap()), "{key} = {value}: the file is not named: {text}");
        }
    }

    /// Reference: the executor's own check (`ProcessParams::validate`) on the parameters a
    /// `[process]` table makes accepts exactly what `ContactConfig::check` accepts, field by
    /// field over values around each rule's edge.
    #[test]
    fn the_process_check_accepts_exactly_what_the_executor_accepts() {
        let values = [-1.0, -0.0, 0.0, 1e-9, 1.0, 3000.0, 1e308, f64::INFINITY, f64::NAN];
        type Setter = fn(&mut ContactConfig, f64);
        let setters: [(&str, Setter); 10] = [
            ("normal_force_n", |c, v| c.normal_force_n = v),
            ("stiffness x", |c, v| c.stiffness_n_per_m[0] = v),
            ("stiffness y", |c, v| c.stiffness_n_per_m[1] = v),
            ("stiffness z", |c, v| c.stiffness_n_per_m[2] = v),
            ("damping_ratio", |c, v| c.damping_ratio = v),
            ("osc_amp x", |c, v| c.osc_amp_n[0] = v),
            ("osc_amp y", |c, v| c.osc_amp_n[1] = v),
            ("osc_freq x", |c, v| c.osc_freq_hz[0] = v),
            ("osc_freq y", |c, v| c.osc_freq_hz[1] = v),
            ("tool_rpm", |c, v| c.tool_rpm = v),
        ];
        let mut refused = 0;
        for (name, set) in setters {
            for v in values {
                let mut c = ContactConfig::default();
                set(&mut c, v);
                let ours = c.check();
                let executor = c.params().validate();
                assert_eq!(ours.is_ok(), executor.is_ok(), "{name} = {v}: ours {ours:?}, executor {executor:?}");
                refused += usize::from(ours.is_err());
            }
        }
        assert!(refused > 30, "{refused}");
    }
}
