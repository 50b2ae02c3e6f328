//! The chapter's two process cases (§7.4.3) as learning problems, posed from a job's `[learn]`:
//!
//! - **Sanding**: x = (v, f_n, k_z, k_xy) (k_x = k_y), minimise
//!   f = −w₁·v/v̄ + w₂·f_n/f̄_n + w₃·k_z/k̄_z (each term scaled by its upper bound), subject to
//!   Ra ≤ Ra_th and no burn: g₁ = (Ra_th − Ra)/Ra_th ≥ 0, g₂ = (T_burn − T_peak)/T_burn ≥ 0.
//! - **Scrubbing**: x = (v, f_n, k_x, f_x, A_x), minimise f = −(w₁·v/v̄ + w₂·(1 − f_n/f̄_n)),
//!   subject to Y ≥ Y_th and no damage: g₁ = Y − Y_th ≥ 0, g₂ = D_max − (damaged fraction of
//!   the stain pixels) ≥ 0.
//!
//! The learner sees x as a plain vector; everything here decodes it once, into a typed
//! [`ProcessPoint`].
//!
//! Owns: the problem definitions, the points and the constraint values of a measurement.
//! The method is `learn`'s; the trials are [`super::trial`]'s.

use serde::Serialize;
use shared::process::ProcessKind;

use super::config::LearnConfig;
use super::trial::TrialMeasurement;
use crate::learn::{Noise, Spec};

/// A process learning problem: box, weights, thresholds, and the material's limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessProblem {
    /// Which process.
    pub process: ProcessKind,
    /// Parameter names, in order.
    pub names: Vec<&'static str>,
    /// Lower bounds.
    pub lower: Vec<f64>,
    /// Upper bounds.
    pub upper: Vec<f64>,
    /// Objective weights (w₁, w₂[, w₃]).
    pub weights: Vec<f64>,
    /// Ra threshold (m) for sanding, Y threshold for scrubbing.
    pub threshold: f64,
    /// Sanding: the burn temperature (°C); scrubbing: the most damage allowed (fraction).
    pub limit: f64,
    /// The feed of v = 1 (m/s).
    pub v_ref_mps: f64,
    /// The recommendation meets every constraint on the next patch with probability ≥ 1 − α.
    pub alpha: f64,
}

/// Sanding parameters: x = (v, f_n, k_z, k_xy).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SandingPoint {
    /// Feed relative to `v_ref_mps`.
    pub v: f64,
    /// Normal force (N).
    pub normal_force_n: f64,
    /// Normal stiffness (N/m).
    pub k_z_n_per_m: f64,
    /// Lateral stiffness, x and y (N/m).
    pub k_xy_n_per_m: f64,
}

/// Scrubbing parameters: x = (v, f_n, k_x, f_x, A_x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScrubbingPoint {
    /// Feed relative to `v_ref_mps`.
    pub v: f64,
    /// Normal force (N).
    pub normal_force_n: f64,
    /// Lateral stiffness (N/m).
    pub k_x_n_per_m: f64,
    /// Force oscillation frequency along the tool's x (Hz).
    pub osc_freq_hz: f64,
    /// Force oscillation amplitude (N).
    pub osc_amp_n: f64,
}

/// A decoded point of a process problem.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum ProcessPoint {
    /// Sanding.
    Sanding(SandingPoint),
    /// Scrubbing.
    Scrubbing(ScrubbingPoint),
}

impl ProcessPoint {
    /// The relative feed v.
    pub fn v(&self) -> f64 {
        match self {
            ProcessPoint::Sanding(p) => p.v,
            ProcessPoint::Scrubbing(p) => p.v,
        }
    }
}

const SANDING_NAMES: [&str; 4] = ["v", "f_n_N", "k_z_N_per_m", "k_xy_N_per_m"];
const SCRUBBING_NAMES: [&str; 5] = ["v", "f_n_N", "k_x_N_per_m", "f_x_Hz", "A_x_N"];

impl ProcessProblem {
    /// The sanding case of the default `[learn]` (the dissertation's threshold Ra ≤ 10 µm; the
    /// box contains its optimum (0.01, 0.5 N, 400 N/m, 800 N/m) and the iiwa's stiffnesses).
    pub fn sanding() -> ProcessProblem {
        Self::from_config(ProcessKind::Sanding, &LearnConfig::default()).expect("the default sanding problem is valid")
    }

