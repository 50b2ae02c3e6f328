//! Messages on the wire between the planner and executor daemons.
//!
//! Every payload is `#[repr(C)]`, `Copy`, pointer-free and of fixed capacity, so iceoryx2 can
//! hand the executor the planner's memory in place. Each type is defined with
//! [`wire_struct!`](crate::wire_struct), which gives it an iceoryx2 type name carrying the
//! version and a fingerprint of its layout (`finishing_cell::Trajectory/v4#<16 hex>`, see
//! [`layout`]): a daemon built with another layout (fields reordered, retyped, renamed, added,
//! even at the same size) fails to open the service with `IncompatibleTypes` instead of
//! misreading bytes. Bump [`FORMAT_VERSION`] and every `/vN` together when a layout changes.
//!
//! Every message has a `validate()` that returns a typed, `Copy` error naming the field and
//! the value; receivers call it before using a sample. Nothing here allocates.
//!
//! Format history: v2 added the process measurement to `Feedback`; v3 lets a `Trajectory`
//! carry the `ProcessParams` of its move (`has_params`, `params`) and adds the `CANCELLED`
//! event kind (queued moves a stop or fault dropped) and the queue's room in `ACCEPTED`; v4
//! gives every message its sender's lease id ([`Header::owner`]: the executor runs motion
//! only for the client holding the cell's lease), a release flag to [`Heartbeat`], the holder
//! to [`RobotState`], and the lease events (`LEASE_GRANTED`, `LEASE_ENDED`, code
//! `NOT_OWNER`).
//!
//! | type | direction | content |
//! |---|---|---|
//! | [`Trajectory`] | planner → executor | joint B-spline (shared knots), duration, time scaling, start policy, the move's process parameters (optional, applied when it starts) |
//! | [`ProcessParams`] | planner → executor | tool speed, normal force, Cartesian stiffness/damping, force oscillation, rpm |
//! | [`Feedback`] | executor → planner | per trial/pass: force statistics, tracking error, Ra before/after, damage, timing |
//! | [`RobotState`] | executor → planner | q, q̇, τ, wrench, TCP pose, mode, fault |
//! | [`ExecutorEvent`] | executor → planner | accepted (with the queue's room) / rejected (with the reason) / started / finished / cancelled by a stop / faults |
//! | [`Heartbeat`] | planner → executor | the client holding (or asking for) the cell's lease is alive; or it gives the lease up |

mod event;
mod feedback;
pub mod layout;
mod params;
mod state;
mod trajectory;

pub use event::{EventError, ExecutorEvent, Heartbeat, code as event_code, kind as event_kind};
pub use feedback::{Feedback, FeedbackError, flags};
pub use params::{ParamsError, ParamsMode, ProcessParams, ProcessParamsFile, mode as params_mode};
pub use state::{Mode, RobotState, StateError};
pub use trajectory::{
    CapacityError, LimitKind, LimitViolation, StartPolicy, Trajectory, TrajectoryError, TrajectoryFile, TrajectoryFileError,
    TrajectoryFileJoint, TrajectoryFileTiming,
};

pub use crate::math::MAX_DOF;

/// Layout version written into every header; matches the `/vN` suffix of the type names.
pub const FORMAT_VERSION: u32 = 4;
/// Control points per joint a [`Trajectory`] can carry.
pub const MAX_CTRL: usize = 512;
/// Knots a [`Trajectory`] can carry (`MAX_CTRL + MAX_DEGREE + 1`).
pub const MAX_KNOTS: usize = MAX_CTRL + crate::spline::MAX_DEGREE + 1;
/// Bytes of a joint name (UTF-8, NUL-padded).
pub const NAME_LEN: usize = 64;

crate::wire_struct! {
#[wire_name = "finishing_cell::Header/v4"]
/// Common header of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct Header {
    /// [`FORMAT_VERSION`] of the sender.
    pub format_version: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Sender's sequence number (per publisher, increasing).
    pub seq: u64,
    /// Sender's CLOCK_MONOTONIC time when the message was filled (ns).
    pub stamp_ns: u64,
    /// Trajectory the message belongs to (0 = none).
    pub trajectory_id: u64,
    /// Learning trial the message belongs to (0 = none).
    pub trial_id: u64,
    /// The sender's lease id: a random, non-zero number a client picks once per run and puts
    /// in every message it sends (0 = none). The executor takes trajectories and parameters
    /// only from the client whose heartbeats hold the cell's lease; in executor → planner
    /// messages it names the client concerned (the holder, in `RobotState`).
    pub owner: u64,
}
}

impl Header {
    /// A header of the current format version.
    pub const fn new(seq: u64, stamp_ns: u64) -> Self {
        Header { format_version: FORMAT_VERSION, reserved: 0, seq, stamp_ns, trajectory_id: 0, trial_id: 0, owner: 0 }
    }

    /// Checks the format version.
    pub fn check_version(&self) -> Result<(), u32> {
        if self.format_version == FORMAT_VERSION { Ok(()) } else { Err(self.format_version) }
    }
}

/// Writes a name into a fixed, NUL-padded field; `Err(len)` if it does not fit.
pub fn write_name(dst: &mut [u8; NAME_LEN], name: &str) -> Result<(), usize> {
    let b = name.as_bytes();
    if b.len() > NAME_LEN || b.contains(&0) {
        return Err(b.len());
    }
    dst.fill(0);
    dst[..b.len()].copy_from_slice(b);
    Ok(())
}

/// Reads a NUL-padded name field; None if it is not UTF-8.
pub fn read_name(src: &[u8; NAME_LEN]) -> Option<&str> {
    let end = src.iter().position(|&c| c == 0).unwrap_or(NAME_LEN);
    core::str::from_utf8(&src[..end]).ok()
}

/// The first non-finite value of a slice, as (index, value).
pub(crate) fn first_non_finite(v: &[f64]) -> Option<(usize, f64)> {
    v.iter().position(|x| !x.is_finite()).map(|i| (i, v[i]))
}
