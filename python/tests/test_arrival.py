"""uibo.Planner(arrival=..., information=...): planning with the localisation on arrival."""

import pathlib

import numpy as np
import pytest

import uibo

REPO = pathlib.Path(__file__).resolve().parents[2]
BOX = [[0.0, 1.0], [0.0, 1.0]]
EXEC_VAR = 0.03**2


def vibration(x):
    return 3.0 + np.sin(6 * x[0]) * np.cos(4 * x[1])


def degrading(estimate, estimate_cov, target):
    """Localisation that degrades with the distance driven; the position spreads further."""
    v = 0.0004 + 0.01 * float(np.sum((target - estimate) ** 2)) + 0.5 * np.trace(estimate_cov) / 2
    return (v + EXEC_VAR) * np.eye(2), v * np.eye(2)


def fed_planner(**kwargs):
    gp = uibo.GaussianProcess(0.15, mean=3.0)
    planner = uibo.Planner(gp, BOX, seed=3, **kwargs)
    rng = np.random.default_rng(0)
    for x in rng.uniform(0, 1, size=(8, 2)):
        planner.observe(x, vibration(x), x_cov=[0.002, 0.002])
    return planner


def test_ducb_with_an_arrival_model_queries_each_target_with_its_own_covariance():
    # Independent reference: the planner's own model predicting at N(x, Σ_q(x)) point by point.
    planner = fed_planner(arrival=degrading, kappa=4.0, gamma=0.5)
    estimate, estimate_cov = np.array([0.3, 0.7]), np.eye(2) * 0.001
    grid = np.array([[a, b] for a in np.linspace(0, 1, 7) for b in np.linspace(0, 1, 7)])
    values = planner.acquisition_values(estimate, grid, estimate_cov=estimate_cov)
    model = planner.model
    expected = []
    for x in grid:
        query_cov, _ = degrading(estimate, estimate_cov, x)
        mean, std = model.predict(x[None, :], X_cov=query_cov[None, :, :], return_std=True)
        expected.append(-mean[0] + 4.0 * std[0] - 0.5 * np.linalg.norm(x - estimate))
    np.testing.assert_allclose(values, expected, rtol=1e-10, atol=1e-10)
    # Without the model every target is queried with query_cov: different values.
    plain = fed_planner(kappa=4.0, gamma=0.5).acquisition_values(estimate, grid)
    assert np.max(np.abs(plain - values)) > 1e-3
    s = planner.suggest(estimate, estimate_cov=estimate_cov)
    assert np.all((0 <= s.target) & (s.target <= 1))
    at = planner.acquisition_values(estimate, s.target[None, :], estimate_cov=estimate_cov)[0]
    assert at == pytest.approx(s.value, rel=1e-9, abs=1e-9)
    assert at >= values.max() - 1e-6 * (1 + abs(values.max()))


def test_a_constant_python_model_gives_the_plain_acquisition():
    constant = lambda e, c, t: 0.01 * np.eye(2)  # noqa: E731 - the default query_cov
    estimate = np.array([0.5, 0.2])
    grid = np.array([[a, b] for a in np.linspace(0, 1, 6) for b in np.linspace(0, 1, 6)])
    aware = fed_planner(arrival=constant).acquisition_values(estimate, grid)
    plain = fed_planner().acquisition_values(estimate, grid)
    np.testing.assert_allclose(aware, plain, rtol=1e-12, atol=1e-12)


def test_the_reduction_information_values_uncertain_targets_less():
    # ES with information="reduction": far from every observation a point observation is worth
    # the prior variance (σf² = 1); the same target stored with a wide input is worth less.
    gp = uibo.GaussianProcess(0.1, mean=3.0)
    far, near = np.array([[0.9, 0.9]]), np.array([[0.12, 0.1]])

    def planner(variance):
        p = uibo.Planner(
            gp,
            BOX,
            method="uibo",
            acquisition="es",
            information="reduction",
            reference_points=400,
            arrival=lambda e, c, t: variance * np.eye(2),
        )
        p.observe([0.1, 0.1], 3.0)
        return p

    point, wide = planner(0.0), planner(0.05**2)
    e = np.array([0.1, 0.1])
    assert point.acquisition_values(e, far)[0] == pytest.approx(1.0, abs=1e-3)
    assert wide.acquisition_values(e, far)[0] < 0.9 * point.acquisition_values(e, far)[0]
    assert point.acquisition_values(e, near)[0] < 0.6


def test_an_arrival_model_that_raises_or_returns_garbage_is_a_clear_error():
    def broken(e, c, t):
        raise RuntimeError("GNSS map unavailable")

    planner = fed_planner(arrival=broken)
    with pytest.raises(RuntimeError, match="GNSS map unavailable"):
        planner.suggest([0.5, 0.5])
    bad_shape = fed_planner(arrival=lambda e, c, t: np.eye(3))
    with pytest.raises(uibo.ShapeError):
        bad_shape.suggest([0.5, 0.5])
    not_psd = fed_planner(arrival=lambda e, c, t: np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(uibo.InvalidInputError):
        not_psd.acquisition_values([0.5, 0.5], [[0.2, 0.2]])
    with pytest.raises(ValueError, match="pair"):
        fed_planner(arrival=lambda e, c, t: (np.eye(2),) * 3).suggest([0.5, 0.5])
    with pytest.raises(TypeError, match="callable"):
        uibo.Planner(uibo.GaussianProcess(0.1), BOX, arrival=0.01)
    with pytest.raises(ValueError, match="information"):
        uibo.Planner(uibo.GaussianProcess(0.1), BOX, information="entropy")
    with pytest.raises(ValueError, match="reference_points"):
        uibo.Planner(uibo.GaussianProcess(0.1), BOX, information="reduction", reference_points=0)


def test_aware_methods_run_from_python_like_the_paper_methods():
    config = (REPO / "experiments" / "gps-degraded.toml").read_text()
    r = uibo.run_experiment(
        config, trials=2, iterations=4, methods=["uibo-ducb", "uibo-ducb-aware", "uibo-es-aware"]
    )
    names = set(r["summary"]["method"])
    assert names == {"uibo-ducb", "uibo-ducb-aware", "uibo-es-aware"}
    rmse = dict(zip(r["summary"]["method"], r["summary"]["rmse_mean"]))
    assert all(np.isfinite(v) and v > 0 for v in rmse.values())
    # The aware planner chooses differently from the paper's UIBO-DUCB.
    trials = r["trials"]
    dist = {
        m: [d for mm, d in zip(trials["method"], trials["distance"]) if mm == m]
        for m in ("uibo-ducb", "uibo-ducb-aware")
    }
    assert dist["uibo-ducb"] != dist["uibo-ducb-aware"]
