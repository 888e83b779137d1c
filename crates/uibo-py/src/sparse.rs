//! `uibo.SparseGaussianProcess`: [`uibo_core::sparse::SparseGp`] with the SE kernel.

use pyo3::prelude::*;
use pyo3::types::PyFloat;
use pyo3::types::{PyDict, PyTuple};
use uibo_core::Inputs;
use uibo_core::kernel::Kernel;
use uibo_core::learn::LearnReport;
use uibo_core::sparse::{InducingGrid, InputModel, SparseGp};

use crate::convert::{self, to_array1, to_array2};
use crate::errors::{Error, Result};

/// A sparse GP on Gaussian (uncertain) inputs: the collapsed variational bound with inducing points.
///
/// Each training input is a distribution ``N(X[i], X_cov[i])``. The model summarises the data
/// through sums over observations against ``M`` inducing points ``Z`` (expectations of the SE
/// kernel over the inputs, full input covariances allowed), so :meth:`add` costs what the inducing
/// points near the input cost (on a regular grid, a block of a few hundred points whatever
/// ``M``), and the posterior is refreshed once, in O(M³), at the next prediction or bound.
/// Predictions are of the latent function. The numerical work runs in Rust with the GIL
/// released.
///
/// Parameters
/// ----------
/// inducing_points : array-like of shape (M, d), optional
///     The inducing points ``Z`` (distinct rows). Give these or ``grid_bounds``.
/// lengthscale : float or array-like of shape (d,)
///     The SE lengthscale: one float (isotropic) or one per dimension.
/// signal_std : float, default=1.0
///     Signal standard deviation ``sf``.
/// noise_std : float, default=0.1
///     Observation-noise standard deviation ``sn``.
/// mean : float, default=0.0
///     The constant prior mean ``m0``.
/// jitter : float, optional
///     Added to the diagonal of ``K_mm`` (default ``1e-10 sf²``; GPy adds ``1e-8``).
/// grid_bounds : sequence of (float, float), optional
///     Instead of ``inducing_points``: a regular grid over these bounds, spaced at most
///     ``spacing`` lengthscales apart along each axis (the fast path).
/// spacing : float, default=0.6
///     The grid spacing in lengthscales (with ``grid_bounds``).
/// truncation : float, default=1e-8
///     Terms of an observation below ``truncation · sf⁴`` are dropped, so that an observation
///     touches only the inducing points within about ``√(2 ln(1/truncation))`` lengthscales;
///     ``0`` keeps every term.
/// input_model : {"expected-kernel", "psi-statistics"}, default="expected-kernel"
///     The model approximated: the expected-kernel GP of :class:`GaussianProcess` (its bound
///     and predictions converge to the exact ones as the inducing points get dense), or the
///     Ψ-statistics bound of Titsias and Lawrence (GPy's, for observations of ``f`` at random
///     locations).
///
/// Attributes
/// ----------
/// inducing_points : ndarray of shape (M, d)
///     The inducing points; setting them rebuilds the model on the same observations.
/// n_samples : int
///     Number of observations.
/// lengthscale : ndarray of shape (d,)
///     The lengthscales.
/// signal_std : float
///     The signal standard deviation.
/// noise_std : float
///     The noise standard deviation.
/// optimization_report : dict or None
///     What the last :meth:`optimize` achieved.
///
/// See Also
/// --------
/// GaussianProcess : The exact model.
///
/// Notes
/// -----
/// With per-observation variances ``λ_i``, ``r = y - m0``, ``Φ = Σ_i T_i / λ_i``,
/// ``c = Σ_i Ψ1_i r_i / λ_i`` and ``A = K_mm + Φ``, the bound is ``F = -n/2 log 2π
/// - ½ Σ log λ_i - ½ Σ r_i² / λ_i + ½ log|K_mm| - ½ log|A| + ½ cᵀ A⁻¹ c - ½ Σ e_i / λ_i
/// + ½ tr(K_mm⁻¹ Φ)`` (Titsias 2009), a lower bound on the log marginal likelihood; the
/// posterior mean at a query ``q`` is ``m0 + k_qᵀ A⁻¹ c`` and its latent variance
/// ``k(q, q) - k_qᵀ (K_mm⁻¹ - A⁻¹) k_q``, with ``k_q`` the expected kernel between ``q`` and
/// ``Z``. The expected-kernel model has ``T_i = Ψ1_iᵀ Ψ1_i``, ``e_i = E[k(x_i, x_i')]`` and
/// ``λ_i = sn² + sf² - e_i``; the Ψ-statistics model (Titsias and Lawrence 2010) has
/// ``T_i = E[k(Z, x_i) k(x_i, Z)]``, ``e_i = sf²`` and ``λ_i = sn²``, and without truncation
/// equals GPy's ``SparseGPRegression(X, Y, Z, X_variance=...)`` to 1e-8.
///
/// Examples
/// --------
/// >>> import numpy as np, uibo
/// >>> Z = np.array([[0.2, 0.2], [0.5, 0.5], [0.8, 0.8]])
/// >>> gp = uibo.SparseGaussianProcess(Z, lengthscale=0.3, mean=3.0)
/// >>> gp = gp.fit([[0.1, 0.2], [0.5, 0.5]], [3.2, 2.5], X_cov=np.full((2, 2), 0.01))
/// >>> gp.add([0.8, 0.3], 3.9, x_cov=[0.01, 0.01])
/// >>> mean, std = gp.predict([[0.5, 0.5]], return_std=True)
/// >>> gp.n_samples
/// 3
#[pyclass(module = "uibo", name = "SparseGaussianProcess")]
pub struct SparseGaussianProcess {
    template: SparseGp,
    model: SparseGp,
    report: Option<LearnReport>,
}

