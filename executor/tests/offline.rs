//! The offline cell: the daemon's controller and simulator stepped in line, speaking the
//! daemon's wire messages. A trial is deterministic in its patch seed, measures what the
//! physics did (harder is hotter and smoother), and bad input is refused as the daemon
//! refuses it.
//!
//! The planner's move runner drives the cell in the lab (`lab::offline_target`); these tests
//! sequence moves themselves, minimally, to check the cell alone.

mod common;

use common::*;
use executor::config::{ExecutorConfig, Rule};
use executor::offline::{OfflineCell, OfflineError};
use shared::msg::{ExecutorEvent, Feedback, ProcessParams, StartPolicy, Trajectory, event_code, event_kind, flags, params_mode};

fn sanding_cfg() -> ExecutorConfig {
    let mut cfg = ExecutorConfig::default();
    cfg.sim.process = Some(shared::process::ProcessKind::Sanding);
    cfg
}

fn contact(force: f64) -> ProcessParams {
    let mut p = ProcessParams { mode: params_mode::IMPEDANCE, normal_force_n: force, ..ProcessParams::default() };
    p.stiffness = [800.0, 800.0, 400.0, 100.0, 100.0, 100.0];
    for i in 0..3 {
        p.damping[i] = 2.0 * 1.5 * (p.stiffness[i] * 2.0).sqrt();
    }
    p.tool_rpm = 6000.0;
    p.header.trial_id = 3;
    p
}

/// What a sequence did: every event, every feedback, the loop time it took.
#[derive(Debug)]
struct Ran {
    events: Vec<ExecutorEvent>,
    feedback: Vec<Feedback>,
    loop_time_s: f64,
}

impl Ran {
    fn measurement(&self) -> Option<&Feedback> {
        self.feedback.iter().find(|f| f.flags & flags::MEASUREMENT != 0)
    }
    fn contact(&self) -> Vec<&Feedback> {
        self.feedback.iter().filter(|f| f.flags & flags::MEASUREMENT == 0).collect()
    }
    fn refused(&self) -> Option<&ExecutorEvent> {
        self.events.iter().find(|e| e.kind == event_kind::REJECTED)
    }
}

/// Offers `msgs` as the queue takes them (`depth` behind the running one), beats every
/// 100 ms, steps until the last finished (or a move was refused, or 60 s of loop time), then
/// sets free parameters so that a trial still in force ends and is measured.
fn drive(cell: &mut OfflineCell, msgs: &[Box<Trajectory>], depth: usize) -> Ran {
    let t0 = cell.time_s();
    let (mut offered, mut started, mut done) = (0usize, 0usize, false);
    let mut ran = Ran { events: Vec::new(), feedback: Vec::new(), loop_time_s: 0.0 };
    let last = msgs.last().unwrap().header.trajectory_id;
    let mut cycles = 0u64;
    while !done && cell.time_s() - t0 < 60.0 {
        while offered < msgs.len() && offered < started.max(1) + depth {
            let _ = cell.offer(&msgs[offered]);
            offered += 1;
        }
        if cycles.is_multiple_of(100) {
            cell.heartbeat();
        }
        cycles += 1;
        cell.step();
        let w = cell.take_wire();
        for e in &w.events {
            started += usize::from(e.kind == event_kind::STARTED);
            done |= (e.kind == event_kind::FINISHED && e.header.trajectory_id == last) || e.kind == event_kind::REJECTED;
        }
        ran.events.extend(w.events);
        ran.feedback.extend(w.feedback);
    }
    ran.loop_time_s = cell.time_s() - t0;
    assert!(cell.params(ProcessParams::free()));
    for _ in 0..3 {
        cell.step();
        let w = cell.take_wire();
        ran.events.extend(w.events);
        ran.feedback.extend(w.feedback);
    }
    ran
}

/// One 60 mm stroke over the patch at `force` on patch `seed`, from the stroke's start.
fn trial(force: f64, seed: u64) -> Result<Ran, OfflineError> {
    let c = cell();
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut msg = message(&c, &s, &ys, 4.0, 11, StartPolicy::Now);
    msg.attach_params(Some(&contact(force)));
    let mut cell = OfflineCell::at(&c, &sanding_cfg(), &q0)?;
    cell.fresh_patch(seed)?;
    Ok(drive(&mut cell, &[msg], 16))
}

