//! `SimDriver`: a simulated robot cell that tracks commands like a real arm and touches the
//! part like a real tool.
//!
//! # Joint dynamics
//! Each joint is an inertia `I` with viscous damping `b`, integrated with semi-implicit Euler
//! in `substeps` steps per call:
//!
//! - position mode (a position-servoed arm, e.g. UR servoJ): a PD servo of bandwidth ω_n and
//!   damping ratio ζ, `I q̈ = I ω_n² (q_c − q) + 2 I ζ ω_n (q̇_c − q̇) + I q̈_ff + τ_ext − b q̇`;
//! - torque mode (e.g. Franka): `I q̈ = τ_c + τ_ext − b q̇` (gravity is taken as compensated).
//!
//! Accelerations are clamped to `effort / I` (or `max_accel`), speeds to the URDF velocity
//! limits, positions to the joint limits (a hard stop zeroes the speed).
//!
//! # Stalls
//! A `read` integrates the time since the last one — a real arm moves on while its host is
//! late — but at most `command_timeout_s`: after a longer gap (a host stall) the arm has
//! stopped itself, as a real arm's watchdog stops it, and `read` reports
//! `DriverFault::CommunicationLost`, so the loop stops from its last set point instead of
//! the physics integrating a whole stall against a stale command and then meeting a command
//! that jumped ahead by the stall.
//!
//! # Contact
//! The part surface is the plane z = 0 of the cell's part frame, within a rectangle of
//! `half_extent`, at the part's *true* pose: the nominal one times a registration error
//! (the robot program only knows the nominal pose, as in a real cell). With penetration
//! `d = −z_tcp` and penetration rate `ḋ`, the pad pushes back with
//! `F_n = max(0, k d + c ḋ)` along the surface normal and Coulomb friction
//! `F_t = −μ F_n v_t / (|v_t| + ε)` against the sliding velocity. The wrench reaches the joints
//! as `τ_ext = Jᵀ f` (J: the tool's Jacobian relative to the part) and the force sensor as the
//! same force in the tool frame plus Gaussian noise. Contact is evaluated once per call, at
//! the start of the step (an explicit coupling: stable for the pad stiffnesses here, h·ω ≪ 1).
//!
//! # Process trials
//! With a process attached ([`SimDriver::with_process`]), trial parameters (impedance mode,
//! non-zero `trial_id`) put a fresh patch of the part ([`crate::patches`]) at its place in
//! the *nominal* part frame; while the tool is over it, the patch's physics (Winkler pad,
//! removal, heat — or stain and scrubbing) gives the contact force instead of the plane, and
//! the patch's own registration error replaces the plane's. Parameters of another trial (or
//! of none, `trial_id` 0) end the trial and hand the patch back for measurement; free-motion
//! parameters of the same trial only lift the tool between passes (the patch cools), and the
//! trial's next contact parameters begin the next pass ([`Patch::begin_pass`]: sanding fits
//! the schedule's new sheet).
//!
//! Deterministic: the same seed and the same calls give the same numbers.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shared::kinematics::{Ensemble, EnsembleScratch, FrameId, JointLimits};
use shared::math::{MAX_DOF, Pose, pose_from_xyz_rpy};

use super::{Capabilities, CommandMode, DriverError, DriverFault, DriverInfo, JointCommand, JointState, RobotDriver};
use crate::patches::{Patch, PatchLink, TrialDone};
use process_sim::ToolState;
use shared::msg::ProcessParams;

/// Which interface the simulated robot offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimMode {
    /// Joint position set points (servo inside the sim).
    Position,
    /// Joint torques.
    Torque,
}

