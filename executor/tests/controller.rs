//! The control cycle in closed loop with the simulator: tracking in free motion, force
//! control in contact through admittance (position driver) and torque, the supervisor's
//! stops, a queue of moves that carry their process parameters (applied in the cycle each
//! starts, refused when full, cancelled by a stop), and zero allocations per cycle.

mod common;

use common::*;
use executor::controller::{Cancel, Event, Inbound};
use executor::driver::sim::{SimConfig, SimMode};
use executor::interpolator::{Motion, Rejection};
use executor::safety::{Fault, SafetyConfig, StalePolicy};
use shared::msg::{ProcessParams, StartPolicy, Trajectory};

// The workspace's counting allocator (test-support): this thread's allocations.
#[global_allocator]
static GLOBAL: test_support::CountingAlloc = test_support::CountingAlloc;

fn allocs() -> usize {
    test_support::allocation_count()
}

fn params(force: f64, kz: f64) -> ProcessParams {
    let mut p = ProcessParams { normal_force_n: force, ..ProcessParams::default() };
    p.stiffness[2] = kz;
    p.damping[2] = 2.0 * (kz * 2.0f64).sqrt() * 1.5; // well damped for the 2 kg virtual mass
    p.header.trial_id = 7;
    p
}

fn force_while(rig: &mut Rig, seconds: f64) -> (f64, f64, usize) {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0);
    rig.run(seconds, |r| {
        let c = r.sim.contact();
        if c.touching {
            sum += c.normal_force_n;
            max = max.max(c.normal_force_n);
            n += 1;
        }
    });
    (if n > 0 { sum / n as f64 } else { 0.0 }, max, n)
}

#[test]
fn free_motion_tracks_and_reaches_the_goal() {
    let c = cell();
    // A stroke 3 cm above the surface: no contact, pure tracking.
    let (s, ys) = stroke(&c, -0.08, 0.08, -0.03, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    for mode in [SimMode::Position, SimMode::Torque] {
        let mut rig = Rig::new(&q0, SimConfig { mode, ..SimConfig::default() }, SafetyConfig::default());
        let msg = message(&c, &s, &ys, 2.0, 11, StartPolicy::Now);
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
        let mut worst = 0.0f64;
        rig.run(3.0, |r| {
            let smp = r.ctrl.last_sample().unwrap();
            if smp.setpoint.motion == Motion::Following {
                for j in 0..13 {
                    worst = worst.max((smp.setpoint.q[j] - smp.measured.q[j]).abs());
                }
            }
        });
        assert!(rig.log.contains(&Event::Accepted { id: 11, waiting: 0, depth: 16 }), "{mode:?}: {:?}", rig.log);
        assert!(rig.log.contains(&Event::Finished(11)), "{mode:?}: {:?}", rig.log);
        assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(_))), "{mode:?}: {:?}", rig.log);
        assert!(worst < 0.01, "{mode:?}: tracking error {worst}");
        assert!(rig.sim.contact().normal_force_n == 0.0);
    }
}

