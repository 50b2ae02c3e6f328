//! Wire messages: round trips, validation errors that name the field, capacity limits, and
//! zero-copy evaluation that matches the spline it was filled from.

use shared::kinematics::JointLimits;
use shared::msg::{
    CapacityError, ExecutorEvent, Feedback, FeedbackError, Header, LimitKind, MAX_CTRL, ParamsError, ParamsMode, ProcessParams,
    ProcessParamsFile, RobotState, StartPolicy, StateError, Trajectory, TrajectoryError, TrajectoryFile, event_code, event_kind,
    flags, params_mode,
};
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

fn spline(n_joints: usize, n_ctrl: usize) -> BSpline {
    let ctrl = (0..n_ctrl * n_joints).map(|k| ((k * 7919) % 1000) as f64 / 1000.0 - 0.5).collect();
    BSpline::new(3, n_joints, BSpline::uniform_knots(3, n_ctrl), ctrl).unwrap()
}

fn names(n: usize) -> Vec<String> {
    (0..n).map(|i| format!("robot/joint_{i}")).collect()
}

fn filled(n: usize, nc: usize) -> Box<Trajectory> {
    let sp = spline(n, nc);
    let nm = names(n);
    let refs: Vec<&str> = nm.iter().map(|s| s.as_str()).collect();
    let mut t = Trajectory::boxed();
    t.fill(&sp, &refs, TimeScaling::new(TimeProfile::Quintic, 2.0).unwrap(), StartPolicy::Now).unwrap();
    t
}

#[test]
fn capacity_holds_the_largest_case_and_names_what_overflows() {
    let t = filled(21, 400);
    t.validate().unwrap();
    let sp = spline(3, MAX_CTRL + 1);
    let mut msg = Trajectory::boxed();
    let e = msg.fill(&sp, &["a", "b", "c"], TimeScaling::new(TimeProfile::Linear, 1.0).unwrap(), StartPolicy::Now).unwrap_err();
    assert_eq!(e, CapacityError { field: "control points", value: MAX_CTRL + 1, max: MAX_CTRL });
    assert!(e.to_string().contains("513 control points > 512"), "{e}");
    let sp = spline(22, 10);
    let nm = names(22);
    let refs: Vec<&str> = nm.iter().map(|s| s.as_str()).collect();
    let e = msg.fill(&sp, &refs, TimeScaling::new(TimeProfile::Linear, 1.0).unwrap(), StartPolicy::Now).unwrap_err();
    assert_eq!(e.field, "joints");
    let long = "x".repeat(65);
    let sp = spline(1, 10);
    assert_eq!(
        msg.fill(&sp, &[&long], TimeScaling::new(TimeProfile::Linear, 1.0).unwrap(), StartPolicy::Now).unwrap_err().value,
        65
    );
}

#[test]
fn zero_copy_evaluation_matches_the_spline() {
    let sp = spline(7, 40);
    let t = filled(7, 40);
    let (mut a, mut b) = ([0.0; 28], [0.0; 28]);
    for k in 0..=100 {
        let s = k as f64 / 100.0;
        sp.evaluate(s, 3, &mut a);
        t.evaluate_s(s, 3, &mut b);
        for i in 0..28 {
            assert!((a[i] - b[i]).abs() < 1e-12);
        }
    }
    let back = t.to_spline().unwrap();
    assert_eq!(back, sp);
    assert_eq!(t.joint_name(3), "robot/joint_3");
}

