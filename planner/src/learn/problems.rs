//! The sixteen synthetic constrained test problems TP1–TP16 of the dissertation's chapter 7.
//!
//! Each [`TestProblem`] has a known objective `f`, black-box constraints `g_i` and box bounds
//! `lower <= x <= upper`. The reading of every garbled appendix formula, the best known optimum
//! `f_star`, the evaluation budget and the target are fixed by `TP_PROBLEMS.md`; this module
//! implements exactly that reading.
//!
//! **Convention:** here a point is feasible when it lies in the box (1e-9 relative slack of the
//! box width) and every `g_i(x) <= 0`, with tolerance 0. The learner writes its constraints as
//! `g >= 0` (eq 7.1) and negates these values.
//!
//! | TP | d | m | source |
//! |---|---|---|---|
//! | TP1 | 2 | 2 | the dissertation's own biased-Schwefel band constraint `0.70 <= g <= 1.0` |
//! | TP2 | 2 | 2 | CEC2006 g08 |
//! | TP3 | 2 | 1 | CEC2006 g11, equality relaxed to `x2 - x1² <= 0` |
//! | TP4 | 3 | 1 | g12-like: one sphere at (2,2,2), radius 0.25, `min` as printed |
//! | TP5 | 4 | 3 | pressure vessel (continuous), printed bounds, `x4 <= 240` |
//! | TP6 | 4 | 7 | welded beam, Coello/Deb 7-constraint version |
//! | TP7 | 4 | 5 | CEC2006 g05, equalities relaxed to `<= 0` |
//! | TP8 | 5 | 3 | CEC2006 g13, equalities relaxed in the printed direction |
//! | TP9 | 5 | 6 | CEC2006 g04 |
//! | TP10 | 6 | 6 | Floudas & Pardalos (1990) quadratically constrained problem |
//! | TP11 | 7 | 4 | CEC2006 g09 |
//! | TP12 | 7 | 11 | Golinski speed reducer (printed, unnormalised constraints) |
//! | TP13 | 8 | 6 | CEC2006 g10 |
//! | TP14 | 8 | 6 | g10 with every constraint's sign flipped, as printed |
//! | TP15 | 10 | 2 | CEC2006 g02 (Keane's bump), n = 10 |
//! | TP16 | 10 | 8 | CEC2006 g07 (printed constraint order) |
//!
//! Entry points: [`all`] (TP1..TP16 in order) and [`by_name`]. All objective and constraint
//! functions are finite everywhere in their box (TP2 and TP15 treat their singular origin as
//! `f = 0`; the origin is infeasible in both).

use std::f64::consts::PI;

/// One test problem: a known objective f, black-box constraints g_i(x) <= 0 (feasible), box bounds.
#[derive(Clone, Debug)]
pub struct TestProblem {
    /// "TP1" … "TP16".
    pub name: &'static str,
    /// Where the problem comes from, e.g. "CEC2006 g08".
    pub source: &'static str,
    /// Dimension of the parameter space.
    pub dim: usize,
    /// Number of black-box constraints.
    pub n_constraints: usize,
    /// Lower box bounds (length `dim`).
    pub lower: Vec<f64>,
    /// Upper box bounds (length `dim`).
    pub upper: Vec<f64>,
    /// Best known optimum (from `TP_PROBLEMS.md`).
    pub f_star: f64,
    /// The known objective; `x` must have length `dim`.
    pub objective: fn(&[f64]) -> f64,
    /// Writes the `n_constraints` values `g_i(x)` into the second argument; feasible when all
    /// are `<= 0`. `x` must have length `dim`, the output length `n_constraints`.
    pub constraints: fn(&[f64], &mut [f64]),
}

impl TestProblem {
    /// Evaluation budget, design included: 150 for `dim <= 5`, else 250.
    pub fn budget(&self) -> usize {
        if self.dim <= 5 { 150 } else { 250 }
    }

    /// The learner's spec of this problem with `seed`: its box, constraints and budget.
    pub fn spec(&self, seed: u64) -> super::Spec {
        super::Spec {
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            n_constraints: self.n_constraints,
            budget: self.budget(),
            seed,
            ..Default::default()
        }
    }

    /// Target value: a best feasible `f <= target()` counts as solved,
    /// `f_star + max(0.01*|f_star|, 1e-3)`.
    pub fn target(&self) -> f64 {
        self.f_star + (0.01 * self.f_star.abs()).max(1e-3)
    }

    /// True when `x` has length `dim`, is not NaN and lies in the box, with a slack of 1e-9 of
    /// the box width on each side.
    pub fn in_bounds(&self, x: &[f64]) -> bool {
        x.len() == self.dim
            && (0..self.dim).all(|i| {
                let slack = 1e-9 * (self.upper[i] - self.lower[i]);
                x[i] >= self.lower[i] - slack && x[i] <= self.upper[i] + slack
            })
    }

    /// True when `x` is in bounds and every `g_i(x) <= 0` (tolerance 0; NaN is infeasible).
    pub fn is_feasible(&self, x: &[f64]) -> bool {
        self.in_bounds(x) && self.eval_constraints(x).iter().all(|&g| g <= 0.0)
    }

    /// The constraint values `g_i(x)` as a new vector of length `n_constraints`.
    pub fn eval_constraints(&self, x: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; self.n_constraints];
        (self.constraints)(x, &mut g);
        g
    }
}

/// All sixteen problems, TP1..TP16 in order.
pub fn all() -> Vec<TestProblem> {
    vec![tp1(), tp2(), tp3(), tp4(), tp5(), tp6(), tp7(), tp8(), tp9(), tp10(), tp11(), tp12(), tp13(), tp14(), tp15(), tp16()]
}

/// The problem with this name, case-insensitive ("tp7" works); `None` if there is none.
pub fn by_name(name: &str) -> Option<TestProblem> {
    let name = name.trim();
    all().into_iter().find(|p| p.name.eq_ignore_ascii_case(name))
}

/// Builds a problem, taking `dim` from the bounds.
#[allow(clippy::too_many_arguments)] // one row of the TP table: every column is a field
fn problem(
    name: &'static str,
    source: &'static str,
    lower: Vec<f64>,
    upper: Vec<f64>,
    n_constraints: usize,
    f_star: f64,
    objective: fn(&[f64]) -> f64,
    constraints: fn(&[f64], &mut [f64]),
) -> TestProblem {
    debug_assert_eq!(lower.len(), upper.len());
    TestProblem { name, source, dim: lower.len(), n_constraints, lower, upper, f_star, objective, constraints }
}

// ---------------------------------------------------------------------------------------------
// TP1: the dissertation's own problem.

/// TP1, the dissertation's biased Schwefel band constraint on [0, 500]².
fn tp1() -> TestProblem {
    problem("TP1", "dissertation (biased Schwefel band constraint)", vec![0.0; 2], vec![500.0; 2], 2, 0.604548893, tp1_f, tp1_g)
}

/// TP1 objective: `(x1 + x2) / 500`.
fn tp1_f(x: &[f64]) -> f64 {
    (x[0] + x[1]) / 500.0
}

/// TP1 constraints: `0.70 - g(x) <= 0` and `g(x) - 1.0 <= 0` with
/// `g = (s + x1 + 2 x2 + 500)/5000`, `s = 418.9829*5 - Σ x_i sin(sqrt|x_i|)` (the printed `*5`).
fn tp1_g(x: &[f64], g: &mut [f64]) {
    let s = 418.9829 * 5.0 - x[0] * x[0].abs().sqrt().sin() - x[1] * x[1].abs().sqrt().sin();
    let band = (s + x[0] + 2.0 * x[1] + 500.0) / 5000.0;
    g[0] = 0.70 - band;
    g[1] = band - 1.0;
}

