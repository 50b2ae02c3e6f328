//! Time scaling s(t) over a duration T: the map from time to the path parameter.
//!
//! A profile is a normalised `σ(τ)`, τ = t/T ∈ [0, 1], with σ(0) = 0 and σ(1) = 1; then
//! `s(t) = σ(t/T)`, `ṡ = σ'/T`, `s̈ = σ''/T²`, `s⃛ = σ'''/T³`. Joint derivatives follow by the
//! chain rule: `q̇ = q' ṡ`, `q̈ = q'' ṡ² + q' s̈`, `q⃛ = q''' ṡ³ + 3 q'' ṡ s̈ + q' s⃛`
//! (primes are d/ds).
//!
//! # Speed bounds
//! [`speed_bounds`] gives, per joint, an upper bound `V_j` on `|q̇_j|·T` over the whole motion,
//! so that the speed limit holds for every `T ≥ V_j / v_max,j`. On each knot span `[a, b]`
//! it takes `max |q'_j|` over the span times `max σ'` over the span's τ-range (σ' is unimodal
//! with its peak at τ = ½ for every profile here). For degree ≤ 3, `q'` is a polynomial of
//! degree ≤ 2 on the span and its maximum is found exactly (ends and vertex); above degree 3
//! the derivative's control polygon bounds it (convex hull). The planner's [`min_duration`]
//! and the executor's limit check use this same function, so a trajectory timed by one is
//! accepted by the other.
//!
//! # Acceleration bounds
//! `q̈ = g''(τ) / T²` with `g = q ∘ σ`: [`accel_bounds`] gives `A_j ≥ max |g_j''|`, exact per
//! knot span and profile phase to 1e-12 relative (composition of the power forms and a
//! Bernstein branch and bound; the math is in the `accel` module), so `|q̈_j| ≤ a_j` for every
//! `T ≥ √(A_j / a_j)`. The knots are values of s and lie at τ = σ⁻¹(u), which is where the
//! span pieces start and end. Planner ([`min_duration`]) and executor (the wire message's
//! check and [`super::ControlTable::check_within`]) use the same bound.

use super::accel::accel_bounds_with;
use super::basis::{BasisDerivs, MAX_DEGREE, MAX_ORDER, basis_derivs};
use super::{BSpline, SplineError};

/// Shape of the time scaling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeProfile {
    /// Constant ṡ = 1/T (constant path speed; starts and stops abruptly).
    Linear,
    /// `σ = 10τ³ − 15τ⁴ + 6τ⁵`: zero speed and acceleration at both ends.
    Quintic,
    /// Constant acceleration for a fraction of T at each end, constant speed in between.
    Trapezoid {
        /// Fraction of T spent accelerating (and again decelerating), in (0, 0.5].
        blend_fraction: f64,
    },
}

/// A time profile by name, as configuration files write it (`"linear"`, `"quintic"`,
/// `"trapezoid"`); the trapezoid's blend fraction is a field of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ProfileKind {
    /// Constant ṡ.
    Linear,
    /// Quintic smoothstep.
    Quintic,
    /// Constant acceleration at both ends, constant speed between.
    #[default]
    Trapezoid,
}

impl ProfileKind {
    /// The profile, with `blend_fraction` for the trapezoid.
    pub fn with_blend(self, blend_fraction: f64) -> TimeProfile {
        match self {
            ProfileKind::Linear => TimeProfile::Linear,
            ProfileKind::Quintic => TimeProfile::Quintic,
            ProfileKind::Trapezoid => TimeProfile::Trapezoid { blend_fraction },
        }
    }
}

impl TimeProfile {
    /// The profile a configuration names ("linear", "quintic", "trapezoid"; the blend fraction
    /// applies to the trapezoid). The error reads "'name' is not one of …".
    pub fn from_name(name: &str, blend_fraction: f64) -> Result<TimeProfile, String> {
        match name {
            "linear" => Ok(TimeProfile::Linear),
            "quintic" => Ok(TimeProfile::Quintic),
            "trapezoid" => Ok(TimeProfile::Trapezoid { blend_fraction }),
            other => Err(format!("'{other}' is not one of linear, quintic, trapezoid")),
        }
    }

