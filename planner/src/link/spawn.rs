//! Reaching a cell's executor: the one already serving the cell's services, or a new
//! executor daemon started as a separate OS process ([`ExecutorLauncher`]: the `executor`
//! binary next to this one, or a binary that carries both daemons and starts itself with a
//! hidden subcommand). The child is tied to this process's lifetime through its standard
//! input: it shuts down under control when the pipe closes, so it never outlives a killed
//! planner. Its log goes to a file, not to our terminal. An executor we started that died can
//! be started again with the same command line ([`ExecutorChild::restart`]).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use shared::embedded::{FileRef, Source};
use shared::ipc::IpcError;

use super::Link;

/// How to start an executor daemon as a separate process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExecutorLauncher {
    /// The program.
    pub program: PathBuf,
    /// Arguments before the daemon's own (e.g. a hidden subcommand).
    pub prefix: Vec<OsString>,
}

impl ExecutorLauncher {
    /// The binary `name` in the folder of the running one (`target/release/executor` next to
    /// `target/release/planner`).
    pub fn sibling(name: &str) -> ExecutorLauncher {
        let program = std::env::current_exe().map(|e| e.with_file_name(name)).unwrap_or_else(|_| PathBuf::from(name));
        ExecutorLauncher { program, prefix: Vec::new() }
    }

    /// The running binary itself with `subcommand` (a binary that links both daemons).
    pub fn this_binary(subcommand: &str) -> ExecutorLauncher {
        let program = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("cell"));
        ExecutorLauncher { program, prefix: vec![subcommand.into()] }
    }
}

/// Why no executor could be reached or started.
#[derive(Debug)]
pub enum ConnectError {
    /// The iceoryx2 services could not be opened (settings, permissions).
    Ipc(IpcError),
    /// The executor program does not exist (where it was looked for).
    NoProgram(PathBuf),
    /// Starting it failed (the OS's reason).
    Spawn(PathBuf, std::io::Error),
    /// Its log file could not be created.
    Log(PathBuf, std::io::Error),
}

impl core::fmt::Display for ConnectError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::NoProgram(p) => write!(
                f,
                "no executor program at {} (build it with `cargo build --release -p executor`, or run the whole cell with `cargo run --release`)",
                p.display()
            ),
            Self::Spawn(p, e) => write!(f, "start the executor {}: {e}", p.display()),
            Self::Log(p, e) => write!(f, "executor log {}: {e}", p.display()),
        }
    }
}

impl core::error::Error for ConnectError {}

/// How to reach the executor.
#[derive(Debug, Clone)]
pub struct ConnectOptions {
    /// Service namespace (default: the cell's name).
    pub namespace: Option<String>,
    /// iceoryx2 settings file (default: the embedded configs/iceoryx2.toml).
    pub ipc_config: Option<String>,
    /// Never start an executor; wait for one (two-terminal use).
    pub no_spawn: bool,
    /// No messages about what is being connected to.
    pub quiet: bool,
    /// How to start one when none runs.
    pub launcher: ExecutorLauncher,
    /// Where a started executor's log goes (default: discarded).
    pub log: Option<PathBuf>,
}

/// An executor this process started; stopped (under control) when dropped.
#[derive(Debug)]
pub struct ExecutorChild {
    child: Child,
    /// Where its log goes.
    pub log: Option<PathBuf>,
    /// The program and its arguments, to start it again.
    program: PathBuf,
    args: Vec<OsString>,
    /// Times it was started again.
    restarts: usize,
}

impl ExecutorChild {
    /// Starts the executor again with the same command line (after stopping it if it still
    /// runs); returns how many times it has been restarted.
    pub fn restart(&mut self) -> Result<usize, ConnectError> {
        self.stop_now();
        let log = match &self.log {
            Some(p) => {
                let mut f = open_log(p).map_err(|e| ConnectError::Log(p.clone(), e))?;
                let _ = std::io::Write::write_all(&mut f, b"--- the planner restarts the executor (the previous one died)\n");
                Stdio::from(f)
            }
            None => Stdio::null(),
        };
        self.child = start(&self.program, &self.args, log)?;
        self.restarts += 1;
        Ok(self.restarts)
    }