/// The part surface the tool can touch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactConfig {
    /// Pad + surface stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Contact damping (N·s/m).
    pub damping_n_s_per_m: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Half size of the surface rectangle in the part frame's x and y (m).
    pub half_extent_m: [f64; 2],
    /// True part pose relative to the nominal one: translation (m).
    pub registration_xyz_m: [f64; 3],
    /// ... and rotation, roll-pitch-yaw (rad).
    pub registration_rpy: [f64; 3],
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            stiffness_n_per_m: 10_000.0,
            damping_n_s_per_m: 80.0,
            friction: 0.3,
            half_extent_m: [0.15, 0.10],
            registration_xyz_m: [0.0, 0.0, 0.0],
            registration_rpy: [0.0, 0.0, 0.0],
        }
    }
}

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Interface offered.
    pub mode: SimMode,
    /// Position servo bandwidth (Hz).
    pub bandwidth_hz: f64,
    /// Position servo damping ratio.
    pub damping_ratio: f64,
    /// Joint inertia (kg·m², or kg for prismatic joints).
    pub inertia: f64,
    /// Viscous joint friction (N·m·s/rad).
    pub viscous: f64,
    /// Acceleration limit where the URDF gives no effort (rad/s²).
    pub max_accel: f64,
    /// Integration steps per `read`.
    pub substeps: usize,
    /// Force sensor noise (N, standard deviation).
    pub wrench_noise_n: f64,
    /// Noise seed.
    pub seed: u64,
    /// Contact with the part, if simulated.
    pub contact: Option<ContactConfig>,
    /// The longest gap between reads the simulated arm rides through (s): its controller
    /// keeps servoing the last command that long (in 1 ms steps), then stops itself (speeds
    /// zeroed) and `read` reports [`DriverFault::CommunicationLost`] — as a real arm's
    /// watchdog does — instead of integrating the whole host stall against a stale command.
    pub command_timeout_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            mode: SimMode::Position,
            bandwidth_hz: 25.0,
            damping_ratio: 1.0,
            inertia: 1.0,
            viscous: 2.0,
            max_accel: 20.0,
            substeps: 4,
            wrench_noise_n: 0.05,
            seed: 1,
            contact: Some(ContactConfig::default()),
            command_timeout_s: DEFAULT_COMMAND_TIMEOUT_S,
        }
    }
}

/// [`SimConfig::command_timeout_s`] unless configured (`[sim] command_timeout_s`): 0.1 s,
/// above the ~90 ms this VM can lose the CPU for; a real RT host would use a few periods.
pub const DEFAULT_COMMAND_TIMEOUT_S: f64 = 0.1;

/// What the simulated contact is doing (for tests and telemetry).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// In contact.
    pub touching: bool,
    /// Penetration (m).
    pub depth_m: f64,
    /// Normal force (N).
    pub normal_force_n: f64,
    /// Tool tip position in the true part frame (m).
    pub tcp_in_part: [f64; 3],
}

/// A process patch on the part and the queues it comes and goes by.
#[derive(Debug)]
pub struct SimProcess {
    /// Fresh patches in, finished trials out.
    pub link: PatchLink,
    /// Where the patch frame's origin sits in the nominal part frame (x, y, m).
    pub origin_xy_m: [f64; 2],
    /// The running trial: id, patch seed, patch.
    current: Option<(u64, u64, Patch)>,
    /// Spindle speed of the running trial (rpm).
    rpm: f64,
    /// Trials that found no fresh patch ready (their contact was the plane's).
    pub missed: u64,
    /// Pass of the running trial (0 for the first; a lift and new contact parameters of the
    /// same trial start the next).
    pass: usize,
    /// The running trial is lifted between passes.
    lifted: bool,
}

impl SimProcess {
    /// A process fed by `link`, its patches at `origin_xy_m` of the part frame.
    pub fn new(link: PatchLink, origin_xy_m: [f64; 2]) -> SimProcess {
        SimProcess { link, origin_xy_m, current: None, rpm: 0.0, missed: 0, pass: 0, lifted: false }
    }

    /// The running trial's id, if any.
    pub fn trial(&self) -> Option<u64> {
        self.current.as_ref().map(|c| c.0)
    }

    fn finish(&mut self) {
        if let Some((trial_id, seed, patch)) = self.current.take() {
            // The queue holds 8; a full one (nobody measuring) drops the oldest result.
            if let Err(done) = self.link.used.push(TrialDone { trial_id, seed, patch }) {
                let _ = self.link.used.pop();
                let _ = self.link.used.push(done);
            }
        }
    }
}

/// A simulated cell. See the module docs.
#[derive(Debug)]
pub struct SimDriver {
    info: DriverInfo,
    cfg: SimConfig,
    ensemble: Ensemble,
    scratch: EnsembleScratch,
    jac: Vec<[f64; 6]>,
    limits: Vec<JointLimits>,
    tool: FrameId,
    part: FrameId,
    /// Nominal part frame → true part frame.
    registration_inv: Pose,
    n: usize,
    q: [f64; MAX_DOF],
    qd: [f64; MAX_DOF],
    tau: [f64; MAX_DOF],
    cmd: JointCommand,
    t: Option<f64>,
    active: bool,
    rng: Xoshiro256PlusPlus,
    contact: ContactState,
    wrench_true: [f64; 6],
    process: Option<SimProcess>,
    stalls: u64,
}

