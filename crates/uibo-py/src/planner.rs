//! `uibo.Planner`: the ask/tell [`uibo_core::Planner`] with the SE kernel, built from a
//! `uibo.GaussianProcess`; `suggest` returns a `uibo.Suggestion`.
//!
//! The Python class `uibo.Planner` (python/uibo/planner.py) derives from this one and keeps the
//! old positional signature for one release, with a `DeprecationWarning`.

use std::sync::{Arc, Mutex};

use nalgebra::DMatrix;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use uibo_core::arrival::{ArrivalCovariance, ArrivalModel};
use uibo_core::planner::{AcquisitionKind, Information, Method, RelearnPolicy};
use uibo_core::safety::SafetyMode;
use uibo_core::surrogate::Surrogate;
use uibo_core::{LearnOptions, PlannerConfig, SafetyOptions, SquaredExponential};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result, extract_count, extract_usize};
use crate::gp::GaussianProcess;

/// The ask/tell planner: :meth:`suggest` where to go next, :meth:`observe` what was felt there.
///
/// This native class is the base of :class:`uibo.Planner`, which documents the constructor's
/// parameters and adds the deprecated signature of earlier releases; use that one.
///
/// See Also
/// --------
/// uibo.Planner : The public planner.
#[pyclass(module = "uibo._uibo", name = "Planner", subclass)]
pub struct Planner {
    inner: uibo_core::Planner<SquaredExponential>,
    /// The Python arrival model, if any (its first error is raised by the call that met it).
    arrival: Option<Arc<PyArrival>>,
}

/// A Python callable as an arrival model: `arrival(estimate, estimate_cov, target)` returns a
/// `(d, d)` covariance (both `Σ_q` and `Σ_e`) or a pair `(query_cov, estimate_cov)`. An
/// exception or a malformed result is kept (the first one) and the model answers NaN, which
/// the planner refuses; the Python call then raises the kept error.
#[derive(Debug)]
struct PyArrival {
    func: Py<PyAny>,
    dim: usize,
    error: Mutex<Option<PyErr>>,
    /// The last answer, `(from, from_cov, target) → (Σ_q, Σ_e)` (the planner asks for both).
    last: Mutex<Option<ArrivalAnswer>>,
}

type ArrivalAnswer = (Vec<f64>, Vec<f64>, Vec<f64>, DMatrix<f64>, DMatrix<f64>);

impl PyArrival {
    fn answer(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        if let Ok(last) = self.last.lock()
            && let Some((f, c, t, q, e)) = last.as_ref()
            && f == from
            && c == from_cov.as_slice()
            && t == target
        {
            return (q.clone(), e.clone());
        }
        let nan = DMatrix::from_element(self.dim, self.dim, f64::NAN);
        let result = Python::attach(|py| -> PyResult<(DMatrix<f64>, DMatrix<f64>)> {
            let args = (
                PyArray1::from_slice(py, from),
                convert::to_array2(py, from_cov),
                PyArray1::from_slice(py, target),
            );
            let out = self.func.bind(py).call1(args)?;
            let read = |o: &Bound<'_, PyAny>, what: &str| {
                convert::covariance(Some(o), self.dim, what).map_err(PyErr::from)
            };
            if let Ok(pair) = out.cast::<PyTuple>() {
                if pair.len() != 2 {
                    return Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "arrival must return a (d, d) covariance or a pair (query_cov, \
                         estimate_cov), got a tuple of {}",
                        pair.len()
                    )));
                }
                Ok((
                    read(&pair.get_item(0)?, "arrival query_cov")?,
                    read(&pair.get_item(1)?, "arrival estimate_cov")?,
                ))
            } else {
                let c = read(&out, "arrival covariance")?;
                Ok((c.clone(), c))
            }
        });
        match result {
            Ok((q, e)) => {
                if let Ok(mut last) = self.last.lock() {
                    *last = Some((
                        from.to_vec(),
                        from_cov.as_slice().to_vec(),
                        target.to_vec(),
                        q.clone(),
                        e.clone(),
                    ));
                }
                (q, e)
            }
            Err(err) => {
                if let Ok(mut slot) = self.error.lock()
                    && slot.is_none()
                {
                    *slot = Some(err);
                }
                (nan.clone(), nan)
            }
        }
    }

    /// The kept error, if any (taken, so the next call starts clean).
    fn take_error(&self) -> Option<PyErr> {
        self.error.lock().ok().and_then(|mut e| e.take())
    }
}

impl ArrivalCovariance for PyArrival {
    fn dim(&self) -> usize {
        self.dim
    }

    fn arrival_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64> {
        self.answer(from, from_cov, target).1
    }

