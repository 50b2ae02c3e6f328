//! The baselines of section 4.4 (Tables 4.3, 4.6), run on the same scenario and samples as
//! the planner so the comparison is like for like:
//! - **IK + linear**: the IK solutions joined by straight lines in joint space;
//! - **IK + spline**: a least-squares cubic fit through them with the planner's final number
//!   of control points (what the seed stage alone gives);
//! - **single stage**: the same optimiser with every term at once from a constant seed at
//!   the start configuration, no IK, no staging, no adaptive samples (Table 4.6, column 1).

use std::time::{Duration, Instant};

use serde::Serialize;
use shared::spline::{BSpline, FitOptions, fit};

use super::refine::{LmSettings, Refiner, Samples};
use super::scenario::Scenario;
use super::{DEGREE, Plan, objective, validate};

/// One baseline's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct BaselineResult {
    /// Which.
    pub method: String,
    /// Control points per joint (linear: one per IK sample).
    pub n_ctrl: usize,
    /// Worst position error along the path (m), checked like the planner's output.
    pub max_position_error_m: f64,
    /// Mean position error (m).
    pub mean_position_error_m: f64,
    /// Worst orientation error (rad).
    pub max_orientation_error_rad: f64,
    /// Whether every tolerance holds (collision not included; see `clearance_m`).
    pub ok: bool,
    /// Smallest exact clearance along the path (m), when the scenario checks collisions.
    pub clearance_m: Option<f64>,
    /// Wall time beyond the shared IK (ms).
    pub time_ms: f64,
}

fn result(method: &str, n_ctrl: usize, v: &validate::Validation, time_ms: f64, clearance_m: Option<f64>) -> BaselineResult {
    let mean = v.paths.iter().map(|p| p.mean_position_error_m).fold(0.0, f64::max);
    BaselineResult {
        method: method.into(),
        n_ctrl,
        max_position_error_m: v.max_position_error_m,
        mean_position_error_m: mean,
        max_orientation_error_rad: v.max_orientation_error_rad,
        ok: v.ok,
        clearance_m,
        time_ms,
    }
}

/// Runs the three baselines for a finished `plan` of `sc`; the single-stage run gets
/// `time_limit` at most.
pub fn run(sc: &Scenario, plan: &Plan, time_limit: Duration) -> Vec<BaselineResult> {
    let e = &sc.cell.ensemble;
    let n = e.dof();
    let cfg = &sc.config.solver;
    let (s, q) = &plan.ik_samples;
    let m = s.len();
    let dense = plan.report.validation.samples - 1;
    let check = |sp: &BSpline| validate::check(e, &sc.paths, sp, dense, cfg.position_tolerance_m, cfg.orientation_tolerance_rad);
    let clear = |sp: &BSpline| sc.collision.as_ref().map(|m| m.check(e, sp, dense).0.min_m);
    let mut out = Vec::new();

    // IK + linear: degree 1, knots at the samples.
    let t = Instant::now();
    let mut knots = vec![0.0];
    knots.extend_from_slice(s);
    knots.push(1.0);
    if let Ok(lin) = BSpline::new(1, n, knots, q.clone()) {
        let v = check(&lin);
        out.push(result("IK + linear interpolation", m, &v, t.elapsed().as_secs_f64() * 1e3, clear(&lin)));
    }

    // IK + spline with the planner's control points.
    let t = Instant::now();
    let n_ctrl = plan.report.n_ctrl.min(m);
    if let Ok((sp, _)) = fit(s, q, n, DEGREE, n_ctrl, FitOptions { fix_endpoints: true, smoothing: 0.0 }) {
        let v = check(&sp);
        out.push(result("IK + spline fit (same N_cp)", n_ctrl, &v, t.elapsed().as_secs_f64() * 1e3, clear(&sp)));
    }

    // Single stage from a constant seed.
    let t = Instant::now();
    let ctrl: Vec<f64> = (0..plan.report.n_ctrl).flat_map(|_| sc.start.iter().copied()).collect();
    if let Ok(mut sp) = BSpline::new(DEGREE, n, plan.spline.knots().to_vec(), ctrl) {
        let samples = Samples::new(&sc.paths, plan.samples.clone());
        let mut r = Refiner::new(e, &sc.paths, objective(sc, true), DEGREE, sp.knots(), &samples);
        if let Some(model) = &sc.collision {
            r = r.with_collision(model);
        }
        let st = LmSettings {
            max_iterations: 400,
            rel_tolerance: 1e-9,
            pose_tolerance_m: cfg.position_tolerance_m * 0.1,
            deadline: Instant::now() + time_limit,
        };
        r.run(&mut sp, &samples, st);
        let v = check(&sp);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        out.push(result("single stage, constant seed", plan.report.n_ctrl, &v, ms, clear(&sp)));
    }
    out
}
