//! `uibo.Planner`: the ask/tell [`uibo_core::Planner`] with the SE kernel, built from a
//! `uibo.GaussianProcess`; `suggest` returns a `uibo.Suggestion`.
//!
//! The Python class `uibo.Planner` (python/uibo/planner.py) derives from this one and keeps the
//! old positional signature for one release, with a `DeprecationWarning`.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use uibo_core::planner::{AcquisitionKind, Method, RelearnPolicy};
use uibo_core::safety::SafetyMode;
use uibo_core::{LearnOptions, PlannerConfig, SafetyOptions, SquaredExponential};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result, extract_count, extract_usize};
use crate::gp::GaussianProcess;

/// The ask/tell planner: `suggest` where to go next, `observe` what was felt there.
#[pyclass(module = "uibo._uibo", name = "Planner", subclass)]
pub struct Planner {
    inner: uibo_core::Planner<SquaredExponential>,
}

/// What `Planner.suggest` returns: the target, its acquisition value and, with safety on, the
/// path's risk and whether it is safe.
#[pyclass(module = "uibo", name = "Suggestion", frozen)]
pub struct Suggestion {
    inner: uibo_core::Suggestion,
}

#[pymethods]
impl Suggestion {
    /// Where to go next `(d,)`, inside the bounds.
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.inner.target)
    }

    /// The acquisition value at the target (0 before any observation).
    #[getter]
    fn value(&self) -> f64 {
        self.inner.value
    }

    /// With safety on, the path's risk `max_t m(Q_t) + β sqrt(v(Q_t))`; else `None`.
    #[getter]
    fn risk(&self) -> Option<f64> {
        self.inner.risk
    }

    /// `False` only when safety is on and no candidate path was safe (the target is then the
    /// least risky candidate).
    #[getter]
    fn safe(&self) -> bool {
        self.inner.safe
    }

    fn __repr__(&self) -> String {
        let target: Vec<String> = self
            .inner
            .target
            .iter()
            .map(|v| format!("{v:.6}"))
            .collect();
        let risk = match self.inner.risk {
            Some(r) => format!("{r:.6}"),
            None => "None".into(),
        };
        format!(
            "Suggestion(target=[{}], value={:.6}, risk={risk}, safe={})",
            target.join(", "),
            self.inner.value,
            if self.inner.safe { "True" } else { "False" }
        )
    }
}

