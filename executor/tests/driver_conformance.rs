//! The driver conformance suite on the simulator, in both of its interfaces, plus the contact
//! physics the executor and the learner rely on.

use executor::driver::conformance::{Options, run_all};
use executor::driver::sim::{ContactConfig, SimConfig, SimDriver, SimMode};
use executor::driver::{JointCommand, JointState, RobotDriver};
use nalgebra::Vector3;
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::ik::{EnsembleIk, IkSettings, OrientationMatch, PoseTarget, PositionMatch, RelativeTarget};
use shared::math::pose_from_xyz_rpy;

fn cell() -> Cell {
    Cell::load(&FileRef::default_cell()).unwrap()
}

fn sim(cell: &Cell, q0: &[f64], cfg: SimConfig) -> SimDriver {
    SimDriver::new(cell.ensemble.clone(), cell.tool, cell.part, q0, cfg).unwrap()
}

#[test]
fn simulator_passes_the_conformance_suite_in_both_modes() {
    let c = cell();
    for mode in [SimMode::Position, SimMode::Torque] {
        let results = run_all(|| sim(&c, &c.home, SimConfig { mode, contact: None, ..SimConfig::default() }), Options::default());
        assert!(results.len() >= 6);
        for (name, r) in results {
            assert!(r.is_ok(), "{mode:?}: {name}: {}", r.unwrap_err());
        }
    }
}

#[test]
fn the_suite_catches_a_driver_that_ignores_commands() {
    // A broken driver: accepts everything, never moves. The suite must say so.
    struct Frozen(executor::driver::DriverInfo, bool);
    impl RobotDriver for Frozen {
        fn info(&self) -> &executor::driver::DriverInfo {
            &self.0
        }
        fn activate(&mut self) -> Result<JointState, executor::driver::DriverError> {
            self.1 = true;
            Ok(JointState::zeros(self.0.joints.len()))
        }
        fn read(&mut self, _t: f64, out: &mut JointState) -> Result<(), executor::driver::DriverFault> {
            *out = JointState::zeros(self.0.joints.len());
            Ok(())
        }
        fn write(&mut self, _t: f64, _c: &JointCommand) -> Result<(), executor::driver::DriverFault> {
            Ok(())
        }
        fn deactivate(&mut self) -> Result<(), executor::driver::DriverError> {
            Ok(())
        }
    }
    let info = executor::driver::DriverInfo {
        name: "frozen".into(),
        joints: vec!["a".into(), "b".into()],
        capabilities: executor::driver::Capabilities { joint_position: true, ..Default::default() },
    };
    let results = run_all(|| Frozen(info.clone(), false), Options::default());
    let failed: Vec<&str> = results.iter().filter(|(_, r)| r.is_err()).map(|(n, _)| *n).collect();
    assert!(failed.contains(&"lifecycle"), "{failed:?}");
    assert!(failed.contains(&"rejects bad commands"), "{failed:?}");
    assert!(failed.contains(&"tracks a step within limits"), "{failed:?}");
}

/// A configuration with the tool tip `depth` below the nominal panel surface at (x, y).
fn pressed(c: &Cell, x: f64, y: f64, depth: f64) -> Vec<f64> {
    let mut ik = EnsembleIk::new(&c.ensemble, IkSettings::default()).unwrap();
    let target = PoseTarget {
        pose: pose_from_xyz_rpy([x, y, -depth], [std::f64::consts::PI, 0.0, 0.0]),
        position: PositionMatch::Exact,
        orientation: OrientationMatch::Axis { axis: [0.0, 0.0, 1.0] },
    };
    let t = RelativeTarget { frame: c.tool, reference: c.part, point: Vector3::zeros(), target };
    let mut q = vec![0.0; c.ensemble.dof()];
    ik.solve(&[t], &c.home, &mut q).unwrap();
    q
}

fn settle(d: &mut SimDriver, q: &[f64], seconds: f64) -> JointState {
    let n = q.len();
    let mut s = d.activate().unwrap();
    let cmd = JointCommand::hold(n, q);
    for k in 0..(seconds * 1000.0) as usize {
        d.read(k as f64 * 1e-3, &mut s).unwrap();
        d.write(k as f64 * 1e-3, &cmd).unwrap();
    }
    s
}

