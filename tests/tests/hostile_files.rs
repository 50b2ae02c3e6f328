//! Hostile trajectory files (issue 12: what held up, kept as a regression test): forty ways
//! to break a valid file from `planner plan`, each given to `executor dry-run` — the daemon's
//! checks without a robot. Every one must end within seconds with a refusal (exit 1 or 2) that
//! names what is wrong, never a panic, a hang, or a huge allocation.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cell_tests::{bin, temp_dir};
use serde_json::{Value, json};

/// The base file: the embedded scenario's plan.
fn base(dir: &std::path::Path) -> Value {
    let path = dir.join("base.json");
    let out = Command::new(bin("planner")).args(["plan", "--out"]).arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Runs `executor dry-run` on `text`; (exit code, stderr), or (None, why) when killed after 10 s.
fn dry_run(dir: &std::path::Path, name: &str, text: &str) -> (Option<i32>, String) {
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).unwrap();
    let mut child =
        Command::new(bin("executor")).arg("dry-run").arg(&path).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let t = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code(), err);
        }
        if t.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            let _ = child.wait();
            return (None, "still running after 10 s".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

type Mutation = (&'static str, &'static str, Box<dyn Fn(&mut Value)>);

/// The value that holds the last key of `path` (object keys or array indices).
fn parent<'v>(f: &'v mut Value, path: &[&str]) -> &'v mut Value {
    path[..path.len() - 1].iter().fold(f, |at, k| match k.parse::<usize>() {
        Ok(i) => &mut at[i],
        Err(_) => &mut at[*k],
    })
}

fn set(path: &'static [&'static str], v: Value) -> Box<dyn Fn(&mut Value)> {
    Box::new(move |f: &mut Value| {
        let (at, last) = (parent(f, path), path[path.len() - 1]);
        match last.parse::<usize>() {
            Ok(i) => at[i] = v.clone(),
            Err(_) => at[last] = v.clone(),
        }
    })
}

fn remove(path: &'static [&'static str]) -> Box<dyn Fn(&mut Value)> {
    Box::new(move |f: &mut Value| {
        parent(f, path).as_object_mut().unwrap().remove(path[path.len() - 1]);
    })
}

fn joint0(edit: impl Fn(&mut Value) + 'static) -> Box<dyn Fn(&mut Value)> {
    Box::new(move |f: &mut Value| edit(&mut f["joints"][0]))
}

