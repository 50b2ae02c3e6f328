//! Files compiled into the binary, so the default job runs from any directory with no
//! arguments, and the resolution of relative paths (embedded or on disk).

use std::path::{Path, PathBuf};

/// Repository-relative path and content of every embedded file.
pub const FILES: &[(&str, &str)] = &[
    ("configs/default_job.toml", include_str!("../../configs/default_job.toml")),
    ("configs/cell.toml", include_str!("../../configs/cell.toml")),
    ("configs/iceoryx2.toml", include_str!("../../configs/iceoryx2.toml")),
    ("configs/executor.toml", include_str!("../../configs/executor.toml")),
    ("configs/cells/iiwa_single.toml", include_str!("../../configs/cells/iiwa_single.toml")),
    ("configs/cells/iiwa_pair.toml", include_str!("../../configs/cells/iiwa_pair.toml")),
    ("configs/scenarios/bimanual_raster.toml", include_str!("../../configs/scenarios/bimanual_raster.toml")),
    ("configs/cells/planar_mobile_arm.toml", include_str!("../../configs/cells/planar_mobile_arm.toml")),
    ("configs/cells/mobile_iiwa.toml", include_str!("../../configs/cells/mobile_iiwa.toml")),
    ("configs/cells/mobile_iiwa_gripper.toml", include_str!("../../configs/cells/mobile_iiwa_gripper.toml")),
    ("configs/cells/three_iiwa.toml", include_str!("../../configs/cells/three_iiwa.toml")),
    ("configs/scenarios/door_opening.toml", include_str!("../../configs/scenarios/door_opening.toml")),
    ("configs/scenarios/mobile_sanding.toml", include_str!("../../configs/scenarios/mobile_sanding.toml")),
    ("configs/scenarios/planar_mobile_arm.toml", include_str!("../../configs/scenarios/planar_mobile_arm.toml")),
    ("configs/scenarios/planar_mobile_arm_mesh.toml", include_str!("../../configs/scenarios/planar_mobile_arm_mesh.toml")),
    // Meshes are embedded as text (OBJ, ASCII STL, COLLADA): FILES holds text only.
    ("configs/meshes/pillar.obj", include_str!("../../configs/meshes/pillar.obj")),
    ("configs/meshes/crate.stl", include_str!("../../configs/meshes/crate.stl")),
    ("configs/scenarios/three_arm_cyclic.toml", include_str!("../../configs/scenarios/three_arm_cyclic.toml")),
    ("robots/iiwa7.urdf", include_str!("../../robots/iiwa7.urdf")),
    ("robots/ur5.urdf", include_str!("../../robots/ur5.urdf")),
    ("robots/epson_c3.urdf", include_str!("../../robots/epson_c3.urdf")),
    ("robots/planar_mobile_arm.urdf", include_str!("../../robots/planar_mobile_arm.urdf")),
    ("robots/mobile_base.urdf", include_str!("../../robots/mobile_base.urdf")),
    ("robots/spindle.urdf", include_str!("../../robots/spindle.urdf")),
    ("robots/part_holder.urdf", include_str!("../../robots/part_holder.urdf")),
    ("robots/panel.urdf", include_str!("../../robots/panel.urdf")),
    ("robots/table.urdf", include_str!("../../robots/table.urdf")),
];

/// The embedded default job.
pub const DEFAULT_JOB: &str = "configs/default_job.toml";
/// The embedded default cell.
pub const DEFAULT_CELL: &str = "configs/cell.toml";
/// The embedded iceoryx2 settings.
pub const DEFAULT_IPC: &str = "configs/iceoryx2.toml";
/// The embedded executor settings.
pub const DEFAULT_EXECUTOR: &str = "configs/executor.toml";

/// Where files come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// From the table above (paths are repository-relative).
    Embedded,
    /// From the file system.
    Disk,
}

/// A file reference: its source and its path (for relative lookups and messages).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileRef {
    /// Where it is read from.
    pub source: Source,
    /// Its path.
    pub path: PathBuf,
}

impl FileRef {
    /// The embedded default job.
    pub fn default_job() -> FileRef {
        FileRef { source: Source::Embedded, path: PathBuf::from(DEFAULT_JOB) }
    }

    /// The embedded default cell.
    pub fn default_cell() -> FileRef {
        FileRef { source: Source::Embedded, path: PathBuf::from(DEFAULT_CELL) }
    }

    /// The embedded iceoryx2 settings.
    pub fn default_ipc() -> FileRef {
        FileRef { source: Source::Embedded, path: PathBuf::from(DEFAULT_IPC) }
    }

