#!/usr/bin/env python3
"""The LAPACK floor for GP fit + predict, and scikit-learn on the same work (D = 2).

Same work as the `gp/point/fit_predict_10k` criterion bench of uibo-core: build the n×n SE Gram
matrix plus noise, Cholesky-factorise it, solve for alpha, build the n×m cross-covariance for
m = 10,000 queries, and compute the mean and latent std (one triangular solve with m right-hand
sides). SciPy's cho_factor/solve_triangular call LAPACK/BLAS directly, so this is the speed a
native library should match. Run: python3 bench/lapack_floor.py
"""
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.spatial.distance import cdist


def se(a, b, ls=0.1, sf=1.0):
    return sf**2 * np.exp(-0.5 * cdist(a, b, "sqeuclidean") / ls**2)


def lapack_fit_predict(X, y, Xq, sn=0.1, m0=3.0):
    K = se(X, X)
    K[np.diag_indices_from(K)] += sn**2
    c, low = cho_factor(K, lower=True, check_finite=False)
    alpha = cho_solve((c, low), y - m0, check_finite=False)
    Ks = se(X, Xq)
    mean = m0 + Ks.T @ alpha
    V = solve_triangular(c, Ks, lower=True, check_finite=False)
    std = np.sqrt(np.maximum(1.0 - np.einsum("ij,ij->j", V, V), 0.0))
    return mean, std


def best_of(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def main():
    rng = np.random.default_rng(0)
    Xq = rng.uniform(size=(10_000, 2))
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel
    except ImportError:
        GaussianProcessRegressor = None
    print(f"{'n':>6} {'scipy min [ms]':>15} {'scipy median':>13} {'sklearn min [ms]':>17} {'sklearn median':>15}")
    for n in (100, 500, 2000):
        X = rng.uniform(size=(n, 2))
        y = 3.0 + np.sin(6 * X[:, 0]) * X[:, 1]
        reps = 20 if n < 2000 else 5
        s_min, s_med = best_of(lambda: lapack_fit_predict(X, y, Xq), reps)
        if GaussianProcessRegressor is not None:
            kern = ConstantKernel(1.0, "fixed") * RBF(0.1, "fixed")

            def skl():
                g = GaussianProcessRegressor(kern, alpha=0.01, optimizer=None).fit(X, y - 3.0)
                g.predict(Xq, return_std=True)

            k_min, k_med = best_of(skl, reps)
            print(f"{n:>6} {1e3 * s_min:>15.2f} {1e3 * s_med:>13.2f} {1e3 * k_min:>17.2f} {1e3 * k_med:>15.2f}")
        else:
            print(f"{n:>6} {1e3 * s_min:>15.2f} {1e3 * s_med:>13.2f} {'skipped':>17}")


if __name__ == "__main__":
    main()
