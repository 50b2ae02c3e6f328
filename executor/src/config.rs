//! Executor settings from TOML (`configs/executor.toml`, embedded as the default). Unknown
//! keys are errors naming the key; omitted keys take the defaults of the shipped file.
//!
//! Names are closed sets ([`Choice`]): `driver.kind` ([`DriverKind`]), `sim.mode`
//! ([`SimMode`]), `sim.process` ("none" or a [`ProcessKind`]) and `safety.stale_policy`
//! ([`StalePolicy`]). A name outside its set is refused while parsing, with the field, the
//! value and the choices. Numbers are checked after parsing ([`ExecutorConfig::check`]); a
//! refusal is a [`ConfigError`] naming the field, the value and the rule.
//!
//! Owns: the file's shape, its defaults and its rules. Must not own what the settings drive
//! (the loop, the supervisor, the simulator take their own typed settings from here).

use serde::{Deserialize, Deserializer};
use shared::embedded::FileRef;
use shared::process::ProcessKind;

use crate::driver::sim::{ContactConfig, SimConfig, SimMode};
use crate::interpolator::{DEFAULT_QUEUE_DEPTH, MAX_QUEUE_DEPTH};
use crate::rt::RtRequest;
use crate::safety::{SafetyConfig, StalePolicy};

/// A closed set of names in the settings file: every member and its name.
pub trait Choice: Copy + PartialEq + 'static {
    /// The field the set belongs to, for messages (`"sim.mode"`).
    const FIELD: &'static str;
    /// What a member is, for messages ("a driver of this build").
    const WHAT: &'static str;
    /// Every member, in the order the file's comments list them.
    const ALL: &'static [Self];
    /// Its name in the file.
    fn name(self) -> &'static str;

    /// The member called `s`, or a message naming the field, the value and the choices.
    fn from_name(s: &str) -> Result<Self, String> {
        Self::ALL.iter().copied().find(|c| c.name() == s).ok_or_else(|| {
            format!("{} = '{s}' is not {} (one of: {})", Self::FIELD, Self::WHAT, choices(Self::ALL.iter().map(|c| c.name())))
        })
    }
}

fn choices<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.collect::<Vec<_>>().join(", ")
}

/// Which [`crate::driver::RobotDriver`] the daemon runs (`[driver] kind`). Adding one:
/// docs/DRIVERS.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriverKind {
    /// The simulator ([`crate::driver::sim::SimDriver`], settings in `[sim]`): "sim".
    Sim,
}

impl Choice for DriverKind {
    const FIELD: &'static str = "driver.kind";
    const WHAT: &'static str = "a driver of this build";
    const ALL: &'static [Self] = &[DriverKind::Sim];
    fn name(self) -> &'static str {
        match self {
            DriverKind::Sim => "sim",
        }
    }
}

impl Choice for SimMode {
    const FIELD: &'static str = "sim.mode";
    const WHAT: &'static str = "a simulator interface";
    const ALL: &'static [Self] = &[SimMode::Position, SimMode::Torque];
    fn name(self) -> &'static str {
        match self {
            SimMode::Position => "position",
            SimMode::Torque => "torque",
        }
    }
}

impl Choice for StalePolicy {
    const FIELD: &'static str = "safety.stale_policy";
    const WHAT: &'static str = "a policy for a silent planner";
    const ALL: &'static [Self] = &[StalePolicy::Stop, StalePolicy::Finish];
    fn name(self) -> &'static str {
        match self {
            StalePolicy::Stop => "stop",
            StalePolicy::Finish => "finish",
        }
    }
}

/// `sim.process` by name: "none" (no process) or a [`ProcessKind`]'s name.
pub fn sim_process_from_name(s: &str) -> Result<Option<ProcessKind>, String> {
    if s == NO_PROCESS {
        return Ok(None);
    }
    ProcessKind::ALL.into_iter().find(|p| p.name() == s).map(Some).ok_or_else(|| {
        format!(
            "sim.process = '{s}' is not a process (one of: {})",
            choices(std::iter::once(NO_PROCESS).chain(ProcessKind::ALL.iter().map(|p| p.name())))
        )
    })
}

