//! The simulated cell in the calling process, on a virtual clock and as fast as the CPU goes:
//! for trials by the thousand (a dense grid of process parameters, learner runs to score),
//! where the daemons' wall-clock pacing would take hours.
//!
//! It is the daemon without its threads and its transport: the same [`Controller`]
//! (interpolator, impedance law, supervisor) built from the same [`ExecutorConfig`], the same
//! [`SimDriver`] with a process patch, stepped one period per cycle exactly like the daemon's
//! virtual clock (`[sim] speedup`). What the daemon's other threads do is done in line: a
//! trajectory is validated and prepared as ingest does ([`OfflineCell::offer`], a refusal
//! comes back as the same wire event), the loop's samples and events become the same state,
//! events and feedback (telemetry's `Reporter`), and a finished patch is measured as
//! the patch worker does ([`crate::patches::measure`]). What it has no part in is the
//! sequence of moves: the planner's move runner drives it exactly as it drives the daemon
//! over iceoryx2 (`lab::offline_target`), so a trial here and one across the daemons differ
//! only in when messages arrive, and that does not matter while each move arrives before its
//! predecessor ends.
//!
//! Deterministic: the same moves on the same patch seed give the same measurement.
//!
//! Owns: the in-line cycle. Must not own physics (the driver's), control (the controller's)
//! or the move protocol (the planner's).

use crossbeam_queue::ArrayQueue;
use shared::config::Cell;
use shared::msg::{ExecutorEvent, Feedback, Header, RobotState, StartPolicy, Trajectory, event_code, event_kind};

use shared::process::ProcessKind;

use crate::config::{ConfigError, ExecutorConfig, Rule, Value, ValueError};
use crate::controller::{Controller, Event, Inbound};
use crate::driver::sim::{SimDriver, SimProcess};
use crate::driver::{DriverError, JointState, RobotDriver};
use crate::interpolator::Prepared;
use crate::patches::{Patch, PatchLink};
use crate::telemetry::{Output, Reporter};
use crate::timing::Wake;

/// What the cell put on the wire since the caller last took it.
#[derive(Debug, Clone, Default)]
pub struct Wire {
    /// The newest robot state.
    pub state: Option<RobotState>,
    /// Events, in order (rejections by [`OfflineCell::offer`] included).
    pub events: Vec<ExecutorEvent>,
    /// Feedback, in order (per trajectory, and a trial's measurement).
    pub feedback: Vec<Feedback>,
}

impl Wire {
    /// Whether nothing but state arrived.
    pub fn is_quiet(&self) -> bool {
        self.events.is_empty() && self.feedback.is_empty()
    }
}

/// Why a trial could not run.
#[derive(Debug, Clone, PartialEq)]
pub enum OfflineError {
    /// The settings cannot make an offline cell (the field, its value and the rule).
    Config(ConfigError),
    /// The simulator cannot start there (a start configuration of the wrong size, non-finite
    /// or outside the limits).
    Driver(DriverError),
    /// A patch of the part could not be made (the process model's reason).
    Patch(String),
}

impl core::fmt::Display for OfflineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "offline cell: {e}"),
            Self::Driver(e) => write!(f, "offline cell: {e}"),
            Self::Patch(e) => write!(f, "offline cell: patch: {e}"),
        }
    }
}

impl core::error::Error for OfflineError {}

/// The lease id of the offline cell's one client (its caller).
pub const OFFLINE_OWNER: u64 = 1;

/// The cell, its controller and simulator, stepped in line. See the module docs.
pub struct OfflineCell {
    cell: Cell,
    kind: ProcessKind,
    ctrl: Controller,
    sim: SimDriver,
    link: PatchLink,
    reporter: Reporter,
    wire: Wire,
    inbox: ArrayQueue<Inbound>,
    events: ArrayQueue<Event>,
    returns: ArrayQueue<Box<Prepared>>,
    // Boxes: the controller takes and returns trajectories boxed, by pointer, as the daemon's.
    #[allow(clippy::vec_box)]
    spare: Vec<Box<Prepared>>,
    meas: JointState,
    period_s: f64,
    cycle: u64,
    params_seen: u64,
    /// Ingest's checks, with the settings' bounds: what the daemon would refuse is refused.
    checker: crate::ingest::Checker,
}

impl core::fmt::Debug for OfflineCell {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("OfflineCell").field("cell", &self.cell.config.name).field("kind", &self.kind).finish_non_exhaustive()
    }
}

