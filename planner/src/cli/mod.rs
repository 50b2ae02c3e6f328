//! The JSON debugging tools, `planner kin` and `planner ik` (as ROS's check_urdf / tf_echo).
//! Both read JSON on stdin and write JSON on stdout, so other tools can drive them; errors go
//! to stderr and name the request and field.

pub mod ik;
pub mod kin;
pub mod learn;
pub mod plan;

use shared::kinematics::{Chain, RobotModel};

/// A command-line tool failure: the message for stderr.
#[derive(Debug, Clone, PartialEq)]
pub struct CliError(pub String);

impl core::fmt::Display for CliError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}

impl core::error::Error for CliError {}

/// Writes `text` to `path` through a temporary file and a rename, so a crash never leaves a
/// half-written file; creates the folder if needed.
pub fn write_atomic(path: &std::path::Path, text: &str) -> Result<(), CliError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CliError(format!("{}: {e}", dir.display())))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, path)).map_err(|e| CliError(format!("{}: {e}", path.display())))
}

/// Loads a chain from a URDF file.
pub fn load_chain(urdf: &str, base: &str, tip: &str) -> Result<Chain, CliError> {
    let model = RobotModel::from_urdf_file(urdf).map_err(|e| CliError(format!("{urdf}: {e}")))?;
    model.chain(base, tip).map_err(|e| CliError(format!("{urdf}: {e}")))
}

/// Parses stdin as either a JSON array of values or a stream of values.
pub fn parse_requests(text: &str) -> Result<Vec<serde_json::Value>, CliError> {
    let mut out = Vec::new();
    let stream = serde_json::Deserializer::from_str(text).into_iter::<serde_json::Value>();
    for (i, v) in stream.enumerate() {
        let v = v.map_err(|e| CliError(format!("stdin: value {i} is not valid JSON: {e}")))?;
        out.push(v);
    }
    // One array of requests (or an empty one) is the list itself; a lone array of numbers
    // is a single configuration.
    if out.len() == 1
        && let serde_json::Value::Array(items) = &out[0]
        && items.iter().all(|x| x.is_object() || x.is_array())
    {
        return Ok(items.clone());
    }
    Ok(out)
}

/// Reads a JSON array of finite numbers.
pub fn numbers(v: &serde_json::Value, what: &str) -> Result<Vec<f64>, CliError> {
    let arr = v.as_array().ok_or_else(|| CliError(format!("{what}: expected an array of numbers")))?;
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| CliError(format!("{what}[{i}]: {x} is not a finite number")))
        })
        .collect()
}
