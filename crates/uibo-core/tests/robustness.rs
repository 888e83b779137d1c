//! Numerical robustness at the edges: extreme lengthscales, thousands of duplicated inputs,
//! huge input covariances and degenerate search boxes give the closed-form answer or a typed
//! error — never NaN, never a panic.
//!
//! The references are the limits of the GP in closed form: with lengthscale → 0 the training
//! inputs decouple (`K = (sf² + sn²) I`), with lengthscale → ∞ (or n copies of one input) the
//! GP sees one constant: `m(x) = m₀ + n sf²/(n sf² + sn²) (ȳ − m₀)`,
//! `v(x) = sf² sn²/(n sf² + sn²)`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::DMatrix;
use uibo_core::kernel::Kernel;
use uibo_core::{GaussianInput, Gp, GpParams, Inputs, Planner, PlannerConfig, SquaredExponential};

fn gp(lengthscale: f64, signal_std: f64, noise_std: f64, mean: f64) -> Gp<SquaredExponential> {
    GpParams::new(
        SquaredExponential::isotropic(2, lengthscale, signal_std).unwrap(),
        noise_std,
    )
    .with_mean(mean)
    .check()
    .unwrap()
}

fn grid_points(n: usize) -> DMatrix<f64> {
    let side = (n as f64).sqrt().ceil() as usize;
    DMatrix::from_fn(n, 2, |i, j| {
        let k = if j == 0 { i % side } else { i / side };
        k as f64 / side as f64
    })
}

fn targets(n: usize) -> Vec<f64> {
    (0..n).map(|i| 3.0 + (i as f64 * 0.7).sin()).collect()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// The one-constant posterior of n observations with mean `ybar`.
fn constant_posterior(n: f64, ybar: f64, m0: f64, sf: f64, sn: f64) -> (f64, f64) {
    let (sf2, sn2) = (sf * sf, sn * sn);
    (
        m0 + n * sf2 / (n * sf2 + sn2) * (ybar - m0),
        sf2 * sn2 / (n * sf2 + sn2),
    )
}

#[test]
fn a_lengthscale_of_1e_minus_6_decouples_the_inputs() {
    let (sf, sn, m0) = (1.0, 0.1, 3.0);
    let x = grid_points(64);
    let y = targets(64);
    let fitted = gp(1e-6, sf, sn, m0)
        .fit(&Inputs::from_points(&x).unwrap(), &y)
        .unwrap();
    // At the training points: the single-observation posterior of each.
    let p = fitted.predict(&Inputs::from_points(&x).unwrap()).unwrap();
    for i in 0..64 {
        let (m, v) = constant_posterior(1.0, y[i], m0, sf, sn);
        assert!(close(p.mean[i], m, 1e-9), "mean[{i}] {} vs {m}", p.mean[i]);
        assert!(close(p.latent_variance[i], v, 1e-9), "var[{i}]");
    }
    // Between them: the prior.
    let q = DMatrix::from_row_slice(2, 2, &[0.031, 0.017, 0.5001, 0.2503]);
    let p = fitted.predict(&Inputs::from_points(&q).unwrap()).unwrap();
    for j in 0..2 {
        assert!(close(p.mean[j], m0, 1e-12) && close(p.latent_variance[j], sf * sf, 1e-12));
    }
    // With Gaussian inputs (σ² = 0.01 ≫ l²) the expected kernel is tiny but finite.
    let fitted = gp(1e-6, sf, sn, m0)
        .fit(
            &Inputs::from_variances(&x, &DMatrix::from_element(64, 2, 0.01)).unwrap(),
            &y,
        )
        .unwrap();
    let p = fitted.predict(&Inputs::from_points(&q).unwrap()).unwrap();
    assert!(
        p.mean
            .iter()
            .chain(p.latent_variance.iter())
            .all(|v| v.is_finite())
    );
    assert!(fitted.log_marginal_likelihood().is_finite());
}

#[test]
fn a_lengthscale_of_1e6_sees_one_constant() {
    let (sf, sn, m0) = (1.0, 0.1, 3.0);
    let n = 200;
    let x = grid_points(n);
    let y = targets(n);
    let ybar = y.iter().sum::<f64>() / n as f64;
    let fitted = gp(1e6, sf, sn, m0)
        .fit(&Inputs::from_points(&x).unwrap(), &y)
        .unwrap();
    let (m, v) = constant_posterior(n as f64, ybar, m0, sf, sn);
    let q = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 0.4, 0.9, 7.0, -3.0]);
    let p = fitted.predict(&Inputs::from_points(&q).unwrap()).unwrap();
    for j in 0..3 {
        assert!(close(p.mean[j], m, 1e-6), "mean {} vs {m}", p.mean[j]);
        // The latent variance is a difference of nearly equal numbers (sf² − sf²·n/(n+ε)):
        // absolute accuracy ~1e-8 is what double precision allows at this conditioning.
        assert!(
            (p.latent_variance[j] - v).abs() < 1e-7,
            "var {}",
            p.latent_variance[j]
        );
        assert!(p.latent_variance[j] >= 0.0);
    }
    let lml = fitted.log_marginal_likelihood_with_gradient();
    assert!(lml.value.is_finite() && lml.gradient.iter().all(|g| g.is_finite()));
}

