//! The ask/tell planner (docs/method.md §4): it owns a GP and an acquisition, suggests where to go
//! next and takes observations back. No I/O, no global state, an explicit seed, `Send + Sync`,
//! so a robot stack can embed it directly.
//!
//! * [`Method`] chooses the model: `bo` (point GP on the input means, point queries), `ubo`
//!   (point GP, unscented average over the query distribution) or `uibo` (GP on Gaussian inputs,
//!   queried with the distribution `N(x, Σ_x)`).
//! * [`AcquisitionKind`] chooses what is maximised: `ducb` (`-m + κ sqrt(v) - γ d(x̂, x)`), `es`
//!   (the (expected) variance), `ucb` (`-m + κ sqrt(v)`, i.e. LCB on the cost) or `ei`
//!   (expected improvement over the lowest predicted cost at the observations).
//! * [`RelearnPolicy`] and [`PlannerConfig::learn`] choose whether and when the
//!   hyperparameters are re-estimated.
//!
//! As with [`GpParams`](crate::GpParams) → [`Gp`], the settings are plain data until
//! [`PlannerConfig::check`] validates every field once into a [`CheckedPlannerConfig`]
//! (an invalid value is refused there, by name, not at the first suggest or relearn);
//! [`Planner::new`] does that check, [`Planner::from_checked`] starts from a checked one.
//!
//! ```
//! use uibo_core::{Gp, GpParams, Planner, PlannerConfig, SquaredExponential};
//!
//! // The robot's world (unknown to the planner): vibration over the unit square.
//! let vibration = |x: &[f64]| 3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos();
//! let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0)?, 0.1)
//!     .with_mean(3.0)
//!     .check()?;
//! let config = PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)])
//!     .with_method_name("uibo")?
//!     .with_acquisition_name("ducb")?;
//! let mut planner = Planner::new(config)?;
//!
//! let mut estimate = vec![0.5, 0.5]; // from localisation
//! let localisation_variance = 0.07 * 0.07;
//! for _ in 0..10 {
//!     let target = planner.suggest(&estimate)?.target;
//!     // ... drive to `target`; localisation then reports where we think we are ...
//!     estimate = target.clone();
//!     let felt = vibration(&target);
//!     let cov = nalgebra::DMatrix::from_diagonal_element(2, 2, localisation_variance);
//!     planner.observe_with_covariance(&estimate, &cov, felt)?;
//! }
//! assert_eq!(planner.len(), 10);
//! assert!(planner.posterior().is_some());
//! # Ok::<(), uibo_core::Error>(())
//! ```

use std::fmt;
use std::str::FromStr;
use std::sync::Mutex;

use nalgebra::DMatrix;

use crate::acq_optim::{
    AcqOptimOptions, AcqOptimum, candidates, check_bounds, refine_from_scan, scan_points,
};
use crate::acquisition::{
    Acquisition, ExpectedImprovement, Lcb, Objective, Partials, PointAcquisition, QueryModel,
    Variance,
};
use crate::arrival::{ArrivalModel, ArrivalQuery};
use crate::error::{Error, Result, check_dim, check_finite, check_nonnegative};
use crate::gp::{Gp, QueryCache};
use crate::input::{Covariance, GaussianInput, Inputs};
use crate::kernel::ExpectedKernelGradient;
use crate::learn::{LearnOptions, LearnReport};
use crate::safety::{PathCovariances, SafetyOptions};
use crate::sparse::{DEFAULT_SPACING, DEFAULT_TRUNCATION, InducingGrid, InputModel, SparseGp};
use crate::surrogate::{Model, Surrogate};
use crate::unscented::{DEFAULT_UNSCENTED_K, SigmaOffsets};

/// Which model and query the planner uses (the paper's BO, UBO and UIBO).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Standard BO: the GP sees the input means as points; point queries.
    Bo,
    /// Unscented BO (Nogueira et al. 2016): point GP, acquisition averaged over the sigma points
    /// of the query distribution.
    Ubo,
    /// Uncertain-input BO: the GP sees Gaussian inputs and is queried with `N(x, Σ_x)`.
    #[default]
    Uibo,
}

/// Parses `"bo"`, `"ubo"` or `"uibo"`; anything else is [`Error::UnknownName`] listing them.
impl FromStr for Method {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "bo" => Ok(Method::Bo),
            "ubo" => Ok(Method::Ubo),
            "uibo" => Ok(Method::Uibo),
            other => Err(Error::UnknownName {
                what: "method".into(),
                got: other.into(),
                expected: "bo, ubo, uibo".into(),
            }),
        }
    }
}

/// Writes the name [`FromStr`] accepts: `bo`, `ubo` or `uibo`.
impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Bo => "bo",
            Method::Ubo => "ubo",
            Method::Uibo => "uibo",
        })
    }
}

/// Which acquisition the planner maximises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AcquisitionKind {
    /// `-m + κ sqrt(v) - γ ‖x - x̂‖`, the paper's distance-penalised UCB.
    #[default]
    Ducb,
    /// The (expected) variance, the paper's entropy-search baseline; no distance term.
    Es,
    /// `-m + κ sqrt(v)`: UCB on `-f`, i.e. the lower confidence bound of the cost.
    Ucb,
    /// Expected improvement (minimisation form) with margin `ξ`.
    Ei,
}

/// Parses `"ducb"`, `"es"`, `"ucb"` (alias `"lcb"`) or `"ei"`; anything else is
/// [`Error::UnknownName`] listing them.
impl FromStr for AcquisitionKind {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "ducb" => Ok(AcquisitionKind::Ducb),
            "es" => Ok(AcquisitionKind::Es),
            "ucb" | "lcb" => Ok(AcquisitionKind::Ucb),
            "ei" => Ok(AcquisitionKind::Ei),
            other => Err(Error::UnknownName {
                what: "acquisition".into(),
                got: other.into(),
                expected: "ducb, es, ucb, lcb, ei".into(),
            }),
        }
    }
}

/// Writes the canonical name [`FromStr`] accepts: `ducb`, `es`, `ucb` or `ei`.
impl fmt::Display for AcquisitionKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AcquisitionKind::Ducb => "ducb",
            AcquisitionKind::Es => "es",
            AcquisitionKind::Ucb => "ucb",
            AcquisitionKind::Ei => "ei",
        })
    }
}

/// When hyperparameters are relearnt automatically (they can always be relearnt on demand with
/// [`Planner::relearn`] when [`PlannerConfig::learn`] is set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RelearnPolicy {
    /// Only on demand.
    #[default]
    Never,
    /// After every `N ≥ 1` observations.
    Every(usize),
}

/// What the acquisition reads as the value of information at a target (docs/method.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Information {
    /// The posterior variance at the target's query, as in the paper.
    #[default]
    Variance,
    /// `σf² ρ(x)`: the relative reduction of the posterior variance over a reference set of
    /// [`PlannerConfig::reference_points`] points that an observation at `x`, stored with the
    /// input covariance it would have, would bring
    /// ([`VarianceReduction`](crate::information::VarianceReduction)).
    Reduction,
}

/// Parses `"variance"` or `"reduction"`; anything else is [`Error::UnknownName`] listing them.
impl FromStr for Information {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        match name {
            "variance" => Ok(Information::Variance),
            "reduction" => Ok(Information::Reduction),
            other => Err(Error::UnknownName {
                what: "information".into(),
                got: other.into(),
                expected: "variance, reduction".into(),
            }),
        }
    }
}

