//! `uibo.GaussianProcess`: [`uibo_core::Gp`] / [`uibo_core::FittedGp`] with the SE kernel.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat, PyTuple};
use uibo_core::gp::MeanPolicy;
use uibo_core::kernel::Diagonal;
use uibo_core::learn::LearnReport;
use uibo_core::{FittedGp, Gp, GpParams, Inputs, LearnOptions, Learner, SquaredExponential};

use crate::convert::{self, covariances_to_array3, rows_to_array2, to_array1, to_array2};
use crate::errors::{Error, Result, extract_count, extract_usize};

/// Gaussian-process regression on Gaussian (uncertain) inputs with the expected SE kernel.
///
/// Each training input is a distribution ``N(X[i], X_cov[i])``, a location known only up to its
/// localisation covariance, and the kernel between two inputs is the squared-exponential kernel
/// averaged over both locations, in closed form. With ``X_cov=None`` every input is a point and
/// the model is an ordinary GP with the SE kernel. Predictions are of the latent function: the
/// ``std`` and ``cov`` of :meth:`predict` exclude the observation noise. The numerical work runs
/// in Rust with the GIL released.
///
/// Parameters
/// ----------
/// lengthscale : float or array-like of shape (d,)
///     The SE lengthscale ``l``: one float is isotropic (in whatever dimension ``X`` has), an
///     array holds one lengthscale per input dimension.
/// signal_std : float, default=1.0
///     Signal standard deviation ``sf`` (the prior variance of the function is ``sf²``).
/// noise_std : float, default=0.1
///     Observation-noise standard deviation ``sn``.
/// mean : float or "optimal", default=0.0
///     The constant prior mean ``m0``; ``"optimal"`` estimates it at every fit by generalised
///     least squares (see :attr:`mean`).
/// diagonal : {"same-input", "embedding"}, default="same-input"
///     The kernel between an input and itself (the diagonal of the Gram matrix, the prior
///     variance at a query): ``sf²`` (``"same-input"``, the paper's convention) or the pair
///     formula at zero distance, ``sf² |I + 2 Λ⁻¹ Σ|^(-1/2)`` (``"embedding"``, the kernel mean
///     embedding).
///
/// Attributes
/// ----------
/// lengthscale : ndarray of shape (d,)
///     The lengthscales (the learnt ones after :meth:`optimize`).
/// signal_std, noise_std : float
///     The signal and noise standard deviations.
/// mean : float
///     The prior mean (the fitted estimate with ``mean="optimal"``).
/// hyperparameters : dict of str to float
///     The hyperparameters by name, in natural units.
/// n_samples : int
///     Number of observations.
/// n_features : int or None
///     Input dimension (``None`` before fit).
/// optimization_report : dict or None
///     What the last :meth:`optimize` achieved.
///
/// Raises
/// ------
/// InvalidInputError
///     A hyperparameter is not finite and positive, ``mean`` is neither a number nor
///     ``"optimal"``, or ``diagonal`` is unknown.
///
/// See Also
/// --------
/// expected_se_kernel : One off-diagonal entry of the Gram matrix.
/// Planner : Bayesian optimisation with this model.
/// uibo.sklearn.UncertainGaussianProcessRegressor : This model as a scikit-learn estimator.
///
/// Notes
/// -----
/// With ``Λ = diag(l_1², …, l_d²)`` the SE kernel is
/// ``k(x, x') = sf² exp(-½ (x - x')ᵀ Λ⁻¹ (x - x'))``. Its expectation over two independent
/// inputs ``x_a ~ N(μa, Σa)`` and ``x_b ~ N(μb, Σb)`` (Girard 2004) is
///
/// ``E[k(x_a, x_b)] = sf² |I + Λ⁻¹(Σa+Σb)|^(-1/2) exp(-½ (μa-μb)ᵀ (Λ+Σa+Σb)⁻¹ (μa-μb))``
///
/// the Gram entry of two different observations, even with equal means and covariances. An
/// observation paired with itself takes the ``diagonal`` convention instead: with
/// ``"same-input"`` the Gram matrix has ``sf² (1 - |I + 2 Λ⁻¹ Σ_i|^(-1/2)) ≥ 0`` more on its
/// diagonal than the pair formula gives, so an uncertain location acts as extra noise on its
/// own observation. ``docs/method.md`` (§1, §2) derives the formulas and names their tests.
///
/// Examples
/// --------
/// >>> import numpy as np, uibo
/// >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
/// >>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0)
/// >>> gp = gp.fit(X, [3.2, 2.5, 3.9], X_cov=np.full((3, 2), 0.07**2))
/// >>> mean, std = gp.predict([[0.5, 0.5]], return_std=True)
/// >>> mean.shape, std.shape
/// ((1,), (1,))
#[pyclass(module = "uibo", name = "GaussianProcess")]
#[derive(Clone)]
pub struct GaussianProcess {
    /// One lengthscale (isotropic) or one per dimension.
    lengthscale: Vec<f64>,
    signal_std: f64,
    noise_std: f64,
    mean: f64,
    mean_policy: MeanPolicy,
    diagonal: Diagonal,
    fitted: Option<FittedGp<SquaredExponential>>,
    report: Option<LearnReport>,
}