#[test]
fn admittance_and_torque_laws_hold_the_normal_force_in_contact() {
    let c = cell();
    // The plan runs on the nominal surface; the impedance presses.
    let (s, ys) = stroke(&c, -0.08, 0.08, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    for mode in [SimMode::Position, SimMode::Torque] {
        let mut rig = Rig::new(&q0, SimConfig { mode, ..SimConfig::default() }, SafetyConfig::default());
        rig.inbox.push(Inbound::Params(owned(params(15.0, 300.0)))).unwrap();
        rig.run(0.8, |_| {}); // press and settle
        let msg = message(&c, &s, &ys, 4.0, 21, StartPolicy::Now);
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
        let (mean, max, n) = force_while(&mut rig, 4.2);
        assert!(rig.log.contains(&Event::ParamsApplied { trial: 7, trajectory: 0 }));
        assert!(rig.log.contains(&Event::Finished(21)), "{mode:?}: {:?}", rig.log);
        assert!(n > 3500, "{mode:?}: in contact only {n} cycles");
        assert!((mean - 15.0).abs() < 0.15 * 15.0, "{mode:?}: mean normal force {mean} N for a 15 N set point");
        assert!(max < 30.0, "{mode:?}: peak {max} N");
    }
}

#[test]
fn stiffer_impedance_rejects_a_registration_error_less() {
    // The learner's reason to tune k_z: with the part 1.5 mm off, a stiff impedance turns the
    // error into force; a soft one absorbs it.
    let c = cell();
    let (s, ys) = stroke(&c, -0.05, 0.05, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut errors = vec![];
    for kz in [200.0, 3000.0] {
        let contact = executor::driver::sim::ContactConfig { registration_xyz_m: [0.0, 0.0, 0.0015], ..Default::default() };
        let mut rig = Rig::new(&q0, SimConfig { contact: Some(contact), ..SimConfig::default() }, SafetyConfig::default());
        rig.inbox.push(Inbound::Params(owned(params(10.0, kz)))).unwrap();
        rig.run(0.5, |_| {});
        let msg = message(&c, &s, &ys, 2.0, 1, StartPolicy::Now);
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
        let (mean, _, _) = force_while(&mut rig, 2.0);
        errors.push((mean - 10.0).abs());
    }
    assert!(errors[1] > 3.0 * errors[0], "force errors soft/stiff: {errors:?}");
}

#[test]
fn the_supervisor_stops_on_force_overruns_and_a_silent_planner() {
    let c = cell();
    let (s, ys) = stroke(&c, -0.08, 0.08, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    // Force limit: 15 N set point, 12 N limit.
    let mut rig = Rig::new(&q0, SimConfig::default(), SafetyConfig { force_limit_n: 12.0, ..SafetyConfig::default() });
    rig.inbox.push(Inbound::Params(owned(params(15.0, 300.0)))).unwrap();
    rig.run(1.0, |_| {});
    assert!(rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::ForceLimit { .. }))), "{:?}", rig.log);
    assert!(rig.ctrl.fault().is_some());

    // Overruns: 60 missed cycles within the window (budget 50 here).
    let mut rig =
        Rig::new(&q0, SimConfig::default(), SafetyConfig { overrun_max: 50, overrun_window: 1000, ..SafetyConfig::default() });
    let msg = message(&c, &s, &ys, 3.0, 2, StartPolicy::Now);
    rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
    rig.run(0.5, |_| {});
    for _ in 0..6 {
        rig.cycle_once(10);
    }
    rig.drain();
    rig.run(1.5, |_| {});
    assert!(rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::Overruns { .. }))), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Stopped), "{:?}", rig.log);
    assert!(!rig.log.contains(&Event::Finished(2)));
    let sp = rig.ctrl.interpolator().last();
    assert_eq!(sp.motion, Motion::Idle);

    // Stale planner with the Stop policy: heartbeats, then silence mid-motion.
    let mut rig = Rig::new(
        &q0,
        SimConfig::default(),
        SafetyConfig { stale_policy: StalePolicy::Stop, heartbeat_timeout_s: 0.2, ..SafetyConfig::default() },
    );
    let msg = message(&c, &s, &ys, 3.0, 3, StartPolicy::Now);
    rig.beating = false;
    rig.inbox.push(beat()).unwrap();
    rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
    rig.run(1.5, |_| {});
    assert!(rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::StalePlanner))), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Stopped));
}

