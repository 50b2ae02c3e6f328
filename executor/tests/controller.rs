//! The control cycle in closed loop with the simulator: tracking in free motion, force
//! control in contact through admittance (position driver) and torque, the supervisor's
//! stops, and zero allocations per cycle.
#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell as StdCell;

use common::*;
use executor::controller::{Event, Inbound};
use executor::driver::sim::{SimConfig, SimMode};
use executor::interpolator::Motion;
use executor::safety::{Fault, SafetyConfig, StalePolicy};
use shared::msg::{ProcessParams, StartPolicy};

struct Counting;
thread_local! { static ALLOCS: StdCell<usize> = const { StdCell::new(0) }; }
// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `System.alloc` with `l`.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> usize {
    ALLOCS.with(|c| c.get())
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
        assert!(rig.log.contains(&Event::Accepted(11)), "{mode:?}: {:?}", rig.log);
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
        rig.inbox.push(Inbound::Params(params(15.0, 300.0))).unwrap();
        rig.run(0.8, |_| {}); // press and settle
        let msg = message(&c, &s, &ys, 4.0, 21, StartPolicy::Now);
        rig.inbox.push(Inbound::Trajectory(prepare(&c, &msg), 0.0)).unwrap();
        let (mean, max, n) = force_while(&mut rig, 4.2);
        assert!(rig.log.contains(&Event::ParamsApplied(7)));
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
        rig.inbox.push(Inbound::Params(params(10.0, kz))).unwrap();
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
    rig.inbox.push(Inbound::Params(params(15.0, 300.0))).unwrap();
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
    rig.inbox.push(Inbound::Heartbeat).unwrap();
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
    let msgs: Vec<_> = (0..3)
        .map(|i| message(&c, &s, &ys, 1.0, 100 + i, if i == 0 { StartPolicy::Now } else { StartPolicy::Blend { blend_s: 0.2 } }))
        .collect();
    let mut prepared: Vec<_> = msgs.iter().map(|m| prepare(&c, m)).collect();
    let p = params(10.0, 500.0);
    let before = allocs();
    rig.inbox.push(Inbound::Params(p)).unwrap();
    rig.inbox.push(Inbound::Heartbeat).unwrap();
    for k in 0..3000 {
        if k == 100 || k == 600 || k == 900 {
            rig.inbox.push(Inbound::Trajectory(prepared.remove(0), 0.0)).unwrap();
        }
        if k == 2500 {
            rig.inbox.push(Inbound::Stop).unwrap();
        }
        rig.cycle_once(if k == 1500 { 3 } else { 0 });
        while rig.events.pop().is_some() {}
        while rig.returns.pop().is_some() {}
    }
    let n = allocs() - before;
    assert_eq!(n, 0, "{n} allocations in 3000 cycles");
    // And the counter does count.
    let before = allocs();
    drop(std::hint::black_box(vec![0u8; 8]));
    assert_eq!(allocs() - before, 1);
}

#[test]
fn a_process_trial_allocates_nothing_and_sands_its_patch() {
    use executor::driver::RobotDriver;
    use executor::driver::sim::SimProcess;
    use executor::patches::{self, Patch, PatchLink, ProcessKind};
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
    rig.inbox.push(Inbound::Params(p)).unwrap();
    rig.inbox.push(Inbound::Heartbeat).unwrap();
    for k in 0..4500 {
        if k == 50 {
            rig.inbox.push(Inbound::Trajectory(prepared.take().unwrap(), 0.0)).unwrap();
        }
        if k == 4400 {
            rig.inbox.push(Inbound::Params(free)).unwrap();
        }
        if k % 500 == 0 {
            rig.inbox.push(Inbound::Heartbeat).unwrap();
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