#[test]
fn a_trial_repeats_exactly_on_the_same_patch_and_follows_the_physics() {
    let a = trial(10.0, 5).unwrap();
    let b = trial(10.0, 5).unwrap();
    let m = *a.measurement().expect("the trial was measured");
    assert_eq!(m.header.trial_id, 3);
    m.validate().unwrap();
    let mb = b.measurement().unwrap();
    assert_eq!(m.ra_after_m.to_bits(), mb.ra_after_m.to_bits(), "same patch, same moves: same Ra");
    assert_eq!(m.peak_temperature_c.to_bits(), mb.peak_temperature_c.to_bits());
    // The contact move's feedback, as telemetry publishes it: 4 s stroke in loop time, with
    // the set force on average.
    let fb = a.contact();
    assert_eq!(fb.len(), 1, "{fb:?}");
    assert_eq!((fb[0].header.trajectory_id, fb[0].header.trial_id), (11, 3));
    assert!((fb[0].duration_s - 4.0).abs() < 0.01, "{}", fb[0].duration_s);
    assert!((fb[0].force_mean_n - 10.0).abs() < 1.5, "mean contact force {} N", fb[0].force_mean_n);
    // 10 N at 15 mm/s burns (as across the daemons, tests/daemons.rs); 1 N does not, and
    // leaves the patch rougher and cooler.
    assert!(m.flags & flags::BURN != 0 && m.peak_temperature_c > 110.0, "{m:?}");
    assert!(m.ra_after_m < 0.95 * m.ra_before_m);
    let soft = *trial(1.0, 5).unwrap().measurement().unwrap();
    assert!(soft.flags & flags::BURN == 0, "{soft:?}");
    assert!(soft.peak_temperature_c < m.peak_temperature_c && soft.ra_after_m > m.ra_after_m, "{soft:?} vs {m:?}");
    // Another patch: another surface.
    let other = *trial(10.0, 6).unwrap().measurement().unwrap();
    assert_ne!(other.ra_after_m.to_bits(), m.ra_after_m.to_bits());
}

#[test]
fn bad_setups_and_moves_are_refused_as_the_daemon_refuses_them() {
    let c = cell();
    // No process to simulate.
    let e = OfflineCell::new(&c, &ExecutorConfig::default()).unwrap_err();
    assert!(e.to_string().contains("sim.process = 'none'"), "{e}");
    let OfflineError::Config(ce) = &e else { panic!("{e:?}") };
    assert_eq!(ce.value_error().map(|v| (v.field, v.rule)), Some(("sim.process", Rule::ProcessNeeded)));
    // Settings out of range: the same error as the daemon's.
    let mut fast = sanding_cfg();
    fast.sim.speedup = 500.0;
    let e = OfflineCell::new(&c, &fast).unwrap_err();
    assert!(matches!(&e, OfflineError::Config(ce) if ce.value_error().is_some_and(|v| v.field == "sim.speedup")), "{e:?}");
    // A start configuration of the wrong size.
    let e = OfflineCell::at(&c, &sanding_cfg(), &[0.0; 3]).unwrap_err();
    assert!(matches!(&e, OfflineError::Driver(_)) && e.to_string().contains("joint positions"), "{e}");
    // A stroke that does not start where the robot is: the loop's rejection, named.
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let mut msg = message(&c, &s, &ys, 4.0, 12, StartPolicy::Now);
    msg.attach_params(Some(&contact(1.0)));
    let mut cell = OfflineCell::new(&c, &sanding_cfg()).unwrap();
    let ran = drive(&mut cell, std::slice::from_ref(&msg), 16);
    let r = ran.refused().expect("refused");
    assert_eq!((r.header.trajectory_id, r.code), (12, event_code::START_MISMATCH), "{r:?}");
    assert!(r.describe(c.ensemble.joint_names()).contains("away from the robot"), "{}", r.describe(c.ensemble.joint_names()));
    // Parameters that would be refused as a message are refused on a move, at once, as
    // ingest refuses an invalid message.
    let mut bad = contact(1.0);
    bad.stiffness[2] = 0.0;
    msg.attach_params(Some(&bad));
    let ev = cell.offer(&msg).expect("refused on receipt");
    assert_eq!((ev.kind, ev.code, ev.header.trajectory_id), (event_kind::REJECTED, event_code::INVALID, 12));
    // A time on the host's clock means nothing offline.
    let mut timed = msg.clone();
    timed.attach_params(None);
    timed.start_policy = 1;
    timed.start_time_ns = 1;
    assert_eq!(cell.offer(&timed).map(|e| e.code), Some(event_code::INVALID));
    // No move carries trial parameters: nothing to measure.
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let plain = message(&c, &s, &ys, 1.0, 13, StartPolicy::Now);
    let mut cell = OfflineCell::at(&c, &sanding_cfg(), &q0).unwrap();
    cell.fresh_patch(1).unwrap();
    let ran = drive(&mut cell, &[plain], 16);
    assert!(ran.refused().is_none() && ran.measurement().is_none(), "{ran:?}");
}

