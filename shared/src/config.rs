//! Cell configuration: which robots and objects make up the cell, how they are mounted, and
//! their home configurations. Read once at start-up from TOML; every error names the field.
//!
//! ```toml
//! name = "bimanual-sanding"
//! tool = "spindle/tcp"          # the frame that does the work
//! part = "part/surface"         # the frame paths are given in
//!
//! [[members]]
//! name = "iiwa"
//! urdf = "robots/iiwa7.urdf"    # relative to the repository root (or the config's folder)
//! base = "iiwa_link_0"
//! tip = "iiwa_link_ee"
//! home = [0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0]
//! max_joint_acceleration = 5.0  # optional: rad/s² (m/s²) for every joint, or one per joint
//!
//! [[members]]
//! name = "spindle"
//! urdf = "robots/spindle.urdf"
//! base = "spindle_mount"
//! tip = "tcp"
//! mount = { frame = "iiwa/iiwa_link_ee" }
//! ```
//!
//! Members are mounted in the order listed; a mount frame must belong to an earlier member
//! (or be `world`). `mount.xyz` (m) and `mount.rpy` (rad) place the member's base in it.
//!
//! `max_joint_acceleration` bounds the member's joint accelerations: one number for all its
//! chain's joints, or a list base to tip; it tightens a URDF 1.2 `<limit acceleration>` where
//! both exist. Without either a joint's acceleration is unbounded (∞). The planner times
//! trajectories under these bounds and the executor refuses a trajectory that breaks them.

use serde::Deserialize;

use crate::kinematics::{Ensemble, EnsembleBuilder, ModelError, Mount, RobotModel};
use crate::math::pose_from_xyz_rpy;

/// Where a member is mounted.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountConfig {
    /// Carrying frame: `world` or `member/link` of an earlier member.
    #[serde(default = "world")]
    pub frame: String,
    /// Offset translation (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Offset rotation, roll-pitch-yaw (rad).
    #[serde(default)]
    pub rpy: [f64; 3],
}

fn world() -> String {
    "world".into()
}

impl Default for MountConfig {
    fn default() -> Self {
        MountConfig { frame: world(), xyz: [0.0; 3], rpy: [0.0; 3] }
    }
}

/// One robot or object of the cell.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemberConfig {
    /// Unique name; frames become `name/link`.
    pub name: String,
    /// URDF file.
    pub urdf: String,
    /// Base frame of the chain.
    pub base: String,
    /// Tip frame of the chain.
    pub tip: String,
    /// Mount (default: the world origin).
    #[serde(default)]
    pub mount: MountConfig,
    /// Home configuration (default: zeros clamped into the limits).
    #[serde(default)]
    pub home: Option<Vec<f64>>,
    /// Joint acceleration bounds (rad/s² or m/s²): one for every joint, or one per joint base
    /// to tip (default: the URDF's, usually none).
    #[serde(default)]
    pub max_joint_acceleration: Option<AccelerationLimits>,
}

/// A member's `max_joint_acceleration`: one bound for all joints, or one per joint.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum AccelerationLimits {
    /// The same bound for every joint of the chain.
    All(f64),
    /// One bound per joint, base to tip.
    PerJoint(Vec<f64>),
}

/// A whole cell.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// Cell name (also namespaces IPC services).
    pub name: String,
    /// The tool frame (`member/link`).
    pub tool: String,
    /// The part frame (`member/link`) that paths are given in.
    pub part: String,
    /// Robots and objects, in mount order.
    pub members: Vec<MemberConfig>,
}

/// A configuration problem, naming the field.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The field (`members[2].mount.frame`), or the file for parse errors.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl core::error::Error for ConfigError {}

fn err(field: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError { field: field.into(), reason: reason.into() }
}

/// A built cell: the ensemble, its frames of interest and home configuration.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The configuration it came from.
    pub config: CellConfig,
    /// All members in one tree.
    pub ensemble: Ensemble,
    /// Home configuration of the whole ensemble.
    pub home: Vec<f64>,
    /// The tool frame.
    pub tool: crate::kinematics::FrameId,
    /// The part frame.
    pub part: crate::kinematics::FrameId,
}

impl Cell {
    /// Reads a cell file and builds it; member URDFs resolve relative to the file (embedded
    /// files stay embedded).
    pub fn load(file: &crate::embedded::FileRef) -> Result<Cell, ConfigError> {
        let text = file.read().map_err(|e| err(file.display(), e))?;
        let cfg = CellConfig::from_toml(&text, &file.display())?;
        cfg.build(|p| file.relative(p).read()).map_err(|e| err(format!("{}: {}", file.display(), e.field), e.reason))
    }
}

impl CellConfig {
    /// Parses TOML text (`source` names the file in errors).
    pub fn from_toml(text: &str, source: &str) -> Result<CellConfig, ConfigError> {
        toml::from_str(text).map_err(|e| err(source, e.to_string().trim_end().to_string()))
    }

