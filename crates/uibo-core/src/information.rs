//! The variance-reduction information term (beyond the paper; docs/method.md §9).
//!
//! DUCB and ES value a target by the posterior variance *at* the target. Under localisation
//! uncertainty that overrates targets whose observation will be stored with a wide input
//! covariance: such an observation teaches the map little about any one place. This term values
//! a target instead by how much an observation there would reduce the posterior variance over
//! a reference set `Z = {z_1 … z_G}` covering the domain, given the input `u = N(x, Σ_e(x))`
//! the GP would store it with (a point for BO and UBO).
//!
//! For the exact GP with training inputs `X`, `K_y = L Lᵀ`, `w_j = L⁻¹ k(X, z_j)` and
//! `v_u = L⁻¹ k(X, u)`, adding the observation `u` (noise `σn²`) is a rank-one update:
//!
//! * `c_j(u) = k_p(z_j, u) - w_jᵀ v_u`, the posterior covariance of `f(z_j)` and the new
//!   observation's latent value;
//! * `s²(u) = k_p(u, u) + σn² + jitter - |v_u|²`, the new observation's predictive variance
//!   (`k_p(u, u)` under the GP's diagonal convention, the jitter its factor carries);
//! * `I(u) = Σ_j c_j(u)² / s²(u) = Σ_j [v_n(z_j) - v_{n+1}(z_j)]`, the total variance
//!   reduction, exactly what a refit with the observation added would give.
//!
//! The term the acquisitions read is the reduction relative to the best case, a
//! noise-`σn²` point observation at `x` under the prior:
//! `I_0(x) = Σ_j k(z_j, x)² / (k(x, x) + σn²)`, `ρ(x) = I(u(x)) / I_0(x)`, and the variance
//! fed to the point acquisition is `σf² ρ(x)` (`σf² = k(x, x)`): away from data and with a
//! point input it is the prior variance, as for the plain acquisitions, so `κ` and `γ` keep
//! their meaning.
//!
//! Gradients with respect to the input mean (the covariance held): with `J_u = ∂k(X, u)/∂u`,
//! `∂c_j/∂u = ∂k_p(z_j, u)/∂u - w_jᵀ L⁻¹J_u`, `∂s²/∂u = -2 (L⁻¹J_u)ᵀ v_u`,
//! `∂I/∂u = Σ_j 2 c_j ∂c_j/∂u / s² - I ∂s²/∂u / s²`,
//! `∂I_0/∂x = Σ_j 2 k(z_j, x) ∂k(z_j, x)/∂x / (k(x, x) + σn²)` and
//! `∂ρ = (∂I - ρ ∂I_0) / I_0`.

use nalgebra::DMatrix;

use crate::error::{Error, Result, check_dim};
use crate::gp::FittedGp;
use crate::input::{InputRef, Inputs};
use crate::kernel::ExpectedKernelGradient;
use crate::linalg;
use crate::surrogate::ReductionTerm;

/// `I_0` below this is treated as "no reference point within reach": `ρ = 0`.
pub(crate) const TINY: f64 = 1e-300;

/// The variance reduction over a fixed reference set on one posterior (see the
/// [module docs](self)). Building it costs one `O(n² G)` solve; each target then costs
/// `O(n² + n G)`.
#[derive(Debug, Clone)]
pub struct VarianceReduction<'a, K> {
    posterior: &'a FittedGp<K>,
    reference: Inputs,
    /// `W = L⁻¹ K(X, Z)`, `n × G`.
    w: DMatrix<f64>,
}

/// The total and the relative reduction at one hypothetical input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reduction {
    /// `I(u) = Σ_j [v_n(z_j) - v_{n+1}(z_j)]`.
    pub total: f64,
    /// `I_0(x)`, the reduction a noisy point observation at `x` would bring under the prior.
    pub prior_total: f64,
    /// `ρ = I / I_0` (0 when `I_0` underflows).
    pub ratio: f64,
}

impl<'a, K: ExpectedKernelGradient> VarianceReduction<'a, K> {
    /// The term on `posterior` over the reference points, the rows of `reference` (`G × D`).
    ///
    /// Errors if `reference` is empty, has the wrong number of columns or a non-finite entry.
    pub fn new(posterior: &'a FittedGp<K>, reference: &DMatrix<f64>) -> Result<Self> {
        check_dim(
            "reference dimension",
            posterior.gp().dim(),
            reference.ncols(),
        )?;
        if reference.nrows() == 0 {
            return Err(Error::Empty {
                what: "reference points".into(),
            });
        }
        let reference = Inputs::from_points(reference)?;
        let w = posterior.whitened(&reference);
        Ok(VarianceReduction {
            posterior,
            reference,
            w,
        })
    }

