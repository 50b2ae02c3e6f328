//! The robot driver interface: what the executor's loop needs from any robot, simulated or
//! real, and nothing more.
//!
//! Lifecycle calls (`activate`, `deactivate`) run outside the real-time loop and may allocate,
//! block or log. `read` and `write` run inside it, once per cycle each: they must return in
//! microseconds, never allocate, lock, log or block, and report trouble as a `Copy`
//! [`DriverFault`]. A driver declares what it can take ([`Capabilities`]); the control law
//! adapts (joint torque → impedance as torque, joint position → impedance as admittance,
//! native Cartesian impedance → pass-through). docs/DRIVERS.md explains how to write one;
//! [`conformance`] checks one.

pub mod conformance;
pub mod sim;

use shared::math::{MAX_DOF, Pose};

/// What a driver accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Capabilities {
    /// Joint position set points (e.g. UR RTDE servoJ, KUKA FRI position mode).
    pub joint_position: bool,
    /// Joint velocity set points.
    pub joint_velocity: bool,
    /// Joint torques (e.g. Franka FCI torque control).
    pub joint_torque: bool,
    /// Native Cartesian impedance with stiffness, damping and a wrench overlay (KUKA iiwa FRI).
    pub cartesian_impedance: bool,
    /// Whether `JointState::wrench` holds a measured tool wrench.
    pub wrench_sensor: bool,
}

/// Static facts about a driver, known after construction.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverInfo {
    /// Human-readable name ("sim", "ur-rtde", ...).
    pub name: String,
    /// Joint names in the driver's order.
    pub joints: Vec<String>,
    /// What it accepts.
    pub capabilities: Capabilities,
}

/// Measured state, written by `read`. Fixed capacity; `n` entries are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Joints in use.
    pub n: usize,
    /// Positions (rad or m).
    pub q: [f64; MAX_DOF],
    /// Velocities.
    pub qd: [f64; MAX_DOF],
    /// Joint torques / forces (measured or commanded, as the driver knows them).
    pub tau: [f64; MAX_DOF],
    /// Wrench the environment exerts on the tool, in the tool frame (N ×3, N·m ×3); zeros
    /// without a sensor.
    pub wrench: [f64; 6],
}

impl JointState {
    /// All zeros for `n` joints.
    pub const fn zeros(n: usize) -> JointState {
        JointState { n, q: [0.0; MAX_DOF], qd: [0.0; MAX_DOF], tau: [0.0; MAX_DOF], wrench: [0.0; 6] }
    }
}

/// How a [`JointCommand`] is meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandMode {
    /// Track `q` (with `qd` as velocity feed-forward).
    Position,
    /// Track `qd`.
    Velocity,
    /// Apply `tau`.
    Torque,
    /// Native Cartesian impedance: `cartesian` holds the set point and gains; `q` is the
    /// joint-space reference the driver may use for its null space.
    CartesianImpedance,
}

/// A Cartesian impedance set point for drivers that do impedance themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianCommand {
    /// Desired tool pose in the robot base frame.
    pub pose: Pose,
    /// Stiffness (N/m ×3, N·m/rad ×3), tool frame.
    pub stiffness: [f64; 6],
    /// Damping (N·s/m ×3, N·m·s/rad ×3), tool frame.
    pub damping: [f64; 6],
    /// Wrench overlay the robot applies (tool frame).
    pub wrench: [f64; 6],
}

/// One cycle's command, written by the control law. Fixed capacity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommand {
    /// How to read it.
    pub mode: CommandMode,
    /// Joints in use.
    pub n: usize,
    /// Position set points.
    pub q: [f64; MAX_DOF],
    /// Velocity set points / feed-forward.
    pub qd: [f64; MAX_DOF],
    /// Acceleration feed-forward.
    pub qdd: [f64; MAX_DOF],
    /// Torques (torque mode) or torque feed-forward.
    pub tau: [f64; MAX_DOF],
    /// Cartesian set point (CartesianImpedance mode).
    pub cartesian: CartesianCommand,
}

impl JointCommand {
    /// Hold `q` in position mode.
    pub fn hold(n: usize, q: &[f64]) -> JointCommand {
        let mut c = JointCommand {
            mode: CommandMode::Position,
            n,
            q: [0.0; MAX_DOF],
            qd: [0.0; MAX_DOF],
            qdd: [0.0; MAX_DOF],
            tau: [0.0; MAX_DOF],
            cartesian: CartesianCommand { pose: Pose::identity(), stiffness: [0.0; 6], damping: [0.0; 6], wrench: [0.0; 6] },
        };
        c.q[..n].copy_from_slice(&q[..n]);
        c
    }
}

/// A fault reported from the real-time calls. `Copy`, so building one allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriverFault {
    /// `read`/`write` before `activate` (or after `deactivate`).
    NotActive,
    /// The command's joint count differs from the driver's.
    JointCount {
        /// The driver's joints.
        expected: usize,
        /// The command's.
        got: usize,
    },
    /// A command value is NaN or infinite.
    NonFinite {
        /// Joint index.
        joint: usize,
    },
    /// The command mode is not among the driver's capabilities.
    Unsupported(CommandMode),
    /// The robot stopped itself (protective stop, E-stop, limit).
    RobotStopped,
    /// Communication with the robot was lost.
    CommunicationLost,
}

impl core::fmt::Display for DriverFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "DriverFault::{self:?}")
    }
}

impl core::error::Error for DriverFault {}

/// A failure of a lifecycle call (not real-time: may carry text).
#[derive(Debug, Clone, PartialEq)]
pub struct DriverError(pub String);

impl core::fmt::Display for DriverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "driver: {}", self.0)
    }
}

impl core::error::Error for DriverError {}

/// A robot the executor can drive. See the module docs for which calls are real-time.
pub trait RobotDriver {
    /// Names, joints and capabilities.
    fn info(&self) -> &DriverInfo;
    /// Connects and enables the robot; returns its current state. Not real-time.
    fn activate(&mut self) -> Result<JointState, DriverError>;
    /// Reads the measured state at time `t` (s, executor clock). Real-time.
    fn read(&mut self, t: f64, out: &mut JointState) -> Result<(), DriverFault>;
    /// Sends one cycle's command at time `t`. Real-time.
    fn write(&mut self, t: f64, cmd: &JointCommand) -> Result<(), DriverFault>;
    /// Stops commanding and releases the robot. Idempotent. Not real-time.
    fn deactivate(&mut self) -> Result<(), DriverError>;
    /// The process parameters in force changed, at time `t` (e.g. a real driver sets its
    /// spindle speed from `tool_rpm`; the simulator starts or ends a trial on its process
    /// patch). Real-time: must not block or allocate. Default: nothing to do.
    fn process_params(&mut self, _t: f64, _params: &shared::msg::ProcessParams) {}
}
