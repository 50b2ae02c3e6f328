//! Process parameters proposed by the learner (chapter 7) and applied by the executor's
//! control law: tool speed, normal-force set point, Cartesian impedance, force oscillation.
//!
//! They travel on their own (the `params` service: applied when the executor's loop takes
//! them) or attached to a [`super::Trajectory`] (applied in the cycle that move starts, on the
//! executor's clock; see `Trajectory::attach_params`). [`ProcessParamsFile`] is the JSON form,
//! used inside a `TrajectoryFile`.

use serde::{Deserialize, Serialize};

use super::{Header, first_non_finite};

crate::wire_struct! {
#[wire_name = "finishing_cell::ProcessParams/v4"]
/// Impedance and process parameters for one trial or pass.
///
/// Stiffness and damping are in the tool frame: `[x, y, z]` translational (N/m, N·s/m) then
/// `[rx, ry, rz]` rotational (N·m/rad, N·m·s/rad). The force overlay adds
/// `A_x sin(2π f_x t)` and `A_y sin(2π f_y t)` in the tool's x and y (the scrubbing motion).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct ProcessParams {
    /// Header (trial id in `header.trial_id`).
    pub header: Header,
    /// 0: free motion (joint tracking only); 1: Cartesian impedance with the force set
    /// point and overlay below (contact work).
    pub mode: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Tool feed speed along the path (m/s).
    pub tool_speed_mps: f64,
    /// Normal-force set point (N), pressing along the tool's +z.
    pub normal_force_n: f64,
    /// Cartesian stiffness (N/m ×3, N·m/rad ×3).
    pub stiffness: [f64; 6],
    /// Cartesian damping (N·s/m ×3, N·m·s/rad ×3).
    pub damping: [f64; 6],
    /// Oscillation frequency of the force overlay in x and y (Hz).
    pub osc_freq_hz: [f64; 2],
    /// Oscillation amplitude of the force overlay in x and y (N).
    pub osc_amp_n: [f64; 2],
    /// Tool spindle speed (rev/min).
    pub tool_rpm: f64,
}
}

/// A process parameter out of range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamsError {
    /// Wrong format version.
    Version(u32),
    /// A field is not finite.
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Index within the field (0 for scalars).
        index: usize,
        /// The value.
        value: f64,
    },
    /// `mode` is not 0 or 1.
    Mode(u32),
    /// A field is negative (or zero where positive is required).
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Index within the field.
        index: usize,
        /// The value.
        value: f64,
        /// The rule.
        rule: &'static str,
    },
}

impl core::fmt::Display for ParamsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(f, "ProcessParams format version {v}, expected {}", super::FORMAT_VERSION),
            Self::Mode(m) => write!(f, "ProcessParams.mode = {m}: must be 0 (free motion) or 1 (impedance)"),
            Self::NonFinite { field, index, value } => write!(f, "ProcessParams.{field}[{index}] = {value} is not finite"),
            Self::OutOfRange { field, index, value, rule } => write!(f, "ProcessParams.{field}[{index}] = {value}: {rule}"),
        }
    }
}

impl core::error::Error for ParamsError {}

impl Default for ProcessParams {
    /// Gentle defaults: 20 mm/s, 10 N, 1500 N/m translational, 50 N·m/rad rotational,
    /// critically damped for ~2 kg, no oscillation, spindle off.
    fn default() -> Self {
        ProcessParams {
            header: Header::new(0, 0),
            mode: 1,
            reserved: 0,
            tool_speed_mps: 0.02,
            normal_force_n: 10.0,
            stiffness: [1500.0, 1500.0, 1500.0, 50.0, 50.0, 50.0],
            damping: [110.0, 110.0, 110.0, 5.0, 5.0, 5.0],
            osc_freq_hz: [0.0, 0.0],
            osc_amp_n: [0.0, 0.0],
            tool_rpm: 0.0,
        }
    }
}

/// The two values of [`ProcessParams::mode`].
pub mod mode {
    /// Free motion: joint tracking only.
    pub const FREE: u32 = 0;
    /// Cartesian impedance with force set point and overlay.
    pub const IMPEDANCE: u32 = 1;
}

impl ProcessParams {
    /// All zeros (invalid: stiffness must be positive); what an empty message carries where
    /// no parameters are attached.
    pub const ZERO: ProcessParams = ProcessParams {
        header: Header::new(0, 0),
        mode: 0,
        reserved: 0,
        tool_speed_mps: 0.0,
        normal_force_n: 0.0,
        stiffness: [0.0; 6],
        damping: [0.0; 6],
        osc_freq_hz: [0.0; 2],
        osc_amp_n: [0.0; 2],
        tool_rpm: 0.0,
    };

    /// Contact parameters of a trial: impedance mode with a non-zero `trial_id` (the moves a
    /// process trial works in; free parameters of the same trial lift between passes).
    pub fn is_trial_contact(&self) -> bool {
        self.mode == mode::IMPEDANCE && self.header.trial_id != 0
    }

    /// Free-motion parameters (no contact work).
    pub fn free() -> ProcessParams {
        ProcessParams { mode: mode::FREE, normal_force_n: 0.0, ..ProcessParams::default() }
    }