    /// The reference points.
    pub fn reference(&self) -> &Inputs {
        &self.reference
    }

    fn noise_var(&self) -> f64 {
        let s = self.posterior.gp().noise_std();
        s * s
    }

    /// The reduction for each hypothetical input `hypothetical[i]` (its `I_0` at its mean), in
    /// one batch: `V = L⁻¹ K(X, U)`, `C = K(Z, U) - Wᵀ V`.
    pub fn reductions(&self, hypothetical: &Inputs) -> Result<Vec<Reduction>> {
        let gp = self.posterior.gp();
        check_dim("hypothetical input dimension", gp.dim(), hypothetical.dim())?;
        let (g, m) = (self.reference.len(), hypothetical.len());
        let v = self.posterior.whitened(hypothetical);
        let mut c = DMatrix::zeros(g, m);
        gp.kernel().expected_cross(
            &self.reference,
            0..g,
            hypothetical,
            0..m,
            c.as_mut_slice(),
            g,
        );
        let prior_c = if hypothetical.all_points() {
            c.clone()
        } else {
            let points = hypothetical.to_points();
            let mut k = DMatrix::zeros(g, m);
            gp.kernel()
                .expected_cross(&self.reference, 0..g, &points, 0..m, k.as_mut_slice(), g);
            k
        };
        if !self.posterior.is_empty() {
            c -= linalg::mul_tn(&self.w, &v);
        }
        let sn2 = self.noise_var();
        let jitter = self.posterior.jitter();
        (0..m)
            .map(|i| {
                let u = hypothetical.get(i);
                let s2 = gp.prior_variance(u) + sn2 + jitter - v.column(i).norm_squared();
                let total = c.column(i).norm_squared() / s2;
                let point = InputRef::point(u.mean);
                let prior_total =
                    prior_c.column(i).norm_squared() / (gp.prior_variance(point) + sn2);
                finish(total, prior_total, s2)
            })
            .collect()
    }

    /// The reduction at `u` and the gradient of its ratio `ρ` with respect to `u`'s mean (the
    /// covariance held), written into `grad` (length `D`).
    pub fn ratio_and_gradient(&self, u: InputRef<'_>, grad: &mut [f64]) -> Result<Reduction> {
        let gp = self.posterior.gp();
        let dim = gp.dim();
        check_dim("hypothetical input dimension", dim, u.mean.len())?;
        check_dim("gradient length", dim, grad.len())?;
        let kernel = gp.kernel();
        let (n, g) = (self.posterior.len(), self.reference.len());
        let train = self.posterior.inputs();
        let cols = dim + 1;
        // [k(X, u), J_u], whitened.
        let mut rhs = DMatrix::zeros(n, cols);
        let mut kg = vec![0.0; dim];
        for i in 0..n {
            rhs[(i, 0)] = kernel.expected_mean_grad(u, train.get(i), &mut kg);
            for q in 0..dim {
                rhs[(i, 1 + q)] = kg[q];
            }
        }
        self.posterior.solve_lower(&mut rhs);
        // [k_p(Z, u), ∂k_p(Z, u)/∂u] minus Wᵀ [v_u, L⁻¹J_u]; and the prior point kernels.
        let mut c = DMatrix::zeros(g, cols);
        let mut k0 = DMatrix::zeros(g, cols);
        let point = InputRef::point(u.mean);
        for j in 0..g {
            let z = self.reference.get(j);
            c[(j, 0)] = kernel.expected_mean_grad(u, z, &mut kg);
            for q in 0..dim {
                c[(j, 1 + q)] = kg[q];
            }
            k0[(j, 0)] = kernel.expected_mean_grad(point, z, &mut kg);
            for q in 0..dim {
                k0[(j, 1 + q)] = kg[q];
            }
        }
        if n > 0 {
            c -= linalg::mul_tn(&self.w, &rhs);
        }
        let sn2 = self.noise_var();
        let vu = rhs.column(0);
        let s2 = gp.prior_variance(u) + sn2 + self.posterior.jitter() - vu.norm_squared();
        let c0 = c.column(0);
        let total = c0.norm_squared() / s2;
        let d0 = gp.prior_variance(point) + sn2;
        let k00 = k0.column(0);
        let prior_total = k00.norm_squared() / d0;
        let r = finish(total, prior_total, s2)?;
        for q in 0..dim {
            if r.ratio == 0.0 && prior_total <= TINY {
                grad[q] = 0.0;
                continue;
            }
            let ds2 = -2.0 * rhs.column(1 + q).dot(&vu);
            let d_total = 2.0 * c0.dot(&c.column(1 + q)) / s2 - total * ds2 / s2;
            let d_prior = 2.0 * k00.dot(&k0.column(1 + q)) / d0;
            grad[q] = (d_total - r.ratio * d_prior) / prior_total;
        }
        if grad.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical {
                what: "variance reduction gradient".into(),
            });
        }
        Ok(r)
    }
}

