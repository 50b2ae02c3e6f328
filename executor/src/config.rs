//! Executor settings from TOML (`configs/executor.toml`, embedded as the default). Unknown
//! keys are errors naming the key; omitted keys take the defaults of the shipped file.

use serde::Deserialize;
use shared::embedded::FileRef;

use crate::driver::sim::{ContactConfig, SimConfig, SimMode};
use crate::interpolator::{DEFAULT_QUEUE_DEPTH, MAX_QUEUE_DEPTH};
use crate::rt::RtRequest;
use crate::safety::{SafetyConfig, StalePolicy};

/// `[loop]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopSection {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Busy-wait before each deadline (µs).
    pub spin_us: f64,
    /// SCHED_FIFO priority (0: do not ask).
    pub fifo_priority: i32,
    /// CPU to pin to (-1: do not pin).
    pub cpu: i64,
    /// mlockall.
    pub lock_memory: bool,
    /// Timer slack (ns, 0: leave).
    pub timer_slack_ns: u64,
}

impl Default for LoopSection {
    fn default() -> Self {
        LoopSection { rate_hz: 1000.0, spin_us: 0.0, fifo_priority: 80, cpu: 1, lock_memory: true, timer_slack_ns: 1000 }
    }
}

/// `[start]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSection {
    /// Start position tolerance.
    pub position_tolerance: f64,
    /// Queued start velocity tolerance.
    pub velocity_tolerance: f64,
    /// Controlled stop deceleration.
    pub stop_deceleration: f64,
    /// Moves that may wait behind the running one (1..=[`MAX_QUEUE_DEPTH`]; every buffer for
    /// them is allocated at start-up).
    pub queue_depth: usize,
}

impl Default for StartSection {
    fn default() -> Self {
        StartSection {
            position_tolerance: 0.002,
            velocity_tolerance: 0.01,
            stop_deceleration: 2.0,
            queue_depth: DEFAULT_QUEUE_DEPTH,
        }
    }
}

/// `[safety]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// See [`SafetyConfig`].
    pub path_tolerance: f64,
    /// See [`SafetyConfig`].
    pub goal_tolerance: f64,
    /// See [`SafetyConfig`].
    pub goal_settle_s: f64,
    /// See [`SafetyConfig`].
    pub force_limit_n: f64,
    /// See [`SafetyConfig`].
    pub heartbeat_timeout_s: f64,
    /// "finish" or "stop".
    pub stale_policy: String,
    /// See [`SafetyConfig`].
    pub overrun_max: u64,
    /// See [`SafetyConfig`].
    pub overrun_window: u64,
}

impl Default for SafetySection {
    fn default() -> Self {
        let d = SafetyConfig::default();
        SafetySection {
            path_tolerance: d.path_tolerance,
            goal_tolerance: d.goal_tolerance,
            goal_settle_s: d.goal_settle_s,
            force_limit_n: d.force_limit_n,
            heartbeat_timeout_s: d.heartbeat_timeout_s,
            stale_policy: "stop".into(),
            overrun_max: d.overrun_max,
            overrun_window: d.overrun_window,
        }
    }
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// "position" or "torque".
    pub mode: String,
    /// Servo bandwidth (Hz).
    pub bandwidth_hz: f64,
    /// Noise seed.
    pub seed: u64,
    /// Force sensor noise (N).
    pub wrench_noise_n: f64,
    /// Contact stiffness (N/m).
    pub contact_stiffness_n_per_m: f64,
    /// Contact damping (N·s/m).
    pub contact_damping: f64,
    /// Friction coefficient.
    pub friction: f64,
    /// Registration error, translation (m).
    pub registration_xyz_m: [f64; 3],
    /// Registration error, rotation (rad).
    pub registration_rpy: [f64; 3],
    /// Simulated time runs this many times faster than the wall clock (1: real time). The
    /// loop then keeps a virtual clock: every cycle advances it by exactly one period (the
    /// controller and the simulator see the configured rate), the loop sleeps until the
    /// scaled wall deadline and never skips a cycle, and timeouts measured in loop time
    /// (planner heartbeats) are scaled to stay the same in wall time. For running trials of
    /// the simulated process faster than real time; refused for real drivers.
    pub speedup: f64,
    /// The process simulated on patches of the part: "none", "sanding" or "scrubbing"
    /// (crate::patches): trials run on a fresh patch each and are measured afterwards.
    pub process: String,
    /// Where the patch frame's origin sits on the part (nominal part frame, x and y, m).
    /// Default: the patch centred on the part frame's origin — sanding [−0.012, 0] (its
    /// frame starts at the strokes' start), scrubbing [0, 0] (its frame is the stain's centre).
    pub process_origin_xy_m: Option<[f64; 2]>,
    /// Seed of the first patch (the k-th patch gets seed + k).
    pub process_seed: u64,
}

