//! `planner learn`: the learner's command-line modes.
//!
//! - `--ask-tell --spec SPEC.json [--store FILE] [--fresh]`: the line protocol of
//!   [`crate::learn::asktell`] on stdin/stdout;
//! - `--bench [--problems TP1,TP3] [--seeds 10] [--threads N] [--out out/learn]`: TP1–TP16
//!   against random search and a grid ([`crate::learn::bench`]), written to
//!   `OUT/bench.json` and `OUT/bench.md`;
//! - `--closed-loop sanding|scrubbing [--job FILE]`: a learning session on the cell
//!   ([`crate::job::session`]).
//!
//! The learner against a dense grid of simulated trials is the lab's
//! (`cargo run --release -p cell-lab -- learn-vs-grid`): it needs the process physics, which
//! the planner does not link.

use std::path::Path;

use super::{CliError, write_atomic};
use crate::learn::{Settings, asktell, bench};

/// Runs the ask/tell protocol on this process' stdin/stdout.
pub fn ask_tell(spec: &Path, store: Option<&Path>, fresh: bool, settings: Settings) -> Result<(), CliError> {
    let s = asktell::read_spec(spec).map_err(|e| CliError::bad(e.to_string()))?;
    let store = store.map(Path::to_path_buf).unwrap_or_else(|| asktell::default_store(spec));
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    asktell::run(s, &store, fresh, settings, stdin, stdout, &mut std::io::stderr())
        .map(|_| ())
        .map_err(|e| CliError::bad(format!("learn: {e} (experiments so far are kept in {})", store.display())))
}

/// Runs the TP benchmark and writes its report.
pub fn run_bench(
    problems: &[String],
    seeds: usize,
    threads: Option<usize>,
    out: &Path,
    settings: &Settings,
) -> Result<String, CliError> {
    if seeds == 0 {
        return Err(CliError::bad("--seeds must be at least 1"));
    }
    let threads = threads.unwrap_or_else(crate::learn::cores);
    let report = bench::run_bench(problems, seeds, threads, settings, &|line| eprintln!("{line}"))
        .map_err(|e| CliError::bad(e.to_string()))?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| CliError::bad(e.to_string()))?;
    let md = bench::markdown(&report);
    write_atomic(&out.join("bench.json"), &json)?;
    write_atomic(&out.join("bench.md"), &md)?;
    Ok(md)
}
