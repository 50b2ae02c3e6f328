//! A checker on a cell's collision world ([`crate::collision::CollisionModel`] over the
//! cell's ensemble): the pairs the cell checks (members against each other and the
//! obstacles; the tool and the part may touch when the world was built with path contact),
//! exact parry3d tests. The cell's free moves are planned and checked with it.

use shared::kinematics::{Ensemble, EnsembleScratch};

use super::CollisionCheck;
use crate::collision::{CollisionModel, Placement};

/// Exact checks on a cell's world. Holds its buffers: checking allocates nothing after the
/// first.
pub struct WorldChecker<'a> {
    ensemble: &'a Ensemble,
    model: &'a CollisionModel,
    scratch: EnsembleScratch,
    placement: Placement,
    checks: u64,
}

impl<'a> WorldChecker<'a> {
    /// A checker of `model` (built on `ensemble`).
    pub fn new(ensemble: &'a Ensemble, model: &'a CollisionModel) -> WorldChecker<'a> {
        WorldChecker { ensemble, model, scratch: ensemble.scratch(), placement: Placement::default(), checks: 0 }
    }

    /// The bodies of the first touching pair at `q` (`member/link` or `obstacle/name`).
    pub fn first_touch(&mut self, q: &[f64]) -> Option<(String, String)> {
        self.checks += 1;
        if self.ensemble.update(q, &mut self.scratch).is_err() {
            return Some(("configuration".into(), format!("{} values for {} joints", q.len(), self.ensemble.dof())));
        }
        self.model.place(self.ensemble, &self.scratch, &mut self.placement);
        self.model.touching(&self.placement).map(|(a, b)| (self.model.bodies[a].name.clone(), self.model.bodies[b].name.clone()))
    }
}

impl CollisionCheck for WorldChecker<'_> {
    fn collides(&mut self, q: &[f64]) -> bool {
        self.first_touch(q).is_some()
    }

    fn checks(&self) -> u64 {
        self.checks
    }
}
