//! The daemons' logs: `tracing` events from the non-real-time threads, formatted with a
//! timestamp, level and thread name, filtered by `RUST_LOG` (default `info`), written to
//! stderr or appended to a file. The real-time loop never logs: it hands `Copy` events to a
//! helper thread, which logs them.

use std::path::Path;

/// Installs the process's subscriber: to `file` when given (appending; created with its
/// folder), else to stderr. Call once, early in `main`; a second call is a no-op.
pub fn init(file: Option<&Path>) -> std::io::Result<()> {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_thread_names(true).with_target(false);
    match file {
        Some(p) => {
            if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(d)?;
            }
            let f = std::fs::OpenOptions::new().create(true).append(true).open(p)?;
            let _ = builder.with_ansi(false).with_writer(std::sync::Mutex::new(f)).try_init();
        }
        None => {
            let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
            let _ = builder.with_ansi(tty).with_writer(std::io::stderr).try_init();
        }
    }
    Ok(())
}