    /// Times it was started again.
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// The operating system's process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Asks the executor to stop (closing its stdin) and waits up to 5 s, then kills it.
    pub fn stop(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        if let Ok(Some(_)) = self.child.try_wait() {
            return;
        }
        drop(self.child.stdin.take());
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for ExecutorChild {
    fn drop(&mut self) {
        if self.child.stdin.is_some() {
            self.stop_now();
        }
    }
}

/// The iceoryx2 settings of `ipc_config` (a file on disk) or the embedded default.
pub fn ipc_settings(ipc_config: Option<&str>) -> Result<iceoryx2::config::Config, IpcError> {
    let f = ipc_config.map_or_else(FileRef::default_ipc, FileRef::disk);
    shared::ipc::load_config(&f)
}

/// The link to the cell behind `cell_file` under `namespace`: to an executor already serving
/// it, or to one started with `extra` daemon arguments (`how` ends the start message), or —
/// with `no_spawn` — waiting for one (`note` ends the message about a running one).
pub fn connect(
    cell_file: &FileRef,
    namespace: &str,
    opts: &ConnectOptions,
    extra: &[&str],
    how: &str,
    note: &str,
) -> Result<(Link, Option<ExecutorChild>), ConnectError> {
    let ipc = ipc_settings(opts.ipc_config.as_deref()).map_err(ConnectError::Ipc)?;
    let link = Link::connect(&ipc, namespace, "planner").map_err(ConnectError::Ipc)?;
    let t0 = Instant::now();
    while link.executors() == 0 && t0.elapsed() < Duration::from_millis(300) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut child = None;
    if link.executors() == 0 {
        if opts.no_spawn {
            let hint: Vec<&str> = std::iter::once("executor").chain(extra.iter().copied()).collect();
            eprintln!("waiting for an executor on cell/{namespace}/* (start one with `{}`)", hint.join(" "));
        } else {
            let c = spawn(cell_file, namespace, opts, extra)?;
            if !opts.quiet {
                let log = c.log.as_ref().map_or(String::new(), |l| format!("; its log: {}", l.display()));
                eprintln!("starting an executor for cell/{namespace}/* (separate process{how}{log})");
            }
            child = Some(c);
        }
    } else if !opts.quiet {
        eprintln!("using the executor running on cell/{namespace}/*{note}");
    }
    Ok((link, child))
}

fn spawn(cell_file: &FileRef, namespace: &str, opts: &ConnectOptions, extra: &[&str]) -> Result<ExecutorChild, ConnectError> {
    let l = &opts.launcher;
    if !l.program.exists() {
        return Err(ConnectError::NoProgram(l.program.clone()));
    }
    let mut args: Vec<OsString> = l.prefix.clone();
    args.extend(["--namespace", namespace, "--no-status", "--stdin-lifetime"].map(OsString::from));
    args.extend(extra.iter().map(OsString::from));
    if cell_file.source == Source::Disk {
        args.push("--cell".into());
        args.push(cell_file.path.clone().into());
    }
    if let Some(i) = &opts.ipc_config {
        args.push("--ipc-config".into());
        args.push(i.into());
    }
    let log = match &opts.log {
        Some(p) => Stdio::from(open_log(p).map_err(|e| ConnectError::Log(p.clone(), e))?),
        None => Stdio::null(),
    };
    let child = start(&l.program, &args, log)?;
    Ok(ExecutorChild { child, log: opts.log.clone(), program: l.program.clone(), args, restarts: 0 })
}

/// Starts `program` with `args`, its standard input a pipe (its lifetime), its log `stderr`.
fn start(program: &Path, args: &[OsString], stderr: Stdio) -> Result<Child, ConnectError> {
    Command::new(program)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .map_err(|e| ConnectError::Spawn(program.to_path_buf(), e))
}

/// Opens (appending) a log file, creating its folder.
fn open_log(p: &Path) -> std::io::Result<std::fs::File> {
    if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d)?;
    }
    std::fs::OpenOptions::new().create(true).append(true).open(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in executor: logs its arguments, then lives until its stdin closes.
    fn stand_in(log: &Path) -> ExecutorChild {
        let opts = ConnectOptions {
            namespace: None,
            ipc_config: None,
            no_spawn: false,
            quiet: true,
            launcher: ExecutorLauncher {
                program: "/bin/sh".into(),
                prefix: vec!["-c".into(), "echo \"args: $*\" >&2; exec cat >/dev/null".into(), "sh".into()],
            },
            log: Some(log.to_path_buf()),
        };
        spawn(&FileRef::default_job(), "ns-restart", &opts, &["--sim-process", "sanding"]).unwrap()
    }

    fn wait_until(mut f: impl FnMut() -> bool) {
        let t = Instant::now();
        while !f() {
            assert!(t.elapsed() < Duration::from_secs(5), "timed out");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    #[test]
    fn a_dead_executor_is_started_again_with_the_same_command_line() {
        let dir = std::env::temp_dir().join(format!("fcell-restart-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let log = dir.join("executor.log");
        let mut c = stand_in(&log);
        let first = c.id();
        assert!(c.running());
        let expected = "args: --namespace ns-restart --no-status --stdin-lifetime --sim-process sanding";
        // It has started (written its line) before it is killed: a kill before the shell ran
        // its echo would leave one line fewer in the log.
        wait_until(|| std::fs::read_to_string(&log).unwrap_or_default().contains(expected));
        // Killed from outside (SIGKILL), as a crash would.
        assert!(Command::new("kill").arg("-9").arg(first.to_string()).status().unwrap().success());
        wait_until(|| !c.running());
        assert_eq!(c.restart().unwrap(), 1);
        assert_eq!(c.restarts(), 1);
        assert!(c.running() && c.id() != first);
        wait_until(|| std::fs::read_to_string(&log).unwrap_or_default().matches(expected).count() == 2);
        let text = std::fs::read_to_string(&log).unwrap();
        let marker = text.find("the planner restarts the executor").expect("restart marker in the log");
        assert!(text.find(expected).unwrap() < marker && text.rfind(expected).unwrap() > marker, "{text}");
        // A restart of a running one stops it first; stop() ends it under control (stdin).
        let second = c.id();
        assert_eq!(c.restart().unwrap(), 2);
        assert_ne!(c.id(), second);
        let t = Instant::now();
        c.stop();
        assert!(t.elapsed() < Duration::from_secs(2));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