    /// Checks versions, finiteness and signs. Stiffness must be positive; everything else
    /// non-negative.
    pub fn validate(&self) -> Result<(), ParamsError> {
        self.header.check_version().map_err(ParamsError::Version)?;
        if self.mode > 1 {
            return Err(ParamsError::Mode(self.mode));
        }
        let fields: [(&'static str, &[f64], bool); 7] = [
            ("tool_speed_mps", core::slice::from_ref(&self.tool_speed_mps), false),
            ("normal_force_n", core::slice::from_ref(&self.normal_force_n), false),
            ("stiffness", &self.stiffness, true),
            ("damping", &self.damping, false),
            ("osc_freq_hz", &self.osc_freq_hz, false),
            ("osc_amp_n", &self.osc_amp_n, false),
            ("tool_rpm", core::slice::from_ref(&self.tool_rpm), false),
        ];
        for (field, vals, positive) in fields {
            if let Some((index, value)) = first_non_finite(vals) {
                return Err(ParamsError::NonFinite { field, index, value });
            }
            for (index, &value) in vals.iter().enumerate() {
                if positive && value <= 0.0 {
                    return Err(ParamsError::OutOfRange { field, index, value, rule: "must be positive" });
                }
                if value < 0.0 {
                    return Err(ParamsError::OutOfRange { field, index, value, rule: "must not be negative" });
                }
            }
        }
        Ok(())
    }
}

/// [`ProcessParams::mode`] by name (the JSON form).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamsMode {
    /// Free motion: joint tracking only ([`mode::FREE`]).
    Free,
    /// Cartesian impedance with force set point and overlay ([`mode::IMPEDANCE`]).
    Impedance,
}

/// [`ProcessParams`] as JSON (inside a `TrajectoryFile`: the parameters of that move). Every
/// field but `mode` is optional and takes the value of [`ProcessParams::default`]; the header
/// is the sender's, so only the trial id appears here.
///
/// ```json
/// { "mode": "impedance", "trial_id": 1041, "normal_force_n": 1.83,
///   "stiffness": [800, 800, 400, 50, 50, 50], "tool_rpm": 6000 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessParamsFile {
    /// "free" or "impedance".
    pub mode: ParamsMode,
    /// The learning trial (0: none).
    #[serde(default)]
    pub trial_id: u64,
    /// Tool feed speed (m/s).
    #[serde(default = "d_speed")]
    pub tool_speed_mps: f64,
    /// Normal-force set point (N).
    #[serde(default = "d_force")]
    pub normal_force_n: f64,
    /// Cartesian stiffness (N/m ×3, N·m/rad ×3).
    #[serde(default = "d_stiffness")]
    pub stiffness: [f64; 6],
    /// Cartesian damping (N·s/m ×3, N·m·s/rad ×3).
    #[serde(default = "d_damping")]
    pub damping: [f64; 6],
    /// Force overlay frequency x, y (Hz).
    #[serde(default)]
    pub osc_freq_hz: [f64; 2],
    /// Force overlay amplitude x, y (N).
    #[serde(default)]
    pub osc_amp_n: [f64; 2],
    /// Spindle speed (rev/min).
    #[serde(default)]
    pub tool_rpm: f64,
}

fn d_speed() -> f64 {
    ProcessParams::default().tool_speed_mps
}
fn d_force() -> f64 {
    ProcessParams::default().normal_force_n
}
fn d_stiffness() -> [f64; 6] {
    ProcessParams::default().stiffness
}
fn d_damping() -> [f64; 6] {
    ProcessParams::default().damping
}

impl From<&ProcessParams> for ProcessParamsFile {
    fn from(p: &ProcessParams) -> Self {
        ProcessParamsFile {
            mode: if p.mode == mode::FREE { ParamsMode::Free } else { ParamsMode::Impedance },
            trial_id: p.header.trial_id,
            tool_speed_mps: p.tool_speed_mps,
            normal_force_n: p.normal_force_n,
            stiffness: p.stiffness,
            damping: p.damping,
            osc_freq_hz: p.osc_freq_hz,
            osc_amp_n: p.osc_amp_n,
            tool_rpm: p.tool_rpm,
        }
    }
}

impl ProcessParamsFile {
    /// The wire form (a fresh header of the current format with the trial id), validated:
    /// the error names the field as [`ProcessParams::validate`] does.
    pub fn to_params(&self) -> Result<ProcessParams, ParamsError> {
        let mut header = Header::new(0, 0);
        header.trial_id = self.trial_id;
        let p = ProcessParams {
            header,
            mode: match self.mode {
                ParamsMode::Free => mode::FREE,
                ParamsMode::Impedance => mode::IMPEDANCE,
            },
            reserved: 0,
            tool_speed_mps: self.tool_speed_mps,
            normal_force_n: self.normal_force_n,
            stiffness: self.stiffness,
            damping: self.damping,
            osc_freq_hz: self.osc_freq_hz,
            osc_amp_n: self.osc_amp_n,
            tool_rpm: self.tool_rpm,
        };
        p.validate()?;
        Ok(p)
    }
}
