//! The executor daemon: wires the simulated (or, later, a real) driver, the control cycle and
//! its threads together, and shuts down cleanly.
//!
//! Threads: **loop** (real time: absolute deadlines, driver read → controller step → driver
//! write, nothing that allocates, locks, logs or blocks), **ingest** (iceoryx2 subscribers,
//! validation, preparation), **telemetry** (publishers, histograms, status line), and the
//! main thread (signals). They talk through lock-free bounded queues only.
//!
//! Shutdown (SIGINT/SIGTERM, `run_for_s` elapsed, or a helper thread failing): the loop
//! performs a controlled stop, waits until the robot holds, deactivates the driver and ends;
//! then the other threads end.
//!
//! Start-up refusals and failures are a [`StartError`], so a caller can match the reason
//! (another executor already serves the cell, a bad file, the driver, a thread). Start-up and
//! shutdown are logged with `tracing` from the main thread; the loop logs nothing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::ipc::IpcError;

use crate::config::{ConfigError, DriverKind, ExecutorConfig};
use crate::control::{ImpedanceLaw, LawConfig};
use crate::controller::{Controller, Event, Inbound, Sample};
use crate::driver::sim::{SimDriver, SimProcess};
use crate::driver::{DriverError, RobotDriver};
use crate::ingest::{self, IngestSetup};
use crate::interpolator::{Interpolator, Prepared, StartTolerances};
use crate::patches::PatchLink;
use crate::rt::{self, RtGranted};
use crate::safety::Supervisor;
use crate::telemetry::{self, TelemetrySetup, TimingReport};
use crate::timing::{Timeline, Wake};

/// How to run the daemon.
#[derive(Debug, Clone)]
pub struct DaemonOptions {
    /// Cell file.
    pub cell: FileRef,
    /// Executor settings.
    pub config: ExecutorConfig,
    /// iceoryx2 settings file.
    pub ipc: FileRef,
    /// Service namespace (default: the cell's name).
    pub namespace: Option<String>,
    /// Stop after this long (s); None: until a signal.
    pub run_for_s: Option<f64>,
    /// Ingest poll period (µs); 0 busy-polls.
    pub ingest_poll_us: u64,
    /// An extra stop flag (set by the caller to shut down, besides SIGINT/SIGTERM).
    pub stop: Option<Arc<AtomicBool>>,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct DaemonReport {
    /// What the OS granted the loop.
    pub granted: RtGranted,
    /// Loop timing.
    pub timing: TimingReport,
}

/// Why the daemon did not start, or ended in failure.
#[derive(Debug)]
pub enum StartError {
    /// The executor settings are refused (the field, its value and the rule).
    Config(ConfigError),
    /// The cell file is refused.
    Cell(shared::config::ConfigError),
    /// The iceoryx2 settings or services are unusable.
    Ipc(IpcError),
    /// Another executor already serves the cell's services (one executor per cell).
    AlreadyRunning {
        /// The services' namespace (`cell/<namespace>/*`).
        namespace: String,
        /// The holder's pid, as it wrote it in the lock file.
        pid: Option<u32>,
        /// The cell's lock file (`cell_lock`).
        lock: std::path::PathBuf,
    },
    /// The cell's lock file could not be made or locked.
    Lock {
        /// The lock file.
        path: std::path::PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The driver could not be made or activated.
    Driver {
        /// Which (`[driver] kind`, or the driver's own name once made).
        driver: String,
        /// Its reason.
        error: DriverError,
    },
    /// The SIGINT/SIGTERM handlers could not be installed.
    Signals(std::io::Error),
    /// The OS refused a thread.
    Spawn {
        /// The thread's name.
        thread: &'static str,
        /// The OS's reason.
        error: std::io::Error,
    },
    /// A helper thread failed (its iceoryx2 ports, a patch of the part), which ended the run.
    Thread {
        /// The thread's name ("ingest", "telemetry", "patches").
        thread: &'static str,
        /// Its reason.
        detail: String,
    },
    /// A thread panicked.
    Panicked {
        /// The thread's name.
        thread: &'static str,
    },
    /// The run ended but the driver did not deactivate cleanly.
    Deactivate {
        /// The driver's name.
        driver: String,
        /// Its reason.
        error: DriverError,
    },
}

impl core::fmt::Display for StartError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Cell(e) => write!(f, "{e}"),
            Self::Ipc(e) => write!(f, "{e}"),
            Self::AlreadyRunning { namespace, pid, lock } => write!(
                f,
                "an executor is already running on cell/{namespace}/*{} (lock {}): one per cell (stop it, or give this one another --namespace)",
                pid.map_or(String::new(), |p| format!(", pid {p}")),
                lock.display()
            ),
            Self::Lock { path, error } => write!(f, "cannot lock the cell ({}): {error}", path.display()),
            Self::Driver { driver, error } => write!(f, "driver '{driver}' did not start: {}", error.0),
            Self::Signals(e) => write!(f, "install signal handler: {e}"),
            Self::Spawn { thread, error } => write!(f, "start the {thread} thread: {error}"),
            Self::Thread { thread, detail } => write!(f, "the {thread} thread failed: {detail}"),
            Self::Panicked { thread } => write!(f, "the {thread} thread panicked"),
            Self::Deactivate { driver, error } => write!(f, "driver '{driver}' did not deactivate: {}", error.0),
        }
    }
}

