//! `planner::p2p::timing` against independent references, on UR5 (base_link → tool0) and
//! iiwa7 (iiwa_link_0 → iiwa_link_ee) with the URDF speed limits and stated accelerations:
//! - the executor's rule: every trajectory goes through the wire message (`validate`) and
//!   `ControlTable::check_within` with the executor's slack — the check `Prepared::check_limits`
//!   runs — and through the JSON file `planner send` reads;
//! - finite differences of dense samples of q(t) (central first and second differences are
//!   averages of q̇ and q̈, so they must stay within the limits), with a planted fault (the
//!   same spline run 10 % faster) that both references must catch;
//! - on-path methods: every sample on the polyline (ℓ2 distance ≤ 1e-9); blended: every
//!   sample within the stated ∞-norm deviation (golden-section distance to each segment), and
//!   every waypoint passed within it;
//! - analytic trapezoid times for straight lines; rest at both ends; the errors name what
//!   failed; a collision in a blend falls back to stopping at the corners.
//!
//! The comparison table: `cargo test --release -p planner --test p2p_timing -- --ignored
//! --nocapture comparison_table`.

use std::path::Path;
use std::time::Instant;

use planner::p2p::CollisionCheck;
use planner::p2p::timing::{CheckedOutcome, OffPathKind, Timed, TimingError, TimingMethod, time_path, time_path_checked};
use planner::trajectory::JointTrajectory;
use shared::kinematics::{JointLimits, RobotModel};
use shared::msg::{MAX_CTRL, Trajectory, TrajectoryFile};
use shared::spline::{ControlTable, Quantity};

const DEG: f64 = std::f64::consts::PI / 180.0;

struct Robot {
    name: &'static str,
    names: Vec<String>,
    limits: Vec<JointLimits>,
}

/// The chain's limits from the URDF, with acceleration `acc` (rad/s²) on every joint (the
/// URDFs carry none; a cell sets them with `max_joint_acceleration`).
fn robot(file: &'static str, base: &str, tip: &str, acc: f64) -> Robot {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("robots").join(file);
    let model = RobotModel::from_urdf_file(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
    let chain = model.chain(base, tip).unwrap();
    let names = chain.joints().iter().map(|j| j.name.clone()).collect();
    let limits = chain.limits().map(|l| JointLimits { acceleration: acc, ..*l }).collect();
    Robot { name: file, names, limits }
}

fn ur5() -> Robot {
    robot("ur5.urdf", "base_link", "tool0", 10.0)
}

fn iiwa7() -> Robot {
    robot("iiwa7.urdf", "iiwa_link_0", "iiwa_link_ee", 5.0)
}

/// The executor's check: wire message, `validate`, the table `Prepared` loads, its limits
/// with the executor's slack (1e-12 rad, 1e-9 relative).
fn executor_check(t: &JointTrajectory, limits: &[JointLimits]) -> Result<(), String> {
    let mut msg = Trajectory::boxed();
    t.write_wire(&mut msg).map_err(|e| format!("wire: {e:?}"))?;
    msg.validate().map_err(|e| format!("validate: {e}"))?;
    let (p, n, nc) = (msg.degree as usize, msg.n_joints as usize, msg.n_ctrl as usize);
    let mut table = ControlTable::with_capacity(nc, n);
    table.load(p, &msg.knots[..nc + p + 1], nc, n, |j| &msg.ctrl[j][..nc]).map_err(|e| e.to_string())?;
    let lo: Vec<f64> = limits.iter().map(|l| l.lower - 1e-12).collect();
    let hi: Vec<f64> = limits.iter().map(|l| l.upper + 1e-12).collect();
    let v: Vec<f64> = limits.iter().map(|l| l.velocity * (1.0 + 1e-9)).collect();
    let a: Vec<f64> = limits.iter().map(|l| l.acceleration * (1.0 + 1e-9)).collect();
    let timing = msg.timing();
    table.check_within(timing.profile, timing.duration_s, &lo, &hi, &v, &a).map_err(|(j, q, value, limit)| {
        format!(
            "joint {j}: {} {value} beyond {limit}",
            match q {
                Quantity::Position => "position",
                Quantity::Speed => "speed",
                Quantity::Acceleration => "acceleration",
            }
        )
    })
}

/// Finite differences of q(t) at step h over the whole trajectory: the worst ratio of
/// |Δq/2h| to the speed limit and of |Δ²q/h²| to the acceleration limit, and the worst
/// position excess.
fn fd_ratios(t: &JointTrajectory, limits: &[JointLimits], h: f64) -> (f64, f64, f64) {
    let tt = t.duration_s();
    let q = |time: f64| t.q_at((time / tt).clamp(0.0, 1.0));
    let n = ((tt / h).ceil() as usize).max(2);
    let h = tt / n as f64;
    let (mut rv, mut ra, mut pos) = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    let mut prev = q(0.0);
    let mut cur = q(h);
    for k in 1..n {
        let next = q((k + 1) as f64 * h);
        for j in 0..limits.len() {
            rv = rv.max((next[j] - prev[j]).abs() / (2.0 * h) / limits[j].velocity);
            ra = ra.max((next[j] - 2.0 * cur[j] + prev[j]).abs() / (h * h) / limits[j].acceleration);
            pos = pos.max(cur[j] - limits[j].upper).max(limits[j].lower - cur[j]);
        }
        prev = cur;
        cur = next;
    }
    (rv, ra, pos)
}

fn dist2_to_segment(q: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let dd: f64 = d.iter().map(|x| x * x).sum();
    let lam =
        if dd > 0.0 { (q.iter().zip(a).zip(&d).map(|((q, a), d)| (q - a) * d).sum::<f64>() / dd).clamp(0.0, 1.0) } else { 0.0 };
    q.iter().zip(a).zip(&d).map(|((q, a), d)| (q - a - lam * d).powi(2)).sum::<f64>().sqrt()
}

/// ∞-norm distance from q to the segment a–b: golden section on the convex λ ↦ ‖q − a − λ(b − a)‖∞.
fn distinf_to_segment(q: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let f = |lam: f64| q.iter().zip(a).zip(b).map(|((q, a), b)| (q - a - lam * (b - a)).abs()).fold(0.0, f64::max);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..60 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) < f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
}

