"""uibo.Planner (ask/tell) and uibo.run_experiment (the CLI's experiment)."""

import csv
import pathlib
import subprocess

import numpy as np
import pytest

import uibo

REPO = pathlib.Path(__file__).resolve().parents[2]


def vibration(x):
    return 3.0 + np.sin(6 * x[0]) * np.cos(4 * x[1])


@pytest.mark.parametrize(
    "method,acquisition", [("uibo", "ducb"), ("ubo", "es"), ("bo", "ei"), ("uibo", "ucb")]
)
def test_planner_suggests_targets_in_the_box_and_learns_the_map(method, acquisition):
    planner = uibo.Planner(
        uibo.GaussianProcess(0.1, mean=3.0),
        [[0, 1], [0, 1]],
        method=method,
        acquisition=acquisition,
        seed=1,
    )
    assert (planner.method, planner.acquisition, planner.dim) == (method, acquisition, 2)
    # The map error: RMSE of the posterior mean against the true function on a 21 × 21 grid.
    lattice = np.linspace(0, 1, 21)
    cells = np.array([[a, b] for a in lattice for b in lattice])
    truth = np.array([vibration(c) for c in cells])

    def map_error():
        mean, std = planner.posterior(cells)
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std >= 0)
        return np.sqrt(np.mean((mean - truth) ** 2))

    prior_error = np.sqrt(np.mean((3.0 - truth) ** 2))  # the prior mean alone: about 0.5
    errors = {}
    estimate = np.array([0.5, 0.5])
    for n in range(1, 41):
        target = planner.suggest(estimate, estimate_cov=np.eye(2) * 0.07**2).target
        assert target.shape == (2,) and np.all((0 <= target) & (target <= 1))
        planner.observe(target, vibration(target), x_cov=[0.07**2, 0.07**2])
        estimate = target
        if n in (5, 40):
            errors[n] = map_error()
    assert planner.n_observations == 40
    # Measured (seed 1): 0.47-0.52 after 5 observations, 0.11-0.18 after 40.
    assert errors[40] < 0.5 * errors[5], errors
    assert errors[40] < 0.5 * prior_error, (errors, prior_error)
    grid = np.array([[0.2, 0.2], [0.8, 0.8]])
    mean, std = planner.posterior(grid, X_cov=np.full((2, 2), 0.01))
    assert mean.shape == std.shape == (2,) and np.all(std >= 0)
    values = planner.acquisition_values(estimate, grid)
    assert values.shape == (2,) and np.all(np.isfinite(values))


def test_planner_is_deterministic_for_a_seed_and_relearns_on_request():
    def run(seed):
        gp = uibo.GaussianProcess(0.1, mean=3.0)
        p = uibo.Planner(gp, [[0, 1], [0, 1]], seed=seed, relearn_every=5)
        x = np.array([0.3, 0.3])
        out = []
        for _ in range(6):
            x = p.suggest(x).target
            p.observe(x, vibration(x), x_cov=np.eye(2) * 1e-3)
            out.append(x)
        return np.array(out), p

    a, p = run(4)
    b, _ = run(4)
    np.testing.assert_array_equal(a, b)
    assert p.relearn() is True
    assert set(p.hyperparameters) == {"lengthscale[0]", "lengthscale[1]", "signal_std", "noise_std"}
    # fixed hyperparameters
    assert uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1]]).relearn() is False


def test_first_suggestion_is_the_estimate_clamped_into_the_box():
    p = uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]])
    s = p.suggest([1.5, 0.25])
    np.testing.assert_array_equal(s.target, [1.0, 0.25])
    assert (s.value, s.risk, s.safe) == (0.0, None, True)


SMALL = {"trials": 2, "iterations": 3, "methods": ["bo-ducb", "uibo-es"]}


def test_run_experiment_returns_equal_length_columns():
    r = uibo.run_experiment(**SMALL, seed=5)
    assert set(r) == {"iterations", "summary", "trials", "config"}
    it = r["iterations"]
    lengths = {k: len(v) for k, v in it.items()}
    assert set(lengths.values()) == {2 * 2 * 4}  # methods × trials × (start + 3 iterations)
    assert list(it)[:12] == [
        "method", "trial", "iteration", "target_x", "target_y", "true_x", "true_y",
        "estimate_x", "estimate_y", "observation", "vibration", "distance",
    ]
    assert list(r["summary"]["method"]) == ["bo-ducb", "uibo-es"]
    assert r["summary"]["trials"].tolist() == [2, 2]
    assert len(r["trials"]["rmse"]) == 4
    assert "seed = 5" in r["config"]
    import pandas as pd  # installed by requirements-test.txt: the columns must be DataFrame-ready
    assert pd.DataFrame(r["iterations"]).shape[0] == 16


def test_run_experiment_is_the_same_for_any_jobs_and_any_config_form(tmp_path):
    toml = 'seed = 3\ntrials = 2\niterations = 3\nmethods = ["bo-ducb", "uibo-es"]\n'
    path = tmp_path / "small.toml"
    path.write_text(toml)
    base = uibo.run_experiment(toml, jobs=1)["summary"]
    for result in (
        uibo.run_experiment(toml, jobs=2),
        uibo.run_experiment(path),
        uibo.run_experiment(str(path)),
        uibo.run_experiment({"seed": 3, **SMALL}),
        uibo.run_experiment(**SMALL, seed=3),
    ):
        for key, column in base.items():
            np.testing.assert_array_equal(result["summary"][key], column)


def cli_command():
    """The uibo CLI: `UIBO_BIN` if set, else this checkout's (rust_builds.py)."""
    from rust_builds import uibo_command

    return uibo_command()


def test_run_experiment_equals_the_cli_summary_for_the_same_config_and_seed(tmp_path):
    out = tmp_path / "out"
    subprocess.run(
        [*cli_command(), "run", "--trials", "2", "--iterations", "3", "--seed", "7",
         "--methods", "bo-ducb,uibo-es", "--format", "csv", "--out", str(out), "--quiet"],
        cwd=REPO, check=True,
    )
    ours = uibo.run_experiment(**SMALL, seed=7)
    # the resolved configuration is the CLI's config.toml, to the byte
    assert ours["config"] == (out / "config.toml").read_text()
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(ours["summary"])
    for i, row in enumerate(rows):
        for key, text in row.items():
            value = ours["summary"][key][i]
            if key == "method":
                assert text == value
            else:
                assert float(text) == pytest.approx(float(value), rel=1e-12, abs=1e-15), key
    with open(out / "iterations.csv", newline="") as f:
        iterations = list(csv.DictReader(f))
    assert len(iterations) == len(ours["iterations"]["trial"])
    for key in iterations[0]:
        column = [row[key] for row in iterations]
        if key == "method":
            assert column == list(ours["iterations"][key])
        else:
            np.testing.assert_allclose(
                np.array(column, dtype=float), ours["iterations"][key], rtol=1e-12, atol=1e-15
            )
