//! Path-aware safety (beyond the paper; its future work): the robot feels vibration along the
//! whole straight path to a target, not only at the target.
//!
//! The path from the current estimate `e` to a target `x` is sampled at `p_t = e + t (x - e)`,
//! `t = 1/S, 2/S, …, 1`. At each sample the upper confidence bound of the cost is
//!
//! `u_t(x) = m(Q_t) + β sqrt(v(Q_t))`,
//!
//! where `Q_t` is the point `p_t` (BO, UBO) or, for UIBO, the Gaussian
//! `N(p_t, (1-t) Σ_e + t Σ_x)` that blends the estimate's covariance `Σ_e` into the query
//! distribution's `Σ_x` along the path (our choice; the paper is silent). The path's *risk* is
//! `max_t u_t(x)`, and the path is *safe* when its risk is at most the threshold `τ`.
//!
//! [`SafeObjective`] subtracts the smooth penalty
//! `ρ(x) = (w / S) Σ_t max(0, u_t(x) - τ)²` from an objective, which the planner uses to score
//! targets (`SafetyMode::Penalty`) or, with a large weight and a final feasibility check, to
//! forbid unsafe ones (`SafetyMode::Forbid`).
//!
//! The planner's choice of a target under these rules is made here too (it hands over its
//! acquisition, posterior and scan settings): with `SafetyMode::Penalty { weight: 0 }` the plain
//! acquisition optimum, its risk reported; otherwise the penalised optimum, and under `Forbid`
//! the best safe candidate if the refinement slid past the threshold, or the least risky
//! candidate, flagged unsafe, when no candidate is safe.

use std::borrow::Cow;

use nalgebra::DMatrix;

use crate::acq_optim::{AcqOptimOptions, refine_from_scan, scan_points};
use crate::acquisition::Objective;
use crate::arrival::{ArrivalQuery, covariance_gradient};
use crate::error::{Error, Result, check_dim, check_finite, check_positive};
use crate::input::{CovRef, Covariance, InputRef, Inputs};
use crate::planner::Suggestion;
use crate::surrogate::Surrogate;

/// Large enough that any violation dominates `h` during a forbidding refinement.
const FORBID_WEIGHT: f64 = 1e4;

/// What the planner does with an unsafe target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SafetyMode {
    /// Unsafe targets are never returned while a safe candidate exists.
    Forbid,
    /// Unsafe targets are scored down by `weight · mean_t max(0, u_t - τ)²`.
    Penalty {
        /// The penalty weight `w ≥ 0`.
        weight: f64,
    },
}

/// Settings of path-aware safety.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyOptions {
    /// The threshold `τ` on the upper bound of the cost along the path.
    pub threshold: f64,
    /// Confidence multiplier `β ≥ 0` of the upper bound `m + β sqrt(v)`.
    pub beta: f64,
    /// Number of path samples `S ≥ 1`.
    pub samples: usize,
    /// Forbid or penalise unsafe targets.
    pub mode: SafetyMode,
}

impl SafetyOptions {
    /// Forbids paths whose upper bound `m + 2 sqrt(v)` exceeds `threshold` at any of 16 samples.
    pub fn forbid(threshold: f64) -> Self {
        SafetyOptions {
            threshold,
            beta: 2.0,
            samples: 16,
            mode: SafetyMode::Forbid,
        }
    }

