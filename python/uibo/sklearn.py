"""A scikit-learn estimator around :class:`uibo.GaussianProcess` (needs scikit-learn).

>>> from uibo.sklearn import UncertainGaussianProcessRegressor
>>> model = UncertainGaussianProcessRegressor(lengthscale=0.2)
>>> model = model.fit(X, y, X_cov=variances)          # doctest: +SKIP
>>> mean, std = model.predict(X_new, return_std=True)  # doctest: +SKIP

Input covariances are data, not features: pass ``X_cov`` (``(n, d)`` variances or
``(n, d, d)`` covariances) to ``fit`` and ``predict`` as a keyword.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

try:
    from sklearn.base import BaseEstimator, RegressorMixin  # type: ignore[import-untyped]
    from sklearn.utils.validation import (  # type: ignore[import-untyped]
        check_is_fitted,
        column_or_1d,
    )
except ImportError as err:  # pragma: no cover - exercised only without scikit-learn
    raise ImportError(
        "uibo.sklearn needs scikit-learn: pip install scikit-learn (or uibo[sklearn])"
    ) from err

try:  # scikit-learn >= 1.6
    from sklearn.utils.validation import validate_data as _validate_data
except ImportError:  # pragma: no cover - older scikit-learn

    def _validate_data(estimator: Any, *args: Any, **kwargs: Any) -> Any:
        return estimator._validate_data(*args, **kwargs)


from ._uibo import GaussianProcess

__all__ = ["UncertainGaussianProcessRegressor"]


def _as_cov(X_cov: Any) -> np.ndarray | None:
    return None if X_cov is None else np.asarray(X_cov, dtype=np.float64)


class UncertainGaussianProcessRegressor(RegressorMixin, BaseEstimator):
    """Gaussian-process regression on uncertain inputs, the scikit-learn way.

    A scikit-learn estimator around :class:`uibo.GaussianProcess`. The input covariances are
    data, not features: ``fit`` and ``predict`` take them as the keyword ``X_cov`` (``(n, d)``
    variances or ``(n, d, d)`` covariances). ``get_params``, ``set_params``, ``clone``,
    pipelines and model selection work as for scikit-learn's ``GaussianProcessRegressor``;
    without ``X_cov`` the model is an ordinary GP with the SE kernel.

    Parameters
    ----------
    lengthscale : float or array-like of shape (n_features,), default=1.0
        SE lengthscale(s); one float is isotropic.
    signal_std : float, default=1.0
        Signal standard deviation ``sf``.
    noise_std : float, default=0.1
        Observation-noise standard deviation ``sn``.
    mean : float, default=0.0
        Constant prior mean.
    diagonal : {"same-input", "embedding"}, default="same-input"
        Diagonal convention of the expected kernel (see :class:`uibo.GaussianProcess`).
    optimizer : {"lbfgs", "cobyla"} or None, default=None
        ``None`` keeps the hyperparameters fixed; otherwise they are learnt at ``fit`` by
        maximising the log marginal likelihood with this optimiser (``"l-bfgs"`` and
        ``"l-bfgs-b"`` are ``"lbfgs"``).
    n_restarts_optimizer : int, default=0
        Random restarts of the optimiser beyond the initial hyperparameters.
    random_state : int, default=0
        Seed of the restarts.

    Attributes
    ----------
    gp_ : uibo.GaussianProcess
        The fitted model.
    n_features_in_ : int
        Number of features seen at ``fit``.
    log_marginal_likelihood_value_ : float
        Log marginal likelihood of the training data under the final hyperparameters.

    See Also
    --------
    uibo.GaussianProcess : The model it wraps.
    sklearn.gaussian_process.GaussianProcessRegressor : Its point-input counterpart.

    Examples
    --------
    >>> import numpy as np
    >>> from uibo.sklearn import UncertainGaussianProcessRegressor
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(size=(30, 2))
    >>> y = np.sin(4 * X[:, 0])
    >>> model = UncertainGaussianProcessRegressor(lengthscale=0.3, optimizer="lbfgs")
    >>> model = model.fit(X, y, X_cov=np.full((30, 2), 0.05**2))
    >>> mean, std = model.predict(X[:3], X_cov=np.full((3, 2), 0.05**2), return_std=True)
    >>> mean.shape, std.shape
    ((3,), (3,))
    """

    def __init__(
        self,
        lengthscale: Any = 1.0,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        mean: float = 0.0,
        diagonal: Literal["same-input", "embedding"] = "same-input",
        optimizer: Literal["lbfgs", "l-bfgs", "l-bfgs-b", "cobyla"] | None = None,
        n_restarts_optimizer: int = 0,
        random_state: int = 0,
    ) -> None:
        self.lengthscale = lengthscale
        self.signal_std = signal_std
        self.noise_std = noise_std
        self.mean = mean
        self.diagonal = diagonal
        self.optimizer = optimizer
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state

    def fit(self, X: Any, y: Any, X_cov: Any = None) -> UncertainGaussianProcessRegressor:
        """Fits the GP to ``y`` observed at the uncertain inputs ``N(X[i], X_cov[i])``.

        With ``optimizer`` set, the hyperparameters are then learnt by maximising the log
        marginal likelihood.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Means of the training inputs.
        y : array-like of shape (n_samples,)
            Targets.
        X_cov : array-like of shape (n, d) or (n, d, d), default=None
            Covariances of the inputs (``n`` samples, ``d`` features): variances or full
            matrices; ``None`` for points.

        Returns
        -------
        self : UncertainGaussianProcessRegressor
            The fitted estimator.
        """
        X, y = _validate_data(self, X, y, y_numeric=True, dtype=np.float64)
        y = column_or_1d(y, warn=True).astype(np.float64, copy=False)
        gp = GaussianProcess(
            self.lengthscale,
            signal_std=float(self.signal_std),
            noise_std=float(self.noise_std),
            mean=float(self.mean),
            diagonal=self.diagonal,
        )
        gp.fit(X, y, X_cov=_as_cov(X_cov))
        if self.optimizer is not None:
            gp.optimize(
                method=self.optimizer,
                restarts=self.n_restarts_optimizer,
                seed=self.random_state,
            )
        self.gp_ = gp
        self.log_marginal_likelihood_value_ = gp.log_marginal_likelihood()
        return self

    def predict(
        self,
        X: Any,
        X_cov: Any = None,
        return_std: bool = False,
        return_cov: bool = False,
    ) -> Any:
        """Predicts the posterior at the uncertain inputs ``N(X[i], X_cov[i])``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Means of the queries.
        X_cov : array-like of shape (n, d) or (n, d, d), default=None
            Covariances of the queries (``n`` samples, ``d`` features): variances or full
            matrices; ``None`` for points.
        return_std : bool, default=False
            Also return the latent standard deviation (without the observation noise).
        return_cov : bool, default=False
            Also return the latent covariance of the queries.

        Returns
        -------
        y_mean : ndarray of shape (n_samples,)
            Posterior mean.
        y_std : ndarray of shape (n_samples,)
            Latent standard deviation; only with ``return_std=True``.
        y_cov : ndarray of shape (n_samples, n_samples)
            Latent covariance; only with ``return_cov=True``.
        """
        check_is_fitted(self)
        X = _validate_data(self, X, reset=False, dtype=np.float64)
        return self.gp_.predict(
            X, X_cov=_as_cov(X_cov), return_std=return_std, return_cov=return_cov
        )

    def log_marginal_likelihood(self, eval_gradient: bool = False) -> Any:
        """Returns the log marginal likelihood of the training data.

        Parameters
        ----------
        eval_gradient : bool, default=False
            Also return the gradient with respect to the log-hyperparameters.

        Returns
        -------
        log_likelihood : float
            Log marginal likelihood under the fitted hyperparameters.
        log_likelihood_gradient : ndarray of shape (n_features + 2,)
            Its gradient with respect to ``log(lengthscale…), log(signal_std),
            log(noise_std)``; only with ``eval_gradient=True``.
        """
        check_is_fitted(self)
        return self.gp_.log_marginal_likelihood(eval_gradient=eval_gradient)
