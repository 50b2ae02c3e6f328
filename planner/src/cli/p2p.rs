//! `planner p2p`: point-to-point planning (chapter 3) on JSON requests.
//!
//! ```text
//! planner p2p --request REQ.json [--out RESULT.json]   one request; paths relative to its folder
//! planner p2p --batch < requests.jsonl > results.jsonl  one request per line, one result per line
//! ```
//! The request and result are the contract of `planner::p2p::request`. In a batch the robot
//! model, meshes, scenes and distance fields are loaded once per distinct file and reused, so
//! microsecond planning is not hidden by start-up; paths are relative to the current folder; a
//! line that is not a request gets an `invalid_request` result (the lines stay aligned).
//! Exit codes: `--request` 0 solved, 1 not solved (no path, timed out, invalid start or goal),
//! 2 the request is unusable; `--batch` 0 unless reading or writing fails.

use std::io::{BufRead, Write};
use std::path::Path;

use super::CliError;
use crate::p2p::{P2pPlanner, P2pResult, PlannerName, Request, Status};

fn to_line(r: &P2pResult) -> String {
    serde_json::to_string(r).expect("a result serialises")
}

/// One request from a file.
pub fn request(path: &str, out: Option<&str>) -> Result<(), CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::bad(format!("{path}: {e}")))?;
    let dir = Path::new(path).parent().map(Path::to_path_buf).unwrap_or_default();
    let mut planner = P2pPlanner::new();
    let result = match Request::from_json(&text) {
        Ok(req) => planner.solve(&req, &dir),
        Err(e) => P2pResult::failed(Status::InvalidRequest, format!("{path}: {e}"), PlannerName::Auto),
    };
    let line = to_line(&result);
    match out {
        Some(o) => std::fs::write(o, format!("{line}\n")).map_err(|e| CliError::failed(format!("{o}: {e}")))?,
        None => println!("{line}"),
    }
    match result.status {
        Status::Solved => Ok(()),
        Status::InvalidRequest => Err(CliError::bad(result.reason)),
        s => Err(CliError::failed(format!("{}: {}", serde_json::to_string(&s).unwrap_or_default(), result.reason))),
    }
}

/// Requests on stdin, one per line; results on stdout, one per line, flushed per line.
pub fn batch() -> Result<(), CliError> {
    let mut planner = P2pPlanner::new();
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    let dir = std::path::PathBuf::new();
    for (k, line) in stdin.lock().lines().enumerate() {
        let line = line.map_err(|e| CliError::bad(format!("stdin line {}: {e}", k + 1)))?;
        if line.trim().is_empty() {
            continue;
        }
        let result = match Request::from_json(&line) {
            Ok(req) => planner.solve(&req, &dir),
            Err(e) => P2pResult::failed(Status::InvalidRequest, format!("line {}: {e}", k + 1), PlannerName::Auto),
        };
        writeln!(w, "{}", to_line(&result)).and_then(|_| w.flush()).map_err(|e| CliError::failed(format!("stdout: {e}")))?;
    }
    Ok(())
}

/// `planner srdf`: the SRDF of the pairs that always touch (module `p2p::scene`).
pub fn srdf(urdf: &str, base: &str, tip: &str, samples: usize) -> Result<String, CliError> {
    let req = Request::from_json(&format!(
        r#"{{"robot": {{"urdf": {}, "base": {}, "tip": {}}}, "start": [], "goal": []}}"#,
        serde_json::to_string(urdf).unwrap_or_default(),
        serde_json::to_string(base).unwrap_or_default(),
        serde_json::to_string(tip).unwrap_or_default()
    ))
    .map_err(|e| CliError::bad(e.to_string()))?;
    let scene = crate::p2p::scene::SceneCache::default()
        .scene_unchecked(&req, Path::new(""))
        .map_err(|e| CliError::bad(e.to_string()))?;
    let pairs = crate::p2p::scene::colliding_pairs(&scene, samples, 1);
    Ok(crate::p2p::scene::srdf_text(scene.chain.robot_name(), &pairs))
}
