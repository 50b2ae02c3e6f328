//! Planning outcomes are data: a plan, an infeasible constraint with where it fails, or a time
//! limit — and errors only for bad input. Setup search and assignment plan in loops and take
//! infeasibility as an answer.

use planner::pathcon::{Constraint, PlanError, PlanOutcome, plan, scenario::Scenario};
use shared::embedded::FileRef;

fn scenario(extra: &str) -> Result<Scenario, String> {
    let cell = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/cell.toml");
    let text = format!("name = \"t\"\ncell = \"{cell}\"\n{extra}");
    Scenario::from_toml(FileRef::disk("/tmp/outcomes.toml"), &text).map_err(|e| e.to_string())
}

const RASTER: &str =
    "[[paths]]\norientation = \"axis\"\nshape = { kind = \"raster\", width_m = 0.06, height_m = 0.02, passes = 2 }\n";

#[test]
fn a_reachable_path_is_planned() {
    let sc = scenario(RASTER).unwrap();
    let PlanOutcome::Planned(p) = plan(&sc, &mut |_| {}).unwrap() else { panic!("not planned") };
    assert!(p.report.validation.ok && p.report.validation.max_position_error_m <= 1e-3);
    assert_eq!(p.trajectory.joints.len(), 13);
}

#[test]
fn unreachable_samples_are_an_outcome_that_lists_them() {
    let far = "[[paths]]\norientation = \"axis\"\nshape = { kind = \"waypoints\", poses = [[0.0, 0.0, 3.0, 3.14159, 0.0, 0.0], [0.1, 0.0, 3.0, 3.14159, 0.0, 0.0]] }\n[solver]\nik_restarts = 3\n";
    let sc = scenario(far).unwrap();
    match plan(&sc, &mut |_| {}).unwrap() {
        PlanOutcome::Infeasible(i) => {
            assert_eq!(i.constraint, Constraint::Reach);
            // 3 m above the part nothing reaches: every sample is listed, with its s.
            assert!(!i.unreachable.is_empty() && i.unreachable.len() == i.samples.len());
            assert_eq!(i.samples[0], 0.0);
            assert!(i.to_string().contains("unreachable"), "{i}");
        }
        o => panic!("expected infeasible, got {o:?}"),
    }
}

#[test]
fn a_feed_the_joints_cannot_reach_is_the_min_feed_constraint() {
    let sc = scenario(&format!("{RASTER}[process]\ntool_speed_mps = 50.0\nmin_tool_speed_mps = 20.0\n")).unwrap();
    match plan(&sc, &mut |_| {}).unwrap() {
        PlanOutcome::Infeasible(i) => {
            assert_eq!(i.constraint, Constraint::MinFeed);
            assert!(i.detail.contains("process.min_tool_speed_mps = 20"), "{i}");
        }
        o => panic!("expected infeasible, got {o:?}"),
    }
}

#[test]
fn running_out_of_time_is_an_outcome() {
    let sc = scenario(&format!("{RASTER}[solver]\ntime_limit_s = 0.000001\n")).unwrap();
    match plan(&sc, &mut |_| {}).unwrap() {
        PlanOutcome::TimedOut(t) => assert!(t.to_string().contains("time limit of 0.000001 s"), "{t}"),
        o => panic!("expected a time-out, got {o:?}"),
    }
}

#[test]
fn bad_input_is_an_error_not_an_outcome() {
    let e = scenario(&format!("{RASTER}[process]\nprofile = \"jerky\"\n")).unwrap_err();
    assert!(e.contains("jerky") && e.contains("trapezoid"), "{e}");
    let e = scenario(&format!("{RASTER}[process]\nblend_fraction = 0.9\n")).unwrap_err();
    assert!(e.contains("process.profile"), "{e}");
    // The error type has only bad input and bugs.
    let _exhaustive = |e: PlanError| match e {
        PlanError::Scenario(_) | PlanError::Internal(_) => (),
    };
}

#[test]
fn seed_only_grows_the_fit_until_the_dense_check_holds_without_refinement() {
    let sc = scenario(&format!(
        "{RASTER}[solver]\nrefinement = \"seed_only\"\nfirst_branch = \"near_start\"\nmax_sample_spacing_m = 0.002\n"
    ))
    .unwrap();
    let PlanOutcome::Planned(p) = plan(&sc, &mut |_| {}).unwrap() else { panic!("not planned") };
    let r = &p.report;
    assert!(r.validation.ok && r.validation.max_position_error_m <= 1e-3, "{:?}", r.validation);
    // No optimiser stage ran; the control points grew from the estimate.
    assert!(r.rounds.iter().all(|k| k.stage1.is_none() && k.stage2.is_none() && k.stage3.is_none()));
    assert!(r.n_ctrl >= r.n_ctrl_seed);
    // Near the start: the first configuration is the IK solution seeded from the cell's home,
    // closer to home than the limit-margin branch's.
    let margin = scenario(RASTER).unwrap();
    let PlanOutcome::Planned(m) = plan(&margin, &mut |_| {}).unwrap() else { panic!("not planned") };
    let dist = |q: &[f64]| q.iter().zip(&sc.start).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(dist(&p.trajectory.start_q()) <= dist(&m.trajectory.start_q()) + 1e-9);
}

#[test]
fn an_absurd_arc_is_bad_input_naming_the_field() {
    // Regression (planner issue 12, item 11): 1e300 rad made the planner panic.
    let arc = "[[paths]]\norientation = \"axis\"\nshape = { kind = \"arc\", center = [0.0, 0.0, 0.0], axis = [0.0, 0.0, 1.0], angle_rad = 1e300, start_xyz = [0.05, 0.0, 0.0], start_rpy = [3.14159, 0.0, 0.0] }\n";
    let e = scenario(arc).unwrap_err();
    assert!(e.contains("paths[0].shape.angle_rad") && e.contains("1e300"), "{e}");
}
