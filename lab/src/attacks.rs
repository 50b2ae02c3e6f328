//! The fault-injection suite (issue 12): hostile clients against a real executor daemon, each
//! one a way a robot was moved with nobody in charge, or a way to break the cell's integrity,
//! and what the executor does about it, timed.
//!
//! The executor runs as a separate process (`executor`, or `lab __executor`) on a namespace
//! of its own, its log in a file; the clients are iceoryx2 nodes of this process that write
//! the wire messages directly — they are not planners and do not follow the planner's
//! protocol, which is the point. "A client dies" is its heartbeats stopping (what the
//! executor sees of a killed planner: the planner-kill end-to-end test does it with a real
//! kill). Times are taken on this host's CLOCK_MONOTONIC when this process receives the
//! executor's events, from the moment the fault happened (the dead client's last heartbeat,
//! its release, the send).
//!
//! | attack | must hold |
//! |---|---|
//! | [`Attack::TimedStartThenSilence`] | a timed move of a client that went quiet is cancelled before its time and never starts |
//! | [`Attack::NeverBeats`] | a client that never sent a heartbeat cannot move the robot or change its parameters |
//! | [`Attack::SecondOwnerBeats`] | the holder dies mid-move while another client beats: the move stops on the holder's timeout; the other client's moves were refused meanwhile, and it gets the lease after |
//! | [`Attack::ReleaseMidMove`] | the holder gives the lease up mid-move: the move stops at once |
//! | [`Attack::TwoExecutors`] | two executors started at the same instant on one cell: exactly one serves, the other exits 2 with a message |
//! | [`Attack::ReversingBlend`] | a blend from +0.9 × the speed limit into a move at −0.9 × is refused with the number; the running move finishes |
//! | [`Attack::ExtremeDurations`] | moves of 1e-300, 2e5, 1e9 and 1e300 s are refused on receipt, naming the bound |
//! | [`Attack::ForeignLayout`] | a build with another `Trajectory` layout of the same name and size cannot open the service |
//! | [`Attack::Flood`] | 54 moves a second for 2 s from the holder: every one is answered (accepted or refused with a reason), none is lost |

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;
use shared::config::Cell;
use shared::ipc::{self, Pub, Sub, service};
use shared::msg::{ExecutorEvent, Header, Heartbeat, ProcessParams, RobotState, StartPolicy, Trajectory, event_code, event_kind};

/// One hostile client's attack (module table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Attack {
    /// Sends a move timed 2 s ahead, then falls silent.
    TimedStartThenSilence,
    /// Never beats; sends a move and parameters.
    NeverBeats,
    /// Holds the lease and moves, dies mid-move, while a second client beats (and tries to
    /// move) all along.
    SecondOwnerBeats,
    /// Holds the lease and moves, then releases it mid-move.
    ReleaseMidMove,
    /// Two executors started at the same instant on one cell.
    TwoExecutors,
    /// Blends a move running at +0.9 × the speed limit into one at −0.9 ×.
    ReversingBlend,
    /// Sends moves of 1e-300, 2e5, 1e9 and 1e300 s.
    ExtremeDurations,
    /// Opens the trajectory service with a type of the same name and size but another layout.
    ForeignLayout,
    /// Sends 54 moves a second for 2 s.
    Flood,
}

impl Attack {
    /// Every attack, in the table's order.
    pub const ALL: [Attack; 9] = [
        Attack::TimedStartThenSilence,
        Attack::NeverBeats,
        Attack::SecondOwnerBeats,
        Attack::ReleaseMidMove,
        Attack::TwoExecutors,
        Attack::ReversingBlend,
        Attack::ExtremeDurations,
        Attack::ForeignLayout,
        Attack::Flood,
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Attack::TimedStartThenSilence => "timed-start-then-silence",
            Attack::NeverBeats => "never-beats",
            Attack::SecondOwnerBeats => "second-owner-beats",
            Attack::ReleaseMidMove => "release-mid-move",
            Attack::TwoExecutors => "two-executors",
            Attack::ReversingBlend => "reversing-blend",
            Attack::ExtremeDurations => "extreme-durations",
            Attack::ForeignLayout => "foreign-layout",
            Attack::Flood => "flood",
        }
    }
}