// ---------------------------------------------------------------------------------------------
// TP2: CEC2006 g08.

/// TP2, CEC2006 g08 on [0, 10]².
fn tp2() -> TestProblem {
    problem("TP2", "CEC2006 g08", vec![0.0; 2], vec![10.0; 2], 2, -0.0958250414, tp2_f, tp2_g)
}

/// TP2 objective: `-sin³(2πx1) sin(2πx2) / (x1³ (x1 + x2))`, computed as
/// `-(sin(2πx1)/x1)³ sin(2πx2)/(x1 + x2)` with the limit `sin(2πx1)/x1 → 2π` at `x1 = 0`, and
/// `0` at the (infeasible) origin.
fn tp2_f(x: &[f64]) -> f64 {
    let sum = x[0] + x[1];
    if sum == 0.0 {
        return 0.0;
    }
    let ratio = if x[0] == 0.0 { 2.0 * PI } else { (2.0 * PI * x[0]).sin() / x[0] };
    -(ratio.powi(3) * (2.0 * PI * x[1]).sin()) / sum
}

/// TP2 constraints: `x1² - x2 + 1 <= 0`, `1 - x1 + (x2 - 4)² <= 0`.
fn tp2_g(x: &[f64], g: &mut [f64]) {
    g[0] = x[0] * x[0] - x[1] + 1.0;
    g[1] = 1.0 - x[0] + (x[1] - 4.0).powi(2);
}

// ---------------------------------------------------------------------------------------------
// TP3: CEC2006 g11 with the equality relaxed.

/// TP3, CEC2006 g11 with `h = 0` relaxed to `x2 - x1² <= 0`, on [-1, 1]².
fn tp3() -> TestProblem {
    problem("TP3", "CEC2006 g11 (h relaxed to <= 0)", vec![-1.0; 2], vec![1.0; 2], 1, 0.75, tp3_f, tp3_g)
}

/// TP3 objective: `x1² + (x2 - 1)²`.
fn tp3_f(x: &[f64]) -> f64 {
    x[0] * x[0] + (x[1] - 1.0).powi(2)
}

/// TP3 constraint: `x2 - x1² <= 0`.
fn tp3_g(x: &[f64], g: &mut [f64]) {
    g[0] = x[1] - x[0] * x[0];
}

// ---------------------------------------------------------------------------------------------
// TP4: g12-like single sphere.

/// TP4, a g12-like problem on [0, 10]³ with one sphere of radius 0.25 at (2,2,2), `min` as
/// printed; f* is analytic: `x* = (2 - 0.25/√3)·(1,1,1)`, `f* = 1 - (3√3 + 1/4)²/100`.
fn tp4() -> TestProblem {
    let f_star = 1.0 - (3.0 * 3f64.sqrt() + 0.25).powi(2) / 100.0;
    problem("TP4", "g12-like (one sphere, min as printed)", vec![0.0; 3], vec![10.0; 3], 1, f_star, tp4_f, tp4_g)
}

/// TP4 objective: `(100 - Σ (x_i - 5)²) / 100`.
fn tp4_f(x: &[f64]) -> f64 {
    (100.0 - (x[0] - 5.0).powi(2) - (x[1] - 5.0).powi(2) - (x[2] - 5.0).powi(2)) / 100.0
}

/// TP4 constraint: `Σ (x_i - 2)² - 0.0625 <= 0`.
fn tp4_g(x: &[f64], g: &mut [f64]) {
    g[0] = (x[0] - 2.0).powi(2) + (x[1] - 2.0).powi(2) + (x[2] - 2.0).powi(2) - 0.0625;
}

// ---------------------------------------------------------------------------------------------
// TP5: pressure vessel.

/// TP5, the continuous pressure vessel with the printed bounds
/// `[0,1]² × [0,50] × [0,240]`.
fn tp5() -> TestProblem {
    problem(
        "TP5",
        "pressure vessel (continuous, x4 <= 240)",
        vec![0.0; 4],
        vec![1.0, 1.0, 50.0, 240.0],
        3,
        5804.36473,
        tp5_f,
        tp5_g,
    )
}

/// TP5 objective: `0.6224 x1 x3 x4 + 1.7781 x2 x3² + 3.1661 x1² x4 + 19.84 x1² x3`.
fn tp5_f(x: &[f64]) -> f64 {
    let [x1, x2, x3, x4] = [x[0], x[1], x[2], x[3]];
    0.6224 * x1 * x3 * x4 + 1.7781 * x2 * x3 * x3 + 3.1661 * x1 * x1 * x4 + 19.84 * x1 * x1 * x3
}

/// TP5 constraints as printed: `-x1 + 0.0193 x3`, `-x2 + 0.00954 x3`,
/// `-3.1416 x3² x4 - (4π/3) x3³ + 1296000` (the printed 3.1416 in the first term).
#[allow(clippy::approx_constant)] // 3.1416 is the printed coefficient, kept on purpose
fn tp5_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4] = [x[0], x[1], x[2], x[3]];
    g[0] = -x1 + 0.0193 * x3;
    g[1] = -x2 + 0.00954 * x3;
    g[2] = -3.1416 * x3 * x3 * x4 - 4.0 * PI / 3.0 * x3.powi(3) + 1_296_000.0;
}

// ---------------------------------------------------------------------------------------------
// TP6: welded beam.

/// TP6, the welded beam (Coello/Deb 7-constraint version, E = 30e6, G = 12e6, L = 14,
/// P = 6000) with the printed bounds `[0.125, 10] × [0.1, 10]³`.
fn tp6() -> TestProblem {
    problem(
        "TP6",
        "welded beam (Coello/Deb, 7 constraints)",
        vec![0.125, 0.1, 0.1, 0.1],
        vec![10.0; 4],
        7,
        1.724852309,
        tp6_f,
        tp6_g,
    )
}

/// TP6 objective: `1.10471 x1² x2 + 0.04811 x3 x4 (14 + x2)`.
fn tp6_f(x: &[f64]) -> f64 {
    1.10471 * x[0] * x[0] * x[1] + 0.04811 * x[2] * x[3] * (14.0 + x[1])
}

/// TP6 constraints in the printed order: shear stress, bending stress, `x1 - x4`, cost,
/// `0.125 - x1`, deflection, buckling load (`sqrt(x3² x4⁶/36)` for the garbled `x4^636`).
fn tp6_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4] = [x[0], x[1], x[2], x[3]];
    let (p, l, e, gm) = (6000.0, 14.0, 30e6, 12e6);
    let (tau_max, sigma_max, delta_max) = (13600.0, 30000.0, 0.25);
    let m = p * (l + x2 / 2.0);
    let half = (x1 + x3) / 2.0;
    let r = (x2 * x2 / 4.0 + half * half).sqrt();
    let j = 2.0 * (2f64.sqrt() * x1 * x2 * (x2 * x2 / 12.0 + half * half));
    let tau1 = p / (2f64.sqrt() * x1 * x2);
    let tau2 = m * r / j;
    let tau = (tau1 * tau1 + 2.0 * tau1 * tau2 * x2 / (2.0 * r) + tau2 * tau2).sqrt();
    let sigma = 6.0 * p * l / (x4 * x3 * x3);
    let delta = 4.0 * p * l.powi(3) / (e * x3.powi(3) * x4);
    let p_c = 4.013 * e * (x3 * x3 * x4.powi(6) / 36.0).sqrt() / (l * l) * (1.0 - x3 / (2.0 * l) * (e / (4.0 * gm)).sqrt());
    g[0] = tau - tau_max;
    g[1] = sigma - sigma_max;
    g[2] = x1 - x4;
    g[3] = 0.10471 * x1 * x1 + 0.04811 * x3 * x4 * (14.0 + x2) - 5.0;
    g[4] = 0.125 - x1;
    g[5] = delta - delta_max;
    g[6] = p - p_c;
}

