//! Ψ statistics of the squared-exponential kernel over Gaussian inputs: the sums a sparse GP
//! with inducing points `Z` needs (the variational bound of Titsias 2009 with uncertain inputs;
//! first part of the sparse GP, docs/method.md).
//!
//! For inputs `x_i ~ N(u_i, S_i)` (full covariances), inducing points `z_1 … z_M`, and the SE
//! kernel `k(x, y) = sf² exp(-½ (x - y)ᵀ Λ⁻¹ (x - y))`, `Λ = diag(l²)`:
//!
//! * `ψ0 = Σ_i E[k(x_i, x_i)] = n sf²`;
//! * `Ψ1[i, a] = E[k(x_i, z_a)] = sf² |Λ|^{½} |Λ + S_i|^{-½} exp(-½ (u_i - z_a)ᵀ (Λ + S_i)⁻¹ (u_i - z_a))`
//!   (the expected kernel between `N(u_i, S_i)` and the point `z_a`);
//! * `Ψ2[a, b] = Σ_i E[k(z_a, x_i) k(x_i, z_b)]`, where each term is
//!   `sf⁴ exp(-¼ (z_a - z_b)ᵀ Λ⁻¹ (z_a - z_b)) · |Λ/2|^{½} |Λ/2 + S_i|^{-½}
//!   · exp(-½ (u_i - z̄)ᵀ (Λ/2 + S_i)⁻¹ (u_i - z̄))`, `z̄ = (z_a + z_b) / 2`:
//!   the product of two SE kernels is `exp(-¼ ‖z_a - z_b‖²_Λ⁻¹)` times an SE-shaped bump of
//!   covariance `Λ/2` at `z̄`, whose expectation under `N(u_i, S_i)` is a Gaussian integral.
//!
//! Each statistic is a sum over observations, so a streaming model adds one observation's
//! terms ([`psi2_term`]) as it arrives.

use nalgebra::DMatrix;

use crate::error::{Error, Result, check_dim};
use crate::input::{InputRef, Inputs};
use crate::kernel::{ExpectedKernel, Kernel, SquaredExponential};

/// `ψ0`, `Ψ1` (`n × M`) and `Ψ2` (`M × M`, symmetric) of a batch of inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct PsiStatistics {
    /// `ψ0 = n sf²`.
    pub psi0: f64,
    /// `Ψ1[i, a] = E[k(x_i, z_a)]`.
    pub psi1: DMatrix<f64>,
    /// `Ψ2 = Σ_i E[k(Z, x_i) k(x_i, Z)]`.
    pub psi2: DMatrix<f64>,
}

/// The inducing points: `M ≥ 1` finite rows of the kernel's dimension.
pub(crate) fn check_inducing(kernel: &SquaredExponential, inducing: &DMatrix<f64>) -> Result<()> {
    check_dim("inducing point dimension", kernel.dim(), inducing.ncols())?;
    if inducing.nrows() == 0 {
        return Err(Error::Empty {
            what: "inducing points".into(),
        });
    }
    for (k, &v) in inducing.iter().enumerate() {
        crate::error::check_finite("inducing point", Some(k), v)?;
    }
    Ok(())
}

/// One observation's term `E[k(Z, x) k(x, Z)]` of `Ψ2` (`M × M`) for `x ~ N(u, S)`.
pub fn psi2_term(
    kernel: &SquaredExponential,
    input: InputRef<'_>,
    inducing: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    check_inducing(kernel, inducing)?;
    check_dim("input dimension", kernel.dim(), input.mean.len())?;
    psi2_term_unchecked(kernel, input, inducing)
}

/// [`psi2_term`] for inducing points and an input already checked.
pub(crate) fn psi2_term_unchecked(
    kernel: &SquaredExponential,
    input: InputRef<'_>,
    inducing: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let dim = kernel.dim();
    let l2: Vec<f64> = kernel.lengthscales().iter().map(|l| l * l).collect();
    // Λ/2 + S, its Cholesky factor and the determinant ratio |Λ/2|^{1/2} / |Λ/2 + S|^{1/2}.
    let half = DMatrix::from_fn(dim, dim, |r, c| {
        input.cov.entry(r, c, dim) + if r == c { 0.5 * l2[r] } else { 0.0 }
    });
    let chol = half.clone().cholesky().ok_or_else(|| Error::Numerical {
        what: "Λ/2 + S of a Ψ2 term".into(),
    })?;
    let log_det_half: f64 = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let log_det_lambda_half: f64 = l2.iter().map(|v| (0.5 * v).ln()).sum();
    let scale = kernel.variance().powi(2) * (0.5 * (log_det_lambda_half - log_det_half)).exp();
    let m = inducing.nrows();
    let mut out = DMatrix::zeros(m, m);
    let mut diff = nalgebra::DVector::zeros(dim);
    for a in 0..m {
        for b in a..m {
            let mut sep = 0.0;
            for q in 0..dim {
                let d = inducing[(a, q)] - inducing[(b, q)];
                sep += d * d / l2[q];
                diff[q] = input.mean[q] - 0.5 * (inducing[(a, q)] + inducing[(b, q)]);
            }
            let solved = chol.solve(&diff);
            let quad = diff.dot(&solved);
            let v = scale * (-0.25 * sep - 0.5 * quad).exp();
            out[(a, b)] = v;
            out[(b, a)] = v;
        }
    }
    Ok(out)
}

