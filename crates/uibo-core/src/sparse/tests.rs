use super::*;
use crate::gp::GpParams;
use crate::input::GaussianInput;
use crate::psi::psi_statistics;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` inputs in `[0, 1]²` with diagonal, full or zero covariances (cycling) and smooth
/// targets.
fn data(n: usize, seed: u64) -> (Inputs, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut inputs = Inputs::empty(2).unwrap();
    let mut y = Vec::new();
    for i in 0..n {
        let u = [rng.random::<f64>(), rng.random::<f64>()];
        let g = match i % 3 {
            0 => GaussianInput::diagonal(&u, &[0.01 * rng.random::<f64>(), 0.004]).unwrap(),
            1 => GaussianInput::new(
                &DVector::from_row_slice(&u),
                &DMatrix::from_row_slice(2, 2, &[0.006, 0.002, 0.002, 0.003]),
            )
            .unwrap(),
            _ => GaussianInput::point(&u).unwrap(),
        };
        inputs.push(&g).unwrap();
        y.push(3.0 + (4.0 * u[0]).sin() * (3.0 * u[1]).cos() + 0.1 * rng.random::<f64>());
    }
    (inputs, y)
}

fn kernel() -> SquaredExponential {
    SquaredExponential::new(&[0.3, 0.4], 1.1).unwrap()
}

/// The collapsed model written directly from its textbook form with dense matrices
/// (`A = K + βΨ2`, no whitening, no locality) on the batch Ψ statistics of [`crate::psi`]:
/// bound, and mean and variance at the queries.
#[allow(clippy::too_many_arguments)]
fn dense_reference(
    kernel: &SquaredExponential,
    noise: f64,
    m0: f64,
    z: &DMatrix<f64>,
    jitter: f64,
    inputs: &Inputs,
    y: &[f64],
    queries: &Inputs,
) -> (f64, Vec<f64>, Vec<f64>) {
    let m = z.nrows();
    let row = |a: usize| -> Vec<f64> { z.row(a).iter().copied().collect() };
    let k = DMatrix::from_fn(m, m, |a, b| {
        kernel.eval(&row(a), &row(b)) + if a == b { jitter } else { 0.0 }
    });
    let stats = psi_statistics(kernel, inputs, z).unwrap();
    let r = DVector::from_iterator(y.len(), y.iter().map(|v| v - m0));
    let c = stats.psi1.transpose() * &r;
    let beta = 1.0 / (noise * noise);
    let a = &k + &stats.psi2 * beta;
    let kc = k.clone().cholesky().unwrap();
    let ac = a.clone().cholesky().unwrap();
    let kinv = kc.inverse();
    let ainv = ac.inverse();
    let n = y.len() as f64;
    let bound = -0.5 * n * (2.0 * std::f64::consts::PI / beta).ln() - 0.5 * beta * r.dot(&r)
        + 0.5 * kc.determinant().ln()
        - 0.5 * ac.determinant().ln()
        + 0.5 * beta * beta * c.dot(&(&ainv * &c))
        - 0.5 * beta * stats.psi0
        + 0.5 * beta * (&kinv * &stats.psi2).trace();
    let (mut means, mut vars) = (Vec::new(), Vec::new());
    for j in 0..queries.len() {
        let q = queries.get(j);
        let kq = DVector::from_fn(m, |a, _| kernel.expected(q, InputRef::point(&row(a))));
        means.push(m0 + beta * kq.dot(&(&ainv * &c)));
        vars.push(kernel.variance() - kq.dot(&((&kinv - &ainv) * &kq)));
    }
    (bound, means, vars)
}

fn queries() -> Inputs {
    let mut q = Inputs::empty(2).unwrap();
    for (i, u) in [[0.5, 0.5], [0.1, 0.9], [0.8, 0.2], [1.4, -0.3]]
        .iter()
        .enumerate()
    {
        let g = if i % 2 == 0 {
            GaussianInput::point(u).unwrap()
        } else {
            GaussianInput::diagonal(u, &[0.01, 0.02]).unwrap()
        };
        q.push(&g).unwrap();
    }
    q
}

#[test]
fn at_points_with_inducing_points_at_the_inputs_it_is_the_exact_gp() {
    let kernel = SquaredExponential::new(&[0.3, 0.5], 1.2).unwrap();
    let x = DMatrix::from_row_slice(5, 2, &[0.1, 0.2, 0.4, 0.8, 0.7, 0.3, 0.9, 0.9, 0.2, 0.6]);
    let y = [3.1, 2.4, 3.9, 2.2, 3.0];
    let inputs = Inputs::from_points(&x).unwrap();
    let exact = GpParams::new(kernel.clone(), 0.2)
        .with_mean(3.0)
        .check()
        .unwrap()
        .fit(&inputs, &y)
        .unwrap();
    let mut sparse = SparseGp::new(kernel, 0.2, 3.0, x.clone())
        .unwrap()
        .with_truncation(0.0)
        .unwrap();
    sparse.add_all(&inputs, &y).unwrap();
    let lml = exact.log_marginal_likelihood();
    let bound = sparse.bound().unwrap();
    assert!((bound - lml).abs() < 1e-6 * lml.abs(), "{bound} vs {lml}");
    let q = Inputs::from_points(&DMatrix::from_row_slice(2, 2, &[0.5, 0.5, 0.0, 1.0])).unwrap();
    let (mean, var) = sparse.predict(&q).unwrap();
    let p = exact.predict(&q).unwrap();
    for j in 0..2 {
        assert!(
            (mean[j] - p.mean[j]).abs() < 1e-7,
            "{} vs {}",
            mean[j],
            p.mean[j]
        );
        assert!((var[j] - p.latent_variance[j]).abs() < 1e-7);
    }
}

/// Adding one by one (grid fast path and general path, no truncation) equals the dense
/// batch formulas on the batch Ψ statistics to 1e-10 relative.
#[test]
fn streaming_equals_the_batch_formulas() {
    let (inputs, y) = data(60, 3);
    let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[4, 3]).unwrap();
    let z = grid.points();
    let jitter = DEFAULT_JITTER * kernel().variance();
    let (bound, means, vars) =
        dense_reference(&kernel(), 0.15, 3.0, &z, jitter, &inputs, &y, &queries());
    for on_grid in [true, false] {
        let mut model = if on_grid {
            SparseGp::on_grid(kernel(), 0.15, 3.0, grid.clone()).unwrap()
        } else {
            SparseGp::new(kernel(), 0.15, 3.0, z.clone()).unwrap()
        }
        .with_truncation(0.0)
        .and_then(|m| m.with_input_model(InputModel::PsiStatistics))
        .unwrap();
        for i in 0..inputs.len() {
            model.add(&inputs.gaussian(i).unwrap(), y[i]).unwrap();
        }
        let got = model.bound().unwrap();
        assert!(
            (got - bound).abs() <= 1e-10 * bound.abs(),
            "grid {on_grid}: {got} vs {bound}"
        );
        let (m, v) = model.predict(&queries()).unwrap();
        for j in 0..means.len() {
            assert!(
                (m[j] - means[j]).abs() <= 1e-10 * means[j].abs(),
                "mean {j}"
            );
            assert!(
                (v[j] - vars[j]).abs() <= 1e-10 * kernel().variance(),
                "var {j}"
            );
        }
        let mut batch = model.clone().with_log_params(&model.log_params()).unwrap();
        batch.discard_observations();
        assert_eq!(batch.bound().unwrap().to_bits(), got.to_bits());
    }
}

/// With truncation `τ`, every entry of `Ψ2` and `c` is within `n τ sf⁴` (`Σ|r| τ sf²`) of the
/// untruncated sums, on the grid path and the general path.
#[test]
fn truncated_sums_are_within_the_stated_tolerance() {
    let (inputs, y) = data(90, 5);
    let grid = InducingGrid::regular(&[(-0.2, 1.2), (-0.2, 1.2)], &[15, 12]).unwrap();
    let kernel = || SquaredExponential::new(&[0.08, 0.1], 1.1).unwrap();
    let sf4 = kernel().variance().powi(2);
    for (tau, on_grid, model) in [1e-3, 1e-6]
        .into_iter()
        .flat_map(|t| [(t, true), (t, false)])
        .flat_map(|(t, g)| {
            [
                (t, g, InputModel::PsiStatistics),
                (t, g, InputModel::ExpectedKernel),
            ]
        })
    {
        {
            let make = |t: f64| {
                let m = if on_grid {
                    SparseGp::on_grid(kernel(), 0.1, 3.0, grid.clone()).unwrap()
                } else {
                    SparseGp::new(kernel(), 0.1, 3.0, grid.points()).unwrap()
                };
                let mut m = m
                    .with_truncation(t)
                    .and_then(|m| m.with_input_model(model))
                    .unwrap();
                m.add_all(&inputs, &y).unwrap();
                m
            };
            let (exact, cut) = (make(0.0), make(tau));
            let n = inputs.len() as f64;
            let err = (exact.psi2() - cut.psi2()).abs().max();
            // Φ weights each term by 1/λ ≤ 1/σ² = 100.
            assert!(
                err <= 100.0 * n * tau * sf4,
                "τ {tau} grid {on_grid} {model}: Φ off by {err}"
            );
            assert!(
                err > 0.0,
                "the truncation dropped nothing: the test is vacuous"
            );
            let abs_r: f64 = y.iter().map(|v| (v - 3.0).abs()).sum();
            let err_c = (exact.psi1_residuals() - cut.psi1_residuals()).abs().max();
            assert!(err_c <= 100.0 * abs_r * tau * kernel().variance());
        }
    }
}

/// The grid's Kronecker path and the general pair path give the same `Ψ2` (diagonal and zero
/// covariances), against the batch statistics of [`crate::psi`].
#[test]
fn grid_kronecker_path_equals_the_psi_statistics() {
    let (inputs, y) = data(30, 8);
    let grid = InducingGrid::new(vec![vec![0.0, 0.3, 0.45, 1.0], vec![0.1, 0.5, 0.9]]).unwrap();
    let mut model = SparseGp::on_grid(kernel(), 0.1, 0.0, grid.clone())
        .unwrap()
        .with_truncation(0.0)
        .and_then(|m| m.with_input_model(InputModel::PsiStatistics))
        .unwrap();
    model.add_all(&inputs, &y).unwrap();
    let stats = psi_statistics(&kernel(), &inputs, &grid.points()).unwrap();
    // Φ = Ψ2 / σ², c = Ψ1ᵀ r / σ².
    let err = (model.psi2() * 0.01 - &stats.psi2).abs().max();
    assert!(err < 1e-13, "{err}");
    let c = stats.psi1.transpose() * DVector::from_column_slice(&y);
    assert!((model.psi1_residuals() * 0.01 - c).abs().max() < 1e-12);
}

#[test]
fn grid_points_are_row_major_and_covering_tracks_the_lengthscale() {
    let g = InducingGrid::regular(&[(0.0, 1.0), (10.0, 12.0)], &[2, 3]).unwrap();
    let p = g.points();
    assert_eq!(p.nrows(), 6);
    assert_eq!((p[(0, 0)], p[(0, 1)]), (0.0, 10.0));
    assert_eq!((p[(1, 0)], p[(1, 1)]), (0.0, 11.0));
    assert_eq!((p[(3, 0)], p[(3, 1)]), (1.0, 10.0));
    let c = InducingGrid::covering(&[(0.0, 10.0), (0.0, 1.0)], &[1.0, 0.1], 0.5).unwrap();
    assert_eq!(c.axes()[0].len(), 21);
    assert_eq!(c.axes()[1].len(), 21);
    for (axis, l) in c.axes().iter().zip([1.0, 0.1]) {
        for w in axis.windows(2) {
            assert!(w[1] - w[0] <= 0.5 * l + 1e-12);
        }
    }
    assert!(InducingGrid::new(vec![vec![0.0, 0.0]]).is_err());
    assert!(InducingGrid::new(vec![vec![]]).is_err());
    assert!(InducingGrid::regular(&[(0.0, 1.0)], &[0]).is_err());
    assert!(InducingGrid::covering(&[(0.0, f64::NAN)], &[1.0], 0.5).is_err());
}

#[test]
fn bad_input_is_an_error_and_leaves_the_model_unchanged() {
    let mut model = SparseGp::new(
        kernel(),
        0.1,
        0.0,
        DMatrix::from_row_slice(1, 2, &[0.5, 0.5]),
    )
    .unwrap();
    assert!(
        model
            .add(&GaussianInput::point(&[0.1]).unwrap(), 1.0)
            .is_err()
    );
    assert!(
        model
            .add(&GaussianInput::point(&[0.1, 0.2]).unwrap(), f64::NAN)
            .is_err()
    );
    let (inputs, mut y) = data(3, 1);
    y[2] = f64::INFINITY;
    assert!(model.add_all(&inputs, &y).is_err());
    assert!(model.add_all(&inputs, &y[..2]).is_err());
    assert!(model.is_empty());
    assert_eq!(model.observations().unwrap().0.len(), 0);
    assert!(model.clone().with_truncation(1.0).is_err());
    assert!(model.clone().with_jitter(-1.0).is_err());
    model.add(&inputs.gaussian(0).unwrap(), 1.0).unwrap();
    assert!(model.clone().with_truncation(0.1).is_err(), "after data");
    model.discard_observations();
    assert!(model.with_log_params(&model.log_params()).is_err());
    assert!(model.bound_with_gradient().is_err());
}

fn finite_difference_check(model: &SparseGp, tol: f64) {
    let (value, grad) = model.bound_with_gradient().unwrap();
    assert!((value - model.bound().unwrap()).abs() < 1e-12 * value.abs());
    let theta = model.log_params();
    for k in 0..theta.len() {
        let h = 1e-5;
        let mut up = theta.clone();
        up[k] += h;
        let mut down = theta.clone();
        down[k] -= h;
        let fd = (model.with_log_params(&up).unwrap().bound().unwrap()
            - model.with_log_params(&down).unwrap().bound().unwrap())
            / (2.0 * h);
        assert!(
            (fd - grad[k]).abs() <= tol * (1.0 + fd.abs()),
            "θ[{k}]: analytic {} vs finite difference {fd}",
            grad[k]
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// The bound's gradient with respect to every log-hyperparameter against central finite
    /// differences: both input models, full, diagonal and zero input covariances, on a grid
    /// and off it, untruncated and truncated.
    #[test]
    fn bound_gradient_matches_finite_differences(
        seed in 0u64..1000,
        l0 in 0.15f64..0.35,
        l1 in 0.15f64..0.35,
        sf in 0.5f64..2.0,
        noise in 0.08f64..0.5,
        on_grid in any::<bool>(),
        truncated in any::<bool>(),
        psi in any::<bool>(),
    ) {
        let (inputs, y) = data(40, seed);
        let kernel = SquaredExponential::new(&[l0, l1], sf).unwrap();
        let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[4, 4]).unwrap();
        let model = if on_grid {
            SparseGp::on_grid(kernel, noise, 3.0, grid).unwrap()
        } else {
            SparseGp::new(kernel, noise, 3.0, grid.points()).unwrap()
        };
        let input_model = if psi { InputModel::PsiStatistics } else { InputModel::ExpectedKernel };
        let mut model = model
            .with_truncation(if truncated { 1e-6 } else { 0.0 })
            .and_then(|m| m.with_input_model(input_model))
            .unwrap();
        model.add_all(&inputs, &y).unwrap();
        finite_difference_check(&model, 1e-5);
    }
}

/// Learning raises the bound, and at point inputs with inducing points at the inputs it finds
/// what the exact GP's learning finds.
#[test]
fn learning_maximises_the_bound_like_the_exact_gp() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = 40;
    let x = DMatrix::from_fn(n, 2, |_, _| rng.random::<f64>());
    let y: Vec<f64> = (0..n)
        .map(|i| {
            (6.0 * x[(i, 0)]).sin() * (5.0 * x[(i, 1)]).cos() + 0.2 * (rng.random::<f64>() - 0.5)
        })
        .collect();
    let inputs = Inputs::from_points(&x).unwrap();
    let start = SquaredExponential::new(&[0.5, 0.5], 0.5).unwrap();
    let gp = GpParams::new(start.clone(), 0.3)
        .with_mean(0.5)
        .check()
        .unwrap();
    let options = LearnOptions::for_gp(&gp).with_restarts(2, 4);
    let (_, exact) = gp.learn(&inputs, &y, &options).unwrap();
    let mut sparse = SparseGp::new(start, 0.3, 0.5, x.clone())
        .unwrap()
        .with_truncation(0.0)
        .unwrap();
    sparse.add_all(&inputs, &y).unwrap();
    let before = sparse.bound().unwrap();
    let (learnt, report) = sparse.learn(&options).unwrap();
    assert!(report.log_marginal_likelihood > before + 1.0);
    assert_eq!(report.log_marginal_likelihood, learnt.bound().unwrap());
    assert!(
        (report.log_marginal_likelihood - exact.log_marginal_likelihood).abs() < 1e-3,
        "{} vs {}",
        report.log_marginal_likelihood,
        exact.log_marginal_likelihood
    );
    for (a, b) in report.params.iter().zip(&exact.params) {
        assert!(
            (a / b - 1.0).abs() < 0.02,
            "{:?} vs {:?}",
            report.params,
            exact.params
        );
    }
}

/// Across several batches of grid terms (more than one flush), `Ψ2` equals the batch
/// statistics, and the sums are bitwise the same on one thread as on all of them.
#[test]
fn batched_grid_terms_equal_the_batch_statistics_on_any_number_of_threads() {
    let (inputs, y) = data(1300, 21);
    let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[9, 7]).unwrap();
    let kernel = || SquaredExponential::new(&[0.12, 0.15], 1.1).unwrap();
    let build = || {
        let mut m = SparseGp::on_grid(kernel(), 0.1, 3.0, grid.clone())
            .unwrap()
            .with_truncation(0.0)
            .and_then(|m| m.with_input_model(InputModel::PsiStatistics))
            .unwrap();
        for i in 0..inputs.len() {
            m.add(&inputs.gaussian(i).unwrap(), y[i]).unwrap();
        }
        m
    };
    let all = build();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool.install(build);
    assert_eq!(
        all.psi2(),
        one.psi2(),
        "Ψ2 depends on the number of threads"
    );
    assert_eq!(
        all.bound().unwrap().to_bits(),
        one.bound().unwrap().to_bits()
    );
    let stats = psi_statistics(&kernel(), &inputs, &grid.points()).unwrap();
    let err = (all.psi2() * 0.01 - &stats.psi2).abs().max() / stats.psi2.abs().max();
    assert!(err < 1e-12, "{err}");
}

/// The expected-kernel model written directly in the observations' space with dense matrices:
/// `F = log N(y | m0, Q + Λ) - ½ Σ_i (e_i - Q_ii) / λ_i`, `Q = Ψ1 K⁻¹ Ψ1ᵀ`,
/// `e_i = E[k(x_i, x_i')]`, `λ_i = σ² + sf² - e_i`; predictions
/// `m0 + Q_q (Q + Λ)⁻¹ r` and `k(q, q) - Q_q (Q + Λ)⁻¹ Q_qᵀ`, `Q_q = k_qᵀ K⁻¹ Ψ1ᵀ`.
#[allow(clippy::too_many_arguments)]
fn expected_kernel_reference(
    kernel: &SquaredExponential,
    noise: f64,
    m0: f64,
    z: &DMatrix<f64>,
    jitter: f64,
    inputs: &Inputs,
    y: &[f64],
    queries: &Inputs,
) -> (f64, Vec<f64>, Vec<f64>) {
    let (m, n) = (z.nrows(), y.len());
    let row = |a: usize| -> Vec<f64> { z.row(a).iter().copied().collect() };
    let k = DMatrix::from_fn(m, m, |a, b| {
        kernel.eval(&row(a), &row(b)) + if a == b { jitter } else { 0.0 }
    });
    let kinv = k.clone().cholesky().unwrap().inverse();
    let psi1 = DMatrix::from_fn(n, m, |i, a| {
        kernel.expected(inputs.get(i), InputRef::point(&row(a)))
    });
    let q = &psi1 * &kinv * psi1.transpose();
    let sf2 = kernel.variance();
    let e: Vec<f64> = (0..n)
        .map(|i| kernel.expected(inputs.get(i), inputs.get(i)))
        .collect();
    let lambda: Vec<f64> = e.iter().map(|e| noise * noise + sf2 - e).collect();
    let cov = &q + DMatrix::from_diagonal(&DVector::from_column_slice(&lambda));
    let chol = cov.clone().cholesky().unwrap();
    let r = DVector::from_iterator(n, y.iter().map(|v| v - m0));
    let alpha = chol.solve(&r);
    let log_n = -0.5 * r.dot(&alpha)
        - 0.5 * chol.determinant().ln()
        - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    let trace: f64 = (0..n).map(|i| (e[i] - q[(i, i)]) / lambda[i]).sum();
    let (mut means, mut vars) = (Vec::new(), Vec::new());
    for j in 0..queries.len() {
        let qj = queries.get(j);
        let kq = DVector::from_fn(m, |a, _| kernel.expected(qj, InputRef::point(&row(a))));
        let qq = &psi1 * (&kinv * &kq);
        means.push(m0 + qq.dot(&alpha));
        vars.push(kernel.expected_diag(qj, Diagonal::SameInput) - qq.dot(&chol.solve(&qq)));
    }
    (log_n - 0.5 * trace, means, vars)
}

/// The expected-kernel model streamed (grid and general paths) equals its dense form in the
/// observations' space to 1e-10.
#[test]
fn expected_kernel_model_equals_its_dense_form() {
    let (inputs, y) = data(70, 13);
    let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[4, 3]).unwrap();
    let z = grid.points();
    let jitter = DEFAULT_JITTER * kernel().variance();
    let (bound, means, vars) =
        expected_kernel_reference(&kernel(), 0.15, 3.0, &z, jitter, &inputs, &y, &queries());
    for on_grid in [true, false] {
        let mut model = if on_grid {
            SparseGp::on_grid(kernel(), 0.15, 3.0, grid.clone()).unwrap()
        } else {
            SparseGp::new(kernel(), 0.15, 3.0, z.clone()).unwrap()
        }
        .with_truncation(0.0)
        .unwrap();
        assert_eq!(model.input_model(), InputModel::ExpectedKernel);
        for i in 0..inputs.len() {
            model.add(&inputs.gaussian(i).unwrap(), y[i]).unwrap();
        }
        let got = model.bound().unwrap();
        assert!(
            (got - bound).abs() <= 1e-10 * bound.abs(),
            "grid {on_grid}: {got} vs {bound}"
        );
        let (m, v) = model.predict(&queries()).unwrap();
        for j in 0..means.len() {
            assert!(
                (m[j] - means[j]).abs() <= 1e-10 * means[j].abs(),
                "mean {j}"
            );
            assert!(
                (v[j] - vars[j]).abs() <= 1e-10 * kernel().variance(),
                "var {j}"
            );
        }
    }
}

/// With inducing points dense enough, the expected-kernel model's predictions and bound
/// converge to the exact uncertain-input GP's (uncertain inputs, full covariances included):
/// the gaps shrink with the grid's density (measured with spacing 1.8, 0.9 and 0.5
/// lengthscales: prediction gaps 0.47, 4.5e-3, 3.5e-5; LML - bound 247, 2.0, 4.3e-5).
#[test]
fn expected_kernel_model_converges_to_the_exact_gp() {
    let (inputs, y) = data(80, 17);
    let kernel = SquaredExponential::new(&[0.3, 0.35], 1.0).unwrap();
    let exact = GpParams::new(kernel.clone(), 0.1)
        .with_mean(3.0)
        .check()
        .unwrap()
        .fit(&inputs, &y)
        .unwrap();
    let q = queries();
    let p = exact.predict(&q).unwrap();
    let lml = exact.log_marginal_likelihood();
    let mut gaps = Vec::new();
    for k in [4, 7, 12] {
        let grid = InducingGrid::regular(&[(-0.3, 1.3), (-0.3, 1.3)], &[k, k]).unwrap();
        let mut model = SparseGp::on_grid(kernel.clone(), 0.1, 3.0, grid)
            .unwrap()
            .with_jitter(1e-8)
            .unwrap();
        model.add_all(&inputs, &y).unwrap();
        let (m, v) = model.predict(&q).unwrap();
        let gap = (0..q.len())
            .map(|j| {
                (m[j] - p.mean[j])
                    .abs()
                    .max((v[j] - p.latent_variance[j]).abs())
            })
            .fold(0.0, f64::max);
        let bound = model.bound().unwrap();
        assert!(bound <= lml + 1e-6, "a lower bound: {bound} vs {lml}");
        eprintln!(
            "k {k}: prediction gap {gap:.2e}, LML - bound {:.2e}",
            lml - bound
        );
        gaps.push((gap, lml - bound));
    }
    assert!(
        gaps[0].0 > 0.1 && gaps[1].0 < 1e-2 && gaps[2].0 < 1e-4,
        "{gaps:?}"
    );
    assert!(gaps[2].1 < 1e-4 && gaps[0].1 > 10.0 * gaps[1].1, "{gaps:?}");
}

/// Queries whose near inducing points are a small part of `M` take the gather path (not the
/// block product); it equals the dense form to the truncation's order.
#[test]
fn predictions_over_a_few_near_points_equal_the_dense_form() {
    let (inputs, y) = data(150, 23);
    let kernel = SquaredExponential::new(&[0.04, 0.04], 1.0).unwrap();
    let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[30, 30]).unwrap();
    let mut model = SparseGp::on_grid(kernel.clone(), 0.1, 3.0, grid.clone()).unwrap();
    model.add_all(&inputs, &y).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut q = Inputs::empty(2).unwrap();
    for _ in 0..300 {
        let u = [rng.random::<f64>(), rng.random::<f64>()];
        q.push(&GaussianInput::diagonal(&u, &[1e-4, 2e-4]).unwrap())
            .unwrap();
    }
    // The near points of each query: about 14 × 14 of the 900, far below the product's cut.
    let mut local = Local::default();
    assert!(model.local_psi1(q.get(0), &mut local));
    assert!(local.idx.len() < 300, "{}", local.idx.len());
    let jitter = DEFAULT_JITTER * kernel.variance();
    let (_, means, vars) =
        expected_kernel_reference(&kernel, 0.1, 3.0, &grid.points(), jitter, &inputs, &y, &q);
    let (m, v) = model.predict(&q).unwrap();
    for j in 0..q.len() {
        assert!(
            (m[j] - means[j]).abs() < 1e-6,
            "mean {j}: {} vs {}",
            m[j],
            means[j]
        );
        assert!(
            (v[j] - vars[j]).abs() < 1e-6,
            "var {j}: {} vs {}",
            v[j],
            vars[j]
        );
    }
}