#[test]
fn a_trial_lasts_through_lifts_and_ends_with_another_trials_parameters() {
    use executor::driver::RobotDriver;
    use executor::driver::sim::{SimConfig, SimDriver, SimProcess};
    use executor::patches::{Patch, PatchLink};
    use shared::process::ProcessKind;
    let c = cell();
    let link = PatchLink::new();
    for k in 0..2 {
        link.fresh.push((k, Patch::new(ProcessKind::Sanding, k).unwrap())).unwrap();
    }
    let mut sim = SimDriver::new(c.ensemble.clone(), c.tool, c.part, &c.home, SimConfig::default())
        .unwrap()
        .with_process(SimProcess::new(link.clone(), [-0.012, 0.0]));
    let mut lifted = ProcessParams::free();
    lifted.header.trial_id = 3;
    // Contact, lift, contact again: one trial, one patch.
    for p in [contact(1.0), lifted, contact(1.0), lifted, contact(1.0)] {
        sim.process_params(0.0, &p);
        assert_eq!(sim.process().unwrap().trial(), Some(3));
    }
    assert_eq!((link.fresh.len(), link.used.len()), (1, 0), "the lifts kept the patch");
    // Trial 0's parameters end it; the patch goes to be measured.
    sim.process_params(0.0, &ProcessParams::free());
    assert_eq!(sim.process().unwrap().trial(), None);
    assert_eq!(link.used.pop().map(|d| d.trial_id), Some(3));
    // Another trial's contact parameters end a running one and start their own.
    sim.process_params(0.0, &contact(1.0));
    link.fresh.push((2, Patch::new(ProcessKind::Sanding, 2).unwrap())).unwrap();
    let mut next = contact(1.0);
    next.header.trial_id = 4;
    sim.process_params(0.0, &next);
    assert_eq!(sim.process().unwrap().trial(), Some(4));
    assert_eq!(link.used.pop().map(|d| d.trial_id), Some(3));
}

#[test]
fn a_trial_longer_than_the_queue_runs_the_same_whatever_the_depth() {
    // Five strokes, forward and back, each carrying the contact parameters: offered up front
    // into a queue of 16, or one at a time into a queue of 1 (the rest as moves start). The
    // executor's clock decides when each starts, so both are the same trial to the bit.
    let c = cell();
    let n = c.ensemble.dof();
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let back: Vec<f64> = ys.chunks(n).rev().flatten().copied().collect();
    let q0 = ys[..n].to_vec();
    let msgs: Vec<_> = (0..5)
        .map(|k| {
            let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
            let mut m = message(&c, &s, if k % 2 == 0 { &ys } else { &back }, 1.0, 20 + k as u64, start);
            m.attach_params(Some(&contact(4.0)));
            m
        })
        .collect();
    let run = |depth: usize| {
        let mut cfg = sanding_cfg();
        cfg.start.queue_depth = depth;
        let mut cell = OfflineCell::at(&c, &cfg, &q0).unwrap();
        cell.fresh_patch(9).unwrap();
        drive(&mut cell, &msgs, depth)
    };
    let (deep, shallow) = (run(16), run(1));
    let (md, ms) = (deep.measurement().unwrap(), shallow.measurement().unwrap());
    assert_eq!(md.ra_after_m.to_bits(), ms.ra_after_m.to_bits());
    assert_eq!(md.peak_temperature_c.to_bits(), ms.peak_temperature_c.to_bits());
    let force = |r: &Ran| r.contact().iter().map(|f| f.force_mean_n.to_bits()).collect::<Vec<_>>();
    assert_eq!(force(&deep), force(&shallow));
    assert_eq!(deep.loop_time_s, shallow.loop_time_s);
    // Five seconds of contact moves, back to back (the first starts at once).
    let contact_s: f64 = deep.contact().iter().map(|f| f.duration_s).sum();
    assert!((contact_s - 5.0).abs() < 0.02, "{contact_s}");
    assert!((deep.loop_time_s - 5.0).abs() < 0.02, "{}", deep.loop_time_s);
    // A queue deeper than the executor can hold is a configuration error, named.
    let mut cfg = sanding_cfg();
    cfg.start.queue_depth = 65;
    let e = OfflineCell::at(&c, &cfg, &q0).unwrap_err();
    assert!(e.to_string().contains("start.queue_depth = 65"), "{e}");
}
