//! # uibo-py
//!
//! The native module `uibo._uibo` behind the pure-Python package `uibo` (see
//! `python/uibo/`). This crate is a conversion layer only: each function parses its arguments
//! into owned Rust values (copying numpy borrows), releases the GIL around the `uibo-core` /
//! `uibo-sim` call, and converts the result back to numpy. No algorithm lives here.
//!
//! Errors map onto a Python hierarchy rooted at `uibo.UiboError`, with `ValueError`
//! subclasses for bad user data (see `src/errors.rs`); nothing here panics on user input, so a
//! Python user never sees a `PanicException`.
//!
//! Built by maturin (`pyproject.toml` at the repository root); without the `extension-module`
//! feature the crate links against libpython, so the workspace still builds and tests.

mod convert;
mod errors;
mod experiment;
mod field;
mod functions;
mod gp;
mod planner;
mod sparse;
mod sweep;
mod threads;

pub use gp::GaussianProcess;
pub use planner::Planner;

use pyo3::prelude::*;

/// The native module `uibo._uibo`.
#[pymodule(name = "_uibo")]
fn uibo_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The columns of summary.csv, for `uibo.read_results` (one schema, `uibo_io::results`).
    m.add("_SUMMARY_HEADER", uibo_io::results::SUMMARY_HEADER.to_vec())?;
    m.add_class::<GaussianProcess>()?;
    m.add_class::<Planner>()?;
    m.add_class::<planner::Suggestion>()?;
    m.add_class::<sparse::SparseGaussianProcess>()?;
    m.add_function(wrap_pyfunction!(functions::expected_se_kernel, m)?)?;
    m.add_function(wrap_pyfunction!(functions::sigma_points, m)?)?;
    m.add_function(wrap_pyfunction!(experiment::run_experiment, m)?)?;
    m.add_function(wrap_pyfunction!(experiment::terrain_values, m)?)?;
    m.add_function(wrap_pyfunction!(field::_replay, m)?)?;
    m.add_function(wrap_pyfunction!(field::_simulate_bag, m)?)?;
    m.add_class::<field::VibrationEstimator>()?;
    m.add_function(wrap_pyfunction!(sweep::sweep_config, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::run_job, m)?)?;
    m.add_class::<sweep::PyRunFolder>()?;
    m.add_function(wrap_pyfunction!(threads::set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(threads::get_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(threads::_threads_in_a_call, m)?)?;
    let x = errors::exceptions(py)?;
    m.add("UiboError", x.base.bind(py))?;
    m.add("InvalidInputError", x.invalid_input.bind(py))?;
    m.add("ShapeError", x.shape.bind(py))?;
    m.add("ConfigError", x.config.bind(py))?;
    m.add("NumericalError", x.numerical.bind(py))?;
    m.add("NotFittedError", x.not_fitted.bind(py))?;
    Ok(())
}
