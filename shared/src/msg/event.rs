//! Executor → planner events (accepted, rejected with a reason, started, finished, cancelled,
//! faults, stops, planner liveness) and planner → executor heartbeats.
//!
//! The life of a trajectory: `ACCEPTED` (it runs or waits in the queue; `value` = moves now
//! waiting behind the running one, `limit` = the queue depth, so a sender knows how many more
//! it may send) or `REJECTED` (never runs); then `STARTED` (with `PARAMS_APPLIED` in the same
//! cycle when it carried parameters; that event's `trajectory_id` names it) and `FINISHED`,
//! or `CANCELLED` when a stop, a fault or a blend ends it early or drops it from the queue:
//! every accepted trajectory ends in exactly one of `FINISHED`, `CANCELLED`, or `REJECTED`
//! (a timed start that could not start).

use super::Header;

/// Event kinds ([`ExecutorEvent::kind`]).
pub mod kind {
    /// A trajectory was accepted; `value` = trajectories waiting behind the running one
    /// after it, `limit` = the queue depth (`[start] queue_depth`).
    pub const ACCEPTED: u32 = 1;
    /// A trajectory was rejected; `code` says why, `joint`/`value`/`limit` give detail.
    pub const REJECTED: u32 = 2;
    /// A trajectory started moving.
    pub const STARTED: u32 = 3;
    /// A trajectory ended normally.
    pub const FINISHED: u32 = 4;
    /// Process parameters of `trial_id` are in force; `trajectory_id` is the move that carried
    /// them (0: a `ProcessParams` message).
    pub const PARAMS_APPLIED: u32 = 5;
    /// A fault stopped the motion; `code` says which.
    pub const FAULT: u32 = 6;
    /// The robot came to rest after a stop.
    pub const STOPPED: u32 = 7;
    /// The lease holder's heartbeat was lost: its lease ended (`header.owner` names it).
    /// What it had queued or timed is cancelled, what runs is stopped or finished by
    /// `safety.stale_policy`.
    pub const PLANNER_STALE: u32 = 8;
    /// A client took the cell's free lease with its heartbeat (`header.owner` is its lease
    /// id, `value` its process id): from now on only its trajectories and parameters are
    /// taken.
    pub const LEASE_GRANTED: u32 = 9;
    /// The executor started (its loop is running); `value` is the loop rate (Hz).
    pub const ONLINE: u32 = 10;
    /// The executor is shutting down.
    pub const OFFLINE: u32 = 11;
    /// An accepted trajectory will not run to its end: a stop, a fault or a blend ended it
    /// while it ran (`value` = 1) or dropped it from the queue before it started (`value` =
    /// 0). `code` is the reason: [`super::code::STOP_REQUESTED`], the fault's code, or
    /// [`super::code::REPLACED`].
    pub const CANCELLED: u32 = 12;
    /// The lease holder gave the lease up (a heartbeat with [`super::Heartbeat::RELEASE`];
    /// `header.owner` names it): handled as its silence would be, at once.
    pub const LEASE_RELEASED: u32 = 13;
    /// Highest kind defined.
    pub const MAX: u32 = 13;
}

/// Reason codes ([`ExecutorEvent::code`]) for rejections and faults.
pub mod code {
    /// No detail.
    pub const NONE: u32 = 0;
    /// The message failed validation (`value`: the `TrajectoryError` discriminant).
    pub const INVALID: u32 = 1;
    /// A joint limit would be broken (`joint`, `value` = bound, `limit`).
    pub const LIMIT: u32 = 2;
    /// A joint name is not one of the executor's.
    pub const UNKNOWN_JOINT: u32 = 3;
    /// Busy: another trajectory runs (use queued or blend).
    pub const BUSY: u32 = 4;
    /// Too many trajectories waiting (`value` = waiting, `limit` = the queue depth; `value` <
    /// `limit`: a timed start, which waits alone, is involved; both 0: the executor's inbox
    /// overflowed).
    pub const QUEUE_FULL: u32 = 5;
    /// The start does not match the current state (`joint`, `value` = error, `limit` = tol).
    pub const START_MISMATCH: u32 = 6;
    /// Start velocity does not continue the previous trajectory (`joint`, `value`).
    pub const VELOCITY_MISMATCH: u32 = 7;
    /// The blend would be too fast (`joint`, `value`, `limit`).
    pub const BLEND_TOO_FAST: u32 = 8;
    /// The start time has passed.
    pub const START_TIME_PASSED: u32 = 9;
    /// Stopping or faulted.
    pub const NOT_READY: u32 = 10;
    /// A joint acceleration limit would be broken (`joint`, `value` = peak, `limit`; the
    /// value is ∞ where the velocity jumps).
    pub const ACCELERATION_LIMIT: u32 = 11;
    /// The duration is outside the executor's bounds (`value` = duration (s), `limit` = the
    /// bound it breaks: `[limits] min_duration_s` if `value` is below it, else
    /// `max_duration_s`).
    pub const DURATION: u32 = 12;
    /// The blend would accelerate a joint beyond its limit (`joint`, `value` = bound on the
    /// blended command's |q̈|, `limit`).
    pub const BLEND_TOO_HARD: u32 = 13;
    /// Not from the lease holder: a trajectory or parameters from a client that does not
    /// hold the cell's lease (`value` = 1: another client holds it; 0: nobody does — the
    /// sender has not announced itself with heartbeats, or its lease ended).
    pub const NOT_OWNER: u32 = 15;
    /// Fault: tracking error (`joint`, `value`).
    pub const PATH_DEVIATION: u32 = 20;
    /// Fault: goal missed (`joint`, `value`).
    pub const GOAL_MISSED: u32 = 21;
    /// Fault: force limit (`value` = force).
    pub const FORCE_LIMIT: u32 = 22;
    /// Fault: overrun budget exceeded (`value` = overruns).
    pub const OVERRUNS: u32 = 23;
    /// Fault: planner heartbeat lost (stop policy).
    pub const STALE_PLANNER: u32 = 24;
    /// Fault: the driver failed.
    pub const DRIVER: u32 = 25;
    /// A stop was requested.
    pub const STOP_REQUESTED: u32 = 26;
    /// Cancelled: a blend replaced the trajectory (or the queue it waited in).
    pub const REPLACED: u32 = 27;
    /// Fault: the set point or command was not finite (`joint`); the last finite one was
    /// kept and the motion stopped.
    pub const NON_FINITE: u32 = 28;
}