// ---------------------------------------------------------------------------------------------
// TP7: CEC2006 g05 with the equalities relaxed.

/// TP7, CEC2006 g05 with h3..h5 relaxed to `<= 0`, on `[0,1200]² × [-0.55,0.55]²`.
fn tp7() -> TestProblem {
    problem(
        "TP7",
        "CEC2006 g05 (h relaxed to <= 0)",
        vec![0.0, 0.0, -0.55, -0.55],
        vec![1200.0, 1200.0, 0.55, 0.55],
        5,
        5126.49811,
        tp7_f,
        tp7_g,
    )
}

/// TP7 objective (standard g05): `3 x1 + 1e-6 x1³ + 2 x2 + (2e-6/3) x2³`.
fn tp7_f(x: &[f64]) -> f64 {
    3.0 * x[0] + 1e-6 * x[0].powi(3) + 2.0 * x[1] + (2e-6 / 3.0) * x[1].powi(3)
}

/// TP7 constraints: the two linear g05 inequalities, then the three g05 equalities read as
/// `<= 0`.
fn tp7_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4] = [x[0], x[1], x[2], x[3]];
    g[0] = -(x4 - x3 + 0.55);
    g[1] = -(x3 - x4 + 0.55);
    g[2] = 1000.0 * (-x3 - 0.25).sin() + 1000.0 * (-x4 - 0.25).sin() + 894.8 - x1;
    g[3] = 1000.0 * (x3 - 0.25).sin() + 1000.0 * (x3 - x4 - 0.25).sin() + 894.8 - x2;
    g[4] = 1000.0 * (x4 - 0.25).sin() + 1000.0 * (x4 - x3 - 0.25).sin() + 1294.8;
}

// ---------------------------------------------------------------------------------------------
// TP8: CEC2006 g13 with the equalities relaxed in the printed direction.

/// TP8, CEC2006 g13 with `-h_j <= 0` (the literature's `-10` restored in g1), on
/// `[-2.3,2.3]² × [-3.2,3.2]³`; f* is analytic at the corner (2.3, 2.3, 3.2, 3.2, -3.2).
fn tp8() -> TestProblem {
    let f_star = (-(2.3f64.powi(2) * 3.2f64.powi(3))).exp();
    problem(
        "TP8",
        "CEC2006 g13 (-h relaxed to <= 0)",
        vec![-2.3, -2.3, -3.2, -3.2, -3.2],
        vec![2.3, 2.3, 3.2, 3.2, 3.2],
        3,
        f_star,
        tp8_f,
        tp8_g,
    )
}

/// TP8 objective: `exp(x1 x2 x3 x4 x5)`.
fn tp8_f(x: &[f64]) -> f64 {
    (x[0] * x[1] * x[2] * x[3] * x[4]).exp()
}

/// TP8 constraints: `10 - Σ x_i² <= 0`, `-(x2 x3 - 5 x4 x5) <= 0`, `-(x1³ + x2³ + 1) <= 0`.
fn tp8_g(x: &[f64], g: &mut [f64]) {
    g[0] = 10.0 - x.iter().take(5).map(|v| v * v).sum::<f64>();
    g[1] = -(x[1] * x[2] - 5.0 * x[3] * x[4]);
    g[2] = -(x[0].powi(3) + x[1].powi(3) + 1.0);
}

// ---------------------------------------------------------------------------------------------
// TP9: CEC2006 g04.

/// TP9, CEC2006 g04 (literature version) on `[78,102] × [33,45] × [27,45]³`.
fn tp9() -> TestProblem {
    problem(
        "TP9",
        "CEC2006 g04",
        vec![78.0, 33.0, 27.0, 27.0, 27.0],
        vec![102.0, 45.0, 45.0, 45.0, 45.0],
        6,
        -30665.5386718,
        tp9_f,
        tp9_g,
    )
}

/// TP9 objective: `5.3578547 x3² + 0.8356891 x1 x5 + 37.293239 x1 - 40792.141`.
fn tp9_f(x: &[f64]) -> f64 {
    5.3578547 * x[2] * x[2] + 0.8356891 * x[0] * x[4] + 37.293239 * x[0] - 40792.141
}

/// TP9 constraints in the CEC2006 order: `0 <= u <= 92`, `90 <= v <= 110`, `20 <= w <= 25`
/// as `u - 92, -u, v - 110, 90 - v, w - 25, 20 - w`.
fn tp9_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5] = [x[0], x[1], x[2], x[3], x[4]];
    let u = 85.334407 + 0.0056858 * x2 * x5 + 0.0006262 * x1 * x4 - 0.0022053 * x3 * x5;
    let v = 80.51249 + 0.0071317 * x2 * x5 + 0.0029955 * x1 * x2 + 0.0021813 * x3 * x3;
    let w = 9.300961 + 0.0047026 * x3 * x5 + 0.0012547 * x1 * x3 + 0.0019085 * x3 * x4;
    g[0] = u - 92.0;
    g[1] = -u;
    g[2] = v - 110.0;
    g[3] = 90.0 - v;
    g[4] = w - 25.0;
    g[5] = 20.0 - w;
}

// ---------------------------------------------------------------------------------------------
// TP10: Floudas & Pardalos.

/// TP10, the Floudas & Pardalos (1990) quadratically constrained problem, as printed.
fn tp10() -> TestProblem {
    problem(
        "TP10",
        "Floudas & Pardalos (1990)",
        vec![0.0, 0.0, 1.0, 0.0, 1.0, 0.0],
        vec![5.0, 4.0, 5.0, 6.0, 5.0, 10.0],
        6,
        -310.0,
        tp10_f,
        tp10_g,
    )
}

/// TP10 objective:
/// `-(25(x1-2)² + (x2-2)² + (x3-1)² + (x4-4)² + (x5-1)² + (x6-4)²)`.
fn tp10_f(x: &[f64]) -> f64 {
    -(25.0 * (x[0] - 2.0).powi(2)
        + (x[1] - 2.0).powi(2)
        + (x[2] - 1.0).powi(2)
        + (x[3] - 4.0).powi(2)
        + (x[4] - 1.0).powi(2)
        + (x[5] - 4.0).powi(2))
}

/// TP10 constraints as printed (four linear, two quadratic).
fn tp10_g(x: &[f64], g: &mut [f64]) {
    g[0] = -(x[0] + x[1] - 2.0);
    g[1] = -(6.0 - x[0] - x[1]);
    g[2] = -(2.0 - x[0] + 3.0 * x[1]);
    g[3] = -((x[2] - 3.0).powi(2) + x[3] - 4.0);
    g[4] = -(2.0 + x[0] - x[1]);
    g[5] = -((x[4] - 3.0).powi(2) + x[5] - 4.0);
}

// ---------------------------------------------------------------------------------------------
// TP11: CEC2006 g09.