    /// Checks the settings.
    pub fn check(&self) -> Result<()> {
        check_finite("safety threshold", None, self.threshold)?;
        check_finite("safety beta", None, self.beta)?;
        if self.beta < 0.0 {
            return Err(Error::OutOfRange {
                what: "safety beta".into(),
                index: None,
                value: self.beta,
                lower: 0.0,
                upper: f64::INFINITY,
            });
        }
        if self.samples == 0 {
            return Err(Error::Invalid {
                what: "safety samples".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        if let SafetyMode::Penalty { weight } = self.mode {
            check_finite("safety penalty weight", None, weight)?;
            if weight < 0.0 {
                return Err(Error::OutOfRange {
                    what: "safety penalty weight".into(),
                    index: None,
                    value: weight,
                    lower: 0.0,
                    upper: f64::INFINITY,
                });
            }
        }
        Ok(())
    }

    /// The planner's target under these (checked) settings: the maximiser of `acquisition`
    /// over `bounds` (scanned with `options`, the current estimate `here` included) as
    /// penalised or constrained by the risk of the straight path from `here` on `posterior`
    /// (see the [module docs](self)). `path_covariances` says how path samples are spread
    /// ([`PathCovariances`]).
    pub(crate) fn suggest<P: Surrogate + ?Sized>(
        &self,
        acquisition: &dyn Objective,
        posterior: &P,
        here: &[f64],
        path_covariances: PathCovariances<'_>,
        bounds: &[(f64, f64)],
        options: &AcqOptimOptions,
    ) -> Result<Suggestion> {
        let dim = here.len();
        let acq = acquisition;
        let value_at = |x: &[f64]| -> Result<f64> {
            Ok(acq.values(&DMatrix::from_row_slice(1, x.len(), x))?[0])
        };
        let extra = vec![here.to_vec()];
        let path = PathRisk::new(posterior, here, self.samples, self.beta, path_covariances)?;
        let weight = match self.mode {
            SafetyMode::Forbid => FORBID_WEIGHT,
            SafetyMode::Penalty { weight } => weight,
        };
        let scan = scan_points(bounds, &extra, options)?;
        let risks = path.risks(&scan)?;
        let safe_mask: Vec<bool> = risks.iter().map(|&r| r <= self.threshold).collect();
        // A fallback target: scan row `j` as it is, with the plain acquisition value there.
        let scanned = |j: usize, safe: bool| -> Result<Suggestion> {
            let target: Vec<f64> = scan.row(j).iter().copied().collect();
            Ok(Suggestion {
                value: value_at(&target)?,
                target,
                risk: Some(risks[j]),
                safe,
            })
        };
        if weight == 0.0 {
            let values = acq.values(&scan)?;
            let best = refine_from_scan(acq, bounds, &scan, &values, None, options)?;
            let risk = path.risks(&DMatrix::from_row_slice(1, dim, &best.x))?[0];
            return Ok(Suggestion {
                target: best.x,
                value: best.value,
                risk: Some(risk),
                safe: risk <= self.threshold,
            });
        }
        let safe_obj = SafeObjective::new(acq, &path, self.threshold, weight)?;
        if self.mode == SafetyMode::Forbid && !safe_mask.iter().any(|&s| s) {
            // Nothing is safe: the least risky candidate, flagged.
            let j = (0..risks.len())
                .min_by(|&a, &b| risks[a].total_cmp(&risks[b]).then(a.cmp(&b)))
                .unwrap_or(0);
            return scanned(j, false);
        }
        let values = safe_obj.values(&scan)?;
        let eligible = (self.mode == SafetyMode::Forbid).then_some(safe_mask.as_slice());
        let best = refine_from_scan(&safe_obj, bounds, &scan, &values, eligible, options)?;
        let risk = path.risks(&DMatrix::from_row_slice(1, dim, &best.x))?[0];
        if self.mode == SafetyMode::Forbid && risk > self.threshold {
            // The refinement slid past the threshold: fall back to the best safe candidate.
            let j = (0..values.len())
                .filter(|&j| safe_mask[j])
                .max_by(|&a, &b| values[a].total_cmp(&values[b]).then(b.cmp(&a)))
                .unwrap_or(0);
            return scanned(j, true);
        }
        Ok(Suggestion {
            value: value_at(&best.x)?,
            target: best.x,
            risk: Some(risk),
            safe: risk <= self.threshold,
        })
    }
}

/// How the samples of a path are spread: `N(p_t, (1 - t) Σ_e + t Σ_x)` at fraction `t`.
#[derive(Debug, Clone, Copy)]
pub enum PathCovariances<'a> {
    /// Points (BO, UBO).
    Points,
    /// `Σ_e` (the estimate's) and a constant `Σ_x` (UIBO).
    Fixed(&'a DMatrix<f64>, &'a DMatrix<f64>),
    /// `Σ_e` and `Σ_x = Σ_q(x)` of an arrival model at each target (UIBO with an arrival
    /// model); the risk's gradient adds the part through `Σ_q(x)` by central differences.
    Arrival(&'a DMatrix<f64>, ArrivalQuery<'a>),
}

/// The covariances of a path's samples: the same for every target, or blended per target from
/// `Σ_e` and the arrival model's `Σ_q(x)`.
#[derive(Debug, Clone)]
enum Spread<'a> {
    /// Covariance of path sample `t` (zero for point models).
    Fixed(Vec<Covariance>),
    /// `(Σ_e, model)`: the end covariance depends on the target.
    Arrival(DMatrix<f64>, ArrivalQuery<'a>),
}

/// The straight path from a start to targets, scored by the upper bound of the cost.
#[derive(Debug, Clone)]
pub struct PathRisk<'a, P: ?Sized> {
    posterior: &'a P,
    start: Vec<f64>,
    spread: Spread<'a>,
    fractions: Vec<f64>,
    beta: f64,
}

impl<'a, P: Surrogate + ?Sized> PathRisk<'a, P> {
    /// Path samples from `start` with `samples` points, spread as `covariances` says.
    pub fn new(
        posterior: &'a P,
        start: &[f64],
        samples: usize,
        beta: f64,
        covariances: PathCovariances<'a>,
    ) -> Result<Self> {
        let dim = posterior.dim();
        check_dim("path start", dim, start.len())?;
        for (q, &v) in start.iter().enumerate() {
            check_finite("path start", Some(q), v)?;
        }
        if samples == 0 {
            return Err(Error::Invalid {
                what: "path samples".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        let fractions: Vec<f64> = (1..=samples).map(|s| s as f64 / samples as f64).collect();
        let spread = match covariances {
            PathCovariances::Points => Spread::Fixed(vec![Covariance::Zero; samples]),
            PathCovariances::Fixed(est, query) => {
                Spread::Fixed(blend(&fractions, est, query, dim)?)
            }
            PathCovariances::Arrival(est, model) => {
                check_dim("arrival model dimension", dim, model.dim())?;
                Spread::Arrival(est.clone(), model)
            }
        };
        Ok(PathRisk {
            posterior,
            start: start.to_vec(),
            spread,
            fractions,
            beta,
        })
    }

    /// The sample covariances of the path to `x`.
    fn covs_to(&self, x: &[f64]) -> Result<Cow<'_, [Covariance]>> {
        match &self.spread {
            Spread::Fixed(covs) => Ok(Cow::Borrowed(covs)),
            Spread::Arrival(est, model) => Ok(Cow::Owned(blend(
                &self.fractions,
                est,
                &model.at(x)?.query,
                x.len(),
            )?)),
        }
    }

    fn sample_mean(&self, x: &[f64], s: usize, out: &mut [f64]) {
        let t = self.fractions[s];
        for q in 0..out.len() {
            out[q] = self.start[q] + t * (x[q] - self.start[q]);
        }
    }

    /// The upper bounds `u_t` at every sample of the paths to the rows of `targets`
    /// (`m × S`, row per target), in one batched prediction.
    pub fn upper_bounds(&self, targets: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let dim = self.start.len();
        check_dim("target dimension", dim, targets.ncols())?;
        let m = targets.nrows();
        let samples = self.fractions.len();
        let mut queries = Inputs::empty(dim)?;
        let mut x = vec![0.0; dim];
        let mut u = vec![0.0; dim];
        for j in 0..m {
            for q in 0..dim {
                x[q] = targets[(j, q)];
            }
            let covs = self.covs_to(&x)?;
            for s in 0..samples {
                self.sample_mean(&x, s, &mut u);
                let g = match &covs[s] {
                    Covariance::Zero => crate::input::GaussianInput::point(&u)?,
                    c => crate::input::GaussianInput::new(
                        &nalgebra::DVector::from_column_slice(&u),
                        &c.to_matrix(dim),
                    )?,
                };
                queries.push(&g)?;
            }
        }
        let p = self.posterior.predict(&queries)?;
        Ok(DMatrix::from_fn(m, samples, |j, s| {
            let i = j * samples + s;
            p.mean[i] + self.beta * p.latent_variance[i].max(0.0).sqrt()
        }))
    }

    /// The risk `max_t u_t` of the path to each row of `targets`.
    pub fn risks(&self, targets: &DMatrix<f64>) -> Result<Vec<f64>> {
        let ub = self.upper_bounds(targets)?;
        Ok((0..ub.nrows())
            .map(|j| ub.row(j).iter().copied().fold(f64::MIN, f64::max))
            .collect())
    }

    /// `Σ_t max(0, u_t - τ)²` along the path to `x` with its gradient added into `grad` times
    /// `scale`: `∂u_t/∂x = t (∂m/∂p + β/(2 sqrt(v)) ∂v/∂p)`.
    fn excess(&self, x: &[f64], threshold: f64, grad: &mut [f64], scale: f64) -> Result<f64> {
        let (est, model) = match &self.spread {
            Spread::Fixed(covs) => return self.excess_with(covs, x, threshold, grad, scale),
            Spread::Arrival(est, model) => (est, model),
        };
        let at_x = model.at(x)?;
        let dim = x.len();
        let covs = blend(&self.fractions, est, &at_x.query, dim)?;
        let total = self.excess_with(&covs, x, threshold, grad, scale)?;
        let mut scratch = vec![0.0; dim];
        covariance_gradient(model, x, &at_x, grad, |c| {
            let covs = blend(&self.fractions, est, &c.query, dim)?;
            Ok(scale * self.excess_with(&covs, x, threshold, &mut scratch, 0.0)?)
        })?;
        Ok(total)
    }

    /// [`PathRisk::excess`] with the sample covariances held at `covs`.
    fn excess_with(
        &self,
        covs: &[Covariance],
        x: &[f64],
        threshold: f64,
        grad: &mut [f64],
        scale: f64,
    ) -> Result<f64> {
        let dim = self.start.len();
        let samples = self.fractions.len();
        let mut means = vec![0.0; samples * dim];
        for s in 0..samples {
            self.sample_mean(x, s, &mut means[s * dim..(s + 1) * dim]);
        }
        let queries: Vec<InputRef<'_>> = (0..samples)
            .map(|s| InputRef {
                mean: &means[s * dim..(s + 1) * dim],
                cov: match &covs[s] {
                    Covariance::Zero => CovRef::Zero,
                    c => c.as_ref(),
                },
            })
            .collect();
        let preds = self.posterior.predict_with_gradients(&queries)?;
        let mut total = 0.0;
        for (s, p) in preds.iter().enumerate() {
            let std = p.latent_variance.sqrt();
            let over = p.mean + self.beta * std - threshold;
            if over <= 0.0 {
                continue;
            }
            total += over * over;
            let t = self.fractions[s];
            let dv = if std > 0.0 {
                0.5 * self.beta / std
            } else {
                0.0
            };
            for q in 0..dim {
                grad[q] += scale * 2.0 * over * t * (p.mean_grad[q] + dv * p.variance_grad[q]);
            }
        }
        Ok(total)
    }
}

/// `(1 - t) Σ_e + t Σ_x` at each fraction `t`, checked as covariances.
fn blend(
    fractions: &[f64],
    est: &DMatrix<f64>,
    query: &DMatrix<f64>,
    dim: usize,
) -> Result<Vec<Covariance>> {
    fractions
        .iter()
        .map(|&t| Covariance::from_matrix(&(est * (1.0 - t) + query * t), dim, None))
        .collect()
}

/// `h(x) - (w / S) Σ_t max(0, u_t(x) - τ)²`: an objective penalised by the excess of the cost's
/// upper bound over the threshold along the path to `x`.
pub struct SafeObjective<'a, 'b, P: ?Sized> {
    inner: &'b dyn Objective,
    path: &'b PathRisk<'a, P>,
    threshold: f64,
    weight: f64,
}

impl<'a, 'b, P: Surrogate + ?Sized> SafeObjective<'a, 'b, P> {
    /// Penalises `inner` with weight `weight > 0` above `threshold`.
    pub fn new(
        inner: &'b dyn Objective,
        path: &'b PathRisk<'a, P>,
        threshold: f64,
        weight: f64,
    ) -> Result<Self> {
        check_dim("path dimension", inner.dim(), path.start.len())?;
        check_finite("safety threshold", None, threshold)?;
        check_positive("safety penalty weight", None, weight)?;
        Ok(SafeObjective {
            inner,
            path,
            threshold,
            weight,
        })
    }
}

impl<P: Surrogate + ?Sized> Objective for SafeObjective<'_, '_, P> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn values(&self, points: &DMatrix<f64>) -> Result<Vec<f64>> {
        let h = self.inner.values(points)?;
        let ub = self.path.upper_bounds(points)?;
        let per = self.weight / ub.ncols() as f64;
        Ok(h.iter()
            .enumerate()
            .map(|(j, v)| {
                let excess: f64 = ub
                    .row(j)
                    .iter()
                    .map(|u| (u - self.threshold).max(0.0).powi(2))
                    .sum();
                v - per * excess
            })
            .collect())
    }

    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Result<f64> {
        let h = self.inner.value_and_gradient(x, grad)?;
        let per = self.weight / self.path.fractions.len() as f64;
        let excess = self.path.excess(x, self.threshold, grad, -per)?;
        Ok(h - per * excess)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acquisition::{Acquisition, Lcb, QueryModel};
    use crate::gp::{FittedGp, GpParams};
    use crate::input::GaussianInput;
    use crate::kernel::SquaredExponential;
    use proptest::prelude::*;

    fn posterior() -> FittedGp<SquaredExponential> {
        let mut inputs = Inputs::empty(2).unwrap();
        let mut z = Vec::new();
        for i in 0..12 {
            let u = [(i as f64 * 0.37) % 1.0, (i as f64 * 0.61) % 1.0];
            inputs
                .push(&GaussianInput::isotropic(&u, 0.003).unwrap())
                .unwrap();
            z.push(3.0 + 2.0 * (6.0 * u[0]).sin());
        }
        GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap()
            .fit(&inputs, &z)
            .unwrap()
    }

    /// `Σ_q(x) = (0.002 + 0.02 |x - from|²) I`.
    fn growing() -> crate::arrival::test_models::Growing {
        crate::arrival::test_models::Growing::isotropic(0.002, 0.02)
    }

    #[test]
    fn with_an_arrival_model_each_path_ends_at_the_targets_own_covariance() {
        // Independent reference: a fixed-covariance path built with the model's Σ_q(x).
        let post = posterior();
        let est = DMatrix::from_diagonal_element(2, 2, 0.004);
        let from = [0.2, 0.3];
        let model = growing();
        let aware = PathRisk::new(
            &post,
            &from,
            6,
            2.0,
            PathCovariances::Arrival(&est, ArrivalQuery::new(&model, &from, &est).unwrap()),
        )
        .unwrap();
        for x in [[0.9, 0.1], [0.3, 0.35], [0.5, 0.95]] {
            let sx = crate::arrival::ArrivalCovariance::query_covariance(&model, &from, &est, &x);
            let fixed =
                PathRisk::new(&post, &from, 6, 2.0, PathCovariances::Fixed(&est, &sx)).unwrap();
            let t = DMatrix::from_row_slice(1, 2, &x);
            assert_eq!(aware.risks(&t).unwrap(), fixed.risks(&t).unwrap());
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        #[test]
        fn penalised_gradient_matches_finite_differences(
            x0 in 0.0f64..1.0,
            x1 in 0.0f64..1.0,
            mode in 0usize..3,
        ) {
            let post = posterior();
            let est = DMatrix::from_diagonal_element(2, 2, 0.004);
            let sx = DMatrix::from_diagonal_element(2, 2, 0.01);
            let model = growing();
            let from = [0.2, 0.3];
            let covs = match mode {
                0 => PathCovariances::Points,
                1 => PathCovariances::Fixed(&est, &sx),
                _ => PathCovariances::Arrival(&est, ArrivalQuery::new(&model, &from, &est).unwrap()),
            };
            let path = PathRisk::new(&post, &[0.2, 0.3], 8, 2.0, covs).unwrap();
            let acq = Acquisition::new(&post, Lcb { kappa: 1.0 }, QueryModel::Point).unwrap();
            // threshold 3.5 is crossed on part of the domain, so the penalty is active somewhere
            let safe = SafeObjective::new(&acq, &path, 3.5, 10.0).unwrap();
            let x = [x0, x1];
            let mut g = [0.0; 2];
            let v = safe.value_and_gradient(&x, &mut g).unwrap();
            let batched = safe.values(&DMatrix::from_row_slice(1, 2, &x)).unwrap()[0];
            prop_assert!((v - batched).abs() < 1e-9);
            let h = 1e-6;
            for q in 0..2 {
                let mut a = x;
                let mut b = x;
                a[q] += h;
                b[q] -= h;
                let m = DMatrix::from_row_slice(2, 2, &[a[0], a[1], b[0], b[1]]);
                let vals = safe.values(&m).unwrap();
                let fd = (vals[0] - vals[1]) / (2.0 * h);
                prop_assert!((g[q] - fd).abs() < 1e-4 * (1.0 + fd.abs()), "{q}: {} vs {fd}", g[q]);
            }
        }
    }

    #[test]
    fn risk_of_a_path_is_the_largest_upper_bound_along_it() {
        // Independent reference: predict at the path samples directly.
        let post = posterior();
        let path = PathRisk::new(&post, &[0.1, 0.1], 4, 1.5, PathCovariances::Points).unwrap();
        let risk = path
            .risks(&DMatrix::from_row_slice(1, 2, &[0.9, 0.5]))
            .unwrap()[0];
        let pts = DMatrix::from_fn(4, 2, |s, q| {
            let t = (s + 1) as f64 / 4.0;
            let (a, b) = if q == 0 { (0.1, 0.9) } else { (0.1, 0.5) };
            a + t * (b - a)
        });
        let p = post.predict(&Inputs::from_points(&pts).unwrap()).unwrap();
        let want = (0..4)
            .map(|s| p.mean[s] + 1.5 * p.latent_variance[s].sqrt())
            .fold(f64::MIN, f64::max);
        assert!((risk - want).abs() < 1e-12);
    }
}
