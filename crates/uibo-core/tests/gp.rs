//! GP regression against independent references: scikit-learn, closed forms, finite
//! differences and invariants.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use uibo_core::kernel::{Diagonal, ExpectedKernel, ExpectedKernelGradient, Kernel};
use uibo_core::{GaussianInput, Gp, GpParams, Inputs, Learner, SquaredExponential};

fn json_matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn json_vec(v: &serde_json::Value) -> Vec<f64> {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn diagonal_and_learner_names_round_trip_and_unknown_names_list_the_accepted_ones() {
    for d in [Diagonal::SameInput, Diagonal::Embedding] {
        assert_eq!(d.to_string().parse::<Diagonal>(), Ok(d));
    }
    assert_eq!(Diagonal::SameInput.to_string(), "same-input");
    assert_eq!(
        "nope".parse::<Diagonal>().unwrap_err().to_string(),
        r#"unknown diagonal convention "nope"; expected one of same-input, embedding"#
    );
    for l in [Learner::Lbfgs, Learner::Cobyla] {
        assert_eq!(l.to_string().parse::<Learner>(), Ok(l));
    }
    for alias in ["l-bfgs", "l-bfgs-b"] {
        assert_eq!(alias.parse::<Learner>(), Ok(Learner::Lbfgs));
    }
    assert_eq!(
        "adam".parse::<Learner>().unwrap_err().to_string(),
        r#"unknown learner "adam"; expected one of lbfgs, cobyla"#
    );
}

#[test]
fn point_input_gp_equals_scikit_learn_in_mean_std_and_likelihood() {
    // Fixtures written by crates/uibo-core/tests/fixtures/make_sklearn_fixtures.py (scikit-learn
    // GaussianProcessRegressor with C(sf²)·RBF(l), alpha = sn², optimizer=None).
    let text = include_str!("fixtures/sklearn_gp.json");
    let doc: serde_json::Value = serde_json::from_str(text).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for c in cases {
        let name = c["name"].as_str().unwrap();
        let kernel = SquaredExponential::new(
            &json_vec(&c["lengthscales"]),
            c["signal_std"].as_f64().unwrap(),
        )
        .unwrap();
        let gp = GpParams::new(kernel, c["noise_std"].as_f64().unwrap())
            .check()
            .unwrap();
        let fitted = gp
            .fit(
                &Inputs::from_points(&json_matrix(&c["X"])).unwrap(),
                &json_vec(&c["y"]),
            )
            .unwrap();
        assert_eq!(fitted.jitter(), 0.0, "{name}");
        let p = fitted
            .predict(&Inputs::from_points(&json_matrix(&c["Xq"])).unwrap())
            .unwrap();
        let (mean, std) = (json_vec(&c["mean"]), json_vec(&c["std"]));
        for j in 0..mean.len() {
            assert!(
                (p.mean[j] - mean[j]).abs() < 1e-8,
                "{name} mean[{j}]: {} vs {}",
                p.mean[j],
                mean[j]
            );
            assert!(
                (p.latent_variance[j].sqrt() - std[j]).abs() < 1e-8,
                "{name} std[{j}]"
            );
        }
        let ll = fitted.log_marginal_likelihood_with_gradient();
        let lml = c["lml"].as_f64().unwrap();
        assert!(
            (ll.value - lml).abs() < 1e-8 * lml.abs().max(1.0),
            "{name} lml {} vs {lml}",
            ll.value
        );
        // the same model with the noise inside sklearn's kernel (WhiteKernel), whose gradient
        // the next check uses: its likelihood must be the same number
        let lml_full = c["lml_full"].as_f64().unwrap();
        assert!(
            (ll.value - lml_full).abs() < 1e-8 * lml_full.abs().max(1.0),
            "{name} lml {} vs sklearn with WhiteKernel {lml_full}",
            ll.value
        );
        let grad = json_vec(&c["lml_gradient"]);
        for (p, (a, b)) in ll.gradient.iter().zip(&grad).enumerate() {
            assert!(
                (a - b).abs() < 1e-8 * b.abs().max(1.0),
                "{name} gradient[{p}] {a} vs {b}"
            );
        }
    }
}

#[test]
fn equal_isotropic_covariances_make_an_ordinary_gp_with_adjusted_hyperparameters() {
    // docs/method.md §1: with S_i = s² I the uncertain-input GP trains like an ordinary GP with
    // lengthscale sqrt(l² + 2s²), amplitude sf²(1 + 2s²/l²)^(-D/2) and extra white noise
    // sf²(1 - (1 + 2s²/l²)^(-D/2)).
    let (l, sf, sn, s2, dim) = (0.15f64, 1.3f64, 0.1f64, 0.05f64 * 0.05, 2usize);
    let means = DMatrix::from_fn(50, dim, |i, j| {
        ((i * 7 + j * 13) % 50) as f64 / 50.0 + 0.003 * j as f64
    });
    let z: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
    let uncertain = Inputs::from_variances(&means, &DMatrix::from_element(50, dim, s2)).unwrap();
    let ugp = GpParams::new(SquaredExponential::isotropic(dim, l, sf).unwrap(), sn)
        .with_mean(0.2)
        .check()
        .unwrap();
    let ratio = (1.0 + 2.0 * s2 / (l * l)).powf(-(dim as f64) / 2.0);
    let amp = sf * sf * ratio;
    let extra = sf * sf * (1.0 - ratio);
    let adjusted = GpParams::new(
        SquaredExponential::isotropic(dim, (l * l + 2.0 * s2).sqrt(), amp.sqrt()).unwrap(),
        (sn * sn + extra).sqrt(),
    )
    .with_mean(0.2)
    .check()
    .unwrap();
    let fu = ugp.fit(&uncertain, &z).unwrap();
    let fa = adjusted
        .fit(&Inputs::from_points(&means).unwrap(), &z)
        .unwrap();
    assert!((fu.log_marginal_likelihood() - fa.log_marginal_likelihood()).abs() < 1e-9);
    // A query with the same input covariance sees the adjusted kernel too; its latent variance
    // is the adjusted GP's latent variance plus the extra white noise.
    let qm = DMatrix::from_fn(20, dim, |i, j| (i as f64 + 0.5 * j as f64) / 20.0);
    let pu = fu
        .predict(&Inputs::from_variances(&qm, &DMatrix::from_element(20, dim, s2)).unwrap())
        .unwrap();
    let pa = fa.predict(&Inputs::from_points(&qm).unwrap()).unwrap();
    assert!((&pu.mean - &pa.mean).abs().max() < 1e-9);
    assert!(
        (&pu.latent_variance - pa.latent_variance.add_scalar(extra))
            .abs()
            .max()
            < 1e-9
    );
}

#[test]
fn duplicated_and_near_singular_inputs_still_fit_and_report_jitter() {
    let kernel = SquaredExponential::isotropic(2, 0.3, 1.0).unwrap();
    let gp = GpParams::new(kernel, 1e-9).check().unwrap();
    let pts = DMatrix::from_fn(500, 2, |i, j| {
        if i % 2 == 0 {
            0.5
        } else {
            0.5 + 1e-12 * (i + j) as f64
        }
    });
    let z: Vec<f64> = (0..500).map(|i| 1.0 + 1e-3 * (i % 3) as f64).collect();
    let fitted = gp.fit(&Inputs::from_points(&pts).unwrap(), &z).unwrap();
    assert!(fitted.jitter() > 0.0, "500 copies of one point need jitter");
    let p = fitted
        .predict(&Inputs::from_points(&DMatrix::from_row_slice(1, 2, &[0.5, 0.5])).unwrap())
        .unwrap();
    assert!(
        p.mean[0].is_finite() && (p.mean[0] - 1.001).abs() < 1e-2,
        "{}",
        p.mean[0]
    );
    assert!(p.latent_variance[0] >= 0.0 && p.latent_variance[0] < 1e-2);
}

#[test]
fn gradient_free_predictions_are_not_nan_far_from_data_or_with_huge_input_covariances() {
    let kernel = SquaredExponential::isotropic(2, 0.1, 2.0).unwrap();
    let gp = GpParams::new(kernel, 0.1).with_mean(3.0).check().unwrap();
    let mut inputs = Inputs::empty(2).unwrap();
    inputs
        .push(&GaussianInput::isotropic(&[0.5, 0.5], 1e6).unwrap())
        .unwrap();
    inputs
        .push(&GaussianInput::point(&[0.2, 0.5]).unwrap())
        .unwrap();
    let fitted = gp.fit(&inputs, &[1.0, 2.0]).unwrap();
    let q = Inputs::from_points(&DMatrix::from_row_slice(2, 2, &[1e3, -1e3, 0.5, 0.5])).unwrap();
    let (p, covariance) = fitted.predict_with_covariance(&q).unwrap();
    // The far query still correlates with the huge-covariance input, but only by
    // k_p = sf² e^(-½ d²/(l² + 1e6)) / |I + 1e6 W⁻¹|^½ ≈ 4 · e^-1 / 1e8 ≈ 1.5e-8 per unit weight:
    // the posterior there is the prior to 1e-6.
    assert!(
        (p.mean[0] - 3.0).abs() < 1e-6 && (p.latent_variance[0] - 4.0).abs() < 1e-6,
        "{p:?}"
    );
    assert!(
        p.mean
            .iter()
            .chain(p.latent_variance.iter())
            .chain(covariance.iter())
            .all(|v| v.is_finite())
    );
}

// ---------- property tests ----------

fn spd2(a: f64, b: f64, c: f64) -> DMatrix<f64> {
    // [[a, c·sqrt(ab)], [c·sqrt(ab), b]] with |c| < 1 is PSD.
    let off = c * (a * b).sqrt();
    DMatrix::from_row_slice(2, 2, &[a, off, off, b])
}

fn input_strategy() -> impl Strategy<Value = GaussianInput> {
    (
        0.0f64..1.0,
        0.0f64..1.0,
        0.0f64..0.02,
        0.0f64..0.02,
        -0.95f64..0.95,
        0u8..3,
    )
        .prop_map(|(x, y, a, b, c, kind)| {
            let mean = DVector::from_vec(vec![x, y]);
            match kind {
                0 => GaussianInput::point(&[x, y]).unwrap(),
                1 => GaussianInput::diagonal(&[x, y], &[a, b]).unwrap(),
                _ => GaussianInput::new(&mean, &spd2(a + 1e-4, b + 1e-4, c)).unwrap(),
            }
        })
}

fn kernel_strategy() -> impl Strategy<Value = SquaredExponential> {
    (0.05f64..1.0, 0.05f64..1.0, 0.3f64..2.0)
        .prop_map(|(l1, l2, sf)| SquaredExponential::new(&[l1, l2], sf).unwrap())
}

fn fd_step(x: f64) -> f64 {
    1e-6 * x.abs().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn gram_matrices_are_symmetric_psd_and_latent_variance_lies_in_zero_to_sf2(
        inputs in prop::collection::vec(input_strategy(), 2..30),
        queries in prop::collection::vec(input_strategy(), 1..10),
        kernel in kernel_strategy(),
        embedding in any::<bool>(),
    ) {
        let diagonal = if embedding { Diagonal::Embedding } else { Diagonal::SameInput };
        let sf2 = kernel.variance();
        let gp = GpParams::new(kernel, 1e-3).with_diagonal(diagonal).check().unwrap();
        let batch = Inputs::from_gaussians(&inputs).unwrap();
        let k = gp.gram(&batch);
        prop_assert!((&k - k.transpose()).abs().max() == 0.0);
        let min_eig = k.clone().symmetric_eigenvalues().min();
        prop_assert!(min_eig > -1e-10 * sf2, "min eigenvalue {}", min_eig);
        let z: Vec<f64> = (0..inputs.len()).map(|i| (i as f64).cos()).collect();
        let fitted = gp.fit(&batch, &z).unwrap();
        let p = fitted.predict(&Inputs::from_gaussians(&queries).unwrap()).unwrap();
        for v in p.latent_variance.iter() {
            prop_assert!(*v >= 0.0 && *v <= sf2 * (1.0 + 1e-12));
        }
    }

    #[test]
    fn kernel_gradients_equal_finite_differences(
        a in input_strategy(), b in input_strategy(), kernel in kernel_strategy(),
    ) {
        let theta = kernel.log_params();
        let mut g = vec![0.0; theta.len()];
        let k0 = kernel.expected_param_grad(a.as_ref(), b.as_ref(), &mut g);
        prop_assert!((k0 - kernel.expected(a.as_ref(), b.as_ref())).abs() < 1e-14);
        for p in 0..theta.len() {
            let h = 1e-6;
            let mut tp = theta.clone();
            tp[p] += h;
            let mut tm = theta.clone();
            tm[p] -= h;
            let fd = (kernel.with_log_params(&tp).unwrap().expected(a.as_ref(), b.as_ref())
                - kernel.with_log_params(&tm).unwrap().expected(a.as_ref(), b.as_ref())) / (2.0 * h);
            prop_assert!((fd - g[p]).abs() < 1e-6 * fd.abs().max(1.0), "param {}: fd {} analytic {}", p, fd, g[p]);
        }
        let mut gd = vec![0.0; 3];
        kernel.expected_diag_param_grad(a.as_ref(), Diagonal::Embedding, &mut gd);
        for p in 0..theta.len() {
            let h = 1e-6;
            let mut tp = theta.clone();
            tp[p] += h;
            let mut tm = theta.clone();
            tm[p] -= h;
            let fd = (kernel.with_log_params(&tp).unwrap().expected_diag(a.as_ref(), Diagonal::Embedding)
                - kernel.with_log_params(&tm).unwrap().expected_diag(a.as_ref(), Diagonal::Embedding)) / (2.0 * h);
            prop_assert!((fd - gd[p]).abs() < 1e-6 * fd.abs().max(1.0), "diag param {}", p);
        }
        let mut gm = vec![0.0; 2];
        kernel.expected_mean_grad(a.as_ref(), b.as_ref(), &mut gm);
        for q in 0..2 {
            let h = 1e-6;
            let mut up = a.mean().to_vec();
            up[q] += h;
            let mut um = a.mean().to_vec();
            um[q] -= h;
            let ap = GaussianInput::new(&DVector::from_vec(up), &a.cov_matrix()).unwrap();
            let am = GaussianInput::new(&DVector::from_vec(um), &a.cov_matrix()).unwrap();
            let fd = (kernel.expected(ap.as_ref(), b.as_ref()) - kernel.expected(am.as_ref(), b.as_ref())) / (2.0 * h);
            prop_assert!((fd - gm[q]).abs() < 1e-6 * fd.abs().max(1.0), "mean {}: fd {} analytic {}", q, fd, gm[q]);
        }
    }

    #[test]
    fn lml_gradient_equals_finite_differences(
        inputs in prop::collection::vec(input_strategy(), 3..25),
        kernel in kernel_strategy(),
        noise in 0.05f64..0.5,
        embedding in any::<bool>(),
    ) {
        let diagonal = if embedding { Diagonal::Embedding } else { Diagonal::SameInput };
        let gp = GpParams::new(kernel, noise).with_diagonal(diagonal).with_mean(0.1).check().unwrap();
        let batch = Inputs::from_gaussians(&inputs).unwrap();
        let z: Vec<f64> = (0..inputs.len()).map(|i| (1.7 * i as f64).sin()).collect();
        let ll = gp.fit(&batch, &z).unwrap().log_marginal_likelihood_with_gradient();
        let theta = gp.log_params();
        let lml_at = |t: &[f64]| -> f64 {
            let g: Gp<SquaredExponential> = gp.with_log_params(t).unwrap();
            g.fit(&batch, &z).unwrap().log_marginal_likelihood()
        };
        for p in 0..theta.len() {
            let h = fd_step(theta[p]) * 10.0;
            let mut tp = theta.clone();
            tp[p] += h;
            let mut tm = theta.clone();
            tm[p] -= h;
            let fd = (lml_at(&tp) - lml_at(&tm)) / (2.0 * h);
            prop_assert!((fd - ll.gradient[p]).abs() < 1e-5 * fd.abs().max(1.0), "param {}: fd {} analytic {}", p, fd, ll.gradient[p]);
        }
    }

    #[test]
    fn prediction_gradients_with_respect_to_the_query_mean_equal_finite_differences(
        inputs in prop::collection::vec(input_strategy(), 2..20),
        query in input_strategy(),
        kernel in kernel_strategy(),
    ) {
        let gp = GpParams::new(kernel, 0.1).check().unwrap();
        let batch = Inputs::from_gaussians(&inputs).unwrap();
        let z: Vec<f64> = (0..inputs.len()).map(|i| (2.3 * i as f64).cos()).collect();
        let fitted = gp.fit(&batch, &z).unwrap();
        let p = fitted.predict_with_gradients(&[query.as_ref()]).unwrap().remove(0);
        let batched = fitted.predict(&Inputs::from_gaussians(std::slice::from_ref(&query)).unwrap()).unwrap();
        prop_assert!((batched.mean[0] - p.mean).abs() < 1e-10);
        prop_assert!((batched.latent_variance[0] - p.latent_variance).abs() < 1e-10);
        for q in 0..2 {
            let h = 1e-6;
            let shifted = |s: f64| {
                let mut u = query.mean().to_vec();
                u[q] += s;
                let g = GaussianInput::new(&DVector::from_vec(u), &query.cov_matrix()).unwrap();
                fitted.predict_with_gradients(&[g.as_ref()]).unwrap().remove(0)
            };
            let (pp, pm) = (shifted(h), shifted(-h));
            let fd_m = (pp.mean - pm.mean) / (2.0 * h);
            prop_assert!((fd_m - p.mean_grad[q]).abs() < 1e-5 * fd_m.abs().max(1.0), "mean grad {}: fd {} analytic {}", q, fd_m, p.mean_grad[q]);
            if p.latent_variance > 1e-8 {
                let fd_v = (pp.latent_variance - pm.latent_variance) / (2.0 * h);
                prop_assert!((fd_v - p.variance_grad[q]).abs() < 1e-5 * fd_v.abs().max(1.0), "var grad {}: fd {} analytic {}", q, fd_v, p.variance_grad[q]);
            }
        }
    }
}
