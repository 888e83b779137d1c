"""Type stubs of the native module ``uibo._uibo`` (re-exported by ``uibo``)."""

from os import PathLike
from typing import Any, Literal, Mapping, Sequence, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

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

Diagonal = Literal["same-input", "embedding"]

class GaussianProcess:
    """GP regression on Gaussian inputs ``N(X[i], X_cov[i])`` with the expected SE kernel.

    ``lengthscale`` is one float (isotropic) or one per dimension. ``X_cov`` is ``None``
    (points), ``(n, d)`` variances or ``(n, d, d)`` covariances. Predictions are of the latent
    function (no observation noise in ``std``/``cov``).
    """

    def __init__(
        self,
        lengthscale: float | ArrayLike,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        mean: float = 0.0,
        diagonal: Diagonal = "same-input",
    ) -> None: ...
    def fit(self, X: ArrayLike, y: ArrayLike, X_cov: ArrayLike | None = None) -> GaussianProcess:
        """Fits to ``y[i]`` observed at ``N(X[i], X_cov[i])``; returns self."""
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        return_std: Literal[False] = False,
        return_cov: Literal[False] = False,
    ) -> NDArray[np.float64]: ...
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        return_std: bool = False,
        return_cov: bool = False,
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def add(self, x: ArrayLike, y: float, x_cov: ArrayLike | None = None) -> None:
        """Adds one observation in O(n²) (the first one fits)."""
    @overload
    def log_marginal_likelihood(self, eval_gradient: Literal[False] = False) -> float: ...
    @overload
    def log_marginal_likelihood(
        self, eval_gradient: Literal[True]
    ) -> tuple[float, NDArray[np.float64]]: ...
    def optimize(
        self,
        method: Literal["lbfgs", "cobyla"] = "lbfgs",
        restarts: int = 5,
        seed: int = 0,
        max_evaluations: int = 500,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        fixed: Sequence[str] | None = None,
    ) -> GaussianProcess:
        """Learns the hyperparameters by maximising the log marginal likelihood; returns self."""
    def training_data(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(X (n, d), X_cov (n, d, d), y (n,))``."""
    @property
    def lengthscale(self) -> NDArray[np.float64]: ...
    @property
    def signal_std(self) -> float: ...
    @property
    def noise_std(self) -> float: ...
    @property
    def mean(self) -> float: ...
    @property
    def diagonal(self) -> Diagonal: ...
    @property
    def hyperparameters(self) -> dict[str, float]: ...
    @property
    def is_fitted(self) -> bool: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def n_features(self) -> int | None: ...
    @property
    def optimization_report(self) -> dict[str, Any] | None: ...

def expected_se_kernel(
    mean_a: ArrayLike,
    cov_a: ArrayLike | None,
    mean_b: ArrayLike,
    cov_b: ArrayLike | None,
    lengthscale: float | ArrayLike,
    signal_std: float = 1.0,
) -> float:
    """``E[k(x_a, x_b)]`` for independent Gaussian ``x_a``, ``x_b`` and the SE kernel."""

def sigma_points(
    mean: ArrayLike, cov: ArrayLike, k: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unscented sigma points ``(2d+1, d)`` and weights ``(2d+1,)`` of ``N(mean, cov)``."""

class Planner:
    """The ask/tell planner (BO, UBO, UIBO × DUCB, ES, UCB, EI)."""

    def __init__(
        self,
        bounds: ArrayLike,
        method: Literal["bo", "ubo", "uibo"] = "uibo",
        acquisition: Literal["ducb", "es", "ucb", "lcb", "ei"] = "ducb",
        kappa: float = 10.0,
        gamma: float = 1.0,
        query_std: float = 0.1,
        lengthscale: float | ArrayLike = 0.1,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        mean: float = 0.0,
        seed: int = 0,
        *,
        xi: float = 0.01,
        unscented_k: float = 1.0,
        diagonal: Diagonal = "same-input",
        relearn_every: int | None = None,
        candidates: int | None = None,
    ) -> None: ...
    def suggest(
        self, estimate: ArrayLike, estimate_cov: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """The next target ``(d,)`` from the current location estimate."""
    def observe(self, x: ArrayLike, y: float, x_cov: ArrayLike | None = None) -> None:
        """Adds the observation ``y`` at ``N(x, x_cov)``."""
    def posterior(
        self, X: ArrayLike, X_cov: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior ``(mean, std)`` of the planner's GP."""
    def acquisition_values(self, estimate: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
        """The acquisition ``suggest`` maximises, at the rows of ``points``."""
    def relearn(self) -> bool:
        """Re-estimates the hyperparameters now; returns whether it did."""
    @property
    def n_observations(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def method(self) -> str: ...
    @property
    def acquisition(self) -> str: ...
    @property
    def hyperparameters(self) -> dict[str, float]: ...

def run_experiment(
    config: None | str | PathLike[str] | Mapping[str, Any] = None,
    trials: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    jobs: int | None = None,
    methods: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The CLI's experiment; returns ``iterations``, ``summary``, ``trials`` (dicts of numpy
    arrays) and ``config`` (the resolved TOML)."""

# The native half of uibo.distributed (not public API).

def sweep_config(
    config: None | str | PathLike[str] | Mapping[str, Any] = None,
    trials: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    methods: Sequence[str] | None = None,
    overrides: Sequence[tuple[str, str]] = (),
) -> str:
    """The resolved configuration TOML; overrides are (dotted key, JSON value) pairs."""

def run_job(
    config_toml: str, method: str, trial: int, hidden: bool, mcap: bool
) -> tuple[str, bytes | None]:
    """Runs one (method, trial) job: its part (JSON) and its MCAP bytes."""

class _RunFolder:
    """A results folder laid out as ``uibo run`` does."""

    def __init__(
        self, out: str, config_toml: str, formats: Sequence[str] = ("csv",), resume: bool = False
    ) -> None: ...
    @property
    def config_toml(self) -> str: ...
    @property
    def writes_mcap(self) -> bool: ...
    def pending(self) -> list[tuple[str, int, bool]]: ...
    def store(
        self, method: str, trial: int, hidden: bool, part: str, mcap: bytes | None = None
    ) -> None: ...
    def finish(self) -> dict[str, Any]: ...