    /// σ, σ', σ'', σ''' at τ (clamped to [0, 1]).
    pub fn eval(&self, tau: f64) -> [f64; 4] {
        let t = tau.clamp(0.0, 1.0);
        match *self {
            TimeProfile::Linear => [t, 1.0, 0.0, 0.0],
            TimeProfile::Quintic => {
                let (t2, t3) = (t * t, t * t * t);
                [
                    10.0 * t3 - 15.0 * t2 * t2 + 6.0 * t3 * t2,
                    30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2,
                    60.0 * t - 180.0 * t2 + 120.0 * t3,
                    60.0 - 360.0 * t + 360.0 * t2,
                ]
            }
            TimeProfile::Trapezoid { blend_fraction: f } => {
                let vc = 1.0 / (1.0 - f);
                let a = vc / f;
                if t < f {
                    [0.5 * a * t * t, a * t, a, 0.0]
                } else if t <= 1.0 - f {
                    [0.5 * a * f * f + vc * (t - f), vc, 0.0, 0.0]
                } else {
                    let u = 1.0 - t;
                    [1.0 - 0.5 * a * u * u, a * u, -a, 0.0]
                }
            }
        }
    }

    /// `σ'(σ⁻¹(s))`: the rate of the path parameter, per unit duration, where the path is at
    /// `s`. Exact for linear and trapezoid (closed-form inverse); for the quintic a safeguarded
    /// Newton iteration to machine precision.
    pub fn rate_at_s(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        match *self {
            TimeProfile::Linear => 1.0,
            TimeProfile::Trapezoid { blend_fraction: f } => {
                let vc = 1.0 / (1.0 - f);
                let a = vc / f;
                let sf = 0.5 * a * f * f;
                if s < sf {
                    a * (2.0 * s / a).sqrt()
                } else if s <= 1.0 - sf {
                    vc
                } else {
                    a * (2.0 * (1.0 - s) / a).sqrt()
                }
            }
            TimeProfile::Quintic => {
                // σ is increasing on [0, 1]; Newton inside a shrinking bracket, from the
                // linear guess: 4–6 steps reach machine precision.
                let (mut lo, mut hi) = (0.0f64, 1.0f64);
                let mut t = s;
                for _ in 0..12 {
                    let [v, d, _, _] = self.eval(t);
                    if (v - s).abs() <= 4e-16 {
                        break;
                    }
                    if v < s {
                        lo = t;
                    } else {
                        hi = t;
                    }
                    let next = if d > 1e-12 { t - (v - s) / d } else { 0.5 * (lo + hi) };
                    t = if next <= lo || next >= hi { 0.5 * (lo + hi) } else { next };
                }
                self.eval(t)[1]
            }
        }
    }

    /// `max σ'` over the τ-range whose path parameter lies in `[a, b]`. Every profile here is
    /// symmetric with its peak rate at s = ½ and rising towards it, so the maximum is the peak
    /// if the range contains ½, else the rate at the end nearer to ½. For the quintic that rate
    /// comes from a table of `σ'(σ⁻¹(s))` on 4096 intervals, read at the interval end nearer
    /// to ½: an upper bound (never below the true rate), at most ~0.1 % above it.
    pub fn peak_rate_on(&self, a: f64, b: f64) -> f64 {
        if matches!(self, TimeProfile::Linear) {
            return 1.0;
        }
        if a <= 0.5 && b >= 0.5 {
            return self.peak_rate();
        }
        let s = if b < 0.5 { b } else { a };
        match self {
            TimeProfile::Quintic => {
                let t = quintic_rate_table();
                let n = t.len() - 1;
                // Distance from the nearer end, mapped to the table; round towards s = ½.
                let u = if s < 0.5 { s } else { 1.0 - s };
                let k = ((u * 2.0 * n as f64).ceil() as usize).min(n);
                t[k]
            }
            _ => self.rate_at_s(s),
        }
    }

