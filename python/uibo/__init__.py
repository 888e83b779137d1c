"""uibo: Bayesian optimisation under localisation uncertainty (Oliveira et al., ISRR 2017).

A Gaussian process over Gaussian (uncertain) inputs with the expected squared-exponential
kernel, the unscented sigma points, the ask/tell planner (BO, UBO, UIBO with DUCB, ES, UCB, EI)
and the paper's simulated experiments. numpy arrays in and out; the numerical work runs in Rust
(``uibo._uibo``) with the GIL released.

>>> import numpy as np, uibo
>>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
>>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0)
>>> gp = gp.fit(X, [3.2, 2.5, 3.9], X_cov=np.full((3, 2), 0.07**2))
>>> mean, std = gp.predict([[0.5, 0.5]], return_std=True)

:class:`Planner` takes a :class:`GaussianProcess` and the search box; ``suggest`` returns a
:class:`Suggestion` (target, acquisition value, path risk, safe), with path-aware safety set by
:class:`SafetyOptions`.

``uibo.sklearn.UncertainGaussianProcessRegressor`` wraps the GP as a scikit-learn estimator
(scikit-learn is an optional dependency).

:mod:`uibo.field` is the field pipeline of the paper's robot experiment: ``replay`` of a ROS 2
bag into observations, maps and models, the streaming ``VibrationEstimator``, ``simulate_bag``.

:mod:`uibo.plot` draws the paper's Figure 3 (matplotlib, an optional dependency) from a results
folder or a :func:`run_experiment` result.

:func:`read_results` reads a results folder of ``uibo run`` back (configuration, summary and
iterations as pandas DataFrames or numpy columns).

:func:`set_num_threads` / :func:`get_num_threads` set the threads of uibo's parallel work (also
through ``threadpoolctl.threadpool_limits``, user API ``"uibo"``); results do not depend on them.

Errors derive from :class:`UiboError`; bad shapes and values raise :class:`InvalidInputError`
(a :class:`ValueError`) and its subclasses :class:`ShapeError` and :class:`ConfigError`.
"""

from ._uibo import (
    ConfigError,
    GaussianProcess,
    InvalidInputError,
    NotFittedError,
    NumericalError,
    ShapeError,
    SparseGaussianProcess,
    UiboError,
    __version__,
    expected_se_kernel,
    get_num_threads,
    run_experiment,
    set_num_threads,
    sigma_points,
    terrain_values,
)
from . import field, plot
from .planner import Planner, SafetyOptions, Suggestion
from .results import Results, read_results

__all__ = [
    "ConfigError",
    "GaussianProcess",
    "InvalidInputError",
    "NotFittedError",
    "NumericalError",
    "Planner",
    "Results",
    "SafetyOptions",
    "ShapeError",
    "SparseGaussianProcess",
    "Suggestion",
    "UiboError",
    "__version__",
    "expected_se_kernel",
    "field",
    "get_num_threads",
    "plot",
    "read_results",
    "run_experiment",
    "set_num_threads",
    "sigma_points",
    "terrain_values",
]


def _register_with_threadpoolctl() -> None:
    """Lets ``threadpoolctl.threadpool_limits`` limit uibo's threads like BLAS's (user API
    ``"uibo"``); nothing happens without threadpoolctl."""
    try:
        import threadpoolctl  # type: ignore[import-untyped, import-not-found, unused-ignore]
    except ImportError:
        return
    register = getattr(threadpoolctl, "register", None)
    if register is None:  # threadpoolctl < 3.5
        return

    from . import _uibo

    class _UiboController(threadpoolctl.LibController):  # type: ignore[misc, unused-ignore]
        user_api = "uibo"
        internal_api = "uibo"
        filename_prefixes = ("_uibo",)

        def get_num_threads(self) -> int:
            return _uibo.get_num_threads()

        def set_num_threads(self, num_threads: int) -> None:
            _uibo.set_num_threads(num_threads)

        def get_version(self) -> str:
            return _uibo.__version__

    register(_UiboController)


_register_with_threadpoolctl()
