"""Type stubs of the native module ``uibo._uibo`` (re-exported by ``uibo``).

They describe the runtime signatures (``python3 -m mypy.stubtest uibo._uibo`` checks them):
the classes are pyo3 classes, so they cannot be subclassed (``@final``; ``Planner`` can, for
``uibo.Planner``) and are built by ``__new__``; a default pyo3 does not expose (a Rust ``Vec::new()``) is written ``...``.
"""

from collections.abc import Callable
from os import PathLike
from typing import Any, Literal, Protocol, Sequence, TypeAlias, final, overload

from typing_extensions import Self, disjoint_base

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "__version__",
    "GaussianProcess",
    "Planner",
    "Suggestion",
    "terrain_values",
    "VibrationEstimator",
    "_replay",
    "_simulate_bag",
    "expected_se_kernel",
    "sigma_points",
    "run_experiment",
    "sweep_config",
    "run_job",
    "_RunFolder",
    "set_num_threads",
    "get_num_threads",
    "_threads_in_a_call",
    "_SUMMARY_HEADER",
    "UiboError",
    "InvalidInputError",
    "ShapeError",
    "ConfigError",
    "NumericalError",
    "NotFittedError",
]

__version__: str
_SUMMARY_HEADER: list[str]

class UiboError(Exception):
    """Base class of every error raised by uibo."""

class InvalidInputError(UiboError, ValueError):
    """A value passed to uibo is invalid (not finite, negative, not PSD, unknown name…)."""

class ShapeError(InvalidInputError):
    """An array has the wrong shape, size or dimension."""

class ConfigError(InvalidInputError):
    """An experiment configuration is invalid (unknown key, wrong type, bad value)."""

class NumericalError(UiboError, ValueError):
    """A numerical step failed although the inputs were valid."""

class NotFittedError(UiboError, ValueError, AttributeError):
    """The model has no data yet: call fit (or observe) first."""

# Stub-only aliases (absent at runtime, hence private).
_Diagonal: TypeAlias = Literal["same-input", "embedding"]
"""The diagonal convention of the expected kernel."""
_Method: TypeAlias = Literal["bo", "ubo", "uibo"]
"""A planner method."""
_Acquisition: TypeAlias = Literal["ducb", "es", "ucb", "ei"]
"""An acquisition as the planner reports it (``"lcb"`` is accepted as ``"ucb"``)."""
_Learner: TypeAlias = Literal["lbfgs", "l-bfgs", "l-bfgs-b", "cobyla"]
"""A hyperparameter optimiser (the three L-BFGS names are the same one)."""
_Config: TypeAlias = None | str | PathLike[str] | dict[str, Any]
"""An experiment configuration: ``None`` (the paper's protocol), a ``dict`` (a ``dict``
subclass, not any mapping), a TOML string (a ``str`` holding a newline or ``=``) or a path
(any other ``str``, or an ``os.PathLike``) to a TOML file."""
_Columns: TypeAlias = dict[str, NDArray[Any]]
"""Equal-length 1-D numpy arrays by column name, ready for ``pandas.DataFrame``."""

