//! A whole experiment: every (trial, method) pair, in parallel, with results that do not depend
//! on the number of threads, and the paper's summary table.

use std::ops::Range;

use rayon::prelude::*;

use crate::config::Experiment;
use crate::error::Result;
use crate::method::MethodSpec;
use crate::metrics::mean_std;
use crate::trial::{TrialResult, run_trial};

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

/// All trial results of an experiment, ordered by method (as configured) then trial (hidden
/// reference runs are not among them).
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

/// One (method, trial) run of an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Job {
    /// The method.
    pub spec: MethodSpec,
    /// The trial (its terrain, start and noise streams).
    pub trial: usize,
    /// The reference (bo-es) run when it is not among the configured methods: needed for the
    /// relative vibration, but part of no result table.
    pub hidden: bool,
}

/// Every run of `experiment` for the trials in `trials`, in output order: the configured
/// methods in order, each over the trials, then the hidden reference runs (when
/// [`MethodSpec::REFERENCE`] is not configured). Every runner — [`run_experiment`], the results
/// folders of `uibo-io`, a distributed sweep — runs exactly these.
pub fn jobs(experiment: &Experiment, trials: Range<usize>) -> Vec<Job> {
    let mut jobs = Vec::new();
    for &spec in experiment.methods() {
        jobs.extend(trials.clone().map(|trial| Job {
            spec,
            trial,
            hidden: false,
        }));
    }
    if !experiment.methods().contains(&MethodSpec::REFERENCE) {
        jobs.extend(trials.map(|trial| Job {
            spec: MethodSpec::REFERENCE,
            trial,
            hidden: true,
        }));
    }
    jobs
}

/// Collects finished runs (in any order of arrival, as long as each job is added once) into
/// the summary table: the reduction every runner shares.
#[derive(Debug, Clone)]
pub struct Summariser {
    methods: Vec<MethodSpec>,
    reference: Vec<f64>,
    metrics: Vec<TrialMetrics>,
}

/// What a [`Summariser`] ends with.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The metrics of every visible run, in the order they were added.
    pub metrics: Vec<TrialMetrics>,
    /// Relative vibration of each entry of `metrics`: its mean vibration over that of the
    /// reference in the same trial (NaN if the reference of that trial was not added).
    pub relative_vibration: Vec<f64>,
    /// Mean experienced vibration of the reference per trial (NaN where not added).
    pub reference_vibration: Vec<f64>,
    /// One row per configured method: mean and sample std over its trials.
    pub rows: Vec<SummaryRow>,
}

impl Summariser {
    /// An empty summary of `experiment`.
    pub fn new(experiment: &Experiment) -> Self {
        Summariser {
            methods: experiment.methods().to_vec(),
            reference: vec![f64::NAN; experiment.config().trials],
            metrics: Vec::new(),
        }
    }

    /// Adds the metrics of a finished `job`. A reference run (hidden or not) records the trial's
    /// reference vibration; a visible run joins the table.
    pub fn add(&mut self, job: &Job, metrics: TrialMetrics) {
        if job.spec == MethodSpec::REFERENCE
            && let Some(slot) = self.reference.get_mut(job.trial)
        {
            *slot = metrics.mean_vibration;
        }
        if !job.hidden {
            self.metrics.push(metrics);
        }
    }

    /// The relative vibrations and the table.
    pub fn finish(self) -> Summary {
        let relative_vibration: Vec<f64> = self
            .metrics
            .iter()
            .map(|m| m.mean_vibration / self.reference.get(m.trial).copied().unwrap_or(f64::NAN))
            .collect();
        let rows = summarise(&self.methods, &self.metrics, &relative_vibration);
        Summary {
            metrics: self.metrics,
            relative_vibration,
            reference_vibration: self.reference,
            rows,
        }
    }
}

/// Runs every job of `experiment` ([`jobs`]) in parallel (the current rayon pool decides how
/// many threads; results are identical for any number). `progress` is called once per finished
/// run, hidden reference runs included.
pub fn run_experiment(
    experiment: &Experiment,
    progress: &(dyn Fn() + Sync),
) -> Result<ExperimentResult> {
    let jobs = jobs(experiment, 0..experiment.config().trials);
    let results: Vec<TrialResult> = jobs
        .par_iter()
        .map(|job| {
            let r = run_trial(experiment, job.spec, job.trial);
            progress();
            r
        })
        .collect::<Result<_>>()?;
    let mut summariser = Summariser::new(experiment);
    for (job, result) in jobs.iter().zip(&results) {
        summariser.add(job, TrialMetrics::from(result));
    }
    let summary = summariser.finish();
    let trials = jobs
        .iter()
        .zip(results)
        .filter(|(job, _)| !job.hidden)
        .map(|(_, r)| r)
        .collect();
    Ok(ExperimentResult {
        trials,
        relative_vibration: summary.relative_vibration,
        reference_vibration: summary.reference_vibration,
        summary: summary.rows,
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
