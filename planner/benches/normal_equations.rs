//! Why the optimiser solves banded normal equations (pathcon::band): one LM step's
//! factor-and-solve for N = N_cp × n unknowns with the cubic spline's half bandwidth
//! w = 4n − 1, banded Cholesky against nalgebra's dense Cholesky of the same matrix, at the
//! sizes the scenarios reach (13 joints × 37 control points, 21 joints × 60) and beyond.
//! Run: `cargo bench -p planner --bench normal_equations`.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use planner::pathcon::Band;

/// A symmetric positive definite banded matrix like JᵀJ + λD.
fn system(n_joints: usize, n_ctrl: usize) -> (Band, DMatrix<f64>, Vec<f64>) {
    let n = n_joints * n_ctrl;
    let w = 4 * n_joints - 1;
    let mut b = Band::zeros(n, w);
    let mut d = DMatrix::zeros(n, n);
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for i in 0..n {
        for j in i..(i + w + 1).min(n) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = if i == j { 4.0 * w as f64 } else { (x % 1000) as f64 / 1000.0 - 0.5 };
            b.add(i, j, v);
            d[(i, j)] = v;
            d[(j, i)] = v;
        }
    }
    let rhs = (0..n).map(|i| (i as f64 * 0.1).sin()).collect();
    (b, d, rhs)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("lm_step_solve");
    for (joints, ctrl) in [(13usize, 37usize), (21, 60), (13, 150)] {
        let (band, dense, rhs) = system(joints, ctrl);
        let label = format!("{joints}x{ctrl}");
        g.bench_with_input(BenchmarkId::new("banded", &label), &(), |bch, _| {
            bch.iter(|| {
                let mut f = band.clone();
                f.cholesky().unwrap();
                let mut x = rhs.clone();
                f.solve(&mut x);
                black_box(x)
            })
        });
        g.bench_with_input(BenchmarkId::new("dense", &label), &(), |bch, _| {
            bch.iter(|| {
                let ch = dense.clone().cholesky().unwrap();
                black_box(ch.solve(&DVector::from_column_slice(&rhs)))
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
