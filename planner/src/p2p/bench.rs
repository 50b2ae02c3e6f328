//! `planner p2p-bench`: the chapter's tables on our scenarios, in one run.
//!
//! - **Table 3.1**: every planner (auto, CODES3, RRT-Connect, ARA*, BFS) on every confined scenario
//!   (`<suite>/confined/*.json`, sorted by name): planning time, states expanded, execution
//!   time; the medians over `runs` repetitions (time), the first run's counts.
//! - **Table 3.2**: CODES3's ablation M1–M4 on the same scenarios.
//! - **Table 3.3**: CODES3 with a human subgoal (`<name>.subgoal.json`, else the middle
//!   waypoint of `<name>.witness.json`) next to BFS with the same subgoal.
//! - **Open scenes**: every `<suite>/open/*.jsonl` problem with `auto` and RRT-Connect:
//!   median, p95, p99 and max planning time, success rate.
//!
//! Each request's own time limit applies unless `time_limit_s` overrides it. Every planner
//! answers through [`P2pPlanner::solve`], the same path as `planner p2p`, and every solved path
//! is the re-validated one.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::plan::P2pPlanner;
use super::request::{P2pResult, PlannerName, Request, Status};
use super::search::codes3::Codes3Settings;

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The suite folder (`configs/p2p`).
    pub suite: PathBuf,
    /// Repetitions per cell (timing medians).
    pub runs: usize,
    /// Overrides every request's time limit (s).
    pub time_limit_s: Option<f64>,
    /// Skip the ±1° baselines and the ablation (quick look).
    pub quick: bool,
    /// Which tables to run.
    pub tables: Tables,
}

/// The bench's parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Tables {
    /// Everything.
    All,
    /// Tables 3.1–3.3 on the confined scenarios.
    Confined,
    /// The open reaching scenes.
    Open,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

struct Cell {
    status: Status,
    time_s: f64,
    expanded: u64,
    exec_s: f64,
}

/// `runs` solves of `req`, each by a fresh planner whose scene is loaded first (start-up is
/// not planning; a distance field is, so none is kept between runs). A first run that does
/// not solve is not repeated: the search is deterministic and would end the same way.
fn run_cell(make: &dyn Fn() -> P2pPlanner, req: &Request, dir: &Path, runs: usize) -> Cell {
    let mut times = Vec::new();
    let mut first: Option<P2pResult> = None;
    for _ in 0..runs.max(1) {
        let mut planner = make();
        planner.preload(req, dir);
        let r = planner.solve(req, dir);
        times.push(r.planning_time_s);
        let solved = r.status == Status::Solved;
        if first.is_none() {
            first = Some(r);
        }
        if !solved {
            break;
        }
    }
    let r = first.expect("at least one run");
    Cell { status: r.status, time_s: median(&mut times), expanded: r.expanded, exec_s: r.execution_time_s }
}

fn fmt_cell(c: &Cell, what: fn(&Cell) -> String) -> String {
    if c.status == Status::Solved { what(c) } else { "N/S".to_string() }
}

/// A row of Tables 3.1–3.2: the planning times, the states expanded, the execution times.
fn table_row(out: &mut String, name: &str, cells: &[Cell]) {
    let col = |f: fn(&Cell) -> String| cells.iter().map(|c| fmt_cell(c, f)).collect::<Vec<_>>().join(" | ");
    let _ = writeln!(
        out,
        "| {name} | {} | {} | {} |",
        col(|c| format!("{:.4}", c.time_s)),
        col(|c| c.expanded.to_string()),
        col(|c| format!("{:.2}", c.exec_s))
    );
}

fn load_confined(suite: &Path) -> Result<Vec<(String, Request, PathBuf)>, String> {
    let dir = suite.join("confined");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.to_string_lossy();
            p.extension().is_some_and(|x| x == "json") && !name.ends_with(".witness.json") && !name.ends_with(".subgoal.json")
        })
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            let req = Request::from_json(&text).map_err(|e| format!("{}: {e}", p.display()))?;
            let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            Ok((name, req, dir.clone()))
        })
        .collect()
}

