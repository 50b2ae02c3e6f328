//! Start policies, queueing, blended replacement in mid-motion (position continuous, velocity
//! jump bounded — measured), timed starts, and controlled stops within joint limits.

use executor::interpolator::{Interpolator, Motion, Prepared, Rejection, StartTolerances};
use shared::kinematics::JointLimits;
use shared::msg::{StartPolicy, Trajectory};
use shared::spline::{BSpline, TimeProfile, TimeScaling};

const DT: f64 = 1e-3;

fn limits() -> Vec<JointLimits> {
    vec![JointLimits { lower: -2.0, upper: 2.0, velocity: 2.0, acceleration: f64::INFINITY, effort: f64::INFINITY }; 2]
}

fn interp(q0: [f64; 2]) -> Interpolator {
    Interpolator::new(&q0, &limits(), StartTolerances { position: 1e-3, velocity: 1e-3 }, 5.0)
}

/// A cubic from `a` to `b` (straight line in joint space), as the ingest thread prepares it.
fn prepared(id: u64, a: [f64; 2], b: [f64; 2], t: f64, profile: TimeProfile, start: StartPolicy) -> Prepared {
    let ctrl: Vec<f64> = (0..6)
        .flat_map(|i| {
            let u = i as f64 / 5.0;
            [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]
        })
        .collect();
    let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 6), ctrl).unwrap();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &["j0", "j1"], TimeScaling::new(profile, t).unwrap(), start).unwrap();
    msg.header.trajectory_id = id;
    msg.validate().unwrap();
    let mut p = Prepared::with_capacity(64);
    p.load(&msg, &["j0".to_string(), "j1".to_string()]).unwrap();
    p
}