impl SimDriver {
    /// A simulator of `ensemble`'s joints starting at `q0`; contact between `tool` and the
    /// plane of `part`.
    pub fn new(ensemble: Ensemble, tool: FrameId, part: FrameId, q0: &[f64], cfg: SimConfig) -> Result<SimDriver, DriverError> {
        let n = ensemble.dof();
        if q0.len() != n {
            return Err(DriverError(format!("start configuration has {} values for {n} joints", q0.len())));
        }
        for (field, v) in [
            ("bandwidth_hz", cfg.bandwidth_hz),
            ("damping_ratio", cfg.damping_ratio),
            ("inertia", cfg.inertia),
            ("max_accel", cfg.max_accel),
            ("command_timeout_s", cfg.command_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(DriverError(format!("sim.{field} = {v} must be positive")));
            }
        }
        if cfg.substeps == 0 {
            return Err(DriverError("sim.substeps must be at least 1".into()));
        }
        let limits = ensemble.limits().to_vec();
        for (j, (v, l)) in q0.iter().zip(&limits).enumerate() {
            if !l.contains(*v, 1e-9) {
                return Err(DriverError(format!("start value {v} of joint {} is outside its limits", ensemble.joint_names()[j])));
            }
        }
        let registration = cfg.contact.map_or(Pose::identity(), |c| pose_from_xyz_rpy(c.registration_xyz_m, c.registration_rpy));
        let mut q = [0.0; MAX_DOF];
        q[..n].copy_from_slice(q0);
        let capabilities = Capabilities {
            joint_position: cfg.mode == SimMode::Position,
            joint_velocity: false,
            joint_torque: cfg.mode == SimMode::Torque,
            cartesian_impedance: false,
            wrench_sensor: cfg.contact.is_some(),
        };
        let info = DriverInfo { name: "sim".into(), joints: ensemble.joint_names().to_vec(), capabilities };
        Ok(SimDriver {
            info,
            scratch: ensemble.scratch(),
            jac: vec![[0.0; 6]; n],
            limits,
            tool,
            part,
            registration_inv: registration.inverse(),
            n,
            q,
            qd: [0.0; MAX_DOF],
            tau: [0.0; MAX_DOF],
            cmd: JointCommand::hold(n, q0),
            t: None,
            active: false,
            rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed),
            contact: ContactState::default(),
            wrench_true: [0.0; 6],
            process: None,
            stalls: 0,
            cfg,
            ensemble,
        })
    }

    /// Attaches a process: trials then run on patches of the part (module docs).
    pub fn with_process(mut self, process: SimProcess) -> SimDriver {
        self.process = Some(process);
        self
    }

    /// The attached process, if any.
    pub fn process(&self) -> Option<&SimProcess> {
        self.process.as_ref()
    }

    /// Reads whose gap exceeded the command timeout (each reported as a fault).
    pub fn stalls(&self) -> u64 {
        self.stalls
    }

    /// The contact as of the last step.
    pub fn contact(&self) -> ContactState {
        self.contact
    }

    /// Standard normal sample (Box–Muller).
    fn gauss(&mut self) -> f64 {
        let u1: f64 = self.rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = self.rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
    }

    /// Contact force and joint torques at the current state, over the next `dt` (s).
    fn contact_torques(&mut self, dt: f64, tau_ext: &mut [f64; MAX_DOF]) {
        *tau_ext = [0.0; MAX_DOF];
        self.wrench_true = [0.0; 6];
        self.contact = ContactState::default();
        let Some(c) = self.cfg.contact else { return };
        let n = self.n;
        if self.ensemble.update(&self.q[..n], &mut self.scratch).is_err() {
            return;
        }
        let Ok(rel) = self.ensemble.relative_jacobian(&self.scratch, self.tool, self.part, &Vector3::zeros(), &mut self.jac)
        else {
            return;
        };
        // Tool velocity in the nominal part axes (where the Jacobian is expressed).
        let mut v_nom = Vector3::zeros();
        for j in 0..n {
            v_nom += Vector3::new(self.jac[j][0], self.jac[j][1], self.jac[j][2]) * self.qd[j];
        }
        let pn = rel.translation.vector;
        let f_nom = match self.patch_contact(dt, &pn, &v_nom) {
            Some(f) => f,
            None => {
                // The plane, in the true part frame (a constant rotation and offset of the
                // nominal one).
                let p = self.registration_inv * nalgebra::Point3::from(pn);
                let r = self.registration_inv.rotation;
                let v = r * v_nom;
                self.contact.tcp_in_part = [p.x, p.y, p.z];
                let inside = p.x.abs() <= c.half_extent_m[0] && p.y.abs() <= c.half_extent_m[1];
                let depth = -p.z;
                if !inside || depth <= 0.0 {
                    return;
                }
                let fn_ = (c.stiffness_n_per_m * depth - c.damping_n_s_per_m * v.z).max(0.0);
                let vt = Vector3::new(v.x, v.y, 0.0);
                let ft = -vt * (c.friction * fn_ / (vt.norm() + 1e-3));
                self.contact = ContactState { touching: true, depth_m: depth, normal_force_n: fn_, tcp_in_part: [p.x, p.y, p.z] };
                // Back into the nominal part axes.
                r.inverse() * Vector3::new(ft.x, ft.y, fn_)
            }
        };
        for j in 0..n {
            tau_ext[j] = self.jac[j][0] * f_nom.x + self.jac[j][1] * f_nom.y + self.jac[j][2] * f_nom.z;
        }
        // The sensor reads the force in the tool frame.
        let f_tool = rel.rotation.inverse() * f_nom;
        self.wrench_true = [f_tool.x, f_tool.y, f_tool.z, 0.0, 0.0, 0.0];
    }

    /// The force of a running trial's patch on the tool (nominal part axes) when the tool is
    /// over it, and the contact state; `None` elsewhere or without a trial. The patch models
    /// its own registration error, so positions are in the nominal part frame.
    fn patch_contact(&mut self, dt: f64, pn: &Vector3<f64>, v_nom: &Vector3<f64>) -> Option<Vector3<f64>> {
        let pr = self.process.as_mut()?;
        let (_, _, patch) = pr.current.as_mut()?;
        let local = [pn.x - pr.origin_xy_m[0], pn.y - pr.origin_xy_m[1], pn.z];
        let b = patch.bounds_m();
        if !(local[0] >= b[0][0] && local[0] <= b[0][1] && local[1] >= b[1][0] && local[1] <= b[1][1]) {
            return None;
        }
        let f = patch.step(dt, &ToolState { pos_m: local, vel_mps: [v_nom.x, v_nom.y, v_nom.z] }, pr.rpm);
        self.contact = ContactState {
            touching: f.normal_n > 0.0,
            depth_m: (-pn.z).max(0.0),
            normal_force_n: f.normal_n,
            tcp_in_part: [pn.x, pn.y, pn.z],
        };
        Some(Vector3::new(f.tangential_n[0], f.tangential_n[1], f.normal_n))
    }

    fn step(&mut self, dt: f64) {
        let n = self.n;
        let mut tau_ext = [0.0; MAX_DOF];
        self.contact_torques(dt, &mut tau_ext);
        let h = dt / self.cfg.substeps as f64;
        let w = core::f64::consts::TAU * self.cfg.bandwidth_hz;
        let inertia = self.cfg.inertia;
        for _ in 0..self.cfg.substeps {
            for j in 0..n {
                let l = &self.limits[j];
                let tau_drive = match self.cmd.mode {
                    CommandMode::Torque => self.cmd.tau[j],
                    _ => {
                        inertia
                            * (w * w * (self.cmd.q[j] - self.q[j])
                                + 2.0 * self.cfg.damping_ratio * w * (self.cmd.qd[j] - self.qd[j])
                                + self.cmd.qdd[j])
                    }
                };
                let amax = if l.effort.is_finite() { l.effort / inertia } else { self.cfg.max_accel };
                let a = ((tau_drive + tau_ext[j] - self.cfg.viscous * self.qd[j]) / inertia).clamp(-amax, amax);
                let vmax = if l.velocity.is_finite() { l.velocity } else { f64::INFINITY };
                self.qd[j] = (self.qd[j] + a * h).clamp(-vmax, vmax);
                self.q[j] += self.qd[j] * h;
                if self.q[j] < l.lower || self.q[j] > l.upper {
                    self.q[j] = l.clamp(self.q[j]);
                    self.qd[j] = 0.0;
                }
                self.tau[j] = tau_drive;
            }
        }
    }
}

