"""`uibo.Planner` chooses exactly what the Rust planner chooses.

The same data, settings and seed go to `uibo.Planner` and, as a JSON script, to the Rust
example `plan_json` (crates/uibo-io/examples/plan_json.rs), which drives `uibo_core::Planner`
through its Rust API. Every suggestion (target, acquisition value, path risk, safe flag) must
be bit-identical: the Python layer converts, it does not compute. Numbers cross as `f64` bit
patterns, so the comparison is exact.
"""

from __future__ import annotations

import json
import subprocess
import warnings

import numpy as np
import pytest

import uibo


def bits(x) -> int:
    return int(np.float64(x).view(np.uint64))


def unbits(b) -> float:
    return float(np.uint64(b).view(np.float64))


def vibration(x) -> float:
    return float(3.0 + np.sin(6 * x[0]) * np.cos(4 * x[1]))


def rust_suggestions(examples, script: dict) -> list[dict]:
    out = subprocess.run(
        [str(examples / "plan_json")],
        input=json.dumps(script), capture_output=True, text=True, check=True, timeout=600,
    )
    return [
        {
            "target": [unbits(v) for v in s["target"]],
            "value": unbits(s["value"]),
            "risk": None if s["risk"] is None else unbits(s["risk"]),
            "safe": s["safe"],
        }
        for s in json.loads(out.stdout)
    ]


CASES = {
    "uibo-ducb": dict(method="uibo", acquisition="ducb"),
    "ubo-es": dict(method="ubo", acquisition="es"),
    "bo-ei": dict(method="bo", acquisition="ei"),
    "uibo-ucb, optimal mean": dict(method="uibo", acquisition="ucb", mean="optimal"),
    "uibo-ducb, forbid": dict(
        method="uibo", acquisition="ducb", safety=uibo.SafetyOptions(threshold=3.6)
    ),
    "bo-ducb, penalty": dict(
        method="bo",
        acquisition="ducb",
        safety=uibo.SafetyOptions(threshold=3.4, beta=1.0, samples=8, mode="penalty", weight=5.0),
    ),
    "uibo-ducb, forbid, nothing safe": dict(
        method="uibo", acquisition="ducb", safety=uibo.SafetyOptions(threshold=-10.0)
    ),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_python_planner_equals_the_rust_planner_bitwise(case, rust_examples):
    settings = dict(CASES[case])
    mean = settings.pop("mean", 3.0)
    safety = settings.pop("safety", None)
    rng = np.random.default_rng(11)
    # A fitted model: its 5 observations become the planner's first ones.
    X0 = rng.uniform(size=(5, 2))
    var0 = rng.uniform(0.001, 0.01, size=(5, 2))
    y0 = np.array([vibration(x) for x in X0])
    model = uibo.GaussianProcess([0.15, 0.25], signal_std=0.8, noise_std=0.1, mean=mean)
    model.fit(X0, y0, X_cov=var0)
    query_cov = np.array([[0.004, 0.001], [0.001, 0.003]])
    planner = uibo.Planner(
        model, [[0, 1], [0, 1.5]], kappa=2.0, gamma=0.5, query_cov=query_cov, safety=safety,
        seed=5, **settings,
    )
    assert planner.n_observations == 5

    steps: list[dict] = [
        {"observe": {"x": [bits(v) for v in x], "cov": [bits(v) for v in np.diag(c).ravel()],
                     "y": bits(y)}}
        for x, c, y in zip(X0, var0, y0)
    ]
    ours = []
    estimate = np.array([0.5, 0.5])
    estimate_cov = np.array([[0.002, 0.0005], [0.0005, 0.003]])
    for k in range(6):
        cov = estimate_cov if k % 2 == 0 else None
        s = planner.suggest(estimate, estimate_cov=cov)
        ours.append(s)
        steps.append({"suggest": {
            "estimate": [bits(v) for v in estimate],
            "cov": None if cov is None else [bits(v) for v in cov.ravel()],
        }})
        x = s.target + rng.normal(scale=0.02, size=2)
        x_cov = np.full(2, 0.05**2)
        y = vibration(x)
        planner.observe(x, y, x_cov=x_cov)
        steps.append({"observe": {"x": [bits(v) for v in x],
                                  "cov": [bits(v) for v in np.diag(x_cov).ravel()],
                                  "y": bits(y)}})
        estimate = x

    script = {
        "bounds": [[bits(0), bits(1)], [bits(0), bits(1.5)]],
        "gp": {"lengthscale": [bits(0.15), bits(0.25)], "signal_std": bits(0.8),
               "noise_std": bits(0.1), "mean": bits(0.0 if mean == "optimal" else mean),
               "mean_policy": "optimal" if mean == "optimal" else "fixed",
               "diagonal": "same-input"},
        "method": settings["method"], "acquisition": settings["acquisition"],
        "kappa": bits(2.0), "gamma": bits(0.5),
        "query_cov": [bits(v) for v in query_cov.ravel()], "seed": 5,
        "safety": None if safety is None else {
            "threshold": bits(safety.threshold), "beta": bits(safety.beta),
            "samples": safety.samples, "mode": safety.mode, "weight": bits(safety.weight)},
        "steps": steps,
    }
    theirs = rust_suggestions(rust_examples, script)
    assert len(theirs) == len(ours) == 6
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert a.target.tolist() == b["target"], (k, a, b)
        assert (a.value, a.risk, a.safe) == (b["value"], b["risk"], b["safe"]), (k, a, b)
    if safety is None:
        assert all(s.risk is None and s.safe for s in ours)
    else:
        assert all(s.risk is not None for s in ours[1:])
    if case.endswith("nothing safe"):
        assert not any(s.safe for s in ours[1:])


def test_suggestion_repr_names_every_field():
    planner = uibo.Planner(
        uibo.GaussianProcess(0.1, mean=3.0), [[0, 1], [0, 1]],
        safety=uibo.SafetyOptions(threshold=5.0),
    )
    planner.observe([0.4, 0.4], 3.1, x_cov=[0.01, 0.01])
    s = planner.suggest([0.4, 0.4])
    text = repr(s)
    assert text.startswith("Suggestion(target=[") and "safe=True" in text
    assert f"risk={s.risk:.6f}" in text and f"value={s.value:.6f}" in text


def test_the_model_is_copied_into_the_planner_and_out_again():
    model = uibo.GaussianProcess(0.2, mean=3.0).fit([[0.2, 0.3]], [3.5])
    planner = uibo.Planner(model, [[0, 1], [0, 1]])
    model.fit([[0.9, 0.9], [0.1, 0.1]], [1.0, 2.0])  # later changes do not reach the planner
    assert planner.n_observations == 1
    planner.observe([0.6, 0.6], 2.9, x_cov=[0.01, 0.02])
    copy = planner.model
    X, X_cov, y = copy.training_data()
    np.testing.assert_array_equal(X, [[0.2, 0.3], [0.6, 0.6]])
    np.testing.assert_array_equal(X_cov[1], np.diag([0.01, 0.02]))
    np.testing.assert_array_equal(y, [3.5, 2.9])
    # The copy predicts as the planner's posterior does (UIBO: on the Gaussian inputs).
    cells = np.array([[0.1, 0.5], [0.7, 0.2]])
    np.testing.assert_allclose(
        copy.predict(cells, return_std=True), planner.posterior(cells), rtol=1e-12, atol=1e-12
    )
    copy.add([0.1, 0.1], 1.0)
    assert planner.n_observations == 2


def test_optimal_mean_is_the_gls_estimate():
    X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3], [0.3, 0.9]])
    y = np.array([3.2, 2.5, 3.9, 3.1])
    gp = uibo.GaussianProcess(0.3, signal_std=0.7, noise_std=0.2, mean="optimal").fit(X, y)
    assert gp.mean_policy == "optimal"
    d2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
    K = 0.7**2 * np.exp(-0.5 * d2 / 0.3**2) + 0.2**2 * np.eye(4)
    one = np.ones(4)
    gls = one @ np.linalg.solve(K, y) / (one @ np.linalg.solve(K, one))
    assert gp.mean == pytest.approx(gls, rel=1e-12)
    assert "mean='optimal'" in repr(gp)
    import pickle

    again = pickle.loads(pickle.dumps(gp))
    assert again.mean_policy == "optimal" and again.mean == pytest.approx(gls, rel=1e-12)


