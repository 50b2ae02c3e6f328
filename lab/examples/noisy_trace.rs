//! Every trial of one noisy-mode learner run on the simulated sanding cell, with the
//! recommendation and the fitted scatter after each (debugging aid):
//! `cargo run --release -p cell-lab --example noisy_trace -- [seed] [budget]`.
use lab::grid::SimProcessOracle;
use planner::job::ProcessProblem;
use planner::learn::{self as learner, Event, Learner, Settings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let budget = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(50);
    let problem = ProcessProblem::sanding();
    let job = planner::job::Job::load(shared::embedded::FileRef::default_job()).unwrap();
    let cells = lab::cell_trials::CellTrials::new(job);
    let mut l = Learner::new(problem.spec(budget, seed), Settings::default()).unwrap();
    let mut o = SimProcessOracle::new(&problem, &cells, seed);
    learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |l, ev| {
        if let Event::Ran(e) = ev {
            let r = l.last_recommendation();
            println!(
                "{:2} {:?} x=[{}] f={:.4} g=[{:.3}, {:.3}] | rec {} | noise {:?}",
                e.index,
                e.phase,
                e.point.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", "),
                e.f,
                e.g[0],
                e.g[1],
                r.map_or("none".into(), |r| format!(
                    "f {:.4} p {:.3} {}/{} at {}",
                    r.f,
                    r.p_feasible.unwrap_or(f64::NAN),
                    r.passed,
                    r.trials,
                    r.index
                )),
                l.noise_sd().map(|v| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>())
            );
        }
    })
    .unwrap();
    println!("final: {:?}", l.recommend().unwrap());
}
