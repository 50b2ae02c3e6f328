//! The learner's closed loop across processes: `planner learn --closed-loop sanding` starts
//! a simulating executor (its own process), runs every experiment as a trial over iceoryx2
//! (trajectory + ProcessParams out, the patch's measurement back as Feedback), and uses
//! each measurement as the constraint values of that experiment. The same trials run in
//! this process on the offline cell (the executor's controller and simulator stepped in line,
//! `lab::cell_trials::CellTrials`) measure alike: the figures scored offline are the
//! closed loop's.

use std::process::Command;

use cell_tests::{bin, daemon_lock, temp_dir, unique_namespace};
use serde_json::Value;

/// `planner learn --closed-loop PROCESS --budget N` (no confirmation, 30×) in its own folder
/// and namespace: the folder, the JSON report and the planner's stderr.
fn closed_loop(process: &str, budget: usize) -> (std::path::PathBuf, Value, String) {
    let dir = temp_dir(&format!("learn-{process}"));
    let ns = unique_namespace(process);
    let n = budget.to_string();
    let out = Command::new(bin("planner"))
        .args(["learn", "--closed-loop", process, "--budget", &n, "--confirm", "0", "--speedup", "30", "--namespace", &ns])
        // The chapter's design exactly: the test pairs up its corners below.
        .args(["--design", "table-7-1"])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    let report = std::fs::read_to_string(dir.join(format!("closed-loop-{process}.json"))).unwrap();
    (dir, serde_json::from_str(&report).unwrap(), err)
}

