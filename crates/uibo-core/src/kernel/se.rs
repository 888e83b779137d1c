//! The squared-exponential (SE) kernel with ARD lengthscales and its expectation under
//! Gaussian inputs.

use std::ops::Range;

use super::{Diagonal, ExpectedKernel, ExpectedKernelGradient, Kernel, cross_by_pairs};
use crate::error::{Error, Result, check_dim, check_positive};
use crate::input::{CovRef, Covariance, InputRef, Inputs};
use crate::special;

/// Squared exponential with ARD lengthscales `l_q` and signal std `sf`:
///
/// `k(x, x') = sf² exp(-½ (x-x')ᵀ W⁻¹ (x-x'))`, `W = diag(l_1², …, l_D²)`.
///
/// Its expectation between Gaussian inputs `P_i = N(u_i, S_i)`, `P_j = N(u_j, S_j)` (Girard
/// 2004; Dallaire et al. 2011), with `d = u_i - u_j`, `C = S_i + S_j`, `A = W + C`:
///
/// `k_p(P_i, P_j) = sf² exp(-½ dᵀ A⁻¹ d) / |I + W⁻¹ C|^½`.
///
/// Log-hyperparameters are `θ = (log l_1, …, log l_D, log sf)`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SquaredExponential {
    lengthscales: Vec<f64>,
    signal_std: f64,
}

/// Largest dimension for which per-pair work stays on the stack.
const STACK_DIM: usize = 8;

impl SquaredExponential {
    /// ARD kernel: one lengthscale per dimension (each finite and > 0), `signal_std > 0`.
    pub fn new(lengthscales: &[f64], signal_std: f64) -> Result<Self> {
        if lengthscales.is_empty() {
            return Err(Error::Empty {
                what: "lengthscales".into(),
            });
        }
        for (q, &l) in lengthscales.iter().enumerate() {
            check_positive("lengthscale", Some(q), l)?;
        }
        check_positive("signal_std", None, signal_std)?;
        // the kernel is sf² times a factor ≤ 1: sf² must be a finite number
        if !(signal_std * signal_std).is_finite() {
            return Err(Error::OutOfRange {
                what: "signal_std".into(),
                index: None,
                value: signal_std,
                lower: 0.0,
                upper: f64::MAX.sqrt(),
            });
        }
        Ok(SquaredExponential {
            lengthscales: lengthscales.to_vec(),
            signal_std,
        })
    }

    /// Isotropic kernel: the same lengthscale in every one of `dim` dimensions.
    pub fn isotropic(dim: usize, lengthscale: f64, signal_std: f64) -> Result<Self> {
        Self::new(&vec![lengthscale; dim], signal_std)
    }

    /// The lengthscales `l_q`.
    pub fn lengthscales(&self) -> &[f64] {
        &self.lengthscales
    }

    /// The signal std `sf`.
    pub fn signal_std(&self) -> f64 {
        self.signal_std
    }

    /// Writes the lower Cholesky factor of `A = W + S_a + S_b` (column-major, `D×D`) into `l`
    /// and returns `log |A|`. `A ⪰ W ≻ 0`, so pivots stay positive.
    fn factor_a(&self, sa: CovRef<'_>, sb: CovRef<'_>, l: &mut [f64]) -> f64 {
        let dim = self.lengthscales.len();
        for c in 0..dim {
            for r in c..dim {
                let mut v = sa.entry(r, c, dim) + sb.entry(r, c, dim);
                if r == c {
                    v += self.lengthscales[r] * self.lengthscales[r];
                }
                l[c * dim + r] = v;
            }
        }
        let mut log_det_a = 0.0;
        for j in 0..dim {
            let mut djj = l[j * dim + j];
            for k in 0..j {
                djj -= l[k * dim + j] * l[k * dim + j];
            }
            let ljj = djj.max(f64::MIN_POSITIVE).sqrt();
            l[j * dim + j] = ljj;
            log_det_a += 2.0 * ljj.ln();
            for i in (j + 1)..dim {
                let mut v = l[j * dim + i];
                for k in 0..j {
                    v -= l[k * dim + i] * l[k * dim + j];
                }
                l[j * dim + i] = v / ljj;
            }
        }
        log_det_a
    }

