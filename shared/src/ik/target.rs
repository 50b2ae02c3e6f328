//! Pose-match requirements (chapter 4, eq 4.12–4.16) and their least-squares residuals.
//!
//! The dissertation scores tolerance variants with decaying exponentials so that a global
//! optimizer sees a gradient everywhere. IK needs an exact zero inside the tolerance and a
//! Gauss–Newton-friendly residual outside, so each variant here is written as a residual
//! `r(q)` with `r = 0` exactly when the requirement holds, linearised as `r(q + dq) ≈ r − A dq`:
//!
//! | variant | eq | residual | rows of A |
//! |---|---|---|---|
//! | exact position | 4.12 | `d = p_t − p` | `J_v` |
//! | position in a ball of radius β | 4.13 | `max(0, ‖d‖ − β)` | `d̂ᵀ J_v` |
//! | full orientation | 4.14 | `log(R_t Rᵀ)` | `J_ω` |
//! | axis v aligned, free rotation about it | 4.15 | `θ ĉ`, `c = v_O × v_t` | `(I − v_O v_Oᵀ) J_ω` |
//! | axis v within a cone of half-angle ψ | 4.16 | `max(0, θ − ψ)` | `ĉᵀ J_ω` |
//!
//! with `θ = ∠(v_O, v_t)`, `v_O = R v`, `v_t = R_t v`. All vectors are in the reference frame's
//! axes, the same axes as the Jacobian.

use nalgebra::{Matrix3, Vector3};

use crate::math::{Pose, rotation_log};

/// How the position of the frame must match the target (eq 4.12, 4.13).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionMatch {
    /// Exactly (eq 4.12).
    Exact,
    /// Anywhere inside a ball around the target (eq 4.13).
    Ball {
        /// Ball radius β (m).
        radius_m: f64,
    },
    /// Position is not constrained.
    Free,
}

/// How the orientation of the frame must match the target (eq 4.14–4.16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrientationMatch {
    /// The whole frame (eq 4.14).
    Full,
    /// One axis aligned, rotation about it free (eq 4.15). `axis` is given in the frame's own
    /// axes (e.g. z = `[0, 0, 1]` for a tool axis) and compared with the target's same axis.
    Axis {
        /// The axis in the moving frame (and the target frame).
        axis: [f64; 3],
    },
    /// One axis within a cone around the target's axis (eq 4.16).
    Cone {
        /// The axis in the moving frame (and the target frame).
        axis: [f64; 3],
        /// Cone half-angle ψ (rad).
        half_angle_rad: f64,
    },
    /// Orientation is not constrained.
    Free,
}

/// A target pose and how closely to meet it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseTarget {
    /// The target pose (in the reference frame).
    pub pose: Pose,
    /// Position requirement.
    pub position: PositionMatch,
    /// Orientation requirement.
    pub orientation: OrientationMatch,
}

impl PoseTarget {
    /// Full pose match: exact position and full orientation.
    pub fn full(pose: Pose) -> Self {
        PoseTarget { pose, position: PositionMatch::Exact, orientation: OrientationMatch::Full }
    }

    /// Number of residual rows this target produces (at most 6).
    pub fn rows(&self) -> usize {
        let p = match self.position {
            PositionMatch::Exact => 3,
            PositionMatch::Ball { .. } => 1,
            PositionMatch::Free => 0,
        };
        let o = match self.orientation {
            OrientationMatch::Full | OrientationMatch::Axis { .. } => 3,
            OrientationMatch::Cone { .. } => 1,
            OrientationMatch::Free => 0,
        };
        p + o
    }

    /// Checks the target for NaN, bad tolerances and zero axes; names what is wrong.
    pub fn validate(&self) -> Result<(), TargetError> {
        let m = self.pose.to_homogeneous();
        if m.iter().any(|v| !v.is_finite()) {
            return Err(TargetError::NonFinitePose);
        }
        if let PositionMatch::Ball { radius_m } = self.position
            && !(radius_m.is_finite() && radius_m >= 0.0)
        {
            return Err(TargetError::BadRadius(radius_m));
        }
        match self.orientation {
            OrientationMatch::Axis { axis } => check_axis(axis)?,
            OrientationMatch::Cone { axis, half_angle_rad } => {
                check_axis(axis)?;
                if !(half_angle_rad.is_finite() && (0.0..=core::f64::consts::PI).contains(&half_angle_rad)) {
                    return Err(TargetError::BadConeAngle(half_angle_rad));
                }
            }
            _ => {}
        }
        Ok(())
    }
}

fn check_axis(a: [f64; 3]) -> Result<(), TargetError> {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if !n.is_finite() || n < 1e-9 {
        return Err(TargetError::BadAxis(a));
    }
    Ok(())
}

/// Why a target cannot be used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetError {
    /// The pose holds NaN or infinity.
    NonFinitePose,
    /// Ball radius negative or not finite.
    BadRadius(f64),
    /// Axis zero or not finite.
    BadAxis([f64; 3]),
    /// Cone half-angle outside [0, π].
    BadConeAngle(f64),
}

