"""Garbage in: every bad shape or value raises a ValueError subclass from the uibo hierarchy
(with Rust's message), never a PanicException (which derives from BaseException, so it would
escape pytest.raises(ValueError) and fail the test)."""

import errno
import pickle
import re
import subprocess
import sys

import numpy as np
import pytest

import uibo

NAN, INF = float("nan"), float("inf")


def fitted():
    X = np.array([[0.1, 0.2], [0.4, 0.5], [0.8, 0.3]])
    return uibo.GaussianProcess(0.3).fit(X, [1.0, 2.0, 3.0])


def assert_finite(result, what=""):
    """Every number a successful call returned is finite (standard deviations also ≥ 0): a
    call that does not raise must not hand back NaN or inf either."""
    if result is None or isinstance(result, (bool, str)):
        return
    if isinstance(result, uibo.GaussianProcess):
        if result.is_fitted:
            assert np.isfinite(result.log_marginal_likelihood()), what
            X, X_cov, y = result.training_data()
            mean, std = result.predict(X, X_cov=X_cov, return_std=True)
            assert_finite((mean, std, X, X_cov, y), what)
            assert np.all(std >= 0), what
        return
    if isinstance(result, uibo.Planner):
        assert result.dim >= 1, what
        return
    if isinstance(result, uibo.Suggestion):
        assert_finite((result.target, result.value), what)
        assert result.risk is None or np.isfinite(result.risk), what
        return
    if isinstance(result, tuple):
        for item in result:
            assert_finite(item, what)
        return
    values = np.asarray(result, dtype=float)
    assert np.all(np.isfinite(values)), f"{what}: non-finite result {values!r}"


def test_the_hierarchy_subclasses_value_error():
    assert issubclass(uibo.InvalidInputError, uibo.UiboError)
    assert issubclass(uibo.InvalidInputError, ValueError)
    assert issubclass(uibo.ShapeError, uibo.InvalidInputError)
    assert issubclass(uibo.ConfigError, uibo.InvalidInputError)
    assert issubclass(uibo.NumericalError, ValueError)
    assert issubclass(uibo.NotFittedError, ValueError)
    assert issubclass(uibo.NotFittedError, AttributeError)
    assert uibo.UiboError.__module__ == "uibo"


X2 = np.zeros((3, 2))
Y3 = np.zeros(3)

GP_FIT_CASES = {
    "nan in X": (np.array([[0.0, NAN], [1, 1], [2, 2]]), Y3, None, uibo.InvalidInputError),
    "inf in y": (X2, np.array([0, INF, 0]), None, uibo.InvalidInputError),
    "1-D X": (np.zeros(3), Y3, None, uibo.ShapeError),
    "3-D X": (np.zeros((3, 2, 1)), Y3, None, uibo.ShapeError),
    "y too short": (X2, np.zeros(2), None, uibo.ShapeError),
    "2-D y": (X2, np.zeros((3, 1)), None, uibo.ShapeError),
    "no rows": (np.zeros((0, 2)), np.zeros(0), None, uibo.ShapeError),
    "no columns": (np.zeros((3, 0)), Y3, None, uibo.ShapeError),
    "negative variance": (X2, Y3, np.array([[0.1, -0.1]] * 3), uibo.InvalidInputError),
    "nan variance": (X2, Y3, np.array([[0.1, NAN]] * 3), uibo.InvalidInputError),
    "variances wrong width": (X2, Y3, np.zeros((3, 3)), uibo.ShapeError),
    "covariances wrong size": (X2, Y3, np.zeros((3, 3, 3)), uibo.ShapeError),
    "asymmetric covariance": (X2, Y3, np.array([[[1, 0.5], [0.1, 1]]] * 3), uibo.InvalidInputError),
    "indefinite covariance": (X2, Y3, np.array([[[1, 2], [2, 1]]] * 3), uibo.InvalidInputError),
    "4-D covariance": (X2, Y3, np.zeros((3, 2, 2, 1)), uibo.ShapeError),
    "string X": ([["a", "b"]] * 3, Y3, None, uibo.InvalidInputError),
    "ragged X": ([[1.0, 2.0], [1.0]], np.zeros(2), None, uibo.InvalidInputError),
    "None X": (None, Y3, None, uibo.InvalidInputError),
    "wrong dimension for lengthscales": (np.zeros((3, 3)), Y3, None, uibo.ShapeError),
}