crate::wire_struct! {
#[wire_name = "finishing_cell::ExecutorEvent/v4"]
/// An event of the executor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct ExecutorEvent {
    /// Header (`trajectory_id`, `trial_id` where they apply).
    pub header: Header,
    /// One of [`kind`].
    pub kind: u32,
    /// One of [`code`].
    pub code: u32,
    /// Joint index the reason is about (u32::MAX: none).
    pub joint: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// A value the reason is about (error, bound, force, ...).
    pub value: f64,
    /// The limit or tolerance it was compared with.
    pub limit: f64,
}
}

/// Why an event message is invalid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventError {
    /// Wrong format version.
    Version(u32),
    /// Unknown kind.
    Kind(u32),
    /// A value is NaN (infinite limits are allowed: "no limit").
    NonFinite,
}

impl core::fmt::Display for EventError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Version(v) => write!(f, "ExecutorEvent format version {v}, expected {}", super::FORMAT_VERSION),
            Self::Kind(k) => write!(f, "ExecutorEvent.kind = {k} is unknown"),
            Self::NonFinite => write!(f, "ExecutorEvent.value is NaN"),
        }
    }
}

impl core::error::Error for EventError {}

impl ExecutorEvent {
    /// Checks version, kind and values.
    pub fn validate(&self) -> Result<(), EventError> {
        self.header.check_version().map_err(EventError::Version)?;
        if self.kind == 0 || self.kind > kind::MAX {
            return Err(EventError::Kind(self.kind));
        }
        if self.value.is_nan() || self.limit.is_nan() {
            return Err(EventError::NonFinite);
        }
        Ok(())
    }

