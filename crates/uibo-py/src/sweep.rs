//! The native half of `uibo.distributed.run_sweep`: resolve a configuration with dotted-key
//! overrides, run one (method, trial) job with the GIL released (inside a Ray task), and fill a
//! results folder exactly as `uibo run` does (`uibo_io::run::RunFolder`).

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use uibo_io::results::Format;
use uibo_io::run::{RunFolder, TrialPart};
use uibo_sim::MethodSpec;
use uibo_sim::experiment::Job;

use crate::errors::{Error, Result};
use crate::experiment::{apply_overrides, resolve_config, summary_columns};

fn formats(names: &[String]) -> Result<Vec<Format>> {
    names
        .iter()
        .map(|n| n.parse::<Format>().map_err(|e| Error::Value(e.to_string())))
        .collect()
}

fn parse_toml(text: &str) -> Result<uibo_sim::ExperimentConfig> {
    uibo_io::config::parse(text, "config").map_err(Error::Io)
}

/// The resolved configuration as the TOML `uibo run` writes to `config.toml`. Precedence:
/// defaults < `config` < `overrides` (dotted keys with JSON-encoded values, in order) <
/// `trials`, `iterations`, `seed`, `methods`.
#[pyfunction]
#[pyo3(signature = (config=None, trials=None, iterations=None, seed=None, methods=None, overrides=Vec::new()))]
pub(crate) fn sweep_config(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    trials: Option<&Bound<'_, PyAny>>,
    iterations: Option<&Bound<'_, PyAny>>,
    seed: Option<&Bound<'_, PyAny>>,
    methods: Option<Vec<String>>,
    overrides: Vec<(String, String)>,
) -> Result<String> {
    let mut config = resolve_config(py, config)?;
    for (key, json) in &overrides {
        let value: serde_json::Value = serde_json::from_str(json)
            .map_err(|e| Error::Config(format!("grid value of {key}: {e}")))?;
        config = uibo_io::config::set_json_value(&config, key, value).map_err(Error::Io)?;
    }
    let experiment = apply_overrides(config, trials, iterations, seed, methods)?;
    uibo_io::config::to_toml(experiment.config()).map_err(Error::Io)
}

fn job(method: &str, trial: usize, hidden: bool) -> Result<Job> {
    Ok(Job {
        spec: MethodSpec::parse(method)?,
        trial,
        hidden,
    })
}

/// Runs one job of the configuration `config_toml` with the GIL released and returns its part
/// (JSON) and, with `mcap` (and a visible job), the bytes of its MCAP file — the same bytes
/// `uibo run` writes. Meant to run inside a Ray task, so nothing is written to the results
/// folder here (a worker may not share the driver's file system).
#[pyfunction]
pub(crate) fn run_job<'py>(
    py: Python<'py>,
    config_toml: &str,
    method: &str,
    trial: usize,
    hidden: bool,
    mcap: bool,
) -> Result<(String, Option<Bound<'py, PyBytes>>)> {
    let experiment = parse_toml(config_toml)?.check()?;
    let job = job(method, trial, hidden)?;
    // The MCAP file is written into memory: no scratch file on the worker.
    let sink = (mcap && !hidden).then(|| {
        let label = format!("the MCAP stream of {method} trial {trial}");
        (std::io::Cursor::new(Vec::new()), label)
    });
    let outcome: uibo_io::Result<(String, Option<Vec<u8>>)> = crate::threads::run(py, || {
        let (part, sink) = uibo_io::run::execute_into(&experiment, config_toml, &job, sink)?;
        let part = serde_json::to_string(&part).map_err(|e| {
            uibo_io::Error::invalid(format!(
                "cannot serialise the part of {method} trial {trial}: {e}"
            ))
        })?;
        Ok((part, sink.map(|c| c.into_inner())))
    });
    let (part, bytes) = outcome.map_err(Error::Io)?;
    Ok((part, bytes.map(|b| PyBytes::new(py, &b))))
}

/// A results folder filled by a Python driver: `uibo_io::run::RunFolder`.
#[pyclass(name = "_RunFolder", module = "uibo._uibo", frozen)]
pub(crate) struct PyRunFolder {
    inner: RunFolder,
}

#[pymethods]
impl PyRunFolder {
    /// Prepares `out` for the configuration `config_toml` (see `uibo run --resume`).
    #[new]
    #[pyo3(signature = (out, config_toml, formats=vec!["csv".to_owned()], resume=false))]
    fn new(out: PathBuf, config_toml: &str, formats: Vec<String>, resume: bool) -> Result<Self> {
        let formats = self::formats(&formats)?;
        let experiment = parse_toml(config_toml)?.check()?;
        let inner =
            RunFolder::prepare(&out, experiment, &formats, resume, None).map_err(Error::Io)?;
        Ok(PyRunFolder { inner })
    }

    /// The resolved configuration as written to `config.toml`.
    #[getter]
    fn config_toml(&self) -> String {
        self.inner.config_toml().to_owned()
    }

    /// Whether MCAP files are written.
    #[getter]
    fn writes_mcap(&self) -> bool {
        self.inner.writes_mcap()
    }

    /// The jobs still to run, as `(method, trial, hidden)` in output order.
    fn pending(&self) -> Vec<(String, usize, bool)> {
        self.inner
            .jobs()
            .iter()
            .filter(|j| !self.inner.is_done(j))
            .map(|j| (j.spec.name(), j.trial, j.hidden))
            .collect()
    }

    /// Stores one job's result (from [`run_job`]) atomically: MCAP bytes first, then the part.
    #[pyo3(signature = (method, trial, hidden, part, mcap=None))]
    fn store(
        &self,
        py: Python<'_>,
        method: &str,
        trial: usize,
        hidden: bool,
        part: &str,
        mcap: Option<Vec<u8>>,
    ) -> Result<()> {
        let job = job(method, trial, hidden)?;
        let part: TrialPart = serde_json::from_str(part)
            .map_err(|e| Error::Value(format!("part of {method} trial {trial}: {e}")))?;
        crate::threads::run(py, || self.inner.store(&job, &part, mcap.as_deref()))
            .map_err(Error::Io)
    }

    /// Writes `iterations.csv` and `summary.csv` from the stored parts and returns the summary
    /// columns (as `run_experiment(...)["summary"]`).
    fn finish<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let summary = crate::threads::run(py, || self.inner.finish()).map_err(Error::Io)?;
        Ok(summary_columns(py, &summary)?)
    }
}
