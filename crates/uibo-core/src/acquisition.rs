//! Acquisition functions (docs/method.md §3). Vibration is a cost, so the objective `f` is
//! *minimised*; every acquisition here is *maximised*.
//!
//! An acquisition has two parts:
//!
//! * a [`PointAcquisition`]: a pure function `a(m, v)` of the posterior mean `m` and latent
//!   variance `v` at one query, testable without a GP ([`Lcb`], [`Variance`],
//!   [`ExpectedImprovement`]);
//! * an [`Acquisition`]: `a` evaluated on a fitted GP under a [`QueryModel`] (a point, a query
//!   distribution `P_x = N(x, Σ_x)`, or the unscented average over its sigma points), minus an
//!   optional distance penalty `γ d(x̂_{t-1}, x)` from the last estimated location
//!   ([`Acquisition::with_distance`]):
//!
//! `h(x) = Σ_i w^i a(m(Q_i(x)), v(Q_i(x))) - γ ‖x - x̂_{t-1}‖`,
//!
//! with one query `Q_0 = x` (BO), `Q_0 = N(x, Σ_x)` (UIBO), or the sigma points `Q_i = x^i`
//! of `N(x, Σ_x)` (UBO). With `a = Lcb` this is the paper's DUCB, with `a = Variance` and
//! `γ = 0` its exploration (entropy-search) baseline.
//!
//! Gradients with respect to the target `x` are analytic, by the chain rule
//! `∂h/∂x = Σ_i w^i (∂a/∂m ∂m/∂u + ∂a/∂v ∂v/∂u)(Q_i) - γ (x - x̂)/‖x - x̂‖`,
//! with `∂m/∂u* = Jᵀα` and `∂v/∂u* = -2 Jᵀ K_y⁻¹ k*` (`J = ∂k*/∂u*`).
//!
//! Two options go beyond the paper (docs/method.md §9):
//!
//! * [`Acquisition::with_arrival`]: the query covariance depends on the target, `Σ_q(x)` from
//!   an [`ArrivalQuery`], instead of the query model's constant one (UIBO's distribution and
//!   UBO's sigma points are rebuilt per target; BO's points are unchanged). The gradient adds
//!   the part through `Σ_q(x)` by central differences.
//! * [`Acquisition::with_information`]: the variance the point acquisition reads is
//!   `σf² ρ(x)`, the relative variance reduction over a reference set that an observation at
//!   `x` (with the input covariance `Σ_e(x)` the GP would store it with) would bring
//!   ([`VarianceReduction`](crate::information::VarianceReduction) for the exact GP,
//!   [`crate::sparse::SparseReduction`] for the sparse one), instead of the variance at the
//!   target.

use std::borrow::Cow;
use std::sync::Arc;

use nalgebra::DMatrix;

use crate::arrival::{ArrivalQuery, TargetCovariances, covariance_gradient};
use crate::error::{Error, Result, check_dim, check_finite, check_nonnegative};
use crate::input::{CovRef, Covariance, GaussianInput, InputRef, Inputs};
use crate::surrogate::{ReductionTerm, Surrogate};
use crate::unscented::SigmaOffsets;

/// The value of a point acquisition and its partial derivatives with respect to the posterior
/// mean and latent variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Partials {
    /// `a(m, v)`.
    pub value: f64,
    /// `∂a/∂m`.
    pub d_mean: f64,
    /// `∂a/∂v`.
    pub d_variance: f64,
}

/// A point acquisition: a pure function `a(m, v)` of the posterior mean and latent variance at
/// one query, to be *maximised*. One required method.
pub trait PointAcquisition: Send + Sync + std::fmt::Debug {
    /// `a(m, v)` with `∂a/∂m` and `∂a/∂v` (`v ≥ 0`).
    fn evaluate(&self, mean: f64, variance: f64) -> Partials;

    /// `a(m, v)` alone.
    fn value(&self, mean: f64, variance: f64) -> f64 {
        self.evaluate(mean, variance).value
    }
}

/// The lower confidence bound of the cost, negated so that it is maximised:
///
/// `a(m, v) = -(m - κ sqrt(v)) = -m + κ sqrt(v)`.
///
/// This is the posterior part of DUCB and, without a distance term, plain UCB on `-f` (LCB on
/// the cost `f`). At `v = 0` the derivative `κ / (2 sqrt(v))` is taken as 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lcb {
    /// Exploration weight `κ ≥ 0`.
    pub kappa: f64,
}

impl PointAcquisition for Lcb {
    fn evaluate(&self, mean: f64, variance: f64) -> Partials {
        let std = variance.max(0.0).sqrt();
        Partials {
            value: -mean + self.kappa * std,
            d_mean: -1.0,
            d_variance: if std > 0.0 {
                0.5 * self.kappa / std
            } else {
                0.0
            },
        }
    }
}

