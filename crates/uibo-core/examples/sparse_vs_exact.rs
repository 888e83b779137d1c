//! The sparse GP next to the exact uncertain-input GP where the exact one still runs: `n`
//! observations (default 10,000) over a 30 m × 30 m field (l = 3 m, sf = 1, noise 0.1, input
//! std 0.3–1 m per axis, heteroscedastic and diagonal), both models with the true
//! hyperparameters, the sparse one on its default grid (every 0.6 lengthscales, 18 × 18) and
//! truncation. Prints fit + predict wall time of each on a 100 × 100 map (mean and std), the
//! map RMSE of each against the true field, and the ratios.
//!
//! Run: `cargo run --release -p uibo-core --example sparse_vs_exact [-- N]`.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Instant;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use uibo_core::sparse::{DEFAULT_SPACING, InducingGrid, SparseGp};
use uibo_core::{GaussianInput, GpParams, Inputs, SquaredExponential};

fn truth(x: f64, y: f64) -> f64 {
    (x / 2.5).sin() * (y / 3.5).cos() + 0.5 * ((x + y) / 4.0).sin()
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(10_000, |s| s.parse().unwrap());
    let side = 30.0;
    let kernel = SquaredExponential::isotropic(2, 3.0, 1.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let mut inputs = Inputs::empty(2).unwrap();
    let mut y = Vec::with_capacity(n);
    for _ in 0..n {
        let (a, b) = (side * rng.random::<f64>(), side * rng.random::<f64>());
        let mut s = [
            0.3 + 0.7 * rng.random::<f64>(),
            0.3 + 0.7 * rng.random::<f64>(),
        ];
        if std::env::var("INPUT_SCALE").is_ok() {
            let f: f64 = std::env::var("INPUT_SCALE").unwrap().parse().unwrap();
            s = [s[0] * f, s[1] * f];
        }
        let u = [
            a + s[0] * Normal::new(0.0, 1.0).unwrap().sample(&mut rng),
            b + s[1] * Normal::new(0.0, 1.0).unwrap().sample(&mut rng),
        ];
        inputs
            .push(&GaussianInput::diagonal(&u, &[s[0] * s[0], s[1] * s[1]]).unwrap())
            .unwrap();
        y.push(truth(a, b) + noise.sample(&mut rng));
    }
    let cells = 100;
    let pts = DMatrix::from_fn(cells * cells, 2, |k, q| {
        let (i, j) = (k / cells, k % cells);
        side * (if q == 0 { i } else { j }) as f64 / (cells - 1) as f64
    });
    let queries = Inputs::from_points(&pts).unwrap();
    let rmse = |mean: &[f64]| {
        (mean
            .iter()
            .enumerate()
            .map(|(k, m)| (m - truth(pts[(k, 0)], pts[(k, 1)])).powi(2))
            .sum::<f64>()
            / mean.len() as f64)
            .sqrt()
    };

    let t = Instant::now();
    let spacing = std::env::var("SPACING").map_or(DEFAULT_SPACING, |s| s.parse().unwrap());
    let grid = InducingGrid::covering(&[(0.0, side), (0.0, side)], &[3.0, 3.0], spacing).unwrap();
    let m = grid.len();
    let mut sparse = SparseGp::on_grid(kernel.clone(), 0.1, 0.0, grid).unwrap();
    if let Ok(t) = std::env::var("TRUNCATION") {
        sparse = sparse.with_truncation(t.parse().unwrap()).unwrap();
    }
    sparse.add_all(&inputs, &y).unwrap();
    let (s_mean, _s_var) = sparse.predict(&queries).unwrap();
    let sparse_time = t.elapsed().as_secs_f64();

    if std::env::var("SKIP_EXACT").is_ok() {
        println!(
            "n {n}, M {m}: sparse {sparse_time:.3} s, map RMSE {:.4}",
            rmse(&s_mean)
        );
        return;
    }
    let t = Instant::now();
    let exact = GpParams::new(kernel, 0.1)
        .check()
        .unwrap()
        .fit(&inputs, &y)
        .unwrap();
    let e = exact.predict(&queries).unwrap();
    let exact_time = t.elapsed().as_secs_f64();

    let (rs, re) = (rmse(&s_mean), rmse(e.mean.as_slice()));
    println!(
        "n {n}, M {m}: fit + predict 100x100 (mean + std): exact {exact_time:.2} s, sparse \
         {sparse_time:.3} s ({:.0}x less); map RMSE exact {re:.4}, sparse {rs:.4} ({:+.1} %)",
        exact_time / sparse_time,
        100.0 * (rs / re - 1.0)
    );
}