/// The name of "no simulated process" in `sim.process` and `--sim-process`.
pub const NO_PROCESS: &str = "none";

/// `sim.process`'s name ("none" for no process).
pub fn sim_process_name(p: Option<ProcessKind>) -> &'static str {
    p.map_or(NO_PROCESS, ProcessKind::name)
}

fn de_choice<'de, D: Deserializer<'de>, T: Choice>(d: D) -> Result<T, D::Error> {
    let s = String::deserialize(d)?;
    T::from_name(&s).map_err(serde::de::Error::custom)
}

fn de_sim_process<'de, D: Deserializer<'de>>(d: D) -> Result<Option<ProcessKind>, D::Error> {
    let s = String::deserialize(d)?;
    sim_process_from_name(&s).map_err(serde::de::Error::custom)
}

/// A value as the file gave it, for messages. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A number.
    Real(f64),
    /// An integer.
    Int(i64),
    /// A pair of numbers (`[x, y]`).
    Pair([f64; 2]),
    /// A name.
    Name(&'static str),
}

impl core::fmt::Display for Value {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Value::Real(v) => write!(f, "{v}"),
            Value::Int(v) => write!(f, "{v}"),
            Value::Pair([x, y]) => write!(f, "[{x}, {y}]"),
            Value::Name(s) => write!(f, "'{s}'"),
        }
    }
}

/// The rule a value breaks. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// Finite and above zero.
    Positive,
    /// At most this.
    AtMost(f64),
    /// Within [min, max].
    Within(f64, f64),
    /// Within [0, the loop's period) (µs).
    BelowPeriod {
        /// The period (µs).
        period_us: f64,
    },
    /// An integer within min..=max.
    IntWithin(i64, i64),
    /// Within 1..=[`MAX_QUEUE_DEPTH`] (buffers are fixed at start-up).
    QueueDepth,
    /// Finite.
    Finite,
    /// At least 1.
    AtLeastOne,
    /// A process must be simulated (an offline cell runs process trials).
    ProcessNeeded,
}

impl core::fmt::Display for Rule {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Rule::Positive => write!(f, "must be positive"),
            Rule::AtMost(m) => write!(f, "must be at most {m}"),
            Rule::Within(a, b) => write!(f, "must be within [{a}, {b}]"),
            Rule::BelowPeriod { period_us } => write!(f, "must be within [0, period) (the period is {period_us} µs)"),
            Rule::IntWithin(a, b) => write!(f, "must be {a}..={b}"),
            Rule::QueueDepth => write!(
                f,
                "must be within 1..={MAX_QUEUE_DEPTH} (the executor's queue and trajectory buffers are fixed at start-up for at most {MAX_QUEUE_DEPTH} waiting moves)"
            ),
            Rule::Finite => write!(f, "must be finite"),
            Rule::AtLeastOne => write!(f, "must be at least 1"),
            Rule::ProcessNeeded => write!(f, "must name a process (sanding, scrubbing): an offline cell runs process trials"),
        }
    }
}

/// A setting that breaks its rule: the field, its value and the rule. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValueError {
    /// The field (`"loop.rate_hz"`).
    pub field: &'static str,
    /// Its value.
    pub value: Value,
    /// The rule it breaks.
    pub rule: Rule,
}

impl core::fmt::Display for ValueError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} = {} {}", self.field, self.value, self.rule)
    }
}

/// Why executor settings were refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// The file cannot be read (the message names the file).
    Read(String),
    /// The file is not these settings: TOML syntax, an unknown key, a wrong type, or a name
    /// outside its set (toml's message: the line, the key, the value and, for a name, the
    /// choices).
    Parse {
        /// The file.
        file: String,
        /// toml's message.
        detail: String,
    },
    /// A value breaks its rule.
    Value {
        /// Where it came from (None: settings built in code).
        file: Option<String>,
        /// The field, value and rule.
        error: ValueError,
    },
}

