//! `planner kin`: forward kinematics and Jacobians of a chain for configurations on stdin.
//!
//! ```text
//! $ echo '[[0,0,0,0,0,0]]' | planner kin --urdf robots/ur5.urdf --base base_link --tip tool0
//! [{"T":[[1,0,0,-0.81725],...],"J":[[...],...]}]
//! ```
//! `T` is the tip pose in the base frame (4×4, row-major); `J` the 6×N Jacobian, linear rows
//! first, in the base frame's axes.

use serde::Serialize;
use shared::kinematics::{Chain, JointKind};
use shared::math::pose_to_rows;

use super::{CliError, numbers, parse_requests};

#[derive(Serialize)]
struct KinOut {
    #[serde(rename = "T")]
    t: [[f64; 4]; 4],
    #[serde(rename = "J")]
    j: Vec<Vec<f64>>,
}

/// FK and Jacobian for each configuration in `input` (a JSON array of arrays).
pub fn run(chain: &Chain, input: &str) -> Result<String, CliError> {
    let reqs = parse_requests(input)?;
    let n = chain.dof();
    let mut jac = vec![[0.0; 6]; n];
    let mut out = Vec::with_capacity(reqs.len());
    for (i, r) in reqs.iter().enumerate() {
        let q = numbers(r, &format!("configuration {i}"))?;
        let pose = chain.tip_pose_and_jacobian(&q, &mut jac).map_err(|e| CliError::bad(format!("configuration {i}: {e}")))?;
        let j = (0..6).map(|row| (0..n).map(|c| jac[c][row]).collect()).collect();
        out.push(KinOut { t: pose_to_rows(&pose), j });
    }
    serde_json::to_string(&out).map_err(|e| CliError::bad(e.to_string()))
}

#[derive(Serialize)]
struct JointOut<'a> {
    name: &'a str,
    #[serde(rename = "type")]
    kind: &'static str,
    /// null when unbounded (continuous joints).
    lower: Option<f64>,
    upper: Option<f64>,
    velocity: Option<f64>,
    effort: Option<f64>,
}

/// The chain's joints, in order, as JSON.
pub fn joints(chain: &Chain) -> String {
    let fin = |v: f64| v.is_finite().then_some(v);
    let out: Vec<JointOut<'_>> = chain
        .joints()
        .iter()
        .map(|j| JointOut {
            name: &j.name,
            kind: match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Continuous => "continuous",
                JointKind::Prismatic => "prismatic",
                _ => "fixed",
            },
            lower: fin(j.limits.lower),
            upper: fin(j.limits.upper),
            velocity: fin(j.limits.velocity),
            effort: fin(j.limits.effort),
        })
        .collect();
    serde_json::to_string(&out).expect("joint list serialises")
}
