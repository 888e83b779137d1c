"""Type stubs of the native module ``uibo._uibo`` (re-exported by ``uibo``).

They describe the runtime signatures (``python3 -m mypy.stubtest uibo._uibo`` checks them):
the classes are pyo3 classes, so they cannot be subclassed (``@final``; ``Planner`` can, for
``uibo.Planner``) and are built by ``__new__``; a default pyo3 does not expose (a Rust ``Vec::new()``) is written ``...``.

The docstrings of the public objects are the module's, which are the Rust doc comments of
``crates/uibo-py/src`` (numpydoc); editors show these copies, and
``python/tests/test_docstrings.py`` keeps them equal (an overloaded method carries its
docstring on the first overload).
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
    "SparseGaussianProcess",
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
    """Base class of every error raised by uibo.

    Catch it to handle any failure of uibo's own. Each subclass also derives from the builtin
    exception a caller would expect (:class:`ValueError`, and :class:`AttributeError` for
    :class:`NotFittedError`). A failing file-system operation raises the :class:`OSError` subclass
    of its errno (``FileNotFoundError``, ``PermissionError``, ...) with the path as ``filename``.

    See Also
    --------
    InvalidInputError : A value passed to uibo is invalid.
    NumericalError : A numerical step failed.
    NotFittedError : A model was used before it had data.

    Examples
    --------
    >>> import uibo
    >>> try:
    ...     uibo.GaussianProcess(lengthscale=-1.0)
    ... except uibo.UiboError as err:
    ...     print(type(err).__name__)
    InvalidInputError
    """

class InvalidInputError(UiboError, ValueError):
    """A value passed to uibo is invalid.

    Not finite, negative, out of range, not positive semi-definite, an unknown name... The message
    names the argument (and the index) at fault. It is also a :class:`ValueError`.

    See Also
    --------
    ShapeError : An array has the wrong shape.
    ConfigError : An experiment configuration is invalid.

    Examples
    --------
    >>> import uibo
    >>> try:
    ...     uibo.GaussianProcess(lengthscale=0.1, diagonal="diag")
    ... except ValueError as err:
    ...     print(err)
    unknown diagonal convention "diag"; expected one of same-input, embedding
    """

class ShapeError(InvalidInputError):
    """An array has the wrong shape, size or dimension.

    A subclass of :class:`InvalidInputError` (so also a :class:`ValueError`).

    See Also
    --------
    InvalidInputError : The parent class.

    Examples
    --------
    >>> import uibo
    >>> try:
    ...     uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.3, 0.4]], [1.0])
    ... except uibo.ShapeError as err:
    ...     print(err)
    dimension mismatch in number of targets: expected 2, got 1
    """

class ConfigError(InvalidInputError):
    """An experiment configuration is invalid.

    An unknown key, a value of the wrong type or out of range, an unknown method; the message names
    the dotted key. A subclass of :class:`InvalidInputError` (so also a :class:`ValueError`).

    See Also
    --------
    run_experiment : Reads configurations.
    InvalidInputError : The parent class.

    Examples
    --------
    >>> import uibo
    >>> try:
    ...     uibo.run_experiment({"trails": 3})
    ... except uibo.ConfigError as err:
    ...     print(type(err).__name__)
    ConfigError
    """

class NumericalError(UiboError, ValueError):
    """A numerical step failed although the inputs were valid.

    For example a Gram matrix that stays indefinite with the largest jitter. Like numpy's
    ``LinAlgError`` it is a :class:`ValueError`.

    See Also
    --------
    UiboError : The base class.

    Examples
    --------
    >>> import uibo
    >>> issubclass(uibo.NumericalError, ValueError)
    True
    """

class NotFittedError(UiboError, ValueError, AttributeError):
    """The model has no data yet: call fit (or observe) first.

    Raised by :meth:`GaussianProcess.predict` and the other methods that need data, and by
    :meth:`Planner.posterior` before any observation. Like scikit-learn's ``NotFittedError`` it is
    a :class:`ValueError` and an :class:`AttributeError`.

    See Also
    --------
    GaussianProcess.fit : Gives a model its data.

    Examples
    --------
    >>> import uibo
    >>> try:
    ...     uibo.GaussianProcess(lengthscale=0.1).predict([[0.5, 0.5]])
    ... except uibo.NotFittedError as err:
    ...     print(err)
    this GaussianProcess has no data yet: call fit first
    """

# Stub-only aliases (absent at runtime, hence private).
_Diagonal: TypeAlias = Literal["same-input", "embedding"]
"""The diagonal convention of the expected kernel."""
_Method: TypeAlias = Literal["bo", "ubo", "uibo"]
"""A planner method."""
_ArrivalModel: TypeAlias = Callable[
    [NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    ArrayLike | tuple[ArrayLike, ArrayLike],
]
"""An arrival model: ``(estimate, estimate_cov, target) -> cov`` or ``(query_cov, estimate_cov)``."""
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
    """Gaussian-process regression on Gaussian (uncertain) inputs with the expected SE kernel.

    Each training input is a distribution ``N(X[i], X_cov[i])``, a location known only up to its
    localisation covariance, and the kernel between two inputs is the squared-exponential kernel
    averaged over both locations, in closed form. With ``X_cov=None`` every input is a point and
    the model is an ordinary GP with the SE kernel. Predictions are of the latent function: the
    ``std`` and ``cov`` of :meth:`predict` exclude the observation noise. The numerical work runs
    in Rust with the GIL released.

    Parameters
    ----------
    lengthscale : float or array-like of shape (d,)
        The SE lengthscale ``l``: one float is isotropic (in whatever dimension ``X`` has), an
        array holds one lengthscale per input dimension.
    signal_std : float, default=1.0
        Signal standard deviation ``sf`` (the prior variance of the function is ``sf²``).
    noise_std : float, default=0.1
        Observation-noise standard deviation ``sn``.
    mean : float or "optimal", default=0.0
        The constant prior mean ``m0``; ``"optimal"`` estimates it at every fit by generalised
        least squares (see :attr:`mean`).
    diagonal : {"same-input", "embedding"}, default="same-input"
        The kernel between an input and itself (the diagonal of the Gram matrix, the prior
        variance at a query): ``sf²`` (``"same-input"``, the paper's convention) or the pair
        formula at zero distance, ``sf² |I + 2 Λ⁻¹ Σ|^(-1/2)`` (``"embedding"``, the kernel mean
        embedding).

    Attributes
    ----------
    lengthscale : ndarray of shape (d,)
        The lengthscales (the learnt ones after :meth:`optimize`).
    signal_std, noise_std : float
        The signal and noise standard deviations.
    mean : float
        The prior mean (the fitted estimate with ``mean="optimal"``).
    hyperparameters : dict of str to float
        The hyperparameters by name, in natural units.
    n_samples : int
        Number of observations.
    n_features : int or None
        Input dimension (``None`` before fit).
    optimization_report : dict or None
        What the last :meth:`optimize` achieved.

    Raises
    ------
    InvalidInputError
        A hyperparameter is not finite and positive, ``mean`` is neither a number nor
        ``"optimal"``, or ``diagonal`` is unknown.

    See Also
    --------
    expected_se_kernel : One off-diagonal entry of the Gram matrix.
    Planner : Bayesian optimisation with this model.
    uibo.sklearn.UncertainGaussianProcessRegressor : This model as a scikit-learn estimator.

    Notes
    -----
    With ``Λ = diag(l_1², …, l_d²)`` the SE kernel is
    ``k(x, x') = sf² exp(-½ (x - x')ᵀ Λ⁻¹ (x - x'))``. Its expectation over two independent
    inputs ``x_a ~ N(μa, Σa)`` and ``x_b ~ N(μb, Σb)`` (Girard 2004) is

    ``E[k(x_a, x_b)] = sf² |I + Λ⁻¹(Σa+Σb)|^(-1/2) exp(-½ (μa-μb)ᵀ (Λ+Σa+Σb)⁻¹ (μa-μb))``

    the Gram entry of two different observations, even with equal means and covariances. An
    observation paired with itself takes the ``diagonal`` convention instead: with
    ``"same-input"`` the Gram matrix has ``sf² (1 - |I + 2 Λ⁻¹ Σ_i|^(-1/2)) ≥ 0`` more on its
    diagonal than the pair formula gives, so an uncertain location acts as extra noise on its
    own observation. ``docs/method.md`` (§1, §2) derives the formulas and names their tests.

    Examples
    --------
    >>> import numpy as np, uibo
    >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
    >>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0)
    >>> gp = gp.fit(X, [3.2, 2.5, 3.9], X_cov=np.full((3, 2), 0.07**2))
    >>> mean, std = gp.predict([[0.5, 0.5]], return_std=True)
    >>> mean.shape, std.shape
    ((1,), (1,))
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
        """Fits the model to ``y[i]`` observed at the uncertain inputs ``N(X[i], X_cov[i])``.

        Any previous data are replaced; the hyperparameters are kept (see :meth:`optimize` to learn
        them).

        Parameters
        ----------
        X : array-like of shape (n, d)
            Means of the training inputs.
        y : array-like of shape (n,)
            Observed targets.
        X_cov : array-like of shape (n, d) or (n, d, d), default=None
            Covariances of the inputs: ``None`` (points), variances per dimension ``(n, d)`` or full
            covariance matrices ``(n, d, d)``, each symmetric positive semi-definite.

        Returns
        -------
        self : GaussianProcess
            The fitted model (this object).

        Raises
        ------
        ShapeError
            ``X``, ``y``, ``X_cov`` and the lengthscales do not agree in shape.
        InvalidInputError
            A value is not finite, or a covariance is not symmetric positive semi-definite.
        NumericalError
            The Gram matrix stays indefinite with the largest jitter.

        See Also
        --------
        GaussianProcess.add : Adds one observation in O(n²).
        GaussianProcess.optimize : Learns the hyperparameters.

        Notes
        -----
        The Gram matrix ``K_y = K + sn² I``, with ``K_ij`` the expected SE kernel between inputs
        ``i`` and ``j`` (the diagonal as ``diagonal`` says), is factorised by Cholesky in O(n³). If
        it is not numerically positive definite, the jitters ``1e-10``, ``1e-8``, ``1e-6`` and
        ``1e-4`` times ``sf²`` are tried on its diagonal, in this order. With ``mean="optimal"`` the
        prior mean becomes ``m0 = 1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1``.

        Examples
        --------
        >>> import numpy as np, uibo
        >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
        >>> gp = uibo.GaussianProcess(lengthscale=0.1)
        >>> gp = gp.fit(X, [3.2, 2.5, 3.9], X_cov=[[0.01, 0.01]] * 3)
        >>> gp.n_samples, gp.n_features
        (3, 2)
        """
    @overload
    def predict(
        self,
        X: ArrayLike,
        X_cov: ArrayLike | None = None,
        return_std: Literal[False] = False,
        return_cov: Literal[False] = False,
    ) -> NDArray[np.float64]:
        """Predicts the posterior at the query inputs ``N(X[i], X_cov[i])``.

        The mean always; the latent standard deviation or covariance (without the observation noise)
        on request, as scikit-learn's ``GaussianProcessRegressor.predict``.

        Parameters
        ----------
        X : array-like of shape (n, d)
            Means of the queries.
        X_cov : array-like of shape (n, d) or (n, d, d), default=None
            Covariances of the queries, as for :meth:`fit` (``None``: points).
        return_std : bool, default=False
            Also return the latent standard deviation at each query.
        return_cov : bool, default=False
            Also return the latent covariance between the queries.

        Returns
        -------
        mean : ndarray of shape (n,)
            Posterior mean ``m(P*)`` at each query.
        std : ndarray of shape (n,)
            Posterior latent standard deviation ``sqrt(v(P*))``; only with ``return_std=True``.
        cov : ndarray of shape (n, n)
            Posterior latent covariance of the queries; only with ``return_cov=True``.

        Raises
        ------
        NotFittedError
            The model has no data yet.
        InvalidInputError
            Both ``return_std`` and ``return_cov`` are true, or a query is invalid.
        ShapeError
            The queries do not have the model's dimension.

        See Also
        --------
        GaussianProcess.fit : Gives the model its data.

        Notes
        -----
        For a query ``P* = N(u*, S*)``, with ``k*`` its expected kernel with each training input,
        ``K_y`` the Gram matrix of :meth:`fit` and ``r = y - m0``:

        ``m(P*) = m0 + k*ᵀ K_y⁻¹ r``,  ``v(P*) = k(P*, P*) - k*ᵀ K_y⁻¹ k*``

        where ``k(P*, P*)`` is the prior variance under the ``diagonal`` convention (``sf²`` for
        ``"same-input"``); ``v`` is clamped to ``[0, k(P*, P*)]``. Results do not depend on the
        number of threads.

        Examples
        --------
        >>> import numpy as np, uibo
        >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
        >>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0).fit(X, [3.2, 2.5, 3.9])
        >>> mean, cov = gp.predict([[0.5, 0.5], [0.2, 0.2]], return_cov=True)
        >>> mean.shape, cov.shape
        ((2,), (2, 2))
        """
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
        """Adds one observation ``y`` at the uncertain input ``N(x, x_cov)`` in O(n²).

        The Cholesky factor is extended by one row instead of refactorised (the first observation
        fits); the result agrees with a refit on all the data. The learning report of
        :meth:`optimize` is cleared.

        Parameters
        ----------
        x : array-like of shape (d,)
            Mean of the input.
        y : float
            The observed target (a single number).
        x_cov : array-like of shape (d,) or (d, d), default=None
            Covariance of the input: ``None`` (a point), variances ``(d,)`` or a full matrix.

        Raises
        ------
        ShapeError
            ``y`` is not a single number, or ``x`` does not have the model's dimension.
        InvalidInputError
            A value is not finite, or ``x_cov`` is not symmetric positive semi-definite.

        See Also
        --------
        GaussianProcess.fit : Fits all the data at once.
        Planner.observe : The same for a planner.

        Examples
        --------
        >>> import uibo
        >>> gp = uibo.GaussianProcess(lengthscale=0.1)
        >>> gp.add([0.5, 0.5], 3.2, x_cov=[0.005, 0.005])
        >>> gp.add([0.2, 0.7], 2.9)
        >>> gp.n_samples
        2
        """
    @overload
    def log_marginal_likelihood(self, eval_gradient: Literal[False] = False) -> float:
        """Returns the log marginal likelihood of the training data, and its gradient if asked.

        Parameters
        ----------
        eval_gradient : bool, default=False
            Also return the gradient with respect to the log-hyperparameters.

        Returns
        -------
        log_likelihood : float
            ``log p(y | X, X_cov)`` under the current hyperparameters.
        log_likelihood_gradient : ndarray of shape (d + 2,)
            Its gradient with respect to ``log(lengthscale[0]), …, log(lengthscale[d-1]),
            log(signal_std), log(noise_std)`` (the order of :attr:`hyperparameters`); only with
            ``eval_gradient=True``.

        Raises
        ------
        NotFittedError
            The model has no data yet.

        See Also
        --------
        GaussianProcess.optimize : Maximises it over the hyperparameters.

        Notes
        -----
        With the Cholesky factor ``K_y = L Lᵀ`` and ``r = y - m0``,
        ``log p = -½ rᵀ K_y⁻¹ r - Σ_i log L_ii - (n/2) log 2π``; each partial derivative is
        ``½ tr[(α αᵀ - K_y⁻¹) ∂K_y/∂θ]`` with ``α = K_y⁻¹ r``.

        Examples
        --------
        >>> import uibo
        >>> gp = uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5])
        >>> value, gradient = gp.log_marginal_likelihood(eval_gradient=True)
        >>> gradient.shape
        (4,)
        """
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
        """Learns the hyperparameters by maximising the log marginal likelihood.

        The lengthscales, ``signal_std`` and ``noise_std`` are optimised in log space inside bounds;
        the input covariances are data and are never learnt, nor is the prior mean. The model is
        refitted with the best hyperparameters found and :attr:`optimization_report` tells what was
        achieved.

        Parameters
        ----------
        method : {"lbfgs", "cobyla"}, default="lbfgs"
            The optimiser: bounded L-BFGS on the analytic gradient (``"l-bfgs"`` and ``"l-bfgs-b"``
            are the same) or the derivative-free COBYLA (the paper's choice for the field robot).
        restarts : int, default=5
            Random starts, drawn uniformly in the log-bounds, beyond the current values.
        seed : int, default=0
            Seed of the random starts (results are reproducible and do not depend on the threads).
        max_evaluations : int, default=500
            Most likelihood evaluations per start.
        bounds : dict of str to (float, float), optional
            ``(lower, upper)`` in natural units by hyperparameter name: ``"lengthscale"`` (every
            lengthscale), ``"lengthscale[q]"``, ``"signal_std"``, ``"noise_std"``. The defaults are
            ``[1e-3, 1e3]`` for the lengthscales and ``signal_std``, ``[1e-4, 1e2]`` for
            ``noise_std``.
        fixed : sequence of str, optional
            Names of the hyperparameters held at their current value.

        Returns
        -------
        self : GaussianProcess
            The refitted model (this object).

        Raises
        ------
        NotFittedError
            The model has no data yet.
        InvalidInputError
            An unknown ``method`` or hyperparameter name, or invalid bounds.

        See Also
        --------
        GaussianProcess.log_marginal_likelihood : The objective.

        Examples
        --------
        >>> import numpy as np, uibo
        >>> rng = np.random.default_rng(0)
        >>> X = rng.uniform(size=(20, 2))
        >>> gp = uibo.GaussianProcess(lengthscale=0.5).fit(X, np.sin(4 * X[:, 0]))
        >>> gp = gp.optimize(restarts=2, fixed=["noise_std"])
        >>> sorted(gp.optimization_report)
        ['converged', 'evaluations', 'log_marginal_likelihood', 'params', 'successful_starts']
        """
    def training_data(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Returns the training data.

        Returns
        -------
        X : ndarray of shape (n, d)
            Means of the inputs.
        X_cov : ndarray of shape (n, d, d)
            Their covariances (zero for points).
        y : ndarray of shape (n,)
            The targets.

        Raises
        ------
        NotFittedError
            The model has no data yet.

        Examples
        --------
        >>> import uibo
        >>> gp = uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5])
        >>> [a.shape for a in gp.training_data()]
        [(2, 2), (2, 2, 2), (2,)]
        """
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
        """The lengthscales, one per input dimension (one entry if isotropic and not fitted yet)."""
    @property
    def signal_std(self) -> float:
        """The signal standard deviation ``sf``."""
    @property
    def noise_std(self) -> float:
        """The observation-noise standard deviation ``sn``."""
    @property
    def mean(self) -> float:
        """The constant prior mean ``m0``.

        With ``mean="optimal"`` it is the fitted model's generalised-least-squares estimate
        ``1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1`` (0 before fit).
        """
    @property
    def mean_policy(self) -> Literal["fixed", "optimal"]:
        """How the prior mean is set: ``"fixed"`` or ``"optimal"``.

        ``"fixed"``: the ``mean`` given; ``"optimal"``: estimated at every fit.
        """
    @property
    def diagonal(self) -> _Diagonal:
        """The diagonal convention of the kernel: ``"same-input"`` or ``"embedding"``."""
    @property
    def hyperparameters(self) -> dict[str, float]:
        """The hyperparameters by name, in natural units.

        ``lengthscale[0]``, …, ``signal_std``, ``noise_std``: the order of the gradient of
        :meth:`log_marginal_likelihood`.
        """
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
        """What the last :meth:`optimize` achieved, or ``None``.

        A dict with ``log_marginal_likelihood``, ``params`` (the hyperparameters by name),
        ``evaluations``, ``converged`` and ``successful_starts``; ``None`` before any
        :meth:`optimize` or once the data or hyperparameters changed.
        """

def expected_se_kernel(
    mean_a: ArrayLike,
    cov_a: ArrayLike | None,
    mean_b: ArrayLike,
    cov_b: ArrayLike | None,
    lengthscale: float | ArrayLike,
    signal_std: float = 1.0,
) -> float:
    """Computes the expected SE kernel ``E[k(x_a, x_b)]`` of two independent Gaussian inputs.

    ``x_a ~ N(mean_a, cov_a)`` and ``x_b ~ N(mean_b, cov_b)``: this is one off-diagonal entry of
    the Gram matrix of :class:`GaussianProcess`. With both covariances ``None`` it is the SE kernel
    of the two points.

    Parameters
    ----------
    mean_a : array-like of shape (d,)
        Mean ``μa`` of the first input.
    cov_a : array-like of shape (d,) or (d, d), or None
        Its covariance ``Σa``: variances, a full matrix, or ``None`` for a point.
    mean_b : array-like of shape (d,)
        Mean ``μb`` of the second input.
    cov_b : array-like of shape (d,) or (d, d), or None
        Its covariance ``Σb``, as ``cov_a``.
    lengthscale : float or array-like of shape (d,)
        The SE lengthscale(s) ``l``: one float is isotropic.
    signal_std : float, default=1.0
        Signal standard deviation ``sf``.

    Returns
    -------
    float
        The expected kernel value, in ``(0, sf²]``.

    Raises
    ------
    ShapeError
        ``mean_b``, a covariance or ``lengthscale`` does not have the dimension of ``mean_a``.
    InvalidInputError
        A value is not finite, a covariance is not symmetric positive semi-definite, or a
        hyperparameter is not positive.

    See Also
    --------
    GaussianProcess : The GP whose Gram matrix is made of these entries.
    sigma_points : The unscented alternative to averaging over an input.

    Notes
    -----
    With ``Λ = diag(l_1², …, l_d²)`` and the SE kernel
    ``k(x, x') = sf² exp(-½ (x - x')ᵀ Λ⁻¹ (x - x'))``, the closed form (Girard 2004) is

    ``E[k(x_a, x_b)] = sf² |I + Λ⁻¹(Σa+Σb)|^(-1/2) exp(-½ (μa-μb)ᵀ (Λ+Σa+Σb)⁻¹ (μa-μb))``

    It treats the two inputs as independent even when they are equal: at ``μa = μb``,
    ``Σa = Σb = Σ`` it gives ``sf² |I + 2 Λ⁻¹ Σ|^(-1/2)``, the ``"embedding"`` diagonal of
    :class:`GaussianProcess`, not the ``sf²`` of its default ``"same-input"`` diagonal.

    Examples
    --------
    >>> import uibo
    >>> round(uibo.expected_se_kernel([0.0, 0.0], None, [0.1, 0.2], None, lengthscale=0.1), 6)
    0.082085
    >>> round(uibo.expected_se_kernel([0.0, 0.0], [0.01, 0.01], [0.0, 0.0], [0.01, 0.01], 0.1), 6)
    0.333333
    """

def sigma_points(
    mean: ArrayLike, cov: ArrayLike, k: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Computes the ``2d + 1`` unscented sigma points and weights of ``N(mean, cov)``.

    The unscented transform (Julier and Uhlmann 1997) as unscented BO (Nogueira et al. 2016) and
    the planner's ``method="ubo"`` use it: the weighted points reproduce the mean and the
    covariance exactly.

    Parameters
    ----------
    mean : array-like of shape (d,)
        The mean ``μ``.
    cov : array-like of shape (d,) or (d, d)
        The covariance ``Σ``: variances or a full symmetric positive semi-definite matrix (a
        singular one gives coincident points).
    k : float, default=1.0
        The scaling ``k``, with ``d + k > 0`` (the paper's is 1).

    Returns
    -------
    points : ndarray of shape (2d + 1, d)
        The sigma points as rows: ``x⁰``, then ``x^{+1}, …, x^{+d}``, then ``x^{-1}, …, x^{-d}``.
    weights : ndarray of shape (2d + 1,)
        Their weights, which sum to one.

    Raises
    ------
    InvalidInputError
        A value is not finite, ``cov`` is not symmetric positive semi-definite, or ``d + k ≤ 0``.
    ShapeError
        ``cov`` does not have the dimension of ``mean``.

    See Also
    --------
    expected_se_kernel : The closed-form average over a Gaussian input.
    Planner : ``method="ubo"`` averages the acquisition over these points.

    Notes
    -----
    With ``(√M)_i`` the ``i``-th column of the lower Cholesky factor of ``M``:

    ``x⁰ = μ``,  ``x^{±i} = μ ± (√((d + k) Σ))_i``,  ``w⁰ = k / (d + k)``,
    ``w^{±i} = 1 / (2 (d + k))``  for ``i = 1, …, d``

    so that ``Σ_i w^i x^i = μ`` and ``Σ_i w^i (x^i - μ)(x^i - μ)ᵀ = Σ``.

    Examples
    --------
    >>> import uibo
    >>> points, weights = uibo.sigma_points([0.0, 0.0], [1.0, 4.0])
    >>> points.round(3).tolist()
    [[0.0, 0.0], [1.732, 0.0], [0.0, 3.464], [-1.732, 0.0], [0.0, -3.464]]
    >>> weights.round(4).tolist()
    [0.3333, 0.1667, 0.1667, 0.1667, 0.1667]
    """

@final
class SparseGaussianProcess:
    """A sparse GP on Gaussian (uncertain) inputs: the collapsed variational bound with inducing points.

    Each training input is a distribution ``N(X[i], X_cov[i])``. The model summarises the data
    through sums over observations against ``M`` inducing points ``Z`` (expectations of the SE
    kernel over the inputs, full input covariances allowed), so :meth:`add` costs what the inducing
    points near the input cost (on a regular grid, a block of a few hundred points whatever
    ``M``), and the posterior is refreshed once, in O(M³), at the next prediction or bound.
    Predictions are of the latent function. The numerical work runs in Rust with the GIL
    released.

    Parameters
    ----------
    inducing_points : array-like of shape (M, d), optional
        The inducing points ``Z`` (distinct rows). Give these or ``grid_bounds``.
    lengthscale : float or array-like of shape (d,)
        The SE lengthscale: one float (isotropic) or one per dimension.
    signal_std : float, default=1.0
        Signal standard deviation ``sf``.
    noise_std : float, default=0.1
        Observation-noise standard deviation ``sn``.
    mean : float, default=0.0
        The constant prior mean ``m0``.
    jitter : float, optional
        Added to the diagonal of ``K_mm`` (default ``1e-10 sf²``; GPy adds ``1e-8``).
    grid_bounds : sequence of (float, float), optional
        Instead of ``inducing_points``: a regular grid over these bounds, spaced at most
        ``spacing`` lengthscales apart along each axis (the fast path).
    spacing : float, default=0.6
        The grid spacing in lengthscales (with ``grid_bounds``).
    truncation : float, default=1e-8
        Terms of an observation below ``truncation · sf⁴`` are dropped, so that an observation
        touches only the inducing points within about ``√(2 ln(1/truncation))`` lengthscales;
        ``0`` keeps every term.
    input_model : {"expected-kernel", "psi-statistics"}, default="expected-kernel"
        The model approximated: the expected-kernel GP of :class:`GaussianProcess` (its bound
        and predictions converge to the exact ones as the inducing points get dense), or the
        Ψ-statistics bound of Titsias and Lawrence (GPy's, for observations of ``f`` at random
        locations).

    Attributes
    ----------
    inducing_points : ndarray of shape (M, d)
        The inducing points; setting them rebuilds the model on the same observations.
    n_samples : int
        Number of observations.
    lengthscale : ndarray of shape (d,)
        The lengthscales.
    signal_std : float
        The signal standard deviation.
    noise_std : float
        The noise standard deviation.
    optimization_report : dict or None
        What the last :meth:`optimize` achieved.

    See Also
    --------
    GaussianProcess : The exact model.

    Notes
    -----
    With per-observation variances ``λ_i``, ``r = y - m0``, ``Φ = Σ_i T_i / λ_i``,
    ``c = Σ_i Ψ1_i r_i / λ_i`` and ``A = K_mm + Φ``, the bound is ``F = -n/2 log 2π
    - ½ Σ log λ_i - ½ Σ r_i² / λ_i + ½ log|K_mm| - ½ log|A| + ½ cᵀ A⁻¹ c - ½ Σ e_i / λ_i
    + ½ tr(K_mm⁻¹ Φ)`` (Titsias 2009), a lower bound on the log marginal likelihood; the
    posterior mean at a query ``q`` is ``m0 + k_qᵀ A⁻¹ c`` and its latent variance
    ``k(q, q) - k_qᵀ (K_mm⁻¹ - A⁻¹) k_q``, with ``k_q`` the expected kernel between ``q`` and
    ``Z``. The expected-kernel model has ``T_i = Ψ1_iᵀ Ψ1_i``, ``e_i = E[k(x_i, x_i')]`` and
    ``λ_i = sn² + sf² - e_i``; the Ψ-statistics model (Titsias and Lawrence 2010) has
    ``T_i = E[k(Z, x_i) k(x_i, Z)]``, ``e_i = sf²`` and ``λ_i = sn²``, and without truncation
    equals GPy's ``SparseGPRegression(X, Y, Z, X_variance=...)`` to 1e-8.

    Examples
    --------
    >>> import numpy as np, uibo
    >>> Z = np.array([[0.2, 0.2], [0.5, 0.5], [0.8, 0.8]])
    >>> gp = uibo.SparseGaussianProcess(Z, lengthscale=0.3, mean=3.0)
    >>> gp = gp.fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5], X_cov=np.full((2, 2), 0.01))
    >>> gp.add([0.8, 0.3], 3.9, x_cov=[0.01, 0.01])
    >>> mean, std = gp.predict([[0.5, 0.5]], return_std=True)
    >>> gp.n_samples
    3
    """

    def __new__(
        cls,
        inducing_points: ArrayLike | None = None,
        lengthscale: float | ArrayLike | None = None,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        mean: float = 0.0,
        jitter: float | None = None,
        grid_bounds: Sequence[tuple[float, float]] | None = None,
        spacing: float = 0.6,
        truncation: float = 1e-08,
        input_model: Literal["expected-kernel", "psi-statistics"] = "expected-kernel",
    ) -> SparseGaussianProcess: ...
    def fit(
        self, X: ArrayLike, y: ArrayLike, X_cov: ArrayLike | None = None
    ) -> SparseGaussianProcess:
        """Fits to ``y[i]`` observed at ``N(X[i], X_cov[i])``, replacing any data; returns self.

        Parameters
        ----------
        X : array-like of shape (n, d)
            Input means.
        y : array-like of shape (n,)
            Targets.
        X_cov : array-like of shape (n, d) or (n, d, d), optional
            Input variances or covariances (``None``: points).

        Returns
        -------
        SparseGaussianProcess
            This model.
        """
    def add(self, x: ArrayLike, y: float | ArrayLike, x_cov: ArrayLike | None = None) -> None:
        """Adds one observation ``y`` at ``N(x, x_cov)``.

        Parameters
        ----------
        x : array-like of shape (d,)
            Input mean.
        y : float
            Target.
        x_cov : array-like of shape (d,) or (d, d), optional
            Input variances or covariance (``None``: a point).
        """
    @overload
    def predict(
        self, X: ArrayLike, X_cov: ArrayLike | None = None, return_std: Literal[False] = False
    ) -> NDArray[np.float64]:
        """Posterior mean at ``N(X[i], X_cov[i])``, with the latent std if asked.

        Parameters
        ----------
        X : array-like of shape (m, d)
            Query means.
        X_cov : array-like of shape (m, d) or (m, d, d), optional
            Query variances or covariances (``None``: points).
        return_std : bool, default=False
            Also return the latent standard deviation.

        Returns
        -------
        mean : ndarray of shape (m,)
            Posterior mean.
        std : ndarray of shape (m,)
            Latent standard deviation (only with ``return_std=True``).
        """
    @overload
    def predict(
        self, X: ArrayLike, X_cov: ArrayLike | None = None, *, return_std: Literal[True]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and latent std."""
    @overload
    def log_marginal_likelihood(self, eval_gradient: Literal[False] = False) -> float:
        """The collapsed variational bound, a lower bound on the log marginal likelihood.

        Parameters
        ----------
        eval_gradient : bool, default=False
            Also return the gradient with respect to the log-hyperparameters
            ``(log lengthscale…, log signal_std, log noise_std)``.

        Returns
        -------
        log_likelihood : float
            The bound ``F`` (see Notes of the class).
        log_likelihood_gradient : ndarray of shape (d + 2,)
            Its gradient with respect to ``log(lengthscale[0]), …, log(lengthscale[d-1]),
            log(signal_std), log(noise_std)``; only with ``eval_gradient=True``.

        Raises
        ------
        NotFittedError
            The model has no data yet.
        """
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
    ) -> SparseGaussianProcess:
        """Learns the hyperparameters by maximising the bound; returns self.

        The inducing points, the mean, the jitter and the truncation are held; each evaluation
        recomputes the sums from the observations.

        Parameters
        ----------
        method : {"lbfgs", "cobyla"}, default="lbfgs"
            L-BFGS on the analytic gradient, or derivative-free COBYLA.
        restarts : int, default=5
            Extra random starts (log-uniform within the bounds).
        seed : int, default=0
            Seed of the restarts.
        max_evaluations : int, default=500
            Most bound evaluations per start.
        bounds : dict of str to (float, float), optional
            ``(lower, upper)`` by hyperparameter name, as for :meth:`GaussianProcess.optimize`.
        fixed : sequence of str, optional
            Names of the hyperparameters held at their current value.

        Returns
        -------
        self : SparseGaussianProcess
            The refitted model (this object).

        Raises
        ------
        NotFittedError
            The model has no data yet.
        InvalidInputError
            An unknown ``method`` or hyperparameter name, or invalid bounds.
        """
    @property
    def optimization_report(self) -> dict[str, Any] | None:
        """What the last :meth:`optimize` achieved, or ``None``.

        The dict of :attr:`GaussianProcess.optimization_report`; ``None`` before any
        :meth:`optimize` or once the data changed.
        """
    @property
    def inducing_points(self) -> NDArray[np.float64]:
        """The inducing points ``(M, d)``; setting them rebuilds the model on the same observations."""
    @inducing_points.setter
    def inducing_points(self, value: ArrayLike) -> None: ...
    @property
    def lengthscale(self) -> NDArray[np.float64]:
        """The lengthscales, one per input dimension."""
    @property
    def signal_std(self) -> float:
        """The signal standard deviation ``sf``."""
    @property
    def noise_std(self) -> float:
        """The observation-noise standard deviation ``sn``."""
    @property
    def truncation(self) -> float:
        """The truncation tolerance of the local terms."""
    @property
    def input_model(self) -> str:
        """The uncertain-input model approximated: ``"expected-kernel"`` or ``"psi-statistics"``."""
    @property
    def n_samples(self) -> int:
        """Number of observations."""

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
    """A target suggested by :meth:`Planner.suggest`.

    Its acquisition value and, with path-aware safety on, the risk of the straight path to it and
    whether that path is safe. Suggestions are made by the planner only (the class has no public
    constructor) and are immutable.

    Attributes
    ----------
    target : ndarray of shape (d,)
        Where to go next, inside the bounds.
    value : float
        The acquisition value at the target.
    risk : float or None
        The path's risk with safety on, else ``None``.
    safe : bool
        Whether the path is safe (always true without safety).

    See Also
    --------
    Planner.suggest : Makes suggestions.
    SafetyOptions : Path-aware safety.

    Examples
    --------
    >>> import uibo
    >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
    >>> s = planner.suggest([0.5, 0.5])
    >>> s.target.tolist(), s.value, s.risk, s.safe
    ([0.5, 0.5], 0.0, None, True)
    """

    @property
    def target(self) -> NDArray[np.float64]:
        """Where to go next, an array of shape ``(d,)`` inside the bounds."""
    @property
    def value(self) -> float:
        """The acquisition value at the target (0 before any observation)."""
    @property
    def risk(self) -> float | None:
        """The risk of the path to the target with safety on, else ``None``.

        The largest upper confidence bound of the cost along the path,
        ``max_t m(Q_t) + β sqrt(v(Q_t))`` (see :class:`SafetyOptions`).
        """
    @property
    def safe(self) -> bool:
        """Whether the path to the target is safe (``risk`` at most the threshold).

        ``False`` only when safety is on and no candidate path was safe: the target is then the
        least risky candidate.
        """

@disjoint_base
class Planner:
    """The ask/tell planner: :meth:`suggest` where to go next, :meth:`observe` what was felt there.

    This native class is the base of :class:`uibo.Planner`, which documents the constructor's
    parameters and adds the deprecated signature of earlier releases; use that one.

    See Also
    --------
    uibo.Planner : The public planner.
    """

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
        arrival: _ArrivalModel | None = None,
        information: Literal["variance", "reduction"] = "variance",
        reference_points: int = 256,
        sparse_above: int | None = 10000,
    ) -> Self: ...
    def suggest(self, estimate: ArrayLike, estimate_cov: ArrayLike | None = None) -> Suggestion:
        """Suggests the next target from the location estimate.

        Parameters
        ----------
        estimate : array-like of shape (d,)
            The location estimate ``x̂`` (the origin of DUCB's distance and of the safety path).
        estimate_cov : array-like of shape (d,) or (d, d), optional
            Its covariance ``Σ_e``; path-aware safety under UIBO and an ``arrival`` model read it.

        Returns
        -------
        Suggestion
            The target, its acquisition value, the path's risk and whether it is safe.

        See Also
        --------
        uibo.Planner.suggest : The public method (documented there).
        """
    def prepare(self) -> None:
        """Brings the cache of the candidate scan up to date with every observation.

        :meth:`suggest` keeps the posterior at its fixed candidates and extends it by one row
        per new observation (O(n q) each). ``prepare`` does that ahead of time, for instance
        while the robot drives, so that the next :meth:`suggest` pays only for the observations
        added after it. The suggestions are the same, to the bit, with or without it. It does
        nothing before the first observation, on the sparse GP, or when the queries move with
        the target (an ``arrival`` model that depends on it, ``information="reduction"``).

        See Also
        --------
        Planner.suggest : The call it prepares.

        Examples
        --------
        >>> import uibo
        >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
        >>> planner.observe([0.5, 0.5], 3.2)
        >>> planner.prepare()
        >>> len(planner.suggest([0.5, 0.5]).target)
        2
        """
    def observe(self, x: ArrayLike, y: float | ArrayLike, x_cov: ArrayLike | None = None) -> None:
        """Adds the observation ``y`` felt at the uncertain location ``N(x, x_cov)``.

        The GP is updated in O(n²) (the first observation fits); with ``relearn_every`` set, the
        hyperparameters are then relearnt (maximum marginal likelihood) after every that many
        observations.

        Parameters
        ----------
        x : array-like of shape (d,)
            The location estimate where the observation was made (typically the estimate reached
            after going to a suggested target).
        y : float
            The observed value (a single number), e.g. the vibration felt.
        x_cov : array-like of shape (d,) or (d, d), default=None
            Covariance of the location: ``None`` (a point), variances ``(d,)`` or a full matrix.
            The GP of UIBO uses it; those of BO and UBO are fitted on the means (the paper's
            baselines), and :attr:`model` keeps it either way.

        Raises
        ------
        ShapeError
            ``y`` is not a single number, or ``x`` does not have the planner's dimension.
        InvalidInputError
            A value is not finite, or ``x_cov`` is not symmetric positive semi-definite.

        See Also
        --------
        Planner.suggest : Where to observe next.
        GaussianProcess.add : The same for a model.

        Examples
        --------
        >>> import uibo
        >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
        >>> planner.observe([0.5, 0.5], 3.2, x_cov=[0.005, 0.005])
        >>> planner.n_observations
        1
        """
    def posterior(
        self, X: ArrayLike, X_cov: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Predicts the posterior of the planner's GP at the inputs ``N(X[i], X_cov[i])``.

        This is the posterior the acquisition reads: under BO and UBO it is fitted on the means
        of the observations.

        Parameters
        ----------
        X : array-like of shape (n, d)
            Means of the queries.
        X_cov : array-like of shape (n, d) or (n, d, d), default=None
            Their covariances (``None``: points).

        Returns
        -------
        mean : ndarray of shape (n,)
            Posterior mean at each query.
        std : ndarray of shape (n,)
            Posterior latent standard deviation (without the observation noise).

        Raises
        ------
        NotFittedError
            The planner has no observations yet.

        See Also
        --------
        GaussianProcess.predict : The same for a model.
        Planner.model : The planner's GP as a model.

        Examples
        --------
        >>> import uibo
        >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
        >>> planner.observe([0.5, 0.5], 3.2)
        >>> mean, std = planner.posterior([[0.5, 0.5], [0.9, 0.1]])
        >>> mean.shape
        (2,)
        """
    def acquisition_values(
        self, estimate: ArrayLike, points: ArrayLike, estimate_cov: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Evaluates the acquisition that :meth:`suggest` maximises at given points.

        Parameters
        ----------
        estimate : array-like of shape (d,)
            The location estimate ``x̂`` (the origin of DUCB's distance term).
        points : array-like of shape (m, d)
            The targets at which to evaluate the acquisition.
        estimate_cov : array-like of shape (d,) or (d, d), optional
            The estimate's covariance, as given to :meth:`suggest` (an ``arrival`` model reads
            it; ``None`` is zero).

        Returns
        -------
        ndarray of shape (m,)
            The acquisition at each point (larger is better; 0 before any observation).

        Raises
        ------
        ShapeError
            ``estimate`` or ``points`` does not have the planner's dimension.

        See Also
        --------
        Planner.suggest : Maximises this acquisition.

        Notes
        -----
        For DUCB (the paper's acquisition) the value at a target ``x`` is
        ``-m(Q(x)) + κ sqrt(v(Q(x))) - γ ||x - x̂||``, with ``Q(x)`` the query of the method:
        the distribution ``N(x, Σ_x)`` (UIBO), the average over its sigma points (UBO) or the point
        ``x`` (BO). Vibration is a cost, so low means are good.

        Examples
        --------
        >>> import uibo
        >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
        >>> planner.observe([0.5, 0.5], 3.2)
        >>> planner.acquisition_values([0.5, 0.5], [[0.2, 0.2], [0.8, 0.8]]).shape
        (2,)
        """
    def relearn(self) -> bool:
        """Relearns the hyperparameters now, if the planner was built with ``relearn_every``.

        Returns
        -------
        bool
            Whether the hyperparameters were relearnt (``False`` without ``relearn_every`` or
            without observations).

        See Also
        --------
        GaussianProcess.optimize : Learning for a model.
        """
    @property
    def model(self) -> GaussianProcess:
        """The planner's GP as a new :class:`GaussianProcess`, fitted on its observations.

        It has the planner's current hyperparameters and keeps the uncertain inputs; changing it
        does not change the planner.
        """
    @property
    def sparse_model(self) -> SparseGaussianProcess | None:
        """A copy of the sparse GP the planner reads above ``sparse_above`` observations.

        A new :class:`SparseGaussianProcess` on each access; ``None`` while the planner reads
        the exact GP.
        """
    @property
    def n_observations(self) -> int:
        """Number of observations so far."""
    @property
    def dim(self) -> int:
        """The dimension ``d`` of the search box."""
    @property
    def method(self) -> _Method:
        """The method: ``"bo"``, ``"ubo"`` or ``"uibo"``."""
    @property
    def acquisition(self) -> _Acquisition:
        """The acquisition: ``"ducb"``, ``"es"``, ``"ucb"`` or ``"ei"``.

        ``"lcb"`` is accepted as a synonym of ``"ucb"`` and reported as ``"ucb"``.
        """
    @property
    def hyperparameters(self) -> dict[str, float]:
        """The current hyperparameters by name, in natural units."""

def run_experiment(
    config: _Config = None,
    trials: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    jobs: int | None = None,
    methods: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Runs the simulated experiment of ``uibo run``: every (method, trial), GIL released.

    Each trial draws a terrain, then each method plans, moves under execution and localisation
    noise and observes for the configured number of iterations; the results are the numbers the
    command writes for the same configuration and seed, as columns.

    Parameters
    ----------
    config : None, dict, str or os.PathLike, default=None
        The experiment configuration (the schema of ``uibo config``): ``None`` is the paper's
        simulation protocol; a dict holds the keys of the TOML file; a ``str`` containing a
        newline or ``=`` is TOML text, any other ``str`` or an ``os.PathLike`` the path of a
        TOML file.
    trials : int, optional
        Trials per method (``None`` keeps the configuration's), as ``uibo run --trials``.
    iterations : int, optional
        Iterations per trial (``None`` keeps the configuration's).
    seed : int, optional
        The master seed (``None`` keeps the configuration's).
    jobs : int, optional
        Worker threads; ``None`` uses the count of :func:`set_num_threads`, else one per core.
        Results do not depend on it.
    methods : sequence of str, optional
        The methods to run, e.g. ``["uibo-ducb", "bo-ducb"]`` (``None`` keeps the
        configuration's).

    Returns
    -------
    dict
        ``iterations``: one row per (method, trial, iteration), the columns of
        ``iterations.csv`` plus ``time`` and ``estimate_variance``; ``summary``: one row per
        method, the mean and sample std over trials of each metric (``summary.csv``);
        ``trials``: one row per (method, trial) with its metrics; each a dict of equal-length
        numpy arrays, ready for ``pandas.DataFrame``. ``config``: the resolved configuration as
        TOML text (``config.toml``).

    Raises
    ------
    ConfigError
        An unknown key, a value of the wrong type or out of range, or an unknown method.
    FileNotFoundError
        The configuration file does not exist (other file-system failures raise other
        :class:`OSError` subclasses).
    InvalidInputError
        An override is invalid (a negative count, ``jobs=0``).

    See Also
    --------
    uibo.distributed.run_sweep : The same as Ray tasks, with a grid of configurations.
    read_results : Reads the results folder of ``uibo run``.
    uibo.plot.figure3 : Draws the paper's Figure 3 from the result.

    Examples
    --------
    >>> import uibo
    >>> res = uibo.run_experiment(trials=2, iterations=5, methods=["uibo-ducb", "bo-ducb"])
    >>> res["summary"]["method"].tolist()
    ['uibo-ducb', 'bo-ducb']
    >>> import pandas as pd
    >>> pd.DataFrame(res["summary"])                                  # doctest: +SKIP
    """

def terrain_values(config: _Config, trial: int, points: ArrayLike) -> NDArray[np.float64]:
    """Evaluates the true vibration map ``f(x)`` of one trial's terrain at given points.

    The terrain is regenerated from the configuration and its seed, as ``uibo plot`` does, so it
    is the very terrain the trial ran on.

    Parameters
    ----------
    config : None, dict, str or os.PathLike
        The experiment configuration, as for :func:`run_experiment` (``None``: the paper's
        protocol).
    trial : int
        The trial, from 0 to ``trials - 1``.
    points : array-like of shape (m, d)
        Where to evaluate the map (``d`` the configuration's dimension).

    Returns
    -------
    ndarray of shape (m,)
        The true vibration at each point.

    Raises
    ------
    InvalidInputError
        ``trial`` is out of range.
    ShapeError
        ``points`` does not have ``d`` columns.
    ConfigError
        The configuration is invalid.

    See Also
    --------
    uibo.plot.terrain_grid : The map on a grid of cell centres.
    run_experiment : Runs the trials on these terrains.

    Examples
    --------
    >>> import uibo
    >>> uibo.terrain_values(None, 0, [[0.25, 0.25], [0.75, 0.5]]).shape
    (2,)
    """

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
    sparse_above: int | None = None,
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
    """The streaming vibration estimator of the field pipeline, for use on a robot.

    It turns an IMU stream into vibration estimates: the RMS of ``accel_z - gravity`` over the
    last ``window`` samples, posted at most every ``1 / rate_hz`` seconds while the speed is in
    ``[min_speed, max_speed]``. This is the estimator :func:`uibo.field.replay` runs on a bag;
    its memory is bounded by the window.

    Parameters
    ----------
    window : int, default=100
        IMU samples in the sliding window.
    rate_hz : float, default=2.0
        Highest posting rate (Hz).
    min_speed, max_speed : float, default=0.4, 0.7
        The speed band (m/s, bounds included) in which estimates are posted.
    gravity : float, default=9.80665
        Subtracted from the vertical acceleration (m/s²).

    Attributes
    ----------
    window : int
        IMU samples in the window.
    rate_hz : float
        Posting rate (Hz).
    min_speed, max_speed : float
        The speed band (m/s).
    gravity : float
        The gravity subtracted (m/s²).

    Raises
    ------
    ConfigError
        ``window`` is 0, ``rate_hz`` is not positive, ``min_speed > max_speed`` or a value is not
        finite.

    See Also
    --------
    uibo.field.replay : The field pipeline on a recorded bag.

    Notes
    -----
    After each sample it posts ``sqrt(mean over the window of (a_z - g)²)`` if the window is
    full, at least ``1 / rate_hz`` seconds have passed since the last post, and the speed is in
    the band (the paper's §5.2; ``docs/method.md`` §7).

    Examples
    --------
    >>> import numpy as np, uibo
    >>> est = uibo.field.VibrationEstimator(window=4)
    >>> t = np.arange(10) / 10                                    # 10 Hz
    >>> accel_z = 9.80665 + np.array([1.0, -2.0, 3.0, -4.0] * 3)[:10]
    >>> times, values = est.push_many(t, accel_z, speed=0.5)
    >>> times.tolist(), values.round(4).tolist()
    ([0.3, 0.8], [2.7386, 2.7386])
    """

    def __new__(
        cls,
        window: int | None = 100,
        rate_hz: float = 2.0,
        min_speed: float = 0.4,
        max_speed: float = 0.7,
        gravity: float = 9.80665,
    ) -> VibrationEstimator: ...
    def push(self, t: float, accel_z: float, speed: float) -> float | None:
        """Feeds one IMU sample and returns the estimate if one is posted.

        Parameters
        ----------
        t : float
            Time of the sample (s).
        accel_z : float
            Vertical acceleration, gravity included (m/s²).
        speed : float
            The robot's current speed (m/s).

        Returns
        -------
        float or None
            The vibration estimate (m/s²) when one is posted after this sample, else ``None``.

        Raises
        ------
        InvalidInputError
            ``t`` or ``accel_z`` is not finite.

        See Also
        --------
        VibrationEstimator.push_many : Many samples in one call.

        Examples
        --------
        >>> import uibo
        >>> est = uibo.field.VibrationEstimator(window=2)
        >>> est.push(0.0, 10.0, 0.5) is None, round(est.push(0.1, 10.0, 0.5), 5)
        (True, 0.19335)
        """
    def push_many(
        self, t: ArrayLike, accel_z: ArrayLike, speed: float | ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Feeds many IMU samples in order and returns the estimates posted.

        All samples are checked first: on an error the estimator is unchanged. The samples are
        processed with the GIL released.

        Parameters
        ----------
        t : array-like of shape (n,)
            Times of the samples (s).
        accel_z : array-like of shape (n,)
            Vertical accelerations, gravity included (m/s²).
        speed : float or array-like of shape (n,)
            The speed (m/s), one for all samples or one per sample.

        Returns
        -------
        times : ndarray of shape (k,)
            Times of the samples that posted an estimate.
        values : ndarray of shape (k,)
            The estimates posted (m/s²).

        Raises
        ------
        ShapeError
            ``t`` and ``accel_z`` are not 1-D arrays of one length, or ``speed`` is neither one
            number nor of their length.
        InvalidInputError
            A time or acceleration is not finite (the message gives its index).

        See Also
        --------
        VibrationEstimator.push : One sample at a time.

        Examples
        --------
        >>> import numpy as np, uibo
        >>> est = uibo.field.VibrationEstimator(window=4)
        >>> times, values = est.push_many(np.arange(10) / 10, np.full(10, 10.0), 0.5)
        >>> times.tolist()
        [0.3, 0.8]
        """
    def reset(self) -> None:
        """Forgets the samples and the last posting time; the settings are kept."""
    @property
    def window(self) -> int:
        """IMU samples in the window."""
    @property
    def rate_hz(self) -> float:
        """Highest posting rate (Hz)."""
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
    """Sets the number of threads of uibo's parallel work.

    It applies to every later call of the package (fits, predictions, suggestions, the experiment
    runner's default ``jobs``), from any Python thread. ``threadpoolctl.threadpool_limits`` sets
    it too (user API ``"uibo"``). Results do not depend on it.

    Parameters
    ----------
    n : int or None, default=None
        Number of threads, at most 1024; ``None`` or 0 restores the default, one per core.

    Raises
    ------
    InvalidInputError
        ``n`` is negative or more than 1024.

    See Also
    --------
    get_num_threads : The current number.

    Examples
    --------
    >>> import uibo
    >>> uibo.set_num_threads(1)
    >>> uibo.get_num_threads()
    1
    >>> uibo.set_num_threads(None)
    """

def get_num_threads() -> int:
    """Returns the number of threads uibo's parallel work uses now.

    Returns
    -------
    int
        The count of :func:`set_num_threads`, else the number of cores.

    See Also
    --------
    set_num_threads : Changes it.

    Examples
    --------
    >>> import uibo
    >>> uibo.get_num_threads() >= 1
    True
    """

def _threads_in_a_call() -> int:
    """The number of threads a call of this module sees inside its work (for the tests)."""
