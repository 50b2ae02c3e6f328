//! The convergence plot of a learning run (SVG, like Fig 7.10 and 7.13): every experiment's
//! objective, feasible or not, and the best feasible value so far.
//!
//! Owns: presentation only. Plain SVG text, no plotting dependency.

use super::learner::{Experiment, Phase};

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

#[cfg(test)]
mod tests {
    use super::*;

    fn exp(i: usize, f: f64, feasible: bool, phase: Phase) -> Experiment {
        Experiment { index: i, phase, point: vec![0.0], f, g: vec![0.0], feasible, resolution: 0.5, failed: None }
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
    fn ticks_are_round() {
        assert_eq!(tick_step(10.0), 2.0);
        assert_eq!(tick_step(0.3), 0.05);
        assert_eq!(tick_step(60.0), 10.0);
    }
}