#[test]
fn validation_names_each_defect() {
    let good = filled(7, 20);
    let mut t = good.clone();
    t.header.format_version = 9;
    assert_eq!(t.validate(), Err(TrajectoryError::Version(9)));
    let mut t = good.clone();
    t.ctrl[2][5] = f64::NAN;
    assert_eq!(t.validate(), Err(TrajectoryError::NonFiniteControl { joint: 2, point: 5 }));
    let mut t = good.clone();
    t.knots[8] = t.knots[7] - 0.01;
    assert_eq!(t.validate(), Err(TrajectoryError::KnotsDecreasing { index: 8 }));
    let mut t = good.clone();
    t.knots[0] = -0.1;
    assert_eq!(t.validate(), Err(TrajectoryError::NotClamped));
    let mut t = good.clone();
    t.n_ctrl = 3;
    assert_eq!(t.validate(), Err(TrajectoryError::ControlCount(3)));
    let mut t = good.clone();
    t.n_joints = 30;
    assert_eq!(t.validate(), Err(TrajectoryError::JointCount(30)));
    let mut t = good.clone();
    t.duration_s = 0.0;
    assert_eq!(t.validate(), Err(TrajectoryError::Duration(0.0)));
    let mut t = good.clone();
    t.start_policy = 7;
    assert_eq!(t.validate(), Err(TrajectoryError::StartPolicy(7)));
    let mut t = good.clone();
    t.joint_names[4] = t.joint_names[1];
    assert_eq!(t.validate(), Err(TrajectoryError::DuplicateJointName { first: 1, second: 4 }));
    assert!(TrajectoryError::NonFiniteControl { joint: 2, point: 5 }.to_string().contains("control point 5 of joint 2"));
}

#[test]
fn limit_check_catches_position_and_speed() {
    let sp = spline(2, 12);
    let vmax = [1.0, 1.5];
    let t_min = min_duration(&sp, TimeProfile::Quintic, &vmax, &[f64::INFINITY; 2]).unwrap();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &["a", "b"], TimeScaling::new(TimeProfile::Quintic, t_min).unwrap(), StartPolicy::Now).unwrap();
    let lim =
        |v: f64, lo: f64| JointLimits { lower: lo, upper: 1.0, velocity: v, acceleration: f64::INFINITY, effort: f64::INFINITY };
    msg.check_limits(&[lim(1.0, -1.0), lim(1.5, -1.0)]).unwrap();
    // 1 % faster breaks a speed limit.
    msg.duration_s = t_min * 0.99;
    let v = msg.check_limits(&[lim(1.0, -1.0), lim(1.5, -1.0)]).unwrap_err();
    assert_eq!(v.kind, LimitKind::Velocity);
    msg.duration_s = t_min;
    let v = msg.check_limits(&[lim(1.0, 0.0), lim(1.5, -1.0)]).unwrap_err();
    assert_eq!((v.joint, v.kind), (0, LimitKind::Position));
}

#[test]
fn trajectory_file_round_trip_and_field_errors() {
    let sp = spline(3, 10);
    let file = TrajectoryFile::from_spline(
        &sp,
        &names(3),
        TimeScaling::new(TimeProfile::Trapezoid { blend_fraction: 0.2 }, 3.0).unwrap(),
        StartPolicy::Blend { blend_s: 0.3 },
    );
    let text = serde_json::to_string_pretty(&file).unwrap();
    let back = TrajectoryFile::from_json(&text).unwrap();
    assert_eq!(back, file);
    let mut msg = Trajectory::boxed();
    back.to_wire(&mut msg).unwrap();
    msg.validate().unwrap();
    assert_eq!(msg.start(), StartPolicy::Blend { blend_s: 0.3 });
    let mut bad = file.clone();
    bad.joints[2].knots[5] = 0.1;
    let e = bad.to_wire(&mut msg).unwrap_err();
    assert!(e.to_string().contains("joints[2].knots"), "{e}");
    let mut bad = file.clone();
    bad.timing.profile = "cubic".into();
    assert!(bad.to_wire(&mut msg).unwrap_err().to_string().contains("timing.profile: 'cubic'"));
    let e =
        TrajectoryFile::from_json(r#"{"duration_s": 1, "timing": {"profile": "linear"}, "joints": [], "extra": 1}"#).unwrap_err();
    assert!(e.to_string().contains("unknown field `extra`"), "{e}");
}

#[test]
fn a_reversed_trajectory_file_runs_the_path_backwards() {
    // Non-uniform interior knots: the mirror must map each span, not just the ends.
    let knots = vec![0.0, 0.0, 0.0, 0.0, 0.1, 0.35, 0.5, 0.9, 1.0, 1.0, 1.0, 1.0];
    let ctrl: Vec<f64> = (0..8 * 2).map(|k| ((k * 7919) % 1000) as f64 / 1000.0).collect();
    let sp = BSpline::new(3, 2, knots, ctrl).unwrap();
    let file = TrajectoryFile::from_spline(
        &sp,
        &names(2),
        TimeScaling::new(TimeProfile::Trapezoid { blend_fraction: 0.2 }, 3.0).unwrap(),
        StartPolicy::Queued,
    );
    let rev = file.reversed();
    let (back, _, timing, start) = rev.to_parts().unwrap();
    assert_eq!((timing.duration_s, start), (3.0, StartPolicy::Queued));
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    for k in 0..=50 {
        let s = k as f64 / 50.0;
        sp.position(1.0 - s, &mut a);
        back.position(s, &mut b);
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12, "s = {s}: {a:?} vs {b:?}");
    }
    // Twice is the original (knots up to rounding of 1 − (1 − k)).
    let twice = rev.reversed();
    for (a, b) in twice.joints.iter().zip(&file.joints) {
        assert_eq!(a.control_points, b.control_points);
        assert!(a.knots.iter().zip(&b.knots).all(|(x, y)| (x - y).abs() < 1e-15));
    }
}

