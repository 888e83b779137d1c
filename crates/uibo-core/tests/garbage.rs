//! Garbage in at the Rust API: arbitrary shapes and values (NaN, inf, huge, negative, empty)
//! go into every constructor and call of the GP; each returns a typed error or a finite
//! result, never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use uibo_core::{GaussianInput, GpParams, Inputs, SquaredExponential};

/// Mostly ordinary numbers, with the values that break naive numerical code mixed in.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -2.0..2.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1e300),
        1 => Just(-1e-300),
        1 => any::<f64>(),
    ]
}

/// A matrix that is usually clean (finite, moderate) and sometimes garbage.
fn mostly_clean(
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) -> impl Strategy<Value = DMatrix<f64>> {
    prop_oneof![
        3 => (rows.clone(), cols.clone()).prop_flat_map(|(r, c)| {
            prop::collection::vec(-2.0..2.0f64, r * c).prop_map(move |v| DMatrix::from_vec(r, c, v))
        }),
        1 => matrix(rows, cols),
    ]
}

fn matrix(
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) -> impl Strategy<Value = DMatrix<f64>> {
    (rows, cols).prop_flat_map(|(r, c)| {
        prop::collection::vec(value(), r * c).prop_map(move |v| DMatrix::from_vec(r, c, v))
    })
}

fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

/// How many cases reached a fitted model (the property must not pass by rejecting all).
static FITTED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

#[test]
fn the_fit_property_reaches_fitted_models() {
    fit_and_predict_give_finite_results_or_typed_errors();
    // Both this call and the #[test] itself may run the property; either way at least a
    // quarter of one run's cases must reach a fitted model.
    let fitted = FITTED.load(std::sync::atomic::Ordering::Relaxed);
    assert!(fitted >= 64, "only {fitted} cases reached a fitted model");
}

proptest! {
    // A fixed seed: the cases (and so the count of fitted models) are the same every run.
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20171010),
        ..ProptestConfig::default()
    })]

    #[test]
    fn constructors_accept_valid_data_and_refuse_the_rest(
        means in matrix(0..6, 0..4),
        variances in matrix(0..6, 0..4),
        cov in matrix(0..4, 0..4),
    ) {
        // Building never panics, and the verdict is the documented one: points are accepted
        // exactly when D ≥ 1 and every coordinate is finite; variances exactly when, besides,
        // their shape is the means' and each is finite and ≥ 0.
        let clean_means = means.ncols() >= 1 && all_finite(means.iter());
        let points = Inputs::from_points(&means);
        prop_assert_eq!(points.is_ok(), clean_means, "from_points: {:?}", points.err());
        if let Ok(inputs) = points {
            prop_assert_eq!(inputs.len(), means.nrows());
            prop_assert!(all_finite(inputs.means().iter()));
        }
        let clean_variances = variances.shape() == means.shape()
            && variances.iter().all(|v| v.is_finite() && *v >= 0.0);
        let with_variances = Inputs::from_variances(&means, &variances);
        prop_assert_eq!(
            with_variances.is_ok(),
            clean_means && clean_variances,
            "from_variances: {:?}",
            with_variances.err()
        );
        let covs = vec![cov.clone(); means.nrows()];
        let _ = Inputs::from_covariances(&means, &covs);
        if means.nrows() > 0 {
            let mean = DVector::from_iterator(means.ncols(), means.row(0).iter().copied());
            if let Ok(g) = GaussianInput::new(&mean, &cov) {
                prop_assert!(all_finite(g.cov_matrix().iter()));
                // Accepted covariances are symmetric PSD (within the documented tolerance).
                let eig = g.cov_matrix().symmetric_eigenvalues();
                let scale = eig.iter().fold(1.0f64, |m, e| m.max(e.abs()));
                prop_assert!(eig.iter().all(|e| *e >= -1e-8 * scale));
            }
            // A clean mean with a clean covariance B Bᵀ (PSD by construction, moderate entries)
            // is accepted, alone and as a batch.
            let d = means.ncols();
            if clean_means && cov.nrows() >= d && cov.ncols() >= d {
                let b = cov.view((0, 0), (d, d)).map(|v| if v.is_finite() { v.clamp(-2.0, 2.0) } else { 0.5 });
                let psd = &b * b.transpose();
                let one = GaussianInput::new(&mean, &psd);
                prop_assert!(one.is_ok(), "B Bᵀ refused: {:?} for {}", one.err(), psd);
                let batch = Inputs::from_covariances(&means, &vec![psd.clone(); means.nrows()]);
                prop_assert!(batch.is_ok(), "B Bᵀ batch refused: {:?}", batch.err());
            }
        }
    }

    #[test]
    fn fit_and_predict_give_finite_results_or_typed_errors(
        (x, y) in mostly_clean(1..8, 1..3).prop_flat_map(|x| {
            let n = x.nrows();
            (Just(x), prop_oneof![
                6 => prop::collection::vec(-5.0..5.0f64, n..=n),
                2 => prop::collection::vec(value(), n..=n),
                1 => prop::collection::vec(value(), 0..9),
            ])
        }),
        var in prop_oneof![3 => 0.0..0.1f64, 1 => value()],
        lengthscale in prop_oneof![9 => 1e-3..10.0f64, 1 => value()],
        signal_std in prop_oneof![9 => 1e-3..10.0f64, 1 => value()],
        noise_std in prop_oneof![9 => 1e-6..1.0f64, 1 => value()],
        queries in mostly_clean(0..5, 1..3),
    ) {
        let Ok(kernel) = SquaredExponential::isotropic(x.ncols(), lengthscale, signal_std) else {
            return Ok(());
        };
        let Ok(gp) = GpParams::new(kernel, noise_std).check() else {
            return Ok(());
        };
        let variances = DMatrix::from_element(x.nrows(), x.ncols(), var);
        for inputs in [Inputs::from_points(&x), Inputs::from_variances(&x, &variances)] {
            let Ok(inputs) = inputs else { continue };
            let Ok(mut fitted) = gp.fit(&inputs, &y) else { continue };
            prop_assert!(!fitted.log_marginal_likelihood().is_nan());
            FITTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if let Ok(q) = Inputs::from_points(&queries)
                && let Ok((p, _covariance)) = fitted.predict_with_covariance(&q)
            {
                prop_assert!(all_finite(p.mean.iter()), "mean {:?}", p.mean);
                prop_assert!(all_finite(p.latent_variance.iter()));
                prop_assert!(p.latent_variance.iter().all(|v| *v >= 0.0));
            }
            if x.nrows() > 0 {
                let row: Vec<f64> = x.row(0).iter().copied().collect();
                if let Ok(g) = GaussianInput::point(&row) {
                    let _ = fitted.add(&g, y.first().copied().unwrap_or(0.0));
                }
            }
        }
    }
}
