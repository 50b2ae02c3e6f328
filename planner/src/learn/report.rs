//! Reports of a learning run: the convergence plot (SVG, like Fig 7.10 and 7.13: every
//! trial's objective, feasible or not, and the best feasible value so far) and a Markdown
//! table of the trials.
//!
//! Owns: presentation only. Plain SVG text, no plotting dependency.

use super::cell::TrialRecord;
use super::learner::{Experiment, Phase};
use super::process::{Process, ProcessProblem};
use crate::execute::TrialMeasurement;
use executor::driver::process::scrubbing::ScrubbingConfig;

/// Escapes text for SVG.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A tick step of about a fifth of `span` (1, 2 or 5 × 10^k).
fn tick_step(span: f64) -> f64 {
    let raw = (span / 5.0).max(1e-12);
    let mag = 10f64.powf(raw.log10().floor());
    let r = raw / mag;
    mag * if r < 1.5 {
        1.0
    } else if r < 3.5 {
        2.0
    } else if r < 7.5 {
        5.0
    } else {
        10.0
    }
}

/// The convergence plot: x = trial, y = objective (lower is better). Feasible trials are
/// filled green dots, infeasible ones red rings, the best feasible value so far a step
/// line; a dashed line marks the end of the exploratory design.
pub fn convergence_svg(experiments: &[Experiment], title: &str) -> String {
    let (w, h) = (720.0, 420.0);
    let (l, r, t, b) = (70.0, 20.0, 40.0, 50.0);
    let n = experiments.len().max(1) as f64;
    let fs: Vec<f64> = experiments.iter().map(|e| e.f).filter(|f| f.is_finite()).collect();
    let (mut lo, mut hi) = fs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &f| (a.min(f), b.max(f)));
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        lo -= 0.5;
        hi += 0.5;
    }
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + pad);
    let x = |k: f64| l + (w - l - r) * (k - 0.5) / n;
    let y = |f: f64| t + (h - t - b) * (hi - f) / (hi - lo);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        w / 2.0,
        esc(title)
    );
    // Axes and ticks.
    s.push_str(&format!("<line x1=\"{l}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n", h - b, w - r, h - b));
    s.push_str(&format!("<line x1=\"{l}\" y1=\"{t}\" x2=\"{l}\" y2=\"{}\" stroke=\"black\"/>\n", h - b));
    let ys = tick_step(hi - lo);
    let mut v = (lo / ys).ceil() * ys;
    while v <= hi {
        let yy = y(v);
        s.push_str(&format!(
            "<line x1=\"{}\" y1=\"{yy:.1}\" x2=\"{l}\" y2=\"{yy:.1}\" stroke=\"black\"/><line x1=\"{l}\" y1=\"{yy:.1}\" x2=\"{}\" y2=\"{yy:.1}\" stroke=\"#eee\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            l - 4.0,
            w - r,
            l - 7.0,
            yy + 4.0,
            esc(&format!("{v:.3}"))
        ));
        v += ys;
    }
    let xs = tick_step(n).max(1.0);
    let mut k = xs;
    while k <= n {
        let xx = x(k);
        s.push_str(&format!(
            "<line x1=\"{xx:.1}\" y1=\"{}\" x2=\"{xx:.1}\" y2=\"{}\" stroke=\"black\"/><text x=\"{xx:.1}\" y=\"{}\" text-anchor=\"middle\">{k:.0}</text>\n",
            h - b,
            h - b + 4.0,
            h - b + 18.0
        ));
        k += xs;
    }
    s.push_str(&format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">trial</text><text x=\"16\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {})\">objective f (lower is better)</text>\n",
        (l + w - r) / 2.0,
        h - 12.0,
        (t + h - b) / 2.0,
        (t + h - b) / 2.0
    ));
    // End of the design.
    if let Some(d) = experiments.iter().position(|e| e.phase == Phase::Refine) {
        let xx = x(d as f64 + 0.5);
        s.push_str(&format!(
            "<line x1=\"{xx:.1}\" y1=\"{t}\" x2=\"{xx:.1}\" y2=\"{}\" stroke=\"#888\" stroke-dasharray=\"4 3\"/><text x=\"{:.1}\" y=\"{}\" fill=\"#666\">design | refining</text>\n",
            h - b,
            xx + 4.0,
            t + 12.0
        ));
    }
    // Best feasible so far.
    let mut best = f64::INFINITY;
    let mut path = String::new();
    for (i, e) in experiments.iter().enumerate() {
        if e.feasible && e.f < best {
            let first = best.is_infinite();
            best = e.f;
            let (xx, yy) = (x(i as f64 + 1.0), y(best));
            if first {
                path.push_str(&format!("M{xx:.1},{yy:.1}"));
            } else {
                path.push_str(&format!(" H{xx:.1} V{yy:.1}"));
            }
        }
    }
    if !path.is_empty() {
        path.push_str(&format!(" H{:.1}", x(n)));
        s.push_str(&format!("<path d=\"{path}\" fill=\"none\" stroke=\"#1565c0\" stroke-width=\"2\"/>\n"));
    }
    for (i, e) in experiments.iter().enumerate() {
        let (xx, yy) = (x(i as f64 + 1.0), y(e.f));
        if e.feasible {
            s.push_str(&format!("<circle cx=\"{xx:.1}\" cy=\"{yy:.1}\" r=\"3.5\" fill=\"#2e7d32\"/>\n"));
        } else {
            s.push_str(&format!("<circle cx=\"{xx:.1}\" cy=\"{yy:.1}\" r=\"3.5\" fill=\"none\" stroke=\"#c62828\"/>\n"));
        }
    }
    // Legend.
    let ly = t + 4.0;
    let lx = w - r - 220.0;
    s.push_str(&format!(
        "<circle cx=\"{lx}\" cy=\"{ly}\" r=\"3.5\" fill=\"#2e7d32\"/><text x=\"{}\" y=\"{}\">feasible</text>\
         <circle cx=\"{}\" cy=\"{ly}\" r=\"3.5\" fill=\"none\" stroke=\"#c62828\"/><text x=\"{}\" y=\"{}\">infeasible</text>\
         <line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#1565c0\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">best</text>\n",
        lx + 7.0,
        ly + 4.0,
        lx + 75.0,
        lx + 82.0,
        ly + 4.0,
        lx + 158.0,
        ly,
        lx + 178.0,
        ly,
        lx + 183.0,
        ly + 4.0
    ));
    s.push_str("</svg>\n");
    s
}

