#!/usr/bin/env python3
"""uibo against its peers, in one run on the same data and the same machine (issue #8).

Times uibo (through its Python package) against scikit-learn's GaussianProcessRegressor,
GPyTorch's exact GP (float64, CPU, Cholesky), SciPy's cho_factor/solve_triangular (the LAPACK
floor), BoTorch (SingleTaskGP + UCB + optimize_acqf) and a vectorised NumPy implementation of the
expected SE kernel, CHECKS that the answers agree, and prints peer-time / uibo-time ratios as
markdown tables (``--json FILE`` writes them too). Every peer is an optional import: the script
says which it skipped. It is a manual benchmark: no test or CI job runs it.

Workloads (D = 2, unit square, fixed hyperparameters lengthscale 0.1, signal_std 1,
noise_std 0.1, mean 3):

  fit_predict   fit + predict mean and latent std, n = 100, 500, 2000, m = 10,000 queries
  lml           log marginal likelihood + gradient, n = 500
  planning      one BO step (suggest + observe one point), n = 100 and 2000
  uncertain     Gram + fit + predict with heteroscedastic full input covariances, n = 2000
  experiment    uibo.run_experiment() with the default config (30 trials)
  complexity    time vs n for fit, add-one and predict (m = 2000), fitted log-log exponents

Run (uibo installed as a release build, peers optional):

  python3 bench/peers.py [--quick] [--only WORKLOAD[,WORKLOAD]] [--json out.json]

Times are minima over repeats; the libraries are alternated round-robin within each case so
that a change of machine load hits all of them alike.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
import warnings

warnings.filterwarnings("ignore")  # torch's, BoTorch's input-data and optimisation warnings
# Every library on the machine's cores (2 here); set before numpy/torch load their BLAS.
_CORES = str(os.cpu_count() or 1)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, _CORES)

import numpy as np  # noqa: E402
from scipy.linalg import cho_factor, cho_solve, solve_triangular  # noqa: E402
from scipy.spatial.distance import cdist  # noqa: E402

import uibo  # noqa: E402

LENGTHSCALE = 0.1
SIGNAL_STD = 1.0
NOISE_STD = 0.1
MEAN = 3.0
KAPPA = 10.0  # the planner's default (the paper's DUCB weight); BoTorch beta = KAPPA**2
WORKLOADS = ("fit_predict", "lml", "planning", "uncertain", "experiment", "complexity")

SKIPPED: dict[str, str] = {}


def _optional(name):
    try:
        return __import__(name)
    except Exception as e:  # ImportError, or a broken install
        SKIPPED[name] = f"{type(e).__name__}: {e}"
        return None


sklearn = _optional("sklearn")
torch = _optional("torch")
gpytorch = _optional("gpytorch") if torch is not None else None
botorch = _optional("botorch") if gpytorch is not None else None
if torch is not None:
    torch.set_num_threads(int(_CORES))
if sklearn is not None:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
if botorch is not None:
    from botorch.acquisition import UpperConfidenceBound
    from botorch.models import SingleTaskGP
    from botorch.optim import optimize_acqf


# --------------------------------------------------------------------------------------------
# data and timing


def objective(X):
    """A smooth cost on the unit square, about MEAN."""
    return MEAN + np.sin(6.0 * X[:, 0]) * X[:, 1] + 0.5 * np.cos(4.0 * X[:, 1])


def data(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 2))
    y = objective(X) + NOISE_STD * rng.standard_normal(n)
    return X, y


def queries(m, seed=12345):
    return np.random.default_rng(seed).uniform(size=(m, 2))


def round_robin(fns, repeats):
    """{name: callable} -> {name: (min s, median s)}; one call of each per round."""
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for name, f in fns.items():
            t = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t)
    return {k: (min(v), float(np.median(v))) for k, v in times.items()}


def rel_err(a, b):
    """max |a - b| / max |b| (b the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


class Report:
    def __init__(self):
        self.rows = []  # one per (workload, case, library)
        self.checks = []  # (workload, case, what, value, tolerance, ok)
        self.targets = []  # (name, measured ratio, required, ok)
        self.extra = {}
        self.acq = []  # planning: both suggestions under the common posterior

    def time_row(self, workload, case, library, t, uibo_key=None, note=""):
        self.rows.append(
            dict(
                workload=workload,
                case=case,
                library=library,
                min_s=t[0],
                median_s=t[1],
                uibo=uibo_key,
                note=note,
            )
        )

    def check(self, workload, case, what, value, tol):
        ok = bool(np.isfinite(value) and value <= tol)
        self.checks.append(dict(workload=workload, case=case, what=what, value=value, tol=tol, ok=ok))
        flag = "ok" if ok else "DISAGREES"
        print(f"  check {workload}/{case}: {what} = {value:.3g} (tol {tol:g}) {flag}", flush=True)
        return ok

    def ratio(self, workload, case, library, uibo_library):
        rows = {r["library"]: r for r in self.rows if r["workload"] == workload and r["case"] == case}
        if library not in rows or uibo_library not in rows:
            return None
        return rows[library]["min_s"] / rows[uibo_library]["min_s"]

    def target(self, name, ratio, required, sense=">="):
        if ratio is None:
            self.targets.append(dict(target=name, ratio=None, required=required, sense=sense, status="SKIPPED"))
            return
        ok = ratio >= required if sense == ">=" else ratio <= required
        self.targets.append(
            dict(target=name, ratio=ratio, required=required, sense=sense, status="MET" if ok else "MISSED")
        )

    def markdown(self):
        out = []
        for wl in WORKLOADS:
            rows = [r for r in self.rows if r["workload"] == wl]
            if not rows:
                continue
            out.append(f"\n### {wl}\n")
            out.append("| case | library | min [ms] | median [ms] | peer / uibo (min) | note |")
            out.append("| --- | --- | ---: | ---: | ---: | --- |")
            for r in rows:
                ratio = ""
                if r["uibo"] is not None and r["uibo"] != r["library"]:
                    q = self.ratio(wl, r["case"], r["library"], r["uibo"])
                    ratio = f"{q:.2f}× (vs {r['uibo']})" if q is not None else ""
                out.append(
                    f"| {r['case']} | {r['library']} | {1e3 * r['min_s']:.2f} | "
                    f"{1e3 * r['median_s']:.2f} | {ratio} | {r['note']} |"
                )
        if self.checks:
            out.append("\n### agreement checks\n")
            out.append("| workload | case | what | value | tolerance | |")
            out.append("| --- | --- | --- | ---: | ---: | --- |")
            for c in self.checks:
                out.append(
                    f"| {c['workload']} | {c['case']} | {c['what']} | {c['value']:.2e} | "
                    f"{c['tol']:.0e} | {'ok' if c['ok'] else 'DISAGREES'} |"
                )
        if self.acq:
            out.append("\n### planning: both suggestions under the common posterior (UCB, maximised)\n")
            out.append("| case | uibo bo/ucb pick | BoTorch pick | UCB at uibo's | UCB at BoTorch's | (B − u) / abs(u) |")
            out.append("| --- | --- | --- | ---: | ---: | --- |")
            for a in self.acq:
                if a["gap"] > 1e-6:
                    verdict = f"BoTorch's pick better by {100 * a['gap']:.2g} %"
                elif a["gap"] < -1e-6:
                    verdict = f"uibo's pick better by {-100 * a['gap']:.2g} %"
                else:
                    verdict = "equal (≤ 1e-6)"
                xu = ", ".join(f"{v:.4f}" for v in a["x_uibo"])
                xb = ", ".join(f"{v:.4f}" for v in a["x_botorch"])
                out.append(
                    f"| {a['case']} | ({xu}) | ({xb}) | {a['ucb_uibo']:.6f} | {a['ucb_botorch']:.6f} | "
                    f"{a['gap']:.2e}: {verdict} |"
                )
        if self.targets:
            out.append("\n### targets\n")
            out.append("| target | measured | required | |")
            out.append("| --- | ---: | ---: | --- |")
            for t in self.targets:
                m = "—" if t["ratio"] is None else f"{t['ratio']:.2f}×"
                out.append(f"| {t['target']} | {m} | {t['sense']} {t['required']:.2f}× | {t['status']} |")
        return "\n".join(out)


# --------------------------------------------------------------------------------------------
# point-input GP implementations


def se(a, b):
    return SIGNAL_STD**2 * np.exp(-0.5 * cdist(a, b, "sqeuclidean") / LENGTHSCALE**2)


def scipy_fit_predict(X, y, Xq):
    """The LAPACK floor: kernel in NumPy, cho_factor + cho_solve + solve_triangular."""
    K = se(X, X)
    K[np.diag_indices_from(K)] += NOISE_STD**2
    c, low = cho_factor(K, lower=True, check_finite=False)
    alpha = cho_solve((c, low), y - MEAN, check_finite=False)
    Ks = se(X, Xq)
    mean = MEAN + Ks.T @ alpha
    V = solve_triangular(c, Ks, lower=True, check_finite=False)
    std = np.sqrt(np.maximum(SIGNAL_STD**2 - np.einsum("ij,ij->j", V, V), 0.0))
    return mean, std


def uibo_gp():
    return uibo.GaussianProcess(LENGTHSCALE, signal_std=SIGNAL_STD, noise_std=NOISE_STD, mean=MEAN)


def uibo_fit_predict(X, y, Xq, X_cov=None):
    return uibo_gp().fit(X, y, X_cov=X_cov).predict(Xq, return_std=True)


def sklearn_kernel(with_noise=False):
    k = ConstantKernel(SIGNAL_STD**2, "fixed") * RBF(LENGTHSCALE, "fixed")
    if with_noise:
        # ARD lengthscales, as uibo's gradient has one entry per dimension
        k = ConstantKernel(SIGNAL_STD**2) * RBF([LENGTHSCALE, LENGTHSCALE]) + WhiteKernel(NOISE_STD**2)
    return k


def sklearn_fit_predict(X, y, Xq):
    g = GaussianProcessRegressor(sklearn_kernel(), alpha=NOISE_STD**2, optimizer=None).fit(X, y - MEAN)
    mean, std = g.predict(Xq, return_std=True)
    return mean + MEAN, std


def gpytorch_exact_settings():
    """Exact (Cholesky) solves, log-dets and predictive variances at every size."""
    import contextlib

    stack = contextlib.ExitStack()
    stack.enter_context(gpytorch.settings.fast_computations(False, False, False))
    stack.enter_context(gpytorch.settings.max_cholesky_size(10**7))
    stack.enter_context(gpytorch.settings.fast_pred_var(False))
    stack.enter_context(torch.no_grad())
    return stack


if gpytorch is not None:

    class _ExactGP(gpytorch.models.ExactGP):
        def __init__(self, X, y, likelihood):
            super().__init__(X, y, likelihood)
            self.mean_module = gpytorch.means.ConstantMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel())

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def set_gpytorch_hypers(likelihood, mean_module, covar_module):
    # float64 tensors: a Python float would pass through float32 in the constraint transforms
    def f64(v):
        return torch.tensor(v, dtype=torch.float64)

    likelihood.noise = f64(NOISE_STD**2)
    mean_module.constant = f64(MEAN)
    covar_module.base_kernel.lengthscale = f64(LENGTHSCALE)
    covar_module.outputscale = f64(SIGNAL_STD**2)


