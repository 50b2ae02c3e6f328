//! Dense validation of a joint spline against the path constraints themselves (not the
//! optimiser's samples): pose error of every path and joint position limits at `dense + 1`
//! evenly spaced s, and at every corner, join and break of every path
//! ([`super::curve::Curve::breakpoints`]) and every interior knot of the spline. A spline
//! through a path with a corner strays most at the corner, and a cubic's error changes
//! character at its knots; evenly spaced samples alone step over both (seen: 1.002 mm at a
//! waypoint corner whose neighbouring samples read 0.89 and 0.91 mm against a 1 mm
//! tolerance). A failure there is reported like any other: the worst error, and the spot
//! among `bad_s` where samples are added. The optimiser uses the same FK; the tests check
//! again with an independent FK library.

use shared::ik::{OrientationMatch, match_error};
use shared::kinematics::Ensemble;
use shared::spline::BSpline;

use super::scenario::PathConstraint;

/// Errors of one path along the trajectory.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PathErrors {
    /// Which path.
    pub path: String,
    /// Worst position error (m): distance, or excess over the ball radius.
    pub max_position_error_m: f64,
    /// Mean position error (m).
    pub mean_position_error_m: f64,
    /// Worst orientation error (rad): rotation angle, axis angle, or excess over the cone.
    pub max_orientation_error_rad: f64,
    /// Mean orientation error (rad).
    pub mean_orientation_error_rad: f64,
    /// Where the worst position error is (s).
    pub worst_s: f64,
}

/// A joint outside its limits.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LimitBreach {
    /// Joint name.
    pub joint: String,
    /// Where (s).
    pub s: f64,
    /// Value.
    pub value: f64,
}

/// The result of a dense check.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Validation {
    /// Evenly spaced points checked (`dense + 1`).
    pub samples: usize,
    /// Further points checked: the paths' breakpoints and the spline's knots that are not
    /// evenly spaced points.
    pub extra_samples: usize,
    /// Per path.
    pub paths: Vec<PathErrors>,
    /// Worst position error over all paths (m).
    pub max_position_error_m: f64,
    /// Worst orientation error over the paths with a "full" or "axis" match, and the excess
    /// over the cone of "cone" matches (rad).
    pub max_orientation_error_rad: f64,
    /// First joint limit breach, if any.
    pub limit_breach: Option<LimitBreach>,
    /// Local maxima of the error above half the tolerance (s): where to add samples.
    #[serde(skip)]
    pub bad_s: Vec<f64>,
    /// Whether every tolerance holds.
    pub ok: bool,
}

/// The s values checked, ascending, without repeats: `dense + 1` evenly spaced (flagged
/// `true`), every path's breakpoints and the spline's interior knots.
fn check_points(paths: &[PathConstraint], spline: &BSpline, dense: usize) -> Vec<(f64, bool)> {
    let mut all: Vec<(f64, bool)> = (0..=dense).map(|k| (k as f64 / dense as f64, true)).collect();
    for p in paths {
        all.extend(p.curve.breakpoints().into_iter().map(|s| (s, false)));
    }
    all.extend(spline.knots().iter().filter(|&&u| u > 0.0 && u < 1.0).map(|&u| (u, false)));
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // A point within rounding of the one before (a repeated knot, a breakpoint on an even
    // sample) adds nothing; the survivor keeps the even flag.
    let mut pts: Vec<(f64, bool)> = Vec::with_capacity(all.len());
    for (s, even) in all {
        match pts.last_mut() {
            Some(last) if s - last.0 <= 1e-12 => last.1 |= even,
            _ => pts.push((s, even)),
        }
    }
    pts
}

