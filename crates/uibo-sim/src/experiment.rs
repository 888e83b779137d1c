//! A whole experiment: every (trial, method) pair, in parallel, with results that do not depend
//! on the number of threads, and the paper's summary table.

use rayon::prelude::*;

use crate::config::ExperimentConfig;
use crate::error::Result;
use crate::method::MethodSpec;
use crate::metrics::mean_std;
use crate::trial::{TrialResult, run_trial};

/// The reference method of the relative-vibration metric (Table 1).
pub const REFERENCE_METHOD: &str = "bo-es";

/// One row of the summary table (`summary.csv`): mean and sample std over trials.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryRow {
    /// Method name.
    pub method: String,
    /// Number of trials.
    pub trials: usize,
    /// RMSE mean and std.
    pub rmse: (f64, f64),
    /// WRMSE mean and std.
    pub wrmse: (f64, f64),
    /// Distance travelled mean and std.
    pub distance: (f64, f64),
    /// Relative vibration (against bo-es in the same trial) mean and std.
    pub relative_vibration: (f64, f64),
    /// Mean experienced vibration mean and std.
    pub mean_vibration: (f64, f64),
}

/// The per-trial numbers the summary is computed from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrialMetrics {
    /// Method name.
    pub method: String,
    /// Trial index.
    pub trial: usize,
    /// RMSE.
    pub rmse: f64,
    /// WRMSE.
    pub wrmse: f64,
    /// Distance travelled.
    pub distance: f64,
    /// Mean experienced vibration.
    pub mean_vibration: f64,
}

impl From<&TrialResult> for TrialMetrics {
    fn from(r: &TrialResult) -> Self {
        TrialMetrics {
            method: r.method.clone(),
            trial: r.trial,
            rmse: r.rmse,
            wrmse: r.wrmse,
            distance: r.distance,
            mean_vibration: r.mean_vibration,
        }
    }
}

/// All trial results of an experiment, ordered by method (as configured) then trial.
#[derive(Debug, Clone)]
pub struct ExperimentResult {
    /// Trial results.
    pub trials: Vec<TrialResult>,
    /// Relative vibration of each entry of `trials`.
    pub relative_vibration: Vec<f64>,
    /// Mean experienced vibration of bo-es per trial (the reference).
    pub reference_vibration: Vec<f64>,
    /// The summary table, one row per method.
    pub summary: Vec<SummaryRow>,
}

/// The mean experienced vibration of the reference method in `trial`.
pub fn reference_vibration(config: &ExperimentConfig, trial: usize) -> Result<f64> {
    Ok(run_trial(config, MethodSpec::parse(REFERENCE_METHOD)?, trial)?.mean_vibration)
}

/// Runs every method on every trial in parallel (the current rayon pool decides how many
/// threads; results are identical for any number). `progress` is called once per finished run.
pub fn run_experiment(
    config: &ExperimentConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<ExperimentResult> {
    config.validate()?;
    let methods = config.method_specs()?;
    let jobs: Vec<(usize, usize)> = (0..methods.len())
        .flat_map(|m| (0..config.trials).map(move |t| (m, t)))
        .collect();
    let trials: Vec<TrialResult> = jobs
        .par_iter()
        .map(|&(m, t)| {
            let r = run_trial(config, methods[m], t);
            progress();
            r
        })
        .collect::<Result<_>>()?;
    let has_reference = config.methods.iter().any(|m| m == REFERENCE_METHOD);
    let reference_vibration: Vec<f64> = if has_reference {
        trials
            .iter()
            .filter(|r| r.method == REFERENCE_METHOD)
            .map(|r| r.mean_vibration)
            .collect()
    } else {
        (0..config.trials)
            .into_par_iter()
            .map(|t| reference_vibration(config, t))
            .collect::<Result<_>>()?
    };
    let relative_vibration: Vec<f64> = trials
        .iter()
        .map(|r| r.mean_vibration / reference_vibration[r.trial])
        .collect();
    let metrics: Vec<TrialMetrics> = trials.iter().map(TrialMetrics::from).collect();
    let summary = summarise(&methods, &metrics, &relative_vibration);
    Ok(ExperimentResult {
        trials,
        relative_vibration,
        reference_vibration,
        summary,
    })
}

/// The summary table from trial results and their relative vibrations.
pub fn summarise(
    methods: &[MethodSpec],
    trials: &[TrialMetrics],
    relative_vibration: &[f64],
) -> Vec<SummaryRow> {
    methods
        .iter()
        .map(|spec| {
            let name = spec.name();
            let idx: Vec<usize> = (0..trials.len())
                .filter(|&i| trials[i].method == name)
                .collect();
            let col =
                |f: &dyn Fn(usize) -> f64| mean_std(&idx.iter().map(|&i| f(i)).collect::<Vec<_>>());
            SummaryRow {
                method: name,
                trials: idx.len(),
                rmse: col(&|i| trials[i].rmse),
                wrmse: col(&|i| trials[i].wrmse),
                distance: col(&|i| trials[i].distance),
                relative_vibration: col(&|i| relative_vibration[i]),
                mean_vibration: col(&|i| trials[i].mean_vibration),
            }
        })
        .collect()
}
