//! Simulated physics of the two finishing processes of chapter 7 — drum sanding of an
//! additively manufactured ABS part and pad scrubbing of a paint stain — for the simulated
//! robot cell and the parameter learner. The model, its constants and their sources are in
//! `PROCESS_MODEL.md` (sections cited below as §); this module implements its §5.
//!
//! # Split
//! - A *patch* ([`sanding::SandingPatch`], [`scrubbing::StainPatch`]) is the part: a height or
//!   stain field in the patch frame, its registration error, its heat and damage state. Its
//!   `step(dt, &ToolState, ..) -> ContactForce` advances the contact by one tick (real-time
//!   safe: it never allocates) and returns the force of the part on the tool; `measure(seed)`
//!   reads the result after a trial like the cell's sensor would (profilometer, camera).
//! - The *robot layer* ([`ImpedanceAxis`], §5.1) is a reusable 1-DOF apparent-mass Cartesian
//!   impedance per tool axis; the executor's own simulator can replace it and drive the same
//!   patch tick by tick.
//! - *Reference trials* ([`sanding::run_trial`], [`scrubbing::run_trial`]) join the two with the
//!   §5.3/§5.4 schedules and return what a trial of the dissertation reports.
//!
//! # Frames and units
//! SI units throughout unless a name says otherwise (`_um`, `_c`, `_deg`). The patch frame has
//! x, y along the nominal surface and z up from it; [`ToolState::pos_m`] is the tool's lowest
//! point (drum: the bottom generator line; pad: the face centre). The part's true surface is the
//! nominal one plus a registration error the robot does not know (§5.2):
//! `e(x, y) = e0 + θx·(x − xc) + ½·κe·(x − xc)² + θy·(y − yc)`.
//!
//! # Determinism (§5.5)
//! Every noise source draws from its own xoshiro256** stream seeded from `(seed, tag)`
//! ([`NoiseStream`]), f64 arithmetic, fixed loop order, one thread: the same seed gives
//! bit-identical results on one platform, and changing one source does not shift the others.
//!
//! # Deviations from PROCESS_MODEL.md (details in the submodules)
//! - Re-calibrated constants (to put the dissertation's optima on the constraint boundaries
//!   again, as §5 intends): sanding K_ref 4e-10 → 5.3e-10 Pa⁻¹ and η 0.25 → 0.22; scrubbing
//!   K_s 1.6e-8 → 2.3e-8 Pa⁻¹ and K_sub 1e-10 → 1.5e-10 Pa⁻¹.
//! - Stair-step jitter does not accumulate (no random-walk waviness of ≈ 0.2 mm).
//! - Prony series: ten modes from 0.1 ms with fitted end weights (within 7 % of the exact
//!   response for 1 ms–1 s; §5.3's eight modes from dt/2 are 35 % low at 1 ms), independent
//!   of the step, so that a 1 kHz caller gets the same physics.
//! - Profilometer: λc weighting truncated at ±0.75·λc with that run-in (ISO 4288's λc/2 gives
//!   48.9 % instead of 50 % at λc).
//! - Scrubbing pad: rounded (quadratic) rim bevel; path segments 0.75 m/s² (chosen here; the model is silent).
//!
//! # Submodules
//! - [`robot`]: impedance axis, trapezoidal moves, the force-sensor model;
//! - [`thermal`]: the Prony-series surface temperature of a semi-infinite body;
//! - [`profilometer`]: ISO 16610-21 Gaussian filtering and Ra (ISO 4287);
//! - [`sanding`]: drum, Winkler pad, Preston removal, texture, heat, burn;
//! - [`scrubbing`]: pad, stain, non-Preston removal, scratching, perception.

pub mod profilometer;
pub mod robot;
pub mod sanding;
pub mod scrubbing;
pub mod thermal;

mod rng;

pub use rng::NoiseStream;
pub use robot::{ForceSensor, ImpedanceAxis, RobotConfig, Trapezoid};

/// The tool reference point in the patch frame (x, y along the patch, z up from the nominal
/// surface, at the tool's lowest point) and its velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ToolState {
    /// Position (m).
    pub pos_m: [f64; 3],
    /// Velocity (m/s).
    pub vel_mps: [f64; 3],
}

/// Force of the part on the tool, in the patch frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Along +z (pushing the tool away from the part), ≥ 0 (N).
    pub normal_n: f64,
    /// Along x and y (N).
    pub tangential_n: [f64; 2],
}

/// Contact-force statistics of a reference trial, over the feed phases (in contact, moving).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceStats {
    /// Mean true normal force (N).
    pub mean_n: f64,
    /// Largest true normal force (N).
    pub max_n: f64,
    /// RMS of (true normal force − set point f_n) (N).
    pub rms_error_n: f64,
    /// Mean of what the robot's force sensor reports (N): bias, noise and lag included.
    pub sensed_mean_n: f64,
}

/// Running sums for [`ForceStats`].
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ForceAccumulator {
    n: usize,
    sum: f64,
    sum_err2: f64,
    max: f64,
    sensed_sum: f64,
}

impl ForceAccumulator {
    pub(crate) fn add(&mut self, force_n: f64, set_point_n: f64, sensed_n: f64) {
        self.n += 1;
        self.sum += force_n;
        self.sum_err2 += (force_n - set_point_n) * (force_n - set_point_n);
        self.max = self.max.max(force_n);
        self.sensed_sum += sensed_n;
    }

    pub(crate) fn stats(&self) -> ForceStats {
        if self.n == 0 {
            return ForceStats::default();
        }
        let n = self.n as f64;
        ForceStats {
            mean_n: self.sum / n,
            max_n: self.max,
            rms_error_n: (self.sum_err2 / n).sqrt(),
            sensed_mean_n: self.sensed_sum / n,
        }
    }
}

/// A parameter or configuration value outside its documented range (or NaN): which field,
/// the offending value and the accepted range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamError {
    /// Field name, e.g. `"normal_force_n"` or `"cfg.drum_radius_m"`.
    pub field: &'static str,
    /// The value given.
    pub value: f64,
    /// The accepted range, e.g. `"(0, 20]"`.
    pub expected: &'static str,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "ParamError: {} = {} is outside {}", self.field, self.value, self.expected)
    }
}

impl core::error::Error for ParamError {}

/// Checks `lo < value ≤ hi` (`lo_open`) or `lo ≤ value ≤ hi`; NaN fails.
pub(crate) fn check(
    field: &'static str,
    value: f64,
    lo: f64,
    lo_open: bool,
    hi: f64,
    expected: &'static str,
) -> Result<(), ParamError> {
    let lo_ok = if lo_open { value > lo } else { value >= lo };
    if lo_ok && value <= hi { Ok(()) } else { Err(ParamError { field, value, expected }) }
}

/// Smooth 0 → 1 ramp (raised cosine) over `u ∈ [0, 1]`, clamped outside.
pub(crate) fn smooth_ramp(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    0.5 - 0.5 * (core::f64::consts::PI * u).cos()
}

/// Derivative of [`smooth_ramp`] with respect to `u`.
pub(crate) fn smooth_ramp_rate(u: f64) -> f64 {
    if !(0.0..=1.0).contains(&u) {
        return 0.0;
    }
    0.5 * core::f64::consts::PI * (core::f64::consts::PI * u).sin()
}
