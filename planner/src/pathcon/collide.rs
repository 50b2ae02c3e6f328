//! The collision world moved to [`crate::collision`]; this name stays for pathcon's callers.
pub use crate::collision::{Body, Clearance, CollisionConfig, CollisionModel, Contact, ObstacleConfig, Placement};