impl core::fmt::Display for TargetError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinitePose => write!(f, "target pose contains NaN or infinity"),
            Self::BadRadius(r) => write!(f, "position ball radius {r} must be finite and >= 0"),
            Self::BadAxis(a) => write!(f, "orientation axis {a:?} must be finite and non-zero"),
            Self::BadConeAngle(a) => write!(f, "cone half-angle {a} rad must be within [0, pi]"),
        }
    }
}

impl core::error::Error for TargetError {}

/// How far a pose is from a target, in the target's own terms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MatchError {
    /// Position violation (m): distance for `Exact`, distance beyond the ball for `Ball`.
    pub position_m: f64,
    /// Orientation violation (rad): geodesic angle for `Full`, axis angle for `Axis`, angle
    /// beyond the cone for `Cone`.
    pub orientation_rad: f64,
}

fn unit(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a).normalize()
}

/// Writes the residual rows of `target` for a frame at `pose` with Jacobian columns `jac`
/// (6 × n, linear rows first, reference axes). `rot_weight_m` scales orientation rows (m/rad)
/// so they compare with position rows. Rows go to `r[..k]` and `a[..k*n]` (row-major), with
/// `r(q + dq) ≈ r − A dq`; returns `k` (at most [`PoseTarget::rows`]) and the match error.
/// Used by the IK solvers here and by trajectory optimisers over many samples.
pub fn residual_rows(
    target: &PoseTarget,
    pose: &Pose,
    jac: &[[f64; 6]],
    rot_weight_m: f64,
    r: &mut [f64],
    a: &mut [f64],
) -> (usize, MatchError) {
    let n = jac.len();
    let mut k = 0;
    let mut err = MatchError::default();
    let d = target.pose.translation.vector - pose.translation.vector;
    match target.position {
        PositionMatch::Exact => {
            for i in 0..3 {
                r[k] = d[i];
                for c in 0..n {
                    a[k * n + c] = jac[c][i];
                }
                k += 1;
            }
            err.position_m = d.norm();
        }
        PositionMatch::Ball { radius_m } => {
            let dist = d.norm();
            let excess = dist - radius_m;
            if excess > 0.0 {
                let u = d / dist;
                r[k] = excess;
                for c in 0..n {
                    a[k * n + c] = u.x * jac[c][0] + u.y * jac[c][1] + u.z * jac[c][2];
                }
                err.position_m = excess;
            } else {
                r[k] = 0.0;
                a[k * n..k * n + n].fill(0.0);
            }
            k += 1;
        }
        PositionMatch::Free => {}
    }
    let w = rot_weight_m;
    match target.orientation {
        OrientationMatch::Full => {
            let re: Matrix3<f64> = target.pose.rotation.matrix() * pose.rotation.matrix().transpose();
            let e = rotation_log(&re);
            for i in 0..3 {
                r[k] = w * e[i];
                for c in 0..n {
                    a[k * n + c] = w * jac[c][3 + i];
                }
                k += 1;
            }
            err.orientation_rad = e.norm();
        }
        OrientationMatch::Axis { axis } => {
            let v = unit(axis);
            let vo = pose.rotation * v;
            let vt = target.pose.rotation * v;
            let (theta, chat) = axis_angle(&vo, &vt);
            let e = chat * theta;
            let p = Matrix3::identity() - vo * vo.transpose();
            for i in 0..3 {
                r[k] = w * e[i];
                for c in 0..n {
                    let wc = Vector3::new(jac[c][3], jac[c][4], jac[c][5]);
                    a[k * n + c] = w * (p.row(i) * wc)[0];
                }
                k += 1;
            }
            err.orientation_rad = theta;
        }
        OrientationMatch::Cone { axis, half_angle_rad } => {
            let v = unit(axis);
            let vo = pose.rotation * v;
            let vt = target.pose.rotation * v;
            let (theta, chat) = axis_angle(&vo, &vt);
            let excess = theta - half_angle_rad;
            if excess > 0.0 {
                r[k] = w * excess;
                for c in 0..n {
                    a[k * n + c] = w * (chat.x * jac[c][3] + chat.y * jac[c][4] + chat.z * jac[c][5]);
                }
                err.orientation_rad = excess;
            } else {
                r[k] = 0.0;
                a[k * n..k * n + n].fill(0.0);
            }
            k += 1;
        }
        OrientationMatch::Free => {}
    }
    (k, err)
}

/// The angle between unit vectors `from` and `to`, and the unit axis that rotates `from`
/// onto `to` (any perpendicular axis when they are (anti)parallel).
fn axis_angle(from: &Vector3<f64>, to: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let c = from.cross(to);
    let s = c.norm();
    let theta = s.atan2(from.dot(to));
    if s > 1e-12 {
        return (theta, c / s);
    }
    // Parallel or antiparallel: pick any axis perpendicular to `from`.
    let helper = if from.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    (theta, from.cross(&helper).normalize())
}

/// Evaluates how far `pose` is from `target` (no Jacobian).
pub fn match_error(target: &PoseTarget, pose: &Pose) -> MatchError {
    let mut r = [0.0; 6];
    let mut a = [0.0; 0];
    let (_, e) = residual_rows(target, pose, &[], 1.0, &mut r, &mut a);
    e
}
