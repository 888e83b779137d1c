//! Kernels as small capability traits.
//!
//! * [`Kernel`]: a covariance function between deterministic points, with its hyperparameters
//!   as one vector in log space.
//! * [`ExpectedKernel`]: its closed-form expectation between Gaussian inputs,
//!   `k_p(P_i, P_j) = E[k(x_i, x_j)]`, `x_i ~ P_i`, `x_j ~ P_j` independent.
//! * [`ExpectedKernelGradient`]: analytic gradients of the expected kernel with respect to the
//!   log-hyperparameters and to the input mean.
//!
//! A new kernel is one file implementing these traits; the GP states what it needs in a
//! where-clause. A point is a Gaussian input with zero covariance, so the point kernel and its
//! gradients are the `S = 0` case of the expected ones.

mod se;

pub use se::SquaredExponential;

use std::fmt;
use std::ops::Range;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::input::{InputRef, Inputs};

/// Which value the expected kernel takes on the diagonal of a Gram matrix, where an input is
/// paired with *itself* (docs/method.md §1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Diagonal {
    /// `k_p(P_i, P_i) = k(x, x) = sf²`: the covariance of `f(x_i)` with itself at one and the
    /// same random location (the paper's convention, Dallaire et al. 2011). The Gram matrix is a
    /// valid kernel matrix plus a non-negative diagonal, so localisation uncertainty acts like
    /// input-dependent extra noise.
    #[default]
    SameInput,
    /// `k_e(P_i, P_i) = sf² / |I + 2 W⁻¹ S_i|^½`: the kernel-mean-embedding convention
    /// (uGP-UCB, Oliveira et al. 2019), which models the smoothed objective `g(x) = E f(x + e)`.
    Embedding,
}

/// Parses `"same-input"` or `"embedding"`; anything else is [`Error::UnknownName`] listing
/// them.
impl FromStr for Diagonal {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "same-input" => Ok(Diagonal::SameInput),
            "embedding" => Ok(Diagonal::Embedding),
            other => Err(Error::UnknownName {
                what: "diagonal convention".into(),
                got: other.into(),
                expected: "same-input, embedding".into(),
            }),
        }
    }
}

/// Writes the name [`FromStr`] accepts: `same-input` or `embedding`.
impl fmt::Display for Diagonal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Diagonal::SameInput => "same-input",
            Diagonal::Embedding => "embedding",
        })
    }
}

/// A stationary covariance function between deterministic points.
pub trait Kernel: Clone + Send + Sync + std::fmt::Debug {
    /// Input dimension `D`.
    fn dim(&self) -> usize;

    /// Hyperparameters in log space (for the SE kernel: `log l_1 … log l_D, log sf`).
    fn log_params(&self) -> Vec<f64>;

    /// The same kernel with new log-hyperparameters; errors if there are the wrong number or a
    /// value is not finite.
    fn with_log_params(&self, log_params: &[f64]) -> Result<Self>;

    /// One name per hyperparameter, in the order of [`Kernel::log_params`].
    fn param_names(&self) -> Vec<String>;

    /// The prior variance `k(x, x)` (the same everywhere for a stationary kernel).
    fn variance(&self) -> f64;

    /// `k(x, y)` between points.
    fn eval(&self, x: &[f64], y: &[f64]) -> f64;

    /// This kernel as the squared-exponential kernel, if it is one (with the same
    /// [`Kernel::log_params`]); the sparse GP ([`crate::sparse::SparseGp`]) needs it. `None` by
    /// default.
    fn squared_exponential(&self) -> Option<SquaredExponential> {
        None
    }
}

/// The closed-form expectation of a kernel between independent Gaussian inputs.
pub trait ExpectedKernel: Kernel {
    /// `E[k(x_a, x_b)]`, `x_a ~ a`, `x_b ~ b` independent (an off-diagonal Gram entry).
    fn expected(&self, a: InputRef<'_>, b: InputRef<'_>) -> f64;

    /// The diagonal entry `k_p(P, P)` under `diagonal`.
    fn expected_diag(&self, a: InputRef<'_>, diagonal: Diagonal) -> f64;

    /// A block of cross-covariances: for each query `queries[c]`, `c ∈ cols`, one column of
    /// `k_p(queries[c], inputs[r])`, `r ∈ rows`, written to
    /// `out[j * stride + (r - rows.start)]` with `j = c - cols.start` (`stride ≥ rows.len()`;
    /// the gaps are left alone).
    ///
    /// Every entry equals [`ExpectedKernel::expected`] up to rounding, and each column's
    /// arithmetic does not depend on the other columns of the block. The default evaluates the
    /// pairs one by one; kernels override it with a vectorised path (the GP's predictions spend
    /// most of their kernel time here).
    fn expected_cross(
        &self,
        inputs: &Inputs,
        rows: Range<usize>,
        queries: &Inputs,
        cols: Range<usize>,
        out: &mut [f64],
        stride: usize,
    ) {
        cross_by_pairs(self, inputs, rows, queries, cols, out, stride);
    }
}

/// [`ExpectedKernel::expected_cross`] by one [`ExpectedKernel::expected`] call per entry.
pub(crate) fn cross_by_pairs<K: ExpectedKernel>(
    kernel: &K,
    inputs: &Inputs,
    rows: Range<usize>,
    queries: &Inputs,
    cols: Range<usize>,
    out: &mut [f64],
    stride: usize,
) {
    let nr = rows.len();
    for (j, c) in cols.enumerate() {
        let q = queries.get(c);
        let col = &mut out[j * stride..j * stride + nr];
        for (v, r) in col.iter_mut().zip(rows.clone()) {
            *v = kernel.expected(q, inputs.get(r));
        }
    }
}

/// Analytic gradients of an [`ExpectedKernel`].
pub trait ExpectedKernelGradient: ExpectedKernel {
    /// Returns `k_p(a, b)` and writes `∂k_p/∂θ_p` for each log-hyperparameter into `grad`
    /// (length = number of hyperparameters).
    fn expected_param_grad(&self, a: InputRef<'_>, b: InputRef<'_>, grad: &mut [f64]) -> f64;

    /// Returns the diagonal `k_p(P, P)` and writes its log-hyperparameter gradient into `grad`.
    fn expected_diag_param_grad(
        &self,
        a: InputRef<'_>,
        diagonal: Diagonal,
        grad: &mut [f64],
    ) -> f64;

    /// Returns `k_p(a, b)` and writes `∂k_p/∂u_a` (gradient with respect to the mean of `a`,
    /// length `D`) into `grad`. By stationarity `∂k_p/∂u_b = -∂k_p/∂u_a`.
    fn expected_mean_grad(&self, a: InputRef<'_>, b: InputRef<'_>, grad: &mut [f64]) -> f64;
}