@final
class GaussianProcess:
    """GP regression on Gaussian inputs ``N(X[i], X_cov[i])`` with the expected SE kernel.

    ``lengthscale`` is one float (isotropic) or one per dimension. ``X_cov`` is ``None``
    (points), ``(n, d)`` variances or ``(n, d, d)`` covariances. Predictions are of the latent
    function (no observation noise in ``std``/``cov``).
    """

    def __new__(
        cls,
        lengthscale: float | ArrayLike,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        mean: float | Literal["optimal"] | None = 0.0,
        diagonal: _Diagonal = "same-input",
    ) -> GaussianProcess: ...
    def fit(self, X: ArrayLike, y: ArrayLike, X_cov: ArrayLike | None = None) -> GaussianProcess:
        """Fits to ``y[i]`` observed at ``N(X[i], X_cov[i])``; returns self."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        return_std: Literal[False] = False,
        return_cov: Literal[False] = False,
    ) -> NDArray[np.float64]:
        """Posterior mean ``(n,)`` at ``N(X[i], X_cov[i])``."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None,
        return_std: Literal[True],
        return_cov: Literal[False] = False,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean (n,), std (n,))``, the latent standard deviation."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        *,
        return_std: Literal[True],
        return_cov: Literal[False] = False,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean (n,), std (n,))``, the latent standard deviation."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None,
        return_std: Literal[False],
        return_cov: Literal[True],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean (n,), cov (n, n))``, the latent covariance."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        *,
        return_std: Literal[False] = False,
        return_cov: Literal[True],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean (n,), cov (n, n))``, the latent covariance."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        return_std: bool = False,
        return_cov: bool = False,
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The mean, or ``(mean, std)`` / ``(mean, cov)``; both flags raise
        :class:`InvalidInputError`."""
    def add(self, x: ArrayLike, y: float | ArrayLike, x_cov: ArrayLike | None = None) -> None:
        """Adds one observation ``y`` (a single number) at ``N(x, x_cov)`` in O(n²) (the first
        one fits); ``x_cov`` is ``None``, ``(d,)`` variances or ``(d, d)``."""
    @overload
    def log_marginal_likelihood(self, eval_gradient: Literal[False] = False) -> float:
        """The log marginal likelihood of the data."""
    @overload
    def log_marginal_likelihood(
        self, eval_gradient: Literal[True]
    ) -> tuple[float, NDArray[np.float64]]:
        """``(value, gradient)``, the gradient with respect to ``log(lengthscale…),
        log(signal_std), log(noise_std)``."""
    @overload
    def log_marginal_likelihood(
        self, eval_gradient: bool
    ) -> float | tuple[float, NDArray[np.float64]]: ...
    def optimize(
        self,
        method: _Learner = "lbfgs",
        restarts: int = 5,
        seed: int = 0,
        max_evaluations: int = 500,
        bounds: dict[str, tuple[float, float]] | None = None,
        fixed: Sequence[str] | None = None,
    ) -> GaussianProcess:
        """Learns the hyperparameters by maximising the log marginal likelihood; returns self.

        ``bounds`` maps hyperparameter names (``"lengthscale"``, ``"lengthscale[q]"``,
        ``"signal_std"``, ``"noise_std"``) to ``(lower, upper)``; ``fixed`` names those held at
        their current value.
        """
    def training_data(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(X (n, d), X_cov (n, d, d), y (n,))``."""
    def __reduce__(
        self,
    ) -> tuple[
        type[GaussianProcess],
        tuple[NDArray[np.float64], float, float, float, _Diagonal],
        tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None,
    ]:
        """Pickling: the constructor arguments, then the training data (refitted on load)."""
    def __setstate__(self, state: tuple[ArrayLike, ArrayLike, ArrayLike] | None) -> None:
        """Restores the training data saved by ``__reduce__`` (refits, so O(n³))."""
    @property
    def lengthscale(self) -> NDArray[np.float64]:
        """The lengthscales, one per dimension (one entry if isotropic and not fitted yet)."""
    @property
    def signal_std(self) -> float:
        """The signal standard deviation ``sf``."""
    @property
    def noise_std(self) -> float:
        """The observation-noise standard deviation ``sn``."""
    @property
    def mean(self) -> float:
        """The constant prior mean ``m0``; with ``mean="optimal"``, the fitted model's GLS
        estimate ``1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1`` (0 before fit)."""
    @property
    def mean_policy(self) -> Literal["fixed", "optimal"]:
        """``"fixed"`` (the prior mean is the ``mean`` given) or ``"optimal"`` (estimated at
        every fit)."""
    @property
    def diagonal(self) -> _Diagonal:
        """The diagonal convention: ``"same-input"`` or ``"embedding"``."""
    @property
    def hyperparameters(self) -> dict[str, float]:
        """Hyperparameters by name, natural units (the order of the LML gradient)."""
    @property
    def is_fitted(self) -> bool:
        """Whether the model has data."""
    @property
    def n_samples(self) -> int:
        """Number of observations (0 before fit)."""
    @property
    def n_features(self) -> int | None:
        """Input dimension (``None`` before fit)."""
    @property
    def optimization_report(self) -> dict[str, Any] | None:
        """What the last ``optimize`` achieved: ``log_marginal_likelihood``, ``params`` (by
        name), ``evaluations``, ``converged``, ``successful_starts`` (``None`` if the data or
        hyperparameters changed since)."""

def expected_se_kernel(
    mean_a: ArrayLike,
    cov_a: ArrayLike | None,
    mean_b: ArrayLike,
    cov_b: ArrayLike | None,
    lengthscale: float | ArrayLike,
    signal_std: float = 1.0,
) -> float:
    """``E[k(x_a, x_b)]`` for independent Gaussian ``x_a``, ``x_b`` and the SE kernel.

    Covariances: ``None``, ``(d,)`` variances or ``(d, d)``.
    """