/// The ∞-norm distance from q to the polyline where it is ≤ `within`; else a number above
/// `within` (‖x‖∞ ≥ ‖x‖₂/√n rules out the segments far in ℓ2).
fn distinf_to_path(q: &[f64], path: &[Vec<f64>], within: f64) -> f64 {
    let n = (q.len() as f64).sqrt();
    let mut best = f64::INFINITY;
    for w in path.windows(2) {
        let lower = dist2_to_segment(q, &w[0], &w[1]) / n;
        best = best.min(if lower > within { lower } else { distinf_to_segment(q, &w[0], &w[1]) });
        if best <= 1e-12 {
            break;
        }
    }
    best
}

/// Samples of the trajectory at most `step` rad apart per joint (time step from the speed
/// limits).
fn dense(t: &JointTrajectory, limits: &[JointLimits], step: f64) -> Vec<Vec<f64>> {
    let vmax = limits.iter().map(|l| l.velocity).fold(0.0, f64::max);
    let n = ((t.duration_s() * vmax / step).ceil() as usize).max(2);
    (0..=n).map(|k| t.q_at(k as f64 / n as f64)).collect()
}

/// Every check of the module docs for one timed path.
fn verify(label: &str, path: &[Vec<f64>], r: &Robot, timed: &Timed, deviation: f64) {
    let t = &timed.trajectory;
    executor_check(t, &r.limits).unwrap_or_else(|e| panic!("{label}: the executor refuses it: {e}"));
    // Through the JSON file `planner send` reads.
    let json = serde_json::to_string(&t.to_file()).unwrap();
    let file: TrajectoryFile = serde_json::from_str(&json).unwrap();
    let back = JointTrajectory::from_file(&file).unwrap();
    assert_eq!(&back.spline, &t.spline, "{label}: file round trip");
    executor_check(&back, &r.limits).unwrap_or_else(|e| panic!("{label}: the executor refuses the file: {e}"));
    // Finite differences at 1 ms (and finer for short moves).
    let h = (t.duration_s() / 2000.0).min(1e-3);
    let (rv, ra, pos) = fd_ratios(t, &r.limits, h);
    assert!(rv <= 1.0 + 1e-6 && ra <= 1.0 + 1e-6 && pos <= 1e-12, "{label}: finite differences v {rv}, a {ra}, pos {pos}");
    // Ends: the path's end points, at rest.
    let (q0, q1) = (t.start_q(), t.end_q());
    let m = path.len() - 1;
    for j in 0..q0.len() {
        assert!((q0[j] - path[0][j]).abs() < 1e-12 && (q1[j] - path[m][j]).abs() < 1e-12, "{label}: end points");
    }
    let mut d = vec![0.0; 2 * q0.len()];
    for s in [0.0, 1.0] {
        t.spline.evaluate(s, 1, &mut d);
        assert!(d[q0.len()..].iter().all(|v| v.abs() < 1e-9), "{label}: not at rest at s = {s}: {d:?}");
    }
    assert!((timed.execution_time_s - t.duration_s()).abs() < 1e-12);
    // On the polyline (or within the deviation), and through (near) every waypoint.
    let samples = dense(t, &r.limits, 0.1 * DEG);
    let tol = if deviation > 0.0 { deviation * (1.0 + 1e-9) + 1e-12 } else { 1e-9 };
    for q in &samples {
        let dist = if deviation > 0.0 {
            distinf_to_path(q, path, tol)
        } else {
            path.windows(2).map(|w| dist2_to_segment(q, &w[0], &w[1])).fold(f64::INFINITY, f64::min)
        };
        assert!(dist <= tol, "{label}: sample {q:?} is {dist} from the path (allowed {tol})");
    }
    let sample_gap = 0.1 * DEG;
    for (k, w) in path.iter().enumerate() {
        let near =
            samples.iter().map(|q| q.iter().zip(w).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)).fold(f64::INFINITY, f64::min);
        assert!(near <= tol + sample_gap, "{label}: waypoint {k} missed by {near}");
    }
    assert!(timed.max_deviation_rad <= deviation * (1.0 + 1e-12), "{label}: stated deviation {}", timed.max_deviation_rad);
}

