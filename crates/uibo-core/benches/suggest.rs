//! One planning step with fixed hyperparameters at n = 100 and n = 2000 observations, for BO,
//! UBO and UIBO with DUCB (the targets: under 5 ms at n = 100 and under 100 ms at
//! n = 2000). Observations are uniform in the unit square with localisation variance 0.07².
//!
//! `step`: what a robot does each iteration — tell the planner one new observation, then ask
//! for the next target (the planner's scan cache is warm from the previous step, as in a run).
//! `suggest`: ask again without a new observation.
//! Nothing is written to the working directory beyond criterion's own target/ output.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;
use uibo_core::planner::Method;
use uibo_core::{GpParams, Planner, PlannerConfig, SquaredExponential};

fn planner(method: Method, n: usize) -> Planner<SquaredExponential> {
    let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(), 0.1)
        .with_mean(3.0)
        .check()
        .unwrap();
    let config = PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)]).with_method(method);
    let mut planner = Planner::new(config).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let cov = DMatrix::from_diagonal_element(2, 2, 0.07 * 0.07);
    for _ in 0..n {
        let x = [rng.random::<f64>(), rng.random::<f64>()];
        let z = 3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos() + 0.1 * rng.random::<f64>();
        planner.observe_with_covariance(&x, &cov, z).unwrap();
    }
    planner
}

fn suggest(c: &mut Criterion) {
    let mut group = c.benchmark_group("suggest");
    for n in [100usize, 2000] {
        if n > 1000 {
            group.sample_size(10);
        }
        for method in [Method::Bo, Method::Ubo, Method::Uibo] {
            let p = planner(method, n);
            p.suggest(&[0.5, 0.5]).unwrap(); // warm the scan cache, as the previous step would
            let cov = DMatrix::from_diagonal_element(2, 2, 0.07 * 0.07);
            group.bench_with_input(BenchmarkId::new(format!("step/{method}"), n), &p, |b, p| {
                b.iter_batched(
                    || p.clone(),
                    |mut p| {
                        p.observe_with_covariance(&[0.31, 0.62], &cov, 3.2).unwrap();
                        black_box(p.suggest(black_box(&[0.31, 0.62])).unwrap())
                    },
                    criterion::BatchSize::LargeInput,
                )
            });
            group.bench_with_input(
                BenchmarkId::new(format!("suggest/{method}"), n),
                &p,
                |b, p| b.iter(|| black_box(p.suggest(black_box(&[0.5, 0.5])).unwrap())),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, suggest);
criterion_main!(benches);
