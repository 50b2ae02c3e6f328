//! A dry run of a trajectory: everything the executor checks before accepting it, then the
//! interpolation it would run, cycle by cycle, without a robot.
//!
//! Checks: exactly the daemon's ([`crate::ingest::Checker::prepare`] with the cell's joints
//! and limits and the settings' `[limits]` duration bounds): the message validates (counts,
//! knots, finite values, timing, start policy), its duration is within bounds, every joint
//! name is a joint of the cell, and the position, speed and acceleration limits hold (the
//! bounds the planner times trajectories with). Then it evaluates q, q̇, q̈ at every cycle of
//! the loop rate, reading the message in place, and reports the peaks per joint and the
//! evaluation time per cycle.
//!
//! Bounded work: the duration bound caps the cycles; beyond [`MAX_EVAL_CYCLES`] (a fast loop
//! rate over a long move) every k-th cycle is evaluated, k the least that fits, and the report
//! says so. Memory is O(evaluated cycles) for the timing percentiles.

use std::time::Instant;

use shared::config::Cell;
use shared::kinematics::JointLimits;
use shared::msg::{Trajectory, TrajectoryFile};

use crate::ingest::{Checker, DurationBounds};
use crate::interpolator::Prepared;

/// The most cycles a dry run evaluates (about a second of work, 32 MB of timings).
pub const MAX_EVAL_CYCLES: usize = 4_000_000;

/// Per-joint peaks of the interpolated motion.
#[derive(Debug, Clone)]
pub struct JointPeaks {
    /// Joint name.
    pub name: String,
    /// Position range reached.
    pub min: f64,
    /// Position range reached.
    pub max: f64,
    /// Largest |q̇| (rad/s or m/s).
    pub speed: f64,
    /// Its limit.
    pub speed_limit: f64,
    /// Largest |q̈|.
    pub acceleration: f64,
}

/// What a dry run found.
#[derive(Debug, Clone)]
pub struct DryRun {
    /// Duration (s).
    pub duration_s: f64,
    /// Cycles at the loop rate.
    pub cycles: usize,
    /// Every `stride`-th cycle was evaluated (1: all; see [`MAX_EVAL_CYCLES`]).
    pub stride: usize,
    /// Joint peaks.
    pub joints: Vec<JointPeaks>,
    /// Median evaluation time per cycle (ns).
    pub eval_median_ns: f64,
    /// 99th percentile evaluation time per cycle (ns).
    pub eval_p99_ns: f64,
}