/// Straight line from a to b in `steps` equal pieces.
fn subdivided(a: &[f64], b: &[f64], steps: usize) -> Vec<Vec<f64>> {
    (0..=steps).map(|k| a.iter().zip(b).map(|(x, y)| x + (y - x) * k as f64 / steps as f64).collect()).collect()
}

/// A staircase as a grid search at 1° steps produces: alternately one step in joint `i` and
/// one in joint `j`, `n` times each, from `start`.
fn staircase(start: &[f64], i: usize, j: usize, n: usize) -> Vec<Vec<f64>> {
    let mut out = vec![start.to_vec()];
    let mut q = start.to_vec();
    for k in 0..2 * n {
        q[if k.is_multiple_of(2) { i } else { j }] += DEG;
        out.push(q.clone());
    }
    out
}

/// A search-like path at 1° steps: runs of 1–6 equal steps in a random direction of ±1° per
/// joint (some joints 0), `runs` runs, kept inside ±150°.
fn search_path(dof: usize, runs: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut q = vec![0.3; dof];
    let mut out = vec![q.clone()];
    for _ in 0..runs {
        let dir: Vec<f64> = (0..dof).map(|_| (next() % 3) as f64 - 1.0).collect();
        if dir.iter().all(|&d| d == 0.0) {
            continue;
        }
        for _ in 0..1 + next() % 6 {
            for j in 0..dof {
                q[j] = (q[j] + dir[j] * DEG).clamp(-150.0 * DEG, 150.0 * DEG);
            }
            out.push(q.clone());
        }
    }
    out
}

/// Long multi-joint moves: waypoints at ±120° per joint (inside both robots' limits).
fn long_path(dof: usize, points: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..points).map(|_| (0..dof).map(|_| (next() * 2.0 - 1.0) * 110.0 * DEG).collect()).collect()
}

