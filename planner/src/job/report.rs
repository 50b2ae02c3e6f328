//! The job's reports in words and Markdown: a process point with units, a trial's outcome,
//! one progress line per trial, and a learning run's table of trials.
//!
//! Owns: presentation only.

use shared::process::ProcessKind;

use super::problem::{ProcessPoint, ProcessProblem};
use super::trial::{TrialMeasurement, TrialRecord};
use crate::learn::Experiment;
use crate::learn::Recommendation;

/// A point in words, with units: "v 0.0100 (2.50 mm/s), f_n 0.50 N, k_z 400 N/m, ...".
pub fn point_text(problem: &ProcessProblem, x: &[f64]) -> String {
    let mm_s = |v: f64| v * problem.v_ref_mps * 1e3;
    match problem.point(x) {
        Some(ProcessPoint::Sanding(p)) => format!(
            "v {:.4} ({:.2} mm/s), f_n {:.2} N, k_z {:.0} N/m, k_xy {:.0} N/m",
            p.v,
            mm_s(p.v),
            p.normal_force_n,
            p.k_z_n_per_m,
            p.k_xy_n_per_m
        ),
        Some(ProcessPoint::Scrubbing(p)) => format!(
            "v {:.3} ({:.0} mm/s), f_n {:.2} N, k_x {:.0} N/m, f_x {:.2} Hz, A_x {:.2} N",
            p.v,
            mm_s(p.v),
            p.normal_force_n,
            p.k_x_n_per_m,
            p.osc_freq_hz,
            p.osc_amp_n
        ),
        None => format!("{x:?} (not a {} point)", problem.process),
    }
}

