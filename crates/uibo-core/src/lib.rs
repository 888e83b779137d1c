//! # uibo-core
//!
//! Gaussian processes over Gaussian (uncertain) inputs, the acquisitions of Bayesian
//! optimisation under localisation uncertainty, and an ask/tell planner — the method of
//! Oliveira, Ott, Guizilini and Ramos, *Bayesian Optimisation for Safe Navigation under
//! Localisation Uncertainty* (ISRR 2017).
//!
//! No I/O, no global state, no printing; `f64` throughout; nalgebra types at the API.
//!
//! ```
//! use nalgebra::DMatrix;
//! use uibo_core::{GaussianInput, GpParams, Inputs, SquaredExponential};
//!
//! // Three observations whose locations are known only up to a Gaussian.
//! let mut inputs = Inputs::empty(2)?;
//! for (x, y) in [(0.1, 0.2), (0.5, 0.5), (0.8, 0.3)] {
//!     inputs.push(&GaussianInput::isotropic(&[x, y], 0.07 * 0.07)?)?;
//! }
//! let gp = GpParams::new(SquaredExponential::isotropic(2, 0.1, 1.0)?, 0.1).with_mean(3.0).check()?;
//! let posterior = gp.fit(&inputs, &[3.2, 2.5, 3.9])?;
//! let at = Inputs::from_points(&DMatrix::from_row_slice(1, 2, &[0.5, 0.5]))?;
//! let p = posterior.predict(&at)?;
//! assert!(p.mean[0] < 3.0 && p.latent_variance[0] < 1.0);
//! # Ok::<(), uibo_core::Error>(())
//! ```
//!
//! # Where things are
//!
//! The crate root re-exports the types a robot stack uses to build, feed and ask a planner or a
//! GP: the Gaussian inputs ([`GaussianInput`], [`Inputs`]), the kernel
//! ([`SquaredExponential`]), the GP in its three stages ([`GpParams`] → [`Gp`] →
//! [`FittedGp`], predicting a [`Prediction`]), learning ([`LearnOptions`], [`Learner`]), the
//! planner ([`PlannerConfig`] → [`Planner`], answering a [`Suggestion`], with
//! [`SafetyOptions`]) and the error type ([`Error`], [`Result`]).
//!
//! Everything else is public only at its module path, by topic:
//!
//! | module | holds |
//! |---|---|
//! | [`input`] | covariances ([`input::Covariance`]), borrowed views ([`input::InputRef`]) |
//! | [`kernel`] | the kernel traits ([`kernel::Kernel`], [`kernel::ExpectedKernel`], [`kernel::ExpectedKernelGradient`]), [`kernel::Diagonal`] |
//! | [`gp`] | [`gp::MeanPolicy`], the likelihood, gradient predictions, [`gp::QueryCache`], [`gp::JITTER_SCHEDULE`] |
//! | [`learn`] | [`learn::LearnReport`] |
//! | [`acquisition`] | point acquisitions, query models, [`acquisition::Acquisition`], the normal distribution |
//! | [`acq_optim`] | the candidate scan and the refinement ([`acq_optim::maximize`]) |
//! | [`planner`] | [`planner::Method`], [`planner::AcquisitionKind`], [`planner::RelearnPolicy`], [`planner::LargePosterior`], the checked settings ([`planner::CheckedPlannerConfig`]) |
//! | [`safety`] | [`safety::SafetyMode`], path risk |
//! | [`unscented`] | sigma points |
//! | [`arrival`] | arrival models ([`arrival::ArrivalCovariance`], [`arrival::ConstantArrival`]) |
//! | [`information`] | the variance-reduction information term ([`information::VarianceReduction`]) |
//! | [`sparse`] | the sparse GP over Gaussian inputs ([`sparse::SparseGp`]), its inducing grids |
//! | [`surrogate`] | the posterior interface of the acquisitions ([`surrogate::Surrogate`]), the planner's [`surrogate::Model`] |
//!
//! The rule: every item has exactly one public path, its module's, except the root set above,
//! which is also reachable at the root (and only there for [`Error`] and [`Result`]). Nothing
//! else is re-exported.

mod error;
mod linalg;
mod optim;
mod special;

pub mod acq_optim;
pub mod acquisition;
pub mod arrival;
pub mod gp;
pub mod information;
pub mod input;
pub mod kernel;
pub mod learn;
pub mod planner;
pub mod psi;
pub mod safety;
pub mod sparse;
pub mod surrogate;
pub mod unscented;

pub use error::{Error, Result};
pub use gp::{FittedGp, Gp, GpParams, Prediction};
pub use input::{GaussianInput, Inputs};
pub use kernel::SquaredExponential;
pub use learn::{LearnOptions, Learner};
pub use planner::{Planner, PlannerConfig, Suggestion};
pub use safety::SafetyOptions;
