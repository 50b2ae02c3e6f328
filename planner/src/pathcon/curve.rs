//! Path constraints c_i(s) ⊂ SE(3), s ∈ [0, 1] (eq 4.1): the pose one frame must take in
//! another along the motion. Every curve is evaluated exactly at any s, so a trajectory is
//! validated against the curve itself and not only at the optimizer's samples.
//!
//! Kinds (all in the reference frame, lengths in m, angles in rad):
//! - [`Curve::Raster`]: a zig-zag over a flat patch (area coverage, cases 2, 10, 12);
//! - [`Curve::Arc`]: a start pose carried rigidly about an axis: a circle traced on a surface
//!   (cyclic, case 3) or the handle of a door swinging on its hinge (case 6);
//! - [`Curve::Waypoints`]: poses joined by straight lines and slerped orientation,
//!   parametrised by arc length (corners are allowed);
//! - [`Curve::Sine`]: a sine wave over a line on a flat patch (cases 5, 9);
//! - [`Curve::Fixed`]: one constant pose, e.g. a closed-chain grasp between two grippers
//!   (Fig 4.10, c_2).
//!
//! s is the arc-length fraction of the position; a curve whose position does not move
//! (a rotation in place, a fixed pose) is parametrised uniformly in its own variable.

use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use shared::math::Pose;

use crate::path::Path;

/// A path constraint's curve.
#[derive(Debug, Clone)]
pub enum Curve {
    /// Zig-zag over a flat patch, tool z into the surface.
    Raster(Path),
    /// `start` rotated by `angle_rad · s` about the line through `center` along `axis`.
    Arc {
        /// A point on the rotation axis.
        center: Vector3<f64>,
        /// The rotation axis (unit).
        axis: Unit<Vector3<f64>>,
        /// Total rotation (rad); 2π closes a circle.
        angle_rad: f64,
        /// The pose at s = 0.
        start: Pose,
    },
    /// Poses joined piecewise: linear positions, slerped orientations.
    Waypoints {
        /// The poses.
        poses: Vec<Pose>,
        /// Cumulative parameter at each pose, 0 … 1.
        at: Vec<f64>,
    },
    /// A sine wave: `start + along·u + across·amplitude·sin(2π·cycles·u)`, u ∈ [0, 1]
    /// (re-parametrised by arc length), at constant orientation `rotation`.
    Sine {
        /// Arc-length table: u at equally spaced arc-length fractions.
        u_of_s: Vec<f64>,
        /// Start point.
        start: Vector3<f64>,
        /// Vector from start to end of the centre line.
        along: Vector3<f64>,
        /// Unit direction of the oscillation.
        across: Vector3<f64>,
        /// Amplitude (m).
        amplitude: f64,
        /// Full periods over the length.
        cycles: f64,
        /// Orientation along the whole path.
        rotation: Rotation3<f64>,
    },
    /// A constant pose.
    Fixed(Pose),
}

/// Arc-length table resolution of the sine curve.
const SINE_TABLE: usize = 4096;

impl Curve {
    /// Builds a waypoint curve; the parameter follows the position arc length, or the index
    /// when the positions do not move.
    pub fn waypoints(poses: Vec<Pose>) -> Curve {
        let mut at = vec![0.0];
        for w in poses.windows(2) {
            let d = (w[1].translation.vector - w[0].translation.vector).norm();
            at.push(at.last().unwrap() + d);
        }
        let total = *at.last().unwrap();
        if total > 1e-12 {
            at.iter_mut().for_each(|v| *v /= total);
        } else {
            let n = (poses.len() - 1).max(1) as f64;
            at.iter_mut().enumerate().for_each(|(k, v)| *v = k as f64 / n);
        }
        Curve::Waypoints { poses, at }
    }

