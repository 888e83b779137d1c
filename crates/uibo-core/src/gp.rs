//! Gaussian-process regression on Gaussian (uncertain) inputs (docs/method.md §2).
//!
//! Three types, in the order a user meets them: [`GpParams`] (plain, unchecked settings) →
//! [`Gp`] (checked configuration, the prior) → [`FittedGp`] (the posterior, which stores its
//! Cholesky factor and extends it in O(n²) per new observation).
//!
//! With training inputs `P_i = N(u_i, S_i)`, `K_ij = k_p(P_i, P_j)`, `K_y = K + sn² I = L Lᵀ`,
//! residuals `r = z - m0` and `α = K_y⁻¹ r`, the prediction at a query `P* = N(u*, S*)` is
//!
//! `m(P*) = m0 + k*ᵀ α`, `v(P*) = k_p(P*, P*) - k*ᵀ K_y⁻¹ k*`, `k*_i = k_p(P*, P_i)`.
//!
//! `v` is the variance of the latent function; the noisy variance adds `sn²`.

use std::sync::OnceLock;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result, check_dim, check_finite, check_positive};
use crate::input::{GaussianInput, InputRef, Inputs};
use crate::kernel::{Diagonal, ExpectedKernelGradient};
pub use crate::linalg::JITTER_SCHEDULE;
use crate::linalg::{self, Factor};

/// How the constant prior mean `m0` is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MeanPolicy {
    /// `m0` is the configured value.
    #[default]
    Fixed,
    /// `m0` is re-estimated at every fit by generalised least squares,
    /// `m0* = 1ᵀ K_y⁻¹ z / 1ᵀ K_y⁻¹ 1`, which maximises the marginal likelihood for fixed
    /// kernel hyperparameters.
    Optimal,
}

/// Unchecked GP settings. Build with [`GpParams::new`] and the `with_*` methods, then call
/// [`GpParams::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct GpParams<K> {
    /// The kernel (its hyperparameters included).
    pub kernel: K,
    /// Observation noise std `sn` (> 0).
    pub noise_std: f64,
    /// Constant prior mean `m0`.
    pub mean: f64,
    /// Whether `m0` is fixed or estimated.
    pub mean_policy: MeanPolicy,
    /// The diagonal convention of the expected kernel.
    pub diagonal: Diagonal,
}

impl<K: ExpectedKernelGradient> GpParams<K> {
    /// Settings with prior mean 0 (fixed) and the paper's same-input diagonal.
    pub fn new(kernel: K, noise_std: f64) -> Self {
        GpParams {
            kernel,
            noise_std,
            mean: 0.0,
            mean_policy: MeanPolicy::Fixed,
            diagonal: Diagonal::SameInput,
        }
    }

    /// Sets the constant prior mean `m0`.
    pub fn with_mean(mut self, mean: f64) -> Self {
        self.mean = mean;
        self
    }

    /// Sets the mean policy.
    pub fn with_mean_policy(mut self, policy: MeanPolicy) -> Self {
        self.mean_policy = policy;
        self
    }

    /// Sets the diagonal convention.
    pub fn with_diagonal(mut self, diagonal: Diagonal) -> Self {
        self.diagonal = diagonal;
        self
    }

    /// Validates the settings: `noise_std` finite and > 0, `mean` finite.
    pub fn check(self) -> Result<Gp<K>> {
        check_positive("noise_std", None, self.noise_std)?;
        check_finite("mean", None, self.mean)?;
        Ok(Gp {
            kernel: self.kernel,
            noise_std: self.noise_std,
            mean: self.mean,
            mean_policy: self.mean_policy,
            diagonal: self.diagonal,
        })
    }
}

/// A checked GP prior: kernel, noise, constant mean and diagonal convention.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Gp<K> {
    kernel: K,
    noise_std: f64,
    mean: f64,
    mean_policy: MeanPolicy,
    diagonal: Diagonal,
}

/// The posterior summary at a batch of queries.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Posterior mean `m(P*)`.
    pub mean: DVector<f64>,
    /// Latent variance `v(P*)` (no observation noise), clamped to `[0, k_p(P*, P*)]`.
    pub latent_variance: DVector<f64>,
    /// Noisy variance `v(P*) + sn²`.
    pub noisy_variance: DVector<f64>,
}

impl Prediction {
    /// Latent standard deviation `sqrt(v)`.
    pub fn latent_std(&self) -> DVector<f64> {
        self.latent_variance.map(f64::sqrt)
    }
}

/// The posterior at one query with its gradients with respect to the query mean `u*`
/// (from [`FittedGp::predict_with_gradients`]): `∂m/∂u* = Jᵀ α`,
/// `∂v/∂u* = -2 Jᵀ K_y⁻¹ k* = -2 (L⁻¹J)ᵀ (L⁻¹k*)`, `J = ∂k*/∂u*`.
#[derive(Debug, Clone, PartialEq)]
pub struct GradientPrediction {
    /// Posterior mean `m(P*)`.
    pub mean: f64,
    /// Latent variance `v(P*)`, clamped to `[0, k_p(P*, P*)]`.
    pub latent_variance: f64,
    /// `∂m/∂u*`.
    pub mean_grad: Vec<f64>,
    /// `∂v/∂u*`, zero where the variance was clamped.
    pub variance_grad: Vec<f64>,
}

/// The log marginal likelihood and its gradient with respect to the log-hyperparameters
/// `θ = (kernel log-parameters…, log sn)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLikelihood {
    /// `L(θ) = -½ rᵀα - Σ log L_ii - (n/2) log 2π`.
    pub value: f64,
    /// `∂L/∂θ_p = ½ tr[(ααᵀ - K_y⁻¹) ∂K_y/∂θ_p]`.
    pub gradient: Vec<f64>,
}

impl<K: ExpectedKernelGradient> Gp<K> {
    /// The kernel.
    pub fn kernel(&self) -> &K {
        &self.kernel
    }

    /// Observation noise std `sn`.
    pub fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// The configured prior mean `m0`.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The mean policy.
    pub fn mean_policy(&self) -> MeanPolicy {
        self.mean_policy
    }

    /// The diagonal convention.
    pub fn diagonal(&self) -> Diagonal {
        self.diagonal
    }

    /// Input dimension `D`.
    pub fn dim(&self) -> usize {
        self.kernel.dim()
    }

    /// All log-hyperparameters `θ = (kernel log-parameters…, log sn)`.
    pub fn log_params(&self) -> Vec<f64> {
        let mut p = self.kernel.log_params();
        p.push(self.noise_std.ln());
        p
    }

    /// Names of [`Gp::log_params`] entries (without the `log`).
    pub fn param_names(&self) -> Vec<String> {
        let mut n = self.kernel.param_names();
        n.push("noise_std".into());
        n
    }