/// Writes the name [`FromStr`] accepts: `variance` or `reduction`.
impl fmt::Display for Information {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Information::Variance => "variance",
            Information::Reduction => "reduction",
        })
    }
}

/// The planner's settings, unchecked: [`PlannerConfig::new`] gives the paper's defaults
/// (UIBO-DUCB, `κ = 10`, `γ = 1`, `Σ_x = 0.1² I`, fixed hyperparameters), the `with_*` methods
/// and the public fields change them, and [`PlannerConfig::check`] (which [`Planner::new`]
/// calls) validates every field once, into a [`CheckedPlannerConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig<K> {
    /// The GP prior, with the initial (or fixed) hyperparameters.
    pub gp: Gp<K>,
    /// The box `(lower, upper)` per coordinate that targets lie in.
    pub bounds: Vec<(f64, f64)>,
    /// BO, UBO or UIBO.
    pub method: Method,
    /// The acquisition.
    pub acquisition: AcquisitionKind,
    /// Exploration weight `κ ≥ 0` (DUCB, UCB).
    pub kappa: f64,
    /// Distance weight `γ ≥ 0` (DUCB).
    pub gamma: f64,
    /// EI margin `ξ ≥ 0`.
    pub xi: f64,
    /// The query distribution covariance `Σ_x` (`D × D`, PSD) for UBO and UIBO.
    pub query_covariance: DMatrix<f64>,
    /// The localisation on arrival (beyond the paper, docs/method.md §9): `None` queries
    /// every target with `Σ_x`. A model whose [`constant`](crate::arrival::ArrivalCovariance::constant)
    /// is `Some(Σ)` replaces `Σ_x` by `Σ` at [`PlannerConfig::check`] and keeps the paper's
    /// fixed-query path; any other model gives each target `x` the query covariance
    /// `Σ_q(x)` (UBO, UIBO, and the end of the safety path under UIBO) and, with
    /// [`Information::Reduction`], the stored input covariance `Σ_e(x)`.
    pub arrival: Option<ArrivalModel>,
    /// The value of information the acquisition reads (DUCB, ES, UCB and EI alike).
    pub information: Information,
    /// The size `G` of the reference set of [`Information::Reduction`]: a shifted Halton set
    /// over the box (its own seed stream), 256 by default.
    pub reference_points: usize,
    /// Unscented scaling `k` (`D + k > 0`) for UBO.
    pub unscented_k: f64,
    /// `None`: hyperparameters fixed. `Some`: how [`Planner::relearn`] learns them (its seed is
    /// replaced by one derived from [`PlannerConfig::seed`]).
    pub learn: Option<LearnOptions>,
    /// When to relearn automatically.
    pub relearn: RelearnPolicy,
    /// The acquisition optimiser (its seed is replaced by [`PlannerConfig::seed`]).
    pub optimiser: AcqOptimOptions,
    /// Path-aware safety, off when `None`.
    pub safety: Option<SafetyOptions>,
    /// The master seed: the candidate shift uses `seed`, relearn number `r` uses `seed + 1 + r`.
    pub seed: u64,
    /// A cheaper refinement budget for large posteriors.
    pub large_posterior: LargePosterior,
    /// When to move from the exact GP to the sparse GP (`None`: never). On by default, above
    /// 10,000 observations.
    pub sparse: Option<SparseSwitch>,
}

/// When and how the planner replaces its exact GP by the sparse GP over Gaussian inputs
/// ([`SparseGp`], docs/method.md §10): once it holds more than `above` observations, the
/// planner builds a sparse GP with the current hyperparameters and effective prior mean on a
/// regular grid over the planner's box ([`InducingGrid::covering_at_most`]), adds every
/// observation to it, and from then on adds each new one in `O(W²)`. A relearn on the sparse GP
/// maximises its bound and then rebuilds the grid for the learnt lengthscales.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseSwitch {
    /// The planner is sparse with more than this many observations (`≥ 1`).
    pub above: usize,
    /// Grid spacing in lengthscales ([`InducingGrid::covering`]), `> 0`.
    pub spacing: f64,
    /// The most inducing points `M` (`≥ 1`): a finer covering grid is coarsened to fit. Each
    /// posterior refresh (once per observation, at the next suggest) costs `O(M³)`.
    pub max_inducing: usize,
    /// The truncation tolerance `τ ∈ [0, 1)` of the local terms.
    pub truncation: f64,
    /// Which uncertain-input model the sparse GP approximates.
    pub input_model: InputModel,
}

impl Default for SparseSwitch {
    /// Above 10,000 observations; every 0.6 lengthscales, at most 2,048 inducing points;
    /// `τ = 1e-8`; the expected-kernel model (the exact GP's).
    fn default() -> Self {
        SparseSwitch {
            above: 10_000,
            spacing: DEFAULT_SPACING,
            max_inducing: 2048,
            truncation: DEFAULT_TRUNCATION,
            input_model: InputModel::ExpectedKernel,
        }
    }
}

