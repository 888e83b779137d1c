//! The sparse GP as a [`Surrogate`]: gradient predictions and the variance-reduction term
//! (docs/method.md §10).
//!
//! With `A = K + Φ` (module docs of [`crate::sparse`]), `P = K⁻¹ - A⁻¹`, `k_q = E[k(q, Z)]`
//! over the inducing points near `q` and `J_q = ∂k_q/∂u` (`u` the query mean):
//!
//! * `∂m/∂u = J_qᵀ w`, `∂v/∂u = -2 J_qᵀ P k_q` (the prior variance does not move with `u`);
//! * one more observation at the input `x` with `p = E[k(x, Z)]` and weight `1/λ_x` (as
//!   [`SparseGp::add`] would store it) turns `A` into `A + p pᵀ / λ_x`, so the variance at a
//!   reference point `z_j` drops by `c_j² / s²` with `c_j = k_jᵀ A⁻¹ p` and
//!   `s² = λ_x + pᵀ A⁻¹ p`: `I(x) = Σ_j c_j² / s²`, exactly what adding the observation and
//!   refreshing gives. Its gradient: `∂c_j = g_jᵀ J_x` with `g_j = A⁻¹ k_j`, `∂s² = 2 (A⁻¹p)ᵀ
//!   J_x` (`λ_x` depends on the covariance only). The ratio `ρ = I / I_0` is normalised as for
//!   the exact GP ([`crate::information`]).
//!
//! Under [`InputModel::PsiStatistics`] an uncertain observation adds `Ψ2_x / σ²`, not a rank
//! one term: the reduction is defined there for point observations only.

use std::sync::Arc;

use nalgebra::DMatrix;

use super::{InputModel, Local, SparseGp};
use crate::error::{Error, Result, check_dim};
use crate::gp::{GradientPrediction, Prediction};
use crate::information::{Reduction, TINY, finish, prior_total};
use crate::input::{CovRef, InputRef, Inputs};
use crate::kernel::{Diagonal, ExpectedKernel, ExpectedKernelGradient, Kernel};
use crate::linalg;
use crate::surrogate::{ReductionTerm, Surrogate};

