//! `uibo-core` with its `serde` feature: a fitted GP survives a JSON round trip exactly.

#![allow(clippy::unwrap_used)]

use nalgebra::{DMatrix, DVector};
use uibo_core::{FittedGp, GaussianInput, GpParams, Inputs, SquaredExponential};

/// `[[a, c·sqrt(ab)], [c·sqrt(ab), b]]`, PSD for `|c| < 1`.
fn spd2(a: f64, b: f64, c: f64) -> DMatrix<f64> {
    let off = c * (a * b).sqrt();
    DMatrix::from_row_slice(2, 2, &[a, off, off, b])
}

#[test]
fn a_fitted_gp_survives_a_serde_round_trip() {
    let kernel = SquaredExponential::new(&[0.2, 0.4], 1.1).unwrap();
    let gp = GpParams::new(kernel, 0.1).with_mean(3.0).check().unwrap();
    let mut inputs = Inputs::empty(2).unwrap();
    for i in 0..10 {
        let u = [i as f64 / 10.0, (i * i) as f64 / 100.0];
        let cov = spd2(0.01, 0.02, 0.3);
        inputs
            .push(&GaussianInput::new(&DVector::from_row_slice(&u), &cov).unwrap())
            .unwrap();
    }
    let z: Vec<f64> = (0..10).map(|i| 3.0 + (i as f64).sin()).collect();
    let fitted = gp.fit(&inputs, &z).unwrap();
    let text = serde_json::to_string(&fitted).unwrap();
    let back: FittedGp<SquaredExponential> = serde_json::from_str(&text).unwrap();
    assert_eq!(back, fitted);
    let q = Inputs::from_points(&DMatrix::from_row_slice(2, 2, &[0.3, 0.3, 0.7, 0.1])).unwrap();
    assert_eq!(back.predict(&q).unwrap(), fitted.predict(&q).unwrap());
}
