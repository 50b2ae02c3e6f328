//! `planner`: plans jobs into joint trajectories, learns process parameters and debugs robot
//! models (`planner --help`; the command line is [`planner::cli`]).
//!
//! With no arguments it runs the main job: learning the process parameters the default job's
//! `[learn]` names (sanding) on the simulated cell, with an executor started as a separate
//! process — the `executor` binary next to this one. (`cargo run --release` builds and runs
//! the `cell` binary, which carries both daemons.)

use std::process::ExitCode;

fn main() -> ExitCode {
    planner::cli::main("planner", planner::link::ExecutorLauncher::sibling("executor"))
}
