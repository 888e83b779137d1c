"""`uibo.SparseGaussianProcess` against GPy's sparse GP with uncertain inputs, run here.

GPy (requirements-test.txt) fits `SparseGPRegression(X, Y, Z=Z, X_variance=S)` (VarDTC with the
Ψ statistics of the RBF kernel) on the same data, inducing points and fixed hyperparameters;
the bound must agree to 1e-8 relative and the latent predictions to 1e-8, with GPy's
1e-8 on K_mm's diagonal on both sides (uibo's default, 1e-10 sf², moves the bound by ~3e-7).
"""

from __future__ import annotations

import numpy as np
import pytest

import uibo


def data(seed: int, n: int, m: int):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 2))
    S = rng.uniform(0.0005, 0.01, size=(n, 2))
    y = np.sin(6 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.standard_normal(n)
    Z = rng.uniform(size=(m, 2))
    Xq = rng.uniform(-0.1, 1.1, size=(9, 2))
    return X, S, y, Z, Xq


@pytest.mark.parametrize("seed,n,m", [(3, 60, 10), (4, 200, 30)])
def test_bound_and_predictions_equal_gpy(seed, n, m):
    import GPy

    X, S, y, Z, Xq = data(seed, n, m)
    lengthscale, signal_std, noise_std = np.array([0.25, 0.4]), 1.1, 0.12
    kern = GPy.kern.RBF(2, variance=signal_std**2, lengthscale=lengthscale, ARD=True)
    ref = GPy.models.SparseGPRegression(X, y[:, None], kernel=kern, Z=Z, X_variance=S)
    ref.likelihood.variance = noise_std**2
    ref.parameters_changed()
    ref_mean, ref_var = ref.predict_noiseless(Xq)

    gp = uibo.SparseGaussianProcess(Z, lengthscale, signal_std=signal_std, noise_std=noise_std,
                                    jitter=1e-8)  # GPy's VarDTC const_jitter
    gp.fit(X, y, X_cov=S)
    assert gp.n_samples == n
    np.testing.assert_allclose(gp.log_marginal_likelihood(), float(np.squeeze(ref.log_likelihood())),
                               rtol=1e-8)
    mean, std = gp.predict(Xq, return_std=True)
    # Predictions of a unit-scale function to 1e-8 absolute: with M = 30 the two factorisations
    # (GPy's and ours) differ by up to 6e-9 (2e-8 relative at a mean of -0.24).
    np.testing.assert_allclose(mean, ref_mean[:, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(std**2, ref_var[:, 0], rtol=1e-7, atol=1e-10)


def grid(k: int) -> np.ndarray:
    g = np.linspace(-0.1, 1.1, k)
    return np.array([[a, b] for a in g for b in g])


def test_adding_one_by_one_equals_fitting():
    X, S, y, _, Xq = data(5, 80, 1)
    batch = uibo.SparseGaussianProcess(grid(8), 0.3, noise_std=0.1, mean=0.5).fit(X, y, X_cov=S)
    stream = uibo.SparseGaussianProcess(grid(8), 0.3, noise_std=0.1, mean=0.5)
    for x, s, t in zip(X, S, y):
        stream.add(x, t, x_cov=s)
    np.testing.assert_allclose(stream.log_marginal_likelihood(), batch.log_marginal_likelihood(),
                               rtol=1e-10)
    np.testing.assert_allclose(stream.predict(Xq), batch.predict(Xq), rtol=1e-10, atol=1e-12)


def test_at_points_dense_inducing_points_give_the_exact_gp():
    X, _, y, _, Xq = data(5, 80, 1)
    exact = uibo.GaussianProcess(0.3, noise_std=0.1, mean=0.5).fit(X, y)
    e_mean, e_std = exact.predict(Xq, return_std=True)
    gaps = []
    for k in (6, 12):  # spacing 0.24 and 0.11 for l = 0.3; measured 1.0e-2 and 4.7e-8
        sparse = uibo.SparseGaussianProcess(grid(k), 0.3, noise_std=0.1, mean=0.5).fit(X, y)
        mean, std = sparse.predict(Xq, return_std=True)
        gaps.append(max(np.max(np.abs(mean - e_mean)), np.max(np.abs(std - e_std))))
        if k == 6:  # a lower bound (denser grids sit within rounding of the exact value)
            assert sparse.log_marginal_likelihood() < exact.log_marginal_likelihood()
    assert gaps[1] < 1e-6 < gaps[0]


def test_with_uncertain_inputs_the_sparse_model_is_not_the_expected_kernel_gp():
    """The Ψ-statistics bound approximates the GP whose observations are f at random
    locations; uibo's exact GP puts the expected kernel in the Gram matrix. The two differ by
    an amount that grows with the input variance and does not shrink with more inducing points
    (measured: 0.05 at 0.1 × S, 0.22 at S, the same at M = 144 and 400)."""
    X, S, y, _, Xq = data(5, 80, 1)
    gap = {}
    for scale in (0.1, 1.0):
        for k in (12, 20):
            sparse = uibo.SparseGaussianProcess(grid(k), 0.3, noise_std=0.1, mean=0.5)
            mean = sparse.fit(X, y, X_cov=scale * S).predict(Xq)
            exact = uibo.GaussianProcess(0.3, noise_std=0.1, mean=0.5).fit(X, y, X_cov=scale * S)
            gap[scale, k] = np.max(np.abs(mean - exact.predict(Xq)))
    assert gap[0.1, 20] < gap[1.0, 20]
    assert abs(gap[1.0, 12] - gap[1.0, 20]) < 0.1 * gap[1.0, 20]


def test_bad_input_is_typed():
    Z = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(uibo.NotFittedError):
        uibo.SparseGaussianProcess(Z, 0.3).predict([[0.5, 0.5]])
    with pytest.raises(uibo.InvalidInputError):
        uibo.SparseGaussianProcess(Z, 0.3, noise_std=0.0)
    with pytest.raises(uibo.InvalidInputError):
        uibo.SparseGaussianProcess(np.zeros((0, 2)), 0.3)
    with pytest.raises(uibo.ShapeError):
        uibo.SparseGaussianProcess(Z, [0.3, 0.3, 0.3])
    gp = uibo.SparseGaussianProcess(Z, 0.3)
    with pytest.raises(uibo.ShapeError):
        gp.fit([[0.1, 0.2, 0.3]], [1.0])
    with pytest.raises(uibo.InvalidInputError):
        gp.add([0.1, np.nan], 1.0)
    with pytest.raises(uibo.InvalidInputError):
        gp.add([0.1, 0.2], 1.0, x_cov=[[1.0, 2.0], [2.0, 1.0]])
    assert gp.n_samples == 0
    assert gp.inducing_points.shape == (2, 2) and "n_samples=0" in repr(gp)
