//! `planner send FILE`: one trajectory file to the executor through the move runner —
//! optionally after an approach from wherever the robot is — and whether it was accepted and
//! finished. The approach is a free move ([`crate::job::FreeMoves`]): collision-checked
//! against the cell's members (and a scenario's obstacles when one is named), planned around
//! them when the straight line is blocked, refused with the touching pair when no path is
//! found.

use std::sync::atomic::Ordering;

use shared::embedded::FileRef;
use shared::msg::{StartPolicy, TrajectoryFile};

use super::{CliError, LinkArgs, interrupt_flag};
use crate::job::FreeMoves;
use crate::link::{Approach, ExecOptions, Link, Step, Until, run_moves};
use crate::trajectory::JointTrajectory;

/// The start policy `--start` names (None: the file's own).
fn start_policy(start: Option<&str>, file_start: StartPolicy) -> Result<StartPolicy, CliError> {
    Ok(match start {
        None => file_start,
        Some("now") => StartPolicy::Now,
        Some("queued") => StartPolicy::Queued,
        Some(s) if s.starts_with("blend:") => StartPolicy::Blend {
            blend_s: s[6..].parse().map_err(|_| CliError::bad(format!("--start {s}: expected blend:SECONDS")))?,
        },
        Some(s) => return Err(CliError::bad(format!("--start {s}: expected now, queued or blend:SECONDS"))),
    })
}

/// Sends `file` (module docs).
pub fn send(
    file: &str,
    start: Option<&str>,
    no_wait: bool,
    approach: bool,
    scenario_file: Option<&str>,
    cell_file: Option<&str>,
    link_args: &LinkArgs,
) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let text = std::fs::read_to_string(file).map_err(|e| CliError::bad(format!("cannot read '{file}': {e}")))?;
    let parsed = TrajectoryFile::from_json(&text).map_err(|e| CliError::bad(format!("{file}: {e}")))?;
    let traj = JointTrajectory::from_file(&parsed).map_err(|e| CliError::bad(format!("{file}: {e}")))?;
    let policy = start_policy(start, traj.start)?;
    // The cell, and the approach's collision world: a scenario's (its cell, its obstacles)
    // or the cell's members alone.
    let (cell, world) = match scenario_file {
        Some(path) => {
            let sc = crate::pathcon::Scenario::load(FileRef::disk(path)).map_err(|e| CliError::bad(e.to_string()))?;
            (sc.cell, sc.collision)
        }
        None => {
            let cell_ref = cell_file.map_or_else(FileRef::default_cell, FileRef::disk);
            let cell = shared::config::Cell::load(&cell_ref).map_err(|e| CliError::bad(e.to_string()))?;
            let world = if approach {
                let m = crate::collision::CollisionModel::build(
                    &cell.ensemble,
                    &cell.config,
                    &cell_ref,
                    &[],
                    &crate::collision::CollisionConfig::default(),
                    &[],
                )
                .map_err(|e| CliError::bad(e.to_string()))?;
                (!m.pairs.is_empty()).then_some(m)
            } else {
                None
            };
            (cell, world)
        }
    };
    let approach = if approach {
        if cell.ensemble.joint_names() != traj.joints.as_slice() {
            return Err(CliError::bad(format!(
                "--approach: the trajectory's joints are not those of cell '{}' (pass the scenario's cell with --cell)",
                cell.config.name
            )));
        }
        let free = std::sync::Arc::new(FreeMoves::new(&cell.ensemble, world));
        // A quarter of the speed limits: long approaches (a base driving up to a door) are
        // where a drive lags most, and this move is not what the user planned.
        Approach::Checked(traj.start_q(), 0.25, free)
    } else {
        Approach::None
    };
    let names = traj.joints.clone();
    // The cell's limits time the approach (which needs the cell's joints, checked above).
    let limits = cell.ensemble.limits().to_vec();
    let namespace = link_args.namespace.clone().unwrap_or_else(|| cell.config.name.clone());
    let ipc = crate::link::ipc_settings(link_args.ipc_config.as_deref()).map_err(|e| CliError::bad(e.to_string()))?;
    let mut link = Link::connect(&ipc, &namespace, "planner-send").map_err(|e| CliError::bad(e.to_string()))?;
    let duration = traj.duration_s();
    let steps = [Step::new("trajectory", traj.with_start(policy))];
    let opts = ExecOptions {
        executor_timeout_s: link_args.executor_timeout,
        progress: true,
        await_measurement_s: 0.0,
        on_lost: crate::link::OnLost::WaitForAnother,
    };
    let until = if no_wait { Until::Accepted } else { Until::Finished };
    let flag = std::sync::Arc::clone(&interrupted);
    let is_interrupted = move || flag.load(Ordering::Relaxed);
    run_moves(&mut link, &names, &limits, &approach, &steps, until, opts, &is_interrupted, &mut |m| println!("{m}"))?;
    println!("trajectory {} ({} joints, {duration:.2} s)", if no_wait { "accepted" } else { "finished" }, names.len());
    Ok(())
}
