//! The planner's log: `tracing` to stderr (`RUST_LOG` filters; default `info`). Progress lines
//! for the user are not logs and are printed as they are.

/// Installs the subscriber (once).
pub fn init_stderr() {
    let _ = shared::logging::init(None);
}