/// Stop-to-stop time of a straight move: u ∈ [0, 1] with V = min v_j/|Δ_j|, A = min a_j/|Δ_j|.
fn trapezoid_time(a: &[f64], b: &[f64], limits: &[JointLimits]) -> f64 {
    let (mut vv, mut aa) = (f64::INFINITY, f64::INFINITY);
    for j in 0..a.len() {
        let d = (b[j] - a[j]).abs();
        if d > 0.0 {
            vv = vv.min(limits[j].velocity / d);
            aa = aa.min(limits[j].acceleration / d);
        }
    }
    if vv * vv >= aa { 2.0 / aa.sqrt() } else { 1.0 / vv + vv / aa }
}

const BLEND: TimingMethod = TimingMethod::Blended { max_deviation_rad: 0.5 * DEG };

#[test]
fn a_straight_line_takes_the_analytic_trapezoid_time_by_every_method() {
    for r in [ur5(), iiwa7()] {
        let n = r.limits.len();
        // A long move (cruise phase) and a short one (triangle).
        for scale in [1.0, 0.02] {
            let a: Vec<f64> = (0..n).map(|j| -0.5 * scale * (1.0 + j as f64 * 0.1)).collect();
            let b: Vec<f64> = (0..n).map(|j| 0.9 * scale * (1.0 - j as f64 * 0.13)).collect();
            let want = trapezoid_time(&a, &b, &r.limits);
            for method in [TimingMethod::SeedRule, TimingMethod::StopAtCorners, BLEND] {
                let path = vec![a.clone(), b.clone()];
                let timed = time_path(&path, &r.limits, &r.names, method).unwrap();
                let label = format!("{} line ×{scale} {method:?}", r.name);
                assert!((timed.execution_time_s - want).abs() <= 1e-9 * want, "{label}: {} vs {want}", timed.execution_time_s);
                // The pure rule: max_j |Δ_j|/v_j.
                let rule = (0..n).map(|j| (b[j] - a[j]).abs() / r.limits[j].velocity).fold(0.0, f64::max);
                assert!((timed.rule_time_s - rule).abs() < 1e-12);
                assert!(timed.off_path.is_empty());
                verify(&label, &path, &r, &timed, 0.0);
            }
        }
    }
}

#[test]
fn collinear_steps_merge_into_one_segment_but_the_seed_rule_stops_at_each() {
    let r = ur5();
    let a = vec![0.1, -0.4, 0.7, 0.0, 0.2, -0.3];
    let b = vec![1.1, -0.9, 1.2, 1.0, -0.3, 0.2];
    let path = subdivided(&a, &b, 57);
    let line = trapezoid_time(&a, &b, &r.limits);
    let stop = time_path(&path, &r.limits, &r.names, TimingMethod::StopAtCorners).unwrap();
    assert_eq!(stop.corners.len(), 2);
    assert!((stop.execution_time_s - line).abs() <= 1e-9 * line);
    verify("collinear stop", &path, &r, &stop, 0.0);
    let seed = time_path(&path, &r.limits, &r.names, TimingMethod::SeedRule).unwrap();
    let piece = trapezoid_time(&path[0], &path[1], &r.limits);
    assert_eq!(seed.corners.len(), 58);
    assert!((seed.execution_time_s - 57.0 * piece).abs() <= 1e-9 * seed.execution_time_s, "{}", seed.execution_time_s);
    // The pure rule is the line at full speed: ‖b − a‖∞ / v.
    assert!((seed.rule_time_s - 1.0 / std::f64::consts::PI).abs() < 1e-4);
    verify("collinear seed", &path, &r, &seed, 0.0);
}

#[test]
fn stopping_at_corners_is_the_sum_of_the_segment_trapezoids() {
    let r = iiwa7();
    let path = long_path(7, 6, 0x5eed);
    let want: f64 = path.windows(2).map(|w| trapezoid_time(&w[0], &w[1], &r.limits)).sum();
    for method in [TimingMethod::SeedRule, TimingMethod::StopAtCorners] {
        let timed = time_path(&path, &r.limits, &r.names, method).unwrap();
        assert!((timed.execution_time_s - want).abs() <= 1e-9 * want, "{method:?}: {} vs {want}", timed.execution_time_s);
        verify(&format!("iiwa long {method:?}"), &path, &r, &timed, 0.0);
    }
}

