//! Runs reference trials of the simulated finishing processes (`process_sim`)
//! and prints their outcome and CPU time; `--table` reproduces the sweeps of
//! PROCESS_MODEL.md §6 (6 seeds each) for comparison with the prototype.
//!
//! ```text
//! cargo run --release -p process-sim --example process_trial -- sanding 0.01 0.5 400 800 [seed]
//! cargo run --release -p process-sim --example process_trial -- scrubbing 0.3 11.25 3500 3 5 [seed]
//! cargo run --release -p process-sim --example process_trial -- --table
//! cargo run --release -p process-sim --example process_trial -- --step-cost
//! ```
use std::time::Instant;

use process_sim::sanding::{self, SandingConfig, SandingParams};
use process_sim::scrubbing::{self, ScrubbingConfig, ScrubbingParams};
use process_sim::{ImpedanceAxis, ToolState};

const SEEDS: u64 = 6;

/// CPU time of this thread (s): the machine is shared, so wall time would overstate the cost.
#[allow(unsafe_code)]
fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux supports.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0.0;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// A CPU stopwatch.
struct Cpu(f64);

impl Cpu {
    fn start() -> Cpu {
        Cpu(cpu_s())
    }
    fn elapsed_s(&self) -> f64 {
        cpu_s() - self.0
    }
}

fn parse(args: &[String], i: usize, name: &str) -> f64 {
    match args.get(i).map(|s| s.parse::<f64>()) {
        Some(Ok(v)) => v,
        _ => {
            eprintln!("missing or bad <{name}> (argument {i})");
            usage()
        }
    }
}

fn usage() -> ! {
    eprintln!(
        "usage: process_trial sanding <v> <fn> <kz> <kxy> [seed]\n       process_trial scrubbing <v> <fn> <kx> <fx> <ax> [seed]\n       process_trial --table | --step-cost"
    );
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("sanding") => {
            let p = SandingParams {
                v_rel: parse(&args, 1, "v"),
                normal_force_n: parse(&args, 2, "fn"),
                k_z_n_per_m: parse(&args, 3, "kz"),
                k_xy_n_per_m: parse(&args, 4, "kxy"),
                ..SandingParams::default()
            };
            let seed = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(0);
            let t = Cpu::start();
            match sanding::run_trial_by_pass(&SandingConfig::default(), &p, seed) {
                Ok((o, by_pass)) => {
                    let cpu = t.elapsed_s();
                    let m = o.measurement;
                    println!("sanding {p:?} seed {seed}");
                    println!(
                        "  Ra {:.2} µm (traces {:.2} / {:.2} / {:.2}), T_peak {:.1} °C, burnt {} ({:.3} mm²)",
                        m.ra_m * 1e6,
                        m.ra_traces_m[0] * 1e6,
                        m.ra_traces_m[1] * 1e6,
                        m.ra_traces_m[2] * 1e6,
                        m.peak_temp_c,
                        m.burnt,
                        m.burnt_area_m2 * 1e6
                    );
                    let passes: Vec<String> = by_pass.iter().map(|r| format!("{:.1}", r * 1e6)).collect();
                    println!("  Ra by pass (µm): {}", passes.join(" → "));
                    println!(
                        "  force mean {:.3} N, max {:.3} N, RMS error {:.3} N, sensed mean {:.3} N; removed {:.1} µm",
                        o.force.mean_n,
                        o.force.max_n,
                        o.force.rms_error_n,
                        o.force.sensed_mean_n,
                        o.removed_mean_m * 1e6
                    );
                    println!("  simulated {:.1} s in {:.3} s (CPU, incl. 7 measurements)", o.sim_duration_s, cpu);
                    let t = Cpu::start();
                    let _ = sanding::run_trial(&SandingConfig::default(), &p, seed);
                    println!("  run_trial alone: {:.3} s CPU", t.elapsed_s());
                }
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1)
                }
            }
        }
        Some("scrubbing") => {
            let p = ScrubbingParams {
                v_rel: parse(&args, 1, "v"),
                normal_force_n: parse(&args, 2, "fn"),
                k_xy_n_per_m: parse(&args, 3, "kx"),
                osc_freq_hz: parse(&args, 4, "fx"),
                osc_amp_n: parse(&args, 5, "ax"),
                ..ScrubbingParams::default()
            };
            let seed = args.get(6).and_then(|s| s.parse().ok()).unwrap_or(0);
            let t = Cpu::start();
            match scrubbing::run_trial(&ScrubbingConfig::default(), &p, seed) {
                Ok(o) => {
                    let cpu = t.elapsed_s();
                    let m = o.measurement;
                    println!("scrubbing {p:?} seed {seed}");
                    println!(
                        "  Y {:.4}, damaged {} ({:.1} % of stain pixels)",
                        m.cleaned_fraction,
                        m.damaged,
                        m.damaged_fraction * 100.0
                    );
                    println!(
                        "  force mean {:.2} N, max {:.2} N, RMS error {:.2} N, sensed mean {:.2} N",
                        o.force.mean_n, o.force.max_n, o.force.rms_error_n, o.force.sensed_mean_n
                    );
                    println!("  path {:.0} mm, simulated {:.2} s in {:.3} s (CPU)", o.path_length_m * 1e3, o.sim_duration_s, cpu);
                }
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1)
                }
            }
        }
        Some("--table") => table(),
        Some("--step-cost") => step_cost(),
        _ => usage(),
    }
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, sd)
}

