//! `planner ik`: inverse kinematics for target poses on stdin.
//!
//! Each request is `{"target": 4x4, "seed": [..]}` with optional `"position"` (`"exact"`,
//! `{"ball_m": r}`, `"free"`) and `"orientation"` (`"full"`, `{"axis": [x,y,z]}`,
//! `{"cone": {"axis": [x,y,z], "half_angle_rad": a}}`, `"free"`) — the pose-match variants of
//! eq 4.12–4.16. Requests come as a JSON array or one object after another. Each answer is
//! `{"q": [..], "converged": bool, "position_error_m": e, "orientation_error_rad": e,
//! "iterations": n, "restarts": n}`; an unconverged answer carries the best configuration
//! found and its residuals, never a silent bad answer.

use serde::Serialize;
use serde_json::Value;
use shared::ik::{ChainIk, IkError, IkSettings, OrientationMatch, PoseTarget, PositionMatch};
use shared::kinematics::Chain;
use shared::math::pose_from_rows;

use super::{CliError, numbers, parse_requests};

#[derive(Serialize)]
struct IkOut {
    q: Vec<f64>,
    converged: bool,
    position_error_m: f64,
    orientation_error_rad: f64,
    iterations: usize,
    restarts: usize,
}

fn matrix(v: &Value, what: &str) -> Result<[[f64; 4]; 4], CliError> {
    let rows = v.as_array().filter(|r| r.len() == 4).ok_or_else(|| CliError::bad(format!("{what}: expected 4 rows")))?;
    let mut m = [[0.0; 4]; 4];
    for (r, row) in rows.iter().enumerate() {
        let vals = numbers(row, &format!("{what}[{r}]"))?;
        if vals.len() != 4 {
            return Err(CliError::bad(format!("{what}[{r}]: expected 4 numbers, got {}", vals.len())));
        }
        m[r].copy_from_slice(&vals);
    }
    Ok(m)
}

fn axis3(v: &Value, what: &str) -> Result<[f64; 3], CliError> {
    let a = numbers(v, what)?;
    a.try_into().map_err(|a: Vec<f64>| CliError::bad(format!("{what}: expected 3 numbers, got {}", a.len())))
}

fn position(v: Option<&Value>, what: &str) -> Result<PositionMatch, CliError> {
    match v {
        None => Ok(PositionMatch::Exact),
        Some(Value::String(s)) if s == "exact" => Ok(PositionMatch::Exact),
        Some(Value::String(s)) if s == "free" => Ok(PositionMatch::Free),
        Some(Value::Object(o)) if o.contains_key("ball_m") => {
            let r = o["ball_m"].as_f64().ok_or_else(|| CliError::bad(format!("{what}.ball_m: expected a number")))?;
            Ok(PositionMatch::Ball { radius_m: r })
        }
        Some(other) => Err(CliError::bad(format!("{what}: {other} is not \"exact\", \"free\" or {{\"ball_m\": r}}"))),
    }
}

fn orientation(v: Option<&Value>, what: &str) -> Result<OrientationMatch, CliError> {
    match v {
        None => Ok(OrientationMatch::Full),
        Some(Value::String(s)) if s == "full" => Ok(OrientationMatch::Full),
        Some(Value::String(s)) if s == "free" => Ok(OrientationMatch::Free),
        Some(Value::Object(o)) if o.contains_key("axis") => {
            Ok(OrientationMatch::Axis { axis: axis3(&o["axis"], &format!("{what}.axis"))? })
        }
        Some(Value::Object(o)) if o.contains_key("cone") => {
            let c = &o["cone"];
            let axis = axis3(&c["axis"], &format!("{what}.cone.axis"))?;
            let half_angle_rad = c["half_angle_rad"]
                .as_f64()
                .ok_or_else(|| CliError::bad(format!("{what}.cone.half_angle_rad: expected a number")))?;
            Ok(OrientationMatch::Cone { axis, half_angle_rad })
        }
        Some(other) => Err(CliError::bad(format!(
            "{what}: {other} is not \"full\", \"free\", {{\"axis\": [x,y,z]}} or {{\"cone\": {{\"axis\": [x,y,z], \"half_angle_rad\": a}}}}"
        ))),
    }
}

/// Solves each request in `input`.
pub fn run(chain: &Chain, settings: IkSettings, input: &str) -> Result<String, CliError> {
    let reqs = parse_requests(input)?;
    let n = chain.dof();
    let mut solver = ChainIk::new(chain, settings).map_err(|e| CliError::bad(e.to_string()))?;
    let mut out = Vec::with_capacity(reqs.len());
    for (i, r) in reqs.iter().enumerate() {
        let what = format!("request {i}");
        let obj =
            r.as_object().ok_or_else(|| CliError::bad(format!("{what}: expected an object with \"target\" and \"seed\"")))?;
        for key in obj.keys() {
            if !["target", "seed", "position", "orientation"].contains(&key.as_str()) {
                return Err(CliError::bad(format!(
                    "{what}: unknown field \"{key}\" (expected target, seed, position, orientation)"
                )));
            }
        }
        let rows = matrix(
            obj.get("target").ok_or_else(|| CliError::bad(format!("{what}: missing \"target\"")))?,
            &format!("{what}.target"),
        )?;
        let pose = pose_from_rows(&rows).map_err(|e| CliError::bad(format!("{what}.target: {e}")))?;
        let seed = match obj.get("seed") {
            Some(s) => numbers(s, &format!("{what}.seed"))?,
            None => chain.limits().map(|l| l.clamp(0.0)).collect(),
        };
        if seed.len() != n {
            return Err(CliError::bad(format!("{what}.seed: expected {n} joint values, got {}", seed.len())));
        }
        let target = PoseTarget {
            pose,
            position: position(obj.get("position"), &format!("{what}.position"))?,
            orientation: orientation(obj.get("orientation"), &format!("{what}.orientation"))?,
        };
        let mut q = vec![0.0; n];
        let answer = match solver.solve(&target, &seed, &mut q) {
            Ok(rep) => IkOut {
                q,
                converged: true,
                position_error_m: rep.position_error_m,
                orientation_error_rad: rep.orientation_error_rad,
                iterations: rep.iterations,
                restarts: rep.restarts,
            },
            Err(IkError::NotConverged(rep)) => IkOut {
                q,
                converged: false,
                position_error_m: rep.position_error_m,
                orientation_error_rad: rep.orientation_error_rad,
                iterations: rep.iterations,
                restarts: rep.restarts,
            },
            Err(e) => return Err(CliError::bad(format!("{what}: {e}"))),
        };
        out.push(answer);
    }
    serde_json::to_string(&out).map_err(|e| CliError::bad(e.to_string()))
}