#[test]
fn blends_stay_within_the_deviation_are_faster_and_the_executor_accepts_them() {
    for r in [ur5(), iiwa7()] {
        let n = r.limits.len();
        let paths =
            [("staircase", staircase(&vec![0.2; n], 1, 2, 60)), ("search", search_path(n, 40, 7)), ("long", long_path(n, 6, 11))];
        for (what, path) in paths {
            for dev in [0.1 * DEG, 0.5 * DEG, 2.0 * DEG] {
                let label = format!("{} {what} δ = {:.1}°", r.name, dev / DEG);
                let stop = time_path(&path, &r.limits, &r.names, TimingMethod::StopAtCorners).unwrap();
                for method in
                    [TimingMethod::Blended { max_deviation_rad: dev }, TimingMethod::Shortcut { max_deviation_rad: dev }]
                {
                    let blend = time_path(&path, &r.limits, &r.names, method).unwrap();
                    let label = format!("{label} {method:?}");
                    assert!(blend.execution_time_s <= stop.execution_time_s, "{label}");
                    if blend.method != TimingMethod::StopAtCorners {
                        assert!(!blend.off_path.is_empty(), "{label}");
                    }
                    verify(&label, &path, &r, &blend, dev);
                }
            }
        }
    }
}

#[test]
fn blends_are_much_faster_than_stops_on_a_staircase() {
    let r = ur5();
    let path = staircase(&[0.0; 6], 0, 1, 100);
    let stop = time_path(&path, &r.limits, &r.names, TimingMethod::StopAtCorners).unwrap();
    let blend = time_path(&path, &r.limits, &r.names, BLEND).unwrap();
    assert!(blend.execution_time_s < 0.6 * stop.execution_time_s, "{} vs {}", blend.execution_time_s, stop.execution_time_s);
    // Shortcuts within 0.5° of a 1° staircase (its corners are exactly 0.5° from the
    // diagonal) are its diagonal: the straight line's time.
    let cut = time_path(&path, &r.limits, &r.names, TimingMethod::Shortcut { max_deviation_rad: 1.0 * DEG }).unwrap();
    let line = trapezoid_time(&path[0], path.last().unwrap(), &r.limits);
    assert_eq!(cut.corners.len(), 2, "{:?}", cut.corners.len());
    assert!((cut.execution_time_s - line).abs() <= 1e-9 * line, "{} vs {line}", cut.execution_time_s);
    verify("staircase shortcut", &path, &r, &cut, 1.0 * DEG);
}

#[test]
fn both_references_catch_a_trajectory_run_too_fast() {
    let r = ur5();
    let path = long_path(6, 4, 3);
    for method in [TimingMethod::StopAtCorners, BLEND] {
        let timed = time_path(&path, &r.limits, &r.names, method).unwrap();
        let mut fast = timed.trajectory.clone();
        fast.timing.duration_s *= 0.9;
        assert!(executor_check(&fast, &r.limits).is_err(), "{method:?}: executor rule missed the planted fault");
        let (rv, ra, _) = fd_ratios(&fast, &r.limits, 1e-3);
        assert!(rv > 1.05 || ra > 1.05, "{method:?}: finite differences missed it: {rv} {ra}");
    }
}