use test_support::median;

fn sanding_row(label: &str, p: SandingParams, prototype: &str, cpu: &mut Vec<f64>) {
    let cfg = SandingConfig::default();
    let (mut ra, mut tp, mut burnt, mut force) = (Vec::new(), Vec::new(), 0, Vec::new());
    for seed in 0..SEEDS {
        let t = Cpu::start();
        let o = sanding::run_trial(&cfg, &p, seed).expect("valid parameters");
        cpu.push(t.elapsed_s());
        ra.push(o.measurement.ra_m * 1e6);
        tp.push(o.measurement.peak_temp_c);
        force.push(o.force.mean_n);
        burnt += o.measurement.burnt as usize;
    }
    let (m, sd) = mean_sd(&ra);
    let (t, _) = mean_sd(&tp);
    let (f, _) = mean_sd(&force);
    println!("| {label:<28} | {m:6.1} ± {sd:5.1} | {:6.1} | {t:6.1} | {burnt}/{SEEDS} | {f:5.2} | {prototype} |", median(&ra));
}

fn scrubbing_row(label: &str, p: ScrubbingParams, prototype: &str, cpu: &mut Vec<f64>) {
    let cfg = ScrubbingConfig::default();
    let (mut y, mut dmg, mut force) = (Vec::new(), 0, Vec::new());
    for seed in 0..SEEDS {
        let t = Cpu::start();
        let o = scrubbing::run_trial(&cfg, &p, seed).expect("valid parameters");
        cpu.push(t.elapsed_s());
        y.push(o.measurement.cleaned_fraction);
        force.push(o.force.mean_n);
        dmg += o.measurement.damaged as usize;
    }
    let (m, sd) = mean_sd(&y);
    let (f, _) = mean_sd(&force);
    println!("| {label:<34} | {m:.3} ± {sd:.3} | {:.3} | {dmg}/{SEEDS} | {f:5.2} | {prototype} |", median(&y));
}

fn table() {
    let opt = SandingParams::default();
    let mut cpu_sand = Vec::new();
    println!("Sanding (6 seeds; kxy = 800 N/m, ζ = 0.7 unless stated)\n");
    println!("| case                         | Ra µm mean ± sd | median | T_pk °C | burnt | F̄ N | prototype (§6) |");
    println!("|---|---|---|---|---|---|---|");
    for (f, proto) in [(0.25, "Ra 31"), (0.5, "Ra 10.3 ± 4.9, T 74 °C"), (1.0, "Ra 1.1"), (2.0, "burns (127 °C)")] {
        sanding_row(&format!("v 0.01, kz 400, fn {f}"), SandingParams { normal_force_n: f, ..opt }, proto, &mut cpu_sand);
    }
    for (v, f, proto) in
        [(0.02, 0.5, "less removal"), (0.04, 0.5, "less removal"), (0.02, 1.5, "–"), (0.04, 3.0, "Ra 9.4, burnt")]
    {
        sanding_row(
            &format!("v {v}, kz 400, fn {f}"),
            SandingParams { v_rel: v, normal_force_n: f, ..opt },
            proto,
            &mut cpu_sand,
        );
    }
    for (kz, proto) in [(1000.0, "Ra 10.4 ± 9.5"), (2500.0, "Ra 13.5 ± 18"), (5000.0, "Ra 16.6 ± 25, burns")] {
        sanding_row(&format!("v 0.01, kz {kz}, fn 0.5"), SandingParams { k_z_n_per_m: kz, ..opt }, proto, &mut cpu_sand);
    }
    for (kxy, zeta) in [(200.0, 0.7), (3000.0, 0.7), (800.0, 0.2), (800.0, 1.0)] {
        sanding_row(
            &format!("opt, kxy {kxy}, ζ {zeta}"),
            SandingParams { k_xy_n_per_m: kxy, damping_ratio: zeta, ..opt },
            "kxy, ζ matter little",
            &mut cpu_sand,
        );
    }
    println!("\nRa by pass at the optimum (µm; prototype 90 → 64 → 46 → 32 → 23 → 16 → 10.7)\n");
    let cfg = SandingConfig::default();
    let mut rows = Vec::new();
    for seed in 0..SEEDS {
        let (_, by) = sanding::run_trial_by_pass(&cfg, &opt, seed).expect("valid");
        rows.push(by);
    }
    let mean: Vec<String> =
        (0..=sanding::PASSES).map(|k| format!("{:.1}", rows.iter().map(|r| r[k]).sum::<f64>() / SEEDS as f64 * 1e6)).collect();
    println!("mean over seeds: {}", mean.join(" → "));

    let sp = ScrubbingParams::default();
    let mut cpu_scrub = Vec::new();
    println!("\nScrubbing (6 seeds; optimum v 0.3, fn 11.25 N, kx 3500 N/m, fx 3 Hz, Ax 5 N unless stated)\n");
    println!("| case                               | Y mean ± sd | median | damaged | F̄ N | prototype (§6) |");
    println!("|---|---|---|---|---|---|");
    scrubbing_row("optimum", sp, "Y 0.966 ± 0.021, F 9.1 N", &mut cpu_scrub);
    for (f, proto) in [(5.0, "0.19"), (8.0, "0.80"), (15.0, "0.994"), (20.0, "0.996, 3/6 damaged")] {
        scrubbing_row(&format!("fn {f}"), ScrubbingParams { normal_force_n: f, ..sp }, proto, &mut cpu_scrub);
    }
    for (v, proto) in [(0.2, "0.984"), (0.4, "0.946"), (0.6, "0.909")] {
        scrubbing_row(&format!("v {v}"), ScrubbingParams { v_rel: v, ..sp }, proto, &mut cpu_scrub);
    }
    for (a, proto) in [(0.0, "0.964"), (15.0, "0.975"), (30.0, "0.987")] {
        scrubbing_row(&format!("Ax {a}"), ScrubbingParams { osc_amp_n: a, ..sp }, proto, &mut cpu_scrub);
    }
    scrubbing_row("kxy 500", ScrubbingParams { k_xy_n_per_m: 500.0, ..sp }, "0.945", &mut cpu_scrub);

    let (cs, _) = mean_sd(&cpu_sand);
    let (cc, _) = mean_sd(&cpu_scrub);
    println!(
        "\nCPU time per trial: sanding mean {:.3} s (max {:.3} s), scrubbing mean {:.3} s (max {:.3} s)",
        cs,
        cpu_sand.iter().cloned().fold(0.0, f64::max),
        cc,
        cpu_scrub.iter().cloned().fold(0.0, f64::max)
    );
}

