//! The ask/tell protocol: the learner drives any experiment (a real cell, another
//! simulator, a test harness) over one JSON object per line.
//!
//! `planner learn --ask-tell --spec SPEC.json`, SPEC.json =
//! `{"lower":[..],"upper":[..],"n_constraints":k,"budget":N,"seed":s}`. The learner writes
//! on stdout and reads one reply line on stdin for each line it writes:
//!
//! | learner writes | client replies |
//! |---|---|
//! | `{"ask":"objective","points":[[..],..]}` | `{"f":[..]}` — the known objective, one value per point (not an experiment) |
//! | `{"ask":"experiment","point":[..]}` | `{"f":v,"g":[..]}` — one experiment; feasible when every g_i ≥ 0 |
//! | | `{"failed":"reason"}` — the experiment could not be run: counted against the budget, no constraint data, never asked again |
//! | `{"done":true,"best":{"point":[..],"f":v},"experiments":n}` | — (`best` is `null` if nothing feasible was found) |
//!
//! **Version 2** is a SPEC with any of the optional fields `names` (one per parameter) and
//! `noise` (`{"alpha":0.05}`, optionally `"sd":[..]`, one measurement's scatter per
//! constraint: the learner's noisy mode, `learn::Noise`). A version 2 learner's last line
//! also carries its recommendation and the failures:
//! `{"done":true,"best":..,"experiments":n,"recommendation":{"point":[..],"f":v,"p_feasible":p,"confident":b,"trials":k,"passed":j}|null,"failed":m}`
//! (`p_feasible`: the predicted probability that the next experiment at the point meets every
//! constraint, `null` without `noise`; `confident`: false when no point is yet sure enough and
//! this is the best guess). A version 1 spec gets version 1 lines, byte for byte.
//!
//! Nothing else is written on stdout; progress goes to stderr. Every experiment is appended
//! to an experiment file ([`super::store`]; default `SPEC.experiments.jsonl` next to the
//! spec) before the next ask, and a restarted learner resumes from it without asking those
//! experiments again (objective asks may repeat: they are cheap). A malformed reply is an
//! error naming the ask and the field; the learner exits and the file keeps every
//! experiment already told.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::learner::{self, Event, Learner, Settings, StopReason};
use super::store::Store;
use super::{LearnError, Oracle, Outcome, Spec};

/// Reads and checks SPEC.json.
pub fn read_spec(path: &Path) -> Result<Spec, LearnError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| LearnError::Spec { field: "--spec".into(), message: format!("{}: {e}", path.display()) })?;
    let spec: Spec = serde_json::from_str(&text)
        .map_err(|e| LearnError::Spec { field: "--spec".into(), message: format!("{}: {e}", path.display()) })?;
    spec.validate()?;
    Ok(spec)
}

/// The default experiment file for a spec file: `name.json` → `name.experiments.jsonl`.
pub fn default_store(spec_path: &Path) -> PathBuf {
    let stem = spec_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "spec".into());
    spec_path.with_file_name(format!("{stem}.experiments.jsonl"))
}

/// The client at the other end of stdin/stdout.
pub struct LineOracle<R, W> {
    input: R,
    output: W,
    asks: usize,
    n_constraints: usize,
}

impl<R: BufRead, W: Write> LineOracle<R, W> {
    /// An oracle over `input` (replies) and `output` (asks).
    pub fn new(input: R, output: W, n_constraints: usize) -> Self {
        LineOracle { input, output, asks: 0, n_constraints }
    }

    fn send(&mut self, v: &Value) -> Result<(), LearnError> {
        writeln!(self.output, "{v}").and_then(|_| self.output.flush()).map_err(|e| LearnError::Oracle(format!("stdout: {e}")))
    }