#[test]
fn a_cycle_allocates_nothing() {
    let c = cell();
    let (s, ys) = stroke(&c, -0.08, 0.08, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut rig = Rig::new(&q0, SimConfig::default(), SafetyConfig::default());
    // Everything the loop will receive is built before counting.
    // Two blends the check accepts, and one back to the start in 5 ms it refuses.
    let start = |i| match i {
        0 => StartPolicy::Now,
        3 => StartPolicy::Blend { blend_s: 0.005 },
        _ => StartPolicy::Blend { blend_s: 0.2 },
    };
    let msgs: Vec<_> = (0..4).map(|i| message(&c, &s, &ys, 1.0, 100 + i, start(i))).collect();
    let mut prepared: Vec<_> = msgs.iter().map(|m| prepare(&c, m)).collect();
    let p = params(10.0, 500.0);
    let (mut accepted, mut rejected) = (0, 0);
    let before = allocs();
    rig.inbox.push(Inbound::Params(owned(p))).unwrap();
    rig.inbox.push(beat()).unwrap();
    for k in 0..3000 {
        if k == 100 || k == 600 || k == 900 || k == 1200 {
            rig.inbox.push(Inbound::Trajectory(prepared.remove(0), 0.0)).unwrap();
        }
        if k == 2500 {
            rig.inbox.push(Inbound::Stop).unwrap();
        }
        rig.cycle_once(if k == 1500 { 3 } else { 0 });
        while let Some(e) = rig.events.pop() {
            match e {
                Event::Accepted { .. } => accepted += 1,
                Event::Rejected(..) => rejected += 1,
                _ => {}
            }
        }
        while rig.returns.pop().is_some() {}
    }
    let n = allocs() - before;
    assert_eq!(n, 0, "{n} allocations in 3000 cycles");
    // The blend check ran on the loop, accepting and refusing.
    assert_eq!((accepted, rejected), (3, 1), "accepted, rejected");
    // And the counter does count.
    let before = allocs();
    drop(std::hint::black_box(vec![0u8; 8]));
    assert_eq!(allocs() - before, 1);
}

#[test]
fn a_process_trial_allocates_nothing_and_sands_its_patch() {
    use executor::driver::RobotDriver;
    use executor::driver::sim::SimProcess;
    use executor::patches::{self, Patch, PatchLink};
    use shared::process::ProcessKind;
    let c = cell();
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut rig = Rig::new(&q0, SimConfig::default(), SafetyConfig::default());
    // A sanding patch on the stroke (x from −12 mm to +12 mm of the part frame), two ready.
    let link = PatchLink::new();
    for k in 0..2 {
        link.fresh.push((k, Patch::new(ProcessKind::Sanding, k).unwrap())).unwrap();
    }
    rig.sim = executor::driver::sim::SimDriver::new(c.ensemble.clone(), c.tool, c.part, &q0, SimConfig::default())
        .unwrap()
        .with_process(SimProcess::new(link.clone(), [-0.012, 0.0]));
    rig.meas = rig.sim.activate().unwrap();
    let msg = message(&c, &s, &ys, 4.0, 200, StartPolicy::Now);
    let prepared = prepare(&c, &msg);
    let mut p = params(2.0, 400.0);
    p.mode = shared::msg::params_mode::IMPEDANCE;
    p.tool_rpm = 6000.0;
    let free = ProcessParams { mode: shared::msg::params_mode::FREE, ..ProcessParams::default() };
    let mut prepared = Some(prepared);
    let before = allocs();
    rig.inbox.push(Inbound::Params(owned(p))).unwrap();
    rig.inbox.push(beat()).unwrap();
    for k in 0..4500 {
        if k == 50 {
            rig.inbox.push(Inbound::Trajectory(prepared.take().unwrap(), 0.0)).unwrap();
        }
        if k == 4400 {
            rig.inbox.push(Inbound::Params(owned(free))).unwrap();
        }
        if k % 500 == 0 {
            rig.inbox.push(beat()).unwrap();
        }
        rig.cycle_once(0);
        while rig.events.pop().is_some() {}
        while rig.returns.pop().is_some() {}
    }
    let n = allocs() - before;
    assert_eq!(n, 0, "{n} allocations in a trial of 4500 cycles");
    // The trial took one fresh patch, and handed it back when the parameters went free.
    assert_eq!(link.fresh.len(), 1);
    let done = link.used.pop().expect("the finished trial");
    assert_eq!(done.trial_id, 7);
    let fb = patches::measure(&done);
    assert!(fb.flags & shared::msg::flags::MEASUREMENT != 0);
    // Sanded: rougher than nothing, smoother than the raw 90 µm; the spindle heated it.
    assert!(fb.ra_after_m < 0.95 * fb.ra_before_m && fb.ra_after_m > 0.0, "Ra {} → {}", fb.ra_before_m, fb.ra_after_m);
    assert!(fb.peak_temperature_c > 30.0, "{}", fb.peak_temperature_c);
    fb.validate().unwrap();
}

#[test]
fn after_activation_the_robot_holds_where_it_is_not_at_the_cell_home() {
    use executor::driver::RobotDriver;
    let c = cell();
    let n = c.ensemble.dof();
    let mut rig = Rig::new(&c.home, SimConfig { contact: None, ..SimConfig::default() }, SafetyConfig::default());
    // The real robot was left elsewhere: 0.2 rad off home on every joint that can take it.
    let q_robot: Vec<f64> = c.home.iter().zip(c.ensemble.limits()).map(|(&q, l)| (q + 0.2).min(l.upper - 0.01)).collect();
    rig.sim = executor::driver::sim::SimDriver::new(
        c.ensemble.clone(),
        c.tool,
        c.part,
        &q_robot,
        SimConfig { contact: None, ..SimConfig::default() },
    )
    .unwrap();
    rig.meas = rig.sim.activate().unwrap();
    assert!(rig.ctrl.hold_at(&rig.meas.q[..n]));
    let mut worst = 0.0f64;
    rig.run(0.5, |r| {
        for j in 0..n {
            worst = worst.max((r.meas.q[j] - q_robot[j]).abs());
        }
    });
    assert!(worst < 1e-3, "the robot moved {worst} rad from where it was found");
}

/// `msg` carrying `p` (or nothing), validated as ingest validates it.
fn carrying(mut msg: Box<Trajectory>, p: Option<&ProcessParams>) -> Box<Trajectory> {
    msg.attach_params(p);
    msg.validate().unwrap();
    msg
}

/// The same joint samples in reverse order (a stroke run backwards, starting where it ended).
fn reversed(ys: &[f64], n: usize) -> Vec<f64> {
    ys.chunks(n).rev().flatten().copied().collect()
}

/// Free-motion parameters of trial `trial` with a feed that tells them apart.
fn free_of(trial: u64) -> ProcessParams {
    let mut p = ProcessParams::free();
    p.header.trial_id = trial;
    p.tool_speed_mps = 1e-4 * trial as f64;
    p
}

/// What one cycle did.
#[derive(Debug, Clone)]
struct Rec {
    events: Vec<Event>,
    trial: u64,
    force_setpoint_n: f64,
    motion: Motion,
    following: u64,
    q_cmd: [f64; shared::math::MAX_DOF],
    patch_trial: Option<u64>,
}

/// Runs `cycles` cycles, calling `before(rig, k)` ahead of cycle k, recording each.
fn record(rig: &mut Rig, cycles: usize, mut before: impl FnMut(&mut Rig, usize)) -> Vec<Rec> {
    let mut out = Vec::with_capacity(cycles);
    for k in 0..cycles {
        before(rig, k);
        rig.cycle_once(0);
        let mut events = vec![];
        while let Some(e) = rig.events.pop() {
            events.push(e);
        }
        rig.log.extend_from_slice(&events);
        let smp = *rig.ctrl.last_sample().unwrap();
        out.push(Rec {
            events,
            trial: smp.trial_id,
            force_setpoint_n: smp.force_setpoint_n,
            motion: smp.setpoint.motion,
            following: smp.setpoint.trajectory_id,
            q_cmd: smp.q_cmd,
            patch_trial: rig.sim.process().and_then(|p| p.trial()),
        });
    }
    out
}

fn cycle_of(recs: &[Rec], e: &Event) -> Option<usize> {
    recs.iter().position(|r| r.events.contains(e))
}

/// A rig whose simulator sands patches (two fresh ones ready), at `q0`.
fn sanding_rig(q0: &[f64]) -> (Rig, executor::patches::PatchLink) {
    use executor::driver::RobotDriver;
    use executor::driver::sim::SimProcess;
    use executor::patches::{Patch, PatchLink};
    use shared::process::ProcessKind;
    let c = cell();
    let mut rig = Rig::new(q0, SimConfig::default(), SafetyConfig::default());
    let link = PatchLink::new();
    for k in 0..2 {
        link.fresh.push((k, Patch::new(ProcessKind::Sanding, k).unwrap())).unwrap();
    }
    rig.sim = executor::driver::sim::SimDriver::new(c.ensemble.clone(), c.tool, c.part, q0, SimConfig::default())
        .unwrap()
        .with_process(SimProcess::new(link.clone(), [-0.012, 0.0]));
    rig.meas = rig.sim.activate().unwrap();
    (rig, link)
}

#[test]
fn a_moves_parameters_apply_in_the_cycle_it_starts_as_a_message_then_would() {
    let c = cell();
    let n = c.ensemble.dof();
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let q0 = ys[..n].to_vec();
    let back = reversed(&ys, n);
    let mut contact = params(2.0, 400.0);
    contact.tool_rpm = 6000.0;
    // A stroke without parameters, then the stroke back carrying contact parameters.
    let first = || prepare(&c, &message(&c, &s, &ys, 1.0, 31, StartPolicy::Now));
    let second = |p: Option<&ProcessParams>| prepare(&c, &carrying(message(&c, &s, &back, 1.0, 32, StartPolicy::Queued), p));

    let (mut rig, link) = sanding_rig(&q0);
    let (mut a, mut b) = (Some(first()), Some(second(Some(&contact))));
    let with = record(&mut rig, 2300, |r, k| {
        if k == 0 {
            r.inbox.push(Inbound::Trajectory(a.take().unwrap(), 0.0)).unwrap();
            r.inbox.push(Inbound::Trajectory(b.take().unwrap(), 0.0)).unwrap();
        }
    });
    let ka = cycle_of(&with, &Event::Started(31)).unwrap();
    let kb = cycle_of(&with, &Event::Started(32)).expect("the second move started");
    // Back to back on the loop's clock: 1 s after the first started (±1 cycle of rounding).
    assert!((kb as i64 - ka as i64 - 1000).abs() <= 1, "started {} cycles after the first", kb - ka);
    // In that very cycle, in this order: the end, the start, the parameters of the move.
    let evs = &with[kb].events;
    let at = |e: Event| evs.iter().position(|x| *x == e).unwrap_or_else(|| panic!("{e:?} not in {evs:?}"));
    assert!(at(Event::Finished(31)) < at(Event::Started(32)));
    assert!(at(Event::Started(32)) < at(Event::ParamsApplied { trial: 7, trajectory: 32 }));
    // In force (law, telemetry sample, the driver's hook: a fresh patch for trial 7) from
    // that cycle, not before.
    assert_eq!((with[kb - 1].trial, with[kb].trial), (0, 7));
    assert_eq!((with[kb - 1].force_setpoint_n, with[kb].force_setpoint_n), (0.0, 2.0));
    assert_eq!((with[kb - 1].patch_trial, with[kb].patch_trial), (None, Some(7)));
    assert_eq!(link.fresh.len(), 1);
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(_) | Event::Rejected(..))), "{:?}", rig.log);

    // The same moves without attached parameters and a parameters message taken in cycle
    // `at`: identical to the bit when `at` is the start cycle; a cycle later differs (the
    // comparison sees a one-cycle delay).
    let replay = |at: usize| {
        let (mut rig, _link) = sanding_rig(&q0);
        let (mut a, mut b) = (Some(first()), Some(second(None)));
        record(&mut rig, 2300, |r, k| {
            if k == 0 {
                r.inbox.push(Inbound::Trajectory(a.take().unwrap(), 0.0)).unwrap();
                r.inbox.push(Inbound::Trajectory(b.take().unwrap(), 0.0)).unwrap();
            }
            if k == at {
                r.inbox.push(Inbound::Params(owned(contact))).unwrap();
            }
        })
    };
    let message_then = replay(kb);
    assert!(message_then[kb].events.contains(&Event::ParamsApplied { trial: 7, trajectory: 0 }));
    for (k, (x, y)) in with.iter().zip(&message_then).enumerate() {
        assert!(
            x.q_cmd.iter().zip(&y.q_cmd).all(|(u, v)| u.to_bits() == v.to_bits())
                && x.trial == y.trial
                && x.patch_trial == y.patch_trial,
            "cycle {k}: attached parameters and a message in the start cycle differ"
        );
    }
    let late = replay(kb + 1);
    let differs = with.iter().zip(&late).any(|(x, y)| x.q_cmd.iter().zip(&y.q_cmd).any(|(u, v)| u.to_bits() != v.to_bits()));
    assert!(differs, "a parameters message one cycle late gave the same commands");
}

