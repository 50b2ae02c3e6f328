//! One learner iteration (GP fits + eq 7.2–7.4 ranking + Algorithm 15) at 100 tested points
//! and 10 000 candidates, and its parts: `cargo bench -p planner --bench learner_iteration`.
//!
//! The problem is the sanding case's shape: d = 4, two black-box constraints (smooth test
//! functions), tested points and candidates drawn uniformly in the box.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use planner::learn::{Gp, GpSettings, PredictScratch};
use planner::learn::{LearnError, Learner, Oracle, Outcome, Settings, Spec};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const DIM: usize = 4;

fn constraints(x: &[f64]) -> Vec<f64> {
    vec![(3.0 * x[0]).sin() + x[1] * x[2] - 0.3, 1.0 - (x[0] - 0.4).powi(2) - 2.0 * (x[3] - 0.6).powi(2) - 0.5 * x[1]]
}

fn objective(x: &[f64]) -> f64 {
    -x[0] + 0.5 * x[1] + 0.2 * x[2]
}

struct Cheap;

impl Oracle for Cheap {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| objective(p)).collect())
    }
    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        Ok(Outcome { f: objective(x), g: constraints(x) })
    }
}

fn learner(tested: usize, candidates: usize) -> Learner {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let spec =
        Spec { lower: vec![0.0; DIM], upper: vec![1.0; DIM], n_constraints: 2, budget: 1000, seed: 1, ..Default::default() };
    let mut l = Learner::new(spec, Settings { diagonal: 0, ..Settings::default() }).unwrap();
    for _ in 0..tested {
        let x: Vec<f64> = (0..DIM).map(|_| rng.random_range(0.0..1.0)).collect();
        l.record(&x, Outcome { f: objective(&x), g: constraints(&x) }).unwrap();
    }
    // The tested points' own neighbours, topped up with random points to `candidates`.
    while l.candidate_count() < candidates {
        let x: Vec<f64> = (0..DIM).map(|_| rng.random_range(0.0..1.0)).collect();
        l.add_candidates(&[x], 1.0 / 64.0).unwrap();
    }
    assert_eq!(l.candidate_count(), candidates);
    l
}

fn bench(c: &mut Criterion) {
    let base = learner(100, 10_000);
    c.bench_function("learner_iteration/100_tested_10000_candidates", |b| {
        b.iter_batched(|| base.clone(), |mut l| l.propose(&mut Cheap).unwrap(), BatchSize::LargeInput)
    });

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let x: Vec<f64> = (0..100 * DIM).map(|_| rng.random_range(0.0..1.0)).collect();
    let y: Vec<f64> = (0..100).map(|j| constraints(&x[j * DIM..(j + 1) * DIM])[0]).collect();
    let settings = GpSettings::default();
    c.bench_function("gp_fit_marginal_likelihood/100_points_4d", |b| {
        b.iter(|| Gp::fit(&x, DIM, &y, &settings, None, true).unwrap())
    });
    let gp = Gp::fit(&x, DIM, &y, &settings, None, true).unwrap();
    let cands: Vec<f64> = (0..10_000 * DIM).map(|_| rng.random_range(0.0..1.0)).collect();
    c.bench_function("gp_predict/100_points_10000_candidates", |b| {
        b.iter(|| {
            let mut s = PredictScratch::default();
            (0..10_000).map(|i| gp.predict(&cands[i * DIM..(i + 1) * DIM], &mut s).1).sum::<f64>()
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