impl Default for SimSection {
    fn default() -> Self {
        SimSection {
            mode: "position".into(),
            bandwidth_hz: 25.0,
            seed: 1,
            wrench_noise_n: 0.05,
            contact_stiffness_n_per_m: 10_000.0,
            contact_damping: 80.0,
            friction: 0.3,
            registration_xyz_m: [0.0, 0.0, 0.0005],
            registration_rpy: [0.0; 3],
            speedup: 1.0,
            process: "none".into(),
            process_origin_xy_m: None,
            process_seed: 1,
        }
    }
}

/// `[telemetry]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetrySection {
    /// Publish RobotState every N cycles.
    pub state_every: u64,
    /// Live status line on a terminal.
    pub status_line: bool,
}

impl Default for TelemetrySection {
    fn default() -> Self {
        TelemetrySection { state_every: 10, status_line: true }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: LoopSection,
    /// `[start]`.
    pub start: StartSection,
    /// `[safety]`.
    pub safety: SafetySection,
    /// `[driver]`.
    pub driver: DriverSection,
    /// `[sim]`.
    pub sim: SimSection,
    /// `[telemetry]`.
    pub telemetry: TelemetrySection,
}

/// `[driver]`: which [`crate::driver::RobotDriver`] the daemon runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverSection {
    /// One of [`DRIVER_KINDS`].
    pub kind: String,
}

impl Default for DriverSection {
    fn default() -> Self {
        DriverSection { kind: "sim".into() }
    }
}

/// The drivers this build can run (docs/DRIVERS.md: how to add one).
pub const DRIVER_KINDS: &[&str] = &["sim"];

fn positive(field: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{field} = {v} must be positive")) }
}

impl ExecutorConfig {
    /// Reads and checks a settings file (or the embedded default).
    pub fn load(file: &FileRef) -> Result<ExecutorConfig, String> {
        let text = file.read()?;
        let cfg: ExecutorConfig =
            toml::from_str(&text).map_err(|e| format!("{}: {}", file.display(), e.to_string().trim_end()))?;
        cfg.check().map_err(|e| format!("{}: {e}", file.display()))?;
        Ok(cfg)
    }