impl OfflineCell {
    /// The cell of `cfg` (which must simulate a process: `[sim] process`), at its home.
    pub fn new(cell: &Cell, cfg: &ExecutorConfig) -> Result<OfflineCell, OfflineError> {
        Self::at(cell, cfg, &cell.home)
    }

    /// The cell of `cfg` with the robot at `q0`.
    pub fn at(cell: &Cell, cfg: &ExecutorConfig, q0: &[f64]) -> Result<OfflineCell, OfflineError> {
        if q0.len() != cell.ensemble.dof() || q0.iter().any(|v| !v.is_finite()) {
            return Err(OfflineError::Driver(DriverError(format!(
                "start configuration: {} finite joint positions expected, got {q0:?}",
                cell.ensemble.dof()
            ))));
        }
        cfg.check().map_err(OfflineError::Config)?;
        // Only the simulator runs offline: a real driver added to `DriverKind` is refused here.
        let crate::config::DriverKind::Sim = cfg.driver.kind;
        let kind = cfg.sim_process().ok_or_else(|| {
            OfflineError::Config(
                ValueError { field: "sim.process", value: Value::Name(crate::config::NO_PROCESS), rule: Rule::ProcessNeeded }
                    .into(),
            )
        })?;
        let link = PatchLink::new();
        let mut sim = SimDriver::new(cell.ensemble.clone(), cell.tool, cell.part, q0, cfg.sim_config())
            .map_err(OfflineError::Driver)?
            .with_process(SimProcess::new(link.clone(), cfg.process_origin_xy_m()));
        let meas = sim.activate().map_err(OfflineError::Driver)?;
        let mut ctrl = crate::daemon::controller_for(cfg, cell, q0, sim.info().capabilities).map_err(OfflineError::Config)?;
        ctrl.hold_at(&meas.q[..meas.n]);
        let max_ctrl = shared::msg::MAX_CTRL;
        let depth = cfg.start.queue_depth;
        let buffers = crate::daemon::ingest_buffers(depth);
        let period_ns = (1e9 / cfg.loop_.rate_hz).round() as u64;
        let mut offline = OfflineCell {
            cell: cell.clone(),
            kind,
            reporter: Reporter::new(cell, cfg.telemetry.state_every, period_ns),
            wire: Wire::default(),
            inbox: ArrayQueue::new(crate::daemon::inbox_capacity(depth)),
            events: ArrayQueue::new(256 + 2 * ctrl.slots()),
            returns: ArrayQueue::new(buffers),
            ctrl,
            sim,
            link,
            spare: (0..buffers).map(|_| Box::new(Prepared::with_capacity(max_ctrl))).collect(),
            meas,
            period_s: 1.0 / cfg.loop_.rate_hz,
            cycle: 0,
            params_seen: 0,
            checker: crate::ingest::Checker::new(cell.ensemble.joint_names().to_vec(), cell.ensemble.limits().to_vec())
                .map_err(|e| OfflineError::Driver(DriverError(e)))?
                .with_durations(cfg.duration_bounds()),
        };
        // Its caller holds the lease from the first cycle, and keeps it by beating.
        offline.heartbeat();
        Ok(offline)
    }

    /// The measured joint positions now.
    pub fn q(&self) -> &[f64] {
        &self.meas.q[..self.meas.n]
    }

    /// Loop time now (s).
    pub fn time_s(&self) -> f64 {
        self.cycle as f64 * self.period_s
    }

    /// The process the patches undergo.
    pub fn kind(&self) -> ProcessKind {
        self.kind
    }

    /// The next trial (the next contact parameters with a new trial id) gets a fresh patch
    /// made with `seed`; patches left from earlier trials are dropped.
    pub fn fresh_patch(&mut self, seed: u64) -> Result<(), OfflineError> {
        while self.link.fresh.pop().is_some() {}
        let patch = Patch::new(self.kind, seed).map_err(OfflineError::Patch)?;
        let _ = self.link.fresh.push((seed, patch));
        Ok(())
    }

    /// The owner is alive (the daemon's heartbeat message). The offline cell has one client,
    /// its caller: the lease it holds is [`OFFLINE_OWNER`]'s, and what it offers is stamped so.
    pub fn heartbeat(&mut self) {
        let _ = self.inbox.push(Inbound::Heartbeat { owner: OFFLINE_OWNER, pid: std::process::id(), release: false });
    }

