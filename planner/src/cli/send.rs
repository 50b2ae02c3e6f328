//! `planner send FILE`: one trajectory file to the executor, optionally after an approach
//! from wherever the robot is, and whether it was accepted and finished.

use std::sync::atomic::Ordering;

use super::{CliError, LinkArgs, interrupt_flag};
use crate::link::Link;
use shared::embedded::FileRef;

/// Sends `file` (module docs).
pub fn send(
    file: &str,
    start: Option<&str>,
    no_wait: bool,
    approach: bool,
    cell_file: Option<&str>,
    link_args: &LinkArgs,
) -> Result<(), CliError> {
    let interrupted = interrupt_flag()?;
    let text = std::fs::read_to_string(file).map_err(|e| CliError::bad(format!("cannot read '{file}': {e}")))?;
    let traj = shared::msg::TrajectoryFile::from_json(&text).map_err(|e| CliError::bad(format!("{file}: {e}")))?;
    // The file's own start policy unless the command line says otherwise.
    let mut policy = match start {
        None => traj.to_parts().map_err(|e| CliError::bad(format!("{file}: {e}")))?.3,
        Some("now") => shared::msg::StartPolicy::Now,
        Some("queued") => shared::msg::StartPolicy::Queued,
        Some(s) if s.starts_with("blend:") => shared::msg::StartPolicy::Blend {
            blend_s: s[6..].parse().map_err(|_| CliError::bad(format!("--start {s}: expected blend:SECONDS")))?,
        },
        Some(s) => return Err(CliError::bad(format!("--start {s}: expected now, queued or blend:SECONDS"))),
    };
    let cell_ref = cell_file.map_or_else(FileRef::default_cell, FileRef::disk);
    let cell = shared::config::Cell::load(&cell_ref).map_err(|e| CliError::bad(e.to_string()))?;
    let namespace = link_args.namespace.clone().unwrap_or_else(|| cell.config.name.clone());
    let ipc = crate::link::ipc_settings(link_args.ipc_config.as_deref()).map_err(|e| CliError::bad(e.to_string()))?;
    let mut link = Link::connect(&ipc, &namespace, "planner-send").map_err(|e| CliError::bad(e.to_string()))?;
    let t0 = std::time::Instant::now();
    let names: Vec<String> = traj.joints.iter().map(|j| j.name.clone()).collect();
    let mut q_now: Option<Vec<f64>> = None;
    let mut last_beat = std::time::Instant::now();
    // Wait for an executor (and, to approach, for its state).
    while link.executors() == 0 || (approach && q_now.is_none()) {
        if t0.elapsed().as_secs_f64() > link_args.executor_timeout || interrupted.load(Ordering::Relaxed) {
            if interrupted.load(Ordering::Relaxed) {
                return Err(CliError::interrupted("interrupted"));
            }
            return Err(CliError::failed(format!(
                "no executor on cell/{namespace}/* within {:.0} s",
                link_args.executor_timeout
            )));
        }
        if let Some(st) = link.poll().state
            && st.n_joints as usize == names.len()
        {
            q_now = Some(st.q[..names.len()].to_vec());
        }
        if last_beat.elapsed().as_millis() >= 100 {
            link.beat();
            last_beat = std::time::Instant::now();
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let mut approach_id = None;
    if let Some(q) = q_now.filter(|_| approach) {
        if cell.ensemble.joint_names() != names.as_slice() {
            return Err(CliError::bad(format!(
                "--approach: the trajectory's joints are not those of cell '{}' (pass the scenario's cell with --cell)",
                cell.config.name
            )));
        }
        let (sp, _, _, _) = traj.to_parts().map_err(|e| CliError::bad(format!("{file}: {e}")))?;
        let mut q0 = vec![0.0; names.len()];
        sp.position(0.0, &mut q0);
        let vmax: Vec<f64> = cell.ensemble.limits().iter().map(|l| l.velocity).collect();
        // A quarter of the speed limits: long approaches (a base driving up to a door) are
        // where a drive lags most, and this move is not what the user planned.
        let mv = crate::job::joint_move_at(&q, &q0, &vmax, 0.25, &names).map_err(|e| CliError::failed(e.to_string()))?;
        let id = link.send_trajectory(&mv, shared::msg::StartPolicy::Now).map_err(CliError::failed)?;
        println!("approach {id:#x}: {:.2} s to the start", mv.duration_s);
        approach_id = Some(id);
        policy = shared::msg::StartPolicy::Queued;
    }
    let id = link.send_trajectory(&traj, policy).map_err(CliError::failed)?;
    let budget = link_args.executor_timeout + traj.duration_s + 5.0 + if approach_id.is_some() { 60.0 } else { 0.0 };
    loop {
        if interrupted.load(Ordering::Relaxed) {
            return Err(CliError::interrupted("interrupted"));
        }
        if t0.elapsed().as_secs_f64() > budget {
            return Err(CliError::failed(format!("no answer about trajectory {id:#x}")));
        }
        if last_beat.elapsed().as_millis() >= 100 {
            link.beat();
            last_beat = std::time::Instant::now();
        }
        for ev in link.poll().events {
            let ours = ev.header.trajectory_id == id;
            let approach_ev = approach_id == Some(ev.header.trajectory_id);
            if !ours && !approach_ev && ev.kind != shared::msg::event_kind::FAULT {
                continue;
            }
            match ev.kind {
                shared::msg::event_kind::ACCEPTED if ours => {
                    println!("trajectory {id:#x} accepted ({} joints, {:.2} s)", names.len(), traj.duration_s);
                    if no_wait {
                        return Ok(());
                    }
                }
                shared::msg::event_kind::FINISHED if ours => {
                    println!("trajectory {id:#x} finished");
                    return Ok(());
                }
                shared::msg::event_kind::REJECTED => {
                    return Err(CliError::failed(format!(
                        "{} {:#x} rejected: {}",
                        if ours { "trajectory" } else { "approach" },
                        ev.header.trajectory_id,
                        crate::link::describe(&ev, &names)
                    )));
                }
                shared::msg::event_kind::FAULT => {
                    return Err(CliError::failed(format!("executor fault: {}", crate::link::describe(&ev, &names))));
                }
                _ => {}
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}