    /// The embedded executor settings.
    pub fn default_executor() -> FileRef {
        FileRef { source: Source::Embedded, path: PathBuf::from(DEFAULT_EXECUTOR) }
    }

    /// A file on disk.
    pub fn disk(path: impl Into<PathBuf>) -> FileRef {
        FileRef { source: Source::Disk, path: path.into() }
    }

    /// Reads the file.
    pub fn read(&self) -> Result<String, String> {
        match self.source {
            Source::Disk => {
                std::fs::read_to_string(&self.path).map_err(|e| format!("cannot read '{}': {e}", self.path.display()))
            }
            Source::Embedded => {
                let key = normalize(&self.path);
                FILES
                    .iter()
                    .find(|(p, _)| *p == key)
                    .map(|(_, text)| text.to_string())
                    .ok_or_else(|| format!("'{key}' is not among the embedded files (pass a path on disk instead)"))
            }
        }
    }

    /// Reads the file as bytes (meshes). Embedded files are text, so an embedded mesh is an
    /// ASCII STL, an OBJ or a COLLADA file.
    pub fn read_bytes(&self) -> Result<Vec<u8>, String> {
        match self.source {
            Source::Disk => std::fs::read(&self.path).map_err(|e| format!("cannot read '{}': {e}", self.path.display())),
            Source::Embedded => self.read().map(String::into_bytes),
        }
    }

    /// Whether this names a folder (on disk; embedded: a prefix of some embedded file).
    pub fn is_dir(&self) -> bool {
        match self.source {
            Source::Disk => self.path.is_dir(),
            Source::Embedded => {
                let key = normalize(&self.path);
                !key.is_empty() && FILES.iter().any(|(p, _)| p.strip_prefix(key.as_str()).is_some_and(|r| r.starts_with('/')))
            }
        }
    }

    /// A file named relative to this one's folder (absolute paths stay absolute).
    pub fn relative(&self, rel: &str) -> FileRef {
        let p = Path::new(rel);
        let path = if p.is_absolute() { p.to_path_buf() } else { self.path.parent().unwrap_or(Path::new("")).join(p) };
        FileRef { source: self.source.clone(), path }
    }

    /// How to show it to a user.
    pub fn display(&self) -> String {
        match self.source {
            Source::Disk => self.path.display().to_string(),
            Source::Embedded => format!("{} (embedded)", normalize(&self.path)),
        }
    }
}

/// Writes every embedded file under `dir` (keeping the repository layout), so tools can hand
/// real files to other processes. Returns `dir`.
pub fn materialize(dir: &Path) -> std::io::Result<PathBuf> {
    for (rel, text) in FILES {
        let p = dir.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(&p, text)?;
    }
    Ok(dir.to_path_buf())
}

/// Folds `.` and `..` out of a relative path, with `/` separators.
fn normalize(p: &Path) -> String {
    let mut parts: Vec<String> = Vec::new();
    for c in p.components() {
        match c {
            std::path::Component::ParentDir => {
                parts.pop();
            }
            std::path::Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            _ => {}
        }
    }
    parts.join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_lookups_resolve_inside_the_embedded_tree() {
        let job = FileRef::default_job();
        let cell = job.relative("cell.toml");
        assert!(cell.read().unwrap().contains("bimanual-sanding"));
        let urdf = cell.relative("../robots/iiwa7.urdf");
        assert!(urdf.read().unwrap().contains("<robot name=\"iiwa7\">"));
        assert!(cell.relative("../robots/nope.urdf").read().unwrap_err().contains("robots/nope.urdf"));
        assert_eq!(urdf.read_bytes().unwrap(), urdf.read().unwrap().into_bytes());
        assert!(cell.relative("../robots").is_dir() && cell.relative("../configs").is_dir());
        assert!(!cell.relative("../robot").is_dir() && !cell.relative("../robots/iiwa7.urdf").is_dir());
        let disk = FileRef::disk(concat!(env!("CARGO_MANIFEST_DIR"), "/src/lib.rs"));
        assert!(disk.relative("kinematics").is_dir() && !disk.is_dir());
        assert_eq!(disk.read_bytes().unwrap(), std::fs::read(&disk.path).unwrap());
    }

    #[test]
    fn embedded_files_equal_the_repository_files() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        for (path, text) in FILES {
            let disk = std::fs::read_to_string(format!("{root}/{path}")).unwrap();
            assert_eq!(&disk, text, "{path}");
        }
    }
}