    fn query_covariance(
        &self,
        from: &[f64],
        from_cov: &DMatrix<f64>,
        target: &[f64],
    ) -> DMatrix<f64> {
        self.answer(from, from_cov, target).0
    }
}

impl Planner {
    /// `result`, unless the Python arrival model raised meanwhile: then its error.
    fn checked<T>(&self, result: uibo_core::Result<T>) -> Result<T> {
        if let Some(err) = self.arrival.as_ref().and_then(|a| a.take_error()) {
            return Err(Error::Python(err));
        }
        Ok(result?)
    }
}

/// A target suggested by :meth:`Planner.suggest`.
///
/// Its acquisition value and, with path-aware safety on, the risk of the straight path to it and
/// whether that path is safe. Suggestions are made by the planner only (the class has no public
/// constructor) and are immutable.
///
/// Attributes
/// ----------
/// target : ndarray of shape (d,)
///     Where to go next, inside the bounds.
/// value : float
///     The acquisition value at the target.
/// risk : float or None
///     The path's risk with safety on, else ``None``.
/// safe : bool
///     Whether the path is safe (always true without safety).
///
/// See Also
/// --------
/// Planner.suggest : Makes suggestions.
/// SafetyOptions : Path-aware safety.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
/// >>> s = planner.suggest([0.5, 0.5])
/// >>> s.target.tolist(), s.value, s.risk, s.safe
/// ([0.5, 0.5], 0.0, None, True)
#[pyclass(module = "uibo", name = "Suggestion", frozen)]
pub struct Suggestion {
    inner: uibo_core::Suggestion,
}

