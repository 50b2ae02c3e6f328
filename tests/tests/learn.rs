//! `planner learn --ask-tell` as a process, driven by a client in the test: a known problem
//! is solved, a SIGKILLed learner resumes from its experiment file without repeating an
//! experiment, and bad replies or specs end with clear errors while the file keeps every
//! experiment told.
//!
//! The problem (CEC2006 g11 with the equality relaxed, TP3): minimise f = x₁² + (x₂ − 1)²
//! on [−1, 1]² subject to g = x₁² − x₂ ≥ 0. Analytic optimum f* = 0.75 at (±1/√2, ½).

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use cell_tests::{bin, temp_dir};
use serde_json::{Value, json};

fn f(x: &[f64]) -> f64 {
    x[0] * x[0] + (x[1] - 1.0).powi(2)
}

fn g(x: &[f64]) -> f64 {
    x[0] * x[0] - x[1]
}

fn point(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

struct Learner {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Learner {
    fn start(dir: &std::path::Path, spec: &std::path::Path) -> Learner {
        let stderr = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("stderr.txt")).unwrap();
        let mut child = Command::new(bin("planner"))
            .args(["learn", "--ask-tell", "--spec"])
            .arg(spec)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Learner { child, stdin, stdout }
    }

    /// The next line the learner writes (None at EOF).
    fn next(&mut self) -> Option<Value> {
        let mut line = String::new();
        if self.stdout.read_line(&mut line).unwrap() == 0 {
            return None;
        }
        Some(serde_json::from_str(&line).unwrap_or_else(|e| panic!("stdout line is not JSON ({e}): {line}")))
    }

    fn reply(&mut self, v: &str) {
        writeln!(self.stdin, "{v}").unwrap();
        self.stdin.flush().unwrap();
    }

    /// Answers asks until `stop_after` experiments were answered (then returns the next
    /// unanswered experiment ask) or the learner is done (returns the done line).
    fn drive(&mut self, stop_after: Option<usize>, asked: &mut Vec<Vec<f64>>) -> Value {
        let mut answered = 0;
        loop {
            let v = self.next().expect("learner ended without a done line");
            if v.get("done").is_some() {
                return v;
            }
            match v["ask"].as_str() {
                Some("objective") => {
                    let fs: Vec<f64> = v["points"].as_array().unwrap().iter().map(|p| f(&point(p))).collect();
                    self.reply(&json!({ "f": fs }).to_string());
                }
                Some("experiment") => {
                    if stop_after == Some(answered) {
                        return v;
                    }
                    let x = point(&v["point"]);
                    self.reply(&json!({"f": f(&x), "g": [g(&x)]}).to_string());
                    asked.push(x);
                    answered += 1;
                }
                other => panic!("unexpected ask {other:?}: {v}"),
            }
        }
    }
}

fn experiment_lines(store: &std::path::Path) -> Vec<Value> {
    cell_tests::stored_experiments(store)
}

#[test]
fn solves_a_known_problem_and_resumes_after_a_kill() {
    let dir = temp_dir("learn-resume");
    let spec = dir.join("g11.json");
    std::fs::write(
        &spec,
        json!({"lower": [-1.0, -1.0], "upper": [1.0, 1.0], "n_constraints": 1, "budget": 40, "seed": 0}).to_string(),
    )
    .unwrap();
    let store = dir.join("g11.experiments.jsonl");

    // First run: 15 experiments, then SIGKILL while the 16th is being asked.
    let mut first = Vec::new();
    let mut l = Learner::start(&dir, &spec);
    let pending = l.drive(Some(15), &mut first);
    assert_eq!(pending["ask"], "experiment");
    l.child.kill().unwrap();
    l.child.wait().unwrap();
    let lines = experiment_lines(&store);
    assert_eq!(lines.len(), 15, "every told experiment is on disk before the next ask");
    for (i, (line, x)) in lines.iter().zip(&first).enumerate() {
        assert_eq!(line["index"], i);
        assert_eq!(point(&line["point"]), *x);
        assert_eq!(line["g"][0].as_f64().unwrap(), g(x));
    }

    // Second run: resumes, never asks one of the first 15 experiments again.
    let mut second = Vec::new();
    let mut l = Learner::start(&dir, &spec);
    let done = l.drive(None, &mut second);
    assert!(l.child.wait().unwrap().success());
    for x in &second {
        assert!(!first.contains(x), "experiment {x:?} was repeated after the restart");
    }
    // The experiment the killed learner had asked but never got is the first one asked again.
    assert_eq!(second.first(), Some(&point(&pending["point"])));
    let n = done["experiments"].as_u64().unwrap() as usize;
    assert_eq!(n, 15 + second.len());
    assert_eq!(experiment_lines(&store).len(), n);
    assert!(n <= 40);

    // The answer: feasible by our own check, within 1 % of the analytic optimum.
    let best = point(&done["best"]["point"]);
    let fb = done["best"]["f"].as_f64().unwrap();
    assert_eq!(fb, f(&best));
    assert!(g(&best) >= 0.0, "best point {best:?} is infeasible");
    assert!(fb <= 0.75 * 1.01, "best f = {fb}, f* = 0.75");
    // And it is the best feasible experiment of all that were told.
    let all_best = first.iter().chain(&second).filter(|x| g(x) >= 0.0).map(|x| f(x)).fold(f64::INFINITY, f64::min);
    assert_eq!(fb, all_best);
    let stderr = std::fs::read_to_string(dir.join("stderr.txt")).unwrap();
    assert!(stderr.contains("resuming from 15 experiments"), "{stderr}");
}

#[test]
fn a_malformed_reply_is_a_clear_error_and_keeps_the_experiments() {
    let dir = temp_dir("learn-bad-reply");
    let spec = dir.join("p.json");
    std::fs::write(
        &spec,
        json!({"lower": [-1.0, -1.0], "upper": [1.0, 1.0], "n_constraints": 1, "budget": 30, "seed": 0}).to_string(),
    )
    .unwrap();
    let mut l = Learner::start(&dir, &spec);
    let mut told = Vec::new();
    let pending = l.drive(Some(5), &mut told);
    assert_eq!(pending["ask"], "experiment");
    l.reply("{\"f\": 1.0, \"g\": \"oops\"}");
    let status = l.child.wait().unwrap();
    assert!(!status.success());
    let stderr = std::fs::read_to_string(dir.join("stderr.txt")).unwrap();
    assert!(stderr.contains("reply to ask #6 (experiment): \"g\" must be an array of numbers"), "{stderr}");
    assert!(stderr.contains("kept in"), "{stderr}");
    assert_eq!(experiment_lines(&dir.join("p.experiments.jsonl")).len(), 5);
}

#[test]
fn bad_specs_name_the_field() {
    let dir = temp_dir("learn-bad-spec");
    for (spec, msg) in [
        (json!({"lower": [0.0], "upper": [0.0], "n_constraints": 1, "budget": 5}), "upper[0]"),
        (json!({"lower": [0.0, 0.0], "upper": [1.0], "n_constraints": 1, "budget": 5}), "has 1 values but lower has 2"),
        (json!({"lower": [0.0], "upper": [1.0], "n_constraints": 1, "budget": 0}), "budget"),
        (json!({"lower": [0.0], "upper": [1.0], "n_constraints": 1, "budget": 5, "sed": 1}), "unknown field `sed`"),
        (json!({"lower": [0.0], "upper": [1.0], "budget": 5}), "missing field `n_constraints`"),
    ] {
        let path = dir.join("s.json");
        std::fs::write(&path, spec.to_string()).unwrap();
        let out = Command::new(bin("planner"))
            .args(["learn", "--ask-tell", "--spec"])
            .arg(&path)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(out.stdout.is_empty(), "nothing but protocol lines on stdout");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(msg), "spec {spec}: {stderr}");
    }
}

