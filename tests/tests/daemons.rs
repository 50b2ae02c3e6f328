//! The two daemons as separate processes: a job run in two-terminal mode, `planner send`,
//! and the faults a cell must survive — the planner killed mid-motion, the executor killed
//! and restarted with its shared-memory files left behind, and bad trajectories rejected
//! with a reason while the robot holds.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cell_tests::{Daemon, bin, daemon_lock, repo_file, run, small_job, temp_dir, unique_namespace};
use serde_json::Value;
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::msg::{StartPolicy, TrajectoryFile};
use shared::spline::{BSpline, TimeProfile, TimeScaling};

fn planner_run(job: &std::path::Path, ns: &str, out: &std::path::Path) -> Command {
    let mut c = Command::new(bin("planner"));
    c.args(["run", job.to_str().unwrap(), "--no-spawn", "--quiet", "--namespace", ns, "--out", out.to_str().unwrap()]);
    c
}

fn execution(out: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("execution.json")).unwrap()).unwrap()
}

/// A short joint move starting at the cell's home (where a fresh executor's robot is).
fn home_move(dir: &std::path::Path, name: &str, delta: f64, edit: impl Fn(&mut Value)) -> String {
    let cell = Cell::load(&FileRef::default_cell()).unwrap();
    let n = cell.ensemble.dof();
    let a = cell.home.clone();
    let ctrl: Vec<f64> = (0..6)
        .flat_map(|i| (0..n).map(|j| a[j] + if j == 0 { delta * i as f64 / 5.0 } else { 0.0 }).collect::<Vec<_>>())
        .collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, 6), ctrl).unwrap();
    let f = TrajectoryFile::from_spline(
        &sp,
        cell.ensemble.joint_names(),
        TimeScaling::new(TimeProfile::Quintic, 1.0).unwrap(),
        StartPolicy::Now,
    );
    let mut v = serde_json::to_value(&f).unwrap();
    edit(&mut v);
    let path = dir.join(name);
    std::fs::write(&path, v.to_string()).unwrap();
    path.display().to_string()
}

#[test]
fn two_terminals_executor_then_planner_run() {
    let _l = daemon_lock();
    let ns = unique_namespace("two");
    let dir = temp_dir("two");
    let job = small_job(&dir, 0.08, 0.0, 1);
    let exe = Daemon::executor(&ns, &[]);
    let out = planner_run(&job, &ns, &dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let e = execution(&dir);
    assert!(e["raster_s"].as_f64().unwrap() > 1.0, "feedback arrived: {e}");
    assert!((e["force_mean_n"].as_f64().unwrap() - 10.0).abs() < 2.0, "{e}");
    assert_eq!(e["reconnects"], 0);
    // SIGTERM: a clean stop.
    exe.signal(15);
    let o = exe.wait();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("stopped cleanly"));
}

#[test]
fn bad_trajectories_are_rejected_with_a_reason_while_the_robot_holds() {
    let _l = daemon_lock();
    let ns = unique_namespace("bad");
    let dir = temp_dir("bad");
    let mut exe = Daemon::executor(&ns, &[]);
    let send = |file: &str| run("planner", &["send", file, "--namespace", &ns, "--executor-timeout", "5"], "");
    // Beyond a joint limit (iiwa joint 2 at 2.7 rad; its limit is 2.09).
    let far = home_move(&dir, "limit.json", 0.0, |v| {
        let cp = v["joints"][1]["control_points"].as_array_mut().unwrap();
        for c in cp.iter_mut().skip(2) {
            *c = Value::from(2.7);
        }
    });
    let o = send(&far);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "a rejected trajectory exits 1: {err}");
    assert!(err.contains("rejected") && err.contains("iiwa/iiwa_joint_2") && err.contains("limit"), "{err}");
    // Knots out of order: the planner side refuses to send it at all.
    let knots = home_move(&dir, "knots.json", 0.05, |v| {
        for j in v["joints"].as_array_mut().unwrap() {
            j["knots"][4] = Value::from(0.9);
        }
    });
    let o = send(&knots);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("knot"), "{err}");
    // Not starting where the robot is.
    let off = home_move(&dir, "off.json", 0.05, |v| {
        for c in v["joints"][0]["control_points"].as_array_mut().unwrap() {
            *c = Value::from(c.as_f64().unwrap() + 0.3);
        }
    });
    let o = send(&off);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("starts 0.3") && err.contains("away from the robot"), "{err}");
    // The robot held through all that: a valid move from home is accepted and runs.
    let good = home_move(&dir, "good.json", 0.05, |_| {});
    let o = send(&good);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("finished"));
    assert!(exe.running());
}