/// Pure exploration, the paper's entropy-search baseline: the entropy
/// `½ log(2πe v)` of a Gaussian is monotone in its variance, so `a(m, v) = v`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Variance;

impl PointAcquisition for Variance {
    fn evaluate(&self, _mean: f64, variance: f64) -> Partials {
        Partials {
            value: variance,
            d_mean: 0.0,
            d_variance: 1.0,
        }
    }
}

/// Expected improvement in minimisation form: with incumbent (best cost so far) `y*`, margin
/// `ξ ≥ 0`, `s = sqrt(v)`, `I = y* - m - ξ` and `z = I / s`,
///
/// `a(m, v) = E[max(y* - ξ - f, 0)] = I Φ(z) + s φ(z)`,
///
/// `∂a/∂m = -Φ(z)`, `∂a/∂v = φ(z) / (2s)`. At `s = 0`, `a = max(I, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpectedImprovement {
    /// The incumbent `y*`, the lowest cost so far.
    pub incumbent: f64,
    /// Margin `ξ ≥ 0` by which an improvement must beat the incumbent.
    pub xi: f64,
}

impl PointAcquisition for ExpectedImprovement {
    fn evaluate(&self, mean: f64, variance: f64) -> Partials {
        let s = variance.max(0.0).sqrt();
        let improvement = self.incumbent - mean - self.xi;
        if s <= 0.0 {
            return Partials {
                value: improvement.max(0.0),
                d_mean: if improvement > 0.0 { -1.0 } else { 0.0 },
                d_variance: 0.0,
            };
        }
        let z = improvement / s;
        let cdf = normal_cdf(z);
        let pdf = normal_pdf(z);
        Partials {
            value: improvement * cdf + s * pdf,
            d_mean: -cdf,
            d_variance: pdf / (2.0 * s),
        }
    }
}

/// The standard normal density `φ(z) = exp(-z²/2) / sqrt(2π)`.
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The standard normal distribution function `Φ(z) = ½ erfc(-z / sqrt(2))`, accurate to a few
/// ulp in both tails.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * crate::special::erfc(-z / std::f64::consts::SQRT_2)
}

/// How a target `x` is turned into the query (or queries) the GP is asked about.
#[derive(Debug, Clone, PartialEq)]
pub enum QueryModel {
    /// The deterministic point `x` (standard BO).
    Point,
    /// The query distribution `P_x = N(x, Σ_x)` through the expected kernel (UIBO).
    Distribution(Covariance),
    /// The unscented average over the sigma points of `N(x, Σ_x)` of a point GP (UBO).
    Unscented(SigmaOffsets),
}

impl QueryModel {
    /// Number of GP queries per target.
    fn queries_per_target(&self) -> usize {
        match self {
            QueryModel::Point | QueryModel::Distribution(_) => 1,
            QueryModel::Unscented(s) => s.len(),
        }
    }

    /// Weight of query `p`.
    fn weight(&self, p: usize) -> f64 {
        match self {
            QueryModel::Point | QueryModel::Distribution(_) => 1.0,
            QueryModel::Unscented(s) => s.weights()[p],
        }
    }

    /// Writes the mean of query `p` of target `x` into `out`.
    fn query_mean(&self, x: &[f64], p: usize, out: &mut [f64]) {
        match self {
            QueryModel::Point | QueryModel::Distribution(_) => out.copy_from_slice(x),
            QueryModel::Unscented(s) => {
                for ((o, xq), dq) in out.iter_mut().zip(x).zip(s.offset(p)) {
                    *o = xq + dq;
                }
            }
        }
    }

    fn cov(&self) -> CovRef<'_> {
        match self {
            QueryModel::Distribution(c) => c.as_ref(),
            _ => CovRef::Zero,
        }
    }

    /// The same kind of query with covariance `cov` (points stay points).
    fn with_covariance(&self, cov: &DMatrix<f64>) -> Result<QueryModel> {
        let dim = cov.nrows();
        Ok(match self {
            QueryModel::Point => QueryModel::Point,
            QueryModel::Distribution(_) => {
                QueryModel::Distribution(Covariance::from_matrix(cov, dim, None)?)
            }
            QueryModel::Unscented(s) => QueryModel::Unscented(SigmaOffsets::new(
                &Covariance::from_matrix(cov, dim, None)?,
                dim,
                s.k(),
            )?),
        })
    }
}

/// The distance penalty `γ ‖x - x̂_{t-1}‖` of DUCB, from the last estimated location.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Distance {
    /// `x̂_{t-1}`, the estimated location of the last observation.
    from: Vec<f64>,
    /// Weight `γ ≥ 0`.
    weight: f64,
}

impl Distance {
    /// `γ ‖x - x̂‖`, and its gradient `γ (x - x̂) / ‖x - x̂‖` added into `grad` with factor
    /// `scale` (the subgradient 0 at `x = x̂`).
    fn eval(&self, x: &[f64], grad: Option<(&mut [f64], f64)>) -> f64 {
        let d = x
            .iter()
            .zip(&self.from)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if let Some((g, scale)) = grad
            && d > 0.0
        {
            for ((gq, a), b) in g.iter_mut().zip(x).zip(&self.from) {
                *gq += scale * self.weight * (a - b) / d;
            }
        }
        self.weight * d
    }
}

