//! One control cycle, everything but the driver I/O and the clock: take what arrived
//! (trajectories, parameters, heartbeats, stop requests), interpolate, supervise, compute the
//! command, and report events. The real-time runner calls [`Controller::step`] between
//! `driver.read` and `driver.write`; tests call it directly with a simulated clock.
//!
//! Nothing here allocates, locks or blocks: inputs and outputs are lock-free bounded queues
//! (`crossbeam_queue::ArrayQueue`), trajectories travel as preallocated [`Prepared`] buffers
//! that are swapped, never created or dropped: the ingest thread hands over a filled buffer,
//! the controller hands back the stale one it replaced (or the same one, if rejected). The
//! controller owns one slot per trajectory the interpolator can hold (queue depth + 3),
//! allocated in [`Controller::new`].
//!
//! **Parameters with a move.** A trajectory that carries [`ProcessParams`] has them applied in
//! the cycle it becomes active (started now, at its time, at the end of its predecessor, or as
//! a blend target), after the interpolator's sample and before the control law, exactly as an
//! [`Inbound::Params`] taken in that cycle would be: the law uses them in that cycle, the
//! parameter count the loop watches for the driver's `process_params` hook changes, and
//! [`Event::ParamsApplied`] names the move.
//!
//! **Cancellation.** A stop, a fault or a blend that ends trajectories before their end reports
//! each one as [`Event::Cancelled`] (the running one with `started = true`, then the queue in
//! order), so every accepted trajectory ends in `Finished`, `Cancelled` or (a timed start that
//! could not start) `Rejected`.
//!
//! **Finite commands only.** A set point the interpolator finds non-finite comes back as the
//! last finite one (`Transitions::non_finite`), and a command the law makes non-finite is
//! replaced by the previous cycle's; either raises [`Fault::NonFinite`] and a controlled stop
//! from the last finite set point. The driver never receives NaN or ∞.
//!
//! **Stalls.** The law integrates at most [`LAW_DT_MAX_S`] per cycle: after a host stall its
//! virtual (admittance) dynamics resume where they were instead of taking one explicit step
//! of the whole gap.

use crossbeam_queue::ArrayQueue;
use shared::math::MAX_DOF;
use shared::msg::ProcessParams;

use crate::control::ImpedanceLaw;
use crate::driver::{DriverFault, JointCommand, JointState};
use crate::interpolator::{Interpolator, MAX_HELD, Motion, Prepared, Rejection, Setpoint};
use crate::safety::{Fault, Notice, StalePolicy, Supervisor};
use crate::timing::Wake;

/// The most trajectory slots a controller can have (running, blending from, timed, and the
/// deepest queue).
pub const MAX_SLOTS: usize = MAX_HELD;
/// Inbound messages taken per cycle at most (bounded work; a full queue of moves sent at once
/// is in within a few cycles).
pub const INBOUND_PER_CYCLE: usize = 8;

/// The longest step the control law integrates at once (s): after a longer gap (a host
/// stall) its virtual dynamics resume where they were instead of leaping.
pub const LAW_DT_MAX_S: f64 = 0.005;

/// What arrives for the loop.
#[derive(Debug, Clone)]
pub enum Inbound {
    /// A checked, prepared trajectory; `start_s` is its `at time` start (executor clock).
    Trajectory(Box<Prepared>, f64),
    /// New process parameters (validated).
    Params(ProcessParams),
    /// A client's heartbeat (`shared::msg::Heartbeat`): its lease id, process id, and whether
    /// it gives the lease up.
    Heartbeat {
        /// Lease id (`header.owner`).
        owner: u64,
        /// Process id.
        pid: u32,
        /// It gives the lease up.
        release: bool,
    },
    /// Stop (controlled) and hold.
    Stop,
}

/// Why an accepted trajectory will not run to its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cancel {
    /// A stop was requested ([`Inbound::Stop`]).
    Stop,
    /// A fault stopped the motion.
    Fault(Fault),
    /// A blend replaced it (or the trajectory it was queued behind).
    Replaced,
}