#[test]
fn pressing_into_the_part_gives_spring_force_and_a_matching_sensor_reading() {
    let c = cell();
    let q = pressed(&c, 0.02, 0.01, 0.002);
    let cfg = SimConfig { wrench_noise_n: 0.0, ..SimConfig::default() };
    let k = cfg.contact.unwrap().stiffness_n_per_m;
    let mut d = sim(&c, &q, cfg);
    let s = settle(&mut d, &q, 3.0);
    let contact = d.contact();
    assert!(contact.touching);
    // At rest the force is the spring force of the penetration actually reached (the servo
    // yields a little, so the depth is a bit under the commanded 2 mm).
    assert!((contact.normal_force_n - k * contact.depth_m).abs() < 0.01 * contact.normal_force_n, "{contact:?}");
    assert!(contact.depth_m > 0.001 && contact.depth_m < 0.002, "{contact:?}");
    // The sensor (tool frame, z into the surface) reads the reaction: −F_n along z.
    assert!((s.wrench[2] + contact.normal_force_n).abs() < 1e-3 * contact.normal_force_n, "{:?} vs {contact:?}", s.wrench);
    // What is left sideways is friction from the last creep of the servo, within Coulomb.
    let mu = cfg.contact.unwrap().friction;
    assert!(s.wrench[0].hypot(s.wrench[1]) < mu * contact.normal_force_n, "{:?}", s.wrench);
}

#[test]
fn a_registration_error_changes_the_force_the_program_did_not_plan_for() {
    let c = cell();
    let q = pressed(&c, 0.0, 0.0, 0.001);
    let mut forces = vec![];
    for dz in [0.0, 0.001] {
        // The true part sits 1 mm higher (towards the tool) than the cell file says.
        let contact = ContactConfig { registration_xyz_m: [0.0, 0.0, dz], ..ContactConfig::default() };
        let mut d = sim(&c, &q, SimConfig { wrench_noise_n: 0.0, contact: Some(contact), ..SimConfig::default() });
        settle(&mut d, &q, 1.0);
        forces.push(d.contact().normal_force_n);
    }
    assert!(forces[1] > 1.6 * forces[0], "{forces:?}");
}

#[test]
fn off_the_part_there_is_no_force_and_noise_is_seeded() {
    let c = cell();
    let q = pressed(&c, 0.25, 0.0, 0.002); // beyond the 0.15 m half width
    let mut a = sim(&c, &q, SimConfig { seed: 7, ..SimConfig::default() });
    let mut b = sim(&c, &q, SimConfig { seed: 7, ..SimConfig::default() });
    let (sa, sb) = (settle(&mut a, &q, 0.2), settle(&mut b, &q, 0.2));
    assert!(!a.contact().touching);
    assert_eq!(sa.wrench, sb.wrench, "same seed, same noise");
    assert!(sa.wrench[2].abs() < 0.5 && sa.wrench[2] != 0.0, "noise only: {:?}", sa.wrench);
}

/// A read after a gap longer than the command timeout integrates the timeout, not the gap:
/// the arm, moving towards a command 5 mrad away, has stopped (speeds zero) where it was
/// after `command_timeout_s` — the same position as a run that read at the timeout — and the
/// read reports the stall. A gap within the timeout is ridden through as before.
#[test]
fn a_read_after_a_stall_reports_it_and_integrates_only_the_timeout() {
    use executor::driver::DriverFault;
    let c = cell();
    let q0 = c.home.clone();
    let mut target = q0.clone();
    target[1] += 0.005;
    let cfg = SimConfig { contact: None, wrench_noise_n: 0.0, command_timeout_s: 0.02, ..SimConfig::default() };
    let run = |gap: f64| {
        let mut d = sim(&c, &q0, cfg);
        let mut s = d.activate().unwrap();
        d.read(0.0, &mut s).unwrap();
        d.write(0.0, &JointCommand::hold(q0.len(), &target)).unwrap();
        let r = d.read(gap, &mut s);
        (r, s, d.stalls())
    };
    let (r, at_timeout, stalls) = run(0.02);
    assert_eq!((r, stalls), (Ok(()), 0));
    assert!(at_timeout.qd[1].abs() > 1e-3, "moving at the timeout: {}", at_timeout.qd[1]);
    let (r, stalled, stalls) = run(0.5);
    assert_eq!((r, stalls), (Err(DriverFault::CommunicationLost), 1));
    assert!((stalled.q[1] - at_timeout.q[1]).abs() < 1e-12, "{} vs {}", stalled.q[1], at_timeout.q[1]);
    assert_eq!(stalled.qd[1], 0.0);
    assert!((stalled.q[1] - target[1]).abs() > 1e-4, "integrated the whole gap: {}", stalled.q[1]);
}
