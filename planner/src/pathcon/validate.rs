//! Dense validation of a joint spline against the path constraints themselves (not the
//! optimiser's samples): pose error of every path at `dense + 1` evenly spaced s, and joint
//! position limits. The optimiser uses the same FK; the tests check again with an independent
//! FK library.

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
#[derive(Debug, Clone, serde::Serialize)]
pub struct Validation {
    /// Points checked.
    pub samples: usize,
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

/// Checks `spline` at `dense + 1` points.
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
    let mut excess = vec![0.0f64; dense + 1];
    let mut breach = None;
    for (k, ex) in excess.iter_mut().enumerate() {
        let s = k as f64 / dense as f64;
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
            er.mean_position_error_m += m.position_m;
            er.mean_orientation_error_rad += o;
            let free_o = matches!(p.orientation, OrientationMatch::Free);
            *ex = ex.max(m.position_m / pos_tol).max(if free_o { 0.0 } else { o / ori_tol });
        }
    }
    for er in &mut errs {
        er.mean_position_error_m /= (dense + 1) as f64;
        er.mean_orientation_error_rad /= (dense + 1) as f64;
    }
    let mut bad_s = Vec::new();
    for k in 0..=dense {
        let left = if k > 0 { excess[k - 1] } else { f64::NEG_INFINITY };
        let right = if k < dense { excess[k + 1] } else { f64::NEG_INFINITY };
        if excess[k] > 0.5 && excess[k] >= left && excess[k] >= right {
            bad_s.push(k as f64 / dense as f64);
        }
    }
    let max_p = errs.iter().map(|e| e.max_position_error_m).fold(0.0, f64::max);
    let max_o = errs.iter().map(|e| e.max_orientation_error_rad).fold(0.0, f64::max);
    let ok = breach.is_none() && excess.iter().all(|&x| x <= 1.0);
    Validation {
        samples: dense + 1,
        paths: errs,
        max_position_error_m: max_p,
        max_orientation_error_rad: max_o,
        limit_breach: breach,
        bad_s,
        ok,
    }
}