/// What the loop reports. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A trajectory was accepted; `waiting` moves now wait behind the running one, of `depth`.
    Accepted {
        /// The trajectory.
        id: u64,
        /// Moves waiting after it was accepted.
        waiting: usize,
        /// The queue depth.
        depth: usize,
    },
    /// A trajectory was refused.
    Rejected(u64, Rejection),
    /// A trajectory started moving.
    Started(u64),
    /// A trajectory ended normally.
    Finished(u64),
    /// Parameters are in force.
    ParamsApplied {
        /// Their trial id.
        trial: u64,
        /// The move that carried them (0: a parameters message).
        trajectory: u64,
    },
    /// An accepted trajectory will not run to its end.
    Cancelled {
        /// The trajectory.
        id: u64,
        /// Whether it had started (else it was waiting).
        started: bool,
        /// Why.
        why: Cancel,
    },
    /// A fault: the motion is being stopped.
    Fault(Fault),
    /// A stop requested from outside began.
    StopRequested,
    /// The robot came to rest after a stop.
    Stopped,
    /// The lease was granted or ended.
    Lease(Notice),
    /// Parameters refused: their sender does not hold the lease (`held`: another client
    /// does).
    ParamsRefused {
        /// Their trial id.
        trial: u64,
        /// Whether another client holds the lease.
        held: bool,
    },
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
    /// The lease holder's lease id and process id ((0, 0): nobody).
    pub lease: (u64, u32),
}

/// The cycle logic. See the module docs.
#[derive(Debug)]
pub struct Controller {
    interp: Interpolator,
    law: ImpedanceLaw,
    safety: Supervisor,
    slots: Vec<Prepared>,
    in_use: [bool; MAX_SLOTS],
    fault: Option<Fault>,
    cmd: JointCommand,
    cycle: u64,
    was_stopping: bool,
    last_sample: Option<Sample>,
    params_version: u64,
}

/// Hands a trajectory buffer back to the ingest side.
///
/// The push cannot fail: every `Box<Prepared>` in circulation was made at start-up (the
/// daemon's ingest buffers, `daemon::ingest_buffers(depth)`, or the offline cell's spares), the
/// controller's slots hold contents swapped in and out, never boxes, and the return queue is
/// made with room for all the boxes there are (`daemon::run`: ingest buffers + slots + 2; the
/// offline cell: its spares). A box is in at most one place at a time (ingest's free list, the
/// inbox, here, or the return queue), so the queue holds at most every box. Were it to fail
/// anyway, the box would be freed here — a deallocation in the loop — and ingest would have
/// one buffer fewer: hence the debug assertion.
#[inline]
fn give_back(returns: &ArrayQueue<Box<Prepared>>, p: Box<Prepared>) {
    let r = returns.push(p);
    debug_assert!(r.is_ok(), "the return queue has room for every trajectory buffer in circulation");
}

/// The first joint whose command (q, q̇, q̈, τ) is not finite.
fn non_finite_joint(c: &JointCommand) -> Option<usize> {
    let n = c.n.min(MAX_DOF);
    (0..n).find(|&j| !(c.q[j].is_finite() && c.qd[j].is_finite() && c.qdd[j].is_finite() && c.tau[j].is_finite()))
}

impl Controller {
    /// The process parameters in force, and how many times parameters were applied (the
    /// loop tells the driver when this count changes).
    pub fn params(&self) -> (&ProcessParams, u64) {
        (self.law.params(), self.params_version)
    }

