//! `planner plan` (one scenario → trajectory file + report) and `planner bench` (every
//! scenario, median of several solves, the baselines alongside, peak memory per scenario).

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Serialize;
use shared::embedded::{FILES, FileRef, Source};

use super::{CliError, write_atomic};
use crate::pathcon::scenario::Scenario;
use crate::pathcon::{BaselineResult, run_baselines};
use crate::pathcon::{Plan, PlanReport, plan};

/// The embedded default scenario.
pub const DEFAULT_SCENARIO: &str = "configs/scenarios/bimanual_raster.toml";

/// Embedded scenarios (repository-relative paths).
pub fn embedded_scenarios() -> Vec<&'static str> {
    FILES.iter().map(|(p, _)| *p).filter(|p| p.starts_with("configs/scenarios/") && p.ends_with(".toml")).collect()
}

/// A scenario from a path on disk, or the embedded default when `None`.
/// `embedded` names an embedded scenario instead (repository-relative).
pub fn load_scenario(path: Option<&str>, embedded: Option<&str>) -> Result<Scenario, CliError> {
    let file = match (path, embedded) {
        (Some(p), _) => FileRef::disk(p),
        (None, Some(e)) => FileRef { source: Source::Embedded, path: PathBuf::from(e) },
        (None, None) => FileRef { source: Source::Embedded, path: PathBuf::from(DEFAULT_SCENARIO) },
    };
    Scenario::load(file).map_err(|e| CliError::bad(format!("scenario: {e}")))
}

/// Peak resident memory of this process (MiB), from /proc.
pub fn peak_rss_mib() -> Option<f64> {
    shared::host::own_peak_rss_mib()
}

/// The report file written next to a trajectory.
#[derive(Serialize)]
struct ReportFile<'a> {
    #[serde(flatten)]
    report: &'a PlanReport,
    trajectory_file: String,
    peak_rss_mib: Option<f64>,
    baselines: Option<Vec<BaselineResult>>,
}

pub use crate::pathcon::summary;

/// Options of `planner plan`.
pub struct PlanArgs<'a> {
    /// Scenario file (None: the embedded default).
    pub scenario: Option<&'a str>,
    /// An embedded scenario by repository path (when `scenario` is None).
    pub embedded: Option<&'a str>,
    /// Trajectory file to write (default: `out/<name>.traj.json`).
    pub out: Option<&'a str>,
    /// Report file (default: the trajectory file with `.report.json`).
    pub report: Option<&'a str>,
    /// Progress lines on stderr.
    pub progress: bool,
    /// Overrides `solver.time_limit_s`.
    pub time_limit_s: Option<f64>,
    /// Also run the baselines.
    pub baselines: bool,
    /// Overrides `collision.model`.
    pub collision_model: Option<crate::collision::DistanceModel>,
}

/// Runs `planner plan`.
pub fn run_plan(a: &PlanArgs<'_>) -> Result<(Plan, PathBuf), CliError> {
    let mut sc = load_scenario(a.scenario, a.embedded)?;
    if let Some(t) = a.time_limit_s {
        if !(t.is_finite() && t > 0.0) {
            return Err(CliError::bad(format!("--time-limit {t} must be positive")));
        }
        sc.config.solver.time_limit_s = t;
    }
    if let (Some(m), Some(model)) = (a.collision_model, sc.collision.as_mut()) {
        model.use_spheres = m == crate::collision::DistanceModel::Spheres;
    }
    let mut progress = |m: &str| {
        if a.progress {
            eprintln!("[plan] {m}");
        }
    };
    // Bad input and bugs are errors; a plan that cannot meet a constraint or runs out of time
    // is a failed plan (exit code 1).
    let outcome = plan(&sc, &mut progress).map_err(|e| {
        let text = format!("{}: {e}", sc.config.name);
        match e {
            crate::pathcon::PlanError::Scenario(_) => CliError::bad(text),
            crate::pathcon::PlanError::Internal(_) => CliError::failed(text),
        }
    })?;
    let p = outcome.planned().map_err(|e| CliError::failed(format!("{}: {e}", sc.config.name)))?;
    let out = a.out.map(PathBuf::from).unwrap_or_else(|| PathBuf::from(format!("out/{}.traj.json", sc.config.name)));
    let report_path = a.report.map(PathBuf::from).unwrap_or_else(|| {
        let stem =
            out.file_name().and_then(|s| s.to_str()).unwrap_or("trajectory").trim_end_matches(".json").trim_end_matches(".traj");
        out.with_file_name(format!("{stem}.report.json"))
    });
    let traj = serde_json::to_string_pretty(&p.trajectory.to_file()).map_err(|e| CliError::bad(e.to_string()))?;
    write_atomic(&out, &traj)?;
    let baselines = a.baselines.then(|| run_baselines(&sc, &p, Duration::from_secs_f64(sc.config.solver.time_limit_s)));
    let rf =
        ReportFile { report: &p.report, trajectory_file: out.display().to_string(), peak_rss_mib: peak_rss_mib(), baselines };
    write_atomic(&report_path, &serde_json::to_string_pretty(&rf).map_err(|e| CliError::bad(e.to_string()))?)?;
    Ok((p, report_path))
}

