//! Helpers for the end-to-end tests: locate (and first build) the `cell`, `planner`,
//! `executor` and `lab` binaries of the same profile, run them with stdin, and find
//! repository files.
//!
//! The tests live in `tests/tests/`; they start the binaries as separate processes, as a
//! user would, and check what comes out against references that do not use our code
//! (the `k` crate's kinematics, closed-form formulas, the path geometry recomputed here).

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::Once;

/// B-spline basis N_{i,p}(s) by the Cox–de Boor recursion, written out here so the checks do
/// not use the planner's splines.
pub fn bspline_basis(i: usize, p: usize, knots: &[f64], s: f64) -> f64 {
    if p == 0 {
        let last = knots[knots.len() - 1];
        let inside = knots[i] <= s && s < knots[i + 1];
        let at_end = s == last && knots[i] < knots[i + 1] && knots[i + 1] == last;
        return if inside || at_end { 1.0 } else { 0.0 };
    }
    let mut v = 0.0;
    let d1 = knots[i + p] - knots[i];
    if d1 > 0.0 {
        v += (s - knots[i]) / d1 * bspline_basis(i, p - 1, knots, s);
    }
    let d2 = knots[i + p + 1] - knots[i + 1];
    if d2 > 0.0 {
        v += (knots[i + p + 1] - s) / d2 * bspline_basis(i + 1, p - 1, knots, s);
    }
    v
}

/// One joint of a trajectory file (`{"degree", "knots", "control_points"}`) at s.
pub fn eval_joint(j: &serde_json::Value, s: f64) -> f64 {
    let p = j["degree"].as_u64().unwrap() as usize;
    let floats = |k: &str| -> Vec<f64> { j[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
    let knots = floats("knots");
    floats("control_points").iter().enumerate().map(|(i, c)| c * bspline_basis(i, p, &knots, s)).sum()
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A repository file.
pub fn repo_file(rel: &str) -> String {
    repo().join(rel).display().to_string()
}

static BUILD: Once = Once::new();

/// Path of a workspace binary in this test's profile, built on first use (a no-op when it is
/// current), so a test never runs a stale binary.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>/deps").to_path_buf();
    BUILD.call_once(|| {
        let mut cmd = Command::new(env!("CARGO"));
        cmd.args(["build", "-p", "finishing-cell", "-p", "planner", "-p", "executor", "-p", "cell-lab"]).current_dir(repo());
        if profile_dir.ends_with("release") {
            cmd.arg("--release");
        }
        let out = cmd.output().expect("run cargo build");
        assert!(out.status.success(), "building the binaries failed:\n{}", String::from_utf8_lossy(&out.stderr));
    });
    let path = profile_dir.join(name);
    assert!(path.exists(), "{} was not built", path.display());
    path
}

/// Runs a binary with arguments and stdin; returns its output.
pub fn run(name: &str, args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(bin(name))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start {name}: {e}"));
    // A process may exit on bad arguments before reading its input: a broken pipe is fine.
    if let Err(e) = child.stdin.take().unwrap().write_all(stdin.as_bytes()) {
        assert_eq!(e.kind(), std::io::ErrorKind::BrokenPipe, "writing stdin of {name}: {e}");
    }
    child.wait_with_output().unwrap()
}

/// Stdout of a successful run as JSON (panics with stderr otherwise).
pub fn run_json(name: &str, args: &[&str], stdin: &str) -> serde_json::Value {
    let out = run(name, args, stdin);
    assert!(out.status.success(), "{name} {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{name} output is not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

/// Daemon tests run one at a time within a test binary (they share the CPUs with a
/// real-time loop).
pub fn daemon_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// A service namespace no other test uses.
pub fn unique_namespace(tag: &str) -> String {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    format!("t{}-{tag}-{}", std::process::id(), N.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
}

/// A job file in `dir` on the default cell with a small raster.
pub fn small_job(dir: &std::path::Path, width: f64, height: f64, passes: usize) -> PathBuf {
    let job = std::fs::read_to_string(repo_file("configs/default_job.toml")).unwrap();
    let job = job
        .replace("cell = \"cell.toml\"", &format!("cell = \"{}\"", repo_file("configs/cell.toml")))
        .replace("width_m = 0.10", &format!("width_m = {width}"))
        .replace("height_m = 0.14", &format!("height_m = {height}"))
        .replace("passes = 5", &format!("passes = {passes}"));
    let path = dir.join("job.toml");
    std::fs::write(&path, job).unwrap();
    path
}

/// A started daemon process that is killed when dropped (if still running).
pub struct Daemon(Option<std::process::Child>);

impl Daemon {
    /// Starts `executor` on `namespace` (extra args appended) and waits until it runs.
    pub fn executor(namespace: &str, extra: &[&str]) -> Daemon {
        let child = Command::new(bin("executor"))
            .args(["--namespace", namespace, "--no-status"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The loop starts within a second; give it margin on a loaded machine.
        std::thread::sleep(std::time::Duration::from_millis(1500));
        Daemon(Some(child))
    }

    /// Wraps another started process.
    pub fn from_child(c: std::process::Child) -> Daemon {
        Daemon(Some(c))
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }

    /// Whether it still runs.
    pub fn running(&mut self) -> bool {
        matches!(self.0.as_mut().unwrap().try_wait(), Ok(None))
    }

    /// Sends a signal by number (9 = SIGKILL, 15 = SIGTERM).
    pub fn signal(&self, sig: i32) {
        let ok = Command::new("kill").arg(format!("-{sig}")).arg(self.pid().to_string()).status().unwrap();
        assert!(ok.success());
    }

    /// Waits for the process to end; returns its output.
    pub fn wait(mut self) -> Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A fresh temporary directory under the target folder.
pub fn temp_dir(tag: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let d = exe.parent().unwrap().join(format!("e2e-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The experiments of a learner's JSON-lines store, in order (its header lines left out).
pub fn stored_experiments(store: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(store)
        .unwrap_or_else(|e| panic!("{}: {e}", store.display()))
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "experiment")
        .collect()
}