impl ConfigError {
    /// The rule a value breaks, if that is what is wrong.
    pub fn value_error(&self) -> Option<&ValueError> {
        match self {
            ConfigError::Value { error, .. } => Some(error),
            _ => None,
        }
    }
}

impl From<ValueError> for ConfigError {
    fn from(error: ValueError) -> Self {
        ConfigError::Value { file: None, error }
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Read(e) => write!(f, "executor settings: {e}"),
            ConfigError::Parse { file, detail } => write!(f, "{file}: {detail}"),
            ConfigError::Value { file: Some(file), error } => write!(f, "{file}: {error}"),
            ConfigError::Value { file: None, error } => write!(f, "{error}"),
        }
    }
}

impl core::error::Error for ConfigError {}

fn bad(field: &'static str, value: Value, rule: Rule) -> ConfigError {
    ValueError { field, value, rule }.into()
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(bad(field, Value::Real(v), Rule::Positive)) }
}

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
    /// What to do when the planner goes quiet: "stop" or "finish".
    #[serde(deserialize_with = "de_choice")]
    pub stale_policy: StalePolicy,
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
            stale_policy: d.stale_policy,
            overrun_max: d.overrun_max,
            overrun_window: d.overrun_window,
        }
    }
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// The interface the simulated robot offers: "position" or "torque".
    #[serde(deserialize_with = "de_choice")]
    pub mode: SimMode,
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
    /// The longest gap between cycles the simulated arm rides through (s); beyond it it
    /// stops itself and the driver reports the stall (a fault). See `driver::sim`.
    pub command_timeout_s: f64,
    /// The process simulated on patches of the part: "none" (None), "sanding" or "scrubbing"
    /// (crate::patches): trials run on a fresh patch each and are measured afterwards.
    #[serde(deserialize_with = "de_sim_process")]
    pub process: Option<ProcessKind>,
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
            mode: SimMode::Position,
            bandwidth_hz: 25.0,
            seed: 1,
            wrench_noise_n: 0.05,
            contact_stiffness_n_per_m: 10_000.0,
            contact_damping: 80.0,
            friction: 0.3,
            registration_xyz_m: [0.0, 0.0, 0.0005],
            registration_rpy: [0.0; 3],
            speedup: 1.0,
            command_timeout_s: crate::driver::sim::DEFAULT_COMMAND_TIMEOUT_S,
            process: None,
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
    /// `[limits]`.
    pub limits: LimitsSection,
}

/// `[limits]`: what a trajectory must satisfy beyond the cell's joint limits, checked on
/// receipt (`ingest::Checker`) and by `executor dry-run`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsSection {
    /// Shortest trajectory duration accepted (s). Below about a period a move is one sample;
    /// far below, its time scaling divides by almost zero (1e-300 s made NaN set points).
    pub min_duration_s: f64,
    /// Longest trajectory duration accepted (s): a move holds the cell for its whole duration
    /// and the dry run interpolates every cycle of it.
    pub max_duration_s: f64,
}

/// The largest `limits.max_duration_s` the settings accept (s): a day.
pub const MAX_DURATION_CAP_S: f64 = 86_400.0;

impl Default for LimitsSection {
    fn default() -> Self {
        let d = crate::ingest::DurationBounds::default();
        LimitsSection { min_duration_s: d.min_s, max_duration_s: d.max_s }
    }
}

/// `[driver]`: which [`crate::driver::RobotDriver`] the daemon runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverSection {
    /// The driver: "sim".
    #[serde(deserialize_with = "de_choice")]
    pub kind: DriverKind,
}

impl Default for DriverSection {
    fn default() -> Self {
        DriverSection { kind: DriverKind::Sim }
    }
}

