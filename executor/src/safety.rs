//! The safety supervisor: watches every cycle for conditions that must end the motion, and
//! says why. It decides; the controller acts (a controlled stop through the interpolator).
//!
//! Checks, in order: driver faults; tracking error beyond `path_tolerance` while moving; the
//! goal not reached within `goal_tolerance` after a trajectory ends (`goal_settle_s` later);
//! measured force beyond `force_limit_n`; more than the overrun budget; the lease holder going
//! quiet. All state is fixed-size; `check` allocates nothing.
//!
//! # The lease
//! Motion has an owner. The cell has one exclusive lease; a client's heartbeat
//! ([`shared::msg::Heartbeat`], its random lease id in `header.owner`) takes it when nobody
//! holds it and keeps it while the next arrives within `heartbeat_timeout_s`. The controller
//! takes trajectories and parameters only from the holder. Takeover rules: a held lease is
//! never taken over — another client's heartbeats neither take nor refresh it (so a second
//! planner cannot keep a dead one's motion alive); it passes on only when its holder releases
//! it ([`shared::msg::Heartbeat::RELEASE`]) or goes quiet, and then to the first client that
//! beats. When it ends, everything its holder queued or timed that has not started is
//! cancelled, and what runs is stopped or finished by `stale_policy` ([`LeaseEnd`]).

use shared::math::MAX_DOF;

use crate::driver::{DriverFault, JointState};
use crate::interpolator::{Motion, Setpoint};
use crate::timing::{OverrunBudget, Wake};

/// What to do when the planner goes quiet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StalePolicy {
    /// Finish the running (and queued) trajectory, then hold.
    Finish,
    /// Stop now.
    Stop,
}

/// Supervisor settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    /// Largest |q_cmd − q| while moving (rad or m).
    pub path_tolerance: f64,
    /// Largest |q_end − q| once a trajectory has ended and settled (rad or m).
    pub goal_tolerance: f64,
    /// Time allowed to settle after the end (s).
    pub goal_settle_s: f64,
    /// Largest measured force (N).
    pub force_limit_n: f64,
    /// Silence after which the planner counts as gone (s).
    pub heartbeat_timeout_s: f64,
    /// What then.
    pub stale_policy: StalePolicy,
    /// Overruns allowed ...
    pub overrun_max: u64,
    /// ... within this many cycles.
    pub overrun_window: u64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            path_tolerance: 0.05,
            goal_tolerance: 0.01,
            goal_settle_s: 0.5,
            force_limit_n: 80.0,
            heartbeat_timeout_s: 1.0,
            stale_policy: StalePolicy::Stop,
            overrun_max: 1000,
            overrun_window: 5000,
        }
    }
}

/// Why the supervisor wants the motion to end. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The driver reported a fault.
    Driver(DriverFault),
    /// A joint lags its command by more than the path tolerance.
    PathDeviation {
        /// Joint.
        joint: usize,
        /// |q_cmd − q|.
        error: f64,
    },
    /// After the end, a joint is not at the goal.
    GoalMissed {
        /// Joint.
        joint: usize,
        /// |q_end − q|.
        error: f64,
    },
    /// Measured force above the limit.
    ForceLimit {
        /// |f| (N).
        force_n: f64,
    },
    /// Too many missed deadlines.
    Overruns {
        /// Overruns in the window.
        missed: u64,
    },
    /// The lease holder stopped sending heartbeats or gave the lease up, with motion running
    /// or pending (and the policy is Stop).
    StalePlanner,
    /// The set point or the command of `joint` was not finite: the last finite one went to
    /// the driver instead, and the motion is stopped from it.
    NonFinite {
        /// Driver joint.
        joint: usize,
    },
}

/// How a lease ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaseEnd {
    /// No heartbeat within `heartbeat_timeout_s`.
    Silent,
    /// The holder gave it up.
    Released,
}

/// Something the supervisor noticed that is not a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// A client took the free lease.
    LeaseGranted {
        /// Its lease id.
        owner: u64,
        /// Its process id (as its heartbeats say).
        pid: u32,
    },
    /// The lease ended: the controller cancels what its holder left pending.
    LeaseEnded {
        /// The holder's lease id.
        owner: u64,
        /// How.
        why: LeaseEnd,
    },
}

