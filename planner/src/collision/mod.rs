//! One collision world for every planner (chapter 4, eq 4.17 and Fig 4.19): bodies placed by
//! the cell's kinematics, and the signed distances between them.
//!
//! **Problem.** A body B is a link with collision elements, or an obstacle, fixed to a frame
//! of the cell's ensemble; at a configuration q it occupies T_B(q)·G_B, G_B its geometry in
//! its frame. For every checked pair (a, b) the world answers the signed distance
//! d_ab(q) = dist(T_a G_a, T_b G_b) (negative: penetration depth) with witness points p_a,
//! p_b and the unit normal n̂ from b to a.
//!
//! **Geometry.** URDF primitives (box, cylinder, capsule, sphere) are exact parry3d shapes.
//! Meshes (STL, OBJ, COLLADA; URDF `package://` or relative paths, with `scale`; scenario
//! obstacles of kind `mesh`) are convex pieces, one convex hull per object of the file: solid,
//! so a body inside a closed mesh reads as a penetration (see [`Mesh`] and BENCHMARKS.md for
//! why not a triangle mesh). Every body also has a sphere set that contains it
//! ([`spheres`]). An element the world cannot represent — an unreadable file, an unknown
//! format, an empty or flat mesh, a degenerate scale, a non-positive dimension — is a
//! [`CollisionError`] naming the link or obstacle and the file: no element is ever skipped.
//!
//! **Score (eq 4.17).** For every checked pair closer than the margin m the optimiser adds
//! the residual w·(m − d), linearised with the point Jacobians at the witness points:
//! ∂d/∂q = n̂ᵀ(J(p_a) − J(p_b)). This is eq 4.17 made a penetration depth (Table 4.3 reports
//! "accumulated penetration depth"; the printed exponential of a sum of signed distances over
//! all pairs does not vanish when nothing touches).
//!
//! **Exact distances, not spheres, inside the optimiser (by default).** The dissertation
//! scores sphere pairs because mesh distances (FCL) were slow. Sphere sets that *contain* the
//! bodies overestimate badly where it matters: the mobile base's chassis box against the board
//! is −184 mm by spheres and +92 mm exactly, an iiwa's links 5 and 7 are −42 mm by spheres and
//! +34 mm exactly. Penetrations that are not there make feasible paths infeasible, and
//! distances between primitives and convex pieces with parry3d cost microseconds, so the
//! optimiser measures those; `collision.model = "spheres"` keeps the dissertation's sphere
//! score (centres as witness points) for comparison. The sphere sets stay the broad phase:
//! one bounding sphere per body rejects distant pairs with one distance (the dissertation's
//! adaptive checking, in space).
//!
//! **Pairs.** Checked: every pair of bodies that can move relative to each other, except
//! links adjacent across one joint (they touch at the joint by construction), the moving
//! frame and the reference of each path (the tool works on the part: contact is the point),
//! and pairs the configuration allows. Bodies moved by exactly the same joints are one rigid
//! group.
//!
//! **Final check.** [`CollisionModel::check`] computes exact distances of every checked pair
//! at dense samples of a trajectory: it is collision-free only if all are positive.
//!
//! Owns: geometry loading (URDF collision elements, mesh files, obstacles), bodies, pairs,
//! distances, sphere sets. Must not touch: planning (no import from any planner), the
//! scenario format beyond [`CollisionConfig`] and [`ObstacleConfig`].
//!
//! Building a world from a cell without a scenario:
//! ```no_run
//! use planner::collision::{CollisionConfig, CollisionModel, Geometry, Mesh, Obstacle};
//! use shared::{config::Cell, embedded::FileRef, math::pose_from_xyz_rpy};
//! let cell_file = FileRef::disk("configs/cells/planar_mobile_arm.toml");
//! let cell = Cell::load(&cell_file).unwrap();
//! let mesh = Mesh::load(&FileRef::disk("fixture.stl"), [0.001; 3]).unwrap(); // drawn in mm
//! let fixture = Obstacle {
//!     name: "fixture".into(),
//!     frame: "world".into(),
//!     pose: pose_from_xyz_rpy([1.0, 0.0, 0.0], [0.0; 3]),
//!     geometry: Geometry::mesh(mesh.into()),
//! };
//! let world =
//!     CollisionModel::build(&cell.ensemble, &cell.config, &cell_file, &[fixture], &CollisionConfig::default(), &[])
//!         .unwrap();
//! ```

mod config;
mod error;
mod geometry;
mod mesh;
pub mod spheres;
mod world;

pub use config::{CollisionConfig, DistanceModel, ObstacleConfig, ObstacleShape};
pub use error::{CollisionError, MeshError};
pub use geometry::{Element, Geometry, LinkElements, Obstacle, robot_elements, to_parry};
pub use mesh::{Mesh, Piece, resolve as resolve_mesh_file};
pub use world::{Body, Clearance, CollisionModel, Contact, Placement};
