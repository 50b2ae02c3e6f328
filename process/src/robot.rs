//! The common robot layer of §5.1: one apparent-mass Cartesian impedance per tool-frame axis,
//! trapezoidal feed moves, and an iiwa-like force-sensor model (§5.3).
//!
//! # Impedance axis
//! `m·ẍ = K·(x_d − x) + D·(ẋ_d − ẋ) + F_ff + F_env + w`, with `D = 2ζ·√(m·K)` (§5.1; the
//! iiwa's Sunrise impedance takes ζ ∈ [0.1, 1], default 0.7, §3), integrated with
//! semi-implicit (symplectic) Euler: `ẋ ← ẋ + ẍ·dt`, then `x ← x + ẋ·dt`. F_ff is the
//! feed-forward force (−f_n along the normal, `A_x·sin(2πf_x·t)` for the scrubbing overlay),
//! F_env the force of the part and w the force noise. In steady contact with a surface of
//! stiffness k_e at registration error e the law gives (§3)
//! `F = k_z·k_e/(k_z + k_e)·(f_n/k_z + e) ≈ f_n + k_z·e − k_z·δ_pad`.
//!
//! # Force sensor
//! First-order low-pass (16 ms), sampled and held at 100 Hz, plus a per-trial bias
//! N(0, 0.2 N) and white noise N(0, 0.2 N): the iiwa's external-force estimate (§5.3).

use super::{NoiseStream, ParamError, check};

/// The robot side of a reference trial (§5.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotConfig {
    /// Apparent mass per axis m (kg).
    pub mass_kg: f64,
    /// Integration step (s).
    pub dt_s: f64,
    /// Standard deviation of the white force noise w on each axis, per step (N).
    pub force_noise_n: f64,
    /// Cartesian speed at v = 1: the feed speed is `v_f = v·V_ref` (m/s).
    pub v_ref_mps: f64,
}

impl RobotConfig {
    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("cfg.robot.mass_kg", self.mass_kg, 0.0, true, 1e3, "(0, 1000]")?;
        check("cfg.robot.dt_s", self.dt_s, 0.0, true, 0.01, "(0, 0.01]")?;
        check("cfg.robot.force_noise_n", self.force_noise_n, 0.0, false, 10.0, "[0, 10]")?;
        check("cfg.robot.v_ref_mps", self.v_ref_mps, 0.0, true, 2.0, "(0, 2]")
    }
}

/// One tool-frame axis of a Cartesian impedance with apparent mass (§5.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceAxis {
    /// Apparent mass m (kg).
    pub mass_kg: f64,
    /// Stiffness K (N/m).
    pub stiffness_n_per_m: f64,
    /// Damping D (N·s/m).
    pub damping_n_s_per_m: f64,
    /// Position x (m).
    pub pos_m: f64,
    /// Velocity ẋ (m/s).
    pub vel_mps: f64,
}

impl ImpedanceAxis {
    /// An axis at rest at `pos_m`, with `D = 2ζ·√(m·K)`.
    pub fn new(mass_kg: f64, stiffness_n_per_m: f64, damping_ratio: f64, pos_m: f64) -> ImpedanceAxis {
        ImpedanceAxis {
            mass_kg,
            stiffness_n_per_m,
            damping_n_s_per_m: Self::damping_for(mass_kg, stiffness_n_per_m, damping_ratio),
            pos_m,
            vel_mps: 0.0,
        }
    }

    /// `D = 2ζ·√(m·K)` (N·s/m).
    pub fn damping_for(mass_kg: f64, stiffness_n_per_m: f64, damping_ratio: f64) -> f64 {
        2.0 * damping_ratio * (mass_kg * stiffness_n_per_m).sqrt()
    }

    /// Advances by `dt_s` towards the set point (`target_pos_m`, `target_vel_mps`) under the
    /// external force `force_n` = F_ff + F_env + w (N); returns the acceleration (m/s²).
    pub fn step(&mut self, dt_s: f64, target_pos_m: f64, target_vel_mps: f64, force_n: f64) -> f64 {
        let acc = (self.stiffness_n_per_m * (target_pos_m - self.pos_m)
            + self.damping_n_s_per_m * (target_vel_mps - self.vel_mps)
            + force_n)
            / self.mass_kg;
        self.vel_mps += acc * dt_s;
        self.pos_m += self.vel_mps * dt_s;
        acc
    }
}

