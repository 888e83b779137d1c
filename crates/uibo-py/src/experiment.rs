//! `uibo.run_experiment`: the CLI's experiment (`uibo run`) from Python, results as columns.
//!
//! The configuration is parsed and loaded by `uibo_io::config`, as the CLI does (unknown keys
//! rejected); precedence is the CLI's: defaults < configuration < keyword overrides. The
//! resolved configuration returned as `config` is the text of the CLI's `config.toml`.

use std::path::Path;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use uibo_sim::{Experiment, ExperimentConfig, ExperimentResult};

use crate::errors::{Error, Result, extract_count, extract_usize};

/// The axis suffixes of the position columns, as in the CLI's `iterations.csv`: `x`, `y` in
/// 2-D, `0`, `1`, … otherwise.
fn axes(dim: usize) -> Vec<String> {
    if dim == 2 {
        vec!["x".into(), "y".into()]
    } else {
        (0..dim).map(|q| q.to_string()).collect()
    }
}

fn parse_toml(text: &str, origin: &str) -> Result<ExperimentConfig> {
    uibo_io::config::parse(text, origin).map_err(Error::Io)
}

fn load(path: &Path) -> Result<ExperimentConfig> {
    uibo_io::config::load(path).map_err(Error::Io)
}

/// `None` (the paper's protocol), a dict, a TOML string, or a path (`str` or `os.PathLike`).
/// A `str` holding a newline or `=` is TOML text, any other `str` a path.
pub(crate) fn resolve_config(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
) -> Result<ExperimentConfig> {
    let Some(config) = config.filter(|c| !c.is_none()) else {
        return Ok(ExperimentConfig::default());
    };
    if config.is_instance_of::<PyDict>() {
        let json: String = py
            .import("json")?
            .call_method1("dumps", (config,))
            .and_then(|s| s.extract())
            .map_err(|e| Error::Config(format!("config dict is not plain data: {e}")))?;
        return serde_json::from_str(&json).map_err(|e| Error::Config(format!("config dict: {e}")));
    }
    if let Ok(s) = config.cast::<PyString>() {
        let text = s.to_str()?;
        if text.contains('\n') || text.contains('=') {
            return parse_toml(text, "config string");
        }
        return load(Path::new(text));
    }
    let path = py
        .import("os")?
        .call_method1("fspath", (config,))
        .and_then(|p| p.extract::<String>())
        .map_err(|_| {
            Error::Config(
                "config must be None, a dict, a TOML string or a path to a TOML file".into(),
            )
        })?;
    load(Path::new(&path))
}

/// The keyword overrides of `run_experiment` and `run_sweep` (`None` leaves a value as it is),
/// then the one check into an [`Experiment`].
pub(crate) fn apply_overrides(
    mut config: ExperimentConfig,
    trials: Option<&Bound<'_, PyAny>>,
    iterations: Option<&Bound<'_, PyAny>>,
    seed: Option<&Bound<'_, PyAny>>,
    methods: Option<Vec<String>>,
) -> Result<Experiment> {
    if let Some(t) = trials.filter(|o| !o.is_none()) {
        config.trials = extract_usize(t, "trials")?;
    }
    if let Some(i) = iterations.filter(|o| !o.is_none()) {
        config.iterations = extract_usize(i, "iterations")?;
    }
    if let Some(s) = seed.filter(|o| !o.is_none()) {
        config.seed = extract_count(s, "seed")?;
    }
    if let Some(names) = methods {
        config.methods = uibo_io::config::parse_methods(&names, "methods")?;
    }
    Ok(config.check()?)
}

