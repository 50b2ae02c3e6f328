//! Writing result files so that a crash never leaves half of one.

use std::path::Path;

/// Writes `text` to `path` through a temporary file in the same folder and a rename (atomic
/// on POSIX file systems), creating the folder if needed.
pub fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// [`write_atomic`] of `value` as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    write_atomic(path, &serde_json::to_string_pretty(value).map_err(std::io::Error::other)?)
}