impl GaussianProcess {
    /// The checked prior in dimension `dim`.
    pub(crate) fn prior(&self, dim: usize) -> Result<Gp<SquaredExponential>> {
        let kernel = convert::se_kernel(&self.lengthscale, self.signal_std, dim)?;
        Ok(GpParams::new(kernel, self.noise_std)
            .with_mean(self.mean)
            .with_mean_policy(self.mean_policy)
            .with_diagonal(self.diagonal)
            .check()?)
    }

    pub(crate) fn fitted(&self) -> Result<&FittedGp<SquaredExponential>> {
        self.fitted.as_ref().ok_or_else(|| {
            Error::NotFitted("this GaussianProcess has no data yet: call fit first".into())
        })
    }

    /// Takes the hyperparameters of `gp` (after learning) as this model's own.
    pub(crate) fn adopt(&mut self, gp: &Gp<SquaredExponential>) {
        self.lengthscale = gp.kernel().lengthscales().to_vec();
        self.signal_std = gp.kernel().signal_std();
        self.noise_std = gp.noise_std();
    }
}

#[pymethods]
impl GaussianProcess {
    #[new]
    #[pyo3(
        signature = (lengthscale, signal_std=1.0, noise_std=0.1, mean=None, diagonal="same-input"),
        text_signature = "(lengthscale, signal_std=1.0, noise_std=0.1, mean=0.0, diagonal='same-input')"
    )]
    fn new(
        lengthscale: &Bound<'_, PyAny>,
        signal_std: f64,
        noise_std: f64,
        mean: Option<&Bound<'_, PyAny>>,
        diagonal: &str,
    ) -> Result<Self> {
        let lengthscale = convert::vector(lengthscale, "lengthscale")?;
        let (mean, mean_policy) = match mean {
            Some(m) => parse_mean(m)?,
            None => (0.0, MeanPolicy::Fixed),
        };
        let gp = GaussianProcess {
            signal_std,
            noise_std,
            mean,
            mean_policy,
            diagonal: diagonal.parse::<Diagonal>()?,
            fitted: None,
            report: None,
            lengthscale,
        };
        // Validate now, so a bad hyperparameter fails at construction.
        gp.prior(gp.lengthscale.len().max(1))?;
        Ok(gp)
    }

    /// Fits the model to ``y[i]`` observed at the uncertain inputs ``N(X[i], X_cov[i])``.
    ///
    /// Any previous data are replaced; the hyperparameters are kept (see :meth:`optimize` to learn
    /// them).
    ///
    /// Parameters
    /// ----------
    /// X : array-like of shape (n, d)
    ///     Means of the training inputs.
    /// y : array-like of shape (n,)
    ///     Observed targets.
    /// X_cov : array-like of shape (n, d) or (n, d, d), default=None
    ///     Covariances of the inputs: ``None`` (points), variances per dimension ``(n, d)`` or full
    ///     covariance matrices ``(n, d, d)``, each symmetric positive semi-definite.
    ///
    /// Returns
    /// -------
    /// self : GaussianProcess
    ///     The fitted model (this object).
    ///
    /// Raises
    /// ------
    /// ShapeError
    ///     ``X``, ``y``, ``X_cov`` and the lengthscales do not agree in shape.
    /// InvalidInputError
    ///     A value is not finite, or a covariance is not symmetric positive semi-definite.
    /// NumericalError
    ///     The Gram matrix stays indefinite with the largest jitter.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.add : Adds one observation in O(n²).
    /// GaussianProcess.optimize : Learns the hyperparameters.
    ///
    /// Notes
    /// -----
    /// The Gram matrix ``K_y = K + sn² I``, with ``K_ij`` the expected SE kernel between inputs
    /// ``i`` and ``j`` (the diagonal as ``diagonal`` says), is factorised by Cholesky in O(n³). If
    /// it is not numerically positive definite, the jitters ``1e-10``, ``1e-8``, ``1e-6`` and
    /// ``1e-4`` times ``sf²`` are tried on its diagonal, in this order. With ``mean="optimal"`` the
    /// prior mean becomes ``m0 = 1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1``.
    ///
    /// Examples
    /// --------
    /// >>> import numpy as np, uibo
    /// >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.1)
    /// >>> gp = gp.fit(X, [3.2, 2.5, 3.9], X_cov=[[0.01, 0.01]] * 3)
    /// >>> gp.n_samples, gp.n_features
    /// (3, 2)
    #[pyo3(signature = (X, y, X_cov=None))]
    #[allow(non_snake_case)]
    fn fit<'py>(
        mut slf: PyRefMut<'py, Self>,
        X: &Bound<'py, PyAny>,
        y: &Bound<'py, PyAny>,
        X_cov: Option<&Bound<'py, PyAny>>,
    ) -> Result<PyRefMut<'py, Self>> {
        let py = slf.py();
        let inputs = convert::inputs(X, X_cov)?;
        let targets = targets(y, inputs.len())?;
        let gp = slf.prior(inputs.dim())?;
        let fitted = crate::threads::run(py, || gp.fit(&inputs, &targets))?;
        slf.fitted = Some(fitted);
        slf.report = None;
        Ok(slf)
    }

    /// Predicts the posterior at the query inputs ``N(X[i], X_cov[i])``.
    ///
    /// The mean always; the latent standard deviation or covariance (without the observation noise)
    /// on request, as scikit-learn's ``GaussianProcessRegressor.predict``.
    ///
    /// Parameters
    /// ----------
    /// X : array-like of shape (n, d)
    ///     Means of the queries.
    /// X_cov : array-like of shape (n, d) or (n, d, d), default=None
    ///     Covariances of the queries, as for :meth:`fit` (``None``: points).
    /// return_std : bool, default=False
    ///     Also return the latent standard deviation at each query.
    /// return_cov : bool, default=False
    ///     Also return the latent covariance between the queries.
    ///
    /// Returns
    /// -------
    /// mean : ndarray of shape (n,)
    ///     Posterior mean ``m(P*)`` at each query.
    /// std : ndarray of shape (n,)
    ///     Posterior latent standard deviation ``sqrt(v(P*))``; only with ``return_std=True``.
    /// cov : ndarray of shape (n, n)
    ///     Posterior latent covariance of the queries; only with ``return_cov=True``.
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    /// InvalidInputError
    ///     Both ``return_std`` and ``return_cov`` are true, or a query is invalid.
    /// ShapeError
    ///     The queries do not have the model's dimension.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.fit : Gives the model its data.
    ///
    /// Notes
    /// -----
    /// For a query ``P* = N(u*, S*)``, with ``k*`` its expected kernel with each training input,
    /// ``K_y`` the Gram matrix of :meth:`fit` and ``r = y - m0``:
    ///
    /// ``m(P*) = m0 + k*ᵀ K_y⁻¹ r``,  ``v(P*) = k(P*, P*) - k*ᵀ K_y⁻¹ k*``
    ///
    /// where ``k(P*, P*)`` is the prior variance under the ``diagonal`` convention (``sf²`` for
    /// ``"same-input"``); ``v`` is clamped to ``[0, k(P*, P*)]``. Results do not depend on the
    /// number of threads.
    ///
    /// Examples
    /// --------
    /// >>> import numpy as np, uibo
    /// >>> X = np.array([[0.1, 0.2], [0.5, 0.5], [0.8, 0.3]])
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.1, mean=3.0).fit(X, [3.2, 2.5, 3.9])
    /// >>> mean, cov = gp.predict([[0.5, 0.5], [0.2, 0.2]], return_cov=True)
    /// >>> mean.shape, cov.shape
    /// ((2,), (2, 2))
    #[pyo3(signature = (X, X_cov=None, return_std=false, return_cov=false))]
    #[allow(non_snake_case)]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        X_cov: Option<&Bound<'py, PyAny>>,
        return_std: bool,
        return_cov: bool,
    ) -> Result<Bound<'py, PyAny>> {
        if return_std && return_cov {
            return Err(Error::Value(
                "at most one of return_std and return_cov can be requested".into(),
            ));
        }
        let fitted = self.fitted()?;
        let queries = convert::inputs(X, X_cov)?;
        if return_cov {
            let (p, cov) = crate::threads::run(py, || fitted.predict_with_covariance(&queries))?;
            let mean = to_array1(py, p.mean.as_slice()).into_any();
            let cov = to_array2(py, &cov).into_any();
            return Ok(PyTuple::new(py, [mean, cov])?.into_any());
        }
        let p = crate::threads::run(py, || fitted.predict(&queries))?;
        let mean = to_array1(py, p.mean.as_slice()).into_any();
        if return_std {
            let std = to_array1(py, p.latent_std().as_slice()).into_any();
            Ok(PyTuple::new(py, [mean, std])?.into_any())
        } else {
            Ok(mean)
        }
    }

    /// Adds one observation ``y`` at the uncertain input ``N(x, x_cov)`` in O(n²).
    ///
    /// The Cholesky factor is extended by one row instead of refactorised (the first observation
    /// fits); the result agrees with a refit on all the data. The learning report of
    /// :meth:`optimize` is cleared.
    ///
    /// Parameters
    /// ----------
    /// x : array-like of shape (d,)
    ///     Mean of the input.
    /// y : float
    ///     The observed target (a single number).
    /// x_cov : array-like of shape (d,) or (d, d), default=None
    ///     Covariance of the input: ``None`` (a point), variances ``(d,)`` or a full matrix.
    ///
    /// Raises
    /// ------
    /// ShapeError
    ///     ``y`` is not a single number, or ``x`` does not have the model's dimension.
    /// InvalidInputError
    ///     A value is not finite, or ``x_cov`` is not symmetric positive semi-definite.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.fit : Fits all the data at once.
    /// Planner.observe : The same for a planner.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.1)
    /// >>> gp.add([0.5, 0.5], 3.2, x_cov=[0.005, 0.005])
    /// >>> gp.add([0.2, 0.7], 2.9)
    /// >>> gp.n_samples
    /// 2
    #[pyo3(signature = (x, y, x_cov=None))]
    fn add(
        &mut self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        y: &Bound<'_, PyAny>,
        x_cov: Option<&Bound<'_, PyAny>>,
    ) -> Result<()> {
        let input = convert::gaussian(x, x_cov, "x")?;
        let target = convert::scalar(y, "y")?;
        match &mut self.fitted {
            Some(fitted) => crate::threads::run(py, || fitted.add(&input, target))?,
            None => {
                let gp = self.prior(input.dim())?;
                let inputs = Inputs::from_gaussians(std::slice::from_ref(&input))?;
                self.fitted = Some(gp.fit(&inputs, &[target])?);
            }
        }
        self.report = None;
        Ok(())
    }

    /// Returns the log marginal likelihood of the training data, and its gradient if asked.
    ///
    /// Parameters
    /// ----------
    /// eval_gradient : bool, default=False
    ///     Also return the gradient with respect to the log-hyperparameters.
    ///
    /// Returns
    /// -------
    /// log_likelihood : float
    ///     ``log p(y | X, X_cov)`` under the current hyperparameters.
    /// log_likelihood_gradient : ndarray of shape (d + 2,)
    ///     Its gradient with respect to ``log(lengthscale[0]), …, log(lengthscale[d-1]),
    ///     log(signal_std), log(noise_std)`` (the order of :attr:`hyperparameters`); only with
    ///     ``eval_gradient=True``.
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.optimize : Maximises it over the hyperparameters.
    ///
    /// Notes
    /// -----
    /// With the Cholesky factor ``K_y = L Lᵀ`` and ``r = y - m0``,
    /// ``log p = -½ rᵀ K_y⁻¹ r - Σ_i log L_ii - (n/2) log 2π``; each partial derivative is
    /// ``½ tr[(α αᵀ - K_y⁻¹) ∂K_y/∂θ]`` with ``α = K_y⁻¹ r``.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5])
    /// >>> value, gradient = gp.log_marginal_likelihood(eval_gradient=True)
    /// >>> gradient.shape
    /// (4,)
    #[pyo3(signature = (eval_gradient=false))]
    fn log_marginal_likelihood<'py>(
        &self,
        py: Python<'py>,
        eval_gradient: bool,
    ) -> Result<Bound<'py, PyAny>> {
        let fitted = self.fitted()?;
        if eval_gradient {
            let ll = crate::threads::run(py, || fitted.log_marginal_likelihood_with_gradient());
            let value = PyFloat::new(py, ll.value).into_any();
            let grad = to_array1(py, &ll.gradient).into_any();
            Ok(PyTuple::new(py, [value, grad])?.into_any())
        } else {
            Ok(PyFloat::new(py, fitted.log_marginal_likelihood()).into_any())
        }
    }

    /// Learns the hyperparameters by maximising the log marginal likelihood.
    ///
    /// The lengthscales, ``signal_std`` and ``noise_std`` are optimised in log space inside bounds;
    /// the input covariances are data and are never learnt, nor is the prior mean. The model is
    /// refitted with the best hyperparameters found and :attr:`optimization_report` tells what was
    /// achieved.
    ///
    /// Parameters
    /// ----------
    /// method : {"lbfgs", "cobyla"}, default="lbfgs"
    ///     The optimiser: bounded L-BFGS on the analytic gradient (``"l-bfgs"`` and ``"l-bfgs-b"``
    ///     are the same) or the derivative-free COBYLA (the paper's choice for the field robot).
    /// restarts : int, default=5
    ///     Random starts, drawn uniformly in the log-bounds, beyond the current values.
    /// seed : int, default=0
    ///     Seed of the random starts (results are reproducible and do not depend on the threads).
    /// max_evaluations : int, default=500
    ///     Most likelihood evaluations per start.
    /// bounds : dict of str to (float, float), optional
    ///     ``(lower, upper)`` in natural units by hyperparameter name: ``"lengthscale"`` (every
    ///     lengthscale), ``"lengthscale[q]"``, ``"signal_std"``, ``"noise_std"``. The defaults are
    ///     ``[1e-3, 1e3]`` for the lengthscales and ``signal_std``, ``[1e-4, 1e2]`` for
    ///     ``noise_std``.
    /// fixed : sequence of str, optional
    ///     Names of the hyperparameters held at their current value.
    ///
    /// Returns
    /// -------
    /// self : GaussianProcess
    ///     The refitted model (this object).
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    /// InvalidInputError
    ///     An unknown ``method`` or hyperparameter name, or invalid bounds.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.log_marginal_likelihood : The objective.
    ///
    /// Examples
    /// --------
    /// >>> import numpy as np, uibo
    /// >>> rng = np.random.default_rng(0)
    /// >>> X = rng.uniform(size=(20, 2))
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.5).fit(X, np.sin(4 * X[:, 0]))
    /// >>> gp = gp.optimize(restarts=2, fixed=["noise_std"])
    /// >>> sorted(gp.optimization_report)
    /// ['converged', 'evaluations', 'log_marginal_likelihood', 'params', 'successful_starts']
    #[pyo3(
        signature = (method="lbfgs", restarts=None, seed=None, max_evaluations=None, bounds=None, fixed=None),
        text_signature = "(self, method='lbfgs', restarts=5, seed=0, max_evaluations=500, bounds=None, fixed=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn optimize<'py>(
        mut slf: PyRefMut<'py, Self>,
        method: &str,
        restarts: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        max_evaluations: Option<&Bound<'py, PyAny>>,
        bounds: Option<std::collections::BTreeMap<String, (f64, f64)>>,
        fixed: Option<Vec<String>>,
    ) -> Result<PyRefMut<'py, Self>> {
        let py = slf.py();
        let fitted = slf.fitted()?;
        let (inputs, targets) = (fitted.inputs().clone(), fitted.targets().to_vec());
        let gp = slf.prior(inputs.dim())?;
        let options = learn_options(&gp, method, restarts, seed, max_evaluations, bounds, fixed)?;
        let (posterior, report) =
            crate::threads::run(py, || gp.learn(&inputs, &targets, &options))?;
        slf.adopt(posterior.gp());
        slf.fitted = Some(posterior);
        slf.report = Some(report);
        Ok(slf)
    }

    /// The lengthscales, one per input dimension (one entry if isotropic and not fitted yet).
    #[getter]
    fn lengthscale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        match &self.fitted {
            Some(f) => to_array1(py, f.gp().kernel().lengthscales()),
            None => to_array1(py, &self.lengthscale),
        }
    }

    /// The signal standard deviation ``sf``.
    #[getter]
    fn signal_std(&self) -> f64 {
        self.signal_std
    }

    /// The observation-noise standard deviation ``sn``.
    #[getter]
    fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// The constant prior mean ``m0``.
    ///
    /// With ``mean="optimal"`` it is the fitted model's generalised-least-squares estimate
    /// ``1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1`` (0 before fit).
    #[getter]
    fn mean(&self) -> f64 {
        match (&self.fitted, self.mean_policy) {
            (Some(f), MeanPolicy::Optimal) => f.mean(),
            _ => self.mean,
        }
    }

    /// How the prior mean is set: ``"fixed"`` or ``"optimal"``.
    ///
    /// ``"fixed"``: the ``mean`` given; ``"optimal"``: estimated at every fit.
    #[getter]
    fn mean_policy(&self) -> &'static str {
        mean_policy_name(self.mean_policy)
    }

    /// The diagonal convention of the kernel: ``"same-input"`` or ``"embedding"``.
    #[getter]
    fn diagonal(&self) -> String {
        self.diagonal.to_string()
    }

    /// The hyperparameters by name, in natural units.
    ///
    /// ``lengthscale[0]``, …, ``signal_std``, ``noise_std``: the order of the gradient of
    /// :meth:`log_marginal_likelihood`.
    #[getter]
    fn hyperparameters<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let dim = match &self.fitted {
            Some(f) => f.gp().dim(),
            None => self.lengthscale.len(),
        };
        let gp = self.prior(dim.max(1))?;
        let d = PyDict::new(py);
        for (name, log_value) in gp.param_names().iter().zip(gp.log_params()) {
            d.set_item(name, log_value.exp())?;
        }
        Ok(d)
    }

    /// Whether the model has data.
    #[getter]
    fn is_fitted(&self) -> bool {
        self.fitted.is_some()
    }

    /// Number of observations (0 before fit).
    #[getter]
    fn n_samples(&self) -> usize {
        self.fitted.as_ref().map_or(0, FittedGp::len)
    }

    /// Input dimension (``None`` before fit).
    #[getter]
    fn n_features(&self) -> Option<usize> {
        self.fitted.as_ref().map(|f| f.gp().dim())
    }

    /// What the last :meth:`optimize` achieved, or ``None``.
    ///
    /// A dict with ``log_marginal_likelihood``, ``params`` (the hyperparameters by name),
    /// ``evaluations``, ``converged`` and ``successful_starts``; ``None`` before any
    /// :meth:`optimize` or once the data or hyperparameters changed.
    #[getter]
    fn optimization_report<'py>(&self, py: Python<'py>) -> Result<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.report else {
            return Ok(None);
        };
        report_dict(py, r).map(Some)
    }

    /// Returns the training data.
    ///
    /// Returns
    /// -------
    /// X : ndarray of shape (n, d)
    ///     Means of the inputs.
    /// X_cov : ndarray of shape (n, d, d)
    ///     Their covariances (zero for points).
    /// y : ndarray of shape (n,)
    ///     The targets.
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> gp = uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5])
    /// >>> [a.shape for a in gp.training_data()]
    /// [(2, 2), (2, 2, 2), (2,)]
    fn training_data<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyTuple>> {
        let f = self.fitted()?;
        let inputs = f.inputs();
        let means = inputs.means();
        let mut rows = Vec::with_capacity(means.len());
        for i in 0..means.nrows() {
            rows.extend(means.row(i).iter());
        }
        let x = rows_to_array2(py, rows, inputs.len(), inputs.dim())?;
        let cov = covariances_to_array3(py, inputs)?;
        let y = to_array1(py, f.targets()).into_any();
        Ok(PyTuple::new(py, [x, cov, y])?)
    }

    /// Pickling: the constructor arguments, then the training data (refitted on load).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> Result<Bound<'py, PyTuple>> {
        let py = slf.py();
        let this = slf.borrow();
        let mean = match this.mean_policy {
            MeanPolicy::Fixed => pyo3::types::PyFloat::new(py, this.mean).into_any(),
            MeanPolicy::Optimal => pyo3::types::PyString::new(py, "optimal").into_any(),
        };
        let args = (
            to_array1(py, &this.lengthscale),
            this.signal_std,
            this.noise_std,
            mean,
            this.diagonal.to_string(),
        );
        let state: Bound<'py, PyAny> = match &this.fitted {
            Some(_) => this.training_data(py)?.into_any(),
            None => py.None().into_bound(py),
        };
        Ok(PyTuple::new(
            py,
            [
                slf.get_type().into_any(),
                args.into_pyobject(py)?.into_any(),
                state,
            ],
        )?)
    }

    /// Restores the training data saved by `__reduce__` (refits, so O(n³)).
    fn __setstate__(&mut self, py: Python<'_>, state: &Bound<'_, PyAny>) -> Result<()> {
        if state.is_none() {
            self.fitted = None;
            return Ok(());
        }
        let (x, x_cov, y): (Bound<'_, PyAny>, Bound<'_, PyAny>, Bound<'_, PyAny>) =
            state.extract().map_err(|e| {
                Error::Value(format!("invalid GaussianProcess state (X, X_cov, y): {e}"))
            })?;
        let inputs = convert::inputs(&x, Some(&x_cov))?;
        let targets = targets(&y, inputs.len())?;
        let gp = self.prior(inputs.dim())?;
        self.fitted = Some(crate::threads::run(py, || gp.fit(&inputs, &targets))?);
        Ok(())
    }

    fn __repr__(&self) -> String {
        let ls: Vec<String> = self.lengthscale.iter().map(f64::to_string).collect();
        format!(
            "GaussianProcess(lengthscale=[{}], signal_std={}, noise_std={}, mean={}, \
             diagonal={:?}, n_samples={})",
            ls.join(", "),
            self.signal_std,
            self.noise_std,
            match self.mean_policy {
                MeanPolicy::Fixed => self.mean.to_string(),
                MeanPolicy::Optimal => "'optimal'".to_string(),
            },
            self.diagonal.to_string(),
            self.n_samples()
        )
    }
}