@pytest.mark.parametrize("case", GP_FIT_CASES, ids=list(GP_FIT_CASES))
def test_bad_fit_arguments_raise_value_errors(case):
    X, y, X_cov, expected = GP_FIT_CASES[case]
    gp = uibo.GaussianProcess([0.2, 0.3])
    with pytest.raises(expected) as info:
        gp.fit(X, y, X_cov=X_cov)
    assert str(info.value)
    assert not gp.is_fitted


@pytest.mark.parametrize(
    "kwargs",
    [
        {"lengthscale": -1.0},
        {"lengthscale": 0.0},
        {"lengthscale": NAN},
        {"lengthscale": []},
        {"lengthscale": [[0.1]]},
        {"lengthscale": 0.1, "signal_std": -1.0},
        {"lengthscale": 0.1, "signal_std": INF},
        {"lengthscale": 0.1, "noise_std": 0.0},
        {"lengthscale": 0.1, "noise_std": -0.1},
        {"lengthscale": 0.1, "mean": NAN},
        {"lengthscale": 0.1, "diagonal": "diagonal"},
    ],
)
def test_bad_hyperparameters_fail_at_construction(kwargs):
    with pytest.raises(uibo.InvalidInputError):
        uibo.GaussianProcess(**kwargs)


def test_bad_prediction_and_update_arguments_raise_value_errors():
    gp = fitted()
    with pytest.raises(uibo.ShapeError, match="query dimension"):
        gp.predict(np.zeros((2, 3)))
    with pytest.raises(uibo.InvalidInputError, match="at most one"):
        gp.predict(np.zeros((2, 2)), return_std=True, return_cov=True)
    with pytest.raises(uibo.InvalidInputError):
        gp.predict([[NAN, 0.0]])
    with pytest.raises(uibo.ShapeError):
        gp.predict(np.zeros((2, 2)), X_cov=np.zeros((3, 2)))
    with pytest.raises(uibo.ShapeError):
        gp.add([0.1, 0.2, 0.3], 1.0)
    with pytest.raises(uibo.InvalidInputError):
        gp.add([0.1, 0.2], NAN)
    with pytest.raises(uibo.ShapeError):
        gp.add([0.1, 0.2], [1.0, 2.0])
    with pytest.raises(uibo.InvalidInputError):
        gp.add([0.1, 0.2], 1.0, x_cov=[-1.0, 1.0])
    assert gp.n_samples == 3  # nothing was stored
    with pytest.raises(uibo.InvalidInputError, match="learner"):
        gp.optimize(method="adam")
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(restarts=-1)
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(seed=2**70)
    with pytest.raises(uibo.InvalidInputError, match="hyperparameter"):
        gp.optimize(bounds={"length": (0.1, 1.0)})
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(bounds={"signal_std": (2.0, 1.0)})
    with pytest.raises(uibo.InvalidInputError):
        gp.optimize(max_evaluations=0)
    with pytest.raises(uibo.InvalidInputError):
        gp.__setstate__("garbage")
    # The failed calls left the model as it was.
    mean, std = gp.predict(np.array([[0.1, 0.2], [0.5, 0.5]]), return_std=True)
    assert_finite((mean, std))
    ref_mean, ref_std = fitted().predict(np.array([[0.1, 0.2], [0.5, 0.5]]), return_std=True)
    np.testing.assert_array_equal(mean, ref_mean)
    np.testing.assert_array_equal(std, ref_std)


def test_unfitted_models_raise_not_fitted():
    gp = uibo.GaussianProcess(0.2)
    for call in (
        lambda: gp.predict([[0.0, 0.0]]),
        gp.log_marginal_likelihood,
        gp.optimize,
        gp.training_data,
    ):
        with pytest.raises(uibo.NotFittedError):
            call()
    with pytest.raises(uibo.NotFittedError):
        uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]]).posterior([[0.5, 0.5]])


