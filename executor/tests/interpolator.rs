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

/// Issue 12, item 4: an old move at +0.9·limit and a new one at −0.9·limit, blended over
/// 0.6 s, was accepted (the old bound 1.875·|Δq|/B + max speed read 1.71 < 1.9 rad/s) and
/// commanded 3.9 rad/s. The blended command's speed, computed here in closed form (both moves
/// linear in time: q̇ constant), peaks far above the limit; the blend is refused with a speed
/// the command reaches. The same pair at ±0.2·limit over 0.6 s is accepted, and its sampled
/// command stays within the limit.
#[test]
fn a_blend_reversing_the_motion_is_refused_with_the_speed_it_would_reach() {
    let lim = vec![JointLimits { lower: -5.0, upper: 5.0, velocity: 1.9, acceleration: f64::INFINITY, effort: f64::INFINITY }; 2];
    for (frac, accept) in [(0.9, false), (0.2, true)] {
        let v = frac * 1.9;
        let slots = vec![
            line(1, [0.0, 0.0], [2.0 * v, 0.0], 2.0, StartPolicy::Now),
            line(2, [0.5 * v, 0.0], [0.5 * v - 2.0 * v, 0.0], 2.0, StartPolicy::Blend { blend_s: 0.6 }),
        ];
        let mut it = Interpolator::new(&[0.0, 0.0], &lim, StartTolerances { position: 1e-3, velocity: 1e-3 }, 5.0);
        it.offer(0, &slots, 0.0, 0.0).unwrap();
        for k in 0..=500 {
            it.sample(k as f64 * DT, &slots);
        }
        // Closed form: v(u) = (1 − β)v + β(−v) + β'(u)·d(u), d(u) = −2v·u (the moves meet at u = 0).
        let b = 0.6;
        let peak = (0..=60_000)
            .map(|i| {
                let x = i as f64 / 60_000.0;
                let beta = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
                let dbeta = 30.0 * x * x * (1.0 - x) * (1.0 - x) / b;
                ((1.0 - 2.0 * beta) * v + dbeta * (-2.0 * v * x * b)).abs()
            })
            .fold(0.0, f64::max);
        let r = it.offer(1, &slots, 0.5, 0.0);
        if accept {
            assert_eq!(r, Ok(true), "peak {peak}");
            let mut worst = 0.0f64;
            for i in 0..=6000 {
                let (sp, _) = it.sample(0.5 + i as f64 * 1e-4, &slots);
                worst = worst.max(sp.qd[0].abs());
            }
            assert!((worst - peak).abs() < 1e-3, "sampled {worst} vs closed form {peak}");
            assert!(worst <= 1.9, "{worst}");
        } else {
            assert!(peak > 3.5, "closed-form peak {peak}");
            let Err(Rejection::BlendTooFast { joint: 0, speed, limit }) = r else { panic!("{r:?} (peak {peak})") };
            assert_eq!(limit, 1.9);
            // A value the command reaches: above the limit, not above the peak.
            assert!(speed > 1.9 && speed <= peak * (1.0 + 1e-9), "reported {speed}, peak {peak}");
        }
    }
}

/// A straight line from `a` to `b` at constant speed (degree 1, linear in time).
fn line(id: u64, a: [f64; 2], b: [f64; 2], t: f64, start: StartPolicy) -> Prepared {
    let sp = BSpline::new(1, 2, vec![0.0, 0.0, 1.0, 1.0], vec![a[0], a[1], b[0], b[1]]).unwrap();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &["j0", "j1"], TimeScaling::new(TimeProfile::Linear, t).unwrap(), start).unwrap();
    msg.header.trajectory_id = id;
    msg.validate().unwrap();
    let mut p = Prepared::with_capacity(64);
    p.load(&msg, &["j0".to_string(), "j1".to_string()]).unwrap();
    p
}

/// Replacing a blend in progress would jump from the mixture to the trajectory being blended
/// into: refused, naming the time left.
#[test]
fn a_blend_during_a_blend_is_refused() {
    let slots = vec![
        prepared(1, [0.0, 0.0], [1.0, 0.5], 2.0, TimeProfile::Linear, StartPolicy::Now),
        prepared(2, [0.5, 0.25], [0.0, 1.0], 2.0, TimeProfile::Quintic, StartPolicy::Blend { blend_s: 0.5 }),
        prepared(3, [0.5, 0.25], [1.0, 1.0], 2.0, TimeProfile::Quintic, StartPolicy::Blend { blend_s: 0.5 }),
    ];
    let mut it = interp([0.0, 0.0]);
    it.offer(0, &slots, 0.0, 0.0).unwrap();
    it.sample(1.0, &slots);
    assert_eq!(it.offer(1, &slots, 1.0, 0.0), Ok(true));
    it.sample(1.2, &slots);
    let r = it.offer(2, &slots, 1.2, 0.0);
    let Err(Rejection::Blending { remaining_s }) = r else { panic!("{r:?}") };
    assert!((remaining_s - 0.3).abs() < 1e-9, "{remaining_s}");
}

