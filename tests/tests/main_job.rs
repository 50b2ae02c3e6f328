//! The main job end to end: `planner` with no arguments learns the sanding parameters on
//! the simulated cell; `planner run` (no job argument: the embedded default raster job)
//! writes a trajectory, checked here with independent kinematics (the `k` crate), an
//! independent B-spline evaluation and the raster geometry recomputed from the job's
//! numbers; `executor dry-run` accepts it and rejects a corrupted copy.

use cell_tests::{bin, eval_joint, repo_file, run, temp_dir};
use k::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

/// The default job's raster (configs/default_job.toml): 0.10 × 0.14 m, 5 passes, semicircular
/// turns, recomputed here by arc length.
fn raster_point(s: f64) -> [f64; 2] {
    let (w, h, passes) = (0.10, 0.14, 5usize);
    let sp = h / (passes - 1) as f64;
    let r = sp / 2.0;
    let line = w;
    let arc = std::f64::consts::PI * r;
    let total = passes as f64 * line + (passes - 1) as f64 * arc;
    let mut d = s * total;
    for k in 0..passes {
        let y = -h / 2.0 + k as f64 * sp;
        let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
        if d <= line || k + 1 == passes {
            return [-dir * w / 2.0 + dir * d.min(line), y];
        }
        d -= line;
        if d <= arc {
            let a = d / r; // angle travelled on the turn
            let cx = dir * w / 2.0;
            return [cx + dir * r * a.sin(), y + r - r * a.cos()];
        }
        d -= arc;
    }
    unreachable!()
}

fn chain(file: &str, tip: &str) -> k::SerialChain<f64> {
    let c = k::Chain::<f64>::from_urdf_file(repo_file(file)).unwrap();
    k::SerialChain::from_end(c.find_link(tip).unwrap())
}

fn fixed(file: &str, tip: &str) -> Isometry3<f64> {
    let c = chain(file, tip);
    c.update_transforms();
    c.end_transform()
}

