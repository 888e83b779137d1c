"""uibo.set_num_threads / get_num_threads set the threads of uibo's parallel work (results do
not depend on them), and threadpoolctl's threadpool_limits limits uibo as it limits BLAS."""

import numpy as np
import pytest
import threadpoolctl  # installed with scikit-learn (requirements-test.txt)

import uibo


@pytest.fixture(autouse=True)
def default_threads():
    yield
    uibo.set_num_threads(None)


def fit_predict():
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(300, 2))
    y = np.sin(6 * X[:, 0]) + 0.1 * rng.normal(size=300)
    gp = uibo.GaussianProcess(lengthscale=0.2, noise_std=0.1)
    gp.fit(X, y, X_cov=np.full((300, 2), 0.01**2))
    return gp.predict(rng.uniform(size=(2000, 2)), return_std=True)


def test_the_count_is_the_one_set_and_the_work_runs_with_it():
    default = uibo.get_num_threads()
    assert default >= 1
    for n in (1, 3):
        uibo.set_num_threads(n)
        assert uibo.get_num_threads() == n
        assert uibo._uibo._threads_in_a_call() == n
    uibo.set_num_threads(None)
    assert uibo.get_num_threads() == default
    assert uibo._uibo._threads_in_a_call() == default


def test_results_do_not_depend_on_the_number_of_threads():
    uibo.set_num_threads(1)
    one = fit_predict()
    uibo.set_num_threads(2)
    two = fit_predict()
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a, b)


def test_bad_counts_are_value_errors():
    for bad in (-1, 10**6, 2**70, "two"):
        with pytest.raises((uibo.InvalidInputError, TypeError)):
            uibo.set_num_threads(bad)
    with pytest.raises(uibo.InvalidInputError):
        uibo.set_num_threads(-1)


def test_threadpool_limits_limits_uibo_and_restores_it():
    uibo.set_num_threads(2)
    info = [i for i in threadpoolctl.threadpool_info() if i["user_api"] == "uibo"]
    assert len(info) == 1 and info[0]["num_threads"] == 2, info
    assert info[0]["version"] == uibo.__version__
    with threadpoolctl.threadpool_limits(limits=1):
        assert uibo.get_num_threads() == 1
        assert uibo._uibo._threads_in_a_call() == 1
    assert uibo.get_num_threads() == 2
    with threadpoolctl.threadpool_limits(limits=1, user_api="uibo"):
        assert uibo.get_num_threads() == 1