def test_bad_free_function_arguments_raise_value_errors():
    with pytest.raises(uibo.ShapeError):
        uibo.expected_se_kernel([0, 0], None, [0, 0, 0], None, 0.1)
    with pytest.raises(uibo.ShapeError):
        uibo.expected_se_kernel([0, 0], None, [0, 0], None, [0.1, 0.2, 0.3])
    with pytest.raises(uibo.ShapeError):
        uibo.expected_se_kernel([0, 0], np.eye(3), [0, 0], None, 0.1)
    with pytest.raises(uibo.InvalidInputError):
        uibo.expected_se_kernel([0, 0], [[1, 2], [2, 1]], [0, 0], None, 0.1)
    with pytest.raises(uibo.InvalidInputError):
        uibo.expected_se_kernel([0, 0], None, [0, 0], None, -0.1)
    with pytest.raises(uibo.ShapeError):
        uibo.expected_se_kernel([], None, [], None, 0.1)
    with pytest.raises(uibo.InvalidInputError):
        uibo.sigma_points([0, 0], [[1, 0], [0, -1]])
    with pytest.raises(uibo.InvalidInputError):
        uibo.sigma_points([0, 0], np.eye(2), k=-5.0)
    with pytest.raises(uibo.InvalidInputError):
        uibo.sigma_points([0, NAN], np.eye(2))
    with pytest.raises(uibo.ShapeError):
        uibo.sigma_points(np.zeros((2, 2)), np.eye(2))


@pytest.mark.parametrize(
    "model,kwargs",
    [
        ({}, {"bounds": [[0, 1, 2]]}),
        ({}, {"bounds": [0, 1]}),
        ({}, {"bounds": [[1, 0], [0, 1]]}),
        ({}, {"bounds": [[0, NAN], [0, 1]]}),
        ({}, {"bounds": np.zeros((0, 2))}),
        ({}, {"bounds": [[0, 1]], "method": "gp"}),
        ({}, {"bounds": [[0, 1]], "acquisition": "pi"}),
        ({}, {"bounds": [[0, 1]], "kappa": -1.0}),
        ({}, {"bounds": [[0, 1]], "gamma": NAN}),
        ({}, {"bounds": [[0, 1]], "query_cov": -0.01}),
        ({}, {"bounds": [[0, 1], [0, 1]], "query_cov": [[1, 2], [2, 1]]}),
        ({}, {"bounds": [[0, 1], [0, 1]], "query_cov": [0.01, 0.01, 0.01]}),
        ({"lengthscale": [0.1, 0.2]}, {"bounds": [[0, 1]]}),
        ({"noise_std": 0.0}, {"bounds": [[0, 1]]}),
        ({}, {"bounds": [[0, 1]], "seed": -1}),
        ({}, {"bounds": [[0, 1]], "relearn_every": 0}),
        ({}, {"bounds": [[0, 1]], "candidates": 0}),
        ({}, {"bounds": [[0, 1]], "method": "ubo", "unscented_k": -3.0}),
        ({}, {"bounds": [[0, 1]], "safety": uibo.SafetyOptions(threshold=NAN)}),
        ({}, {"bounds": [[0, 1]], "safety": uibo.SafetyOptions(threshold=1.0, samples=0)}),
        ({}, {"bounds": [[0, 1]], "safety": uibo.SafetyOptions(threshold=1.0, beta=-1.0)}),
        (
            {},
            {
                "bounds": [[0, 1]],
                "safety": uibo.SafetyOptions(threshold=1.0, mode="penalty", weight=-1.0),
            },
        ),
        ({}, {"bounds": [[0, 1]], "safety": "forbid"}),
    ],
)
def test_bad_planner_settings_raise_value_errors(model, kwargs):
    with pytest.raises(ValueError):
        uibo.Planner(uibo.GaussianProcess(**{"lengthscale": 0.1, **model}), **kwargs)