    /// [`ExpectedKernel::expected_cross`] for inputs with full covariances and point queries
    /// (a map predicted from uncertain observations). With a point query, `A = W + S_r`
    /// depends only on the input, so its Cholesky factor and `log |A|` are computed once per
    /// input instead of once per pair; each pair then costs one forward substitution and one
    /// `exp`, with exactly the operations of [`Self::pair`] (so the entries are bitwise equal to
    /// [`ExpectedKernel::expected`]). Inputs without a full covariance go pair by pair.
    fn cross_full_inputs_point_queries(
        &self,
        inputs: &Inputs,
        rows: Range<usize>,
        queries: &Inputs,
        cols: Range<usize>,
        out: &mut [f64],
        stride: usize,
    ) {
        let dim = self.lengthscales.len();
        let sf2 = self.signal_std * self.signal_std;
        let mut log_det_w = 0.0;
        for q in 0..dim {
            log_det_w += 2.0 * self.lengthscales[q].ln();
        }
        // per input: its factor L (column-major, D×D) and log |A|, or None (not full)
        let factors: Vec<Option<([f64; STACK_DIM * STACK_DIM], f64)>> = rows
            .clone()
            .map(|r| {
                let input = inputs.get(r);
                let CovRef::Full(_) = input.cov else {
                    return None;
                };
                let mut l = [0.0f64; STACK_DIM * STACK_DIM];
                let log_det_a = self.factor_a(CovRef::Zero, input.cov, &mut l[..dim * dim]);
                Some((l, log_det_a))
            })
            .collect();
        let nr = rows.len();
        let mut tmp = [0.0f64; STACK_DIM];
        for (j, c) in cols.enumerate() {
            let query = queries.get(c);
            let col = &mut out[j * stride..j * stride + nr];
            for ((v, r), factor) in col.iter_mut().zip(rows.clone()).zip(&factors) {
                let input = inputs.get(r);
                let Some((l, log_det_a)) = factor else {
                    *v = self.expected(query, input);
                    continue;
                };
                for i in 0..dim {
                    let mut t = query.mean[i] - input.mean[i];
                    for k in 0..i {
                        t -= l[k * dim + i] * tmp[k];
                    }
                    tmp[i] = t / l[i * dim + i];
                }
                let quad: f64 = tmp[..dim].iter().map(|t| t * t).sum();
                *v = sf2 * (-0.5 * (quad + log_det_a - log_det_w)).exp();
            }
        }
    }

