//! Robot models and kinematics: URDF → tree → flat chain → poses and Jacobians; ensembles of
//! several robots and objects (chapter 4, Fig 4.7/4.8/4.10).
//!
//! Entry points:
//! - [`RobotModel::from_urdf_file`] / [`RobotModel::from_urdf_str`]: read and validate a URDF.
//! - [`RobotModel::chain`]: pick a base and a tip frame → [`Chain`] (fast FK and Jacobians).
//! - [`Ensemble`]: robots mounted on the world or on each other, with tool/part attachments;
//!   the pose of one frame in another and its Jacobian over all joints.
//!
//! Loading allocates and may fail with a [`ModelError`]; the compute calls never allocate and
//! fail only with a [`KinError`] (wrong joint count, NaN).

mod chain;
mod ensemble;
mod error;
mod model;

pub use chain::{Chain, ChainJoint, ChainLink, LinkId};
pub use ensemble::{Ensemble, EnsembleBuilder, EnsembleScratch, FrameId, MemberId, Mount};
pub use error::{KinError, ModelError};

/// Checks a configuration's length and finiteness (the check every kinematics call makes).
pub fn check_q_pub(q: &[f64], expected: usize) -> Result<(), KinError> {
    error::check_q(q, expected)
}
pub use model::{Collision, Joint, JointKind, JointLimits, Link, RobotModel, Shape, Visual};