def test_bad_planner_models_raise_typed_errors():
    with pytest.raises(TypeError, match="model must be a uibo.GaussianProcess, got dict"):
        uibo.Planner({"lengthscale": 0.1}, bounds=[[0, 1]])
    fitted_3d = uibo.GaussianProcess(0.1).fit(np.zeros((2, 3)) + [[0], [1]], [1.0, 2.0])
    with pytest.raises(uibo.ShapeError, match="fitted in 3 dimensions but bounds has 2 rows"):
        uibo.Planner(fitted_3d, [[0, 1], [0, 1]])
    with pytest.raises(uibo.InvalidInputError, match="mode"):
        uibo.SafetyOptions(threshold=1.0, mode="maybe")  # type: ignore[arg-type]
    with pytest.raises(uibo.InvalidInputError, match='mean must be a number or "optimal"'):
        uibo.GaussianProcess(0.1, mean="best")


def test_bad_planner_calls_raise_value_errors():
    p = uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]])
    with pytest.raises(uibo.ShapeError):
        p.suggest([0.5])
    with pytest.raises(uibo.InvalidInputError):
        p.suggest([NAN, 0.5])
    with pytest.raises(uibo.ShapeError):
        p.observe([0.5, 0.5, 0.5], 1.0)
    with pytest.raises(uibo.InvalidInputError):
        p.observe([0.5, 0.5], INF)
    with pytest.raises(uibo.InvalidInputError):
        p.observe([0.5, 0.5], 1.0, x_cov=[[1, 3], [3, 1]])
    assert p.n_observations == 0
    p.observe([0.5, 0.5], 1.0)
    assert p.n_observations == 1
    mean, std = p.posterior([[0.5, 0.5], [0.1, 0.9]])
    assert_finite((mean, std))
    assert np.all(std >= 0)
    with pytest.raises(uibo.ShapeError):
        p.posterior(np.zeros((2, 3)))
    with pytest.raises(uibo.ShapeError):
        p.suggest([0.5, 0.5], estimate_cov=np.eye(3))
    with pytest.raises(uibo.ShapeError):
        p.acquisition_values([0.5, 0.5], np.zeros((4, 3)))
    # ... and the planner still works.
    target = p.suggest([0.5, 0.5], estimate_cov=np.eye(2) * 1e-3).target
    assert_finite(target)
    assert np.all((0 <= target) & (target <= 1))
    assert_finite(p.acquisition_values([0.5, 0.5], np.array([[0.2, 0.2], [0.7, 0.4]])))


def test_random_garbage_never_panics():
    """Arrays of random shapes holding NaN, inf, negatives and huge values, into every entry
    point: each call either succeeds with finite results or raises an ordinary Exception."""
    rng = np.random.default_rng(0)
    specials = np.array([NAN, INF, -INF, -1.0, 0.0, 1e308, -1e308, 1e-320, 0.5])

    def garbage():
        shape = tuple(int(s) for s in rng.integers(0, 4, size=rng.integers(0, 4)))
        a = rng.normal(size=shape)
        mask = rng.uniform(size=shape) < 0.3
        a[mask] = rng.choice(specials, size=int(mask.sum()))
        return a

    gp = fitted()
    planner = uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]], method="ubo")
    planner.observe([0.2, 0.2], 1.0)
    def add_one():
        model = fitted()
        model.add(garbage(), garbage(), x_cov=garbage())
        return model  # checked below: 4 samples, finite predictions

    def observe_one():
        p = uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]])
        p.observe(garbage(), garbage(), x_cov=garbage())
        return p  # checked below: 1 observation, finite posterior

    calls = {
        "fit": lambda: uibo.GaussianProcess(garbage()).fit(garbage(), garbage(), X_cov=garbage()),
        "predict std": lambda: gp.predict(garbage(), X_cov=garbage(), return_std=True),
        "predict cov": lambda: gp.predict(garbage(), return_cov=True),
        "add": add_one,
        "expected_se_kernel": lambda: uibo.expected_se_kernel(
            garbage(), garbage(), garbage(), garbage(), garbage()
        ),
        "sigma_points": lambda: uibo.sigma_points(
            garbage(), garbage(), k=float(rng.choice(specials))
        ),
        "Planner": lambda: uibo.Planner(
            uibo.GaussianProcess(0.1), garbage(), kappa=float(rng.choice(specials))
        ),
        "suggest": lambda: planner.suggest(garbage(), estimate_cov=garbage()),
        "posterior": lambda: planner.posterior(garbage(), X_cov=garbage()),
        "acquisition_values": lambda: planner.acquisition_values(garbage(), garbage()),
        "observe": observe_one,
    }
    outcomes = {"ok": 0, "error": 0}
    for _ in range(60):
        for name, call in calls.items():
            try:
                result = call()
            except Exception:  # noqa: BLE001 - anything but a BaseException-only panic
                outcomes["error"] += 1
                continue
            # Outside the try: a failed check must fail the test, not count as an error.
            assert_finite(result, name)
            if name == "add":
                assert result.n_samples == 4
            if name == "observe":
                assert result.n_observations == 1
                mean, std = result.posterior([[0.5, 0.5]], X_cov=[[0.01, 0.01]])
                assert_finite((mean, std), name)
                assert np.all(std >= 0)
            outcomes["ok"] += 1
    assert outcomes["error"] > 0 and outcomes["ok"] > 0, outcomes


