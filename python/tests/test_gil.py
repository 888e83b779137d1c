"""Long calls release the GIL, checked by a probe with no clock in it.

With the switch interval set to 1000 s, a thread holding the GIL never gives it up on its
own; it lets go only by blocking or by releasing it (``py.allow_threads`` on the Rust side).
The probe runs the call in a worker thread, which sets an event, calls, and then records that
the call returned. The main thread waits for the event: from then on it can only run again
once the worker lets go of the GIL. If the call releases the GIL, the main thread wakes up
while the call is still running and sees "not returned yet"; if the call holds the GIL
throughout, the main thread first runs after the worker has recorded the return (the worker
lets go of the GIL only when its thread ends). A pure-Python loop and a numpy reduction over
Python objects (native code that holds the GIL) are the negative controls.

Anything that blocks counts as a release, and the first call of a function in a process may
block once (a lazy import reads files), so every probed call is first run once on small data
(`warm_up`), and the negative controls run through the same probe.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

import uibo


def returned_before_main_thread_ran(call, warm_up=None, then=None) -> bool:
    """True if `call`, run in a worker thread, returned before this (the main) thread could
    run again, i.e. it held the GIL for its whole duration; False if it released it.
    `warm_up()`, if given, runs first (unprobed); `then()` runs in the main thread right after
    it looked."""
    if warm_up is not None:
        warm_up()
    entered = threading.Event()
    returned = [False]
    error: list[BaseException] = []

    def worker():
        entered.set()
        try:
            call()
        except BaseException as err:  # noqa: BLE001 - re-raised in the main thread
            error.append(err)
        returned[0] = True

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e3)
    try:
        thread = threading.Thread(target=worker)
        thread.start()
        entered.wait()
        seen = returned[0]
        if then is not None:
            then()
        thread.join()
    finally:
        sys.setswitchinterval(interval)
    if error:
        raise error[0]
    assert returned[0], "the worker did not record the return"
    return seen


def long_data(n):
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(n, 2))
    y = np.sin(6 * X[:, 0]) + X[:, 1]
    cov = np.array([[0.002, 0.001], [0.001, 0.003]])
    return X, y, np.tile(cov, (n, 1, 1))


def test_the_probe_sees_a_call_that_holds_the_gil():
    # A pure-Python loop and native code working on Python objects hold the GIL; the probe
    # must report it (else it proves nothing).
    assert returned_before_main_thread_ran(lambda: sum(range(10**7))) is True
    objects = np.arange(2_000_000).astype(object)
    assert returned_before_main_thread_ran(objects.sum, warm_up=objects[:10].sum) is True
    # A call that blocks (so releases the GIL) until the main thread has looked is seen as
    # released.
    gate = threading.Event()
    assert returned_before_main_thread_ran(gate.wait, then=gate.set) is False


def test_a_long_fit_releases_the_gil():
    X, y, X_cov = long_data(2500)
    gp = uibo.GaussianProcess(0.2)
    assert (
        returned_before_main_thread_ran(
            lambda: gp.fit(X, y, X_cov=X_cov),
            warm_up=lambda: uibo.GaussianProcess(0.2).fit(X[:5], y[:5], X_cov=X_cov[:5]),
        )
        is False
    )
    assert gp.n_samples == 2500
    assert np.isfinite(gp.log_marginal_likelihood())
    assert returned_before_main_thread_ran(lambda: sum(range(10**7))) is True


def test_optimize_and_predict_release_the_gil():
    X, y, _ = long_data(150)
    X_var = np.full_like(X, 0.002)
    gp = uibo.GaussianProcess(0.5).fit(X, y, X_cov=X_var)
    small = uibo.GaussianProcess(0.5).fit(X[:5], y[:5], X_cov=X_var[:5])
    assert (
        returned_before_main_thread_ran(
            lambda: gp.optimize(restarts=0), warm_up=lambda: small.optimize(restarts=0)
        )
        is False
    )
    assert gp.optimization_report["log_marginal_likelihood"] == gp.log_marginal_likelihood()
    Xs, _, Xs_cov = long_data(20_000)
    result = []
    assert (
        returned_before_main_thread_ran(
            lambda: result.append(gp.predict(Xs, X_cov=Xs_cov, return_std=True)),
            warm_up=lambda: gp.predict(Xs[:5], X_cov=Xs_cov[:5], return_std=True),
        )
        is False
    )
    mean, std = result[0]
    assert mean.shape == std.shape == (20_000,)
    assert np.all(np.isfinite(mean)) and np.all(std > 0)