/// Free-space configurations 3 cm above the panel, a few mrad apart.
fn two_points(c: &shared::config::Cell) -> (Vec<f64>, Vec<f64>) {
    let n = c.ensemble.dof();
    let (_, ys) = stroke(c, -0.02, 0.02, -0.03, &c.home);
    let qa = ys[..n].to_vec();
    let qb: Vec<f64> = qa.iter().enumerate().map(|(j, q)| q + if j.is_multiple_of(2) { 0.004 } else { -0.004 }).collect();
    (qa, qb)
}

/// Move k of a back-and-forth sequence from `qa` (even: qa → qb, odd: qb → qa), `dur` s long,
/// id `id0 + k`, carrying free parameters of trial `trial0 + k`.
#[allow(clippy::too_many_arguments)]
fn shuttle(
    c: &shared::config::Cell,
    qa: &[f64],
    qb: &[f64],
    k: usize,
    dur: f64,
    id0: u64,
    trial0: u64,
    start: StartPolicy,
) -> Box<Trajectory> {
    let (from, to) = if k.is_multiple_of(2) { (qa, qb) } else { (qb, qa) };
    carrying(joint_line(c, from, to, dur, id0 + k as u64, start), Some(&free_of(trial0 + k as u64)))
}

#[test]
fn sixteen_queued_short_moves_run_back_to_back_switching_parameters_at_each_start() {
    let c = cell();
    let (qa, qb) = two_points(&c);
    let free = SimConfig { contact: None, ..SimConfig::default() };
    let mut rig = Rig::new(&qa, free, SafetyConfig::default());
    // The running move and a full queue of 16 behind it, 50 ms each, all offered at once.
    let moves = 17;
    let mut pending: Vec<_> = (0..moves)
        .map(|k| {
            let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
            prepare(&c, &shuttle(&c, &qa, &qb, k, 0.05, 200, 500, start))
        })
        .collect();
    let recs = record(&mut rig, moves * 50 + 600, |r, k| {
        if k == 0 {
            for p in pending.drain(..) {
                r.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
            }
        }
    });
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(_) | Event::Rejected(..))), "{:?}", rig.log);
    let start: Vec<usize> = (0..moves).map(|k| cycle_of(&recs, &Event::Started(200 + k as u64)).unwrap()).collect();
    for k in 0..moves {
        let id = 200 + k as u64;
        // Accepted with k waiting ahead of it in a queue of 16.
        assert!(rig.log.contains(&Event::Accepted { id, waiting: k, depth: 16 }), "move {k}: {:?}", &rig.log[..40]);
        let r = &recs[start[k]];
        // The start cycle: on the loop's clock, 50 ms per move from the first (±1 cycle of
        // rounding, never accumulating); the previous one ends in the same cycle.
        assert!((start[k] as i64 - start[0] as i64 - 50 * k as i64).abs() <= 1, "move {k} started at {}", start[k]);
        assert_eq!(r.following, id);
        assert!(r.events.contains(&Event::ParamsApplied { trial: 500 + k as u64, trajectory: id }), "{:?}", r.events);
        assert_eq!(r.trial, 500 + k as u64, "move {k}: its parameters in its first cycle");
        if k > 0 {
            assert!(r.events.contains(&Event::Finished(id - 1)), "move {k}: {:?}", r.events);
            assert_eq!(recs[start[k] - 1].trial, 499 + k as u64, "move {k}: the previous parameters until it starts");
        }
    }
    let end = cycle_of(&recs, &Event::Finished(200 + moves as u64 - 1)).unwrap();
    // No gap: following from the first start to the last end.
    assert!(recs[start[0]..end].iter().all(|r| r.motion == Motion::Following));
    assert_eq!(recs.last().unwrap().motion, Motion::Idle);
    let q = rig.ctrl.interpolator().last().q;
    assert!(qb.iter().enumerate().all(|(j, v)| (q[j] - v).abs() < 1e-9), "ends where the last move ends");
    assert_eq!(rig.ctrl.params().0.header.trial_id, 500 + moves as u64 - 1);
}

