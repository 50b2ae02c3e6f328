//! Cost of the blend check on the real-time thread (issue 12, item 4), against the loop's own
//! per-cycle work measured in the same run: `Interpolator::offer` of a blend (accepted; and
//! refused at once), as ratios to one `Interpolator::sample` while blending, on the latency
//! suite's limit-timed trajectories. Also the motion bounds the check needs, made on ingest
//! (`Prepared::compute_endpoints`), as a ratio to ingest's limit check of the same trajectory
//! (`Prepared::check_limits`).
//!
//! `cargo run --release -p cell-lab --example blend_cost`
use executor::interpolator::{Interpolator, Prepared, StartTolerances};
use lab::latency::{bench_limits, sample_trajectory};
use shared::msg::{StartPolicy, Trajectory};

fn main() {
    for (n, nc) in [(13usize, 85usize), (21, 400)] {
        let limits = bench_limits(n);
        let (sp, names, timing) = sample_trajectory(n, nc, &limits);
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let mut slots = Vec::new();
        for (id, start) in
            [(1, StartPolicy::Now), (2, StartPolicy::Blend { blend_s: 0.5 }), (3, StartPolicy::Blend { blend_s: 0.01 })]
        {
            let mut msg = Trajectory::boxed();
            msg.fill(&sp, &refs, timing, start).unwrap();
            msg.header.trajectory_id = id;
            let mut p = Prepared::with_capacity(shared::msg::MAX_CTRL);
            p.load(&msg, &names).unwrap();
            slots.push(p);
        }
        let tol = StartTolerances { position: 1e-3, velocity: 1e-2 };
        // From rest at the start (the move itself blended in over 0.5 s: accepted), and from
        // mid-motion back to the start in 10 ms (refused).
        let q0: Vec<f64> = slots[0].q_start[..n].to_vec();
        let rest = Interpolator::new(&q0, &limits, tol, 2.0);
        let mut moving = rest.clone();
        moving.offer(0, &slots, 0.0, 0.0).unwrap();
        let tm = 0.5 * timing.duration_s;
        moving.sample(tm, &slots);
        let reps = 2000;
        let time = |f: &mut dyn FnMut()| {
            let t = std::time::Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() / reps as f64 * 1e9
        };
        let mut ok = 0;
        let accept = time(&mut || {
            let mut it = rest.clone();
            ok += it.offer(1, &slots, 0.0, 0.0).is_ok() as usize;
            std::hint::black_box(&it);
        });
        let mut refused = 0;
        let refuse = time(&mut || {
            let mut it = moving.clone();
            refused += it.offer(2, &slots, tm, 0.0).is_err() as usize;
            std::hint::black_box(&it);
        });
        // Baselines: the clone alone, and one sample during the blend.
        let clone = time(&mut || {
            std::hint::black_box(rest.clone());
        });
        let mut blending = rest.clone();
        blending.offer(1, &slots, 0.0, 0.0).unwrap();
        let mut k = 0u64;
        let sample = time(&mut || {
            k += 1;
            std::hint::black_box(blending.sample((k % 400) as f64 * 1e-3, &slots));
        });
        let mut p = slots[0].clone();
        let mut msg = Trajectory::boxed();
        msg.fill(&sp, &refs, timing, StartPolicy::Now).unwrap();
        p.load(&msg, &names).unwrap();
        let check = time(&mut || p.check_limits(&limits).unwrap());
        let bounds = time(&mut || p.compute_endpoints());
        let (a, r) = (accept - clone, refuse - clone);
        println!(
            "{n}x{nc}: blend offer accepted {a:.0} ns ({:.1} samples; {ok}/{reps} accepted), refused {r:.0} ns ({:.1} samples; {refused}/{reps} refused); \
             sample while blending {sample:.0} ns; endpoints + bounds {bounds:.0} ns = {:.2} x the limit check ({check:.0} ns)",
            a / sample,
            r / sample,
            bounds / check
        );
    }
}