/// A point in words, with units: "v 0.0100 (2.50 mm/s), f_n 0.50 N, k_z 400 N/m, ...".
pub fn point_text(problem: &ProcessProblem, x: &[f64]) -> String {
    match problem.process {
        Process::Sanding => format!(
            "v {:.4} ({:.2} mm/s), f_n {:.2} N, k_z {:.0} N/m, k_xy {:.0} N/m",
            x[0],
            x[0] * super::process::v_ref_mps() * 1e3,
            x[1],
            x[2],
            x[3]
        ),
        Process::Scrubbing => format!(
            "v {:.3} ({:.0} mm/s), f_n {:.2} N, k_x {:.0} N/m, f_x {:.2} Hz, A_x {:.2} N",
            x[0],
            x[0] * ScrubbingConfig::default().robot.v_ref_mps * 1e3,
            x[1],
            x[2],
            x[3],
            x[4]
        ),
    }
}

/// What the cell measured in a trial, in words: "Ra 8.10 µm, peak 93 °C" (", burnt").
pub fn outcome_text(problem: &ProcessProblem, m: &TrialMeasurement) -> String {
    match problem.process {
        Process::Sanding => format!(
            "Ra {:.2} µm, peak {:.0} °C{}",
            m.ra_after_m * 1e6,
            m.peak_temperature_c,
            if m.burnt { ", burnt" } else { "" }
        ),
        Process::Scrubbing => format!(
            "cleaned {:.3}, damaged {:.3}{}",
            m.cleaned_fraction,
            m.damaged_fraction,
            if m.damaged { ", damaged board" } else { "" }
        ),
    }
}

/// One trial's progress line: its parameters and what the cell measured.
pub fn trial_line(problem: &ProcessProblem, r: &TrialRecord) -> String {
    let outcome = outcome_text(problem, &r.measurement);
    format!("trial {} {} → {outcome}, force {:.2} N", r.trial_id, point_text(problem, &r.point), r.force_mean_n)
}