    /// max σ' over τ.
    pub fn peak_rate(&self) -> f64 {
        match *self {
            TimeProfile::Linear => 1.0,
            TimeProfile::Quintic => 1.875,
            TimeProfile::Trapezoid { blend_fraction } => 1.0 / (1.0 - blend_fraction),
        }
    }

    /// max |σ''| over τ: 0 (linear), 10/√3 at τ = (3 ∓ √3)/6 (quintic), `1/(f(1 − f))`
    /// (trapezoid).
    pub fn peak_accel(&self) -> f64 {
        match *self {
            TimeProfile::Linear => 0.0,
            TimeProfile::Quintic => 10.0 / 3f64.sqrt(),
            TimeProfile::Trapezoid { blend_fraction: f } => 1.0 / (f * (1.0 - f)),
        }
    }

    /// τ = σ⁻¹(s) (s clamped to [0, 1]): where in normalised time the path is at s. Closed
    /// form for linear and trapezoid; for the quintic Newton's method inside a bracket read
    /// from a table of σ⁻¹, on the half nearer to s (σ(1 − τ) = 1 − σ(τ)), to machine
    /// precision.
    pub fn tau_at_s(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        match *self {
            TimeProfile::Linear => s,
            TimeProfile::Trapezoid { blend_fraction: f } => {
                let vc = 1.0 / (1.0 - f);
                let a = vc / f;
                let sf = 0.5 * a * f * f;
                if s < sf {
                    (2.0 * s / a).sqrt()
                } else if s <= 1.0 - sf {
                    f + (s - sf) / vc
                } else {
                    1.0 - (2.0 * (1.0 - s) / a).sqrt()
                }
            }
            TimeProfile::Quintic => {
                let u = if s <= 0.5 { s } else { 1.0 - s };
                // A bracket from the table, then Newton's method inside it.
                let tab = quintic_tau_table();
                let x = u * (2 * QUINTIC_TAU_N) as f64;
                let k = (x as usize).min(QUINTIC_TAU_N - 1);
                let (mut lo, mut hi) = (tab[k], tab[k + 1]);
                let mut t = lo + (hi - lo) * (x - k as f64);
                for _ in 0..40 {
                    let [v, d, _, _] = self.eval(t);
                    // Converged to the rounding of σ, or the bracket to adjacent doubles.
                    if (v - u).abs() <= 4.0 * f64::EPSILON * u || hi - lo <= 2.0 * f64::EPSILON * t {
                        break;
                    }
                    if v < u {
                        lo = t;
                    } else {
                        hi = t;
                    }
                    let next = if d > 0.0 { t - (v - u) / d } else { 0.5 * (lo + hi) };
                    t = if next <= lo || next >= hi { 0.5 * (lo + hi) } else { next };
                }
                if s <= 0.5 { t } else { 1.0 - t }
            }
        }
    }

    /// The τ where σ changes its polynomial piece (the trapezoid's f and 1 − f), and how many.
    pub(crate) fn phase_breaks(&self) -> ([f64; 2], usize) {
        match *self {
            TimeProfile::Trapezoid { blend_fraction: f } => ([f, 1.0 - f], 2),
            _ => ([0.0; 2], 0),
        }
    }

    /// `σ(t0 + x) − σ(t0)` as a polynomial in x (coefficients, degree) on the phase holding
    /// `inside` (a τ of the piece that starts at t0; the phase ends matter only for the
    /// trapezoid).
    pub(crate) fn local_poly(&self, t0: f64, inside: f64) -> ([f64; 6], usize) {
        match *self {
            TimeProfile::Linear => ([0.0, 1.0, 0.0, 0.0, 0.0, 0.0], 1),
            TimeProfile::Quintic => {
                let [_, d1, d2, d3] = self.eval(t0);
                let d4 = -360.0 + 720.0 * t0;
                ([0.0, d1, d2 / 2.0, d3 / 6.0, d4 / 24.0, 720.0 / 120.0], 5)
            }
            TimeProfile::Trapezoid { blend_fraction: f } => {
                let vc = 1.0 / (1.0 - f);
                let a = vc / f;
                if inside < f {
                    ([0.0, a * t0, 0.5 * a, 0.0, 0.0, 0.0], 2)
                } else if inside <= 1.0 - f {
                    ([0.0, vc, 0.0, 0.0, 0.0, 0.0], 1)
                } else {
                    ([0.0, a * (1.0 - t0), -0.5 * a, 0.0, 0.0, 0.0], 2)
                }
            }
        }
    }

