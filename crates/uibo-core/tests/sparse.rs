//! The sparse GP over Gaussian inputs against GPy (fixtures/gpy_sparse.json, written by
//! fixtures/make_gpy_fixtures.py) and against itself streamed.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::DMatrix;
use uibo_core::sparse::{InputModel, SparseGp};
use uibo_core::{Inputs, SquaredExponential};

fn matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    serde_json::from_value(v.clone()).unwrap()
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want.abs().max(1e-12),
        "{what}: {got} vs GPy {want} (relative {:.2e})",
        (got - want).abs() / want.abs()
    );
}

#[test]
fn the_bound_and_predictions_equal_gpy() {
    let doc: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/gpy_sparse.json")).unwrap();
    for case in doc["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let kernel = SquaredExponential::new(
            &floats(&case["lengthscale"]),
            case["signal_std"].as_f64().unwrap(),
        )
        .unwrap();
        let x = matrix(&case["X"]);
        let s = matrix(&case["X_variance"]);
        let covs: Vec<DMatrix<f64>> = (0..x.nrows())
            .map(|i| DMatrix::from_diagonal(&s.row(i).transpose()))
            .collect();
        let inputs = Inputs::from_covariances(&x, &covs).unwrap();
        let y = floats(&case["y"]);
        // No truncation: GPy keeps every term.
        let mut sparse = SparseGp::new(
            kernel,
            case["noise_std"].as_f64().unwrap(),
            0.0,
            matrix(&case["Z"]),
        )
        .and_then(|m| m.with_jitter(case["jitter"].as_f64().unwrap()))
        .and_then(|m| m.with_truncation(0.0))
        .and_then(|m| m.with_input_model(InputModel::PsiStatistics))
        .unwrap();
        sparse.add_all(&inputs, &y).unwrap();
        close(
            sparse.bound().unwrap(),
            case["bound"].as_f64().unwrap(),
            1e-8,
            name,
        );
        let queries = Inputs::from_points(&matrix(&case["Xq"])).unwrap();
        let (mean, var) = sparse.predict(&queries).unwrap();
        for (j, (m, v)) in mean.iter().zip(&var).enumerate() {
            close(
                *m,
                floats(&case["mean"])[j],
                1e-8,
                &format!("{name} mean[{j}]"),
            );
            close(
                *v,
                floats(&case["variance"])[j],
                1e-8,
                &format!("{name} variance[{j}]"),
            );
        }
    }
}

#[test]
fn streaming_in_any_order_gives_the_same_model() {
    let doc: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/gpy_sparse.json")).unwrap();
    let case = &doc["cases"][1];
    let kernel = SquaredExponential::new(&floats(&case["lengthscale"]), 0.8).unwrap();
    let x = matrix(&case["X"]);
    let s = matrix(&case["X_variance"]);
    let y = floats(&case["y"]);
    let z = matrix(&case["Z"]);
    let mut forward = SparseGp::new(kernel.clone(), 0.1, 0.3, z.clone()).unwrap();
    let mut backward = forward.clone();
    let input = |i: usize| {
        let cov = DMatrix::from_diagonal(&s.row(i).transpose());
        uibo_core::GaussianInput::new(&x.row(i).transpose(), &cov).unwrap()
    };
    for i in 0..x.nrows() {
        forward.add(&input(i), y[i]).unwrap();
        if i == 10 {
            forward.bound().unwrap(); // a refresh in between changes nothing
        }
    }
    for i in (0..x.nrows()).rev() {
        backward.add(&input(i), y[i]).unwrap();
    }
    assert_eq!(forward.len(), x.nrows());
    let (a, b) = (forward.bound().unwrap(), backward.bound().unwrap());
    assert!((a - b).abs() <= 1e-10 * a.abs(), "{a} vs {b}");
    let q = Inputs::from_points(&matrix(&case["Xq"])).unwrap();
    let (ma, va) = forward.predict(&q).unwrap();
    let (mb, vb) = backward.predict(&q).unwrap();
    for j in 0..ma.len() {
        assert!((ma[j] - mb[j]).abs() <= 1e-10 * ma[j].abs().max(1.0));
        assert!((va[j] - vb[j]).abs() <= 1e-10 * va[j].abs().max(1e-3));
    }
}

#[test]
fn bad_settings_and_inputs_are_errors() {
    let kernel = SquaredExponential::new(&[0.3, 0.3], 1.0).unwrap();
    let z = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 1.0]);
    assert!(SparseGp::new(kernel.clone(), 0.0, 0.0, z.clone()).is_err());
    assert!(SparseGp::new(kernel.clone(), 0.1, f64::NAN, z.clone()).is_err());
    assert!(SparseGp::new(kernel.clone(), 0.1, 0.0, DMatrix::zeros(0, 2)).is_err());
    assert!(SparseGp::new(kernel.clone(), 0.1, 0.0, DMatrix::zeros(2, 3)).is_err());
    let gp = SparseGp::new(kernel, 0.1, 0.0, z).unwrap();
    assert!(gp.clone().with_jitter(-1e-8).is_err());
    assert!(gp.clone().with_truncation(f64::NAN).is_err());
    let mut gp = gp;
    let point = |u: &[f64]| uibo_core::GaussianInput::point(u).unwrap();
    assert!(gp.add(&point(&[0.5]), 1.0).is_err());
    assert!(gp.add(&point(&[0.5, 0.5]), f64::INFINITY).is_err());
    assert!(gp.is_empty());
}