#[test]
fn the_off_path_samples_are_dense_enough_and_cover_each_blend() {
    let r = iiwa7();
    let path = search_path(7, 30, 99);
    let timed = time_path(&path, &r.limits, &r.names, BLEND).unwrap();
    assert!(!timed.off_path.is_empty());
    let step = 0.5 * DEG;
    let s = timed.samples_off_path(step);
    let mut k = 0;
    for o in &timed.off_path {
        // The interval's samples: from q(t0) to q(t1), consecutive ones ≤ step apart.
        let first = timed.q_at_time(o.t0_s);
        assert_eq!(s[k], first);
        let mut last = k;
        while last + 1 < s.len() && s[last] != timed.q_at_time(o.t1_s) {
            let gap = s[last].iter().zip(&s[last + 1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(gap <= step * (1.0 + 1e-9), "gap {gap}");
            last += 1;
        }
        k = last + 1;
        // Dense reference: nothing in the blend is farther than step/2 from a sample.
        for i in 0..=200 {
            let q = timed.q_at_time(o.t0_s + (o.t1_s - o.t0_s) * i as f64 / 200.0);
            let near =
                s.iter().map(|p| p.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)).fold(f64::INFINITY, f64::min);
            assert!(near <= 0.5 * step * (1.0 + 1e-6), "blend point {near} from the samples");
        }
    }
    assert_eq!(k, s.len());
}

/// A checker that calls every configuration off the polyline by more than `tol` a collision.
struct OffPolyline {
    path: Vec<Vec<f64>>,
    tol: f64,
    checks: u64,
}

impl CollisionCheck for OffPolyline {
    fn collides(&mut self, q: &[f64]) -> bool {
        self.checks += 1;
        distinf_to_path(q, &self.path, 1.0) > self.tol
    }
    fn checks(&self) -> u64 {
        self.checks
    }
}

#[test]
fn a_collision_inside_a_blend_falls_back_to_stopping_at_the_corners() {
    let r = ur5();
    let path = long_path(6, 5, 21);
    // Free everywhere: the blended trajectory is kept.
    let mut free = OffPolyline { path: path.clone(), tol: 1.0, checks: 0 };
    let (timed, outcome) = time_path_checked(&path, &r.limits, &r.names, BLEND, &mut free, 0.5 * DEG).unwrap();
    assert!(outcome.rejected.is_empty() && outcome.samples > 0 && outcome.samples as u64 == free.checks, "{outcome:?}");
    assert!(!timed.off_path.is_empty());
    assert_eq!(timed.method, BLEND);
    // Obstacles right next to the polyline: a blend hits one, and the fallback stays on it.
    let mut tight = OffPolyline { path: path.clone(), tol: 1e-4, checks: 0 };
    let (timed, outcome) = time_path_checked(&path, &r.limits, &r.names, BLEND, &mut tight, 0.5 * DEG).unwrap();
    let CheckedOutcome { rejected, .. } = outcome;
    assert_eq!(rejected.len(), 1);
    assert_eq!(rejected[0].0, BLEND);
    assert!(distinf_to_path(&rejected[0].1, &path, 1.0) > 1e-4);
    assert_eq!(timed.method, TimingMethod::StopAtCorners);
    verify("fallback", &path, &r, &timed, 0.0);
    // Shortcuts of a staircase (off its polyline by up to 0.5°): a checker that allows 1.21°
    // keeps them; one that allows nothing off the polyline sends them to blends, then stops.
    let stairs = staircase(&[0.0; 6], 0, 1, 30);
    let sc = TimingMethod::Shortcut { max_deviation_rad: 1.2 * DEG };
    let mut loose = OffPolyline { path: stairs.clone(), tol: 1.21 * DEG, checks: 0 };
    let (timed, outcome) = time_path_checked(&stairs, &r.limits, &r.names, sc, &mut loose, 0.5 * DEG).unwrap();
    assert!(outcome.rejected.is_empty(), "{:?}", outcome.rejected);
    assert_eq!(timed.method, sc);
    assert!(timed.off_path.iter().any(|o| matches!(o.kind, OffPathKind::Shortcut { .. })));
    let mut strict = OffPolyline { path: stairs.clone(), tol: 1e-6, checks: 0 };
    let (timed, outcome) = time_path_checked(&stairs, &r.limits, &r.names, sc, &mut strict, 0.5 * DEG).unwrap();
    let tried: Vec<TimingMethod> = outcome.rejected.iter().map(|r| r.0).collect();
    assert_eq!(tried, vec![sc, TimingMethod::Blended { max_deviation_rad: 1.2 * DEG }]);
    assert_eq!(timed.method, TimingMethod::StopAtCorners);
    verify("fallback stairs", &stairs, &r, &timed, 0.0);
}

#[test]
fn a_path_beyond_one_message_splits_into_queued_pieces_that_join() {
    let r = ur5();
    split_check(&staircase(&[0.0; 6], 2, 3, 150), &r, TimingMethod::StopAtCorners);
    split_check(&staircase(&[-3.0; 6], 2, 3, 300), &r, BLEND);
}

fn split_check(path: &[Vec<f64>], r: &Robot, method: TimingMethod) {
    let timed = time_path(path, &r.limits, &r.names, method).unwrap();
    assert!(timed.trajectory.spline.n_ctrl() > MAX_CTRL, "{}", timed.trajectory.spline.n_ctrl());
    assert!(executor_check(&timed.trajectory, &r.limits).is_err(), "too large for a message");
    let pieces = timed.wire_pieces().unwrap();
    assert!(pieces.len() >= 2);
    let total: f64 = pieces.iter().map(|p| p.duration_s()).sum();
    assert!((total - timed.execution_time_s).abs() <= 1e-9 * total);
    for (i, p) in pieces.iter().enumerate() {
        assert!(p.spline.n_ctrl() <= MAX_CTRL);
        executor_check(p, &r.limits).unwrap_or_else(|e| panic!("piece {i}: {e}"));
        // Joins: same position and velocity (q' / T) as the piece before ends with.
        if i > 0 {
            let (a, b) = (pieces[i - 1].end_q(), p.start_q());
            assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12), "pieces {i} and {} do not join", i - 1);
            let (mut da, mut db) = (vec![0.0; 12], vec![0.0; 12]);
            pieces[i - 1].spline.evaluate(1.0, 1, &mut da);
            p.spline.evaluate(0.0, 1, &mut db);
            for j in 6..12 {
                let (va, vb) = (da[j] / pieces[i - 1].duration_s(), db[j] / p.duration_s());
                assert!((va - vb).abs() < 1e-9, "{method:?}: velocity jumps at join {i}: {va} vs {vb}");
            }
        }
        // Each piece runs the whole trajectory's motion over its time window.
        let t0: f64 = pieces[..i].iter().map(|p| p.duration_s()).sum();
        for k in 0..=10 {
            let tl = p.duration_s() * k as f64 / 10.0;
            let (a, b) = (p.q_at(k as f64 / 10.0), timed.q_at_time(t0 + tl));
            assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9), "{method:?}: piece {i} at {tl}: {a:?} vs {b:?}");
        }
    }
    assert_eq!(pieces[0].start_q(), path[0]);
    assert!(pieces.last().unwrap().end_q().iter().zip(path.last().unwrap()).all(|(a, b)| (a - b).abs() < 1e-12));
}