#[test]
fn killing_the_planner_mid_motion_leaves_the_executor_healthy() {
    let _l = daemon_lock();
    let ns = unique_namespace("kill-planner");
    let dir = temp_dir("kill-planner");
    let job = small_job(&dir, 0.1, 0.04, 3);
    let mut exe = Daemon::executor(&ns, &[]);
    let mut planner =
        Daemon::from_child(planner_run(&job, &ns, &dir).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap());
    // Let it get into the raster (planning ~0.1 s, approach and descent ~1 s), then kill -9.
    std::thread::sleep(Duration::from_millis(3500));
    if !planner.running() {
        let o = planner.wait();
        panic!("the job should still be running: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    }
    planner.signal(9);
    let _ = planner.wait();
    // The executor stays up; the heartbeat goes silent and it stops the motion under
    // control (default stale_policy = "stop"), then holds ...
    std::thread::sleep(Duration::from_secs(2));
    assert!(exe.running(), "executor died with the planner");
    // ... and serves a new planner, which starts from wherever the robot now is.
    let dir2 = temp_dir("kill-planner-2");
    let job2 = small_job(&dir2, 0.06, 0.0, 1);
    let out = planner_run(&job2, &ns, &dir2).output().unwrap();
    assert!(out.status.success(), "a new planner failed: {}", String::from_utf8_lossy(&out.stderr));
    assert!(execution(&dir2)["raster_s"].as_f64().unwrap() > 0.5);
    exe.signal(15);
    let o = exe.wait();
    assert!(o.status.success());
    let log = String::from_utf8_lossy(&o.stderr);
    let fault =
        log.find("fault, stopping: the planner's heartbeat was lost").unwrap_or_else(|| panic!("no stale stop in:\n{log}"));
    assert!(log[fault..].contains("stopped"), "{log}");
}

#[test]
fn killing_the_executor_the_planner_reconnects_to_a_restarted_one() {
    let _l = daemon_lock();
    let ns = unique_namespace("kill-exec");
    let dir = temp_dir("kill-exec");
    let job = small_job(&dir, 0.1, 0.04, 3);
    let exe = Daemon::executor(&ns, &[]);
    let mut planner = Daemon::from_child(
        planner_run(&job, &ns, &dir)
            .args(["--executor-timeout", "20"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(3000));
    exe.signal(9);
    let _ = exe.wait();
    // Its shared-memory files are left behind; a new one starts anyway and cleans them.
    std::thread::sleep(Duration::from_millis(2500));
    assert!(planner.running(), "the planner gave up instead of waiting");
    let exe2 = Daemon::executor(&ns, &[]);
    let t = Instant::now();
    while planner.running() && t.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = planner.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let e = execution(&dir);
    assert!(e["reconnects"].as_u64().unwrap() >= 1, "{e}");
    assert!(e["raster_s"].as_f64().unwrap() > 3.0, "the job ran to the end on the new executor: {e}");
    exe2.signal(15);
    assert!(exe2.wait().status.success());
}

#[test]
fn one_executor_per_cell_and_clean_restarts_after_kill() {
    let _l = daemon_lock();
    let ns = unique_namespace("single");
    let exe = Daemon::executor(&ns, &[]);
    let second = Command::new(bin("executor")).args(["--namespace", &ns, "--no-status", "--run-for", "1"]).output().unwrap();
    assert_eq!(second.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&second.stderr).contains("already running"), "{}", String::from_utf8_lossy(&second.stderr));
    exe.signal(9);
    let _ = exe.wait();
    let again = Command::new(bin("executor")).args(["--namespace", &ns, "--no-status", "--run-for", "1"]).output().unwrap();
    assert!(again.status.success(), "restart after kill -9 failed: {}", String::from_utf8_lossy(&again.stderr));
    let _ = repo_file("configs/cell.toml");
}

#[test]
fn a_sped_up_simulator_runs_a_job_in_contact_faster_than_real_time() {
    // sim.speedup = 8: the loop keeps a virtual clock at its 1 kHz; the job's approach,
    // raster in force control and retreat behave as in real time, only sooner.
    let _l = daemon_lock();
    let ns = unique_namespace("fast");
    let dir = temp_dir("fast");
    let job = small_job(&dir, 0.08, 0.0, 1);
    let exe = Daemon::executor(&ns, &["--sim-speedup", "8"]);
    let t0 = Instant::now();
    let out = planner_run(&job, &ns, &dir).output().unwrap();
    let wall = t0.elapsed().as_secs_f64();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let e = execution(&dir);
    let raster = e["raster_s"].as_f64().unwrap();
    let approach = e["approach_s"].as_f64().unwrap();
    assert!(raster > 1.0, "{e}");
    assert!((e["force_mean_n"].as_f64().unwrap() - 10.0).abs() < 2.0, "force control under speedup: {e}");
    // Loop time covered approach + raster (+ retreat); the wall clock saw a fraction of it
    // (planning and start-up included).
    assert!(wall < 0.6 * (approach + raster), "wall {wall:.2} s for {approach:.2} + {raster:.2} s of loop time");
    exe.signal(15);
    assert!(exe.wait().status.success());
}

#[test]
fn a_simulated_process_trial_is_measured_and_reported_across_processes() {
    // The executor sands a fresh patch of the part for each trial (`--sim-process sanding`)
    // and publishes its measurement once the retreat has switched to free motion; `planner
    // run --await-measurement` waits for it and reports it.
    let _l = daemon_lock();
    let ns = unique_namespace("proc");
    let dir = temp_dir("proc");
    let job = small_job(&dir, 0.08, 0.0, 1);
    let exe = Daemon::executor(&ns, &["--sim-speedup", "8", "--sim-process", "sanding"]);
    let original = std::fs::read_to_string(&job).unwrap();
    assert!(original.contains("normal_force_n = 10.0"));
    let measured = |force: f64| -> Value {
        let text = original.replace("normal_force_n = 10.0", &format!("normal_force_n = {force:.1}"));
        std::fs::write(&job, text).unwrap();
        let out = planner_run(&job, &ns, &dir).args(["--await-measurement", "10"]).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let e = execution(&dir);
        assert!(e["measurement"].is_object(), "no measurement: {e}");
        e["measurement"].clone()
    };
    // 10 N at 50 mm/s over the drum: material comes off, and it burns (the model's limit
    // is 110 °C over 0.2 mm²).
    let hard = measured(10.0);
    assert_eq!(hard["trial_id"], 1);
    assert_eq!(hard["ra_before_m"].as_f64().unwrap(), 90e-6);
    let ra_hard = hard["ra_after_m"].as_f64().unwrap();
    assert!(ra_hard > 0.0 && ra_hard < 0.95 * 90e-6, "{hard}");
    assert!(hard["burnt"].as_bool().unwrap() && hard["peak_temperature_c"].as_f64().unwrap() > 110.0, "{hard}");
    // Gently (1 N, set by the same job's parameters) on the next fresh patch: cooler, and
    // less removed.
    let soft = measured(1.0);
    assert_eq!(soft["ra_before_m"].as_f64().unwrap(), 90e-6, "a fresh patch: {soft}");
    assert!(!soft["burnt"].as_bool().unwrap(), "{soft}");
    assert!(soft["peak_temperature_c"].as_f64().unwrap() < hard["peak_temperature_c"].as_f64().unwrap());
    assert!(soft["ra_after_m"].as_f64().unwrap() > ra_hard, "{soft} vs {hard}");
    exe.signal(15);
    let o = exe.wait();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("trial 1 measured"));
}
