"""`uibo.SparseGaussianProcess` against GPy's sparse GP with uncertain inputs, run here.

GPy (requirements-test.txt) fits `SparseGPRegression(X, Y, Z=Z, X_variance=S)` (VarDTC with the
Ψ statistics of the RBF kernel) on the same data, inducing points and fixed hyperparameters;
the bound must agree to 1e-8 relative and the latent predictions to 1e-8, with GPy's
1e-8 on K_mm's diagonal on both sides (uibo's default, 1e-10 sf², moves the bound by ~3e-7) and
no truncation (GPy keeps every term). The bound's gradient is checked against central
differences of GPy's bound, and learning against SciPy maximising GPy's bound: GPy's own
parameter gradients for this model (``kern.lengthscale.gradient`` with ``X_variance``) disagree
with differences of its own bound (measured: 164 against 777), so they are not used.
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
                                    jitter=1e-8, truncation=0.0,  # GPy's VarDTC const_jitter
                                    input_model="psi-statistics")
    gp.fit(X, y, X_cov=S)
    assert gp.n_samples == n
    np.testing.assert_allclose(gp.log_marginal_likelihood(), float(np.squeeze(ref.log_likelihood())),
                               rtol=1e-8)
    mean, std = gp.predict(Xq, return_std=True)
    # Predictions of a unit-scale function to 2e-8 absolute: with M = 30 random inducing points
    # (K_mm's condition number 3e6) the two factorisations (GPy's and ours) differ by up to
    # 1.3e-8 (5e-8 relative at a mean of -0.28); at M = 10 (condition number 3e3) by 4e-12.
    np.testing.assert_allclose(mean, ref_mean[:, 0], rtol=0, atol=2e-8)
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


def test_the_psi_statistics_model_is_not_the_expected_kernel_gp():
    """The Ψ-statistics bound approximates the GP whose observations are f at random
    locations; uibo's exact GP puts the expected kernel in the Gram matrix. The two differ by
    an amount that grows with the input variance and does not shrink with more inducing points
    (measured: 0.05 at 0.1 × S, 0.22 at S, the same at M = 144 and 400)."""
    X, S, y, _, Xq = data(5, 80, 1)
    gap = {}
    for scale in (0.1, 1.0):
        for k in (12, 20):
            sparse = uibo.SparseGaussianProcess(grid(k), 0.3, noise_std=0.1, mean=0.5,
                                                input_model="psi-statistics")
            mean = sparse.fit(X, y, X_cov=scale * S).predict(Xq)
            exact = uibo.GaussianProcess(0.3, noise_std=0.1, mean=0.5).fit(X, y, X_cov=scale * S)
            gap[scale, k] = np.max(np.abs(mean - exact.predict(Xq)))
    assert gap[0.1, 20] < gap[1.0, 20]
    assert abs(gap[1.0, 12] - gap[1.0, 20]) < 0.1 * gap[1.0, 20]


def test_the_expected_kernel_model_converges_to_the_exact_gp_with_uncertain_inputs():
    """The default model: with the inducing points dense enough, its predictions and bound
    converge to uibo's exact uncertain-input GP (measured on this data, at grid spacings of
    1.33, 0.57 and 0.33 lengthscales: largest mean or std gap 0.22, 6.9e-5, 1.2e-7; LML - bound
    22.7, 8.2e-4, 2.2e-6)."""
    X, S, y, _, Xq = data(5, 80, 1)
    exact = uibo.GaussianProcess(0.3, noise_std=0.1, mean=0.5).fit(X, y, X_cov=S)
    e_mean, e_std = exact.predict(Xq, return_std=True)
    lml = exact.log_marginal_likelihood()
    gaps = []
    for k in (4, 8, 13):
        sparse = uibo.SparseGaussianProcess(grid(k), 0.3, noise_std=0.1, mean=0.5, jitter=1e-8)
        assert sparse.input_model == "expected-kernel"
        mean, std = sparse.fit(X, y, X_cov=S).predict(Xq, return_std=True)
        bound = sparse.log_marginal_likelihood()
        assert bound <= lml + 1e-6
        gaps.append((max(np.max(np.abs(mean - e_mean)), np.max(np.abs(std - e_std))), lml - bound))
    assert gaps[0][0] > 0.1 and gaps[1][0] < 1e-3 and gaps[2][0] < 1e-6
    assert gaps[0][1] > 1.0 and gaps[1][1] < 1e-2 and gaps[2][1] < 1e-4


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
    # The default spacing, 0.6 lengthscales: ⌈10 / 0.6⌉ + 1 = 18 points per axis.
    assert uibo.SparseGaussianProcess(lengthscale=1.0, grid_bounds=[(0, 10), (0, 10)]
                                      ).inducing_points.shape == (18 * 18, 2)


def gpy_bound(X, S, y, Z, log_params):
    import GPy

    ls, sf, sn = np.exp(log_params[:2]), np.exp(log_params[2]), np.exp(log_params[3])
    kern = GPy.kern.RBF(2, variance=sf**2, lengthscale=ls, ARD=True)
    ref = GPy.models.SparseGPRegression(X, y[:, None], kernel=kern, Z=Z, X_variance=S)
    ref.likelihood.variance = sn**2
    ref.parameters_changed()
    return float(np.squeeze(ref.log_likelihood()))


def test_bound_gradient_equals_differences_of_gpys_bound():
    X, S, y, Z, _ = data(3, 60, 10)
    theta = np.log([0.25, 0.4, 1.1, 0.12])
    gp = uibo.SparseGaussianProcess(Z, np.exp(theta[:2]), signal_std=np.exp(theta[2]),
                                    noise_std=np.exp(theta[3]), jitter=1e-8, truncation=0.0,
                                    input_model="psi-statistics")
    value, gradient = gp.fit(X, y, X_cov=S).log_marginal_likelihood(eval_gradient=True)
    assert gradient.shape == (4,)
    h = 1e-5
    for k in range(4):
        up, down = theta.copy(), theta.copy()
        up[k] += h
        down[k] -= h
        fd = (gpy_bound(X, S, y, Z, up) - gpy_bound(X, S, y, Z, down)) / (2 * h)
        # GPy's jitter is a constant 1e-8; ours scales with sf² (a 1e-8 × relative difference).
        np.testing.assert_allclose(gradient[k], fd, rtol=1e-6, atol=1e-5)


def test_optimize_finds_the_maximum_of_gpys_bound():
    from scipy.optimize import minimize

    X, S, y, Z, _ = data(6, 80, 12)
    start = np.log([0.5, 0.5, 1.0, 0.3])
    gp = uibo.SparseGaussianProcess(Z, np.exp(start[:2]), signal_std=np.exp(start[2]),
                                    noise_std=np.exp(start[3]), jitter=1e-8, truncation=0.0,
                                    input_model="psi-statistics")
    # Bounds where GPy's factorisations stay positive definite (it raises LinAlgError beyond).
    bounds = {"lengthscale": (0.05, 5.0), "signal_std": (0.1, 10.0), "noise_std": (0.01, 1.0)}
    gp.fit(X, y, X_cov=S).optimize(restarts=2, seed=1, bounds=bounds)
    report = gp.optimization_report
    log_bounds = [np.log(bounds[k]) for k in ("lengthscale", "lengthscale", "signal_std",
                                               "noise_std")]
    ref = minimize(lambda t: -gpy_bound(X, S, y, Z, t), start, method="L-BFGS-B",
                   bounds=log_bounds)
    assert ref.success
    ours = [report["params"][k] for k in ("lengthscale[0]", "lengthscale[1]", "signal_std",
                                           "noise_std")]
    # Our optimum is at least SciPy's from the same start (measured: higher by 0.012, SciPy
    # stops early on difference gradients), GPy's bound there is our bound there, and SciPy
    # started there finds nothing better: a maximum of GPy's bound. (Our jitter scales with
    # sf², GPy's stays 1e-8: at the optimum the two bounds differ by 1e-4, so GPy's is compared
    # with a model rebuilt with jitter 1e-8.)
    assert report["log_marginal_likelihood"] >= -ref.fun - 1e-6
    rebuilt = uibo.SparseGaussianProcess(Z, ours[:2], signal_std=ours[2], noise_std=ours[3],
                                         jitter=1e-8, truncation=0.0,
                                         input_model="psi-statistics").fit(X, y, X_cov=S)
    np.testing.assert_allclose(gpy_bound(X, S, y, Z, np.log(ours)),
                               rebuilt.log_marginal_likelihood(), rtol=1e-8)
    np.testing.assert_allclose(rebuilt.log_marginal_likelihood(),
                               report["log_marginal_likelihood"], rtol=1e-5)
    again = minimize(lambda t: -gpy_bound(X, S, y, Z, t), np.log(ours), method="L-BFGS-B",
                     bounds=log_bounds)
    assert -again.fun <= gpy_bound(X, S, y, Z, np.log(ours)) + 1e-5
    np.testing.assert_allclose(gp.lengthscale, ours[:2])
    assert gp.signal_std == ours[2] and gp.noise_std == ours[3]
    assert gp.log_marginal_likelihood() == report["log_marginal_likelihood"]
    gp.add([0.5, 0.5], 1.0)
    assert gp.optimization_report is None


def test_grid_bounds_place_a_regular_grid_that_tracks_the_lengthscale():
    X, S, y, _, Xq = data(5, 200, 1)
    gp = uibo.SparseGaussianProcess(lengthscale=[0.2, 0.1], grid_bounds=[(0, 1), (0, 1)],
                                    spacing=0.7)
    Z = gp.inducing_points  # spacing ≤ 0.7 lengthscales: ⌈1 / 0.14⌉ + 1 and ⌈1 / 0.07⌉ + 1
    assert Z.shape == (9 * 16, 2)
    assert np.allclose(np.unique(Z[:, 0]), np.linspace(0, 1, 9))
    assert np.allclose(np.unique(Z[:, 1]), np.linspace(0, 1, 16))
    # The grid (fast path) and the same points given as a matrix (general path) give the same
    # model untruncated (measured 9e-13; at spacing 0.5 K_mm's conditioning amplifies the two
    # paths' rounding to 4e-8), and within the truncation's effect truncated.
    general = uibo.SparseGaussianProcess(Z, [0.2, 0.1], truncation=0.0).fit(X, y, X_cov=S)
    exact = uibo.SparseGaussianProcess(lengthscale=[0.2, 0.1], grid_bounds=[(0, 1), (0, 1)],
                                       spacing=0.7, truncation=0.0).fit(X, y, X_cov=S)
    np.testing.assert_allclose(exact.log_marginal_likelihood(), general.log_marginal_likelihood(),
                               rtol=1e-10)
    np.testing.assert_allclose(exact.predict(Xq), general.predict(Xq), rtol=0, atol=1e-9)
    fast = gp.fit(X, y, X_cov=S)
    np.testing.assert_allclose(fast.log_marginal_likelihood(), general.log_marginal_likelihood(),
                               rtol=1e-7)
    np.testing.assert_allclose(fast.predict(Xq), general.predict(Xq), rtol=0, atol=2e-5)


def test_setting_inducing_points_refits_on_the_same_observations():
    X, S, y, Z, Xq = data(7, 50, 8)
    gp = uibo.SparseGaussianProcess(grid(5), 0.3, truncation=0.0).fit(X, y, X_cov=S)
    gp.inducing_points = Z
    fresh = uibo.SparseGaussianProcess(Z, 0.3, truncation=0.0).fit(X, y, X_cov=S)
    assert gp.n_samples == 50
    np.testing.assert_array_equal(gp.inducing_points, Z)
    np.testing.assert_allclose(gp.predict(Xq), fresh.predict(Xq), rtol=1e-12, atol=1e-12)
    with pytest.raises(uibo.ShapeError):
        gp.inducing_points = np.zeros((3, 3))
    np.testing.assert_array_equal(gp.inducing_points, Z)  # unchanged by the failed set


def test_bad_settings_are_typed():
    Z = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(uibo.InvalidInputError, match="exactly one"):
        uibo.SparseGaussianProcess(Z, 0.3, grid_bounds=[(0, 1), (0, 1)])
    with pytest.raises(uibo.InvalidInputError, match="exactly one"):
        uibo.SparseGaussianProcess(lengthscale=0.3)
    with pytest.raises(uibo.InvalidInputError, match="lengthscale"):
        uibo.SparseGaussianProcess(Z)
    with pytest.raises(uibo.InvalidInputError):
        uibo.SparseGaussianProcess(Z, 0.3, truncation=1.5)
    with pytest.raises(uibo.InvalidInputError):
        uibo.SparseGaussianProcess(lengthscale=0.3, grid_bounds=[(0, 1), (1, 0)])
    with pytest.raises(uibo.NotFittedError):
        uibo.SparseGaussianProcess(Z, 0.3).optimize()
    gp = uibo.SparseGaussianProcess(Z, 0.3).fit([[0.2, 0.2], [0.7, 0.6]], [1.0, 2.0])
    with pytest.raises(uibo.InvalidInputError, match="psi-statistics"):
        uibo.SparseGaussianProcess(Z, 0.3, input_model="psi")
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(method="newton")
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(fixed=["nope"])


def test_the_planner_moves_to_a_sparse_gp_above_sparse_above():
    # Independent reference: a SparseGaussianProcess built by hand on the planner's grid (its
    # box every 0.6 lengthscales) from the planner's observations.
    rng = np.random.default_rng(8)
    X = rng.uniform(size=(30, 2))
    S = np.full((30, 2), 0.002)
    y = 3.0 + np.sin(6 * X[:, 0]) * np.cos(4 * X[:, 1])
    gp = uibo.GaussianProcess(lengthscale=0.2, noise_std=0.1, mean=3.0)
    planner = uibo.Planner(gp, [[0, 1], [0, 1]], sparse_above=20)
    for i in range(20):
        planner.observe(X[i], y[i], S[i])
    assert planner.sparse_model is None
    for i in range(20, 30):
        planner.observe(X[i], y[i], S[i])
    sparse = planner.sparse_model
    assert isinstance(sparse, uibo.SparseGaussianProcess)
    assert sparse.n_samples == 30
    by_hand = uibo.SparseGaussianProcess(lengthscale=0.2, noise_std=0.1, mean=3.0,
                                         grid_bounds=[(0, 1), (0, 1)], spacing=0.6)
    by_hand.fit(X, y, X_cov=S)
    np.testing.assert_array_equal(sparse.inducing_points, by_hand.inducing_points)
    Xq = rng.uniform(size=(50, 2))
    mean, std = planner.posterior(Xq)
    ref_mean, ref_std = by_hand.predict(Xq, return_std=True)
    np.testing.assert_allclose(mean, ref_mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(std, ref_std, rtol=0, atol=1e-10)
    # ... and the exact GP on the same observations reads nearly the same map.
    exact = uibo.GaussianProcess(lengthscale=0.2, noise_std=0.1, mean=3.0).fit(X, y, X_cov=S)
    np.testing.assert_allclose(mean, exact.predict(Xq), rtol=0, atol=0.02)
    target = planner.suggest([0.5, 0.5]).target
    assert np.all((target >= 0) & (target <= 1))

    never = uibo.Planner(gp, [[0, 1], [0, 1]], sparse_above=None)
    for i in range(30):
        never.observe(X[i], y[i], S[i])
    assert never.sparse_model is None
    with pytest.raises(ValueError, match="sparse_above"):
        uibo.Planner(gp, [[0, 1], [0, 1]], sparse_above=0)
