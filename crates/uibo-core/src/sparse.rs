//! A sparse GP over Gaussian inputs: the collapsed variational bound (Titsias 2009) with the
//! Ψ statistics of uncertain inputs ([`crate::psi`]), built from sums over observations so
//! that observations stream in (first part of the sparse model; docs/method.md §10).
//!
//! With inducing points `Z` (`M × D`), `K_mm = k(Z, Z) + ε I`, noise variance `σ²`, the fixed
//! constant mean `m0` and `r_i = y_i - m0`, everything depends on the data through
//! `n`, `ψ0 = n sf²`, `c = Ψ1ᵀ r`, `Ψ2` and `rᵀr`. With `A = K_mm + σ⁻² Ψ2`:
//!
//! `F = -n/2 log(2π σ²) - rᵀr / (2σ²) + ½ log|K_mm| - ½ log|A| + cᵀ A⁻¹ c / (2σ⁴)
//!      - ψ0 / (2σ²) + tr(K_mm⁻¹ Ψ2) / (2σ²)`,
//!
//! a lower bound on the log marginal likelihood of the uncertain-input model (at point inputs
//! with `Z` = the inputs it equals the exact one). The posterior of the inducing values gives,
//! at a query `q` (a point or a distribution, through the expected kernel as in the exact GP):
//!
//! `mean(q) = m0 + σ⁻² k_qᵀ A⁻¹ c`, `var(q) = k(q, q) - k_qᵀ (K_mm⁻¹ - A⁻¹) k_q`,
//!
//! with `k_q = E[k(q, Z)]` and `k(q, q)` the expected kernel's diagonal (same-input: `sf²`).

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use crate::error::{Error, Result, check_dim, check_finite, check_nonnegative, check_positive};
use crate::input::{InputRef, Inputs};
use crate::kernel::{Diagonal, ExpectedKernel, Kernel, SquaredExponential};
use crate::psi::{check_inducing, psi2_term_unchecked};

/// Relative jitter added to `K_mm`'s diagonal (times `sf²`).
const JITTER: f64 = 1e-10;

/// The sufficient statistics of a sparse GP and its lazily refreshed factors.
#[derive(Debug, Clone)]
pub struct SparseGp {
    kernel: SquaredExponential,
    noise_std: f64,
    mean: f64,
    inducing: DMatrix<f64>,
    kmm: Cholesky<f64, Dyn>,
    n: usize,
    c: DVector<f64>,
    psi2: DMatrix<f64>,
    rr: f64,
    b: Option<Cholesky<f64, Dyn>>,
}

fn inducing_row(z: &DMatrix<f64>, a: usize) -> Vec<f64> {
    z.row(a).iter().copied().collect()
}

impl SparseGp {
    /// An empty model with the kernel, the noise std `σ > 0`, the fixed prior mean `m0` and the
    /// inducing points (rows of `inducing`).
    pub fn new(
        kernel: SquaredExponential,
        noise_std: f64,
        mean: f64,
        inducing: DMatrix<f64>,
    ) -> Result<Self> {
        let jitter = JITTER * kernel.variance();
        SparseGp::with_jitter(kernel, noise_std, mean, inducing, jitter)
    }

    /// As [`SparseGp::new`] with the absolute jitter `ε ≥ 0` added to `K_mm`'s diagonal
    /// (default `1e-10 sf²`; GPy's VarDTC adds `1e-8`).
    pub fn with_jitter(
        kernel: SquaredExponential,
        noise_std: f64,
        mean: f64,
        inducing: DMatrix<f64>,
        jitter: f64,
    ) -> Result<Self> {
        check_nonnegative("jitter", jitter)?;
        check_positive("noise std", None, noise_std)?;
        check_finite("prior mean", None, mean)?;
        check_inducing(&kernel, &inducing)?;
        let m = inducing.nrows();
        let kmm = DMatrix::from_fn(m, m, |a, b| {
            kernel.eval(&inducing_row(&inducing, a), &inducing_row(&inducing, b))
                + if a == b { jitter } else { 0.0 }
        });
        let kmm = kmm.cholesky().ok_or_else(|| Error::Numerical {
            what: "K_mm of the inducing points (are two of them equal?)".into(),
        })?;
        Ok(SparseGp {
            kernel,
            noise_std,
            mean,
            kmm,
            n: 0,
            c: DVector::zeros(m),
            psi2: DMatrix::zeros(m, m),
            rr: 0.0,
            b: None,
            inducing,
        })
    }

