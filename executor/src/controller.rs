//! One control cycle, everything but the driver I/O and the clock: take what arrived
//! (trajectories, parameters, heartbeats, stop requests), interpolate, supervise, compute the
//! command, and report events. The real-time runner calls [`Controller::step`] between
//! `driver.read` and `driver.write`; tests call it directly with a simulated clock.
//!
//! Nothing here allocates, locks or blocks: inputs and outputs are lock-free bounded queues
//! (`crossbeam_queue::ArrayQueue`), trajectories travel as preallocated [`Prepared`] buffers
//! that are swapped, never created or dropped: the ingest thread hands over a filled buffer,
//! the controller hands back the stale one it replaced (or the same one, if rejected).

use crossbeam_queue::ArrayQueue;
use shared::math::MAX_DOF;
use shared::msg::ProcessParams;

use crate::control::ImpedanceLaw;
use crate::driver::{DriverFault, JointCommand, JointState};
use crate::interpolator::{Interpolator, Motion, Prepared, Rejection, Setpoint};
use crate::safety::{Fault, Notice, Supervisor};
use crate::timing::Wake;

/// Trajectories the controller can hold at once (running, blending from, queued, timed).
pub const SLOTS: usize = 4;

/// What arrives for the loop.
#[derive(Debug, Clone)]
pub enum Inbound {
    /// A checked, prepared trajectory; `start_s` is its `at time` start (executor clock).
    Trajectory(Box<Prepared>, f64),
    /// New process parameters (validated).
    Params(ProcessParams),
    /// The planner is alive.
    Heartbeat,
    /// Stop (controlled) and hold.
    Stop,
}

/// What the loop reports. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A trajectory was accepted.
    Accepted(u64),
    /// A trajectory was refused.
    Rejected(u64, Rejection),
    /// A trajectory started moving.
    Started(u64),
    /// A trajectory ended normally.
    Finished(u64),
    /// Parameters of a trial are in force.
    ParamsApplied(u64),
    /// A fault: the motion is being stopped.
    Fault(Fault),
    /// A stop requested from outside began.
    StopRequested,
    /// The robot came to rest after a stop.
    Stopped,
    /// Planner heartbeat lost / back.
    Planner(Notice),
}

/// One cycle's telemetry, for the non-real-time side. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Executor time (s).
    pub t: f64,
    /// Cycle number.
    pub cycle: u64,
    /// Wake-up timing.
    pub wake: Wake,
    /// Compute time of the previous cycle (ns), filled in by the runner.
    pub compute_ns: u64,
    /// Set point.
    pub setpoint: Setpoint,
    /// Measured state.
    pub measured: JointState,
    /// Commanded positions.
    pub q_cmd: [f64; MAX_DOF],
    /// Admittance offset (tool axes).
    pub offset: [f64; 6],
    /// Whether a fault is latched.
    pub faulted: bool,
    /// Trial of the parameters in force.
    pub trial_id: u64,
    /// Normal-force set point in force (N; 0 in free motion).
    pub force_setpoint_n: f64,
}

/// The cycle logic. See the module docs.
#[derive(Debug)]
pub struct Controller {
    interp: Interpolator,
    law: ImpedanceLaw,
    safety: Supervisor,
    slots: Vec<Prepared>,
    in_use: [bool; SLOTS],
    fault: Option<Fault>,
    cmd: JointCommand,
    cycle: u64,
    was_stopping: bool,
    last_sample: Option<Sample>,
    params_version: u64,
}

impl Controller {
    /// The process parameters in force, and how many times parameters were applied (the
    /// loop tells the driver when this count changes).
    pub fn params(&self) -> (&ProcessParams, u64) {
        (self.law.params(), self.params_version)
    }

    /// A controller holding `q0`. `max_ctrl` (control points per joint) sizes the trajectory buffers. Allocates here,
    /// never in `step`.
    pub fn new(interp: Interpolator, law: ImpedanceLaw, safety: Supervisor, q0: &[f64], max_ctrl: usize) -> Controller {
        Controller {
            interp,
            law,
            safety,
            slots: (0..SLOTS).map(|_| Prepared::with_capacity(max_ctrl)).collect(),
            in_use: [false; SLOTS],
            fault: None,
            cmd: JointCommand::hold(q0.len(), q0),
            cycle: 0,
            was_stopping: false,
            last_sample: None,
            params_version: 0,
        }
    }

