//! The exploratory experiments (chapter 7, §7.3.1 and Table 7.1).
//!
//! Points live in the normalised box [0, 1]^d. The design follows the chapter's text (and
//! ../shared/TP_PROBLEMS.md, which fixes the contradictions of Table 7.1):
//!
//! | d | design | points | n_c | r_initial |
//! |---|---|---|---|---|
//! | 1, 2 | 3^d full factorial (low / mid / high) | 3, 9 | 3 | 0.5 |
//! | 3, 4 | 2^d + 1: the corners and the centre | 9, 17 | 3 | 0.5 |
//! | 5 | 2^5 + 1 | 33 | 2 | 1.0 |
//! | 6 … 8 | randomized fractional 2^(d−m) + 1, d − m = 5: 32 of the 2^d corners drawn at random, and the centre | 33 | 2 | 1.0 |
//! | ≥ 9 | as above | 33 | 1 | 1.0 |
//!
//! n_c is the number of candidate neighbours per direction along each axis, r_initial the
//! sampling resolution associated with the design points (a tested point of resolution r
//! spawns candidates at spacing r/2).
//!
//! Owns: the design and Table 7.1's constants.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Table 7.1 for dimension `dim`: (n_c, r_initial).
pub fn table_7_1(dim: usize) -> (usize, f64) {
    match dim {
        0..=4 => (3, 0.5),
        5..=8 => (2, 1.0),
        _ => (1, 1.0),
    }
}

/// Most corners the design uses (2^(d−m) with d − m = 5).
pub const MAX_CORNERS: usize = 32;

/// The exploratory design in normalised coordinates. `seed` draws the corner subset for
/// d > 5 and nothing else.
///
/// ```
/// let d = planner::learn::exploratory(4, 0);
/// assert_eq!(d.len(), 17);
/// assert_eq!(d[16], vec![0.5; 4]);
/// ```
pub fn exploratory(dim: usize, seed: u64) -> Vec<Vec<f64>> {
    assert!(dim >= 1, "a design needs at least one dimension");
    if dim <= 2 {
        let levels = [0.0, 0.5, 1.0];
        let n = 3usize.pow(dim as u32);
        return (0..n)
            .map(|k| {
                let mut k = k;
                (0..dim)
                    .map(|_| {
                        let l = levels[k % 3];
                        k /= 3;
                        l
                    })
                    .collect()
            })
            .collect();
    }
    let corner = |bits: u64| -> Vec<f64> { (0..dim).map(|i| ((bits >> i) & 1) as f64).collect() };
    let mut out: Vec<Vec<f64>> = if dim <= 5 {
        (0..1u64 << dim).map(corner).collect()
    } else {
        // A seeded random subset of the 2^d corners, without repetition, in drawing order.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x6465_7369_676e); // "design"
        let mut chosen: Vec<u64> = Vec::with_capacity(MAX_CORNERS);
        let space = if dim >= 64 { u64::MAX } else { (1u64 << dim) - 1 };
        while chosen.len() < MAX_CORNERS {
            let c = rng.random_range(0..=space);
            if !chosen.contains(&c) {
                chosen.push(c);
            }
        }
        chosen.into_iter().map(corner).collect()
    };
    out.push(vec![0.5; dim]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_follow_the_chapter() {
        // TP1–TP3: 9, TP4: 9, TP5/TP6/TP7: 17, d ≥ 5: 33 (§7.4.1.2).
        for (d, n) in [(1, 3), (2, 9), (3, 9), (4, 17), (5, 33), (6, 33), (8, 33), (10, 33)] {
            let pts = exploratory(d, 1);
            assert_eq!(pts.len(), n, "d = {d}");
            assert!(pts.iter().all(|p| p.len() == d && p.iter().all(|v| [0.0, 0.5, 1.0].contains(v))));
            // No point repeats.
            for i in 0..pts.len() {
                for j in 0..i {
                    assert_ne!(pts[i], pts[j], "d = {d}");
                }
            }
        }
        // The 3² design has every low/mid/high combination.
        let g = exploratory(2, 0);
        for a in [0.0, 0.5, 1.0] {
            for b in [0.0, 0.5, 1.0] {
                assert!(g.contains(&vec![a, b]));
            }
        }
    }

    #[test]
    fn fractional_design_is_seeded() {
        assert_eq!(exploratory(7, 3), exploratory(7, 3));
        assert_ne!(exploratory(7, 3), exploratory(7, 4));
        // Every chosen point is a corner, plus the centre last.
        let d = exploratory(9, 5);
        assert_eq!(d[32], vec![0.5; 9]);
        assert!(d[..32].iter().all(|p| p.iter().all(|v| *v == 0.0 || *v == 1.0)));
    }

    #[test]
    fn table_values() {
        assert_eq!(table_7_1(2), (3, 0.5));
        assert_eq!(table_7_1(4), (3, 0.5));
        assert_eq!(table_7_1(5), (2, 1.0));
        assert_eq!(table_7_1(8), (2, 1.0));
        assert_eq!(table_7_1(9), (1, 1.0));
    }
}