    /// Core of every expected-kernel evaluation. Returns `k_p` and, when asked, fills
    /// `∂k_p/∂log l_q` (`lgrad`, length D) and `∂k_p/∂u_a = -k_p A⁻¹ d` (`mgrad`, length D).
    fn pair(
        &self,
        ua: &[f64],
        ub: &[f64],
        sa: CovRef<'_>,
        sb: CovRef<'_>,
        lgrad: Option<&mut [f64]>,
        mgrad: Option<&mut [f64]>,
    ) -> f64 {
        let dim = self.lengthscales.len();
        let sf2 = self.signal_std * self.signal_std;
        let full = matches!(sa, CovRef::Full(_)) || matches!(sb, CovRef::Full(_));
        if !full {
            // A is diagonal: A_q = l_q² + c_q.
            let mut quad = 0.0;
            let mut log_det_ratio = 0.0; // log |I + W⁻¹ C| = Σ log(A_q / l_q²)
            for q in 0..dim {
                let l2 = self.lengthscales[q] * self.lengthscales[q];
                let c = diag_entry(sa, q) + diag_entry(sb, q);
                let d = ua[q] - ub[q];
                let aq = l2 + c;
                quad += d * d / aq;
                if c != 0.0 {
                    log_det_ratio += (c / l2).ln_1p();
                }
            }
            let k = sf2 * (-0.5 * (quad + log_det_ratio)).exp();
            if let Some(g) = lgrad {
                for q in 0..dim {
                    let l2 = self.lengthscales[q] * self.lengthscales[q];
                    let aq = l2 + diag_entry(sa, q) + diag_entry(sb, q);
                    let a = (ua[q] - ub[q]) / aq;
                    g[q] = k * (1.0 - l2 / aq + l2 * a * a);
                }
            }
            if let Some(g) = mgrad {
                for q in 0..dim {
                    let l2 = self.lengthscales[q] * self.lengthscales[q];
                    let aq = l2 + diag_entry(sa, q) + diag_entry(sb, q);
                    g[q] = -k * (ua[q] - ub[q]) / aq;
                }
            }
            return k;
        }
        // General case: a small dense Cholesky of A = W + C.
        let mut stack = [0.0f64; STACK_DIM * STACK_DIM + 2 * STACK_DIM];
        let mut heap = Vec::new();
        let buf: &mut [f64] = if dim <= STACK_DIM {
            &mut stack[..dim * dim + 2 * dim]
        } else {
            heap.resize(dim * dim + 2 * dim, 0.0);
            &mut heap
        };
        let (l, rest) = buf.split_at_mut(dim * dim);
        let (a, tmp) = rest.split_at_mut(dim);
        let log_det_a = self.factor_a(sa, sb, l);
        let mut log_det_w = 0.0;
        for q in 0..dim {
            log_det_w += 2.0 * self.lengthscales[q].ln();
        }
        // a = A⁻¹ d by forward then backward substitution; tmp holds L⁻¹ d.
        for i in 0..dim {
            let mut v = ua[i] - ub[i];
            for k in 0..i {
                v -= l[k * dim + i] * tmp[k];
            }
            tmp[i] = v / l[i * dim + i];
        }
        let quad: f64 = tmp.iter().map(|t| t * t).sum();
        for i in (0..dim).rev() {
            let mut v = tmp[i];
            for k in (i + 1)..dim {
                v -= l[i * dim + k] * a[k];
            }
            a[i] = v / l[i * dim + i];
        }
        let k = sf2 * (-0.5 * (quad + log_det_a - log_det_w)).exp();
        if let Some(g) = lgrad {
            // [A⁻¹]_qq = Σ_k (L⁻¹)_kq²: column q of L⁻¹ by forward substitution of e_q.
            for q in 0..dim {
                for t in tmp.iter_mut() {
                    *t = 0.0;
                }
                let mut inv_qq = 0.0;
                for i in q..dim {
                    let mut v = if i == q { 1.0 } else { 0.0 };
                    for kk in q..i {
                        v -= l[kk * dim + i] * tmp[kk];
                    }
                    tmp[i] = v / l[i * dim + i];
                    inv_qq += tmp[i] * tmp[i];
                }
                let l2 = self.lengthscales[q] * self.lengthscales[q];
                g[q] = k * (1.0 - l2 * inv_qq + l2 * a[q] * a[q]);
            }
        }
        if let Some(g) = mgrad {
            for q in 0..dim {
                g[q] = -k * a[q];
            }
        }
        k
    }
}

#[inline]
fn diag_entry(s: CovRef<'_>, q: usize) -> f64 {
    match s {
        CovRef::Zero => 0.0,
        CovRef::Diagonal(v) => v[q],
        CovRef::Full(_) => f64::NAN, // not reached: full covariances take the dense path
    }
}

impl Kernel for SquaredExponential {
    fn dim(&self) -> usize {
        self.lengthscales.len()
    }

    fn log_params(&self) -> Vec<f64> {
        let mut p: Vec<f64> = self.lengthscales.iter().map(|l| l.ln()).collect();
        p.push(self.signal_std.ln());
        p
    }

    fn with_log_params(&self, log_params: &[f64]) -> Result<Self> {
        check_dim("kernel hyperparameters", self.dim() + 1, log_params.len())?;
        let (ls, sf) = log_params.split_at(self.dim());
        let ls: Vec<f64> = ls.iter().map(|v| v.exp()).collect();
        SquaredExponential::new(&ls, sf[0].exp())
    }

    fn param_names(&self) -> Vec<String> {
        let mut names: Vec<String> = (0..self.dim())
            .map(|q| format!("lengthscale[{q}]"))
            .collect();
        names.push("signal_std".into());
        names
    }

    fn variance(&self) -> f64 {
        self.signal_std * self.signal_std
    }

    fn eval(&self, x: &[f64], y: &[f64]) -> f64 {
        let mut quad = 0.0;
        for ((xq, yq), l) in x.iter().zip(y).zip(&self.lengthscales) {
            let d = (xq - yq) / l;
            quad += d * d;
        }
        self.variance() * (-0.5 * quad).exp()
    }

    fn squared_exponential(&self) -> Option<SquaredExponential> {
        Some(self.clone())
    }
}