impl core::error::Error for StartError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Config(e) => Some(e),
            Self::Cell(e) => Some(e),
            Self::Ipc(e) => Some(e),
            Self::Driver { error, .. } | Self::Deactivate { error, .. } => Some(error),
            Self::Signals(e) | Self::Spawn { error: e, .. } => Some(e),
            _ => None,
        }
    }
}

impl From<ConfigError> for StartError {
    fn from(e: ConfigError) -> Self {
        StartError::Config(e)
    }
}

impl From<IpcError> for StartError {
    fn from(e: IpcError) -> Self {
        StartError::Ipc(e)
    }
}

/// For callers that still report errors as text (`lab`'s latency suite).
/// Sets a flag when the thread holding it ends with an error or a panic, so the loop stops
/// rather than run on without a helper.
struct FailFlag(Arc<AtomicBool>);

impl FailFlag {
    fn watch<T, E>(&self, r: Result<T, E>) -> Result<T, E> {
        if r.is_err() {
            self.0.store(true, Ordering::Release);
        }
        r
    }
}

impl Drop for FailFlag {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Release);
        }
    }
}

/// The largest trajectory (control points per joint) the buffers are sized for.
const MAX_CTRL_PER_JOINT: usize = shared::msg::MAX_CTRL;

/// Trajectory buffers on the ingest side for a queue of `depth`: a whole queue's worth sent at
/// once is prepared without waiting for buffers to come back from the loop.
pub(crate) fn ingest_buffers(depth: usize) -> usize {
    depth + 4
}

/// Capacity of the loop's inbox: every prepared trajectory at once, and room for parameters,
/// heartbeats and a stop besides.
pub(crate) fn inbox_capacity(depth: usize) -> usize {
    ingest_buffers(depth) + 16
}

fn keep_off_loop_cpu(cpu: Option<usize>) {
    // Best effort: without it the threads merely share the loop's core, as they would anyway.
    if let Some(c) = cpu {
        let _ = rt::keep_off_cpu(c);
    }
}

/// The driver `[driver] kind` names, for the cell, starting (for a simulator) at `q0`.
/// Real drivers are added here (docs/DRIVERS.md).
fn make_driver(
    cfg: &ExecutorConfig,
    cell: &Cell,
    q0: &[f64],
    patches: Option<&PatchLink>,
) -> Result<Box<dyn RobotDriver + Send>, StartError> {
    match cfg.driver.kind {
        DriverKind::Sim => {
            let mut sim = SimDriver::new(cell.ensemble.clone(), cell.tool, cell.part, q0, cfg.sim_config())
                .map_err(|error| StartError::Driver { driver: "sim".into(), error })?;
            if let Some(link) = patches {
                sim = sim.with_process(SimProcess::new(link.clone(), cfg.process_origin_xy_m()));
            }
            Ok(Box::new(sim))
        }
    }
}

