//! The collision settings and obstacles as written in a scenario file (`[collision]`,
//! `[[obstacles]]`; schema in docs/SCENARIOS.md). Plain data: checked and loaded by
//! [`super::CollisionModel::build`] and [`super::Obstacle::from_configs`].

use serde::Deserialize;

/// An obstacle as written in a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Name (messages, allowed pairs).
    pub name: String,
    /// The frame it is fixed to: "world" or member/link.
    #[serde(default = "world")]
    pub frame: String,
    /// Position in that frame (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Orientation (rad).
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Its shape.
    pub shape: ObstacleShape,
}

fn world() -> String {
    "world".into()
}

/// An obstacle's geometry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ObstacleShape {
    /// A box with full side lengths (m).
    Box {
        /// Side lengths.
        size: [f64; 3],
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// A cylinder along the local z.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Full length (m).
        length_m: f64,
    },
    /// A mesh file (STL, OBJ or COLLADA), relative to the scenario file; its coordinates are
    /// metres after `scale`.
    Mesh {
        /// The file.
        file: String,
        /// Scale along the mesh's x, y, z (default 1; 0.001 for a mesh drawn in mm).
        #[serde(default = "ones")]
        scale: [f64; 3],
    },
}

fn ones() -> [f64; 3] {
    [1.0; 3]
}

/// How the optimiser measures distance (the final check is exact either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DistanceModel {
    /// Signed distances between the exact bodies (primitives and convex mesh pieces, parry3d).
    Exact,
    /// Signed distances between the sphere sets (eq 4.17, the dissertation's score).
    Spheres,
}

/// Collision settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionConfig {
    /// Check and avoid collisions at all.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Clearance the optimiser keeps between bodies (m); the final check demands > 0.
    #[serde(default = "margin")]
    pub margin_m: f64,
    /// Weight of the penetration rows against pose error (m per m).
    #[serde(default = "weight")]
    pub weight: f64,
    /// Pairs that may touch: members, obstacles or single bodies (`member/link`), e.g.
    /// `[["spindle", "part"], ["arm/iiwa_link_5", "arm/iiwa_link_7"]]`.
    #[serde(default)]
    pub allow: Vec<[String; 2]>,
    /// Let each path's moving frame and reference touch (default: yes; the tool works on the
    /// part). Say `false` for "move the ring through the other without touching".
    #[serde(default = "yes")]
    pub allow_path_contact: bool,
    /// Distances inside the optimiser: "exact" (default) or "spheres".
    #[serde(default = "exact")]
    pub model: DistanceModel,
}

fn exact() -> DistanceModel {
    DistanceModel::Exact
}

fn yes() -> bool {
    true
}
fn margin() -> f64 {
    0.005
}
fn weight() -> f64 {
    1.0
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            enabled: true,
            margin_m: margin(),
            weight: weight(),
            allow: Vec::new(),
            allow_path_contact: true,
            model: exact(),
        }
    }
}