#[test]
fn a_full_queue_refuses_the_next_move_and_names_its_depth() {
    let c = cell();
    let (qa, qb) = two_points(&c);
    let mut rig = Rig::with_queue_depth(&qa, SimConfig { contact: None, ..SimConfig::default() }, SafetyConfig::default(), 4);
    for k in 0..6 {
        let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &shuttle(&c, &qa, &qb, k, 0.5, 300, 600, start)), 0.0)).unwrap();
    }
    rig.run(0.01, |_| {});
    for k in 1..5 {
        assert!(rig.log.contains(&Event::Accepted { id: 300 + k as u64, waiting: k, depth: 4 }), "{:?}", rig.log);
    }
    assert!(rig.log.contains(&Event::Rejected(305, Rejection::QueueFull { waiting: 4, depth: 4 })), "{:?}", rig.log);
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Accepted { id: 305, .. })));
    // The refused move comes back in its own buffer; once the first move is done there is
    // room, and the same move is taken.
    rig.run(0.5, |_| {});
    assert!(rig.log.contains(&Event::Finished(300)));
    rig.inbox.push(Inbound::Trajectory(prepare(&c, &shuttle(&c, &qa, &qb, 5, 0.5, 300, 600, StartPolicy::Queued)), 0.0)).unwrap();
    rig.run(3.5, |_| {});
    assert!(rig.log.contains(&Event::Accepted { id: 305, waiting: 4, depth: 4 }), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Finished(305)), "{:?}", rig.log);
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(_))), "{:?}", rig.log);
}