/// A rest-to-rest straight move with a trapezoidal (or, if too short, triangular) speed
/// profile: constant acceleration `a`, cruise at `v_max`, constant deceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    length_m: f64,
    accel_mps2: f64,
    peak_mps: f64,
    t_acc_s: f64,
    t_cruise_s: f64,
}

impl Trapezoid {
    /// A move of `length_m` ≥ 0 at up to `v_max_mps` > 0 with `accel_mps2` > 0.
    pub fn new(length_m: f64, v_max_mps: f64, accel_mps2: f64) -> Trapezoid {
        let length_m = length_m.max(0.0);
        // Triangular if the cruise speed cannot be reached.
        let peak_mps = v_max_mps.min((accel_mps2 * length_m).sqrt());
        let t_acc_s = if peak_mps > 0.0 { peak_mps / accel_mps2 } else { 0.0 };
        let d_acc = 0.5 * accel_mps2 * t_acc_s * t_acc_s;
        let t_cruise_s = if peak_mps > 0.0 { ((length_m - 2.0 * d_acc) / peak_mps).max(0.0) } else { 0.0 };
        Trapezoid { length_m, accel_mps2, peak_mps, t_acc_s, t_cruise_s }
    }

    /// Total duration (s).
    pub fn duration_s(&self) -> f64 {
        2.0 * self.t_acc_s + self.t_cruise_s
    }

    /// Distance travelled and speed at time `t_s` after the start (clamped to the move).
    pub fn sample(&self, t_s: f64) -> (f64, f64) {
        let a = self.accel_mps2;
        let t = t_s.clamp(0.0, self.duration_s());
        if t < self.t_acc_s {
            (0.5 * a * t * t, a * t)
        } else if t < self.t_acc_s + self.t_cruise_s {
            (0.5 * a * self.t_acc_s * self.t_acc_s + self.peak_mps * (t - self.t_acc_s), self.peak_mps)
        } else {
            let r = self.duration_s() - t;
            (self.length_m - 0.5 * a * r * r, a * r)
        }
    }
}

/// A force-sensor model: first-order low-pass, sample-and-hold at a fixed rate, a per-trial
/// bias and white noise (§5.3).
#[derive(Debug, Clone)]
pub struct ForceSensor {
    period_s: f64,
    tau_s: f64,
    bias_n: f64,
    noise_n: f64,
    filtered_n: f64,
    reading_n: f64,
    since_sample_s: f64,
    rng: NoiseStream,
}

impl ForceSensor {
    /// A sensor sampling at `rate_hz` behind a `tau_s` low-pass, with bias drawn from
    /// N(0, `bias_sigma_n`) and noise N(0, `noise_sigma_n`), from the `(seed, tag)` stream.
    pub fn new(rate_hz: f64, tau_s: f64, bias_sigma_n: f64, noise_sigma_n: f64, seed: u64, tag: &str) -> ForceSensor {
        let mut rng = NoiseStream::new(seed, tag);
        let bias_n = bias_sigma_n * rng.gauss();
        ForceSensor {
            period_s: 1.0 / rate_hz,
            tau_s,
            bias_n,
            noise_n: noise_sigma_n,
            filtered_n: 0.0,
            reading_n: bias_n,
            since_sample_s: 0.0,
            rng,
        }
    }

    /// The iiwa-like default of §5.3: 100 Hz, 16 ms, bias 0.2 N, noise 0.2 N.
    pub fn iiwa(seed: u64, tag: &str) -> ForceSensor {
        ForceSensor::new(100.0, 0.016, 0.2, 0.2, seed, tag)
    }

    /// Advances by `dt_s` with the true force `force_n`; returns the current reading (N).
    pub fn update(&mut self, dt_s: f64, force_n: f64) -> f64 {
        let k = if self.tau_s > 0.0 { 1.0 - (-dt_s / self.tau_s).exp() } else { 1.0 };
        self.filtered_n += (force_n - self.filtered_n) * k;
        self.since_sample_s += dt_s;
        if self.since_sample_s >= self.period_s {
            self.since_sample_s -= self.period_s;
            self.reading_n = self.filtered_n + self.bias_n + self.noise_n * self.rng.gauss();
        }
        self.reading_n
    }

    /// The sensor's bias for this trial (N).
    pub fn bias_n(&self) -> f64 {
        self.bias_n
    }
}