/// The controller of `cfg` for `cell`, starting at `q0`, over a driver with `caps` (the
/// daemon's and [`crate::offline`]'s). Its queue is `[start] queue_depth` deep.
pub(crate) fn controller_for(
    cfg: &ExecutorConfig,
    cell: &Cell,
    q0: &[f64],
    caps: crate::driver::Capabilities,
) -> Result<Controller, ConfigError> {
    let interp = Interpolator::new(
        q0,
        cell.ensemble.limits(),
        StartTolerances { position: cfg.start.position_tolerance, velocity: cfg.start.velocity_tolerance },
        cfg.start.stop_deceleration,
    )
    .with_queue_depth(cfg.start.queue_depth)
    .map_err(|e| crate::config::queue_depth_error(e.0))?;
    let law = ImpedanceLaw::new(LawConfig::default(), caps, cell.ensemble.clone(), cell.tool, cell.part);
    Ok(Controller::new(interp, law, Supervisor::new(cfg.safety_config()), q0, MAX_CTRL_PER_JOINT))
}

/// Runs the daemon until a signal (or `run_for_s`, or a helper thread failing). Errors say
/// why it did not start (with the file and field they come from), or how it failed.
pub fn run(opts: DaemonOptions) -> Result<DaemonReport, StartError> {
    let cfg = opts.config.clone();
    cfg.check()?;
    let cell = Cell::load(&opts.cell).map_err(StartError::Cell)?;
    let ipc_cfg = shared::ipc::load_config(&opts.ipc)?;
    let namespace = opts.namespace.clone().unwrap_or_else(|| cell.config.name.clone());
    // One executor per cell, atomically (`cell_lock`), before the driver or a service is
    // touched; held until this function returns.
    let _cell_lock = crate::cell_lock::lock_cell(&ipc_cfg, &namespace).map_err(|e| match e {
        crate::cell_lock::LockError::Held { path, pid } => {
            StartError::AlreadyRunning { namespace: namespace.clone(), pid, lock: path }
        }
        crate::cell_lock::LockError::Io { path, error } => StartError::Lock { path, error },
    })?;
    {
        // And beside an executor of a build without the lock, refuse as before (a dead one's
        // leftovers are cleaned when this node is created).
        use iceoryx2::service::port_factory::PortFactory as _;
        let probe = shared::ipc::node(&ipc_cfg, "executor-probe")?;
        let f = shared::ipc::open::<shared::msg::Trajectory>(&probe, &namespace, shared::ipc::service::TRAJECTORY)?;
        if f.dynamic_config().number_of_subscribers() > 0 {
            return Err(StartError::AlreadyRunning { namespace, pid: None, lock: _cell_lock.path.clone() });
        }
    }
    let n = cell.ensemble.dof();
    let q0 = cell.home.clone();
    // The simulated process: patches made and measured by a worker thread, off the loop.
    let patches = cfg.sim_process().map(|kind| (kind, PatchLink::new()));
    let mut driver = make_driver(&cfg, &cell, &q0, patches.as_ref().map(|(_, l)| l))?;
    let caps = driver.info().capabilities;
    let joints = driver.info().joints.clone();
    let driver_name = driver.info().name.clone();
    let mut ctrl = controller_for(&cfg, &cell, &q0, caps)?;
    let depth = cfg.start.queue_depth;

    let inbox = Arc::new(ArrayQueue::<Inbound>::new(inbox_capacity(depth)));
    // A stop with a full queue reports every move: room for that on top of a busy cycle.
    let events = Arc::new(ArrayQueue::<Event>::new(256 + 2 * ctrl.slots()));
    // Room for every trajectory buffer there is (ingest's; the controller's slots hold
    // contents, not boxes), so the loop's hand-back never fails (see `Controller`).
    let returns = Arc::new(ArrayQueue::<Box<Prepared>>::new(ingest_buffers(depth) + ctrl.slots() + 2));
    let samples = Arc::new(ArrayQueue::<Sample>::new(4096));
    let stop = opts.stop.clone().unwrap_or_else(|| Arc::new(AtomicBool::new(false)));
    let rt_done = Arc::new(AtomicBool::new(false));
    // Set when a helper thread ends with an error or panics: the loop then stops.
    let failed = Arc::new(AtomicBool::new(false));
    let t0 = Arc::new(AtomicU64::new(rt::now_ns()));
    let dropped = Arc::new(AtomicU64::new(0));
    // The loop starts once both helpers have their ports: creating them maps shared memory,
    // which should not compete with the first cycles.
    let ready = Arc::new(AtomicU64::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(StartError::Signals)?;
    }
    let spawn_error = |thread: &'static str| move |error| StartError::Spawn { thread, error };

    let period_ns = (1e9 / cfg.loop_.rate_hz).round() as u64;
    // The helper threads stay off the loop's CPU (when it is pinned and another exists).
    let loop_cpu = cfg.rt_request().cpu;
    let ingest = {
        let setup = IngestSetup {
            ipc: ipc_cfg.clone(),
            namespace: namespace.clone(),
            joints: joints.clone(),
            limits: cell.ensemble.limits().to_vec(),
            buffers: (0..ingest_buffers(depth)).map(|_| Box::new(Prepared::with_capacity(MAX_CTRL_PER_JOINT))).collect(),
            poll_us: opts.ingest_poll_us,
            speedup: cfg.speedup(),
            durations: cfg.duration_bounds(),
        };
        let (inbox, returns, rt_done, t0) = (Arc::clone(&inbox), Arc::clone(&returns), Arc::clone(&rt_done), Arc::clone(&t0));
        let (ready, fail) = (Arc::clone(&ready), FailFlag(Arc::clone(&failed)));
        std::thread::Builder::new()
            .name("ingest".into())
            .spawn(move || {
                keep_off_loop_cpu(loop_cpu);
                fail.watch(ingest::run(setup, inbox, returns, rt_done, t0, ready))
            })
            .map_err(spawn_error("ingest"))?
    };
    let telemetry = {
        let setup = TelemetrySetup {
            ipc: ipc_cfg.clone(),
            namespace: namespace.clone(),
            cell: cell.clone(),
            state_every: cfg.telemetry.state_every,
            status_line: cfg.telemetry.status_line,
            period_ns,
            measured: patches.as_ref().map(|(_, l)| Arc::clone(&l.measured)),
            speedup: cfg.speedup(),
        };
        let (ready2, fail) = (Arc::clone(&ready), FailFlag(Arc::clone(&failed)));
        let (samples, events, rt_done, dropped) =
            (Arc::clone(&samples), Arc::clone(&events), Arc::clone(&rt_done), Arc::clone(&dropped));
        let rate = cfg.loop_.rate_hz;
        std::thread::Builder::new()
            .name("telemetry".into())
            .spawn(move || {
                keep_off_loop_cpu(loop_cpu);
                fail.watch(telemetry::run(setup, samples, events, rt_done, dropped, rate, ready2))
            })
            .map_err(spawn_error("telemetry"))?
    };

    let worker = match &patches {
        Some((kind, link)) => {
            let (kind, link, rt_done, seed) = (*kind, link.clone(), Arc::clone(&rt_done), cfg.sim.process_seed);
            let fail = FailFlag(Arc::clone(&failed));
            Some(
                std::thread::Builder::new()
                    .name("patches".into())
                    .spawn(move || {
                        keep_off_loop_cpu(loop_cpu);
                        fail.watch(crate::patches::worker(kind, seed, link, rt_done))
                    })
                    .map_err(spawn_error("patches"))?,
            )
        }
        None => None,
    };

    let (granted_tx, granted_rx) = std::sync::mpsc::channel();
    let rt_thread = {
        let ready = Arc::clone(&ready);
        let (inbox, events, returns, samples, stop, rt_done, t0, dropped, failed) = (
            Arc::clone(&inbox),
            Arc::clone(&events),
            Arc::clone(&returns),
            Arc::clone(&samples),
            Arc::clone(&stop),
            Arc::clone(&rt_done),
            Arc::clone(&t0),
            Arc::clone(&dropped),
            Arc::clone(&failed),
        );
        let req = cfg.rt_request();
        let spin_ns = (cfg.loop_.spin_us * 1e3) as u64;
        let run_for = opts.run_for_s;
        let speedup = cfg.speedup();
        std::thread::Builder::new()
            .name("loop".into())
            .spawn(move || -> Result<(), StartError> {
                // However the loop ends, the helpers end after it.
                struct Done(Arc<AtomicBool>);
                impl Drop for Done {
                    fn drop(&mut self) {
                        self.0.store(true, Ordering::Release);
                    }
                }
                let _done = Done(rt_done);
                let t_wait = std::time::Instant::now();
                while ready.load(Ordering::Acquire) < 2 && t_wait.elapsed() < std::time::Duration::from_secs(10) {
                    if failed.load(Ordering::Acquire) {
                        // A helper could not start: its error is the reason.
                        return Ok(());
                    }
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                let granted = rt::prepare_thread(&req);
                rt::prefault_stack(256 * 1024);
                let name = driver.info().name.clone();
                let mut meas = driver.activate().map_err(|error| StartError::Driver { driver: name.clone(), error })?;
                if meas.n != n || meas.q[..n].iter().any(|v| !v.is_finite()) {
                    let _ = driver.deactivate();
                    let detail = format!("activate reported {} joints (the cell has {n}) or non-finite positions", meas.n);
                    return Err(StartError::Driver { driver: name, error: DriverError(detail) });
                }
                // Hold where the robot is, not where the cell file says home is.
                ctrl.hold_at(&meas.q[..n]);
                let _ = granted_tx.send(granted);
                let start = rt::now_ns();
                t0.store(start, Ordering::Relaxed);
                let mut timeline = Timeline::new(period_ns, start + period_ns);
                let mut stop_sent = false;
                let mut stop_at: Option<f64> = None;
                let mut cycle: u64 = 0;
                let mut params_seen = 0u64;
                loop {
                    let (now, wake, t, dt) = if speedup > 1.0 {
                        // Virtual clock: exactly one period per cycle, wall deadlines scaled.
                        cycle += 1;
                        let deadline = start + (cycle as f64 * period_ns as f64 / speedup) as u64;
                        rt::sleep_until(deadline, 0);
                        let wake = Wake { deadline_ns: deadline, lateness_ns: 0, period_ns, missed: 0 };
                        (rt::now_ns(), wake, cycle as f64 * period_ns as f64 * 1e-9, period_ns as f64 * 1e-9)
                    } else {
                        rt::sleep_until(timeline.next_deadline_ns(), spin_ns);
                        let now = rt::now_ns();
                        let wake = timeline.advance(now);
                        (now, wake, (now - start) as f64 * 1e-9, wake.period_ns as f64 * 1e-9)
                    };
                    if let Err(f) = driver.read(t, &mut meas) {
                        ctrl.driver_fault(t, f, &events);
                    }
                    let cmd = *ctrl.step(t, dt, &wake, &meas, &inbox, &events, &returns);
                    let (params, version) = ctrl.params();
                    if version != params_seen {
                        params_seen = version;
                        driver.process_params(t, params);
                    }
                    if let Err(f) = driver.write(t, &cmd) {
                        ctrl.driver_fault(t, f, &events);
                    }
                    if let Some(s) = ctrl.last_sample() {
                        let mut s = *s;
                        s.compute_ns = rt::now_ns() - now;
                        if samples.push(s).is_err() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    let quit = stop.load(Ordering::Relaxed) || failed.load(Ordering::Relaxed) || run_for.is_some_and(|r| t >= r);
                    if quit && !stop_sent {
                        stop_sent = true;
                        stop_at = Some(t);
                        let _ = inbox.push(Inbound::Stop);
                    }
                    // End once holding after the stop (or after 3 s whatever happens).
                    if let Some(ts) = stop_at
                        && ((ctrl.idle() && t - ts > 0.05) || t - ts > 3.0)
                    {
                        break;
                    }
                }
                driver.deactivate().map_err(|error| StartError::Deactivate { driver: name, error })
            })
            .map_err(spawn_error("loop"))?
    };
    let granted = granted_rx.recv().ok();
    if let Some(g) = &granted {
        tracing::info!(
            "executor: cell '{}' ({n} joints, driver '{driver_name}'), services cell/{namespace}/*, {} Hz; {g}",
            cell.config.name,
            cfg.loop_.rate_hz
        );
    }
    // Every thread is joined before any result is looked at.
    let rt_result = rt_thread.join();
    let ingest_result = ingest.join();
    let telemetry_result = telemetry.join();
    let worker_result = worker.map(|w| w.join());
    let panicked = |thread: &'static str| move |_| StartError::Panicked { thread };
    let rt_result = rt_result.map_err(panicked("loop"))?;
    let ingest_result = ingest_result.map_err(panicked("ingest"))?;
    let telemetry_result = telemetry_result.map_err(panicked("telemetry"))?;
    let worker_result = worker_result.transpose().map_err(panicked("patches"))?;
    // A helper's failure first: it is why the loop stopped.
    let helper_failed = |thread: &'static str| move |detail| StartError::Thread { thread, detail };
    ingest_result.map_err(helper_failed("ingest"))?;
    let timing = telemetry_result.map_err(helper_failed("telemetry"))?;
    worker_result.transpose().map_err(helper_failed("patches"))?;
    rt_result?;
    Ok(DaemonReport { granted: granted.unwrap_or_default(), timing })
}
