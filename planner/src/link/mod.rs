//! The planner's end of the iceoryx2 link: publishes trajectories, process parameters and
//! heartbeats; subscribes to robot state, executor events and trial feedback. Every received
//! message is validated before use; invalid ones are counted and dropped.
//!
//! [`run_moves`] runs a sequence of moves with their process parameters through it (the raster
//! job, every learning trial, `planner send`); [`connect`] reaches the cell's executor or
//! starts one as a separate process.

mod lease;
mod runner;
mod spawn;

pub use lease::{BEAT_PERIOD, Keepalive, new_owner_id};

pub use runner::{
    Approach, ExecError, ExecOptions, ExecReport, MoveTarget, OnLost, SILENCE_S, SendError, Step, Until, run_moves,
};
pub use spawn::{ConnectError, ConnectOptions, ExecutorChild, ExecutorLauncher, connect, ipc_settings};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use shared::ipc::{self, IpcError, Pub, Sub, Svc, service};
use shared::msg::{ExecutorEvent, Feedback, Header, ProcessParams, RobotState, StartPolicy, Trajectory, TrajectoryFile};

/// What arrived since the last poll.
#[derive(Debug, Default, Clone)]
pub struct Received {
    /// The newest robot state.
    pub state: Option<RobotState>,
    /// Events, in order.
    pub events: Vec<ExecutorEvent>,
    /// Feedback, in order.
    pub feedback: Vec<Feedback>,
    /// Messages that failed validation.
    pub invalid: usize,
}

/// The planner side of the link. Create it on the thread that uses it (ports are `!Send`).
pub struct Link {
    _node: Node<Svc>,
    traj_factory: PortFactory<Svc, Trajectory, ()>,
    traj: Pub<Trajectory>,
    params: Pub<ProcessParams>,
    state: Sub<RobotState>,
    events: Sub<ExecutorEvent>,
    feedback: Sub<Feedback>,
    notified: iceoryx2::port::listener::Listener<Svc>,
    /// Wakes the executor's ingest after a trajectory or parameters (none: it polls).
    wake: Option<ipc::Notifier>,
    seq: u64,
    next_id: u64,
    opened: std::time::Instant,
    /// This client's lease id, in every message it sends.
    owner: u64,
    /// Beats for `owner` while the link lives; releases the lease when dropped.
    _keepalive: Keepalive,
}

impl Link {
    /// Opens the cell's services under `namespace` (the cell name) with the given node name.
    pub fn connect(cfg: &Config, namespace: &str, node_name: &str) -> Result<Link, IpcError> {
        let node = ipc::node(cfg, node_name)?;
        let traj_factory = ipc::open::<Trajectory>(&node, namespace, service::TRAJECTORY)?;
        let other = |what: &str, e: String| IpcError::Other { what: what.into(), detail: e };
        let traj = traj_factory.publisher_builder().create().map_err(|e| other("trajectory publisher", format!("{e:?}")))?;
        let params = ipc::publisher::<ProcessParams>(&node, namespace, service::PARAMS)?;
        let state = ipc::subscriber::<RobotState>(&node, namespace, service::STATE)?;
        let events = ipc::subscriber::<ExecutorEvent>(&node, namespace, service::EVENTS)?;
        let feedback = ipc::subscriber::<Feedback>(&node, namespace, service::FEEDBACK)?;
        let notified = ipc::open_event(&node, namespace, ipc::event::NOTIFY)?
            .listener_builder()
            .create()
            .map_err(|e| other("notify listener", format!("{e:?}")))?;
        // Trajectory ids unique across planner runs: pid in the high half.
        let next_id = (u64::from(std::process::id()) << 32) | 1;
        let wake = ipc::ingest_notifier(&node, namespace).ok();
        let owner = new_owner_id();
        let keepalive = Keepalive::start(cfg, namespace, node_name, owner)?;
        Ok(Link {
            _node: node,
            traj_factory,
            traj,
            params,
            state,
            events,
            feedback,
            notified,
            wake,
            seq: 0,
            next_id,
            opened: std::time::Instant::now(),
            owner,
            _keepalive: keepalive,
        })
    }

    /// This client's lease id (`Header::owner` of everything it sends).
    pub fn owner(&self) -> u64 {
        self.owner
    }