/// Reads a `uibo.SafetyOptions` (or any object with its attributes) into the Rust settings.
fn safety_options(obj: &Bound<'_, PyAny>) -> Result<SafetyOptions> {
    let get = |name: &str| {
        obj.getattr(name).map_err(|_| {
            Error::Value(format!(
                "safety must be a uibo.SafetyOptions (threshold, beta, samples, mode, weight); \
                 {} has no attribute {name:?}",
                obj.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        })
    };
    let float = |name: &str| -> Result<f64> {
        get(name)?
            .extract::<f64>()
            .map_err(|_| Error::Value(format!("safety.{name} must be a number")))
    };
    let mode: String = get("mode")?
        .extract()
        .map_err(|_| Error::Value("safety.mode must be \"forbid\" or \"penalty\"".into()))?;
    let mode = match mode.as_str() {
        "forbid" => SafetyMode::Forbid,
        "penalty" => SafetyMode::Penalty {
            weight: float("weight")?,
        },
        other => {
            return Err(Error::Value(format!(
                "safety.mode must be \"forbid\" or \"penalty\", got {other:?}"
            )));
        }
    };
    let options = SafetyOptions {
        threshold: float("threshold")?,
        beta: float("beta")?,
        samples: extract_usize(&get("samples")?, "safety.samples")?,
        mode,
    };
    options.check()?;
    Ok(options)
}

/// The query covariance `Σ_x`: a number (isotropic variance), `(d,)` variances or `(d, d)`.
fn query_covariance(obj: &Bound<'_, PyAny>, dim: usize) -> Result<nalgebra::DMatrix<f64>> {
    if let Ok(v) = obj.extract::<f64>() {
        return Ok(nalgebra::DMatrix::from_diagonal_element(dim, dim, v));
    }
    convert::covariance(Some(obj), dim, "query_cov")
}

#[pymethods]
impl Planner {
    #[new]
    #[pyo3(signature = (
        model,
        bounds,
        *,
        method="uibo",
        acquisition="ducb",
        kappa=10.0,
        gamma=1.0,
        query_cov=None,
        safety=None,
        seed=None,
        xi=0.01,
        unscented_k=1.0,
        relearn_every=None,
        candidates=None,
    ),
    text_signature = "(model, bounds, *, method='uibo', acquisition='ducb', kappa=10.0, \
                      gamma=1.0, query_cov=0.01, safety=None, seed=0, xi=0.01, unscented_k=1.0, \
                      relearn_every=None, candidates=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &Bound<'_, PyAny>,
        bounds: &Bound<'_, PyAny>,
        method: &str,
        acquisition: &str,
        kappa: f64,
        gamma: f64,
        query_cov: Option<&Bound<'_, PyAny>>,
        safety: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        xi: f64,
        unscented_k: f64,
        relearn_every: Option<&Bound<'_, PyAny>>,
        candidates: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let model = model.cast::<GaussianProcess>().map_err(|_| {
            Error::Python(pyo3::exceptions::PyTypeError::new_err(format!(
                "model must be a uibo.GaussianProcess, got {}",
                model
                    .get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            )))
        })?;
        let model = model.borrow();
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
        let data = model.fitted().ok();
        if let Some(f) = data
            && f.gp().dim() != dim
        {
            return Err(Error::Shape(format!(
                "the model is fitted in {} dimensions but bounds has {dim} rows",
                f.gp().dim()
            )));
        }
        let gp = match data {
            Some(f) => f.gp().clone(),
            None => model.prior(dim)?,
        };
        let mut config = PlannerConfig::new(gp.clone(), bounds)
            .with_method(method.parse::<Method>()?)
            .with_acquisition(acquisition.parse::<AcquisitionKind>()?);
        if let Some(cov) = query_cov.filter(|o| !o.is_none()) {
            config.query_covariance = query_covariance(cov, dim)?;
        }
        config.kappa = kappa;
        config.gamma = gamma;
        config.xi = xi;
        config.unscented_k = unscented_k;
        if let Some(seed) = seed.filter(|o| !o.is_none()) {
            config.seed = extract_count(seed, "seed")?;
        }
        if let Some(safety) = safety.filter(|o| !o.is_none()) {
            config = config.with_safety(safety_options(safety)?);
        }
        if let Some(every) = relearn_every.filter(|o| !o.is_none()) {
            let every = extract_usize(every, "relearn_every")?;
            config = config.with_learning(LearnOptions::for_gp(&gp), RelearnPolicy::Every(every));
        }
        if let Some(c) = candidates.filter(|o| !o.is_none()) {
            config.optimiser.candidates = extract_usize(c, "candidates")?;
        }
        let mut inner = uibo_core::Planner::new(config)?;
        // The model's data (if any) become the planner's first observations.
        if let Some(f) = data {
            let (inputs, targets) = (f.inputs().clone(), f.targets().to_vec());
            crate::threads::run(py, || -> uibo_core::Result<()> {
                for (i, &y) in targets.iter().enumerate() {
                    if let Some(g) = inputs.gaussian(i) {
                        inner.observe_with_covariance(g.mean(), &g.cov_matrix(), y)?;
                    }
                }
                Ok(())
            })?;
        }
        Ok(Planner { inner })
    }

    /// The next target from the location estimate (and its covariance, read by path-aware
    /// safety under UIBO), as a `Suggestion`.
    #[pyo3(signature = (estimate, estimate_cov=None))]
    fn suggest(
        &self,
        py: Python<'_>,
        estimate: &Bound<'_, PyAny>,
        estimate_cov: Option<&Bound<'_, PyAny>>,
    ) -> Result<Suggestion> {
        let here = convert::vector(estimate, "estimate")?;
        let planner = &self.inner;
        let s = match estimate_cov.filter(|o| !o.is_none()) {
            Some(cov) => {
                let cov = convert::covariance(Some(cov), here.len(), "estimate_cov")?;
                crate::threads::run(py, || planner.suggest_with_covariance(&here, &cov))?
            }
            None => crate::threads::run(py, || planner.suggest(&here))?,
        };
        Ok(Suggestion { inner: s })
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

    /// A new `GaussianProcess` with the planner's current hyperparameters, fitted on its
    /// observations (uncertain inputs kept); changing it does not change the planner.
    #[getter]
    fn model(&self, py: Python<'_>) -> Result<GaussianProcess> {
        let gp = self.inner.gp().clone();
        let (inputs, targets) = self.inner.observations();
        let (inputs, targets) = (inputs.clone(), targets.to_vec());
        crate::threads::run(py, || {
            GaussianProcess::from_gp(&gp, Some((&inputs, &targets)))
        })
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
            "Planner(method={:?}, acquisition={:?}, dim={}, n_observations={}, safety={})",
            c.method.to_string(),
            c.acquisition.to_string(),
            self.inner.gp().dim(),
            self.inner.len(),
            if c.safety.is_some() { "on" } else { "None" }
        )
    }
}