def gpytorch_fit_predict(Xt, yt, Xqt):
    """Xt, yt, Xqt float64 torch tensors; a new model each call (no cached solves).

    Note: ExactGP.__call__ evaluates the dense m × m test covariance (exact_gp.py,
    ``_get_test_prior_mean_and_covariances``) although only its diagonal is read; predicting in
    chunks was measured slower still (each chunk repeats the training solve), so it is not used.
    """
    with gpytorch_exact_settings():
        lik = gpytorch.likelihoods.GaussianLikelihood().double()
        model = _ExactGP(Xt, yt, lik).double()
        set_gpytorch_hypers(lik, model.mean_module, model.covar_module)
        model.eval()
        lik.eval()
        f = model(Xqt)
        return f.mean.numpy(), f.variance.clamp_min(0.0).sqrt().numpy()


# --------------------------------------------------------------------------------------------
# workloads


def wl_fit_predict(rep, quick):
    wl = "fit_predict"
    m = 2_000 if quick else 10_000
    Xq = queries(m)
    for n in (100, 500, 2000):
        case = f"n={n}, m={m}"
        print(f"{wl} {case}", flush=True)
        X, y = data(n, seed=n)
        fns = {"uibo": lambda: uibo_fit_predict(X, y, Xq), "scipy (LAPACK floor)": lambda: scipy_fit_predict(X, y, Xq)}
        ref_mean, ref_std = fns["uibo"]()
        outs = {"scipy (LAPACK floor)": fns["scipy (LAPACK floor)"]()}
        if sklearn is not None:
            fns["sklearn"] = lambda: sklearn_fit_predict(X, y, Xq)
            outs["sklearn"] = fns["sklearn"]()
        if gpytorch is not None:
            Xt, yt, Xqt = (torch.from_numpy(a.copy()) for a in (X, y, Xq))
            fns["gpytorch"] = lambda: gpytorch_fit_predict(Xt, yt, Xqt)
            outs["gpytorch"] = fns["gpytorch"]()
        for lib, (mu, sd) in outs.items():
            rep.check(wl, case, f"{lib} mean rel. err", rel_err(mu, ref_mean), 1e-6)
            rep.check(wl, case, f"{lib} std rel. err", rel_err(sd, ref_std), 1e-6)
        reps = (3 if n == 2000 else 5) if quick else (10 if n == 2000 else 30)
        times = round_robin(fns, reps)
        for lib, t in times.items():
            rep.time_row(wl, case, lib, t, uibo_key="uibo")
    rep.target(
        "fit+predict n=100: sklearn / uibo", rep.ratio(wl, f"n=100, m={m}", "sklearn", "uibo"), 4.0
    )
    q = rep.ratio(wl, f"n=2000, m={m}", "scipy (LAPACK floor)", "uibo")
    rep.target("fit+predict n=2000: uibo / LAPACK floor", None if q is None else 1.0 / q, 1.2, "<=")