#[test]
fn single_trials_and_bad_learn_commands_name_what_is_wrong() {
    let dir = temp_dir("learn-bad-commands");
    for (bin_name, args, msg) in [
        ("lab", vec!["try-point", "sanding", "0.01,1.0"], "2 values given, sanding has 4 parameters"),
        ("lab", vec!["try-point", "sanding", "0.01,1.0,3,800"], "k_z_N_per_m = 3 is outside the box [200, 5000]"),
        ("lab", vec!["try-point", "sanding", "--trials", "dream", "0.01,1,400,800"], "invalid value 'dream' for '--trials"),
        ("planner", vec!["learn", "--closed-loop", "polishing"], "invalid value 'polishing' for '--closed-loop <PROCESS>'"),
        (
            "planner",
            vec!["learn", "--closed-loop", "sanding", "--speedup", "500", "--no-spawn"],
            "--speedup 500 must lie in [1, 100]",
        ),
        ("planner", vec!["learn"], "choose a mode"),
    ] {
        let out = Command::new(bin(bin_name)).current_dir(&dir).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(msg), "{args:?}: {stderr}");
    }
    // A trial at a point: the cell's own trial on patch 1, the objective the job's weights give.
    let out = Command::new(bin("lab")).args(["try-point", "sanding", "0.01,1.0,400,800", "--seeds", "1"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    // f = −0.01/0.05 + 1/3 + 0.5·400/5000.
    let f = -0.01 / 0.05 + 1.0 / 3.0 + 0.5 * 400.0 / 5000.0;
    assert!(text.contains(&format!("f = {f:.5}")), "{text}");
    let line = text.lines().find(|l| l.starts_with("patch 1:")).expect("one trial");
    // 1 N at 2.5 mm/s takes the raw 90 µm below 10 µm (PROCESS_MODEL.md §6's calibration).
    let ra: f64 = line.split("Ra ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(ra > 0.0 && ra < 10.0, "{line}");
}
