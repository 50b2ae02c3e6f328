//! Measurements of one trial or pass, sent by the executor to the learner (chapter 7).

use super::{Header, first_non_finite};

/// Bits of [`Feedback::flags`].
pub mod flags {
    /// The surface burnt (heat above the limit).
    pub const BURN: u32 = 1 << 0;
    /// The part was otherwise damaged (gouge, excessive removal).
    pub const DAMAGE: u32 = 1 << 1;
    /// The pass was aborted before the end (fault, stop).
    pub const ABORTED: u32 = 1 << 2;
    /// The force limit tripped.
    pub const FORCE_LIMIT: u32 = 1 << 3;
    /// This message carries the post-trial measurement of the process patch (roughness or
    /// cleaned fraction, peak temperature, damage), not the contact statistics of a
    /// trajectory; its `trial_id` names the trial.
    pub const MEASUREMENT: u32 = 1 << 4;
    /// All bits defined so far.
    pub const ALL: u32 = BURN | DAMAGE | ABORTED | FORCE_LIMIT | MEASUREMENT;
}

crate::wire_struct! {
#[wire_name = "finishing_cell::Feedback/v4"]
/// Outcome of a trial or pass. Roughness in metres (10 µm = 1e-5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Feedback {
    /// Header (trajectory and trial ids).
    pub header: Header,
    /// Pass number within the trial.
    pub pass_index: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Mean normal force in contact (N).
    pub force_mean_n: f64,
    /// Peak normal force (N).
    pub force_max_n: f64,
    /// RMS of (force − set point) in contact (N).
    pub force_rms_error_n: f64,
    /// Largest TCP deviation from the planned path within the surface plane (m); the normal
    /// direction is the force controller's.
    pub path_error_max_m: f64,
    /// RMS of that deviation (m).
    pub path_error_rms_m: f64,
    /// Roughness Ra before the pass (m).
    pub ra_before_m: f64,
    /// Roughness Ra after the pass (m).
    pub ra_after_m: f64,
    /// Material removed (m³).
    pub removed_volume_m3: f64,
    /// Fraction of the stain removed (scrubbing), in [0, 1].
    pub cleaned_fraction: f64,
    /// Control cycles that missed their deadline.
    pub deadline_misses: u64,
    /// Duration of the pass (s).
    pub duration_s: f64,
    /// Median cycle compute time (s).
    pub cycle_p50_s: f64,
    /// 99th percentile cycle compute time (s).
    pub cycle_p99_s: f64,
    /// Highest surface temperature reached during the trial (°C; 0 if not measured).
    pub peak_temperature_c: f64,
    /// Fraction of the patch damaged (scratched substrate), in [0, 1].
    pub damaged_fraction: f64,
}
}

/// A feedback field out of range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FeedbackError {
    /// Wrong format version.
    Version(u32),
    /// A field is not finite.
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// A field is out of its range.
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// Undefined flag bits are set.
    UnknownFlags(u32),
}

impl core::fmt::Display for FeedbackError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(f, "Feedback format version {v}, expected {}", super::FORMAT_VERSION),
            Self::NonFinite { field, value } => write!(f, "Feedback.{field} = {value} is not finite"),
            Self::OutOfRange { field, value } => write!(f, "Feedback.{field} = {value} is out of range"),
            Self::UnknownFlags(b) => write!(f, "Feedback.flags has undefined bits {b:#x}"),
        }
    }
}

impl core::error::Error for FeedbackError {}

impl Feedback {
    /// Checks version, finiteness, signs and flag bits.
    pub fn validate(&self) -> Result<(), FeedbackError> {
        self.header.check_version().map_err(FeedbackError::Version)?;
        if self.flags & !flags::ALL != 0 {
            return Err(FeedbackError::UnknownFlags(self.flags & !flags::ALL));
        }
        let non_negative = [
            ("force_max_n", self.force_max_n),
            ("force_rms_error_n", self.force_rms_error_n),
            ("path_error_max_m", self.path_error_max_m),
            ("path_error_rms_m", self.path_error_rms_m),
            ("ra_before_m", self.ra_before_m),
            ("ra_after_m", self.ra_after_m),
            ("removed_volume_m3", self.removed_volume_m3),
            ("duration_s", self.duration_s),
            ("cycle_p50_s", self.cycle_p50_s),
            ("cycle_p99_s", self.cycle_p99_s),
        ];
        if let Some((_, value)) = first_non_finite(&[self.force_mean_n, self.cleaned_fraction]) {
            let field = if !self.force_mean_n.is_finite() { "force_mean_n" } else { "cleaned_fraction" };
            return Err(FeedbackError::NonFinite { field, value });
        }
        for (field, value) in non_negative {
            if !value.is_finite() {
                return Err(FeedbackError::NonFinite { field, value });
            }
            if value < 0.0 {
                return Err(FeedbackError::OutOfRange { field, value });
            }
        }
        for (field, value) in [("cleaned_fraction", self.cleaned_fraction), ("damaged_fraction", self.damaged_fraction)] {
            if !value.is_finite() {
                return Err(FeedbackError::NonFinite { field, value });
            }
            if !(0.0..=1.0).contains(&value) {
                return Err(FeedbackError::OutOfRange { field, value });
            }
        }
        if !(self.peak_temperature_c.is_finite() && self.peak_temperature_c > -273.15) {
            return Err(FeedbackError::OutOfRange { field: "peak_temperature_c", value: self.peak_temperature_c });
        }
        Ok(())
    }
}
