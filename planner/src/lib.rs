//! The planner: turns jobs into joint trajectories for the executor, and the tools to debug
//! robots (`planner kin`, `planner ik`).
//!
//! Data flow (`planner run`): a job ([`job`]) names a cell and a task → workspace path
//! ([`path`]) → IK at waypoints over the cell's ensemble → joint B-splines → time scaling →
//! the wire `Trajectory` (validated as the executor will) → files in `out/`.
//!
//! Modules:
//! - [`job`]: job configuration and the raster pipeline;
//! - [`execute`]: running a planned job on the executor (approach, raster in contact, retreat);
//! - [`link`]: the planner's end of the iceoryx2 link;
//! - [`path`]: workspace paths c(s) ⊂ SE(3) (eq 4.1);
//! - [`pathcon`]: path-constrained trajectories for the whole cell (chapter 4: scenario files,
//!   IK seed, successive refinement, dense validation, baselines);
//! - [`collision`]: one collision world for every planner: URDF primitives and meshes,
//!   obstacles, signed distances and sphere sets (chapter 4, eq 4.17, Fig 4.19);
//! - [`learn`]: learning process parameters from few experiments (chapter 7: GP surrogates,
//!   probability of optimality, ask/tell protocol, TP1–TP16 benchmark);
//! - [`cli`]: the `kin` and `ik` JSON tools;

#![forbid(unsafe_code)]

pub mod cli;
pub mod collision;
pub mod execute;
pub mod job;
pub mod learn;
pub mod link;
pub mod path;
pub mod pathcon;
