//! `planner learn`: the learner's command-line modes.
//!
//! - `--ask-tell --spec SPEC.json [--store FILE] [--fresh]`: the line protocol of
//!   the ask/tell protocol (`crate::learn::ask_tell`) on stdin/stdout;
//! - `--bench [--problems TP1,TP3] [--seeds 10] [--threads N] [--out out/learn]`: TP1–TP16
//!   against random search and a grid (`crate::learn::run_bench`), written to
//!   `OUT/bench.json` and `OUT/bench.md`;
//! - `--closed-loop sanding|scrubbing [--job FILE]`: a learning session on the cell
//!   ([`crate::job::run_session`]).
//!
//! The learner against a dense grid of simulated trials is the lab's
//! (`cargo run --release -p cell-lab -- learn-vs-grid`): it needs the process physics, which
//! the planner does not link.

use std::path::Path;

use super::{CliError, write_atomic};
use crate::learn::{self, Settings};

/// Runs the ask/tell protocol on this process' stdin/stdout.
pub fn ask_tell(spec: &Path, store: Option<&Path>, fresh: bool, settings: Settings) -> Result<(), CliError> {
    let s = learn::read_spec(spec).map_err(|e| CliError::bad(e.to_string()))?;
    let store = store.map(Path::to_path_buf).unwrap_or_else(|| learn::default_store(spec));
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    learn::ask_tell(s, &store, fresh, settings, stdin, stdout, &mut std::io::stderr())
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
    let report = learn::run_bench(problems, seeds, threads, settings, &|line| eprintln!("{line}"))
        .map_err(|e| CliError::bad(e.to_string()))?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| CliError::bad(e.to_string()))?;
    let md = learn::bench_markdown(&report);
    write_atomic(&out.join("bench.json"), &json)?;
    write_atomic(&out.join("bench.md"), &md)?;
    Ok(md)
}