/// Runs the benchmark and returns its report (markdown); `progress` gets a line per cell.
pub fn run(opts: &BenchOptions, progress: &mut dyn FnMut(&str)) -> Result<String, String> {
    let mut out = String::new();
    let confined = if opts.tables == Tables::Open { Vec::new() } else { load_confined(&opts.suite)? };
    if opts.tables != Tables::Open {
        confined_tables(opts, &confined, &mut out, progress)?;
    }
    if opts.tables != Tables::Confined {
        open_tables(opts, &mut out, progress)?;
    }
    Ok(out)
}

/// The request with the bench's planner and time limit.
fn with_limit(opts: &BenchOptions, r: &Request, planner: PlannerName) -> Request {
    let mut r = r.clone();
    r.planner = planner;
    if let Some(t) = opts.time_limit_s {
        r.time_limit_s = t;
    }
    r
}

type Confined = Vec<(String, Request, PathBuf)>;

/// Tables 3.1–3.3.
fn confined_tables(
    opts: &BenchOptions,
    confined: &Confined,
    out: &mut String,
    progress: &mut dyn FnMut(&str),
) -> Result<(), String> {
    let with_limit = |r: &Request, p: PlannerName| with_limit(opts, r, p);
    // Table 3.1.
    let planners: Vec<PlannerName> = if opts.quick {
        vec![PlannerName::Auto, PlannerName::Codes3, PlannerName::RrtConnect]
    } else {
        vec![PlannerName::Auto, PlannerName::Codes3, PlannerName::RrtConnect, PlannerName::AraStar, PlannerName::Bfs]
    };
    let names: Vec<&str> = planners.iter().map(|p| p.as_str()).collect();
    let _ = writeln!(*out, "## Confined scenarios (Table 3.1): planning time (s) | states expanded | execution time (s)\n");
    let _ = writeln!(*out, "| scenario | {} | {} | {} |", names.join(" | "), names.join(" | "), names.join(" | "));
    let _ = writeln!(*out, "|---|{}", "---|".repeat(3 * planners.len()));
    let mut solved = vec![0usize; planners.len()];
    for (name, req, dir) in confined {
        let mut cells = Vec::new();
        for (k, p) in planners.iter().enumerate() {
            let c = run_cell(&P2pPlanner::new, &with_limit(req, *p), dir, opts.runs);
            progress(&format!("{name} {}: {:?} {:.4} s, {} expanded", p.as_str(), c.status, c.time_s, c.expanded));
            if c.status == Status::Solved {
                solved[k] += 1;
            }
            cells.push(c);
        }
        table_row(out, name, &cells);
    }
    let _ = writeln!(
        *out,
        "\nSolved: {}\n",
        planners
            .iter()
            .zip(&solved)
            .map(|(p, s)| format!("{} {s}/{}", p.as_str(), confined.len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // Table 3.2.
    if !opts.quick {
        let _ = writeln!(*out, "## CODES3 ablation (Table 3.2): planning time (s) | states expanded | execution time (s)\n");
        let _ = writeln!(*out, "| scenario | M1 | M2 | M3 | M4 | M1 | M2 | M3 | M4 | M1 | M2 | M3 | M4 |");
        let _ = writeln!(*out, "|---|{}", "---|".repeat(12));
        let methods = [Codes3Settings::m1(), Codes3Settings::m2(), Codes3Settings::m3(), Codes3Settings::m4()];
        for (name, req, dir) in confined {
            let mut cells = Vec::new();
            for (k, m) in methods.iter().enumerate() {
                let make = || {
                    let mut planner = P2pPlanner::new();
                    planner.codes3 = m.clone();
                    planner
                };
                let c = run_cell(&make, &with_limit(req, PlannerName::Codes3), dir, opts.runs);
                progress(&format!("{name} M{}: {:?} {:.4} s, {} expanded", k + 1, c.status, c.time_s, c.expanded));
                cells.push(c);
            }
            table_row(out, name, &cells);
        }
    }
    // Table 3.3: with a subgoal.
    let mut with_sub = Vec::new();
    for (name, req, dir) in confined {
        // The scenario's own subgoal file, else its witness path's middle waypoint.
        let sub = dir.join(format!("{name}.subgoal.json"));
        let subgoal: Vec<f64> = if let Ok(text) = std::fs::read_to_string(&sub) {
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", sub.display()))?
        } else {
            let w = dir.join(format!("{name}.witness.json"));
            let Ok(text) = std::fs::read_to_string(&w) else { continue };
            let witness: Vec<Vec<f64>> = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", w.display()))?;
            if witness.len() < 3 {
                continue;
            }
            witness[witness.len() / 2].clone()
        };
        let mut r = req.clone();
        r.subgoals = vec![subgoal];
        with_sub.push((name.clone(), r, dir.clone()));
    }
    if !with_sub.is_empty() {
        let sub_planners: Vec<PlannerName> =
            if opts.quick { vec![PlannerName::Codes3] } else { vec![PlannerName::Bfs, PlannerName::Codes3] };
        let names: Vec<&str> = sub_planners.iter().map(|p| p.as_str()).collect();
        let _ = writeln!(
            *out,
            "\n## With a human subgoal (Table 3.3; the witness path's midpoint): planning time (s) | execution time (s)\n"
        );
        let _ = writeln!(*out, "| scenario | {} | {} |", names.join(" | "), names.join(" | "));
        let _ = writeln!(*out, "|---|{}", "---|".repeat(2 * sub_planners.len()));
        for (name, req, dir) in &with_sub {
            let cells: Vec<Cell> = sub_planners
                .iter()
                .map(|p| {
                    let c = run_cell(&P2pPlanner::new, &with_limit(req, *p), dir, opts.runs);
                    progress(&format!("{name} {} + subgoal: {:?} {:.4} s", p.as_str(), c.status, c.time_s));
                    c
                })
                .collect();
            let col = |f: fn(&Cell) -> String| cells.iter().map(|c| fmt_cell(c, f)).collect::<Vec<_>>().join(" | ");
            let _ =
                writeln!(*out, "| {name} | {} | {} |", col(|c| format!("{:.4}", c.time_s)), col(|c| format!("{:.2}", c.exec_s)));
        }
    }
    Ok(())
}

/// The open reaching scenes: every problem's scene loaded first, then `runs` timed solves
/// each, none reusing a distance field from an earlier one.
fn open_tables(opts: &BenchOptions, out: &mut String, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let with_limit = |r: &Request, p: PlannerName| with_limit(opts, r, p);
    let open_dir = opts.suite.join("open");
    if let Ok(rd) = std::fs::read_dir(&open_dir) {
        let mut files: Vec<PathBuf> =
            rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "jsonl")).collect();
        files.sort();
        let _ = writeln!(*out, "\n## Open reaching scenes: planning time (ms)\n");
        let _ = writeln!(*out, "| robot | planner | problems | solved | median | p95 | p99 | max |");
        let _ = writeln!(*out, "|---|---|---|---|---|---|---|---|");
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|e| format!("{}: {e}", f.display()))?;
            let reqs: Vec<Request> = text
                .lines()
                .filter(|l| !l.trim().is_empty())
                .enumerate()
                .map(|(k, l)| Request::from_json(l).map_err(|e| format!("{} line {}: {e}", f.display(), k + 1)))
                .collect::<Result<_, _>>()?;
            let robot = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            for p in [PlannerName::Auto, PlannerName::RrtConnect] {
                let mut planner = P2pPlanner::new();
                // Load every scene once first, so start-up is not in the figures.
                for r in &reqs {
                    planner.preload(r, &open_dir);
                }
                let mut times = Vec::new();
                let mut ok = 0;
                for r in &reqs {
                    let mut best = Vec::new();
                    for _ in 0..opts.runs.max(1) {
                        planner.forget_fields();
                        let res = planner.solve(&with_limit(r, p), &open_dir);
                        if res.status == Status::Solved {
                            best.push(res.planning_time_s * 1e3);
                        }
                    }
                    if !best.is_empty() {
                        ok += 1;
                        times.push(median(&mut best));
                    }
                }
                progress(&format!("open {robot} {}: {ok}/{} solved", p.as_str(), reqs.len()));
                let _ = writeln!(
                    *out,
                    "| {robot} | {} | {} | {ok} | {:.3} | {:.3} | {:.3} | {:.3} |",
                    p.as_str(),
                    reqs.len(),
                    median(&mut times.clone()),
                    quantile(&mut times.clone(), 0.95),
                    quantile(&mut times.clone(), 0.99),
                    times.iter().copied().fold(0.0, f64::max)
                );
            }
        }
    }
    Ok(())
}
