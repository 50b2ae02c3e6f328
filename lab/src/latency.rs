//! The latency suite: what the link and the loop cost on this machine, each against a
//! baseline measured in the same run (the machine is shared and noisy: ratios, not absolute
//! numbers, carry over).
//!
//! 1. **Link**: one-way latency planner → executor of a heartbeat (fill, send, receive,
//!    validate) and of trajectories of two sizes (fill, send, receive, the ingest thread's checks
//!    and install — as separate passes, the previous ingest, and in one pass, the current), each
//!    stamped at the start of the fill and sent at a fixed pace to a receiver busy-polling on the
//!    other core. The baseline is raw iceoryx2 measured the same way (a payload of the same size,
//!    written and read in full), in turns with ours in the same run. Raw ping-pong (RTT/2) is kept
//!    as a second reference, but its tail is not comparable: it samples only while both sides
//!    run, so a stall of either side is one sample among hundreds of thousands, while a paced
//!    measurement samples on the clock and shows whatever share of the time the receiver is off
//!    its core. Per sample the suite also records whether either side lost its core (receiver
//!    poll gaps, a queue behind a stalled message, sender or receiver work far above its median)
//!    and the receiver's run delay (`/proc/thread-self/schedstat`), so that the machine's share
//!    of a tail is visible. One-way times come from CLOCK_MONOTONIC stamps, which all processes
//!    of a host share.
//!    **Ingest**: the executor's ingest thread itself (`executor::ingest::run`), woken by the
//!    planner's notification and, as before, by its poll period only, against raw iceoryx2 with
//!    a listener waiting the same way.
//! 2. **Loop timing**: wake-up lateness and period error of the executor's loop (the real
//!    daemon, simulator attached) at 1 kHz and 4 kHz, idle and with a CPU hog on the other
//!    core, against a bare `clock_nanosleep` loop with the same scheduling in the same run; the
//!    two take turns in one-second chunks, so both see the same host.
//! 3. **Compute per cycle** (interpolate + control law + simulator step) for 7 and 14 DOF.
//! 4. **Memory**: peak RSS of each daemon and the shared-memory footprint.
//!
//! Results: `latency.json`, `latency.md` (tables) and `latency.svg` (histograms).

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use serde::Serialize;
use shared::ipc::{self, Pub, Sub};
use shared::kinematics::JointLimits;
use shared::msg::{Header, Heartbeat, StartPolicy, Trajectory};
use shared::spline::{BSpline, TimeProfile, TimeScaling, min_duration};

use executor::interpolator::Prepared;
use executor::rt::{self, RtRequest};

/// Words of the raw blob: the same size as a `Trajectory` message.
const BIG_WORDS: usize = (core::mem::size_of::<Trajectory>() - 16) / 8;

/// A raw payload the size of a trajectory message.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("finishing_cell::bench::RawBig/v1")]
#[repr(C)]
pub struct RawBig {
    stamp_ns: u64,
    seq: u64,
    data: [u64; BIG_WORDS],
}

impl Default for RawBig {
    fn default() -> Self {
        RawBig { stamp_ns: 0, seq: 0, data: [0; BIG_WORDS] }
    }
}

/// A raw 64-byte payload.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("finishing_cell::bench::RawSmall/v1")]
#[repr(C)]
pub struct RawSmall {
    stamp_ns: u64,
    seq: u64,
    data: [u64; 6],
}

trait Blob: Copy + Default + core::fmt::Debug + ZeroCopySend + 'static {
    fn fill(&mut self, seq: u64);
    fn read(&self) -> u64;
    fn seq(&self) -> u64;
    fn stamp(&self) -> u64;
    fn set_stamp(&mut self, t: u64);
}

/// Both raw payloads are a sequence number and a word array: one implementation.
macro_rules! impl_blob {
    ($($t:ty),*) => {$(
        impl Blob for $t {
            fn fill(&mut self, seq: u64) {
                self.seq = seq;
                for (i, w) in self.data.iter_mut().enumerate() {
                    *w = seq ^ i as u64;
                }
            }
            fn read(&self) -> u64 {
                self.data.iter().fold(self.seq, |a, w| a.wrapping_add(*w))
            }
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamp(&self) -> u64 {
                self.stamp_ns
            }
            fn set_stamp(&mut self, t: u64) {
                self.stamp_ns = t;
            }
        }
    )*};
}

impl_blob!(RawBig, RawSmall);

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds")
}

/// Percentiles of a histogram in µs.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Samples.
    pub n: u64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// 99.9th percentile (µs).
    pub p999_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
    /// Histogram bins for plotting: (upper edge µs, count), log-spaced.
    pub bins: Vec<(f64, u64)>,
}

fn stats(h: &Histogram<u64>) -> Stats {
    let us = |v: u64| v as f64 / 1e3;
    let mut bins = Vec::new();
    let mut edge = 100u64; // 0.1 µs
    let mut prev = 0u64;
    while edge <= 100_000_000 {
        let c = h.count_between(prev, edge);
        bins.push((us(edge), c));
        prev = edge + 1;
        edge = (edge as f64 * 1.25).ceil() as u64;
    }
    Stats {
        n: h.len(),
        p50_us: us(h.value_at_quantile(0.5)),
        p99_us: us(h.value_at_quantile(0.99)),
        p999_us: us(h.value_at_quantile(0.999)),
        max_us: us(h.max()),
        bins,
    }
}

fn bench_config(tag: &str) -> Result<Config, String> {
    let mut cfg = ipc::load_config(&shared::embedded::FileRef::default_ipc()).map_err(|e| e.to_string())?;
    cfg.global.prefix = FileName::new(format!("fcbench{}{tag}_", std::process::id()).as_bytes()).map_err(|e| format!("{e:?}"))?;
    Ok(cfg)
}

fn pin(cpu: usize) {
    let _ = rt::prepare_thread(&RtRequest { cpu: Some(cpu), ..RtRequest::default() });
}