#[test]
fn params_feedback_and_state_validate() {
    let mut p = ProcessParams::default();
    p.validate().unwrap();
    p.stiffness[2] = 0.0;
    assert_eq!(p.validate(), Err(ParamsError::OutOfRange { field: "stiffness", index: 2, value: 0.0, rule: "must be positive" }));
    p.stiffness[2] = 1000.0;
    p.normal_force_n = f64::NAN;
    assert!(matches!(p.validate(), Err(ParamsError::NonFinite { field: "normal_force_n", .. })));

    let mut f = Feedback { header: Header::new(1, 2), ra_before_m: 9e-5, ra_after_m: 1e-5, ..Feedback::default() };
    f.validate().unwrap();
    f.flags = flags::BURN | 1 << 20;
    assert_eq!(f.validate(), Err(FeedbackError::UnknownFlags(1 << 20)));
    f.flags = flags::BURN;
    f.cleaned_fraction = 1.5;
    assert_eq!(f.validate(), Err(FeedbackError::OutOfRange { field: "cleaned_fraction", value: 1.5 }));
    f.cleaned_fraction = 0.97;
    f.damaged_fraction = -0.1;
    assert_eq!(f.validate(), Err(FeedbackError::OutOfRange { field: "damaged_fraction", value: -0.1 }));
    f.damaged_fraction = 0.02;
    f.peak_temperature_c = f64::NAN;
    assert!(matches!(f.validate(), Err(FeedbackError::OutOfRange { field: "peak_temperature_c", .. })));
    f.peak_temperature_c = 74.0;
    f.flags = flags::MEASUREMENT | flags::BURN;
    f.validate().unwrap();

    let mut s = RobotState { n_joints: 7, ..RobotState::default() };
    s.validate().unwrap();
    s.q[3] = f64::INFINITY;
    assert!(matches!(s.validate(), Err(StateError::NonFinite { field: "q", index: 3, .. })));
    s.q[3] = 0.0;
    s.tcp_orientation_wxyz = [2.0, 0.0, 0.0, 0.0];
    assert_eq!(s.validate(), Err(StateError::Quaternion(2.0)));
}

