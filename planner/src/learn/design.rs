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
//! Below d = 6 the chapter's design has nothing random, so every seed would give the same
//! run and repeated runs would say nothing about the method's spread. [`Design::Jittered`]
//! (the default) moves each design point by a seeded random amount, up to r_initial/8 of the
//! range per axis and inwards at the faces, and [`Design::Table71`] keeps the chapter's points
//! exactly.
//!
//! Owns: the design and Table 7.1's constants.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Which exploratory design a learner runs (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Design {
    /// Table 7.1's points, each moved by a seeded random amount (the default).
    #[default]
    Jittered,
    /// Table 7.1's points exactly.
    #[value(name = "table-7-1")]
    Table71,
}

/// The design of `kind` (normalised coordinates, on the 2^-40 lattice).
pub fn design(kind: Design, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let points = exploratory(dim, seed);
    if kind == Design::Table71 {
        return points;
    }
    let reach = table_7_1(dim).1 / 8.0;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x6a69_7474_6572); // "jitter"
    let lattice = (1u64 << 40) as f64;
    points
        .into_iter()
        .map(|p| {
            p.into_iter()
                .map(|v| {
                    let step = reach * rng.random::<f64>();
                    let moved = if v <= 0.0 {
                        step
                    } else if v >= 1.0 {
                        1.0 - step
                    } else {
                        v + reach * (2.0 * rng.random::<f64>() - 1.0)
                    };
                    (moved.clamp(0.0, 1.0) * lattice).round() / lattice
                })
                .collect()
        })
        .collect()
}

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
    fn jitter_is_seeded_small_and_inside() {
        for d in [2, 4, 5, 7] {
            let exact = exploratory(d, 3);
            let a = design(Design::Jittered, d, 3);
            assert_eq!(a, design(Design::Jittered, d, 3), "same seed, same design");
            assert_ne!(a, design(Design::Jittered, d, 4), "another seed, another design (d = {d})");
            assert_eq!(design(Design::Table71, d, 3), exact);
            let reach = table_7_1(d).1 / 8.0;
            for (p, q) in a.iter().zip(&exact) {
                for (v, w) in p.iter().zip(q) {
                    assert!((0.0..=1.0).contains(v) && (v - w).abs() <= reach + 1e-12, "{v} from {w}");
                }
            }
        }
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
