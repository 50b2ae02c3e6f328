//! Symmetric positive definite banded systems, the normal equations of the trajectory
//! optimiser. With control points stacked point-major (`X[i·n + j]`, point i, joint j), a
//! sample at s touches only the p + 1 control points of its knot span, so JᵀJ has half
//! bandwidth w = (p + 1)·n − 1 (a little more where neighbouring samples are coupled): the
//! Cholesky factor costs N·w²/2 instead of N³/3 (N = N_cp·n: ~50× less for the 13-joint cell
//! with 60 control points). Low-rank corner couplings (the cyclic constraint, eq 4.20, ties
//! the first and last control points) are added with the Woodbury identity.

/// Upper band of a symmetric N × N matrix: entry (i, i + d) for d ≤ w at `i·(w + 1) + d`.
#[derive(Debug, Clone)]
pub struct Band {
    n: usize,
    w: usize,
    a: Vec<f64>,
}

/// The matrix is not positive definite (pivot index).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotPositiveDefinite(pub usize);

impl Band {
    /// A zero matrix of size `n` and half bandwidth `w`.
    pub fn zeros(n: usize, w: usize) -> Band {
        Band { n, w, a: vec![0.0; n * (w + 1)] }
    }

    /// Size.
    pub fn size(&self) -> usize {
        self.n
    }

    /// Half bandwidth.
    pub fn bandwidth(&self) -> usize {
        self.w
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.a.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds `v` at (i, j), i ≤ j ≤ i + w.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        debug_assert!(i <= j && j - i <= self.w && j < self.n, "({i}, {j}) outside the band {}", self.w);
        self.a[i * (self.w + 1) + (j - i)] += v;
    }

    /// Entry (i, i + d).
    #[inline]
    pub fn get(&self, i: usize, d: usize) -> f64 {
        self.a[i * (self.w + 1) + d]
    }

    /// `self · x` (both triangles).
    pub fn mul(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..self.n {
            out[i] += self.get(i, 0) * x[i];
            for d in 1..=self.w.min(self.n - 1 - i) {
                let v = self.get(i, d);
                out[i] += v * x[i + d];
                out[i + d] += v * x[i];
            }
        }
    }

    /// Factors in place into U with A = UᵀU (U upper, same band).
    pub fn cholesky(&mut self) -> Result<(), NotPositiveDefinite> {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in 0..n {
            let top = i.saturating_sub(w);
            for d in 0..=w.min(n - 1 - i) {
                let j = i + d;
                let mut sum = self.a[i * s + d];
                // Σ_k U[k][i] U[k][j] over rows k that reach column j.
                for k in j.saturating_sub(w).max(top)..i {
                    sum -= self.a[k * s + (i - k)] * self.a[k * s + (j - k)];
                }
                if d == 0 {
                    if !(sum > 0.0) {
                        return Err(NotPositiveDefinite(i));
                    }
                    self.a[i * s] = sum.sqrt();
                } else {
                    self.a[i * s + d] = sum / self.a[i * s];
                }
            }
        }
        Ok(())
    }

    /// Solves UᵀU x = b in place (after [`Band::cholesky`]).
    pub fn solve(&self, b: &mut [f64]) {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in 0..n {
            let mut v = b[i];
            for k in i.saturating_sub(w)..i {
                v -= self.a[k * s + (i - k)] * b[k];
            }
            b[i] = v / self.a[i * s];
        }
        for i in (0..n).rev() {
            let mut v = b[i];
            for d in 1..=w.min(n - 1 - i) {
                v -= self.a[i * s + d] * b[i + d];
            }
            b[i] = v / self.a[i * s];
        }
    }
}

/// Solves (B + Σ_r u_r u_rᵀ) x = b with B factored ([`Band::cholesky`]) and the columns
/// `u` dense: x = y − Z (I + UᵀZ)⁻¹ Uᵀ y with y = B⁻¹b, Z = B⁻¹U.
pub fn solve_low_rank(b_fact: &Band, u: &[Vec<f64>], rhs: &mut [f64]) -> Result<(), NotPositiveDefinite> {
    b_fact.solve(rhs);
    if u.is_empty() {
        return Ok(());
    }
    let r = u.len();
    let z: Vec<Vec<f64>> = u
        .iter()
        .map(|col| {
            let mut v = col.clone();
            b_fact.solve(&mut v);
            v
        })
        .collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let s = nalgebra::DMatrix::from_fn(r, r, |i, j| dot(&u[i], &z[j]) + if i == j { 1.0 } else { 0.0 });
    let uy = nalgebra::DVector::from_fn(r, |i, _| dot(&u[i], rhs));
    let c = s.cholesky().ok_or(NotPositiveDefinite(b_fact.size()))?.solve(&uy);
    for (k, zk) in z.iter().enumerate() {
        for (x, zv) in rhs.iter_mut().zip(zk) {
            *x -= c[k] * zv;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn random_band(n: usize, w: usize, seed: u64) -> (Band, DMatrix<f64>) {
        // Deterministic pseudo-random SPD banded matrix: diagonal dominance.
        let mut x = seed;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f64 / 5_000.0 - 1.0
        };
        let mut b = Band::zeros(n, w);
        let mut d = DMatrix::zeros(n, n);
        for i in 0..n {
            for j in i..(i + w + 1).min(n) {
                let v = if i == j { 2.0 * w as f64 + 1.0 + next().abs() } else { next() };
                b.add(i, j, v);
                d[(i, j)] = v;
                d[(j, i)] = v;
            }
        }
        (b, d)
    }

    #[test]
    fn banded_solve_matches_dense_lu() {
        for (n, w) in [(1, 0), (7, 2), (40, 5), (60, 59), (100, 12)] {
            let (mut b, d) = random_band(n, w, 0x9e37_79b9 + n as u64);
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let mut y = vec![0.0; n];
            b.mul(&rhs, &mut y);
            let dy = &d * DVector::from_vec(rhs.clone());
            assert!((DVector::from_vec(y.clone()) - dy).norm() < 1e-10);
            b.cholesky().unwrap();
            let mut x = rhs.clone();
            b.solve(&mut x);
            let want = d.clone().lu().solve(&DVector::from_vec(rhs)).unwrap();
            assert!((DVector::from_vec(x) - want).norm() < 1e-10, "n {n} w {w}");
        }
    }

    #[test]
    fn low_rank_corner_matches_dense() {
        let (n, w) = (30, 3);
        let (mut b, mut d) = random_band(n, w, 7);
        // Tie entry 0 to entry n − 1 (a cyclic constraint), and entry 1 to n − 2.
        let mut u = vec![vec![0.0; n], vec![0.0; n]];
        u[0][0] = 2.0;
        u[0][n - 1] = -2.0;
        u[1][1] = 1.5;
        u[1][n - 2] = -1.5;
        for col in &u {
            let c = DVector::from_vec(col.clone());
            d += &c * c.transpose();
        }
        b.cholesky().unwrap();
        let rhs: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let mut x = rhs.clone();
        solve_low_rank(&b, &u, &mut x).unwrap();
        let want = d.lu().solve(&DVector::from_vec(rhs)).unwrap();
        assert!((DVector::from_vec(x) - want).norm() < 1e-9);
    }

    #[test]
    fn indefinite_is_reported() {
        let mut b = Band::zeros(3, 1);
        b.add(0, 0, 1.0);
        b.add(0, 1, 2.0);
        b.add(1, 1, 1.0);
        b.add(2, 2, 1.0);
        assert_eq!(b.cholesky(), Err(NotPositiveDefinite(1)));
    }
}
