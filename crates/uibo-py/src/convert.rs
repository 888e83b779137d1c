//! numpy (and array-like) arguments in, owned Rust values out, and back.
//!
//! Every argument is copied into owned data here, while the GIL is held, so the core calls can
//! then run with the GIL released. Shapes are checked before any nalgebra constructor sees the
//! data, so no argument can make a constructor panic.

use nalgebra::{DMatrix, DVector};
use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods, ToPyArray};
use pyo3::prelude::*;
use uibo_core::{GaussianInput, Inputs, SquaredExponential};

use crate::errors::{Error, Result};

/// A float array copied out of Python: its shape and its entries in row-major order.
pub(crate) struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl Array {
    pub(crate) fn shape_text(&self) -> String {
        match self.shape.as_slice() {
            [n] => format!("({n},)"),
            dims => format!(
                "({})",
                dims.iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

/// Copies any array-like of numbers (numpy array, list, scalar…) into an [`Array`] of `f64`.
pub(crate) fn array(obj: &Bound<'_, PyAny>, what: &str) -> Result<Array> {
    if obj.is_none() {
        return Err(Error::Value(format!(
            "{what} must be an array of numbers, got None"
        )));
    }
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, f64, AllowTypeChange>>()
        .map_err(|e| Error::Value(format!("{what} must be an array of numbers: {e}")))?;
    let view = arr.as_array();
    Ok(Array {
        shape: view.shape().to_vec(),
        data: view.iter().copied().collect(),
    })
}

/// A 2-D array `(n, d)` as an `n × d` matrix.
pub(crate) fn matrix(obj: &Bound<'_, PyAny>, what: &str) -> Result<DMatrix<f64>> {
    let a = array(obj, what)?;
    match a.shape.as_slice() {
        &[n, d] => Ok(DMatrix::from_row_slice(n, d, &a.data)),
        _ => Err(Error::Shape(format!(
            "{what} must be a 2-D array (n, d), got shape {}",
            a.shape_text()
        ))),
    }
}

/// A 1-D array (a scalar counts as one entry).
pub(crate) fn vector(obj: &Bound<'_, PyAny>, what: &str) -> Result<Vec<f64>> {
    let a = array(obj, what)?;
    match a.shape.len() {
        0 | 1 => Ok(a.data),
        _ => Err(Error::Shape(format!(
            "{what} must be a 1-D array, got shape {}",
            a.shape_text()
        ))),
    }
}

/// A scalar number.
pub(crate) fn scalar(obj: &Bound<'_, PyAny>, what: &str) -> Result<f64> {
    let a = array(obj, what)?;
    match (a.shape.iter().product::<usize>(), a.data.first()) {
        (1, Some(&v)) => Ok(v),
        _ => Err(Error::Shape(format!(
            "{what} must be a single number, got shape {}",
            a.shape_text()
        ))),
    }
}

/// A single covariance in dimension `dim`: `None` is zero, a 1-D array holds the variances, a
/// 2-D array is the full matrix. The result is checked (symmetric, PSD) by the core.
pub(crate) fn covariance(
    obj: Option<&Bound<'_, PyAny>>,
    dim: usize,
    what: &str,
) -> Result<DMatrix<f64>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(DMatrix::zeros(dim, dim));
    };
    let a = array(obj, what)?;
    match a.shape.as_slice() {
        [d] if *d == dim => Ok(DMatrix::from_diagonal(&DVector::from_vec(a.data))),
        [r, c] if *r == dim && *c == dim => Ok(DMatrix::from_row_slice(dim, dim, &a.data)),
        _ => Err(Error::Shape(format!(
            "{what} must have shape ({dim},) (variances) or ({dim}, {dim}) (a covariance), \
             got {}",
            a.shape_text()
        ))),
    }
}

/// One Gaussian input `N(x, x_cov)` (`x_cov` as in [`covariance`]).
pub(crate) fn gaussian(
    x: &Bound<'_, PyAny>,
    x_cov: Option<&Bound<'_, PyAny>>,
    what: &str,
) -> Result<GaussianInput> {
    let mean = vector(x, what)?;
    let cov = covariance(x_cov, mean.len(), &format!("{what}_cov"))?;
    Ok(GaussianInput::new(&DVector::from_vec(mean), &cov)?)
}

/// A batch of inputs: `X` `(n, d)` means with `X_cov` `None` (points), `(n, d)` variances or
/// `(n, d, d)` covariances.
pub(crate) fn inputs(x: &Bound<'_, PyAny>, x_cov: Option<&Bound<'_, PyAny>>) -> Result<Inputs> {
    let means = matrix(x, "X")?;
    let Some(x_cov) = x_cov.filter(|o| !o.is_none()) else {
        return Ok(Inputs::from_points(&means)?);
    };
    let (n, d) = means.shape();
    let a = array(x_cov, "X_cov")?;
    match a.shape.as_slice() {
        [r, c] if *r == n && *c == d => Ok(Inputs::from_variances(
            &means,
            &DMatrix::from_row_slice(n, d, &a.data),
        )?),
        [r, c1, c2] if *r == n && *c1 == d && *c2 == d => {
            let covs: Vec<DMatrix<f64>> = if d == 0 {
                vec![DMatrix::zeros(0, 0); n]
            } else {
                a.data
                    .chunks_exact(d * d)
                    .map(|s| DMatrix::from_row_slice(d, d, s))
                    .collect()
            };
            Ok(Inputs::from_covariances(&means, &covs)?)
        }
        _ => Err(Error::Shape(format!(
            "X_cov must have shape ({n}, {d}) (variances) or ({n}, {d}, {d}) (covariances) \
             to match X, got {}",
            a.shape_text()
        ))),
    }
}

/// The SE kernel from one lengthscale (isotropic, repeated over `dim`) or one per dimension.
pub(crate) fn se_kernel(
    lengthscale: &[f64],
    signal_std: f64,
    dim: usize,
) -> Result<SquaredExponential> {
    match lengthscale {
        [l] => Ok(SquaredExponential::isotropic(dim, *l, signal_std)?),
        ls => Ok(SquaredExponential::new(ls, signal_std)?),
    }
}

/// A vector as a 1-D numpy array.
pub(crate) fn to_array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A matrix as a 2-D numpy array of the same shape.
pub(crate) fn to_array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyAny> {
    m.to_pyarray(py).into_any()
}

/// Row-major `(n, d)` data as a 2-D numpy array.
pub(crate) fn rows_to_array2<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    n: usize,
    d: usize,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape([n, d])?.into_any())
}

/// Covariances of a batch as an `(n, d, d)` numpy array.
pub(crate) fn covariances_to_array3<'py>(
    py: Python<'py>,
    inputs: &Inputs,
) -> PyResult<Bound<'py, PyAny>> {
    let (n, d) = (inputs.len(), inputs.dim());
    let mut data = Vec::with_capacity(n * d * d);
    for i in 0..n {
        if let Some(g) = inputs.gaussian(i) {
            let c = g.cov_matrix();
            for r in 0..d {
                for col in 0..d {
                    data.push(c[(r, col)]);
                }
            }
        }
    }
    Ok(PyArray1::from_vec(py, data).reshape([n, d, d])?.into_any())
}