#[test]
fn type_names_carry_the_format_version() {
    use iceoryx2::prelude::ZeroCopySend;
    let v = format!("/v{}", shared::msg::FORMAT_VERSION);
    // SAFETY-free: `type_name` is an `unsafe fn` only because implementers promise layout.
    #[allow(unsafe_code)]
    let names = unsafe { [Trajectory::type_name(), ProcessParams::type_name(), Feedback::type_name(), RobotState::type_name()] };
    for n in names {
        // `<base>/vN#<16 hex digits of the layout fingerprint>`.
        let (base, fp) = n.split_once('#').unwrap_or_else(|| panic!("{n}: no fingerprint"));
        assert!(base.starts_with("finishing_cell::") && base.ends_with(&v), "{n}");
        assert!(fp.len() == 16 && fp.bytes().all(|c| c.is_ascii_hexdigit()), "{n}");
    }
    // Sizes are what the capacity docs promise (no hidden growth).
    assert!(std::mem::size_of::<Trajectory>() < 100 * 1024);
    assert_eq!(std::mem::size_of::<Header>(), 48);
}

/// Contact parameters of trial 1041 with every field set apart from the defaults.
fn trial_params() -> ProcessParams {
    let mut p =
        ProcessParams { mode: params_mode::IMPEDANCE, normal_force_n: 1.83, tool_rpm: 6000.0, ..ProcessParams::default() };
    p.stiffness = [800.0, 810.0, 400.0, 50.0, 51.0, 52.0];
    p.damping = [80.0, 81.0, 40.0, 5.0, 5.1, 5.2];
    p.osc_freq_hz = [2.0, 0.5];
    p.osc_amp_n = [0.3, 0.1];
    p.tool_speed_mps = 0.0125;
    p.header.trial_id = 1041;
    p
}

#[test]
fn parameters_travel_with_a_trajectory_and_are_validated_as_a_message() {
    let mut t = filled(7, 20);
    assert_eq!((t.has_params, t.params()), (0, None));
    let p = trial_params();
    t.attach_params(Some(&p));
    t.validate().unwrap();
    assert_eq!(t.params(), Some(&p));
    // Every defect of the embedded parameters is the one a ProcessParams message reports.
    let mut bad = p;
    bad.stiffness[2] = 0.0;
    t.attach_params(Some(&bad));
    assert_eq!(t.validate(), Err(TrajectoryError::Params(bad.validate().unwrap_err())));
    assert!(
        t.validate().unwrap_err().to_string().contains("trajectory params: ProcessParams.stiffness[2] = 0"),
        "{}",
        t.validate().unwrap_err()
    );
    bad = p;
    bad.mode = 4;
    t.attach_params(Some(&bad));
    assert_eq!(t.validate(), Err(TrajectoryError::Params(ParamsError::Mode(4))));
    t.attach_params(Some(&p));
    t.params.header.format_version = 2;
    assert_eq!(t.validate(), Err(TrajectoryError::Params(ParamsError::Version(2))));
    t.attach_params(Some(&p));
    t.has_params = 2;
    assert_eq!(t.validate(), Err(TrajectoryError::HasParams(2)));
    // Without the flag the content is not read (an empty message carries zeros).
    t.attach_params(None);
    assert_eq!(t.params, ProcessParams::ZERO);
    t.validate().unwrap();
    // A fill is a new move: it carries no parameters until given its own.
    t.attach_params(Some(&p));
    let sp = spline(7, 20);
    let nm = names(7);
    let refs: Vec<&str> = nm.iter().map(|s| s.as_str()).collect();
    t.fill(&sp, &refs, TimeScaling::new(TimeProfile::Linear, 1.0).unwrap(), StartPolicy::Queued).unwrap();
    assert_eq!(t.params(), None);
}