def wl_lml(rep, quick):
    wl = "lml"
    n = 500
    case = f"n={n}"
    print(f"{wl} {case}", flush=True)
    X, y = data(n, seed=7)
    gp = uibo_gp().fit(X, y)
    value, grad = gp.log_marginal_likelihood(eval_gradient=True)
    grad = np.asarray(grad)
    fns = {
        "uibo (lml+grad on a fitted GP)": lambda: gp.log_marginal_likelihood(eval_gradient=True),
        "uibo (fit + lml+grad)": lambda: uibo_gp().fit(X, y).log_marginal_likelihood(eval_gradient=True),
    }
    if sklearn is not None:
        # theta = log(sf²), log(l_1), log(l_2), log(sn²); alpha ≈ 0: the noise is the WhiteKernel's
        g = GaussianProcessRegressor(sklearn_kernel(with_noise=True), alpha=1e-300, optimizer=None)
        g.fit(X, y - MEAN)
        theta = g.kernel_.theta.copy()
        sk_value, sk_grad = g.log_marginal_likelihood(theta, eval_gradient=True)
        # uibo's gradient is w.r.t. log l_1, log l_2, log sf, log sn: d/dlog sf = 2 d/dlog sf²,
        # and the same for sn
        mapped = np.array([sk_grad[1], sk_grad[2], 2.0 * sk_grad[0], 2.0 * sk_grad[3]])
        rep.check(wl, case, "sklearn LML rel. err", abs(sk_value - value) / abs(value), 1e-9)
        rep.check(wl, case, "sklearn gradient rel. err (mapped to log l_q, log sf, log sn)", rel_err(mapped, grad), 1e-7)
        fns["sklearn"] = lambda: g.log_marginal_likelihood(theta, eval_gradient=True)
    times = round_robin(fns, 5 if quick else 30)
    for lib, t in times.items():
        rep.time_row(wl, case, lib, t, uibo_key="uibo (fit + lml+grad)")
    rep.extra["lml"] = dict(value=value, gradient=grad.tolist())
    rep.target(
        "LML+grad n=500: sklearn / uibo (fit + lml+grad)", rep.ratio(wl, case, "sklearn", "uibo (fit + lml+grad)"), 3.0
    )
    rep.target(
        "LML+grad n=500: sklearn / uibo (lml+grad only)",
        rep.ratio(wl, case, "sklearn", "uibo (lml+grad on a fitted GP)"),
        3.0,
    )