impl SparseSwitch {
    /// Errors naming the field: `above ≥ 1`, `spacing > 0` and finite, `max_inducing ≥ 1`,
    /// `truncation ∈ [0, 1)`.
    pub fn check(&self) -> Result<()> {
        if self.above == 0 {
            return Err(Error::Invalid {
                what: "sparse above".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        crate::error::check_positive("sparse spacing", None, self.spacing)?;
        if self.max_inducing == 0 {
            return Err(Error::Invalid {
                what: "sparse max_inducing".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        check_nonnegative("sparse truncation", self.truncation)?;
        if self.truncation >= 1.0 {
            return Err(Error::Invalid {
                what: "sparse truncation".into(),
                reason: format!("must be < 1, got {}", self.truncation),
            });
        }
        Ok(())
    }
}

/// With more than `above` observations each refinement evaluation reads an `n × n` Cholesky
/// factor, so the acquisition optimiser refines from fewer starts with fewer evaluations. The
/// scan itself is incremental (see [`QueryCache`]) and stays exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LargePosterior {
    /// Observation count above which the budget applies.
    pub above: usize,
    /// Refinement starts.
    pub starts: usize,
    /// Evaluations per start.
    pub max_evaluations: usize,
}

impl Default for LargePosterior {
    /// Above 500 observations: 2 starts of at most 15 evaluations.
    fn default() -> Self {
        LargePosterior {
            above: 500,
            starts: 2,
            max_evaluations: 15,
        }
    }
}

/// The candidate scan's cache: the candidate points and their posterior moments, extended
/// incrementally as observations arrive. Interior mutability keeps `suggest(&self)`.
#[derive(Debug, Default)]
struct ScanCache(Mutex<Option<(ScanKey, DMatrix<f64>, QueryCache)>>);

/// What the candidate set is a pure function of ([`candidates`]): comparing keys instead of
/// regenerating the candidates on every suggest saves ~7% of a paper-sim trial.
#[derive(Debug, Clone, PartialEq)]
struct ScanKey {
    bounds: Vec<(f64, f64)>,
    count: usize,
    set: crate::acq_optim::CandidateSet,
    seed: u64,
}

impl Clone for ScanCache {
    fn clone(&self) -> Self {
        ScanCache(Mutex::new(self.0.lock().ok().and_then(|g| g.clone())))
    }
}

impl<K: ExpectedKernelGradient> PlannerConfig<K> {
    /// The paper's defaults on the box `bounds`.
    pub fn new(gp: Gp<K>, bounds: Vec<(f64, f64)>) -> Self {
        let dim = gp.dim();
        PlannerConfig {
            gp,
            bounds,
            method: Method::Uibo,
            acquisition: AcquisitionKind::Ducb,
            kappa: 10.0,
            gamma: 1.0,
            xi: 0.01,
            query_covariance: DMatrix::from_diagonal_element(dim, dim, 0.01),
            arrival: None,
            information: Information::Variance,
            reference_points: 256,
            unscented_k: DEFAULT_UNSCENTED_K,
            learn: None,
            relearn: RelearnPolicy::Never,
            optimiser: AcqOptimOptions::default(),
            large_posterior: LargePosterior::default(),
            safety: None,
            seed: 0,
            sparse: Some(SparseSwitch::default()),
        }
    }

    /// Sets when the planner moves to the sparse GP (`None`: never).
    pub fn with_sparse(mut self, sparse: Option<SparseSwitch>) -> Self {
        self.sparse = sparse;
        self
    }

    /// Sets the method.
    pub fn with_method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }

    /// Sets the method by name (see [`Method`]'s [`FromStr`]).
    pub fn with_method_name(self, name: &str) -> Result<Self> {
        Ok(self.with_method(name.parse()?))
    }

    /// Sets the acquisition.
    pub fn with_acquisition(mut self, acquisition: AcquisitionKind) -> Self {
        self.acquisition = acquisition;
        self
    }

    /// Sets the acquisition by name (see [`AcquisitionKind`]'s [`FromStr`]).
    pub fn with_acquisition_name(self, name: &str) -> Result<Self> {
        Ok(self.with_acquisition(name.parse()?))
    }

    /// Sets `Σ_x = variance · I`.
    pub fn with_query_variance(mut self, variance: f64) -> Self {
        let dim = self.gp.dim();
        self.query_covariance = DMatrix::from_diagonal_element(dim, dim, variance);
        self
    }

    /// Sets `Σ_x = std² · I` from the query-distribution standard deviation `σ_x`.
    ///
    /// Unlike [`PlannerConfig::with_query_variance`], whose negative variance
    /// [`PlannerConfig::check`] refuses, this rejects a negative or non-finite `std` here
    /// (squaring would hide the sign). `std = 0` gives point queries.
    pub fn with_query_std(self, std: f64) -> Result<Self> {
        check_finite("query_std", None, std)?;
        if std < 0.0 {
            return Err(Error::OutOfRange {
                what: "query_std".into(),
                index: None,
                value: std,
                lower: 0.0,
                upper: f64::INFINITY,
            });
        }
        Ok(self.with_query_variance(std * std))
    }

    /// Learns hyperparameters with `options` under `policy`.
    pub fn with_learning(mut self, options: LearnOptions, policy: RelearnPolicy) -> Self {
        self.learn = Some(options);
        self.relearn = policy;
        self
    }

    /// Sets the arrival model (see [`PlannerConfig::arrival`]).
    pub fn with_arrival(mut self, model: ArrivalModel) -> Self {
        self.arrival = Some(model);
        self
    }

    /// Sets the information the acquisition reads.
    pub fn with_information(mut self, information: Information) -> Self {
        self.information = information;
        self
    }

    /// Turns on path-aware safety.
    pub fn with_safety(mut self, safety: SafetyOptions) -> Self {
        self.safety = Some(safety);
        self
    }

    /// Sets the master seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Validates every setting once, naming the offending field in the error:
    ///
    /// * `bounds`: one finite `(lower, upper)` with `lower ≤ upper` per dimension of the GP;
    /// * `kappa`, `gamma`, `xi`: finite and `≥ 0`;
    /// * `query_covariance`: `D × D`, finite, symmetric and positive semi-definite (replaced by
    ///   a constant arrival model's covariance, which is checked the same way);
    /// * `arrival`: the model's dimension is the GP's;
    /// * `reference_points`: at least one with [`Information::Reduction`];
    /// * `unscented_k`: finite with `D + k > 0` (checked for every method);
    /// * `learn`: bounds and mask for every hyperparameter, `0 < lower ≤ upper`, at least one
    ///   evaluation (what [`Gp::learn`] would refuse at the first relearn);
    /// * `relearn`: not `Every(0)`;
    /// * `optimiser`: at least one candidate, finite non-negative tolerances;
    /// * `safety`: see [`SafetyOptions::check`];
    /// * `sparse`: see [`SparseSwitch::check`], and the kernel must be the SE kernel
    ///   ([`Kernel::squared_exponential`](crate::kernel::Kernel::squared_exponential)).
    ///
    /// The method, acquisition, seed and `large_posterior` take any value.
    pub fn check(mut self) -> Result<CheckedPlannerConfig<K>> {
        let dim = self.gp.dim();
        if let Some(model) = &self.arrival {
            check_dim("arrival model dimension", dim, model.get().dim())?;
            if let Some(c) = model.get().constant() {
                self.query_covariance = c.clone();
            }
        }
        if self.information == Information::Reduction && self.reference_points == 0 {
            return Err(Error::Invalid {
                what: "reference_points".into(),
                reason: "must be ≥ 1 with information = reduction".into(),
            });
        }
        if dim == 0 {
            return Err(Error::Empty {
                what: "input dimension".into(),
            });
        }
        check_bounds(&self.bounds, dim)?;
        for (what, v) in [
            ("kappa", self.kappa),
            ("gamma", self.gamma),
            ("xi", self.xi),
        ] {
            check_nonnegative(what, v)?;
        }
        if self.optimiser.candidates == 0 {
            return Err(Error::Invalid {
                what: "optimiser candidates".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        if let RelearnPolicy::Every(0) = self.relearn {
            return Err(Error::Invalid {
                what: "relearn policy".into(),
                reason: "every 0 observations".into(),
            });
        }
        if let Some(s) = &self.safety {
            s.check()?;
        }
        if let Some(s) = &self.sparse {
            s.check()?;
            if self.gp.kernel().squared_exponential().is_none() {
                return Err(Error::Invalid {
                    what: "sparse".into(),
                    reason: "the sparse GP needs the squared-exponential kernel (set sparse to \
                             None for this kernel)"
                        .into(),
                });
            }
        }
        let cov = check_query_covariance(&self.query_covariance, dim)?;
        check_finite("unscented_k", None, self.unscented_k)?;
        if dim as f64 + self.unscented_k <= 0.0 {
            return Err(Error::OutOfRange {
                what: "unscented_k".into(),
                index: None,
                value: self.unscented_k,
                lower: -(dim as f64),
                upper: f64::INFINITY,
            });
        }
        if let Some(learn) = &self.learn {
            learn.check(&self.gp)?;
        }
        check_nonnegative(
            "optimiser local gradient_tolerance",
            self.optimiser.local.gradient_tolerance,
        )?;
        check_nonnegative(
            "optimiser local f_tolerance",
            self.optimiser.local.f_tolerance,
        )?;
        let query = match self.method {
            Method::Bo => QueryModel::Point,
            Method::Ubo => QueryModel::Unscented(SigmaOffsets::new(&cov, dim, self.unscented_k)?),
            Method::Uibo => QueryModel::Distribution(cov),
        };
        Ok(CheckedPlannerConfig {
            config: self,
            query,
        })
    }
}

/// The query covariance `Σ_x` checked as an input covariance, with the errors naming
/// `query_covariance`.
fn check_query_covariance(cov: &DMatrix<f64>, dim: usize) -> Result<Covariance> {
    check_dim("query_covariance rows", dim, cov.nrows())?;
    check_dim("query_covariance columns", dim, cov.ncols())?;
    Covariance::from_matrix(cov, dim, None).map_err(|e| match e {
        Error::NotFinite { what, index, value } => Error::NotFinite {
            what: format!("query_{what}"),
            index,
            value,
        },
        other => Error::Invalid {
            what: "query_covariance".into(),
            reason: other.to_string(),
        },
    })
}

/// A [`PlannerConfig`] whose every setting has been validated ([`PlannerConfig::check`]), with
/// the query model it implies. [`Planner::from_checked`] starts a planner from it without
/// further checks; [`CheckedPlannerConfig::into_config`] gives the settings back to change.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedPlannerConfig<K> {
    config: PlannerConfig<K>,
    query: QueryModel,
}

impl<K> CheckedPlannerConfig<K> {
    /// The validated settings.
    pub fn config(&self) -> &PlannerConfig<K> {
        &self.config
    }

    /// The settings, unchecked again (to change and [`PlannerConfig::check`] anew).
    pub fn into_config(self) -> PlannerConfig<K> {
        self.config
    }

    /// How targets become GP queries under the configured method: points (BO), the sigma
    /// points of `N(x, Σ_x)` (UBO) or the distribution itself (UIBO).
    pub fn query_model(&self) -> &QueryModel {
        &self.query
    }
}

/// What [`Planner::suggest`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Suggestion {
    /// Where to go next, inside the box.
    pub target: Vec<f64>,
    /// The acquisition `h` at the target (`NaN`-free; 0 before any observation).
    pub value: f64,
    /// With safety on: the path's risk `max_t (m + β sqrt(v))` to the target.
    pub risk: Option<f64>,
    /// `false` when safety is on and no candidate path was safe: the target is then the
    /// candidate with the smallest risk. Always `true` without safety.
    pub safe: bool,
}

/// The ask/tell planner (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct Planner<K> {
    config: PlannerConfig<K>,
    gp: Gp<K>,
    query: QueryModel,
    inputs: Inputs,
    targets: Vec<f64>,
    posterior: Option<Model<K>>,
    since_learn: usize,
    relearns: u64,
    scan: ScanCache,
}

impl<K: ExpectedKernelGradient> Planner<K> {
    /// Checks `config` ([`PlannerConfig::check`]) and starts with no observations.
    pub fn new(config: PlannerConfig<K>) -> Result<Self> {
        Ok(Planner::from_checked(config.check()?))
    }

    /// Starts with no observations from settings already checked.
    pub fn from_checked(config: CheckedPlannerConfig<K>) -> Self {
        let CheckedPlannerConfig { config, query } = config;
        Planner {
            gp: config.gp.clone(),
            inputs: Inputs {
                dim: config.gp.dim(),
                means: Vec::new(),
                covs: Vec::new(),
            },
            config,
            query,
            targets: Vec::new(),
            posterior: None,
            since_learn: 0,
            relearns: 0,
            scan: ScanCache::default(),
        }
    }

    /// The configuration (as checked).
    pub fn config(&self) -> &PlannerConfig<K> {
        &self.config
    }

    /// The current prior (hyperparameters as last learnt).
    pub fn gp(&self) -> &Gp<K> {
        &self.gp
    }

    /// The posterior the acquisition reads (on the input means for BO and UBO): the exact GP,
    /// or the sparse GP above [`PlannerConfig::sparse`]'s threshold; `None` before the first
    /// observation.
    pub fn posterior(&self) -> Option<&Model<K>> {
        self.posterior.as_ref()
    }

    /// The observations as given (with their covariances) and their values.
    pub fn observations(&self) -> (&Inputs, &[f64]) {
        (&self.inputs, &self.targets)
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Whether there are no observations yet.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// The input the method's GP sees for an observation.
    fn model_input(&self, input: &GaussianInput) -> Result<GaussianInput> {
        match self.config.method {
            Method::Uibo => Ok(input.clone()),
            Method::Bo | Method::Ubo => GaussianInput::point(input.mean()),
        }
    }

    fn model_inputs(&self) -> Inputs {
        match self.config.method {
            Method::Uibo => self.inputs.clone(),
            Method::Bo | Method::Ubo => self.inputs.to_points(),
        }
    }

    /// Adds an observation `value` at the deterministic location `mean`.
    pub fn observe(&mut self, mean: &[f64], value: f64) -> Result<()> {
        self.add(GaussianInput::point(mean)?, value)
    }

    /// Adds an observation `value` at the uncertain location `N(mean, covariance)`. BO and UBO
    /// keep only the mean.
    pub fn observe_with_covariance(
        &mut self,
        mean: &[f64],
        covariance: &DMatrix<f64>,
        value: f64,
    ) -> Result<()> {
        let input = GaussianInput::new(&nalgebra::DVector::from_column_slice(mean), covariance)?;
        self.add(input, value)
    }

    /// Updates the posterior in O(n²) (a full fit for the first observation; `O(W²)` once
    /// sparse), moves to the sparse GP when the count passes [`SparseSwitch::above`], then
    /// relearns if the policy says so. Nothing is stored if the observation is invalid.
    fn add(&mut self, input: GaussianInput, value: f64) -> Result<()> {
        check_dim("observation dimension", self.gp.dim(), input.dim())?;
        check_finite("observation", Some(self.len()), value)?;
        let model_input = self.model_input(&input)?;
        let switch = match (&self.posterior, &self.config.sparse) {
            (Some(Model::Exact(post)), Some(s)) if self.len() >= s.above => Some((*s, post.mean())),
            _ => None,
        };
        match (&mut self.posterior, switch) {
            (Some(_), Some((s, mean))) => {
                let mut inputs = self.model_inputs();
                inputs.push(&model_input)?;
                let mut targets = self.targets.clone();
                targets.push(value);
                let model = self.sparse_model(&s, &self.gp, mean, &inputs, &targets)?;
                self.posterior = Some(Model::Sparse(Box::new(model)));
            }
            (Some(post), None) => post.add(&model_input, value)?,
            (None, _) => {
                let mut first = Inputs::empty(self.gp.dim())?;
                first.push(&model_input)?;
                self.posterior = Some(Model::Exact(Box::new(self.gp.fit(&first, &[value])?)));
            }
        }
        self.inputs.push(&input)?;
        self.targets.push(value);
        self.since_learn += 1;
        if let RelearnPolicy::Every(n) = self.config.relearn
            && self.since_learn >= n
        {
            self.relearn()?;
        }
        Ok(())
    }

    /// Re-estimates the hyperparameters on all observations and refits. Returns `None` (and
    /// does nothing) when hyperparameters are fixed or there are no observations.
    pub fn relearn(&mut self) -> Result<Option<LearnReport>> {
        let Some(options) = &self.config.learn else {
            return Ok(None);
        };
        if self.is_empty() {
            return Ok(None);
        }
        let mut options = options.clone();
        options.seed = self.config.seed.wrapping_add(1).wrapping_add(self.relearns);
        let (posterior, report) = match (&self.posterior, &self.config.sparse) {
            (Some(Model::Sparse(sparse)), Some(switch)) => {
                let (learnt, report) = sparse.learn(&options)?;
                let gp = self.gp.with_log_params(&learnt.log_params())?;
                let rebuilt = self.sparse_model(
                    switch,
                    &gp,
                    learnt.mean(),
                    &self.model_inputs(),
                    &self.targets,
                )?;
                let model = if rebuilt.grid() == learnt.grid() {
                    learnt
                } else {
                    rebuilt
                };
                self.gp = gp;
                (Model::Sparse(Box::new(model)), report)
            }
            _ => {
                let (posterior, report) =
                    self.gp
                        .learn(&self.model_inputs(), &self.targets, &options)?;
                self.gp = posterior.gp().clone();
                (Model::Exact(Box::new(posterior)), report)
            }
        };
        self.posterior = Some(posterior);
        self.since_learn = 0;
        self.relearns += 1;
        Ok(Some(report))
    }

    /// The next target from the current location estimate (taken as `x̂_{t-1}`, the origin of
    /// the DUCB distance and of the safety path).
    pub fn suggest(&self, estimate: &[f64]) -> Result<Suggestion> {
        self.suggest_inner(estimate, None)
    }

    /// As [`Planner::suggest`], with the estimate's covariance `Σ_e`. Path-aware safety under
    /// UIBO reads it (path samples are `N(p_t, (1-t) Σ_e + t Σ_x)`), and so does an arrival
    /// model (the localisation on arrival depends on the localisation at the start).
    pub fn suggest_with_covariance(
        &self,
        estimate: &[f64],
        covariance: &DMatrix<f64>,
    ) -> Result<Suggestion> {
        Covariance::from_matrix(covariance, self.gp.dim(), None)?;
        self.suggest_inner(estimate, Some(covariance))
    }

    fn suggest_inner(
        &self,
        estimate: &[f64],
        estimate_cov: Option<&DMatrix<f64>>,
    ) -> Result<Suggestion> {
        let dim = self.gp.dim();
        let here = self.clamped_estimate(estimate)?;
        let Some(post) = &self.posterior else {
            // No data: observe where we are (the paper's first observation).
            return Ok(Suggestion {
                target: here,
                value: 0.0,
                risk: None,
                safe: true,
            });
        };
        let zero = DMatrix::zeros(dim, dim);
        let from_cov = estimate_cov.unwrap_or(&zero);
        let arrival = self.arrival_query(&here, from_cov)?;
        let acq = self.acquisition(post, &here, arrival)?;
        let mut options = AcqOptimOptions {
            seed: self.config.seed,
            ..self.config.optimiser.clone()
        };
        let large = self.config.large_posterior;
        if post.len() > large.above {
            options.starts = options.starts.min(large.starts);
            options.local.max_evaluations =
                options.local.max_evaluations.min(large.max_evaluations);
        }
        let Some(safety) = &self.config.safety else {
            let best = self.maximize_cached(&acq, post, &here, &options)?;
            return Ok(Suggestion {
                target: best.x,
                value: best.value,
                risk: None,
                safe: true,
            });
        };
        // Under UIBO the path samples are Gaussian, blending the estimate's covariance (zero if
        // not given) into the query distribution's (see the safety module).
        let path_covariances = match (self.config.method, arrival) {
            (Method::Uibo, Some(a)) => PathCovariances::Arrival(from_cov, a),
            (Method::Uibo, None) => PathCovariances::Fixed(from_cov, &self.config.query_covariance),
            _ => PathCovariances::Points,
        };
        safety.suggest(
            &acq,
            post,
            &here,
            path_covariances,
            &self.config.bounds,
            &options,
        )
    }

    /// The arrival model bound to the estimate, when it depends on the target (a constant one
    /// was folded into `Σ_x` by [`PlannerConfig::check`]).
    fn arrival_query<'m>(
        &'m self,
        here: &'m [f64],
        from_cov: &'m DMatrix<f64>,
    ) -> Result<Option<ArrivalQuery<'m>>> {
        match &self.config.arrival {
            Some(model) if model.get().constant().is_none() => {
                Ok(Some(ArrivalQuery::new(model.get(), here, from_cov)?))
            }
            _ => Ok(None),
        }
    }

    /// The reference set of [`Information::Reduction`]: a Halton set over the box on a seed
    /// stream of its own (the planner seed with its top bit flipped).
    fn reference_points(&self) -> Result<DMatrix<f64>> {
        candidates(
            &self.config.bounds,
            self.config.reference_points,
            crate::acq_optim::CandidateSet::Halton,
            self.config.seed ^ (1 << 63),
        )
    }

    /// The sparse GP of `switch` with `gp`'s hyperparameters and the prior mean `mean` on a grid
    /// over the box, holding `inputs` and `targets` (the method's model inputs).
    fn sparse_model(
        &self,
        switch: &SparseSwitch,
        gp: &Gp<K>,
        mean: f64,
        inputs: &Inputs,
        targets: &[f64],
    ) -> Result<SparseGp> {
        let kernel = gp
            .kernel()
            .squared_exponential()
            .ok_or_else(|| Error::Invalid {
                what: "sparse".into(),
                reason: "the sparse GP needs the squared-exponential kernel".into(),
            })?;
        let grid = InducingGrid::covering_at_most(
            &self.config.bounds,
            kernel.lengthscales(),
            switch.spacing,
            switch.max_inducing,
        )?;
        let mut model = SparseGp::on_grid(kernel, gp.noise_std(), mean, grid)?
            .with_truncation(switch.truncation)?
            .with_input_model(switch.input_model)?;
        model.add_all(inputs, targets)?;
        Ok(model)
    }

    /// EI's incumbent: the lowest posterior mean, under the method's query model, at the means
    /// of the observations.
    fn incumbent(&self, post: &Model<K>) -> Result<f64> {
        let mean = Acquisition::new(post, PosteriorMean, self.query.clone())?;
        let values = mean.values(&self.inputs.means())?;
        values
            .into_iter()
            .reduce(f64::min)
            .ok_or_else(|| Error::Empty {
                what: "observations".into(),
            })
    }

    /// The estimate checked (dimension, finite) and clamped into the box: the origin of the
    /// DUCB distance and of the safety path.
    fn clamped_estimate(&self, estimate: &[f64]) -> Result<Vec<f64>> {
        check_dim("estimate dimension", self.gp.dim(), estimate.len())?;
        for (q, &v) in estimate.iter().enumerate() {
            check_finite("estimate", Some(q), v)?;
        }
        Ok(estimate
            .iter()
            .zip(&self.config.bounds)
            .map(|(v, &(lo, hi))| v.clamp(lo, hi))
            .collect())
    }

    /// The acquisition `h` that [`Planner::suggest`] maximises from `here` (already clamped),
    /// with the target-dependent arrival covariances of `arrival` if any.
    fn acquisition<'a>(
        &self,
        post: &'a Model<K>,
        here: &[f64],
        arrival: Option<ArrivalQuery<'a>>,
    ) -> Result<Acquisition<'a, Model<K>, Chosen>> {
        let point = match self.config.acquisition {
            AcquisitionKind::Ducb | AcquisitionKind::Ucb => Chosen::Lcb(Lcb {
                kappa: self.config.kappa,
            }),
            AcquisitionKind::Es => Chosen::Variance(Variance),
            AcquisitionKind::Ei => Chosen::Ei(ExpectedImprovement {
                incumbent: self.incumbent(post)?,
                xi: self.config.xi,
            }),
        };
        let mut acq = Acquisition::new(post, point, self.query.clone())?;
        if self.config.acquisition == AcquisitionKind::Ducb {
            acq = acq.with_distance(here, self.config.gamma)?;
        }
        if let Some(a) = arrival {
            acq = acq.with_arrival(a)?;
        }
        if self.config.information == Information::Reduction {
            acq = acq.with_information(&self.reference_points()?)?;
        }
        Ok(acq)
    }

    /// [`crate::acq_optim::maximize`] with the candidate scan's posterior moments taken from
    /// the incremental [`QueryCache`] for the exact GP (same candidates, same values up to
    /// rounding, O(n q) per new observation instead of O(n² q)) or predicted directly by the
    /// sparse GP; the current estimate is scanned directly.
    fn maximize_cached(
        &self,
        acq: &Acquisition<'_, Model<K>, Chosen>,
        post: &Model<K>,
        here: &[f64],
        options: &AcqOptimOptions,
    ) -> Result<AcqOptimum> {
        let bounds = &self.config.bounds;
        if acq.is_target_dependent() {
            // The queries move with the estimate: nothing to keep between suggests.
            let scan = scan_points(bounds, &[here.to_vec()], options)?;
            let values = acq.values(&scan)?;
            return refine_from_scan(acq, bounds, &scan, &values, None, options);
        }
        let mut values = self.with_scan(
            options,
            |cand| acq.query_inputs(cand),
            |cand, cache| {
                let (mean, var) = cached_moments(cache, post)?;
                acq.values_from_moments(cand, &mean, &var)
            },
        )?;
        let scan = scan_points(bounds, &[here.to_vec()], options)?;
        let last = scan.nrows() - 1;
        values.push(acq.values(&scan.rows(last, 1).into_owned())?[0]);
        refine_from_scan(acq, bounds, &scan, &values, None, options)
    }

    /// Runs `f` on the candidate scan's points and cache for `options` (same bounds, count,
    /// set and seed: the same cache), creating them first if needed, with `queries` giving the
    /// GP queries of the candidates.
    fn with_scan<R>(
        &self,
        options: &AcqOptimOptions,
        queries: impl FnOnce(&DMatrix<f64>) -> Result<Inputs>,
        f: impl FnOnce(&DMatrix<f64>, &mut QueryCache) -> Result<R>,
    ) -> Result<R> {
        let bounds = &self.config.bounds;
        let key = ScanKey {
            bounds: bounds.clone(),
            count: options.candidates,
            set: options.candidate_set,
            seed: options.seed,
        };
        let mut guard = self.scan.0.lock().map_err(|_| Error::Numerical {
            what: "scan cache (poisoned lock)".into(),
        })?;
        if guard.as_ref().is_none_or(|(k, _, _)| *k != key) {
            let cand = candidates(
                bounds,
                options.candidates,
                options.candidate_set,
                options.seed,
            )?;
            let cache = QueryCache::new(queries(&cand)?);
            *guard = Some((key, cand, cache));
        }
        let Some((_, cand, cache)) = guard.as_mut() else {
            return Err(Error::Numerical {
                what: "scan cache".into(),
            });
        };
        f(cand, cache)
    }

    /// Brings the cache of [`Planner::suggest`]'s candidate scan up to date with every
    /// observation, so that the next suggestion pays only for the observations added after
    /// this call: `O(n q)` per new observation for `q` candidates (`O(n² q)` after the
    /// hyperparameters changed). A robot stack calls it while it drives, between
    /// observations; the suggestions are the same bits with or without it. Does nothing
    /// before the first observation, on the sparse GP (it predicts the candidates directly),
    /// or when the acquisition's queries move with the estimate (a target-dependent arrival
    /// model, information reduction).
    pub fn prepare(&self) -> Result<()> {
        let Some(post @ Model::Exact(exact)) = &self.posterior else {
            return Ok(());
        };
        let moving = self
            .config
            .arrival
            .as_ref()
            .is_some_and(|m| m.get().constant().is_none());
        if moving || self.config.information == Information::Reduction {
            return Ok(());
        }
        let options = AcqOptimOptions {
            seed: self.config.seed,
            ..self.config.optimiser.clone()
        };
        // The candidates' queries depend on the query model only, not on the point acquisition.
        let acq = Acquisition::new(post, Variance, self.query.clone())?;
        self.with_scan(
            &options,
            |cand| acq.query_inputs(cand),
            |_, cache| cache.update(exact),
        )
    }

    /// The acquisition `h(x)` that [`Planner::suggest`] maximises from the location estimate
    /// `estimate`, at the rows of `points` (`m × D`), e.g. to draw it on a map. An arrival
    /// model reads the estimate's covariance as zero (see
    /// [`Planner::acquisition_values_with_covariance`]).
    ///
    /// This is exactly the function the optimiser sees without safety: the method's query model
    /// (point, unscented average or expected over `N(x, Σ_x)`) applied to the chosen point
    /// acquisition, minus `γ ‖x - x̂‖` for DUCB (docs/method.md §4). With path-aware safety on,
    /// `suggest` maximises this `h` with the risk penalty or constraint added, which is not
    /// included here. Before any observation every value is 0 (as in [`Suggestion::value`]).
    ///
    /// Errors if `estimate` or the columns of `points` do not have the GP's dimension, or if
    /// `estimate` is not finite.
    pub fn acquisition_values(&self, estimate: &[f64], points: &DMatrix<f64>) -> Result<Vec<f64>> {
        let dim = self.gp.dim();
        self.acquisition_values_with_covariance(estimate, &DMatrix::zeros(dim, dim), points)
    }

    /// As [`Planner::acquisition_values`], from an estimate with covariance `covariance` (what
    /// [`Planner::suggest_with_covariance`] maximises).
    pub fn acquisition_values_with_covariance(
        &self,
        estimate: &[f64],
        covariance: &DMatrix<f64>,
        points: &DMatrix<f64>,
    ) -> Result<Vec<f64>> {
        let here = self.clamped_estimate(estimate)?;
        check_dim("target dimension", self.gp.dim(), points.ncols())?;
        Covariance::from_matrix(covariance, self.gp.dim(), None)?;
        let Some(post) = &self.posterior else {
            return Ok(vec![0.0; points.nrows()]);
        };
        let arrival = self.arrival_query(&here, covariance)?;
        self.acquisition(post, &here, arrival)?.values(points)
    }
}

/// The posterior and the acquisition on one fixed set of points (a map drawn at every step),
/// kept up to date as [`QueryCache`]s: with the exact GP each new observation costs `O(n q)`
/// instead of the `O(n² q)` of predicting afresh; [`Planner::map_values`] fills it. Its dot
/// products are vectorised partial sums ([`QueryCache::with_lane_sums`]), so the maps equal
/// the planner's own evaluations up to rounding.
#[derive(Debug, Clone)]
pub struct MapCache {
    points: DMatrix<f64>,
    posterior: QueryCache,
    /// The acquisition's queries at `points` and the query model they were made with.
    acquisition: Option<(QueryModel, QueryCache)>,
}

impl MapCache {
    /// A cache for the rows of `points` (`q × D`, finite).
    pub fn new(points: &DMatrix<f64>) -> Result<Self> {
        Ok(MapCache {
            points: points.clone(),
            posterior: QueryCache::with_lane_sums(Inputs::from_points(points)?),
            acquisition: None,
        })
    }

