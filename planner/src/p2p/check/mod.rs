//! Collision checking of configurations and of motions between them.
//!
//! Two checkers answer the same question — does the robot at Θ touch itself or the scene? —
//! behind one trait: [`ExactChecker`] on the real geometry (parry3d), the reference and the
//! final word on every returned path, the sphere checker for planning speed, and
//! [`WorldChecker`] on a whole cell's collision world (its free moves). A motion
//! Θ_a → Θ_b is free when every configuration on the straight joint-space segment at steps of
//! at most `max_step` per joint is ([`segment_free`]): the checked points are visited coarse
//! to fine (midpoint first), so a blocked segment is usually refused after a few checks.
//!
//! Owns: checking. Must not touch: search, timing.

mod exact;
mod spheres;
mod world;

pub use exact::{ExactChecker, Touch};
pub use spheres::{LANES, MARGIN_M, SphereChecker, SphereStats};
pub use world::WorldChecker;

/// A configuration checker.
pub trait CollisionCheck {
    /// Whether the robot at `q` touches itself or the scene (limits are not its business).
    fn collides(&mut self, q: &[f64]) -> bool;
    /// Configurations checked so far.
    fn checks(&self) -> u64;
}

/// One degree (rad): the chapter's configuration-space resolution.
pub const ONE_DEGREE: f64 = core::f64::consts::PI / 180.0;

/// The final validation's resolution: at most 0.5° per joint between checked configurations.
pub const VALIDATION_STEP: f64 = 0.5 * ONE_DEGREE;

/// Whether the straight segment a → b is free at steps of at most `max_step` per joint (the
/// end points included; module docs). `scratch` holds one configuration.
pub fn segment_free(c: &mut impl CollisionCheck, a: &[f64], b: &[f64], max_step: f64, scratch: &mut Vec<f64>) -> bool {
    let span = a.iter().zip(b).map(|(x, y)| (y - x).abs()).fold(0.0, f64::max);
    let n = ((span / max_step).ceil() as usize).max(1);
    scratch.resize(a.len(), 0.0);
    let at = |k: usize, scratch: &mut Vec<f64>| {
        let t = k as f64 / n as f64;
        for ((s, x), y) in scratch.iter_mut().zip(a).zip(b) {
            *s = x + t * (y - x);
        }
    };
    // Ends first, then the van der Corput order of the interior points: coarse to fine.
    for k in [n, 0] {
        at(k, scratch);
        if c.collides(scratch) {
            return false;
        }
    }
    let mut stride = n.next_power_of_two();
    while stride > 1 {
        let half = stride / 2;
        let mut k = half;
        while k < n {
            if !k.is_multiple_of(stride) {
                at(k, scratch);
                if c.collides(scratch) {
                    return false;
                }
            }
            k += stride;
        }
        stride = half;
    }
    true
}

/// The first segment of `path` that is not free at `max_step` (its index), or none.
pub fn path_free(c: &mut impl CollisionCheck, path: &[Vec<f64>], max_step: f64) -> Option<usize> {
    let mut scratch = Vec::new();
    path.windows(2).position(|w| !segment_free(c, &w[0], &w[1], max_step, &mut scratch))
}