#[test]
fn bad_input_is_named() {
    let r = ur5();
    let ok = vec![vec![0.0; 6], vec![0.5; 6]];
    let e = |path: &[Vec<f64>], limits: &[JointLimits], names: &[String], m: TimingMethod| {
        time_path(path, limits, names, m).err().unwrap_or_else(|| panic!("accepted"))
    };
    assert_eq!(e(&ok[..1], &r.limits, &r.names, BLEND), TimingError::TooFewWaypoints { count: 1 });
    assert_eq!(e(&[ok[0].clone(), ok[0].clone()], &r.limits, &r.names, BLEND), TimingError::ZeroLength);
    let mut nan = ok.clone();
    nan[1][3] = f64::NAN;
    assert_eq!(e(&nan, &r.limits, &r.names, BLEND), TimingError::NonFinite { waypoint: 1, joint: r.names[3].clone() });
    let mut far = ok.clone();
    far[1][0] = 7.0;
    assert!(
        matches!(e(&far, &r.limits, &r.names, BLEND), TimingError::OutOfLimits { waypoint: 1, ref joint, .. } if *joint == r.names[0])
    );
    let short = vec![vec![0.0; 5], vec![0.5; 6]];
    assert!(matches!(e(&short, &r.limits, &r.names, BLEND), TimingError::Dimension { len: 5, joints: 6, .. }));
    assert!(matches!(e(&ok, &r.limits, &r.names[..5], BLEND), TimingError::Dimension { len: 5, joints: 6, .. }));
    let mut no_acc = r.limits.clone();
    no_acc[4].acceleration = f64::INFINITY;
    let err = e(&ok, &no_acc, &r.names, BLEND);
    assert_eq!(err, TimingError::BadLimit { joint: r.names[4].clone(), quantity: "acceleration", value: f64::INFINITY });
    assert!(err.to_string().contains(&r.names[4]), "{err}");
    let mut zero_v = r.limits.clone();
    zero_v[2].velocity = 0.0;
    assert_eq!(
        e(&ok, &zero_v, &r.names, BLEND),
        TimingError::BadLimit { joint: r.names[2].clone(), quantity: "velocity", value: 0.0 }
    );
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let m = TimingMethod::Blended { max_deviation_rad: bad };
        assert!(matches!(e(&ok, &r.limits, &r.names, m), TimingError::BadDeviation { .. }), "{bad}");
    }
}