/// Something to maximise over a box: batched values for the candidate scan and a pointwise
/// value with gradient for local refinement. Implemented by [`Acquisition`] and by the
/// path-aware safety wrapper.
pub trait Objective: Send + Sync {
    /// Input dimension `D`.
    fn dim(&self) -> usize;

    /// Values at the rows of `points` (`m × D`).
    fn values(&self, points: &DMatrix<f64>) -> Result<Vec<f64>>;

    /// Value at `x`, with the gradient written into `grad` (length `D`).
    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Result<f64>;
}

/// An acquisition `h(x)` on a fitted GP (see the [module docs](self)), to be maximised.
#[derive(Debug, Clone)]
pub struct Acquisition<'a, P: ?Sized, A> {
    posterior: &'a P,
    point: A,
    query: QueryModel,
    distance: Option<Distance>,
    arrival: Option<ArrivalQuery<'a>>,
    information: Option<Arc<dyn ReductionTerm + 'a>>,
}

impl<'a, P: Surrogate + ?Sized, A: PointAcquisition> Acquisition<'a, P, A> {
    /// `h(x) = Σ_i w^i a(Q_i(x))` on `posterior` under `query`, without a distance term.
    ///
    /// Errors if the query model's dimension does not match the GP's.
    pub fn new(posterior: &'a P, point: A, query: QueryModel) -> Result<Self> {
        let dim = posterior.dim();
        match &query {
            QueryModel::Point => {}
            QueryModel::Distribution(c) => match c {
                Covariance::Zero => {}
                Covariance::Diagonal(v) => check_dim("query covariance", dim, v.len())?,
                Covariance::Full(v) => check_dim("query covariance", dim * dim, v.len())?,
            },
            QueryModel::Unscented(s) => check_dim("sigma points", 2 * dim + 1, s.len())?,
        }
        Ok(Acquisition {
            posterior,
            point,
            query,
            distance: None,
            arrival: None,
            information: None,
        })
    }

    /// Queries each target `x` with the covariance `Σ_q(x)` of `arrival` instead of the query
    /// model's (see the [module docs](self)); the information term, if any, stores the
    /// hypothetical observation with `Σ_e(x)`.
    ///
    /// Errors if the model's dimension is not the GP's.
    pub fn with_arrival(mut self, arrival: ArrivalQuery<'a>) -> Result<Self> {
        check_dim(
            "arrival model dimension",
            self.posterior.dim(),
            arrival.dim(),
        )?;
        self.arrival = Some(arrival);
        Ok(self)
    }

    /// Reads the relative variance reduction `σf² ρ(x)` over the rows of `reference`
    /// (`G × D`) as the variance (see [`crate::information`]; the posterior builds the term,
    /// [`Surrogate::variance_reduction`]).
    ///
    /// Errors if `reference` is empty, of the wrong dimension or not finite.
    pub fn with_information(mut self, reference: &DMatrix<f64>) -> Result<Self> {
        self.information = Some(self.posterior.variance_reduction(reference)?);
        Ok(self)
    }

    /// Whether the query or the variance depends on more than the posterior at the target
    /// (an arrival model or the information term is set), so that precomputed moments of fixed
    /// queries ([`Acquisition::values_from_moments`]) do not apply.
    pub fn is_target_dependent(&self) -> bool {
        self.arrival.is_some() || self.information.is_some()
    }

    /// Adds the distance penalty `-γ ‖x - from‖` (`γ ≥ 0`).
    pub fn with_distance(mut self, from: &[f64], weight: f64) -> Result<Self> {
        check_dim("distance origin", self.posterior.dim(), from.len())?;
        for (q, &v) in from.iter().enumerate() {
            check_finite("distance origin", Some(q), v)?;
        }
        check_nonnegative("distance weight", weight)?;
        self.distance = Some(Distance {
            from: from.to_vec(),
            weight,
        });
        Ok(self)
    }

