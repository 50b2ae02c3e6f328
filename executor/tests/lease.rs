//! Motion has an owner (executor `safety` module docs, issue 12 items 1–3): the controller runs
//! trajectories and parameters only from the client whose heartbeats hold the cell's lease,
//! and when the lease ends (silence or release) nothing its holder left pending runs, and what
//! runs stops (or, under `finish`, ends and nothing after it starts). Each test plays one of
//! the hostile clients that moved the robot with nobody in charge before leases.

mod common;

use common::*;
use executor::controller::{Cancel, Event, Inbound};
use executor::driver::sim::SimConfig;
use executor::interpolator::{Motion, Rejection};
use executor::safety::{Fault, LeaseEnd, Notice, SafetyConfig, StalePolicy};
use shared::msg::{ProcessParams, StartPolicy};

const A: u64 = 0xa11ce;
const B: u64 = 0xb0b;

fn beat_of(owner: u64) -> Inbound {
    Inbound::Heartbeat { owner, pid: owner as u32, release: false }
}

/// A rig that does not beat by itself, 0.2 s heartbeat timeout, the given policy.
fn quiet_rig(policy: StalePolicy) -> (Rig, Vec<f64>, Vec<f64>) {
    let c = cell();
    let (s, ys) = stroke(&c, -0.08, 0.08, -0.03, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut rig = Rig::new(
        &q0,
        SimConfig::default(),
        SafetyConfig { stale_policy: policy, heartbeat_timeout_s: 0.2, ..SafetyConfig::default() },
    );
    rig.beating = false;
    // The rig's own client beat once at creation: let that lease lapse first.
    rig.run(0.3, |_| {});
    assert!(rig.log.contains(&Event::Lease(Notice::LeaseEnded { owner: OWNER, why: LeaseEnd::Silent })), "{:?}", rig.log);
    rig.log.clear();
    (rig, s, ys)
}

/// A move of `owner` (a 3 s stroke 3 cm above the part).
fn move_of(rig: &Rig, s: &[f64], ys: &[f64], owner: u64, id: u64, start: StartPolicy) -> Box<executor::interpolator::Prepared> {
    let mut p = prepare(&rig.cell, &message(&rig.cell, s, ys, 3.0, id, start));
    p.owner = owner;
    p
}

fn started(rig: &Rig, id: u64) -> bool {
    rig.log.contains(&Event::Started(id))
}

#[test]
fn a_timed_move_of_a_client_that_went_quiet_is_cancelled_and_never_starts() {
    let (mut rig, s, ys) = quiet_rig(StalePolicy::Stop);
    rig.inbox.push(beat_of(A)).unwrap();
    let t_start = rig.t + 1.0;
    let p = move_of(&rig, &s, &ys, A, 1, StartPolicy::AtTime { time_ns: 0 });
    rig.inbox.push(Inbound::Trajectory(p, t_start)).unwrap();
    // A sends nothing more: its lease ends 0.2 s later, 0.8 s before the start time.
    rig.run(3.0, |_| {});
    assert!(rig.log.contains(&Event::Accepted { id: 1, waiting: 0, depth: 16 }), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Lease(Notice::LeaseEnded { owner: A, why: LeaseEnd::Silent })), "{:?}", rig.log);
    assert!(
        rig.log.iter().any(|e| matches!(e, Event::Cancelled { id: 1, started: false, why: Cancel::Fault(Fault::StalePlanner) })),
        "{:?}",
        rig.log
    );
    assert!(!started(&rig, 1), "the timed move ran with nobody in charge: {:?}", rig.log);
    assert_eq!(rig.ctrl.interpolator().last().motion, Motion::Idle);
    assert!(rig.ctrl.idle());
}

#[test]
fn a_client_that_never_beats_cannot_move_the_robot() {
    let (mut rig, s, ys) = quiet_rig(StalePolicy::Stop);
    let q_before = rig.meas.q;
    // No lease: a move and parameters from a client that has not announced itself.
    rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &ys, A, 2, StartPolicy::Now), 0.0)).unwrap();
    let mut p = ProcessParams { normal_force_n: 20.0, ..ProcessParams::default() };
    p.header.owner = A;
    p.header.trial_id = 9;
    rig.inbox.push(Inbound::Params(p)).unwrap();
    rig.run(1.0, |_| {});
    assert!(rig.log.contains(&Event::Rejected(2, Rejection::NotOwner { held: false })), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::ParamsRefused { trial: 9, held: false }), "{:?}", rig.log);
    assert!(!started(&rig, 2));
    assert_eq!(rig.ctrl.params().0.header.trial_id, 0, "the refused parameters are not in force");
    for j in 0..rig.cell.ensemble.dof() {
        assert!((rig.meas.q[j] - q_before[j]).abs() < 1e-6, "joint {j} moved");
    }
    // Lease id 0 is nobody's: its heartbeats take nothing.
    rig.inbox.push(beat_of(0)).unwrap();
    rig.run(0.05, |_| {});
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Lease(Notice::LeaseGranted { .. }))), "{:?}", rig.log);
}