    /// Range checks, naming the field.
    pub fn check(&self) -> Result<(), String> {
        if !DRIVER_KINDS.contains(&self.driver.kind.as_str()) {
            return Err(format!(
                "driver.kind = '{}' is not a driver of this build (one of: {})",
                self.driver.kind,
                DRIVER_KINDS.join(", ")
            ));
        }
        positive("loop.rate_hz", self.loop_.rate_hz)?;
        if self.loop_.rate_hz > 20_000.0 {
            return Err(format!("loop.rate_hz = {} is above 20 kHz", self.loop_.rate_hz));
        }
        if !(self.loop_.spin_us >= 0.0 && self.loop_.spin_us * 1e-6 < 1.0 / self.loop_.rate_hz) {
            return Err(format!("loop.spin_us = {} must be within [0, period)", self.loop_.spin_us));
        }
        if !(0..=99).contains(&self.loop_.fifo_priority) {
            return Err(format!("loop.fifo_priority = {} must be 0..=99", self.loop_.fifo_priority));
        }
        positive("start.position_tolerance", self.start.position_tolerance)?;
        positive("start.velocity_tolerance", self.start.velocity_tolerance)?;
        positive("start.stop_deceleration", self.start.stop_deceleration)?;
        if !(1..=MAX_QUEUE_DEPTH).contains(&self.start.queue_depth) {
            return Err(format!(
                "start.queue_depth = {} must be within 1..={MAX_QUEUE_DEPTH} (the executor's queue and trajectory buffers are fixed at start-up for at most {MAX_QUEUE_DEPTH} waiting moves)",
                self.start.queue_depth
            ));
        }
        positive("safety.path_tolerance", self.safety.path_tolerance)?;
        positive("safety.goal_tolerance", self.safety.goal_tolerance)?;
        positive("safety.force_limit_n", self.safety.force_limit_n)?;
        positive("safety.heartbeat_timeout_s", self.safety.heartbeat_timeout_s)?;
        self.stale_policy()?;
        self.sim_mode()?;
        positive("sim.bandwidth_hz", self.sim.bandwidth_hz)?;
        positive("sim.contact_stiffness_n_per_m", self.sim.contact_stiffness_n_per_m)?;
        if !(self.sim.speedup >= 1.0 && self.sim.speedup <= 100.0) {
            return Err(format!("sim.speedup = {} must be within [1, 100]", self.sim.speedup));
        }
        crate::patches::ProcessKind::from_name(&self.sim.process)?;
        if let Some(o) = self.sim.process_origin_xy_m
            && o.iter().any(|v| !v.is_finite())
        {
            return Err(format!("sim.process_origin_xy_m = {o:?} must be finite"));
        }
        if self.sim.speedup != 1.0 && self.driver.kind != "sim" {
            return Err(format!(
                "sim.speedup = {} applies to the simulated driver only (driver.kind = '{}')",
                self.sim.speedup, self.driver.kind
            ));
        }
        if self.telemetry.state_every == 0 {
            return Err("telemetry.state_every must be at least 1".into());
        }
        Ok(())
    }

    fn stale_policy(&self) -> Result<StalePolicy, String> {
        match self.safety.stale_policy.as_str() {
            "finish" => Ok(StalePolicy::Finish),
            "stop" => Ok(StalePolicy::Stop),
            o => Err(format!("safety.stale_policy = '{o}' must be \"finish\" or \"stop\"")),
        }
    }

    fn sim_mode(&self) -> Result<SimMode, String> {
        match self.sim.mode.as_str() {
            "position" => Ok(SimMode::Position),
            "torque" => Ok(SimMode::Torque),
            o => Err(format!("sim.mode = '{o}' must be \"position\" or \"torque\"")),
        }
    }

    /// The supervisor's settings.
    pub fn safety_config(&self) -> SafetyConfig {
        let s = &self.safety;
        SafetyConfig {
            path_tolerance: s.path_tolerance,
            goal_tolerance: s.goal_tolerance,
            goal_settle_s: s.goal_settle_s,
            force_limit_n: s.force_limit_n,
            // Loop time runs `speedup` times faster than the planner's wall-clock beats.
            heartbeat_timeout_s: s.heartbeat_timeout_s * self.speedup(),
            stale_policy: self.stale_policy().unwrap_or(StalePolicy::Stop),
            overrun_max: s.overrun_max,
            overrun_window: s.overrun_window,
        }
    }

    /// How much faster than the wall clock loop time runs (1 unless a simulator is sped up).
    pub fn speedup(&self) -> f64 {
        if self.driver.kind == "sim" { self.sim.speedup } else { 1.0 }
    }

    /// The simulated process, if any.
    pub fn sim_process(&self) -> Option<crate::patches::ProcessKind> {
        crate::patches::ProcessKind::from_name(&self.sim.process).ok().flatten()
    }