    /// The posterior this acquisition reads.
    pub fn posterior(&self) -> &'a P {
        self.posterior
    }

    /// The point acquisition.
    pub fn point_acquisition(&self) -> &A {
        &self.point
    }

    /// The query model.
    pub fn query(&self) -> &QueryModel {
        &self.query
    }

    /// The covariances of the arrival model at `x` (`None` without one).
    fn covariances_at(&self, x: &[f64]) -> Result<Option<TargetCovariances>> {
        self.arrival.as_ref().map(|a| a.at(x)).transpose()
    }

    /// The query model of a target whose arrival covariances are `covs`.
    fn query_for(&self, covs: Option<&TargetCovariances>) -> Result<Cow<'_, QueryModel>> {
        Ok(match covs {
            None => Cow::Borrowed(&self.query),
            Some(c) => Cow::Owned(self.query.with_covariance(&c.query)?),
        })
    }

    /// The input the GP would store an observation at `x` with: `N(x, Σ_e(x))` (or the query
    /// covariance without an arrival model) for the uncertain-input GP, the point `x` for the
    /// point GP of BO and UBO.
    fn hypothetical(&self, x: &[f64], covs: Option<&TargetCovariances>) -> Result<GaussianInput> {
        let mean = nalgebra::DVector::from_column_slice(x);
        match (&self.query, covs) {
            (QueryModel::Distribution(_), Some(c)) => GaussianInput::new(&mean, &c.estimate),
            (QueryModel::Distribution(c), None) => GaussianInput::new(&mean, &c.to_matrix(x.len())),
            _ => GaussianInput::point(x),
        }
    }

    /// `σf²`, the prior variance at a point: the scale of the information term.
    fn signal_variance(&self, x: &[f64]) -> f64 {
        self.posterior.prior_variance(InputRef::point(x))
    }

    /// `h(x)` with the arrival covariances held at `covs`, and its gradient with respect to
    /// `x` (covariances held) written into `grad`.
    fn value_and_gradient_with(
        &self,
        x: &[f64],
        covs: Option<&TargetCovariances>,
        grad: &mut [f64],
    ) -> Result<f64> {
        let dim = self.dim();
        let query = self.query_for(covs)?;
        let per = query.queries_per_target();
        let mut means = vec![0.0; per * dim];
        for s in 0..per {
            query.query_mean(x, s, &mut means[s * dim..(s + 1) * dim]);
        }
        let cov = query.cov();
        let queries: Vec<InputRef<'_>> = (0..per)
            .map(|s| InputRef {
                mean: &means[s * dim..(s + 1) * dim],
                cov,
            })
            .collect();
        let preds = self.posterior.predict_with_gradients(&queries)?;
        let information = match &self.information {
            None => None,
            Some(vr) => {
                let u = self.hypothetical(x, covs)?;
                let mut g = vec![0.0; dim];
                let r = vr.ratio_and_gradient(u.as_ref(), &mut g)?;
                let sf2 = self.signal_variance(x);
                g.iter_mut().for_each(|v| *v *= sf2);
                Some((sf2 * r.ratio, g))
            }
        };
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut h = 0.0;
        for (s, p) in preds.iter().enumerate() {
            let w = query.weight(s);
            let (variance, variance_grad) = match &information {
                Some((v, g)) => (*v, g.as_slice()),
                None => (p.latent_variance, p.variance_grad.as_slice()),
            };
            let a = self.point.evaluate(p.mean, variance);
            h += w * a.value;
            for q in 0..dim {
                grad[q] += w * (a.d_mean * p.mean_grad[q] + a.d_variance * variance_grad[q]);
            }
        }
        if let Some(d) = &self.distance {
            h -= d.eval(x, Some((grad, -1.0)));
        }
        Ok(h)
    }

    /// The values at the rows of `points` when the queries or the variance depend on the
    /// target (see [`Acquisition::is_target_dependent`]).
    fn target_dependent_values(&self, points: &DMatrix<f64>) -> Result<Vec<f64>> {
        let dim = self.dim();
        let per = self.query.queries_per_target();
        let m = points.nrows();
        let mut queries = Inputs::empty(dim)?;
        let mut hypothetical = Inputs::empty(dim)?;
        let mut x = vec![0.0; dim];
        let mut u = vec![0.0; dim];
        for j in 0..m {
            for q in 0..dim {
                x[q] = points[(j, q)];
            }
            let covs = self.covariances_at(&x)?;
            let query = self.query_for(covs.as_ref())?;
            let cov = match query.cov() {
                CovRef::Zero => None,
                _ => covs.as_ref().map(|c| &c.query),
            };
            for s in 0..per {
                query.query_mean(&x, s, &mut u);
                let mean = nalgebra::DVector::from_column_slice(&u);
                let g = match (cov, &*query) {
                    (Some(c), _) => GaussianInput::new(&mean, c)?,
                    (None, QueryModel::Distribution(c)) if *c != Covariance::Zero => {
                        GaussianInput::new(&mean, &c.to_matrix(dim))?
                    }
                    _ => GaussianInput::point(&u)?,
                };
                queries.push(&g)?;
            }
            if self.information.is_some() {
                hypothetical.push(&self.hypothetical(&x, covs.as_ref())?)?;
            }
        }
        let p = self.posterior.predict(&queries)?;
        let mut variance = p.latent_variance.as_slice().to_vec();
        if let Some(vr) = &self.information {
            let reductions = vr.reductions(&hypothetical)?;
            for (j, r) in reductions.iter().enumerate() {
                for q in 0..dim {
                    x[q] = points[(j, q)];
                }
                let v = self.signal_variance(&x) * r.ratio;
                variance[j * per..(j + 1) * per]
                    .iter_mut()
                    .for_each(|s| *s = v);
            }
        }
        self.values_from_moments(points, p.mean.as_slice(), &variance)
    }

    /// `h(x)`.
    pub fn value(&self, x: &[f64]) -> Result<f64> {
        let m = DMatrix::from_row_slice(1, x.len(), x);
        Ok(self.values(&m)?[0])
    }
}

