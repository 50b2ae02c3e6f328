//! The stages of [`super::plan`] over one plan state: resolution (eq 4.22), IK along the
//! path (with collision, Algorithm 3 step 4), spline size (eq 4.23), seed fit (eq 4.24),
//! refinement rounds with dense validation and collision (Algorithm 2, Table 4.1's sequence),
//! time scaling. Each stage either advances the state or stops the plan with an outcome
//! ([`Stop`]): infeasible (which constraint, at which samples), out of time, or an error (bad
//! input, a bug).

use std::time::{Duration, Instant};

use shared::msg::{StartPolicy, Trajectory};
use shared::spline::{BSpline, FitOptions, Quantity, TimeProfile, TimeScaling, fit, min_duration, min_duration_detail};

use super::refine::{LmSettings, Objective, Refiner, Samples};
use super::scenario::{Scenario, ScenarioError};
use super::validate::{self, Validation};
use super::{
    CollisionFigures, Constraint, DEGREE, IkFigures, Infeasible, MAX_ROUNDS, Plan, PlanError, PlanReport, Round, StageTimes,
    TimedOut, TimingFigures, clamp_ctrl, contacts_at, estimate_sizes, ik_along, lateral_slip, merge_samples, objective, regrow,
    resolution, time_profile, wire_capacity,
};
use crate::collision::Clearance;
use crate::trajectory::JointTrajectory;

/// Why a stage ended the plan.
pub(super) enum Stop {
    /// A constraint cannot be met.
    Infeasible(Infeasible),
    /// The time limit ran out.
    TimedOut(TimedOut),
    /// Bad input or a bug.
    Error(PlanError),
}

impl From<PlanError> for Stop {
    fn from(e: PlanError) -> Self {
        Stop::Error(e)
    }
}

fn internal(e: impl core::fmt::Display) -> Stop {
    Stop::Error(PlanError::Internal(e.to_string()))
}