/// Targets `y`: a 1-D array of length `n`.
/// The options of ``optimize`` (defaults of [`LearnOptions::for_gp`]).
pub(crate) fn learn_options(
    gp: &impl uibo_core::learn::Hyperparameters,
    method: &str,
    restarts: Option<&Bound<'_, PyAny>>,
    seed: Option<&Bound<'_, PyAny>>,
    max_evaluations: Option<&Bound<'_, PyAny>>,
    bounds: Option<std::collections::BTreeMap<String, (f64, f64)>>,
    fixed: Option<Vec<String>>,
) -> Result<LearnOptions> {
    let mut options = LearnOptions::for_gp(gp).with_learner(method.parse::<Learner>()?);
    if let Some(r) = restarts {
        options.restarts = extract_usize(r, "restarts")?;
    }
    if let Some(s) = seed {
        options.seed = extract_count(s, "seed")?;
    }
    if let Some(m) = max_evaluations {
        options.max_evaluations = extract_usize(m, "max_evaluations")?;
    }
    for (name, (lower, upper)) in bounds.unwrap_or_default() {
        options = options.bound(gp, &name, lower, upper)?;
    }
    for name in fixed.unwrap_or_default() {
        options = options.fix(gp, &name)?;
    }
    Ok(options)
}

/// A learning report as the dict of ``optimization_report``.
pub(crate) fn report_dict<'py>(
    py: Python<'py>,
    r: &uibo_core::learn::LearnReport,
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("log_marginal_likelihood", r.log_marginal_likelihood)?;
    let params = PyDict::new(py);
    for (name, value) in r.names.iter().zip(&r.params) {
        params.set_item(name, value)?;
    }
    d.set_item("params", params)?;
    d.set_item("evaluations", r.evaluations)?;
    d.set_item("converged", r.converged)?;
    d.set_item("successful_starts", r.successful_starts)?;
    Ok(d)
}

