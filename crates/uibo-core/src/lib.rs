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
//! let p = posterior.predict(&at, false)?;
//! assert!(p.mean[0] < 3.0 && p.latent_variance[0] < 1.0);
//! # Ok::<(), uibo_core::Error>(())
//! ```

pub mod acq_optim;
pub mod acquisition;
pub mod error;
pub mod gp;
pub mod input;
pub mod kernel;
pub mod learn;
mod linalg;
pub mod optim;
pub mod planner;
pub mod safety;
mod special;
pub mod unscented;

pub use acq_optim::{
    AcqOptimOptions, AcqOptimum, CandidateSet, candidates, maximize, refine_from_scan, scan_points,
};
pub use acquisition::{
    Acquisition, Distance, ExpectedImprovement, GradientPrediction, Lcb, Objective, Partials,
    PointAcquisition, QueryModel, Variance, normal_cdf, normal_pdf, predict_with_gradients,
};
pub use error::{Error, Result};
pub use gp::{
    FittedGp, Gp, GpParams, LogLikelihood, MeanPolicy, PointPrediction, Prediction, QueryCache,
};
pub use input::{CovRef, Covariance, GaussianInput, InputRef, Inputs};
pub use kernel::{Diagonal, ExpectedKernel, ExpectedKernelGradient, Kernel, SquaredExponential};
pub use learn::{LearnOptions, LearnReport, Learner};
pub use linalg::JITTER_SCHEDULE;
pub use planner::{AcquisitionKind, Method, Planner, PlannerConfig, RelearnPolicy, Suggestion};
pub use safety::{PathRisk, SafeObjective, SafetyMode, SafetyOptions};
pub use unscented::{DEFAULT_UNSCENTED_K, SigmaOffsets, sigma_points};
