//! The experiment file: every experiment appended as one JSON line the moment it completes
//! (written, flushed and synced before the next experiment starts), so a crash or a kill
//! loses nothing that was measured. A restarted learner reads it back and replays it.
//!
//! Format (JSON Lines):
//!
//! ```text
//! {"kind":"spec","version":1,"spec":{"lower":[..],"upper":[..],"n_constraints":k,"budget":N,"seed":s}}
//! {"kind":"experiment","index":0,"phase":"design","point":[..],"f":..,"g":[..],"feasible":true,"resolution":0.5,"unix_time_s":..}
//! ```
//!
//! On opening an existing file the spec must match (bounds, constraint count, seed; the
//! budget may differ — resuming with a larger budget continues the run). Each record is one
//! write, its newline included. A last record cut short by a crash is dropped (the file
//! truncated to the last complete line), a whole last record without its newline gets it —
//! both reported with the byte offset; any other unreadable line is an error that names the
//! line and its byte offset. `--fresh` moves the file aside to `FILE.old` (then `.old.1`,
//! `.old.2`, …), never over an earlier backup.
//!
//! Owns: the file format. Does not know the algorithm.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::learner::{Experiment, Phase};
use super::{LearnError, Spec};

/// Format version written in the header line.
pub const VERSION: u32 = 1;

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum Line {
    Spec { version: u32, spec: Spec },
    Experiment(ExperimentLine),
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentLine {
    index: usize,
    phase: Phase,
    point: Vec<f64>,
    f: f64,
    g: Vec<f64>,
    feasible: bool,
    resolution: f64,
    unix_time_s: f64,
    /// Protocol v2: the experiment could not be run (absent otherwise: v1 lines unchanged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    failed: Option<String>,
}

/// An open experiment file.
#[derive(Debug)]
pub struct Store {
    path: PathBuf,
    file: File,
    count: usize,
}

/// What opening found.
#[derive(Debug)]
pub struct Opened {
    /// The file, ready to append.
    pub store: Store,
    /// Experiments already in it, in order.
    pub experiments: Vec<Experiment>,
    /// A partial last line was dropped.
    pub dropped_partial_line: bool,
    /// What opening repaired, in words with the byte offset (for a warning).
    pub repairs: Vec<String>,
}

fn err(path: &Path, m: impl std::fmt::Display) -> LearnError {
    LearnError::Store(format!("{}: {m}", path.display()))
}

impl Store {
    /// Opens `path` for `spec`: creates it with a header line, or reads the experiments of
    /// an existing one. With `fresh`, an existing file is moved aside to `<path>.old` first.
    pub fn open(path: &Path, spec: &Spec, fresh: bool) -> Result<Opened, LearnError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
        }
        if fresh && path.exists() {
            // Never over an earlier backup: FILE.old, then FILE.old.1, FILE.old.2, ...
            let backup = |k: usize| {
                let mut old = path.as_os_str().to_owned();
                old.push(if k == 0 { ".old".to_string() } else { format!(".old.{k}") });
                std::path::PathBuf::from(old)
            };
            let old = (0..).map(backup).find(|p| !p.exists()).expect("some backup name is free");
            std::fs::rename(path, &old).map_err(|e| err(path, e))?;
        }
        if !path.exists() || std::fs::metadata(path).map(|m| m.len() == 0).unwrap_or(false) {
            let mut file = OpenOptions::new().create(true).write(true).truncate(true).open(path).map_err(|e| err(path, e))?;
            let header = serde_json::to_string(&Line::Spec { version: VERSION, spec: spec.clone() }).map_err(|e| err(path, e))?;
            writeln!(file, "{header}").and_then(|_| file.sync_all()).map_err(|e| err(path, e))?;
            return Ok(Opened {
                store: Store { path: path.to_path_buf(), file, count: 0 },
                experiments: Vec::new(),
                dropped_partial_line: false,
                repairs: Vec::new(),
            });
        }
        let mut file = OpenOptions::new().read(true).write(true).open(path).map_err(|e| err(path, e))?;
        let mut reader = BufReader::new(&mut file);
        let mut experiments = Vec::new();
        let mut good_len = 0u64;
        let mut dropped = false;
        let mut missing_newline = false;
        let mut last_start = 0u64;
        let mut repairs = Vec::new();
        let mut line = String::new();
        let mut number = 0;
        loop {
            line.clear();
            let read = reader.read_line(&mut line).map_err(|e| err(path, e))?;
            if read == 0 {
                break;
            }
            number += 1;
            let complete = line.ends_with('\n');
            let parsed: Result<Line, _> = serde_json::from_str(line.trim_end());
            let parsed = match parsed {
                Ok(p) => {
                    // A whole record whose newline was not written (a kill between the two):
                    // kept, and its newline added below, so the next append starts a line.
                    missing_newline = !complete;
                    last_start = good_len;
                    p
                }
                Err(_) if !complete => {
                    repairs.push(format!(
                        "dropped an incomplete last record at byte {good_len} ({} bytes; a crash during a write)",
                        read
                    ));
                    dropped = true;
                    break;
                }
                Err(e) => return Err(err(path, format!("line {number} (byte {good_len}) is not a valid record: {e}"))),
            };
            match (number, parsed) {
                (1, Line::Spec { version, spec: s }) => {
                    if version != VERSION {
                        return Err(err(path, format!("format version {version}, this learner reads {VERSION}")));
                    }
                    check_same(path, &s, spec)?;
                }
                (1, Line::Experiment(_)) => return Err(err(path, "line 1 must be the spec header")),
                (_, Line::Spec { .. }) => return Err(err(path, format!("line {number}: a second spec header"))),
                (_, Line::Experiment(e)) => {
                    if e.index != experiments.len() {
                        return Err(err(
                            path,
                            format!("line {number}: experiment index {} where {} was expected", e.index, experiments.len()),
                        ));
                    }
                    let g_len = if e.failed.is_some() { 0 } else { spec.n_constraints };
                    if e.point.len() != spec.dim() || e.g.len() != g_len {
                        return Err(err(path, format!("line {number}: point or g has the wrong length for this spec")));
                    }
                    experiments.push(Experiment {
                        index: e.index,
                        phase: e.phase,
                        point: e.point,
                        f: e.f,
                        g: e.g,
                        feasible: e.feasible,
                        resolution: e.resolution,
                        failed: e.failed,
                    });
                }
            }
            good_len += read as u64;
        }
        drop(reader);
        if number == 0 {
            return Err(err(path, "empty"));
        }
        if dropped {
            file.set_len(good_len).map_err(|e| err(path, e))?;
        }
        file.seek(SeekFrom::End(0)).map_err(|e| err(path, e))?;
        if missing_newline && !dropped {
            repairs.push(format!("completed the line of the last record, at byte {last_start} (its newline was not written)"));
            file.write_all(b"\n").and_then(|_| file.sync_data()).map_err(|e| err(path, e))?;
        }
        let count = experiments.len();
        Ok(Opened { store: Store { path: path.to_path_buf(), file, count }, experiments, dropped_partial_line: dropped, repairs })
    }

    /// Appends one experiment and syncs it to disk.
    pub fn append(&mut self, e: &Experiment) -> Result<(), LearnError> {
        if e.index != self.count {
            return Err(err(&self.path, format!("experiment {} appended where {} was expected", e.index, self.count)));
        }
        let unix_time_s =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0);
        let line = Line::Experiment(ExperimentLine {
            index: e.index,
            phase: e.phase,
            point: e.point.clone(),
            f: e.f,
            g: e.g.clone(),
            feasible: e.feasible,
            resolution: e.resolution,
            unix_time_s,
            failed: e.failed.clone(),
        });
        let mut text = serde_json::to_string(&line).map_err(|x| err(&self.path, x))?;
        // One write per record, newline included: a kill cannot split a record from its
        // newline (a torn write is repaired on open).
        text.push('\n');
        self.file.write_all(text.as_bytes()).and_then(|_| self.file.sync_data()).map_err(|x| err(&self.path, x))?;
        self.count += 1;
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Experiments in the file.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether the file holds no experiment yet.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