impl ExpectedKernel for SquaredExponential {
    fn expected(&self, a: InputRef<'_>, b: InputRef<'_>) -> f64 {
        if a.cov == CovRef::Zero && b.cov == CovRef::Zero {
            return self.eval(a.mean, b.mean);
        }
        self.pair(a.mean, b.mean, a.cov, b.cov, None, None)
    }

    fn expected_diag(&self, a: InputRef<'_>, diagonal: Diagonal) -> f64 {
        match diagonal {
            Diagonal::SameInput => self.variance(),
            // sf² / |I + 2 W⁻¹ S|^½: the pair formula with d = 0 and C = S + S.
            Diagonal::Embedding => self.pair(a.mean, a.mean, a.cov, a.cov, None, None),
        }
    }

    /// Vectorised when no input or query has a full covariance (points and diagonal
    /// covariances): the inputs' means (and variances) are laid out one dimension at a time, each
    /// column accumulates `Σ_q d_q² / A_q` and `Π_q (1 + c_q / l_q²)` over contiguous slices,
    /// then takes `sf² exp(-½ Σ) / sqrt(Π)` with the branch-free `exp`. Agrees with
    /// [`ExpectedKernel::expected`] to a few ulp. Full covariances take the pairwise path.
    fn expected_cross(
        &self,
        inputs: &Inputs,
        rows: Range<usize>,
        queries: &Inputs,
        cols: Range<usize>,
        out: &mut [f64],
        stride: usize,
    ) {
        self.cross_columns(inputs, rows, queries, cols, out, stride, Isa::Best);
    }
}

/// Which instruction set the vectorised column loops run on: the best one found at run time
/// (what every caller gets), or the baseline, which lets a test hold the two to the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Best,
    #[cfg(test)]
    Baseline,
}

impl SquaredExponential {
    /// [`ExpectedKernel::expected_cross`] with the instruction set chosen by `isa`.
    #[allow(clippy::too_many_arguments)]
    fn cross_columns(
        &self,
        inputs: &Inputs,
        rows: Range<usize>,
        queries: &Inputs,
        cols: Range<usize>,
        out: &mut [f64],
        stride: usize,
        isa: Isa,
    ) {
        let full = |c: &Covariance| matches!(c, Covariance::Full(_));
        let inv_l: Vec<f64> = self.lengthscales.iter().map(|l| 1.0 / l).collect();
        // 1/l² must be finite for the products below (l ≳ 1e-154; smaller lengthscales are
        // legal but degenerate and go pair by pair, which divides instead)
        let degenerate = inv_l.iter().any(|il| !(il * il).is_finite());
        let point_queries = queries.covs[cols.clone()]
            .iter()
            .all(|c| matches!(c, Covariance::Zero));
        if inputs.covs[rows.clone()].iter().any(full)
            && point_queries
            && !degenerate
            && self.dim() <= STACK_DIM
        {
            return self.cross_full_inputs_point_queries(inputs, rows, queries, cols, out, stride);
        }
        if inputs.covs[rows.clone()].iter().any(full)
            || queries.covs[cols.clone()].iter().any(full)
            || degenerate
        {
            return cross_by_pairs(self, inputs, rows, queries, cols, out, stride);
        }
        let (dim, nr, sf2) = (self.dim(), rows.len(), self.variance());
        let l2: Vec<f64> = self.lengthscales.iter().map(|l| l * l).collect();
        // the inputs, dimension-major: means[q * nr + k] = u_{rows.start + k, q}
        let mut means = vec![0.0; dim * nr];
        for (k, r) in rows.clone().enumerate() {
            for (q, &u) in inputs.get(r).mean.iter().enumerate() {
                means[q * nr + k] = u;
            }
        }
        let diagonal = |c: &Covariance| matches!(c, Covariance::Diagonal(_));
        let input_vars = inputs.covs[rows.clone()].iter().any(diagonal);
        let (mut vars, mut det) = (Vec::new(), Vec::new());
        if input_vars || queries.covs[cols.clone()].iter().any(diagonal) {
            vars = vec![0.0; dim * nr];
            for (k, r) in rows.clone().enumerate() {
                if let Covariance::Diagonal(v) = &inputs.covs[r] {
                    for (q, &c) in v.iter().enumerate() {
                        vars[q * nr + k] = c;
                    }
                }
            }
            det = vec![0.0; nr];
        }
        // the column loops are compiled for the best instruction set found at run time (AVX2 or
        // the baseline): the same IEEE operations either way, no fused multiply-adds, so the
        // results do not depend on the machine
        let op = CrossColumns {
            sf2,
            inv_l: &inv_l,
            l2: &l2,
            means: &means,
            vars: &vars,
            det: &mut det,
            input_vars,
            queries,
            cols,
            out,
            stride,
        };
        match isa {
            Isa::Best => pulp::Arch::new().dispatch(op),
            #[cfg(test)]
            Isa::Baseline => pulp::Simd::vectorize(pulp::Scalar::new(), op),
        }
    }
}

