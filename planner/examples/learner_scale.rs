//! One learner iteration at scale: TP12 (d = 7, 11 constraints) run to 250 experiments,
//! timing every refining iteration (the whole proposal: candidates, GP fits, ranking,
//! pruning), with the hyperparameter refits
//! staggered (the default: at most one GP refitted per iteration) and, as the same-run
//! baseline, every due GP refitted at once (`refit_all`, the first version):
//! `cargo run --release -p planner --example learner_scale [seeds]`.
use planner::learn::ProblemOracle;
use planner::learn::{self as learner, Event, Learner, Settings};

/// Per refining iteration: tested points, the whole proposal (s), whether a GP was refitted,
/// and the time spent fitting (s).
type Times = Vec<(usize, f64, bool, f64)>;

fn run(refit_all: bool, seed: u64) -> Times {
    let p = planner::learn::test_problem("TP12").expect("TP12");
    let spec = planner::learn::Spec { budget: 250, ..p.spec(seed) };
    let mut l = Learner::new(spec, Settings { refit_all, ..Settings::default() }).unwrap();
    let mut o = ProblemOracle::new(&p);
    let mut times = Vec::new();
    // The whole proposal: from one experiment's record to the next's (the test function
    // itself costs microseconds).
    let mut last = std::time::Instant::now();
    learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |l, ev| {
        if let Event::Ran(e) = ev {
            if e.phase == learner::Phase::Refine {
                let s = l.stats();
                times.push((s.tested, last.elapsed().as_secs_f64(), s.refit, s.fit_s));
            }
            last = std::time::Instant::now();
        }
    })
    .unwrap();
    times
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn summary(name: &str, t: &Times) -> (f64, f64) {
    let late: Vec<f64> = t.iter().filter(|x| x.0 >= 200).map(|x| x.1).collect();
    let max_all = t.iter().map(|x| x.1).fold(0.0, f64::max);
    let max = late.iter().copied().fold(0.0, f64::max);
    let med = median(late);
    // Conditioning all 11 GPs on the data with their hyperparameters kept (no refit).
    let condition = median(t.iter().filter(|x| x.0 >= 200 && !x.2).map(|x| x.3).collect());
    println!(
        "{name:>10}: iterations at 200–249 points: median {:.0} ms, max {:.0} ms; longest of the run {:.0} ms; {} refits; conditioning 11 GPs without a refit: median {:.1} ms",
        med * 1e3,
        max * 1e3,
        max_all * 1e3,
        t.iter().filter(|x| x.2).count(),
        condition * 1e3
    );
    (med, max)
}

fn main() {
    let seeds: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    println!("{}; TP12, d = 7, 11 constraints, 250 experiments", shared::host::machine());
    for seed in 0..seeds {
        println!("seed {seed}");
        let staggered = summary("staggered", &run(false, seed));
        let all = summary("refit all", &run(true, seed));
        println!("     ratio: median {:.2}×, max {:.2}× (refit all ÷ staggered)", all.0 / staggered.0, all.1 / staggered.1);
    }
}
