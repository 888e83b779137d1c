"""GaussianProcess: parity with scikit-learn on points, the expected kernel by Monte Carlo,
incremental updates, learning, pickling."""

import pickle

import numpy as np
import pytest

import uibo


def data(n=40, d=2, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, d))
    y = np.sin(6 * X[:, 0]) + X[:, 1] ** 2
    return X, y


def sklearn_model(lengthscale, signal_std, noise_std, X, y):
    from sklearn import gaussian_process as sk_gp
    from sklearn.gaussian_process import kernels as sk_kernels

    kernel = sk_kernels.ConstantKernel(signal_std**2, "fixed") * sk_kernels.RBF(
        lengthscale, "fixed"
    )
    return sk_gp.GaussianProcessRegressor(kernel, alpha=noise_std**2, optimizer=None).fit(X, y)


@pytest.mark.parametrize("lengthscale", [0.3, [0.2, 0.5]])
def test_point_inputs_match_sklearn_mean_std_and_lml_to_1e8(lengthscale):
    X, y = data()
    Xs, _ = data(25, seed=1)
    ours = uibo.GaussianProcess(lengthscale, signal_std=1.3, noise_std=0.1).fit(X, y)
    ref = sklearn_model(lengthscale, 1.3, 0.1, X, y)
    mean, std = ours.predict(Xs, return_std=True)
    ref_mean, ref_std = ref.predict(Xs, return_std=True)
    np.testing.assert_allclose(mean, ref_mean, rtol=0, atol=1e-8)
    np.testing.assert_allclose(std, ref_std, rtol=0, atol=1e-8)
    _, cov = ours.predict(Xs, return_cov=True)
    _, ref_cov = ref.predict(Xs, return_cov=True)
    np.testing.assert_allclose(cov, ref_cov, rtol=0, atol=1e-8)
    assert ours.log_marginal_likelihood() == pytest.approx(
        ref.log_marginal_likelihood_value_, rel=0, abs=1e-8
    )


def test_lml_gradient_matches_sklearn_in_log_space():
    from sklearn import gaussian_process as sk_gp
    from sklearn.gaussian_process import kernels as sk_kernels

    X, y = data()
    ours = uibo.GaussianProcess([0.2, 0.5], signal_std=1.3, noise_std=0.1).fit(X, y)
    value, grad = ours.log_marginal_likelihood(eval_gradient=True)
    kernel = sk_kernels.ConstantKernel(1.3**2) * sk_kernels.RBF([0.2, 0.5])
    ref = sk_gp.GaussianProcessRegressor(kernel, alpha=0.01, optimizer=None).fit(X, y)
    ref_value, ref_grad = ref.log_marginal_likelihood(kernel.theta, eval_gradient=True)
    assert value == pytest.approx(ref_value, abs=1e-8)
    # sklearn: θ = (log sf², log l1, log l2); ours: (log l1, log l2, log sf, log sn)
    np.testing.assert_allclose(grad[:2], ref_grad[1:], rtol=1e-8, atol=1e-8)
    assert grad[2] == pytest.approx(2 * ref_grad[0], rel=1e-8, abs=1e-8)
    assert grad.shape == (4,)


def test_lml_gradient_matches_finite_differences_with_uncertain_inputs():
    X, y = data(30)
    X_cov = np.full_like(X, 0.05**2)
    theta = np.log([0.2, 0.4, 1.1, 0.15])

    def lml(t):
        l1, l2, sf, sn = np.exp(t)
        gp = uibo.GaussianProcess([l1, l2], signal_std=sf, noise_std=sn)
        return gp.fit(X, y, X_cov=X_cov).log_marginal_likelihood()

    _, grad = (
        uibo.GaussianProcess(np.exp(theta[:2]), np.exp(theta[2]), np.exp(theta[3]))
        .fit(X, y, X_cov=X_cov)
        .log_marginal_likelihood(eval_gradient=True)
    )
    h = 1e-6
    fd = [(lml(theta + h * e) - lml(theta - h * e)) / (2 * h) for e in np.eye(4)]
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)


def test_expected_kernel_matches_monte_carlo_for_full_covariances():
    rng = np.random.default_rng(3)
    ma, mb = np.array([0.1, 0.3]), np.array([0.25, 0.2])
    Sa = np.array([[0.02, 0.008], [0.008, 0.015]])
    Sb = np.array([[0.01, -0.004], [-0.004, 0.03]])
    ls, sf = np.array([0.2, 0.35]), 1.4
    exact = uibo.expected_se_kernel(ma, Sa, mb, Sb, ls, sf)
    n = 400_000
    xa = rng.multivariate_normal(ma, Sa, size=n)
    xb = rng.multivariate_normal(mb, Sb, size=n)
    k = sf**2 * np.exp(-0.5 * np.sum(((xa - xb) / ls) ** 2, axis=1))
    # 5 standard errors of the Monte Carlo mean (about 0.002 here)
    assert abs(k.mean() - exact) < 5 * k.std() / np.sqrt(n)
    # zero covariances give the plain kernel
    plain = uibo.expected_se_kernel(ma, None, mb, None, ls, sf)
    assert plain == pytest.approx(sf**2 * np.exp(-0.5 * np.sum(((ma - mb) / ls) ** 2)), rel=1e-14)