#[test]
fn a_stop_or_a_fault_clears_the_queue_and_reports_every_cancelled_move() {
    let c = cell();
    let (qa, qb) = two_points(&c);
    let free = || SimConfig { contact: None, ..SimConfig::default() };
    // `count` moves from qa, ids from `id0`; the first starts now unless `queued`.
    let queue = |rig: &mut Rig, id0: u64, count: usize, queued: bool| {
        for k in 0..count {
            let start = if k == 0 && !queued { StartPolicy::Now } else { StartPolicy::Queued };
            let p = prepare(&c, &shuttle(&c, &qa, &qb, k, 0.5, id0, 700, start));
            rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
        }
    };
    // A stop 0.2 s into the first of six moves.
    let mut rig = Rig::new(&qa, free(), SafetyConfig::default());
    queue(&mut rig, 400, 6, false);
    rig.run(0.2, |_| {});
    rig.inbox.push(Inbound::Stop).unwrap();
    rig.run(1.5, |_| {});
    let i = rig.log.iter().position(|e| *e == Event::StopRequested).expect("stop requested");
    let expected: Vec<Event> = (0..6).map(|k| Event::Cancelled { id: 400 + k, started: k == 0, why: Cancel::Stop }).collect();
    assert_eq!(&rig.log[i + 1..i + 7], &expected[..], "{:?}", rig.log);
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Started(401..=405) | Event::Finished(_))), "{:?}", rig.log);
    assert!(rig.log.contains(&Event::Stopped));
    assert!(!rig.ctrl.interpolator().busy() && rig.ctrl.interpolator().queued() == 0);
    // Every slot came back: a full queue from where the robot stopped is taken again.
    let hold = rig.ctrl.interpolator().last().q[..c.ensemble.dof()].to_vec();
    rig.inbox.push(Inbound::Trajectory(prepare(&c, &joint_line(&c, &hold, &qa, 0.5, 420, StartPolicy::Now)), 0.0)).unwrap();
    queue(&mut rig, 421, 16, true);
    rig.run(0.02, |_| {});
    for k in 0..=16 {
        assert!(rig.log.contains(&Event::Accepted { id: 420 + k as u64, waiting: k, depth: 16 }), "{:?}", &rig.log[i..]);
    }

    // A fault (missed deadlines over the budget) clears it the same way, naming the fault.
    let safety = SafetyConfig { overrun_max: 50, overrun_window: 1000, ..SafetyConfig::default() };
    let mut rig = Rig::new(&qa, free(), safety);
    queue(&mut rig, 450, 4, false);
    rig.run(0.1, |_| {});
    for _ in 0..6 {
        rig.cycle_once(10);
    }
    rig.run(1.0, |_| {});
    let i = rig.log.iter().position(|e| matches!(e, Event::Fault(Fault::Overruns { .. }))).expect("a fault");
    let Event::Fault(f) = rig.log[i] else { unreachable!() };
    let expected: Vec<Event> = (0..4).map(|k| Event::Cancelled { id: 450 + k, started: k == 0, why: Cancel::Fault(f) }).collect();
    assert_eq!(&rig.log[i + 1..i + 5], &expected[..], "{:?}", rig.log);
    assert!(!rig.log.iter().any(|e| matches!(e, Event::Started(451..=453))), "{:?}", rig.log);
}