#[test]
fn a_capped_covering_grid_widens_every_axis_evenly() {
    let bounds = [(0.0, 100.0), (0.0, 50.0)];
    let full = InducingGrid::covering(&bounds, &[3.0, 3.0], 0.6).unwrap();
    // ⌈100 / 1.8⌉ + 1 = 57 and ⌈50 / 1.8⌉ + 1 = 29 points.
    assert_eq!(full.axes()[0].len(), 57);
    assert_eq!(full.axes()[1].len(), 29);
    assert_eq!(
        InducingGrid::covering_at_most(&bounds, &[3.0, 3.0], 0.6, 57 * 29).unwrap(),
        full
    );
    let capped = InducingGrid::covering_at_most(&bounds, &[3.0, 3.0], 0.6, 800).unwrap();
    assert!(capped.len() <= 800, "{}", capped.len());
    // Scaled by √(800 / 1653) ≈ 0.696: 39 and 20 points, both spacings ≈ 1.44× wider.
    assert_eq!(capped.axes()[0].len(), 39);
    assert_eq!(capped.axes()[1].len(), 20);
    assert!(capped.is_regular());
    assert_eq!(capped.axes()[0][0], 0.0);
    assert_eq!(capped.axes()[0][38], 100.0);
    let one = InducingGrid::covering_at_most(&bounds, &[3.0, 3.0], 0.6, 1).unwrap();
    assert_eq!(one.len(), 1);
    assert!(InducingGrid::covering_at_most(&bounds, &[3.0, 3.0], 0.6, 0).is_err());
}