def uibo_planner(method, acquisition, X, y, x_cov=None):
    model = uibo.GaussianProcess(
        lengthscale=LENGTHSCALE, signal_std=SIGNAL_STD, noise_std=NOISE_STD, mean=MEAN
    )
    p = uibo.Planner(
        model, [[0.0, 1.0], [0.0, 1.0]], method=method, acquisition=acquisition, kappa=KAPPA, seed=0
    )
    for xi, yi in zip(X, y):
        p.observe(xi, float(yi), x_cov)
    return p


def botorch_model(Xt, Yt):
    from gpytorch.kernels import RBFKernel, ScaleKernel
    from gpytorch.means import ConstantMean

    model = SingleTaskGP(
        Xt, Yt, covar_module=ScaleKernel(RBFKernel()), mean_module=ConstantMean(), outcome_transform=None
    )
    set_gpytorch_hypers(model.likelihood, model.mean_module, model.covar_module)
    model.eval()
    return model


def botorch_suggest(Xt, Yt, bounds):
    with gpytorch.settings.max_cholesky_size(10**7), gpytorch.settings.fast_computations(False, False, False):
        model = botorch_model(Xt, Yt)
        acq = UpperConfidenceBound(model, beta=KAPPA**2, maximize=False)
        cand, _ = optimize_acqf(acq, bounds=bounds, q=1, num_restarts=10, raw_samples=512)
    return cand.detach().reshape(-1).numpy(), acq


def botorch_acq_values(acq, points):
    with (
        gpytorch.settings.max_cholesky_size(10**7),
        gpytorch.settings.fast_computations(False, False, False),
        torch.no_grad(),
    ):
        return acq(torch.from_numpy(np.asarray(points, float)).reshape(-1, 1, 2)).numpy()