#[test]
fn forty_hostile_trajectory_files_are_refused_naming_the_defect() {
    let dir = temp_dir("hostile-files");
    let good = base(&dir);
    let (code, err) = dry_run(&dir, "good", &good.to_string());
    assert_eq!(code, Some(0), "the base file is refused: {err}");
    let n_ctrl = good["joints"][0]["control_points"].as_array().unwrap().len();
    let mutations: Vec<Mutation> = vec![
        ("duration-missing", "duration_s", remove(&["duration_s"])),
        ("duration-string", "duration_s", set(&["duration_s"], json!("16"))),
        ("duration-zero", "duration", set(&["duration_s"], json!(0.0))),
        ("duration-negative", "duration", set(&["duration_s"], json!(-1.0))),
        ("duration-tiny", "duration", set(&["duration_s"], json!(1e-300))),
        ("duration-2e5", "duration", set(&["duration_s"], json!(2e5))),
        ("duration-1e9", "duration", set(&["duration_s"], json!(1e9))),
        ("duration-1e300", "duration", set(&["duration_s"], json!(1e300))),
        ("too-fast", "velocity", set(&["duration_s"], json!(0.05))),
        ("profile-unknown", "profile", set(&["timing", "profile"], json!("warp"))),
        ("timing-missing", "timing", remove(&["timing"])),
        ("blend-fraction-negative", "blend_fraction", set(&["timing", "blend_fraction"], json!(-0.1))),
        ("blend-fraction-too-big", "blend_fraction", set(&["timing", "blend_fraction"], json!(0.9))),
        ("start-unknown", "start", set(&["start"], json!("sometime"))),
        ("start-wrong-type", "start", set(&["start"], json!(42))),
        ("joints-empty", "joint", set(&["joints"], json!([]))),
        ("joints-not-a-list", "joints", set(&["joints"], json!({"a": 1}))),
        (
            "joint-duplicated",
            "joint",
            Box::new(|f: &mut Value| {
                let j = f["joints"][0].clone();
                f["joints"][1] = j;
            }),
        ),
        ("joint-unknown", "'nope' is not one of", joint0(|j| j["name"] = json!("nope"))),
        ("joint-name-empty", "name", joint0(|j| j["name"] = json!(""))),
        ("joint-name-too-long", "name", joint0(|j| j["name"] = json!("x".repeat(200)))),
        ("joint-name-missing", "name", joint0(|j| drop(j.as_object_mut().unwrap().remove("name")))),
        ("degree-zero", "degree", joint0(|j| j["degree"] = json!(0))),
        ("degree-nine", "degree", joint0(|j| j["degree"] = json!(9))),
        ("degree-negative", "degree", joint0(|j| j["degree"] = json!(-1))),
        (
            "knots-decreasing",
            "knot",
            joint0(|j| {
                let k = j["knots"].as_array_mut().unwrap();
                let m = k.len() / 2;
                k.swap(m - 2, m + 2);
            }),
        ),
        ("knots-one-short", "knot", joint0(|j| drop(j["knots"].as_array_mut().unwrap().pop()))),
        ("knots-start-late", "knot", joint0(|j| j["knots"][0] = json!(0.1))),
        (
            "knots-end-beyond",
            "knot",
            joint0(|j| {
                let k = j["knots"].as_array_mut().unwrap();
                let last = k.len() - 1;
                k[last] = json!(2.0);
            }),
        ),
        ("knots-missing", "knots", joint0(|j| drop(j.as_object_mut().unwrap().remove("knots")))),
        ("control-points-empty", "control", joint0(|j| j["control_points"] = json!([]))),
        ("control-points-too-many", "control", joint0(|j| j["control_points"] = json!(vec![0.5; 100_000]))),
        ("control-point-huge", "joint 0 'iiwa/iiwa_joint_1'", joint0(|j| j["control_points"][3] = json!(1e308))),
        ("control-point-string", "control_points", joint0(|j| j["control_points"][3] = json!("0.5"))),
        ("control-point-null", "control_points", joint0(|j| j["control_points"][3] = Value::Null)),
        (
            "control-point-beyond-limit",
            "joint 0 'iiwa/iiwa_joint_1'",
            joint0(move |j| j["control_points"][n_ctrl / 2] = json!(9.0)),
        ),
        (
            "degrees-differ",
            "degree",
            Box::new(|f: &mut Value| {
                f["joints"][1]["degree"] = json!(2);
            }),
        ),
        ("params-unknown-mode", "mode", set(&["params"], json!({"mode": "lasers"}))),
    ];
    let texts: Vec<(&str, &str, String)> = vec![
        ("not-json", "", "{".to_string()),
        ("an-array", "", "[1, 2, 3]".to_string()),
        ("binary", "", String::from_utf8_lossy(&[0xff, 0xfe, 0x00, 0x01, 0x7b]).into_owned()),
        ("number-out-of-range", "", good.to_string().replacen("\"duration_s\":", "\"duration_s\":1e999,\"x\":", 1)),
    ];
    let mut failures = Vec::new();
    let mut cases = 0;
    let mut check = |name: &str, want: &str, text: &str| {
        cases += 1;
        let (code, err) = dry_run(&dir, name, text);
        let named = want.is_empty() || err.to_lowercase().contains(&want.to_lowercase());
        if !matches!(code, Some(1) | Some(2)) || err.contains("panicked") || err.trim().is_empty() || !named {
            failures.push(format!("{name}: exit {code:?}, wanted '{want}' in: {}", err.trim()));
        }
    };
    for (name, want, edit) in &mutations {
        let mut f = good.clone();
        edit(&mut f);
        check(name, want, &f.to_string());
    }
    for (name, want, text) in &texts {
        check(name, want, text);
    }
    assert!(cases >= 40, "{cases} cases");
    assert!(failures.is_empty(), "{} of {cases} hostile files not refused properly:\n{}", failures.len(), failures.join("\n"));
}
