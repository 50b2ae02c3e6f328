//! The executor: takes trajectories from the planner and plays them at a fixed rate into a
//! robot driver.
//!
//! ```text
//!  iceoryx2 ──► ingest (validate, prepare) ──► loop @1 kHz: interpolate ─► control law ─► driver
//!                                                      │  supervisor (limits, force, stale owner)
//!  iceoryx2 ◄── telemetry (state, events, feedback) ◄──┘  samples and events through lock-free queues
//! ```
//!
//! The front door: [`run_daemon`] / [`main_from`] (the daemon and its command line),
//! [`ExecutorConfig`], [`OfflineCell`] (the same cycle in the caller's process), and the
//! [`RobotDriver`] trait a real robot implements (docs/DRIVERS.md; [`driver::conformance`]
//! checks one). The rooms behind it, public for driver authors, tests and the lab:
//!
//! - [`config`]: the executor's settings file, typed and checked;
//! - [`control`]: the impedance law over any driver (torque, admittance, pass-through);
//! - [`controller`]: one control cycle: inputs, interpolation, supervision, command, events;
//! - [`daemon`]: the threads (loop, ingest, telemetry), their start-up and shutdown;
//! - [`driver`]: the [`RobotDriver`] trait, the simulator and the conformance suite;
//! - [`offline`]: the simulated cell stepped in this process on a virtual clock, as fast as
//!   the CPU goes (dense grids of process trials), speaking the daemon's wire messages;
//! - [`patches`]: simulated process trials: a fresh patch of the part per trial, measured
//!   after it off the loop (sanding roughness and burn, scrubbing cleanliness and damage);
//! - [`interpolator`]: the running trajectory at the loop's time; start policies, the queue,
//!   blending, stops;
//! - [`rt`]: clock, absolute-deadline sleep, SCHED_FIFO, pinning, mlockall (the only unsafe code);
//! - [`safety`]: the supervisor (tolerances, force, overruns, stale planner);
//! - [`timing`]: absolute deadlines, re-anchoring after overruns, the overrun budget;
//! - [`ingest`]: iceoryx2 subscribers, the one-pass check and preparation off the loop, its
//!   wake-up (public for the latency suite, which measures it);
//! - [`cell_lock`]: one executor per cell, by an advisory lock taken at start-up;
//! - [`cli`]: the command line.
//!
//! Private: `telemetry` (histograms, publishing, the status line; its pure part is shared with
//! the offline cell), `dry_run` (`executor dry-run`).

#![deny(unsafe_code)]

pub mod cell_lock;
pub mod cli;
pub mod config;
pub mod control;
pub mod controller;
pub mod daemon;
pub mod driver;
mod dry_run;
pub mod ingest;
pub mod interpolator;
pub mod offline;
pub mod patches;
pub mod rt;
pub mod safety;
mod telemetry;
pub mod timing;

pub use cli::{main_from, run_daemon};
pub use config::{ConfigError, ExecutorConfig};
pub use daemon::{DaemonOptions, DaemonReport, StartError};
pub use driver::RobotDriver;
pub use offline::{OfflineCell, OfflineError, Wire};
pub use telemetry::TimingReport;
