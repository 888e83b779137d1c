"""uibo.sklearn.UncertainGaussianProcessRegressor: a scikit-learn estimator.

scikit-learn is imported by each test (uibo.sklearn imports it too), so without it these tests
fail with ImportError and the rest of the suite still runs.
"""

import pickle

import numpy as np
import pytest

import uibo


def test_passes_check_estimator():
    from sklearn.utils.estimator_checks import check_estimator

    from uibo.sklearn import UncertainGaussianProcessRegressor

    check_estimator(UncertainGaussianProcessRegressor())


def test_matches_gaussian_process_regressor_on_points():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    from uibo.sklearn import UncertainGaussianProcessRegressor

    rng = np.random.default_rng(0)
    X = rng.uniform(size=(30, 3))
    y = np.cos(4 * X[:, 0]) + X[:, 2]
    ours = UncertainGaussianProcessRegressor(lengthscale=0.4, signal_std=1.2, noise_std=0.1)
    ours.fit(X, y)
    ref = GaussianProcessRegressor(
        ConstantKernel(1.44, "fixed") * RBF(0.4, "fixed"), alpha=0.01, optimizer=None
    ).fit(X, y)
    mean, std = ours.predict(X[:7], return_std=True)
    ref_mean, ref_std = ref.predict(X[:7], return_std=True)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-8)
    np.testing.assert_allclose(std, ref_std, atol=1e-8)
    assert ours.log_marginal_likelihood_value_ == pytest.approx(
        ref.log_marginal_likelihood_value_, abs=1e-8
    )


def test_x_cov_is_a_keyword_of_fit_and_predict_and_survives_pickle_and_clone():
    from sklearn.base import clone

    from uibo.sklearn import UncertainGaussianProcessRegressor

    rng = np.random.default_rng(1)
    X = rng.uniform(size=(40, 2))
    y = np.sin(6 * X[:, 0])
    X_cov = np.full_like(X, 0.05**2)
    model = UncertainGaussianProcessRegressor(lengthscale=0.2).fit(X, y, X_cov=X_cov)
    plain = UncertainGaussianProcessRegressor(lengthscale=0.2).fit(X, y)
    assert not np.allclose(model.predict(X), plain.predict(X))
    q_cov = np.full((5, 2), 0.01)
    mean, std = model.predict(X[:5], X_cov=q_cov, return_std=True)
    assert isinstance(model.gp_, uibo.GaussianProcess)
    back = pickle.loads(pickle.dumps(model))
    np.testing.assert_allclose(back.predict(X[:5], X_cov=q_cov), mean, rtol=1e-12)
    assert clone(model).get_params() == model.get_params()
    assert model.score(X, y) > 0.8


def test_works_in_a_pipeline_and_cross_validation():
    from sklearn.model_selection import cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    from uibo.sklearn import UncertainGaussianProcessRegressor

    rng = np.random.default_rng(2)
    X = rng.normal(size=(60, 2)) * [3.0, 0.1]
    y = X[:, 0] ** 2 + 10 * X[:, 1]
    pipe = make_pipeline(StandardScaler(), UncertainGaussianProcessRegressor(optimizer="lbfgs"))
    scores = cross_val_score(pipe, X, y, cv=3)
    assert scores.mean() > 0.8
