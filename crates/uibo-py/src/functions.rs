//! Free functions: the expected SE kernel and the unscented sigma points.

use pyo3::prelude::*;
use pyo3::types::PyTuple;
use uibo_core::kernel::{ExpectedKernel, Kernel};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result};

/// `E[k(x_a, x_b)]` for independent `x_a ~ N(mean_a, cov_a)`, `x_b ~ N(mean_b, cov_b)` and the
/// SE kernel (an off-diagonal Gram entry). Covariances: `None`, `(d,)` variances or `(d, d)`.
#[pyfunction]
#[pyo3(signature = (mean_a, cov_a, mean_b, cov_b, lengthscale, signal_std=1.0))]
pub(crate) fn expected_se_kernel(
    mean_a: &Bound<'_, PyAny>,
    cov_a: Option<&Bound<'_, PyAny>>,
    mean_b: &Bound<'_, PyAny>,
    cov_b: Option<&Bound<'_, PyAny>>,
    lengthscale: &Bound<'_, PyAny>,
    signal_std: f64,
) -> Result<f64> {
    let a = convert::gaussian(mean_a, cov_a, "mean_a")?;
    let b = convert::gaussian(mean_b, cov_b, "mean_b")?;
    let lengthscale = convert::vector(lengthscale, "lengthscale")?;
    let kernel = convert::se_kernel(&lengthscale, signal_std, a.dim())?;
    for (what, got) in [("mean_b", b.dim()), ("lengthscale", kernel.dim())] {
        if got != a.dim() {
            return Err(Error::Core(uibo_core::Error::DimensionMismatch {
                what: format!("{what} (against mean_a)"),
                expected: a.dim(),
                got,
            }));
        }
    }
    Ok(kernel.expected(a.as_ref(), b.as_ref()))
}

/// The `2d + 1` unscented sigma points of `N(mean, cov)` (rows of a `(2d+1, d)` array) and
/// their weights, with scaling `k` (`d + k > 0`).
#[pyfunction]
#[pyo3(signature = (mean, cov, k=1.0))]
pub(crate) fn sigma_points<'py>(
    py: Python<'py>,
    mean: &Bound<'py, PyAny>,
    cov: &Bound<'py, PyAny>,
    k: f64,
) -> Result<Bound<'py, PyTuple>> {
    let mean = convert::vector(mean, "mean")?;
    let cov = convert::covariance(Some(cov), mean.len(), "cov")?;
    let (points, weights) = uibo_core::unscented::sigma_points(&mean, &cov, k)?;
    Ok(PyTuple::new(
        py,
        [
            convert::to_array2(py, &points),
            to_array1(py, &weights).into_any(),
        ],
    )?)
}