/// A random joint trajectory within `lim` (degree 3–5, 5–9 control points, any profile),
/// from `start`, timed by the planner's bound (`min_duration`) times 1–1.6.
fn random_move(
    rng: &mut rand_xoshiro::Xoshiro256PlusPlus,
    id: u64,
    start: [f64; 2],
    lim: &[JointLimits],
    blend: Option<f64>,
) -> (Prepared, Box<Trajectory>) {
    use rand::RngExt;
    let p = rng.random_range(3..=5usize);
    let nc = rng.random_range(p + 2..=p + 6);
    let mut ctrl = vec![0.0; 2 * nc];
    let mut q = start;
    for i in 0..nc {
        if i > 0 {
            for (j, qj) in q.iter_mut().enumerate() {
                *qj = (*qj + rng.random_range(-0.6..0.6)).clamp(lim[j].lower + 0.1, lim[j].upper - 0.1);
            }
        }
        ctrl[2 * i..2 * i + 2].copy_from_slice(&q);
    }
    let sp = BSpline::new(p, 2, BSpline::uniform_knots(p, nc), ctrl).unwrap();
    let profile = match rng.random_range(0..3) {
        0 => TimeProfile::Linear,
        1 => TimeProfile::Quintic,
        _ => TimeProfile::Trapezoid { blend_fraction: rng.random_range(0.1..0.5) },
    };
    let vel: Vec<f64> = lim.iter().map(|l| l.velocity).collect();
    let acc: Vec<f64> = lim.iter().map(|l| l.acceleration).collect();
    let t = shared::spline::min_duration(&sp, profile, &vel, &acc).unwrap().max(0.05) * rng.random_range(1.0..1.6);
    let start_policy = blend.map_or(StartPolicy::Now, |b| StartPolicy::Blend { blend_s: b });
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &["j0", "j1"], TimeScaling::new(profile, t).unwrap(), start_policy).unwrap();
    msg.header.trajectory_id = id;
    msg.validate().unwrap();
    msg.check_limits(lim).unwrap();
    let mut prep = Prepared::with_capacity(64);
    prep.load(&msg, &["j0".to_string(), "j1".to_string()]).unwrap();
    prep.check_limits(lim).unwrap();
    (prep, msg)
}

/// q, q̇, q̈ of `msg` started at `t0`, as the interpolator runs it: clamped to its end, at rest
/// after it.
fn reference(msg: &Trajectory, t0: f64, t: f64) -> [[f64; 2]; 3] {
    let tt = msg.duration_s;
    let mut out = [0.0; 6];
    msg.evaluate_t((t - t0).clamp(0.0, tt), 2, &mut out);
    if t - t0 >= tt {
        out[2..].fill(0.0);
    }
    [[out[0], out[1]], [out[2], out[3]], [out[4], out[5]]]
}

