//! The planner: turns jobs into joint trajectories for the executor, learns process
//! parameters on the cell, and the tools to debug robots.
//!
//! ```text
//!  job file ─► job ─► pathcon (ch 4), the raster planner, free moves ─► link ─► executor
//!               ▲                                                        │
//!               └──── learn (ch 7) ◄── trial measurements ◄── feedback ◄─┘
//! ```
//!
//! Rooms (each a front door with a few entry points):
//! - [`job`]: finishing jobs — the job file, the raster run, learning sessions on the cell,
//!   trials, reports; the only room that knows the whole pipeline;
//! - [`pathcon`]: path-constrained trajectories for the whole cell (chapter 4);
//! - [`collision`]: the collision world (URDF geometry, obstacles, sphere sets);
//! - [`learn`]: learning from few experiments (chapter 7: GP surrogates, probability of
//!   optimality, ask/tell protocol, TP1–TP16 benchmark) — the method only;
//! - [`link`]: the iceoryx2 side — publishing moves and parameters, the move-sequence runner,
//!   reaching or starting an executor;
//! - [`trajectory`]: the one joint trajectory every planner makes (file and wire at the edges);
//! - [`path`]: workspace paths c(s) ⊂ SE(3) (eq 4.1);
//! - [`cli`]: the command line (parsing, dispatch, exit codes) and the JSON tools.
//!
//! The planner never links the executor: the two daemons meet only through iceoryx2.

#![forbid(unsafe_code)]

pub mod cli;
pub mod collision;
pub mod files;
pub mod job;
pub mod learn;
pub mod link;
mod logging;
pub mod p2p;
pub mod path;
pub mod pathcon;
pub mod trajectory;
