//! The offline cell as a [`MoveTarget`]: the planner's move runner drives the executor's
//! controller and simulator stepped in this process exactly as it drives the daemon over
//! iceoryx2 — same sequence, same checks, same wire messages — on the cell's loop clock.
//!
//! Waiting steps the loop: [`MoveTarget::wait`] runs cycles until an event or feedback
//! arrives or the timeout passes (in loop time), so a trial takes as long as its cycles take
//! to compute, not as long as it lasts.

use std::time::Duration;

use executor::offline::OfflineCell;
use planner::link::{MoveTarget, Received, SendError};
use planner::trajectory::JointTrajectory;
use shared::msg::{Header, Trajectory};

/// The offline cell behind the move runner.
pub struct OfflineTarget {
    /// The cell.
    pub cell: OfflineCell,
    msg: Box<Trajectory>,
    next_id: u64,
    seq: u64,
}

impl core::fmt::Debug for OfflineTarget {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("OfflineTarget").field("cell", &self.cell).field("next_id", &self.next_id).finish()
    }
}

impl OfflineTarget {
    /// Drives `cell`.
    pub fn new(cell: OfflineCell) -> OfflineTarget {
        OfflineTarget { cell, msg: Trajectory::boxed(), next_id: 1, seq: 0 }
    }
}

impl MoveTarget for OfflineTarget {
    fn send(&mut self, t: &JointTrajectory) -> Result<u64, SendError> {
        let id = self.next_id;
        self.next_id += 1;
        self.seq += 1;
        t.write_wire(&mut self.msg).map_err(|e| SendError::Capacity(e.to_string()))?;
        self.msg.header = Header { trajectory_id: id, ..Header::new(self.seq, 0) };
        self.msg.validate().map_err(|e| SendError::Invalid(e.to_string()))?;
        // A refusal is an event on the wire, as ingest publishes it.
        let _ = self.cell.offer(&self.msg);
        Ok(id)
    }

    fn wait(&mut self, timeout: Duration) -> Received {
        let until = self.cell.time_s() + timeout.as_secs_f64();
        let mut state = None;
        loop {
            self.cell.step();
            let w = self.cell.take_wire();
            state = w.state.or(state);
            if !w.is_quiet() || self.cell.time_s() >= until {
                return Received { state, events: w.events, feedback: w.feedback, invalid: 0 };
            }
        }
    }

    fn beat(&mut self) {
        self.cell.heartbeat();
    }

    fn owner(&self) -> u64 {
        executor::offline::OFFLINE_OWNER
    }

    fn connected(&self) -> bool {
        true
    }

    fn now(&self) -> Duration {
        Duration::from_secs_f64(self.cell.time_s())
    }
}