#[test]
fn thousands_of_duplicated_inputs_fit_to_the_closed_form() {
    let (sf, sn, m0) = (1.0, 0.1, 3.0);
    let n = 3000;
    let x = DMatrix::from_fn(n, 2, |_, j| [0.3, 0.6][j]);
    let y = targets(n);
    let ybar = y.iter().sum::<f64>() / n as f64;
    let fitted = gp(0.1, sf, sn, m0)
        .fit(&Inputs::from_points(&x).unwrap(), &y)
        .unwrap();
    let (m, v) = constant_posterior(n as f64, ybar, m0, sf, sn);
    let p = fitted
        .predict(&Inputs::from_points(&x.rows(0, 1).into_owned()).unwrap())
        .unwrap();
    assert!(close(p.mean[0], m, 1e-8), "{} vs {m}", p.mean[0]);
    assert!(
        (p.latent_variance[0] - v).abs() < 1e-9,
        "{} vs {v}",
        p.latent_variance[0]
    );

    // Noise-free duplicates are singular: the fit adds reported jitter and stays finite.
    let fitted = gp(0.1, sf, 1e-9, m0)
        .fit(
            &Inputs::from_points(&x.rows(0, 500).into_owned()).unwrap(),
            &y[..500],
        )
        .unwrap();
    assert!(fitted.jitter() > 0.0);
    let p = fitted
        .predict(&Inputs::from_points(&grid_points(9)).unwrap())
        .unwrap();
    assert!(
        p.mean
            .iter()
            .chain(p.latent_variance.iter())
            .all(|v| v.is_finite())
    );
}

#[test]
fn huge_input_covariances_give_the_prior_not_nan() {
    let (sf, sn, m0) = (1.0, 0.1, 3.0);
    let x = grid_points(25);
    let y = targets(25);
    for variance in [1e6, 1e12, 1e100] {
        let inputs = Inputs::from_variances(&x, &DMatrix::from_element(25, 2, variance)).unwrap();
        let fitted = gp(0.1, sf, sn, m0).fit(&inputs, &y).unwrap();
        // The expected kernel between such inputs is (l²/(l² + 2σ²))^(D/2)·sf² ≈ 0: the
        // observations say nothing about any point, so the posterior is the prior.
        let p = fitted
            .predict(&Inputs::from_points(&grid_points(4)).unwrap())
            .unwrap();
        for j in 0..4 {
            assert!(
                close(p.mean[j], m0, 1e-6),
                "σ² = {variance}: mean {}",
                p.mean[j]
            );
            assert!(
                close(p.latent_variance[j], sf * sf, 1e-6),
                "σ² = {variance}"
            );
        }
        assert!(
            fitted.log_marginal_likelihood().is_finite(),
            "σ² = {variance}"
        );
    }
    // Past the range of f64 (σ² = 1e300: the 2-D determinant overflows) a Gaussian input is
    // accepted (finite, ≥ 0) and the fit gives the prior, never NaN: the one observation says
    // nothing about any point, and its likelihood is that of N(m0, sf² + sn²) (same-input
    // diagonal k(P, P) = sf²).
    let input = GaussianInput::isotropic(&[0.5, 0.5], 1e300).unwrap();
    let inputs = Inputs::from_gaussians(&[input]).unwrap();
    let fitted = gp(0.1, sf, sn, m0).fit(&inputs, &[3.5]).unwrap();
    let p = fitted
        .predict(&Inputs::from_points(&grid_points(4)).unwrap())
        .unwrap();
    for j in 0..4 {
        assert!(close(p.mean[j], m0, 1e-12), "mean {}", p.mean[j]);
        assert!(
            close(p.latent_variance[j], sf * sf, 1e-12),
            "variance {}",
            p.latent_variance[j]
        );
    }
    let v = sf * sf + sn * sn;
    let want = -0.5 * (3.5 - m0) * (3.5 - m0) / v - 0.5 * (2.0 * std::f64::consts::PI * v).ln();
    let lml = fitted.log_marginal_likelihood();
    assert!(close(lml, want, 1e-12), "lml {lml} vs {want}");
}

