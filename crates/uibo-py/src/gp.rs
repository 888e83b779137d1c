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
/// `lengthscale` is one float (isotropic in whatever dimension `X` has) or one per dimension.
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

    /// Fits to `y[i]` observed at `N(X[i], X_cov[i])`; returns self.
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

    /// Posterior mean at `N(X[i], X_cov[i])`, with the latent std or covariance if asked.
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

    /// Adds one observation `y` at `N(x, x_cov)` in O(n²) (the first one fits).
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

    /// The log marginal likelihood of the data; with `eval_gradient`, also its gradient with
    /// respect to `log(lengthscale…), log(signal_std), log(noise_std)`.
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

    /// Learns the hyperparameters by maximising the log marginal likelihood; returns self.
    ///
    /// `bounds` maps hyperparameter names (`"lengthscale"`, `"lengthscale[q]"`, `"signal_std"`,
    /// `"noise_std"`) to `(lower, upper)`; `fixed` names those held at their current value.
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
        let mut options = LearnOptions::for_gp(&gp).with_learner(method.parse::<Learner>()?);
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
            options = options.bound(&gp, &name, lower, upper)?;
        }
        for name in fixed.unwrap_or_default() {
            options = options.fix(&gp, &name)?;
        }
        let (posterior, report) =
            crate::threads::run(py, || gp.learn(&inputs, &targets, &options))?;
        slf.adopt(posterior.gp());
        slf.fitted = Some(posterior);
        slf.report = Some(report);
        Ok(slf)
    }

    /// The lengthscales, one per dimension (one entry if isotropic and not fitted yet).
    #[getter]
    fn lengthscale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        match &self.fitted {
            Some(f) => to_array1(py, f.gp().kernel().lengthscales()),
            None => to_array1(py, &self.lengthscale),
        }
    }

    /// The signal standard deviation `sf`.
    #[getter]
    fn signal_std(&self) -> f64 {
        self.signal_std
    }

    /// The observation-noise standard deviation `sn`.
    #[getter]
    fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// The constant prior mean `m0`; with `mean="optimal"`, the fitted model's GLS estimate
    /// `1ᵀ K_y⁻¹ y / 1ᵀ K_y⁻¹ 1` (0 before fit).
    #[getter]
    fn mean(&self) -> f64 {
        match (&self.fitted, self.mean_policy) {
            (Some(f), MeanPolicy::Optimal) => f.mean(),
            _ => self.mean,
        }
    }

    /// `"fixed"` (the prior mean is the `mean` given) or `"optimal"` (estimated at every fit).
    #[getter]
    fn mean_policy(&self) -> &'static str {
        mean_policy_name(self.mean_policy)
    }

    /// The diagonal convention: `"same-input"` or `"embedding"`.
    #[getter]
    fn diagonal(&self) -> String {
        self.diagonal.to_string()
    }

    /// Hyperparameters by name, natural units (the order of the LML gradient).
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

    /// Input dimension (`None` before fit).
    #[getter]
    fn n_features(&self) -> Option<usize> {
        self.fitted.as_ref().map(|f| f.gp().dim())
    }

    /// What the last `optimize` achieved (`None` if the data or hyperparameters changed since).
    #[getter]
    fn optimization_report<'py>(&self, py: Python<'py>) -> Result<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.report else {
            return Ok(None);
        };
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
        Ok(Some(d))
    }

    /// The training data `(X, X_cov, y)`: means `(n, d)`, covariances `(n, d, d)`, targets.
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
fn targets(y: &Bound<'_, PyAny>, n: usize) -> Result<Vec<f64>> {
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
        Ok(GaussianProcess {
            lengthscale: gp.kernel().lengthscales().to_vec(),
            signal_std: gp.kernel().signal_std(),
            noise_std: gp.noise_std(),
            mean: gp.mean(),
            mean_policy: gp.mean_policy(),
            diagonal: gp.diagonal(),
            fitted,
            report: None,
        })
    }
}

impl GaussianProcess {
    /// A model holding `fitted` as it is (no refit), with the learning `report` if any.
    pub(crate) fn from_fitted(
        fitted: FittedGp<SquaredExponential>,
        report: Option<LearnReport>,
    ) -> Self {
        let gp = fitted.gp();
        GaussianProcess {
            lengthscale: gp.kernel().lengthscales().to_vec(),
            signal_std: gp.kernel().signal_std(),
            noise_std: gp.noise_std(),
            mean: gp.mean(),
            mean_policy: gp.mean_policy(),
            diagonal: gp.diagonal(),
            report,
            fitted: Some(fitted),
        }
    }
}
