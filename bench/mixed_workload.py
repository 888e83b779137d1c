"""A notebook's mixed workload: scikit-learn (BLAS through NumPy/SciPy) and uibo called in turn
in one process. Times uibo's fit + predict (n = 100 observations with input covariances,
m = 10,000 queries, mean and std) right after a scikit-learn GP fit/predict, in four settings:

  default            nothing limited
  blas limited       threadpoolctl.threadpool_limits(1, user_api="blas") around scikit-learn
  uibo limited       uibo.set_num_threads(1)
  env                OPENBLAS_NUM_THREADS=1 (a fresh process)

Usage: python3 bench/mixed_workload.py [--repeats 30]   (uibo as a release build: pip install .)
Prints one line per setting: median and minimum of uibo's part, in ms.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def run(setting: str, repeats: int) -> list[float]:
    import threadpoolctl
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel

    import uibo

    rng = np.random.default_rng(0)
    X = rng.uniform(size=(100, 2))
    y = np.sin(6 * X[:, 0]) + 0.1 * rng.normal(size=100)
    Q = rng.uniform(size=(10_000, 2))
    Xs = rng.uniform(size=(400, 2))
    ys = np.sin(6 * Xs[:, 0])
    if setting == "uibo limited":
        uibo.set_num_threads(1)
    times = []
    for _ in range(repeats):
        sk = GaussianProcessRegressor(RBF(0.2) + WhiteKernel(0.01), optimizer=None)
        if setting == "blas limited":
            with threadpoolctl.threadpool_limits(1, user_api="blas"):
                sk.fit(Xs, ys).predict(Q[:2000], return_std=True)
        else:
            sk.fit(Xs, ys).predict(Q[:2000], return_std=True)
        t = time.perf_counter()
        gp = uibo.GaussianProcess(lengthscale=0.2, noise_std=0.1)
        gp.fit(X, y, X_cov=np.full((100, 2), 0.01**2))
        gp.predict(Q, return_std=True)
        times.append(time.perf_counter() - t)
    return times


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--setting")
    args = parser.parse_args()
    if args.setting:
        print(" ".join(f"{t:.6f}" for t in run(args.setting, args.repeats)))
        return
    for setting in ["default", "blas limited", "uibo limited", "env"]:
        env = dict(os.environ)
        if setting == "env":
            env["OPENBLAS_NUM_THREADS"] = "1"
        out = subprocess.run(
            [sys.executable, __file__, "--repeats", str(args.repeats),
             "--setting", "default" if setting == "env" else setting],
            env=env, check=True, capture_output=True, text=True,
        ).stdout
        ms = [1e3 * float(t) for t in out.split()][1:]  # the first call warms up
        print(f"{setting:13s} median {statistics.median(ms):6.2f} ms   min {min(ms):6.2f} ms")


if __name__ == "__main__":
    main()
