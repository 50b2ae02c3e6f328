//! Point-to-point motion (chapter 3): collision-free joint paths from a start to a goal
//! configuration, and their timing.
//!
//! **Problem (§3.2).** Θ ∈ C ⊂ ℝⁿ within the joint limits; C_free the configurations where
//! the robot R(Θ) and its attached bodies touch neither the scene O nor themselves. Given
//! Θ_start, Θ_goal ∈ C_free and ε, find a continuous path P(s) ⊂ C_free with P(0) = Θ_start
//! and ‖P(1) − Θ_goal‖∞ ≤ ε, and time it to minimise the execution time under the joint
//! velocity and acceleration limits.
//!
//! Rooms: [`request`] (the JSON contract of `planner p2p`), [`scene`] (bodies, pairs, files
//! loaded once per batch), [`check`] (exact and sphere collision checking, motions),
//! [`search`] (CODES3 and the chapter's baselines), `plan` (answering a request:
//! [`P2pPlanner`]).
//!
//! Owns: free motion. Must not touch: path-constrained planning (`pathcon`), the job layer.

pub mod bench;
pub mod check;
mod plan;
pub mod request;
pub mod scene;
pub mod search;
pub mod suite;
pub mod timing;

pub use check::{CollisionCheck, ExactChecker, SphereChecker, Touch, WorldChecker, path_free, segment_free};
pub use plan::{DEFAULT_ACCELERATION_PER_SPEED, P2pPlanner, with_default_acceleration};
pub use request::{P2pResult, PlannerName, Request, RequestError, Status};
pub use scene::{Scene, SceneCache};