    /// Where the process patch's frame sits on the part (`[sim] process_origin_xy_m`, or
    /// the default that centres the patch on the part frame's origin).
    pub fn process_origin_xy_m(&self) -> [f64; 2] {
        self.sim.process_origin_xy_m.unwrap_or(match self.sim_process() {
            Some(crate::patches::ProcessKind::Scrubbing) => [0.0, 0.0],
            _ => [-0.012, 0.0],
        })
    }

    /// The simulator's settings.
    pub fn sim_config(&self) -> SimConfig {
        let s = &self.sim;
        SimConfig {
            mode: self.sim_mode().unwrap_or(SimMode::Position),
            bandwidth_hz: s.bandwidth_hz,
            seed: s.seed,
            wrench_noise_n: s.wrench_noise_n,
            contact: Some(ContactConfig {
                stiffness_n_per_m: s.contact_stiffness_n_per_m,
                damping_n_s_per_m: s.contact_damping,
                friction: s.friction,
                registration_xyz_m: s.registration_xyz_m,
                registration_rpy: s.registration_rpy,
                ..ContactConfig::default()
            }),
            ..SimConfig::default()
        }
    }

    /// What the loop thread asks the OS for.
    pub fn rt_request(&self) -> RtRequest {
        let l = &self.loop_;
        RtRequest {
            fifo_priority: (l.fifo_priority > 0).then_some(l.fifo_priority),
            cpu: (l.cpu >= 0).then_some(l.cpu as usize),
            lock_memory: l.lock_memory,
            timer_slack_ns: (l.timer_slack_ns > 0).then_some(l.timer_slack_ns),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_file_equals_the_defaults_and_errors_name_fields() {
        let shipped = ExecutorConfig::load(&FileRef::default_executor()).unwrap();
        assert_eq!(shipped, ExecutorConfig::default());
        let e = toml::from_str::<ExecutorConfig>("[loop]\nrate = 1000.0\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `rate`"), "{e}");
        let cfg: ExecutorConfig = toml::from_str("[driver]\nkind = \"ur-rtde\"\n").unwrap();
        assert!(cfg.check().unwrap_err().contains("driver.kind = 'ur-rtde' is not a driver of this build (one of: sim)"));
        let cfg: ExecutorConfig = toml::from_str("[safety]\nstale_policy = \"pause\"\n").unwrap();
        assert!(cfg.check().unwrap_err().contains("safety.stale_policy = 'pause'"));
        let cfg: ExecutorConfig = toml::from_str("[loop]\nrate_hz = 1000.0\nspin_us = 2000.0\n").unwrap();
        assert!(cfg.check().unwrap_err().contains("loop.spin_us = 2000"));
        let cfg: ExecutorConfig = toml::from_str("[sim]\nspeedup = 0.5\n").unwrap();
        assert!(cfg.check().unwrap_err().contains("sim.speedup = 0.5 must be within [1, 100]"));
        for bad in [0, MAX_QUEUE_DEPTH + 1] {
            let cfg: ExecutorConfig = toml::from_str(&format!("[start]\nqueue_depth = {bad}\n")).unwrap();
            let e = cfg.check().unwrap_err();
            assert!(e.contains(&format!("start.queue_depth = {bad} must be within 1..={MAX_QUEUE_DEPTH}")), "{e}");
        }
        let cfg: ExecutorConfig = toml::from_str(&format!("[start]\nqueue_depth = {MAX_QUEUE_DEPTH}\n")).unwrap();
        cfg.check().unwrap();
        let e = toml::from_str::<ExecutorConfig>("[start]\nqueue_depth = -1\n").unwrap_err().to_string();
        assert!(e.contains("queue_depth"), "{e}");
    }

    #[test]
    fn speedup_scales_loop_time_timeouts() {
        let cfg: ExecutorConfig = toml::from_str("[sim]\nspeedup = 20.0\n[safety]\nheartbeat_timeout_s = 0.5\n").unwrap();
        cfg.check().unwrap();
        assert_eq!(cfg.speedup(), 20.0);
        // 0.5 s of wall time without a beat is 10 s of loop time.
        assert_eq!(cfg.safety_config().heartbeat_timeout_s, 10.0);
    }
}
