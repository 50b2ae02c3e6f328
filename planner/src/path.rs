//! Workspace paths c(s) ⊂ SE(3), s ∈ [0, 1] the arc-length fraction (eq 4.1), given in a
//! part frame. A path is a chain of straight and circular pieces of a surface patch with a
//! tool orientation; [`Path::pose_at`] evaluates it exactly anywhere, so a trajectory can be
//! checked against the path itself and not only at the sampled waypoints.
//!
//! Generators: [`Path::raster`], a zig-zag over a flat rectangular patch with semicircular
//! turns (tangent-continuous, so joint trajectories through it stay smooth).

use nalgebra::{Translation3, Vector2};
use shared::math::{Pose, pose_from_xyz_rpy};

/// One piece of a planar path in the patch's (x, y).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    Line { from: Vector2<f64>, to: Vector2<f64> },
    Arc { center: Vector2<f64>, radius: f64, start: f64, sweep: f64 },
}

impl Piece {
    fn length(&self) -> f64 {
        match *self {
            Piece::Line { from, to } => (to - from).norm(),
            Piece::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    fn point(&self, u: f64) -> Vector2<f64> {
        match *self {
            Piece::Line { from, to } => from + (to - from) * u,
            Piece::Arc { center, radius, start, sweep } => {
                let a = start + sweep * u;
                center + Vector2::new(a.cos(), a.sin()) * radius
            }
        }
    }
}

/// A tool path on a flat patch: positions in the patch plane z = `standoff`, tool z axis into
/// the surface (the frame is the part frame rotated π about x).
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pieces: Vec<Piece>,
    cumulative: Vec<f64>,
    length: f64,
    standoff: f64,
}

/// A path parameter that cannot make a path.
#[derive(Debug, Clone, PartialEq)]
pub struct PathError {
    /// The parameter.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// The rule it breaks.
    pub rule: &'static str,
}

impl core::fmt::Display for PathError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.rule)
    }
}

impl core::error::Error for PathError {}