/// Median wall time of `f` over `n` runs (s).
fn median_time(n: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..n)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[n / 2]
}

#[test]
#[ignore = "the comparison table: run with --ignored --nocapture"]
fn comparison_table() {
    println!(
        "| robot | path | segments | method | exec time (s) | ×seed | pure rule (s) | max dev (°) | plan time (µs) | plan ×seed |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in [ur5(), iiwa7()] {
        let n = r.limits.len();
        let mut a = vec![0.0; n];
        a[0] = -1.0;
        a[1] = -0.5;
        let b: Vec<f64> = (0..n).map(|j| 0.8 - 0.1 * j as f64).collect();
        let paths = [
            ("line", vec![a.clone(), b.clone()]),
            ("line at 1° steps", subdivided(&a, &b, 104)),
            ("staircase 1°", staircase(&vec![0.2; n], 1, 2, 100)),
            ("search 1°", search_path(n, 60, 7)),
            ("long 8 pts", long_path(n, 8, 11)),
        ];
        for (what, path) in &paths {
            let methods = [
                ("SeedRule", TimingMethod::SeedRule),
                ("StopAtCorners", TimingMethod::StopAtCorners),
                ("Blended 0.1°", TimingMethod::Blended { max_deviation_rad: 0.1 * DEG }),
                ("Blended 0.5°", BLEND),
                ("Blended 2°", TimingMethod::Blended { max_deviation_rad: 2.0 * DEG }),
                ("Shortcut 0.5°", TimingMethod::Shortcut { max_deviation_rad: 0.5 * DEG }),
                ("Shortcut 1°", TimingMethod::Shortcut { max_deviation_rad: DEG }),
                ("Shortcut 2°", TimingMethod::Shortcut { max_deviation_rad: 2.0 * DEG }),
            ];
            let mut base = (0.0, 0.0);
            for (name, m) in methods {
                let timed = time_path(path, &r.limits, &r.names, m).unwrap();
                let dev = timed.max_deviation_rad;
                let accepted = timed.wire_pieces().unwrap().iter().all(|p| executor_check(p, &r.limits).is_ok());
                assert!(accepted, "{what} {name}");
                let plan = median_time(21, || {
                    std::hint::black_box(time_path(path, &r.limits, &r.names, m).unwrap());
                });
                if matches!(m, TimingMethod::SeedRule) {
                    base = (timed.execution_time_s, plan);
                }
                let used = if timed.method == m { "" } else { " (→stop)" };
                println!(
                    "| {} | {what} | {} | {name}{used} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} | {:.2} |",
                    r.name,
                    path.len() - 1,
                    timed.execution_time_s,
                    timed.execution_time_s / base.0,
                    timed.rule_time_s,
                    dev / DEG,
                    plan * 1e6,
                    plan / base.1
                );
            }
        }
    }
}

#[test]
fn the_deviation_bound_is_attained_and_the_on_path_check_catches_a_blend() {
    let r = ur5();
    let path = long_path(6, 5, 21);
    let dev = 1.0 * DEG;
    let timed = time_path(&path, &r.limits, &r.names, TimingMethod::Blended { max_deviation_rad: dev }).unwrap();
    let worst =
        dense(&timed.trajectory, &r.limits, 0.05 * DEG).iter().map(|q| distinf_to_path(q, &path, 2.0 * dev)).fold(0.0, f64::max);
    // Within the stated bound, and not far below it (the bound is what a blend reaches at
    // its middle, up to the distance to the nearest segment point).
    assert!(worst <= timed.max_deviation_rad * (1.0 + 1e-9), "{worst} vs {}", timed.max_deviation_rad);
    assert!(worst >= 0.3 * timed.max_deviation_rad, "{worst} vs {}", timed.max_deviation_rad);
    // The on-path check of `verify` would refuse it.
    let on = dense(&timed.trajectory, &r.limits, 0.05 * DEG)
        .iter()
        .map(|q| path.windows(2).map(|w| dist2_to_segment(q, &w[0], &w[1])).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max);
    assert!(on > 1e-3, "{on}");
}