impl<K: ExpectedKernelGradient> ReductionTerm for VarianceReduction<'_, K> {
    fn reductions(&self, hypothetical: &Inputs) -> Result<Vec<Reduction>> {
        VarianceReduction::reductions(self, hypothetical)
    }

    fn ratio_and_gradient(&self, u: InputRef<'_>, grad: &mut [f64]) -> Result<Reduction> {
        VarianceReduction::ratio_and_gradient(self, u, grad)
    }
}

/// `I_0(x) = Σ_j k(z_j, x)² / (k(x, x) + σn²)` over the reference points `z_j` (`sf2 =
/// k(x, x)`), with its gradient `Σ_j 2 k(z_j, x) ∂k(z_j, x)/∂x / (k(x, x) + σn²)` written into
/// `grad` if given.
pub(crate) fn prior_total<K: ExpectedKernelGradient>(
    kernel: &K,
    reference: &Inputs,
    x: &[f64],
    sf2: f64,
    noise_var: f64,
    mut grad: Option<&mut [f64]>,
) -> f64 {
    let dim = x.len();
    let point = InputRef::point(x);
    let d0 = sf2 + noise_var;
    let mut kg = vec![0.0; dim];
    if let Some(g) = grad.as_deref_mut() {
        g.iter_mut().for_each(|v| *v = 0.0);
    }
    let mut total = 0.0;
    for j in 0..reference.len() {
        let k = kernel.expected_mean_grad(point, reference.get(j), &mut kg);
        total += k * k;
        if let Some(g) = grad.as_deref_mut() {
            for q in 0..dim {
                g[q] += 2.0 * k * kg[q] / d0;
            }
        }
    }
    total / d0
}