impl ExecutorConfig {
    /// Reads and checks a settings file (or the embedded default).
    pub fn load(file: &FileRef) -> Result<ExecutorConfig, ConfigError> {
        let text = file.read().map_err(ConfigError::Read)?;
        let cfg: ExecutorConfig = toml::from_str(&text)
            .map_err(|e| ConfigError::Parse { file: file.display(), detail: e.to_string().trim_end().to_string() })?;
        cfg.check().map_err(|e| match e {
            ConfigError::Value { file: None, error } => ConfigError::Value { file: Some(file.display()), error },
            e => e,
        })?;
        Ok(cfg)
    }

    /// Range checks, naming the field, its value and the rule.
    pub fn check(&self) -> Result<(), ConfigError> {
        let l = &self.loop_;
        positive("loop.rate_hz", l.rate_hz)?;
        if l.rate_hz > 20_000.0 {
            return Err(bad("loop.rate_hz", Value::Real(l.rate_hz), Rule::AtMost(20_000.0)));
        }
        if !(l.spin_us >= 0.0 && l.spin_us * 1e-6 < 1.0 / l.rate_hz) {
            return Err(bad("loop.spin_us", Value::Real(l.spin_us), Rule::BelowPeriod { period_us: 1e6 / l.rate_hz }));
        }
        if !(0..=99).contains(&l.fifo_priority) {
            return Err(bad("loop.fifo_priority", Value::Int(l.fifo_priority.into()), Rule::IntWithin(0, 99)));
        }
        positive("start.position_tolerance", self.start.position_tolerance)?;
        positive("start.velocity_tolerance", self.start.velocity_tolerance)?;
        positive("start.stop_deceleration", self.start.stop_deceleration)?;
        if !(1..=MAX_QUEUE_DEPTH).contains(&self.start.queue_depth) {
            return Err(queue_depth_error(self.start.queue_depth));
        }
        positive("safety.path_tolerance", self.safety.path_tolerance)?;
        positive("safety.goal_tolerance", self.safety.goal_tolerance)?;
        positive("safety.force_limit_n", self.safety.force_limit_n)?;
        positive("safety.heartbeat_timeout_s", self.safety.heartbeat_timeout_s)?;
        positive("sim.bandwidth_hz", self.sim.bandwidth_hz)?;
        positive("sim.contact_stiffness_n_per_m", self.sim.contact_stiffness_n_per_m)?;
        positive("sim.command_timeout_s", self.sim.command_timeout_s)?;
        match self.driver.kind {
            // A real driver refuses sim.speedup ≠ 1 here: only a simulator runs faster than
            // the wall clock.
            DriverKind::Sim => {}
        }
        if !(self.sim.speedup >= 1.0 && self.sim.speedup <= 100.0) {
            return Err(bad("sim.speedup", Value::Real(self.sim.speedup), Rule::Within(1.0, 100.0)));
        }
        if let Some(o) = self.sim.process_origin_xy_m
            && o.iter().any(|v| !v.is_finite())
        {
            return Err(bad("sim.process_origin_xy_m", Value::Pair(o), Rule::Finite));
        }
        if self.telemetry.state_every == 0 {
            return Err(bad("telemetry.state_every", Value::Int(0), Rule::AtLeastOne));
        }
        let d = &self.limits;
        positive("limits.min_duration_s", d.min_duration_s)?;
        if !(d.max_duration_s > d.min_duration_s && d.max_duration_s <= MAX_DURATION_CAP_S) {
            let rule = Rule::Within(d.min_duration_s, MAX_DURATION_CAP_S);
            return Err(bad("limits.max_duration_s", Value::Real(d.max_duration_s), rule));
        }
        Ok(())
    }