    /// Sends an ask and returns the reply as a JSON object.
    fn ask(&mut self, v: Value, what: &str) -> Result<serde_json::Map<String, Value>, LearnError> {
        self.asks += 1;
        self.send(&v)?;
        let n = self.asks;
        let mut line = String::new();
        let read = self.input.read_line(&mut line).map_err(|e| LearnError::Oracle(format!("stdin: {e}")))?;
        if read == 0 {
            return Err(LearnError::Oracle(format!("stdin closed while waiting for the reply to ask #{n} ({what})")));
        }
        let shown: String = line.trim().chars().take(120).collect();
        let value: Value = serde_json::from_str(line.trim())
            .map_err(|e| LearnError::Oracle(format!("reply to ask #{n} ({what}) is not valid JSON ({e}): {shown}")))?;
        match value {
            Value::Object(m) => Ok(m),
            _ => Err(LearnError::Oracle(format!("reply to ask #{n} ({what}) must be a JSON object, got: {shown}"))),
        }
    }

    /// Writes the final line (module docs: version 2 adds the recommendation).
    pub fn done(&mut self, learner: &mut Learner) -> Result<(), LearnError> {
        let best = learner.best().map(|b| json!({"point": b.point, "f": b.f})).unwrap_or(Value::Null);
        let n = learner.experiments().len();
        let spec = learner.spec();
        if spec.names.is_none() && spec.noise.is_none() {
            return self.send(&json!({"done": true, "best": best, "experiments": n}));
        }
        let failed = learner.experiments().iter().filter(|e| e.failed.is_some()).count();
        let rec = learner.recommend()?.map_or(
            Value::Null,
            |r| json!({"point": r.point, "f": r.f, "p_feasible": r.p_feasible, "confident": r.confident, "trials": r.trials, "passed": r.passed}),
        );
        self.send(&json!({"done": true, "best": best, "experiments": n, "recommendation": rec, "failed": failed}))
    }
}

fn numbers(m: &serde_json::Map<String, Value>, field: &str, n: usize, what: &str) -> Result<Vec<f64>, LearnError> {
    let v = m.get(field).ok_or_else(|| LearnError::Oracle(format!("reply to ask #{n} ({what}) has no field \"{field}\"")))?;
    let arr = v.as_array().ok_or_else(|| {
        LearnError::Oracle(format!("reply to ask #{n} ({what}): \"{field}\" must be an array of numbers, got {v}"))
    })?;
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                LearnError::Oracle(format!("reply to ask #{n} ({what}): \"{field}\"[{i}] = {x} is not a finite number"))
            })
        })
        .collect()
}

fn only_fields(m: &serde_json::Map<String, Value>, allowed: &[&str], n: usize, what: &str) -> Result<(), LearnError> {
    match m.keys().find(|k| !allowed.contains(&k.as_str())) {
        Some(k) => {
            Err(LearnError::Oracle(format!("reply to ask #{n} ({what}) has an unknown field \"{k}\" (expected {allowed:?})")))
        }
        None => Ok(()),
    }
}

impl<R: BufRead, W: Write> Oracle for LineOracle<R, W> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        let m = self.ask(json!({"ask": "objective", "points": points}), "objective")?;
        let n = self.asks;
        only_fields(&m, &["f"], n, "objective")?;
        let f = numbers(&m, "f", n, "objective")?;
        if f.len() != points.len() {
            return Err(LearnError::Oracle(format!(
                "reply to ask #{n} (objective): \"f\" has {} values for {} points",
                f.len(),
                points.len()
            )));
        }
        Ok(f)
    }

    fn experiment(&mut self, point: &[f64]) -> Result<Outcome, LearnError> {
        let m = self.ask(json!({"ask": "experiment", "point": point}), "experiment")?;
        let n = self.asks;
        if let Some(why) = m.get("failed") {
            only_fields(&m, &["failed"], n, "experiment")?;
            let why = why.as_str().filter(|w| !w.trim().is_empty()).ok_or_else(|| {
                LearnError::Oracle(format!(
                    "reply to ask #{n} (experiment): \"failed\" must be a non-empty string (the reason), got {why}"
                ))
            })?;
            return Err(LearnError::Failed(why.to_string()));
        }
        only_fields(&m, &["f", "g"], n, "experiment")?;
        let f = m.get("f").ok_or_else(|| LearnError::Oracle(format!("reply to ask #{n} (experiment) has no field \"f\"")))?;
        let f = f
            .as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| LearnError::Oracle(format!("reply to ask #{n} (experiment): \"f\" = {f} is not a finite number")))?;
        let g = numbers(&m, "g", n, "experiment")?;
        if g.len() != self.n_constraints {
            return Err(LearnError::Oracle(format!(
                "reply to ask #{n} (experiment): \"g\" has {} values, the spec has n_constraints = {}",
                g.len(),
                self.n_constraints
            )));
        }
        Ok(Outcome { f, g })
    }
}

