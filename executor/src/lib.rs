//! The executor: takes trajectories from the planner and plays them at a fixed rate into a
//! robot driver.
//!
//! - [`cli`]: the daemon's command line (also used by `planner` to start one);
//! - [`config`]: the executor's settings file;
//! - [`control`]: the impedance law over any driver (torque, admittance, pass-through);
//! - [`controller`]: one control cycle: inputs, interpolation, supervision, command, events;
//! - [`daemon`]: the threads (loop, ingest, telemetry) and their shutdown;
//! - [`driver`]: the [`driver::RobotDriver`] trait, the simulator and the conformance suite;
//! - [`ingest`]: iceoryx2 subscribers, validation and preparation off the loop;
//! - [`offline`]: the simulated cell stepped in this process on a virtual clock, as fast as
//!   the CPU goes (dense grids of process trials);
//! - [`patches`]: simulated process trials: a fresh patch of the part per trial, measured
//!   after it off the loop (sanding roughness and burn, scrubbing cleanliness and damage);
//! - [`interpolator`]: the active trajectory at the loop's time; start policies, blending, stops;
//! - [`rt`]: clock, absolute-deadline sleep, SCHED_FIFO, pinning, mlockall (the only unsafe code);
//! - [`safety`]: the supervisor (tolerances, force, overruns, stale planner);
//! - [`telemetry`]: histograms, RobotState/events/feedback publishing, status line;
//! - [`timing`]: absolute deadlines, re-anchoring after overruns, the overrun budget;
//! - [`dry_run`]: validate a trajectory against a cell and interpolate it at the loop rate.

#![deny(unsafe_code)]

pub mod cli;
pub mod config;
pub mod control;
pub mod controller;
pub mod daemon;
pub mod driver;
pub mod dry_run;
pub mod ingest;
pub mod interpolator;
pub mod offline;
pub mod patches;
pub mod rt;
pub mod safety;
pub mod telemetry;
pub mod timing;