#[test]
fn ten_trials_cross_processes_and_every_measurement_is_used() {
    let _l = daemon_lock();
    let (dir, report, err) = closed_loop("sanding", 10);
    let trials = report["trials_this_run"].as_array().unwrap();
    assert_eq!(trials.len(), 10, "{report}");
    assert_eq!(report["experiments"], 10);
    // The learner's file holds the same ten, with the constraint values made from each
    // trial's own measurement.
    let stored = cell_tests::stored_experiments(&dir.join("closed-loop-sanding.experiments.jsonl"));
    assert_eq!(stored.len(), 10);
    for (k, (t, e)) in trials.iter().zip(&stored).enumerate() {
        let id = t["trial_id"].as_u64().unwrap();
        assert_eq!(id, 1000 + k as u64, "consecutive trial ids");
        let m = &t["measurement"];
        assert_eq!(m["trial_id"].as_u64().unwrap(), id, "the measurement is this trial's");
        // g₁ = ln(10 µm / Ra), g₂ = (110 °C − T_peak)/110 °C (negative when burnt).
        let ra = m["ra_after_m"].as_f64().unwrap();
        let peak = m["peak_temperature_c"].as_f64().unwrap();
        let g = e["g"].as_array().unwrap();
        assert!((g[0].as_f64().unwrap() - (10e-6 / ra).ln()).abs() < 1e-9, "trial {id}: {t} vs {e}");
        let burn = (110.0 - peak) / 110.0;
        let g2 = g[1].as_f64().unwrap();
        if m["burnt"].as_bool().unwrap() {
            assert!(g2 < 0.0);
        } else {
            assert!((g2 - burn).abs() < 1e-9);
        }
        assert_eq!(e["point"], t["point"]);
        assert_eq!(e["feasible"].as_bool().unwrap(), g.iter().all(|v| v.as_f64().unwrap() >= 0.0));
        // Never rougher than the raw 90 µm (below the threshold pressure nothing comes off).
        assert!(ra > 0.0 && ra < 90.5e-6, "trial {id}: Ra {ra}");
        // The executor measured it (its log is on our stderr).
        assert!(err.contains(&format!("trial {id} measured")), "{err}");
    }
    let sanded = trials.iter().filter(|t| t["measurement"]["ra_after_m"].as_f64().unwrap() < 80e-6).count();
    assert!(sanded >= 3, "only {sanded} of 10 trials removed material: {trials:?}");
    // Slower feed removes more at the same force: the design's corners pair up that way
    // (v = 0.005 vs 0.05 with everything else equal).
    let at = |v: f64, f: f64, kz: f64, kxy: f64| {
        trials.iter().find(|t| {
            let p: Vec<f64> = t["point"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            (p[0] - v).abs() < 1e-12 && (p[1] - f).abs() < 1e-12 && (p[2] - kz).abs() < 1e-9 && (p[3] - kxy).abs() < 1e-9
        })
    };
    if let (Some(slow), Some(fast)) = (at(0.005, 0.25, 200.0, 200.0), at(0.05, 0.25, 200.0, 200.0)) {
        let ra = |t: &Value| t["measurement"]["ra_after_m"].as_f64().unwrap();
        assert!(ra(slow) < ra(fast), "slow {} vs fast {}", ra(slow), ra(fast));
    } else {
        panic!("the design's first corners are missing: {trials:?}");
    }
    // The same ten on the offline cell, on the same patches (the spawned executor's k-th
    // patch has seed 1 + k): the physics agrees. Every move carries its parameters, applied by
    // the executor in the cycle the move starts, so only the simulator's sensor noise (drawn
    // every cycle, also while the executor waited for the first move) differs.
    let cells = lab::cell_trials::CellTrials::new(planner::job::Job::load(shared::embedded::FileRef::default_job()).unwrap());
    let problem = planner::job::ProcessProblem::sanding();
    let mut agree = 0;
    for (k, t) in trials.iter().enumerate() {
        let p: Vec<f64> = t["point"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let off = cells.run(&problem, &p, 1 + k as u64).unwrap();
        let ra = t["measurement"]["ra_after_m"].as_f64().unwrap();
        let close = (off.measurement.ra_after_m - ra).abs() <= 0.05 * ra + 0.2e-6;
        let same_burn = off.measurement.burnt == t["measurement"]["burnt"].as_bool().unwrap();
        eprintln!("trial {k}: Ra {:.2} µm across processes, {:.2} µm offline", ra * 1e6, off.measurement.ra_after_m * 1e6);
        agree += usize::from(close && same_burn);
    }
    assert!(agree >= 9, "only {agree} of 10 trials measure alike offline and across processes");
}

#[test]
fn scrubbing_trials_cross_processes_with_their_oscillation() {
    let _l = daemon_lock();
    let (_, report, _) = closed_loop("scrubbing", 4);
    let trials = report["trials_this_run"].as_array().unwrap();
    assert_eq!(trials.len(), 4, "{report}");
    let cells = lab::cell_trials::CellTrials::new(planner::job::Job::load(shared::embedded::FileRef::default_job()).unwrap());
    let problem = planner::job::ProcessProblem::scrubbing();
    for (k, t) in trials.iter().enumerate() {
        let m = &t["measurement"];
        let y = m["cleaned_fraction"].as_f64().unwrap();
        let d = m["damaged_fraction"].as_f64().unwrap();
        assert!(y > 0.0 && y <= 1.0 && (0.0..=1.0).contains(&d), "trial {k}: {t}");
        // g₁ = Y − 0.96, g₂ = 0.1 − damaged fraction.
        let g: Vec<f64> = t["g"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!((g[0] - (y - 0.96)).abs() < 1e-12, "trial {k}: {t}");
        assert!(if m["damaged"].as_bool().unwrap() { g[1] < 0.0 } else { (g[1] - (0.1 - d)).abs() < 1e-12 });
        // The point's five parameters went out: the feed is v·0.25 m/s.
        let p: Vec<f64> = t["point"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert_eq!(p.len(), 5);
        assert!((t["feed_mps"].as_f64().unwrap() - 0.25 * p[0]).abs() < 1e-12);
        // And the offline cell cleans the same patch alike.
        let off = cells.run(&problem, &p, 1 + k as u64).unwrap();
        assert!(
            (off.measurement.cleaned_fraction - y).abs() < 0.05,
            "trial {k}: {y} across processes, {} offline",
            off.measurement.cleaned_fraction
        );
    }
    // The oscillation reaches the controller: the same trial with a 20 N, 3 Hz sideways
    // force cleans differently from one without.
    let with = cells.run(&problem, &[0.3, 11.25, 3500.0, 3.0, 20.0], 1).unwrap().measurement;
    let without = cells.run(&problem, &[0.3, 11.25, 3500.0, 3.0, 0.0], 1).unwrap().measurement;
    assert!(
        (with.cleaned_fraction - without.cleaned_fraction).abs() > 1e-3,
        "the oscillation changed nothing: {with:?} vs {without:?}"
    );
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(child) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        // "pid (comm) state ppid ...": the name may hold spaces, so split after the last ')'.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else { continue };
        if rest.split_whitespace().nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(pid) {
            out.push(child);
        }
    }
    out
}

/// The executor a learning session started is killed (SIGKILL) with a trial in flight: the
/// session records that trial as faulted, starts a new executor (logged), and runs the rest of
/// its budget on it with every later trial measured.
#[test]
fn a_killed_own_executor_is_restarted_and_the_session_goes_on() {
    let _l = daemon_lock();
    let dir = temp_dir("learn-restart");
    let ns = unique_namespace("restart");
    let budget = 6;
    let stderr = std::fs::File::create(dir.join("planner.stderr")).unwrap();
    let planner = Command::new(bin("planner"))
        .args(["learn", "--closed-loop", "sanding", "--budget", &budget.to_string(), "--confirm", "0", "--speedup", "10"])
        .args(["--namespace", &ns])
        .arg("--out")
        .arg(&dir)
        .stdin(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let mut planner = cell_tests::Daemon::from_child(planner);
    let store = dir.join("closed-loop-sanding.experiments.jsonl");
    let stored = |store: &std::path::Path| {
        std::fs::read_to_string(store).map_or(0, |t| t.lines().filter(|l| l.contains("\"experiment\"")).count())
    };
    // Two trials measured, then the third is planned and under way.
    let t0 = std::time::Instant::now();
    while stored(&store) < 2 {
        assert!(planner.running(), "{}", std::fs::read_to_string(dir.join("planner.stderr")).unwrap());
        assert!(t0.elapsed().as_secs() < 300, "no two trials within 300 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(700));
    let first = children_of(planner.pid());
    assert_eq!(first.len(), 1, "the planner's children: {first:?}");
    let ok = Command::new("kill").arg("-9").arg(first[0].to_string()).status().unwrap();
    assert!(ok.success());
    let out = planner.wait();
    let err = std::fs::read_to_string(dir.join("planner.stderr")).unwrap();
    assert!(out.status.success(), "{err}");
    assert!(err.contains("started it again (restart 1 of at most 3"), "{err}");

    let report: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("closed-loop-sanding.json")).unwrap()).unwrap();
    let trials = report["trials_this_run"].as_array().unwrap();
    assert_eq!(trials.len(), budget, "{report}");
    assert_eq!(report["faulted_trials"], 1, "{report}");
    let faulted: Vec<usize> = (0..budget).filter(|&k| !trials[k]["fault"].is_null()).collect();
    assert_eq!(faulted.len(), 1, "{report}");
    let k = faulted[0];
    assert_eq!(k, 2, "the trial in flight was the third: {report}");
    let why = trials[k]["fault"].as_str().unwrap();
    assert!(why.contains("the executor") && why.contains("during the trial"), "{why}");
    // Every other trial was measured, on the first executor or the new one.
    for (j, t) in trials.iter().enumerate().filter(|(j, _)| *j != k) {
        assert_eq!(t["measurement"]["trial_id"], t["trial_id"], "trial {j}: {t}");
        assert!(t["measurement"]["ra_after_m"].as_f64().is_some_and(|r| r > 0.0), "trial {j}: {t}");
    }
    assert_eq!(cell_tests::stored_experiments(&store).len(), budget);
    // The executor log says where the new one starts.
    let log = std::fs::read_to_string(dir.join("executor.log")).unwrap();
    assert!(log.contains("the planner restarts the executor"), "{log}");
}