impl<P: Surrogate + ?Sized, A: PointAcquisition> Objective for Acquisition<'_, P, A> {
    fn dim(&self) -> usize {
        self.posterior.dim()
    }

    /// All `m × (queries per target)` GP queries go through one batched
    /// [`Surrogate::predict`].
    fn values(&self, points: &DMatrix<f64>) -> Result<Vec<f64>> {
        check_dim("target dimension", self.dim(), points.ncols())?;
        if self.is_target_dependent() {
            return self.target_dependent_values(points);
        }
        let queries = self.query_inputs(points)?;
        let p = self.posterior.predict(&queries)?;
        self.values_from_moments(points, p.mean.as_slice(), p.latent_variance.as_slice())
    }

    /// With an arrival model, the part of the gradient through `Σ_q(x)` and `Σ_e(x)` is added
    /// by central differences (see [`crate::arrival`]).
    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Result<f64> {
        let dim = self.dim();
        check_dim("target dimension", dim, x.len())?;
        check_dim("gradient length", dim, grad.len())?;
        for (q, &v) in x.iter().enumerate() {
            check_finite("target", Some(q), v)?;
        }
        let covs = self.covariances_at(x)?;
        let h = self.value_and_gradient_with(x, covs.as_ref(), grad)?;
        if let (Some(arrival), Some(at_x)) = (&self.arrival, &covs) {
            let mut scratch = vec![0.0; dim];
            covariance_gradient(arrival, x, at_x, grad, |c| {
                self.value_and_gradient_with(x, Some(c), &mut scratch)
            })?;
        }
        if !h.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            return Err(Error::Numerical {
                what: "acquisition gradient".into(),
            });
        }
        Ok(h)
    }
}