impl ExpectedKernelGradient for SquaredExponential {
    /// `∂ log k_p / ∂ log sf = 2`, `∂ log k_p / ∂ log l_q = 1 - l_q² [A⁻¹]_qq + l_q² a_q²` with
    /// `a = A⁻¹ d`.
    fn expected_param_grad(&self, a: InputRef<'_>, b: InputRef<'_>, grad: &mut [f64]) -> f64 {
        let dim = self.dim();
        let k = self.pair(a.mean, b.mean, a.cov, b.cov, Some(&mut grad[..dim]), None);
        grad[dim] = 2.0 * k;
        k
    }

    /// Same-input: `∂/∂ log l_q = 0`, `∂/∂ log sf = 2 sf²`. Embedding: the pair formula at
    /// `d = 0`, `C = 2S`.
    fn expected_diag_param_grad(
        &self,
        a: InputRef<'_>,
        diagonal: Diagonal,
        grad: &mut [f64],
    ) -> f64 {
        let dim = self.dim();
        match diagonal {
            Diagonal::SameInput => {
                grad[..dim].iter_mut().for_each(|g| *g = 0.0);
                grad[dim] = 2.0 * self.variance();
                self.variance()
            }
            Diagonal::Embedding => self.expected_param_grad(a, a, grad),
        }
    }

    /// `∂k_p/∂u_a = -k_p A⁻¹ d`.
    fn expected_mean_grad(&self, a: InputRef<'_>, b: InputRef<'_>, grad: &mut [f64]) -> f64 {
        self.pair(a.mean, b.mean, a.cov, b.cov, None, Some(grad))
    }
}

/// The column loop of [`SquaredExponential::expected_cross`]'s vectorised path, a
/// [`pulp::WithSimd`] so that it is compiled (inlined) for each instruction set pulp dispatches to.
struct CrossColumns<'a> {
    sf2: f64,
    inv_l: &'a [f64],
    l2: &'a [f64],
    /// inputs' means (and variances), dimension-major, `nr` per dimension
    means: &'a [f64],
    vars: &'a [f64],
    det: &'a mut [f64],
    input_vars: bool,
    queries: &'a Inputs,
    cols: Range<usize>,
    out: &'a mut [f64],
    stride: usize,
}