    /// The same prior with new log-hyperparameters.
    pub fn with_log_params(&self, log_params: &[f64]) -> Result<Gp<K>> {
        let nk = self.kernel.log_params().len();
        check_dim("hyperparameters", nk + 1, log_params.len())?;
        for (i, &v) in log_params.iter().enumerate() {
            check_finite("log hyperparameter", Some(i), v)?;
        }
        let kernel = self.kernel.with_log_params(&log_params[..nk])?;
        let noise_std = log_params[nk].exp();
        check_positive("noise_std", None, noise_std)?;
        Ok(Gp {
            kernel,
            noise_std,
            ..self.clone()
        })
    }

    /// The same prior with another constant mean.
    pub fn with_mean(&self, mean: f64) -> Result<Gp<K>> {
        check_finite("mean", None, mean)?;
        Ok(Gp {
            mean,
            ..self.clone()
        })
    }

    /// The prior variance `k_p(P*, P*)` at a query under this GP's diagonal convention.
    pub fn prior_variance(&self, query: InputRef<'_>) -> f64 {
        self.kernel.expected_diag(query, self.diagonal)
    }

    /// Rows `j..n` of column `j` of `K_y`: `k_p(P_j, P_j) + sn²` on the diagonal, `k_p(P_i, P_j)`
    /// below it. The one place the Gram matrix is computed (for [`Gp::gram`] and [`Gp::fit`]).
    fn fill_gram_column(&self, inputs: &Inputs, j: usize, col: &mut [f64]) {
        let n = inputs.len();
        col[j] = self.kernel.expected_diag(inputs.get(j), self.diagonal)
            + self.noise_std * self.noise_std;
        if j + 1 < n {
            let below = &mut col[j + 1..n];
            self.kernel
                .expected_cross(inputs, j + 1..n, inputs, j..j + 1, below, n - j - 1);
        }
    }

    /// `K_y = K + sn² I`, the lower triangle filled (upper too, by symmetry).
    pub fn gram(&self, inputs: &Inputs) -> DMatrix<f64> {
        let n = inputs.len();
        let mut k = DMatrix::zeros(n, n);
        k.as_mut_slice()
            .par_chunks_mut(n.max(1))
            .enumerate()
            .for_each(|(j, col)| self.fill_gram_column(inputs, j, col));
        for c in 1..n {
            for r in 0..c {
                k[(r, c)] = k[(c, r)];
            }
        }
        k
    }

    /// Fits the GP to `targets[i]` observed at `inputs[i]`.
    ///
    /// Errors on empty data, mismatched lengths or dimensions, non-finite targets, and a Gram
    /// matrix that stays indefinite with the largest jitter.
    pub fn fit(&self, inputs: &Inputs, targets: &[f64]) -> Result<FittedGp<K>> {
        if inputs.is_empty() {
            return Err(Error::Empty {
                what: "training inputs".into(),
            });
        }
        check_dim("input dimension", self.dim(), inputs.dim())?;
        check_dim("number of targets", inputs.len(), targets.len())?;
        for (i, &z) in targets.iter().enumerate() {
            check_finite("target", Some(i), z)?;
        }
        let factor = Factor::new(inputs.len(), self.kernel.variance(), |j, col| {
            self.fill_gram_column(inputs, j, col)
        })?;
        let mut fitted = FittedGp {
            gp: self.clone(),
            inputs: inputs.clone(),
            targets: targets.to_vec(),
            factor,
            bz: DVector::zeros(0),
            b1: DVector::zeros(0),
            alpha: OnceLock::new(),
            mean: self.mean,
        };
        fitted.update_weights()?;
        Ok(fitted)
    }
}

/// What a [`Error::Numerical`] names when the targets are so large that the data-fit term
/// `(z − m0)ᵀ K_y⁻¹ (z − m0)` of the likelihood overflows.
const DATA_FIT_OVERFLOW: &str =
    "the data fit (z - m0)' K_y^-1 (z - m0): it overflows (targets too large for f64)";

/// A fitted GP posterior. Holds the training data, the Cholesky factor `L` of `K_y` (jitter
/// included), `α = K_y⁻¹ (z - m0)` and the effective prior mean `m0`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FittedGp<K> {
    gp: Gp<K>,
    inputs: Inputs,
    targets: Vec<f64>,
    factor: Factor,
    /// `L⁻¹ z`, extended in O(n) per added observation.
    bz: DVector<f64>,
    /// `L⁻¹ 1`, extended in O(n) per added observation.
    b1: DVector<f64>,
    /// `α = L⁻ᵀ (bz - m0 b1)`, computed on first use after a fit or an add.
    #[cfg_attr(feature = "serde", serde(skip))]
    alpha: OnceLock<DVector<f64>>,
    mean: f64,
}

/// Queries are processed in blocks of this many columns (cross-covariances, triangular solve,
/// column norms, one block per task), bounding the scratch memory at `n × PREDICT_BLOCK` floats
/// per thread. The blocks are fixed by the query index, not the thread count, so results do not
/// depend on the number of threads.
const PREDICT_BLOCK: usize = 512;

/// `(Σ v_i b_i, Σ v_i²)`, summed in eight interleaved partial sums (so the loop vectorises) in
/// an order fixed by the length alone.
fn dot_and_norm(v: &[f64], b: &[f64]) -> (f64, f64) {
    let (mut dot, mut sq) = ([0.0; 8], [0.0; 8]);
    let (vc, bc) = (v.chunks_exact(8), b.chunks_exact(8));
    let (vr, br) = (vc.remainder(), bc.remainder());
    for (v8, b8) in vc.zip(bc) {
        for k in 0..8 {
            dot[k] += v8[k] * b8[k];
            sq[k] += v8[k] * v8[k];
        }
    }
    for (k, (x, y)) in vr.iter().zip(br).enumerate() {
        dot[k] += x * y;
        sq[k] += x * x;
    }
    let sum = |a: [f64; 8]| ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
    (sum(dot), sum(sq))
}

/// `out_j = Σ_{r < rows} v[j·stride + r] x_r` for the `out.len()` columns of the column-major
/// `v`: one matrix-vector product `V[..rows, ..]ᵀ x` through faer (SIMD, one thread).
fn columns_dot(v: &[f64], rows: usize, stride: usize, x: &[f64], out: &mut [f64]) {
    let width = out.len();
    if width == 0 {
        return;
    }
    let v = faer::MatRef::from_column_major_slice_with_stride(
        &v[..(width - 1) * stride + rows],
        rows,
        width,
        stride,
    );
    let x = faer::MatRef::from_column_major_slice(x, rows, 1);
    let out = faer::MatMut::from_column_major_slice_mut(out, width, 1);
    faer::linalg::matmul::matmul(
        out,
        faer::Accum::Replace,
        v.transpose(),
        x,
        1.0,
        faer::Par::Seq,
    );
}