    /// The map's points.
    pub fn points(&self) -> &DMatrix<f64> {
        &self.points
    }
}

/// What [`Planner::map_values`] computes at a map's points.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapValues {
    /// The posterior mean at each point (empty when not asked for).
    pub mean: Vec<f64>,
    /// The latent posterior variance at each point (empty when not asked for).
    pub variance: Vec<f64>,
    /// [`Planner::acquisition_values`] at each point (empty when not asked for).
    pub acquisition: Vec<f64>,
}

/// Moments of `post` at the cached queries: incremental for the exact GP, predicted for the
/// sparse one.
fn cached_moments<K: ExpectedKernelGradient>(
    cache: &mut QueryCache,
    post: &Model<K>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    match post {
        Model::Exact(exact) => cache.moments(exact),
        Model::Sparse(sparse) => {
            let p = Surrogate::predict(sparse.as_ref(), cache.queries())?;
            Ok((
                p.mean.as_slice().to_vec(),
                p.latent_variance.as_slice().to_vec(),
            ))
        }
    }
}

impl<K: ExpectedKernelGradient> Planner<K> {
    /// The posterior mean and latent variance at the map's points (at points, `S* = 0`) when
    /// `posterior` is set, and [`Planner::acquisition_values`] from `estimate` when
    /// `acquisition` is set, from `map`'s caches (the same values up to rounding; an
    /// acquisition whose queries move with the estimate is evaluated directly). Before any
    /// observation the values are the prior mean and variance, and acquisition 0.
    ///
    /// Errors as [`Planner::acquisition_values`], or if the map's points do not have the
    /// GP's dimension.
    pub fn map_values(
        &self,
        estimate: &[f64],
        map: &mut MapCache,
        posterior: bool,
        acquisition: bool,
    ) -> Result<MapValues> {
        let dim = self.gp.dim();
        check_dim("map point dimension", dim, map.points.ncols())?;
        let here = self.clamped_estimate(estimate)?;
        let mut out = MapValues::default();
        let Some(post) = &self.posterior else {
            if posterior {
                let q = map.points.nrows();
                out.mean = vec![self.gp.mean(); q];
                out.variance = (0..q)
                    .map(|j| self.gp.prior_variance(map.posterior.queries().get(j)))
                    .collect();
            }
            if acquisition {
                out.acquisition = vec![0.0; map.points.nrows()];
            }
            return Ok(out);
        };
        if posterior {
            let (mean, variance) = cached_moments(&mut map.posterior, post)?;
            out.mean = mean;
            out.variance = variance;
        }
        if acquisition {
            let zero = DMatrix::zeros(dim, dim);
            let arrival = self.arrival_query(&here, &zero)?;
            let acq = self.acquisition(post, &here, arrival)?;
            out.acquisition = if acq.is_target_dependent() {
                acq.values(&map.points)?
            } else {
                // The queries depend on the query model only: rebuilt when it changes.
                let model = acq.query_model();
                if map.acquisition.as_ref().is_none_or(|(m, _)| m != model) {
                    let queries = acq.query_inputs(&map.points)?;
                    map.acquisition = Some((model.clone(), QueryCache::with_lane_sums(queries)));
                }
                let Some((_, cache)) = map.acquisition.as_mut() else {
                    return Err(Error::Numerical {
                        what: "map acquisition cache".into(),
                    });
                };
                let (mean, variance) = cached_moments(cache, post)?;
                acq.values_from_moments(&map.points, &mean, &variance)?
            };
        }
        Ok(out)
    }
}