#[test]
fn default_job_plans_a_trajectory_that_keeps_the_tool_on_the_raster() {
    let dir = temp_dir("main-job");
    let out = run("planner", &["run", "--plan-only", "--out", dir.to_str().unwrap(), "--quiet"], "");
    assert!(out.status.success(), "planner run failed: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("13 joints") && stdout.contains("wrote"), "{stdout}");
    let traj: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("trajectory.json")).unwrap()).unwrap();
    let report: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let joints = traj["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 13);
    assert_eq!(joints[0]["name"], "iiwa/iiwa_joint_1");
    assert_eq!(joints[7]["name"], "c3/j1");

    // Independent kinematics: k chains for both arms, fixed attachments from k as well, and
    // the C3 mount as written in configs/cell.toml.
    let cell = std::fs::read_to_string(repo_file("configs/cell.toml")).unwrap();
    assert!(cell.contains("xyz = [1.0, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793]"), "the mount this test assumes changed");
    let iiwa = chain("robots/iiwa7.urdf", "iiwa_link_ee");
    let c3 = chain("robots/epson_c3.urdf", "flange");
    let spindle = fixed("robots/spindle.urdf", "tcp");
    let holder = fixed("robots/part_holder.urdf", "part_mount");
    let panel = fixed("robots/panel.urdf", "surface");
    let mount = Isometry3::from_parts(
        Translation3::new(1.0, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI),
    );
    let limits: Vec<(f64, f64)> = iiwa
        .iter_joints()
        .chain(c3.iter_joints())
        .map(|j| j.limits.map(|l| (l.min, l.max)).unwrap_or((f64::NEG_INFINITY, f64::INFINITY)))
        .collect();

    // Ten times the planner's own dense check.
    let samples = 10 * report["validation"]["samples"].as_u64().unwrap() as usize;
    let (mut worst_p, mut worst_axis) = (0.0f64, 0.0f64);
    let mut prev: Option<Vec<f64>> = None;
    let mut max_ds_rate = [0.0f64; 13];
    for k in 0..=samples {
        let s = k as f64 / samples as f64;
        let q: Vec<f64> = joints.iter().map(|j| eval_joint(j, s)).collect();
        for (i, (v, (lo, hi))) in q.iter().zip(&limits).enumerate() {
            assert!(*v >= lo - 1e-9 && *v <= hi + 1e-9, "joint {i} = {v} outside [{lo}, {hi}] at s = {s}");
        }
        if let Some(p) = &prev {
            for i in 0..13 {
                max_ds_rate[i] = max_ds_rate[i].max((q[i] - p[i]).abs() * samples as f64);
            }
        }
        iiwa.set_joint_positions(&q[..7]).unwrap();
        c3.set_joint_positions(&q[7..]).unwrap();
        let tcp = iiwa.end_transform() * spindle;
        let part = mount * c3.end_transform() * holder * panel;
        let rel = part.inverse() * tcp;
        let want = raster_point(s);
        let d =
            ((rel.translation.x - want[0]).powi(2) + (rel.translation.y - want[1]).powi(2) + rel.translation.z.powi(2)).sqrt();
        worst_p = worst_p.max(d);
        // Tool z must point into the surface: along the part's −z.
        let z = rel.rotation * Vector3::z();
        worst_axis = worst_axis.max(z.angle(&-Vector3::z()));
        prev = Some(q);
    }
    assert!(worst_p <= 1e-3, "tool leaves the raster by {:.3} mm", worst_p * 1e3);
    assert!(worst_axis <= 1e-2, "tool axis off by {worst_axis} rad");
    // Speed limits: |q̇| ≤ |dq/ds| · max ṡ, with max ṡ = 1 / ((1 − f) T) for the trapezoid.
    let t = traj["duration_s"].as_f64().unwrap();
    assert_eq!(traj["timing"]["profile"], "trapezoid");
    let f = traj["timing"]["blend_fraction"].as_f64().unwrap();
    let s_rate = 1.0 / ((1.0 - f) * t);
    // Speed limits read straight from the URDF text (joints are listed in chain order).
    let vmax: Vec<f64> = ["robots/iiwa7.urdf", "robots/epson_c3.urdf"]
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(repo_file(f)).unwrap();
            text.split("velocity=\"")
                .skip(1)
                .map(|rest| rest.split('"').next().unwrap().parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(vmax.len(), 13);
    for i in 0..13 {
        assert!(max_ds_rate[i] * s_rate <= vmax[i] * 1.001, "joint {i} too fast");
    }
    // The report agrees with what we measured.
    let reported = report["validation"]["max_position_error_m"].as_f64().unwrap();
    assert!((reported - worst_p).abs() < 2e-4, "report {reported} vs measured {worst_p}");
    let feed = report["timing"]["cruise_speed_mps"].as_f64().unwrap();
    assert!(feed <= 0.05 + 1e-9);

    // The executor accepts it.
    let traj_path = dir.join("trajectory.json");
    let out = run("executor", &["dry-run", traj_path.to_str().unwrap()], "");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "executor rejected it: {}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("trajectory accepted: 13 joints"), "{text}");

    // ... and rejects a corrupted copy, naming the defect.
    let mut bad = traj.clone();
    bad["joints"][3]["control_points"][10] = Value::from(9.0);
    let bad_path = dir.join("bad.json");
    std::fs::write(&bad_path, bad.to_string()).unwrap();
    let out = run("executor", &["dry-run", bad_path.to_str().unwrap()], "");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    // A control point at 9 rad breaks both limits; the daemon's check (dry-run runs exactly
    // it) reports the speed first.
    assert!(err.contains("joint 3 'iiwa/iiwa_joint_4'") && (err.contains("Velocity") || err.contains("Position")), "{err}");
}

/// The README's main command, as a newcomer runs it: no arguments, any directory. It plans,
/// starts an executor as a separate process, runs approach, raster in contact and retreat
/// over iceoryx2, and reports what the executor measured.
#[test]
fn planner_run_executes_the_default_raster_job_from_any_directory() {
    let _l = cell_tests::daemon_lock();
    let dir = temp_dir("no-args");
    let out = std::process::Command::new(bin("planner")).arg("run").current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(dir.join("out/trajectory.json").exists());
    assert!(err.contains("IK") && err.contains("raster started"), "progress is shown: {err}");
    // The executor it started logs to a file, not to the planner's terminal.
    assert!(err.contains("starting an executor") && err.contains("its log: out/executor.log"), "{err}");
    let log = std::fs::read_to_string(dir.join("out/executor.log")).unwrap();
    assert!(log.contains("executor: stopped cleanly") && !err.contains("executor: stopped cleanly"), "{log}");
    let exec: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("out/execution.json")).unwrap()).unwrap();
    let force = exec["force_mean_n"].as_f64().unwrap();
    assert!((force - 10.0).abs() < 2.0, "mean force {force} N for a 10 N set point");
    // The raster is 0.72 m long (5 × 0.10 m lines, 4 semicircles of 17.5 mm) at 0.05 m/s with
    // 10 % blends at each end: 16.0 s.
    let raster_s = exec["raster_s"].as_f64().unwrap();
    assert!((raster_s - 16.0).abs() < 0.5, "{exec}");
    // In-plane, the tool is held by a Cartesian spring κ_xy while the pad's Coulomb friction
    // μ F_n drags it back along the sliding direction: it trails its path by μ F_n / κ_xy
    // (≈ 2 mm with the defaults; 0.2 mm is the arm's tracking error without friction).
    let toml_file = |rel: &str| -> toml::Table { std::fs::read_to_string(cell_tests::repo_file(rel)).unwrap().parse().unwrap() };
    let mu = toml_file("configs/executor.toml")["sim"]["friction"].as_float().unwrap();
    let kappa = toml_file("configs/default_job.toml")["process"]["stiffness_n_per_m"][0].as_float().unwrap();
    let expected = mu * force / kappa;
    let rms = exec["path_error_rms_m"].as_f64().unwrap();
    assert!((rms - expected).abs() < 0.25 * expected + 0.3e-3, "path RMS {rms} m vs μ F / κ = {expected} m: {exec}");
}

