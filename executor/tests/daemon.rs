//! The daemon's start-up and its command line: refusals are typed ([`StartError`], matched by
//! variant here), a second executor on a served cell is refused, `--config` is the file the
//! daemon runs with, and `--log-file` receives the log.
//!
//! Each test uses a namespace of its own, so they run side by side and beside other daemons.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use executor::config::{ConfigError, ExecutorConfig};
use executor::daemon::{self, DaemonOptions, StartError};
use shared::embedded::FileRef;

fn namespace(what: &str) -> String {
    format!("exectest-{what}-{}", std::process::id())
}

fn temp_dir(what: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("executor-test-{what}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Settings that ask the OS for nothing (no FIFO priority, pinning or locked memory): a test
/// daemon should not compete with other tests for the loop's CPU.
fn quiet_config() -> ExecutorConfig {
    let mut c = ExecutorConfig::default();
    c.loop_.fifo_priority = 0;
    c.loop_.cpu = -1;
    c.loop_.lock_memory = false;
    c.telemetry.status_line = false;
    c
}

fn options(ns: &str, config: ExecutorConfig, run_for_s: Option<f64>, stop: Option<Arc<AtomicBool>>) -> DaemonOptions {
    DaemonOptions {
        cell: FileRef::default_cell(),
        config,
        ipc: FileRef::default_ipc(),
        namespace: Some(ns.to_string()),
        run_for_s,
        ingest_poll_us: 1000,
        stop,
    }
}

/// Whether an executor's ingest subscribes to the trajectories of `ns` (what the daemon's
/// own probe looks at), seen from a node of this test.
fn served(ns: &str) -> bool {
    use iceoryx2::service::port_factory::PortFactory as _;
    let ipc = shared::ipc::load_config(&FileRef::default_ipc()).unwrap();
    let node = shared::ipc::node(&ipc, "executor-test-probe").unwrap();
    let f = shared::ipc::open::<shared::msg::Trajectory>(&node, ns, shared::ipc::service::TRAJECTORY).unwrap();
    f.dynamic_config().number_of_subscribers() > 0
}

#[test]
fn a_second_executor_on_a_served_cell_is_refused_already_running() {
    let ns = namespace("twice");
    let stop = Arc::new(AtomicBool::new(false));
    let first = {
        let (ns, stop) = (ns.clone(), Arc::clone(&stop));
        std::thread::spawn(move || daemon::run(options(&ns, quiet_config(), None, Some(stop))))
    };
    let t = Instant::now();
    while !served(&ns) {
        assert!(t.elapsed() < Duration::from_secs(20), "the first executor never served cell/{ns}/*");
        assert!(!first.is_finished(), "the first executor ended: {:?}", first.join().unwrap().err());
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = daemon::run(options(&ns, quiet_config(), Some(0.5), None));
    let e = second.expect_err("a second executor started beside the first");
    // Refused on the cell's lock, naming the holder (this process: the lock is per open file).
    assert!(
        matches!(&e, StartError::AlreadyRunning { namespace, pid, .. } if *namespace == ns && *pid == Some(std::process::id())),
        "{e:?}"
    );
    assert!(e.to_string().contains("already running") && e.to_string().contains(&format!("cell/{ns}/*")), "{e}");
    assert_eq!(executor::cli::exit_code(&e), 2);
    // The first one is unharmed by the refusal and stops cleanly.
    assert!(!first.is_finished());
    stop.store(true, Ordering::Relaxed);
    let report = first.join().unwrap().unwrap();
    assert!(report.timing.cycles > 0, "{}", report.timing.summary());
}

#[test]
fn bad_files_and_settings_are_typed_refusals_before_anything_starts() {
    let dir = temp_dir("refusals");
    let ns = namespace("refusals");
    // Settings built in code are checked too.
    let mut cfg = quiet_config();
    cfg.start.queue_depth = 0;
    let e = daemon::run(options(&ns, cfg, Some(0.1), None)).err().unwrap();
    let StartError::Config(ConfigError::Value { file: None, error }) = &e else { panic!("{e:?}") };
    assert_eq!(error.field, "start.queue_depth");
    // A cell file that is not one.
    let cell = dir.join("cell.toml");
    std::fs::write(&cell, "[robot]\nnothing = 1\n").unwrap();
    let e =
        daemon::run(DaemonOptions { cell: FileRef::disk(&cell), ..options(&ns, quiet_config(), Some(0.1), None) }).err().unwrap();
    assert!(matches!(e, StartError::Cell(_)), "{e:?}");
    // iceoryx2 settings with an unknown key.
    let ipc = dir.join("ipc.toml");
    std::fs::write(&ipc, "[global]\nno-such-key = 1\n").unwrap();
    let e =
        daemon::run(DaemonOptions { ipc: FileRef::disk(&ipc), ..options(&ns, quiet_config(), Some(0.1), None) }).err().unwrap();
    assert!(matches!(e, StartError::Ipc(_)), "{e:?}");
    assert!(!served(&ns), "nothing was left serving cell/{ns}/*");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn executor(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_executor"));
    c.args(args).env_remove("RUST_LOG");
    c
}

/// The `N` of "stopped cleanly; N cycles, ..." in a log.
fn cycles(log: &str) -> u64 {
    let line = log.lines().find(|l| l.contains("executor: stopped cleanly;")).unwrap_or_else(|| panic!("no end line in:\n{log}"));
    let rest = line.split("stopped cleanly; ").nth(1).unwrap();
    rest.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn run_with_a_config_file_uses_its_values() {
    let dir = temp_dir("config");
    let shipped = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/executor.toml")).unwrap();
    assert!(shipped.contains("\nrate_hz = 1000.0 "), "the line this test edits changed");
    let file = dir.join("executor.toml");
    std::fs::write(&file, shipped.replace("\nrate_hz = 1000.0 ", "\nrate_hz = 500.0 ")).unwrap();
    let ns = namespace("config");
    let o = executor(&["run", "--config", file.to_str().unwrap(), "--namespace", &ns, "--no-status", "--run-for", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("services cell/{ns}/*, 500 Hz")), "the start-up line names the file's rate: {err}");
    // 1 s of loop time at 500 Hz, and the stop after it (at most 3 s): the loop ran at the
    // file's rate, not the default 1000 Hz.
    let n = cycles(&err);
    assert!((500..2000).contains(&n), "{n} cycles: {err}");
    // A value the rules refuse: exit 2, the file, field and value named.
    std::fs::write(&file, shipped.replace("\nrate_hz = 1000.0 ", "\nrate_hz = 50000.0 ")).unwrap();
    let o = executor(&["run", "--config", file.to_str().unwrap(), "--namespace", &ns, "--run-for", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(file.to_str().unwrap()) && err.contains("loop.rate_hz = 50000 must be at most 20000"), "{err}");
    // A name outside its set: refused by the parser with the choices.
    std::fs::write(&file, shipped.replace("stale_policy = \"stop\"", "stale_policy = \"pause\"")).unwrap();
    let o = executor(&["run", "--config", file.to_str().unwrap(), "--namespace", &ns]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("safety.stale_policy = 'pause'") && err.contains("(one of: stop, finish)"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_log_goes_to_the_log_file_appended_with_levels_and_filtered_by_rust_log() {
    let dir = temp_dir("log");
    // After what the file already holds.
    let log = dir.join("logs").join("executor.log");
    std::fs::create_dir_all(log.parent().unwrap()).unwrap();
    std::fs::write(&log, "an earlier line\n").unwrap();
    let ns = namespace("log");
    let args = ["--namespace", &ns, "--no-status", "--run-for", "1", "--log-file", log.to_str().unwrap()];
    let o = executor(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("stopped cleanly") && !err.contains("executor: cell '"), "the log went to stderr: {err}");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.starts_with("an earlier line\n"), "appended: {text}");
    let start = text.lines().find(|l| l.contains("executor: cell '")).unwrap_or_else(|| panic!("no start-up line: {text}"));
    let end = text.lines().find(|l| l.contains("executor: stopped cleanly;")).unwrap_or_else(|| panic!("no end line: {text}"));
    for l in [start, end] {
        // Level and the thread that logged it; no terminal colours in a file.
        assert!(l.contains(" INFO ") && l.contains("main"), "{l}");
        assert!(!l.contains('\x1b'), "{l:?}");
    }
    // The stop asked for at the end is an event of the loop, logged by telemetry.
    let stop = text.lines().find(|l| l.contains("stopping: a stop was requested")).unwrap_or_else(|| panic!("{text}"));
    assert!(stop.contains("telemetry"), "{stop}");
    assert!(cycles(&text) > 0);
    // RUST_LOG=warn: an uneventful run adds nothing at info.
    let o = executor(&args).env("RUST_LOG", "warn").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(text.matches("stopped cleanly").count(), 1, "{text}");
    // A refusal is printed on stderr and logged to the file.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[telemetry]\nstate_every = 0\n").unwrap();
    let o = executor(&["--config", bad.to_str().unwrap(), "--log-file", log.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("telemetry.state_every = 0 must be at least 1"), "{err}");
    let text = std::fs::read_to_string(&log).unwrap();
    let l = text.lines().find(|l| l.contains("telemetry.state_every = 0")).unwrap_or_else(|| panic!("{text}"));
    assert!(l.contains("ERROR"), "{l}");
    // A log file that cannot be opened is bad input.
    let blocker = dir.join("not-a-folder");
    std::fs::write(&blocker, "").unwrap();
    let o = executor(&["--log-file", blocker.join("x.log").to_str().unwrap(), "--run-for", "1"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot open the log file"), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).unwrap();
}
