//! The sparse GP at the scale of a long mission: streams `n` observations (default 10⁶) over a
//! 100 m × 100 m field (l = 3 m, diagonal input covariances of 0.5 m std, noise 0.1) into a
//! model with inducing points on the default grid (every 0.6 lengthscales, 57 × 57 = 3,249), then
//! refreshes the posterior and predicts a 100 × 100 map (mean and std). Prints wall times, the
//! amortised add, the map's RMSE against the true field and the peak resident memory.
//!
//! Run: `cargo run --release -p uibo-core --example sparse_scale [-- N [SPACING]]`
//! (environment: `FULL=1` for full input covariances, `MODEL=psi-statistics` for the
//! Ψ-statistics model).
//! (A measurement tool; the benchmark targets are in docs and README, and the criterion
//! benchmarks in `benches/sparse.rs`.)

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Instant;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use uibo_core::sparse::{DEFAULT_SPACING, InducingGrid, InputModel, SparseGp};
use uibo_core::{GaussianInput, Inputs, SquaredExponential};

fn truth(x: f64, y: f64) -> f64 {
    (x / 7.0).sin() * (y / 11.0).cos() + 0.5 * ((x + y) / 5.0).sin()
}

fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(1_000_000, |s| s.parse().unwrap());
    let spacing: f64 = args.get(2).map_or(DEFAULT_SPACING, |s| s.parse().unwrap());
    let kernel = SquaredExponential::isotropic(2, 3.0, 1.0).unwrap();
    let bounds = [(0.0, 100.0), (0.0, 100.0)];
    let grid = InducingGrid::covering(&bounds, &[3.0, 3.0], spacing).unwrap();
    let m = grid.len();
    let input_model = match std::env::var("MODEL").as_deref() {
        Ok("psi-statistics") => InputModel::PsiStatistics,
        _ => InputModel::ExpectedKernel,
    };
    let mut model = SparseGp::on_grid(kernel, 0.1, 0.0, grid)
        .unwrap()
        .with_input_model(input_model)
        .unwrap();
    model.discard_observations();
    let full = std::env::var("FULL").is_ok();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let loc = Normal::new(0.0, 0.5).unwrap();
    // Draw everything first so the timing is the model's alone.
    let obs: Vec<(GaussianInput, f64)> = (0..n)
        .map(|_| {
            let (x, y) = (100.0 * rng.random::<f64>(), 100.0 * rng.random::<f64>());
            let v = truth(x, y) + noise.sample(&mut rng);
            let u = [x + loc.sample(&mut rng), y + loc.sample(&mut rng)];
            let g = if full {
                GaussianInput::new(
                    &nalgebra::DVector::from_column_slice(&u),
                    &DMatrix::from_row_slice(2, 2, &[0.25, 0.1, 0.1, 0.25]),
                )
                .unwrap()
            } else {
                GaussianInput::diagonal(&u, &[0.25, 0.25]).unwrap()
            };
            (g, v)
        })
        .collect();
    let mut obs = obs;
    if std::env::var("SORTED").is_ok() {
        obs.sort_by(|a, b| {
            let ka = ((a.0.mean()[0] / 5.0) as i64, a.0.mean()[1]);
            let kb = ((b.0.mean()[0] / 5.0) as i64, b.0.mean()[1]);
            ka.partial_cmp(&kb).unwrap()
        });
    }
    let t = Instant::now();
    for (x, y) in &obs {
        model.add(x, *y).unwrap();
    }
    let ingest = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let bound = model.bound().unwrap();
    let refresh = t.elapsed().as_secs_f64();
    let side = 100;
    let pts = DMatrix::from_fn(side * side, 2, |k, q| {
        let (i, j) = (k / side, k % side);
        100.0 * (if q == 0 { i } else { j }) as f64 / (side - 1) as f64
    });
    let queries = Inputs::from_points(&pts).unwrap();
    let t = Instant::now();
    let (mean, var) = model.predict(&queries).unwrap();
    let map = t.elapsed().as_secs_f64();
    let rmse = (mean
        .iter()
        .enumerate()
        .map(|(k, mu)| (mu - truth(pts[(k, 0)], pts[(k, 1)])).powi(2))
        .sum::<f64>()
        / mean.len() as f64)
        .sqrt();
    let mean_std = var.iter().map(|v| v.max(0.0).sqrt()).sum::<f64>() / var.len() as f64;
    println!(
        "n {n}  M {m}  ingest {ingest:.2} s ({:.2} µs/add)  refresh {refresh:.3} s  map 100x100 {map:.3} s  \
         bound {bound:.1}  map RMSE {rmse:.4}  mean std {mean_std:.4}  peak RSS {:.0} MB (observations \
         drawn up front: {:.0} MB of it)",
        1e6 * ingest / n as f64,
        peak_rss_mb(),
        (n * std::mem::size_of::<(GaussianInput, f64)>()) as f64 / 1e6 + n as f64 * 16.0 / 1e6,
    );
}