impl SparseGp {
    /// Posterior mean and latent variance at each query with their gradients with respect to
    /// the query mean (docs/method.md §10): `∂m/∂u = J_qᵀ w`, `∂v/∂u = -2 J_qᵀ P k_q` over the
    /// inducing points near `q`, with `J_q = ∂E[k(q, Z)]/∂u`. The variance is clamped to
    /// `[0, k(q, q)]`, its gradient zero where clamped.
    ///
    /// Errors if a query's dimension is not the model's, or if the posterior or a prediction is
    /// not finite.
    pub fn predict_with_gradients(
        &self,
        queries: &[InputRef<'_>],
    ) -> Result<Vec<GradientPrediction>> {
        let d = self.kernel.dim();
        for q in queries {
            check_dim("query dimension", d, q.mean.len())?;
        }
        let post = self.posterior()?;
        let m = self.inducing.nrows();
        let p = post.p.as_slice();
        let mut local = Local::default();
        let mut out = Vec::with_capacity(queries.len());
        let mut g = vec![0.0; d];
        for &query in queries {
            let prior = self.kernel.expected_diag(query, Diagonal::SameInput);
            let mut mean = self.mean;
            let mut mean_grad = vec![0.0; d];
            let mut variance_grad = vec![0.0; d];
            let mut raw = prior;
            if self.local_psi1(query, &mut local) {
                let w = local.idx.len();
                let mut k = Vec::with_capacity(w);
                let mut jac = Vec::with_capacity(w * d);
                for &a in &local.idx {
                    let za = &self.z[a * d..(a + 1) * d];
                    k.push(
                        self.kernel
                            .expected_mean_grad(query, InputRef::point(za), &mut g),
                    );
                    jac.extend_from_slice(&g);
                }
                // t = P k over the window (P symmetric: column a is row a).
                let mut quad = 0.0;
                let mut t = vec![0.0; w];
                for (i, &a) in local.idx.iter().enumerate() {
                    let col = &p[a * m..(a + 1) * m];
                    t[i] = local.idx.iter().zip(&k).map(|(&b, kb)| col[b] * kb).sum();
                    quad += k[i] * t[i];
                    mean += post.w[a] * k[i];
                    for q in 0..d {
                        mean_grad[q] += post.w[a] * jac[i * d + q];
                    }
                }
                raw = prior - quad;
                if raw > 0.0 && raw < prior {
                    for i in 0..w {
                        for q in 0..d {
                            variance_grad[q] -= 2.0 * jac[i * d + q] * t[i];
                        }
                    }
                }
            }
            let latent_variance = raw.clamp(0.0, prior);
            if !mean.is_finite()
                || !latent_variance.is_finite()
                || mean_grad
                    .iter()
                    .chain(&variance_grad)
                    .any(|v| !v.is_finite())
            {
                return Err(Error::Numerical {
                    what: "sparse GP prediction".into(),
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
}

/// [`SparseGp::predict`] with the latent variance clamped to `[0, k(q, q)]` and the noisy
/// variance `v + σ²`.
impl Surrogate for SparseGp {
    fn dim(&self) -> usize {
        self.kernel.dim()
    }

    fn len(&self) -> usize {
        SparseGp::len(self)
    }

    fn prior_variance(&self, query: InputRef<'_>) -> f64 {
        self.kernel.expected_diag(query, Diagonal::SameInput)
    }

    fn noise_variance(&self) -> f64 {
        self.noise_var()
    }

    fn predict(&self, queries: &Inputs) -> Result<Prediction> {
        let (mean, var) = SparseGp::predict(self, queries)?;
        let latent: Vec<f64> = var
            .iter()
            .enumerate()
            .map(|(j, &v)| v.clamp(0.0, Surrogate::prior_variance(self, queries.get(j))))
            .collect();
        let s2 = self.noise_var();
        Ok(Prediction {
            mean: nalgebra::DVector::from_vec(mean),
            noisy_variance: nalgebra::DVector::from_iterator(
                latent.len(),
                latent.iter().map(|v| v + s2),
            ),
            latent_variance: nalgebra::DVector::from_vec(latent),
        })
    }

    fn predict_with_gradients(&self, queries: &[InputRef<'_>]) -> Result<Vec<GradientPrediction>> {
        SparseGp::predict_with_gradients(self, queries)
    }

    fn variance_reduction<'a>(
        &'a self,
        reference: &DMatrix<f64>,
    ) -> Result<Arc<dyn ReductionTerm + 'a>> {
        Ok(Arc::new(SparseReduction::new(self, reference)?))
    }
}

/// The variance-reduction term of a sparse GP (module docs). Building it costs `O(M³ + M² G)`
/// for `G` reference points; each hypothetical input then `O(W (M + G))` for its `W` near
/// inducing points.
#[derive(Debug, Clone)]
pub struct SparseReduction<'a> {
    model: &'a SparseGp,
    reference: Inputs,
    /// `A⁻¹ = K⁻¹ - P` (`M × M`).
    a_inv: DMatrix<f64>,
    /// `G = A⁻¹ K(Z, R)` (`M × G`).
    g: DMatrix<f64>,
}

impl<'a> SparseReduction<'a> {
    /// The term on `model` over the reference points, the rows of `reference` (`G × D`).
    ///
    /// Errors if `reference` is empty, has the wrong number of columns or a non-finite entry,
    /// or if the posterior is not finite.
    pub fn new(model: &'a SparseGp, reference: &DMatrix<f64>) -> Result<Self> {
        let d = model.kernel.dim();
        check_dim("reference dimension", d, reference.ncols())?;
        if reference.nrows() == 0 {
            return Err(Error::Empty {
                what: "reference points".into(),
            });
        }
        let reference = Inputs::from_points(reference)?;
        let post = model.posterior()?;
        let mut a_inv = model.kmm.inverse();
        a_inv -= &post.p;
        let m = model.inducing.nrows();
        let gr = reference.len();
        let mut k = DMatrix::zeros(m, gr);
        for j in 0..gr {
            let r = reference.get(j);
            for a in 0..m {
                let za = &model.z[a * d..(a + 1) * d];
                k[(a, j)] = model.kernel.expected(r, InputRef::point(za));
            }
        }
        let g = linalg::mul_tn(&a_inv, &k);
        Ok(SparseReduction {
            model,
            reference,
            a_inv,
            g,
        })
    }

    /// The reference points.
    pub fn reference(&self) -> &Inputs {
        &self.reference
    }

    fn check_input(&self, u: InputRef<'_>) -> Result<()> {
        check_dim(
            "hypothetical input dimension",
            self.model.kernel.dim(),
            u.mean.len(),
        )?;
        if self.model.input_model == InputModel::PsiStatistics && !matches!(u.cov, CovRef::Zero) {
            return Err(Error::Invalid {
                what: "the variance-reduction term of the sparse GP".into(),
                reason: "under the psi-statistics input model it is defined for point \
                         observations only (use the expected-kernel model)"
                    .into(),
            });
        }
        Ok(())
    }

    /// `(I, I_0, s²)` at `u` with, if `grad` is given, `∂I/∂u` and `∂I_0/∂u`.
    fn parts(
        &self,
        u: InputRef<'_>,
        local: &mut Local,
        grad: Option<(&mut [f64], &mut [f64])>,
    ) -> Result<(f64, f64, f64)> {
        let model = self.model;
        let d = model.kernel.dim();
        let m = model.inducing.nrows();
        let (lambda, _) = model.observation_variances(u)?;
        let sf2 = model.kernel.variance();
        let s2n = model.noise_var();
        let gr = self.reference.len();
        let (d_total, d_prior) = match grad {
            Some((a, b)) => (Some(a), Some(b)),
            None => (None, None),
        };
        let prior = prior_total(&model.kernel, &self.reference, u.mean, sf2, s2n, d_prior);
        if !model.local_psi1(u, local) {
            if let Some(g) = d_total {
                g.iter_mut().for_each(|v| *v = 0.0);
            }
            return Ok((0.0, prior, lambda));
        }
        let w = local.idx.len();
        let mut p = Vec::with_capacity(w);
        let mut jac = vec![0.0; w * d];
        let mut kg = vec![0.0; d];
        for (i, &a) in local.idx.iter().enumerate() {
            let za = &model.z[a * d..(a + 1) * d];
            p.push(
                model
                    .kernel
                    .expected_mean_grad(u, InputRef::point(za), &mut kg),
            );
            jac[i * d..(i + 1) * d].copy_from_slice(&kg);
        }
        // t = A⁻¹ p (M), s² = λ + pᵀ t, c = Gᵀ p (G).
        let mut t = vec![0.0; m];
        for (&a, &pa) in local.idx.iter().zip(&p) {
            let col = &self.a_inv.as_slice()[a * m..(a + 1) * m];
            for (ti, ci) in t.iter_mut().zip(col) {
                *ti += ci * pa;
            }
        }
        let s2 = lambda
            + local
                .idx
                .iter()
                .zip(&p)
                .map(|(&a, pa)| pa * t[a])
                .sum::<f64>();
        let mut c = vec![0.0; gr];
        for (j, cj) in c.iter_mut().enumerate() {
            let col = &self.g.as_slice()[j * m..(j + 1) * m];
            *cj = local.idx.iter().zip(&p).map(|(&a, pa)| col[a] * pa).sum();
        }
        let total = c.iter().map(|v| v * v).sum::<f64>() / s2;
        if let Some(g) = d_total {
            for (q, gq) in g.iter_mut().enumerate() {
                // ∂s² = 2 tᵀ J_q over the window; ∂c_j = g_jᵀ J_q.
                let ds2: f64 = 2.0
                    * local
                        .idx
                        .iter()
                        .enumerate()
                        .map(|(i, &a)| t[a] * jac[i * d + q])
                        .sum::<f64>();
                let mut dc = 0.0;
                for (j, cj) in c.iter().enumerate() {
                    let col = &self.g.as_slice()[j * m..(j + 1) * m];
                    let dcj: f64 = local
                        .idx
                        .iter()
                        .enumerate()
                        .map(|(i, &a)| col[a] * jac[i * d + q])
                        .sum();
                    dc += 2.0 * cj * dcj;
                }
                *gq = dc / s2 - total * ds2 / s2;
            }
        }
        Ok((total, prior, s2))
    }
}

impl ReductionTerm for SparseReduction<'_> {
    fn reductions(&self, hypothetical: &Inputs) -> Result<Vec<Reduction>> {
        check_dim(
            "hypothetical input dimension",
            self.model.kernel.dim(),
            hypothetical.dim(),
        )?;
        let mut local = Local::default();
        (0..hypothetical.len())
            .map(|i| {
                let u = hypothetical.get(i);
                self.check_input(u)?;
                let (total, prior, s2) = self.parts(u, &mut local, None)?;
                finish(total, prior, s2)
            })
            .collect()
    }

    fn ratio_and_gradient(&self, u: InputRef<'_>, grad: &mut [f64]) -> Result<Reduction> {
        self.check_input(u)?;
        let d = self.model.kernel.dim();
        check_dim("gradient length", d, grad.len())?;
        let mut d_total = vec![0.0; d];
        let mut d_prior = vec![0.0; d];
        let mut local = Local::default();
        let (total, prior, s2) = self.parts(u, &mut local, Some((&mut d_total, &mut d_prior)))?;
        let r = finish(total, prior, s2)?;
        for q in 0..d {
            grad[q] = if r.ratio == 0.0 && prior <= TINY {
                0.0
            } else {
                (d_total[q] - r.ratio * d_prior[q]) / prior
            };
        }
        if grad.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical {
                what: "variance reduction gradient".into(),
            });
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::acquisition::tests::finite_difference;
    use crate::acquisition::{Acquisition, Lcb, Objective, QueryModel, Variance};
    use crate::gp::GpParams;
    use crate::input::{Covariance, GaussianInput};
    use crate::kernel::SquaredExponential;
    use crate::sparse::{DEFAULT_TRUNCATION, InducingGrid};
    use nalgebra::DVector;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` observations in `[0, 1]²` with diagonal, full or zero input covariances (cycling).
    fn data(n: usize, seed: u64) -> (Inputs, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut inputs = Inputs::empty(2).unwrap();
        let mut y = Vec::new();
        for i in 0..n {
            let u = [rng.random::<f64>(), rng.random::<f64>()];
            let g = match i % 3 {
                0 => GaussianInput::diagonal(&u, &[0.004, 0.002]).unwrap(),
                1 => full(&u),
                _ => GaussianInput::point(&u).unwrap(),
            };
            inputs.push(&g).unwrap();
            y.push(3.0 + (4.0 * u[0]).sin() * (3.0 * u[1]).cos() + 0.1 * rng.random::<f64>());
        }
        (inputs, y)
    }

    fn full(u: &[f64]) -> GaussianInput {
        GaussianInput::new(
            &DVector::from_row_slice(u),
            &DMatrix::from_row_slice(2, 2, &[0.006, 0.002, 0.002, 0.003]),
        )
        .unwrap()
    }

    /// The three kinds of query at `u`: a point, a diagonal and a full covariance.
    fn kinds(u: &[f64]) -> Vec<GaussianInput> {
        vec![
            GaussianInput::point(u).unwrap(),
            GaussianInput::diagonal(u, &[0.01, 0.02]).unwrap(),
            full(u),
        ]
    }

    fn model(model: InputModel, truncation: f64) -> SparseGp {
        let (inputs, y) = data(60, 3);
        let grid = InducingGrid::regular(&[(-0.2, 1.2), (-0.2, 1.2)], &[6, 6]).unwrap();
        let kernel = SquaredExponential::new(&[0.3, 0.4], 1.1).unwrap();
        let mut m = SparseGp::on_grid(kernel, 0.1, 3.0, grid)
            .unwrap()
            .with_truncation(truncation)
            .unwrap()
            .with_input_model(model)
            .unwrap();
        m.add_all(&inputs, &y).unwrap();
        m
    }

    fn one(g: &GaussianInput) -> Inputs {
        let mut q = Inputs::empty(g.dim()).unwrap();
        q.push(g).unwrap();
        q
    }

    fn moved(g: &GaussianInput, q: usize, h: f64) -> GaussianInput {
        let mut mean = g.mean().to_vec();
        mean[q] += h;
        GaussianInput::new(&DVector::from_vec(mean), &g.covariance().to_matrix(g.dim())).unwrap()
    }

    fn close(a: f64, b: f64, abs: f64, rel: f64) -> bool {
        (a - b).abs() <= abs + rel * a.abs().max(b.abs())
    }

    #[test]
    fn gradient_predictions_equal_predict_and_finite_differences() {
        let h = 1e-6;
        for input_model in [InputModel::ExpectedKernel, InputModel::PsiStatistics] {
            let exact = model(input_model, 0.0);
            let truncated = model(input_model, DEFAULT_TRUNCATION);
            let queries: Vec<GaussianInput> = [[0.3, 0.6], [0.85, 0.1], [1.1, 0.5]]
                .iter()
                .flat_map(|u| kinds(u))
                .collect();
            let refs: Vec<InputRef<'_>> = queries.iter().map(GaussianInput::as_ref).collect();
            let batch = exact.predict_with_gradients(&refs).unwrap();
            let cut = truncated.predict_with_gradients(&refs).unwrap();
            for (j, g) in queries.iter().enumerate() {
                let p = &batch[j];
                let alone = &exact.predict_with_gradients(&[g.as_ref()]).unwrap()[0];
                assert_eq!(p, alone, "query {j}: batch vs alone");
                let (m, v) = exact.predict(&one(g)).unwrap();
                assert!(close(p.mean, m[0], 1e-12, 1e-12), "mean {j}");
                assert!(close(p.latent_variance, v[0], 1e-12, 1e-10), "var {j}");
                for q in 0..2 {
                    let (mp, vp) = exact.predict(&one(&moved(g, q, h))).unwrap();
                    let (mm, vm) = exact.predict(&one(&moved(g, q, -h))).unwrap();
                    let dm = (mp[0] - mm[0]) / (2.0 * h);
                    let dv = (vp[0] - vm[0]) / (2.0 * h);
                    assert!(
                        close(p.mean_grad[q], dm, 1e-7, 1e-5),
                        "{input_model} query {j} ∂m/∂u{q}: {} vs FD {dm}",
                        p.mean_grad[q]
                    );
                    assert!(
                        close(p.variance_grad[q], dv, 1e-7, 1e-5),
                        "{input_model} query {j} ∂v/∂u{q}: {} vs FD {dv}",
                        p.variance_grad[q]
                    );
                    // Truncation moves the gradient by the order of τ only.
                    assert!(close(cut[j].mean_grad[q], p.mean_grad[q], 1e-6, 0.0));
                    assert!(close(
                        cut[j].variance_grad[q],
                        p.variance_grad[q],
                        1e-6,
                        0.0
                    ));
                }
            }
        }
    }

    fn reference() -> DMatrix<f64> {
        DMatrix::from_fn(25, 2, |k, q| {
            let i = if q == 0 { k % 5 } else { k / 5 };
            (i as f64 + 0.5) / 5.0
        })
    }

    /// The total reduction by brute force: add the observation, refresh, and sum the drops of
    /// the latent variance over the reference points.
    fn by_refit(model: &SparseGp, reference: &DMatrix<f64>, u: &GaussianInput) -> f64 {
        let points = Inputs::from_points(reference).unwrap();
        let before = Surrogate::predict(model, &points).unwrap();
        let mut after_model = model.clone();
        after_model.add(u, 7.5).unwrap();
        let after = Surrogate::predict(&after_model, &points).unwrap();
        (&before.latent_variance - &after.latent_variance).sum()
    }

    #[test]
    fn variance_reduction_equals_adding_the_observation_and_refreshing() {
        let reference = reference();
        for (input_model, truncation, tol) in [
            (InputModel::ExpectedKernel, 0.0, 1e-9),
            (InputModel::ExpectedKernel, DEFAULT_TRUNCATION, 1e-6),
            (InputModel::PsiStatistics, 0.0, 1e-9),
        ] {
            let m = model(input_model, truncation);
            let term = Surrogate::variance_reduction(&m, &reference).unwrap();
            let hyps: Vec<GaussianInput> = match input_model {
                InputModel::ExpectedKernel => [[0.4, 0.6], [0.05, 0.95]]
                    .iter()
                    .flat_map(|u| kinds(u))
                    .collect(),
                InputModel::PsiStatistics => vec![
                    GaussianInput::point(&[0.4, 0.6]).unwrap(),
                    GaussianInput::point(&[0.05, 0.95]).unwrap(),
                ],
            };
            let mut batch = Inputs::empty(2).unwrap();
            for u in &hyps {
                batch.push(u).unwrap();
            }
            let r = term.reductions(&batch).unwrap();
            for (i, u) in hyps.iter().enumerate() {
                let truth = by_refit(&m, &reference, u);
                assert!(truth > 1e-4, "a visible reduction: {truth}");
                assert!(
                    close(r[i].total, truth, 1e-11, tol),
                    "{input_model} τ {truncation} input {i}: {} vs refit {truth}",
                    r[i].total
                );
                let mut g = [0.0; 2];
                let alone = term.ratio_and_gradient(u.as_ref(), &mut g).unwrap();
                assert!(close(alone.total, r[i].total, 0.0, 1e-12));
                assert!(close(alone.ratio, r[i].ratio, 0.0, 1e-12));
            }
        }
    }

    #[test]
    fn variance_reduction_gradient_matches_finite_differences() {
        let m = model(InputModel::ExpectedKernel, 0.0);
        let reference = reference();
        let term = SparseReduction::new(&m, &reference).unwrap();
        let h = 1e-6;
        for u in kinds(&[0.35, 0.7]).iter().chain(&kinds(&[0.9, 0.15])) {
            let mut g = [0.0; 2];
            term.ratio_and_gradient(u.as_ref(), &mut g).unwrap();
            for q in 0..2 {
                let plus = term.reductions(&one(&moved(u, q, h))).unwrap()[0].ratio;
                let minus = term.reductions(&one(&moved(u, q, -h))).unwrap()[0].ratio;
                let fd = (plus - minus) / (2.0 * h);
                assert!(close(g[q], fd, 1e-7, 1e-5), "∂ρ/∂u{q}: {} vs FD {fd}", g[q]);
            }
        }
    }

    #[test]
    fn the_psi_statistics_reduction_refuses_uncertain_observations() {
        let m = model(InputModel::PsiStatistics, 0.0);
        let term = SparseReduction::new(&m, &reference()).unwrap();
        let mut g = [0.0; 2];
        let err = term
            .ratio_and_gradient(full(&[0.5, 0.5]).as_ref(), &mut g)
            .unwrap_err();
        assert!(err.to_string().contains("point observations only"), "{err}");
        assert!(matches!(
            SparseReduction::new(&m, &DMatrix::zeros(0, 2)),
            Err(Error::Empty { .. })
        ));
        assert!(matches!(
            SparseReduction::new(&m, &DMatrix::zeros(3, 3)),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn acquisitions_on_the_sparse_gp_have_the_gradients_of_finite_differences() {
        let m = model(InputModel::ExpectedKernel, 0.0);
        let reference = reference();
        let query = QueryModel::Distribution(Covariance::Diagonal(vec![0.01, 0.015]));
        let ducb = Acquisition::new(&m, Lcb { kappa: 2.0 }, query.clone())
            .unwrap()
            .with_distance(&[0.5, 0.5], 0.7)
            .unwrap();
        let informed = Acquisition::new(&m, Variance, query)
            .unwrap()
            .with_information(&reference)
            .unwrap();
        let point = Acquisition::new(&m, Lcb { kappa: 1.0 }, QueryModel::Point).unwrap();
        let objectives: [&dyn Objective; 3] = [&ducb, &informed, &point];
        for (k, obj) in objectives.iter().enumerate() {
            for x in [[0.2, 0.3], [0.75, 0.6], [0.05, 0.9]] {
                let mut g = [0.0; 2];
                let v = obj.value_and_gradient(&x, &mut g).unwrap();
                let at = obj.values(&DMatrix::from_row_slice(1, 2, &x)).unwrap()[0];
                assert!(close(v, at, 1e-12, 1e-10), "objective {k}: {v} vs {at}");
                let fd = finite_difference(*obj, &x, 1e-6);
                for q in 0..2 {
                    assert!(
                        close(g[q], fd[q], 1e-6, 1e-5),
                        "objective {k} at {x:?}, ∂/∂x{q}: {} vs FD {}",
                        g[q],
                        fd[q]
                    );
                }
            }
        }
    }

    /// With inducing points dense enough, DUCB and the information term read the same values
    /// off the sparse GP as off the exact GP on the same observations.
    #[test]
    fn with_dense_inducing_points_acquisitions_equal_the_exact_gps() {
        let (inputs, y) = data(80, 17);
        let kernel = SquaredExponential::new(&[0.3, 0.35], 1.0).unwrap();
        let exact = GpParams::new(kernel.clone(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap()
            .fit(&inputs, &y)
            .unwrap();
        let grid = InducingGrid::regular(&[(-0.3, 1.3), (-0.3, 1.3)], &[13, 13]).unwrap();
        let mut sparse = SparseGp::on_grid(kernel, 0.1, 3.0, grid)
            .unwrap()
            .with_jitter(1e-8)
            .unwrap();
        sparse.add_all(&inputs, &y).unwrap();
        let reference = reference();
        let query = QueryModel::Distribution(Covariance::Diagonal(vec![0.005, 0.005]));
        let targets = DMatrix::from_fn(12, 2, |j, q| ((j * 7 + q * 5) % 12) as f64 / 11.0);
        let ducb = |p: &dyn Surrogate| -> Vec<f64> {
            Acquisition::new(p, Lcb { kappa: 3.0 }, query.clone())
                .unwrap()
                .with_distance(&[0.5, 0.5], 1.0)
                .unwrap()
                .values(&targets)
                .unwrap()
        };
        let informed = |p: &dyn Surrogate| -> Vec<f64> {
            Acquisition::new(p, Variance, query.clone())
                .unwrap()
                .with_information(&reference)
                .unwrap()
                .values(&targets)
                .unwrap()
        };
        for (name, a, b) in [
            ("ducb", ducb(&exact), ducb(&sparse)),
            ("information", informed(&exact), informed(&sparse)),
        ] {
            let gap = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(gap < 1e-3, "{name}: the largest gap is {gap:.2e}");
        }
    }
}