/// `Σ_k a_k b_k` in index order (the planner's decisions depend on these exact bits).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl<K: ExpectedKernelGradient> FittedGp<K> {
    /// The prior this posterior was fitted with.
    pub fn gp(&self) -> &Gp<K> {
        &self.gp
    }

    /// The training inputs.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    /// The training targets.
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    /// Number of observations `n`.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Always false: a fitted GP has at least one observation.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// The effective prior mean `m0` (the estimate under [`MeanPolicy::Optimal`]).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The jitter added to the diagonal of `K_y` to factorise it (0 when none was needed).
    pub fn jitter(&self) -> f64 {
        self.factor.jitter()
    }

    /// The lower Cholesky factor `L` of `K_y + jitter·I` (a copy).
    pub fn cholesky_factor(&self) -> DMatrix<f64> {
        self.factor.to_matrix()
    }

    /// `α = K_y⁻¹ (z - m0)` (one O(n²) solve on first use after a fit or an add).
    pub fn alpha(&self) -> &DVector<f64> {
        self.alpha.get_or_init(|| {
            let mut m = DMatrix::from_column_slice(self.len(), 1, self.beta().as_slice());
            self.factor.solve_lower_transpose_in_place(&mut m);
            DVector::from_column_slice(m.as_slice())
        })
    }

    /// `β = L⁻¹ (z - m0) = bz - m0 b1`, the whitened residuals (`rᵀ K_y⁻¹ r = |β|²`).
    fn beta(&self) -> DVector<f64> {
        &self.bz - &self.b1 * self.mean
    }

    /// Computes `L⁻¹ z`, `L⁻¹ 1` (one O(n²) solve) and `m0` after a fit.
    fn update_weights(&mut self) -> Result<()> {
        let n = self.targets.len();
        let mut m = DMatrix::from_fn(n, 2, |i, j| if j == 0 { self.targets[i] } else { 1.0 });
        self.factor.solve_lower_in_place(&mut m);
        self.bz = m.column(0).into_owned();
        self.b1 = m.column(1).into_owned();
        self.update_mean()
    }

    /// Sets `m0` under the optimal policy, `m0* = 1ᵀK_y⁻¹z / 1ᵀK_y⁻¹1 = (b1·bz)/(b1·b1)`, and
    /// forgets `α`.
    fn update_mean(&mut self) -> Result<()> {
        if self.bz.iter().chain(self.b1.iter()).any(|v| !v.is_finite()) {
            return Err(Error::Numerical {
                what: "GP weights".into(),
            });
        }
        if self.gp.mean_policy == MeanPolicy::Optimal {
            let m0 = self.b1.dot(&self.bz) / self.b1.norm_squared();
            if !m0.is_finite() {
                return Err(Error::Numerical {
                    what: "closed-form prior mean".into(),
                });
            }
            self.mean = m0;
        }
        if !self.beta().norm_squared().is_finite() {
            return Err(Error::Numerical {
                what: DATA_FIT_OVERFLOW.into(),
            });
        }
        self.alpha = OnceLock::new();
        Ok(())
    }

    /// `V = L⁻¹ K*` for the queries `first..first + cols` (`K*_ij = k_p(P*_j, P_i)`), written to
    /// `out` with column stride `stride`; sequential (callers parallelise over blocks).
    fn whitened_cross(
        &self,
        queries: &Inputs,
        first: usize,
        cols: usize,
        out: &mut [f64],
        stride: usize,
    ) {
        let n = self.len();
        self.gp.kernel.expected_cross(
            &self.inputs,
            0..n,
            queries,
            first..first + cols,
            out,
            stride,
        );
        self.factor.solve_lower_block(out, cols, stride);
    }

    /// `L⁻¹ K*` (`n × m`, `K*_ij = k_p(P*_j, P_i)`) for all `queries`, in the prediction's
    /// fixed blocks (parallel, independent of the thread count).
    pub(crate) fn whitened(&self, queries: &Inputs) -> DMatrix<f64> {
        let (n, m) = (self.len(), queries.len());
        let mut v = DMatrix::zeros(n, m);
        if n == 0 || m == 0 {
            return v;
        }
        v.as_mut_slice()
            .par_chunks_mut(n * PREDICT_BLOCK)
            .enumerate()
            .for_each(|(b, block)| {
                let cols = block.len() / n;
                self.whitened_cross(queries, b * PREDICT_BLOCK, cols, block, n);
            });
        v
    }

    /// `b ← L⁻¹ b` in place (`b` has `n` rows).
    pub(crate) fn solve_lower(&self, b: &mut DMatrix<f64>) {
        self.factor.solve_lower_in_place(b);
    }

    /// Posterior mean and latent/noisy variance at each query (points or Gaussian queries).
    ///
    /// Errors if the queries' dimension is not the GP's, or if a prediction is not finite.
    pub fn predict(&self, queries: &Inputs) -> Result<Prediction> {
        Ok(self.predict_inner(queries, false)?.0)
    }

    /// As [`FittedGp::predict`], and also the full `m × m` latent posterior covariance between
    /// the queries, `k_p(P*_a, P*_b) - k*_aᵀ K_y⁻¹ k*_b` (its diagonal is the latent variance).
    /// Costs an extra `m × m` product and prior Gram matrix.
    pub fn predict_with_covariance(&self, queries: &Inputs) -> Result<(Prediction, DMatrix<f64>)> {
        let (prediction, covariance) = self.predict_inner(queries, true)?;
        let covariance = covariance.ok_or_else(|| Error::Numerical {
            what: "posterior covariance".into(),
        })?;
        Ok((prediction, covariance))
    }

    /// The prediction, with the full latent covariance when `full_covariance` is set.
    fn predict_inner(
        &self,
        queries: &Inputs,
        full_covariance: bool,
    ) -> Result<(Prediction, Option<DMatrix<f64>>)> {
        check_dim("query dimension", self.gp.dim(), queries.dim())?;
        let (n, m) = (self.len(), queries.len());
        let sn2 = self.gp.noise_std * self.gp.noise_std;
        let mut mean = DVector::zeros(m);
        let mut var = DVector::zeros(m);
        let beta = self.beta();
        // One block of queries from `first`: `V = L⁻¹ K*` into `v` (column stride n), then
        // `m = m0 + k*ᵀα = m0 + (L⁻¹k*)ᵀβ` and `v = prior - |L⁻¹k*|²` per column.
        let block = |first: usize, v: &mut [f64], mean: &mut [f64], var: &mut [f64]| {
            self.whitened_cross(queries, first, mean.len(), v, n);
            for (j, (mu, vj)) in mean.iter_mut().zip(var.iter_mut()).enumerate() {
                let (dot, explained) = dot_and_norm(&v[j * n..(j + 1) * n], beta.as_slice());
                let prior = self.gp.prior_variance(queries.get(first + j));
                *mu = self.mean + dot;
                *vj = (prior - explained).clamp(0.0, prior);
            }
        };
        let blocks = mean
            .as_mut_slice()
            .par_chunks_mut(PREDICT_BLOCK)
            .zip(var.as_mut_slice().par_chunks_mut(PREDICT_BLOCK))
            .enumerate();
        let covariance = if full_covariance {
            let mut v = DMatrix::zeros(n, m);
            v.as_mut_slice()
                .par_chunks_mut(n * PREDICT_BLOCK)
                .zip(blocks)
                .for_each(|(v, (b, (mc, vc)))| block(b * PREDICT_BLOCK, v, mc, vc));
            let mut c = linalg::mul_tn(&v, &v);
            let prior = self.gp.gram(queries);
            for col in 0..m {
                for row in 0..m {
                    let p = if row == col {
                        prior[(row, col)] - sn2
                    } else {
                        prior[(row, col)]
                    };
                    c[(row, col)] = p - c[(row, col)];
                }
                c[(col, col)] = var[col];
            }
            Some(c)
        } else {
            // scratch for one block per task, reused across the blocks a task takes
            blocks.for_each_init(Vec::new, |v, (b, (mc, vc))| {
                v.resize(n * mc.len(), 0.0);
                block(b * PREDICT_BLOCK, v, mc, vc);
            });
            None
        };
        if mean.iter().chain(var.iter()).any(|v| !v.is_finite()) {
            return Err(Error::Numerical {
                what: "prediction".into(),
            });
        }
        let noisy_variance = var.add_scalar(sn2);
        let prediction = Prediction {
            mean,
            latent_variance: var,
            noisy_variance,
        };
        Ok((prediction, covariance))
    }

    /// Posterior mean and latent variance at each of `queries` with their gradients with
    /// respect to the query mean, in one pass over the Cholesky factor: a single forward solve
    /// `L⁻¹ [k*_1, J_1, …, k*_q, J_q]`, then `∂v/∂u = -2 (L⁻¹J)ᵀ (L⁻¹k*)`. For large `n` this
    /// reads `L` once for the whole batch; one query is a one-element slice.
    ///
    /// Errors if a query's dimension is not the GP's, or if a prediction is not finite.
    pub fn predict_with_gradients(
        &self,
        queries: &[InputRef<'_>],
    ) -> Result<Vec<GradientPrediction>> {
        let gp = &self.gp;
        let dim = gp.dim();
        let n = self.len();
        let train = &self.inputs;
        let alpha = self.alpha();
        let cols = dim + 1;
        let mut rhs = DMatrix::zeros(n, queries.len() * cols);
        let mut g = vec![0.0; dim];
        for (s, query) in queries.iter().enumerate() {
            check_dim("query dimension", dim, query.mean.len())?;
            for i in 0..n {
                let k = gp.kernel.expected_mean_grad(*query, train.get(i), &mut g);
                rhs[(i, s * cols)] = k;
                for q in 0..dim {
                    rhs[(i, s * cols + 1 + q)] = g[q];
                }
            }
        }
        let mut out = Vec::with_capacity(queries.len());
        let mut means = Vec::with_capacity(queries.len());
        for s in 0..queries.len() {
            let mean = self.mean + rhs.column(s * cols).dot(alpha);
            let mean_grad: Vec<f64> = (0..dim)
                .map(|q| rhs.column(s * cols + 1 + q).dot(alpha))
                .collect();
            means.push((mean, mean_grad));
        }
        self.factor.solve_lower_in_place(&mut rhs);
        for (s, (query, (mean, mean_grad))) in queries.iter().zip(means).enumerate() {
            let w = rhs.column(s * cols);
            let prior = gp.prior_variance(*query);
            let raw = prior - w.norm_squared();
            let latent_variance = raw.clamp(0.0, prior);
            let variance_grad = if raw > 0.0 && raw < prior {
                (0..dim)
                    .map(|q| -2.0 * rhs.column(s * cols + 1 + q).dot(&w))
                    .collect()
            } else {
                vec![0.0; dim]
            };
            if !mean.is_finite() || !latent_variance.is_finite() {
                return Err(Error::Numerical {
                    what: "prediction".into(),
                });
            }
            out.push(GradientPrediction {
                mean,
                latent_variance,
                mean_grad,
                variance_grad,
            });
        }
        Ok(out)
    }

    /// Adds one observation in O(n²) by extending the Cholesky factor by one row:
    /// `L l = k_new`, `l_nn = sqrt(k_nn + sn² + jitter - lᵀl)`.
    ///
    /// Gives the same posterior as a refit (to rounding) as long as no extra jitter is needed;
    /// if the new pivot is not positive, falls back to a full refit with jitter escalation.
    ///
    /// The solve reads the factor's lower triangle once (16 MB at n = 2000) and is bound by memory
    /// bandwidth; it stays sequential, since two threads do not stream faster on a shared memory
    /// bus and stall when a core is busy (`examples/add_one_floor.rs` measures both).
    pub fn add(&mut self, input: &GaussianInput, target: f64) -> Result<()> {
        check_dim("input dimension", self.gp.dim(), input.dim())?;
        check_finite("target", Some(self.len()), target)?;
        let n = self.len();
        let one = Inputs::from_gaussians(std::slice::from_ref(input))?;
        let mut kn = vec![0.0; n];
        self.gp
            .kernel
            .expected_cross(&self.inputs, 0..n, &one, 0..1, &mut kn, n);
        let sn2 = self.gp.noise_std * self.gp.noise_std;
        let knn = self
            .gp
            .kernel
            .expected_diag(input.as_ref(), self.gp.diagonal)
            + sn2
            + self.factor.jitter();
        self.factor.solve_lower_block(&mut kn, 1, n);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let pivot = knn - dot(&kn, &kn);
        if !(pivot > 0.0 && pivot.is_finite()) || pivot < 1e-12 * knn {
            let mut inputs = self.inputs.clone();
            inputs.push(input)?;
            let mut targets = self.targets.clone();
            targets.push(target);
            *self = self.gp.fit(&inputs, &targets)?;
            return Ok(());
        }
        let lnn = pivot.sqrt();
        let bz_n = (target - dot(&kn, self.bz.as_slice())) / lnn;
        let b1_n = (1.0 - dot(&kn, self.b1.as_slice())) / lnn;
        // checked before anything changes, so a refused add leaves the model as it was
        let mean = match self.gp.mean_policy {
            MeanPolicy::Optimal => {
                (self.b1.dot(&self.bz) + b1_n * bz_n) / (self.b1.norm_squared() + b1_n * b1_n)
            }
            _ => self.mean,
        };
        let data_fit = (self.bz.iter().zip(self.b1.iter()))
            .chain(std::iter::once((&bz_n, &b1_n)))
            .map(|(z, o)| (z - mean * o) * (z - mean * o))
            .sum::<f64>();
        if !data_fit.is_finite() {
            return Err(Error::Numerical {
                what: DATA_FIT_OVERFLOW.into(),
            });
        }
        self.inputs.push(input)?;
        self.targets.push(target);
        self.factor.push_row(&kn, lnn);
        self.bz = self.bz.push(bz_n);
        self.b1 = self.b1.push(b1_n);
        self.update_mean()
    }

    /// The log marginal likelihood `L(θ) = -½ rᵀα - Σ log L_ii - (n/2) log 2π`.
    pub fn log_marginal_likelihood(&self) -> f64 {
        let log_det_half = self.factor.half_log_det();
        -0.5 * self.beta().norm_squared()
            - log_det_half
            - 0.5 * self.len() as f64 * (2.0 * std::f64::consts::PI).ln()
    }

    /// The log marginal likelihood and its analytic gradient with respect to
    /// `θ = (kernel log-parameters…, log sn)`:
    /// `∂L/∂θ_p = ½ tr[(ααᵀ - K_y⁻¹) ∂K_y/∂θ_p]`, with `∂K_y/∂log sn = 2 sn² I`.
    ///
    /// Under [`MeanPolicy::Optimal`] this is also the total derivative, since `∂L/∂m0 = 0` at
    /// `m0*`. Costs one O(n³) inverse plus O(n² D) kernel gradients.
    pub fn log_marginal_likelihood_with_gradient(&self) -> LogLikelihood {
        let n = self.len();
        let kinv = self.factor.inverse();
        let np = self.gp.kernel.log_params().len();
        let diagonal = self.gp.diagonal;
        let kernel = &self.gp.kernel;
        let alpha = self.alpha();
        // Per-column partial sums, then a sequential sum in column order: deterministic for
        // any number of threads.
        let partial: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|j| {
                let mut acc = vec![0.0; np];
                let mut g = vec![0.0; np];
                let xj = self.inputs.get(j);
                kernel.expected_diag_param_grad(xj, diagonal, &mut g);
                let qjj = alpha[j] * alpha[j] - kinv[(j, j)];
                for p in 0..np {
                    acc[p] += 0.5 * qjj * g[p];
                }
                for i in (j + 1)..n {
                    kernel.expected_param_grad(self.inputs.get(i), xj, &mut g);
                    let qij = alpha[i] * alpha[j] - kinv[(i, j)];
                    for p in 0..np {
                        acc[p] += qij * g[p];
                    }
                }
                acc
            })
            .collect();
        let mut gradient = vec![0.0; np + 1];
        for acc in &partial {
            for p in 0..np {
                gradient[p] += acc[p];
            }
        }
        let sn2 = self.gp.noise_std * self.gp.noise_std;
        let trace_q: f64 = (0..n).map(|i| alpha[i] * alpha[i] - kinv[(i, i)]).sum();
        gradient[np] = sn2 * trace_q;
        LogLikelihood {
            value: self.log_marginal_likelihood(),
            gradient,
        }
    }
}