#[test]
fn bad_job_files_name_the_field() {
    let dir = temp_dir("bad-job");
    let job = std::fs::read_to_string(repo_file("configs/default_job.toml")).unwrap();
    let cell = std::fs::read_to_string(repo_file("configs/cell.toml"))
        .unwrap()
        .replace("../robots/", &format!("{}/", repo_file("robots")));
    std::fs::write(dir.join("cell.toml"), &cell).unwrap();
    let cases = [
        (job.replace("passes = 5", "passes = 0"), "passes = 0: must be at least 1"),
        (job.replace("tool_speed_mps = 0.05", "tool_speed_mps = -1.0"), "timing.tool_speed_mps = -1: must be positive"),
        (job.replace("step_m = 0.004", "stepp_m = 0.004"), "unknown field `stepp_m`"),
        (job.replace("normal_force_n = 10.0", "normal_force_n = -1.0"), "process.normal_force_n = -1: must not be negative"),
        (job.replace("cell = \"cell.toml\"", "cell = \"missing.toml\""), "missing.toml"),
    ];
    for (text, expect) in cases {
        let path = dir.join("job.toml");
        std::fs::write(&path, text).unwrap();
        let out = run("planner", &["run", path.to_str().unwrap(), "--quiet", "--plan-only"], "");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(expect), "expected '{expect}' in: {err}");
    }
    // A bad home in the cell names the member and joint.
    let bad_cell = cell.replace("home = [0.5717, 0.3401,", "home = [0.5717, 2.7,");
    std::fs::write(dir.join("cell.toml"), bad_cell).unwrap();
    std::fs::write(dir.join("job.toml"), &job).unwrap();
    let out = run("planner", &["run", dir.join("job.toml").to_str().unwrap(), "--quiet", "--plan-only"], "");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("members[0].home[1]") && err.contains("iiwa_joint_2"), "{err}");
}