#[test]
fn trajectory_files_carry_parameters_and_old_files_still_load() {
    let sp = spline(3, 10);
    let p = trial_params();
    let file =
        TrajectoryFile::from_spline(&sp, &names(3), TimeScaling::new(TimeProfile::Quintic, 2.0).unwrap(), StartPolicy::Queued)
            .with_params(Some(&p));
    let text = serde_json::to_string(&file).unwrap();
    assert!(text.contains(r#""mode":"impedance""#) && text.contains(r#""trial_id":1041"#), "{text}");
    let back = TrajectoryFile::from_json(&text).unwrap();
    assert_eq!(back, file);
    let mut msg = Trajectory::boxed();
    back.to_wire(&mut msg).unwrap();
    msg.validate().unwrap();
    assert_eq!(msg.params(), Some(&p), "file → wire keeps every field");
    assert_eq!(ProcessParamsFile::from(&p).to_params().unwrap(), p);
    // to_wire_as (another start policy) attaches them too; a file without them removes them.
    back.to_wire_as(&mut msg, StartPolicy::Now).unwrap();
    assert_eq!(msg.params(), Some(&p));
    file.clone().with_params(None).to_wire(&mut msg).unwrap();
    assert_eq!(msg.params(), None);
    // A file written before parameters travelled with moves: no "params", none attached.
    let old = r#"{"duration_s": 1, "timing": {"profile": "linear"}, "start": "queued",
                  "joints": [{"name": "j", "degree": 1, "knots": [0, 0, 1, 1], "control_points": [0, 0.1]}]}"#;
    let f = TrajectoryFile::from_json(old).unwrap();
    assert_eq!(f.params, None);
    f.to_wire(&mut msg).unwrap();
    assert_eq!(msg.params(), None);
    // Omitted fields take the defaults; "mode" is required; bad values are named.
    let json = |params: &str| old.replace(r#""start": "queued","#, &format!(r#""start": "queued", "params": {params},"#));
    let f = TrajectoryFile::from_json(&json(r#"{"mode": "free", "trial_id": 3}"#)).unwrap();
    let got = f.wire_params().unwrap().unwrap();
    assert_eq!(
        got,
        ProcessParams {
            mode: params_mode::FREE,
            header: Header { trial_id: 3, ..Header::new(0, 0) },
            ..ProcessParams::default()
        }
    );
    assert_eq!(f.params.as_ref().unwrap().mode, ParamsMode::Free);
    let e = TrajectoryFile::from_json(&json(r#"{"trial_id": 3}"#)).unwrap_err();
    assert!(e.to_string().contains("missing field `mode`"), "{e}");
    let e = TrajectoryFile::from_json(&json(r#"{"mode": "press"}"#)).unwrap_err();
    assert!(e.to_string().contains("unknown variant `press`"), "{e}");
    let e = TrajectoryFile::from_json(&json(r#"{"mode": "free", "force": 3}"#)).unwrap_err();
    assert!(e.to_string().contains("unknown field `force`"), "{e}");
    let f = TrajectoryFile::from_json(&json(r#"{"mode": "impedance", "normal_force_n": -2}"#)).unwrap();
    let e = f.to_wire(&mut msg).unwrap_err();
    assert_eq!(e.to_string(), "trajectory file: params: ProcessParams.normal_force_n[0] = -2: must not be negative");
}

#[test]
fn queue_and_cancellation_events_are_described() {
    let names: Vec<String> = vec!["a".into()];
    let full = ExecutorEvent {
        kind: event_kind::REJECTED,
        code: event_code::QUEUE_FULL,
        value: 16.0,
        limit: 16.0,
        ..Default::default()
    };
    assert_eq!(
        full.describe(&names),
        "the queue is full: 16 trajectories wait behind the running one ([start] queue_depth = 16)"
    );
    let timed = ExecutorEvent { value: 1.0, ..full };
    assert!(timed.describe(&names).starts_with("a timed start waits alone"), "{}", timed.describe(&names));
    let cancelled = ExecutorEvent {
        header: Header::new(0, 0),
        kind: event_kind::CANCELLED,
        code: event_code::STOP_REQUESTED,
        value: 1.0,
        ..Default::default()
    };
    cancelled.validate().unwrap();
    assert_eq!(cancelled.kind_name(), "cancelled");
    assert_eq!(cancelled.describe(&names), "ended while running: a stop was requested");
    let replaced = ExecutorEvent { code: event_code::REPLACED, value: 0.0, ..cancelled };
    assert_eq!(replaced.describe(&names), "dropped before it started: a blend replaced it");
    // Kinds beyond the last defined are still refused.
    let unknown = ExecutorEvent { kind: event_kind::MAX + 1, ..cancelled };
    assert!(unknown.validate().is_err());
}