/// What a peer asked: every experiment (point and what it measured), in order, and its
/// `done` line.
pub type PeerRun = (Vec<(Vec<f64>, Outcome)>, Value);

/// The other side of the protocol: answers the asks of an optimiser that speaks it (a peer
/// such as `planner/peers/nomad.py`, scored against the learner in the same run) from
/// `oracle`, at most `budget` experiments. Returns every experiment it asked, in order, and
/// its `done` line.
pub fn answer_asks(
    from_peer: &mut dyn BufRead,
    to_peer: &mut dyn Write,
    oracle: &mut dyn Oracle,
    budget: usize,
) -> Result<PeerRun, LearnError> {
    let mut asked = Vec::new();
    let mut line = String::new();
    loop {
        line.clear();
        if from_peer.read_line(&mut line).map_err(|e| LearnError::Oracle(format!("peer: {e}")))? == 0 {
            return Err(LearnError::Oracle(format!("the peer ended after {} experiments without a done line", asked.len())));
        }
        let shown: String = line.trim().chars().take(120).collect();
        let v: Value =
            serde_json::from_str(line.trim()).map_err(|e| LearnError::Oracle(format!("peer line is not JSON ({e}): {shown}")))?;
        if v.get("done").is_some() {
            return Ok((asked, v));
        }
        let reply = match v["ask"].as_str() {
            Some("objective") => {
                let points: Vec<Vec<f64>> = serde_json::from_value(v["points"].clone())
                    .map_err(|e| LearnError::Oracle(format!("peer objective ask: {e}: {shown}")))?;
                json!({"f": oracle.objective(&points)?})
            }
            Some("experiment") => {
                if asked.len() >= budget {
                    return Err(LearnError::Oracle(format!("the peer asked for more than its budget of {budget} experiments")));
                }
                let point: Vec<f64> = serde_json::from_value(v["point"].clone())
                    .map_err(|e| LearnError::Oracle(format!("peer experiment ask: {e}: {shown}")))?;
                let o = oracle.experiment(&point)?;
                let reply = json!({"f": o.f, "g": o.g});
                asked.push((point, o));
                reply
            }
            _ => return Err(LearnError::Oracle(format!("the peer wrote an unknown line: {shown}"))),
        };
        writeln!(to_peer, "{reply}").and_then(|_| to_peer.flush()).map_err(|e| LearnError::Oracle(format!("peer: {e}")))?;
    }
}

