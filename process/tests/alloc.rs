//! The process patches' `step` is real-time safe: after `new`, thousands of contact steps
//! (removal, heat, scratching) allocate nothing. A counting global allocator counts this
//! thread's allocations.

use process_sim::sanding::{SandingConfig, SandingPatch};
use process_sim::scrubbing::{ScrubbingConfig, StainPatch};
use process_sim::{ImpedanceAxis, ToolState};

// The workspace's counting allocator (test-support): this thread's allocations.
#[global_allocator]
static GLOBAL: test_support::CountingAlloc = test_support::CountingAlloc;

fn allocs() -> usize {
    test_support::allocation_count()
}

#[test]
fn sanding_step_does_not_allocate() {
    let mut patch = SandingPatch::new(&SandingConfig::default(), 3).unwrap();
    let mut z = ImpedanceAxis::new(4.0, 400.0, 0.7, 0.0);
    let (mut x, mut vx, dt) = (3e-3, 5e-3, 1e-3);
    let mut touching = 0;
    let before = allocs();
    for _ in 0..8000 {
        if (x > 21e-3 && vx > 0.0) || (x < 3e-3 && vx < 0.0) {
            vx = -vx;
        }
        x += vx * dt;
        let f = patch.step(dt, &ToolState { pos_m: [x, 0.0, z.pos_m], vel_mps: [vx, 0.0, z.vel_mps] }, 6000.0);
        touching += (f.normal_n > 0.0) as usize;
        z.step(dt, 0.0, 0.0, f.normal_n - 1.0);
    }
    assert_eq!(allocs() - before, 0, "sanding step allocated");
    assert!(touching > 6000, "the drum was in contact ({touching} steps)");
    assert!(patch.peak_temp_c() > patch.config().ambient_c, "and heated the part");
}

#[test]
fn scrubbing_step_does_not_allocate() {
    let mut board = StainPatch::new(&ScrubbingConfig::default(), 3).unwrap();
    let mut z = ImpedanceAxis::new(4.0, 2000.0, 0.7, 0.0);
    let (mut x, mut vx, dt) = (-20e-3f64, 0.075f64, 1e-3);
    let mut touching = 0;
    let before = allocs();
    for _ in 0..8000 {
        if x.abs() > 20e-3 && x * vx > 0.0 {
            vx = -vx;
        }
        x += vx * dt;
        let f = board.step(dt, &ToolState { pos_m: [x, 0.0, z.pos_m], vel_mps: [vx, 0.0, z.vel_mps] });
        touching += (f.normal_n > 0.0) as usize;
        z.step(dt, 0.0, 0.0, f.normal_n - 20.0);
    }
    assert_eq!(allocs() - before, 0, "scrubbing step allocated");
    assert!(touching > 6000, "the pad was in contact ({touching} steps)");
    assert!(board.stain_at(0.0, 0.0) < 1e-6, "and cleaned the centre");
}