    fn validate(&self) -> Result<(), SplineError> {
        if let TimeProfile::Trapezoid { blend_fraction } = *self
            && !(blend_fraction > 0.0 && blend_fraction <= 0.5)
        {
            return Err(SplineError::Timing { reason: format!("trapezoid blend_fraction {blend_fraction} must be in (0, 0.5]") });
        }
        Ok(())
    }
}

/// A time scaling: profile and duration T (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeScaling {
    /// Shape.
    pub profile: TimeProfile,
    /// Duration T (s).
    pub duration_s: f64,
}

impl TimeScaling {
    /// Checks the duration (finite, > 0) and the profile.
    pub fn new(profile: TimeProfile, duration_s: f64) -> Result<Self, SplineError> {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(SplineError::Timing { reason: format!("duration {duration_s} s must be finite and positive") });
        }
        profile.validate()?;
        Ok(TimeScaling { profile, duration_s })
    }

    /// s, ṡ, s̈, s⃛ at time t (clamped to [0, T]).
    #[inline]
    pub fn eval(&self, t: f64) -> [f64; 4] {
        let tt = self.duration_s;
        let [s, d1, d2, d3] = self.profile.eval(t / tt);
        [s, d1 / tt, d2 / (tt * tt), d3 / (tt * tt * tt)]
    }

    /// Joint position, velocity, acceleration and jerk at time t, laid out
    /// `out[k * dim + j]`, for derivatives 0..=`order` (≤ 3). No allocation.
    #[inline]
    pub fn joint_state(&self, spline: &BSpline, t: f64, order: usize, out: &mut [f64]) {
        let ds = self.eval(t);
        spline.evaluate(ds[0], order, out);
        apply_chain_rule(&ds, spline.dim(), order, out);
    }
}

/// Converts derivatives with respect to s (rows 0..=order of `out`) into time derivatives,
/// given `ds = [s, ṡ, s̈, s⃛]`.
#[inline]
pub fn apply_chain_rule(ds: &[f64; 4], dim: usize, order: usize, out: &mut [f64]) {
    let (sd, sdd, sddd) = (ds[1], ds[2], ds[3]);
    for j in 0..dim {
        let d1 = if order >= 1 { out[dim + j] } else { 0.0 };
        let d2 = if order >= 2 { out[2 * dim + j] } else { 0.0 };
        if order >= 3 {
            let d3 = out[3 * dim + j];
            out[3 * dim + j] = d3 * sd * sd * sd + 3.0 * d2 * sd * sdd + d1 * sddd;
        }
        if order >= 2 {
            out[2 * dim + j] = d2 * sd * sd + d1 * sdd;
        }
        if order >= 1 {
            out[dim + j] = d1 * sd;
        }
    }
}

/// Intervals of the quintic rate table.
const QUINTIC_TABLE_N: usize = 4096;

/// Intervals of the quintic's σ⁻¹ table.
const QUINTIC_TAU_N: usize = 1024;

/// `σ⁻¹(u)` of the quintic for u = k / (2n), k = 0..=n (u ∈ [0, ½]), by bisection (σ is
/// increasing): brackets for [`TimeProfile::tau_at_s`]. A static array: no allocation.
fn quintic_tau_table() -> &'static [f64] {
    static TABLE: std::sync::OnceLock<[f64; QUINTIC_TAU_N + 1]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0; QUINTIC_TAU_N + 1];
        for (k, v) in t.iter_mut().enumerate() {
            let u = k as f64 / (2 * QUINTIC_TAU_N) as f64;
            let (mut lo, mut hi) = (0.0f64, 0.5f64);
            for _ in 0..64 {
                let mid = 0.5 * (lo + hi);
                if TimeProfile::Quintic.eval(mid)[0] < u {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            *v = if k == 0 {
                0.0
            } else if k == QUINTIC_TAU_N {
                0.5
            } else {
                0.5 * (lo + hi)
            };
        }
        t
    })
}