/// Checks `spline` at `dense + 1` evenly spaced points and at the paths' breakpoints and the
/// spline's knots (module docs). Means are over the evenly spaced points.
pub fn check(e: &Ensemble, paths: &[PathConstraint], spline: &BSpline, dense: usize, pos_tol: f64, ori_tol: f64) -> Validation {
    let n = e.dof();
    let mut scratch = e.scratch();
    let mut q = vec![0.0; n];
    let mut errs: Vec<PathErrors> = paths
        .iter()
        .map(|p| PathErrors {
            path: p.label.clone(),
            max_position_error_m: 0.0,
            mean_position_error_m: 0.0,
            max_orientation_error_rad: 0.0,
            mean_orientation_error_rad: 0.0,
            worst_s: 0.0,
        })
        .collect();
    let pts = check_points(paths, spline, dense);
    let mut excess = vec![0.0f64; pts.len()];
    let mut breach = None;
    for (&(s, even), ex) in pts.iter().zip(excess.iter_mut()) {
        spline.position(s, &mut q);
        if breach.is_none()
            && let Some(j) = (0..n).find(|&j| !e.limits()[j].contains(q[j], 1e-9))
        {
            breach = Some(LimitBreach { joint: e.joint_names()[j].clone(), s, value: q[j] });
        }
        if e.update(&q, &mut scratch).is_err() {
            *ex = f64::INFINITY;
            continue;
        }
        for (p, er) in paths.iter().zip(errs.iter_mut()) {
            let pose = e.relative_pose(&scratch, p.frame, p.reference);
            let m = match_error(&p.target_at(s), &pose);
            // Cones are satisfied inside; elsewhere the angle itself is the error.
            let o = m.orientation_rad;
            if m.position_m > er.max_position_error_m {
                er.max_position_error_m = m.position_m;
                er.worst_s = s;
            }
            er.max_orientation_error_rad = er.max_orientation_error_rad.max(o);
            if even {
                er.mean_position_error_m += m.position_m;
                er.mean_orientation_error_rad += o;
            }
            let free_o = matches!(p.orientation, OrientationMatch::Free);
            *ex = ex.max(m.position_m / pos_tol).max(if free_o { 0.0 } else { o / ori_tol });
        }
    }
    for er in &mut errs {
        er.mean_position_error_m /= (dense + 1) as f64;
        er.mean_orientation_error_rad /= (dense + 1) as f64;
    }
    let mut bad_s = Vec::new();
    let last = pts.len() - 1;
    for k in 0..=last {
        let left = if k > 0 { excess[k - 1] } else { f64::NEG_INFINITY };
        let right = if k < last { excess[k + 1] } else { f64::NEG_INFINITY };
        if excess[k] > 0.5 && excess[k] >= left && excess[k] >= right {
            bad_s.push(pts[k].0);
        }
    }
    let max_p = errs.iter().map(|e| e.max_position_error_m).fold(0.0, f64::max);
    let max_o = errs.iter().map(|e| e.max_orientation_error_rad).fold(0.0, f64::max);
    let ok = breach.is_none() && excess.iter().all(|&x| x <= 1.0);
    Validation {
        samples: dense + 1,
        extra_samples: pts.len() - (dense + 1),
        paths: errs,
        max_position_error_m: max_p,
        max_orientation_error_rad: max_o,
        limit_breach: breach,
        bad_s,
        ok,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pathcon::curve::Curve;
    use shared::config::CellConfig;
    use shared::ik::PositionMatch;
    use shared::math::pose_from_xyz_rpy;

    /// A base on x/y slides with its mount 0.15 m ahead and 0.4 m up: the tool is where the
    /// joints say, so errors are plain geometry.
    fn slides() -> Ensemble {
        let text = r#"
name = "v"
tool = "base/mount"
part = "base/world"
[[members]]
name = "base"
urdf = "mobile_base.urdf"
base = "world"
tip = "mount"
"#;
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/");
        let cfg = CellConfig::from_toml(text, "test.toml").unwrap();
        cfg.build(|p| std::fs::read_to_string(format!("{dir}{p}")).map_err(|e| e.to_string())).unwrap().ensemble
    }

    /// A waypoint corner at s = 1/3 (legs of 0.1 and 0.2 m) and a degree-1 spline that cuts it
    /// with a chamfer between s = 1/3 ∓ δ: the error grows linearly to d/√2 = 1.2 mm at the
    /// corner, which falls between the evenly spaced samples 0.33 and 0.34 — where the error
    /// is 0.49 mm and 0. The corner is not a knot of the spline (its knots are 1/3 ∓ δ).
    #[test]
    fn validation_checks_the_corners_the_even_samples_step_over() {
        let e = slides();
        let frame = e.frame("base/mount").unwrap();
        let reference = e.frame("base/world").unwrap();
        let z = 0.4;
        let curve = Curve::waypoints(vec![
            pose_from_xyz_rpy([0.15, 0.0, z], [0.0; 3]),
            pose_from_xyz_rpy([0.25, 0.0, z], [0.0; 3]),
            pose_from_xyz_rpy([0.25, 0.2, z], [0.0; 3]),
        ]);
        let corner = 1.0 / 3.0;
        assert!((curve.breakpoints()[0] - corner).abs() < 1e-12);
        let paths = vec![PathConstraint {
            label: "corner".into(),
            frame,
            reference,
            curve: curve.clone(),
            position: PositionMatch::Exact,
            orientation: OrientationMatch::Free,
        }];
        let d = 1.2e-3 * 2f64.sqrt();
        let delta = d / curve.length();
        let nodes = [0.0, corner - delta, corner + delta, 1.0];
        // Joints (x, y, yaw) that put the mount on the path at the nodes.
        let ctrl: Vec<f64> = nodes
            .iter()
            .flat_map(|&s| {
                let p = curve.pose_at(s).translation.vector;
                [p.x - 0.15, p.y, 0.0]
            })
            .collect();
        let knots = vec![0.0, 0.0, nodes[1], nodes[2], 1.0, 1.0];
        let sp = BSpline::new(1, 3, knots, ctrl).unwrap();
        let (tol, dense) = (1e-3, 100);
        // Brute force, 100× denser than the check, independently of its sample choice.
        let err_at = |s: f64| {
            let mut q = [0.0; 3];
            sp.position(s, &mut q);
            let want = curve.pose_at(s).translation.vector;
            ((q[0] + 0.15 - want.x).powi(2) + (q[1] - want.y).powi(2)).sqrt()
        };
        let brute = (0..=100 * dense).map(|k| err_at(k as f64 / (100 * dense) as f64)).fold(0.0, f64::max);
        let even = (0..=dense).map(|k| err_at(k as f64 / dense as f64)).fold(0.0, f64::max);
        assert!(even < 0.5 * tol, "the even samples alone see {even} m");
        assert!(brute > tol, "the corner breaks the tolerance: {brute} m");
        let v = check(&e, &paths, &sp, dense, tol, 0.01);
        assert!(!v.ok, "the corner's error went unseen");
        assert!((v.max_position_error_m - 1.2e-3).abs() < 1e-9, "{} m at the corner", v.max_position_error_m);
        // At least what the brute force sees, and above it by no more than its own resolution
        // can miss (the error's slope 1.2 mm / δ over half its step).
        let miss = 1.2e-3 / delta * 0.5 / (100 * dense) as f64;
        assert!(
            v.max_position_error_m >= brute - 1e-12 && v.max_position_error_m <= brute + miss,
            "{} vs brute force {brute}",
            v.max_position_error_m
        );
        assert!((v.paths[0].worst_s - corner).abs() < 1e-12);
        assert!(v.bad_s.iter().any(|&s| (s - corner).abs() < 1e-12), "samples go to the corner: {:?}", v.bad_s);
        assert_eq!((v.samples, v.extra_samples), (dense + 1, 3), "even samples; the corner and two knots");
    }
}
