//! Cost of preparing a trajectory in-process with warm caches (a development aid for the
//! latency suite's `validate / limits / install` columns): the suite's limit-timed
//! trajectories, validated, installed and limit-checked many times.
//!
//! `cargo run --release -p cell-lab --example install_cost`
use executor::interpolator::Prepared;
use lab::latency::{bench_limits, sample_trajectory};
use shared::msg::{StartPolicy, Trajectory};

fn main() {
    for (n, nc) in [(13usize, 85usize), (21, 400)] {
        let limits = bench_limits(n);
        let (sp, names, timing) = sample_trajectory(n, nc, &limits);
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let mut msg = Trajectory::boxed();
        msg.fill(&sp, &refs, timing, StartPolicy::Now).unwrap();
        let mut p = Prepared::with_capacity(shared::msg::MAX_CTRL);
        let reps = 2000;
        let time = |f: &mut dyn FnMut()| {
            let t = std::time::Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() / reps as f64 * 1e6
        };
        let v = time(&mut || msg.validate().unwrap());
        let l = time(&mut || p.load(&msg, &names).unwrap());
        let c = time(&mut || p.check_limits(&limits).unwrap());
        println!("{n}x{nc}: validate {v:.2} µs, install {l:.2} µs, limits {c:.2} µs");
    }
}