#[test]
fn a_full_queue_of_short_moves_with_parameters_and_its_stop_allocate_nothing() {
    let c = cell();
    let (qa, qb) = two_points(&c);
    let mut rig = Rig::new(&qa, SimConfig { contact: None, ..SimConfig::default() }, SafetyConfig::default());
    // Two full queues (1 + 16 moves of 50 ms with parameters): the first runs to its end,
    // the second is stopped after five moves. Built before counting.
    let batch = |id0: u64, first: usize| -> Vec<_> {
        (0..17)
            .map(|k| {
                let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
                prepare(&c, &shuttle(&c, &qa, &qb, first + k, 0.05, id0 - first as u64, 800, start))
            })
            .collect()
    };
    let mut one = batch(1000, 0);
    let mut two = batch(2000, 17);
    let (mut cancelled, mut started, mut applied, mut faults) = (0, 0, 0, 0);
    let mut first_fault = None;
    let before = allocs();
    rig.inbox.push(beat()).unwrap();
    for k in 0..2200 {
        match k {
            10 => {
                for p in one.drain(..) {
                    rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
                }
            }
            1000 => {
                for p in two.drain(..) {
                    rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
                }
            }
            1270 => rig.inbox.push(Inbound::Stop).unwrap(),
            _ => {}
        }
        if k % 200 == 0 {
            rig.inbox.push(beat()).unwrap();
        }
        rig.cycle_once(0);
        while let Some(e) = rig.events.pop() {
            match e {
                Event::Cancelled { .. } => cancelled += 1,
                Event::Started(_) => started += 1,
                Event::ParamsApplied { trajectory, .. } if trajectory != 0 => applied += 1,
                Event::Fault(_) | Event::Rejected(..) => {
                    faults += 1;
                    if faults == 1 {
                        first_fault = Some((k, e));
                    }
                }
                _ => {}
            }
        }
        while rig.returns.pop().is_some() {}
    }
    let n = allocs() - before;
    assert_eq!(n, 0, "{n} allocations in 2200 cycles with two full queues and a stop");
    assert_eq!(faults, 0, "first: {first_fault:?}");
    // 17 + 6 started (the stop came 20 ms into the sixth), each with its parameters; the
    // sixth and the 11 behind it cancelled.
    assert_eq!((started, applied, cancelled), (23, 23, 12));
}

#[test]
fn a_queued_process_trial_with_parameters_on_its_moves_allocates_nothing_and_sands_its_patch() {
    use executor::patches;
    let c = cell();
    let n = c.ensemble.dof();
    let (s, ys) = stroke(&c, -0.03, 0.03, 0.0, &c.home);
    let back = reversed(&ys, n);
    let q0 = ys[..n].to_vec();
    let (mut rig, link) = sanding_rig(&q0);
    let mut contact = params(2.0, 400.0);
    contact.tool_rpm = 6000.0;
    let end = ProcessParams::free();
    // Three passes of trial 7 (forward, back, forward) and a move back with trial 0's free
    // parameters, which ends the trial: all queued at once, each carrying its parameters.
    let plan = [(&ys, Some(&contact)), (&back, Some(&contact)), (&ys, Some(&contact)), (&back, Some(&end))];
    let mut moves: Vec<_> = plan
        .iter()
        .enumerate()
        .map(|(k, (samples, p))| {
            let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
            prepare(&c, &carrying(message(&c, &s, samples, 2.0, 900 + k as u64, start), *p))
        })
        .collect();
    let mut finished = 0;
    let before = allocs();
    rig.inbox.push(beat()).unwrap();
    for k in 0..8600 {
        if k == 50 {
            for p in moves.drain(..) {
                rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
            }
        }
        if k % 500 == 0 {
            rig.inbox.push(beat()).unwrap();
        }
        rig.cycle_once(0);
        while let Some(e) = rig.events.pop() {
            finished += matches!(e, Event::Finished(_)) as usize;
            assert!(!matches!(e, Event::Fault(_) | Event::Rejected(..)), "{e:?}");
        }
        while rig.returns.pop().is_some() {}
    }
    let a = allocs() - before;
    assert_eq!(a, 0, "{a} allocations in a queued trial of 8600 cycles");
    assert_eq!(finished, 4);
    // One fresh patch for the three passes (the same trial), handed back when the last move
    // started with trial 0's parameters.
    assert_eq!(link.fresh.len(), 1);
    let done = link.used.pop().expect("the finished trial");
    assert_eq!(done.trial_id, 7);
    let fb = patches::measure(&done);
    assert!(fb.ra_after_m < 0.95 * fb.ra_before_m && fb.ra_after_m > 0.0, "Ra {} → {}", fb.ra_before_m, fb.ra_after_m);
    assert!(fb.peak_temperature_c > 30.0, "{}", fb.peak_temperature_c);
}