fn open<T: Blob>(
    node: &Node<ipc::Svc>,
    ns: &str,
    what: &str,
    buffer: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Svc, T, ()>, String> {
    let name = ipc::service_name(ns, what).map_err(|e| e.to_string())?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(buffer)
        .history_size(0)
        .max_publishers(2)
        .max_subscribers(2)
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

fn send_blob<T: Blob>(p: &Pub<T>, seq: u64) -> Result<(), String> {
    let mut s = p.loan().map_err(|e| format!("loan: {e:?}"))?;
    s.payload_mut().fill(seq);
    s.send().map_err(|e| format!("send: {e:?}"))?;
    Ok(())
}

/// Raw ping-pong: this side pings `n` times; the peer (`latency-peer pong-small|pong-big`)
/// answers each with a payload of the same size. Returns RTT/2.
fn pingpong<T: Blob>(cfg: &Config, ns: &str, n: usize) -> Result<Histogram<u64>, String> {
    pin(0);
    let node = ipc::node(cfg, "bench-ping").map_err(|e| e.to_string())?;
    let ping_f = open::<T>(&node, ns, "ping", 1)?;
    let pong_f = open::<T>(&node, ns, "pong", 1)?;
    let p = ping_f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
    let s: Sub<T> = pong_f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
    let t = Instant::now();
    while ping_f.dynamic_config().number_of_subscribers() == 0 || pong_f.dynamic_config().number_of_publishers() == 0 {
        if t.elapsed() > Duration::from_secs(10) {
            return Err("the pong peer did not connect".into());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut h = hist();
    let warm = n / 10;
    let mut sink = 0u64;
    for i in 0..(warm + n) as u64 {
        let t0 = rt::now_ns();
        send_blob(&p, i)?;
        loop {
            if let Ok(Some(r)) = s.receive() {
                sink = sink.wrapping_add(r.payload().read());
                if r.payload().seq() == i {
                    break;
                }
            }
            core::hint::spin_loop();
        }
        let rtt = rt::now_ns() - t0;
        if i as usize >= warm {
            let _ = h.record((rtt / 2).max(1));
        }
    }
    send_blob(&p, u64::MAX)?;
    std::hint::black_box(sink);
    Ok(h)
}

fn pong<T: Blob>(cfg: &Config, ns: &str) -> Result<(), String> {
    pin(1);
    let node = ipc::node(cfg, "bench-pong").map_err(|e| e.to_string())?;
    let ping_f = open::<T>(&node, ns, "ping", 1)?;
    let pong_f = open::<T>(&node, ns, "pong", 1)?;
    let s: Sub<T> = ping_f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
    let p = pong_f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
    let t = Instant::now();
    let mut sink = 0u64;
    loop {
        if let Ok(Some(r)) = s.receive() {
            let seq = r.payload().seq();
            sink = sink.wrapping_add(r.payload().read());
            drop(r);
            if seq == u64::MAX {
                break;
            }
            send_blob(&p, seq)?;
        }
        if t.elapsed() > Duration::from_secs(120) {
            return Err("pong timed out".into());
        }
        core::hint::spin_loop();
    }
    std::hint::black_box(sink);
    Ok(())
}

/// A trajectory of `joints` × `n_ctrl`, timed under the default cell's speed limits
/// (repeated when there are more joints than the cell has).
pub fn sample_trajectory(joints: usize, n_ctrl: usize, limits: &[JointLimits]) -> (BSpline, Vec<String>, TimeScaling) {
    let mut ctrl = Vec::with_capacity(joints * n_ctrl);
    for i in 0..n_ctrl {
        for j in 0..joints {
            let l = &limits[j % limits.len()];
            let mid = 0.5 * (l.lower.max(-3.0) + l.upper.min(3.0));
            ctrl.push(mid + 0.2 * ((i as f64 * 0.37 + j as f64).sin()));
        }
    }
    let sp = BSpline::new(3, joints, BSpline::uniform_knots(3, n_ctrl), ctrl).expect("valid spline");
    let vmax: Vec<f64> = (0..joints).map(|j| limits[j % limits.len()].velocity).collect();
    let t = min_duration(&sp, TimeProfile::Quintic, &vmax, &vec![f64::INFINITY; joints]).expect("timing");
    let names = (0..joints).map(|j| format!("j{j}")).collect();
    (sp, names, TimeScaling::new(TimeProfile::Quintic, t * 1.01).expect("timing"))
}

/// The default cell's joint limits, repeated to `joints`.
pub fn bench_limits(joints: usize) -> Vec<JointLimits> {
    let cell = shared::config::Cell::load(&shared::embedded::FileRef::default_cell()).expect("embedded cell");
    let l = cell.ensemble.limits().to_vec();
    (0..joints).map(|j| l[j % l.len()]).collect()
}

/// A receiver's poll loop that had no CPU for longer than this was off the CPU (preempted, or
/// the host took the vCPU): a message that waited through such a gap was delayed by it.
const GAP_NS: u64 = 20_000;

/// What the stamped one-way measurements send: ours (real messages, the executor's checks
/// on receipt) or raw iceoryx2 payloads of the same size, written and read in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Heartbeat: fill, send, receive, validate.
    Heartbeat,
    /// Trajectory, checked in one pass (`ingest::Checker::prepare`, what ingest runs).
    Fused,
    /// Trajectory, checked as separate passes (`ingest::Checker::prepare_separate`).
    Separate,
    /// Raw 64 B.
    RawSmall,
    /// Raw, the size of a trajectory message.
    RawBig,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Heartbeat => "heartbeat",
            Kind::Fused => "fused",
            Kind::Separate => "separate",
            Kind::RawSmall => "raw-small",
            Kind::RawBig => "raw-big",
        }
    }

    fn parse(s: &str) -> Result<Kind, String> {
        [Kind::Heartbeat, Kind::Fused, Kind::Separate, Kind::RawSmall, Kind::RawBig]
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown stamped kind '{s}'"))
    }

    /// The service the kind travels on.
    fn service(self) -> &'static str {
        match self {
            Kind::Heartbeat => "heartbeat",
            Kind::Fused | Kind::Separate => "trajectory",
            Kind::RawSmall => "raw-small",
            Kind::RawBig => "raw-big",
        }
    }
}

/// The calling thread's time waiting for a CPU so far (ns; `/proc/thread-self/schedstat`,
/// second field), or 0 where the kernel does not report it.
fn run_delay_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|t| t.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

/// Per sample, what the receiving side saw (ns), and how much of the run the receiving
/// thread spent waiting for a CPU.
#[derive(Debug, Default, Clone, Serialize, serde::Deserialize)]
struct Received {
    /// Sequence number of the message.
    seq: Vec<u64>,
    /// Sender's stamp (start of the fill) to the end of the receiver's work.
    one_way: Vec<u64>,
    /// Receipt to the end of the receiver's work (checks, or reading the payload).
    work: Vec<u64>,
    /// Per sample: validate / install / limits (separate), or the whole one-pass check.
    stages: Vec<[u64; 3]>,
    /// The receiver's poll loop had a gap > `GAP_NS` after the message was stamped.
    gap: Vec<bool>,
    /// The receiving thread's run delay over the measurement (ns).
    run_delay_ns: u64,
    /// The measurement's wall time (ns).
    wall_ns: u64,
}