/// The blend check against dense samples (independent of its bound). Random pairs of moves
/// within random limits, the new one starting near where the old one is (or anywhere near),
/// blended over 0.05–1 s at a random time (before or after the old one ends):
/// - accepted: the command `Interpolator::sample` gives, at 4000 instants over the blend,
///   stays within every speed and acceleration limit, and equals the closed-form blend of the
///   two moves (evaluated from the messages) — the reference below;
/// - refused: the closed-form blend, at 20000 instants, reaches within the stated margin of
///   the limit it was refused for (speed within 2 %, acceleration within 10 %: the bound's
///   slack once the pieces are halved to its depth or budget).
#[test]
fn accepted_blends_stay_within_the_limits_and_refused_ones_reach_them() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(12);
    let (mut accepted, mut fast, mut hard) = (0, 0, 0);
    let (mut worst_fast, mut worst_hard) = (f64::INFINITY, f64::INFINITY);
    for case in 0..600 {
        let lim: Vec<JointLimits> = (0..2)
            .map(|_| JointLimits {
                lower: -2.0,
                upper: 2.0,
                velocity: rng.random_range(0.8..3.0),
                acceleration: if rng.random_bool(0.2) { f64::INFINITY } else { rng.random_range(3.0..30.0) },
                effort: f64::INFINITY,
            })
            .collect();
        let q0 = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let (old, old_msg) = random_move(&mut rng, 1, q0, &lim, None);
        let t_s = (rng.random_range(0.0..1.2) * old_msg.duration_s / DT).round() * DT;
        let at = reference(&old_msg, 0.0, t_s)[0];
        let off = if rng.random_bool(0.5) { 0.0 } else { rng.random_range(-0.3..0.3) };
        let b = rng.random_range(0.05..1.0);
        let start = [(at[0] + off).clamp(-1.8, 1.8), (at[1] - off).clamp(-1.8, 1.8)];
        let (new, new_msg) = random_move(&mut rng, 2, start, &lim, Some(b));
        let slots = vec![old, new];
        let mut it = Interpolator::new(&q0, &lim, StartTolerances { position: 1e-3, velocity: 1e-3 }, 5.0);
        it.offer(0, &slots, 0.0, 0.0).unwrap_or_else(|e| panic!("case {case}: {e:?}"));
        let mut k = 0;
        while (k as f64) * DT < t_s - 1e-12 {
            it.sample(k as f64 * DT, &slots);
            k += 1;
        }
        // The closed-form blended command at t_s + u.
        let blended = |u: f64| -> [[f64; 2]; 2] {
            let t = t_s + u;
            let [qo, vo, ao] = reference(&old_msg, 0.0, t);
            let [qn, vn, an] = reference(&new_msg, t_s, t);
            let x = u / b;
            let beta = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
            let b1 = 30.0 * x * x * (1.0 - x) * (1.0 - x) / b;
            let b2 = (60.0 * x - 180.0 * x * x + 120.0 * x.powi(3)) / (b * b);
            let mut r = [[0.0; 2]; 2];
            for j in 0..2 {
                let (d, e) = (qn[j] - qo[j], vn[j] - vo[j]);
                r[0][j] = (1.0 - beta) * vo[j] + beta * vn[j] + b1 * d;
                r[1][j] = (1.0 - beta) * ao[j] + beta * an[j] + 2.0 * b1 * e + b2 * d;
            }
            r
        };
        match it.offer(1, &slots, t_s, 0.0) {
            Ok(true) => {
                accepted += 1;
                for i in 0..4000 {
                    let u = b * i as f64 / 4000.0;
                    let (sp, _) = it.sample(t_s + u, &slots);
                    let r = blended(u);
                    for j in 0..2 {
                        let (v, a) = (sp.qd[j], sp.qdd[j]);
                        assert!(
                            v.abs() <= lim[j].velocity * (1.0 + 1e-9),
                            "case {case}: joint {j} at {u}: {v} > {}",
                            lim[j].velocity
                        );
                        assert!(a.abs() <= lim[j].acceleration * (1.0 + 1e-9), "case {case}: joint {j} at {u}: q̈ {a}");
                        assert!((v - r[0][j]).abs() < 1e-9 * (1.0 + v.abs()), "case {case}: sample {v} vs reference {}", r[0][j]);
                        assert!((a - r[1][j]).abs() < 1e-7 * (1.0 + a.abs()), "case {case}: sample {a} vs reference {}", r[1][j]);
                    }
                }
            }
            Err(Rejection::BlendTooFast { joint, speed, limit }) => {
                fast += 1;
                let peak = (0..=20_000).map(|i| blended(b * i as f64 / 20_000.0)[0][joint].abs()).fold(0.0, f64::max);
                assert!(speed >= peak * (1.0 - 1e-9) || speed > limit, "case {case}: reported {speed}, peak {peak}");
                worst_fast = worst_fast.min(peak / limit);
                assert!(
                    peak >= limit * 0.98,
                    "case {case}: refused at speed bound {speed}, but the blend peaks at {peak} (limit {limit})"
                );
            }
            Err(Rejection::BlendTooHard { joint, acceleration, limit }) => {
                hard += 1;
                let peak = (0..=20_000).map(|i| blended(b * i as f64 / 20_000.0)[1][joint].abs()).fold(0.0, f64::max);
                worst_hard = worst_hard.min(peak / limit);
                assert!(
                    peak >= limit * 0.90,
                    "case {case}: refused at acceleration bound {acceleration}, but the blend peaks at {peak} (limit {limit})"
                );
            }
            other => panic!("case {case}: {other:?}"),
        }
    }
    eprintln!(
        "accepted {accepted}, too fast {fast}, too hard {hard}; least peak/limit refused: speed {worst_fast:.4}, acceleration {worst_hard:.4}"
    );
    assert!(accepted >= 60 && fast >= 25 && hard >= 30, "accepted {accepted}, too fast {fast}, too hard {hard}");
}