/// Posterior moments at one fixed batch of queries, kept up to date as observations are added.
///
/// Holds `V = L⁻¹ K*` (`K*` the `n × q` cross-covariances) and its column norms. When the
/// posterior gains rows by [`FittedGp::add`], only the new rows of `V` are computed
/// (`v_i = (k_i* - Σ_{r<i} L_ir v_r) / L_ii`, O(n q) per observation instead of O(n² q)); any
/// other change of the posterior (new hyperparameters, a refit with jitter, other data) is
/// detected and `V` is rebuilt. The acquisition scan of the planner uses it: its candidate set
/// is the same at every step.
#[derive(Debug, Clone)]
pub struct QueryCache {
    queries: Inputs,
    /// Column-major storage of `V` with `cap` rows per column; rows `0..rows` are valid.
    v: Vec<f64>,
    cap: usize,
    rows: usize,
    colnorm: Vec<f64>,
    /// `k(P*, P*)` of each query under the fingerprinted hyperparameters.
    prior: Vec<f64>,
    /// Fingerprint of the posterior the rows were computed from.
    params: Vec<f64>,
    jitter: f64,
    diagonal: Vec<f64>,
    inputs: Inputs,
    /// Dot products as faer matrix-vector products ([`QueryCache::with_lane_sums`]).
    lanes: bool,
}