    /// Process parameters to take effect at once (the daemon's parameters message, validated
    /// as ingest validates it; a move's own travel with it). Returns whether they were taken.
    pub fn params(&mut self, mut p: shared::msg::ProcessParams) -> bool {
        p.header.owner = OFFLINE_OWNER;
        p.validate().is_ok() && self.inbox.push(Inbound::Params(p)).is_ok()
    }

    /// Validates and prepares `msg` as ingest does and hands it to the loop. A refusal at this
    /// stage is the wire event ingest would publish (also queued on the wire); the loop's own
    /// decision (accepted, or a start mismatch, a full queue) comes as an event from a cycle.
    /// Moves start now, queued or blended: a time on the host's clock means nothing here.
    pub fn offer(&mut self, msg: &Trajectory) -> Option<ExecutorEvent> {
        let id = msg.header.trajectory_id;
        let reject = |code: u32, joint: u32, value: f64, limit: f64| {
            let mut h = Header::new(0, crate::rt::now_ns());
            h.trajectory_id = id;
            ExecutorEvent { header: h, kind: event_kind::REJECTED, code, joint, reserved: 0, value, limit }
        };
        let refusal = (|| {
            if let StartPolicy::AtTime { .. } = msg.start() {
                return Some(reject(event_code::INVALID, u32::MAX, 0.0, 0.0));
            }
            let Some(mut buf) = self.spare.pop() else { return Some(reject(event_code::BUSY, u32::MAX, 0.0, 0.0)) };
            // Exactly ingest's checks (validation, durations, joints, limits).
            if let Err(r) = self.checker.prepare(msg, &mut buf) {
                self.spare.push(buf);
                let (code, joint, value, limit) = r.event();
                return Some(reject(code, joint, value, limit));
            }
            buf.owner = OFFLINE_OWNER;
            match self.inbox.push(Inbound::Trajectory(buf, 0.0)) {
                Ok(()) => None,
                Err(Inbound::Trajectory(b, _)) => {
                    self.spare.push(b);
                    Some(reject(event_code::BUSY, u32::MAX, 0.0, 0.0))
                }
                Err(_) => Some(reject(event_code::BUSY, u32::MAX, 0.0, 0.0)),
            }
        })();
        if let Some(ev) = refusal {
            self.wire.events.push(ev);
        }
        refusal
    }

    /// One control cycle: driver read, controller step, driver write; what it published is
    /// added to the wire (take it with [`take_wire`](Self::take_wire)).
    pub fn step(&mut self) {
        self.cycle_once();
        let wire = &mut self.wire;
        let mut put = |o: Output| match o {
            Output::State(s) => wire.state = Some(s),
            Output::Event(e) => wire.events.push(e),
            Output::Feedback(f) => wire.feedback.push(f),
        };
        if let Some(smp) = self.ctrl.last_sample() {
            let smp = *smp;
            self.reporter.sample(&smp, &mut put);
        }
        while let Some(e) = self.events.pop() {
            self.reporter.event(&e, &mut put);
        }
        // A trial ended (its parameters went free): its patch is measured.
        while let Some(done) = self.link.used.pop() {
            put(Output::Feedback(crate::patches::measure(&done)));
        }
    }

    /// What was published since the last call.
    pub fn take_wire(&mut self) -> Wire {
        std::mem::take(&mut self.wire)
    }

    fn cycle_once(&mut self) {
        self.cycle += 1;
        let t = self.time_s();
        let period_ns = (self.period_s * 1e9).round() as u64;
        let wake = Wake { deadline_ns: self.cycle * period_ns, lateness_ns: 0, period_ns, missed: 0 };
        if let Err(f) = self.sim.read(t, &mut self.meas) {
            self.ctrl.driver_fault(t, f, &self.events);
        }
        let cmd = *self.ctrl.step(t, self.period_s, &wake, &self.meas, &self.inbox, &self.events, &self.returns);
        let (params, version) = self.ctrl.params();
        if version != self.params_seen {
            self.params_seen = version;
            self.sim.process_params(t, params);
        }
        if let Err(f) = self.sim.write(t, &cmd) {
            self.ctrl.driver_fault(t, f, &self.events);
        }
        while let Some(b) = self.returns.pop() {
            self.spare.push(b);
        }
    }
}