    /// The scrubbing case of the default `[learn]` (threshold Y ≥ 0.96; the box contains the
    /// dissertation's optimum (0.3, 11.25 N, 3500 N/m, 3 Hz, 5 N)).
    pub fn scrubbing() -> ProcessProblem {
        Self::from_config(ProcessKind::Scrubbing, &LearnConfig::default()).expect("the default scrubbing problem is valid")
    }

    /// The default problem of `process`.
    pub fn of(process: ProcessKind) -> ProcessProblem {
        match process {
            ProcessKind::Sanding => Self::sanding(),
            ProcessKind::Scrubbing => Self::scrubbing(),
        }
    }

    /// The problem of `process` as a job's `[learn]` table sets it, checked: errors name the
    /// field and the value.
    pub fn from_config(process: ProcessKind, c: &LearnConfig) -> Result<ProcessProblem, String> {
        let (table, lower, upper, weights, threshold, limit, v_ref, names) = match process {
            ProcessKind::Sanding => {
                let s = &c.sanding;
                let names = SANDING_NAMES.to_vec();
                (
                    "learn.sanding",
                    s.lower.to_vec(),
                    s.upper.to_vec(),
                    s.weights.to_vec(),
                    s.ra_max_m,
                    s.burn_temp_c,
                    s.v_ref_mps,
                    names,
                )
            }
            ProcessKind::Scrubbing => {
                let s = &c.scrubbing;
                let names = SCRUBBING_NAMES.to_vec();
                let (lo, hi, w) = (s.lower.to_vec(), s.upper.to_vec(), s.weights.to_vec());
                ("learn.scrubbing", lo, hi, w, s.cleaned_min, s.damaged_max, s.v_ref_mps, names)
            }
        };
        for (j, name) in names.iter().enumerate() {
            let (lo, hi) = (lower[j], upper[j]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!("{table}.lower[{j}] = {lo}, upper[{j}] = {hi} ({name}): need finite lower < upper"));
            }
            // Frequency and amplitude of the oscillation may be 0; everything else is positive.
            let may_be_zero = process == ProcessKind::Scrubbing && j >= 3;
            if lo < 0.0 || (lo == 0.0 && !may_be_zero) {
                return Err(format!("{table}.lower[{j}] = {lo} ({name}) must be positive"));
            }
        }
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || weights.iter().all(|w| *w == 0.0) {
            return Err(format!("{table}.weights = {weights:?}: finite, non-negative, not all zero"));
        }
        if !(c.alpha > 0.0 && c.alpha < 0.5) {
            return Err(format!("learn.alpha = {}: must lie in (0, 0.5) (0.05: 19 of 20 parts in specification)", c.alpha));
        }
        Ok(ProcessProblem { process, names, lower, upper, weights, threshold, limit, v_ref_mps: v_ref, alpha: c.alpha })
    }

    /// The point `x` decoded; `None` when its length is not the problem's dimension.
    pub fn point(&self, x: &[f64]) -> Option<ProcessPoint> {
        match (self.process, x) {
            (ProcessKind::Sanding, &[v, normal_force_n, k_z_n_per_m, k_xy_n_per_m]) => {
                Some(ProcessPoint::Sanding(SandingPoint { v, normal_force_n, k_z_n_per_m, k_xy_n_per_m }))
            }
            (ProcessKind::Scrubbing, &[v, normal_force_n, k_x_n_per_m, osc_freq_hz, osc_amp_n]) => {
                Some(ProcessPoint::Scrubbing(ScrubbingPoint { v, normal_force_n, k_x_n_per_m, osc_freq_hz, osc_amp_n }))
            }
            _ => None,
        }
    }

    /// The known objective (lower is better); `+∞` for a point of the wrong dimension.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let (w, u) = (&self.weights, &self.upper);
        match self.point(x) {
            Some(ProcessPoint::Sanding(p)) => -w[0] * p.v / u[0] + w[1] * p.normal_force_n / u[1] + w[2] * p.k_z_n_per_m / u[2],
            Some(ProcessPoint::Scrubbing(p)) => -(w[0] * p.v / u[0] + w[1] * (1.0 - p.normal_force_n / u[1])),
            None => f64::INFINITY,
        }
    }

    /// The constraint values of a measurement (feasible when all are ≥ 0): sanding
    /// g₁ = ln(Ra_th / Ra) and g₂ = (T_burn − T_peak)/T_burn, the latter at most −1e-3 when
    /// the patch burnt (a burn is infeasible whatever the peak reading says). Ra scatters in
    /// proportion to itself from patch to patch (10 ± 5 µm at the boundary, 1.1 µm at 1 N,
    /// 17 ± 25 µm at a stiff k_z: PROCESS_MODEL.md §6); on the log scale that scatter is about
    /// the same everywhere, as the learner's noise model assumes. Scrubbing
    /// g₁ = Y − Y_th and g₂ = D_max − damaged fraction, at most −1e-3 when the board is damaged.
    pub fn constraints(&self, m: &TrialMeasurement) -> Vec<f64> {
        match self.process {
            ProcessKind::Sanding => {
                let t = self.limit;
                let burn = (t - m.peak_temperature_c) / t;
                // Ra is positive; a non-positive reading (no surface left to read) counts as the
                // profilometer's floor.
                let ra = m.ra_after_m.max(1e-9);
                vec![(self.threshold / ra).ln(), if m.burnt { burn.min(-1e-3) } else { burn }]
            }
            ProcessKind::Scrubbing => {
                let damage = self.limit - m.damaged_fraction;
                vec![m.cleaned_fraction - self.threshold, if m.damaged { damage.min(-1e-3) } else { damage }]
            }
        }
    }

    /// The learner's spec.
    pub fn spec(&self, budget: usize, seed: u64) -> Spec {
        Spec {
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            n_constraints: 2,
            budget,
            seed,
            names: Some(self.names.iter().map(|n| n.to_string()).collect()),
            // A patch is not the last one: the same parameters scatter by ±4 µm of Ra.
            noise: Some(Noise { alpha: self.alpha, sd: None }),
        }
    }

    /// Whether `x` lies in the box; the error names the parameter, value and bounds.
    pub fn check_in_box(&self, x: &[f64]) -> Result<(), String> {
        if x.len() != self.names.len() {
            return Err(format!(
                "{} values given, {} has {} parameters ({})",
                x.len(),
                self.process,
                self.names.len(),
                self.names.join(", ")
            ));
        }
        for (j, name) in self.names.iter().enumerate() {
            if !(x[j] >= self.lower[j] && x[j] <= self.upper[j]) {
                return Err(format!(
                    "{name} = {} is outside the box [{}, {}] (learn.{}.lower/upper of the job)",
                    x[j], self.lower[j], self.upper[j], self.process
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measured(ra_after_m: f64, peak_temperature_c: f64, burnt: bool) -> TrialMeasurement {
        TrialMeasurement {
            trial_id: 1,
            ra_before_m: 90e-6,
            ra_after_m,
            peak_temperature_c,
            cleaned_fraction: 0.0,
            damaged_fraction: 0.0,
            burnt,
            damaged: false,
        }
    }

    #[test]
    fn objectives_follow_the_chapter() {
        let s = ProcessProblem::sanding();
        // Faster is better, more force and a stiffer normal axis are worse.
        let x = [0.01, 0.5, 400.0, 800.0];
        let f0 = s.objective(&x);
        assert!(s.objective(&[0.02, 0.5, 400.0, 800.0]) < f0);
        assert!(s.objective(&[0.01, 1.0, 400.0, 800.0]) > f0);
        assert!(s.objective(&[0.01, 0.5, 800.0, 800.0]) > f0);
        assert_eq!(s.objective(&[0.01, 0.5, 400.0, 200.0]), f0, "k_xy is not in the objective");
        let c = ProcessProblem::scrubbing();
        let y = [0.3, 11.25, 3500.0, 3.0, 5.0];
        let f1 = c.objective(&y);
        assert!(c.objective(&[0.4, 11.25, 3500.0, 3.0, 5.0]) < f1);
        assert!(c.objective(&[0.3, 15.0, 3500.0, 3.0, 5.0]) > f1);
        // −(w1·v/v̄ + w2·(1 − f_n/f̄_n)) by hand.
        assert!((f1 + (0.3 / 0.6 + (1.0 - 11.25 / 20.0))).abs() < 1e-12);
        // A point of the wrong dimension has no objective and no decoding.
        assert_eq!(s.objective(&[0.01, 0.5]), f64::INFINITY);
        assert!(c.point(&x).is_none());
    }

    #[test]
    fn the_learn_table_sets_the_problem_and_bad_values_are_named() {
        let c = LearnConfig::default();
        c.check().unwrap();
        let parse = |t: &str| toml::from_str::<LearnConfig>(t);
        let c = parse("[sanding]\nweights = [2.0, 1.0, 0.0]\nra_max_m = 5e-6\n").unwrap();
        let p = ProcessProblem::from_config(ProcessKind::Sanding, &c).unwrap();
        assert_eq!((p.weights.clone(), p.threshold), (vec![2.0, 1.0, 0.0], 5e-6));
        // −2·v/v̄ + f_n/f̄_n: the weights reach the objective.
        assert!((p.objective(&[0.05, 3.0, 200.0, 200.0]) - (-2.0 + 1.0)).abs() < 1e-12);
        let err = |t: &str| parse(t).map_err(|e| e.to_string()).and_then(|c| c.check()).unwrap_err();
        assert!(err("[sanding]\nweights = [1.0, -1.0, 0.0]\n").contains("learn.sanding.weights = [1.0, -1.0, 0.0]"));
        assert!(err("[sanding]\nlower = [0.005, 4.0, 200.0, 200.0]\n").contains("learn.sanding.lower[1] = 4"));
        assert!(err("[scrubbing]\ncleaned_min = 1.5\n").contains("learn.scrubbing.cleaned_min = 1.5"));
        assert!(err("[sanding]\nra_max_m = 0.0001\n").contains("learn.sanding.ra_max_m = 0.0001"));
        // The process is a closed set: the parser names the value and the choices.
        let e = err("process = \"polishing\"\n");
        assert!(e.contains("polishing") && e.contains("sanding") && e.contains("scrubbing"), "{e}");
        assert!(err("speedup = 0.5\n").contains("learn.speedup = 0.5"));
        assert!(err("[sanding.trial]\npasses = 0\n").contains("learn.sanding.trial.passes = 0"));
        assert!(err("[scrubbing.trial]\nstroke_m = -1.0\n").contains("learn.scrubbing.trial.stroke_m = -1"));
        // Wrong lengths and unknown keys are the parser's errors, with the key.
        assert!(err("[sanding]\nweights = [1.0, 1.0]\n").contains("weights"));
        assert!(err("[sanding]\nweight = [1.0, 1.0, 1.0]\n").contains("weight"));
        // Oscillation may be off (0 Hz, 0 N); a zero force may not.
        assert!(parse("[scrubbing]\nlower = [0.1, 5.0, 500.0, 0.0, 0.0]\n").unwrap().check().is_ok());
        assert!(err("[scrubbing]\nlower = [0.1, 0.0, 500.0, 0.0, 0.0]\n").contains("learn.scrubbing.lower[1] = 0"));
    }

    #[test]
    fn the_default_job_states_the_defaults() {
        let job = super::super::Job::load(shared::embedded::FileRef::default_job()).unwrap();
        assert_eq!(job.config.learn, LearnConfig::default(), "configs/default_job.toml [learn] and the code agree");
    }

    #[test]
    fn constraints_from_a_measurement() {
        let p = ProcessProblem::sanding();
        let g = p.constraints(&measured(8e-6, 99.0, false));
        assert!((g[0] - (10.0f64 / 8.0).ln()).abs() < 1e-12 && (g[1] - 0.1).abs() < 1e-12, "{g:?}");
        // The same sign as Ra ≤ Ra_th, on either side.
        assert!(p.constraints(&measured(10.5e-6, 20.0, false))[0] < 0.0);
        assert!(p.constraints(&measured(9.5e-6, 20.0, false))[0] > 0.0);
        // A reported burn is infeasible even if the peak reading is below the limit.
        assert!(p.constraints(&measured(8e-6, 99.0, true))[1] < 0.0);
        let c = ProcessProblem::scrubbing();
        let m = TrialMeasurement { cleaned_fraction: 0.98, damaged_fraction: 0.03, ..measured(0.0, 0.0, false) };
        let g = c.constraints(&m);
        assert!((g[0] - 0.02).abs() < 1e-12 && (g[1] - 0.07).abs() < 1e-12, "{g:?}");
    }

    #[test]
    fn the_box_check_names_the_parameter() {
        let p = ProcessProblem::sanding();
        assert!(p.check_in_box(&[0.01, 0.5, 400.0, 800.0]).is_ok());
        let e = p.check_in_box(&[0.01, 9.0, 400.0, 800.0]).unwrap_err();
        assert!(e.contains("f_n_N = 9 is outside the box [0.25, 3]"), "{e}");
        assert!(p.check_in_box(&[0.01]).unwrap_err().contains("1 values given, sanding has 4 parameters"));
    }
}