/// `σ'(σ⁻¹(u))` of the quintic for u = k / (2n), k = 0..=n (u ∈ [0, ½]; symmetric above).
/// Lives in a static array, so the first use (possibly inside the RT loop) does not allocate.
fn quintic_rate_table() -> &'static [f64] {
    static TABLE: std::sync::OnceLock<[f64; QUINTIC_TABLE_N + 1]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0; QUINTIC_TABLE_N + 1];
        for (k, v) in t.iter_mut().enumerate() {
            *v = TimeProfile::Quintic.rate_at_s(k as f64 / (2 * QUINTIC_TABLE_N) as f64);
        }
        t
    })
}

/// Upper bounds on `|q̇_j| · T` per joint (see the module docs), for a spline given by its
/// degree, knots and a control-point accessor `ctrl(point, joint)`. Writes `out[..dim]`.
/// Allocates nothing; cost is a few basis evaluations per knot span.
pub fn speed_bounds_with(
    degree: usize,
    knots: &[f64],
    n_ctrl: usize,
    dim: usize,
    ctrl: impl Fn(usize, usize) -> f64,
    profile: TimeProfile,
    out: &mut [f64],
) {
    let p = degree;
    let out = &mut out[..dim];
    out.fill(0.0);
    let mut ders: BasisDerivs = [[0.0; MAX_DEGREE + 1]; MAX_ORDER + 1];
    let (mut at_a, mut at_b) = (ders, ders);
    // (q', q'') of joint j from basis derivatives of `span`.
    let combine = |span: usize, order: usize, j: usize, ders: &BasisDerivs| -> (f64, f64) {
        let (mut d1, mut d2) = (0.0, 0.0);
        for r in 0..=p {
            let c = ctrl(span - p + r, j);
            d1 += ders[1][r] * c;
            if order >= 2 {
                d2 += ders[2][r] * c;
            }
        }
        (d1, d2)
    };
    let order = if p >= 2 { 2 } else { 1 };
    for span in p..n_ctrl {
        let (a, b) = (knots[span], knots[span + 1]);
        if b <= a {
            continue;
        }
        let rate = profile_peak_on(profile, a, b);
        if p <= 3 {
            // The span's basis at both ends, shared by all joints.
            basis_derivs(span, a, p, knots, order, &mut at_a);
            basis_derivs(span, b, p, knots, order, &mut at_b);
        }
        for j in 0..dim {
            let m = if p <= 3 {
                let (va, ca) = combine(span, order, j, &at_a);
                let (vb, cb) = combine(span, order, j, &at_b);
                let mut m = va.abs().max(vb.abs());
                // p = 3: q'' is linear on the span; q' peaks inside where q'' = 0.
                if p == 3 && ca * cb < 0.0 {
                    let sv = a + (b - a) * ca / (ca - cb);
                    basis_derivs(span, sv, p, knots, 1, &mut ders);
                    m = m.max(combine(span, 1, j, &ders).0.abs());
                }
                m
            } else {
                let mut m = 0.0f64;
                for i in span + 1 - p..=span {
                    let du = knots[i + p] - knots[i];
                    if du > 0.0 {
                        m = m.max((p as f64 * (ctrl(i, j) - ctrl(i - 1, j)) / du).abs());
                    }
                }
                m
            };
            out[j] = out[j].max(m * rate);
        }
    }
}

/// `max σ'` over the τ-range that maps onto `s ∈ [a, b]`.
fn profile_peak_on(profile: TimeProfile, a: f64, b: f64) -> f64 {
    profile.peak_rate_on(a, b)
}