    /// Builds a sine curve (see [`Curve::Sine`]); `across` need not be unit or orthogonal to
    /// `along` (its part along `along` is removed).
    pub fn sine(
        start: Vector3<f64>,
        end: Vector3<f64>,
        across: Vector3<f64>,
        amplitude: f64,
        cycles: f64,
        rotation: Rotation3<f64>,
    ) -> Curve {
        let along = end - start;
        let dir = along.normalize();
        let across = (across - dir * dir.dot(&across)).normalize();
        let point = |u: f64| start + along * u + across * amplitude * (core::f64::consts::TAU * cycles * u).sin();
        // Cumulative length on a fine grid, then invert it on an even grid of s.
        let fine = SINE_TABLE * 4;
        let mut cum = vec![0.0; fine + 1];
        let mut prev = point(0.0);
        for k in 1..=fine {
            let p = point(k as f64 / fine as f64);
            cum[k] = cum[k - 1] + (p - prev).norm();
            prev = p;
        }
        let total = cum[fine];
        let mut u_of_s = Vec::with_capacity(SINE_TABLE + 1);
        let mut k = 0;
        for i in 0..=SINE_TABLE {
            let target = total * i as f64 / SINE_TABLE as f64;
            while k + 1 < fine && cum[k + 1] < target {
                k += 1;
            }
            let span = cum[k + 1] - cum[k];
            let f = if span > 0.0 { ((target - cum[k]) / span).clamp(0.0, 1.0) } else { 0.0 };
            u_of_s.push((k as f64 + f) / fine as f64);
        }
        Curve::Sine { u_of_s, start, along, across, amplitude, cycles, rotation }
    }

    /// The pose at s ∈ [0, 1] (clamped).
    pub fn pose_at(&self, s: f64) -> Pose {
        let s = s.clamp(0.0, 1.0);
        match self {
            Curve::Raster(p) => p.pose_at(s),
            Curve::Arc { center, axis, angle_rad, start } => {
                let r = Rotation3::from_axis_angle(axis, angle_rad * s);
                let p = center + r * (start.translation.vector - center);
                Pose::from_parts(Translation3::from(p), r * start.rotation)
            }
            Curve::Waypoints { poses, at } => {
                if poses.len() == 1 {
                    return poses[0];
                }
                let i = match at.binary_search_by(|v| v.partial_cmp(&s).unwrap()) {
                    Ok(i) => i.min(poses.len() - 2),
                    Err(i) => i.saturating_sub(1).min(poses.len() - 2),
                };
                let span = at[i + 1] - at[i];
                let u = if span > 0.0 { ((s - at[i]) / span).clamp(0.0, 1.0) } else { 0.0 };
                let (a, b) = (&poses[i], &poses[i + 1]);
                let p = a.translation.vector.lerp(&b.translation.vector, u);
                let q = a.rotation.try_slerp(&b.rotation, u, 1e-9).unwrap_or(a.rotation);
                Pose::from_parts(Translation3::from(p), q)
            }
            Curve::Sine { u_of_s, start, along, across, amplitude, cycles, rotation } => {
                let x = s * SINE_TABLE as f64;
                let i = (x.floor() as usize).min(SINE_TABLE - 1);
                let f = x - i as f64;
                let u = u_of_s[i] + (u_of_s[i + 1] - u_of_s[i]) * f;
                let p = start + along * u + *across * (*amplitude * (core::f64::consts::TAU * cycles * u).sin());
                Pose::from_parts(Translation3::from(p), *rotation)
            }
            Curve::Fixed(p) => *p,
        }
    }

    /// Length of the position curve (m); 0 for a curve that does not move its origin.
    pub fn length(&self) -> f64 {
        match self {
            Curve::Raster(p) => p.length(),
            Curve::Arc { center, axis, angle_rad, start } => {
                let d = start.translation.vector - center;
                let radial = d - axis.into_inner() * axis.dot(&d);
                radial.norm() * angle_rad.abs()
            }
            Curve::Waypoints { poses, .. } => {
                poses.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum()
            }
            Curve::Sine { .. } | Curve::Fixed(_) => {
                let n = 2048;
                (1..=n)
                    .map(|k| {
                        let a = self.pose_at((k - 1) as f64 / n as f64).translation.vector;
                        let b = self.pose_at(k as f64 / n as f64).translation.vector;
                        (b - a).norm()
                    })
                    .sum()
            }
        }
    }