/// Table 4.5 totals (s) of the dissertation cases a scenario mirrors.
fn dissertation_cases(name: &str) -> &'static [(u32, f64)] {
    match name {
        "bimanual-raster" => &[(2, 59.63), (10, 71.35), (12, 88.53)],
        "three-arm-cyclic" => &[(3, 18.46)],
        "mobile-sanding" => &[(5, 77.48)],
        "door-opening" => &[(6, 40.14)],
        "planar-mobile-arm" => &[],
        _ => &[],
    }
}

/// One scenario's bench row.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Scenario.
    pub scenario: String,
    /// Joints.
    pub joints: usize,
    /// Solve times (ms), every run.
    pub solve_ms: Vec<f64>,
    /// Median solve time (ms).
    pub median_ms: f64,
    /// Median IK / refine / validate / collision check (ms).
    pub median_stage_ms: [f64; 4],
    /// Smallest exact clearance (m), last run.
    pub clearance_m: Option<f64>,
    /// Worst position error along the path (m), last run.
    pub max_position_error_m: f64,
    /// Worst orientation error (rad).
    pub max_orientation_error_rad: f64,
    /// Control points per joint.
    pub n_ctrl: usize,
    /// Trajectory duration (s).
    pub duration_s: f64,
    /// FK calls.
    pub fk_calls: usize,
    /// Peak memory of a `planner plan` process on this scenario (MiB).
    pub peak_rss_mib: Option<f64>,
    /// Dissertation cases and their Table 4.5 totals (s), with our speed-up.
    pub dissertation: Vec<(u32, f64, f64)>,
    /// The baselines.
    pub baselines: Vec<BaselineResult>,
    /// Why it failed, if it did.
    pub error: Option<String>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if s.is_empty() { f64::NAN } else { s[s.len() / 2] }
}

