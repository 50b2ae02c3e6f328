//! The lab: measurements of the cell that need code from both daemons, kept out of the
//! daemons' libraries so that the planner never links the executor (DESIGN.md: the daemons
//! meet only through iceoryx2).
//!
//! - [`attacks`]: the fault-injection suite — hostile clients against a real executor
//!   (`lab attacks`);
//! - [`latency`]: the latency suite — the link against raw iceoryx2, the loop's wake-up
//!   against a bare `clock_nanosleep` loop, compute per cycle, memory (`lab latency`);
//! - [`grid`], [`cell_trials`], [`learn_vs_grid`]: the chapter 7 learner scored against a
//!   dense grid of simulated process trials (`lab learn-vs-grid`, `lab try-point`), the
//!   trials run by the planner's move runner on the offline cell ([`offline_target`]).

pub mod attacks;
pub mod cell_trials;
pub mod grid;
pub mod latency;
pub mod learn_vs_grid;
pub mod offline_target;