def test_the_old_signature_warns_and_still_works():
    with pytest.warns(DeprecationWarning, match="pass the model first"):
        old = uibo.Planner([[0, 1], [0, 1]], "uibo", "ducb", 10.0, 1.0, 0.1, 0.1, 1.0, 0.1, 3.0, 7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = uibo.Planner(
            uibo.GaussianProcess(0.1, signal_std=1.0, noise_std=0.1, mean=3.0),
            [[0, 1], [0, 1]], method="uibo", acquisition="ducb", kappa=10.0, gamma=1.0,
            query_cov=0.1**2, seed=7,
        )
    estimate = np.array([0.5, 0.5])
    for _ in range(4):
        a = old.suggest(estimate)
        b = new.suggest(estimate)
        assert isinstance(a, np.ndarray)  # the old planner's suggest returns the target
        np.testing.assert_array_equal(a, b.target)
        old.observe(a, vibration(a), x_cov=[0.005, 0.005])
        new.observe(b.target, vibration(b.target), x_cov=[0.005, 0.005])
        estimate = a
    with pytest.warns(DeprecationWarning):
        kw = uibo.Planner(bounds=[[0, 1]], mean=2.0, diagonal="embedding", relearn_every=3)
    assert kw.model.mean == 2.0 and kw.model.diagonal == "embedding"
    with pytest.warns(DeprecationWarning), pytest.raises(TypeError, match="multiple values"):
        uibo.Planner([[0, 1]], "uibo", method="bo")


def test_prepare_leaves_every_suggestion_unchanged():
    """``Planner.prepare`` catches the candidate scan up ahead of ``suggest`` (the Rust tests
    check the cache it fills); a planner prepared after every pair of observations suggests
    the same targets and values, to the bit, as one that is never prepared."""
    bounds = [[0.0, 1.0], [0.0, 1.0]]
    plain = uibo.Planner(uibo.GaussianProcess(lengthscale=0.2), bounds)
    prepared = uibo.Planner(uibo.GaussianProcess(lengthscale=0.2), bounds)
    prepared.prepare()  # no observation yet: nothing to do
    here = np.array([0.3, 0.6])
    cov = [0.001, 0.002]
    for _ in range(8):
        a = plain.suggest(here, estimate_cov=cov)
        b = prepared.suggest(here, estimate_cov=cov)
        np.testing.assert_array_equal(a.target, b.target)
        assert a.value == b.value
        midway = 0.5 * (here + np.asarray(a.target))
        for x in (midway, np.asarray(a.target)):
            y = float(np.sin(6.0 * x[0]) * np.cos(4.0 * x[1]))
            plain.observe(x, y, x_cov=cov)
            prepared.observe(x, y, x_cov=cov)
        prepared.prepare()
        here = np.asarray(a.target)
    assert plain.n_observations == prepared.n_observations == 16