X3 = np.array([[0.1, 0.2], [0.4, 0.5], [0.8, 0.3]])
BIG = 1e308  # finite, but twice it overflows
BIG_COV = np.array([[[BIG, 0.0], [0.0, 0.01]]] * 3)


def added(x_cov):
    gp = fitted()
    gp.add([0.5, 0.5], 1.0, x_cov=x_cov)
    return gp


# Finite but extreme inputs: each call either raises an ordinary error or returns finite
# numbers (a fitted model: finite log marginal likelihood, training data and predictions at
# it; see assert_finite), never NaN or inf.
EXTREME_CASES = {
    "huge input mean": lambda: uibo.GaussianProcess(0.3).fit(
        [[BIG, 0.2], [0.4, 0.5], [0.8, 0.3]], [1.0, 0.0, 1.0]
    ),
    "huge input variances in fit": lambda: uibo.GaussianProcess(0.3).fit(
        X3, [1.0, 2.0, 3.0], X_cov=[[BIG, 0.01]] * 3
    ),
    "huge input covariance in fit": lambda: uibo.GaussianProcess(0.3).fit(
        X3, [1.0, 2.0, 3.0], X_cov=BIG_COV
    ),
    "huge input variance in add": lambda: added([BIG, 0.01]),
    "huge targets": lambda: uibo.GaussianProcess(0.3).fit(X3, [BIG, -BIG, 1.0]),
    "huge target in add": lambda: added(None).add([0.5, 0.6], 1e200),
    "huge signal_std, far apart": lambda: uibo.expected_se_kernel(
        [0, 0], None, [100, 0], None, 0.3, 1e200
    ),
    "huge signal_std, close": lambda: uibo.expected_se_kernel(
        [0, 0], None, [0.1, 0], None, 0.3, 1e200
    ),
    "huge variance in observe": lambda: (
        lambda p: (p.observe([0.5, 0.5], 1.0, x_cov=[BIG, 0.01]), p.posterior([[0.5, 0.5]]))
    )(uibo.Planner(uibo.GaussianProcess(0.1), [[0, 1], [0, 1]])),
}


@pytest.mark.parametrize("case", EXTREME_CASES, ids=list(EXTREME_CASES))
def test_extreme_finite_inputs_give_finite_results_or_raise(case):
    try:
        result = EXTREME_CASES[case]()
    except uibo.UiboError:  # a typed error naming the problem is a fine answer
        return
    assert_finite(result, case)
    if isinstance(result, uibo.GaussianProcess):
        # what it stored is what it was given
        back = pickle.loads(pickle.dumps(result))
        for a, b in zip(back.training_data(), result.training_data()):
            np.testing.assert_array_equal(a, b)


