//! `cell`: the whole finishing cell in one binary — the planner's command line, and the
//! executor daemon it starts as a separate OS process of this same binary
//! (`cell __executor ...`) when none is running. `cargo run --release` runs the main job.
//!
//! Why a binary of its own: the planner and the executor are separate crates that never link
//! each other (the daemons meet only through iceoryx2), yet a newcomer's one command must be
//! able to start both; this thin crate depends on both and nothing else does. The `planner`
//! binary instead starts the `executor` binary next to it.

use std::process::ExitCode;

fn main() -> ExitCode {
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    if argv.get(1).and_then(|a| a.to_str()) == Some("__executor") {
        let rest = std::iter::once(std::ffi::OsString::from("executor")).chain(argv[2..].iter().cloned());
        return executor::cli::main_from("cell __executor", rest);
    }
    planner::cli::main_from("cell", argv, planner::link::ExecutorLauncher::this_binary("__executor"))
}