/// What a schedule phase does (reference trials).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PhaseKind {
    /// Lower the set point from the clearance to the surface while ramping the force in.
    Approach,
    /// Hold in contact.
    Dwell,
    /// Move in contact along a straight line (force statistics are taken here).
    Feed,
    /// Ramp the force out and raise the set point to the clearance.
    Retract,
    /// Wait above the part.
    Pause,
}

/// One phase of a reference schedule.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Phase {
    pub(crate) kind: PhaseKind,
    pub(crate) from: [f64; 2],
    pub(crate) to: [f64; 2],
    pub(crate) duration_s: f64,
    pub(crate) clearance_m: f64,
    profile: Option<Trapezoid>,
}

/// The set point of a phase at one instant.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Reference {
    pub(crate) pos: [f64; 3],
    pub(crate) vel: [f64; 3],
    /// Fraction of the normal-force feed-forward applied.
    pub(crate) force_scale: f64,
}

impl Phase {
    /// A phase at a fixed xy.
    pub(crate) fn at(kind: PhaseKind, xy: [f64; 2], duration_s: f64, clearance_m: f64) -> Phase {
        Phase { kind, from: xy, to: xy, duration_s, clearance_m, profile: None }
    }

    /// A feed move from `from` to `to` at up to `v_mps` with `accel_mps2`.
    pub(crate) fn feed(from: [f64; 2], to: [f64; 2], v_mps: f64, accel_mps2: f64) -> Phase {
        let len = (to[0] - from[0]).hypot(to[1] - from[1]);
        let tr = Trapezoid::new(len, v_mps, accel_mps2);
        Phase { kind: PhaseKind::Feed, from, to, duration_s: tr.duration_s(), clearance_m: 0.0, profile: Some(tr) }
    }

    /// Steps of `dt_s` that cover the phase.
    pub(crate) fn steps(&self, dt_s: f64) -> usize {
        ((self.duration_s / dt_s) - 1e-9).ceil().max(0.0) as usize
    }

