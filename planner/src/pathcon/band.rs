//! Symmetric positive definite banded systems, the normal equations of the trajectory
//! optimiser. With control points stacked point-major (`X[i·n + j]`, point i, joint j), a
//! sample at s touches only the p + 1 control points of its knot span, so JᵀJ has half
//! bandwidth w = (p + 1)·n − 1 (a little more where neighbouring samples are coupled): the
//! Cholesky factor costs N·w²/2 instead of N³/3 (N = N_cp·n: ~50× less for the 13-joint cell
//! with 60 control points). Low-rank corner couplings (the cyclic constraint, eq 4.20, ties
//! the first and last control points) are added with the Woodbury identity.

/// A symmetric N × N matrix of half bandwidth w, stored as its lower band row by row: entry
/// (i, j), i − w ≤ j ≤ i, at `i·(w + 1) + (j + w − i)`. Row-major lower storage makes every
/// inner product of the Cholesky factorisation and the forward solve a contiguous dot
/// product of two rows (the upper-row layout measured 2–3× slower: strided columns).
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

    /// Adds `v` at (i, j) (and (j, i)), i ≤ j ≤ i + w.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        debug_assert!(i <= j && j - i <= self.w && j < self.n, "({i}, {j}) outside the band {}", self.w);
        // Lower storage: row j, column i.
        self.a[j * (self.w + 1) + (i + self.w - j)] += v;
    }

    /// Entry (i, i + d).
    #[inline]
    pub fn get(&self, i: usize, d: usize) -> f64 {
        let j = i + d;
        self.a[j * (self.w + 1) + (self.w - d)]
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

    /// Factors in place into L with A = LLᵀ (L lower, same band).
    pub fn cholesky(&mut self) -> Result<(), NotPositiveDefinite> {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in 0..n {
            let lo = i.saturating_sub(w);
            for j in lo..=i {
                // L_ij = (A_ij − Σ_{k=lo}^{j−1} L_ik L_jk) / L_jj; rows i and j are contiguous in k.
                let ri = i * s + (lo + w - i);
                let rj = j * s + (lo + w - j);
                let len = j - lo;
                let dot = dot(&self.a[ri..ri + len], &self.a[rj..rj + len]);
                let idx = i * s + (j + w - i);
                let v = self.a[idx] - dot;
                if j == i {
                    if !(v > 0.0) {
                        return Err(NotPositiveDefinite(i));
                    }
                    self.a[idx] = v.sqrt();
                } else {
                    self.a[idx] = v / self.a[j * s + w];
                }
            }
        }
        Ok(())
    }

    /// Solves LLᵀ x = b in place (after [`Band::cholesky`]).
    pub fn solve(&self, b: &mut [f64]) {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        // L y = b: row-wise dot products.
        for i in 0..n {
            let lo = i.saturating_sub(w);
            let r = i * s + (lo + w - i);
            let dot = dot(&self.a[r..r + (i - lo)], &b[lo..i]);
            b[i] = (b[i] - dot) / self.a[i * s + w];
        }
        // Lᵀ x = y: column-oriented, so row i of L is again read contiguously.
        for i in (0..n).rev() {
            b[i] /= self.a[i * s + w];
            let xi = b[i];
            let lo = i.saturating_sub(w);
            let r = i * s + (lo + w - i);
            for (bk, l) in b[lo..i].iter_mut().zip(&self.a[r..r + (i - lo)]) {
                *bk -= l * xi;
            }
        }
    }
}

/// Dot product with four independent partial sums, so the compiler can keep them in one
/// vector register (a single running sum forces a serial dependency chain).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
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
        // Entry access is symmetric: (0, 1) was written as (0, 1).
        let mut c = Band::zeros(3, 1);
        c.add(0, 1, 5.0);
        assert_eq!(c.get(0, 1), 5.0);
    }
}
