//! Prints every experiment of one learner run on a test problem (debugging aid):
//! `cargo run --release -p planner --example learn_trace -- TP3 [seed]`.
use planner::learn::ProblemOracle;
use planner::learn::{self as learner, Event};
use planner::learn::{Learner, Settings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let p = planner::learn::test_problem(args.get(1).map_or("TP3", |s| s)).expect("problem name");
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let spec = p.spec(seed);
    let mut l = Learner::new(spec, Settings::default()).unwrap();
    let mut o = ProblemOracle::new(&p);
    learner::run(&mut l, &mut o, Vec::new(), &mut |_| Ok(()), &mut |l, ev| {
        if let Event::Ran(e) = ev {
            let s = l.stats();
            println!(
                "{:3} {:?} x={:?} f={:.5} feas={} res={} | cands {} pruned {} p_imp {:.2e} best {:?}",
                e.index,
                e.phase,
                e.point.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>(),
                e.f,
                e.feasible,
                e.resolution,
                s.candidates,
                s.pruned,
                s.p_improve,
                l.best().map(|b| b.f)
            );
        }
    })
    .unwrap();
}