impl SparseGaussianProcess {
    fn data(&self) -> Result<(Inputs, Vec<f64>)> {
        match self.model.observations() {
            Some((x, y)) => Ok((x.clone(), y.to_vec())),
            None => Ok((Inputs::empty(self.model.kernel().dim())?, Vec::new())),
        }
    }

    /// A fitted model (with its observations) and its learning report, as `uibo replay`
    /// returns them.
    pub(crate) fn from_model(model: SparseGp, report: Option<LearnReport>) -> Result<Self> {
        let t = &model;
        let template = match t.grid() {
            Some(g) => SparseGp::on_grid(t.kernel().clone(), t.noise_std(), t.mean(), g.clone())?,
            None => SparseGp::new(
                t.kernel().clone(),
                t.noise_std(),
                t.mean(),
                t.inducing_points().clone(),
            )?,
        }
        .with_truncation(t.truncation())?
        .with_input_model(t.input_model())?;
        Ok(SparseGaussianProcess {
            template,
            model,
            report,
        })
    }

    fn require_data(&self) -> Result<()> {
        if self.model.is_empty() {
            return Err(Error::NotFitted(
                "this SparseGaussianProcess has no data yet: call fit first".into(),
            ));
        }
        Ok(())
    }
}

#[pymethods]
impl SparseGaussianProcess {
    // The literal defaults are uibo_core::sparse::{DEFAULT_SPACING, DEFAULT_TRUNCATION}
    // (a text signature shows literals only): keep them equal.
    #[new]
    #[pyo3(signature = (
        inducing_points=None, lengthscale=None, signal_std=1.0, noise_std=0.1, mean=0.0,
        jitter=None, grid_bounds=None, spacing=0.6, truncation=1e-8,
        input_model="expected-kernel"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        inducing_points: Option<&Bound<'_, PyAny>>,
        lengthscale: Option<&Bound<'_, PyAny>>,
        signal_std: f64,
        noise_std: f64,
        mean: f64,
        jitter: Option<f64>,
        grid_bounds: Option<Vec<(f64, f64)>>,
        spacing: f64,
        truncation: f64,
        input_model: &str,
    ) -> Result<Self> {
        let input_model: InputModel = input_model.parse()?;
        let Some(lengthscale) = lengthscale else {
            return Err(Error::Value("lengthscale is required".into()));
        };
        let lengthscale = convert::vector(lengthscale, "lengthscale")?;
        let model = match (inducing_points, grid_bounds) {
            (Some(z), None) => {
                let z = convert::matrix(z, "inducing_points")?;
                let kernel = convert::se_kernel(&lengthscale, signal_std, z.ncols())?;
                SparseGp::new(kernel, noise_std, mean, z)?
            }
            (None, Some(bounds)) => {
                let kernel = convert::se_kernel(&lengthscale, signal_std, bounds.len())?;
                let grid = InducingGrid::covering(&bounds, kernel.lengthscales(), spacing)?;
                SparseGp::on_grid(kernel, noise_std, mean, grid)?
            }
            _ => {
                return Err(Error::Value(
                    "give exactly one of inducing_points and grid_bounds".into(),
                ));
            }
        };
        let model = match jitter {
            Some(j) => model.with_jitter(j)?,
            None => model,
        };
        let template = model
            .with_truncation(truncation)?
            .with_input_model(input_model)?;
        Ok(SparseGaussianProcess {
            model: template.clone(),
            template,
            report: None,
        })
    }

    /// Fits to ``y[i]`` observed at ``N(X[i], X_cov[i])``, replacing any data; returns self.
    ///
    /// Parameters
    /// ----------
    /// X : array-like of shape (n, d)
    ///     Input means.
    /// y : array-like of shape (n,)
    ///     Targets.
    /// X_cov : array-like of shape (n, d) or (n, d, d), optional
    ///     Input variances or covariances (``None``: points).
    ///
    /// Returns
    /// -------
    /// SparseGaussianProcess
    ///     This model.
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
        let targets = crate::gp::targets(y, inputs.len())?;
        let mut model = slf.template.clone();
        crate::threads::run(py, || model.add_all(&inputs, &targets))?;
        slf.model = model;
        slf.report = None;
        Ok(slf)
    }

    /// Adds one observation ``y`` at ``N(x, x_cov)``.
    ///
    /// Parameters
    /// ----------
    /// x : array-like of shape (d,)
    ///     Input mean.
    /// y : float
    ///     Target.
    /// x_cov : array-like of shape (d,) or (d, d), optional
    ///     Input variances or covariance (``None``: a point).
    #[pyo3(signature = (x, y, x_cov=None))]
    fn add(
        &mut self,
        x: &Bound<'_, PyAny>,
        y: &Bound<'_, PyAny>,
        x_cov: Option<&Bound<'_, PyAny>>,
    ) -> Result<()> {
        let input = convert::gaussian(x, x_cov, "x")?;
        let target = convert::scalar(y, "y")?;
        self.model.add(&input, target)?;
        self.report = None;
        Ok(())
    }

    /// Posterior mean at ``N(X[i], X_cov[i])``, with the latent std if asked.
    ///
    /// Parameters
    /// ----------
    /// X : array-like of shape (m, d)
    ///     Query means.
    /// X_cov : array-like of shape (m, d) or (m, d, d), optional
    ///     Query variances or covariances (``None``: points).
    /// return_std : bool, default=False
    ///     Also return the latent standard deviation.
    ///
    /// Returns
    /// -------
    /// mean : ndarray of shape (m,)
    ///     Posterior mean.
    /// std : ndarray of shape (m,)
    ///     Latent standard deviation (only with ``return_std=True``).
    #[pyo3(signature = (X, X_cov=None, return_std=false))]
    #[allow(non_snake_case)]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        X_cov: Option<&Bound<'py, PyAny>>,
        return_std: bool,
    ) -> Result<Bound<'py, PyAny>> {
        self.require_data()?;
        let queries = convert::inputs(X, X_cov)?;
        let model = &self.model;
        let (mean, var) = crate::threads::run(py, || model.predict(&queries))?;
        let mean = to_array1(py, &mean).into_any();
        if !return_std {
            return Ok(mean);
        }
        let std: Vec<f64> = var.iter().map(|v| v.max(0.0).sqrt()).collect();
        Ok(PyTuple::new(py, [mean, to_array1(py, &std).into_any()])?.into_any())
    }

    /// The collapsed variational bound, a lower bound on the log marginal likelihood.
    ///
    /// Parameters
    /// ----------
    /// eval_gradient : bool, default=False
    ///     Also return the gradient with respect to the log-hyperparameters
    ///     ``(log lengthscale…, log signal_std, log noise_std)``.
    ///
    /// Returns
    /// -------
    /// log_likelihood : float
    ///     The bound ``F`` (see Notes of the class).
    /// log_likelihood_gradient : ndarray of shape (d + 2,)
    ///     Its gradient with respect to ``log(lengthscale[0]), …, log(lengthscale[d-1]),
    ///     log(signal_std), log(noise_std)``; only with ``eval_gradient=True``.
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    #[pyo3(signature = (eval_gradient=false))]
    fn log_marginal_likelihood<'py>(
        &self,
        py: Python<'py>,
        eval_gradient: bool,
    ) -> Result<Bound<'py, PyAny>> {
        self.require_data()?;
        let model = &self.model;
        if eval_gradient {
            let (v, g) = crate::threads::run(py, || model.bound_with_gradient())?;
            let v = PyFloat::new(py, v).into_any();
            return Ok(PyTuple::new(py, [v, to_array1(py, &g).into_any()])?.into_any());
        }
        let v = crate::threads::run(py, || model.bound())?;
        Ok(PyFloat::new(py, v).into_any())
    }

    /// Learns the hyperparameters by maximising the bound; returns self.
    ///
    /// The inducing points, the mean, the jitter and the truncation are held; each evaluation
    /// recomputes the sums from the observations.
    ///
    /// Parameters
    /// ----------
    /// method : {"lbfgs", "cobyla"}, default="lbfgs"
    ///     L-BFGS on the analytic gradient, or derivative-free COBYLA.
    /// restarts : int, default=5
    ///     Extra random starts (log-uniform within the bounds).
    /// seed : int, default=0
    ///     Seed of the restarts.
    /// max_evaluations : int, default=500
    ///     Most bound evaluations per start.
    /// bounds : dict of str to (float, float), optional
    ///     ``(lower, upper)`` by hyperparameter name, as for :meth:`GaussianProcess.optimize`.
    /// fixed : sequence of str, optional
    ///     Names of the hyperparameters held at their current value.
    ///
    /// Returns
    /// -------
    /// self : SparseGaussianProcess
    ///     The refitted model (this object).
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The model has no data yet.
    /// InvalidInputError
    ///     An unknown ``method`` or hyperparameter name, or invalid bounds.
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
        slf.require_data()?;
        let options = crate::gp::learn_options(
            &slf.model,
            method,
            restarts,
            seed,
            max_evaluations,
            bounds,
            fixed,
        )?;
        let model = &slf.model;
        let (learnt, report) = crate::threads::run(py, || model.learn(&options))?;
        slf.template = slf.template.with_log_params(&learnt.log_params())?;
        slf.model = learnt;
        slf.report = Some(report);
        Ok(slf)
    }

    /// What the last :meth:`optimize` achieved, or ``None``.
    ///
    /// The dict of :attr:`GaussianProcess.optimization_report`; ``None`` before any
    /// :meth:`optimize` or once the data changed.
    #[getter]
    fn optimization_report<'py>(&self, py: Python<'py>) -> Result<Option<Bound<'py, PyDict>>> {
        self.report
            .as_ref()
            .map(|r| crate::gp::report_dict(py, r))
            .transpose()
    }

    /// The inducing points ``(M, d)``; setting them rebuilds the model on the same observations.
    #[getter]
    fn get_inducing_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_array2(py, self.model.inducing_points())
    }

    #[setter]
    fn set_inducing_points(&mut self, py: Python<'_>, value: &Bound<'_, PyAny>) -> Result<()> {
        let z = convert::matrix(value, "inducing_points")?;
        let t = &self.template;
        let template = SparseGp::new(t.kernel().clone(), t.noise_std(), t.mean(), z)?
            .with_truncation(t.truncation())?
            .with_input_model(t.input_model())?;
        let (inputs, targets) = self.data()?;
        let mut model = template.clone();
        crate::threads::run(py, || model.add_all(&inputs, &targets))?;
        self.template = template;
        self.model = model;
        self.report = None;
        Ok(())
    }

    /// The lengthscales, one per input dimension.
    #[getter]
    fn lengthscale<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_array1(py, self.model.kernel().lengthscales()).into_any()
    }

    /// The signal standard deviation ``sf``.
    #[getter]
    fn signal_std(&self) -> f64 {
        self.model.kernel().signal_std()
    }

    /// The observation-noise standard deviation ``sn``.
    #[getter]
    fn noise_std(&self) -> f64 {
        self.model.noise_std()
    }

    /// The truncation tolerance of the local terms.
    #[getter]
    fn truncation(&self) -> f64 {
        self.model.truncation()
    }

    /// The uncertain-input model approximated: ``"expected-kernel"`` or ``"psi-statistics"``.
    #[getter]
    fn input_model(&self) -> String {
        self.model.input_model().to_string()
    }

    /// Number of observations.
    #[getter]
    fn n_samples(&self) -> usize {
        self.model.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "SparseGaussianProcess(inducing_points=<{} × {}>, n_samples={})",
            self.model.inducing_points().nrows(),
            self.model.inducing_points().ncols(),
            self.model.len()
        )
    }
}