impl QueryCache {
    /// An empty cache for `queries`.
    pub fn new(queries: Inputs) -> Self {
        Self::build(queries, false)
    }

    /// As [`QueryCache::new`], with the dot products of new rows and of the mean as
    /// matrix-vector products (faer, SIMD): faster, and equal to [`QueryCache::new`]'s moments
    /// up to rounding (not to the bit). For maps that are drawn, not for the planner's
    /// decisions.
    pub fn with_lane_sums(queries: Inputs) -> Self {
        Self::build(queries, true)
    }

    fn build(queries: Inputs, lanes: bool) -> Self {
        let dim = queries.dim();
        QueryCache {
            lanes,
            queries,
            v: Vec::new(),
            cap: 0,
            rows: 0,
            colnorm: Vec::new(),
            prior: Vec::new(),
            params: Vec::new(),
            jitter: 0.0,
            diagonal: Vec::new(),
            inputs: Inputs {
                dim,
                means: Vec::new(),
                covs: Vec::new(),
            },
        }
    }

    /// Observations the cached rows cover (those of the posterior it was last updated with).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The cached queries.
    pub fn queries(&self) -> &Inputs {
        &self.queries
    }

    fn still_valid<K: ExpectedKernelGradient>(&self, post: &FittedGp<K>) -> bool {
        self.rows <= post.len()
            && self.params == post.gp.log_params()
            && self.jitter == post.jitter()
            && (0..self.rows).all(|i| {
                self.diagonal[i] == post.factor.get(i, i)
                    && self.inputs.get(i) == post.inputs.get(i)
            })
    }

    fn rebuild<K: ExpectedKernelGradient>(&mut self, post: &FittedGp<K>) {
        let (n, q) = (post.len(), self.queries.len());
        let cap = n + 64 + n / 4;
        self.cap = cap;
        self.v = vec![0.0; cap * q];
        self.colnorm = vec![0.0; q];
        let queries = &self.queries;
        self.v
            .par_chunks_mut(cap * PREDICT_BLOCK)
            .zip(self.colnorm.par_chunks_mut(PREDICT_BLOCK))
            .enumerate()
            .for_each(|(b, (v, norms))| {
                post.whitened_cross(queries, b * PREDICT_BLOCK, norms.len(), v, cap);
                for (j, norm) in norms.iter_mut().enumerate() {
                    let col = &v[j * cap..j * cap + n];
                    *norm = dot_and_norm(col, col).1;
                }
            });
        self.rows = n;
        self.prior = (0..q)
            .map(|j| post.gp.prior_variance(self.queries.get(j)))
            .collect();
        self.params = post.gp.log_params();
        self.jitter = post.jitter();
        self.diagonal = (0..n).map(|i| post.factor.get(i, i)).collect();
        self.inputs = post.inputs.clone();
    }