/// Expected-kernel terms whose near points cover the grid are added as one matrix product
/// (`Psi2State::flush` with `dense_rows`): the sum equals `Σ_i ψ_i ψ_iᵀ / λ_i` from the batch
/// Ψ1 and does not depend on the number of threads; terms that touch a small part of the grid
/// are not.
#[test]
fn covering_rank_one_terms_are_one_product_on_any_number_of_threads() {
    let (inputs, y) = data(1300, 22);
    let grid = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[9, 7]).unwrap();
    let kernel = SquaredExponential::new(&[0.5, 0.6], 1.1).unwrap();
    let build = || {
        let mut m = SparseGp::on_grid(kernel.clone(), 0.1, 3.0, grid.clone()).unwrap();
        for i in 0..inputs.len() {
            m.add(&inputs.gaussian(i).unwrap(), y[i]).unwrap();
        }
        m
    };
    let all = build();
    assert!(all.stats.psi2.lock().dense_pays());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool.install(build);
    assert_eq!(all.psi2(), one.psi2(), "Φ depends on the number of threads");
    let stats = psi_statistics(&kernel, &inputs, &grid.points()).unwrap();
    let mut reference = DMatrix::zeros(63, 63);
    for i in 0..inputs.len() {
        let (lambda, _) = all.observation_variances(inputs.get(i)).unwrap();
        let row = stats.psi1.row(i).transpose();
        reference += &row * row.transpose() / lambda;
    }
    let err = (all.psi2() - &reference).abs().max() / reference.abs().max();
    assert!(err < 1e-12, "{err}");

    let narrow = SquaredExponential::new(&[0.02, 0.02], 1.1).unwrap();
    let fine = InducingGrid::regular(&[(0.0, 1.0), (0.0, 1.0)], &[40, 40]).unwrap();
    let mut m = SparseGp::on_grid(narrow, 0.1, 3.0, fine).unwrap();
    for i in 0..100 {
        m.add(&GaussianInput::point(inputs.get(i).mean).unwrap(), y[i])
            .unwrap();
    }
    assert!(!m.stats.psi2.lock().dense_pays());
}
