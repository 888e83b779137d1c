//! # uibo-sim
//!
//! The simulated world of the paper's experiments (Oliveira et al., ISRR 2017, §5.1; docs/method.md
//! §5–6): random RKHS terrains, a robot driving straight lines with execution noise, isotropic
//! or GPS-denied localisation, observations on arrival or along the path (optionally through a
//! simulated IMU and the field vibration estimator), trials with common random numbers, and the
//! paper's metrics. Depends on `uibo-core` only; no I/O.
//!
//! ```
//! use uibo_sim::{ExperimentConfig, run_trial};
//!
//! let experiment = ExperimentConfig { iterations: 5, ..ExperimentConfig::default() }.check()?;
//! let result = run_trial(&experiment, "uibo-ducb".parse()?, 0)?;
//! assert_eq!(result.iterations.len(), 6); // the start plus 5 planner iterations
//! assert!(result.distance > 0.0 && result.rmse.is_finite());
//! # Ok::<(), uibo_sim::Error>(())
//! ```

pub mod ablation;
pub mod config;
pub mod domain;
pub mod error;
pub mod experiment;
pub mod field;
pub mod field_robot;
pub mod localisation;
pub mod method;
pub mod metrics;
pub mod presets;
pub mod seeds;
pub mod terrain;
pub mod trial;
pub mod vibration;

pub use config::{Experiment, ExperimentConfig};
pub use domain::Domain;
pub use error::{Error, Result};
pub use experiment::{ExperimentResult, SummaryRow, run_experiment};
pub use method::MethodSpec;
pub use terrain::{GridTerrain, RkhsTerrain, Terrain};
pub use trial::{
    IterationRecord, IterationView, Observation, TrialResult, run_trial, run_trial_observed,
};
