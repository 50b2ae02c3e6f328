//! Robot state published by the executor at the loop rate (or decimated).

use super::{Header, MAX_DOF, first_non_finite};

/// What the executor is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// Not yet active.
    Idle = 0,
    /// Holding position, no trajectory.
    Holding = 1,
    /// Following a trajectory.
    Following = 2,
    /// Decelerating to a stop.
    Stopping = 3,
    /// Stopped on a fault.
    Fault = 4,
}

impl Mode {
    /// Decodes the wire value.
    pub fn from_u32(v: u32) -> Option<Mode> {
        Some(match v {
            0 => Mode::Idle,
            1 => Mode::Holding,
            2 => Mode::Following,
            3 => Mode::Stopping,
            4 => Mode::Fault,
            _ => return None,
        })
    }
}

crate::wire_struct! {
#[wire_name = "finishing_cell::RobotState/v4"]
/// Joint and Cartesian state of the robot at one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct RobotState {
    /// Header (active trajectory id).
    pub header: Header,
    /// Joints in use (≤ MAX_DOF).
    pub n_joints: u32,
    /// [`Mode`] as u32.
    pub mode: u32,
    /// Fault code (0 = none).
    pub fault: u32,
    /// Process id the lease holder's heartbeats name (0: no client holds the lease).
    pub lease_pid: u32,
    /// Measured joint positions (rad or m).
    pub q: [f64; MAX_DOF],
    /// Measured joint velocities.
    pub qd: [f64; MAX_DOF],
    /// Measured joint torques / forces.
    pub tau: [f64; MAX_DOF],
    /// Measured wrench at the tool, tool frame (N ×3, N·m ×3).
    pub wrench: [f64; 6],
    /// TCP position in the robot base frame (m).
    pub tcp_position_m: [f64; 3],
    /// TCP orientation as a unit quaternion (w, x, y, z).
    pub tcp_orientation_wxyz: [f64; 4],
    /// Path parameter s of the active trajectory, in [0, 1].
    pub path_s: f64,
    /// Executor time since start (s).
    pub time_s: f64,
    /// The lease id ([`Header::owner`]) of the client holding the cell's lease (0: none).
    pub lease_owner: u64,
}
}

impl Default for RobotState {
    fn default() -> Self {
        RobotState {
            header: Header::new(0, 0),
            n_joints: 0,
            mode: Mode::Idle as u32,
            fault: 0,
            lease_pid: 0,
            q: [0.0; MAX_DOF],
            qd: [0.0; MAX_DOF],
            tau: [0.0; MAX_DOF],
            wrench: [0.0; 6],
            tcp_position_m: [0.0; 3],
            tcp_orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
            path_s: 0.0,
            time_s: 0.0,
            lease_owner: 0,
        }
    }
}

/// A state field out of range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StateError {
    /// Wrong format version.
    Version(u32),
    /// n_joints above capacity.
    JointCount(u32),
    /// Unknown mode code.
    Mode(u32),
    /// A value is not finite.
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The quaternion is not of unit length (its norm given).
    Quaternion(f64),
}

impl core::fmt::Display for StateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(f, "RobotState format version {v}, expected {}", super::FORMAT_VERSION),
            Self::JointCount(n) => write!(f, "RobotState.n_joints = {n} exceeds capacity {MAX_DOF}"),
            Self::Mode(m) => write!(f, "RobotState.mode = {m} is not a known mode"),
            Self::NonFinite { field, index, value } => write!(f, "RobotState.{field}[{index}] = {value} is not finite"),
            Self::Quaternion(n) => write!(f, "RobotState.tcp_orientation_wxyz has norm {n}, expected 1"),
        }
    }
}

impl core::error::Error for StateError {}

impl RobotState {
    /// Checks version, counts, mode, finiteness of the used entries and the quaternion.
    pub fn validate(&self) -> Result<(), StateError> {
        self.header.check_version().map_err(StateError::Version)?;
        let n = self.n_joints as usize;
        if n > MAX_DOF {
            return Err(StateError::JointCount(self.n_joints));
        }
        Mode::from_u32(self.mode).ok_or(StateError::Mode(self.mode))?;
        let fields: [(&'static str, &[f64]); 7] = [
            ("q", &self.q[..n]),
            ("qd", &self.qd[..n]),
            ("tau", &self.tau[..n]),
            ("wrench", &self.wrench),
            ("tcp_position_m", &self.tcp_position_m),
            ("tcp_orientation_wxyz", &self.tcp_orientation_wxyz),
            ("path_s", core::slice::from_ref(&self.path_s)),
        ];
        for (field, v) in fields {
            if let Some((index, value)) = first_non_finite(v) {
                return Err(StateError::NonFinite { field, index, value });
            }
        }
        let qn = self.tcp_orientation_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (qn - 1.0).abs() > 1e-6 {
            return Err(StateError::Quaternion(qn));
        }
        Ok(())
    }
}
