//! `uibo.SparseGaussianProcess`: [`uibo_core::sparse::SparseGp`] with the SE kernel.

use pyo3::prelude::*;
use pyo3::types::PyTuple;
use uibo_core::sparse::SparseGp;

use crate::convert::{self, to_array1, to_array2};
use crate::errors::{Error, Result};

/// A sparse GP on Gaussian (uncertain) inputs: the collapsed variational bound with inducing points.
///
/// Each training input is a distribution ``N(X[i], X_cov[i])``. The model summarises the data
/// through sums over observations against ``M`` inducing points ``Z`` (the Ψ statistics of the
/// expected SE kernel, full input covariances allowed), so memory is O(M²) whatever the number
/// of observations, :meth:`add` costs O(M²) and predictions O(M²) per query. Predictions are of
/// the latent function. The numerical work runs in Rust with the GIL released.
///
/// Parameters
/// ----------
/// inducing_points : array-like of shape (M, d)
///     The inducing points ``Z`` (distinct rows).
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
///
/// Attributes
/// ----------
/// inducing_points : ndarray of shape (M, d)
///     The inducing points.
/// n_samples : int
///     Number of observations.
///
/// See Also
/// --------
/// GaussianProcess : The exact model.
///
/// Notes
/// -----
/// With ``A = K_mm + Ψ2 / sn²`` and ``c = Ψ1ᵀ (y - m0)``, the bound is ``F = -n/2 log(2π sn²)
/// - |y - m0|² / (2 sn²) + ½ log|K_mm| - ½ log|A| + cᵀ A⁻¹ c / (2 sn⁴) - n sf² / (2 sn²) +
/// tr(K_mm⁻¹ Ψ2) / (2 sn²)`` (Titsias 2009; Titsias and Lawrence 2010 for uncertain inputs), a
/// lower bound on the log marginal likelihood; the posterior mean at a query ``q`` is
/// ``m0 + k_qᵀ A⁻¹ c / sn²`` and its latent variance ``k(q, q) - k_qᵀ (K_mm⁻¹ - A⁻¹) k_q``, with
/// ``k_q`` the expected kernel between ``q`` and ``Z``. It equals GPy's
/// ``SparseGPRegression(X, Y, Z, X_variance=...)`` (diagonal input variances) to 1e-8.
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
}

#[pymethods]
impl SparseGaussianProcess {
    #[new]
    #[pyo3(signature = (
        inducing_points, lengthscale, signal_std=1.0, noise_std=0.1, mean=0.0, jitter=None
    ))]
    fn new(
        inducing_points: &Bound<'_, PyAny>,
        lengthscale: &Bound<'_, PyAny>,
        signal_std: f64,
        noise_std: f64,
        mean: f64,
        jitter: Option<f64>,
    ) -> Result<Self> {
        let z = convert::matrix(inducing_points, "inducing_points")?;
        let lengthscale = convert::vector(lengthscale, "lengthscale")?;
        let kernel = convert::se_kernel(&lengthscale, signal_std, z.ncols())?;
        let template = match jitter {
            Some(j) if !(j.is_finite() && j >= 0.0) => {
                return Err(Error::Value(format!(
                    "jitter must be finite and ≥ 0, got {j}"
                )));
            }
            Some(j) => SparseGp::new(kernel, noise_std, mean, z)?.with_jitter(j)?,
            None => SparseGp::new(kernel, noise_std, mean, z)?,
        };
        Ok(SparseGaussianProcess {
            model: template.clone(),
            template,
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
        Ok(slf)
    }

    /// Adds one observation ``y`` at ``N(x, x_cov)`` in O(M²).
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
        Ok(self.model.add(&input, target)?)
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
        &mut self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        X_cov: Option<&Bound<'py, PyAny>>,
        return_std: bool,
    ) -> Result<Bound<'py, PyAny>> {
        if self.model.is_empty() {
            return Err(Error::NotFitted(
                "this SparseGaussianProcess has no data yet: call fit first".into(),
            ));
        }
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
    /// Returns
    /// -------
    /// float
    ///     The bound ``F`` (see Notes of the class).
    fn log_marginal_likelihood(&mut self, py: Python<'_>) -> Result<f64> {
        if self.model.is_empty() {
            return Err(Error::NotFitted(
                "this SparseGaussianProcess has no data yet: call fit first".into(),
            ));
        }
        let model = &self.model;
        Ok(crate::threads::run(py, || model.bound())?)
    }

    /// The inducing points ``(M, d)``.
    #[getter]
    fn inducing_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_array2(py, self.model.inducing_points())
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