    /// The trajectory duration bounds (`[limits]`).
    pub fn duration_bounds(&self) -> crate::ingest::DurationBounds {
        crate::ingest::DurationBounds { min_s: self.limits.min_duration_s, max_s: self.limits.max_duration_s }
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
            stale_policy: s.stale_policy,
            overrun_max: s.overrun_max,
            overrun_window: s.overrun_window,
        }
    }

    /// What a speed-up turns off, to say at start (None in real time): the loop runs on a
    /// virtual clock, so lateness, period error and overruns are not measured and
    /// `safety.overrun_max` never trips.
    pub fn speedup_warning(&self) -> Option<String> {
        let k = self.speedup();
        (k > 1.0).then(|| {
            format!(
                "sim.speedup = {k}: the loop runs on a virtual clock {k}x faster than real time; lateness, period error and overruns are not measured and overrun supervision (safety.overrun_max) is off"
            )
        })
    }

    /// How much faster than the wall clock loop time runs (1 unless a simulator is sped up).
    pub fn speedup(&self) -> f64 {
        match self.driver.kind {
            DriverKind::Sim => self.sim.speedup,
        }
    }

    /// The simulated process, if any (none unless the driver is the simulator).
    pub fn sim_process(&self) -> Option<ProcessKind> {
        match self.driver.kind {
            DriverKind::Sim => self.sim.process,
        }
    }

    /// Where the process patch's frame sits on the part (`[sim] process_origin_xy_m`, or
    /// the default that centres the patch on the part frame's origin).
    pub fn process_origin_xy_m(&self) -> [f64; 2] {
        self.sim.process_origin_xy_m.unwrap_or(match self.sim_process() {
            Some(ProcessKind::Scrubbing) => [0.0, 0.0],
            _ => [-0.012, 0.0],
        })
    }

    /// The simulator's settings.
    pub fn sim_config(&self) -> SimConfig {
        let s = &self.sim;
        SimConfig {
            mode: s.mode,
            bandwidth_hz: s.bandwidth_hz,
            seed: s.seed,
            wrench_noise_n: s.wrench_noise_n,
            command_timeout_s: s.command_timeout_s,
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

/// `start.queue_depth = depth` outside 1..=[`MAX_QUEUE_DEPTH`].
pub(crate) fn queue_depth_error(depth: usize) -> ConfigError {
    bad("start.queue_depth", Value::Int(i64::try_from(depth).unwrap_or(i64::MAX)), Rule::QueueDepth)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ExecutorConfig, String> {
        toml::from_str::<ExecutorConfig>(text).map_err(|e| e.to_string())
    }

    fn value_error(text: &str) -> ValueError {
        *parse(text).unwrap().check().unwrap_err().value_error().unwrap()
    }

    #[test]
    fn shipped_file_equals_the_defaults() {
        let shipped = ExecutorConfig::load(&FileRef::default_executor()).unwrap();
        assert_eq!(shipped, ExecutorConfig::default());
        assert_eq!((shipped.driver.kind, shipped.sim.mode, shipped.sim.process), (DriverKind::Sim, SimMode::Position, None));
        assert_eq!(shipped.safety.stale_policy, StalePolicy::Stop);
        let e = parse("[loop]\nrate = 1000.0\n").unwrap_err();
        assert!(e.contains("unknown field `rate`"), "{e}");
    }

    /// Every member of `T` parses from its name at `T::FIELD`; a wrong name is refused by the
    /// parser naming the field, the value and every choice.
    fn closed_set<T: Choice + core::fmt::Debug>(get: fn(&ExecutorConfig) -> T) {
        let (section, key) = T::FIELD.split_once('.').unwrap();
        for &m in T::ALL {
            let cfg = parse(&format!("[{section}]\n{key} = \"{}\"\n", m.name())).unwrap();
            assert_eq!(get(&cfg), m, "{}", m.name());
            cfg.check().unwrap();
        }
        let e = parse(&format!("[{section}]\n{key} = \"bogus\"\n")).unwrap_err();
        assert!(e.contains(&format!("{} = 'bogus' is not {}", T::FIELD, T::WHAT)), "{e}");
        for &m in T::ALL {
            assert!(e.contains(m.name()), "{e} lacks {}", m.name());
        }
        // A name is a string, not a number.
        assert!(parse(&format!("[{section}]\n{key} = 1\n")).is_err());
    }

    #[test]
    fn names_are_closed_sets_refused_by_the_parser_with_the_choices() {
        closed_set::<DriverKind>(|c| c.driver.kind);
        closed_set::<SimMode>(|c| c.sim.mode);
        closed_set::<StalePolicy>(|c| c.safety.stale_policy);
        let e = parse("[driver]\nkind = \"ur-rtde\"\n").unwrap_err();
        assert!(e.contains("driver.kind = 'ur-rtde' is not a driver of this build (one of: sim)"), "{e}");
        // sim.process: "none" or a process.
        assert_eq!(parse("[sim]\nprocess = \"none\"\n").unwrap().sim.process, None);
        for p in ProcessKind::ALL {
            let cfg = parse(&format!("[sim]\nprocess = \"{p}\"\n")).unwrap();
            assert_eq!((cfg.sim.process, cfg.sim_process()), (Some(p), Some(p)));
            assert_eq!(sim_process_from_name(sim_process_name(Some(p))), Ok(Some(p)));
        }
        assert_eq!(sim_process_from_name(sim_process_name(None)), Ok(None));
        let e = parse("[sim]\nprocess = \"polishing\"\n").unwrap_err();
        assert!(e.contains("sim.process = 'polishing' is not a process (one of: none, sanding, scrubbing)"), "{e}");
        // toml points at the line.
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn the_shipped_files_comments_name_every_choice() {
        let text = FileRef::default_executor().read().unwrap();
        let line = |key: &str| text.lines().find(|l| l.starts_with(&format!("{key} ="))).unwrap().to_string();
        let has_all = |key: &str, names: &[&str]| {
            let l = line(key);
            for n in names {
                assert!(l.contains(&format!("\"{n}\"")), "the comment of {key} does not name \"{n}\": {l}");
            }
        };
        has_all("kind", &DriverKind::ALL.iter().map(|m| m.name()).collect::<Vec<_>>());
        has_all("mode", &SimMode::ALL.iter().map(|m| m.name()).collect::<Vec<_>>());
        has_all("stale_policy", &StalePolicy::ALL.iter().map(|m| m.name()).collect::<Vec<_>>());
        has_all("process", &[NO_PROCESS, "sanding", "scrubbing"]);
    }

    #[test]
    fn range_errors_name_the_field_the_value_and_the_rule() {
        let e = value_error("[loop]\nrate_hz = 1000.0\nspin_us = 2000.0\n");
        assert_eq!((e.field, e.value, e.rule), ("loop.spin_us", Value::Real(2000.0), Rule::BelowPeriod { period_us: 1000.0 }));
        assert!(e.to_string().starts_with("loop.spin_us = 2000 must be within [0, period)"), "{e}");
        let e = value_error("[loop]\nrate_hz = 30000.0\n");
        assert_eq!((e.field, e.rule), ("loop.rate_hz", Rule::AtMost(20_000.0)));
        let e = value_error("[loop]\nrate_hz = -5.0\n");
        assert_eq!(e.to_string(), "loop.rate_hz = -5 must be positive");
        let e = value_error("[loop]\nfifo_priority = 120\n");
        assert_eq!(e.to_string(), "loop.fifo_priority = 120 must be 0..=99");
        let e = value_error("[sim]\nspeedup = 0.5\n");
        assert_eq!(e.to_string(), "sim.speedup = 0.5 must be within [1, 100]");
        let e = value_error("[sim]\nprocess_origin_xy_m = [0.0, nan]\n");
        assert_eq!((e.field, e.rule), ("sim.process_origin_xy_m", Rule::Finite));
        let e = value_error("[sim]\ncommand_timeout_s = 0.0\n");
        assert_eq!(e.to_string(), "sim.command_timeout_s = 0 must be positive");
        let t = parse("[sim]\ncommand_timeout_s = 0.02\n").unwrap().sim_config().command_timeout_s;
        assert_eq!(t, 0.02);
        let e = value_error("[limits]\nmin_duration_s = 0.0\n");
        assert_eq!(e.to_string(), "limits.min_duration_s = 0 must be positive");
        let e = value_error("[limits]\nmax_duration_s = 1e9\n");
        assert_eq!(e.to_string(), "limits.max_duration_s = 1000000000 must be within [0.001, 86400]");
        let e = value_error("[limits]\nmin_duration_s = 5.0\nmax_duration_s = 2.0\n");
        assert_eq!((e.field, e.value), ("limits.max_duration_s", Value::Real(2.0)));
        let d = parse("[limits]\nmin_duration_s = 0.01\nmax_duration_s = 60.0\n").unwrap().duration_bounds();
        assert_eq!((d.min_s, d.max_s), (0.01, 60.0));
        let e = value_error("[telemetry]\nstate_every = 0\n");
        assert_eq!(e.to_string(), "telemetry.state_every = 0 must be at least 1");
        let e = value_error("[safety]\nforce_limit_n = 0.0\n");
        assert_eq!((e.field, e.rule), ("safety.force_limit_n", Rule::Positive));
        for bad in [0, MAX_QUEUE_DEPTH + 1] {
            let e = value_error(&format!("[start]\nqueue_depth = {bad}\n"));
            assert_eq!((e.field, e.value, e.rule), ("start.queue_depth", Value::Int(bad as i64), Rule::QueueDepth));
            assert!(e.to_string().starts_with(&format!("start.queue_depth = {bad} must be within 1..={MAX_QUEUE_DEPTH}")), "{e}");
        }
        parse(&format!("[start]\nqueue_depth = {MAX_QUEUE_DEPTH}\n")).unwrap().check().unwrap();
        let e = parse("[start]\nqueue_depth = -1\n").unwrap_err();
        assert!(e.contains("queue_depth"), "{e}");
    }

    #[test]
    fn load_names_the_file_in_every_error() {
        let dir = std::env::temp_dir().join(format!("executor-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        std::fs::write(&path, "[sim]\nspeedup = 200.0\n").unwrap();
        let e = ExecutorConfig::load(&FileRef::disk(&path)).unwrap_err();
        let ConfigError::Value { file: Some(f), error } = &e else { panic!("{e:?}") };
        assert_eq!((f.as_str(), error.field), (path.to_str().unwrap(), "sim.speedup"));
        assert_eq!(e.to_string(), format!("{}: sim.speedup = 200 must be within [1, 100]", path.display()));
        std::fs::write(&path, "[sim]\nmode = \"velocity\"\n").unwrap();
        let e = ExecutorConfig::load(&FileRef::disk(&path)).unwrap_err();
        assert!(matches!(&e, ConfigError::Parse { file, .. } if file == path.to_str().unwrap()), "{e:?}");
        assert!(e.to_string().contains("sim.mode = 'velocity' is not a simulator interface (one of: position, torque)"), "{e}");
        let missing = dir.join("missing.toml");
        let e = ExecutorConfig::load(&FileRef::disk(&missing)).unwrap_err();
        assert!(matches!(&e, ConfigError::Read(m) if m.contains("missing.toml")), "{e:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn speedup_scales_loop_time_timeouts() {
        let cfg: ExecutorConfig = toml::from_str("[sim]\nspeedup = 20.0\n[safety]\nheartbeat_timeout_s = 0.5\n").unwrap();
        cfg.check().unwrap();
        assert_eq!(cfg.speedup(), 20.0);
        let w = cfg.speedup_warning().unwrap();
        assert!(w.contains("sim.speedup = 20") && w.contains("overrun supervision") && w.contains("not measured"), "{w}");
        assert_eq!(ExecutorConfig::default().speedup_warning(), None);
        // 0.5 s of wall time without a beat is 10 s of loop time.
        assert_eq!(cfg.safety_config().heartbeat_timeout_s, 10.0);
    }
}