#[pymethods]
impl Suggestion {
    /// Where to go next, an array of shape ``(d,)`` inside the bounds.
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.inner.target)
    }

    /// The acquisition value at the target (0 before any observation).
    #[getter]
    fn value(&self) -> f64 {
        self.inner.value
    }

    /// The risk of the path to the target with safety on, else ``None``.
    ///
    /// The largest upper confidence bound of the cost along the path,
    /// ``max_t m(Q_t) + β sqrt(v(Q_t))`` (see :class:`SafetyOptions`).
    #[getter]
    fn risk(&self) -> Option<f64> {
        self.inner.risk
    }

    /// Whether the path to the target is safe (``risk`` at most the threshold).
    ///
    /// ``False`` only when safety is on and no candidate path was safe: the target is then the
    /// least risky candidate.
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
        arrival=None,
        information="variance",
        reference_points=None,
        sparse_above=Some(10_000),
    ),
    text_signature = "(model, bounds, *, method='uibo', acquisition='ducb', kappa=10.0, \
                      gamma=1.0, query_cov=0.01, safety=None, seed=0, xi=0.01, unscented_k=1.0, \
                      relearn_every=None, candidates=None, arrival=None, information='variance', \
                      reference_points=256, sparse_above=10000)"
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
        arrival: Option<&Bound<'_, PyAny>>,
        information: &str,
        reference_points: Option<&Bound<'_, PyAny>>,
        sparse_above: Option<i64>,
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
        config.information = information.parse::<Information>()?;
        if let Some(r) = reference_points.filter(|o| !o.is_none()) {
            config.reference_points = extract_usize(r, "reference_points")?;
        }
        config.sparse = match sparse_above {
            None => None,
            Some(n) if n >= 1 => Some(uibo_core::planner::SparseSwitch {
                above: usize::try_from(n).unwrap_or(usize::MAX),
                ..uibo_core::planner::SparseSwitch::default()
            }),
            Some(n) => {
                return Err(Error::Value(format!(
                    "sparse_above must be a positive integer or None, got {n}"
                )));
            }
        };
        let arrival = match arrival.filter(|o| !o.is_none()) {
            None => None,
            Some(f) if f.is_callable() => Some(Arc::new(PyArrival {
                func: f.clone().unbind(),
                dim,
                error: Mutex::new(None),
                last: Mutex::new(None),
            })),
            Some(f) => {
                return Err(Error::Python(pyo3::exceptions::PyTypeError::new_err(
                    format!(
                        "arrival must be a callable (estimate, estimate_cov, target) -> covariance, \
                     got {}",
                        f.get_type()
                            .name()
                            .map(|n| n.to_string())
                            .unwrap_or_default()
                    ),
                )));
            }
        };
        if let Some(a) = &arrival {
            config = config.with_arrival(ArrivalModel::from_arc(a.clone()));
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
        Ok(Planner { inner, arrival })
    }

    /// Suggests the next target from the location estimate.
    ///
    /// Parameters
    /// ----------
    /// estimate : array-like of shape (d,)
    ///     The location estimate ``x̂`` (the origin of DUCB's distance and of the safety path).
    /// estimate_cov : array-like of shape (d,) or (d, d), optional
    ///     Its covariance ``Σ_e``; path-aware safety under UIBO and an ``arrival`` model read it.
    ///
    /// Returns
    /// -------
    /// Suggestion
    ///     The target, its acquisition value, the path's risk and whether it is safe.
    ///
    /// See Also
    /// --------
    /// uibo.Planner.suggest : The public method (documented there).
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
                crate::threads::run(py, || planner.suggest_with_covariance(&here, &cov))
            }
            None => crate::threads::run(py, || planner.suggest(&here)),
        };
        Ok(Suggestion {
            inner: self.checked(s)?,
        })
    }

    /// Adds the observation ``y`` felt at the uncertain location ``N(x, x_cov)``.
    ///
    /// The GP is updated in O(n²) (the first observation fits); with ``relearn_every`` set, the
    /// hyperparameters are then relearnt (maximum marginal likelihood) after every that many
    /// observations.
    ///
    /// Parameters
    /// ----------
    /// x : array-like of shape (d,)
    ///     The location estimate where the observation was made (typically the estimate reached
    ///     after going to a suggested target).
    /// y : float
    ///     The observed value (a single number), e.g. the vibration felt.
    /// x_cov : array-like of shape (d,) or (d, d), default=None
    ///     Covariance of the location: ``None`` (a point), variances ``(d,)`` or a full matrix.
    ///     The GP of UIBO uses it; those of BO and UBO are fitted on the means (the paper's
    ///     baselines), and :attr:`model` keeps it either way.
    ///
    /// Raises
    /// ------
    /// ShapeError
    ///     ``y`` is not a single number, or ``x`` does not have the planner's dimension.
    /// InvalidInputError
    ///     A value is not finite, or ``x_cov`` is not symmetric positive semi-definite.
    ///
    /// See Also
    /// --------
    /// Planner.suggest : Where to observe next.
    /// GaussianProcess.add : The same for a model.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
    /// >>> planner.observe([0.5, 0.5], 3.2, x_cov=[0.005, 0.005])
    /// >>> planner.n_observations
    /// 1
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

    /// Brings the cache of the candidate scan up to date with every observation.
    ///
    /// :meth:`suggest` keeps the posterior at its fixed candidates and extends it by one row
    /// per new observation (O(n q) each). ``prepare`` does that ahead of time, for instance
    /// while the robot drives, so that the next :meth:`suggest` pays only for the observations
    /// added after it. The suggestions are the same, to the bit, with or without it. It does
    /// nothing before the first observation, on the sparse GP, or when the queries move with
    /// the target (an ``arrival`` model that depends on it, ``information="reduction"``).
    ///
    /// See Also
    /// --------
    /// Planner.suggest : The call it prepares.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
    /// >>> planner.observe([0.5, 0.5], 3.2)
    /// >>> planner.prepare()
    /// >>> len(planner.suggest([0.5, 0.5]).target)
    /// 2
    fn prepare(&self, py: Python<'_>) -> Result<()> {
        let planner = &self.inner;
        crate::threads::run(py, || planner.prepare())?;
        Ok(())
    }

    /// Predicts the posterior of the planner's GP at the inputs ``N(X[i], X_cov[i])``.
    ///
    /// This is the posterior the acquisition reads: under BO and UBO it is fitted on the means
    /// of the observations.
    ///
    /// Parameters
    /// ----------
    /// X : array-like of shape (n, d)
    ///     Means of the queries.
    /// X_cov : array-like of shape (n, d) or (n, d, d), default=None
    ///     Their covariances (``None``: points).
    ///
    /// Returns
    /// -------
    /// mean : ndarray of shape (n,)
    ///     Posterior mean at each query.
    /// std : ndarray of shape (n,)
    ///     Posterior latent standard deviation (without the observation noise).
    ///
    /// Raises
    /// ------
    /// NotFittedError
    ///     The planner has no observations yet.
    ///
    /// See Also
    /// --------
    /// GaussianProcess.predict : The same for a model.
    /// Planner.model : The planner's GP as a model.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
    /// >>> planner.observe([0.5, 0.5], 3.2)
    /// >>> mean, std = planner.posterior([[0.5, 0.5], [0.9, 0.1]])
    /// >>> mean.shape
    /// (2,)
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

    /// Evaluates the acquisition that :meth:`suggest` maximises at given points.
    ///
    /// Parameters
    /// ----------
    /// estimate : array-like of shape (d,)
    ///     The location estimate ``x̂`` (the origin of DUCB's distance term).
    /// points : array-like of shape (m, d)
    ///     The targets at which to evaluate the acquisition.
    /// estimate_cov : array-like of shape (d,) or (d, d), optional
    ///     The estimate's covariance, as given to :meth:`suggest` (an ``arrival`` model reads
    ///     it; ``None`` is zero).
    ///
    /// Returns
    /// -------
    /// ndarray of shape (m,)
    ///     The acquisition at each point (larger is better; 0 before any observation).
    ///
    /// Raises
    /// ------
    /// ShapeError
    ///     ``estimate`` or ``points`` does not have the planner's dimension.
    ///
    /// See Also
    /// --------
    /// Planner.suggest : Maximises this acquisition.
    ///
    /// Notes
    /// -----
    /// For DUCB (the paper's acquisition) the value at a target ``x`` is
    /// ``-m(Q(x)) + κ sqrt(v(Q(x))) - γ ||x - x̂||``, with ``Q(x)`` the query of the method:
    /// the distribution ``N(x, Σ_x)`` (UIBO), the average over its sigma points (UBO) or the point
    /// ``x`` (BO). Vibration is a cost, so low means are good.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> planner = uibo.Planner(uibo.GaussianProcess(lengthscale=0.1), [[0.0, 1.0], [0.0, 1.0]])
    /// >>> planner.observe([0.5, 0.5], 3.2)
    /// >>> planner.acquisition_values([0.5, 0.5], [[0.2, 0.2], [0.8, 0.8]]).shape
    /// (2,)
    #[pyo3(signature = (estimate, points, estimate_cov=None))]
    fn acquisition_values<'py>(
        &self,
        py: Python<'py>,
        estimate: &Bound<'py, PyAny>,
        points: &Bound<'py, PyAny>,
        estimate_cov: Option<&Bound<'py, PyAny>>,
    ) -> Result<Bound<'py, PyArray1<f64>>> {
        let here = convert::vector(estimate, "estimate")?;
        let points = convert::matrix(points, "points")?;
        let dim = here.len();
        let cov = match estimate_cov.filter(|o| !o.is_none()) {
            Some(c) => convert::covariance(Some(c), dim, "estimate_cov")?,
            None => DMatrix::zeros(dim, dim),
        };
        let planner = &self.inner;
        let values = crate::threads::run(py, || {
            planner.acquisition_values_with_covariance(&here, &cov, &points)
        });
        Ok(to_array1(py, &self.checked(values)?))
    }

    /// Relearns the hyperparameters now, if the planner was built with ``relearn_every``.
    ///
    /// Returns
    /// -------
    /// bool
    ///     Whether the hyperparameters were relearnt (``False`` without ``relearn_every`` or
    ///     without observations).
    ///
    /// See Also
    /// --------
    /// GaussianProcess.optimize : Learning for a model.
    fn relearn(&mut self, py: Python<'_>) -> Result<bool> {
        let planner = &mut self.inner;
        Ok(crate::threads::run(py, || planner.relearn())?.is_some())
    }

    /// The planner's GP as a new :class:`GaussianProcess`, fitted on its observations.
    ///
    /// It has the planner's current hyperparameters and keeps the uncertain inputs; changing it
    /// does not change the planner.
    #[getter]
    fn model(&self, py: Python<'_>) -> Result<GaussianProcess> {
        let gp = self.inner.gp().clone();
        let (inputs, targets) = self.inner.observations();
        let (inputs, targets) = (inputs.clone(), targets.to_vec());
        crate::threads::run(py, || {
            GaussianProcess::from_gp(&gp, Some((&inputs, &targets)))
        })
    }

    /// A copy of the sparse GP the planner reads above ``sparse_above`` observations.
    ///
    /// A new :class:`SparseGaussianProcess` on each access; ``None`` while the planner reads
    /// the exact GP.
    #[getter]
    fn sparse_model(&self) -> Result<Option<crate::sparse::SparseGaussianProcess>> {
        match self.inner.posterior().and_then(|m| m.sparse()) {
            None => Ok(None),
            Some(m) => Ok(Some(crate::sparse::SparseGaussianProcess::from_model(
                m.clone(),
                None,
            )?)),
        }
    }

    /// Number of observations so far.
    #[getter]
    fn n_observations(&self) -> usize {
        self.inner.len()
    }

    /// The dimension ``d`` of the search box.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.gp().dim()
    }

    /// The method: ``"bo"``, ``"ubo"`` or ``"uibo"``.
    #[getter]
    fn method(&self) -> String {
        self.inner.config().method.to_string()
    }

    /// The acquisition: ``"ducb"``, ``"es"``, ``"ucb"`` or ``"ei"``.
    ///
    /// ``"lcb"`` is accepted as a synonym of ``"ucb"`` and reported as ``"ucb"``.
    #[getter]
    fn acquisition(&self) -> String {
        self.inner.config().acquisition.to_string()
    }

    /// The current hyperparameters by name, in natural units.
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