pub(crate) fn targets(y: &Bound<'_, PyAny>, n: usize) -> Result<Vec<f64>> {
    let a = convert::array(y, "y")?;
    if a.shape.len() != 1 {
        return Err(Error::Shape(format!(
            "y must be a 1-D array of {n} targets, got a {}-D array",
            a.shape.len()
        )));
    }
    Ok(a.data)
}

/// `mean`: a number (fixed prior mean) or `"optimal"` (GLS estimate at every fit, from 0).
pub(crate) fn parse_mean(mean: &Bound<'_, PyAny>) -> Result<(f64, MeanPolicy)> {
    if let Ok(s) = mean.extract::<String>() {
        return match s.as_str() {
            "optimal" => Ok((0.0, MeanPolicy::Optimal)),
            other => Err(Error::Value(format!(
                "mean must be a number or \"optimal\", got {other:?}"
            ))),
        };
    }
    let value = mean
        .extract::<f64>()
        .map_err(|_| Error::Value("mean must be a number or \"optimal\"".into()))?;
    Ok((value, MeanPolicy::Fixed))
}

/// The Python name of a mean policy.
pub(crate) fn mean_policy_name(policy: MeanPolicy) -> &'static str {
    match policy {
        MeanPolicy::Fixed => "fixed",
        MeanPolicy::Optimal => "optimal",
    }
}