def wl_planning(rep, quick):
    wl = "planning"
    rng = np.random.default_rng(99)
    loc_cov = np.eye(2) * 0.07**2
    for n in (100, 2000):
        case = f"n={n}"
        print(f"{wl} {case}", flush=True)
        X, y = data(n, seed=1000 + n)
        reps = 3 if quick else (15 if n == 100 else 8)
        # the points the timed steps observe (one per step and library), as a BO loop does
        new_X = rng.uniform(size=(4 * reps + 8, 2))
        new_y = objective(new_X)
        p_bo = uibo_planner("bo", "ucb", X, y)
        p_ducb = uibo_planner("uibo", "ducb", X, y, loc_cov)
        here = X[-1]
        # the check, on the common posterior (n points, before any timed observe)
        x_uibo = p_bo.suggest(here).target
        fns = {}
        if botorch is not None:
            Xt = torch.from_numpy(X.copy())
            Yt = torch.from_numpy(y.copy()).reshape(-1, 1)
            bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)
            x_bt, acq = botorch_suggest(Xt, Yt, bounds)
            pts = np.vstack([x_uibo, x_bt])
            a_u = p_bo.acquisition_values(here, pts)
            a_b = botorch_acq_values(acq, pts)
            rep.extra[f"planning {case}"] = dict(
                uibo_suggestion=x_uibo.tolist(),
                botorch_suggestion=x_bt.tolist(),
                uibo_acq_at=dict(uibo=float(a_u[0]), botorch=float(a_u[1])),
                botorch_acq_at=dict(uibo=float(a_b[0]), botorch=float(a_b[1])),
            )
            print(
                f"  suggestions: uibo {np.round(x_uibo, 4)} botorch {np.round(x_bt, 4)}; "
                f"UCB (uibo's posterior) at them {a_u[0]:.6f} / {a_u[1]:.6f}; "
                f"(BoTorch's posterior) {a_b[0]:.6f} / {a_b[1]:.6f}"
            )
            # the two posteriors (and UCB formulas) must agree; the two argmaxes need not
            rep.check(wl, case, "UCB value: BoTorch vs uibo posterior at both picks", rel_err(a_b, a_u), 1e-6)
            gap = (a_u[1] - a_u[0]) / abs(a_u[0])  # > 0: BoTorch's pick has the higher UCB
            rep.extra[f"planning {case}"]["relative_gap_botorch_minus_uibo"] = float(gap)
            rep.acq.append(dict(case=case, x_uibo=x_uibo.tolist(), x_botorch=x_bt.tolist(),
                                ucb_uibo=float(a_u[0]), ucb_botorch=float(a_u[1]), gap=float(gap)))
            state = {"X": Xt, "Y": Yt, "i": 0}

            def bt_step():
                xs, _ = botorch_suggest(state["X"], state["Y"], bounds)
                j = state["i"] = state["i"] + 1
                x_new = torch.from_numpy(new_X[2 * reps + j : 2 * reps + j + 1].copy())
                state["X"] = torch.cat([state["X"], x_new])
                state["Y"] = torch.cat([state["Y"], torch.tensor([[new_y[2 * reps + j]]], dtype=torch.float64)])
                return xs

            fns["botorch (build GP + UCB + optimize_acqf)"] = bt_step
        counters = {"bo": 0, "ducb": 0}

        def uibo_step(p, key, offset, cov):
            p.suggest(here, cov)
            j = counters[key] = counters[key] + 1
            p.observe(new_X[offset + j], float(new_y[offset + j]), cov)

        fns["uibo bo/ucb (suggest + observe)"] = lambda: uibo_step(p_bo, "bo", 0, None)
        fns["uibo uibo/ducb (suggest + observe)"] = lambda: uibo_step(p_ducb, "ducb", reps, loc_cov)
        p_ducb.suggest(here, loc_cov)  # first suggest after the n observations (untimed warm-up)
        times = round_robin(fns, reps)
        for lib, t in times.items():
            rep.time_row(
                wl, case, lib, t, uibo_key="uibo bo/ucb (suggest + observe)", note=f"n grows to n+{reps} over the repeats"
            )
    rb = "botorch (build GP + UCB + optimize_acqf)"
    rep.target("planning n=100: BoTorch / uibo bo-ucb", rep.ratio(wl, "n=100", rb, "uibo bo/ucb (suggest + observe)"), 10.0)
    rep.target(
        "planning n=2000: BoTorch / uibo bo-ucb", rep.ratio(wl, "n=2000", rb, "uibo bo/ucb (suggest + observe)"), 5.0
    )


# ----- the expected SE kernel in NumPy ------------------------------------------------------