/// [`speed_bounds_with`] for a [`BSpline`].
pub fn speed_bounds(spline: &BSpline, profile: TimeProfile) -> Vec<f64> {
    let d = spline.dim();
    let mut out = vec![0.0; d];
    speed_bounds_with(spline.degree(), spline.knots(), spline.n_ctrl(), d, |i, j| spline.ctrl()[i * d + j], profile, &mut out);
    out
}

/// What a limit check or a duration is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Joint position.
    Position,
    /// Joint speed.
    Speed,
    /// Joint acceleration.
    Acceleration,
}

/// The shortest duration and what sets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinDuration {
    /// Shortest T (s) that keeps every joint within its speed and acceleration limits.
    pub duration_s: f64,
    /// The joint and limit (speed or acceleration) that set it; `None` when no joint moves
    /// under a finite limit (T = 0).
    pub set_by: Option<(usize, Quantity)>,
}

/// The shortest duration T for which the spline, timed by `profile`, keeps every joint j
/// within `vel_limit[j]` and `acc_limit[j]` everywhere (use ∞ for none): the largest of
/// `V_j / v_j` ([`speed_bounds`]) and `√(A_j / a_j)` ([`accel_bounds`], exact per span).
/// A velocity jump under a finite acceleration limit is an error (no T meets it).
pub fn min_duration(spline: &BSpline, profile: TimeProfile, vel_limit: &[f64], acc_limit: &[f64]) -> Result<f64, SplineError> {
    min_duration_detail(spline, profile, vel_limit, acc_limit).map(|m| m.duration_s)
}

/// [`min_duration`] with the joint and limit that set it.
pub fn min_duration_detail(
    spline: &BSpline,
    profile: TimeProfile,
    vel_limit: &[f64],
    acc_limit: &[f64],
) -> Result<MinDuration, SplineError> {
    profile.validate()?;
    let d = spline.dim();
    if vel_limit.len() != d || acc_limit.len() != d {
        return Err(SplineError::Timing {
            reason: format!("{} velocity / {} acceleration limits for {d} joints", vel_limit.len(), acc_limit.len()),
        });
    }
    if let Some(j) = (0..d).find(|&j| !(vel_limit[j] > 0.0) || !(acc_limit[j] > 0.0)) {
        return Err(SplineError::Timing {
            reason: format!("joint {j}: limits must be positive (velocity {}, acceleration {})", vel_limit[j], acc_limit[j]),
        });
    }
    let vb = speed_bounds(spline, profile);
    let ab = if acc_limit.iter().any(|a| a.is_finite()) { accel_bounds(spline, profile) } else { vec![0.0; d] };
    let mut best = MinDuration { duration_s: 0.0, set_by: None };
    for j in 0..d {
        let tv = vb[j] / vel_limit[j];
        if tv > best.duration_s {
            best = MinDuration { duration_s: tv, set_by: Some((j, Quantity::Speed)) };
        }
        if acc_limit[j].is_finite() {
            if ab[j].is_infinite() {
                return Err(SplineError::Timing {
                    reason: format!(
                        "joint {j}: the velocity jumps at a knot (multiplicity ≥ degree), so no duration meets its acceleration limit {}",
                        acc_limit[j]
                    ),
                });
            }
            let ta = (ab[j] / acc_limit[j]).sqrt();
            if ta > best.duration_s {
                best = MinDuration { duration_s: ta, set_by: Some((j, Quantity::Acceleration)) };
            }
        }
    }
    Ok(best)
}

/// [`accel_bounds_with`] for a [`BSpline`]: upper bounds on `|q̈_j| · T²`, within 1e-12
/// (relative) of the true peak.
pub fn accel_bounds(spline: &BSpline, profile: TimeProfile) -> Vec<f64> {
    let d = spline.dim();
    let mut out = vec![0.0; d];
    accel_bounds_with(spline.degree(), spline.knots(), spline.n_ctrl(), d, |i, j| spline.ctrl()[i * d + j], profile, &mut out);
    out
}