    /// The s of every corner, join or break of the curve, interior only (s ∈ (0, 1)),
    /// ascending: a raster's line ends and turns, a waypoint path's vertices. Arcs, sines and
    /// fixed poses are smooth: none. A spline through the curve strays most there, between
    /// evenly spaced samples, so validation checks them too.
    pub fn breakpoints(&self) -> Vec<f64> {
        match self {
            Curve::Raster(p) => p.breakpoints(),
            Curve::Waypoints { at, .. } if at.len() > 2 => at[1..at.len() - 1].to_vec(),
            Curve::Waypoints { .. } | Curve::Arc { .. } | Curve::Sine { .. } | Curve::Fixed(_) => Vec::new(),
        }
    }

    /// Whether the curve ends where it starts (pose within 1 µm / 1 µrad).
    pub fn is_closed(&self) -> bool {
        let (a, b) = (self.pose_at(0.0), self.pose_at(1.0));
        (a.translation.vector - b.translation.vector).norm() < 1e-6 && a.rotation.angle_to(&b.rotation) < 1e-6
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::math::pose_from_xyz_rpy;

    #[test]
    fn arc_is_a_circle_of_the_right_length() {
        let c = Curve::Arc {
            center: Vector3::new(0.1, 0.0, 0.0),
            axis: Vector3::z_axis(),
            angle_rad: core::f64::consts::TAU,
            start: pose_from_xyz_rpy([0.15, 0.0, 0.02], [core::f64::consts::PI, 0.0, 0.0]),
        };
        assert!((c.length() - core::f64::consts::TAU * 0.05).abs() < 1e-12);
        assert!(c.is_closed());
        let half = c.pose_at(0.5).translation.vector;
        assert!((half - Vector3::new(0.05, 0.0, 0.02)).norm() < 1e-12, "{half:?}");
        // The tool axis stays normal to the plane.
        assert!((c.pose_at(0.3).rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn sine_is_arc_length_parametrised() {
        let c = Curve::sine(Vector3::zeros(), Vector3::new(0.4, 0.0, 0.0), Vector3::y(), 0.03, 3.0, Rotation3::identity());
        let n = 400;
        let len = c.length();
        for k in 1..=n {
            let a = c.pose_at((k - 1) as f64 / n as f64).translation.vector;
            let b = c.pose_at(k as f64 / n as f64).translation.vector;
            // Chords of equal s-steps are equal arcs up to curvature and table error.
            assert!(((b - a).norm() - len / n as f64).abs() < 2e-3 * len / n as f64 + 2e-7, "step {k}");
        }
        assert!((c.pose_at(1.0).translation.vector - Vector3::new(0.4, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn waypoints_interpolate_by_length() {
        let c = Curve::waypoints(vec![
            pose_from_xyz_rpy([0.0; 3], [0.0; 3]),
            pose_from_xyz_rpy([0.3, 0.0, 0.0], [0.0, 0.0, 1.0]),
            pose_from_xyz_rpy([0.3, 0.1, 0.0], [0.0, 0.0, 1.0]),
        ]);
        assert!((c.length() - 0.4).abs() < 1e-12);
        // The corner is the one breakpoint, at 0.3 m of 0.4 m.
        let b = c.breakpoints();
        assert!(b.len() == 1 && (b[0] - 0.75).abs() < 1e-12, "{b:?}");
        let p = c.pose_at(0.375);
        assert!((p.translation.vector - Vector3::new(0.15, 0.0, 0.0)).norm() < 1e-12);
        assert!((p.rotation.angle() - 0.5).abs() < 1e-12);
    }
}
