//! Closed-loop test rig: the default cell, a straight stroke on the panel planned with IK,
//! and a simulated-clock loop around `Controller` and `SimDriver`.
#![allow(dead_code)]

use crossbeam_queue::ArrayQueue;
use executor::control::{ImpedanceLaw, LawConfig};
use executor::controller::{Controller, Event, Inbound};
use executor::driver::sim::{SimConfig, SimDriver};
use executor::driver::{JointState, RobotDriver};
use executor::interpolator::{Interpolator, Prepared, StartTolerances};
use executor::safety::{SafetyConfig, Supervisor};
use executor::timing::Wake;
use nalgebra::Vector3;
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::ik::{EnsembleIk, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::math::pose_from_xyz_rpy;
use shared::msg::{StartPolicy, Trajectory};
use shared::spline::{FitOptions, TimeProfile, TimeScaling, fit};

pub fn cell() -> Cell {
    Cell::load(&FileRef::default_cell()).unwrap()
}

/// IK along a straight stroke on the panel from x0 to x1 (y = 0), tool z into the surface,
/// `depth` below the nominal surface; returns (s samples, joint samples, first configuration).
pub fn stroke(c: &Cell, x0: f64, x1: f64, depth: f64, seed: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = c.ensemble.dof();
    let m = 41;
    let mut ik =
        EnsembleIk::new(&c.ensemble, IkSettings { max_restarts: 0, max_iterations: 200, ..IkSettings::default() }).unwrap();
    let mut ik0 = EnsembleIk::new(&c.ensemble, IkSettings::default()).unwrap();
    let mut q = seed.to_vec();
    let mut s = Vec::with_capacity(m);
    let mut ys = Vec::with_capacity(m * n);
    for k in 0..m {
        let u = k as f64 / (m - 1) as f64;
        let pose = pose_from_xyz_rpy([x0 + u * (x1 - x0), 0.0, -depth], [std::f64::consts::PI, 0.0, 0.0]);
        let t = RelativeTarget {
            frame: c.tool,
            reference: c.part,
            point: Vector3::zeros(),
            target: PoseTarget {
                pose,
                position: PositionMatch::Exact,
                orientation: OrientationMatch::Axis { axis: [0.0, 0.0, 1.0] },
            },
        };
        let mut out = vec![0.0; n];
        let solver = if k == 0 { &mut ik0 } else { &mut ik };
        solver.solve(&[t], &q, &mut out).unwrap();
        q.copy_from_slice(&out);
        s.push(u);
        ys.extend_from_slice(&out);
    }
    (s, ys)
}

/// A trajectory message through the samples, as the planner would send it.
pub fn message(c: &Cell, s: &[f64], ys: &[f64], duration: f64, id: u64, start: StartPolicy) -> Box<Trajectory> {
    let n = c.ensemble.dof();
    let (sp, _) = fit(s, ys, n, 3, 12, FitOptions { fix_endpoints: true, smoothing: 0.0 }).unwrap();
    let names: Vec<&str> = c.ensemble.joint_names().iter().map(|s| s.as_str()).collect();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &names, TimeScaling::new(TimeProfile::Quintic, duration).unwrap(), start).unwrap();
    msg.header.trajectory_id = id;
    msg.validate().unwrap();
    msg.check_limits(c.ensemble.limits()).unwrap();
    msg
}

/// A straight joint-space move from `qa` to `qb` (driver order), quintic in time.
pub fn joint_line(c: &Cell, qa: &[f64], qb: &[f64], duration: f64, id: u64, start: StartPolicy) -> Box<Trajectory> {
    let n = c.ensemble.dof();
    let m = 21;
    let s: Vec<f64> = (0..m).map(|k| k as f64 / (m - 1) as f64).collect();
    let ys: Vec<f64> = s.iter().flat_map(|&u| (0..n).map(move |j| qa[j] + u * (qb[j] - qa[j]))).collect();
    message(c, &s, &ys, duration, id, start)
}

/// The lease id of the rig's client: its heartbeats hold the lease, its moves and
/// parameters carry it.
pub const OWNER: u64 = 0x5eed;

/// A heartbeat of the rig's client.
pub fn beat() -> Inbound {
    Inbound::Heartbeat { owner: OWNER, pid: 1, release: false }
}

/// Parameters from the rig's client.
pub fn owned(mut p: shared::msg::ProcessParams) -> shared::msg::ProcessParams {
    p.header.owner = OWNER;
    p
}

