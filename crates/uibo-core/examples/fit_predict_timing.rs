//! Times GP fit + predict (mean and std at m = 10,000 points) and add-one versus refit, D = 2,
//! fixed hyperparameters, the same work as `bench/lapack_floor.py`. Prints the minimum and the
//! median over repeats, in milliseconds. Used by `bench/core_vs_lapack.sh` to compare side by
//! side with SciPy/LAPACK and scikit-learn in one run.
//!
//! `cargo run --release -p uibo-core --example fit_predict_timing`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Instant;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use uibo_core::{GaussianInput, GpParams, Inputs, SquaredExponential};

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[0], t[t.len() / 2])
}

fn main() {
    let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(), 0.1)
        .with_mean(3.0)
        .check()
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let q = Inputs::from_points(&DMatrix::from_fn(10_000, 2, |_, _| rng.random::<f64>())).unwrap();
    println!(
        "{:>6} {:>16} {:>13} {:>14} {:>14} {:>8}",
        "n", "fit+predict min", "median [ms]", "refit [ms]", "add-one [ms]", "ratio"
    );
    for n in [100usize, 500, 2000] {
        let pts = DMatrix::from_fn(n, 2, |_, _| rng.random::<f64>());
        let z: Vec<f64> = (0..n)
            .map(|i| 3.0 + (6.0 * pts[(i, 0)]).sin() * pts[(i, 1)])
            .collect();
        let inputs = Inputs::from_points(&pts).unwrap();
        let reps = if n < 2000 { 20 } else { 5 };
        let mut fp = Vec::new();
        let mut fit = Vec::new();
        let mut add = Vec::new();
        for _ in 0..reps {
            let t = Instant::now();
            let f = gp.fit(&inputs, &z).unwrap();
            let fit_t = t.elapsed().as_secs_f64();
            let p = f.predict(&q).unwrap();
            std::hint::black_box(p.latent_std());
            fp.push(t.elapsed().as_secs_f64() * 1e3);
            fit.push(fit_t * 1e3);
            let mut g = f.clone();
            let x = GaussianInput::point(&[0.3, 0.7]).unwrap();
            let t = Instant::now();
            g.add(&x, 3.1).unwrap();
            add.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (fp_min, fp_med) = stats(fp);
        let (fit_min, _) = stats(fit);
        let (add_min, _) = stats(add);
        println!(
            "{n:>6} {fp_min:>16.2} {fp_med:>13.2} {fit_min:>14.2} {add_min:>14.3} {:>8.0}",
            fit_min / add_min
        );
    }
}
