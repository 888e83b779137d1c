"""The ask/tell planner: :class:`Planner`, :class:`Suggestion` and :class:`SafetyOptions`.

>>> import numpy as np, uibo
>>> gp = uibo.GaussianProcess(lengthscale=0.1, noise_std=0.1, mean=3.0)
>>> planner = uibo.Planner(gp, bounds=[[0.0, 1.0], [0.0, 1.0]], seed=0)
>>> s = planner.suggest([0.5, 0.5])        # no data yet: observe where you are
>>> planner.observe(s.target, 3.2, x_cov=[0.07**2, 0.07**2])
>>> s = planner.suggest([0.5, 0.5])
>>> bool(s.safe), s.risk is None
(True, True)
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _uibo
from ._uibo import GaussianProcess, Suggestion

__all__ = ["Planner", "SafetyOptions", "Suggestion"]


@dataclass(frozen=True)
class SafetyOptions:
    """Path-aware safety: the robot feels vibration along the whole straight path to a target.

    The path from the estimate ``e`` to a target ``x`` is sampled at ``p_t = e + t (x - e)``,
    ``t = 1/S, …, 1``. At each sample the upper confidence bound of the cost is
    ``u_t = m(Q_t) + beta * sqrt(v(Q_t))``, where ``Q_t`` is the point ``p_t`` (BO, UBO) or,
    under UIBO, ``N(p_t, (1-t) Σ_e + t Σ_x)`` (``Σ_e`` the estimate's covariance given to
    :meth:`Planner.suggest`, ``Σ_x`` the query covariance). The path's risk is ``max_t u_t``;
    it is safe when the risk is at most ``threshold``.

    Parameters
    ----------
    threshold : float
        The threshold ``τ`` on the upper bound of the cost along the path.
    beta : float, default=2.0
        Confidence multiplier ``β ≥ 0``.
    samples : int, default=16
        Number of path samples ``S ≥ 1``.
    mode : {"forbid", "penalty"}, default="forbid"
        ``"forbid"``: an unsafe target is never returned while a safe candidate exists (when
        none is, the least risky candidate is returned with ``safe=False``). ``"penalty"``:
        targets are scored down by ``weight * mean_t max(0, u_t - τ)²``.
    weight : float, default=1.0
        The penalty weight ``w ≥ 0`` (``mode="penalty"`` only; ``0`` reports the risk of the
        plain acquisition optimum without changing it).

    See Also
    --------
    Planner : Takes these as ``safety=``.

    Examples
    --------
    >>> uibo.SafetyOptions(threshold=4.0)                     # doctest: +SKIP
    SafetyOptions(threshold=4.0, beta=2.0, samples=16, mode='forbid', weight=1.0)
    """

    threshold: float
    beta: float = 2.0
    samples: int = 16
    mode: Literal["forbid", "penalty"] = "forbid"
    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in ("forbid", "penalty"):
            raise _uibo.InvalidInputError(
                f'SafetyOptions.mode must be "forbid" or "penalty", got {self.mode!r}'
            )


# The positional order of the constructor before the model became its first argument.
_LEGACY_ORDER = (
    "method",
    "acquisition",
    "kappa",
    "gamma",
    "query_std",
    "lengthscale",
    "signal_std",
    "noise_std",
    "mean",
    "seed",
)
_LEGACY_MODEL = ("lengthscale", "signal_std", "noise_std", "mean", "diagonal")


class Planner(_uibo.Planner):
    """Bayesian optimisation under localisation uncertainty, one step at a time (ask/tell).

    ``suggest`` returns where to go next from the current location estimate; ``observe`` adds
    what was felt at the (uncertain) place the robot reached. The GP over Gaussian inputs, the
    acquisition (DUCB on the query distribution ``N(x, Σ_x)`` for UIBO, on its sigma points for
    UBO, on points for BO) and its optimiser run in Rust with the GIL released.

    Parameters
    ----------
    model : GaussianProcess
        The prior: its kernel hyperparameters, noise, mean (``mean="optimal"`` included) and
        diagonal convention. The model is copied: when it is fitted, its training data become
        the planner's first observations; later changes to ``model`` do not reach the planner
        (and :attr:`model` returns a new copy of the planner's state).
    bounds : array-like of shape (d, 2)
        Lower and upper bound of each coordinate of the search box.
    method : {"uibo", "ubo", "bo"}, default="uibo"
        How a target becomes a GP query: the distribution ``N(x, Σ_x)`` (UIBO, the paper's
        method), its unscented sigma points (UBO) or the point ``x`` (standard BO).
    acquisition : {"ducb", "es", "ucb", "lcb", "ei"}, default="ducb"
        DUCB ``-m + κ sqrt(v) - γ ||x - x̂||`` (the paper's), ES (pure variance), UCB/LCB, EI.
    kappa : float, default=10.0
        Exploration weight ``κ``.
    gamma : float, default=1.0
        Distance weight ``γ`` of DUCB.
    query_cov : float or array-like of shape (d,) or (d, d), default=0.01
        The query covariance ``Σ_x`` (a number is an isotropic variance).
    safety : SafetyOptions or None, default=None
        Path-aware safety (off when ``None``).
    seed : int, default=0
        Seed of the acquisition optimiser's random starts (results are bitwise reproducible
        and do not depend on the number of threads).
    xi : float, default=0.01
        EI's margin ``ξ``.
    unscented_k : float, default=1.0
        The unscented transform's ``k`` (``d + k > 0``).
    relearn_every : int or None, default=None
        Relearn the hyperparameters (maximum marginal likelihood) after every this many
        observations; ``None`` keeps the model's.
    candidates : int or None, default=None
        Candidates of the acquisition scan (``None``: the library default).
    arrival : callable or None, default=None
        The localisation the robot will have on arrival (beyond the paper): called as
        ``arrival(estimate, estimate_cov, target)`` with arrays of shapes ``(d,)``, ``(d, d)``
        and ``(d,)``, it returns the covariance ``(d, d)`` of the position an observation at
        ``target`` will be recorded with, or a pair ``(query_cov, estimate_cov)``: the spread of
        the recorded position around the target (the query distribution of UIBO, the sigma
        points of UBO) and the input covariance the GP will store. ``None`` uses ``query_cov``
        everywhere. An exception raised by it is raised by the call that met it.
    information : {"variance", "reduction"}, default="variance"
        What the acquisition reads as the value of observing at a target: the posterior
        variance there (the paper's), or ``σf² ρ(x)``, the relative reduction of the posterior
        variance over ``reference_points`` points covering the box that the observation (with
        its stored input covariance) would bring.
    reference_points : int, default=256
        The size of the reference set of ``information="reduction"``.
    sparse_above : int or None, default=10000
        Above this many observations the planner replaces its exact GP by a sparse GP over
        Gaussian inputs on a grid over the box (every 0.6 lengthscales, at most 2,048 points),
        which adds an observation in microseconds instead of ``O(n²)``; ``None`` keeps the
        exact GP. See :attr:`sparse_model`.

    Attributes
    ----------
    model : GaussianProcess
        A new model with the planner's current hyperparameters, fitted on its observations.
    n_observations : int
        Number of observations so far.
    dim : int
        The dimension ``d``.
    hyperparameters : dict of str to float
        The current hyperparameters by name (natural units).
    sparse_model : SparseGaussianProcess or None
        A copy of the sparse GP the planner reads above ``sparse_above`` observations, else
        ``None``.

    See Also
    --------
    GaussianProcess : The model.
    SafetyOptions : Path-aware safety.
    Suggestion : What ``suggest`` returns.

    Notes
    -----
    The old signature ``Planner(bounds, method, acquisition, kappa, gamma, query_std,
    lengthscale, signal_std, noise_std, mean, seed, *, diagonal=...)`` still works for one
    release with a :class:`DeprecationWarning`; such a planner's ``suggest`` returns the target
    array, as before.

    Examples
    --------
    >>> import numpy as np, uibo
    >>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0)
    >>> planner = uibo.Planner(gp, [[0, 1], [0, 1]], safety=uibo.SafetyOptions(threshold=5.0))
    >>> s = planner.suggest([0.5, 0.5])
    >>> planner.observe(s.target, 3.1, x_cov=[0.005, 0.005])
    >>> planner.suggest([0.5, 0.5], estimate_cov=[0.005, 0.005])       # doctest: +SKIP
    Suggestion(target=[0.41, 0.63], value=3.9, risk=4.2, safe=True)
    """

    _legacy: bool

    def __new__(cls, *args: Any, **kwargs: Any) -> Planner:
        # The old form is `Planner(bounds, ...)`: no model, bounds first (or by keyword alone).
        legacy = "model" not in kwargs and (
            (bool(args) and not isinstance(args[0], GaussianProcess) and "bounds" not in kwargs)
            or (not args and "bounds" in kwargs)
        )
        if legacy:
            return cls._from_legacy(*args, **kwargs)
        self = super().__new__(cls, *args, **kwargs)
        self._legacy = False
        return self

    @classmethod
    def _from_legacy(cls, *args: Any, **kwargs: Any) -> Planner:
        """The constructor before the model came first (deprecated)."""
        warnings.warn(
            "Planner(bounds, method, ..., lengthscale=, signal_std=, noise_std=, mean=) is "
            "deprecated: pass the model first, Planner(GaussianProcess(...), bounds, *, "
            "method=..., ...); suggest() then returns a Suggestion",
            DeprecationWarning,
            stacklevel=3,
        )
        if args:
            bounds, rest = args[0], args[1:]
        else:
            bounds, rest = kwargs.pop("bounds"), ()
        if len(rest) > len(_LEGACY_ORDER):
            raise TypeError(
                f"Planner() takes at most {len(_LEGACY_ORDER) + 1} positional arguments "
                f"in its old form, got {len(args)}"
            )
        for name, value in zip(_LEGACY_ORDER, rest):
            if name in kwargs:
                raise TypeError(f"Planner() got multiple values for argument {name!r}")
            kwargs[name] = value
        model_args = {k: kwargs.pop(k) for k in _LEGACY_MODEL if k in kwargs}
        model_args.setdefault("lengthscale", 0.1)
        query_std = kwargs.pop("query_std", 0.1)
        if query_std is not None:
            kwargs["query_cov"] = float(query_std) ** 2
        model = GaussianProcess(**model_args)
        self = super().__new__(cls, model, bounds, **kwargs)
        self._legacy = True
        return self

    def suggest(  # type: ignore[override]
        self, estimate: ArrayLike, estimate_cov: ArrayLike | None = None
    ) -> Suggestion | NDArray[np.float64]:
        """The next target from the current location estimate.

        Parameters
        ----------
        estimate : array-like of shape (d,)
            The location estimate ``x̂`` (the origin of DUCB's distance and of the safety
            path); clamped into the bounds.
        estimate_cov : array-like of shape (d,) or (d, d), optional
            Its covariance ``Σ_e``; path-aware safety under UIBO and an ``arrival`` model read it.

        Returns
        -------
        Suggestion
            ``target`` (inside the bounds), acquisition ``value``, path ``risk`` (with safety,
            else ``None``) and ``safe``. Before any observation the target is the estimate.
            A planner built with the deprecated signature returns ``target`` alone.
        """
        s = super().suggest(estimate, estimate_cov)
        return s.target if self._legacy else s


# help() and inspect show the current signature (the old one is accepted by __new__ only).
Planner.__signature__ = inspect.signature(_uibo.Planner)  # type: ignore[attr-defined]