/// TP11, CEC2006 g09 (minimising `+(...)`, not the printed `-(...)`) on [-10, 10]⁷.
fn tp11() -> TestProblem {
    problem("TP11", "CEC2006 g09", vec![-10.0; 7], vec![10.0; 7], 4, 680.630057374, tp11_f, tp11_g)
}

/// TP11 objective (g09):
/// `(x1-10)² + 5(x2-12)² + x3⁴ + 3(x4-11)² + 10x5⁶ + 7x6² + x7⁴ - 4x6x7 - 10x6 - 8x7`.
fn tp11_f(x: &[f64]) -> f64 {
    let [x1, x2, x3, x4, x5, x6, x7] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6]];
    (x1 - 10.0).powi(2)
        + 5.0 * (x2 - 12.0).powi(2)
        + x3.powi(4)
        + 3.0 * (x4 - 11.0).powi(2)
        + 10.0 * x5.powi(6)
        + 7.0 * x6 * x6
        + x7.powi(4)
        - 4.0 * x6 * x7
        - 10.0 * x6
        - 8.0 * x7
}

/// TP11 constraints (g09, as printed).
fn tp11_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5, x6, x7] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6]];
    g[0] = -(127.0 - 2.0 * x1 * x1 - 3.0 * x2.powi(4) - x3 - 4.0 * x4 * x4 - 5.0 * x5);
    g[1] = -(282.0 - 7.0 * x1 - 3.0 * x2 - 10.0 * x3 * x3 - x4 + x5);
    g[2] = -(196.0 - 23.0 * x1 - x2 * x2 - 6.0 * x6 * x6 + 8.0 * x7);
    g[3] = -(-4.0 * x1 * x1 - x2 * x2 + 3.0 * x1 * x2 - 2.0 * x3 * x3 - 5.0 * x6 + 11.0 * x7);
}

// ---------------------------------------------------------------------------------------------
// TP12: Golinski speed reducer.

/// TP12, the Golinski speed reducer with the printed bounds and unnormalised constraints.
fn tp12() -> TestProblem {
    problem(
        "TP12",
        "Golinski speed reducer",
        vec![2.6, 0.7, 17.0, 7.3, 7.3, 2.9, 5.0],
        vec![3.6, 0.8, 28.0, 8.3, 8.3, 3.9, 5.5],
        11,
        2994.471066,
        tp12_f,
        tp12_g,
    )
}

/// TP12 objective (the printed `7.477(x - 6^3 + x7^3)` read as `7.4777(x6³ + x7³)`, the tail
/// copied from TP11 dropped): `0.7854 x1 x2² (3.3333 x3² + 14.9334 x3 - 43.0934)`
/// `- 1.508 x1 (x6² + x7²) + 7.4777 (x6³ + x7³) + 0.7854 (x4 x6² + x5 x7²)`.
#[allow(clippy::approx_constant)] // 0.7854 is the published coefficient, not π/4
fn tp12_f(x: &[f64]) -> f64 {
    let [x1, x2, x3, x4, x5, x6, x7] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6]];
    0.7854 * x1 * x2 * x2 * (3.3333 * x3 * x3 + 14.9334 * x3 - 43.0934) - 1.508 * x1 * (x6 * x6 + x7 * x7)
        + 7.4777 * (x6.powi(3) + x7.powi(3))
        + 0.7854 * (x4 * x6 * x6 + x5 * x7 * x7)
}

/// TP12 constraints as printed (g10 with the printed 1.56).
fn tp12_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5, x6, x7] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6]];
    g[0] = -(x1 * x2 * x2 * x3 - 27.0);
    g[1] = -(x1 * x2 * x2 * x3 * x3 - 397.5);
    g[2] = -(x2 * x6.powi(4) * x3 / x4.powi(3) - 1.93);
    g[3] = -(x2 * x7.powi(4) * x3 / x5.powi(3) - 1.93);
    g[4] = ((745.0 * x4 / (x2 * x3)).powi(2) + 16.9e6).sqrt() / (0.1 * x6.powi(3)) - 1100.0;
    g[5] = ((745.0 * x5 / (x2 * x3)).powi(2) + 157.5e6).sqrt() / (0.1 * x7.powi(3)) - 850.0;
    g[6] = x2 * x3 - 40.0;
    g[7] = -(x1 / x2 - 5.0);
    g[8] = x1 / x2 - 12.0;
    g[9] = 1.56 * x6 - x4 + 1.9;
    g[10] = 1.1 * x7 - x5 + 1.9;
}

// ---------------------------------------------------------------------------------------------
// TP13 and TP14: CEC2006 g10 and its sign-flipped twin.

/// Lower bounds of g10 (TP13, TP14).
fn g10_lower() -> Vec<f64> {
    vec![100.0, 1000.0, 1000.0, 10.0, 10.0, 10.0, 10.0, 10.0]
}

/// Upper bounds of g10 (TP13, TP14).
fn g10_upper() -> Vec<f64> {
    vec![10000.0, 10000.0, 10000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]
}

/// TP13, CEC2006 g10 (as printed).
fn tp13() -> TestProblem {
    problem("TP13", "CEC2006 g10", g10_lower(), g10_upper(), 6, 7049.24802053, tp13_f, tp13_g)
}

/// TP13 and TP14 objective: `x1 + x2 + x3`.
fn tp13_f(x: &[f64]) -> f64 {
    x[0] + x[1] + x[2]
}

/// TP13 constraints (g10, as printed).
fn tp13_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5, x6, x7, x8] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]];
    g[0] = -(1.0 - 0.0025 * (x4 + x6));
    g[1] = -(1.0 - 0.0025 * (x5 + x7 - x4));
    g[2] = -(1.0 - 0.01 * (x8 - x5));
    g[3] = -(x1 * x6 - 833.33252 * x4 - 100.0 * x1 + 83333.333);
    g[4] = -(x2 * x7 - 1250.0 * x5 - x2 * x4 + 1250.0 * x4);
    g[5] = -(x3 * x8 - 1_250_000.0 - x3 * x5 + 2500.0 * x5);
}

/// TP14, g10 with every constraint's sign flipped (as printed); f* = 2100 at
/// (100, 1000, 1000, 200, 300, 200, 300, 400).
fn tp14() -> TestProblem {
    problem("TP14", "CEC2006 g10, constraint signs flipped", g10_lower(), g10_upper(), 6, 2100.0, tp13_f, tp14_g)
}

/// TP14 constraints (the printed, sign-flipped g10).
fn tp14_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5, x6, x7, x8] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]];
    g[0] = 1.0 - 0.0025 * (x4 + x6);
    g[1] = 1.0 - 0.0025 * (x5 + x7 - x4);
    g[2] = 1.0 - 0.01 * (x8 - x5);
    g[3] = x1 * x6 - 833.33252 * x4 - 100.0 * x1 + 83333.333;
    g[4] = x2 * x7 - 1250.0 * x5 - x2 * x4 + 1250.0 * x4;
    g[5] = x3 * x8 - 1_250_000.0 - x3 * x5 + 2500.0 * x5;
}

// ---------------------------------------------------------------------------------------------
// TP15: CEC2006 g02 with n = 10.

/// TP15, CEC2006 g02 (Keane's bump) with n = 10 and the literature's `min -|…|`, on [0, 10]¹⁰.
fn tp15() -> TestProblem {
    problem("TP15", "CEC2006 g02 (n = 10)", vec![0.0; 10], vec![10.0; 10], 2, -0.747310362, tp15_f, tp15_g)
}

