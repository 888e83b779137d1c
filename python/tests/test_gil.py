"""Long calls release the GIL: a Python thread keeps counting while they run."""

import threading
import time

import numpy as np

import uibo


def count_during(call):
    """How often a Python thread increments a counter while `call` runs in this thread, and
    how long the call took."""
    stop = threading.Event()
    count = [0]

    def counter():
        while not stop.is_set():
            count[0] += 1

    thread = threading.Thread(target=counter)
    thread.start()
    time.sleep(0.05)  # let the counter get going
    start_count = count[0]
    t0 = time.perf_counter()
    call()
    elapsed = time.perf_counter() - t0
    during = count[0] - start_count
    stop.set()
    thread.join()
    return during, elapsed


def long_data(n):
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(n, 2))
    y = np.sin(6 * X[:, 0]) + X[:, 1]
    cov = np.array([[0.002, 0.001], [0.001, 0.003]])
    return X, y, np.tile(cov, (n, 1, 1))


def test_a_python_thread_keeps_counting_during_a_long_fit():
    X, y, X_cov = long_data(2500)
    gp = uibo.GaussianProcess(0.2)
    during, elapsed = count_during(lambda: gp.fit(X, y, X_cov=X_cov))
    assert gp.n_samples == 2500
    # Holding the GIL, the counter would advance at most by a few switch intervals (5 ms each);
    # released, it runs freely: it counts roughly a million per second on a slow machine.
    assert elapsed > 0.05, f"fit too quick ({elapsed:.3f} s) to show anything"
    assert during > 20_000 * elapsed, (during, elapsed)


def test_a_python_thread_keeps_counting_during_optimize_and_predict():
    X, y, _ = long_data(150)
    gp = uibo.GaussianProcess(0.5).fit(X, y, X_cov=np.full_like(X, 0.002))
    during, elapsed = count_during(lambda: gp.optimize(restarts=0))
    assert during > 20_000 * elapsed, (during, elapsed)
    Xs, _, Xs_cov = long_data(20_000)
    during, elapsed = count_during(lambda: gp.predict(Xs, X_cov=Xs_cov, return_std=True))
    assert during > 20_000 * elapsed, (during, elapsed)