#[test]
fn a_degenerate_search_box_is_accepted_and_returns_its_only_point() {
    // A zero-width side is a legal box (a robot confined to a line, or to one point): every
    // suggestion lies in it, so on the fixed side it is that side's value exactly.
    for bounds in [vec![(0.5, 0.5), (0.0, 1.0)], vec![(0.5, 0.5), (0.2, 0.2)]] {
        let mut planner =
            Planner::new(PlannerConfig::new(gp(0.1, 1.0, 0.1, 3.0), bounds.clone())).unwrap();
        for _ in 0..5 {
            let s = planner.suggest(&[0.5, 0.5]).unwrap();
            assert!(s.value.is_finite());
            assert_eq!(s.target[0], 0.5, "{:?}", s.target);
            for (q, (lo, hi)) in bounds.iter().enumerate() {
                assert!(s.target[q] >= *lo && s.target[q] <= *hi, "{:?}", s.target);
            }
            if bounds[1].0 == bounds[1].1 {
                assert_eq!(s.target, vec![0.5, 0.2]);
            }
            planner.observe(&s.target, 3.0).unwrap();
        }
    }
    // An inverted box and a NaN bound are errors.
    for bounds in [
        vec![(1.0, 0.0), (0.0, 1.0)],
        vec![(f64::NAN, 1.0), (0.0, 1.0)],
    ] {
        let err = Planner::new(PlannerConfig::new(gp(0.1, 1.0, 0.1, 3.0), bounds)).err();
        assert!(err.is_some(), "inverted or NaN bounds must be refused");
    }
}

#[test]
fn covariances_near_the_largest_f64_are_stored_as_given_not_overflowed() {
    // ½(S + Sᵀ) would overflow to inf for an entry of 1e308; the stored covariance is S itself.
    let cov = DMatrix::from_row_slice(2, 2, &[1e308, 0.0, 0.0, 0.01]);
    let g = GaussianInput::new(&nalgebra::DVector::from_column_slice(&[0.5, 0.5]), &cov).unwrap();
    assert_eq!(g.cov_matrix(), cov);
    let batch = Inputs::from_covariances(
        &DMatrix::from_row_slice(1, 2, &[0.5, 0.5]),
        std::slice::from_ref(&cov),
    )
    .unwrap();
    assert_eq!(batch.get(0).cov.entry(0, 0, 2), 1e308);
    // an ordinary asymmetric-within-tolerance matrix still comes out symmetric
    let nearly = DMatrix::from_row_slice(2, 2, &[0.02, 0.01, 0.01 + 1e-13, 0.03]);
    let g =
        GaussianInput::new(&nalgebra::DVector::from_column_slice(&[0.0, 0.0]), &nearly).unwrap();
    let s = g.cov_matrix();
    assert_eq!(s[(0, 1)], s[(1, 0)]);
    assert_eq!(s[(0, 1)], 0.5 * 0.01 + 0.5 * (0.01 + 1e-13));
}

#[test]
fn a_signal_std_whose_square_overflows_is_refused_by_name() {
    let err = SquaredExponential::isotropic(2, 0.3, 1e200)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("signal_std") && err.contains("outside"),
        "{err}"
    );
    // the largest accepted one gives finite kernel values
    let k = SquaredExponential::isotropic(2, 0.3, 1e150).unwrap();
    assert!(k.eval(&[0.0, 0.0], &[0.1, 0.0]).is_finite());
}

#[test]
fn targets_whose_data_fit_overflows_are_a_numerical_error_and_add_changes_nothing() {
    let x = DMatrix::from_row_slice(3, 2, &[0.1, 0.2, 0.4, 0.5, 0.8, 0.3]);
    let inputs = Inputs::from_points(&x).unwrap();
    let err = gp(0.3, 1.0, 0.1, 0.0)
        .fit(&inputs, &[1e308, -1e308, 1.0])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("data fit") && err.contains("overflows"),
        "{err}"
    );
    let mut fitted = gp(0.3, 1.0, 0.1, 0.0)
        .fit(&inputs, &[1.0, 0.0, 1.0])
        .unwrap();
    let queries = Inputs::from_points(&grid_points(3)).unwrap();
    let before = fitted.predict(&queries).unwrap();
    let lml = fitted.log_marginal_likelihood();
    let err = fitted
        .add(&GaussianInput::point(&[0.5, 0.6]).unwrap(), 1e200)
        .unwrap_err()
        .to_string();
    assert!(err.contains("data fit"), "{err}");
    assert_eq!(fitted.len(), 3);
    assert_eq!(fitted.predict(&queries).unwrap().mean, before.mean);
    assert_eq!(fitted.log_marginal_likelihood(), lml);
    // a large but representable target is fine
    fitted
        .add(&GaussianInput::point(&[0.5, 0.6]).unwrap(), 1e100)
        .unwrap();
    assert!(fitted.log_marginal_likelihood().is_finite());
}