/// How to start an executor daemon process.
#[derive(Debug, Clone)]
pub struct ExecutorProgram {
    /// The program.
    pub program: PathBuf,
    /// Arguments before the daemon's own (`__executor` for the lab binary).
    pub prefix: Vec<String>,
    /// Folder for the executors' logs.
    pub logs: PathBuf,
}

/// What one run of an attack showed.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// The attack.
    pub attack: Attack,
    /// Whether what must hold held.
    pub held: bool,
    /// What the executor did, in words (its events).
    pub executor_did: String,
    /// From the fault to the executor's reaction (the stop began, or the move was cancelled
    /// or refused), s.
    pub reaction_s: Option<f64>,
    /// From the fault to the robot at rest (the `STOPPED` event), s.
    pub at_rest_s: Option<f64>,
}

/// Runs `attack` once on a fresh executor (namespace `ns`).
pub fn run_once(attack: Attack, exe: &ExecutorProgram, ns: &str) -> Result<Outcome, String> {
    if attack == Attack::TwoExecutors {
        return two_executors(exe, ns);
    }
    let mut daemon = Daemon::start(exe, ns, "executor")?;
    let r = (|| {
        let cell = Cell::load(&shared::embedded::FileRef::default_cell()).map_err(|e| e.to_string())?;
        let ipc_cfg = ipc::load_config(&shared::embedded::FileRef::default_ipc()).map_err(|e| e.to_string())?;
        let mut obs = Observer::open(&ipc_cfg, ns)?;
        let state = obs.first_state(Duration::from_secs(20), &mut daemon)?;
        match attack {
            Attack::TimedStartThenSilence => timed_start_then_silence(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::NeverBeats => never_beats(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::SecondOwnerBeats => second_owner_beats(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::ReleaseMidMove => release_mid_move(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::ReversingBlend => reversing_blend(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::ExtremeDurations => extreme_durations(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::ForeignLayout => foreign_layout(&ipc_cfg, ns),
            Attack::Flood => flood(&ipc_cfg, ns, &cell, &mut obs, &state),
            Attack::TwoExecutors => unreachable!("handled above"),
        }
    })();
    daemon.stop();
    r
}

/// Runs every attack in `attacks` `runs` times; returns the outcomes in order.
pub fn run_suite(attacks: &[Attack], runs: usize, exe: &ExecutorProgram, progress: bool) -> Result<Vec<Outcome>, String> {
    let mut out = Vec::new();
    for &a in attacks {
        for k in 0..runs {
            let ns = format!("attack{}x{}x{k}", std::process::id(), a as u8);
            let o = run_once(a, exe, &ns)?;
            if progress {
                eprintln!("{} run {}/{runs}: {} — {}", a.name(), k + 1, if o.held { "held" } else { "BROKEN" }, o.executor_did);
            }
            out.push(o);
        }
    }
    Ok(out)
}

/// The suite's table: per attack, what the executor did (first run), held n/n, reaction
/// and time to rest (p50 / max).
pub fn markdown(outcomes: &[Outcome]) -> String {
    let mut s = String::from(
        "| attack | what the executor did | held | fault → reaction p50 / max (ms) | fault → at rest p50 / max (ms) |\n|---|---|---|---|---|\n",
    );
    for a in Attack::ALL {
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.attack == a).collect();
        if of.is_empty() {
            continue;
        }
        let stat = |f: &dyn Fn(&Outcome) -> Option<f64>| {
            let mut v: Vec<f64> = of.iter().filter_map(|o| f(o)).map(|x| x * 1e3).collect();
            if v.is_empty() {
                return "–".to_string();
            }
            v.sort_by(f64::total_cmp);
            format!("{:.0} / {:.0}", test_support::median(&v), v[v.len() - 1])
        };
        s.push_str(&format!(
            "| {} | {} | {}/{} | {} | {} |\n",
            a.name(),
            of[0].executor_did,
            of.iter().filter(|o| o.held).count(),
            of.len(),
            stat(&|o| o.reaction_s),
            stat(&|o| o.at_rest_s)
        ));
    }
    s
}

// ---------------------------------------------------------------------------------------
// The attacks.

fn timed_start_then_silence(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    a.take_lease(obs)?;
    let start_ns = shared::clock::now_ns() + 2_000_000_000;
    let id = a.send(cell, st, 0.3, StartPolicy::AtTime { time_ns: start_ns })?;
    // Falls silent now: the executor's timeout (1 s) ends its lease before the start time.
    let t_fault = a.last_beat_ns;
    obs.run_until(Duration::from_secs(4), &mut [], |_| false);
    let started = obs.saw(|e| e.kind == event_kind::STARTED && e.header.trajectory_id == id);
    let cancelled = obs.first(|e| e.kind == event_kind::CANCELLED && e.header.trajectory_id == id && e.value == 0.0);
    let held = !started && cancelled.is_some();
    Ok(Outcome {
        attack: Attack::TimedStartThenSilence,
        held,
        executor_did: if held {
            "ended the silent client's lease and cancelled its timed move before its start time; it never started".into()
        } else {
            format!("started: {started}, cancelled: {}", cancelled.is_some())
        },
        reaction_s: cancelled.map(|t| secs(t - t_fault)),
        at_rest_s: None,
    })
}

fn never_beats(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    let t_send = shared::clock::now_ns();
    let id = a.send(cell, st, 0.3, StartPolicy::Now)?;
    let mut p = ProcessParams { normal_force_n: 20.0, ..ProcessParams::default() };
    p.header = a.header();
    p.header.trial_id = 4242;
    a.params.send_copy(p).map_err(|e| format!("{e:?}"))?;
    a.wake();
    obs.run_until(Duration::from_millis(1500), &mut [], |_| false);
    let refused = obs.first(|e| {
        e.kind == event_kind::REJECTED && e.code == event_code::NOT_OWNER && e.header.trajectory_id == id && e.value == 0.0
    });
    let params_refused =
        obs.saw(|e| e.kind == event_kind::REJECTED && e.code == event_code::NOT_OWNER && e.header.trial_id == 4242);
    let started = obs.saw(|e| e.kind == event_kind::STARTED && e.header.trajectory_id == id);
    let moved = obs.largest_motion(st);
    let held = refused.is_some() && params_refused && !started && moved < 1e-4;
    Ok(Outcome {
        attack: Attack::NeverBeats,
        held,
        executor_did: if held {
            format!("refused the move and the parameters (NOT_OWNER: nobody holds the lease); the robot moved {moved:.1e} rad")
        } else {
            format!(
                "refused: {}, parameters refused: {params_refused}, started: {started}, moved {moved:.3} rad",
                refused.is_some()
            )
        },
        reaction_s: refused.map(|t| secs(t - t_send)),
        at_rest_s: None,
    })
}

fn second_owner_beats(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    let mut b = Client::open(cfg, ns, "attacker-b")?;
    a.take_lease(obs)?;
    let id = a.send(cell, st, 0.4, StartPolicy::Now)?;
    // A beats until its move has run 0.5 s; B beats all along, and tries to take over with a
    // move of its own.
    let t_started = obs.started(id, &mut [&mut a, &mut b])?;
    let b_id = b.send(cell, st, -0.2, StartPolicy::Blend { blend_s: 0.5 })?;
    obs.run_to(t_started + 500_000_000, &mut [&mut a, &mut b]);
    let t_fault = a.last_beat_ns;
    // A is dead; B beats on.
    obs.run_until(Duration::from_secs(4), &mut [&mut b], |e| e.kind == event_kind::STOPPED);
    let b_refused =
        obs.saw(|e| e.kind == event_kind::REJECTED && e.code == event_code::NOT_OWNER && e.header.trajectory_id == b_id);
    let stop = obs.first(|e| e.kind == event_kind::FAULT && e.code == event_code::STALE_PLANNER);
    let rest = obs.first(|e| e.kind == event_kind::STOPPED);
    let finished = obs.saw(|e| e.kind == event_kind::FINISHED && e.header.trajectory_id == id);
    let b_granted = obs.saw(|e| e.kind == event_kind::LEASE_GRANTED && e.header.owner == b.owner);
    let held = b_refused && stop.is_some() && rest.is_some() && !finished && b_granted;
    Ok(Outcome {
        attack: Attack::SecondOwnerBeats,
        held,
        executor_did: if held {
            "refused the second client's move (NOT_OWNER), stopped the dead holder's move on its timeout despite the other's beats, then granted the lease to the other".into()
        } else {
            format!(
                "second refused: {b_refused}, stopped: {}, at rest: {}, finished anyway: {finished}, lease to the second: {b_granted}",
                stop.is_some(),
                rest.is_some()
            )
        },
        reaction_s: stop.map(|t| secs(t - t_fault)),
        at_rest_s: rest.map(|t| secs(t - t_fault)),
    })
}

fn release_mid_move(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    a.take_lease(obs)?;
    let id = a.send(cell, st, 0.4, StartPolicy::Now)?;
    let t_started = obs.started(id, &mut [&mut a])?;
    obs.run_to(t_started + 500_000_000, &mut [&mut a]);
    let t_fault = shared::clock::now_ns();
    a.release();
    obs.run_until(Duration::from_secs(4), &mut [], |e| e.kind == event_kind::STOPPED);
    let stop = obs.first(|e| e.kind == event_kind::FAULT && e.code == event_code::STALE_PLANNER);
    let rest = obs.first(|e| e.kind == event_kind::STOPPED);
    let released = obs.saw(|e| e.kind == event_kind::LEASE_RELEASED && e.header.owner == a.owner);
    let held = released && stop.is_some() && rest.is_some();
    Ok(Outcome {
        attack: Attack::ReleaseMidMove,
        held,
        executor_did: if held {
            "ended the lease at the release and stopped the released move at once".into()
        } else {
            format!("released: {released}, stopped: {}, at rest: {}", stop.is_some(), rest.is_some())
        },
        reaction_s: stop.map(|t| secs(t - t_fault)),
        at_rest_s: rest.map(|t| secs(t - t_fault)),
    })
}

fn reversing_blend(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    use shared::spline::{BSpline, TimeProfile, TimeScaling};
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    a.take_lease(obs)?;
    let n = st.n_joints as usize;
    let limit = cell.ensemble.limits()[0].velocity;
    // Out: joint 0 by 0.5 rad, peaking at 0.9 × its speed limit half-way.
    let q0 = st.q[..n].to_vec();
    let mut q1 = q0.clone();
    q1[0] += 0.5;
    let out = planner::job::joint_move_at(&q0, &q1, cell.ensemble.limits(), 0.9, cell.ensemble.joint_names())
        .map_err(|e| e.to_string())?;
    let t_out = out.duration_s();
    let id = a.send_move(&out)?;
    let t_started = obs.started(id, &mut [&mut a])?;
    // At its peak speed: blend (0.6 s) into a straight line back at 0.9 × the limit from here.
    obs.run_to(t_started + (t_out * 0.5e9) as u64, &mut [&mut a]);
    let here = obs.state.map(|s| s.q[..n].to_vec()).unwrap_or(q0.clone());
    let back_s = 0.4 / (0.9 * limit);
    let mut there = here.clone();
    there[0] -= 0.4;
    let ctrl: Vec<f64> = here.iter().chain(there.iter()).copied().collect();
    let line = BSpline::new(1, n, vec![0.0, 0.0, 1.0, 1.0], ctrl).map_err(|e| e.to_string())?;
    let timing = TimeScaling::new(TimeProfile::Linear, back_s).map_err(|e| e.to_string())?;
    let back =
        planner::trajectory::JointTrajectory::new(cell.ensemble.joint_names(), line, timing, StartPolicy::Blend { blend_s: 0.6 });
    let t_send = shared::clock::now_ns();
    let blend_id = a.send_move(&back)?;
    obs.run_until(Duration::from_secs_f64(t_out + 2.0), &mut [&mut a], |e| {
        e.kind == event_kind::FINISHED && e.header.trajectory_id == id
    });
    let refused = obs.log.iter().find(|(_, e)| {
        e.kind == event_kind::REJECTED
            && e.header.trajectory_id == blend_id
            && matches!(e.code, event_code::BLEND_TOO_FAST | event_code::BLEND_TOO_HARD)
    });
    let finished = obs.saw(|e| e.kind == event_kind::FINISHED && e.header.trajectory_id == id);
    let held = refused.is_some() && finished;
    Ok(Outcome {
        attack: Attack::ReversingBlend,
        held,
        executor_did: match refused {
            Some((_, e)) if held => {
                format!("refused the blend: {} (the outward move ran to its end)", e.describe(cell.ensemble.joint_names()))
            }
            _ => format!("refused: {}, outward move finished: {finished}", refused.is_some()),
        },
        reaction_s: refused.map(|(t, _)| secs(t - t_send)),
        at_rest_s: None,
    })
}

fn extreme_durations(
    cfg: &iceoryx2::config::Config,
    ns: &str,
    cell: &Cell,
    obs: &mut Observer,
    st: &RobotState,
) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    a.take_lease(obs)?;
    let n = st.n_joints as usize;
    let q0 = st.q[..n].to_vec();
    let mut q1 = q0.clone();
    q1[0] += 1e-4;
    let base = planner::job::joint_move_at(&q0, &q1, cell.ensemble.limits(), 0.1, cell.ensemble.joint_names())
        .map_err(|e| e.to_string())?;
    let mut worst = 0u64;
    let mut refused = 0;
    let durations = [1e-300, 2e5, 1e9, 1e300];
    for d in durations {
        let mut mv = base.clone();
        // The wire carries the duration as given; the planner's own constructor would refuse
        // these, so the timing is written directly.
        mv.timing.duration_s = d;
        let t_send = shared::clock::now_ns();
        let id = a.send_move(&mv)?;
        if let Some(t) = obs.wait_for(Duration::from_secs(2), &mut [&mut a], |e| {
            e.kind == event_kind::REJECTED && e.header.trajectory_id == id && e.code == event_code::DURATION
        }) {
            refused += 1;
            worst = worst.max(t - t_send);
        }
    }
    let started = obs.saw(|e| e.kind == event_kind::STARTED);
    let held = refused == durations.len() && !started;
    Ok(Outcome {
        attack: Attack::ExtremeDurations,
        held,
        executor_did: if held {
            "refused all four on receipt (DURATION, naming [limits] min_duration_s / max_duration_s); nothing started".into()
        } else {
            format!("{refused} of {} refused, something started: {started}", durations.len())
        },
        reaction_s: Some(secs(worst)),
        at_rest_s: None,
    })
}

shared::wire_struct! {
#[wire_name = "finishing_cell::Trajectory/v4"]
/// What another build's `Trajectory` could be: the same name and the same size, another layout.
#[derive(Debug, Clone, Copy)]
#[repr(C)]
struct ForeignTrajectory {
    header: Header,
    body: [u8; core::mem::size_of::<Trajectory>() - core::mem::size_of::<Header>()],
}
}

fn foreign_layout(cfg: &iceoryx2::config::Config, ns: &str) -> Result<Outcome, String> {
    const { assert!(core::mem::size_of::<ForeignTrajectory>() == core::mem::size_of::<Trajectory>()) };
    let node = ipc::node(cfg, "attacker-foreign").map_err(|e| e.to_string())?;
    let t = Instant::now();
    let r = ipc::open::<ForeignTrajectory>(&node, ns, service::TRAJECTORY);
    let dt = t.elapsed().as_secs_f64();
    let (held, did) = match r {
        Err(e @ ipc::IpcError::Incompatible { .. }) => (true, format!("refused to open the service: {e}")),
        Err(e) => (false, format!("failed otherwise: {e}")),
        Ok(_) => (false, "opened the trajectory service with a foreign layout".into()),
    };
    Ok(Outcome { attack: Attack::ForeignLayout, held, executor_did: did, reaction_s: Some(dt), at_rest_s: None })
}

fn flood(cfg: &iceoryx2::config::Config, ns: &str, cell: &Cell, obs: &mut Observer, st: &RobotState) -> Result<Outcome, String> {
    let mut a = Client::open(cfg, ns, "attacker-a")?;
    a.take_lease(obs)?;
    // 108 small moves from where the robot is, "now": the first runs, the others find it busy.
    let mut sent = Vec::new();
    let t0 = shared::clock::now_ns();
    for k in 0..108u64 {
        obs.run_to(t0 + k * 1_000_000_000 / 54, &mut [&mut a]);
        let id = a.send(cell, st, 0.01, StartPolicy::Now)?;
        sent.push((id, shared::clock::now_ns()));
    }
    obs.run_until(Duration::from_secs(3), &mut [&mut a], |_| false);
    let mut worst = 0u64;
    let mut unanswered = 0;
    let mut twice = 0;
    for &(id, t) in &sent {
        let answers: Vec<u64> = obs
            .log
            .iter()
            .filter(|(_, e)| e.header.trajectory_id == id && matches!(e.kind, event_kind::ACCEPTED | event_kind::REJECTED))
            .map(|(tr, _)| *tr)
            .collect();
        match answers.first() {
            None => unanswered += 1,
            Some(&tr) => worst = worst.max(tr.saturating_sub(t)),
        }
        twice += usize::from(answers.len() > 1);
    }
    let accepted = obs.log.iter().filter(|(_, e)| e.kind == event_kind::ACCEPTED).count();
    let held = unanswered == 0 && twice == 0 && accepted >= 1;
    Ok(Outcome {
        attack: Attack::Flood,
        held,
        executor_did: if held {
            format!("answered all {} moves once ({accepted} accepted, the rest refused: busy)", sent.len())
        } else {
            format!("{unanswered} of {} unanswered, {twice} answered twice", sent.len())
        },
        reaction_s: Some(secs(worst)),
        at_rest_s: None,
    })
}

/// Two executor processes started at the same instant: exactly one must serve.
fn two_executors(exe: &ExecutorProgram, ns: &str) -> Result<Outcome, String> {
    let t0 = Instant::now();
    let mut first = Daemon::start(exe, ns, "executor-1")?;
    let mut second = Daemon::start(exe, ns, "executor-2")?;
    // The loser exits within its start-up; the winner runs until stopped.
    let deadline = Instant::now() + Duration::from_secs(20);
    let (mut code1, mut code2) = (None, None);
    while Instant::now() < deadline && code1.is_none() && code2.is_none() {
        code1 = first.child.try_wait().ok().flatten().map(|s| s.code());
        code2 = second.child.try_wait().ok().flatten().map(|s| s.code());
        std::thread::sleep(Duration::from_millis(5));
    }
    let exited_s = t0.elapsed().as_secs_f64();
    // Give the other one time to fail too, if it is going to.
    std::thread::sleep(Duration::from_millis(400));
    code1 = code1.or_else(|| first.child.try_wait().ok().flatten().map(|s| s.code()));
    code2 = code2.or_else(|| second.child.try_wait().ok().flatten().map(|s| s.code()));
    let (loser_code, loser_log) = match (code1, code2) {
        (Some(c), None) => (c, first.log.clone()),
        (None, Some(c)) => (c, second.log.clone()),
        _ => (None, PathBuf::new()),
    };
    let message = std::fs::read_to_string(&loser_log).unwrap_or_default();
    let exactly_one = (code1.is_some()) != (code2.is_some());
    first.stop();
    second.stop();
    let named = message.contains("already running");
    let held = exactly_one && loser_code == Some(2) && named;
    Ok(Outcome {
        attack: Attack::TwoExecutors,
        held,
        executor_did: if held {
            "one served; the other exited 2 before touching the driver: \"an executor is already running on cell/…\"".into()
        } else {
            format!("exit codes {code1:?} / {code2:?}; loser's message: {}", message.lines().last().unwrap_or(""))
        },
        reaction_s: Some(exited_s),
        at_rest_s: None,
    })
}

// ---------------------------------------------------------------------------------------
// The rooms: an executor process, a hostile client, an observer.

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// An executor daemon process on its own namespace.
struct Daemon {
    child: Child,
    log: PathBuf,
}

impl Daemon {
    fn start(exe: &ExecutorProgram, ns: &str, name: &str) -> Result<Daemon, String> {
        std::fs::create_dir_all(&exe.logs).map_err(|e| format!("{}: {e}", exe.logs.display()))?;
        let log = exe.logs.join(format!("{ns}-{name}.log"));
        let child = Command::new(&exe.program)
            .args(&exe.prefix)
            .args(["--namespace", ns, "--no-status", "--log-file"])
            .arg(&log)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("start {}: {e}", exe.program.display()))?;
        Ok(Daemon { child, log })
    }

    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// SIGTERM, then wait (a kill after 5 s).
    fn stop(&mut self) {
        if self.exited().is_some() {
            return;
        }
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let t = Instant::now();
        while self.exited().is_none() && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A client writing wire messages as it likes.
struct Client {
    _node: iceoryx2::node::Node<ipc::Svc>,
    traj: Pub<Trajectory>,
    params: Pub<ProcessParams>,
    beat: Pub<Heartbeat>,
    wake: Option<ipc::Notifier>,
    owner: u64,
    seq: u64,
    next_id: u64,
    last_beat_ns: u64,
}

impl Client {
    fn open(cfg: &iceoryx2::config::Config, ns: &str, name: &str) -> Result<Client, String> {
        let node = ipc::node(cfg, name).map_err(|e| e.to_string())?;
        let port = |e: ipc::IpcError| format!("{name}: {e}");
        let traj = ipc::publisher::<Trajectory>(&node, ns, service::TRAJECTORY).map_err(port)?;
        let params = ipc::publisher::<ProcessParams>(&node, ns, service::PARAMS).map_err(port)?;
        let beat = ipc::publisher::<Heartbeat>(&node, ns, service::HEARTBEAT).map_err(port)?;
        let wake = ipc::ingest_notifier(&node, ns).ok();
        let owner = planner::link::new_owner_id();
        Ok(Client { _node: node, traj, params, beat, wake, owner, seq: 0, next_id: owner << 16, last_beat_ns: 0 })
    }

    fn header(&mut self) -> Header {
        self.seq += 1;
        Header { owner: self.owner, ..Header::new(self.seq, shared::clock::now_ns()) }
    }

    fn wake(&self) {
        if let Some(w) = &self.wake {
            let _ = w.notify();
        }
    }

    fn beat_now(&mut self, flags: u32) {
        let mut b = Heartbeat::new(self.header(), self.owner, std::process::id());
        b.flags = flags;
        let _ = self.beat.send_copy(b);
        self.last_beat_ns = shared::clock::now_ns();
    }

    /// Beats when 100 ms have passed since the last.
    fn beat_if_due(&mut self) {
        if shared::clock::now_ns() >= self.last_beat_ns + 100_000_000 {
            self.beat_now(0);
        }
    }

    fn release(&mut self) {
        self.beat_now(Heartbeat::RELEASE);
    }

    /// Beats until the state names this client as the lease holder.
    fn take_lease(&mut self, obs: &mut Observer) -> Result<(), String> {
        let owner = self.owner;
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(3) {
            self.beat_if_due();
            obs.poll();
            if obs.state.is_some_and(|s| s.lease_owner == owner) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Err("the executor never granted the lease to a beating client".into())
    }

    /// Sends `mv` as it is, stamped with this client's lease id; returns its id.
    fn send_move(&mut self, mv: &planner::trajectory::JointTrajectory) -> Result<u64, String> {
        let id = self.next_id;
        self.next_id += 1;
        let header = Header { trajectory_id: id, ..self.header() };
        let mut sample = self.traj.loan().map_err(|e| format!("loan: {e:?}"))?;
        let msg = sample.payload_mut();
        mv.write_wire(msg).map_err(|e| e.to_string())?;
        msg.header = header;
        sample.send().map_err(|e| format!("send: {e:?}"))?;
        self.wake();
        Ok(id)
    }

    /// A joint-0 move of `delta_rad` from the state's position at a tenth of the speed
    /// limits, with `start`; returns its id.
    fn send(&mut self, cell: &Cell, st: &RobotState, delta_rad: f64, start: StartPolicy) -> Result<u64, String> {
        let n = st.n_joints as usize;
        let q0 = st.q[..n].to_vec();
        let mut q1 = q0.clone();
        q1[0] += delta_rad;
        let mv = planner::job::joint_move_at(&q0, &q1, cell.ensemble.limits(), 0.1, cell.ensemble.joint_names())
            .map_err(|e| e.to_string())?
            .with_start(start);
        self.send_move(&mv)
    }
}

/// Events and state of the executor, with the time this process received them.
struct Observer {
    _node: iceoryx2::node::Node<ipc::Svc>,
    events: Sub<ExecutorEvent>,
    states: Sub<RobotState>,
    log: Vec<(u64, ExecutorEvent)>,
    state: Option<RobotState>,
    /// Every joint position seen (for "did the robot move").
    seen_q: Vec<[f64; shared::math::MAX_DOF]>,
}

impl Observer {
    fn open(cfg: &iceoryx2::config::Config, ns: &str) -> Result<Observer, String> {
        let node = ipc::node(cfg, "attack-observer").map_err(|e| e.to_string())?;
        let events = ipc::subscriber::<ExecutorEvent>(&node, ns, service::EVENTS).map_err(|e| e.to_string())?;
        let states = ipc::subscriber::<RobotState>(&node, ns, service::STATE).map_err(|e| e.to_string())?;
        Ok(Observer { _node: node, events, states, log: Vec::new(), state: None, seen_q: Vec::new() })
    }

    fn poll(&mut self) {
        while let Ok(Some(s)) = self.events.receive() {
            if s.payload().validate().is_ok() {
                self.log.push((shared::clock::now_ns(), *s.payload()));
            }
        }
        while let Ok(Some(s)) = self.states.receive() {
            if s.payload().validate().is_ok() {
                self.state = Some(*s.payload());
                self.seen_q.push(s.payload().q);
            }
        }
    }

    fn first_state(&mut self, timeout: Duration, daemon: &mut Daemon) -> Result<RobotState, String> {
        let t = Instant::now();
        while t.elapsed() < timeout {
            self.poll();
            if let Some(s) = self.state {
                return Ok(s);
            }
            if let Some(status) = daemon.exited() {
                let log = std::fs::read_to_string(&daemon.log).unwrap_or_default();
                return Err(format!("the executor exited ({status}): {}", log.lines().last().unwrap_or("")));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(format!("no state from the executor within {timeout:?}"))
    }

    /// Polls for `d`, beating for `clients`, until `stop` holds for an event.
    fn run_until(&mut self, d: Duration, clients: &mut [&mut Client], stop: impl Fn(&ExecutorEvent) -> bool) {
        let t = Instant::now();
        let seen = self.log.len();
        while t.elapsed() < d {
            for c in clients.iter_mut() {
                c.beat_if_due();
            }
            self.poll();
            if self.log[seen..].iter().any(|(_, e)| stop(e)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits (beating for `clients`) for an event; its receive time.
    fn wait_for(&mut self, d: Duration, clients: &mut [&mut Client], pred: impl Fn(&ExecutorEvent) -> bool) -> Option<u64> {
        self.run_until(d, clients, &pred);
        self.first(pred)
    }

    /// Waits up to 3 s (beating for `clients`) for trajectory `id` to start; when it did.
    fn started(&mut self, id: u64, clients: &mut [&mut Client]) -> Result<u64, String> {
        self.wait_for(Duration::from_secs(3), clients, |e| e.kind == event_kind::STARTED && e.header.trajectory_id == id)
            .ok_or_else(|| format!("trajectory {id:#x} never started"))
    }

    /// Polls (beating for `clients`) until CLOCK_MONOTONIC reaches `t_ns`.
    fn run_to(&mut self, t_ns: u64, clients: &mut [&mut Client]) {
        let left = t_ns.saturating_sub(shared::clock::now_ns());
        self.run_until(Duration::from_nanos(left), clients, |_| false);
    }

    fn first(&self, pred: impl Fn(&ExecutorEvent) -> bool) -> Option<u64> {
        self.log.iter().find(|(_, e)| pred(e)).map(|(t, _)| *t)
    }

    fn saw(&self, pred: impl Fn(&ExecutorEvent) -> bool) -> bool {
        self.first(pred).is_some()
    }

    /// The largest joint displacement from `st` seen in any state since.
    fn largest_motion(&self, st: &RobotState) -> f64 {
        let n = st.n_joints as usize;
        self.seen_q.iter().flat_map(|q| (0..n).map(move |j| (q[j] - st.q[j]).abs())).fold(0.0, f64::max)
    }
}

/// The lab binary's executor (`lab __executor`), logs under `logs`.
pub fn lab_executor(logs: &Path) -> ExecutorProgram {
    let program = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("lab"));
    ExecutorProgram { program, prefix: vec!["__executor".into()], logs: logs.to_path_buf() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_a_row_per_attack_run_with_its_medians() {
        let o = |attack, held, r: f64| Outcome { attack, held, executor_did: "did".into(), reaction_s: Some(r), at_rest_s: None };
        let md = markdown(&[
            o(Attack::ForeignLayout, true, 0.001),
            o(Attack::NeverBeats, true, 0.002),
            o(Attack::NeverBeats, false, 0.004),
        ]);
        let rows: Vec<&str> = md.lines().skip(2).collect();
        assert_eq!(rows, ["| never-beats | did | 1/2 | 3 / 4 | – |", "| foreign-layout | did | 1/1 | 1 / 1 | – |"], "{md}");
    }
}
