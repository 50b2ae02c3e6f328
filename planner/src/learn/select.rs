//! Uncertainty-based choice of the next experiment (chapter 7: eq 7.2–7.4, Algorithms 14, 15).
//!
//! - eq 7.2: P(g_i(x) ≥ 0) = ½ [1 − erf(−μ_i(x) / (σ_i(x) √2))], from the GP posterior of g_i;
//! - eq 7.3: P^c(x) = Π_i P(g_i(x) ≥ 0), the constraints taken as independent;
//! - eq 7.4: with the candidates sorted by f (low to high; equal f: P^c high to low),
//!   P_1 = P^c_1 and P_i = P^c_i Π_{j<i} (1 − P_j): the probability that x_i is the optimum
//!   among the candidates. Algorithm 14 picks the largest P_i.
//! - Algorithm 15 removes candidates whose P^c is below a threshold ε, lowering ε while more
//!   than a fraction μ of the candidates would go.
//!
//! eq 7.4 is implemented as printed (the product runs over 1 − P_j, not 1 − P^c_j).
//! Owns: these formulas. Knows nothing about GPs or files.

/// eq 7.2: the probability that a quantity with posterior mean `mean` and variance `var` is
/// ≥ 0. A zero variance gives a step.
pub fn prob_nonnegative(mean: f64, var: f64) -> f64 {
    if !(var > 0.0) {
        return if mean >= 0.0 { 1.0 } else { 0.0 };
    }
    0.5 * libm::erfc(-mean / (var.sqrt() * core::f64::consts::SQRT_2))
}

/// The result of Algorithm 14.
#[derive(Debug, Clone, PartialEq)]
pub struct Pick {
    /// Index of the chosen candidate in the caller's arrays.
    pub index: usize,
    /// Its probability of being the optimum (eq 7.4).
    pub p_optimum: f64,
    /// The caller's indices in the order of eq 7.4 (f ascending, ties by P^c descending).
    pub order: Vec<usize>,
    /// P_i for each entry of `order`.
    pub p_in_order: Vec<f64>,
}

/// Algorithm 14 (PickTestPoint) on objective values `f` and feasibility probabilities `pc`
/// (eq 7.3) of the same candidates. `None` when there are no candidates. The first
/// maximum wins on ties (the candidate with the lower objective).
pub fn pick(f: &[f64], pc: &[f64]) -> Option<Pick> {
    assert_eq!(f.len(), pc.len(), "one feasibility probability per candidate");
    if f.is_empty() {
        return None;
    }
    let mut order: Vec<usize> = (0..f.len()).collect();
    order.sort_by(|&a, &b| f[a].total_cmp(&f[b]).then(pc[b].total_cmp(&pc[a])).then(a.cmp(&b)));
    let mut p_in_order = Vec::with_capacity(order.len());
    // survive = Π_{j<i} (1 − P_j)
    let mut survive = 1.0;
    let (mut best, mut best_p) = (0, f64::NEG_INFINITY);
    for (pos, &i) in order.iter().enumerate() {
        let p = pc[i] * survive;
        p_in_order.push(p);
        if p > best_p {
            best_p = p;
            best = pos;
        }
        survive *= 1.0 - p;
    }
    Some(Pick { index: order[best], p_optimum: best_p, order, p_in_order })
}

/// The constants of Algorithm 15.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PruneSettings {
    /// ε: initial threshold on P^c.
    pub epsilon: f64,
    /// μ: initial bound on the fraction of candidates pruned at once.
    pub fraction: f64,
    /// k₁: below this ε the fraction bound is relaxed instead of ε.
    pub k1: f64,
    /// k₂: stop relaxing once μ is below this.
    pub k2: f64,
}

impl Default for PruneSettings {
    fn default() -> Self {
        PruneSettings { epsilon: 0.01, fraction: 0.5, k1: 1e-4, k2: 0.01 }
    }
}