    fn extend<K: ExpectedKernelGradient>(&mut self, post: &FittedGp<K>) {
        let (n, q, done) = (post.len(), self.queries.len(), self.rows);
        if n > self.cap {
            let cap = n + 64 + n / 4;
            let mut v = vec![0.0; cap * q];
            for j in 0..q {
                v[j * cap..j * cap + done]
                    .copy_from_slice(&self.v[j * self.cap..j * self.cap + done]);
            }
            self.v = v;
            self.cap = cap;
        }
        // The new rows of L, contiguous.
        let new_rows: Vec<Vec<f64>> = (done..n)
            .map(|i| (0..=i).map(|r| post.factor.get(i, r)).collect())
            .collect();
        let kernel = &post.gp.kernel;
        let (queries, inputs, lanes) = (&self.queries, &post.inputs, self.lanes);
        // Blocks of columns per task: one column is only O(n) work.
        let cap = self.cap;
        self.v
            .par_chunks_mut(cap * PREDICT_BLOCK)
            .zip(self.colnorm.par_chunks_mut(PREDICT_BLOCK))
            .enumerate()
            .for_each(|(b, (cols, norms))| {
                if lanes {
                    // Row by row over the whole block: s = V[..i, block]ᵀ l_i in one
                    // matrix-vector product (SIMD through faer), then the new row.
                    let width = norms.len();
                    let mut s = vec![0.0; width];
                    for (k, row) in new_rows.iter().enumerate() {
                        let i = done + k;
                        if i > 0 {
                            columns_dot(cols, i, cap, &row[..i], &mut s);
                        }
                        for (jj, norm) in norms.iter_mut().enumerate() {
                            let qj = queries.get(b * PREDICT_BLOCK + jj);
                            let kij = kernel.expected(qj, inputs.get(i));
                            let sj = if i > 0 { s[jj] } else { 0.0 };
                            let vij = (kij - sj) / row[i];
                            cols[jj * cap + i] = vij;
                            *norm += vij * vij;
                        }
                    }
                    return;
                }
                for (jj, (col, norm)) in cols.chunks_mut(cap).zip(norms.iter_mut()).enumerate() {
                    let qj = queries.get(b * PREDICT_BLOCK + jj);
                    for (k, row) in new_rows.iter().enumerate() {
                        let i = done + k;
                        let kij = kernel.expected(qj, inputs.get(i));
                        let s = dot(&row[..i], &col[..i]);
                        let vij = (kij - s) / row[i];
                        col[i] = vij;
                        *norm += vij * vij;
                    }
                }
            });
        self.rows = n;
        self.diagonal
            .extend((done..n).map(|i| post.factor.get(i, i)));
        for i in done..n {
            self.inputs.means.extend_from_slice(post.inputs.get(i).mean);
            self.inputs.covs.push(post.inputs.covs[i].clone());
        }
    }

    /// Brings the cache up to date with `post`, as [`QueryCache::moments`] does first: rebuilt
    /// (`O(n² q)`) if `post`'s hyperparameters or earlier observations differ from the cached
    /// ones, extended by its new observations (`O(n q)` each) otherwise. The rows are the same
    /// whether they are added here or by a later `moments`.
    pub fn update<K: ExpectedKernelGradient>(&mut self, post: &FittedGp<K>) -> Result<()> {
        check_dim("query dimension", post.gp.dim(), self.queries.dim())?;
        if !self.still_valid(post) {
            self.rebuild(post);
        } else if self.rows < post.len() {
            self.extend(post);
        }
        Ok(())
    }