/// TP15 objective: `-|(Σ cos⁴ x_i - 2 Π cos² x_i) / sqrt(Σ i x_i²)|`, `0` at the (infeasible)
/// origin.
fn tp15_f(x: &[f64]) -> f64 {
    let mut sum_cos4 = 0.0;
    let mut prod_cos2 = 1.0;
    let mut weighted = 0.0;
    for (i, &v) in x.iter().take(10).enumerate() {
        let c = v.cos();
        sum_cos4 += c.powi(4);
        prod_cos2 *= c * c;
        weighted += (i + 1) as f64 * v * v;
    }
    if weighted == 0.0 {
        return 0.0;
    }
    -((sum_cos4 - 2.0 * prod_cos2) / weighted.sqrt()).abs()
}

/// TP15 constraints: `0.75 - Π x_i <= 0`, `Σ x_i - 75 <= 0`.
fn tp15_g(x: &[f64], g: &mut [f64]) {
    g[0] = 0.75 - x.iter().take(10).product::<f64>();
    g[1] = x.iter().take(10).sum::<f64>() - 75.0;
}

// ---------------------------------------------------------------------------------------------
// TP16: CEC2006 g07.

/// TP16, CEC2006 g07 on [-10, 10]¹⁰ (constraints in the printed order).
fn tp16() -> TestProblem {
    problem("TP16", "CEC2006 g07", vec![-10.0; 10], vec![10.0; 10], 8, 24.3062090681, tp16_f, tp16_g)
}

/// TP16 objective (g07).
fn tp16_f(x: &[f64]) -> f64 {
    x[0] * x[0] + x[1] * x[1] + x[0] * x[1] - 14.0 * x[0] - 16.0 * x[1]
        + (x[2] - 10.0).powi(2)
        + 4.0 * (x[3] - 5.0).powi(2)
        + (x[4] - 3.0).powi(2)
        + 2.0 * (x[5] - 1.0).powi(2)
        + 5.0 * x[6] * x[6]
        + 7.0 * (x[7] - 11.0).powi(2)
        + 2.0 * (x[8] - 10.0).powi(2)
        + (x[9] - 7.0).powi(2)
        + 45.0
}