impl RobotDriver for SimDriver {
    fn info(&self) -> &DriverInfo {
        &self.info
    }

    fn activate(&mut self) -> Result<JointState, DriverError> {
        self.active = true;
        self.t = None;
        self.cmd = JointCommand::hold(self.n, &self.q[..self.n]);
        let mut s = JointState::zeros(self.n);
        s.q = self.q;
        Ok(s)
    }

    fn read(&mut self, t: f64, out: &mut JointState) -> Result<(), DriverFault> {
        if !self.active {
            return Err(DriverFault::NotActive);
        }
        let mut stalled = false;
        if let Some(t0) = self.t {
            // Integrate the time that really passed (a real arm keeps moving through a short
            // stall), in steps of at most 1 ms, up to the command timeout: beyond it the arm
            // stops itself and the stall is reported, before the physics runs away.
            let gap = (t - t0).max(0.0);
            stalled = gap > self.cfg.command_timeout_s;
            let mut dt = gap.min(self.cfg.command_timeout_s);
            while dt > 1e-12 {
                let h = dt.min(1e-3);
                self.step(h);
                dt -= h;
            }
            if stalled {
                self.qd = [0.0; MAX_DOF];
                self.stalls += 1;
            }
        }
        self.t = Some(t);
        out.n = self.n;
        out.q = self.q;
        out.qd = self.qd;
        out.tau = self.tau;
        let noise = self.cfg.wrench_noise_n;
        for k in 0..6 {
            out.wrench[k] = self.wrench_true[k] + if noise > 0.0 && k < 3 { noise * self.gauss() } else { 0.0 };
        }
        if stalled {
            return Err(DriverFault::CommunicationLost);
        }
        Ok(())
    }

