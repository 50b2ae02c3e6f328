//! The simulated cell in the calling process, on a virtual clock and as fast as the CPU goes:
//! for trials by the thousand (a dense grid of process parameters, learner runs to score),
//! where the daemons' wall-clock pacing would take hours.
//!
//! It is the daemon's loop without its threads: the same [`Controller`] (interpolator,
//! impedance law, supervisor) built from the same [`ExecutorConfig`], the same [`SimDriver`]
//! with a process patch, stepped one period per cycle exactly like the daemon's virtual clock
//! (`[sim] speedup`). What the daemon's other threads do is done here in line: a trajectory is
//! validated and prepared as ingest does, a heartbeat is given every 100 ms of loop time, and
//! the finished patch is measured as the patch worker does ([`crate::patches::measure`]).
//! The moves of a trial are offered up front, as `planner`'s execute sends them — as many as
//! the queue holds (`[start] queue_depth` behind the running one), the rest one by one as
//! moves start — each with its process parameters attached to its trajectory, so they apply
//! in the cycle the move starts. A trial here and one across the daemons therefore run the
//! same sequence on the executor's clock; only when the moves arrive differs, and that does
//! not matter while each arrives before its predecessor ends.
//!
//! Deterministic: the same moves on the same patch seed give the same measurement.
//!
//! Owns: the in-line loop and the move sequence. Must not own physics (the driver's) or
//! control (the controller's).

use crossbeam_queue::ArrayQueue;
use shared::config::Cell;
use shared::msg::{Feedback, ProcessParams, StartPolicy, Trajectory};

use shared::process::ProcessKind;

use crate::config::{ConfigError, ExecutorConfig, Rule, Value, ValueError};
use crate::controller::{Controller, Event, Inbound};
use crate::driver::sim::{SimDriver, SimProcess};
use crate::driver::{DriverError, JointState, RobotDriver};
use crate::interpolator::Prepared;
use crate::patches::{Patch, PatchLink};
use crate::timing::Wake;

/// One move of a trial: a trajectory, with the parameters to apply when it starts attached
/// ([`Trajectory::attach_params`]; none: the ones in force stay).
#[derive(Debug, Clone, Copy)]
pub struct Move<'a> {
    /// What the move is (for errors: "approach", "raster", ...).
    pub name: &'a str,
    /// The trajectory (its start policy and attached parameters are used as sent).
    pub trajectory: &'a Trajectory,
}

/// What a trial did.
#[derive(Debug, Clone, Copy)]
pub struct TrialRun {
    /// The patch's measurement (a [`Feedback`] with `flags::MEASUREMENT`).
    pub measurement: Feedback,
    /// Mean normal contact force while the contact moves (those starting impedance
    /// parameters of a trial) ran and the tool touched (N).
    pub force_mean_n: f64,
    /// Their duration together (s, loop time).
    pub contact_move_s: f64,
    /// Loop time the whole sequence took (s).
    pub loop_time_s: f64,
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
    /// A move was refused (its name and the reason).
    Rejected(String, String),
    /// A fault stopped the robot.
    Fault(String),
    /// The sequence did not end within its time budget (s of loop time).
    Timeout(f64),
    /// No measurement: no move applied trial parameters.
    NoMeasurement,
}

impl core::fmt::Display for OfflineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "offline cell: {e}"),
            Self::Driver(e) => write!(f, "offline cell: {e}"),
            Self::Patch(e) => write!(f, "offline cell: patch: {e}"),
            Self::Rejected(m, r) => write!(f, "the {m} was rejected: {r}"),
            Self::Fault(e) => write!(f, "fault: {e}"),
            Self::Timeout(s) => write!(f, "the trial did not end within {s:.0} s of loop time"),
            Self::NoMeasurement => write!(f, "no patch was used: no move applied trial parameters (impedance, trial_id ≠ 0)"),
        }
    }
}

impl core::error::Error for OfflineError {}

/// The cell, its controller and simulator, stepped in line. See the module docs.
pub struct OfflineCell {
    cell: Cell,
    kind: ProcessKind,
    ctrl: Controller,
    sim: SimDriver,
    link: PatchLink,
    depth: usize,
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
        Ok(OfflineCell {
            cell: cell.clone(),
            kind,
            depth,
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
        })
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