    /// The kind in words (`"rejected"`, `"fault"`, ...).
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            kind::ACCEPTED => "accepted",
            kind::REJECTED => "rejected",
            kind::STARTED => "started",
            kind::FINISHED => "finished",
            kind::PARAMS_APPLIED => "parameters applied",
            kind::FAULT => "fault",
            kind::STOPPED => "stopped",
            kind::PLANNER_STALE => "lease holder's heartbeat lost",
            kind::LEASE_GRANTED => "lease granted",
            kind::LEASE_RELEASED => "lease released",
            kind::ONLINE => "online",
            kind::OFFLINE => "offline",
            kind::CANCELLED => "cancelled",
            _ => "unknown event",
        }
    }

    /// The reason code in words, with the joint named (from `joints`, the receiver's joint
    /// names in the trajectory's order) where there is one.
    ///
    /// ```
    /// use shared::msg::{ExecutorEvent, event_code};
    /// let ev = ExecutorEvent { code: event_code::GOAL_MISSED, joint: 1, value: 0.02, ..Default::default() };
    /// assert_eq!(ev.describe(&["a".into(), "b".into()]), "joint 'b' missed its goal by 0.0200");
    /// ```
    pub fn describe(&self, joints: &[String]) -> String {
        if self.kind == kind::CANCELLED {
            // `value` is whether it had started, not a measure of the reason.
            let reason = match self.code {
                code::STOP_REQUESTED => "a stop was requested",
                code::REPLACED => "a blend replaced it",
                code::PATH_DEVIATION => "a tracking-error fault stopped the motion",
                code::GOAL_MISSED => "a missed-goal fault stopped the motion",
                code::FORCE_LIMIT => "a force-limit fault stopped the motion",
                code::OVERRUNS => "missed deadlines stopped the motion",
                code::STALE_PLANNER => "the planner's heartbeat was lost",
                code::DRIVER => "the robot driver failed",
                code::NON_FINITE => "a non-finite set point stopped the motion",
                _ => "the motion was stopped",
            };
            let when = if self.value > 0.0 { "ended while running" } else { "dropped before it started" };
            return format!("{when}: {reason}");
        }
        let joint = joints.get(self.joint as usize).map_or_else(|| format!("joint {}", self.joint), |n| format!("joint '{n}'"));
        let (value, limit) = (self.value, self.limit);
        match self.code {
            code::NONE => "no detail".into(),
            code::INVALID => "the message failed validation".into(),
            code::LIMIT => format!("{joint} would break its limit: bound {value:.4} vs limit {limit:.4}"),
            code::UNKNOWN_JOINT => format!("trajectory joint {} is not a joint of the executor", self.joint),
            code::BUSY if value > 0.0 => format!("a blend is under way ({value:.3} s left): blend again after it"),
            code::BUSY => "another trajectory is running (use queued or blend)".into(),
            code::QUEUE_FULL if limit > 0.0 && value >= limit => {
                format!(
                    "the queue is full: {value:.0} trajectories wait behind the running one ([start] queue_depth = {limit:.0})"
                )
            }
            code::QUEUE_FULL if limit > 0.0 => {
                format!("a timed start waits alone, and {value:.0} trajectories are waiting (queue depth {limit:.0})")
            }
            code::QUEUE_FULL => "too many trajectories are waiting (the executor's inbox is full)".into(),
            code::START_MISMATCH => format!("{joint} starts {value:.4} away from the robot (tolerance {limit:.4})"),
            code::VELOCITY_MISMATCH => format!("{joint}: start velocity differs by {value:.4} from the previous end"),
            code::BLEND_TOO_FAST => format!("{joint}: the blend would reach {value:.3}, limit {limit:.3}"),
            code::START_TIME_PASSED => "the start time has passed".into(),
            code::NOT_OWNER if value > 0.0 => {
                "another client holds the cell's lease (it passes on when that one releases it or goes quiet)".into()
            }
            code::NOT_OWNER => {
                "the sender does not hold the cell's lease (send heartbeats first and wait for LEASE_GRANTED)".into()
            }
            code::NOT_READY => "the executor is stopping".into(),
            code::ACCELERATION_LIMIT => {
                format!("{joint} would accelerate at {value:.4}, above its acceleration limit {limit:.4}")
            }
            code::DURATION if value < limit => {
                format!("duration {value:e} s is below the shortest accepted, {limit} s ([limits] min_duration_s)")
            }
            code::DURATION => format!("duration {value:e} s is above the longest accepted, {limit} s ([limits] max_duration_s)"),
            code::BLEND_TOO_HARD => format!("{joint}: the blend would accelerate at {value:.3}, limit {limit:.3}"),
            code::NON_FINITE => format!("{joint}: the set point was not finite (the motion was stopped)"),
            code::PATH_DEVIATION => format!("{joint} lagged its command by {value:.4}"),
            code::GOAL_MISSED => format!("{joint} missed its goal by {value:.4}"),
            code::FORCE_LIMIT => format!("force {value:.1} N above the limit"),
            code::OVERRUNS => format!("{value} missed deadlines, over the budget"),
            code::STALE_PLANNER => "the planner's heartbeat was lost".into(),
            code::DRIVER => "the robot driver failed".into(),
            code::STOP_REQUESTED => "a stop was requested".into(),
            code::REPLACED => "a blend replaced it".into(),
            c => format!("code {c}"),
        }
    }
}

crate::wire_struct! {
#[wire_name = "finishing_cell::Heartbeat/v4"]
/// A client is alive and holds, or asks for, the cell's lease (sent periodically; the executor
/// acts on silence). The lease is exclusive: a heartbeat takes it when nobody holds it and
/// keeps it while it arrives within `safety.heartbeat_timeout_s`; another client's heartbeats
/// neither take nor keep it. It ends when its holder goes quiet or sends [`Heartbeat::RELEASE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct Heartbeat {
    /// Header (seq increases).
    pub header: Header,
    /// Sender's process id (reported with the lease, for people).
    pub pid: u32,
    /// [`Heartbeat::RELEASE`] or 0.
    pub flags: u32,
}
}

impl Heartbeat {
    /// Flag: the sender gives its lease up (it is done; nothing it sent may run on).
    pub const RELEASE: u32 = 1;

    /// A heartbeat of the client `owner` (its lease id) from process `pid`.
    pub fn new(header: Header, owner: u64, pid: u32) -> Heartbeat {
        Heartbeat { header: Header { owner, ..header }, pid, flags: 0 }
    }

    /// Whether it gives the lease up.
    pub fn releases(&self) -> bool {
        self.flags & Self::RELEASE != 0
    }

    /// Checks the version.
    pub fn validate(&self) -> Result<(), u32> {
        self.header.check_version()
    }
}
