//! Criterion benchmarks of the GP: fit, predict (m = 10,000 queries, mean and std), add-one and
//! LML + gradient at n = 100, 500, 2000, for point and Gaussian inputs (D = 2).
//!
//! Run: `cargo bench -p uibo-core --bench gp` (add `-- fit` etc. to filter). Writes nothing into
//! the working directory beyond criterion's own `target/criterion`.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;
use uibo_core::{GaussianInput, Gp, GpParams, Inputs, SquaredExponential};

fn data(n: usize, gaussian: bool, seed: u64) -> (Inputs, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut inputs = Inputs::empty(2).unwrap();
    let mut z = Vec::with_capacity(n);
    for _ in 0..n {
        let u = [rng.random::<f64>(), rng.random::<f64>()];
        let g = if gaussian {
            // heteroscedastic full covariances
            let a = 1e-4 + 4e-3 * rng.random::<f64>();
            let b = 1e-4 + 4e-3 * rng.random::<f64>();
            let c = 0.8 * (rng.random::<f64>() - 0.5) * (a * b).sqrt();
            GaussianInput::new(
                &DVector::from_column_slice(&u),
                &DMatrix::from_row_slice(2, 2, &[a, c, c, b]),
            )
            .unwrap()
        } else {
            GaussianInput::point(&u).unwrap()
        };
        inputs.push(&g).unwrap();
        z.push(3.0 + (6.0 * u[0]).sin() * u[1]);
    }
    (inputs, z)
}

fn gp() -> Gp<SquaredExponential> {
    GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(), 0.1)
        .with_mean(3.0)
        .check()
        .unwrap()
}

fn queries(m: usize) -> Inputs {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    Inputs::from_points(&DMatrix::from_fn(m, 2, |_, _| rng.random::<f64>())).unwrap()
}

fn bench_gp(c: &mut Criterion) {
    let gp = gp();
    let q = queries(10_000);
    for &gaussian in &[false, true] {
        let kind = if gaussian { "gaussian" } else { "point" };
        let mut group = c.benchmark_group(format!("gp/{kind}"));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3));
        for &n in &[100usize, 500, 2000] {
            let (inputs, z) = data(n, gaussian, n as u64);
            group.bench_with_input(BenchmarkId::new("fit", n), &n, |b, _| {
                b.iter(|| gp.fit(black_box(&inputs), &z).unwrap())
            });
            let fitted = gp.fit(&inputs, &z).unwrap();
            group.bench_with_input(BenchmarkId::new("predict_10k", n), &n, |b, _| {
                b.iter(|| fitted.predict(black_box(&q)).unwrap())
            });
            group.bench_with_input(BenchmarkId::new("fit_predict_10k", n), &n, |b, _| {
                b.iter(|| gp.fit(black_box(&inputs), &z).unwrap().predict(&q).unwrap())
            });
            // One query with its gradients: the acquisition optimiser's unit of work (a
            // triangular solve with three right-hand sides).
            let one = queries(1);
            group.bench_with_input(
                BenchmarkId::new("predict_with_gradients_1", n),
                &n,
                |b, _| {
                    b.iter(|| {
                        fitted
                            .predict_with_gradients(&[black_box(&one).get(0)])
                            .unwrap()
                    })
                },
            );
            let (extra, ez) = data(1, gaussian, 7);
            let new = extra.gaussian(0).unwrap();
            group.bench_with_input(BenchmarkId::new("add_one", n), &n, |b, _| {
                b.iter_batched(
                    || fitted.clone(),
                    |mut f| f.add(&new, ez[0]).unwrap(),
                    criterion::BatchSize::LargeInput,
                )
            });
            group.bench_with_input(BenchmarkId::new("lml_grad", n), &n, |b, _| {
                b.iter(|| fitted.log_marginal_likelihood_with_gradient())
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_gp);
criterion_main!(benches);