/// A learning run on the cell as Markdown: the problem, the parameters found, then every
/// trial with its parameters and outcome, recovered from the constraint values — sanding
/// Ra = Ra_th (1 − g₁), T = T_burn (1 − g₂); scrubbing Y = Y_th + g₁, damaged = 0.1 − g₂.
/// `confirmed`: the parameters found, run again on fresh patches — (feasible, outcome in words).
pub fn run_markdown(
    problem: &ProcessProblem,
    experiments: &[Experiment],
    stop: &str,
    wall_s: f64,
    confirmed: &[(bool, String)],
) -> String {
    let burn_c = super::process::burn_temp_c();
    let name = problem.process.name();
    let best = experiments.iter().filter(|e| e.feasible).min_by(|a, b| a.f.total_cmp(&b.f));
    let w = &problem.weights;
    let u = &problem.upper;
    let mut s = format!("# Learning {name} parameters on the cell\n\n");
    s.push_str(&match problem.process {
        Process::Sanding => format!(
            "Objective f = −{}·v/{} + {}·f_n/{} N + {}·k_z/{} N/m; constraints Ra ≤ {:.0} µm and no burn (peak below {burn_c:.0} °C).\n\n",
            w[0],
            u[0],
            w[1],
            u[1],
            w[2],
            u[2],
            problem.threshold * 1e6
        ),
        Process::Scrubbing => format!(
            "Objective f = −({}·v/{} + {}·(1 − f_n/{} N)); constraints cleaned fraction ≥ {} and at most 10 % of the stain's pixels scratched.\n\n",
            w[0], u[0], w[1], u[1], problem.threshold
        ),
    });
    let outcome = |e: &Experiment| -> [String; 2] {
        match problem.process {
            Process::Sanding => {
                let peak = burn_c * (1.0 - e.g[1]);
                [
                    format!("{:.2}", problem.threshold * (1.0 - e.g[0]) * 1e6),
                    if e.g[1] < 0.0 && peak < burn_c { "burnt".to_string() } else { format!("{peak:.0}") },
                ]
            }
            Process::Scrubbing => [format!("{:.3}", problem.threshold + e.g[0]), format!("{:.3}", 0.1 - e.g[1])],
        }
    };
    let heads = match problem.process {
        Process::Sanding => ["Ra (µm)", "peak (°C)"],
        Process::Scrubbing => ["cleaned", "damaged"],
    };
    match best {
        Some(b) => s.push_str(&format!(
            "**Found** (trial {} of {}): {}; f = {:.4}, {}.\n\n",
            b.index + 1,
            experiments.len(),
            point_text(problem, &b.point),
            b.f,
            match problem.process {
                Process::Sanding => format!("Ra {} µm", outcome(b)[0]),
                Process::Scrubbing => format!("cleaned fraction {}", outcome(b)[0]),
            }
        )),
        None => s.push_str(&format!("**No feasible trial** in {}.\n\n", experiments.len())),
    }
    if !confirmed.is_empty() {
        let ok = confirmed.iter().filter(|c| c.0).count();
        let each: Vec<String> = confirmed.iter().map(|(f, w)| format!("{w} ({})", if *f { "meets" } else { "fails" })).collect();
        s.push_str(&format!(
            "**Confirmed** on {ok} of {} fresh patches (the same parameters again): {}.\n\n",
            confirmed.len(),
            each.join("; ")
        ));
    }
    s.push_str(&format!(
        "{} trials ({stop}); this run took {wall_s:.0} s (resumed trials are not run again). Convergence plot: closed-loop-{name}.svg.\n\n",
        experiments.len()
    ));
    s.push_str("| trial | phase |");
    for n in &problem.names {
        s.push_str(&format!(" {n} |"));
    }
    s.push_str(&format!(" {} | {} | feasible | f | best so far |\n|---|---|", heads[0], heads[1]));
    s.push_str(&"---|".repeat(problem.names.len() + 5));
    s.push('\n');
    let mut so_far = f64::INFINITY;
    for e in experiments {
        if e.feasible {
            so_far = so_far.min(e.f);
        }
        s.push_str(&format!("| {} | {} |", e.index + 1, if e.phase == Phase::Design { "design" } else { "refine" }));
        for (j, v) in e.point.iter().enumerate() {
            // Speeds with four decimals, forces and frequencies with two, stiffnesses whole.
            let text = if j == 0 {
                format!("{v:.4}")
            } else if problem.names[j].contains("per_m") {
                format!("{v:.0}")
            } else {
                format!("{v:.2}")
            };
            s.push_str(&format!(" {text} |"));
        }
        let [a, b] = outcome(e);
        s.push_str(&format!(
            " {a} | {b} | {} | {:.4} | {} |\n",
            if e.feasible { "yes" } else { "no" },
            e.f,
            if so_far.is_finite() { format!("{so_far:.4}") } else { "–".into() }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp(i: usize, f: f64, feasible: bool, phase: Phase) -> Experiment {
        Experiment { index: i, phase, point: vec![0.0], f, g: vec![0.0], feasible, resolution: 0.5 }
    }

    #[test]
    fn the_plot_shows_every_trial_and_the_best_so_far() {
        let e = vec![
            exp(0, 1.0, true, Phase::Design),
            exp(1, 0.5, false, Phase::Design),
            exp(2, 0.8, true, Phase::Refine),
            exp(3, 0.9, true, Phase::Refine),
        ];
        let svg = convergence_svg(&e, "a <test>");
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("fill=\"#2e7d32\"/>").count(), 3 + 1, "three feasible dots and the legend's");
        assert_eq!(svg.matches("stroke=\"#c62828\"/>").count(), 1 + 1);
        assert!(svg.contains("a &lt;test&gt;"));
        assert!(svg.contains("design | refining"));
        // The best line steps down once (1.0 → 0.8) and then runs to the end.
        let path = svg.split("<path d=\"").nth(1).unwrap().split('"').next().unwrap();
        assert_eq!(path.matches('V').count(), 1, "{path}");
        // Empty and flat inputs still give a valid document.
        assert!(convergence_svg(&[], "empty").contains("</svg>"));
        assert!(convergence_svg(&[exp(0, 2.0, true, Phase::Design)], "one").contains("<circle"));
    }

    #[test]
    fn the_sanding_table_recovers_ra_and_temperature() {
        let p = ProcessProblem::sanding();
        let mut e = exp(0, -0.05, true, Phase::Design);
        e.point = vec![0.01, 0.5, 400.0, 800.0];
        e.g = vec![0.2, 0.3];
        let md = run_markdown(&p, &[e], "budget spent", 12.0, &[(true, "Ra 8.10 µm".into()), (false, "Ra 10.30 µm".into())]);
        assert!(md.contains("| 1 | design | 0.0100 | 0.50 | 400 | 800 | 8.00 | 77 | yes | -0.0500 | -0.0500 |"), "{md}");
        assert!(md.contains("**Found** (trial 1 of 1)"), "{md}");
        assert!(md.contains("**Confirmed** on 1 of 2 fresh patches"), "{md}");
        assert!(md.contains("Ra 10.30 µm (fails)"), "{md}");
    }

    #[test]
    fn the_scrubbing_table_recovers_the_cleaned_and_damaged_fractions() {
        let p = ProcessProblem::scrubbing();
        let mut e = exp(0, -0.9, true, Phase::Refine);
        e.point = vec![0.3, 11.25, 3500.0, 3.0, 5.0];
        e.g = vec![0.02, 0.07];
        let md = run_markdown(&p, &[e], "converged", 1.0, &[]);
        assert!(!md.contains("Confirmed"));
        assert!(
            md.contains("| 1 | refine | 0.3000 | 11.25 | 3500 | 3.00 | 5.00 | 0.980 | 0.030 | yes | -0.9000 | -0.9000 |"),
            "{md}"
        );
        assert!(md.contains("f_x 3.00 Hz, A_x 5.00 N"), "{md}");
        assert_eq!(md.lines().filter(|l| l.starts_with("|---")).count(), 1);
        assert_eq!(md.lines().find(|l| l.starts_with("|---")).unwrap().matches('|').count(), 13);
    }

    #[test]
    fn ticks_are_round() {
        assert_eq!(tick_step(10.0), 2.0);
        assert_eq!(tick_step(0.3), 0.05);
        assert_eq!(tick_step(60.0), 10.0);
    }
}