impl GaussianProcess {
    /// A model with the hyperparameters of `gp`, fitted on `data` (means, covariances,
    /// targets) when there is any.
    pub(crate) fn from_gp(
        gp: &Gp<SquaredExponential>,
        data: Option<(&Inputs, &[f64])>,
    ) -> Result<Self> {
        let fitted = match data {
            Some((inputs, targets)) if !targets.is_empty() => Some(gp.fit(inputs, targets)?),
            _ => None,
        };
        Ok(GaussianProcess::from_parts(gp, fitted, None))
    }

    /// A model holding `fitted` as it is (no refit), with the learning `report` if any.
    pub(crate) fn from_fitted(
        fitted: FittedGp<SquaredExponential>,
        report: Option<LearnReport>,
    ) -> Self {
        let gp = fitted.gp().clone();
        GaussianProcess::from_parts(&gp, Some(fitted), report)
    }

    /// The hyperparameters of `gp` with the given posterior and report.
    fn from_parts(
        gp: &Gp<SquaredExponential>,
        fitted: Option<FittedGp<SquaredExponential>>,
        report: Option<LearnReport>,
    ) -> Self {
        GaussianProcess {
            lengthscale: gp.kernel().lengthscales().to_vec(),
            signal_std: gp.kernel().signal_std(),
            noise_std: gp.noise_std(),
            mean: gp.mean(),
            mean_policy: gp.mean_policy(),
            diagonal: gp.diagonal(),
            fitted,
            report,
        }
    }
}