    /// The set point `t_s` into the phase.
    pub(crate) fn reference(&self, t_s: f64) -> Reference {
        let (c, d) = (self.clearance_m, self.duration_s.max(1e-12));
        let u = t_s / d;
        match self.kind {
            PhaseKind::Approach => Reference {
                pos: [self.from[0], self.from[1], c * (1.0 - super::smooth_ramp(u))],
                vel: [0.0, 0.0, -c * super::smooth_ramp_rate(u) / d],
                force_scale: super::smooth_ramp(u),
            },
            PhaseKind::Retract => Reference {
                pos: [self.from[0], self.from[1], c * super::smooth_ramp(u)],
                vel: [0.0, 0.0, c * super::smooth_ramp_rate(u) / d],
                force_scale: 1.0 - super::smooth_ramp(u),
            },
            PhaseKind::Dwell => Reference { pos: [self.from[0], self.from[1], 0.0], vel: [0.0; 3], force_scale: 1.0 },
            PhaseKind::Pause => Reference { pos: [self.from[0], self.from[1], c], vel: [0.0; 3], force_scale: 0.0 },
            PhaseKind::Feed => {
                let [x0, y0] = self.from;
                let (dxl, dyl) = (self.to[0] - x0, self.to[1] - y0);
                let len = dxl.hypot(dyl);
                let (ux, uy) = if len > 0.0 { (dxl / len, dyl / len) } else { (0.0, 0.0) };
                let (s, v) = self.profile.map(|p| p.sample(t_s)).unwrap_or((0.0, 0.0));
                Reference { pos: [x0 + ux * s, y0 + uy * s, 0.0], vel: [ux * v, uy * v, 0.0], force_scale: 1.0 }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Period and per-period decay of a free response, from successive upward zero crossings.
    fn period_and_decay(dt: f64, m: f64, k: f64, zeta: f64) -> (f64, f64) {
        let mut ax = ImpedanceAxis::new(m, k, zeta, 1e-3);
        let mut t = 0.0;
        let mut crossings = Vec::new();
        let mut peaks = Vec::new();
        let (mut prev_x, mut prev_v) = (ax.pos_m, ax.vel_mps);
        while t < 5.0 && crossings.len() < 3 {
            ax.step(dt, 0.0, 0.0, 0.0);
            t += dt;
            if prev_x < 0.0 && ax.pos_m >= 0.0 {
                // Linear interpolation of the crossing time.
                crossings.push(t - dt * ax.pos_m / (ax.pos_m - prev_x));
            }
            if prev_v > 0.0 && ax.vel_mps <= 0.0 {
                peaks.push(ax.pos_m.max(prev_x));
            }
            prev_x = ax.pos_m;
            prev_v = ax.vel_mps;
        }
        (crossings[1] - crossings[0], peaks[1] / peaks[0])
    }

    #[test]
    fn free_response_matches_the_damped_oscillator() {
        let (m, k) = (4.0f64, 400.0f64);
        let wn = (k / m).sqrt();
        for zeta in [0.1f64, 0.2] {
            let wd = wn * (1.0 - zeta * zeta).sqrt();
            let period = core::f64::consts::TAU / wd;
            let decay = (-zeta * wn * period).exp();
            // Fine step: the whole trajectory matches the closed form.
            let dt = 1e-5;
            let mut ax = ImpedanceAxis::new(m, k, zeta, 1e-3);
            let mut worst: f64 = 0.0;
            for i in 1..=200_000 {
                ax.step(dt, 0.0, 0.0, 0.0);
                let t = i as f64 * dt;
                let exact = 1e-3 * (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin());
                worst = worst.max((ax.pos_m - exact).abs());
            }
            assert!(worst < 1e-3 * 5e-3, "ζ={zeta}: worst deviation {worst}");
            // The §5.1 step (2 ms): period and decay per period.
            let (p, d) = period_and_decay(2e-3, m, k, zeta);
            assert!((p / period - 1.0).abs() < 0.01, "ζ={zeta}: period {p} vs {period}");
            assert!((d / decay - 1.0).abs() < 0.03, "ζ={zeta}: decay {d} vs {decay}");
        }
    }

    #[test]
    fn steady_contact_force_follows_the_series_spring_law() {
        // Tool pressed with f_n onto a linear pad k_e, surface at registration error e (§3).
        let (m, kz, ke, f_n) = (4.0, 400.0, 3e4, 0.5);
        for e in [-1e-3, 0.0, 0.5e-3, 1e-3] {
            let mut ax = ImpedanceAxis::new(m, kz, 0.7, 2e-3);
            let mut f_env = 0.0;
            for _ in 0..20_000 {
                f_env = (ke * (e - ax.pos_m)).max(0.0);
                ax.step(1e-3, 0.0, 0.0, -f_n + f_env);
            }
            let exact = kz * ke / (kz + ke) * (f_n / kz + e);
            assert!((f_env - exact).abs() < 1e-6, "e={e}: {f_env} vs {exact}");
            // The approximate law f_n + k_z·e − k_z·δ_pad, with δ_pad = F/k_e.
            let approx = f_n + kz * e - kz * f_env / ke;
            assert!((f_env - approx).abs() < 1e-6);
        }
        // Contact is lost when e < −f_n/k_z.
        let mut ax = ImpedanceAxis::new(m, kz, 0.7, 0.0);
        let e = -1.5e-3;
        let mut f_env = 0.0;
        for _ in 0..20_000 {
            f_env = (ke * (e - ax.pos_m)).max(0.0);
            ax.step(1e-3, 0.0, 0.0, -f_n + f_env);
        }
        assert_eq!(f_env, 0.0);
    }

    #[test]
    fn trapezoid_reaches_its_end_at_rest() {
        for (len, v, a) in [(0.018, 0.0025, 0.2), (0.018, 0.25, 0.2), (0.0, 0.1, 1.0)] {
            let tr = Trapezoid::new(len, v, a);
            let (d, s) = tr.sample(tr.duration_s());
            assert!((d - len).abs() < 1e-12 && s.abs() < 1e-12);
            // Speed is the derivative of distance.
            let t = 0.37 * tr.duration_s();
            let h = 1e-7;
            let fd = (tr.sample(t + h).0 - tr.sample(t - h).0) / (2.0 * h);
            assert!((fd - tr.sample(t).1).abs() < 1e-6);
        }
    }

    #[test]
    fn sensor_lags_and_is_biased() {
        let mut s = ForceSensor::iiwa(3, "sensor");
        let mut r = 0.0;
        for _ in 0..2000 {
            r = s.update(1e-3, 5.0);
        }
        assert!((r - 5.0 - s.bias_n()).abs() < 1.0);
    }
}
