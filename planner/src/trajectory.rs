//! The planner's one joint trajectory: joint splines Θ(s) over the path parameter s ∈ [0, 1],
//! a time scaling s(t) = σ(t/T), a start policy, and the process parameters that travel with
//! it (applied by the executor in the cycle it starts).
//!
//! Every planner produces it and every consumer takes it; the JSON file
//! ([`TrajectoryFile`], `planner plan` / `planner run` output, `planner send` input) and the
//! wire message ([`Trajectory`]) exist only at the edges: [`JointTrajectory::to_file`],
//! [`JointTrajectory::from_file`] and [`JointTrajectory::write_wire`].

use shared::msg::{CapacityError, ProcessParams, StartPolicy, Trajectory, TrajectoryFile, TrajectoryFileError};
use shared::spline::{BSpline, TimeScaling};

/// A joint trajectory (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrajectory {
    /// Joint names, in the order of the spline's dimensions (`member/joint`).
    pub joints: Vec<String>,
    /// Θ(s), s ∈ [0, 1].
    pub spline: BSpline,
    /// s(t).
    pub timing: TimeScaling,
    /// When it starts.
    pub start: StartPolicy,
    /// Process parameters applied when it starts (`None`: those in force stay).
    pub params: Option<ProcessParams>,
}

impl JointTrajectory {
    /// A trajectory with no parameters of its own.
    pub fn new(joints: &[String], spline: BSpline, timing: TimeScaling, start: StartPolicy) -> JointTrajectory {
        JointTrajectory { joints: joints.to_vec(), spline, timing, start, params: None }
    }

    /// Its duration T (s).
    pub fn duration_s(&self) -> f64 {
        self.timing.duration_s
    }

    /// The configuration at path parameter `s`.
    pub fn q_at(&self, s: f64) -> Vec<f64> {
        let mut q = vec![0.0; self.spline.dim()];
        self.spline.position(s, &mut q);
        q
    }

    /// Where it starts.
    pub fn start_q(&self) -> Vec<f64> {
        self.q_at(0.0)
    }

    /// Where it ends.
    pub fn end_q(&self) -> Vec<f64> {
        self.q_at(1.0)
    }

    /// The same path run backwards (mirrored knots, reversed control points; the time scaling
    /// is kept, so a symmetric profile gives the exact reverse motion).
    pub fn reversed(&self) -> JointTrajectory {
        let n = self.spline.dim();
        let m = self.spline.n_ctrl();
        let knots: Vec<f64> = self.spline.knots().iter().rev().map(|k| 1.0 - k).collect();
        let ctrl: Vec<f64> = (0..m).rev().flat_map(|i| self.spline.ctrl_point(i).to_vec()).collect();
        let spline = BSpline::new(self.spline.degree(), n, knots, ctrl).expect("a reversed valid spline is valid");
        JointTrajectory { spline, ..self.clone() }
    }

    /// With these parameters applied when it starts.
    pub fn with_params(mut self, params: Option<ProcessParams>) -> JointTrajectory {
        self.params = params;
        self
    }

    /// With this start policy.
    pub fn with_start(mut self, start: StartPolicy) -> JointTrajectory {
        self.start = start;
        self
    }

    /// As a JSON file.
    pub fn to_file(&self) -> TrajectoryFile {
        TrajectoryFile::from_spline(&self.spline, &self.joints, self.timing, self.start).with_params(self.params.as_ref())
    }

    /// From a JSON file (checked: the error names the field).
    pub fn from_file(f: &TrajectoryFile) -> Result<JointTrajectory, TrajectoryFileError> {
        let (spline, joints, timing, start) = f.to_parts()?;
        let params = f.wire_params()?;
        Ok(JointTrajectory { joints, spline, timing, start, params })
    }

    /// Into a wire message (capacities checked; header left to the sender).
    pub fn write_wire(&self, out: &mut Trajectory) -> Result<(), CapacityError> {
        let refs: Vec<&str> = self.joints.iter().map(String::as_str).collect();
        out.fill(&self.spline, &refs, self.timing, self.start)?;
        out.attach_params(self.params.as_ref());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::spline::TimeProfile;

    fn sample() -> JointTrajectory {
        let knots = vec![0.0, 0.0, 0.0, 0.0, 0.375, 1.0, 1.0, 1.0, 1.0];
        let ctrl = vec![0.0, 1.0, 0.2, 0.8, 0.5, 0.1, 0.9, -0.4, 1.2, 0.0];
        let sp = BSpline::new(3, 2, knots, ctrl).unwrap();
        let timing = TimeScaling::new(TimeProfile::Trapezoid { blend_fraction: 0.2 }, 2.5).unwrap();
        let names = vec!["a/j1".to_string(), "a/j2".to_string()];
        JointTrajectory::new(&names, sp, timing, StartPolicy::Queued).with_params(Some(ProcessParams::free()))
    }

    #[test]
    fn the_file_and_the_wire_carry_the_same_trajectory() {
        let t = sample();
        let back = JointTrajectory::from_file(&t.to_file()).unwrap();
        assert_eq!(back, t);
        let mut msg = Trajectory::boxed();
        t.write_wire(&mut msg).unwrap();
        msg.validate().unwrap();
        assert_eq!(msg.params().copied(), t.params);
        assert_eq!(msg.duration_s, 2.5);
        // The wire evaluates to the same positions.
        let mut q = [0.0; 2];
        for k in 0..=20 {
            let s = k as f64 / 20.0;
            msg.evaluate_s(s, 0, &mut q);
            let want = t.q_at(s);
            assert!((q[0] - want[0]).abs() < 1e-12 && (q[1] - want[1]).abs() < 1e-12, "s = {s}");
        }
    }

    #[test]
    fn reversed_runs_the_path_backwards() {
        let t = sample();
        let r = t.reversed();
        for k in 0..=40 {
            let s = k as f64 / 40.0;
            let (a, b) = (t.q_at(s), r.q_at(1.0 - s));
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12, "s = {s}: {a:?} vs {b:?}");
        }
        // Twice is the original (the knot 0.375 is exact in binary: 1 − (1 − u) = u).
        assert_eq!(r.reversed(), t);
    }
}