impl Path {
    /// A zig-zag over `width × height` centred on the frame origin: `passes` lines along x,
    /// evenly spaced in y, joined by semicircles of diameter equal to the spacing.
    pub fn raster(width: f64, height: f64, passes: usize, standoff: f64) -> Result<Path, PathError> {
        let check = |field, value: f64, ok: bool, rule| if ok { Ok(()) } else { Err(PathError { field, value, rule }) };
        check("width_m", width, width.is_finite() && width > 0.0, "must be positive")?;
        check("height_m", height, height.is_finite() && height >= 0.0, "must not be negative")?;
        check("passes", passes as f64, passes >= 1, "must be at least 1")?;
        check("passes", passes as f64, passes == 1 || height > 0.0, "more than one pass needs a positive height")?;
        check("standoff_m", standoff, standoff.is_finite(), "must be finite")?;
        let spacing = if passes > 1 { height / (passes - 1) as f64 } else { 0.0 };
        let mut pieces = Vec::new();
        for k in 0..passes {
            let y = -height / 2.0 + k as f64 * spacing;
            let (x0, x1) = if k % 2 == 0 { (-width / 2.0, width / 2.0) } else { (width / 2.0, -width / 2.0) };
            pieces.push(Piece::Line { from: Vector2::new(x0, y), to: Vector2::new(x1, y) });
            if k + 1 < passes {
                let r = spacing / 2.0;
                let center = Vector2::new(x1, y + r);
                // Turn outward: counter-clockwise at +x, clockwise at −x.
                let (start, sweep) = if k % 2 == 0 {
                    (-core::f64::consts::FRAC_PI_2, core::f64::consts::PI)
                } else {
                    (-core::f64::consts::FRAC_PI_2, -core::f64::consts::PI)
                };
                pieces.push(Piece::Arc { center, radius: r, start, sweep });
            }
        }
        let mut cumulative = vec![0.0];
        for p in &pieces {
            let last = *cumulative.last().unwrap();
            cumulative.push(last + p.length());
        }
        let length = *cumulative.last().unwrap();
        Ok(Path { pieces, cumulative, length, standoff })
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The s of every join between pieces (a raster's line ends and turn ends), interior
    /// only: where the curvature jumps, so where a spline through the path strays most.
    pub fn breakpoints(&self) -> Vec<f64> {
        if self.length <= 0.0 {
            return Vec::new();
        }
        self.cumulative[1..self.cumulative.len() - 1].iter().map(|c| c / self.length).collect()
    }

    /// The pose at arc-length fraction s ∈ [0, 1].
    pub fn pose_at(&self, s: f64) -> Pose {
        let d = s.clamp(0.0, 1.0) * self.length;
        let i = match self.cumulative.binary_search_by(|c| c.partial_cmp(&d).unwrap()) {
            Ok(i) => i.min(self.pieces.len() - 1),
            Err(i) => i.saturating_sub(1).min(self.pieces.len() - 1),
        };
        let len = self.pieces[i].length();
        let u = if len > 0.0 { (d - self.cumulative[i]) / len } else { 0.0 };
        let p = self.pieces[i].point(u.clamp(0.0, 1.0));
        Translation3::new(p.x, p.y, self.standoff) * tool_down()
    }

    /// Samples with spacing at most `step` (m), ends included: (s values, poses).
    pub fn sample(&self, step: f64) -> Result<(Vec<f64>, Vec<Pose>), PathError> {
        if !(step.is_finite() && step > 0.0) {
            return Err(PathError { field: "step_m", value: step, rule: "must be positive" });
        }
        let n = ((self.length / step).ceil() as usize).max(1);
        let s: Vec<f64> = (0..=n).map(|k| k as f64 / n as f64).collect();
        let poses = s.iter().map(|&v| self.pose_at(v)).collect();
        Ok((s, poses))
    }
}

/// The part frame rotated π about x: tool z pointing into the surface.
fn tool_down() -> Pose {
    pose_from_xyz_rpy([0.0; 3], [core::f64::consts::PI, 0.0, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raster_length_and_continuity() {
        let p = Path::raster(0.2, 0.1, 3, 0.0).unwrap();
        // 3 lines of 0.2 m plus 2 semicircles of radius 0.025.
        let expect = 3.0 * 0.2 + 2.0 * core::f64::consts::PI * 0.025;
        assert!((p.length() - expect).abs() < 1e-12);
        // No jumps: consecutive fine samples are never farther apart than their arc length.
        let n = 10_000;
        let mut prev = p.pose_at(0.0);
        for k in 1..=n {
            let cur = p.pose_at(k as f64 / n as f64);
            let d = (cur.translation.vector - prev.translation.vector).norm();
            assert!(d <= expect / n as f64 * (1.0 + 1e-9), "jump of {d} at {k}");
            prev = cur;
        }
        let end = p.pose_at(1.0).translation.vector;
        assert!((end - nalgebra::Vector3::new(0.1, 0.05, 0.0)).norm() < 1e-12, "{end:?}");
        assert!(Path::raster(0.2, 0.0, 2, 0.0).is_err());
    }

    #[test]
    fn raster_breakpoints_are_its_line_ends() {
        let p = Path::raster(0.2, 0.1, 3, 0.0).unwrap();
        let b = p.breakpoints();
        assert_eq!(b.len(), 4, "{b:?}");
        // Each line end is where x = ±0.1 and the path turns (or ends a turn).
        let (line, turn) = (0.2 / p.length(), core::f64::consts::PI * 0.025 / p.length());
        for (k, want) in [line, line + turn, 2.0 * line + turn, 2.0 * line + 2.0 * turn].iter().enumerate() {
            assert!((b[k] - want).abs() < 1e-12, "breakpoint {k}: {} vs {want}", b[k]);
            let x = p.pose_at(b[k]).translation.vector.x;
            assert!((x.abs() - 0.1).abs() < 1e-12, "breakpoint {k} at x = {x}");
        }
        assert!(Path::raster(0.2, 0.0, 1, 0.0).unwrap().breakpoints().is_empty());
    }
}