    /// Builds the cell. `read_urdf(path)` returns a member's URDF text (from disk or from
    /// files embedded in the binary).
    pub fn build(&self, mut read_urdf: impl FnMut(&str) -> Result<String, String>) -> Result<Cell, ConfigError> {
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(err("name", format!("'{}' must be non-empty ASCII letters, digits, '-' or '_'", self.name)));
        }
        if self.members.is_empty() {
            return Err(err("members", "at least one member is needed"));
        }
        let mut b = EnsembleBuilder::new();
        let mut home = Vec::new();
        for (i, m) in self.members.iter().enumerate() {
            let f = |name: &str| format!("members[{i}].{name}");
            let text = read_urdf(&m.urdf).map_err(|e| err(f("urdf"), format!("'{}': {e}", m.urdf)))?;
            let mut model = RobotModel::from_urdf_str(&text).map_err(|e| err(f("urdf"), format!("'{}': {e}", m.urdf)))?;
            let mut chain = model.chain(&m.base, &m.tip).map_err(|e| err(f("base/tip"), e.to_string()))?;
            if let Some(acc) = &m.max_joint_acceleration {
                let values = match acc {
                    AccelerationLimits::All(a) => vec![*a; chain.dof()],
                    AccelerationLimits::PerJoint(v) if v.len() == chain.dof() => v.clone(),
                    AccelerationLimits::PerJoint(v) => {
                        return Err(err(f("max_joint_acceleration"), format!("{} values for {} joints", v.len(), chain.dof())));
                    }
                };
                let names: Vec<String> = chain.joints().iter().map(|j| j.name.clone()).collect();
                for (k, (a, name)) in values.iter().zip(&names).enumerate() {
                    if !(a.is_finite() && *a > 0.0) {
                        let field = match acc {
                            AccelerationLimits::All(_) => f("max_joint_acceleration"),
                            AccelerationLimits::PerJoint(_) => format!("members[{i}].max_joint_acceleration[{k}]"),
                        };
                        return Err(err(field, format!("{a} (joint '{name}') must be a positive number of rad/s² or m/s²")));
                    }
                    model.tighten_acceleration(name, *a);
                }
                chain = model.chain(&m.base, &m.tip).map_err(|e| err(f("base/tip"), e.to_string()))?;
            }
            for (k, v) in m.mount.xyz.iter().chain(&m.mount.rpy).enumerate() {
                if !v.is_finite() {
                    return Err(err(f(if k < 3 { "mount.xyz" } else { "mount.rpy" }), format!("{v} is not finite")));
                }
            }
            let offset = pose_from_xyz_rpy(m.mount.xyz, m.mount.rpy);
            let mount = if m.mount.frame == "world" {
                Mount::World(offset)
            } else {
                let frame = b.frame(&m.mount.frame).map_err(|e| err(f("mount.frame"), mount_hint(e)))?;
                Mount::On { frame, offset }
            };
            let q_home = match &m.home {
                Some(h) => {
                    if h.len() != chain.dof() {
                        return Err(err(f("home"), format!("{} values for {} joints", h.len(), chain.dof())));
                    }
                    for (k, (v, j)) in h.iter().zip(chain.joints()).enumerate() {
                        if !j.limits.contains(*v, 0.0) {
                            return Err(err(
                                format!("members[{i}].home[{k}]"),
                                format!(
                                    "{v} is outside the limits [{}, {}] of joint '{}'",
                                    j.limits.lower, j.limits.upper, j.name
                                ),
                            ));
                        }
                    }
                    h.clone()
                }
                None => chain.limits().map(|l| l.clamp(0.0)).collect(),
            };
            home.extend(q_home);
            b.add(&m.name, chain, mount).map_err(|e| err(format!("members[{i}]"), e.to_string()))?;
        }
        let ensemble = b.build();
        let tool = ensemble.frame(&self.tool).map_err(|e| err("tool", e.to_string()))?;
        let part = ensemble.frame(&self.part).map_err(|e| err("part", e.to_string()))?;
        Ok(Cell { config: self.clone(), ensemble, home, tool, part })
    }
}

fn mount_hint(e: ModelError) -> String {
    format!("{e}; a member can only be mounted on a frame of a member listed before it")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ur5_cell(extra: &str) -> Result<Cell, ConfigError> {
        let text = format!(
            "name = \"c\"\ntool = \"ur5/tool0\"\npart = \"ur5/base_link\"\n[[members]]\nname = \"ur5\"\nurdf = \"ur5.urdf\"\nbase = \"base_link\"\ntip = \"tool0\"\n{extra}\n"
        );
        let cfg = CellConfig::from_toml(&text, "test.toml")?;
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/");
        cfg.build(|p| std::fs::read_to_string(format!("{dir}{p}")).map_err(|e| e.to_string()))
    }

    #[test]
    fn acceleration_limits_come_from_the_cell_file() {
        // None by default: the URDF has none.
        assert!(ur5_cell("").unwrap().ensemble.limits().iter().all(|l| l.acceleration == f64::INFINITY));
        let all = ur5_cell("max_joint_acceleration = 4.5").unwrap();
        assert!(all.ensemble.limits().iter().all(|l| l.acceleration == 4.5));
        let each = ur5_cell("max_joint_acceleration = [1, 2, 3, 4, 5, 6]").unwrap();
        let got: Vec<f64> = each.ensemble.limits().iter().map(|l| l.acceleration).collect();
        assert_eq!(got, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // Speeds and positions are the URDF's, untouched.
        assert_eq!(each.ensemble.limits()[0].velocity, ur5_cell("").unwrap().ensemble.limits()[0].velocity);
    }

    #[test]
    fn bad_acceleration_limits_name_the_field_and_value() {
        let e = ur5_cell("max_joint_acceleration = [1, 2, 3]").unwrap_err();
        assert_eq!(e.field, "members[0].max_joint_acceleration");
        assert!(e.reason.contains("3 values for 6 joints"), "{e}");
        let e = ur5_cell("max_joint_acceleration = [1, 2, -3, 4, 5, 6]").unwrap_err();
        assert_eq!(e.field, "members[0].max_joint_acceleration[2]");
        assert!(e.reason.contains("-3") && e.reason.contains("must be a positive"), "{e}");
        let e = ur5_cell("max_joint_acceleration = 0.0").unwrap_err();
        assert_eq!(e.field, "members[0].max_joint_acceleration");
        let e = ur5_cell("max_joint_acceleration = \"fast\"").unwrap_err();
        assert!(e.reason.contains("max_joint_acceleration"), "{e}");
    }
}