def heteroscedastic_covariances(n, seed):
    """Full 2×2 input covariances: random orientation, stds in [0.01, 0.1]."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0, np.pi, n)
    s = rng.uniform(0.01, 0.1, (n, 2))
    R = np.stack([np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], -2)
    return np.einsum("nij,nj,nkj->nik", R, s**2, R)


def np_gram_generic(U, S, ls=LENGTHSCALE, sf=SIGNAL_STD):
    """The expected SE Gram matrix with batched np.linalg on (n, n, D, D) stacks (any D)."""
    W = np.diag(np.broadcast_to(np.asarray(ls, float) ** 2, (U.shape[1],)))
    d = U[:, None, :] - U[None, :, :]
    A = W + S[:, None] + S[None, :]
    quad = np.einsum("ijq,ijq->ij", d, np.linalg.solve(A, d[..., None])[..., 0])
    det_ratio = np.linalg.det(A) / np.linalg.det(W)  # |I + W⁻¹C| = |W + C| / |W|
    K = sf**2 * np.exp(-0.5 * quad) / np.sqrt(det_ratio)
    K[np.diag_indices_from(K)] = sf**2  # same-input diagonal
    return K


def np_gram_2d(U, S, ls=LENGTHSCALE, sf=SIGNAL_STD):
    """The same Gram matrix for D = 2 in closed form on (n, n) arrays (the timed NumPy peer)."""
    w = ls**2
    a11 = w + S[:, 0, 0][:, None] + S[:, 0, 0][None, :]
    a22 = w + S[:, 1, 1][:, None] + S[:, 1, 1][None, :]
    a12 = S[:, 0, 1][:, None] + S[:, 0, 1][None, :]
    det = a11 * a22 - a12 * a12
    d1 = U[:, 0][:, None] - U[:, 0][None, :]
    d2 = U[:, 1][:, None] - U[:, 1][None, :]
    quad = (a22 * d1 * d1 - 2.0 * a12 * d1 * d2 + a11 * d2 * d2) / det
    K = (sf**2 * w) * np.exp(-0.5 * quad) / np.sqrt(det)  # sqrt(|W| / |A|) = w / sqrt(det)
    K[np.diag_indices_from(K)] = sf**2
    return K


def np_cross_2d(Xq, U, S, ls=LENGTHSCALE, sf=SIGNAL_STD):
    """(n, m) covariances between training inputs N(U[i], S[i]) and point queries: C = S[i].

    dᵀ B d with B = (W + S_i)⁻¹ expanded into three matrix products (BLAS), no (n, m, 2) stack.
    """
    w = ls**2
    a11, a22, a12 = w + S[:, 0, 0], w + S[:, 1, 1], S[:, 0, 1]
    det = a11 * a22 - a12 * a12
    b11, b22, b12 = a22 / det, a11 / det, -a12 / det
    u1, u2 = U[:, 0], U[:, 1]
    # dᵀBd = xᵀBx - 2 xᵀBu + uᵀBu, x the query
    Fq = np.stack([Xq[:, 0] ** 2, 2.0 * Xq[:, 0] * Xq[:, 1], Xq[:, 1] ** 2], 1)  # (m, 3)
    quad = np.stack([b11, b12, b22], 0).T @ Fq.T  # (n, m)
    Bu1, Bu2 = b11 * u1 + b12 * u2, b12 * u1 + b22 * u2
    quad -= 2.0 * (np.stack([Bu1, Bu2], 1) @ Xq.T)
    quad += (u1 * Bu1 + u2 * Bu2)[:, None]
    scale = sf**2 * w / np.sqrt(det)
    return scale[:, None] * np.exp(-0.5 * quad)


def np_uncertain_fit(U, S, y):
    K = np_gram_2d(U, S)
    K[np.diag_indices_from(K)] += NOISE_STD**2
    c, low = cho_factor(K, lower=True, check_finite=False, overwrite_a=True)
    alpha = cho_solve((c, low), y - MEAN, check_finite=False)
    return c, alpha


def np_uncertain_predict(fit, U, S, Xq):
    c, alpha = fit
    Ks = np_cross_2d(Xq, U, S)
    mean = MEAN + Ks.T @ alpha
    V = solve_triangular(c, Ks, lower=True, check_finite=False, overwrite_b=True)
    std = np.sqrt(np.maximum(SIGNAL_STD**2 - np.einsum("ij,ij->j", V, V), 0.0))
    return mean, std


def wl_uncertain(rep, quick):
    wl = "uncertain"
    # correctness of the NumPy kernel on a small case, against uibo.expected_se_kernel
    U, S = data(12, seed=3)[0], heteroscedastic_covariances(12, seed=4)
    ref = np.array(
        [[uibo.expected_se_kernel(U[i], S[i], U[j], S[j], LENGTHSCALE, SIGNAL_STD) for j in range(12)] for i in range(12)]
    )
    ref[np.diag_indices_from(ref)] = SIGNAL_STD**2
    rep.check(wl, "n=12", "NumPy 2×2 closed form vs uibo.expected_se_kernel", rel_err(np_gram_2d(U, S), ref), 1e-10)
    rep.check(wl, "n=12", "NumPy batched np.linalg vs uibo.expected_se_kernel", rel_err(np_gram_generic(U, S), ref), 1e-10)
    Xq_small = queries(7, seed=5)
    refx = np.array(
        [[uibo.expected_se_kernel(U[i], S[i], Xq_small[j], None, LENGTHSCALE, SIGNAL_STD) for j in range(7)] for i in range(12)]
    )
    rep.check(wl, "n=12", "NumPy cross-covariance vs uibo.expected_se_kernel", rel_err(np_cross_2d(Xq_small, U, S), refx), 1e-10)

    n = 2000
    m = 2_000 if quick else 10_000
    case = f"n={n}, m={m}"
    print(f"{wl} {case}", flush=True)
    U, y = data(n, seed=11)
    S = heteroscedastic_covariances(n, seed=12)
    Xq = queries(m)
    mu_u, sd_u = uibo_fit_predict(U, y, Xq, X_cov=S)
    mu_n, sd_n = np_uncertain_predict(np_uncertain_fit(U, S, y), U, S, Xq)
    rep.check(wl, case, "NumPy mean rel. err", rel_err(mu_n, mu_u), 1e-6)
    rep.check(wl, case, "NumPy std rel. err", rel_err(sd_n, sd_u), 1e-6)
    gp_u = uibo_gp().fit(U, y, X_cov=S)
    fit_n = np_uncertain_fit(U, S, y)
    fns = {
        "uibo (fit + predict)": lambda: uibo_fit_predict(U, y, Xq, X_cov=S),
        "numpy (fit + predict)": lambda: np_uncertain_predict(np_uncertain_fit(U, S, y), U, S, Xq),
        "uibo fit (Gram + Cholesky)": lambda: uibo_gp().fit(U, y, X_cov=S),
        "numpy fit (Gram + Cholesky)": lambda: np_uncertain_fit(U, S, y),
        "numpy Gram only": lambda: np_gram_2d(U, S),
        "uibo predict": lambda: gp_u.predict(Xq, return_std=True),
        "numpy predict": lambda: np_uncertain_predict(fit_n, U, S, Xq),
    }
    times = round_robin(fns, 3 if quick else 10)
    pairs = {
        "numpy (fit + predict)": "uibo (fit + predict)",
        "numpy fit (Gram + Cholesky)": "uibo fit (Gram + Cholesky)",
        "numpy predict": "uibo predict",
    }
    for lib, t in times.items():
        rep.time_row(wl, case, lib, t, uibo_key=pairs.get(lib, lib if lib.startswith("uibo") else None))
    rep.target("uncertain inputs n=2000: NumPy / uibo", rep.ratio(wl, case, "numpy (fit + predict)", "uibo (fit + predict)"), 3.0)


def wl_experiment(rep, quick):
    wl = "experiment"
    trials = 3 if quick else 30
    case = f"default config, {trials} trials"
    print(f"{wl} {case}", flush=True)
    t = time.perf_counter()
    out = uibo.run_experiment(trials=trials)
    dt = time.perf_counter() - t
    rep.time_row(wl, case, "uibo.run_experiment", (dt, dt), note="wall time, one run, all cores")
    rep.extra["experiment"] = dict(trials=trials, wall_s=dt, summary_keys=sorted(out["summary"]))


def wl_complexity(rep, quick):
    wl = "complexity"
    ns = (250, 500, 1000, 2000) if quick else (250, 500, 1000, 2000, 4000)
    m = 2000
    Xq = queries(m)
    Xall, yall = data(max(ns) + 1, seed=21)
    reps = 2 if quick else 5
    res = {"fit": [], "add": [], "predict": []}
    for n in ns:
        print(f"{wl} n={n}", flush=True)
        X, y = Xall[:n], yall[:n]
        gp = uibo_gp().fit(X, y)
        t_fit = round_robin({"fit": lambda: uibo_gp().fit(X, y)}, reps)["fit"]
        t_pred = round_robin({"p": lambda: gp.predict(Xq, return_std=True)}, reps)["p"]
        adds = []
        for _ in range(max(reps, 5)):
            g = uibo_gp().fit(X[:-1], y[:-1])
            t = time.perf_counter()
            g.add(X[-1], float(y[-1]))
            adds.append(time.perf_counter() - t)
        t_add = (min(adds), float(np.median(adds)))
        for k, t in (("fit", t_fit), ("add", t_add), ("predict", t_pred)):
            res[k].append(t[0])
            rep.time_row(wl, f"n={n}", f"uibo {k}" + (f" (m={m})" if k == "predict" else ""), t)
    ns_arr = np.array(ns, float)
    big = ns_arr >= 1000
    expo = {}
    for k, v in res.items():
        v = np.array(v)
        e_big = float(np.polyfit(np.log(ns_arr[big]), np.log(v[big]), 1)[0])
        e_all = float(np.polyfit(np.log(ns_arr), np.log(v), 1)[0])
        e_last = float(np.log(v[-1] / v[-2]) / np.log(ns_arr[-1] / ns_arr[-2]))
        expo[k] = dict(exponent_n_ge_1000=e_big, exponent_all=e_all, exponent_last_pair=e_last, times_s=v.tolist())
    rep.extra["complexity"] = dict(n=list(ns), m=m, **expo)


def complexity_markdown(extra):
    c = extra.get("complexity")
    if not c:
        return ""
    out = ["\n### complexity (uibo via Python, min time [ms])\n"]
    last = f"{c['n'][-2]}→{c['n'][-1]}"
    out.append(
        "| n | " + " | ".join(f"{n}" for n in c["n"])
        + f" | exponent (LS, n ≥ 1000) | exponent (LS, all n) | slope {last} | expected |"
    )
    out.append("| --- | " + " | ".join("---:" for _ in c["n"]) + " | ---: | ---: | ---: | ---: |")
    for k, exp in (("fit", 3), ("add", 2), ("predict", 2)):
        label = f"predict (m={c['m']})" if k == "predict" else ("add one" if k == "add" else "fit")
        cells = " | ".join(f"{1e3 * t:.3f}" for t in c[k]["times_s"])
        out.append(
            f"| {label} | {cells} | {c[k]['exponent_n_ge_1000']:.2f} | {c[k]['exponent_all']:.2f} | "
            f"{c[k]['exponent_last_pair']:.2f} | {exp} |"
        )
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small repeat counts (and fewer trials, queries)")
    ap.add_argument("--only", default=None, help=f"comma-separated subset of {','.join(WORKLOADS)}")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    ap.add_argument(
        "--wait-load",
        type=float,
        default=None,
        metavar="L",
        help="first wait (polling each minute, at most --wait-max minutes) for a 1-minute load average below L",
    )
    ap.add_argument("--wait-max", type=float, default=30.0, metavar="MIN")
    args = ap.parse_args(argv)
    if args.wait_load is not None:
        deadline = time.time() + 60.0 * args.wait_max
        while os.getloadavg()[0] >= args.wait_load and time.time() < deadline:
            print(f"load average {os.getloadavg()[0]:.2f} ≥ {args.wait_load}: waiting a minute", flush=True)
            time.sleep(60)
    chosen = WORKLOADS if args.only is None else tuple(w.strip() for w in args.only.split(","))
    for w in chosen:
        if w not in WORKLOADS:
            ap.error(f"unknown workload {w!r}; expected one of {', '.join(WORKLOADS)}")
    started = datetime.datetime.now().astimezone()
    header = (
        f"uibo {uibo.__version__} peers benchmark, {started:%Y-%m-%d %H:%M %Z}; {platform.platform()}, "
        f"{os.cpu_count()} cores, load avg {os.getloadavg()[0]:.2f} at start"
    )
    versions = {"python": platform.python_version(), "numpy": np.__version__, "uibo": uibo.__version__}
    import scipy

    versions["scipy"] = scipy.__version__
    for mod in (sklearn, torch, gpytorch, botorch):
        if mod is not None:
            versions[mod.__name__] = mod.__version__
    so = uibo._uibo.__file__
    built = datetime.datetime.fromtimestamp(os.path.getmtime(so)).astimezone()
    header += f"\nuibo native module {so} (built {built:%Y-%m-%d %H:%M})"
    print(header)
    print("versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    for name, why in SKIPPED.items():
        print(f"SKIPPED peer {name}: {why}")
    rep = Report()
    for w in chosen:
        globals()[f"wl_{w}"](rep, args.quick)
    md = rep.markdown() + complexity_markdown(rep.extra)
    load_end = os.getloadavg()[0]
    print(f"\n## results ({'quick' if args.quick else 'full'} run; load avg {load_end:.2f} at the end)")
    print(md)
    if SKIPPED:
        print("\nskipped peers: " + ", ".join(SKIPPED))
    bad = [c for c in rep.checks if not c["ok"]]
    if bad:
        print(f"\n{len(bad)} agreement check(s) FAILED")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                dict(
                    header=header,
                    versions=versions,
                    quick=args.quick,
                    load_avg_end=load_end,
                    skipped=SKIPPED,
                    rows=rep.rows,
                    checks=rep.checks,
                    targets=rep.targets,
                    planning_suggestions=rep.acq,
                    extra=rep.extra,
                    markdown=md,
                ),
                f,
                indent=1,
            )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