    /// Adds the observation `y` at the Gaussian input `x` (O(M²) for the statistics; the
    /// factor of `A` is refreshed at the next bound or prediction).
    pub fn add(&mut self, x: InputRef<'_>, y: f64) -> Result<()> {
        check_dim("input dimension", self.kernel.dim(), x.mean.len())?;
        check_finite("target", None, y)?;
        let term = psi2_term_unchecked(&self.kernel, x, &self.inducing)?;
        let r = y - self.mean;
        for a in 0..self.inducing.nrows() {
            let z = inducing_row(&self.inducing, a);
            self.c[a] += r * self.kernel.expected(x, InputRef::point(&z));
        }
        self.psi2 += term;
        self.rr += r * r;
        self.n += 1;
        self.b = None;
        Ok(())
    }

    /// Adds every observation of a batch.
    pub fn add_all(&mut self, inputs: &Inputs, targets: &[f64]) -> Result<()> {
        check_dim("targets", inputs.len(), targets.len())?;
        for (i, &y) in targets.iter().enumerate() {
            self.add(inputs.get(i), y)?;
        }
        Ok(())
    }

    /// The inducing points `Z` (`M × D`).
    pub fn inducing_points(&self) -> &DMatrix<f64> {
        &self.inducing
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no observations.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    fn noise_var(&self) -> f64 {
        self.noise_std * self.noise_std
    }

    /// `L⁻¹ v` for the Cholesky factor `L` of `K_mm`.
    fn whiten(&self, v: &DVector<f64>) -> DVector<f64> {
        self.kmm
            .l_dirty()
            .solve_lower_triangular(v)
            .unwrap_or_else(|| DVector::from_element(v.len(), f64::NAN))
    }

    /// The Cholesky factor of `B = I + σ⁻² L⁻¹ Ψ2 L⁻ᵀ` (so `A = K_mm + σ⁻² Ψ2 = L B Lᵀ`;
    /// computed when the data changed). Working with `B` instead of `A` keeps the bound
    /// accurate when `K_mm` is ill-conditioned (inducing points closer than a lengthscale).
    fn b_factor(&mut self) -> Result<Cholesky<f64, Dyn>> {
        if let Some(b) = &self.b {
            return Ok(b.clone());
        }
        let l = self.kmm.l();
        let half = l
            .solve_lower_triangular(&self.psi2)
            .ok_or_else(|| Error::Numerical {
                what: "L⁻¹ Ψ2 of the sparse GP".into(),
            })?;
        let inner =
            l.solve_lower_triangular(&half.transpose())
                .ok_or_else(|| Error::Numerical {
                    what: "L⁻¹ Ψ2 L⁻ᵀ of the sparse GP".into(),
                })?;
        let m = inner.nrows();
        let b = DMatrix::from_fn(m, m, |r, c| {
            0.5 * (inner[(r, c)] + inner[(c, r)]) / self.noise_var()
                + if r == c { 1.0 } else { 0.0 }
        });
        let factor = b.cholesky().ok_or_else(|| Error::Numerical {
            what: "I + L⁻¹ Ψ2 L⁻ᵀ / σ² of the sparse GP".into(),
        })?;
        self.b = Some(factor.clone());
        Ok(factor)
    }

    /// The collapsed bound `F` of the module docs (a lower bound on the log marginal
    /// likelihood), evaluated as `-n/2 log(2πσ²) - rᵀr/(2σ²) - ½ log|B| + |L_B⁻¹ L⁻¹ c|²/(2σ⁴)
    /// - ψ0/(2σ²) + tr(B - I)/2` with `B = I + σ⁻² L⁻¹ Ψ2 L⁻ᵀ`.
    pub fn bound(&mut self) -> Result<f64> {
        let s2 = self.noise_var();
        let (n, rr) = (self.n as f64, self.rr);
        let psi0 = n * self.kernel.variance();
        let wc = self.whiten(&self.c);
        let b = self.b_factor()?;
        let log_det_b = 2.0 * b.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        let v = b
            .l_dirty()
            .solve_lower_triangular(&wc)
            .unwrap_or_else(|| DVector::from_element(wc.len(), f64::NAN));
        // tr(B - I) = tr(L⁻¹ Ψ2 L⁻ᵀ) / σ², from B's factor: tr(L_B L_Bᵀ) - M.
        let trace_b = b.l().iter().map(|x| x * x).sum::<f64>() - wc.len() as f64;
        let value =
            -0.5 * n * (2.0 * std::f64::consts::PI * s2).ln() - 0.5 * rr / s2 - 0.5 * log_det_b
                + 0.5 * v.norm_squared() / (s2 * s2)
                - 0.5 * psi0 / s2
                + 0.5 * trace_b;
        if !value.is_finite() {
            return Err(Error::Numerical {
                what: "the sparse GP's bound".into(),
            });
        }
        Ok(value)
    }

    /// Posterior mean and latent variance at each query (points or distributions).
    pub fn predict(&mut self, queries: &Inputs) -> Result<(Vec<f64>, Vec<f64>)> {
        check_dim("query dimension", self.kernel.dim(), queries.dim())?;
        let s2 = self.noise_var();
        let m = self.inducing.nrows();
        let b = self.b_factor()?;
        // mean = m0 + σ⁻² (L⁻¹k)ᵀ B⁻¹ (L⁻¹c); var = k(q,q) - |L⁻¹k|² + (L⁻¹k)ᵀ B⁻¹ (L⁻¹k).
        let weights = b.solve(&self.whiten(&self.c)) / s2;
        let mut means = Vec::with_capacity(queries.len());
        let mut vars = Vec::with_capacity(queries.len());
        let mut kq = DVector::zeros(m);
        for j in 0..queries.len() {
            let q = queries.get(j);
            for a in 0..m {
                let z = inducing_row(&self.inducing, a);
                kq[a] = self.kernel.expected(q, InputRef::point(&z));
            }
            let wk = self.whiten(&kq);
            means.push(self.mean + wk.dot(&weights));
            let u = b
                .l_dirty()
                .solve_lower_triangular(&wk)
                .unwrap_or_else(|| DVector::from_element(m, f64::NAN));
            let prior = self.kernel.expected_diag(q, Diagonal::SameInput);
            vars.push(prior - wk.norm_squared() + u.norm_squared());
        }
        Ok((means, vars))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::GpParams;

    #[test]
    fn at_points_with_inducing_points_at_the_inputs_it_is_the_exact_gp() {
        let kernel = SquaredExponential::new(&[0.3, 0.5], 1.2).unwrap();
        let x = DMatrix::from_row_slice(5, 2, &[0.1, 0.2, 0.4, 0.8, 0.7, 0.3, 0.9, 0.9, 0.2, 0.6]);
        let y = [3.1, 2.4, 3.9, 2.2, 3.0];
        let inputs = Inputs::from_points(&x).unwrap();
        let exact = GpParams::new(kernel.clone(), 0.2)
            .with_mean(3.0)
            .check()
            .unwrap()
            .fit(&inputs, &y)
            .unwrap();
        let mut sparse = SparseGp::new(kernel, 0.2, 3.0, x.clone()).unwrap();
        sparse.add_all(&inputs, &y).unwrap();
        let lml = exact.log_marginal_likelihood();
        let bound = sparse.bound().unwrap();
        assert!((bound - lml).abs() < 1e-6 * lml.abs(), "{bound} vs {lml}");
        let q = Inputs::from_points(&DMatrix::from_row_slice(2, 2, &[0.5, 0.5, 0.0, 1.0])).unwrap();
        let (mean, var) = sparse.predict(&q).unwrap();
        let p = exact.predict(&q).unwrap();
        for j in 0..2 {
            assert!(
                (mean[j] - p.mean[j]).abs() < 1e-7,
                "{} vs {}",
                mean[j],
                p.mean[j]
            );
            assert!((var[j] - p.latent_variance[j]).abs() < 1e-7);
        }
    }
}