    /// Holds the measured position `q` (call once after the driver's `activate`, before the
    /// first cycle): the robot is commanded to stay where it is, wherever the cell file's home
    /// is. Returns whether it was applied (only while nothing runs).
    pub fn hold_at(&mut self, q: &[f64]) -> bool {
        let ok = self.interp.hold_at(q);
        if ok {
            self.cmd = JointCommand::hold(self.cmd.n, q);
        }
        ok
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// The interpolator (read-only).
    pub fn interpolator(&self) -> &Interpolator {
        &self.interp
    }

    /// The last cycle's telemetry.
    pub fn last_sample(&self) -> Option<&Sample> {
        self.last_sample.as_ref()
    }

    /// Whether nothing is moving or pending.
    pub fn idle(&self) -> bool {
        !self.interp.busy() && self.interp.last().motion == Motion::Idle
    }

    fn raise(&mut self, t: f64, f: Fault, events: &ArrayQueue<Event>) {
        if self.fault.is_none() {
            self.fault = Some(f);
            self.interp.stop(t);
            self.safety.clear_goal();
            let _ = events.push(Event::Fault(f));
        }
    }

    /// The driver failed this cycle.
    pub fn driver_fault(&mut self, t: f64, f: DriverFault, events: &ArrayQueue<Event>) {
        self.raise(t, Fault::Driver(f), events);
    }

    fn take_inbound(&mut self, t: f64, msg: Inbound, events: &ArrayQueue<Event>, returns: &ArrayQueue<Box<Prepared>>) {
        match msg {
            Inbound::Trajectory(mut p, start_s) => {
                let id = p.id;
                let Some(slot) = (0..SLOTS).find(|&s| !self.in_use[s]) else {
                    let _ = events.push(Event::Rejected(id, Rejection::QueueFull));
                    let _ = returns.push(p);
                    return;
                };
                // Swap the buffer in; the stale one goes back to be refilled.
                core::mem::swap(&mut *p, &mut self.slots[slot]);
                match self.interp.offer(slot, &self.slots, t, start_s) {
                    Ok(started) => {
                        self.in_use[slot] = true;
                        if self.fault.is_some() && !self.interp.busy_stopping() {
                            self.fault = None;
                        }
                        let _ = events.push(Event::Accepted(id));
                        if started {
                            self.safety.clear_goal();
                            let _ = events.push(Event::Started(id));
                        }
                    }
                    Err(r) => {
                        // Swap back: the refused trajectory returns in its own buffer.
                        core::mem::swap(&mut *p, &mut self.slots[slot]);
                        let _ = events.push(Event::Rejected(id, r));
                    }
                }
                let _ = returns.push(p);
            }
            Inbound::Params(p) => {
                self.law.set_params(&p);
                self.params_version += 1;
                let _ = events.push(Event::ParamsApplied(p.header.trial_id));
            }
            Inbound::Heartbeat => self.safety.heartbeat(t),
            Inbound::Stop => {
                self.interp.stop(t);
                self.safety.clear_goal();
                let _ = events.push(Event::StopRequested);
            }
        }
    }

    /// One cycle at executor time `t` (s), `dt` since the previous cycle, with the driver's
    /// measurement; returns the command to write.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        wake: &Wake,
        meas: &JointState,
        inbox: &ArrayQueue<Inbound>,
        events: &ArrayQueue<Event>,
        returns: &ArrayQueue<Box<Prepared>>,
    ) -> &JointCommand {
        self.cycle += 1;
        // Bounded work per cycle: at most a few messages.
        for _ in 0..4 {
            match inbox.pop() {
                Some(m) => self.take_inbound(t, m, events, returns),
                None => break,
            }
        }
        let (sp, tr) = self.interp.sample(t, &self.slots);
        for &s in tr.released.as_slice() {
            self.in_use[s] = false;
        }
        // A queued trajectory ends and the next starts in the same cycle: report the end first.
        if let Some(id) = tr.finished {
            let _ = events.push(Event::Finished(id));
            if sp.motion == Motion::Idle {
                self.safety.expect_goal(&sp.q, t);
            }
        }
        if let Some(id) = tr.started {
            self.safety.clear_goal();
            let _ = events.push(Event::Started(id));
        }
        if let Some((id, r)) = tr.rejected {
            let _ = events.push(Event::Rejected(id, r));
        }
        let stopping = sp.motion == Motion::Stopping;
        if self.was_stopping && !stopping {
            let _ = events.push(Event::Stopped);
        }
        self.was_stopping = stopping;
        let (fault, notice) = self.safety.check(t, self.cycle, wake, &sp, meas);
        if let Some(n) = notice {
            let _ = events.push(Event::Planner(n));
        }
        if let Some(f) = fault {
            self.raise(t, f, events);
        }
        self.law.compute(t, dt, &sp, meas, &mut self.cmd);
        self.last_sample = Some(Sample {
            t,
            cycle: self.cycle,
            wake: *wake,
            compute_ns: 0,
            setpoint: sp,
            measured: *meas,
            q_cmd: self.cmd.q,
            offset: self.law.offset(),
            faulted: self.fault.is_some(),
            trial_id: self.law.params().header.trial_id,
            force_setpoint_n: if self.law.params().mode == shared::msg::params_mode::IMPEDANCE {
                self.law.params().normal_force_n
            } else {
                0.0
            },
        });
        &self.cmd
    }
}
