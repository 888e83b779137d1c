//! One interface for every posterior the acquisitions, the safety check and the planner read
//! (docs/method.md §10): the exact GP ([`FittedGp`]), the sparse GP ([`SparseGp`]) and the
//! planner's [`Model`], which is one or the other.
//!
//! A [`Surrogate`] answers what an acquisition needs of a posterior at a query `q` (a point or
//! a distribution `N(u, Σ)`): the mean `m(q)` and latent variance `v(q)`, their gradients with
//! respect to the query mean `u`, the prior variance `k_p(q, q)`, the noise variance, and the
//! variance-reduction term of an observation it does not have yet ([`ReductionTerm`]).
//! [`crate::acquisition::Acquisition`], [`crate::safety::PathRisk`] and
//! [`crate::information::VarianceReduction`] are written once against it.

use std::fmt;
use std::sync::Arc;

use nalgebra::DMatrix;

use crate::error::Result;
use crate::gp::{FittedGp, GradientPrediction, Prediction};
use crate::information::{Reduction, VarianceReduction};
use crate::input::{GaussianInput, InputRef, Inputs};
use crate::kernel::ExpectedKernelGradient;
use crate::sparse::SparseGp;

/// The variance reduction over a fixed reference set that one more observation would bring
/// (docs/method.md §9), built by [`Surrogate::variance_reduction`] for its own posterior.
pub trait ReductionTerm: Send + Sync + fmt::Debug {
    /// The reduction for each hypothetical input (a row of `hypothetical`), in one batch.
    fn reductions(&self, hypothetical: &Inputs) -> Result<Vec<Reduction>>;

    /// The reduction at `u` and the gradient of its ratio `ρ` with respect to `u`'s mean (the
    /// covariance held), written into `grad` (length `D`).
    fn ratio_and_gradient(&self, u: InputRef<'_>, grad: &mut [f64]) -> Result<Reduction>;
}

/// A posterior over `f` that acquisitions can read (see the [module docs](self)).
pub trait Surrogate: Send + Sync + fmt::Debug {
    /// Input dimension `D`.
    fn dim(&self) -> usize;

    /// Number of observations `n`.
    fn len(&self) -> usize;

    /// Whether there are no observations.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The prior variance `k_p(q, q)` of a query under the model's diagonal convention (`sf²`
    /// at a point).
    fn prior_variance(&self, query: InputRef<'_>) -> f64;

    /// The observation noise variance `σn²`.
    fn noise_variance(&self) -> f64;

    /// Posterior mean and latent/noisy variance at each query.
    ///
    /// Errors if the queries' dimension is not the model's, or if a prediction is not finite.
    fn predict(&self, queries: &Inputs) -> Result<Prediction>;

    /// Posterior mean and latent variance at each query with their gradients with respect to
    /// the query mean (the covariance held).
    ///
    /// Errors as [`Surrogate::predict`].
    fn predict_with_gradients(&self, queries: &[InputRef<'_>]) -> Result<Vec<GradientPrediction>>;

    /// The variance-reduction term over the reference points, the rows of `reference`
    /// (`G × D`).
    ///
    /// Errors if `reference` is empty, of the wrong dimension or not finite, or if the model
    /// cannot compute the term.
    fn variance_reduction<'a>(
        &'a self,
        reference: &DMatrix<f64>,
    ) -> Result<Arc<dyn ReductionTerm + 'a>>;
}

impl<K: ExpectedKernelGradient> Surrogate for FittedGp<K> {
    fn dim(&self) -> usize {
        self.gp().dim()
    }

    fn len(&self) -> usize {
        FittedGp::len(self)
    }

    fn prior_variance(&self, query: InputRef<'_>) -> f64 {
        self.gp().prior_variance(query)
    }

    fn noise_variance(&self) -> f64 {
        let s = self.gp().noise_std();
        s * s
    }

    fn predict(&self, queries: &Inputs) -> Result<Prediction> {
        FittedGp::predict(self, queries)
    }

    fn predict_with_gradients(&self, queries: &[InputRef<'_>]) -> Result<Vec<GradientPrediction>> {
        FittedGp::predict_with_gradients(self, queries)
    }

    fn variance_reduction<'a>(
        &'a self,
        reference: &DMatrix<f64>,
    ) -> Result<Arc<dyn ReductionTerm + 'a>> {
        Ok(Arc::new(VarianceReduction::new(self, reference)?))
    }
}

/// The planner's posterior: the exact GP, or the sparse GP once the observations outgrow it
/// ([`crate::planner::SparseSwitch`]).
#[derive(Debug, Clone)]
pub enum Model<K> {
    /// The exact GP over Gaussian inputs.
    Exact(Box<FittedGp<K>>),
    /// The sparse GP over Gaussian inputs.
    Sparse(Box<SparseGp>),
}

impl<K: ExpectedKernelGradient> Model<K> {
    /// The exact GP, if this is one.
    pub fn exact(&self) -> Option<&FittedGp<K>> {
        match self {
            Model::Exact(m) => Some(m),
            Model::Sparse(_) => None,
        }
    }

    /// The sparse GP, if this is one.
    pub fn sparse(&self) -> Option<&SparseGp> {
        match self {
            Model::Exact(_) => None,
            Model::Sparse(m) => Some(m),
        }
    }

    /// The model as a [`Surrogate`].
    pub fn as_surrogate(&self) -> &dyn Surrogate {
        match self {
            Model::Exact(m) => m.as_ref(),
            Model::Sparse(m) => m.as_ref(),
        }
    }

    /// The constant prior mean `m0` (the estimate under the exact GP's optimal-mean policy).
    pub fn mean(&self) -> f64 {
        match self {
            Model::Exact(m) => m.mean(),
            Model::Sparse(m) => m.mean(),
        }
    }

    /// The log-hyperparameters `(log l_1 … log l_D, log sf, log σn)` for the SE kernel (the
    /// kernel's log-parameters, then `log σn`).
    pub fn log_params(&self) -> Vec<f64> {
        match self {
            Model::Exact(m) => m.gp().log_params(),
            Model::Sparse(m) => m.log_params(),
        }
    }

    /// Adds one observation: `O(n²)` for the exact GP, `O(W²)` for the sparse one.
    pub fn add(&mut self, input: &GaussianInput, target: f64) -> Result<()> {
        match self {
            Model::Exact(m) => m.add(input, target),
            Model::Sparse(m) => m.add(input, target),
        }
    }
}

impl<K: ExpectedKernelGradient> Surrogate for Model<K> {
    fn dim(&self) -> usize {
        self.as_surrogate().dim()
    }

    fn len(&self) -> usize {
        self.as_surrogate().len()
    }

    fn prior_variance(&self, query: InputRef<'_>) -> f64 {
        self.as_surrogate().prior_variance(query)
    }

    fn noise_variance(&self) -> f64 {
        self.as_surrogate().noise_variance()
    }

    fn predict(&self, queries: &Inputs) -> Result<Prediction> {
        self.as_surrogate().predict(queries)
    }

    fn predict_with_gradients(&self, queries: &[InputRef<'_>]) -> Result<Vec<GradientPrediction>> {
        self.as_surrogate().predict_with_gradients(queries)
    }

    fn variance_reduction<'a>(
        &'a self,
        reference: &DMatrix<f64>,
    ) -> Result<Arc<dyn ReductionTerm + 'a>> {
        self.as_surrogate().variance_reduction(reference)
    }
}