/// What the cell measured in a trial, in words: "Ra 8.10 µm, peak 93 °C" (", burnt").
pub fn outcome_text(problem: &ProcessProblem, m: &TrialMeasurement) -> String {
    match problem.process {
        ProcessKind::Sanding => format!(
            "Ra {:.2} µm, peak {:.0} °C{}",
            m.ra_after_m * 1e6,
            m.peak_temperature_c,
            if m.burnt { ", burnt" } else { "" }
        ),
        ProcessKind::Scrubbing => format!(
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
/// Ra = Ra_th e^(−g₁), T = T_burn (1 − g₂); scrubbing Y = Y_th + g₁, damaged = D_max − g₂.
/// `confirmed`: the parameters found, run again on fresh patches — (feasible, outcome in words).
/// `recommended`: the learner's recommendation, if any.
pub fn run_markdown(
    problem: &ProcessProblem,
    experiments: &[Experiment],
    stop: &str,
    wall_s: f64,
    confirmed: &[(bool, String)],
    recommended: Option<&Recommendation>,
) -> String {
    let burn_c = problem.limit;
    let name = problem.process.name();
    let damaged_max = problem.limit;
    let best = experiments.iter().filter(|e| e.feasible).min_by(|a, b| a.f.total_cmp(&b.f));
    let w = &problem.weights;
    let u = &problem.upper;
    let mut s = format!("# Learning {name} parameters on the cell\n\n");
    s.push_str(&match problem.process {
        ProcessKind::Sanding => format!(
            "Objective f = −{}·v/{} + {}·f_n/{} N + {}·k_z/{} N/m; constraints Ra ≤ {:.0} µm and no burn (peak below {burn_c:.0} °C).\n\n",
            w[0],
            u[0],
            w[1],
            u[1],
            w[2],
            u[2],
            problem.threshold * 1e6
        ),
        ProcessKind::Scrubbing => format!(
            "Objective f = −({}·v/{} + {}·(1 − f_n/{} N)); constraints cleaned fraction ≥ {} and at most {:.0} % of the stain's pixels scratched.\n\n",
            w[0], u[0], w[1], u[1], problem.threshold, damaged_max * 1e2
        ),
    });
    let outcome = |e: &Experiment| -> [String; 2] {
        match problem.process {
            ProcessKind::Sanding => {
                let peak = burn_c * (1.0 - e.g[1]);
                [
                    format!("{:.2}", problem.threshold * (-e.g[0]).exp() * 1e6),
                    if e.g[1] < 0.0 && peak < burn_c { "burnt".to_string() } else { format!("{peak:.0}") },
                ]
            }
            ProcessKind::Scrubbing => [format!("{:.3}", problem.threshold + e.g[0]), format!("{:.3}", problem.limit - e.g[1])],
        }
    };
    let heads = match problem.process {
        ProcessKind::Sanding => ["Ra (µm)", "peak (°C)"],
        ProcessKind::Scrubbing => ["cleaned", "damaged"],
    };
    if let Some(r) = recommended {
        s.push_str(&format!(
            "**Recommended**{}: {}; f = {:.4}. Predicted to meet every constraint on the next patch with probability {} (asked: ≥ {:.2}); tested {} times, {} passed (first at trial {}).\n\n",
            if r.confident { "" } else { " (not yet sure: the best guess; more trials would settle it)" },
            point_text(problem, &r.point),
            r.f,
            r.p_feasible.map_or("1 (one measurement, deterministic mode)".to_string(), |p| format!("{p:.3}")),
            1.0 - problem.alpha,
            r.trials,
            r.passed,
            r.index + 1
        ));
    } else {
        s.push_str(&format!(
            "**Nothing recommended**: no tested point is predicted to pass {:.0} % of patches yet.\n\n",
            (1.0 - problem.alpha) * 100.0
        ));
    }
    match best {
        Some(b) => s.push_str(&format!(
            "**Best single trial** (trial {} of {}; one patch's luck): {}; f = {:.4}, {}.\n\n",
            b.index + 1,
            experiments.len(),
            point_text(problem, &b.point),
            b.f,
            match problem.process {
                ProcessKind::Sanding => format!("Ra {} µm", outcome(b)[0]),
                ProcessKind::Scrubbing => format!("cleaned fraction {}", outcome(b)[0]),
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
        s.push_str(&format!("| {} | {} |", e.index + 1, e.phase.name()));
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

/// A planned raster in words (the path planner's summary line).
pub fn raster_summary(r: &crate::pathcon::PlanReport) -> String {
    crate::pathcon::summary(r)
}

/// What the executor measured during a raster run, in one line.
pub fn execution_summary(r: &crate::link::ExecReport) -> String {
    format!(
        "executed: approach {:.1} s, raster {:.1} s; force {:.1} N mean (set {:.1} N), {:.1} N peak, {:.2} N RMS error; tool within {:.2} mm of the plan (RMS {:.2} mm); {} missed deadlines",
        r.approach_s,
        r.raster_s,
        r.force_mean_n,
        r.force_setpoint_n,
        r.force_max_n,
        r.force_rms_error_n,
        r.path_error_max_m * 1e3,
        r.path_error_rms_m * 1e3,
        r.deadline_misses
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::Phase;

    fn exp(i: usize, f: f64, feasible: bool, phase: Phase) -> Experiment {
        Experiment { index: i, phase, point: vec![0.0], f, g: vec![0.0], feasible, resolution: 0.5, failed: None }
    }

    #[test]
    fn the_sanding_table_recovers_ra_and_temperature() {
        let p = ProcessProblem::sanding();
        let mut e = exp(0, -0.05, true, Phase::Design);
        e.point = vec![0.01, 0.5, 400.0, 800.0];
        // Ra = 10 µm · e^(−g₁) = 8 µm.
        e.g = vec![(10.0f64 / 8.0).ln(), 0.3];
        let md =
            run_markdown(&p, &[e], "budget spent", 12.0, &[(true, "Ra 8.10 µm".into()), (false, "Ra 10.30 µm".into())], None);
        assert!(md.contains("| 1 | design | 0.0100 | 0.50 | 400 | 800 | 8.00 | 77 | yes | -0.0500 | -0.0500 |"), "{md}");
        assert!(md.contains("**Best single trial** (trial 1 of 1"), "{md}");
        assert!(md.contains("**Confirmed** on 1 of 2 fresh patches"), "{md}");
        assert!(md.contains("Ra 10.30 µm (fails)"), "{md}");
    }

    #[test]
    fn the_scrubbing_table_recovers_the_cleaned_and_damaged_fractions() {
        let p = ProcessProblem::scrubbing();
        let mut e = exp(0, -0.9, true, Phase::Refine);
        e.point = vec![0.3, 11.25, 3500.0, 3.0, 5.0];
        e.g = vec![0.02, 0.07];
        let md = run_markdown(&p, &[e], "converged", 1.0, &[], None);
        assert!(!md.contains("Confirmed"));
        assert!(
            md.contains("| 1 | refine | 0.3000 | 11.25 | 3500 | 3.00 | 5.00 | 0.980 | 0.030 | yes | -0.9000 | -0.9000 |"),
            "{md}"
        );
        assert!(md.contains("f_x 3.00 Hz, A_x 5.00 N"), "{md}");
        assert_eq!(md.lines().filter(|l| l.starts_with("|---")).count(), 1);
        assert_eq!(md.lines().find(|l| l.starts_with("|---")).unwrap().matches('|').count(), 13);
    }
}