    /// Posterior mean and latent variance (clamped to `[0, k_p(P*, P*)]`) at every cached query
    /// under `post`, updating the cache first.
    pub fn moments<K: ExpectedKernelGradient>(
        &mut self,
        post: &FittedGp<K>,
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        self.update(post)?;
        // A slice: nalgebra's own iterator is strided and several times slower here.
        let beta_vector = post.beta();
        let beta = beta_vector.as_slice();
        let n = self.rows;
        let q = self.queries.len();
        let mut mean = Vec::with_capacity(q);
        let mut var = Vec::with_capacity(q);
        // With lane sums, Vᵀ β in one matrix-vector product (SIMD through faer).
        let mut products = vec![0.0; if self.lanes { q } else { 0 }];
        if self.lanes && n > 0 && q > 0 {
            columns_dot(&self.v, n, self.cap, &beta[..n], &mut products);
        }
        for j in 0..q {
            let col = &self.v[j * self.cap..j * self.cap + n];
            let mu = post.mean
                + if self.lanes {
                    products[j]
                } else {
                    dot(col, beta)
                };
            let prior = self.prior[j];
            let v = (prior - self.colnorm[j]).clamp(0.0, prior);
            if !mu.is_finite() || !v.is_finite() {
                return Err(Error::Numerical {
                    what: "cached prediction".into(),
                });
            }
            mean.push(mu);
            var.push(v);
        }
        Ok((mean, var))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{ExpectedKernel, SquaredExponential};
    use rand::{RngExt, SeedableRng};

    fn random_inputs(n: usize, seed: u64, with_cov: bool) -> (Inputs, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut inputs = Inputs::empty(2).unwrap();
        let mut z = Vec::new();
        for _ in 0..n {
            let u = [rng.random::<f64>(), rng.random::<f64>()];
            let g = if with_cov {
                let a = rng.random::<f64>() * 0.01;
                let b = rng.random::<f64>() * 0.01;
                let c = (rng.random::<f64>() - 0.5) * (a * b).sqrt();
                GaussianInput::new(
                    &DVector::from_column_slice(&u),
                    &DMatrix::from_row_slice(2, 2, &[a, c, c, b]),
                )
                .unwrap()
            } else {
                GaussianInput::point(&u).unwrap()
            };
            inputs.push(&g).unwrap();
            z.push((6.0 * u[0]).sin() + u[1]);
        }
        (inputs, z)
    }

    fn gp() -> Gp<SquaredExponential> {
        GpParams::new(SquaredExponential::new(&[0.2, 0.3], 1.1).unwrap(), 0.1)
            .with_mean(0.3)
            .check()
            .unwrap()
    }

    #[test]
    fn incremental_add_equals_a_refit() {
        let (inputs, z) = random_inputs(40, 1, true);
        let gp = gp();
        let first = Inputs::from_gaussians(
            &(0..30)
                .map(|i| inputs.gaussian(i).unwrap())
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let mut fitted = gp.fit(&first, &z[..30]).unwrap();
        for i in 30..40 {
            fitted.add(&inputs.gaussian(i).unwrap(), z[i]).unwrap();
        }
        let refit = gp.fit(&inputs, &z).unwrap();
        let (q, _) = random_inputs(25, 9, true);
        let (a, a_cov) = fitted.predict_with_covariance(&q).unwrap();
        let (b, b_cov) = refit.predict_with_covariance(&q).unwrap();
        assert!((&a.mean - &b.mean).abs().max() < 1e-9);
        assert!((&a.latent_variance - &b.latent_variance).abs().max() < 1e-9);
        assert!((a_cov - b_cov).abs().max() < 1e-9);
        assert!((fitted.log_marginal_likelihood() - refit.log_marginal_likelihood()).abs() < 1e-9);
    }

    #[test]
    fn incremental_add_with_the_optimal_mean_equals_a_refit() {
        let (inputs, z) = random_inputs(30, 6, true);
        let opt = GpParams::new(gp().kernel().clone(), 0.1)
            .with_mean_policy(MeanPolicy::Optimal)
            .check()
            .unwrap();
        let mut fitted = opt
            .fit(
                &Inputs::from_gaussians(&[inputs.gaussian(0).unwrap()]).unwrap(),
                &z[..1],
            )
            .unwrap();
        for i in 1..30 {
            fitted.add(&inputs.gaussian(i).unwrap(), z[i]).unwrap();
        }
        let refit = opt.fit(&inputs, &z).unwrap();
        assert!((fitted.mean() - refit.mean()).abs() < 1e-9);
        assert!((fitted.alpha() - refit.alpha()).abs().max() < 1e-8);
        let ll = (
            fitted.log_marginal_likelihood_with_gradient(),
            refit.log_marginal_likelihood_with_gradient(),
        );
        assert!((ll.0.value - ll.1.value).abs() < 1e-9);
        for (a, b) in ll.0.gradient.iter().zip(&ll.1.gradient) {
            assert!((a - b).abs() < 1e-7);
        }
    }

    #[test]
    fn query_cache_moments_equal_predict_through_adds_and_a_change_of_hyperparameters() {
        for lanes in [false, true] {
            query_cache_follows_predict(lanes);
        }
    }

    /// The cache (sequential or lane sums) against fresh predictions, through single adds
    /// (odd counts, so the lane sums have remainders) and new hyperparameters.
    fn query_cache_follows_predict(lanes: bool) {
        let (inputs, z) = random_inputs(40, 8, true);
        let (queries, _) = random_inputs(50, 9, true);
        let gp = gp();
        let mut fitted = gp
            .fit(
                &Inputs::from_gaussians(&[inputs.gaussian(0).unwrap()]).unwrap(),
                &z[..1],
            )
            .unwrap();
        let mut cache = if lanes {
            QueryCache::with_lane_sums(queries.clone())
        } else {
            QueryCache::new(queries.clone())
        };
        let check = |cache: &mut QueryCache, fitted: &FittedGp<SquaredExponential>| {
            let (m, v) = cache.moments(fitted).unwrap();
            let p = fitted.predict(&queries).unwrap();
            for j in 0..queries.len() {
                assert!((m[j] - p.mean[j]).abs() < 1e-9, "mean {j}");
                assert!((v[j] - p.latent_variance[j]).abs() < 1e-9, "variance {j}");
            }
        };
        for i in 1..40 {
            fitted.add(&inputs.gaussian(i).unwrap(), z[i]).unwrap();
            if i % 7 == 0 {
                check(&mut cache, &fitted);
            }
        }
        check(&mut cache, &fitted);
        // new hyperparameters: the cache notices and rebuilds
        let other = gp
            .with_log_params(&[-1.0, -1.5, 0.2, -2.0])
            .unwrap()
            .fit(&inputs, &z)
            .unwrap();
        check(&mut cache, &other);
        check(&mut cache, &fitted);
    }

    /// The posterior by the textbook route, one pair at a time: nalgebra's Cholesky of the
    /// dense `K_y`, `m = m0 + k*ᵀ K_y⁻¹ r`, `v = prior - k*ᵀ K_y⁻¹ k*`.
    fn dense_reference(
        gp: &Gp<SquaredExponential>,
        inputs: &Inputs,
        z: &[f64],
        queries: &Inputs,
    ) -> (Vec<f64>, Vec<f64>) {
        let n = inputs.len();
        let k = gp.kernel();
        let ky = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                gp.prior_variance(inputs.get(i)) + gp.noise_std() * gp.noise_std()
            } else {
                k.expected(inputs.get(i), inputs.get(j))
            }
        });
        let chol = ky.cholesky().unwrap();
        let alpha = chol.solve(&DVector::from_fn(n, |i, _| z[i] - gp.mean()));
        (0..queries.len())
            .map(|j| {
                let q = queries.get(j);
                let ks = DVector::from_fn(n, |i, _| k.expected(q, inputs.get(i)));
                let prior = gp.prior_variance(q);
                (gp.mean() + ks.dot(&alpha), prior - ks.dot(&chol.solve(&ks)))
            })
            .unzip()
    }

    #[test]
    fn blocked_predictions_equal_the_dense_reference_and_each_query_alone() {
        // more queries than one block, and a partial last block; points, diagonal and full
        // covariances (the last take the pairwise kernel path)
        for kind in 0..3 {
            let (inputs, z) = match kind {
                0 => random_inputs(300, 11, false),
                1 => {
                    let (p, z) = random_inputs(300, 11, false);
                    let g: Vec<GaussianInput> = (0..300)
                        .map(|i| {
                            let u = p.get(i).mean;
                            GaussianInput::diagonal(u, &[1e-3 * (i % 7) as f64, 2e-3]).unwrap()
                        })
                        .collect();
                    (Inputs::from_gaussians(&g).unwrap(), z)
                }
                _ => random_inputs(300, 11, true),
            };
            let (queries, _) = random_inputs(PREDICT_BLOCK * 2 + 37, 12, kind == 2);
            let gp = gp();
            let fitted = gp.fit(&inputs, &z).unwrap();
            let p = fitted.predict(&queries).unwrap();
            let (mean, var) = dense_reference(&gp, &inputs, &z, &queries);
            for j in 0..queries.len() {
                let scale = 1.0 + mean[j].abs();
                assert!(
                    (p.mean[j] - mean[j]).abs() < 1e-12 * scale,
                    "{kind} mean {j}"
                );
                let prior = gp.prior_variance(queries.get(j));
                assert!(
                    (p.latent_variance[j] - var[j].clamp(0.0, prior)).abs() < 1e-12 * prior,
                    "{kind} variance {j}"
                );
            }
            for j in [0, 1, PREDICT_BLOCK - 1, PREDICT_BLOCK, queries.len() - 1] {
                let alone = Inputs::from_gaussians(&[queries.gaussian(j).unwrap()]).unwrap();
                let a = fitted.predict(&alone).unwrap();
                assert!((a.mean[0] - p.mean[j]).abs() < 1e-13 * (1.0 + p.mean[j].abs()));
                assert!((a.latent_variance[0] - p.latent_variance[j]).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn gradient_predictions_equal_the_dense_reference_alone_and_in_a_batch() {
        // Reference by the textbook route: nalgebra's Cholesky of the dense K_y,
        // m = m0 + k*ᵀα, v = prior - k*ᵀK_y⁻¹k*, ∂m/∂u* = Jᵀα, ∂v/∂u* = -2 JᵀK_y⁻¹k*.
        let (inputs, z) = random_inputs(30, 16, true);
        let gp = gp();
        let fitted = gp.fit(&inputs, &z).unwrap();
        let n = inputs.len();
        let k = gp.kernel();
        let sn2 = gp.noise_std() * gp.noise_std();
        let ky = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                gp.prior_variance(inputs.get(i)) + sn2
            } else {
                k.expected(inputs.get(i), inputs.get(j))
            }
        });
        let chol = ky.cholesky().unwrap();
        let alpha = chol.solve(&DVector::from_fn(n, |i, _| z[i] - gp.mean()));
        let cov = [0.01, 0.02];
        let queries = [
            InputRef::point(&[0.1, 0.1]),
            InputRef {
                mean: &[0.3, 0.6],
                cov: crate::input::CovRef::Diagonal(&cov),
            },
        ];
        let batch = fitted.predict_with_gradients(&queries).unwrap();
        assert_eq!(batch.len(), 2);
        for (s, q) in queries.iter().enumerate() {
            let mut ks = DVector::zeros(n);
            let mut jac = DMatrix::zeros(n, 2);
            let mut g = vec![0.0; 2];
            for i in 0..n {
                ks[i] = k.expected_mean_grad(*q, inputs.get(i), &mut g);
                jac[(i, 0)] = g[0];
                jac[(i, 1)] = g[1];
            }
            let w = chol.solve(&ks);
            let mean = gp.mean() + ks.dot(&alpha);
            let variance = gp.prior_variance(*q) - ks.dot(&w);
            assert!(
                variance > 1e-6,
                "not clamped, so the variance gradient is live"
            );
            let mean_grad = jac.tr_mul(&alpha);
            let variance_grad = jac.tr_mul(&w) * -2.0;
            let alone = fitted
                .predict_with_gradients(std::slice::from_ref(q))
                .unwrap()
                .remove(0);
            for p in [&batch[s], &alone] {
                assert!((p.mean - mean).abs() < 1e-10 * (1.0 + mean.abs()), "{s}");
                assert!((p.latent_variance - variance).abs() < 1e-10, "{s}");
                for d in 0..2 {
                    assert!((p.mean_grad[d] - mean_grad[d]).abs() < 1e-8, "{s} {d}");
                    assert!(
                        (p.variance_grad[d] - variance_grad[d]).abs() < 1e-8,
                        "{s} {d}"
                    );
                }
            }
            assert!((batch[s].mean - alone.mean).abs() < 1e-12);
            assert!((batch[s].latent_variance - alone.latent_variance).abs() < 1e-12);
        }
        assert!(matches!(
            fitted.predict_with_gradients(&[InputRef::point(&[0.1])]),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn predictions_do_not_depend_on_the_number_of_threads_or_the_covariance_request() {
        let (inputs, z) = random_inputs(400, 13, true);
        let (points, zp) = random_inputs(400, 14, false);
        let (queries, _) = random_inputs(PREDICT_BLOCK * 3 + 5, 15, false);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        for (inputs, z) in [(&inputs, &z), (&points, &zp)] {
            let fitted = gp().fit(inputs, z).unwrap();
            let par = fitted.predict(&queries).unwrap();
            let seq = pool.install(|| fitted.predict(&queries).unwrap());
            assert_eq!(
                par, seq,
                "predictions must be bitwise equal on 1 and more threads"
            );
            let (full, _) = fitted.predict_with_covariance(&queries).unwrap();
            assert_eq!(full, par, "the covariance request changes no moment");
            let mut cache = QueryCache::new(queries.clone());
            let cached = cache.moments(&fitted).unwrap();
            let mut cache = QueryCache::new(queries.clone());
            assert_eq!(cached, pool.install(|| cache.moments(&fitted).unwrap()));
        }
    }

    #[test]
    fn full_covariance_diagonal_equals_the_latent_variance_and_is_psd() {
        let (inputs, z) = random_inputs(30, 2, true);
        let fitted = gp().fit(&inputs, &z).unwrap();
        let (q, _) = random_inputs(20, 3, false);
        let (p, c) = fitted.predict_with_covariance(&q).unwrap();
        assert_eq!((c.nrows(), c.ncols()), (20, 20));
        for j in 0..20 {
            assert!((c[(j, j)] - p.latent_variance[j]).abs() < 1e-12);
        }
        let min_eig = c.symmetric_eigenvalues().min();
        assert!(min_eig > -1e-10, "{min_eig}");
    }

    #[test]
    fn empty_data_and_nan_targets_are_rejected() {
        let gp = gp();
        assert!(matches!(
            gp.fit(&Inputs::empty(2).unwrap(), &[]),
            Err(Error::Empty { .. })
        ));
        let (inputs, mut z) = random_inputs(5, 4, false);
        z[3] = f64::NAN;
        assert!(matches!(
            gp.fit(&inputs, &z),
            Err(Error::NotFinite { index: Some(3), .. })
        ));
        let (inputs, z) = random_inputs(5, 4, false);
        assert!(matches!(
            gp.fit(&inputs, &z[..4]),
            Err(Error::DimensionMismatch { .. })
        ));
        let three = Inputs::from_points(&DMatrix::zeros(5, 3)).unwrap();
        assert!(matches!(
            gp.fit(&three, &z),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(), -0.1).check(),
            Err(Error::NotPositive { .. })
        ));
    }

    #[test]
    fn optimal_mean_is_the_generalised_least_squares_estimate() {
        let (inputs, z) = random_inputs(30, 5, true);
        let g = gp();
        let opt = GpParams::new(g.kernel().clone(), 0.1)
            .with_mean_policy(MeanPolicy::Optimal)
            .check()
            .unwrap();
        let fitted = opt.fit(&inputs, &z).unwrap();
        // the LML is maximised in m0: nudging it either way lowers it
        let at = |m0: f64| {
            g.with_mean(m0)
                .unwrap()
                .fit(&inputs, &z)
                .unwrap()
                .log_marginal_likelihood()
        };
        let best = at(fitted.mean());
        assert!((best - fitted.log_marginal_likelihood()).abs() < 1e-10);
        assert!(at(fitted.mean() + 1e-3) < best && at(fitted.mean() - 1e-3) < best);
    }
}
