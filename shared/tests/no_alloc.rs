//! The compute calls that the executor's loop and the planner's inner loops use allocate
//! nothing: checked with a counting global allocator (per thread, so parallel tests and the
//! harness do not interfere).

mod common;

use common::*;
use nalgebra::Vector3;
use shared::ik::{ChainIk, IkSettings, PoseTarget};
use shared::kinematics::{EnsembleBuilder, Mount};
use shared::math::Pose;
use shared::msg::{StartPolicy, Trajectory};
use shared::spline::{BSpline, PiecewisePoly, TimeProfile, TimeScaling};

// The workspace's counting allocator (test-support): this thread's allocations.
#[global_allocator]
static GLOBAL: test_support::CountingAlloc = test_support::CountingAlloc;

use test_support::allocations;

#[test]
fn the_counter_counts() {
    assert_eq!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))), 1);
    // The allocating convenience API is caught too.
    let chain = load("ur5.urdf").chain("base_link", "tool0").unwrap();
    assert!(allocations(|| drop(std::hint::black_box(chain.jacobian_matrix(&[0.0; 6]).unwrap()))) > 0);
}

#[test]
fn kinematics_calls_do_not_allocate() {
    let chain = load("iiwa7.urdf").chain("iiwa_link_0", "iiwa_link_ee").unwrap();
    let q = [0.1, 0.2, 0.3, -0.4, 0.5, 0.6, 0.7];
    let mut jac = vec![[0.0; 6]; 7];
    let mut poses = vec![Pose::identity(); chain.links().len()];
    let link = chain.link_id("iiwa_link_4").unwrap();
    let n = allocations(|| {
        for _ in 0..100 {
            std::hint::black_box(chain.tip_pose(&q).unwrap());
            chain.tip_pose_and_jacobian(&q, &mut jac).unwrap();
            chain.jacobian(&q, link, &Vector3::new(0.0, 0.0, 0.1), &mut jac).unwrap();
            chain.link_poses(&q, &mut poses).unwrap();
            let _ = std::hint::black_box(chain.tip_pose(&[f64::NAN; 7]));
        }
    });
    assert_eq!(n, 0, "chain calls allocated {n} times");

    let mut b = EnsembleBuilder::new();
    b.add("a", chain.clone(), Mount::World(Pose::identity())).unwrap();
    let f = b.frame("a/iiwa_link_ee").unwrap();
    b.add("b", load("ur5.urdf").chain("base_link", "tool0").unwrap(), Mount::On { frame: f, offset: Pose::identity() }).unwrap();
    let e = b.build();
    let mut s = e.scratch();
    let mut ej = vec![[0.0; 6]; e.dof()];
    let (ta, tb) = (e.frame("b/tool0").unwrap(), e.frame("a/iiwa_link_3").unwrap());
    let qe = vec![0.3; e.dof()];
    let n = allocations(|| {
        for _ in 0..100 {
            e.update(&qe, &mut s).unwrap();
            std::hint::black_box(e.relative_pose(&s, ta, tb));
            e.relative_jacobian(&s, ta, tb, &Vector3::zeros(), &mut ej).unwrap();
        }
    });
    assert_eq!(n, 0, "ensemble calls allocated {n} times");
}

#[test]
fn ik_solves_do_not_allocate() {
    let chain = load("ur5.urdf").chain("base_link", "tool0").unwrap();
    let mut ik = ChainIk::new(&chain, IkSettings::default()).unwrap();
    let goal = PoseTarget::full(chain.tip_pose(&[0.3, -1.2, 1.4, -0.8, 1.2, 0.4]).unwrap());
    let mut q = [0.0; 6];
    let n = allocations(|| {
        for _ in 0..20 {
            ik.solve(&goal, &[0.0; 6], &mut q).unwrap();
        }
    });
    assert_eq!(n, 0, "IK allocated {n} times");
}

#[test]
fn trajectory_sampling_and_checks_do_not_allocate() {
    let n_ctrl = 40;
    let ctrl: Vec<f64> = (0..n_ctrl * 7).map(|k| ((k * 31) % 17) as f64 / 17.0 - 0.5).collect();
    let sp = BSpline::new(3, 7, BSpline::uniform_knots(3, n_ctrl), ctrl).unwrap();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &["a", "b", "c", "d", "e", "f", "g"], TimeScaling::new(TimeProfile::Quintic, 4.0).unwrap(), StartPolicy::Now)
        .unwrap();
    let mut limits: Vec<_> = load("iiwa7.urdf").chain("iiwa_link_0", "iiwa_link_ee").unwrap().limits().copied().collect();
    // Acceleration limits from generous (hull tier) to tight (exact per span, rejected).
    for (l, a) in limits.iter_mut().zip([1e6, 300.0, 100.0, 30.0, 10.0, f64::INFINITY, 3.0]) {
        l.acceleration = a;
    }
    let amax: Vec<f64> = limits.iter().map(|l| l.acceleration).collect();
    let mut pp = PiecewisePoly::with_capacity(512, 21);
    let mut table = shared::spline::ControlTable::with_capacity(512, 21);
    let mut cursor = shared::spline::SpanCursor::new();
    let (lo, hi, vmax) = ([-0.45; 7], [0.45; 7], [0.4; 7]);
    let mut out = [0.0; 28];
    let mut hint = 0;
    let n = allocations(|| {
        msg.validate().unwrap();
        let _ = msg.check_limits(&limits);
        pp.rebuild(msg.degree as usize, &msg.knots[..n_ctrl + 4], n_ctrl, 7, |i, j| msg.ctrl[j][i]).unwrap();
        table.load(3, &msg.knots[..n_ctrl + 4], n_ctrl, 7, |j| &msg.ctrl[j][..n_ctrl]).unwrap();
        // Limits that send some joints through every tier.
        std::hint::black_box(table.check_within(TimeProfile::Quintic, 4.0, &lo, &hi, &vmax, &amax)).ok();
        std::hint::black_box(table.check_within(TimeProfile::Quintic, 4.0, &lo, &hi, &[9.0; 7], &amax)).ok();
        // The one-pass load and check of the executor's ingest, same limits.
        msg.validate_head().unwrap();
        msg.validate_tail().unwrap();
        let limits = shared::spline::ScreenLimits {
            profile: TimeProfile::Quintic,
            duration_s: 4.0,
            lower: &lo,
            upper: &hi,
            vmax: &vmax,
            amax: &amax,
        };
        let mut screen = [shared::spline::RowScreen::default(); shared::math::MAX_DOF];
        table.load_screened(3, &msg.knots[..n_ctrl + 4], n_ctrl, 7, |j| &msg.ctrl[j][..n_ctrl], &limits, &mut screen).unwrap();
        std::hint::black_box(table.check_screened(&screen, &limits)).ok();
        for k in 0..4000 {
            let t = k as f64 * 0.001;
            msg.evaluate_t(t, 3, &mut out);
            sp.evaluate(t / 4.0, 3, &mut out);
            pp.evaluate_hint(t / 4.0, 2, &mut out, &mut hint);
            table.evaluate(t / 4.0, 3, &mut out, &mut cursor);
            std::hint::black_box(&out);
        }
    });
    assert_eq!(n, 0, "sampling allocated {n} times");
}