/// A non-finite set point never reaches the driver (issue 12, item 8): a move with a NaN
/// control point past its start (planted behind ingest's back), and a no-motion move of
/// 1e-300 s (which ingest now refuses; its time scaling divides by ~0), each end in a
/// `NonFinite` fault and a controlled stop, with every command the simulator receives finite
/// (the simulator itself faults on a non-finite command) and no allocation in the loop.
#[test]
fn a_non_finite_set_point_faults_and_stops_with_finite_commands_only() {
    let c = cell();
    let q0 = c.home.clone();
    let n = c.ensemble.dof();
    let mut qb = q0.clone();
    qb[1] += 0.05;
    let mut nan_point = joint_line(&c, &q0, &qb, 1.0, 41, StartPolicy::Now);
    nan_point.ctrl[1][6] = f64::NAN;
    let mut tiny = joint_line(&c, &q0, &q0, 1.0, 42, StartPolicy::Now);
    tiny.duration_s = 1e-300;
    for (msg, id) in [(nan_point, 41), (tiny, 42)] {
        let mut rig = Rig::new(&q0, SimConfig::default(), SafetyConfig::default());
        let p = prepare(&c, &msg);
        let mut worst_cmd = 0.0f64;
        rig.log.reserve(1024);
        let before = allocs();
        rig.inbox.push(Inbound::Trajectory(p, 0.0)).unwrap();
        for _ in 0..1500 {
            rig.cycle_once(0);
            let s = rig.ctrl.last_sample().unwrap();
            for j in 0..n {
                assert!(s.q_cmd[j].is_finite() && s.setpoint.q[j].is_finite() && s.setpoint.qd[j].is_finite(), "{id}: {s:?}");
                worst_cmd = worst_cmd.max((s.q_cmd[j] - q0[j]).abs());
            }
            while let Some(e) = rig.events.pop() {
                rig.log.push(e); // within its reserve
            }
            while rig.returns.pop().is_some() {}
        }
        let allocated = allocs() - before;
        assert!(rig.log.contains(&Event::Accepted { id, waiting: 0, depth: 16 }), "{id}: {:?}", rig.log);
        assert!(rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::NonFinite { .. }))), "{id}: {:?}", rig.log);
        assert!(!rig.log.iter().any(|e| matches!(e, Event::Fault(Fault::Driver(_)))), "{id}: {:?}", rig.log);
        assert!(
            rig.log.iter().any(|e| matches!(e, Event::Cancelled { id: i, .. } | Event::Finished(i) if *i == id)),
            "{id}: {:?}",
            rig.log
        );
        // The NaN point is met in motion: a ramp to rest; the 1e-300 s move never moved.
        assert_eq!(rig.log.contains(&Event::Stopped), id == 41, "{id}: {:?}", rig.log);
        assert!(worst_cmd < 0.06, "{id}: the command left the move's range: {worst_cmd}");
        assert!(rig.ctrl.idle() || rig.ctrl.interpolator().last().motion == Motion::Idle, "{id}: still moving");
        assert_eq!(allocated, 0, "{id}: allocations in the loop");
    }
}

/// A 0.5 s host stall in contact (issue 12, item 11: 0.1–0.7 s stalls became 115 N force
/// events before the supervisor acted). The simulated arm rides through at most its command
/// timeout, then stops itself and the driver reports the stall; the loop stops from its last
/// set point. Reference: the same run without the stall. The force after the stall stays
/// within 5 N of the reference's peak over the same stretch.
#[test]
fn a_host_stall_in_contact_is_a_fault_not_a_force_spike() {
    use executor::driver::DriverFault;
    let c = cell();
    let (s, ys) = stroke(&c, -0.08, 0.08, 0.0, &c.home);
    let q0 = ys[..c.ensemble.dof()].to_vec();
    let mut peaks = vec![];
    for stall in [false, true] {
        let mut rig = Rig::new(&q0, SimConfig::default(), SafetyConfig::default());
        rig.inbox.push(Inbound::Params(owned(params(15.0, 300.0)))).unwrap();
        rig.run(0.8, |_| {});
        let msg = message(&c, &s, &ys, 4.0, 31, StartPolicy::Now);
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
        rig.run(1.5, |_| {});
        let (mean, _, _) = force_while(&mut rig, 0.2);
        if stall {
            rig.cycle_once(499);
            rig.drain();
        }
        let mut peak = rig.sim.contact().normal_force_n;
        rig.run(1.0, |r| peak = peak.max(r.sim.contact().normal_force_n));
        let stalled = rig.log.contains(&Event::Fault(Fault::Driver(DriverFault::CommunicationLost)));
        assert_eq!(stalled, stall, "{:?}", rig.log);
        assert_eq!(rig.sim.stalls(), stall as u64);
        assert!((mean - 15.0).abs() < 3.0, "steady contact force {mean} N");
        peaks.push(peak);
    }
    eprintln!("peak normal force after the point of the stall: without {:.1} N, with {:.1} N", peaks[0], peaks[1]);
    assert!(peaks[1] <= peaks[0] + 5.0, "force peak {} N after a 0.5 s stall, {} N without", peaks[1], peaks[0]);
}