    /// Executors listening for trajectories.
    pub fn executors(&self) -> usize {
        self.traj_factory.dynamic_config().number_of_subscribers()
    }

    fn header(&mut self) -> Header {
        self.seq += 1;
        Header { owner: self.owner, ..Header::new(self.seq, shared::clock::now_ns()) }
    }

    /// Sends a trajectory file with a start policy; returns its id.
    pub fn send_trajectory(&mut self, file: &TrajectoryFile, start: StartPolicy) -> Result<u64, SendError> {
        let t = crate::trajectory::JointTrajectory::from_file(file).map_err(|e| SendError::Invalid(e.to_string()))?;
        self.send_move(&t.with_start(start))
    }

    /// Sends a move; returns its id.
    pub fn send_move(&mut self, t: &crate::trajectory::JointTrajectory) -> Result<u64, SendError> {
        let id = self.next_id;
        self.next_id += 1;
        let header = self.header();
        let mut sample = self.traj.loan().map_err(|e| SendError::Transport(format!("loan a trajectory sample: {e:?}")))?;
        let msg = sample.payload_mut();
        t.write_wire(msg).map_err(|e| SendError::Capacity(e.to_string()))?;
        msg.header = Header { trajectory_id: id, ..header };
        msg.validate().map_err(|e| SendError::Invalid(e.to_string()))?;
        sample.send().map_err(|e| SendError::Transport(format!("send trajectory: {e:?}")))?;
        self.wake_executor();
        Ok(id)
    }

    /// Sends process parameters (to take effect at once; a move's own go with it).
    pub fn send_params(&mut self, mut p: ProcessParams) -> Result<(), SendError> {
        let trial = p.header.trial_id;
        p.header = Header { trial_id: trial, ..self.header() };
        p.validate().map_err(|e| SendError::Invalid(e.to_string()))?;
        self.params.send_copy(p).map_err(|e| SendError::Transport(format!("send params: {e:?}")))?;
        self.wake_executor();
        Ok(())
    }

    /// Wakes the executor's ingest (best effort: without it the message waits for its poll).
    fn wake_executor(&self) {
        if let Some(w) = &self.wake {
            let _ = w.notify();
        }
    }

    /// Waits up to `timeout` for the executor to signal that it published something (returns
    /// at once when it already has), then takes what arrived.
    pub fn wait(&mut self, timeout: std::time::Duration) -> Received {
        // An executor that does not signal (or a failed wait) degrades to a timed poll.
        if self.notified.timed_wait(|_| {}, timeout).is_err() {
            std::thread::sleep(timeout.min(std::time::Duration::from_millis(2)));
        }
        self.poll()
    }

    /// Takes what arrived, validated.
    pub fn poll(&mut self) -> Received {
        let mut r = Received::default();
        while let Ok(Some(s)) = self.state.receive() {
            if s.payload().validate().is_ok() {
                r.state = Some(*s.payload());
            } else {
                r.invalid += 1;
            }
        }
        while let Ok(Some(s)) = self.events.receive() {
            if s.payload().validate().is_ok() {
                r.events.push(*s.payload());
            } else {
                r.invalid += 1;
            }
        }
        while let Ok(Some(s)) = self.feedback.receive() {
            if s.payload().validate().is_ok() {
                r.feedback.push(*s.payload());
            } else {
                r.invalid += 1;
            }
        }
        r
    }
}

impl MoveTarget for Link {
    fn send(&mut self, t: &crate::trajectory::JointTrajectory) -> Result<u64, SendError> {
        self.send_move(t)
    }

    fn wait(&mut self, timeout: std::time::Duration) -> Received {
        Link::wait(self, timeout)
    }

    /// Nothing to do: the link's lease thread beats (module `lease`).
    fn beat(&mut self) {}

    fn owner(&self) -> u64 {
        self.owner
    }

    fn connected(&self) -> bool {
        self.executors() > 0
    }

    fn now(&self) -> std::time::Duration {
        self.opened.elapsed()
    }
}

/// A reason code in words, with the joint named where there is one
/// (see [`ExecutorEvent::describe`]).
pub fn describe(ev: &ExecutorEvent, joints: &[String]) -> String {
    ev.describe(joints)
}
