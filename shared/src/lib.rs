//! Shared foundation of the finishing cell: robot models and kinematics, inverse kinematics,
//! B-splines, and the messages on the wire.
//!
//! ```text
//!  planner ──Trajectory, ProcessParams──► iceoryx2 ──► executor ──► RobotDriver (sim | real)
//!     ▲                                                     │
//!     └──────────── Feedback, RobotState ◄── iceoryx2 ◄─────┘
//! ```
//!
//! - [`kinematics`]: URDF → [`kinematics::RobotModel`] → [`kinematics::Chain`] (FK and
//!   Jacobians without allocation) and [`kinematics::Ensemble`] (several robots and objects in
//!   one tree, relative poses and Jacobians).
//! - [`ik`]: damped least-squares IK with joint limits, restarts and the pose-match variants of
//!   the dissertation's eq 4.12–4.16, for one chain or relative constraints across an ensemble.
//! - [`spline`]: clamped B-splines over s ∈ [0, 1], multi-segment splines, least-squares fits
//!   and time scalings s(t).
//! - [`embedded`]: the default job, cell and robots compiled in, and relative file lookup.
//! - [`config`]: the cell (robots, attachments, mounts, home) from TOML.
//! - [`ipc`]: the iceoryx2 services between the daemons, their QoS and settings.
//! - [`msg`]: `#[repr(C)]` zero-copy payloads with versioned type names and validation.
//! - [`clock`]: CLOCK_MONOTONIC in ns, the time base of message headers and timed starts.
//! - [`host`]: the machine and peak memory, for benchmark reports.
//! - [`process`]: the finishing processes by name ([`process::ProcessKind`]).
//!
//! This crate does no I/O beyond reading robot files and never spawns threads.

#![deny(unsafe_code)]

pub mod clock;
pub mod config;
pub mod embedded;
pub mod host;
pub mod ik;
pub mod ipc;
pub mod kinematics;
#[cfg(feature = "logging")]
pub mod logging;
pub mod math;
// The only `unsafe` in this crate is what `#[derive(ZeroCopySend)]` expands to.
#[allow(unsafe_code)]
pub mod msg;
pub mod process;
pub mod spline;