/// Runs `planner bench`: `runs` solves per scenario in this process, one `planner plan`
/// child per scenario for its peak memory, the baselines once. Writes bench.json and
/// bench.md into `out`.
pub fn run_bench(scenarios: &[String], runs: usize, out: &Path, spheres: bool) -> Result<Vec<BenchRow>, CliError> {
    let list: Vec<(String, FileRef)> = if scenarios.is_empty() {
        embedded_scenarios()
            .into_iter()
            .map(|p| (p.to_string(), FileRef { source: Source::Embedded, path: PathBuf::from(p) }))
            .collect()
    } else {
        scenarios.iter().map(|p| (p.clone(), FileRef::disk(p))).collect()
    };
    let exe = std::env::current_exe().map_err(|e| CliError::bad(e.to_string()))?;
    let mut rows = Vec::new();
    for (label, file) in list {
        let mut sc = Scenario::load(file.clone()).map_err(|e| CliError::bad(format!("{label}: {e}")))?;
        if let Some(m) = sc.collision.as_mut() {
            m.use_spheres = spheres;
        }
        eprintln!("[bench] {} ({} joints): {runs} solves", sc.config.name, sc.cell.ensemble.dof());
        let mut solve_ms = Vec::new();
        let mut stages = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
        let mut last: Option<Plan> = None;
        let mut error = None;
        for _ in 0..runs {
            match plan(&sc, &mut |_| {}).map_err(|e| e.to_string()).and_then(|o| o.planned().map_err(|e| e.to_string())) {
                Ok(p) => {
                    solve_ms.push(p.report.stage_ms.total_ms);
                    stages[0].push(p.report.stage_ms.ik_ms);
                    stages[1].push(p.report.stage_ms.refine_ms);
                    stages[2].push(p.report.stage_ms.validate_ms);
                    stages[3].push(p.report.stage_ms.collision_ms);
                    last = Some(p);
                }
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        // Peak memory: a fresh process planning this scenario alone.
        let tmp = std::env::temp_dir().join(format!("pathcon-bench-{}-{}", std::process::id(), sc.config.name));
        let peak = if file.source == Source::Disk || file.source == Source::Embedded {
            let mut cmd = std::process::Command::new(&exe);
            cmd.arg("plan").arg("--out").arg(tmp.join("t.json")).arg("--report").arg(tmp.join("r.json"));
            if spheres {
                cmd.arg("--collision-model").arg("spheres");
            }
            if file.source == Source::Disk {
                cmd.arg("--scenario").arg(&file.path);
            } else {
                cmd.arg("--embedded").arg(&file.path);
            }
            let ok =
                cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status().is_ok_and(|s| s.success());
            let v = ok
                .then(|| std::fs::read_to_string(tmp.join("r.json")).ok())
                .flatten()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["peak_rss_mib"].as_f64());
            let _ = std::fs::remove_dir_all(&tmp);
            v
        } else {
            None
        };
        let med = median(&solve_ms);
        let (baselines, fields) = match &last {
            Some(p) => {
                let b = run_baselines(&sc, p, Duration::from_secs_f64(sc.config.solver.time_limit_s));
                let r = &p.report;
                (
                    b,
                    (
                        r.validation.max_position_error_m,
                        r.validation.max_orientation_error_rad,
                        r.n_ctrl,
                        r.timing.duration_s,
                        r.fk_calls,
                    ),
                )
            }
            None => (Vec::new(), (f64::NAN, f64::NAN, 0, f64::NAN, 0)),
        };
        let row = BenchRow {
            scenario: sc.config.name.clone(),
            joints: sc.cell.ensemble.dof(),
            median_ms: med,
            median_stage_ms: [median(&stages[0]), median(&stages[1]), median(&stages[2]), median(&stages[3])],
            clearance_m: last.as_ref().and_then(|p| p.report.min_clearance_m),
            solve_ms,
            max_position_error_m: fields.0,
            max_orientation_error_rad: fields.1,
            n_ctrl: fields.2,
            duration_s: fields.3,
            fk_calls: fields.4,
            peak_rss_mib: peak,
            dissertation: dissertation_cases(&sc.config.name).iter().map(|&(c, t)| (c, t, t * 1e3 / med)).collect(),
            baselines,
            error,
        };
        eprintln!("[bench]   median {:.0} ms, max error {:.3} mm", row.median_ms, row.max_position_error_m * 1e3);
        rows.push(row);
    }
    std::fs::create_dir_all(out).map_err(|e| CliError::bad(format!("{}: {e}", out.display())))?;
    write_atomic(&out.join("bench.json"), &serde_json::to_string_pretty(&rows).map_err(|e| CliError::bad(e.to_string()))?)?;
    write_atomic(&out.join("bench.md"), &bench_markdown(&rows, runs))?;
    Ok(rows)
}

/// The bench tables in Markdown.
pub fn bench_markdown(rows: &[BenchRow], runs: usize) -> String {
    let mut s = format!(
        "### pathcon solve (median of {runs}, one thread)\n\n\
         | scenario | DOF | solve ms | IK / refine / validate / collision ms | max pos err mm | max ori err rad | clearance mm | N_cp | duration s | FK calls | peak MiB | dissertation (Table 4.5) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        let diss = if r.dissertation.is_empty() {
            "—".to_string()
        } else {
            r.dissertation.iter().map(|(c, t, x)| format!("case {c}: {t:.1} s ({x:.0}×)")).collect::<Vec<_>>().join(", ")
        };
        match &r.error {
            Some(e) => s.push_str(&format!("| {} | {} | failed: {e} | | | | | | | | | |\n", r.scenario, r.joints)),
            None => s.push_str(&format!(
                "| {} | {} | {:.0} | {:.0} / {:.0} / {:.0} / {:.0} | {:.3} | {:.4} | {} | {} | {:.2} | {} | {} | {} |\n",
                r.scenario,
                r.joints,
                r.median_ms,
                r.median_stage_ms[0],
                r.median_stage_ms[1],
                r.median_stage_ms[2],
                r.median_stage_ms[3],
                r.max_position_error_m * 1e3,
                r.max_orientation_error_rad,
                r.clearance_m.map_or("—".into(), |c| format!("{:.1}", c * 1e3)),
                r.n_ctrl,
                r.duration_s,
                r.fk_calls,
                r.peak_rss_mib.map_or("—".into(), |m| format!("{m:.1}")),
                diss
            )),
        }
    }
    s.push_str(
        "\n### Baselines (same samples and validation; section 4.4)\n\n| scenario | method | N_cp | max pos err mm | mean pos err mm | max ori err rad | within tolerance | clearance mm | ms |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        if r.error.is_none() {
            s.push_str(&format!(
                "| {} | **pathcon (this planner)** | {} | {:.3} | | {:.4} | yes | {} | {:.0} |\n",
                r.scenario,
                r.n_ctrl,
                r.max_position_error_m * 1e3,
                r.max_orientation_error_rad,
                r.clearance_m.map_or("—".into(), |c| format!("{:.1}", c * 1e3)),
                r.median_ms
            ));
        }
        for b in &r.baselines {
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} | {:.3} | {:.4} | {} | {} | {:.0} |\n",
                r.scenario,
                b.method,
                b.n_ctrl,
                b.max_position_error_m * 1e3,
                b.mean_position_error_m * 1e3,
                b.max_orientation_error_rad,
                if b.ok { "yes" } else { "no" },
                b.clearance_m.map_or("—".into(), |c| if c > 0.0 { format!("{:.1}", c * 1e3) } else { "contact".into() }),
                b.time_ms
            ));
        }
    }
    s
}