    fn write(&mut self, _t: f64, cmd: &JointCommand) -> Result<(), DriverFault> {
        if !self.active {
            return Err(DriverFault::NotActive);
        }
        if cmd.n != self.n {
            return Err(DriverFault::JointCount { expected: self.n, got: cmd.n });
        }
        let supported = match cmd.mode {
            CommandMode::Position => self.info.capabilities.joint_position,
            CommandMode::Torque => self.info.capabilities.joint_torque,
            CommandMode::Velocity | CommandMode::CartesianImpedance => false,
        };
        if !supported {
            return Err(DriverFault::Unsupported(cmd.mode));
        }
        for j in 0..self.n {
            if !(cmd.q[j].is_finite() && cmd.qd[j].is_finite() && cmd.qdd[j].is_finite() && cmd.tau[j].is_finite()) {
                return Err(DriverFault::NonFinite { joint: j });
            }
        }
        self.cmd = *cmd;
        Ok(())
    }

    fn deactivate(&mut self) -> Result<(), DriverError> {
        self.active = false;
        self.qd = [0.0; MAX_DOF];
        if let Some(p) = self.process.as_mut() {
            p.finish();
        }
        Ok(())
    }

    fn process_params(&mut self, _t: f64, params: &ProcessParams) {
        let Some(pr) = self.process.as_mut() else { return };
        let trial = params.header.trial_id;
        let starts = params.is_trial_contact();
        match pr.current.as_ref().map(|c| c.0) {
            // The same trial, in contact or lifted between strokes: the patch stays. Contact
            // again after a lift is the next pass (the sanding schedule may fit a new sheet).
            Some(id) if trial != 0 && id == trial => {
                pr.rpm = params.tool_rpm;
                if starts && pr.lifted {
                    pr.pass += 1;
                    if let Some((_, _, patch)) = pr.current.as_mut() {
                        patch.begin_pass(pr.pass);
                    }
                }
                pr.lifted = !starts;
            }
            _ => {
                pr.finish();
                if starts {
                    match pr.link.fresh.pop() {
                        Some((seed, patch)) => {
                            pr.current = Some((trial, seed, patch));
                            (pr.pass, pr.lifted) = (0, false);
                        }
                        None => pr.missed += 1,
                    }
                    pr.rpm = params.tool_rpm;
                }
            }
        }
    }
}