/// Runs the simulated experiment of ``uibo run``: every (method, trial), GIL released.
///
/// Each trial draws a terrain, then each method plans, moves under execution and localisation
/// noise and observes for the configured number of iterations; the results are the numbers the
/// command writes for the same configuration and seed, as columns.
///
/// Parameters
/// ----------
/// config : None, dict, str or os.PathLike, default=None
///     The experiment configuration (the schema of ``uibo config``): ``None`` is the paper's
///     simulation protocol; a dict holds the keys of the TOML file; a ``str`` containing a
///     newline or ``=`` is TOML text, any other ``str`` or an ``os.PathLike`` the path of a
///     TOML file.
/// trials : int, optional
///     Trials per method (``None`` keeps the configuration's), as ``uibo run --trials``.
/// iterations : int, optional
///     Iterations per trial (``None`` keeps the configuration's).
/// seed : int, optional
///     The master seed (``None`` keeps the configuration's).
/// jobs : int, optional
///     Worker threads; ``None`` uses the count of :func:`set_num_threads`, else one per core.
///     Results do not depend on it.
/// methods : sequence of str, optional
///     The methods to run, e.g. ``["uibo-ducb", "bo-ducb"]`` (``None`` keeps the
///     configuration's).
///
/// Returns
/// -------
/// dict
///     ``iterations``: one row per (method, trial, iteration), the columns of
///     ``iterations.csv`` plus ``time`` and ``estimate_variance``; ``summary``: one row per
///     method, the mean and sample std over trials of each metric (``summary.csv``);
///     ``trials``: one row per (method, trial) with its metrics; each a dict of equal-length
///     numpy arrays, ready for ``pandas.DataFrame``. ``config``: the resolved configuration as
///     TOML text (``config.toml``).
///
/// Raises
/// ------
/// ConfigError
///     An unknown key, a value of the wrong type or out of range, or an unknown method.
/// FileNotFoundError
///     The configuration file does not exist (other file-system failures raise other
///     :class:`OSError` subclasses).
/// InvalidInputError
///     An override is invalid (a negative count, ``jobs=0``).
///
/// See Also
/// --------
/// uibo.distributed.run_sweep : The same as Ray tasks, with a grid of configurations.
/// read_results : Reads the results folder of ``uibo run``.
/// uibo.plot.figure3 : Draws the paper's Figure 3 from the result.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> res = uibo.run_experiment(trials=2, iterations=5, methods=["uibo-ducb", "bo-ducb"])
/// >>> res["summary"]["method"].tolist()
/// ['uibo-ducb', 'bo-ducb']
/// >>> import pandas as pd
/// >>> pd.DataFrame(res["summary"])                                  # doctest: +SKIP
#[pyfunction]
#[pyo3(signature = (config=None, trials=None, iterations=None, seed=None, jobs=None, methods=None))]
pub(crate) fn run_experiment<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    trials: Option<&Bound<'py, PyAny>>,
    iterations: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    jobs: Option<&Bound<'py, PyAny>>,
    methods: Option<Vec<String>>,
) -> Result<Bound<'py, PyDict>> {
    let config = resolve_config(py, config)?;
    let experiment = apply_overrides(config, trials, iterations, seed, methods)?;
    let jobs = match jobs.filter(|o| !o.is_none()) {
        Some(j) => match extract_usize(j, "jobs")? {
            0 => return Err(Error::Value("jobs must be ≥ 1".into())),
            j => j,
        },
        None => crate::threads::get_num_threads(), // uibo.set_num_threads, else one per core
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Value(format!("cannot start {jobs} worker threads: {e}")))?;
    let result = py.detach(|| pool.install(|| uibo_sim::run_experiment(&experiment, &|| {})))?;
    let dim = experiment.domain().dim();
    let out = PyDict::new(py);
    out.set_item("iterations", iteration_columns(py, &result, dim)?)?;
    out.set_item("summary", summary_columns(py, &result.summary)?)?;
    out.set_item("trials", trial_columns(py, &result)?)?;
    let resolved = uibo_io::config::to_toml(experiment.config()).map_err(Error::Io)?;
    out.set_item("config", resolved)?;
    Ok(out)
}

fn strings<'py>(py: Python<'py>, values: Vec<String>) -> PyResult<Bound<'py, PyAny>> {
    py.import("numpy")?.call_method1("asarray", (values,))
}

fn ints(py: Python<'_>, values: impl Iterator<Item = usize>) -> Bound<'_, PyArray1<i64>> {
    let v: Vec<i64> = values
        .map(|x| i64::try_from(x).unwrap_or(i64::MAX))
        .collect();
    PyArray1::from_vec(py, v)
}

fn floats(py: Python<'_>, values: impl Iterator<Item = f64>) -> Bound<'_, PyArray1<f64>> {
    PyArray1::from_vec(py, values.collect())
}

/// The columns of the CLI's `iterations.csv`, then `time` and `estimate_variance`.
fn iteration_columns<'py>(
    py: Python<'py>,
    result: &ExperimentResult,
    dim: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<(&str, usize, &uibo_sim::IterationRecord)> = result
        .trials
        .iter()
        .flat_map(|t| {
            t.iterations
                .iter()
                .map(move |it| (t.method.as_str(), t.trial, it))
        })
        .collect();
    let d = PyDict::new(py);
    d.set_item(
        "method",
        strings(py, rows.iter().map(|r| r.0.to_owned()).collect())?,
    )?;
    d.set_item("trial", ints(py, rows.iter().map(|r| r.1)))?;
    d.set_item("iteration", ints(py, rows.iter().map(|r| r.2.iteration)))?;
    type Pick = fn(&uibo_sim::IterationRecord) -> &[f64];
    let positions: [(&str, Pick); 3] = [
        ("target", |r| &r.target_in_world),
        ("true", |r| &r.true_in_world),
        ("estimate", |r| &r.estimate_in_world),
    ];
    for (prefix, pick) in positions {
        for (q, axis) in axes(dim).iter().enumerate() {
            let column = rows
                .iter()
                .map(|r| pick(r.2).get(q).copied().unwrap_or(f64::NAN));
            d.set_item(format!("{prefix}_{axis}"), floats(py, column))?;
        }
    }
    d.set_item(
        "observation",
        floats(py, rows.iter().map(|r| r.2.observation)),
    )?;
    d.set_item("vibration", floats(py, rows.iter().map(|r| r.2.vibration)))?;
    d.set_item("distance", floats(py, rows.iter().map(|r| r.2.distance)))?;
    d.set_item("time", floats(py, rows.iter().map(|r| r.2.time)))?;
    d.set_item(
        "estimate_variance",
        floats(py, rows.iter().map(|r| r.2.estimate_variance)),
    )?;
    Ok(d)
}

/// The columns of the CLI's `summary.csv`.
pub(crate) fn summary_columns<'py>(
    py: Python<'py>,
    s: &[uibo_sim::SummaryRow],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "method",
        strings(py, s.iter().map(|r| r.method.clone()).collect())?,
    )?;
    d.set_item("trials", ints(py, s.iter().map(|r| r.trials)))?;
    type Pick = fn(&uibo_sim::SummaryRow) -> (f64, f64);
    let stats: [(&str, Pick); 5] = [
        ("rmse", |r| r.rmse),
        ("wrmse", |r| r.wrmse),
        ("distance", |r| r.distance),
        ("relative_vibration", |r| r.relative_vibration),
        ("mean_vibration", |r| r.mean_vibration),
    ];
    for (name, pick) in stats {
        d.set_item(
            format!("{name}_mean"),
            floats(py, s.iter().map(|r| pick(r).0)),
        )?;
        d.set_item(
            format!("{name}_std"),
            floats(py, s.iter().map(|r| pick(r).1)),
        )?;
    }
    Ok(d)
}