fn open_traj(
    node: &Node<ipc::Svc>,
    ns: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Svc, Trajectory, ()>, String> {
    ipc::open::<Trajectory>(node, ns, ipc::service::TRAJECTORY).map_err(|e| e.to_string())
}

fn open_beat(
    node: &Node<ipc::Svc>,
    ns: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Svc, Heartbeat, ()>, String> {
    ipc::open::<Heartbeat>(node, ns, ipc::service::HEARTBEAT).map_err(|e| e.to_string())
}

/// Waits (≤ 10 s) until `count()` is positive, then 50 ms more for the peer to settle.
fn wait_for(count: &dyn Fn() -> usize, who: &str) -> Result<(), String> {
    let t = Instant::now();
    while count() == 0 {
        if t.elapsed() > Duration::from_secs(10) {
            return Err(format!("the {who} did not connect"));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(50));
    Ok(())
}

/// Sends `n` stamped messages of `kind` (then one that ends the receiver), one every
/// `pace_us`, from CPU `cpu`; optionally notifies the ingest wake-up after each; trajectories
/// before `warmup` go unstamped (stamp 0: for the ingest thread's own histogram). Returns per
/// message the sender's own time from its stamp to the return of `send` (ns): a long one
/// means the sender lost the CPU between stamping and sending.
#[allow(clippy::too_many_arguments)]
fn send_paced(
    cfg: &Config,
    ns: &str,
    kind: Kind,
    n: usize,
    joints: usize,
    n_ctrl: usize,
    pace_us: u64,
    cpu: usize,
    notify: bool,
    warmup: usize,
) -> Result<Vec<u64>, String> {
    pin(cpu);
    let node = ipc::node(cfg, "bench-sender").map_err(|e| e.to_string())?;
    let wake = if notify { Some(ipc::ingest_notifier(&node, ns).map_err(|e| e.to_string())?) } else { None };
    let mut own = Vec::with_capacity(n + 1);
    let pace = Duration::from_micros(pace_us);
    let mut done = |t0: u64| {
        if let Some(w) = &wake {
            let _ = w.notify();
        }
        own.push(rt::now_ns() - t0);
        std::thread::sleep(pace);
    };
    match kind {
        Kind::Fused | Kind::Separate => {
            let f = open_traj(&node, ns)?;
            let p = f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
            wait_for(&|| f.dynamic_config().number_of_subscribers(), "receiver")?;
            let (sp, names, timing) = sample_trajectory(joints, n_ctrl, &bench_limits(joints));
            let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
            for i in 0..=n as u64 {
                let mut s = p.loan().map_err(|e| format!("{e:?}"))?;
                let t0 = rt::now_ns();
                let m = s.payload_mut();
                m.fill(&sp, &refs, timing, StartPolicy::Now).map_err(|e| e.to_string())?;
                // The first ones unstamped (0: the ingest thread does not measure them): the
                // receiver maps the sender's memory on its first sample, a one-time cost.
                m.header = Header::new(i, if (i as usize) < warmup { 0 } else { t0 });
                m.header.trajectory_id = if i == n as u64 { u64::MAX } else { i + 1 };
                s.send().map_err(|e| format!("{e:?}"))?;
                done(t0);
            }
        }
        Kind::Heartbeat => {
            let f = open_beat(&node, ns)?;
            let p = f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
            wait_for(&|| f.dynamic_config().number_of_subscribers(), "receiver")?;
            for i in 0..=n as u64 {
                let mut s = p.loan().map_err(|e| format!("{e:?}"))?;
                let t0 = rt::now_ns();
                *s.payload_mut() =
                    Heartbeat { header: Header::new(i, t0), pid: if i == n as u64 { u32::MAX } else { 1 }, flags: 0 };
                s.send().map_err(|e| format!("{e:?}"))?;
                done(t0);
            }
        }
        Kind::RawSmall | Kind::RawBig => {
            fn go<T: Blob>(
                node: &Node<ipc::Svc>,
                ns: &str,
                what: &str,
                n: usize,
                done: &mut dyn FnMut(u64),
            ) -> Result<(), String> {
                let f = open::<T>(node, ns, what, 4)?;
                let p = f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
                wait_for(&|| f.dynamic_config().number_of_subscribers(), "receiver")?;
                for i in 0..=n as u64 {
                    let mut s = p.loan().map_err(|e| format!("{e:?}"))?;
                    let t0 = rt::now_ns();
                    let b = s.payload_mut();
                    b.fill(if i == n as u64 { u64::MAX } else { i });
                    b.set_stamp(t0);
                    s.send().map_err(|e| format!("{e:?}"))?;
                    done(t0);
                }
                Ok(())
            }
            if kind == Kind::RawSmall {
                go::<RawSmall>(&node, ns, kind.service(), n, &mut done)?;
            } else {
                go::<RawBig>(&node, ns, kind.service(), n, &mut done)?;
            }
        }
    }
    Ok(own)
}

/// A message a receiver took: its sequence number, stamp, stage times, and whether it ends
/// the run.
struct Taken {
    seq: u64,
    stamp: u64,
    stages: [u64; 3],
    last: bool,
}

/// One receive attempt of a receiver.
type Poll = Box<dyn FnMut() -> Result<Option<Taken>, String>>;

/// The busy-polling receiver of [`send_paced`] on CPU `cpu`: per message the one-way time,
/// the receiver's work, and whether the poll loop had a gap after the stamp.
fn receive_paced(cfg: &Config, ns: &str, kind: Kind, joints: usize, cpu: usize) -> Result<Received, String> {
    pin(cpu);
    let node = ipc::node(cfg, "bench-receiver").map_err(|e| e.to_string())?;
    let mut r = Received::default();
    let started = Instant::now();
    let limits = bench_limits(joints.max(1));
    let names: Vec<String> = (0..joints.max(1)).map(|j| format!("j{j}")).collect();
    let checker = executor::ingest::Checker::new(names.clone(), limits.clone()).map_err(|e| e.to_string())?;
    let mut buf = Box::new(Prepared::with_capacity(shared::msg::MAX_CTRL));
    let mut poll: Poll = match kind {
        Kind::Fused | Kind::Separate => {
            let f = open_traj(&node, ns)?;
            let s: Sub<Trajectory> = f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
            Box::new(move || {
                let Ok(Some(x)) = s.receive() else { return Ok(None) };
                let m = x.payload();
                let a = rt::now_ns();
                let stages = if kind == Kind::Fused {
                    checker.prepare(m, &mut buf).map_err(|e| format!("{e:?}"))?;
                    [rt::now_ns() - a, 0, 0]
                } else {
                    // `Checker::prepare_separate`'s passes, each timed (the joints arrive in
                    // the driver's order, so the limits need no reordering).
                    m.validate().map_err(|e| e.to_string())?;
                    let b = rt::now_ns();
                    buf.load(m, &names).map_err(|e| format!("{e:?}"))?;
                    let c = rt::now_ns();
                    buf.check_limits(&limits).map_err(|e| e.to_string())?;
                    [b - a, c - b, rt::now_ns() - c]
                };
                Ok(Some(Taken { seq: m.header.seq, stamp: m.header.stamp_ns, stages, last: m.header.trajectory_id == u64::MAX }))
            })
        }
        Kind::Heartbeat => {
            let f = open_beat(&node, ns)?;
            let s: Sub<Heartbeat> = f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
            Box::new(move || {
                let Ok(Some(x)) = s.receive() else { return Ok(None) };
                let m = *x.payload();
                m.validate().map_err(|v| format!("version {v}"))?;
                Ok(Some(Taken { seq: m.header.seq, stamp: m.header.stamp_ns, stages: [0; 3], last: m.pid == u32::MAX }))
            })
        }
        Kind::RawSmall | Kind::RawBig => {
            fn sub<T: Blob>(node: &Node<ipc::Svc>, ns: &str, what: &str) -> Result<Poll, String> {
                let f = open::<T>(node, ns, what, 4)?;
                let s: Sub<T> = f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
                let mut sink = 0u64;
                Ok(Box::new(move || {
                    let Ok(Some(x)) = s.receive() else { return Ok(None) };
                    let b = x.payload();
                    sink = sink.wrapping_add(b.read());
                    std::hint::black_box(sink);
                    Ok(Some(Taken { seq: b.seq(), stamp: b.stamp(), stages: [0; 3], last: b.seq() == u64::MAX }))
                }))
            }
            if kind == Kind::RawSmall {
                sub::<RawSmall>(&node, ns, kind.service())?
            } else {
                sub::<RawBig>(&node, ns, kind.service())?
            }
        }
    };
    let (delay0, wall0) = (run_delay_ns(), rt::now_ns());
    let mut prev = rt::now_ns();
    let mut last_gap_end = 0u64;
    loop {
        let now = rt::now_ns();
        if now - prev > GAP_NS {
            last_gap_end = now;
        }
        if let Some(Taken { seq, stamp, stages, last }) = poll()? {
            let end = rt::now_ns();
            if last {
                break;
            }
            r.seq.push(seq);
            r.one_way.push(end.saturating_sub(stamp));
            r.work.push(end - now);
            r.stages.push(stages);
            r.gap.push(last_gap_end > stamp);
            prev = rt::now_ns();
            continue;
        }
        prev = now;
        if started.elapsed() > Duration::from_secs(120) {
            return Err("receiver timed out".into());
        }
        core::hint::spin_loop();
    }
    r.run_delay_ns = run_delay_ns() - delay0;
    r.wall_ns = rt::now_ns() - wall0;
    Ok(r)
}

/// Stamped one-way figures of one kind, over all its chunks.
#[derive(Debug, Clone, Default)]
struct Paced {
    /// One way, every sample.
    all: Vec<u64>,
    /// One way, samples where neither side lost the CPU: no receiver poll gap after the stamp,
    /// taken within 20 µs of becoming visible (a receiver stalled while working on the one
    /// before leaves a queue behind it), receiver work and sender stamp-to-send within 20 µs of
    /// their medians.
    calm: Vec<u64>,
    /// Per-sample stages (see [`Received::stages`]).
    stages: Vec<[u64; 3]>,
    /// Samples in all.
    n: usize,
    /// Receiver run delay / wall time, summed over chunks.
    run_delay_ns: u64,
    wall_ns: u64,
}

fn median_u64(v: &[u64]) -> u64 {
    if v.is_empty() {
        return 0;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    s[s.len() / 2]
}

impl Paced {
    /// Adds one chunk: the receiver's records and the sender's stamp-to-send times (by seq);
    /// the first `skip` samples (page faults, cold caches) are dropped.
    fn add(&mut self, r: &Received, sent: &[u64], skip: usize) {
        let (mw, ms) = (median_u64(&r.work), median_u64(sent));
        for k in skip.min(r.seq.len())..r.seq.len() {
            let own = sent.get(r.seq[k] as usize).copied().unwrap_or(0);
            // Visible to the receiver by stamp + own; taken `work` before the end.
            let waited = r.one_way[k].saturating_sub(r.work[k]).saturating_sub(own);
            let calm = !r.gap[k] && r.work[k] <= mw + GAP_NS && own <= ms + GAP_NS && waited <= GAP_NS;
            self.all.push(r.one_way[k]);
            if calm {
                self.calm.push(r.one_way[k]);
            }
            self.stages.push(r.stages[k]);
        }
        self.n = self.all.len();
        self.run_delay_ns += r.run_delay_ns;
        self.wall_ns += r.wall_ns;
    }

    fn stats(&self) -> (Stats, Stats) {
        let h = |v: &[u64]| {
            let mut h = hist();
            for &x in v {
                let _ = h.record(x.max(1));
            }
            stats(&h)
        };
        (h(&self.all), h(&self.calm))
    }
}

/// One chunk of stamped one-way messages: a receiver peer on CPU 1, this thread sending on
/// CPU 0.
#[allow(clippy::too_many_arguments)]
fn paced_chunk(
    cfg: &Config,
    ns: &str,
    kind: Kind,
    joints: usize,
    n_ctrl: usize,
    n: usize,
    pace_us: u64,
    into: &mut Paced,
) -> Result<(), String> {
    let prefix = cfg.global.prefix.to_string();
    let rx = peer(&["receive", kind.name(), ns, &prefix, &joints.to_string()])?;
    let sent = send_paced(cfg, ns, kind, n, joints, n_ctrl, pace_us, 0, false, 0);
    let out = finish(rx)?;
    let sent = sent?;
    let r: Received = serde_json::from_str(&out).map_err(|e| format!("receiver output: {e}"))?;
    into.add(&r, &sent, 20.min(n / 10));
    Ok(())
}

/// A row of the link table.
#[derive(Debug, Clone, Serialize)]
pub struct LinkRow {
    /// What was measured.
    pub case: String,
    /// Bytes of the message.
    pub bytes: usize,
    /// Our pipeline, one way, stamped and paced.
    pub ours: Stats,
    /// The same, samples where neither side lost the CPU.
    pub ours_calm: Stats,
    /// Raw iceoryx2 of the same size, written and read in full, one way, stamped and paced
    /// like ours, same run: the baseline.
    pub raw: Stats,
    /// The same, samples where neither side lost the CPU.
    pub raw_calm: Stats,
    /// Raw iceoryx2 ping-pong of the same size, RTT/2, back to back, same run (the figure of
    /// `IPC_NOTES.md`; samples only while both sides run, see the module docs).
    pub pingpong: Stats,
    /// ours / raw (paced): p50, p99.
    pub ratio: [f64; 2],
    /// ours / ping-pong: p50, p99.
    pub ratio_pingpong: [f64; 2],
    /// Share of the samples where a side lost the CPU (%), ours and raw.
    pub disturbed_pct: [f64; 2],
    /// Receiver run delay / wall time (%), ours and raw.
    pub run_delay_pct: [f64; 2],
    /// Median receive-side stages (µs): validate / install / limits for the separate checks
    /// (install and limits together), or the one-pass check.
    pub stages_us: [f64; 3],
    /// Samples of ours.
    pub n: usize,
}

fn median_stage(v: &[[u64; 3]], k: usize) -> f64 {
    median_u64(&v.iter().map(|s| s[k]).collect::<Vec<_>>()) as f64 / 1e3
}

fn link_row_from(case: &str, bytes: usize, ours: &Paced, raw: &Paced, pingpong: &Histogram<u64>) -> LinkRow {
    let ((o, oc), (r, rc)) = (ours.stats(), raw.stats());
    let pp = stats(pingpong);
    let pct = |a: u64, b: u64| if b == 0 { 0.0 } else { 100.0 * a as f64 / b as f64 };
    LinkRow {
        case: case.into(),
        bytes,
        ratio: [o.p50_us / r.p50_us.max(1e-9), o.p99_us / r.p99_us.max(1e-9)],
        ratio_pingpong: [o.p50_us / pp.p50_us.max(1e-9), o.p99_us / pp.p99_us.max(1e-9)],
        disturbed_pct: [
            pct((ours.n - ours.calm.len()) as u64, ours.n as u64),
            pct((raw.n - raw.calm.len()) as u64, raw.n as u64),
        ],
        run_delay_pct: [pct(ours.run_delay_ns, ours.wall_ns), pct(raw.run_delay_ns, raw.wall_ns)],
        stages_us: [median_stage(&ours.stages, 0), median_stage(&ours.stages, 1), median_stage(&ours.stages, 2)],
        n: ours.n,
        ours: o,
        ours_calm: oc,
        raw: r,
        raw_calm: rc,
        pingpong: pp,
    }
}

/// The link rows of one message size: ping-pong, then chunks of raw paced and each of
/// `kinds` in turn (so that all see the same host), `n` samples of each in all.
fn link_rows(cases: &[(&str, Kind)], joints: usize, n_ctrl: usize, n: usize, pace_us: u64) -> Result<Vec<LinkRow>, String> {
    let ns = format!("bench{}", std::process::id());
    let big = cases.iter().any(|c| c.1 != Kind::Heartbeat);
    let cfg = bench_config(if big { "t" } else { "h" })?;
    let prefix = cfg.global.prefix.to_string();
    let pong = peer(&[if big { "pong-big" } else { "pong-small" }, &ns, &prefix])?;
    let pp = if big { pingpong::<RawBig>(&cfg, &ns, n) } else { pingpong::<RawSmall>(&cfg, &ns, n) };
    finish(pong)?;
    let pp = pp?;
    let raw_kind = if big { Kind::RawBig } else { Kind::RawSmall };
    let chunks = 4;
    let per = n / chunks;
    let mut raw = Paced::default();
    let mut ours: Vec<Paced> = vec![Paced::default(); cases.len()];
    for _ in 0..chunks {
        paced_chunk(&cfg, &ns, raw_kind, joints, n_ctrl, per, pace_us, &mut raw)?;
        for (k, (_, kind)) in cases.iter().enumerate() {
            paced_chunk(&cfg, &ns, *kind, joints, n_ctrl, per, pace_us, &mut ours[k])?;
        }
    }
    let bytes = if big { core::mem::size_of::<Trajectory>() } else { core::mem::size_of::<Heartbeat>() };
    Ok(cases.iter().zip(&ours).map(|((case, _), o)| link_row_from(case, bytes, o, &raw, &pp)).collect())
}

/// A row of the ingest table: the executor's ingest thread itself (`executor::ingest::run`),
/// sleeping between polls as in the daemon, against raw iceoryx2 with the same wake-up.
#[derive(Debug, Clone, Serialize)]
pub struct IngestRow {
    /// What was measured.
    pub case: String,
    /// Stamp (sender, start of fill) to the trajectory handed to the loop.
    pub ours: Stats,
    /// Waits of the ingest thread that ended with a notification, and at the poll period.
    pub woken: u64,
    /// Waits that ran to the poll period.
    pub polled: u64,
    /// Raw iceoryx2 of the same size, stamped, publish + notify, the receiver waiting on a
    /// listener with the same timeout, then reading it in full; same run.
    pub raw: Stats,
    /// ours / raw: p50, p99.
    pub ratio: [f64; 2],
}

/// Trajectory buffers with their pages touched (a full-size trajectory loaded once), as the
/// daemon's are after its `mlockall`.
#[allow(clippy::vec_box)] // the ingest thread's buffers travel as boxes between the threads
fn prefaulted_buffers(k: usize) -> Result<Vec<Box<Prepared>>, String> {
    let (dof, cp) = (shared::math::MAX_DOF, shared::msg::MAX_CTRL);
    let (sp, names, timing) = sample_trajectory(dof, cp, &bench_limits(dof));
    let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let mut msg = Trajectory::boxed();
    msg.fill(&sp, &refs, timing, StartPolicy::Now).map_err(|e| e.to_string())?;
    (0..k)
        .map(|_| {
            let mut b = Box::new(Prepared::with_capacity(cp));
            b.load(&msg, &names).map_err(|e| format!("{e:?}"))?;
            Ok(b)
        })
        .collect()
}

/// The ingest thread with its real wake-up, `n` paced trajectories from a sender process on
/// CPU 1 (notifying or not); returns its delivery histogram and its wake-up counts.
#[allow(clippy::too_many_arguments)]
fn ingest_chunk(
    cfg: &Config,
    ns: &str,
    joints: usize,
    n_ctrl: usize,
    n: usize,
    pace_us: u64,
    notify: bool,
    poll_us: u64,
) -> Result<executor::ingest::IngestReport, String> {
    use crossbeam_queue::ArrayQueue;
    use executor::controller::Inbound;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let prefix = cfg.global.prefix.to_string();
    let names: Vec<String> = (0..joints).map(|j| format!("j{j}")).collect();
    let setup = executor::ingest::IngestSetup {
        ipc: cfg.clone(),
        namespace: ns.to_string(),
        joints: names,
        limits: bench_limits(joints),
        buffers: prefaulted_buffers(8)?,
        poll_us,
        speedup: 1.0,
        durations: executor::ingest::DurationBounds::default(),
    };
    let inbox = Arc::new(ArrayQueue::<Inbound>::new(32));
    let returns = Arc::new(ArrayQueue::<Box<Prepared>>::new(16));
    let stop = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(AtomicU64::new(0));
    let ingest = {
        let (inbox, returns, stop, ready) = (Arc::clone(&inbox), Arc::clone(&returns), Arc::clone(&stop), Arc::clone(&ready));
        std::thread::spawn(move || {
            // Where the daemon's helper threads run: off the loop's CPU (1).
            pin(0);
            executor::ingest::run(setup, inbox, returns, stop, Arc::new(AtomicU64::new(rt::now_ns())), ready)
        })
    };
    // The loop's part: take what arrives once per millisecond and hand the buffers back.
    let drain = {
        let (inbox, returns, stop) = (Arc::clone(&inbox), Arc::clone(&returns), Arc::clone(&stop));
        std::thread::spawn(move || {
            pin(1);
            while !stop.load(Ordering::Relaxed) {
                while let Some(m) = inbox.pop() {
                    if let Inbound::Trajectory(b, _) = m {
                        let _ = returns.push(b);
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let t = Instant::now();
    while ready.load(Ordering::Acquire) == 0 && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let tx = peer(&[
        "send-ingest",
        ns,
        &prefix,
        &joints.to_string(),
        &n_ctrl.to_string(),
        &n.to_string(),
        &pace_us.to_string(),
        if notify { "notify" } else { "poll" },
    ]);
    let sent = tx.and_then(finish);
    std::thread::sleep(Duration::from_millis(20));
    stop.store(true, Ordering::Relaxed);
    let report = ingest.join().map_err(|_| "the ingest thread panicked".to_string())?;
    let _ = drain.join();
    sent?;
    report
}

/// Raw iceoryx2 with the ingest thread's wake-up: this thread (CPU 0) waits on a listener
/// with the poll period as timeout, then takes and reads the payload; a sender process on
/// CPU 1 publishes and notifies.
fn raw_event_chunk(
    cfg: &Config,
    ns: &str,
    n: usize,
    pace_us: u64,
    poll_us: u64,
    into: &mut Histogram<u64>,
) -> Result<(), String> {
    pin(0);
    let prefix = cfg.global.prefix.to_string();
    let node = ipc::node(cfg, "bench-listener").map_err(|e| e.to_string())?;
    let f = open::<RawBig>(&node, ns, "raw-event", 4)?;
    let s: Sub<RawBig> = f.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
    let ev = ipc::open_event(&node, ns, ipc::event::INGEST_WAKE).map_err(|e| e.to_string())?;
    let listener = ev.listener_builder().create().map_err(|e| format!("{e:?}"))?;
    let tx = peer(&["send-raw-event", ns, &prefix, &n.to_string(), &pace_us.to_string()])?;
    let poll_ns = poll_us * 1000;
    let started = Instant::now();
    let mut sink = 0u64;
    let mut k = 0usize;
    'outer: loop {
        while let Ok(Some(x)) = s.receive() {
            let b = x.payload();
            sink = sink.wrapping_add(b.read());
            let end = rt::now_ns();
            if b.seq() == u64::MAX {
                break 'outer;
            }
            k += 1;
            if k > 20 {
                let _ = into.record(end.saturating_sub(b.stamp()).max(1));
            }
        }
        // As the ingest thread waits: ppoll on the listener's descriptor, then consume.
        if rt::wait_readable(listener.file_descriptor(), poll_ns) {
            let _ = listener.try_wait(|_| {});
        }
        if started.elapsed() > Duration::from_secs(120) {
            return Err("raw event receiver timed out".into());
        }
    }
    std::hint::black_box(sink);
    finish(tx).map(|_| ())
}

/// The ingest rows: the ingest thread woken by the sender's notification and polling only
/// (the previous behaviour, and the fallback for a sender that does not notify), against raw
/// iceoryx2 with the notification, in turns.
fn ingest_rows(joints: usize, n_ctrl: usize, n: usize, pace_us: u64, poll_us: u64) -> Result<Vec<IngestRow>, String> {
    let ns = format!("benching{}", std::process::id());
    let cfg = bench_config("i")?;
    let chunks = 4;
    let per = n / chunks;
    let mut raw = hist();
    let mut woken = (hist(), 0, 0);
    let mut polled = (hist(), 0, 0);
    for _ in 0..chunks {
        raw_event_chunk(&cfg, &ns, per, pace_us, poll_us, &mut raw)?;
        for (notify, into) in [(true, &mut woken), (false, &mut polled)] {
            let r = ingest_chunk(&cfg, &ns, joints, n_ctrl, per, pace_us, notify, poll_us)?;
            into.0.add(&r.delivery).map_err(|e| e.to_string())?;
            into.1 += r.woken;
            into.2 += r.polled;
        }
    }
    let raw = stats(&raw);
    let row = |case: String, h: &(Histogram<u64>, u64, u64)| {
        let ours = stats(&h.0);
        IngestRow {
            case,
            ratio: [ours.p50_us / raw.p50_us.max(1e-9), ours.p99_us / raw.p99_us.max(1e-9)],
            ours,
            woken: h.1,
            polled: h.2,
            raw: raw.clone(),
        }
    };
    Ok(vec![
        row(format!("{joints} joints × {n_ctrl} cp, woken by the planner's notification"), &woken),
        row(format!("{joints} joints × {n_ctrl} cp, no notification: polls every {poll_us} µs (before)"), &polled),
    ])
}

/// Unstamped trajectories a sender of the ingest rows sends first.
const INGEST_WARMUP: usize = 20;

/// The sender of [`ingest_chunk`] (a peer process): `n` trajectories on the cell's
/// trajectory service, every `pace_us`, from CPU 1, notifying or not.
fn send_ingest(cfg: &Config, ns: &str, joints: usize, n_ctrl: usize, n: usize, pace_us: u64, notify: bool) -> Result<(), String> {
    send_paced(cfg, ns, Kind::Fused, n + INGEST_WARMUP, joints, n_ctrl, pace_us, 1, notify, INGEST_WARMUP).map(|_| ())
}

/// The sender of [`raw_event_chunk`] (a peer process).
fn send_raw_event(cfg: &Config, ns: &str, n: usize, pace_us: u64) -> Result<(), String> {
    pin(1);
    let node = ipc::node(cfg, "bench-notifier").map_err(|e| e.to_string())?;
    let f = open::<RawBig>(&node, ns, "raw-event", 4)?;
    let p = f.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
    let wake = ipc::ingest_notifier(&node, ns).map_err(|e| e.to_string())?;
    wait_for(&|| f.dynamic_config().number_of_subscribers(), "listener")?;
    for i in 0..=n as u64 {
        let mut s = p.loan().map_err(|e| format!("{e:?}"))?;
        let t0 = rt::now_ns();
        let b = s.payload_mut();
        b.fill(if i == n as u64 { u64::MAX } else { i });
        b.set_stamp(t0);
        s.send().map_err(|e| format!("{e:?}"))?;
        let _ = wake.notify();
        std::thread::sleep(Duration::from_micros(pace_us));
    }
    Ok(())
}

/// The hidden `latency-peer` entry: `pong-small NS PREFIX`, `pong-big NS PREFIX`,
/// `receive KIND NS PREFIX JOINTS` (prints what it received as JSON on stdout),
/// `send-ingest NS PREFIX JOINTS NCTRL N PACE_US notify|poll`, `send-raw-event NS PREFIX N
/// PACE_US`, `hog SECONDS`.
pub fn peer_main(args: &[String]) -> Result<(), String> {
    let a = |i: usize| args.get(i).cloned().ok_or_else(|| format!("latency-peer: missing argument {i}"));
    let num = |i: usize| -> Result<u64, String> { a(i)?.parse().map_err(|e| format!("latency-peer: argument {i}: {e}")) };
    let cfg_with = |prefix: String| -> Result<Config, String> {
        let mut cfg = bench_config("")?;
        cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| format!("{e:?}"))?;
        Ok(cfg)
    };
    match a(0)?.as_str() {
        "pong-small" | "pong-big" => {
            let cfg = cfg_with(a(2)?)?;
            if a(0)? == "pong-small" { pong::<RawSmall>(&cfg, &a(1)?) } else { pong::<RawBig>(&cfg, &a(1)?) }
        }
        "receive" => {
            let cfg = cfg_with(a(3)?)?;
            let r = receive_paced(&cfg, &a(2)?, Kind::parse(&a(1)?)?, num(4)? as usize, 1)?;
            println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            Ok(())
        }
        "send-ingest" => {
            let cfg = cfg_with(a(2)?)?;
            send_ingest(&cfg, &a(1)?, num(3)? as usize, num(4)? as usize, num(5)? as usize, num(6)?, a(7)? == "notify")
        }
        "send-raw-event" => {
            let cfg = cfg_with(a(2)?)?;
            send_raw_event(&cfg, &a(1)?, num(3)? as usize, num(4)?)
        }
        "hog" => {
            pin(0);
            let secs: f64 = a(1)?.parse().map_err(|e| format!("{e}"))?;
            let t = Instant::now();
            let mut x = 0u64;
            while t.elapsed().as_secs_f64() < secs {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            }
            std::hint::black_box(x);
            Ok(())
        }
        o => Err(format!("latency-peer: unknown mode {o}")),
    }
}

fn peer(args: &[&str]) -> Result<std::process::Child, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    Command::new(exe)
        .arg("latency-peer")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| e.to_string())
}

fn finish(mut c: std::process::Child) -> Result<String, String> {
    let mut out = String::new();
    c.stdout.take().ok_or("a latency peer has no stdout")?.read_to_string(&mut out).map_err(|e| e.to_string())?;
    let st = c.wait().map_err(|e| e.to_string())?;
    if !st.success() {
        return Err(format!("a latency peer failed ({st})"));
    }
    Ok(out)
}

/// A row of the loop-timing table.
#[derive(Debug, Clone, Serialize)]
pub struct LoopRow {
    /// Rate (Hz).
    pub rate_hz: f64,
    /// "idle" or "hog on the other core".
    pub load: String,
    /// Bare clock_nanosleep loop: lateness.
    pub bare_lateness: Stats,
    /// Bare loop: period error.
    pub bare_period_error: Stats,
    /// The executor's loop: lateness.
    pub exec_lateness: Stats,
    /// The executor's loop: period error.
    pub exec_period_error: Stats,
    /// The executor's compute per cycle.
    pub exec_compute: Stats,
    /// exec / bare, lateness p50 and p99.
    pub ratio_lateness: [f64; 2],
    /// What the OS granted.
    pub granted: String,
}

fn bare_loop(rate_hz: f64, secs: f64, req: &RtRequest) -> (Histogram<u64>, Histogram<u64>, String) {
    let granted = rt::prepare_thread(req).to_string();
    let period = (1e9 / rate_hz) as u64;
    let mut tl = executor::timing::Timeline::new(period, rt::now_ns() + period);
    let (mut late, mut perr) = (hist(), hist());
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        rt::sleep_until(tl.next_deadline_ns(), 0);
        let w = tl.advance(rt::now_ns());
        let _ = late.record(w.lateness_ns.max(1));
        let _ = perr.record((w.period_ns as i64 - period as i64).unsigned_abs().max(1));
    }
    (late, perr, granted)
}

fn loop_row(rate_hz: f64, hog: bool, secs: f64, cfg: &executor::config::ExecutorConfig) -> Result<LoopRow, String> {
    let hog_child = if hog { Some(peer(&["hog", &(2.0 * secs + 10.0).to_string()])?) } else { None };
    std::thread::sleep(Duration::from_millis(100));
    // The bare loop and the executor take turns in short chunks, so that both see the same
    // host (this VM loses the CPU in bursts; back-to-back runs would see different weather).
    let chunks = (secs / 1.0).round().max(2.0) as usize;
    let chunk_s = secs / chunks as f64;
    let req = cfg.rt_request();
    let (mut bl, mut bp, mut el, mut ep, mut ec) = (hist(), hist(), hist(), hist(), hist());
    let mut granted = String::new();
    for k in 0..chunks {
        // Bare loop on the loop's own thread settings, in a thread of its own.
        let (l, p, g) = std::thread::spawn(move || bare_loop(rate_hz, chunk_s, &req)).join().map_err(|_| "bare loop panicked")?;
        bl.add(&l).map_err(|e| e.to_string())?;
        bp.add(&p).map_err(|e| e.to_string())?;
        granted = g;
        // The executor's loop: the real daemon, simulator attached, no traffic.
        let mut c = cfg.clone();
        c.loop_.rate_hz = rate_hz;
        c.telemetry.status_line = false;
        let ns = format!("benchloop{}x{k}", std::process::id());
        let report = executor::daemon::run(executor::daemon::DaemonOptions {
            cell: shared::embedded::FileRef::default_cell(),
            config: c,
            ipc: shared::embedded::FileRef::default_ipc(),
            namespace: Some(ns),
            run_for_s: Some(chunk_s),
            ingest_poll_us: 1000,
            stop: None,
        })
        .map_err(|e| e.to_string())?;
        el.add(&report.timing.lateness).map_err(|e| e.to_string())?;
        ep.add(&report.timing.period_error).map_err(|e| e.to_string())?;
        ec.add(&report.timing.compute).map_err(|e| e.to_string())?;
    }
    if let Some(h) = hog_child {
        let mut h = h;
        let _ = h.kill();
        let _ = h.wait();
    }
    let (bl, bp) = (stats(&bl), stats(&bp));
    let (el, ep) = (stats(&el), stats(&ep));
    Ok(LoopRow {
        rate_hz,
        load: if hog { "hog on the other core".into() } else { "idle".into() },
        ratio_lateness: [el.p50_us / bl.p50_us.max(1e-9), el.p99_us / bl.p99_us.max(1e-9)],
        bare_lateness: bl,
        bare_period_error: bp,
        exec_lateness: el,
        exec_period_error: ep,
        exec_compute: stats(&ec),
        granted,
    })
}

/// A row of the compute table.
#[derive(Debug, Clone, Serialize)]
pub struct ComputeRow {
    /// Cell.
    pub cell: String,
    /// Joints.
    pub dof: usize,
    /// Driver interface simulated.
    pub driver: String,
    /// Time per cycle: driver read + controller step + driver write (µs).
    pub cycle: Stats,
}

fn compute_row(cell_file: &str, mode: executor::driver::sim::SimMode, cycles: usize) -> Result<ComputeRow, String> {
    use crossbeam_queue::ArrayQueue;
    use executor::control::{ImpedanceLaw, LawConfig};
    use executor::controller::{Controller, Event, Inbound};
    use executor::driver::RobotDriver;
    use executor::driver::sim::{SimConfig, SimDriver};
    use executor::interpolator::{Interpolator, StartTolerances};
    use executor::safety::{SafetyConfig, Supervisor};

    let cell = shared::config::Cell::load(&shared::embedded::FileRef {
        source: shared::embedded::Source::Embedded,
        path: cell_file.into(),
    })
    .map_err(|e| e.to_string())?;
    let n = cell.ensemble.dof();
    let q0 = cell.home.clone();
    let mut sim = SimDriver::new(cell.ensemble.clone(), cell.tool, cell.part, &q0, SimConfig { mode, ..SimConfig::default() })
        .map_err(|e| e.to_string())?;
    let mut meas = sim.activate().map_err(|e| e.to_string())?;
    let interp = Interpolator::new(&q0, cell.ensemble.limits(), StartTolerances { position: 1e-3, velocity: 1e-2 }, 2.0);
    let law = ImpedanceLaw::new(LawConfig::default(), sim.info().capabilities, cell.ensemble.clone(), cell.tool, cell.part);
    let mut ctrl = Controller::new(interp, law, Supervisor::new(SafetyConfig::default()), &q0, 512);
    let (inbox, events, returns) =
        (ArrayQueue::<Inbound>::new(8), ArrayQueue::<Event>::new(64), ArrayQueue::<Box<Prepared>>::new(8));
    // A slow sweep of every joint around home, with the impedance on (the admittance and the
    // contact model both compute kinematics every cycle).
    let m = 12;
    let ctrl_pts: Vec<f64> = (0..m)
        .flat_map(|i| q0.iter().map(move |q| q + 0.1 * (i as f64 * 0.6).sin() * if i == 0 || i == m - 1 { 0.0 } else { 1.0 }))
        .collect();
    let sp = BSpline::new(3, n, BSpline::uniform_knots(3, m), ctrl_pts).map_err(|e| e.to_string())?;
    let names: Vec<&str> = cell.ensemble.joint_names().iter().map(|s| s.as_str()).collect();
    let mut msg = Trajectory::boxed();
    msg.fill(
        &sp,
        &names,
        TimeScaling::new(TimeProfile::Quintic, cycles as f64 * 1e-3).map_err(|e| e.to_string())?,
        StartPolicy::Now,
    )
    .map_err(|e| e.to_string())?;
    msg.header.trajectory_id = 1;
    let mut p = Box::new(Prepared::with_capacity(64));
    p.load(&msg, cell.ensemble.joint_names()).map_err(|e| format!("{e:?}"))?;
    let _ = inbox.push(Inbound::Params(shared::msg::ProcessParams::default()));
    let _ = inbox.push(Inbound::Trajectory(p, 0.0));
    let mut h = hist();
    for k in 0..cycles {
        let t = k as f64 * 1e-3;
        let wake = executor::timing::Wake { deadline_ns: 0, lateness_ns: 0, period_ns: 1_000_000, missed: 0 };
        let a = rt::now_ns();
        let _ = sim.read(t, &mut meas);
        let cmd = *ctrl.step(t, 1e-3, &wake, &meas, &inbox, &events, &returns);
        let _ = sim.write(t, &cmd);
        let b = rt::now_ns();
        if k > 100 {
            let _ = h.record((b - a).max(1));
        }
        while events.pop().is_some() {}
    }
    Ok(ComputeRow {
        cell: cell.config.name.clone(),
        dof: n,
        driver: match mode {
            executor::driver::sim::SimMode::Position => "position (admittance)".into(),
            executor::driver::sim::SimMode::Torque => "torque".into(),
        },
        cycle: stats(&h),
    })
}

/// Memory of a run with both daemons.
#[derive(Debug, Clone, Serialize)]
pub struct MemoryRow {
    /// Peak resident set of the executor daemon (MiB).
    pub executor_peak_rss_mib: f64,
    /// Peak resident set of the planner daemon executing a job (MiB).
    pub planner_peak_rss_mib: f64,
    /// Shared memory the cell's services use (MiB, files in /dev/shm).
    pub shared_memory_mib: f64,
}

fn shm_bytes(prefix: &str) -> u64 {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

fn memory_row() -> Result<MemoryRow, String> {
    let dir = std::env::temp_dir().join(format!("fcmem{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    shared::embedded::materialize(&dir).map_err(|e| e.to_string())?;
    let prefix = format!("fcmem{}_", std::process::id());
    let ipc = dir.join("configs/iceoryx2.toml");
    std::fs::write(&ipc, format!("[global]\nprefix = \"{prefix}\"\n")).map_err(|e| e.to_string())?;
    let job = dir.join("configs/default_job.toml");
    let text = std::fs::read_to_string(&job).map_err(|e| e.to_string())?;
    std::fs::write(
        &job,
        text.replace("width_m = 0.10", "width_m = 0.06")
            .replace("passes = 5", "passes = 2")
            .replace("height_m = 0.14", "height_m = 0.02"),
    )
    .map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let ns = format!("benchmem{}", std::process::id());
    // Both daemons are this binary's (`lab __executor`, `lab __planner`): the same code as
    // the `executor` and `planner` binaries, with the lab's few extra pages of code.
    let mut ex = Command::new(&exe)
        .args(["__executor", "--namespace", &ns, "--no-status", "--ipc-config", ipc.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_millis(1500));
    let mut pl = Command::new(&exe)
        .args([
            "__planner",
            "run",
            job.to_str().unwrap(),
            "--no-spawn",
            "--quiet",
            "--namespace",
            &ns,
            "--ipc-config",
            ipc.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    let (mut ex_hwm, mut pl_hwm, mut shm) = (0u64, 0u64, 0u64);
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(30) {
        ex_hwm = ex_hwm.max(shared::host::peak_rss_kib(ex.id()).unwrap_or(0));
        shm = shm.max(shm_bytes(&prefix));
        pl_hwm = pl_hwm.max(shared::host::peak_rss_kib(pl.id()).unwrap_or(0));
        if let Ok(Some(_)) = pl.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = Command::new("kill").arg("-TERM").arg(ex.id().to_string()).status();
    let _ = ex.wait();
    let _ = std::fs::remove_dir_all(&dir);
    Ok(MemoryRow {
        executor_peak_rss_mib: ex_hwm as f64 / 1024.0,
        planner_peak_rss_mib: pl_hwm as f64 / 1024.0,
        shared_memory_mib: shm as f64 / 1048576.0,
    })
}

/// Everything the suite measured.
#[derive(Debug, Clone, Serialize)]
pub struct SuiteReport {
    /// When (UTC, from the system clock).
    pub date: String,
    /// Machine description.
    pub machine: String,
    /// The 1-minute load average at the start and the end (other work on the machine).
    pub load: String,
    /// Link rows.
    pub link: Vec<LinkRow>,
    /// Ingest-thread rows.
    pub ingest: Vec<IngestRow>,
    /// Loop timing rows.
    pub loop_timing: Vec<LoopRow>,
    /// Compute rows.
    pub compute: Vec<ComputeRow>,
    /// Memory.
    pub memory: Option<MemoryRow>,
}

/// Suite settings.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Output folder.
    pub out: std::path::PathBuf,
    /// Fewer samples and shorter loops (for tests).
    pub quick: bool,
}

/// The 1-minute load average (`/proc/loadavg`), or "?".
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|t| t.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

fn date() -> String {
    Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Removes what the suite's private iceoryx2 prefixes leave in /dev/shm (iceoryx2 keeps a
/// management segment per prefix after the last node is gone), also on an early error.
struct ShmCleanup([String; 2]);

impl Drop for ShmCleanup {
    fn drop(&mut self) {
        let Ok(dir) = std::fs::read_dir("/dev/shm") else { return };
        for e in dir.filter_map(Result::ok) {
            let name = e.file_name().to_string_lossy().into_owned();
            if self.0.iter().any(|p| name.starts_with(p.as_str())) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Runs the suite and writes `latency.json`, `latency.md` and `latency.svg` into `out`.
pub fn run_suite(o: &SuiteOptions) -> Result<SuiteReport, String> {
    let pid = std::process::id();
    let _cleanup = ShmCleanup([format!("fcbench{pid}"), format!("fcmem{pid}_")]);
    let n = if o.quick { 600 } else { 5000 };
    let secs = if o.quick { 1.0 } else { 5.0 };
    let say = |s: &str| eprintln!("latency: {s}");
    let load_before = loadavg();
    let mut link = Vec::new();
    say("link: 48 B heartbeat vs raw 64 B (ping-pong, then paced one way in turns)");
    link.extend(link_rows(&[("heartbeat (48 B; raw 64 B)", Kind::Heartbeat)], 0, 0, n, 300)?);
    for (joints, n_ctrl, what, k) in [(13, 85, "the default raster", n / 2), (21, 400, "near capacity", n / 4)] {
        say(&format!("link: trajectory {joints} joints × {n_ctrl} control points ({what}) vs raw of the same size"));
        link.extend(link_rows(
            &[
                (&format!("trajectory {joints} × {n_ctrl} ({what}), checks as separate passes"), Kind::Separate),
                (&format!("trajectory {joints} × {n_ctrl} ({what}), checks in one pass (ingest)"), Kind::Fused),
            ],
            joints,
            n_ctrl,
            k,
            700,
        )?);
    }
    say("ingest: the executor's ingest thread, woken by notification and by polling, vs raw iceoryx2 with a listener");
    let ingest = ingest_rows(13, 85, n / 2, 700, 200)?;
    let cfg = executor::config::ExecutorConfig::default();
    let mut loop_timing = Vec::new();
    for rate in [1000.0, 4000.0] {
        for hog in [false, true] {
            say(&format!("loop: {rate} Hz, {}", if hog { "hog on the other core" } else { "idle" }));
            loop_timing.push(loop_row(rate, hog, secs, &cfg)?);
        }
    }
    let cycles = if o.quick { 5_000 } else { 30_000 };
    let mut compute = Vec::new();
    for cell in ["configs/cells/iiwa_single.toml", "configs/cell.toml", "configs/cells/iiwa_pair.toml"] {
        for mode in [executor::driver::sim::SimMode::Position, executor::driver::sim::SimMode::Torque] {
            say(&format!("compute: {cell} {mode:?}"));
            compute.push(compute_row(cell, mode, cycles)?);
        }
    }
    say("memory: both daemons running a short job");
    let memory = memory_row().ok();
    let load = format!("1-minute load average {load_before} at the start, {} at the end", loadavg());
    let report = SuiteReport { date: date(), machine: shared::host::machine(), load, link, ingest, loop_timing, compute, memory };
    std::fs::create_dir_all(&o.out).map_err(|e| format!("{}: {e}", o.out.display()))?;
    std::fs::write(o.out.join("latency.json"), serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    std::fs::write(o.out.join("latency.md"), markdown(&report)).map_err(|e| e.to_string())?;
    std::fs::write(o.out.join("latency.svg"), svg(&report)).map_err(|e| e.to_string())?;
    Ok(report)
}

/// The report as markdown tables.
pub fn markdown(r: &SuiteReport) -> String {
    let mut s = format!("# Latency suite — {} — {}\n\n", r.date, r.machine);
    s += &format!("{}\n\n", r.load);
    s += "## Link: one way, planner → executor (µs)\n\nStamped at the start of the fill, paced, receiver busy-polling on the other core; raw = iceoryx2 payload of the same size written and read in full, the same way, same run. Ping-pong = back-to-back RTT/2 (samples only while both sides run). Calm = samples where neither side lost the CPU.\n\n| case | ours p50 | p99 | calm p99 | raw p50 | p99 | calm p99 | ratio p50 / p99 | ping-pong p50 / p99 | ratio to ping-pong p50 / p99 | disturbed ours / raw | receiver run delay ours / raw | stages p50 |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for l in &r.link {
        s += &format!(
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | **{:.2} / {:.2}** | {:.2} / {:.2} | {:.2} / {:.2} | {:.1} / {:.1} % | {:.1} / {:.1} % | {:.2} / {:.2} / {:.2} |\n",
            l.case,
            l.ours.p50_us,
            l.ours.p99_us,
            l.ours_calm.p99_us,
            l.raw.p50_us,
            l.raw.p99_us,
            l.raw_calm.p99_us,
            l.ratio[0],
            l.ratio[1],
            l.pingpong.p50_us,
            l.pingpong.p99_us,
            l.ratio_pingpong[0],
            l.ratio_pingpong[1],
            l.disturbed_pct[0],
            l.disturbed_pct[1],
            l.run_delay_pct[0],
            l.run_delay_pct[1],
            l.stages_us[0],
            l.stages_us[1],
            l.stages_us[2]
        );
    }
    s += "\nStages: validate / install / limits for separate passes; the whole one-pass check for ingest's.\n";
    s += "\n## The ingest thread (µs): stamp to trajectory handed to the loop\n\n| case | ours p50 | p99 | raw (listener, same timeout) p50 | p99 | ratio p50 / p99 | waits woken / timed out |\n|---|---|---|---|---|---|---|\n";
    for l in &r.ingest {
        s += &format!(
            "| {} | {:.1} | {:.1} | {:.1} | {:.1} | **{:.2} / {:.2}** | {} / {} |\n",
            l.case, l.ours.p50_us, l.ours.p99_us, l.raw.p50_us, l.raw.p99_us, l.ratio[0], l.ratio[1], l.woken, l.polled
        );
    }
    s += "\n## Loop wake-up lateness and period error (µs)\n\n| rate | load | bare p50 | bare p99 | executor p50 | executor p99 | ratio p50 / p99 | period error bare p50 / executor p50 | compute p50 / p99 |\n|---|---|---|---|---|---|---|---|---|\n";
    for l in &r.loop_timing {
        s += &format!(
            "| {} Hz | {} | {:.1} | {:.1} | {:.1} | {:.1} | **{:.2} / {:.2}** | {:.1} / {:.1} | {:.1} / {:.1} |\n",
            l.rate_hz,
            l.load,
            l.bare_lateness.p50_us,
            l.bare_lateness.p99_us,
            l.exec_lateness.p50_us,
            l.exec_lateness.p99_us,
            l.ratio_lateness[0],
            l.ratio_lateness[1],
            l.bare_period_error.p50_us,
            l.exec_period_error.p50_us,
            l.exec_compute.p50_us,
            l.exec_compute.p99_us
        );
    }
    if let Some(g) = r.loop_timing.first() {
        s += &format!("\nGranted: {}\n", g.granted);
    }
    s += "\n## Compute per cycle: driver read + controller step + driver write (µs)\n\n| cell | DOF | driver | p50 | p99 | max |\n|---|---|---|---|---|---|\n";
    for c in &r.compute {
        s += &format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.1} |\n",
            c.cell, c.dof, c.driver, c.cycle.p50_us, c.cycle.p99_us, c.cycle.max_us
        );
    }
    if let Some(m) = &r.memory {
        s += &format!(
            "\n## Memory\n\n| executor peak RSS | planner peak RSS | shared memory |\n|---|---|---|\n| {:.1} MiB | {:.1} MiB | {:.1} MiB |\n",
            m.executor_peak_rss_mib, m.planner_peak_rss_mib, m.shared_memory_mib
        );
    }
    s
}

/// One histogram in a panel: label, colour, data.
type Series<'a> = (&'a str, &'a str, &'a Stats);

/// Histograms as an SVG: one panel per link case and per loop case, log-scaled time axis.
pub fn svg(r: &SuiteReport) -> String {
    let mut panels: Vec<(String, Vec<Series<'_>>)> = Vec::new();
    for l in &r.link {
        panels.push((
            format!("link: {}", l.case),
            vec![
                ("ours", "#d62728", &l.ours),
                ("raw iceoryx2, paced", "#1f77b4", &l.raw),
                ("raw ping-pong", "#7f7f7f", &l.pingpong),
            ],
        ));
    }
    for l in &r.ingest {
        panels.push((format!("ingest: {}", l.case), vec![("ours", "#d62728", &l.ours), ("raw, listener", "#1f77b4", &l.raw)]));
    }
    for l in &r.loop_timing {
        panels.push((
            format!("wake-up lateness {} Hz, {}", l.rate_hz, l.load),
            vec![("executor", "#d62728", &l.exec_lateness), ("bare loop", "#1f77b4", &l.bare_lateness)],
        ));
    }
    let (w, ph) = (760.0, 170.0);
    let h = ph * panels.len() as f64 + 20.0;
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='11'>\n<rect width='100%' height='100%' fill='white'/>\n"
    );
    let (x0, x1) = (60.0, w - 20.0);
    let lx = |us: f64| x0 + (us.max(0.1).log10() + 1.0) / 6.0 * (x1 - x0); // 0.1 µs .. 100 ms
    for (k, (title, series)) in panels.iter().enumerate() {
        let top = 20.0 + k as f64 * ph;
        let (y0, y1) = (top + ph - 30.0, top + 20.0);
        s += &format!("<text x='{x0}' y='{}' font-weight='bold'>{title}</text>\n", top + 12.0);
        s += &format!("<line x1='{x0}' y1='{y0}' x2='{x1}' y2='{y0}' stroke='black'/>\n");
        for e in 0..=6 {
            let us = 10f64.powi(e - 1);
            let x = lx(us);
            let label = if us < 1.0 {
                "0.1 µs".to_string()
            } else if us < 1000.0 {
                format!("{us:.0} µs")
            } else {
                format!("{:.0} ms", us / 1000.0)
            };
            s += &format!(
                "<line x1='{x}' y1='{y0}' x2='{x}' y2='{}' stroke='#ccc'/><text x='{}' y='{}'>{label}</text>\n",
                y1,
                x - 12.0,
                y0 + 13.0
            );
        }
        for (i, (name, color, st)) in series.iter().enumerate() {
            let peak = st.bins.iter().map(|b| b.1).max().unwrap_or(1).max(1) as f64;
            let mut d = String::new();
            let mut prev_edge = 0.1;
            for (edge, c) in &st.bins {
                let y = y0 - (*c as f64 / peak) * (y0 - y1);
                d +=
                    &format!("{}{:.1},{:.1} L{:.1},{:.1} ", if d.is_empty() { "M" } else { "L" }, lx(prev_edge), y, lx(*edge), y);
                prev_edge = *edge;
            }
            s += &format!("<path d='{d}' fill='none' stroke='{color}' stroke-width='1.5'/>\n");
            s += &format!(
                "<text x='{}' y='{}' fill='{color}'>{name}: p50 {:.2} µs, p99 {:.2} µs</text>\n",
                x1 - 250.0,
                y1 + 12.0 * i as f64,
                st.p50_us,
                st.p99_us
            );
        }
    }
    s += "</svg>\n";
    s
}
