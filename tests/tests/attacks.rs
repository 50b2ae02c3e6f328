//! The fault-injection suite (issue 12), one test per attack: hostile clients (`lab::attacks`)
//! against a real executor process, each checked on the executor's own events and state as a
//! client sees them. Each was a way to move the robot with nobody in charge before leases and
//! the cell lock; `lab attacks --runs 10` measures the same attacks for BENCHMARKS.md.

use cell_tests::{bin, daemon_lock};
use lab::attacks::{Attack, ExecutorProgram, Outcome, run_once};

fn exe() -> ExecutorProgram {
    let logs = std::env::temp_dir().join(format!("cell-attacks-{}", std::process::id()));
    ExecutorProgram { program: bin("executor"), prefix: Vec::new(), logs }
}

fn attack(a: Attack, k: usize) -> Outcome {
    let _one_at_a_time = daemon_lock();
    let ns = format!("attacktest{}x{}x{k}", std::process::id(), a as u8);
    let o = run_once(a, &exe(), &ns).unwrap_or_else(|e| panic!("{}: {e}", a.name()));
    assert!(o.held, "{} broke through: {}", a.name(), o.executor_did);
    o
}

#[test]
fn a_timed_move_left_by_a_client_that_went_quiet_never_starts() {
    let o = attack(Attack::TimedStartThenSilence, 0);
    // Cancelled on the heartbeat timeout (1 s), well before its start time (2 s).
    let t = o.reaction_s.unwrap();
    assert!((0.9..1.8).contains(&t), "cancelled {t:.3} s after the last beat");
}

#[test]
fn a_client_that_never_beats_cannot_move_the_robot() {
    attack(Attack::NeverBeats, 0);
}

#[test]
fn a_second_client_cannot_keep_a_dead_holders_motion_alive() {
    let o = attack(Attack::SecondOwnerBeats, 0);
    let t = o.reaction_s.unwrap();
    assert!((0.9..1.8).contains(&t), "stopped {t:.3} s after the holder's last beat");
}

#[test]
fn a_released_lease_stops_the_motion_at_once() {
    let o = attack(Attack::ReleaseMidMove, 0);
    assert!(o.reaction_s.unwrap() < 0.3, "{o:?}");
}

#[test]
fn two_executors_started_together_twenty_times_exactly_one_serves_each_time() {
    for k in 0..20 {
        attack(Attack::TwoExecutors, k);
    }
}

#[test]
fn a_reversing_blend_is_refused_with_the_number_and_the_running_move_finishes() {
    let o = attack(Attack::ReversingBlend, 0);
    assert!(o.executor_did.contains("would reach") || o.executor_did.contains("accelerat"), "{}", o.executor_did);
}

#[test]
fn extreme_durations_are_refused_on_receipt() {
    let o = attack(Attack::ExtremeDurations, 0);
    assert!(o.reaction_s.unwrap() < 0.5, "{o:?}");
}

#[test]
fn a_foreign_layout_of_the_same_name_and_size_cannot_open_the_service() {
    let o = attack(Attack::ForeignLayout, 0);
    assert!(o.executor_did.contains("different message layout"), "{}", o.executor_did);
}

/// The socket inodes of process `pid` (its `/proc/<pid>/fd` links `socket:[N]`).
fn socket_inodes(pid: u32) -> Vec<String> {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/fd")) else { return Vec::new() };
    dir.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| l.to_str()?.strip_prefix("socket:[")?.strip_suffix(']').map(str::to_string))
        .collect()
}

/// Nothing listens on the network: a running executor, and a planner connected to it, own no
/// TCP or UDP socket (iceoryx2's wake-ups are Unix datagram sockets; `/proc/net/{tcp,udp}{,6}`
/// list every inet socket with its inode).
#[test]
fn neither_daemon_opens_a_network_socket() {
    let _one_at_a_time = daemon_lock();
    let ns = cell_tests::unique_namespace("nolisten");
    let exec = cell_tests::Daemon::executor(&ns, &[]);
    // A planner on the link: the closed loop waiting on this executor (it is not simulating a
    // process, so the planner keeps waiting for a measurement; it is killed below).
    let out = cell_tests::temp_dir("nolisten");
    let planner = cell_tests::Daemon::from_child(
        std::process::Command::new(bin("planner"))
            .args(["learn", "--closed-loop", "sanding", "--no-spawn", "--namespace", &ns, "--out"])
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let inet: String = ["tcp", "tcp6", "udp", "udp6"]
        .iter()
        .filter_map(|f| std::fs::read_to_string(format!("/proc/net/{f}")).ok())
        .collect::<Vec<_>>()
        .join("\n");
    let inet_inodes: std::collections::HashSet<&str> = inet.lines().skip(1).filter_map(|l| l.split_whitespace().nth(9)).collect();
    let (mine, theirs) = (socket_inodes(exec.pid()), socket_inodes(planner.pid()));
    assert!(!mine.is_empty() && !theirs.is_empty(), "both hold their iceoryx2 event sockets: {mine:?} {theirs:?}");
    for (who, socks) in [("executor", mine), ("planner", theirs)] {
        let net: Vec<&String> = socks.iter().filter(|s| inet_inodes.contains(s.as_str())).collect();
        assert!(net.is_empty(), "the {who} owns network sockets {net:?}");
    }
    planner.signal(15);
    let _ = planner.wait();
    exec.signal(15);
    let _ = exec.wait();
}

/// The cell's shared memory and lock files are owner-only (mode 0600 or stricter): another
/// user cannot read trajectories or write commands. iceoryx2's 16-byte global management
/// file (`*global_mgmt`, a counter shared by every iceoryx2 process of the prefix) is the one
/// exception it makes itself, and holds nothing of the cell.
#[test]
fn the_cells_shared_memory_and_lock_files_are_owner_only() {
    use std::os::unix::fs::PermissionsExt;
    let _one_at_a_time = daemon_lock();
    let ns = cell_tests::unique_namespace("owner-only");
    // Files of this run only: a machine may keep lock files of killed executors of older builds.
    let since = std::time::SystemTime::now() - std::time::Duration::from_secs(1);
    let exec = cell_tests::Daemon::executor(&ns, &[]);
    let prefix = "fcell_"; // configs/iceoryx2.toml
    let mut checked = 0;
    let mut open_to_others = Vec::new();
    let dirs = ["/dev/shm".to_string(), "/tmp/iceoryx2".to_string()];
    for dir in &dirs {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with(prefix) || name.ends_with("global_mgmt") {
                continue;
            }
            let Ok(meta) = e.metadata() else { continue };
            if meta.modified().is_ok_and(|m| m < since) {
                continue;
            }
            checked += 1;
            if meta.permissions().mode() & 0o077 != 0 {
                open_to_others.push(format!("{dir}/{name} {:o}", meta.permissions().mode() & 0o777));
            }
        }
    }
    exec.signal(15);
    let _ = exec.wait();
    assert!(checked >= 5, "only {checked} of the cell's files found");
    assert!(open_to_others.is_empty(), "readable or writable by others: {open_to_others:?}");
}

#[test]
fn fifty_four_moves_a_second_are_each_answered_once() {
    attack(Attack::Flood, 0);
}