    /// Validates and prepares `msg` as ingest does, and queues it.
    fn offer(&mut self, m: &Move<'_>) -> Result<u64, OfflineError> {
        let reject = |r: String| OfflineError::Rejected(m.name.to_string(), r);
        m.trajectory.validate().map_err(|e| reject(e.to_string()))?;
        let mut buf = self.spare.pop().ok_or_else(|| reject("no free trajectory buffer".into()))?;
        if let Err(e) = buf.load(m.trajectory, self.cell.ensemble.joint_names()) {
            self.spare.push(buf);
            return Err(reject(format!("{e:?}")));
        }
        if let Err(v) = buf.check_limits(self.cell.ensemble.limits()) {
            self.spare.push(buf);
            return Err(reject(format!("joint {}: {v}", v.joint)));
        }
        if let StartPolicy::AtTime { .. } = buf.start {
            self.spare.push(buf);
            return Err(reject("offline moves start now or queued, not at a time".into()));
        }
        self.inbox.push(Inbound::Trajectory(buf, 0.0)).map_err(|_| reject("inbox full".into()))?;
        Ok(m.trajectory.header.trajectory_id)
    }

    /// Runs `moves` in order on a fresh patch with seed `patch_seed`, then measures it.
    /// Moves must have distinct trajectory ids. The trial starts with the first impedance
    /// parameters of a trial id; free parameters of the same id lift between strokes;
    /// parameters of trial 0 end it (and so does the end of the sequence). Parameters travel
    /// attached to the moves' trajectories.
    pub fn run_trial(&mut self, moves: &[Move<'_>], patch_seed: u64) -> Result<TrialRun, OfflineError> {
        while self.link.fresh.pop().is_some() {}
        while self.link.used.pop().is_some() {}
        let patch = Patch::new(self.kind, patch_seed).map_err(OfflineError::Patch)?;
        let _ = self.link.fresh.push((patch_seed, patch));
        let t_start = self.time_s();
        let budget_s: f64 = 30.0 + moves.iter().map(|m| 2.0 * m.trajectory.duration_s).sum::<f64>();
        let contact_ids: Vec<bool> = moves.iter().map(|m| m.trajectory.params().is_some_and(|p| p.is_trial_contact())).collect();
        if !contact_ids.contains(&true) {
            return Err(OfflineError::NoMeasurement);
        }
        let mut ids = vec![0u64; moves.len()];
        // As many moves as the queue holds behind the first, the rest as moves start: a
        // move is offered while fewer than `depth` wait (the first starts at once).
        let (mut offered, mut started) = (0usize, 0usize);
        let (mut force_sum, mut force_n, mut contact_started, mut contact_s) = (0.0, 0usize, None::<f64>, 0.0);
        let mut first_contact_id = 0;
        let mut active: Option<usize> = None;
        let mut finished_last = false;
        let beat_every = (0.1 / self.period_s).round().max(1.0) as u64;
        while !finished_last {
            while offered < moves.len() && offered < started.max(1) + self.depth {
                ids[offered] = self.offer(&moves[offered])?;
                offered += 1;
            }
            if self.cycle.is_multiple_of(beat_every) {
                let _ = self.inbox.push(Inbound::Heartbeat);
            }
            self.cycle_once();
            while let Some(ev) = self.events.pop() {
                let which = |id: u64| ids.iter().position(|&i| i != 0 && i == id);
                match ev {
                    Event::Rejected(id, r) => {
                        let name = which(id).map_or("trajectory", |k| moves[k].name);
                        return Err(OfflineError::Rejected(name.to_string(), format!("{r:?}")));
                    }
                    Event::Fault(f) => return Err(OfflineError::Fault(format!("{f:?}"))),
                    Event::Started(id) => {
                        let Some(k) = which(id) else { continue };
                        started += 1;
                        if contact_ids[k] {
                            contact_started = Some(self.time_s());
                            if first_contact_id == 0 {
                                first_contact_id = id;
                            }
                        }
                        active = Some(k);
                    }
                    Event::Finished(id) => {
                        let Some(k) = which(id) else { continue };
                        if contact_ids[k]
                            && let Some(t0) = contact_started.take()
                        {
                            contact_s += self.time_s() - t0;
                        }
                        finished_last |= k + 1 == moves.len();
                    }
                    _ => {}
                }
            }
            if active.is_some_and(|k| contact_ids[k]) {
                let c = self.sim.contact();
                if c.touching {
                    force_sum += c.normal_force_n;
                    force_n += 1;
                }
            }
            if self.time_s() - t_start > budget_s {
                return Err(OfflineError::Timeout(budget_s));
            }
        }
        // A trial still in force when the sequence ended is over now.
        if self.ctrl.params().0.header.trial_id != 0 {
            self.inbox.push(Inbound::Params(ProcessParams::free())).map_err(|_| OfflineError::NoMeasurement)?;
            self.cycle_once();
        }
        let done = self.link.used.pop().ok_or(OfflineError::NoMeasurement)?;
        let mut measurement = crate::patches::measure(&done);
        measurement.header.trajectory_id = first_contact_id;
        Ok(TrialRun {
            measurement,
            force_mean_n: if force_n > 0 { force_sum / force_n as f64 } else { 0.0 },
            contact_move_s: contact_s,
            loop_time_s: self.time_s() - t_start,
        })
    }
}