/// Median cost of one `step` in contact, each patch driven by its own impedance axes.
fn step_cost() {
    let cfg = SandingConfig::default();
    let mut patch = sanding::SandingPatch::new(&cfg, 1).expect("valid");
    let mut z = ImpedanceAxis::new(4.0, 400.0, 0.7, 0.0);
    let mut samples = Vec::new();
    let dt = 1e-3;
    let (mut x, mut vx) = (3e-3, 2.5e-3);
    for k in 0..20_000 {
        // Zigzag over x = 3 → 21 mm at v = 0.01 (2.5 mm/s).
        if (x > 21e-3 && vx > 0.0) || (x < 3e-3 && vx < 0.0) {
            vx = -vx;
        }
        x += vx * dt;
        let tool = ToolState { pos_m: [x, 0.0, z.pos_m], vel_mps: [vx, 0.0, z.vel_mps] };
        let t = Instant::now();
        let f = patch.step(dt, &tool, 6000.0);
        let el = t.elapsed().as_secs_f64();
        if k > 1000 {
            samples.push(el);
        }
        z.step(dt, 0.0, 0.0, f.normal_n - 0.5);
    }
    samples.sort_by(|a, b| a.total_cmp(b));
    println!(
        "sanding step (1 kHz, 0.5 N, in contact): median {:.2} µs, p99 {:.2} µs, max {:.2} µs",
        samples[samples.len() / 2] * 1e6,
        samples[samples.len() * 99 / 100] * 1e6,
        samples[samples.len() - 1] * 1e6
    );

    let scfg = ScrubbingConfig::default();
    let mut board = scrubbing::StainPatch::new(&scfg, 1).expect("valid");
    let mut z = ImpedanceAxis::new(4.0, 2000.0, 0.7, 0.0);
    let mut samples = Vec::new();
    let mut x = -20e-3;
    for k in 0..20_000 {
        x += 0.075 * dt;
        if x > 20e-3 {
            x = -20e-3;
        }
        let tool = ToolState { pos_m: [x, 0.0, z.pos_m], vel_mps: [0.075, 0.0, z.vel_mps] };
        let t = Instant::now();
        let f = board.step(dt, &tool);
        let el = t.elapsed().as_secs_f64();
        if k > 1000 {
            samples.push(el);
        }
        z.step(dt, 0.0, 0.0, f.normal_n - 11.25);
    }
    samples.sort_by(|a, b| a.total_cmp(b));
    println!(
        "scrubbing step (1 kHz, 11.25 N, in contact): median {:.2} µs, p99 {:.2} µs, max {:.2} µs",
        samples[samples.len() / 2] * 1e6,
        samples[samples.len() * 99 / 100] * 1e6,
        samples[samples.len() - 1] * 1e6
    );
}