/// Runs the protocol to the end; returns the learner and why it stopped. `log` receives
/// the progress lines.
pub fn run<R: BufRead, W: Write>(
    spec: Spec,
    store_path: &Path,
    fresh: bool,
    settings: Settings,
    input: R,
    output: W,
    log: &mut dyn Write,
) -> Result<(Learner, StopReason), LearnError> {
    let opened = Store::open(store_path, &spec, fresh)?;
    let mut store = opened.store;
    for r in &opened.repairs {
        let _ = writeln!(log, "learn: warning: {}: {r}", store_path.display());
    }
    if !opened.experiments.is_empty() {
        let _ = writeln!(log, "learn: resuming from {} experiments in {}", opened.experiments.len(), store_path.display());
    }
    let budget = spec.budget;
    let mut learner = Learner::new(spec.clone(), settings)?;
    let mut oracle = LineOracle::new(input, output, spec.n_constraints);
    let reason = learner::run(&mut learner, &mut oracle, opened.experiments, &mut |e| store.append(e), &mut |l, ev| match ev {
        Event::Ran(e) if e.failed.is_some() => {
            let why = e.failed.as_deref().unwrap_or_default();
            let _ =
                writeln!(log, "learn: experiment {}/{budget} could not be run: {why} (counted; not asked again)", e.index + 1);
        }
        Event::Ran(e) => {
            let best = match l.last_recommendation() {
                Some(r) if l.is_noisy() => {
                    format!("recommended {:.6e} (P next {:.3})", r.f, r.p_feasible.unwrap_or(f64::NAN))
                }
                _ => l.best().map(|b| format!("{:.6e}", b.f)).unwrap_or_else(|| "none feasible".into()),
            };
            let _ = writeln!(
                log,
                "learn: experiment {}/{budget} ({:?}) f = {:.6e} {} | best {best} | {} candidates",
                e.index + 1,
                e.phase,
                e.f,
                if e.feasible { "feasible" } else { "infeasible" },
                l.candidate_count()
            );
        }
        Event::Replayed(_) => {}
        Event::Diverged { index } => {
            let _ =
                writeln!(log, "learn: experiment {index} in the file is not the one this learner would choose; using it anyway");
        }
    })?;
    oracle.done(&mut learner)?;
    let _ = writeln!(
        log,
        "learn: {} after {} experiments; results in {}",
        reason.label(),
        learner.experiments().len(),
        store.path().display()
    );
    Ok((learner, reason))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Spec {
        Spec { lower: vec![0.0, 0.0], upper: vec![1.0, 1.0], n_constraints: 1, budget: 12, seed: 0, ..Default::default() }
    }

    /// Answers every ask for f = x + y, g = x² + y² − 0.5.
    fn answer(line: &str) -> String {
        let v: Value = serde_json::from_str(line).unwrap();
        match v["ask"].as_str() {
            Some("objective") => {
                let f: Vec<f64> =
                    v["points"].as_array().unwrap().iter().map(|p| p[0].as_f64().unwrap() + p[1].as_f64().unwrap()).collect();
                json!({"f": f}).to_string()
            }
            Some("experiment") => {
                let (x, y) = (v["point"][0].as_f64().unwrap(), v["point"][1].as_f64().unwrap());
                json!({"f": x + y, "g": [x * x + y * y - 0.5]}).to_string()
            }
            _ => panic!("unexpected {line}"),
        }
    }

    /// Replays a scripted conversation: the client's replies are computed from the asks of a
    /// first run, then fed back in order.
    #[test]
    fn malformed_replies_are_named_errors() {
        let dir = std::env::temp_dir().join(format!("asktell_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cases = [
            ("not json", "is not valid JSON"),
            ("[1,2]", "must be a JSON object"),
            ("{\"f\":1}", "has no field \"g\""),
            ("{\"f\":1,\"g\":[1,2]}", "\"g\" has 2 values, the spec has n_constraints = 1"),
            ("{\"f\":\"x\",\"g\":[1]}", "\"f\" = \"x\" is not a finite number"),
            ("{\"f\":1,\"g\":[1],\"h\":0}", "unknown field \"h\""),
            ("", "stdin closed"),
        ];
        for (i, (reply, msg)) in cases.iter().enumerate() {
            let path = dir.join(format!("{i}.jsonl"));
            // The first ask is a design experiment (no objective ask comes first).
            let input = std::io::Cursor::new(format!("{reply}\n").trim_start_matches('\n').to_string());
            let mut out = Vec::new();
            let e = run(spec(), &path, false, Settings::default(), input, &mut out, &mut std::io::sink()).err().unwrap();
            assert!(e.to_string().contains(msg), "reply {reply:?}: {e}");
            assert!(e.to_string().contains("ask #1"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_scripted_client_gets_the_answer() {
        // A client thread answering over pipes.
        let dir = std::env::temp_dir().join(format!("asktell_ok_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("e.jsonl");
        let (to_client_r, to_client_w) = std::io::pipe().unwrap();
        let (to_learner_r, to_learner_w) = std::io::pipe().unwrap();
        let client = std::thread::spawn(move || {
            let mut r = std::io::BufReader::new(to_client_r);
            let mut w = to_learner_w;
            let mut done = None;
            let mut line = String::new();
            while r.read_line(&mut line).unwrap() > 0 {
                let v: Value = serde_json::from_str(&line).unwrap();
                if v.get("done").is_some() {
                    done = Some(v);
                    break;
                }
                writeln!(w, "{}", answer(&line)).unwrap();
                line.clear();
            }
            done.unwrap()
        });
        let (l, _) = run(
            spec(),
            &path,
            false,
            Settings::default(),
            std::io::BufReader::new(to_learner_r),
            to_client_w,
            &mut std::io::sink(),
        )
        .unwrap();
        let done = client.join().unwrap();
        assert_eq!(done["experiments"], 12);
        assert_eq!(done["best"]["f"].as_f64().unwrap(), l.best().unwrap().f);
        assert_eq!(l.experiments().len(), 12);
        // Version 1: the last line has exactly the three fields it always had.
        assert_eq!(done.as_object().unwrap().len(), 3, "{done}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A version 2 client that cannot run every third experiment: the failures are counted
    /// against the budget, never asked again, reported, and survive a resume.
    #[test]
    fn failed_experiments_count_and_survive_resume() {
        let dir = std::env::temp_dir().join(format!("asktell_failed_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("e.jsonl");
        let v2 = Spec { names: Some(vec!["x".into(), "y".into()]), noise: Some(crate::learn::Noise::fitted()), ..spec() };
        // Replies for as many asks as the learner makes; every third experiment fails.
        let conversation = |spec: Spec| {
            let (to_client_r, to_client_w) = std::io::pipe().unwrap();
            let (to_learner_r, to_learner_w) = std::io::pipe().unwrap();
            let client = std::thread::spawn(move || {
                let mut r = std::io::BufReader::new(to_client_r);
                let mut w = to_learner_w;
                let (mut line, mut experiments, mut asked) = (String::new(), 0, Vec::new());
                while r.read_line(&mut line).unwrap() > 0 {
                    let v: Value = serde_json::from_str(&line).unwrap();
                    if v.get("done").is_some() {
                        return (v, asked);
                    }
                    if v["ask"] == "experiment" {
                        experiments += 1;
                        asked.push(v["point"].clone());
                        if experiments % 3 == 0 {
                            writeln!(w, "{}", json!({"failed": "the fixture was not ready"})).unwrap();
                            line.clear();
                            continue;
                        }
                    }
                    writeln!(w, "{}", answer(&line)).unwrap();
                    line.clear();
                }
                panic!("no done line");
            });
            let r = run(
                spec,
                &path,
                false,
                Settings::default(),
                std::io::BufReader::new(to_learner_r),
                to_client_w,
                &mut std::io::sink(),
            );
            (r, client.join().unwrap())
        };
        let (r, (done, asked)) = conversation(v2.clone());
        let (l, reason) = r.unwrap();
        assert_eq!(reason, StopReason::Budget);
        assert_eq!(done["experiments"], 12);
        assert_eq!(done["failed"], 4, "{done}");
        assert!(done.get("recommendation").is_some(), "{done}");
        let failed: Vec<&Value> = asked.iter().skip(2).step_by(3).collect();
        for (i, p) in asked.iter().enumerate() {
            // A failed point is never asked again.
            if failed.contains(&p) {
                assert_eq!(asked.iter().filter(|q| *q == p).count(), 1, "experiment {i} at {p} asked again");
            }
        }
        assert_eq!(l.experiments().iter().filter(|e| e.failed.is_some()).count(), 4);
        // Resume with a larger budget: the file's 12 (4 failed) are replayed, not asked.
        let (r, (done, asked)) = conversation(Spec { budget: 14, ..v2 });
        let (l, _) = r.unwrap();
        assert_eq!(asked.len(), 2, "only the new experiments are asked: {asked:?}");
        assert_eq!(done["experiments"], 14);
        let failed_now = l.experiments().iter().filter(|e| e.failed.is_some()).count();
        assert!(failed_now >= 4, "the failures survive the resume: {failed_now}");
        assert_eq!(l.experiments()[2].failed.as_deref(), Some("the fixture was not ready"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