/// The message as the ingest thread prepares it, from the rig's client.
pub fn prepare(c: &Cell, msg: &Trajectory) -> Box<Prepared> {
    let mut p = Box::new(Prepared::with_capacity(512));
    p.load(msg, c.ensemble.joint_names()).unwrap();
    p.owner = OWNER;
    p
}

/// Controller + simulator + queues, stepped on a simulated 1 kHz clock.
pub struct Rig {
    pub cell: Cell,
    pub ctrl: Controller,
    pub sim: SimDriver,
    pub inbox: ArrayQueue<Inbound>,
    pub events: ArrayQueue<Event>,
    pub returns: ArrayQueue<Box<Prepared>>,
    pub meas: JointState,
    pub t: f64,
    pub cycle: u64,
    /// Periods elapsed (the clock).
    pub ticks: u64,
    pub log: Vec<Event>,
    /// Parameter changes already passed to the driver (as the daemon's loop does).
    pub params_seen: u64,
    /// Whether the rig's client beats (every 100 cycles; it beat once before the first).
    pub beating: bool,
}

impl Rig {
    pub fn new(q0: &[f64], sim_cfg: SimConfig, safety: SafetyConfig) -> Rig {
        Self::with_queue_depth(q0, sim_cfg, safety, executor::interpolator::DEFAULT_QUEUE_DEPTH)
    }

    /// A rig whose controller queues `depth` moves behind the running one.
    pub fn with_queue_depth(q0: &[f64], sim_cfg: SimConfig, safety: SafetyConfig, depth: usize) -> Rig {
        let cell = cell();
        let mut sim = SimDriver::new(cell.ensemble.clone(), cell.tool, cell.part, q0, sim_cfg).unwrap();
        let meas = sim.activate().unwrap();
        let interp = Interpolator::new(q0, cell.ensemble.limits(), StartTolerances { position: 2e-3, velocity: 1e-2 }, 2.0)
            .with_queue_depth(depth)
            .unwrap();
        let law = ImpedanceLaw::new(LawConfig::default(), sim.info().capabilities, cell.ensemble.clone(), cell.tool, cell.part);
        let ctrl = Controller::new(interp, law, Supervisor::new(safety), q0, 512);
        Rig {
            cell,
            ctrl,
            sim,
            inbox: ArrayQueue::new(96),
            events: ArrayQueue::new(256),
            returns: ArrayQueue::new(96),
            meas,
            t: 0.0,
            cycle: 0,
            ticks: 0,
            log: Vec::new(),
            params_seen: 0,
            beating: true,
        }
        .with_lease()
    }

    fn with_lease(self) -> Rig {
        self.inbox.push(beat()).unwrap();
        self
    }

    /// One cycle: read, step, write (events stay queued until `drain`). The clock counts
    /// periods (t = periods · 1 ms, no accumulated rounding), as the daemon's virtual clock.
    pub fn cycle_once(&mut self, missed: u64) {
        self.cycle += 1;
        if self.beating && self.cycle.is_multiple_of(100) {
            let _ = self.inbox.push(beat());
        }
        self.ticks += 1 + missed;
        self.t = self.ticks as f64 * 1e-3;
        let wake = Wake { deadline_ns: (self.t * 1e9) as u64, lateness_ns: 0, period_ns: 1_000_000, missed };
        if let Err(f) = self.sim.read(self.t, &mut self.meas) {
            self.ctrl.driver_fault(self.t, f, &self.events);
        }
        // As the daemon's loop: dt is the period that really passed.
        let dt = (1 + missed) as f64 * 1e-3;
        let cmd = *self.ctrl.step(self.t, dt, &wake, &self.meas, &self.inbox, &self.events, &self.returns);
        let (params, version) = self.ctrl.params();
        if version != self.params_seen {
            self.params_seen = version;
            self.sim.process_params(self.t, params);
        }
        if let Err(f) = self.sim.write(self.t, &cmd) {
            self.ctrl.driver_fault(self.t, f, &self.events);
        }
    }

    pub fn drain(&mut self) {
        while let Some(e) = self.events.pop() {
            self.log.push(e);
        }
    }

    /// Runs `seconds`, draining events every cycle, calling `each` after every cycle.
    pub fn run(&mut self, seconds: f64, mut each: impl FnMut(&mut Rig)) {
        for _ in 0..(seconds * 1000.0).round() as usize {
            self.cycle_once(0);
            self.drain();
            each(self);
        }
    }
}