    /// A controller holding `q0`, with one trajectory slot per trajectory `interp` can hold
    /// ([`Interpolator::max_held`]: its queue depth + 3); `max_ctrl` (control points per
    /// joint) sizes them. Allocates here, never in `step`.
    pub fn new(interp: Interpolator, law: ImpedanceLaw, safety: Supervisor, q0: &[f64], max_ctrl: usize) -> Controller {
        let n_slots = interp.max_held().min(MAX_SLOTS);
        Controller {
            interp,
            law,
            safety,
            slots: (0..n_slots).map(|_| Prepared::with_capacity(max_ctrl)).collect(),
            in_use: [false; MAX_SLOTS],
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

    /// Trajectory slots (the queue depth + 3).
    pub fn slots(&self) -> usize {
        self.slots.len()
    }

    fn raise(&mut self, t: f64, f: Fault, events: &ArrayQueue<Event>) {
        if self.fault.is_none() {
            self.fault = Some(f);
            self.interp.stop(t);
            self.safety.clear_goal();
            let _ = events.push(Event::Fault(f));
            self.report_dropped(Cancel::Fault(f), events);
        }
    }

    /// Reports what the interpolator dropped (slots are intact until the next sample).
    fn report_dropped(&mut self, why: Cancel, events: &ArrayQueue<Event>) {
        let dropped = self.interp.take_dropped();
        for &(slot, started) in dropped.as_slice() {
            let _ = events.push(Event::Cancelled { id: self.slots[slot].id, started, why });
        }
    }

    /// The parameters of the move in `slot` (if it carries any) are in force from now on.
    fn apply_move_params(&mut self, slot: usize, events: &ArrayQueue<Event>) {
        if let Some(p) = self.slots[slot].params {
            self.law.set_params(&p);
            self.params_version += 1;
            let _ = events.push(Event::ParamsApplied { trial: p.header.trial_id, trajectory: self.slots[slot].id });
        }
    }

    /// Reports a lease change; when a lease ended, nothing its holder sent runs on unless
    /// the policy lets the running move finish (`safety` module docs): a stop (a fault,
    /// whose cancellations name it) or, under `finish`, the pending moves cancelled.
    fn lease_notice(&mut self, t: f64, n: Notice, events: &ArrayQueue<Event>) {
        let _ = events.push(Event::Lease(n));
        if let Notice::LeaseEnded { .. } = n {
            if !self.interp.busy() || self.interp.busy_stopping() {
                return;
            }
            match self.safety.config().stale_policy {
                StalePolicy::Stop => self.raise(t, Fault::StalePlanner, events),
                StalePolicy::Finish => {
                    self.interp.cancel_pending();
                    self.report_dropped(Cancel::Fault(Fault::StalePlanner), events);
                }
            }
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
                if !self.safety.holds(p.owner) {
                    let held = self.safety.lease().is_some();
                    let _ = events.push(Event::Rejected(id, Rejection::NotOwner { held }));
                    give_back(returns, p);
                    return;
                }
                let Some(slot) = (0..self.slots.len()).find(|&s| !self.in_use[s]) else {
                    // Cannot happen while slots = what the interpolator can hold; refused, not
                    // lost, if it ever did.
                    let (waiting, depth) = (self.interp.queued(), self.interp.queue_depth());
                    let _ = events.push(Event::Rejected(id, Rejection::QueueFull { waiting, depth }));
                    give_back(returns, p);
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
                        let (waiting, depth) = (self.interp.queued(), self.interp.queue_depth());
                        let _ = events.push(Event::Accepted { id, waiting, depth });
                        // A blend may have replaced the running trajectory and the queue.
                        self.report_dropped(Cancel::Replaced, events);
                        if started {
                            self.safety.clear_goal();
                            let _ = events.push(Event::Started(id));
                            self.apply_move_params(slot, events);
                        }
                    }
                    Err(r) => {
                        // Swap back: the refused trajectory returns in its own buffer.
                        core::mem::swap(&mut *p, &mut self.slots[slot]);
                        let _ = events.push(Event::Rejected(id, r));
                    }
                }
                give_back(returns, p);
            }
            Inbound::Params(p) => {
                if !self.safety.holds(p.header.owner) {
                    let held = self.safety.lease().is_some();
                    let _ = events.push(Event::ParamsRefused { trial: p.header.trial_id, held });
                    return;
                }
                self.law.set_params(&p);
                self.params_version += 1;
                let _ = events.push(Event::ParamsApplied { trial: p.header.trial_id, trajectory: 0 });
            }
            Inbound::Heartbeat { owner, pid, release } => {
                if let Some(n) = self.safety.heartbeat(owner, pid, release, t) {
                    self.lease_notice(t, n, events);
                }
            }
            Inbound::Stop => {
                self.interp.stop(t);
                self.safety.clear_goal();
                let _ = events.push(Event::StopRequested);
                self.report_dropped(Cancel::Stop, events);
            }
        }
    }

    /// One cycle at executor time `t` (s), `dt` since the previous cycle, with the driver's
    /// measurement; returns the command to write. Every trajectory buffer taken from `inbox`
    /// goes back through `returns`, which must have room for all the buffers the caller
    /// circulates.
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
        for _ in 0..INBOUND_PER_CYCLE {
            match inbox.pop() {
                Some(m) => self.take_inbound(t, m, events, returns),
                None => break,
            }
        }
        let (sp, tr) = self.interp.sample(t, &self.slots);
        for &s in tr.released.as_slice() {
            self.in_use[s] = false;
        }
        if let Some(joint) = tr.non_finite {
            // `sp` is already the last finite set point; the stop ramps from it.
            self.raise(t, Fault::NonFinite { joint }, events);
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
            if let Some(slot) = tr.started_slot {
                self.apply_move_params(slot, events);
            }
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
            self.lease_notice(t, n, events);
        }
        if let Some(f) = fault {
            self.raise(t, f, events);
        }
        let previous = self.cmd;
        // The law's virtual dynamics (admittance) integrate explicitly: a host stall must not
        // become one huge step (0.5 s drove the offset to its clamp, ~100 N in contact).
        self.law.compute(t, dt.min(LAW_DT_MAX_S), &sp, meas, &mut self.cmd);
        if let Some(joint) = non_finite_joint(&self.cmd) {
            // The driver never gets a non-finite number: the last command again, then the stop.
            self.cmd = previous;
            self.raise(t, Fault::NonFinite { joint }, events);
        }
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
            lease: self.safety.lease().map_or((0, 0), |l| (l.owner, l.pid)),
        });
        &self.cmd
    }
}