/// The checked [`Reduction`] from its parts (`s²` is the new observation's variance).
pub(crate) fn finish(total: f64, prior_total: f64, s2: f64) -> Result<Reduction> {
    if s2.is_nan() || s2 <= 0.0 || !total.is_finite() || !prior_total.is_finite() {
        return Err(Error::Numerical {
            what: "variance reduction".into(),
        });
    }
    let ratio = if prior_total > TINY {
        total / prior_total
    } else {
        0.0
    };
    Ok(Reduction {
        total,
        prior_total,
        ratio,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::acquisition::tests::random_posterior;
    use crate::input::GaussianInput;
    use proptest::prelude::*;

    fn grid(g: usize) -> DMatrix<f64> {
        DMatrix::from_fn(g * g, 2, |k, q| {
            let i = if q == 0 { k % g } else { k / g };
            (i as f64 + 0.5) / g as f64
        })
    }

    /// The brute-force reference: refit with the hypothetical observation added and sum the
    /// drop in latent variance over the reference points.
    fn refit_reduction(
        post: &FittedGp<crate::SquaredExponential>,
        reference: &DMatrix<f64>,
        u: &GaussianInput,
    ) -> f64 {
        let z = Inputs::from_points(reference).unwrap();
        let before = post.predict(&z).unwrap().latent_variance;
        let mut inputs = post.inputs().clone();
        inputs.push(u).unwrap();
        let mut targets = post.targets().to_vec();
        targets.push(3.0);
        let after = post
            .gp()
            .fit(&inputs, &targets)
            .unwrap()
            .predict(&z)
            .unwrap()
            .latent_variance;
        (0..before.len()).map(|j| before[j] - after[j]).sum()
    }

    fn hypothetical(x: [f64; 2], a: f64, b: f64, c: f64) -> GaussianInput {
        GaussianInput::new(
            &nalgebra::DVector::from_column_slice(&x),
            &DMatrix::from_row_slice(2, 2, &[a, c, c, b]),
        )
        .unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        #[test]
        fn the_reduction_equals_a_refit_with_the_observation_added(
            seed in 0u64..1000,
            n in 1usize..30,
            x0 in 0.0f64..1.0,
            x1 in 0.0f64..1.0,
            a in 0.0f64..0.01,
            b in 0.0f64..0.01,
            rho in -0.9f64..0.9,
        ) {
            let post = random_posterior(seed, n, seed % 2 == 0);
            let reference = grid(7);
            let vr = VarianceReduction::new(&post, &reference).unwrap();
            let u = hypothetical([x0, x1], a, b, rho * (a * b).sqrt());
            let r = vr.reductions(&Inputs::from_gaussians(std::slice::from_ref(&u)).unwrap()).unwrap()[0];
            let brute = refit_reduction(&post, &reference, &u);
            prop_assert!(
                (r.total - brute).abs() <= 1e-9 * brute.abs().max(1e-3),
                "closed form {} vs refit {brute}", r.total
            );
            // The single-target path gives the same numbers.
            let mut g = [0.0; 2];
            let single = vr.ratio_and_gradient(u.as_ref(), &mut g).unwrap();
            prop_assert!((single.total - r.total).abs() <= 1e-12 * r.total.abs().max(1e-3));
            prop_assert!((single.ratio - r.ratio).abs() <= 1e-12 * r.ratio.abs().max(1e-3));
        }

        #[test]
        fn the_ratio_gradient_matches_finite_differences(
            seed in 0u64..1000,
            n in 1usize..30,
            x0 in 0.05f64..0.95,
            x1 in 0.05f64..0.95,
            a in 0.0f64..0.01,
        ) {
            let post = random_posterior(seed, n, seed % 2 == 1);
            let vr = VarianceReduction::new(&post, &grid(6)).unwrap();
            let at = |x: [f64; 2]| {
                let u = hypothetical(x, a, a, 0.0);
                vr.reductions(&Inputs::from_gaussians(&[u]).unwrap()).unwrap()[0].ratio
            };
            let mut g = [0.0; 2];
            vr.ratio_and_gradient(hypothetical([x0, x1], a, a, 0.0).as_ref(), &mut g)
                .unwrap();
            let h = 1e-6;
            for q in 0..2 {
                let (mut p, mut m) = ([x0, x1], [x0, x1]);
                p[q] += h;
                m[q] -= h;
                let fd = (at(p) - at(m)) / (2.0 * h);
                prop_assert!(
                    (g[q] - fd).abs() <= 1e-5 * (1.0 + g[q].abs()),
                    "component {q}: analytic {} fd {fd}", g[q]
                );
            }
        }
    }

    #[test]
    fn a_point_far_from_data_has_ratio_one_and_a_wide_input_less() {
        // One observation at (0.1, 0.1), l = 0.1: a target at (0.9, 0.9) sees the prior.
        let gp = crate::GpParams::new(
            crate::SquaredExponential::isotropic(2, 0.1, 1.0).unwrap(),
            0.1,
        )
        .check()
        .unwrap();
        let post = gp
            .fit(
                &Inputs::from_points(&DMatrix::from_row_slice(1, 2, &[0.1, 0.1])).unwrap(),
                &[1.0],
            )
            .unwrap();
        let far = [0.9, 0.9];
        let vr = VarianceReduction::new(&post, &grid(20)).unwrap();
        let point = GaussianInput::point(&far).unwrap();
        let wide = GaussianInput::isotropic(&far, 0.05 * 0.05).unwrap();
        let near = GaussianInput::point(&[0.12, 0.1]).unwrap();
        let r = vr
            .reductions(&Inputs::from_gaussians(&[point, wide, near]).unwrap())
            .unwrap();
        assert!((r[0].ratio - 1.0).abs() < 1e-9, "{:?}", r[0]);
        assert!(r[1].ratio < 0.9 * r[0].ratio, "{:?} vs {:?}", r[1], r[0]);
        assert!(r[2].ratio < 0.6, "next to the observation: {:?}", r[2]);
    }
}