def test_bad_experiment_arguments_raise_config_or_value_errors(tmp_path):
    with pytest.raises(uibo.ConfigError, match="unknown field"):
        uibo.run_experiment("seed = 1\n[noise]\nexecution_sd = 0.1\n")
    with pytest.raises(uibo.ConfigError):
        uibo.run_experiment({"trials": "many"})
    with pytest.raises(uibo.ConfigError):
        uibo.run_experiment({"noise": {"execution_std": -1.0}}, trials=1, iterations=1)
    # A configuration file that cannot be read is an OSError subclass naming the file, as
    # open() raises (not a ConfigError: the configuration was never seen).
    with pytest.raises(FileNotFoundError, match="reading config") as missing:
        uibo.run_experiment(tmp_path / "missing.toml")
    assert missing.value.filename == str(tmp_path / "missing.toml")
    assert missing.value.errno == errno.ENOENT
    with pytest.raises(FileNotFoundError):
        uibo.run_experiment("missing.toml")
    with pytest.raises(IsADirectoryError, match="is a directory") as directory:
        uibo.run_experiment(tmp_path)
    assert directory.value.filename == str(tmp_path)
    with pytest.raises(uibo.ConfigError, match=r"trials = .*≤ 1000000"):
        uibo.run_experiment(trials=10**12)
    with pytest.raises(uibo.ConfigError):
        uibo.run_experiment(42)
    with pytest.raises(uibo.ConfigError):
        uibo.run_experiment(methods=["uibo-pi"], trials=1, iterations=1)
    with pytest.raises(uibo.InvalidInputError):
        uibo.run_experiment(trials=-1)
    with pytest.raises(uibo.InvalidInputError):
        uibo.run_experiment(trials=1, iterations=1, jobs=0)


def test_unknown_names_in_a_configuration_list_the_accepted_ones():
    with pytest.raises(uibo.ConfigError, match="learned") as bad:
        uibo.run_experiment("[planner]\nhyperparameters = \"learned\"\n", trials=1, iterations=1)
    assert "fixed" in str(bad.value) and "learnt" in str(bad.value)
    with pytest.raises(uibo.ConfigError, match="gps-denied"):
        uibo.run_experiment({"localisation": {"kind": "gps"}}, trials=1, iterations=1)
    with pytest.raises(uibo.ConfigError, match=r"methods\[1\].*uibo-pi"):
        uibo.run_experiment(methods=["bo-es", "uibo-pi"], trials=1, iterations=1)


_FULL_DISK = r"""
import resource, signal, sys
from uibo import _uibo
toml = _uibo.sweep_config(trials=1, iterations=2, methods=["uibo-ducb"])
part, mcap = _uibo.run_job(toml, "uibo-ducb", 0, False, True)
folder = _uibo._RunFolder(sys.argv[1], toml, ["csv", "mcap"])
# From here on no file may grow past 1 kB: the MCAP bytes cannot be written (EFBIG, as a full
# disk gives ENOSPC), and the error must say so, naming the file.
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (1024, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
assert len(mcap) > 1024, len(mcap)
try:
    folder.store("uibo-ducb", 0, False, part, mcap)
except OSError as e:
    print(type(e).__name__, e.errno, e.filename, "|", e)
else:
    print("stored")
"""


def test_a_write_the_file_system_refuses_is_an_oserror_with_the_errno_and_the_file(tmp_path):
    # The driver of a Ray sweep stores each task's MCAP bytes and part; a file system that
    # refuses the write (here a file-size limit in a child process) must surface as OSError,
    # not as a bare UiboError.
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-c", _FULL_DISK, str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    line = done.stdout.strip().splitlines()[-1]
    name, code, filename, message = re.match(r"(\w+) (\S+) (\S+) \| (.*)", line).groups()
    assert name == "OSError" and int(code) == errno.EFBIG, line
    assert "trial-0.mcap" in filename, line
    assert filename in message, line
    leftovers = [p for p in out.rglob("*") if ".tmp-" in p.name]
    assert not leftovers, leftovers
