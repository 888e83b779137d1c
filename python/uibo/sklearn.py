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

    Parameters
    ----------
    lengthscale : float or array of shape (n_features,)
        SE lengthscale(s); one float is isotropic.
    signal_std : float
        Signal standard deviation ``sf``.
    noise_std : float
        Observation-noise standard deviation ``sn``.
    mean : float
        Constant prior mean.
    diagonal : {"same-input", "embedding"}
        Diagonal convention of the expected kernel.
    optimizer : {None, "lbfgs", "cobyla"}
        ``None`` keeps the hyperparameters fixed; otherwise they are learnt at ``fit`` by
        maximising the log marginal likelihood.
    n_restarts_optimizer : int
        Random restarts of the optimiser beyond the initial hyperparameters.
    random_state : int
        Seed of the restarts.

    Attributes
    ----------
    gp_ : uibo.GaussianProcess
        The fitted model.
    n_features_in_ : int
        Number of features seen at ``fit``.
    log_marginal_likelihood_value_ : float
        Log marginal likelihood of the training data under the final hyperparameters.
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
        """Fits the GP to ``y`` observed at ``N(X[i], X_cov[i])``; returns self."""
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
        """Posterior mean at ``N(X[i], X_cov[i])``; with the latent std or covariance if asked."""
        check_is_fitted(self)
        X = _validate_data(self, X, reset=False, dtype=np.float64)
        return self.gp_.predict(
            X, X_cov=_as_cov(X_cov), return_std=return_std, return_cov=return_cov
        )

    def log_marginal_likelihood(self, eval_gradient: bool = False) -> Any:
        """Log marginal likelihood of the training data (and its log-space gradient)."""
        check_is_fitted(self)
        return self.gp_.log_marginal_likelihood(eval_gradient=eval_gradient)