fn check_same(path: &Path, stored: &Spec, spec: &Spec) -> Result<(), LearnError> {
    let differs = |field: &str, a: String, b: String| {
        Err(err(
            path,
            format!(
                "was written for a different problem: `{field}` is {a} in the file and {b} now (use a new file, or --fresh to start over)"
            ),
        ))
    };
    if stored.lower != spec.lower {
        return differs("lower", format!("{:?}", stored.lower), format!("{:?}", spec.lower));
    }
    if stored.upper != spec.upper {
        return differs("upper", format!("{:?}", stored.upper), format!("{:?}", spec.upper));
    }
    if stored.n_constraints != spec.n_constraints {
        return differs("n_constraints", stored.n_constraints.to_string(), spec.n_constraints.to_string());
    }
    if stored.seed != spec.seed {
        return differs("seed", stored.seed.to_string(), spec.seed.to_string());
    }
    if stored.names != spec.names {
        return differs("names", format!("{:?}", stored.names), format!("{:?}", spec.names));
    }
    if stored.noise != spec.noise {
        return differs("noise", format!("{:?}", stored.noise), format!("{:?}", spec.noise));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Spec {
        Spec { lower: vec![0.0, -1.0], upper: vec![1.0, 1.0], n_constraints: 2, budget: 10, seed: 4, ..Default::default() }
    }

    fn exp(i: usize) -> Experiment {
        Experiment {
            index: i,
            phase: Phase::Design,
            point: vec![0.1 * i as f64, -0.3],
            f: 1.0 / 3.0 + i as f64,
            g: vec![0.1, -2.0e-7],
            feasible: false,
            resolution: 0.5,
            failed: None,
        }
    }

    #[test]
    fn round_trip_and_partial_line() {
        let dir = std::env::temp_dir().join(format!("learn_store_{}", std::process::id()));
        let path = dir.join("e.jsonl");
        let _ = std::fs::remove_file(&path);
        let mut o = Store::open(&path, &spec(), false).unwrap();
        assert!(o.experiments.is_empty());
        for i in 0..3 {
            o.store.append(&exp(i)).unwrap();
        }
        drop(o);
        // A crash in the middle of a write leaves half a line.
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(b"{\"kind\":\"experiment\",\"ind").unwrap();
        let mut o = Store::open(&path, &spec(), false).unwrap();
        assert!(o.dropped_partial_line);
        assert_eq!(o.experiments, vec![exp(0), exp(1), exp(2)]); // bit-exact floats
        o.store.append(&exp(3)).unwrap();
        drop(o);
        let o = Store::open(&path, &Spec { budget: 50, ..spec() }, false).unwrap();
        assert_eq!(o.experiments.len(), 4);
        assert!(!o.dropped_partial_line);
        // Another problem is refused, naming the field.
        let e = Store::open(&path, &Spec { seed: 5, ..spec() }, false).unwrap_err();
        assert!(e.to_string().contains("`seed` is 4 in the file and 5 now"), "{e}");
        // --fresh keeps the old file aside, and twice keeps both (regression: planner
        // issue 12, item 9, the second --fresh overwrote the first backup).
        let o = Store::open(&path, &spec(), true).unwrap();
        assert!(o.experiments.is_empty());
        assert!(dir.join("e.jsonl.old").exists());
        let first = std::fs::read(dir.join("e.jsonl.old")).unwrap();
        let o = Store::open(&path, &spec(), true).unwrap();
        drop(o);
        assert_eq!(std::fs::read(dir.join("e.jsonl.old")).unwrap(), first, "the first backup is untouched");
        assert!(dir.join("e.jsonl.old.1").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_record_whose_newline_was_not_written_is_kept_and_its_line_completed() {
        // Regression (planner issue 12, item 9): a kill between the record and its newline
        // left the next run appending onto the same line, and the run after refused the file.
        let dir = std::env::temp_dir().join(format!("learn_store_nl_{}", std::process::id()));
        let path = dir.join("e.jsonl");
        let _ = std::fs::remove_dir_all(&dir);
        let mut o = Store::open(&path, &spec(), false).unwrap();
        o.store.append(&exp(0)).unwrap();
        drop(o);
        // The record of experiment 1 without its newline, as a torn two-write append left it.
        let whole = std::fs::read_to_string(&path).unwrap();
        let mut o = Store::open(&path, &spec(), false).unwrap();
        o.store.append(&exp(1)).unwrap();
        drop(o);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.trim_end_matches('\n')).unwrap();
        let mut o = Store::open(&path, &spec(), false).unwrap();
        assert_eq!(o.experiments, vec![exp(0), exp(1)]);
        assert!(!o.dropped_partial_line);
        assert_eq!(o.repairs.len(), 1, "{:?}", o.repairs);
        assert!(o.repairs[0].contains(&format!("byte {}", whole.len())), "{:?}", o.repairs);
        o.store.append(&exp(2)).unwrap();
        drop(o);
        // The run after reads all three.
        let o = Store::open(&path, &spec(), false).unwrap();
        assert_eq!(o.experiments, vec![exp(0), exp(1), exp(2)]);
        assert!(o.repairs.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn corrupt_line_is_named() {
        let dir = std::env::temp_dir().join(format!("learn_store_bad_{}", std::process::id()));
        let path = dir.join("e.jsonl");
        let _ = std::fs::remove_dir_all(&dir);
        let mut o = Store::open(&path, &spec(), false).unwrap();
        o.store.append(&exp(0)).unwrap();
        drop(o);
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(b"garbage\n").unwrap();
        let e = Store::open(&path, &spec(), false).unwrap_err();
        assert!(e.to_string().contains("line 3 (byte ") && e.to_string().contains("is not a valid record"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
