//! Criterion benchmarks of the sparse GP at a long mission's scale (D = 2, a 100 m × 100 m
//! field, l = 3 m, diagonal input covariances of 0.5 m std, noise 0.1):
//!
//! * `sparse/add`: 20,000 observations streamed into a model on a grid every 0.7 lengthscales
//!   (49 × 49 = 2,401 inducing points), for each input model (throughput per observation);
//! * `sparse/refresh_map`: after one more observation, the posterior refresh plus a 100 × 100
//!   map (mean and std) at M = 1,024 (32 × 32).
//!
//! Run: `cargo bench -p uibo-core --bench sparse`. The 10⁶-observation run and the comparison
//! with the exact GP are examples (`sparse_scale`, `sparse_vs_exact`).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;
use uibo_core::sparse::{InducingGrid, InputModel, SparseGp};
use uibo_core::{GaussianInput, Inputs, SquaredExponential};

fn observations(n: usize, seed: u64) -> Vec<(GaussianInput, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let (x, y) = (100.0 * rng.random::<f64>(), 100.0 * rng.random::<f64>());
            let v = (x / 7.0).sin() * (y / 11.0).cos();
            (GaussianInput::diagonal(&[x, y], &[0.25, 0.25]).unwrap(), v)
        })
        .collect()
}

fn model(counts: usize, input_model: InputModel) -> SparseGp {
    let kernel = SquaredExponential::isotropic(2, 3.0, 1.0).unwrap();
    let grid = InducingGrid::regular(&[(0.0, 100.0), (0.0, 100.0)], &[counts, counts]).unwrap();
    let mut m = SparseGp::on_grid(kernel, 0.1, 0.0, grid)
        .unwrap()
        .with_input_model(input_model)
        .unwrap();
    m.discard_observations();
    m
}

fn bench_sparse(c: &mut Criterion) {
    let obs = observations(20_000, 1);
    let mut group = c.benchmark_group("sparse/add");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5))
        .throughput(Throughput::Elements(obs.len() as u64));
    for (name, input_model) in [
        ("expected-kernel", InputModel::ExpectedKernel),
        ("psi-statistics", InputModel::PsiStatistics),
    ] {
        let empty = model(49, input_model);
        group.bench_function(name, |b| {
            b.iter_batched(
                || empty.clone(),
                |mut m| {
                    for (x, y) in &obs {
                        m.add(x, *y).unwrap();
                    }
                    // The sums are complete once the last batch is added.
                    black_box(m.psi1_residuals()[0]);
                    m
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();

    let mut group = c.benchmark_group("sparse/refresh_map");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5));
    let side = 100;
    let map = Inputs::from_points(&DMatrix::from_fn(side * side, 2, |k, q| {
        100.0 * (if q == 0 { k / side } else { k % side }) as f64 / (side - 1) as f64
    }))
    .unwrap();
    let mut loaded = model(32, InputModel::ExpectedKernel);
    for (x, y) in &obs[..10_000] {
        loaded.add(x, *y).unwrap();
    }
    loaded.bound().unwrap();
    let (extra, ey) = obs[10_000].clone();
    group.bench_function("m1024_map100x100", |b| {
        b.iter_batched(
            || {
                let mut m = loaded.clone();
                m.add(&extra, ey).unwrap();
                m
            },
            |m| m.predict(black_box(&map)).unwrap(),
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench_sparse);
criterion_main!(benches);