/// `a(m, v) = m`, for the EI incumbent.
#[derive(Debug, Clone, Copy)]
struct PosteriorMean;

impl PointAcquisition for PosteriorMean {
    fn evaluate(&self, mean: f64, _variance: f64) -> Partials {
        Partials {
            value: mean,
            d_mean: 1.0,
            d_variance: 0.0,
        }
    }
}

/// The point acquisition chosen by value.
#[derive(Debug, Clone, Copy)]
enum Chosen {
    Lcb(Lcb),
    Variance(Variance),
    Ei(ExpectedImprovement),
}

impl PointAcquisition for Chosen {
    fn evaluate(&self, mean: f64, variance: f64) -> Partials {
        match self {
            Chosen::Lcb(a) => a.evaluate(mean, variance),
            Chosen::Variance(a) => a.evaluate(mean, variance),
            Chosen::Ei(a) => a.evaluate(mean, variance),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::{GpParams, SquaredExponential};

    #[test]
    fn query_std_sets_an_isotropic_covariance_and_rejects_a_negative_std() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .check()
            .unwrap();
        let config = PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)]);
        let set = config.clone().with_query_std(0.3).unwrap();
        assert_eq!(
            set.query_covariance,
            DMatrix::from_diagonal_element(2, 2, 0.3 * 0.3)
        );
        assert!(matches!(
            config.clone().with_query_std(-0.1),
            Err(Error::OutOfRange { .. })
        ));
        assert!(matches!(
            config.with_query_std(f64::NAN),
            Err(Error::NotFinite { .. })
        ));
    }

    #[test]
    fn acquisition_at_the_suggested_target_is_at_least_its_value_on_a_grid() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap();
        let bounds = vec![(0.0, 1.0), (0.0, 1.0)];
        let cov = DMatrix::from_diagonal_element(2, 2, 0.05 * 0.05);
        let f = |x: &[f64]| 3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos();
        for (method, acq) in [("uibo", "ducb"), ("bo", "ei"), ("ubo", "es")] {
            let config = PlannerConfig::new(gp.clone(), bounds.clone())
                .with_method_name(method)
                .unwrap()
                .with_acquisition_name(acq)
                .unwrap();
            let mut planner = Planner::new(config).unwrap();
            let estimate = vec![0.3, 0.6];
            let empty = planner
                .acquisition_values(&estimate, &DMatrix::zeros(3, 2))
                .unwrap();
            assert_eq!(empty, vec![0.0; 3], "no data: h = 0 like Suggestion::value");
            for x in [[0.1, 0.2], [0.8, 0.3], [0.5, 0.9], [0.3, 0.6]] {
                planner.observe_with_covariance(&x, &cov, f(&x)).unwrap();
            }
            let s = planner.suggest(&estimate).unwrap();
            let at_target = planner
                .acquisition_values(&estimate, &DMatrix::from_row_slice(1, 2, &s.target))
                .unwrap()[0];
            // The same function: the reported value is reproduced to rounding.
            assert!(
                (at_target - s.value).abs() <= 1e-9 * (1.0 + s.value.abs()),
                "{method}-{acq}: h(target) = {at_target}, suggestion says {}",
                s.value
            );
            // A 21 × 21 grid (441 points) is coarser than the optimiser's 1024-point scan plus
            // refinements, so no grid point beats the target beyond a small tolerance.
            let g = 21;
            let grid = DMatrix::from_fn(g * g, 2, |k, q| {
                let i = if q == 0 { k % g } else { k / g };
                i as f64 / (g - 1) as f64
            });
            let values = planner.acquisition_values(&estimate, &grid).unwrap();
            let best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let tol = 1e-6 * (1.0 + best.abs());
            assert!(
                at_target >= best - tol,
                "{method}-{acq}: grid maximum {best} exceeds h(target) = {at_target}"
            );
        }
    }

    /// `Σ(x) = (0.0004 + 0.01 |x - from|²) I + Σ_from / 2`: localisation degrading with the
    /// distance driven.
    fn degrading() -> crate::arrival::test_models::Growing {
        crate::arrival::test_models::Growing {
            c: 0.5,
            ..crate::arrival::test_models::Growing::isotropic(0.0004, 0.01)
        }
    }

    fn drive(planner: &mut Planner<SquaredExponential>, steps: usize) -> Vec<Suggestion> {
        let f = |x: &[f64]| 3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos();
        let cov = DMatrix::from_diagonal_element(2, 2, 0.03 * 0.03);
        let mut here = vec![0.3, 0.6];
        let mut out = Vec::new();
        for _ in 0..steps {
            let s = planner.suggest_with_covariance(&here, &cov).unwrap();
            planner
                .observe_with_covariance(&s.target, &cov, f(&s.target))
                .unwrap();
            here = s.target.clone();
            out.push(s);
        }
        out
    }

    /// `prepare` does the scan's catch-up ahead of `suggest` (the cache covers every
    /// observation afterwards) and changes no bit of any suggestion, for each method and
    /// acquisition, including after the hyperparameters change.
    #[test]
    fn prepare_catches_the_scan_up_and_leaves_suggestions_unchanged() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap();
        let f = |x: &[f64]| 3.0 + (6.0 * x[0]).sin() * (4.0 * x[1]).cos();
        let cov = DMatrix::from_diagonal_element(2, 2, 0.03 * 0.03);
        for (method, acq) in [
            ("uibo", "ducb"),
            ("bo", "ei"),
            ("ubo", "es"),
            ("uibo", "ucb"),
        ] {
            let config = PlannerConfig::new(gp.clone(), vec![(0.0, 1.0), (0.0, 1.0)])
                .with_method_name(method)
                .unwrap()
                .with_acquisition_name(acq)
                .unwrap()
                .with_learning(
                    crate::LearnOptions::for_gp(&gp).with_restarts(1, 3),
                    RelearnPolicy::Never,
                );
            let mut plain = Planner::new(config.clone()).unwrap();
            let mut prepared = Planner::new(config).unwrap();
            prepared.prepare().unwrap(); // no observation: nothing to do
            let rows = |p: &Planner<SquaredExponential>| {
                p.scan.0.lock().unwrap().as_ref().map(|(_, _, c)| c.rows())
            };
            let mut here = vec![0.3, 0.6];
            for step in 0..10 {
                let a = plain.suggest_with_covariance(&here, &cov).unwrap();
                let b = prepared.suggest_with_covariance(&here, &cov).unwrap();
                assert_eq!(a, b, "{method}-{acq} step {step}");
                // two observations per step (the second on the way), then prepare
                for x in [
                    a.target.clone(),
                    vec![0.5 * (a.target[0] + here[0]), here[1]],
                ] {
                    for p in [&mut plain, &mut prepared] {
                        p.observe_with_covariance(&x, &cov, f(&x)).unwrap();
                    }
                }
                if step == 5 {
                    // new hyperparameters: the cache is rebuilt by prepare
                    for p in [&mut plain, &mut prepared] {
                        p.relearn().unwrap();
                    }
                    assert_ne!(
                        plain.gp().kernel().lengthscales(),
                        gp.kernel().lengthscales()
                    );
                }
                prepared.prepare().unwrap();
                assert_eq!(rows(&prepared), Some(prepared.len()), "{method}-{acq}");
                assert!(
                    rows(&plain) < Some(plain.len()),
                    "suggest alone catches up later"
                );
                here = a.target;
            }
        }
    }

    #[test]
    fn a_constant_arrival_model_gives_the_same_bits_as_the_query_covariance() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap();
        let cov = DMatrix::from_row_slice(2, 2, &[0.004, 0.001, 0.001, 0.006]);
        for method in ["bo", "ubo", "uibo"] {
            let mut base = PlannerConfig::new(gp.clone(), vec![(0.0, 1.0), (0.0, 1.0)])
                .with_method_name(method)
                .unwrap();
            base.query_covariance = cov.clone();
            let mut with_model = PlannerConfig::new(gp.clone(), vec![(0.0, 1.0), (0.0, 1.0)])
                .with_method_name(method)
                .unwrap()
                .with_arrival(ArrivalModel::new(
                    crate::arrival::ConstantArrival::new(cov.clone()).unwrap(),
                ));
            with_model.safety = None;
            let a = drive(&mut Planner::new(base).unwrap(), 12);
            let b = drive(&mut Planner::new(with_model).unwrap(), 12);
            assert_eq!(a, b, "{method}");
        }
    }

    #[test]
    fn an_aware_planner_maximises_its_own_acquisition() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .with_mean(3.0)
            .check()
            .unwrap();
        let cov = DMatrix::from_diagonal_element(2, 2, 0.03 * 0.03);
        for (method, acq, info) in [
            ("uibo", "ducb", Information::Reduction),
            ("uibo", "es", Information::Reduction),
            ("uibo", "ducb", Information::Variance),
            ("ubo", "ducb", Information::Reduction),
            ("bo", "es", Information::Reduction),
        ] {
            let config = PlannerConfig::new(gp.clone(), vec![(0.0, 1.0), (0.0, 1.0)])
                .with_method_name(method)
                .unwrap()
                .with_acquisition_name(acq)
                .unwrap()
                .with_arrival(ArrivalModel::new(degrading()))
                .with_information(info);
            let mut planner = Planner::new(config).unwrap();
            drive(&mut planner, 6);
            let here = [0.7, 0.2];
            let s = planner.suggest_with_covariance(&here, &cov).unwrap();
            let values = |p: &DMatrix<f64>| {
                planner
                    .acquisition_values_with_covariance(&here, &cov, p)
                    .unwrap()
            };
            let at = values(&DMatrix::from_row_slice(1, 2, &s.target))[0];
            assert!(
                (at - s.value).abs() <= 1e-9 * (1.0 + at.abs()),
                "{method}-{acq}-{info}: {at} vs {}",
                s.value
            );
            let g = 21;
            let grid = DMatrix::from_fn(g * g, 2, |k, q| {
                let i = if q == 0 { k % g } else { k / g };
                i as f64 / (g - 1) as f64
            });
            let best = values(&grid).into_iter().fold(f64::NEG_INFINITY, f64::max);
            assert!(
                at >= best - 1e-6 * (1.0 + best.abs()),
                "{method}-{acq}-{info}: grid maximum {best} exceeds h(target) = {at}"
            );
        }
    }

    #[test]
    fn acquisition_values_rejects_points_of_the_wrong_dimension() {
        let gp = GpParams::new(SquaredExponential::isotropic(2, 0.2, 1.0).unwrap(), 0.1)
            .check()
            .unwrap();
        let planner = Planner::new(PlannerConfig::new(gp, vec![(0.0, 1.0), (0.0, 1.0)])).unwrap();
        assert!(matches!(
            planner.acquisition_values(&[0.5, 0.5], &DMatrix::zeros(4, 3)),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(
            planner
                .acquisition_values(&[0.5], &DMatrix::zeros(4, 2))
                .is_err()
        );
    }
}