impl pulp::WithSimd for CrossColumns<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let dim = self.inv_l.len();
        let nr = self.means.len() / dim;
        let stride = self.stride;
        for (j, c) in self.cols.enumerate() {
            let query = self.queries.get(c);
            let col = &mut self.out[j * stride..j * stride + nr];
            col.iter_mut().for_each(|v| *v = 0.0);
            match query.cov {
                CovRef::Zero if !self.input_vars => {
                    // points against points: sf² exp(-½ Σ_q ((u_q - x_q) / l_q)²)
                    for q in 0..dim {
                        let (u, il) = (query.mean[q], self.inv_l[q]);
                        for (v, &x) in col.iter_mut().zip(&self.means[q * nr..(q + 1) * nr]) {
                            let d = (u - x) * il;
                            *v += d * d;
                        }
                    }
                    for v in col.iter_mut() {
                        *v = self.sf2 * special::exp(-0.5 * *v);
                    }
                }
                _ => {
                    self.det.iter_mut().for_each(|v| *v = 1.0);
                    for q in 0..dim {
                        let u = query.mean[q];
                        let cq = match query.cov {
                            CovRef::Diagonal(v) => v[q],
                            _ => 0.0,
                        };
                        let (l2q, il2) = (self.l2[q], self.inv_l[q] * self.inv_l[q]);
                        let xs = &self.means[q * nr..(q + 1) * nr];
                        let cs = &self.vars[q * nr..(q + 1) * nr];
                        for ((v, dt), (&x, &s)) in col
                            .iter_mut()
                            .zip(self.det.iter_mut())
                            .zip(xs.iter().zip(cs))
                        {
                            let (d, cc) = (u - x, cq + s);
                            *v += d * d / (l2q + cc);
                            *dt *= 1.0 + cc * il2;
                        }
                    }
                    for (v, dt) in col.iter_mut().zip(self.det.iter()) {
                        *v = self.sf2 * special::exp(-0.5 * *v) / dt.sqrt();
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::GaussianInput;
    use nalgebra::{DMatrix, DVector};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn full_input(mean: &[f64], cov_rows: &[f64]) -> GaussianInput {
        let d = mean.len();
        GaussianInput::new(
            &DVector::from_column_slice(mean),
            &DMatrix::from_row_slice(d, d, cov_rows),
        )
        .unwrap()
    }

    fn sample(input: &GaussianInput, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
        let d = input.dim();
        let chol = input.cov_matrix().cholesky().unwrap().l();
        let z = DVector::from_fn(d, |_, _| StandardNormal.sample(rng));
        (DVector::from_column_slice(input.mean()) + chol * z)
            .as_slice()
            .to_vec()
    }

    #[test]
    fn expected_kernel_matches_monte_carlo_for_full_covariances_and_ard() {
        // 400k independent pairs: the MC standard error of a mean of values ≤ sf² = 1.44 is below
        // 1.44/sqrt(4e5) ≈ 2.3e-3, so 1e-2 is a > 4σ bound.
        let kernel = SquaredExponential::new(&[0.3, 0.7], 1.2).unwrap();
        let a = full_input(&[0.1, -0.2], &[0.05, 0.02, 0.02, 0.08]);
        let b = full_input(&[0.4, 0.3], &[0.09, -0.03, -0.03, 0.04]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 400_000;
        let mc: f64 = (0..n)
            .map(|_| kernel.eval(&sample(&a, &mut rng), &sample(&b, &mut rng)))
            .sum::<f64>()
            / n as f64;
        let closed = kernel.expected(a.as_ref(), b.as_ref());
        assert!((mc - closed).abs() < 1e-2, "mc {mc} closed {closed}");
        // and the closed form is far from the plain kernel at the means, so the test has teeth
        assert!((kernel.eval(a.mean(), b.mean()) - closed).abs() > 5e-2);
    }

    #[test]
    fn expected_kernel_equals_the_se_kernel_at_zero_covariance() {
        let kernel = SquaredExponential::new(&[0.3, 0.7, 1.1], 0.8).unwrap();
        let a = GaussianInput::point(&[0.1, 0.2, 0.3]).unwrap();
        let b = GaussianInput::point(&[-0.4, 0.5, 0.0]).unwrap();
        let direct = 0.64
            * (-0.5f64
                * ((0.5f64 / 0.3).powi(2) + (0.3f64 / 0.7).powi(2) + (0.3f64 / 1.1).powi(2)))
            .exp();
        assert_eq!(
            kernel.expected(a.as_ref(), b.as_ref()),
            kernel.eval(a.mean(), b.mean())
        );
        assert!((kernel.eval(a.mean(), b.mean()) - direct).abs() < 1e-15);
        // the dense path with a zero block agrees with the fast path
        let c = full_input(
            &[-0.4, 0.5, 0.0],
            &[0.0, 0.0, 0.0, 0.0, 1e-300, 1e-301, 0.0, 1e-301, 1e-300],
        );
        assert!((kernel.expected(a.as_ref(), c.as_ref()) - direct).abs() < 1e-14);
    }

    #[test]
    fn dense_and_diagonal_paths_agree_on_diagonal_covariances() {
        let kernel = SquaredExponential::new(&[0.3, 0.7], 1.0).unwrap();
        let a = GaussianInput::diagonal(&[0.1, 0.2], &[0.01, 0.04]).unwrap();
        let b = GaussianInput::diagonal(&[0.3, -0.1], &[0.02, 0.03]).unwrap();
        let tiny = 1e-17; // a tiny off-diagonal forces the dense path
        let bf = full_input(&[0.3, -0.1], &[0.02, tiny, tiny, 0.03]);
        let mut g1 = [0.0; 3];
        let mut g2 = [0.0; 3];
        let k1 = kernel.expected_param_grad(a.as_ref(), b.as_ref(), &mut g1);
        let k2 = kernel.expected_param_grad(a.as_ref(), bf.as_ref(), &mut g2);
        assert!((k1 - k2).abs() < 1e-14);
        for q in 0..3 {
            assert!((g1[q] - g2[q]).abs() < 1e-13, "{g1:?} {g2:?}");
        }
    }

    #[test]
    fn embedding_diagonal_is_the_determinant_term_and_same_input_is_sf2() {
        let kernel = SquaredExponential::new(&[0.5, 0.25], 2.0).unwrap();
        let a = GaussianInput::diagonal(&[0.0, 0.0], &[0.1, 0.05]).unwrap();
        let det: f64 = (1.0 + 2.0 * 0.1 / 0.25) * (1.0 + 2.0 * 0.05 / 0.0625);
        assert!(
            (kernel.expected_diag(a.as_ref(), Diagonal::Embedding) - 4.0 / det.sqrt()).abs()
                < 1e-14
        );
        assert_eq!(kernel.expected_diag(a.as_ref(), Diagonal::SameInput), 4.0);
    }

    #[test]
    fn cross_covariance_blocks_equal_the_pairwise_expected_kernel() {
        use rand::RngExt;
        let kernel = SquaredExponential::new(&[0.3, 0.7, 0.2], 1.3).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut draw = |kind: usize| {
            let u: Vec<f64> = (0..3).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
            let v: Vec<f64> = (0..3).map(|_| rng.random::<f64>() * 0.05).collect();
            match kind {
                0 => GaussianInput::point(&u).unwrap(),
                1 => GaussianInput::diagonal(&u, &v).unwrap(),
                _ => full_input(
                    &u,
                    &[
                        v[0] + 0.02,
                        0.01,
                        0.0,
                        0.01,
                        v[1] + 0.02,
                        0.0,
                        0.0,
                        0.0,
                        v[2],
                    ],
                ),
            }
        };
        // (input kinds, query kinds): points only, diagonal mixed with points, some full
        for (ik, qk) in [
            (&[0][..], &[0][..]),
            (&[0, 1], &[0, 1]),
            (&[0], &[1]),
            (&[0, 1, 2], &[0]),
        ] {
            let inputs: Vec<GaussianInput> = (0..37).map(|i| draw(ik[i % ik.len()])).collect();
            let queries: Vec<GaussianInput> = (0..11).map(|j| draw(qk[j % qk.len()])).collect();
            let (inputs, queries) = (
                Inputs::from_gaussians(&inputs).unwrap(),
                Inputs::from_gaussians(&queries).unwrap(),
            );
            let (rows, cols, stride) = (3..37, 2..9, 40);
            let mut out = vec![f64::NAN; stride * cols.len()];
            kernel.expected_cross(
                &inputs,
                rows.clone(),
                &queries,
                cols.clone(),
                &mut out,
                stride,
            );
            for (j, c) in cols.clone().enumerate() {
                for (k, r) in rows.clone().enumerate() {
                    let want = kernel.expected(queries.get(c), inputs.get(r));
                    let got = out[j * stride + k];
                    // the exponent's rounding, relative to its size, carries over to the value
                    let exponent = (kernel.variance() / want).ln();
                    assert!(
                        (got - want).abs() <= 4e-16 * (4.0 + exponent) * want,
                        "{ik:?} {qk:?} ({r}, {c}): {got} vs {want}"
                    );
                }
                assert!(
                    out[j * stride + rows.len()..(j + 1) * stride]
                        .iter()
                        .all(|v| v.is_nan())
                );
            }
            // full covariances with point queries take the per-input factor path, which
            // performs exactly the pairwise operations
            if ik.contains(&2) && qk == [0] {
                for (j, c) in cols.clone().enumerate() {
                    for (k, r) in rows.clone().enumerate() {
                        let want = kernel.expected(queries.get(c), inputs.get(r));
                        assert_eq!(out[j * stride + k].to_bits(), want.to_bits(), "({r}, {c})");
                    }
                }
            }
            // a column does not depend on the block it is computed in
            let mut one = vec![0.0; rows.len()];
            kernel.expected_cross(&inputs, rows.clone(), &queries, 5..6, &mut one, rows.len());
            assert_eq!(one[..], out[3 * stride..3 * stride + rows.len()]);
        }
    }

    /// "Every machine computes the same bits": the column loops compiled for AVX2 (what pulp
    /// dispatches to here) and for the baseline instruction set give identical values, for
    /// points and diagonal covariances on either side, over block sizes that leave SIMD tails.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_and_the_baseline_column_loops_give_the_same_bits() {
        use rand::RngExt;
        assert!(
            matches!(pulp::Arch::new(), pulp::Arch::V3(_)),
            "this machine has no AVX2/FMA (x86-64-v3): the comparison would be baseline against baseline"
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for dim in [1usize, 2, 3, 5] {
            let ls: Vec<f64> = (0..dim).map(|_| 0.05 + rng.random::<f64>()).collect();
            let kernel = SquaredExponential::new(&ls, 0.5 + rng.random::<f64>()).unwrap();
            let mut draw = |variances: bool| {
                let u: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() * 4.0 - 2.0).collect();
                if variances {
                    let v: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() * 0.3).collect();
                    GaussianInput::diagonal(&u, &v).unwrap()
                } else {
                    GaussianInput::point(&u).unwrap()
                }
            };
            for (input_vars, query_vars) in
                [(false, false), (true, false), (false, true), (true, true)]
            {
                for n in [1usize, 3, 4, 7, 33] {
                    let inputs: Vec<GaussianInput> =
                        (0..n).map(|i| draw(input_vars && i % 3 != 1)).collect();
                    let queries: Vec<GaussianInput> =
                        (0..9).map(|j| draw(query_vars && j % 2 == 0)).collect();
                    let (inputs, queries) = (
                        Inputs::from_gaussians(&inputs).unwrap(),
                        Inputs::from_gaussians(&queries).unwrap(),
                    );
                    let mut best = vec![f64::NAN; n * 9];
                    let mut base = vec![f64::NAN; n * 9];
                    kernel.cross_columns(&inputs, 0..n, &queries, 0..9, &mut best, n, Isa::Best);
                    kernel.cross_columns(
                        &inputs,
                        0..n,
                        &queries,
                        0..9,
                        &mut base,
                        n,
                        Isa::Baseline,
                    );
                    for (k, (a, b)) in best.iter().zip(&base).enumerate() {
                        assert!(a.is_finite() && *a > 0.0, "dim {dim} n {n} [{k}] = {a}");
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "dim {dim} n {n} vars ({input_vars}, {query_vars}) [{k}]: {a} vs {b}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn cross_covariances_with_degenerate_lengthscales_equal_the_pairwise_kernel() {
        // 1/l² overflows below ~1e-154 (and 1/l for subnormal l): with duplicated inputs,
        // 0·∞ would give NaN where the pairwise formula gives sf²
        let x = [[0.5], [0.5], [0.25]];
        let inputs = Inputs::from_gaussians(&[
            GaussianInput::point(&x[0]).unwrap(),
            GaussianInput::diagonal(&x[1], &[0.0]).unwrap(),
            GaussianInput::diagonal(&x[2], &[1e-3]).unwrap(),
        ])
        .unwrap();
        for l in [1e-310, 1e-200, 1e-160, 1e150, 1e300] {
            let kernel = SquaredExponential::new(&[l], 2.0).unwrap();
            let mut out = [0.0; 9];
            kernel.expected_cross(&inputs, 0..3, &inputs, 0..3, &mut out, 3);
            for (j, col) in out.chunks(3).enumerate() {
                for (i, &got) in col.iter().enumerate() {
                    let want = kernel.expected(inputs.get(j), inputs.get(i));
                    assert!(
                        !got.is_nan() && (got - want).abs() <= 1e-14 * want,
                        "{l}: {got} {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn bad_hyperparameters_are_rejected_with_their_index() {
        assert!(matches!(
            SquaredExponential::new(&[0.1, -1.0], 1.0),
            Err(Error::NotPositive { index: Some(1), .. })
        ));
        assert!(matches!(
            SquaredExponential::new(&[0.1], 0.0),
            Err(Error::NotPositive { .. })
        ));
        assert!(matches!(
            SquaredExponential::new(&[f64::NAN], 1.0),
            Err(Error::NotFinite { .. })
        ));
        assert!(matches!(
            SquaredExponential::new(&[], 1.0),
            Err(Error::Empty { .. })
        ));
    }
}