/// The main job (`cell`, no arguments) started in `dir`, its output captured.
fn main_job_in(dir: &std::path::Path) -> cell_tests::Daemon {
    let child = std::process::Command::new(bin("cell"))
        .current_dir(dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    cell_tests::Daemon::from_child(child)
}

/// Ctrl-C in the middle of the main job (learning): the planner asks its executor to stop,
/// the robot decelerates under control, both processes end within seconds, and the trials
/// already measured are on disk.
#[test]
fn ctrl_c_during_the_main_job_stops_the_robot_and_ends_both_processes() {
    let _l = cell_tests::daemon_lock();
    let dir = temp_dir("ctrl-c");
    let planner = main_job_in(&dir);
    // The first trials (the design's slowest feed: about 4 s each at 30x) are done by 9 s.
    std::thread::sleep(std::time::Duration::from_secs(9));
    planner.signal(2);
    let t = std::time::Instant::now();
    let out = planner.wait();
    assert!(t.elapsed() < std::time::Duration::from_secs(8), "took {:?} to end", t.elapsed());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "an interrupted job exits 130: {err}");
    assert!(err.contains("trial 1000 measured"), "interrupted too early to test anything: {err}");
    assert!(err.contains("interrupted"), "{err}");
    let log = std::fs::read_to_string(dir.join("out/learn/executor.log")).unwrap();
    let stop = log.find("stopping: a stop was requested").unwrap_or_else(|| panic!("no controlled stop: {log}"));
    assert!(log[stop..].contains("executor: stopped cleanly"), "{log}");
    // Every measured trial is kept.
    let store = std::fs::read_to_string(dir.join("out/learn/closed-loop-sanding.experiments.jsonl")).unwrap();
    let kept = store.lines().filter(|l| l.contains("\"kind\":\"experiment\"")).count();
    let measured = err.matches(" measured: ").count();
    assert!(kept >= 1 && kept + 1 >= measured, "{kept} trials kept, {measured} measured");
    // Nothing of this cell's executor is left running: a new one starts on the same cell.
    let again = cell_tests::Daemon::executor("bimanual-sanding", &["--run-for", "1"]);
    let o = again.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// SIGINT or SIGTERM at many points of the main job — while the executor starts, during the
/// first trial's approach, in contact, between trials — each ends both processes within
/// seconds with exit 130, leaves the experiment file whole (every line a record) and nothing
/// of the cell running (a new executor starts on it at once).
#[test]
fn a_signal_at_any_point_of_the_main_job_ends_both_processes_and_keeps_the_record() {
    let _l = cell_tests::daemon_lock();
    for (k, (after_ms, sig)) in [(300, 15), (1500, 2), (3000, 15), (5500, 2), (8000, 15), (11000, 2)].into_iter().enumerate() {
        let dir = temp_dir(&format!("signal-{k}"));
        let planner = main_job_in(&dir);
        std::thread::sleep(std::time::Duration::from_millis(after_ms));
        planner.signal(sig);
        let t = std::time::Instant::now();
        let out = planner.wait();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(t.elapsed() < std::time::Duration::from_secs(8), "signal {sig} at {after_ms} ms: took {:?} to end", t.elapsed());
        assert_eq!(out.status.code(), Some(130), "signal {sig} at {after_ms} ms: {err}");
        let store = dir.join("out/learn/closed-loop-sanding.experiments.jsonl");
        if let Ok(text) = std::fs::read_to_string(&store) {
            for (i, line) in text.lines().enumerate() {
                assert!(
                    serde_json::from_str::<Value>(line).is_ok(),
                    "signal {sig} at {after_ms} ms: line {} is torn: {line}",
                    i + 1
                );
            }
            assert!(text.is_empty() || text.ends_with('\n'), "the last record lacks its newline");
        }
        let again = cell_tests::Daemon::executor("bimanual-sanding", &["--run-for", "0.5"]);
        let o = again.wait();
        assert!(o.status.success(), "signal {sig} at {after_ms} ms left the cell taken: {}", String::from_utf8_lossy(&o.stderr));
    }
}

/// The main job as the README runs it (`cargo run --release`: the `cell` binary, no
/// arguments): the learner's trials run on the simulated cell (the executor a separate
/// process, the process physics on a fresh patch per trial), one line per trial on the
/// terminal and the executor's log in a file, and the report, plot and trial file come out;
/// run again, it resumes from the file.
#[test]
fn the_main_job_learns_sanding_on_the_cell_and_resumes() {
    let _l = cell_tests::daemon_lock();
    let dir = temp_dir("main-learn");
    let out = std::process::Command::new(bin("cell")).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("starting an executor") && err.contains("trial 1000 measured"), "{err}");
    let log = std::fs::read_to_string(dir.join("out/learn/executor.log")).unwrap();
    assert!(log.contains("executor: stopped cleanly"), "{log}");
    let learn = dir.join("out/learn");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(learn.join("closed-loop-sanding.json")).unwrap()).unwrap();
    // Every experiment is in the file, the three confirmation trials too (they are data).
    let total = report["experiments"].as_u64().unwrap() as usize;
    let stored = cell_tests::stored_experiments(&learn.join("closed-loop-sanding.experiments.jsonl"));
    assert_eq!(stored.len(), total);
    let n = stored.iter().filter(|e| e["phase"] != "confirm").count();
    assert!((17..=50).contains(&n) && total == n + 3, "{n} learning trials of {total}: {report}");
    // The best single trial is feasible by its own measurement, and is the best feasible trial.
    let feasible: Vec<&Value> =
        stored.iter().filter(|e| e["g"].as_array().unwrap().iter().all(|g| g.as_f64().unwrap() >= 0.0)).collect();
    let best_f = feasible.iter().map(|e| e["f"].as_f64().unwrap()).fold(f64::INFINITY, f64::min);
    assert!(best_f.is_finite(), "no feasible trial: {report}");
    assert_eq!(report["best"]["f"].as_f64().unwrap(), best_f);
    // Report, plot: every trial is a dot, the parameters found are named.
    let md = std::fs::read_to_string(learn.join("closed-loop-sanding.md")).unwrap();
    assert!(md.contains("**Best single trial**") && md.matches("\n| ").count() >= total, "{md}");
    let svg = std::fs::read_to_string(learn.join("closed-loop-sanding.svg")).unwrap();
    assert_eq!(svg.matches("<circle").count(), total + 2, "one dot per trial plus the legend's two");
    // The recommendation: a tested point predicted to pass the next patch with P ≥ 1 − α
    // when the learner is sure of it (else its best guess, marked so).
    let rec = &report["recommendation"];
    let p = rec["p_feasible"].as_f64().expect("a recommendation");
    assert!(p >= 0.95 || rec["confident"] == false, "{report}");
    assert!(md.contains("**Recommended**"), "{md}");
    assert!(stored.iter().any(|e| e["point"] == rec["point"]), "the recommended point was tested");
    // Quiet: one line per trial (and a handful about the session), nothing from the executor.
    let lines = err.lines().count();
    assert!(lines <= n + 3 + 8, "{lines} stderr lines for {n} + 3 trials: {err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("learned sanding: recommended f ="));
    // The recommendation ran again on three fresh patches, after the learning trials.
    let conf = report["confirmation"]["trials"].as_array().expect("a confirmation");
    assert_eq!(conf.len(), 3, "{report}");
    let runs = report["trials_this_run"].as_array().unwrap();
    assert_eq!(runs.len(), n + 3);
    for (k, t) in conf.iter().enumerate() {
        assert_eq!(t["point"], report["confirmation"]["point"]);
        assert_eq!(stored[n + k]["phase"], "confirm");
        assert_eq!(stored[n + k]["point"], t["point"]);
        assert_eq!(t["trial_id"].as_u64().unwrap(), 1000 + (n + k) as u64, "fresh trials after the learning ones");
        assert!(err.contains(&format!("trial {} measured", 1000 + n + k)), "{err}");
    }
    let meets = conf.iter().filter(|t| t["g"].as_array().unwrap().iter().all(|g| g.as_f64().unwrap() >= 0.0)).count();
    assert!(md.contains(&format!("**Confirmed** on {meets} of 3 fresh patches")), "{md}");
    // Again: nothing is run twice (unless the confirmation moved the recommendation, which
    // is then confirmed in turn).
    let moved = rec["point"] != report["confirmation"]["point"];
    let again = std::process::Command::new(bin("cell")).current_dir(&dir).output().unwrap();
    let err2 = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err2}");
    assert!(err2.contains(&format!("resuming from {total} trials")), "{err2}");
    let report2: Value = serde_json::from_str(&std::fs::read_to_string(learn.join("closed-loop-sanding.json")).unwrap()).unwrap();
    if !moved {
        assert!(!err2.contains(" measured: "), "a resumed run repeats no trial: {err2}");
        assert_eq!(report2["best"], report["best"]);
        assert_eq!(report2["recommendation"], report["recommendation"]);
        assert_eq!(report2["confirmation"], report["confirmation"], "the confirmation is kept, not run again");
    }
}