/// Algorithm 15 (PruneCandidates): which candidates to remove (true = prune), from their
/// probabilities of meeting all constraints.
///
/// ```
/// use planner::learn::{prune, PruneSettings};
/// // Half the candidates are hopeless: with μ = 0.5 all of them go.
/// let pc = [0.9, 0.8, 1e-6, 1e-7];
/// assert_eq!(prune(&pc, &PruneSettings::default()), vec![false, false, true, true]);
/// ```
pub fn prune(pc: &[f64], s: &PruneSettings) -> Vec<bool> {
    if pc.is_empty() {
        return Vec::new();
    }
    let (mut eps, mut mu) = (s.epsilon, s.fraction);
    let count = |eps: f64| pc.iter().filter(|&&p| p < eps).count();
    let mut t = count(eps);
    while t as f64 / pc.len() as f64 > mu {
        if eps < s.k1 {
            mu /= 2.0;
        } else {
            eps /= 2.0;
        }
        t = count(eps);
        if mu < s.k2 {
            break;
        }
    }
    pc.iter().map(|&p| p < eps).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feasibility_probability_is_the_normal_cdf() {
        assert!((prob_nonnegative(0.0, 1.0) - 0.5).abs() < 1e-15);
        // Φ(1) = 0.841344746068543, Φ(−2) = 0.0227501319481792 (tables).
        assert!((prob_nonnegative(2.0, 4.0) - 0.841344746068543).abs() < 1e-12);
        assert!((prob_nonnegative(-2.0, 1.0) - 0.022750131948179).abs() < 1e-12);
        assert_eq!(prob_nonnegative(-1e-9, 0.0), 0.0);
        assert_eq!(prob_nonnegative(0.0, 0.0), 1.0);
        // Far tails stay accurate (erfc, not 1 − erf).
        assert!((prob_nonnegative(-10.0, 1.0) / 7.619853024160527e-24 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn eq_7_4_by_hand() {
        // Candidates (f, P^c): a (3, 0.5), b (1, 0.2), c (2, 0.9), d (2, 0.6).
        // Sorted: b, c, d, a (c before d: equal f, higher P^c first).
        // P_b = 0.2
        // P_c = 0.9 · 0.8 = 0.72
        // P_d = 0.6 · 0.8 · 0.28 = 0.1344
        // P_a = 0.5 · 0.8 · 0.28 · 0.8656 = 0.0969472
        let f = [3.0, 1.0, 2.0, 2.0];
        let pc = [0.5, 0.2, 0.9, 0.6];
        let p = pick(&f, &pc).unwrap();
        assert_eq!(p.order, vec![1, 2, 3, 0]);
        let expected = [0.2, 0.72, 0.1344, 0.0969472];
        for (got, want) in p.p_in_order.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        assert_eq!(p.index, 2);
        assert!((p.p_optimum - 0.72).abs() < 1e-12);
        assert!(pick(&[], &[]).is_none());
    }

    #[test]
    fn certain_first_candidate_takes_all_the_mass() {
        let p = pick(&[0.0, 1.0, 2.0], &[1.0, 1.0, 1.0]).unwrap();
        assert_eq!(p.index, 0);
        assert_eq!(p.p_in_order, vec![1.0, 0.0, 0.0]);
    }

    #[test]
    fn pruning_follows_algorithm_15() {
        let s = PruneSettings::default();
        // Nothing below ε: nothing pruned.
        assert_eq!(prune(&[0.5, 0.3], &s), vec![false, false]);
        // 3 of 4 below ε = 0.01 (75 % > μ): ε halves to 0.005, where 2 of 4 (50 %) are below.
        let pc = [0.9, 0.008, 0.001, 0.0001];
        assert_eq!(prune(&pc, &s), vec![false, false, true, true]);
        // All hopeless: ε falls below k₁, then μ halves until it is below k₂ and everything
        // under the final ε goes.
        let pc = [1e-9, 1e-9, 1e-9, 1e-9];
        assert_eq!(prune(&pc, &s), vec![true; 4]);
        // Candidates between k₁ and ε survive when they are the majority.
        let pc = [0.003, 0.003, 0.003, 1e-9];
        assert_eq!(prune(&pc, &s), vec![false, false, false, true]);
    }
}