/// TP16 constraints (g07 in the printed order: CEC g1, g2, g3, g8, g4, g6, g5, g7).
fn tp16_g(x: &[f64], g: &mut [f64]) {
    let [x1, x2, x3, x4, x5, x6, x7, x8, x9, x10] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9]];
    g[0] = -(105.0 - 4.0 * x1 - 5.0 * x2 + 3.0 * x7 - 9.0 * x8);
    g[1] = -(-10.0 * x1 + 8.0 * x2 + 17.0 * x7 - 2.0 * x8);
    g[2] = -(8.0 * x1 - 2.0 * x2 - 5.0 * x9 + 2.0 * x10 + 12.0);
    g[3] = -(3.0 * x1 - 6.0 * x2 - 12.0 * (x9 - 8.0).powi(2) + 7.0 * x10);
    g[4] = -(-3.0 * (x1 - 2.0).powi(2) - 4.0 * (x2 - 3.0).powi(2) - 2.0 * x3 * x3 + 7.0 * x4 + 120.0);
    g[5] = -(-x1 * x1 - 2.0 * (x2 - 2.0).powi(2) + 2.0 * x1 * x2 - 14.0 * x5 + 6.0 * x6);
    g[6] = -(-5.0 * x1 * x1 - 8.0 * x2 - (x3 - 6.0).powi(2) + 2.0 * x4 + 40.0);
    g[7] = -(-0.5 * (x1 - 8.0).powi(2) - 2.0 * (x2 - 4.0).powi(2) - 3.0 * x5 * x5 + x6 + 30.0);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny 64-bit LCG (Knuth's MMIX constants), top 53 bits as a uniform in [0, 1).
    struct Lcg(u64);

    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }

        /// A uniform point in the problem's box.
        fn point(&mut self, p: &TestProblem) -> Vec<f64> {
            (0..p.dim).map(|i| p.lower[i] + self.uniform() * (p.upper[i] - p.lower[i])).collect()
        }
    }

    /// Mean |g_i| over 1000 seeded box points: the magnitude used to scale constraint tolerances.
    fn constraint_scale(p: &TestProblem) -> Vec<f64> {
        let mut rng = Lcg(7);
        let mut scale = vec![0.0; p.n_constraints];
        for _ in 0..1000 {
            for (s, g) in scale.iter_mut().zip(p.eval_constraints(&rng.point(p))) {
                *s += g.abs() / 1000.0;
            }
        }
        scale
    }

    /// A best known point of one problem and how precisely it is known.
    struct Reference {
        name: &'static str,
        /// Where the point comes from.
        source: &'static str,
        x: Vec<f64>,
        /// |f(x) - f*| <= f_rel |f*|.
        f_rel: f64,
        /// g_i(x) <= g_rel * scale_i, and |g_i(x)| <= g_rel * scale_i for the active ones.
        g_rel: f64,
        /// Constraints active at the optimum (0-based), as the literature states.
        active: &'static [usize],
        /// Must be feasible at tolerance 0 (points computed or nudged here).
        exact: bool,
    }

    /// TP1: the root of g1 on the edge x1 = 0, by bisection, on the feasible side.
    fn tp1_point() -> Vec<f64> {
        let p = tp1();
        let (mut lo, mut hi) = (302.0, 302.5);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if p.eval_constraints(&[0.0, mid])[0] > 0.0 { lo = mid } else { hi = mid }
        }
        vec![0.0, hi]
    }

    /// TP4: the point of the sphere farthest from (5,5,5), moved 1e-12 of the radius inside.
    fn tp4_point() -> Vec<f64> {
        vec![2.0 - 0.25 / 3f64.sqrt() * (1.0 - 1e-12); 3]
    }

    /// TP5: x4 = 240 at its bound, g1 and g2 active (x1 = 0.0193 x3, x2 = 0.00954 x3), x3 from
    /// g3 = 0 by bisection, on the feasible side.
    fn tp5_point() -> Vec<f64> {
        let p = tp5();
        let at = |x3: f64| vec![0.0193 * x3, 0.00954 * x3, x3, 240.0];
        let (mut lo, mut hi) = (30.0, 50.0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if p.eval_constraints(&at(mid))[2] > 0.0 { lo = mid } else { hi = mid }
        }
        at(hi)
    }

    /// TP7: for a given x3, x4 solves g5 = 0 (bisection, feasible side) and x1, x2 make g3 and g4
    /// active (plus 1e-9); then f is minimised over x3 by golden section. This is the equality
    /// version's optimum, computed here independently of the CEC point.
    fn tp7_point() -> Vec<f64> {
        let p = tp7();
        let at = |x3: f64| {
            let (mut lo, mut hi) = (-0.55, 0.55);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if p.eval_constraints(&[0.0, 0.0, x3, mid])[4] > 0.0 { hi = mid } else { lo = mid }
            }
            let x4 = lo;
            let x1 = 1000.0 * (-x3 - 0.25).sin() + 1000.0 * (-x4 - 0.25).sin() + 894.8 + 1e-9;
            let x2 = 1000.0 * (x3 - 0.25).sin() + 1000.0 * (x3 - x4 - 0.25).sin() + 894.8 + 1e-9;
            vec![x1, x2, x3, x4]
        };
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        let (mut a, mut b) = (0.0, 0.3);
        for _ in 0..100 {
            let m1 = b - ratio * (b - a);
            let m2 = a + ratio * (b - a);
            if tp7_f(&at(m1)) < tp7_f(&at(m2)) { b = m2 } else { a = m1 }
        }
        at(0.5 * (a + b))
    }

    /// TP12: x1 = 3.5 (g8 active), x2, x3, x4 at their lower bounds, x6 from g5 = 0, and x5, x7
    /// from g6 = 0 with g11 = 0 (fixed-point iteration); x6, x7 then nudged 1e-12 outwards and
    /// x5 by 1e-12 so that every constraint holds at tolerance 0.
    fn tp12_point() -> Vec<f64> {
        let (x1, x2, x3, x4): (f64, f64, f64, f64) = (3.5, 0.7, 17.0, 7.3);
        let x6 = (((745.0 * x4 / (x2 * x3)).powi(2) + 16.9e6).sqrt() / 110.0).cbrt();
        let mut x7: f64 = 5.0;
        for _ in 0..100 {
            let x5 = 1.1 * x7 + 1.9;
            x7 = (((745.0 * x5 / (x2 * x3)).powi(2) + 157.5e6).sqrt() / 85.0).cbrt();
        }
        let x6 = x6 * (1.0 + 1e-12);
        let x7 = x7 * (1.0 + 1e-12);
        let x5 = 1.1 * x7 + 1.9 + 1e-12;
        vec![x1, x2, x3, x4, x5, x6, x7]
    }

    /// TP15: a point found here (DE, then a pattern search on the active product constraint);
    /// x5 is nudged by 1e-12 so that Π x_i >= 0.75 holds exactly.
    fn tp15_point() -> Vec<f64> {
        let mut x = vec![
            3.123890390842004,
            3.069154870728072,
            3.014282328031902,
            2.957588361604534,
            1.466041372385789,
            0.368058540463139,
            0.363482333773663,
            0.359120621003177,
            0.354954268522250,
            0.350966638492276,
        ];
        x[4] *= 1.0 + 1e-12;
        x
    }

    /// Every best known point used by the tests.
    #[allow(clippy::excessive_precision)] // digits as published
    fn references() -> Vec<Reference> {
        let s2 = std::f64::consts::FRAC_1_SQRT_2;
        vec![
            Reference {
                name: "TP1",
                source: "TP_PROBLEMS.md x* = (0, 302.274), rounded",
                x: vec![0.0, 302.274],
                f_rel: 1e-5,
                g_rel: 1e-3,
                active: &[0],
                exact: false,
            },
            Reference {
                name: "TP1",
                source: "computed here: root of g1 on x1 = 0",
                x: tp1_point(),
                f_rel: 1e-9,
                g_rel: 1e-9,
                active: &[0],
                exact: true,
            },
            Reference {
                name: "TP2",
                source: "CEC2006 g08 best known (pagmo2 cec2006.cpp best_known, from the CEC2006 report)",
                x: vec![1.22797135260752599, 4.24537336612274885],
                f_rel: 1e-9,
                g_rel: 1e-9,
                active: &[],
                exact: true,
            },
            Reference {
                name: "TP3",
                source: "CEC2006 g11 analytic optimum (1/sqrt2, 1/2)",
                x: vec![s2, 0.5],
                f_rel: 1e-12,
                g_rel: 1e-12,
                active: &[0],
                exact: true,
            },
            Reference {
                name: "TP3",
                source: "CEC2006 g11 analytic optimum (-1/sqrt2, 1/2)",
                x: vec![-s2, 0.5],
                f_rel: 1e-12,
                g_rel: 1e-12,
                active: &[0],
                exact: true,
            },
            Reference {
                name: "TP4",
                source: "analytic, TP_PROBLEMS.md: 1.85566 (1,1,1), rounded",
                x: vec![1.85566; 3],
                f_rel: 1e-5,
                g_rel: 1e-3,
                active: &[0],
                exact: false,
            },
            Reference {
                name: "TP4",
                source: "analytic: (2 - 0.25/sqrt3)(1,1,1), 1e-12 inside",
                x: tp4_point(),
                f_rel: 1e-12,
                g_rel: 1e-9,
                active: &[0],
                exact: true,
            },
            Reference {
                name: "TP5",
                source: "TP_PROBLEMS.md x* = (0.72759, 0.35965, 37.69898, 240), rounded",
                x: vec![0.72759, 0.35965, 37.69898, 240.0],
                f_rel: 1e-5,
                g_rel: 1e-3,
                active: &[0, 1, 2],
                exact: false,
            },
            Reference {
                name: "TP5",
                source: "computed here: x4 = 240, g1..g3 active",
                x: tp5_point(),
                f_rel: 1e-9,
                g_rel: 1e-9,
                active: &[0, 1, 2],
                exact: true,
            },
            Reference {
                name: "TP6",
                source: "Cagnina, Esquivel & Coello (2008) via DIRECTGO Welded_Beam.m (f = 1.7248523726)",
                x: vec![0.205729631527588, 3.47048892954990, 9.03662399165770, 0.205729643343445],
                f_rel: 1e-7,
                g_rel: 1e-6,
                active: &[0, 1, 2, 6],
                exact: false,
            },
            Reference {
                name: "TP6",
                source: "classic rounded welded beam optimum (0.205730, 3.470489, 9.036624, 0.205730)",
                x: vec![0.205730, 3.470489, 9.036624, 0.205730],
                f_rel: 1e-5,
                g_rel: 1e-3,
                active: &[0, 1, 2, 6],
                exact: false,
            },
            Reference {
                name: "TP7",
                source: "CEC2006 g05 best known (pagmo2 cec2006.cpp), equalities only to 1e-4",
                x: vec![679.945148297028709, 1026.06697600004691, 0.118876369094410433, -0.39623348521517826],
                f_rel: 1e-6,
                g_rel: 1e-3,
                active: &[2, 3, 4],
                exact: false,
            },
            Reference {
                name: "TP7",
                source: "computed here: g3..g5 active, golden section over x3",
                x: tp7_point(),
                f_rel: 1e-9,
                g_rel: 1e-9,
                active: &[2, 3, 4],
                exact: true,
            },
            Reference {
                name: "TP8",
                source: "TP_PROBLEMS.md corner (2.3, 2.3, 3.2, 3.2, -3.2)",
                x: vec![2.3, 2.3, 3.2, 3.2, -3.2],
                f_rel: 1e-12,
                g_rel: 0.0,
                active: &[],
                exact: true,
            },
            Reference {
                name: "TP9",
                source: "CEC2006 g04 best known (pagmo2 cec2006.cpp)",
                x: vec![78.0, 33.0, 29.9952560256815985, 45.0, 36.7758129057882073],
                f_rel: 1e-10,
                g_rel: 1e-9,
                active: &[0, 5],
                exact: false,
            },
            Reference {
                name: "TP10",
                source: "Floudas & Pardalos (1990), TP_PROBLEMS.md",
                x: vec![5.0, 1.0, 5.0, 0.0, 5.0, 10.0],
                f_rel: 0.0,
                g_rel: 0.0,
                active: &[1, 2, 3],
                exact: true,
            },
            Reference {
                name: "TP11",
                source: "CEC2006 g09 best known (pagmo2 cec2006.cpp)",
                x: vec![
                    2.33049935147405174,
                    1.95137236847114592,
                    -0.477541399510615805,
                    4.36572624923625874,
                    -0.624486959100388983,
                    1.03813099410962173,
                    1.5942266780671519,
                ],
                f_rel: 1e-10,
                g_rel: 1e-9,
                active: &[0, 3],
                exact: false,
            },
            Reference {
                name: "TP12",
                source: "Mezura-Montes & Coello, rounded (3.499999, 0.7, 17, 7.3, 7.715319, 3.350214, 5.286654)",
                x: vec![3.499999, 0.7, 17.0, 7.3, 7.715319, 3.350214, 5.286654],
                f_rel: 1e-6,
                g_rel: 1e-3,
                active: &[4, 5, 7, 10],
                exact: false,
            },
            Reference {
                name: "TP12",
                source: "computed here: g5, g6, g8, g11 active, x2..x4 at lower bounds",
                x: tp12_point(),
                f_rel: 1e-9,
                g_rel: 1e-9,
                active: &[4, 5, 7, 10],
                exact: true,
            },
            Reference {
                name: "TP13",
                source: "CEC2006 g10 best known (pagmo2 cec2006.cpp)",
                x: vec![
                    579.306685017979589,
                    1359.97067807935605,
                    5109.97065743133317,
                    182.01769963061534,
                    295.601173702746792,
                    217.982300369384632,
                    286.41652592786852,
                    395.601173702746735,
                ],
                f_rel: 1e-10,
                g_rel: 1e-9,
                active: &[0, 1, 2, 3, 4, 5],
                exact: false,
            },
            Reference {
                name: "TP14",
                source: "TP_PROBLEMS.md (lower bound of x1 + x2 + x3)",
                x: vec![100.0, 1000.0, 1000.0, 200.0, 300.0, 200.0, 300.0, 400.0],
                f_rel: 0.0,
                g_rel: 0.0,
                active: &[0, 1, 2],
                exact: true,
            },
            Reference {
                name: "TP15",
                source: "computed here (DE + pattern search), f = -0.74731036153",
                x: tp15_point(),
                f_rel: 1e-8,
                g_rel: 1e-9,
                active: &[0],
                exact: true,
            },
            Reference {
                name: "TP16",
                source: "CEC2006 g07 best known (pagmo2 cec2006.cpp)",
                x: vec![
                    2.17199634142692,
                    2.3636830416034,
                    8.77392573913157,
                    5.09598443745173,
                    0.990654756560493,
                    1.43057392853463,
                    1.32164415364306,
                    9.82872576524495,
                    8.2800915887356,
                    8.3759266477347,
                ],
                f_rel: 1e-10,
                g_rel: 1e-9,
                active: &[0, 1, 2, 4, 5, 6],
                exact: false,
            },
        ]
    }

    #[test]
    fn names_order_sizes_budgets() {
        let problems = all();
        assert_eq!(problems.len(), 16);
        let dims = [2, 2, 2, 3, 4, 4, 4, 5, 5, 6, 7, 7, 8, 8, 10, 10];
        let ms = [2, 2, 1, 1, 3, 7, 5, 3, 6, 6, 4, 11, 6, 6, 2, 8];
        for (k, p) in problems.iter().enumerate() {
            assert_eq!(p.name, format!("TP{}", k + 1));
            assert_eq!(p.dim, dims[k], "{}", p.name);
            assert_eq!(p.n_constraints, ms[k], "{}", p.name);
            assert_eq!(p.lower.len(), p.dim, "{}", p.name);
            assert_eq!(p.upper.len(), p.dim, "{}", p.name);
            assert!((0..p.dim).all(|i| p.lower[i] < p.upper[i]), "{}", p.name);
            assert_eq!(p.budget(), if k < 9 { 150 } else { 250 }, "{}", p.name);
            assert!(!p.source.is_empty());
        }
    }

    #[test]
    fn targets() {
        let p = by_name("TP9").unwrap();
        assert!((p.target() - (p.f_star + 0.01 * p.f_star.abs())).abs() < 1e-9);
        // TP2: 1% of 0.0958 is 9.6e-4 < 1e-3, so the absolute floor applies.
        let p = by_name("TP2").unwrap();
        assert!((p.target() - (p.f_star + 1e-3)).abs() < 1e-15);
        let p = by_name("TP8").unwrap();
        assert!((p.target() - 1e-3).abs() < 1e-15);
        assert_eq!(by_name("TP14").unwrap().target(), 2121.0);
    }

    #[test]
    fn by_name_is_case_insensitive() {
        assert_eq!(by_name("tp7").unwrap().name, "TP7");
        assert_eq!(by_name("Tp16").unwrap().name, "TP16");
        assert_eq!(by_name("TP1").unwrap().name, "TP1");
        assert!(by_name("tp17").is_none());
        assert!(by_name("TP0").is_none());
        assert!(by_name("").is_none());
    }

    #[test]
    fn in_bounds_slack_and_feasibility_convention() {
        let p = by_name("TP3").unwrap();
        // width 2: slack 2e-9 on each side.
        assert!(p.in_bounds(&[1.0 + 1e-9, -1.0 - 1e-9]));
        assert!(!p.in_bounds(&[1.0 + 3e-9, 0.0]));
        assert!(!p.in_bounds(&[0.0, -1.0 - 3e-9]));
        assert!(!p.in_bounds(&[0.0]));
        assert!(!p.in_bounds(&[0.0, 0.0, 0.0]));
        assert!(!p.in_bounds(&[f64::NAN, 0.0]));
        // g = x2 - x1^2 <= 0 is feasible; g = 0 is feasible (tolerance 0).
        assert!(p.is_feasible(&[0.5, 0.25]));
        assert!(!p.is_feasible(&[0.5, 0.25 + 1e-15]));
        assert!(p.is_feasible(&[1.0, 0.0]));
        // Out of the box is never feasible, even when g <= 0 there.
        assert!(!p.is_feasible(&[2.0, 0.0]));
        assert_eq!(p.eval_constraints(&[0.5, 0.0]), vec![-0.25]);
    }

    fn assert_finite(p: &TestProblem, x: &[f64]) {
        let f = (p.objective)(x);
        assert!(f.is_finite(), "{}: f({x:?}) = {f}", p.name);
        let g = p.eval_constraints(x);
        assert!(g.iter().all(|v| v.is_finite()), "{}: g({x:?}) = {g:?}", p.name);
    }

    #[test]
    fn finite_at_centre_corners_and_random_points() {
        let mut rng = Lcg(12345);
        for p in all() {
            let centre: Vec<f64> = (0..p.dim).map(|i| 0.5 * (p.lower[i] + p.upper[i])).collect();
            assert_finite(&p, &centre);
            assert!(p.in_bounds(&centre));
            if p.dim <= 5 {
                for mask in 0..(1usize << p.dim) {
                    let corner: Vec<f64> = (0..p.dim).map(|i| if mask >> i & 1 == 1 { p.upper[i] } else { p.lower[i] }).collect();
                    assert_finite(&p, &corner);
                    assert!(p.in_bounds(&corner));
                }
            }
            for _ in 0..1000 {
                let x = rng.point(&p);
                assert_finite(&p, &x);
                assert!(p.in_bounds(&x));
            }
        }
    }

    #[test]
    fn singular_origins() {
        // TP2: f = 0 at the origin, and the x1 -> 0 limit is continuous.
        let p = by_name("TP2").unwrap();
        assert_eq!((p.objective)(&[0.0, 0.0]), 0.0);
        assert!(!p.is_feasible(&[0.0, 0.0]));
        let at_zero = (p.objective)(&[0.0, 0.3]);
        let near_zero = (p.objective)(&[1e-9, 0.3]);
        let expected = -(2.0 * PI).powi(3) * (2.0 * PI * 0.3).sin() / 0.3;
        assert!((at_zero - expected).abs() <= 1e-12 * expected.abs());
        assert!((at_zero - near_zero).abs() <= 1e-6 * at_zero.abs());
        assert!((p.objective)(&[1e-300, 1e-300]).is_finite());
        // TP15: f = 0 at the (infeasible) origin.
        let p = by_name("TP15").unwrap();
        assert_eq!((p.objective)(&[0.0; 10]), 0.0);
        assert!(!p.is_feasible(&[0.0; 10]));
        assert_finite(&p, &[1e-200; 10]);
    }

    #[test]
    fn best_known_points_reach_f_star_and_are_feasible() {
        for r in references() {
            let p = by_name(r.name).unwrap();
            assert!(p.in_bounds(&r.x), "{} ({}) out of bounds", r.name, r.source);
            let f = (p.objective)(&r.x);
            let err = (f - p.f_star).abs();
            assert!(
                err <= r.f_rel * p.f_star.abs(),
                "{} ({}): f = {f:.12e}, f* = {:.12e}, rel err {:.2e}",
                r.name,
                r.source,
                p.f_star,
                err / p.f_star.abs()
            );
            let scale = constraint_scale(&p);
            let g = p.eval_constraints(&r.x);
            for i in 0..p.n_constraints {
                let tol = r.g_rel * scale[i];
                assert!(g[i] <= tol, "{} ({}): g{} = {:e} > {tol:e}", r.name, r.source, i + 1, g[i]);
            }
            for &i in r.active {
                let tol = r.g_rel * scale[i];
                assert!(g[i].abs() <= tol, "{} ({}): active g{} = {:e}, tol {tol:e}", r.name, r.source, i + 1, g[i]);
            }
            if r.exact {
                assert!(p.is_feasible(&r.x), "{} ({}): not feasible at tolerance 0: g = {g:?}", r.name, r.source);
            }
        }
    }

    #[test]
    fn every_problem_has_a_reference_point() {
        let refs = references();
        for p in all() {
            assert!(refs.iter().any(|r| r.name == p.name), "{} has no reference point", p.name);
        }
    }

    #[test]
    fn analytic_spot_checks() {
        // TP3 at (1/sqrt2, 1/2): 1/2 + 1/4.
        let p = by_name("TP3").unwrap();
        let x = [std::f64::consts::FRAC_1_SQRT_2, 0.5];
        assert!(((p.objective)(&x) - 0.75).abs() < 1e-15);
        assert!(p.is_feasible(&x));
        // TP10 at (5,1,5,0,5,10): -(25*9 + 1 + 16 + 16 + 16 + 36) = -310.
        let p = by_name("TP10").unwrap();
        let x = [5.0, 1.0, 5.0, 0.0, 5.0, 10.0];
        assert_eq!((p.objective)(&x), -310.0);
        assert_eq!(p.eval_constraints(&x), vec![-4.0, 0.0, 0.0, 0.0, -6.0, -10.0]);
        assert!(p.is_feasible(&x));
        // TP14 at its x*: 100 + 1000 + 1000, g1..g3 = 0 and g4..g6 < 0 by hand.
        let p = by_name("TP14").unwrap();
        let x = [100.0, 1000.0, 1000.0, 200.0, 300.0, 200.0, 300.0, 400.0];
        assert_eq!((p.objective)(&x), 2100.0);
        let g = p.eval_constraints(&x);
        assert_eq!(&g[..3], &[0.0, 0.0, 0.0]);
        assert!((g[3] - (20000.0 - 166666.504 - 10000.0 + 83333.333)).abs() < 1e-6);
        assert!((g[4] - -25000.0).abs() < 1e-9);
        assert!((g[5] - -400000.0).abs() < 1e-9);
        assert!(p.is_feasible(&x));
        // TP4: f* = (100 - 3 (3 + 0.25/sqrt3)^2)/100 = 0.703394238 (TP_PROBLEMS.md).
        let p = by_name("TP4").unwrap();
        let c = 2.0 - 0.25 / 3f64.sqrt();
        assert!((p.f_star - 0.703394238).abs() < 1e-9);
        assert!(((p.objective)(&[c, c, c]) - p.f_star).abs() < 1e-14);
        // The sphere's centre is feasible, the box centre is not.
        assert!(p.is_feasible(&[2.0, 2.0, 2.0]));
        assert!(!p.is_feasible(&[5.0, 5.0, 5.0]));
        // TP8: the corner reaches exp(-2.3^2 3.2^3) = 5.2e-76, and its f* is below the 1e-3 target.
        let p = by_name("TP8").unwrap();
        assert!((p.f_star / 5.2265273e-76 - 1.0).abs() < 1e-7);
        // TP1: the upper band g <= 1 is never active. The largest g is at the corner (500, 500):
        // (2094.9145 - 1000 sin(sqrt 500) + 1500 + 500)/5000 = 0.8912 (TP_PROBLEMS.md says
        // "about 0.84"; either way below 1).
        let p = by_name("TP1").unwrap();
        let corner = p.eval_constraints(&[500.0, 500.0])[1] + 1.0;
        let by_hand = (418.9829 * 5.0 - 1000.0 * 500f64.sqrt().sin() + 2000.0) / 5000.0;
        assert!((corner - by_hand).abs() < 1e-12 && (corner - 0.8912186).abs() < 1e-6, "{corner}");
        let mut rng = Lcg(99);
        let max_band = (0..20000).map(|_| p.eval_constraints(&rng.point(&p))[1] + 1.0).fold(f64::MIN, f64::max);
        assert!(max_band <= corner + 1e-12, "max g = {max_band}");
        // TP2 and TP15 f* are within a hair of the CEC2006 values.
        assert!((by_name("TP2").unwrap().f_star - -0.0958250414180359).abs() < 1e-10);
        assert!((by_name("TP11").unwrap().f_star - 680.630057374402).abs() < 1e-6);
        assert!((by_name("TP13").unwrap().f_star - 7049.24802052867).abs() < 1e-6);
        assert!((by_name("TP16").unwrap().f_star - 24.30620906818).abs() < 1e-8);
    }

    /// Samples points, uniformly in the box and in shrinking boxes around each reference point,
    /// and checks that no feasible one beats f* by more than 1e-9 relative.
    #[test]
    fn no_sampled_feasible_point_beats_f_star() {
        let refs = references();
        let mut rng = Lcg(2024);
        for p in all() {
            let floor = p.f_star - 1e-9 * p.f_star.abs();
            let mut feasible = 0usize;
            let check = |x: &[f64], feasible: &mut usize| {
                if p.is_feasible(x) {
                    *feasible += 1;
                    let f = (p.objective)(x);
                    assert!(f >= floor, "{}: feasible {x:?} has f = {f:.12e} < f* = {:.12e}", p.name, p.f_star);
                }
            };
            for _ in 0..20000 {
                let x = rng.point(&p);
                check(&x, &mut feasible);
            }
            for r in refs.iter().filter(|r| r.name == p.name) {
                for _ in 0..20000 {
                    let radius = 10f64.powf(-6.0 + 5.0 * rng.uniform());
                    let x: Vec<f64> = (0..p.dim)
                        .map(|i| {
                            let w = p.upper[i] - p.lower[i];
                            (r.x[i] + radius * w * (2.0 * rng.uniform() - 1.0)).clamp(p.lower[i], p.upper[i])
                        })
                        .collect();
                    check(&x, &mut feasible);
                }
            }
            assert!(feasible > 0, "{}: no feasible sample at all", p.name);
        }
    }
}