/// One row per (method, trial): the metrics the summary averages.
fn trial_columns<'py>(py: Python<'py>, result: &ExperimentResult) -> PyResult<Bound<'py, PyDict>> {
    let t = &result.trials;
    let d = PyDict::new(py);
    d.set_item(
        "method",
        strings(py, t.iter().map(|r| r.method.clone()).collect())?,
    )?;
    d.set_item("trial", ints(py, t.iter().map(|r| r.trial)))?;
    d.set_item("rmse", floats(py, t.iter().map(|r| r.rmse)))?;
    d.set_item("wrmse", floats(py, t.iter().map(|r| r.wrmse)))?;
    d.set_item("distance", floats(py, t.iter().map(|r| r.distance)))?;
    d.set_item(
        "mean_vibration",
        floats(py, t.iter().map(|r| r.mean_vibration)),
    )?;
    d.set_item(
        "relative_vibration",
        floats(py, result.relative_vibration.iter().copied()),
    )?;
    Ok(d)
}

/// Evaluates the true vibration map ``f(x)`` of one trial's terrain at given points.
///
/// The terrain is regenerated from the configuration and its seed, as ``uibo plot`` does, so it
/// is the very terrain the trial ran on.
///
/// Parameters
/// ----------
/// config : None, dict, str or os.PathLike
///     The experiment configuration, as for :func:`run_experiment` (``None``: the paper's
///     protocol).
/// trial : int
///     The trial, from 0 to ``trials - 1``.
/// points : array-like of shape (m, d)
///     Where to evaluate the map (``d`` the configuration's dimension).
///
/// Returns
/// -------
/// ndarray of shape (m,)
///     The true vibration at each point.
///
/// Raises
/// ------
/// InvalidInputError
///     ``trial`` is out of range.
/// ShapeError
///     ``points`` does not have ``d`` columns.
/// ConfigError
///     The configuration is invalid.
///
/// See Also
/// --------
/// uibo.plot.terrain_grid : The map on a grid of cell centres.
/// run_experiment : Runs the trials on these terrains.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> uibo.terrain_values(None, 0, [[0.25, 0.25], [0.75, 0.5]]).shape
/// (2,)
#[pyfunction]
#[pyo3(signature = (config, trial, points))]
pub(crate) fn terrain_values<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    trial: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
) -> Result<Bound<'py, PyArray1<f64>>> {
    use uibo_sim::terrain::Terrain as _;
    let experiment = resolve_config(py, config)?.check()?;
    let trial = extract_usize(trial, "trial")?;
    if trial >= experiment.config().trials {
        return Err(Error::Value(format!(
            "trial {trial} is out of range: the configuration has {} trials",
            experiment.config().trials
        )));
    }
    let points = crate::convert::matrix(points, "points")?;
    let dim = experiment.domain().dim();
    if points.ncols() != dim {
        return Err(Error::Shape(format!(
            "points must have {dim} columns (the configuration's dimension), got {}",
            points.ncols()
        )));
    }
    let values = py.detach(|| -> Result<Vec<f64>> {
        let terrain = uibo_sim::trial::terrain(&experiment, trial)?;
        Ok((0..points.nrows())
            .map(|i| {
                let row: Vec<f64> = points.row(i).iter().copied().collect();
                terrain.value(&row)
            })
            .collect())
    })?;
    Ok(crate::convert::to_array1(py, &values))
}
