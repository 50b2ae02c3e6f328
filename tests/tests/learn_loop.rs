//! The learner's closed loop across processes: `planner learn --closed-loop sanding` starts
//! a simulating executor (its own process), runs every experiment as a trial over iceoryx2
//! (trajectory + ProcessParams out, the patch's measurement back as Feedback), and uses
//! each measurement as the constraint values of that experiment.

use std::process::Command;

use cell_tests::{bin, daemon_lock, temp_dir, unique_namespace};
use serde_json::Value;

#[test]
fn ten_trials_cross_processes_and_every_measurement_is_used() {
    let _l = daemon_lock();
    let dir = temp_dir("learn-loop");
    let ns = unique_namespace("loop");
    let out = Command::new(bin("planner"))
        .args(["learn", "--closed-loop", "sanding", "--budget", "10", "--speedup", "30", "--namespace", &ns, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("closed-loop-sanding.json")).unwrap()).unwrap();
    let trials = report["trials_this_run"].as_array().unwrap();
    assert_eq!(trials.len(), 10, "{report}");
    assert_eq!(report["experiments"], 10);
    // The learner's file holds the same ten, with the constraint values made from each
    // trial's own measurement.
    let stored: Vec<Value> = std::fs::read_to_string(dir.join("closed-loop-sanding.experiments.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["kind"] == "experiment")
        .collect();
    assert_eq!(stored.len(), 10);
    for (k, (t, e)) in trials.iter().zip(&stored).enumerate() {
        let id = t["trial_id"].as_u64().unwrap();
        assert_eq!(id, 1000 + k as u64, "consecutive trial ids");
        let m = &t["measurement"];
        assert_eq!(m["trial_id"].as_u64().unwrap(), id, "the measurement is this trial's");
        // g₁ = (10 µm − Ra)/10 µm, g₂ = (110 °C − T_peak)/110 °C (negative when burnt).
        let ra = m["ra_after_m"].as_f64().unwrap();
        let peak = m["peak_temperature_c"].as_f64().unwrap();
        let g = e["g"].as_array().unwrap();
        assert!((g[0].as_f64().unwrap() - (10e-6 - ra) / 10e-6).abs() < 1e-9, "trial {id}: {t} vs {e}");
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
}