#[test]
fn now_checks_the_start_and_follows_to_the_end() {
    let slots = vec![prepared(1, [0.1, 0.0], [0.5, -0.3], 1.0, TimeProfile::Quintic, StartPolicy::Now)];
    let mut it = interp([0.0, 0.0]);
    assert!(matches!(it.offer(0, &slots, 0.0, 0.0), Err(Rejection::StartMismatch { joint: 0, .. })));
    let mut it = interp([0.1, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    let mut finished = None;
    let mut released = vec![];
    for k in 0..=1100 {
        let (sp, tr) = it.sample(k as f64 * DT, &slots);
        if k == 500 {
            assert_eq!(sp.motion, Motion::Following);
            assert!((sp.q[0] - 0.3).abs() < 1e-9, "midpoint of a symmetric quintic: {}", sp.q[0]);
        }
        finished = finished.or(tr.finished);
        released.extend_from_slice(tr.released.as_slice());
    }
    assert_eq!(finished, Some(1));
    assert_eq!(released, vec![0]);
    let last = it.last();
    assert_eq!(last.motion, Motion::Idle);
    assert!((last.q[0] - 0.5).abs() < 1e-12 && (last.q[1] + 0.3).abs() < 1e-12);
    // While one runs, another "now" is refused.
    let slots2 = vec![
        prepared(2, [0.5, -0.3], [0.0, 0.0], 1.0, TimeProfile::Quintic, StartPolicy::Now),
        prepared(3, [0.5, -0.3], [0.1, 0.0], 1.0, TimeProfile::Quintic, StartPolicy::Now),
    ];
    it.offer(0, &slots2, 2.0, 0.0).unwrap();
    it.sample(2.1, &slots2);
    assert_eq!(it.offer(1, &slots2, 2.1, 0.0), Err(Rejection::Busy));
}

#[test]
fn queued_starts_exactly_at_the_end_without_a_jump() {
    // Linear timing: both pieces move at constant speed through the joint, so continuity of
    // velocity at the switch is a real test.
    let slots = vec![
        prepared(1, [0.0, 0.0], [0.4, 0.2], 1.0, TimeProfile::Linear, StartPolicy::Now),
        prepared(2, [0.4, 0.2], [0.8, 0.4], 1.0, TimeProfile::Linear, StartPolicy::Queued),
        prepared(3, [0.4, 0.2], [0.8, 0.4], 2.0, TimeProfile::Linear, StartPolicy::Queued),
    ];
    let mut it = interp([0.0, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    it.sample(0.2, &slots);
    // Half the speed at the start: refused.
    assert!(matches!(it.offer(2, &slots, 0.2, 0.0), Err(Rejection::VelocityMismatch { .. })));
    it.offer(1, &slots, 0.2, 0.0).unwrap();
    let mut prev = it.last().q;
    let mut prev_step: Option<f64> = None;
    let mut max_second_difference = 0.0f64;
    let mut started = None;
    // Up to just before the end: a linear profile stops abruptly at its very end, by design.
    for k in 201..=1990 {
        let (sp, tr) = it.sample(k as f64 * DT, &slots);
        started = started.or(tr.started);
        let step = sp.q[0] - prev[0];
        if let Some(p) = prev_step {
            max_second_difference = max_second_difference.max((step - p).abs());
        }
        prev_step = Some(step);
        prev = sp.q;
    }
    assert_eq!(started, Some(2));
    // A jump in position or velocity at the switch would show as a large second difference;
    // the splines' own acceleration (a few rad/s²) gives ~1e-6 per cycle².
    assert!(max_second_difference < 1e-5, "second difference {max_second_difference}");
    for k in 1991..=2100 {
        it.sample(k as f64 * DT, &slots);
    }
    assert!((it.last().q[0] - 0.8).abs() < 1e-12);
}

#[test]
fn blended_replacement_keeps_position_and_velocity_continuous() {
    let slots = vec![
        prepared(1, [0.0, 0.0], [1.0, 0.5], 2.0, TimeProfile::Linear, StartPolicy::Now),
        // A different plan from a nearby point, heading elsewhere.
        prepared(2, [0.52, 0.24], [0.0, 1.0], 2.0, TimeProfile::Quintic, StartPolicy::Blend { blend_s: 0.3 }),
    ];
    let mut it = interp([0.0, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    let mut prev = it.sample(0.0, &slots).0;
    let (mut max_dq, mut max_dv) = (0.0f64, 0.0f64);
    let mut dv_normal = 0.0f64;
    let mut saw_blend = false;
    for k in 1..=3000 {
        let t = k as f64 * DT;
        if k == 1000 {
            it.offer(1, &slots, t, 0.0).unwrap();
        }
        let (sp, _) = it.sample(t, &slots);
        saw_blend |= sp.motion == Motion::Blending;
        let dq = (sp.q[0] - prev.q[0]).abs().max((sp.q[1] - prev.q[1]).abs());
        let dv = (sp.qd[0] - prev.qd[0]).abs().max((sp.qd[1] - prev.qd[1]).abs());
        if (1000..1300).contains(&k) {
            max_dq = max_dq.max(dq);
            max_dv = max_dv.max(dv);
        } else if k > 1400 {
            dv_normal = dv_normal.max(dv);
        }
        prev = sp;
    }
    assert!(saw_blend);
    // Position: no step larger than the motion itself (< 2 rad/s · 1 ms).
    assert!(max_dq < 2e-3, "position jump {max_dq}");
    // Velocity changes by at most what a 0.3 s blend needs per cycle: bounded, no jump.
    assert!(max_dv < 0.05, "velocity jump {max_dv} per cycle during the blend");
    assert!(dv_normal < 0.05);
    let end = it.last();
    assert!((end.q[0] - 0.0).abs() < 1e-9 && (end.q[1] - 1.0).abs() < 1e-9, "ends on the new plan: {:?}", &end.q[..2]);
}

#[test]
fn a_blend_that_would_be_too_fast_is_refused() {
    let slots = vec![
        prepared(1, [0.0, 0.0], [1.0, 0.5], 2.0, TimeProfile::Linear, StartPolicy::Now),
        prepared(2, [1.5, 0.0], [0.0, 1.0], 2.0, TimeProfile::Quintic, StartPolicy::Blend { blend_s: 0.1 }),
    ];
    let mut it = interp([0.0, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    it.sample(0.5, &slots);
    assert!(matches!(it.offer(1, &slots, 0.5, 0.0), Err(Rejection::BlendTooFast { joint: 0, .. })));
}

#[test]
fn timed_start_waits_for_its_time() {
    let slots = vec![prepared(1, [0.0, 0.0], [0.2, 0.0], 0.5, TimeProfile::Quintic, StartPolicy::AtTime { time_ns: 0 })];
    let mut it = interp([0.0, 0.0]);
    assert_eq!(it.offer(0, &slots, 1.0, 0.5), Err(Rejection::StartTimePassed));
    it.offer(0, &slots, 1.0, 1.25).unwrap();
    let mut started_at = None;
    for k in 1000..2000 {
        let t = k as f64 * DT;
        let (sp, tr) = it.sample(t, &slots);
        if tr.started.is_some() {
            started_at = Some(t);
        }
        if t < 1.25 {
            assert_eq!(sp.motion, Motion::Idle);
        }
    }
    assert!((started_at.unwrap() - 1.25).abs() < DT * 0.5);
    assert!((it.last().q[0] - 0.2).abs() < 1e-12);
}

#[test]
fn controlled_stop_decelerates_to_rest_inside_the_limits() {
    // Heading for joint 0's upper limit (2.0) fast; stop 0.1 rad before it.
    let slots = vec![prepared(1, [1.0, 0.0], [2.0, 0.0], 0.55, TimeProfile::Linear, StartPolicy::Now)];
    let mut it = interp([1.0, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    let mut t = 0.0;
    while it.last().q[0] < 1.9 {
        t += DT;
        it.sample(t, &slots);
    }
    let v_at_stop = it.last().qd[0];
    assert!(v_at_stop > 1.7, "moving fast: {v_at_stop}");
    it.stop(t);
    let mut released = vec![];
    let mut max_q = 0.0f64;
    for _ in 0..2000 {
        t += DT;
        let (sp, tr) = it.sample(t, &slots);
        released.extend_from_slice(tr.released.as_slice());
        max_q = max_q.max(sp.q[0]);
    }
    assert!(max_q <= 2.0 + 1e-9, "overshot the limit: {max_q}");
    assert_eq!(it.last().motion, Motion::Idle);
    assert_eq!(it.last().qd[0], 0.0);
    assert_eq!(released, vec![0]);
    // While stopping, nothing new is taken.
    it.stop(t);
    assert_eq!(it.offer(0, &slots, t, 0.0), Err(Rejection::NotReady));
}

#[test]
fn installed_limit_check_is_exact_and_agrees_with_the_planners_timing() {
    use shared::spline::min_duration;
    // A wiggly 2-joint cubic.
    let ctrl: Vec<f64> = (0..14)
        .flat_map(|i| {
            let u = i as f64 * 0.7;
            [0.8 * u.sin(), 0.5 * (1.3 * u).cos()]
        })
        .collect();
    let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 14), ctrl).unwrap();
    let vmax = [1.0, 0.7];
    for profile in [TimeProfile::Linear, TimeProfile::Quintic, TimeProfile::Trapezoid { blend_fraction: 0.15 }] {
        let t = min_duration(&sp, profile, &vmax, &[f64::INFINITY; 2]).unwrap();
        let load = |duration: f64| {
            let mut msg = Trajectory::boxed();
            msg.fill(&sp, &["j0", "j1"], TimeScaling::new(profile, duration).unwrap(), StartPolicy::Now).unwrap();
            let mut p = Prepared::with_capacity(64);
            p.load(&msg, &["j0".to_string(), "j1".to_string()]).unwrap();
            (msg, p)
        };
        let lim = |lo: f64, hi: f64, v: f64| JointLimits {
            lower: lo,
            upper: hi,
            velocity: v,
            acceleration: f64::INFINITY,
            effort: f64::INFINITY,
        };
        let wide = [lim(-5.0, 5.0, vmax[0]), lim(-5.0, 5.0, vmax[1])];
        let (msg, p) = load(t);
        p.check_limits(&wide).unwrap_or_else(|e| panic!("{profile:?}: timed by the planner yet rejected: {e}"));
        msg.check_limits(&wide).unwrap();
        let (msg, p) = load(t * 0.99);
        assert!(p.check_limits(&wide).is_err() && msg.check_limits(&wide).is_err(), "{profile:?}: 1 % too fast accepted");
        // Positions: exact extremes, not the control polygon's.
        let mut peak = f64::NEG_INFINITY;
        let mut out = [0.0; 2];
        for k in 0..=100_000 {
            sp.position(k as f64 / 100_000.0, &mut out);
            peak = peak.max(out[0]);
        }
        let (_, p) = load(t);
        assert!(
            p.check_limits(&[lim(-5.0, peak + 1e-6, 10.0), lim(-5.0, 5.0, 10.0)]).is_ok(),
            "{profile:?}: a limit just above the true peak"
        );
        assert!(
            p.check_limits(&[lim(-5.0, peak - 1e-6, 10.0), lim(-5.0, 5.0, 10.0)]).is_err(),
            "{profile:?}: a limit just below the true peak"
        );
    }
}

#[test]
fn a_deep_queue_chains_its_moves_and_checks_each_against_the_one_before() {
    // Four pieces along a line, each from rest to rest in position order, timed linearly:
    // the set point must be continuous in position and velocity across all switches.
    let pts = [[0.0, 0.0], [0.4, 0.2], [0.8, 0.4], [1.2, 0.6], [1.6, 0.8]];
    let mut slots: Vec<Prepared> = (0..4)
        .map(|k| {
            let start = if k == 0 { StartPolicy::Now } else { StartPolicy::Queued };
            prepared(1 + k as u64, pts[k], pts[k + 1], 1.0, TimeProfile::Linear, start)
        })
        .collect();
    // Continues the running move, not the last queued one: refused once others are queued.
    slots.push(prepared(9, [0.4, 0.2], [0.8, 0.4], 1.0, TimeProfile::Linear, StartPolicy::Queued));
    // Continues the last queued one, but a full queue.
    slots.push(prepared(10, [1.6, 0.8], [1.2, 0.6], 1.0, TimeProfile::Linear, StartPolicy::Queued));
    let mut it = interp([0.0, 0.0]).with_queue_depth(3).unwrap();
    assert_eq!(it.queue_depth(), 3);
    assert_eq!(it.max_held(), 6);
    assert_eq!(it.offer(0, &slots, 0.0, 0.0), Ok(true));
    assert_eq!(it.offer(1, &slots, 0.0, 0.0), Ok(false));
    assert!(
        matches!(it.offer(4, &slots, 0.0, 0.0), Err(Rejection::StartMismatch { joint: 0, .. })),
        "checked against move 2's end"
    );
    assert_eq!(it.offer(2, &slots, 0.0, 0.0), Ok(false));
    assert_eq!(it.offer(3, &slots, 0.0, 0.0), Ok(false));
    assert_eq!(it.queued(), 3);
    assert_eq!(it.offer(5, &slots, 0.0, 0.0), Err(Rejection::QueueFull { waiting: 3, depth: 3 }));
    let mut starts = vec![];
    let (mut q, mut worst) = (vec![], 0.0f64);
    for k in 1..=4100 {
        let t = k as f64 * DT;
        let (sp, tr) = it.sample(t, &slots);
        if let Some(id) = tr.started {
            starts.push((id, k, tr.started_slot));
        }
        if k % 1000 == 0 && k <= 4000 {
            // On the chain t0_k = t0_{k-1} + T: exactly at the joints at t = 1, 2, 3, 4 s.
            assert!((sp.q[0] - pts[k / 1000][0]).abs() < 1e-9, "t = {t}: {}", sp.q[0]);
        }
        if t < 3.99 {
            q.push(sp.q[0]);
        }
    }
    for w in q.windows(3) {
        worst = worst.max((w[2] - 2.0 * w[1] + w[0]).abs());
    }
    // Each starts in the cycle its predecessor ends (t = 1, 2, 3 s; ±1 cycle of rounding).
    assert_eq!(starts.iter().map(|s| s.0).collect::<Vec<_>>(), vec![2, 3, 4]);
    for (i, &(_, k, slot)) in starts.iter().enumerate() {
        assert!((k as i64 - 1000 * (i as i64 + 1)).abs() <= 1, "{starts:?}");
        assert_eq!(slot, Some(i + 1));
    }
    // A jump in position or velocity at a switch would show as a large second difference;
    // the pieces' own acceleration gives ~1e-6 per cycle².
    assert!(worst < 1e-5, "second difference {worst}");
    assert!((it.last().q[0] - 1.6).abs() < 1e-12 && !it.busy());
}

#[test]
fn a_stop_and_a_blend_list_what_they_drop_once() {
    let slots = vec![
        prepared(1, [0.0, 0.0], [0.4, 0.2], 1.0, TimeProfile::Linear, StartPolicy::Now),
        prepared(2, [0.4, 0.2], [0.8, 0.4], 1.0, TimeProfile::Linear, StartPolicy::Queued),
        prepared(3, [0.8, 0.4], [1.2, 0.6], 1.0, TimeProfile::Linear, StartPolicy::Queued),
        // From near where move 1 is at 0.5 s.
        prepared(4, [0.2, 0.1], [0.0, 0.5], 2.0, TimeProfile::Quintic, StartPolicy::Blend { blend_s: 0.5 }),
    ];
    let mut it = interp([0.0, 0.0]);
    for s in 0..3 {
        it.offer(s, &slots, 0.0, 0.0).unwrap();
    }
    it.sample(0.5, &slots);
    assert!(it.take_dropped().as_slice().is_empty());
    // The blend replaces the running move (blended out: started) and empties the queue.
    assert_eq!(it.offer(3, &slots, 0.5, 0.0), Ok(true));
    assert_eq!(it.take_dropped().as_slice(), &[(0, true), (1, false), (2, false)]);
    assert!(it.take_dropped().as_slice().is_empty(), "listed once");
    assert_eq!(it.queued(), 0);
    let (_, tr) = it.sample(0.6, &slots);
    assert_eq!(tr.released.as_slice(), &[1, 2]);
    // A stop during the blend lists the blend's target; the blended-out move was listed.
    it.stop(0.7);
    assert_eq!(it.take_dropped().as_slice(), &[(3, true)]);
    let mut released: Vec<usize> = vec![];
    for k in 0..3000 {
        let (_, tr) = it.sample(0.7 + k as f64 * DT, &slots);
        released.extend_from_slice(tr.released.as_slice());
    }
    released.sort();
    assert_eq!(released, vec![0, 3]);
    // A timed start waits alone.
    let timed = vec![
        prepared(5, [0.0, 0.0], [0.4, 0.2], 1.0, TimeProfile::Linear, StartPolicy::Now),
        prepared(6, [0.4, 0.2], [0.8, 0.4], 1.0, TimeProfile::Linear, StartPolicy::Queued),
        prepared(7, [0.0, 0.0], [0.4, 0.2], 1.0, TimeProfile::Linear, StartPolicy::AtTime { time_ns: 0 }),
    ];
    let mut it = interp([0.0, 0.0]);
    it.offer(0, &timed, 0.0, 0.0).unwrap();
    it.offer(1, &timed, 0.0, 0.0).unwrap();
    assert_eq!(it.offer(2, &timed, 0.0, 5.0), Err(Rejection::QueueFull { waiting: 1, depth: 16 }));
}

#[test]
fn queue_depth_is_bounded_by_the_fixed_capacity() {
    use executor::interpolator::{MAX_QUEUE_DEPTH, QueueDepthError};
    assert_eq!(interp([0.0; 2]).with_queue_depth(0).unwrap_err(), QueueDepthError(0));
    let e = interp([0.0; 2]).with_queue_depth(MAX_QUEUE_DEPTH + 1).unwrap_err();
    assert_eq!(e.to_string(), format!("queue depth {} must be within 1..={MAX_QUEUE_DEPTH}", MAX_QUEUE_DEPTH + 1));
    // The deepest queue holds exactly its depth.
    let n = MAX_QUEUE_DEPTH + 2;
    let slots: Vec<Prepared> = (0..n)
        .map(|k| {
            let (a, b) = if k.is_multiple_of(2) { ([0.0, 0.0], [0.1, 0.0]) } else { ([0.1, 0.0], [0.0, 0.0]) };
            prepared(k as u64 + 1, a, b, 0.5, TimeProfile::Quintic, if k == 0 { StartPolicy::Now } else { StartPolicy::Queued })
        })
        .collect();
    let mut it = interp([0.0; 2]).with_queue_depth(MAX_QUEUE_DEPTH).unwrap();
    for k in 0..n - 1 {
        it.offer(k, &slots, 0.0, 0.0).unwrap();
    }
    assert_eq!(it.offer(n - 1, &slots, 0.0, 0.0), Err(Rejection::QueueFull { waiting: MAX_QUEUE_DEPTH, depth: MAX_QUEUE_DEPTH }));
    it.stop(0.0);
    assert_eq!(it.take_dropped().as_slice().len(), MAX_QUEUE_DEPTH + 1);
    let (_, tr) = it.sample(0.001, &slots);
    assert_eq!(tr.released.as_slice().len(), MAX_QUEUE_DEPTH + 1);
}

#[test]
fn installed_check_refuses_what_breaks_an_acceleration_limit_and_accepts_the_planners_timing() {
    use shared::msg::{ExecutorEvent, LimitKind};
    use shared::spline::{Quantity, min_duration_detail};
    let ctrl: Vec<f64> = (0..14)
        .flat_map(|i| {
            let u = i as f64 * 0.7;
            [0.8 * u.sin(), 0.5 * (1.3 * u).cos()]
        })
        .collect();
    let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 14), ctrl).unwrap();
    let amax = [3.0, 2.0];
    let names = ["j0".to_string(), "j1".to_string()];
    let lim = |a: f64| JointLimits { lower: -5.0, upper: 5.0, velocity: f64::INFINITY, acceleration: a, effort: f64::INFINITY };
    let limits = [lim(amax[0]), lim(amax[1])];
    for profile in [TimeProfile::Linear, TimeProfile::Quintic, TimeProfile::Trapezoid { blend_fraction: 0.15 }] {
        let md = min_duration_detail(&sp, profile, &[f64::INFINITY; 2], &amax).unwrap();
        assert!(matches!(md.set_by, Some((_, Quantity::Acceleration))), "{profile:?}: {md:?}");
        let load = |duration: f64| {
            let mut msg = Trajectory::boxed();
            msg.fill(&sp, &["j0", "j1"], TimeScaling::new(profile, duration).unwrap(), StartPolicy::Now).unwrap();
            let mut p = Prepared::with_capacity(64);
            p.load(&msg, &names).unwrap();
            (msg, p)
        };
        let (msg, p) = load(md.duration_s);
        p.check_limits(&limits).unwrap_or_else(|e| panic!("{profile:?}: timed by the planner yet rejected: {e}"));
        msg.check_limits(&limits).unwrap();
        let (msg, p) = load(md.duration_s * 0.99);
        for v in [p.check_limits(&limits).unwrap_err(), msg.check_limits(&limits).unwrap_err()] {
            assert_eq!(v.kind, LimitKind::Acceleration, "{profile:?}: {v}");
            assert_eq!(v.limit, amax[v.joint]);
            assert!(v.value > v.limit * 1.0001, "{profile:?}: {v}");
            let ev = ExecutorEvent {
                code: v.event_code(),
                joint: v.joint as u32,
                value: v.value,
                limit: v.limit,
                ..Default::default()
            };
            let text = ev.describe(&names);
            assert!(text.contains(&format!("'{}'", names[v.joint])) && text.contains("acceleration limit"), "{text}");
        }
        // Without acceleration limits the same trajectory passes, as before.
        assert!(p.check_limits(&[lim(f64::INFINITY), lim(f64::INFINITY)]).is_ok());
    }
}