#[test]
fn another_clients_heartbeats_neither_take_nor_keep_the_lease() {
    let (mut rig, s, ys) = quiet_rig(StalePolicy::Stop);
    // A takes the lease and starts a 3 s move, then dies (no more beats) 0.5 s in.
    rig.inbox.push(beat_of(A)).unwrap();
    rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &ys, A, 3, StartPolicy::Now), 0.0)).unwrap();
    let t_a_dies = rig.t + 0.5;
    let mut b_move_sent = false;
    let mut t_stop = None;
    // B beats all along and tries to move while A holds the lease.
    for k in 0..3000 {
        if rig.t < t_a_dies && k % 50 == 0 {
            rig.inbox.push(beat_of(A)).unwrap();
        }
        if k % 50 == 0 {
            rig.inbox.push(beat_of(B)).unwrap();
        }
        if k == 300 && !b_move_sent {
            rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &ys, B, 4, StartPolicy::Blend { blend_s: 0.3 }), 0.0)).unwrap();
            b_move_sent = true;
        }
        rig.cycle_once(0);
        rig.drain();
        if t_stop.is_none() && rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::StalePlanner))) {
            t_stop = Some(rig.t);
        }
    }
    assert!(started(&rig, 3));
    assert!(rig.log.contains(&Event::Lease(Notice::LeaseGranted { owner: A, pid: A as u32 })), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Rejected(4, Rejection::NotOwner { held: true })), "{:?}", rig.log);
    // A's silence ended its lease and stopped its move, B's beats notwithstanding.
    let t_stop = t_stop.expect("A's move was not stopped");
    assert!(t_stop - t_a_dies <= 0.2 + 0.06, "stopped {:.3} s after A's last beat", t_stop - t_a_dies);
    assert!(!rig.log.contains(&Event::Finished(3)), "{:?}", rig.log);
    assert!(rig.log.iter().any(|e| matches!(e, Event::Cancelled { id: 3, started: true, .. })));
    // Then the free lease went to B, the first client to beat.
    let granted_b = rig.log.iter().position(|e| *e == Event::Lease(Notice::LeaseGranted { owner: B, pid: B as u32 }));
    let ended_a = rig.log.iter().position(|e| *e == Event::Lease(Notice::LeaseEnded { owner: A, why: LeaseEnd::Silent }));
    assert!(matches!((ended_a, granted_b), (Some(a), Some(b)) if a < b), "{:?}", rig.log);
    // And B may move now.
    rig.run(1.0, |_| {}); // come to rest
    let c = rig.cell.clone();
    let q: Vec<f64> = rig.meas.q[..c.ensemble.dof()].to_vec();
    let mut p = prepare(&c, &joint_line(&c, &q, &q, 0.5, 5, StartPolicy::Now));
    p.owner = B;
    rig.inbox.push(beat_of(B)).unwrap();
    rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
    rig.run(0.1, |_| {});
    assert!(started(&rig, 5), "{:?}", rig.log);
}

#[test]
fn a_release_stops_the_holders_motion_and_frees_the_lease_at_once() {
    let (mut rig, s, ys) = quiet_rig(StalePolicy::Stop);
    rig.inbox.push(beat_of(A)).unwrap();
    rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &ys, A, 6, StartPolicy::Now), 0.0)).unwrap();
    rig.run(0.1, |_| {});
    rig.inbox.push(beat_of(A)).unwrap();
    rig.run(0.1, |_| {});
    assert!(started(&rig, 6));
    rig.inbox.push(Inbound::Heartbeat { owner: A, pid: 1, release: true }).unwrap();
    rig.cycle_once(0);
    rig.drain();
    assert!(rig.log.contains(&Event::Lease(Notice::LeaseEnded { owner: A, why: LeaseEnd::Released })), "{:?}", rig.log);
    assert!(rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::StalePlanner))), "{:?}", rig.log);
    // A release by anyone else is nothing.
    rig.inbox.push(beat_of(B)).unwrap();
    rig.inbox.push(Inbound::Heartbeat { owner: A, pid: 1, release: true }).unwrap();
    rig.run(0.05, |_| {});
    assert!(rig.log.contains(&Event::Lease(Notice::LeaseGranted { owner: B, pid: B as u32 })), "{:?}", rig.log);
    assert_eq!(rig.log.iter().filter(|e| matches!(e, Event::Lease(Notice::LeaseEnded { .. }))).count(), 1);
}

#[test]
fn under_finish_the_running_move_ends_and_nothing_queued_or_timed_starts() {
    let (mut rig, s, ys) = quiet_rig(StalePolicy::Finish);
    let n = rig.cell.ensemble.dof();
    rig.inbox.push(beat_of(A)).unwrap();
    rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &ys, A, 7, StartPolicy::Now), 0.0)).unwrap();
    // Queued behind it: the stroke back.
    let back = {
        let mut b = ys.clone();
        let m = b.len() / n;
        for k in 0..m {
            for j in 0..n {
                b[k * n + j] = ys[(m - 1 - k) * n + j];
            }
        }
        b
    };
    rig.inbox.push(Inbound::Trajectory(move_of(&rig, &s, &back, A, 8, StartPolicy::Queued), 0.0)).unwrap();
    rig.run(4.0, |_| {});
    assert!(rig.log.contains(&Event::Accepted { id: 8, waiting: 1, depth: 16 }), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Finished(7)), "finish: the running move ends: {:?}", rig.log);
    assert!(
        rig.log.iter().any(|e| matches!(e, Event::Cancelled { id: 8, started: false, why: Cancel::Fault(Fault::StalePlanner) })),
        "{:?}",
        rig.log
    );
    assert!(!started(&rig, 8));
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(_))), "finish raises no fault: {:?}", rig.log);
}