/// `ψ0`, `Ψ1` and `Ψ2` of `inputs` against the inducing points (rows of `inducing`, `M × D`).
pub fn psi_statistics(
    kernel: &SquaredExponential,
    inputs: &Inputs,
    inducing: &DMatrix<f64>,
) -> Result<PsiStatistics> {
    check_inducing(kernel, inducing)?;
    check_dim("input dimension", kernel.dim(), inputs.dim())?;
    let (n, m) = (inputs.len(), inducing.nrows());
    let mut psi1 = DMatrix::zeros(n, m);
    let mut psi2 = DMatrix::zeros(m, m);
    let mut z = vec![0.0; kernel.dim()];
    for i in 0..n {
        let x = inputs.get(i);
        for a in 0..m {
            for (q, zq) in z.iter_mut().enumerate() {
                *zq = inducing[(a, q)];
            }
            psi1[(i, a)] = kernel.expected(x, InputRef::point(&z));
        }
        psi2 += psi2_term_unchecked(kernel, x, inducing)?;
    }
    Ok(PsiStatistics {
        psi0: n as f64 * kernel.variance(),
        psi1,
        psi2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::GaussianInput;
    use nalgebra::DVector;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn input(mean: &[f64], cov: &[f64]) -> GaussianInput {
        let d = mean.len();
        GaussianInput::new(
            &DVector::from_row_slice(mean),
            &DMatrix::from_row_slice(d, d, cov),
        )
        .unwrap()
    }

    /// Monte Carlo of Ψ1 and of one Ψ2 term over `x ~ N(u, S)` (full `S`): within 5 standard
    /// errors of the sample means.
    #[test]
    fn psi_statistics_match_monte_carlo_with_full_covariances() {
        let kernel = SquaredExponential::new(&[0.3, 0.5], 1.3).unwrap();
        let g = input(&[0.2, 0.4], &[0.04, 0.015, 0.015, 0.02]);
        let z = DMatrix::from_row_slice(3, 2, &[0.1, 0.3, 0.5, 0.6, -0.2, 0.1]);
        let inputs = Inputs::from_gaussians(std::slice::from_ref(&g)).unwrap();
        let stats = psi_statistics(&kernel, &inputs, &z).unwrap();
        let chol = g.cov_matrix().cholesky().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let runs = 200_000;
        let (mut s1, mut s1sq) = (vec![0.0; 3], vec![0.0; 3]);
        let (mut s2, mut s2sq) = (DMatrix::<f64>::zeros(3, 3), DMatrix::<f64>::zeros(3, 3));
        for _ in 0..runs {
            let e = DVector::from_fn(2, |_, _| StandardNormal.sample(&mut rng));
            let x = DVector::from_row_slice(g.mean()) + chol.l() * e;
            let k: Vec<f64> = (0..3)
                .map(|a| kernel.eval(x.as_slice(), &[z[(a, 0)], z[(a, 1)]]))
                .collect();
            for a in 0..3 {
                s1[a] += k[a];
                s1sq[a] += k[a] * k[a];
                for b in 0..3 {
                    s2[(a, b)] += k[a] * k[b];
                    s2sq[(a, b)] += (k[a] * k[b]).powi(2);
                }
            }
        }
        let n = runs as f64;
        for a in 0..3 {
            let mean = s1[a] / n;
            let se = ((s1sq[a] / n - mean * mean) / n).sqrt();
            assert!((stats.psi1[(0, a)] - mean).abs() < 5.0 * se, "Ψ1[{a}]");
            for b in 0..3 {
                let mean = s2[(a, b)] / n;
                let se = ((s2sq[(a, b)] / n - mean * mean) / n).sqrt();
                let got = stats.psi2[(a, b)];
                assert!(
                    (got - mean).abs() < 5.0 * se,
                    "Ψ2[{a},{b}]: {got} vs MC {mean} ± {se}"
                );
            }
        }
        assert_eq!(stats.psi0, 1.3f64.powi(2));
    }

    #[test]
    fn at_points_psi2_is_the_product_of_kernels_and_sums_over_inputs() {
        let kernel = SquaredExponential::new(&[0.4, 0.2], 0.9).unwrap();
        let z = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.3, -0.1]);
        let points = DMatrix::from_row_slice(2, 2, &[0.1, 0.2, -0.3, 0.05]);
        let inputs = Inputs::from_points(&points).unwrap();
        let stats = psi_statistics(&kernel, &inputs, &z).unwrap();
        for a in 0..2 {
            for b in 0..2 {
                let expected: f64 = (0..2)
                    .map(|i| {
                        let x = [points[(i, 0)], points[(i, 1)]];
                        kernel.eval(&x, &[z[(a, 0)], z[(a, 1)]])
                            * kernel.eval(&x, &[z[(b, 0)], z[(b, 1)]])
                    })
                    .sum();
                let got = stats.psi2[(a, b)];
                assert!(
                    (got - expected).abs() <= 1e-14 * expected,
                    "{got} vs {expected}"
                );
            }
            for i in 0..2 {
                let x = [points[(i, 0)], points[(i, 1)]];
                let k = kernel.eval(&x, &[z[(a, 0)], z[(a, 1)]]);
                assert!((stats.psi1[(i, a)] - k).abs() <= 1e-14 * k);
            }
        }
        assert_eq!(stats.psi0, 2.0 * 0.81);
    }

    #[test]
    fn bad_inducing_points_are_errors() {
        let kernel = SquaredExponential::new(&[0.4, 0.2], 0.9).unwrap();
        let inputs = Inputs::from_points(&DMatrix::zeros(1, 2)).unwrap();
        assert!(psi_statistics(&kernel, &inputs, &DMatrix::zeros(0, 2)).is_err());
        assert!(psi_statistics(&kernel, &inputs, &DMatrix::zeros(2, 3)).is_err());
        let mut z = DMatrix::zeros(2, 2);
        z[(1, 0)] = f64::NAN;
        assert!(psi_statistics(&kernel, &inputs, &z).is_err());
    }
}