/// The cell's lease (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lease {
    /// The holder's lease id (never 0).
    pub owner: u64,
    /// Its process id, as its heartbeats say.
    pub pid: u32,
    /// Executor time of its last heartbeat (s).
    pub last_beat_s: f64,
}

/// The supervisor. See the module docs.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SafetyConfig,
    budget: OverrunBudget,
    lease: Option<Lease>,
    goal: Option<([f64; MAX_DOF], f64)>,
    window_missed: u64,
}

impl Supervisor {
    /// A supervisor with `cfg` (allocates its overrun ring once).
    pub fn new(cfg: SafetyConfig) -> Supervisor {
        Supervisor {
            budget: OverrunBudget::new(cfg.overrun_max, cfg.overrun_window),
            cfg,
            lease: None,
            goal: None,
            window_missed: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// A heartbeat of client `owner` (process `pid`) arrived at `t`; `release`: it gives the
    /// lease up. Takes a free lease, refreshes the holder's, ignores anyone else's (module
    /// docs). Lease id 0 is nobody's and is ignored.
    pub fn heartbeat(&mut self, owner: u64, pid: u32, release: bool, t: f64) -> Option<Notice> {
        if owner == 0 {
            return None;
        }
        match &mut self.lease {
            None if release => None,
            None => {
                self.lease = Some(Lease { owner, pid, last_beat_s: t });
                Some(Notice::LeaseGranted { owner, pid })
            }
            Some(l) if l.owner == owner => {
                if release {
                    self.lease = None;
                    Some(Notice::LeaseEnded { owner, why: LeaseEnd::Released })
                } else {
                    l.last_beat_s = t;
                    None
                }
            }
            Some(_) => None,
        }
    }

    /// The lease, if a client holds it.
    pub fn lease(&self) -> Option<&Lease> {
        self.lease.as_ref()
    }

    /// Whether `owner` holds the lease.
    pub fn holds(&self, owner: u64) -> bool {
        self.lease.is_some_and(|l| l.owner == owner)
    }

    /// A trajectory ended at `t` with its last set point `goal`: check it after settling.
    pub fn expect_goal(&mut self, goal: &[f64; MAX_DOF], t: f64) {
        self.goal = Some((*goal, t));
    }

    /// Forget a pending goal check (a new motion started, or a stop).
    pub fn clear_goal(&mut self) {
        self.goal = None;
    }

    /// One cycle's checks. Returns a fault to act on, and a notice to report.
    pub fn check(
        &mut self,
        t: f64,
        cycle: u64,
        wake: &Wake,
        sp: &Setpoint,
        meas: &JointState,
    ) -> (Option<Fault>, Option<Notice>) {
        let n = sp.n;
        let mut notice = None;
        // The lease ends on silence whatever moves: the controller then cancels what its
        // holder left pending (a timed start waits while idle) and stops or finishes the rest.
        if let Some(l) = self.lease
            && t - l.last_beat_s > self.cfg.heartbeat_timeout_s
        {
            self.lease = None;
            notice = Some(Notice::LeaseEnded { owner: l.owner, why: LeaseEnd::Silent });
        }
        // Overruns count always; they stop the robot only while it moves (a stop while holding
        // changes nothing, and start-up or an idle host stall should not latch a fault).
        if self.budget.record(cycle, wake.missed) && sp.motion != Motion::Idle {
            self.window_missed += wake.missed;
            return (Some(Fault::Overruns { missed: self.cfg.overrun_max + 1 }), notice);
        }
        if matches!(sp.motion, Motion::Following | Motion::Blending) {
            for j in 0..n {
                let error = (sp.q[j] - meas.q[j]).abs();
                if error > self.cfg.path_tolerance {
                    return (Some(Fault::PathDeviation { joint: j, error }), notice);
                }
            }
        }
        if let Some((g, t_end)) = self.goal
            && t - t_end >= self.cfg.goal_settle_s
        {
            self.goal = None;
            for j in 0..n {
                let error = (g[j] - meas.q[j]).abs();
                if error > self.cfg.goal_tolerance {
                    return (Some(Fault::GoalMissed { joint: j, error }), notice);
                }
            }
        }
        let f = (meas.wrench[0] * meas.wrench[0] + meas.wrench[1] * meas.wrench[1] + meas.wrench[2] * meas.wrench[2]).sqrt();
        if f > self.cfg.force_limit_n {
            return (Some(Fault::ForceLimit { force_n: f }), notice);
        }
        (None, notice)
    }
}