impl<P: Surrogate + ?Sized, A: PointAcquisition> Acquisition<'_, P, A> {
    /// `h` at the rows of `points` from the posterior moments of their GP queries (as laid out
    /// by [`Acquisition::query_inputs`]: `queries per target` consecutive entries per row), e.g.
    /// from a [`crate::gp::QueryCache`].
    pub fn values_from_moments(
        &self,
        points: &DMatrix<f64>,
        mean: &[f64],
        variance: &[f64],
    ) -> Result<Vec<f64>> {
        let dim = self.dim();
        check_dim("target dimension", dim, points.ncols())?;
        let per = self.query.queries_per_target();
        let m = points.nrows();
        check_dim("number of query means", m * per, mean.len())?;
        check_dim("number of query variances", m * per, variance.len())?;
        let mut x = vec![0.0; dim];
        let mut out = Vec::with_capacity(m);
        for j in 0..m {
            let mut h = 0.0;
            for s in 0..per {
                let idx = j * per + s;
                h += self.query.weight(s) * self.point.value(mean[idx], variance[idx].max(0.0));
            }
            if let Some(d) = &self.distance {
                for q in 0..dim {
                    x[q] = points[(j, q)];
                }
                h -= d.eval(&x, None);
            }
            if !h.is_finite() {
                return Err(Error::Numerical {
                    what: "acquisition value".into(),
                });
            }
            out.push(h);
        }
        Ok(out)
    }

    /// How targets become GP queries here.
    pub fn query_model(&self) -> &QueryModel {
        &self.query
    }

    /// The GP queries of every target row, `queries_per_target` consecutive ones per target.
    pub fn query_inputs(&self, points: &DMatrix<f64>) -> Result<Inputs> {
        let dim = self.dim();
        let per = self.query.queries_per_target();
        let m = points.nrows();
        let mut means = DMatrix::zeros(m * per, dim);
        let mut x = vec![0.0; dim];
        let mut u = vec![0.0; dim];
        for j in 0..m {
            for q in 0..dim {
                x[q] = points[(j, q)];
            }
            for s in 0..per {
                self.query.query_mean(&x, s, &mut u);
                for q in 0..dim {
                    means[(j * per + s, q)] = u[q];
                }
            }
        }
        match &self.query {
            QueryModel::Distribution(c) if *c != Covariance::Zero => {
                let covs = vec![c.to_matrix(dim); m];
                Inputs::from_covariances(&means, &covs)
            }
            _ => Inputs::from_points(&means),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::arrival::ArrivalCovariance;
    use crate::arrival::test_models::Growing;
    use crate::gp::{FittedGp, GpParams};
    use crate::information::VarianceReduction;
    use crate::kernel::{Kernel, SquaredExponential};
    use crate::unscented::sigma_points;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};

    /// A GP on `n` random inputs in the unit square (with random diagonal or full input
    /// covariances when `uncertain`).
    pub(crate) fn random_posterior(
        seed: u64,
        n: usize,
        uncertain: bool,
    ) -> FittedGp<SquaredExponential> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut inputs = Inputs::empty(2).unwrap();
        let mut z = Vec::new();
        for _ in 0..n {
            let u = [rng.random::<f64>(), rng.random::<f64>()];
            let g = if uncertain {
                let a = 0.001 + rng.random::<f64>() * 0.01;
                let b = 0.001 + rng.random::<f64>() * 0.01;
                let c = (rng.random::<f64>() - 0.5) * (a * b).sqrt();
                GaussianInput::new(
                    &nalgebra::DVector::from_column_slice(&u),
                    &DMatrix::from_row_slice(2, 2, &[a, c, c, b]),
                )
                .unwrap()
            } else {
                GaussianInput::point(&u).unwrap()
            };
            inputs.push(&g).unwrap();
            z.push(3.0 + (7.0 * u[0]).sin() * (5.0 * u[1]).cos() + 0.1 * rng.random::<f64>());
        }
        let l0 = 0.1 + 0.2 * rng.random::<f64>();
        let l1 = 0.1 + 0.2 * rng.random::<f64>();
        GpParams::new(SquaredExponential::new(&[l0, l1], 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap()
            .fit(&inputs, &z)
            .unwrap()
    }

    fn query_models() -> Vec<QueryModel> {
        let cov = Covariance::from_variances(&[0.01, 0.01], 2, None).unwrap();
        let full = Covariance::from_matrix(
            &DMatrix::from_row_slice(2, 2, &[0.01, 0.004, 0.004, 0.02]),
            2,
            None,
        )
        .unwrap();
        vec![
            QueryModel::Point,
            QueryModel::Distribution(cov.clone()),
            QueryModel::Distribution(full.clone()),
            QueryModel::Unscented(SigmaOffsets::new(&cov, 2, 1.0).unwrap()),
            QueryModel::Unscented(SigmaOffsets::new(&full, 2, 2.0).unwrap()),
        ]
    }

    /// Central finite differences of `obj.values` at `x`, step `h`.
    pub(crate) fn finite_difference(obj: &dyn Objective, x: &[f64], h: f64) -> Vec<f64> {
        (0..x.len())
            .map(|q| {
                let mut a = x.to_vec();
                let mut b = x.to_vec();
                a[q] += h;
                b[q] -= h;
                let m = DMatrix::from_row_slice(2, x.len(), &[a, b].concat());
                let v = obj.values(&m).unwrap();
                (v[0] - v[1]) / (2.0 * h)
            })
            .collect()
    }

    fn check_gradient(obj: &dyn Objective, x: &[f64]) -> std::result::Result<(), TestCaseError> {
        let mut g = vec![0.0; x.len()];
        let v = obj.value_and_gradient(x, &mut g).unwrap();
        let batched = obj.values(&DMatrix::from_row_slice(1, x.len(), x)).unwrap()[0];
        prop_assert!(
            (v - batched).abs() < 1e-9 * (1.0 + v.abs()),
            "{v} vs {batched}"
        );
        let fd = finite_difference(obj, x, 1e-6);
        for q in 0..x.len() {
            let scale = 1.0 + g[q].abs();
            prop_assert!(
                (g[q] - fd[q]).abs() < 1e-4 * scale,
                "component {q}: analytic {} fd {}",
                g[q],
                fd[q]
            );
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn ducb_gradient_matches_finite_differences_for_every_query_model(
            seed in 0u64..1000,
            n in 1usize..25,
            x0 in 0.0f64..1.0,
            x1 in 0.0f64..1.0,
            from0 in 0.0f64..1.0,
            from1 in 0.0f64..1.0,
        ) {
            let post = random_posterior(seed, n, seed % 2 == 0);
            for query in query_models() {
                let acq = Acquisition::new(&post, Lcb { kappa: 10.0 }, query)
                    .unwrap()
                    .with_distance(&[from0, from1], 1.0)
                    .unwrap();
                check_gradient(&acq, &[x0, x1])?;
            }
        }

        #[test]
        fn variance_and_expected_improvement_gradients_match_finite_differences(
            seed in 0u64..1000,
            n in 1usize..25,
            x0 in 0.0f64..1.0,
            x1 in 0.0f64..1.0,
            incumbent in 1.5f64..4.5,
        ) {
            let post = random_posterior(seed, n, seed % 2 == 1);
            for query in query_models() {
                let es = Acquisition::new(&post, Variance, query.clone()).unwrap();
                check_gradient(&es, &[x0, x1])?;
                let ei = ExpectedImprovement { incumbent, xi: 0.01 };
                let ei = Acquisition::new(&post, ei, query).unwrap();
                check_gradient(&ei, &[x0, x1])?;
            }
        }

        #[test]
        fn point_acquisition_partials_match_finite_differences(
            mean in -3.0f64..3.0,
            variance in 0.01f64..4.0,
            incumbent in -3.0f64..3.0,
        ) {
            let acqs: Vec<Box<dyn PointAcquisition>> = vec![
                Box::new(Lcb { kappa: 2.5 }),
                Box::new(Variance),
                Box::new(ExpectedImprovement { incumbent, xi: 0.1 }),
            ];
            let h = 1e-6;
            for a in acqs {
                let p = a.evaluate(mean, variance);
                let dm = (a.value(mean + h, variance) - a.value(mean - h, variance)) / (2.0 * h);
                let dv = (a.value(mean, variance + h) - a.value(mean, variance - h)) / (2.0 * h);
                prop_assert!((p.d_mean - dm).abs() < 1e-6, "{a:?}: {} vs {dm}", p.d_mean);
                prop_assert!((p.d_variance - dv).abs() < 1e-5, "{a:?}: {} vs {dv}", p.d_variance);
            }
        }
    }

    /// A smooth target-dependent test model, correlated, with `Σ_q = Σ_e + 0.001 I`.
    fn growing(a: f64, b: f64) -> Growing {
        Growing {
            a,
            b,
            c: 0.0,
            e: 0.001,
            r: 0.3,
            s: 0.8,
        }
    }

    /// The same covariance everywhere, without declaring itself constant.
    #[derive(Debug)]
    struct Undeclared(DMatrix<f64>);

    impl crate::arrival::ArrivalCovariance for Undeclared {
        fn dim(&self) -> usize {
            2
        }
        fn arrival_covariance(&self, _: &[f64], _: &DMatrix<f64>, _: &[f64]) -> DMatrix<f64> {
            self.0.clone()
        }
    }

    fn reference_grid() -> DMatrix<f64> {
        DMatrix::from_fn(64, 2, |k, q| {
            let i = if q == 0 { k % 8 } else { k / 8 };
            (i as f64 + 0.5) / 8.0
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        #[test]
        fn gradients_with_an_arrival_model_and_the_information_term_match_finite_differences(
            seed in 0u64..1000,
            n in 1usize..20,
            x0 in 0.05f64..0.95,
            x1 in 0.05f64..0.95,
            from0 in 0.0f64..1.0,
            from1 in 0.0f64..1.0,
            b in 0.0f64..0.02,
        ) {
            let post = random_posterior(seed, n, seed % 2 == 0);
            let model = growing(0.0005, b);
            let from = [from0, from1];
            let from_cov = DMatrix::from_diagonal_element(2, 2, 0.001);
            let arrival = ArrivalQuery::new(&model, &from, &from_cov).unwrap();
            let reference = reference_grid();
            for query in query_models() {
                for info in [false, true] {
                    let mut acq = Acquisition::new(&post, Lcb { kappa: 4.0 }, query.clone())
                        .unwrap()
                        .with_distance(&from, 0.5)
                        .unwrap()
                        .with_arrival(arrival)
                        .unwrap();
                    if info {
                        acq = acq.with_information(&reference).unwrap();
                    }
                    check_gradient(&acq, &[x0, x1])?;
                    let mut es = Acquisition::new(&post, Variance, query.clone())
                        .unwrap()
                        .with_arrival(arrival)
                        .unwrap();
                    if info {
                        es = es.with_information(&reference).unwrap();
                    }
                    check_gradient(&es, &[x0, x1])?;
                }
            }
        }
    }

    #[test]
    fn an_arrival_model_that_is_constant_gives_the_plain_acquisition() {
        let post = random_posterior(11, 20, true);
        let cov = DMatrix::from_row_slice(2, 2, &[0.01, 0.002, 0.002, 0.015]);
        let model = Undeclared(cov.clone());
        let from = [0.2, 0.3];
        let zero = DMatrix::zeros(2, 2);
        let arrival = ArrivalQuery::new(&model, &from, &zero).unwrap();
        let c = Covariance::from_matrix(&cov, 2, None).unwrap();
        let points = reference_grid();
        for query in [
            QueryModel::Distribution(c.clone()),
            QueryModel::Unscented(SigmaOffsets::new(&c, 2, 1.0).unwrap()),
        ] {
            let plain = Acquisition::new(&post, Lcb { kappa: 3.0 }, query.clone())
                .unwrap()
                .with_distance(&from, 1.0)
                .unwrap();
            let aware = plain.clone().with_arrival(arrival).unwrap();
            assert!(aware.is_target_dependent() && !plain.is_target_dependent());
            let (a, b) = (
                plain.values(&points).unwrap(),
                aware.values(&points).unwrap(),
            );
            for j in 0..a.len() {
                assert!(
                    (a[j] - b[j]).abs() <= 1e-12 * (1.0 + a[j].abs()),
                    "{j}: {} {}",
                    a[j],
                    b[j]
                );
            }
            let (mut ga, mut gb) = ([0.0; 2], [0.0; 2]);
            let va = plain.value_and_gradient(&[0.4, 0.6], &mut ga).unwrap();
            let vb = aware.value_and_gradient(&[0.4, 0.6], &mut gb).unwrap();
            assert_eq!(
                (va, ga),
                (vb, gb),
                "a flat model adds no covariance gradient"
            );
        }
    }

    #[test]
    fn the_information_term_reads_the_reduction_of_the_stored_input() {
        // ES with the information term is σf² ρ(x), ρ of the observation stored with Σ_e(x).
        let post = random_posterior(5, 12, true);
        let model = growing(0.002, 0.01);
        let from = [0.5, 0.5];
        let zero = DMatrix::zeros(2, 2);
        let arrival = ArrivalQuery::new(&model, &from, &zero).unwrap();
        let c = Covariance::from_variances(&[0.01, 0.01], 2, None).unwrap();
        let reference = reference_grid();
        let es = Acquisition::new(&post, Variance, QueryModel::Distribution(c))
            .unwrap()
            .with_arrival(arrival)
            .unwrap()
            .with_information(&reference)
            .unwrap();
        let vr = VarianceReduction::new(&post, &reference).unwrap();
        for x in [[0.1, 0.9], [0.5, 0.5], [0.8, 0.2]] {
            let u = GaussianInput::new(
                &nalgebra::DVector::from_column_slice(&x),
                &model.arrival_covariance(&from, &zero, &x),
            )
            .unwrap();
            let r = vr
                .reductions(&Inputs::from_gaussians(&[u]).unwrap())
                .unwrap()[0];
            let sf2 = post.gp().kernel().variance();
            let v = es.value(&x).unwrap();
            assert!(
                (v - sf2 * r.ratio).abs() < 1e-12,
                "{v} vs {}",
                sf2 * r.ratio
            );
        }
    }

    #[test]
    fn expected_improvement_matches_numerical_integration() {
        // E[max(y* - ξ - f, 0)], f ~ N(m, s²), by the trapezoid rule on ±12 s with 200k
        // panels: error far below 1e-9.
        for &(m, s, best) in &[(0.0, 1.0, 0.5), (2.0, 0.3, 1.0), (-1.0, 2.0, -4.0)] {
            let xi = 0.05;
            let ei = ExpectedImprovement {
                incumbent: best,
                xi,
            }
            .value(m, s * s);
            let panels = 200_000;
            let (lo, hi) = (m - 12.0 * s, m + 12.0 * s);
            let h = (hi - lo) / panels as f64;
            let g = |f: f64| (best - xi - f).max(0.0) * normal_pdf((f - m) / s) / s;
            let mut integral = 0.5 * (g(lo) + g(hi));
            for i in 1..panels {
                integral += g(lo + i as f64 * h);
            }
            integral *= h;
            assert!((ei - integral).abs() < 1e-9, "{ei} vs {integral}");
        }
    }

    #[test]
    fn normal_cdf_matches_known_values_in_both_tails() {
        // Reference values from the closed forms Φ(0) = ½ and tabulated Φ(-1.96), Φ(-8).
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-16);
        assert!((normal_cdf(-1.959963984540054) - 0.025).abs() < 1e-15);
        assert!((normal_cdf(1.959963984540054) - 0.975).abs() < 1e-15);
        let tail = 6.220960574271785e-16; // Φ(-8)
        assert!((normal_cdf(-8.0) / tail - 1.0).abs() < 1e-12);
    }

    #[test]
    fn unscented_acquisition_equals_the_weighted_sum_over_sigma_points() {
        // Independent reference: evaluate the point GP at each public sigma point.
        let post = random_posterior(3, 15, false);
        let cov = DMatrix::from_row_slice(2, 2, &[0.01, 0.003, 0.003, 0.02]);
        let offsets =
            SigmaOffsets::new(&Covariance::from_matrix(&cov, 2, None).unwrap(), 2, 1.0).unwrap();
        let acq = Acquisition::new(&post, Lcb { kappa: 3.0 }, QueryModel::Unscented(offsets))
            .unwrap()
            .with_distance(&[0.1, 0.9], 0.7)
            .unwrap();
        let x = [0.4, 0.35];
        let (points, weights) = sigma_points(&x, &cov, 1.0).unwrap();
        let p = post
            .predict(&Inputs::from_points(&points).unwrap())
            .unwrap();
        let mut expected = 0.0;
        for i in 0..points.nrows() {
            expected += weights[i] * (-p.mean[i] + 3.0 * p.latent_variance[i].sqrt());
        }
        expected -= 0.7 * ((0.4f64 - 0.1).powi(2) + (0.35f64 - 0.9).powi(2)).sqrt();
        assert!((acq.value(&x).unwrap() - expected).abs() < 1e-12);
    }
}
