//! `executor`: plays trajectories into a robot driver at a fixed rate (`executor --help`; the
//! command line is [`executor::cli`]).
//!
//! With no arguments it runs the daemon on the embedded default cell with the simulated
//! driver, until SIGINT/SIGTERM.

fn main() -> std::process::ExitCode {
    executor::cli::main_from("executor", std::env::args_os())
}