/// Everything the stages know and make.
pub(super) struct PlanState<'a> {
    sc: &'a Scenario,
    progress: &'a mut dyn FnMut(&str),
    t0: Instant,
    deadline: Instant,
    times: StageTimes,
    /// Curvature-derivative peaks and the initial samples.
    peaks: usize,
    s0: Vec<f64>,
    /// IK solutions at `s0` (sample-major) and their figures.
    q_ik: Vec<f64>,
    ik: IkFigures,
    /// Size estimate, capacity, current size.
    n_seg: usize,
    n_cp: usize,
    cap: usize,
    n_ctrl: usize,
    n_ctrl_seed: usize,
    /// The spline being refined.
    spline: BSpline,
    obj1: Objective,
    seed: Validation,
    vmax: Vec<f64>,
    amax: Vec<f64>,
    profile: TimeProfile,
    seed_limit_s: f64,
    fk_calls: usize,
    /// The optimiser's samples, the rounds so far, and the collision state.
    s_opt: Vec<f64>,
    rounds: Vec<Round>,
    collision_active: bool,
    last_clearance: Option<Clearance>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl<'a> PlanState<'a> {
    /// Stages 1 and 2: the sampling resolution (eq 4.22) and IK at the samples, with
    /// collision where IK put bodies in contact.
    pub(super) fn sample_and_solve(sc: &'a Scenario, progress: &'a mut dyn FnMut(&str)) -> Result<PlanState<'a>, Stop> {
        let t0 = Instant::now();
        let cfg = &sc.config.solver;
        let deadline = t0 + Duration::from_secs_f64(cfg.time_limit_s);
        let mut times = StageTimes::default();
        let t = Instant::now();
        let (peaks, m) = resolution(&sc.paths, cfg.samples_per_peak, cfg.max_sample_spacing_m);
        let s0: Vec<f64> = (0..m).map(|k| k as f64 / (m - 1) as f64).collect();
        times.resolution_ms = ms(t);
        progress(&format!("resolution: {peaks} curvature peaks → {m} samples"));
        let t = Instant::now();
        let (q_ik, ik) = ik_along(sc, &s0, deadline, progress)?;
        times.ik_ms = ms(t);
        let e = &sc.cell.ensemble;
        let n = e.dof();
        let obj1 = objective(sc, false);
        let placeholder = BSpline::new(1, n, vec![0.0, 0.0, 1.0, 1.0], vec![0.0; 2 * n]).map_err(internal)?;
        let mut st = PlanState {
            sc,
            progress,
            t0,
            deadline,
            times,
            peaks,
            s0,
            q_ik,
            ik,
            n_seg: 1,
            n_cp: DEGREE + 1,
            cap: 0,
            n_ctrl: 0,
            n_ctrl_seed: 0,
            spline: placeholder,
            vmax: obj1.vmax.clone(),
            obj1,
            seed: Validation::default(),
            amax: Vec::new(),
            profile: TimeProfile::Linear,
            seed_limit_s: 0.0,
            fk_calls: 0,
            s_opt: Vec::new(),
            rounds: Vec::new(),
            collision_active: false,
            last_clearance: None,
        };
        st.ik_with_collision()?;
        Ok(st)
    }

    /// Stage 2b, IK with collision (Algorithm 3, step 4): where the IK solutions put bodies in
    /// contact, all samples are re-solved at once with pose and collision rows, over the
    /// piecewise-linear joint path through them (one control point per sample).
    fn ik_with_collision(&mut self) -> Result<(), Stop> {
        let sc = self.sc;
        let Some(model) = &sc.collision else { return Ok(()) };
        let e = &sc.cell.ensemble;
        let (n, m) = (e.dof(), self.s0.len());
        let t = Instant::now();
        let touching = contacts_at(model, e, &self.q_ik, m);
        if touching > 0 {
            let mut knots = vec![0.0];
            knots.extend_from_slice(&self.s0);
            knots.push(1.0);
            let mut lin = BSpline::new(1, n, knots, self.q_ik.clone()).map_err(internal)?;
            let samples = Samples::new(&sc.paths, self.s0.clone());
            let mut r = Refiner::new(e, &sc.paths, objective(sc, false), 1, lin.knots(), &samples).with_collision(model);
            let lm = LmSettings { max_iterations: 60, rel_tolerance: 1e-4, pose_tolerance_m: 0.0, deadline: self.deadline };
            let rep = r.run(&mut lin, &samples, lm);
            self.ik.fk_calls += rep.fk_calls;
            let after = contacts_at(model, e, lin.ctrl(), m);
            (self.progress)(&format!(
                "IK with collision: {touching} of {m} samples in contact → {after} ({} LM iterations, pose within {:.3} mm)",
                rep.iterations,
                rep.max_position_error_m * 1e3
            ));
            self.ik.samples_in_contact = [touching, after];
            self.q_ik.copy_from_slice(lin.ctrl());
        }
        self.times.collision_ms += ms(t);
        Ok(())
    }

    /// Stages 3 and 4: the spline size (eq 4.23) and the seed fit through the IK solutions
    /// (eq 4.24), clamped into the limits, with its dense check and the fastest timing the
    /// seed would allow.
    pub(super) fn size_and_seed(&mut self) -> Result<(), Stop> {
        let sc = self.sc;
        let cfg = &sc.config.solver;
        let e = &sc.cell.ensemble;
        let (n, m) = (e.dof(), self.s0.len());
        let t = Instant::now();
        (self.n_seg, self.n_cp) = estimate_sizes(&self.q_ik, m, n);
        self.cap = wire_capacity(n).min(cfg.max_ctrl);
        if self.cap < DEGREE + 1 {
            return Err(Stop::Infeasible(Infeasible {
                constraint: Constraint::Capacity,
                samples: Vec::new(),
                unreachable: Vec::new(),
                detail: format!("{n} joints do not fit the trajectory message ({} at most)", shared::msg::MAX_DOF),
            }));
        }
        if m < DEGREE + 1 {
            return Err(internal(format!("{m} samples are too few for a cubic spline")));
        }
        self.n_ctrl = (self.n_seg * (self.n_cp - DEGREE) + DEGREE).clamp(DEGREE + 1, self.cap.min(m));
        self.times.estimate_ms = ms(t);
        (self.progress)(&format!(
            "estimate: N_seg {}, N_cp {} → {} control points per joint",
            self.n_seg, self.n_cp, self.n_ctrl
        ));
        let t = Instant::now();
        let (mut spline, _) =
            fit(&self.s0, &self.q_ik, n, DEGREE, self.n_ctrl, FitOptions { fix_endpoints: true, smoothing: 0.0 })
                .map_err(internal)?;
        clamp_ctrl(&mut spline, &self.obj1);
        self.spline = spline;
        self.n_ctrl_seed = self.n_ctrl;
        self.times.fit_ms = ms(t);
        let t = Instant::now();
        self.seed =
            validate::check(e, &sc.paths, &self.spline, self.dense(m), cfg.position_tolerance_m, cfg.orientation_tolerance_rad);
        self.times.validate_ms += ms(t);
        self.fk_calls = self.ik.fk_calls + self.seed.samples + self.seed.extra_samples;
        // Acceleration bounds: the URDF's, tightened by the scenario's where it gives one.
        let cap_a = sc.config.process.max_joint_acceleration.unwrap_or(f64::INFINITY);
        self.amax = e.limits().iter().map(|l| l.acceleration.min(cap_a)).collect();
        self.profile = time_profile(&sc.config.process)
            .map_err(|r| Stop::Error(PlanError::Scenario(ScenarioError { field: "process.profile".into(), reason: r })))?;
        self.seed_limit_s = min_duration(&self.spline, self.profile, &self.vmax, &self.amax).map_err(internal)?;
        (self.progress)(&format!(
            "seed: {} control points, tool up to {:.3} mm / {:.4} rad off the path",
            self.n_ctrl,
            self.seed.max_position_error_m * 1e3,
            self.seed.max_orientation_error_rad
        ));
        self.s_opt = self.s0.clone();
        Ok(())
    }

    /// Dense validation samples for `samples` optimiser samples.
    fn dense(&self, samples: usize) -> usize {
        (samples - 1) * self.sc.config.solver.check_density
    }

    /// Stage 5: successive refinement rounds (Algorithm 2) until the dense validation, the
    /// process constraints and the collision check all hold; returns the final validation.
    pub(super) fn refine(&mut self) -> Result<Validation, Stop> {
        if self.sc.config.solver.refinement == super::scenario::Refinement::SeedOnly {
            return self.seed_only();
        }
        loop {
            if let Some(v) = self.round()? {
                return Ok(v);
            }
        }
    }

    /// One refinement round: stage 1 (pose + time) and stage 2 (+ cyclic, non-holonomic);
    /// once collisions were found, stage 3 only (everything, warm-started). Then the dense
    /// check, and either done (`Some`), or more samples or control points for the next round.
    fn round(&mut self) -> Result<Option<Validation>, Stop> {
        let sc = self.sc;
        let cfg = &sc.config.solver;
        let e = &sc.cell.ensemble;
        let n = e.dof();
        let cyclic = sc.config.process.cyclic;
        let lm = LmSettings {
            max_iterations: 40,
            rel_tolerance: 1e-3,
            pose_tolerance_m: cfg.position_tolerance_m * 0.1,
            deadline: self.deadline,
        };
        let samples = Samples::new(&sc.paths, self.s_opt.clone());
        let t = Instant::now();
        let (st1, st2, st3) = if self.collision_active {
            let model = sc.collision.as_ref().ok_or_else(|| internal("collision stage without a model"))?;
            let mut r3 =
                Refiner::new(e, &sc.paths, objective(sc, true), DEGREE, self.spline.knots(), &samples).with_collision(model);
            (None, None, Some(r3.run(&mut self.spline, &samples, lm)))
        } else {
            let mut r1 = Refiner::new(e, &sc.paths, self.obj1.clone(), DEGREE, self.spline.knots(), &samples);
            let st1 = r1.run(&mut self.spline, &samples, lm);
            let st2 = (cyclic || sc.nonholonomic.is_some()).then(|| {
                let mut r2 = Refiner::new(e, &sc.paths, objective(sc, true), DEGREE, self.spline.knots(), &samples);
                r2.run(&mut self.spline, &samples, lm)
            });
            (Some(st1), st2, None)
        };
        for r in [st1, st2, st3].iter().flatten() {
            self.fk_calls += r.fk_calls;
        }
        self.times.refine_ms += ms(t);
        let t = Instant::now();
        let dense = self.dense(self.s_opt.len());
        let val = validate::check(e, &sc.paths, &self.spline, dense, cfg.position_tolerance_m, cfg.orientation_tolerance_rad);
        self.fk_calls += val.samples + val.extra_samples;
        self.times.validate_ms += ms(t);
        let last = st3.or(st2).or(st1).ok_or_else(|| internal("no refinement stage ran"))?;
        let iterations: usize = [st1, st2, st3].iter().flatten().map(|r| r.iterations).sum();
        (self.progress)(&format!(
            "round {}: {} control points, {} samples, {iterations} LM iterations{}: at the samples {:.3} mm, along the path {:.3} mm / {:.4} rad",
            self.rounds.len() + 1,
            self.n_ctrl,
            self.s_opt.len(),
            if self.collision_active { " (with collision)" } else { "" },
            last.max_position_error_m * 1e3,
            val.max_position_error_m * 1e3,
            val.max_orientation_error_rad
        ));
        self.rounds.push(Round {
            n_ctrl: self.n_ctrl,
            samples: self.s_opt.len(),
            stage1: st1,
            stage2: st2,
            stage3: st3,
            max_position_error_m: val.max_position_error_m,
            max_orientation_error_rad: val.max_orientation_error_rad,
        });
        let cyclic_ok = !cyclic || {
            let (a, b) = (self.q_at(0.0), self.q_at(1.0));
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6)
        };
        let slip = sc.nonholonomic.map(|j| lateral_slip(&self.spline, j, dense));
        let slip_ok = slip.is_none_or(|v| v <= sc.config.process.max_lateral_slip_m);
        if let Some(v) = slip {
            (self.progress)(&format!("non-holonomic base: {:.2} mm sideways slip over the path", v * 1e3));
        }
        let mut collision_bad = Vec::new();
        if val.ok && cyclic_ok && slip_ok {
            let Some(model) = &sc.collision else { return Ok(Some(val)) };
            let t = Instant::now();
            let (clr, bad) = model.check(e, &self.spline, dense);
            self.fk_calls += dense + 1;
            self.times.collision_ms += ms(t);
            (self.progress)(&format!(
                "collision: closest {:.1} mm ({} at s = {:.3}), {} samples in contact",
                clr.min_m * 1e3,
                clr.pair,
                clr.s,
                clr.colliding_samples
            ));
            let clear = clr.min_m > 0.0;
            self.last_clearance = Some(clr);
            if clear {
                return Ok(Some(val));
            }
            self.collision_active = true;
            collision_bad = bad;
        }
        // With collision rows on, a pose that cannot be met is collision avoidance and the
        // path contradicting each other: say which bodies were in the way.
        let obstruction = match (&self.last_clearance, self.collision_active) {
            (Some(c), true) => format!(
                " while avoiding collisions — the path is obstructed: {} touched at s = {:.3} before stage 3",
                c.pair, c.s
            ),
            _ => String::new(),
        };
        let best = format!(
            "best along the path {:.3} mm / {:.4} rad (tolerance {:.3} mm / {:.4} rad) with {} control points{obstruction}",
            val.max_position_error_m * 1e3,
            val.max_orientation_error_rad,
            cfg.position_tolerance_m * 1e3,
            cfg.orientation_tolerance_rad,
            self.n_ctrl
        );
        if last.timed_out || Instant::now() >= self.deadline {
            return Err(Stop::TimedOut(TimedOut { stage: "refinement", limit_s: cfg.time_limit_s, detail: best }));
        }
        if let Some(b) = &val.limit_breach {
            return Err(internal(format!("joint {} left its limits at s = {} ({})", b.joint, b.s, b.value)));
        }
        // What still fails, and where.
        let failing = || -> (Constraint, Vec<f64>) {
            if !val.ok && self.collision_active {
                // The path and collision avoidance contradict each other: the obstruction is
                // the constraint that cannot be met.
                let pair = self.last_clearance.as_ref().map_or(String::new(), |c| c.pair.clone());
                (Constraint::Collision { pair }, val.bad_s.clone())
            } else if !val.ok {
                (Constraint::PathTolerance, val.bad_s.clone())
            } else if !slip_ok {
                (Constraint::NonholonomicSlip, Vec::new())
            } else if !cyclic_ok {
                (Constraint::Cyclic, vec![0.0, 1.0])
            } else {
                let c = self.last_clearance.as_ref();
                (Constraint::Collision { pair: c.map_or(String::new(), |c| c.pair.clone()) }, c.map_or(Vec::new(), |c| vec![c.s]))
            }
        };
        if self.rounds.len() >= MAX_ROUNDS {
            let (constraint, samples) = failing();
            let what = match &constraint {
                Constraint::NonholonomicSlip => format!(
                    " ({:.1} mm sideways slip, process.max_lateral_slip_m = {})",
                    slip.unwrap_or(0.0) * 1e3,
                    sc.config.process.max_lateral_slip_m
                ),
                Constraint::Collision { .. } => self.last_clearance.as_ref().map_or(String::new(), |c| {
                    format!(" ({} touch at s = {:.3}, {} dense samples in contact)", c.pair, c.s, c.colliding_samples)
                }),
                _ => String::new(),
            };
            return Err(Stop::Infeasible(Infeasible {
                constraint,
                samples,
                unreachable: Vec::new(),
                detail: format!("{what} after {MAX_ROUNDS} rounds: {best}").trim_start().to_string(),
            }));
        }
        // Not met at the samples themselves: the spline lacks freedom; grow it (and keep at
        // least two samples per control point). Met at the samples but not between them:
        // sample where it fails.
        let at_samples = last.max_position_error_m > 0.5 * cfg.position_tolerance_m
            || last.max_orientation_error_rad > 0.5 * cfg.orientation_tolerance_rad;
        if !collision_bad.is_empty() {
            // Adaptive collision checking: a contact region the optimiser's samples miss gets
            // samples at its contact points and halfway to the neighbouring samples.
            let mut extra = Vec::new();
            for &b in &collision_bad {
                let i = self.s_opt.partition_point(|&v| v < b);
                let near = |j: usize| self.s_opt.get(j).is_some_and(|v| (v - b).abs() < 1e-9);
                if near(i) || (i > 0 && near(i - 1)) {
                    continue;
                }
                extra.push(b);
                if i > 0 && i < self.s_opt.len() {
                    extra.push(0.5 * (self.s_opt[i - 1] + b));
                    extra.push(0.5 * (b + self.s_opt[i]));
                }
            }
            if extra.is_empty() {
                // Every contact is at a sample already: the optimiser needs more freedom.
                if self.n_ctrl >= self.cap {
                    let pair = self.last_clearance.as_ref().map_or(String::new(), |c| c.pair.clone());
                    return Err(Stop::Infeasible(Infeasible {
                        constraint: Constraint::Collision { pair },
                        samples: collision_bad,
                        unreachable: Vec::new(),
                        detail: format!("contact remains with {} control points (the most that fit)", self.n_ctrl),
                    }));
                }
                self.grow(((self.n_ctrl as f64 * 1.5).ceil() as usize).min(self.cap))?;
            }
            self.s_opt = merge_samples(&self.s_opt, &extra);
        } else if at_samples || val.bad_s.is_empty() {
            if self.n_ctrl >= self.cap {
                let (constraint, samples) = failing();
                return Err(Stop::Infeasible(Infeasible {
                    constraint,
                    samples,
                    unreachable: Vec::new(),
                    detail: format!("{best}: no more control points fit (solver.max_ctrl or the message capacity {})", self.cap),
                }));
            }
            // Cubic splines converge like h³–h⁴: aim at half the tolerance in one step.
            let ratio = (last.max_position_error_m / (0.5 * cfg.position_tolerance_m))
                .max(last.max_orientation_error_rad / (0.5 * cfg.orientation_tolerance_rad));
            let factor = ratio.powf(1.0 / 3.0).clamp(1.25, 2.5);
            self.grow(((self.n_ctrl as f64 * factor).ceil() as usize).min(self.cap))?;
            let want = 2 * self.n_ctrl + 1;
            if self.s_opt.len() < want {
                let even: Vec<f64> = (0..want).map(|k| k as f64 / (want - 1) as f64).collect();
                self.s_opt = merge_samples(&self.s_opt, &even);
            }
        } else {
            // Midpoints of the intervals holding the bad spots, and the spots themselves.
            let mut extra = Vec::new();
            for &b in &val.bad_s {
                extra.push(b);
                let i = self.s_opt.partition_point(|&v| v < b);
                if i > 0 && i < self.s_opt.len() {
                    extra.push(0.5 * (self.s_opt[i - 1] + b));
                    extra.push(0.5 * (b + self.s_opt[i]));
                }
            }
            self.s_opt = merge_samples(&self.s_opt, &extra);
        }
        let _ = n;
        Ok(None)
    }

    /// Stage 5 without refinement (Algorithm 3): grow the seed fit through the IK solutions
    /// ×1.3 in control points until the dense check holds, then check collision.
    fn seed_only(&mut self) -> Result<Validation, Stop> {
        let sc = self.sc;
        let cfg = &sc.config.solver;
        let e = &sc.cell.ensemble;
        let (n, m) = (e.dof(), self.s0.len());
        let dense = self.dense(m);
        let mut val = self.seed.clone();
        let mut attempts = 1;
        while !val.ok {
            if Instant::now() >= self.deadline {
                return Err(Stop::TimedOut(TimedOut {
                    stage: "seed fit",
                    limit_s: cfg.time_limit_s,
                    detail: format!("{:.3} mm off the path with {} control points", val.max_position_error_m * 1e3, self.n_ctrl),
                }));
            }
            if self.n_ctrl >= self.cap.min(m) {
                return Err(Stop::Infeasible(Infeasible {
                    constraint: Constraint::PathTolerance,
                    samples: val.bad_s.clone(),
                    unreachable: Vec::new(),
                    detail: format!(
                        "{} control points (as many as samples, or the most that fit) still leave the tool {:.3} mm off the path (tolerance {:.3} mm): use a smaller sample spacing",
                        self.n_ctrl,
                        val.max_position_error_m * 1e3,
                        cfg.position_tolerance_m * 1e3
                    ),
                }));
            }
            self.n_ctrl = ((self.n_ctrl as f64 * 1.3).ceil() as usize).min(self.cap.min(m));
            let t = Instant::now();
            let opts = FitOptions { fix_endpoints: true, smoothing: 0.0 };
            let (mut spline, _) = fit(&self.s0, &self.q_ik, n, DEGREE, self.n_ctrl, opts).map_err(internal)?;
            clamp_ctrl(&mut spline, &self.obj1);
            self.spline = spline;
            self.times.fit_ms += ms(t);
            let t = Instant::now();
            val = validate::check(e, &sc.paths, &self.spline, dense, cfg.position_tolerance_m, cfg.orientation_tolerance_rad);
            self.fk_calls += val.samples + val.extra_samples;
            self.times.validate_ms += ms(t);
            attempts += 1;
            (self.progress)(&format!(
                "fit {} control points per joint: tool up to {:.3} mm off the path",
                self.n_ctrl,
                val.max_position_error_m * 1e3
            ));
        }
        if let Some(b) = &val.limit_breach {
            return Err(internal(format!("joint {} left its limits at s = {} ({})", b.joint, b.s, b.value)));
        }
        self.rounds.push(Round {
            n_ctrl: self.n_ctrl,
            samples: m,
            stage1: None,
            stage2: None,
            stage3: None,
            max_position_error_m: val.max_position_error_m,
            max_orientation_error_rad: val.max_orientation_error_rad,
        });
        let _ = attempts;
        if let Some(model) = &sc.collision {
            let t = Instant::now();
            let (clr, bad) = model.check(e, &self.spline, dense);
            self.fk_calls += dense + 1;
            self.times.collision_ms += ms(t);
            (self.progress)(&format!("collision: closest {:.1} mm ({} at s = {:.3})", clr.min_m * 1e3, clr.pair, clr.s));
            let clear = clr.min_m > 0.0;
            let pair = clr.pair.clone();
            self.last_clearance = Some(clr);
            if !clear {
                return Err(Stop::Infeasible(Infeasible {
                    constraint: Constraint::Collision { pair },
                    samples: bad,
                    unreachable: Vec::new(),
                    detail: "the seed touches (solver.refinement = \"seed_only\" checks collision but does not avoid it; use \"full\")".into(),
                }));
            }
        }
        Ok(val)
    }

    /// More control points for the same curve (Algorithm 2's N_cp growth).
    fn grow(&mut self, n_ctrl: usize) -> Result<(), Stop> {
        self.n_ctrl = n_ctrl;
        self.spline = regrow(&self.spline, n_ctrl)?;
        clamp_ctrl(&mut self.spline, &self.obj1);
        Ok(())
    }

    fn q_at(&self, s: f64) -> Vec<f64> {
        let mut q = vec![0.0; self.spline.dim()];
        self.spline.position(s, &mut q);
        q
    }

    /// Stage 6: the time scaling — the feed speed along the first path at cruise, slowed
    /// where the joint speed or acceleration limits demand — checked as the executor checks
    /// it; and the plan with its report.
    pub(super) fn time_and_finish(mut self, validation: Validation) -> Result<Plan, Stop> {
        let sc = self.sc;
        let e = &sc.cell.ensemble;
        let n = e.dof();
        // The last dense check is the final one (exact primitives, parry3d).
        let collision = sc.collision.as_ref().map(|model| CollisionFigures {
            bodies: model.bodies.len(),
            spheres: model.spheres(),
            pairs: model.pairs.len(),
            margin_m: model.margin_m,
            exact: self.last_clearance.clone().unwrap_or_default(),
            unattached: model.unattached.clone(),
        });
        let t = Instant::now();
        let profile = self.profile;
        let limit = min_duration_detail(&self.spline, profile, &self.vmax, &self.amax).map_err(internal)?;
        let t_limits = limit.duration_s;
        let limits_name = match limit.set_by {
            Some((j, Quantity::Acceleration)) => format!("joint acceleration limits ({})", e.joint_names()[j]),
            Some((j, _)) => format!("joint speed limits ({})", e.joint_names()[j]),
            None => "joint speed limits".to_string(),
        };
        let pr = &sc.config.process;
        let length = sc.paths[0].curve.length();
        let t_feed = length * profile.peak_rate() / pr.tool_speed_mps;
        let duration = t_feed.max(t_limits).max(1e-3);
        let cruise = length * profile.peak_rate() / duration;
        if pr.min_tool_speed_mps > 0.0 && length > 0.0 && cruise < pr.min_tool_speed_mps {
            return Err(Stop::Infeasible(Infeasible {
                constraint: Constraint::MinFeed,
                samples: Vec::new(),
                unreachable: Vec::new(),
                detail: format!(
                    "process.min_tool_speed_mps = {}: the {limits_name} allow a cruise feed of {cruise:.4} m/s at most ({t_limits:.2} s for {length:.3} m)",
                    pr.min_tool_speed_mps
                ),
            }));
        }
        let timing = TimeScaling::new(profile, duration).map_err(internal)?;
        let trajectory = JointTrajectory::new(e.joint_names(), self.spline.clone(), timing, StartPolicy::Now);
        let mut msg = Trajectory::boxed();
        trajectory.write_wire(&mut msg).map_err(internal)?;
        msg.validate().map_err(internal)?;
        msg.check_limits(e.limits()).map_err(internal)?;
        self.times.timing_ms = ms(t);
        self.times.total_ms = ms(self.t0);
        let timing_fig = TimingFigures {
            duration_s: duration,
            feed_duration_s: t_feed,
            limit_duration_s: t_limits,
            limited_by: if t_feed >= t_limits { "feed speed".into() } else { limits_name },
            cruise_speed_mps: cruise,
            seed_limit_duration_s: self.seed_limit_s,
        };
        (self.progress)(&format!(
            "done in {:.0} ms: {:.2} s trajectory ({}), tool within {:.3} mm",
            self.times.total_ms,
            duration,
            timing_fig.limited_by,
            validation.max_position_error_m * 1e3
        ));
        let report = PlanReport {
            scenario: sc.config.name.clone(),
            file: sc.file.display(),
            cell: sc.cell.config.name.clone(),
            joints: n,
            paths: sc.paths.len(),
            path_length_m: length,
            curvature_peaks: self.peaks,
            samples_initial: self.s0.len(),
            samples_final: self.s_opt.len(),
            n_seg_estimate: self.n_seg,
            n_cp_estimate: self.n_cp,
            n_ctrl_seed: self.n_ctrl_seed,
            n_ctrl: self.n_ctrl,
            ik: self.ik,
            seed: self.seed,
            rounds: self.rounds,
            validation,
            timing: timing_fig,
            min_clearance_m: collision.as_ref().map(|c| c.exact.min_m),
            collision,
            fk_calls: self.fk_calls,
            stage_ms: self.times,
        };
        Ok(Plan { report, spline: self.spline, timing, trajectory, ik_samples: (self.s0, self.q_ik), samples: self.s_opt })
    }
}