/// Loads, checks as the daemon checks (`durations`: the settings' `[limits]`) and
/// interpolates `text` (a trajectory file) for `cell` at `rate_hz`.
pub fn dry_run(text: &str, cell: &Cell, durations: DurationBounds, rate_hz: f64) -> Result<DryRun, String> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1e6) {
        return Err(format!("rate {rate_hz} Hz must be within (0, 1e6]"));
    }
    let file = TrajectoryFile::from_json(text).map_err(|e| e.to_string())?;
    let mut msg = Trajectory::boxed();
    file.to_wire(&mut msg).map_err(|e| e.to_string())?;
    let names = cell.ensemble.joint_names().to_vec();
    let checker = Checker::new(names.clone(), cell.ensemble.limits().to_vec())?.with_durations(durations);
    let mut buf = Prepared::with_capacity(shared::msg::MAX_CTRL);
    checker.prepare(&msg, &mut buf).map_err(|r| {
        let what = r.describe(&msg, &names);
        match r {
            crate::ingest::Rejection::UnknownJoint { .. } => format!("rejected: {what} (cell '{}')", cell.config.name),
            crate::ingest::Rejection::Limit(v) => format!("rejected: joint {} '{}': {v}", v.joint, msg.joint_name(v.joint)),
            _ => format!("rejected: {what}"),
        }
    })?;
    let n = msg.n_joints as usize;
    let limits: Vec<JointLimits> = (0..n).map(|k| cell.ensemble.limits()[buf.map[k]]).collect();
    let period = 1.0 / rate_hz;
    // Finite and at most `durations.max_s` here, so this is bounded.
    let cycles = (msg.duration_s / period).ceil() as usize + 1;
    let stride = cycles.div_ceil(MAX_EVAL_CYCLES).max(1);
    let mut out = vec![0.0; 3 * n];
    let mut peaks: Vec<JointPeaks> = (0..n)
        .map(|j| JointPeaks {
            name: msg.joint_name(j).to_string(),
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            speed: 0.0,
            speed_limit: limits[j].velocity,
            acceleration: 0.0,
        })
        .collect();
    let mut times = Vec::with_capacity(cycles.div_ceil(stride) + 1);
    // The last cycle (t = T) is always evaluated.
    for k in (0..cycles).step_by(stride).chain((!(cycles - 1).is_multiple_of(stride)).then_some(cycles - 1)) {
        let t = (k as f64 * period).min(msg.duration_s);
        let t0 = Instant::now();
        msg.evaluate_t(t, 2, &mut out);
        times.push(t0.elapsed().as_nanos() as f64);
        for (j, p) in peaks.iter_mut().enumerate() {
            p.min = p.min.min(out[j]);
            p.max = p.max.max(out[j]);
            p.speed = p.speed.max(out[n + j].abs());
            p.acceleration = p.acceleration.max(out[2 * n + j].abs());
        }
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Ok(DryRun {
        duration_s: msg.duration_s,
        cycles,
        stride,
        joints: peaks,
        eval_median_ns: times[times.len() / 2],
        eval_p99_ns: times[(times.len() * 99 / 100).min(times.len() - 1)],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::embedded::FileRef;

    /// A one-joint move of `duration_s` on the default cell's first joint, from `q0` to `q1`.
    fn file(cell: &Cell, duration_s: f64, q0: f64, q1: f64) -> String {
        let name = &cell.ensemble.joint_names()[0];
        let d = q1 - q0;
        let ctrl = [q0, q0 + d / 3.0, q0 + 2.0 * d / 3.0, q1];
        format!(
            r#"{{"duration_s": {duration_s:e}, "timing": {{"profile": "quintic"}}, "start": "now",
                "joints": [{{"name": "{name}", "degree": 3, "knots": [0,0,0,0,1,1,1,1], "control_points": {ctrl:?}}}]}}"#
        )
    }

    /// The dry run refuses what the daemon refuses, quickly: durations outside the bounds
    /// (1e-300 s made NaN, 2e5 s hung, 1e9 s tried to allocate 8 TB, 1e300 s panicked), naming
    /// the field and the bound; it accepts a plain move and counts its cycles.
    #[test]
    fn extreme_durations_are_refused_quickly_naming_the_field() {
        let cell = Cell::load(&FileRef::default_cell()).unwrap();
        let q0 = cell.home[0];
        for (d, which) in
            [(1e-300, "min_duration_s"), (2e5, "max_duration_s"), (1e9, "max_duration_s"), (1e300, "max_duration_s")]
        {
            for (a, b) in [(q0, q0), (q0, q0 + 0.01)] {
                let t = Instant::now();
                let e = dry_run(&file(&cell, d, a, b), &cell, DurationBounds::default(), 1000.0).unwrap_err();
                assert!(t.elapsed().as_secs_f64() < 0.5, "{d}: {:?}", t.elapsed());
                assert!(e.contains("duration_s") && e.contains(which) && e.contains(&format!("{d:e}")), "{d}: {e}");
            }
        }
        let r = dry_run(&file(&cell, 2.0, q0, q0 + 0.01), &cell, DurationBounds::default(), 1000.0).unwrap();
        assert_eq!((r.cycles, r.stride), (2001, 1));
        // The daemon's speed check: 1 rad in 1 ms is far beyond any joint's limit.
        let e = dry_run(&file(&cell, 1e-3, q0, q0 + 1.0), &cell, DurationBounds::default(), 1000.0).unwrap_err();
        assert!(e.contains("rejected: joint 0") && e.contains("Velocity"), "{e}");
    }

    /// Work is bounded: the longest accepted move at a fast rate evaluates at most
    /// `MAX_EVAL_CYCLES`, with the last cycle included.
    #[test]
    fn long_moves_at_fast_rates_are_evaluated_with_a_stride() {
        let cell = Cell::load(&FileRef::default_cell()).unwrap();
        let q0 = cell.home[0];
        let bounds = DurationBounds { min_s: 1e-3, max_s: 100.0 };
        let r = dry_run(&file(&cell, 100.0, q0, q0 + 0.01), &cell, bounds, 100_000.0).unwrap();
        assert_eq!(r.cycles, 10_000_001);
        assert_eq!(r.stride, 3);
        assert!((r.joints[0].max - (q0 + 0.01)).abs() < 1e-12, "the end is evaluated: {}", r.joints[0].max);
        let e = dry_run(&file(&cell, 100.0, q0, q0), &cell, bounds, f64::INFINITY).unwrap_err();
        assert!(e.contains("rate"), "{e}");
    }
}