def sigma_points(
    mean: ArrayLike, cov: ArrayLike, k: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unscented sigma points ``(2d+1, d)`` and weights ``(2d+1,)`` of ``N(mean, cov)``
    (``d + k > 0``)."""

class _SafetyLike(Protocol):
    """What ``Planner(safety=...)`` reads (``uibo.SafetyOptions``)."""

    @property
    def threshold(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def samples(self) -> int: ...
    @property
    def mode(self) -> str: ...
    @property
    def weight(self) -> float: ...

@final
class Suggestion:
    """What ``Planner.suggest`` returns: the target, its acquisition value and, with safety
    on, the path's risk and whether it is safe."""

    @property
    def target(self) -> NDArray[np.float64]:
        """Where to go next ``(d,)``, inside the bounds."""
    @property
    def value(self) -> float:
        """The acquisition value at the target (0 before any observation)."""
    @property
    def risk(self) -> float | None:
        """With safety on, the path's risk ``max_t m(Q_t) + β sqrt(v(Q_t))``; else ``None``."""
    @property
    def safe(self) -> bool:
        """``False`` only when safety is on and no candidate path was safe (the target is then
        the least risky candidate)."""

@disjoint_base
class Planner:
    """The ask/tell planner: ``suggest`` where to go next, ``observe`` what was felt there."""

    def __new__(
        cls,
        model: GaussianProcess,
        bounds: ArrayLike,
        *,
        method: _Method = "uibo",
        acquisition: Literal["ducb", "es", "ucb", "lcb", "ei"] = "ducb",
        kappa: float = 10.0,
        gamma: float = 1.0,
        query_cov: float | ArrayLike | None = 0.01,
        safety: _SafetyLike | None = None,
        seed: int | None = 0,
        xi: float = 0.01,
        unscented_k: float = 1.0,
        relearn_every: int | None = None,
        candidates: int | None = None,
    ) -> Self: ...
    def suggest(self, estimate: ArrayLike, estimate_cov: ArrayLike | None = None) -> Suggestion:
        """The next target from the location estimate (and its covariance, read by path-aware
        safety under UIBO), as a ``Suggestion``."""
    def observe(self, x: ArrayLike, y: float | ArrayLike, x_cov: ArrayLike | None = None) -> None:
        """Adds the observation ``y`` (a single number) felt at ``N(x, x_cov)`` (``x_cov``
        ``None``, ``(d,)`` variances or ``(d, d)``); may relearn hyperparameters (see
        ``relearn_every``)."""
    def posterior(
        self, X: ArrayLike, X_cov: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior ``(mean, std)`` (latent std) of the planner's GP at ``N(X[i], X_cov[i])``."""
    def acquisition_values(self, estimate: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
        """The acquisition ``suggest`` maximises from ``estimate``, at the rows of ``points``
        ``(m, d)``."""
    def relearn(self) -> bool:
        """Re-estimates the hyperparameters now (only with ``relearn_every`` set); returns
        whether it did."""
    @property
    def model(self) -> GaussianProcess:
        """A new ``GaussianProcess`` with the planner's current hyperparameters, fitted on its
        observations (uncertain inputs kept); changing it does not change the planner."""
    @property
    def n_observations(self) -> int:
        """Number of observations."""
    @property
    def dim(self) -> int:
        """The dimension ``d``."""
    @property
    def method(self) -> _Method:
        """``"bo"``, ``"ubo"`` or ``"uibo"``."""
    @property
    def acquisition(self) -> _Acquisition:
        """``"ducb"``, ``"es"``, ``"ucb"`` or ``"ei"``."""
    @property
    def hyperparameters(self) -> dict[str, float]:
        """The current hyperparameters by name (natural units)."""

def run_experiment(
    config: _Config = None,
    trials: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    jobs: int | None = None,
    methods: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The CLI's experiment (``uibo run``), every (method, trial) with the GIL released.

    Returns ``iterations``, ``summary`` and ``trials`` (each a dict of equal-length numpy
    arrays) and ``config`` (the resolved TOML). ``jobs`` is the number of threads (``None``:
    one per core); ``None`` leaves a configuration value as it is.
    """

def terrain_values(config: _Config, trial: int, points: ArrayLike) -> NDArray[np.float64]:
    """The true vibration ``f(x)`` of trial ``trial``'s terrain (regenerated from the
    configuration and its seed, as ``uibo plot`` does) at the rows of ``points`` ``(m, d)``."""

# The native half of uibo.field (python/uibo/field.py documents the arguments).

def _replay(
    bag: str | PathLike[str],
    imu_topic: str,
    pose_topic: str,
    *,
    pose_type: str = "odometry",
    validation: str | PathLike[str] | None = None,
    out: str | PathLike[str] | None = None,
    skip_bad: bool = False,
    window: int | None = None,
    rate_hz: float = 2.0,
    min_speed: float = 0.4,
    max_speed: float = 0.7,
    gravity: float = 9.80665,
    grid: int | None = None,
    learn_max: int | None = None,
    restarts: int | None = None,
    progress: Callable[[str], object] | None = None,
) -> dict[str, Any]: ...
def _simulate_bag(
    out: str | PathLike[str],
    *,
    config: _Config = None,
    lanes: int | None = None,
    single_pass: bool = False,
    trial: int | None = None,
    validation: str | PathLike[str] | None = None,
) -> dict[str, Any]: ...
@final
class VibrationEstimator:
    """The streaming vibration estimator of the field pipeline: RMS of ``accel_z - gravity``
    over the last ``window`` IMU samples, posted at most every ``1 / rate_hz`` seconds while
    the speed is in ``[min_speed, max_speed]``."""

    def __new__(
        cls,
        window: int | None = 100,
        rate_hz: float = 2.0,
        min_speed: float = 0.4,
        max_speed: float = 0.7,
        gravity: float = 9.80665,
    ) -> VibrationEstimator: ...
    def push(self, t: float, accel_z: float, speed: float) -> float | None:
        """Feeds one IMU sample (time ``t`` in s, vertical acceleration ``accel_z`` in m/s² with
        gravity, current ``speed`` in m/s); returns the estimate when one is posted, else
        ``None``."""
    def push_many(
        self, t: ArrayLike, accel_z: ArrayLike, speed: float | ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Feeds samples in order (``speed`` one number or one per sample); returns the times
        and values of the estimates posted, as two arrays. All samples are checked first: on an
        error the estimator is unchanged."""
    def reset(self) -> None:
        """Forgets the samples and the last posting time."""
    @property
    def window(self) -> int:
        """IMU samples in the window."""
    @property
    def rate_hz(self) -> float:
        """Posting rate (Hz)."""
    @property
    def min_speed(self) -> float:
        """Lowest speed at which estimates are posted (m/s)."""
    @property
    def max_speed(self) -> float:
        """Highest speed at which estimates are posted (m/s)."""
    @property
    def gravity(self) -> float:
        """Gravity subtracted from the vertical acceleration (m/s²)."""

# The native half of uibo.distributed (not public API).

def sweep_config(
    config: _Config = None,
    trials: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    methods: Sequence[str] | None = None,
    overrides: Sequence[tuple[str, str]] = ...,
) -> str:
    """The resolved configuration TOML, as ``uibo run`` writes ``config.toml``.

    Precedence: defaults < ``config`` < ``overrides`` ((dotted key, JSON value) pairs, in
    order; none by default) < ``trials``, ``iterations``, ``seed``, ``methods``.
    """

def run_job(
    config_toml: str, method: str, trial: int, hidden: bool, mcap: bool
) -> tuple[str, bytes | None]:
    """Runs one (method, trial) job: its part (JSON) and, with ``mcap`` (and a visible job),
    its MCAP bytes."""

@final
class _RunFolder:
    """A results folder laid out as ``uibo run`` does."""

    def __new__(
        cls,
        out: str | PathLike[str],
        config_toml: str,
        formats: Sequence[str] = ...,
        resume: bool = False,
    ) -> _RunFolder:
        """Prepares ``out`` for the configuration ``config_toml`` (see ``uibo run --resume``);
        ``formats`` holds ``"csv"`` and/or ``"mcap"`` (default ``["csv"]``)."""
    @property
    def config_toml(self) -> str:
        """The resolved configuration as written to ``config.toml``."""
    @property
    def writes_mcap(self) -> bool:
        """Whether MCAP files are written."""
    def pending(self) -> list[tuple[str, int, bool]]:
        """The jobs still to run, as ``(method, trial, hidden)`` in output order."""
    def store(
        self, method: str, trial: int, hidden: bool, part: str, mcap: bytes | None = None
    ) -> None:
        """Stores one job's result (from :func:`run_job`) atomically: MCAP bytes first, then
        the part."""
    def finish(self) -> _Columns:
        """Writes ``iterations.csv`` and ``summary.csv`` from the stored parts and returns the
        summary columns (as ``run_experiment(...)["summary"]``)."""

def set_num_threads(n: int | None = None) -> None:
    """Sets the number of threads of uibo's parallel work (``None`` or 0: one per core).
    Results do not depend on it."""

def get_num_threads() -> int:
    """The number of threads uibo's parallel work uses now."""

def _threads_in_a_call() -> int:
    """The number of threads a call of this module sees inside its work (for the tests)."""
