//! `uibo.Planner`: the ask/tell [`uibo_core::Planner`] with the SE kernel.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use uibo_core::kernel::Diagonal;
use uibo_core::planner::{AcquisitionKind, Method, RelearnPolicy};
use uibo_core::{GpParams, LearnOptions, PlannerConfig, SquaredExponential};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result, extract_count, extract_usize};

/// The ask/tell planner: `suggest` where to go next, `observe` what was felt there.
#[pyclass(module = "uibo", name = "Planner")]
pub struct Planner {
    inner: uibo_core::Planner<SquaredExponential>,
}

#[pymethods]
impl Planner {
    #[new]
    #[pyo3(signature = (
        bounds,
        method="uibo",
        acquisition="ducb",
        kappa=10.0,
        gamma=1.0,
        query_std=0.1,
        lengthscale=None,
        signal_std=1.0,
        noise_std=0.1,
        mean=0.0,
        seed=None,
        *,
        xi=0.01,
        unscented_k=1.0,
        diagonal="same-input",
        relearn_every=None,
        candidates=None,
    ),
    text_signature = "(bounds, method='uibo', acquisition='ducb', kappa=10.0, gamma=1.0, \
                      query_std=0.1, lengthscale=0.1, signal_std=1.0, noise_std=0.1, mean=0.0, \
                      seed=0, *, xi=0.01, unscented_k=1.0, diagonal='same-input', \
                      relearn_every=None, candidates=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        bounds: &Bound<'_, PyAny>,
        method: &str,
        acquisition: &str,
        kappa: f64,
        gamma: f64,
        query_std: f64,
        lengthscale: Option<&Bound<'_, PyAny>>,
        signal_std: f64,
        noise_std: f64,
        mean: f64,
        seed: Option<&Bound<'_, PyAny>>,
        xi: f64,
        unscented_k: f64,
        diagonal: &str,
        relearn_every: Option<&Bound<'_, PyAny>>,
        candidates: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let box_ = convert::matrix(bounds, "bounds")?;
        if box_.ncols() != 2 {
            return Err(Error::Shape(format!(
                "bounds must have shape (d, 2) (lower, upper per coordinate), got ({}, {})",
                box_.nrows(),
                box_.ncols()
            )));
        }
        let bounds: Vec<(f64, f64)> = (0..box_.nrows())
            .map(|q| (box_[(q, 0)], box_[(q, 1)]))
            .collect();
        let dim = bounds.len();
        let lengthscale = match lengthscale {
            Some(l) => convert::vector(l, "lengthscale")?,
            None => vec![0.1],
        };
        let kernel = convert::se_kernel(&lengthscale, signal_std, dim)?;
        let gp = GpParams::new(kernel, noise_std)
            .with_mean(mean)
            .with_diagonal(diagonal.parse::<Diagonal>()?)
            .check()?;
        let mut config = PlannerConfig::new(gp.clone(), bounds)
            .with_method(method.parse::<Method>()?)
            .with_acquisition(acquisition.parse::<AcquisitionKind>()?)
            .with_query_std(query_std)?;
        config.kappa = kappa;
        config.gamma = gamma;
        config.xi = xi;
        config.unscented_k = unscented_k;
        if let Some(seed) = seed {
            config.seed = extract_count(seed, "seed")?;
        }
        if let Some(every) = relearn_every.filter(|o| !o.is_none()) {
            let every = extract_usize(every, "relearn_every")?;
            config = config.with_learning(LearnOptions::for_gp(&gp), RelearnPolicy::Every(every));
        }
        if let Some(c) = candidates.filter(|o| !o.is_none()) {
            config.optimiser.candidates = extract_usize(c, "candidates")?;
        }
        Ok(Planner {
            inner: uibo_core::Planner::new(config)?,
        })
    }

    /// The next target `(d,)` from the location estimate (and its covariance, read by
    /// path-aware safety under UIBO).
    #[pyo3(signature = (estimate, estimate_cov=None))]
    fn suggest<'py>(
        &self,
        py: Python<'py>,
        estimate: &Bound<'py, PyAny>,
        estimate_cov: Option<&Bound<'py, PyAny>>,
    ) -> Result<Bound<'py, PyArray1<f64>>> {
        let here = convert::vector(estimate, "estimate")?;
        let planner = &self.inner;
        let s = match estimate_cov.filter(|o| !o.is_none()) {
            Some(cov) => {
                let cov = convert::covariance(Some(cov), here.len(), "estimate_cov")?;
                crate::threads::run(py, || planner.suggest_with_covariance(&here, &cov))?
            }
            None => crate::threads::run(py, || planner.suggest(&here))?,
        };
        Ok(to_array1(py, &s.target))
    }

    /// Adds the observation `y` felt at `N(x, x_cov)` (`x_cov` `None`, `(d,)` variances or
    /// `(d, d)`); may relearn hyperparameters (see `relearn_every`).
    #[pyo3(signature = (x, y, x_cov=None))]
    fn observe(
        &mut self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        y: &Bound<'_, PyAny>,
        x_cov: Option<&Bound<'_, PyAny>>,
    ) -> Result<()> {
        let mean = convert::vector(x, "x")?;
        let value = convert::scalar(y, "y")?;
        let cov = convert::covariance(x_cov, mean.len(), "x_cov")?;
        let planner = &mut self.inner;
        crate::threads::run(py, || planner.observe_with_covariance(&mean, &cov, value))?;
        Ok(())
    }

    /// Posterior `(mean, std)` (latent std) of the planner's GP at `N(X[i], X_cov[i])`.
    #[pyo3(signature = (X, X_cov=None))]
    #[allow(non_snake_case)]
    fn posterior<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        X_cov: Option<&Bound<'py, PyAny>>,
    ) -> Result<Bound<'py, PyTuple>> {
        let fitted = self
            .inner
            .posterior()
            .ok_or_else(|| Error::NotFitted("the planner has no observations yet".into()))?;
        let queries = convert::inputs(X, X_cov)?;
        let p = crate::threads::run(py, || fitted.predict(&queries))?;
        let mean = to_array1(py, p.mean.as_slice()).into_any();
        let std = to_array1(py, p.latent_std().as_slice()).into_any();
        Ok(PyTuple::new(py, [mean, std])?)
    }

    /// The acquisition `suggest` maximises from `estimate`, at the rows of `points` `(m, d)`.
    fn acquisition_values<'py>(
        &self,
        py: Python<'py>,
        estimate: &Bound<'py, PyAny>,
        points: &Bound<'py, PyAny>,
    ) -> Result<Bound<'py, PyArray1<f64>>> {
        let here = convert::vector(estimate, "estimate")?;
        let points = convert::matrix(points, "points")?;
        let planner = &self.inner;
        let values = crate::threads::run(py, || planner.acquisition_values(&here, &points))?;
        Ok(to_array1(py, &values))
    }

    /// Re-estimates the hyperparameters now (only with `relearn_every` set); returns whether
    /// it did.
    fn relearn(&mut self, py: Python<'_>) -> Result<bool> {
        let planner = &mut self.inner;
        Ok(crate::threads::run(py, || planner.relearn())?.is_some())
    }

    /// Number of observations.
    #[getter]
    fn n_observations(&self) -> usize {
        self.inner.len()
    }

    /// The dimension `d`.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.gp().dim()
    }

    /// `"bo"`, `"ubo"` or `"uibo"`.
    #[getter]
    fn method(&self) -> String {
        self.inner.config().method.to_string()
    }

    /// `"ducb"`, `"es"`, `"ucb"` or `"ei"`.
    #[getter]
    fn acquisition(&self) -> String {
        self.inner.config().acquisition.to_string()
    }

    /// The current hyperparameters by name (natural units).
    #[getter]
    fn hyperparameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let gp = self.inner.gp();
        let d = PyDict::new(py);
        for (name, log_value) in gp.param_names().iter().zip(gp.log_params()) {
            d.set_item(name, log_value.exp())?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "Planner(method={:?}, acquisition={:?}, dim={}, n_observations={})",
            c.method.to_string(),
            c.acquisition.to_string(),
            self.inner.gp().dim(),
            self.inner.len()
        )
    }
}