def test_sigma_points_reproduce_mean_and_covariance():
    mean = np.array([0.5, -1.0, 2.0])
    A = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 0.3]])
    points, weights = uibo.sigma_points(mean, A, k=1.0)
    assert points.shape == (7, 3) and weights.shape == (7,)
    assert weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(weights @ points, mean, atol=1e-12)
    centred = points - mean
    np.testing.assert_allclose((weights[:, None] * centred).T @ centred, A, atol=1e-12)


def test_incremental_add_equals_a_refit_with_uncertain_inputs():
    X, y = data(30)
    X_cov = np.tile(np.array([[0.003, 0.001], [0.001, 0.002]]), (30, 1, 1))
    gp = uibo.GaussianProcess(0.25, noise_std=0.1, mean=0.2)
    for i in range(30):
        gp.add(X[i], y[i], x_cov=X_cov[i])
    refit = uibo.GaussianProcess(0.25, noise_std=0.1, mean=0.2).fit(X, y, X_cov=X_cov)
    Xs, _ = data(10, seed=5)
    np.testing.assert_allclose(gp.predict(Xs), refit.predict(Xs), atol=1e-9)
    assert gp.log_marginal_likelihood() == pytest.approx(refit.log_marginal_likelihood(), abs=1e-9)
    assert gp.n_samples == 30 and gp.n_features == 2


def test_uncertain_inputs_variances_and_covariances_agree():
    X, y = data(20)
    var = np.full_like(X, 0.01)
    a = uibo.GaussianProcess(0.3).fit(X, y, X_cov=var)
    b = uibo.GaussianProcess(0.3).fit(X, y, X_cov=np.array([np.diag(v) for v in var]))
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    # uncertainty smooths: the fit to the data is worse than with points
    p = uibo.GaussianProcess(0.3).fit(X, y)
    assert np.abs(p.predict(X) - y).mean() < np.abs(a.predict(X) - y).mean()


def test_optimize_raises_the_lml_and_updates_the_properties():
    X, y = data(40)
    gp = uibo.GaussianProcess(1.0, signal_std=0.5, noise_std=0.5).fit(X, y)
    before = gp.log_marginal_likelihood()
    assert gp.optimize(restarts=2, seed=1) is gp
    after = gp.log_marginal_likelihood()
    assert after > before + 1.0
    report = gp.optimization_report
    assert report["log_marginal_likelihood"] == pytest.approx(after)
    assert gp.lengthscale.shape == (2,)
    assert set(gp.hyperparameters) == {"lengthscale[0]", "lengthscale[1]", "signal_std", "noise_std"}
    assert gp.hyperparameters["noise_std"] == gp.noise_std
    cobyla = uibo.GaussianProcess(1.0, 0.5, 0.5).fit(X, y).optimize(method="cobyla", restarts=0)
    assert cobyla.log_marginal_likelihood() > before
    fixed = uibo.GaussianProcess(1.0, 0.5, 0.5).fit(X, y)
    fixed.optimize(restarts=0, fixed=["noise_std"], bounds={"lengthscale": (0.05, 2.0)})
    assert fixed.noise_std == 0.5
    assert np.all((fixed.lengthscale >= 0.05) & (fixed.lengthscale <= 2.0))


def test_pickle_round_trip_keeps_hyperparameters_and_predictions():
    X, y = data(25)
    X_cov = np.full_like(X, 0.02**2)
    gp = uibo.GaussianProcess([0.3, 0.4], 1.2, 0.1, mean=0.5, diagonal="embedding")
    gp.fit(X, y, X_cov=X_cov)
    gp.add([0.5, 0.5], 0.7, x_cov=[[0.001, 0.0005], [0.0005, 0.002]])
    back = pickle.loads(pickle.dumps(gp))
    assert back.diagonal == "embedding" and back.mean == 0.5 and back.n_samples == 26
    np.testing.assert_array_equal(back.lengthscale, gp.lengthscale)
    Xs, _ = data(10, seed=7)
    np.testing.assert_allclose(back.predict(Xs), gp.predict(Xs), rtol=1e-12, atol=1e-12)
    Xb, Cb, yb = back.training_data()
    Xa, Ca, ya = gp.training_data()
    np.testing.assert_array_equal(Xa, Xb)
    np.testing.assert_array_equal(Ca, Cb)
    np.testing.assert_array_equal(ya, yb)
    unfitted = pickle.loads(pickle.dumps(uibo.GaussianProcess(0.2)))
    assert not unfitted.is_fitted
    learnt = uibo.GaussianProcess(1.0).fit(X, y).optimize(restarts=0)
    assert pickle.loads(pickle.dumps(learnt)).hyperparameters == learnt.hyperparameters


def test_predict_returns_the_requested_moments():
    X, y = data(10)
    gp = uibo.GaussianProcess(0.3).fit(X, y)
    assert gp.predict(X).shape == (10,)
    mean, std = gp.predict(X, return_std=True)
    mean2, cov = gp.predict(X, return_cov=True)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), std, atol=1e-12)
    np.testing.assert_array_equal(mean, mean2)
    # lists and ints are accepted like arrays
    assert gp.predict([[0, 0]]).shape == (1,)
