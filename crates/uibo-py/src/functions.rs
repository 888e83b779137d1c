//! Free functions: the expected SE kernel and the unscented sigma points.

use pyo3::prelude::*;
use pyo3::types::PyTuple;
use uibo_core::kernel::{ExpectedKernel, Kernel};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result};

/// Computes the expected SE kernel ``E[k(x_a, x_b)]`` of two independent Gaussian inputs.
///
/// ``x_a ~ N(mean_a, cov_a)`` and ``x_b ~ N(mean_b, cov_b)``: this is one off-diagonal entry of
/// the Gram matrix of :class:`GaussianProcess`. With both covariances ``None`` it is the SE kernel
/// of the two points.
///
/// Parameters
/// ----------
/// mean_a : array-like of shape (d,)
///     Mean ``μa`` of the first input.
/// cov_a : array-like of shape (d,) or (d, d), or None
///     Its covariance ``Σa``: variances, a full matrix, or ``None`` for a point.
/// mean_b : array-like of shape (d,)
///     Mean ``μb`` of the second input.
/// cov_b : array-like of shape (d,) or (d, d), or None
///     Its covariance ``Σb``, as ``cov_a``.
/// lengthscale : float or array-like of shape (d,)
///     The SE lengthscale(s) ``l``: one float is isotropic.
/// signal_std : float, default=1.0
///     Signal standard deviation ``sf``.
///
/// Returns
/// -------
/// float
///     The expected kernel value, in ``(0, sf²]``.
///
/// Raises
/// ------
/// ShapeError
///     ``mean_b``, a covariance or ``lengthscale`` does not have the dimension of ``mean_a``.
/// InvalidInputError
///     A value is not finite, a covariance is not symmetric positive semi-definite, or a
///     hyperparameter is not positive.
///
/// See Also
/// --------
/// GaussianProcess : The GP whose Gram matrix is made of these entries.
/// sigma_points : The unscented alternative to averaging over an input.
///
/// Notes
/// -----
/// With ``Λ = diag(l_1², …, l_d²)`` and the SE kernel
/// ``k(x, x') = sf² exp(-½ (x - x')ᵀ Λ⁻¹ (x - x'))``, the closed form (Girard 2004) is
///
/// ``E[k(x_a, x_b)] = sf² |I + Λ⁻¹(Σa+Σb)|^(-1/2) exp(-½ (μa-μb)ᵀ (Λ+Σa+Σb)⁻¹ (μa-μb))``
///
/// It treats the two inputs as independent even when they are equal: at ``μa = μb``,
/// ``Σa = Σb = Σ`` it gives ``sf² |I + 2 Λ⁻¹ Σ|^(-1/2)``, the ``"embedding"`` diagonal of
/// :class:`GaussianProcess`, not the ``sf²`` of its default ``"same-input"`` diagonal.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> round(uibo.expected_se_kernel([0.0, 0.0], None, [0.1, 0.2], None, lengthscale=0.1), 6)
/// 0.082085
/// >>> round(uibo.expected_se_kernel([0.0, 0.0], [0.01, 0.01], [0.0, 0.0], [0.01, 0.01], 0.1), 6)
/// 0.333333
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

/// Computes the ``2d + 1`` unscented sigma points and weights of ``N(mean, cov)``.
///
/// The unscented transform (Julier and Uhlmann 1997) as unscented BO (Nogueira et al. 2016) and
/// the planner's ``method="ubo"`` use it: the weighted points reproduce the mean and the
/// covariance exactly.
///
/// Parameters
/// ----------
/// mean : array-like of shape (d,)
///     The mean ``μ``.
/// cov : array-like of shape (d,) or (d, d)
///     The covariance ``Σ``: variances or a full symmetric positive semi-definite matrix (a
///     singular one gives coincident points).
/// k : float, default=1.0
///     The scaling ``k``, with ``d + k > 0`` (the paper's is 1).
///
/// Returns
/// -------
/// points : ndarray of shape (2d + 1, d)
///     The sigma points as rows: ``x⁰``, then ``x^{+1}, …, x^{+d}``, then ``x^{-1}, …, x^{-d}``.
/// weights : ndarray of shape (2d + 1,)
///     Their weights, which sum to one.
///
/// Raises
/// ------
/// InvalidInputError
///     A value is not finite, ``cov`` is not symmetric positive semi-definite, or ``d + k ≤ 0``.
/// ShapeError
///     ``cov`` does not have the dimension of ``mean``.
///
/// See Also
/// --------
/// expected_se_kernel : The closed-form average over a Gaussian input.
/// Planner : ``method="ubo"`` averages the acquisition over these points.
///
/// Notes
/// -----
/// With ``(√M)_i`` the ``i``-th column of the lower Cholesky factor of ``M``:
///
/// ``x⁰ = μ``,  ``x^{±i} = μ ± (√((d + k) Σ))_i``,  ``w⁰ = k / (d + k)``,
/// ``w^{±i} = 1 / (2 (d + k))``  for ``i = 1, …, d``
///
/// so that ``Σ_i w^i x^i = μ`` and ``Σ_i w^i (x^i - μ)(x^i - μ)ᵀ = Σ``.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> points, weights = uibo.sigma_points([0.0, 0.0], [1.0, 4.0])
/// >>> points.round(3).tolist()
/// [[0.0, 0.0], [1.732, 0.0], [0.0, 3.464], [-1.732, 0.0], [0.0, -3.464]]
/// >>> weights.round(4).tolist()
/// [0.3333, 0.1667, 0.1667, 0.1667, 0.1667]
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
