//! Tagged noise streams (§5.5): one xoshiro256** generator per noise source, seeded from
//! `(seed, tag)` so that adding or changing one source leaves every other stream unchanged.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256StarStar;

/// SplitMix64 finaliser: a bijective 64-bit mix.
const fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a hash of a tag.
const fn fnv1a(tag: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut i = 0;
    while i < tag.len() {
        h ^= tag[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

/// One noise source: a xoshiro256** stream seeded from `(seed, tag)`, with uniform, normal
/// (Box–Muller) and lognormal draws.
#[derive(Debug, Clone)]
pub struct NoiseStream {
    rng: Xoshiro256StarStar,
    spare: Option<f64>,
}

impl NoiseStream {
    /// The stream for noise source `tag` of trial `seed`.
    pub fn new(seed: u64, tag: &str) -> NoiseStream {
        let key = mix64(mix64(seed) ^ fnv1a(tag.as_bytes()));
        NoiseStream { rng: Xoshiro256StarStar::seed_from_u64(key), spare: None }
    }

    /// Uniform in [0, 1), 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal N(0, 1) (Box–Muller; the second value of each pair is kept for the
    /// next call).
    pub fn gauss(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// Lognormal factor LN(0, σ) = exp(σ·N(0, 1)) (median 1).
    pub fn lognormal(&mut self, sigma: f64) -> f64 {
        (sigma * self.gauss()).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a: Vec<f64> = (0..5)
            .map({
                let mut s = NoiseStream::new(7, "x");
                move |_| s.gauss()
            })
            .collect();
        let b: Vec<f64> = (0..5)
            .map({
                let mut s = NoiseStream::new(7, "x");
                move |_| s.gauss()
            })
            .collect();
        assert_eq!(a, b);
        let mut c = NoiseStream::new(7, "y");
        let mut d = NoiseStream::new(8, "x");
        assert_ne!(a[0], c.gauss());
        assert_ne!(a[0], d.gauss());
    }

    #[test]
    fn gauss_has_unit_moments() {
        let mut s = NoiseStream::new(1, "moments");
        let n = 200_000;
        let (mut m1, mut m2) = (0.0, 0.0);
        for _ in 0..n {
            let z = s.gauss();
            m1 += z;
            m2 += z * z;
        }
        m1 /= n as f64;
        m2 /= n as f64;
        assert!(m1.abs() < 0.01, "mean {m1}");
        assert!((m2 - 1.0).abs() < 0.01, "variance {m2}");
    }
}
